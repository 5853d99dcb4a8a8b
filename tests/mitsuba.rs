//! piaf's tracer against an independent renderer: Mitsuba 3 (`scalar_rgb`, `path`, box
//! filter) renders the bundled scenes under the same conventions
//! (`tools/mitsuba_reference.py`); piaf's relMSE against a high-spp Mitsuba reference
//! must fall as 1/spp with no floor and stay close to Mitsuba's own at equal spp
//! (`tools/mitsuba_check.py`). Needs `python3 -m pip install -r tools/requirements.txt`.

use std::process::Command;

use crate::support::{piaf_bin, repo_root};

fn check(scene: &str, size: u32, reference_spp: u32, spp: &str) {
    let o = Command::new("python3")
        .current_dir(repo_root())
        .arg("tools/mitsuba_check.py")
        .arg(piaf_bin())
        .arg(format!("scenes/{scene}/scene.toml"))
        .args([
            "--size",
            &size.to_string(),
            "--reference-spp",
            &reference_spp.to_string(),
            "--spp",
            spp,
        ])
        .output()
        .expect("running python3 (install Python 3 and `pip install -r tools/requirements.txt`)");
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !err.contains("No module named"),
        "Mitsuba is not installed: python3 -m pip install -r tools/requirements.txt\n{err}"
    );
    assert!(
        o.status.success(),
        "{scene} disagrees with Mitsuba:\n{out}\n{err}"
    );
    eprintln!("{out}");
}

#[test]
fn cornell_agrees_with_mitsuba() {
    check("cornell", 24, 8192, "16,64,256,1024");
}

#[test]
fn spheres_agree_with_mitsuba() {
    // Caustics from the small lights in the metal spheres: fireflies need more samples.
    check("spheres", 24, 32768, "256,1024,4096");
}

#[test]
fn bars_agree_with_mitsuba() {
    check("bars", 24, 8192, "16,64,256,1024");
}

#[test]
fn water_agrees_with_mitsuba() {
    // Caustics through the water surface: as for the spheres.
    check("water", 24, 16384, "256,1024,4096");
}
