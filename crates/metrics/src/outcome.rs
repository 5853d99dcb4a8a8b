//! What the stability suite reports of an output besides its mean error: the tail of the
//! per-pixel error, how much energy it kept, and how many values are unusable.

use crate::metrics::rel_mse;

/// The `q`-quantile (0..=1) of the per-pixel relMSE (ε = `epsilon`), by the nearest rank
/// below: `q = 0.999` is the error that only 0.1 % of the pixels exceed. 0 for an empty
/// image.
pub fn rel_mse_percentile(image: &[[f32; 3]], reference: &[[f32; 3]], epsilon: f64, q: f64) -> f64 {
    let mut per_pixel: Vec<f64> = image
        .iter()
        .zip(reference)
        .map(|(x, r)| rel_mse(&[*x], &[*r], epsilon))
        .collect();
    if per_pixel.is_empty() {
        return 0.0;
    }
    per_pixel.sort_by(f64::total_cmp);
    let at = ((per_pixel.len() as f64 * q) as usize).min(per_pixel.len() - 1);
    per_pixel[at]
}

/// The mean luminance (Rec. 709) of an image.
pub fn luminance_mean(image: &[[f32; 3]]) -> f64 {
    image
        .iter()
        .map(|p| piaf_format::luminance(*p) as f64)
        .sum::<f64>()
        / image.len().max(1) as f64
}

/// The mean luminance of `image` over that of `reference`: 1 when the energy is kept.
pub fn energy_ratio(image: &[[f32; 3]], reference: &[[f32; 3]]) -> f64 {
    luminance_mean(image) / luminance_mean(reference).max(1e-12)
}

/// The count of NaN, infinite or negative channel values.
pub fn bad_values(image: &[[f32; 3]]) -> usize {
    image
        .iter()
        .flatten()
        .filter(|v| !v.is_finite() || **v < 0.0)
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_percentile_picks_the_tail_and_the_ratio_the_energy() {
        let reference = vec![[1.0f32; 3]; 1000];
        let mut image = reference.clone();
        image[7] = [3.0; 3];
        // One pixel of 1000 is off: the 99.9th percentile is it, the 99th is not.
        let e = (2.0f64 * 2.0) / 1.01;
        assert!((rel_mse_percentile(&image, &reference, 0.01, 0.999) - e).abs() < 1e-9);
        assert_eq!(rel_mse_percentile(&image, &reference, 0.01, 0.99), 0.0);
        assert!((energy_ratio(&image, &reference) - 1.002).abs() < 1e-6);
        image[8] = [f32::NAN, -1.0, 0.0];
        assert_eq!(bad_values(&image), 2);
    }
}
