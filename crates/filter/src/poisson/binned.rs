//! The binned mixing (`Mixing::Binned`; docs/filter.md, "The binned mixing"): the
//! consistent mixing's estimator with fixed luminance bins in place of p's bands.
//!
//! The consistent mixing sorts every window cluster into p's own bands and gaps, so that
//! its work per target grows with the window's clusters and p's bands. Here every
//! pixel layer's clusters are put once into [`BINS`] bins of the per-sample luminance of
//! their Î, [`BINS_PER_OCTAVE`] to an octave below the top of the layer's light
//! ([`BinScale`]; bin 0 holds black samples). A cluster between two bin centres is shared between them in
//! proportion (linearly in log luminance), so that a sample's bin moves smoothly with its
//! luminance. Per pixel and bin the histogram holds N, Σ Î, lum Σ R̂, lum Σ Î·T and
//! lum Σ Î, and per patch of (2r + 1)² pixels N and lum Σ Î, all made once per piece
//! of the image. A target then reads only its window's histograms:
//!
//! - ω_c = W_g·W_n · exp(−max(χ²_pix / 2ν_pix, χ²_patch / 2ν_patch)), the two tests of
//!   `patches` on the bins: χ² = Σ_k (N_p − N_c)² / (N_p + N_c) plus, in each bin both
//!   have samples in, the mean test max(0, t² − slack), t the difference of the two
//!   mean luminances less [`MEAN_TOLERANCE`] of p's, over its standard error ((µ · mean)²
//!   / 3 per sample); the patches' counts Ñ = N + w·N_ring with w = [`RING_SAMPLES`] /
//!   N_p (at most 1). Degrees of freedom as p's bands and gaps would count them (in
//!   `filter_target`).
//! - Per bin the window's sums S = Σ_c ω_c · (N, Σ Î, lum Σ R̂, lum Σ Î·T).
//! - L_p = (Σ R̂_p + T̃_p · Σ_k f_k · S_Î,k) / (N_p + Σ_k S_N,k) (Eqn. 13 summed over
//!   bins, as the consistent mixing sums its slots), f_k p's own f̂_s in bin k where p
//!   has samples there (with the bin's colour from p's own Î, shrunk toward the window's
//!   by [`COLOUR_PRIOR`] samples, as the consistent mixing does per band), else the
//!   window's f̂_s of the bin, lum S_R̂ / lum S_Î·T, at most p's f̂_s over all its
//!   samples (the bound of a gap's f̂_s).
//!
//! A target's work is its window's pixels times the bins in use there, whatever the
//! clusters per pixel: it does not grow with the sample count.

use piaf_format::{ClusterStatistics, luminance};
use rayon::prelude::*;
use wide::f32x4;

use super::gather::MEAN_TEST_SLACK;
use super::lanes::Lanes;
use super::layer::{BLACK, Layer, f_s_of};
use super::patches::RING_SAMPLES;
use super::target::COLOUR_PRIOR;
use crate::geometry::{Geometry, exp_neg};
use crate::simd::Instructions;

/// Luminance bins per pixel layer: bin 0 for black samples, then [`BINS_PER_OCTAVE`] to
/// an octave down from the top of the layer's light ([`BinScale`]; docs/filter.md, "The
/// binned mixing": 1 to an octave measured better than 1.5, 2 or 3).
pub(super) const BINS: usize = 16;
pub(super) const BINS_PER_OCTAVE: f32 = 1.0;

/// The rows of a pixel's histogram, each [`BINS`] long: N, Σ Î (three), lum Σ R̂,
/// lum Σ Î·T (T the pixel's texel), which a window sums; lum Σ Î, and the patch's N and
/// lum Σ Î, which the tests compare.
const N: usize = 0;
const IRRADIANCE: usize = 1;
const LUM_R: usize = 4;
const LUM_LIT: usize = 5;
/// The rows a window adds up.
const SUMMED: usize = 6;
const LUM_I: usize = 6;
const PATCH_N: usize = 7;
const PATCH_LUM: usize = 8;
const ROWS: usize = 9;

/// The difference of two means in a bin the mean test forgives, as a share of p's: a
/// bin an octave wide holds light that varies across the window, which a test of the
/// means alone rejects more sharply as the sample count grows (`water` 256², 256 spp,
/// relMSE with 0, 0.25, 0.5 and 1: 0.0208, 0.0174, 0.0163, 0.0153; `spheres` 4 spp
/// 0.0273, 0.0273, 0.0273, 0.0277; without any mean test `spheres` had 1.3 to 2.4 times
/// the error at every count). Beyond it the test grows with the count as before.
const MEAN_TOLERANCE: f32 = 0.5;

/// The share of a layer's samples (those of lit clusters) that may lie above its top
/// bin's luminance, in it.
const TOP_SHARE: f64 = 0.001;

/// Where a layer's bins lie: bin position x = (log2 m − `lowest`) · BINS_PER_OCTAVE + 1
/// for a per-sample mean luminance m > 0.
#[derive(Debug, Clone, Copy)]
pub(super) struct BinScale {
    lowest: f32,
}

impl BinScale {
    /// The scale of `layer`: the top bin an octave above the luminance that all but
    /// [`TOP_SHARE`] of its samples lie below, so that a few fireflies do not squeeze
    /// the rest of the light into the bottom bins (with the brightest cluster at the
    /// top, `water` at 256 spp filtered with twice the error it has at 64 spp).
    pub fn of(layer: &Layer, pixels: usize) -> Self {
        // Samples per quarter octave of log2 m, over a range no luminance leaves.
        const QUARTERS: usize = 4 * 2 * 128;
        let histogram = (0..pixels)
            .into_par_iter()
            .fold(
                || vec![0u64; QUARTERS],
                |mut h, p| {
                    for c in layer.usable(p) {
                        let m = mean_luminance(c);
                        if m > 0.0 {
                            let q = ((m.log2() + 128.0) * 4.0).clamp(0.0, (QUARTERS - 1) as f32);
                            h[q as usize] += c.n_samples() as u64;
                        }
                    }
                    h
                },
            )
            .reduce(
                || vec![0u64; QUARTERS],
                |mut a, b| {
                    a.iter_mut().zip(&b).for_each(|(a, b)| *a += b);
                    a
                },
            );
        let total: u64 = histogram.iter().sum();
        if total == 0 {
            return Self { lowest: 0.0 };
        }
        let mut below = 0u64;
        let mut quarter = QUARTERS - 1;
        for (q, &n) in histogram.iter().enumerate() {
            below += n;
            if below as f64 >= (1.0 - TOP_SHARE) * total as f64 {
                quarter = q;
                break;
            }
        }
        let top = (quarter + 1) as f32 / 4.0 - 128.0 + 1.0;
        Self {
            lowest: top - (BINS - 2) as f32 / BINS_PER_OCTAVE,
        }
    }

    /// The two bins a per-sample mean luminance `m` is shared between, and the share of
    /// the second: bin 0 alone for black, the top bin alone above it.
    fn bins(&self, m: f32) -> (usize, f32) {
        if m.is_nan() || m <= 0.0 {
            return (0, 0.0);
        }
        let top = (BINS - 1) as f32;
        let x = ((m.log2() - self.lowest) * BINS_PER_OCTAVE + 1.0).clamp(1.0, top);
        let k = (x as usize).min(BINS - 2);
        (k, x - k as f32)
    }
}

fn mean_luminance(c: &ClusterStatistics) -> f32 {
    luminance(c.irradiance) / c.n_samples() as f32
}

/// What stays the same for every piece of the image.
pub(super) struct Context<'a> {
    pub layers: &'a [Layer<'a>],
    pub scales: &'a [BinScale],
    pub size: (usize, usize),
    pub half: usize,
    pub mu: f32,
    pub geometry: &'a Geometry<'a>,
    pub sample_count: &'a [u32],
    pub f_s_pixel: &'a [f32],
    pub patch_radius: usize,
    /// Every pixel's patch (`Geometry::patch_exclusions`), with `patch_radius` > 0.
    pub patch_exclusions: &'a [u32],
    pub instructions: Instructions,
}

/// Vectors of four bins in a histogram row.
const VECTORS: usize = BINS / 4;
const _: () = assert!(BINS.is_multiple_of(8) && BINS <= 32);
/// A pixel's histogram, in vectors.
const HISTOGRAM: usize = ROWS * VECTORS;

/// One layer's histograms over a piece's region, pixel after pixel.
#[derive(Default)]
struct Histograms {
    values: Vec<f32x4>,
    /// The bins that hold samples, in each pixel and in its patch (its own with r = 0).
    occupied: Vec<u32>,
    patch_occupied: Vec<u32>,
}

impl Histograms {
    fn of(&self, c: usize) -> &[f32x4] {
        &self.values[c * HISTOGRAM..(c + 1) * HISTOGRAM]
    }
}

/// Working memory, reused from piece to piece.
#[derive(Default)]
pub(super) struct Scratch {
    histograms: Histograms,
    /// The piece's targets' window geometry exponents −ln W_g·W_n (+∞ for nothing to
    /// weigh), target after target.
    geometry: Vec<f32>,
    /// A target's exponents of ω, then ω.
    omega: Vec<f32>,
    /// The window pixels with a weight, and their ω.
    weighed: Vec<(usize, f32)>,
    /// A target's window pixels' places in the region.
    cells: Vec<usize>,
}

/// The filtered layers, summed, of the pixels in rows `y0..y1` and columns `x0..x1`,
/// row after row.
pub(super) fn filter_piece(
    context: &Context,
    piece: ((usize, usize), (usize, usize)),
    s: &mut Scratch,
) -> Vec<[f32; 3]> {
    #[cfg(target_arch = "x86_64")]
    if context.instructions.x86_64_v3() {
        #[target_feature(enable = "avx2,fma,bmi1,bmi2")]
        fn x86_64_v3(
            context: &Context,
            piece: ((usize, usize), (usize, usize)),
            s: &mut Scratch,
        ) -> Vec<[f32; 3]> {
            filter_piece_with::<super::lanes::F8>(context, piece, s)
        }
        // SAFETY: the CPU has every feature `x86_64_v3` is compiled for.
        #[allow(unsafe_code)]
        return unsafe { x86_64_v3(context, piece, s) };
    }
    filter_piece_with::<super::lanes::F4x2>(context, piece, s)
}

/// Where a piece's region lies: its columns and rows, and the index of an image pixel in
/// it.
#[derive(Clone, Copy)]
struct Region {
    columns: (usize, usize),
    rows: (usize, usize),
}

impl Region {
    fn at(&self, x: usize, y: usize) -> usize {
        (y - self.rows.0) * (self.columns.1 - self.columns.0) + x - self.columns.0
    }
}

/// [`filter_piece`]'s body, compiled once for each instruction set, on eight lanes `L`
/// (AVX's where the CPU has it): the same image to the bit.
#[inline(always)]
fn filter_piece_with<L: Lanes>(
    context: &Context,
    ((y0, y1), (x0, x1)): ((usize, usize), (usize, usize)),
    s: &mut Scratch,
) -> Vec<[f32; 3]> {
    let (w, ht) = context.size;
    let (half, r) = (context.half, context.patch_radius);
    // The region: the piece's windows, and their patches r pixels further.
    let reach = half + r;
    let region = Region {
        columns: (x0.saturating_sub(reach), (x1 + reach).min(w)),
        rows: (y0.saturating_sub(reach), (y1 + reach).min(ht)),
    };
    // Every target's window geometry, once for all layers.
    let side = 2 * half + 1;
    let targets = (y1 - y0) * (x1 - x0);
    s.geometry.clear();
    for y in y0..y1 {
        for x in x0..x1 {
            window_geometry(context.geometry, (x, y), (w, ht), half, &mut s.geometry);
        }
    }
    let h = &mut s.histograms;
    let mut out = vec![[0.0f32; 3]; targets];
    for (layer, scale) in context.layers.iter().zip(context.scales) {
        fill_histograms(layer, scale, w, region, h);
        if r > 0 {
            // The window's pixels lie within `half` of a target, their patches within
            // the region.
            let columns = (x0.saturating_sub(half), (x1 + half).min(w));
            let rows = (y0.saturating_sub(half), (y1 + half).min(ht));
            patch_sums(context, columns, rows, region, h);
        }
        for y in y0..y1 {
            for x in x0..x1 {
                let p = y * w + x;
                let t = (y - y0) * (x1 - x0) + x - x0;
                let geometry = &s.geometry[t * side * side..(t + 1) * side * side];
                let scratch = (&mut s.omega, &mut s.weighed, &mut s.cells);
                let v = filter_target::<L>(context, layer, h, region, (x, y), geometry, scratch)
                    .unwrap_or_else(|| layer.path_traced(p, context.sample_count[p]));
                for ch in 0..3 {
                    out[t][ch] += v[ch];
                }
            }
        }
    }
    out
}

/// The histograms of the region's pixels, and the bins each holds samples in.
#[inline(always)]
fn fill_histograms(
    layer: &Layer,
    scale: &BinScale,
    width: usize,
    region: Region,
    h: &mut Histograms,
) {
    let ((rx0, rx1), (ry0, ry1)) = (region.columns, region.rows);
    let pixels = (rx1 - rx0) * (ry1 - ry0);
    h.values.clear();
    h.values.resize(pixels * HISTOGRAM, f32x4::ZERO);
    h.occupied.clear();
    h.occupied.resize(pixels, 0);
    let values: &mut [f32] = bytemuck::cast_slice_mut(&mut h.values);
    let cells = values.chunks_exact_mut(HISTOGRAM * 4).zip(&mut h.occupied);
    let pixels = (ry0..ry1).flat_map(|y| (rx0..rx1).map(move |x| y * width + x));
    for (p, (bins, occupied)) in pixels.zip(cells) {
        let t = layer.texture[p];
        // A black texel or a pixel of outliers only has no samples: nothing to weigh.
        for c in layer.usable(p) {
            let i = c.irradiance;
            let values = [
                c.n_samples() as f32,
                i[0],
                i[1],
                i[2],
                luminance(c.radiance),
                luminance([i[0] * t[0], i[1] * t[1], i[2] * t[2]]),
                luminance(i),
            ];
            let (k, share) = scale.bins(mean_luminance(c));
            for (row, v) in values.into_iter().enumerate() {
                bins[row * BINS + k] += (1.0 - share) * v;
                bins[row * BINS + k + 1] += share * v;
            }
            *occupied |= (1 << k) | (((share > 0.0) as u32) << (k + 1));
        }
    }
    h.patch_occupied.clone_from(&h.occupied);
}

/// The patch rows of the histograms of the pixels in `columns` and `rows`: N and lum Σ Î
/// summed over the patch (`Geometry::patch_exclusions`), and the bins in use there.
#[inline(always)]
fn patch_sums(
    context: &Context,
    (px0, px1): (usize, usize),
    (py0, py1): (usize, usize),
    region: Region,
    h: &mut Histograms,
) {
    let (w, ht) = context.size;
    let r = context.patch_radius as isize;
    let side = 2 * r + 1;
    for y in py0..py1 {
        for x in px0..px1 {
            let left_out = context.patch_exclusions[y * w + x];
            let (mut n, mut lum) = ([f32x4::ZERO; VECTORS], [f32x4::ZERO; VECTORS]);
            let mut occupied = 0u32;
            for ey in -r..=r {
                for ex in -r..=r {
                    let (qx, qy) = (x as isize + ex, y as isize + ey);
                    let bit = (ey + r) * side + ex + r;
                    if qx < 0
                        || qy < 0
                        || qx >= w as isize
                        || qy >= ht as isize
                        || left_out & (1 << bit) != 0
                    {
                        continue;
                    }
                    let q = region.at(qx as usize, qy as usize);
                    occupied |= h.occupied[q];
                    let bins = h.of(q);
                    for v in 0..VECTORS {
                        n[v] += bins[N * VECTORS + v];
                        lum[v] += bins[LUM_I * VECTORS + v];
                    }
                }
            }
            let cell = region.at(x, y);
            h.patch_occupied[cell] = occupied;
            let bins = &mut h.values[cell * HISTOGRAM..(cell + 1) * HISTOGRAM];
            bins[PATCH_N * VECTORS..(PATCH_N + 1) * VECTORS].copy_from_slice(&n);
            bins[PATCH_LUM * VECTORS..(PATCH_LUM + 1) * VECTORS].copy_from_slice(&lum);
        }
    }
}

/// −ln W_g·W_n of every pixel of the window around (x, y), row after row, appended to
/// `out` (+∞ past the image and at p itself, whose own samples enter apart).
#[inline(always)]
fn window_geometry(
    geometry: &Geometry,
    (x, y): (usize, usize),
    (w, ht): (usize, usize),
    half: usize,
    out: &mut Vec<f32>,
) {
    let p = y * w + x;
    let h = half as isize;
    for dy in -h..=h {
        for dx in -h..=h {
            let (cx, cy) = (x as isize + dx, y as isize + dy);
            let inside = cx >= 0 && cy >= 0 && cx < w as isize && cy < ht as isize;
            out.push(if !inside || (dx == 0 && dy == 0) {
                f32::INFINITY
            } else {
                geometry.exponent(p, cy as usize * w + cx as usize, dx as i32, dy as i32)
            });
        }
    }
}

/// p's side of the tests, per bin: its counts, the lum Σ Î of its samples, and its
/// patch's Ñ and V.
struct Own {
    n: [f32x4; VECTORS],
    lum: [f32x4; VECTORS],
    patch_n: [f32x4; VECTORS],
    patch_var: [f32x4; VECTORS],
}

/// Target (x, y)'s filtered value in `layer` from the region's histograms `h`
/// (`geometry`: its window's, [`window_geometry`]; `omega` working memory): `None`
/// where nothing usable remains.
#[inline(always)]
fn filter_target<L: Lanes>(
    context: &Context,
    layer: &Layer,
    h: &Histograms,
    region: Region,
    (x, y): (usize, usize),
    geometry: &[f32],
    (omega, weighed, cells): (&mut Vec<f32>, &mut Vec<(usize, f32)>, &mut Vec<usize>),
) -> Option<[f32; 3]> {
    let (w, ht) = context.size;
    let half = context.half;
    let side = 2 * half + 1;
    let cell = region.at(x, y);
    let pv = h.of(cell);
    let n_p: f32 = pv[N * VECTORS..(N + 1) * VECTORS]
        .iter()
        .map(|v| v.reduce_add())
        .sum();
    let ring = (RING_SAMPLES / n_p.max(1.0)).min(1.0);
    let patches = context.patch_radius > 0;
    // p's patch ring: its patch's count less its own (none with r = 0).
    let ring_n = |v: usize| {
        if patches {
            pv[PATCH_N * VECTORS + v] - pv[N * VECTORS + v]
        } else {
            f32x4::ZERO
        }
    };
    let (ring4, ring2) = (f32x4::splat(ring), f32x4::splat(ring * ring));
    let own = Own {
        n: std::array::from_fn(|v| pv[N * VECTORS + v]),
        lum: std::array::from_fn(|v| pv[LUM_I * VECTORS + v]),
        patch_n: std::array::from_fn(|v| pv[N * VECTORS + v] + ring4 * ring_n(v)),
        patch_var: std::array::from_fn(|v| pv[N * VECTORS + v] + ring2 * ring_n(v)),
    };
    // The vectors of bins either test can have a term in: those in use in the window's
    // pixels or their patches.
    let (wx0, wy0) = (x.saturating_sub(half), y.saturating_sub(half));
    let (wx1, wy1) = ((x + half + 1).min(w), (y + half + 1).min(ht));
    let mut in_use = 0u32;
    for cy in wy0..wy1 {
        for cx in wx0..wx1 {
            let c = region.at(cx, cy);
            in_use |= h.occupied[c] | h.patch_occupied[c];
        }
    }
    if in_use == 0 {
        return None;
    }
    // In whole steps of `L`'s lanes.
    let step = 4 * L::FOURS;
    let v0 = in_use.trailing_zeros() as usize / step * L::FOURS;
    let v1 = ((u32::BITS - in_use.leading_zeros()) as usize).div_ceil(step) * L::FOURS;
    let mean_test = 3.0 / (context.mu * context.mu);
    // p's bins, and the runs of bins between them (its gaps).
    let (p_bins, p_patch_bins) = (h.occupied[cell], h.patch_occupied[cell]);
    let mut gap_runs = [0u32; BINS / 2 + 1];
    let mut n_gaps = 0;
    let all = (1u32 << BINS) - 1;
    let near = (p_bins | p_bins << 1 | p_bins >> 1) & all;
    let mut rest = !near & all;
    while rest != 0 {
        let start = rest.trailing_zeros();
        let run = (rest >> start).trailing_ones();
        let mask = (((1u64 << run) - 1) << start) as u32;
        gap_runs[n_gaps] = mask;
        n_gaps += 1;
        rest &= !mask;
    }
    // Each window pixel's place in the region (0 past the image, where its geometry
    // weight is 0).
    cells.clear();
    for dy in 0..side {
        for dx in 0..side {
            let (cx, cy) = ((x + dx).wrapping_sub(half), (y + dy).wrapping_sub(half));
            cells.push(if cx < w && cy < ht {
                region.at(cx, cy)
            } else {
                0
            });
        }
    }
    // The exponent of ω for every window pixel, then ω.
    omega.clear();
    omega.resize(side * side, f32::INFINITY);
    for ((&g, e), &c) in geometry.iter().zip(omega.iter_mut()).zip(cells.iter()) {
        if !g.is_finite() {
            continue;
        }
        if h.occupied[c] == 0 {
            continue;
        }
        let [pixel, patch] = chi2::<L>(&own, h.of(c), (v0, v1), ring, patches, mean_test);
        // Degrees of freedom as p's bands and gaps count them (`gather::similarities`):
        // each bin p has samples in and either has a term in, and each run of bins
        // between them that c has samples in, as one (a gap's per-bin terms sum to its
        // pooled one there, where p's counts are 0); plus a mean test per bin both
        // have samples in.
        let dof = |terms: u32| {
            let gaps = gap_runs[..n_gaps]
                .iter()
                .filter(|&&run| run & terms != 0)
                .count();
            ((terms & near).count_ones() as usize + gaps) as f32
        };
        let pixel_dof = dof(h.occupied[c]) + (p_bins & h.occupied[c] & !1).count_ones() as f32;
        let patch_dof = dof(p_patch_bins | h.patch_occupied[c]);
        let e_pixel = pixel / (2.0 * (pixel_dof - 1.0).max(1.0));
        let e_patch = patch / (2.0 * (patch_dof - 1.0).max(1.0));
        *e = g + e_pixel.max(e_patch);
    }
    let tiny = f32x4::splat(f32::MIN_POSITIVE);
    for e in omega.chunks_mut(4) {
        let mut lanes = [f32::INFINITY; 4];
        lanes[..e.len()].copy_from_slice(e);
        let weight = exp_neg(f32x4::new(lanes));
        let weight = (weight & weight.simd_ge(tiny)).to_array();
        e.copy_from_slice(&weight[..e.len()]);
    }
    // The window's sums per bin: the pixels with a weight first, then each vector of
    // bins over them, its rows' sums held in registers.
    weighed.clear();
    weighed.extend(
        omega
            .iter()
            .zip(cells.iter())
            .filter(|(w, _)| **w > 0.0)
            .map(|(&w, &c)| (c, w)),
    );
    let mut sums = [f32x4::ZERO; SUMMED * VECTORS];
    for v in (v0..v1).step_by(L::FOURS) {
        let mut rows = [L::default(); SUMMED];
        for &(c, weight) in weighed.iter() {
            let (cv, weight) = (h.of(c), L::splat(weight));
            for (row, sum) in rows.iter_mut().enumerate() {
                *sum = sum.add(weight.mul(L::load(&cv[row * VECTORS + v..])));
            }
        }
        for (row, sum) in rows.into_iter().enumerate() {
            sum.store(&mut sums[row * VECTORS + v..]);
        }
    }
    finish(
        context,
        layer,
        y * w + x,
        bytemuck::cast_slice(pv),
        bytemuck::cast_slice(&sums),
    )
}

/// χ² of the pixels' test and of the patches' test over the vectors of bins `v0..v1`
/// (`Own`; the window pixel's histogram `c`), in steps of `L`'s lanes. Each bin's terms
/// are summed in its own lane, and the lanes at the end.
#[inline(always)]
fn chi2<L: Lanes>(
    own: &Own,
    c: &[f32x4],
    (v0, v1): (usize, usize),
    ring: f32,
    patches: bool,
    mean_test: f32,
) -> [f32; 2] {
    let (zero, one) = (L::splat(0.0), L::splat(1.0));
    let (ring, ring2) = (L::splat(ring), L::splat(ring * ring));
    let (mean_test, slack) = (L::splat(mean_test), L::splat(MEAN_TEST_SLACK));
    let tolerance = L::splat(MEAN_TOLERANCE);
    let (mut pixel, mut patch) = (zero, zero);
    for v in (v0..v1).step_by(L::FOURS) {
        let (a, b) = (L::load(&own.n[v..]), L::load(&c[N * VECTORS + v..]));
        let sum = a.add(b);
        let counted = sum.gt(zero);
        let d = a.sub(b);
        pixel = pixel.add(d.mul(d).div(counted.select(sum, one)).and(counted));
        // The mean test where both have samples: (|m_a − m_b| − τ m_a)² / (v_a (1/a +
        // 1/b)) with v_a = (µ m_a)² / 3 and τ = MEAN_TOLERANCE.
        let (la, lb) = (L::load(&own.lum[v..]), L::load(&c[LUM_I * VECTORS + v..]));
        let shared = a.gt(zero).and(b.gt(zero)).and(la.gt(zero));
        // (|m_a − m_b| − τ m_a) · a b = |L_a b − L_b a| − τ L_a b, at least 0.
        let e = la.mul(b).sub(lb.mul(a));
        let e = e.max(zero.sub(e)).sub(tolerance.mul(la).mul(b)).max(zero);
        let t2 = mean_test
            .mul(a)
            .mul(e)
            .mul(e)
            .div(shared.select(b.mul(la).mul(la).mul(sum), one));
        pixel = pixel.add(t2.sub(slack).max(zero).and(shared));
        if patches {
            let ring_b = L::load(&c[PATCH_N * VECTORS + v..]).sub(b);
            let var = L::load(&own.patch_var[v..]).add(b).add(ring2.mul(ring_b));
            let in_patch = var.gt(zero);
            let d = L::load(&own.patch_n[v..]).sub(b.add(ring.mul(ring_b)));
            patch = patch.add(d.mul(d).div(in_patch.select(var, one)).and(in_patch));
        }
    }
    [pixel.sum(), patch.sum()]
}

/// L_p from p's own clusters and the window's sums per bin (module doc).
#[inline(always)]
fn finish(
    context: &Context,
    layer: &Layer,
    p: usize,
    own: &[f32],
    sums: &[f32],
) -> Option<[f32; 3]> {
    let t_p = layer.texture[p];
    let pooled = layer.pooled_texture[p];
    let (mut own_r, mut own_i, mut n_p) = ([0.0f32; 3], [0.0f32; 3], 0.0f32);
    for c in layer.usable(p) {
        for ch in 0..3 {
            own_r[ch] += c.radiance[ch];
            own_i[ch] += c.irradiance[ch];
        }
        n_p += c.n_samples() as f32;
    }
    let lit = |i: [f32; 3]| luminance([i[0] * t_p[0], i[1] * t_p[1], i[2] * t_p[2]]);
    let f_s_all = f_s_of(luminance(own_r), lit(own_i));
    let cap = if f_s_all > 0.0 {
        f_s_all
    } else if context.f_s_pixel[p] > 0.0 {
        context.f_s_pixel[p]
    } else {
        f32::INFINITY
    };
    let mut num = own_r.map(f64::from);
    let mut den = n_p as f64;
    for k in 0..BINS {
        let n = sums[N * BINS + k];
        if n <= 0.0 {
            continue;
        }
        den += n as f64;
        let mut irradiance = [0, 1, 2].map(|ch| sums[(IRRADIANCE + ch) * BINS + k]);
        let f_s = if own[N * BINS + k] > 0.0 {
            // p's own colour of the bin, shrunk toward the window's.
            let own_i = [0, 1, 2].map(|ch| own[(IRRADIANCE + ch) * BINS + k]);
            let colour = [0, 1, 2].map(|ch| own_i[ch] + COLOUR_PRIOR * irradiance[ch] / n);
            let (l_colour, l) = (luminance(colour), luminance(irradiance));
            if l_colour > 0.0 {
                irradiance = colour.map(|c| l * c / l_colour);
            }
            f_s_of(own[LUM_R * BINS + k], own[LUM_LIT * BINS + k])
        } else {
            let lit = sums[LUM_LIT * BINS + k];
            let window = if lit > BLACK {
                sums[LUM_R * BINS + k] / lit
            } else {
                0.0
            };
            window.min(cap)
        };
        for ch in 0..3 {
            num[ch] += (irradiance[ch] * f_s * pooled[ch]) as f64; // Eqn. 13
        }
    }
    if den < f32::MIN_POSITIVE as f64 {
        return None;
    }
    Some(num.map(|v| (v / den) as f32))
}
