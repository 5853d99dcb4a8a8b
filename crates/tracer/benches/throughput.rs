//! Tracing throughput with and without clustering (the performance issue's target:
//! clustering costs at most 2 % over plain path tracing; the paper measured about 2 %).
//!
//! `cargo bench -p piaf-tracer --bench throughput [-- [--pairs N] SCENE...]` renders
//! each scene (default: every bundled scene) at 256², 16 spp, in N pairs (default 9) of
//! one render with clustering and one without, the order alternating from pair to pair.
//! Each render is measured twice: wall-clock time of the trace, and the CPU time the
//! process spent in the whole render (user + system, both threads; `getrusage`). The
//! overhead is the median over pairs of (time with clustering / time without − 1): a
//! ratio within a pair cancels the machine's drift between pairs, and CPU time does not
//! count the time other programs take the cores away, which wall-clock time does (on a
//! shared 2-core machine it moved the wall-clock overhead by ±6 points between runs).
//! A plain bench binary rather than criterion: what matters is the ratio of two
//! interleaved measurements.

use std::path::Path;

use piaf_tracer::{ClusterParams, RenderControl, RenderSettings, Scene, render};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// User + system CPU time of this process so far, in seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let usage = unsafe {
        let mut usage = std::mem::zeroed::<libc::rusage>();
        assert_eq!(libc::getrusage(libc::RUSAGE_SELF, &mut usage), 0);
        usage
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// One render's wall-clock trace time and CPU time.
struct Run {
    trace_seconds: f64,
    cpu_seconds: f64,
}

fn run(scene: &Scene, settings: &RenderSettings) -> Run {
    let before = cpu_seconds();
    let out = render(scene, settings, &RenderControl::default()).expect("valid settings");
    Run {
        trace_seconds: out.trace_seconds,
        cpu_seconds: cpu_seconds() - before,
    }
}

fn main() {
    let mut args = std::env::args().skip(1).filter(|a| a != "--bench");
    let (mut pairs, mut names) = (9usize, Vec::new());
    while let Some(arg) = args.next() {
        if arg == "--pairs" {
            pairs = args
                .next()
                .and_then(|n| n.parse().ok())
                .filter(|&n| n > 0)
                .expect("--pairs takes a positive number");
        } else if !arg.starts_with('-') {
            names.push(arg);
        }
    }
    if names.is_empty() {
        names = ["cornell", "spheres", "bars", "water"]
            .map(String::from)
            .to_vec();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    println!(
        "threads: {}; {pairs} pairs per scene, medians",
        rayon::current_num_threads()
    );
    println!(
        "{:<10} {:>16} {:>16} {:>18} {:>18}",
        "scene", "trace s on/off", "CPU s on/off", "overhead (wall)", "overhead (CPU)"
    );
    for name in names {
        let scene = Scene::from_scene_file(&root.join(&name).join("scene.toml"))
            .expect("loading a bundled scene");
        let mut settings = RenderSettings::defaults_for(&scene);
        (settings.width, settings.height, settings.spp) = (256, 256, 16);
        let (mut on, mut off) = (Vec::new(), Vec::new());
        for pair in 0..pairs {
            // Alternate which of the two goes first.
            for clustering in [pair % 2 == 0, pair % 2 == 1] {
                settings.clusters = clustering.then(ClusterParams::paper);
                let r = run(&scene, &settings);
                if clustering { &mut on } else { &mut off }.push(r);
            }
        }
        let ratio = |f: fn(&Run) -> f64| {
            let ratios = on
                .iter()
                .zip(&off)
                .map(|(a, b)| f(a) / f(b) - 1.0)
                .collect();
            100.0 * median(ratios)
        };
        let med = |runs: &[Run], f: fn(&Run) -> f64| median(runs.iter().map(f).collect());
        println!(
            "{:<10} {:>7.3} / {:<7.3} {:>7.3} / {:<7.3} {:>17.1}% {:>17.1}%",
            name,
            med(&on, |r| r.trace_seconds),
            med(&off, |r| r.trace_seconds),
            med(&on, |r| r.cpu_seconds),
            med(&off, |r| r.cpu_seconds),
            ratio(|r| r.trace_seconds),
            ratio(|r| r.cpu_seconds),
        );
    }
}
