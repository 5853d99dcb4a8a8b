//! glTF input against the OBJ path (issue 16): scenegen writes the Cornell box also as
//! glTF (a `.gltf` with a `.bin` beside it, never committed), from the same data and the
//! same f32 values; both must load to the same scene and render to the same image, bit
//! for bit. A wrong axis, winding (the light would face away), unit or colour space
//! would change it; the quadrant means say which part of the image differs.

use piaf_tracer::{RenderControl, RenderSettings, Scene, render};

use crate::support::{repo_root, temp_dir};

fn render_32(scene: &Scene) -> Vec<[f32; 3]> {
    let mut s = RenderSettings::defaults_for(scene);
    (s.width, s.height, s.spp, s.seed) = (32, 32, 16, 7);
    render(scene, &s, &RenderControl::default()).unwrap().image
}

/// The mean colour of each quadrant (top left, top right, bottom left, bottom right).
fn quadrant_means(image: &[[f32; 3]]) -> [[f64; 3]; 4] {
    let mut sums = [[0.0f64; 3]; 4];
    for (i, c) in image.iter().enumerate() {
        let (x, y) = (i % 32, i / 32);
        let q = (y >= 16) as usize * 2 + (x >= 16) as usize;
        for k in 0..3 {
            sums[q][k] += c[k] as f64 / 256.0;
        }
    }
    sums
}

#[test]
fn the_cornell_box_as_gltf_renders_as_its_obj_bit_for_bit() {
    let dir = temp_dir();
    let files = piaf_scenegen::gltf_scene_files("cornell").unwrap();
    piaf_scenegen::write_scene_files(dir.path(), &files).unwrap();
    let gltf = Scene::from_gltf(&dir.path().join("cornell.gltf"), None).unwrap();
    let obj = Scene::from_scene_file(&repo_root().join("scenes/cornell/scene.toml")).unwrap();
    assert!(gltf.warnings.is_empty(), "{:?}", gltf.warnings);
    assert_eq!(gltf.camera.eye, obj.camera.eye);
    assert_eq!(gltf.camera.fov_y_deg, obj.camera.fov_y_deg);
    assert_eq!(gltf.materials.len(), obj.materials.len());
    for (a, b) in gltf.materials.iter().zip(&obj.materials) {
        assert_eq!(a, b);
    }
    let (a, b) = (render_32(&gltf), render_32(&obj));
    let (qa, qb) = (quadrant_means(&a), quadrant_means(&b));
    assert_eq!(qa, qb, "quadrant means, glTF vs OBJ");
    assert!(a == b, "the glTF render differs from the OBJ render");
    // Not a black or uniform image: the red wall (x ≈ 556) is on the left.
    assert!(qa[0][0] > qa[1][0] && qa[1][1] > qa[0][1], "{qa:?}");
}

#[test]
fn load_scene_takes_a_gltf_path_and_a_camera_json_overrides_its_size() {
    let dir = temp_dir();
    let files = piaf_scenegen::gltf_scene_files("cornell").unwrap();
    piaf_scenegen::write_scene_files(dir.path(), &files).unwrap();
    let path = dir.path().join("cornell.gltf");
    let scene = piaf_tracer::load_scene(path.to_str().unwrap(), None).unwrap();
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    let camera = dir.path().join("size.json");
    std::fs::write(&camera, r#"{"width": 40, "height": 30}"#).unwrap();
    let scene = piaf_tracer::load_scene(path.to_str().unwrap(), Some(&camera)).unwrap();
    assert_eq!((scene.camera.width, scene.camera.height), (40, 30));
    // A JPEG-free, regular-file-only load: a folder named like the buffer is refused.
    std::fs::remove_file(dir.path().join("cornell.bin")).unwrap();
    std::fs::create_dir(dir.path().join("cornell.bin")).unwrap();
    let e = Scene::from_gltf(&path, None).err().unwrap();
    assert!(
        e.to_string().contains("cornell.bin") && e.to_string().contains("not a regular file"),
        "{e}"
    );
}
