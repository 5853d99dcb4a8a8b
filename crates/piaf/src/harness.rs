//! `reference` and `eval`: converged references and the experiment harness, with their
//! parameters checked here (the harness itself is `piaf-eval`).

use std::path::{Path, PathBuf};

use crate::scenes::load_scene;
pub use piaf_eval::{EvalOptions, Log, Outcome, Quiet, ReferenceRecord};

use crate::error::{Context, Error, Result};

/// A reference to render (or find in the cache).
#[derive(Debug, Clone)]
pub struct ReferenceRequest {
    pub scene: String,
    pub camera: Option<PathBuf>,
    pub spp: u32,
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// Differs from the default render seed so that a reference never shares samples
    /// with the renders it measures.
    pub seed: u64,
    /// Also copy the reference EXR here.
    pub out: Option<PathBuf>,
}

impl ReferenceRequest {
    pub fn new(scene: impl Into<String>) -> Self {
        Self {
            scene: scene.into(),
            camera: None,
            spp: 4096,
            width: None,
            height: None,
            seed: 1_000_003,
            out: None,
        }
    }
}

/// The cached reference of a scene, rendered first if it is not cached: its EXR path and
/// its record.
pub fn reference(request: &ReferenceRequest, log: &dyn Log) -> Result<(PathBuf, ReferenceRecord)> {
    if request.spp == 0 {
        return Err(Error::parameter("--spp must be at least 1"));
    }
    let scene = load_scene(&request.scene, request.camera.as_deref())
        .with_context(|| format!("loading scene {}", request.scene))?;
    for w in &scene.warnings {
        log.note(&format!("warning: {w}"));
    }
    let settings = piaf_eval::reference_settings(
        &scene,
        request.spp,
        request.seed,
        (request.width, request.height),
    );
    settings.check()?;
    let (exr, record) = piaf_eval::ensure_reference(&scene, &settings, log)?;
    if let Some(out) = &request.out {
        let bytes = std::fs::read(&exr)
            .map_err(|e| Error::input(format!("reading {}: {e}", exr.display())))?;
        piaf_format::write_file_atomically(out, &bytes)
            .map_err(|e| Error::output(format!("writing {}: {e}", out.display())))?;
    }
    Ok((exr, record))
}

/// Error against time of every method: writes `results.md` and its charts.
pub fn eval(options: &EvalOptions, log: &dyn Log) -> Result<PathBuf> {
    create_out(&options.out)?;
    Ok(piaf_eval::error_against_time(options, log)?)
}

/// The stability suite (`quick`: 48², 256-spp references; else 128², 4096), the Poisson
/// filter with `mixing`: writes `stability.md` and `stability.json` into `out`.
pub fn stability(
    quick: bool,
    mixing: piaf_filter::Mixing,
    out: &Path,
    log: &dyn Log,
) -> Result<(PathBuf, Vec<Outcome>)> {
    create_out(out)?;
    let (size, reference_spp) = if quick { (48, 256) } else { (128, 4096) };
    let outcomes = piaf_eval::stability(size, reference_spp, mixing, out, log)?;
    Ok((out.join("stability.md"), outcomes))
}

/// The folder the pages go to (`out/eval` by default), made if missing.
fn create_out(out: &Path) -> Result<()> {
    std::fs::create_dir_all(out)
        .map_err(|e| Error::output(format!("creating {}: {e}", out.display())))
}
