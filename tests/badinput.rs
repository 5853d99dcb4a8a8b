//! Scenes and settings from anywhere: each bad input is a clear error naming the file, or
//! a stated, warned fallback, before any work. (Missing MTL files and textures, and
//! textures that are not PNG, are covered in `tracer.rs` and `cli.rs`.)

use std::path::Path;

use crate::support::{piaf, stderr, temp_dir};

const MTL: &str = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\nKe 10 10 10\n";

/// A floor and a small light above it, plus `extra_vertices` and `extra_faces`.
fn write_scene(dir: &Path, name: &str, extra_vertices: &str, extra_faces: &str) -> String {
    let obj = format!(
        "mtllib m.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nv -0.2 2 -0.2\nv 0.2 2 -0.2\nv 0.2 2 0.2\n{extra_vertices}\nusemtl white\nf 1 2 3\nf 1 3 4\n{extra_faces}\nusemtl light\nf 5 7 6\n"
    );
    std::fs::write(dir.join("m.mtl"), MTL).unwrap();
    let path = dir.join(format!("{name}.obj"));
    std::fs::write(&path, obj).unwrap();
    path.to_str().unwrap().to_string()
}

fn write_camera(dir: &Path, eye: &str, target: &str, up: &str, size: (u32, u32)) -> String {
    let json = format!(
        r#"{{"eye": {eye}, "target": {target}, "up": {up}, "fov_y_deg": 45, "width": {}, "height": {}}}"#,
        size.0, size.1
    );
    let path = dir.join("camera.json");
    std::fs::write(&path, json).unwrap();
    path.to_str().unwrap().to_string()
}

/// Renders `obj` with `camera` and `more` arguments at 4 spp.
fn render(dir: &Path, obj: &str, camera: &str, more: &[&str]) -> (Option<i32>, String, bool) {
    let out = dir.join("out.capture");
    let _ = std::fs::remove_file(&out);
    let mut args = vec!["render", obj, "--camera", camera];
    if !more.contains(&"--spp") {
        args.extend_from_slice(&["--spp", "4"]);
    }
    args.extend_from_slice(more);
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    let o = piaf(&args);
    (o.status.code(), stderr(&o), out.exists())
}

#[test]
fn bad_geometry_is_an_error_naming_the_file_or_a_warned_fallback() {
    let dir = temp_dir();
    let d = dir.path();
    let camera = write_camera(d, "[0, 1, -3]", "[0, 0, 0]", "[0, 1, 0]", (8, 8));
    for (name, vertices, faces, expect) in [
        ("nan", "v nan 0 0", "f 8 1 2", "not finite"),
        ("infinite", "v inf 0 0", "f 8 1 2", "not finite"),
        ("range", "", "f 1 2 99", "out of bounds"),
    ] {
        let obj = write_scene(d, name, vertices, faces);
        let (code, err, written) = render(d, &obj, &camera, &[]);
        assert_eq!(code, Some(1), "{name}: {err}");
        assert!(err.contains(&format!("{name}.obj")), "{name}: {err}");
        assert!(err.contains(expect), "{name}: {err}");
        assert!(!written, "{name}: nothing is written");
    }
    // Zero-area triangles (a repeated vertex, and three collinear ones) are dropped with a
    // warning naming the file; the rest renders.
    let obj = write_scene(d, "degenerate", "v 1 0 -1\nv 0 0 -1", "f 1 2 8\nf 1 9 2");
    let (code, err, written) = render(d, &obj, &camera, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("degenerate.obj: dropped 2 degenerate (zero-area) triangles"),
        "{err}"
    );
    assert!(written);
    // No light at all.
    std::fs::write(
        d.join("dark.obj"),
        "mtllib m.mtl\nv -1 0 -1\nv 1 0 -1\nv 1 0 1\nusemtl white\nf 1 2 3\n",
    )
    .unwrap();
    let (code, err, _) = render(d, d.join("dark.obj").to_str().unwrap(), &camera, &[]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("dark.obj") && err.contains("no emissive"),
        "{err}"
    );
}

#[test]
fn bad_cameras_are_errors_or_warnings() {
    let dir = temp_dir();
    let d = dir.path();
    let obj = write_scene(d, "floor", "", "");
    // Up parallel to the view direction, and a zero-size image: errors naming camera.json.
    for (up, size, expect) in [
        ("[0, 1, 0]", (8, 8), None),
        (
            "[0, 4, -12]",
            (8, 8),
            Some("parallel to the view direction"),
        ),
        ("[0, 1, 0]", (0, 8), Some("at least 1 × 1")),
    ] {
        let camera = write_camera(d, "[0, 1, -3]", "[0, 0, 0]", up, size);
        let (code, err, written) = render(d, &obj, &camera, &[]);
        match expect {
            None => assert_eq!(code, Some(0), "{err}"),
            Some(expect) => {
                assert_eq!(code, Some(1), "{up}: {err}");
                assert!(err.contains("camera.json") && err.contains(expect), "{err}");
                assert!(!written);
            }
        }
    }
    // A camera looking away from everything: a warning, then the (black) render.
    let camera = write_camera(d, "[0, 1, -3]", "[0, 1, -10]", "[0, 1, 0]", (8, 8));
    let (code, err, _) = render(d, &obj, &camera, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("warning: no camera ray"), "{err}");
    // A camera inside a closed box whose faces point outward: a warning.
    let mut obj = String::from("mtllib m.mtl\n");
    for z in [-1, 1] {
        for (x, y) in [(-1, -1), (1, -1), (1, 1), (-1, 1)] {
            obj += &format!("v {x} {y} {z}\n");
        }
    }
    obj += "usemtl light\nf 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nusemtl white\n";
    obj += "f 1 6 5\nf 1 2 6\nf 4 7 3\nf 4 8 7\nf 1 8 4\nf 1 5 8\nf 2 7 6\nf 2 3 7\n";
    std::fs::write(d.join("box.obj"), obj).unwrap();
    let camera = write_camera(d, "[0, 0, 0]", "[0, 0, 1]", "[0, 1, 0]", (8, 8));
    let (code, err, _) = render(d, d.join("box.obj").to_str().unwrap(), &camera, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("inside an object"), "{err}");
}

#[test]
fn absurd_sizes_and_sample_counts_are_refused_before_any_allocation() {
    let dir = temp_dir();
    let d = dir.path();
    let obj = write_scene(d, "floor", "", "");
    let camera = write_camera(d, "[0, 1, -3]", "[0, 0, 0]", "[0, 1, 0]", (8, 8));
    for (more, expect) in [
        (&["--width", "0"][..], "each side must lie in 1..=65536"),
        (
            &["--height", "65537"][..],
            "each side must lie in 1..=65536",
        ),
        // Accepted by the format, but ~11 000 GiB: refused against this machine's memory.
        (
            &["--width", "65536", "--height", "65536"][..],
            "GiB of memory",
        ),
        (&["--spp", "0"][..], "spp = 0"),
        (&["--spp", "2147483648"][..], "the 31-bit cluster count"),
    ] {
        let (code, err, written) = render(d, &obj, &camera, more);
        // A value out of its range is a usage error (2); a render too big for this
        // machine's memory fails on the environment (1).
        let usage = if expect == "GiB of memory" { 1 } else { 2 };
        assert_eq!(code, Some(usage), "{more:?}: {err}");
        assert!(err.contains(expect), "{more:?}: {err}");
        assert!(!written);
    }
}

/// Issue 14: `Pr nan` was accepted (a NaN survives clamping) and finite but huge `Ke` or
/// `Kd` overflowed the f32 cluster sums: the render exited 0 with a capture its own
/// verify rejected. Every MTL number piaf uses is now checked against its range, and the
/// error names the MTL file and line.
#[test]
fn mtl_numbers_out_of_range_are_refused_with_file_and_line() {
    let dir = temp_dir();
    let d = dir.path();
    let obj = write_scene(d, "floor", "", "");
    let camera = write_camera(d, "[0, 1, -3]", "[0, 0, 0]", "[0, 1, 0]", (8, 8));
    for (white, expect) in [
        (
            "Pm 1\nPr nan",
            "line 3: material \"white\": Pr NaN must be in 0..=1",
        ),
        (
            "Pm 1\nPr 2",
            "line 3: material \"white\": Pr 2 must be in 0..=1",
        ),
        (
            "Pm inf",
            "line 2: material \"white\": Pm inf must be in 0..=1",
        ),
        ("Kd 1e30 0.5 0.5", "line 2: material \"white\": Kd"),
        ("Ks 0.5 -1 0.5", "line 2: material \"white\": Ks"),
        ("illum 7\nNi 1e30", "line 3: material \"white\": Ni"),
    ] {
        let mtl = format!("newmtl white\n{white}\nnewmtl light\nKe 10 10 10\n");
        std::fs::write(d.join("m.mtl"), mtl).unwrap();
        let (code, err, written) = render(d, &obj, &camera, &[]);
        assert_eq!(code, Some(1), "{white}: {err}");
        assert!(
            err.contains("m.mtl: ") && err.contains(expect),
            "{white}: {err}"
        );
        assert!(!written, "{white}: nothing is written");
    }
    // Radiance no f32 cluster sum can hold, on the light's line.
    let mtl = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\n\nKe 1e30 1e30 1e30\n";
    std::fs::write(d.join("m.mtl"), mtl).unwrap();
    let (code, err, written) = render(d, &obj, &camera, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("m.mtl: line 5: material \"light\": Ke") && err.contains("overflows"),
        "{err}"
    );
    assert!(!written);
}

/// Issue 14: an eye at 3e38 was refused with "target must differ from eye".
#[test]
fn a_camera_with_huge_coordinates_is_refused_as_too_large() {
    let dir = temp_dir();
    let d = dir.path();
    let obj = write_scene(d, "floor", "", "");
    let camera = write_camera(d, "[3e38, 1, -3]", "[0, 0, 0]", "[0, 1, 0]", (8, 8));
    let (code, err, written) = render(d, &obj, &camera, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("camera.json") && err.contains("coordinates too large"),
        "{err}"
    );
    assert!(!written);
}

/// A scene may name any path: a device such as `/dev/zero` was read without end (found
/// while writing the scene fuzzer). Inputs must be regular files.
#[cfg(unix)]
#[test]
fn scene_inputs_that_are_not_regular_files_are_refused() {
    let dir = temp_dir();
    let d = dir.path();
    let camera = write_camera(d, "[0, 1, -3]", "[0, 0, 0]", "[0, 1, 0]", (8, 8));
    let obj = write_scene(d, "floor", "", "");
    let text = std::fs::read_to_string(&obj).unwrap();
    std::fs::write(&obj, text.replace("mtllib m.mtl", "mtllib /dev/zero")).unwrap();
    let (code, err, written) = render(d, &obj, &camera, &[]);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("/dev/zero") && err.contains("not a regular file"),
        "{err}"
    );
    assert!(!written);
}

/// The scene fuzzer's cut of its input (`fuzz/fuzz_targets/scene.rs`; the same few
/// lines): NUL bytes separate the OBJ, the MTL, `camera.json`, `scene.toml` and the PNG.
fn load_fuzz_scene(dir: &Path, data: &[u8]) {
    const FILES: [&str; 5] = ["a.obj", "m.mtl", "camera.json", "scene.toml", "t.png"];
    let mut parts = data.splitn(FILES.len(), |&b| b == 0);
    for name in FILES {
        std::fs::write(dir.join(name), parts.next().unwrap_or(&[])).unwrap();
    }
    let _ = piaf_tracer::Scene::from_obj(&dir.join("a.obj"), &dir.join("camera.json"));
    let _ = piaf_tracer::Scene::from_scene_file(&dir.join("scene.toml"));
}

/// The inputs of `target` (`scene`, `exr`) in the fuzzer's corpus, and the crashes it
/// found (`fuzz/regressions/<target>-*`).
fn fuzz_inputs(target: &str) -> Vec<Vec<u8>> {
    let root = crate::support::repo_root().join("fuzz");
    let mut paths: Vec<_> = std::fs::read_dir(root.join("corpus").join(target))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    paths.extend(
        std::fs::read_dir(root.join("regressions"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with(&format!("{target}-")))
            }),
    );
    paths.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// The scene fuzzer's corpus and regressions load to a scene or an error, never a panic.
#[test]
fn scene_fuzzer_regressions_and_seeds_never_panic() {
    let dir = temp_dir();
    let inputs = fuzz_inputs("scene");
    for data in &inputs {
        load_fuzz_scene(dir.path(), data);
    }
    assert!(inputs.len() >= 5, "{} inputs", inputs.len());
}

/// The EXR fuzzer's corpus and regressions read to an image or an error, never a panic,
/// as images and as bands.
#[test]
fn exr_fuzzer_regressions_and_seeds_never_panic() {
    let dir = temp_dir();
    let path = dir.path().join("input.exr");
    let inputs = fuzz_inputs("exr");
    let mut read = 0;
    for data in &inputs {
        std::fs::write(&path, data).unwrap();
        read += piaf_metrics::read_exr(&path).is_ok() as usize;
        let _ = piaf_metrics::read_exr_band(&path);
    }
    assert!(inputs.len() >= 5, "{} inputs", inputs.len());
    assert!(read >= 5, "the seeds are valid EXRs: {read} read");
}

/// A light whose winding faces away from every surface (as exports often are) lights
/// nothing: the render says so, naming the light and the fix; the right winding does not.
#[test]
fn a_light_that_lights_nothing_is_named_with_the_fix() {
    let dir = temp_dir();
    let d = dir.path();
    let camera = write_camera(d, "[0, 1, -3]", "[0, 0, 0]", "[0, 1, 0]", (8, 8));
    // The helper's light, `f 5 7 6`, is wound to face up (+y), away from the floor under
    // it: it lights nothing (the tests above only need the scene to load).
    let away = write_scene(d, "away", "", "");
    let (code, err, _) = render(d, &away, &camera, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("warning: light \"light\" faces away from every surface")
            && err.contains("reverse the vertex order"),
        "{err}"
    );
    // Wound the other way it faces the floor: no warning.
    let toward = std::fs::read_to_string(&away)
        .unwrap()
        .replace("f 5 7 6", "f 5 6 7");
    let path = d.join("toward.obj");
    std::fs::write(&path, toward).unwrap();
    let (code, err, _) = render(d, path.to_str().unwrap(), &camera, &[]);
    assert_eq!(code, Some(0), "{err}");
    assert!(!err.contains("faces away"), "{err}");
}
