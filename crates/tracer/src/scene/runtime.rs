//! The loaded scene as a render uses it: triangles in BVH order, ray queries (closest
//! hit, occlusion) through the obvhs BVH, the surface model at a hit and the light
//! tables. Loading it is `load.rs` and `build.rs`; nothing here reads a file.

use glam::{Vec2, Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::rt_triangle::RtTriangle;

use super::material::{Material, MaterialKind};
use crate::bsdf::Bsdf;
use crate::camera::CameraSpec;
use crate::texture::Texture;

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

impl Scene {
    pub fn n_triangles(&self) -> usize {
        self.triangles.len()
    }

    /// Bytes the loaded scene holds (texels, triangles, BVH, light tables): what a render
    /// needs besides [`crate::settings::RenderSettings::memory_estimate`], which knows no scene.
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
