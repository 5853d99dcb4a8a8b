//! `CaptureStatistics`: the figures of the paper's Table 2 (clusters, single-sample
//! clusters, memory, outliers) plus a histogram of clusters per pixel layer and each
//! layer's share of the image energy. Read-only over an opened capture.

use serde::Serialize;

use crate::capture::Capture;
use crate::layout::SectionKind;

/// Figures of one layer.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayerStatistics {
    pub name: String,
    pub n_clusters: u64,
    pub n_single_sample_clusters: u64,
    pub n_samples: u64,
    pub n_outlier_clusters: u64,
    pub n_outlier_samples: u64,
    /// Mean over pixels of Σ cluster radiance / pixel samples: this layer's share of the
    /// path-traced image, linear RGB (outliers included).
    pub mean_radiance: [f64; 3],
}

/// Figures of a whole capture (the paper's Table 2 and more).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaptureStatistics {
    pub n_clusters: u64,
    pub n_single_sample_clusters: u64,
    /// Bytes of the `CLUSTERS` section.
    pub cluster_bytes: u64,
    /// Bytes of the `CLINDEX` section.
    pub index_bytes: u64,
    /// Bytes of the G-buffers: depth, normal, texture, emission, radiance, sample counts.
    pub gbuffer_bytes: u64,
    pub n_samples: u64,
    pub n_outlier_samples: u64,
    pub n_outlier_clusters: u64,
    /// Share of samples in clusters flagged as outliers, 0..1.
    pub outlier_sample_share: f64,
    /// `histogram[k]`: pixel layers holding k clusters, k = 0..=max_clusters.
    pub clusters_per_pixel_layer: Vec<u64>,
    pub layers: Vec<LayerStatistics>,
}

impl CaptureStatistics {
    pub fn of(capture: &Capture) -> Self {
        let header = capture.header();
        let n_pixels = header.n_pixels();
        let spp = capture.sample_count();
        let mut histogram = vec![0u64; header.max_clusters as usize + 1];
        let mut layers = Vec::with_capacity(header.n_layers());
        for (layer, description) in header.layers.iter().enumerate() {
            let mut s = LayerStatistics {
                name: description.name.clone(),
                n_clusters: 0,
                n_single_sample_clusters: 0,
                n_samples: 0,
                n_outlier_clusters: 0,
                n_outlier_samples: 0,
                mean_radiance: [0.0; 3],
            };
            for (pixel, &n_pixel) in spp.iter().enumerate() {
                let clusters = capture.clusters_of(layer, pixel);
                // A damaged index (which only `verify` reports) can give a pixel layer
                // more than max_clusters; the histogram shows it rather than panicking.
                if clusters.len() >= histogram.len() {
                    histogram.resize(clusters.len() + 1, 0);
                }
                histogram[clusters.len()] += 1;
                let mut sum = [0.0f64; 3];
                for c in clusters {
                    let n = c.n_samples() as u64;
                    s.n_clusters += 1;
                    s.n_samples += n;
                    s.n_single_sample_clusters += (n == 1) as u64;
                    if c.is_outlier() {
                        s.n_outlier_clusters += 1;
                        s.n_outlier_samples += n;
                    }
                    for (acc, v) in sum.iter_mut().zip(c.radiance) {
                        *acc += v as f64;
                    }
                }
                if n_pixel > 0 {
                    for (m, v) in s.mean_radiance.iter_mut().zip(sum) {
                        *m += v / n_pixel as f64 / n_pixels as f64;
                    }
                }
            }
            layers.push(s);
        }
        let section_bytes = |kind: SectionKind| {
            capture
                .sections()
                .iter()
                .find(|e| e.kind() == Some(kind))
                .map_or(0, |e| e.length)
        };
        let gbuffer_bytes = [
            SectionKind::Depth,
            SectionKind::Normal,
            SectionKind::Texture,
            SectionKind::Emission,
            SectionKind::Radiance,
            SectionKind::SampleCount,
        ]
        .into_iter()
        .map(section_bytes)
        .sum();
        let n_samples: u64 = layers.iter().map(|l| l.n_samples).sum();
        let n_outlier_samples: u64 = layers.iter().map(|l| l.n_outlier_samples).sum();
        Self {
            n_clusters: layers.iter().map(|l| l.n_clusters).sum(),
            n_single_sample_clusters: layers.iter().map(|l| l.n_single_sample_clusters).sum(),
            cluster_bytes: section_bytes(SectionKind::Clusters),
            index_bytes: section_bytes(SectionKind::ClusterIndex),
            gbuffer_bytes,
            n_samples,
            n_outlier_samples,
            n_outlier_clusters: layers.iter().map(|l| l.n_outlier_clusters).sum(),
            outlier_sample_share: if n_samples == 0 {
                0.0
            } else {
                n_outlier_samples as f64 / n_samples as f64
            },
            clusters_per_pixel_layer: histogram,
            layers,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Capture, random_capture};

    #[test]
    fn a_damaged_index_step_past_max_clusters_is_counted_not_a_panic() {
        let data = random_capture(4, 3, 3, 2, 8, 1);
        let mut bytes = data.to_bytes().unwrap();
        let index = Capture::from_bytes(&bytes).unwrap().sections()[0];
        assert_eq!(index.kind(), Some(SectionKind::ClusterIndex));
        // CLINDEX[1..=6] = 0 gives pixel layer 6 the clusters of the first seven, at
        // least one each: more than max_clusters = 2.
        let start = index.offset as usize + 4;
        bytes[start..start + 24].fill(0);
        let capture = Capture::from_bytes(&bytes).unwrap();
        assert!(capture.verify().is_err());
        let stats = CaptureStatistics::of(&capture);
        assert!(stats.clusters_per_pixel_layer.len() > 3);
    }
}
