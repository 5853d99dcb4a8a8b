//! The paper's baseline: a cross-bilateral filter on the path-traced radiance (minus
//! the emission buffer, added back after), with the shared spatial and geometry weights
//! and two range weights, on the texture (albedo) and on the colour. The per-pixel
//! albedo is public: `piaf` gives it to OIDN too.

use piaf_format::{Capture, luminance};
use rayon::prelude::*;

use crate::geometry::Geometry;
use crate::params::{FilterError, FilterParams};

/// Width of the texture range weight on |T_p − T_c|.
const TEXTURE_SIGMA: f32 = 0.1;
/// Width of the colour range weight on the relative colour difference.
const COLOUR_SIGMA: f32 = 0.5;

/// The albedo seen at each pixel: the texture buffer T of the first layer that has one
/// (a pixel that sees a mirror has none in the direct layer). The texture range weight
/// uses it, and OIDN gets it as its albedo image.
pub fn albedo(capture: &Capture) -> Vec<[f32; 3]> {
    let n = capture.header().n_pixels();
    (0..n)
        .map(|p| {
            (0..capture.header().n_layers())
                .map(|l| capture.texture_of_layer(l)[p])
                .find(|t| luminance(*t) > 0.0)
                .unwrap_or([0.0; 3])
        })
        .collect()
}

pub fn cross_bilateral(
    capture: &Capture,
    params: &FilterParams,
) -> Result<Vec<[f32; 3]>, FilterError> {
    params.check()?;
    let h = capture.header();
    let (w, ht) = (h.width as usize, h.height as usize);
    let geometry = Geometry::of(capture, params.geometry);
    let albedo = albedo(capture);
    let emission = capture.emission();
    let colour: Vec<[f32; 3]> = capture
        .radiance()
        .iter()
        .zip(emission)
        .map(|(r, e)| [r[0] - e[0], r[1] - e[1], r[2] - e[2]])
        .collect();
    let half = (params.window_px / 2) as i32;
    let mut image = vec![[0.0f32; 3]; w * ht];
    image.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            let p = y * w + x;
            let (cp, tp) = (colour[p], albedo[p]);
            let norm_p = cp.iter().map(|v| v * v).sum::<f32>();
            let (mut num, mut den) = ([0.0f64; 3], 0.0f64);
            for dy in -half..=half {
                for dx in -half..=half {
                    let (qx, qy) = (x as i32 + dx, y as i32 + dy);
                    if qx < 0 || qy < 0 || qx as usize >= w || qy as usize >= ht {
                        continue;
                    }
                    let q = qy as usize * w + qx as usize;
                    let (cq, tq) = (colour[q], albedo[q]);
                    let dt2: f32 = (0..3).map(|i| (tp[i] - tq[i]).powi(2)).sum();
                    let dc2: f32 = (0..3).map(|i| (cp[i] - cq[i]).powi(2)).sum();
                    let norm_q = cq.iter().map(|v| v * v).sum::<f32>();
                    let texture = (-dt2 / (2.0 * TEXTURE_SIGMA * TEXTURE_SIGMA)).exp();
                    let colour_w = (-dc2
                        / (2.0 * COLOUR_SIGMA * COLOUR_SIGMA * (norm_p + norm_q + 1e-4)))
                        .exp();
                    let weight = geometry.weight(p, q, dx, dy) * texture * colour_w;
                    if weight.is_nan() || weight <= 0.0 || !cq.iter().all(|v| v.is_finite()) {
                        continue;
                    }
                    for i in 0..3 {
                        num[i] += weight as f64 * cq[i] as f64;
                    }
                    den += weight as f64;
                }
            }
            let e = emission[p];
            *out = if den > 0.0 {
                [
                    (num[0] / den) as f32 + e[0],
                    (num[1] / den) as f32 + e[1],
                    (num[2] / den) as f32 + e[2],
                ]
            } else {
                capture.radiance()[p]
            };
        }
    });
    Ok(image)
}
