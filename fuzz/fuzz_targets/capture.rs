//! Any bytes given to `Capture::open` (here `from_bytes`, the same checks) get a typed
//! error or a capture; the statistics, `verify`, noise removal, the filters, the image
//! without outliers and the energy step then return errors or results, never panic,
//! never read out of bounds.

#![no_main]

use libfuzzer_sys::fuzz_target;
use piaf_filter::{
    EnergyParams, FilterParams, Method, filter, image_without_outliers, keep_energy,
};
use piaf_format::{Capture, CaptureStatistics};
use piaf_rejection::{RejectionParams, reject};

fuzz_target!(|data: &[u8]| {
    let Ok(mut capture) = Capture::from_bytes(data) else {
        return;
    };
    // Before verify: `inspect` shows the statistics of captures that fail it.
    let _ = CaptureStatistics::of(&capture);
    let _ = CaptureStatistics::try_of(&capture);
    let _ = capture.verify();
    let _ = reject(&mut capture, &RejectionParams::paper());
    for method in [Method::Poisson, Method::CrossBilateral, Method::None] {
        let _ = filter(&capture, method, &FilterParams::with_window(3));
    }
    let mut image = image_without_outliers(&capture);
    let _ = keep_energy(&capture, &mut image, &EnergyParams::default());
});
