//! Reading and writing the images users look at: float EXR (linear RGB) and a tone-mapped
//! 8-bit PNG preview. Writes are atomic (a staged file beside the target, renamed when
//! complete), so an interrupted write never leaves a half-written image; `encode_*` give
//! the bytes for a caller that writes several files as one set.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use crate::display::srgb_encode;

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

/// Refuses what is not a regular file, and an EXR whose header declares more pixels
/// than piaf reads, before anything is allocated.
fn check_declared_size(path: &Path) -> Result<(), ImageError> {
    let read_error = |source| ImageError::Read {
        path: path.to_path_buf(),
        source,
    };
    // Opening a FIFO would block until some writer appears, and a device is no image.
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => {}
        Ok(_) => {
            return Err(read_error(exr::error::Error::Io(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a regular file (a folder, device or pipe)",
            ))));
        }
        Err(e) => return Err(read_error(exr::error::Error::Io(e))),
    }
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
    Ok(())
}

/// Reads the first RGB(A) layer of an EXR as linear RGB, row 0 at the top: (width,
/// height, pixels).
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>), ImageError> {
    use exr::prelude::*;
    let read_error = |source| ImageError::Read {
        path: path.to_path_buf(),
        source,
    };
    check_declared_size(path)?;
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

/// Named channels of one image as the bytes of a single-part float EXR (zip-compressed,
/// lossless), row 0 at the top: a channel called `group.R` belongs to layer `group`, the
/// naming tev, Nuke and Blender's compositor group by. Each channel holds width × height
/// values.
pub fn encode_exr_channels(
    path: &Path,
    width: u32,
    height: u32,
    channels: Vec<(String, Vec<f32>)>,
) -> Result<Vec<u8>, ImageError> {
    use exr::prelude::*;
    let encode_error = |message: String| ImageError::Encode {
        path: path.to_path_buf(),
        message,
    };
    let n = width as usize * height as usize;
    if let Some((name, _)) = channels.iter().find(|(_, v)| v.len() != n) {
        return Err(encode_error(format!(
            "channel {name} does not hold {n} values"
        )));
    }
    let list: exr::prelude::SmallVec<[AnyChannel<FlatSamples>; 4]> = channels
        .into_iter()
        .map(|(name, values)| AnyChannel::new(name.as_str(), FlatSamples::F32(values)))
        .collect();
    let mut layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(list),
    );
    layer.attributes.software_name = Some(Text::from("piaf"));
    let mut bytes = Cursor::new(Vec::new());
    Image::from_layer(layer)
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| encode_error(e.to_string()))?;
    Ok(bytes.into_inner())
}

/// A band of rows of an image, as a tiled filter writes it: rows `first_row ..
/// first_row + rows` of an image of `full` (width, height) pixels, with the linear RGB
/// of those rows and, when noise removal's energy is to be spread after stitching, the
/// rejected energy of each pixel, per layer of the capture (`rejected.0.R/G/B`,
/// `rejected.1.R/G/B`, …). In the EXR the band is the data window and the whole image
/// the display window, so a viewer shows it in place.
#[derive(Debug, Clone, PartialEq)]
pub struct ExrBand {
    pub full: (u32, u32),
    pub first_row: u32,
    pub rows: u32,
    pub rgb: Vec<[f32; 3]>,
    pub rejected: Option<Vec<Vec<[f32; 3]>>>,
    /// What the band is a band of (the capture and the filter's settings, in words),
    /// kept in the EXR's `piafBandOf` attribute: bands of different sources are not
    /// stitched together.
    pub source: String,
}

const BAND_SOURCE_ATTRIBUTE: &str = "piafBandOf";
const BAND_RGB: [&str; 3] = ["R", "G", "B"];

/// The channels of layer `layer`'s rejected energy.
fn band_rejected(layer: usize) -> [String; 3] {
    ["R", "G", "B"].map(|c| format!("rejected.{layer}.{c}"))
}

/// `band` as the bytes of a zip-compressed (lossless) float EXR; `path` only names it in
/// errors.
pub fn encode_exr_band(path: &Path, band: &ExrBand) -> Result<Vec<u8>, ImageError> {
    use exr::prelude::*;
    let encode_error = |message: String| ImageError::Encode {
        path: path.to_path_buf(),
        message,
    };
    let (w, h) = (band.full.0 as usize, band.rows as usize);
    if band.rgb.len() != w * h
        || band
            .rejected
            .as_ref()
            .is_some_and(|r| r.is_empty() || r.iter().any(|l| l.len() != w * h))
    {
        return Err(encode_error(format!(
            "a band of {h} rows of {w} pixels holds {} values",
            band.rgb.len()
        )));
    }
    let mut list: Vec<AnyChannel<FlatSamples>> = Vec::new();
    let mut add = |names: [&str; 3], rgb: &[[f32; 3]]| {
        for (ch, name) in names.iter().enumerate() {
            let values = rgb.iter().map(|p| p[ch]).collect();
            list.push(AnyChannel::new(*name, FlatSamples::F32(values)));
        }
    };
    add(BAND_RGB, &band.rgb);
    for (layer, rejected) in band.rejected.iter().flatten().enumerate() {
        let names = band_rejected(layer);
        add([0, 1, 2].map(|c| names[c].as_str()), rejected);
    }
    let mut layer = Layer::new(
        (w, h),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(list.into_iter().collect()),
    );
    layer.attributes.software_name = Some(Text::from("piaf"));
    layer.attributes.layer_position = Vec2(0, band.first_row as i32);
    let source = Text::new_or_none(&band.source)
        .ok_or_else(|| encode_error(format!("{:?} is not Latin-1 text", band.source)))?;
    layer.attributes.other.insert(
        Text::from(BAND_SOURCE_ATTRIBUTE),
        AttributeValue::Text(source),
    );
    let display = IntegerBounds::new(Vec2(0, 0), Vec2(band.full.0 as usize, band.full.1 as usize));
    let mut bytes = Cursor::new(Vec::new());
    Image::new(ImageAttributes::new(display), layer)
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| encode_error(e.to_string()))?;
    Ok(bytes.into_inner())
}

/// Reads a band written by [`encode_exr_band`] (any EXR whose first layer has float R, G
/// and B, and optionally `rejected.0.R/G/B`, `rejected.1.R/G/B`, …, inside its display
/// window).
pub fn read_exr_band(path: &Path) -> Result<ExrBand, ImageError> {
    use exr::prelude::*;
    let bad = |message: String| ImageError::Read {
        path: path.to_path_buf(),
        source: exr::error::Error::Invalid(message.into()),
    };
    check_declared_size(path)?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|source| ImageError::Read {
            path: path.to_path_buf(),
            source,
        })?;
    let display = image.attributes.display_window;
    let layer = &image.layer_data;
    let position = layer.attributes.layer_position;
    let (w, h) = (layer.size.width(), layer.size.height());
    if display.position != Vec2(0, 0)
        || position.x() != 0
        || w != display.size.width()
        || position.y() < 0
        || position.y() as usize + h > display.size.height()
    {
        return Err(bad(format!(
            "its data window ({w} × {h} at {position:?}) is not a band of whole rows of its display window ({} × {})",
            display.size.width(),
            display.size.height()
        )));
    }
    let channel = |name: &str| -> std::result::Result<Option<Vec<f32>>, ImageError> {
        match layer.channel_data.list.iter().find(|c| c.name.eq(name)) {
            None => Ok(None),
            Some(c) => match &c.sample_data {
                FlatSamples::F32(v) => Ok(Some(v.clone())),
                _ => Err(bad(format!("channel {name} is not 32-bit float"))),
            },
        }
    };
    let rgb_of = |names: [&str; 3]| -> std::result::Result<Option<Vec<[f32; 3]>>, ImageError> {
        let found: Vec<Option<Vec<f32>>> = names
            .iter()
            .map(|n| channel(n))
            .collect::<std::result::Result<_, _>>()?;
        match found.as_slice() {
            [Some(r), Some(g), Some(b)] => {
                Ok(Some((0..w * h).map(|i| [r[i], g[i], b[i]]).collect()))
            }
            [None, None, None] => Ok(None),
            _ => Err(bad(format!(
                "it has some of the channels {names:?} but not all"
            ))),
        }
    };
    let rgb = rgb_of(BAND_RGB)?.ok_or_else(|| bad("it has no R, G and B channels".into()))?;
    // Before bands kept the rejected energy per layer: refused, not read as a band
    // without energy (whose stitch would silently drop it).
    if channel("rejected.R")?.is_some() {
        return Err(bad(
            "it holds its rejected energy as one image (rejected.R/G/B), as bands were written before the energy was kept per layer: filter the band again"
                .into(),
        ));
    }
    Ok(ExrBand {
        full: (display.size.width() as u32, display.size.height() as u32),
        first_row: position.y() as u32,
        rows: h as u32,
        rgb,
        rejected: {
            let mut layers = Vec::new();
            loop {
                let names = band_rejected(layers.len());
                match rgb_of([0, 1, 2].map(|c| names[c].as_str()))? {
                    Some(layer) => layers.push(layer),
                    None => break,
                }
            }
            (!layers.is_empty()).then_some(layers)
        },
        source: match layer
            .attributes
            .other
            .get(&Text::from(BAND_SOURCE_ATTRIBUTE))
        {
            Some(AttributeValue::Text(t)) => t.to_string(),
            _ => String::new(),
        },
    })
}

/// A linear RGB image as a Portable Float Map (little-endian, rows from the bottom as the
/// format has them), the format Open Image Denoise's own tools read.
pub fn encode_pfm(width: u32, height: u32, rgb: &[[f32; 3]]) -> Vec<u8> {
    let mut out = format!("PF\n{width} {height}\n-1.0\n").into_bytes();
    for row in rgb.chunks_exact(width.max(1) as usize).rev() {
        for value in row.iter().flatten() {
            out.extend_from_slice(&value.to_le_bytes());
        }
    }
    debug_assert_eq!(rgb.len(), width as usize * height as usize);
    out
}

/// An 8-bit RGB image (row 0 at the top) as PNG bytes.
pub fn encode_png_rgb8(
    path: &Path,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
) -> Result<Vec<u8>, ImageError> {
    let encode_error = |message: String| ImageError::Encode {
        path: path.to_path_buf(),
        message,
    };
    let img = image::RgbImage::from_raw(width, height, rgb)
        .ok_or_else(|| encode_error("the buffer does not have the image's size".into()))?;
    let mut png = Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| encode_error(e.to_string()))?;
    Ok(png.into_inner())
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

    /// A FIFO named as the reference blocked `metrics` until something wrote to it.
    #[cfg(unix)]
    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = std::env::temp_dir().join(format!("piaf-exr-fifo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("reference.exr");
        let _ = std::fs::remove_file(&fifo);
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if !made.is_ok_and(|s| s.success()) {
            return; // no mkfifo here: nothing to test
        }
        let err = read_exr(&fifo).unwrap_err();
        assert!(err.to_string().contains("not a regular file"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_exr_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        let pixels: Vec<[f32; 3]> = (0..6).map(|i| [i as f32, 0.5, -1.0]).collect();
        write_exr(&path, 3, 2, &pixels).unwrap();
        assert_eq!(read_exr(&path).unwrap(), (3, 2, pixels));
    }

    /// A band reads back with its place in the image, its rejected energy (three
    /// layers) and its source; an image of the whole frame is a band of every row; a band written
    /// outside its frame is refused.
    #[test]
    fn a_band_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("band.exr");
        let band = ExrBand {
            full: (3, 10),
            first_row: 4,
            rows: 2,
            rgb: (0..6).map(|i| [i as f32, 0.5, -1.0]).collect(),
            rejected: Some(
                (0..3)
                    .map(|l| (0..6).map(|i| [l as f32, i as f32 * 1e-3, 2.0]).collect())
                    .collect(),
            ),
            source: "capture 0123; poisson sigma=11".into(),
        };
        std::fs::write(&path, encode_exr_band(&path, &band).unwrap()).unwrap();
        assert_eq!(read_exr_band(&path).unwrap(), band);
        let kept_dropped = ExrBand {
            rejected: None,
            ..band.clone()
        };
        std::fs::write(&path, encode_exr_band(&path, &kept_dropped).unwrap()).unwrap();
        assert_eq!(read_exr_band(&path).unwrap(), kept_dropped);
        // A band of the one-image layout is refused, not read as one without energy.
        {
            use exr::prelude::*;
            let channels = ["R", "G", "B", "rejected.R", "rejected.G", "rejected.B"]
                .map(|name| AnyChannel::new(name, FlatSamples::F32(vec![0.5; 6])));
            let layer = Layer::new(
                (3, 2),
                LayerAttributes::default(),
                Encoding::SMALL_LOSSLESS,
                AnyChannels::sort(channels.into_iter().collect()),
            );
            Image::from_layer(layer).write().to_file(&path).unwrap();
        }
        let e = read_exr_band(&path).unwrap_err();
        assert!(e.to_string().contains("filter the band again"), "{e}");
        write_exr(&path, 3, 2, &band.rgb).unwrap();
        let whole = read_exr_band(&path).unwrap();
        assert_eq!((whole.full, whole.first_row, whole.rows), ((3, 2), 0, 2));
        let outside = ExrBand {
            first_row: 9,
            ..band.clone()
        };
        std::fs::write(&path, encode_exr_band(&path, &outside).unwrap()).unwrap();
        let e = read_exr_band(&path).unwrap_err();
        assert!(e.to_string().contains("not a band of whole rows"), "{e}");
        let not_latin1 = ExrBand {
            source: "σ".into(),
            ..band
        };
        assert!(encode_exr_band(&path, &not_latin1).is_err());
    }

    #[test]
    fn named_channels_read_back_and_a_pfm_has_its_header_and_rows_from_the_bottom() {
        use exr::prelude::*;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.exr");
        let channels = vec![
            ("R".to_string(), vec![1.0, 2.0]),
            ("normal.X".to_string(), vec![0.5, -0.5]),
        ];
        std::fs::write(&path, encode_exr_channels(&path, 2, 1, channels).unwrap()).unwrap();
        let image = read_all_flat_layers_from_file(&path).unwrap();
        let names: Vec<String> = image.layer_data[0]
            .channel_data
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        assert_eq!(names, ["R", "normal.X"]);
        let pfm = encode_pfm(1, 2, &[[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]);
        assert!(pfm.starts_with(b"PF\n1 2\n-1.0\n"));
        let body = &pfm[pfm.len() - 24..];
        assert_eq!(&body[..4], &2.0f32.to_le_bytes(), "the bottom row first");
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
