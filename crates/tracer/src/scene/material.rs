//! What a surface is made of: the materials the MTL mapping of `docs/conventions.md`
//! gives (`mtl.rs` does the mapping).

use glam::Vec3;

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
