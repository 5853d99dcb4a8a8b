//! What the scenes share: the `Scene` they are built as and its serialisation into
//! `scene.toml`, one OBJ, one MTL and any textures, and the helpers every scene uses.

use std::fmt::Write;

use crate::math::{V3, v3};
use crate::mesh::Mesh;
use crate::obj::{Material, ObjWriter, fmt_num, write_mtl};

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
    /// `None` leaves the path length to the tracer's default (the stability scenes, as
    /// their `camera.json` did before scenegen wrote them).
    pub max_depth: Option<u32>,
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
    /// The `[render]` default; `None` writes no `[render]` table.
    pub spp: Option<u32>,
    /// Bundled scenes are committed under `scenes/`; the others (the stability scenes)
    /// are written wherever their caller asks. Only the files' header comment differs.
    pub bundled: bool,
    /// Materials in MTL order.
    pub materials: Vec<(String, Material)>,
    /// Objects in OBJ order.
    pub objects: Vec<Object>,
    /// Texture files (name, PNG bytes), referenced by `map_Kd`.
    pub textures: Vec<(String, Vec<u8>)>,
}

impl Scene {
    pub(super) fn new(
        name: &'static str,
        description: &'static str,
        camera: Camera,
        spp: u32,
    ) -> Scene {
        Scene {
            name,
            description,
            camera,
            spp: Some(spp),
            bundled: true,
            materials: Vec::new(),
            objects: Vec::new(),
            textures: Vec::new(),
        }
    }

    pub(super) fn material(&mut self, name: &str, m: Material) {
        assert!(
            self.materials.iter().all(|(n, _)| n != name),
            "duplicate {name}"
        );
        self.materials.push((name.to_owned(), m));
    }

    pub(super) fn object(&mut self, name: &str, material: &str, mesh: Mesh) {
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
        let kind = if self.bundled {
            "bundled scene"
        } else {
            "test scene"
        };
        let header = format!("piaf {kind} `{}`, written by piaf-scenegen", self.name);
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

    pub(super) fn scene_toml(&self, obj_name: &str) -> String {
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
        if let Some(max_depth) = c.max_depth {
            writeln!(s, "max_depth = {max_depth}").unwrap();
        }
        if let Some(spp) = self.spp {
            writeln!(s, "\n[render]").unwrap();
            writeln!(s, "spp = {spp}").unwrap();
        }
        s
    }
}

pub(super) const UP: V3 = v3(0.0, 1.0, 0.0);
pub(super) const DOWN: V3 = v3(0.0, -1.0, 0.0);

/// A plain Lambertian material.
pub(super) fn diffuse(kd: [f64; 3]) -> Material {
    Material::Diffuse { kd, map: None }
}

/// A light that reflects nothing (`Kd 0 0 0`), so its look is its radiance alone.
pub(super) fn emitter(ke: [f64; 3]) -> Material {
    Material::Emitter { ke, kd: [0.0; 3] }
}

pub(super) fn centroid(points: &[V3]) -> V3 {
    points.iter().fold(v3(0.0, 0.0, 0.0), |s, &p| s + p) * (1.0 / points.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all() -> Vec<Scene> {
        crate::SCENE_NAMES
            .iter()
            .map(|n| crate::build(n).unwrap())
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
