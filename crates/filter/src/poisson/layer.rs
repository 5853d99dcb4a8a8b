//! One layer's inputs to the filter, and what its texels say: below [`BLACK`] a texel
//! carries no information about illumination, and f̂_s (Eqn. 12) is the BSDF factor a
//! cluster's luminances give. `stripe`, `target` and `gather` read these; they sit apart
//! from `mod.rs`, which uses those three, so that no file of the filter uses another that
//! uses it back.

use piaf_format::{LayerClusters, luminance};

/// Texture values at or below this carry no information about illumination.
pub(super) const BLACK: f32 = 1e-6;

/// One layer's inputs to the filter.
pub(super) struct Layer<'a> {
    pub clusters: LayerClusters<'a>,
    pub texture: &'a [[f32; 3]],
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
