//! Any bytes given to the archive decoder (`piaf_archive::decode`, what every reading
//! command runs on an archive) get a typed error or a capture's bytes, within the
//! limits given and never past them: a decompression bomb, a damaged table or codec
//! stream is an error, never a panic, an out-of-bounds read or an unbounded allocation.
//! What decodes must open as a capture and is verified like one.
//!
//! Each input is decoded twice: as it is, and with its prelude, table and compressed
//! streams' CRCs made right (`repaired`), since a mutation otherwise almost never gets
//! past the first CRC to zstd, the codecs and the size checks behind them.

#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use piaf_archive::{Limits, decode, summarize};
use piaf_format::Capture;

/// Small enough that a hostile declared size is refused, not allocated.
const LIMITS: Limits = Limits {
    max_capture_bytes: 64 << 20,
};

/// `data` with `archive_len`, every stream's compressed CRC, the table's and the
/// prelude's CRC recomputed, as far as the layout allows (formats/archive.md).
fn repaired(data: &[u8]) -> Vec<u8> {
    let mut b = data.to_vec();
    if b.len() < 64 {
        return b;
    }
    let len = b.len() as u64;
    b[24..32].copy_from_slice(&len.to_le_bytes());
    let count = (u32::from_le_bytes(b[32..36].try_into().unwrap()) as usize).min(257);
    let table_end = 64 + 48 * count;
    if table_end <= b.len() {
        let mut at = table_end as u64;
        for i in 0..count {
            let e = 64 + 48 * i;
            let n = u64::from_le_bytes(b[e + 24..e + 32].try_into().unwrap());
            let Some(end) = at.checked_add(n).filter(|&end| end <= len) else {
                break;
            };
            let crc = crc32fast::hash(&b[at as usize..end as usize]);
            b[e + 32..e + 36].copy_from_slice(&crc.to_le_bytes());
            at = end;
        }
        let crc = crc32fast::hash(&b[64..table_end]);
        b[56..60].copy_from_slice(&crc.to_le_bytes());
    }
    let crc = crc32fast::hash(&b[..60]);
    b[60..64].copy_from_slice(&crc.to_le_bytes());
    b
}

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
    check(&repaired(data));
});
