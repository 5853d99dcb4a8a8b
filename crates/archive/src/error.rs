//! Typed errors of encoding and decoding archives: every error names the file (or
//! `<memory>`) and the check that failed, with the values seen.

use std::path::{Path, PathBuf};

/// An archive could not be written, read or decoded.
#[derive(Debug, thiserror::Error)]
#[error("archive {}: {problem}", path.display())]
pub struct ArchiveError {
    /// The archive concerned (`<memory>` for archives decoded from bytes).
    pub path: PathBuf,
    pub problem: ArchiveProblem,
}

impl ArchiveError {
    pub(crate) fn new(path: &Path, problem: ArchiveProblem) -> Self {
        Self {
            path: path.to_path_buf(),
            problem,
        }
    }

    /// The archive is damaged or not an archive (as opposed to unsupported, too large for
    /// the limits, or an I/O failure).
    pub fn is_damaged(&self) -> bool {
        !matches!(
            self.problem,
            ArchiveProblem::Io(_)
                | ArchiveProblem::UnsupportedVersion { .. }
                | ArchiveProblem::OverLimit { .. }
                | ArchiveProblem::Capture(_)
        )
    }
}

/// What is wrong, with the values seen.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveProblem {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a regular file (a folder, device or pipe)")]
    NotARegularFile,
    #[error("file is {len} bytes, shorter than the 64-byte archive prelude")]
    TooShort { len: u64 },
    #[error("not a piaf archive: the magic bytes are {found:02x?}")]
    BadMagic { found: [u8; 8] },
    #[error(
        "archive format version {major}.{minor} is not supported by this build (reads {reads}.x)"
    )]
    UnsupportedVersion { major: u16, minor: u16, reads: u16 },
    #[error(
        "prelude checksum is {stored:#010x}, its bytes give {computed:#010x} (damaged prelude)"
    )]
    PreludeChecksum { stored: u32, computed: u32 },
    #[error(
        "prelude declares a {declared}-byte archive but it has {actual} bytes (truncated or appended to)"
    )]
    FileLength { declared: u64, actual: u64 },
    #[error("{what} is {value}, over the limit of {limit}")]
    OverLimit {
        what: &'static str,
        value: u64,
        limit: u64,
    },
    #[error(
        "stream table checksum is {stored:#010x}, its bytes give {computed:#010x} (damaged table)"
    )]
    TableChecksum { stored: u32, computed: u32 },
    #[error("stream {tag:?}: {problem}")]
    Stream { tag: String, problem: String },
    #[error(
        "stream {tag:?} checksum of its {which} bytes is {stored:#010x}, they give {computed:#010x} (damaged data)"
    )]
    StreamChecksum {
        tag: String,
        which: &'static str,
        stored: u32,
        computed: u32,
    },
    #[error("the archived capture's layout: {0}")]
    Layout(String),
    #[error(
        "the decoded capture's checksum is {computed:#010x}, the archive recorded {stored:#010x}"
    )]
    CaptureChecksum { stored: u32, computed: u32 },
    #[error("the decoded bytes are not a valid capture: {0}")]
    Capture(#[from] piaf_format::CaptureError),
    #[error("cannot archive this capture: {0}")]
    Unarchivable(String),
    #[error("out of memory allocating {bytes} bytes for the decoded capture")]
    Allocation { bytes: u64 },
}
