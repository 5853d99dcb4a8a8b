//! `piaf._piaf`, the native half of the Python package `piaf` (python/piaf/ re-exports
//! it): captures as numpy arrays without copying, and the operations of the `piaf`
//! library — render, merge, filter, reject, inspect, metrics, EXR in and out.
//!
//! It only wraps `piaf`, as the command line does: every parameter, default, check and
//! error message is the library's; this crate converts arguments and results, releases
//! the GIL around the work, and maps `piaf::ErrorKind` to exception classes. It never
//! uses the crates below `piaf`.

mod arrays;
mod capture;
mod errors;
mod json;
mod operations;

use piaf::{FilterMethod, FilterRequest, RejectionParams};
use pyo3::prelude::*;
use pyo3::types::PyDict;

#[pymodule]
fn _piaf(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    errors::register(m)?;
    m.add_class::<capture::PyCapture>()?;
    m.add_function(wrap_pyfunction!(operations::open, m)?)?;
    m.add_function(wrap_pyfunction!(operations::render, m)?)?;
    m.add_function(wrap_pyfunction!(operations::merge, m)?)?;
    m.add_function(wrap_pyfunction!(operations::archive, m)?)?;
    m.add_function(wrap_pyfunction!(operations::unarchive, m)?)?;
    m.add_function(wrap_pyfunction!(operations::metrics, m)?)?;
    m.add_function(wrap_pyfunction!(operations::read_exr, m)?)?;
    m.add_function(wrap_pyfunction!(operations::write_exr, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("CLUSTER_DTYPE", arrays::cluster_dtype(py)?)?;
    m.add("OIDN_AVAILABLE", piaf::OIDN_AVAILABLE)?;
    m.add(
        "METHODS",
        FilterMethod::NAMES.map(|(name, _)| name).to_vec(),
    )?;
    m.add("MIXINGS", piaf::MIXING_NAMES.map(|(name, _)| name).to_vec())?;
    // The defaults of Capture.filter and Capture.reject, from the library, for callers
    // that want to show or sweep around them.
    let f = FilterRequest::default();
    let filter = PyDict::new(py);
    filter.set_item("method", f.method.name())?;
    filter.set_item("density", f.density)?;
    filter.set_item("sigma", f.sigma)?;
    filter.set_item("mu", f.mu)?;
    filter.set_item("mixing", piaf::mixing_name(f.mixing))?;
    filter.set_item("patch_radius", f.patch_radius)?;
    filter.set_item("rejection", f.rejection)?;
    filter.set_item("energy_keep", f.energy_keep)?;
    m.add("FILTER_DEFAULTS", filter)?;
    let r = RejectionParams::paper();
    let rejection = PyDict::new(py);
    // None: the capture's default, piaf::default_density.
    rejection.set_item("density", None::<u32>)?;
    rejection.set_item("sigma", r.window_px)?;
    rejection.set_item("mu", r.mu)?;
    m.add("REJECTION_DEFAULTS", rejection)?;
    Ok(())
}
