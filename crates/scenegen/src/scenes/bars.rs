//! The bars scene (the paper's Fig. 5): coloured hard-to-soft shadows of a lattice.

use super::scene::{Camera, Scene, UP, diffuse, emitter};
use crate::math::v3;
use crate::mesh::{Mesh, aabb_box, quad, rect_facing};

/// The paper's Fig. 5: a lattice of thin green bars above a white plane, lit by a tiny
/// red, a medium yellow and a large blue light, for hard-to-soft coloured shadows.
pub fn bars() -> Scene {
    let mut s = Scene::new(
        "bars",
        "A lattice of thin green bars above a white plane under tiny red, medium yellow and large blue area lights.",
        Camera {
            eye: v3(0.0, 8.0, -9.0),
            target: v3(0.0, 0.0, 0.5),
            up: UP,
            fov_y_deg: 40.0,
            width: 256,
            height: 256,
            max_depth: Some(8),
        },
        64,
    );
    s.material("white", diffuse([0.8; 3]));
    s.material("green", diffuse([0.1, 0.6, 0.1]));
    s.material("light_red", emitter([4800.0, 240.0, 96.0]));
    s.material("light_yellow", emitter([60.0, 52.0, 6.0]));
    s.material("light_blue", emitter([1.0, 3.0, 9.0]));

    let h = 15.0;
    s.object(
        "plane",
        "white",
        quad(
            [
                v3(-h, 0.0, -h),
                v3(h, 0.0, -h),
                v3(h, 0.0, h),
                v3(-h, 0.0, h),
            ],
            UP,
        ),
    );
    // Seven bars along x and seven along z, 0.15 thick and 0.9 apart, the second layer
    // just above the first so the two layers never overlap.
    let (count, pitch, thick, half_len) = (7, 0.9, 0.15, 3.2);
    let mut lattice = Mesh::default();
    for i in 0..count {
        let c = (i as f64 - (count - 1) as f64 / 2.0) * pitch;
        let (lo, hi) = (c - thick / 2.0, c + thick / 2.0);
        lattice.append(&aabb_box(
            v3(-half_len, 1.5, lo),
            v3(half_len, 1.5 + thick, hi),
        ));
        lattice.append(&aabb_box(
            v3(lo, 1.7, -half_len),
            v3(hi, 1.7 + thick, half_len),
        ));
    }
    s.object("bars", "green", lattice);

    // Sizes 0.15, 1.2 and 4 units, all aimed at the plane's centre.
    let aim = v3(0.0, 0.0, 0.0);
    let lights = [
        ("light_red", v3(-4.0, 6.0, -2.0), 0.15),
        ("light_yellow", v3(0.0, 7.0, 3.0), 1.2),
        ("light_blue", v3(4.0, 8.0, -1.0), 4.0),
    ];
    for (name, at, size) in lights {
        s.object(name, name, rect_facing(at, aim - at, size, size));
    }
    s
}
