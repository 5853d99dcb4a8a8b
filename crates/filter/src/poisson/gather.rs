//! Steps 1–3 over one window row for a block of four target pixels at once: each
//! window cluster's slot in each target, what each (window pixel, slot) gives, weighed
//! (Eqns. 8, 9, 12, 13) and added to the targets' window sums.
//!
//! Target t sits in lane t, so that the loop over the row's clusters runs once for all
//! four: the clusters are read and put in slots once, and the weights are computed four
//! at a time. The row spans the four windows together; a cluster outside a target's own
//! window has geometry weight 0 there. The slots come first, in loops of their own: the
//! band counts of every cluster, then the shares of those that meet several bands of
//! some target (`bands`). With the consistent mixing a loop of its own then finds each
//! window pixel's similarity weight ω in each target (`similarities`), before the
//! weighing needs it.

use bytemuck::cast;
use wide::{f32x4, i32x4};

use super::bands::{LANES, LaneBands, SLOT_INDEX};
use super::layer::BLACK;
use super::stripe::RowClusters;
use super::target::Target;
use super::weights::PoissonFilter;
use crate::geometry::exp_neg;
use crate::simd::Instructions;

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

/// The working memory of one window row: its clusters' slots, the clusters that need
/// shares, and each column's ω.
pub(super) type RowScratch<'a> = (&'a mut Vec<i32x4>, &'a mut Vec<u32>, &'a mut Vec<f32x4>);

/// Adds one window row to the four targets' window sums; `scratch` is working memory.
/// With `IN_TABLE` every run's count and every N_p are inside the weight table; with
/// `CONSISTENT` each window pixel is weighed by its ω (`crate::Mixing::Consistent`),
/// and the table is not used. Runs
/// the copy compiled for x86-64-v3 where the CPU has it (`crate::simd`).
pub(super) fn gather_row<const IN_TABLE: bool, const CONSISTENT: bool>(
    instructions: Instructions,
    lanes: &LaneBands,
    targets: &mut [Target; LANES],
    poisson: &PoissonFilter,
    row: RowClusters,
    weights: RowWeights,
    scratch: RowScratch,
) {
    #[cfg(target_arch = "x86_64")]
    if instructions.x86_64_v3() {
        // The arguments spelled out again: bundled in a struct, they cost 3.5 %.
        #[target_feature(enable = "avx2,fma,bmi1,bmi2")]
        fn x86_64_v3<const IN_TABLE: bool, const CONSISTENT: bool>(
            lanes: &LaneBands,
            targets: &mut [Target; LANES],
            poisson: &PoissonFilter,
            row: RowClusters,
            weights: RowWeights,
            scratch: RowScratch,
        ) {
            gather_row_with::<IN_TABLE, CONSISTENT>(lanes, targets, poisson, row, weights, scratch)
        }
        // SAFETY: the CPU has every feature `x86_64_v3` is compiled for.
        #[allow(unsafe_code)]
        return unsafe {
            x86_64_v3::<IN_TABLE, CONSISTENT>(lanes, targets, poisson, row, weights, scratch)
        };
    }
    gather_row_with::<IN_TABLE, CONSISTENT>(lanes, targets, poisson, row, weights, scratch)
}

/// [`gather_row`]'s body, compiled once for each instruction set.
#[inline(always)]
fn gather_row_with<const IN_TABLE: bool, const CONSISTENT: bool>(
    lanes: &LaneBands,
    targets: &mut [Target; LANES],
    poisson: &PoissonFilter,
    row: RowClusters,
    weights: RowWeights,
    (slots, several, omega): RowScratch,
) {
    let RowWeights {
        geometry,
        first_column,
        caps,
    } = weights;
    let n = row.min.len();
    if slots.len() < n {
        slots.resize(n, i32x4::ZERO);
    }
    row_slots(lanes, &row, &mut slots[..n], several);
    if CONSISTENT {
        omega.resize(2 * (geometry.len() + 1), f32x4::ZERO);
        similarities(targets, &row, &slots[..n], geometry, first_column, omega);
        weigh_clusters(targets, &row, &slots[..n], omega, first_column, caps);
        return;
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

/// The slots of a row's clusters in the four targets, into `slots` (as long as the row);
/// `several` is working memory. The slots first, in loops of their own, so that the
/// weighing does not wait on each search. Where a cluster meets several bands of some
/// target (a quarter of them on `spheres`), its shares wait for a second loop: as a
/// branch in the first, which way it went would be mispredicted often.
#[inline(always)]
pub(super) fn row_slots(
    lanes: &LaneBands,
    row: &RowClusters,
    slots: &mut [i32x4],
    several: &mut Vec<u32>,
) {
    if several.len() < slots.len() {
        several.resize(slots.len(), 0);
    }
    let mut n_several = 0;
    for (i, ((&a, &b), slot)) in row
        .min
        .iter()
        .zip(row.max)
        .zip(slots.iter_mut())
        .enumerate()
    {
        let needs_shares;
        (*slot, needs_shares) = lanes.counts(a, b);
        several[n_several] = i as u32;
        n_several += needs_shares as usize;
    }
    for &i in &several[..n_several] {
        let i = i as usize;
        slots[i] = lanes.shares(row.min[i], row.max[i], slots[i]);
    }
}

/// The consistent mixing's step 3: every cluster of the row weighed by its pixel's ω,
/// added to its slot's sums in each target. One weight for all of a pixel's slots needs
/// no runs: in a gap, f̂_s is the cluster's own (bounded by p's; see `weigh`), not its
/// run's.
#[inline(always)]
pub(super) fn weigh_clusters(
    targets: &mut [Target; LANES],
    row: &RowClusters,
    slots: &[i32x4],
    omega: &[f32x4],
    first_column: isize,
    caps: f32x4,
) {
    for ((&s, c), &column) in slots.iter().zip(row.clusters).zip(row.columns) {
        let w = omega[(column as isize - first_column) as usize];
        let [i0, i1, i2, n] = c.sums.to_array();
        let f_s_c = f32x4::splat(c.lums.to_array()[3]);
        // p's bands are the odd slots; p's own f̂_s is applied in `Target::finish`.
        let in_band: f32x4 = cast((s << 31) >> 31);
        let wf = w * in_band.select(f32x4::ONE, f_s_c.fast_min(caps));
        let weighed = f32x4::transpose([
            wf * f32x4::splat(i0),
            wf * f32x4::splat(i1),
            wf * f32x4::splat(i2),
            w * f32x4::splat(n),
        ]);
        let s = s.to_array();
        for t in 0..LANES {
            targets[t].window_sums[s[t] as usize & (SLOT_INDEX - 1)] += weighed[t];
        }
    }
}

/// The consistent mixing's similarity weight of every window pixel c of the row in
/// each target p, by column into `omega` (lane t for target t; `omega` holds twice the
/// columns and two more, for working memory):
///   ω_c = W_g·W_n · exp(−χ²_pc / 2ν_pc),
///   χ²_pc = Σ_s (N_p^s − N_c^s)² / (N_p^s + N_c^s) + Σ_shared bands (mean test),
/// the first sum over p's bands and gaps s that either pixel has samples in, the second
/// over p's bands that c has samples in too (`run_terms`); ν_pc = max(1, terms − 1), the
/// degrees of freedom of the comparison. For large counts (N_p − N_c)² / (N_p + N_c) ≈
/// −½ [ln W_pois(N_p | N_c) + ln W_pois(N_c | N_p)] (Eqn. 8 in its Gaussian limit), so
/// ω is a power of the paper's Poisson weights multiplied over the bands, taken both
/// ways. One weight for all of c's
/// bands, so that it cannot tilt the mixture between them: where c's samples are
/// distributed as p's, χ² stays near ν whatever the sample count; across an edge of
/// the illumination it grows like the count, and ω goes to 0.
///
/// Over c's runs (one per slot it has samples in) the count part is n_p + Σ_runs
/// [(N_p − N)² / (N_p + N) − N_p]: p's bands that c has no samples in each add N_p.
#[inline(always)]
fn similarities(
    targets: &[Target; LANES],
    row: &RowClusters,
    slots: &[i32x4],
    geometry: &[f32x4],
    first_column: isize,
    omega: &mut [f32x4],
) {
    let n_p_all = f32x4::new(std::array::from_fn(|t| targets[t].n_p_all));
    let n_bands = f32x4::new(std::array::from_fn(|t| targets[t].bands.len() as f32));
    // Per column: χ² (in `omega` until the end) and its degrees of freedom so far; one
    // spare entry at the end for the run before the first cluster. Stored at every
    // cluster rather than behind a branch at the end of each pixel, which was
    // mispredicted (pixels hold one to eight clusters a layer).
    let columns = geometry.len();
    let (omega, dof_of) = omega.split_at_mut(columns + 1);
    let (mut chi2, mut dof) = (f32x4::ZERO, f32x4::ZERO);
    // The run's N and Σ lum Î, and p's [N_p, mean, 1 / variance] of its slot.
    let (mut run_count, mut run_lum) = (f32x4::ZERO, f32x4::ZERO);
    let mut run_p = [f32x4::ZERO; 3];
    let mut run_slots = i32x4::splat(-1);
    let mut run_column = u32::MAX;
    let mut run_at = columns;
    for ((&s, c), &column) in slots.iter().zip(row.clusters).zip(row.columns) {
        let same_column = column == run_column;
        let same = s.simd_eq(run_slots) & i32x4::splat(-(same_column as i32));
        // The runs that end here add their terms to the pixel they belong to (none
        // before the first cluster: its count is 0 and so are its terms).
        let ended: f32x4 = cast(!same);
        let (terms, more_dof) = run_terms(run_count, run_lum, run_p);
        chi2 += terms & ended;
        dof += more_dof & ended;
        omega[run_at] = chi2;
        dof_of[run_at] = dof;
        let new_pixel = f32x4::splat(f32::from_bits((same_column as u32).wrapping_sub(1)));
        (chi2, dof) = (chi2 & !new_pixel, dof & !new_pixel);
        let keep: f32x4 = cast(same);
        run_count = f32x4::splat(c.sums.to_array()[3]) + (run_count & keep);
        run_lum = f32x4::splat(c.lums.to_array()[2]) + (run_lum & keep);
        let at = s.to_array().map(|s| s as usize & (SLOT_INDEX - 1));
        let [n_p, mean, inv_var, _] =
            f32x4::transpose(std::array::from_fn(|t| targets[t].slot_stats[at[t]]));
        run_p = [n_p, mean, inv_var];
        run_slots = s;
        run_column = column;
        run_at = (column as isize - first_column) as usize;
    }
    if run_column != u32::MAX {
        let (terms, more_dof) = run_terms(run_count, run_lum, run_p);
        omega[run_at] = chi2 + terms;
        dof_of[run_at] = dof + more_dof;
    }
    // ω from χ² column by column. Below f32's normal range it is 0: sums of subnormal
    // weights keep too few digits to divide.
    let tiny = f32x4::splat(f32::MIN_POSITIVE);
    for ((w, &dof), &g) in omega[..columns].iter_mut().zip(dof_of.iter()).zip(geometry) {
        let nu = (n_bands + dof - f32x4::ONE).fast_max(f32x4::ONE);
        let x = (n_p_all + *w).fast_max(f32x4::ZERO) / (nu + nu);
        let weight = g * exp_neg(x);
        *w = weight & weight.simd_ge(tiny);
    }
}

/// What one run of a window pixel's clusters (N samples in one slot, Σ lum Î = `lum`)
/// adds to χ² and to its degrees of freedom, lane by lane: (N_p − N)² / (N_p + N) − N_p
/// for the counts (see `similarities`), and, where p has samples in the band too, the
/// squared difference of the two means over its variance, less `MEAN_TEST_SLACK`,
///   max(0, (m_p − lum/N)² / (v_p (1/N_p + 1/N)) − slack),
/// one degree of freedom more; a gap run (N_p = 0) adds one as well. Without the mean
/// test a neighbour whose counts match p's but whose band lies lower or higher (a
/// gradient of the light across the window) would be kept at any sample count.
#[inline(always)]
fn run_terms(count: f32x4, lum: f32x4, [n_p, mean_p, inv_var]: [f32x4; 3]) -> (f32x4, f32x4) {
    let tiny = f32x4::splat(f32::MIN_POSITIVE);
    let sum = n_p + count;
    // One division for both terms: r = 1 / (N (N_p + N)); 0 / tiny where the run is
    // empty (before the first cluster).
    let r = f32x4::ONE / (count * sum).fast_max(tiny);
    let d = n_p - count;
    let counts = d * d * count * r - n_p;
    // (m_p − lum/N)² N_p N / (N_p + N) = (m_p N − lum)² N_p r.
    let e = mean_p * count - lum;
    let slack = f32x4::splat(MEAN_TEST_SLACK);
    let means = (e * e * inv_var * n_p * r - slack).fast_max(f32x4::ZERO);
    let has_samples = count.simd_gt(f32x4::ZERO);
    let shared = n_p.simd_gt(f32x4::ZERO) & has_samples;
    // A gap run, or a band both pixels have samples in, is one more degree of freedom.
    let dof = f32x4::ONE & has_samples & (shared | n_p.simd_eq(f32x4::ZERO));
    (counts + (means & shared), dof)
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

/// What the mean test forgives: a squared difference of two band means up to this many
/// variances costs nothing (about 2 standard deviations), so that where the light is
/// the same the weights do not follow p's own noise (a range weight on a noisy p pulls
/// the result toward it: thin dark lines at 16 spp, relMSE 2.3·10⁻⁵ without the slack,
/// 5.2·10⁻⁶ with it, 5.1·10⁻⁶ for the paper's mixing); where a gradient moves the mean,
/// the difference grows like the count and the slack stops mattering.
pub(super) const MEAN_TEST_SLACK: f32 = 4.0;
