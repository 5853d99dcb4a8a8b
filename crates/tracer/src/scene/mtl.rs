//! MTL files: their text made safe for tobj, warnings for statements piaf ignores, the
//! line of a statement, and the mapping of an MTL material to a piaf [`Material`]
//! (`docs/conventions.md`), every value checked against its range.

use std::path::{Path, PathBuf};

use glam::Vec3;

use super::input::{SceneError, scene_error};
use super::material::{Material, MaterialKind};
use crate::limits::{MAX_EMISSION, MAX_ETA};

/// The MTL text as tobj 4.0.5 can parse it without panicking: its colour statements
/// (`Ka`, `Kd`, `Ks`, `Ke`) unwrap three numbers, so one with fewer panicked (found by
/// the scene fuzzer). The MTL format lets a colour be one number, a grey (g and b equal
/// to r): that form is written out as three; two numbers, or none, is an error with the
/// (1-based) line. Line numbers are kept.
pub(super) fn mtl_for_tobj(text: &str) -> Result<String, (usize, String)> {
    let mut out = String::with_capacity(text.len() + 16);
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) => {
                let numbers: Vec<&str> = words.take(3).collect();
                match numbers[..] {
                    [_, _, _] => out.push_str(line),
                    [grey] => out.push_str(&format!("{key} {grey} {grey} {grey}")),
                    _ => {
                        return Err((
                            n + 1,
                            format!(
                                "`{}` must give three numbers (r g b) or one (a grey)",
                                line.trim()
                            ),
                        ));
                    }
                }
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    Ok(out)
}

const USED_STATEMENTS: [&str; 9] = [
    "newmtl", "Kd", "Ks", "Ke", "Ni", "Pm", "Pr", "illum", "map_Kd",
];

/// One warning per MTL statement that piaf does not use.
pub(super) fn warn_unused_statements(mtl: &Path, text: &str, warnings: &mut Vec<String>) {
    let mut seen: Vec<&str> = Vec::new();
    for line in text.lines() {
        let Some(word) = line.split_whitespace().next() else {
            continue;
        };
        if word.starts_with('#') || USED_STATEMENTS.contains(&word) || seen.contains(&word) {
            continue;
        }
        seen.push(word);
        warnings.push(format!(
            "{}: MTL statement `{word}` is not used by piaf; ignored",
            mtl.display()
        ));
    }
}

/// The line (1-based) of `keyword`'s statement for `material`, and the MTL file that
/// defines it: the last such statement in the material's block (the one tobj keeps), or
/// the `newmtl` line if the statement is not found.
fn mtl_line<'a>(
    mtls: &'a [(PathBuf, String)],
    material: &str,
    keyword: &str,
) -> Option<(&'a Path, usize)> {
    for (path, text) in mtls {
        let mut found = None;
        let mut inside = false;
        for (n, line) in text.lines().enumerate() {
            let mut words = line.split_whitespace();
            match words.next() {
                Some("newmtl") => {
                    let name = line.trim_start()["newmtl".len()..].trim();
                    inside = name == material;
                    if inside && found.is_none() {
                        found = Some(n + 1);
                    }
                }
                Some(word) if inside && word == keyword => found = Some(n + 1),
                _ => {}
            }
        }
        if let Some(n) = found {
            return Some((path, n));
        }
    }
    None
}

/// The piaf material of MTL material `m` (its texture already loaded as `texture`),
/// defined in `mtl`; a refused value names its line among `mtl_texts`.
pub(super) fn map_material(
    m: &tobj::Material,
    texture: Option<usize>,
    mtl: &Path,
    mtl_texts: &[(PathBuf, String)],
    warnings: &mut Vec<String>,
) -> Result<Material, SceneError> {
    // A refused value: the MTL file and line of its statement, and the material.
    let refuse = |keyword: &str, problem: String| match mtl_line(mtl_texts, &m.name, keyword) {
        Some((path, line)) => scene_error(
            path,
            format!("line {line}: material {:?}: {problem}", m.name),
        ),
        None => scene_error(mtl, format!("material {:?}: {problem}", m.name)),
    };
    let v3 = |c: Option<[f32; 3]>| c.map_or(Vec3::ZERO, Vec3::from_array);
    let param = |key: &str| -> Result<Option<f32>, SceneError> {
        match m.unknown_param.get(key) {
            None => Ok(None),
            Some(text) => text
                .trim()
                .parse::<f32>()
                .map(Some)
                .map_err(|_| refuse(key, format!("`{key} {text}` is not a number"))),
        }
    };
    // Every number piaf uses, against its range; NaN fails every range test (`!(..)`),
    // which clamping would have kept.
    let in_range = |key: &str, v: f32, lo: f32, hi: f32, what: &str| {
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(refuse(key, format!("{key} {v} must be {what}")))
        }
    };
    let emission = v3(m.emissive);
    let (kd, ks) = (v3(m.diffuse), v3(m.specular));
    for (key, c, hi, what) in [
        ("Kd", kd, 1.0, "reflectances in 0..=1"),
        ("Ks", ks, 1.0, "reflectances in 0..=1"),
        (
            "Ke",
            emission,
            MAX_EMISSION,
            "finite and in 0..=1e9 (larger radiance overflows the f32 cluster sums)",
        ),
    ] {
        if !(c.is_finite() && c.min_element() >= 0.0 && c.max_element() <= hi) {
            return Err(refuse(key, format!("{key} {c} must be {what}")));
        }
    }
    let metallic = match param("Pm")? {
        Some(v) => in_range("Pm", v, 0.0, 1.0, "in 0..=1")?,
        None => 0.0,
    };
    let roughness = match param("Pr")? {
        Some(v) => Some(in_range("Pr", v, 0.0, 1.0, "in 0..=1")?),
        None => None,
    };
    let kind = if emission.max_element() > 0.0 {
        MaterialKind::Diffuse { kd, texture }
    } else if m.illumination_model == Some(7) {
        let eta = m.optical_density.unwrap_or_else(|| {
            warnings.push(format!(
                "{}: material {:?} (illum 7) has no Ni; using 1.5",
                mtl.display(),
                m.name
            ));
            1.5
        });
        if !(eta.is_finite() && eta > 0.0 && eta <= MAX_ETA) {
            return Err(refuse(
                "Ni",
                format!("Ni {eta} must be positive and at most {MAX_ETA}"),
            ));
        }
        MaterialKind::Dielectric { eta }
    } else if m.illumination_model == Some(5) {
        MaterialKind::Mirror { ks }
    } else if metallic >= 0.5 {
        let r = roughness.unwrap_or_else(|| {
            warnings.push(format!(
                "{}: material {:?} (Pm 1) has no Pr; using 0.5",
                mtl.display(),
                m.name
            ));
            0.5
        });
        // α = r²; a floor keeps GGX finite (below it the surface is a mirror in all but name).
        MaterialKind::Conductor {
            ks,
            alpha: (r * r).clamp(1e-3, 1.0),
        }
    } else {
        MaterialKind::Diffuse { kd, texture }
    };
    Ok(Material {
        name: m.name.clone(),
        kind,
        emission,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// tobj panicked on a colour of fewer than three numbers (the scene fuzzer's
    /// `scene-mtl-colour-of-two-numbers`).
    #[test]
    fn mtl_colours_of_one_number_are_greys_and_of_two_an_error() {
        let text = "newmtl a\nKd 0.5\n  Ks 1 2 3 # c\nKe 0.1 0.2\n";
        assert_eq!(mtl_for_tobj(text).unwrap_err().0, 4);
        let text = "newmtl a\nKd 0.5\nKs 1 2 3\n";
        assert_eq!(
            mtl_for_tobj(text).unwrap(),
            "newmtl a\nKd 0.5 0.5 0.5\nKs 1 2 3\n"
        );
    }
}
