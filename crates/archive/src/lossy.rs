//! The one lossy option of archives, `Precision::F16`: the clusters' sums and luminance
//! bounds rounded to 11 significant bits, half precision's (IEEE binary16: 10 stored
//! mantissa bits), so their low 13 mantissa bits are zero and cost nothing once coded.
//!
//! Deviation from "f16": the f32 exponent is kept. A true binary16 overflows above 65 504
//! and flushes below 6·10⁻⁸, and cluster sums are sums over up to 2³¹ samples of
//! unbounded radiance, so true f16 would turn bright clusters into infinities (which
//! break invariant 2) and dim ones into zeros. With the exponent kept the relative error
//! of every value is at most 2⁻¹¹ ≈ 4.9·10⁻⁴, whatever its size.
//!
//! Rounding is to nearest and monotone, so everything the filter relies on still holds
//! in the rounded capture: counts and outlier bits are untouched, 0 ≤ min ≤ max, and the
//! clusters of a pixel layer stay sorted and disjoint (invariants 2–4 of
//! `formats/capture.md`). Only `CLUSTERS` changes; the G-buffers and the path-traced
//! image stay exact.

use piaf_format::{CaptureData, ClusterStatistics};

/// How precisely cluster values are kept.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Precision {
    /// Every bit (the default): the archive decodes to the capture's exact bytes.
    #[default]
    Exact,
    /// Cluster sums and luminance bounds rounded to 11 significant bits (half precision's
    /// mantissa, f32's exponent range).
    F16,
}

impl Precision {
    pub fn code(self) -> u32 {
        match self {
            Precision::Exact => 0,
            Precision::F16 => 1,
        }
    }

    pub fn from_code(code: u32) -> Option<Precision> {
        match code {
            0 => Some(Precision::Exact),
            1 => Some(Precision::F16),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::Exact => "exact",
            Precision::F16 => "f16",
        }
    }
}

/// What rounding lost, recorded in the archive's prelude.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Loss {
    /// Values that changed.
    pub values_rounded: u64,
    /// The largest |rounded − exact| / |exact| over the values that changed.
    pub max_relative_error: f32,
}

/// Mantissa bits f32 stores beyond binary16's 10.
pub(crate) const DROPPED_BITS: u32 = 13;

/// `x` rounded to nearest (ties to even) at 11 significant bits; non-finite values and
/// values whose rounding would overflow f32 are kept as they are.
pub fn round_f16_mantissa(x: f32) -> f32 {
    round_dropping(x, DROPPED_BITS)
}

/// `x` rounded to nearest (ties to even) with its low `dropped` (< 23) mantissa bits
/// zero, or `x` where that overflows or `x` is not finite.
pub(crate) fn round_dropping(x: f32, dropped: u32) -> f32 {
    if !x.is_finite() || dropped == 0 {
        return x;
    }
    let bits = x.to_bits();
    let half = 1u32 << (dropped - 1);
    let lsb = (bits >> dropped) & 1;
    let mask = !((1u32 << dropped) - 1);
    // A carry out of the mantissa steps the exponent, which is the right rounding; the
    // sign bit is never reached because the largest finite exponent is caught below.
    let rounded = f32::from_bits((bits + half - 1 + lsb) & mask);
    if rounded.is_finite() { rounded } else { x }
}

/// Rounds every cluster's sums and bounds in `data`; returns what was lost.
pub fn round_clusters(data: &mut CaptureData) -> Loss {
    let mut loss = Loss::default();
    let mut round = |v: &mut f32| {
        let r = round_f16_mantissa(*v);
        if r.to_bits() != v.to_bits() {
            loss.values_rounded += 1;
            if *v != 0.0 {
                let e = ((r as f64 - *v as f64) / *v as f64).abs() as f32;
                loss.max_relative_error = loss.max_relative_error.max(e);
            }
            *v = r;
        }
    };
    for c in &mut data.clusters {
        let ClusterStatistics {
            radiance,
            irradiance,
            min,
            max,
            ..
        } = c;
        radiance.iter_mut().for_each(&mut round);
        irradiance.iter_mut().for_each(&mut round);
        round(min);
        round(max);
    }
    loss
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_keeps_eleven_significant_bits() {
        assert_eq!(round_f16_mantissa(1.0), 1.0);
        // 1 + 2⁻¹¹ is a tie between 1 and 1 + 2⁻¹⁰: to even, 1.
        assert_eq!(round_f16_mantissa(1.0 + 2f32.powi(-11)), 1.0);
        assert_eq!(
            round_f16_mantissa(1.0 + 3.0 * 2f32.powi(-11)),
            1.0 + 2.0 * 2f32.powi(-10)
        );
        assert_eq!(
            round_f16_mantissa(-1.0 - 3.0 * 2f32.powi(-11)),
            -1.0 - 2f32.powi(-9)
        );
        assert_eq!(round_f16_mantissa(0.0), 0.0);
        assert_eq!(round_f16_mantissa(f32::MAX), f32::MAX);
        assert_eq!(round_f16_mantissa(1e30).to_bits() & 0x1fff, 0);
        assert!(round_f16_mantissa(f32::NAN).is_nan());
        for i in 0..150 {
            let x = (i as f32 * 0.7311).exp2() * 1e-30;
            let r = round_f16_mantissa(x);
            assert!(((r - x) / x).abs() <= 2f32.powi(-11) * 1.0001, "{x} → {r}");
        }
    }

    #[test]
    fn rounding_is_monotone() {
        let mut prev = 0.0f32;
        for i in 0..100_000u32 {
            let x = f32::from_bits(0x3f80_0000 + i * 7);
            let r = round_f16_mantissa(x);
            assert!(r >= prev);
            prev = r;
        }
    }

    #[test]
    fn rounded_random_captures_still_verify() {
        let mut data = piaf_format::random_capture(6, 5, 3, 8, 16, 11);
        let loss = round_clusters(&mut data);
        assert!(loss.values_rounded > 0);
        assert!(loss.max_relative_error <= 2f32.powi(-11));
        data.verify().unwrap();
    }
}
