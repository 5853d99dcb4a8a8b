//! Loading a scene from what a user names: a `scene.toml` and the OBJ files it lists, or
//! one OBJ with a `camera.json`. Reads and checks the scene and camera files, then hands
//! the OBJ files to [`Scene::build`](super::build).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::input::{Hasher, SceneError, file_name, read, scene_error};
use super::runtime::Scene;
use crate::camera::{Camera, CameraSpec};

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
