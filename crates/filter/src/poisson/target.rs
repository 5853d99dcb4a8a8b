//! One target pixel layer: p's own clusters as bands (step 1, p's part), what the
//! weights of each slot need, the window's weighed sums per slot (filled by `gather`),
//! and the filtered value made of them (step 4).

use piaf_format::luminance;
use wide::f32x4;

use super::bands::{Bands, MAX_BANDS, SLOT_INDEX, SLOTS};
use super::layer::{Layer, f_s_of};
use super::weights::PoissonFilter;
use crate::params::Mixing;

pub(super) struct Target {
    pub bands: Bands,
    /// Slots in use: 2 · bands + 1.
    n_slots: usize,
    /// T_p.
    texture: [f32; 3],
    /// T_p pooled with the like texels around it (`layer::pooled_texture`), by which
    /// the window's light is multiplied.
    pooled_texture: [f32; 3],
    /// Per band: p's own Σ R̂, and p's own f̂_s (0 where p's Î · T is black).
    own_radiance: [[f32; 3]; MAX_BANDS],
    f_s_band: [f32; MAX_BANDS],
    /// Per band: p's own Σ Î.
    own_irradiance: [[f32; 3]; MAX_BANDS],
    /// Per slot: N_p, p's count in a band, 0 in a gap.
    pub n_p: [u32; SLOT_INDEX],
    /// Whether every N_p is inside the weight table.
    pub in_table: bool,
    /// p's f̂_s over all its samples, the bound of a gap's f̂_s; where p has no lit
    /// sample in the layer, its f̂_s over every layer's samples; +∞ where it has none.
    pub f_s_cap: f32,
    /// Per slot: Σ W·f·Î and Σ W·N over the window, f = 1 in p's bands (p's f̂_s is
    /// applied in `finish`) and the gap's f̂_s in gaps.
    pub window_sums: [f32x4; SLOT_INDEX],
    /// Per slot, for `gather::similarities`: [N_p, p's mean lum Î per sample in the
    /// band, 1 / the variance of one sample's, 0] (all 0 in gaps).
    pub slot_stats: [f32x4; SLOT_INDEX],
    /// Σ N_p over p's bands, as a float.
    pub n_p_all: f32,
}

impl Target {
    pub fn new(mu: f32) -> Self {
        Self {
            bands: Bands::new(mu),
            n_slots: 1,
            texture: [0.0; 3],
            pooled_texture: [0.0; 3],
            own_radiance: [[0.0; 3]; MAX_BANDS],
            f_s_band: [0.0; MAX_BANDS],
            own_irradiance: [[0.0; 3]; MAX_BANDS],
            n_p: [0; SLOT_INDEX],
            in_table: true,
            f_s_cap: f32::INFINITY,
            window_sums: [f32x4::ZERO; SLOT_INDEX],
            n_p_all: 0.0,
            slot_stats: [f32x4::ZERO; SLOT_INDEX],
        }
    }

    /// Step 1, p's part, for pixel `p` of `layer`: a band per cluster of p, or, with
    /// `None` (a lane past the image's edge), no bands. p's clusters are sorted and
    /// disjoint; past the cap (max_clusters may be up to 255) the brightest share the
    /// last band.
    pub fn start(
        &mut self,
        layer: &Layer,
        p: Option<usize>,
        f_s_other_layers: f32,
        poisson: &PoissonFilter,
    ) {
        self.bands.clear();
        let mut n_p = [0u32; SLOTS];
        self.texture = p.map_or([0.0; 3], |p| layer.texture[p]);
        self.pooled_texture = p.map_or([0.0; 3], |p| layer.pooled_texture[p]);
        let own = p.map_or(&[][..], |p| layer.clusters.of(p));
        // A cluster without samples (only in a damaged capture) carries nothing: then
        // every band holds samples.
        for c in own.iter().filter(|c| !c.is_outlier() && c.n_samples() > 0) {
            let k = self.bands.push(c.min, c.max);
            if n_p[2 * k + 1] == 0 {
                self.own_radiance[k] = [0.0; 3];
                self.own_irradiance[k] = [0.0; 3];
            }
            add(&mut self.own_radiance[k], c.radiance);
            add(&mut self.own_irradiance[k], c.irradiance);
            n_p[2 * k + 1] = n_p[2 * k + 1].saturating_add(c.n_samples());
        }
        let n_bands = self.bands.len();
        self.n_slots = 2 * n_bands + 1;
        let t_p = self.texture;
        let lit = |i: [f32; 3]| luminance([i[0] * t_p[0], i[1] * t_p[1], i[2] * t_p[2]]);
        let (mut all_r, mut all_i) = ([0.0f32; 3], [0.0f32; 3]);
        let own = self.own_radiance.iter().zip(&self.own_irradiance);
        for ((&r, &i), f_s) in own.zip(&mut self.f_s_band).take(n_bands) {
            *f_s = f_s_of(luminance(r), lit(i));
            add(&mut all_r, r);
            add(&mut all_i, i);
        }
        let f_s_p_all = f_s_of(luminance(all_r), lit(all_i));
        self.f_s_cap = if f_s_p_all > 0.0 {
            f_s_p_all
        } else if f_s_other_layers > 0.0 {
            f_s_other_layers
        } else {
            f32::INFINITY
        };
        let (_, side) = poisson.table();
        self.in_table = n_p.iter().all(|&n| (n as usize) < side);
        self.n_p[..self.n_slots].copy_from_slice(&n_p[..self.n_slots]);
        self.window_sums[..self.n_slots].fill(f32x4::ZERO);
        self.n_p_all = n_p.iter().map(|&n| n as f32).sum();
        self.slot_stats[..self.n_slots].fill(f32x4::ZERO);
        for (k, &irradiance) in self.own_irradiance.iter().enumerate().take(n_bands) {
            let slot = 2 * k + 1;
            let mean = luminance(irradiance) / n_p[slot] as f32;
            let var = self.bands.sample_variance(k, mean);
            let inv_var = if var > 0.0 { 1.0 / var } else { 0.0 };
            self.slot_stats[slot] = f32x4::new([n_p[slot] as f32, mean, inv_var, 0.0]);
        }
    }

    /// Step 4: the pixel's layer radiance from p's own samples and the window's sums;
    /// `None` where nothing usable remains (every cluster an outlier, every neighbour
    /// black).
    pub fn finish(&self, mixing: Mixing) -> Option<[f32; 3]> {
        let t_p = self.pooled_texture;
        // Σ W·R̂_cp and Σ W·N_c of a slot.
        let sums_of = |slot: usize| {
            let mut sums = self.window_sums[slot].to_array();
            let k = slot / 2;
            if slot % 2 == 1 && mixing == Mixing::Consistent {
                sums = self.with_own_colour(k, sums);
            }
            // Deviation from paper, see `gather`: in p's bands, p's own f̂_s.
            let (f_s, own) = if slot % 2 == 1 {
                let f_s = if self.n_p[slot] > 0 {
                    self.f_s_band[k]
                } else {
                    1.0
                };
                (f_s, self.own_radiance[k])
            } else {
                (1.0, [0.0; 3])
            };
            // p's own samples, weight 1, need no reconstruction.
            let num = [0, 1, 2].map(|ch| own[ch] as f64 + (sums[ch] * f_s * t_p[ch]) as f64); // Eqn. 13
            (num, self.n_p[slot] as f64 + sums[3] as f64)
        };
        let (mut total_num, mut total_den) = ([0.0f64; 3], 0.0f64);
        for slot in 0..self.n_slots {
            let (num, den) = sums_of(slot);
            for ch in 0..3 {
                total_num[ch] += num[ch];
            }
            total_den += den;
        }
        // Below f32's normal range the window's f32 sums keep a few bits at most (a
        // pixel with no band of its own among neighbours of subnormal weight): such a
        // window gives nothing, as one of weight 0 does.
        if total_den < f32::MIN_POSITIVE as f64 {
            return None;
        }
        let tau = match mixing {
            // Σ W·R̂_cp / Σ W·N_c, a weighted mean over samples (docs/filter.md); with
            // the consistent mixing W is ω, the same for all of a pixel's bands (the
            // binned mixing has its own step 4, `binned::finish`).
            Mixing::Paper | Mixing::Consistent | Mixing::Binned => {
                return Some(total_num.map(|v| (v / total_den) as f32));
            }
            Mixing::Prior(tau) => tau as f64,
        };
        let n_p_all: f64 = self.n_p[..self.n_slots].iter().map(|&c| c as f64).sum();
        let mut out = [0.0f64; 3];
        for slot in 0..self.n_slots {
            let (num, den) = sums_of(slot);
            if den <= 0.0 {
                continue;
            }
            let share = (self.n_p[slot] as f64 + tau * den / total_den) / (n_p_all + tau);
            for ch in 0..3 {
                out[ch] += share * num[ch] / den;
            }
        }
        Some(out.map(|v| v as f32))
    }
}

impl Target {
    /// The window's sums `[Σ W·Î, Σ W·N]` of p's band k with the colour of the
    /// irradiance taken from p's own samples of the band, shrunk toward the window's by a
    /// prior worth `COLOUR_PRIOR` samples: c = Σ_p Î + τ_c · (Σ W·Î / Σ W·N), and the
    /// sums keep their luminance. Luminance bands do not tell lights of different
    /// colours apart where their luminances meet (bars: coloured shadows), so a window
    /// whose band counts match p's can still hold another light's colour; p's own colour
    /// is consistent, the window's is not.
    fn with_own_colour(&self, k: usize, sums: [f32; 4]) -> [f32; 4] {
        let own = self.own_irradiance[k];
        if sums[3] <= 0.0 {
            return sums;
        }
        let c = [0, 1, 2].map(|ch| own[ch] + COLOUR_PRIOR * sums[ch] / sums[3]);
        let (l_c, l) = (luminance(c), luminance([sums[0], sums[1], sums[2]]));
        if l_c <= 0.0 {
            return sums;
        }
        [l * c[0] / l_c, l * c[1] / l_c, l * c[2] / l_c, sums[3]]
    }
}

/// τ_c of [`Target::with_own_colour`], in samples: measured on `bars` at 256² with the
/// default density (docs/filter.md, "The colour of a band"), relMSE at 16 / 64 / 256 spp
/// 0.0132 / 0.0074 / 0.0033 with 32, 0.0122 / 0.0065 / 0.0030 with 64, 0.0119 / 0.0061 /
/// 0.0027 with 128, 0.0118 / 0.0060 / 0.0026 with 256; the other scenes move by less than
/// 1 % between 32 and 256. 128 rather than more because own colour keeps coloured shadow
/// edges: FLIP at 256 spp 0.0531, 0.0536, 0.0544, 0.0555.
pub(super) const COLOUR_PRIOR: f32 = 128.0;

fn add(acc: &mut [f32; 3], v: [f32; 3]) {
    for (a, v) in acc.iter_mut().zip(v) {
        *a += v;
    }
}
