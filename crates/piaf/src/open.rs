//! How a command reads a capture: mapped (the default: opening is O(1) and pages load on
//! demand) or read into memory, which `formats/capture.md` recommends where another
//! program might truncate the file while piaf reads it (a mapping then dies of SIGBUS);
//! and the writable working copy of an already open capture that noise removal needs.
//! An archive (`formats/archive.md`, recognised by its magic) is decoded into memory, so
//! every reading command takes one and nothing after opening knows.

use std::path::Path;

use piaf_format::{Capture, OpenMode};

use crate::error::{Context, Error, Result};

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
        if starts_as_archive(path) {
            return open_archive(path);
        }
        let mode = match (self, writable) {
            (ReadMode::InMemory, _) => OpenMode::InMemory,
            (ReadMode::Mapped, true) => OpenMode::CopyOnWrite,
            (ReadMode::Mapped, false) => OpenMode::ReadOnly,
        };
        Capture::open_with(path, mode).map_err(|e| match image_kind(path) {
            Some(kind) => Error::input(format!(
                "{} is {kind} image, not a capture (a capture is what `piaf render` writes)",
                path.display()
            )),
            None => e.into(),
        })
    }
}

/// Opens an archive as a capture in memory, named after the archive.
fn open_archive(path: &Path) -> Result<Capture> {
    decode_archive(&read_archive(path)?, path)
}

/// The capture in the bytes of the archive at `path`, in memory, named after it.
pub(crate) fn decode_archive(bytes: &[u8], path: &Path) -> Result<Capture> {
    Ok(piaf_archive::decode_capture(
        bytes,
        &archive_limits(),
        path,
    )?)
}

/// An archive's bytes, from a regular file (a device or pipe could never end).
pub(crate) fn read_archive(path: &Path) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path)
        .map_err(|e| Error::input(format!("reading {}: {e}", path.display())))?;
    if !meta.is_file() {
        return Err(Error::input(format!(
            "{} is not a regular file (a folder, device or pipe)",
            path.display()
        )));
    }
    std::fs::read(path).map_err(|e| Error::input(format!("reading {}: {e}", path.display())))
}

/// The archive decoder's limits: the decoded capture, and the copy opening it makes, must
/// fit in the memory available (Linux's MemAvailable; elsewhere the library's default).
pub(crate) fn archive_limits() -> piaf_archive::Limits {
    let available = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|info| {
            let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
            let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kib * 1024)
        });
    match available {
        Some(bytes) => piaf_archive::Limits {
            max_capture_bytes: bytes / 2,
        },
        None => piaf_archive::Limits::default(),
    }
}

/// Whether the file starts with an archive's magic (a capture's is different).
pub(crate) fn starts_as_archive(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::metadata(path).is_ok_and(|m| m.is_file())
        && std::fs::File::open(path).is_ok_and(|mut f| f.read_exact(&mut magic).is_ok())
        && piaf_archive::is_archive(&magic)
}

/// "an EXR" or "a PNG" when the file starts as one, for errors that say what was given.
pub(crate) fn image_kind(path: &Path) -> Option<&'static str> {
    use std::io::Read;
    let mut magic = [0u8; 8];
    let mut file = std::fs::File::open(path).ok()?;
    file.read_exact(&mut magic).ok()?;
    if magic[..4] == [0x76, 0x2f, 0x31, 0x01] {
        Some("an EXR")
    } else if magic == [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'] {
        Some("a PNG")
    } else {
        None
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

/// A writable, verified working copy of the already open `capture`, for noise removal
/// (the outlier bits are set in the copy's memory, never in the file, and never in
/// `capture`, whose views other code may be reading): its file opened again as `read`
/// says, copy-on-write or into memory.
///
/// Callers that keep a capture open for a long time (the Python module) use it instead
/// of [`open_verified`] so that what they filter is what they opened: it is refused if
/// the file at the capture's path no longer holds that capture (piaf replaces files by
/// rename, so another render or merge may have put a new one there). Identical preludes
/// mean the same file length and header and table checksums, and through the table
/// every section's checksum.
pub fn working_copy(capture: &Capture, read: ReadMode) -> Result<Capture> {
    let path = capture.path();
    let copy = open_verified(path, read)?;
    if copy.prelude() != capture.prelude() {
        return Err(Error::input(format!(
            "{} has been replaced since it was opened: open it again to use the new capture",
            path.display()
        )));
    }
    Ok(copy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ErrorKind;
    use piaf_format::random_capture;

    #[test]
    fn a_working_copy_is_writable_and_refused_once_the_file_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.capture");
        random_capture(4, 3, 3, 4, 8, 1)
            .write_atomic(&path)
            .unwrap();
        let opened = ReadMode::Mapped.open(&path, false).unwrap();
        for read in [ReadMode::Mapped, ReadMode::InMemory] {
            let mut copy = working_copy(&opened, read).unwrap();
            assert!(copy.clusters_mut().is_some());
        }
        random_capture(4, 3, 3, 4, 8, 2)
            .write_atomic(&path)
            .unwrap();
        let e = working_copy(&opened, ReadMode::Mapped).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Input);
        assert!(e.to_string().contains("has been replaced"), "{e}");
    }
}
