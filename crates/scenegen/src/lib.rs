//! Writes piaf's four bundled scenes (`cornell`, `spheres`, `bars`, `water`) from code
//! alone: `scene.toml`, one OBJ, one MTL and any PNG textures per scene.
//!
//! The output is byte-for-byte deterministic, so the committed copies under `scenes/`
//! can be checked against a fresh generation (`UPDATE_SCENES=1 cargo test -p
//! piaf-scenegen` rewrites them). File conventions are those the tracer reads: see
//! `scenes/mod.rs` for the camera and light rules and `obj.rs` for the MTL mapping.

use std::path::Path;

mod math;
mod mesh;
mod obj;
mod scenes;
mod texture;

/// The bundled scenes, in the order [`generate_all`] writes them.
pub const SCENE_NAMES: [&str; 4] = ["cornell", "spheres", "bars", "water"];

/// Writes `<root>/<name>/{scene.toml, *.obj, *.mtl, *.png}` for every scene, creating
/// the directories as needed; e.g. `generate_all(Path::new("scenes"))`.
pub fn generate_all(root: &Path) -> std::io::Result<()> {
    SCENE_NAMES.iter().try_for_each(|name| generate(name, root))
}

/// Writes one scene into `<root>/<name>/`. Files already there are overwritten; other
/// files are left alone.
pub fn generate(name: &str, root: &Path) -> std::io::Result<()> {
    let files = scene_files(name).ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("unknown scene `{name}` (known: {})", SCENE_NAMES.join(", ")),
        )
    })?;
    let dir = root.join(name);
    std::fs::create_dir_all(&dir)?;
    for (file, bytes) in files {
        std::fs::write(dir.join(file), bytes)?;
    }
    Ok(())
}

/// The files of one scene as (file name relative to the scene's directory, bytes),
/// without touching the disk; `None` for an unknown name.
pub fn scene_files(name: &str) -> Option<Vec<(String, Vec<u8>)>> {
    build(name).map(|s| s.files())
}

/// Builds a bundled scene by name.
pub(crate) fn build(name: &str) -> Option<scenes::Scene> {
    match name {
        "cornell" => Some(scenes::cornell::cornell()),
        "spheres" => Some(scenes::spheres::spheres()),
        "bars" => Some(scenes::bars::bars()),
        "water" => Some(scenes::water::water()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COMMITTED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes");

    /// The committed scenes are exactly what the generator writes, with no stray files.
    /// `UPDATE_SCENES=1` regenerates them first.
    #[test]
    fn committed_scenes_match_the_generator() {
        let root = Path::new(COMMITTED);
        if std::env::var_os("UPDATE_SCENES").is_some_and(|v| v == "1") {
            generate_all(root).unwrap();
        }
        for name in SCENE_NAMES {
            let files = scene_files(name).unwrap();
            let dir = root.join(name);
            let mut expected: Vec<String> = files.iter().map(|(f, _)| f.clone()).collect();
            let mut present: Vec<String> = std::fs::read_dir(&dir)
                .unwrap_or_else(|e| {
                    panic!(
                        "{}: {e}; run UPDATE_SCENES=1 cargo test -p piaf-scenegen",
                        dir.display()
                    )
                })
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            expected.sort();
            present.sort();
            assert_eq!(present, expected, "files in scenes/{name}/");
            for (file, bytes) in files {
                let committed = std::fs::read(dir.join(&file)).unwrap();
                assert!(
                    committed == bytes,
                    "scenes/{name}/{file} differs from the generator; run UPDATE_SCENES=1 cargo test -p piaf-scenegen"
                );
            }
        }
    }

    #[test]
    fn generation_is_deterministic_and_names_are_checked() {
        for name in SCENE_NAMES {
            assert_eq!(scene_files(name), scene_files(name));
        }
        assert!(scene_files("nope").is_none());
        let err = generate("nope", Path::new("unused")).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput);
    }

    #[test]
    fn scene_toml_has_the_schema() {
        let toml = String::from_utf8(scene_files("cornell").unwrap()[0].1.clone()).unwrap();
        assert!(toml.starts_with("name = \"cornell\"\ndescription = \""));
        for line in [
            "objs = [\"cornell.obj\"]",
            "[camera]",
            "eye = [278.0, 273.0, -800.0]",
            "target = [278.0, 273.0, 0.0]",
            "up = [0.0, 1.0, 0.0]",
            "fov_y_deg = 39.3077",
            "width = 256",
            "height = 256",
            "max_depth = 16",
            "[render]",
            "spp = 64",
        ] {
            assert!(
                toml.lines().any(|l| l == line),
                "missing `{line}` in\n{toml}"
            );
        }
    }
}
