//! The per-pixel f64 sums a render accumulates, and their encoding as the capture's
//! `SUMS` section (`formats/capture.md`): what lets a render be resumed or merged exactly,
//! where the capture's f32 images are only means.
//!
//! Shared by the render (which adds samples to the sums and writes them), resuming and
//! merging (which read them back); it knows none of them. The sums are kept in the
//! section's own layout, so writing them copies nothing.

use piaf_format::{CaptureHeader, ClusterStatistics, ExtraSectionRef, SUMS_TAG};
use rayon::prelude::*;

use crate::integrator::{MAX_TRACE_LAYERS, PathSample};

/// f64 values per pixel in `SUMS` for `n_layers` layers.
pub fn sums_per_pixel(n_layers: usize) -> usize {
    13 + 4 * n_layers
}

// Where each sum sits among a pixel's values (formats/capture.md, `SUMS`): radiance (3),
// emission (3), depth, normal (3), hits, samples, rays, then per layer texture (3) and
// the count of samples that contributed to it. The counts are integers, exact in f64.
const RADIANCE: usize = 0;
const EMISSION: usize = 3;
const DEPTH: usize = 6;
const NORMAL: usize = 7;
const HITS: usize = 10;
const SAMPLES: usize = 11;
const RAYS: usize = 12;
const TEXTURE: usize = 13;

/// Every pixel's sums, held exactly as the capture's `SUMS` section stores them
/// (little-endian f64, `sums_per_pixel` per pixel), so the section is written from them
/// without a copy.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ImageSums {
    n_layers: usize,
    values: Vec<f64>,
}

/// One pixel's sums, read.
#[derive(Clone, Copy)]
pub(crate) struct PixelSums<'a>(&'a [f64]);

/// One pixel's sums, as samples are added.
pub(crate) struct PixelSumsMut<'a>(&'a mut [f64]);

fn three(v: &[f64]) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

impl ImageSums {
    /// No samples yet.
    pub fn new(n_pixels: usize, n_layers: usize) -> Self {
        Self {
            n_layers,
            values: vec![0.0; n_pixels * sums_per_pixel(n_layers)],
        }
    }

    pub fn n_pixels(&self) -> usize {
        self.values.len() / sums_per_pixel(self.n_layers)
    }

    pub fn pixels(&self) -> impl Iterator<Item = PixelSums<'_>> {
        self.values
            .chunks_exact(sums_per_pixel(self.n_layers))
            .map(PixelSums)
    }

    /// [`ImageSums::pixels`] in parallel, in order.
    pub fn par_pixels(&self) -> impl IndexedParallelIterator<Item = PixelSums<'_>> {
        self.values
            .par_chunks_exact(sums_per_pixel(self.n_layers))
            .map(PixelSums)
    }

    /// f64 values per pixel.
    pub fn per_pixel(&self) -> usize {
        sums_per_pixel(self.n_layers)
    }

    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// Rays traced over every pixel.
    pub fn total_rays(&self) -> u64 {
        self.pixels().map(|p| p.n_rays()).sum()
    }

    /// Adds `other`'s sums (another render of the same image), pixel by pixel.
    pub fn add(&mut self, other: &ImageSums) {
        debug_assert_eq!(self.values.len(), other.values.len());
        for (s, o) in self.values.iter_mut().zip(&other.values) {
            *s += o;
        }
    }

    /// The `SUMS` section, borrowed.
    pub fn section(&self) -> ExtraSectionRef<'_> {
        ExtraSectionRef {
            tag: SUMS_TAG,
            element_type: piaf_format::ElementType::F64.code(),
            element_size: 8,
            // Little-endian f64 in place: piaf builds only for little-endian hosts.
            bytes: bytemuck::cast_slice(&self.values),
        }
    }
}

impl PixelSums<'_> {
    pub fn radiance(&self) -> [f64; 3] {
        three(&self.0[RADIANCE..])
    }
    pub fn emission(&self) -> [f64; 3] {
        three(&self.0[EMISSION..])
    }
    pub fn depth(&self) -> f64 {
        self.0[DEPTH]
    }
    pub fn normal(&self) -> [f64; 3] {
        three(&self.0[NORMAL..])
    }
    pub fn n_hits(&self) -> u32 {
        self.0[HITS] as u32
    }
    pub fn n_samples(&self) -> u32 {
        self.0[SAMPLES] as u32
    }
    pub fn n_rays(&self) -> u64 {
        self.0[RAYS] as u64
    }
    /// Σ texture of `layer` and the samples that contributed to it.
    pub fn texture(&self, layer: usize) -> ([f64; 3], u32) {
        let t = &self.0[TEXTURE + 4 * layer..];
        (three(t), t[3] as u32)
    }
}

impl<'a> PixelSumsMut<'a> {
    /// The pixel's values, `sums_per_pixel` of them.
    pub fn new(values: &'a mut [f64]) -> Self {
        Self(values)
    }

    /// Adds one path's sample: its radiance and emission; depth and normal if it hit
    /// something; its texture in each layer it contributes to.
    pub fn add(&mut self, path: &PathSample, n_layers: usize) {
        let v = &mut *self.0;
        let add3 = |v: &mut [f64], x: glam::Vec3| {
            v[0] += x.x as f64;
            v[1] += x.y as f64;
            v[2] += x.z as f64;
        };
        add3(&mut v[RADIANCE..], path.total());
        add3(&mut v[EMISSION..], path.emission);
        if let Some((t, n)) = path.first_hit {
            v[DEPTH] += t as f64;
            add3(&mut v[NORMAL..], n);
            v[HITS] += 1.0;
        }
        for layer in 0..n_layers {
            if path.contributes[layer] {
                let t = TEXTURE + 4 * layer;
                add3(&mut v[t..], path.texture);
                v[t + 3] += 1.0;
            }
        }
        v[SAMPLES] += 1.0;
        v[RAYS] += path.n_rays as f64;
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
) -> Result<ImageSums, String> {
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
            v[SAMPLES],
            ClusterStatistics::MAX_SAMPLES as f64,
        )? as u32;
        if n_samples != spp[p] || n_samples != header.samples_per_pixel {
            return Err(bad(format!(
                "{n_samples} samples taken, {} in SPP, the header says {}",
                spp[p], header.samples_per_pixel
            )));
        }
        let n_hits = count("samples that hit", v[HITS], n_samples as f64)? as u32;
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
        mean_fits("radiance", &v[RADIANCE..RADIANCE + 3], n_samples)?;
        mean_fits("emission", &v[EMISSION..EMISSION + 3], n_samples)?;
        mean_fits("depth", &v[DEPTH..DEPTH + 1], n_hits)?;
        mean_fits("normal", &v[NORMAL..NORMAL + 3], n_hits)?;
        if v[DEPTH] < 0.0 {
            return Err(bad(format!("Σ depth {} is negative", v[DEPTH])));
        }
        count("rays", v[RAYS], 2f64.powi(53))?;
        for layer in 0..n_layers {
            let t = &v[TEXTURE + 4 * layer..];
            let n = count("texture samples", t[3], n_samples as f64)? as u32;
            mean_fits("texture", &t[0..3], n)?;
        }
    }
    Ok(ImageSums { n_layers, values })
}
