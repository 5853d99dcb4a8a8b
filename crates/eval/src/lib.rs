//! Image error metrics against a reference. Images are linear RGB, one `[f32; 3]` per
//! pixel, of equal size.
//!
//! Conventions differ between papers; here relMSE is the mean over pixels and channels
//! of (x − r)² / (r² + ε), with ε = 0.01 by default.

#![forbid(unsafe_code)]

/// The ε of relMSE used throughout piaf's reports.
pub const REL_MSE_EPSILON: f64 = 0.01;

/// relMSE = mean over pixels and channels of (x − r)² / (r² + ε). Non-finite test
/// values count as an infinite error.
pub fn rel_mse(test: &[[f32; 3]], reference: &[[f32; 3]], epsilon: f64) -> f64 {
    assert_eq!(test.len(), reference.len(), "images of equal size");
    if test.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0f64;
    for (x, r) in test.iter().zip(reference) {
        for ch in 0..3 {
            let (x, r) = (x[ch] as f64, r[ch] as f64);
            sum += if x.is_finite() {
                (x - r) * (x - r) / (r * r + epsilon)
            } else {
                f64::INFINITY
            };
        }
    }
    sum / (3 * test.len()) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_zero_error() {
        let a = vec![[0.5, 1.0, 2.0]; 4];
        assert_eq!(rel_mse(&a, &a, REL_MSE_EPSILON), 0.0);
    }

    #[test]
    fn hand_worked_value() {
        // One pixel: x = (1, 0, 0), r = (0, 0, 0): (1 / 0.01) / 3.
        let e = rel_mse(&[[1.0, 0.0, 0.0]], &[[0.0; 3]], 0.01);
        assert!((e - 100.0 / 3.0).abs() < 1e-9);
        // x = 2r with r = 1: (1 / 1.01) per channel.
        let e = rel_mse(&[[2.0; 3]], &[[1.0; 3]], 0.01);
        assert!((e - 1.0 / 1.01).abs() < 1e-9);
        assert!(rel_mse(&[[f32::NAN; 3]], &[[1.0; 3]], 0.01).is_infinite());
    }
}
