//! piaf's experiment harness: every number in `docs/results.md` and `docs/stability.md`
//! comes from here. It renders converged references (cached under `.piaf-cache/`), runs
//! every compared [`Method`] on captures of the bundled scenes at several sample counts
//! ([`error_against_time`]) and on the cases where denoisers fail ([`stability`]), and
//! writes the charts, crops, tables and pages. `piaf eval` and `piaf reference` only call
//! it.
//!
//! It sits above the libraries it measures (tracer, rejection, filter, metrics, scenegen)
//! and below the `piaf` library of operations; nothing here parses arguments or prints
//! progress: that goes through a [`Log`].

#![forbid(unsafe_code)]

mod chart;
mod error_time;
mod log;
mod methods;
pub mod reference;
mod stability;

pub use chart::{Series, error_against_time_svg};
pub use error_time::{EvalOptions, SCENES, error_against_time};
pub use log::{EvalError, Log, Quiet, eval_command};
pub use methods::{Method, MethodRun, run_methods};
pub use reference::{ReferenceRecord, ensure_reference, reference_settings};
pub use stability::{Outcome, stability};
