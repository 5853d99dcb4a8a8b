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

// One `unsafe` block, in `poisson::gather`: the call of the copy compiled for
// x86-64-v3, made only where the CPU has it (`simd`).
#![deny(unsafe_code)]

mod cross_bilateral;
mod energy;
mod geometry;
mod oidn;
mod outliers;
mod poisson;
mod simd;

pub use cross_bilateral::{albedo, cross_bilateral};
pub use energy::{EnergyParams, EnergyReport, keep_energy};
pub use geometry::GeometryParams;
pub use oidn::{OIDN_AVAILABLE, oidn_denoise};
pub use outliers::image_without_outliers;
pub use poisson::{PoissonFilter, poisson_filter, poisson_filter_layer};

use piaf_format::CaptureError;

/// Which filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The illumination-aware Poisson filter (the paper's method).
    Poisson,
    /// The paper's baseline: a cross-bilateral filter on the radiance.
    CrossBilateral,
    /// No filter: the path-traced image.
    None,
}

/// Parameters shared by both filters (paper defaults: σ = 11, µ = 0.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterParams {
    /// Window width σ in pixels, odd, 1..=127.
    pub window_px: u32,
    /// Luminance similarity µ of kernel clusters (Eqn. 7), > 0.
    pub mu: f32,
    pub geometry: GeometryParams,
    /// How the kernel clusters' filtered band means are mixed into the pixel
    /// (docs/filter.md, "Mixing the bands").
    pub mixing: Mixing,
}

impl FilterParams {
    /// The paper's parameter values (σ = 11, µ = 0.5) with the default, consistent
    /// mixing; `Mixing::Paper` gives the paper's reading of step 4 as well.
    pub fn paper() -> Self {
        Self {
            window_px: 11,
            mu: 0.5,
            geometry: GeometryParams::default_for_window(11),
            mixing: Mixing::Consistent,
        }
    }

    /// The paper's defaults with another window width.
    pub fn with_window(window_px: u32) -> Self {
        Self {
            window_px,
            geometry: GeometryParams::default_for_window(window_px),
            ..Self::paper()
        }
    }

    pub fn check(&self) -> Result<(), FilterError> {
        let bad = |m: String| Err(FilterError::Params(m));
        if self.window_px == 0 || self.window_px.is_multiple_of(2) || self.window_px > 127 {
            return bad(format!(
                "window σ = {} must be odd and in 1..=127",
                self.window_px
            ));
        }
        if !(self.mu.is_finite() && self.mu > 0.0) {
            return bad(format!("mu = {} must be a positive number", self.mu));
        }
        if let Mixing::Prior(tau) = self.mixing
            && !(tau.is_finite() && tau >= 0.0)
        {
            return bad(format!("mixture prior τ = {tau} must be a number ≥ 0"));
        }
        self.geometry.check().map_err(FilterError::Params)
    }
}

/// How the Poisson filter mixes p's bands (its kernel clusters) into one value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mixing {
    /// The default, a consistent estimator: every window pixel c gets one weight
    /// ω_c = W_g·W_n·exp(−χ²_pc / 2ν_pc) for all its bands, from how far its counts per
    /// band and gap, and its mean in each band both have samples in, lie from p's (a χ²
    /// statistic with ν_pc degrees of freedom); the pixel is Σ_c ω_c·R̂_cp / Σ_c ω_c·N_c
    /// over all bands, with each band's colour from p's own samples, shrunk toward the
    /// window's. One weight per pixel cannot tilt the mixture between bands, and as the
    /// sample count grows ω keeps only neighbours whose samples are distributed as p's
    /// (docs/filter.md).
    Consistent,
    /// The paper's reading (docs/filter.md): Σ_K Σ_c W·R̂ / Σ_K Σ_c W·N, each band
    /// in proportion to its Poisson-weighted count in the window. Biased by a factor
    /// that depends on the band and does not fall with the sample count (docs/filter.md).
    Paper,
    /// Band K gets the share (N_p^K + τ·m_K) / (N_p + τ) of its filtered per-sample
    /// mean, m_K its share of the window's weighted counts: p's own mixture of bands,
    /// shrunk toward the window's by a prior worth τ samples (τ ≥ 0).
    Prior(f32),
}

#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error("invalid filter parameter: {0}")]
    Params(String),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// Open Image Denoise failed, or this build does not have it.
    #[error("{0}")]
    Oidn(String),
}

/// Open Image Denoise on `color` (the capture's path-traced image, or the image without
/// its outlier clusters), with the capture's albedo and first-hit normal.
pub fn oidn(
    capture: &piaf_format::Capture,
    color: &[[f32; 3]],
) -> Result<Vec<[f32; 3]>, FilterError> {
    let h = capture.header();
    let albedo = albedo(capture);
    oidn_denoise(
        h.width as usize,
        h.height as usize,
        color,
        &albedo,
        capture.normal(),
    )
    .map_err(FilterError::Oidn)
}

/// Runs `method` on `capture`.
pub fn filter(
    capture: &piaf_format::Capture,
    method: Method,
    params: &FilterParams,
) -> Result<Vec<[f32; 3]>, FilterError> {
    params.check()?;
    match method {
        Method::Poisson => poisson_filter(capture, params),
        Method::CrossBilateral => cross_bilateral(capture, params),
        Method::None => Ok(capture.radiance().to_vec()),
    }
}
