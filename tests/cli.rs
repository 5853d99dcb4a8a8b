//! The `piaf` command line end to end: `inspect` and `compare` on captures written
//! through the format crate's public writer, and the errors users see on bad input.

use piaf_format::{Capture, CaptureStatistics, random_capture};

use crate::support::{piaf, stderr, stdout, temp_dir};

/// Also leaves a capture at `target/tmp/example.capture` for the README's
/// "inspect a capture produced by the test suite".
#[test]
fn inspect_verify_reports_the_table_2_statistics() {
    let dir = temp_dir();
    let path = dir.path().join("r.capture");
    let data = random_capture(16, 8, 3, 8, 12, 3);
    data.write_atomic(&path).unwrap();
    data.write_atomic(&std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("example.capture"))
        .unwrap();
    let stats = CaptureStatistics::of(&Capture::open(&path).unwrap());

    let o = piaf(&["inspect", "--verify", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("16 × 8 pixels, 3 layers, 12 spp"), "{text}");
    assert!(
        text.contains(&format!("clusters            {} (", stats.n_clusters)),
        "{text}"
    );
    assert!(text.contains("verify       ok"), "{text}");

    let o = piaf(&["inspect", "--json", path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["statistics"]["n_clusters"], stats.n_clusters);
    assert_eq!(v["statistics"]["n_samples"], 16 * 8 * 3 * 12);
    assert_eq!(
        v["statistics"]["n_outlier_samples"],
        stats.n_outlier_samples
    );
    assert_eq!(v["header"]["width"], 16);
    assert_eq!(v["sections"].as_array().unwrap().len(), 8);
    assert_eq!(v["verified"], false);
    let histogram: u64 = v["statistics"]["clusters_per_pixel_layer"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(
        histogram,
        16 * 8 * 3,
        "every pixel layer is in the histogram"
    );
}

#[test]
fn inspect_of_a_damaged_capture_exits_1_naming_file_and_problem() {
    let dir = temp_dir();
    let path = dir.path().join("bad.capture");
    let mut bytes = random_capture(4, 4, 3, 8, 4, 5).to_bytes().unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0x40; // inside the SPP section: only --verify sees it
    std::fs::write(&path, &bytes).unwrap();

    let o = piaf(&["inspect", path.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "a CRC'd section is not read without --verify"
    );
    let o = piaf(&["inspect", "--verify", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("bad.capture") && err.contains("\"SPP\" checksum"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    bytes.truncate(100);
    std::fs::write(&path, &bytes).unwrap();
    let o = piaf(&["inspect", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("truncated"), "{}", stderr(&o));

    let o = piaf(&["inspect", dir.path().join("none.capture").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("none.capture"), "{}", stderr(&o));
}

#[test]
fn compare_lists_header_layer_and_radiance_differences() {
    let dir = temp_dir();
    let a = dir.path().join("a.capture");
    let b = dir.path().join("b.capture");
    random_capture(8, 8, 3, 8, 8, 1).write_atomic(&a).unwrap();
    random_capture(8, 8, 3, 8, 8, 2).write_atomic(&b).unwrap();

    let o = piaf(&[
        "compare",
        a.to_str().unwrap(),
        a.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let same: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(same["header"].as_array().unwrap().len(), 0);
    assert_eq!(same["radiance"]["max_abs"], 0.0);

    let o = piaf(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let diff: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let fields: Vec<&str> = diff["header"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["field"].as_str().unwrap())
        .collect();
    assert_eq!(
        fields,
        ["scene.name", "seed"],
        "only the seed and name differ"
    );
    assert!(diff["radiance"]["mean_abs"].as_f64().unwrap() > 0.0);
    assert_eq!(diff["layers"].as_array().unwrap().len(), 3);

    let o = piaf(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert!(stdout(&o).contains("2 fields differ"), "{}", stdout(&o));
}

#[test]
fn compare_refuses_different_resolutions() {
    let dir = temp_dir();
    let a = dir.path().join("a.capture");
    let b = dir.path().join("b.capture");
    random_capture(8, 8, 3, 8, 4, 1).write_atomic(&a).unwrap();
    random_capture(8, 4, 3, 8, 4, 1).write_atomic(&b).unwrap();
    let o = piaf(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("different resolutions"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("8 × 4"), "{}", stderr(&o));
}

#[test]
fn render_writes_a_verified_capture_an_exr_and_a_png() {
    let dir = temp_dir();
    let out = dir.path().join("cornell.capture");
    let root = crate::support::repo_root();
    let o = std::process::Command::new(crate::support::piaf_bin())
        .current_dir(root)
        .args([
            "render", "cornell", "--spp", "4", "--width", "16", "--height", "12", "--seed", "3",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let c = Capture::open(&out).unwrap();
    c.verify().unwrap();
    assert_eq!(
        (
            c.header().width,
            c.header().height,
            c.header().samples_per_pixel
        ),
        (16, 12, 4)
    );
    assert_eq!(c.header().scene.name, "cornell");
    assert!(c.header().scene.content_hash.starts_with("sha256:"));
    assert!(std::fs::metadata(out.with_extension("exr")).unwrap().len() > 16 * 12 * 12);
    let png = std::fs::read(out.with_extension("png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 3, "no temporary files left: {names:?}");
}

#[test]
fn render_refuses_bad_input_before_work() {
    let dir = temp_dir();
    let out = dir.path().join("x.capture");
    let out = out.to_str().unwrap();
    let cases: [(&[&str], &str); 5] = [
        (&["render", "no-such-scene", "--out", out], "no scene"),
        (&["render", "model.obj", "--out", out], "needs --camera"),
        (
            &["render", "cornell", "--spp", "0", "--out", out],
            "spp = 0",
        ),
        (&["render", "cornell", "--mu=-1", "--out", out], "mu = -1"),
        (
            &["render", "cornell", "--max-clusters", "0", "--out", out],
            "max clusters = 0",
        ),
    ];
    for (args, needle) in cases {
        let o = std::process::Command::new(crate::support::piaf_bin())
            .current_dir(crate::support::repo_root())
            .args(args)
            .output()
            .unwrap();
        // A scene that cannot be loaded fails on the input (1); a value out of its range
        // is a usage error (2).
        let code = if args[1] == "cornell" { 2 } else { 1 };
        assert_eq!(o.status.code(), Some(code), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
        assert!(!std::path::Path::new(out).exists());
    }
}

#[test]
fn render_of_an_obj_with_a_missing_mtl_names_the_file() {
    let dir = temp_dir();
    let obj = dir.path().join("m.obj");
    std::fs::write(
        &obj,
        "mtllib missing.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    )
    .unwrap();
    let cam = dir.path().join("camera.json");
    std::fs::write(
        &cam,
        r#"{"eye":[0,0,3],"target":[0,0,0],"up":[0,1,0],"fov_y_deg":40,"width":8,"height":8}"#,
    )
    .unwrap();
    let out = dir.path().join("m.capture");
    let o = piaf(&[
        "render",
        obj.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("missing.mtl"), "{}", stderr(&o));
}

/// Ctrl-C (SIGINT) during a render finishes the batch and writes a valid capture of the
/// samples done.
#[cfg(unix)]
#[test]
fn interrupted_render_writes_the_samples_done() {
    use std::io::{BufRead, BufReader};
    let dir = temp_dir();
    let out = dir.path().join("i.capture");
    let mut child = std::process::Command::new(crate::support::piaf_bin())
        .current_dir(crate::support::repo_root())
        .args([
            "render", "cornell", "--spp", "2000000", "--width", "8", "--height", "8", "--out",
        ])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    assert!(line.contains("rendering cornell"), "{line}");
    std::thread::sleep(std::time::Duration::from_millis(300));
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    let status = child.wait().unwrap();
    // Stopped by Ctrl-C after writing the samples done: 130, as shells expect.
    assert_eq!(status.code(), Some(130), "{rest}");
    assert!(rest.contains("interrupted"), "{rest}");
    let c = Capture::open(&out).unwrap();
    c.verify().unwrap();
    let spp = c.header().samples_per_pixel;
    assert!(
        spp > 0 && spp < 2_000_000 && spp.is_multiple_of(4),
        "{spp} spp"
    );
    assert!(c.sample_count().iter().all(|&n| n == spp));
}

#[test]
fn reject_writes_a_new_capture_with_outlier_bits_and_leaves_the_input_alone() {
    let dir = temp_dir();
    let input = dir.path().join("in.capture");
    let out = dir.path().join("out.capture");
    let mut data = random_capture(12, 12, 3, 8, 8, 21);
    for c in &mut data.clusters {
        c.set_outlier(false);
    }
    data.write_atomic(&input).unwrap();
    let before = std::fs::read(&input).unwrap();
    let o = piaf(&[
        "reject",
        input.to_str().unwrap(),
        "--density",
        "16",
        "--sigma",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&input).unwrap(), before);
    let c = Capture::open(&out).unwrap();
    c.verify().unwrap();
    assert!(
        c.clusters().iter().any(|k| k.is_outlier()),
        "d = 16 in a 3×3 window flags something"
    );
    assert_eq!(
        c.header()
            .metadata
            .get("rejection.density")
            .map(String::as_str),
        Some("16")
    );
    // The same bits as the library computes.
    let fresh = piaf_rejection::find_outliers(
        &Capture::open(&input).unwrap(),
        &piaf_rejection::RejectionParams {
            density: 16,
            mu: 0.5,
            window_px: 3,
            radiance_test: true,
            graded: false,
        },
    )
    .unwrap();
    assert_eq!(
        c.clusters()
            .iter()
            .map(|k| k.is_outlier())
            .collect::<Vec<_>>(),
        fresh
    );

    // --in-place replaces the file atomically; it is never the default.
    let o = piaf(&["reject", input.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "--out or --in-place is required");
    let o = piaf(&["reject", input.to_str().unwrap(), "--in-place"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = Capture::open(&input).unwrap();
    c.verify().unwrap();
    // Without --density, d is the capture's 8 samples per pixel (clamped to 4..=16).
    let density = c.header().metadata.get("rejection.density").cloned();
    assert_eq!(density.as_deref(), Some("8"));
    let graded = c.header().metadata.get("rejection.graded").cloned();
    assert_eq!(graded.as_deref(), Some("true"), "the default d is graded");
    let default = piaf_rejection::RejectionParams {
        window_px: 11,
        ..piaf_rejection::RejectionParams::for_samples(8)
    };
    // `out` holds the same clusters; find_outliers ignores their flags.
    let fresh = piaf_rejection::find_outliers(&Capture::open(&out).unwrap(), &default).unwrap();
    let bits: Vec<bool> = c.clusters().iter().map(|k| k.is_outlier()).collect();
    assert_eq!(bits, fresh);
}

#[test]
fn filter_parameters_out_of_range_are_refused_before_work() {
    let dir = temp_dir();
    let input = dir.path().join("in.capture");
    random_capture(8, 8, 3, 8, 4, 2)
        .write_atomic(&input)
        .unwrap();
    let out = dir.path().join("o.exr");
    let cases: [(&[&str], &str); 8] = [
        (&["--sigma", "4"], "must be odd"),
        (&["--sigma", "0"], "must be odd"),
        (&["--mu=0"], "mu = 0"),
        (&["--mu=-1"], "mu = -1"),
        (&["--exposure=-1"], "exposure"),
        (&["--mixture-prior=-1"], "τ = -1"),
        (&["--mixture-prior=inf"], "τ = inf"),
        (&["--patch-radius", "3"], "patch radius = 3"),
    ];
    for (extra, needle) in cases {
        let mut args = vec![
            "filter",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = piaf(&args);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{extra:?}: a usage error: {}",
            stderr(&o)
        );
        assert!(stderr(&o).contains(needle), "{extra:?}: {}", stderr(&o));
        assert!(!out.exists());
    }
    let o = piaf(&[
        "filter",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--density=-1",
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "a negative density is a usage error: {}",
        stderr(&o)
    );
}

/// `filter --method oidn` without the `oidn` feature: exit 1 before any work, with an
/// error that names the feature and how to build with it. With the feature: an image,
/// from the path-traced image, or with --density from the image without its lone
/// outliers and, unless --no-energy-keep, their energy spread back over it.
#[test]
fn filter_method_oidn_needs_the_oidn_feature() {
    let dir = temp_dir();
    let input = dir.path().join("in.capture");
    random_capture(16, 16, 3, 8, 8, 4)
        .write_atomic(&input)
        .unwrap();
    let out = dir.path().join("o.exr");
    let filter = |extra: &[&str]| {
        let mut args = vec![
            "filter",
            input.to_str().unwrap(),
            "--method",
            "oidn",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        piaf(&args)
    };
    if piaf_filter::OIDN_AVAILABLE {
        // With noise removal the energy step spreads the rejected energy over OIDN's
        // input, unless --no-energy-keep.
        let spread = "their energy spread back first";
        for (extra, input, spreads) in [
            (&[][..], "OIDN on the path-traced image", false),
            (
                &["--density", "4"][..],
                "OIDN on the image without its lone outliers",
                true,
            ),
            (
                &["--density", "4", "--no-energy-keep"][..],
                "OIDN on the image without its lone outliers",
                false,
            ),
        ] {
            let o = filter(extra);
            assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
            assert!(stderr(&o).contains(input), "{extra:?}: {}", stderr(&o));
            assert_eq!(
                stderr(&o).contains(spread),
                spreads,
                "{extra:?}: {}",
                stderr(&o)
            );
            assert!(std::fs::metadata(&out).unwrap().len() > 16 * 16 * 3);
            std::fs::remove_file(&out).unwrap();
        }
    } else {
        let o = filter(&[]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("built without the `oidn` feature") && err.contains("--features oidn"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn render_takes_an_obj_with_a_camera_json() {
    let dir = temp_dir();
    let obj = crate::scenes::plane_under_light(dir.path(), 0.5, 1.0, 1.0, 1.0, 8);
    let out = dir.path().join("plane.capture");
    let o = piaf(&[
        "render",
        obj.to_str().unwrap(),
        "--camera",
        dir.path().join("camera.json").to_str().unwrap(),
        "--spp",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = Capture::open(&out).unwrap();
    c.verify().unwrap();
    assert_eq!(
        (c.header().width, c.header().height, c.header().max_depth),
        (8, 8, 2),
        "camera.json's size and max_depth"
    );
    assert_eq!(c.header().scene.name, "plane");
}

#[test]
fn filtering_a_damaged_capture_is_refused_with_the_reason() {
    let dir = temp_dir();
    let path = dir.path().join("d.capture");
    let mut bytes = random_capture(8, 8, 3, 8, 4, 3).to_bytes().unwrap();
    // A byte inside the CLUSTERS section (entry 1 of the table): only its CRC shows it.
    let at = crate::support::table_field(&bytes, 1, 24);
    let offset = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    bytes[offset + 5] ^= 0xff;
    std::fs::write(&path, &bytes).unwrap();
    let out = dir.path().join("o.exr");
    for args in [
        vec![
            "filter",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        vec![
            "reject",
            path.to_str().unwrap(),
            "--out",
            dir.path().join("n.capture").to_str().unwrap(),
        ],
    ] {
        let o = piaf(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert!(
            stderr(&o).contains("verifying") && stderr(&o).contains("\"CLUSTERS\" checksum"),
            "{}",
            stderr(&o)
        );
    }
    assert!(!out.exists() && !dir.path().join("n.capture").exists());
}

#[test]
fn metrics_measures_an_image_against_a_reference() {
    let dir = temp_dir();
    let (a, b) = (dir.path().join("a.capture"), dir.path().join("b.capture"));
    for (path, seed) in [(&a, "1"), (&b, "2")] {
        let o = std::process::Command::new(crate::support::piaf_bin())
            .current_dir(crate::support::repo_root())
            .args(["render", "cornell", "--width", "16", "--height", "16"])
            .args(["--spp", "4", "--seed", seed, "--out"])
            .arg(path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (ea, eb) = (a.with_extension("exr"), b.with_extension("exr"));
    let json = |test: &std::path::Path, reference: &std::path::Path| {
        let o = piaf(&[
            "metrics",
            test.to_str().unwrap(),
            reference.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_str::<serde_json::Value>(&stdout(&o)).unwrap()
    };
    let same = json(&ea, &ea);
    assert_eq!(same["metrics"]["rel_mse"], 0.0);
    assert_eq!(same["metrics"]["flip"], 0.0);
    assert_eq!(same["metrics"]["ssim"], 1.0);
    let other = json(&ea, &eb);
    for key in ["rel_mse", "smape", "flip"] {
        let v = other["metrics"][key].as_f64().unwrap();
        assert!(v > 0.0 && v.is_finite(), "{key} = {v}");
    }
    assert!(other["metrics"]["ssim"].as_f64().unwrap() < 1.0);
    // The error map: the image and a colour bar under it; black where the images agree.
    let (map, same_map) = (dir.path().join("map.png"), dir.path().join("same.png"));
    for (reference, out) in [(&eb, &map), (&ea, &same_map)] {
        let o = piaf(&[
            "metrics",
            ea.to_str().unwrap(),
            reference.to_str().unwrap(),
            "--error-map",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let decode = |p: &std::path::Path| {
        let img = image::open(p).unwrap().to_rgb8();
        (img.width(), img.height(), img.into_raw())
    };
    let (w, h, differs) = decode(&map);
    assert_eq!(w, 16);
    assert!(h > 16, "a colour bar under the 16 rows");
    let (_, _, agrees) = decode(&same_map);
    let image_bytes = 16 * 16 * 3;
    assert!(
        agrees[..image_bytes]
            .iter()
            .zip(&differs[..image_bytes])
            .all(|(a, d)| a <= d)
    );
    assert!(agrees[..image_bytes] != differs[..image_bytes]);
    // Sizes must match; the error names both files.
    let small = dir.path().join("small.capture");
    let o = std::process::Command::new(crate::support::piaf_bin())
        .current_dir(crate::support::repo_root())
        .args([
            "render", "cornell", "--width", "8", "--height", "8", "--spp", "1", "--out",
        ])
        .arg(&small)
        .output()
        .unwrap();
    assert!(o.status.success());
    let o = piaf(&[
        "metrics",
        ea.to_str().unwrap(),
        small.with_extension("exr").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("small.exr") && stderr(&o).contains("same size"));
}

/// `piaf inspect … | head` ends quietly when the reader closes the pipe.
#[test]
fn a_closed_stdout_pipe_ends_output_quietly() {
    let capture = temp_dir();
    let path = capture.path().join("t.capture");
    piaf_format::tiny_capture().write_atomic(&path).unwrap();
    let mut child = std::process::Command::new(crate::support::piaf_bin())
        .args(["inspect", "--json"])
        .arg(&path)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before piaf writes
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("internal error"), "{}", stderr(&o));
}

/// `piaf reference` renders once per scene and settings, then answers from its cache.
#[test]
fn reference_is_rendered_once_then_served_from_the_cache() {
    let dir = temp_dir();
    let scene = crate::support::repo_root().join("scenes/cornell/scene.toml");
    let run = |spp: &str| {
        let o = std::process::Command::new(crate::support::piaf_bin())
            .current_dir(dir.path())
            .arg("reference")
            .arg(&scene)
            .args(["--spp", spp, "--width", "8", "--height", "8"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        (stdout(&o).trim().to_string(), stderr(&o))
    };
    let (first, log) = run("8");
    assert!(log.contains("rendering the reference"), "{log}");
    let exr = dir.path().join(&first);
    let record: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(exr.with_file_name("reference.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        (record["spp"].as_u64(), record["width"].as_u64()),
        (Some(8), Some(8))
    );
    let (again, log) = run("8");
    assert_eq!(again, first);
    assert!(!log.contains("rendering the reference"), "{log}");
    let (other, log) = run("16");
    assert_ne!(other, first, "another spp is another reference");
    assert!(log.contains("rendering the reference"), "{log}");
}

/// A setting tuned with `piaf sweep` gives the image `piaf filter` gives with it (noise
/// removal, the filter and the energy step alike).
#[test]
fn sweep_and_filter_give_the_same_image_for_one_setting() {
    let dir = temp_dir();
    let input = dir.path().join("in.capture");
    let mut data = random_capture(16, 16, 3, 8, 8, 5);
    for c in &mut data.clusters {
        c.set_outlier(false);
    }
    data.write_atomic(&input).unwrap();
    let filtered = dir.path().join("f.exr");
    let swept = dir.path().join("sweep");
    let input = input.to_str().unwrap();
    let setting = ["--density", "16", "--sigma", "3"];
    let o = piaf(
        &[
            &["filter", input, "--out", filtered.to_str().unwrap()],
            &setting[..],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains(": 0 of "),
        "d = 16 in a 3×3 window flags something, so the energy step has work: {}",
        stderr(&o)
    );
    let o = piaf(
        &[
            &["sweep", input, "--out", swept.to_str().unwrap()],
            &setting[..],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // The EXR writer is deterministic: the same pixels give the same bytes.
    let same =
        std::fs::read(&filtered).unwrap() == std::fs::read(swept.join("d16-s3.exr")).unwrap();
    assert!(same, "piaf sweep and piaf filter differ for d = 16, σ = 3");
}

/// The bundled scenes are embedded: `piaf scenes` lists them, and one renders — and its
/// capture resumes — from a folder without `scenes/`.
#[test]
fn bundled_scenes_render_and_resume_from_any_folder() {
    let dir = temp_dir();
    let run = |args: &[&str]| crate::support::piaf_in(dir.path(), args);
    let o = run(&["scenes"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for name in ["cornell", "spheres", "bars", "water"] {
        assert!(stdout(&o).contains(name), "{}", stdout(&o));
    }
    let o = run(&[
        "render",
        "cornell",
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "4",
        "--out",
        "c.capture",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(&["render", "--resume", "c.capture", "--spp", "8"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = Capture::open(&dir.path().join("c.capture")).unwrap();
    assert_eq!(c.header().samples_per_pixel, 8);
}

#[test]
fn rr_depth_is_recorded_and_kept_by_resume() {
    let dir = temp_dir();
    let run = |args: &[&str]| crate::support::piaf_in(dir.path(), args);
    let render = |rr: &str, out: &str| {
        let mut args = vec![
            "render", "cornell", "--width", "8", "--height", "8", "--spp", "4", "--out", out,
        ];
        if !rr.is_empty() {
            args.extend(["--rr-depth", rr]);
        }
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    render("", "default.capture");
    render("7", "late.capture");
    let header = |name: &str| {
        Capture::open(&dir.path().join(name))
            .unwrap()
            .header()
            .clone()
    };
    assert_eq!(header("default.capture").russian_roulette_depth, 3);
    assert_eq!(header("late.capture").russian_roulette_depth, 7);
    let o = run(&[
        "render",
        "--resume",
        "late.capture",
        "--spp",
        "8",
        "--rr-depth",
        "2",
    ]);
    assert!(
        !o.status.success(),
        "a resume takes every setting from the capture"
    );
    let o = run(&["render", "--resume", "late.capture", "--spp", "8"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let resumed = header("late.capture");
    assert_eq!(
        (resumed.samples_per_pixel, resumed.russian_roulette_depth),
        (8, 7)
    );
}

#[test]
fn eval_with_an_unknown_mixing_is_a_usage_error_that_names_the_mixings() {
    let dir = temp_dir();
    let out = dir.path().join("eval");
    let out = out.to_str().unwrap();
    for extra in [&[][..], &["--stability"][..]] {
        let mut args = vec!["eval", "--mixing", "bands", "--out", out];
        args.extend(extra);
        let o = piaf(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(
                r#"unknown mixing "bands": expected one of "binned", "consistent", "paper""#
            ),
            "{args:?}: {}",
            stderr(&o)
        );
        // Nothing is rendered or written before the arguments are checked.
        assert!(!std::path::Path::new(out).exists());
    }
}
