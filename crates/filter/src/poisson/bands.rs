//! The kernel clusters of a target pixel layer (Algorithm 2, step 1) and the search
//! that puts a window cluster in one of them or in a gap between them, for four target
//! pixels at once.

use bytemuck::cast;
use wide::{f32x4, i32x4};

/// Target pixels filtered together, one per SIMD lane.
pub(super) const LANES: usize = 4;

/// Arrays indexed by slot in the inner loop have this many entries, a power of two
/// above [`SLOTS`], so that a masked index needs no bounds check.
pub(super) const SLOT_INDEX: usize = 128;

/// Most bands per pixel layer; p's clusters past it widen the brightest band.
pub(super) const MAX_BANDS: usize = 32;

/// Slots per pixel layer: p's bands at odd slots 2k + 1, the gaps below, between and
/// above them at even slots 2k.
pub(super) const SLOTS: usize = 2 * MAX_BANDS + 1;

/// The kernel clusters of one target pixel layer (Algorithm 2, step 1): p's own
/// clusters as disjoint luminance bands, darkest first.
///
/// Deviation from paper: Algorithm 2 also makes a kernel cluster of every window
/// cluster that overlaps none, and later window clusters may join those. Its result
/// then depends on the order the window is scanned in, and every search runs over all
/// the bands made so far (9.8 per pixel layer on `spheres` at 16 spp, 2.3 of them p's).
/// Here a window cluster that meets none of p's bands goes to the gap between p's bands
/// it lies in, with N_p = 0: what the window gives p is then a sum of terms, one per
/// window pixel, that do not depend on one another, and each search runs over p's
/// bands only. Counts of a window pixel in one gap are summed, as they were when its
/// clusters shared a band made by the window. See docs/filter.md for the errors before
/// and after.
pub(super) struct Bands {
    mu: f32,
    len: usize,
    /// [lo, hi] of each band, and lo·(1 − µ), hi·(1 + µ), the widened band of Eqn. 7.
    /// All four are ascending: p's clusters are sorted and disjoint.
    lo: [f32; MAX_BANDS],
    hi: [f32; MAX_BANDS],
    wide_lo: [f32; MAX_BANDS],
    wide_hi: [f32; MAX_BANDS],
}

impl Bands {
    pub fn new(mu: f32) -> Self {
        Self {
            mu,
            len: 0,
            lo: [0.0; MAX_BANDS],
            hi: [0.0; MAX_BANDS],
            wide_lo: [0.0; MAX_BANDS],
            wide_hi: [0.0; MAX_BANDS],
        }
    }

    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// The variance of one sample's luminance in band k of mean `mean`: spread evenly
    /// over [lo, hi], (hi − lo)² / 12, but at least that of a band as wide as µ allows,
    /// (µ · mean)² / 3, since a band of few samples has not shown its width yet.
    pub fn sample_variance(&self, k: usize, mean: f32) -> f32 {
        let (lo, hi, mu) = (self.lo[k], self.hi[k], self.mu);
        ((hi - lo) * (hi - lo) / 12.0).max(mu * mean * (mu * mean) / 3.0)
    }

    pub fn len(&self) -> usize {
        self.len
    }

    /// p's next cluster [lo, hi], brighter than the ones before it, as a band; past the
    /// cap it widens the brightest band instead. Returns the band.
    pub fn push(&mut self, lo: f32, hi: f32) -> usize {
        if self.len == MAX_BANDS {
            let last = self.len - 1;
            self.hi[last] = hi;
            self.wide_hi[last] = hi * (1.0 + self.mu);
            return last;
        }
        let k = self.len;
        self.lo[k] = lo;
        self.hi[k] = hi;
        self.wide_lo[k] = lo * (1.0 - self.mu);
        self.wide_hi[k] = hi * (1.0 + self.mu);
        self.len = k + 1;
        k
    }
}

/// Band k of four targets, target t in lane t.
#[derive(Clone, Copy)]
struct LaneBand {
    lo: f32x4,
    hi: f32x4,
    wide_lo: f32x4,
    wide_hi: f32x4,
}

/// The bands of four target pixels side by side, so that one window cluster is put in
/// a slot of each at once. A target with fewer bands is padded with bands at +∞, which
/// nothing lies above or meets.
pub(super) struct LaneBands {
    len: usize,
    bands: [LaneBand; MAX_BANDS],
}

impl LaneBands {
    pub fn new() -> Self {
        let zero = f32x4::ZERO;
        Self {
            len: 0,
            bands: [LaneBand {
                lo: zero,
                hi: zero,
                wide_lo: zero,
                wide_hi: zero,
            }; MAX_BANDS],
        }
    }

    /// The most bands any of the four targets has.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn set(&mut self, targets: [&Bands; LANES]) {
        self.len = targets.iter().map(|b| b.len).max().unwrap_or(0);
        for (k, band) in self.bands[..self.len].iter_mut().enumerate() {
            let (mut lo, mut hi) = ([0.0; LANES], [0.0; LANES]);
            let (mut wide_lo, mut wide_hi) = ([f32::INFINITY; LANES], [f32::INFINITY; LANES]);
            for (t, b) in targets.iter().enumerate().filter(|(_, b)| k < b.len) {
                (lo[t], hi[t], wide_lo[t], wide_hi[t]) =
                    (b.lo[k], b.hi[k], b.wide_lo[k], b.wide_hi[k]);
            }
            *band = LaneBand {
                lo: f32x4::new(lo),
                hi: f32x4::new(hi),
                wide_lo: f32x4::new(wide_lo),
                wide_hi: f32x4::new(wide_hi),
            };
        }
    }

    /// The slot, in each target, of a window cluster with luminances [a, b]: the band
    /// it overlaps most (Eqn. 7), else the gap it lies in. Always below [`SLOTS`],
    /// whatever a and b (a NaN gives slot 0).
    ///
    /// The widened bands that meet [a, b] (closed) are consecutive: after every band
    /// whose widened top is below a, up to the last whose widened bottom is at or below
    /// b. Among them, the one it overlaps most (Eqn. 7's shares have the same
    /// denominator |c| for every band, so the intersection lengths compare alike); ties,
    /// as for a one-sample c inside several, go to the overlap without widening,
    /// negative (minus the distance) when apart, and then to the first. Then the slots
    /// of a pixel's clusters, sorted and disjoint, never descend
    /// (`slots_of_sorted_clusters_ascend`), so that what a pixel gives one slot is one
    /// run of its clusters.
    ///
    /// For speed this is two steps: [`LaneBands::counts`] for every cluster, then
    /// [`LaneBands::shares`] for the few that meet several bands of some target.
    #[cfg(test)]
    pub fn slots(&self, a: f32, b: f32) -> i32x4 {
        match self.counts(a, b) {
            (slot, false) => slot,
            (slot, true) => self.shares(a, b, slot),
        }
    }

    /// The slots of [a, b] where it meets one widened band or none, and whether it
    /// meets several of some target, whose slots then need [`LaneBands::shares`].
    #[inline(always)]
    pub fn counts(&self, a: f32, b: f32) -> (i32x4, bool) {
        let (a, b) = (f32x4::splat(a), f32x4::splat(b));
        // Counted as integers: a true comparison is −1.
        let (mut below, mut upto) = (i32x4::ZERO, i32x4::ZERO);
        for band in &self.bands[..self.len] {
            below -= cast::<f32x4, i32x4>(band.wide_hi.simd_lt(a));
            upto -= cast::<f32x4, i32x4>(band.wide_lo.simd_le(b));
        }
        // The widened bands below..upto meet [a, b].
        let meeting = upto - below;
        let slot = below + below - meeting.simd_gt(i32x4::ZERO);
        (slot, meeting.simd_gt(i32x4::ONE).any())
    }

    /// The slots of [a, b] in every case, from the slots `counted` by
    /// [`LaneBands::counts`]: where it meets several bands, the shares decide.
    #[inline(always)]
    pub fn shares(&self, a: f32, b: f32, counted: i32x4) -> i32x4 {
        let (a, b) = (f32x4::splat(a), f32x4::splat(b));
        let mut best = i32x4::ZERO;
        let (mut best_share, mut best_raw) = (f32x4::NEG_INFINITY, f32x4::NEG_INFINITY);
        // A widened band meets [a, b] exactly where its share is not negative, so that
        // the greatest share is a band that meets it whenever one does.
        for (k, band) in self.bands[..self.len].iter().enumerate() {
            let share = b.fast_min(band.wide_hi) - a.fast_max(band.wide_lo);
            let raw = b.fast_min(band.hi) - a.fast_max(band.lo);
            let better =
                share.simd_gt(best_share) | (share.simd_eq(best_share) & raw.simd_gt(best_raw));
            best_share = best_share.fast_max(share);
            best_raw = better.select(raw, best_raw);
            best = cast::<f32x4, i32x4>(better).select(i32x4::splat(k as i32), best);
        }
        cast::<f32x4, i32x4>(best_share.simd_ge(f32x4::ZERO))
            .select(best + best + i32x4::ONE, counted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use piaf_format::overlap;

    impl Bands {
        /// The slot of one window cluster [a, b] (as [`LaneBands::slots`]).
        fn slot_of(&self, a: f32, b: f32) -> usize {
            let mut lanes = LaneBands::new();
            lanes.set([self; LANES]);
            lanes.slots(a, b).to_array()[0] as usize
        }
    }

    fn random() -> impl FnMut() -> f32 {
        let mut state = 12345u64;
        move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    /// Sorted, disjoint bands from 1 to 4 clusters of p; returns them and the top.
    fn random_bands(next: &mut impl FnMut() -> f32, mu: f32) -> (Bands, f32) {
        let mut bands = Bands::new(mu);
        let mut lo = next() * 0.1;
        for _ in 0..1 + (next() * 4.0) as usize {
            let hi = lo * (1.0 + next());
            bands.push(lo, hi);
            lo = hi * (1.1 + 3.0 * next());
        }
        (bands, lo)
    }

    /// The band search agrees with Eqn. 7 as `format::overlap` computes it: a cluster
    /// goes to a band of greatest overlap, or to the gap it lies in when it overlaps
    /// none.
    #[test]
    fn a_cluster_goes_to_the_band_it_overlaps_most_or_to_its_gap() {
        let mut next = random();
        let mu = 0.5;
        for _ in 0..2000 {
            let (bands, top) = random_bands(&mut next, mu);
            for _ in 0..8 {
                let a = next() * 2.0 * top;
                let b = if next() < 0.4 { a } else { a * (1.0 + next()) };
                let shares: Vec<f32> = (0..bands.len())
                    .map(|k| overlap((a, b), (bands.lo[k], bands.hi[k]), mu))
                    .collect();
                let best = shares.iter().copied().fold(0.0f32, f32::max);
                let slot = bands.slot_of(a, b);
                if best > 0.0 {
                    assert_eq!(slot % 2, 1, "went to a gap though a band overlaps");
                    let k = slot / 2;
                    assert!(
                        (shares[k] - best).abs() <= 1e-5 * best,
                        "share {} of band {k}, best {best}",
                        shares[k]
                    );
                } else {
                    assert_eq!(slot % 2, 0, "went to a band it does not overlap");
                    // Gap g lies above the widened bands below it and below the rest.
                    let g = slot / 2;
                    assert!(g == 0 || a >= bands.hi[g - 1] * (1.0 + mu), "gap {g}");
                    assert!(g == bands.len() || b <= bands.lo[g] * (1.0 - mu), "gap {g}");
                }
            }
        }
    }

    /// A window pixel's clusters are sorted and disjoint; their slots never descend,
    /// even when wide clusters lie inside several widened bands (the ties).
    #[test]
    fn slots_of_sorted_clusters_ascend() {
        let mut next = random();
        for _ in 0..20_000 {
            let mu = 0.1 + next();
            let (bands, top) = random_bands(&mut next, mu.min(0.9));
            let mut a = next() * 0.05;
            let mut last = 0;
            while a < 2.0 * top {
                let b = if next() < 0.3 {
                    a
                } else {
                    a * (1.0 + 0.5 * next())
                };
                let slot = bands.slot_of(a, b);
                assert!(slot >= last, "[{a}, {b}] in slot {slot} after slot {last}");
                last = slot;
                a = b * (1.0 + 0.3 * next()) + 1e-7;
            }
        }
    }

    #[test]
    fn any_luminances_give_a_slot_in_range() {
        let mut bands = Bands::new(0.5);
        for k in 0..MAX_BANDS + 3 {
            bands.push(k as f32, k as f32 + 0.5);
        }
        for (a, b) in [
            (f32::NAN, f32::NAN),
            (f32::NEG_INFINITY, f32::INFINITY),
            (f32::INFINITY, f32::INFINITY),
            (5.0, -1.0),
            (-3.0, 1e30),
        ] {
            assert!(bands.slot_of(a, b) < SLOTS, "[{a}, {b}]");
        }
    }
}
