//! piaf's addition to Algorithm 1: the radiance test, for fireflies that the samples'
//! irradiance does not show (docs/filter.md, "The radiance test").
//!
//! Algorithm 1 compares the clusters' luminance intervals, which are of the samples'
//! irradiance Î at the layer's vertex (formats/capture.md). A sample whose path reached
//! that vertex through a rare glossy bounce carries an ordinary Î and a radiance R̂
//! hundreds of times its neighbours': its throughput, not its light, is the firefly
//! (`spheres` at 128², 16 spp: one sample of the `multiple_bounces` layer with Î of
//! luminance 0.14 and R̂ of 175, where no other sample of the layer within the window
//! holds half of that).
//! Algorithm 1 cannot flag it, and the filter, which keeps a pixel's own samples at
//! weight 1, cannot dilute it.
//!
//! So, on every layer but the first, a cluster that Algorithm 1 kept is flagged too when
//! fewer than [`RADIANCE_SUPPORT_SAMPLES`] samples of that layer within its σ × σ window
//! (its own pixel and the cluster itself included) lie in clusters whose radiance per
//! sample, lum(R̂) / N, is at least [`RADIANCE_SUPPORT_RATIO`] of its own. The first
//! layer is left to Algorithm 1: there R̂ = f_s Î T at the first hit, where a bright Î
//! is Algorithm 1's to judge and a bright f_s (a highlight) is what the image shows.

use piaf_format::{Capture, luminance};
use rayon::prelude::*;

use crate::RejectionParams;

/// A cluster is supported by the window's clusters whose radiance per sample is at
/// least this share of its own. Measured on `spheres` at 16 spp (128² seed 1, 256²
/// seeds 0 and 2; docs/filter.md, "The radiance test"): a half flagged glossy
/// reflections that have support (FLIP up by 9–18 %), 0.01 missed the firefly of
/// seed 2.
pub const RADIANCE_SUPPORT_RATIO: f32 = 0.03;

/// The samples a cluster needs in its window at or above that share (the paper's d).
pub const RADIANCE_SUPPORT_SAMPLES: u64 = 4;

/// The clusters (indices into `capture.clusters()`) that the radiance test flags among
/// those `flags` leaves unflagged.
pub(crate) fn radiance_outliers(
    capture: &Capture,
    params: &RejectionParams,
    flags: &[bool],
) -> Vec<usize> {
    let h = capture.header();
    let (w, ht) = (h.width as usize, h.height as usize);
    let half = (params.window_px / 2) as usize;
    let clusters = capture.clusters();
    // Radiance per sample of every cluster (0 for one without samples).
    let per_sample: Vec<f32> = clusters
        .par_iter()
        .map(|c| luminance(c.radiance) / c.n_samples().max(1) as f32)
        .collect();
    // Each pixel's flags are independent of every other pixel's, as in `find_outliers`.
    let supported = |layer: usize, (x, y): (usize, usize), i: usize| {
        let floor = per_sample[i] * RADIANCE_SUPPORT_RATIO;
        // Without a branch per cluster, as in Algorithm 1's walk.
        let support = |range: std::ops::Range<usize>| -> u64 {
            range
                .map(|j| clusters[j].n_samples() as u64 * u64::from(per_sample[j] >= floor))
                .sum()
        };
        let mut found = support(capture.cluster_range(layer, y * w + x));
        for qy in y.saturating_sub(half)..(y + half + 1).min(ht) {
            for qx in x.saturating_sub(half)..(x + half + 1).min(w) {
                if found >= RADIANCE_SUPPORT_SAMPLES {
                    return true;
                }
                if (qx, qy) != (x, y) {
                    found += support(capture.cluster_range(layer, qy * w + qx));
                }
            }
        }
        found >= RADIANCE_SUPPORT_SAMPLES
    };
    // At most a row of pixels to a task, as in `find_outliers_and_shares`.
    (0..w * ht)
        .into_par_iter()
        .with_max_len(w.max(1))
        .map(|pixel| {
            let (x, y) = (pixel % w, pixel / w);
            let mut out = Vec::new();
            for layer in 1..h.n_layers() {
                for i in capture.cluster_range(layer, pixel) {
                    // A black cluster (no radiance) is never a firefly.
                    if !flags[i] && per_sample[i] > 0.0 && !supported(layer, (x, y), i) {
                        out.push(i);
                    }
                }
            }
            out
        })
        .flatten()
        .collect()
}

#[cfg(test)]
mod tests {
    use crate::{RejectionParams, find_outliers};
    use piaf_format::{Capture, CaptureBuilder, CaptureHeader, ClusterStatistics};

    /// `n` samples whose irradiance has luminance `lit` and whose radiance is `per_sample`
    /// each (grey).
    fn cluster(n: u32, lit: f32, per_sample: f32) -> ClusterStatistics {
        let (r, i) = (per_sample * n as f32, lit * n as f32);
        ClusterStatistics::from_parts([r; 3], [i; 3], lit, lit, n, false).unwrap()
    }

    /// 9 × 9, two layers of 16 samples: irradiance 1 and radiance 0.5 per sample on the
    /// first, 0.1 and 0.05 on the second. The pixels of `bright` also hold, on `layer`,
    /// one sample whose irradiance is a little dimmer than the others' (so Algorithm 1
    /// accepts it with them) and whose radiance is 100: a firefly of its path's
    /// throughput.
    fn field(layer: usize, bright: &[usize]) -> Capture {
        let mut h = CaptureHeader::with_paper_defaults(9, 9);
        h.layers.truncate(2);
        h.samples_per_pixel = 16;
        let mut b = CaptureBuilder::new(h);
        let plain = [(1.0, 0.5), (0.1, 0.05)];
        for p in 0..81 {
            b.sample_count[p] = 16;
            for (l, &(lit, per_sample)) in plain.iter().enumerate() {
                if l == layer && bright.contains(&p) {
                    let firefly = cluster(1, 0.9 * lit, 100.0);
                    b.set_clusters(l, p, &[firefly, cluster(15, lit, per_sample)]);
                } else {
                    b.set_clusters(l, p, &[cluster(16, lit, per_sample)]);
                }
            }
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    fn flagged(c: &Capture, params: &RejectionParams) -> Vec<(usize, usize)> {
        let flags = find_outliers(c, params).unwrap();
        let n = c.header().n_pixels();
        (0..2)
            .flat_map(|l| (0..n).map(move |p| (l, p)))
            .filter(|&(l, p)| c.cluster_range(l, p).any(|i| flags[i]))
            .collect()
    }

    #[test]
    fn a_throughput_firefly_is_flagged_that_algorithm_1_keeps() {
        let c = field(1, &[40]);
        assert_eq!(flagged(&c, &RejectionParams::paper()), []);
        let piaf = RejectionParams::for_samples(16);
        assert_eq!(flagged(&c, &piaf), [(1, 40)]);
        let flags = find_outliers(&c, &piaf).unwrap();
        let range = c.cluster_range(1, 40);
        let own: Vec<bool> = range.map(|i| flags[i]).collect();
        assert_eq!(own, [true, false], "only the firefly's own cluster");
    }

    #[test]
    fn bright_radiance_that_the_window_supports_is_kept() {
        // Four such samples within one window: a reflection, not a firefly.
        let c = field(1, &[40, 41, 49, 50]);
        assert_eq!(flagged(&c, &RejectionParams::for_samples(16)), []);
        // Three are not enough (RADIANCE_SUPPORT_SAMPLES = 4).
        let c = field(1, &[40, 41, 49]);
        assert_eq!(flagged(&c, &RejectionParams::for_samples(16)).len(), 3);
    }

    #[test]
    fn the_first_layer_is_left_to_algorithm_1() {
        let c = field(0, &[40]);
        assert_eq!(flagged(&c, &RejectionParams::for_samples(16)), []);
    }
}
