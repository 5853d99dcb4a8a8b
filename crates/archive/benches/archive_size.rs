//! Bytes per pixel and time of archiving captures (docs/performance.md, "Archives"): a
//! plain bench binary, since one run takes seconds. Give it captures:
//! `cargo bench -p piaf-archive --bench archive_size -- A.capture B.capture …`
//! (`PIAF_ARCHIVE_LEVEL` sets the zstd level, default the library's). Prints, per capture
//! and precision, each stream's size and the totals.

use std::path::Path;
use std::time::Instant;

use piaf_archive::{ArchiveOptions, Limits, Precision, decode, encode, summarize};
use piaf_format::Capture;

fn main() {
    let level = std::env::var("PIAF_ARCHIVE_LEVEL")
        .ok()
        .and_then(|l| l.parse().ok())
        .unwrap_or(ArchiveOptions::default().level);
    let paths: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if paths.is_empty() {
        eprintln!("usage: archive_size CAPTURE…");
    }
    for path in paths {
        let capture = Capture::open(Path::new(&path)).expect("opening the capture");
        let h = capture.header();
        let pixels = (h.width as u64 * h.height as u64) as f64;
        println!(
            "{path}: {}×{} px, {} spp, {} bytes ({:.1} B/px), {} clusters",
            h.width,
            h.height,
            h.samples_per_pixel,
            capture.file_len(),
            capture.file_len() as f64 / pixels,
            capture.clusters().len()
        );
        for precision in [Precision::Exact, Precision::F16] {
            let options = ArchiveOptions {
                precision,
                level,
                ..Default::default()
            };
            let t = Instant::now();
            let archive = encode(&capture, &options).expect("archiving");
            let encode_s = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let decoded = decode(&archive, &Limits::default(), Path::new(&path)).expect("decoding");
            let decode_s = t.elapsed().as_secs_f64();
            drop(decoded);
            let s = summarize(&archive, Path::new(&path)).expect("summary");
            println!(
                "  {:<6} level {level}: {} bytes, {:.1} B/px; archive {encode_s:.2} s, unarchive {decode_s:.2} s; max relative error {:.2e}",
                precision.name(),
                archive.len(),
                archive.len() as f64 / pixels,
                s.loss.max_relative_error
            );
            for st in &s.streams {
                println!(
                    "    {:<9} {:<12} {:>12} → {:>11} bytes  {:>7.2} B/px",
                    st.tag,
                    st.codec,
                    st.decoded_len,
                    st.encoded_len,
                    st.encoded_len as f64 / pixels
                );
            }
        }
    }
}
