//! The stability suite's own scenes (`piaf eval --stability`): a tiny bright light seen
//! through a mirror, a texture with pure black squares, and a room lit only indirectly.
//! Each is small (64 × 64, a few triangles) and states no `max_depth` or `spp`, so the
//! tracer's defaults apply. They are not bundled: nothing writes them under `scenes/`.
//!
//! Their geometry was first written as OBJ text by the command line, quad by quad in a
//! given corner order, and the references rendered from it are what the suite measures
//! against; so every quad here is kept exactly as it was given (triangles (a, b, c) and
//! (a, c, d)) rather than re-oriented by [`quad`](crate::mesh::quad), and the materials
//! load to the same values.

use super::scene::{Camera, Scene, emitter};
use crate::math::{V3, v3};
use crate::mesh::Mesh;
use crate::obj::Material;
use crate::texture::{checker, encode_png};

/// The camera of all three: above and behind the floor's near edge, looking at its centre.
fn camera() -> Camera {
    Camera {
        eye: v3(0.0, 2.2, -3.2),
        target: v3(0.0, 0.3, 0.0),
        up: v3(0.0, 1.0, 0.0),
        fov_y_deg: 50.0,
        width: 64,
        height: 64,
        max_depth: None,
    }
}

fn scene(name: &'static str, description: &'static str) -> Scene {
    Scene {
        name,
        description,
        camera: camera(),
        spp: None,
        bundled: false,
        materials: Vec::new(),
        objects: Vec::new(),
        textures: Vec::new(),
    }
}

/// The quad `corners` as the triangles (a, b, c) and (a, c, d): its side is its corner
/// order, which each caller states.
fn quad_as_given(corners: [V3; 4], uvs: Option<[[f64; 2]; 4]>) -> Mesh {
    Mesh {
        positions: corners.to_vec(),
        normals: Vec::new(),
        uvs: uvs.map(|u| u.to_vec()).unwrap_or_default(),
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// The floor, 4 × 4 at y = 0; counter-clockwise seen from above (+y): faces up.
const FLOOR: [V3; 4] = [
    v3(-2.0, 0.0, -2.0),
    v3(-2.0, 0.0, 2.0),
    v3(2.0, 0.0, 2.0),
    v3(2.0, 0.0, -2.0),
];

/// A floor, a dim overhead light, a tilted mirror and a tiny light 4 000 times
/// brighter facing it: the caustic the mirror throws is found only by BSDF sampling.
pub fn tiny_light() -> Scene {
    let mut s = scene(
        "tiny-light",
        "Fireflies: a tiny bright light seen through a mirror, over a floor under a dim overhead light.",
    );
    s.material(
        "floor",
        Material::Diffuse {
            kd: [0.7; 3],
            map: None,
        },
    );
    s.material("sky", emitter([0.5; 3]));
    s.material("mirror", Material::Mirror { ks: [0.9; 3] });
    s.material("tiny", emitter([2000.0; 3]));
    s.object("floor", "floor", quad_as_given(FLOOR, None));
    // Facing down (clockwise from above).
    s.object(
        "sky",
        "sky",
        quad_as_given(
            [
                v3(-1.0, 3.0, -1.0),
                v3(1.0, 3.0, -1.0),
                v3(1.0, 3.0, 1.0),
                v3(-1.0, 3.0, 1.0),
            ],
            None,
        ),
    );
    // A mirror leaning back at the far side. Its winding faces +z and down, away from
    // the camera; that is harmless because only lights are one-sided.
    s.object(
        "mirror",
        "mirror",
        quad_as_given(
            [
                v3(-1.0, 0.0, 1.5),
                v3(1.0, 0.0, 1.5),
                v3(1.0, 1.5, 2.2),
                v3(-1.0, 1.5, 2.2),
            ],
            None,
        ),
    );
    // The tiny light, 0.06 wide, facing the mirror (+z).
    let h = 0.03;
    s.object(
        "tiny",
        "tiny",
        quad_as_given(
            [
                v3(-h, 1.0 - h, 0.0),
                v3(h, 1.0 - h, 0.0),
                v3(h, 1.0 + h, 0.0),
                v3(-h, 1.0 + h, 0.0),
            ],
            None,
        ),
    );
    s
}

/// A checker floor whose dark squares are pure black (T = 0), under an area light.
pub fn black_texture() -> Scene {
    let mut s = scene(
        "black-texture",
        "A checker floor whose dark squares are pure black, under one area light.",
    );
    // 8 × 8 squares of 8 texels, black and sRGB 220 grey, repeated 4 times across the
    // floor (uv 0..4).
    s.textures.push((
        "checker.png".to_owned(),
        encode_png(&checker(64, 8, [0; 3], [220; 3])),
    ));
    // Kd 0 as before scenegen wrote this scene (its MTL had no Kd, which reads as 0): the
    // tracer takes a textured surface's albedo from the texture alone.
    s.material(
        "floor",
        Material::Diffuse {
            kd: [0.0; 3],
            map: Some("checker.png".into()),
        },
    );
    s.material("light", emitter([6.0; 3]));
    s.object(
        "floor",
        "floor",
        quad_as_given(
            FLOOR,
            Some([[0.0, 0.0], [0.0, 4.0], [4.0, 4.0], [4.0, 0.0]]),
        ),
    );
    // Facing down (clockwise from above).
    s.object(
        "light",
        "light",
        quad_as_given(
            [
                v3(-0.5, 2.5, -0.5),
                v3(0.5, 2.5, -0.5),
                v3(0.5, 2.5, 0.5),
                v3(-0.5, 2.5, 0.5),
            ],
            None,
        ),
    );
    s
}

/// A room whose only light faces the ceiling: the floor sees only light bounced off the
/// ceiling and walls.
pub fn indirect_only() -> Scene {
    let mut s = scene(
        "indirect-only",
        "A room whose only light faces the ceiling: the floor sees only light bounced off the ceiling and walls.",
    );
    s.material(
        "white",
        Material::Diffuse {
            kd: [0.75; 3],
            map: None,
        },
    );
    s.material("light", emitter([30.0; 3]));
    let (h, r) = (2.5, 2.0);
    // No front wall, so the camera sees in; the others face inward. The camera
    // convention puts +x on the image's left.
    let room = [
        ("floor", FLOOR),
        // Facing down.
        (
            "ceiling",
            [v3(-r, h, -r), v3(r, h, -r), v3(r, h, r), v3(-r, h, r)],
        ),
        // At z = r, facing −z.
        (
            "back_wall",
            [v3(-r, 0.0, r), v3(-r, h, r), v3(r, h, r), v3(r, 0.0, r)],
        ),
        // At x = −r, facing +x.
        (
            "right_wall",
            [v3(-r, 0.0, -r), v3(-r, h, -r), v3(-r, h, r), v3(-r, 0.0, r)],
        ),
        // At x = r, facing −x.
        (
            "left_wall",
            [v3(r, 0.0, -r), v3(r, 0.0, r), v3(r, h, r), v3(r, h, -r)],
        ),
    ];
    for (name, corners) in room {
        s.object(name, "white", quad_as_given(corners, None));
    }
    // The light, facing up (counter-clockwise from above), just under the ceiling.
    s.object(
        "light",
        "light",
        quad_as_given(
            [
                v3(-0.4, 2.0, -0.4),
                v3(-0.4, 2.0, 0.4),
                v3(0.4, 2.0, 0.4),
                v3(0.4, 2.0, -0.4),
            ],
            None,
        ),
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the tracer reads from an OBJ: per face, its `usemtl`, corner positions and
    /// texture coordinates, parsed as `f32` as tobj does.
    type Face = (String, [[f32; 3]; 3], Option<[[f32; 2]; 3]>);

    fn faces(obj: &str) -> Vec<Face> {
        let (mut v, mut vt, mut material, mut out) =
            (Vec::new(), Vec::new(), String::new(), Vec::new());
        let num = |w: &str| w.parse::<f32>().unwrap();
        for line in obj.lines() {
            let w: Vec<&str> = line.split_whitespace().collect();
            match w.first().copied() {
                Some("v") => v.push([num(w[1]), num(w[2]), num(w[3])]),
                Some("vt") => vt.push([num(w[1]), num(w[2])]),
                Some("usemtl") => material = w[1].to_owned(),
                Some("f") => {
                    assert_eq!(w.len(), 4, "triangles only: {line}");
                    let corner = |k: usize| {
                        let mut i = w[k].split('/').map(|i| i.parse::<usize>().unwrap() - 1);
                        (v[i.next().unwrap()], i.next().map(|t| vt[t]))
                    };
                    let c = [corner(1), corner(2), corner(3)];
                    let uv = c[0].1.map(|_| c.map(|(_, t)| t.unwrap()));
                    out.push((material.clone(), c.map(|(p, _)| p), uv));
                }
                _ => {}
            }
        }
        out
    }

    /// Per `newmtl`: name, Kd, Ks, Ke (0 when absent, as tobj reads them), illum, map_Kd.
    type Mtl = (
        String,
        [f32; 3],
        [f32; 3],
        [f32; 3],
        Option<u8>,
        Option<String>,
    );

    fn materials(mtl: &str) -> Vec<Mtl> {
        let mut out: Vec<Mtl> = Vec::new();
        for line in mtl.lines() {
            let w: Vec<&str> = line.split_whitespace().collect();
            let rgb = || [1, 2, 3].map(|k| w[k].parse::<f32>().unwrap());
            match w.first().copied() {
                Some("newmtl") => {
                    out.push((w[1].to_owned(), [0.0; 3], [0.0; 3], [0.0; 3], None, None))
                }
                Some("Kd") => out.last_mut().unwrap().1 = rgb(),
                Some("Ks") => out.last_mut().unwrap().2 = rgb(),
                Some("Ke") => out.last_mut().unwrap().3 = rgb(),
                Some("illum") => out.last_mut().unwrap().4 = Some(w[1].parse().unwrap()),
                Some("map_Kd") => out.last_mut().unwrap().5 = Some(w[1].to_owned()),
                Some(word) if !word.starts_with('#') => panic!("unexpected `{line}`"),
                _ => {}
            }
        }
        out
    }

    /// The faces the command line's hand-written OBJ text had: its quads, in `f32` as it
    /// computed them, as (a, b, c) and (a, c, d) in the order given.
    fn legacy_faces(
        groups: &[(&str, Vec<[[f32; 3]; 4]>)],
        uvs: Option<[[f32; 2]; 4]>,
    ) -> Vec<Face> {
        let mut out = Vec::new();
        for (material, quads) in groups {
            for &[a, b, c, d] in quads {
                // Only the floor (the first quad of the black texture's first group) had uv.
                let uv = if out.is_empty() { uvs } else { None };
                out.push((
                    (*material).to_owned(),
                    [a, b, c],
                    uv.map(|[ta, tb, tc, _]| [ta, tb, tc]),
                ));
                out.push((
                    (*material).to_owned(),
                    [a, c, d],
                    uv.map(|[ta, _, tc, td]| [ta, tc, td]),
                ));
            }
        }
        out
    }

    const LEGACY_FLOOR: [[f32; 3]; 4] = [
        [-2.0, 0.0, -2.0],
        [-2.0, 0.0, 2.0],
        [2.0, 0.0, 2.0],
        [2.0, 0.0, -2.0],
    ];

    fn obj_and_mtl(s: &Scene) -> (String, String) {
        let files = s.files();
        let text = |i: usize| String::from_utf8(files[i].1.clone()).unwrap();
        (text(1), text(2))
    }

    #[test]
    fn tiny_light_has_the_legacy_geometry_and_materials() {
        let (obj, mtl) = obj_and_mtl(&tiny_light());
        let s = 0.03f32;
        let legacy = legacy_faces(
            &[
                ("floor", vec![LEGACY_FLOOR]),
                (
                    "sky",
                    vec![[
                        [-1.0, 3.0, -1.0],
                        [1.0, 3.0, -1.0],
                        [1.0, 3.0, 1.0],
                        [-1.0, 3.0, 1.0],
                    ]],
                ),
                (
                    "mirror",
                    vec![[
                        [-1.0, 0.0, 1.5],
                        [1.0, 0.0, 1.5],
                        [1.0, 1.5, 2.2],
                        [-1.0, 1.5, 2.2],
                    ]],
                ),
                (
                    "tiny",
                    vec![[
                        [-s, 1.0 - s, 0.0],
                        [s, 1.0 - s, 0.0],
                        [s, 1.0 + s, 0.0],
                        [-s, 1.0 + s, 0.0],
                    ]],
                ),
            ],
            None,
        );
        assert_eq!(faces(&obj), legacy);
        assert_eq!(
            materials(&mtl),
            materials(
                "newmtl floor\nKd 0.7 0.7 0.7\nnewmtl sky\nKe 0.5 0.5 0.5\nnewmtl mirror\nillum 5\nKs 0.9 0.9 0.9\nnewmtl tiny\nKe 2000 2000 2000\n"
            )
        );
    }

    #[test]
    fn black_texture_has_the_legacy_geometry_uvs_materials_and_texels() {
        let scene = black_texture();
        let (obj, mtl) = obj_and_mtl(&scene);
        let legacy = legacy_faces(
            &[
                ("floor", vec![LEGACY_FLOOR]),
                (
                    "light",
                    vec![[
                        [-0.5, 2.5, -0.5],
                        [0.5, 2.5, -0.5],
                        [0.5, 2.5, 0.5],
                        [-0.5, 2.5, 0.5],
                    ]],
                ),
            ],
            Some([[0.0, 0.0], [0.0, 4.0], [4.0, 4.0], [4.0, 0.0]]),
        );
        assert_eq!(faces(&obj), legacy);
        // The floor's faces carry uv indices, the light's none.
        let f: Vec<&str> = obj.lines().filter(|l| l.starts_with("f ")).collect();
        assert_eq!(f, ["f 1/1 2/2 3/3", "f 1/1 3/3 4/4", "f 5 6 7", "f 5 7 8"]);
        assert_eq!(
            materials(&mtl),
            materials("newmtl floor\nmap_Kd checker.png\nnewmtl light\nKe 6 6 6\n")
        );
        let (name, png) = &scene.textures[0];
        assert_eq!(name, "checker.png");
        let legacy_texels = image::RgbImage::from_fn(64, 64, |x, y| {
            if (x / 8 + y / 8).is_multiple_of(2) {
                image::Rgb([0, 0, 0])
            } else {
                image::Rgb([220, 220, 220])
            }
        });
        assert_eq!(
            image::load_from_memory(png).unwrap().to_rgb8(),
            legacy_texels
        );
    }

    #[test]
    fn indirect_only_has_the_legacy_geometry_and_materials() {
        let (obj, mtl) = obj_and_mtl(&indirect_only());
        let (h, r) = (2.5f32, 2.0f32);
        let legacy = legacy_faces(
            &[
                (
                    "white",
                    vec![
                        LEGACY_FLOOR,
                        [[-r, h, -r], [r, h, -r], [r, h, r], [-r, h, r]],
                        [[-r, 0.0, r], [-r, h, r], [r, h, r], [r, 0.0, r]],
                        [[-r, 0.0, -r], [-r, h, -r], [-r, h, r], [-r, 0.0, r]],
                        [[r, 0.0, -r], [r, 0.0, r], [r, h, r], [r, h, -r]],
                    ],
                ),
                (
                    "light",
                    vec![[
                        [-0.4, 2.0, -0.4],
                        [-0.4, 2.0, 0.4],
                        [0.4, 2.0, 0.4],
                        [0.4, 2.0, -0.4],
                    ]],
                ),
            ],
            None,
        );
        assert_eq!(faces(&obj), legacy);
        assert_eq!(
            materials(&mtl),
            materials("newmtl white\nKd 0.75 0.75 0.75\nnewmtl light\nKe 30 30 30\n")
        );
    }

    #[test]
    fn lights_face_the_way_their_comments_say() {
        let facing = |s: &Scene, name: &str| {
            let o = s.objects.iter().find(|o| o.name == name).unwrap();
            assert!(s.material_of(o).is_emitter());
            o.mesh
                .triangles
                .iter()
                .map(|&t| o.mesh.face_normal(t).normalized())
                .collect::<Vec<_>>()
        };
        let (up, down, forward) = (v3(0.0, 1.0, 0.0), v3(0.0, -1.0, 0.0), v3(0.0, 0.0, 1.0));
        for (s, light, dir) in [
            (tiny_light(), "sky", down),
            (tiny_light(), "tiny", forward),
            (black_texture(), "light", down),
            (indirect_only(), "light", up),
        ] {
            for n in facing(&s, light) {
                assert!(n.dot(dir) > 0.999, "{}/{light}: {n:?}", s.name);
            }
        }
    }
}
