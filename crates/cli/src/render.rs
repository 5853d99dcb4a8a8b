//! `piaf render`: loads a scene (a bundled name, a `scene.toml`, or an OBJ with
//! `--camera`), traces it with a progress bar, and writes the capture, the path-traced
//! image as EXR and a PNG preview, all atomically. Ctrl-C finishes the current batch and
//! writes a valid capture of the samples done.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use piaf_format::Capture;
use piaf_tracer::{
    Checkpoint, ClusterParams, Estimator, GradientDifference, RenderControl, RenderSettings,
    RenderState, Scene, render_from,
};

use crate::output;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum EstimatorArg {
    /// Next event estimation + BSDF sampling with MIS.
    NeeMis,
    /// BSDF sampling only (for cross-checks).
    Bsdf,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LightSamplingArg {
    /// One sample on every light at every vertex.
    Every,
    /// One light per vertex, chosen by power (the default).
    One,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum GradientArg {
    Absolute,
    Signed,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A bundled scene name (`cornell`, `spheres`, `bars`, `water`), a scene.toml or its
    /// directory, or an OBJ file (then --camera is required). With --resume, defaults to
    /// the bundled scene the capture names.
    #[arg(required_unless_present = "resume")]
    pub scene: Option<String>,
    /// camera.json for an OBJ scene.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// The capture to write; the image goes beside it as .exr and .png. With --resume,
    /// defaults to the resumed capture (replaced atomically).
    #[arg(long, short, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Samples per pixel (default: the scene's, else 16). With --resume: the total to
    /// reach, counting the samples already in the capture.
    #[arg(long)]
    pub spp: Option<u32>,
    /// Continue a capture written by `piaf render` (every setting comes from it) up to
    /// --spp samples per pixel: the result is bit for bit an uninterrupted render's.
    #[arg(long, conflicts_with_all = [
        "seed", "width", "height", "max_depth", "mu", "phi", "max_clusters", "batch",
        "gradient", "no_clusters", "estimator", "light_sampling",
    ])]
    pub resume: Option<PathBuf>,
    /// Write the capture to --out every so often while rendering, atomically, so that a
    /// killed render can be resumed (e.g. 60s, 10m, 1h).
    #[arg(long, value_parser = humantime::parse_duration, conflicts_with = "no_clusters")]
    pub checkpoint_every: Option<Duration>,
    /// Leave the SUMS section (25 f64 per pixel with 3 layers) out of the final capture:
    /// smaller to archive, but it can no longer be resumed or merged. Checkpoints keep it.
    #[arg(long)]
    pub no_sums: bool,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the scene's image width.
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the scene's image height.
    #[arg(long)]
    pub height: Option<u32>,
    /// Most path segments from the camera (Mitsuba's convention; default: the scene's, else 16).
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Luminance similarity µ of the clustering, a fraction.
    #[arg(long, default_value_t = 0.5)]
    pub mu: f32,
    /// Weight φ of the gradient change in the merge score.
    #[arg(long, default_value_t = 0.75)]
    pub phi: f32,
    /// Clusters kept per pixel per layer.
    #[arg(long, default_value_t = 8)]
    pub max_clusters: usize,
    /// Samples per pixel between cluster merges.
    #[arg(long, default_value_t = 4)]
    pub batch: usize,
    /// How the merge score compares gradients (docs/algorithm.md §2).
    #[arg(long, value_enum, default_value_t = GradientArg::Absolute)]
    pub gradient: GradientArg,
    /// Trace without clustering and write no capture (for benchmarks only).
    #[arg(long)]
    pub no_clusters: bool,
    #[arg(long, value_enum, default_value_t = EstimatorArg::NeeMis)]
    pub estimator: EstimatorArg,
    /// How next event estimation picks lights.
    #[arg(long, value_enum, default_value_t = LightSamplingArg::One)]
    pub light_sampling: LightSamplingArg,
    /// Exposure of the PNG preview.
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f32,
}

/// Resolves SCENE to a loaded scene.
pub fn load_scene(scene: &str, camera: Option<&Path>) -> Result<Scene> {
    let path = PathBuf::from(scene);
    let bundled = Path::new("scenes").join(scene).join("scene.toml");
    let loaded = if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        let Some(camera) = camera else {
            bail!("an OBJ scene needs --camera camera.json");
        };
        Scene::from_obj(&path, camera)?
    } else if path.is_dir() {
        Scene::from_scene_file(&path.join("scene.toml"))?
    } else if path.is_file() {
        Scene::from_scene_file(&path)?
    } else if bundled.is_file() {
        Scene::from_scene_file(&bundled)?
    } else {
        bail!(
            "no scene {scene:?}: not a file, a directory with scene.toml, or a bundled scene under scenes/ (run from the repository root)"
        );
    };
    for w in &loaded.warnings {
        eprintln!("piaf: warning: {w}");
    }
    Ok(loaded)
}

/// A render to start: the scene, its settings, where it starts from, the capture path.
struct Job {
    scene: Scene,
    settings: RenderSettings,
    state: RenderState,
    out: PathBuf,
}

/// A new render from the command line's settings.
fn new_job(args: &RenderArgs, scene_arg: &str, out: &Path) -> Result<Job> {
    let scene = load_scene(scene_arg, args.camera.as_deref())
        .with_context(|| format!("loading scene {scene_arg}"))?;
    let mut settings = RenderSettings::defaults_for(&scene);
    if let Some(spp) = args.spp {
        settings.spp = spp;
    }
    settings.seed = args.seed;
    settings.width = args.width.unwrap_or(settings.width);
    settings.height = args.height.unwrap_or(settings.height);
    if let Some(d) = args.max_depth {
        settings.path.max_depth = d;
    }
    settings.path.estimator = match args.estimator {
        EstimatorArg::NeeMis => Estimator::NeeMis,
        EstimatorArg::Bsdf => Estimator::BsdfOnly,
    };
    settings.path.light_sampling = match args.light_sampling {
        LightSamplingArg::Every => piaf_tracer::LightSampling::EveryLight,
        LightSamplingArg::One => piaf_tracer::LightSampling::OneByPower,
    };
    settings.clusters = (!args.no_clusters).then_some(ClusterParams {
        max_clusters: args.max_clusters,
        batch: args.batch,
        mu: args.mu,
        phi: args.phi,
        gradient: match args.gradient {
            GradientArg::Absolute => GradientDifference::Absolute,
            GradientArg::Signed => GradientDifference::Signed,
        },
    });
    settings.check()?;
    check_memory(&settings)?;
    let state = RenderState::new(&settings);
    Ok(Job {
        scene,
        settings,
        state,
        out: out.to_path_buf(),
    })
}

/// A render continued from `capture_path`, with every setting from its header.
fn resume_job(args: &RenderArgs, capture_path: &Path) -> Result<Job> {
    let capture = Capture::open(capture_path)?;
    capture
        .verify()
        .with_context(|| format!("{} cannot be resumed", capture_path.display()))?;
    check_memory(
        &piaf_tracer::resume_settings(&capture)
            .with_context(|| format!("{} cannot be resumed", capture_path.display()))?,
    )?;
    let (mut settings, state) = RenderState::from_capture(&capture)
        .with_context(|| format!("{} cannot be resumed", capture_path.display()))?;
    let h = capture.header();
    let scene_arg = args.scene.clone().unwrap_or_else(|| h.scene.name.clone());
    let scene = load_scene(&scene_arg, args.camera.as_deref()).with_context(|| {
        format!(
            "loading scene {scene_arg} to resume {}",
            capture_path.display()
        )
    })?;
    if scene.content_hash != h.scene.content_hash {
        bail!(
            "scene {scene_arg} has changed since {} was rendered (content hash {} now, {} then): resuming would mix two scenes",
            capture_path.display(),
            scene.content_hash,
            h.scene.content_hash
        );
    }
    let c = &scene.camera;
    let then = &h.camera;
    if (c.eye, c.target, c.up, c.fov_y_deg) != (then.eye, then.target, then.up, then.fov_y_deg) {
        bail!(
            "the camera of scene {scene_arg} differs from the one {} was rendered with",
            capture_path.display()
        );
    }
    let done = state.spp_done();
    let Some(target) = args.spp else {
        bail!(
            "--resume needs --spp N, the samples per pixel to reach ({} has {done})",
            capture_path.display()
        );
    };
    if target <= done {
        bail!(
            "{} already has {done} samples per pixel; ask for more than that with --spp",
            capture_path.display()
        );
    }
    settings.spp = target;
    settings.check()?;
    Ok(Job {
        scene,
        settings,
        state,
        out: args
            .out
            .clone()
            .unwrap_or_else(|| capture_path.to_path_buf()),
    })
}

/// The progress bar of a render: samples done of `settings.spp` per pixel.
pub fn tracing_bar(settings: &RenderSettings) -> ProgressBar {
    let pixels = settings.width as u64 * settings.height as u64;
    let bar = ProgressBar::new(settings.spp as u64 * pixels);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} tracing [{bar:30}] {msg} {per_sec} samples, ETA {eta}",
        )
        .expect("a valid progress template")
        .progress_chars("=> "),
    );
    bar
}

/// Refuses, before any allocation, a render that would not fit in the memory this
/// machine has available (Linux's MemAvailable; elsewhere the check is skipped).
pub fn check_memory(settings: &RenderSettings) -> Result<()> {
    let need = settings.memory_estimate();
    if let Some(available) = available_memory()
        && need > available
    {
        bail!(
            "a {} × {} render needs about {:.1} GiB of memory and this machine has {:.1} GiB available; lower the resolution or --max-clusters (docs/limits.md)",
            settings.width,
            settings.height,
            need as f64 / (1u64 << 30) as f64,
            available as f64 / (1u64 << 30) as f64
        );
    }
    Ok(())
}

/// MemAvailable from /proc/meminfo, in bytes.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

pub fn run(args: &RenderArgs) -> Result<()> {
    // Options checked before the scene is loaded or any memory is taken.
    if !(args.exposure.is_finite() && args.exposure > 0.0) {
        bail!("--exposure {} must be a positive number", args.exposure);
    }
    if let Some(out) = args.out.as_ref().or(args.resume.as_ref())
        && out.extension().is_some_and(|e| e == "exr" || e == "png")
    {
        bail!(
            "--out names the capture (e.g. scene.capture); the .exr and .png are written beside it"
        );
    }
    let Job {
        scene,
        settings,
        state,
        out,
    } = match (&args.resume, &args.scene, &args.out) {
        (Some(path), _, _) => resume_job(args, path)?,
        (None, Some(scene), Some(out)) => new_job(args, scene, out)?,
        _ => bail!("give a SCENE and --out, or --resume CAPTURE"),
    };
    let exr_path = out.with_extension("exr");
    let png_path = out.with_extension("png");

    // Ctrl-C once: finish the batch and write what is done. Twice: stop now.
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let cancel = cancel.clone();
        let _ = ctrlc::set_handler(move || {
            if cancel.swap(true, Ordering::SeqCst) {
                eprintln!("\npiaf: interrupted again; stopping without writing");
                std::process::exit(130);
            }
            eprintln!(
                "\npiaf: interrupted; finishing the current batch and writing the samples done (Ctrl-C again to abort)"
            );
        });
    }
    let pixels = settings.width as u64 * settings.height as u64;
    let bar = tracing_bar(&settings);
    let progress = |done: u32, total: u32| {
        bar.set_position(done as u64 * pixels);
        bar.set_message(format!("{done}/{total} spp"));
    };
    let start_spp = state.spp_done();
    bar.set_position(start_spp as u64 * pixels);
    eprintln!(
        "piaf: rendering {} ({} triangles) at {} × {}, {} spp{}, seed {}, {} threads",
        scene.name,
        scene.n_triangles(),
        settings.width,
        settings.height,
        settings.spp,
        if start_spp > 0 {
            format!(" (resuming from {start_spp})")
        } else {
            String::new()
        },
        settings.seed,
        rayon::current_num_threads()
    );
    // A checkpoint that cannot be written is reported and the render goes on: the
    // previous checkpoint stays intact under its name, and the final write reports again.
    let write_checkpoint = |capture: &piaf_format::CaptureData| match capture.write_atomic(&out) {
        Ok(()) => bar.println(format!(
            "piaf: checkpoint: {} spp written to {}",
            capture.header.samples_per_pixel,
            out.display()
        )),
        Err(e) => bar.println(format!("piaf: warning: checkpoint not written: {e}")),
    };
    let control = RenderControl {
        cancel: Some(&cancel),
        progress: Some(&progress),
        checkpoint: args.checkpoint_every.map(|every| Checkpoint {
            every,
            write: &write_checkpoint,
        }),
    };
    let rendered = render_from(&scene, &settings, state, &control)?;
    bar.finish_and_clear();
    if rendered.spp_done == start_spp {
        bail!("interrupted before the first batch finished; nothing written");
    }
    if let Some(capture) = &rendered.capture {
        let mut compact;
        let capture = if args.no_sums {
            compact = capture.clone();
            compact
                .extra_sections
                .retain(|s| s.tag != piaf_format::SUMS_TAG);
            &compact
        } else {
            capture
        };
        capture.write_atomic(&out).context("writing the capture")?;
    }
    let (w, h, image) = (rendered.width, rendered.height, &rendered.image);
    output::write_exr(&exr_path, w, h, image)?;
    output::write_png_preview(&png_path, w, h, image, args.exposure)?;
    let rays_per_s = rendered.n_rays as f64 / rendered.trace_seconds.max(1e-9);
    eprintln!(
        "piaf: {} spp in {:.2} s ({:.3} M samples/s, {:.3} M rays/s){}",
        rendered.spp_done,
        rendered.trace_seconds,
        rendered.spp_done as f64 * pixels as f64 / rendered.trace_seconds.max(1e-9) / 1e6,
        rays_per_s / 1e6,
        if rendered.cancelled {
            format!(" — interrupted: wrote the {} spp done", rendered.spp_done)
        } else {
            String::new()
        }
    );
    if rendered.capture.is_some() {
        eprintln!(
            "piaf: wrote {}, {}, {}",
            out.display(),
            exr_path.display(),
            png_path.display()
        );
    } else {
        eprintln!(
            "piaf: wrote {}, {} (no capture: --no-clusters)",
            exr_path.display(),
            png_path.display()
        );
    }
    Ok(())
}
