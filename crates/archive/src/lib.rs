//! Archives of piaf captures (`formats/archive.md` is their specification): a capture
//! compressed to a fraction of its size, in a self-describing container that decodes to
//! the capture's exact bytes, for keeping renders and comparing them years later.
//!
//! [`encode`] turns a [`Capture`] (or [`encode_data`] a [`CaptureData`]) into an archive;
//! [`decode`] gives back the capture's bytes, [`decode_capture`] the capture itself, in
//! memory. Each section is transformed by what it holds (the cluster index as steps,
//! the clusters' fields apart, images predicted from their neighbours, floats as byte
//! planes) before zstd. `SUMS` is left out unless asked ([`ArchiveOptions::keep_sums`]);
//! [`Precision::F16`] rounds the clusters' values, and the archive records what that
//! lost. This crate knows the capture file and the archive, not who reads either; it
//! touches no file.

#![forbid(unsafe_code)]

mod codec;
mod container;
mod error;
mod lossy;
mod repair;

use piaf_format::{Capture, CaptureData, SUMS_TAG};

pub use codec::Codec;
pub use container::{
    ArchiveSummary, FLAG_SECTIONS_LEFT_OUT, Limits, MAGIC, StreamSummary, VERSION_MAJOR,
    VERSION_MINOR, decode, decode_capture, is_archive, summarize,
};
pub use error::{ArchiveError, ArchiveProblem};
pub use lossy::{Loss, Precision, round_f16_mantissa};
pub use repair::with_checksums_repaired;

/// How to archive a capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArchiveOptions {
    /// Keep the `SUMS` section (needed to resume or merge the render, not to filter or
    /// compare it). Default: left out.
    pub keep_sums: bool,
    /// Default: [`Precision::Exact`].
    pub precision: Precision,
    /// zstd level, 1..=22. Default: 12 (docs/performance.md: on spheres 1024², 16 spp, as
    /// fast as 9 and 0.4 % smaller; 19 is 5 % smaller and 20 times slower).
    pub level: i32,
}

impl Default for ArchiveOptions {
    fn default() -> Self {
        Self {
            keep_sums: false,
            precision: Precision::Exact,
            level: 12,
        }
    }
}

/// The metadata key a lossy archive's capture carries, so that whoever reads the
/// unarchived capture knows its clusters were rounded.
pub const PRECISION_METADATA_KEY: &str = "archive precision";

/// Archives `capture`. The capture archived is `capture` itself when nothing is left out
/// or rounded, else a rewritten capture (fresh offsets and CRCs, [`PRECISION_METADATA_KEY`]
/// in its metadata when rounded) that still passes [`Capture::verify`] if `capture` did;
/// either way [`decode`] gives back its exact bytes.
pub fn encode(capture: &Capture, options: &ArchiveOptions) -> Result<Vec<u8>, ArchiveError> {
    let has_sums = capture.sections().iter().any(|e| e.tag == SUMS_TAG);
    let drop_sums = has_sums && !options.keep_sums;
    if !drop_sums && options.precision == Precision::Exact {
        return container::encode_exact(capture, options.level, Default::default());
    }
    let mut data = capture.to_data();
    let rewritten = rewrite(&mut data, options);
    let c = Capture::from_data(&data)
        .map_err(|e| ArchiveError::new(capture.path(), ArchiveProblem::Capture(e)))?;
    container::encode_exact(&c, options.level, rewritten)
}

/// Archives an owned capture.
pub fn encode_data(data: &CaptureData, options: &ArchiveOptions) -> Result<Vec<u8>, ArchiveError> {
    let mut data = data.clone();
    let provenance = rewrite(&mut data, options);
    let c = Capture::from_data(&data).map_err(|e| {
        ArchiveError::new(std::path::Path::new("<memory>"), ArchiveProblem::Capture(e))
    })?;
    container::encode_exact(&c, options.level, provenance)
}

/// Leaves out `SUMS` and rounds the clusters as `options` ask.
fn rewrite(data: &mut CaptureData, options: &ArchiveOptions) -> container::Provenance {
    let before = data.extra_sections.len();
    if !options.keep_sums {
        data.extra_sections.retain(|s| s.tag != SUMS_TAG);
    }
    let mut provenance = container::Provenance {
        precision: options.precision,
        sections_left_out: data.extra_sections.len() != before,
        ..Default::default()
    };
    if options.precision == Precision::F16 {
        provenance.loss = lossy::round_clusters(data);
        data.header.metadata.insert(
            PRECISION_METADATA_KEY.into(),
            format!(
                "f16: cluster sums and luminance bounds rounded to 11 significant bits ({} values, largest relative error {:.3e})",
                provenance.loss.values_rounded, provenance.loss.max_relative_error
            ),
        );
    }
    provenance
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn mem() -> &'static Path {
        Path::new("<memory>")
    }

    #[test]
    fn tiny_and_random_captures_round_trip_exactly() {
        for data in [
            piaf_format::tiny_capture(),
            piaf_format::random_capture(7, 5, 3, 8, 16, 1),
            piaf_format::random_capture(1, 1, 1, 1, 1, 2),
            piaf_format::random_capture(9, 2, 4, 255, 300, 3),
        ] {
            let bytes = data.to_bytes().unwrap();
            let archive = encode_data(&data, &ArchiveOptions::default()).unwrap();
            assert_eq!(decode(&archive, &Limits::default(), mem()).unwrap(), bytes);
        }
    }

    #[test]
    fn sums_are_left_out_unless_kept() {
        let mut data = piaf_format::random_capture(4, 4, 3, 8, 16, 9);
        data.extra_sections.push(piaf_format::ExtraSection {
            tag: SUMS_TAG,
            element_type: 5,
            element_size: 8,
            bytes: (0..16 * 25)
                .flat_map(|i| (i as f64).to_le_bytes())
                .collect(),
        });
        let with = data.to_bytes().unwrap();
        let c = Capture::from_bytes(&with).unwrap();
        let kept = encode(
            &c,
            &ArchiveOptions {
                keep_sums: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(decode(&kept, &Limits::default(), mem()).unwrap(), with);
        let dropped = encode(&c, &ArchiveOptions::default()).unwrap();
        let s = summarize(&dropped, mem()).unwrap();
        assert!(s.sections_left_out);
        let back = decode_capture(&dropped, &Limits::default(), mem()).unwrap();
        assert!(back.extra_section(SUMS_TAG).is_none());
        let mut without = data.clone();
        without.extra_sections.clear();
        assert_eq!(back.to_data(), without);
    }

    #[test]
    fn f16_archives_verify_and_record_their_loss() {
        let data = piaf_format::random_capture(8, 6, 3, 8, 16, 4);
        let options = ArchiveOptions {
            precision: Precision::F16,
            ..Default::default()
        };
        let archive = encode_data(&data, &options).unwrap();
        let s = summarize(&archive, mem()).unwrap();
        assert_eq!(s.precision, Precision::F16);
        assert!(s.loss.values_rounded > 0 && s.loss.max_relative_error <= 2f32.powi(-11));
        let back = decode_capture(&archive, &Limits::default(), mem()).unwrap();
        back.verify().unwrap();
        assert!(back.header().metadata.contains_key(PRECISION_METADATA_KEY));
        // Counts and flags intact; values within the recorded error.
        for (a, b) in data.clusters.iter().zip(back.clusters()) {
            assert_eq!(a.count_and_flag(), b.count_and_flag());
            for (x, y) in a.radiance.iter().zip(&b.radiance) {
                assert!((x - y).abs() <= x.abs() * s.loss.max_relative_error);
            }
        }
        // Rounding again changes no cluster (only the metadata's count of values).
        let again = encode(&back, &options).unwrap();
        let again = decode_capture(&again, &Limits::default(), mem()).unwrap();
        assert!(again.clusters() == back.clusters());
        assert_eq!(
            summarize(&encode(&back, &options).unwrap(), mem())
                .unwrap()
                .loss
                .values_rounded,
            0
        );
    }

    #[test]
    fn every_truncation_and_byte_flip_is_an_error() {
        let archive =
            encode_data(&piaf_format::tiny_capture(), &ArchiveOptions::default()).unwrap();
        for len in 0..archive.len() {
            assert!(
                decode(&archive[..len], &Limits::default(), mem()).is_err(),
                "{len}"
            );
        }
        for i in 0..archive.len() {
            for bit in [0x01u8, 0x80] {
                let mut b = archive.clone();
                b[i] ^= bit;
                assert!(
                    decode(&b, &Limits::default(), mem()).is_err(),
                    "byte {i} ^ {bit:#x}"
                );
            }
        }
    }

    #[test]
    fn a_capture_over_the_limit_is_refused_before_decoding() {
        let archive =
            encode_data(&piaf_format::tiny_capture(), &ArchiveOptions::default()).unwrap();
        let e = decode(
            &archive,
            &Limits {
                max_capture_bytes: 1000,
            },
            mem(),
        )
        .unwrap_err();
        assert!(matches!(e.problem, ArchiveProblem::OverLimit { .. }), "{e}");
    }

    /// A stream that declares far more than zstd could produce from its bytes is refused
    /// before its buffer is allocated, even with every checksum made right.
    #[test]
    fn a_declared_size_zstd_cannot_produce_is_a_bomb() {
        let z = zstd::bulk::compress(&[], 3).unwrap();
        let e = container_bomb(&z);
        assert!(e.to_string().contains("decompression bomb"), "{e}");
    }

    fn container_bomb(z: &[u8]) -> ArchiveError {
        // A real capture whose CLUSTERS stream (≈ 1.7 MB decoded) is replaced by a
        // 9-byte zstd frame, every CRC and length fixed to match.
        let big = piaf_format::random_capture(64, 64, 3, 8, 16, 1);
        let archive = encode_data(&big, &ArchiveOptions::default()).unwrap();
        patch_stream(&archive, 2, z)
    }

    /// Replaces stream `i`'s compressed bytes by `z`, fixing every CRC and length, and
    /// decodes the result.
    fn patch_stream(archive: &[u8], i: usize, z: &[u8]) -> ArchiveError {
        let count = u32::from_le_bytes(archive[32..36].try_into().unwrap()) as usize;
        let table_end = 64 + 48 * count;
        let mut streams: Vec<Vec<u8>> = Vec::new();
        let mut at = table_end;
        let mut table = archive[64..table_end].to_vec();
        for k in 0..count {
            let len = u64::from_le_bytes(table[48 * k + 24..48 * k + 32].try_into().unwrap());
            streams.push(archive[at..at + len as usize].to_vec());
            at += len as usize;
        }
        streams[i] = z.to_vec();
        let e = &mut table[48 * i..48 * i + 48];
        e[24..32].copy_from_slice(&(z.len() as u64).to_le_bytes());
        e[32..36].copy_from_slice(&crc32fast::hash(z).to_le_bytes());
        let mut out = archive[..64].to_vec();
        out.extend_from_slice(&table);
        streams.iter().for_each(|s| out.extend_from_slice(s));
        let len = out.len() as u64;
        out[24..32].copy_from_slice(&len.to_le_bytes());
        let tcrc = crc32fast::hash(&table);
        out[56..60].copy_from_slice(&tcrc.to_le_bytes());
        let pcrc = crc32fast::hash(&out[..60]);
        out[60..64].copy_from_slice(&pcrc.to_le_bytes());
        decode(&out, &Limits::default(), mem()).unwrap_err()
    }
}
