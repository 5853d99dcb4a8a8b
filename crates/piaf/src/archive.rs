//! Archives of captures (`formats/archive.md`): `archive` (a capture into an archive,
//! checked by decoding it before it is written), `unarchive` (back to the capture) and
//! `check_archive` (how far a lossy archive's filtered image is from the original's).
//! Reading commands take an archive wherever they take a capture ([`crate::ReadMode`]).

use std::path::Path;
use std::time::Instant;

use piaf_archive::{ArchiveOptions, ArchiveSummary};
use piaf_format::Capture;

use crate::error::{Context, Error, ErrorKind, Result};
use crate::filter::{FilterRequest, filter_capture};
use crate::open::{ReadMode, archive_limits as limits, open_verified, read_archive};
use crate::outputs::{FileKind, OutputSet};

pub use piaf_archive::Precision;

/// The precisions by name, as the command line (`--precision`) and Python
/// (`precision=`) spell them.
pub const PRECISION_NAMES: [(&str, Precision); 2] =
    [("exact", Precision::Exact), ("f16", Precision::F16)];

/// The precision named `name` (one of [`PRECISION_NAMES`]).
pub fn precision_from_name(name: &str) -> Result<Precision> {
    PRECISION_NAMES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, p)| p)
        .ok_or_else(|| {
            Error::parameter(format!(
                "unknown precision {name:?}: expected \"exact\" or \"f16\""
            ))
        })
}

/// What `archive` wrote.
#[derive(Debug, Clone)]
pub struct Archived {
    pub capture_bytes: u64,
    pub width: u32,
    pub height: u32,
    pub summary: ArchiveSummary,
    /// Encoding, then decoding again to check the archive gives back the capture.
    pub encode_seconds: f64,
    pub check_seconds: f64,
}

impl Archived {
    pub fn bytes_per_pixel(&self) -> f64 {
        self.summary.archive_len as f64 / (self.width as f64 * self.height as f64)
    }
}

/// Archives the capture at `capture_path` into `out`. The archive is decoded again before
/// it is written and must give back the capture archived byte for byte (the capture
/// itself when lossless and nothing is left out), so an archive on disk is known good.
pub fn archive(
    capture_path: &Path,
    out: &Path,
    options: &ArchiveOptions,
    read: ReadMode,
) -> Result<Archived> {
    if !(1..=22).contains(&options.level) {
        return Err(Error::parameter(format!(
            "zstd level {} is outside 1..=22",
            options.level
        )));
    }
    let mut outputs = OutputSet::new(&[capture_path]);
    outputs.plan("--out", out, FileKind::Archive)?;
    let capture = open_verified(capture_path, read)?;
    let start = Instant::now();
    let bytes = piaf_archive::encode(&capture, options)
        .with_context(|| format!("archiving {}", capture_path.display()))?;
    let encode_seconds = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let decoded = piaf_archive::decode(&bytes, &limits(), out).context("checking the archive")?;
    let has_sums = capture.extra_section(piaf_format::SUMS_TAG).is_some();
    let rewritten = (has_sums && !options.keep_sums) || options.precision != Precision::Exact;
    if !rewritten && decoded != capture.bytes() {
        return Err(Error::new(
            ErrorKind::Input,
            "the archive does not decode to the capture's bytes (a bug in piaf-archive); nothing was written",
        ));
    }
    // A rewritten capture (SUMS left out, or rounded) must open and verify.
    Capture::from_bytes(&decoded)
        .and_then(|c| c.verify())
        .context("checking the archive's capture")?;
    let check_seconds = start.elapsed().as_secs_f64();
    let summary = piaf_archive::summarize(&bytes, out)?;
    outputs.stage_bytes(out, &bytes)?;
    outputs.commit()?;
    let h = capture.header();
    Ok(Archived {
        capture_bytes: capture.file_len(),
        width: h.width,
        height: h.height,
        summary,
        encode_seconds,
        check_seconds,
    })
}

/// What `unarchive` wrote.
#[derive(Debug, Clone)]
pub struct Unarchived {
    pub summary: ArchiveSummary,
    pub seconds: f64,
}

/// Decodes the archive at `archive_path` into the capture `out`.
pub fn unarchive(archive_path: &Path, out: &Path) -> Result<Unarchived> {
    let mut outputs = OutputSet::new(&[archive_path]);
    outputs.plan("--out", out, FileKind::Capture)?;
    let bytes = read_archive(archive_path)?;
    let start = Instant::now();
    let decoded = piaf_archive::decode(&bytes, &limits(), archive_path)?;
    Capture::from_bytes(&decoded).context("opening the archived capture")?;
    let seconds = start.elapsed().as_secs_f64();
    let summary = piaf_archive::summarize(&bytes, archive_path)?;
    outputs.stage_bytes(out, &decoded)?;
    outputs.commit()?;
    Ok(Unarchived { summary, seconds })
}

/// How the default filter's image of an archive compares with the capture's.
#[derive(Debug, Clone)]
pub struct ArchiveCheck {
    pub summary: ArchiveSummary,
    /// relMSE (ε = 0.01) of the archive's filtered image against the capture's.
    pub rel_mse: f64,
    /// The largest per-channel |difference| / max(|capture's value|, 0.01).
    pub max_relative_difference: f64,
    /// Whether the two images are equal bit for bit.
    pub identical: bool,
}

/// Filters `capture_path` and `archive_path` with the default settings
/// ([`FilterRequest::default`]) and compares the images.
pub fn check_archive(
    capture_path: &Path,
    archive_path: &Path,
    read: ReadMode,
) -> Result<ArchiveCheck> {
    let bytes = read_archive(archive_path)?;
    let summary = piaf_archive::summarize(&bytes, archive_path)?;
    let request = FilterRequest::default();
    let mut original = open_verified(capture_path, read)?;
    let reference = filter_capture(&mut original, &request)?.image;
    drop(original);
    let mut archived = piaf_archive::decode_capture(&bytes, &limits(), archive_path)?;
    archived
        .verify()
        .context("verifying the archived capture")?;
    let test = filter_capture(&mut archived, &request)?.image;
    if test.len() != reference.len() {
        return Err(Error::input(format!(
            "{} holds an image of another size than {}",
            archive_path.display(),
            capture_path.display()
        )));
    }
    let identical = test
        .iter()
        .flatten()
        .zip(reference.iter().flatten())
        .all(|(a, b)| a.to_bits() == b.to_bits());
    let max_relative_difference = test
        .iter()
        .flatten()
        .zip(reference.iter().flatten())
        .map(|(&a, &b)| ((a - b).abs() / b.abs().max(0.01)) as f64)
        .fold(0.0, f64::max);
    Ok(ArchiveCheck {
        summary,
        rel_mse: piaf_metrics::rel_mse(&test, &reference, 0.01),
        max_relative_difference,
        identical,
    })
}
