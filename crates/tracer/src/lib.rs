//! piaf's CPU path tracer (Doidge & Jones, "Probabilistic Illumination-Aware Filtering
//! for Monte Carlo Rendering", §4.1): loads OBJ/MTL scenes, traces paths with next event
//! estimation and MIS, splits each light contribution into path-vertex layers (R_v and
//! I_v, Eqns. 4–5), clusters them per pixel layer (Eqn. 6) and returns a capture.
//!
//! It writes no files itself: the caller stores the returned capture
//! ([`RenderedCapture`]) and image.

#![forbid(unsafe_code)]

pub mod bsdf;
pub mod camera;
mod cluster_rows;
pub mod clusters;
pub mod integrator;
mod limits;
mod locate;
mod merge;
mod render;
mod resume;
pub mod sampler;
pub mod scene;
mod settings;
mod sums;
pub mod texture;

pub use camera::{Camera, CameraSpec};
pub use clusters::{ClusterParams, GradientDifference};
pub use integrator::{Estimator, LightSampling, MAX_TRACE_LAYERS, PathSample, PathSettings};
pub use locate::{
    BUNDLED_SCENES, BundledFiles, check_fits_in_memory, check_scene_fits_in_memory, load_scene,
    load_scene_with,
};
pub use merge::{MergeError, merge_captures};
pub use render::{
    Checkpoint, RenderControl, RenderOutput, RenderState, RenderedCapture, TRACER_REVISION, render,
    render_from,
};
pub use resume::{ResumeError, resume_settings, settings_from_header};
pub use sampler::Sampler;
pub use scene::{Scene, SceneError, SceneFile};
pub use settings::{RenderSettings, SettingsError};
pub use sums::sums_per_pixel;
