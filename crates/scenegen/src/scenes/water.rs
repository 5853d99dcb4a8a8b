//! The water scene (the paper's Fig. 7): a clay bust under rippled water in a
//! Cornell-like box.

use super::bust::bust;
use super::cornell::{CORNELL_LIGHT, GREEN, RED, WHITE, cornell_camera};
use super::scene::{DOWN, Scene, centroid, diffuse, emitter};
use crate::math::{V3, sin_cos, v3};
use crate::mesh::{heightfield_volume, quad};
use crate::obj::Material;

/// Side of the water scene's square light.
const WATER_LIGHT_SIZE: f64 = 80.0;

/// Side of the water scene's box (the Cornell box's size, but axis-aligned so the water
/// volume can be inset uniformly).
const ROOM: f64 = 555.0;

/// Mean height of the water surface: below the camera (y = 273), so the view looks down
/// through the ripples at the submerged shoulders and the caustics, with the head above.
const WATER_LEVEL: f64 = 200.0;

/// The rippled water level: WATER_LEVEL plus four sines of wavelengths 57–160 units in
/// different directions (at most ±10.4 units, slopes mostly under 20°). A sine of
/// amplitude a and wavenumber k focuses light about n/((n − 1)·a·k²) below the surface:
/// 240–650 units here, so the caustics on the floor (200 down) are soft and bright.
fn water_height(x: f64, z: f64) -> f64 {
    const WAVES: [(f64, f64, f64, f64, f64); 4] = [
        // amplitude, wavelength, direction x, direction z, phase
        (4.0, 160.0, 1.0, 0.35, 0.3),
        (3.0, 110.0, -0.4, 1.0, 1.9),
        (2.0, 80.0, 0.8, -0.7, 4.1),
        (1.4, 57.0, 0.2, 1.0, 2.6),
    ];
    let mut h = WATER_LEVEL;
    for (a, lambda, dx, dz, phase) in WAVES {
        let k = 2.0 * std::f64::consts::PI / lambda / (dx * dx + dz * dz).sqrt();
        h += a * sin_cos(k * (dx * x + dz * z) + phase).0;
    }
    h
}

/// The paper's Fig. 7: a clay bust under rippled water in a Cornell-like box; the
/// ceiling light through the water surface casts caustics on the floor and the bust.
pub fn water() -> Scene {
    let mut s = Scene::new(
        "water",
        "A clay bust half under a rippled water volume inside a Cornell-like box; the ceiling light makes caustics.",
        cornell_camera(32),
        128,
    );
    s.material("white", diffuse(WHITE));
    s.material("red", diffuse(RED));
    s.material("green", diffuse(GREEN));
    s.material("clay", diffuse([0.62, 0.45, 0.33]));
    s.material("water", Material::Dielectric { ni: 1.33 });
    // The Cornell light's power on the smaller area.
    let scale = 130.0 * 105.0 / (WATER_LIGHT_SIZE * WATER_LIGHT_SIZE);
    let ke = CORNELL_LIGHT.map(|c| c * scale);
    s.material("light", emitter(ke));

    let r = ROOM;
    let centre = v3(r / 2.0, r / 2.0, r / 2.0);
    let wall = |c: [V3; 4]| quad(c, centre - centroid(&c));
    let c = |x: f64, y: f64, z: f64| v3(x * r, y * r, z * r);
    s.object(
        "floor",
        "white",
        wall([c(0., 0., 0.), c(1., 0., 0.), c(1., 0., 1.), c(0., 0., 1.)]),
    );
    s.object(
        "ceiling",
        "white",
        wall([c(0., 1., 0.), c(1., 1., 0.), c(1., 1., 1.), c(0., 1., 1.)]),
    );
    s.object(
        "back_wall",
        "white",
        wall([c(0., 0., 1.), c(1., 0., 1.), c(1., 1., 1.), c(0., 1., 1.)]),
    );
    s.object(
        "left_wall_red",
        "red",
        wall([c(1., 0., 0.), c(1., 0., 1.), c(1., 1., 1.), c(1., 1., 0.)]),
    );
    s.object(
        "right_wall_green",
        "green",
        wall([c(0., 0., 0.), c(0., 0., 1.), c(0., 1., 1.), c(0., 1., 0.)]),
    );
    for (name, mesh) in bust(v3(278.0, 0.0, 300.0)) {
        s.object(name, "clay", mesh);
    }
    // Inset 0.5 % from the walls and the floor, so no water face coincides with a wall.
    let e = 0.005 * r;
    s.object(
        "water",
        "water",
        heightfield_volume((e, r - e), (e, r - e), e, 72, water_height),
    );
    // A light smaller than the Cornell one (same power), since a large light blurs
    // caustics away: LIGHT_SIZE² instead of 130 × 105, centred under the ceiling.
    let (y, h) = (r - 0.1, 0.5 * WATER_LIGHT_SIZE);
    let (cx, cz) = (278.0, 279.5);
    s.object(
        "light",
        "light",
        quad(
            [
                v3(cx + h, y, cz - h),
                v3(cx + h, y, cz + h),
                v3(cx - h, y, cz + h),
                v3(cx - h, y, cz - h),
            ],
            DOWN,
        ),
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::mesh::tests::{is_closed_and_consistent, signed_volume};

    #[test]
    fn water_is_a_closed_outward_volume_inside_the_room_around_the_bust() {
        let s = water();
        let w = &s.objects.iter().find(|o| o.name == "water").unwrap().mesh;
        assert!(is_closed_and_consistent(w));
        let v = signed_volume(w);
        let expected = (ROOM * 0.99).powi(2) * (WATER_LEVEL - 0.005 * ROOM);
        assert!(
            (v / expected - 1.0).abs() < 0.01,
            "volume {v} vs {expected}"
        );
        let (lo, hi) = w.bounds();
        assert!(lo.x > 0.0 && lo.y > 0.0 && lo.z > 0.0 && hi.x < ROOM && hi.z < ROOM);
        let mut bust = Mesh::default();
        for o in s.objects.iter().filter(|o| o.name.starts_with("bust")) {
            bust.append(&o.mesh);
        }
        let (blo, bhi) = bust.bounds();
        // Half submerged: the ripples lie between the bust's base and its top, and below
        // the camera.
        let surface = w.positions.iter().map(|p| p.y).filter(|&y| y > 100.0);
        let (surface_min, surface_max) = surface
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(y), b.max(y))
            });
        assert!(
            blo.y < 0.0 && bhi.y > surface_max + 50.0 && surface_min > 100.0,
            "bust {blo:?}..{bhi:?}, water {surface_min}..{surface_max}"
        );
        assert!(
            surface_max < s.camera.eye.y,
            "the camera looks down at the water"
        );
        assert!(
            bhi.y > 300.0 && bhi.x - blo.x > 200.0,
            "bust too small: {blo:?}..{bhi:?}"
        );
        assert!(bust.triangles.len() >= 10_000);
    }

    #[test]
    fn bust_parts_are_closed_and_mostly_outward() {
        let s = water();
        for o in s.objects.iter().filter(|o| o.name.starts_with("bust")) {
            let m = &o.mesh;
            assert!(is_closed_and_consistent(m), "{}", o.name);
            assert!(signed_volume(m) > 0.0, "{}", o.name);
            // A star surface folds over itself where a ray from its centre grazes the
            // shape; allow only a handful of such triangles.
            let folded = m
                .triangles
                .iter()
                .filter(|&&t| {
                    let avg = t
                        .iter()
                        .fold(v3(0.0, 0.0, 0.0), |a, &i| a + m.normals[i as usize]);
                    m.face_normal(t).dot(avg) < 0.0
                })
                .count();
            assert!(
                folded * 500 < m.triangles.len(),
                "{}: {folded} folded triangles",
                o.name
            );
        }
    }
}
