//! Reading a scene's input files: only regular files, each failure a `SceneError` that
//! names the file, and the content hash (SHA-256) over every file read.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// A scene file could not be loaded.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct SceneError {
    pub path: PathBuf,
    pub problem: String,
}

pub(super) fn scene_error(path: &Path, problem: impl Into<String>) -> SceneError {
    SceneError {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// The content hash of a scene: every input file's name and bytes, in load order.
pub(super) struct Hasher(Sha256);

impl Hasher {
    pub(super) fn new() -> Self {
        Hasher(Sha256::new())
    }

    pub(super) fn add(&mut self, name: &str, bytes: &[u8]) {
        self.0.update((name.len() as u64).to_le_bytes());
        self.0.update(name.as_bytes());
        self.0.update((bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
    }

    pub(super) fn finish(self) -> String {
        let digest = self.0.finalize();
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

/// Reads a scene input, which must be a regular file (or a link to one): a scene may
/// name any path, and `/dev/zero` or a FIFO would be read without end.
pub(super) fn read(path: &Path) -> Result<Vec<u8>, SceneError> {
    let meta =
        std::fs::metadata(path).map_err(|e| scene_error(path, format!("cannot read: {e}")))?;
    if !meta.is_file() {
        return Err(scene_error(
            path,
            "cannot read: not a regular file (a folder, device or pipe)",
        ));
    }
    std::fs::read(path).map_err(|e| scene_error(path, format!("cannot read: {e}")))
}

pub(super) fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}
