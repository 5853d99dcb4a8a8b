//! `piaf render`: loads a scene (a bundled name, a `scene.toml`, or an OBJ with
//! `--camera`), traces it with a progress bar, and writes the capture, the path-traced
//! image as EXR and a PNG preview, all atomically. Ctrl-C finishes the current batch and
//! writes a valid capture of the samples done.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Result;
use clap::{Args, ValueEnum};
use piaf::{
    ClusterParams, Estimator, GradientDifference, LightSampling, RenderRequest, Sampler, Writing,
};

use crate::print::tracing_bar;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum EstimatorArg {
    /// Next event estimation + BSDF sampling with MIS.
    NeeMis,
    /// BSDF sampling only (for cross-checks).
    Bsdf,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SamplerArg {
    /// Independent uniform numbers (the default).
    Independent,
    /// Owen-scrambled Sobol, seeded per pixel.
    Sobol,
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
    /// |Δ_a − Δ_b|.
    Absolute,
    /// Δ_a − Δ_b, as the paper writes it.
    Signed,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// A bundled scene name (`cornell`, `spheres`, `bars`, `water`: `piaf scenes`; they
    /// are embedded and render from any folder), a scene.toml or its directory, a glTF
    /// 2.0 file (.gltf or .glb, as Blender exports; --camera optional), or an OBJ file
    /// (then --camera is required). With --resume, defaults to
    /// the bundled scene the capture names.
    #[arg(required_unless_present = "resume")]
    pub scene: Option<String>,
    /// camera.json for an OBJ scene (required) or a glTF scene (its keys replace the
    /// file's camera, e.g. only "width" and "height").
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
        "seed", "width", "height", "max_depth", "rr_depth", "mu", "phi", "max_clusters", "batch",
        "gradient", "no_clusters", "estimator", "light_sampling", "sampler",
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
    /// The seed of the random numbers: renders of one scene with different seeds can be
    /// merged (`piaf merge`).
    #[arg(long, default_value_t = RenderRequest::new("", "").seed)]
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
    /// Russian roulette starts after this many bounces (default: 3; Mitsuba's is 5).
    #[arg(long)]
    pub rr_depth: Option<u32>,
    /// Luminance similarity µ of the clustering, a fraction.
    #[arg(long, default_value_t = ClusterParams::paper().mu)]
    pub mu: f32,
    /// Weight φ of the gradient change in the merge score.
    #[arg(long, default_value_t = ClusterParams::paper().phi)]
    pub phi: f32,
    /// Clusters kept per pixel per layer.
    #[arg(long, default_value_t = ClusterParams::paper().max_clusters)]
    pub max_clusters: usize,
    /// Samples per pixel between cluster merges.
    #[arg(long, default_value_t = ClusterParams::paper().batch)]
    pub batch: usize,
    /// How the merge score compares gradients (docs/algorithm.md §2).
    #[arg(long, value_enum, default_value_t = GradientArg::Absolute)]
    pub gradient: GradientArg,
    /// Trace without clustering and write no capture (for benchmarks only).
    #[arg(long)]
    pub no_clusters: bool,
    /// How paths find light.
    #[arg(long, value_enum, default_value_t = EstimatorArg::NeeMis)]
    pub estimator: EstimatorArg,
    /// How next event estimation picks lights.
    #[arg(long, value_enum, default_value_t = LightSamplingArg::One)]
    pub light_sampling: LightSamplingArg,
    /// How samples draw their numbers: independent (the default; a pixel's band counts
    /// are then multinomial, as the filter's weights assume) or Owen-scrambled Sobol
    /// (stratified within each pixel).
    #[arg(long, value_enum, default_value_t = SamplerArg::Independent)]
    pub sampler: SamplerArg,
    /// Exposure of the PNG preview.
    #[arg(long, default_value_t = Writing::default().exposure)]
    pub exposure: f32,
}

impl RenderArgs {
    fn writing(&self) -> Writing {
        Writing {
            checkpoint_every: self.checkpoint_every,
            keep_sums: !self.no_sums,
            exposure: self.exposure,
        }
    }

    /// The library's request for a new render of `scene` into `out`.
    fn request(&self, scene: &str, out: &std::path::Path) -> RenderRequest {
        RenderRequest {
            camera: self.camera.clone(),
            spp: self.spp,
            seed: self.seed,
            width: self.width,
            height: self.height,
            max_depth: self.max_depth,
            rr_depth: self.rr_depth,
            clusters: (!self.no_clusters).then_some(ClusterParams {
                max_clusters: self.max_clusters,
                batch: self.batch,
                mu: self.mu,
                phi: self.phi,
                gradient: match self.gradient {
                    GradientArg::Absolute => GradientDifference::Absolute,
                    GradientArg::Signed => GradientDifference::Signed,
                },
            }),
            estimator: match self.estimator {
                EstimatorArg::NeeMis => Estimator::NeeMis,
                EstimatorArg::Bsdf => Estimator::BsdfOnly,
            },
            light_sampling: match self.light_sampling {
                LightSamplingArg::Every => LightSampling::EveryLight,
                LightSamplingArg::One => LightSampling::OneByPower,
            },
            sampler: match self.sampler {
                SamplerArg::Independent => Sampler::Independent,
                SamplerArg::Sobol => Sampler::Sobol,
            },
            writing: self.writing(),
            ..RenderRequest::new(scene, out)
        }
    }
}

/// Renders; `Ok(true)` when Ctrl-C stopped it (the samples done were written).
pub fn run(args: &RenderArgs, read: piaf::ReadMode) -> Result<bool> {
    let job = match (&args.resume, &args.scene, &args.out) {
        (Some(path), _, _) => piaf::prepare_resume(&piaf::ResumeRequest {
            capture: path.clone(),
            scene: args.scene.clone(),
            camera: args.camera.clone(),
            out: args.out.clone(),
            spp: args.spp,
            writing: args.writing(),
            read,
        })?,
        (None, Some(scene), Some(out)) => piaf::prepare_render(&args.request(scene, out))?,
        _ => {
            return Err(
                piaf::Error::parameter("give a SCENE and --out, or --resume CAPTURE").into(),
            );
        }
    };
    for w in &job.scene.warnings {
        eprintln!("piaf: warning: {w}");
    }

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
    let settings = &job.settings;
    let pixels = settings.width as u64 * settings.height as u64;
    let bar = tracing_bar(settings.spp as u64 * pixels);
    let progress = |done: u32, total: u32| {
        bar.set_position(done as u64 * pixels);
        bar.set_message(format!("{done}/{total} spp"));
    };
    let start_spp = job.start_spp();
    bar.set_position(start_spp as u64 * pixels);
    eprintln!(
        "piaf: rendering {} ({} triangles) at {} × {}, {} spp{}, seed {}, {} threads",
        job.scene.name,
        job.scene.n_triangles(),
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
    let paths = job.paths.clone();
    // A checkpoint that cannot be written is reported and the render goes on: the
    // previous checkpoint stays intact under its name, and the final write reports again.
    let checkpoint = |written: piaf::Result<u32>| match written {
        Ok(spp) => bar.println(format!(
            "piaf: checkpoint: {spp} spp written to {}",
            paths.capture.display()
        )),
        Err(e) => bar.println(format!("piaf: warning: {e}")),
    };
    let observer = piaf::RenderObserver {
        cancel: Some(&cancel),
        progress: Some(&progress),
        checkpoint: Some(&checkpoint),
    };
    let rendered = job.run(&observer);
    bar.finish_and_clear();
    let rendered = rendered?;
    let seconds = rendered.trace_seconds.max(1e-9);
    eprintln!(
        "piaf: {} spp in {:.2} s ({:.3} M samples/s, {:.3} M rays/s){}",
        rendered.spp_done,
        rendered.trace_seconds,
        rendered.spp_done as f64 * rendered.pixels as f64 / seconds / 1e6,
        rendered.n_rays as f64 / seconds / 1e6,
        if rendered.cancelled {
            format!(" — interrupted: wrote the {} spp done", rendered.spp_done)
        } else {
            String::new()
        }
    );
    if rendered.wrote_capture {
        eprintln!(
            "piaf: wrote {}, {}, {}",
            paths.capture.display(),
            paths.exr.display(),
            paths.png.display()
        );
    } else {
        eprintln!(
            "piaf: wrote {}, {} (no capture: --no-clusters)",
            paths.exr.display(),
            paths.png.display()
        );
    }
    Ok(rendered.cancelled)
}
