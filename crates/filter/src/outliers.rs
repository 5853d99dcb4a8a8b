//! The path-traced image without the clusters noise removal flagged as outliers: the
//! input for a denoiser that takes a plain image (OIDN in `piaf filter --method oidn`),
//! so that it gets piaf's high intensity noise removal (§4.2) in front of it. It
//! filters nothing and reads only the clusters' flags, never sets them.

use piaf_format::Capture;
use rayon::prelude::*;

/// Per pixel p: emission + Σ over layers of Σ over p's non-outlier clusters of their
/// radiance (Σ R_v), over p's sample count. With no outliers this is the path-traced
/// pixel (`capture.radiance()`) to rounding; each flagged cluster takes away exactly
/// its radiance / spp. Sums run in f64. A pixel without samples keeps its emission.
/// Non-finite values pass through as they are.
pub fn image_without_outliers(capture: &Capture) -> Vec<[f32; 3]> {
    let n_layers = capture.header().n_layers();
    let emission = capture.emission();
    let sample_count = capture.sample_count();
    (0..capture.header().n_pixels())
        .into_par_iter()
        .map(|p| {
            let mut sum = [0.0f64; 3];
            for layer in 0..n_layers {
                for c in capture.clusters_of(layer, p) {
                    if !c.is_outlier() {
                        for (s, r) in sum.iter_mut().zip(c.radiance) {
                            *s += r as f64;
                        }
                    }
                }
            }
            let inv_spp = match sample_count[p] {
                0 => 0.0,
                n => 1.0 / n as f64,
            };
            std::array::from_fn(|i| (emission[p][i] as f64 + sum[i] * inv_spp) as f32)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use piaf_format::random_capture;

    fn max_relative_difference(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(1e-6))
            .fold(0.0, f32::max)
    }

    #[test]
    fn without_outliers_it_is_the_path_traced_image() {
        let data = random_capture(16, 8, 3, 8, 12, 7);
        let mut capture = Capture::from_data(&data).unwrap();
        for c in capture.clusters_mut().unwrap() {
            c.set_outlier(false);
        }
        let image = image_without_outliers(&capture);
        let d = max_relative_difference(&image, capture.radiance());
        assert!(d < 1e-5, "largest relative difference {d}");
    }

    #[test]
    fn a_flagged_cluster_takes_away_its_radiance_over_spp() {
        let data = random_capture(16, 8, 3, 8, 12, 7);
        let mut capture = Capture::from_data(&data).unwrap();
        for c in capture.clusters_mut().unwrap() {
            c.set_outlier(false);
        }
        let before = image_without_outliers(&capture);
        // The brightest cluster of the last layer of one pixel.
        let (layer, p) = (capture.header().n_layers() - 1, 37);
        let range = capture.cluster_range(layer, p);
        assert!(!range.is_empty(), "the random capture has clusters there");
        let k = range.end - 1;
        let flagged = capture.clusters()[k];
        capture.clusters_mut().unwrap()[k].set_outlier(true);
        let after = image_without_outliers(&capture);
        let spp = capture.sample_count()[p] as f64;
        for i in 0..3 {
            let drop = before[p][i] as f64 - after[p][i] as f64;
            let expected = flagged.radiance[i] as f64 / spp;
            // f32 output: the drop is exact up to the rounding of the two pixels.
            let ulp = before[p][i].abs().max(after[p][i].abs()) as f64 * f32::EPSILON as f64;
            assert!(
                (drop - expected).abs() <= 2.0 * ulp,
                "channel {i}: dropped {drop}, expected {expected}"
            );
        }
        for q in (0..before.len()).filter(|&q| q != p) {
            assert_eq!(before[q], after[q], "pixel {q} is untouched");
        }
    }
}
