//! What the clustering of samples costs against the tracing of them, both measured in
//! one run on one thread (the performance issue's target: clustering at most 2 % of the
//! render).
//!
//! `cargo bench -p piaf-tracer --bench clustering [-- SCENE...]` traces every sample of
//! a 128² render at 16 spp of each scene (default: every bundled scene) once, timed,
//! keeping each sample's radiance and irradiance per layer. It then clusters those
//! samples pixel by pixel as a render does (the add rule per sample and layer, the
//! merge after every batch; `clusters::add_sample` and `clusters::merge_to`), timed as
//! the best of seven repeats, and once more with the add rule replaced by a plain sum
//! into one cluster: the floor that any per-layer statistics cost. The tracing and the
//! clustering read the same samples in the same order, so the ratio is of the work
//! alone, without the noise of the machine that the throughput bench's whole renders
//! have (±1.5 points of overhead between runs). What a render does besides (copying a
//! row's clusters between passes, assembling the capture) is not here: the throughput
//! bench measures the whole.

use std::path::Path;
use std::time::Instant;

use piaf_format::{ClusterStatistics, luminance};
use piaf_tracer::clusters::{ClusterParams, add_sample, merge_to};
use piaf_tracer::integrator::trace_path;
use piaf_tracer::sampler::SampleStream;
use piaf_tracer::{Camera, RenderSettings, Scene};

const SIZE: usize = 128;
const SPP: usize = 16;
const REPEATS: usize = 7;

/// A sample's radiance and irradiance in one layer.
type LayerSample = [[f32; 3]; 2];

/// Every sample of every pixel, layer by layer, and the seconds tracing them took.
fn trace(scene: &Scene) -> (Vec<LayerSample>, usize, f64) {
    let mut settings = RenderSettings::defaults_for(scene);
    (settings.width, settings.height, settings.spp) = (SIZE as u32, SIZE as u32, SPP as u32);
    let mut spec = scene.camera.clone();
    (spec.width, spec.height) = (SIZE as u32, SIZE as u32);
    let camera = Camera::new(&spec).expect("the bundled scene's camera");
    let n_layers = settings.path.n_layers;
    let mut samples = Vec::with_capacity(SIZE * SIZE * SPP * n_layers);
    let start = Instant::now();
    for p in 0..SIZE * SIZE {
        for s in 0..SPP {
            let mut rng = SampleStream::of(settings.sampler, settings.seed, p as u64, s as u64);
            let (jx, jy) = rng.uniform2();
            let dir = camera.direction((p % SIZE) as f32 + jx, (p / SIZE) as f32 + jy);
            let path = trace_path(scene, camera.eye, dir, &mut rng, &settings.path);
            for layer in 0..n_layers {
                samples.push([
                    path.radiance[layer].to_array(),
                    path.irradiance[layer].to_array(),
                ]);
            }
        }
    }
    (samples, n_layers, start.elapsed().as_secs_f64())
}

/// The best of [`REPEATS`] times of `cluster_pixel` over every pixel, and the clusters
/// the pixels were left with (summed into a checksum so the work is not skipped).
fn time(
    samples: &[LayerSample],
    n_layers: usize,
    mut cluster_pixel: impl FnMut(&[LayerSample], &mut [ClusterStatistics], &mut [usize]),
) -> (f64, u64) {
    let capacity = ClusterParams::paper().capacity();
    let mut items = vec![ClusterStatistics::default(); n_layers * capacity];
    let mut lens = vec![0usize; n_layers];
    let (mut best, mut kept) = (f64::INFINITY, 0);
    for _ in 0..REPEATS {
        kept = 0;
        let start = Instant::now();
        for pixel in samples.chunks_exact(SPP * n_layers) {
            lens.iter_mut().for_each(|l| *l = 0);
            cluster_pixel(pixel, &mut items, &mut lens);
            kept += lens.iter().map(|&l| l as u64).sum::<u64>();
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    (best, kept)
}

fn main() {
    let mut names: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    if names.is_empty() {
        names = ["cornell", "spheres", "bars", "water"]
            .map(String::from)
            .to_vec();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let c = ClusterParams::paper();
    let capacity = c.capacity();
    println!("{SIZE}², {SPP} spp, one thread; ns per sample (all layers), best of {REPEATS}");
    println!(
        "{:<10} {:>8} {:>12} {:>10} {:>14} {:>12}",
        "scene", "trace", "clustering", "floor", "clustering %", "floor %"
    );
    for name in names {
        let scene = Scene::from_scene_file(&root.join(&name).join("scene.toml"))
            .expect("loading a bundled scene");
        let (samples, n_layers, trace_s) = trace(&scene);
        let (clustering_s, kept) = time(&samples, n_layers, |pixel, items, lens| {
            for (s, sample) in pixel.chunks_exact(n_layers).enumerate() {
                for (layer, [radiance, irradiance]) in sample.iter().enumerate() {
                    let slots = &mut items[layer * capacity..(layer + 1) * capacity];
                    add_sample(slots, &mut lens[layer], *radiance, *irradiance, c.mu);
                }
                if (s + 1) % c.batch == 0 {
                    for layer in 0..n_layers {
                        let slots = &mut items[layer * capacity..(layer + 1) * capacity];
                        merge_to(slots, &mut lens[layer], c.max_clusters, c.phi, c.gradient);
                    }
                }
            }
        });
        // The floor: every sample summed into its layer's one cluster.
        let (floor_s, _) = time(&samples, n_layers, |pixel, items, lens| {
            for sample in pixel.chunks_exact(n_layers) {
                for (layer, [radiance, irradiance]) in sample.iter().enumerate() {
                    let l = luminance(*irradiance).max(0.0);
                    let cluster = &mut items[layer * capacity];
                    if lens[layer] == 0 {
                        *cluster = ClusterStatistics::from_sample(*radiance, *irradiance);
                        lens[layer] = 1;
                    } else {
                        cluster
                            .add_sample(*radiance, *irradiance, l)
                            .expect("a render's counts fit 31 bits");
                    }
                }
            }
        });
        let per_sample = |s: f64| s / (SIZE * SIZE * SPP) as f64 * 1e9;
        println!(
            "{:<10} {:>8.1} {:>12.1} {:>10.1} {:>13.2}% {:>11.2}%   ({:.2} clusters per pixel layer)",
            name,
            per_sample(trace_s),
            per_sample(clustering_s),
            per_sample(floor_s),
            100.0 * clustering_s / trace_s,
            100.0 * floor_s / trace_s,
            kept as f64 / (SIZE * SIZE * n_layers) as f64,
        );
    }
}
