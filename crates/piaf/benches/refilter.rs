//! The refilter against OIDN, in one process and one run (issue targets: the default
//! filter with noise removal faster than OIDN at 1024², 16 spp and at 256², 64 and 256
//! spp; its cost growing at most 1.5× from 16 to 256 spp). Machines of this kind differ
//! several-fold from day to day, so only the ratios measured here side by side mean
//! anything.
//!
//! ```sh
//! cargo bench -p piaf --bench refilter --features oidn               # the targets
//! cargo bench -p piaf --bench refilter --features oidn -- --scaling  # + σ, spp, size
//! cargo bench -p piaf --bench refilter --features oidn -- --scaling --large  # + 2048²
//! ```
//!
//! Each capture is rendered here first (not timed). "piaf" is what `piaf filter` runs
//! after opening: noise removal (the default d), the Poisson filter (σ = 11, the default,
//! binned mixing) and the energy step; "consistent" the same with the consistent mixing
//! on each target's own bands (`--mixing consistent`, the default before the binned
//! mixing); "OIDN" is `piaf_filter::oidn` on the path-traced image with the
//! capture's albedo and normal (as `piaf filter --method oidn`: its CPU device and RT
//! filter made at each call). Medians of three after one warm-up call of each.

use std::time::Instant;

use piaf::{Capture, FilterRequest, filter_capture};
use piaf_tracer::{RenderControl, RenderSettings, Scene, render};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn timed<T>(f: impl FnMut() -> T) -> f64 {
    let mut f = f;
    let _ = f(); // warm-up: page cache, allocator, OIDN's first device
    median(
        (0..3)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f());
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn capture_of(scene: &str, size: u32, spp: u32) -> Capture {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(scene)
        .join("scene.toml");
    let scene = Scene::from_scene_file(&path).expect("a bundled scene");
    let mut s = RenderSettings::defaults_for(&scene);
    (s.width, s.height, s.spp, s.seed) = (size, size, spp, 1);
    let rendered = render(&scene, &s, &RenderControl::default()).expect("rendering");
    Capture::from_parts(&rendered.capture.as_ref().expect("a capture").parts())
        .expect("a valid capture")
}

struct Row {
    piaf: f64,
    consistent: f64,
    oidn: Option<f64>,
}

fn measure(scene: &str, size: u32, spp: u32, sigma: u32) -> Row {
    let mut capture = capture_of(scene, size, spp);
    let request = FilterRequest {
        sigma,
        ..FilterRequest::default()
    };
    let piaf = timed(|| filter_capture(&mut capture, &request).expect("filtering"));
    let consistent = FilterRequest {
        mixing: piaf_filter::Mixing::Consistent,
        ..request
    };
    let consistent = timed(|| filter_capture(&mut capture, &consistent).expect("filtering"));
    let oidn = piaf_filter::OIDN_AVAILABLE.then(|| {
        let image = capture.radiance().to_vec();
        timed(|| piaf_filter::oidn(&capture, &image).expect("OIDN"))
    });
    let clusters = capture.clusters().len() as f64 / capture.header().n_pixels() as f64;
    let ratio = |t: f64| oidn.map_or("–".to_string(), |o| format!("{:.2} ×", t / o));
    println!(
        "| {scene} | {size}² | {spp} | {sigma} | {clusters:.1} | {piaf:.3} | {consistent:.3} | {} | {} | {} |",
        oidn.map_or("–".to_string(), |o| format!("{o:.3}")),
        ratio(piaf),
        ratio(consistent),
    );
    Row {
        piaf,
        consistent,
        oidn,
    }
}

fn header(title: &str) {
    println!("\n{title}\n");
    println!(
        "| scene | size | spp | σ | clusters per pixel | piaf s | consistent s | OIDN s | piaf / OIDN | consistent / OIDN |\n|---|---|---|---|---|---|---|---|---|---|"
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let has = |flag: &str| args.iter().any(|a| a == flag);
    println!(
        "threads {}, OIDN {}",
        rayon::current_num_threads(),
        if piaf_filter::OIDN_AVAILABLE {
            "built in"
        } else {
            "not built (--features oidn)"
        }
    );
    header("Targets (piaf below 1 × OIDN)");
    measure("spheres", 1024, 16, 11);
    let at = |spp| measure("cornell", 256, spp, 11);
    let (c16, _, c256) = (at(16), at(64), at(256));
    println!(
        "\ncost growth 16 → 256 spp on cornell 256²: piaf {:.2} × (target ≤ 1.5 ×), consistent {:.2} ×, OIDN {}",
        c256.piaf / c16.piaf,
        c256.consistent / c16.consistent,
        match (c16.oidn, c256.oidn) {
            (Some(a), Some(b)) => format!("{:.2} ×", b / a),
            _ => "–".into(),
        }
    );
    if !has("--scaling") {
        return;
    }
    header("Against σ (spheres 256², 16 spp)");
    for sigma in [5, 11, 21] {
        measure("spheres", 256, 16, sigma);
    }
    header("Against spp (spheres 256², σ = 11)");
    for spp in [4, 16, 64, 256] {
        measure("spheres", 256, spp, 11);
    }
    header("Against size (spheres, 16 spp, σ = 11)");
    let sizes: &[u32] = if has("--large") {
        &[256, 512, 1024, 2048]
    } else {
        &[256, 512, 1024]
    };
    for &size in sizes {
        measure("spheres", size, 16, 11);
    }
}
