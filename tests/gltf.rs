//! glTF input against the OBJ path (issue 16): scenegen writes the Cornell box also as
//! glTF (a `.gltf` with a `.bin` beside it, never committed), from the same data and the
//! same f32 values; both must load to the same scene and render to the same image, bit
//! for bit. A wrong axis, winding (the light would face away), unit or colour space
//! would change it; the quadrant means say which part of the image differs.

use piaf_tracer::{RenderControl, RenderSettings, Scene, render};

use crate::support::{repo_root, temp_dir};

fn render_32(scene: &Scene) -> Vec<[f32; 3]> {
    render_32_seed(scene, 7)
}

fn render_32_seed(scene: &Scene, seed: u64) -> Vec<[f32; 3]> {
    let mut s = RenderSettings::defaults_for(scene);
    (s.width, s.height, s.spp, s.seed) = (32, 32, 16, seed);
    // glTF has no path length: both renders use the same, not their files' defaults.
    s.path.max_depth = 12;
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

/// The glTF and bin files of the Cornell box, written to `dir`; returns the JSON.
fn cornell_gltf(dir: &std::path::Path) -> serde_json::Value {
    let files = piaf_scenegen::gltf_scene_files("cornell").unwrap();
    piaf_scenegen::write_scene_files(dir, &files).unwrap();
    serde_json::from_slice(&files[0].1).unwrap()
}

/// The same box as one `.glb` (JSON chunk, then the buffer as the binary chunk) renders
/// to the same image as the `.gltf`.
#[test]
fn the_cornell_box_as_glb_renders_as_its_gltf() {
    let dir = temp_dir();
    let mut json = cornell_gltf(dir.path());
    let bin = std::fs::read(dir.path().join("cornell.bin")).unwrap();
    json["buffers"][0].as_object_mut().unwrap().remove("uri");
    let mut text = serde_json::to_vec(&json).unwrap();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let mut blob = bin.clone();
    while !blob.len().is_multiple_of(4) {
        blob.push(0);
    }
    let mut glb = Vec::new();
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&((12 + 8 + text.len() + 8 + blob.len()) as u32).to_le_bytes());
    glb.extend_from_slice(&(text.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&text);
    glb.extend_from_slice(&(blob.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"BIN\0");
    glb.extend_from_slice(&blob);
    let glb_path = dir.path().join("box.glb");
    std::fs::write(&glb_path, glb).unwrap();
    let a = Scene::from_gltf(&glb_path, None).unwrap();
    let b = Scene::from_gltf(&dir.path().join("cornell.gltf"), None).unwrap();
    assert!(render_32(&a) == render_32(&b));
}

/// The whole box, camera included, under a parent node that rotates it 90° about y,
/// scales it from millimetres to metres and moves it: the camera sees the same box, so
/// the image is the same up to rounding (same seed, so nearly the same paths); a
/// transform applied in the wrong order, or a unit lost, would move or lose it.
#[test]
fn the_cornell_box_under_a_rotated_scaled_parent_node_renders_the_same() {
    let dir = temp_dir();
    let mut json = cornell_gltf(dir.path());
    let n = json["nodes"].as_array().unwrap().len();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    json["nodes"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({
            "name": "root",
            "children": (0..n).collect::<Vec<_>>(),
            "translation": [3.0, -1.0, 2.0],
            "rotation": [0.0, s, 0.0, s],
            "scale": [0.001, 0.001, 0.001],
        }));
    json["scenes"][0]["nodes"] = serde_json::json!([n]);
    let moved = dir.path().join("moved.gltf");
    std::fs::write(&moved, serde_json::to_vec(&json).unwrap()).unwrap();
    let a = render_32(&Scene::from_gltf(&moved, None).unwrap());
    let b = render_32(&Scene::from_gltf(&dir.path().join("cornell.gltf"), None).unwrap());
    let plain = Scene::from_gltf(&dir.path().join("cornell.gltf"), None).unwrap();
    assert_within_noise("moved cornell", &a, &b, &render_32_seed(&plain, 8));
}

/// `a` is `b` up to noise: per quadrant and channel the mean pixel difference is within
/// four standard errors (a paired test: where paths diverge, the two renders are
/// independent noise), and the relMSE of `a` against `b` is below that of `b_other_seed`
/// against `b`, the noise level.
fn assert_within_noise(what: &str, a: &[[f32; 3]], b: &[[f32; 3]], b_other_seed: &[[f32; 3]]) {
    for q in 0..4 {
        for k in 0..3 {
            let d: Vec<f64> = (0..a.len())
                .filter(|i| ((i / 32 >= 16) as usize * 2 + (i % 32 >= 16) as usize) == q)
                .map(|i| a[i][k] as f64 - b[i][k] as f64)
                .collect();
            let m = d.iter().sum::<f64>() / d.len() as f64;
            let var = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (d.len() - 1) as f64;
            let se = (var / d.len() as f64).sqrt();
            assert!(
                m.abs() <= 4.0 * se + 1e-4,
                "{what}: quadrant {q} channel {k}: mean difference {m} ± {se}"
            );
        }
    }
    let rel_mse = |a: &[[f32; 3]], b: &[[f32; 3]]| {
        a.iter()
            .zip(b)
            .flat_map(|(x, y)| (0..3).map(move |k| (x[k] as f64, y[k] as f64)))
            .map(|(x, y)| (x - y).powi(2) / (y * y + 1e-2))
            .sum::<f64>()
            / (a.len() * 3) as f64
    };
    let (got, noise) = (rel_mse(a, b), rel_mse(b_other_seed, b));
    assert!(
        got < noise,
        "{what}: relMSE {got} against a noise level of {noise}"
    );
}

/// `piaf render model.gltf` works from the command line, with no camera file.
#[test]
fn piaf_render_takes_a_gltf_file() {
    let dir = temp_dir();
    cornell_gltf(dir.path());
    let gltf = dir.path().join("cornell.gltf");
    let out = dir.path().join("box.capture");
    let o = crate::support::piaf(&[
        "render",
        gltf.to_str().unwrap(),
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", crate::support::stderr(&o));
    assert!(out.is_file());
}

/// Every bundled scene as glTF: the same materials (conductors, mirror, glass, textures,
/// several lights) and, at 32 × 32, an image within the noise of the OBJ's, with the
/// same quadrant means to the noise (a texture read as linear, or its v not flipped,
/// would change the textured spheres).
#[test]
fn every_bundled_scene_as_gltf_renders_as_its_obj() {
    for name in piaf_scenegen::SCENE_NAMES {
        let dir = temp_dir();
        let files = piaf_scenegen::gltf_scene_files(name).unwrap();
        piaf_scenegen::write_scene_files(dir.path(), &files).unwrap();
        let gltf = Scene::from_gltf(&dir.path().join(format!("{name}.gltf")), None).unwrap();
        let obj =
            Scene::from_scene_file(&repo_root().join(format!("scenes/{name}/scene.toml"))).unwrap();
        assert_eq!(gltf.materials, obj.materials, "{name}");
        let (a, b) = (render_32(&gltf), render_32(&obj));
        // Bit for bit where no UV is involved; v → 1 − v → 1 − (1 − v) rounds in f32.
        if a != b {
            assert_within_noise(name, &a, &b, &render_32_seed(&obj, 8));
        }
    }
}
