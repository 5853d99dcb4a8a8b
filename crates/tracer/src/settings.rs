//! `RenderSettings`: what a render needs besides the scene (image size, samples, seed,
//! path and clustering parameters), their defaults for a scene, the checks a render
//! runs before it starts, and the memory a render of them takes.

use piaf_format::ClusterStatistics;

use crate::clusters::ClusterParams;
use crate::integrator::{Estimator, LightSampling, MAX_TRACE_LAYERS, PathSettings};
use crate::sampler::Sampler;
use crate::scene::Scene;
use crate::sums::sums_per_pixel;

/// Everything a render needs besides the scene.
#[derive(Debug, Clone)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel, 1..=2^31 − 1.
    pub spp: u32,
    pub seed: u64,
    pub path: PathSettings,
    /// `None` traces without clustering (for benchmarks) and writes no capture.
    pub clusters: Option<ClusterParams>,
    /// How samples draw their numbers.
    pub sampler: Sampler,
}

/// Settings a render refuses before it starts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid render setting: {0}")]
pub struct SettingsError(pub String);

impl RenderSettings {
    /// The scene's camera size and max depth, its default spp (else 16), seed 0, the
    /// paper's clustering, 3 layers, Russian roulette after 3 bounces, NEE + MIS with one
    /// light per vertex chosen by power.
    pub fn defaults_for(scene: &Scene) -> RenderSettings {
        RenderSettings {
            width: scene.camera.width,
            height: scene.camera.height,
            spp: scene.default_spp.unwrap_or(16),
            seed: 0,
            path: PathSettings {
                max_depth: scene.camera.max_depth.unwrap_or(16),
                rr_depth: 3,
                n_layers: 3,
                estimator: Estimator::NeeMis,
                light_sampling: LightSampling::OneByPower,
            },
            clusters: Some(ClusterParams::paper()),
            sampler: Sampler::Independent,
        }
    }

    /// An upper bound of the memory a render takes, in bytes: every pixel's sums (the
    /// capture's `SUMS`, written from where they are), at most `max_clusters` clusters
    /// and a count per pixel layer (the capture's clusters, also written in place), and
    /// at the end the capture's other sections and the image. The work buffers of the
    /// rows being traced (one row per thread) are left out: a few hundred bytes per
    /// pixel of a row.
    pub fn memory_estimate(&self) -> u64 {
        let pixels = self.width as u64 * self.height as u64;
        let layers = self.path.n_layers as u64;
        let cluster = std::mem::size_of::<ClusterStatistics>() as u64;
        let kept = self.clusters.map_or(0, |c| c.max_clusters as u64);
        let sums = 8 * sums_per_pixel(self.path.n_layers) as u64;
        let clusters = layers * (2 + kept * cluster);
        // Cluster index and texture per layer; depth, normal, emission, radiance, SPP.
        let sections = layers * (4 + 12) + 4 + 12 + 12 + 12 + 4;
        let image = 12;
        pixels * (sums + clusters + sections + image)
    }

    pub fn check(&self) -> Result<(), SettingsError> {
        let bad = |m: String| Err(SettingsError(m));
        if self.spp == 0 || self.spp > ClusterStatistics::MAX_SAMPLES {
            return bad(format!(
                "spp = {} must lie in 1..=2147483647 (the 31-bit cluster count)",
                self.spp
            ));
        }
        if self.width == 0
            || self.height == 0
            || self.width > piaf_format::MAX_DIMENSION
            || self.height > piaf_format::MAX_DIMENSION
        {
            return bad(format!(
                "{} × {} pixels: each side must lie in 1..=65536",
                self.width, self.height
            ));
        }
        if self.path.max_depth == 0 {
            return bad("max depth must be at least 1".into());
        }
        if self.path.n_layers == 0 || self.path.n_layers > MAX_TRACE_LAYERS {
            return bad(format!(
                "layers = {} must lie in 1..={MAX_TRACE_LAYERS}",
                self.path.n_layers
            ));
        }
        if let Some(c) = &self.clusters {
            if c.max_clusters == 0 || c.max_clusters > piaf_format::MAX_CLUSTERS_LIMIT as usize {
                return bad(format!(
                    "max clusters = {} must lie in 1..=255",
                    c.max_clusters
                ));
            }
            if c.batch == 0 || c.batch > 256 {
                return bad(format!("batch = {} must lie in 1..=256", c.batch));
            }
            if !(c.mu.is_finite() && c.mu > 0.0) {
                return bad(format!("mu = {} must be a positive number", c.mu));
            }
            if !(c.phi.is_finite() && c.phi >= 0.0) {
                return bad(format!("phi = {} must be a non-negative number", c.phi));
            }
        }
        Ok(())
    }
}
