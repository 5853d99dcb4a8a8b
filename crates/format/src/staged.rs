//! Files written in two steps: *staged* (the bytes in a temporary file beside the
//! target, synced to disk) and then *committed* (renamed over the target). A command with
//! several outputs stages every one before it commits any, so that a failure (a full
//! disk, an unwritable folder) leaves all of them as they were, and two commands writing
//! the same names never leave one's capture beside the other's image for long.
//!
//! A target that is a symbolic link is written through to the file it points at: the
//! link stays a link.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// A finished file waiting under a temporary name beside its target.
#[derive(Debug)]
pub struct StagedFile {
    tmp: tempfile::NamedTempFile,
    target: PathBuf,
}

impl StagedFile {
    /// An empty temporary file in the directory of `target` (or of the file it links to).
    pub fn new(target: &Path) -> io::Result<Self> {
        let target = if target.is_symlink() {
            std::fs::canonicalize(target)?
        } else {
            target.to_path_buf()
        };
        let tmp = tempfile::Builder::new()
            .prefix(".piaf-")
            .suffix(".partial")
            .permissions(finished_file_permissions())
            .tempfile_in(directory_of(&target))?;
        Ok(Self { tmp, target })
    }

    /// A staged file holding `bytes`, synced.
    pub fn with_bytes(target: &Path, bytes: &[u8]) -> io::Result<Self> {
        let mut staged = Self::new(target)?;
        staged.file().write_all(bytes)?;
        staged.sync()?;
        Ok(staged)
    }

    /// The temporary file, to write into.
    pub fn file(&mut self) -> &mut std::fs::File {
        self.tmp.as_file_mut()
    }

    /// The temporary file's path (to read it back before committing).
    pub fn temporary_path(&self) -> &Path {
        self.tmp.path()
    }

    /// Where the file goes on commit.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes the file's bytes to disk.
    pub fn sync(&mut self) -> io::Result<()> {
        self.tmp.as_file_mut().flush()?;
        self.tmp.as_file().sync_all()
    }

    /// Renames the file over its target. Dropped uncommitted, it is deleted.
    pub fn commit(self) -> io::Result<()> {
        let dir = directory_of(&self.target).to_path_buf();
        self.tmp.persist(&self.target).map_err(|e| e.error)?;
        // Make the rename itself durable; not every file system lets a directory be synced.
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

/// Writes `bytes` to `path` through a staged file: an interrupted or failed write leaves
/// any earlier file of that name untouched.
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> io::Result<()> {
    StagedFile::with_bytes(path, bytes)?.commit()
}

fn directory_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Temporary files are private (0600) by default; the finished file should read like any
/// other output (0644). Elsewhere only a read-only bit exists: keep it off.
fn finished_file_permissions() -> std::fs::Permissions {
    #[cfg(unix)]
    let permissions = {
        use std::os::unix::fs::PermissionsExt;
        std::fs::Permissions::from_mode(0o644)
    };
    #[cfg(not(unix))]
    let permissions = {
        let mut p = std::fs::metadata(std::env::temp_dir())
            .map(|m| m.permissions())
            .expect("the temporary directory exists");
        p.set_readonly(false);
        p
    };
    permissions
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_changes_before_commit_and_a_dropped_stage_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.txt");
        std::fs::write(&target, b"old").unwrap();
        let staged = StagedFile::with_bytes(&target, b"new").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"old");
        staged.commit().unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        drop(StagedFile::with_bytes(&target, b"lost").unwrap());
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no partial left"
        );
    }

    #[cfg(unix)]
    #[test]
    fn a_symbolic_link_stays_a_link() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.txt");
        let link = dir.path().join("link.txt");
        std::fs::write(&real, b"old").unwrap();
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_file_atomically(&link, b"new").unwrap();
        assert!(link.is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"new");
    }
}
