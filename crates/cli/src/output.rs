//! Writing the images users look at: float EXR (linear RGB) and a tone-mapped 8-bit PNG
//! preview, each atomically (a temporary file in the target directory, renamed when
//! complete), so an interrupted write never leaves a half-written image.

use std::io::{Cursor, Write};
use std::path::Path;

use anyhow::{Context, Result};

/// Writes `bytes` to `path` through a temporary file and a rename.
/// Writes `text` to standard output. A closed pipe (`piaf inspect … | head`) ends the
/// output quietly instead of panicking, as a Unix tool does.
pub fn print_stdout(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".piaf-")
        .suffix(".partial")
        .permissions(finished_file_permissions())
        .tempfile_in(dir)
        .with_context(|| format!("creating a temporary file in {}", dir.display()))?;
    tmp.write_all(bytes)
        .with_context(|| format!("writing {}", path.display()))?;
    tmp.as_file()
        .sync_all()
        .with_context(|| format!("writing {}", path.display()))?;
    tmp.persist(path)
        .with_context(|| format!("renaming the temporary file to {}", path.display()))?;
    Ok(())
}

/// A linear RGB image as an uncompressed float EXR (row 0 at the top).
pub fn write_exr(path: &Path, width: u32, height: u32, rgb: &[[f32; 3]]) -> Result<()> {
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
        .with_context(|| format!("encoding {}", path.display()))?;
    write_atomically(path, &bytes.into_inner())
}

fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.003_130_8 {
        12.92 * linear
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// A preview PNG: linear radiance × `exposure`, clamped to [0, 1], sRGB-encoded.
pub fn write_png_preview(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[[f32; 3]],
    exposure: f32,
) -> Result<()> {
    let bytes: Vec<u8> = rgb
        .iter()
        .flat_map(|p| {
            p.map(|c| {
                let v = if c.is_finite() {
                    (c * exposure).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (srgb_encode(v) * 255.0 + 0.5) as u8
            })
        })
        .collect();
    let img = image::RgbImage::from_raw(width, height, bytes)
        .context("preview buffer has the image's size")?;
    let mut png = Cursor::new(Vec::new());
    img.write_to(&mut png, image::ImageFormat::Png)
        .with_context(|| format!("encoding {}", path.display()))?;
    write_atomically(path, &png.into_inner())
}

/// Reads the first RGB(A) layer of an EXR as linear RGB, row 0 at the top.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>)> {
    use exr::prelude::*;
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
    .with_context(|| format!("reading the EXR image {}", path.display()))?;
    let size = image.layer_data.size;
    let (_, pixels) = image.layer_data.channel_data.pixels;
    Ok((size.width() as u32, size.height() as u32, pixels))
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
