//! The module's functions: `open`, `render`, `merge`, `metrics`, `read_exr`,
//! `write_exr`. Each fills the library's request (its defaults where an argument is
//! None), calls one `piaf` function with the GIL released, and turns the result into
//! Python objects.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use numpy::PyArray3;
use piaf::{NamedImage, ReadMode, RenderObserver, RenderRequest};
use pyo3::prelude::*;

use crate::arrays::{image_from_py, image_to_py};
use crate::capture::PyCapture;
use crate::errors::IntoPyResult;
use crate::json::to_python;

fn read_mode(in_memory: bool) -> ReadMode {
    if in_memory {
        ReadMode::InMemory
    } else {
        ReadMode::Mapped
    }
}

/// Opens a capture read-only: memory-mapped (O(1), pages load on demand), or read whole
/// into memory with `in_memory=True` where another program might truncate the file
/// (formats/capture.md). Checks what `piaf inspect` checks; `Capture.verify()` reads
/// every byte.
#[pyfunction]
#[pyo3(signature = (path, in_memory = false))]
pub fn open(py: Python<'_>, path: PathBuf, in_memory: bool) -> PyResult<PyCapture> {
    py.detach(|| PyCapture::open(&path, read_mode(in_memory)))
        .py()
}

/// Renders `scene` (a bundled name such as "cornell", a scene.toml or its folder, or an
/// OBJ with `camera`) into the capture `out`, with the path-traced image beside it as
/// .exr and .png, and returns the capture opened. None takes the library's default (the
/// scene's size, spp and depth; seed 0). `progress(done_spp, total_spp)` is called after
/// each pass. Ctrl-C (or an exception raised by `progress`) stops after the current
/// pass: the samples done are written, as on the command line, then the exception is
/// raised. Releases the GIL while it traces.
#[pyfunction]
#[pyo3(signature = (
    scene, out, *, spp = None, seed = None, width = None, height = None, max_depth = None,
    camera = None, progress = None, in_memory = false,
))]
#[allow(clippy::too_many_arguments)] // One Python keyword argument each.
pub fn render(
    py: Python<'_>,
    scene: String,
    out: PathBuf,
    spp: Option<u32>,
    seed: Option<u64>,
    width: Option<u32>,
    height: Option<u32>,
    max_depth: Option<u32>,
    camera: Option<PathBuf>,
    progress: Option<Py<PyAny>>,
    in_memory: bool,
) -> PyResult<PyCapture> {
    let mut request = RenderRequest::new(scene, out);
    request.spp = spp;
    request.seed = seed.unwrap_or(request.seed);
    request.width = width;
    request.height = height;
    request.max_depth = max_depth;
    request.camera = camera;
    let job = py.detach(|| piaf::prepare_render(&request)).py()?;
    let capture_path = job.paths.capture.clone();
    let cancel = AtomicBool::new(false);
    let failure: Mutex<Option<PyErr>> = Mutex::new(None);
    // Between passes, on the thread that called render (the tracer's contract), so
    // Python's signal handlers run here.
    let report = |done: u32, total: u32| {
        Python::attach(|py| {
            let result = py.check_signals().and_then(|()| match &progress {
                Some(callback) => callback.call1(py, (done, total)).map(drop),
                None => Ok(()),
            });
            if let Err(e) = result {
                let mut slot = failure.lock().unwrap_or_else(|e| e.into_inner());
                slot.get_or_insert(e);
                cancel.store(true, Ordering::Relaxed);
            }
        })
    };
    // Built inside the closure: the observer's checkpoint hook type is not Sync, its
    // other two hooks are.
    let summary = py.detach(|| {
        job.run(&RenderObserver {
            cancel: Some(&cancel),
            progress: Some(&report),
            checkpoint: None,
        })
    });
    if let Some(e) = failure.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    summary.py()?;
    py.detach(|| PyCapture::open(&capture_path, read_mode(in_memory)))
        .py()
}

/// Merges captures of one scene and settings rendered with different seeds into the
/// capture `out` (bit for bit what `piaf merge` writes) and returns it opened.
#[pyfunction]
#[pyo3(signature = (captures, out, in_memory = false))]
pub fn merge(
    py: Python<'_>,
    captures: Vec<PathBuf>,
    out: PathBuf,
    in_memory: bool,
) -> PyResult<PyCapture> {
    let read = read_mode(in_memory);
    py.detach(|| {
        let paths: Vec<&Path> = captures.iter().map(PathBuf::as_path).collect();
        piaf::merge(&paths, &out, read)?;
        PyCapture::open(&out, read)
    })
    .py()
}

/// Archives the capture (or archive) at `capture` into `out` (`formats/archive.md`),
/// as `piaf archive` does: checked by decoding before it is written. `precision`:
/// "exact" (every bit) or "f16" (cluster sums and bounds rounded to 11 significant
/// bits); `keep_sums` keeps `SUMS`, which resuming and merging need; `level`: zstd's,
/// 1..=22. Returns what `piaf inspect --json` shows as "archive" for it. `piaf.open`
/// opens an archive as the capture it holds. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (
    capture, out, *,
    precision = piaf::ArchiveOptions::default().precision.name(),
    keep_sums = piaf::ArchiveOptions::default().keep_sums,
    level = piaf::ArchiveOptions::default().level,
    in_memory = false,
))]
pub fn archive<'py>(
    py: Python<'py>,
    capture: PathBuf,
    out: PathBuf,
    precision: &str,
    keep_sums: bool,
    level: i32,
    in_memory: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let options = piaf::ArchiveOptions {
        keep_sums,
        precision: piaf::precision_from_name(precision).py()?,
        level,
    };
    let archived = py
        .detach(|| piaf::archive(&capture, &out, &options, read_mode(in_memory)))
        .py()?;
    to_python(py, &piaf::ArchiveInfo::of(&archived.summary))
}

/// Decodes the archive `archive` into the capture `out`, as `piaf unarchive` does, and
/// returns it opened. Releases the GIL.
#[pyfunction]
#[pyo3(signature = (archive, out, in_memory = false))]
pub fn unarchive(
    py: Python<'_>,
    archive: PathBuf,
    out: PathBuf,
    in_memory: bool,
) -> PyResult<PyCapture> {
    py.detach(|| {
        piaf::unarchive(&archive, &out)?;
        PyCapture::open(&out, read_mode(in_memory))
    })
    .py()
}

/// An image argument: an EXR path, or an array of shape (height, width, 3).
fn image_argument(
    image: &Bound<'_, PyAny>,
    label: &str,
) -> PyResult<(String, u32, u32, Vec<[f32; 3]>)> {
    let py = image.py();
    let is_path = image.is_instance(&py.import("os")?.getattr("PathLike")?)?
        || image.is_instance_of::<pyo3::types::PyString>();
    if is_path {
        let path: PathBuf = image.extract()?;
        let (w, h, pixels) = py.detach(|| piaf::read_exr(&path)).py()?;
        Ok((path.display().to_string(), w, h, pixels))
    } else {
        let (w, h, pixels) = image_from_py(image)?;
        Ok((format!("<{label} array>"), w, h, pixels))
    }
}

/// relMSE, SMAPE, PSNR, SSIM and HDR-FLIP of `test` against `reference`, each an EXR
/// path or a (height, width, 3) array: the dict `piaf metrics --json` prints.
#[pyfunction]
pub fn metrics<'py>(
    py: Python<'py>,
    test: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let (tn, tw, th, t) = image_argument(test, "test")?;
    let (rn, rw, rh, r) = image_argument(reference, "reference")?;
    let measurement = py
        .detach(|| {
            piaf::measure_pixels(
                &NamedImage {
                    name: &tn,
                    width: tw,
                    height: th,
                    pixels: &t,
                },
                &NamedImage {
                    name: &rn,
                    width: rw,
                    height: rh,
                    pixels: &r,
                },
            )
        })
        .py()?;
    to_python(py, &measurement)
}

/// The first RGB(A) layer of an EXR as a new (height, width, 3) float32 array, linear,
/// row 0 at the top.
#[pyfunction]
pub fn read_exr(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyArray3<f32>>> {
    let (w, h, pixels) = py.detach(|| piaf::read_exr(&path)).py()?;
    image_to_py(py, w, h, pixels)
}

/// Writes a (height, width, 3) array (converted to float32) as the float EXR `path`,
/// replaced atomically.
#[pyfunction]
pub fn write_exr(py: Python<'_>, path: PathBuf, image: &Bound<'_, PyAny>) -> PyResult<()> {
    let (w, h, pixels) = image_from_py(image)?;
    py.detach(|| piaf::write_exr(&path, w, h, &pixels)).py()
}
