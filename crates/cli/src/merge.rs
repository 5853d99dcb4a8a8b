//! `piaf merge`: joins captures of one scene rendered with different seeds into one
//! capture of all their samples (written atomically).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use piaf_format::Capture;
use piaf_tracer::{MergeError, merge_captures};

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Captures of the same scene, camera and settings, each rendered with its own seed.
    #[arg(required = true, num_args = 2..)]
    pub captures: Vec<PathBuf>,
    /// The merged capture to write.
    #[arg(long, short)]
    pub out: PathBuf,
}

pub fn run(args: &MergeArgs) -> Result<()> {
    if args
        .out
        .extension()
        .is_some_and(|e| e == "exr" || e == "png")
    {
        bail!("--out names the merged capture (e.g. merged.capture)");
    }
    let opened: Vec<Capture> = args
        .captures
        .iter()
        .map(|path| {
            let c = Capture::open(path)?;
            c.verify()?;
            Ok(c)
        })
        .collect::<Result<_>>()?;
    let refs: Vec<&Capture> = opened.iter().collect();
    let name = |index: usize| args.captures[index - 1].display().to_string();
    let merged = merge_captures(&refs).map_err(|e| match &e {
        MergeError::Capture { index, source } => {
            anyhow::anyhow!("{} cannot be merged: {source}", name(*index))
        }
        MergeError::Mismatch { index, what } => anyhow::anyhow!(
            "{} is not a render of the same scene and settings as {}: {what}",
            name(*index),
            name(1)
        ),
        _ => anyhow::Error::new(e),
    })?;
    if args
        .out
        .extension()
        .is_some_and(|e| e == "exr" || e == "png")
    {
        bail!("--out names the merged capture (e.g. merged.capture)");
    }
    write(&merged, &args.out)?;
    eprintln!(
        "piaf: merged {} captures ({} spp in all, seeds {}) into {}",
        opened.len(),
        merged.header.samples_per_pixel,
        merged
            .header
            .metadata
            .get("merged seeds")
            .map_or("?", String::as_str),
        args.out.display()
    );
    Ok(())
}

fn write(data: &piaf_format::CaptureData, out: &Path) -> Result<()> {
    data.write_atomic(out)
        .with_context(|| format!("writing the merged capture {}", out.display()))
}
