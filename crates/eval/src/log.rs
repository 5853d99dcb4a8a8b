//! What the harness shares: where it reports progress ([`Log`]), its error, and how it
//! writes files (atomically, naming the file in the error).

/// Where the harness reports what it is doing; the command line draws it.
pub trait Log: Sync {
    /// A line of status ("eval cornell at 16 spp").
    fn note(&self, text: &str);
    /// A long render starts (a reference): `samples` is its total, samples per pixel
    /// times pixels.
    fn tracing_started(&self, samples: u64) {
        let _ = samples;
    }
    /// `done` of `total` samples per pixel of that render are traced.
    fn tracing_progress(&self, done: u32, total: u32) {
        let _ = (done, total);
    }
    /// That render is over.
    fn tracing_finished(&self) {}
}

/// A [`Log`] that drops everything (for tests and library callers).
pub struct Quiet;

impl Log for Quiet {
    fn note(&self, _text: &str) {}
}

/// What can stop a run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Scene(#[from] piaf_tracer::SceneError),
    #[error(transparent)]
    Settings(#[from] piaf_tracer::SettingsError),
    #[error(transparent)]
    Capture(#[from] piaf_format::CaptureError),
    #[error(transparent)]
    Rejection(#[from] piaf_rejection::RejectionError),
    #[error(transparent)]
    Filter(#[from] piaf_filter::FilterError),
    #[error(transparent)]
    Image(#[from] piaf_metrics::ImageError),
    #[error("{what} {}: {source}", path.display())]
    Io {
        what: &'static str,
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Plan(String),
}

/// Writes `bytes` to `path` atomically, naming the file in the error.
pub(crate) fn write_file(path: &std::path::Path, bytes: &[u8]) -> Result<(), EvalError> {
    piaf_format::write_file_atomically(path, bytes).map_err(|source| EvalError::Io {
        what: "writing",
        path: path.to_path_buf(),
        source,
    })
}

pub(crate) fn create_dir(path: &std::path::Path) -> Result<(), EvalError> {
    std::fs::create_dir_all(path).map_err(|source| EvalError::Io {
        what: "creating",
        path: path.to_path_buf(),
        source,
    })
}

/// The command line that regenerates a page, with the OIDN feature when this build has it.
pub fn eval_command(args: &str) -> String {
    let features = if piaf_filter::OIDN_AVAILABLE {
        " --features oidn"
    } else {
        ""
    };
    format!("cargo run --release -p piaf-cli{features} -- {args}")
}
