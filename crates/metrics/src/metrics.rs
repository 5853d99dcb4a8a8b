//! relMSE, SMAPE, PSNR and SSIM (see the crate docs for the conventions).

use crate::display::{ImageRef, display};
use crate::flip::hdr_flip;

/// The ε of relMSE used throughout piaf's reports.
pub const REL_MSE_EPSILON: f64 = 0.01;
/// The ε of SMAPE.
pub const SMAPE_EPSILON: f64 = 0.01;

fn check(test: &ImageRef, reference: &ImageRef) {
    assert_eq!(
        (test.width, test.height),
        (reference.width, reference.height),
        "images of equal size"
    );
}

/// relMSE = mean over pixels and channels of (x − r)² / (r² + ε). Non-finite test
/// values count as an infinite error.
pub fn rel_mse(test: &[[f32; 3]], reference: &[[f32; 3]], epsilon: f64) -> f64 {
    assert_eq!(test.len(), reference.len(), "images of equal size");
    mean_over_channels(test, reference, |x, r| {
        (x - r) * (x - r) / (r * r + epsilon)
    })
}

/// SMAPE = mean over pixels and channels of |x − r| / (|x| + |r| + ε); non-finite test
/// values count as the worst error, 1.
pub fn smape(test: &[[f32; 3]], reference: &[[f32; 3]]) -> f64 {
    assert_eq!(test.len(), reference.len(), "images of equal size");
    mean_over_channels(test, reference, |x, r| {
        if x.is_finite() {
            (x - r).abs() / (x.abs() + r.abs() + SMAPE_EPSILON)
        } else {
            1.0
        }
    })
}

fn mean_over_channels(
    test: &[[f32; 3]],
    reference: &[[f32; 3]],
    f: impl Fn(f64, f64) -> f64,
) -> f64 {
    if test.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0f64;
    for (x, r) in test.iter().zip(reference) {
        for ch in 0..3 {
            let (x, r) = (x[ch] as f64, r[ch] as f64);
            sum += if x.is_finite() {
                f(x, r)
            } else {
                f64::INFINITY
            };
        }
    }
    sum / (3 * test.len()) as f64
}

/// PSNR in dB of the displayed images (clamped, sRGB-encoded, peak 1); +∞ when equal.
pub fn psnr(test: &[[f32; 3]], reference: &[[f32; 3]]) -> f64 {
    assert_eq!(test.len(), reference.len(), "images of equal size");
    let (t, r) = (display(test), display(reference));
    let mse = mean_over_channels(&t, &r, |x, r| (x - r) * (x - r));
    10.0 * (1.0 / mse).log10()
}

/// Mean SSIM of the displayed images' 8-bit luma (1 when equal).
pub fn ssim(test: &ImageRef, reference: &ImageRef) -> f64 {
    check(test, reference);
    let luma = |img: &ImageRef| {
        let shown = display(img.pixels);
        image::GrayImage::from_fn(img.width as u32, img.height as u32, |x, y| {
            let p = shown[y as usize * img.width + x as usize];
            let l = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
            image::Luma([(l * 255.0).round() as u8])
        })
    };
    image_compare::gray_similarity_structure(
        &image_compare::Algorithm::MSSIMSimple,
        &luma(reference),
        &luma(test),
    )
    .expect("images of equal size were checked")
    .score
}

/// Every metric of one test image against a reference.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    pub rel_mse: f64,
    pub smape: f64,
    pub psnr_db: f64,
    pub ssim: f64,
    pub flip: f64,
}

impl Metrics {
    pub fn compute(test: &ImageRef, reference: &ImageRef) -> Self {
        check(test, reference);
        Self {
            rel_mse: rel_mse(test.pixels, reference.pixels, REL_MSE_EPSILON),
            smape: smape(test.pixels, reference.pixels),
            psnr_db: psnr(test.pixels, reference.pixels),
            ssim: ssim(test, reference),
            flip: hdr_flip(test, reference).mean,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_zero_error() {
        let a: Vec<[f32; 3]> = (0..64).map(|i| [i as f32 / 64.0, 0.5, 2.0]).collect();
        let img = ImageRef::new(8, 8, &a);
        let m = Metrics::compute(&img, &img);
        assert_eq!(m.rel_mse, 0.0);
        assert_eq!(m.smape, 0.0);
        assert_eq!(m.psnr_db, f64::INFINITY);
        assert!((m.ssim - 1.0).abs() < 1e-12, "{}", m.ssim);
        assert_eq!(m.flip, 0.0);
    }

    #[test]
    fn hand_worked_values() {
        // relMSE, one pixel: x = (1, 0, 0), r = 0: (1 / 0.01) / 3; x = 2r, r = 1: 1 / 1.01.
        let e = rel_mse(&[[1.0, 0.0, 0.0]], &[[0.0; 3]], 0.01);
        assert!((e - 100.0 / 3.0).abs() < 1e-9);
        let e = rel_mse(&[[2.0; 3]], &[[1.0; 3]], 0.01);
        assert!((e - 1.0 / 1.01).abs() < 1e-9);
        assert!(rel_mse(&[[f32::NAN; 3]], &[[1.0; 3]], 0.01).is_infinite());
        // SMAPE: x = 1, r = 0 in every channel: 1 / 1.01; x = 3, r = 1: 2 / 4.01.
        assert!((smape(&[[1.0; 3]], &[[0.0; 3]]) - 1.0 / 1.01).abs() < 1e-9);
        assert!((smape(&[[3.0; 3]], &[[1.0; 3]]) - 2.0 / 4.01).abs() < 1e-9);
        // PSNR: white against black is an MSE of 1 (0 dB); half the pixels differing,
        // 0.5 (3.0103 dB). sRGB maps 0 and 1 to themselves.
        assert!(psnr(&[[1.0; 3]], &[[0.0; 3]]).abs() < 1e-5);
        let half = psnr(&[[1.0; 3], [0.0; 3]], &[[0.0; 3], [0.0; 3]]);
        assert!((half - 10.0 * 2f64.log10()).abs() < 1e-5, "{half}");
    }

    #[test]
    fn ssim_and_flip_grow_with_the_noise() {
        let (w, h) = (32, 32);
        let reference: Vec<[f32; 3]> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let v = 0.2 + 0.6 * ((x / 4 + y / 4) % 2) as f32;
                [v, v * 0.8, v * 0.5]
            })
            .collect();
        let noisy = |amount: f32| -> Vec<[f32; 3]> {
            reference
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let n = ((i * 7919) % 101) as f32 / 100.0 - 0.5;
                    p.map(|c| (c + amount * n).max(0.0))
                })
                .collect()
        };
        let r = ImageRef::new(w, h, &reference);
        let (small, large) = (noisy(0.05), noisy(0.4));
        let (s, l) = (ImageRef::new(w, h, &small), ImageRef::new(w, h, &large));
        let (ms, ml) = (Metrics::compute(&s, &r), Metrics::compute(&l, &r));
        assert!(ms.ssim > ml.ssim && ml.ssim < 0.95, "{ms:?} {ml:?}");
        assert!(
            0.0 < ms.flip && ms.flip < ml.flip && ml.flip < 1.0,
            "{ms:?} {ml:?}"
        );
        assert!(ms.psnr_db > ml.psnr_db && ms.rel_mse < ml.rel_mse && ms.smape < ml.smape);
        // A black image against this reference is far off by every measure.
        let black = vec![[0.0f32; 3]; w * h];
        let mb = Metrics::compute(&ImageRef::new(w, h, &black), &r);
        assert!(mb.flip > 0.5 && mb.smape > 0.95, "{mb:?}");
    }
}
