//! The illumination-aware Poisson filter (§5, Algorithm 2), per layer and pixel p:
//!
//! 1. Kernel clusters: p's clusters, then every cluster of every window pixel c joins
//!    the first kernel cluster it overlaps (Eqn. 7) or starts a new one. Each kernel
//!    cluster K keeps, per window pixel, the radiance R̂ and count N that pixel gave it.
//! 2. W(c) = W_g(c) · W_n(c) · W_pois(c) (Eqn. 9) with the Poisson weight (Eqn. 8)
//!    W_pois(c) = P(X = N_p | λ = N_c) / P(X = N_c | λ = N_c), in log space.
//! 3. R̂_cp = Î_c · f̂_s · T_p (Eqns. 12–13): the neighbour's irradiance with p's
//!    texture (and, where p has samples in the kernel cluster, p's own f̂_s; see the
//!    deviation noted in `filter_pixel_layer`).
//! 4. The pixel's layer radiance is Σ_K Σ_c W·R̂_cp / Σ_K Σ_c W·N_c (ALGORITHM.md §4.5),
//!    a weighted mean over samples: with a 1×1 window it is the path-traced layer.
//!
//! The image is the sum of the filtered layers plus the emission buffer.

use piaf_format::{Capture, ClusterStatistics, luminance, overlap};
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

/// What one window pixel contributed to one kernel cluster: R̂, Î and N.
#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    radiance: [f32; 3],
    irradiance: [f32; 3],
    count: u32,
}

/// Per-thread working memory, allocated once per row chunk, never per pixel.
struct Scratch {
    window: usize,
    lo: Vec<f32>,
    hi: Vec<f32>,
    /// lo·(1 − µ) and hi·(1 + µ): the widened bands of Eqn. 7, in luminance order
    /// (indexed like `order`), for the search.
    wide_lo: Vec<f32>,
    wide_hi: Vec<f32>,
    mu: f32,
    /// Kernel cluster ids sorted by luminance.
    order: Vec<u8>,
    /// The kernel cluster the previous cluster joined.
    last: usize,
    /// Per (kernel cluster, window slot): what that pixel gave the kernel cluster.
    entries: Vec<Entry>,
    /// The entries in use: (kernel cluster, window slot), stored apart so that the
    /// weight loop needs no division.
    touched: Vec<(u16, u16)>,
    geometry: Vec<f32>,
    /// p's own f̂_s per kernel cluster.
    f_s_p: Vec<f32>,
    /// Which window slots hold an image pixel, and which pixel.
    pixel_of: Vec<usize>,
    in_image: Vec<bool>,
}

impl Scratch {
    fn new(window_px: usize) -> Self {
        let window = window_px * window_px;
        Self {
            window,
            lo: Vec::with_capacity(MAX_KERNEL_CLUSTERS),
            hi: Vec::with_capacity(MAX_KERNEL_CLUSTERS),
            order: Vec::with_capacity(MAX_KERNEL_CLUSTERS),
            wide_lo: Vec::with_capacity(MAX_KERNEL_CLUSTERS),
            wide_hi: Vec::with_capacity(MAX_KERNEL_CLUSTERS),
            mu: 0.5,
            last: usize::MAX,
            entries: vec![Entry::default(); MAX_KERNEL_CLUSTERS * window],
            touched: Vec::with_capacity(4 * window),
            geometry: vec![0.0; window],
            f_s_p: vec![0.0; MAX_KERNEL_CLUSTERS],
            pixel_of: vec![0; window],
            in_image: vec![false; window],
        }
    }

    fn reset(&mut self) {
        for &(k, slot) in &self.touched {
            let i = k as usize * self.window + slot as usize;
            self.entries[i] = Entry::default();
        }
        self.touched.clear();
        self.lo.clear();
        self.hi.clear();
        self.order.clear();
        self.wide_lo.clear();
        self.wide_hi.clear();
        self.last = usize::MAX;
    }

    fn add(&mut self, k: usize, slot: usize, c: &ClusterStatistics) {
        let i = k * self.window + slot;
        let e = &mut self.entries[i];
        if e.count == 0 {
            self.touched.push((k as u16, slot as u16));
        }
        for ch in 0..3 {
            e.radiance[ch] += c.radiance[ch];
            e.irradiance[ch] += c.irradiance[ch];
        }
        e.count += c.n_samples();
    }

    /// The kernel cluster `c` joins: the one it overlaps most (Eqn. 7), else a new one
    /// (or, when there are too many, the nearest).
    ///
    /// Deviation from paper: Algorithm 2 takes the first kernel cluster that overlaps at
    /// all. A neighbour's wide cluster then often joined p's narrowest band (p's first,
    /// darkest cluster), whose count is not comparable with it: a pixel with one sample in
    /// that band gave every neighbour a Poisson weight of 1e-5 and kept its own noise
    /// (a 6 % error on a smoothly lit pixel at 16 spp, against 0.3 % for its neighbours;
    /// `tests/filter.rs`, thin dark lines).
    ///
    /// Kernel clusters never overlap one another (a cluster that overlaps none starts a
    /// new one), so `order` keeps them sorted by luminance and only the few whose widened
    /// intervals can reach `c` are examined.
    fn kernel_cluster_for(&mut self, c: &ClusterStatistics, mu: f32) -> usize {
        // Fast path: a cluster inside the last one's band has found the best possible
        // match (both shares are 1, and bands are disjoint).
        let last = self.last;
        if last < self.lo.len() && self.lo[last] <= c.min && c.max <= self.hi[last] {
            return last;
        }
        let k = self.search_kernel_cluster(c, mu);
        self.last = k;
        k
    }

    fn search_kernel_cluster(&mut self, c: &ClusterStatistics, mu: f32) -> usize {
        // First kernel cluster (in luminance order) whose widened top reaches c.min.
        let start = self
            .wide_hi
            .iter()
            .position(|&hi| hi >= c.min)
            .unwrap_or(self.wide_hi.len());
        // Ties in the widened share (a wide neighbour cluster lies inside several widened
        // bands) go to the band it overlaps most without widening.
        // Eqn. 7's shares have the same denominator |c| for every candidate, so the
        // intersection lengths compare alike (a one-sample c: inside or not).
        let (a, b) = (c.min, c.max);
        let point = b <= a;
        let mut best = (0.0f32, 0.0f32, 0usize);
        for j in start..self.order.len() {
            let (wide_lo, wide_hi) = (self.wide_lo[j], self.wide_hi[j]);
            if wide_lo > b {
                break;
            }
            let k = self.order[j] as usize;
            let (lo, hi) = (self.lo[k], self.hi[k]);
            let (share, raw) = if point {
                (
                    (a >= wide_lo && a <= wide_hi) as u8 as f32,
                    (a >= lo && a <= hi) as u8 as f32,
                )
            } else {
                (
                    (b.min(wide_hi) - a.max(wide_lo)).max(0.0),
                    (b.min(hi) - a.max(lo)).max(0.0),
                )
            };
            debug_assert_eq!(share > 0.0, overlap((a, b), (lo, hi), mu) > 0.0);
            if (share, raw) > (best.0, best.1) {
                best = (share, raw, k);
            }
        }
        if best.0 > 0.0 {
            return best.2;
        }
        if self.lo.len() < MAX_KERNEL_CLUSTERS {
            return self.push_kernel_cluster(c.min, c.max);
        }
        let gap = |k: usize| (c.min - self.hi[k]).max(self.lo[k] - c.max).max(0.0);
        (0..self.lo.len()).fold(0, |best, k| if gap(k) < gap(best) { k } else { best })
    }

    /// A new kernel cluster over [lo, hi], kept in luminance order.
    fn push_kernel_cluster(&mut self, lo: f32, hi: f32) -> usize {
        let k = self.lo.len();
        self.lo.push(lo);
        self.hi.push(hi);
        let at = self.order.partition_point(|&j| self.lo[j as usize] < lo);
        self.order.insert(at, k as u8);
        self.wide_lo.insert(at, lo * (1.0 - self.mu));
        self.wide_hi.insert(at, hi * (1.0 + self.mu));
        k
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
    let win = params.window_px as usize;
    let half = (win / 2) as i32;
    let mut image = vec![[0.0f32; 3]; w * ht];
    image.par_chunks_mut(w).enumerate().for_each_init(
        || Scratch::new(win),
        |s, (y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let p = y * w + x;
                // Window slots and their geometry weights, shared by every layer.
                for dy in -half..=half {
                    for dx in -half..=half {
                        let slot = ((dy + half) as usize) * win + (dx + half) as usize;
                        let (qx, qy) = (x as i32 + dx, y as i32 + dy);
                        let inside = qx >= 0 && qy >= 0 && (qx as usize) < w && (qy as usize) < ht;
                        s.in_image[slot] = inside;
                        if inside {
                            let q = qy as usize * w + qx as usize;
                            s.pixel_of[slot] = q;
                            s.geometry[slot] = geometry.weight(p, q, dx, dy);
                        }
                    }
                }
                let mut sum = if with_emission {
                    capture.emission()[p]
                } else {
                    [0.0; 3]
                };
                for layer in layers.clone() {
                    let v = filter_pixel_layer(
                        capture,
                        layer,
                        p,
                        (win / 2) * win + win / 2,
                        s,
                        &poisson,
                        params.mu,
                    );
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

fn filter_pixel_layer(
    capture: &Capture,
    layer: usize,
    p: usize,
    p_slot: usize,
    s: &mut Scratch,
    poisson: &PoissonFilter,
    mu: f32,
) -> [f32; 3] {
    let texture = capture.texture_of_layer(layer);
    s.reset();
    s.mu = mu;
    // Step 1: kernel clusters from p's clusters, then every window pixel's.
    for c in capture
        .clusters_of(layer, p)
        .iter()
        .filter(|c| !c.is_outlier())
    {
        // p's clusters are sorted and disjoint; past the cap (max_clusters may be up to
        // 255) the brightest share the last kernel cluster.
        let k = if s.lo.len() < MAX_KERNEL_CLUSTERS {
            s.push_kernel_cluster(c.min, c.max)
        } else {
            s.hi[MAX_KERNEL_CLUSTERS - 1] = c.max;
            // Only p's clusters exist yet, pushed darkest first: the last is last in order.
            if let Some(w) = s.wide_hi.last_mut() {
                *w = c.max * (1.0 + mu);
            }
            MAX_KERNEL_CLUSTERS - 1
        };
        s.add(k, p_slot, c);
    }
    for slot in 0..s.window {
        if slot == p_slot || !s.in_image[slot] || s.geometry[slot] <= 0.0 {
            continue;
        }
        let q = s.pixel_of[slot];
        // A black texel has no information about illumination: no weight.
        if luminance(texture[q]) <= BLACK {
            continue;
        }
        for c in capture
            .clusters_of(layer, q)
            .iter()
            .filter(|c| !c.is_outlier())
        {
            let k = s.kernel_cluster_for(c, mu);
            s.add(k, slot, c);
        }
    }
    // Steps 2–4: weights, reconstruction with p's texture, normalisation over samples.
    let t_p = texture[p];
    // p's own f̂_s in each kernel cluster, computed once (NaN where p has no samples).
    for k in 0..s.lo.len() {
        let e = k * s.window + p_slot;
        let e = &s.entries[e];
        s.f_s_p[k] = if e.count > 0 {
            f_s_of(e.radiance, e.irradiance, t_p)
        } else {
            f32::NAN
        };
    }
    let (mut num, mut den) = ([0.0f64; 3], 0.0f64);
    for &(k, slot) in &s.touched {
        let (k, slot) = (k as usize, slot as usize);
        let i = k * s.window + slot;
        let entry = s.entries[i];
        let n_c = entry.count;
        let p_entry = k * s.window + p_slot;
        let n_p = s.entries[p_entry].count;
        let weight = if slot == p_slot {
            1.0
        } else {
            s.geometry[slot] * poisson.weight(n_p, n_c)
        }; // Eqn. 9
        if weight <= 0.0 {
            continue;
        }
        let r_cp = if slot == p_slot {
            entry.radiance // p's own samples need no reconstruction
        } else {
            let t_c = texture[s.pixel_of[slot]];
            let i_c = entry.irradiance;
            // Eqn. 12: f̂_s = R̂ / (Î · T), a scalar (luminances).
            // Deviation from paper: Eqn. 13 takes f̂_s from the neighbour c. Where p has
            // samples in this kernel cluster we take p's own f̂_s instead, so that only
            // irradiance crosses pixels: on glossy surfaces f_s changes faster than the
            // window (highlights), and the neighbour's f̂_s smeared highlights into blobs
            // (spheres at 16 spp: relMSE 3.97 with f̂_s^c). On diffuse surfaces the two
            // are the same number, 1/π.
            let f_s = if n_p > 0 {
                s.f_s_p[k]
            } else {
                f_s_of(entry.radiance, i_c, t_c)
            };
            [
                i_c[0] * f_s * t_p[0],
                i_c[1] * f_s * t_p[1],
                i_c[2] * f_s * t_p[2],
            ] // Eqn. 13
        };
        for ch in 0..3 {
            num[ch] += weight as f64 * r_cp[ch] as f64;
        }
        den += weight as f64 * n_c as f64;
    }
    if den > 0.0 {
        [
            (num[0] / den) as f32,
            (num[1] / den) as f32,
            (num[2] / den) as f32,
        ]
    } else {
        // Nothing usable (every cluster an outlier, every neighbour black): keep the
        // path-traced layer.
        let spp = capture.sample_count()[p].max(1) as f32;
        let mut raw = [0.0f32; 3];
        for c in capture.clusters_of(layer, p) {
            for (acc, r) in raw.iter_mut().zip(c.radiance) {
                *acc += r / spp;
            }
        }
        raw
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
