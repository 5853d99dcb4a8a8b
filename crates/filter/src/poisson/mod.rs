//! The illumination-aware Poisson filter (§5, Algorithm 2), per layer and pixel p, in one
//! pass over the window:
//!
//! 1. Kernel clusters (`target`, `bands`): p's clusters are the bands; every cluster of
//!    every window pixel c goes to the band it overlaps most (Eqn. 7), or to the gap
//!    between bands it lies in (a deviation, see `bands`). What one window pixel gives
//!    one band or gap (Î, N) is summed, then weighed at once (`gather`): N_p and p's
//!    f̂_s are known from the start.
//! 2. W(c) = W_g(c) · W_n(c) · W_pois(c) (Eqn. 9) with the Poisson weight (Eqn. 8)
//!    W_pois(c) = P(X = N_p | λ = N_c) / P(X = N_c | λ = N_c), from a table or ln n!.
//! 3. R̂_cp = Î_c · f̂_s · T_p (Eqns. 12–13): the neighbour's irradiance with p's
//!    texture (and p's own f̂_s, or the smaller of two; see the deviations noted in
//!    `gather` and docs/filter.md).
//! 4. The pixel's layer radiance (`target`) mixes the bands' filtered means. By
//!    default (`Mixing::Consistent`) each band enters with the share of samples it has
//!    in p and in the window pixels most like p, one similarity weight ω per window
//!    pixel (`gather::similarities`; by default `patches`, which compares the 3 × 3
//!    patches around the two pixels as well); the paper's reading (`Mixing::Paper`) is
//!    Σ_K Σ_c W·R̂_cp / Σ_K Σ_c W·N_c, a weighted mean over samples. With either, a 1×1
//!    window gives the path-traced layer.
//!
//! The image is the sum of the filtered layers plus the emission buffer.
//!
//! How it is laid out for speed: rows are filtered in stripes, each of which first
//! copies the window clusters it needs into a compact layout (`stripe`); a block of
//! 2 × 2 target pixels is filtered together, one per SIMD lane (`gather`), so that each
//! window row's clusters are read and put in slots once for all four.

mod bands;
mod binned;
pub use binned::BinScales;
mod chi2;
mod gather;
mod lanes;
mod layer;
mod patches;
mod stripe;
mod target;
mod weights;

use piaf_format::Capture;
use rayon::prelude::*;
use wide::f32x4;

use crate::geometry::{Geometry, LaneWindow};
use crate::params::{FilterError, FilterParams, Mixing, Progress};
use crate::simd::Instructions;
use bands::{LANES, LaneBands};
use layer::{Layer, f_s_over_layers, neighbour_weights};
use stripe::Stripe;
use target::Target;
pub use weights::PoissonFilter;

/// Image rows per stripe: each stripe also copies the window's rows above and below it.
const STRIPE_ROWS: usize = 16;
/// The parts a stripe's columns are filtered in, each on its own (with the window's
/// reach of columns on either side).
const COLUMN_PARTS: usize = 2;

/// Columns of the block of target pixels filtered together (two rows of two): their
/// windows cover 12 × 12 pixels together, against 14 × 11 for a row of four, so that
/// fewer window clusters are read for a target outside its own window.
const BLOCK_COLUMNS: usize = 2;
/// The Poisson-filtered image: every layer filtered, plus the emission buffer.
pub fn poisson_filter(
    capture: &Capture,
    params: &FilterParams,
) -> Result<Vec<[f32; 3]>, FilterError> {
    poisson_filter_observed(capture, params, None, None)
}

/// [`poisson_filter`] with the binned mixing's bins placed by `scales` (those of the
/// whole capture where `capture` is a band of its rows) instead of by `capture`'s own.
pub fn poisson_filter_with_bin_scales(
    capture: &Capture,
    params: &FilterParams,
    scales: &BinScales,
) -> Result<Vec<[f32; 3]>, FilterError> {
    poisson_filter_observed(capture, params, Some(scales), None)
}

/// [`poisson_filter`], or [`poisson_filter_with_bin_scales`] with `scales`, calling
/// `progress(done, total)`, if given, after each of the `total` pieces of the image it
/// filters (from the threads that filter them, in no set order of pieces but with
/// `done` counting up to `total`). The image is the same.
pub fn poisson_filter_observed(
    capture: &Capture,
    params: &FilterParams,
    scales: Option<&BinScales>,
    progress: Option<Progress>,
) -> Result<Vec<[f32; 3]>, FilterError> {
    let layers = capture.header().n_layers();
    if let Some(scales) = scales
        && scales.0.len() != layers
    {
        return Err(FilterError::Params(format!(
            "bin scales for {} layers given to a capture of {layers}",
            scales.0.len()
        )));
    }
    run(capture, params, 0..layers, true, scales, progress)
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
    run(capture, params, layer..layer + 1, false, None, None)
}

/// Per-thread working memory, reused from stripe to stripe, never allocated per pixel.
struct Scratch {
    /// The window clusters of each layer for the current stripe.
    stripes: Vec<Stripe>,
    targets: [Target; LANES],
    lanes: LaneBands,
    /// W_g · W_n of the four targets side by side (`Geometry::lane_window`).
    lane_geometry: Vec<f32x4>,
    /// The slots of the current window row's clusters in the four targets.
    slots: Vec<wide::i32x4>,
    /// The clusters of the current window row that meet several bands of a target.
    several: Vec<u32>,
    /// The consistent mixing's ω of the current window row's pixels, by column.
    omega: Vec<f32x4>,
    /// The patch test's working memory.
    patches: patches::PatchScratch,
}

impl Scratch {
    fn new(n_layers: usize, window: &LaneWindow, mu: f32) -> Self {
        Self {
            stripes: (0..n_layers).map(|_| Stripe::default()).collect(),
            targets: std::array::from_fn(|_| Target::new(mu)),
            lanes: LaneBands::new(),
            lane_geometry: vec![f32x4::ZERO; window.row * window.rows],
            slots: Vec::new(),
            several: Vec::new(),
            omega: Vec::new(),
            patches: patches::PatchScratch::default(),
        }
    }
}

fn run(
    capture: &Capture,
    params: &FilterParams,
    layers: std::ops::Range<usize>,
    with_emission: bool,
    bin_scales: Option<&BinScales>,
    progress: Option<Progress>,
) -> Result<Vec<[f32; 3]>, FilterError> {
    let layer_range = layers.clone();
    params.check()?;
    capture.check_cluster_index()?;
    let h = capture.header();
    let (w, ht) = (h.width as usize, h.height as usize);
    let max_count = capture.sample_count().iter().copied().max().unwrap_or(0);
    let poisson = PoissonFilter::new(max_count);
    let geometry = Geometry::of(capture, params.geometry);
    let neighbours = if params.window_px >= 3 {
        neighbour_weights(&geometry, (w, ht))
    } else {
        Vec::new()
    };
    let layers: Vec<Layer> = layers
        .map(|l| Layer::of(capture, l, &neighbours, params.window_px))
        .collect();
    let (emission, sample_count) = (capture.emission(), capture.sample_count());
    let f_s_pixel: Vec<f32> = (0..w * ht)
        .into_par_iter()
        .map(|p| f_s_over_layers(&layers, p))
        .collect();
    let win = params.window_px as usize;
    let half = win / 2;
    // The patch test reads the patches of the window's pixels, r pixels further.
    let patch_radius = params.patch_radius_used() as usize;
    let patch_exclusions = if patch_radius > 0 {
        geometry.patch_exclusions((w, ht), patch_radius)
    } else {
        Vec::new()
    };
    let reach = half + patch_radius;
    let context = Context {
        layers: &layers,
        size: (w, ht),
        half,
        poisson: &poisson,
        geometry: &geometry,
        lane_window: &LaneWindow::new(half, BLOCK_COLUMNS, &params.geometry),
        sample_count,
        f_s_pixel: &f_s_pixel,
        mixing: params.mixing,
        patch_radius,
        patch_exclusions: &patch_exclusions,
        instructions: Instructions::detect(),
    };
    // The work in pieces of a stripe of rows by a part of the columns, each piece's
    // pixels row after row: the last piece runs alone, so it is kept short (a whole
    // stripe of 16 rows was a sixteenth of the work at 256²). Each piece is a task of
    // its own (`with_max_len(1)`): rayon's split otherwise leaves runs of pieces that
    // no idle thread can take a share of, and at 1024² one thread ran alone for the
    // last quarter second.
    let part = w.div_ceil(COLUMN_PARTS).next_multiple_of(BLOCK_COLUMNS);
    let per_stripe = w.div_ceil(part);
    let pieces: Vec<((usize, usize), (usize, usize))> = (0..ht.div_ceil(STRIPE_ROWS))
        .flat_map(|stripe| {
            let rows = (stripe * STRIPE_ROWS, ((stripe + 1) * STRIPE_ROWS).min(ht));
            (0..per_stripe).map(move |i| (rows, (i * part, ((i + 1) * part).min(w))))
        })
        .collect();
    // After each piece: the pieces done, of all.
    let pieces_done = std::sync::atomic::AtomicUsize::new(0);
    let piece_done = || {
        if let Some(progress) = progress {
            let done = pieces_done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(done, pieces.len());
        }
    };
    let filtered: Vec<Vec<[f32; 3]>> = if params.mixing == Mixing::Binned {
        let own;
        let scales = match bin_scales {
            Some(s) => s,
            None => {
                own = BinScales::of(capture);
                &own
            }
        };
        let scales = &scales.0[layer_range];
        let context = binned::Context {
            layers: &layers,
            scales,
            size: (w, ht),
            half,
            mu: params.mu,
            geometry: &geometry,
            sample_count,
            f_s_pixel: &f_s_pixel,
            patch_radius,
            patch_exclusions: &patch_exclusions,
            instructions: context.instructions,
        };
        pieces
            .par_iter()
            .with_max_len(1)
            .map_init(binned::Scratch::default, |s, &piece| {
                let filtered = binned::filter_piece(&context, piece, s);
                piece_done();
                filtered
            })
            .collect()
    } else {
        pieces
            .par_iter()
            .with_max_len(1)
            .map_init(
                || Scratch::new(layers.len(), context.lane_window, params.mu),
                |s, &((y0, y1), (x0, x1))| {
                    for (layer, held) in layers.iter().zip(&mut s.stripes) {
                        let rows = (y0.saturating_sub(reach), (y1 + reach).min(ht));
                        let columns = (x0.saturating_sub(reach), (x1 + reach).min(w));
                        held.fill(layer, w, rows, columns);
                    }
                    let mut piece = vec![[0.0f32; 3]; (y1 - y0) * (x1 - x0)];
                    for y in (y0..y1).step_by(LANES / BLOCK_COLUMNS) {
                        for bx in (x0..x1).step_by(BLOCK_COLUMNS) {
                            let mut out = [[0.0f32; 3]; LANES];
                            filter_pixels(&context, (bx, y), y1, s, &mut out);
                            for (t, v) in out.iter().enumerate() {
                                let Some(p) = context.pixel((bx, y), y1, t) else {
                                    continue;
                                };
                                let (px, py) = (p % w, p / w);
                                piece[(py - y0) * (x1 - x0) + px - x0] = *v;
                            }
                        }
                    }
                    piece_done();
                    piece
                },
            )
            .collect()
    };
    let mut image = vec![[0.0f32; 3]; w * ht];
    image
        .par_chunks_mut(w * STRIPE_ROWS)
        .zip(filtered.par_chunks(per_stripe))
        .zip(pieces.par_chunks(per_stripe))
        .for_each(|((rows, filtered), pieces)| {
            for (piece, &((y0, y1), (x0, x1))) in filtered.iter().zip(pieces) {
                for y in y0..y1 {
                    let at = (y - y0) * w;
                    rows[at + x0..at + x1]
                        .copy_from_slice(&piece[(y - y0) * (x1 - x0)..(y - y0 + 1) * (x1 - x0)]);
                }
            }
        });
    // The image is the filtered layers plus what the camera sees emitted.
    if with_emission {
        image
            .par_iter_mut()
            .zip(emission)
            .for_each(|(v, e)| *v = [0, 1, 2].map(|ch| v[ch] + e[ch]));
    }
    Ok(image)
}

/// What stays the same over the whole image.
struct Context<'a> {
    layers: &'a [Layer<'a>],
    size: (usize, usize),
    half: usize,
    poisson: &'a PoissonFilter,
    geometry: &'a Geometry<'a>,
    lane_window: &'a LaneWindow,
    sample_count: &'a [u32],
    /// Each pixel's f̂_s over its samples of every layer (`layer::f_s_over_layers`).
    f_s_pixel: &'a [f32],
    mixing: Mixing,
    /// r of the patch test (`patches`), 0 for the test between the two pixels alone.
    patch_radius: usize,
    /// Every pixel's patch, with `patch_radius` > 0 (`Geometry::patch_exclusions`).
    patch_exclusions: &'a [u32],
    instructions: Instructions,
}

impl Context<'_> {
    /// The pixel of lane t in the block at (x0, y), if it is in the image above row
    /// `y_end`.
    fn pixel(&self, (x0, y): (usize, usize), y_end: usize, t: usize) -> Option<usize> {
        let (dx, dy) = self.lane_window.lane_offset(t);
        let (x, y) = (x0 + dx, y + dy);
        (x < self.size.0 && y < y_end).then(|| y * self.size.0 + x)
    }
}

/// Filters the block of four pixels at (x0, y) (lane t at (x0, y) +
/// `lane_window.lane_offset(t)`; lanes outside the image or at or below row `y_end`
/// are left 0), every layer summed, into `out`.
fn filter_pixels(
    context: &Context,
    (x0, y): (usize, usize),
    y_end: usize,
    s: &mut Scratch,
    out: &mut [[f32; 3]; LANES],
) {
    let Context {
        layers,
        size: (w, ht),
        half,
        poisson,
        geometry,
        lane_window,
        sample_count,
        f_s_pixel,
        mixing,
        patch_radius,
        patch_exclusions,
        instructions,
    } = *context;
    let lane_row = lane_window.row;
    let pixel = |t: usize| context.pixel((x0, y), y_end, t);
    // The windows' geometry weights, shared by every layer.
    geometry.lane_window((x0, y), (w, ht), lane_window, &mut s.lane_geometry);
    for (l, layer) in layers.iter().enumerate() {
        for (t, target) in s.targets.iter_mut().enumerate() {
            let f_s_other_layers = pixel(t).map_or(0.0, |p| f_s_pixel[p]);
            target.start(layer, pixel(t), f_s_other_layers, poisson);
        }
        s.lanes.set(std::array::from_fn(|t| &s.targets[t].bands));
        let caps = f32x4::new(std::array::from_fn(|t| s.targets[t].f_s_cap));
        let held = &s.stripes[l];
        let in_table = s.targets.iter().all(|t| t.in_table)
            && (held.max_pixel_count as usize) < poisson.table().1;
        // The consistent mixing uses no weight table, so one copy serves it.
        let gather_row = match (mixing == Mixing::Consistent, in_table) {
            (true, _) => gather::gather_row::<true, true>,
            (false, true) => gather::gather_row::<true, false>,
            (false, false) => gather::gather_row::<false, false>,
        };
        // The columns and rows the four windows cover together.
        let (cx0, cx1) = (
            x0.saturating_sub(half),
            (x0 + lane_row - half - 1).min(w - 1),
        );
        let rows = (
            y.saturating_sub(half),
            (y + lane_window.rows - half).min(ht),
        );
        if patch_radius > 0 {
            let block = patches::Block {
                held,
                exclusions: patch_exclusions,
                size: (w, ht),
                radius: patch_radius,
                columns: (cx0, cx1),
                rows,
                first: (x0 as isize - half as isize, y as isize - half as isize),
                row: lane_row,
                geometry: &s.lane_geometry,
                pixels: std::array::from_fn(pixel),
                caps,
            };
            let (lanes, targets) = (&s.lanes, &mut s.targets);
            patches::gather_block(instructions, lanes, targets, &block, &mut s.patches);
        } else {
            for qy in rows.0..rows.1 {
                let dy = qy + half - y;
                let row = held.row(qy, cx0, cx1);
                let weights = gather::RowWeights {
                    geometry: &s.lane_geometry[dy * lane_row..(dy + 1) * lane_row],
                    first_column: x0 as isize - half as isize,
                    caps,
                };
                let (lanes, targets) = (&s.lanes, &mut s.targets);
                let slots = (&mut s.slots, &mut s.several, &mut s.omega);
                gather_row(instructions, lanes, targets, poisson, row, weights, slots);
            }
        }
        for (t, out) in out.iter_mut().enumerate() {
            let Some(p) = pixel(t) else { continue };
            let v = s.targets[t]
                .finish(mixing)
                .unwrap_or_else(|| layer.path_traced(p, sample_count[p]));
            for ch in 0..3 {
                out[ch] += v[ch];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::layer::BLACK;
    use super::*;
    use crate::geometry::GeometryParams;
    use piaf_format::{luminance, random_capture};

    /// p's bands: [lo, hi], N_p, Σ R̂ and Σ Î of each.
    type Band = ([f32; 2], u32, [f32; 3], [f32; 3]);

    /// Algorithm 2 as this module reads it (p's bands, gaps, runs per window pixel and
    /// slot), one pixel at a time, in f64, without SIMD, stripes or lanes.
    fn reference(capture: &Capture, params: &FilterParams) -> Vec<[f32; 3]> {
        let h = capture.header();
        let (w, ht) = (h.width as usize, h.height as usize);
        let max_count = capture.sample_count().iter().copied().max().unwrap_or(0);
        let poisson = PoissonFilter::new(max_count);
        let geometry = Geometry::of(capture, params.geometry);
        let (mu, half) = (params.mu, (params.window_px / 2) as i32);
        let lit = |i: [f32; 3], t: [f32; 3]| luminance([i[0] * t[0], i[1] * t[1], i[2] * t[2]]);
        let f_s = |r: f32, l: f32| if l > BLACK { r / l } else { 0.0 };
        let add = |a: &mut [f32; 3], b: [f32; 3]| (0..3).for_each(|ch| a[ch] += b[ch]);
        let neighbours = neighbour_weights(&geometry, (w, ht));
        let all_layers: Vec<Layer> = (0..h.n_layers())
            .map(|l| Layer::of(capture, l, &neighbours, params.window_px))
            .collect();
        let mut image = vec![[0.0f32; 3]; w * ht];
        for (p, out) in image.iter_mut().enumerate() {
            let (x, y) = ((p % w) as i32, (p / w) as i32);
            let mut sum = capture.emission()[p].map(f64::from);
            for l in 0..h.n_layers() {
                let clusters = capture.layer_clusters(l);
                let texture = capture.texture_of_layer(l);
                let t_p = texture[p];
                let mut bands: Vec<Band> = Vec::new();
                for c in clusters
                    .of(p)
                    .iter()
                    .filter(|c| !c.is_outlier() && c.n_samples() > 0)
                {
                    if bands.len() == bands::MAX_BANDS {
                        let last = bands.last_mut().unwrap();
                        last.0[1] = c.max;
                        last.1 += c.n_samples();
                        add(&mut last.2, c.radiance);
                        add(&mut last.3, c.irradiance);
                    } else {
                        bands.push(([c.min, c.max], c.n_samples(), c.radiance, c.irradiance));
                    }
                }
                let (mut all_r, mut all_i) = ([0.0f32; 3], [0.0f32; 3]);
                for b in &bands {
                    add(&mut all_r, b.2);
                    add(&mut all_i, b.3);
                }
                let f_s_all = f_s(luminance(all_r), lit(all_i, t_p));
                let f_s_other_layers = f_s_over_layers(&all_layers, p);
                let cap = if f_s_all > 0.0 {
                    f_s_all
                } else if f_s_other_layers > 0.0 {
                    f_s_other_layers
                } else {
                    f32::INFINITY
                };
                let wide = |k: usize| (bands[k].0[0] * (1.0 - mu), bands[k].0[1] * (1.0 + mu));
                // The band of greatest widened overlap, ties to the greatest overlap
                // without widening (negative when apart), then the first; else the gap.
                let slot_of = |a: f32, b: f32| {
                    let below = (0..bands.len()).filter(|&k| wide(k).1 < a).count();
                    let score = |k: usize| {
                        let (lo, hi) = wide(k);
                        let raw = b.min(bands[k].0[1]) - a.max(bands[k].0[0]);
                        (b.min(hi) - a.max(lo), raw)
                    };
                    (0..bands.len())
                        .filter(|&k| wide(k).0 <= b && wide(k).1 >= a)
                        .reduce(|best, k| if score(k) > score(best) { k } else { best })
                        .map_or(2 * below, |k| 2 * k + 1)
                };
                let n_slots = 2 * bands.len() + 1;
                // Each slot's Σ N and Σ lum Î over the patch around pixel `centre`: the
                // pixels of the square of radius r, in the image, whose texture is not
                // black and whose geometry weight to the centre (no spatial term) is
                // at least PATCH_GEOMETRY, the centre itself whatever its geometry.
                let radius = params.patch_radius_used() as i32;
                let patch = |centre: usize| {
                    // (centre's counts, patch's counts, centre's Σ lum Î, patch's).
                    let mut sums = [(); 4].map(|_| vec![0.0f64; n_slots]);
                    let (cx, cy) = ((centre % w) as i32, (centre / w) as i32);
                    for ey in -radius..=radius {
                        for ex in -radius..=radius {
                            let (qx, qy) = (cx + ex, cy + ey);
                            if qx < 0 || qy < 0 || qx >= w as i32 || qy >= ht as i32 {
                                continue;
                            }
                            let q = qy as usize * w + qx as usize;
                            let matches = q == centre
                                || geometry.weight(centre, q, 0, 0)
                                    >= crate::geometry::PATCH_GEOMETRY;
                            if luminance(texture[q]) <= BLACK || !matches {
                                continue;
                            }
                            for c in clusters
                                .of(q)
                                .iter()
                                .filter(|c| !c.is_outlier() && c.n_samples() > 0)
                            {
                                let slot = slot_of(c.min, c.max);
                                let (n, l) = (c.n_samples() as f64, luminance(c.irradiance) as f64);
                                if q == centre {
                                    sums[0][slot] += n;
                                    sums[2][slot] += l;
                                }
                                sums[1][slot] += n;
                                sums[3][slot] += l;
                            }
                        }
                    }
                    let [a, b, c, d] = sums;
                    (a, b, c, d)
                };
                let (mut num, mut den) = (vec![[0.0f64; 3]; n_slots], vec![0.0f64; n_slots]);
                let consistent = params.mixing == Mixing::Consistent;
                // The window's Σ W·f·Î per slot (f = 1 in p's bands), before T_p.
                let mut window = vec![[0.0f64; 3]; n_slots];
                let n_p_all: f64 = bands.iter().map(|b| b.1 as f64).sum();
                for dy in -half..=half {
                    for dx in -half..=half {
                        let (qx, qy) = (x + dx, y + dy);
                        let outside = qx < 0 || qy < 0 || qx >= w as i32 || qy >= ht as i32;
                        if (dx, dy) == (0, 0) || outside {
                            continue;
                        }
                        let q = qy as usize * w + qx as usize;
                        if luminance(texture[q]) <= BLACK {
                            continue;
                        }
                        let g = geometry.weight(p, q, dx, dy) as f64;
                        // (slot, Σ Î, N, lum Σ R̂, lum Σ Î·T_q) per run of q's clusters,
                        // and per cluster (the consistent mixing weighs clusters).
                        let mut runs: Vec<(usize, [f32; 3], u32, f32, f32)> = Vec::new();
                        let mut each = Vec::new();
                        for c in clusters
                            .of(q)
                            .iter()
                            .filter(|c| !c.is_outlier() && c.n_samples() > 0)
                        {
                            let slot = slot_of(c.min, c.max);
                            let (r, t) = (luminance(c.radiance), lit(c.irradiance, texture[q]));
                            each.push((slot, c.irradiance, c.n_samples(), r, t));
                            match runs.last_mut() {
                                Some(run) if run.0 == slot => {
                                    add(&mut run.1, c.irradiance);
                                    (run.2, run.3, run.4) =
                                        (run.2 + c.n_samples(), run.3 + r, run.4 + t);
                                }
                                _ => runs.push((slot, c.irradiance, c.n_samples(), r, t)),
                            }
                        }
                        let n_p_of =
                            |slot: usize| if slot % 2 == 1 { bands[slot / 2].1 } else { 0 };
                        // χ² over the slots either pixel has samples in, its degrees of
                        // freedom, and ω.
                        let mut chi2 = n_p_all;
                        let mut dof = bands.len();
                        for &(slot, irradiance, n, _, _) in &runs {
                            let (a, b) = (n_p_of(slot) as f64, n as f64);
                            chi2 += (a - b) * (a - b) / (a + b) - a;
                            dof += 1;
                            if a > 0.0 {
                                // The mean test of a band both pixels have samples in.
                                let band = &bands[slot / 2];
                                let m_p = luminance(band.3) as f64 / a;
                                let m_c = luminance(irradiance) as f64 / b;
                                let (lo, hi) = (band.0[0] as f64, band.0[1] as f64);
                                let spread = (mu as f64 * m_p).powi(2) / 3.0;
                                let var = ((hi - lo).powi(2) / 12.0).max(spread);
                                if var > 0.0 {
                                    let t2 = (m_p - m_c).powi(2) / var * a * b / (a + b);
                                    chi2 += (t2 - gather::MEAN_TEST_SLACK as f64).max(0.0);
                                }
                            }
                        }
                        let mut x = chi2.max(0.0) / (2.0 * (dof as f64 - 1.0).max(1.0));
                        if radius > 0 {
                            // The patch test: the same terms between the two patches'
                            // sums, their rings weighed by w, over every slot either
                            // has samples in; the larger of that exponent and the one
                            // with w = 0, the two pixels' own (of their non-black
                            // clusters).
                            let (pc, qc) = (patch(p), patch(q));
                            let exponent = |w: f64| {
                                // Ñ = centre + w·ring and V = centre + w²·ring of a slot.
                                let pooled = |centre: &[f64], whole: &[f64], slot: usize| {
                                    let ring = whole[slot] - centre[slot];
                                    (centre[slot] + w * ring, centre[slot] + w * w * ring)
                                };
                                let (mut chi2, mut dof) = (0.0, 0);
                                for slot in 0..n_slots {
                                    let (a, var_a) = pooled(&pc.0, &pc.1, slot);
                                    let (b, var_b) = pooled(&qc.0, &qc.1, slot);
                                    if a + b > 0.0 {
                                        chi2 += (a - b) * (a - b) / (var_a + var_b);
                                        dof += 1;
                                    }
                                    if slot % 2 == 1 && a > 0.0 && b > 0.0 {
                                        let (lum_a, _) = pooled(&pc.2, &pc.3, slot);
                                        let (lum_b, _) = pooled(&qc.2, &qc.3, slot);
                                        let band = &bands[slot / 2];
                                        let m_own = luminance(band.3) as f64 / band.1 as f64;
                                        let (lo, hi) = (band.0[0] as f64, band.0[1] as f64);
                                        let spread = (mu as f64 * m_own).powi(2) / 3.0;
                                        let var = ((hi - lo).powi(2) / 12.0).max(spread);
                                        let t2 = (lum_a / a - lum_b / b).powi(2)
                                            / var
                                            / (var_a / (a * a) + var_b / (b * b));
                                        chi2 += (t2 - gather::MEAN_TEST_SLACK as f64).max(0.0);
                                        dof += 1;
                                    }
                                }
                                chi2.max(0.0) / (2.0 * (dof as f64 - 1.0).max(1.0))
                            };
                            let w = (patches::RING_SAMPLES as f64 / n_p_all.max(1.0)).min(1.0);
                            x = exponent(w).max(exponent(0.0));
                        }
                        // In f32, 0 past e^-87 and below f32's normal range, as the
                        // filter's ω.
                        let omega = if x <= 87.0 {
                            g as f32 * (-x).exp() as f32
                        } else {
                            0.0
                        };
                        let omega = if omega >= f32::MIN_POSITIVE {
                            omega as f64
                        } else {
                            0.0
                        };
                        let weighed = if consistent { each } else { runs };
                        for (slot, irradiance, n, r, t) in weighed {
                            let n_p = n_p_of(slot);
                            let weight = if consistent {
                                omega
                            } else {
                                g * poisson.weight(n_p, n) as f64
                            };
                            // Eqn. 13 with the bounded f̂_s of the neighbour in gaps
                            // (p's own f̂_s in its bands, below).
                            let f = if n_p > 0 {
                                1.0
                            } else {
                                f_s(r, t).min(cap) as f64
                            };
                            for ch in 0..3 {
                                window[slot][ch] += weight * f * irradiance[ch] as f64;
                            }
                            den[slot] += weight * n as f64;
                        }
                    }
                }
                for (slot, w) in window.iter().enumerate() {
                    let mut w = *w;
                    let mut f = 1.0;
                    if slot % 2 == 1 {
                        let b = &bands[slot / 2];
                        f = f_s(luminance(b.2), lit(b.3, t_p)) as f64;
                        // The colour of p's own irradiance in the band, shrunk toward the
                        // window's (consistent mixing only).
                        if consistent && den[slot] > 0.0 {
                            let prior = target::COLOUR_PRIOR as f64;
                            let c = [0, 1, 2].map(|ch| b.3[ch] as f64 + prior * w[ch] / den[slot]);
                            let l = luminance(w.map(|v| v as f32)) as f64;
                            let l_c = luminance(c.map(|v| v as f32)) as f64;
                            if l_c > 0.0 {
                                w = c.map(|v| l * v / l_c);
                            }
                        }
                        (0..3).for_each(|ch| num[slot][ch] += b.2[ch] as f64);
                        den[slot] += b.1 as f64;
                    }
                    let t_pooled = all_layers[l].pooled_texture[p];
                    for ch in 0..3 {
                        num[slot][ch] += f * w[ch] * t_pooled[ch] as f64;
                    }
                }
                let total: f64 = den.iter().sum();
                // The filter's window sums are f32: a window whose weights all lie below
                // f32's normal range (random normals and depths, thousands of samples)
                // gives it nothing, and p falls back to its path-traced value.
                let v = if total >= f32::MIN_POSITIVE as f64 {
                    [0, 1, 2].map(|ch| num.iter().map(|n| n[ch]).sum::<f64>() / total)
                } else {
                    let spp = capture.sample_count()[p].max(1) as f64;
                    let raw = |ch: usize| {
                        clusters
                            .of(p)
                            .iter()
                            .filter(|c| !c.is_outlier())
                            .map(|c| c.radiance[ch] as f64)
                            .sum::<f64>()
                    };
                    [0, 1, 2].map(|ch| raw(ch) / spp)
                };
                (0..3).for_each(|ch| sum[ch] += v[ch]);
            }
            *out = sum.map(|v| v as f32);
        }
        image
    }

    /// A random capture of 3 layers and up to 4 clusters a pixel layer at 16 spp, and
    /// the paper's parameters with a `window`-pixel window.
    fn random_case(width: u32, height: u32, window: u32, seed: u64) -> (Capture, FilterParams) {
        random_case_at(width, height, window, 16, seed)
    }

    /// [`random_case`] at `spp` samples per pixel.
    fn random_case_at(
        width: u32,
        height: u32,
        window: u32,
        spp: u32,
        seed: u64,
    ) -> (Capture, FilterParams) {
        let mut data = random_capture(width, height, 3, 4, spp, seed);
        // Coloured irradiance (random_capture's is grey), of unchanged luminance, so that
        // the colour of a band matters.
        let tints = [[1.6, 0.8, 0.9], [0.5, 1.2, 1.1], [1.0, 0.9, 2.2]];
        for (i, c) in data.clusters.iter_mut().enumerate() {
            let tint = tints[i % 3];
            let scale = luminance(tint);
            for (ch, t) in tint.iter().enumerate() {
                c.irradiance[ch] *= t / scale;
                c.radiance[ch] *= t / scale;
            }
        }
        let params = FilterParams {
            window_px: window,
            geometry: GeometryParams::default_for_window(window),
            ..FilterParams::paper()
        };
        (Capture::from_data(&data).unwrap(), params)
    }

    /// Blocks of four target pixels, one per SIMD lane, stripes, parts of their columns
    /// and run sums give what one pixel at a time gives: for sizes that leave partial
    /// blocks (also at the end of a stripe), windows that reach past the image and across
    /// the parts of a stripe, two stripes, one pixel wide, a 1×1 window, and counts past
    /// the weight table.
    #[test]
    fn four_pixels_at_a_time_agree_with_one_at_a_time() {
        // Seed 9: a pixel with no band of its own in a layer whose window's weights are
        // all subnormal in f32.
        let cases = [
            (40, 18, 5, 10),
            (40, 18, 5, 9),
            (9, 7, 5, 1),
            (6, 5, 3, 2),
            (1, 4, 3, 3),
            (13, 3, 11, 4),
            (5, 5, 1, 5),
            (7, 37, 5, 6),
            (6, 6, 5, 7),
            (8, 9, 7, 8),
        ];
        // Seed 7 at 3000 spp: counts past the weight table, weighed from ln n!, and a
        // patch's ring weighed 16 / 3000; seed 8 at 48 spp, a ring weighed about 1/3.
        let spp = |seed| match seed {
            7 => 3000,
            8 => 48,
            _ => 16,
        };
        for ((width, height, window, seed), mixing) in cases
            .into_iter()
            .flat_map(|case| [(case, Mixing::Consistent), (case, Mixing::Paper)])
        {
            let (capture, params) = random_case_at(width, height, window, spp(seed), seed);
            let params = FilterParams { mixing, ..params };
            // The patch test on the cases it can differ in (the paper's mixing has none).
            let radii = if mixing == Mixing::Consistent {
                0..=2
            } else {
                0..=0
            };
            for patch_radius in radii {
                let params = FilterParams {
                    patch_radius,
                    ..params
                };
                let fast = poisson_filter(&capture, &params).unwrap();
                let slow = reference(&capture, &params);
                for (i, (a, b)) in fast.iter().zip(&slow).enumerate() {
                    for ch in 0..3 {
                        let tolerance = 1e-4 * b[ch].abs().max(1e-3);
                        assert!(
                            (a[ch] - b[ch]).abs() <= tolerance,
                            "{width}×{height}, σ {window}, {mixing:?}, patch radius {patch_radius}, pixel {i}: {a:?} against {b:?}"
                        );
                    }
                }
            }
        }
    }

    /// The copy of the inner loop compiled for x86-64-v3 (where this CPU has it) and
    /// the baseline copy give the same image to the bit.
    #[test]
    fn every_instruction_set_gives_the_same_image() {
        for (width, height, window, seed) in [(37, 23, 11, 7), (9, 7, 5, 8)] {
            let (capture, params) = random_case(width, height, window, seed);
            let cases = [0, 1].map(|r| (r, Mixing::Consistent));
            for (patch_radius, mixing) in cases.into_iter().chain([(1, Mixing::Binned)]) {
                let params = FilterParams {
                    patch_radius,
                    mixing,
                    ..params
                };
                let best = poisson_filter(&capture, &params).unwrap();
                let baseline =
                    crate::simd::with_baseline_only(|| poisson_filter(&capture, &params).unwrap());
                assert!(
                    best.iter()
                        .flatten()
                        .zip(baseline.iter().flatten())
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{width}×{height}, σ {window}, patch radius {patch_radius}, {mixing:?}"
                );
            }
        }
    }

    /// The observed filter reports every piece once, counting up to their number (one
    /// per 16 rows by half the columns), and gives the same image to the bit.
    #[test]
    fn progress_counts_every_piece_and_changes_nothing() {
        let (capture, params) = random_case(40, 37, 5, 11);
        for mixing in [Mixing::Binned, Mixing::Consistent] {
            let params = FilterParams { mixing, ..params };
            let seen = std::sync::Mutex::new(Vec::new());
            let progress = |done, total| seen.lock().unwrap().push((done, total));
            let observed = poisson_filter_observed(&capture, &params, None, Some(&progress));
            let observed = observed.unwrap();
            let plain = poisson_filter(&capture, &params).unwrap();
            assert!(
                observed
                    .iter()
                    .flatten()
                    .zip(plain.iter().flatten())
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{mixing:?}"
            );
            let mut seen = seen.into_inner().unwrap();
            seen.sort();
            // 37 rows are three stripes of 16; 40 columns two parts.
            let total = 3 * 2;
            assert_eq!(
                seen,
                (1..=total).map(|d| (d, total)).collect::<Vec<_>>(),
                "{mixing:?}"
            );
        }
    }
}
