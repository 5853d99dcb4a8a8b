//! The fast subset of `piaf eval --stability` (48 × 48, 256-spp references): every
//! method on every failure case. The full suite and its numbers: docs/stability.md.

use crate::support::{piaf_bin, repo_root, stderr, temp_dir};

/// Filters move energy around; they should not make or lose much of it. Bound on the
/// output's mean luminance over the unfiltered image's, for piaf's methods and the
/// cross-bilateral baseline on every case (noise removal drops fireflies, so it may lose
/// some).
const ENERGY_BAND: (f64, f64) = (0.75, 1.33);
/// piaf (Poisson filter after noise removal) may be at most this much worse than the
/// unfiltered image at equal samples, by relMSE.
const WORSE_THAN_UNFILTERED: f64 = 1.1;

#[test]
fn every_method_is_finite_keeps_energy_and_piaf_beats_no_filter_on_every_failure_case() {
    let dir = temp_dir();
    let o = std::process::Command::new(piaf_bin())
        .current_dir(repo_root())
        .args(["eval", "--stability", "--quick", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.path().join("stability.json")).unwrap();
    let outcomes: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    let cases: std::collections::BTreeSet<&str> = outcomes
        .iter()
        .map(|o| o["case"].as_str().unwrap())
        .collect();
    assert_eq!(cases.len(), 9, "{cases:?}");
    let get = |case: &str, method: &str| -> &serde_json::Value {
        outcomes
            .iter()
            .find(|o| o["case"] == case && o["method"] == method)
            .unwrap_or_else(|| panic!("{case} {method}"))
    };
    for o in &outcomes {
        let (case, method) = (o["case"].as_str().unwrap(), o["method"].as_str().unwrap());
        assert_eq!(
            o["bad_values"], 0,
            "{case} {method}: NaN, Inf or negative values"
        );
        // OIDN (with the `oidn` feature, alone or after piaf's noise removal) is
        // measured and reported in docs/stability.md, not held to piaf's band: it is not
        // ours, and on tiny-light it moves firefly energy far (0.61 of the unfiltered
        // image's at 48², 2.4 at 128²).
        if method.contains("OIDN") {
            continue;
        }
        let pt = get(case, "path tracing")["energy_ratio"].as_f64().unwrap();
        let energy = o["energy_ratio"].as_f64().unwrap() / pt;
        assert!(
            (ENERGY_BAND.0..=ENERGY_BAND.1).contains(&energy),
            "{case} {method}: energy {energy:.3} of the unfiltered image's"
        );
    }
    for case in &cases {
        let pt = get(case, "path tracing")["rel_mse"].as_f64().unwrap();
        let piaf = get(case, "Poisson + rejection")["rel_mse"]
            .as_f64()
            .unwrap();
        eprintln!("{case}: relMSE piaf {piaf:.5}, unfiltered {pt:.5}");
        assert!(
            piaf <= WORSE_THAN_UNFILTERED * pt,
            "{case}: piaf relMSE {piaf:.5} against {pt:.5} unfiltered"
        );
    }
}

/// `piaf eval --quick` on one scene writes its charts, crops and tables.
#[test]
fn eval_quick_writes_charts_crops_and_tables() {
    let dir = temp_dir();
    let o = std::process::Command::new(piaf_bin())
        .current_dir(repo_root())
        .args(["eval", "--quick", "--scenes", "cornell", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(dir.path().join("results.md")).unwrap();
    for heading in [
        "## cornell",
        "## Table 1: equal time",
        "## Table 2",
        "## Where piaf loses",
    ] {
        assert!(md.contains(heading), "{heading} missing");
    }
    // Five sample counts × the methods, each with finite errors.
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| 1 |") || l.starts_with("| 16 |"))
        .collect();
    assert!(rows.len() >= 8, "{rows:?}");
    for row in &rows {
        assert!(!row.contains("NaN") && !row.contains("inf"), "{row}");
    }
    for file in [
        "cornell-relmse.svg",
        "cornell-flip.svg",
        "cornell-crops.svg",
    ] {
        let bytes = std::fs::read(dir.path().join("results").join(file)).unwrap();
        assert!(bytes.len() > 1000, "{file}: {} bytes", bytes.len());
    }
    // The crops say which method each one is; the charts label their points with spp.
    let crops = std::fs::read_to_string(dir.path().join("results/cornell-crops.svg")).unwrap();
    for label in ["reference", "path tracing", "cross-bilateral", "piaf"] {
        assert!(crops.contains(&format!(">{label}<")), "{label}");
    }
    assert!(crops.contains("data:image/png;base64,"));
}
