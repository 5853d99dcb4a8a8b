//! References (`piaf reference`): a converged image of a scene by plain path tracing (same camera and
//! max depth as `piaf render`), cached under `.piaf-cache/references/` keyed by the scene's
//! content hash, the render settings and the tracer revision, with its spp and time in a
//! JSON file beside it. A second call with the same key renders nothing.

use std::path::{Path, PathBuf};

use piaf_tracer::{RenderControl, RenderSettings, TRACER_REVISION, check_fits_in_memory, render};
use sha2::{Digest, Sha256};

use crate::log::{EvalError, Log, create_dir, write_file};

/// Where references are cached, relative to the working directory (git-ignored).
pub const CACHE: &str = ".piaf-cache/references";

/// What a cached reference records beside its image.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct ReferenceRecord {
    pub scene: String,
    pub content_hash: String,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub seed: u64,
    pub max_depth: u32,
    pub tracer_revision: u32,
    pub piaf_version: String,
    pub seconds: f64,
}

/// The reference's settings for the scene: plain path tracing, no clusters.
pub fn reference_settings(
    scene: &piaf_tracer::Scene,
    spp: u32,
    seed: u64,
    size: (Option<u32>, Option<u32>),
) -> RenderSettings {
    let mut settings = RenderSettings::defaults_for(scene);
    settings.spp = spp;
    settings.seed = seed;
    settings.width = size.0.unwrap_or(settings.width);
    settings.height = size.1.unwrap_or(settings.height);
    settings.clusters = None;
    // Converged, a reference is the same image from any unbiased sampler; independent
    // numbers keep its remaining noise unrelated to the images measured against it.
    settings.sampler = piaf_tracer::Sampler::Independent;
    settings
}

/// The cache directory of a reference: the scene's name and a hash of everything that
/// decides its pixels.
fn cache_dir(scene: &piaf_tracer::Scene, settings: &RenderSettings) -> PathBuf {
    let key = format!(
        "{} {} {}x{} spp {} seed {} path {:?} tracer {TRACER_REVISION}",
        scene.name,
        scene.content_hash,
        settings.width,
        settings.height,
        settings.spp,
        settings.seed,
        settings.path
    );
    let hash = Sha256::digest(key.as_bytes());
    let hex: String = hash.iter().take(8).map(|b| format!("{b:02x}")).collect();
    Path::new(CACHE).join(format!("{}-{hex}", scene.name))
}

/// The cached reference of `scene` with `settings`, rendered first if it is not cached.
/// Returns the EXR path and its record.
pub fn ensure_reference(
    scene: &piaf_tracer::Scene,
    settings: &RenderSettings,
    log: &dyn Log,
) -> Result<(PathBuf, ReferenceRecord), EvalError> {
    let dir = cache_dir(scene, settings);
    let (exr, json) = (dir.join("reference.exr"), dir.join("reference.json"));
    if exr.is_file()
        && let Ok(text) = std::fs::read_to_string(&json)
        && let Ok(record) = serde_json::from_str::<ReferenceRecord>(&text)
    {
        return Ok((exr, record));
    }
    settings.check()?;
    check_fits_in_memory(settings)?;
    create_dir(&dir)?;
    log.note(&format!(
        "rendering the reference of {} at {} × {}, {} spp (cached in {})",
        scene.name,
        settings.width,
        settings.height,
        settings.spp,
        dir.display()
    ));
    let pixels = settings.width as u64 * settings.height as u64;
    log.tracing_started(settings.spp as u64 * pixels);
    let progress = |done: u32, total: u32| log.tracing_progress(done, total);
    let control = RenderControl {
        progress: Some(&progress),
        ..RenderControl::default()
    };
    let out = render(scene, settings, &control);
    log.tracing_finished();
    let out = out?;
    let record = ReferenceRecord {
        scene: scene.name.clone(),
        content_hash: scene.content_hash.clone(),
        width: settings.width,
        height: settings.height,
        spp: out.spp_done,
        seed: settings.seed,
        max_depth: settings.path.max_depth,
        tracer_revision: TRACER_REVISION,
        piaf_version: env!("CARGO_PKG_VERSION").to_string(),
        seconds: out.trace_seconds,
    };
    // The image first, the record last: a record means a whole reference.
    piaf_metrics::write_exr(&exr, out.width, out.height, &out.image)?;
    let text = serde_json::to_string_pretty(&record).expect("a record serialises");
    write_file(&json, text.as_bytes())?;
    Ok((exr, record))
}
