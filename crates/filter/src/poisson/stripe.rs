//! The window clusters of one layer over a stripe of image rows, laid out for the
//! filter's inner loop: only what it reads, one pixel row after another, so that the
//! clusters of a window row are one contiguous run.

use piaf_format::{ClusterStatistics, luminance};

use super::{BLACK, Layer};

/// One usable window cluster, in 32 bytes: its luminance interval, Σ Î, the count N, and
/// the luminances f̂_s of a gap is made of (Eqn. 12).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
pub(super) struct WindowCluster {
    pub min: f32,
    pub max: f32,
    pub irradiance: [f32; 3],
    /// lum(R̂).
    pub radiance_lum: f32,
    /// lum(Î · T_c), with the texture of the cluster's pixel.
    pub lit_lum: f32,
    pub count: u32,
}

impl WindowCluster {
    fn of(c: &ClusterStatistics, texture: [f32; 3]) -> Self {
        let i = c.irradiance;
        Self {
            min: c.min,
            max: c.max,
            irradiance: i,
            radiance_lum: luminance(c.radiance),
            lit_lum: luminance([i[0] * texture[0], i[1] * texture[1], i[2] * texture[2]]),
            count: c.n_samples(),
        }
    }
}

/// Rows `y0..y0 + rows` of one layer, pixel after pixel.
#[derive(Default)]
pub(super) struct Stripe {
    width: usize,
    y0: usize,
    /// The clusters of the stripe's pixel i (row-major) are `clusters[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    clusters: Vec<WindowCluster>,
    /// The image column of each cluster's pixel.
    columns: Vec<u16>,
}

impl Stripe {
    /// Holds rows `y0..y1` of `layer` from now on. Left out, as the filter gives them no
    /// weight: outliers, clusters with a value that is not finite (only in a damaged
    /// capture), and pixels with a black texel, which carry no information about
    /// illumination.
    pub fn fill(&mut self, layer: &Layer, width: usize, y0: usize, y1: usize) {
        self.width = width;
        self.y0 = y0;
        self.offsets.clear();
        self.clusters.clear();
        self.columns.clear();
        self.offsets.push(0);
        for p in y0 * width..y1 * width {
            let texture = layer.texture[p];
            if luminance(texture) > BLACK {
                let usable = layer.clusters.of(p).iter().filter(|c| {
                    !c.is_outlier()
                        && [c.min, c.max]
                            .iter()
                            .chain(&c.irradiance)
                            .chain(&c.radiance)
                            .all(|v| v.is_finite())
                });
                for c in usable {
                    self.clusters.push(WindowCluster::of(c, texture));
                    // Widths are at most 65 536, so a column fits 16 bits.
                    self.columns.push((p % width) as u16);
                }
            }
            // Fewer than 2^32 clusters: the capture's own index is u32.
            self.offsets.push(self.clusters.len() as u32);
        }
    }

    /// The clusters of row `y` in columns `x0..=x1`, and their columns.
    #[inline]
    pub fn row(&self, y: usize, x0: usize, x1: usize) -> (&[WindowCluster], &[u16]) {
        let first = (y - self.y0) * self.width;
        let start = self.offsets[first + x0] as usize;
        let end = self.offsets[first + x1 + 1] as usize;
        (&self.clusters[start..end], &self.columns[start..end])
    }
}
