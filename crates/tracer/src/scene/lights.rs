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
