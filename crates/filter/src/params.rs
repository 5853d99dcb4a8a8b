//! The filters' parameters (`FilterParams`, `Mixing`, which `Method`) and their error.
//! Apart from `lib.rs` because every filter module reads them, and `lib.rs` uses those
//! modules: no file of the crate uses one that uses it back.

use piaf_format::CaptureError;

use crate::geometry::GeometryParams;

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
    /// The consistent and binned mixings' similarity test compares the window pixel's
    /// and p's patches of (2r + 1)² pixels, r = `patch_radius` in 0..=2 (0: the two
    /// pixels alone; docs/filter.md, "The similarity test between patches"). The other
    /// mixings do not use it.
    pub patch_radius: u32,
}

impl FilterParams {
    /// The paper's parameter values (σ = 11, µ = 0.5) with the default, binned
    /// mixing; `Mixing::Paper` gives the paper's reading of step 4 as well.
    pub fn paper() -> Self {
        Self {
            window_px: 11,
            mu: 0.5,
            geometry: GeometryParams::default_for_window(11),
            mixing: Mixing::Binned,
            patch_radius: DEFAULT_PATCH_RADIUS,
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

    /// The patch radius the Poisson filter uses: `patch_radius` with the consistent and
    /// binned mixings, 0 with the others (which have no similarity test). The filter reads the
    /// pixels up to σ/2 plus this many pixels away.
    pub fn patch_radius_used(&self) -> u32 {
        match self.mixing {
            Mixing::Consistent | Mixing::Binned => self.patch_radius,
            _ => 0,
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
        if self.patch_radius > MAX_PATCH_RADIUS {
            return bad(format!(
                "patch radius = {} must be in 0..={MAX_PATCH_RADIUS}",
                self.patch_radius
            ));
        }
        if let Mixing::Prior(tau) = self.mixing
            && !(tau.is_finite() && tau >= 0.0)
        {
            return bad(format!("mixture prior τ = {tau} must be a number ≥ 0"));
        }
        self.geometry.check().map_err(FilterError::Params)
    }
}

/// The default [`FilterParams::patch_radius`]: 3 × 3 patches (docs/filter.md, "The
/// similarity test between patches").
pub const DEFAULT_PATCH_RADIUS: u32 = 1;

/// The largest [`FilterParams::patch_radius`]: a patch's pixels are the bits of a `u32`.
pub const MAX_PATCH_RADIUS: u32 = 2;

/// The mixings that have a name (`--mixing`, `mixing=`); the mixture prior is given
/// by its τ instead (`--mixture-prior`, `mixture_prior=`).
pub const MIXING_NAMES: [(&str, Mixing); 3] = [
    ("binned", Mixing::Binned),
    ("consistent", Mixing::Consistent),
    ("paper", Mixing::Paper),
];

/// The name of a mixing ([`MIXING_NAMES`]); `prior` for the mixture prior.
pub fn mixing_name(mixing: Mixing) -> &'static str {
    MIXING_NAMES
        .iter()
        .find(|&&(_, m)| m == mixing)
        .map_or("prior", |&(n, _)| n)
}

/// How the Poisson filter mixes p's bands (its kernel clusters) into one value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mixing {
    /// A consistent estimator on p's own bands: every window pixel c gets one weight
    /// ω_c = W_g·W_n·exp(−χ²_pc / 2ν_pc) for all its bands, from how far its counts per
    /// band and gap, and its mean in each band both have samples in, lie from p's (a χ²
    /// statistic with ν_pc degrees of freedom; by default also those of the patches
    /// around the two, `patch_radius`); the pixel is Σ_c ω_c·R̂_cp / Σ_c ω_c·N_c
    /// over all bands, with each band's colour from p's own samples, shrunk toward the
    /// window's. One weight per pixel cannot tilt the mixture between bands, and as the
    /// sample count grows ω keeps only neighbours whose samples are distributed as p's
    /// (docs/filter.md). Its work per target grows with the clusters of its window.
    Consistent,
    /// The default: the consistent mixing's estimator on fixed luminance bins instead
    /// of p's bands: each pixel's histogram of its samples over the bins, and its
    /// patch's, is made once, so that a target's work does not grow with the clusters
    /// of its window (docs/filter.md, "The binned mixing").
    Binned,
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

/// Told how far a long filter has got: `progress(done, total)` after each of its `total`
/// parts (`crate::filter_observed`). Called from the threads that do the work.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) + Sync);
