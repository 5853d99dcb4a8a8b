//! The four bundled scenes, one function each, and their serialisation into
//! `scene.toml`, one OBJ, one MTL and any textures.
//!
//! Conventions (shared with the tracer): right-handed, y up; the camera's right vector is
//! `forward × up`, so with the camera looking along +z the image's left is +x. Lights are
//! one-sided and emit along their CCW normal; they never carry shading normals.

use std::fmt::Write;

use crate::math::{V3, fbm, sin_cos, v3};
use crate::mesh::{
    Mesh, aabb_box, heightfield_volume, polar_warp, quad, quad_with_uvs, rect_facing, sphere,
    star_surface,
};
use crate::obj::{Material, ObjWriter, fmt_num, write_mtl};
use crate::texture::{Bricks, encode_png};

/// The `[camera]` table of `scene.toml`.
#[derive(Clone, Debug)]
pub struct Camera {
    pub eye: V3,
    pub target: V3,
    pub up: V3,
    /// Full vertical field of view in degrees.
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
}

impl Camera {
    /// The camera frame `(forward, right, up)` exactly as the tracer builds it.
    #[cfg(test)]
    pub fn frame(&self) -> (V3, V3, V3) {
        let f = (self.target - self.eye).normalized();
        let r = f.cross(self.up).normalized();
        (f, r, r.cross(f))
    }
}

/// One named mesh with its material.
#[derive(Clone, Debug)]
pub struct Object {
    pub name: String,
    pub material: String,
    pub mesh: Mesh,
}

/// A scene before serialisation.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: &'static str,
    pub description: &'static str,
    pub camera: Camera,
    pub spp: u32,
    /// Materials in MTL order.
    pub materials: Vec<(String, Material)>,
    /// Objects in OBJ order.
    pub objects: Vec<Object>,
    /// Texture files (name, PNG bytes), referenced by `map_Kd`.
    pub textures: Vec<(String, Vec<u8>)>,
}

impl Scene {
    fn new(name: &'static str, description: &'static str, camera: Camera, spp: u32) -> Scene {
        Scene {
            name,
            description,
            camera,
            spp,
            materials: Vec::new(),
            objects: Vec::new(),
            textures: Vec::new(),
        }
    }

    fn material(&mut self, name: &str, m: Material) {
        assert!(
            self.materials.iter().all(|(n, _)| n != name),
            "duplicate {name}"
        );
        self.materials.push((name.to_owned(), m));
    }

    fn object(&mut self, name: &str, material: &str, mesh: Mesh) {
        self.objects.push(Object {
            name: name.to_owned(),
            material: material.to_owned(),
            mesh,
        });
    }

    /// The material of an object.
    pub fn material_of(&self, o: &Object) -> &Material {
        &self
            .materials
            .iter()
            .find(|(n, _)| *n == o.material)
            .expect("known material")
            .1
    }

    /// Total triangle count.
    #[cfg(test)]
    pub fn triangle_count(&self) -> usize {
        self.objects.iter().map(|o| o.mesh.triangles.len()).sum()
    }

    /// The files of the scene in a fixed order: `scene.toml`, the OBJ, the MTL, textures.
    pub fn files(&self) -> Vec<(String, Vec<u8>)> {
        let (obj_name, mtl_name) = (format!("{}.obj", self.name), format!("{}.mtl", self.name));
        let header = format!(
            "piaf bundled scene `{}`, written by piaf-scenegen",
            self.name
        );
        let mut obj = ObjWriter::new(&header, &mtl_name);
        for o in &self.objects {
            // The tracer's rule: an emitter's side comes from its winding alone.
            assert!(
                !self.material_of(o).is_emitter() || o.mesh.normals.is_empty(),
                "emitter {} has shading normals",
                o.name
            );
            obj.object(&o.name, &o.material, &o.mesh);
        }
        let mut files = vec![
            (
                "scene.toml".to_owned(),
                self.scene_toml(&obj_name).into_bytes(),
            ),
            (obj_name, obj.finish().into_bytes()),
            (mtl_name, write_mtl(&header, &self.materials).into_bytes()),
        ];
        files.extend(self.textures.iter().cloned());
        files
    }

    fn scene_toml(&self, obj_name: &str) -> String {
        // TOML needs a dot (or exponent) for a float; `278` would parse as an integer.
        let float = |x: f64| {
            let s = fmt_num(x);
            if s.contains('.') { s } else { s + ".0" }
        };
        let vec3 = |p: V3| format!("[{}, {}, {}]", float(p.x), float(p.y), float(p.z));
        let c = &self.camera;
        let mut s = String::new();
        writeln!(s, "name = \"{}\"", self.name).unwrap();
        writeln!(s, "description = \"{}\"", self.description).unwrap();
        writeln!(s, "objs = [\"{obj_name}\"]").unwrap();
        writeln!(s, "\n[camera]").unwrap();
        writeln!(s, "eye = {}", vec3(c.eye)).unwrap();
        writeln!(s, "target = {}", vec3(c.target)).unwrap();
        writeln!(s, "up = {}", vec3(c.up)).unwrap();
        writeln!(s, "fov_y_deg = {}", float(c.fov_y_deg)).unwrap();
        writeln!(s, "width = {}", c.width).unwrap();
        writeln!(s, "height = {}", c.height).unwrap();
        writeln!(s, "max_depth = {}", c.max_depth).unwrap();
        writeln!(s, "\n[render]").unwrap();
        writeln!(s, "spp = {}", self.spp).unwrap();
        s
    }
}

/// Builds a scene by name.
pub fn build(name: &str) -> Option<Scene> {
    match name {
        "cornell" => Some(cornell()),
        "spheres" => Some(spheres()),
        "bars" => Some(bars()),
        "water" => Some(water()),
        _ => None,
    }
}

const UP: V3 = v3(0.0, 1.0, 0.0);
const DOWN: V3 = v3(0.0, -1.0, 0.0);
const WHITE: [f64; 3] = [0.725, 0.71, 0.68];
const RED: [f64; 3] = [0.63, 0.065, 0.05];
const GREEN: [f64; 3] = [0.14, 0.45, 0.091];
const CORNELL_LIGHT: [f64; 3] = [17.0, 12.0, 4.0];

/// A plain Lambertian material.
fn diffuse(kd: [f64; 3]) -> Material {
    Material::Diffuse { kd, map: None }
}

/// A light that reflects nothing (`Kd 0 0 0`), so its look is its radiance alone.
fn emitter(ke: [f64; 3]) -> Material {
    Material::Emitter { ke, kd: [0.0; 3] }
}

/// The Cornell box camera: 35 mm focal length on a 25 mm film, i.e. 2·atan(12.5/35).
fn cornell_camera(max_depth: u32) -> Camera {
    Camera {
        eye: v3(278.0, 273.0, -800.0),
        target: v3(278.0, 273.0, 0.0),
        up: UP,
        fov_y_deg: 39.3077,
        width: 256,
        height: 256,
        max_depth,
    }
}

fn centroid(points: &[V3]) -> V3 {
    points.iter().fold(v3(0.0, 0.0, 0.0), |s, &p| s + p) * (1.0 / points.len() as f64)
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
            max_depth: 16,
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
            max_depth: 8,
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

fn ellipsoid(p: V3, c: V3, r: V3) -> f64 {
    // Inigo Quilez's ellipsoid distance approximation k0·(k0 − 1)/k1: exact on the
    // surface and close to the true distance near it, which is all the root search needs.
    let q = p - c;
    let k0 = v3(q.x / r.x, q.y / r.y, q.z / r.z).length();
    let k1 = v3(q.x / (r.x * r.x), q.y / (r.y * r.y), q.z / (r.z * r.z)).length();
    if k1 == 0.0 {
        -r.x.min(r.y).min(r.z)
    } else {
        k0 * (k0 - 1.0) / k1
    }
}

fn ball(p: V3, c: V3, r: f64) -> f64 {
    (p - c).length() - r
}

/// Polynomial smooth minimum: a union whose crease is rounded over a width of about `k`.
fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// Smooth subtraction of the solid with distance `b` from the solid with distance `a`.
fn ssub(a: f64, b: f64, k: f64) -> f64 {
    -smin(-a, b, k)
}

/// Fine clay texture: displacement (positive = outward) applied to both bust parts, so
/// their surfaces agree where they overlap in the neck.
fn skin(p: V3) -> f64 {
    0.8 * fbm(p * (1.0 / 14.0))
}

/// The neck, shared by both bust parts; `inset` shrinks it (see [`torso_sdf`]).
fn neck(p: V3, inset: f64) -> f64 {
    ellipsoid(p, v3(0.0, 178.0, 6.0), v3(35.0 - inset, 58.0, 36.0 - inset))
}

/// The approximate signed distance to the bust's torso, in bust-local coordinates (base
/// at y = −1 just under the floor, face toward −z). It includes a slightly thinner neck
/// stump up to y = 200 with a smooth fillet, so the head part's neck, which reaches down
/// into the torso, emerges from it without a visible crease.
fn torso_sdf(p: V3) -> f64 {
    let mirror = v3(p.x.abs(), p.y, p.z);
    let mut d = ellipsoid(p, v3(0.0, 30.0, 0.0), v3(125.0, 125.0, 68.0));
    d = smin(d, ball(mirror, v3(92.0, 112.0, 2.0), 42.0), 30.0);
    d = smin(
        d,
        ellipsoid(mirror, v3(38.0, 95.0, -42.0), v3(40.0, 30.0, 25.0)),
        15.0,
    );
    d = smin(d, neck(p, 4.0).max(p.y - 200.0), 22.0);
    (d - skin(p)).max(-1.0 - p.y)
}

/// The approximate signed distance to the bust's head and neck (the neck cut off at
/// y = 140, inside the torso). Face toward −z, top of the head near y = 325.
fn head_sdf(p: V3) -> f64 {
    let mirror = v3(p.x.abs(), p.y, p.z);
    let mut d = ellipsoid(p, v3(0.0, 252.0, 4.0), v3(51.0, 64.0, 58.0));
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 266.0, 14.0), v3(54.0, 56.0, 58.0)),
        10.0,
    );
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 218.0, -22.0), v3(38.0, 30.0, 34.0)),
        12.0,
    );
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 204.0, -44.0), v3(16.0, 12.0, 12.0)),
        8.0,
    );
    d = smin(
        d,
        ellipsoid(mirror, v3(27.0, 234.0, -36.0), v3(17.0, 13.0, 10.0)),
        12.0,
    );
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 266.0, -48.0), v3(36.0, 8.0, 12.0)),
        8.0,
    );
    // Eye sockets carved under the brow, with eyeballs set back inside them.
    d = ssub(d, ball(mirror, v3(20.0, 255.0, -57.0), 13.0), 5.0);
    d = smin(d, ball(mirror, v3(20.0, 253.0, -38.0), 10.0), 2.0);
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 243.0, -58.0), v3(8.0, 18.0, 11.0)),
        5.0,
    );
    d = smin(d, ball(p, v3(0.0, 232.0, -66.0), 7.0), 4.0);
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 216.0, -55.0), v3(15.0, 5.0, 7.0)),
        4.0,
    );
    d = smin(
        d,
        ellipsoid(mirror, v3(52.0, 247.0, 10.0), v3(7.0, 17.0, 11.0)),
        4.0,
    );
    d = smin(d, neck(p, 0.0), 14.0);
    // Coarser wavy "hair" on the top and back of the head; the weights ramp in over
    // 20–30 units so the displacement stays smooth.
    let hair_w = ((p.y - 258.0) / 20.0).clamp(0.0, 1.0) * ((p.z + 30.0) / 30.0).clamp(0.0, 1.0);
    let hair = 2.6 * hair_w * fbm(v3(p.x / 6.0, p.y / 11.0, p.z / 6.0));
    (d - skin(p) - hair).max(140.0 - p.y)
}

/// A star-shaped surface of `sdf` around `centre`: for each (warped) direction the
/// outermost crossing, found by stepping in from 420 units out and bisecting.
fn star_of_sdf(sdf: impl Fn(V3) -> f64, centre: V3, warp: impl Fn(V3) -> V3, n: u32) -> Mesh {
    let radius = |d: V3| {
        let f = |t: f64| sdf(centre + d * t);
        let mut outside = 420.0;
        assert!(f(outside) > 0.0);
        let inside = loop {
            // Half the distance bound: the noise makes the field steeper than 1.
            let t = outside - (0.5 * f(outside)).max(0.5);
            if t <= 0.0 {
                break 0.0;
            }
            if f(t) <= 0.0 {
                break t;
            }
            outside = t;
        };
        let (mut lo, mut hi) = (inside, outside);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if f(mid) <= 0.0 { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    };
    star_surface(n, centre, warp, radius)
}

/// The clay bust standing at `origin` and facing −z, as two overlapping closed star
/// surfaces: one star-shaped surface cannot cover both the shoulders and the neck
/// without long grazing triangles, so the torso is seen from the chest and the head from
/// its own centre (with directions concentrated on the face).
fn bust(origin: V3) -> Vec<(&'static str, Mesh)> {
    let torso = star_of_sdf(torso_sdf, v3(0.0, 70.0, 0.0), |d| d, 26);
    let head = star_of_sdf(
        head_sdf,
        v3(0.0, 245.0, 0.0),
        polar_warp(v3(0.0, 0.3, -1.0), 0.4),
        36,
    );
    [("bust_torso", torso), ("bust_head", head)]
        .into_iter()
        .map(|(name, mut m)| {
            for p in &mut m.positions {
                *p = *p + origin;
            }
            (name, m)
        })
        .collect()
}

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
    use crate::mesh::tests::{is_closed_and_consistent, signed_volume};

    fn all() -> Vec<Scene> {
        crate::SCENE_NAMES
            .iter()
            .map(|n| build(n).unwrap())
            .collect()
    }

    #[test]
    fn lights_face_down_toward_the_scene_and_have_no_normals() {
        for s in all() {
            let mut lights = 0;
            for o in &s.objects {
                if s.material_of(o).is_emitter() {
                    lights += 1;
                    assert!(o.mesh.normals.is_empty());
                    for &t in &o.mesh.triangles {
                        assert!(
                            o.mesh.face_normal(t).normalized().y < -0.5,
                            "{}/{}",
                            s.name,
                            o.name
                        );
                    }
                }
            }
            assert!(lights >= 1, "{} has no light", s.name);
        }
    }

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

    #[test]
    fn budgets_hold() {
        for s in all() {
            assert!(
                s.triangle_count() <= 30_000,
                "{}: {}",
                s.name,
                s.triangle_count()
            );
            for (name, bytes) in s.files() {
                assert!(bytes.len() <= 3 << 20, "{name}: {} bytes", bytes.len());
            }
        }
    }
}
