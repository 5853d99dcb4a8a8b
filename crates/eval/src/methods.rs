//! The methods compared: piaf's and the ones a user would pick instead, each run on one
//! render the same way for the charts and for the stability suite.

use std::time::Instant;

use piaf_filter::{EnergyParams, FilterParams, Mixing, keep_energy};
use piaf_format::Capture;
use piaf_rejection::{RejectionParams, reject};

use crate::log::EvalError;

/// A compared method, in chart order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The path-traced image, unfiltered.
    PathTracing,
    /// The paper's baseline: a cross-bilateral filter on the radiance.
    CrossBilateral,
    /// piaf's Poisson filter without noise removal.
    PoissonAlone,
    /// piaf's Poisson filter after noise removal (its default d, the capture's samples
    /// per pixel clamped to 4..=16), with the energy step: what `piaf filter` gives.
    Piaf,
    /// Intel Open Image Denoise on the path-traced image (when built with `oidn`).
    Oidn,
    /// OIDN on the image without the lone outliers piaf's noise removal flags, their
    /// energy spread back over it first (the energy step); flagged light with support
    /// stays (`piaf_filter::oidn_input_after_noise_removal`); where no sample met a
    /// surface that reflects light, at most the path-traced value.
    RejectionOidn,
}

impl Method {
    pub const ALL: [Method; 6] = [
        Method::PathTracing,
        Method::CrossBilateral,
        Method::PoissonAlone,
        Method::Piaf,
        Method::Oidn,
        Method::RejectionOidn,
    ];

    /// Its name in tables and charts.
    pub fn label(self) -> &'static str {
        match self {
            Method::PathTracing => "path tracing",
            Method::CrossBilateral => "cross-bilateral",
            Method::PoissonAlone => "Poisson, no rejection",
            Method::Piaf => "Poisson + rejection",
            Method::Oidn => "OIDN",
            Method::RejectionOidn => "rejection + OIDN",
        }
    }

    /// The methods this build can run: the OIDN ones only with the `oidn` feature.
    pub fn available() -> Vec<Method> {
        Self::ALL
            .into_iter()
            .filter(|m| piaf_filter::OIDN_AVAILABLE || !m.is_oidn())
            .collect()
    }

    fn is_oidn(self) -> bool {
        matches!(self, Method::Oidn | Method::RejectionOidn)
    }

    /// Whether it needs the clustered render (path tracing and OIDN alone do not).
    pub fn uses_clusters(self) -> bool {
        !matches!(self, Method::PathTracing | Method::Oidn)
    }
}

/// The name (`piaf eval --mixing`) of a mixing other than the default, which the pages
/// then state; `None` for the default.
pub fn mixing_note(mixing: Mixing) -> Option<&'static str> {
    (mixing != FilterParams::paper().mixing).then(|| piaf_filter::mixing_name(mixing))
}

/// One method's image of a render, and the time its own stages took.
pub struct MethodRun {
    pub method: Method,
    pub image: Vec<[f32; 3]>,
    pub rejection_s: f64,
    pub filter_s: f64,
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let start = Instant::now();
    let value = f();
    (value, start.elapsed().as_secs_f64())
}

/// Every method of [`Method::available`], in order, on one render: its path-traced
/// `image` and its `capture`, whose outlier bits the noise removal sets on the way. The
/// Poisson filter mixes with `mixing` (`piaf eval --mixing`; the default's is
/// [`Mixing::Binned`]).
pub fn run_methods(
    capture: &mut Capture,
    image: &[[f32; 3]],
    mixing: Mixing,
) -> Result<Vec<MethodRun>, EvalError> {
    use piaf_filter::{Method as Filter, filter};
    let params = FilterParams {
        mixing,
        ..FilterParams::paper()
    };
    let run = |method, image, rejection_s, filter_s| MethodRun {
        method,
        image,
        rejection_s,
        filter_s,
    };
    let mut runs = vec![run(Method::PathTracing, image.to_vec(), 0.0, 0.0)];
    let (cb, cb_s) = time(|| filter(capture, Filter::CrossBilateral, &params));
    runs.push(run(Method::CrossBilateral, cb?, 0.0, cb_s));
    let (raw, raw_s) = time(|| filter(capture, Filter::Poisson, &params));
    runs.push(run(Method::PoissonAlone, raw?, 0.0, raw_s));
    // As `piaf filter` runs it: graded thresholds with the binned mixing only
    // (`FilterRequest::check`).
    let rejection = RejectionParams {
        graded: mixing == Mixing::Binned,
        ..RejectionParams::for_samples(capture.header().samples_per_pixel)
    };
    let (rejected, rej_s) = time(|| reject(capture, &rejection));
    rejected?;
    // What `piaf filter` gives users: the energy step follows noise removal.
    let (piaf, piaf_s) = time(|| {
        let mut image = filter(capture, Filter::Poisson, &params)?;
        keep_energy(capture, &mut image, &EnergyParams::default()).map(|_| image)
    });
    runs.push(run(Method::Piaf, piaf?, rej_s, piaf_s));
    if piaf_filter::OIDN_AVAILABLE {
        let (denoised, oidn_s) = time(|| piaf_filter::oidn(capture, image));
        runs.push(run(Method::Oidn, denoised?, 0.0, oidn_s));
        // What `piaf filter --method oidn --density d` does with the default d: noise
        // removal with that d in every layer (a d given is not graded), then the energy
        // step spreads what it rejected over OIDN's input.
        let rejection = RejectionParams {
            graded: false,
            ..rejection
        };
        let (rejected, rej_s) = time(|| reject(capture, &rejection));
        rejected?;
        let energy = EnergyParams::default();
        let (denoised, oidn_s) =
            time(|| piaf_filter::oidn_without_outliers(capture, Some(&energy)));
        runs.push(run(Method::RejectionOidn, denoised?.0, rej_s, oidn_s));
    }
    Ok(runs)
}
