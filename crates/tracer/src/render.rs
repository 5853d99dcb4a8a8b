//! A whole render: passes of `batch` samples per pixel over every pixel (rows in
//! parallel with rayon), each pixel's samples clustered per layer, then the capture
//! (`piaf_format::CaptureData`) and the plain path-traced image.
//!
//! Every number a pixel uses comes from `SampleStream(seed, pixel, sample)`, and each
//! pixel's samples are added in sample order, so the result is the same for any number
//! of threads. A cancel flag is checked between passes: a cancelled render still returns
//! a valid capture of the passes it finished.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use glam::Vec3;
use piaf_format::{
    CameraRecord, CaptureData, CaptureHeader, ClusterStatistics, LayerDescription, SceneIdentity,
    StageTiming,
};
use rayon::prelude::*;

use crate::camera::{Camera, CameraSpec};
use crate::clusters::{add_sample, merge_to};
use crate::integrator::trace_path;
use crate::sampler::SampleStream;
use crate::scene::Scene;
use crate::settings::{RenderSettings, SettingsError};
use crate::sums::{PixelSums, sums_section};

/// Changes whenever the image a given scene, settings and seed produce changes (a fix in
/// the integrator, a new sampler): cached references are keyed by it.
pub const TRACER_REVISION: u32 = 1;

/// Optional hooks: a cancel flag checked between passes, progress after each pass, and
/// checkpoints.
#[derive(Default)]
pub struct RenderControl<'a> {
    pub cancel: Option<&'a AtomicBool>,
    /// Called with (samples per pixel done, samples per pixel asked for).
    pub progress: Option<&'a (dyn Fn(u32, u32) + Sync)>,
    /// Called with the capture of the passes done, at the end of the first pass that
    /// ends at least `every` after the previous checkpoint (or the start), except the
    /// last pass. Only with clustering on.
    pub checkpoint: Option<Checkpoint<'a>>,
}

/// See [`RenderControl::checkpoint`].
pub struct Checkpoint<'a> {
    pub every: Duration,
    pub write: &'a dyn Fn(&CaptureData),
}

/// The result of a render.
#[derive(Debug, Clone)]
pub struct RenderOutput {
    /// The capture, when clustering was on.
    pub capture: Option<CaptureData>,
    /// Mean path-traced radiance per pixel, row 0 at the top.
    pub image: Vec<[f32; 3]>,
    pub width: u32,
    pub height: u32,
    pub spp_done: u32,
    pub n_rays: u64,
    pub trace_seconds: f64,
    pub cancelled: bool,
}

/// A render after a whole number of passes: every pixel's sums and clusters. A new render
/// starts from [`RenderState::new`]; a resumed one from the capture it wrote
/// (`RenderState::from_capture`), and continues bit for bit as if never stopped.
#[derive(Debug, Clone)]
pub struct RenderState {
    pub(crate) sums: Vec<PixelSums>,
    /// Clusters in use per pixel layer (pixel-major: pixel × n_layers + layer).
    pub(crate) lens: Vec<u16>,
    /// `cap` cluster slots per pixel layer, same order as `lens`.
    pub(crate) arena: Vec<ClusterStatistics>,
    pub(crate) cap: usize,
    /// Samples per pixel done.
    pub(crate) done: u32,
    /// Tracing time of the runs before this one.
    pub(crate) earlier_seconds: f64,
}

impl RenderState {
    /// Nothing traced yet. `settings` must have passed [`RenderSettings::check`].
    pub fn new(settings: &RenderSettings) -> Self {
        let n_pixels = settings.width as usize * settings.height as usize;
        let n_layers = settings.path.n_layers;
        // Without clustering one unused slot per pixel layer keeps the row chunks aligned.
        let cap = settings.clusters.map_or(1, |c| c.capacity());
        Self {
            sums: vec![PixelSums::default(); n_pixels],
            lens: vec![0; n_pixels * n_layers],
            arena: vec![ClusterStatistics::default(); n_pixels * n_layers * cap],
            cap,
            done: 0,
            earlier_seconds: 0.0,
        }
    }

    /// Samples per pixel done.
    pub fn spp_done(&self) -> u32 {
        self.done
    }
}

fn add3(acc: &mut [f64; 3], v: Vec3) {
    acc[0] += v.x as f64;
    acc[1] += v.y as f64;
    acc[2] += v.z as f64;
}

fn mean3(sum: [f64; 3], n: u32) -> [f32; 3] {
    if n == 0 {
        [0.0; 3]
    } else {
        [
            (sum[0] / n as f64) as f32,
            (sum[1] / n as f64) as f32,
            (sum[2] / n as f64) as f32,
        ]
    }
}

/// Renders `scene` with `settings`.
pub fn render(
    scene: &Scene,
    settings: &RenderSettings,
    control: &RenderControl<'_>,
) -> Result<RenderOutput, SettingsError> {
    settings.check()?;
    render_from(scene, settings, RenderState::new(settings), control)
}

/// Continues `state` up to `settings.spp` samples per pixel. The result is the same,
/// bit for bit, as one uninterrupted render with the same settings.
pub fn render_from(
    scene: &Scene,
    settings: &RenderSettings,
    state: RenderState,
    control: &RenderControl<'_>,
) -> Result<RenderOutput, SettingsError> {
    settings.check()?;
    let spec = camera_spec(scene, settings);
    let camera = Camera::new(&spec).map_err(SettingsError)?;
    let (w, h) = (settings.width as usize, settings.height as usize);
    let n_layers = settings.path.n_layers;
    let batch = settings.clusters.map_or(4, |c| c.batch) as u32;
    let RenderState {
        mut sums,
        mut lens,
        mut arena,
        cap,
        mut done,
        earlier_seconds,
    } = state;
    if sums.len() != w * h || lens.len() != w * h * n_layers || arena.len() != lens.len() * cap {
        return Err(SettingsError(
            "the render state does not match the image size and layers".into(),
        ));
    }
    if done % batch != 0 && done < settings.spp {
        return Err(SettingsError(format!(
            "{done} spp done is not a whole number of batches of {batch}: it cannot be continued exactly"
        )));
    }
    let start = Instant::now();
    let mut last_checkpoint = start;
    let mut cancelled = false;

    while done < settings.spp {
        if control.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            cancelled = true;
            break;
        }
        let pass = batch.min(settings.spp - done);
        let samples = done..done + pass;
        let row_arena = w * n_layers * cap;
        sums.par_chunks_mut(w)
            .zip(lens.par_chunks_mut(w * n_layers))
            .zip(arena.par_chunks_mut(row_arena))
            .enumerate()
            .for_each(|(row, ((row_sums, row_lens), row_clusters))| {
                for (col, acc) in row_sums.iter_mut().enumerate() {
                    let pixel_idx = row * w + col;
                    for sample_idx in samples.clone() {
                        let mut rng =
                            SampleStream::new(settings.seed, pixel_idx as u64, sample_idx as u64);
                        let (jx, jy) = rng.uniform2();
                        let dir = camera.direction(col as f32 + jx, row as f32 + jy);
                        let path = trace_path(scene, camera.eye, dir, &mut rng, &settings.path);
                        add3(&mut acc.radiance, path.total());
                        add3(&mut acc.emission, path.emission);
                        if let Some((t, n)) = path.first_hit {
                            acc.depth += t as f64;
                            add3(&mut acc.normal, n);
                            acc.n_hits += 1;
                        }
                        for layer in 0..n_layers {
                            if path.contributes[layer] {
                                add3(&mut acc.texture[layer], path.texture);
                                acc.n_texture[layer] += 1;
                            }
                        }
                        acc.n_samples += 1;
                        acc.n_rays += path.n_rays as u64;
                        if let Some(c) = &settings.clusters {
                            for layer in 0..n_layers {
                                let slot = col * n_layers + layer;
                                let items = &mut row_clusters[slot * cap..(slot + 1) * cap];
                                let mut len = row_lens[slot] as usize;
                                add_sample(
                                    items,
                                    &mut len,
                                    path.radiance[layer].to_array(),
                                    path.irradiance[layer].to_array(),
                                    c.mu,
                                );
                                row_lens[slot] = len as u16;
                            }
                        }
                    }
                    if let Some(c) = &settings.clusters {
                        // Eqn. 6 merges, once per batch.
                        for layer in 0..n_layers {
                            let slot = col * n_layers + layer;
                            let items = &mut row_clusters[slot * cap..(slot + 1) * cap];
                            let mut len = row_lens[slot] as usize;
                            merge_to(items, &mut len, c.max_clusters, c.phi, c.gradient);
                            row_lens[slot] = len as u16;
                        }
                    }
                }
            });
        done += pass;
        if let Some(progress) = control.progress {
            progress(done, settings.spp);
        }
        if let Some(checkpoint) = &control.checkpoint
            && settings.clusters.is_some()
            && done < settings.spp
            && last_checkpoint.elapsed() >= checkpoint.every
        {
            let seconds = earlier_seconds + start.elapsed().as_secs_f64();
            let header = capture_header(scene, settings, done, seconds, &sums);
            (checkpoint.write)(&build_capture(header, &sums, &lens, &arena, cap));
            last_checkpoint = Instant::now();
        }
    }
    let trace_seconds = earlier_seconds + start.elapsed().as_secs_f64();
    let n_rays: u64 = sums.iter().map(|s| s.n_rays).sum();
    let image: Vec<[f32; 3]> = sums
        .iter()
        .map(|s| mean3(s.radiance, s.n_samples))
        .collect();

    let capture = settings.clusters.map(|_| {
        let header = capture_header(scene, settings, done, trace_seconds, &sums);
        build_capture(header, &sums, &lens, &arena, cap)
    });
    Ok(RenderOutput {
        capture,
        image,
        width: settings.width,
        height: settings.height,
        spp_done: done,
        n_rays,
        trace_seconds,
        cancelled,
    })
}

/// The scene's camera at the settings' image size.
fn camera_spec(scene: &Scene, settings: &RenderSettings) -> CameraSpec {
    let mut spec = scene.camera.clone();
    spec.width = settings.width;
    spec.height = settings.height;
    spec
}

/// The header of a capture of `done` samples per pixel: every setting a resumed render
/// needs to continue exactly (`crate::resume::settings_from_header` reads them back).
fn capture_header(
    scene: &Scene,
    settings: &RenderSettings,
    done: u32,
    trace_seconds: f64,
    sums: &[PixelSums],
) -> CaptureHeader {
    let c = settings
        .clusters
        .expect("captures are built only with clustering on");
    let spec = camera_spec(scene, settings);
    let n_layers = settings.path.n_layers;
    let n_rays: u64 = sums.iter().map(|s| s.n_rays).sum();
    {
        let mut header = CaptureHeader::with_paper_defaults(settings.width, settings.height);
        header.layers = layer_descriptions(n_layers);
        header.max_clusters = c.max_clusters as u32;
        header.samples_per_pixel = done;
        header.batch_size = c.batch as u32;
        header.mu = c.mu;
        header.phi = c.phi;
        header.seed = settings.seed;
        header.max_depth = settings.path.max_depth;
        header.russian_roulette_depth = settings.path.rr_depth;
        header.piaf_version = env!("CARGO_PKG_VERSION").to_string();
        header.scene = SceneIdentity {
            name: scene.name.clone(),
            content_hash: scene.content_hash.clone(),
        };
        header.camera = CameraRecord {
            eye: spec.eye,
            target: spec.target,
            up: spec.up,
            fov_y_deg: spec.fov_y_deg,
        };
        header.timings = vec![StageTiming {
            stage: "trace".into(),
            seconds: trace_seconds,
        }];
        header
            .metadata
            .insert("estimator".into(), format!("{:?}", settings.path.estimator));
        header.metadata.insert(
            "merge gradient difference".into(),
            format!("{:?}", c.gradient),
        );
        header.metadata.insert(
            "light sampling".into(),
            format!("{:?}", settings.path.light_sampling),
        );
        header.metadata.insert("rays".into(), n_rays.to_string());
        header
            .metadata
            .insert("threads".into(), rayon::current_num_threads().to_string());
        header
    }
}

/// The layers of the tracer: v = 1, …, v = n−1, then v ≥ n merged (the paper: n = 3).
fn layer_descriptions(n_layers: usize) -> Vec<LayerDescription> {
    if n_layers == 3 {
        return piaf_format::paper_layers();
    }
    (1..=n_layers as u32)
        .map(|v| {
            let last = v as usize == n_layers;
            LayerDescription {
                name: if last {
                    format!("v>={v}")
                } else {
                    format!("v={v}")
                },
                first_vertex: v,
                last_vertex: if last { None } else { Some(v) },
            }
        })
        .collect()
}

pub(crate) fn build_capture(
    header: CaptureHeader,
    sums: &[PixelSums],
    lens: &[u16],
    arena: &[ClusterStatistics],
    cap: usize,
) -> CaptureData {
    let n_pixels = sums.len();
    let n_layers = header.n_layers();
    let mut cluster_index = Vec::with_capacity(n_pixels * n_layers + 1);
    let mut clusters = Vec::new();
    let mut texture = Vec::with_capacity(n_pixels * n_layers);
    cluster_index.push(0u32);
    for layer in 0..n_layers {
        for (pixel, s) in sums.iter().enumerate() {
            let slot = pixel * n_layers + layer;
            clusters.extend_from_slice(&arena[slot * cap..slot * cap + lens[slot] as usize]);
            cluster_index.push(clusters.len() as u32);
            texture.push(mean3(s.texture[layer], s.n_texture[layer]));
        }
    }
    let normal = sums
        .iter()
        .map(|s| {
            let n = Vec3::from_array(mean3(s.normal, s.n_hits)).normalize_or_zero();
            n.to_array()
        })
        .collect();
    let data = CaptureData {
        header,
        cluster_index,
        clusters,
        depth: sums
            .iter()
            .map(|s| {
                if s.n_hits == 0 {
                    0.0
                } else {
                    (s.depth / s.n_hits as f64) as f32
                }
            })
            .collect(),
        normal,
        texture,
        emission: sums
            .iter()
            .map(|s| mean3(s.emission, s.n_samples))
            .collect(),
        radiance: sums
            .iter()
            .map(|s| mean3(s.radiance, s.n_samples))
            .collect(),
        sample_count: sums.iter().map(|s| s.n_samples).collect(),
        extra_sections: vec![sums_section(sums, n_layers)],
    };
    debug_assert!(
        data.check_consistent().is_ok(),
        "the tracer builds consistent captures"
    );
    data
}
