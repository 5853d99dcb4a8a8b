//! The binned mixing (`Mixing::Binned`; docs/filter.md, "The binned mixing"): the
//! consistent mixing's estimator with fixed luminance bins in place of p's bands.
//!
//! The consistent mixing sorts every window cluster into p's own bands and gaps, so that
//! its work per target grows with the window's clusters and p's bands. Here every
//! pixel layer's clusters are put once into [`BINS`] bins of the per-sample luminance of
//! their Î, [`BINS_PER_OCTAVE`] to an octave below the top of the layer's light
//! ([`BinScale`]; bin 0 holds black samples). A cluster's samples are spread over part
//! of its range of luminance ([`SPREAD`]), each point shared between the two bin
//! centres about it (linearly in log luminance), so that a sample's bin moves smoothly
//! with its luminance and neighbours that clustered the same light differently still
//! have alike histograms. Per pixel and bin the histogram holds N, Σ Î, lum Σ R̂, lum Σ Î·T and
//! lum Σ Î, and per patch of (2r + 1)² pixels N, all made once per piece of the image.
//! A target then reads only its window's histograms:
//!
//! - ω_c = W_g·W_n · exp(−max(χ²_pix / 2ν_pix, χ²_patch / 2ν_patch)), the two tests of
//!   `patches` on the bins: χ² = Σ_k (N_p − N_c)² / (N_p + N_c) plus, in each bin both
//!   have samples in, the mean test max(0, t² − slack), t the difference of the two
//!   mean luminances less [`MEAN_TOLERANCE`] of p's (more in a bin that carries little
//!   of p's light: [`MEAN_TOLERANCE_OF_LIGHT`]), over its standard error ((µ · mean)²
//!   / 3 per sample); the patches' counts Ñ = N + w·N_ring with w = [`RING_SAMPLES`] /
//!   N_p (at most 1). Degrees of freedom as p's bands and gaps would count them (in
//!   `filter_group`), ν_patch that count less 1 (at least 1) and ν_pix that count plus
//!   [`PIXEL_DOF_EXTRA`]. In the layer of direct light the exponent also takes half of
//!   what the largest one bin's term of χ²_pix exceeds [`ONE_BIN_TOLERANCE`] by.
//! - Per bin the window's sums S = Σ_c ω_c · (N, Σ Î, lum Σ R̂, lum Σ Î·T).
//! - L_p = (Σ R̂_p + T̃_p · Σ_k f_k · S_Î,k) / (N_p + Σ_k S_N,k) (Eqn. 13 summed over
//!   bins, as the consistent mixing sums its slots), f_k p's own f̂_s in bin k where p
//!   has samples there (with the bin's colour from p's own Î, shrunk toward its ring's,
//!   the eight pixels about it, by [`OWN_COLOUR_PRIOR`] samples, and the ring's toward
//!   the window's by [`RING_COLOUR_PRIOR`]), else the window's f̂_s of the bin,
//!   lum S_R̂ / lum S_Î·T, at most p's f̂_s over all its samples (the bound of a gap's
//!   f̂_s).
//!
//! A target's work is its window's pixels times the bins in use there, whatever the
//! clusters per pixel: it does not grow with the sample count. Eight neighbouring
//! targets of a row run together, one to a lane (`filter_group`): the histograms are
//! laid out so that their eight pixels, and the eight window pixels at one offset from
//! them, are each one load, and every lane is the same arithmetic in the same order
//! on either instruction set.

use piaf_format::{ClusterStatistics, luminance};
use rayon::prelude::*;

use super::gather::MEAN_TEST_SLACK;
use super::lanes::LaneBits;
use super::layer::{BLACK, Layer, f_s_of};
use super::patches::RING_SAMPLES;
use crate::geometry::{EXP_POLYNOMIAL, Geometry, LN_2_HIGH, LN_2_LOW};
use crate::simd::Instructions;

/// Luminance bins per pixel layer: bin 0 for black samples, then [`BINS_PER_OCTAVE`] to
/// an octave down from the top of the layer's light ([`BinScale`]; docs/filter.md, "The
/// binned mixing": 1 to an octave measured better than 1.5, 2 or 3).
pub(super) const BINS: usize = 16;
pub(super) const BINS_PER_OCTAVE: f32 = 1.0;

/// The rows of a pixel's histogram, each [`BINS`] long: N, Σ Î (three), lum Σ R̂,
/// lum Σ Î·T (T the pixel's texel), which a window sums; lum Σ Î and the N of the patch
/// ring (the patch less the pixel), which the tests compare.
const N: usize = 0;
const IRRADIANCE: usize = 1;
const LUM_R: usize = 4;
const LUM_LIT: usize = 5;
/// The rows a window adds up.
const SUMMED: usize = 6;
/// The rows the ring about p adds up (N and Σ Î).
const RING_ROWS: usize = 4;
const LUM_I: usize = 6;
const RING_N: usize = 7;
const ROWS: usize = 8;

/// The difference of two means in a bin the mean test forgives, as a share of p's: a
/// bin an octave wide holds light that varies across the window, which a test of the
/// means alone rejects more sharply as the sample count grows (`water` 256², 256 spp,
/// relMSE with 0, 0.25, 0.5 and 1: 0.0208, 0.0174, 0.0163, 0.0153; `spheres` 4 spp
/// 0.0273, 0.0273, 0.0273, 0.0277; without any mean test `spheres` had 1.3 to 2.4 times
/// the error at every count). Beyond it the test grows with the count as before.
const MEAN_TOLERANCE: f32 = 0.5;

/// The share of p's own light in a layer by which the mean test also forgives a bin's
/// difference: in bin k the tolerance is τ + η · lum Σ R̂_p / lum Σ R̂_p,k, so that a
/// difference in a bin that carries little of p's light, which changes p's estimate by
/// at most η of it, does not reject the neighbour's every bin. On `water` at 128 spp a
/// pixel of caustic light kept its 3 samples at 100 × its light because its 2 samples
/// at 1/10 000 of it, in the bottom bin (which holds everything below it), were 10 ×
/// dimmer than its neighbours' there: the mean test gave them a χ² of about 1 000
/// (docs/filter.md, "The binned mixing": η = 0.01 and 0.03 measured).
const MEAN_TOLERANCE_OF_LIGHT: f32 = 0.01;

/// What the pixels' test adds to its count of degrees of freedom ν, where the patches'
/// test takes ν − 1 (at least 1): the exponent is χ² / 2(ν + 2). With few samples
/// a pixel's samples are one to a cluster, each shared between two bins, and ν − 1
/// rejected neighbours that had the same light: relMSE against the default's on the
/// seed-1 256² captures with ν − 1, ν + 1, ν + 2, ν + 4: `cornell` 2 spp 1.10, 0.96,
/// 0.94, 0.94; `bars` 2 spp 1.01, 0.81, 0.77, 0.75; `spheres` 16 spp 1.07, 1.04, 1.02,
/// 1.00; `bars` 256 spp 1.01 at each (docs/filter.md, "The binned mixing").
const PIXEL_DOF_EXTRA: f32 = 2.0;

/// In the layer of direct light, a single bin's term of the pixels' test beyond this
/// adds half its excess to the exponent: a 2σ difference in one bin's counts (or means)
/// is evidence of another light however many bins agree, which the sum over bins, taken
/// over 2(ν + 2), dilutes. Along `bars`' hard shadows a neighbour with 45 samples of a
/// light in a bin where p has 10 kept a weight of 0.02–0.05, and a window holds a
/// hundred such (docs/filter.md, "One bin's difference in the direct light"). Only
/// there: the same test in the layer of one bounce gave `cornell` 256 spp 1.014 × its
/// relMSE, in the layer of longer paths 1.069 ×.
const ONE_BIN_TOLERANCE: f32 = 4.0;

/// The colour of p's samples in a bin where it has some: their own Î, shrunk toward
/// the ring's colour (below) by a prior worth this many samples. Luminance bins do not
/// tell lights of different colours apart where their luminances meet (`bars`: three
/// coloured lights and their shadows), so neighbours whose counts match p's can hold
/// another light's colour; p's own colour is consistent but noisy (a pixel's samples
/// pick one light each, and a cluster that holds two lights' samples gives each of its
/// bins their mixture).
const OWN_COLOUR_PRIOR: f32 = 512.0;

/// The ring's colour of a bin: the ω-weighed Î of the eight pixels about p, shrunk toward
/// the whole window's by a prior worth this many samples. The window's colour, taken
/// alone (with p's own by 128 samples, as the consistent mixing does per band), mixed
/// the colour of the other side of a coloured shadow into every pixel within half a
/// window of it; the ring's reaches one pixel. Measured on the seed-1 256² captures
/// (docs/filter.md, "The colour of a bin from its ring"): `bars` relMSE 0.945 × at 64
/// spp and 0.884 × at 256 spp, every other capture within 0.7 %.
const RING_COLOUR_PRIOR: f32 = 128.0;

/// The share of a layer's samples (those of lit clusters) that may lie above its top
/// bin's luminance, in it.
const TOP_SHARE: f64 = 0.001;

/// Where the bins of every layer of a capture lie, for the binned mixing
/// ([`crate::Mixing::Binned`]): from the capture as it is, every cluster with samples
/// of a pixel whose texel is not black, outliers too, so that a band of the image's
/// rows, given the whole capture's (`crate::filter_with_bin_scales`), places them as
/// the whole image does, whatever noise removal flags.
#[derive(Debug, Clone, PartialEq)]
pub struct BinScales(pub(super) Vec<BinScale>);

impl BinScales {
    /// The scales of every layer of `capture`: a pass over its clusters.
    pub fn of(capture: &piaf_format::Capture) -> Self {
        Self(
            (0..capture.header().n_layers())
                .map(|l| BinScale::of(capture, l))
                .collect(),
        )
    }

    /// Per layer, log2 of the luminance of the centre of its bottom lit bin: what
    /// [`BinScales::from_log2_bottoms`] takes back, so that a farm's driver can work
    /// them out once and give them to every band's task.
    pub fn log2_bottoms(&self) -> Vec<f32> {
        self.0.iter().map(|s| s.lowest).collect()
    }

    /// The scales of [`BinScales::log2_bottoms`]; `None` if one is not finite.
    pub fn from_log2_bottoms(bottoms: &[f32]) -> Option<Self> {
        bottoms
            .iter()
            .all(|b| b.is_finite())
            .then(|| Self(bottoms.iter().map(|&lowest| BinScale { lowest }).collect()))
    }
}

/// Where a layer's bins lie: bin position x = (log2 m − `lowest`) · BINS_PER_OCTAVE + 1
/// for a per-sample mean luminance m > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct BinScale {
    lowest: f32,
}

impl BinScale {
    /// The scale of `layer` of `capture`: the top bin an octave above the luminance that
    /// all but [`TOP_SHARE`] of its samples lie below, so that a few fireflies do not
    /// squeeze the rest of the light into the bottom bins (with the brightest cluster
    /// at the top, `water` at 256 spp filtered with twice the error it has at 64 spp).
    fn of(capture: &piaf_format::Capture, layer: usize) -> Self {
        // Samples per quarter octave of log2 m, over a range no luminance leaves.
        const QUARTERS: usize = 4 * 2 * 128;
        let (clusters, texture) = (
            capture.layer_clusters(layer),
            capture.texture_of_layer(layer),
        );
        let h = capture.header();
        let pixels = h.width as usize * h.height as usize;
        let histogram = (0..pixels)
            .into_par_iter()
            .fold(
                || vec![0u64; QUARTERS],
                |mut h, p| {
                    let lit = luminance(texture[p]) > BLACK;
                    for c in clusters.of(p).iter().filter(|c| lit && c.n_samples() > 0) {
                        let m = mean_luminance(c);
                        if m > 0.0 && m.is_finite() {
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

    /// The shares of cluster `c`'s samples in each bin (they sum to 1): bin 0 for black
    /// samples; otherwise spread evenly in log luminance over [`SPREAD`] of the range
    /// of its samples' luminance about their mean (their min and max, in log
    /// luminance), each point shared between the two bins about it, linearly in log
    /// luminance (the top bin alone above it).
    fn shares(&self, c: &ClusterStatistics) -> [f32; BINS] {
        let mut shares = [0.0f32; BINS];
        let m = mean_luminance(c);
        if m.is_nan() || m <= 0.0 {
            shares[0] = 1.0;
            return shares;
        }
        let mean = m.log2();
        // A cluster's min is 0 where it holds a black sample: its range then starts at
        // its mean.
        let below = if c.min > 0.0 {
            c.min.log2().min(mean)
        } else {
            mean
        };
        let above = if c.max > 0.0 {
            c.max.log2().max(mean)
        } else {
            mean
        };
        let (l0, l1) = (
            mean + SPREAD * (below - mean),
            mean + SPREAD * (above - mean),
        );
        // Points a quarter of a bin apart at most, in the middles of equal parts.
        let points = ((l1 - l0) * BINS_PER_OCTAVE * 4.0).ceil().max(1.0) as usize;
        let each = 1.0 / points as f32;
        let top = (BINS - 1) as f32;
        for i in 0..points {
            let l = l0 + (i as f32 + 0.5) * each * (l1 - l0);
            let x = ((l - self.lowest) * BINS_PER_OCTAVE + 1.0).clamp(1.0, top);
            let k = (x as usize).min(BINS - 2);
            let share = x - k as f32;
            shares[k] += (1.0 - share) * each;
            shares[k + 1] += share * each;
        }
        shares
    }
}

/// The share of a cluster's range of luminance, in log luminance about its mean, that
/// its samples are spread over in the bins (`BinScale::shares`). With all of them at
/// the mean, a large cluster is one point, and two neighbours whose samples have the
/// same light but fell into clusters differently have histograms that differ by more
/// the more samples they hold: on `water` at 256 spp its weights fell to nothing and
/// left caustic samples unfiltered (docs/filter.md, "The binned mixing": 0, 0.25, 0.5,
/// 0.65, 0.8, 1 measured).
const SPREAD: f32 = 0.65;

fn mean_luminance(c: &ClusterStatistics) -> f32 {
    luminance(c.irradiance) / c.n_samples() as f32
}

/// What stays the same for every piece of the image.
pub(super) struct Context<'a> {
    pub layers: &'a [Layer<'a>],
    /// One per layer of `layers`, in order.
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

/// What a group's window geometry is made from: the first hits, the image's size and
/// the window's half width.
#[derive(Clone, Copy)]
struct Window<'a> {
    geometry: &'a Geometry<'a>,
    size: (usize, usize),
    half: usize,
}

impl Context<'_> {
    fn window(&self) -> Window<'_> {
        Window {
            geometry: self.geometry,
            size: self.size,
            half: self.half,
        }
    }
}

/// Targets filtered together, one to a lane: eight neighbours in a row of the piece.
const GROUP: usize = 8;
/// The bins' bits.
const ALL_BINS: u32 = (1 << BINS) - 1;
const _: () = assert!(BINS <= 16);

/// One layer's histograms over a piece's region: the piece's windows, their patches,
/// and the columns of its last group of targets. Per row of the region, per histogram
/// row and bin, a run of the region's columns, so that the eight targets of a group and
/// the eight window pixels at one offset from them are each one load. Cells outside the
/// image hold nothing.
#[derive(Default)]
struct Grid {
    /// The image column and row of the region's first cell (before the image near its
    /// edges).
    origin: (isize, isize),
    /// Cells in a row of the region.
    stride: usize,
    /// Value (row r of the histogram, bin k) of cell (gx, gy):
    /// `values[gy * plane + (r * BINS + k) * stride + gx]`.
    values: Vec<f32>,
    /// The bins that hold samples, in each cell's pixel and in its patch (its own with
    /// r = 0): `occupied[gy * stride + gx]`.
    occupied: Vec<u32>,
    patch_occupied: Vec<u32>,
}

impl Grid {
    fn plane(&self) -> usize {
        ROWS * BINS * self.stride
    }

    /// Pixel (x, y)'s index in `occupied`, and in `values` of its row 0, bin 0.
    fn cell(&self, x: usize, y: usize) -> (usize, usize) {
        let gx = (x as isize - self.origin.0) as usize;
        let gy = (y as isize - self.origin.1) as usize;
        (gy * self.stride + gx, gy * self.plane() + gx)
    }

    /// The index in `values` of row `row`, bin `k` of the cell whose row 0, bin 0 is at
    /// `base`.
    fn value(&self, base: usize, row: usize, k: usize) -> usize {
        base + (row * BINS + k) * self.stride
    }
}

/// Working memory, reused from piece to piece.
#[derive(Default)]
pub(super) struct Scratch {
    grid: Grid,
    /// The piece's groups' window geometry exponents −ln W_g·W_n (+∞ for nothing to
    /// weigh): per group, per window offset, one per lane.
    geometry: Vec<f32>,
    /// A group's ω per window offset, one per lane.
    omega: Vec<f32>,
    /// A group's sums per bin over the ring of eight pixels about each target, one per
    /// lane: only the bins the group uses are written, and only those read.
    ring: Vec<[f32; GROUP]>,
    /// The window offsets where some lane has a weight, and where the window pixel's
    /// values lie from lane 0's first (in `Grid::values`).
    weighed: Vec<(usize, usize)>,
    /// Per column of a group's windows, the bins in use in its pixels or their patches.
    columns: Vec<u32>,
    /// The patch sums of a row of pixels, which of their patch pixels count, and the
    /// bins in use in their patches.
    patch_row: Vec<f32>,
    patch_mask: Vec<f32>,
    patch_bins: Vec<u32>,
}

/// The scratch buffers of `filter_group`: ω, the ring's sums, the weighed offsets and
/// the bins in use per window column.
type GroupScratch<'a> = (
    &'a mut Vec<f32>,
    &'a mut Vec<[f32; GROUP]>,
    &'a mut Vec<(usize, usize)>,
    &'a mut Vec<u32>,
);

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

/// [`filter_piece`]'s body, compiled once for each instruction set, on eight lanes `L`
/// (AVX's where the CPU has it): every lane is the same arithmetic, so the same image
/// to the bit.
#[inline(always)]
fn filter_piece_with<L: LaneBits>(
    context: &Context,
    ((y0, y1), (x0, x1)): ((usize, usize), (usize, usize)),
    s: &mut Scratch,
) -> Vec<[f32; 3]> {
    let (w, ht) = context.size;
    let half = context.half;
    let side = 2 * half + 1;
    let window = side * side;
    let groups = (x1 - x0).div_ceil(GROUP);
    // Every group's window geometry, once for all layers.
    s.geometry.clear();
    s.geometry
        .resize((y1 - y0) * groups * window * GROUP, f32::INFINITY);
    for y in y0..y1 {
        for group in 0..groups {
            let at = ((y - y0) * groups + group) * window * GROUP;
            let out = &mut s.geometry[at..at + window * GROUP];
            let xg = x0 + group * GROUP;
            group_geometry::<L>(context.window(), (xg, y), x1, out);
        }
    }
    let mut out = vec![[0.0f32; 3]; (y1 - y0) * (x1 - x0)];
    for (layer, scale) in context.layers.iter().zip(context.scales) {
        fill_grid(context, layer, scale, ((y0, y1), (x0, x1)), &mut s.grid);
        if context.patch_radius > 0 {
            // The window's pixels lie within `half` of a target, their patches within
            // the region.
            let columns = (x0.saturating_sub(half), (x1 + half).min(w));
            let rows = (y0.saturating_sub(half), (y1 + half).min(ht));
            patch_sums(context, columns, rows, s);
        }
        for y in y0..y1 {
            for group in 0..groups {
                let xg = x0 + group * GROUP;
                let at = ((y - y0) * groups + group) * window * GROUP;
                let geometry = &s.geometry[at..at + window * GROUP];
                let scratch = (&mut s.omega, &mut s.ring, &mut s.weighed, &mut s.columns);
                let at_group = (xg, y);
                let values = if layer.direct {
                    filter_group::<L, true>(
                        context, layer, &s.grid, at_group, x1, geometry, scratch,
                    )
                } else {
                    filter_group::<L, false>(
                        context, layer, &s.grid, at_group, x1, geometry, scratch,
                    )
                };
                for (lane, v) in values.iter().enumerate().take(x1 - xg) {
                    let t = (y - y0) * (x1 - x0) + xg + lane - x0;
                    for ch in 0..3 {
                        out[t][ch] += v[ch];
                    }
                }
            }
        }
    }
    out
}

/// The histograms of the region of the piece's pixels in rows `y0..y1` and columns
/// `x0..x1`, and the bins each pixel holds samples in.
#[inline(always)]
fn fill_grid(
    context: &Context,
    layer: &Layer,
    scale: &BinScale,
    ((y0, y1), (x0, x1)): ((usize, usize), (usize, usize)),
    g: &mut Grid,
) {
    let (w, ht) = context.size;
    let reach = context.half + context.patch_radius;
    g.origin = (x0 as isize - reach as isize, y0 as isize - reach as isize);
    // The last group's lanes past x1 read window pixels too (and are not kept).
    g.stride = (x1 - x0).next_multiple_of(GROUP) + 2 * reach;
    let rows = y1 - y0 + 2 * reach;
    g.values.clear();
    g.values.resize(rows * g.plane(), 0.0);
    g.occupied.clear();
    g.occupied.resize(rows * g.stride, 0);
    for y in y0.saturating_sub(reach)..(y1 + reach).min(ht) {
        for x in x0.saturating_sub(reach)..(x1 + reach).min(w) {
            let p = y * w + x;
            let (cell, base) = g.cell(x, y);
            let t = layer.texture[p];
            let mut occupied = 0u32;
            // A black texel or a pixel of outliers only has no samples: nothing to weigh.
            for (c, kept) in layer.usable_with_shares(p) {
                let i = c.irradiance;
                let values = [
                    c.n_samples() as f32,
                    i[0],
                    i[1],
                    i[2],
                    luminance(c.radiance),
                    luminance([i[0] * t[0], i[1] * t[1], i[2] * t[2]]),
                    luminance(i),
                ]
                .map(|v| kept * v);
                let shares = scale.shares(c);
                for (k, &share) in shares.iter().enumerate() {
                    if share > 0.0 {
                        for (row, v) in values.into_iter().enumerate() {
                            let at = g.value(base, row, k);
                            g.values[at] += share * v;
                        }
                        occupied |= 1 << k;
                    }
                }
            }
            g.occupied[cell] = occupied;
        }
    }
    g.patch_occupied.clone_from(&g.occupied);
}

/// The ring row of the histograms of the pixels in `columns` and `rows`: N summed over
/// the patch (`Geometry::patch_exclusions`) less the pixel's own, and the bins in use
/// in the patch.
#[inline(always)]
fn patch_sums(
    context: &Context,
    (px0, px1): (usize, usize),
    (py0, py1): (usize, usize),
    s: &mut Scratch,
) {
    let (w, ht) = context.size;
    let r = context.patch_radius as isize;
    let side = 2 * r + 1;
    let g = &mut s.grid;
    let (plane, stride) = (g.plane() as isize, g.stride as isize);
    let n = px1 - px0;
    for y in py0..py1 {
        let (cell, base) = g.cell(px0, y);
        let sums = &mut s.patch_row;
        sums.clear();
        sums.resize(BINS * n, 0.0);
        let occupied = &mut s.patch_bins;
        occupied.clear();
        occupied.resize(n, 0);
        // The patch's pixels in the patch test's order, for the row's pixels at once.
        for ey in -r..=r {
            for ex in -r..=r {
                let bit = (ey + r) * side + ex + r;
                let mask = &mut s.patch_mask;
                mask.clear();
                mask.extend((px0..px1).map(|x| {
                    let (qx, qy) = (x as isize + ex, y as isize + ey);
                    let out = qx < 0
                        || qy < 0
                        || qx >= w as isize
                        || qy >= ht as isize
                        || context.patch_exclusions[y * w + x] & (1 << bit) != 0;
                    if out { 0.0 } else { 1.0 }
                }));
                let from = (base as isize + ey * plane + ex) as usize;
                for k in 0..BINS {
                    let source = &g.values[g.value(from, N, k)..][..n];
                    let sum = &mut sums[k * n..][..n];
                    // 0 or 1 times a finite value: the sum is as if skipped.
                    for ((sum, v), m) in sum.iter_mut().zip(source).zip(mask.iter()) {
                        *sum += m * v;
                    }
                }
                let from = (cell as isize + ey * stride + ex) as usize;
                for (j, m) in mask.iter().enumerate() {
                    if *m > 0.0 {
                        occupied[j] |= g.occupied[from + j];
                    }
                }
            }
        }
        g.patch_occupied[cell..cell + n].copy_from_slice(occupied);
        // The ring: the patch less the pixel itself, which the tests take apart.
        for k in 0..BINS {
            let (own, at) = (g.value(base, N, k), g.value(base, RING_N, k));
            for j in 0..n {
                g.values[at + j] = sums[k * n + j] - g.values[own + j];
            }
        }
    }
}

/// −ln W_g·W_n between targets (xg, y) … (xg + 7, y) and their window pixels, per
/// window offset (row after row) one per lane, into `out` (`Geometry::exponent`); +∞
/// past the image, at the target itself (whose own samples enter apart) and in lanes
/// past `x1`. Where every lane's window columns lie in the image, on eight lanes at
/// once: the same operations as `Geometry::exponent` in the same order, so the same
/// values to the bit (one pair at a time it took four divisions a pair, 7 % of the
/// filter's time).
#[inline(always)]
fn group_geometry<L: LaneBits>(
    window: Window,
    (xg, y): (usize, usize),
    x1: usize,
    out: &mut [f32],
) {
    let Window {
        geometry,
        size: (w, ht),
        half,
    } = window;
    if xg < half || xg + GROUP + half > w || xg + GROUP > x1 {
        return group_geometry_scalar(window, (xg, y), x1, out);
    }
    let g = &geometry.params;
    let at = y * w + xg;
    let d_p = L::load_at(&geometry.depth[at..]);
    let n_p = normals::<L>(&geometry.normal[at..]);
    let zero = L::splat(0.0);
    let infinity = L::splat(f32::INFINITY);
    let p_hit = d_p.gt(zero);
    let spatial_scale = 2.0 * g.spatial_sigma_px * g.spatial_sigma_px;
    let depth_scale = L::splat(2.0 * g.depth_sigma * g.depth_sigma);
    let normal_scale = L::splat(2.0 * g.normal_sigma * g.normal_sigma);
    let side = 2 * half + 1;
    for (row, dy) in (-(half as isize)..=half as isize).enumerate() {
        let out = &mut out[row * side * GROUP..][..side * GROUP];
        let cy = y as isize + dy;
        if cy < 0 || cy >= ht as isize {
            out.fill(f32::INFINITY);
            continue;
        }
        for (column, dx) in (-(half as isize)..=half as isize).enumerate() {
            let out = &mut out[column * GROUP..][..GROUP];
            if (dx, dy) == (0, 0) {
                out.fill(f32::INFINITY);
                continue;
            }
            let c = ((cy as usize * w + xg) as isize + dx) as usize;
            let d_c = L::load_at(&geometry.depth[c..]);
            let n_c = normals::<L>(&geometry.normal[c..]);
            let spatial = L::splat((dx * dx + dy * dy) as f32 / spatial_scale);
            let rel = d_p.sub(d_c).div(p_hit.select(d_p, L::splat(1.0)));
            let depth = p_hit.select(rel.mul(rel).div(depth_scale), zero);
            let (d0, d1, d2) = (n_p[0].sub(n_c[0]), n_p[1].sub(n_c[1]), n_p[2].sub(n_c[2]));
            let dn2 = d0.mul(d0).add(d1.mul(d1)).add(d2.mul(d2));
            let e = spatial.add(depth).add(dn2.div(normal_scale));
            // Depth 0 means no sample hit anything: such pixels only match each other.
            let c_hit = d_c.gt(zero);
            let same = p_hit.xor(c_hit).xor(L::splat_bits(!0));
            same.select(e, infinity).store_at(out);
        }
    }
}

/// The first eight normals of `n`, one channel to a vector.
#[inline(always)]
fn normals<L: LaneBits>(n: &[[f32; 3]]) -> [L; 3] {
    // (No closures over lanes: a closure is not compiled for the instruction set of the
    // function it is in.)
    let mut planes = [[0.0f32; GROUP]; 3];
    for (t, n) in n[..GROUP].iter().enumerate() {
        for ch in 0..3 {
            planes[ch][t] = n[ch];
        }
    }
    [
        L::load_at(&planes[0]),
        L::load_at(&planes[1]),
        L::load_at(&planes[2]),
    ]
}

/// [`group_geometry`] one pair at a time, near the image's edges.
fn group_geometry_scalar(window: Window, (xg, y): (usize, usize), x1: usize, out: &mut [f32]) {
    let Window {
        geometry,
        size: (w, ht),
        half,
    } = window;
    let half = half as isize;
    out.fill(f32::INFINITY);
    for t in 0..(x1 - xg).min(GROUP) {
        let (x, p) = (xg + t, y * w + xg + t);
        let mut o = 0;
        for dy in -half..=half {
            for dx in -half..=half {
                let (cx, cy) = (x as isize + dx, y as isize + dy);
                let inside = cx >= 0 && cy >= 0 && cx < w as isize && cy < ht as isize;
                if inside && (dx, dy) != (0, 0) {
                    let c = cy as usize * w + cx as usize;
                    out[o * GROUP + t] = geometry.exponent(p, c, dx as i32, dy as i32);
                }
                o += 1;
            }
        }
    }
}

/// `geometry::exp_neg` on eight lanes: the same operations in the same order, so the
/// same values to the bit (on four lanes at a time, half the instructions).
#[inline(always)]
fn exp_neg<L: LaneBits>(x: L) -> L {
    let in_range = x.le(L::splat(87.0));
    let y = x.xor(L::splat(-0.0)).max(L::splat(-87.0));
    // y = n ln 2 + r, |r| ≤ ln 2 / 2.
    let n = y.mul(L::splat(std::f32::consts::LOG2_E)).round_to_bits();
    let nf = n.bits_to_float();
    let r = y
        .sub(nf.mul(L::splat(LN_2_HIGH)))
        .sub(nf.mul(L::splat(LN_2_LOW)));
    let mut p = L::splat(EXP_POLYNOMIAL[0]);
    for &c in &EXP_POLYNOMIAL[1..] {
        p = p.mul(r).add(L::splat(c));
    }
    let e_r = p.mul(r).mul(r).add(r).add(L::splat(1.0));
    // 2^n from the exponent bits: n ≥ −126 here, so always a normal number.
    let two_n = n.add_bits(L::splat_bits(127)).shl_bits::<23>();
    e_r.mul(two_n).and(in_range)
}

/// Values `at..at + 8` of `values`, which `filter_group` has checked lie within the
/// region.
#[inline(always)]
fn load<L: LaneBits>(values: &[f32], at: usize) -> L {
    debug_assert!(at + GROUP <= values.len());
    // SAFETY: `filter_group` asserts that its last read lies within `values`, and every
    // read is at a window pixel's value, before that.
    #[allow(unsafe_code)]
    unsafe {
        L::load_unchecked(values, at)
    }
}

/// Adds to `rows` the ω-weighed values of bin `k` of the window pixels at `offsets`
/// (window offset, where its values lie in the grid), each row in its own register.
#[inline(always)]
fn add_weighed<L: LaneBits>(
    rows: &mut [L; SUMMED],
    offsets: &[(usize, usize)],
    omega: &[f32],
    g: &Grid,
    k: usize,
) {
    for &(o, base_c) in offsets {
        let weight = L::load_at(&omega[o * GROUP..]);
        for (row, sum) in rows.iter_mut().enumerate() {
            *sum = sum.add(weight.mul(load::<L>(&g.values, g.value(base_c, row, k))));
        }
    }
}

/// The number of bits set in each lane's bits, as a float.
#[inline(always)]
fn popcount<L: LaneBits>(x: L) -> L {
    let x = x.sub_bits(x.shr_bits::<1>().and(L::splat_bits(0x5555_5555)));
    let fours = L::splat_bits(0x3333_3333);
    let x = x.and(fours).add_bits(x.shr_bits::<2>().and(fours));
    let x = x
        .add_bits(x.shr_bits::<4>())
        .and(L::splat_bits(0x0f0f_0f0f));
    let x = x.add_bits(x.shr_bits::<8>());
    let x = x.add_bits(x.shr_bits::<16>());
    x.and(L::splat_bits(0x3f)).bits_to_float()
}

/// Per lane, the bits just below the top of each run of `gaps`' bits (p's gaps) that
/// `terms` has a bit in: adding a run's bits of `terms` to the run carries one bit past
/// its top exactly when there is one, and the runs are apart.
#[inline(always)]
fn gaps_met<L: LaneBits>(gaps: L, terms: L) -> L {
    let carries = gaps
        .add_bits(terms.and(gaps))
        .and(gaps.xor(L::splat_bits(!0)));
    carries.shr_bits::<1>()
}

/// The filtered values in `layer` of targets (xg, y) … (xg + 7, y), those before `x1`,
/// from the piece's histograms `g` (`geometry`: their windows', one per lane per
/// offset). A target with nothing usable in its window gets its path-traced value.
#[inline(always)]
fn filter_group<L: LaneBits, const DIRECT: bool>(
    context: &Context,
    layer: &Layer,
    g: &Grid,
    (xg, y): (usize, usize),
    x1: usize,
    geometry: &[f32],
    (omega, ring_sums, weighed, columns): GroupScratch,
) -> [[f32; 3]; GROUP] {
    let w = context.size.0;
    let half = context.half;
    let side = 2 * half + 1;
    let lanes = (x1 - xg).min(GROUP);
    let (cell_p, base_p) = g.cell(xg, y);
    // The first window pixel of lane 0 (the region reaches `half` and more past the
    // piece on every side).
    let before = |at: usize, row: usize| at.checked_sub(half * row + half);
    let (Some(cell_w), Some(base_w)) = (before(cell_p, g.stride), before(base_p, g.plane())) else {
        unreachable!("the region reaches `half` and more before a piece's targets");
    };
    // Every value the group reads lies within the region (`fill_grid`), so `load` need
    // not check each read.
    let last = base_w + (side - 1) * (g.plane() + 1) + (ROWS * BINS - 1) * g.stride + GROUP;
    assert!(
        last <= g.values.len(),
        "a group's windows lie within its region"
    );
    // The bins either test can have a term in, per target: those in use in its
    // window's pixels or their patches; and over the group.
    columns.clear();
    columns.extend((0..GROUP - 1 + side).map(|j| {
        (0..side).fold(0, |m, dy| {
            let c = cell_w + dy * g.stride + j;
            m | g.occupied[c] | g.patch_occupied[c]
        })
    }));
    let in_use: [u32; GROUP] =
        std::array::from_fn(|t| columns[t..t + side].iter().fold(0, |m, &c| m | c));
    let group_bins = in_use[..lanes].iter().fold(0, |m, &c| m | c);
    // A target with nothing to weigh keeps its path-traced value (lanes past `x1` are
    // not kept).
    let path_traced = |t: usize| {
        let p = y * w + xg + t;
        layer.path_traced(p, context.sample_count[p])
    };
    let mut out = [[0.0f32; 3]; GROUP];
    if group_bins == 0 {
        for (t, out) in out.iter_mut().enumerate().take(lanes) {
            *out = path_traced(t);
        }
        return out;
    }
    let mut bins = [0usize; BINS];
    let mut n_bins = 0;
    let mut rest = group_bins;
    while rest != 0 {
        bins[n_bins] = rest.trailing_zeros() as usize;
        n_bins += 1;
        rest &= rest - 1;
    }
    let bins = &bins[..n_bins];
    let (zero, one) = (L::splat(0.0), L::splat(1.0));
    let patches = context.patch_radius > 0;
    // p's side of the tests, per bin: its counts, the lum Σ Î of its samples, and its
    // patch's Ñ and V; the patch's counts Ñ = N + w·N_ring, w = RING_SAMPLES / N_p at
    // most 1.
    // (No closures over lanes here: a closure is not compiled for the instruction set
    // of the function it is in, so its operations would be calls.)
    let mut own_n = [zero; BINS];
    let mut n_p = zero;
    for &k in bins {
        own_n[k] = L::load_at(&g.values[g.value(base_p, N, k)..]);
        n_p = n_p.add(own_n[k]);
    }
    let ring = L::splat(RING_SAMPLES).div(n_p.max(one));
    let ring = ring.gt(one).select(one, ring);
    let ring2 = ring.mul(ring);
    // The mean test's tolerance per bin, τ + η · lum Σ R̂_p / lum Σ R̂_p,k; none needed
    // where p's samples in the bin carry no light (its f̂_s there is 0).
    let mut own_r = [zero; BINS];
    let mut r_p = zero;
    for &k in bins {
        own_r[k] = L::load_at(&g.values[g.value(base_p, LUM_R, k)..]);
        r_p = r_p.add(own_r[k]);
    }
    let (tolerance, of_light) = (L::splat(MEAN_TOLERANCE), L::splat(MEAN_TOLERANCE_OF_LIGHT));
    let mut tolerances = [tolerance; BINS];
    for &k in bins {
        let lit = own_r[k].gt(zero);
        let forgiven = of_light.mul(r_p).div(lit.select(own_r[k], one));
        tolerances[k] = lit.select(tolerance.add(forgiven), L::splat(f32::MAX));
    }
    let (mut own_lum, mut patch_n, mut patch_var) = ([zero; BINS], [zero; BINS], [zero; BINS]);
    // What the mean test takes of p alone, per bin: where p has samples of light, τ_k L_p
    // and its factor 3a/µ² (the same products as in the test, made once).
    let (mut own_lit, mut tolerance_lum, mut own_mean_test) =
        ([zero; BINS], [zero; BINS], [zero; BINS]);
    let mean_test = L::splat(3.0 / (context.mu * context.mu));
    for &k in bins {
        own_lum[k] = L::load_at(&g.values[g.value(base_p, LUM_I, k)..]);
        own_lit[k] = own_n[k].gt(zero).and(own_lum[k].gt(zero));
        tolerance_lum[k] = tolerances[k].mul(own_lum[k]);
        own_mean_test[k] = mean_test.mul(own_n[k]);
        // p's patch ring: its patch's count less its own (none with r = 0).
        let ring_n = if patches {
            L::load_at(&g.values[g.value(base_p, RING_N, k)..])
        } else {
            zero
        };
        patch_n[k] = own_n[k].add(ring.mul(ring_n));
        patch_var[k] = own_n[k].add(ring2.mul(ring_n));
    }
    // p's bins, those next to them (`near`), and the runs of bins between (its gaps).
    let p_bins = L::load_bits(&g.occupied[cell_p..]);
    let p_patch_bins = L::load_bits(&g.patch_occupied[cell_p..]);
    let all = L::splat_bits(ALL_BINS);
    let near = p_bins
        .or(p_bins.shl_bits::<1>())
        .or(p_bins.shr_bits::<1>())
        .and(all);
    let gaps = near.xor(all);
    let not_black = L::splat_bits(!1);
    let magnitude = L::splat_bits(0x7fff_ffff);
    let slack = L::splat(MEAN_TEST_SLACK);
    let (two, infinity) = (L::splat(2.0), L::splat(f32::INFINITY));
    let pixel_dof_extra = L::splat(PIXEL_DOF_EXTRA);
    let tiny = L::splat(f32::MIN_POSITIVE);
    // In the layer of direct light only (`DIRECT`, compiled apart: in the others it
    // would cost the filter 3 % for nothing).
    let (one_bin, half_excess) = (L::splat(ONE_BIN_TOLERANCE), L::splat(0.5));
    // Only the offsets in `weighed` are read, each written first.
    omega.resize(side * side * GROUP, 0.0);
    weighed.clear();
    // Where each bin's count, lum Σ Î and ring count lie from a cell's row 0, bin 0.
    // And whether some target has samples there: where none has, its mean test adds
    // nothing and b L_a² is 1, so the test is skipped and the factor left out, which
    // leaves every sum the same to the bit.
    let mut at_bin = [(0, false, 0, 0, 0); BINS];
    for (at, &k) in at_bin.iter_mut().zip(bins) {
        *at = (
            k,
            own_n[k].gt(zero).any(),
            g.value(0, N, k),
            g.value(0, LUM_I, k),
            g.value(0, RING_N, k),
        );
    }
    let at_bin = &at_bin[..bins.len()];
    for dy in 0..side {
        for dx in 0..side {
            let o = dy * side + dx;
            let e_g = L::load_at(&geometry[o * GROUP..]);
            let (cell_c, base_c) = (cell_w + dy * g.stride + dx, base_w + dy * g.plane() + dx);
            let c_bins = L::load_bits(&g.occupied[cell_c..]);
            let weighable = infinity.gt(e_g).and(c_bins.bits_to_float().gt(zero));
            if !weighable.any() {
                continue;
            }
            // χ² of the pixels' test and of the patches' test, summed bin by bin.
            let (mut pixel, mut patch) = (zero, zero);
            // The largest one bin's term of the pixels' test.
            let mut largest = zero;
            for &(k, p_has, at_n, at_lum, at_ring) in at_bin {
                let before = pixel;
                let (a, b) = (own_n[k], load::<L>(&g.values, base_c + at_n));
                let sum = a.add(b);
                let counted = sum.gt(zero);
                let d = a.sub(b);
                if !p_has {
                    // The pixels' term alone: b L_a² is 1 and the mean test adds +0.
                    let inverse = one.div(sum);
                    pixel = pixel.add(d.mul(d).mul(inverse).and(counted));
                } else {
                    // The mean test where both have samples: (|m_a − m_b| − τ_k m_a)² /
                    // (v_a (1/a + 1/b)) with v_a = (µ m_a)² / 3 and τ_k the bin's tolerance.
                    let (la, lb) = (own_lum[k], load::<L>(&g.values, base_c + at_lum));
                    let shared = own_lit[k].and(b.gt(zero));
                    // (|m_a − m_b| − τ_k m_a) · a b = |L_a b − L_b a| − τ_k L_a b, at least 0.
                    let e = la.mul(b).sub(lb.mul(a));
                    let e = e.and(magnitude).sub(tolerance_lum[k].mul(b)).max(zero);
                    // One division for both terms: 1 / (N_p + N_c) times b L_a² where both
                    // have samples. Where neither has (sum 0, so d and e are 0) it is +∞ and
                    // both terms NaN, which the masks make 0.
                    let b_la2 = shared.select(b.mul(la).mul(la), one);
                    let inverse = one.div(sum.mul(b_la2));
                    pixel = pixel.add(d.mul(d).mul(b_la2).mul(inverse).and(counted));
                    let t2 = own_mean_test[k].mul(e).mul(e).mul(inverse);
                    pixel = pixel.add(t2.sub(slack).max(zero).and(shared));
                }
                if DIRECT {
                    largest = largest.max(pixel.sub(before));
                }
                if patches {
                    let ring_b = load::<L>(&g.values, base_c + at_ring);
                    let var = patch_var[k].add(b).add(ring2.mul(ring_b));
                    let in_patch = var.gt(zero);
                    let d = patch_n[k].sub(b.add(ring.mul(ring_b)));
                    // Where var is 0, so is d: NaN, which the mask makes 0.
                    patch = patch.add(d.mul(d).div(var).and(in_patch));
                }
            }
            // Degrees of freedom as p's bands and gaps count them
            // (`gather::similarities`): each bin p has samples in or next to and either
            // has a term in, and each run of bins between them that c has samples in,
            // as one (a gap's per-bin terms sum to its pooled one there, where p's
            // counts are 0); plus a mean test per bin both have samples in. One bit a
            // term: the bins' 16 bits, the gaps' tops below p's, the mean tests above.
            let pixel_terms = c_bins
                .and(near)
                .or(gaps_met(gaps, c_bins))
                .or(p_bins.and(c_bins).and(not_black).shl_bits::<16>());
            let patch_bins = p_patch_bins.or(L::load_bits(&g.patch_occupied[cell_c..]));
            let patch_terms = patch_bins.and(near).or(gaps_met(gaps, patch_bins));
            let pixel_dof = two.mul(popcount(pixel_terms).add(pixel_dof_extra));
            let patch_dof = two.mul(popcount(patch_terms).sub(one).max(one));
            let e = pixel.div(pixel_dof).max(patch.div(patch_dof));
            let e = if DIRECT {
                e.add(largest.sub(one_bin).max(zero).mul(half_excess))
            } else {
                e
            };
            let e = weighable.select(e_g.add(e), infinity);
            e.store_at(&mut omega[o * GROUP..]);
            weighed.push((o, base_c));
        }
    }
    // The weights from their exponents, in a pass of their own: an exponential is a
    // chain of dependent steps, which here overlap from offset to offset instead of
    // waiting behind each offset's tests (the same operations, so the same values; the
    // filter in 0.93 × the time, docs/performance.md). Offsets where no lane weighs
    // anything are dropped (by hand, not `retain`: its closure would not be compiled
    // for this function's instruction set; tried, the filter took 2.7 × the time).
    // The ring of eight pixels about each target, whose sums give the colour of its
    // bins, is kept apart (`ring`) and summed first; its three rows of offsets are
    // found by comparisons (a division by `side` per offset cost the filter 4 %).
    let centre = half * side + half;
    let ring_rows = (half > 0).then(|| [centre - side - 1, centre - 1, centre + side - 1]);
    let in_ring = |o: usize| {
        o != centre && ring_rows.is_some_and(|rows| rows.iter().any(|&r| (r..=r + 2).contains(&o)))
    };
    let mut ring = [(0usize, 0usize); 8];
    let mut n_ring = 0;
    let mut kept = 0;
    for i in 0..weighed.len() {
        let (o, base_c) = weighed[i];
        let weight = exp_neg::<L>(L::load_at(&omega[o * GROUP..]));
        let weight = weight.and(tiny.le(weight));
        if weight.gt(zero).any() {
            weight.store_at(&mut omega[o * GROUP..]);
            if in_ring(o) {
                ring[n_ring] = (o, base_c);
                n_ring += 1;
            } else {
                weighed[kept] = (o, base_c);
                kept += 1;
            }
        }
    }
    weighed.truncate(kept);
    let ring = &ring[..n_ring];
    // The window's sums per bin, its rows' sums held in registers: first over the ring,
    // whose sums of N and Σ Î are kept, then over the rest of the window.
    let mut sums = [[0.0f32; GROUP]; SUMMED * BINS];
    ring_sums.resize(RING_ROWS * BINS, [0.0; GROUP]);
    for &k in bins {
        let mut rows = [zero; SUMMED];
        add_weighed(&mut rows, ring, omega, g, k);
        for (row, sum) in rows.iter().enumerate().take(RING_ROWS) {
            sum.store_at(&mut ring_sums[row * BINS + k]);
        }
        add_weighed(&mut rows, weighed, omega, g, k);
        for (row, sum) in rows.into_iter().enumerate() {
            sum.store_at(&mut sums[row * BINS + k]);
        }
    }
    for (t, out) in out.iter_mut().enumerate().take(lanes) {
        if in_use[t] == 0 {
            *out = path_traced(t);
            continue;
        }
        let sums = Sums {
            own: (g, base_p + t),
            window: &sums,
            ring: ring_sums,
            lane: t,
        };
        *out = finish(context, layer, y * w + xg + t, &sums).unwrap_or_else(|| path_traced(t));
    }
    out
}

/// What `finish` reads of one target, where it lies (not copied out first: the filter
/// in 0.985 × the time): its own histogram in the grid, and the window's and the ring's
/// sums in its lane.
struct Sums<'a> {
    own: (&'a Grid, usize),
    window: &'a [[f32; GROUP]],
    ring: &'a [[f32; GROUP]],
    lane: usize,
}

impl Sums<'_> {
    fn own(&self, row: usize, k: usize) -> f32 {
        let (g, base) = self.own;
        g.values[g.value(base, row, k)]
    }

    fn window(&self, row: usize, k: usize) -> f32 {
        self.window[row * BINS + k][self.lane]
    }

    fn ring(&self, row: usize, k: usize) -> f32 {
        self.ring[row * BINS + k][self.lane]
    }
}

/// L_p from p's own clusters and the window's and the ring's sums per bin (module doc).
#[inline(always)]
fn finish(context: &Context, layer: &Layer, p: usize, sums: &Sums) -> Option<[f32; 3]> {
    let t_p = layer.texture[p];
    let pooled = layer.pooled_texture[p];
    let (mut own_r, mut own_i, mut n_p) = ([0.0f32; 3], [0.0f32; 3], 0.0f32);
    for (c, kept) in layer.usable_with_shares(p) {
        for ch in 0..3 {
            own_r[ch] += kept * c.radiance[ch];
            own_i[ch] += kept * c.irradiance[ch];
        }
        n_p += kept * c.n_samples() as f32;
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
        let n = sums.window(N, k);
        if n <= 0.0 {
            continue;
        }
        den += n as f64;
        let mut irradiance = [0, 1, 2].map(|ch| sums.window(IRRADIANCE + ch, k));
        let f_s = if sums.own(N, k) > 0.0 {
            // p's own colour of the bin, shrunk toward the ring's, and the ring's toward
            // the window's.
            let own_i = [0, 1, 2].map(|ch| sums.own(IRRADIANCE + ch, k));
            let ring_share = OWN_COLOUR_PRIOR / (sums.ring(N, k) + RING_COLOUR_PRIOR);
            let colour = [0, 1, 2].map(|ch| {
                let ring_i = sums.ring(IRRADIANCE + ch, k);
                own_i[ch] + ring_share * (ring_i + RING_COLOUR_PRIOR * irradiance[ch] / n)
            });
            let (l_colour, l) = (luminance(colour), luminance(irradiance));
            if l_colour > 0.0 {
                irradiance = colour.map(|c| l * c / l_colour);
            }
            f_s_of(sums.own(LUM_R, k), sums.own(LUM_LIT, k))
        } else {
            let lit = sums.window(LUM_LIT, k);
            let window = if lit > BLACK {
                sums.window(LUM_R, k) / lit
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::GeometryParams;
    use crate::poisson::lanes::F4x2;

    /// A little generator of numbers in [0, 1), for the buffers below.
    fn uniform(state: &mut u64) -> f32 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 40) as f32 / (1u64 << 24) as f32
    }

    /// The eight-lane `exp_neg` gives `geometry::exp_neg`'s values to the bit, on both
    /// instruction sets, past 87 and for +∞ and NaN too.
    #[test]
    fn eight_lane_exp_neg_is_the_four_lane_one() {
        let mut state = 3;
        let mut xs: Vec<f32> = vec![0.0, -0.0, 1e-30, 86.99, 87.0, 87.01, 200.0];
        xs.extend([f32::INFINITY, f32::NAN, f32::MIN_POSITIVE]);
        xs.extend((0..4000).map(|_| 90.0 * uniform(&mut state)));
        xs.resize(xs.len().next_multiple_of(GROUP), 1.0);
        for x in xs.chunks(GROUP) {
            let want: Vec<u32> = x
                .chunks(4)
                .flat_map(|q| {
                    crate::geometry::exp_neg(wide::f32x4::new(q.try_into().unwrap())).to_array()
                })
                .map(f32::to_bits)
                .collect();
            let mut got = [0.0f32; GROUP];
            exp_neg(F4x2::load_at(x)).store_at(&mut got);
            assert_eq!(got.map(f32::to_bits).to_vec(), want, "baseline, {x:?}");
            #[cfg(target_arch = "x86_64")]
            if crate::simd::Instructions::detect().x86_64_v3() {
                #[target_feature(enable = "avx2,fma,bmi1,bmi2")]
                fn eight(x: &[f32], out: &mut [f32]) {
                    use crate::poisson::lanes::F8;
                    exp_neg(F8::load_at(x)).store_at(out);
                }
                // SAFETY: the CPU has every feature `eight` is compiled for.
                #[allow(unsafe_code)]
                unsafe {
                    eight(x, &mut got)
                };
                assert_eq!(got.map(f32::to_bits).to_vec(), want, "AVX, {x:?}");
            }
        }
    }

    /// Every group's window geometry on eight lanes is what `Geometry::exponent` gives
    /// one pair at a time, to the bit: on surfaces of random depths and normals with
    /// pixels that hit nothing among them, for groups inside the image, at its edges and
    /// cut short by the piece.
    #[test]
    fn eight_lane_geometry_is_the_pairwise_one() {
        let (w, ht, half) = (40, 17, 5);
        let mut state = 11;
        let depth: Vec<f32> = (0..w * ht)
            .map(|_| {
                let d = uniform(&mut state);
                if d < 0.1 { 0.0 } else { 1.0 + 3.0 * d }
            })
            .collect();
        let normal: Vec<[f32; 3]> = (0..w * ht)
            .map(|_| [0, 1, 2].map(|_| 2.0 * uniform(&mut state) - 1.0))
            .collect();
        let geometry = Geometry {
            normal: &normal,
            depth: &depth,
            params: GeometryParams::default_for_window(2 * half as u32 + 1),
        };
        let window = (2 * half + 1) * (2 * half + 1) * GROUP;
        let mut lanes_used = 0;
        for y in 0..ht {
            for (xg, x1) in [(0, w), (8, w), (16, w), (24, w), (32, w), (8, 20), (24, 32)] {
                let at = Window {
                    geometry: &geometry,
                    size: (w, ht),
                    half,
                };
                let mut want = vec![0.0; window];
                group_geometry_scalar(at, (xg, y), x1, &mut want);
                let bits = |v: &[f32]| v.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                let mut got = vec![0.0; window];
                group_geometry::<F4x2>(at, (xg, y), x1, &mut got);
                assert_eq!(bits(&got), bits(&want), "group at ({xg}, {y}), x1 = {x1}");
                #[cfg(target_arch = "x86_64")]
                if crate::simd::Instructions::detect().x86_64_v3() {
                    #[target_feature(enable = "avx2,fma,bmi1,bmi2")]
                    fn eight(at: Window, group: (usize, usize), x1: usize, out: &mut [f32]) {
                        group_geometry::<crate::poisson::lanes::F8>(at, group, x1, out);
                    }
                    // SAFETY: the CPU has every feature `eight` is compiled for.
                    #[allow(unsafe_code)]
                    unsafe {
                        eight(at, (xg, y), x1, &mut got)
                    };
                    assert_eq!(
                        bits(&got),
                        bits(&want),
                        "AVX, group at ({xg}, {y}), x1 = {x1}"
                    );
                }
                lanes_used += usize::from(xg >= half && xg + GROUP + half <= w && xg + GROUP <= x1);
            }
        }
        // The eight-lane path ran for five of the seven groups of every row.
        assert_eq!(lanes_used, 5 * ht);
    }
}
