//! Reading and writing the images users look at: float EXR (linear RGB) and a tone-mapped
//! 8-bit PNG preview. Writes are atomic (a staged file beside the target, renamed when
//! complete), so an interrupted write never leaves a half-written image; `encode_*` give
//! the bytes for a caller that writes several files as one set.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use crate::srgb_encode;

/// The most pixels an EXR may declare before piaf reads it: 8192², 0.8 GB as linear RGB.
/// The size in the header is checked first, so a small file that claims a huge image is
/// refused before anything is allocated.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 26;

/// What went wrong with an image file.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("reading the EXR image {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: exr::error::Error,
    },
    #[error(
        "{} declares a {width} × {height} image, more than the {MAX_IMAGE_PIXELS} pixels piaf reads",
        path.display()
    )]
    TooLarge {
        path: PathBuf,
        width: usize,
        height: usize,
    },
    #[error("encoding {}: {message}", path.display())]
    Encode { path: PathBuf, message: String },
    #[error("writing {}: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Reads the first RGB(A) layer of an EXR as linear RGB, row 0 at the top: (width,
/// height, pixels).
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), ImageError> {
    use exr::prelude::*;
    let read_error = |source| ImageError::Read {
        path: path.to_path_buf(),
        source,
    };
    // The header alone first: its declared size decides what reading would allocate.
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(read_error)?;
    for header in meta.headers.iter() {
        let size = header.layer_size;
        if size.width() as u64 * size.height() as u64 > MAX_IMAGE_PIXELS {
            return Err(ImageError::TooLarge {
                path: path.to_path_buf(),
                width: size.width(),
                height: size.height(),
            });
        }
    }
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| {
            (
                resolution.width(),
                vec![[0.0f32; 3]; resolution.width() * resolution.height()],
            )
        },
        |(w, pixels), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            pixels[pos.y() * *w + pos.x()] = [r, g, b]
        },
    )
    .map_err(read_error)?;
    let size = image.layer_data.size;
    let (_, pixels) = image.layer_data.channel_data.pixels;
    Ok((size.width() as u32, size.height() as u32, pixels))
}

/// A linear RGB image as the bytes of an uncompressed float EXR (row 0 at the top);
/// `path` only names it in errors.
pub fn encode_exr(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[[f32; 3]],
) -> Result<Vec<u8>, ImageError> {
    use exr::prelude::*;
    let w = width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let p = rgb[y * w + x];
        (p[0], p[1], p[2])
    });
    let mut layer = Layer::new(
        (w, height as usize),
        LayerAttributes::default(),
        Encoding::UNCOMPRESSED,
        channels,
    );
    layer.attributes.software_name = Some(Text::from("piaf"));
    let mut bytes = Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| ImageError::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    Ok(bytes.into_inner())
}

/// A preview PNG's bytes: linear radiance × `exposure`, clamped to [0, 1], sRGB-encoded.
pub fn encode_png_preview(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[[f32; 3]],
    exposure: f32,
) -> Result<Vec<u8>, ImageError> {
    let bytes: Vec<u8> = rgb
        .iter()
        .flat_map(|p| {
            p.map(|c| {
                let v = if c.is_finite() { c * exposure } else { 0.0 };
                (srgb_encode(v) * 255.0 + 0.5) as u8
            })
        })
        .collect();
    let encode_error = |message: String| ImageError::Encode {
        path: path.to_path_buf(),
        message,
    };
    let img = image::RgbImage::from_raw(width, height, bytes)
        .ok_or_else(|| encode_error("the preview buffer does not have the image's size".into()))?;
    let mut png = Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| encode_error(e.to_string()))?;
    Ok(png.into_inner())
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
    piaf_format::write_file_atomically(path, bytes).map_err(|source| ImageError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// [`encode_exr`], written atomically.
pub fn write_exr(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<(), ImageError> {
    write(path, &encode_exr(path, width, height, rgb)?)
}

/// [`encode_png_preview`], written atomically.
pub fn write_png_preview(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[[f32; 3]],
    exposure: f32,
) -> Result<(), ImageError> {
    write(
        path,
        &encode_png_preview(path, width, height, rgb, exposure)?,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exr_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        let pixels: Vec<[f32; 3]> = (0..6).map(|i| [i as f32, 0.5, -1.0]).collect();
        write_exr(&path, 3, 2, &pixels).unwrap();
        assert_eq!(read_exr(&path).unwrap(), (3, 2, pixels));
    }

    /// A small file whose header claims 65536² is refused from its header, before the
    /// 48 GB its pixels would take are allocated.
    #[test]
    fn a_huge_declared_size_is_refused_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        write_exr(&path, 2, 2, &[[0.0; 3]; 4]).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // The dataWindow attribute: its box2i value is xMin, yMin, xMax, yMax (i32 LE).
        let name = b"dataWindow\0box2i\0";
        let at = bytes
            .windows(name.len())
            .position(|w| w == name)
            .expect("an EXR has a data window")
            + name.len()
            + 4;
        bytes[at + 8..at + 12].copy_from_slice(&65535i32.to_le_bytes());
        bytes[at + 12..at + 16].copy_from_slice(&65535i32.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        match read_exr(&path) {
            Err(ImageError::TooLarge { width, height, .. }) => {
                assert_eq!((width, height), (65536, 65536))
            }
            other => panic!("{other:?}"),
        }
    }
}
