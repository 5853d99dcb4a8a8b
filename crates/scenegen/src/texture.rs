//! Procedural textures and their PNG encoding.
//!
//! The brick texture is the spheres scene's high-frequency detail: thin dark mortar
//! lines a filter must not blur away. The checker is the black-texture stability scene's:
//! squares where the texture is exactly zero. Texel values are sRGB-encoded 8-bit, as the tracer
//! decodes `map_Kd` images.

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder, RgbImage};

use crate::math::hash_unit;

/// Dark grey mortar (sRGB; about 0.02 linear albedo), so the lines stay visible under
/// soft lighting.
pub const MORTAR: [u8; 3] = [44, 41, 38];

/// A running-bond brick layout in texels. Rows are counted from the top of the image.
#[derive(Clone, Copy, Debug)]
pub struct Bricks {
    pub width: u32,
    pub height: u32,
    pub brick_w: u32,
    pub brick_h: u32,
    pub mortar: u32,
}

impl Bricks {
    /// The course (row of bricks) a texel row belongs to.
    fn course(&self, y: u32) -> u32 {
        y / self.brick_h
    }

    /// The texel column shifted by half a brick on odd courses (running bond).
    fn shifted_x(&self, x: u32, y: u32) -> u32 {
        x + if self.course(y) % 2 == 1 {
            self.brick_w / 2
        } else {
            0
        }
    }

    /// Whether texel (x, y) is mortar: the first `mortar` rows of each course and the
    /// first `mortar` columns of each brick.
    pub fn is_mortar(&self, x: u32, y: u32) -> bool {
        y % self.brick_h < self.mortar || self.shifted_x(x, y) % self.brick_w < self.mortar
    }

    /// Renders the texture. Each brick gets its own deterministic tint. The image must
    /// hold whole bricks and an even number of courses so that it tiles seamlessly.
    pub fn render(&self) -> RgbImage {
        let (columns, course_pairs) = (self.width / self.brick_w, self.height / (2 * self.brick_h));
        assert_eq!(
            columns * self.brick_w,
            self.width,
            "partial brick at the edge"
        );
        assert_eq!(
            course_pairs * 2 * self.brick_h,
            self.height,
            "odd or partial course"
        );
        RgbImage::from_fn(self.width, self.height, |x, y| {
            if self.is_mortar(x, y) {
                return image::Rgb(MORTAR);
            }
            let (row, col) = (
                self.course(y) as i64,
                (self.shifted_x(x, y) / self.brick_w % columns) as i64,
            );
            let brightness = 1.0 + 0.16 * hash_unit(row, col, 1);
            let warmth = 14.0 * hash_unit(row, col, 2);
            let base = [172.0 + warmth, 78.0, 54.0 - 0.5 * warmth];
            image::Rgb(base.map(|c| (c * brightness).round().clamp(0.0, 255.0) as u8))
        })
    }
}

/// A `size` × `size` checkerboard of `square`-texel squares, `dark` at texel (0, 0).
pub fn checker(size: u32, square: u32, dark: [u8; 3], light: [u8; 3]) -> RgbImage {
    RgbImage::from_fn(size, size, |x, y| {
        image::Rgb(if (x / square + y / square).is_multiple_of(2) {
            dark
        } else {
            light
        })
    })
}

/// Encodes an RGB image as PNG with fixed settings (not the crate's defaults, which may
/// change between versions and would change the committed bytes).
pub fn encode_png(img: &RgbImage) -> Vec<u8> {
    let mut bytes = Vec::new();
    PngEncoder::new_with_quality(&mut bytes, CompressionType::Best, FilterType::Paeth)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            ExtendedColorType::Rgb8,
        )
        .expect("encoding a PNG into memory cannot fail");
    bytes
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: Bricks = Bricks {
        width: 64,
        height: 32,
        brick_w: 16,
        brick_h: 8,
        mortar: 2,
    };

    #[test]
    fn mortar_rows_and_joints_have_the_mortar_colour() {
        let img = SMALL.render();
        for x in 0..64 {
            for y in [0, 1, 8, 9, 16, 17, 24, 25] {
                assert_eq!(img.get_pixel(x, y).0, MORTAR, "({x}, {y})");
            }
        }
        // Vertical joints: at x ≡ 0, 1 on even courses, shifted by half a brick on odd.
        assert_eq!(img.get_pixel(16, 4).0, MORTAR);
        assert_eq!(img.get_pixel(8, 12).0, MORTAR);
        assert_ne!(img.get_pixel(8, 4).0, MORTAR);
        assert_ne!(img.get_pixel(16, 12).0, MORTAR);
    }

    #[test]
    fn bricks_are_uniform_inside_and_tile_seamlessly() {
        let img = SMALL.render();
        // The whole inside of one brick has one colour.
        let c = img.get_pixel(5, 5).0;
        for x in 2..16 {
            for y in 2..8 {
                assert_eq!(img.get_pixel(x, y).0, c);
            }
        }
        // The brick cut by the right edge continues at the left edge on odd courses.
        assert_eq!(img.get_pixel(63, 12).0, img.get_pixel(3, 12).0);
    }

    #[test]
    fn checker_alternates_every_square() {
        let img = checker(64, 8, [0; 3], [220; 3]);
        assert_eq!(img.dimensions(), (64, 64));
        for (x, y, dark) in [(0, 0, true), (7, 7, true), (8, 0, false), (0, 8, false)] {
            let expected = if dark { [0; 3] } else { [220; 3] };
            assert_eq!(img.get_pixel(x, y).0, expected, "({x}, {y})");
        }
        assert_eq!(img.get_pixel(63, 63).0, [0; 3]);
    }

    #[test]
    fn png_round_trips() {
        let img = SMALL.render();
        let bytes = encode_png(&img);
        let back = image::load_from_memory(&bytes).unwrap().to_rgb8();
        assert_eq!(back, img);
    }
}
