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
    CameraRecord, CaptureData, CaptureError, CaptureHeader, CaptureParts, LayerDescription,
    SceneIdentity, StageTiming, StagedFile,
};
use rayon::prelude::*;

use crate::camera::{Camera, CameraSpec};
use crate::cluster_rows::{ClusterRows, PassScratch, PixelClusters};
use crate::clusters::{add_sample, merge_to};
use crate::integrator::trace_path;
use crate::sampler::SampleStream;
use crate::scene::Scene;
use crate::settings::{RenderSettings, SettingsError};
use crate::sums::{ImageSums, PixelSumsMut};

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
    pub(crate) sums: ImageSums,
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
            sums: ImageSums::new(w * h, settings.path.n_layers),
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
    if sums.n_pixels() != w * h || !clusters.matches(w, h, n_layers) {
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
        let per_pixel = sums.per_pixel();
        // One row to a task: rayon's split otherwise leaves runs of rows that no idle
        // thread can take a share of, and every pass ends waiting for its slowest
        // thread (at 1024², 16 spp, one thread traced alone for 0.3 s at the end).
        // Each thread keeps its scratch buffers from task to task.
        sums.values_mut()
            .par_chunks_mut(w * per_pixel)
            .zip(clusters.rows_mut().par_iter_mut())
            .enumerate()
            .with_max_len(1)
            .for_each(|(row, (row_sums, row_clusters))| {
                PASS_SCRATCH.with_borrow_mut(|scratch| {
                    let mut trace_pixel =
                        |col: usize, mut clusters: Option<&mut PixelClusters<'_>>| {
                            let mut acc =
                                PixelSumsMut::new(&mut row_sums[col * per_pixel..][..per_pixel]);
                            let pixel_idx = row * w + col;
                            for sample_idx in samples.clone() {
                                let mut rng = SampleStream::of(
                                    settings.sampler,
                                    settings.seed,
                                    pixel_idx as u64,
                                    sample_idx as u64,
                                );
                                let (jx, jy) = rng.uniform2();
                                let dir = camera.direction(col as f32 + jx, row as f32 + jy);
                                let path =
                                    trace_path(scene, camera.eye, dir, &mut rng, &settings.path);
                                acc.add(&path, n_layers);
                                if let (Some(c), Some(pixel)) =
                                    (&settings.clusters, clusters.as_mut())
                                {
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
                        Some(c) => row_clusters.pass(c.capacity(), scratch, |col, pixel| {
                            trace_pixel(col, Some(pixel))
                        }),
                        None => (0..w).for_each(|col| trace_pixel(col, None)),
                    }
                })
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
            (checkpoint.write)(&sections.parts(&header, &sums, &clusters));
            last_checkpoint = Instant::now();
        }
    }
    let trace_seconds = earlier_seconds + start.elapsed().as_secs_f64();
    let n_rays = sums.total_rays();
    let image: Vec<[f32; 3]> = sums
        .par_pixels()
        .map(|s| mean3(s.radiance(), s.n_samples()))
        .collect();

    let capture = settings.clusters.map(|_| {
        let header = capture_header(scene, settings, done, trace_seconds, &sums);
        RenderedCapture::new(header, sums, clusters)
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

thread_local! {
    /// The buffers a pass reuses from row to row, one set per thread of the pool.
    static PASS_SCRATCH: std::cell::RefCell<PassScratch> = std::cell::RefCell::default();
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
    sums: &ImageSums,
) -> CaptureHeader {
    let c = settings
        .clusters
        .expect("captures are built only with clustering on");
    let spec = camera_spec(scene, settings);
    let n_layers = settings.path.n_layers;
    let n_rays = sums.total_rays();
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
        header
            .metadata
            .insert("sampler".into(), format!("{:?}", settings.sampler));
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
    sums: ImageSums,
    clusters: ClusterRows,
    sections: Sections,
}

impl RenderedCapture {
    pub(crate) fn new(header: CaptureHeader, sums: ImageSums, clusters: ClusterRows) -> Self {
        let sections = Sections::new(&sums, &clusters, header.n_layers());
        let capture = Self {
            header,
            sums,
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
        self.sections
            .parts(&self.header, &self.sums, &self.clusters)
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

/// A capture's G-buffers, images and cluster index, from the render's sums (the
/// clusters and the sums themselves are borrowed where the render keeps them).
#[derive(Debug, Clone)]
struct Sections {
    cluster_index: Vec<u32>,
    depth: Vec<f32>,
    normal: Vec<[f32; 3]>,
    texture: Vec<[f32; 3]>,
    emission: Vec<[f32; 3]>,
    radiance: Vec<[f32; 3]>,
    sample_count: Vec<u32>,
}

impl Sections {
    /// Each section pixel by pixel in parallel (at 1024² they took a quarter second
    /// in one thread after the trace).
    fn new(sums: &ImageSums, clusters: &ClusterRows, n_layers: usize) -> Self {
        let mut texture = Vec::with_capacity(n_layers * sums.n_pixels());
        for layer in 0..n_layers {
            texture.par_extend(sums.par_pixels().map(move |s| {
                let (sum, n) = s.texture(layer);
                mean3(sum, n)
            }));
        }
        let normal = sums
            .par_pixels()
            .map(|s| {
                let n = Vec3::from_array(mean3(s.normal(), s.n_hits())).normalize_or_zero();
                n.to_array()
            })
            .collect();
        let depth = sums
            .par_pixels()
            .map(|s| {
                if s.n_hits() == 0 {
                    0.0
                } else {
                    (s.depth() / s.n_hits() as f64) as f32
                }
            })
            .collect();
        Self {
            cluster_index: clusters.cluster_index(),
            depth,
            normal,
            texture,
            emission: sums
                .par_pixels()
                .map(|s| mean3(s.emission(), s.n_samples()))
                .collect(),
            radiance: sums
                .par_pixels()
                .map(|s| mean3(s.radiance(), s.n_samples()))
                .collect(),
            sample_count: sums.par_pixels().map(|s| s.n_samples()).collect(),
        }
    }

    fn parts<'a>(
        &'a self,
        header: &'a CaptureHeader,
        sums: &'a ImageSums,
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
            extra_sections: vec![sums.section()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl RenderedCapture {
        /// Bytes the capture's vectors reserve.
        fn heap_bytes(&self) -> usize {
            let s = &self.sections;
            let values = 8 * self.sums.n_pixels() * self.sums.per_pixel();
            values
                + self.clusters.heap_bytes()
                + 4 * (s.cluster_index.capacity() + s.depth.capacity() + s.sample_count.capacity())
                + 12 * (s.normal.capacity()
                    + s.texture.capacity()
                    + s.emission.capacity()
                    + s.radiance.capacity())
        }
    }

    /// The render keeps exactly the capture's clusters (no spare slots per pixel layer,
    /// no slack in the rows' vectors), and what it holds at the end is within
    /// `memory_estimate`, the bound `piaf render` checks against the memory available.
    #[test]
    fn a_render_holds_its_capture_once_within_the_memory_estimate() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenes/cornell/scene.toml");
        let scene = Scene::from_scene_file(&path).unwrap();
        let mut s = RenderSettings::defaults_for(&scene);
        (s.width, s.height, s.spp) = (24, 16, 32);
        let out = render(&scene, &s, &RenderControl::default()).unwrap();
        let capture = out.capture.as_ref().unwrap();
        let n_clusters = capture.parts().n_clusters();
        let lens = 2 * 24 * 16 * s.path.n_layers;
        assert!(
            n_clusters > 24 * 16 * s.path.n_layers,
            "several clusters per pixel layer"
        );
        assert_eq!(capture.clusters.heap_bytes(), n_clusters * 36 + lens);
        let held = capture.heap_bytes() + 12 * out.image.capacity();
        assert!(
            held as u64 <= s.memory_estimate(),
            "{held} bytes held, estimate {}",
            s.memory_estimate()
        );
    }
}
