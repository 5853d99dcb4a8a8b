//! piaf: render Monte Carlo images once, denoise them many times. This crate is the set
//! of operations a user runs — render (new, resumed, with checkpoints), merge, filter,
//! reject, sweep, export, inspect, compare, metrics, reference, eval, archive,
//! unarchive — each with typed parameters
//! (their defaults and ranges defined once, here or in the library below), a typed
//! [`Error`], and outputs checked before the work and written as one set
//! ([`outputs`]). The command line and the Python module only wrap it: they parse
//! arguments, show progress and print what these functions return.
//!
//! Below it: `piaf-format` (the capture), `piaf-tracer`, `piaf-rejection`,
//! `piaf-filter`, `piaf-metrics` and the harness `piaf-eval`; see ARCHITECTURE.md.

#![forbid(unsafe_code)]

mod archive;
mod band;
mod error;
mod export;
mod filter;
mod harness;
mod image;
mod inspect;
mod measure;
mod open;
pub mod outputs;
mod render;
mod scenes;

pub use archive::{
    ArchiveCheck, Archived, PRECISION_NAMES, Precision, Unarchived, archive, check_archive,
    precision_from_name, unarchive,
};
pub use band::{
    Band, band_halo, bin_scales_from, filter_band, filter_band_file, filter_band_with_bin_scales,
    parse_rows, stitch, stitch_files,
};
pub use error::{Context, Error, ErrorKind, Result};
pub use export::{Exported, export};
pub use filter::{
    FilterMethod, FilterProgress, FilterRequest, Filtered, MIXING_NAMES, Preview, RejectionRun,
    SweepRequest, SweepSummary, filter_capture, filter_file, filter_params, mixing_from_name,
    mixing_name, reject_capture, reject_file, rejection_params, rejection_params_for, sweep_file,
};
pub use harness::{
    EvalOptions, Log, Outcome, Quiet, ReferenceRecord, ReferenceRequest, eval, reference, stability,
};
pub use image::{read_exr, write_exr};
pub use inspect::{
    ArchiveInfo, Comparison, FormatVersion, HeaderDifference, Inspection, LayerDifference,
    RadianceDifference, SectionSummary, compare, describe, inspect, open_described, section_table,
};
pub use measure::{
    Measurement, Merged, NamedImage, measure, measure_pixels, merge, write_error_map,
};
pub use open::{ReadMode, open_verified, working_copy};
pub use render::{
    RenderJob, RenderObserver, RenderPaths, RenderRequest, RenderSummary, ResumeRequest, Writing,
    check_exposure, prepare_render, prepare_resume,
};
pub use scenes::{BundledScene, bundled_scenes, load_scene};

pub use piaf_archive::{ArchiveOptions, ArchiveSummary, StreamSummary};
/// The types of the libraries below that appear in the parameters above.
pub use piaf_filter::{BinScales, Mixing, OIDN_AVAILABLE};
pub use piaf_format::{Capture, CaptureStatistics, ClusterStatistics, SUMS_TAG};
pub use piaf_rejection::{RejectionParams, default_density};
pub use piaf_tracer::{ClusterParams, Estimator, GradientDifference, LightSampling, Sampler};
