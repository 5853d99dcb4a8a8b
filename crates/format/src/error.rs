//! Typed errors for reading, verifying and writing captures. Every error names the file
//! and the check that failed, with the value seen.

use std::path::{Path, PathBuf};

use crate::header::HeaderProblem;

/// A capture could not be opened, verified or written.
#[derive(Debug, thiserror::Error)]
#[error("capture {}: {problem}", path.display())]
pub struct CaptureError {
    /// The file concerned (`<memory>` for captures checked from bytes).
    pub path: PathBuf,
    pub problem: Problem,
}

impl CaptureError {
    pub(crate) fn new(path: &Path, problem: Problem) -> Self {
        Self {
            path: path.to_path_buf(),
            problem,
        }
    }

    /// The file is damaged or not a capture (as opposed to unsupported, or an I/O failure).
    pub fn is_damaged(&self) -> bool {
        !matches!(
            self.problem,
            Problem::Io(_) | Problem::UnsupportedVersion { .. }
        )
    }
}

/// What is wrong, with the values seen.
#[derive(Debug, thiserror::Error)]
pub enum Problem {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a regular file (a folder, device or pipe)")]
    NotARegularFile,
    #[error("file is {len} bytes, shorter than the 64-byte prelude")]
    TooShort { len: u64 },
    #[error("not a piaf capture: the magic bytes are {found:02x?}")]
    BadMagic { found: [u8; 8] },
    #[error(
        "capture format version {major}.{minor} is not supported by this build (reads {}.x)",
        crate::layout::VERSION_MAJOR
    )]
    UnsupportedVersion { major: u16, minor: u16 },
    #[error(
        "prelude checksum is {stored:#010x}, its bytes give {computed:#010x} (damaged prelude)"
    )]
    PreludeChecksum { stored: u32, computed: u32 },
    #[error(
        "prelude declares a {declared}-byte file but it has {actual} bytes (truncated or appended to)"
    )]
    FileLength { declared: u64, actual: u64 },
    #[error("header spans bytes {start}..{end}, outside the file or over the {max}-byte limit")]
    HeaderBounds { start: u64, end: u64, max: usize },
    #[error("header checksum is {stored:#010x}, its bytes give {computed:#010x} (damaged header)")]
    HeaderChecksum { stored: u32, computed: u32 },
    #[error("header does not decode: {0}")]
    HeaderDecode(String),
    #[error(
        "header has {extra} bytes after its last field, which format {major}.{minor} does not allow"
    )]
    HeaderTrailingBytes {
        extra: usize,
        major: u16,
        minor: u16,
    },
    #[error("{0}")]
    HeaderRange(#[from] HeaderProblem),
    #[error(
        "section table of {count} entries at byte {offset} is misaligned, too long or past the end of the file ({file_len})"
    )]
    TableBounds {
        offset: u64,
        count: u32,
        file_len: u64,
    },
    #[error(
        "section table checksum is {stored:#010x}, its bytes give {computed:#010x} (damaged table)"
    )]
    TableChecksum { stored: u32, computed: u32 },
    #[error("section {tag:?} spans bytes {start}..{end}, past the end of the file ({file_len})")]
    SectionOutOfBounds {
        tag: String,
        start: u64,
        end: u64,
        file_len: u64,
    },
    #[error("section {tag:?} starts at byte {offset}, not a multiple of 64")]
    SectionMisaligned { tag: String, offset: u64 },
    #[error("sections {first:?} and {second:?} overlap (or overlap the header or table)")]
    SectionOverlap { first: String, second: String },
    #[error("padding byte {offset} before section {tag:?} is {value:#04x}, not zero")]
    PaddingNotZero { tag: String, offset: u64, value: u8 },
    #[error("section {tag:?} holds {count} elements of {size} bytes but is {length} bytes long")]
    SectionLength {
        tag: String,
        count: u64,
        size: u32,
        length: u64,
    },
    #[error(
        "section {tag:?} has element type {found} of {found_size} bytes, expected type {expected} of {expected_size} bytes"
    )]
    SectionType {
        tag: String,
        expected: u32,
        expected_size: u32,
        found: u32,
        found_size: u32,
    },
    #[error("section {tag:?} has {found} elements, the header implies {expected}")]
    SectionCount {
        tag: String,
        expected: u64,
        found: u64,
    },
    #[error("section {tag:?} appears twice")]
    DuplicateSection { tag: String },
    #[error("required section {tag:?} is missing")]
    MissingSection { tag: String },
    #[error("cluster index: {0}")]
    ClusterIndex(String),
    #[error(
        "section {tag:?} checksum is {stored:#010x}, its bytes give {computed:#010x} (damaged data)"
    )]
    SectionChecksum {
        tag: String,
        stored: u32,
        computed: u32,
    },
    #[error("invariant broken: {0}")]
    Invariant(String),
    #[error("refusing to write an inconsistent capture: {0}")]
    Inconsistent(String),
}
