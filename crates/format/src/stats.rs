//! `CaptureStatistics`: the figures of the paper's Table 2 (clusters, single-sample
//! clusters, memory, outliers) plus a histogram of clusters per pixel layer and each
//! layer's share of the image energy. Read-only over an opened capture.

use serde::Serialize;

use crate::capture::Capture;
use crate::error::CaptureError;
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
    /// The figures of `capture`, after checking its cluster index (O(pixels), reading
    /// only `CLINDEX`): opening checks only the index's two ends, and a damaged step
    /// would make the figures wrong. A damaged index is a typed error.
    pub fn try_of(capture: &Capture) -> Result<Self, CaptureError> {
        capture.check_cluster_index()?;
        Ok(Self::of(capture))
    }

    /// The figures of `capture` without checking its cluster index first. Never panics:
    /// on a damaged index (a pixel layer with more than `max_clusters` clusters) those
    /// pixel layers are counted in the histogram's last bin, and the figures are only as
    /// right as the index. Prefer [`CaptureStatistics::try_of`].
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
                // Opening does not check the steps of the index (verify does), so a
                // damaged step can give a pixel layer more clusters than the histogram has
                // bins: it goes in the last one instead of indexing past the end.
                let bin = clusters.len().min(histogram.len() - 1);
                histogram[bin] += 1;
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
    use crate::error::Problem;

    /// The offset of `CLINDEX[i]` in the bytes of a capture.
    fn index_entry(bytes: &[u8], i: usize) -> usize {
        let c = Capture::from_bytes(bytes).unwrap();
        let e = c
            .sections()
            .iter()
            .find(|e| e.kind() == Some(SectionKind::ClusterIndex))
            .unwrap();
        e.offset as usize + 4 * i
    }

    /// Issue 14: one 4-byte edit of CLINDEX[1], no CRC fixed, opens (opening reads only
    /// the index's ends) and made the statistics index their histogram past its end.
    #[test]
    fn a_damaged_cluster_index_step_is_an_error_not_a_panic() {
        // At most 2 clusters per pixel layer; CLINDEX[1] set to the last offset gives the
        // first pixel layer every cluster of the capture.
        let data = crate::example::random_capture(4, 4, 3, 2, 8, 1);
        let n_clusters = data.clusters.len() as u32;
        assert!(n_clusters > 3);
        let mut bytes = data.to_bytes().unwrap();
        let at = index_entry(&bytes, 1);
        bytes[at..at + 4].copy_from_slice(&n_clusters.to_le_bytes());
        let capture = Capture::from_bytes(&bytes).expect("opening checks only the index ends");
        let stats = CaptureStatistics::of(&capture);
        assert_eq!(stats.clusters_per_pixel_layer.len(), 3);
        let err = CaptureStatistics::try_of(&capture).unwrap_err();
        assert!(matches!(err.problem, Problem::ClusterIndex(_)), "{err}");
        assert!(err.to_string().contains("pixel layer 0"), "{err}");
    }

    #[test]
    fn try_of_a_sound_capture_is_of() {
        let capture = Capture::from_data(&crate::example::tiny_capture()).unwrap();
        assert_eq!(
            CaptureStatistics::try_of(&capture).unwrap(),
            CaptureStatistics::of(&capture)
        );
    }
}
