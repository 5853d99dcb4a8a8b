//! The illumination-aware Poisson filter (§5, Algorithm 2), per layer and pixel p, in one
//! pass over the window:
//!
//! 1. Kernel clusters: p's clusters are the bands; every cluster of every window pixel c
//!    goes to the band it overlaps most (Eqn. 7), or to the gap between bands it lies
//!    in (a deviation, see `bands`). What one window pixel gives one band or gap
//!    (Î, N) is summed, then weighed at once: N_p and p's f̂_s are known from the start.
//! 2. W(c) = W_g(c) · W_n(c) · W_pois(c) (Eqn. 9) with the Poisson weight (Eqn. 8)
//!    W_pois(c) = P(X = N_p | λ = N_c) / P(X = N_c | λ = N_c), from a table or ln n!.
//! 3. R̂_cp = Î_c · f̂_s · T_p (Eqns. 12–13): the neighbour's irradiance with p's
//!    texture (and p's own f̂_s, or the smaller of two; see the deviations noted in
//!    `filter_pixel_layer` and docs/filter.md).
//! 4. The pixel's layer radiance is Σ_K Σ_c W·R̂_cp / Σ_K Σ_c W·N_c (ALGORITHM.md §4.5),
//!    a weighted mean over samples: with a 1×1 window it is the path-traced layer. With
//!    `FilterParams::mixture_prior` the bands are mixed by p's own counts instead,
//!    shrunk toward the window's.
//!
//! The image is the sum of the filtered layers plus the emission buffer. Rows are
//! filtered in stripes; each stripe first copies the window clusters it needs into a
//! compact layout (`stripe`), so that the inner loop runs over one contiguous run of
//! clusters per window row without branching on pixels or slots.

mod bands;
mod stripe;
mod weights;

use piaf_format::{Capture, LayerClusters, luminance};
use rayon::prelude::*;

use crate::geometry::Geometry;
use crate::{FilterError, FilterParams};
use bands::{Bands, MAX_BANDS, SLOTS};
use stripe::{Stripe, WindowCluster};
pub use weights::PoissonFilter;
use wide::f32x4;

/// Texture values at or below this carry no information about illumination.
const BLACK: f32 = 1e-6;

/// Image rows per stripe: each stripe also copies the window's rows above and below it.
const STRIPE_ROWS: usize = 16;

/// Arrays indexed by slot in the inner loop have this many entries, a power of two
/// above `SLOTS`, so that a masked index needs no bounds check.
const SLOT_INDEX: usize = 128;

/// Independent accumulators per slot, so that consecutive window pixels adding to one
/// slot do not wait on each other's sums.
const BANKS: usize = 4;

/// The Poisson-filtered image: every layer filtered, plus the emission buffer.
pub fn poisson_filter(
    capture: &Capture,
    params: &FilterParams,
) -> Result<Vec<[f32; 3]>, FilterError> {
    run(capture, params, 0..capture.header().n_layers(), true)
}

/// One filtered layer, without emission (for tests and per-layer output).
pub fn poisson_filter_layer(
    capture: &Capture,
    layer: usize,
    params: &FilterParams,
) -> Result<Vec<[f32; 3]>, FilterError> {
    if layer >= capture.header().n_layers() {
        return Err(FilterError::Params(format!("layer {layer} does not exist")));
    }
    run(capture, params, layer..layer + 1, false)
}

/// One layer's inputs to the filter.
struct Layer<'a> {
    clusters: LayerClusters<'a>,
    texture: &'a [[f32; 3]],
}

/// Per-thread working memory, reused from stripe to stripe, never allocated per pixel.
struct Scratch {
    /// The window clusters of each layer for the current stripe.
    stripes: Vec<Stripe>,
    bands: Bands,
    /// W_g · W_n of each window position, row-major; 0 for p itself and outside.
    geometry: Vec<f32>,
    /// Per bank and slot: Σ W·f·Î and Σ W·N over the window, f = 1 in p's bands (p's
    /// f̂_s is applied once at the end) and the gap's f̂_s in gaps.
    window_sums: [[f32x4; SLOT_INDEX]; BANKS],
    /// The slot of each cluster of the current window row.
    slots: Vec<u8>,
    slot_table: SlotTable,
}

impl Scratch {
    fn new(n_layers: usize, window_px: usize, mu: f32) -> Self {
        Self {
            stripes: (0..n_layers).map(|_| Stripe::default()).collect(),
            bands: Bands::new(mu),
            // Padded to a multiple of four for the exponentials.
            geometry: vec![0.0; (window_px * window_px).next_multiple_of(4)],
            window_sums: [[f32x4::ZERO; SLOT_INDEX]; BANKS],
            slots: Vec::new(),
            slot_table: SlotTable {
                n_p: [0; SLOT_INDEX],
                weight_row: [0; SLOT_INDEX],
                in_band: [0.0; SLOT_INDEX],
            },
        }
    }
}

/// What stays fixed over one target pixel layer while its window is gathered.
struct Target<'a> {
    x: usize,
    half: usize,
    poisson: &'a PoissonFilter,
    slots: &'a SlotTable,
    /// The weight table, W(n_p, n_c) at `n_p * side + n_c`, and its side.
    table: &'a [f32],
    side: usize,
    /// p's f̂_s over all its samples, the bound of a gap's f̂_s; +∞ where p has none.
    f_s_cap: f32,
}

/// What the weights of each slot need, filled for the slots of the current target.
struct SlotTable {
    /// N_p: p's count in a band, 0 in a gap.
    n_p: [u32; SLOT_INDEX],
    /// Where W(N_p, ·) starts in the weight table; past its end when N_p is beyond it.
    weight_row: [usize; SLOT_INDEX],
    /// 1 in p's bands where p's own f̂_s applies (N_p > 0), else 0.
    in_band: [f32; SLOT_INDEX],
}

fn run(
    capture: &Capture,
    params: &FilterParams,
    layers: std::ops::Range<usize>,
    with_emission: bool,
) -> Result<Vec<[f32; 3]>, FilterError> {
    params.check()?;
    capture.check_cluster_index()?;
    let h = capture.header();
    let (w, ht) = (h.width as usize, h.height as usize);
    let max_count = capture.sample_count().iter().copied().max().unwrap_or(0);
    let poisson = PoissonFilter::new(max_count);
    let geometry = Geometry {
        normal: capture.normal(),
        depth: capture.depth(),
        params: params.geometry,
    };
    let layers: Vec<Layer> = layers
        .map(|l| Layer {
            clusters: capture.layer_clusters(l),
            texture: capture.texture_of_layer(l),
        })
        .collect();
    let (emission, sample_count) = (capture.emission(), capture.sample_count());
    let win = params.window_px as usize;
    let half = win / 2;
    let mut image = vec![[0.0f32; 3]; w * ht];
    image
        .par_chunks_mut(w * STRIPE_ROWS)
        .enumerate()
        .for_each_init(
            || Scratch::new(layers.len(), win, params.mu),
            |s, (stripe, rows)| {
                let y0 = stripe * STRIPE_ROWS;
                let y1 = y0 + rows.len() / w;
                for (layer, held) in layers.iter().zip(&mut s.stripes) {
                    held.fill(layer, w, y0.saturating_sub(half), (y1 + half).min(ht));
                }
                for (i, out) in rows.iter_mut().enumerate() {
                    let (x, y) = (i % w, y0 + i / w);
                    let p = y * w + x;
                    // The window's geometry weights, shared by every layer: the
                    // exponents, then their exponentials four at a time.
                    let pos = win * win;
                    geometry.window_exponents((x, y), (w, ht), half, &mut s.geometry[..pos]);
                    s.geometry[pos..].fill(f32::INFINITY);
                    for g in s.geometry.as_chunks_mut::<4>().0 {
                        *g = (-f32x4::new(*g)).exp().to_array();
                    }
                    let mut sum = if with_emission { emission[p] } else { [0.0; 3] };
                    for (l, layer) in layers.iter().enumerate() {
                        let v = filter_pixel_layer(
                            layer,
                            l,
                            (x, y),
                            (w, ht),
                            half,
                            s,
                            &poisson,
                            params.mixture_prior,
                        )
                        .unwrap_or_else(|| path_traced(layer, p, sample_count[p]));
                        for ch in 0..3 {
                            sum[ch] += v[ch];
                        }
                    }
                    *out = sum;
                }
            },
        );
    Ok(image)
}

/// Eqn. 12 as a scalar, from luminances: f̂_s = lum(R̂) / lum(Î · T); 0 where Î · T is
/// black (no information about the BSDF).
#[inline(always)]
fn f_s_of(radiance_lum: f32, lit_lum: f32) -> f32 {
    // Without a branch: which way it goes depends on the data (measured 2.3 M
    // mispredictions in 7 M window clusters as a branch).
    let informative = (lit_lum > BLACK) as u32 as f32;
    informative * radiance_lum / lit_lum.max(BLACK)
}

/// The path-traced value of pixel `p` in `layer`.
fn path_traced(layer: &Layer, p: usize, spp: u32) -> [f32; 3] {
    let spp = spp.max(1) as f32;
    let mut raw = [0.0f32; 3];
    for c in layer.clusters.of(p) {
        for (acc, r) in raw.iter_mut().zip(c.radiance) {
            *acc += r / spp;
        }
    }
    raw
}

/// The filtered radiance of pixel p = (x, y) in one layer, in one pass over the window:
/// p's clusters make the bands, so N_p and p's f̂_s are known before any neighbour is
/// weighed. `None` where nothing usable remains (every cluster an outlier, every
/// neighbour black).
#[allow(clippy::too_many_arguments)]
fn filter_pixel_layer(
    layer: &Layer,
    layer_index: usize,
    (x, y): (usize, usize),
    (w, ht): (usize, usize),
    half: usize,
    s: &mut Scratch,
    poisson: &PoissonFilter,
    mixture_prior: Option<f32>,
) -> Option<[f32; 3]> {
    let p = y * w + x;
    let bands = &mut s.bands;
    bands.clear();
    // Step 1, p's part: a band per cluster of p. p's clusters are sorted and disjoint;
    // past the cap (max_clusters may be up to 255) the brightest share the last band.
    let t_p = layer.texture[p];
    let mut own_radiance = [[0.0f32; 3]; MAX_BANDS];
    let mut own_irradiance = [[0.0f32; 3]; MAX_BANDS];
    let mut n_p = [0u32; SLOTS];
    for c in layer.clusters.of(p).iter().filter(|c| !c.is_outlier()) {
        let k = bands.push(c.min, c.max);
        for ch in 0..3 {
            own_radiance[k][ch] += c.radiance[ch];
            own_irradiance[k][ch] += c.irradiance[ch];
        }
        n_p[2 * k + 1] = n_p[2 * k + 1].saturating_add(c.n_samples());
    }
    let n_bands = bands.len();
    let n_slots = 2 * n_bands + 1;
    let lit = |i: [f32; 3]| luminance([i[0] * t_p[0], i[1] * t_p[1], i[2] * t_p[2]]);
    let mut f_s_band = [0.0f32; MAX_BANDS];
    let (mut all_r, mut all_i) = ([0.0f32; 3], [0.0f32; 3]);
    for k in 0..n_bands {
        f_s_band[k] = f_s_of(luminance(own_radiance[k]), lit(own_irradiance[k]));
        for ch in 0..3 {
            all_r[ch] += own_radiance[k][ch];
            all_i[ch] += own_irradiance[k][ch];
        }
    }
    let f_s_p_all = f_s_of(luminance(all_r), lit(all_i));
    let (table, side) = poisson.table();
    for (slot, &n) in n_p.iter().enumerate().take(n_slots) {
        let t = &mut s.slot_table;
        t.n_p[slot] = n;
        t.weight_row[slot] = if (n as usize) < side {
            n as usize * side
        } else {
            table.len()
        };
        t.in_band[slot] = (n > 0) as u32 as f32;
    }
    let target = Target {
        x,
        half,
        poisson,
        slots: &s.slot_table,
        table,
        side,
        f_s_cap: if f_s_p_all > 0.0 {
            f_s_p_all
        } else {
            f32::INFINITY
        },
    };
    // Step 1, the window's part, and steps 2–4 as each window pixel is done.
    for bank in &mut s.window_sums {
        bank[..n_slots].fill(f32x4::ZERO);
    }
    let win = 2 * half + 1;
    let held = &s.stripes[layer_index];
    for qy in y.saturating_sub(half)..(y + half + 1).min(ht) {
        let (x0, x1) = (x.saturating_sub(half), (x + half).min(w - 1));
        let (min, max, clusters) = held.row(qy, x0, x1);
        let dy = qy + half - y;
        let geometry = &s.geometry[dy * win..(dy + 1) * win];
        bands.slots_of(min, max, &mut s.slots);
        gather_row(&target, &s.slots, clusters, geometry, &mut s.window_sums);
    }
    // Step 4: per slot, Σ W·R̂_cp and Σ W·N_c.
    let mut num = [[0.0f64; 3]; SLOTS];
    let mut den = [0.0f64; SLOTS];
    for slot in 0..n_slots {
        let sums = s
            .window_sums
            .iter()
            .fold(f32x4::ZERO, |acc, bank| acc + bank[slot])
            .to_array();
        let k = slot / 2;
        // Deviation from paper, see `gather_row`: in p's bands, p's own f̂_s.
        let (f_s, own) = if slot % 2 == 1 {
            let f_s = if n_p[slot] > 0 { f_s_band[k] } else { 1.0 };
            (f_s, own_radiance[k])
        } else {
            (1.0, [0.0; 3])
        };
        for ch in 0..3 {
            // p's own samples, weight 1, need no reconstruction.
            num[slot][ch] = own[ch] as f64 + (sums[ch] * f_s * t_p[ch]) as f64; // Eqn. 13
        }
        den[slot] = n_p[slot] as f64 + sums[3] as f64;
    }
    let (num, den) = (&num[..n_slots], &den[..n_slots]);
    let total_den: f64 = den.iter().sum();
    if total_den <= 0.0 {
        return None;
    }
    let Some(tau) = mixture_prior.map(f64::from) else {
        // Σ W·R̂_cp / Σ W·N_c, a weighted mean over samples (ALGORITHM.md §4.5).
        let mut out = [0.0f64; 3];
        for b in num {
            for ch in 0..3 {
                out[ch] += b[ch];
            }
        }
        return Some(out.map(|v| (v / total_den) as f32));
    };
    let n_p_all: f64 = n_p[..n_slots].iter().map(|&c| c as f64).sum();
    let mut out = [0.0f64; 3];
    for slot in 0..n_slots {
        if den[slot] <= 0.0 {
            continue;
        }
        let share = (n_p[slot] as f64 + tau * den[slot] / total_den) / (n_p_all + tau);
        for ch in 0..3 {
            out[ch] += share * num[slot][ch] / den[slot];
        }
    }
    Some(out.map(|v| v as f32))
}

/// Steps 1–3 for one window row: the sums per (window pixel, slot), weighed and added to
/// `window_sums`.
///
/// A pixel's clusters are sorted and their slots never descend, so what a pixel gives
/// a slot is one run of consecutive clusters. The loop has no branch on where a run
/// ends: every cluster weighs the run before it, with weight 0 unless that run has just
/// ended.
#[inline(never)]
fn gather_row(
    target: &Target,
    slots: &[u8],
    clusters: &[WindowCluster],
    geometry: &[f32],
    window_sums: &mut [[f32x4; SLOT_INDEX]; BANKS],
) {
    let mut run = WindowCluster::default();
    let (mut run_slot, mut run_key, mut run_g) = (0usize, u32::MAX, 0.0f32);
    // The window position of column x − half is 0.
    let first_column = target.x as isize - target.half as isize;
    for (i, (c, &slot)) in clusters.iter().zip(slots).enumerate() {
        let slot = slot as usize;
        let key = (c.column << 8) | slot as u32;
        // All ones where this cluster continues the run, as bits, so that nothing
        // branches on it.
        let same_bits = 0u32.wrapping_sub((key == run_key) as u32);
        let same = f32x4::splat(f32::from_bits(same_bits));
        let weighed = weigh(target, &run, run_slot, run_g);
        window_sums[i % BANKS][run_slot & (SLOT_INDEX - 1)] += weighed & !same;
        run.sums = c.sums + (run.sums & same);
        let lums = c.lums + (run.lums & same);
        run.lums = lums;
        run.count = c.count.wrapping_add(run.count & same_bits);
        run_slot = slot;
        run_key = key;
        run_g = geometry[(c.column as isize - first_column) as usize];
    }
    window_sums[0][run_slot & (SLOT_INDEX - 1)] += weigh(target, &run, run_slot, run_g);
}

/// What one window pixel gives one slot, weighed by W = g · W_pois (Eqn. 9): Σ W·f·Î
/// and W·N.
#[inline(always)]
fn weigh(target: &Target, run: &WindowCluster, slot: usize, g: f32) -> f32x4 {
    let slot = slot & (SLOT_INDEX - 1);
    let count = run.count as usize;
    let at = target.slots.weight_row[slot] + count;
    let w_pois = match target.table.get(at) {
        Some(&w) if count < target.side => w,
        _ => target.poisson.weight(target.slots.n_p[slot], run.count),
    };
    let weight = g * w_pois; // Eqn. 9
    // Eqn. 12: f̂_s = R̂ / (Î · T), a scalar (luminances).
    // Deviation from paper: Eqn. 13 takes f̂_s from the neighbour c. Where p has samples
    // in this band we take p's own f̂_s instead (applied once, at the end), so that
    // only irradiance crosses pixels: on glossy surfaces f_s changes faster than the
    // window (highlights), and the neighbour's f̂_s smeared highlights into blobs
    // (spheres at 16 spp: relMSE 3.97 with f̂_s^c). On diffuse surfaces the two are the
    // same number, 1/π.
    // Where p has no samples (a gap) we take the smaller of f̂_s^c and p's f̂_s over all
    // its samples: either alone can be a glossy peak's (a one-sample highlight next to
    // p, or p's own), and multiplying a bright band by it spread fireflies over the
    // window (spheres 64², 1 spp: relMSE 118 with f̂_s^c, 0.32 with the smaller; 16 spp:
    // 0.174 and 0.024).
    let [radiance_lum, lit_lum, ..] = run.lums.to_array();
    let f_s_c = f_s_of(radiance_lum, lit_lum);
    let f_gap = if f_s_c < target.f_s_cap {
        f_s_c
    } else {
        target.f_s_cap
    };
    let in_band = target.slots.in_band[slot];
    let wf = weight * (in_band + (1.0 - in_band) * f_gap);
    run.sums * f32x4::new([wf, wf, wf, weight]) // Eqn. 13, times T_p at the end
}
