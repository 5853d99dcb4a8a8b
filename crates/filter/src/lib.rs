//! Filters a capture into an image (Doidge & Jones, "Probabilistic Illumination-Aware
//! Filtering for Monte Carlo Rendering", §5, Eqns. 8–14, Algorithm 2), and the paper's
//! baseline, a cross-bilateral filter on the radiance.
//!
//! Both read a capture and never write it; outlier clusters (flagged by
//! `piaf-rejection`, or none) are left out of the Poisson filter, and `keep_energy`
//! spreads their energy back over its image. The image is linear RGB, row 0 at the top.

// One `unsafe` block, in `poisson::gather`: the call of the copy compiled for
// x86-64-v3, made only where the CPU has it (`simd`).
#![deny(unsafe_code)]

mod cross_bilateral;
mod energy;
mod geometry;
mod poisson;
mod simd;

pub use cross_bilateral::cross_bilateral;
pub use energy::{EnergyParams, EnergyReport, keep_energy};
pub use geometry::GeometryParams;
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
    /// How the kernel clusters' filtered radiances are mixed (ALGORITHM.md §4.5).
    /// `None`, the paper's reading: Σ_K Σ_c W·R̂ / Σ_K Σ_c W·N, each band in proportion
    /// to its weighted count in the window. `Some(τ)`: band K gets the share
    /// (N_p^K + τ·m_K) / (N_p + τ) of its filtered per-sample mean, m_K its share of the
    /// window's weighted counts: p's own mixture of bands, shrunk toward the window's by a
    /// prior worth τ samples. See docs/filter.md for what each does to which scene.
    pub mixture_prior: Option<f32>,
}

impl FilterParams {
    pub fn paper() -> Self {
        Self {
            window_px: 11,
            mu: 0.5,
            geometry: GeometryParams::default_for_window(11),
            mixture_prior: None,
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
        if let Some(tau) = self.mixture_prior
            && !(tau.is_finite() && tau >= 0.0)
        {
            return bad(format!("mixture prior τ = {tau} must be a number ≥ 0"));
        }
        self.geometry.check().map_err(FilterError::Params)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error("invalid filter parameter: {0}")]
    Params(String),
    #[error(transparent)]
    Capture(#[from] CaptureError),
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
