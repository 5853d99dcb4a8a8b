//! The exponent of the patch test's ω (`patches`): χ² / 2ν between p's patch and a
//! window pixel's, and between the two pixels' own samples (the test of
//! `gather::similarities`), on four lanes (one per target) or, where the CPU has AVX,
//! on eight: the two tests side by side.
//!
//! Per slot, p's patch and c's count Ñ = N_centre + w·N_ring (their ring, the patch's
//! pixels but the centre, with weight w = `ring_weight`), L̃ likewise for Σ lum Î, and
//! V = N_centre + w²·N_ring for the variance of Ñ:
//!   χ² = Σ_s (Ñ_p − Ñ_c)² / (V_p + V_c)
//!        + Σ_{p's bands both have samples in} max(0, t² − slack),
//!   t² = (L̃_p/Ñ_p − L̃_c/Ñ_c)² / (v_p (V_p/Ñ_p² + V_c/Ñ_c²)),
//! with v_p the variance of one sample's lum Î in p's band; one degree of freedom for
//! each slot either has samples in and each band both have samples in, ν = max(1,
//! degrees of freedom − 1). The pixels' test is the same with w = 0, which is what
//! lets eight lanes compute both at once: lanes 0–3 the patches' (w), lanes 4–7 the
//! pixels' (0), with the same operations in the same order as four lanes do each, so
//! that both give the same exponent to the bit (`every_instruction_set_gives_the_same_image`).
//! With w = 1 the patches' terms are those of the pixels' test for the patches'
//! summed samples.

use wide::f32x4;

use super::gather::MEAN_TEST_SLACK;
use super::lanes::Lanes;

/// p's side of one slot some cluster of the block's region lies in, for the patches'
/// test (`[0]`, with its ring's weight w) and the pixels' (`[1]`, w = 0): Ñ_p, V_p,
/// L̃_p and 1 / v_p. Laid out so that each pair is one eight-lane vector.
#[derive(Clone, Copy, Default)]
#[repr(C)]
pub(super) struct PSlot {
    count: [f32x4; 2],
    var: [f32x4; 2],
    lum: [f32x4; 2],
    inv_var: [f32x4; 2],
    /// The slot: even slots are gaps, odd slots p's bands.
    slot: usize,
}

impl PSlot {
    /// From p's centre and ring (count, Σ lum Î) in the slot.
    pub fn new(
        slot: usize,
        [centre_n, centre_l]: [f32x4; 2],
        [ring_n, ring_l]: [f32x4; 2],
        inv_var: f32x4,
        w: f32x4,
    ) -> Self {
        Self {
            count: [centre_n + w * ring_n, centre_n],
            var: [centre_n + w * w * ring_n, centre_n],
            lum: [centre_l + w * ring_l, centre_l],
            inv_var: [inv_var; 2],
            slot,
        }
    }
}

/// A window pixel's sums per slot, [counts, Σ lum Î]: of its own clusters, and of its
/// whole patch.
#[derive(Clone, Copy)]
pub(super) struct Patch<'a> {
    pub centre: [&'a [f32x4]; 2],
    pub whole: [&'a [f32x4]; 2],
}

/// The exponent of ω_c, lane by lane: the larger of the patches' χ² / 2ν and the two
/// pixels' own, over p's slots `p` (in slot order), with the patches' ring weight `w`.
#[inline(always)]
pub(super) fn exponent(p: &[PSlot], w: f32x4, c: Patch) -> f32x4 {
    let [centre_n, centre_l] = c.centre;
    let [whole_n, whole_l] = c.whole;
    let w2 = w * w;
    let (mut patches, mut pixels) = (Chi2::<f32x4>::default(), Chi2::<f32x4>::default());
    for p in p {
        let k = p.slot;
        let (c_centre, c_ring) = (centre_n[k], whole_n[k] - centre_n[k]);
        let b = c_centre + w * c_ring;
        let var_b = c_centre + w2 * c_ring;
        if k % 2 == 0 {
            patches.gap(p.count[0], b, p.var[0] + var_b);
            pixels.gap(p.count[1], c_centre, p.var[1] + c_centre);
        } else {
            let lum_b = centre_l[k] + w * (whole_l[k] - centre_l[k]);
            let (a, var_a) = (p.count[0], p.var[0]);
            patches.band([a, b], [var_a, var_b], [p.lum[0], lum_b], p.inv_var[0]);
            let pixel_counts = [p.count[1], c_centre];
            let lums = [p.lum[1], centre_l[k]];
            pixels.band(pixel_counts, pixel_counts, lums, p.inv_var[1]);
        }
    }
    patches.exponent().fast_max(pixels.exponent())
}

/// A χ² statistic and its degrees of freedom, summed slot by slot, lane by lane.
#[derive(Default)]
struct Chi2<L> {
    chi2: L,
    dof: L,
}

impl<L: Lanes> Chi2<L> {
    /// A gap's term: (a − b)² / (V_a + V_b), where either has samples.
    #[inline(always)]
    fn gap(&mut self, a: L, b: L, var: L) {
        let tiny = L::splat(f32::MIN_POSITIVE);
        let any = a.add(b).gt(L::splat(0.0));
        let d = a.sub(b);
        self.chi2 = self.chi2.add(d.mul(d).div(var.max(tiny)).and(any));
        self.dof = self.dof.add(L::splat(1.0).and(any));
    }

    /// A band's count term, and its mean test where both have samples, with one
    /// division: r = 1 / ((V_a + V_b) · M), M = V_a b² + V_b a², so that
    ///   (a − b)² / (V_a + V_b) = (a − b)² M r,
    ///   t² = (L_a/a − L_b/b)² / (v (V_a/a² + V_b/b²)) = (L_a b − L_b a)² (V_a + V_b) r / v.
    #[inline(always)]
    fn band(&mut self, [a, b]: [L; 2], [var_a, var_b]: [L; 2], [lum_a, lum_b]: [L; 2], inv_var: L) {
        let (zero, one) = (L::splat(0.0), L::splat(1.0));
        let tiny = L::splat(f32::MIN_POSITIVE);
        let slack = L::splat(MEAN_TEST_SLACK);
        let var = var_a.add(var_b);
        let shared = a.gt(zero).and(b.gt(zero));
        // Where one has no samples M = 0: the count term is then (a − b)² / V alone.
        let m = shared.select(var_a.mul(b).mul(b).add(var_b.mul(a).mul(a)), one);
        let r = one.div(var.mul(m).max(tiny));
        let any = a.add(b).gt(zero);
        let d = a.sub(b);
        self.chi2 = self.chi2.add(d.mul(d).mul(m).mul(r).and(any));
        self.dof = self.dof.add(one.and(any));
        let e = lum_a.mul(b).sub(lum_b.mul(a));
        let t2 = e.mul(e).mul(var).mul(r).mul(inv_var);
        self.chi2 = self.chi2.add(t2.sub(slack).max(zero).and(shared));
        self.dof = self.dof.add(one.and(shared));
    }

    /// χ² / 2ν, ν = max(1, degrees of freedom − 1).
    #[inline(always)]
    fn exponent(&self) -> L {
        let nu = self.dof.sub(L::splat(1.0)).max(L::splat(1.0));
        self.chi2.max(L::splat(0.0)).div(nu.add(nu))
    }
}

/// Proof that the CPU has AVX: only [`EightLanes::new`] makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(super) struct EightLanes(());

#[cfg(target_arch = "x86_64")]
impl EightLanes {
    /// Where the CPU has x86-64-v3 (which includes AVX).
    pub fn new(instructions: crate::simd::Instructions) -> Option<Self> {
        instructions.x86_64_v3().then_some(Self(()))
    }

    /// [`exponent`] on eight lanes: the same exponent to the bit.
    #[inline(always)]
    pub fn exponent(self, p: &[PSlot], w: f32x4, c: Patch) -> f32x4 {
        // SAFETY: `self` exists only where the CPU has AVX (`EightLanes::new`).
        #[allow(unsafe_code)]
        unsafe {
            avx::exponent(p, w, c)
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::{_mm256_castps256_ps128, _mm256_extractf128_ps, _mm256_set_m128};

    use wide::f32x4;

    use super::super::lanes::{F8, Lanes, both, pair};
    use super::{Chi2, PSlot, Patch};

    /// `super::exponent`, both tests at once.
    #[target_feature(enable = "avx")]
    pub(super) fn exponent(p: &[PSlot], w: f32x4, c: Patch) -> f32x4 {
        let [centre_n, centre_l] = c.centre;
        let [whole_n, whole_l] = c.whole;
        let w_both = F8(_mm256_set_m128(
            bytemuck::cast(f32x4::ZERO),
            bytemuck::cast(w),
        ));
        let w2 = w_both.mul(w_both);
        let mut tests = Chi2::<F8>::default();
        for p in p {
            let k = p.slot;
            let c_centre = both(&centre_n[k]);
            let c_ring = both(&whole_n[k]).sub(c_centre);
            let b = c_centre.add(w_both.mul(c_ring));
            let var_b = c_centre.add(w2.mul(c_ring));
            if k % 2 == 0 {
                tests.gap(pair(&p.count), b, pair(&p.var).add(var_b));
            } else {
                let c_lum = both(&centre_l[k]);
                let lum_b = c_lum.add(w_both.mul(both(&whole_l[k]).sub(c_lum)));
                let (a, var_a) = (pair(&p.count), pair(&p.var));
                tests.band(
                    [a, b],
                    [var_a, var_b],
                    [pair(&p.lum), lum_b],
                    pair(&p.inv_var),
                );
            }
        }
        let e = tests.exponent().0;
        let patches: f32x4 = bytemuck::cast(_mm256_castps256_ps128(e));
        let pixels: f32x4 = bytemuck::cast(_mm256_extractf128_ps::<1>(e));
        patches.fast_max(pixels)
    }
}
