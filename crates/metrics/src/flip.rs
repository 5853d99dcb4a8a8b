//! HDR-FLIP (Andersson, Nilsson, Shirley, Akenine-Möller, "Visualizing Errors in
//! Rendered High Dynamic Range Images", 2021) on top of NVIDIA's LDR-FLIP, which `nv-flip`
//! builds from NVIDIA's C++ sources.
//!
//! HDR-FLIP tone-maps both images with ACES at several exposures, takes LDR-FLIP of each
//! pair, and keeps the per-pixel maximum. The exposure range follows the reference
//! implementation: from the exposure at which the reference's brightest luminance maps to
//! 0.85, to the one at which its median does, ⌈stop − start⌉ exposures (at least 2).
//!
//! Deviation from the reference implementation: `nv-flip` takes 8-bit sRGB images, so
//! each tone-mapped image is quantised to 8 bits before LDR-FLIP (the Python and C++ tools
//! keep floats). Differences below 1/255 of the display range are not seen.

use nv_flip::{DEFAULT_PIXELS_PER_DEGREE, FlipImageRgb8};

use crate::display::{ImageRef, srgb_encode};

/// The ACES fit (Narkowicz 2016) with the 0.6 pre-exposure of FLIP folded into a
/// rational polynomial: (k0 x² + k1 x + k2) / (k3 x² + k4 x + k5).
const ACES: [f64; 6] = [0.36 * 2.51, 0.6 * 0.03, 0.0, 0.36 * 2.43, 0.6 * 0.59, 0.14];
/// The tone-mapped value the exposure range is chosen to reach (FLIP's t_max = t_min).
const TARGET: f64 = 0.85;
const MAX_EXPOSURES: usize = 32;

fn aces(x: f64) -> f64 {
    let [k0, k1, k2, k3, k4, k5] = ACES;
    ((k0 * x * x + k1 * x + k2) / (k3 * x * x + k4 * x + k5)).clamp(0.0, 1.0)
}

/// The x at which ACES reaches `t`.
fn aces_inverse(t: f64) -> f64 {
    let [k0, k1, k2, k3, k4, k5] = ACES;
    let c0 = (k1 - k4 * t) / (k0 - k3 * t);
    let c1 = (k2 - k5 * t) / (k0 - k3 * t);
    -0.5 * c0 + ((0.5 * c0).powi(2) - c1).sqrt()
}

fn lum(p: [f32; 3]) -> f64 {
    0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64
}

/// The start and stop exposures (log2 scale factors) for `reference`.
fn exposure_range(reference: &[[f32; 3]]) -> (f64, f64) {
    let mut y: Vec<f64> = reference
        .iter()
        .map(|&p| lum(p))
        .filter(|v| v.is_finite())
        .collect();
    y.sort_by(f64::total_cmp);
    let Some(&hi) = y.last().filter(|&&v| v > 0.0) else {
        return (0.0, 0.0);
    };
    let start = (aces_inverse(TARGET) / hi).log2();
    // A mostly black reference has a median of 0: use the median of what is lit.
    let lit: Vec<f64> = y.iter().copied().filter(|&v| v > 0.0).collect();
    let median = if y[y.len() / 2] > 0.0 {
        y[y.len() / 2]
    } else {
        lit[lit.len() / 2]
    };
    let stop = (aces_inverse(TARGET) / median).log2();
    (start, stop.max(start))
}

/// The 8-bit sRGB image of `pixels` at `exposure`, tone-mapped with ACES. Non-finite
/// values show as white (an error must be visible), negative ones as black.
fn tone_map(pixels: &[[f32; 3]], exposure: f64) -> Vec<u8> {
    let scale = exposure.exp2();
    pixels
        .iter()
        .flat_map(|p| {
            p.map(|c| {
                let c = if c.is_finite() {
                    c.max(0.0) as f64
                } else {
                    1e30
                };
                (srgb_encode(aces(c * scale) as f32) * 255.0).round() as u8
            })
        })
        .collect()
}

/// LDR-FLIP of two 8-bit sRGB images (3 bytes a pixel): the per-pixel error in [0, 1].
pub fn ldr_flip(test: &[u8], reference: &[u8], width: usize, height: usize) -> Vec<f32> {
    assert_eq!(test.len(), width * height * 3);
    assert_eq!(reference.len(), test.len());
    let (w, h) = (width as u32, height as u32);
    let r = FlipImageRgb8::with_data(w, h, reference);
    let t = FlipImageRgb8::with_data(w, h, test);
    nv_flip::flip(r, t, DEFAULT_PIXELS_PER_DEGREE).to_vec()
}

/// The HDR-FLIP error map of `test` against `reference`, and its mean.
#[derive(Debug, Clone)]
pub struct FlipResult {
    pub map: Vec<f32>,
    pub mean: f64,
    pub exposures: (f64, f64, usize),
}

pub fn hdr_flip(test: &ImageRef, reference: &ImageRef) -> FlipResult {
    assert_eq!(
        (test.width, test.height),
        (reference.width, reference.height),
        "images of equal size"
    );
    let (start, stop) = exposure_range(reference.pixels);
    let n = ((stop - start).ceil() as usize).clamp(2, MAX_EXPOSURES);
    let step = (stop - start) / (n - 1) as f64;
    let mut map = vec![0.0f32; test.pixels.len()];
    for i in 0..n {
        let exposure = start + i as f64 * step;
        let errors = ldr_flip(
            &tone_map(test.pixels, exposure),
            &tone_map(reference.pixels, exposure),
            test.width,
            test.height,
        );
        for (m, e) in map.iter_mut().zip(errors) {
            *m = m.max(e);
        }
    }
    let mean = map.iter().map(|&v| v as f64).sum::<f64>() / map.len().max(1) as f64;
    FlipResult {
        map,
        mean,
        exposures: (start, stop, n),
    }
}

/// Height in pixels of the colour bar under an error map, and the gap above it.
const BAR: u32 = 12;
const GAP: u32 = 4;

/// An error map (values in [0, 1], FLIP's range) false-coloured with FLIP's own magma
/// colour map as an 8-bit RGB image, with a colour bar under it: the map's width, from
/// 0 (black) on the left to 1 (light yellow) on the right, after a white gap. Returns
/// (width, height, RGB bytes).
pub fn error_map_image(map: &[f32], width: u32, height: u32) -> (u32, u32, Vec<u8>) {
    let bar: Vec<f32> = (0..width * BAR)
        .map(|i| (i % width) as f32 / (width.max(2) - 1) as f32)
        .collect();
    let colour = |values: &[f32], h: u32| {
        nv_flip::FlipImageFloat::with_data(width, h, values)
            .apply_color_lut(&nv_flip::magma_lut())
            .to_vec()
    };
    let clamped: Vec<f32> = map
        .iter()
        .map(|v| {
            if v.is_finite() {
                v.clamp(0.0, 1.0)
            } else {
                1.0
            }
        })
        .collect();
    let mut rgb = colour(&clamped, height);
    rgb.extend(std::iter::repeat_n(255u8, (width * GAP * 3) as usize));
    rgb.extend(colour(&bar, BAR));
    (width, height + GAP + BAR, rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_map_runs_dark_to_light_with_its_bar_below() {
        let (w, h, rgb) = error_map_image(&[0.0, 1.0], 2, 1);
        assert_eq!((w, h), (2, 1 + GAP + BAR));
        assert_eq!(rgb.len(), (w * h * 3) as usize);
        let brightness =
            |i: usize| rgb[3 * i] as u32 + rgb[3 * i + 1] as u32 + rgb[3 * i + 2] as u32;
        assert!(brightness(0) < brightness(1), "0 is darker than 1");
        let last_row = (h as usize - 1) * 2;
        assert!(
            brightness(last_row) < brightness(last_row + 1),
            "the bar rises to the right"
        );
    }

    #[test]
    fn aces_inverse_inverts_aces() {
        for t in [0.1, 0.5, 0.85] {
            assert!((aces(aces_inverse(t)) - t).abs() < 1e-9);
        }
    }

    #[test]
    fn exposures_bring_the_brightest_and_the_median_to_the_target() {
        let reference = [[0.5f32; 3], [1.0; 3], [8.0; 3]];
        let (start, stop) = exposure_range(&reference);
        assert!((aces(8.0 * start.exp2()) - TARGET).abs() < 1e-6);
        assert!((aces(1.0 * stop.exp2()) - TARGET).abs() < 1e-6);
        assert_eq!(exposure_range(&[[0.0; 3]; 4]), (0.0, 0.0));
    }

    #[test]
    fn ldr_flip_of_equal_images_is_zero_and_of_black_against_white_is_large() {
        let white = vec![255u8; 16 * 16 * 3];
        let black = vec![0u8; 16 * 16 * 3];
        assert!(ldr_flip(&white, &white, 16, 16).iter().all(|&e| e == 0.0));
        let e = ldr_flip(&black, &white, 16, 16);
        assert!(e.iter().all(|&v| v > 0.5), "{:?}", &e[..4]);
    }
}
