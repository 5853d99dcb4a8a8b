//! `piaf eval --stability`: every method on the cases where denoisers fail — very few
//! samples, caustics, fireflies from a tiny bright light, overlapping hard shadows,
//! glossy and mirror reflections, black textures, light that arrives only indirectly.
//! For each: error, worst 0.1 % pixel error, energy ratio and bad values, written as
//! `stability.md` and `stability.json`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use piaf_format::Capture;
use piaf_metrics::{
    REL_MSE_EPSILON, bad_values, energy_ratio, read_exr, rel_mse, rel_mse_percentile,
};
use piaf_tracer::{RenderControl, RenderSettings, Scene, load_scene, render};

use crate::reference::{ensure_reference, reference_settings};
use crate::{EvalError, Log, Method, create_dir, eval_command, write_file};

type Result<T> = std::result::Result<T, EvalError>;

/// A case of the suite.
struct Case {
    name: &'static str,
    what: &'static str,
    scene: Source,
    spp: u32,
}

enum Source {
    Bundled(&'static str),
    /// Written by the function into the given directory; returns the OBJ.
    Generated(fn(&Path) -> Result<PathBuf>),
}

const CASES: [Case; 9] = [
    Case {
        name: "cornell-1spp",
        what: "one sample per pixel",
        scene: Source::Bundled("cornell"),
        spp: 1,
    },
    Case {
        name: "cornell-2spp",
        what: "two samples per pixel",
        scene: Source::Bundled("cornell"),
        spp: 2,
    },
    Case {
        name: "cornell-4spp",
        what: "four samples per pixel",
        scene: Source::Bundled("cornell"),
        spp: 4,
    },
    Case {
        name: "water-caustics",
        what: "caustics through water",
        scene: Source::Bundled("water"),
        spp: 16,
    },
    Case {
        name: "tiny-light",
        what: "fireflies: a tiny bright light seen through a mirror",
        scene: Source::Generated(tiny_light),
        spp: 16,
    },
    Case {
        name: "bars-shadows",
        what: "overlapping hard shadows of three lights",
        scene: Source::Bundled("bars"),
        spp: 16,
    },
    Case {
        name: "spheres-glossy",
        what: "glossy and mirror reflections",
        scene: Source::Bundled("spheres"),
        spp: 16,
    },
    Case {
        name: "black-texture",
        what: "a texture with pure black squares",
        scene: Source::Generated(black_texture),
        spp: 16,
    },
    Case {
        name: "indirect-only",
        what: "a light facing the ceiling: only indirect light reaches the floor",
        scene: Source::Generated(indirect_only),
        spp: 16,
    },
];

/// One method on one case.
#[derive(Debug, serde::Serialize)]
pub struct Outcome {
    pub case: &'static str,
    pub method: &'static str,
    pub spp: u32,
    pub rel_mse: f64,
    /// The 99.9th percentile of the per-pixel relMSE.
    pub worst_0_1_percent: f64,
    /// Mean luminance of the output over that of the reference.
    pub energy_ratio: f64,
    /// NaN, infinite or negative channel values.
    pub bad_values: usize,
}

const CAMERA: &str = r#"{"eye": [0, 2.2, -3.2], "target": [0, 0.3, 0], "up": [0, 1, 0], "fov_y_deg": 50, "width": 64, "height": 64}"#;

/// The floor quad and the two triangles of each extra quad, as OBJ text.
fn quad(v: &mut Vec<[f32; 3]>, faces: &mut String, corners: [[f32; 3]; 4]) {
    let base = v.len() + 1;
    v.extend(corners);
    let _ = writeln!(faces, "f {} {} {}", base, base + 1, base + 2);
    let _ = writeln!(faces, "f {} {} {}", base, base + 2, base + 3);
}

fn write_obj(
    dir: &Path,
    name: &str,
    mtl: &str,
    groups: &[(&str, Vec<[[f32; 3]; 4]>)],
) -> Result<PathBuf> {
    create_dir(dir)?;
    let mut vertices = Vec::new();
    let mut body = String::new();
    for (material, quads) in groups {
        let _ = writeln!(body, "usemtl {material}");
        for q in quads {
            quad(&mut vertices, &mut body, *q);
        }
    }
    let mut obj = format!("mtllib {name}.mtl\n");
    for p in &vertices {
        let _ = writeln!(obj, "v {} {} {}", p[0], p[1], p[2]);
    }
    obj += &body;
    write_file(&dir.join(format!("{name}.mtl")), mtl.as_bytes())?;
    write_file(&dir.join("camera.json"), CAMERA.as_bytes())?;
    let path = dir.join(format!("{name}.obj"));
    write_file(&path, obj.as_bytes())?;
    Ok(path)
}

/// Counter-clockwise seen from above (+y): faces up.
const FLOOR: [[f32; 3]; 4] = [
    [-2.0, 0.0, -2.0],
    [-2.0, 0.0, 2.0],
    [2.0, 0.0, 2.0],
    [2.0, 0.0, -2.0],
];

/// A floor, a dim overhead light, a tilted mirror and a tiny light 4 000 times
/// brighter facing it: the caustic the mirror throws is found only by BSDF sampling.
fn tiny_light(dir: &Path) -> Result<PathBuf> {
    let mtl = "newmtl floor\nKd 0.7 0.7 0.7\nnewmtl sky\nKe 0.5 0.5 0.5\nnewmtl mirror\nillum 5\nKs 0.9 0.9 0.9\nnewmtl tiny\nKe 2000 2000 2000\n";
    let s = 0.03;
    write_obj(
        dir,
        "tiny",
        mtl,
        &[
            ("floor", vec![FLOOR]),
            // Facing down (clockwise from above).
            (
                "sky",
                vec![[
                    [-1.0, 3.0, -1.0],
                    [1.0, 3.0, -1.0],
                    [1.0, 3.0, 1.0],
                    [-1.0, 3.0, 1.0],
                ]],
            ),
            // A mirror leaning back at the far side, facing the camera and the floor.
            (
                "mirror",
                vec![[
                    [-1.0, 0.0, 1.5],
                    [1.0, 0.0, 1.5],
                    [1.0, 1.5, 2.2],
                    [-1.0, 1.5, 2.2],
                ]],
            ),
            // The tiny light, facing the mirror (+z).
            (
                "tiny",
                vec![[
                    [-s, 1.0 - s, 0.0],
                    [s, 1.0 - s, 0.0],
                    [s, 1.0 + s, 0.0],
                    [-s, 1.0 + s, 0.0],
                ]],
            ),
        ],
    )
}

/// A checker floor whose dark squares are pure black (T = 0), under an area light.
fn black_texture(dir: &Path) -> Result<PathBuf> {
    create_dir(dir)?;
    let img = image::RgbImage::from_fn(64, 64, |x, y| {
        if (x / 8 + y / 8) % 2 == 0 {
            image::Rgb([0, 0, 0])
        } else {
            image::Rgb([220, 220, 220])
        }
    });
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| EvalError::Plan(format!("encoding checker.png: {e}")))?;
    write_file(&dir.join("checker.png"), &png)?;
    let mtl = "newmtl floor\nmap_Kd checker.png\nnewmtl light\nKe 6 6 6\n";
    let obj = write_obj(
        dir,
        "black",
        mtl,
        &[
            ("floor", vec![FLOOR]),
            (
                "light",
                vec![[
                    [-0.5, 2.5, -0.5],
                    [0.5, 2.5, -0.5],
                    [0.5, 2.5, 0.5],
                    [-0.5, 2.5, 0.5],
                ]],
            ),
        ],
    )?;
    // The floor's texture coordinates: add vt and use them on the floor's faces.
    let text = std::fs::read_to_string(&obj).map_err(|source| EvalError::Io {
        what: "reading",
        path: obj.clone(),
        source,
    })?;
    let text = text
        .replacen(
            "usemtl floor\n",
            "vt 0 0\nvt 0 4\nvt 4 4\nvt 4 0\nusemtl floor\n",
            1,
        )
        .replacen("f 1 2 3\nf 1 3 4\n", "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n", 1);
    write_file(&obj, text.as_bytes())?;
    Ok(obj)
}

/// A room whose only light faces the ceiling: the floor sees only light bounced off the
/// ceiling and walls.
fn indirect_only(dir: &Path) -> Result<PathBuf> {
    let mtl = "newmtl white\nKd 0.75 0.75 0.75\nnewmtl light\nKe 30 30 30\n";
    let (h, r) = (2.5f32, 2.0f32);
    write_obj(
        dir,
        "indirect",
        mtl,
        &[
            (
                "white",
                vec![
                    FLOOR,
                    // Ceiling, facing down.
                    [[-r, h, -r], [r, h, -r], [r, h, r], [-r, h, r]],
                    // Back wall (z = r), facing -z.
                    [[-r, 0.0, r], [-r, h, r], [r, h, r], [r, 0.0, r]],
                    // Side walls facing inward.
                    [[-r, 0.0, -r], [-r, h, -r], [-r, h, r], [-r, 0.0, r]],
                    [[r, 0.0, -r], [r, 0.0, r], [r, h, r], [r, h, -r]],
                ],
            ),
            // The light, facing up (counter-clockwise from above), just under the ceiling.
            (
                "light",
                vec![[
                    [-0.4, 2.0, -0.4],
                    [-0.4, 2.0, 0.4],
                    [0.4, 2.0, 0.4],
                    [0.4, 2.0, -0.4],
                ]],
            ),
        ],
    )
}

fn scene_of(case: &Case, cache: &Path) -> Result<Scene> {
    Ok(match case.scene {
        Source::Bundled(name) => load_scene(name, None)?,
        Source::Generated(write) => {
            let dir = cache.join(case.name);
            let obj = write(&dir)?;
            piaf_tracer::Scene::from_obj(&obj, &dir.join("camera.json"))?
        }
    })
}

fn outcome(case: &Case, method: Method, image: &[[f32; 3]], reference: &[[f32; 3]]) -> Outcome {
    Outcome {
        case: case.name,
        method: method.label(),
        spp: case.spp,
        rel_mse: rel_mse(image, reference, REL_MSE_EPSILON),
        worst_0_1_percent: rel_mse_percentile(image, reference, REL_MSE_EPSILON, 0.999),
        energy_ratio: energy_ratio(image, reference),
        bad_values: bad_values(image),
    }
}

/// Runs the suite at `size` × `size` with references of `reference_spp`; writes
/// `stability.md` and `stability.json` into `out`.
pub fn stability(size: u32, reference_spp: u32, out: &Path, log: &dyn Log) -> Result<Vec<Outcome>> {
    let cache = Path::new(".piaf-cache/stability");
    let mut outcomes = Vec::new();
    for case in &CASES {
        log.note(&format!("stability case {} ({} spp)", case.name, case.spp));
        let scene = scene_of(case, cache)?;
        let ref_settings =
            reference_settings(&scene, reference_spp, 1_000_003, (Some(size), Some(size)));
        let (ref_path, _) = ensure_reference(&scene, &ref_settings, log)?;
        let (_, _, reference) = read_exr(&ref_path)?;
        let mut settings = RenderSettings::defaults_for(&scene);
        (settings.width, settings.height, settings.spp, settings.seed) = (size, size, case.spp, 1);
        let rendered = render(&scene, &settings, &RenderControl::default())?;
        let mut capture = Capture::from_data(&rendered.capture.expect("clustering is on"))?;
        for run in crate::run_methods(&mut capture, &rendered.image)? {
            outcomes.push(outcome(case, run.method, &run.image, &reference));
        }
    }
    let mut md = format!(
        "# Stability where methods fail\n\nGenerated by `{}` at {size} × {size}, references of {reference_spp} spp (plain path tracing). Per case and method: relMSE (ε = 0.01), the 99.9th percentile of the per-pixel relMSE, the energy ratio (mean luminance of the output over the reference's) and the count of NaN, infinite or negative values.\n\n| case | what | spp | method | relMSE | worst 0.1 % | energy | bad values |\n|---|---|---|---|---|---|---|---|\n",
        eval_command("eval --stability")
    );
    for o in &outcomes {
        let what = CASES
            .iter()
            .find(|c| c.name == o.case)
            .map_or("", |c| c.what);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.5} | {:.4} | {:.3} | {} |",
            o.case,
            what,
            o.spp,
            o.method,
            o.rel_mse,
            o.worst_0_1_percent,
            o.energy_ratio,
            o.bad_values
        );
    }
    let _ = writeln!(md, "\n## Where piaf does worse than path tracing alone\n");
    let mut any = false;
    for case in &CASES {
        let get = |m: &str| {
            outcomes
                .iter()
                .find(|o| o.case == case.name && o.method == m)
        };
        if let (Some(pt), Some(piaf)) =
            (get(Method::PathTracing.label()), get(Method::Piaf.label()))
            && piaf.rel_mse > pt.rel_mse
        {
            any = true;
            let _ = writeln!(
                md,
                "- {} ({}): relMSE {:.5} against {:.5} unfiltered.",
                case.name, case.what, piaf.rel_mse, pt.rel_mse
            );
        }
    }
    if !any {
        let _ = writeln!(md, "Nowhere in this run.");
    }
    create_dir(out)?;
    write_file(&out.join("stability.md"), md.as_bytes())?;
    write_file(
        &out.join("stability.json"),
        serde_json::to_string_pretty(&outcomes)
            .expect("outcomes serialise")
            .as_bytes(),
    )?;
    Ok(outcomes)
}
