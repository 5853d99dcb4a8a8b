//! `Scene::build`: from the OBJ files of a scene to the runtime [`Scene`], in steps: each
//! OBJ loaded (`obj.rs`), the triangles counted and checked, the BVH built and the
//! triangles stored in its order, the light distribution (`lights.rs`), the ray offset,
//! and a probe of what the camera sees.

use std::path::{Path, PathBuf};
use std::time::Duration;

use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::rt_triangle::RtTriangle;

use super::gltf::load_gltf;
use super::input::{Hasher, SceneError, scene_error};
use super::lights::{build_lights, lights_facing_away};
use super::obj::{SceneParts, load_obj};
use super::runtime::{Scene, TriangleData};
use crate::camera::{Camera, CameraSpec};

impl Scene {
    /// The scene of `objs` seen by `camera`; `hasher` holds the files read before (the
    /// scene or camera file) and gets every file read here.
    pub(super) fn build(
        name: String,
        objs: &[PathBuf],
        camera: CameraSpec,
        default_spp: Option<u32>,
        mut hasher: Hasher,
    ) -> Result<Scene, SceneError> {
        let mut parts = SceneParts::default();
        for file in objs {
            // A scene file may list glTF files too; their cameras give way to its own.
            if is_gltf(file) {
                load_gltf(file, &mut parts, &mut hasher)?;
            } else {
                load_obj(file, &mut parts, &mut hasher)?;
            }
        }
        Self::from_parts(name, objs, parts, camera, default_spp, hasher)
    }

    /// The scene of the loaded `parts` of `files` (for naming them in messages).
    pub(super) fn from_parts(
        name: String,
        objs: &[PathBuf],
        mut parts: SceneParts,
        camera: CameraSpec,
        default_spp: Option<u32>,
        hasher: Hasher,
    ) -> Result<Scene, SceneError> {
        warn_dropped(objs, &mut parts);
        let first = objs.first().map_or(Path::new("."), |p| p.as_path());
        check_triangle_count(first, &parts.triangles)?;
        let (bvh, triangles, rt) = build_bvh(&parts.triangles);
        let lights = build_lights(&triangles, &parts.materials);
        if lights.by_power.triangles.is_empty() {
            return Err(scene_error(
                first,
                "the scene has no emissive triangles (`Ke` in the MTL, `emissiveFactor` in glTF): nothing would be lit",
            ));
        }
        parts
            .warnings
            .extend(lights_facing_away(&triangles, &parts.materials));
        let epsilon = ray_epsilon(&triangles);
        let mut scene = Scene {
            name,
            content_hash: hasher.finish(),
            camera,
            default_spp,
            warnings: parts.warnings,
            materials: parts.materials,
            textures: parts.textures,
            bvh,
            rt,
            triangles,
            lights,
            epsilon,
        };
        if let Some(w) = camera_probe(&scene) {
            scene.warnings.push(w);
        }
        Ok(scene)
    }
}

/// Whether `path` names a glTF file (`.gltf` or `.glb`).
pub(crate) fn is_gltf(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// One warning for all the degenerate triangles left out of `objs`.
fn warn_dropped(objs: &[PathBuf], parts: &mut SceneParts) {
    let dropped = parts.dropped;
    if dropped > 0 {
        parts.warnings.push(format!(
            "{}: dropped {dropped} degenerate (zero-area) triangles",
            objs.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
}

/// A scene has at least one triangle and fewer than piaf's triangle ids can index.
fn check_triangle_count(first: &Path, triangles: &[TriangleData]) -> Result<(), SceneError> {
    if triangles.is_empty() {
        return Err(scene_error(first, "the scene has no triangles"));
    }
    if triangles.len() > u32::MAX as usize / 2 {
        return Err(scene_error(
            first,
            format!("{} triangles is more than piaf supports", triangles.len()),
        ));
    }
    Ok(())
}

/// The BVH; then the triangles stored in BVH order so a hit's id indexes them directly,
/// with obvhs's ray-test form of each.
fn build_bvh(triangles: &[TriangleData]) -> (CwBvh, Vec<TriangleData>, Vec<RtTriangle>) {
    let tris: Vec<obvhs::triangle::Triangle> = triangles
        .iter()
        .map(|t| obvhs::triangle::Triangle {
            v0: t.p[0].into(),
            v1: t.p[1].into(),
            v2: t.p[2].into(),
        })
        .collect();
    let mut build_time = Duration::ZERO;
    // obvhs's best preset: on `water` (27 k triangles of a heightfield, paths of up to 32
    // segments) tracing takes 0.89 × the time of `medium_build`, for about 1 µs more
    // per triangle of build; the other bundled scenes trace as fast either way.
    let bvh = obvhs::cwbvh::builder::build_cwbvh_from_tris(
        &tris,
        BvhBuildParams::very_slow_build(),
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
    (bvh, triangles, rt)
}

/// How far ray origins are offset from a surface: scales with the scene's extent.
fn ray_epsilon(triangles: &[TriangleData]) -> f32 {
    let extent = triangles
        .iter()
        .flat_map(|t| t.p)
        .fold(0.0f32, |m, p| m.max(p.abs().max_element()));
    1e-5 * (1.0 + extent)
}

/// A warning if the camera looks wrong: it sees nothing, or most of its rays hit the
/// back of a surface (a camera inside an object whose faces point outward). A
/// camera inside a closed room that faces inward is fine, so this only warns.
fn camera_probe(scene: &Scene) -> Option<String> {
    let camera = Camera::new(&scene.camera).ok()?;
    let n = 16;
    let (mut hits, mut back) = (0, 0);
    for j in 0..n {
        for i in 0..n {
            let x = (i as f32 + 0.5) / n as f32 * scene.camera.width as f32;
            let y = (j as f32 + 0.5) / n as f32 * scene.camera.height as f32;
            let dir = camera.direction(x, y);
            if let Some(hit) = scene.intersect(camera.eye, dir, f32::INFINITY) {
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
