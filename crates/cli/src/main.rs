//! `piaf`, the command line: parses arguments, opens files, reports progress and errors,
//! and calls the library crates. It holds no algorithm of its own.
//!
//! Exit codes: 0 success; 1 the command failed on its input or environment (a damaged or
//! missing file, an unsupported version, a refused comparison); 2 a usage error (clap);
//! 101 an internal bug (a panic).

mod compare;
mod eval;
mod filter;
mod inspect;
mod merge;
mod metrics;
mod output;
mod reference;
mod render;
mod stability;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Render Monte Carlo images once, denoise them many times.
#[derive(Parser, Debug)]
#[command(name = "piaf", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a scene: write its capture, the path-traced image (EXR) and a PNG preview.
    Render(render::RenderArgs),
    /// Chart error against time for every method on the bundled scenes (docs/results.md).
    Eval(eval::EvalArgs),
    /// Render (or find cached) a converged reference image of a scene by path tracing.
    Reference(reference::ReferenceArgs),
    /// Merge captures of one scene rendered with different seeds into one capture.
    Merge(merge::MergeArgs),
    /// Remove noise and filter a capture into an image (the capture file is never modified).
    Filter(filter::FilterArgs),
    /// Run noise removal and write a new capture with the outlier bits set.
    Reject(filter::RejectArgs),
    /// Try several noise removal settings from one mapping: images, a contact sheet, a table.
    Sweep(filter::SweepArgs),
    /// Show a capture's header, section table and cluster statistics (the paper's Table 2).
    Inspect {
        /// The capture file.
        capture: PathBuf,
        /// Also check every section checksum and every invariant (reads the whole file).
        #[arg(long)]
        verify: bool,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Error metrics of an image against a reference: relMSE, SMAPE, PSNR, SSIM, FLIP.
    Metrics {
        /// The image to measure (EXR, linear).
        test: PathBuf,
        /// The reference (EXR, linear), of the same size.
        reference: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Compare two captures: header differences, per-layer clusters and energy, and the
    /// per-pixel difference of their path-traced images.
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        default_hook(info);
        eprintln!("piaf: internal error (a bug in piaf, not in your input); please report it");
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render::run(&args),
        Command::Merge(args) => merge::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Reference(args) => reference::run(&args),
        Command::Filter(args) => filter::run_filter(&args),
        Command::Reject(args) => filter::run_reject(&args),
        Command::Sweep(args) => filter::run_sweep(&args),
        Command::Inspect {
            capture,
            verify,
            json,
        } => inspect::run(&capture, verify, json),
        Command::Compare { a, b, json } => compare::run(&a, &b, json),
        Command::Metrics {
            test,
            reference,
            json,
        } => metrics::run(&test, &reference, json),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("piaf: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
