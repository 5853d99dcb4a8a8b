//! `piaf eval`: error against time for piaf's methods and the ones a user would pick
//! instead, on every bundled scene, written as charts, tables, crops and
//! `docs/results.md`. Every number comes from this run; nothing is copied by hand.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use piaf_format::{Capture, CaptureStatistics};
use piaf_metrics::{ImageRef, display, hdr_flip, read_exr, rel_mse};
use piaf_tracer::{RenderControl, RenderSettings, Scene, load_scene_with, render};

use crate::chart::{Series, error_against_time_svg};
use crate::log::{EvalError, Log, create_dir, eval_command, write_file};
use crate::methods::{Method, mixing_note, run_methods};
use crate::reference::{ensure_reference, reference_settings};

/// What `piaf eval` runs.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// A few minutes instead of about half an hour: 64 × 64 images, 1–16 spp, 256-spp
    /// references.
    pub quick: bool,
    /// Scenes to evaluate (bundled names, scene files or directories).
    pub scenes: Vec<String>,
    /// Directory for results.md; charts and crops go to its results/ folder. The default,
    /// `out/eval`, keeps a run inside a clone from overwriting the committed `docs/`
    /// (regenerate those with `--out docs`).
    pub out: PathBuf,
    /// The Poisson filter's mixing (`--mixing`): the default's unless another is to be
    /// measured.
    pub mixing: piaf_filter::Mixing,
}

/// Every bundled scene, in the order of the page.
pub const SCENES: [&str; 4] = ["cornell", "spheres", "bars", "water"];

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            quick: false,
            scenes: SCENES.iter().map(|s| s.to_string()).collect(),
            out: PathBuf::from("out/eval"),
            mixing: piaf_filter::FilterParams::paper().mixing,
        }
    }
}

/// The sizes of a run.
struct Plan {
    size: Option<u32>,
    spp: Vec<u32>,
    reference_spp: u32,
    /// The sample count of Tables 1 and 2 and of the crops.
    table_spp: u32,
}

impl Plan {
    fn new(quick: bool) -> Self {
        if quick {
            Plan {
                size: Some(64),
                spp: vec![1, 2, 4, 8, 16],
                reference_spp: 256,
                table_spp: 16,
            }
        } else {
            Plan {
                size: None,
                spp: vec![1, 2, 4, 8, 16, 32, 64, 128, 256],
                reference_spp: 4096,
                table_spp: 16,
            }
        }
    }
}

/// One method at one sample count.
#[derive(Debug, Clone)]
struct Measurement {
    method: Method,
    spp: u32,
    trace_s: f64,
    rejection_s: f64,
    filter_s: f64,
    rel_mse: f64,
    flip: f64,
}

impl Measurement {
    fn total_s(&self) -> f64 {
        self.trace_s + self.rejection_s + self.filter_s
    }
}

/// What Tables 1 and 2 need of one scene.
struct SceneTables {
    spp: u32,
    trace_s: f64,
    rejection_s: f64,
    filter_s: f64,
    piaf_error: f64,
    equal_time_spp: u32,
    equal_time_error: f64,
    stats: CaptureStatistics,
    capture_bytes: u64,
}

struct SceneResult {
    name: String,
    width: u32,
    height: u32,
    reference_spp: u32,
    reference_s: f64,
    rows: Vec<Measurement>,
    tables: SceneTables,
    strip: String,
}

fn errors(image: &[[f32; 3]], reference: &[[f32; 3]], w: usize, h: usize) -> (f64, f64) {
    let flip = hdr_flip(&ImageRef::new(w, h, image), &ImageRef::new(w, h, reference)).mean;
    (
        rel_mse(image, reference, piaf_metrics::REL_MSE_EPSILON),
        flip,
    )
}

fn settings_for(scene: &Scene, plan: &Plan, spp: u32, clusters: bool) -> RenderSettings {
    let mut s = RenderSettings::defaults_for(scene);
    if let Some(size) = plan.size {
        (s.width, s.height) = (size, size);
    }
    s.spp = spp;
    s.seed = 1;
    if !clusters {
        s.clusters = None;
    }
    s
}

/// Error against time of every method on `options.scenes`: writes `results.md` into
/// `options.out` and the charts and crops into its `results/` folder; returns the page.
pub fn error_against_time(options: &EvalOptions, log: &dyn Log) -> Result<PathBuf, EvalError> {
    let plan = Plan::new(options.quick);
    if options.scenes.is_empty() {
        return Err(EvalError::Plan("--scenes lists no scene".into()));
    }
    let results_dir = options.out.join("results");
    create_dir(&results_dir)?;
    let start = Instant::now();
    let mut results = Vec::new();
    for name in &options.scenes {
        let scene = load_scene_with(name, None, &piaf_scenegen::scene_files)?;
        results.push(evaluate_scene(
            &scene,
            &plan,
            options.mixing,
            &results_dir,
            log,
        )?);
    }
    let minutes = start.elapsed().as_secs_f64() / 60.0;
    let md = results_markdown(&results, &plan, options, minutes);
    let md_path = options.out.join("results.md");
    write_file(&md_path, md.as_bytes())?;
    Ok(md_path)
}

fn evaluate_scene(
    scene: &Scene,
    plan: &Plan,
    mixing: piaf_filter::Mixing,
    dir: &Path,
    log: &dyn Log,
) -> Result<SceneResult, EvalError> {
    let ref_settings =
        reference_settings(scene, plan.reference_spp, 1_000_003, (plan.size, plan.size));
    let (ref_path, record) = ensure_reference(scene, &ref_settings, log)?;
    let (rw, rh, reference) = read_exr(&ref_path)?;
    let (w, h) = (rw as usize, rh as usize);
    let mut rows = Vec::new();
    let mut kept = None;
    let mut tables = None;
    for &spp in &plan.spp {
        log.note(&format!("eval {} at {spp} spp", scene.name));
        // Path tracing alone is timed without clustering (the image is the same).
        let plain = render(
            scene,
            &settings_for(scene, plan, spp, false),
            &RenderControl::default(),
        )?;
        let out = render(
            scene,
            &settings_for(scene, plan, spp, true),
            &RenderControl::default(),
        )?;
        let bytes = out.capture.expect("clustering was on").to_bytes()?;
        let capture_bytes = bytes.len() as u64;
        let mut capture = Capture::from_bytes(&bytes)?;
        let runs = run_methods(&mut capture, &out.image, mixing)?;
        for run in &runs {
            let (rel_mse, flip) = errors(&run.image, &reference, w, h);
            rows.push(Measurement {
                method: run.method,
                spp,
                // Path tracing and OIDN need no clusters: they are timed on the plain trace.
                trace_s: if run.method.uses_clusters() {
                    out.trace_seconds
                } else {
                    plain.trace_seconds
                },
                rejection_s: run.rejection_s,
                filter_s: run.filter_s,
                rel_mse,
                flip,
            });
        }
        let image_of = |method: Method| {
            runs.iter()
                .find(|r| r.method == method)
                .map(|r| r.image.clone())
        };
        if spp == plan.table_spp {
            // Table 1: path tracing for the time piaf took in all.
            let piaf = rows
                .iter()
                .rev()
                .find(|r| r.method == Method::Piaf)
                .expect("piaf was measured");
            let (rej_s, piaf_s, e_piaf) = (piaf.rejection_s, piaf.filter_s, piaf.rel_mse);
            let total = out.trace_seconds + rej_s + piaf_s;
            let equal_spp =
                ((spp as f64 * total / plain.trace_seconds.max(1e-9)).round() as u32).max(spp);
            let equal = render(
                scene,
                &settings_for(scene, plan, equal_spp, false),
                &RenderControl::default(),
            )?;
            let (e_equal, _) = errors(&equal.image, &reference, w, h);
            tables = Some(SceneTables {
                spp,
                trace_s: out.trace_seconds,
                rejection_s: rej_s,
                filter_s: piaf_s,
                piaf_error: e_piaf,
                equal_time_spp: equal_spp,
                equal_time_error: e_equal,
                stats: CaptureStatistics::try_of(&capture)?,
                capture_bytes,
            });
            kept = Some((
                out.image.clone(),
                image_of(Method::CrossBilateral).expect("measured"),
                image_of(Method::Piaf).expect("measured"),
                image_of(Method::Oidn),
            ));
        }
    }
    let tables = tables.expect("the table spp is in the plan");
    let (pt, cb, piaf, oidn) = kept.expect("the table spp is in the plan");

    for (metric, label, pick) in [
        (
            "relmse",
            "relMSE (ε = 0.01)",
            (|m: &Measurement| m.rel_mse) as fn(&Measurement) -> f64,
        ),
        ("flip", "HDR-FLIP (mean)", |m: &Measurement| m.flip),
    ] {
        let series: Vec<Series> = Method::available()
            .into_iter()
            .map(|method| {
                let rows: Vec<&Measurement> = rows.iter().filter(|r| r.method == method).collect();
                Series {
                    label: method.label().to_string(),
                    points: rows.iter().map(|r| (r.total_s(), pick(r))).collect(),
                    spp: rows.iter().map(|r| r.spp).collect(),
                }
            })
            .collect();
        let title = format!("{}: {label} against time ({} × {})", scene.name, w, h);
        let svg = error_against_time_svg(&title, label, &series);
        write_file(
            &dir.join(format!("{}-{metric}.svg", scene.name)),
            svg.as_bytes(),
        )?;
    }
    let strip = format!("{}-crops.svg", scene.name);
    let mut tiles = vec![&reference, &pt, &cb, &piaf];
    tiles.extend(oidn.as_ref());
    let mut labels = vec![
        "reference",
        Method::PathTracing.label(),
        Method::CrossBilateral.label(),
        "piaf",
    ];
    labels.extend(oidn.as_ref().map(|_| Method::Oidn.label()));
    write_strip(&dir.join(&strip), w, h, &tiles, &labels)?;
    Ok(SceneResult {
        name: scene.name.clone(),
        width: rw,
        height: rh,
        reference_spp: record.spp,
        reference_s: record.seconds,
        rows,
        tables,
        strip,
    })
}

/// The crop where the filters differ most: the w/4 × h/4 window with the largest summed
/// |piaf − cross-bilateral| relative to the reference.
fn crop_window(w: usize, h: usize, images: &[&Vec<[f32; 3]>]) -> (usize, usize, usize) {
    let (reference, cb, piaf) = (images[0], images[2], images[3]);
    let side = (w.min(h) / 4).max(1);
    let diff: Vec<f64> = (0..w * h)
        .map(|i| {
            (0..3)
                .map(|c| ((piaf[i][c] - cb[i][c]) as f64).abs() / (reference[i][c] as f64 + 0.05))
                .sum()
        })
        .collect();
    let mut best = (0, 0, f64::MIN);
    let step = (side / 4).max(1);
    for y in (0..=h - side).step_by(step) {
        for x in (0..=w - side).step_by(step) {
            let s: f64 = (y..y + side)
                .flat_map(|yy| (x..x + side).map(move |xx| yy * w + xx))
                .map(|i| diff[i])
                .sum();
            if s > best.2 {
                best = (x, y, s);
            }
        }
    }
    (best.0, best.1, side)
}

/// reference | path tracing | cross-bilateral | piaf (| OIDN), the same crop of each,
/// enlarged, each with its label under it: an SVG holding the crops as one embedded PNG.
fn write_strip(
    path: &Path,
    w: usize,
    h: usize,
    images: &[&Vec<[f32; 3]>],
    labels: &[&str],
) -> Result<(), EvalError> {
    let (x0, y0, side) = crop_window(w, h, images);
    let scale = (160 / side).max(1);
    let (tile, gap) = (side * scale, 6);
    let width = images.len() * tile + (images.len() - 1) * gap;
    let mut img = image::RgbImage::from_pixel(width as u32, tile as u32, image::Rgb([255; 3]));
    for (k, pixels) in images.iter().enumerate() {
        let shown = display(pixels);
        for ty in 0..tile {
            for tx in 0..tile {
                let p = shown[(y0 + ty / scale) * w + x0 + tx / scale];
                let rgb = p.map(|c| (c * 255.0).round() as u8);
                img.put_pixel((k * (tile + gap) + tx) as u32, ty as u32, image::Rgb(rgb));
            }
        }
    }
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| EvalError::Plan(format!("encoding the crop strip: {e}")))?;
    use base64::Engine as _;
    let png = base64::engine::general_purpose::STANDARD.encode(&bytes);
    let label_h = 22;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<image width=\"{width}\" height=\"{tile}\" href=\"data:image/png;base64,{png}\"/>\n",
        tile + label_h
    );
    for (k, label) in labels.iter().enumerate() {
        let _ = writeln!(
            svg,
            "<text x=\"{}\" y=\"{}\" font-family=\"sans-serif\" font-size=\"13\" text-anchor=\"middle\">{label}</text>",
            k * (tile + gap) + tile / 2,
            tile + 16
        );
    }
    svg += "</svg>\n";
    write_file(path, svg.as_bytes())
}

fn results_markdown(
    results: &[SceneResult],
    plan: &Plan,
    options: &EvalOptions,
    minutes: f64,
) -> String {
    let mut md = String::new();
    let note = mixing_note(options.mixing);
    let mixing_arg = note.map_or(String::new(), |n| format!(" --mixing {n}"));
    let _ = writeln!(
        md,
        "# Results\n\nGenerated by `{}` in {minutes:.1} minutes on a 2-core machine, with the references cached under `.piaf-cache/`; a first run also renders them, {:.1} minutes more. Every number below is from that run; rerun the command to regenerate this page and `docs/results/`. Times are wall-clock seconds on a shared machine: compare them within one run.\n",
        eval_command(&format!(
            "eval{}{mixing_arg} --out docs",
            if options.quick { " --quick" } else { "" }
        )),
        results.iter().map(|r| r.reference_s).sum::<f64>() / 60.0
    );
    let _ = writeln!(
        md,
        "**Metrics**: relMSE = mean over pixels and channels of (x − r)² / (r² + 0.01); HDR-FLIP = the mean of NVIDIA's FLIP over ACES exposures (`crates/metrics`). **Methods**: path tracing alone (timed without clustering); the paper's cross-bilateral filter; piaf's Poisson filter{} without and with noise removal (d = the capture's samples per pixel clamped to 4..16, and in the layer of longer paths also to 4..32 and 4..64, a cluster keeping a third of its light for each of the three it passes; µ = 0.5, σ = 11); Intel Open Image Denoise 2.5.1 (`RT` filter, HDR, with the capture's albedo and normal; its time is the plain trace plus its own) alone and after piaf's noise removal (d = the capture's samples per pixel clamped to 4..16 in every layer, what `--density d` gives; on the image without its lone outliers, their energy spread back over it first, flagged light with support such as a caustic left in place, and nothing added where no sample met a surface that reflects light; its time adds the clustered trace and the noise removal), when built with the `oidn` feature. Every capture is seed 1; references are plain path tracing at {} spp, seed 1000003.\n",
        note.map_or(String::new(), |n| format!(" (with the {n} mixing)")),
        plan.reference_spp
    );
    for r in results {
        let _ = writeln!(
            md,
            "## {}\n\n{} × {}; reference {} spp ({:.0} s).\n\n![relMSE against time](results/{}-relmse.svg)\n![FLIP against time](results/{}-flip.svg)\n",
            r.name, r.width, r.height, r.reference_spp, r.reference_s, r.name, r.name
        );
        let _ = writeln!(
            md,
            "| spp | method | trace s | noise removal s | filter s | total s | relMSE | FLIP |\n|---|---|---|---|---|---|---|---|"
        );
        for m in &r.rows {
            let _ = writeln!(
                md,
                "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.5} | {:.4} |",
                m.spp,
                m.method.label(),
                m.trace_s,
                m.rejection_s,
                m.filter_s,
                m.total_s(),
                m.rel_mse,
                m.flip
            );
        }
        let _ = writeln!(
            md,
            "\nCrops at {} spp, where piaf and the cross-bilateral filter differ most, each labelled: reference, path tracing, cross-bilateral, piaf{}.\n\n![crops](results/{})\n",
            plan.table_spp,
            if piaf_filter::OIDN_AVAILABLE {
                ", OIDN"
            } else {
                ""
            },
            r.strip
        );
    }
    let _ = writeln!(
        md,
        "## Table 1: equal time\n\npiaf at {} spp against path tracing given the same total time (the paper's Table 1).\n\n| scene | spp | tracing s | noise removal s | filtering s | total s | piaf relMSE | path tracing spp in that time | its relMSE |\n|---|---|---|---|---|---|---|---|---|",
        plan.table_spp
    );
    for r in results {
        let t = &r.tables;
        let _ = writeln!(
            md,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.5} | {} | {:.5} |",
            r.name,
            t.spp,
            t.trace_s,
            t.rejection_s,
            t.filter_s,
            t.trace_s + t.rejection_s + t.filter_s,
            t.piaf_error,
            t.equal_time_spp,
            t.equal_time_error
        );
    }
    let _ = writeln!(
        md,
        "\n## Table 2: the captures\n\nAt {} spp, after noise removal (the paper's Table 2).\n\n| scene | clusters | single-sample clusters | capture MB | outlier samples | outlier clusters |\n|---|---|---|---|---|---|",
        plan.table_spp
    );
    for r in results {
        let s = &r.tables.stats;
        let _ = writeln!(
            md,
            "| {} | {} | {} ({:.0} %) | {:.1} | {:.3} % | {:.3} % |",
            r.name,
            s.n_clusters,
            s.n_single_sample_clusters,
            100.0 * s.n_single_sample_clusters as f64 / s.n_clusters.max(1) as f64,
            r.tables.capture_bytes as f64 / 1e6,
            100.0 * s.outlier_sample_share,
            100.0 * s.n_outlier_clusters as f64 / s.n_clusters.max(1) as f64
        );
    }
    let _ = writeln!(
        md,
        "\nThe failure cases (1–4 spp, caustics, fireflies, hard shadows, glossy, black textures, indirect light): [stability.md](stability.md), from `piaf eval --stability`.\n\n## Where piaf loses\n"
    );
    let mut losses = 0;
    for r in results {
        for &spp in &plan.spp {
            let at: Vec<&Measurement> = r.rows.iter().filter(|m| m.spp == spp).collect();
            let piaf = at
                .iter()
                .find(|m| m.method == Method::Piaf)
                .expect("measured");
            for other in at
                .iter()
                .filter(|m| m.method != Method::Piaf && m.method != Method::PoissonAlone)
            {
                if other.rel_mse < piaf.rel_mse {
                    losses += 1;
                    let _ = writeln!(
                        md,
                        "- {} at {spp} spp: {} has relMSE {:.5}, piaf {:.5}.",
                        r.name,
                        other.method.label(),
                        other.rel_mse,
                        piaf.rel_mse
                    );
                }
            }
        }
        let t = &r.tables;
        if t.equal_time_error < t.piaf_error {
            losses += 1;
            let _ = writeln!(
                md,
                "- {} at equal time: path tracing at {} spp has relMSE {:.5}, piaf at {} spp {:.5}.",
                r.name, t.equal_time_spp, t.equal_time_error, t.spp, t.piaf_error
            );
        }
    }
    if losses == 0 {
        let _ = writeln!(
            md,
            "Nowhere in this run, by relMSE at equal samples or at equal time."
        );
    }
    md
}
