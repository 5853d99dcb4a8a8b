//! A scene: loading it (`scene.toml` or an OBJ plus `camera.json`, the OBJ/MTL files
//! through tobj, PNG textures, the MTL mapping of `docs/conventions.md`, validation),
//! building it (the obvhs BVH, the light distribution) and the runtime scene a render
//! traces rays against.
//!
//! Loading never renders; it turns files into a `Scene` or a `SceneError` that names
//! the file and the problem. Each step is a file; this one only declares and re-exports.
//!
//! - `load.rs`: the scene file or the OBJ and camera file a user names.
//! - `input.rs`: reading an input file (regular files only), `SceneError`, the content hash.
//! - `obj.rs`: one OBJ: its MTL files, tobj's parse, its materials, textures and triangles.
//! - `gltf.rs`: one glTF 2.0 file: its buffers, materials, node tree and camera.
//! - `mtl.rs`: MTL text for tobj, unused statements, the MTL → material mapping.
//! - `material.rs`: `Material` and `MaterialKind`.
//! - `build.rs`: `Scene::build`, from the loaded OBJs to the runtime scene.
//! - `lights.rs`: the light distribution (by power, then by material).
//! - `runtime.rs`: the `Scene` a render uses: ray queries, the surface at a hit.

mod build;
mod gltf;
mod input;
mod lights;
mod load;
mod material;
mod mtl;
mod obj;
mod runtime;

pub use crate::limits::{MAX_COORDINATE, MAX_EMISSION, MAX_ETA};
pub(crate) use build::is_gltf;
pub use input::SceneError;
pub use load::{GLTF_DEFAULT_HEIGHT, RenderDefaults, SceneFile};
pub use material::{Material, MaterialKind};
pub(crate) use runtime::LightStrategy;
pub use runtime::{Hit, Scene};
