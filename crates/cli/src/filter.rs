//! `piaf filter`, `piaf reject` and `piaf sweep`: noise removal and filtering of a
//! capture (or OIDN on its image), retuned after the render. Captures are opened
//! copy-on-write, so the file on disk is never modified (only `reject --in-place`
//! replaces it, atomically, by rename).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use piaf_filter::{EnergyParams, FilterParams, Method, Mixing};
use piaf_format::Capture;
use piaf_rejection::RejectionParams;

use crate::output;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// The illumination-aware Poisson filter.
    Poisson,
    /// The paper's baseline: a cross-bilateral filter on the radiance.
    CrossBilateral,
    /// Intel Open Image Denoise on the path-traced image, with the capture's albedo and
    /// normal; with --density, on the image without the clusters noise removal flagged.
    /// Needs a piaf built with the `oidn` feature.
    Oidn,
    /// The path-traced image, unfiltered.
    None,
}

/// `--mixing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MixingArg {
    /// One similarity weight per window pixel for all its bands (consistent).
    Consistent,
    /// The paper's reading: each band by its Poisson-weighted count in the window.
    Paper,
}

impl MethodArg {
    /// The filter of `piaf_filter`, or `None` for OIDN, which is not ours.
    fn method(self) -> Option<Method> {
        match self {
            MethodArg::Poisson => Some(Method::Poisson),
            MethodArg::CrossBilateral => Some(Method::CrossBilateral),
            MethodArg::Oidn => None,
            MethodArg::None => Some(Method::None),
        }
    }

    /// Whether noise removal runs in front of it (unless --no-rejection).
    fn uses_rejection(self) -> bool {
        matches!(self, MethodArg::Poisson | MethodArg::Oidn)
    }
}

#[derive(Debug, Args)]
pub struct FilterArgs {
    pub capture: PathBuf,
    /// The filtered image (EXR).
    #[arg(long, short)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = MethodArg::Poisson)]
    pub method: MethodArg,
    /// Window width σ in pixels (odd).
    #[arg(long, default_value_t = 11)]
    pub sigma: u32,
    /// Luminance similarity µ, a fraction.
    #[arg(long, default_value_t = 0.5)]
    pub mu: f32,
    /// Density threshold d of the noise removal [default: 4]. With --method oidn, noise
    /// removal runs only when this is given: OIDN alone measured better overall
    /// (docs/filter.md, "Noise removal in front of OIDN").
    #[arg(long, conflicts_with = "no_rejection")]
    pub density: Option<u32>,
    /// How the filtered luminance bands are mixed: `consistent` (the default, whose
    /// error falls as the sample count grows) or `paper` (the paper's reading, to
    /// reproduce its results); docs/filter.md.
    #[arg(long, value_enum, default_value_t = MixingArg::Consistent)]
    pub mixing: MixingArg,
    /// Mix the filtered luminance bands by p's own sample counts, shrunk toward the
    /// window's by a prior worth τ samples (docs/filter.md); replaces --mixing.
    #[arg(long, value_name = "TAU", conflicts_with = "mixing")]
    pub mixture_prior: Option<f32>,
    /// Filter without noise removal.
    #[arg(long)]
    pub no_rejection: bool,
    /// Drop the energy of the rejected clusters instead of spreading it back over the
    /// image (docs/filter.md, "Keeping the energy noise removal drops").
    #[arg(long, conflicts_with = "no_rejection")]
    pub no_energy_keep: bool,
    /// Also write a tone-mapped PNG preview here.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Exposure of the PNG preview.
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f32,
}

/// Opens a capture copy-on-write and verifies every checksum and invariant first: a
/// damaged capture gets a clear error instead of a filtered image of garbage. Verifying
/// reads the file once, a small cost next to filtering it.
fn open_verified(path: &std::path::Path) -> Result<Capture> {
    let capture = Capture::open_copy_on_write(path).context("opening the capture")?;
    capture.verify().context("verifying the capture")?;
    Ok(capture)
}

fn rejection_params(density: u32, mu: f32, sigma: u32) -> Result<RejectionParams> {
    let p = RejectionParams {
        density,
        mu,
        window_px: sigma,
    };
    p.check()?;
    Ok(p)
}

fn filter_params(mu: f32, sigma: u32) -> Result<FilterParams> {
    let p = FilterParams {
        mu,
        ..FilterParams::with_window(sigma)
    };
    p.check()?;
    Ok(p)
}

fn check_exposure(exposure: f32) -> Result<()> {
    if !(exposure.is_finite() && exposure > 0.0) {
        bail!("--exposure {exposure} must be a positive number");
    }
    Ok(())
}

pub fn run_filter(a: &FilterArgs) -> Result<()> {
    // Every parameter is checked before any work.
    if a.method == MethodArg::Oidn && !piaf_eval::peers::OIDN_AVAILABLE {
        bail!(
            "--method oidn: this piaf was built without the `oidn` feature; build it with `cargo build --release -p piaf-cli --features piaf-eval/oidn` after the README's set-up, which installs the OIDN library"
        );
    }
    let rejection = match (a.no_rejection, a.method, a.density) {
        (true, _, _) | (false, MethodArg::Oidn, None) => None,
        (false, _, density) => Some(rejection_params(
            density.unwrap_or(RejectionParams::paper().density),
            a.mu,
            a.sigma,
        )?),
    };
    let mixing = match (a.mixture_prior, a.mixing) {
        (Some(tau), _) => Mixing::Prior(tau),
        (None, MixingArg::Consistent) => Mixing::Consistent,
        (None, MixingArg::Paper) => Mixing::Paper,
    };
    let params = FilterParams {
        mixing,
        ..filter_params(a.mu, a.sigma)?
    };
    params.check()?;
    check_exposure(a.exposure)?;
    if a.out.extension().is_none_or(|e| e != "exr") {
        bail!("--out {} must name an .exr file", a.out.display());
    }
    let mut capture = open_verified(&a.capture)?;
    let start = Instant::now();
    match &rejection {
        Some(r) if a.method.uses_rejection() => {
            let report = piaf_rejection::reject(&mut capture, r)?;
            eprintln!(
                "piaf: noise removal (d = {}, µ = {}, σ = {}): {} of {} samples flagged ({:.3} %), {:.3} s",
                r.density,
                r.mu,
                r.window_px,
                report.n_outlier_samples,
                report.n_samples,
                100.0 * report.sample_share(),
                start.elapsed().as_secs_f64()
            );
        }
        _ => piaf_rejection::clear(&mut capture)?,
    }
    let t = Instant::now();
    let h = capture.header();
    let (image, what) = match a.method.method() {
        Some(method) => {
            let mut image = piaf_filter::filter(&capture, method, &params)?;
            if rejection.is_some() && a.method == MethodArg::Poisson && !a.no_energy_keep {
                let r = piaf_filter::keep_energy(&capture, &mut image, &EnergyParams::default())?;
                eprintln!(
                    "piaf: energy keep: mean luminance {:.5} of the outliers spread back ({:.0} % locally)",
                    (r.restored_local + r.restored_wide) / image.len().max(1) as f64,
                    100.0 * r.restored_local / r.rejected.max(f64::MIN_POSITIVE)
                );
            }
            let mixing = match (a.method, params.mixing) {
                (MethodArg::Poisson, Mixing::Prior(tau)) => format!(", mixture prior τ = {tau}"),
                (MethodArg::Poisson, m) => format!(", {m:?} mixing").to_lowercase(),
                _ => String::new(),
            };
            let what = format!(
                "{:?} filter (σ = {}, µ = {}{mixing})",
                a.method, a.sigma, a.mu
            );
            (image, what)
        }
        None => {
            // Without noise removal the image without outliers would be the
            // path-traced image to rounding; the capture holds the exact one.
            let (color, input) = if rejection.is_some() {
                (
                    piaf_filter::image_without_outliers(&capture),
                    "the image without outliers",
                )
            } else {
                (capture.radiance().to_vec(), "the path-traced image")
            };
            let albedo = piaf_filter::albedo(&capture);
            let (w, ht) = (h.width as usize, h.height as usize);
            let mut image =
                piaf_eval::peers::oidn_denoise(w, ht, &color, &albedo, capture.normal())
                    .map_err(anyhow::Error::msg)?;
            if rejection.is_some() && !a.no_energy_keep {
                piaf_filter::keep_energy(&capture, &mut image, &EnergyParams::default())?;
            }
            (image, format!("OIDN on {input}"))
        }
    };
    let filter_s = t.elapsed().as_secs_f64();
    output::write_exr(&a.out, h.width, h.height, &image)?;
    if let Some(png) = &a.png {
        output::write_png_preview(png, h.width, h.height, &image, a.exposure)?;
    }
    eprintln!("piaf: {what} in {filter_s:.3} s; wrote {}", a.out.display());
    Ok(())
}

#[derive(Debug, Args)]
pub struct RejectArgs {
    pub capture: PathBuf,
    /// Density threshold d.
    #[arg(long, default_value_t = 4)]
    pub density: u32,
    #[arg(long, default_value_t = 0.5)]
    pub mu: f32,
    #[arg(long, default_value_t = 11)]
    pub sigma: u32,
    /// The new capture, with outlier bits set.
    #[arg(
        long,
        short,
        required_unless_present = "in_place",
        conflicts_with = "in_place"
    )]
    pub out: Option<PathBuf>,
    /// Replace CAPTURE itself (atomically, by writing a new file and renaming it).
    #[arg(long)]
    pub in_place: bool,
}

pub fn run_reject(a: &RejectArgs) -> Result<()> {
    let params = rejection_params(a.density, a.mu, a.sigma)?;
    let out = if a.in_place {
        a.capture.clone()
    } else {
        a.out.clone().expect("clap requires --out or --in-place")
    };
    let mut capture = open_verified(&a.capture)?;
    let start = Instant::now();
    let report = piaf_rejection::reject(&mut capture, &params)?;
    let mut header = capture.header().clone();
    header
        .metadata
        .insert("rejection.density".into(), params.density.to_string());
    header
        .metadata
        .insert("rejection.mu".into(), params.mu.to_string());
    header
        .metadata
        .insert("rejection.sigma".into(), params.window_px.to_string());
    header.timings.push(piaf_format::StageTiming {
        stage: "rejection".into(),
        seconds: start.elapsed().as_secs_f64(),
    });
    // Writing goes to a new file renamed over `out`; the mapping of the old file stays valid.
    capture
        .write_atomic(&out, &header)
        .context("writing the capture")?;
    eprintln!(
        "piaf: {} of {} samples ({:.3} %), {} of {} clusters flagged; wrote {}",
        report.n_outlier_samples,
        report.n_samples,
        100.0 * report.sample_share(),
        report.n_outlier_clusters,
        report.n_clusters,
        out.display()
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    pub capture: PathBuf,
    /// Density thresholds d to try, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16")]
    pub density: Vec<u32>,
    /// Window widths σ to try, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "11")]
    pub sigma: Vec<u32>,
    #[arg(long, default_value_t = 0.5)]
    pub mu: f32,
    /// A reference image (EXR) to measure relMSE against.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Directory for the images, the contact sheet and the table.
    #[arg(long, short)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 1.0)]
    pub exposure: f32,
}

pub fn run_sweep(a: &SweepArgs) -> Result<()> {
    let mut settings = Vec::new();
    for &sigma in &a.sigma {
        filter_params(a.mu, sigma)?;
        for &d in &a.density {
            settings.push(rejection_params(d, a.mu, sigma)?);
        }
    }
    if settings.is_empty() {
        bail!("nothing to sweep: give --density and --sigma values");
    }
    check_exposure(a.exposure)?;
    let mut capture = open_verified(&a.capture)?;
    let (w, h) = (capture.header().width, capture.header().height);
    let reference = match &a.reference {
        Some(path) => {
            let (rw, rh, px) = output::read_exr(path)?;
            if (rw, rh) != (w, h) {
                bail!(
                    "reference {} is {rw} × {rh}, the capture {w} × {h}",
                    path.display()
                );
            }
            Some(px)
        }
        None => None,
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let trace_s: f64 = capture
        .header()
        .timings
        .iter()
        .filter(|t| t.stage == "trace")
        .map(|t| t.seconds)
        .sum();
    let mut table = String::from(
        "| d | σ | outlier samples | rejection s | filter s | total s | share of render | relMSE |\n|---|---|---|---|---|---|---|---|\n",
    );
    let mut csv = String::from(
        "density,sigma,outlier_sample_share,rejection_s,filter_s,total_s,share_of_render,rel_mse\n",
    );
    let mut previews = Vec::new();
    let bar = indicatif::ProgressBar::new(settings.len() as u64);
    for r in &settings {
        let t0 = Instant::now();
        let report = piaf_rejection::reject(&mut capture, r)?;
        let rejection_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut image = piaf_filter::filter(
            &capture,
            Method::Poisson,
            &filter_params(a.mu, r.window_px)?,
        )?;
        // As `piaf filter` does after noise removal, so that a setting chosen here gives
        // the image `piaf filter` gives with it.
        piaf_filter::keep_energy(&capture, &mut image, &EnergyParams::default())?;
        let filter_s = t1.elapsed().as_secs_f64();
        let name = format!("d{}-s{}", r.density, r.window_px);
        output::write_exr(&a.out.join(format!("{name}.exr")), w, h, &image)?;
        let err = reference
            .as_ref()
            .map(|reference| piaf_eval::rel_mse(&image, reference, piaf_eval::REL_MSE_EPSILON));
        let total = rejection_s + filter_s;
        let share = if trace_s > 0.0 {
            format!("{:.2} %", 100.0 * total / trace_s)
        } else {
            "–".into()
        };
        let err_text = err.map_or("–".into(), |e| format!("{e:.6}"));
        let _ = writeln!(
            table,
            "| {} | {} | {:.4} % | {rejection_s:.3} | {filter_s:.3} | {total:.3} | {share} | {err_text} |",
            r.density,
            r.window_px,
            100.0 * report.sample_share()
        );
        let _ = writeln!(
            csv,
            "{},{},{},{rejection_s},{filter_s},{total},{},{}",
            r.density,
            r.window_px,
            report.sample_share(),
            if trace_s > 0.0 {
                (total / trace_s).to_string()
            } else {
                String::new()
            },
            err.map_or(String::new(), |e| e.to_string())
        );
        previews.push(image);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let cols = a.density.len().max(1) as u32;
    let rows = previews.len().div_ceil(cols as usize) as u32;
    let mut sheet = vec![[0.0f32; 3]; (w * cols * h * rows) as usize];
    for (i, img) in previews.iter().enumerate() {
        let (cx, cy) = (i as u32 % cols, i as u32 / cols);
        for y in 0..h {
            for x in 0..w {
                sheet[((cy * h + y) * w * cols + cx * w + x) as usize] = img[(y * w + x) as usize];
            }
        }
    }
    output::write_png_preview(
        &a.out.join("contact-sheet.png"),
        w * cols,
        h * rows,
        &sheet,
        a.exposure,
    )?;
    let header = format!(
        "# Sweep of {}\n\nNoise removal + Poisson filter from one copy-on-write mapping; the capture took {trace_s:.3} s to trace.\nContact sheet: one column per d ({}), one row per σ ({}).\n\n",
        a.capture.display(),
        a.density
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        a.sigma
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    output::write_atomically(
        &a.out.join("sweep.md"),
        format!("{header}{table}").as_bytes(),
    )?;
    output::write_atomically(&a.out.join("sweep.csv"), csv.as_bytes())?;
    print!("{table}");
    eprintln!(
        "piaf: wrote {} images, contact-sheet.png, sweep.md and sweep.csv to {}",
        settings.len(),
        a.out.display()
    );
    Ok(())
}
