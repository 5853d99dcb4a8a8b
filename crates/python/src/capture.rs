//! `piaf.Capture`: an opened capture. Header fields are attributes, sections are
//! read-only numpy arrays over the mapping (`arrays`), and noise removal and the filters
//! run on a private working copy (`piaf::working_copy`) with the GIL released, so the
//! arrays a caller holds never change under it. Every parameter, default and check is the
//! `piaf` library's.

use std::sync::Mutex;

use numpy::{IntoPyArray, PyArray1, PyArray3};
use piaf::{FilterMethod, FilterRequest, ReadMode, RejectionParams};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use crate::arrays::{cluster_dtype, dtype, image_from_py, image_to_py, section_array};
use crate::errors::IntoPyResult;
use crate::json::to_python;

/// A capture opened read-only (memory-mapped, or read into memory with
/// `piaf.open(path, in_memory=True)`).
#[pyclass(frozen, module = "piaf", name = "Capture")]
pub struct PyCapture {
    inner: piaf::Capture,
    /// What the archive's prelude said, when `inner` was decoded from one.
    archive: Option<piaf::ArchiveInfo>,
    read: ReadMode,
    /// The writable copy noise removal sets outlier bits in, made at the first `filter`
    /// or `reject` and reused by the next (as `piaf sweep` reuses one mapping).
    work: Mutex<Option<piaf::Capture>>,
}

impl PyCapture {
    /// Opens `path` read-only; `read` also decides how the working copy is read.
    pub fn open(path: &std::path::Path, read: ReadMode) -> piaf::Result<Self> {
        let (inner, archive) = piaf::open_described(path, read)?;
        Ok(Self {
            inner,
            archive,
            read,
            work: Mutex::new(None),
        })
    }

    /// Runs `f` on the working copy, made first if needed. Called without the GIL.
    fn with_work<T>(
        &self,
        f: impl FnOnce(&mut piaf::Capture) -> piaf::Result<T>,
    ) -> piaf::Result<T> {
        // A panic in an earlier call cannot leave the copy half-updated in a way that
        // matters: every filter and rejection sets or clears every outlier bit first.
        let mut work = self.work.lock().unwrap_or_else(|e| e.into_inner());
        let copy = match &mut *work {
            Some(copy) => copy,
            None => work.insert(piaf::working_copy(&self.inner, self.read)?),
        };
        f(copy)
    }

    fn array<'py>(
        slf: &Bound<'py, Self>,
        bytes: &[u8],
        dtype: &Bound<'py, PyAny>,
        shape: &[usize],
    ) -> PyResult<Bound<'py, PyAny>> {
        section_array(slf.as_any(), bytes, dtype, shape)
    }

    fn hw(&self) -> (usize, usize) {
        let h = self.inner.header();
        (h.height as usize, h.width as usize)
    }
}

#[pymethods]
impl PyCapture {
    fn __repr__(&self) -> String {
        let h = self.inner.header();
        format!(
            "<piaf.Capture {} ({} × {}, {} layers, {} spp, scene {:?})>",
            self.inner.path().display(),
            h.width,
            h.height,
            h.n_layers(),
            h.samples_per_pixel,
            h.scene.name
        )
    }

    /// The file this capture was opened from.
    #[getter]
    fn path(&self) -> std::path::PathBuf {
        self.inner.path().to_path_buf()
    }

    /// Whether the capture was read into memory instead of mapped.
    #[getter]
    fn in_memory(&self) -> bool {
        self.read == ReadMode::InMemory
    }

    /// Image width in pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.header().width
    }

    /// Image height in pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.header().height
    }

    /// Number of path-vertex layers.
    #[getter]
    fn n_layers(&self) -> usize {
        self.inner.header().n_layers()
    }

    /// Clusters kept per pixel layer.
    #[getter]
    fn max_clusters(&self) -> u32 {
        self.inner.header().max_clusters
    }

    /// Samples per pixel the render was asked for and took.
    #[getter]
    fn samples_per_pixel(&self) -> u32 {
        self.inner.header().samples_per_pixel
    }

    /// Samples per pixel between cluster updates.
    #[getter]
    fn batch_size(&self) -> u32 {
        self.inner.header().batch_size
    }

    /// Luminance similarity µ of the clustering.
    #[getter]
    fn mu(&self) -> f32 {
        self.inner.header().mu
    }

    /// Weight φ of the gradient change in the merge score.
    #[getter]
    fn phi(&self) -> f32 {
        self.inner.header().phi
    }

    /// The random seed of the render.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.header().seed
    }

    /// Most path segments from the camera.
    #[getter]
    fn max_depth(&self) -> u32 {
        self.inner.header().max_depth
    }

    /// Russian roulette starts after this many bounces.
    #[getter]
    fn russian_roulette_depth(&self) -> u32 {
        self.inner.header().russian_roulette_depth
    }

    /// Version of piaf that wrote the capture.
    #[getter]
    fn piaf_version(&self) -> String {
        self.inner.header().piaf_version.clone()
    }

    /// The layers: name, first_vertex, last_vertex (None: no upper bound).
    #[getter]
    fn layers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.header().layers)
    }

    /// The scene: name and content_hash.
    #[getter]
    fn scene<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.header().scene)
    }

    /// The pinhole camera: eye, target, up, fov_y_deg.
    #[getter]
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.header().camera)
    }

    /// Wall time of the stages that produced the capture: [{stage, seconds}].
    #[getter]
    fn timings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.header().timings)
    }

    /// Free-form key/value pairs of the header.
    #[getter]
    fn metadata<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.inner.header().metadata)
    }

    /// The whole header as a dict (as `piaf inspect --json` has it).
    #[getter]
    fn header<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.inner.header())
    }

    /// (major, minor) format version of the file.
    #[getter]
    fn format_version(&self) -> (u16, u16) {
        let p = self.inner.prelude();
        (p.major, p.minor)
    }

    /// Size of the file in bytes.
    #[getter]
    fn file_len(&self) -> u64 {
        self.inner.file_len()
    }

    /// Address of the file's first byte in this process (the mapping, or the in-memory
    /// copy): every section array's data lies at `address + its section's offset`.
    #[getter]
    fn address(&self) -> usize {
        self.inner.bytes().as_ptr() as usize
    }

    /// The section table, as `piaf inspect --json` lists it.
    #[getter]
    fn sections<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &piaf::section_table(&self.inner))
    }

    /// `CLINDEX`: (n_layers × height × width + 1,) uint32, the clusters of pixel layer i
    /// are `clusters[cluster_index[i]:cluster_index[i + 1]]` (layer-major).
    #[getter]
    fn cluster_index<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let c = &slf.get().inner;
        let bytes = bytemuck::cast_slice(c.cluster_index());
        Self::array(
            slf,
            bytes,
            &dtype(slf.py(), "<u4")?,
            &[c.cluster_index().len()],
        )
    }

    /// `CLUSTERS`: (n_clusters,) of `piaf.CLUSTER_DTYPE` (radiance, irradiance, min, max,
    /// count_and_flag: count in bits 0..31, the outlier flag in bit 31).
    #[getter]
    fn clusters<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let c = &slf.get().inner;
        let bytes = bytemuck::cast_slice(c.clusters());
        Self::array(slf, bytes, cluster_dtype(slf.py())?, &[c.clusters().len()])
    }

    /// The outlier flag of every cluster as it is in the file (set by `piaf reject`), a
    /// (n_clusters,) bool array. A copy: a bit cannot be viewed as a bool in place.
    #[getter]
    fn outliers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        outlier_mask(&self.inner).into_pyarray(py)
    }

    /// `DEPTH`: (height, width) float32, distance to the first hit (0 where none).
    #[getter]
    fn depth<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = slf.get().hw();
        let bytes = bytemuck::cast_slice(slf.get().inner.depth());
        Self::array(slf, bytes, &dtype(slf.py(), "<f4")?, &[h, w])
    }

    /// `NORMAL`: (height, width, 3) float32, shading normal at the first hit.
    #[getter]
    fn normal<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = slf.get().hw();
        let bytes = bytemuck::cast_slice(slf.get().inner.normal());
        Self::array(slf, bytes, &dtype(slf.py(), "<f4")?, &[h, w, 3])
    }

    /// `TEXTURE`: (n_layers, height, width, 3) float32, the texture buffer T per layer.
    #[getter]
    fn texture<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = slf.get().hw();
        let l = slf.get().inner.header().n_layers();
        let bytes = bytemuck::cast_slice(slf.get().inner.texture());
        Self::array(slf, bytes, &dtype(slf.py(), "<f4")?, &[l, h, w, 3])
    }

    /// `EMISSION`: (height, width, 3) float32, emission seen directly by the camera.
    #[getter]
    fn emission<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = slf.get().hw();
        let bytes = bytemuck::cast_slice(slf.get().inner.emission());
        Self::array(slf, bytes, &dtype(slf.py(), "<f4")?, &[h, w, 3])
    }

    /// `RADIANCE`: (height, width, 3) float32, the path-traced (unfiltered) image.
    #[getter]
    fn radiance<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = slf.get().hw();
        let bytes = bytemuck::cast_slice(slf.get().inner.radiance());
        Self::array(slf, bytes, &dtype(slf.py(), "<f4")?, &[h, w, 3])
    }

    /// `SPP`: (height, width) uint32, samples taken in each pixel.
    #[getter]
    fn sample_count<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = slf.get().hw();
        let bytes = bytemuck::cast_slice(slf.get().inner.sample_count());
        Self::array(slf, bytes, &dtype(slf.py(), "<u4")?, &[h, w])
    }

    /// `SUMS` (optional): (height, width, 13 + 4 × n_layers) float64, the tracer's exact
    /// per-pixel sums (formats/capture.md); None when the capture has none.
    #[getter]
    fn sums<'py>(slf: &Bound<'py, Self>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let c = &slf.get().inner;
        let (h, w) = slf.get().hw();
        let per_pixel = 13 + 4 * c.header().n_layers();
        match c.extra_section(piaf::SUMS_TAG) {
            // A SUMS of another length is the tracer's to refuse (on resume or merge);
            // here it is shown flat rather than misread.
            Some(bytes) if bytes.len() == h * w * per_pixel * 8 => Ok(Some(Self::array(
                slf,
                bytes,
                &dtype(slf.py(), "<f8")?,
                &[h, w, per_pixel],
            )?)),
            Some(bytes) => Ok(Some(Self::array(
                slf,
                bytes,
                &dtype(slf.py(), "u1")?,
                &[bytes.len()],
            )?)),
            None => Ok(None),
        }
    }

    /// Checks every section checksum and invariant (reads the whole file), as
    /// `piaf inspect --verify`; raises `piaf.InputError` naming the failed check.
    fn verify(&self, py: Python<'_>) -> PyResult<()> {
        use piaf::Context;
        py.detach(|| {
            self.inner
                .verify()
                .context("verifying the capture")
                .map(|_| ())
        })
        .py()
    }

    /// The paper's Table 2 and more, as `piaf inspect --json` has it under "statistics".
    fn statistics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        // As `piaf inspect` reads them: refused on a cluster index that cannot be read.
        let inspection = py.detach(|| piaf::describe(&self.inner, false)).py()?;
        to_python(py, &inspection.statistics)
    }

    /// Everything `piaf inspect --json` prints: format, header, path, sections,
    /// statistics, verified (after a full check when `verify`).
    #[pyo3(signature = (verify = false))]
    fn inspect<'py>(&self, py: Python<'py>, verify: bool) -> PyResult<Bound<'py, PyAny>> {
        if verify {
            self.verify(py)?;
        }
        let inspection = py.detach(|| piaf::describe(&self.inner, verify)).py()?;
        let inspection = piaf::Inspection {
            archive: self.archive.clone(),
            ..inspection
        };
        to_python(py, &inspection)
    }

    /// Noise removal, then the filter: the image as a new (height, width, 3) float32
    /// array, what `piaf filter` writes with the same options. Defaults are the
    /// library's, `piaf.FILTER_DEFAULTS` (the paper's setting with the binned
    /// mixing; density None: the capture's samples per pixel clamped to 4..16, and with
    /// the binned mixing in the layers of longer paths also to 4..32 and 4..64, a cluster
    /// kept by the share of the three it passes). `method`:
    /// "poisson", "cross-bilateral", "oidn" (builds with the `oidn` feature) or "none";
    /// `mixing`: "binned", "consistent" or "paper"; `mixture_prior`: τ, replacing
    /// `mixing`; `patch_radius`: r of the patch test of the consistent and binned
    /// mixings (0..=2). The
    /// capture's own arrays are not changed. Releases the GIL while it runs.
    #[pyo3(signature = (
        method = FilterRequest::default().method.name(),
        density = FilterRequest::default().density,
        sigma = FilterRequest::default().sigma,
        mu = FilterRequest::default().mu,
        mixing = piaf::mixing_name(FilterRequest::default().mixing),
        mixture_prior = None,
        patch_radius = FilterRequest::default().patch_radius,
        rejection = FilterRequest::default().rejection,
        energy_keep = FilterRequest::default().energy_keep,
    ))]
    #[allow(clippy::too_many_arguments)] // One Python keyword argument each.
    fn filter<'py>(
        &self,
        py: Python<'py>,
        method: &str,
        density: Option<u32>,
        sigma: u32,
        mu: f32,
        mixing: &str,
        mixture_prior: Option<f32>,
        patch_radius: u32,
        rejection: bool,
        energy_keep: bool,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let request = filter_request(
            method,
            density,
            sigma,
            mu,
            mixing,
            mixture_prior,
            patch_radius,
            rejection,
            energy_keep,
        )?;
        // Parameters before the working copy, whose verification reads the whole file.
        request.validate().py()?;
        let filtered = py
            .detach(|| self.with_work(|c| piaf::filter_capture(c, &request)))
            .py()?;
        image_to_py(py, filtered.width, filtered.height, filtered.image)
    }

    /// Where the binned mixing (the default) places its luminance bins for this capture:
    /// per layer, log2 of the luminance of its bottom lit bin's centre, from every
    /// cluster of the capture (a pass over them all). A farm's driver works them out
    /// once and gives them to every `filter_band`, so that each band reads only its
    /// rows. Releases the GIL while it runs.
    fn bin_scales(&self, py: Python<'_>) -> Vec<f32> {
        py.detach(|| piaf::BinScales::of(&self.inner).log2_bottoms())
    }

    /// The rows `first_row .. end_row` of what `filter` gives with the same options, as
    /// `piaf filter --rows` makes them: read from only those rows of the capture and the
    /// rows the windows reach, for a farm to filter a large image in bands. Returns
    /// `(first_row, image, rejected, source)`: the band's (rows, width, 3) float32
    /// pixels before the energy step, each pixel's rejected energy (a list of arrays of
    /// the same shape, one per layer of the capture; None when nothing is to be spread)
    /// and what it is a band of (capture and settings).
    /// `stitch` puts bands together into `filter`'s image, bit for bit. OIDN has no
    /// bands. `bin_scales`: `bin_scales()` of this capture, worked out once for every
    /// band (by a farm's driver), so that a band with the binned mixing reads only its
    /// rows; None: the band works them out, reading every cluster. Releases the GIL
    /// while it runs.
    #[pyo3(signature = (
        first_row,
        end_row,
        method = FilterRequest::default().method.name(),
        density = FilterRequest::default().density,
        sigma = FilterRequest::default().sigma,
        mu = FilterRequest::default().mu,
        mixing = piaf::mixing_name(FilterRequest::default().mixing),
        mixture_prior = None,
        patch_radius = FilterRequest::default().patch_radius,
        rejection = FilterRequest::default().rejection,
        energy_keep = FilterRequest::default().energy_keep,
        bin_scales = None,
    ))]
    #[allow(clippy::too_many_arguments)] // One Python keyword argument each.
    fn filter_band<'py>(
        &self,
        py: Python<'py>,
        first_row: u32,
        end_row: u32,
        method: &str,
        density: Option<u32>,
        sigma: u32,
        mu: f32,
        mixing: &str,
        mixture_prior: Option<f32>,
        patch_radius: u32,
        rejection: bool,
        energy_keep: bool,
        bin_scales: Option<Vec<f32>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let bin_scales = bin_scales
            .map(|bottoms| {
                piaf::bin_scales_from(&bottoms, "bin_scales (from Capture.bin_scales())")
            })
            .transpose()
            .py()?;
        let request = filter_request(
            method,
            density,
            sigma,
            mu,
            mixing,
            mixture_prior,
            patch_radius,
            rejection,
            energy_keep,
        )?;
        let band = py
            .detach(|| {
                piaf::filter_band_with_bin_scales(
                    &self.inner,
                    &request,
                    first_row..end_row,
                    bin_scales.as_ref(),
                )
            })
            .py()?;
        let rows = band.rows().len() as u32;
        let image = image_to_py(py, band.width, rows, band.image)?;
        let rejected = match band.rejected {
            Some(layers) => Some(
                layers
                    .into_iter()
                    .map(|r| image_to_py(py, band.width, rows, r))
                    .collect::<PyResult<Vec<_>>>()?,
            ),
            None => None,
        };
        (band.first_row, image, rejected, band.source).into_pyobject(py)
    }

    /// The image the bands of `filter_band` make together (every row once, in any
    /// order, all with the same source): their pixels with the rejected energy spread
    /// over them once, as `filter` spreads it. A (height, width, 3) float32 array.
    fn stitch<'py>(
        &self,
        py: Python<'py>,
        bands: Vec<PyBand<'py>>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let h = self.inner.header();
        let (width, height) = (h.width, h.height);
        let mut read = Vec::with_capacity(bands.len());
        for (first_row, image, rejected, source) in bands {
            let (w, _, image) = image_from_py(&image)?;
            let rejected = match rejected {
                Some(layers) => Some(
                    layers
                        .iter()
                        .map(|r| Ok(image_from_py(r)?.2))
                        .collect::<PyResult<Vec<_>>>()?,
                ),
                None => None,
            };
            read.push(piaf::Band {
                width: w,
                height,
                first_row,
                image,
                rejected,
                source,
                filter_seconds: 0.0,
            });
        }
        let image = py.detach(|| piaf::stitch(&self.inner, &read)).py()?;
        image_to_py(py, width, height, image)
    }

    /// Noise removal alone, as `piaf reject` runs it: the outlier flag it sets on every
    /// cluster, a (n_clusters,) bool array aligned with `clusters`. Defaults are the
    /// library's, `piaf.REJECTION_DEFAULTS` (density None: the capture's samples per
    /// pixel clamped to 4..16, and in the layers of longer paths also to 4..32 and 4..64:
    /// a cluster that fails any of the three is flagged, though the filter keeps a third
    /// of it for each it passes). The capture's own arrays are not changed. Releases the
    /// GIL while it runs.
    #[pyo3(signature = (
        density = None,
        sigma = RejectionParams::paper().window_px,
        mu = RejectionParams::paper().mu,
    ))]
    fn reject<'py>(
        &self,
        py: Python<'py>,
        density: Option<u32>,
        sigma: u32,
        mu: f32,
    ) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let spp = self.inner.header().samples_per_pixel;
        let params = piaf::rejection_params_for(density, mu, sigma, spp).py()?;
        let mask = py
            .detach(|| {
                self.with_work(|c| {
                    piaf::reject_capture(c, &params)?;
                    Ok(outlier_mask(c))
                })
            })
            .py()?;
        Ok(mask.into_pyarray(py))
    }
}

/// The filter's parameters from the keyword arguments of `filter` and `filter_band`.
#[allow(clippy::too_many_arguments)] // One Python keyword argument each.
fn filter_request(
    method: &str,
    density: Option<u32>,
    sigma: u32,
    mu: f32,
    mixing: &str,
    mixture_prior: Option<f32>,
    patch_radius: u32,
    rejection: bool,
    energy_keep: bool,
) -> PyResult<FilterRequest> {
    Ok(FilterRequest {
        method: FilterMethod::from_name(method).py()?,
        density,
        sigma,
        mu,
        mixing: piaf::mixing_from_name(mixing, mixture_prior).py()?,
        patch_radius,
        rejection,
        energy_keep,
    })
}

/// A band as `filter_band` returns it: (first_row, image, rejected per layer, source).
type PyBand<'py> = (
    u32,
    Bound<'py, PyAny>,
    Option<Vec<Bound<'py, PyAny>>>,
    String,
);

fn outlier_mask(capture: &piaf::Capture) -> Vec<bool> {
    capture.clusters().iter().map(|c| c.is_outlier()).collect()
}
