//! The illumination-aware Poisson filter (§5, Algorithm 2), per layer and pixel p, in one
//! pass over the window:
//!
//! 1. Kernel clusters: p's clusters, then every cluster of every window pixel c joins
//!    the kernel cluster it overlaps most (Eqn. 7) or starts a new one. What one window
//!    pixel gives one kernel cluster (R̂, Î, N) is summed, then weighed at once: N_p and
//!    p's f̂_s are known from the start.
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
//! The image is the sum of the filtered layers plus the emission buffer.

use piaf_format::{Capture, ClusterStatistics, LayerClusters, luminance};
use rayon::prelude::*;

use crate::geometry::Geometry;
use crate::{FilterError, FilterParams};

/// Most kernel clusters per pixel layer; past it a new band joins the nearest one.
const MAX_KERNEL_CLUSTERS: usize = 32;
/// Texture values at or below this carry no information about illumination.
const BLACK: f32 = 1e-6;

/// Counts up to this get their Poisson weights from a table.
const WEIGHT_TABLE: usize = 128;

/// ln n! for the Poisson weights: a table for small n, Stirling's series beyond; and the
/// weights themselves for counts up to `WEIGHT_TABLE`.
pub struct PoissonFilter {
    ln_factorial: Vec<f64>,
    table: Vec<f32>,
    side: usize,
}

impl PoissonFilter {
    pub fn new(max_count: u32) -> Self {
        let n = (max_count as usize).min(1 << 16) + 1;
        let mut ln_factorial = Vec::with_capacity(n);
        let mut acc = 0.0f64;
        ln_factorial.push(0.0);
        for k in 1..n {
            acc += (k as f64).ln();
            ln_factorial.push(acc);
        }
        let mut f = Self {
            ln_factorial,
            table: Vec::new(),
            side: 0,
        };
        let t = (max_count as usize).min(WEIGHT_TABLE - 1) + 1;
        let mut table = vec![0.0f32; t * t];
        for n_p in 0..t {
            for n_c in 0..t {
                table[n_p * t + n_c] = f.weight_exact(n_p as u32, n_c as u32);
            }
        }
        f.table = table;
        f.side = t;
        f
    }

    fn ln_fact(&self, n: u32) -> f64 {
        match self.ln_factorial.get(n as usize) {
            Some(&v) => v,
            None => {
                // Stirling's series; its error at n > 65536 is far below f64 resolution.
                let n = n as f64;
                n * n.ln() - n + 0.5 * (2.0 * std::f64::consts::PI * n).ln() + 1.0 / (12.0 * n)
                    - 1.0 / (360.0 * n * n * n)
            }
        }
    }

    /// Eqn. 8 normalised by its maximum: P(X = n_p | λ = n_c) / P(X = n_c | λ = n_c).
    pub fn weight(&self, n_p: u32, n_c: u32) -> f32 {
        let t = self.side;
        if (n_p as usize) < t && (n_c as usize) < t {
            return self.table[n_p as usize * t + n_c as usize];
        }
        self.weight_exact(n_p, n_c)
    }

    fn weight_exact(&self, n_p: u32, n_c: u32) -> f32 {
        if n_c == 0 {
            return if n_p == 0 { 1.0 } else { 0.0 };
        }
        let ln_w =
            (n_p as f64 - n_c as f64) * (n_c as f64).ln() - self.ln_fact(n_p) + self.ln_fact(n_c);
        ln_w.exp() as f32
    }
}

/// What one window pixel gives one slot (a band of p or a gap between them): Σ Î, the
/// luminance of Σ R̂ (for f̂_s of a gap, Eqn. 12) and the count N.
#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    irradiance: [f32; 3],
    radiance_lum: f32,
    count: u32,
}

impl Entry {
    #[inline(always)]
    fn add(&mut self, c: &ClusterStatistics) {
        for ch in 0..3 {
            self.irradiance[ch] += c.irradiance[ch];
        }
        self.radiance_lum += luminance(c.radiance);
        // Saturates: only a damaged (unverified) capture holds more than 2^31 − 1
        // samples in a pixel layer.
        self.count = self.count.saturating_add(c.n_samples());
    }
}

/// Slots per pixel layer: p's bands at odd slots 2k + 1, the gaps below, between and
/// above them at even slots 2k.
const SLOTS: usize = 2 * MAX_KERNEL_CLUSTERS + 1;

/// The kernel clusters of one target pixel layer (Algorithm 2, step 1): p's own
/// clusters as disjoint luminance bands, darkest first, with what p has in each.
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
struct Bands {
    mu: f32,
    len: usize,
    /// [lo, hi] of each band, and lo·(1 − µ), hi·(1 + µ), the widened band of Eqn. 7.
    /// All four are ascending (p's clusters are sorted and disjoint); the widened ones
    /// are padded past `len` with +∞ so that the search can count over a fixed width.
    lo: [f32; MAX_KERNEL_CLUSTERS],
    hi: [f32; MAX_KERNEL_CLUSTERS],
    wide_lo: [f32; MAX_KERNEL_CLUSTERS + 1],
    wide_hi: [f32; MAX_KERNEL_CLUSTERS + 1],
    /// p's count N_p and p's own f̂_s (0 where p has no usable samples) per band.
    n_p: [u32; MAX_KERNEL_CLUSTERS],
    f_s_p: [f32; MAX_KERNEL_CLUSTERS],
}

impl Bands {
    fn new(mu: f32) -> Self {
        Self {
            mu,
            len: 0,
            lo: [0.0; MAX_KERNEL_CLUSTERS],
            hi: [0.0; MAX_KERNEL_CLUSTERS],
            wide_lo: [f32::INFINITY; MAX_KERNEL_CLUSTERS + 1],
            wide_hi: [f32::INFINITY; MAX_KERNEL_CLUSTERS + 1],
            n_p: [0; MAX_KERNEL_CLUSTERS],
            f_s_p: [0.0; MAX_KERNEL_CLUSTERS],
        }
    }

    fn clear(&mut self) {
        self.wide_lo[..self.len].fill(f32::INFINITY);
        self.wide_hi[..self.len].fill(f32::INFINITY);
        self.len = 0;
    }

    fn len(&self) -> usize {
        self.len
    }

    /// p's next cluster, brighter than the ones before it, as a band; past the cap it
    /// widens the brightest band instead. Returns the band.
    fn push(&mut self, lo: f32, hi: f32) -> usize {
        if self.len == MAX_KERNEL_CLUSTERS {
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

    /// How many widened bands lie wholly below a, and how many start at or below b.
    #[inline(always)]
    fn count_below(&self, a: f32, b: f32) -> (usize, usize) {
        // Counted over a fixed width, without branches; 92 % of pixel layers on
        // `spheres` have at most four bands.
        #[inline(always)]
        fn count<const N: usize>(lo: &[f32], hi: &[f32], a: f32, b: f32) -> (usize, usize) {
            let (lo, hi) = (&lo[..N], &hi[..N]);
            let below: u32 = hi.iter().map(|&h| (h < a) as u32).sum();
            let started: u32 = lo.iter().map(|&l| (l <= b) as u32).sum();
            (below as usize, started as usize)
        }
        let (lo, hi) = (&self.wide_lo, &self.wide_hi);
        match self.len {
            0..=4 => count::<4>(lo, hi, a, b),
            5..=8 => count::<8>(lo, hi, a, b),
            _ => count::<MAX_KERNEL_CLUSTERS>(lo, hi, a, b),
        }
    }

    /// The slot of window cluster `c`: the band it overlaps most (Eqn. 7), else the
    /// gap it lies in.
    #[inline(always)]
    fn slot_of(&self, c: &ClusterStatistics) -> usize {
        let (a, b) = (c.min, c.max);
        // The widened bands that meet [a, b] are consecutive: after every band whose
        // widened top is below a, up to the last whose widened bottom is at or below b.
        let (start, end) = self.count_below(a, b);
        let end = end.min(self.len);
        let point = b <= a;
        if end > start + 1 {
            return self.most_overlapped(a, b, start, end);
        }
        // None (a gap, 29 % on `spheres`) or one candidate (61 %), without branches:
        // one candidate wins if it overlaps at all (a point inside the widened band
        // does, by construction of start..end); one that [a, b] only touches leaves it
        // in the gap on that side.
        let (wide_lo, wide_hi) = (self.wide_lo[start], self.wide_hi[start]);
        let overlaps = point || b.min(wide_hi) > a.max(wide_lo);
        let step = if overlaps {
            1
        } else {
            2 * (a >= wide_hi) as usize
        };
        2 * start + (end - start) * step
    }

    /// Ties in the widened share (a wide window cluster lies inside several widened
    /// bands) go to the band it overlaps most without widening. Eqn. 7's shares have the
    /// same denominator |c| for every candidate, so the intersection lengths compare
    /// alike (a one-sample c: inside or not).
    #[inline(never)]
    fn most_overlapped(&self, a: f32, b: f32, start: usize, end: usize) -> usize {
        let point = b <= a;
        let mut best = (0.0f32, 0.0f32, 2 * start + 2);
        for k in start..end {
            let (share, raw) = if point {
                (1.0, (a >= self.lo[k] && a <= self.hi[k]) as u8 as f32)
            } else {
                (
                    (b.min(self.wide_hi[k]) - a.max(self.wide_lo[k])).max(0.0),
                    (b.min(self.hi[k]) - a.max(self.lo[k])).max(0.0),
                )
            };
            if share > 0.0 && (share, raw) > (best.0, best.1) {
                best = (share, raw, 2 * k + 1);
            }
        }
        best.2
    }
}

/// Per-thread working memory, allocated once per row chunk, never per pixel.
struct Scratch {
    bands: Bands,
    /// What the current window pixel gives each slot it meets, in slot order.
    entries: [(u8, Entry); SLOTS],
    /// Per slot: Σ W·f·Î and Σ W·N over the window, f = 1 in p's bands (p's f̂_s is
    /// applied once at the end) and the gap's f̂_s in gaps.
    window_sums: [[f32; 4]; SLOTS],
    /// Per band: p's own Σ R̂ and N, which need no reconstruction.
    own_radiance: [[f32; 3]; MAX_KERNEL_CLUSTERS],
    /// The window pixels other than p with a positive W_g · W_n, and that weight.
    neighbours: Vec<(f32, u32)>,
}

impl Scratch {
    fn new(window_px: usize, mu: f32) -> Self {
        Self {
            bands: Bands::new(mu),
            entries: [(0, Entry::default()); SLOTS],
            window_sums: [[0.0; 4]; SLOTS],
            own_radiance: [[0.0; 3]; MAX_KERNEL_CLUSTERS],
            neighbours: Vec::with_capacity(window_px * window_px),
        }
    }
}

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
    let half = (win / 2) as i32;
    let mut image = vec![[0.0f32; 3]; w * ht];
    image.par_chunks_mut(w).enumerate().for_each_init(
        || Scratch::new(win, params.mu),
        |s, (y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let p = y * w + x;
                // The window's pixels and their geometry weights, shared by every layer.
                s.neighbours.clear();
                for dy in -half..=half {
                    for dx in -half..=half {
                        let (qx, qy) = (x as i32 + dx, y as i32 + dy);
                        let inside = qx >= 0 && qy >= 0 && (qx as usize) < w && (qy as usize) < ht;
                        if inside && (dx, dy) != (0, 0) {
                            let q = qy as usize * w + qx as usize;
                            let g = geometry.weight(p, q, dx, dy);
                            if g > 0.0 {
                                s.neighbours.push((g, q as u32));
                            }
                        }
                    }
                }
                let mut sum = if with_emission { emission[p] } else { [0.0; 3] };
                for layer in &layers {
                    let v = filter_pixel_layer(layer, p, s, &poisson, params.mixture_prior)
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

/// Eqn. 12 as a scalar, from lum(R̂): f̂_s = lum(R̂) / lum(Î · T); 0 where Î · T is black (no
/// information about the BSDF).
fn f_s_of(r_lum: f32, i: [f32; 3], t: [f32; 3]) -> f32 {
    let denom = luminance([i[0] * t[0], i[1] * t[1], i[2] * t[2]]);
    if denom > BLACK { r_lum / denom } else { 0.0 }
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

/// The filtered radiance of pixel `p` in one layer, in one pass over the window: p's
/// clusters make the bands, so N_p and p's f̂_s are known before any neighbour is
/// weighed. `None` where nothing usable remains (every cluster an outlier, every
/// neighbour black).
fn filter_pixel_layer(
    layer: &Layer,
    p: usize,
    s: &mut Scratch,
    poisson: &PoissonFilter,
    mixture_prior: Option<f32>,
) -> Option<[f32; 3]> {
    let bands = &mut s.bands;
    bands.clear();
    // Step 1, p's part: a band per cluster of p. p's clusters are sorted and disjoint;
    // past the cap (max_clusters may be up to 255) the brightest share the last band.
    let t_p = layer.texture[p];
    let mut own = [Entry::default(); MAX_KERNEL_CLUSTERS];
    for c in layer.clusters.of(p).iter().filter(|c| !c.is_outlier()) {
        let k = bands.push(c.min, c.max);
        if own[k].count == 0 {
            s.own_radiance[k] = [0.0; 3];
        }
        own[k].add(c);
        for (r, c) in s.own_radiance[k].iter_mut().zip(c.radiance) {
            *r += c;
        }
    }
    let n_bands = bands.len();
    let mut all = Entry::default();
    for (k, e) in own.iter().take(n_bands).enumerate() {
        bands.n_p[k] = e.count;
        bands.f_s_p[k] = f_s_of(luminance(s.own_radiance[k]), e.irradiance, t_p);
        for ch in 0..3 {
            all.irradiance[ch] += e.irradiance[ch];
        }
        all.radiance_lum += luminance(s.own_radiance[k]);
    }
    // p's f̂_s over all its samples, for gaps (0 where p has no usable sample: then the
    // neighbour's own f̂_s is used, as in the paper).
    let f_s_p_all = f_s_of(all.radiance_lum, all.irradiance, t_p);
    let n_slots = 2 * n_bands + 1;
    s.window_sums[..n_slots].fill([0.0; 4]);
    // Step 1, the window's part, and steps 2–4 as each window pixel is done.
    for &(g, q) in &s.neighbours {
        let q = q as usize;
        // A black texel has no information about illumination: no weight.
        let t_c = layer.texture[q];
        if luminance(t_c) <= BLACK {
            continue;
        }
        // What q gives each slot. q's clusters are sorted, so their slots almost
        // always ascend: a slot is nearly always the last one met or a new one.
        let entries = &mut s.entries;
        let mut n = 0;
        for c in layer.clusters.of(q).iter().filter(|c| !c.is_outlier()) {
            let slot = bands.slot_of(c) as u8;
            let at = if n > 0 && entries[n - 1].0 >= slot {
                entries[..n].iter().position(|e| e.0 == slot)
            } else {
                None
            };
            match at {
                Some(i) => entries[i].1.add(c),
                None => {
                    entries[n] = (slot, Entry::default());
                    entries[n].1.add(c);
                    n += 1;
                }
            }
        }
        for &(slot, entry) in &entries[..n] {
            let slot = slot as usize;
            // Odd slots are p's bands, even ones the gaps where p has no samples.
            let n_p = if slot % 2 == 1 {
                bands.n_p[slot / 2]
            } else {
                0
            };
            let weight = g * poisson.weight(n_p, entry.count); // Eqn. 9
            if weight <= 0.0 {
                continue;
            }
            // Eqn. 12: f̂_s = R̂ / (Î · T), a scalar (luminances).
            // Deviation from paper: Eqn. 13 takes f̂_s from the neighbour c. Where p has
            // samples in this band we take p's own f̂_s instead (applied once, at the
            // end), so that only irradiance crosses pixels: on glossy surfaces f_s
            // changes faster than the window (highlights), and the neighbour's f̂_s
            // smeared highlights into blobs (spheres at 16 spp: relMSE 3.97 with
            // f̂_s^c). On diffuse surfaces the two are the same number, 1/π.
            // Where p has no samples (a gap) we take the smaller of f̂_s^c and p's f̂_s
            // over all its samples: either alone can be a glossy peak's (a one-sample
            // highlight next to p, or p's own), and multiplying a bright band by it
            // spread fireflies over the window (spheres 64², 1 spp: relMSE 118 with
            // f̂_s^c, 0.32 with the smaller; 16 spp: 0.174 and 0.024).
            let f_s = if n_p > 0 {
                1.0
            } else {
                let f_s_c = f_s_of(entry.radiance_lum, entry.irradiance, t_c);
                if f_s_p_all > 0.0 {
                    f_s_c.min(f_s_p_all)
                } else {
                    f_s_c
                }
            };
            let sums = &mut s.window_sums[slot];
            let wf = weight * f_s;
            for ch in 0..3 {
                sums[ch] += wf * entry.irradiance[ch]; // Eqn. 13, times T_p below
            }
            sums[3] += weight * entry.count as f32;
        }
    }
    // Step 4: per slot, Σ W·R̂_cp and Σ W·N_c.
    let mut num = [[0.0f64; 3]; SLOTS];
    let mut den = [0.0f64; SLOTS];
    for slot in 0..n_slots {
        let sums = s.window_sums[slot];
        let k = slot / 2;
        let (f_s, own_r, own_n) = if slot % 2 == 1 && bands.n_p[k] > 0 {
            (bands.f_s_p[k], s.own_radiance[k], bands.n_p[k])
        } else if slot % 2 == 1 {
            (1.0, s.own_radiance[k], 0)
        } else {
            (1.0, [0.0; 3], 0)
        };
        for ch in 0..3 {
            num[slot][ch] = own_r[ch] as f64 + (sums[ch] * f_s * t_p[ch]) as f64; // Eqn. 13
        }
        den[slot] = own_n as f64 + sums[3] as f64;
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
    let n_p_all: f64 = bands.n_p[..n_bands].iter().map(|&c| c as f64).sum();
    let mut out = [0.0f64; 3];
    for slot in 0..n_slots {
        if den[slot] <= 0.0 {
            continue;
        }
        let n_p = if slot % 2 == 1 {
            bands.n_p[slot / 2] as f64
        } else {
            0.0
        };
        let share = (n_p + tau * den[slot] / total_den) / (n_p_all + tau);
        for ch in 0..3 {
            out[ch] += share * num[slot][ch] / den[slot];
        }
    }
    Some(out.map(|v| v as f32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use piaf_format::overlap;

    /// The band search agrees with Eqn. 7 as `format::overlap` computes it: a cluster
    /// goes to a band of greatest overlap, or to the gap it lies in when it overlaps
    /// none.
    #[test]
    fn a_cluster_goes_to_the_band_it_overlaps_most_or_to_its_gap() {
        let mut state = 12345u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mu = 0.5;
        for _ in 0..2000 {
            let mut bands = Bands::new(mu);
            // p's clusters: sorted and disjoint.
            let mut lo = next() * 0.1;
            for _ in 0..1 + (next() * 4.0) as usize {
                let hi = lo * (1.0 + next());
                bands.push(lo, hi);
                lo = hi * (1.1 + 3.0 * next());
            }
            for _ in 0..8 {
                let a = next() * 2.0 * lo;
                let b = if next() < 0.4 { a } else { a * (1.0 + next()) };
                let c = ClusterStatistics::from_parts([0.0; 3], [a; 3], a, b, 1, false).unwrap();
                let shares: Vec<f32> = (0..bands.len())
                    .map(|k| overlap((a, b), (bands.lo[k], bands.hi[k]), mu))
                    .collect();
                let best = shares.iter().copied().fold(0.0f32, f32::max);
                let slot = bands.slot_of(&c);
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
                    assert!(g == 0 || b >= bands.hi[g - 1] * (1.0 + mu), "gap {g}");
                    assert!(g == bands.len() || a <= bands.lo[g] * (1.0 - mu), "gap {g}");
                }
            }
        }
    }

    #[test]
    fn poisson_weight_is_one_at_equal_counts_and_falls_away() {
        let f = PoissonFilter::new(100);
        assert!((f.weight(16, 16) - 1.0).abs() < 1e-6);
        // P(15 | 16) = P(16 | 16) for integer λ.
        assert!((f.weight(15, 16) - 1.0).abs() < 1e-5);
        // Hand-worked: P(8 | 16)/P(16 | 16) = 16! / (8! · 16^8) = 2.0923e13 / 1.7317e14 = 0.12082.
        assert!(
            (f.weight(8, 16) - 0.120_82).abs() < 1e-4,
            "{}",
            f.weight(8, 16)
        );
        assert!(f.weight(0, 16) < 1e-5);
        assert_eq!(f.weight(3, 0), 0.0);
        assert_eq!(f.weight(0, 0), 1.0);
    }

    #[test]
    fn poisson_weight_is_stable_for_millions_of_samples() {
        let f = PoissonFilter::new(4_000_000);
        assert!((f.weight(3_000_000, 3_000_000) - 1.0).abs() < 1e-4);
        let w = f.weight(2_999_000, 3_000_000);
        // Near the peak the Poisson is a Gaussian of variance λ: exp(−1000²/(2·3e6)).
        assert!(
            (w - (-(1000.0f32 * 1000.0) / 6e6).exp()).abs() < 1e-3,
            "{w}"
        );
        assert!(f.weight(1_000_000, 3_000_000).is_finite());
        // Past the table, Stirling agrees with the table at its edge.
        let small = PoissonFilter::new(10);
        assert!((small.weight(70_000, 70_100) - f.weight(70_000, 70_100)).abs() < 1e-4);
    }
}
