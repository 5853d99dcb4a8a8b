//! Any bytes, written to a scratch file and read with `piaf_metrics::read_exr`, the
//! reader of reference EXRs (`metrics`, `sweep --reference`), and with
//! `piaf_metrics::read_exr_band`, the reader of `piaf stitch`'s bands: an image or an
//! `ImageError`, never a panic or an allocation the header alone asks for.
//! `tests/badinput.rs` replays the corpus the same way.

#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

fn scratch() -> &'static PathBuf {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| std::env::temp_dir().join(format!("piaf-fuzz-{}.exr", std::process::id())))
}

fuzz_target!(|data: &[u8]| {
    std::fs::write(scratch(), data).expect("writing the scratch file");
    let _ = piaf_metrics::read_exr(scratch());
    let _ = piaf_metrics::read_exr_band(scratch());
});
