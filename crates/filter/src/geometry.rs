//! The weights both filters share (Eqn. 9's W_g and W_n): a spatial Gaussian and the
//! geometry weights from the first-hit normal and depth buffers.

use rayon::prelude::*;
use wide::f32x4;

/// Widths of the shared weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeometryParams {
    /// Standard deviation of the spatial Gaussian W_g, pixels.
    pub spatial_sigma_px: f32,
    /// Standard deviation of the normal weight on |n_p − n_c|.
    pub normal_sigma: f32,
    /// Standard deviation of the depth weight on |d_p − d_c| / d_p (relative).
    pub depth_sigma: f32,
}

impl GeometryParams {
    /// W_g falls to e^-2 at the window's edge; normals and depths tolerate small
    /// differences (curved surfaces, slanted planes) but not object boundaries.
    pub fn default_for_window(window_px: u32) -> Self {
        Self {
            spatial_sigma_px: (window_px as f32 / 4.0).max(0.5),
            normal_sigma: 0.3,
            depth_sigma: 0.05,
        }
    }

    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("spatial sigma", self.spatial_sigma_px),
            ("normal sigma", self.normal_sigma),
            ("depth sigma", self.depth_sigma),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} must be a positive number"));
            }
        }
        Ok(())
    }
}

/// Per-pixel geometry of the first hit, read from the capture.
pub(crate) struct Geometry<'a> {
    pub normal: &'a [[f32; 3]],
    pub depth: &'a [f32],
    pub params: GeometryParams,
}

impl<'a> Geometry<'a> {
    /// The first-hit buffers of `capture`, weighed with `params`.
    pub fn of(capture: &'a piaf_format::Capture, params: GeometryParams) -> Self {
        Self {
            normal: capture.normal(),
            depth: capture.depth(),
            params,
        }
    }

    /// W_g(c) · W_n(c) between pixel p and window pixel c at offset (dx, dy): one
    /// exponential of the summed exponents.
    pub fn weight(&self, p: usize, c: usize, dx: i32, dy: i32) -> f32 {
        (-self.exponent(p, c, dx, dy)).exp()
    }

    /// −ln W_g(c) · W_n(c): +∞ where the weight is 0.
    pub fn exponent(&self, p: usize, c: usize, dx: i32, dy: i32) -> f32 {
        let g = &self.params;
        let (dp, dc) = (self.depth[p], self.depth[c]);
        // Depth 0 means no sample hit anything: such pixels only match each other.
        if (dp == 0.0) != (dc == 0.0) {
            return f32::INFINITY;
        }
        let spatial = (dx * dx + dy * dy) as f32 / (2.0 * g.spatial_sigma_px * g.spatial_sigma_px);
        let depth = if dp == 0.0 {
            0.0
        } else {
            let rel = (dp - dc) / dp;
            rel * rel / (2.0 * g.depth_sigma * g.depth_sigma)
        };
        let (np, nc) = (self.normal[p], self.normal[c]);
        let dn2 = (np[0] - nc[0]).powi(2) + (np[1] - nc[1]).powi(2) + (np[2] - nc[2]).powi(2);
        let normal = dn2 / (2.0 * g.normal_sigma * g.normal_sigma);
        spatial + depth + normal
    }

    /// Each pixel's patch for the similarity test between patches (`poisson::patches`),
    /// as the pixels of the (2r + 1)² square around it (r = `radius`) left out of it: bit
    /// (ey + r)(2r + 1) + ex + r is set where the pixel at offset (ex, ey) lies in the
    /// image but its W_n times its depth weight to the patch's centre is below
    /// [`PATCH_GEOMETRY`], so that a patch does not reach across an object's edge. In
    /// flat regions no bit is set.
    pub fn patch_exclusions(&self, (width, height): (usize, usize), radius: usize) -> Vec<u32> {
        let r = radius as isize;
        let side = 2 * r + 1;
        (0..width * height)
            .into_par_iter()
            .map(|p| {
                let (x, y) = ((p % width) as isize, (p / width) as isize);
                let mut left_out = 0u32;
                for ey in -r..=r {
                    for ex in -r..=r {
                        let (qx, qy) = (x + ex, y + ey);
                        if qx < 0 || qy < 0 || qx >= width as isize || qy >= height as isize {
                            continue;
                        }
                        let q = qy as usize * width + qx as usize;
                        if q != p && self.weight(p, q, 0, 0) < PATCH_GEOMETRY {
                            left_out |= 1 << ((ey + r) * side + ex + r);
                        }
                    }
                }
                left_out
            })
            .collect()
    }

    /// W_g · W_n for a block of four neighbouring targets, lane t at (x0, y) +
    /// `window.lane_offset(t)`, over the pixels their windows cover together
    /// (`window`): entry r · window.row + i of `out` is for the pixel (x0 − half + i,
    /// y − half + r), 0 outside a target's window, for the target itself and outside the
    /// image. The same sums as [`Geometry::exponent`], four at a time. Lanes past the
    /// image's edge get weights of no meaning (their targets are never written).
    pub fn lane_window(
        &self,
        (x0, y): (usize, usize),
        (width, height): (usize, usize),
        window: &LaneWindow,
        out: &mut [f32x4],
    ) {
        let g = &self.params;
        let (depth_k, normal_k) = (
            f32x4::splat(1.0 / (2.0 * g.depth_sigma * g.depth_sigma)),
            f32x4::splat(1.0 / (2.0 * g.normal_sigma * g.normal_sigma)),
        );
        let lane = |f: &dyn Fn(usize) -> f32| {
            f32x4::new(std::array::from_fn(|t| {
                let (dx, dy) = window.lane_offset(t);
                f(((y + dy) * width + x0 + dx).min(width * height - 1))
            }))
        };
        let dp = lane(&|p| self.depth[p]);
        let np = [0, 1, 2].map(|ch| lane(&|p| self.normal[p][ch]));
        let hit_p = dp.simd_ne(f32x4::ZERO);
        let inv_dp = f32x4::ONE / dp;
        let (half, row) = (window.half, window.row);
        // The columns i inside the image: 0 ≤ x0 − half + i < width.
        let (i0, i1) = (half.saturating_sub(x0), row.min(width + half - x0));
        for (r, out) in out.chunks_exact_mut(row).take(window.rows).enumerate() {
            let qy = (y + r).wrapping_sub(half);
            if qy >= height {
                out.fill(f32x4::ZERO);
                continue;
            }
            out[..i0].fill(f32x4::ZERO);
            out[i1..].fill(f32x4::ZERO);
            let pattern = &window.pattern[r * row..][..row];
            for i in i0..i1 {
                let q = qy * width + x0 + i - half;
                let (dq, nq) = (f32x4::splat(self.depth[q]), self.normal[q]);
                // Depth 0 means no sample hit anything: such pixels only match each
                // other.
                let same_kind = !(hit_p ^ dq.simd_ne(f32x4::ZERO));
                let rel = ((dp - dq) * inv_dp) & hit_p;
                let dn = [0, 1, 2].map(|ch| np[ch] - f32x4::splat(nq[ch]));
                let dn2 = dn[0] * dn[0] + dn[1] * dn[1] + dn[2] * dn[2];
                let (spatial, valid) = pattern[i];
                let exponent = spatial + rel * rel * depth_k + dn2 * normal_k;
                out[i] = exp_neg(exponent) & valid & same_kind;
            }
        }
    }
}

/// The least W_n times the depth weight between a patch's centre and a pixel of its patch
/// ([`Geometry::patch_exclusions`]).
pub(crate) const PATCH_GEOMETRY: f32 = 0.3;

/// The shape of the windows of a block of four targets, and what
/// [`Geometry::lane_window`] needs of it, the same for every block: per pixel of the
/// block's windows, each lane's spatial exponent of W_g and whether the pixel is in
/// that lane's window (and is not the target itself).
pub(crate) struct LaneWindow {
    half: usize,
    /// Columns of the block: lane t is at column t % columns, row t / columns.
    columns: usize,
    /// Columns and rows the four windows cover together.
    pub row: usize,
    pub rows: usize,
    pattern: Vec<(f32x4, f32x4)>,
}

impl LaneWindow {
    /// Windows of half-width `half` for a block `columns` wide and 4 / `columns` high.
    pub fn new(half: usize, columns: usize, params: &GeometryParams) -> Self {
        let (row, rows) = (2 * half + columns, 2 * half + 4 / columns);
        let spatial_k = 1.0 / (2.0 * params.spatial_sigma_px * params.spatial_sigma_px);
        let mut window = Self {
            half,
            columns,
            row,
            rows,
            pattern: Vec::with_capacity(rows * row),
        };
        let half_i = half as isize;
        for r in 0..rows as isize {
            for i in 0..row as isize {
                let offsets: [(isize, isize); 4] = std::array::from_fn(|t| {
                    let (tx, ty) = window.lane_offset(t);
                    (i - half_i - tx as isize, r - half_i - ty as isize)
                });
                let spatial = offsets.map(|(dx, dy)| (dx * dx + dy * dy) as f32 * spatial_k);
                let valid = offsets.map(|(dx, dy)| {
                    let ok = dx.abs() <= half_i && dy.abs() <= half_i && (dx, dy) != (0, 0);
                    f32::from_bits(0u32.wrapping_sub(ok as u32))
                });
                window
                    .pattern
                    .push((f32x4::new(spatial), f32x4::new(valid)));
            }
        }
        window
    }

    /// Where lane t's target lies in the block: (column, row).
    pub fn lane_offset(&self, t: usize) -> (usize, usize) {
        (t % self.columns, t / self.columns)
    }
}

/// ln 2 in two parts (Cephes' C1 and C2) and the polynomial of e^r − 1 − r over r²,
/// highest power first, of [`exp_neg`] (and of the binned mixing's eight-lane copy).
pub(crate) const LN_2_HIGH: f32 = 0.693_359_4;
pub(crate) const LN_2_LOW: f32 = -2.121_944_4e-4;
pub(crate) const EXP_POLYNOMIAL: [f32; 6] = [
    1.987_569_1e-4,
    1.398_199_9e-3,
    8.333_452e-3,
    4.166_579_6e-2,
    0.166_666_65,
    0.5,
];

/// e^(−x) for x ≥ 0, to about one ulp; 0 for x past 87 (e^(−87) ≈ 2·10⁻³⁸) and for a
/// NaN. Cephes' expf, without the checks that an argument of any sign needs: this runs
/// for every window pixel of every group of four targets.
#[inline(always)]
pub(crate) fn exp_neg(x: f32x4) -> f32x4 {
    let in_range = x.simd_le(f32x4::splat(87.0));
    let y = (-x).fast_max(f32x4::splat(-87.0));
    // y = n ln 2 + r, |r| ≤ ln 2 / 2.
    let n = (y * f32x4::splat(std::f32::consts::LOG2_E)).fast_round_int();
    let nf = n.round_float();
    let r = y - nf * f32x4::splat(LN_2_HIGH) - nf * f32x4::splat(LN_2_LOW);
    let mut p = f32x4::splat(EXP_POLYNOMIAL[0]);
    for c in &EXP_POLYNOMIAL[1..] {
        p = p * r + f32x4::splat(*c);
    }
    let e_r = p * r * r + r + f32x4::ONE;
    // 2^n from the exponent bits: n ≥ −126 here, so always a normal number.
    let two_n: f32x4 = bytemuck::cast((n + wide::i32x4::splat(127)) << 23);
    (e_r * two_n) & in_range
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_neg_agrees_with_exp() {
        let mut x = 0.0f32;
        while x < 100.0 {
            let lanes = [x, x + 1e-3, x * 0.5, 87.0 - x.min(87.0)];
            let got = exp_neg(f32x4::new(lanes)).to_array();
            for (g, x) in got.iter().zip(lanes) {
                let want = if x <= 87.0 { (-x).exp() } else { 0.0 };
                assert!(
                    (g - want).abs() <= 2.0 * f32::EPSILON * want,
                    "e^-{x}: {g} against {want}"
                );
            }
            x += 0.0137;
        }
        let edge = [f32::INFINITY, f32::NAN, 88.0, 1e30];
        assert_eq!(exp_neg(f32x4::new(edge)).to_array(), [0.0; 4]);
    }
}
