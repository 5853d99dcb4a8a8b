//! `piaf`, the command line: parses arguments, calls the `piaf` library, shows progress
//! and prints what it returns. It holds no algorithm, no default and no file logic of
//! its own.
//!
//! Exit codes: 0 success; 1 the command failed on its input or environment (a damaged or
//! missing file, an unsupported version, a refused comparison, an output that cannot be
//! written); 2 a usage error (clap's, or a value out of its range, options that do not go
//! together, an output named like another kind of file); 130 a render stopped by Ctrl-C
//! (the samples done are written); 101 an internal bug (a panic).

mod compare;
mod filter;
mod harness;
mod inspect;
mod print;
mod render;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Render Monte Carlo images once, denoise them many times.
#[derive(Parser, Debug)]
#[command(name = "piaf", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Read captures into memory instead of mapping them: safe when another program
    /// might truncate a capture while piaf reads it (formats/capture.md).
    #[arg(long, global = true)]
    in_memory: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// List the bundled scenes (they are embedded: they render from any folder).
    Scenes,
    /// Render a scene: write its capture, the path-traced image (EXR) and a PNG preview.
    Render(render::RenderArgs),
    /// Chart error against time for every method on the bundled scenes (docs/results.md).
    Eval(harness::EvalArgs),
    /// Render (or find cached) a converged reference image of a scene by path tracing.
    Reference(harness::ReferenceArgs),
    /// Merge captures of one scene rendered with different seeds into one capture.
    Merge {
        /// Captures of the same scene, camera and settings, each rendered with its own seed.
        #[arg(required = true, num_args = 2..)]
        captures: Vec<PathBuf>,
        /// The merged capture to write.
        #[arg(long, short)]
        out: PathBuf,
    },
    /// Remove noise and filter a capture into an image (the capture file is never modified).
    Filter(filter::FilterArgs),
    /// Put the bands of `piaf filter --rows` together into the whole filtered image.
    Stitch(filter::StitchArgs),
    /// Run noise removal and write a new capture with the outlier bits set.
    Reject(filter::RejectArgs),
    /// Try several noise removal settings from one mapping: images, a contact sheet, a table.
    Sweep(filter::SweepArgs),
    /// Write a capture's buffers as one EXR with named channels (the path-traced image,
    /// each layer's R and I, texture, clusters and outliers, emission, albedo, normal,
    /// depth, samples), as tev, Nuke and Blender read them; or one RGB buffer as PFM.
    Export {
        /// The capture file.
        capture: PathBuf,
        /// The image to write: .exr (every buffer) or .pfm (one RGB buffer).
        #[arg(long, short)]
        out: PathBuf,
        /// Only these channel groups, comma-separated (e.g. beauty,normal,direct_radiance).
        #[arg(long, value_delimiter = ',')]
        layer: Vec<String>,
    },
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
        /// Also write the per-pixel HDR-FLIP map here, false-coloured (PNG), with a colour
        /// bar under it from 0 (left) to 1 (right).
        #[arg(long, value_name = "PNG")]
        error_map: Option<PathBuf>,
    },
    /// Compress a capture into an archive (formats/archive.md), a fraction of its size;
    /// every command that reads a capture reads it too. Lossless unless --precision f16.
    Archive {
        /// The capture (or an archive) to archive.
        capture: PathBuf,
        /// The archive to write (e.g. scene.piafz).
        #[arg(long, short)]
        out: PathBuf,
        /// Keep the SUMS section, which resuming and merging need (filtering does not).
        #[arg(long)]
        keep_sums: bool,
        /// exact (every bit), or f16: cluster sums and bounds rounded to half
        /// precision's 11 significant bits (the archive records the largest error).
        #[arg(long, value_parser = ["exact", "f16"], default_value = piaf::Precision::default().name())]
        precision: String,
        /// zstd level, 1..=22: higher is smaller and slower to archive (not to read).
        #[arg(long, default_value_t = piaf::ArchiveOptions::default().level)]
        level: i32,
        /// Then filter the capture and the archive with the default settings and print
        /// the relMSE between the two images (0 when lossless).
        #[arg(long)]
        check: bool,
    },
    /// Decode an archive back into its capture (bit for bit, when it is lossless).
    Unarchive {
        /// The archive.
        archive: PathBuf,
        /// The capture to write.
        #[arg(long, short)]
        out: PathBuf,
    },
    /// Compare two captures: header differences, per-layer clusters and energy, and the
    /// per-pixel difference of their path-traced images.
    Compare {
        /// The first capture.
        a: PathBuf,
        /// The second capture, of the same image size.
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
    let read = if cli.in_memory {
        piaf::ReadMode::InMemory
    } else {
        piaf::ReadMode::Mapped
    };
    let result = match cli.command {
        Command::Scenes => scenes(),
        Command::Render(args) => match render::run(&args, read) {
            Ok(true) => return ExitCode::from(130),
            other => other.map(drop),
        },
        Command::Merge { captures, out } => merge(&captures, &out, read),
        Command::Eval(args) => harness::run_eval(&args),
        Command::Reference(args) => harness::run_reference(&args),
        Command::Filter(args) => filter::run_filter(&args, read),
        Command::Stitch(args) => filter::run_stitch(&args, read),
        Command::Reject(args) => filter::run_reject(&args, read),
        Command::Sweep(args) => filter::run_sweep(&args, read),
        Command::Inspect {
            capture,
            verify,
            json,
        } => inspect::run(&capture, verify, json, read),
        Command::Export {
            capture,
            out,
            layer,
        } => export(&capture, &out, &layer, read),
        Command::Compare { a, b, json } => compare::run(&a, &b, json, read),
        Command::Archive {
            capture,
            out,
            keep_sums,
            precision,
            level,
            check,
        } => archive(&capture, &out, keep_sums, &precision, level, check, read),
        Command::Unarchive { archive, out } => unarchive(&archive, &out),
        Command::Metrics {
            test,
            reference,
            json,
            error_map,
        } => metrics(&test, &reference, json, error_map.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("piaf: error: {e:#}");
            match e.downcast_ref::<piaf::Error>().map(piaf::Error::kind) {
                Some(piaf::ErrorKind::Parameter) => ExitCode::from(2),
                Some(piaf::ErrorKind::Interrupted) => ExitCode::from(130),
                _ => ExitCode::from(1),
            }
        }
    }
}

fn merge(captures: &[PathBuf], out: &std::path::Path, read: piaf::ReadMode) -> anyhow::Result<()> {
    let paths: Vec<&std::path::Path> = captures.iter().map(PathBuf::as_path).collect();
    let merged = piaf::merge(&paths, out, read)?;
    eprintln!(
        "piaf: merged {} captures ({} spp in all, seeds {}) into {}",
        merged.n_captures,
        merged.spp,
        merged.seeds,
        out.display()
    );
    Ok(())
}

fn metrics(
    test: &std::path::Path,
    reference: &std::path::Path,
    json: bool,
    error_map: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let m = piaf::measure(test, reference)?;
    if let Some(out) = error_map {
        piaf::write_error_map(test, reference, out)?;
        eprintln!("piaf: wrote the FLIP error map {}", out.display());
    }
    if json {
        return print::print_stdout(&format!("{}\n", serde_json::to_string_pretty(&m)?));
    }
    let (w, h, e) = (m.width, m.height, &m.metrics);
    let mut text = format!(
        "test       {}\nreference  {} ({w} × {h})\nrelMSE     {:.6}   (ε = 0.01)\nSMAPE      {:.6}\nPSNR       {:.3} dB (displayed image)\nSSIM       {:.6}   (displayed luma)\nFLIP       {:.6}   (HDR-FLIP, mean)\n",
        m.test, m.reference, e.rel_mse, e.smape, e.psnr_db, e.ssim, e.flip
    );
    let bad = m.non_finite_or_negative_values;
    if bad > 0 {
        text += &format!("warning    {bad} non-finite or negative values in the test image\n");
    }
    print::print_stdout(&text)
}

fn export(
    capture: &std::path::Path,
    out: &std::path::Path,
    layers: &[String],
    read: piaf::ReadMode,
) -> anyhow::Result<()> {
    let exported = piaf::export(capture, out, layers, read)?;
    eprintln!(
        "piaf: wrote {} ({})",
        out.display(),
        exported.groups.join(", ")
    );
    Ok(())
}

fn archive(
    capture: &std::path::Path,
    out: &std::path::Path,
    keep_sums: bool,
    precision: &str,
    level: i32,
    check: bool,
    read: piaf::ReadMode,
) -> anyhow::Result<()> {
    let options = piaf::ArchiveOptions {
        keep_sums,
        precision: piaf::precision_from_name(precision)?,
        level,
    };
    let a = piaf::archive(capture, out, &options, read)?;
    let s = &a.summary;
    let mut what = vec![s.precision.name().to_string()];
    if s.sections_left_out {
        what.push("SUMS left out".into());
    }
    if s.loss.values_rounded > 0 {
        what.push(format!(
            "{} cluster values rounded, largest relative error {:.2e}",
            s.loss.values_rounded, s.loss.max_relative_error
        ));
    }
    eprintln!(
        "piaf: wrote {}: {} bytes of a {}-byte capture ({:.1} B/px, {:.1} %; {}); archived in {:.2} s, checked in {:.2} s",
        out.display(),
        s.archive_len,
        a.capture_bytes,
        a.bytes_per_pixel(),
        100.0 * s.archive_len as f64 / a.capture_bytes as f64,
        what.join(", "),
        a.encode_seconds,
        a.check_seconds
    );
    if check {
        let c = piaf::check_archive(capture, out, read)?;
        print::print_stdout(&format!(
            "the default filter's image of the archive against the capture's: relMSE {:.3e}, largest relative difference {:.3e}{}\n",
            c.rel_mse,
            c.max_relative_difference,
            if c.identical {
                " (identical bit for bit)"
            } else {
                ""
            }
        ))?;
    }
    Ok(())
}

fn unarchive(archive: &std::path::Path, out: &std::path::Path) -> anyhow::Result<()> {
    let u = piaf::unarchive(archive, out)?;
    eprintln!(
        "piaf: wrote {} ({} bytes, {}) from {} in {:.2} s",
        out.display(),
        u.summary.capture_len,
        u.summary.precision.name(),
        archive.display(),
        u.seconds
    );
    Ok(())
}

fn scenes() -> anyhow::Result<()> {
    let text: String = piaf::bundled_scenes()
        .iter()
        .map(|s| format!("{:<10} {}\n", s.name, s.description))
        .collect();
    print::print_stdout(&text)
}
