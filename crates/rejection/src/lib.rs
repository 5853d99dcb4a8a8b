//! High intensity noise removal (Doidge & Jones, "Probabilistic Illumination-Aware
//! Filtering for Monte Carlo Rendering", §4.2, Eqn. 7, Algorithm 1): flags as outliers
//! the bright clusters that too few similar samples support, in the pixel and in its
//! σ×σ neighbourhood.
//!
//! piaf adds one test to the paper's (`radiance`, on unless the parameters are the
//! paper's): a cluster of a layer past the first whose radiance per sample nothing in
//! its window comes near, a firefly of a path's throughput that the irradiance does not
//! show. And in the layers of longer paths its default runs Algorithm 1 with three
//! thresholds, keeping a cluster in thirds by how many accept it
//! ([`graded_densities`], [`Outliers::keep_shares`]).
//!
//! A pure function of the capture's clusters (their flags are ignored and overwritten)
//! and of the parameters, so it can be rerun with other parameters at any time. It never
//! touches a file: the caller gives it a copy-on-write or in-memory capture.

#![forbid(unsafe_code)]

mod radiance;

use piaf_format::{Capture, CaptureError, ClusterStatistics, LayerDescription, overlaps};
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
    /// In the layers of longer paths, the three thresholds of [`graded_densities`]
    /// instead of `density`, a cluster kept by the share of them that accept it
    /// (piaf's, not the paper's).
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

/// The upper clamps D of the graded thresholds ([`graded_densities`]).
pub const GRADED_CAPS: [u32; 3] = [16, 32, 64];

/// Whether a layer's clusters get the graded thresholds: layers of paths of three
/// vertices or more (the paper's third layer, v ≥ 3), where caustics are.
pub fn is_graded_layer(layer: &LayerDescription) -> bool {
    layer.first_vertex >= 3
}

/// The three density thresholds of a layer of longer paths in a capture of
/// `samples_per_pixel` (n): n clamped to 4..=16, 4..=32 and 4..=64. Algorithm 1 runs
/// once with each, and a cluster keeps a third of its light for each run that accepts
/// it ([`Outliers::keep_shares`]): all of it where it has 64 similar samples in its
/// window (or n, if fewer), two thirds from 32, a third from 16, none below; the rest
/// goes to the energy step. At 16 spp or fewer the three are one, the default d.
///
/// Why: with one d, the caustic light of `water`'s ceiling passed from flagged (spread
/// smoothly by the energy step) to kept (filtered into blotches of the window's size)
/// as the count grew, a cliff at 16 similar samples, and the error rose from 32 to
/// 64 spp. Kept in thirds, its light passes from one to the other by steps
/// (docs/filter.md, "Kept in part: graded thresholds for the longer paths").
pub fn graded_densities(samples_per_pixel: u32) -> [u32; 3] {
    GRADED_CAPS.map(|cap| samples_per_pixel.clamp(4, cap))
}

/// What noise removal found ([`find_outliers_and_shares`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Outliers {
    /// The outlier bit of every cluster (indexed like `capture.clusters()`): set where
    /// any of a cluster's light is taken out.
    pub flags: Vec<bool>,
    /// The share of its light each cluster keeps, where some are kept in part (the
    /// graded thresholds of layers of longer paths, at more than 16 spp): 1 where the
    /// bit is clear, 0, 1/3 or 2/3 where it is set. `None`: every flagged cluster is
    /// taken out whole.
    pub keep_shares: Option<Vec<f32>>,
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
    /// ([`graded_densities`]), and the radiance test.
    pub fn for_samples(samples_per_pixel: u32) -> Self {
        Self {
            density: default_density(samples_per_pixel),
            radiance_test: true,
            graded: true,
            ..Self::paper()
        }
    }

    /// The thresholds, for a person: "16", or "16; 16, 32 and 64 in thirds in the layers
    /// of longer paths" where the graded thresholds differ.
    pub fn describe_density(&self, samples_per_pixel: u32) -> String {
        match self.thresholds(samples_per_pixel) {
            Some([a, b, c]) => format!(
                "{}; {a}, {b} and {c} in thirds in the layers of longer paths",
                self.density
            ),
            None => self.density.to_string(),
        }
    }

    /// The graded thresholds of a capture of `samples_per_pixel`, where they are on and
    /// differ.
    fn thresholds(&self, samples_per_pixel: u32) -> Option<[u32; 3]> {
        let d = graded_densities(samples_per_pixel);
        (self.graded && d[0] != d[2]).then_some(d)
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

/// The outlier flag of every cluster of `capture` (indexed like `capture.clusters()`):
/// [`find_outliers_and_shares`]'s flags.
pub fn find_outliers(
    capture: &Capture,
    params: &RejectionParams,
) -> Result<Vec<bool>, RejectionError> {
    Ok(find_outliers_and_shares(capture, params)?.flags)
}

/// Which clusters of `capture` are outliers, and where the graded thresholds keep some in
/// part, the share each keeps.
///
/// Algorithm 1 as printed: Lmax (the highest accepted luminance, carried from layer to
/// layer) rises only for a cluster accepted by its own pixel's density or by min ≤ Lmax
/// (line 20); one accepted through the window's density leaves it (line 18 skips to
/// line 21). With graded thresholds the three runs go side by side, each with its own
/// Lmax, sharing one walk of the window per cluster ([`walk_layer`]).
pub fn find_outliers_and_shares(
    capture: &Capture,
    params: &RejectionParams,
) -> Result<Outliers, RejectionError> {
    params.check()?;
    capture.check_cluster_index()?;
    let h = capture.header();
    let (w, ht) = (h.width as usize, h.height as usize);
    let n_layers = h.n_layers();
    let half = (params.window_px / 2) as usize;
    let clusters = capture.clusters();
    let thresholds = params.thresholds(h.samples_per_pixel);
    let graded = thresholds.is_some() && h.layers.iter().any(is_graded_layer);
    // Algorithm 1 runs once, or with graded thresholds three times side by side.
    let runs = if graded { GRADED_CAPS.len() } else { 1 };
    // Each pixel's flags are independent of every other pixel's: compute them in
    // parallel as lists of (cluster index, how many runs flag it), then set them. At
    // most a row of pixels to a task: rayon's split of a range otherwise leaves runs of
    // pixels that no idle thread can take a share of, and the walks cost more in some
    // parts of an image than in others (at 1024², 16 spp, one thread ran alone for the
    // last 60 ms).
    let outliers: Vec<Vec<(usize, u8)>> = (0..w * ht)
        .into_par_iter()
        .with_max_len(w.max(1))
        .map(|pixel| {
            let mut out = Vec::new();
            // Alg. 1 line 2: Lmax carries from layer to layer, in each run.
            let mut l_max = [0.0f32; GRADED_CAPS.len()];
            for layer in 0..n_layers {
                let d = match thresholds {
                    Some(d) if is_graded_layer(&h.layers[layer]) => d,
                    _ => [params.density; GRADED_CAPS.len()],
                };
                walk_layer(
                    capture,
                    (layer, pixel),
                    (w, ht),
                    half,
                    (&d[..runs], params.mu),
                    &mut l_max[..runs],
                    &mut out,
                );
            }
            out
        })
        .collect();
    let mut flags = vec![false; clusters.len()];
    let mut shares = graded.then(|| vec![1.0f32; clusters.len()]);
    for (i, n) in outliers.into_iter().flatten() {
        flags[i] = true;
        if let Some(s) = &mut shares {
            s[i] = (runs - n as usize) as f32 / runs as f32;
        }
    }
    if params.radiance_test {
        for i in radiance::radiance_outliers(capture, params, &flags) {
            flags[i] = true;
            if let Some(s) = &mut shares {
                s[i] = 0.0;
            }
        }
    }
    Ok(Outliers {
        flags,
        keep_shares: shares,
    })
}

/// Alg. 1 lines 4–24 for one pixel layer, in one or more runs side by side, run j with
/// threshold `d[j]` and its own Lmax `l_max[j]` (raised as line 20 says). Pushes each
/// cluster that some run flags onto `out`, with the number of runs that flag it.
///
/// The runs share one walk of the window: until a run accepts, it has seen what every
/// run still open has seen (a walk that fails counts the whole window; one that reaches
/// the largest open threshold accepts every open run whose threshold it reaches), so
/// one walk to that threshold gives each run what its own walk would.
fn walk_layer(
    capture: &Capture,
    (layer, pixel): (usize, usize),
    (w, ht): (usize, usize),
    half: usize,
    (d, mu): (&[u32], f32),
    l_max: &mut [f32],
    out: &mut Vec<(usize, u8)>,
) {
    let (x, y) = (pixel % w, pixel / w);
    let range = capture.cluster_range(layer, pixel);
    let own = &capture.clusters()[range.clone()];
    let mut open = [true; GRADED_CAPS.len()];
    let open = &mut open[..d.len()];
    let mut density: u64 = 0; // line 4
    // Lines 5–24: from the brightest cluster down.
    for k in (0..own.len()).rev() {
        let c = &own[k];
        density += c.n_samples() as u64; // line 8
        // Lines 9–10: accepted by the pixel's own density, or below Lmax; lines 19–20
        // raise Lmax, and lines 21–23 accept this cluster and every dimmer one.
        for j in 0..d.len() {
            if open[j] && (density >= d[j] as u64 || c.min <= l_max[j]) {
                l_max[j] = l_max[j].max(c.max);
                open[j] = false;
            }
        }
        let Some(most) = (0..d.len()).filter(|&j| open[j]).map(|j| d[j]).max() else {
            return;
        };
        // Lines 11–18: accepted through the neighbours. Line 18 jumps to line 21, past
        // line 20: Lmax is not raised, so a dimmer cluster of a later layer still needs
        // support of its own.
        neighbours_reach_density(
            capture,
            layer,
            (x, y),
            (w, ht),
            half,
            c,
            (most, mu),
            &mut density,
        );
        let mut flagged = 0u8;
        for j in 0..d.len() {
            if open[j] {
                if density >= d[j] as u64 {
                    open[j] = false; // lines 21–23
                } else {
                    flagged += 1;
                }
            }
        }
        if flagged == 0 {
            return;
        }
        out.push((range.start + k, flagged));
    }
}

/// Alg. 1 lines 12–18: adds the counts of every overlapping cluster (Eqn. 7) of every
/// other pixel in the window, stopping once `density` reaches d (tested after every
/// eight clusters).
///
/// A layer's clusters are stored pixel after pixel, so each window row's clusters are
/// one run of the cluster array (the centre row's two, either side of the pixel's own):
/// the walk reads them in the same order as pixel by pixel, with no index lookup per
/// pixel (the cluster index was checked by `find_outliers_and_shares`). Where the walk stops does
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
) {
    let clusters = capture.clusters();
    let index = &capture.cluster_index()[layer * w * h..];
    let start_of = |pixel: usize| index[pixel] as usize;
    let d = d as u64;
    // The overlapping counts are summed without a branch per cluster (whether the next
    // one overlaps is a coin toss for the branch predictor), eight clusters at a time,
    // and d is tested after each eight: a walk that reaches d accepts whatever more it
    // counted.
    let mut reaches = |run: &[ClusterStatistics]| {
        for eight in run.chunks(8) {
            *density += eight
                .iter()
                .map(|cp| {
                    cp.n_samples() as u64
                        * u64::from(overlaps((cp.min, cp.max), (c.min, c.max), mu))
                })
                .sum::<u64>();
            if *density >= d {
                return true;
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
            return;
        }
    }
}

/// Runs noise removal on a writable capture: sets every cluster's outlier flag (clearing
/// earlier ones) and its keep shares (`Capture::keep_shares`, cleared where none are
/// kept in part), and reports what was flagged.
pub fn reject(
    capture: &mut Capture,
    params: &RejectionParams,
) -> Result<RejectionReport, RejectionError> {
    let Outliers { flags, keep_shares } = find_outliers_and_shares(capture, params)?;
    let path = capture.path().display().to_string();
    let clusters = capture
        .clusters_mut()
        .ok_or(RejectionError::ReadOnly(path))?;
    // In one thread: in a copy-on-write mapping the first write to a page copies it,
    // and nearly every page of the cluster section holds an outlier at 1024², 16 spp;
    // written from two threads, each copy also stopped the other thread to flush its
    // TLB, and noise removal took 1.12 × the time (docs/performance.md).
    let mut report = RejectionReport::default();
    for (c, &flag) in clusters.iter_mut().zip(&flags) {
        // Only where the bit changes: most clusters are not outliers, and a page
        // without one is then not copied.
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
    capture.set_keep_shares(keep_shares);
    Ok(report)
}

/// Clears every outlier flag and keep share (rejection off).
pub fn clear(capture: &mut Capture) -> Result<(), RejectionError> {
    capture.set_keep_shares(None);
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
    use piaf_format::{CaptureBuilder, CaptureHeader, overlap};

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
    /// Algorithm 1 pixel by pixel over the whole window, once per threshold: the graded
    /// layers with each of the three (every layer with all three runs), the others with
    /// `density`. The flags are those any run sets, the keep shares the runs' mean.
    fn outliers_pixel_by_pixel(capture: &Capture, params: &RejectionParams) -> Outliers {
        let h = capture.header();
        let runs: Vec<Vec<bool>> = match params.thresholds(h.samples_per_pixel) {
            Some(d) => d
                .iter()
                .map(|&d| {
                    once_pixel_by_pixel(capture, params, |layer| {
                        if is_graded_layer(&h.layers[layer]) {
                            d
                        } else {
                            params.density
                        }
                    })
                })
                .collect(),
            None => vec![once_pixel_by_pixel(capture, params, |_| params.density)],
        };
        let n = capture.clusters().len();
        let flags = (0..n).map(|i| runs.iter().any(|r| r[i])).collect();
        let graded = runs.len() > 1 && h.layers.iter().any(is_graded_layer);
        let keep_shares = graded.then(|| {
            (0..n)
                .map(|i| runs.iter().filter(|r| !r[i]).count() as f32 / runs.len() as f32)
                .collect()
        });
        Outliers { flags, keep_shares }
    }

    fn once_pixel_by_pixel(
        capture: &Capture,
        params: &RejectionParams,
        d_of: impl Fn(usize) -> u32,
    ) -> Vec<bool> {
        let h = capture.header();
        let (w, ht) = (h.width as usize, h.height as usize);
        let half = (params.window_px / 2) as usize;
        let clusters = capture.clusters();
        let mut flags = vec![false; clusters.len()];
        for pixel in 0..w * ht {
            let (x, y) = (pixel % w, pixel / w);
            let mut l_max = 0.0f32;
            for layer in 0..h.n_layers() {
                let d = d_of(layer) as u64;
                let range = capture.cluster_range(layer, pixel);
                let mut density = 0u64;
                'clusters: for k in range.clone().rev() {
                    let c = &clusters[k];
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
        let (mut flagged, mut in_part) = (0, 0);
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
                        let fast = find_outliers_and_shares(&c, &params).unwrap();
                        assert_eq!(fast, outliers_pixel_by_pixel(&c, &params), "{params:?}");
                        flagged += fast.flags.iter().filter(|&&f| f).count();
                        if let Some(s) = &fast.keep_shares {
                            in_part += s.iter().filter(|&&s| s > 0.0 && s < 1.0).count();
                        }
                    }
                }
            }
        }
        assert!(flagged > 100, "the cases flag something: {flagged}");
        assert!(in_part > 10, "and keep some in part: {in_part}");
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
    fn the_graded_thresholds_are_n_clamped_to_16_32_and_64() {
        assert_eq!(graded_densities(256), [16, 32, 64]);
        assert_eq!(graded_densities(40), [16, 32, 40]);
        assert_eq!(graded_densities(16), [16, 16, 16]);
        assert_eq!(graded_densities(2), [4, 4, 4]);
        let p = RejectionParams::for_samples(64);
        assert_eq!(
            p.describe_density(64),
            "16; 16, 32 and 64 in thirds in the layers of longer paths"
        );
        assert_eq!(p.describe_density(16), "16", "one threshold at 16 spp");
        let given = RejectionParams { graded: false, ..p };
        assert_eq!(given.describe_density(64), "16");
    }

    /// A 9×9 capture of 64 spp in the paper's three layers: in `s` of its pixels every
    /// layer holds one sample near 1000 (each a little different), so a window of 17,
    /// which covers the image from any pixel, gives each of them S = `s` similar samples.
    fn supported_by(s: usize) -> Capture {
        let mut h = CaptureHeader::with_paper_defaults(9, 9);
        h.samples_per_pixel = 64;
        let mut b = CaptureBuilder::new(h);
        for p in 0..81 {
            b.sample_count[p] = 64;
            for layer in 0..3 {
                if p < s {
                    b.set_clusters(layer, p, &[grey(63, 1.0), bright(1000.0 + p as f32)]);
                } else {
                    b.set_clusters(layer, p, &[grey(64, 1.0)]);
                }
            }
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    #[test]
    fn the_layer_of_longer_paths_keeps_supported_clusters_in_thirds() {
        let params = RejectionParams {
            radiance_test: false,
            window_px: 17,
            ..RejectionParams::for_samples(64)
        };
        for (s, share) in [(10, 0.0), (20, 1.0 / 3.0), (40, 2.0 / 3.0), (70, 1.0)] {
            let mut c = supported_by(s);
            let bright_of = |c: &Capture, layer: usize| -> Vec<usize> {
                (0..s).map(|p| c.cluster_range(layer, p).end - 1).collect()
            };
            let report = reject(&mut c, &params).unwrap();
            let shares = c.keep_shares().expect("graded at 64 spp").to_vec();
            for layer in 0..2 {
                // Direct light and one bounce: d = 16, reached from S = 16.
                for i in bright_of(&c, layer) {
                    assert_eq!(c.clusters()[i].is_outlier(), s < 16, "S = {s}");
                    assert_eq!(shares[i], if s < 16 { 0.0 } else { 1.0 });
                }
            }
            // Longer paths: a third for each of 16, 32 and 64 that S reaches.
            for i in bright_of(&c, 2) {
                assert_eq!(shares[i], share, "S = {s}");
                assert_eq!(c.clusters()[i].is_outlier(), share < 1.0);
            }
            // The report counts a cluster kept in part as flagged.
            let flagged_samples = match s {
                ..16 => 3 * s,
                _ if share < 1.0 => s,
                _ => 0,
            };
            assert_eq!(report.n_outlier_samples, flagged_samples as u64, "S = {s}");
            // A d given is every layer's, and nothing is kept in part.
            let mut c = supported_by(s);
            let given = RejectionParams {
                graded: false,
                ..params
            };
            reject(&mut c, &given).unwrap();
            assert!(c.keep_shares().is_none());
            for i in bright_of(&c, 2) {
                assert_eq!(c.clusters()[i].is_outlier(), s < 16);
            }
            clear(&mut c).unwrap();
            assert!(c.keep_shares().is_none());
        }
    }
}
