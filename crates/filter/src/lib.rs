//! Filters a capture into an image (Doidge & Jones, "Probabilistic Illumination-Aware
//! Filtering for Monte Carlo Rendering", §5, Eqns. 8–14, Algorithm 2), and the paper's
//! baseline, a cross-bilateral filter on the radiance.
//!
//! Both read a capture and never write it; outlier clusters (flagged by
//! `piaf-rejection`, or none) are left out of the Poisson filter, and `keep_energy`
//! spreads their energy back over its image. The image is linear RGB, row 0 at the top.
//!
//! For a denoiser from outside, Intel Open Image Denoise (`oidn_denoise`, behind the
//! `oidn` feature), it also gives the path-traced image without the outlier clusters
//! (`image_without_outliers`) and the per-pixel albedo (`albedo`); `oidn` runs it on a
//! capture.

// `unsafe` only for the calls of the copies compiled for x86-64-v3 (`poisson::gather`,
// `poisson::patches`, `poisson::binned`), made only where the CPU has it (`simd`).
#![deny(unsafe_code)]

mod cross_bilateral;
mod energy;
mod geometry;
mod oidn;
mod outliers;
mod params;
mod poisson;
mod simd;

pub use cross_bilateral::{albedo, cross_bilateral};
pub use energy::{
    EnergyParams, EnergyReport, SupportSplit, keep_energy, rejected_radiance_by_layer,
    rejected_radiance_with_layers, split_by_support, spread_rejected,
};
pub use geometry::GeometryParams;
pub use oidn::{
    OIDN_AVAILABLE, oidn, oidn_denoise, oidn_input_after_noise_removal, oidn_on_path_traced,
    oidn_without_outliers,
};
pub use outliers::image_without_outliers;
pub use params::{
    DEFAULT_PATCH_RADIUS, FilterError, FilterParams, MAX_PATCH_RADIUS, MIXING_NAMES, Method,
    Mixing, Progress, mixing_name,
};
pub use poisson::{
    BinScales, PoissonFilter, poisson_filter, poisson_filter_layer, poisson_filter_observed,
    poisson_filter_with_bin_scales,
};

/// Runs `method` on `capture`.
pub fn filter(
    capture: &piaf_format::Capture,
    method: Method,
    params: &FilterParams,
) -> Result<Vec<[f32; 3]>, FilterError> {
    filter_observed(capture, method, params, None, None)
}

/// [`filter`] (with `scales`, [`filter_with_bin_scales`]), calling `progress(done,
/// total)`, if given, as the Poisson filter gets through the pieces of the image (the
/// other methods take a fraction of its time and do not call it). The image is the
/// same.
pub fn filter_observed(
    capture: &piaf_format::Capture,
    method: Method,
    params: &FilterParams,
    scales: Option<&BinScales>,
    progress: Option<Progress>,
) -> Result<Vec<[f32; 3]>, FilterError> {
    params.check()?;
    match method {
        Method::Poisson => {
            let scales = scales.filter(|_| params.mixing == Mixing::Binned);
            poisson_filter_observed(capture, params, scales, progress)
        }
        Method::CrossBilateral => cross_bilateral(capture, params),
        Method::None => Ok(capture.radiance().to_vec()),
    }
}

/// [`filter`], the binned mixing's bins placed by `scales` ([`BinScales::of`] the whole
/// capture, where `capture` is a band of its rows) instead of by `capture`'s own; the
/// other methods and mixings do not use them.
pub fn filter_with_bin_scales(
    capture: &piaf_format::Capture,
    method: Method,
    params: &FilterParams,
    scales: &BinScales,
) -> Result<Vec<[f32; 3]>, FilterError> {
    filter_observed(capture, method, params, Some(scales), None)
}
