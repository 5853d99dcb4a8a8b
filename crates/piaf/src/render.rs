//! Rendering: a new render of a scene, or one continued from its capture, traced with
//! progress, cancellation and checkpoints, and written as one set of outputs: the
//! capture, the path-traced image (EXR) and its PNG preview.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use piaf_format::CaptureParts;
use piaf_tracer::{
    Checkpoint, ClusterParams, Estimator, LightSampling, RenderControl, RenderSettings,
    RenderState, Sampler, Scene, check_fits_in_memory, check_scene_fits_in_memory, render_from,
};

use crate::error::{Context, Error, ErrorKind, Result};
use crate::open::ReadMode;
use crate::outputs::{FileKind, OutputSet};
use crate::scenes::load_scene;

/// A new render. [`RenderRequest::new`] gives the defaults; `None` fields take the
/// scene's value.
#[derive(Debug, Clone)]
pub struct RenderRequest {
    /// A bundled scene name, a scene.toml or its directory, or an OBJ (with `camera`).
    pub scene: String,
    /// camera.json for an OBJ scene.
    pub camera: Option<PathBuf>,
    /// The capture; the images go beside it as .exr and .png.
    pub out: PathBuf,
    /// Samples per pixel (default: the scene's, else 16).
    pub spp: Option<u32>,
    pub seed: u64,
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// Most path segments from the camera (default: the scene's, else 16).
    pub max_depth: Option<u32>,
    /// Russian roulette starts after this many bounces (default 3).
    pub rr_depth: Option<u32>,
    /// The clustering; `None` traces without it and writes no capture (benchmarks).
    pub clusters: Option<ClusterParams>,
    pub estimator: Estimator,
    pub light_sampling: LightSampling,
    /// Independent numbers (the default) or Owen-scrambled Sobol.
    pub sampler: Sampler,
    pub writing: Writing,
}

/// A render continued from its capture, with every setting from its header.
#[derive(Debug, Clone)]
pub struct ResumeRequest {
    pub capture: PathBuf,
    /// The scene (default: the bundled scene the capture names).
    pub scene: Option<String>,
    pub camera: Option<PathBuf>,
    /// Where to write (default: the resumed capture, replaced atomically).
    pub out: Option<PathBuf>,
    /// The samples per pixel to reach, counting those already in the capture (required;
    /// the error says how many the capture has).
    pub spp: Option<u32>,
    pub writing: Writing,
    pub read: ReadMode,
}

/// How a render writes its outputs.
#[derive(Debug, Clone)]
pub struct Writing {
    /// Write the capture this often while rendering, so that a killed render can be
    /// resumed.
    pub checkpoint_every: Option<Duration>,
    /// Keep the SUMS section (needed to resume or merge) in the final capture.
    pub keep_sums: bool,
    /// Exposure of the PNG preview.
    pub exposure: f32,
}

impl Default for Writing {
    fn default() -> Self {
        Self {
            checkpoint_every: None,
            keep_sums: true,
            exposure: 1.0,
        }
    }
}

impl RenderRequest {
    /// The defaults: the scene's size, spp and depth, seed 0, the paper's clustering,
    /// NEE + MIS with one light per vertex chosen by power.
    pub fn new(scene: impl Into<String>, out: impl Into<PathBuf>) -> Self {
        Self {
            scene: scene.into(),
            camera: None,
            out: out.into(),
            spp: None,
            seed: 0,
            width: None,
            height: None,
            max_depth: None,
            rr_depth: None,
            clusters: Some(ClusterParams::paper()),
            estimator: Estimator::NeeMis,
            light_sampling: LightSampling::OneByPower,
            sampler: Sampler::Independent,
            writing: Writing::default(),
        }
    }
}

/// Where a render's files go.
#[derive(Debug, Clone)]
pub struct RenderPaths {
    pub capture: PathBuf,
    pub exr: PathBuf,
    pub png: PathBuf,
}

/// A render checked and ready to trace: the scene loaded, the settings complete, the
/// outputs checked.
pub struct RenderJob {
    pub scene: Scene,
    pub settings: RenderSettings,
    state: RenderState,
    pub paths: RenderPaths,
    writing: Writing,
    outputs: OutputSet,
}

/// What a finished render did.
#[derive(Debug, Clone)]
pub struct RenderSummary {
    pub spp_done: u32,
    pub trace_seconds: f64,
    pub n_rays: u64,
    pub pixels: u64,
    /// Stopped by the cancel flag: the samples done were written.
    pub cancelled: bool,
    /// Whether a capture was written (not with clustering off).
    pub wrote_capture: bool,
}

/// What the caller sees of a render while it runs.
#[derive(Default)]
pub struct RenderObserver<'a> {
    /// Set to finish the current batch and write the samples done.
    pub cancel: Option<&'a AtomicBool>,
    /// Called with (samples per pixel done, samples per pixel asked for).
    pub progress: Option<&'a (dyn Fn(u32, u32) + Sync)>,
    /// Called after each checkpoint with its samples per pixel, or why it was not
    /// written (the render goes on; the previous checkpoint stays intact).
    pub checkpoint: Option<&'a dyn Fn(std::result::Result<u32, Error>)>,
}

/// A preview's exposure must be a positive number.
pub fn check_exposure(exposure: f32) -> Result<()> {
    if !(exposure.is_finite() && exposure > 0.0) {
        return Err(Error::parameter(format!(
            "--exposure {exposure} must be a positive number"
        )));
    }
    Ok(())
}

/// A render the machine cannot hold is not a usage error: the same settings fit elsewhere.
fn too_big(e: piaf_tracer::SettingsError) -> Error {
    Error::from_source(ErrorKind::Resources, e)
}

fn render_paths(out: &Path) -> RenderPaths {
    RenderPaths {
        capture: out.to_path_buf(),
        exr: out.with_extension("exr"),
        png: out.with_extension("png"),
    }
}

/// Checks the image outputs beside the capture (and the capture, unless it replaces
/// `replacing`).
fn plan_outputs(
    paths: &RenderPaths,
    inputs: &[&Path],
    replacing: Option<&Path>,
    with_capture: bool,
) -> Result<OutputSet> {
    let mut outputs = OutputSet::new(inputs);
    if with_capture {
        match replacing {
            Some(input) if input == paths.capture => outputs.plan_replacing(&paths.capture)?,
            _ => outputs.plan("--out", &paths.capture, FileKind::Capture)?,
        }
    }
    outputs.plan("--out", &paths.exr, FileKind::Exr)?;
    outputs.plan("--out", &paths.png, FileKind::Png)?;
    Ok(outputs)
}

fn warn_misnamed_capture(out: &Path) -> Result<()> {
    if out.extension().is_some_and(|e| e == "exr" || e == "png") {
        return Err(Error::parameter(
            "--out names the capture (e.g. scene.capture); the .exr and .png are written beside it",
        ));
    }
    Ok(())
}

/// Prepares a new render: loads the scene, completes and checks the settings, checks
/// that the render fits in memory and that every output can be written.
pub fn prepare_render(request: &RenderRequest) -> Result<RenderJob> {
    check_exposure(request.writing.exposure)?;
    warn_misnamed_capture(&request.out)?;
    let scene = load_scene(&request.scene, request.camera.as_deref())
        .with_context(|| format!("loading scene {}", request.scene))?;
    let mut settings = RenderSettings::defaults_for(&scene);
    if let Some(spp) = request.spp {
        settings.spp = spp;
    }
    settings.seed = request.seed;
    settings.width = request.width.unwrap_or(settings.width);
    settings.height = request.height.unwrap_or(settings.height);
    if let Some(d) = request.max_depth {
        settings.path.max_depth = d;
    }
    if let Some(d) = request.rr_depth {
        settings.path.rr_depth = d;
    }
    settings.path.estimator = request.estimator;
    settings.path.light_sampling = request.light_sampling;
    settings.sampler = request.sampler;
    settings.clusters = request.clusters;
    settings.check()?;
    check_scene_fits_in_memory(&settings, &scene).map_err(too_big)?;
    let paths = render_paths(&request.out);
    let mut inputs: Vec<&Path> = vec![Path::new(&request.scene)];
    inputs.extend(request.camera.as_deref());
    let outputs = plan_outputs(&paths, &inputs, None, settings.clusters.is_some())?;
    let state = RenderState::new(&settings);
    Ok(RenderJob {
        scene,
        settings,
        state,
        paths,
        writing: request.writing.clone(),
        outputs,
    })
}

/// Prepares a render continued from `request.capture`: the result is bit for bit an
/// uninterrupted render's.
pub fn prepare_resume(request: &ResumeRequest) -> Result<RenderJob> {
    check_exposure(request.writing.exposure)?;
    let capture_path = &request.capture;
    let out = request.out.clone().unwrap_or_else(|| capture_path.clone());
    warn_misnamed_capture(&out)?;
    let cannot = || format!("{} cannot be resumed", capture_path.display());
    let capture = request.read.open(capture_path, false)?;
    capture.verify().with_context(cannot)?;
    check_fits_in_memory(&piaf_tracer::resume_settings(&capture).with_context(cannot)?)
        .map_err(too_big)?;
    let (mut settings, state) = RenderState::from_capture(&capture).with_context(cannot)?;
    let h = capture.header();
    let scene_arg = request
        .scene
        .clone()
        .unwrap_or_else(|| h.scene.name.clone());
    let scene = load_scene(&scene_arg, request.camera.as_deref()).with_context(|| {
        format!(
            "loading scene {scene_arg} to resume {}",
            capture_path.display()
        )
    })?;
    if scene.content_hash != h.scene.content_hash {
        return Err(Error::input(format!(
            "scene {scene_arg} has changed since {} was rendered (content hash {} now, {} then): resuming would mix two scenes",
            capture_path.display(),
            scene.content_hash,
            h.scene.content_hash
        )));
    }
    let c = &scene.camera;
    let then = &h.camera;
    if (c.eye, c.target, c.up, c.fov_y_deg) != (then.eye, then.target, then.up, then.fov_y_deg) {
        return Err(Error::input(format!(
            "the camera of scene {scene_arg} differs from the one {} was rendered with",
            capture_path.display()
        )));
    }
    let done = state.spp_done();
    let Some(target) = request.spp else {
        return Err(Error::parameter(format!(
            "--resume needs --spp N, the samples per pixel to reach ({} has {done})",
            capture_path.display()
        )));
    };
    if target <= done {
        return Err(Error::parameter(format!(
            "{} already has {done} samples per pixel; ask for more than that with --spp",
            capture_path.display()
        )));
    }
    settings.spp = target;
    settings.check()?;
    check_scene_fits_in_memory(&settings, &scene).map_err(too_big)?;
    let paths = render_paths(&out);
    let outputs = plan_outputs(&paths, &[capture_path], Some(capture_path), true)?;
    Ok(RenderJob {
        scene,
        settings,
        state,
        paths,
        writing: request.writing.clone(),
        outputs,
    })
}

impl RenderJob {
    /// The samples per pixel already done (those of a resumed capture).
    pub fn start_spp(&self) -> u32 {
        self.state.spp_done()
    }

    /// Traces, then writes the capture, the EXR and the PNG as one set.
    pub fn run(self, observer: &RenderObserver) -> Result<RenderSummary> {
        let RenderJob {
            scene,
            settings,
            state,
            paths,
            writing,
            mut outputs,
        } = self;
        let start_spp = state.spp_done();
        let write_checkpoint = |capture: &CaptureParts<'_>| {
            let written = capture
                .write_atomic(&paths.capture)
                .map(|()| capture.header.samples_per_pixel)
                .map_err(|e| Error::from(e).context("checkpoint not written"));
            if let Some(report) = observer.checkpoint {
                report(written);
            }
        };
        let control = RenderControl {
            cancel: observer.cancel,
            progress: observer.progress,
            checkpoint: writing.checkpoint_every.map(|every| Checkpoint {
                every,
                write: &write_checkpoint,
            }),
        };
        let rendered = render_from(&scene, &settings, state, &control)?;
        if rendered.spp_done == start_spp {
            return Err(Error::new(
                ErrorKind::Interrupted,
                "interrupted before the first batch finished; nothing written",
            ));
        }
        let (w, h, image) = (rendered.width, rendered.height, &rendered.image);
        // The capture is checked and written on one thread while the image and its
        // preview are encoded on the other (at 1024², 16 spp the capture's write alone
        // takes most of a second).
        let (capture, images) = std::thread::scope(|scope| {
            let images = scope.spawn(|| -> Result<(Vec<u8>, Vec<u8>)> {
                Ok((
                    piaf_metrics::encode_exr(&paths.exr, w, h, image)?,
                    piaf_metrics::encode_png_preview(&paths.png, w, h, image, writing.exposure)?,
                ))
            });
            let capture = rendered
                .capture
                .as_ref()
                .map(|capture| {
                    let mut capture = capture.parts();
                    if !writing.keep_sums {
                        capture
                            .extra_sections
                            .retain(|s| s.tag != piaf_format::SUMS_TAG);
                    }
                    capture.stage(&paths.capture).context("writing the capture")
                })
                .transpose();
            let images = images
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (capture, images)
        });
        if let Some(staged) = capture? {
            outputs.stage_file(staged);
        }
        let (exr, png) = images?;
        outputs.stage_bytes(&paths.exr, &exr)?;
        outputs.stage_bytes(&paths.png, &png)?;
        outputs.commit()?;
        Ok(RenderSummary {
            spp_done: rendered.spp_done,
            trace_seconds: rendered.trace_seconds,
            n_rays: rendered.n_rays,
            pixels: w as u64 * h as u64,
            cancelled: rendered.cancelled,
            wrote_capture: rendered.capture.is_some(),
        })
    }
}
