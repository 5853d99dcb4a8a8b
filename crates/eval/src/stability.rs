//! `piaf eval --stability`: every method on the cases where denoisers fail — very few
//! samples, caustics, fireflies from a tiny bright light, overlapping hard shadows,
//! glossy and mirror reflections, black textures, light that arrives only indirectly.
//! For each: error, worst 0.1 % pixel error, energy ratio and bad values, written as
//! `stability.md` and `stability.json`.

use std::fmt::Write as _;
use std::path::Path;

use piaf_format::Capture;
use piaf_metrics::{
    REL_MSE_EPSILON, bad_values, energy_ratio, read_exr, rel_mse, rel_mse_percentile,
};
use piaf_tracer::{RenderControl, RenderSettings, Scene, load_scene_with, render};

use crate::log::{EvalError, Log, create_dir, eval_command, write_file};
use crate::methods::{Method, mixing_note, run_methods};
use crate::reference::{ensure_reference, reference_settings};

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
    /// One of scenegen's stability scenes (`piaf_scenegen::STABILITY_SCENE_NAMES`),
    /// written into the cache.
    Generated(&'static str),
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
        scene: Source::Generated("tiny-light"),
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
        scene: Source::Generated("black-texture"),
        spp: 16,
    },
    Case {
        name: "indirect-only",
        what: "a light facing the ceiling: only indirect light reaches the floor",
        scene: Source::Generated("indirect-only"),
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

fn scene_of(case: &Case, cache: &Path) -> Result<Scene> {
    Ok(match case.scene {
        Source::Bundled(name) => load_scene_with(name, None, &piaf_scenegen::scene_files)?,
        Source::Generated(name) => {
            let dir = cache.join(case.name);
            let files = piaf_scenegen::stability_scene_files(name)
                .ok_or_else(|| EvalError::Plan(format!("scenegen has no scene {name}")))?;
            piaf_scenegen::write_scene_files(&dir, &files).map_err(|source| EvalError::Io {
                what: "writing the scene into",
                path: dir.clone(),
                source,
            })?;
            piaf_tracer::Scene::from_scene_file(&dir.join("scene.toml"))?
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

/// Runs the suite at `size` × `size` with references of `reference_spp`, the Poisson
/// filter with `mixing`; writes `stability.md` and `stability.json` into `out`.
pub fn stability(
    size: u32,
    reference_spp: u32,
    mixing: piaf_filter::Mixing,
    out: &Path,
    log: &dyn Log,
) -> Result<Vec<Outcome>> {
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
        let mut capture =
            Capture::from_parts(&rendered.capture.expect("clustering is on").parts())?;
        for run in run_methods(&mut capture, &rendered.image, mixing)? {
            outcomes.push(outcome(case, run.method, &run.image, &reference));
        }
    }
    let note = mixing_note(mixing);
    let mut md = format!(
        "# Stability where methods fail\n\nGenerated by `{}` at {size} × {size}, references of {reference_spp} spp (plain path tracing){}. Per case and method: relMSE (ε = 0.01), the 99.9th percentile of the per-pixel relMSE, the energy ratio (mean luminance of the output over the reference's) and the count of NaN, infinite or negative values.\n\n| case | what | spp | method | relMSE | worst 0.1 % | energy | bad values |\n|---|---|---|---|---|---|---|---|\n",
        eval_command(&format!(
            "eval --stability{} --out docs",
            note.map_or(String::new(), |n| format!(" --mixing {n}"))
        )),
        note.map_or(String::new(), |n| format!(
            ", the Poisson filter with the {n} mixing"
        ))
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
