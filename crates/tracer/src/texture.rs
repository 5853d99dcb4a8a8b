//! Image textures for `map_Kd`: 8-bit sRGB PNGs decoded with the exact sRGB curve,
//! sampled bilinearly in linear space, texel centres at (k + 0.5)/size, wrap = repeat,
//! no MIP-maps, OBJ convention v = 0 at the bottom row.

use glam::{Vec2, Vec3};

#[derive(Debug, Clone)]
pub struct Texture {
    width: usize,
    height: usize,
    /// Linear RGB, row 0 at the top (as stored in the PNG).
    texels: Vec<Vec3>,
}

/// The exact sRGB decoding curve (IEC 61966-2-1).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The most texels a texture may have: 2^24 (4096 × 4096), 192 MB as linear RGB f32.
/// A PNG of one colour compresses about a thousandfold (a 20000² one is 389 KB), so the
/// size is read from its header and checked before anything is decoded.
pub const MAX_TEXTURE_TEXELS: u64 = 1 << 24;

impl Texture {
    /// Decodes a PNG file's bytes; refuses one of more than [`MAX_TEXTURE_TEXELS`] from
    /// its header alone.
    pub fn from_png(bytes: &[u8]) -> Result<Texture, String> {
        let (width, height) =
            image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png)
                .into_dimensions()
                .map_err(|e| format!("not a readable PNG: {e}"))?;
        if width as u64 * height as u64 > MAX_TEXTURE_TEXELS {
            return Err(format!(
                "a {width} × {height} texture ({} bytes of PNG) has more than the {MAX_TEXTURE_TEXELS} texels (4096 × 4096) piaf accepts: it would take {} MB in memory; downsample it",
                bytes.len(),
                width as u64 * height as u64 * std::mem::size_of::<Vec3>() as u64 / 1_000_000
            ));
        }
        let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
            .map_err(|e| format!("not a readable PNG: {e}"))?
            .to_rgb8();
        let (width, height) = (img.width() as usize, img.height() as usize);
        if width == 0 || height == 0 {
            return Err("the image is empty".into());
        }
        let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
        let texels = img
            .pixels()
            .map(|p| Vec3::new(lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]))
            .collect();
        Ok(Texture {
            width,
            height,
            texels,
        })
    }

    /// The texture with every texel multiplied by `factor` (glTF's base colour is
    /// factor × texture); unchanged for a white factor.
    pub fn tinted(mut self, factor: Vec3) -> Texture {
        if factor != Vec3::ONE {
            self.texels.iter_mut().for_each(|t| *t *= factor);
        }
        self
    }

    /// Bytes of memory the texels take.
    pub fn memory_bytes(&self) -> u64 {
        (self.texels.len() * std::mem::size_of::<Vec3>()) as u64
    }

    /// A texture from linear texels, row 0 at the top (for tests).
    pub fn from_linear(width: usize, height: usize, texels: Vec<Vec3>) -> Texture {
        assert_eq!(texels.len(), width * height, "texel count matches the size");
        Texture {
            width,
            height,
            texels,
        }
    }

    /// Texel column or row `i` and the one after it, wrapped into 0..n (repeat). One
    /// integer division for both: four texels' eight divisions were a tenth of a
    /// textured render.
    fn wrapped_pair(i: i64, n: usize) -> (usize, usize) {
        let a = i.rem_euclid(n as i64) as usize;
        (a, if a + 1 == n { 0 } else { a + 1 })
    }

    /// Bilinear lookup at texture coordinates `uv` (repeat wrap).
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        if !uv.is_finite() {
            return Vec3::ZERO;
        }
        // An OBJ may hold `vt 1e30 0`: scaled, it overflows to infinity or saturates the
        // texel index, whose neighbour then overflows. From 2^24 on an f32 is a whole
        // number, so wrapping it to [0, 1) first is what repeat wrapping gives anyway.
        let uv = if uv.abs().max_element() >= 16_777_216.0 {
            uv - uv.floor()
        } else {
            uv
        };
        // Texel k covers [k, k+1)/size with its centre at (k + 0.5)/size.
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, x1) = Self::wrapped_pair(x0 as i64, self.width);
        let (y0, y1) = Self::wrapped_pair(y0 as i64, self.height);
        // Rows are stored from the top, y counts from the bottom.
        let row = |y: usize| &self.texels[(self.height - 1 - y) * self.width..][..self.width];
        let (bottom, top) = (row(y0), row(y1));
        let a = bottom[x0].lerp(bottom[x1], fx);
        let b = top[x0].lerp(top[x1], fx);
        a.lerp(b, fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_matches_known_values() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_to_linear(0.5) - 0.214_041).abs() < 1e-5);
    }

    #[test]
    fn bilinear_hits_texel_centres_and_repeats() {
        // 2×1: left texel black, right white.
        let t = Texture::from_linear(2, 1, vec![Vec3::ZERO, Vec3::ONE]);
        assert_eq!(t.sample(Vec2::new(0.25, 0.5)), Vec3::ZERO);
        assert_eq!(t.sample(Vec2::new(0.75, 0.5)), Vec3::ONE);
        assert!((t.sample(Vec2::new(0.5, 0.5)).x - 0.5).abs() < 1e-6);
        // Wraps: u = 1.0 is halfway between the right texel and the left one again.
        assert!((t.sample(Vec2::new(1.0, 0.5)).x - 0.5).abs() < 1e-6);
        assert_eq!(t.sample(Vec2::new(1.25, 7.5)), Vec3::ZERO);
    }

    /// A PNG of `width` × `height` with nothing after its header chunk: enough for the
    /// size check, which must come before any decoding.
    fn png_header(width: u32, height: u32) -> Vec<u8> {
        fn crc32(bytes: &[u8]) -> u32 {
            let mut crc = !0u32;
            for &b in bytes {
                crc ^= b as u32;
                for _ in 0..8 {
                    crc = if crc & 1 == 1 {
                        (crc >> 1) ^ 0xedb8_8320
                    } else {
                        crc >> 1
                    };
                }
            }
            !crc
        }
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut put = |tag: &[u8], data: &[u8]| {
            let chunk = [tag, data].concat();
            png.extend_from_slice(&(data.len() as u32).to_be_bytes());
            png.extend_from_slice(&chunk);
            png.extend_from_slice(&crc32(&chunk).to_be_bytes());
        };
        // 8-bit greyscale; an empty IDAT, where the reader stops looking for the size.
        put(
            b"IHDR",
            &[
                &width.to_be_bytes()[..],
                &height.to_be_bytes(),
                &[8, 0, 0, 0, 0],
            ]
            .concat(),
        );
        put(b"IDAT", &[]);
        put(b"IEND", &[]);
        png
    }

    /// Issue 14: a filled 20000² greyscale PNG (389 KB) took 5.9 GB and 46 s to load.
    #[test]
    fn a_texture_too_large_is_refused_from_its_header() {
        let err = Texture::from_png(&png_header(20000, 20000)).unwrap_err();
        assert!(err.contains("20000 × 20000"), "{err}");
        assert!(err.contains("downsample"), "{err}");
        // At the limit the header passes; this one then fails for its missing data.
        let err = Texture::from_png(&png_header(4096, 4096)).unwrap_err();
        assert!(!err.contains("downsample"), "{err}");
    }

    /// A texture coordinate of 1e30 overflowed the neighbour's texel index.
    #[test]
    fn huge_texture_coordinates_give_a_texel_not_an_overflow() {
        let t = Texture::from_linear(2, 1, vec![Vec3::ZERO, Vec3::ONE]);
        for uv in [
            Vec2::new(1e30, 0.5),
            Vec2::new(-1e30, 1e30),
            Vec2::splat(f32::MAX),
        ] {
            let c = t.sample(uv);
            assert!(c.is_finite() && c.max_element() <= 1.0, "{uv}: {c}");
        }
    }

    #[test]
    fn v_zero_is_the_bottom_row() {
        // 1×2: top row red, bottom row blue.
        let t = Texture::from_linear(1, 2, vec![Vec3::X, Vec3::Z]);
        assert_eq!(t.sample(Vec2::new(0.5, 0.25)), Vec3::Z);
        assert_eq!(t.sample(Vec2::new(0.5, 0.75)), Vec3::X);
    }
}
