//! Writes piaf's four bundled scenes (`cornell`, `spheres`, `bars`, `water`) from code
//! alone: `scene.toml`, one OBJ, one MTL and any PNG textures per scene. Also the three
//! small scenes of the stability suite, which are not bundled (never under `scenes/`):
//! [`stability_scene_files`], written where the caller asks with [`write_scene_files`].
//!
//! The output is byte-for-byte deterministic, so the committed copies under `scenes/`
//! can be checked against a fresh generation (`UPDATE_SCENES=1 cargo test -p
//! piaf-scenegen` rewrites them). File conventions are those the tracer reads: see
//! `scenes/mod.rs` for the camera and light rules and `obj.rs` for the MTL mapping.

use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

mod gltf;
mod math;
mod mesh;
mod obj;
mod scenes;
mod texture;

/// The bundled scenes, in the order [`generate_all`] writes them.
pub const SCENE_NAMES: [&str; 4] = ["cornell", "spheres", "bars", "water"];

/// The stability suite's scenes: a tiny bright light seen through a mirror (fireflies), a
/// checker floor with pure black squares, a room lit only indirectly. Not in
/// [`SCENE_NAMES`]: they are written on demand, never under `scenes/`.
pub const STABILITY_SCENE_NAMES: [&str; 3] = ["tiny-light", "black-texture", "indirect-only"];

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
    write_scene_files(&root.join(name), &files)
}

/// The files of one scene as (file name relative to the scene's directory, bytes),
/// without touching the disk; `None` for an unknown name.
pub fn scene_files(name: &str) -> Option<Vec<(String, Vec<u8>)>> {
    build(name).map(|s| s.files())
}

/// The files of one bundled scene written as glTF 2.0 instead: `NAME.gltf`, its buffer
/// `NAME.bin` and any PNG textures, from the same data as its OBJ, so that both load to
/// the same triangles, materials and camera. Never under `scenes/` (the tests write it
/// into a temporary folder); `None` for an unknown name.
pub fn gltf_scene_files(name: &str) -> Option<Vec<(String, Vec<u8>)>> {
    build(name).map(|s| gltf::gltf_files(&s))
}

/// The files of one stability scene (see [`STABILITY_SCENE_NAMES`]), like
/// [`scene_files`]: `scene.toml`, the OBJ, the MTL and any texture; `None` for an unknown
/// name. Written into a directory, its `scene.toml` loads like a bundled scene's.
pub fn stability_scene_files(name: &str) -> Option<Vec<(String, Vec<u8>)>> {
    let scene = match name {
        "tiny-light" => scenes::stability::tiny_light(),
        "black-texture" => scenes::stability::black_texture(),
        "indirect-only" => scenes::stability::indirect_only(),
        _ => return None,
    };
    Some(scene.files())
}

/// Writes `files` (as [`scene_files`] or [`stability_scene_files`] return them) into
/// `dir`, creating it as needed. Each file is written under a temporary name and renamed,
/// so that a reader (another run sharing a cache directory) never sees half a file; files
/// already there are replaced, other files are left alone.
pub fn write_scene_files(dir: &Path, files: &[(String, Vec<u8>)]) -> std::io::Result<()> {
    // Unique per process and call, so that two writers of one directory never share a
    // temporary file.
    static NEXT: AtomicU64 = AtomicU64::new(0);
    std::fs::create_dir_all(dir)?;
    for (file, bytes) in files {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{file}.{}-{n}.partial", std::process::id()));
        let written = std::fs::File::create(&tmp).and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        });
        if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, dir.join(file))) {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    }
    Ok(())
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
    fn stability_scenes_are_deterministic_complete_and_not_bundled() {
        for name in STABILITY_SCENE_NAMES {
            assert!(!SCENE_NAMES.contains(&name) && scene_files(name).is_none());
            let files = stability_scene_files(name).unwrap();
            assert_eq!(Some(&files), stability_scene_files(name).as_ref());
            let names: Vec<&str> = files.iter().map(|(f, _)| f.as_str()).collect();
            let mut expected = vec![
                "scene.toml".to_owned(),
                format!("{name}.obj"),
                format!("{name}.mtl"),
            ];
            if name == "black-texture" {
                expected.push("checker.png".to_owned());
            }
            assert_eq!(names, expected);
            let toml = String::from_utf8(files[0].1.clone()).unwrap();
            assert_eq!(
                toml.lines()
                    .filter(|l| !l.starts_with("description"))
                    .collect::<Vec<_>>(),
                [
                    &format!("name = \"{name}\"") as &str,
                    &format!("objs = [\"{name}.obj\"]"),
                    "",
                    "[camera]",
                    "eye = [0.0, 2.2, -3.2]",
                    "target = [0.0, 0.3, 0.0]",
                    "up = [0.0, 1.0, 0.0]",
                    "fov_y_deg = 50.0",
                    "width = 64",
                    "height = 64",
                ],
                "no max_depth and no [render]: the tracer's defaults, as with camera.json"
            );
        }
        assert!(stability_scene_files("cornell").is_none());
    }

    #[test]
    fn write_scene_files_writes_every_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("piaf-scenegen-{}", std::process::id()));
        let files = stability_scene_files("black-texture").unwrap();
        write_scene_files(&dir, &files).unwrap();
        write_scene_files(&dir, &files).unwrap();
        let mut present: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        present.sort();
        let mut expected: Vec<String> = files.iter().map(|(f, _)| f.clone()).collect();
        expected.sort();
        assert_eq!(present, expected);
        for (file, bytes) in &files {
            assert!(std::fs::read(dir.join(file)).unwrap() == *bytes, "{file}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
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
