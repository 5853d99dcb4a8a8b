//! The lanes the χ² tests run on (`chi2`, `binned`): `wide`'s four, or eight with AVX
//! (`F8`), each operation the one `wide` runs for four lanes, so that every lane gives
//! the same result on either.

use wide::f32x4;

/// The operations χ² needs, on four lanes or eight.
pub(super) trait Lanes: Copy + Default {
    /// Vectors of four lanes in one.
    const FOURS: usize;
    /// The first [`Lanes::FOURS`] vectors of `v` as one.
    fn load(v: &[f32x4]) -> Self;
    /// Writes the lanes over the first [`Lanes::FOURS`] vectors of `out`.
    fn store(self, out: &mut [f32x4]);
    /// The sum of the lanes.
    fn sum(self) -> f32;
    fn splat(v: f32) -> Self;
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
    fn and(self, mask: Self) -> Self;
    /// All ones where self > o, else 0.
    fn gt(self, o: Self) -> Self;
    /// `if_true` where the mask is set, `if_false` elsewhere.
    fn select(self, if_true: Self, if_false: Self) -> Self;
}

impl Lanes for f32x4 {
    const FOURS: usize = 1;
    #[inline(always)]
    fn load(v: &[f32x4]) -> Self {
        v[0]
    }
    #[inline(always)]
    fn store(self, out: &mut [f32x4]) {
        out[0] = self;
    }
    #[inline(always)]
    fn sum(self) -> f32 {
        self.reduce_add()
    }
    #[inline(always)]
    fn splat(v: f32) -> Self {
        f32x4::splat(v)
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self + o
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self - o
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self * o
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self / o
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.fast_max(o)
    }
    #[inline(always)]
    fn and(self, mask: Self) -> Self {
        self & mask
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        self.simd_gt(o)
    }
    #[inline(always)]
    fn select(self, if_true: Self, if_false: Self) -> Self {
        self.select(if_true, if_false)
    }
}

/// Eight lanes as two of `wide`'s four, for a copy of the code without AVX: each
/// operation that of [`F8`] on each half, so that both give the same result to the bit.
#[derive(Clone, Copy, Default)]
pub(super) struct F4x2([f32x4; 2]);

impl Lanes for F4x2 {
    const FOURS: usize = 2;
    #[inline(always)]
    fn load(v: &[f32x4]) -> Self {
        Self([v[0], v[1]])
    }
    #[inline(always)]
    fn store(self, out: &mut [f32x4]) {
        out[..2].copy_from_slice(&self.0);
    }
    #[inline(always)]
    fn sum(self) -> f32 {
        (self.0[0] + self.0[1]).reduce_add()
    }
    #[inline(always)]
    fn splat(v: f32) -> Self {
        Self([f32x4::splat(v); 2])
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self([self.0[0] + o.0[0], self.0[1] + o.0[1]])
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self([self.0[0] - o.0[0], self.0[1] - o.0[1]])
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Self([self.0[0] * o.0[0], self.0[1] * o.0[1]])
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        Self([self.0[0] / o.0[0], self.0[1] / o.0[1]])
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Self([self.0[0].fast_max(o.0[0]), self.0[1].fast_max(o.0[1])])
    }
    #[inline(always)]
    fn and(self, mask: Self) -> Self {
        Self([self.0[0] & mask.0[0], self.0[1] & mask.0[1]])
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        Self([self.0[0].simd_gt(o.0[0]), self.0[1].simd_gt(o.0[1])])
    }
    #[inline(always)]
    fn select(self, if_true: Self, if_false: Self) -> Self {
        Self([
            self.0[0].select(if_true.0[0], if_false.0[0]),
            self.0[1].select(if_true.0[1], if_false.0[1]),
        ])
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use avx::{F8, both, pair};

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::{
        __m128, __m256, _CMP_GT_OQ, _mm256_add_ps, _mm256_and_ps, _mm256_blendv_ps,
        _mm256_broadcast_ps, _mm256_cmp_ps, _mm256_div_ps, _mm256_max_ps, _mm256_mul_ps,
        _mm256_set1_ps, _mm256_sub_ps,
    };

    use wide::f32x4;

    use super::Lanes;

    /// Eight lanes on AVX.
    #[derive(Clone, Copy)]
    pub(in crate::poisson) struct F8(pub __m256);

    impl Default for F8 {
        #[inline(always)]
        fn default() -> Self {
            Self(bytemuck::Zeroable::zeroed())
        }
    }

    // Each operation is the one `wide` runs for four lanes (`max` keeps the second
    // operand where either is NaN, as `fast_max` does), so every lane is the same.
    //
    // SAFETY (each `unsafe` block of this module): an `F8` is made and used only inside
    // functions compiled for AVX that run only where the CPU has it (`chi2::EightLanes`,
    // the x86-64-v3 copy of `binned`); these operations are inlined into them.
    #[allow(unsafe_code)]
    impl Lanes for F8 {
        const FOURS: usize = 2;
        #[inline(always)]
        fn load(v: &[f32x4]) -> Self {
            pair(&[v[0], v[1]])
        }
        #[inline(always)]
        fn store(self, out: &mut [f32x4]) {
            let halves: [f32x4; 2] = bytemuck::cast(self.0);
            out[..2].copy_from_slice(&halves);
        }
        #[inline(always)]
        fn sum(self) -> f32 {
            let halves: [f32x4; 2] = bytemuck::cast(self.0);
            (halves[0] + halves[1]).reduce_add()
        }
        #[inline(always)]
        fn splat(v: f32) -> Self {
            Self(unsafe { _mm256_set1_ps(v) })
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            Self(unsafe { _mm256_add_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            Self(unsafe { _mm256_sub_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            Self(unsafe { _mm256_mul_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            Self(unsafe { _mm256_div_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            Self(unsafe { _mm256_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn and(self, mask: Self) -> Self {
            Self(unsafe { _mm256_and_ps(self.0, mask.0) })
        }
        #[inline(always)]
        fn gt(self, o: Self) -> Self {
            Self(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn select(self, if_true: Self, if_false: Self) -> Self {
            Self(unsafe { _mm256_blendv_ps(if_false.0, if_true.0, self.0) })
        }
    }

    /// The same value in both halves.
    #[inline(always)]
    #[allow(unsafe_code)]
    pub(in crate::poisson) fn both(v: &f32x4) -> F8 {
        // SAFETY: as for the operations above.
        F8(unsafe { _mm256_broadcast_ps(bytemuck::cast_ref::<f32x4, __m128>(v)) })
    }

    #[inline(always)]
    pub(in crate::poisson) fn pair(v: &[f32x4; 2]) -> F8 {
        F8(bytemuck::cast::<[f32x4; 2], __m256>(*v))
    }
}
