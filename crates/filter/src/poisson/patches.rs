//! The consistent mixing's similarity test between patches (docs/filter.md, "The
//! similarity test between patches"), for a block of four targets and one layer.
//!
//! ω_c is the test of `gather::similarities` with each slot's count N^s and each band's
//! Σ lum Î summed over the (2r + 1)² pixels around c and around p (the patches), all
//! put in p's slots, in place of the two pixels' own. Where the light differs (a shadow's
//! edge), each term of χ² grows about (2r + 1)²-fold for the same degrees of freedom, so
//! that an edge a pixel's few samples cannot show is seen; where it does not, χ² stays
//! near ν. Only patch pixels whose geometry matches the patch's centre's
//! (`Geometry::patch_exclusions`) and whose texture is not black (those are not in the
//! stripe) are summed.
//!
//! The exponent is the larger of the patches' and the two pixels' own, so that the test
//! never keeps a neighbour that the pixels' own test rejects: patches are alike where an
//! edge runs through p (a checker's black square leaves a band of p's samples unlit,
//! which its black neighbours, left out of the patch, do not show). The weighing is
//! unchanged: c's own clusters weighed by ω_c.
//!
//! For the block: the slots of every cluster in the four windows and r pixels around
//! them, their counts and Σ lum Î per pixel and slot in a dense table (lane t for target
//! t), p's patch sums, then each window pixel's patch sums, χ² and ω, and the weighing.

use wide::{f32x4, i32x4};

use super::bands::{LANES, LaneBands, SLOT_INDEX};
#[cfg(target_arch = "x86_64")]
use super::chi2::EightLanes;
use super::chi2::{self, PSlot, Patch};
use super::gather::{row_slots, weigh_clusters};
use super::stripe::Stripe;
use super::target::Target;
use crate::geometry::exp_neg;
use crate::simd::Instructions;

/// Working memory, reused from block to block.
#[derive(Default)]
pub(super) struct PatchScratch {
    /// The slots of the window rows' clusters in the four targets, row after row, and
    /// where each row's start.
    slots: Vec<i32x4>,
    row_starts: Vec<usize>,
    several: Vec<u32>,
    /// Per region pixel and slot: Σ N and Σ lum Î, lane t for target t; 0 outside the
    /// image.
    counts: Vec<f32x4>,
    lums: Vec<f32x4>,
    /// The same summed over the 2r + 1 rows around each window row.
    column_counts: Vec<f32x4>,
    column_lums: Vec<f32x4>,
    /// The same summed over each window pixel's patch.
    patch_counts: Vec<f32x4>,
    patch_lums: Vec<f32x4>,
    /// p's side of the χ² in each slot in use.
    p_slots: Vec<PSlot>,
    /// ω of every window pixel, laid out as the block's geometry weights.
    omega: Vec<f32x4>,
    /// Whether any cluster of the region lies in each slot of any target, and those
    /// slots: the others add nothing to any χ² (their terms are exactly 0).
    in_use: Vec<bool>,
    used: Vec<usize>,
}

/// What one block's windows are, for one layer.
pub(super) struct Block<'a> {
    pub held: &'a Stripe,
    /// Every image pixel's patch (`Geometry::patch_exclusions`).
    pub exclusions: &'a [u32],
    pub size: (usize, usize),
    /// r: patches of (2r + 1)² pixels.
    pub radius: usize,
    /// The columns (`columns.0..=columns.1`) and rows (`rows.0..rows.1`) the four
    /// windows cover together.
    pub columns: (usize, usize),
    pub rows: (usize, usize),
    /// The image column and row of the geometry weights' first entry, and their row
    /// length: `geometry[i * row + j]` is W_g·W_n at (first.0 + j, first.1 + i), 0
    /// outside a target's window.
    pub first: (isize, isize),
    pub row: usize,
    pub geometry: &'a [f32x4],
    /// The targets' pixels (`None` past the image).
    pub pixels: [Option<usize>; LANES],
    /// The targets' bounds of a gap's f̂_s.
    pub caps: f32x4,
}

/// Adds the block's windows to the four targets' window sums, each window pixel weighed
/// by the ω of the patch test. Runs the copy compiled for x86-64-v3 where the CPU has it
/// (`crate::simd`).
pub(super) fn gather_block(
    instructions: Instructions,
    lanes: &LaneBands,
    targets: &mut [Target; LANES],
    block: &Block,
    scratch: &mut PatchScratch,
) {
    #[cfg(target_arch = "x86_64")]
    if let Some(eight) = EightLanes::new(instructions) {
        #[target_feature(enable = "avx2,fma,bmi1,bmi2")]
        fn x86_64_v3(
            lanes: &LaneBands,
            targets: &mut [Target; LANES],
            block: &Block,
            scratch: &mut PatchScratch,
            eight: EightLanes,
        ) {
            gather_block_with(lanes, targets, block, scratch, Some(eight))
        }
        // SAFETY: the CPU has every feature `x86_64_v3` is compiled for.
        #[allow(unsafe_code)]
        return unsafe { x86_64_v3(lanes, targets, block, scratch, eight) };
    }
    gather_block_with(lanes, targets, block, scratch, None)
}

/// Where the χ² of the patch test runs on eight lanes (`chi2`): on x86-64 where the
/// CPU has AVX.
#[cfg(target_arch = "x86_64")]
type Eight = Option<EightLanes>;
#[cfg(not(target_arch = "x86_64"))]
type Eight = Option<std::convert::Infallible>;

/// [`gather_block`]'s body, compiled once for each instruction set.
#[inline(always)]
fn gather_block_with(
    lanes: &LaneBands,
    targets: &mut [Target; LANES],
    block: &Block,
    s: &mut PatchScratch,
    eight: Eight,
) {
    let (width, height) = block.size;
    let r = block.radius;
    let (cx0, cx1) = block.columns;
    let (qy0, qy1) = block.rows;
    // The region: the windows and r pixels around them, also past the image's edge
    // (where it is 0), so that every patch is a square of it. Region column i is image
    // column cx0 + i − r, region row i image row qy0 + i − r.
    let (region_row, region_rows) = (cx1 - cx0 + 1 + 2 * r, qy1 - qy0 + 2 * r);
    let n_slots = 2 * lanes.len() + 1;
    for table in [&mut s.counts, &mut s.lums] {
        table.clear();
        table.resize(region_row * region_rows * n_slots, f32x4::ZERO);
    }
    s.slots.clear();
    s.row_starts.clear();
    s.in_use.clear();
    s.in_use.resize(n_slots, false);
    let (ex0, ex1) = (cx0.saturating_sub(r), (cx1 + r).min(width - 1));
    for y in qy0.saturating_sub(r)..(qy1 + r).min(height) {
        let row = block.held.row(y, ex0, ex1);
        let start = s.slots.len();
        s.row_starts.push(start);
        s.slots.resize(start + row.min.len(), i32x4::ZERO);
        row_slots(lanes, &row, &mut s.slots[start..], &mut s.several);
        let base = (y + r - qy0) * region_row;
        let counts: &mut [f32] = bytemuck::cast_slice_mut(&mut s.counts);
        let lums: &mut [f32] = bytemuck::cast_slice_mut(&mut s.lums);
        // The same length, so that one bounds check serves both.
        let len = counts.len();
        let (counts, lums) = (&mut counts[..len], &mut lums[..len]);
        for ((slot, c), &column) in s.slots[start..].iter().zip(row.clusters).zip(row.columns) {
            // column ≥ cx0 − r: the region's column column + r − cx0.
            let cell = (base + column as usize + r - cx0) * n_slots;
            let (n, lum) = (c.sums.to_array()[3], c.lums.to_array()[2]);
            for (t, &slot) in slot.to_array().iter().enumerate() {
                let k = slot as usize & (SLOT_INDEX - 1);
                let i = (cell + k) * LANES + t;
                counts[i] += n;
                lums[i] += lum;
                s.in_use[k] = true;
            }
        }
    }
    box_sums(s, r, (region_row, region_rows), n_slots);
    s.used.clear();
    s.used.extend((0..n_slots).filter(|&k| s.in_use[k]));
    // A window pixel's patch: its box less the pixels left out of it.
    let window_row = cx1 - cx0 + 1;
    let exclusions = |x: usize, y: usize| block.exclusions[y * width + x];
    for y in qy0..qy1 {
        for x in cx0..=cx1 {
            let left_out = exclusions(x, y);
            if left_out != 0 {
                let cell = (y - qy0) * window_row + x - cx0;
                let centre = (y - qy0 + r) * region_row + x - cx0 + r;
                leave_out(s, cell, centre, left_out, r, region_row, n_slots);
            }
        }
    }
    // Where a window pixel's patch sums start, and its own sums in the region.
    let patch_of = |x: usize, y: usize| ((y - qy0) * window_row + x - cx0) * n_slots;
    let cell_of = |x: usize, y: usize| ((y - qy0 + r) * region_row + x - cx0 + r) * n_slots;

    // p's patch, lane t from target t's, and the weight of its ring: per slot in use,
    // p's side of both tests (`chi2::PSlot`).
    let ring_weight = f32x4::new(std::array::from_fn(|t| {
        (RING_SAMPLES / targets[t].n_p_all.max(1.0)).min(1.0)
    }));
    let at_p = block.pixels.map(|p| {
        p.map(|p| {
            (
                patch_of(p % width, p / width),
                cell_of(p % width, p / width),
            )
        })
    });
    s.p_slots.clear();
    for &k in &s.used {
        let mut lanes = [[0.0f32; LANES]; 5];
        for (t, at) in at_p.iter().enumerate() {
            let Some((at, centre)) = *at else { continue };
            let lane = |v: &[f32x4], i: usize| v[i].to_array()[t];
            let (n, lum) = (lane(&s.patch_counts, at + k), lane(&s.patch_lums, at + k));
            let (n_c, lum_c) = (lane(&s.counts, centre + k), lane(&s.lums, centre + k));
            let inv_var = targets[t].slot_stats[k].to_array()[2];
            for (v, x) in lanes
                .iter_mut()
                .zip([n_c, lum_c, n - n_c, lum - lum_c, inv_var])
            {
                v[t] = x;
            }
        }
        let [n_c, lum_c, n_ring, lum_ring, inv_var] = lanes.map(f32x4::new);
        let p = PSlot::new(k, [n_c, lum_c], [n_ring, lum_ring], inv_var, ring_weight);
        s.p_slots.push(p);
    }

    // ω of every window pixel: the exponents first (+∞ where there is nothing to weigh,
    // whose ω is then 0), then the exponentials in a loop of their own, where one
    // pixel's need not wait for the last one's χ².
    s.omega.clear();
    s.omega
        .resize(block.geometry.len(), f32x4::splat(f32::INFINITY));
    for y in qy0..qy1 {
        let i = (y as isize - block.first.1) as usize;
        for x in cx0..=cx1 {
            let j = (x as isize - block.first.0) as usize;
            let g = block.geometry[i * block.row + j];
            // A pixel without clusters (a black texel) has nothing to weigh.
            if !g.simd_gt(f32x4::ZERO).any() || !block.held.has_clusters(x, y) {
                continue;
            }
            let (at, centre) = (patch_of(x, y), cell_of(x, y));
            let c = Patch {
                centre: [&s.counts[centre..][..n_slots], &s.lums[centre..][..n_slots]],
                whole: [
                    &s.patch_counts[at..][..n_slots],
                    &s.patch_lums[at..][..n_slots],
                ],
            };
            let exponent = match eight {
                #[cfg(target_arch = "x86_64")]
                Some(eight) => eight.exponent(&s.p_slots, ring_weight, c),
                _ => chi2::exponent(&s.p_slots, ring_weight, c),
            };
            s.omega[i * block.row + j] = exponent;
        }
    }
    let tiny = f32x4::splat(f32::MIN_POSITIVE);
    for (omega, &g) in s.omega.iter_mut().zip(block.geometry) {
        let weight = g * exp_neg(*omega);
        *omega = weight & weight.simd_ge(tiny);
    }

    // The weighing, window row by window row.
    let first_row = qy0.saturating_sub(r);
    for y in qy0..qy1 {
        let row = block.held.row(y, cx0, cx1);
        let before = if cx0 > ex0 {
            block.held.row(y, ex0, cx0 - 1).min.len()
        } else {
            0
        };
        let start = s.row_starts[y - first_row] + before;
        let slots = &s.slots[start..start + row.min.len()];
        let i = (y as isize - block.first.1) as usize;
        let omega = &s.omega[i * block.row..(i + 1) * block.row];
        weigh_clusters(targets, &row, slots, omega, block.first.0, block.caps);
    }
}

/// Each window pixel's (2r + 1)² box of the region's sums, into `s.patch_counts` and
/// `s.patch_lums` (window pixel after window pixel, n_slots each): the 2r + 1 rows
/// around each window row first, then the 2r + 1 columns of those.
#[inline(always)]
fn box_sums(
    s: &mut PatchScratch,
    r: usize,
    (region_row, region_rows): (usize, usize),
    n_slots: usize,
) {
    let (window_row, window_rows) = (region_row - 2 * r, region_rows - 2 * r);
    let run = region_row * n_slots;
    for (table, columns) in [
        (&s.counts, &mut s.column_counts),
        (&s.lums, &mut s.column_lums),
    ] {
        // Each entry is written before it is read: no need to clear.
        if columns.len() < window_rows * run {
            columns.resize(window_rows * run, f32x4::ZERO);
        }
        for (y, out) in columns[..window_rows * run]
            .chunks_exact_mut(run)
            .enumerate()
        {
            sum_of_runs(out, |d| &table[(y + d) * run..(y + d + 1) * run], 2 * r + 1);
        }
    }
    let patch = window_row * n_slots;
    for (columns, boxes) in [
        (&s.column_counts, &mut s.patch_counts),
        (&s.column_lums, &mut s.patch_lums),
    ] {
        if boxes.len() < window_rows * patch {
            boxes.resize(window_rows * patch, f32x4::ZERO);
        }
        for (y, out) in boxes[..window_rows * patch]
            .chunks_exact_mut(patch)
            .enumerate()
        {
            let row = &columns[y * run..(y + 1) * run];
            sum_of_runs(out, |d| &row[d * n_slots..d * n_slots + patch], 2 * r + 1);
        }
    }
}

/// `out[i]` = Σ_d `run(d)[i]` over d in 0..n, added in that order, in one pass. Summed
/// as plain floats, lane by lane (the same sums), so that the compiler uses the widest
/// vectors of the copy it compiles (eight lanes with x86-64-v3).
#[inline(always)]
fn sum_of_runs<'a>(out: &mut [f32x4], run: impl Fn(usize) -> &'a [f32x4], n: usize) {
    let out: &mut [f32] = bytemuck::cast_slice_mut(out);
    let len = out.len();
    let run = |d: usize| -> &'a [f32] { &bytemuck::cast_slice(run(d))[..len] };
    match n {
        3 => {
            let (a, b, c) = (run(0), run(1), run(2));
            for (((o, &a), &b), &c) in out.iter_mut().zip(a).zip(b).zip(c) {
                *o = a + b + c;
            }
        }
        _ => {
            out.copy_from_slice(run(0));
            for d in 1..n {
                for (o, &v) in out.iter_mut().zip(run(d)) {
                    *o += v;
                }
            }
        }
    }
}

/// Takes the pixels of `left_out` (bits as in `Geometry::patch_exclusions`) out of the
/// box of window pixel `cell`, whose centre is region pixel `centre`.
#[inline(always)]
fn leave_out(
    s: &mut PatchScratch,
    cell: usize,
    centre: usize,
    left_out: u32,
    r: usize,
    region_row: usize,
    n_slots: usize,
) {
    let side = 2 * r + 1;
    let mut bits = left_out;
    let (out_c, out_l) = (
        &mut s.patch_counts[cell * n_slots..][..n_slots],
        &mut s.patch_lums[cell * n_slots..][..n_slots],
    );
    while bits != 0 {
        let bit = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        let (ex, ey) = (bit % side, bit / side);
        let at = (centre + ey * region_row + ex) - (r * region_row + r);
        let (c, l) = (
            &s.counts[at * n_slots..][..n_slots],
            &s.lums[at * n_slots..][..n_slots],
        );
        for (o, &v) in out_c.iter_mut().zip(c) {
            *o -= v;
        }
        for (o, &v) in out_l.iter_mut().zip(l) {
            *o -= v;
        }
    }
}

/// The samples p has in a layer up to which its patch's ring counts fully (w = 1);
/// beyond, w = RING_SAMPLES / N_p, so that as the count grows the test tends to the two
/// pixels' own and stays consistent: a patch test alone keeps a neighbour whose patch
/// looks like p's where p itself differs (a caustic's thin line). Measured at 256²
/// (docs/filter.md, "The similarity test between patches"): 8, 16, 32, 64.
pub(super) const RING_SAMPLES: f32 = 16.0;
