//! The spheres scene (the paper's Fig. 6): rough and mirror spheres on bricks.

use super::scene::{Camera, Scene, UP, emitter};
use crate::math::{V3, v3};
use crate::mesh::{Mesh, quad_with_uvs, rect_facing, sphere};
use crate::obj::Material;
use crate::texture::{Bricks, encode_png};

/// A textured rectangle whose corners get their `vt` from `uv_of`; callers keep every
/// `vt` ≥ 0 so a tracer wrapping with `%` instead of `floor` still repeats correctly.
fn textured_rect(corners: [V3; 4], uv_of: impl Fn(V3) -> [f64; 2], facing: V3) -> Mesh {
    quad_with_uvs(corners, Some(corners.map(uv_of)), facing)
}

/// The paper's Fig. 6: rough copper and aluminium spheres and a mirror sphere on a brick
/// floor in front of a brick wall, under a small and a large area light.
pub fn spheres() -> Scene {
    let mut s = Scene::new(
        "spheres",
        "Rough copper and aluminium spheres and a mirror sphere on high-frequency bricks, under two area lights of different sizes.",
        Camera {
            eye: v3(0.0, 5.5, -9.0),
            target: v3(0.0, 0.6, 1.5),
            up: UP,
            fov_y_deg: 45.0,
            width: 256,
            height: 256,
            max_depth: Some(16),
        },
        64,
    );
    const BRICKS: Bricks = Bricks {
        width: 512,
        height: 512,
        brick_w: 32,
        brick_h: 16,
        mortar: 2,
    };
    s.textures
        .push(("bricks.png".to_owned(), encode_png(&BRICKS.render())));
    // Kd 1 keeps the texture's albedo whether the tracer multiplies Kd in or replaces it.
    s.material(
        "bricks",
        Material::Diffuse {
            kd: [1.0; 3],
            map: Some("bricks.png".into()),
        },
    );
    const COPPER: [f64; 3] = [0.955, 0.638, 0.538];
    const ALUMINIUM: [f64; 3] = [0.913, 0.922, 0.924];
    const ROUGHNESS: [(f64, &str); 3] = [(0.1, "0_1"), (0.3, "0_3"), (0.6, "0_6")];
    for (pr, tag) in ROUGHNESS {
        s.material(
            &format!("copper_pr{tag}"),
            Material::Conductor { ks: COPPER, pr },
        );
    }
    for (pr, tag) in ROUGHNESS {
        s.material(
            &format!("aluminium_pr{tag}"),
            Material::Conductor { ks: ALUMINIUM, pr },
        );
    }
    s.material("mirror", Material::Mirror { ks: [0.9; 3] });
    s.material("light_small", emitter([650.0, 598.0, 520.0]));
    s.material("light_large", emitter([22.1, 23.92, 26.0]));

    // 6 units per texture repeat: bricks 0.375 × 0.19 units, mortar ≈ 0.023 units, about
    // 10 × 5 pixels per brick and sub-pixel mortar lines around the spheres.
    const PERIOD: f64 = 6.0;
    let (x0, x1, z0, z1, wall_h) = (-10.0, 10.0, -12.0, 6.0, 8.0);
    let floor = textured_rect(
        [
            v3(x0, 0.0, z0),
            v3(x1, 0.0, z0),
            v3(x1, 0.0, z1),
            v3(x0, 0.0, z1),
        ],
        |p| [(p.x - x0) / PERIOD, (p.z - z0) / PERIOD],
        UP,
    );
    let wall = textured_rect(
        [
            v3(x0, 0.0, z1),
            v3(x1, 0.0, z1),
            v3(x1, wall_h, z1),
            v3(x0, wall_h, z1),
        ],
        |p| [(p.x - x0) / PERIOD, p.y / PERIOD],
        v3(0.0, 0.0, -1.0),
    );
    s.object("floor", "bricks", floor);
    s.object("back_wall", "bricks", wall);

    // Back row: copper, radius 0.85; front row: aluminium, radius 0.75, and the mirror.
    // Listed from the image's left (+x) to its right (−x), smooth to rough.
    for (i, (_, tag)) in ROUGHNESS.iter().enumerate() {
        let x = 2.0 - 2.0 * i as f64;
        s.object(
            &format!("copper_sphere_{i}"),
            &format!("copper_pr{tag}"),
            sphere(v3(x, 0.85, 2.8), 0.85, 16),
        );
    }
    for (i, (_, tag)) in ROUGHNESS.iter().enumerate() {
        let x = 3.0 - 2.0 * i as f64;
        s.object(
            &format!("aluminium_sphere_{i}"),
            &format!("aluminium_pr{tag}"),
            sphere(v3(x, 0.75, -0.5), 0.75, 16),
        );
    }
    s.object(
        "mirror_sphere",
        "mirror",
        sphere(v3(-3.0, 0.75, -0.5), 0.75, 16),
    );

    // Both lights are aimed at the middle of the spheres; their shadows overlap there.
    let aim = v3(0.0, 0.0, 1.0);
    let small_at = v3(2.5, 7.0, -1.0);
    let large_at = v3(-2.5, 7.5, 0.5);
    s.object(
        "light_small",
        "light_small",
        rect_facing(small_at, aim - small_at, 0.5, 0.5),
    );
    s.object(
        "light_large",
        "light_large",
        rect_facing(large_at, aim - large_at, 2.5, 2.5),
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests::is_closed_and_consistent;

    #[test]
    fn spheres_are_closed_and_textures_repeat_with_non_negative_uvs() {
        let s = spheres();
        for o in &s.objects {
            if o.name.contains("sphere") {
                assert!(is_closed_and_consistent(&o.mesh), "{}", o.name);
            }
            for uv in &o.mesh.uvs {
                assert!(uv[0] >= 0.0 && uv[1] >= 0.0);
            }
        }
        let floor = &s.objects.iter().find(|o| o.name == "floor").unwrap().mesh;
        assert!(floor.uvs.iter().any(|uv| uv[0] > 2.0 && uv[1] > 2.0));
    }
}
