//! The weights both filters share (Eqn. 9's W_g and W_n): a spatial Gaussian and the
//! geometry weights from the first-hit normal and depth buffers.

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

impl Geometry<'_> {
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

    /// −ln W_g · W_n for every pixel of the window of half-width `half` around pixel
    /// (x, y) of a `width` × `height` image, row-major into `out`: +∞ for p itself and
    /// outside the image. The same sums as [`Geometry::exponent`], with the constants
    /// taken out of the loop.
    pub fn window_exponents(
        &self,
        (x, y): (usize, usize),
        (width, height): (usize, usize),
        half: usize,
        out: &mut [f32],
    ) {
        let g = &self.params;
        let (spatial_k, depth_k, normal_k) = (
            1.0 / (2.0 * g.spatial_sigma_px * g.spatial_sigma_px),
            1.0 / (2.0 * g.depth_sigma * g.depth_sigma),
            1.0 / (2.0 * g.normal_sigma * g.normal_sigma),
        );
        let p = y * width + x;
        let (dp, np) = (self.depth[p], self.normal[p]);
        let (hit, inv_dp) = (dp != 0.0, 1.0 / dp);
        let half = half as i32;
        let mut pos = 0;
        for dy in -half..=half {
            let qy = y as i32 + dy;
            for dx in -half..=half {
                let qx = x as i32 + dx;
                let inside = qx >= 0 && qy >= 0 && (qx as usize) < width && (qy as usize) < height;
                out[pos] = if inside && (dx, dy) != (0, 0) {
                    let q = qy as usize * width + qx as usize;
                    let (dq, nq) = (self.depth[q], self.normal[q]);
                    if hit != (dq != 0.0) {
                        // Depth 0 means no sample hit anything: such pixels only match
                        // each other.
                        f32::INFINITY
                    } else {
                        let rel = if hit { (dp - dq) * inv_dp } else { 0.0 };
                        let dn2 = (np[0] - nq[0]).powi(2)
                            + (np[1] - nq[1]).powi(2)
                            + (np[2] - nq[2]).powi(2);
                        (dx * dx + dy * dy) as f32 * spatial_k
                            + rel * rel * depth_k
                            + dn2 * normal_k
                    }
                } else {
                    f32::INFINITY
                };
                pos += 1;
            }
        }
    }
}
