//! Steps 1–3 over one window row for a block of four target pixels at once: each
//! window cluster's slot in each target, what each (window pixel, slot) gives, weighed
//! (Eqns. 8, 9, 12, 13) and added to the targets' window sums.
//!
//! Target t sits in lane t, so that the loop over the row's clusters runs once for all
//! four: the clusters are read and put in slots once, and the weights are computed four
//! at a time. The row spans the four windows together; a cluster outside a target's own
//! window has geometry weight 0 there. The slots come first, in loops of their own: the
//! band counts of every cluster, then the shares of those that meet several bands of
//! some target (`bands`).

use bytemuck::cast;
use wide::{f32x4, i32x4};

use super::bands::LaneBands;
use super::stripe::WindowCluster;
use super::target::Target;
use super::{BLACK, LANES, PoissonFilter, SLOT_INDEX};
use crate::simd::Instructions;

/// One window row: its clusters' luminance intervals and sums, in the columns that
/// the four targets' windows cover together.
pub(super) struct RowClusters<'a> {
    pub min: &'a [f32],
    pub max: &'a [f32],
    pub clusters: &'a [WindowCluster],
    pub columns: &'a [u32],
}

/// What each target has so far of the run of clusters it is in, lane t for target t. A
/// pixel's clusters are sorted and their slots never descend, so what a pixel gives a
/// slot is one run of consecutive clusters.
struct Runs {
    irradiance: [f32x4; 3],
    count: f32x4,
    radiance_lum: f32x4,
    lit_lum: f32x4,
    slots: i32x4,
    /// W_g · W_n of the run's pixel (Eqn. 9).
    geometry: f32x4,
}

/// What the four targets share for one window row.
pub(super) struct RowWeights<'a> {
    /// `geometry[i]` holds the four targets' W_g · W_n for column `first_column + i`
    /// (0 outside a target's window).
    pub geometry: &'a [f32x4],
    pub first_column: isize,
    /// The targets' bounds of a gap's f̂_s.
    pub caps: f32x4,
}

/// Adds one window row to the four targets' window sums; `scratch` (the row's slots,
/// and the clusters that need shares) is working memory. With `IN_TABLE` every run's
/// count and every N_p are inside the weight table. Runs the copy compiled for
/// x86-64-v3 where the CPU has it (`crate::simd`).
pub(super) fn gather_row<const IN_TABLE: bool>(
    instructions: Instructions,
    lanes: &LaneBands,
    targets: &mut [Target; LANES],
    poisson: &PoissonFilter,
    row: RowClusters,
    weights: RowWeights,
    scratch: (&mut Vec<i32x4>, &mut Vec<u32>),
) {
    #[cfg(target_arch = "x86_64")]
    if instructions.x86_64_v3() {
        // The arguments spelled out again: bundled in a struct, they cost 3.5 %.
        #[target_feature(enable = "avx2,fma,bmi1,bmi2")]
        fn x86_64_v3<const IN_TABLE: bool>(
            lanes: &LaneBands,
            targets: &mut [Target; LANES],
            poisson: &PoissonFilter,
            row: RowClusters,
            weights: RowWeights,
            scratch: (&mut Vec<i32x4>, &mut Vec<u32>),
        ) {
            gather_row_with::<IN_TABLE>(lanes, targets, poisson, row, weights, scratch)
        }
        // SAFETY: the CPU has every feature `x86_64_v3` is compiled for.
        #[allow(unsafe_code)]
        return unsafe { x86_64_v3::<IN_TABLE>(lanes, targets, poisson, row, weights, scratch) };
    }
    gather_row_with::<IN_TABLE>(lanes, targets, poisson, row, weights, scratch)
}

/// [`gather_row`]'s body, compiled once for each instruction set.
#[inline(always)]
fn gather_row_with<const IN_TABLE: bool>(
    lanes: &LaneBands,
    targets: &mut [Target; LANES],
    poisson: &PoissonFilter,
    row: RowClusters,
    weights: RowWeights,
    (slots, several): (&mut Vec<i32x4>, &mut Vec<u32>),
) {
    let RowWeights {
        geometry,
        first_column,
        caps,
    } = weights;
    // The slots first, in loops of their own, so that the weighing below does not wait
    // on each search. Where a cluster meets several bands of some target (a quarter of
    // them on `spheres`), its shares wait for a second loop: as a branch in the first,
    // which way it went would be mispredicted often.
    let n = row.min.len();
    if slots.len() < n {
        slots.resize(n, i32x4::ZERO);
        several.resize(n, 0);
    }
    let mut n_several = 0;
    for (i, ((&a, &b), slot)) in row.min.iter().zip(row.max).zip(&mut slots[..n]).enumerate() {
        let needs_shares;
        (*slot, needs_shares) = lanes.counts(a, b);
        several[n_several] = i as u32;
        n_several += needs_shares as usize;
    }
    for &i in &several[..n_several] {
        let i = i as usize;
        slots[i] = lanes.shares(row.min[i], row.max[i], slots[i]);
    }
    let mut runs = Runs {
        irradiance: [f32x4::ZERO; 3],
        count: f32x4::ZERO,
        radiance_lum: f32x4::ZERO,
        lit_lum: f32x4::ZERO,
        slots: i32x4::ZERO,
        geometry: f32x4::ZERO,
    };
    let mut run_column = u32::MAX;
    for ((&slots, c), &column) in slots[..n].iter().zip(row.clusters).zip(row.columns) {
        let same_column = i32x4::splat(-((column == run_column) as i32));
        let same: i32x4 = slots.simd_eq(runs.slots) & same_column;
        weigh::<IN_TABLE>(&runs, !same, targets, poisson, caps);
        let keep: f32x4 = cast(same);
        let [i0, i1, i2, n] = c.sums.to_array();
        for (run, v) in runs.irradiance.iter_mut().zip([i0, i1, i2]) {
            *run = f32x4::splat(v) + (*run & keep);
        }
        let [radiance_lum, lit_lum, ..] = c.lums.to_array();
        runs.count = f32x4::splat(n) + (runs.count & keep);
        runs.radiance_lum = f32x4::splat(radiance_lum) + (runs.radiance_lum & keep);
        runs.lit_lum = f32x4::splat(lit_lum) + (runs.lit_lum & keep);
        runs.slots = slots;
        runs.geometry = geometry[(column as isize - first_column) as usize];
        run_column = column;
    }
    weigh::<IN_TABLE>(&runs, i32x4::splat(-1), targets, poisson, caps);
}

/// Adds, in the lanes where `ended` is set, what a window pixel gives its run's slot,
/// weighed by W = g · W_pois (Eqn. 9), to that target's sums of the slot.
#[inline(always)]
fn weigh<const IN_TABLE: bool>(
    runs: &Runs,
    ended: i32x4,
    targets: &mut [Target; LANES],
    poisson: &PoissonFilter,
    caps: f32x4,
) {
    // The counts are exact as floats (below 2^24).
    let (slots, counts) = (
        runs.slots.to_array(),
        runs.count.fast_trunc_int().to_array(),
    );
    let mut w_pois = [0.0f32; LANES];
    for (t, w) in w_pois.iter_mut().enumerate() {
        let (n_p, count) = (
            targets[t].n_p[slots[t] as usize & (SLOT_INDEX - 1)],
            counts[t],
        );
        *w = if IN_TABLE {
            // One load per target.
            let (table, side) = poisson.table();
            table[n_p as usize * side + count as usize]
        } else {
            poisson.weight(n_p, count as u32)
        };
    }
    let weight = (runs.geometry * f32x4::new(w_pois)) & cast::<i32x4, f32x4>(ended); // Eqn. 9
    // Eqn. 12: f̂_s = R̂ / (Î · T), a scalar (luminances).
    // Deviation from paper: Eqn. 13 takes f̂_s from the neighbour c. Where p has samples
    // in this band we take p's own f̂_s instead (applied once, at the end), so that only
    // irradiance crosses pixels: on glossy surfaces f_s changes faster than the window
    // (highlights), and the neighbour's f̂_s smeared highlights into blobs (spheres at
    // 16 spp: relMSE 3.97 with f̂_s^c). On diffuse surfaces the two are the same number,
    // 1/π.
    // Where p has no samples (a gap) we take the smaller of f̂_s^c and p's f̂_s over all
    // its samples: either alone can be a glossy peak's (a one-sample highlight next to
    // p, or p's own), and multiplying a bright band by it spread fireflies over the
    // window (spheres 64², 1 spp: relMSE 118 with f̂_s^c, 0.32 with the smaller; 16 spp:
    // 0.174 and 0.024).
    let black = f32x4::splat(BLACK);
    let f_s_c = (runs.radiance_lum / runs.lit_lum.fast_max(black)) & runs.lit_lum.simd_gt(black);
    // p's bands are the odd slots; each holds p's samples.
    let in_band: f32x4 = cast((runs.slots << 31) >> 31);
    let wf = weight * in_band.select(f32x4::ONE, f_s_c.fast_min(caps));
    // Eqn. 13, times T_p at the end; one vector per target.
    let weighed = f32x4::transpose([
        wf * runs.irradiance[0],
        wf * runs.irradiance[1],
        wf * runs.irradiance[2],
        weight * runs.count,
    ]);
    for t in 0..LANES {
        targets[t].window_sums[slots[t] as usize & (SLOT_INDEX - 1)] += weighed[t];
    }
}
