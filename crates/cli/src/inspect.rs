//! `piaf inspect`: prints what the library finds in a capture — header, section table and
//! statistics, optionally after a full `--verify` — as text or JSON.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use piaf::Inspection;

use crate::print::print_stdout;

pub fn run(path: &Path, verify: bool, as_json: bool, read: piaf::ReadMode) -> Result<()> {
    let inspection = piaf::inspect(path, verify, read)?;
    if as_json {
        let json = serde_json::to_string_pretty(&inspection)?;
        print_stdout(&format!("{json}\n"))
    } else {
        print_stdout(&to_text(&inspection))
    }
}

/// The tracer records its choices by their Rust names; show them as the command line
/// spells them (`--estimator nee-mis`, `--light-sampling one`, `--gradient absolute`).
fn as_flag_value(value: &str) -> &str {
    match value {
        "NeeMis" => "nee-mis",
        "BsdfOnly" => "bsdf",
        "OneByPower" => "one",
        "EveryLight" => "every",
        "Absolute" => "absolute",
        "Signed" => "signed",
        other => other,
    }
}

const MB: f64 = 1024.0 * 1024.0;

fn percent(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

fn to_text(i: &Inspection) -> String {
    let (h, p, s, verified) = (&i.header, &i.format, &i.statistics, i.verified);
    let mut o = String::new();
    let v3 = |v: [f32; 3]| format!("({}, {}, {})", v[0], v[1], v[2]);
    if let Some(a) = &i.archive {
        let mut what = vec![a.precision.clone()];
        if a.sums_left_out {
            what.push("SUMS left out".into());
        }
        if a.values_rounded > 0 {
            what.push(format!(
                "{} cluster values rounded, largest relative error {:.2e}",
                a.values_rounded, a.max_relative_error
            ));
        }
        let _ = writeln!(
            o,
            "archive      {}.{}, {} bytes of a {}-byte capture ({:.1} %; {})",
            a.major,
            a.minor,
            a.archive_len,
            a.capture_len,
            percent(a.archive_len, a.capture_len),
            what.join(", ")
        );
    }
    let _ = writeln!(o, "capture      {}", i.path);
    let _ = writeln!(
        o,
        "format       {}.{}, {} bytes",
        p.major, p.minor, p.file_len
    );
    let _ = writeln!(
        o,
        "image        {} × {} pixels, {} layers, {} spp",
        h.width,
        h.height,
        h.n_layers(),
        h.samples_per_pixel
    );
    let _ = writeln!(
        o,
        "clustering   max {} per pixel layer, batch {}, µ {}, φ {}",
        h.max_clusters, h.batch_size, h.mu, h.phi
    );
    let _ = writeln!(
        o,
        "tracing      seed {}, max depth {}, Russian roulette after {} bounces",
        h.seed, h.max_depth, h.russian_roulette_depth
    );
    let hash = if h.scene.content_hash.is_empty() {
        "unknown"
    } else {
        &h.scene.content_hash
    };
    let _ = writeln!(o, "scene        {:?} (content hash {hash})", h.scene.name);
    let _ = writeln!(
        o,
        "camera       eye {} target {} up {} fov_y {}°",
        v3(h.camera.eye),
        v3(h.camera.target),
        v3(h.camera.up),
        h.camera.fov_y_deg
    );
    let _ = writeln!(o, "written by   piaf {}", h.piaf_version);
    for t in &h.timings {
        let _ = writeln!(o, "timing       {}: {:.3} s", t.stage, t.seconds);
    }
    for (k, v) in &h.metadata {
        let _ = writeln!(o, "metadata     {k} = {}", as_flag_value(v));
    }
    let _ = writeln!(o, "\nlayers");
    for (i, l) in h.layers.iter().enumerate() {
        let last = l.last_vertex.map_or("∞".to_string(), |v| v.to_string());
        let _ = writeln!(o, "  {i}  {:<26} v = {}..={last}", l.name, l.first_vertex);
    }
    let _ = writeln!(
        o,
        "\nsections\n  {:<9} {:>4} {:>5} {:>12} {:>12} {:>14}  crc32",
        "tag", "type", "size", "count", "offset", "bytes"
    );
    for e in &i.sections {
        let unknown = match (e.known, e.tag.as_str()) {
            (true, _) => "",
            (false, "SUMS") => "  (the tracer's exact sums: --resume and merge need them)",
            (false, _) => "  (unknown, skipped)",
        };
        let _ = writeln!(
            o,
            "  {:<9} {:>4} {:>5} {:>12} {:>12} {:>14}  {:08x}{unknown}",
            e.tag, e.element_type, e.element_size, e.element_count, e.offset, e.length, e.crc32
        );
    }
    let _ = writeln!(o, "\nstatistics (the paper's Table 2)");
    let _ = writeln!(
        o,
        "  clusters            {} ({} single-sample, {:.1} %)",
        s.n_clusters,
        s.n_single_sample_clusters,
        percent(s.n_single_sample_clusters, s.n_clusters)
    );
    let _ = writeln!(
        o,
        "  memory              clusters {:.3} MB ({} bytes), index {:.3} MB, G-buffers {:.3} MB",
        s.cluster_bytes as f64 / MB,
        s.cluster_bytes,
        s.index_bytes as f64 / MB,
        s.gbuffer_bytes as f64 / MB
    );
    let _ = writeln!(
        o,
        "  outliers            {} of {} samples, counted once per layer ({:.3} %), {} clusters",
        s.n_outlier_samples,
        s.n_samples,
        100.0 * s.outlier_sample_share,
        s.n_outlier_clusters
    );
    let _ = writeln!(
        o,
        "  per layer           clusters  single  samples  outliers  mean radiance (R, G, B)"
    );
    for l in &s.layers {
        let _ = writeln!(
            o,
            "    {:<24} {:>8} {:>7} {:>8} {:>8.3}%  ({:.4}, {:.4}, {:.4})",
            l.name,
            l.n_clusters,
            l.n_single_sample_clusters,
            l.n_samples,
            percent(l.n_outlier_samples, l.n_samples),
            l.mean_radiance[0],
            l.mean_radiance[1],
            l.mean_radiance[2]
        );
    }
    let _ = writeln!(o, "  clusters per pixel layer (count: pixel layers)");
    let total: u64 = s.clusters_per_pixel_layer.iter().sum();
    let widest = s
        .clusters_per_pixel_layer
        .iter()
        .copied()
        .max()
        .unwrap_or(0)
        .max(1);
    for (k, &n) in s.clusters_per_pixel_layer.iter().enumerate() {
        let bar = "█".repeat((40 * n).div_ceil(widest) as usize);
        let _ = writeln!(o, "    {k:>3}: {n:>10} {:>5.1} % {bar}", percent(n, total));
    }
    let scales: Vec<String> = i.bin_scales.iter().map(f32::to_string).collect();
    let _ = writeln!(
        o,
        "  bin scales          {} (log2 of each layer's bottom bin; for `piaf filter --rows ... --bin-scales`)",
        scales.join(",")
    );
    let _ = writeln!(
        o,
        "\nverify       {}",
        if verified {
            "ok: every checksum and invariant holds"
        } else {
            "not run (add --verify to check every checksum and invariant)"
        }
    );
    o
}
