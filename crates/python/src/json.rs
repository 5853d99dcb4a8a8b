//! The library's serialisable results (header, statistics, inspection, metrics) as
//! Python dicts and lists: through the same serde_json text `piaf ... --json` prints,
//! parsed by Python's `json`, so a value here equals the command line's, key for key
//! and bit for bit.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde::Serialize;

pub fn to_python<'py>(py: Python<'py>, value: &impl Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| PyValueError::new_err(format!("piaf: a result did not serialise: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}
