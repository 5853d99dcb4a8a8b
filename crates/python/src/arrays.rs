//! numpy arrays over a capture's sections without copying: the bytes of a section as a
//! read-only `uint8` array whose base object is the Python `Capture` that owns the
//! mapping (so the mapping outlives every array that refers to it), then viewed with the
//! section's dtype and shape by numpy itself. Holds the crate's one `unsafe` block.
//! Images leave Rust (filter results, EXR reads) as new, owned arrays.

use numpy::ndarray::{Array3, ArrayView1};
use numpy::{IntoPyArray, PyArray1, PyArray3, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList};

use piaf::ClusterStatistics;

/// `bytes`, which must lie in memory that `owner` keeps alive and unchanged for as long
/// as it lives, as a read-only numpy array of `dtype` and `shape` whose base chain ends
/// at `owner`.
pub fn section_array<'py>(
    owner: &Bound<'py, PyAny>,
    bytes: &[u8],
    dtype: &Bound<'py, PyAny>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let py = owner.py();
    let view = ArrayView1::from(bytes);
    // SAFETY: `owner` is the `Capture` whose (frozen) pyclass holds the `piaf::Capture`
    // these bytes belong to; numpy keeps `owner` as the array's base object, so the
    // mapping (or the in-memory copy) is neither dropped nor moved while the array
    // lives. The bytes are never written through the array: it is made read-only
    // before any Python code sees it, and numpy refuses to make an array writeable
    // again when its base does not export a writable buffer (a `Capture` exports none).
    let raw = unsafe { PyArray1::<u8>::borrow_from_array(&view, owner.clone()) };
    let flags = PyDict::new(py);
    flags.set_item("write", false)?;
    raw.call_method("setflags", (), Some(&flags))?;
    raw.call_method1("view", (dtype,))?
        .call_method1("reshape", (shape.to_vec(),))
}

/// The numpy dtype of `formats/capture.md`'s `ClusterStatistics`: 36 bytes, fields at the
/// offsets of the spec's table, little-endian.
pub fn cluster_dtype(py: Python<'_>) -> PyResult<&Bound<'_, PyAny>> {
    static DTYPE: PyOnceLock<Py<PyAny>> = PyOnceLock::new();
    DTYPE
        .get_or_try_init(py, || {
            use std::mem::{offset_of, size_of};
            let size = size_of::<ClusterStatistics>();
            let count_offset = offset_of!(ClusterStatistics, max) + 4;
            // The count word is private to the format crate; it is the last field.
            if count_offset + 4 != size {
                return Err(PyValueError::new_err(
                    "ClusterStatistics no longer ends with its count word",
                ));
            }
            let spec = PyDict::new(py);
            spec.set_item(
                "names",
                ["radiance", "irradiance", "min", "max", "count_and_flag"],
            )?;
            let f3 = ("<f4", (3,)).into_pyobject(py)?.into_any();
            let f = "<f4".into_pyobject(py)?.into_any();
            let u = "<u4".into_pyobject(py)?.into_any();
            spec.set_item(
                "formats",
                PyList::new(py, [f3.clone(), f3, f.clone(), f, u])?,
            )?;
            spec.set_item(
                "offsets",
                [
                    offset_of!(ClusterStatistics, radiance),
                    offset_of!(ClusterStatistics, irradiance),
                    offset_of!(ClusterStatistics, min),
                    offset_of!(ClusterStatistics, max),
                    count_offset,
                ],
            )?;
            spec.set_item("itemsize", size)?;
            Ok(py.import("numpy")?.call_method1("dtype", (spec,))?.unbind())
        })
        .map(|d| d.bind(py))
}

/// A numpy dtype by name (`"<f4"`).
pub fn dtype<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("numpy")?.call_method1("dtype", (name,))
}

/// An image as a new (height, width, 3) float32 array.
pub fn image_to_py(
    py: Python<'_>,
    width: u32,
    height: u32,
    pixels: Vec<[f32; 3]>,
) -> PyResult<Bound<'_, PyArray3<f32>>> {
    let flat: Vec<f32> = pixels.into_iter().flatten().collect();
    let array = Array3::from_shape_vec((height as usize, width as usize, 3), flat)
        .map_err(|e| PyValueError::new_err(format!("an image of {width} × {height}: {e}")))?;
    Ok(array.into_pyarray(py))
}

/// Any array-like of shape (height, width, 3) as float32 pixels: (width, height, pixels).
/// Copies (numpy converts the type and makes it contiguous when needed); images are
/// small next to captures.
pub fn image_from_py(image: &Bound<'_, PyAny>) -> PyResult<(u32, u32, Vec<[f32; 3]>)> {
    let py = image.py();
    let np = py.import("numpy")?;
    let array = np.call_method1("ascontiguousarray", (image, "<f4"))?;
    let array = array.cast_into::<PyArray3<f32>>().map_err(|_| {
        PyValueError::new_err("an image must be an array of shape (height, width, 3)")
    })?;
    let shape = array.shape().to_vec();
    if shape[2] != 3 || shape[0] == 0 || shape[1] == 0 {
        return Err(PyValueError::new_err(format!(
            "an image must have shape (height, width, 3), not {shape:?}"
        )));
    }
    let (Ok(h), Ok(w)) = (u32::try_from(shape[0]), u32::try_from(shape[1])) else {
        return Err(PyValueError::new_err(format!(
            "an image of shape {shape:?} is too large"
        )));
    };
    let readonly = array.readonly();
    let flat = readonly
        .as_slice()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((w, h, bytemuck::cast_slice(flat).to_vec()))
}
