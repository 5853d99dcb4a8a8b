//! Wavefront OBJ and MTL text writers, limited to the statements the piaf tracer reads.
//!
//! OBJ: `mtllib`, `o`, `usemtl`, `v`, `vt`, `vn` and triangular `f` with 1-based indices
//! that count across the whole file (OBJ indices are global, not per object). MTL: only
//! the statements of the tracer's material mapping, so it never warns about ignored ones.
//! Numbers are printed with at most six decimals and trailing zeros trimmed, which keeps
//! the files small and, being exactly specified by Rust's formatter, byte-deterministic.

use std::fmt::Write;

use crate::math::V3;
use crate::mesh::Mesh;

/// Formats `x` with six decimals, trailing zeros and a trailing dot removed, and the
/// sign of zero dropped (`-0.000000` would be a spurious difference).
pub fn fmt_num(x: f64) -> String {
    assert!(x.is_finite(), "non-finite number {x} in a scene file");
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

/// An RGB triple as three numbers.
fn fmt_rgb(c: [f64; 3]) -> String {
    c.map(fmt_num).join(" ")
}

/// The material models of the tracer's MTL mapping.
#[derive(Clone, Debug, PartialEq)]
pub enum Material {
    /// Lambertian, `Kd`, optionally textured with `map_Kd` (a PNG next to the MTL).
    Diffuse { kd: [f64; 3], map: Option<String> },
    /// A one-sided area light of radiance `Ke`, also reflecting with `Kd`.
    Emitter { ke: [f64; 3], kd: [f64; 3] },
    /// A GGX rough conductor (`Pm 1`), reflectance `Ks`, roughness `Pr` (α = Pr²).
    Conductor { ks: [f64; 3], pr: f64 },
    /// A perfect mirror (`illum 5`) tinted by `Ks`.
    Mirror { ks: [f64; 3] },
    /// A smooth dielectric (`illum 7`) of index `Ni`; its mesh must be closed.
    Dielectric { ni: f64 },
}

impl Material {
    /// The MTL statements after `newmtl`, one per line.
    fn statements(&self) -> Vec<String> {
        match self {
            Material::Diffuse { kd, map } => {
                let mut s = vec![format!("Kd {}", fmt_rgb(*kd))];
                if let Some(file) = map {
                    s.push(format!("map_Kd {file}"));
                }
                s
            }
            Material::Emitter { ke, kd } => {
                vec![
                    format!("Kd {}", fmt_rgb(*kd)),
                    format!("Ke {}", fmt_rgb(*ke)),
                ]
            }
            Material::Conductor { ks, pr } => vec![
                "Pm 1".to_owned(),
                format!("Pr {}", fmt_num(*pr)),
                format!("Ks {}", fmt_rgb(*ks)),
            ],
            Material::Mirror { ks } => vec!["illum 5".to_owned(), format!("Ks {}", fmt_rgb(*ks))],
            Material::Dielectric { ni } => {
                vec!["illum 7".to_owned(), format!("Ni {}", fmt_num(*ni))]
            }
        }
    }

    /// Whether the tracer treats this material as a light (its triangles then must not
    /// carry shading normals, and their winding decides where they emit).
    pub fn is_emitter(&self) -> bool {
        matches!(self, Material::Emitter { .. })
    }
}

/// Writes an MTL file with the materials in the given order.
pub fn write_mtl(header: &str, materials: &[(String, Material)]) -> String {
    let mut out = format!("# {header}\n");
    for (name, m) in materials {
        writeln!(out, "\nnewmtl {name}").unwrap();
        for s in m.statements() {
            writeln!(out, "{s}").unwrap();
        }
    }
    out
}

/// Accumulates one OBJ file object by object, keeping the running global index bases.
pub struct ObjWriter {
    text: String,
    positions: usize,
    uvs: usize,
    normals: usize,
}

impl ObjWriter {
    /// Starts a file with a comment line and its `mtllib`.
    pub fn new(header: &str, mtllib: &str) -> ObjWriter {
        ObjWriter {
            text: format!("# {header}\nmtllib {mtllib}\n"),
            positions: 0,
            uvs: 0,
            normals: 0,
        }
    }

    /// Appends `mesh` as object `name` with material `material`.
    pub fn object(&mut self, name: &str, material: &str, mesh: &Mesh) {
        let out = &mut self.text;
        writeln!(out, "\no {name}\nusemtl {material}").unwrap();
        let point = |out: &mut String, tag: &str, p: V3| {
            writeln!(
                out,
                "{tag} {} {} {}",
                fmt_num(p.x),
                fmt_num(p.y),
                fmt_num(p.z)
            )
            .unwrap();
        };
        for &p in &mesh.positions {
            point(out, "v", p);
        }
        for uv in &mesh.uvs {
            writeln!(out, "vt {} {}", fmt_num(uv[0]), fmt_num(uv[1])).unwrap();
        }
        for &n in &mesh.normals {
            point(out, "vn", n);
        }
        let (has_uv, has_n) = (!mesh.uvs.is_empty(), !mesh.normals.is_empty());
        for t in &mesh.triangles {
            out.push('f');
            for &i in t {
                let i = i as usize + 1;
                let (v, vt, vn) = (self.positions + i, self.uvs + i, self.normals + i);
                match (has_uv, has_n) {
                    (false, false) => write!(out, " {v}"),
                    (true, false) => write!(out, " {v}/{vt}"),
                    (false, true) => write!(out, " {v}//{vn}"),
                    (true, true) => write!(out, " {v}/{vt}/{vn}"),
                }
                .unwrap();
            }
            out.push('\n');
        }
        self.positions += mesh.positions.len();
        self.uvs += mesh.uvs.len();
        self.normals += mesh.normals.len();
    }

    /// The finished file.
    pub fn finish(self) -> String {
        self.text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::v3;
    use crate::mesh::quad_with_uvs;

    #[test]
    fn numbers_are_trimmed_and_unsigned_at_zero() {
        assert_eq!(fmt_num(278.0), "278");
        assert_eq!(fmt_num(0.725), "0.725");
        assert_eq!(fmt_num(-0.0000001), "0");
        assert_eq!(fmt_num(-1.5), "-1.5");
        assert_eq!(fmt_num(1.0 / 3.0), "0.333333");
        assert_eq!(fmt_num(548.7), "548.7");
    }

    #[test]
    fn indices_are_one_based_and_global_per_attribute() {
        let corners = [
            v3(0.0, 0.0, 0.0),
            v3(1.0, 0.0, 0.0),
            v3(1.0, 1.0, 0.0),
            v3(0.0, 1.0, 0.0),
        ];
        let plain = crate::mesh::quad(corners, v3(0.0, 0.0, 1.0));
        let uvs = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        let textured = quad_with_uvs(corners, Some(uvs), v3(0.0, 0.0, 1.0));
        let mut smooth = plain.clone();
        smooth.normals = vec![v3(0.0, 0.0, 1.0); 4];
        let mut w = ObjWriter::new("test", "t.mtl");
        w.object("a", "m1", &plain);
        w.object("b", "m2", &textured);
        w.object("c", "m1", &smooth);
        let text = w.finish();
        let faces: Vec<&str> = text.lines().filter(|l| l.starts_with("f ")).collect();
        assert_eq!(
            faces,
            [
                "f 1 2 3",
                "f 1 3 4",
                "f 5/1 6/2 7/3",
                "f 5/1 7/3 8/4",
                "f 9//1 10//2 11//3",
                "f 9//1 11//3 12//4",
            ]
        );
        assert!(text.starts_with("# test\nmtllib t.mtl\n\no a\nusemtl m1\nv 0 0 0\n"));
        assert!(text.contains("\nvt 1 1\n") && text.contains("\nvn 0 0 1\n"));
    }

    #[test]
    fn mtl_has_only_the_mapped_statements() {
        let mtl = write_mtl(
            "test",
            &[
                (
                    "light".into(),
                    Material::Emitter {
                        ke: [17.0, 12.0, 4.0],
                        kd: [0.0; 3],
                    },
                ),
                (
                    "cu".into(),
                    Material::Conductor {
                        ks: [0.955, 0.638, 0.538],
                        pr: 0.3,
                    },
                ),
                ("mirror".into(), Material::Mirror { ks: [0.9; 3] }),
                ("water".into(), Material::Dielectric { ni: 1.33 }),
                (
                    "floor".into(),
                    Material::Diffuse {
                        kd: [1.0; 3],
                        map: Some("b.png".into()),
                    },
                ),
            ],
        );
        assert_eq!(
            mtl,
            "# test\n\nnewmtl light\nKd 0 0 0\nKe 17 12 4\n\nnewmtl cu\nPm 1\nPr 0.3\n\
             Ks 0.955 0.638 0.538\n\nnewmtl mirror\nillum 5\nKs 0.9 0.9 0.9\n\n\
             newmtl water\nillum 7\nNi 1.33\n\nnewmtl floor\nKd 1 1 1\nmap_Kd b.png\n"
        );
    }
}
