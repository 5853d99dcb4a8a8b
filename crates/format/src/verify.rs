//! `Capture::verify`: the O(file size) checks that opening skips — every section's CRC-32
//! and the cluster invariants of the spec (`formats/capture.md`, "Invariants").

use crate::capture::Capture;
use crate::error::{CaptureError, Problem};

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
        let header = self.header();
        let width = header.width as usize;
        let at = |pixel: usize| format!("pixel ({}, {})", pixel % width, pixel / width);
        let spp = self.sample_count();
        for layer in 0..header.n_layers() {
            for (pixel, &n_pixel) in spp.iter().enumerate() {
                let clusters = self.clusters_of(layer, pixel);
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
        let finite3 = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
        let buffers: [(&str, Option<usize>); 5] = [
            (
                "DEPTH",
                self.depth().iter().position(|d| !d.is_finite() || *d < 0.0),
            ),
            ("NORMAL", self.normal().iter().position(|v| !finite3(v))),
            ("TEXTURE", self.texture().iter().position(|v| !finite3(v))),
            ("EMISSION", self.emission().iter().position(|v| !finite3(v))),
            ("RADIANCE", self.radiance().iter().position(|v| !finite3(v))),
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
}
