//! Continuing a render from the capture it wrote (`formats/capture.md`, section `SUMS`).
//!
//! A capture's clusters are exactly the tracer's cluster state after a pass (they are
//! stored as the tracer holds them), but its images are f32 means. The optional `SUMS`
//! section keeps the tracer's f64 per-pixel sums, so that a resumed render continues
//! bit for bit: same sums, same clusters, same sample streams (`SampleStream(seed, pixel,
//! sample)`), same merge points (every `batch` samples).

use piaf_format::{Capture, CaptureHeader, SUMS_TAG};

use crate::cluster_rows::ClusterRows;
use crate::clusters::{ClusterParams, GradientDifference};
use crate::integrator::{Estimator, LightSampling, PathSettings};
use crate::render::RenderState;
use crate::sampler::Sampler;
use crate::settings::RenderSettings;
use crate::sums::decode_sums;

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
    // Captures written before the choice of sampler existed used independent numbers.
    let sampler = match h.metadata.get("sampler").map(String::as_str) {
        None | Some("Independent") => Sampler::Independent,
        Some("Sobol") => Sampler::Sobol,
        Some(v) => return Err(unknown("sampler", v)),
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
        sampler,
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
        let n_layers = h.n_layers();
        // Also checks every pixel's samples in SUMS and SPP against the header's.
        let sums = decode_sums(bytes, h, capture.sample_count()).map_err(ResumeError::BadSums)?;
        let done = h.samples_per_pixel;
        capture
            .check_cluster_index()
            .map_err(|e| ResumeError::Damaged(e.problem.to_string()))?;
        let params = settings
            .clusters
            .expect("captures are traced with clusters");
        let mut state = RenderState::new(&settings);
        state.sums = sums;
        state.done = done;
        state.earlier_seconds = h
            .timings
            .iter()
            .filter(|t| t.stage == "trace")
            .map(|t| t.seconds)
            .sum();
        let views: Vec<_> = (0..n_layers).map(|l| capture.layer_clusters(l)).collect();
        let (w, rows) = (h.width as usize, h.height as usize);
        state.clusters = ClusterRows::from_fn(w, rows, n_layers, |layer, p, out| {
            let clusters = views[layer].of(p);
            if clusters.len() > params.max_clusters {
                return Err(ResumeError::BadSums(format!(
                    "pixel {p} layer {layer} has {} clusters, more than {}",
                    clusters.len(),
                    params.max_clusters
                )));
            }
            out.extend(clusters.iter().map(|c| {
                let mut c = *c;
                c.set_outlier(false);
                c
            }));
            Ok(())
        })?;
        Ok((settings, state))
    }
}
