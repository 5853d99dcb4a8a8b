//! Archives of captures (`formats/archive.md`) through the public API and the command
//! line: exact round trips on every bundled scene and on random captures, the filter's
//! image from an archive equal to the capture's bit for bit, every truncation and byte
//! flip an error, the golden archive, and the fuzzer's corpus replayed.

use std::path::Path;

use piaf_archive::{
    ArchiveOptions, Limits, Precision, decode, decode_capture, encode, encode_data,
};
use piaf_filter::{FilterParams, Method, filter};
use piaf_format::{Capture, CaptureData, SUMS_TAG, random_capture};
use piaf_rejection::{RejectionParams, reject};
use proptest::prelude::*;

use crate::support::{piaf, repo_root, stderr, stdout, temp_dir};

/// Written by archive format 1.0; must keep decoding to its capture and filtering to its
/// image. `UPDATE_GOLDEN=1` rewrites the image, after a deliberate change of the filter
/// (review the diff like code); the archive stays as format 1.0 wrote it (today's encoder
/// gives other bytes for the same capture), unless `UPDATE_GOLDEN=archive`.
const GOLDEN: &str = "tests/data/random-8x8-v1.0.piafz";
/// The default Poisson filter's image of the golden archive's capture after noise
/// removal: 8 × 8 RGB, f32 little-endian.
const GOLDEN_IMAGE: &str = "tests/data/random-8x8-v1.0.filtered.f32";

fn mem() -> &'static Path {
    Path::new("<memory>")
}

fn golden_capture() -> CaptureData {
    random_capture(8, 8, 3, 8, 16, 2027)
}

/// Noise removal and the paper's Poisson filter, as `piaf filter` runs them.
fn filtered(mut c: Capture) -> Vec<[f32; 3]> {
    c.verify().unwrap();
    reject(&mut c, &RejectionParams::paper()).unwrap();
    filter(&c, Method::Poisson, &FilterParams::paper()).unwrap()
}

fn bits(image: &[[f32; 3]]) -> Vec<u32> {
    image.iter().flatten().map(|v| v.to_bits()).collect()
}

fn render_bundled(name: &str, spp: u32) -> CaptureData {
    use piaf_tracer::{RenderControl, RenderSettings, Scene, render};
    let scene =
        Scene::from_scene_file(&repo_root().join("scenes").join(name).join("scene.toml")).unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    (s.width, s.height, s.spp, s.seed) = (32, 32, spp, 3);
    render(&scene, &s, &RenderControl::default())
        .unwrap()
        .capture
        .expect("a render keeps its clusters")
        .to_data()
}

#[test]
fn every_bundled_scene_round_trips_and_filters_bit_for_bit() {
    for name in piaf_scenegen::SCENE_NAMES {
        let data = render_bundled(name, 4);
        let bytes = data.to_bytes().unwrap();
        let capture = Capture::from_bytes(&bytes).unwrap();
        assert!(
            capture.extra_section(SUMS_TAG).is_some(),
            "{name}: renders keep SUMS"
        );
        let keep = ArchiveOptions {
            keep_sums: true,
            ..Default::default()
        };
        let archive = encode(&capture, &keep).unwrap();
        assert!(
            decode(&archive, &Limits::default(), mem()).unwrap() == bytes,
            "{name}: the archive does not decode to the capture's bytes"
        );
        // Without SUMS: the capture less that section, byte for byte as its writer
        // would lay it out, and the same image.
        let archive = encode(&capture, &ArchiveOptions::default()).unwrap();
        let mut without = data.clone();
        without.extra_sections.retain(|s| s.tag != SUMS_TAG);
        let decoded = decode(&archive, &Limits::default(), mem()).unwrap();
        assert!(
            decoded == without.to_bytes().unwrap(),
            "{name}: without SUMS"
        );
        assert!(archive.len() < without.to_bytes().unwrap().len(), "{name}");
        let from_archive = decode_capture(&archive, &Limits::default(), mem()).unwrap();
        assert_eq!(
            bits(&filtered(from_archive)),
            bits(&filtered(Capture::from_bytes(&bytes).unwrap())),
            "{name}: the filtered image differs"
        );
    }
}

/// The lossy archive: a capture that verifies, counts and outlier bits as they were, and
/// the default filter's image close to the original's.
#[test]
fn f16_archives_of_every_bundled_scene_verify_and_filter_closely() {
    for name in piaf_scenegen::SCENE_NAMES {
        let data = render_bundled(name, 8);
        let capture = Capture::from_data(&data).unwrap();
        let options = ArchiveOptions {
            precision: Precision::F16,
            ..Default::default()
        };
        let archive = encode(&capture, &options).unwrap();
        let lossy = decode_capture(&archive, &Limits::default(), mem()).unwrap();
        lossy.verify().unwrap();
        assert_eq!(lossy.cluster_index(), capture.cluster_index(), "{name}");
        for (a, b) in capture.clusters().iter().zip(lossy.clusters()) {
            assert_eq!(a.count_and_flag(), b.count_and_flag(), "{name}");
        }
        let reference = filtered(Capture::from_data(&data).unwrap());
        let test = filtered(lossy);
        let e = piaf_metrics::rel_mse(&test, &reference, 0.01);
        assert!(e < 1e-5, "{name}: relMSE {e:e} of the f16 archive's image");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn random_captures_round_trip_exactly(
        width in 1u32..12,
        height in 1u32..9,
        layers in 1usize..5,
        max_clusters in 1u32..12,
        spp in 0u32..40,
        seed in any::<u64>(),
        level in 1i32..6,
    ) {
        let data = random_capture(width, height, layers, max_clusters, spp, seed);
        let options = ArchiveOptions { level, ..Default::default() };
        let archive = encode_data(&data, &options).unwrap();
        prop_assert!(decode(&archive, &Limits::default(), mem()).unwrap() == data.to_bytes().unwrap());
    }
}

#[test]
fn every_truncation_and_byte_flip_of_an_archive_is_an_error() {
    let data = random_capture(3, 2, 3, 4, 6, 8);
    let archive = encode_data(&data, &ArchiveOptions::default()).unwrap();
    for len in 0..archive.len() {
        assert!(
            decode(&archive[..len], &Limits::default(), mem()).is_err(),
            "{len} bytes"
        );
    }
    for i in 0..archive.len() {
        for flip in [0x01u8, 0x10, 0xff] {
            let mut b = archive.clone();
            b[i] ^= flip;
            assert!(
                decode(&b, &Limits::default(), mem()).is_err(),
                "byte {i} ^ {flip:#04x} went unnoticed"
            );
        }
    }
}

#[test]
fn the_golden_archive_decodes_and_filters_to_its_stored_image() {
    let golden = repo_root().join(GOLDEN);
    let image_path = repo_root().join(GOLDEN_IMAGE);
    if let Some(update) = std::env::var_os("UPDATE_GOLDEN") {
        if update == "archive" {
            let archive = encode_data(&golden_capture(), &ArchiveOptions::default()).unwrap();
            std::fs::write(&golden, &archive).unwrap();
        }
        let image = filtered(Capture::from_data(&golden_capture()).unwrap());
        let bytes: Vec<u8> = image
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(&image_path, bytes).unwrap();
    }
    let archive = std::fs::read(&golden).unwrap();
    let summary = piaf_archive::summarize(&archive, &golden).unwrap();
    assert_eq!((summary.major, summary.minor), (1, 0));
    let decoded = decode(&archive, &Limits::default(), &golden).unwrap();
    assert!(
        decoded == golden_capture().to_bytes().unwrap(),
        "{GOLDEN} no longer decodes to its capture"
    );
    let stored: Vec<u32> = std::fs::read(&image_path)
        .unwrap()
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let image = filtered(decode_capture(&archive, &Limits::default(), &golden).unwrap());
    assert_eq!(
        bits(&image),
        stored,
        "{GOLDEN} filters to another image than {GOLDEN_IMAGE}"
    );
}

/// The archive fuzzer's corpus (fuzz/, `cargo fuzz run archive`) and the crashes it
/// found (`fuzz/regressions/archive-*`), replayed through what the target runs: each
/// input as it is and repaired.
#[test]
fn archive_fuzzer_regressions_and_seeds_never_panic() {
    let limits = Limits {
        max_capture_bytes: 64 << 20,
    };
    let mut replayed = 0;
    let mut decoded = 0;
    for dir in ["fuzz/regressions", "fuzz/corpus/archive"] {
        for entry in std::fs::read_dir(repo_root().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if dir == "fuzz/regressions" && !name.starts_with("archive-") {
                continue;
            }
            let bytes = std::fs::read(&path).unwrap();
            replayed += 1;
            for bytes in [bytes.clone(), piaf_archive::with_checksums_repaired(&bytes)] {
                let _ = piaf_archive::summarize(&bytes, &path);
                if let Ok(capture) = decode(&bytes, &limits, &path) {
                    decoded += 1;
                    let _ = Capture::from_bytes(&capture).unwrap().verify();
                }
            }
        }
    }
    assert!(
        replayed >= 6 && decoded >= 6,
        "{replayed} inputs, {decoded} decoded"
    );
}

/// The command line: `piaf archive`, then every reading command on the archive gives
/// what it gives on the capture; `unarchive` gives back the capture.
#[test]
fn reading_commands_take_an_archive() {
    let dir = temp_dir();
    let p = |name: &str| dir.path().join(name).to_string_lossy().to_string();
    let o = piaf(&[
        "render",
        "cornell",
        "--width",
        "12",
        "--height",
        "10",
        "--spp",
        "4",
        "--no-sums",
        "--out",
        &p("c.capture"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = piaf(&[
        "archive",
        &p("c.capture"),
        "--out",
        &p("c.piafz"),
        "--check",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("identical bit for bit"),
        "{}",
        stdout(&o)
    );
    let o = piaf(&["unarchive", &p("c.piafz"), "--out", &p("back.capture")]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(p("back.capture")).unwrap() == std::fs::read(p("c.capture")).unwrap());
    for (input, out) in [("c.capture", "a"), ("c.piafz", "b")] {
        for args in [
            vec!["filter", &p(input), "--out", &p(&format!("{out}.exr"))],
            vec!["export", &p(input), "--out", &p(&format!("{out}-all.exr"))],
            vec![
                "reject",
                &p(input),
                "--out",
                &p(&format!("{out}-rejected.capture")),
            ],
        ] {
            let o = piaf(&args);
            assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        }
    }
    assert!(std::fs::read(p("a.exr")).unwrap() == std::fs::read(p("b.exr")).unwrap());
    assert!(std::fs::read(p("a-all.exr")).unwrap() == std::fs::read(p("b-all.exr")).unwrap());
    // The header's timings differ between runs ("Determinism" in the spec): compare
    // the sections.
    let crcs = |name: &str| -> Vec<(String, u32)> {
        let c = Capture::open(Path::new(&p(name))).unwrap();
        c.sections()
            .iter()
            .map(|e| (e.tag_name(), e.crc32))
            .collect()
    };
    assert_eq!(crcs("a-rejected.capture"), crcs("b-rejected.capture"));
    let a = piaf(&["inspect", &p("c.capture"), "--verify", "--json"]);
    let b = piaf(&["inspect", &p("c.piafz"), "--verify", "--json"]);
    assert!(a.status.success() && b.status.success(), "{}", stderr(&b));
    // The archive's own prelude is shown beside the capture it decodes to.
    let json = |o: &std::process::Output| -> serde_json::Value {
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (a, b) = (json(&a), json(&b));
    assert!(a["archive"].is_null());
    assert_eq!(b["archive"]["precision"], "exact");
    assert_eq!(b["archive"]["capture_len"], b["format"]["file_len"]);
    assert_eq!(
        b["archive"]["archive_len"],
        std::fs::metadata(p("c.piafz")).unwrap().len()
    );
    assert_eq!(a["statistics"], b["statistics"]);
    let text = stdout(&piaf(&["inspect", &p("c.piafz")]));
    assert!(text.starts_with("archive      1."), "{text}");
    let o = piaf(&["compare", &p("c.capture"), &p("c.piafz")]);
    assert!(o.status.success(), "{}", stderr(&o));
    // An archive is never replaced in place by a capture.
    let o = piaf(&["reject", &p("c.piafz"), "--in-place"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // A damaged archive is a clear error (exit 1), not a crash.
    let mut bytes = std::fs::read(p("c.piafz")).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x40;
    std::fs::write(p("bad.piafz"), &bytes).unwrap();
    let o = piaf(&["filter", &p("bad.piafz"), "--out", &p("bad.exr")]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("bad.piafz"), "{}", stderr(&o));
}
