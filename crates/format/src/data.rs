//! `CaptureData`, an owned capture in memory, and `CaptureBuilder`, which assembles one
//! pixel layer at a time. Writers (the tracer, synthetic test captures) fill these and
//! hand them to [`crate::write`]; readers use [`crate::capture::Capture`] instead.
//! [`CaptureData::verify`] checks them against the invariants of [`crate::invariants`]
//! before they are written.
//!
//! Buffers that are per pixel layer (the cluster index, the texture buffers) are stored
//! layer-major: element `layer × width × height + pixel_idx`, with
//! `pixel_idx = row × width + column` and row 0 at the top.

use crate::cluster::ClusterStatistics;
use crate::header::CaptureHeader;
use crate::invariants::{Views, check_invariants};

/// A section this build does not interpret, kept byte for byte (a newer minor's).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraSection {
    pub tag: [u8; 8],
    pub element_type: u32,
    pub element_size: u32,
    pub bytes: Vec<u8>,
}

/// A section this build does not interpret, borrowed (see [`CaptureParts`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtraSectionRef<'a> {
    pub tag: [u8; 8],
    pub element_type: u32,
    pub element_size: u32,
    pub bytes: &'a [u8],
}

impl ExtraSection {
    pub fn borrowed(&self) -> ExtraSectionRef<'_> {
        ExtraSectionRef {
            tag: self.tag,
            element_type: self.element_type,
            element_size: self.element_size,
            bytes: &self.bytes,
        }
    }
}

/// A whole capture in memory, every section as a vector.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureData {
    pub header: CaptureHeader,
    /// CSR offsets into `clusters`, `n_layers × n_pixels + 1` entries, layer-major.
    pub cluster_index: Vec<u32>,
    pub clusters: Vec<ClusterStatistics>,
    /// Distance from the eye to the first hit, per pixel (0 where no sample hit).
    pub depth: Vec<f32>,
    /// Shading normal of the first hit, per pixel (0 where no sample hit).
    pub normal: Vec<[f32; 3]>,
    /// Texture buffer T, per pixel layer, layer-major.
    pub texture: Vec<[f32; 3]>,
    /// Mean emission seen directly by the camera, per pixel.
    pub emission: Vec<[f32; 3]>,
    /// Mean path-traced radiance, per pixel.
    pub radiance: Vec<[f32; 3]>,
    /// Samples taken, per pixel.
    pub sample_count: Vec<u32>,
    /// Sections of a newer minor version, passed through unchanged.
    pub extra_sections: Vec<ExtraSection>,
}

impl CaptureData {
    /// The clusters of pixel `pixel_idx` in `layer`, darkest first. Clamped like
    /// [`crate::capture::Capture::cluster_range`]: data copied from an unverified capture
    /// ([`crate::capture::Capture::to_data`]) may hold a damaged index, which gives a wrong slice
    /// here, never a panic. [`CaptureData::check_consistent`] reports it.
    pub fn clusters_of(&self, layer: usize, pixel_idx: usize) -> &[ClusterStatistics] {
        let i = layer * self.header.n_pixels() + pixel_idx;
        let n = self.clusters.len();
        let start = (self.cluster_index[i] as usize).min(n);
        let end = (self.cluster_index[i + 1] as usize).clamp(start, n);
        &self.clusters[start..end]
    }

    /// Every section borrowed, to be written or verified.
    pub fn parts(&self) -> CaptureParts<'_> {
        CaptureParts {
            header: &self.header,
            cluster_index: &self.cluster_index,
            clusters: vec![&self.clusters],
            depth: &self.depth,
            normal: &self.normal,
            texture: &self.texture,
            emission: &self.emission,
            radiance: &self.radiance,
            sample_count: &self.sample_count,
            extra_sections: self
                .extra_sections
                .iter()
                .map(ExtraSection::borrowed)
                .collect(),
        }
    }

    /// [`CaptureParts::check_consistent`] of this data.
    pub fn check_consistent(&self) -> Result<(), String> {
        self.parts().check_consistent()
    }

    /// [`CaptureParts::verify`] of this data.
    pub fn verify(&self) -> Result<(), String> {
        self.parts().verify()
    }
}

/// A capture about to be written, every section borrowed: from a [`CaptureData`], or
/// from where a writer keeps it, so that writing needs no second copy. The cluster
/// section is given as consecutive pieces (a render keeps one per layer and image row);
/// the file holds them one after the other.
#[derive(Debug, Clone)]
pub struct CaptureParts<'a> {
    pub header: &'a CaptureHeader,
    /// CSR offsets into the concatenated `clusters`, layer-major.
    pub cluster_index: &'a [u32],
    pub clusters: Vec<&'a [ClusterStatistics]>,
    pub depth: &'a [f32],
    pub normal: &'a [[f32; 3]],
    pub texture: &'a [[f32; 3]],
    pub emission: &'a [[f32; 3]],
    pub radiance: &'a [[f32; 3]],
    pub sample_count: &'a [u32],
    pub extra_sections: Vec<ExtraSectionRef<'a>>,
}

impl CaptureParts<'_> {
    /// Clusters in all pieces.
    pub fn n_clusters(&self) -> usize {
        self.clusters.iter().map(|p| p.len()).sum()
    }

    /// Checks that every buffer has the length the header implies and that the cluster
    /// index is a valid CSR index, so the parts can be written as a valid capture.
    pub fn check_consistent(&self) -> Result<(), String> {
        self.header.check().map_err(|e| e.to_string())?;
        let pixels = self.header.n_pixels();
        let pixel_layers = pixels * self.header.n_layers();
        let lengths = [
            ("cluster_index", self.cluster_index.len(), pixel_layers + 1),
            ("depth", self.depth.len(), pixels),
            ("normal", self.normal.len(), pixels),
            ("texture", self.texture.len(), pixel_layers),
            ("emission", self.emission.len(), pixels),
            ("radiance", self.radiance.len(), pixels),
            ("sample_count", self.sample_count.len(), pixels),
        ];
        for (name, found, expected) in lengths {
            if found != expected {
                return Err(format!("{name} has {found} elements, expected {expected}"));
            }
        }
        crate::invariants::check_cluster_index(
            self.cluster_index,
            self.n_clusters(),
            self.header.max_clusters,
        )
    }

    /// What [`Capture::verify`](crate::capture::Capture::verify) checks, on parts about
    /// to be written (but no checksums: the writer computes them): the buffer lengths,
    /// the cluster index and invariants 2–5 of the spec. Writers call it before the
    /// rename, so that piaf never leaves a capture under its final name that its own
    /// `--verify` would reject.
    pub fn verify(&self) -> Result<(), String> {
        self.check_consistent()?;
        check_invariants(&Views {
            header: self.header,
            cluster_index: self.cluster_index,
            clusters: self.clusters.clone(),
            sample_count: self.sample_count,
            depth: self.depth,
            normal: self.normal,
            texture: self.texture,
            emission: self.emission,
            radiance: self.radiance,
        })
    }

    /// An owned copy, the pieces of the cluster section joined.
    pub fn to_data(&self) -> CaptureData {
        let mut clusters = Vec::with_capacity(self.n_clusters());
        self.clusters
            .iter()
            .for_each(|p| clusters.extend_from_slice(p));
        CaptureData {
            header: self.header.clone(),
            cluster_index: self.cluster_index.to_vec(),
            clusters,
            depth: self.depth.to_vec(),
            normal: self.normal.to_vec(),
            texture: self.texture.to_vec(),
            emission: self.emission.to_vec(),
            radiance: self.radiance.to_vec(),
            sample_count: self.sample_count.to_vec(),
            extra_sections: self
                .extra_sections
                .iter()
                .map(|e| ExtraSection {
                    tag: e.tag,
                    element_type: e.element_type,
                    element_size: e.element_size,
                    bytes: e.bytes.to_vec(),
                })
                .collect(),
        }
    }
}

/// Assembles a [`CaptureData`]: set the clusters of each pixel layer in any order, fill
/// the per-pixel buffers, then [`CaptureBuilder::build`].
#[derive(Debug, Clone)]
pub struct CaptureBuilder {
    pub header: CaptureHeader,
    /// Clusters of each pixel layer, layer-major.
    pub pixel_layer_clusters: Vec<Vec<ClusterStatistics>>,
    pub depth: Vec<f32>,
    pub normal: Vec<[f32; 3]>,
    pub texture: Vec<[f32; 3]>,
    pub emission: Vec<[f32; 3]>,
    pub radiance: Vec<[f32; 3]>,
    pub sample_count: Vec<u32>,
    pub extra_sections: Vec<ExtraSection>,
}

impl CaptureBuilder {
    /// Every buffer sized for `header` and zeroed; no clusters.
    pub fn new(header: CaptureHeader) -> Self {
        let pixels = header.n_pixels();
        let pixel_layers = pixels * header.n_layers();
        Self {
            pixel_layer_clusters: vec![Vec::new(); pixel_layers],
            depth: vec![0.0; pixels],
            normal: vec![[0.0; 3]; pixels],
            texture: vec![[0.0; 3]; pixel_layers],
            emission: vec![[0.0; 3]; pixels],
            radiance: vec![[0.0; 3]; pixels],
            sample_count: vec![0; pixels],
            extra_sections: Vec::new(),
            header,
        }
    }

    /// Index of (`layer`, `pixel_idx`) in the layer-major per-pixel-layer buffers.
    pub fn pixel_layer_idx(&self, layer: usize, pixel_idx: usize) -> usize {
        layer * self.header.n_pixels() + pixel_idx
    }

    pub fn set_clusters(&mut self, layer: usize, pixel_idx: usize, clusters: &[ClusterStatistics]) {
        let i = self.pixel_layer_idx(layer, pixel_idx);
        self.pixel_layer_clusters[i] = clusters.to_vec();
    }

    /// Flattens the clusters into the CSR index and checks the result.
    pub fn build(self) -> Result<CaptureData, String> {
        let total: usize = self.pixel_layer_clusters.iter().map(Vec::len).sum();
        if total > u32::MAX as usize {
            return Err(format!("{total} clusters exceed the u32 cluster index"));
        }
        let mut cluster_index = Vec::with_capacity(self.pixel_layer_clusters.len() + 1);
        let mut clusters = Vec::with_capacity(total);
        cluster_index.push(0);
        for pl in &self.pixel_layer_clusters {
            clusters.extend_from_slice(pl);
            cluster_index.push(clusters.len() as u32);
        }
        let data = CaptureData {
            header: self.header,
            cluster_index,
            clusters,
            depth: self.depth,
            normal: self.normal,
            texture: self.texture,
            emission: self.emission,
            radiance: self.radiance,
            sample_count: self.sample_count,
            extra_sections: self.extra_sections,
        };
        data.check_consistent()?;
        Ok(data)
    }
}
