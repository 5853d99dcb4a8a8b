//! The piaf capture file (`formats/capture.md` is its specification): the per-pixel,
//! per-layer sample clusters of Doidge & Jones, "Probabilistic Illumination-Aware
//! Filtering for Monte Carlo Rendering" (§4.1), with the G-buffers the filter needs.
//!
//! Writers fill a [`CaptureData`] (or a [`CaptureBuilder`]) and write it atomically;
//! readers [`Capture::open`] a file, which maps it and views each section as a typed
//! slice without copying. This crate knows the file, not who writes or reads it.

mod capture;
mod cluster;
mod data;
mod error;
mod example;
mod header;
mod invariants;
mod layout;
mod rows;
mod staged;
mod stats;
mod verify;
mod write;

pub use capture::{Capture, LayerClusters, OpenMode, kept_share};
pub use cluster::{ClusterStatistics, CountOverflow, luminance, overlap, overlaps};
pub use data::{CaptureBuilder, CaptureData, CaptureParts, ExtraSection, ExtraSectionRef};
pub use error::{CaptureError, Problem};
pub use example::{random_capture, tiny_capture};
pub use header::{
    CameraRecord, CaptureHeader, HeaderProblem, LayerDescription, MAX_CLUSTERS_LIMIT,
    MAX_DIMENSION, MAX_HEADER_BYTES, MAX_LAYERS, SceneIdentity, StageTiming, paper_layers,
};
pub use layout::{
    ElementType, MAGIC, PRELUDE_LEN, Prelude, SECTION_ALIGN, SECTION_ENTRY_LEN, SUMS_TAG,
    SectionEntry, SectionKind, VERSION_MAJOR, VERSION_MINOR,
};
pub use staged::{StagedFile, write_file_atomically};
pub use stats::{CaptureStatistics, LayerStatistics};
