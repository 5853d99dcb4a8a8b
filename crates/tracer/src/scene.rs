//! Loading a scene: `scene.toml` or an OBJ plus `camera.json`, the OBJ/MTL files through
//! tobj, PNG textures, the MTL mapping of `docs/conventions.md`, the BVH (obvhs) and the
//! light distribution. Also ray queries against the loaded triangles.
//!
//! This module never renders; it turns files into a `Scene` or a `SceneError` that names
//! the file and the problem.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use glam::{Vec2, Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::rt_triangle::RtTriangle;
use serde::Deserialize;
use sha2::{Digest, Sha256};

use crate::bsdf::Bsdf;
use crate::camera::{Camera, CameraSpec};
use crate::texture::Texture;

/// A scene file could not be loaded.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct SceneError {
    pub path: PathBuf,
    pub problem: String,
}

fn scene_error(path: &Path, problem: impl Into<String>) -> SceneError {
    SceneError {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// `scene.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// OBJ files, relative to the scene file.
    pub objs: Vec<String>,
    pub camera: CameraSpec,
    #[serde(default)]
    pub render: RenderDefaults,
}

/// `[render]` in `scene.toml`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderDefaults {
    pub spp: Option<u32>,
}

/// What a surface is made of (the MTL mapping).
#[derive(Debug, Clone, PartialEq)]
pub enum MaterialKind {
    Diffuse { kd: Vec3, texture: Option<usize> },
    Conductor { ks: Vec3, alpha: f32 },
    Mirror { ks: Vec3 },
    Dielectric { eta: f32 },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    pub kind: MaterialKind,
    /// Emitted radiance (`Ke`); non-zero makes the triangle a one-sided area light.
    pub emission: Vec3,
}

impl Material {
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
}

/// Per-triangle data, stored in BVH order.
#[derive(Debug, Clone)]
pub(crate) struct TriangleData {
    pub p: [Vec3; 3],
    /// Unit geometric normal from the counter-clockwise winding.
    pub ng: Vec3,
    pub area: f32,
    pub normals: Option<[Vec3; 3]>,
    pub uvs: Option<[Vec2; 3]>,
    pub material: u32,
}

/// A ray's closest hit.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub t: f32,
    pub p: Vec3,
    /// Geometric normal of the winding (not flipped toward the ray).
    pub ng: Vec3,
    /// Interpolated shading normal, on the same side as `ng` (= `ng` without `vn`).
    pub ns: Vec3,
    pub uv: Vec2,
    pub triangle: u32,
}

/// Emitter triangles to choose from, with their cumulative selection probabilities and
/// the area pdf of the points this strategy samples on each scene triangle.
#[derive(Debug, Clone)]
pub(crate) struct LightStrategy {
    pub triangles: Vec<u32>,
    pub cdf: Vec<f32>,
}

/// The emitters, for the two ways of next event estimation.
#[derive(Debug, Clone)]
pub(crate) struct Lights {
    /// One emitter triangle of the scene by power (luminance of Ke × area).
    pub by_power: LightStrategy,
    /// Area pdf of `by_power` on each scene triangle (0 for non-emitters).
    pub pdf_area: Vec<f32>,
    /// One strategy per light (the triangles of one emissive material), by power within.
    pub groups: Vec<LightStrategy>,
    /// Area pdf of its group's strategy on each scene triangle (0 for non-emitters).
    pub pdf_area_in_group: Vec<f32>,
}

/// A loaded scene, ready to trace.
pub struct Scene {
    pub name: String,
    /// `sha256:<hex>` of every input file, in load order.
    pub content_hash: String,
    pub camera: CameraSpec,
    pub default_spp: Option<u32>,
    /// Warnings found while loading (unused MTL statements, dropped triangles, …).
    pub warnings: Vec<String>,
    pub materials: Vec<Material>,
    pub(crate) textures: Vec<Texture>,
    pub(crate) bvh: CwBvh,
    pub(crate) rt: Vec<RtTriangle>,
    pub(crate) triangles: Vec<TriangleData>,
    pub(crate) lights: Lights,
    /// Ray origins are offset by this much (scales with the scene's extent).
    pub(crate) epsilon: f32,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("name", &self.name)
            .field("triangles", &self.triangles.len())
            .field("lights", &self.lights.by_power.triangles.len())
            .finish_non_exhaustive()
    }
}

struct Hasher(Sha256);

impl Hasher {
    fn add(&mut self, name: &str, bytes: &[u8]) {
        self.0.update((name.len() as u64).to_le_bytes());
        self.0.update(name.as_bytes());
        self.0.update((bytes.len() as u64).to_le_bytes());
        self.0.update(bytes);
    }

    fn finish(self) -> String {
        let digest = self.0.finalize();
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

/// Reads a scene input, which must be a regular file (or a link to one): a scene may
/// name any path, and `/dev/zero` or a FIFO would be read without end.
fn read(path: &Path) -> Result<Vec<u8>, SceneError> {
    let meta =
        std::fs::metadata(path).map_err(|e| scene_error(path, format!("cannot read: {e}")))?;
    if !meta.is_file() {
        return Err(scene_error(
            path,
            "cannot read: not a regular file (a folder, device or pipe)",
        ));
    }
    std::fs::read(path).map_err(|e| scene_error(path, format!("cannot read: {e}")))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
}

impl Scene {
    /// Loads `scene.toml` and the OBJ files it names.
    pub fn from_scene_file(path: &Path) -> Result<Scene, SceneError> {
        let bytes = read(path)?;
        let text =
            String::from_utf8(bytes.clone()).map_err(|_| scene_error(path, "is not UTF-8 text"))?;
        let file: SceneFile = toml::from_str(&text)
            .map_err(|e| scene_error(path, format!("invalid scene file: {e}")))?;
        if file.objs.is_empty() {
            return Err(scene_error(path, "`objs` names no OBJ file"));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let objs: Vec<PathBuf> = file.objs.iter().map(|o| dir.join(o)).collect();
        let mut hasher = Hasher(Sha256::new());
        hasher.add(&file_name(path), &bytes);
        Camera::new(&file.camera).map_err(|e| scene_error(path, format!("camera: {e}")))?;
        Self::build(file.name, &objs, file.camera, file.render.spp, hasher)
    }

    /// Loads one OBJ file with a `camera.json`.
    pub fn from_obj(obj: &Path, camera_json: &Path) -> Result<Scene, SceneError> {
        let bytes = read(camera_json)?;
        let camera: CameraSpec = serde_json::from_slice(&bytes)
            .map_err(|e| scene_error(camera_json, format!("invalid camera file: {e}")))?;
        Camera::new(&camera).map_err(|e| scene_error(camera_json, format!("camera: {e}")))?;
        let mut hasher = Hasher(Sha256::new());
        hasher.add(&file_name(camera_json), &bytes);
        let name = obj
            .file_stem()
            .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        Self::build(name, &[obj.to_path_buf()], camera, None, hasher)
    }

    fn build(
        name: String,
        objs: &[PathBuf],
        camera: CameraSpec,
        default_spp: Option<u32>,
        mut hasher: Hasher,
    ) -> Result<Scene, SceneError> {
        let mut warnings = Vec::new();
        let mut materials: Vec<Material> = Vec::new();
        let mut textures: Vec<Texture> = Vec::new();
        let mut texture_ids: BTreeMap<PathBuf, usize> = BTreeMap::new();
        let mut triangles: Vec<TriangleData> = Vec::new();
        let mut dropped = 0usize;

        for obj in objs {
            let obj_bytes = read(obj)?;
            hasher.add(&file_name(obj), &obj_bytes);
            let obj_dir = obj.parent().unwrap_or(Path::new("."));
            let obj_text = String::from_utf8_lossy(&obj_bytes);
            let mtl_files: Vec<PathBuf> = obj_text
                .lines()
                .filter_map(|l| l.trim().strip_prefix("mtllib "))
                .flat_map(|names| {
                    names
                        .split_whitespace()
                        .map(|n| obj_dir.join(n))
                        .collect::<Vec<_>>()
                })
                .collect();
            // Kept to name the line of a refused MTL value (tobj gives no line numbers).
            let mut mtl_texts: Vec<(PathBuf, String)> = Vec::new();
            for mtl in &mtl_files {
                let mtl_bytes = read(mtl)?;
                hasher.add(&file_name(mtl), &mtl_bytes);
                let text = String::from_utf8_lossy(&mtl_bytes).into_owned();
                warn_unused_statements(mtl, &text, &mut warnings);
                if let Err((line, problem)) = mtl_for_tobj(&text) {
                    return Err(scene_error(mtl, format!("line {line}: {problem}")));
                }
                mtl_texts.push((mtl.clone(), text));
            }
            let options = tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            };
            // From the bytes already read, and the MTL files through `read` as well: tobj
            // opening the paths itself would read whatever its parse of `mtllib` names,
            // devices included.
            let (models, obj_materials) =
                tobj::load_obj_buf(&mut &obj_bytes[..], &options, |name| {
                    let bytes =
                        read(&obj_dir.join(name)).map_err(|_| tobj::LoadError::ReadError)?;
                    let text = mtl_for_tobj(&String::from_utf8_lossy(&bytes))
                        .map_err(|_| tobj::LoadError::MaterialParseError)?;
                    tobj::load_mtl_buf(&mut text.as_bytes())
                })
                .map_err(|e| scene_error(obj, format!("invalid OBJ: {e}")))?;
            let obj_materials = match obj_materials {
                Ok(m) => m,
                Err(e) => {
                    let mtl = mtl_files.first().cloned().unwrap_or_else(|| obj.clone());
                    return Err(scene_error(&mtl, format!("cannot load the MTL file: {e}")));
                }
            };
            let material_base = materials.len() as u32;
            let mtl_dir = mtl_files
                .first()
                .and_then(|m| m.parent())
                .unwrap_or(obj_dir)
                .to_path_buf();
            for m in &obj_materials {
                let texture = match &m.diffuse_texture {
                    None => None,
                    Some(t) => {
                        // tobj keeps any options text; the file name is the last word.
                        let file = t.split_whitespace().last().unwrap_or(t);
                        let path = mtl_dir.join(file);
                        if let Some(&id) = texture_ids.get(&path) {
                            Some(id)
                        } else {
                            let bytes = read(&path)?;
                            hasher.add(&file_name(&path), &bytes);
                            textures.push(
                                Texture::from_png(&bytes).map_err(|e| scene_error(&path, e))?,
                            );
                            texture_ids.insert(path, textures.len() - 1);
                            Some(textures.len() - 1)
                        }
                    }
                };
                let mtl_path = mtl_files.first().unwrap_or(obj);
                materials.push(map_material(
                    m,
                    texture,
                    mtl_path,
                    &mtl_texts,
                    &mut warnings,
                )?);
            }
            let mut default_material = None;
            for model in &models {
                let mesh = &model.mesh;
                let material = match mesh.material_id {
                    Some(id) if id < obj_materials.len() => material_base + id as u32,
                    _ => *default_material.get_or_insert_with(|| {
                        warnings.push(format!(
                            "{}: object {:?} has no material; using grey diffuse Kd 0.5",
                            obj.display(),
                            model.name
                        ));
                        materials.push(Material {
                            name: "default".into(),
                            kind: MaterialKind::Diffuse {
                                kd: Vec3::splat(0.5),
                                texture: None,
                            },
                            emission: Vec3::ZERO,
                        });
                        materials.len() as u32 - 1
                    }),
                };
                let n_vertices = mesh.positions.len() / 3;
                let vertex = |i: u32| -> Result<Vec3, SceneError> {
                    let i = i as usize;
                    if i >= n_vertices {
                        return Err(scene_error(
                            obj,
                            format!(
                                "object {:?}: vertex index {} out of range",
                                model.name,
                                i + 1
                            ),
                        ));
                    }
                    let v = Vec3::new(
                        mesh.positions[3 * i],
                        mesh.positions[3 * i + 1],
                        mesh.positions[3 * i + 2],
                    );
                    if !v.is_finite() {
                        return Err(scene_error(
                            obj,
                            format!(
                                "object {:?}: vertex {} is not finite: {v}",
                                model.name,
                                i + 1
                            ),
                        ));
                    }
                    if v.abs().max_element() > MAX_COORDINATE {
                        return Err(scene_error(
                            obj,
                            format!(
                                "object {:?}: vertex {} is {v}: coordinates must lie within ±{MAX_COORDINATE:e} (larger ones overflow areas and distances)",
                                model.name,
                                i + 1
                            ),
                        ));
                    }
                    Ok(v)
                };
                let has_normals = mesh.normals.len() == mesh.positions.len();
                let has_uvs = mesh.texcoords.len() / 2 == n_vertices;
                for face in mesh.indices.chunks_exact(3) {
                    let p = [vertex(face[0])?, vertex(face[1])?, vertex(face[2])?];
                    let cross = (p[1] - p[0]).cross(p[2] - p[0]);
                    let area = 0.5 * cross.length();
                    if !(area.is_finite() && area > 0.0) {
                        dropped += 1;
                        continue;
                    }
                    let ng = cross.normalize();
                    let normals = if has_normals && !materials[material as usize].is_emissive() {
                        let n = |i: u32| {
                            let i = i as usize;
                            Vec3::new(
                                mesh.normals[3 * i],
                                mesh.normals[3 * i + 1],
                                mesh.normals[3 * i + 2],
                            )
                            .normalize_or_zero()
                        };
                        let ns = [n(face[0]), n(face[1]), n(face[2])];
                        ns.iter()
                            .all(|n| n.is_finite() && *n != Vec3::ZERO)
                            .then_some(ns)
                    } else {
                        None
                    };
                    let uvs = has_uvs.then(|| {
                        let t = |i: u32| {
                            Vec2::new(
                                mesh.texcoords[2 * i as usize],
                                mesh.texcoords[2 * i as usize + 1],
                            )
                        };
                        [t(face[0]), t(face[1]), t(face[2])]
                    });
                    triangles.push(TriangleData {
                        p,
                        ng,
                        area,
                        normals,
                        uvs,
                        material,
                    });
                }
            }
        }
        if dropped > 0 {
            warnings.push(format!(
                "{}: dropped {dropped} degenerate (zero-area) triangles",
                objs.iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        let first = objs.first().map_or(Path::new("."), |p| p.as_path());
        if triangles.is_empty() {
            return Err(scene_error(first, "the scene has no triangles"));
        }
        if triangles.len() > u32::MAX as usize / 2 {
            return Err(scene_error(
                first,
                format!("{} triangles is more than piaf supports", triangles.len()),
            ));
        }

        // BVH; then store the triangles in BVH order so a hit's id indexes them directly.
        let tris: Vec<obvhs::triangle::Triangle> = triangles
            .iter()
            .map(|t| obvhs::triangle::Triangle {
                v0: t.p[0].into(),
                v1: t.p[1].into(),
                v2: t.p[2].into(),
            })
            .collect();
        let mut build_time = Duration::ZERO;
        let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(
            &tris,
            BvhBuildParams::medium_build(),
            &mut build_time,
        );
        let triangles: Vec<TriangleData> = bvh
            .primitive_indices
            .iter()
            .map(|&i| triangles[i as usize].clone())
            .collect();
        let rt: Vec<RtTriangle> = triangles
            .iter()
            .map(|t| RtTriangle::new(t.p[0].into(), t.p[1].into(), t.p[2].into()))
            .collect();

        let lights = build_lights(&triangles, &materials);
        if lights.by_power.triangles.is_empty() {
            return Err(scene_error(
                first,
                "the scene has no emissive triangles (`Ke` in the MTL): nothing would be lit",
            ));
        }
        let extent = triangles
            .iter()
            .flat_map(|t| t.p)
            .fold(0.0f32, |m, p| m.max(p.abs().max_element()));
        let mut scene = Scene {
            name,
            content_hash: hasher.finish(),
            camera,
            default_spp,
            warnings,
            materials,
            textures,
            bvh,
            rt,
            triangles,
            lights,
            epsilon: 1e-5 * (1.0 + extent),
        };
        if let Some(w) = scene.camera_probe() {
            scene.warnings.push(w);
        }
        Ok(scene)
    }

    /// A warning if the camera looks wrong: it sees nothing, or most of its rays hit the
    /// back of a surface (a camera inside an object whose faces point outward). A
    /// camera inside a closed room that faces inward is fine, so this only warns.
    fn camera_probe(&self) -> Option<String> {
        let camera = Camera::new(&self.camera).ok()?;
        let n = 16;
        let (mut hits, mut back) = (0, 0);
        for j in 0..n {
            for i in 0..n {
                let x = (i as f32 + 0.5) / n as f32 * self.camera.width as f32;
                let y = (j as f32 + 0.5) / n as f32 * self.camera.height as f32;
                let dir = camera.direction(x, y);
                if let Some(hit) = self.intersect(camera.eye, dir, f32::INFINITY) {
                    hits += 1;
                    back += (hit.ng.dot(dir) > 0.0) as u32;
                }
            }
        }
        if hits == 0 {
            Some(format!(
                "no camera ray of a {n} × {n} probe hits anything: the image will show only what the camera sees of lights directly (is the camera pointed at the scene?)"
            ))
        } else if back * 2 > n * n {
            Some(format!(
                "{:.0} % of the camera's rays hit the back of a surface: is the camera inside an object?",
                100.0 * back as f64 / (n * n) as f64
            ))
        } else {
            None
        }
    }

    pub fn n_triangles(&self) -> usize {
        self.triangles.len()
    }

    /// Bytes the loaded scene holds (texels, triangles, BVH, light tables): what a render
    /// needs besides [`crate::RenderSettings::memory_estimate`], which knows no scene.
    pub fn memory_bytes(&self) -> u64 {
        let textures: u64 = self.textures.iter().map(Texture::memory_bytes).sum();
        let triangles = self.triangles.len() as u64
            * (std::mem::size_of::<TriangleData>() + std::mem::size_of::<RtTriangle>()) as u64;
        let bvh = (std::mem::size_of_val(self.bvh.nodes.as_slice())
            + std::mem::size_of_val(self.bvh.primitive_indices.as_slice()))
            as u64;
        let lights = (self.lights.pdf_area.len() + self.lights.pdf_area_in_group.len()) as u64 * 4
            + self.lights.by_power.triangles.len() as u64 * 8;
        textures + triangles + bvh + lights
    }

    /// Closest hit along `origin + t·dir`, t in (0, tmax).
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tmax: f32) -> Option<Hit> {
        let ray = Ray::new(Vec3A::from(origin), traversal_direction(dir), 0.0, tmax);
        let mut hit = RayHit::none();
        if !self
            .bvh
            .ray_traverse(ray, &mut hit, |r, id| self.rt[id].intersect(r))
        {
            return None;
        }
        let id = hit.primitive_id as usize;
        let tri = &self.triangles[id];
        let bary = self.rt[id].compute_barycentric(&ray);
        let (u, v) = (bary.x, bary.y);
        let w = 1.0 - u - v;
        let p = origin + dir * hit.t;
        let ns = match tri.normals {
            Some(n) => {
                let ns = (w * n[0] + u * n[1] + v * n[2]).normalize_or_zero();
                if ns == Vec3::ZERO || !ns.is_finite() {
                    tri.ng
                } else {
                    ns
                }
            }
            None => tri.ng,
        };
        let uv = tri
            .uvs
            .map_or(Vec2::ZERO, |t| w * t[0] + u * t[1] + v * t[2]);
        Some(Hit {
            t: hit.t,
            p,
            ng: tri.ng,
            ns,
            uv,
            triangle: id as u32,
        })
    }

    /// Whether anything blocks the open segment from `origin` along `dir` up to `dist`.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, dist: f32) -> bool {
        let ray = Ray::new(Vec3A::from(origin), traversal_direction(dir), 0.0, dist);
        !self
            .bvh
            .ray_traverse_miss(ray, |r, id| self.rt[id].intersect(r))
    }

    pub(crate) fn material_of(&self, triangle: u32) -> &Material {
        &self.materials[self.triangles[triangle as usize].material as usize]
    }

    /// The surface model at a hit, with its texture looked up.
    pub(crate) fn bsdf_at(&self, hit: &Hit) -> Bsdf {
        match self.material_of(hit.triangle).kind {
            MaterialKind::Diffuse { kd, texture } => Bsdf::Diffuse {
                albedo: texture.map_or(kd, |t| self.textures[t].sample(hit.uv)),
            },
            MaterialKind::Conductor { ks, alpha } => Bsdf::Conductor { ks, alpha },
            MaterialKind::Mirror { ks } => Bsdf::Mirror { ks },
            MaterialKind::Dielectric { eta } => Bsdf::Dielectric { eta },
        }
    }
}

/// obvhs's node test misses flat (zero-thickness) boxes for rays with an exactly zero
/// direction component, e.g. a ray straight down onto a floor. A nudge far below float
/// resolution of any real direction avoids that and changes no hit distance measurably.
fn traversal_direction(dir: Vec3) -> Vec3A {
    let nudge = |c: f32| if c == 0.0 { 1e-20 } else { c };
    Vec3A::new(nudge(dir.x), nudge(dir.y), nudge(dir.z))
}

/// The MTL text as tobj 4.0.5 can parse it without panicking: its colour statements
/// (`Ka`, `Kd`, `Ks`, `Ke`) unwrap three numbers, so one with fewer panicked (found by
/// the scene fuzzer). The MTL format lets a colour be one number, a grey (g and b equal
/// to r): that form is written out as three; two numbers, or none, is an error with the
/// (1-based) line. Line numbers are kept.
fn mtl_for_tobj(text: &str) -> Result<String, (usize, String)> {
    let mut out = String::with_capacity(text.len() + 16);
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) => {
                let numbers: Vec<&str> = words.take(3).collect();
                match numbers[..] {
                    [_, _, _] => out.push_str(line),
                    [grey] => out.push_str(&format!("{key} {grey} {grey} {grey}")),
                    _ => {
                        return Err((
                            n + 1,
                            format!(
                                "`{}` must give three numbers (r g b) or one (a grey)",
                                line.trim()
                            ),
                        ));
                    }
                }
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    Ok(out)
}

const USED_STATEMENTS: [&str; 9] = [
    "newmtl", "Kd", "Ks", "Ke", "Ni", "Pm", "Pr", "illum", "map_Kd",
];

/// One warning per MTL statement that piaf does not use.
fn warn_unused_statements(mtl: &Path, text: &str, warnings: &mut Vec<String>) {
    let mut seen: Vec<&str> = Vec::new();
    for line in text.lines() {
        let Some(word) = line.split_whitespace().next() else {
            continue;
        };
        if word.starts_with('#') || USED_STATEMENTS.contains(&word) || seen.contains(&word) {
            continue;
        }
        seen.push(word);
        warnings.push(format!(
            "{}: MTL statement `{word}` is not used by piaf; ignored",
            mtl.display()
        ));
    }
}

/// The largest emitted radiance (`Ke`, per channel) a scene may hold. Each cluster sums
/// up to 2^31 − 1 samples in f32 (at most 3.4e38), and a sample's radiance is Ke times
/// path throughput and light-sampling factors: 1e9 leaves those factors 10^20 of room.
/// Far above any real scene's (the bundled ones use at most 4800).
pub const MAX_EMISSION: f32 = 1e9;

/// The largest scene coordinate (vertices, camera eye and target) accepted: squares and
/// sums of differences of coordinates up to 1e18 stay finite in f32 (up to 3.4e38).
pub const MAX_COORDINATE: f32 = 1e18;

/// The largest index of refraction (`Ni`) accepted.
pub const MAX_ETA: f32 = 100.0;

/// The line (1-based) of `keyword`'s statement for `material`, and the MTL file that
/// defines it: the last such statement in the material's block (the one tobj keeps), or
/// the `newmtl` line if the statement is not found.
fn mtl_line<'a>(
    mtls: &'a [(PathBuf, String)],
    material: &str,
    keyword: &str,
) -> Option<(&'a Path, usize)> {
    for (path, text) in mtls {
        let mut found = None;
        let mut inside = false;
        for (n, line) in text.lines().enumerate() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("newmtl") => {
                    let name = line.trim_start()["newmtl".len()..].trim();
                    inside = name == material;
                    if inside && found.is_none() {
                        found = Some(n + 1);
                    }
                }
                Some(word) if inside && word == keyword => found = Some(n + 1),
                _ => {}
            }
        }
        if let Some(n) = found {
            return Some((path, n));
        }
    }
    None
}

fn map_material(
    m: &tobj::Material,
    texture: Option<usize>,
    mtl: &Path,
    mtl_texts: &[(PathBuf, String)],
    warnings: &mut Vec<String>,
) -> Result<Material, SceneError> {
    // A refused value: the MTL file and line of its statement, and the material.
    let refuse = |keyword: &str, problem: String| match mtl_line(mtl_texts, &m.name, keyword) {
        Some((path, line)) => scene_error(
            path,
            format!("line {line}: material {:?}: {problem}", m.name),
        ),
        None => scene_error(mtl, format!("material {:?}: {problem}", m.name)),
    };
    let v3 = |c: Option<[f32; 3]>| c.map_or(Vec3::ZERO, Vec3::from_array);
    let param = |key: &str| -> Result<Option<f32>, SceneError> {
        match m.unknown_param.get(key) {
            None => Ok(None),
            Some(text) => text
                .trim()
                .parse::<f32>()
                .map(Some)
                .map_err(|_| refuse(key, format!("`{key} {text}` is not a number"))),
        }
    };
    // Every number piaf uses, against its range; NaN fails every range test (`!(..)`),
    // which clamping would have kept.
    let in_range = |key: &str, v: f32, lo: f32, hi: f32, what: &str| {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(refuse(key, format!("{key} {v} must be {what}")))
        }
    };
    let emission = v3(m.emissive);
    let (kd, ks) = (v3(m.diffuse), v3(m.specular));
    for (key, c, hi, what) in [
        ("Kd", kd, 1.0, "reflectances in 0..=1"),
        ("Ks", ks, 1.0, "reflectances in 0..=1"),
        (
            "Ke",
            emission,
            MAX_EMISSION,
            "finite and in 0..=1e9 (larger radiance overflows the f32 cluster sums)",
        ),
    ] {
        if !(c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= hi) {
            return Err(refuse(key, format!("{key} {c} must be {what}")));
        }
    }
    let metallic = match param("Pm")? {
        Some(v) => in_range("Pm", v, 0.0, 1.0, "in 0..=1")?,
        None => 0.0,
    };
    let roughness = match param("Pr")? {
        Some(v) => Some(in_range("Pr", v, 0.0, 1.0, "in 0..=1")?),
        None => None,
    };
    let kind = if emission.max_element() > 0.0 {
        MaterialKind::Diffuse { kd, texture }
    } else if m.illumination_model == Some(7) {
        let eta = m.optical_density.unwrap_or_else(|| {
            warnings.push(format!(
                "{}: material {:?} (illum 7) has no Ni; using 1.5",
                mtl.display(),
                m.name
            ));
            1.5
        });
        if !(eta.is_finite() && eta > 0.0 && eta <= MAX_ETA) {
            return Err(refuse(
                "Ni",
                format!("Ni {eta} must be positive and at most {MAX_ETA}"),
            ));
        }
        MaterialKind::Dielectric { eta }
    } else if m.illumination_model == Some(5) {
        MaterialKind::Mirror { ks }
    } else if metallic >= 0.5 {
        let r = roughness.unwrap_or_else(|| {
            warnings.push(format!(
                "{}: material {:?} (Pm 1) has no Pr; using 0.5",
                mtl.display(),
                m.name
            ));
            0.5
        });
        // α = r²; a floor keeps GGX finite (below it the surface is a mirror in all but name).
        MaterialKind::Conductor {
            ks,
            alpha: (r * r).clamp(1e-3, 1.0),
        }
    } else {
        MaterialKind::Diffuse { kd, texture }
    };
    Ok(Material {
        name: m.name.clone(),
        kind,
        emission,
    })
}

fn build_lights(triangles: &[TriangleData], materials: &[Material]) -> Lights {
    let power = |t: &TriangleData| {
        let e = materials[t.material as usize].emission;
        piaf_format::luminance(e.to_array()).max(1e-3 * e.max_element()) as f64 * t.area as f64
    };
    // Builds a strategy over `ids` by power; writes each triangle's area pdf to `pdf_area`.
    let strategy = |ids: Vec<u32>, pdf_area: &mut [f32]| {
        let total: f64 = ids.iter().map(|&i| power(&triangles[i as usize])).sum();
        let mut acc = 0.0f64;
        let mut cdf = Vec::with_capacity(ids.len());
        for &i in &ids {
            let p = power(&triangles[i as usize]);
            acc += p;
            cdf.push((acc / total) as f32);
            pdf_area[i as usize] = (p / total) as f32 / triangles[i as usize].area;
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        LightStrategy {
            triangles: ids,
            cdf,
        }
    };
    let emitters: Vec<u32> = (0..triangles.len() as u32)
        .filter(|&i| power(&triangles[i as usize]) > 0.0)
        .collect();
    let mut pdf_area = vec![0.0; triangles.len()];
    let by_power = strategy(emitters.clone(), &mut pdf_area);
    let mut by_material: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for &i in &emitters {
        by_material
            .entry(triangles[i as usize].material)
            .or_default()
            .push(i);
    }
    let mut pdf_area_in_group = vec![0.0; triangles.len()];
    let groups = by_material
        .into_values()
        .map(|ids| strategy(ids, &mut pdf_area_in_group))
        .collect();
    Lights {
        by_power,
        pdf_area,
        groups,
        pdf_area_in_group,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 14: the memory estimate ignored textures; `memory_bytes` counts their texels.
    #[test]
    fn the_scene_memory_counts_textures() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let obj = "mtllib m.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -0.2 2 -0.2\nv 0.2 2 -0.2\nv 0.2 2 0.2\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl floor\nf 1/1 2/2 3/3\nusemtl light\nf 4 6 5\n";
        std::fs::write(d.join("a.obj"), obj).unwrap();
        std::fs::write(d.join("camera.json"), r#"{"eye": [0, 1, -3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y_deg": 45, "width": 4, "height": 4}"#).unwrap();
        let load = |mtl: &str| {
            std::fs::write(d.join("m.mtl"), mtl).unwrap();
            Scene::from_obj(&d.join("a.obj"), &d.join("camera.json")).unwrap()
        };
        let light = "newmtl light\nKe 10 10 10\n";
        let plain = load(&format!("newmtl floor\nKd 0.5 0.5 0.5\n{light}"));
        let mut png = std::io::Cursor::new(Vec::new());
        image::GrayImage::new(512, 256)
            .write_to(&mut png, image::ImageFormat::Png)
            .unwrap();
        std::fs::write(d.join("t.png"), png.into_inner()).unwrap();
        let textured = load(&format!("newmtl floor\nKd 1 1 1\nmap_Kd t.png\n{light}"));
        let texels = 512 * 256 * std::mem::size_of::<Vec3>() as u64;
        assert!(
            plain.memory_bytes() < texels / 100,
            "{}",
            plain.memory_bytes()
        );
        assert!(textured.memory_bytes() >= texels);
    }

    /// tobj panicked on a colour of fewer than three numbers (the scene fuzzer's
    /// `scene-mtl-colour-of-two-numbers`).
    #[test]
    fn mtl_colours_of_one_number_are_greys_and_of_two_an_error() {
        let text = "newmtl a\nKd 0.5\n  Ks 1 2 3 # c\nKe 0.1 0.2\n";
        assert_eq!(mtl_for_tobj(text).unwrap_err().0, 4);
        let text = "newmtl a\nKd 0.5\nKs 1 2 3\n";
        assert_eq!(
            mtl_for_tobj(text).unwrap(),
            "newmtl a\nKd 0.5 0.5 0.5\nKs 1 2 3\n"
        );
    }
}
