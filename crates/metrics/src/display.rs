//! An image to measure, and the displayed image the metrics of the eye (PSNR, SSIM, FLIP)
//! and the PNG previews see: clamped to [0, 1] and sRGB-encoded.

/// An image to measure: linear RGB pixels, `width × height` of them.
#[derive(Debug, Clone, Copy)]
pub struct ImageRef<'a> {
    pub width: usize,
    pub height: usize,
    pub pixels: &'a [[f32; 3]],
}

impl<'a> ImageRef<'a> {
    /// # Panics
    /// If `pixels` does not hold `width × height` pixels.
    pub fn new(width: usize, height: usize, pixels: &'a [[f32; 3]]) -> Self {
        assert_eq!(pixels.len(), width * height, "width × height pixels");
        Self {
            width,
            height,
            pixels,
        }
    }
}

/// The sRGB transfer function of a linear value in [0, 1].
pub fn srgb_encode(v: f32) -> f32 {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// The displayed image: each channel clamped to [0, 1] and sRGB-encoded (non-finite
/// values show as black).
pub fn display(pixels: &[[f32; 3]]) -> Vec<[f32; 3]> {
    pixels
        .iter()
        .map(|p| [srgb_encode(p[0]), srgb_encode(p[1]), srgb_encode(p[2])])
        .collect()
}
