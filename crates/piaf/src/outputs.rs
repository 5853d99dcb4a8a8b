//! A command's outputs as one set. Every path is checked before the work starts (its
//! folder exists and takes a new file; it is neither an input nor another output; a
//! capture is not named like an image, nor an image like a capture), every file is
//! staged beside its target when the work is done, and only when all are staged are they
//! renamed into place. So a failure loses no input and no earlier output, and leaves no
//! capture beside an image of another render.

use std::path::{Path, PathBuf};

use piaf_format::StagedFile;

use crate::error::{Error, Result};

/// What a file is, for the check of its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A capture: any name but an image's.
    Capture,
    /// An archive of a capture (`formats/archive.md`): any name but an image's.
    Archive,
    /// A float image: `.exr`.
    Exr,
    /// A preview: `.png`.
    Png,
    /// A Portable Float Map: `.pfm`.
    Pfm,
    /// A table or page (`.md`, `.csv`, `.json`).
    Text,
}

/// Extensions a user reads as an image, never as a capture.
const IMAGE_EXTENSIONS: [&str; 8] = ["exr", "png", "pfm", "hdr", "jpg", "jpeg", "tif", "tiff"];

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
}

/// The path a file would have once written: symbolic links resolved, the folder made
/// absolute, so that two spellings of one file compare equal.
fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = std::fs::canonicalize(path) {
        return p;
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match (std::fs::canonicalize(dir), path.file_name()) {
        (Ok(dir), Some(name)) => dir.join(name),
        _ => path.to_path_buf(),
    }
}

/// The outputs of one command.
#[derive(Debug)]
pub struct OutputSet {
    inputs: Vec<PathBuf>,
    planned: Vec<(PathBuf, PathBuf, FileKind)>,
    staged: Vec<StagedFile>,
}

impl OutputSet {
    /// A set for a command that reads `inputs`.
    pub fn new(inputs: &[&Path]) -> Self {
        Self {
            inputs: inputs.iter().map(|p| resolved(p)).collect(),
            planned: Vec::new(),
            staged: Vec::new(),
        }
    }

    /// Adds `path` as an output of kind `kind`, after checking it; `flag` names the option
    /// in errors (`--out`).
    pub fn plan(&mut self, flag: &str, path: &Path, kind: FileKind) -> Result<()> {
        let ext = extension(path);
        let ext = ext.as_deref();
        let wrong = match kind {
            FileKind::Capture | FileKind::Archive => {
                ext.is_some_and(|e| IMAGE_EXTENSIONS.contains(&e))
            }
            FileKind::Exr => ext != Some("exr"),
            FileKind::Png => ext != Some("png"),
            FileKind::Pfm => ext != Some("pfm"),
            FileKind::Text => false,
        };
        if wrong {
            return Err(Error::parameter(match kind {
                FileKind::Capture => format!(
                    "{flag} {} names an image; a capture needs another name (e.g. scene.capture)",
                    path.display()
                ),
                FileKind::Archive => format!(
                    "{flag} {} names an image; an archive needs another name (e.g. scene.piafz)",
                    path.display()
                ),
                FileKind::Exr => format!("{flag} {} must name an .exr file", path.display()),
                FileKind::Pfm => format!("{flag} {} must name a .pfm file", path.display()),
                _ => format!("{flag} {} must name a .png file", path.display()),
            }));
        }
        let target = resolved(path);
        if self.inputs.contains(&target) {
            return Err(Error::parameter(format!(
                "{flag} {} is also an input of this command: writing it would replace that input",
                path.display()
            )));
        }
        if let Some((other, _, _)) = self.planned.iter().find(|(_, t, _)| *t == target) {
            return Err(Error::parameter(format!(
                "{flag} {} is the same file as another output of this command ({})",
                path.display(),
                other.display()
            )));
        }
        check_writable(path, kind)?;
        self.planned.push((path.to_path_buf(), target, kind));
        Ok(())
    }

    /// Like [`OutputSet::plan`] for an output that replaces its input on purpose
    /// (`reject --in-place`, `render --resume`): only the folder is checked.
    pub fn plan_replacing(&mut self, path: &Path) -> Result<()> {
        // What replaces an input is a capture: over an archive it would silently turn
        // the small file into a large one of another kind.
        if crate::open::starts_as_archive(path) {
            return Err(Error::parameter(format!(
                "{} is an archive, which is never replaced in place: write the result with --out",
                path.display()
            )));
        }
        check_writable(path, FileKind::Capture)?;
        let target = resolved(path);
        self.inputs.retain(|i| *i != target);
        self.planned
            .push((path.to_path_buf(), target, FileKind::Capture));
        Ok(())
    }

    /// Stages `bytes` for `path` (a planned output).
    pub fn stage_bytes(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        let staged = StagedFile::with_bytes(path, bytes)
            .map_err(|e| Error::output(format!("writing {}: {e}", path.display())))?;
        self.staged.push(staged);
        Ok(())
    }

    /// Adds a file staged elsewhere (a capture, staged by the format crate).
    pub fn stage_file(&mut self, staged: StagedFile) {
        self.staged.push(staged);
    }

    /// Renames every staged file into place. Each folder written into is locked (an
    /// advisory lock, which other piaf commands take too) for the renames, so two
    /// commands writing the same names at once leave one's whole set, never a capture
    /// beside an image of the other.
    pub fn commit(self) -> Result<()> {
        let mut folders: Vec<PathBuf> = self
            .staged
            .iter()
            .map(|s| resolved(folder_of(s.target())))
            .collect();
        folders.sort();
        folders.dedup();
        // In a fixed order, so that two commands never wait for each other's second lock.
        let _locks: Vec<std::fs::File> = folders
            .iter()
            .filter_map(|dir| {
                let f = std::fs::File::open(dir).ok()?;
                f.lock().ok()?;
                Some(f)
            })
            .collect();
        for staged in self.staged {
            let target = staged.target().to_path_buf();
            staged.commit().map_err(|e| {
                Error::output(format!(
                    "renaming the finished file to {}: {e}",
                    target.display()
                ))
            })?;
        }
        Ok(())
    }
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The folder of `path` exists and a new file can be made in it; checked before the
/// work, so that a render is not lost to an output that cannot be written.
fn check_writable(path: &Path, kind: FileKind) -> Result<()> {
    let what = match kind {
        FileKind::Capture => "the capture",
        FileKind::Archive => "the archive",
        FileKind::Exr => "the image",
        FileKind::Png => "the preview",
        FileKind::Pfm => "the image",
        FileKind::Text => "the file",
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if path.is_dir() {
        return Err(Error::output(format!(
            "writing {what} {} would fail: it is a folder",
            path.display()
        )));
    }
    if !dir.is_dir() {
        return Err(Error::output(format!(
            "writing {what} {} would fail: the folder {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    // A probe file made and removed here (not through tempfile, whose errors carry the
    // probe's name): the only portable test that the folder takes a new file.
    let probe = dir.join(format!(".piaf-probe-{}.partial", std::process::id()));
    let made = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&probe)
        .map(|_| {
            let _ = std::fs::remove_file(&probe);
        });
    made.map_err(|cause| {
        Error::output(format!(
            "writing {what} {} would fail: the folder {} does not take a new file: {cause}",
            path.display(),
            dir.display()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_may_not_be_an_input_another_output_or_misnamed() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("a.capture");
        std::fs::write(&input, b"x").unwrap();
        let mut set = OutputSet::new(&[&input]);
        let err = set.plan("--png", &input, FileKind::Png).unwrap_err();
        assert!(err.to_string().contains("must name a .png"), "{err}");
        let err = set.plan("--out", &input, FileKind::Capture).unwrap_err();
        assert!(err.to_string().contains("also an input"), "{err}");
        let exr = dir.path().join("f.exr");
        set.plan("--out", &exr, FileKind::Exr).unwrap();
        let again = dir.path().join(".").join("f.exr");
        let err = set.plan("--png", &again, FileKind::Exr).unwrap_err();
        assert!(err.to_string().contains("another output"), "{err}");
        let err = set
            .plan("--out", &dir.path().join("r.exr"), FileKind::Capture)
            .unwrap_err();
        assert!(err.to_string().contains("names an image"), "{err}");
        let missing = dir.path().join("no-such-folder").join("f.exr");
        let err = set.plan("--out", &missing, FileKind::Exr).unwrap_err();
        assert!(err.to_string().contains("does not exist"), "{err}");
        assert_eq!(std::fs::read(&input).unwrap(), b"x");
    }

    #[test]
    fn nothing_is_in_place_before_the_commit() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.md"), dir.path().join("b.md"));
        let mut set = OutputSet::new(&[]);
        set.plan("a", &a, FileKind::Text).unwrap();
        set.plan("b", &b, FileKind::Text).unwrap();
        set.stage_bytes(&a, b"1").unwrap();
        set.stage_bytes(&b, b"2").unwrap();
        assert!(!a.exists() && !b.exists());
        set.commit().unwrap();
        assert_eq!(std::fs::read(&b).unwrap(), b"2");
    }
}
