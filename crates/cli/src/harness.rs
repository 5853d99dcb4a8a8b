//! `piaf eval` and `piaf reference`: arguments for the harness (`piaf-eval`, through the
//! `piaf` library), its log on standard error.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use piaf::{EvalOptions, ReferenceRequest};

use crate::print::{ErrLog, print_stdout};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A few minutes instead of about half an hour: 64 × 64 images, 1–16 spp,
    /// 256-spp references.
    #[arg(long)]
    pub quick: bool,
    /// Only the suite of failure cases (few samples, caustics, fireflies, hard shadows,
    /// glossy, black textures, indirect light): writes stability.md and stability.json.
    #[arg(long)]
    pub stability: bool,
    /// Scenes to evaluate, comma-separated (default: every bundled scene).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<String>>,
    /// Directory for results.md (or stability.md); charts and crops go to its results/
    /// folder. `--out docs` regenerates the committed pages.
    #[arg(long, default_value_os_t = EvalOptions::default().out)]
    pub out: PathBuf,
    /// The Poisson filter's mixing: binned (the default's), consistent or paper, to
    /// measure another than the default's; the pages then name it.
    #[arg(long, default_value_t = piaf::mixing_name(EvalOptions::default().mixing).to_string())]
    pub mixing: String,
}

/// A wall time for a person: seconds under a minute (a run on cached references can
/// take a few), else minutes.
fn duration(seconds: f64) -> String {
    if seconds < 60.0 {
        format!("{seconds:.1} s")
    } else {
        format!("{:.1} min", seconds / 60.0)
    }
}

pub fn run_eval(args: &EvalArgs) -> Result<()> {
    let log = ErrLog::default();
    let start = Instant::now();
    let mixing = piaf::mixing_from_name(&args.mixing, None)?;
    if args.stability {
        let (page, _) = piaf::stability(args.quick, mixing, &args.out, &log)?;
        eprintln!(
            "piaf: wrote {} in {}",
            page.display(),
            duration(start.elapsed().as_secs_f64())
        );
        return Ok(());
    }
    let options = EvalOptions {
        quick: args.quick,
        scenes: args
            .scenes
            .clone()
            .unwrap_or_else(|| EvalOptions::default().scenes),
        out: args.out.clone(),
        mixing,
    };
    let page = piaf::eval(&options, &log)?;
    eprintln!(
        "piaf: wrote {} and {} in {}",
        page.display(),
        args.out.join("results").display(),
        duration(start.elapsed().as_secs_f64())
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct ReferenceArgs {
    /// A bundled scene name, a scene.toml or its directory, or an OBJ with --camera.
    pub scene: String,
    #[arg(long)]
    pub camera: Option<PathBuf>,
    #[arg(long, default_value_t = ReferenceRequest::new("").spp)]
    pub spp: u32,
    /// Override the scene's image width.
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the scene's image height.
    #[arg(long)]
    pub height: Option<u32>,
    /// The seed; differs from the default render seed so that a reference never shares
    /// samples with the renders it measures.
    #[arg(long, default_value_t = ReferenceRequest::new("").seed)]
    pub seed: u64,
    /// Also copy the reference EXR here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run_reference(args: &ReferenceArgs) -> Result<()> {
    let request = ReferenceRequest {
        scene: args.scene.clone(),
        camera: args.camera.clone(),
        spp: args.spp,
        width: args.width,
        height: args.height,
        seed: args.seed,
        out: args.out.clone(),
    };
    let (exr, record) = piaf::reference(&request, &ErrLog::default())?;
    eprintln!(
        "piaf: reference {} ({} spp, traced in {:.1} s)",
        exr.display(),
        record.spp,
        record.seconds
    );
    print_stdout(&format!("{}\n", exr.display()))
}
