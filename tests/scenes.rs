//! Small analytic scenes written as OBJ + MTL + camera.json into a temporary directory,
//! for tests with a closed-form answer.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A triangle soup with one material per face group.
#[derive(Default)]
pub struct ObjBuilder {
    vertices: Vec<[f32; 3]>,
    groups: Vec<(String, Vec<[usize; 3]>)>,
    materials: Vec<String>,
}

impl ObjBuilder {
    pub fn material(&mut self, mtl: &str) -> &mut Self {
        self.materials.push(mtl.to_string());
        self
    }

    /// A quad p0 p1 p2 p3 whose winding normal points toward `toward` (a point).
    pub fn quad_facing(&mut self, material: &str, p: [[f32; 3]; 4], toward: [f32; 3]) -> &mut Self {
        let sub = |a: [f32; 3], b: [f32; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let (e1, e2) = (sub(p[1], p[0]), sub(p[2], p[0]));
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let centre = [0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k] + p[3][k]) / 4.0);
        let to = sub(toward, centre);
        let facing = n[0] * to[0] + n[1] * to[1] + n[2] * to[2] > 0.0;
        let base = self.vertices.len();
        self.vertices.extend_from_slice(&p);
        let faces = if facing {
            [[base, base + 1, base + 2], [base, base + 2, base + 3]]
        } else {
            [[base, base + 2, base + 1], [base, base + 3, base + 2]]
        };
        match self.groups.iter_mut().find(|(m, _)| m == material) {
            Some((_, f)) => f.extend_from_slice(&faces),
            None => self.groups.push((material.to_string(), faces.to_vec())),
        }
        self
    }

    /// Writes `NAME.obj`, `NAME.mtl` and `camera.json` into `dir`; returns the OBJ path.
    pub fn write(&self, dir: &Path, name: &str, camera_json: &str) -> PathBuf {
        let mut obj = format!("mtllib {name}.mtl\n");
        for v in &self.vertices {
            let _ = writeln!(obj, "v {} {} {}", v[0], v[1], v[2]);
        }
        for (m, faces) in &self.groups {
            let _ = writeln!(obj, "usemtl {m}");
            for f in faces {
                let _ = writeln!(obj, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
            }
        }
        std::fs::write(dir.join(format!("{name}.obj")), obj).unwrap();
        std::fs::write(dir.join(format!("{name}.mtl")), self.materials.join("\n")).unwrap();
        std::fs::write(dir.join("camera.json"), camera_json).unwrap();
        dir.join(format!("{name}.obj"))
    }
}

/// A closed cube [-1, 1]³ whose faces all face inward, each emitting `le` and reflecting
/// with albedo `albedo`; the camera sits at the centre.
pub fn furnace(dir: &Path, albedo: f32, le: f32, size_px: u32) -> PathBuf {
    let mut b = ObjBuilder::default();
    b.material(&format!(
        "newmtl wall\nKd {albedo} {albedo} {albedo}\nKe {le} {le} {le}\n"
    ));
    let c = [0.0; 3];
    for axis in 0..3 {
        for s in [-1.0f32, 1.0] {
            let corner = |a: f32, b: f32| {
                let mut p = [0.0; 3];
                p[axis] = s;
                p[(axis + 1) % 3] = a;
                p[(axis + 2) % 3] = b;
                p
            };
            b.quad_facing(
                "wall",
                [
                    corner(-1.0, -1.0),
                    corner(1.0, -1.0),
                    corner(1.0, 1.0),
                    corner(-1.0, 1.0),
                ],
                c,
            );
        }
    }
    let camera = format!(
        r#"{{"eye": [0, 0, 0], "target": [0, 0, -1], "up": [0, 1, 0], "fov_y_deg": 90, "width": {size_px}, "height": {size_px}, "max_depth": 64}}"#
    );
    b.write(dir, "furnace", &camera)
}

/// A diffuse plane y = 0 of albedo `albedo`, under a square light of side `side` at
/// height `height` facing down with radiance `le`; the camera looks down at the plane.
pub fn plane_under_light(
    dir: &Path,
    albedo: f32,
    le: f32,
    side: f32,
    height: f32,
    size_px: u32,
) -> PathBuf {
    let mut b = ObjBuilder::default();
    b.material(&format!("newmtl floor\nKd {albedo} {albedo} {albedo}\n"));
    b.material(&format!("newmtl light\nKd 0 0 0\nKe {le} {le} {le}\n"));
    let r = 20.0;
    b.quad_facing(
        "floor",
        [[-r, 0.0, -r], [r, 0.0, -r], [r, 0.0, r], [-r, 0.0, r]],
        [0.0, 1.0, 0.0],
    );
    let h = side / 2.0;
    b.quad_facing(
        "light",
        [
            [-h, height, -h],
            [h, height, -h],
            [h, height, h],
            [-h, height, h],
        ],
        [0.0, 0.0, 0.0],
    );
    let camera = format!(
        r#"{{"eye": [0, 0.5, 2.5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 60, "width": {size_px}, "height": {size_px}, "max_depth": 2}}"#
    );
    b.write(dir, "plane", &camera)
}

/// Form factor from a point on the plane y = 0 (normal up) to the parallel rectangle
/// [x1, x2] × [z1, z2] at height c (the corner formula, summed with signs).
pub fn form_factor_to_parallel_rectangle(x1: f64, x2: f64, z1: f64, z2: f64, c: f64) -> f64 {
    let corner = |x: f64, y: f64| {
        let (ax, ay) = ((x * x + c * c).sqrt(), (y * y + c * c).sqrt());
        (x / ax * (y / ax).atan() + y / ay * (x / ay).atan()) / (2.0 * std::f64::consts::PI)
    };
    corner(x2, z2) - corner(x1, z2) - corner(x2, z1) + corner(x1, z1)
}
