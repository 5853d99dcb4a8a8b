//! Loading a scene from what a user names: a `scene.toml` and the OBJ (or glTF) files it
//! lists, one OBJ with a `camera.json`, or one glTF file with its own camera (a
//! `camera.json` may override it). Reads and checks the scene and camera files, then
//! hands the model files to [`Scene::build`](super::build).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::gltf::{FileCamera, load_gltf};
use super::input::{Hasher, SceneError, file_name, read, scene_error};
use super::obj::SceneParts;
use super::runtime::Scene;
use crate::camera::{Camera, CameraSpec};

/// `scene.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// OBJ (or glTF: `.gltf`, `.glb`) files, relative to the scene file.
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
        let mut hasher = Hasher::new();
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
        let mut hasher = Hasher::new();
        hasher.add(&file_name(camera_json), &bytes);
        let name = obj
            .file_stem()
            .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        Self::build(name, &[obj.to_path_buf()], camera, None, hasher)
    }
}

/// The camera keys of a `camera.json` given with a glTF file: each one present replaces
/// what the file's camera says, so `{"width": 640, "height": 480}` alone sets the image
/// size and keeps the file's view.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraOverride {
    eye: Option<[f32; 3]>,
    target: Option<[f32; 3]>,
    up: Option<[f32; 3]>,
    fov_y_deg: Option<f32>,
    width: Option<u32>,
    height: Option<u32>,
    max_depth: Option<u32>,
}

/// The image height of a glTF camera when no `camera.json` gives a size; the width
/// follows its aspect ratio.
pub const GLTF_DEFAULT_HEIGHT: u32 = 512;

impl Scene {
    /// Loads one glTF file (`.gltf` or `.glb`) seen by its first perspective camera node,
    /// whose keys `camera_json` (else a `camera.json` beside the file, if there is one)
    /// may replace. Without a size there, the image is [`GLTF_DEFAULT_HEIGHT`] rows high
    /// at the camera's aspect ratio (square if it has none).
    pub fn from_gltf(path: &Path, camera_json: Option<&Path>) -> Result<Scene, SceneError> {
        let beside = path.with_file_name("camera.json");
        let camera_json = camera_json.or_else(|| beside.is_file().then_some(beside.as_path()));
        let mut hasher = Hasher::new();
        let over = match camera_json {
            Some(c) => {
                let bytes = read(c)?;
                hasher.add(&file_name(c), &bytes);
                serde_json::from_slice::<CameraOverride>(&bytes)
                    .map_err(|e| scene_error(c, format!("invalid camera file: {e}")))?
            }
            None => CameraOverride::default(),
        };
        let mut parts = SceneParts::default();
        let file_camera = load_gltf(path, &mut parts, &mut hasher)?;
        let camera = gltf_camera(path, camera_json, file_camera, over)?;
        let name = path
            .file_stem()
            .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
        Self::from_parts(name, &[path.to_path_buf()], parts, camera, None, hasher)
    }
}

/// The camera of a glTF scene: the file's, with the keys of `over` replacing its own.
fn gltf_camera(
    path: &Path,
    camera_json: Option<&Path>,
    file: Option<FileCamera>,
    over: CameraOverride,
) -> Result<CameraSpec, SceneError> {
    let named = camera_json.unwrap_or(path);
    let missing = || {
        scene_error(
            named,
            "the glTF file has no perspective camera node: add one, or give eye, target, up and fov_y_deg in a camera.json (--camera)",
        )
    };
    let view = match (&file, over.eye, over.target, over.up, over.fov_y_deg) {
        (_, Some(eye), Some(target), Some(up), Some(fov)) => (eye, target, up, fov),
        (Some(f), eye, target, up, fov) => (
            eye.unwrap_or(f.eye.to_array()),
            target.unwrap_or(f.target.to_array()),
            up.unwrap_or(f.up.to_array()),
            fov.unwrap_or(f.fov_y_deg),
        ),
        (None, ..) => return Err(missing()),
    };
    let aspect = file.as_ref().and_then(|f| f.aspect).unwrap_or(1.0);
    let height = over.height.unwrap_or(GLTF_DEFAULT_HEIGHT);
    let width = over
        .width
        .unwrap_or_else(|| (height as f64 * aspect as f64).round().max(1.0) as u32);
    let camera = CameraSpec {
        eye: view.0,
        target: view.1,
        up: view.2,
        fov_y_deg: view.3,
        width,
        height,
        max_depth: over.max_depth,
    };
    Camera::new(&camera).map_err(|e| scene_error(named, format!("camera: {e}")))?;
    Ok(camera)
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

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
}
