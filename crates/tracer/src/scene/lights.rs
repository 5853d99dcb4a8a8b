//! The light distribution of a scene: its emitter triangles chosen by power (luminance
//! of Ke × area), over the whole scene and within each emissive material, with the area
//! pdf each strategy gives every triangle.

use std::collections::BTreeMap;

use super::material::Material;
use super::runtime::{LightStrategy, Lights, TriangleData};

/// The strategies of next event estimation over `triangles` (in BVH order).
pub(super) fn build_lights(triangles: &[TriangleData], materials: &[Material]) -> Lights {
    let power = |t: &TriangleData| {
        let e = materials[t.material as usize].emission;
        piaf_format::luminance(e.to_array()).max(1e-3 * e.max_element()) as f64 * t.area as f64
    };
    // Builds a strategy over `ids` by power; writes each triangle's area pdf to `pdf_area`.
    let strategy = |ids: Vec<u32>, pdf_area: &mut [f32]| {
        let total: f64 = ids.iter().map(|&i| power(&triangles[i as usize])).sum();
        let mut acc = 0.0f64;
        let mut cdf = Vec::with_capacity(ids.len());
        for &i in &ids {
            let p = power(&triangles[i as usize]);
            acc += p;
            cdf.push((acc / total) as f32);
            pdf_area[i as usize] = (p / total) as f32 / triangles[i as usize].area;
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        LightStrategy {
            triangles: ids,
            cdf,
        }
    };
    let emitters: Vec<u32> = (0..triangles.len() as u32)
        .filter(|&i| power(&triangles[i as usize]) > 0.0)
        .collect();
    let mut pdf_area = vec![0.0; triangles.len()];
    let by_power = strategy(emitters.clone(), &mut pdf_area);
    let mut by_material: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    for &i in &emitters {
        by_material
            .entry(triangles[i as usize].material)
            .or_default()
            .push(i);
    }
    let mut pdf_area_in_group = vec![0.0; triangles.len()];
    let groups = by_material
        .into_values()
        .map(|ids| strategy(ids, &mut pdf_area_in_group))
        .collect();
    Lights {
        by_power,
        pdf_area,
        groups,
        pdf_area_in_group,
    }
}

/// Emitters test this many of their triangles for something in front of them (a light
/// of a million triangles is not scanned whole).
const LIGHT_TRIANGLES_TESTED: usize = 64;

/// A warning for each emissive material none of whose (tested) triangles has any other
/// triangle in front of it: its winding points its one-sided emission away from every
/// surface (as exports often do), so it lights nothing and the image is black where it
/// should light.
pub(super) fn lights_facing_away(
    triangles: &[TriangleData],
    materials: &[Material],
) -> Vec<String> {
    let mut by_material: BTreeMap<u32, Vec<&TriangleData>> = BTreeMap::new();
    for t in triangles {
        if materials[t.material as usize].is_emissive() {
            by_material.entry(t.material).or_default().push(t);
        }
    }
    let lights_something = |light: &TriangleData| {
        // Far enough off the light's plane not to count its own neighbours, which share it.
        let eps = 1e-4 * light.area.sqrt().max(1e-6);
        triangles.iter().any(|t| {
            t.material != light.material
                && t.p.iter().any(|&v| (v - light.p[0]).dot(light.ng) > eps)
        })
    };
    by_material
        .into_iter()
        .filter(|(_, lights)| {
            let step = lights.len().div_ceil(LIGHT_TRIANGLES_TESTED).max(1);
            !lights.iter().step_by(step).any(|l| lights_something(l))
        })
        .map(|(material, _)| {
            format!(
                "light {:?} faces away from every surface (its faces' winding points its one-sided emission at nothing): reverse the vertex order of its faces (in Blender: flip normals) or it lights nothing",
                materials[material as usize].name
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::material::MaterialKind;
    use glam::Vec3;

    fn triangle(p: [Vec3; 3], material: u32) -> TriangleData {
        let ng = (p[1] - p[0]).cross(p[2] - p[0]);
        TriangleData {
            p,
            ng: ng.normalize(),
            area: 0.5 * ng.length(),
            normals: None,
            uvs: None,
            material,
        }
    }

    #[test]
    fn a_light_whose_winding_faces_away_from_the_floor_is_named() {
        let materials = vec![
            Material {
                name: "floor".into(),
                kind: MaterialKind::Diffuse {
                    kd: Vec3::splat(0.5),
                    texture: None,
                },
                emission: Vec3::ZERO,
            },
            Material {
                name: "lamp".into(),
                kind: MaterialKind::Diffuse {
                    kd: Vec3::ZERO,
                    texture: None,
                },
                emission: Vec3::splat(5.0),
            },
        ];
        let floor = triangle([Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::X], 0);
        // Counter-clockwise seen from below: faces down, toward the floor.
        let down = [
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(0.0, 2.0, 1.0),
        ];
        let facing_floor = triangle(down, 1);
        assert!(facing_floor.ng.y < 0.0);
        assert!(lights_facing_away(&[floor.clone(), facing_floor], &materials).is_empty());
        let facing_sky = triangle([down[0], down[2], down[1]], 1);
        let warnings = lights_facing_away(&[floor, facing_sky], &materials);
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("\"lamp\"") && warnings[0].contains("reverse"));
    }
}
