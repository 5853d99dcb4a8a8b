//! Checksums made right on arbitrary bytes, for fuzzing and tests of the decoder.

/// `data` with `archive_len`, every stream's compressed CRC, the table's and the
/// prelude's CRC recomputed, as far as the layout allows (formats/archive.md). For the
/// fuzz target and the tests: a mutated archive whose checksums are made right reaches
/// zstd and the codecs instead of stopping at the first CRC.
pub fn with_checksums_repaired(data: &[u8]) -> Vec<u8> {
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
