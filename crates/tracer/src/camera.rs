//! The pinhole camera of the scene conventions (`docs/conventions.md`): right-handed,
//! full vertical field of view, pixel (0, 0) at the top left, box pixel filter.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The camera keys of `camera.json` and of `[camera]` in `scene.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    /// Full vertical angle, degrees, in (0, 180).
    pub fov_y_deg: f32,
    pub width: u32,
    pub height: u32,
    /// Path segments from the camera (Mitsuba's convention); the render's default.
    #[serde(default)]
    pub max_depth: Option<u32>,
}

/// A camera ready to generate rays.
#[derive(Debug, Clone)]
pub struct Camera {
    pub eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half_fov: f32,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// Checks the spec and builds the camera; the error says which key is wrong.
    pub fn new(spec: &CameraSpec) -> Result<Camera, String> {
        let v = |a: [f32; 3]| Vec3::from_array(a);
        let (eye, target, up) = (v(spec.eye), v(spec.target), v(spec.up));
        if !(eye.is_finite() && target.is_finite() && up.is_finite()) {
            return Err("eye, target and up must be finite".into());
        }
        // Beyond this the view direction's squared length overflows f32 and normalising
        // gives zero, which read as "target must differ from eye".
        let max = crate::limits::MAX_COORDINATE;
        if [eye, target, up]
            .iter()
            .any(|v| v.abs().max_element() > max)
        {
            return Err(format!(
                "coordinates too large: eye {eye}, target {target} and up {up} must lie within ±{max:e}"
            ));
        }
        let forward = (target - eye).normalize_or_zero();
        if forward == Vec3::ZERO {
            return Err("target must differ from eye".into());
        }
        let right = forward.cross(up);
        if right.length() < 1e-6 * up.length().max(1e-30) || up.length() == 0.0 {
            return Err("up must not be zero or parallel to the view direction".into());
        }
        let right = right.normalize();
        if !(spec.fov_y_deg > 0.0 && spec.fov_y_deg < 180.0) {
            return Err(format!(
                "fov_y_deg = {} must lie in (0, 180)",
                spec.fov_y_deg
            ));
        }
        if spec.width == 0 || spec.height == 0 {
            return Err(format!(
                "width × height = {} × {} must be at least 1 × 1",
                spec.width, spec.height
            ));
        }
        Ok(Camera {
            eye,
            forward,
            right,
            up: right.cross(forward),
            tan_half_fov: (spec.fov_y_deg.to_radians() * 0.5).tan(),
            width: spec.width,
            height: spec.height,
        })
    }

    /// Unit direction through image position (i + ξx, j + ξy), i the column from the left
    /// and j the row from the top.
    pub fn direction(&self, px: f32, py: f32) -> Vec3 {
        let (w, h) = (self.width as f32, self.height as f32);
        let x = (2.0 * px / w - 1.0) * self.tan_half_fov * w / h;
        let y = (1.0 - 2.0 * py / h) * self.tan_half_fov;
        (self.forward + x * self.right + y * self.up).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> CameraSpec {
        CameraSpec {
            eye: [0.0, 0.0, 0.0],
            target: [0.0, 0.0, -1.0],
            up: [0.0, 1.0, 0.0],
            fov_y_deg: 90.0,
            width: 200,
            height: 100,
            max_depth: None,
        }
    }

    #[test]
    fn image_corners_follow_the_conventions() {
        let c = Camera::new(&spec()).unwrap();
        let centre = c.direction(100.0, 50.0);
        assert!((centre - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-6);
        // Top edge, centre column: 45° up.
        let top = c.direction(100.0, 0.0);
        assert!((top - Vec3::new(0.0, 1.0, -1.0).normalize()).length() < 1e-6);
        // Left edge: right = f × up = (0,0,-1) × (0,1,0) = (1,0,0), so left is −x, twice as wide.
        let left = c.direction(0.0, 50.0);
        assert!((left - Vec3::new(-2.0, 0.0, -1.0).normalize()).length() < 1e-6);
    }

    #[test]
    fn degenerate_cameras_are_refused() {
        let mut s = spec();
        s.up = [0.0, 0.0, 1.0];
        assert!(Camera::new(&s).unwrap_err().contains("parallel"));
        let mut s = spec();
        s.width = 0;
        assert!(Camera::new(&s).is_err());
        let mut s = spec();
        s.fov_y_deg = 180.0;
        assert!(Camera::new(&s).is_err());
        let mut s = spec();
        s.target = s.eye;
        assert!(Camera::new(&s).is_err());
    }

    /// Issue 14: an eye at 3e38 was refused with "target must differ from eye".
    #[test]
    fn huge_coordinates_are_refused_as_too_large() {
        let mut s = spec();
        s.eye = [3e38, 0.0, 0.0];
        let err = Camera::new(&s).unwrap_err();
        assert!(err.contains("coordinates too large"), "{err}");
        let mut s = spec();
        s.up = [0.0, 1e30, 0.0];
        assert!(Camera::new(&s).unwrap_err().contains("too large"));
    }
}
