//! Tracing throughput with and without clustering (the target: clustering costs
//! at most 5 % over plain path tracing; the paper measured about 2 %).
//!
//! `cargo bench -p piaf-tracer --bench throughput [-- SCENE...]` renders each scene
//! (default: cornell and spheres) at 256², 16 spp, alternating runs with and without
//! clustering five times, and prints the median samples/s, rays/s and their ratio.
//! A plain bench binary rather than criterion: each run takes seconds and what matters
//! is the ratio of two interleaved measurements.

use std::path::Path;

use piaf_tracer::{ClusterParams, RenderControl, RenderSettings, Scene, render};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let names: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let names = if names.is_empty() {
        vec!["cornell".to_string(), "spheres".to_string()]
    } else {
        names
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    println!("threads: {}", rayon::current_num_threads());
    println!(
        "{:<10} {:>14} {:>14} {:>12} {:>12} {:>10}",
        "scene", "Msamples/s on", "Msamples/s off", "Mrays/s on", "Mrays/s off", "overhead"
    );
    for name in names {
        let scene = Scene::from_scene_file(&root.join(&name).join("scene.toml"))
            .expect("loading a bundled scene");
        let mut settings = RenderSettings::defaults_for(&scene);
        settings.width = 256;
        settings.height = 256;
        settings.spp = 16;
        let samples = 256.0 * 256.0 * 16.0;
        let (mut on, mut off, mut rays_on, mut rays_off) = (vec![], vec![], vec![], vec![]);
        for _ in 0..5 {
            for clustering in [true, false] {
                settings.clusters = clustering.then(ClusterParams::paper);
                let out =
                    render(&scene, &settings, &RenderControl::default()).expect("valid settings");
                let (s, r) = (
                    samples / out.trace_seconds / 1e6,
                    out.n_rays as f64 / out.trace_seconds / 1e6,
                );
                if clustering {
                    on.push(s);
                    rays_on.push(r);
                } else {
                    off.push(s);
                    rays_off.push(r);
                }
            }
        }
        let (on, off) = (median(on), median(off));
        println!(
            "{:<10} {:>14.3} {:>14.3} {:>12.3} {:>12.3} {:>9.1}%",
            name,
            on,
            off,
            median(rays_on),
            median(rays_off),
            100.0 * (off / on - 1.0)
        );
    }
}
