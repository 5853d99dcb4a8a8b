//! One OBJ file of a scene, in the steps of its loading: its `mtllib` files read and
//! checked, the OBJ parsed by tobj, its materials mapped (textures loaded once per
//! path), and its meshes turned into triangles, every vertex checked. What it finds is
//! added to [`SceneParts`], which [`Scene::build`](super::build) turns into a scene.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use super::input::{Hasher, SceneError, file_name, read, scene_error};
use super::material::{Material, MaterialKind};
use super::mtl::{map_material, mtl_for_tobj, warn_unused_statements};
use super::runtime::TriangleData;
use crate::limits::MAX_COORDINATE;
use crate::texture::Texture;

/// What the OBJ files of a scene hold, in load order, before the BVH.
#[derive(Default)]
pub(super) struct SceneParts {
    pub warnings: Vec<String>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    /// Index in `textures` of each texture file already loaded.
    pub texture_ids: BTreeMap<PathBuf, usize>,
    pub triangles: Vec<TriangleData>,
    /// Degenerate (zero-area) triangles left out.
    pub dropped: usize,
}

impl SceneParts {
    /// Adds the grey diffuse (Kd 0.5) material a mesh without one gets, with `warning`
    /// saying so; returns its index. OBJ and glTF meshes share it.
    pub fn add_default_material(&mut self, warning: String) -> u32 {
        self.warnings.push(warning);
        self.materials.push(Material {
            name: "default".into(),
            kind: MaterialKind::Diffuse {
                kd: Vec3::splat(0.5),
                texture: None,
            },
            emission: Vec3::ZERO,
        });
        self.materials.len() as u32 - 1
    }
}

/// Adds the materials and triangles of `obj` to `parts`, and every file it reads (the OBJ,
/// its MTL files, their textures, in that order) to `hasher`.
pub(super) fn load_obj(
    obj: &Path,
    parts: &mut SceneParts,
    hasher: &mut Hasher,
) -> Result<(), SceneError> {
    let obj_bytes = read(obj)?;
    hasher.add(&file_name(obj), &obj_bytes);
    let obj_dir = obj.parent().unwrap_or(Path::new("."));
    let mtl_files = mtl_files(&obj_bytes, obj_dir);
    let mtl_texts = read_mtl_files(&mtl_files, hasher, &mut parts.warnings)?;
    let (models, obj_materials) = parse_obj(obj, obj_dir, &obj_bytes, &mtl_files)?;
    let material_base = parts.materials.len() as u32;
    let mtl_dir = mtl_files
        .first()
        .and_then(|m| m.parent())
        .unwrap_or(obj_dir)
        .to_path_buf();
    let mtl_path = mtl_files.first().map_or(obj, PathBuf::as_path);
    for m in &obj_materials {
        let texture = load_texture(m, &mtl_dir, parts, hasher)?;
        let material = map_material(m, texture, mtl_path, &mtl_texts, &mut parts.warnings)?;
        parts.materials.push(material);
    }
    let mut default_material = None;
    for model in &models {
        let material = match model.mesh.material_id {
            Some(id) if id < obj_materials.len() => material_base + id as u32,
            _ => *default_material.get_or_insert_with(|| {
                parts.add_default_material(format!(
                    "{}: object {:?} has no material; using grey diffuse Kd 0.5",
                    obj.display(),
                    model.name
                ))
            }),
        };
        add_triangles(obj, model, material, parts)?;
    }
    Ok(())
}

/// The MTL files that the OBJ's `mtllib` statements name, relative to its folder.
fn mtl_files(obj_bytes: &[u8], obj_dir: &Path) -> Vec<PathBuf> {
    String::from_utf8_lossy(obj_bytes)
        .lines()
        .filter_map(|l| l.trim().strip_prefix("mtllib "))
        .flat_map(|names| {
            names
                .split_whitespace()
                .map(|n| obj_dir.join(n))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Reads and hashes each MTL file, warns of the statements piaf ignores and refuses a
/// colour tobj cannot parse. The texts are kept to name the line of a refused MTL value
/// (tobj gives no line numbers).
fn read_mtl_files(
    mtl_files: &[PathBuf],
    hasher: &mut Hasher,
    warnings: &mut Vec<String>,
) -> Result<Vec<(PathBuf, String)>, SceneError> {
    let mut mtl_texts: Vec<(PathBuf, String)> = Vec::new();
    for mtl in mtl_files {
        let mtl_bytes = read(mtl)?;
        hasher.add(&file_name(mtl), &mtl_bytes);
        let text = String::from_utf8_lossy(&mtl_bytes).into_owned();
        warn_unused_statements(mtl, &text, warnings);
        if let Err((line, problem)) = mtl_for_tobj(&text) {
            return Err(scene_error(mtl, format!("line {line}: {problem}")));
        }
        mtl_texts.push((mtl.clone(), text));
    }
    Ok(mtl_texts)
}

/// tobj's parse of the OBJ (triangulated, one index per vertex) and of its materials.
fn parse_obj(
    obj: &Path,
    obj_dir: &Path,
    obj_bytes: &[u8],
    mtl_files: &[PathBuf],
) -> Result<(Vec<tobj::Model>, Vec<tobj::Material>), SceneError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    // From the bytes already read, and the MTL files through `read` as well: tobj
    // opening the paths itself would read whatever its parse of `mtllib` names,
    // devices included.
    let (models, obj_materials) = tobj::load_obj_buf(&mut &obj_bytes[..], &options, |name| {
        let bytes = read(&obj_dir.join(name)).map_err(|_| tobj::LoadError::ReadError)?;
        let text = mtl_for_tobj(&String::from_utf8_lossy(&bytes))
            .map_err(|_| tobj::LoadError::MaterialParseError)?;
        tobj::load_mtl_buf(&mut text.as_bytes())
    })
    .map_err(|e| scene_error(obj, format!("invalid OBJ: {e}")))?;
    match obj_materials {
        Ok(m) => Ok((models, m)),
        Err(e) => {
            let mtl = mtl_files
                .first()
                .cloned()
                .unwrap_or_else(|| obj.to_path_buf());
            Err(scene_error(&mtl, format!("cannot load the MTL file: {e}")))
        }
    }
}

/// The texture of MTL material `m` (`map_Kd`, relative to `mtl_dir`), loaded and hashed
/// the first time its path is named, as an index into `parts.textures`.
fn load_texture(
    m: &tobj::Material,
    mtl_dir: &Path,
    parts: &mut SceneParts,
    hasher: &mut Hasher,
) -> Result<Option<usize>, SceneError> {
    let Some(t) = &m.diffuse_texture else {
        return Ok(None);
    };
    // tobj keeps any options text; the file name is the last word.
    let file = t.split_whitespace().last().unwrap_or(t);
    let path = mtl_dir.join(file);
    if let Some(&id) = parts.texture_ids.get(&path) {
        return Ok(Some(id));
    }
    let bytes = read(&path)?;
    hasher.add(&file_name(&path), &bytes);
    parts
        .textures
        .push(Texture::from_png(&bytes).map_err(|e| scene_error(&path, e))?);
    parts.texture_ids.insert(path, parts.textures.len() - 1);
    Ok(Some(parts.textures.len() - 1))
}

/// Adds the grey diffuse material of the objects of an OBJ that name none, with a
/// warning naming the first such object; returns its index.
/// Adds the triangles of `model`'s mesh, of `material`, to `parts`: every vertex in range
/// and finite; degenerate triangles counted and left out; shading normals only where
/// all three are usable and the material is not emissive; UVs where the mesh has them.
fn add_triangles(
    obj: &Path,
    model: &tobj::Model,
    material: u32,
    parts: &mut SceneParts,
) -> Result<(), SceneError> {
    let mesh = &model.mesh;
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
            parts.dropped += 1;
            continue;
        }
        let ng = cross.normalize();
        let normals = if has_normals && !parts.materials[material as usize].is_emissive() {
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
        parts.triangles.push(TriangleData {
            p,
            ng,
            area,
            normals,
            uvs,
            material,
        });
    }
    Ok(())
}
