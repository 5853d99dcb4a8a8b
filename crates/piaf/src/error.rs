//! The error of every operation: what kind of failure it is (for a caller that maps it,
//! e.g. to a Python exception class) and the chain of what went wrong, each step with its
//! context ("verifying the capture: …: section CLUSTERS checksum …"). The typed errors of
//! the libraries below stay in the chain: [`Error::downcast_ref`] finds them.

use std::fmt;

/// What kind of failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A parameter out of its range, or options that do not go together.
    Parameter,
    /// An input that cannot be used: missing, damaged, of another version, or not
    /// compatible with the other inputs.
    Input,
    /// An output that cannot be written (a missing or read-only folder, a full disk, a
    /// name that is also an input).
    Output,
    /// Something this build does not have (e.g. the `oidn` feature).
    Unavailable,
    /// More than this machine has (the memory a render needs).
    Resources,
    /// The user stopped the work before anything could be written.
    Interrupted,
}

/// An operation's failure.
pub struct Error {
    kind: ErrorKind,
    chain: anyhow::Error,
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn new(kind: ErrorKind, message: impl fmt::Display) -> Self {
        Self {
            kind,
            chain: anyhow::anyhow!("{message}"),
        }
    }

    pub fn parameter(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::Parameter, message)
    }

    pub fn input(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::Input, message)
    }

    pub fn output(message: impl fmt::Display) -> Self {
        Self::new(ErrorKind::Output, message)
    }

    /// A library error of the given kind.
    pub fn from_source<E>(kind: ErrorKind, source: E) -> Self
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        Self {
            kind,
            chain: anyhow::Error::new(source),
        }
    }

    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The same error with `context` in front ("opening the capture: …").
    pub fn context(self, context: impl fmt::Display + Send + Sync + 'static) -> Self {
        Self {
            kind: self.kind,
            chain: self.chain.context(context),
        }
    }

    /// The first error of type `E` in the chain.
    pub fn downcast_ref<E>(&self) -> Option<&E>
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        self.chain.chain().find_map(|e| e.downcast_ref::<E>())
    }
}

/// The whole chain, outermost first, joined by ": ".
impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:#}", self.chain)
    }
}

impl fmt::Debug for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?} error: {:#}", self.kind, self.chain)
    }
}

impl std::error::Error for Error {}

/// `.context(…)` on any result whose error converts into [`Error`].
pub trait Context<T> {
    fn context(self, context: impl fmt::Display + Send + Sync + 'static) -> Result<T>;
    fn with_context<C: fmt::Display + Send + Sync + 'static>(
        self,
        context: impl FnOnce() -> C,
    ) -> Result<T>;
}

impl<T, E: Into<Error>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl fmt::Display + Send + Sync + 'static) -> Result<T> {
        self.map_err(|e| e.into().context(context))
    }
    fn with_context<C: fmt::Display + Send + Sync + 'static>(
        self,
        context: impl FnOnce() -> C,
    ) -> Result<T> {
        self.map_err(|e| e.into().context(context()))
    }
}

macro_rules! kind_of {
    ($($ty:ty => $kind:expr),* $(,)?) => {$(
        impl From<$ty> for Error {
            fn from(e: $ty) -> Self {
                let kind: fn(&$ty) -> ErrorKind = $kind;
                Error::from_source(kind(&e), e)
            }
        }
    )*};
}

kind_of! {
    piaf_format::CaptureError => |_| ErrorKind::Input,
    piaf_archive::ArchiveError => |_| ErrorKind::Input,
    piaf_tracer::SceneError => |_| ErrorKind::Input,
    piaf_tracer::SettingsError => |_| ErrorKind::Parameter,
    piaf_tracer::ResumeError => |_| ErrorKind::Input,
    piaf_tracer::MergeError => |_| ErrorKind::Input,
    piaf_rejection::ParamsError => |_| ErrorKind::Parameter,
    piaf_rejection::RejectionError => |e| match e {
        piaf_rejection::RejectionError::Params(_) => ErrorKind::Parameter,
        _ => ErrorKind::Input,
    },
    piaf_filter::FilterError => |e| match e {
        piaf_filter::FilterError::Params(_) => ErrorKind::Parameter,
        piaf_filter::FilterError::Oidn(_) => ErrorKind::Unavailable,
        _ => ErrorKind::Input,
    },
    piaf_metrics::ImageError => |e| match e {
        piaf_metrics::ImageError::Write { .. } | piaf_metrics::ImageError::Encode { .. } => {
            ErrorKind::Output
        }
        _ => ErrorKind::Input,
    },
    piaf_eval::EvalError => |e| match e {
        piaf_eval::EvalError::Settings(_) => ErrorKind::Parameter,
        piaf_eval::EvalError::Io { .. } => ErrorKind::Output,
        _ => ErrorKind::Input,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_chain_reads_outermost_first_and_keeps_the_typed_cause() {
        let e: Error = piaf_tracer::SettingsError("spp = 0".into()).into();
        let e = e.context("rendering");
        assert_eq!(e.kind(), ErrorKind::Parameter);
        assert_eq!(e.to_string(), "rendering: invalid render setting: spp = 0");
        assert!(e.downcast_ref::<piaf_tracer::SettingsError>().is_some());
    }
}
