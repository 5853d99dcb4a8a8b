//! EXR images in and out for callers that hold pixels rather than files (the Python
//! module): reading checks the header's size before any pixel is read (piaf-metrics),
//! writing goes through an [`OutputSet`] like every other output, so it is checked
//! before the work and appears whole or not at all.

use std::path::Path;

use crate::error::{Context, Error, Result};
use crate::outputs::{FileKind, OutputSet};

/// The first RGB(A) layer of the EXR at `path` as linear RGB, row 0 at the top:
/// (width, height, pixels).
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>)> {
    piaf_metrics::read_exr(path).with_context(|| format!("reading {}", path.display()))
}

/// Writes `width` × `height` linear RGB pixels, row 0 at the top, as the float EXR
/// `path` (replaced atomically).
pub fn write_exr(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    if width == 0 || height == 0 || pixels.len() as u64 != width as u64 * height as u64 {
        return Err(Error::parameter(format!(
            "an image of {width} × {height} pixels cannot hold {} pixels",
            pixels.len()
        )));
    }
    let mut outputs = OutputSet::new(&[]);
    outputs.plan("path", path, FileKind::Exr)?;
    outputs.stage_bytes(
        path,
        &piaf_metrics::encode_exr(path, width, height, pixels)?,
    )?;
    outputs.commit()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ErrorKind;

    #[test]
    fn an_image_written_reads_back_and_a_wrong_size_is_a_parameter_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        let pixels: Vec<[f32; 3]> = (0..6).map(|i| [i as f32, 0.5, -1.0]).collect();
        write_exr(&path, 3, 2, &pixels).unwrap();
        assert_eq!(read_exr(&path).unwrap(), (3, 2, pixels.clone()));
        let e = write_exr(&path, 4, 2, &pixels).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Parameter);
        let e = write_exr(&dir.path().join("a.png"), 3, 2, &pixels).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Parameter, "{e}");
    }
}
