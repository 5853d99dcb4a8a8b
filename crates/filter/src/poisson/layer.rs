//! One layer's inputs to the filter, and what its texels say: below [`BLACK`] a texel
//! carries no information about illumination, and f̂_s (Eqn. 12) is the BSDF factor a
//! cluster's luminances give. `stripe`, `target` and `gather` read these; they sit apart
//! from `mod.rs`, which uses those three, so that no file of the filter uses another that
//! uses it back.

use piaf_format::LayerClusters;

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
