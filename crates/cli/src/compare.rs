//! `piaf compare`: what differs between two archived captures of the same image size —
//! header fields, per-layer cluster counts and energy, and the per-pixel difference of
//! the path-traced radiance.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use piaf::Comparison;

use crate::print::print_stdout;

pub fn run(a_path: &Path, b_path: &Path, as_json: bool, read: piaf::ReadMode) -> Result<()> {
    let comparison = piaf::compare(a_path, b_path, read)?;
    if as_json {
        let json = serde_json::to_string_pretty(&comparison)?;
        print_stdout(&format!("{json}\n"))
    } else {
        print_stdout(&to_text(&comparison))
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
