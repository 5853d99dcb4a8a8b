//! A scene written as glTF 2.0 (`NAME.gltf` and its buffer `NAME.bin`), from the same
//! [`Scene`] its OBJ is written from: one node and one mesh per object in OBJ order, one
//! glTF material per MTL material, and the camera as a camera node. Never committed
//! under `scenes/`: the tests write it into a temporary folder to check that the tracer's
//! glTF path renders what its OBJ path renders.
//!
//! Every number is the f32 the tracer reads from the OBJ, MTL or `scene.toml` text (the
//! OBJ and MTL parse to f32 directly, TOML through f64), and is written so that it parses
//! back to exactly that f32; so the two files load to the same triangles, in the same
//! order, with the same materials and camera, and render to the same image bit for bit.

use std::fmt::Write as _;

use crate::math::V3;
use crate::obj::{Material, fmt_num};
use crate::scenes::Scene;

/// The f32 tobj reads for an OBJ/MTL number.
fn obj_f32(x: f64) -> f32 {
    fmt_num(x).parse::<f32>().expect("fmt_num prints a number")
}

/// The f32 the tracer reads for a `scene.toml` number (TOML parses to f64).
fn toml_f32(x: f64) -> f32 {
    fmt_num(x).parse::<f64>().expect("fmt_num prints a number") as f32
}

/// A JSON number that parses (to f64, then f32) back to exactly `x`: the f64 of an f32
/// is exact, and Rust prints the shortest text that reads back to it.
fn num(x: f32) -> String {
    // Without the sign of zero, as `fmt_num` (`-0` would be a spurious difference).
    let x = if x == 0.0 { 0.0 } else { x };
    format!("{}", x as f64)
}

fn nums(xs: &[f32]) -> String {
    xs.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ")
}

/// Emitted radiance `ke` as glTF's emissiveFactor (in 0..=1) × emissiveStrength, chosen
/// so that the tracer's f32 product gives back `ke` exactly.
fn emission(ke: [f32; 3]) -> ([f32; 3], f32) {
    let strength = ke.iter().copied().fold(0.0f32, f32::max);
    if strength <= 1.0 {
        return (ke, 1.0);
    }
    let factor = ke.map(|k| {
        let f = k / strength;
        // One ulp either way, whichever multiplies back to k.
        [
            f,
            f32::from_bits(f.to_bits() + 1),
            f32::from_bits(f.to_bits().saturating_sub(1)),
        ]
        .into_iter()
        .find(|&g| g * strength == k && g <= 1.0)
        .unwrap_or(f)
    });
    (factor, strength)
}

/// The glTF yfov (radians) from which the tracer's `(yfov as f64).to_degrees() as f32`
/// gives back `fov_deg`.
fn yfov(fov_deg: f32) -> f32 {
    let y = (fov_deg as f64).to_radians() as f32;
    (0..8)
        .flat_map(|k| [y.to_bits() + k, y.to_bits() - k])
        .map(f32::from_bits)
        .find(|&y| (y as f64).to_degrees() as f32 == fov_deg)
        .unwrap_or(y)
}

/// The unit quaternion (x, y, z, w) of the rotation whose columns are `cols`.
fn quaternion(cols: [V3; 3]) -> [f64; 4] {
    let m = |r: usize, c: usize| {
        let v = cols[c];
        [v.x, v.y, v.z][r]
    };
    let trace = m(0, 0) + m(1, 1) + m(2, 2);
    if trace > 0.0 {
        let s = 0.5 / (trace + 1.0).sqrt();
        [
            (m(2, 1) - m(1, 2)) * s,
            (m(0, 2) - m(2, 0)) * s,
            (m(1, 0) - m(0, 1)) * s,
            0.25 / s,
        ]
    } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
        let s = 2.0 * (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt();
        [
            0.25 * s,
            (m(0, 1) + m(1, 0)) / s,
            (m(0, 2) + m(2, 0)) / s,
            (m(2, 1) - m(1, 2)) / s,
        ]
    } else if m(1, 1) > m(2, 2) {
        let s = 2.0 * (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt();
        [
            (m(0, 1) + m(1, 0)) / s,
            0.25 * s,
            (m(1, 2) + m(2, 1)) / s,
            (m(0, 2) - m(2, 0)) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt();
        [
            (m(0, 2) + m(2, 0)) / s,
            (m(1, 2) + m(2, 1)) / s,
            0.25 * s,
            (m(1, 0) - m(0, 1)) / s,
        ]
    }
}

/// The glTF material of an MTL material (the tracer's glTF mapping read backwards).
fn material_json(name: &str, m: &Material, textures: &[(String, Vec<u8>)]) -> String {
    let rgb = |c: [f64; 3]| c.map(obj_f32);
    let pbr = |base: [f32; 3], metallic: f32, roughness: f32, texture: Option<usize>| {
        let texture = texture.map_or(String::new(), |i| {
            format!(r#", "baseColorTexture": {{"index": {i}}}"#)
        });
        format!(
            r#""pbrMetallicRoughness": {{"baseColorFactor": [{}, 1], "metallicFactor": {}, "roughnessFactor": {}{texture}}}"#,
            nums(&base),
            num(metallic),
            num(roughness)
        )
    };
    let body = match m {
        Material::Diffuse { kd, map: None } => pbr(rgb(*kd), 0.0, 1.0, None),
        // The texture replaces Kd as `map_Kd` does: a white factor.
        Material::Diffuse {
            map: Some(file), ..
        } => {
            let i = textures
                .iter()
                .position(|(f, _)| f == file)
                .expect("known texture");
            pbr([1.0; 3], 0.0, 1.0, Some(i))
        }
        Material::Emitter { ke, kd } => {
            let (factor, strength) = emission(rgb(*ke));
            format!(
                r#"{}, "emissiveFactor": [{}], "extensions": {{"KHR_materials_emissive_strength": {{"emissiveStrength": {}}}}}"#,
                pbr(rgb(*kd), 0.0, 1.0, None),
                nums(&factor),
                num(strength)
            )
        }
        Material::Conductor { ks, pr } => pbr(rgb(*ks), 1.0, obj_f32(*pr), None),
        Material::Mirror { ks } => pbr(rgb(*ks), 1.0, 0.0, None),
        Material::Dielectric { ni } => format!(
            r#"{}, "extensions": {{"KHR_materials_transmission": {{"transmissionFactor": 1}}, "KHR_materials_ior": {{"ior": {}}}}}"#,
            pbr([1.0; 3], 0.0, 0.0, None),
            num(obj_f32(*ni))
        ),
    };
    format!(r#"{{"name": "{name}", {body}}}"#)
}

/// `NAME.gltf`, `NAME.bin` and the scene's textures, as (file name, bytes).
pub(crate) fn gltf_files(scene: &Scene) -> Vec<(String, Vec<u8>)> {
    let bin_name = format!("{}.bin", scene.name);
    let mut bin: Vec<u8> = Vec::new();
    let (mut views, mut accessors, mut meshes, mut nodes) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    // Appends f32 or u32 elements as one buffer view and accessor; returns its index.
    let mut add =
        |bin: &mut Vec<u8>, words: Vec<[u8; 4]>, n: usize, kind: &str, ty: u32, extra: String| {
            let offset = bin.len();
            words.iter().for_each(|w| bin.extend_from_slice(w));
            views.push(format!(
                r#"{{"buffer": 0, "byteOffset": {offset}, "byteLength": {}}}"#,
                bin.len() - offset
            ));
            accessors.push(format!(
            r#"{{"bufferView": {}, "componentType": {ty}, "count": {n}, "type": "{kind}"{extra}}}"#,
            views.len() - 1
        ));
            accessors.len() - 1
        };
    let material_index = |name: &str| {
        scene
            .materials
            .iter()
            .position(|(n, _)| n == name)
            .expect("known material")
    };
    for (i, o) in scene.objects.iter().enumerate() {
        let mesh = &o.mesh;
        let p: Vec<[f32; 3]> = mesh
            .positions
            .iter()
            .map(|v| [obj_f32(v.x), obj_f32(v.y), obj_f32(v.z)])
            .collect();
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for v in &p {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let floats = |vs: &[[f32; 3]]| vs.iter().flatten().map(|x| x.to_le_bytes()).collect();
        let mut attributes = format!(
            r#""POSITION": {}"#,
            add(
                &mut bin,
                floats(&p),
                p.len(),
                "VEC3",
                5126,
                format!(r#", "min": [{}], "max": [{}]"#, nums(&lo), nums(&hi))
            )
        );
        if !mesh.normals.is_empty() {
            let n: Vec<[f32; 3]> = mesh
                .normals
                .iter()
                .map(|v| [obj_f32(v.x), obj_f32(v.y), obj_f32(v.z)])
                .collect();
            let a = add(&mut bin, floats(&n), n.len(), "VEC3", 5126, String::new());
            write!(attributes, r#", "NORMAL": {a}"#).unwrap();
        }
        if !mesh.uvs.is_empty() {
            // glTF's v = 0 is the image's top row; the OBJ's is its bottom.
            let words: Vec<[u8; 4]> = mesh
                .uvs
                .iter()
                .flat_map(|uv| [obj_f32(uv[0]), 1.0 - obj_f32(uv[1])])
                .map(f32::to_le_bytes)
                .collect();
            let a = add(&mut bin, words, mesh.uvs.len(), "VEC2", 5126, String::new());
            write!(attributes, r#", "TEXCOORD_0": {a}"#).unwrap();
        }
        let indices: Vec<[u8; 4]> = mesh
            .triangles
            .iter()
            .flatten()
            .map(|i| i.to_le_bytes())
            .collect();
        let n_indices = indices.len();
        let ia = add(&mut bin, indices, n_indices, "SCALAR", 5125, String::new());
        meshes.push(format!(
            r#"{{"name": "{}", "primitives": [{{"attributes": {{{attributes}}}, "indices": {ia}, "material": {}}}]}}"#,
            o.name,
            material_index(&o.material)
        ));
        nodes.push(format!(r#"{{"name": "{}", "mesh": {i}}}"#, o.name));
    }
    // The camera: glTF's looks down its local −z with +y up, so its rotation's columns
    // are the tracer's (right, up, −forward), computed from the f32 the tracer reads.
    let c = &scene.camera;
    let v = |p: V3| V3 {
        x: toml_f32(p.x) as f64,
        y: toml_f32(p.y) as f64,
        z: toml_f32(p.z) as f64,
    };
    let (eye, target, up) = (v(c.eye), v(c.target), v(c.up));
    let f = (target - eye).normalized();
    let r = f.cross(up).normalized();
    let u = r.cross(f);
    let q = quaternion([r, u, f * -1.0]).map(|x| x as f32);
    let fov = toml_f32(c.fov_y_deg);
    nodes.push(format!(
        r#"{{"name": "camera", "camera": 0, "translation": [{}], "rotation": [{}]}}"#,
        nums(&[eye.x as f32, eye.y as f32, eye.z as f32]),
        nums(&q)
    ));
    let materials: Vec<String> = scene
        .materials
        .iter()
        .map(|(name, m)| material_json(name, m, &scene.textures))
        .collect();
    let textures: Vec<String> = (0..scene.textures.len())
        .map(|i| format!(r#"{{"source": {i}}}"#))
        .collect();
    let images: Vec<String> = scene
        .textures
        .iter()
        .map(|(f, _)| format!(r#"{{"uri": "{f}"}}"#))
        .collect();
    let scene_nodes: Vec<String> = (0..nodes.len()).map(|i| i.to_string()).collect();
    let mut json = String::new();
    writeln!(json, "{{").unwrap();
    writeln!(
        json,
        r#""asset": {{"version": "2.0", "generator": "piaf-scenegen (test scene {})"}},"#,
        scene.name
    )
    .unwrap();
    writeln!(
        json,
        r#""extensionsUsed": ["KHR_materials_emissive_strength", "KHR_materials_transmission", "KHR_materials_ior"],"#
    )
    .unwrap();
    writeln!(
        json,
        r#""scene": 0, "scenes": [{{"nodes": [{}]}}],"#,
        scene_nodes.join(", ")
    )
    .unwrap();
    writeln!(json, r#""nodes": [{}],"#, nodes.join(",\n  ")).unwrap();
    writeln!(
        json,
        r#""cameras": [{{"type": "perspective", "perspective": {{"yfov": {}, "aspectRatio": {}, "znear": 0.01}}}}],"#,
        num(yfov(fov)),
        num(c.width as f32 / c.height as f32)
    )
    .unwrap();
    writeln!(json, r#""meshes": [{}],"#, meshes.join(",\n  ")).unwrap();
    writeln!(json, r#""materials": [{}],"#, materials.join(",\n  ")).unwrap();
    if !textures.is_empty() {
        writeln!(
            json,
            r#""textures": [{}], "images": [{}],"#,
            textures.join(", "),
            images.join(", ")
        )
        .unwrap();
    }
    writeln!(json, r#""accessors": [{}],"#, accessors.join(",\n  ")).unwrap();
    writeln!(json, r#""bufferViews": [{}],"#, views.join(",\n  ")).unwrap();
    writeln!(
        json,
        r#""buffers": [{{"uri": "{bin_name}", "byteLength": {}}}]"#,
        bin.len()
    )
    .unwrap();
    writeln!(json, "}}").unwrap();
    let mut files = vec![
        (format!("{}.gltf", scene.name), json.into_bytes()),
        (bin_name, bin),
    ];
    files.extend(scene.textures.iter().cloned());
    files
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn emission_and_fov_round_trip_through_the_tracers_arithmetic() {
        for ke in [[17.0f32, 12.0, 4.0], [0.3, 0.2, 0.1], [4800.0, 1.7, 0.0]] {
            let (factor, strength) = emission(ke);
            assert!(
                factor.iter().all(|&f| (0.0..=1.0).contains(&f)),
                "{factor:?}"
            );
            assert_eq!(factor.map(|f| f * strength), ke);
        }
        for fov in [39.3077f32, 50.0, 1.0, 120.0] {
            assert_eq!((yfov(fov) as f64).to_degrees() as f32, fov);
        }
    }

    #[test]
    fn gltf_files_are_deterministic_and_not_bundled() {
        let files = crate::gltf_scene_files("cornell").unwrap();
        assert_eq!(Some(&files), crate::gltf_scene_files("cornell").as_ref());
        let names: Vec<&str> = files.iter().map(|(f, _)| f.as_str()).collect();
        assert_eq!(names, ["cornell.gltf", "cornell.bin"]);
        assert!(crate::gltf_scene_files("nope").is_none());
        // The camera looking along +z is turned half a turn about y.
        let json = String::from_utf8(files[0].1.clone()).unwrap();
        assert!(
            json.contains(r#""translation": [278, 273, -800], "rotation": [0, 1, 0, 0]"#),
            "{json}"
        );
    }
}
