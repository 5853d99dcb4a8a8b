//! The bundled scenes, embedded: `piaf-scenegen` generates their files (byte for byte the
//! committed `scenes/`), so a bundled name renders — and a capture of it resumes — from
//! any working directory.

use std::path::Path;

use piaf_tracer::{Scene, load_scene_with};

use crate::error::Result;

/// A bundled scene: its name and what it shows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BundledScene {
    pub name: &'static str,
    pub description: String,
}

/// Loads a scene: a file or folder named `spec`, else the bundled scene of that name
/// (`scenes/<name>/` under the working directory first, so that an edited copy wins).
pub fn load_scene(spec: &str, camera: Option<&Path>) -> Result<Scene> {
    Ok(load_scene_with(spec, camera, &piaf_scenegen::scene_files)?)
}

/// Every bundled scene, in order.
pub fn bundled_scenes() -> Vec<BundledScene> {
    piaf_scenegen::SCENE_NAMES
        .iter()
        .map(|&name| {
            let files = piaf_scenegen::scene_files(name).unwrap_or_default();
            let description = files
                .iter()
                .find(|(file, _)| file == "scene.toml")
                .and_then(|(_, bytes)| {
                    let text = String::from_utf8_lossy(bytes);
                    text.lines()
                        .find_map(|l| l.strip_prefix("description = "))
                        .map(|d| d.trim_matches('"').to_string())
                })
                .unwrap_or_default();
            BundledScene { name, description }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// From a folder without `scenes/`, a bundled name loads, with the content hash of
    /// the committed copy (so captures of it resume anywhere).
    #[test]
    fn a_bundled_scene_loads_from_anywhere_with_the_committed_hash() {
        let committed = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/cornell");
        let here = Scene::from_scene_file(&Path::new(committed).join("scene.toml")).unwrap();
        let embedded = load_scene_with("cornell", None, &piaf_scenegen::scene_files).unwrap();
        assert_eq!(embedded.content_hash, here.content_hash);
        assert_eq!(embedded.n_triangles(), here.n_triangles());
        let names: Vec<&str> = bundled_scenes().iter().map(|s| s.name).collect();
        assert_eq!(names, ["cornell", "spheres", "bars", "water"]);
        assert!(bundled_scenes().iter().all(|s| !s.description.is_empty()));
    }
}
