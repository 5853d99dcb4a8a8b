//! The per-pixel f64 sums a render accumulates, and their encoding as the capture's
//! `SUMS` section (`formats/capture.md`): what lets a render be resumed or merged exactly,
//! where the capture's f32 images are only means.
//!
//! Shared by the render (which adds samples to the sums and writes them), resuming and
//! merging (which read them back); it knows none of them.

use piaf_format::{CaptureHeader, ClusterStatistics, ExtraSection, SUMS_TAG};

use crate::integrator::MAX_TRACE_LAYERS;

/// Per-pixel sums over the samples taken (stored exactly in the capture's `SUMS`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PixelSums {
    pub radiance: [f64; 3],
    pub emission: [f64; 3],
    pub depth: f64,
    pub normal: [f64; 3],
    pub n_hits: u32,
    pub texture: [[f64; 3]; MAX_TRACE_LAYERS],
    pub n_texture: [u32; MAX_TRACE_LAYERS],
    pub n_samples: u32,
    pub n_rays: u64,
}

/// f64 values per pixel in `SUMS` for `n_layers` layers.
pub fn sums_per_pixel(n_layers: usize) -> usize {
    13 + 4 * n_layers
}

/// The `SUMS` section of `sums` (formats/capture.md): per pixel, in this order,
/// radiance (3), emission (3), depth, normal (3), hits, samples, rays, then per layer
/// texture (3) and the count of samples that contributed to it; all f64 (the counts
/// are integers, exact in f64).
pub(crate) fn sums_section(sums: &[PixelSums], n_layers: usize) -> ExtraSection {
    let mut bytes = Vec::with_capacity(sums.len() * sums_per_pixel(n_layers) * 8);
    let mut put = |v: f64| bytes.extend_from_slice(&v.to_le_bytes());
    for s in sums {
        s.radiance.iter().for_each(|&v| put(v));
        s.emission.iter().for_each(|&v| put(v));
        put(s.depth);
        s.normal.iter().for_each(|&v| put(v));
        put(s.n_hits as f64);
        put(s.n_samples as f64);
        put(s.n_rays as f64);
        for layer in 0..n_layers {
            s.texture[layer].iter().for_each(|&v| put(v));
            put(s.n_texture[layer] as f64);
        }
    }
    ExtraSection {
        tag: SUMS_TAG,
        element_type: piaf_format::ElementType::F64.code(),
        element_size: 8,
        bytes,
    }
}

/// Reads `SUMS` back and checks it against the capture it came from: every count a
/// whole number that fits its field; every pixel's samples equal to its `SPP` and to the
/// header's samples per pixel; hits and texture counts at most the samples; and every
/// sum finite, zero where its count is zero, and small enough that its mean (what the
/// capture's f32 images hold) is a finite f32. A CRC-valid section that breaks one of
/// these would otherwise be resumed or merged into a capture that fails `--verify`.
pub(crate) fn decode_sums(
    bytes: &[u8],
    header: &CaptureHeader,
    spp: &[u32],
) -> Result<Vec<PixelSums>, String> {
    let (n_pixels, n_layers) = (header.n_pixels(), header.n_layers());
    let k = sums_per_pixel(n_layers);
    if n_layers > MAX_TRACE_LAYERS || bytes.len() != n_pixels * k * 8 || spp.len() != n_pixels {
        return Err(format!(
            "{} bytes, expected {} ({n_pixels} pixels × {k} f64)",
            bytes.len(),
            n_pixels * k * 8
        ));
    }
    let width = header.width as usize;
    let at = |p: usize| format!("pixel ({}, {})", p % width, p / width);
    let values: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("chunks of 8")))
        .collect();
    let mut sums = Vec::with_capacity(n_pixels);
    for (p, v) in values.chunks_exact(k).enumerate() {
        let bad = |what: String| format!("{}: {what}", at(p));
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("value {i} is {}, not finite", v[i])));
        }
        let count = |name: &str, v: f64, max: f64| -> Result<f64, String> {
            if v.fract() == 0.0 && (0.0..=max).contains(&v) {
                Ok(v)
            } else {
                Err(bad(format!(
                    "{name} is {v}, not a whole number in 0..={max}"
                )))
            }
        };
        let n_samples = count(
            "samples taken",
            v[11],
            ClusterStatistics::MAX_SAMPLES as f64,
        )? as u32;
        if n_samples != spp[p] || n_samples != header.samples_per_pixel {
            return Err(bad(format!(
                "{n_samples} samples taken, {} in SPP, the header says {}",
                spp[p], header.samples_per_pixel
            )));
        }
        let n_hits = count("samples that hit", v[10], n_samples as f64)? as u32;
        // The mean of `sum` over `n` samples is stored as f32: it must be one.
        let mean_fits = |name: &str, sum: &[f64], n: u32| -> Result<(), String> {
            let fits = |s: &f64| {
                if n == 0 {
                    *s == 0.0
                } else {
                    (s / n as f64).abs() <= f32::MAX as f64
                }
            };
            match sum.iter().find(|s| !fits(s)) {
                None => Ok(()),
                Some(s) => Err(bad(format!(
                    "Σ {name} {s} over {n} samples has no finite f32 mean"
                ))),
            }
        };
        mean_fits("radiance", &v[0..3], n_samples)?;
        mean_fits("emission", &v[3..6], n_samples)?;
        mean_fits("depth", &v[6..7], n_hits)?;
        mean_fits("normal", &v[7..10], n_hits)?;
        if v[6] < 0.0 {
            return Err(bad(format!("Σ depth {} is negative", v[6])));
        }
        let mut s = PixelSums {
            radiance: [v[0], v[1], v[2]],
            emission: [v[3], v[4], v[5]],
            depth: v[6],
            normal: [v[7], v[8], v[9]],
            n_hits,
            n_samples,
            n_rays: count("rays", v[12], 2f64.powi(53))? as u64,
            ..PixelSums::default()
        };
        for layer in 0..n_layers {
            let t = &v[13 + 4 * layer..];
            let n = count("texture samples", t[3], n_samples as f64)? as u32;
            mean_fits("texture", &t[0..3], n)?;
            s.texture[layer] = [t[0], t[1], t[2]];
            s.n_texture[layer] = n;
        }
        sums.push(s);
    }
    Ok(sums)
}
