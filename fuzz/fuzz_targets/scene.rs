//! Any bytes, cut at NUL bytes into an OBJ, its MTL, a `camera.json`, a `scene.toml` and a
//! PNG texture (the rest), written to a scratch folder and loaded with
//! `Scene::from_obj` and `Scene::from_scene_file`: a scene or a `SceneError`, never a
//! panic, an out-of-bounds read or an unbounded allocation. `tests/badinput.rs` replays
//! the corpus with the same cut.

#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use piaf_tracer::Scene;

/// The file names the parts are written to; the OBJ names the MTL as `m.mtl`, the MTL the
/// texture as `t.png` and `scene.toml` the OBJ as `a.obj` if they want to.
const FILES: [&str; 5] = ["a.obj", "m.mtl", "camera.json", "scene.toml", "t.png"];

fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("piaf-fuzz-scene-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a scratch folder");
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let dir = scratch();
    let mut parts = data.splitn(FILES.len(), |&b| b == 0);
    for name in FILES {
        let part = parts.next().unwrap_or(&[]);
        std::fs::write(dir.join(name), part).expect("writing a scratch file");
    }
    let _ = Scene::from_obj(&dir.join("a.obj"), &dir.join("camera.json"));
    let _ = Scene::from_scene_file(&dir.join("scene.toml"));
});
