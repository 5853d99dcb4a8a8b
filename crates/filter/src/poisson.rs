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

/// What one pixel gives one kernel cluster: sums of R̂ and Î, and the count N.
#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    radiance: [f32; 3],
    irradiance: [f32; 3],
    count: u32,
}

impl Entry {
    fn add(&mut self, c: &ClusterStatistics) {
        for ch in 0..3 {
            self.radiance[ch] += c.radiance[ch];
            self.irradiance[ch] += c.irradiance[ch];
        }
        // Saturates: only a damaged (unverified) capture holds more than 2^31 − 1
        // samples in a pixel layer.
        self.count = self.count.saturating_add(c.n_samples());
    }
}

/// The kernel clusters of one target pixel layer (Algorithm 2, step 1): disjoint
/// luminance bands, searched in luminance order, identified by creation order (p's own
/// clusters first), with what p itself has in each.
///
/// Fixed-size arrays, padded past `len` with bands at +∞, so that the search counts
/// comparisons over whole arrays without branches (measured 5 % faster than a scan).
struct KernelClusters {
    mu: f32,
    len: usize,
    /// Bands by id: [lo, hi] as created (bands do not grow as clusters join).
    lo: [f32; MAX_KERNEL_CLUSTERS],
    hi: [f32; MAX_KERNEL_CLUSTERS],
    /// By position in luminance order: the id, and lo·(1 − µ), hi·(1 + µ), the widened
    /// band of Eqn. 7.
    order: [u8; MAX_KERNEL_CLUSTERS],
    wide_lo: [f32; MAX_KERNEL_CLUSTERS],
    wide_hi: [f32; MAX_KERNEL_CLUSTERS],
    /// By id: p's count N_p and p's own f̂_s (0 where p has no samples).
    n_p: [u32; MAX_KERNEL_CLUSTERS],
    f_s_p: [f32; MAX_KERNEL_CLUSTERS],
}

impl KernelClusters {
    fn new(mu: f32) -> Self {
        Self {
            mu,
            len: 0,
            lo: [0.0; MAX_KERNEL_CLUSTERS],
            hi: [0.0; MAX_KERNEL_CLUSTERS],
            order: [0; MAX_KERNEL_CLUSTERS],
            wide_lo: [f32::INFINITY; MAX_KERNEL_CLUSTERS],
            wide_hi: [f32::INFINITY; MAX_KERNEL_CLUSTERS],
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

    /// A new kernel cluster over [lo, hi], kept in luminance order.
    fn push(&mut self, lo: f32, hi: f32) -> usize {
        let k = self.len;
        self.lo[k] = lo;
        self.hi[k] = hi;
        self.n_p[k] = 0;
        self.f_s_p[k] = 0.0;
        // Bands are disjoint, so the new one goes after every band whose widened top is
        // below its own.
        let at = self.wide_lo[..k]
            .iter()
            .take_while(|&&l| l < lo * (1.0 - self.mu))
            .count();
        self.order.copy_within(at..k, at + 1);
        self.wide_lo.copy_within(at..k, at + 1);
        self.wide_hi.copy_within(at..k, at + 1);
        self.order[at] = k as u8;
        self.wide_lo[at] = lo * (1.0 - self.mu);
        self.wide_hi[at] = hi * (1.0 + self.mu);
        self.len = k + 1;
        k
    }

    /// Widens the brightest band up to `hi` (p's clusters past the cap).
    fn extend_last(&mut self, hi: f32) {
        let last = self.len - 1;
        self.hi[last] = hi;
        // Only p's clusters exist yet, pushed darkest first: the last is last in order.
        self.wide_hi[last] = hi * (1.0 + self.mu);
    }

    /// The kernel cluster `c` of a window pixel joins: the one it overlaps most
    /// (Eqn. 7), else a new one (or, when there are too many, the nearest).
    ///
    /// Deviation from paper: Algorithm 2 takes the first kernel cluster that overlaps at
    /// all. A neighbour's wide cluster then often joined p's narrowest band (p's first,
    /// darkest cluster), whose count is not comparable with it: a pixel with one sample in
    /// that band gave every neighbour a Poisson weight of 1e-5 and kept its own noise
    /// (a 6 % error on a smoothly lit pixel at 16 spp, against 0.3 % for its neighbours;
    /// `tests/filter.rs`, thin dark lines).
    fn join(&mut self, c: &ClusterStatistics) -> usize {
        let (a, b) = (c.min, c.max);
        // Kernel clusters never overlap one another (a cluster that overlaps none starts
        // a new one), so the widened bands that meet [a, b] are consecutive in luminance
        // order: after every band whose widened top is below a, up to the last whose
        // widened bottom is at or below b. At 16 spp on `spheres`, 65 % of window
        // clusters meet one band, 29 % two, 3 % none.
        let start = count_where(&self.wide_hi, |h| h < a);
        let end = count_where(&self.wide_lo, |l| l <= b);
        // Ties in the widened share (a wide neighbour cluster lies inside several widened
        // bands) go to the band it overlaps most without widening.
        // Eqn. 7's shares have the same denominator |c| for every candidate, so the
        // intersection lengths compare alike (a one-sample c: inside or not).
        let point = b <= a;
        if end == start + 1 {
            // One candidate (65 % of window clusters): it wins if it overlaps at all.
            let (wide_lo, wide_hi) = (self.wide_lo[start], self.wide_hi[start]);
            if point || b.min(wide_hi) > a.max(wide_lo) {
                return self.order[start] as usize;
            }
        }
        let mut best = (0.0f32, 0.0f32, 0usize);
        for j in start..end {
            let (wide_lo, wide_hi) = (self.wide_lo[j], self.wide_hi[j]);
            let k = self.order[j] as usize;
            let (lo, hi) = (self.lo[k], self.hi[k]);
            let (share, raw) = if point {
                // Inside the widened band by construction of start..end.
                (1.0, (a >= lo && a <= hi) as u8 as f32)
            } else {
                (
                    (b.min(wide_hi) - a.max(wide_lo)).max(0.0),
                    (b.min(hi) - a.max(lo)).max(0.0),
                )
            };
            if (share, raw) > (best.0, best.1) {
                best = (share, raw, k);
            }
        }
        if best.0 > 0.0 {
            return best.2;
        }
        if self.len < MAX_KERNEL_CLUSTERS {
            return self.push(a, b);
        }
        let gap = |k: usize| (a - self.hi[k]).max(self.lo[k] - b).max(0.0);
        (0..self.len).fold(0, |best, k| if gap(k) < gap(best) { k } else { best })
    }
}

/// How many of `values` satisfy `pred`, counted over the whole array without branches.
#[inline(always)]
fn count_where(values: &[f32; MAX_KERNEL_CLUSTERS], pred: impl Fn(f32) -> bool) -> usize {
    values.iter().map(|&v| pred(v) as u32).sum::<u32>() as usize
}

/// Per-thread working memory, allocated once per row chunk, never per pixel.
struct Scratch {
    kernel: KernelClusters,
    /// What the current window pixel gives each kernel cluster (by id), and which ids
    /// it has touched.
    sums: [Entry; MAX_KERNEL_CLUSTERS],
    touched: Vec<u8>,
    /// Per kernel cluster: Σ W·R̂_cp and Σ W·N_c over the window.
    band_num: [[f64; 3]; MAX_KERNEL_CLUSTERS],
    band_den: [f64; MAX_KERNEL_CLUSTERS],
    /// Per window slot: W_g · W_n (0 outside the image), and the pixel it holds.
    geometry: Vec<f32>,
    pixel_of: Vec<usize>,
}

impl Scratch {
    fn new(window_px: usize, mu: f32) -> Self {
        let window = window_px * window_px;
        Self {
            kernel: KernelClusters::new(mu),
            sums: [Entry::default(); MAX_KERNEL_CLUSTERS],
            touched: Vec::with_capacity(MAX_KERNEL_CLUSTERS),
            band_num: [[0.0; 3]; MAX_KERNEL_CLUSTERS],
            band_den: [0.0; MAX_KERNEL_CLUSTERS],
            geometry: vec![0.0; window],
            pixel_of: vec![0; window],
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
    let p_slot = (win / 2) * win + win / 2;
    let mut image = vec![[0.0f32; 3]; w * ht];
    image.par_chunks_mut(w).enumerate().for_each_init(
        || Scratch::new(win, params.mu),
        |s, (y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let p = y * w + x;
                // Window slots and their geometry weights, shared by every layer.
                for dy in -half..=half {
                    for dx in -half..=half {
                        let slot = ((dy + half) as usize) * win + (dx + half) as usize;
                        let (qx, qy) = (x as i32 + dx, y as i32 + dy);
                        let inside = qx >= 0 && qy >= 0 && (qx as usize) < w && (qy as usize) < ht;
                        s.geometry[slot] = 0.0;
                        if inside {
                            let q = qy as usize * w + qx as usize;
                            s.pixel_of[slot] = q;
                            s.geometry[slot] = geometry.weight(p, q, dx, dy);
                        }
                    }
                }
                let mut sum = if with_emission { emission[p] } else { [0.0; 3] };
                for layer in &layers {
                    let v = filter_pixel_layer(layer, p, p_slot, s, &poisson, params.mixture_prior)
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

/// Eqn. 12 as a scalar: f̂_s = lum(R̂) / lum(Î · T); 0 where Î · T is black (no
/// information about the BSDF).
fn f_s_of(r: [f32; 3], i: [f32; 3], t: [f32; 3]) -> f32 {
    let denom = luminance([i[0] * t[0], i[1] * t[1], i[2] * t[2]]);
    if denom > BLACK {
        luminance(r) / denom
    } else {
        0.0
    }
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
/// clusters make the first kernel clusters, so N_p and p's f̂_s are known before any
/// neighbour is weighed. `None` where nothing usable remains (every cluster an outlier,
/// every neighbour black).
fn filter_pixel_layer(
    layer: &Layer,
    p: usize,
    p_slot: usize,
    s: &mut Scratch,
    poisson: &PoissonFilter,
    mixture_prior: Option<f32>,
) -> Option<[f32; 3]> {
    let kernel = &mut s.kernel;
    kernel.clear();
    // Σ W·R̂_cp and Σ W·N_c per kernel cluster.
    let (num, den) = (&mut s.band_num, &mut s.band_den);
    // Step 1, p's part: a kernel cluster per cluster of p. p's clusters are sorted and
    // disjoint; past the cap (max_clusters may be up to 255) the brightest share the
    // last kernel cluster.
    let t_p = layer.texture[p];
    let own = &mut s.sums;
    for c in layer.clusters.of(p).iter().filter(|c| !c.is_outlier()) {
        let k = if kernel.len() < MAX_KERNEL_CLUSTERS {
            kernel.push(c.min, c.max)
        } else {
            kernel.extend_last(c.max);
            MAX_KERNEL_CLUSTERS - 1
        };
        if own[k].count == 0 {
            num[k] = [0.0; 3];
            den[k] = 0.0;
        }
        own[k].add(c);
        // p's own samples, weight 1, need no reconstruction.
        for (n, r) in num[k].iter_mut().zip(c.radiance) {
            *n += r as f64;
        }
        den[k] += c.n_samples() as f64;
    }
    let mut all = Entry::default();
    for (k, e) in own.iter_mut().take(kernel.len()).enumerate() {
        kernel.n_p[k] = e.count;
        kernel.f_s_p[k] = f_s_of(e.radiance, e.irradiance, t_p);
        for ch in 0..3 {
            all.radiance[ch] += e.radiance[ch];
            all.irradiance[ch] += e.irradiance[ch];
        }
        *e = Entry::default();
    }
    // p's f̂_s over all its samples, for kernel clusters p has no samples in (0 where p
    // has no usable sample: then the neighbour's own f̂_s is used, as in the paper).
    let f_s_p_all = f_s_of(all.radiance, all.irradiance, t_p);
    // Step 1, the window's part, and steps 2–4 as each window pixel is done.
    for (slot, (&g, &q)) in s.geometry.iter().zip(&s.pixel_of).enumerate() {
        if slot == p_slot || g <= 0.0 {
            continue;
        }
        // A black texel has no information about illumination: no weight.
        let t_c = layer.texture[q];
        if luminance(t_c) <= BLACK {
            continue;
        }
        for c in layer.clusters.of(q).iter().filter(|c| !c.is_outlier()) {
            let before = kernel.len();
            let k = kernel.join(c);
            if k == before {
                // A new kernel cluster: nothing gathered in it yet.
                s.band_num[k] = [0.0; 3];
                s.band_den[k] = 0.0;
            }
            if s.sums[k].count == 0 {
                s.touched.push(k as u8);
            }
            s.sums[k].add(c);
        }
        for &k in &s.touched {
            let entry = std::mem::take(&mut s.sums[k as usize]);
            let n_p = kernel.n_p[k as usize];
            let weight = g * poisson.weight(n_p, entry.count); // Eqn. 9
            if weight <= 0.0 {
                continue;
            }
            // Eqn. 12: f̂_s = R̂ / (Î · T), a scalar (luminances).
            // Deviation from paper: Eqn. 13 takes f̂_s from the neighbour c. Where p has
            // samples in this kernel cluster we take p's own f̂_s instead, so that only
            // irradiance crosses pixels: on glossy surfaces f_s changes faster than the
            // window (highlights), and the neighbour's f̂_s smeared highlights into blobs
            // (spheres at 16 spp: relMSE 3.97 with f̂_s^c). On diffuse surfaces the two
            // are the same number, 1/π.
            // Where p has no samples in the kernel cluster we take the smaller of f̂_s^c
            // and p's f̂_s over all its samples: either alone can be a glossy peak's
            // (a one-sample highlight next to p, or p's own), and multiplying a bright
            // band by it spread fireflies over the window (spheres 64², 1 spp: relMSE
            // 118 with f̂_s^c, 0.32 with the smaller; 16 spp: 0.174 and 0.024).
            let f_s = if n_p > 0 {
                kernel.f_s_p[k as usize]
            } else {
                let f_s_c = f_s_of(entry.radiance, entry.irradiance, t_c);
                if f_s_p_all > 0.0 {
                    f_s_c.min(f_s_p_all)
                } else {
                    f_s_c
                }
            };
            let i_c = entry.irradiance;
            let k = k as usize;
            for ch in 0..3 {
                let r_cp = i_c[ch] * f_s * t_p[ch]; // Eqn. 13
                s.band_num[k][ch] += weight as f64 * r_cp as f64;
            }
            s.band_den[k] += weight as f64 * entry.count as f64;
        }
        s.touched.clear();
    }
    // Step 4.
    let n = kernel.len();
    let (num, den) = (&s.band_num[..n], &s.band_den[..n]);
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
    let n_p: f64 = kernel.n_p[..n].iter().map(|&c| c as f64).sum();
    let mut out = [0.0f64; 3];
    for k in 0..n {
        if den[k] <= 0.0 {
            continue;
        }
        let share = (kernel.n_p[k] as f64 + tau * den[k] / total_den) / (n_p + tau);
        for ch in 0..3 {
            out[ch] += share * num[k][ch] / den[k];
        }
    }
    Some(out.map(|v| v as f32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use piaf_format::overlap;

    /// The band search agrees with Eqn. 7 as `format::overlap` computes it: a cluster
    /// joins a band of greatest overlap, or starts a new one when it overlaps none.
    #[test]
    fn a_cluster_joins_a_band_it_overlaps_most() {
        let mut state = 12345u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let mu = 0.5;
        for _ in 0..2000 {
            let mut kernel = KernelClusters::new(mu);
            // p's clusters: sorted and disjoint.
            let mut lo = next() * 0.1;
            for _ in 0..1 + (next() * 4.0) as usize {
                let hi = lo * (1.0 + next());
                kernel.push(lo, hi);
                lo = hi * (1.1 + 3.0 * next());
            }
            for _ in 0..8 {
                let a = next() * 2.0 * lo;
                let b = if next() < 0.4 { a } else { a * (1.0 + next()) };
                let c = ClusterStatistics::from_parts([0.0; 3], [a; 3], a, b, 1, false).unwrap();
                let shares: Vec<f32> = (0..kernel.len())
                    .map(|k| overlap((a, b), (kernel.lo[k], kernel.hi[k]), mu))
                    .collect();
                let best = shares.iter().copied().fold(0.0f32, f32::max);
                let before = kernel.len();
                let k = kernel.join(&c);
                if best > 0.0 {
                    assert!(k < before, "joined a new band though one overlaps");
                    assert!(
                        (shares[k] - best).abs() <= 1e-5 * best,
                        "share {} of band {k}, best {best}",
                        shares[k]
                    );
                } else {
                    assert_eq!((k, kernel.len()), (before, before + 1), "a new band");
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
