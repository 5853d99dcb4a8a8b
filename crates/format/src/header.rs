//! The self-describing capture header: everything needed to understand an archived
//! capture years later (image size, what each layer holds, the clustering parameters,
//! seed, scene identity, camera, timings). Stored with serde + bincode 2 in a fixed,
//! little-endian configuration (`formats/capture.md`, "Header").
//!
//! This module encodes, decodes and range-checks the header; it knows nothing of sections.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Largest width or height a capture may declare.
pub const MAX_DIMENSION: u32 = 65_536;
/// Largest number of path-vertex layers.
pub const MAX_LAYERS: u32 = 16;
/// Largest number of clusters kept per pixel layer.
pub const MAX_CLUSTERS_LIMIT: u32 = 255;
/// Largest encoded header, in bytes; a damaged length prefix cannot allocate more.
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// One path-vertex layer: samples whose light vertex index v lies in
/// `first_vertex..=last_vertex` (`None`: no upper bound, e.g. the paper's v ≥ 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayerDescription {
    pub name: String,
    pub first_vertex: u32,
    pub last_vertex: Option<u32>,
}

/// Which scene produced the capture.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneIdentity {
    pub name: String,
    /// A hash of every scene input file, written as `algorithm:hex` (empty if unknown).
    pub content_hash: String,
}

/// The pinhole camera the capture was rendered with (conventions in `docs/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraRecord {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    /// Full vertical field of view, degrees.
    pub fov_y_deg: f32,
}

impl Default for CameraRecord {
    fn default() -> Self {
        Self {
            eye: [0.0, 0.0, 1.0],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_y_deg: 45.0,
        }
    }
}

/// Wall time of one stage that produced the capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTiming {
    pub stage: String,
    pub seconds: f64,
}

/// The capture header. Field order is the encoded order; a minor format version may
/// only append fields at the end (readers ignore trailing header bytes of a newer minor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaptureHeader {
    pub width: u32,
    pub height: u32,
    /// What each layer means, in layer order.
    pub layers: Vec<LayerDescription>,
    /// Clusters kept per pixel per layer (paper default 8).
    pub max_clusters: u32,
    /// Samples taken per pixel.
    pub samples_per_pixel: u32,
    /// Samples per pixel added between cluster updates (paper default 4).
    pub batch_size: u32,
    /// Luminance similarity µ used while clustering, a fraction (paper default 0.5).
    pub mu: f32,
    /// Weight φ of the gradient change in the merge score (paper default 0.75).
    pub phi: f32,
    pub seed: u64,
    /// Path segments from the camera, Mitsuba's convention.
    pub max_depth: u32,
    /// Russian roulette starts after this many bounces.
    pub russian_roulette_depth: u32,
    /// Version of piaf that wrote the capture.
    pub piaf_version: String,
    pub scene: SceneIdentity,
    pub camera: CameraRecord,
    pub timings: Vec<StageTiming>,
    /// Free-form key/value metadata.
    pub metadata: BTreeMap<String, String>,
}

impl CaptureHeader {
    /// A header with the paper's defaults (docs/algorithm.md, "Defaults") for a `width`×`height` image.
    pub fn with_paper_defaults(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            layers: paper_layers(),
            max_clusters: 8,
            samples_per_pixel: 0,
            batch_size: 4,
            mu: 0.5,
            phi: 0.75,
            seed: 0,
            max_depth: 16,
            russian_roulette_depth: 3,
            piaf_version: String::new(),
            scene: SceneIdentity::default(),
            camera: CameraRecord::default(),
            timings: Vec::new(),
            metadata: BTreeMap::new(),
        }
    }

    pub fn n_layers(&self) -> usize {
        self.layers.len()
    }

    pub fn n_pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Checks every field against its valid range (`formats/capture.md`, "Header").
    pub fn check(&self) -> Result<(), HeaderProblem> {
        let bad = |field: &'static str, value: String| Err(HeaderProblem { field, value });
        if self.width == 0 || self.width > MAX_DIMENSION {
            return bad("width", self.width.to_string());
        }
        if self.height == 0 || self.height > MAX_DIMENSION {
            return bad("height", self.height.to_string());
        }
        let n_layers = self.layers.len() as u64;
        if n_layers == 0 || n_layers > MAX_LAYERS as u64 {
            return bad("layers", n_layers.to_string());
        }
        // The cluster index holds pixels × layers + 1 u32 offsets.
        let pixel_layers = self.width as u64 * self.height as u64 * n_layers;
        if pixel_layers >= u32::MAX as u64 {
            return bad("width × height × layers", pixel_layers.to_string());
        }
        if self.max_clusters == 0 || self.max_clusters > MAX_CLUSTERS_LIMIT {
            return bad("max_clusters", self.max_clusters.to_string());
        }
        if self.samples_per_pixel > crate::cluster::ClusterStatistics::MAX_SAMPLES {
            return bad("samples_per_pixel", self.samples_per_pixel.to_string());
        }
        if self.batch_size == 0 {
            return bad("batch_size", "0".into());
        }
        if !(self.mu.is_finite() && self.mu > 0.0) {
            return bad("mu", self.mu.to_string());
        }
        if !(self.phi.is_finite() && self.phi >= 0.0) {
            return bad("phi", self.phi.to_string());
        }
        Ok(())
    }
}

/// The paper's three layers: v = 1 (direct), v = 2 (one bounce), v ≥ 3 (merged).
pub fn paper_layers() -> Vec<LayerDescription> {
    vec![
        LayerDescription {
            name: "direct (v=1)".into(),
            first_vertex: 1,
            last_vertex: Some(1),
        },
        LayerDescription {
            name: "one bounce (v=2)".into(),
            first_vertex: 2,
            last_vertex: Some(2),
        },
        LayerDescription {
            name: "multiple bounces (v>=3)".into(),
            first_vertex: 3,
            last_vertex: None,
        },
    ]
}

/// A header field outside its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("header field {field} = {value} is out of range")]
pub struct HeaderProblem {
    pub field: &'static str,
    pub value: String,
}

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_fixed_int_encoding()
        .with_little_endian()
        .with_limit::<MAX_HEADER_BYTES>()
}

pub(crate) fn encode(header: &CaptureHeader) -> Vec<u8> {
    bincode::serde::encode_to_vec(header, bincode_config())
        .expect("a header of in-memory values always encodes")
}

/// Decodes a header, returning it and the number of bytes it used.
pub(crate) fn decode(bytes: &[u8]) -> Result<(CaptureHeader, usize), String> {
    bincode::serde::decode_from_slice::<CaptureHeader, _>(bytes, bincode_config())
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trips() {
        let mut h = CaptureHeader::with_paper_defaults(4, 3);
        h.metadata.insert("key".into(), "value".into());
        h.timings.push(StageTiming {
            stage: "trace".into(),
            seconds: 1.5,
        });
        let bytes = encode(&h);
        let (back, used) = decode(&bytes).unwrap();
        assert_eq!(back, h);
        assert_eq!(used, bytes.len());
    }

    #[test]
    fn truncated_header_is_an_error() {
        let bytes = encode(&CaptureHeader::with_paper_defaults(4, 3));
        for cut in 0..bytes.len() {
            assert!(decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn huge_length_prefix_does_not_allocate() {
        // width, height, then the layers Vec length: claim 2^60 layers.
        let mut bytes = vec![1, 0, 0, 0, 1, 0, 0, 0];
        bytes.extend_from_slice(&(1u64 << 60).to_le_bytes());
        assert!(decode(&bytes).is_err());
    }

    #[test]
    fn check_rejects_out_of_range_fields() {
        let ok = CaptureHeader::with_paper_defaults(4, 3);
        assert!(ok.check().is_ok());
        let mut h = ok.clone();
        h.width = 1_000_000_000;
        assert_eq!(h.check().unwrap_err().field, "width");
        let mut h = ok.clone();
        h.width = MAX_DIMENSION;
        h.height = MAX_DIMENSION;
        assert_eq!(h.check().unwrap_err().field, "width × height × layers");
        let mut h = ok.clone();
        h.layers.clear();
        assert_eq!(h.check().unwrap_err().field, "layers");
        let mut h = ok.clone();
        h.mu = f32::NAN;
        assert_eq!(h.check().unwrap_err().field, "mu");
        let mut h = ok;
        h.max_clusters = 0;
        assert_eq!(h.check().unwrap_err().field, "max_clusters");
    }
}
