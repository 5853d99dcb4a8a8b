//! `piaf filter`, `piaf reject` and `piaf sweep`: noise removal and filtering of a
//! capture (or OIDN on its image), retuned after the render. Captures are opened
//! copy-on-write, so the file on disk is never modified (only `reject --in-place`
//! replaces it, atomically, by rename).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use piaf::{FilterMethod, FilterRequest, Mixing, SweepRequest};

use crate::print::{filtering_bar, print_stdout, show_filtering};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// The illumination-aware Poisson filter.
    Poisson,
    /// The paper's baseline: a cross-bilateral filter on the radiance.
    CrossBilateral,
    /// Intel Open Image Denoise on the path-traced image, with the capture's albedo and
    /// normal, and no light added where no sample met a surface that reflects light;
    /// with --density, on the image without the lone outliers noise removal flagged
    /// (flagged light that has support, such as a caustic, stays).
    /// Needs a piaf built with the `oidn` feature.
    Oidn,
    /// The path-traced image, unfiltered.
    None,
}

/// `--mixing`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MixingArg {
    /// One similarity weight per window pixel for all its bands (consistent), on
    /// fixed luminance bins: its cost does not grow with the sample count (the
    /// default; docs/filter.md, "The binned mixing").
    Binned,
    /// The same estimator on each target's own bands: its cost grows with the clusters
    /// of the window.
    Consistent,
    /// The paper's reading: each band by its Poisson-weighted count in the window.
    Paper,
}

impl MethodArg {
    fn method(self) -> FilterMethod {
        match self {
            MethodArg::Poisson => FilterMethod::Poisson,
            MethodArg::CrossBilateral => FilterMethod::CrossBilateral,
            MethodArg::Oidn => FilterMethod::Oidn,
            MethodArg::None => FilterMethod::None,
        }
    }
}

/// The flags `filter` and `reject` share: one definition, one default, one range.
#[derive(Debug, Args)]
pub struct WindowArgs {
    /// Window width σ in pixels (odd, 1..=127) of the filter and of noise removal.
    #[arg(long, default_value_t = FilterRequest::default().sigma)]
    pub sigma: u32,
    /// Luminance similarity µ of two clusters, a fraction.
    #[arg(long, default_value_t = FilterRequest::default().mu)]
    pub mu: f32,
}

#[derive(Debug, Args)]
pub struct FilterArgs {
    /// The capture to filter (written by `piaf render`; never modified).
    pub capture: PathBuf,
    /// The filtered image (EXR).
    #[arg(long, short)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = MethodArg::Poisson)]
    pub method: MethodArg,
    #[command(flatten)]
    pub window: WindowArgs,
    /// Density threshold d of the noise removal, in every layer [default: the capture's
    /// samples per pixel, clamped to 4..=16, and in the layers of longer paths also to
    /// 4..=32 and 4..=64, a cluster kept by the share of the three it passes;
    /// docs/filter.md]. With --method oidn, noise
    /// removal runs only when this is given: OIDN alone measured better overall
    /// (docs/filter.md, "Noise removal in front of OIDN").
    #[arg(long, conflicts_with = "no_rejection")]
    pub density: Option<u32>,
    /// How the filtered luminance bands are mixed: `binned` (the default: a consistent
    /// estimator, whose error falls as the sample count grows, on fixed luminance bins,
    /// whose cost does not grow with it), `consistent` (the same estimator on each
    /// target's own bands, slower) or `paper` (the paper's reading, to reproduce its
    /// results); docs/filter.md.
    #[arg(long, value_enum, default_value_t = MixingArg::Binned)]
    pub mixing: MixingArg,
    /// Mix the filtered luminance bands by p's own sample counts, shrunk toward the
    /// window's by a prior worth τ samples (docs/filter.md); replaces --mixing.
    #[arg(long, value_name = "TAU", conflicts_with = "mixing")]
    pub mixture_prior: Option<f32>,
    /// The binned and consistent mixings compare a window pixel with the target through the
    /// samples of the (2r + 1)² pixels around each (r in 0..=2; 0 compares the two
    /// pixels alone), which sees a shadow's edge that few samples per pixel cannot
    /// show; docs/filter.md, "The similarity test between patches".
    #[arg(long, value_name = "R", default_value_t = FilterRequest::default().patch_radius)]
    pub patch_radius: u32,
    /// Filter without noise removal.
    #[arg(long)]
    pub no_rejection: bool,
    /// Drop the energy of the rejected clusters instead of spreading it back over the
    /// image (docs/filter.md, "Keeping the energy noise removal drops").
    #[arg(long, conflicts_with = "no_rejection")]
    pub no_energy_keep: bool,
    /// Also write a tone-mapped PNG preview here.
    #[arg(long, conflicts_with = "rows")]
    pub png: Option<PathBuf>,
    /// Exposure of the PNG preview.
    #[arg(long, default_value_t = piaf::Writing::default().exposure)]
    pub exposure: f32,
    /// Filter only the band of rows Y0..Y1 (row 0 at the top, Y1 excluded), reading only
    /// those rows of the capture and the rows the windows reach (2 × σ/2 + the patch
    /// radius above and below with noise removal): an EXR of the band, placed in the whole image's frame, for
    /// `piaf stitch` to put together with the other bands (docs/render-farm.md).
    #[arg(long, value_name = "Y0..Y1")]
    pub rows: Option<String>,
    /// With --rows and the binned mixing: where its bins lie, one number per layer, as
    /// `piaf inspect` prints them ("bin scales"), so that the band reads only its rows
    /// instead of every cluster of the capture (docs/render-farm.md).
    #[arg(
        long,
        value_name = "B0,B1,...",
        requires = "rows",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    pub bin_scales: Option<Vec<f32>>,
}

#[derive(Debug, Args)]
pub struct StitchArgs {
    /// The capture the bands were filtered from (only its header and depth are read).
    pub capture: PathBuf,
    /// The bands (EXRs of `piaf filter --rows`), together every row once, in any order.
    #[arg(required = true)]
    pub bands: Vec<PathBuf>,
    /// The stitched image (EXR): the image `piaf filter` gives with the bands' settings.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Also write a tone-mapped PNG preview here.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Exposure of the PNG preview.
    #[arg(long, default_value_t = piaf::Writing::default().exposure)]
    pub exposure: f32,
}

pub fn run_stitch(a: &StitchArgs, read: piaf::ReadMode) -> Result<()> {
    let preview = a.png.as_ref().map(|path| piaf::Preview {
        path: path.clone(),
        exposure: a.exposure,
    });
    piaf::check_exposure(a.exposure)?;
    piaf::stitch_files(&a.capture, &a.bands, &a.out, preview.as_ref(), read)?;
    eprintln!(
        "piaf: stitched {} bands; wrote {}{}",
        a.bands.len(),
        a.out.display(),
        a.png
            .as_ref()
            .map_or(String::new(), |p| format!(" and {}", p.display()))
    );
    Ok(())
}

pub fn run_filter(a: &FilterArgs, read: piaf::ReadMode) -> Result<()> {
    let request = FilterRequest {
        method: a.method.method(),
        sigma: a.window.sigma,
        mu: a.window.mu,
        density: a.density,
        mixing: match (a.mixture_prior, a.mixing) {
            (Some(tau), _) => Mixing::Prior(tau),
            (None, MixingArg::Consistent) => Mixing::Consistent,
            (None, MixingArg::Paper) => Mixing::Paper,
            (None, MixingArg::Binned) => Mixing::Binned,
        },
        patch_radius: a.patch_radius,
        rejection: !a.no_rejection,
        energy_keep: !a.no_energy_keep,
    };
    let preview = a.png.as_ref().map(|path| piaf::Preview {
        path: path.clone(),
        exposure: a.exposure,
    });
    // Checked even without --png, as a value out of range anywhere is.
    piaf::check_exposure(a.exposure)?;
    if let Some(rows) = &a.rows {
        let rows = piaf::parse_rows(rows)?;
        let scales = match &a.bin_scales {
            Some(_) if !request.uses_bin_scales() => {
                return Err(piaf::Error::parameter(
                    "--bin-scales places the binned mixing's bins: give it with --method poisson and --mixing binned (the defaults)",
                )
                .into());
            }
            Some(bottoms) => Some(piaf::bin_scales_from(bottoms, "--bin-scales")?),
            None => None,
        };
        let band =
            piaf::filter_band_file(&a.capture, &request, rows, scales.as_ref(), &a.out, read)?;
        eprintln!(
            "piaf: rows {}..{} of {} filtered in {:.3} s ({}); wrote {}",
            band.rows().start,
            band.rows().end,
            band.height,
            band.filter_seconds,
            band.source,
            a.out.display()
        );
        return Ok(());
    }
    let bar = filtering_bar();
    // One call per piece, from the filter's threads in any order: each adds one.
    let progress = |_done: usize, total: usize| {
        show_filtering(&bar, total as u64);
        bar.inc(1);
    };
    let filtered = piaf::filter_file(
        &a.capture,
        &request,
        &a.out,
        preview.as_ref(),
        read,
        Some(&progress),
    );
    bar.finish_and_clear();
    let filtered = filtered?;
    if let Some(r) = &filtered.rejection {
        eprintln!(
            "piaf: noise removal (d = {}, µ = {}, σ = {}): {} of {} samples flagged ({:.3} %), {:.3} s",
            r.density_text(),
            r.params.mu,
            r.params.window_px,
            r.report.n_outlier_samples,
            r.report.n_samples,
            100.0 * r.report.sample_share(),
            r.seconds
        );
    }
    let share = |part: f64, rejected: f64| 100.0 * part / rejected.max(f64::MIN_POSITIVE);
    match (&filtered.energy, request.method) {
        (Some(e), FilterMethod::Poisson) => eprintln!(
            "piaf: energy keep: mean luminance {:.5} of the outliers spread back ({:.0} % locally)",
            (e.restored_local + e.restored_wide) / filtered.image.len().max(1) as f64,
            share(e.restored_local, e.rejected)
        ),
        (Some(e), FilterMethod::Oidn) => eprintln!(
            "piaf: {:.0} % of the outliers' light has support and stays in OIDN's input; the lone fireflies' {:.0} % is spread back",
            share(e.restored_local, e.rejected),
            share(e.restored_wide, e.rejected)
        ),
        _ => {}
    }
    eprintln!(
        "piaf: {} in {:.3} s; wrote {}{}",
        filtered.description,
        filtered.filter_seconds,
        a.out.display(),
        a.png
            .as_ref()
            .map_or(String::new(), |p| format!(" and {}", p.display()))
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct RejectArgs {
    /// The capture to run noise removal on.
    pub capture: PathBuf,
    /// Density threshold d, in every layer [default: the capture's samples per pixel,
    /// clamped to 4..=16, and in the layers of longer paths also to 4..=32 and 4..=64: a
    /// cluster that fails any of the three is flagged; docs/filter.md].
    #[arg(long)]
    pub density: Option<u32>,
    #[command(flatten)]
    pub window: WindowArgs,
    /// The new capture, with outlier bits set.
    #[arg(
        long,
        short,
        required_unless_present = "in_place",
        conflicts_with = "in_place"
    )]
    pub out: Option<PathBuf>,
    /// Replace CAPTURE itself (atomically, by writing a new file and renaming it; a
    /// symbolic link is written through).
    #[arg(long)]
    pub in_place: bool,
}

pub fn run_reject(a: &RejectArgs, read: piaf::ReadMode) -> Result<()> {
    let out = if a.in_place { None } else { a.out.as_deref() };
    let window = (a.window.mu, a.window.sigma);
    let run = piaf::reject_file(&a.capture, a.density, window, out, read)?;
    let report = run.report;
    eprintln!(
        "piaf: noise removal (d = {}): {} of {} samples ({:.3} %), {} of {} clusters flagged; wrote {}",
        run.density_text(),
        report.n_outlier_samples,
        report.n_samples,
        100.0 * report.sample_share(),
        report.n_outlier_clusters,
        report.n_clusters,
        out.unwrap_or(&a.capture).display()
    );
    Ok(())
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The capture to sweep (never modified).
    pub capture: PathBuf,
    /// Density thresholds d to try, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = SweepRequest::DEFAULT_DENSITIES)]
    pub density: Vec<u32>,
    /// Window widths σ to try, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [FilterRequest::default().sigma])]
    pub sigma: Vec<u32>,
    /// Luminance similarity µ of two clusters, a fraction.
    #[arg(long, default_value_t = FilterRequest::default().mu)]
    pub mu: f32,
    /// A reference image (EXR) to measure relMSE against.
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Directory for the images, the contact sheet and the table.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Exposure of the contact sheet.
    #[arg(long, default_value_t = piaf::Writing::default().exposure)]
    pub exposure: f32,
}

pub fn run_sweep(a: &SweepArgs, read: piaf::ReadMode) -> Result<()> {
    let request = SweepRequest {
        densities: a.density.clone(),
        sigmas: a.sigma.clone(),
        mu: a.mu,
        reference: a.reference.clone(),
        out: a.out.clone(),
        exposure: a.exposure,
    };
    let bar = indicatif::ProgressBar::new(0);
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let summary = piaf::sweep_file(&a.capture, &request, read, &progress);
    bar.finish_and_clear();
    let summary = summary?;
    print_stdout(&summary.table)?;
    eprintln!(
        "piaf: wrote {} images, contact-sheet.png, sweep.md and sweep.csv to {}",
        summary.n_images,
        a.out.display()
    );
    Ok(())
}
