//! `piaf::Error` as Python exceptions: one class per [`ErrorKind`], all under
//! `piaf.Error`, each also a subclass of the built-in exception a Python caller would
//! catch for that kind (`ValueError` for a parameter, `OSError` for an input or output, `MemoryError` for
//! a render too big for the machine).
//! The message is the error's Display, the same text the command line prints after
//! `piaf: error: `. Nothing here decides what kind an error is: the library does.

use piaf::ErrorKind;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The classes, made once when the module is imported.
static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

struct Classes {
    parameter: Py<PyType>,
    input: Py<PyType>,
    output: Py<PyType>,
    unavailable: Py<PyType>,
    resources: Py<PyType>,
    interrupted: Py<PyType>,
}

/// (name, kind, built-in base, docstring) of each class; `Error` is the base of all.
const KINDS: [(&str, ErrorKind, &str, &str); 6] = [
    (
        "ParameterError",
        ErrorKind::Parameter,
        "ValueError",
        "A parameter out of its range, or options that do not go together.",
    ),
    (
        "InputError",
        ErrorKind::Input,
        "OSError",
        "An input that cannot be used: missing, damaged (a capture whose checks fail), of another version, or not compatible with the other inputs.",
    ),
    (
        "OutputError",
        ErrorKind::Output,
        "OSError",
        "An output that cannot be written (a missing or read-only folder, a full disk, a name that is also an input).",
    ),
    (
        "UnavailableError",
        ErrorKind::Unavailable,
        "RuntimeError",
        "Something this build of piaf does not have (e.g. the `oidn` feature).",
    ),
    (
        "ResourceError",
        ErrorKind::Resources,
        "MemoryError",
        "More than this machine has (the memory a render needs).",
    ),
    (
        "Interrupted",
        ErrorKind::Interrupted,
        "RuntimeError",
        "The work was stopped before anything could be written.",
    ),
];

/// Creates `piaf.Error` and its subclasses (multiple inheritance, which pyo3's
/// `create_exception!` cannot express) and adds them to `module`.
pub fn register(module: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = module.py();
    let builtins = py.import("builtins")?;
    let type_ = builtins.getattr("type")?;
    let make = |name: &str, bases: Bound<'_, PyTuple>, doc: &str| -> PyResult<Py<PyType>> {
        let dict = PyDict::new(py);
        dict.set_item("__module__", "piaf")?;
        dict.set_item("__doc__", doc)?;
        let class = type_.call1((name, bases, dict))?.cast_into::<PyType>()?;
        module.add(name, &class)?;
        Ok(class.unbind())
    };
    let base = make(
        "Error",
        PyTuple::new(py, [builtins.getattr("Exception")?])?,
        "Every error of piaf; its message is what the command line prints.",
    )?;
    let mut made = Vec::new();
    for (name, _, builtin, doc) in KINDS {
        let bases = PyTuple::new(
            py,
            [base.bind(py).clone().into_any(), builtins.getattr(builtin)?],
        )?;
        made.push(make(name, bases, doc)?);
    }
    let [
        parameter,
        input,
        output,
        unavailable,
        resources,
        interrupted,
    ]: [Py<PyType>; 6] = made
        .try_into()
        .map_err(|_| PyRuntimeError::new_err("piaf: six exception classes expected"))?;
    // A second import of the module (a sub-interpreter) keeps the first classes.
    let _ = CLASSES.set(
        py,
        Classes {
            parameter,
            input,
            output,
            unavailable,
            resources,
            interrupted,
        },
    );
    Ok(())
}

/// The Python exception for a library error.
pub fn to_py(e: piaf::Error) -> PyErr {
    Python::attach(|py| {
        let Some(classes) = CLASSES.get(py) else {
            return PyRuntimeError::new_err(e.to_string());
        };
        let class = match e.kind() {
            ErrorKind::Parameter => &classes.parameter,
            ErrorKind::Input => &classes.input,
            ErrorKind::Output => &classes.output,
            ErrorKind::Unavailable => &classes.unavailable,
            ErrorKind::Resources => &classes.resources,
            ErrorKind::Interrupted => &classes.interrupted,
        };
        PyErr::from_type(class.bind(py).clone(), e.to_string())
    })
}

/// `.py()?` on a library result.
pub trait IntoPyResult<T> {
    fn py(self) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for piaf::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
