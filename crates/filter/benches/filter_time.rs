//! Noise removal and filter time for σ = 11 on a capture, next to the time its render
//! took (issue targets on 2 cores: filtering ≤ 2 s per megapixel, rejection ≤ 0.2 s),
//! and, as ratios measured in the same run, the default noise removal's time against
//! Algorithm 1 alone (without the radiance test) and the default filter's against its
//! similarity test between the two pixels alone (`patch_radius` 0, the test before
//! patches).
//!
//! ```sh
//! cargo run --release -p piaf-cli -- render spheres --width 1024 --height 1024 --spp 16 --out out/spheres-1k.capture
//! cargo bench -p piaf-filter --bench filter_time -- out/spheres-1k.capture
//! ```
//! Without a path it uses a pseudo-random 1024 × 1024 capture (less realistic clusters).

use std::time::Instant;

use piaf_filter::{FilterParams, Method, filter};
use piaf_format::{Capture, random_capture};
use piaf_rejection::{RejectionParams, reject};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let path = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let mut capture = match &path {
        Some(p) => {
            Capture::open_copy_on_write(std::path::Path::new(p)).expect("opening the capture")
        }
        None => {
            Capture::from_data(&random_capture(1024, 1024, 3, 8, 16, 1)).expect("a valid capture")
        }
    };
    let h = capture.header().clone();
    let megapixels = h.n_pixels() as f64 / 1e6;
    let trace: f64 = h
        .timings
        .iter()
        .filter(|t| t.stage == "trace")
        .map(|t| t.seconds)
        .sum();
    println!(
        "capture: {} ({} × {}, {} spp, {} clusters), threads {}",
        path.as_deref().unwrap_or("random"),
        h.width,
        h.height,
        h.samples_per_pixel,
        capture.clusters().len(),
        rayon::current_num_threads()
    );
    let (mut rejection, mut poisson, mut cross) = (vec![], vec![], vec![]);
    let mut algorithm_1 = vec![];
    let mut pixel_test = vec![];
    let pixels = FilterParams {
        patch_radius: 0,
        ..FilterParams::paper()
    };
    // The default noise removal: d from the capture's sample count.
    let rejection_params = RejectionParams::for_samples(h.samples_per_pixel);
    let without_radiance_test = RejectionParams {
        radiance_test: false,
        ..rejection_params
    };
    for _ in 0..3 {
        let t = Instant::now();
        reject(&mut capture, &without_radiance_test).expect("rejection");
        algorithm_1.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        reject(&mut capture, &rejection_params).expect("rejection");
        rejection.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        std::hint::black_box(
            filter(&capture, Method::Poisson, &FilterParams::paper()).expect("filter"),
        );
        poisson.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        std::hint::black_box(filter(&capture, Method::Poisson, &pixels).expect("filter"));
        pixel_test.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        std::hint::black_box(
            filter(&capture, Method::CrossBilateral, &FilterParams::paper()).expect("filter"),
        );
        cross.push(t.elapsed().as_secs_f64());
    }
    let ratios: Vec<f64> = poisson
        .iter()
        .zip(&pixel_test)
        .map(|(a, b)| a / b)
        .collect();
    let rejection_ratios: Vec<f64> = rejection
        .iter()
        .zip(&algorithm_1)
        .map(|(a, b)| a / b)
        .collect();
    let (r, p, c) = (median(rejection), median(poisson), median(cross));
    let (a1, rejection_ratio) = (median(algorithm_1), median(rejection_ratios));
    let (q, ratio) = (median(pixel_test), median(ratios));
    println!(
        "rejection        {r:.3} s  ({:.3} s per megapixel)",
        r / megapixels
    );
    println!(
        "  Algorithm 1    {a1:.3} s  (without the radiance test); the default / it: {rejection_ratio:.2} × (median of pairs)"
    );
    println!(
        "Poisson filter   {p:.3} s  ({:.3} s per megapixel)",
        p / megapixels
    );
    println!(
        "  pixel test     {q:.3} s  (patch radius 0); the default / it: {ratio:.2} × (median of pairs)"
    );
    println!(
        "cross-bilateral  {c:.3} s  ({:.3} s per megapixel)",
        c / megapixels
    );
    if trace > 0.0 {
        println!(
            "render (header)  {trace:.3} s; rejection + Poisson filter = {:.1} % of it",
            100.0 * (r + p) / trace
        );
    }
}
