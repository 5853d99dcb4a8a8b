//! `Capture::verify`: the O(file size) checks that opening skips — every section's CRC-32
//! and the cluster invariants of the spec (`formats/capture.md`, "Invariants"). The
//! invariants themselves are in [`crate::invariants`], which `CaptureData::verify` (in
//! `data.rs`) checks on data about to be written.

use crate::capture::Capture;
use crate::error::{CaptureError, Problem};
use crate::invariants::{check_cluster_index, check_invariants};

impl Capture {
    /// Checks every step of the cluster index (never decreasing, at most `max_clusters`
    /// per pixel layer): O(pixels), reading only `CLINDEX`. Stages that walk every pixel
    /// layer call it before they start; `verify` includes it.
    pub fn check_cluster_index(&self) -> Result<(), CaptureError> {
        check_cluster_index(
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
    ///
    /// The checksums and the rest read the file independently, so they run side by side
    /// on two threads (about 0.15 s and 0.1 s at 1024², 16 spp); the first
    /// failure in the order above is the one reported.
    pub fn verify(&self) -> Result<(), CaptureError> {
        let (checksums, rest) = std::thread::scope(|scope| {
            let checksums = scope.spawn(|| self.check_checksums());
            let rest = self.check_cluster_index().and_then(|()| {
                self.check_invariants()
                    .map_err(|what| self.error(Problem::Invariant(what)))
            });
            (checksums.join(), rest)
        });
        checksums.unwrap_or_else(|panic| std::panic::resume_unwind(panic))?;
        rest
    }

    fn check_checksums(&self) -> Result<(), CaptureError> {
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
        Ok(())
    }

    fn check_invariants(&self) -> Result<(), String> {
        check_invariants(&self.views(self.header()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::example::tiny_capture;

    /// Issue 14: a capture whose `SPP` (and cluster counts) disagree with the header's
    /// samples per pixel passed `--verify`, and `merge`, which adds counts under the
    /// headers' total, then overflowed a 31-bit count.
    #[test]
    fn verify_checks_spp_against_the_header() {
        let mut data = tiny_capture();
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
        tiny_capture().write_atomic(&path).unwrap();
        let before = std::fs::read(&path).unwrap();
        let mut data = tiny_capture();
        data.radiance[0] = [f32::INFINITY, 0.0, 0.0];
        let err = data.write_atomic(&path).unwrap_err();
        assert!(err.to_string().contains("RADIANCE element 0"), "{err}");
        let mut data = tiny_capture();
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
