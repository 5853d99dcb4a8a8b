//! The Cornell box, and its measured colours and camera, which the water scene reuses.

use super::scene::{Camera, DOWN, Scene, UP, centroid, diffuse, emitter};
use crate::math::{V3, v3};
use crate::mesh::{Mesh, quad};

pub(super) const WHITE: [f64; 3] = [0.725, 0.71, 0.68];
pub(super) const RED: [f64; 3] = [0.63, 0.065, 0.05];
pub(super) const GREEN: [f64; 3] = [0.14, 0.45, 0.091];
pub(super) const CORNELL_LIGHT: [f64; 3] = [17.0, 12.0, 4.0];

/// The Cornell box camera: 35 mm focal length on a 25 mm film, i.e. 2·atan(12.5/35).
pub(super) fn cornell_camera(max_depth: u32) -> Camera {
    Camera {
        eye: v3(278.0, 273.0, -800.0),
        target: v3(278.0, 273.0, 0.0),
        up: UP,
        fov_y_deg: 39.3077,
        width: 256,
        height: 256,
        max_depth: Some(max_depth),
    }
}

/// The five faces (no bottom) of a Cornell block given as its measured quads, each
/// oriented away from the block's centre.
fn block(faces: [[V3; 4]; 5]) -> Mesh {
    let all: Vec<V3> = faces.iter().flatten().copied().collect();
    let centre = centroid(&all);
    let mut m = Mesh::default();
    for f in faces {
        m.append(&quad(f, centroid(&f) - centre));
    }
    m
}

/// The Cornell box from the Cornell Program of Computer Graphics' measured data (the
/// light lowered from 548.8 to 548.7 so it does not coincide with the ceiling). The red
/// wall is at x ≈ 556, which the camera convention puts on the image's left.
pub fn cornell() -> Scene {
    let mut s = Scene::new(
        "cornell",
        "The Cornell box from its published measurements: red and green walls, two blocks, one ceiling light.",
        cornell_camera(16),
        64,
    );
    s.material("white", diffuse(WHITE));
    s.material("red", diffuse(RED));
    s.material("green", diffuse(GREEN));
    s.material("light", emitter(CORNELL_LIGHT));

    let room = v3(278.0, 274.4, 279.6);
    let wall = |c: [V3; 4]| quad(c, room - centroid(&c));
    let floor = wall([
        v3(552.8, 0.0, 0.0),
        v3(0.0, 0.0, 0.0),
        v3(0.0, 0.0, 559.2),
        v3(549.6, 0.0, 559.2),
    ]);
    let ceiling = wall([
        v3(556.0, 548.8, 0.0),
        v3(556.0, 548.8, 559.2),
        v3(0.0, 548.8, 559.2),
        v3(0.0, 548.8, 0.0),
    ]);
    let back = wall([
        v3(549.6, 0.0, 559.2),
        v3(0.0, 0.0, 559.2),
        v3(0.0, 548.8, 559.2),
        v3(556.0, 548.8, 559.2),
    ]);
    let green = wall([
        v3(0.0, 0.0, 559.2),
        v3(0.0, 0.0, 0.0),
        v3(0.0, 548.8, 0.0),
        v3(0.0, 548.8, 559.2),
    ]);
    let red = wall([
        v3(552.8, 0.0, 0.0),
        v3(549.6, 0.0, 559.2),
        v3(556.0, 548.8, 559.2),
        v3(556.0, 548.8, 0.0),
    ]);
    let short = block([
        [
            v3(130.0, 165.0, 65.0),
            v3(82.0, 165.0, 225.0),
            v3(240.0, 165.0, 272.0),
            v3(290.0, 165.0, 114.0),
        ],
        [
            v3(290.0, 0.0, 114.0),
            v3(290.0, 165.0, 114.0),
            v3(240.0, 165.0, 272.0),
            v3(240.0, 0.0, 272.0),
        ],
        [
            v3(130.0, 0.0, 65.0),
            v3(130.0, 165.0, 65.0),
            v3(290.0, 165.0, 114.0),
            v3(290.0, 0.0, 114.0),
        ],
        [
            v3(82.0, 0.0, 225.0),
            v3(82.0, 165.0, 225.0),
            v3(130.0, 165.0, 65.0),
            v3(130.0, 0.0, 65.0),
        ],
        [
            v3(240.0, 0.0, 272.0),
            v3(240.0, 165.0, 272.0),
            v3(82.0, 165.0, 225.0),
            v3(82.0, 0.0, 225.0),
        ],
    ]);
    let tall = block([
        [
            v3(423.0, 330.0, 247.0),
            v3(265.0, 330.0, 296.0),
            v3(314.0, 330.0, 456.0),
            v3(472.0, 330.0, 406.0),
        ],
        [
            v3(423.0, 0.0, 247.0),
            v3(423.0, 330.0, 247.0),
            v3(472.0, 330.0, 406.0),
            v3(472.0, 0.0, 406.0),
        ],
        [
            v3(472.0, 0.0, 406.0),
            v3(472.0, 330.0, 406.0),
            v3(314.0, 330.0, 456.0),
            v3(314.0, 0.0, 456.0),
        ],
        [
            v3(314.0, 0.0, 456.0),
            v3(314.0, 330.0, 456.0),
            v3(265.0, 330.0, 296.0),
            v3(265.0, 0.0, 296.0),
        ],
        [
            v3(265.0, 0.0, 296.0),
            v3(265.0, 330.0, 296.0),
            v3(423.0, 330.0, 247.0),
            v3(423.0, 0.0, 247.0),
        ],
    ]);
    let light = quad(
        [
            v3(343.0, 548.7, 227.0),
            v3(343.0, 548.7, 332.0),
            v3(213.0, 548.7, 332.0),
            v3(213.0, 548.7, 227.0),
        ],
        DOWN,
    );
    s.object("floor", "white", floor);
    s.object("ceiling", "white", ceiling);
    s.object("back_wall", "white", back);
    s.object("left_wall_red", "red", red);
    s.object("right_wall_green", "green", green);
    s.object("short_block", "white", short);
    s.object("tall_block", "white", tall);
    s.object("light", "light", light);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cornell_red_wall_is_on_the_left_of_the_image() {
        let s = cornell();
        let (_, right, _) = s.camera.frame();
        let side = |name: &str| {
            let o = s.objects.iter().find(|o| o.name == name).unwrap();
            (centroid(&o.mesh.positions) - s.camera.eye).dot(right)
        };
        assert!(side("left_wall_red") < 0.0 && side("right_wall_green") > 0.0);
    }

    #[test]
    fn cornell_walls_face_inward_and_blocks_outward() {
        let s = cornell();
        let room = v3(278.0, 274.4, 279.6);
        for o in &s.objects {
            for &t in &o.mesh.triangles {
                let c = centroid(&t.map(|i| o.mesh.positions[i as usize]));
                let n = o.mesh.face_normal(t);
                if o.name.ends_with("block") {
                    let block_centre = centroid(&o.mesh.positions);
                    assert!(n.dot(c - block_centre) > 0.0, "{}", o.name);
                } else {
                    assert!(n.dot(room - c) > 0.0, "{}", o.name);
                }
            }
        }
    }
}
