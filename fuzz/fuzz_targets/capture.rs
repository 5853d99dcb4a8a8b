//! Any bytes given to `Capture::open` (here `from_bytes`, the same checks) get a typed
//! error or a capture; `verify`, noise removal and both filters then return errors or
//! results, never panic, never read out of bounds.

#![no_main]

use libfuzzer_sys::fuzz_target;
use piaf_filter::{FilterParams, Method, filter};
use piaf_format::Capture;
use piaf_rejection::{RejectionParams, reject};

fuzz_target!(|data: &[u8]| {
    let Ok(mut capture) = Capture::from_bytes(data) else {
        return;
    };
    let _ = capture.verify();
    let _ = reject(&mut capture, &RejectionParams::paper());
    for method in [Method::Poisson, Method::CrossBilateral, Method::None] {
        let _ = filter(&capture, method, &FilterParams::with_window(3));
    }
});
