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
    CameraRecord, CaptureData, CaptureError, CaptureHeader, CaptureParts, ExtraSection,
    LayerDescription, SceneIdentity, StageTiming, StagedFile,
};
use rayon::prelude::*;

use crate::camera::{Camera, CameraSpec};
use crate::cluster_rows::{ClusterRows, PixelClusters};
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
    pub write: &'a dyn Fn(&CaptureParts<'_>),
}

/// The result of a render.
#[derive(Debug, Clone)]
pub struct RenderOutput {
    /// The capture, when clustering was on.
    pub capture: Option<RenderedCapture>,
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
    /// Every pixel layer's clusters (none without clustering).
    pub(crate) clusters: ClusterRows,
    /// Samples per pixel done.
    pub(crate) done: u32,
    /// Tracing time of the runs before this one.
    pub(crate) earlier_seconds: f64,
}

impl RenderState {
    /// Nothing traced yet. `settings` must have passed [`RenderSettings::check`].
    pub fn new(settings: &RenderSettings) -> Self {
        let (w, h) = (settings.width as usize, settings.height as usize);
        Self {
            sums: vec![PixelSums::default(); w * h],
            clusters: ClusterRows::new(w, h, settings.path.n_layers),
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
        mut clusters,
        mut done,
        earlier_seconds,
    } = state;
    if sums.len() != w * h || !clusters.matches(w, h, n_layers) {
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
        sums.par_chunks_mut(w)
            .zip(clusters.rows_mut().par_iter_mut())
            .enumerate()
            .for_each(|(row, (row_sums, row_clusters))| {
                let mut trace_pixel = |col: usize, mut clusters: Option<&mut PixelClusters<'_>>| {
                    let acc = &mut row_sums[col];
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
                        if let (Some(c), Some(pixel)) = (&settings.clusters, clusters.as_mut()) {
                            for layer in 0..n_layers {
                                let (items, len) = pixel.layer(layer);
                                add_sample(
                                    items,
                                    len,
                                    path.radiance[layer].to_array(),
                                    path.irradiance[layer].to_array(),
                                    c.mu,
                                );
                            }
                        }
                    }
                    if let (Some(c), Some(pixel)) = (&settings.clusters, clusters) {
                        // Eqn. 6 merges, once per batch.
                        for layer in 0..n_layers {
                            let (items, len) = pixel.layer(layer);
                            merge_to(items, len, c.max_clusters, c.phi, c.gradient);
                        }
                    }
                };
                match &settings.clusters {
                    Some(c) => {
                        row_clusters.pass(c.capacity(), |col, pixel| trace_pixel(col, Some(pixel)))
                    }
                    None => (0..w).for_each(|col| trace_pixel(col, None)),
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
            let sections = Sections::new(&sums, &clusters, n_layers);
            (checkpoint.write)(&sections.parts(&header, &clusters));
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
        RenderedCapture::new(header, &sums, clusters)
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

/// A render's capture, its clusters kept where the render left them (per layer and
/// row, see [`ClusterRows`]) and the other sections built from the sums: written
/// without joining the clusters into one buffer, so a render does not hold its clusters
/// twice. [`RenderedCapture::to_data`] makes the usual owned copy.
#[derive(Debug, Clone)]
pub struct RenderedCapture {
    header: CaptureHeader,
    clusters: ClusterRows,
    sections: Sections,
}

impl RenderedCapture {
    pub(crate) fn new(header: CaptureHeader, sums: &[PixelSums], clusters: ClusterRows) -> Self {
        let sections = Sections::new(sums, &clusters, header.n_layers());
        let capture = Self {
            header,
            clusters,
            sections,
        };
        debug_assert!(
            capture.parts().check_consistent().is_ok(),
            "the tracer builds consistent captures"
        );
        capture
    }

    pub fn header(&self) -> &CaptureHeader {
        &self.header
    }

    /// Every section, borrowed: what is written.
    pub fn parts(&self) -> CaptureParts<'_> {
        self.sections.parts(&self.header, &self.clusters)
    }

    /// An owned copy of every section.
    pub fn to_data(&self) -> CaptureData {
        self.parts().to_data()
    }

    /// [`CaptureParts::to_bytes`].
    pub fn to_bytes(&self) -> Result<Vec<u8>, CaptureError> {
        self.parts().to_bytes()
    }

    /// [`CaptureParts::write_atomic`].
    pub fn write_atomic(&self, path: &std::path::Path) -> Result<(), CaptureError> {
        self.parts().write_atomic(path)
    }

    /// [`CaptureParts::stage`].
    pub fn stage(&self, path: &std::path::Path) -> Result<StagedFile, CaptureError> {
        self.parts().stage(path)
    }
}

/// A capture's sections other than its clusters, from the render's sums.
#[derive(Debug, Clone)]
struct Sections {
    cluster_index: Vec<u32>,
    depth: Vec<f32>,
    normal: Vec<[f32; 3]>,
    texture: Vec<[f32; 3]>,
    emission: Vec<[f32; 3]>,
    radiance: Vec<[f32; 3]>,
    sample_count: Vec<u32>,
    sums: ExtraSection,
}

impl Sections {
    fn new(sums: &[PixelSums], clusters: &ClusterRows, n_layers: usize) -> Self {
        let texture = (0..n_layers)
            .flat_map(|layer| {
                sums.iter()
                    .map(move |s| mean3(s.texture[layer], s.n_texture[layer]))
            })
            .collect();
        let normal = sums
            .iter()
            .map(|s| {
                let n = Vec3::from_array(mean3(s.normal, s.n_hits)).normalize_or_zero();
                n.to_array()
            })
            .collect();
        let depth = sums
            .iter()
            .map(|s| {
                if s.n_hits == 0 {
                    0.0
                } else {
                    (s.depth / s.n_hits as f64) as f32
                }
            })
            .collect();
        Self {
            cluster_index: clusters.cluster_index(),
            depth,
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
            sums: sums_section(sums, n_layers),
        }
    }

    fn parts<'a>(
        &'a self,
        header: &'a CaptureHeader,
        clusters: &'a ClusterRows,
    ) -> CaptureParts<'a> {
        CaptureParts {
            header,
            cluster_index: &self.cluster_index,
            clusters: clusters.pieces(),
            depth: &self.depth,
            normal: &self.normal,
            texture: &self.texture,
            emission: &self.emission,
            radiance: &self.radiance,
            sample_count: &self.sample_count,
            extra_sections: vec![&self.sums],
        }
    }
}
