//! The capture format through its public API: the spec's tiny capture, the golden
//! files, round trips, damaged files (every truncation and byte flip), mapping modes and
//! atomic writes.

use piaf_format::{Capture, CaptureData, OpenMode, Problem, random_capture, tiny_capture};
use proptest::prelude::*;

use crate::support::{fix_checksums, repo_root, table_field, temp_dir};

const SPEC: &str = "formats/capture.md";
/// What the writer of this version produces (format 1.1).
const GOLDEN: &str = "tests/data/tiny-v1.1.capture";
/// Released earlier; must keep loading.
const GOLDEN_V1_0: &str = "tests/data/tiny-v1.0.capture";
const HEX_BEGIN: &str =
    "<!-- BEGIN tiny-capture hex dump (generated: UPDATE_GOLDEN=1 cargo test) -->";
const HEX_END: &str = "<!-- END tiny-capture hex dump -->";

fn hex_dump(bytes: &[u8]) -> String {
    let mut out = String::new();
    for (i, row) in bytes.chunks(16).enumerate() {
        let hex: Vec<String> = row.iter().map(|b| format!("{b:02x}")).collect();
        let ascii: String = row
            .iter()
            .map(|&b| if b.is_ascii_graphic() { b as char } else { '.' })
            .collect();
        out += &format!("{:08x}  {:<47}  |{ascii}|\n", i * 16, hex.join(" "));
    }
    out
}

fn parse_hex_dump(text: &str) -> Vec<u8> {
    text.lines()
        .filter(|l| l.len() > 10 && l.as_bytes()[..8].iter().all(u8::is_ascii_hexdigit))
        .flat_map(|l| {
            let hex = l[10..].split('|').next().unwrap_or("");
            hex.split_whitespace()
                .map(|h| u8::from_str_radix(h, 16).expect("hex byte in the spec's dump"))
                .collect::<Vec<_>>()
        })
        .collect()
}

fn spec_block(spec: &str) -> (usize, usize) {
    let begin = spec
        .find(HEX_BEGIN)
        .expect("spec has the hex dump begin marker")
        + HEX_BEGIN.len();
    let end = spec
        .find(HEX_END)
        .expect("spec has the hex dump end marker");
    (begin, end)
}

#[test]
fn spec_hex_dump_and_golden_file_are_what_the_code_writes() {
    let bytes = tiny_capture().to_bytes().unwrap();
    let spec_path = repo_root().join(SPEC);
    let golden_path = repo_root().join(GOLDEN);
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        let spec = std::fs::read_to_string(&spec_path).unwrap();
        let (b, e) = spec_block(&spec);
        let block = format!("\n```text\n{}```\n", hex_dump(&bytes));
        std::fs::write(&spec_path, format!("{}{block}{}", &spec[..b], &spec[e..])).unwrap();
        std::fs::write(&golden_path, &bytes).unwrap();
    }
    let spec = std::fs::read_to_string(&spec_path).unwrap();
    let (b, e) = spec_block(&spec);
    assert_eq!(
        parse_hex_dump(&spec[b..e]),
        bytes,
        "the hex dump in {SPEC} differs from what the writer produces (UPDATE_GOLDEN=1 regenerates it; review the diff)"
    );
    assert_eq!(
        std::fs::read(&golden_path).unwrap(),
        bytes,
        "{GOLDEN} differs from the writer"
    );
}

/// Captures of every released format version keep loading, and mean what they meant.
#[test]
fn golden_captures_of_every_version_load_and_verify() {
    for (golden, minor) in [(GOLDEN_V1_0, 0), (GOLDEN, 1)] {
        let c = Capture::open(&repo_root().join(golden)).unwrap();
        c.verify().unwrap();
        assert_eq!(c.prelude().minor, minor, "{golden}");
        // 1.1 only added the optional SUMS section: both mean the same capture.
        assert_eq!(c.to_data(), tiny_capture(), "{golden}");
        assert_eq!((c.header().width, c.header().height), (2, 1));
        assert_eq!(c.clusters_of(0, 0).len(), 2);
        assert_eq!(c.clusters_of(0, 1)[0].n_samples(), 2);
    }
}

#[test]
fn every_truncation_of_a_capture_is_an_error() {
    let bytes = tiny_capture().to_bytes().unwrap();
    for cut in 0..bytes.len() {
        let err = Capture::from_bytes(&bytes[..cut]).unwrap_err();
        assert!(err.is_damaged(), "cut at {cut}: {err}");
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(
        Capture::from_bytes(&longer).unwrap_err().problem,
        Problem::FileLength { .. }
    ));
}

/// Every bit of every byte of the tiny capture, flipped alone, is caught at open or by
/// `verify`.
#[test]
fn every_single_bit_flip_is_caught() {
    let bytes = tiny_capture().to_bytes().unwrap();
    for i in 0..bytes.len() {
        for bit in 0..8 {
            let mut damaged = bytes.clone();
            damaged[i] ^= 1 << bit;
            if let Ok(c) = Capture::from_bytes(&damaged) {
                assert!(
                    c.verify().is_err(),
                    "flip of bit {bit} at byte {i} went unnoticed"
                );
            }
        }
    }
}

#[test]
fn wrong_magic_and_newer_major_are_named() {
    let bytes = tiny_capture().to_bytes().unwrap();
    let mut b = bytes.clone();
    b[0] = b'X';
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(matches!(err.problem, Problem::BadMagic { .. }), "{err}");
    assert!(err.to_string().contains("not a piaf capture"));

    let mut b = bytes.clone();
    b[8..10].copy_from_slice(&2u16.to_le_bytes());
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(
        matches!(
            err.problem,
            Problem::UnsupportedVersion { major: 2, minor: 1 }
        ),
        "{err}"
    );
    assert!(!err.is_damaged());
    assert!(err.to_string().contains("2.1 is not supported"), "{err}");
}

#[test]
fn a_newer_minor_with_unknown_sections_still_opens() {
    let mut data = tiny_capture();
    data.extra_sections.push(piaf_format::ExtraSection {
        tag: *b"FUTURE\0\0",
        element_type: 99,
        element_size: 2,
        bytes: vec![1, 2, 3, 4, 5, 6],
    });
    let mut b = data.to_bytes().unwrap();
    b[10..12].copy_from_slice(&(piaf_format::VERSION_MINOR + 1).to_le_bytes());
    fix_checksums(&mut b);
    let c = Capture::from_bytes(&b).unwrap();
    assert_eq!(c.prelude().minor, piaf_format::VERSION_MINOR + 1);
    c.verify().unwrap();
    assert_eq!(c.sections().len(), 9);
    assert_eq!(c.to_data(), data, "unknown sections are kept byte for byte");
}

#[test]
fn absurd_sizes_offsets_and_overlaps_get_typed_errors() {
    let bytes = tiny_capture().to_bytes().unwrap();

    // A header claiming 10^9 × 10^9 pixels.
    let mut b = bytes.clone();
    b[64..68].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    b[68..72].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    fix_checksums(&mut b);
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(matches!(err.problem, Problem::HeaderRange(_)), "{err}");

    // A section offset past the end of the file.
    let mut b = bytes.clone();
    let at = table_field(&b, 1, 24);
    b[at..at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    fix_checksums(&mut b);
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(
        matches!(err.problem, Problem::SectionOutOfBounds { .. }),
        "{err}"
    );

    // A length so large that offset + length overflows.
    let mut b = bytes.clone();
    let at = table_field(&b, 1, 16);
    b[at..at + 8].copy_from_slice(&(u64::MAX / 36).to_le_bytes());
    let at = table_field(&b, 1, 32);
    b[at..at + 8].copy_from_slice(&(u64::MAX / 36 * 36).to_le_bytes());
    fix_checksums(&mut b);
    assert!(Capture::from_bytes(&b).is_err());

    // Two sections at the same offset.
    let mut b = bytes.clone();
    let first = u64::from_le_bytes(b[table_field(&b, 2, 24)..][..8].try_into().unwrap());
    let at = table_field(&b, 3, 24);
    b[at..at + 8].copy_from_slice(&first.to_le_bytes());
    fix_checksums(&mut b);
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(
        matches!(err.problem, Problem::SectionOverlap { .. }),
        "{err}"
    );

    // A misaligned section.
    let mut b = bytes.clone();
    let at = table_field(&b, 2, 24);
    let off = u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    b[at..at + 8].copy_from_slice(&(off + 4).to_le_bytes());
    fix_checksums(&mut b);
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(
        matches!(err.problem, Problem::SectionMisaligned { .. }),
        "{err}"
    );

    // A known section with the wrong element type.
    let mut b = bytes;
    let at = table_field(&b, 2, 8);
    b[at..at + 4].copy_from_slice(&1u32.to_le_bytes());
    fix_checksums(&mut b);
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(matches!(err.problem, Problem::SectionType { .. }), "{err}");
}

#[test]
fn verify_names_a_broken_invariant() {
    let mut data = tiny_capture();
    data.sample_count[1] = 3;
    let c = Capture::from_bytes(&data.to_bytes().unwrap()).unwrap();
    let err = c.verify().unwrap_err();
    assert!(
        err.to_string()
            .contains("pixel (1, 0) layer 0: cluster counts sum to 2, the pixel has 3 samples"),
        "{err}"
    );
    let mut data = tiny_capture();
    data.clusters.swap(0, 1);
    let c = Capture::from_bytes(&data.to_bytes().unwrap()).unwrap();
    assert!(
        c.verify()
            .unwrap_err()
            .to_string()
            .contains("not sorted by luminance")
    );
}

#[test]
fn the_three_open_modes_see_the_same_capture_and_cow_never_writes() {
    let dir = temp_dir();
    let path = dir.path().join("r.capture");
    let data = random_capture(5, 3, 3, 8, 16, 42);
    data.write_atomic(&path).unwrap();
    let before = std::fs::read(&path).unwrap();
    for mode in [
        OpenMode::ReadOnly,
        OpenMode::CopyOnWrite,
        OpenMode::InMemory,
    ] {
        let c = Capture::open_with(&path, mode).unwrap();
        c.verify().unwrap();
        assert_eq!(c.to_data(), data, "{mode:?}");
    }
    let mut ro = Capture::open(&path).unwrap();
    assert!(
        ro.clusters_mut().is_none(),
        "a read-only mapping is not writable"
    );
    let mut cow = Capture::open_copy_on_write(&path).unwrap();
    for c in cow.clusters_mut().unwrap() {
        c.set_outlier(!c.is_outlier());
    }
    assert_ne!(cow.clusters(), data.clusters.as_slice());
    drop(cow);
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "copy-on-write changed the file"
    );
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        names.len(),
        1,
        "no temporary file is left behind: {names:?}"
    );
}

#[test]
fn rewriting_a_mapped_capture_keeps_the_old_mapping_valid() {
    let dir = temp_dir();
    let path = dir.path().join("c.capture");
    let old = random_capture(4, 4, 3, 8, 8, 1);
    old.write_atomic(&path).unwrap();
    let mapped = Capture::open(&path).unwrap();
    let new = random_capture(4, 4, 3, 8, 8, 2);
    new.write_atomic(&path).unwrap();
    assert_eq!(
        mapped.to_data(),
        old,
        "the rename left the old inode mapped and intact"
    );
    assert_eq!(Capture::open(&path).unwrap().to_data(), new);
}

#[test]
fn writing_into_a_missing_directory_fails_cleanly() {
    let dir = temp_dir();
    let path = dir.path().join("missing").join("c.capture");
    let err = tiny_capture().write_atomic(&path).unwrap_err();
    assert!(matches!(err.problem, Problem::Io(_)));
    assert!(err.to_string().contains("missing"), "{err}");
}

#[test]
fn an_inconsistent_capture_is_refused_before_writing() {
    let dir = temp_dir();
    let path = dir.path().join("c.capture");
    let mut data = tiny_capture();
    data.depth.pop();
    let err = data.write_atomic(&path).unwrap_err();
    assert!(matches!(err.problem, Problem::Inconsistent(_)), "{err}");
    assert!(!path.exists());
}

#[test]
fn opening_a_missing_or_empty_file_names_it() {
    let dir = temp_dir();
    let missing = dir.path().join("nope.capture");
    let err = Capture::open(&missing).unwrap_err();
    assert!(err.to_string().contains("nope.capture"), "{err}");
    let empty = dir.path().join("empty.capture");
    std::fs::write(&empty, b"").unwrap();
    let err = Capture::open(&empty).unwrap_err();
    assert!(matches!(err.problem, Problem::TooShort { len: 0 }), "{err}");
}

fn random_shape() -> impl Strategy<Value = CaptureData> {
    (1u32..6, 1u32..5, 1usize..4, 1u32..9, 0u32..20, any::<u64>())
        .prop_map(|(w, h, l, k, spp, seed)| random_capture(w, h, l, k, spp, seed))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_captures_round_trip_bit_for_bit(data in random_shape()) {
        let bytes = data.to_bytes().unwrap();
        let c = Capture::from_bytes(&bytes).unwrap();
        c.verify().unwrap();
        let back = c.to_data();
        prop_assert_eq!(&back, &data);
        prop_assert_eq!(back.to_bytes().unwrap(), bytes);
    }

    #[test]
    fn damaged_random_captures_error_never_panic(
        data in random_shape(),
        at in any::<prop::sample::Index>(),
        xor in 1u8..=255,
        cut in any::<prop::sample::Index>(),
    ) {
        let bytes = data.to_bytes().unwrap();
        let mut flipped = bytes.clone();
        let i = at.index(bytes.len());
        flipped[i] ^= xor;
        if let Ok(c) = Capture::from_bytes(&flipped) {
            prop_assert!(c.verify().is_err(), "byte {} ^ {:#x} went unnoticed", i, xor);
        }
        let n = cut.index(bytes.len());
        prop_assert!(Capture::from_bytes(&bytes[..n]).is_err());
    }
}

#[test]
fn a_damaged_cluster_index_step_never_indexes_out_of_bounds_and_verify_names_it() {
    let data = random_capture(4, 3, 3, 8, 8, 9);
    let mut b = data.to_bytes().unwrap();
    let index_at =
        u64::from_le_bytes(b[table_field(&b, 0, 24)..][..8].try_into().unwrap()) as usize;
    let index_len =
        u64::from_le_bytes(b[table_field(&b, 0, 32)..][..8].try_into().unwrap()) as usize;
    b[index_at + 4..index_at + 8].copy_from_slice(&1_000_000u32.to_le_bytes());
    // Give the index section a matching CRC, so verify must find the step itself.
    let crc = crc32fast::hash(&b[index_at..index_at + index_len]);
    let at = table_field(&b, 0, 40);
    b[at..at + 4].copy_from_slice(&crc.to_le_bytes());
    fix_checksums(&mut b);
    let c = Capture::from_bytes(&b).unwrap();
    for layer in 0..3 {
        for pixel in 0..12 {
            let _ = c.clusters_of(layer, pixel);
        }
    }
    let err = c.verify().unwrap_err();
    assert!(matches!(err.problem, Problem::ClusterIndex(_)), "{err}");
}

/// A newer minor may append header fields; this build's minor may not.
#[test]
fn trailing_header_bytes_are_allowed_only_from_a_newer_minor() {
    let mut b = tiny_capture().to_bytes().unwrap();
    // The header is followed by zero padding up to the table: claim 4 of those bytes.
    let header_len = u64::from_le_bytes(b[24..32].try_into().unwrap());
    b[24..32].copy_from_slice(&(header_len + 4).to_le_bytes());
    fix_checksums(&mut b);
    let err = Capture::from_bytes(&b).unwrap_err();
    assert!(
        matches!(err.problem, Problem::HeaderTrailingBytes { extra: 4, .. }),
        "{err}"
    );
    b[10..12].copy_from_slice(&(piaf_format::VERSION_MINOR + 1).to_le_bytes());
    fix_checksums(&mut b);
    let c = Capture::from_bytes(&b).unwrap();
    assert_eq!(c.header(), &tiny_capture().header);
}

/// A real render's capture, damaged every way one byte can be: every truncation is
/// refused at open, every byte flip at open or by `verify`, and the stages that run on an
/// opened capture (noise removal, both filters) never panic on one that was not verified.
#[test]
fn every_truncation_and_byte_flip_of_a_rendered_capture_is_caught() {
    use piaf_filter::{FilterParams, Method, filter};
    use piaf_rejection::{RejectionParams, reject};
    use piaf_tracer::{RenderControl, RenderSettings, Scene, render};

    let scene = Scene::from_scene_file(&repo_root().join("scenes/cornell/scene.toml")).unwrap();
    let mut settings = RenderSettings::defaults_for(&scene);
    (settings.width, settings.height, settings.spp) = (4, 3, 4);
    let data = render(&scene, &settings, &RenderControl::default())
        .unwrap()
        .capture
        .unwrap();
    let bytes = data.to_bytes().unwrap();
    for cut in 0..bytes.len() {
        let err = Capture::from_bytes(&bytes[..cut]).unwrap_err();
        assert!(err.is_damaged(), "cut at {cut}: {err}");
    }
    let mut opened_unverified = 0;
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0xA5;
        let Ok(mut c) = Capture::from_bytes(&b) else {
            continue;
        };
        assert!(c.verify().is_err(), "byte {i} flipped: verify passed");
        opened_unverified += 1;
        // What a stage that skipped verify would do: errors are fine, panics are not.
        let _ = reject(&mut c, &RejectionParams::paper());
        for method in [Method::Poisson, Method::CrossBilateral] {
            if let Ok(image) = filter(&c, method, &FilterParams::with_window(3)) {
                assert_eq!(image.len(), 12);
            }
        }
    }
    // Most of the file is sections, which only their CRCs (under verify) protect.
    assert!(
        opened_unverified > bytes.len() / 2,
        "{opened_unverified} of {}",
        bytes.len()
    );
}

/// The inputs the capture fuzzer (fuzz/, `cargo fuzz run capture`) found crashing, and
/// its seed corpus, replayed through what the fuzz target runs: open, verify, noise
/// removal and the filters return errors or results, never panic.
#[test]
fn fuzzer_regressions_and_seeds_never_panic() {
    use piaf_filter::{FilterParams, Method, filter};
    use piaf_rejection::{RejectionParams, reject};
    let mut replayed = 0;
    for dir in ["fuzz/regressions", "fuzz/corpus/capture"] {
        for entry in std::fs::read_dir(repo_root().join(dir)).unwrap() {
            let path = entry.unwrap().path();
            let bytes = std::fs::read(&path).unwrap();
            replayed += 1;
            let Ok(mut c) = Capture::from_bytes(&bytes) else {
                continue;
            };
            let _ = piaf_format::CaptureStatistics::of(&c);
            let _ = piaf_format::CaptureStatistics::try_of(&c);
            let _ = c.verify();
            let _ = reject(&mut c, &RejectionParams::paper());
            for method in [Method::Poisson, Method::CrossBilateral, Method::None] {
                let _ = filter(&c, method, &FilterParams::with_window(3));
            }
            let mut image = piaf_filter::image_without_outliers(&c);
            let _ = piaf_filter::keep_energy(&c, &mut image, &Default::default());
        }
    }
    assert!(replayed >= 5, "{replayed} inputs");
}
