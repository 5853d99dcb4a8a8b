//! The denoiser a user would pick instead of piaf: Intel Open Image Denoise (a learned
//! filter), fed a colour image with the capture's albedo (texture) and first-hit normal
//! buffers. Behind the `oidn` feature; without it `oidn_denoise` says so.

use crate::cross_bilateral::albedo;
use crate::energy::{EnergyParams, EnergyReport, keep_energy};
use crate::outliers::image_without_outliers;
use crate::params::FilterError;

/// Open Image Denoise on `color` (the capture's path-traced image, or the image without
/// its outlier clusters), with the capture's albedo and first-hit normal.
pub fn oidn(
    capture: &piaf_format::Capture,
    color: &[[f32; 3]],
) -> Result<Vec<[f32; 3]>, FilterError> {
    let h = capture.header();
    let albedo = albedo(capture);
    oidn_denoise(
        h.width as usize,
        h.height as usize,
        color,
        &albedo,
        capture.normal(),
    )
    .map_err(FilterError::Oidn)
}

/// Open Image Denoise after noise removal: on the image without the capture's outlier
/// clusters, with their energy spread back over it first when `energy` is given (the
/// energy step before OIDN, not after: OIDN then denoises the spread energy with the
/// rest; docs/filter.md, "Noise removal in front of OIDN").
pub fn oidn_without_outliers(
    capture: &piaf_format::Capture,
    energy: Option<&EnergyParams>,
) -> Result<(Vec<[f32; 3]>, Option<EnergyReport>), FilterError> {
    let mut color = image_without_outliers(capture);
    let report = match energy {
        Some(params) => Some(keep_energy(capture, &mut color, params)?),
        None => None,
    };
    Ok((oidn(capture, &color)?, report))
}

/// Whether this build includes Open Image Denoise.
pub const OIDN_AVAILABLE: bool = cfg!(feature = "oidn");

/// OIDN's `RT` filter (HDR, linear) of `color` with the auxiliary `albedo` and `normal`
/// images, all `width × height`, on the CPU device.
pub fn oidn_denoise(
    width: usize,
    height: usize,
    color: &[[f32; 3]],
    albedo: &[[f32; 3]],
    normal: &[[f32; 3]],
) -> Result<Vec<[f32; 3]>, String> {
    let n = width * height;
    if color.len() != n || albedo.len() != n || normal.len() != n {
        return Err(format!("OIDN needs {n} pixels in each buffer"));
    }
    run(width, height, color, albedo, normal)
}

#[cfg(feature = "oidn")]
fn run(
    width: usize,
    height: usize,
    color: &[[f32; 3]],
    albedo: &[[f32; 3]],
    normal: &[[f32; 3]],
) -> Result<Vec<[f32; 3]>, String> {
    let flat = |v: &[[f32; 3]]| -> Vec<f32> {
        v.iter()
            .flatten()
            .map(|&x| if x.is_finite() { x } else { 0.0 })
            .collect()
    };
    let (color, albedo, normal) = (flat(color), flat(albedo), flat(normal));
    let mut out = vec![0.0f32; color.len()];
    let device = oidn::Device::cpu().map_err(|e| format!("OIDN: no CPU device: {e:?}"))?;
    let mut filter =
        oidn::RayTracing::try_new(&device).map_err(|e| format!("OIDN: no RT filter: {e:?}"))?;
    filter
        .hdr(true)
        .srgb(false)
        .image_dimensions(width, height)
        .albedo_normal(&albedo, &normal);
    filter
        .filter(&color, &mut out)
        .map_err(|e| format!("OIDN: {e:?}"))?;
    device.get_error().map_err(|e| format!("OIDN: {e:?}"))?;
    Ok(out.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

#[cfg(not(feature = "oidn"))]
fn run(
    _width: usize,
    _height: usize,
    _color: &[[f32; 3]],
    _albedo: &[[f32; 3]],
    _normal: &[[f32; 3]],
) -> Result<Vec<[f32; 3]>, String> {
    Err("this piaf was built without the `oidn` feature (see the README's set-up)".into())
}

#[cfg(all(test, feature = "oidn"))]
mod tests {
    use super::*;

    /// OIDN removes most of the noise of a flat grey image and keeps its level.
    #[test]
    fn oidn_denoises_a_noisy_flat_image() {
        let (w, h) = (64, 64);
        // Monte Carlo-like noise: a hash of the pixel index, uniform in [0, 1).
        let noise = |i: usize| {
            let mut z = (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        };
        let noisy: Vec<[f32; 3]> = (0..w * h)
            .map(|i| [0.5 + 0.4 * (noise(i) - 0.5); 3])
            .collect();
        let albedo = vec![[0.8f32; 3]; w * h];
        let normal = vec![[0.0f32, 0.0, 1.0]; w * h];
        let out = oidn_denoise(w, h, &noisy, &albedo, &normal).unwrap();
        // relMSE (ε = 0.01) against the flat image.
        let rel_mse = |x: &[[f32; 3]]| {
            x.iter()
                .flatten()
                .map(|&v| ((v - 0.5) as f64).powi(2) / 0.26)
                .sum::<f64>()
        };
        let (before, after) = (rel_mse(&noisy), rel_mse(&out));
        assert!(after < 0.2 * before, "{before} → {after}");
        let mean: f32 = out.iter().map(|p| p[1]).sum::<f32>() / (w * h) as f32;
        assert!((mean - 0.5).abs() < 0.05, "{mean}");
    }
}
