//! Finding what a user names: a scene given as a bundled name, a `scene.toml` (or its
//! directory), an OBJ with a camera or a glTF file (`.gltf`, `.glb`); and whether a render fits in this machine's memory.

use std::path::{Path, PathBuf};

use crate::scene::{Scene, SceneError};
use crate::settings::{RenderSettings, SettingsError};

/// Where the bundled scenes live, relative to the working directory.
pub const BUNDLED_SCENES: &str = "scenes";

/// The files of a bundled scene by name (file name relative to the scene's folder, bytes),
/// or `None` for a name that is not bundled: what a program that embeds the scenes (the
/// `piaf` library, from `piaf-scenegen`) hands [`load_scene_with`].
pub type BundledFiles<'a> = &'a dyn Fn(&str) -> Option<Vec<(String, Vec<u8>)>>;

/// Loads `spec`: an OBJ file (then `camera`, a camera.json, is required), a glTF file
/// (`.gltf` or `.glb`: its own camera, whose keys `camera` may replace), a directory with
/// a `scene.toml`, a scene file, or the name of a bundled scene under [`BUNDLED_SCENES`].
/// The scene's warnings are in [`Scene::warnings`].
pub fn load_scene(spec: &str, camera: Option<&Path>) -> Result<Scene, SceneError> {
    load_scene_with(spec, camera, &|_| None)
}

/// [`load_scene`], and where no file or folder is named `spec`, a bundled scene of that
/// name from `bundled`: its files are written into a temporary folder, loaded (every file
/// is read while loading) and the folder removed, so the scene loads from any working
/// directory with the same content hash as the committed copy.
pub fn load_scene_with(
    spec: &str,
    camera: Option<&Path>,
    bundled: BundledFiles<'_>,
) -> Result<Scene, SceneError> {
    let path = PathBuf::from(spec);
    let bundled_dir = Path::new(BUNDLED_SCENES).join(spec).join("scene.toml");
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        let Some(camera) = camera else {
            return Err(SceneError {
                path,
                problem: "an OBJ scene needs --camera camera.json".into(),
            });
        };
        Scene::from_obj(&path, camera)
    } else if crate::scene::is_gltf(&path) {
        Scene::from_gltf(&path, camera)
    } else if path.is_dir() {
        Scene::from_scene_file(&path.join("scene.toml"))
    } else if path.is_file() {
        Scene::from_scene_file(&path)
    } else if bundled_dir.is_file() {
        Scene::from_scene_file(&bundled_dir)
    } else if let Some(files) = bundled(spec) {
        let error = |e: std::io::Error| SceneError {
            path: PathBuf::from(spec),
            problem: format!("writing the bundled scene into a temporary folder: {e}"),
        };
        let dir = tempfile::Builder::new()
            .prefix("piaf-scene-")
            .tempdir()
            .map_err(error)?;
        for (name, bytes) in &files {
            let file = dir.path().join(name);
            if let Some(parent) = file.parent() {
                std::fs::create_dir_all(parent).map_err(error)?;
            }
            std::fs::write(file, bytes).map_err(error)?;
        }
        Scene::from_scene_file(&dir.path().join("scene.toml"))
    } else {
        Err(SceneError {
            path,
            problem: format!(
                "no scene {spec:?}: not a file, a directory with scene.toml, or a bundled scene (`piaf scenes` lists them)"
            ),
        })
    }
}

/// Refuses, before any allocation, a render that would not fit in the memory this
/// machine has available (Linux's MemAvailable; elsewhere the check is skipped).
pub fn check_fits_in_memory(settings: &RenderSettings) -> Result<(), SettingsError> {
    check_bytes_fit(settings, settings.memory_estimate())
}

/// [`check_fits_in_memory`] with what the loaded `scene` holds counted too (its
/// textures above all: a 4096² texture is 192 MB, more than a 256² render's buffers), so
/// that a render does not start whose buffers would not fit beside its scene.
pub fn check_scene_fits_in_memory(
    settings: &RenderSettings,
    scene: &Scene,
) -> Result<(), SettingsError> {
    check_bytes_fit(settings, settings.memory_estimate() + scene.memory_bytes())
}

fn check_bytes_fit(settings: &RenderSettings, need: u64) -> Result<(), SettingsError> {
    if let Some(available) = available_memory()
        && need > available
    {
        return Err(SettingsError(format!(
            "a {} × {} render needs about {:.1} GiB of memory and this machine has {:.1} GiB available; lower the resolution or --max-clusters (docs/limits.md)",
            settings.width,
            settings.height,
            need as f64 / (1u64 << 30) as f64,
            available as f64 / (1u64 << 30) as f64
        )));
    }
    Ok(())
}

/// MemAvailable from /proc/meminfo, in bytes.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
