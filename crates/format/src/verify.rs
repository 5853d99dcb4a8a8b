//! `Capture::verify`: the O(file size) checks that opening skips — every section's CRC-32
//! and the cluster invariants of the spec (`formats/capture.md`, "Invariants"); and
//! `CaptureData::verify`, the same invariants on data about to be written.

use crate::capture::Capture;
use crate::cluster::ClusterStatistics;
use crate::data::CaptureData;
use crate::error::{CaptureError, Problem};
use crate::header::CaptureHeader;

impl Capture {
    /// Checks every step of the cluster index (never decreasing, at most `max_clusters`
    /// per pixel layer): O(pixels), reading only `CLINDEX`. Stages that walk every pixel
    /// layer call it before they start; `verify` includes it.
    pub fn check_cluster_index(&self) -> Result<(), CaptureError> {
        crate::capture::check_cluster_index(
            self.cluster_index(),
            self.clusters().len(),
            self.header().max_clusters,
        )
        .map_err(|what| self.error(Problem::ClusterIndex(what)))
    }

    /// Checks every section checksum, then the cluster index, then every invariant: each
    /// cluster holds at least one sample, has finite sums and 0 ≤ min ≤ max; the clusters
    /// of a pixel layer are sorted and disjoint in luminance (max of one ≤ min of the
    /// next); the counts of every pixel layer sum to that pixel's samples; G-buffers are
    /// finite.
    pub fn verify(&self) -> Result<(), CaptureError> {
        let bytes = self.bytes();
        for e in self.sections() {
            let data = &bytes[e.offset as usize..(e.offset + e.length) as usize];
            let computed = crc32fast::hash(data);
            if computed != e.crc32 {
                return Err(self.error(Problem::SectionChecksum {
                    tag: e.tag_name(),
                    stored: e.crc32,
                    computed,
                }));
            }
        }
        self.check_cluster_index()?;
        self.check_invariants()
            .map_err(|what| self.error(Problem::Invariant(what)))
    }

    fn check_invariants(&self) -> Result<(), String> {
        check_invariants(&Views {
            header: self.header(),
            cluster_index: self.cluster_index(),
            clusters: self.clusters(),
            sample_count: self.sample_count(),
            depth: self.depth(),
            normal: self.normal(),
            texture: self.texture(),
            emission: self.emission(),
            radiance: self.radiance(),
        })
    }
}

impl CaptureData {
    /// What [`Capture::verify`] checks, on data about to be written (but no checksums:
    /// the writer computes them): the buffer lengths, the cluster index and invariants
    /// 2–5 of the spec. Writers call it before the rename, so that piaf never leaves a
    /// capture under its final name that its own `--verify` would reject.
    pub fn verify(&self) -> Result<(), String> {
        self.check_consistent()?;
        check_invariants(&Views {
            header: &self.header,
            cluster_index: &self.cluster_index,
            clusters: &self.clusters,
            sample_count: &self.sample_count,
            depth: &self.depth,
            normal: &self.normal,
            texture: &self.texture,
            emission: &self.emission,
            radiance: &self.radiance,
        })
    }
}

/// The sections the invariants are about, from a mapped capture or owned data. The
/// lengths match the header and the cluster index is valid (checked before).
pub(crate) struct Views<'a> {
    pub header: &'a CaptureHeader,
    pub cluster_index: &'a [u32],
    pub clusters: &'a [ClusterStatistics],
    pub sample_count: &'a [u32],
    pub depth: &'a [f32],
    pub normal: &'a [[f32; 3]],
    pub texture: &'a [[f32; 3]],
    pub emission: &'a [[f32; 3]],
    pub radiance: &'a [[f32; 3]],
}

/// Invariants 2–5 of the spec, and every pixel's `SPP` equal to the header's samples
/// per pixel (merge and resume add per-pixel counts under the header's total, so a
/// pixel with more samples than the header says could overflow a 31-bit count).
pub(crate) fn check_invariants(v: &Views<'_>) -> Result<(), String> {
    let header = v.header;
    let width = header.width as usize;
    let n_pixels = header.n_pixels();
    let at = |pixel: usize| format!("pixel ({}, {})", pixel % width, pixel / width);
    let spp = v.sample_count;
    for layer in 0..header.n_layers() {
        for (pixel, &n_pixel) in spp.iter().enumerate() {
            let i = layer * n_pixels + pixel;
            let clusters =
                &v.clusters[v.cluster_index[i] as usize..v.cluster_index[i + 1] as usize];
            let mut total: u64 = 0;
            for (k, c) in clusters.iter().enumerate() {
                let finite = c
                    .radiance
                    .iter()
                    .chain(&c.irradiance)
                    .all(|v| v.is_finite())
                    && c.min.is_finite()
                    && c.max.is_finite();
                if c.n_samples() == 0 || !finite || !(0.0 <= c.min && c.min <= c.max) {
                    return Err(format!(
                        "{} layer {layer} cluster {k}: {} samples, luminance {}..{}, finite sums: {finite}",
                        at(pixel),
                        c.n_samples(),
                        c.min,
                        c.max
                    ));
                }
                if k > 0 && clusters[k - 1].max > c.min {
                    return Err(format!(
                        "{} layer {layer}: clusters {} and {k} are not sorted by luminance ({} > {})",
                        at(pixel),
                        k - 1,
                        clusters[k - 1].max,
                        c.min
                    ));
                }
                total += c.n_samples() as u64;
            }
            if total != n_pixel as u64 {
                return Err(format!(
                    "{} layer {layer}: cluster counts sum to {total}, the pixel has {n_pixel} samples",
                    at(pixel)
                ));
            }
        }
    }
    // After the clusters, so that a pixel whose SPP disagrees with its own clusters is
    // reported as that (the more specific message).
    if let Some(p) = spp.iter().position(|&n| n != header.samples_per_pixel) {
        return Err(format!(
            "{} has {} samples in SPP, the header says {} samples per pixel",
            at(p),
            spp[p],
            header.samples_per_pixel
        ));
    }
    let finite3 = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
    let buffers: [(&str, Option<usize>); 5] = [
        (
            "DEPTH",
            v.depth.iter().position(|d| !d.is_finite() || *d < 0.0),
        ),
        ("NORMAL", v.normal.iter().position(|v| !finite3(v))),
        ("TEXTURE", v.texture.iter().position(|v| !finite3(v))),
        ("EMISSION", v.emission.iter().position(|v| !finite3(v))),
        ("RADIANCE", v.radiance.iter().position(|v| !finite3(v))),
    ];
    for (name, bad) in buffers {
        if let Some(i) = bad {
            return Err(format!(
                "{name} element {i} is not finite (or a negative depth)"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 14: a capture whose `SPP` (and cluster counts) disagree with the header's
    /// samples per pixel passed `--verify`, and `merge`, which adds counts under the
    /// headers' total, then overflowed a 31-bit count.
    #[test]
    fn verify_checks_spp_against_the_header() {
        let mut data = crate::tiny_capture();
        data.header.samples_per_pixel = 1;
        let capture = Capture::from_bytes(&data.to_bytes().unwrap()).unwrap();
        let err = capture.verify().unwrap_err();
        assert!(matches!(err.problem, Problem::Invariant(_)), "{err}");
        assert!(err.to_string().contains("header says 1"), "{err}");
        assert!(data.verify().unwrap_err().contains("header says 1"));
    }

    /// What `--verify` would reject is refused before the rename, and an earlier file of
    /// that name stays.
    #[test]
    fn writing_refuses_data_that_verify_would_reject() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.capture");
        crate::tiny_capture().write_atomic(&path).unwrap();
        let before = std::fs::read(&path).unwrap();
        let mut data = crate::tiny_capture();
        data.radiance[0] = [f32::INFINITY, 0.0, 0.0];
        let err = data.write_atomic(&path).unwrap_err();
        assert!(err.to_string().contains("RADIANCE element 0"), "{err}");
        let mut data = crate::tiny_capture();
        data.clusters[0].radiance[1] = f32::NAN;
        assert!(data.write_atomic(&path).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), before);
        // The same for a capture rewritten from an opened (unverified) one.
        let capture = Capture::from_bytes(&data.to_bytes().unwrap()).unwrap();
        let err = capture.write_atomic(&path, capture.header()).unwrap_err();
        assert!(err.to_string().contains("finite sums: false"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), before);
    }
}
