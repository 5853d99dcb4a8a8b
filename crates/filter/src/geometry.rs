//! The weights both filters share (Eqn. 9's W_g and W_n): a spatial Gaussian and the
//! geometry weights from the first-hit normal and depth buffers.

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

    /// W_g · W_n for four neighbouring targets (x0 + t, y), lane t, over the columns
    /// their windows of half-width `half` cover together: entry dy · (2 · half + 4) + i
    /// of `out` is for window row dy and column x0 − half + i, 0 outside a target's
    /// window, for the target itself and outside the image. The same sums as
    /// [`Geometry::exponent`], four at a time.
    pub fn lane_window(
        &self,
        (x0, y): (usize, usize),
        (width, height): (usize, usize),
        half: usize,
        out: &mut [f32x4],
    ) {
        let g = &self.params;
        let (spatial_k, depth_k, normal_k) = (
            f32x4::splat(1.0 / (2.0 * g.spatial_sigma_px * g.spatial_sigma_px)),
            f32x4::splat(1.0 / (2.0 * g.depth_sigma * g.depth_sigma)),
            f32x4::splat(1.0 / (2.0 * g.normal_sigma * g.normal_sigma)),
        );
        let lane = |f: &dyn Fn(usize) -> f32| {
            f32x4::new(std::array::from_fn(|t| {
                f((y * width + x0 + t).min(width * height - 1))
            }))
        };
        let inside_p: [bool; 4] = std::array::from_fn(|t| x0 + t < width);
        let dp = lane(&|p| self.depth[p]);
        let np = [0, 1, 2].map(|ch| lane(&|p| self.normal[p][ch]));
        let hit_p = dp.simd_ne(f32x4::ZERO);
        let inv_dp = f32x4::ONE / dp;
        let offsets = f32x4::new([0.0, 1.0, 2.0, 3.0]);
        let (half_i, row) = (half as isize, 2 * half + 4);
        for dy in -half_i..=half_i {
            let qy = y as isize + dy;
            for i in 0..row {
                let qx = x0 as isize - half_i + i as isize;
                let at = (dy + half_i) as usize * row + i;
                if qy < 0 || qx < 0 || qy as usize >= height || qx as usize >= width {
                    out[at] = f32x4::ZERO;
                    continue;
                }
                let q = qy as usize * width + qx as usize;
                // dx of q from each target, and which targets have q in their window
                // (and are not q).
                let dx = f32x4::splat((i as isize - half_i) as f32) - offsets;
                let valid = f32x4::new(std::array::from_fn(|t| {
                    let dx = i as isize - half_i - t as isize;
                    let ok = inside_p[t] && dx.abs() <= half_i && (dx, dy) != (0, 0);
                    f32::from_bits(0u32.wrapping_sub(ok as u32))
                }));
                let (dq, nq) = (f32x4::splat(self.depth[q]), self.normal[q]);
                // Depth 0 means no sample hit anything: such pixels only match each
                // other.
                let same_kind = !(hit_p ^ dq.simd_ne(f32x4::ZERO));
                let rel = ((dp - dq) * inv_dp) & hit_p;
                let dn = [0, 1, 2].map(|ch| np[ch] - f32x4::splat(nq[ch]));
                let dn2 = dn[0] * dn[0] + dn[1] * dn[1] + dn[2] * dn[2];
                let spatial = (dx * dx + f32x4::splat((dy * dy) as f32)) * spatial_k;
                let exponent = spatial + rel * rel * depth_k + dn2 * normal_k;
                out[at] = (-exponent).exp() & valid & same_kind;
            }
        }
    }
}
