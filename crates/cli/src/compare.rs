//! `piaf compare`: what differs between two archived captures of the same image size —
//! header fields, per-layer cluster counts and energy, and the per-pixel difference of
//! the path-traced radiance.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};
use piaf_format::{Capture, CaptureStatistics};
use serde::Serialize;
use serde_json::Value;

#[derive(Debug, Serialize)]
struct HeaderDifference {
    field: String,
    a: Value,
    b: Value,
}

#[derive(Debug, Serialize)]
struct LayerDifference {
    layer: usize,
    name: String,
    clusters_a: u64,
    clusters_b: u64,
    /// Mean layer radiance (luminance) of A and B: the layer's share of the image.
    energy_a: f64,
    energy_b: f64,
    /// (B − A) / A, or 0 when both are 0.
    energy_relative_difference: f64,
}

#[derive(Debug, Serialize)]
struct RadianceDifference {
    /// Mean over pixels of the per-pixel difference, mean over channels of |A − B|.
    mean_abs: f64,
    /// Largest per-pixel difference and where it is.
    max_abs: f64,
    max_at: [u32; 2],
}

#[derive(Debug, Serialize)]
struct Comparison {
    a: String,
    b: String,
    header: Vec<HeaderDifference>,
    layers: Vec<LayerDifference>,
    radiance: RadianceDifference,
}

pub fn run(a_path: &Path, b_path: &Path, as_json: bool) -> Result<()> {
    let a = Capture::open(a_path).context("opening the first capture")?;
    let b = Capture::open(b_path).context("opening the second capture")?;
    let comparison = compare(&a, &b)?;
    if as_json {
        let json = serde_json::to_string_pretty(&comparison)?;
        crate::output::print_stdout(&format!("{json}\n"))?;
    } else {
        crate::output::print_stdout(&to_text(&comparison))?;
    }
    Ok(())
}

fn compare(a: &Capture, b: &Capture) -> Result<Comparison> {
    let (ha, hb) = (a.header(), b.header());
    if (ha.width, ha.height) != (hb.width, hb.height) {
        bail!(
            "cannot compare captures of different resolutions: {} is {} × {}, {} is {} × {}",
            a.path().display(),
            ha.width,
            ha.height,
            b.path().display(),
            hb.width,
            hb.height
        );
    }
    let mut header = Vec::new();
    diff_values(
        "",
        &serde_json::to_value(ha)?,
        &serde_json::to_value(hb)?,
        &mut header,
    );

    let (sa, sb) = (CaptureStatistics::of(a), CaptureStatistics::of(b));
    let lum = |c: [f64; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let layers = sa
        .layers
        .iter()
        .zip(&sb.layers)
        .enumerate()
        .map(|(layer, (la, lb))| {
            let (ea, eb) = (lum(la.mean_radiance), lum(lb.mean_radiance));
            LayerDifference {
                layer,
                name: la.name.clone(),
                clusters_a: la.n_clusters,
                clusters_b: lb.n_clusters,
                energy_a: ea,
                energy_b: eb,
                energy_relative_difference: if ea == 0.0 && eb == 0.0 {
                    0.0
                } else {
                    (eb - ea) / ea.abs().max(f64::MIN_POSITIVE)
                },
            }
        })
        .collect();

    let mut radiance = RadianceDifference {
        mean_abs: 0.0,
        max_abs: 0.0,
        max_at: [0, 0],
    };
    let n_pixels = a.radiance().len();
    for (i, (pa, pb)) in a.radiance().iter().zip(b.radiance()).enumerate() {
        let d = (0..3).map(|c| (pa[c] - pb[c]).abs() as f64).sum::<f64>() / 3.0;
        radiance.mean_abs += d / n_pixels as f64;
        if d > radiance.max_abs {
            radiance.max_abs = d;
            radiance.max_at = [i as u32 % ha.width, i as u32 / ha.width];
        }
    }
    Ok(Comparison {
        a: a.path().display().to_string(),
        b: b.path().display().to_string(),
        header,
        layers,
        radiance,
    })
}

/// Lists the leaves where `a` and `b` differ, with dotted paths (`camera.eye`).
fn diff_values(path: &str, a: &Value, b: &Value, out: &mut Vec<HeaderDifference>) {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(ma), Value::Object(mb)) => {
            let mut keys: Vec<&String> = ma.keys().chain(mb.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let null = Value::Null;
                diff_values(
                    &join(k),
                    ma.get(k).unwrap_or(&null),
                    mb.get(k).unwrap_or(&null),
                    out,
                );
            }
        }
        _ if a != b => out.push(HeaderDifference {
            field: path.to_string(),
            a: a.clone(),
            b: b.clone(),
        }),
        _ => {}
    }
}

fn to_text(c: &Comparison) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "A  {}\nB  {}\n", c.a, c.b);
    if c.header.is_empty() {
        let _ = writeln!(o, "header       identical");
    } else {
        let _ = writeln!(o, "header       {} fields differ", c.header.len());
        for d in &c.header {
            let _ = writeln!(o, "  {:<28} A: {}\n  {:<28} B: {}", d.field, d.a, "", d.b);
        }
    }
    let _ = writeln!(
        o,
        "\nlayers       clusters A  clusters B   energy A    energy B   (B−A)/A"
    );
    for l in &c.layers {
        let _ = writeln!(
            o,
            "  {} {:<24} {:>10} {:>10} {:>10.5} {:>10.5} {:>+9.3}%",
            l.layer,
            l.name,
            l.clusters_a,
            l.clusters_b,
            l.energy_a,
            l.energy_b,
            100.0 * l.energy_relative_difference
        );
    }
    let _ = writeln!(
        o,
        "\npath-traced radiance, per-pixel |A − B| (mean over channels): mean {:.6}, max {:.6} at pixel ({}, {})",
        c.radiance.mean_abs, c.radiance.max_abs, c.radiance.max_at[0], c.radiance.max_at[1]
    );
    o
}
