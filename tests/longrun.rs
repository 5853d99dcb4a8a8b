//! Long renders lose nothing: checkpoints, resuming after Ctrl-C or kill -9, merging
//! renders of several seeds, and writes that fail.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use piaf_filter::{FilterParams, Method, filter};
use piaf_format::{Capture, tiny_capture};

use crate::support::{piaf, piaf_bin, repo_root, stderr, temp_dir};

/// Runs `piaf` from the repository root (bundled scenes are found there).
fn piaf_at_root(args: &[&str]) -> std::process::Output {
    Command::new(piaf_bin())
        .current_dir(repo_root())
        .args(args)
        .output()
        .expect("running piaf")
}

fn render(scene: &str, size: u32, spp: u32, seed: u64, out: &Path) {
    let size = size.to_string();
    let o = piaf_at_root(&[
        "render",
        scene,
        "--width",
        &size,
        "--height",
        &size,
        "--spp",
        &spp.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Asserts that two captures hold the same render: every section byte for byte, and
/// headers equal but for the wall times (formats/capture.md, "Determinism").
fn assert_same_render(a: &Path, b: &Path) {
    let (a, b) = (Capture::open(a).unwrap(), Capture::open(b).unwrap());
    let (mut ha, mut hb) = (a.header().clone(), b.header().clone());
    ha.timings.clear();
    hb.timings.clear();
    assert_eq!(ha, hb, "headers differ beyond their timings");
    assert_eq!(a.sections().len(), b.sections().len());
    for (ea, eb) in a.sections().iter().zip(b.sections()) {
        assert_eq!(ea.tag, eb.tag);
        let bytes = |c: &Capture, e: &piaf_format::SectionEntry| {
            c.bytes()[e.offset as usize..(e.offset + e.length) as usize].to_vec()
        };
        assert!(
            bytes(&a, ea) == bytes(&b, eb),
            "section {} differs",
            String::from_utf8_lossy(&ea.tag)
        );
    }
}

fn wait_for(path: &Path, timeout: Duration) {
    let start = Instant::now();
    while !path.exists() {
        assert!(
            start.elapsed() < timeout,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A render killed with SIGKILL between checkpoints, then resumed, is bit for bit the
/// render that was never interrupted.
#[cfg(unix)]
#[test]
fn killed_render_resumes_to_exactly_the_uninterrupted_capture() {
    let dir = temp_dir();
    let (killed, whole) = (dir.path().join("k.capture"), dir.path().join("w.capture"));
    let mut child = Command::new(piaf_bin())
        .current_dir(repo_root())
        .args([
            "render",
            "cornell",
            "--width",
            "16",
            "--height",
            "16",
            "--spp",
            "4096",
            "--seed",
            "7",
            "--checkpoint-every",
            "50ms",
            "--out",
        ])
        .arg(&killed)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(&killed, Duration::from_secs(60));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let checkpoint = Capture::open(&killed).expect("the last checkpoint is a whole capture");
    checkpoint.verify().unwrap();
    let spp = checkpoint.header().samples_per_pixel;
    assert!(spp > 0 && spp < 4096, "killed at {spp} spp");
    drop(checkpoint);

    let o = piaf_at_root(&[
        "render",
        "--resume",
        killed.to_str().unwrap(),
        "--spp",
        "4096",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("resuming from {spp}")),
        "{}",
        stderr(&o)
    );
    render("cornell", 16, 4096, 7, &whole);
    assert_same_render(&killed, &whole);
}

/// Ctrl-C writes the samples done; resuming that capture gives the uninterrupted render.
#[cfg(unix)]
#[test]
fn interrupted_render_resumes_to_exactly_the_uninterrupted_capture() {
    use std::io::{BufRead, BufReader};
    let dir = temp_dir();
    let (stopped, whole) = (dir.path().join("s.capture"), dir.path().join("w.capture"));
    let mut child = Command::new(piaf_bin())
        .current_dir(repo_root())
        .args(["render", "bars", "--width", "8", "--height", "8"])
        .args(["--spp", "2000000", "--seed", "3", "--out"])
        .arg(&stopped)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    std::io::Read::read_to_string(&mut err, &mut line).unwrap();
    assert_eq!(child.wait().unwrap().code(), Some(130), "{line}");
    let spp = Capture::open(&stopped).unwrap().header().samples_per_pixel;
    assert!(spp > 0 && spp < 2_000_000, "{spp}");
    let target = (spp + 8).to_string();
    let o = piaf_at_root(&[
        "render",
        "--resume",
        stopped.to_str().unwrap(),
        "--spp",
        &target,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    render("bars", 8, spp + 8, 3, &whole);
    assert_same_render(&stopped, &whole);
}

/// `--sampler sobol`: the capture records it, a resumed render continues it bit for bit,
/// and its samples are not the independent sampler's.
#[test]
fn a_sobol_render_resumes_exactly_and_differs_from_independent_numbers() {
    let dir = temp_dir();
    let path = |name: &str| dir.path().join(name);
    let sobol = |spp: u32, out: &Path| {
        let o = piaf_at_root(&[
            "render",
            "cornell",
            "--width",
            "12",
            "--height",
            "12",
            "--spp",
            &spp.to_string(),
            "--seed",
            "4",
            "--sampler",
            "sobol",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    sobol(4, &path("part.capture"));
    let part = Capture::open(&path("part.capture")).unwrap();
    assert_eq!(
        part.header().metadata.get("sampler").map(String::as_str),
        Some("Sobol")
    );
    drop(part);
    let o = piaf_at_root(&[
        "render",
        "--resume",
        path("part.capture").to_str().unwrap(),
        "--spp",
        "12",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    sobol(12, &path("whole.capture"));
    assert_same_render(&path("part.capture"), &path("whole.capture"));
    render("cornell", 12, 12, 4, &path("independent.capture"));
    let (a, b) = (
        Capture::open(&path("whole.capture")).unwrap(),
        Capture::open(&path("independent.capture")).unwrap(),
    );
    assert_ne!(a.radiance(), b.radiance());
}

#[test]
fn resume_refuses_what_it_cannot_continue_exactly() {
    let dir = temp_dir();
    let c = dir.path().join("c.capture");
    render("cornell", 8, 8, 1, &c);
    let c = c.to_str().unwrap();
    for (args, expect) in [
        (vec!["render", "--resume", c], "--spp"),
        (vec!["render", "--resume", c, "--spp", "8"], "already has 8"),
        (
            vec!["render", "--resume", c, "--spp", "16", "--seed", "2"],
            "--seed",
        ),
        (
            vec!["render", "bars", "--resume", c, "--spp", "16"],
            "has changed since",
        ),
    ] {
        let o = piaf_at_root(&args);
        assert!(
            matches!(o.status.code(), Some(1 | 2)),
            "{args:?}: {:?}",
            o.status
        );
        assert!(stderr(&o).contains(expect), "{args:?}: {}", stderr(&o));
    }
    // Captures written without SUMS: by format 1.0 (or another program), and by
    // `render --no-sums`, which is that much smaller.
    let old = dir.path().join("old.capture");
    tiny_capture().write_atomic(&old).unwrap();
    let compact = dir.path().join("compact.capture");
    let o = piaf_at_root(&[
        "render", "cornell", "--width", "8", "--height", "8", "--spp", "8",
    ]);
    assert_eq!(o.status.code(), Some(2), "--out is required");
    let o = piaf_at_root(&[
        "render",
        "cornell",
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "8",
        "--seed",
        "1",
        "--no-sums",
        "--out",
        compact.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let full = std::fs::metadata(c).unwrap().len();
    let small = std::fs::metadata(&compact).unwrap().len();
    assert!(small + 64 * 25 * 8 <= full, "{small} vs {full} bytes");
    for path in [&old, &compact] {
        let o = piaf_at_root(&["render", "--resume", path.to_str().unwrap(), "--spp", "16"]);
        assert_eq!(o.status.code(), Some(1));
        let err = stderr(&o);
        assert!(
            err.contains(path.file_name().unwrap().to_str().unwrap()),
            "{err}"
        );
        assert!(err.contains("no SUMS section"), "{err}");
    }
}

/// relMSE (ε = 0.01) over the 99 % of pixels with the smallest error: at 8–16 spp a
/// handful of caustic fireflies would otherwise decide the comparison by luck of seed.
fn rel_mse(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let mut e: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(x, r)| {
            (0..3)
                .map(|ch| (x[ch] as f64 - r[ch] as f64).powi(2) / ((r[ch] as f64).powi(2) + 0.01))
                .sum::<f64>()
                / 3.0
        })
        .collect();
    e.sort_by(f64::total_cmp);
    let kept = e.len() * 99 / 100;
    e[..kept].iter().sum::<f64>() / kept as f64
}

/// Two renders of 8 spp with different seeds merge into a capture that holds exactly
/// their 16 samples and filters like one render of 16 spp.
#[test]
fn merged_captures_hold_every_sample_and_filter_like_one_render_of_them_all() {
    let dir = temp_dir();
    let p = |name: &str| dir.path().join(name);
    render("cornell", 32, 8, 1, &p("a.capture"));
    render("cornell", 32, 8, 2, &p("b.capture"));
    render("cornell", 32, 16, 3, &p("single16.capture"));
    render("cornell", 32, 8, 4, &p("single8.capture"));
    render("cornell", 32, 512, 5, &p("reference.capture"));
    let o = piaf(&[
        "merge",
        p("a.capture").to_str().unwrap(),
        p("b.capture").to_str().unwrap(),
        "--out",
        p("m.capture").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let open = |name: &str| Capture::open(&p(name)).unwrap();
    let (a, b, m) = (open("a.capture"), open("b.capture"), open("m.capture"));
    m.verify().unwrap(); // counts of every pixel layer sum to SPP = 16
    assert_eq!(m.header().samples_per_pixel, 16);
    assert!(m.sample_count().iter().all(|&n| n == 16));
    assert_eq!(m.header().metadata["merged seeds"], "1, 2");
    for ((ra, rb), rm) in a.radiance().iter().zip(b.radiance()).zip(m.radiance()) {
        for ch in 0..3 {
            let mean = (ra[ch] as f64 + rb[ch] as f64) / 2.0;
            assert!((rm[ch] as f64 - mean).abs() <= 1e-6 * mean.abs().max(1e-3));
        }
    }
    for layer in 0..3 {
        let n = m.header().n_pixels();
        for px in 0..n {
            assert!(m.layer_clusters(layer).of(px).len() <= 8);
            let energy = |c: &Capture| -> f64 {
                c.clusters_of(layer, px)
                    .iter()
                    .map(|k| k.radiance[1] as f64)
                    .sum()
            };
            let (ea, eb, em) = (energy(&a), energy(&b), energy(&m));
            assert!(
                (em - ea - eb).abs() <= 1e-4 * (ea + eb).max(1e-3),
                "pixel {px}"
            );
        }
    }

    let reference = open("reference.capture").radiance().to_vec();
    let filtered = |c: &Capture| filter(c, Method::Poisson, &FilterParams::paper()).unwrap();
    let s16 = open("single16.capture");
    let s8 = open("single8.capture");
    let (pt_m, pt_16, pt_8) = (
        rel_mse(m.radiance(), &reference),
        rel_mse(s16.radiance(), &reference),
        rel_mse(s8.radiance(), &reference),
    );
    let (f_m, f_16, f_8) = (
        rel_mse(&filtered(&m), &reference),
        rel_mse(&filtered(&s16), &reference),
        rel_mse(&filtered(&s8), &reference),
    );
    eprintln!(
        "relMSE path traced: merged {pt_m:.4}, 16 spp {pt_16:.4}, 8 spp {pt_8:.4}; Poisson: merged {f_m:.4}, 16 spp {f_16:.4}, 8 spp {f_8:.4}"
    );
    // Path traced, the error of 16 samples is half that of 8 (variance ∝ 1/spp); over
    // 1024 pixels its estimate varies by some 10 %, so the bands are wide but still far
    // from the 2× a merge that lost or doubled samples would show.
    assert!((0.75..1.33).contains(&(pt_m / pt_16)), "{pt_m} vs {pt_16}");
    assert!(pt_m < 0.75 * pt_8, "{pt_m} vs {pt_8}");
    assert!((0.7..1.43).contains(&(f_m / f_16)), "{f_m} vs {f_16}");
    assert!(f_m < f_8, "{f_m} vs {f_8}");
}

#[test]
fn merge_refuses_captures_of_other_scenes_the_same_seed_or_no_sums() {
    let dir = temp_dir();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    render("cornell", 8, 4, 1, Path::new(&p("a.capture")));
    render("bars", 8, 4, 2, Path::new(&p("bars.capture")));
    render("cornell", 16, 4, 2, Path::new(&p("big.capture")));
    tiny_capture()
        .write_atomic(Path::new(&p("old.capture")))
        .unwrap();
    for (other, expect) in [
        ("bars.capture", "scene"),
        ("big.capture", "image size"),
        ("a.capture", "seed 1 appears in more than one"),
        ("old.capture", "no SUMS section"),
    ] {
        let out = p("m.capture");
        let o = piaf(&["merge", &p("a.capture"), &p(other), "--out", &out]);
        assert_eq!(o.status.code(), Some(1), "{other}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{other}: {}", stderr(&o));
        assert!(!Path::new(&out).exists(), "nothing is written on error");
    }
}

/// A write that fails leaves the previous capture of that name as it was, and no
/// temporary file behind.
#[cfg(unix)]
#[test]
fn a_write_that_fails_reports_it_and_keeps_the_previous_capture() {
    let dir = temp_dir();
    let out = dir.path().join("c.capture");
    render("cornell", 32, 4, 1, &out);
    let before = std::fs::read(&out).unwrap();

    // The disk is full: a file size limit makes writes past 100 KiB fail with EFBIG
    // (SIGXFSZ is ignored so that the write returns the error instead of killing piaf).
    let script = format!(
        "trap '' XFSZ; ulimit -f 100; exec '{}' render cornell --width 32 --height 32 --spp 8 --seed 2 --out '{}'",
        piaf_bin().display(),
        out.display()
    );
    let o = Command::new("sh")
        .current_dir(repo_root())
        .args(["-c", &script])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("c.capture"), "{}", stderr(&o));
    assert!(
        stderr(&o).to_lowercase().contains("too large"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        before,
        "the old capture is intact"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");

    // Permission denied: a directory this user may not write into. Tests run as root
    // drop to `nobody` for the write (root may write anywhere).
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
    let locked = dir.path().join("locked");
    std::fs::create_dir(&locked).unwrap();
    let target = locked.join("c.capture");
    std::fs::copy(&out, &target).unwrap();
    let root = String::from_utf8(Command::new("id").arg("-u").output().unwrap().stdout)
        .unwrap()
        .trim()
        == "0";
    let mode = if root { 0o755 } else { 0o555 };
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(mode)).unwrap();
    let mut command = if root {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(piaf_bin());
        c
    } else {
        Command::new(piaf_bin())
    };
    let o = command
        .current_dir(repo_root())
        .args([
            "render", "cornell", "--width", "8", "--height", "8", "--spp", "4", "--out",
        ])
        .arg(&target)
        .output()
        .unwrap();
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("writing the capture") && err.contains("Permission denied"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(&target).unwrap(),
        before,
        "the old capture is intact"
    );

    // The target directory does not exist (or was removed during the render).
    let gone = dir.path().join("gone").join("c.capture");
    let o = piaf_at_root(&[
        "render",
        "cornell",
        "--width",
        "8",
        "--height",
        "8",
        "--spp",
        "4",
        "--out",
        gone.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("gone"), "{}", stderr(&o));
}

/// Two 8 × 8, 4 spp renders of the Cornell box with seeds 1 and 2, as owned data.
fn two_renders() -> (piaf_format::CaptureData, piaf_format::CaptureData) {
    let dir = temp_dir();
    let (a, b) = (dir.path().join("a.capture"), dir.path().join("b.capture"));
    render("cornell", 8, 4, 1, &a);
    render("cornell", 8, 4, 2, &b);
    (
        Capture::open(&a).unwrap().to_data(),
        Capture::open(&b).unwrap().to_data(),
    )
}

/// Opens `data` as written, with fresh CRCs (damage no checksum shows).
fn reopen(data: &piaf_format::CaptureData) -> Capture {
    Capture::from_bytes(&data.to_bytes().unwrap()).unwrap()
}

/// Issue 14: captures whose SPP and clusters hold 2^31 − 2 samples per pixel under a
/// header of 4 spp passed `--verify`; merge, which checks the headers' total, then
/// panicked on the clusters' count overflow. Now verify rejects them and merge returns a
/// typed error.
#[test]
fn merge_of_captures_whose_spp_disagrees_with_the_header_is_an_error() {
    use piaf_format::ClusterStatistics;
    let (mut a, mut b) = two_renders();
    let spp = ClusterStatistics::MAX_SAMPLES - 1;
    for data in [&mut a, &mut b] {
        for i in 0..data.cluster_index.len() - 1 {
            let range = data.cluster_index[i] as usize..data.cluster_index[i + 1] as usize;
            let clusters = &mut data.clusters[range];
            let others: u32 = clusters[1..].iter().map(|c| c.n_samples()).sum();
            let c = clusters[0];
            clusters[0] = ClusterStatistics::from_parts(
                c.radiance,
                c.irradiance,
                c.min,
                c.max,
                spp - others,
                false,
            )
            .unwrap();
        }
        data.sample_count.iter_mut().for_each(|n| *n = spp);
    }
    let (a, b) = (reopen(&a), reopen(&b));
    let err = a.verify().unwrap_err();
    assert!(err.to_string().contains("the header says 4"), "{err}");
    let err = piaf_tracer::merge_captures(&[&a, &b]).unwrap_err();
    assert!(err.to_string().contains("SPP"), "{err}");
}

/// Issue 14: CRC-valid `SUMS` that disagree with the capture (no samples, sums whose
/// means no f32 holds) were merged and resumed into captures that failed `--verify` or
/// held an infinite radiance. Each is now refused, naming the pixel and the problem.
#[test]
fn merge_and_resume_refuse_inconsistent_sums() {
    use piaf_tracer::{RenderState, merge_captures};
    let (a, b) = two_renders();
    let n_layers = a.header.n_layers();
    let k = piaf_tracer::sums_per_pixel(n_layers);
    let damaged = |value_idx: usize, value: f64| {
        let mut d = a.clone();
        let sums = d
            .extra_sections
            .iter_mut()
            .find(|e| e.tag == piaf_format::SUMS_TAG)
            .unwrap();
        // Pixel 3's value.
        let at = (3 * k + value_idx) * 8;
        sums.bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
        reopen(&d)
    };
    let b = reopen(&b);
    for (value_idx, value, expect) in [
        (11, 0.0, "0 samples taken, 4 in SPP"),
        (0, 1e308, "has no finite f32 mean"),
        (7, 1e308, "has no finite f32 mean"),
        (10, 5.0, "samples that hit is 5"),
        (13 + 3, 9.0, "texture samples is 9"),
        (6, -1.0, "negative"),
    ] {
        let c = damaged(value_idx, value);
        let err = merge_captures(&[&c, &b]).unwrap_err().to_string();
        assert!(
            err.contains("pixel (3, 0)") && err.contains(expect),
            "{err}"
        );
        let err = RenderState::from_capture(&c).unwrap_err().to_string();
        assert!(
            err.contains("pixel (3, 0)") && err.contains(expect),
            "{err}"
        );
    }
}
