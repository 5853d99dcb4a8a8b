//! One glTF 2.0 file (`.gltf` with its buffers, or `.glb`), in the steps of its loading:
//! the gltf crate's parse and validation of the JSON, the buffers read (the GLB chunk,
//! `data:` URIs, or files beside it, regular files only), the metallic-roughness
//! materials mapped as `docs/conventions.md` says, the meshes of the default scene's node
//! tree turned into world-space triangles, and the first perspective camera found.
//!
//! It adds to the same [`SceneParts`] the OBJ path fills, so that everything after the
//! parse (the BVH, the lights, the checks) is shared. Accessors are read here, not by the
//! gltf crate's reader: every offset, stride and count is checked against the bytes
//! there are before anything is sliced or allocated (the crate's reader underflows on a
//! count of zero and does unchecked arithmetic on the others).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use base64::Engine as _;
use glam::{Mat3, Mat4, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};

use super::input::{Hasher, SceneError, file_name, read, scene_error};
use super::material::{Material, MaterialKind};
use super::obj::SceneParts;
use super::runtime::TriangleData;
use crate::limits::{MAX_COORDINATE, MAX_EMISSION, MAX_ETA};
use crate::texture::Texture;

/// The extensions piaf reads; any other one in `extensionsUsed` is warned about, and in
/// `extensionsRequired` refused.
const SUPPORTED_EXTENSIONS: [&str; 3] = [
    "KHR_materials_transmission",
    "KHR_materials_ior",
    "KHR_materials_emissive_strength",
];

/// Deeper node trees than this are refused: the tree is walked recursively.
const MAX_NODE_DEPTH: usize = 256;

/// Roughness below which a metal is a perfect mirror: α = roughness² would be under the
/// GGX floor of 10⁻³ that the MTL mapping applies, so the surface is a mirror in all but
/// name, and the mirror's specular path is cheaper and noiseless.
const MIRROR_ROUGHNESS: f32 = 0.0316;

/// The camera a glTF file holds: its first perspective camera node, in world space.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct FileCamera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov_y_deg: f32,
    /// `aspectRatio` (width / height), when the file gives one.
    pub aspect: Option<f32>,
}

/// One warning per kind of thing ignored, naming the file.
struct Warnings<'a> {
    path: &'a Path,
    seen: BTreeSet<String>,
}

impl Warnings<'_> {
    fn once(&mut self, parts: &mut SceneParts, kind: &str) {
        if self.seen.insert(kind.to_owned()) {
            parts
                .warnings
                .push(format!("{}: {kind}; ignored", self.path.display()));
        }
    }
}

/// Adds the materials and triangles of glTF file `path` to `parts`, and every file it
/// reads (the file, its external buffers and images, in that order) to `hasher`; returns
/// its first perspective camera, if any.
pub(super) fn load_gltf(
    path: &Path,
    parts: &mut SceneParts,
    hasher: &mut Hasher,
) -> Result<Option<FileCamera>, SceneError> {
    let bytes = read(path)?;
    hasher.add(&file_name(path), &bytes);
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice(&bytes).map_err(|e| scene_error(path, e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut warn = Warnings {
        path,
        seen: BTreeSet::new(),
    };
    check_extensions(path, &document, parts, &mut warn)?;
    let buffers = read_buffers(path, dir, &document, blob, hasher)?;
    if document.animations().next().is_some() {
        warn.once(
            parts,
            "animations are not rendered (the scene is posed as written)",
        );
    }
    let material_base = parts.materials.len();
    for m in document.materials() {
        let texture = base_colour_texture(path, dir, &m, &buffers, parts, hasher, &mut warn)?;
        let material = map_material(path, &m, texture)?;
        warn_material(&m, parts, &mut warn);
        parts.materials.push(material);
    }
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| scene_error(path, "the glTF file has no scene"))?;
    let mut walk = Walk {
        path,
        buffers: &buffers,
        material_base,
        default_material: None,
        camera: None,
        visited: BTreeSet::new(),
        warn,
    };
    for node in scene.nodes() {
        walk.node(&node, Mat4::IDENTITY, 0, parts)?;
    }
    Ok(walk.camera)
}

/// Refuses a file that requires an extension piaf does not read; warns of each one it
/// uses but piaf ignores.
fn check_extensions(
    path: &Path,
    document: &gltf::Document,
    parts: &mut SceneParts,
    warn: &mut Warnings<'_>,
) -> Result<(), SceneError> {
    if let Some(e) = document
        .extensions_required()
        .find(|e| !SUPPORTED_EXTENSIONS.contains(e))
    {
        return Err(scene_error(
            path,
            format!(
                "the file requires glTF extension {e}, which piaf does not support (it reads {})",
                SUPPORTED_EXTENSIONS.join(", ")
            ),
        ));
    }
    for e in document.extensions_used() {
        if !SUPPORTED_EXTENSIONS.contains(&e) {
            warn.once(parts, &format!("glTF extension {e} is not supported"));
        }
    }
    Ok(())
}

/// The bytes of every buffer, in buffer order: the GLB binary chunk, a base64 `data:`
/// URI, or a file relative to the glTF file. Each holds at least its declared length.
fn read_buffers(
    path: &Path,
    dir: &Path,
    document: &gltf::Document,
    mut blob: Option<Vec<u8>>,
    hasher: &mut Hasher,
) -> Result<Vec<Vec<u8>>, SceneError> {
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        let i = buffer.index();
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                scene_error(
                    path,
                    format!("buffer {i} is the GLB binary chunk, which the file lacks"),
                )
            })?,
            gltf::buffer::Source::Uri(uri) => {
                read_uri(path, dir, uri, hasher).map_err(|e| match e {
                    UriError::Scene(e) => e,
                    UriError::Other(problem) => scene_error(path, format!("buffer {i}: {problem}")),
                })?
            }
        };
        if data.len() < buffer.length() {
            return Err(scene_error(
                path,
                format!(
                    "buffer {i} holds {} bytes but declares byteLength {}",
                    data.len(),
                    buffer.length()
                ),
            ));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

enum UriError {
    /// A file that could not be read, named by the error.
    Scene(SceneError),
    /// A URI piaf does not read.
    Other(String),
}

/// The bytes a buffer's or image's URI names: a base64 `data:` URI, or a relative path
/// (percent-encoded spaces allowed) read beside the glTF file and hashed.
fn read_uri(path: &Path, dir: &Path, uri: &str, hasher: &mut Hasher) -> Result<Vec<u8>, UriError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let Some((_, data)) = rest.split_once(";base64,") else {
            return Err(UriError::Other(
                "a `data:` URI must be base64 (`;base64,`)".into(),
            ));
        };
        return base64::engine::general_purpose::STANDARD
            .decode(data)
            .map_err(|e| UriError::Other(format!("invalid base64 in its `data:` URI: {e}")));
    }
    // A scheme (`http:`, `file:`) or an absolute path would read outside the scene's
    // folder, or the network; Blender writes plain relative names.
    if uri.contains("://") || uri.starts_with('/') || uri.starts_with('\\') {
        return Err(UriError::Other(format!(
            "URI {uri:?} is not a path relative to {}",
            path.display()
        )));
    }
    let file = dir.join(uri.replace("%20", " "));
    let bytes = read(&file).map_err(UriError::Scene)?;
    hasher.add(&file_name(&file), &bytes);
    Ok(bytes)
}

/// The base-colour texture of `m`, loaded once per (image, factor) pair, with the
/// base-colour factor multiplied in (glTF's base colour is factor × texture; piaf's
/// texture replaces the colour, as `map_Kd` does). PNG only.
fn base_colour_texture(
    path: &Path,
    dir: &Path,
    m: &gltf::Material<'_>,
    buffers: &[Vec<u8>],
    parts: &mut SceneParts,
    hasher: &mut Hasher,
    warn: &mut Warnings<'_>,
) -> Result<Option<usize>, SceneError> {
    let pbr = m.pbr_metallic_roughness();
    let Some(info) = pbr.base_color_texture() else {
        return Ok(None);
    };
    if info.tex_coord() != 0 {
        warn.once(
            parts,
            "texture coordinate sets other than TEXCOORD_0 are not supported (TEXCOORD_0 is used)",
        );
    }
    let sampler = info.texture().sampler();
    if sampler.wrap_s() != gltf::texture::WrappingMode::Repeat
        || sampler.wrap_t() != gltf::texture::WrappingMode::Repeat
    {
        warn.once(parts, "texture wrap modes other than repeat (piaf repeats)");
    }
    let image = info.texture().source();
    let [r, g, b, _] = pbr.base_color_factor();
    let factor = Vec3::new(r, g, b);
    check_colour(path, m, "baseColorFactor", factor, 1.0)?;
    let key = PathBuf::from(format!(
        "{}#image{}*{:?}",
        path.display(),
        image.index(),
        factor.to_array()
    ));
    if let Some(&id) = parts.texture_ids.get(&key) {
        return Ok(Some(id));
    }
    let (bytes, file) = match image.source() {
        gltf::image::Source::View { view, .. } => {
            let data = buffers
                .get(view.buffer().index())
                .and_then(|b| {
                    view.offset()
                        .checked_add(view.length())
                        .and_then(|end| b.get(view.offset()..end))
                })
                .ok_or_else(|| {
                    scene_error(
                        path,
                        format!(
                            "image {}: its buffer view lies outside its buffer",
                            image.index()
                        ),
                    )
                })?;
            (data.to_vec(), path.to_path_buf())
        }
        gltf::image::Source::Uri { uri, .. } => {
            let file = if uri.starts_with("data:") {
                path.to_path_buf()
            } else {
                dir.join(uri.replace("%20", " "))
            };
            let bytes = read_uri(path, dir, uri, hasher).map_err(|e| match e {
                UriError::Scene(e) => e,
                UriError::Other(problem) => {
                    scene_error(path, format!("image {}: {problem}", image.index()))
                }
            })?;
            (bytes, file)
        }
    };
    let what = if file == path {
        format!("image {} (embedded)", image.index())
    } else {
        "texture".to_owned()
    };
    if !bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        let kind = if bytes.starts_with(&[0xff, 0xd8, 0xff]) {
            "a JPEG"
        } else {
            "not a PNG"
        };
        return Err(scene_error(
            &file,
            format!(
                "{what} of material {:?} is {kind}: piaf reads 8-bit sRGB PNG textures only; convert it to PNG",
                material_name(m)
            ),
        ));
    }
    let texture = Texture::from_png(&bytes)
        .map_err(|e| scene_error(&file, format!("{what}: {e}")))?
        .tinted(factor);
    parts.textures.push(texture);
    parts.texture_ids.insert(key, parts.textures.len() - 1);
    Ok(Some(parts.textures.len() - 1))
}

fn material_name(m: &gltf::Material<'_>) -> String {
    match (m.name(), m.index()) {
        (Some(name), _) => name.to_owned(),
        (None, Some(i)) => format!("material {i}"),
        (None, None) => "default".to_owned(),
    }
}

/// A colour of `m` in `0..=hi`, finite.
fn check_colour(
    path: &Path,
    m: &gltf::Material<'_>,
    key: &str,
    c: Vec3,
    hi: f32,
) -> Result<(), SceneError> {
    if c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= hi {
        Ok(())
    } else {
        Err(scene_error(
            path,
            format!(
                "material {:?}: {key} {c} must be finite and in 0..={hi}",
                material_name(m)
            ),
        ))
    }
}

/// A number of `m` in `lo..=hi`; NaN fails the test, which clamping would have kept.
fn check_number(
    path: &Path,
    m: &gltf::Material<'_>,
    key: &str,
    v: f32,
    lo: f32,
    hi: f32,
) -> Result<f32, SceneError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(scene_error(
            path,
            format!(
                "material {:?}: {key} {v} must be in {lo}..={hi}",
                material_name(m)
            ),
        ))
    }
}

/// The piaf material of glTF material `m` (its base-colour texture already loaded), the
/// mapping of `docs/conventions.md`: emissive > transmission > metal > diffuse, as the
/// MTL mapping's `Ke` > `illum 7` > `illum 5`/`Pm` > diffuse.
pub(super) fn map_material(
    path: &Path,
    m: &gltf::Material<'_>,
    texture: Option<usize>,
) -> Result<Material, SceneError> {
    let pbr = m.pbr_metallic_roughness();
    let [r, g, b, _] = pbr.base_color_factor();
    let base = Vec3::new(r, g, b);
    check_colour(path, m, "baseColorFactor", base, 1.0)?;
    let metallic = check_number(path, m, "metallicFactor", pbr.metallic_factor(), 0.0, 1.0)?;
    let roughness = check_number(path, m, "roughnessFactor", pbr.roughness_factor(), 0.0, 1.0)?;
    let emissive = Vec3::from_array(m.emissive_factor());
    check_colour(path, m, "emissiveFactor", emissive, 1.0)?;
    let strength = match m.emissive_strength() {
        Some(s) => check_number(
            path,
            m,
            "KHR_materials_emissive_strength",
            s,
            0.0,
            MAX_EMISSION,
        )?,
        None => 1.0,
    };
    let emission = emissive * strength;
    check_colour(
        path,
        m,
        "emission (emissiveFactor × emissiveStrength)",
        emission,
        MAX_EMISSION,
    )?;
    let transmission = match m.transmission() {
        Some(t) => check_number(
            path,
            m,
            "transmissionFactor",
            t.transmission_factor(),
            0.0,
            1.0,
        )?,
        None => 0.0,
    };
    let kind = if emission.max_element() > 0.0 {
        MaterialKind::Diffuse { kd: base, texture }
    } else if transmission >= 0.5 {
        // glTF's default index of refraction is 1.5, as the MTL mapping's for a missing Ni.
        let eta = m.ior().unwrap_or(1.5);
        if !(eta.is_finite() && eta > 0.0 && eta <= MAX_ETA) {
            return Err(scene_error(
                path,
                format!(
                    "material {:?}: ior {eta} must be positive and at most {MAX_ETA}",
                    material_name(m)
                ),
            ));
        }
        MaterialKind::Dielectric { eta }
    } else if metallic >= 0.5 {
        // A metal's specular colour is its base colour (glTF's F0 for metallic = 1).
        if roughness < MIRROR_ROUGHNESS {
            MaterialKind::Mirror { ks: base }
        } else {
            MaterialKind::Conductor {
                ks: base,
                alpha: (roughness * roughness).clamp(1e-3, 1.0),
            }
        }
    } else {
        MaterialKind::Diffuse { kd: base, texture }
    };
    Ok(Material {
        name: material_name(m),
        kind,
        emission,
    })
}

/// One warning per kind of material property piaf ignores.
fn warn_material(m: &gltf::Material<'_>, parts: &mut SceneParts, warn: &mut Warnings<'_>) {
    let pbr = m.pbr_metallic_roughness();
    if m.normal_texture().is_some() {
        warn.once(parts, "normal maps (normalTexture) are not supported");
    }
    if m.occlusion_texture().is_some() {
        warn.once(
            parts,
            "occlusion maps (occlusionTexture) are not used by a path tracer",
        );
    }
    if m.emissive_texture().is_some() {
        warn.once(
            parts,
            "emissive textures are not supported (emissiveFactor is used)",
        );
    }
    if pbr.metallic_roughness_texture().is_some() {
        warn.once(
            parts,
            "metallic-roughness textures are not supported (the factors are used)",
        );
    }
    if m.alpha_mode() != gltf::material::AlphaMode::Opaque || pbr.base_color_factor()[3] < 1.0 {
        warn.once(
            parts,
            "alpha (blend, mask, base colour alpha) is not supported: surfaces are opaque",
        );
    }
    let metal_or_glass = m
        .transmission()
        .is_some_and(|t| t.transmission_factor() >= 0.5)
        || pbr.metallic_factor() >= 0.5;
    if metal_or_glass && pbr.base_color_texture().is_some() {
        warn.once(
            parts,
            "base-colour textures of metals and glass are not supported (the factor is used)",
        );
    }
    if m.transmission()
        .is_some_and(|t| t.transmission_texture().is_some())
    {
        warn.once(parts, "transmission textures are not supported");
    }
}

/// The walk of the node tree: world transforms, meshes to triangles, the first camera.
struct Walk<'a> {
    path: &'a Path,
    buffers: &'a [Vec<u8>],
    /// Index in `parts.materials` of the file's first material.
    material_base: usize,
    /// The grey diffuse material of primitives that name none, once added.
    default_material: Option<u32>,
    camera: Option<FileCamera>,
    /// Nodes already visited: glTF's node graph must be a tree, and a node reached twice
    /// (a cycle) would be walked without end.
    visited: BTreeSet<usize>,
    warn: Warnings<'a>,
}

impl Walk<'_> {
    fn node(
        &mut self,
        node: &gltf::Node<'_>,
        parent: Mat4,
        depth: usize,
        parts: &mut SceneParts,
    ) -> Result<(), SceneError> {
        let path = self.path;
        let name = || {
            node.name().map_or_else(
                || format!("node {}", node.index()),
                |n| format!("node {n:?}"),
            )
        };
        if !self.visited.insert(node.index()) {
            return Err(scene_error(
                path,
                format!(
                    "{} is reached twice: the node hierarchy must be a tree",
                    name()
                ),
            ));
        }
        if depth > MAX_NODE_DEPTH {
            return Err(scene_error(
                path,
                format!("{} is nested deeper than {MAX_NODE_DEPTH} levels", name()),
            ));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        let world = parent * local;
        if !world.is_finite() {
            return Err(scene_error(
                path,
                format!("{}: its transform is not finite: {local}", name()),
            ));
        }
        if node.skin().is_some() {
            self.warn.once(
                parts,
                "skins are not supported (meshes are rendered unskinned)",
            );
        }
        if node.camera().is_some() && self.camera.is_some() {
            self.warn.once(
                parts,
                "cameras after the first perspective one are not used",
            );
        }
        if let Some(camera) = node.camera()
            && self.camera.is_none()
        {
            match camera.projection() {
                gltf::camera::Projection::Perspective(p) => {
                    self.camera = Some(file_camera(
                        path,
                        &name(),
                        world,
                        p.yfov(),
                        p.aspect_ratio(),
                    )?);
                }
                gltf::camera::Projection::Orthographic(_) => {
                    self.warn
                        .once(parts, "orthographic cameras are not supported");
                }
            }
        }
        if let Some(mesh) = node.mesh() {
            if mesh.weights().is_some() || node.weights().is_some() {
                self.warn.once(
                    parts,
                    "morph targets are not supported (the base mesh is used)",
                );
            }
            for primitive in mesh.primitives() {
                self.primitive(&mesh, &primitive, world, parts)?;
            }
        }
        for child in node.children() {
            self.node(&child, world, depth + 1, parts)?;
        }
        Ok(())
    }

    /// Adds the triangles of one primitive under transform `world`.
    fn primitive(
        &mut self,
        mesh: &gltf::Mesh<'_>,
        primitive: &gltf::Primitive<'_>,
        world: Mat4,
        parts: &mut SceneParts,
    ) -> Result<(), SceneError> {
        let path = self.path;
        let what = format!(
            "mesh {} primitive {}",
            mesh.name()
                .map_or_else(|| mesh.index().to_string(), |n| format!("{n:?}")),
            primitive.index()
        );
        if primitive.mode() != gltf::mesh::Mode::Triangles {
            self.warn.once(
                parts,
                "primitives that are not triangle lists (points, lines, strips, fans) are not supported",
            );
            return Ok(());
        }
        if primitive.morph_targets().next().is_some() {
            self.warn.once(
                parts,
                "morph targets are not supported (the base mesh is used)",
            );
        }
        let material = match primitive.material().index() {
            Some(i) => (self.material_base + i) as u32,
            None => *self.default_material.get_or_insert_with(|| {
                parts.add_default_material(format!(
                    "{}: {what} has no material; using grey diffuse 0.5",
                    path.display()
                ))
            }),
        };
        let accessor_error = |problem: String| scene_error(path, format!("{what}: {problem}"));
        let positions_accessor = primitive
            .get(&gltf::Semantic::Positions)
            .ok_or_else(|| accessor_error("has no POSITION attribute".into()))?;
        let positions: Vec<[f32; 3]> =
            read_floats(&positions_accessor, self.buffers, false).map_err(accessor_error)?;
        let n = positions.len();
        let normals: Option<Vec<[f32; 3]>> = match primitive.get(&gltf::Semantic::Normals) {
            Some(a) => Some(read_floats(&a, self.buffers, false).map_err(accessor_error)?),
            None => None,
        };
        let uvs: Option<Vec<[f32; 2]>> = match primitive.get(&gltf::Semantic::TexCoords(0)) {
            Some(a) => Some(read_floats(&a, self.buffers, true).map_err(accessor_error)?),
            None => None,
        };
        for (attribute, len) in [
            ("NORMAL", normals.as_ref().map(Vec::len)),
            ("TEXCOORD_0", uvs.as_ref().map(Vec::len)),
        ] {
            if let Some(len) = len
                && len != n
            {
                return Err(accessor_error(format!(
                    "{attribute} has {len} elements and POSITION {n}"
                )));
            }
        }
        let indices: Vec<u32> = match primitive.indices() {
            Some(a) => read_indices(&a, self.buffers).map_err(accessor_error)?,
            None => (0..n as u32).collect(),
        };
        if !indices.len().is_multiple_of(3) {
            return Err(accessor_error(format!(
                "{} indices is not a whole number of triangles",
                indices.len()
            )));
        }
        // World-space positions, each checked as the OBJ path checks its vertices.
        let world_positions: Vec<Vec3> = positions
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                let v = world.transform_point3(Vec3::from_array(p));
                if !v.is_finite() {
                    Err(accessor_error(format!("vertex {i} is not finite: {v}")))
                } else if v.abs().max_element() > MAX_COORDINATE {
                    Err(accessor_error(format!(
                        "vertex {i} is {v} in world space: coordinates must lie within ±{MAX_COORDINATE:e} (larger ones overflow areas and distances)"
                    )))
                } else {
                    Ok(v)
                }
            })
            .collect::<Result<_, _>>()?;
        // Normals transform by the inverse transpose; a transform that mirrors (negative
        // determinant) turns counter-clockwise faces clockwise, so the glTF spec makes the
        // front face clockwise there: the vertex order is swapped to keep ng the front.
        let linear = Mat3::from_mat4(world);
        let normal_matrix = linear.inverse().transpose();
        let mirrored = linear.determinant() < 0.0;
        let emissive = parts.materials[material as usize].is_emissive();
        for (t, face) in indices.chunks_exact(3).enumerate() {
            let mut face = [face[0] as usize, face[1] as usize, face[2] as usize];
            if let Some(&i) = face.iter().find(|&&i| i >= n) {
                return Err(accessor_error(format!(
                    "triangle {t}: vertex index {i} out of range (POSITION has {n})"
                )));
            }
            if mirrored {
                face.swap(1, 2);
            }
            let p = face.map(|i| world_positions[i]);
            let cross = (p[1] - p[0]).cross(p[2] - p[0]);
            let area = 0.5 * cross.length();
            if !(area.is_finite() && area > 0.0) {
                parts.dropped += 1;
                continue;
            }
            let normals = match &normals {
                Some(ns) if !emissive && normal_matrix.is_finite() => {
                    let ns =
                        face.map(|i| (normal_matrix * Vec3::from_array(ns[i])).normalize_or_zero());
                    ns.iter()
                        .all(|n| n.is_finite() && *n != Vec3::ZERO)
                        .then_some(ns)
                }
                _ => None,
            };
            // glTF's v = 0 is the top row of the image; piaf's (OBJ's) is the bottom.
            let uvs = uvs
                .as_ref()
                .map(|uv| face.map(|i| Vec2::new(uv[i][0], 1.0 - uv[i][1])));
            parts.triangles.push(TriangleData {
                p,
                ng: cross.normalize(),
                area,
                normals,
                uvs,
                material,
            });
        }
        Ok(())
    }
}

/// The camera of a perspective camera node with world transform `world`: glTF cameras
/// look down their local −z with +y up, in a right-handed frame as piaf's.
fn file_camera(
    path: &Path,
    node: &str,
    world: Mat4,
    yfov: f32,
    aspect: Option<f32>,
) -> Result<FileCamera, SceneError> {
    if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
        return Err(scene_error(
            path,
            format!("{node}: camera yfov {yfov} must lie in (0, π) radians"),
        ));
    }
    if let Some(a) = aspect
        && !(a.is_finite() && (1e-3..=1e3).contains(&a))
    {
        return Err(scene_error(
            path,
            format!("{node}: camera aspectRatio {a} must lie in 0.001..=1000"),
        ));
    }
    let eye = world.transform_point3(Vec3::ZERO);
    let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
    let up = world.transform_vector3(Vec3::Y);
    if forward == Vec3::ZERO || !forward.is_finite() || !up.is_finite() {
        return Err(scene_error(
            path,
            format!("{node}: the camera's transform is degenerate"),
        ));
    }
    Ok(FileCamera {
        eye,
        target: eye + forward,
        up,
        // In f64, so that a yfov written as the radians of an f32 angle gives it back.
        fov_y_deg: (yfov as f64).to_degrees() as f32,
        aspect,
    })
}

/// The elements of a float accessor of `N` components (`VEC2`, `VEC3`); with
/// `normalized_ok`, normalised unsigned bytes and shorts too (allowed for TEXCOORD).
fn read_floats<const N: usize>(
    accessor: &gltf::Accessor<'_>,
    buffers: &[Vec<u8>],
    normalized_ok: bool,
) -> Result<Vec<[f32; N]>, String> {
    let dims = match N {
        2 => Dimensions::Vec2,
        3 => Dimensions::Vec3,
        _ => unreachable!("read_floats is used for VEC2 and VEC3"),
    };
    if accessor.dimensions() != dims {
        return Err(format!(
            "accessor {} is {:?}, expected {dims:?}",
            accessor.index(),
            accessor.dimensions()
        ));
    }
    let (size, decode): (usize, fn(&[u8]) -> f32) = match accessor.data_type() {
        DataType::F32 => (4, |b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        DataType::U8 if normalized_ok && accessor.normalized() => (1, |b| b[0] as f32 / 255.0),
        DataType::U16 if normalized_ok && accessor.normalized() => {
            (2, |b| u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0)
        }
        t => {
            return Err(format!(
                "accessor {} has component type {t:?}, which piaf does not read here",
                accessor.index()
            ));
        }
    };
    let bytes = accessor_bytes(accessor, buffers, size * N)?;
    let mut out = Vec::with_capacity(accessor.count());
    for element in bytes {
        let mut v = [0.0; N];
        for (k, x) in v.iter_mut().enumerate() {
            *x = decode(&element[k * size..]);
        }
        out.push(v);
    }
    Ok(out)
}

/// The elements of an index accessor (unsigned byte, short or int scalars).
fn read_indices(accessor: &gltf::Accessor<'_>, buffers: &[Vec<u8>]) -> Result<Vec<u32>, String> {
    if accessor.dimensions() != Dimensions::Scalar {
        return Err(format!("index accessor {} is not SCALAR", accessor.index()));
    }
    let (size, decode): (usize, fn(&[u8]) -> u32) = match accessor.data_type() {
        DataType::U8 => (1, |b| b[0] as u32),
        DataType::U16 => (2, |b| u16::from_le_bytes([b[0], b[1]]) as u32),
        DataType::U32 => (4, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        t => {
            return Err(format!(
                "index accessor {} has component type {t:?}; glTF indices are unsigned",
                accessor.index()
            ));
        }
    };
    Ok(accessor_bytes(accessor, buffers, size)?
        .map(decode)
        .collect())
}

/// The bytes of each element of `accessor` (`element_size` bytes apiece), after every
/// bound is checked with checked arithmetic against the buffer's actual bytes: the
/// element count is then bounded by the file's size before anything is allocated.
fn accessor_bytes<'b>(
    accessor: &gltf::Accessor<'_>,
    buffers: &'b [Vec<u8>],
    element_size: usize,
) -> Result<impl Iterator<Item = &'b [u8]> + use<'b>, String> {
    let i = accessor.index();
    if accessor.sparse().is_some() {
        return Err(format!(
            "accessor {i} is sparse, which piaf does not support"
        ));
    }
    let view = accessor
        .view()
        .ok_or_else(|| format!("accessor {i} has no buffer view"))?;
    let buffer = buffers
        .get(view.buffer().index())
        .ok_or_else(|| format!("accessor {i}: its buffer is missing"))?;
    let count = accessor.count();
    if count == 0 {
        return Err(format!("accessor {i} has count 0"));
    }
    let stride = view.stride().unwrap_or(element_size);
    if stride < element_size {
        return Err(format!(
            "accessor {i}: byteStride {stride} is less than its element size {element_size}"
        ));
    }
    let start = view
        .offset()
        .checked_add(accessor.offset())
        .ok_or_else(|| format!("accessor {i}: offset overflows"))?;
    let end = (count - 1)
        .checked_mul(stride)
        .and_then(|s| s.checked_add(element_size))
        .and_then(|s| s.checked_add(start))
        .ok_or_else(|| format!("accessor {i}: count {count} × stride {stride} overflows"))?;
    let view_end = view
        .offset()
        .checked_add(view.length())
        .ok_or_else(|| format!("accessor {i}: its buffer view's end overflows"))?;
    if end > view_end || view_end > buffer.len() {
        return Err(format!(
            "accessor {i}: {count} elements end at byte {end}, past its buffer view (bytes {}..{view_end}) or buffer ({} bytes)",
            view.offset(),
            buffer.len()
        ));
    }
    let data = &buffer[start..end];
    Ok((0..count).map(move |k| &data[k * stride..k * stride + element_size]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A glTF file with the given JSON (a `data:` buffer of `bin`), its materials and
    /// triangles loaded.
    pub(crate) fn load(json: &str) -> Result<(SceneParts, Option<FileCamera>), SceneError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.gltf");
        std::fs::write(&path, json).unwrap();
        let mut parts = SceneParts::default();
        let camera = load_gltf(&path, &mut parts, &mut Hasher::new())?;
        Ok((parts, camera))
    }

    /// One triangle (0,0,0), (1,0,0), (0,1,0) as a base64 buffer.
    fn triangle_buffer() -> String {
        let mut bin = Vec::new();
        for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        base64::engine::general_purpose::STANDARD.encode(bin)
    }

    fn file(materials: &str, nodes: &str, extensions: &str) -> String {
        format!(
            r#"{{"asset": {{"version": "2.0"}}, {extensions}
            "buffers": [{{"byteLength": 36, "uri": "data:application/octet-stream;base64,{}"}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "material": 0}}]}}],
            "materials": [{materials}],
            "nodes": [{nodes}],
            "scenes": [{{"nodes": [0]}}], "scene": 0}}"#,
            triangle_buffer()
        )
    }

    fn material(m: &str, extensions: &str) -> MaterialKind {
        let (parts, _) = load(&file(m, r#"{"mesh": 0}"#, extensions)).unwrap();
        parts.materials[0].kind.clone()
    }

    #[test]
    fn metallic_roughness_maps_to_diffuse_conductor_mirror_and_glass() {
        let base = r#""baseColorFactor": [0.25, 0.5, 0.75, 1]"#;
        let c = Vec3::new(0.25, 0.5, 0.75);
        assert_eq!(
            material(
                &format!(r#"{{"pbrMetallicRoughness": {{{base}, "metallicFactor": 0}}}}"#),
                ""
            ),
            MaterialKind::Diffuse {
                kd: c,
                texture: None
            }
        );
        assert_eq!(
            material(
                &format!(
                    r#"{{"pbrMetallicRoughness": {{{base}, "metallicFactor": 1, "roughnessFactor": 0.5}}}}"#
                ),
                ""
            ),
            MaterialKind::Conductor { ks: c, alpha: 0.25 }
        );
        assert_eq!(
            material(
                &format!(
                    r#"{{"pbrMetallicRoughness": {{{base}, "metallicFactor": 1, "roughnessFactor": 0}}}}"#
                ),
                ""
            ),
            MaterialKind::Mirror { ks: c }
        );
        // glTF's defaults: metallic 1, roughness 1.
        assert_eq!(
            material("{}", ""),
            MaterialKind::Conductor {
                ks: Vec3::ONE,
                alpha: 1.0
            }
        );
        let used = r#""extensionsUsed": ["KHR_materials_transmission", "KHR_materials_ior"],"#;
        assert_eq!(
            material(
                r#"{"extensions": {"KHR_materials_transmission": {"transmissionFactor": 1}, "KHR_materials_ior": {"ior": 1.33}}}"#,
                used
            ),
            MaterialKind::Dielectric { eta: 1.33 }
        );
        assert_eq!(
            material(
                r#"{"extensions": {"KHR_materials_transmission": {"transmissionFactor": 1}}}"#,
                used
            ),
            MaterialKind::Dielectric { eta: 1.5 }
        );
    }

    #[test]
    fn emission_is_the_factor_times_the_strength_and_wins() {
        let used = r#""extensionsUsed": ["KHR_materials_emissive_strength"],"#;
        let m = r#"{"emissiveFactor": [1, 0.5, 0.25], "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.1, 0.1, 1], "metallicFactor": 1},
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 8}}}"#;
        let (parts, _) = load(&file(m, r#"{"mesh": 0}"#, used)).unwrap();
        assert_eq!(parts.materials[0].emission, Vec3::new(8.0, 4.0, 2.0));
        assert_eq!(
            parts.materials[0].kind,
            MaterialKind::Diffuse {
                kd: Vec3::splat(0.1),
                texture: None
            }
        );
        let (parts, _) = load(&file(
            r#"{"emissiveFactor": [1, 1, 1]}"#,
            r#"{"mesh": 0}"#,
            "",
        ))
        .unwrap();
        assert_eq!(parts.materials[0].emission, Vec3::ONE);
    }

    #[test]
    fn out_of_range_values_are_refused_naming_the_material() {
        let m = r#"{"name": "gold", "pbrMetallicRoughness": {"roughnessFactor": 2}}"#;
        let e = load(&file(m, r#"{"mesh": 0}"#, "")).err().unwrap();
        assert!(e.to_string().contains("\"gold\": roughnessFactor 2"), "{e}");
        let used = r#""extensionsUsed": ["KHR_materials_emissive_strength"],"#;
        let m = r#"{"emissiveFactor": [1, 1, 1], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 1e12}}}"#;
        assert!(load(&file(m, r#"{"mesh": 0}"#, used)).is_err());
        let required = r#""extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"],"#;
        let e = load(&file("{}", r#"{"mesh": 0}"#, required)).err().unwrap();
        assert!(e.to_string().contains("KHR_draco_mesh_compression"), "{e}");
    }

    #[test]
    fn ignored_features_are_warned_about_once_per_kind() {
        let used = r#""extensionsUsed": ["KHR_lights_punctual", "KHR_materials_clearcoat"],"#;
        let (parts, _) = load(&file(
            r#"{"alphaMode": "BLEND"}, {"alphaMode": "MASK"}"#,
            r#"{"mesh": 0}"#,
            used,
        ))
        .unwrap();
        let w = parts.warnings.join("\n");
        assert_eq!(parts.warnings.len(), 3, "{w}");
        assert!(
            w.contains("KHR_lights_punctual")
                && w.contains("KHR_materials_clearcoat")
                && w.contains("alpha"),
            "{w}"
        );
    }

    /// A node with translation, rotation and scale under a parent with a matrix: the
    /// triangle lands where T·R·S composed parent-first puts it, with its winding (and so
    /// its light side) kept, and a mirroring scale keeps the front face too.
    #[test]
    fn node_transforms_compose_parent_first_as_translation_rotation_scale() {
        // Child: scale 2, then 90° about z (x → y), then translate (10, 0, 0).
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let nodes = format!(
            r#"{{"matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,5,1], "children": [1]}},
               {{"mesh": 0, "translation": [10, 0, 0], "rotation": [0, 0, {s}, {s}], "scale": [2, 2, 2]}}"#
        );
        let mut json = file("{}", &nodes, "");
        let (parts, _) = load(&json).unwrap();
        let t = &parts.triangles[0];
        let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-5;
        assert!(close(t.p[0], Vec3::new(10.0, 0.0, 5.0)), "{:?}", t.p);
        assert!(close(t.p[1], Vec3::new(10.0, 2.0, 5.0)), "{:?}", t.p);
        assert!(close(t.p[2], Vec3::new(8.0, 0.0, 5.0)), "{:?}", t.p);
        assert!(close(t.ng, Vec3::Z), "{}", t.ng);
        assert!((t.area - 2.0).abs() < 1e-5);
        // A mirror in x: the local front (+z) stays the front.
        json = file("{}", r#"{"mesh": 0, "scale": [-1, 1, 1]}"#, "");
        let (parts, _) = load(&json).unwrap();
        assert!(
            close(parts.triangles[0].ng, Vec3::Z),
            "{}",
            parts.triangles[0].ng
        );
        // A cycle is refused, not walked for ever.
        let json = file("{}", r#"{"children": [1]}, {"children": [0]}"#, "");
        assert!(load(&json).is_err());
    }

    #[test]
    fn the_first_perspective_camera_node_gives_eye_target_up_and_fov() {
        let cam = r#""cameras": [{"type": "perspective", "perspective": {"yfov": 0.5, "aspectRatio": 2, "znear": 0.1}}],"#;
        // Turned 90° about y: local −z looks along world −x; placed at (1, 2, 3).
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let nodes = format!(
            r#"{{"mesh": 0}}, {{"camera": 0, "translation": [1, 2, 3], "rotation": [0, {s}, 0, {s}]}}"#
        );
        let json = file("{}", &nodes, cam).replace(r#""nodes": [0]"#, r#""nodes": [0, 1]"#);
        let (_, camera) = load(&json).unwrap();
        let c = camera.unwrap();
        assert_eq!(c.eye, Vec3::new(1.0, 2.0, 3.0));
        assert!(
            (c.target - Vec3::new(0.0, 2.0, 3.0)).length() < 1e-6,
            "{}",
            c.target
        );
        assert!((c.up - Vec3::Y).length() < 1e-6);
        assert!((c.fov_y_deg - 0.5f32.to_degrees()).abs() < 1e-4);
        assert_eq!(c.aspect, Some(2.0));
    }

    #[test]
    fn bad_accessors_and_jpeg_textures_are_refused() {
        let json = file("{}", r#"{"mesh": 0}"#, "").replace(r#""count": 3"#, r#""count": 4"#);
        let e = load(&json).err().unwrap();
        assert!(e.to_string().contains("past its buffer view"), "{e}");
        let json = file("{}", r#"{"mesh": 0}"#, "").replace(r#""count": 3"#, r#""count": 0"#);
        assert!(load(&json).is_err());
        let jpeg = base64::engine::general_purpose::STANDARD.encode([0xff, 0xd8, 0xff, 0xe0, 0, 0]);
        let json = file(r#"{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}"#, r#"{"mesh": 0}"#, "")
            .replace(
                r#""nodes": [{"#,
                &format!(r#""textures": [{{"source": 0}}], "images": [{{"uri": "data:image/jpeg;base64,{jpeg}"}}], "nodes": [{{"#),
            );
        let e = load(&json).err().unwrap();
        assert!(e.to_string().contains("is a JPEG"), "{e}");
    }

    /// glTF's v = 0 is the image's top row, piaf's the bottom: TEXCOORD_0 (0.25, 0.125)
    /// reaches the triangle as (0.25, 0.875).
    #[test]
    fn texture_coordinates_flip_v() {
        let mut bin = Vec::new();
        for v in [
            0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.25, 0.125, 0.5, 0.5, 1.0, 1.0,
        ] {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        let data = base64::engine::general_purpose::STANDARD.encode(&bin);
        let json = file("{}", r#"{"mesh": 0}"#, "")
            .replace(&triangle_buffer(), &data)
            .replace(r#""byteLength": 36, "uri""#, r#""byteLength": 60, "uri""#)
            .replace(
                r#""bufferViews": [{"buffer": 0, "byteLength": 36}]"#,
                r#""bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 24}]"#,
            )
            .replace(
                r#""max": [1, 1, 0]}]"#,
                r#""max": [1, 1, 0]}, {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"}]"#,
            )
            .replace(r#"{"POSITION": 0}"#, r#"{"POSITION": 0, "TEXCOORD_0": 1}"#);
        let (parts, _) = load(&json).unwrap();
        let uvs = parts.triangles[0].uvs.unwrap();
        assert_eq!(uvs[0], Vec2::new(0.25, 0.875));
        assert_eq!(uvs[2], Vec2::new(1.0, 0.0));
    }
}
