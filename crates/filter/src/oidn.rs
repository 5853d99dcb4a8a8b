//! The denoiser a user would pick instead of piaf: Intel Open Image Denoise (a learned
//! filter), fed a colour image with the capture's albedo (texture) and first-hit normal
//! buffers. Behind the `oidn` feature; without it `oidn_denoise` says so.

use crate::cross_bilateral::albedo;
use piaf_format::luminance;

use crate::energy::{
    EnergyParams, EnergyReport, SupportSplit, rejected_radiance_with_layers, split_by_support,
    spread_rejected,
};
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

/// What `piaf filter --method oidn` gives without noise removal: [`oidn`] on the
/// path-traced image, then `no_light_where_nothing_reflects` (no light added where no
/// sample met a surface that reflects light).
pub fn oidn_on_path_traced(capture: &piaf_format::Capture) -> Result<Vec<[f32; 3]>, FilterError> {
    let mut image = oidn(capture, capture.radiance())?;
    no_light_where_nothing_reflects(capture, &mut image);
    Ok(image)
}

/// Open Image Denoise after noise removal: on [`oidn_input_after_noise_removal`], then
/// `no_light_where_nothing_reflects`.
pub fn oidn_without_outliers(
    capture: &piaf_format::Capture,
    energy: Option<&EnergyParams>,
) -> Result<(Vec<[f32; 3]>, Option<EnergyReport>), FilterError> {
    let (color, report) = oidn_input_after_noise_removal(capture, energy)?;
    let mut image = oidn(capture, &color)?;
    no_light_where_nothing_reflects(capture, &mut image);
    Ok((image, report))
}

/// Where no sample of a pixel met a surface that reflects light
/// (`energy::reflecting_pixels`: all of them saw a black texel, a light, or a mirror's
/// view of either or of the void), its samples hold all the light the pixel has, only
/// emission; a filter cannot add to it. OIDN does: it bleeds a glossy highlight of 243
/// into the black mortar beside it (6.8 where the reference is 0, which alone makes
/// OIDN's relMSE on `spheres` 0.18 at 64 spp) and smears `tiny-light`'s light seen in
/// a mirror to four times its luminance. So there each channel is at most the
/// path-traced value. OIDN may still lower it (a light's edge, which one sample sees
/// as all light); raising it would bring in light from the neighbours
/// (docs/filter.md, "Noise removal in front of OIDN").
pub(crate) fn no_light_where_nothing_reflects(
    capture: &piaf_format::Capture,
    image: &mut [[f32; 3]],
) {
    let reflecting = crate::energy::reflecting_pixels(capture);
    let (depth, traced) = (capture.depth(), capture.radiance());
    for (p, pixel) in image.iter_mut().enumerate() {
        if depth[p] > 0.0 && !reflecting[p] {
            *pixel = [0, 1, 2].map(|c| pixel[c].min(traced[p][c]));
        }
    }
}

/// What OIDN gets after noise removal: the path-traced image without its lone outlier
/// light. A pixel's outlier light that has support ([`split_by_support`], with the widths
/// of `energy` or the defaults) stays where it is: light like it lands around it (a
/// caustic), and OIDN denoises it better in place than spread (docs/filter.md, "Noise
/// removal in front of OIDN"). The lone fireflies, which OIDN turns into blotches, are
/// taken out and, when `energy` is given, spread back over the image first (the energy
/// step before OIDN, not after: OIDN then denoises the spread light with the rest). The
/// report counts all of the outliers' light as rejected and the supported part as
/// restored locally (it never left).
pub fn oidn_input_after_noise_removal(
    capture: &piaf_format::Capture,
    energy: Option<&EnergyParams>,
) -> Result<(Vec<[f32; 3]>, Option<EnergyReport>), FilterError> {
    capture.check_cluster_index()?;
    let mut color = image_without_outliers(capture);
    let gate = energy.copied().unwrap_or_default();
    let (rejected, by_layer) = rejected_radiance_with_layers(capture);
    let SupportSplit { supported, lone } = split_by_support(capture, &rejected, &gate)?;
    for (c, s) in color.iter_mut().zip(&supported) {
        if *s != [0.0; 3] {
            *c = [0, 1, 2].map(|ch| c[ch] + s[ch]);
        }
    }
    let report = match energy {
        Some(params) => {
            // The lone pixels' light, layer by layer, as the energy step spreads it.
            let lone: Vec<Vec<[f32; 3]>> = by_layer
                .into_iter()
                .map(|layer| {
                    layer
                        .into_iter()
                        .zip(&lone)
                        .map(|(e, l)| if *l == [0.0; 3] { [0.0; 3] } else { e })
                        .collect()
                })
                .collect();
            let mut report = spread_rejected(capture, &mut color, &lone, params)?;
            let kept: f64 = supported.iter().map(|s| luminance(*s) as f64).sum();
            report.rejected += kept;
            report.restored_local += kept;
            Some(report)
        }
        None => None,
    };
    Ok((color, report))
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

#[cfg(test)]
mod input_tests {
    use super::*;
    use piaf_format::{Capture, random_capture};

    const SIZE: (usize, usize) = (64, 48);

    /// Sets the radiance of the last layer-0 cluster of pixel `p` to `value` in every
    /// channel and flags it (or not).
    fn set_last_cluster(capture: &mut Capture, p: usize, value: f32, outlier: bool) {
        let range = capture.cluster_range(0, p);
        assert!(!range.is_empty(), "the random capture has clusters at {p}");
        let c = &mut capture.clusters_mut().unwrap()[range.end - 1];
        c.radiance = [value; 3];
        c.set_outlier(outlier);
    }

    /// A capture with a 5 × 5 patch of bright clusters (a caustic: each has support in
    /// the others) and one much brighter cluster 30 px from it (a lone firefly), and the
    /// indices of both; nothing flagged yet.
    fn caustic_and_firefly() -> (Capture, Vec<usize>, usize) {
        let data = random_capture(SIZE.0 as u32, SIZE.1 as u32, 3, 8, 16, 11);
        let mut capture = Capture::from_data(&data).unwrap();
        for c in capture.clusters_mut().unwrap() {
            c.set_outlier(false);
        }
        let at = |x: usize, y: usize| y * SIZE.0 + x;
        let patch: Vec<usize> = (10..15)
            .flat_map(|y| (10..15).map(move |x| at(x, y)))
            .collect();
        let lone = at(50, 40);
        for &p in &patch {
            set_last_cluster(&mut capture, p, 20.0, false);
        }
        set_last_cluster(&mut capture, lone, 200.0, false);
        (capture, patch, lone)
    }

    fn flag_all(capture: &mut Capture, patch: &[usize], lone: usize) {
        for &p in patch {
            set_last_cluster(capture, p, 20.0, true);
        }
        set_last_cluster(capture, lone, 200.0, true);
    }

    fn total_luminance(image: &[[f32; 3]]) -> f64 {
        image.iter().map(|c| luminance(*c) as f64).sum()
    }

    /// OIDN keeps the caustic's flagged light where it fell and loses only the lone
    /// firefly, which the energy step spreads back over the image.
    #[test]
    fn supported_outlier_light_stays_in_place_and_a_lone_firefly_is_taken_out() {
        let (mut capture, patch, lone) = caustic_and_firefly();
        let full = image_without_outliers(&capture);
        flag_all(&mut capture, &patch, lone);

        let (dropped, report) = oidn_input_after_noise_removal(&capture, None).unwrap();
        assert!(report.is_none());
        for &p in &patch {
            for ch in 0..3 {
                let d = (dropped[p][ch] - full[p][ch]).abs();
                assert!(
                    d <= 1e-5 * full[p][ch].abs().max(1.0),
                    "patch pixel {p}: {d}"
                );
            }
        }
        let spp = capture.sample_count()[lone] as f32;
        let drop = full[lone][1] - dropped[lone][1];
        assert!(
            (drop - 200.0 / spp).abs() < 1e-3 * 200.0 / spp,
            "the lone firefly's pixel lost {drop}, expected {}",
            200.0 / spp
        );

        let (spread, report) =
            oidn_input_after_noise_removal(&capture, Some(&EnergyParams::default())).unwrap();
        let report = report.unwrap();
        let (before, after) = (total_luminance(&full), total_luminance(&spread));
        assert!(
            (after - before).abs() < 1e-4 * before,
            "the energy is kept: {before} → {after}"
        );
        assert!(
            spread[lone][1] < full[lone][1] - 0.9 * 200.0 / spp,
            "the firefly is not back in its pixel"
        );
        // The caustic's light counts as restored in place, the firefly's as spread wide.
        let caustic: f64 = patch
            .iter()
            .map(|&p| 20.0 / capture.sample_count()[p] as f64)
            .sum();
        assert!((report.restored_local - caustic).abs() < 1e-3 * caustic);
        assert!((report.restored_wide - 200.0 / spp as f64).abs() < 1e-3 * 200.0);
    }

    /// A pixel none of whose samples met a surface that reflects light (T = 0 in every
    /// layer, a surface hit) keeps at most its path-traced value in each channel; every
    /// other pixel, and the background (no hit), is left as OIDN gave it.
    #[test]
    fn nothing_is_added_where_nothing_reflects() {
        let mut data = random_capture(SIZE.0 as u32, SIZE.1 as u32, 3, 8, 16, 5);
        let n = SIZE.0 * SIZE.1;
        let (black, light, void, lit) = (3 * SIZE.0 + 7, 20 * SIZE.0 + 30, 40 * SIZE.0 + 2, 5);
        for p in [black, light, void] {
            for layer in 0..3 {
                data.texture[layer * n + p] = [0.0; 3];
            }
            data.depth[p] = 2.0;
        }
        data.depth[void] = 0.0;
        data.radiance[black] = [0.0; 3];
        data.radiance[light] = [50.0, 1.0, 3.0];
        data.depth[lit] = 2.0;
        data.texture[lit] = [0.5; 3];
        let capture = Capture::from_data(&data).unwrap();
        let denoised: Vec<[f32; 3]> = (0..n).map(|p| [p as f32 * 0.01, 2.0, 4.0]).collect();
        let mut image = denoised.clone();
        no_light_where_nothing_reflects(&capture, &mut image);
        assert_eq!(image[black], [0.0; 3]);
        assert_eq!(image[light], [denoised[light][0].min(50.0), 1.0, 3.0]);
        for p in (0..n).filter(|&p| p != black && p != light) {
            let reflects = data.depth[p] > 0.0
                && (0..3).any(|l| data.texture[l * n + p].iter().any(|&t| t > 0.0));
            if reflects || p == void {
                assert_eq!(image[p], denoised[p], "pixel {p}");
            }
        }
    }

    /// With no outlier flagged OIDN gets the path-traced image.
    #[test]
    fn without_outliers_oidn_gets_the_path_traced_image() {
        let (capture, _, _) = caustic_and_firefly();
        let (input, _) =
            oidn_input_after_noise_removal(&capture, Some(&EnergyParams::default())).unwrap();
        assert_eq!(input, image_without_outliers(&capture));
    }
}
