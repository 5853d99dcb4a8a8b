//! Continuing a render from the capture it wrote (`formats/capture.md`, section `SUMS`).
//!
//! A capture's clusters are exactly the tracer's cluster state after a pass (they are
//! stored as the tracer holds them), but its images are f32 means. The optional `SUMS`
//! section keeps the tracer's f64 per-pixel sums, so that a resumed render continues
//! bit for bit: same sums, same clusters, same sample streams (`SampleStream(seed, pixel,
//! sample)`), same merge points (every `batch` samples).

use piaf_format::{Capture, CaptureHeader, ClusterStatistics, ExtraSection, SUMS_TAG};

use crate::clusters::{ClusterParams, GradientDifference};
use crate::integrator::{Estimator, LightSampling, MAX_TRACE_LAYERS, PathSettings};
use crate::render::{PixelSums, RenderSettings, RenderState};

/// Why a capture cannot be continued (or merged) exactly.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResumeError {
    #[error(
        "it has no SUMS section (written by piaf before format 1.1, or by another program): its exact sums are unknown"
    )]
    NoSums,
    #[error("its SUMS section is damaged: {0}")]
    BadSums(String),
    #[error("its header does not say how it was traced: {0}")]
    Settings(String),
    #[error("it merges the renders of seeds {0}; only a single render can be continued")]
    Merged(String),
    /// Sections that disagree with each other or the header (a capture that was not
    /// verified, or one whose damage no CRC shows).
    #[error("it is damaged: {0}")]
    Damaged(String),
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
    let mut values = Vec::with_capacity(sums.len() * sums_per_pixel(n_layers));
    for s in sums {
        values.extend_from_slice(&s.radiance);
        values.extend_from_slice(&s.emission);
        values.push(s.depth);
        values.extend_from_slice(&s.normal);
        values.push(s.n_hits as f64);
        values.push(s.n_samples as f64);
        values.push(s.n_rays as f64);
        for layer in 0..n_layers {
            values.extend_from_slice(&s.texture[layer]);
            values.push(s.n_texture[layer] as f64);
        }
    }
    ExtraSection {
        tag: SUMS_TAG,
        element_type: piaf_format::ElementType::F64.code(),
        element_size: 8,
        bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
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
) -> Result<Vec<PixelSums>, ResumeError> {
    let (n_pixels, n_layers) = (header.n_pixels(), header.n_layers());
    let k = sums_per_pixel(n_layers);
    if n_layers > MAX_TRACE_LAYERS || bytes.len() != n_pixels * k * 8 || spp.len() != n_pixels {
        return Err(ResumeError::BadSums(format!(
            "{} bytes, expected {} ({n_pixels} pixels × {k} f64)",
            bytes.len(),
            n_pixels * k * 8
        )));
    }
    let width = header.width as usize;
    let at = |p: usize| format!("pixel ({}, {})", p % width, p / width);
    let values: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("chunks of 8")))
        .collect();
    let mut sums = Vec::with_capacity(n_pixels);
    for (p, v) in values.chunks_exact(k).enumerate() {
        let bad = |what: String| ResumeError::BadSums(format!("{}: {what}", at(p)));
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("value {i} is {}, not finite", v[i])));
        }
        let count = |name: &str, v: f64, max: f64| -> Result<f64, ResumeError> {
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
        let mean_fits = |name: &str, sum: &[f64], n: u32| -> Result<(), ResumeError> {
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

/// The settings a capture was traced with, read from its header (spp: the samples done).
pub fn settings_from_header(h: &CaptureHeader) -> Result<RenderSettings, ResumeError> {
    let meta = |key: &str| {
        h.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| ResumeError::Settings(format!("no {key:?} in its metadata")))
    };
    let unknown = |key: &str, v: &str| ResumeError::Settings(format!("{key} {v:?} is unknown"));
    let estimator = match meta("estimator")? {
        "NeeMis" => Estimator::NeeMis,
        "BsdfOnly" => Estimator::BsdfOnly,
        v => return Err(unknown("estimator", v)),
    };
    let light_sampling = match meta("light sampling")? {
        "OneByPower" => LightSampling::OneByPower,
        "EveryLight" => LightSampling::EveryLight,
        v => return Err(unknown("light sampling", v)),
    };
    let gradient = match meta("merge gradient difference")? {
        "Absolute" => GradientDifference::Absolute,
        "Signed" => GradientDifference::Signed,
        v => return Err(unknown("merge gradient difference", v)),
    };
    let settings = RenderSettings {
        width: h.width,
        height: h.height,
        spp: h.samples_per_pixel,
        seed: h.seed,
        path: PathSettings {
            max_depth: h.max_depth,
            rr_depth: h.russian_roulette_depth,
            n_layers: h.n_layers(),
            estimator,
            light_sampling,
        },
        clusters: Some(ClusterParams {
            max_clusters: h.max_clusters as usize,
            batch: h.batch_size as usize,
            mu: h.mu,
            phi: h.phi,
            gradient,
        }),
    };
    settings
        .check()
        .map_err(|e| ResumeError::Settings(e.to_string()))?;
    Ok(settings)
}

/// The settings to continue `capture` with (spp: the samples done), if it can be
/// continued exactly: a single render (not a merge) that kept its `SUMS`.
pub fn resume_settings(capture: &Capture) -> Result<RenderSettings, ResumeError> {
    let h = capture.header();
    if let Some(seeds) = h.metadata.get("merged seeds") {
        return Err(ResumeError::Merged(seeds.clone()));
    }
    if capture.extra_section(SUMS_TAG).is_none() {
        return Err(ResumeError::NoSums);
    }
    settings_from_header(h)
}

impl RenderState {
    /// The state a capture was written from, and the settings it was traced with (spp:
    /// the samples done). The capture should have been verified. Outlier bits are
    /// cleared: noise removal is not part of the render.
    pub fn from_capture(capture: &Capture) -> Result<(RenderSettings, RenderState), ResumeError> {
        let h = capture.header();
        let settings = resume_settings(capture)?;
        let bytes = capture.extra_section(SUMS_TAG).ok_or(ResumeError::NoSums)?;
        let (n_pixels, n_layers) = (h.n_pixels(), h.n_layers());
        // Also checks every pixel's samples in SUMS and SPP against the header's.
        let sums = decode_sums(bytes, h, capture.sample_count())?;
        let done = h.samples_per_pixel;
        capture
            .check_cluster_index()
            .map_err(|e| ResumeError::Damaged(e.problem.to_string()))?;
        let params = settings
            .clusters
            .expect("captures are traced with clusters");
        let cap = params.capacity();
        let mut state = RenderState::new(&settings);
        state.sums = sums;
        state.done = done;
        state.earlier_seconds = h
            .timings
            .iter()
            .filter(|t| t.stage == "trace")
            .map(|t| t.seconds)
            .sum();
        for layer in 0..n_layers {
            let view = capture.layer_clusters(layer);
            for p in 0..n_pixels {
                let clusters = view.of(p);
                if clusters.len() > params.max_clusters {
                    return Err(ResumeError::BadSums(format!(
                        "pixel {p} layer {layer} has {} clusters, more than {}",
                        clusters.len(),
                        params.max_clusters
                    )));
                }
                let slot = p * n_layers + layer;
                let items = &mut state.arena[slot * cap..slot * cap + clusters.len()];
                items.copy_from_slice(clusters);
                items.iter_mut().for_each(|c| c.set_outlier(false));
                state.lens[slot] = clusters.len() as u16;
            }
        }
        Ok((settings, state))
    }
}
