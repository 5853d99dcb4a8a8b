//! A small 3-vector, a platform-independent `sin_cos`, and deterministic hash noise.
//!
//! The committed scene files are compared byte for byte with a fresh generation, so
//! everything here uses only IEEE-754 operations whose results are exactly specified
//! (`+ − × ÷`, `sqrt`, `floor`, `round`): the platform's libm `sin`/`cos` may differ in the
//! last bit between systems and could flip a printed digit.

use std::ops::{Add, Mul, Neg, Sub};

/// A point or direction in scene space (right-handed, y up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// Shorthand constructor, so scene tables read like coordinate lists.
pub const fn v3(x: f64, y: f64, z: f64) -> V3 {
    V3 { x, y, z }
}

impl V3 {
    pub fn dot(self, o: V3) -> f64 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    pub fn cross(self, o: V3) -> V3 {
        v3(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    pub fn length(self) -> f64 {
        self.dot(self).sqrt()
    }

    /// The unit vector along `self`; the zero vector stays zero rather than becoming NaN,
    /// because a degenerate triangle must not poison an averaged vertex normal.
    pub fn normalized(self) -> V3 {
        let l = self.length();
        if l > 0.0 { self * (1.0 / l) } else { self }
    }
}

impl Add for V3 {
    type Output = V3;
    fn add(self, o: V3) -> V3 {
        v3(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl Sub for V3 {
    type Output = V3;
    fn sub(self, o: V3) -> V3 {
        v3(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl Mul<f64> for V3 {
    type Output = V3;
    fn mul(self, s: f64) -> V3 {
        v3(self.x * s, self.y * s, self.z * s)
    }
}

impl Neg for V3 {
    type Output = V3;
    fn neg(self) -> V3 {
        v3(-self.x, -self.y, -self.z)
    }
}

/// π/2 split in a high part with trailing zero bits and a low part (fdlibm's `pio2_1`,
/// `pio2_1t`), so that `q · PIO2_HI` is exact and the reduction keeps full precision.
const PIO2_HI: f64 = 1.570_796_326_734_125_6;
const PIO2_LO: f64 = 6.077_100_506_506_192e-11;

/// `(sin x, cos x)` from exactly specified operations only (see the module doc).
///
/// Accurate to about 1e-16 for |x| up to a few thousand, far beyond what six printed
/// decimals need.
pub fn sin_cos(x: f64) -> (f64, f64) {
    let q = (x / std::f64::consts::FRAC_PI_2).round();
    let r = (x - q * PIO2_HI) - q * PIO2_LO;
    let r2 = r * r;
    // Taylor series in nested (Horner) form; |r| ≤ π/4 makes the r^19 term ~1e-19.
    let s = r
        * (1.0
            - r2 / 6.0
                * (1.0
                    - r2 / 20.0
                        * (1.0
                            - r2 / 42.0
                                * (1.0
                                    - r2 / 72.0
                                        * (1.0
                                            - r2 / 110.0
                                                * (1.0
                                                    - r2 / 156.0
                                                        * (1.0
                                                            - r2 / 210.0
                                                                * (1.0 - r2 / 272.0))))))));
    let c = 1.0
        - r2 / 2.0
            * (1.0
                - r2 / 12.0
                    * (1.0
                        - r2 / 30.0
                            * (1.0
                                - r2 / 56.0
                                    * (1.0
                                        - r2 / 90.0
                                            * (1.0
                                                - r2 / 132.0
                                                    * (1.0 - r2 / 182.0 * (1.0 - r2 / 240.0)))))));
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// A well-mixed 64-bit hash of a lattice point (SplitMix64 finaliser), for noise and
/// per-brick colour jitter without a random-number crate or global state.
pub fn hash3(x: i64, y: i64, z: i64) -> u64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 30;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 27;
    h = h.wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// A hash mapped to [-1, 1].
pub fn hash_unit(x: i64, y: i64, z: i64) -> f64 {
    (hash3(x, y, z) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// Smooth 3-D value noise in [-1, 1] with a quintic fade, so its gradient is continuous
/// and displaced surfaces get smooth shading normals.
pub fn value_noise(p: V3) -> f64 {
    let (fx, fy, fz) = (p.x.floor(), p.y.floor(), p.z.floor());
    let (ix, iy, iz) = (fx as i64, fy as i64, fz as i64);
    let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (u, v, w) = (fade(p.x - fx), fade(p.y - fy), fade(p.z - fz));
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let corner = |dx: i64, dy: i64, dz: i64| hash_unit(ix + dx, iy + dy, iz + dz);
    let x00 = lerp(corner(0, 0, 0), corner(1, 0, 0), u);
    let x10 = lerp(corner(0, 1, 0), corner(1, 1, 0), u);
    let x01 = lerp(corner(0, 0, 1), corner(1, 0, 1), u);
    let x11 = lerp(corner(0, 1, 1), corner(1, 1, 1), u);
    lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
}

/// Three octaves of value noise (amplitudes 1, ½, ¼), roughly in [-1.75, 1.75].
pub fn fbm(p: V3) -> f64 {
    value_noise(p)
        + 0.5 * value_noise(p * 2.03 + v3(17.1, 3.7, 9.2))
        + 0.25 * value_noise(p * 4.11 + v3(-5.3, 11.9, 2.4))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_cos_matches_libm_closely() {
        let mut x = -40.0;
        while x < 40.0 {
            let (s, c) = sin_cos(x);
            assert!((s - x.sin()).abs() < 1e-14, "sin({x})");
            assert!((c - x.cos()).abs() < 1e-14, "cos({x})");
            x += 0.0137;
        }
    }

    #[test]
    fn value_noise_is_bounded_and_continuous() {
        let mut prev = value_noise(v3(0.3, 0.7, -1.2));
        for i in 1..2000 {
            let t = i as f64 * 0.001;
            let n = value_noise(v3(0.3 + t, 0.7, -1.2));
            assert!((-1.0..=1.0).contains(&n));
            assert!((n - prev).abs() < 0.01, "jump at t = {t}");
            prev = n;
        }
    }
}
