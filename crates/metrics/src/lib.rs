//! Images: error metrics against a reference, and reading and writing them (EXR, PNG
//! previews). Images are linear RGB, one `[f32; 3]` per
//! pixel, row-major from the top left, of equal size.
//!
//! Conventions differ between papers; piaf's are (`docs/results.md` repeats them):
//! - **relMSE**: mean over pixels and channels of (x − r)² / (r² + ε), ε = 0.01.
//! - **SMAPE**: mean over pixels and channels of |x − r| / (|x| + |r| + ε), ε = 0.01;
//!   0 (equal) to 1 (one of the two is black).
//! - **PSNR** and **SSIM** on the displayed image: clamped to [0, 1] and sRGB-encoded,
//!   as the PNG previews are; PSNR over the three channels, SSIM on the luma (8-bit,
//!   `image-compare`'s mean SSIM over 8 × 8 windows).
//! - **FLIP**: HDR-FLIP (Andersson et al. 2021): LDR-FLIP (NVIDIA's implementation, through
//!   `nv-flip`) of the two images tone-mapped with ACES at exposures spread from the one
//!   that keeps the reference's brightest pixel below 0.85 to the one that lifts its
//!   median to 0.85, the per-pixel maximum over exposures, then the mean.

#![forbid(unsafe_code)]

mod display;
mod flip;
mod io;
mod metrics;
mod outcome;

pub use display::{ImageRef, display, srgb_encode};
pub use flip::{error_map_image, hdr_flip, ldr_flip};
pub use io::{
    ExrBand, ImageError, MAX_IMAGE_PIXELS, encode_exr, encode_exr_band, encode_exr_channels,
    encode_pfm, encode_png_preview, encode_png_rgb8, read_exr, read_exr_band, write_exr,
    write_png_preview,
};
pub use metrics::{Metrics, REL_MSE_EPSILON, SMAPE_EPSILON, psnr, rel_mse, smape, ssim};
pub use outcome::{bad_values, energy_ratio, luminance_mean, rel_mse_percentile};
