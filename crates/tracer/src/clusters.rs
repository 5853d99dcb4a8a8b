//! Building the luminance clusters of one pixel layer as samples arrive (Doidge & Jones
//! §4.1, Eqn. 6): the add rule with µ, and the merge of the adjacent pair of smallest
//! score S when a layer holds more than `max_clusters`.
//!
//! Clusters live in a caller-provided slice with a length, kept sorted and disjoint in
//! luminance, so the tracer can store every pixel layer in one flat arena.

use piaf_format::{ClusterStatistics, luminance};

/// How the gradient change enters the merge score (docs/algorithm.md §2, "Reading").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GradientDifference {
    /// |Δ_n − Δ_{n+1}|: pairs of similar gradient merge first (the default).
    Absolute,
    /// Δ_n − Δ_{n+1} as printed in the paper.
    Signed,
}

/// Clustering parameters (paper defaults: 8, 4, 0.5, 0.75).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterParams {
    /// Clusters kept per pixel layer after each batch, 1..=255.
    pub max_clusters: usize,
    /// Samples per pixel between merges, ≥ 1.
    pub batch: usize,
    /// Luminance similarity µ, a fraction > 0.
    pub mu: f32,
    /// Weight φ ≥ 0 of the gradient change in the merge score.
    pub phi: f32,
    pub gradient: GradientDifference,
}

impl ClusterParams {
    pub fn paper() -> Self {
        Self {
            max_clusters: 8,
            batch: 4,
            mu: 0.5,
            phi: 0.75,
            gradient: GradientDifference::Absolute,
        }
    }

    /// Slots a pixel layer needs: a full set plus one batch of new clusters.
    pub fn capacity(&self) -> usize {
        self.max_clusters + self.batch
    }
}

/// Distance from luminance `l` to the interval [min, max] of `c` (0 inside).
fn distance(c: &ClusterStatistics, l: f32) -> f32 {
    if l < c.min {
        c.min - l
    } else if l > c.max {
        l - c.max
    } else {
        0.0
    }
}

/// Adds one sample (R, I) to the sorted clusters `items[..*len]`: into the nearest
/// cluster if its luminance lies inside it or within µ·L of it, else as a new cluster in
/// order. `items` must have room for one more.
#[inline]
pub fn add_sample(
    items: &mut [ClusterStatistics],
    len: &mut usize,
    radiance: [f32; 3],
    irradiance: [f32; 3],
    mu: f32,
) {
    let l = luminance(irradiance).max(0.0);
    let n = *len;
    // Fast path: paths that bring no light to a layer (common in the deeper layers) join
    // the black cluster, which is always first.
    if l == 0.0 && n > 0 && items[0].max == 0.0 {
        items[0]
            .add_sample(radiance, irradiance, l)
            .expect("invariant: renders take at most 2^31 - 1 samples per pixel");
        return;
    }
    // Clusters are sorted and disjoint, so the nearest one is the first whose max reaches
    // l (it contains l or lies above it) or the one just below it. A scan from the
    // darkest: a layer holds a dozen clusters at most, and a binary search cost more
    // (docs/performance.md).
    let mut at = 0;
    while at < n && items[at].max < l {
        at += 1;
    }
    let above = (at < n).then(|| (at, distance(&items[at], l)));
    let below = (at > 0).then(|| (at - 1, distance(&items[at - 1], l)));
    let nearest = match (below, above) {
        (Some(b), Some(a)) => Some(if b.1 <= a.1 { b } else { a }),
        (b, a) => b.or(a),
    };
    if let Some((k, dist)) = nearest
        && (dist == 0.0 || dist <= mu * l)
    {
        items[k]
            .add_sample(radiance, irradiance, l)
            .expect("invariant: renders take at most 2^31 - 1 samples per pixel");
        return;
    }
    assert!(
        n < items.len(),
        "invariant: cluster storage has room for one batch"
    );
    // Element by element: for a dozen clusters a `copy_within` (a call to memmove)
    // cost more than the move.
    for k in (at..n).rev() {
        items[k + 1] = items[k];
    }
    items[at] = ClusterStatistics::from_sample(radiance, irradiance);
    *len = n + 1;
}

/// The merge score of adjacent clusters (Eqn. 6):
/// S(n, n+1) = (Δ_n − Δ_{n+1})·φ + (min_{n+1} − max_n) / max_n.
pub fn merge_score(
    a: &ClusterStatistics,
    b: &ClusterStatistics,
    phi: f32,
    gradient: GradientDifference,
) -> f64 {
    let change = a.gradient() as f64 - b.gradient() as f64;
    let change = match gradient {
        GradientDifference::Absolute => change.abs(),
        GradientDifference::Signed => change,
    };
    // Deviation from paper: max_n = 0 (a cluster of black samples) would divide by zero;
    // a tiny floor keeps S finite and very large, so black clusters merge last.
    let gap = (b.min as f64 - a.max as f64) / (a.max as f64).max(1e-30);
    change * phi as f64 + gap
}

/// Merges adjacent pairs of smallest score until at most `max` clusters remain.
pub fn merge_to(
    items: &mut [ClusterStatistics],
    len: &mut usize,
    max: usize,
    phi: f32,
    gradient: GradientDifference,
) {
    let max = max.max(1);
    if *len <= max {
        return;
    }
    // Scores of adjacent pairs; a merge changes only the scores next to it. On the stack
    // for the layers a render has (at most 8 + 4 clusters by default): zeroing room for
    // the largest was a tenth of the clustering's time.
    let n = *len;
    let mut on_stack = [0.0f64; 32];
    let mut on_heap = Vec::new();
    let scores: &mut [f64] = if n <= on_stack.len() {
        &mut on_stack[..n]
    } else {
        on_heap.resize(n, 0.0);
        &mut on_heap
    };
    for k in 0..n - 1 {
        scores[k] = merge_score(&items[k], &items[k + 1], phi, gradient);
    }
    let mut n = n;
    while n > max {
        let k = (0..n - 1).fold(0, |best, k| if scores[k] < scores[best] { k } else { best });
        let next = items[k + 1];
        items[k]
            .merge(&next)
            .expect("invariant: renders take at most 2^31 - 1 samples per pixel");
        // Element by element: for a dozen clusters a `copy_within` (a call to memmove)
        // cost more than the move.
        for j in k + 1..n - 1 {
            items[j] = items[j + 1];
        }
        for j in k..n - 2 {
            scores[j] = scores[j + 1];
        }
        n -= 1;
        if k > 0 {
            scores[k - 1] = merge_score(&items[k - 1], &items[k], phi, gradient);
        }
        if k + 1 < n {
            scores[k] = merge_score(&items[k], &items[k + 1], phi, gradient);
        }
    }
    *len = n;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(l: f32) -> [f32; 3] {
        [l; 3]
    }

    fn build(samples: &[f32], p: &ClusterParams) -> Vec<ClusterStatistics> {
        let mut items = vec![ClusterStatistics::default(); p.capacity()];
        let mut len = 0;
        for (i, &l) in samples.iter().enumerate() {
            add_sample(&mut items, &mut len, grey(l * 0.5), grey(l), p.mu);
            if (i + 1) % p.batch == 0 {
                merge_to(&mut items, &mut len, p.max_clusters, p.phi, p.gradient);
            }
        }
        merge_to(&mut items, &mut len, p.max_clusters, p.phi, p.gradient);
        items.truncate(len);
        items
    }

    #[test]
    fn similar_samples_join_and_far_ones_start_clusters() {
        let p = ClusterParams::paper();
        let c = build(&[1.0, 1.2, 1.4, 10.0], &p);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].n_samples(), 3);
        assert!((c[0].min - 1.0).abs() < 1e-6 && (c[0].max - 1.4).abs() < 1e-6);
        assert_eq!(c[1].n_samples(), 1);
    }

    #[test]
    fn zero_luminance_samples_are_kept_in_their_own_cluster() {
        let c = build(&[0.0, 0.0, 1.0, 0.0], &ClusterParams::paper());
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].min, c[0].max, c[0].n_samples()), (0.0, 0.0, 3));
        assert_eq!(c[1].n_samples(), 1);
    }

    #[test]
    fn clusters_stay_sorted_bounded_and_count_every_sample() {
        let p = ClusterParams::paper();
        let mut s = crate::sampler::SampleStream::new(3, 0, 0);
        let samples: Vec<f32> = (0..997)
            .map(|_| (s.uniform() * 12.0).exp2() - 1.0)
            .collect();
        let c = build(&samples, &p);
        assert!(c.len() <= 8);
        assert_eq!(c.iter().map(|c| c.n_samples()).sum::<u32>(), 997);
        for w in c.windows(2) {
            assert!(w[0].max <= w[1].min, "sorted and disjoint: {:?}", w);
        }
    }

    #[test]
    fn merge_takes_the_pair_of_minimum_score() {
        let mk = |min: f32, max: f32, n: u32| {
            ClusterStatistics::from_parts([0.0; 3], [0.0; 3], min, max, n, false).unwrap()
        };
        // Gaps relative to max_n: 1→2 is 100 %, 2→2.1 is 5 %, 2.1→8 is 281 %.
        let mut items = vec![
            mk(1.0, 1.0, 1),
            mk(2.0, 2.0, 1),
            mk(2.1, 2.1, 1),
            mk(8.0, 8.0, 1),
        ];
        let mut len = 4;
        merge_to(&mut items, &mut len, 3, 0.75, GradientDifference::Absolute);
        assert_eq!(len, 3);
        assert_eq!(
            (items[1].min, items[1].max, items[1].n_samples()),
            (2.0, 2.1, 2)
        );
        assert_eq!(items[2].min, 8.0);
        // Hand-worked score: Δ = 0 for both, gap (2.1 − 2)/2 = 0.05.
        assert!(
            (merge_score(
                &mk(2.0, 2.0, 1),
                &mk(2.1, 2.1, 1),
                0.75,
                GradientDifference::Absolute
            ) - 0.05)
                .abs()
                < 1e-6
        );
        // Gradient term: Δ_a = (3 − 1)/(3 − 1) = 1, Δ_b = 0; S = 1·0.75 + (4 − 3)/3.
        let s = merge_score(
            &mk(1.0, 3.0, 3),
            &mk(4.0, 4.0, 1),
            0.75,
            GradientDifference::Signed,
        );
        assert!((s - (0.75 + 1.0 / 3.0)).abs() < 1e-6);
    }

    #[test]
    fn a_black_cluster_gets_a_finite_score() {
        let z = ClusterStatistics::from_parts([0.0; 3], [0.0; 3], 0.0, 0.0, 5, false).unwrap();
        let b = ClusterStatistics::from_sample([1.0; 3], [1.0; 3]);
        let s = merge_score(&z, &b, 0.75, GradientDifference::Absolute);
        assert!(s.is_finite() && s > 1e20);
    }
}
