//! One layer's inputs to the filter, and what its texels say: below [`BLACK`] a texel
//! carries no information about illumination, and f̂_s (Eqn. 12) is the BSDF factor a
//! cluster's luminances give. `stripe`, `target` and `gather` read these; they sit apart
//! from `mod.rs`, which uses those three, so that no file of the filter uses another that
//! uses it back.

use piaf_format::{Capture, ClusterStatistics, LayerClusters, kept_share, luminance};
use rayon::prelude::*;

use crate::geometry::Geometry;

/// Texture values at or below this carry no information about illumination.
pub(super) const BLACK: f32 = 1e-6;

/// The prior, in samples, by which p's texture is pooled with the like texels around it
/// ([`pooled_texture`]).
pub(super) const TEXTURE_PRIOR: f32 = 2.0;
/// Width of the texture similarity weight of [`pooled_texture`] at 2 samples, on the
/// relative difference Σ|T_p − T_c| / Σ(T_p + T_c) (0 for equal texels, 1 against
/// black); at n samples it is this times √(2 / n).
pub(super) const TEXTURE_SIMILARITY: f32 = 0.4;

/// One layer's inputs to the filter.
pub(super) struct Layer<'a> {
    pub clusters: LayerClusters<'a>,
    /// The capture's keep shares (`Capture::keep_shares`), indexed like its clusters.
    pub keep_shares: Option<&'a [f32]>,
    /// T per pixel, as the capture has it: what p's own samples give f̂_s by.
    pub texture: &'a [[f32; 3]],
    /// T per pixel as the window's light is multiplied by it (Eqn. 13):
    /// [`pooled_texture`].
    pub pooled_texture: Vec<[f32; 3]>,
    /// Whether the layer holds direct light alone (its paths end at their first vertex).
    pub direct: bool,
}

impl<'a> Layer<'a> {
    /// `neighbours`: [`neighbour_weights`] of the capture's geometry (empty for a window
    /// under 3 pixels, which pools nothing).
    pub fn of(capture: &'a Capture, layer: usize, neighbours: &[[f32; 8]], window_px: u32) -> Self {
        Self {
            clusters: capture.layer_clusters(layer),
            keep_shares: capture.keep_shares(),
            texture: capture.texture_of_layer(layer),
            pooled_texture: pooled_texture(capture, layer, neighbours, window_px),
            direct: capture.header().layers[layer].last_vertex == Some(1),
        }
    }
}

/// A cluster with samples and finite values (not so only in a damaged capture).
fn is_sound(c: &ClusterStatistics) -> bool {
    c.n_samples() > 0
        && [c.min, c.max]
            .iter()
            .chain(&c.irradiance)
            .chain(&c.radiance)
            .all(|v| v.is_finite())
}

impl Layer<'_> {
    /// The clusters of pixel `p` the filter weighs: none where its texel is black (such
    /// pixels carry no information about illumination), and no outliers, clusters
    /// without samples or with a value that is not finite (only in a damaged capture).
    pub fn usable(&self, p: usize) -> impl Iterator<Item = &ClusterStatistics> {
        let lit = luminance(self.texture[p]) > BLACK;
        self.clusters
            .of(p)
            .iter()
            .filter(move |c| lit && !c.is_outlier() && is_sound(c))
    }

    /// [`Layer::usable`] with the share of its light each keeps: 1, and where noise
    /// removal kept outliers in part (`Capture::keep_shares`), those too with their
    /// share. What the binned mixing weighs: it sums each cluster's counts and light
    /// into its bins, so a cluster kept in part enters as that share of itself.
    pub fn usable_with_shares(&self, p: usize) -> impl Iterator<Item = (&ClusterStatistics, f32)> {
        let lit = luminance(self.texture[p]) > BLACK;
        let range = self.clusters.range(p);
        let shares = self.keep_shares.map(|s| &s[range]);
        self.clusters
            .of(p)
            .iter()
            .enumerate()
            .filter_map(move |(k, c)| {
                let share = kept_share(c, shares.map(|s| s[k]));
                (lit && share > 0.0 && is_sound(c)).then_some((c, share))
            })
    }

    /// The path-traced value of pixel `p` (of `spp` samples) without its outlier
    /// clusters (with the share kept of those kept in part), where the filter finds
    /// nothing to weigh: their light is noise removal's to drop, and the energy step's
    /// to spread back (counted here too, it was in the image twice:
    /// `a_pixel_of_outliers_gives_its_light_once`).
    pub fn path_traced(&self, p: usize, spp: u32) -> [f32; 3] {
        let spp = spp.max(1) as f32;
        let shares = self.keep_shares.map(|s| &s[self.clusters.range(p)]);
        let mut raw = [0.0f32; 3];
        for (k, c) in self.clusters.of(p).iter().enumerate() {
            let kept = kept_share(c, shares.map(|s| s[k]));
            if kept > 0.0 {
                for (acc, r) in raw.iter_mut().zip(c.radiance) {
                    *acc += kept * r / spp;
                }
            }
        }
        raw
    }
}

/// A pixel's eight neighbours (dx, dy), row after row.
const NEIGHBOURS: [(i32, i32); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// W_g · W_n of each pixel's eight [`NEIGHBOURS`] (0 past the image's edge): the weights
/// by which every layer's [`pooled_texture`] takes its neighbours' texels, found once for
/// all layers instead of once per layer.
pub(super) fn neighbour_weights(geometry: &Geometry, (w, ht): (usize, usize)) -> Vec<[f32; 8]> {
    let (wi, hi) = (w as i32, ht as i32);
    (0..w * ht)
        .into_par_iter()
        .map(|p| {
            let (x, y) = (p as i32 % wi, p as i32 / wi);
            NEIGHBOURS.map(|(dx, dy)| {
                let (cx, cy) = (x + dx, y + dy);
                if cx < 0 || cy < 0 || cx >= wi || cy >= hi {
                    return 0.0;
                }
                geometry.weight(p, (cy * wi + cx) as usize, dx, dy)
            })
        })
        .collect()
}

/// p's texture T_p pooled with the texels of the 3 × 3 pixels around it: (n T_p + τ T̄)
/// / (n + τ), n p's samples, τ = [`TEXTURE_PRIOR`], and T̄ the mean of the neighbours'
/// T weighed by W_g · W_n and by the texture similarity exp(−d² / 2s²), d their relative
/// difference and s = [`TEXTURE_SIMILARITY`] · √(2 / n).
///
/// T_p is the mean of f_t over p's few samples, so at low sample counts it carries the
/// pixel's sub-pixel texture noise: on `spheres` at 2 spp its luminance is 12 % off the
/// 64-spp one's and its chromaticity as far off as the filtered image's is from the
/// reference's, and Eqn. 13 multiplies all the light the window gives p by it. The
/// pooled texture trades that noise for a blur of texture edges. Sub-pixel noise makes
/// two texels of one texture differ by about 1 / √n, so s narrows with it: at 16 spp a
/// thin line of mortar (0.05 among bricks of 0.8) is pooled with its own kind only. The
/// prior's share, 2 / (n + 2) of the neighbours' at n samples, vanishes as n grows, so
/// the estimator stays consistent (docs/filter.md, "The texture pooled with its
/// neighbours'"). Black
/// texels stay black and are not pooled with; with a window narrower than 3 pixels T_p
/// stays as it is, so a 1 × 1 window still gives the path-traced layer.
pub(super) fn pooled_texture(
    capture: &Capture,
    layer: usize,
    neighbours: &[[f32; 8]],
    window_px: u32,
) -> Vec<[f32; 3]> {
    let texture = capture.texture_of_layer(layer);
    if window_px < 3 {
        return texture.to_vec();
    }
    let h = capture.header();
    let (w, ht) = (h.width as i32, h.height as i32);
    let counts = capture.sample_count();
    (0..texture.len())
        .into_par_iter()
        .map(|p| {
            let t_p = texture[p];
            if luminance(t_p) <= BLACK {
                return t_p;
            }
            let n = counts[p].max(1) as f32;
            // 2s² with s = TEXTURE_SIMILARITY · √(2 / n).
            let s2 = 4.0 * TEXTURE_SIMILARITY * TEXTURE_SIMILARITY / n;
            let (x, y) = (p as i32 % w, p as i32 / w);
            let (mut sum, mut weights) = ([0.0f32; 3], 0.0f32);
            for (k, (dx, dy)) in NEIGHBOURS.into_iter().enumerate() {
                let (cx, cy) = (x + dx, y + dy);
                if cx < 0 || cy < 0 || cx >= w || cy >= ht {
                    continue;
                }
                let c = (cy * w + cx) as usize;
                let t_c = texture[c];
                if luminance(t_c) <= BLACK || counts[c] == 0 {
                    continue;
                }
                let difference: f32 = (0..3).map(|ch| (t_p[ch] - t_c[ch]).abs()).sum();
                // Where the texels are the same (a plain surface, most of an image) the
                // factor is exactly 1: no exponential.
                let weight = if difference == 0.0 {
                    neighbours[p][k]
                } else {
                    let d = difference / (0..3).map(|ch| t_p[ch] + t_c[ch]).sum::<f32>();
                    neighbours[p][k] * (-d * d / s2).exp()
                };
                (0..3).for_each(|ch| sum[ch] += weight * t_c[ch]);
                weights += weight;
            }
            if weights <= 0.0 {
                return t_p;
            }
            let share = TEXTURE_PRIOR / (counts[p] as f32 + TEXTURE_PRIOR);
            [0, 1, 2].map(|ch| (1.0 - share) * t_p[ch] + share * sum[ch] / weights)
        })
        .collect()
}

/// Eqn. 12 as a scalar, from luminances: f̂_s = lum(R̂) / lum(Î · T); 0 where Î · T is
/// black (no information about the BSDF).
#[inline(always)]
pub(super) fn f_s_of(radiance_lum: f32, lit_lum: f32) -> f32 {
    // Without a branch: which way it goes depends on the data (measured 2.3 M
    // mispredictions in 7 M window clusters as a branch).
    let informative = (lit_lum > BLACK) as u32 as f32;
    informative * radiance_lum / lit_lum.max(BLACK)
}

/// p's f̂_s over its samples of every layer in `layers` (its non-outlier clusters): what
/// p's own samples say of its BSDF where one layer's say nothing (no lit sample in it).
/// The layers see the same first hit, so for a diffuse surface this is the same number
/// as each layer's; for a glossy one it is p's, not a neighbour's highlight.
pub(super) fn f_s_over_layers(layers: &[Layer], p: usize) -> f32 {
    let (mut radiance, mut lit) = (0.0f32, 0.0f32);
    for layer in layers {
        let (mut r, mut i) = ([0.0f32; 3], [0.0f32; 3]);
        for c in layer
            .clusters
            .of(p)
            .iter()
            .filter(|c| !c.is_outlier() && c.n_samples() > 0)
        {
            for ch in 0..3 {
                r[ch] += c.radiance[ch];
                i[ch] += c.irradiance[ch];
            }
        }
        let t = layer.texture[p];
        radiance += luminance(r);
        lit += luminance([i[0] * t[0], i[1] * t[1], i[2] * t[2]]);
    }
    f_s_of(radiance, lit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::GeometryParams;
    use piaf_format::{CaptureBuilder, CaptureHeader};

    /// A one-layer capture of a flat surface facing the camera, `spp` samples a pixel,
    /// with the texture `texture(x, y)`.
    fn flat(w: usize, h: usize, spp: u32, texture: impl Fn(usize, usize) -> [f32; 3]) -> Capture {
        let mut header = CaptureHeader::with_paper_defaults(w as u32, h as u32);
        header.layers.truncate(1);
        header.samples_per_pixel = spp;
        let mut b = CaptureBuilder::new(header);
        for p in 0..w * h {
            b.sample_count[p] = spp;
            b.depth[p] = 2.0;
            b.normal[p] = [0.0, 0.0, 1.0];
            b.texture[p] = texture(p % w, p / w);
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    fn pooled(capture: &Capture, window_px: u32) -> Vec<[f32; 3]> {
        let geometry = Geometry::of(capture, GeometryParams::default_for_window(window_px));
        let h = capture.header();
        let neighbours = neighbour_weights(&geometry, (h.width as usize, h.height as usize));
        pooled_texture(capture, 0, &neighbours, window_px)
    }

    /// A texture of 0.5 whose texels are off by ±20 % (sub-pixel noise of few samples):
    /// at 2 spp the pooled texture is at least a third closer to 0.5 on average; the
    /// prior's share falls as the samples grow, so at 10⁶ spp it is T_p to 10⁻⁵.
    #[test]
    fn the_pooled_texture_is_less_noisy_and_consistent() {
        let (w, h) = (24usize, 16usize);
        let noisy = |x: usize, y: usize| {
            let e = if (x * 7 + y * 13) % 5 < 2 { 0.2 } else { -0.2 };
            [0.5 * (1.0 + e), 0.4 * (1.0 + e), 0.3 * (1.0 + e)]
        };
        let error = |t: &[[f32; 3]]| t.iter().map(|t| (t[0] - 0.5).abs()).sum::<f32>();
        let few = flat(w, h, 2, noisy);
        let (raw, smooth) = (error(few.texture_of_layer(0)), error(&pooled(&few, 11)));
        assert!(smooth < 0.67 * raw, "{smooth} against {raw}");
        let many = flat(w, h, 1_000_000, noisy);
        for (a, b) in pooled(&many, 11).iter().zip(many.texture_of_layer(0)) {
            assert!(
                (0..3).all(|ch| (a[ch] - b[ch]).abs() < 1e-5),
                "{a:?} against {b:?}"
            );
        }
    }

    /// A window under 3 pixels keeps every texel as it is (a 1 × 1 window gives the
    /// path-traced layer); black texels stay black and pull no texel down.
    #[test]
    fn narrow_windows_and_black_texels_keep_the_texture() {
        let dotted = |x: usize, y: usize| {
            if (x + y).is_multiple_of(2) {
                [0.6; 3]
            } else {
                [0.0; 3]
            }
        };
        let capture = flat(9, 7, 2, dotted);
        assert_eq!(pooled(&capture, 1), capture.texture_of_layer(0));
        // Each lit texel's 3 × 3 neighbours are black or as lit as it is.
        assert_eq!(pooled(&capture, 11), capture.texture_of_layer(0));
    }
}
