//! Any bytes given to the archive decoder (`piaf_archive::decode`, what every reading
//! command runs on an archive) get a typed error or a capture's bytes, within the
//! limits given and never past them: a decompression bomb, a damaged table or codec
//! stream is an error, never a panic, an out-of-bounds read or an unbounded allocation.
//! What decodes must open as a capture and is verified like one.
//!
//! Each input is decoded twice: as it is, and with its prelude, table and compressed
//! streams' CRCs made right (`piaf_archive::with_checksums_repaired`), since a mutation otherwise almost never gets
//! past the first CRC to zstd, the codecs and the size checks behind them.

#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use piaf_archive::{Limits, decode, summarize, with_checksums_repaired};
use piaf_format::Capture;

/// Small enough that a hostile declared size is refused, not allocated.
const LIMITS: Limits = Limits {
    max_capture_bytes: 64 << 20,
};

fn check(data: &[u8]) {
    let path = Path::new("<fuzz>");
    let _ = summarize(data, path);
    let Ok(bytes) = decode(data, &LIMITS, path) else {
        return;
    };
    assert!(bytes.len() as u64 <= LIMITS.max_capture_bytes);
    let capture = Capture::from_bytes(&bytes).expect("a decoded archive is a capture");
    let _ = capture.verify();
}

fuzz_target!(|data: &[u8]| {
    check(data);
    check(&with_checksums_repaired(data));
});
