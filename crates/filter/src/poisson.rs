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

/// What one window pixel gives one slot (a band of p or a gap between them): sums of R̂
/// and Î, and the count N.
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
    /// All four are ascending: p's clusters are sorted and disjoint.
    lo: [f32; MAX_KERNEL_CLUSTERS],
    hi: [f32; MAX_KERNEL_CLUSTERS],
    wide_lo: [f32; MAX_KERNEL_CLUSTERS],
    wide_hi: [f32; MAX_KERNEL_CLUSTERS],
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
            wide_lo: [0.0; MAX_KERNEL_CLUSTERS],
            wide_hi: [0.0; MAX_KERNEL_CLUSTERS],
            n_p: [0; MAX_KERNEL_CLUSTERS],
            f_s_p: [0.0; MAX_KERNEL_CLUSTERS],
        }
    }

    fn clear(&mut self) {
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

    /// The slot of window cluster `c`: the band it overlaps most (Eqn. 7), else the
    /// gap it lies in.
    #[inline]
    fn slot_of(&self, c: &ClusterStatistics) -> usize {
        let (a, b) = (c.min, c.max);
        // The widened bands that meet [a, b] are consecutive: after every band whose
        // widened top is below a, up to the last whose widened bottom is at or below b.
        let (wide_lo, wide_hi) = (&self.wide_lo[..self.len], &self.wide_hi[..self.len]);
        let start = wide_hi.iter().filter(|&&h| h < a).count();
        let end = wide_lo.iter().filter(|&&l| l <= b).count();
        let point = b <= a;
        if end <= start {
            return 2 * start;
        }
        if end == start + 1 {
            // One candidate: it wins if it overlaps at all (a point inside the widened
            // band does, by construction of start..end).
            if point || b.min(wide_hi[start]) > a.max(wide_lo[start]) {
                return 2 * start + 1;
            }
            // Touches its edge only: the gap on that side.
            return if a >= wide_hi[start] {
                2 * start + 2
            } else {
                2 * start
            };
        }
        // Ties in the widened share (a wide window cluster lies inside several widened
        // bands) go to the band it overlaps most without widening. Eqn. 7's shares have
        // the same denominator |c| for every candidate, so the intersection lengths
        // compare alike (a one-sample c: inside or not).
        let mut best = (0.0f32, 0.0f32, 2 * start + 2);
        for k in start..end {
            let (share, raw) = if point {
                (1.0, (a >= self.lo[k] && a <= self.hi[k]) as u8 as f32)
            } else {
                (
                    (b.min(wide_hi[k]) - a.max(wide_lo[k])).max(0.0),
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
    /// What the current window pixel gives each slot, and which slots it has touched.
    sums: [Entry; SLOTS],
    touched: Vec<u8>,
    /// Per slot: Σ W·R̂_cp and Σ W·N_c over the window.
    slot_num: [[f64; 3]; SLOTS],
    slot_den: [f64; SLOTS],
    /// Per window slot: W_g · W_n (0 outside the image), and the pixel it holds.
    geometry: Vec<f32>,
    pixel_of: Vec<usize>,
}

impl Scratch {
    fn new(window_px: usize, mu: f32) -> Self {
        let window = window_px * window_px;
        Self {
            bands: Bands::new(mu),
            sums: [Entry::default(); SLOTS],
            touched: Vec::with_capacity(SLOTS),
            slot_num: [[0.0; 3]; SLOTS],
            slot_den: [0.0; SLOTS],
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
    let p_pos = (win / 2) * win + win / 2;
    let mut image = vec![[0.0f32; 3]; w * ht];
    image.par_chunks_mut(w).enumerate().for_each_init(
        || Scratch::new(win, params.mu),
        |s, (y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let p = y * w + x;
                // Window slots and their geometry weights, shared by every layer.
                for dy in -half..=half {
                    for dx in -half..=half {
                        let pos = ((dy + half) as usize) * win + (dx + half) as usize;
                        let (qx, qy) = (x as i32 + dx, y as i32 + dy);
                        let inside = qx >= 0 && qy >= 0 && (qx as usize) < w && (qy as usize) < ht;
                        s.geometry[pos] = 0.0;
                        if inside {
                            let q = qy as usize * w + qx as usize;
                            s.pixel_of[pos] = q;
                            s.geometry[pos] = geometry.weight(p, q, dx, dy);
                        }
                    }
                }
                let mut sum = if with_emission { emission[p] } else { [0.0; 3] };
                for layer in &layers {
                    let v = filter_pixel_layer(layer, p, p_pos, s, &poisson, params.mixture_prior)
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
/// clusters make the bands, so N_p and p's f̂_s are known before any neighbour is
/// weighed. `None` where nothing usable remains (every cluster an outlier, every
/// neighbour black).
fn filter_pixel_layer(
    layer: &Layer,
    p: usize,
    p_pos: usize,
    s: &mut Scratch,
    poisson: &PoissonFilter,
    mixture_prior: Option<f32>,
) -> Option<[f32; 3]> {
    let bands = &mut s.bands;
    bands.clear();
    let (num, den) = (&mut s.slot_num, &mut s.slot_den);
    num.fill([0.0; 3]);
    den.fill(0.0);
    // Step 1, p's part: a band per cluster of p. p's clusters are sorted and disjoint;
    // past the cap (max_clusters may be up to 255) the brightest share the last band.
    let t_p = layer.texture[p];
    let own = &mut s.sums;
    for c in layer.clusters.of(p).iter().filter(|c| !c.is_outlier()) {
        let slot = 2 * bands.push(c.min, c.max) + 1;
        own[slot].add(c);
        // p's own samples, weight 1, need no reconstruction.
        for (n, r) in num[slot].iter_mut().zip(c.radiance) {
            *n += r as f64;
        }
        den[slot] += c.n_samples() as f64;
    }
    let mut all = Entry::default();
    for k in 0..bands.len() {
        let e = std::mem::take(&mut own[2 * k + 1]);
        bands.n_p[k] = e.count;
        bands.f_s_p[k] = f_s_of(e.radiance, e.irradiance, t_p);
        for ch in 0..3 {
            all.radiance[ch] += e.radiance[ch];
            all.irradiance[ch] += e.irradiance[ch];
        }
    }
    // p's f̂_s over all its samples, for gaps (0 where p has no usable sample: then the
    // neighbour's own f̂_s is used, as in the paper).
    let f_s_p_all = f_s_of(all.radiance, all.irradiance, t_p);
    // Step 1, the window's part, and steps 2–4 as each window pixel is done.
    for (pos, (&g, &q)) in s.geometry.iter().zip(&s.pixel_of).enumerate() {
        if pos == p_pos || g <= 0.0 {
            continue;
        }
        // A black texel has no information about illumination: no weight.
        let t_c = layer.texture[q];
        if luminance(t_c) <= BLACK {
            continue;
        }
        for c in layer.clusters.of(q).iter().filter(|c| !c.is_outlier()) {
            let slot = bands.slot_of(c);
            if s.sums[slot].count == 0 {
                s.touched.push(slot as u8);
            }
            s.sums[slot].add(c);
        }
        for &slot in &s.touched {
            let slot = slot as usize;
            let entry = std::mem::take(&mut s.sums[slot]);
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
            // samples in this band we take p's own f̂_s instead, so that only
            // irradiance crosses pixels: on glossy surfaces f_s changes faster than the
            // window (highlights), and the neighbour's f̂_s smeared highlights into blobs
            // (spheres at 16 spp: relMSE 3.97 with f̂_s^c). On diffuse surfaces the two
            // are the same number, 1/π.
            // Where p has no samples (a gap) we take the smaller of f̂_s^c and p's f̂_s
            // over all its samples: either alone can be a glossy peak's (a one-sample
            // highlight next to p, or p's own), and multiplying a bright band by it
            // spread fireflies over the window (spheres 64², 1 spp: relMSE 118 with
            // f̂_s^c, 0.32 with the smaller; 16 spp: 0.174 and 0.024).
            let f_s = if n_p > 0 {
                bands.f_s_p[slot / 2]
            } else {
                let f_s_c = f_s_of(entry.radiance, entry.irradiance, t_c);
                if f_s_p_all > 0.0 {
                    f_s_c.min(f_s_p_all)
                } else {
                    f_s_c
                }
            };
            let i_c = entry.irradiance;
            for ch in 0..3 {
                let r_cp = i_c[ch] * f_s * t_p[ch]; // Eqn. 13
                num[slot][ch] += weight as f64 * r_cp as f64;
            }
            den[slot] += weight as f64 * entry.count as f64;
        }
        s.touched.clear();
    }
    // Step 4.
    let n = 2 * bands.len() + 1;
    let (num, den) = (&num[..n], &den[..n]);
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
    let n_p_all: f64 = bands.n_p[..bands.len()].iter().map(|&c| c as f64).sum();
    let mut out = [0.0f64; 3];
    for slot in 0..n {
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
