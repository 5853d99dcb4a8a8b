//! The scenes, one file each; what they share (the `Scene` they are built as and its
//! serialisation into `scene.toml`, one OBJ, one MTL and any textures) is in `scene.rs`.
//!
//! Conventions (shared with the tracer): right-handed, y up; the camera's right vector is
//! `forward × up`, so with the camera looking along +z the image's left is +x. Lights are
//! one-sided and emit along their CCW normal; they never carry shading normals.

pub(crate) mod bars;
mod bust;
pub(crate) mod cornell;
mod scene;
pub(crate) mod spheres;
pub(crate) mod stability;
pub(crate) mod water;

pub(crate) use scene::Scene;
