//! A command's outputs (issue: no lost file): none may be an input or another output, a
//! capture is never written under an image's name, every output path is checked before
//! the work, and a capture that is a symbolic link stays one.

use std::path::Path;

use piaf_format::random_capture;

use crate::support::{piaf, stderr, temp_dir};

fn capture_in(dir: &Path, name: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    random_capture(8, 8, 3, 8, 4, 11)
        .write_atomic(&path)
        .unwrap();
    path
}

#[test]
fn no_output_replaces_an_input_or_another_output() {
    let dir = temp_dir();
    let capture = capture_in(dir.path(), "a.capture");
    let before = std::fs::read(&capture).unwrap();
    let exr = dir.path().join("f.exr");
    let c = capture.to_str().unwrap();
    let e = exr.to_str().unwrap();
    for (args, expect) in [
        (
            vec!["filter", c, "--out", e, "--png", c],
            "must name a .png",
        ),
        (vec!["filter", c, "--out", c], "must name an .exr"),
        (vec!["reject", c, "--out", c], "also an input"),
        (vec!["reject", c, "--out", e], "names an image"),
        (vec!["merge", c, c, "--out", c], "also an input"),
    ] {
        let o = piaf(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{args:?}: {}", stderr(&o));
        assert_eq!(std::fs::read(&capture).unwrap(), before, "{args:?}");
        assert!(!exr.exists(), "{args:?} wrote {e}");
    }
    // A preview beside the image, spelled through "./", is a different file: accepted.
    let png = dir.path().join(".").join("f.png");
    let o = piaf(&["filter", c, "--out", e, "--png", png.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&capture).unwrap(), before);
    // The capture spelled through "./" is still the input: refused.
    let again = dir.path().join(".").join("a.capture");
    let o = piaf(&["reject", c, "--out", again.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("also an input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&capture).unwrap(), before);
}

#[test]
fn an_output_folder_that_cannot_take_the_file_is_refused_before_the_work() {
    let dir = temp_dir();
    let capture = capture_in(dir.path(), "a.capture");
    let missing = dir.path().join("no-such-folder").join("f.exr");
    let o = piaf(&[
        "filter",
        capture.to_str().unwrap(),
        "--out",
        missing.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("does not exist") && err.contains("no-such-folder"),
        "{err}"
    );
    // Checked before noise removal: nothing was computed, and no temporary name is shown.
    assert!(
        !err.contains("noise removal") && !err.contains(".partial"),
        "{err}"
    );
    let o = piaf(&[
        "render",
        "scenes/cornell",
        "--spp",
        "1",
        "--out",
        dir.path().join("gone").join("c.capture").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!stderr(&o).contains("rendering"), "{}", stderr(&o));
}

#[test]
fn the_filters_window_limit_is_the_one_quoted() {
    let dir = temp_dir();
    let capture = capture_in(dir.path(), "a.capture");
    let o = piaf(&[
        "filter",
        capture.to_str().unwrap(),
        "--sigma",
        "1000000",
        "--out",
        dir.path().join("f.exr").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("1..=127"), "{}", stderr(&o));
}

#[cfg(unix)]
#[test]
fn reject_in_place_writes_through_a_symbolic_link() {
    let dir = temp_dir();
    let real = capture_in(dir.path(), "real.capture");
    let link = dir.path().join("link.capture");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    let before = std::fs::read(&real).unwrap();
    let o = piaf(&["reject", link.to_str().unwrap(), "--in-place"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(link.is_symlink(), "the link was replaced by a file");
    assert_ne!(
        std::fs::read(&real).unwrap(),
        before,
        "the target holds the new capture"
    );
    let o = piaf(&["inspect", "--verify", real.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[cfg(unix)]
#[test]
fn inspect_json_takes_a_path_that_is_not_utf8() {
    use std::os::unix::ffi::OsStrExt;
    let dir = temp_dir();
    let name = std::ffi::OsStr::from_bytes(b"caf\xe9.capture");
    let path = dir.path().join(name);
    random_capture(4, 4, 3, 8, 4, 3)
        .write_atomic(&path)
        .unwrap();
    let o = std::process::Command::new(crate::support::piaf_bin())
        .args(["inspect", "--json"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["path"].as_str().unwrap().ends_with(".capture"));
}

/// Two renders to the same --out at once leave the capture and the images of one of
/// them: the path-traced image in the capture is the one in the EXR beside it. (At this
/// size the release build of the code before staged outputs mixed them in 2 of 5 trials.)
#[test]
fn two_renders_to_one_name_leave_one_render_s_set() {
    let dir = temp_dir();
    let out = dir.path().join("c.capture");
    let render = |seed: &str| {
        std::process::Command::new(crate::support::piaf_bin())
            .current_dir(crate::support::repo_root())
            .args([
                "render", "cornell", "--width", "200", "--height", "200", "--spp", "1", "--seed",
                seed, "--out",
            ])
            .arg(&out)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    for trial in 0..5 {
        let (mut a, mut b) = (render("1"), render("2"));
        assert!(a.wait().unwrap().success() && b.wait().unwrap().success());
        let capture = piaf_format::Capture::open(&out).unwrap();
        let (_, _, exr) = piaf_metrics::read_exr(&out.with_extension("exr")).unwrap();
        assert!(
            capture.radiance() == exr.as_slice(),
            "trial {trial}: the capture and the EXR beside it are of different renders"
        );
    }
}

/// `--in-memory` reads captures whole instead of mapping them, with the same results.
#[test]
fn in_memory_reading_gives_the_same_image() {
    let dir = temp_dir();
    let capture = capture_in(dir.path(), "a.capture");
    let c = capture.to_str().unwrap();
    let (mapped, memory) = (dir.path().join("m.exr"), dir.path().join("i.exr"));
    let o = piaf(&["filter", c, "--out", mapped.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = piaf(&[
        "--in-memory",
        "filter",
        c,
        "--out",
        memory.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read(&mapped).unwrap(),
        std::fs::read(&memory).unwrap()
    );
    let o = piaf(&["inspect", "--verify", "--in-memory", c]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// The command a user reaches for on a damaged file does not crash on it: one 4-byte edit
/// of CLINDEX[1] (no checksum fixed) makes `inspect` and `compare` say so, exit 1.
#[test]
fn inspect_and_compare_report_a_damaged_cluster_index() {
    let dir = temp_dir();
    let data = random_capture(4, 4, 3, 2, 8, 1);
    let n_clusters = data.clusters.len() as u32;
    let mut bytes = data.to_bytes().unwrap();
    // CLINDEX is the first section: its offset is entry 0's field at 24.
    let at = crate::support::table_field(&bytes, 0, 24);
    let clindex = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    bytes[clindex + 4..clindex + 8].copy_from_slice(&n_clusters.to_le_bytes());
    let damaged = dir.path().join("damaged.capture");
    std::fs::write(&damaged, &bytes).unwrap();
    let sound = dir.path().join("sound.capture");
    data.write_atomic(&sound).unwrap();
    let d = damaged.to_str().unwrap();
    for args in [
        vec!["inspect", d],
        vec!["inspect", "--json", d],
        vec!["compare", sound.to_str().unwrap(), d],
    ] {
        let o = piaf(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("cluster index"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}
