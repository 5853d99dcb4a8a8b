//! Noise removal and filtering of a capture, retuned after the render: `filter` (an
//! image), `reject` (a capture with the outlier bits set) and `sweep` (several noise
//! removal settings from one mapping). Captures are opened copy-on-write and verified
//! first, so the file on disk is never modified (only `reject --in-place` replaces it,
//! atomically, by rename) and a damaged capture gets a clear error instead of an image
//! of garbage.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use piaf_filter::{EnergyParams, EnergyReport, FilterParams, Mixing};
use piaf_format::Capture;
use piaf_rejection::{RejectionParams, RejectionReport};

use crate::error::{Context, Error, ErrorKind, Result};
use crate::open::{ReadMode, open_verified};
use crate::outputs::{FileKind, OutputSet};
use crate::render::check_exposure;

/// What `filter_file` tells how far the filter has got: `progress(done, total)` after
/// each of the `total` pieces of the image (from the threads that filter them).
pub type FilterProgress<'a> = piaf_filter::Progress<'a>;

/// Which method makes the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FilterMethod {
    /// The illumination-aware Poisson filter.
    Poisson,
    /// The paper's baseline: a cross-bilateral filter on the radiance.
    CrossBilateral,
    /// Intel Open Image Denoise on the path-traced image, with the capture's albedo and
    /// normal, then nothing added where no sample met a surface that reflects light;
    /// after noise removal only when a density is given. Needs the `oidn` feature.
    Oidn,
    /// The path-traced image, unfiltered.
    None,
}

impl FilterMethod {
    /// Every method with its name, as the command line (`--method`) and Python
    /// (`method=`) spell it.
    pub const NAMES: [(&'static str, FilterMethod); 4] = [
        ("poisson", FilterMethod::Poisson),
        ("cross-bilateral", FilterMethod::CrossBilateral),
        ("oidn", FilterMethod::Oidn),
        ("none", FilterMethod::None),
    ];

    /// The method named `name` (one of [`FilterMethod::NAMES`]).
    pub fn from_name(name: &str) -> Result<Self> {
        Self::NAMES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, m)| m)
            .ok_or_else(|| {
                Error::parameter(format!(
                    "unknown filter method {name:?}: expected one of {}",
                    names(&Self::NAMES)
                ))
            })
    }

    pub fn name(self) -> &'static str {
        Self::NAMES
            .iter()
            .find(|&&(_, m)| m == self)
            .map(|&(n, _)| n)
            .expect("every method has a name in NAMES")
    }
}

pub use piaf_filter::{MIXING_NAMES, mixing_name};

/// The mixing for a name of [`MIXING_NAMES`], or the mixture prior of weight `prior`
/// samples when that is given (it replaces the named mixing, as on the command line).
pub fn mixing_from_name(name: &str, prior: Option<f32>) -> Result<Mixing> {
    let named = MIXING_NAMES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, m)| m)
        .ok_or_else(|| {
            Error::parameter(format!(
                "unknown mixing {name:?}: expected one of {}",
                names(&MIXING_NAMES)
            ))
        })?;
    Ok(prior.map_or(named, Mixing::Prior))
}

fn names<T>(list: &[(&str, T)]) -> String {
    list.iter()
        .map(|(n, _)| format!("{n:?}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A filter's parameters. [`FilterRequest::default`] is the paper's setting with the
/// binned mixing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterRequest {
    pub method: FilterMethod,
    /// Window width σ in pixels (odd, 1..=127).
    pub sigma: u32,
    /// Luminance similarity µ, a fraction.
    pub mu: f32,
    /// Density threshold d of the noise removal, in every layer; `None` is the default,
    /// the capture's samples per pixel clamped to 4..=16
    /// (`piaf_rejection::default_density`), and with the binned mixing, in the layers of
    /// longer paths, clamped to 4..=16, 4..=32 and 4..=64, a cluster kept by the share of
    /// them it passes (`piaf_rejection::graded_densities`); except with OIDN, which runs
    /// alone unless a density is given.
    pub density: Option<u32>,
    /// How the Poisson filter mixes the luminance bands.
    pub mixing: Mixing,
    /// The consistent mixing's similarity test between patches of (2r + 1)² pixels,
    /// r in 0..=2 (0: the two pixels alone); `FilterParams::patch_radius`.
    pub patch_radius: u32,
    /// Noise removal in front of the filter (Poisson and OIDN only).
    pub rejection: bool,
    /// Spread the energy of the rejected clusters back over the image.
    pub energy_keep: bool,
}

impl Default for FilterRequest {
    fn default() -> Self {
        let paper = FilterParams::paper();
        Self {
            method: FilterMethod::Poisson,
            sigma: paper.window_px,
            mu: paper.mu,
            density: None,
            mixing: paper.mixing,
            patch_radius: paper.patch_radius,
            rejection: true,
            energy_keep: true,
        }
    }
}

/// Noise removal's parameters (piaf's: Algorithm 1 and the radiance test) with a window
/// and µ checked. σ and µ are checked against the filter's ranges too (σ ≤ 127, narrower
/// than noise removal's own 255), so that `reject`, `filter` and `sweep` accept the same
/// values.
pub fn rejection_params(density: u32, mu: f32, sigma: u32) -> Result<RejectionParams> {
    filter_params(mu, sigma)?;
    // Which tests run beside Algorithm 1 is the rejection crate's default to say; a d
    // given is every layer's.
    let p = RejectionParams {
        density,
        mu,
        window_px: sigma,
        graded: false,
        ..RejectionParams::for_samples(density)
    };
    p.check()?;
    Ok(p)
}

/// [`rejection_params`] for a capture of `samples_per_pixel`: `density` in every layer,
/// or where it is `None` the default d for that capture
/// (`piaf_rejection::default_density`), graded in the layers of longer paths
/// (`piaf_rejection::graded_densities`).
pub fn rejection_params_for(
    density: Option<u32>,
    mu: f32,
    sigma: u32,
    samples_per_pixel: u32,
) -> Result<RejectionParams> {
    match density {
        Some(d) => rejection_params(d, mu, sigma),
        None => Ok(RejectionParams {
            graded: true,
            ..rejection_params(
                piaf_rejection::default_density(samples_per_pixel),
                mu,
                sigma,
            )?
        }),
    }
}

/// The filter's parameters for a window σ and µ, checked.
pub fn filter_params(mu: f32, sigma: u32) -> Result<FilterParams> {
    let p = FilterParams {
        mu,
        ..FilterParams::with_window(sigma)
    };
    p.check()?;
    Ok(p)
}

/// What noise removal did.
#[derive(Debug, Clone, Copy)]
pub struct RejectionRun {
    pub params: RejectionParams,
    /// Of the capture it ran on, on which a graded threshold depends.
    pub samples_per_pixel: u32,
    pub report: RejectionReport,
    pub seconds: f64,
}

impl RejectionRun {
    /// The density thresholds used, for a person: "16", or "16; 16, 32 and 64 in thirds
    /// in the layers of longer paths".
    pub fn density_text(&self) -> String {
        self.params.describe_density(self.samples_per_pixel)
    }
}

/// A filtered image and what made it.
#[derive(Debug, Clone)]
pub struct Filtered {
    pub width: u32,
    pub height: u32,
    pub image: Vec<[f32; 3]>,
    pub rejection: Option<RejectionRun>,
    pub energy: Option<EnergyReport>,
    pub filter_seconds: f64,
    /// What made the image, for a person ("Poisson filter (σ = 11, µ = 0.5, consistent
    /// mixing)").
    pub description: String,
}

impl FilterRequest {
    /// Whether this filter places luminance bins by the light of the whole capture
    /// (`piaf_filter::BinScales`): the Poisson filter with the binned mixing.
    pub fn uses_bin_scales(&self) -> bool {
        self.method == FilterMethod::Poisson && self.mixing == Mixing::Binned
    }

    /// Checks every parameter before a capture is open. Only the density's default
    /// depends on the capture, and every default is valid.
    pub fn validate(&self) -> Result<()> {
        self.check(1).map(|_| ())
    }

    /// Checks every parameter; the noise removal's, when it runs, whose default density
    /// is the one for a capture of `samples_per_pixel`.
    pub fn check(&self, samples_per_pixel: u32) -> Result<(FilterParams, Option<RejectionParams>)> {
        if self.method == FilterMethod::Oidn && !piaf_filter::OIDN_AVAILABLE {
            return Err(Error::new(
                ErrorKind::Unavailable,
                "--method oidn: this piaf was built without the `oidn` feature; build it with `cargo build --release -p piaf-cli --features oidn` after the README's set-up, which installs the OIDN library",
            ));
        }
        // The filter's own limits first: they are the narrower ones (σ ≤ 127).
        let params = FilterParams {
            mixing: self.mixing,
            patch_radius: self.patch_radius,
            ..filter_params(self.mu, self.sigma)?
        };
        params.check()?;
        let checked = rejection_params_for(self.density, self.mu, self.sigma, samples_per_pixel)?;
        // Clusters kept in part are the binned mixing's to weigh (it sums each cluster's
        // share into its bins); the other mixings take or drop a cluster whole, so for
        // them the default d is every layer's, as before the graded thresholds.
        let checked = RejectionParams {
            graded: checked.graded && self.uses_bin_scales(),
            ..checked
        };
        let rejection = match (self.rejection, self.method, self.density) {
            (false, _, _) | (true, FilterMethod::Oidn, None) => None,
            (true, FilterMethod::Poisson | FilterMethod::Oidn, _) => Some(checked),
            // The other methods do not use noise removal.
            (true, _, _) => None,
        };
        Ok((params, rejection))
    }
}

/// Filters an opened capture (its outlier bits are set, or cleared, on the way).
pub fn filter_capture(capture: &mut Capture, request: &FilterRequest) -> Result<Filtered> {
    filter_capture_observed(capture, request, None)
}

/// [`filter_capture`], telling `progress` how far the filter has got
/// (`piaf_filter::filter_observed`).
fn filter_capture_observed(
    capture: &mut Capture,
    request: &FilterRequest,
    progress: Option<FilterProgress>,
) -> Result<Filtered> {
    let (params, rejection) = request.check(capture.header().samples_per_pixel)?;
    let rejection = remove_noise(capture, rejection)?;
    filter_after_noise_removal(capture, request, &params, rejection, None, progress)
}

/// Noise removal with `rejection` (the checked parameters of a request): sets the outlier
/// bits of `capture`, or clears them when there is none.
pub(crate) fn remove_noise(
    capture: &mut Capture,
    rejection: Option<RejectionParams>,
) -> Result<Option<RejectionRun>> {
    match rejection {
        Some(r) => reject_capture(capture, &r).map(Some),
        None => {
            piaf_rejection::clear(capture)?;
            Ok(None)
        }
    }
}

/// The filter of `request` (`params`, its checked filter parameters) on a capture whose
/// outlier bits [`remove_noise`] has set (`rejection` is what it did), then the energy
/// step.
pub(crate) fn filter_after_noise_removal(
    capture: &Capture,
    request: &FilterRequest,
    params: &FilterParams,
    rejection: Option<RejectionRun>,
    bin_scales: Option<&piaf_filter::BinScales>,
    progress: Option<FilterProgress>,
) -> Result<Filtered> {
    let t = Instant::now();
    let h = capture.header().clone();
    let energy_params = EnergyParams::default();
    let energy_step = (rejection.is_some() && request.energy_keep).then_some(&energy_params);
    let (image, energy, description) = match request.method {
        // Without noise removal the image without outliers would be the path-traced
        // image to rounding; the capture holds the exact one.
        FilterMethod::Oidn if rejection.is_none() => (
            piaf_filter::oidn_on_path_traced(capture)?,
            None,
            "OIDN on the path-traced image".to_string(),
        ),
        FilterMethod::Oidn => {
            let (image, energy) = piaf_filter::oidn_without_outliers(capture, energy_step)?;
            let spread = if energy.is_some() {
                ", their energy spread back first"
            } else {
                ""
            };
            let description = format!("OIDN on the image without its lone outliers{spread}");
            (image, energy, description)
        }
        method => {
            let (filter, name) = match method {
                FilterMethod::Poisson => (piaf_filter::Method::Poisson, "Poisson filter"),
                FilterMethod::CrossBilateral => (
                    piaf_filter::Method::CrossBilateral,
                    "cross-bilateral filter",
                ),
                _ => (piaf_filter::Method::None, "no filter"),
            };
            let mixing = match (method, params.mixing) {
                (FilterMethod::Poisson, Mixing::Prior(tau)) => format!(", mixture prior τ = {tau}"),
                (FilterMethod::Poisson, m) => format!(", {m:?} mixing").to_lowercase(),
                _ => String::new(),
            };
            let description = if method == FilterMethod::None {
                "no filter (the path-traced image)".to_string()
            } else {
                format!("{name} (σ = {}, µ = {}{mixing})", request.sigma, request.mu)
            };
            let mut image =
                piaf_filter::filter_observed(capture, filter, params, bin_scales, progress)?;
            let energy = match energy_step {
                Some(p) => Some(piaf_filter::keep_energy(capture, &mut image, p)?),
                None => None,
            };
            (image, energy, description)
        }
    };
    Ok(Filtered {
        width: h.width,
        height: h.height,
        image,
        rejection,
        energy,
        filter_seconds: t.elapsed().as_secs_f64(),
        description,
    })
}

/// A PNG preview to write beside an image.
#[derive(Debug, Clone)]
pub struct Preview {
    pub path: PathBuf,
    pub exposure: f32,
}

/// `piaf filter`: filters the capture at `path` into the EXR `out` (and a preview),
/// telling `progress` how far the filter has got.
pub fn filter_file(
    path: &Path,
    request: &FilterRequest,
    out: &Path,
    preview: Option<&Preview>,
    read: ReadMode,
    progress: Option<FilterProgress>,
) -> Result<Filtered> {
    // Every parameter and output is checked before any work.
    request.validate()?;
    if let Some(p) = preview {
        check_exposure(p.exposure)?;
    }
    let mut outputs = OutputSet::new(&[path]);
    outputs.plan("--out", out, FileKind::Exr)?;
    if let Some(p) = preview {
        outputs.plan("--png", &p.path, FileKind::Png)?;
    }
    let mut capture = open_verified(path, read)?;
    let filtered = filter_capture_observed(&mut capture, request, progress)?;
    let (w, h) = (filtered.width, filtered.height);
    outputs.stage_bytes(out, &piaf_metrics::encode_exr(out, w, h, &filtered.image)?)?;
    if let Some(p) = preview {
        let png = piaf_metrics::encode_png_preview(&p.path, w, h, &filtered.image, p.exposure)?;
        outputs.stage_bytes(&p.path, &png)?;
    }
    outputs.commit()?;
    Ok(filtered)
}

/// Noise removal on an opened capture (writable: copy-on-write or in memory, e.g. from
/// [`crate::working_copy`]): sets its outlier bits, clearing the old ones.
pub fn reject_capture(capture: &mut Capture, params: &RejectionParams) -> Result<RejectionRun> {
    params.check()?;
    let start = Instant::now();
    let report = piaf_rejection::reject(capture, params)?;
    Ok(RejectionRun {
        params: *params,
        samples_per_pixel: capture.header().samples_per_pixel,
        report,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// `piaf reject`: noise removal with `density` (`None`: the default for the capture's
/// samples per pixel, `piaf_rejection::default_density`), `mu` and `sigma`, written into
/// a new capture (or over `path` when `out` is `None`), with the parameters in its
/// metadata.
pub fn reject_file(
    path: &Path,
    density: Option<u32>,
    (mu, sigma): (f32, u32),
    out: Option<&Path>,
    read: ReadMode,
) -> Result<RejectionRun> {
    // Checked before any work; every default density is valid.
    rejection_params_for(density, mu, sigma, 1)?;
    let mut outputs = OutputSet::new(&[path]);
    let out = match out {
        Some(out) => {
            outputs.plan("--out", out, FileKind::Capture)?;
            out
        }
        None => {
            outputs.plan_replacing(path)?;
            path
        }
    };
    let mut capture = open_verified(path, read)?;
    let params = &rejection_params_for(density, mu, sigma, capture.header().samples_per_pixel)?;
    let run = reject_capture(&mut capture, params)?;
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
    header.metadata.insert(
        "rejection.radiance_test".into(),
        params.radiance_test.to_string(),
    );
    // Whether the layers of longer paths had the three graded thresholds
    // (`piaf_rejection::graded_densities`) instead of the density above; the file keeps
    // the outlier bit alone, set on a cluster kept in part too.
    header
        .metadata
        .insert("rejection.graded".into(), params.graded.to_string());
    header.timings.push(piaf_format::StageTiming {
        stage: "rejection".into(),
        seconds: run.seconds,
    });
    // Writing goes to a new file renamed over `out`; the mapping of the old file stays valid.
    outputs.stage_file(capture.stage(out, &header).context("writing the capture")?);
    outputs.commit()?;
    Ok(run)
}

/// `piaf sweep`: the settings to try.
#[derive(Debug, Clone)]
pub struct SweepRequest {
    pub densities: Vec<u32>,
    pub sigmas: Vec<u32>,
    pub mu: f32,
    /// A reference image (EXR) to measure relMSE against.
    pub reference: Option<PathBuf>,
    /// Directory for the images, the contact sheet and the table.
    pub out: PathBuf,
    pub exposure: f32,
}

impl SweepRequest {
    /// The density thresholds a sweep tries unless told: the paper's d = 4 and two
    /// doublings either side.
    pub const DEFAULT_DENSITIES: [u32; 5] = [1, 2, 4, 8, 16];
}

/// What a sweep wrote.
#[derive(Debug, Clone)]
pub struct SweepSummary {
    /// The table, as Markdown.
    pub table: String,
    pub n_images: usize,
}

/// Tries every (d, σ) from one copy-on-write mapping: an image each, a contact sheet,
/// `sweep.md` and `sweep.csv` in `request.out`. `progress` is called after each setting.
pub fn sweep_file(
    path: &Path,
    request: &SweepRequest,
    read: ReadMode,
    progress: &dyn Fn(usize, usize),
) -> Result<SweepSummary> {
    let a = request;
    let mut settings = Vec::new();
    for &sigma in &a.sigmas {
        filter_params(a.mu, sigma)?;
        for &d in &a.densities {
            settings.push(rejection_params(d, a.mu, sigma)?);
        }
    }
    if settings.is_empty() {
        return Err(Error::parameter(
            "nothing to sweep: give --density and --sigma values",
        ));
    }
    check_exposure(a.exposure)?;
    let mut capture = open_verified(path, read)?;
    let (w, h) = (capture.header().width, capture.header().height);
    let reference = match &a.reference {
        Some(reference) => {
            let (rw, rh, px) = piaf_metrics::read_exr(reference)?;
            if (rw, rh) != (w, h) {
                return Err(Error::input(format!(
                    "reference {} is {rw} × {rh}, the capture {w} × {h}",
                    reference.display()
                )));
            }
            Some(px)
        }
        None => None,
    };
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Error::output(format!("creating {}: {e}", a.out.display())))?;
    let name_of = |r: &RejectionParams| a.out.join(format!("d{}-s{}.exr", r.density, r.window_px));
    let mut inputs = vec![path];
    inputs.extend(a.reference.as_deref());
    let mut outputs = OutputSet::new(&inputs);
    for r in &settings {
        outputs.plan("--out", &name_of(r), FileKind::Exr)?;
    }
    let (sheet_path, md_path, csv_path) = (
        a.out.join("contact-sheet.png"),
        a.out.join("sweep.md"),
        a.out.join("sweep.csv"),
    );
    outputs.plan("--out", &sheet_path, FileKind::Png)?;
    outputs.plan("--out", &md_path, FileKind::Text)?;
    outputs.plan("--out", &csv_path, FileKind::Text)?;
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
    for (i, r) in settings.iter().enumerate() {
        let t0 = Instant::now();
        let report = piaf_rejection::reject(&mut capture, r)?;
        let rejection_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut image = piaf_filter::filter(
            &capture,
            piaf_filter::Method::Poisson,
            &filter_params(a.mu, r.window_px)?,
        )?;
        // As `piaf filter` does after noise removal, so that a setting chosen here gives
        // the image `piaf filter` gives with it.
        piaf_filter::keep_energy(&capture, &mut image, &EnergyParams::default())?;
        let filter_s = t1.elapsed().as_secs_f64();
        let exr = name_of(r);
        outputs.stage_bytes(&exr, &piaf_metrics::encode_exr(&exr, w, h, &image)?)?;
        let err = reference.as_ref().map(|reference| {
            piaf_metrics::rel_mse(&image, reference, piaf_metrics::REL_MSE_EPSILON)
        });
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
        progress(i + 1, settings.len());
    }
    let cols = a.densities.len().max(1) as u32;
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
    let png =
        piaf_metrics::encode_png_preview(&sheet_path, w * cols, h * rows, &sheet, a.exposure)?;
    outputs.stage_bytes(&sheet_path, &png)?;
    let list = |v: &[u32]| {
        v.iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let header = format!(
        "# Sweep of {}\n\nNoise removal + Poisson filter from one copy-on-write mapping; the capture took {trace_s:.3} s to trace.\nContact sheet: one column per d ({}), one row per σ ({}).\n\n",
        path.display(),
        list(&a.densities),
        list(&a.sigmas)
    );
    outputs.stage_bytes(&md_path, format!("{header}{table}").as_bytes())?;
    outputs.stage_bytes(&csv_path, csv.as_bytes())?;
    outputs.commit()?;
    Ok(SweepSummary {
        table,
        n_images: settings.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use piaf_format::random_capture;

    #[test]
    fn method_and_mixing_names_round_trip() {
        for (name, method) in FilterMethod::NAMES {
            assert_eq!(FilterMethod::from_name(name).unwrap(), method);
            assert_eq!(method.name(), name);
        }
        for (name, mixing) in MIXING_NAMES {
            assert_eq!(mixing_from_name(name, None).unwrap(), mixing);
            assert_eq!(mixing_name(mixing), name);
        }
        assert_eq!(
            mixing_from_name("consistent", Some(2.0)).unwrap(),
            Mixing::Prior(2.0)
        );
        let e = FilterMethod::from_name("gauss").unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Parameter);
        assert!(e.to_string().contains("\"poisson\""), "{e}");
        assert!(mixing_from_name("mean", None).is_err());
    }

    #[test]
    fn only_the_default_density_with_the_binned_mixing_is_graded() {
        let default = rejection_params_for(None, 0.5, 11, 64).unwrap();
        assert!(default.graded);
        assert_eq!(default.density, 16);
        let given = rejection_params_for(Some(16), 0.5, 11, 64).unwrap();
        assert!(!given.graded, "a d given is every layer's");
        assert_eq!(
            given,
            RejectionParams {
                graded: false,
                ..default
            }
        );
        let rejection_of = |request: FilterRequest| request.check(64).unwrap().1.unwrap();
        assert!(rejection_of(FilterRequest::default()).graded);
        for mixing in [Mixing::Consistent, Mixing::Paper, Mixing::Prior(2.0)] {
            let request = FilterRequest {
                mixing,
                ..FilterRequest::default()
            };
            assert!(!rejection_of(request).graded, "{mixing:?}");
        }
    }

    #[test]
    fn reject_capture_sets_the_bits_filter_capture_sets() {
        let data = random_capture(9, 7, 3, 6, 12, 3);
        let params = rejection_params(4, 0.5, 5).unwrap();
        let mut a = Capture::from_data(&data).unwrap();
        let run = reject_capture(&mut a, &params).unwrap();
        assert!(run.report.n_samples > 0);
        let mut b = Capture::from_data(&data).unwrap();
        let request = FilterRequest {
            density: Some(4),
            sigma: 5,
            ..FilterRequest::default()
        };
        filter_capture(&mut b, &request).unwrap();
        assert_eq!(a.clusters(), b.clusters());
        let bad = RejectionParams {
            window_px: 4,
            ..params
        };
        assert_eq!(
            reject_capture(&mut a, &bad).unwrap_err().kind(),
            ErrorKind::Parameter
        );
    }
}
