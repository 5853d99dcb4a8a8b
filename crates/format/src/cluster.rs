//! `ClusterStatistics`: the summary of a group of samples of similar luminance in one
//! pixel layer (Doidge & Jones, "Probabilistic Illumination-Aware Filtering for Monte
//! Carlo Rendering", §4.1, Eqn. 6), exactly as it is stored in a capture's `CLUSTERS`
//! section.
//!
//! This module only defines the record and its arithmetic. How samples are assigned to
//! clusters (the µ rule, the merge score with φ) belongs to the tracer.

use bytemuck::{Pod, Zeroable};

/// Rec. 709 / sRGB luminance of a linear RGB triple, the "luminance" of the spec
/// (`formats/capture.md`, "Luminance"). Cluster `min`/`max` are luminances of I_v.
pub fn luminance(rgb: [f32; 3]) -> f32 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// Eqn. 7: Overlap(Cp, C) = |A(C′) ∩ A(Cp)| / |A(Cp)|, the share of the luminance
/// interval `cp` = [min, max] that lies inside `c` widened by µ to
/// [min·(1 − µ), max·(1 + µ)] (docs/algorithm.md §3, "Reading"). A zero-length `cp` (one
/// sample, or identical samples) overlaps fully if it lies inside the widened `c`, else
/// not at all. Shared by noise removal and the filter, so it lives with the cluster.
pub fn overlap(cp: (f32, f32), c: (f32, f32), mu: f32) -> f32 {
    let lo = c.0 * (1.0 - mu);
    let hi = c.1 * (1.0 + mu);
    let (a, b) = cp;
    if b <= a {
        return if a >= lo && a <= hi { 1.0 } else { 0.0 };
    }
    let inter = (b.min(hi) - a.max(lo)).max(0.0);
    inter / (b - a)
}

/// Whether `overlap(cp, c, mu) > 0`, with both of its cases worked out and one chosen
/// at the end instead of a branch: for the window walks of noise removal, where
/// whether the next cluster overlaps is a coin toss that a branch predictor loses
/// (docs/performance.md). The same operations as [`overlap`], so the same answer for
/// every input.
#[inline]
pub fn overlaps(cp: (f32, f32), c: (f32, f32), mu: f32) -> bool {
    let lo = c.0 * (1.0 - mu);
    let hi = c.1 * (1.0 + mu);
    let (a, b) = cp;
    let point = (a >= lo) & (a <= hi);
    let interval = (b.min(hi) - a.max(lo)).max(0.0) / (b - a) > 0.0;
    if b <= a { point } else { interval }
}

/// Adding samples would push a cluster's count past the 31 bits it has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cluster sample count {have} + {adding} exceeds the 31-bit maximum {max}", max = ClusterStatistics::MAX_SAMPLES)]
pub struct CountOverflow {
    pub have: u32,
    pub adding: u32,
}

/// Sums over the samples of one cluster (Eqn. 6). 36 bytes, `#[repr(C)]`, no padding;
/// the byte layout is part of the capture format.
///
/// The last word holds the sample count in its low 31 bits and the outlier flag in its
/// top bit (the paper's sign bit). Counts never wrap: adding past
/// [`ClusterStatistics::MAX_SAMPLES`] is a [`CountOverflow`] error and leaves the
/// cluster unchanged, because a saturated count would silently break the invariant
/// that a pixel layer's counts sum to its samples.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
pub struct ClusterStatistics {
    /// Σ R_v (Eqn. 4): the samples' radiance contributions, linear RGB.
    pub radiance: [f32; 3],
    /// Σ I_v (Eqn. 5): the samples' irradiance-like contributions, linear RGB.
    pub irradiance: [f32; 3],
    /// Smallest luminance of I_v among the samples.
    pub min: f32,
    /// Largest luminance of I_v among the samples.
    pub max: f32,
    count_and_flag: u32,
}

const OUTLIER_BIT: u32 = 1 << 31;

impl ClusterStatistics {
    /// The largest sample count a cluster can hold: 2^31 − 1.
    pub const MAX_SAMPLES: u32 = OUTLIER_BIT - 1;

    /// A cluster of one sample with contributions `radiance` (R_v) and `irradiance` (I_v).
    pub fn from_sample(radiance: [f32; 3], irradiance: [f32; 3]) -> Self {
        let l = luminance(irradiance);
        Self {
            radiance,
            irradiance,
            min: l,
            max: l,
            count_and_flag: 1,
        }
    }

    /// Builds a cluster from stored fields; `n_samples` must fit 31 bits.
    pub fn from_parts(
        radiance: [f32; 3],
        irradiance: [f32; 3],
        min: f32,
        max: f32,
        n_samples: u32,
        is_outlier: bool,
    ) -> Result<Self, CountOverflow> {
        if n_samples > Self::MAX_SAMPLES {
            return Err(CountOverflow {
                have: n_samples,
                adding: 0,
            });
        }
        let flag = if is_outlier { OUTLIER_BIT } else { 0 };
        Ok(Self {
            radiance,
            irradiance,
            min,
            max,
            count_and_flag: n_samples | flag,
        })
    }

    /// Number of samples summed in this cluster (the low 31 bits).
    pub fn n_samples(&self) -> u32 {
        self.count_and_flag & Self::MAX_SAMPLES
    }

    /// Whether noise removal flagged this cluster as an outlier (the top bit).
    pub fn is_outlier(&self) -> bool {
        self.count_and_flag & OUTLIER_BIT != 0
    }

    pub fn set_outlier(&mut self, is_outlier: bool) {
        if is_outlier {
            self.count_and_flag |= OUTLIER_BIT;
        } else {
            self.count_and_flag &= !OUTLIER_BIT;
        }
    }

    /// The raw stored word: count in bits 0..31, outlier flag in bit 31.
    pub fn count_and_flag(&self) -> u32 {
        self.count_and_flag
    }

    /// Mean luminance gradient Δ = (max − min)/(num − 1) used by the merge score (Eqn. 6);
    /// 0 for a one-sample cluster (docs/algorithm.md §2, "Reading").
    pub fn gradient(&self) -> f32 {
        let n = self.n_samples();
        if n <= 1 {
            0.0
        } else {
            (self.max - self.min) / (n - 1) as f32
        }
    }

    /// Adds one sample (R_v, I_v) whose I_v has luminance `lum`, widening [min, max].
    pub fn add_sample(
        &mut self,
        radiance: [f32; 3],
        irradiance: [f32; 3],
        lum: f32,
    ) -> Result<(), CountOverflow> {
        let n = self.checked_count_plus(1)?;
        for c in 0..3 {
            self.radiance[c] += radiance[c];
            self.irradiance[c] += irradiance[c];
        }
        if self.n_samples() == 0 {
            self.min = lum;
            self.max = lum;
        } else {
            self.min = self.min.min(lum);
            self.max = self.max.max(lum);
        }
        self.set_count(n);
        Ok(())
    }

    /// Merges `other` into `self`: sums, union of the luminance extents, summed counts.
    /// The outlier flag of `self` is kept.
    pub fn merge(&mut self, other: &ClusterStatistics) -> Result<(), CountOverflow> {
        if other.n_samples() == 0 {
            return Ok(());
        }
        let n = self.checked_count_plus(other.n_samples())?;
        for c in 0..3 {
            self.radiance[c] += other.radiance[c];
            self.irradiance[c] += other.irradiance[c];
        }
        if self.n_samples() == 0 {
            self.min = other.min;
            self.max = other.max;
        } else {
            self.min = self.min.min(other.min);
            self.max = self.max.max(other.max);
        }
        self.set_count(n);
        Ok(())
    }

    fn checked_count_plus(&self, adding: u32) -> Result<u32, CountOverflow> {
        let have = self.n_samples();
        have.checked_add(adding)
            .filter(|&n| n <= Self::MAX_SAMPLES)
            .ok_or(CountOverflow { have, adding })
    }

    fn set_count(&mut self, n: u32) {
        debug_assert!(n <= Self::MAX_SAMPLES, "count checked before set_count");
        self.count_and_flag = (self.count_and_flag & OUTLIER_BIT) | n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_36_bytes_align_4() {
        assert_eq!(std::mem::size_of::<ClusterStatistics>(), 36);
        assert_eq!(std::mem::align_of::<ClusterStatistics>(), 4);
    }

    #[test]
    fn count_and_flag_are_independent() {
        let mut c = ClusterStatistics::from_sample([1.0; 3], [2.0; 3]);
        assert_eq!(c.n_samples(), 1);
        assert!(!c.is_outlier());
        c.set_outlier(true);
        assert!(c.is_outlier());
        assert_eq!(c.n_samples(), 1);
        assert_eq!(c.count_and_flag(), 0x8000_0001);
        c.add_sample([0.0; 3], [1.0; 3], 1.0).unwrap();
        assert_eq!(c.n_samples(), 2);
        assert!(c.is_outlier());
        c.set_outlier(false);
        assert_eq!(c.count_and_flag(), 2);
    }

    #[test]
    fn count_stops_at_31_bits_with_an_error() {
        let mut c = ClusterStatistics::from_parts(
            [0.0; 3],
            [0.0; 3],
            0.0,
            0.0,
            ClusterStatistics::MAX_SAMPLES - 1,
            true,
        )
        .unwrap();
        c.add_sample([1.0; 3], [1.0; 3], 1.0).unwrap();
        assert_eq!(c.n_samples(), (1 << 31) - 1);
        assert!(c.is_outlier(), "the count must not spill into the flag");
        let before = c;
        let err = c.add_sample([1.0; 3], [1.0; 3], 1.0).unwrap_err();
        assert_eq!(
            err,
            CountOverflow {
                have: (1 << 31) - 1,
                adding: 1
            }
        );
        assert_eq!(c, before, "a refused add leaves the cluster unchanged");
        let one = ClusterStatistics::from_sample([1.0; 3], [1.0; 3]);
        assert!(c.merge(&one).is_err());
        assert!(
            ClusterStatistics::from_parts([0.0; 3], [0.0; 3], 0.0, 0.0, 1 << 31, false).is_err()
        );
    }

    #[test]
    fn add_and_merge_sum_and_widen() {
        let mut a = ClusterStatistics::from_sample([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        a.add_sample([1.0, 0.0, 0.0], [0.0, 3.0, 0.0], luminance([0.0, 3.0, 0.0]))
            .unwrap();
        assert_eq!(a.radiance, [2.0, 0.0, 0.0]);
        assert_eq!(a.irradiance, [0.0, 4.0, 0.0]);
        assert!((a.min - 0.7152).abs() < 1e-6 && (a.max - 3.0 * 0.7152).abs() < 1e-6);
        assert!((a.gradient() - 2.0 * 0.7152).abs() < 1e-6);
        let mut b = ClusterStatistics::from_sample([0.0; 3], [10.0; 3]);
        b.merge(&a).unwrap();
        assert_eq!(b.n_samples(), 3);
        assert_eq!(b.radiance, [2.0, 0.0, 0.0]);
        assert!((b.max - 10.0).abs() < 1e-5);
        assert_eq!(b.min, a.min);
    }

    #[test]
    fn empty_cluster_takes_the_first_sample_extent() {
        let mut c = ClusterStatistics::default();
        assert_eq!(c.gradient(), 0.0);
        c.add_sample([0.0; 3], [0.0; 3], 5.0).unwrap();
        assert_eq!((c.min, c.max, c.n_samples()), (5.0, 5.0, 1));
    }

    #[test]
    fn overlap_of_hand_worked_intervals() {
        // C = [1, 2] widened by 0.5 is [0.5, 3]; Cp = [2, 4] lies half inside.
        assert!((overlap((2.0, 4.0), (1.0, 2.0), 0.5) - 0.5).abs() < 1e-6);
        assert_eq!(overlap((0.1, 0.2), (1.0, 2.0), 0.5), 0.0);
        assert_eq!(overlap((5.0, 6.0), (1.0, 2.0), 0.5), 0.0);
        assert_eq!(overlap((0.6, 2.9), (1.0, 2.0), 0.5), 1.0);
        // One-sample Cp: inside or not.
        assert_eq!(overlap((2.9, 2.9), (1.0, 2.0), 0.5), 1.0);
        assert_eq!(overlap((3.1, 3.1), (1.0, 2.0), 0.5), 0.0);
        // Black clusters overlap black clusters only.
        assert_eq!(overlap((0.0, 0.0), (0.0, 0.0), 0.5), 1.0);
        assert_eq!(overlap((0.0, 0.0), (1.0, 2.0), 0.5), 0.0);
    }

    /// The branch-free test answers as `overlap(..) > 0` does, on every combination of
    /// ordinary, equal, tiny, huge, infinite, negative and NaN ends and three µ.
    #[test]
    fn overlaps_is_overlap_above_zero_for_every_input() {
        let values = [
            0.0,
            -0.0,
            f32::from_bits(1),
            1e-30,
            0.5,
            1.0,
            1.0 + f32::EPSILON,
            2.0,
            3.0,
            1e30,
            f32::MAX,
            f32::INFINITY,
            -1.0,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let mut checked = 0;
        for mu in [0.0, 0.5, 1.0] {
            for &a in &values {
                for &b in &values {
                    for &c0 in &values {
                        for &c1 in &values {
                            assert_eq!(
                                overlaps((a, b), (c0, c1), mu),
                                overlap((a, b), (c0, c1), mu) > 0.0,
                                "cp = [{a}, {b}], c = [{c0}, {c1}], µ = {mu}"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert_eq!(checked, 3 * values.len().pow(4));
    }

    #[test]
    fn luminance_of_white_is_one() {
        assert!((luminance([1.0; 3]) - 1.0).abs() < 1e-6);
    }
}
