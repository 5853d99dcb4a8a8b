//! The lanes the χ² tests run on (`chi2`, `binned`): `wide`'s four, or eight with AVX
//! (`F8`), each operation the one `wide` runs for four lanes, so that every lane gives
//! the same result on either.

use wide::{f32x4, i32x4, u32x4};

/// The operations χ² needs, on four lanes or eight.
pub(super) trait Lanes: Copy + Default {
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

/// What the binned mixing needs besides (`binned`): unaligned loads, the lanes' bits
/// as 32-bit integers, and whether any lane's mask is set. Eight lanes only.
pub(super) trait LaneBits: Lanes {
    /// The first eight values of `v`, which need not be aligned.
    fn load_at(v: &[f32]) -> Self;
    /// Values `at..at + 8` of `v`, without a bounds check.
    ///
    /// # Safety
    /// `at + 8 <= v.len()`.
    #[allow(unsafe_code)]
    unsafe fn load_unchecked(v: &[f32], at: usize) -> Self;
    /// Writes the lanes over the first eight values of `out`.
    fn store_at(self, out: &mut [f32]);
    /// The first eight integers of `v`, as the lanes' bits.
    fn load_bits(v: &[u32]) -> Self;
    fn splat_bits(v: u32) -> Self;
    fn or(self, o: Self) -> Self;
    fn xor(self, o: Self) -> Self;
    /// The lanes' bits added as integers, wrapping.
    fn add_bits(self, o: Self) -> Self;
    fn sub_bits(self, o: Self) -> Self;
    fn shl_bits<const S: i32>(self) -> Self;
    fn shr_bits<const S: i32>(self) -> Self;
    /// The lanes' bits, read as signed integers, converted to floats.
    fn bits_to_float(self) -> Self;
    /// Each lane rounded to the nearest integer (ties to even), as its bits.
    fn round_to_bits(self) -> Self;
    /// All ones where the lane is at most `o`'s.
    fn le(self, o: Self) -> Self;
    /// Whether any lane has its sign bit set (a mask from [`Lanes::gt`]).
    fn any(self) -> bool;
}

impl Lanes for f32x4 {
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
    #[inline(always)]
    fn splat(v: f32) -> Self {
        Self([f32x4::splat(v); 2])
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.with(o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        self.with(o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.with(o, |a, b| a * b)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        self.with(o, |a, b| a / b)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.with(o, f32x4::fast_max)
    }
    #[inline(always)]
    fn and(self, mask: Self) -> Self {
        self.with(mask, |a, b| a & b)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self {
        self.with(o, |a, b| a.simd_gt(b))
    }
    #[inline(always)]
    fn select(self, if_true: Self, if_false: Self) -> Self {
        Self([
            self.0[0].select(if_true.0[0], if_false.0[0]),
            self.0[1].select(if_true.0[1], if_false.0[1]),
        ])
    }
}

fn bits(v: f32x4) -> u32x4 {
    bytemuck::cast(v)
}

fn float(v: u32x4) -> f32x4 {
    bytemuck::cast(v)
}

impl F4x2 {
    #[inline(always)]
    fn each(self, f: impl Fn(f32x4) -> f32x4) -> Self {
        Self([f(self.0[0]), f(self.0[1])])
    }

    #[inline(always)]
    fn with(self, o: Self, f: impl Fn(f32x4, f32x4) -> f32x4) -> Self {
        Self([f(self.0[0], o.0[0]), f(self.0[1], o.0[1])])
    }
}

impl LaneBits for F4x2 {
    #[inline(always)]
    fn load_at(v: &[f32]) -> Self {
        let v: &[f32; 8] = v[..8].try_into().unwrap();
        Self([
            f32x4::new([v[0], v[1], v[2], v[3]]),
            f32x4::new([v[4], v[5], v[6], v[7]]),
        ])
    }
    #[inline(always)]
    #[allow(unsafe_code)]
    unsafe fn load_unchecked(v: &[f32], at: usize) -> Self {
        debug_assert!(at + 8 <= v.len());
        // SAFETY: the caller keeps `at + 8` within `v`; f32x4 may be read unaligned.
        unsafe {
            let p = v.as_ptr().add(at).cast::<f32x4>();
            Self([p.read_unaligned(), p.add(1).read_unaligned()])
        }
    }
    #[inline(always)]
    fn store_at(self, out: &mut [f32]) {
        out[..4].copy_from_slice(&self.0[0].to_array());
        out[4..8].copy_from_slice(&self.0[1].to_array());
    }
    #[inline(always)]
    fn load_bits(v: &[u32]) -> Self {
        let v: &[u32; 8] = v[..8].try_into().unwrap();
        Self([
            float(u32x4::new([v[0], v[1], v[2], v[3]])),
            float(u32x4::new([v[4], v[5], v[6], v[7]])),
        ])
    }
    #[inline(always)]
    fn splat_bits(v: u32) -> Self {
        Self([float(u32x4::splat(v)); 2])
    }
    #[inline(always)]
    fn or(self, o: Self) -> Self {
        self.with(o, |a, b| a | b)
    }
    #[inline(always)]
    fn xor(self, o: Self) -> Self {
        self.with(o, |a, b| a ^ b)
    }
    #[inline(always)]
    fn add_bits(self, o: Self) -> Self {
        self.with(o, |a, b| float(bits(a) + bits(b)))
    }
    #[inline(always)]
    fn sub_bits(self, o: Self) -> Self {
        self.with(o, |a, b| float(bits(a) - bits(b)))
    }
    #[inline(always)]
    fn shl_bits<const S: i32>(self) -> Self {
        self.each(|a| float(bits(a) << S as u32))
    }
    #[inline(always)]
    fn shr_bits<const S: i32>(self) -> Self {
        self.each(|a| float(bits(a) >> S as u32))
    }
    #[inline(always)]
    fn bits_to_float(self) -> Self {
        self.each(|a| bytemuck::cast::<f32x4, i32x4>(a).round_float())
    }
    #[inline(always)]
    fn round_to_bits(self) -> Self {
        self.each(|a| bytemuck::cast(a.fast_round_int()))
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self {
        self.with(o, |a, b| a.simd_le(b))
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.0[0].any() || self.0[1].any()
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use avx::{F8, both, pair};

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::{
        __m128, __m256, _CMP_GT_OQ, _CMP_LE_OS, _mm256_add_epi32, _mm256_add_ps, _mm256_and_ps,
        _mm256_blendv_ps, _mm256_broadcast_ps, _mm256_castps_si256, _mm256_castsi256_ps,
        _mm256_cmp_ps, _mm256_cvtepi32_ps, _mm256_cvtps_epi32, _mm256_div_ps, _mm256_loadu_ps,
        _mm256_max_ps, _mm256_movemask_ps, _mm256_mul_ps, _mm256_or_ps, _mm256_set1_epi32,
        _mm256_set1_ps, _mm256_slli_epi32, _mm256_srli_epi32, _mm256_storeu_ps, _mm256_sub_epi32,
        _mm256_sub_ps, _mm256_xor_ps,
    };

    use wide::f32x4;

    use super::{LaneBits, Lanes};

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

    #[allow(unsafe_code)]
    impl LaneBits for F8 {
        #[inline(always)]
        fn load_at(v: &[f32]) -> Self {
            let v = &v[..8];
            Self(unsafe { _mm256_loadu_ps(v.as_ptr()) })
        }
        #[inline(always)]
        #[allow(unsafe_code)]
        unsafe fn load_unchecked(v: &[f32], at: usize) -> Self {
            debug_assert!(at + 8 <= v.len());
            // The caller keeps `at + 8` within `v`.
            Self(unsafe { _mm256_loadu_ps(v.as_ptr().add(at)) })
        }
        #[inline(always)]
        fn store_at(self, out: &mut [f32]) {
            let out = &mut out[..8];
            unsafe { _mm256_storeu_ps(out.as_mut_ptr(), self.0) }
        }
        #[inline(always)]
        fn load_bits(v: &[u32]) -> Self {
            let v = &v[..8];
            Self(unsafe { _mm256_loadu_ps(v.as_ptr().cast()) })
        }
        #[inline(always)]
        fn splat_bits(v: u32) -> Self {
            Self(unsafe { _mm256_castsi256_ps(_mm256_set1_epi32(v as i32)) })
        }
        #[inline(always)]
        fn or(self, o: Self) -> Self {
            Self(unsafe { _mm256_or_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn xor(self, o: Self) -> Self {
            Self(unsafe { _mm256_xor_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn add_bits(self, o: Self) -> Self {
            Self(unsafe {
                _mm256_castsi256_ps(_mm256_add_epi32(
                    _mm256_castps_si256(self.0),
                    _mm256_castps_si256(o.0),
                ))
            })
        }
        #[inline(always)]
        fn sub_bits(self, o: Self) -> Self {
            Self(unsafe {
                _mm256_castsi256_ps(_mm256_sub_epi32(
                    _mm256_castps_si256(self.0),
                    _mm256_castps_si256(o.0),
                ))
            })
        }
        #[inline(always)]
        fn shl_bits<const S: i32>(self) -> Self {
            Self(unsafe {
                _mm256_castsi256_ps(_mm256_slli_epi32::<S>(_mm256_castps_si256(self.0)))
            })
        }
        #[inline(always)]
        fn shr_bits<const S: i32>(self) -> Self {
            Self(unsafe {
                _mm256_castsi256_ps(_mm256_srli_epi32::<S>(_mm256_castps_si256(self.0)))
            })
        }
        #[inline(always)]
        fn bits_to_float(self) -> Self {
            Self(unsafe { _mm256_cvtepi32_ps(_mm256_castps_si256(self.0)) })
        }
        #[inline(always)]
        fn round_to_bits(self) -> Self {
            Self(unsafe { _mm256_castsi256_ps(_mm256_cvtps_epi32(self.0)) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            Self(unsafe { _mm256_cmp_ps::<_CMP_LE_OS>(self.0, o.0) })
        }
        #[inline(always)]
        fn any(self) -> bool {
            unsafe { _mm256_movemask_ps(self.0) != 0 }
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
