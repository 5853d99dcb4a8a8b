//! High intensity noise removal (Doidge & Jones, "Probabilistic Illumination-Aware
//! Filtering for Monte Carlo Rendering", §4.2, Eqn. 7, Algorithm 1): flags as outliers
//! the bright clusters that too few similar samples support, in the pixel and in its
//! σ×σ neighbourhood.
//!
//! piaf adds one test to the paper's (`radiance`, on unless the parameters are the
//! paper's): a cluster of a layer past the first whose radiance per sample nothing in
//! its window comes near, a firefly of a path's throughput that the irradiance does not
//! show.
//!
//! A pure function of the capture's clusters (their flags are ignored and overwritten)
//! and of the parameters, so it can be rerun with other parameters at any time. It never
//! touches a file: the caller gives it a copy-on-write or in-memory capture.

#![forbid(unsafe_code)]

mod radiance;

use piaf_format::{Capture, CaptureError, ClusterStatistics, LayerDescription, overlap};
use rayon::prelude::*;

pub use radiance::{RADIANCE_SUPPORT_RATIO, RADIANCE_SUPPORT_SAMPLES};

/// Parameters of noise removal (paper defaults: d = 4, µ = 0.5, σ = 11; piaf's default
/// d follows the capture's sample count, [`default_density`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RejectionParams {
    /// Density threshold d: a cluster needs this many similar samples (≥ 0; 0 flags
    /// nothing).
    pub density: u32,
    /// Luminance similarity µ, a fraction > 0.
    pub mu: f32,
    /// Window width σ in pixels, odd, ≥ 1.
    pub window_px: u32,
    /// Also the radiance test (`radiance`; piaf's, not the paper's).
    pub radiance_test: bool,
    /// In the layers of longer paths, each cluster's own d (piaf's, not the paper's):
    /// the capture's samples per pixel clamped to 4..=D, with D between 16 and 64 by the
    /// cluster's contents ([`graded_density`]). `density` is then unused in those layers.
    pub graded: bool,
}

/// The density threshold piaf uses unless told: the capture's samples per pixel, clamped
/// to the paper's d = 4 from below and to 16 from above (docs/filter.md, "The density
/// threshold").
///
/// Why it grows with n: d is the number of similar samples a bright feature needs in the
/// window before it is trusted. With a fixed d = 4, a few one-sample caustic paths in
/// adjacent pixels support each other once n is 8 or more and are spread by the filter,
/// so the error of `water` rose from 4 to 16 spp. Up to 16 the threshold keeps pace with
/// the samples a real feature gathers; above it is fixed, so the rejected share of a
/// feature still falls as n grows and the estimator stays consistent. At 1–4 spp it is
/// the paper's d = 4.
pub fn default_density(samples_per_pixel: u32) -> u32 {
    samples_per_pixel.clamp(4, 16)
}

/// The smallest and largest upper clamp D of [`graded_density`].
pub const GRADED_CAP: (u32, u32) = (16, 64);

/// Whether a layer's clusters get the graded threshold: layers of paths of three
/// vertices or more (the paper's third layer, v ≥ 3), where caustics are.
pub fn is_graded_layer(layer: &LayerDescription) -> bool {
    layer.first_vertex >= 3
}

/// The density threshold of cluster `c` of a layer of longer paths in a capture of
/// `samples_per_pixel`: n clamped to 4..=D, where D = 16 · 4^u, u in [0, 1) a hash of the
/// cluster's sums, luminance range and count (not of its flag, nor of where it lies, so
/// a band of rows flags what the whole image does). So a cluster whose window holds S
/// similar samples, 16 ≤ S ≤ 64, is kept with probability log₄(S / 16) and otherwise
/// flagged, its light then spread by the energy step (docs/filter.md, "A graded
/// threshold for the longer paths").
///
/// Why: with one d for every cluster, the caustic light of `water`'s ceiling passed from
/// flagged (spread smoothly) to kept (filtered into blotches of the window's size) as the
/// count grew, and the error rose from 32 to 64 spp. The mean of the images at d = 16,
/// 32 and 64 fell at every doubling; a threshold drawn per cluster from that range is
/// that mean's step from spread to kept, made in one filter. At 16 spp or fewer it is
/// the default d, n clamped to 4..=16.
pub fn graded_density(samples_per_pixel: u32, c: &ClusterStatistics) -> u32 {
    let (lo, hi) = GRADED_CAP;
    if samples_per_pixel <= lo {
        // Every D is at least n: the default d, and no hash to compute.
        return default_density(samples_per_pixel);
    }
    let u = unit_hash(c);
    // D = lo · (hi / lo)^u; a cluster of S ≥ d similar samples is kept.
    let cap = (lo as f64 * ((hi / lo) as f64).powf(u)).ceil() as u32;
    samples_per_pixel.clamp(4, cap.clamp(lo, hi))
}

/// A number in [0, 1) from a cluster's fields, the same for the same cluster at every
/// run (splitmix64's finaliser over the fields' bits).
fn unit_hash(c: &ClusterStatistics) -> f64 {
    let [r0, r1, r2] = c.radiance;
    let [i0, i1, i2] = c.irradiance;
    let bits = [r0, r1, r2, i0, i1, i2, c.min, c.max]
        .map(|v| v.to_bits() as u64)
        .into_iter()
        .chain([c.n_samples() as u64]);
    let mut x = 0x243F_6A88_85A3_08D3u64;
    for b in bits {
        x = (x ^ b).wrapping_add(0x9E37_79B9_7F4A_7C15);
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        x ^= x >> 31;
    }
    (x >> 11) as f64 / (1u64 << 53) as f64
}

impl RejectionParams {
    /// Algorithm 1 with the paper's d, µ and σ, and nothing else.
    pub fn paper() -> Self {
        Self {
            density: 4,
            mu: 0.5,
            window_px: 11,
            radiance_test: false,
            graded: false,
        }
    }

    /// piaf's default for a capture of `samples_per_pixel`: the paper's µ and σ, piaf's
    /// default d ([`default_density`]), graded in the layers of longer paths
    /// ([`graded_density`]), and the radiance test.
    pub fn for_samples(samples_per_pixel: u32) -> Self {
        Self {
            density: default_density(samples_per_pixel),
            radiance_test: true,
            graded: true,
            ..Self::paper()
        }
    }

    /// The thresholds, for a person: "16", or "16, 16 to 64 by cluster in the layers of
    /// longer paths" where the graded threshold can exceed `density`.
    pub fn describe_density(&self, samples_per_pixel: u32) -> String {
        let most = samples_per_pixel.clamp(4, GRADED_CAP.1);
        if self.graded && most > self.density {
            format!(
                "{}, {} to {most} by cluster in the layers of longer paths",
                self.density,
                samples_per_pixel.clamp(4, GRADED_CAP.0)
            )
        } else {
            self.density.to_string()
        }
    }

    /// The threshold of cluster `c` of `layer` in a capture of `samples_per_pixel`.
    pub fn density_of(
        &self,
        layer: &LayerDescription,
        samples_per_pixel: u32,
        c: &ClusterStatistics,
    ) -> u32 {
        if self.graded && is_graded_layer(layer) {
            graded_density(samples_per_pixel, c)
        } else {
            self.density
        }
    }

    pub fn check(&self) -> Result<(), ParamsError> {
        if !(self.mu.is_finite() && self.mu > 0.0) {
            return Err(ParamsError(format!(
                "mu = {} must be a positive number",
                self.mu
            )));
        }
        if self.window_px == 0 || self.window_px.is_multiple_of(2) || self.window_px > 255 {
            return Err(ParamsError(format!(
                "window σ = {} must be odd and in 1..=255",
                self.window_px
            )));
        }
        Ok(())
    }
}

/// A parameter out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid noise removal parameter: {0}")]
pub struct ParamsError(pub String);

#[derive(Debug, thiserror::Error)]
pub enum RejectionError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error("capture {0} is mapped read-only; open it copy-on-write or in memory")]
    ReadOnly(String),
}

/// What noise removal flagged (the last column of the paper's Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RejectionReport {
    pub n_clusters: u64,
    pub n_outlier_clusters: u64,
    pub n_samples: u64,
    pub n_outlier_samples: u64,
}

impl RejectionReport {
    /// Share of samples flagged, 0..1.
    pub fn sample_share(&self) -> f64 {
        if self.n_samples == 0 {
            0.0
        } else {
            self.n_outlier_samples as f64 / self.n_samples as f64
        }
    }

    /// Share of clusters flagged, 0..1.
    pub fn cluster_share(&self) -> f64 {
        if self.n_clusters == 0 {
            0.0
        } else {
            self.n_outlier_clusters as f64 / self.n_clusters as f64
        }
    }
}

/// The outlier flag of every cluster of `capture` (indexed like `capture.clusters()`).
///
/// Algorithm 1 as printed: Lmax (the highest accepted luminance, carried from layer to
/// layer) rises only for a cluster accepted by its own pixel's density or by min ≤ Lmax
/// (line 20); one accepted through the window's density leaves it (line 18 skips to
/// line 21).
pub fn find_outliers(
    capture: &Capture,
    params: &RejectionParams,
) -> Result<Vec<bool>, RejectionError> {
    params.check()?;
    capture.check_cluster_index()?;
    let h = capture.header();
    let (w, ht) = (h.width as usize, h.height as usize);
    let n_layers = h.n_layers();
    let half = (params.window_px / 2) as usize;
    let clusters = capture.clusters();
    let mut flags = vec![false; clusters.len()];
    // Each pixel's flags are independent of every other pixel's: compute them in
    // parallel as lists of cluster indices, then set them.
    let outliers: Vec<Vec<usize>> = (0..w * ht)
        .into_par_iter()
        .map(|pixel| {
            let (x, y) = (pixel % w, pixel / w);
            let mut out = Vec::new();
            let mut l_max = 0.0f32; // Alg. 1 line 2: carries from layer to layer
            for layer in 0..n_layers {
                let range = capture.cluster_range(layer, pixel);
                let own = &clusters[range.clone()];
                let mut density: u64 = 0; // line 4
                // Lines 5–24: from the brightest cluster down.
                for k in (0..own.len()).rev() {
                    let c = &own[k];
                    let d = params.density_of(&h.layers[layer], h.samples_per_pixel, c);
                    density += c.n_samples() as u64; // line 8
                    // Lines 9–10: accepted by the pixel's own density, or below Lmax.
                    if density >= d as u64 || c.min <= l_max {
                        l_max = l_max.max(c.max); // lines 19–20
                        break; // lines 21–23 accept this cluster and every dimmer one
                    }
                    // Lines 11–18: accepted through the neighbours. Line 18 jumps to
                    // line 21, past line 20: Lmax is not raised, so a dimmer cluster
                    // of a later layer still needs support of its own.
                    if neighbours_reach_density(
                        capture,
                        layer,
                        (x, y),
                        (w, ht),
                        half,
                        c,
                        (d, params.mu),
                        &mut density,
                    ) {
                        break; // lines 21–23
                    }
                    out.push(range.start + k);
                }
            }
            out
        })
        .collect();
    for i in outliers.into_iter().flatten() {
        flags[i] = true;
    }
    if params.radiance_test {
        for i in radiance::radiance_outliers(capture, params, &flags) {
            flags[i] = true;
        }
    }
    Ok(flags)
}

/// Alg. 1 lines 12–18: adds the counts of every overlapping cluster (Eqn. 7) of every
/// other pixel in the window, stopping once `density` reaches d.
///
/// A layer's clusters are stored pixel after pixel, so each window row's clusters are
/// one run of the cluster array (the centre row's two, either side of the pixel's own):
/// the walk reads them in the same order as pixel by pixel, with no index lookup per
/// pixel (the cluster index was checked by `find_outliers`). Where the walk stops does
/// not change what is flagged: once d is reached the cluster and every dimmer one are
/// accepted, and a walk that fails has counted the whole window.
#[allow(clippy::too_many_arguments)]
fn neighbours_reach_density(
    capture: &Capture,
    layer: usize,
    (x, y): (usize, usize),
    (w, h): (usize, usize),
    half: usize,
    c: &ClusterStatistics,
    (d, mu): (u32, f32),
    density: &mut u64,
) -> bool {
    let clusters = capture.clusters();
    let index = &capture.cluster_index()[layer * w * h..];
    let start_of = |pixel: usize| index[pixel] as usize;
    let d = d as u64;
    let mut reaches = |run: &[ClusterStatistics]| {
        for cp in run {
            if overlap((cp.min, cp.max), (c.min, c.max), mu) > 0.0 {
                *density += cp.n_samples() as u64;
                if *density >= d {
                    return true;
                }
            }
        }
        false
    };
    let (x0, x1) = (x.saturating_sub(half), (x + half + 1).min(w));
    for qy in y.saturating_sub(half)..(y + half + 1).min(h) {
        let row = qy * w;
        let (first, end) = (start_of(row + x0), start_of(row + x1));
        // Reading: the pixel's own clusters are already counted (line 8).
        let found = if qy == y {
            let (own, own_end) = (start_of(row + x), start_of(row + x + 1));
            reaches(&clusters[first..own]) || reaches(&clusters[own_end..end])
        } else {
            reaches(&clusters[first..end])
        };
        if found {
            return true;
        }
    }
    false
}

/// Runs noise removal on a writable capture: sets every cluster's outlier flag (clearing
/// earlier ones) and reports what was flagged.
pub fn reject(
    capture: &mut Capture,
    params: &RejectionParams,
) -> Result<RejectionReport, RejectionError> {
    let flags = find_outliers(capture, params)?;
    let path = capture.path().display().to_string();
    let clusters = capture
        .clusters_mut()
        .ok_or(RejectionError::ReadOnly(path))?;
    let mut report = RejectionReport::default();
    for (c, &flag) in clusters.iter_mut().zip(&flags) {
        // Only where the bit changes: in a copy-on-write mapping a write copies its page,
        // and most clusters are not outliers (at 1024², 16 spp, every page of the cluster
        // section was copied, a fifth of a second in one thread).
        if c.is_outlier() != flag {
            c.set_outlier(flag);
        }
        let n = c.n_samples() as u64;
        report.n_clusters += 1;
        report.n_samples += n;
        if flag {
            report.n_outlier_clusters += 1;
            report.n_outlier_samples += n;
        }
    }
    Ok(report)
}

/// Clears every outlier flag (rejection off).
pub fn clear(capture: &mut Capture) -> Result<(), RejectionError> {
    let path = capture.path().display().to_string();
    for c in capture
        .clusters_mut()
        .ok_or(RejectionError::ReadOnly(path))?
    {
        if c.is_outlier() {
            c.set_outlier(false);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use piaf_format::{CaptureBuilder, CaptureHeader};

    #[test]
    fn the_default_density_is_the_sample_count_clamped_to_4_to_16() {
        let d: Vec<u32> = [1, 2, 4, 8, 12, 16, 17, 256, u32::MAX]
            .map(default_density)
            .to_vec();
        assert_eq!(d, [4, 4, 4, 8, 12, 16, 16, 16, 16]);
        assert_eq!(RejectionParams::for_samples(64).density, 16);
        assert_eq!(RejectionParams::for_samples(1).mu, 0.5);
    }

    fn grey(n: u32, l: f32) -> ClusterStatistics {
        ClusterStatistics::from_parts([l * n as f32; 3], [l * n as f32; 3], l, l, n, false).unwrap()
    }

    /// A 9×9 one-layer capture: every pixel has 16 samples of luminance 1; the centre
    /// pixel's last sample is `centre_bright` instead.
    fn field(centre_bright: f32, neighbours_bright: u32) -> Capture {
        let mut h = CaptureHeader::with_paper_defaults(9, 9);
        h.layers.truncate(1);
        h.samples_per_pixel = 16;
        let mut b = CaptureBuilder::new(h);
        for p in 0..81 {
            b.sample_count[p] = 16;
            let bright_here = p == 40 || (p < neighbours_bright as usize);
            if bright_here {
                b.set_clusters(0, p, &[grey(15, 1.0), grey(1, centre_bright)]);
            } else {
                b.set_clusters(0, p, &[grey(16, 1.0)]);
            }
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    #[test]
    fn a_lone_bright_sample_is_flagged() {
        let mut c = field(1000.0, 0);
        let r = reject(&mut c, &RejectionParams::paper()).unwrap();
        assert_eq!(r.n_outlier_clusters, 1);
        assert_eq!(r.n_outlier_samples, 1);
        assert!(c.clusters_of(0, 40)[1].is_outlier());
        assert!(
            !c.clusters_of(0, 40)[0].is_outlier(),
            "the dimmer cluster is accepted"
        );
    }

    #[test]
    fn similar_bright_samples_in_the_window_are_kept() {
        // Pixels 0..9 (the top row) also hold one sample at ~1000: with the centre, 4 or
        // more similar samples lie in an 11×11 window.
        let mut c = field(1000.0, 9);
        let r = reject(&mut c, &RejectionParams::paper()).unwrap();
        assert_eq!(r.n_outlier_clusters, 0);
        // A 3×3 window does not reach the top row from the centre, and in the top row
        // each bright sample sees at most two others: all ten are flagged.
        let r = reject(
            &mut c,
            &RejectionParams {
                window_px: 3,
                ..RejectionParams::paper()
            },
        )
        .unwrap();
        assert!(c.clusters_of(0, 40)[1].is_outlier());
        assert_eq!(r.n_outlier_samples, 10);
        // With d = 3 the inner pixels of the top row (three bright samples each) are kept.
        let r = reject(
            &mut c,
            &RejectionParams {
                window_px: 3,
                density: 3,
                ..RejectionParams::paper()
            },
        )
        .unwrap();
        assert_eq!(
            r.n_outlier_samples, 3,
            "the centre and the two ends of the row"
        );
    }

    /// A 9×9 two-layer capture of 16 spp, for Lmax (Alg. 1 lines 18–20). Layer 0: the
    /// centre (40) and the top row's first three pixels each hold one sample at 100,
    /// so the centre's reaches d = 4 only through its neighbours; the corner (80) holds
    /// four, accepted by its own density. Layer 1: the centre and the corner each hold
    /// one sample at 50 (min ≤ 100), which nothing but each other resembles.
    fn two_layers() -> Capture {
        let mut h = CaptureHeader::with_paper_defaults(9, 9);
        h.layers.truncate(2);
        h.samples_per_pixel = 16;
        let mut b = CaptureBuilder::new(h);
        for p in 0..81 {
            b.sample_count[p] = 16;
            let layer_0 = match p {
                0..=2 | 40 => vec![grey(15, 1.0), grey(1, 100.0)],
                80 => vec![grey(12, 1.0), grey(4, 100.0)],
                _ => vec![grey(16, 1.0)],
            };
            b.set_clusters(0, p, &layer_0);
            let layer_1 = match p {
                40 | 80 => vec![grey(15, 0.5), grey(1, 50.0)],
                _ => vec![grey(16, 0.5)],
            };
            b.set_clusters(1, p, &layer_1);
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    #[test]
    fn only_a_cluster_accepted_by_its_own_pixel_raises_l_max() {
        let mut c = two_layers();
        let r = reject(&mut c, &RejectionParams::paper()).unwrap();
        // Layer 0: every bright cluster has support (the centre's through the window).
        for p in [0, 1, 2, 40, 80] {
            assert!(!c.clusters_of(0, p)[1].is_outlier(), "layer 0, pixel {p}");
        }
        // Layer 1: the corner's sample at 50 lies below the corner's Lmax of 100 (its
        // own four samples raised it, line 20) and is kept. The centre's Lmax is still
        // 0 (accepted through the window, line 18 skips line 20), so its sample at 50
        // needs support of its own: the corner's one sample is not enough.
        assert!(!c.clusters_of(1, 80)[1].is_outlier(), "the corner is kept");
        assert!(
            c.clusters_of(1, 40)[1].is_outlier(),
            "the centre is flagged"
        );
        assert_eq!(r.n_outlier_clusters, 1);
        assert_eq!(r.n_outlier_samples, 1);
    }

    #[test]
    fn density_zero_flags_nothing_and_reruns_are_pure() {
        let mut c = field(1000.0, 0);
        let fresh = find_outliers(&c, &RejectionParams::paper()).unwrap();
        reject(
            &mut c,
            &RejectionParams {
                density: 100,
                ..RejectionParams::paper()
            },
        )
        .unwrap();
        reject(&mut c, &RejectionParams::paper()).unwrap();
        let again: Vec<bool> = c.clusters().iter().map(|x| x.is_outlier()).collect();
        assert_eq!(
            again, fresh,
            "rerunning with other parameters and back gives a fresh run's bits"
        );
        let r = reject(
            &mut c,
            &RejectionParams {
                density: 0,
                ..RejectionParams::paper()
            },
        )
        .unwrap();
        assert_eq!(r.n_outlier_clusters, 0);
    }

    /// Algorithm 1 walked pixel by pixel, each neighbour's clusters looked up on their
    /// own: what `find_outliers` computed before its walk read window rows as runs.
    fn outliers_pixel_by_pixel(capture: &Capture, params: &RejectionParams) -> Vec<bool> {
        let h = capture.header();
        let (w, ht) = (h.width as usize, h.height as usize);
        let half = (params.window_px / 2) as usize;
        let clusters = capture.clusters();
        let mut flags = vec![false; clusters.len()];
        for pixel in 0..w * ht {
            let (x, y) = (pixel % w, pixel / w);
            let mut l_max = 0.0f32;
            for layer in 0..h.n_layers() {
                let range = capture.cluster_range(layer, pixel);
                let mut density = 0u64;
                'clusters: for k in range.clone().rev() {
                    let c = &clusters[k];
                    let d = params.density_of(&h.layers[layer], h.samples_per_pixel, c) as u64;
                    density += c.n_samples() as u64;
                    if density >= d || c.min <= l_max {
                        l_max = l_max.max(c.max);
                        break;
                    }
                    for qy in y.saturating_sub(half)..(y + half + 1).min(ht) {
                        for qx in x.saturating_sub(half)..(x + half + 1).min(w) {
                            if (qx, qy) == (x, y) {
                                continue;
                            }
                            for cp in &clusters[capture.cluster_range(layer, qy * w + qx)] {
                                if overlap((cp.min, cp.max), (c.min, c.max), params.mu) > 0.0 {
                                    density += cp.n_samples() as u64;
                                    if density >= d {
                                        break 'clusters;
                                    }
                                }
                            }
                        }
                    }
                    flags[k] = true;
                }
            }
        }
        flags
    }

    #[test]
    fn window_rows_read_as_runs_flag_what_the_pixel_by_pixel_walk_flags() {
        let mut flagged = 0;
        for (seed, (w, h)) in [(1, (13, 9)), (2, (1, 7)), (3, (8, 1)), (4, (20, 20))] {
            // 64 spp, so that the graded thresholds of the third layer differ from d.
            let mut data = piaf_format::random_capture(w, h, 3, 6, 64, seed);
            // Bright clusters, some alone, some beside others, so that walks fail and
            // succeed at every place in the window.
            for (i, c) in data.clusters.iter_mut().enumerate() {
                if i % 7 == 0 {
                    let scale = if i % 3 == 0 { 40.0 } else { 9.0 };
                    c.min *= scale;
                    c.max *= scale;
                }
            }
            let c = Capture::from_data(&data).unwrap();
            for density in [0, 1, 4, 16, 64, 1000] {
                for window_px in [1, 3, 5, 11, 31] {
                    for (mu, graded) in [(0.1, false), (0.5, false), (0.5, true), (2.0, true)] {
                        let params = RejectionParams {
                            density,
                            mu,
                            window_px,
                            radiance_test: false,
                            graded,
                        };
                        let fast = find_outliers(&c, &params).unwrap();
                        assert_eq!(fast, outliers_pixel_by_pixel(&c, &params), "{params:?}");
                        flagged += fast.iter().filter(|&&f| f).count();
                    }
                }
            }
        }
        assert!(flagged > 100, "the cases flag something: {flagged}");
    }

    #[test]
    fn bad_parameters_are_refused() {
        let c = field(1.0, 0);
        for p in [
            RejectionParams {
                window_px: 4,
                ..RejectionParams::paper()
            },
            RejectionParams {
                window_px: 0,
                ..RejectionParams::paper()
            },
            RejectionParams {
                mu: 0.0,
                ..RejectionParams::paper()
            },
            RejectionParams {
                mu: f32::NAN,
                ..RejectionParams::paper()
            },
        ] {
            assert!(
                matches!(find_outliers(&c, &p), Err(RejectionError::Params(_))),
                "{p:?}"
            );
        }
    }

    #[test]
    fn read_only_mappings_are_refused() {
        let dir = std::env::temp_dir().join(format!("piaf-rejection-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.capture");
        field(1.0, 0).to_data().write_atomic(&path).unwrap();
        let mut ro = Capture::open(&path).unwrap();
        assert!(matches!(
            reject(&mut ro, &RejectionParams::paper()),
            Err(RejectionError::ReadOnly(_))
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn bright(l: f32) -> ClusterStatistics {
        ClusterStatistics::from_parts([l, 0.5 * l, 0.25 * l], [l; 3], l, l, 1, false).unwrap()
    }

    #[test]
    fn graded_thresholds_are_log_uniform_from_16_to_64() {
        let clusters: Vec<_> = (0..20_000).map(|i| bright(100.0 + i as f32)).collect();
        let d: Vec<u32> = clusters.iter().map(|c| graded_density(256, c)).collect();
        assert!(d.iter().all(|&d| (16..=64).contains(&d)));
        let share = |x: u32| d.iter().filter(|&&d| d <= x).count() as f64 / d.len() as f64;
        // P(D ≤ x) = log₄(x / 16).
        for x in [22, 32, 45] {
            let expected = (x as f64 / 16.0).log(4.0);
            assert!((share(x) - expected).abs() < 0.015, "x = {x}: {}", share(x));
        }
        // n clamps it: below 16 spp every cluster has d = n clamped to 4..
        for (spp, c) in [(1, 4), (8, 8), (16, 16)] {
            assert!(clusters.iter().all(|k| graded_density(spp, k) == c));
        }
        let at_32: Vec<u32> = clusters.iter().map(|c| graded_density(32, c)).collect();
        assert!(at_32.iter().all(|&d| (16..=32).contains(&d)));
        // Its own flag does not move a cluster's threshold.
        let mut flagged = clusters[7];
        flagged.set_outlier(true);
        assert_eq!(graded_density(256, &flagged), d[7]);
    }

    /// A 9×9 capture of 64 spp in the paper's three layers: in 32 of its pixels every
    /// layer holds one sample near 1000 (each a little different), so a window of 17,
    /// which covers the image from any pixel, gives each of them S = 32 similar samples.
    fn supported_by_32() -> Capture {
        let mut h = CaptureHeader::with_paper_defaults(9, 9);
        h.samples_per_pixel = 64;
        let mut b = CaptureBuilder::new(h);
        for p in 0..81 {
            b.sample_count[p] = 64;
            for layer in 0..3 {
                if p % 5 < 2 && p < 80 {
                    b.set_clusters(layer, p, &[grey(63, 1.0), bright(1000.0 + p as f32)]);
                } else {
                    b.set_clusters(layer, p, &[grey(64, 1.0)]);
                }
            }
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    #[test]
    fn the_layer_of_longer_paths_keeps_a_share_of_its_supported_clusters() {
        let c = supported_by_32();
        let bright_ones = (0..80).filter(|p| p % 5 < 2).count();
        assert_eq!(bright_ones, 32);
        let flagged_in = |params: &RejectionParams, layer: usize| {
            let flags = find_outliers(&c, params).unwrap();
            flags[c.cluster_range(layer, 0).start..c.cluster_range(layer, 80).end]
                .iter()
                .filter(|&&f| f)
                .count()
        };
        let graded = RejectionParams {
            radiance_test: false,
            window_px: 17,
            ..RejectionParams::for_samples(64)
        };
        assert_eq!(graded.density, 16);
        // Direct light and one bounce: d = 16, reached.
        assert_eq!(flagged_in(&graded, 0), 0);
        assert_eq!(flagged_in(&graded, 1), 0);
        // Longer paths: kept where the cluster's D ≤ 32 (P = 1/2), flagged where not.
        let expected = c
            .clusters()
            .iter()
            .skip(c.cluster_range(2, 0).start)
            .filter(|k| k.n_samples() == 1 && graded_density(64, k) > 32)
            .count();
        assert_eq!(flagged_in(&graded, 2), expected);
        assert!((8..=24).contains(&expected), "{expected} of 32 flagged");
        // A d given is every layer's.
        let given = RejectionParams {
            graded: false,
            ..graded
        };
        assert_eq!(flagged_in(&given, 2), 0);
        assert_eq!(given.describe_density(64), "16", "a given d is one number");
        assert_eq!(
            graded.describe_density(64),
            "16, 16 to 64 by cluster in the layers of longer paths"
        );
        assert_eq!(graded.describe_density(16), "16");
    }
}
