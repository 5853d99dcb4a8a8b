//! How a command reads a capture: mapped (the default: opening is O(1) and pages load on
//! demand) or read into memory, which `formats/capture.md` recommends where another
//! program might truncate the file while piaf reads it (a mapping then dies of SIGBUS).

use std::path::Path;

use piaf_format::{Capture, OpenMode};

use crate::error::{Context, Result};

/// How to read a capture.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum ReadMode {
    /// Memory-mapped: read-only, or copy-on-write where noise removal sets outlier bits
    /// (the file is never modified).
    #[default]
    Mapped,
    /// Read whole into memory.
    InMemory,
}

impl ReadMode {
    /// Opens `path`; `writable` when the outlier bits will be set in memory.
    pub fn open(self, path: &Path, writable: bool) -> Result<Capture> {
        let mode = match (self, writable) {
            (ReadMode::InMemory, _) => OpenMode::InMemory,
            (ReadMode::Mapped, true) => OpenMode::CopyOnWrite,
            (ReadMode::Mapped, false) => OpenMode::ReadOnly,
        };
        Ok(Capture::open_with(path, mode)?)
    }
}

/// Opens a capture (writable in memory, never on disk) and verifies every checksum and
/// invariant first: a damaged capture gets a clear error instead of an image of garbage.
/// Verifying reads the file once, a small cost next to filtering it.
pub fn open_verified(path: &Path, read: ReadMode) -> Result<Capture> {
    let capture = read.open(path, true).context("opening the capture")?;
    capture.verify().context("verifying the capture")?;
    Ok(capture)
}
