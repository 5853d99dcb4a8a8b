//! The window clusters of one layer over a stripe of image rows, laid out for the
//! filter's inner loop: only what it reads, one pixel row after another, so that the
//! clusters of a window row are one contiguous run.

use piaf_format::{ClusterStatistics, luminance};
use wide::f32x4;

use super::layer::{Layer, f_s_of};

/// What the filter adds up of one usable window cluster, in 32 bytes: Σ Î and the
/// count N, and the luminances f̂_s of a gap is made of (Eqn. 12).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
pub(super) struct WindowCluster {
    /// Σ Î in lanes 0–2 and N in lane 3 (exact below 2^24 samples).
    pub sums: f32x4,
    /// lum(R̂) in lane 0, lum(Î · T_c), with the texture of the cluster's pixel, in
    /// lane 1, lum(Î) in lane 2, and the cluster's own f̂_s, lane 0 over lane 1 (Eqn. 12),
    /// in lane 3.
    pub lums: f32x4,
}

impl WindowCluster {
    fn of(c: &ClusterStatistics, texture: [f32; 3]) -> Self {
        let i = c.irradiance;
        let radiance_lum = luminance(c.radiance);
        let lit_lum = luminance([i[0] * texture[0], i[1] * texture[1], i[2] * texture[2]]);
        Self {
            sums: f32x4::new([i[0], i[1], i[2], c.n_samples() as f32]),
            lums: f32x4::new([
                radiance_lum,
                lit_lum,
                luminance(i),
                f_s_of(radiance_lum, lit_lum),
            ]),
        }
    }
}

/// One window row of a [`Stripe`] ([`Stripe::row`]): its clusters' luminance intervals
/// and sums, in the columns that the four targets' windows cover together.
pub(super) struct RowClusters<'a> {
    pub min: &'a [f32],
    pub max: &'a [f32],
    pub clusters: &'a [WindowCluster],
    pub columns: &'a [u32],
}

/// Rows `y0..y1` of one layer in columns `x0..x0 + width`, pixel after pixel.
#[derive(Default)]
pub(super) struct Stripe {
    width: usize,
    x0: usize,
    y0: usize,
    /// The clusters of the stripe's pixel i (row-major) are `offsets[i]..offsets[i + 1]`
    /// in the four arrays below.
    offsets: Vec<u32>,
    /// Each cluster's luminance interval, apart, for the band search.
    min: Vec<f32>,
    max: Vec<f32>,
    clusters: Vec<WindowCluster>,
    /// The image column of each cluster's pixel.
    columns: Vec<u32>,
    /// The most samples a pixel's usable clusters hold together: no run counts more.
    pub max_pixel_count: u32,
}

impl Stripe {
    /// Holds rows `y0..y1` and columns `x0..x1` of `layer`, an image `width` pixels
    /// wide, from now on. Left out, as the filter gives them no weight: outliers,
    /// clusters without samples or with a value that is not finite (only in a damaged
    /// capture), and pixels with a black texel, which carry no information about
    /// illumination.
    pub fn fill(
        &mut self,
        layer: &Layer,
        width: usize,
        (y0, y1): (usize, usize),
        (x0, x1): (usize, usize),
    ) {
        self.width = x1 - x0;
        self.x0 = x0;
        self.y0 = y0;
        self.offsets.clear();
        self.min.clear();
        self.max.clear();
        self.clusters.clear();
        self.columns.clear();
        self.max_pixel_count = 0;
        self.offsets.push(0);
        for p in (y0..y1).flat_map(|y| y * width + x0..y * width + x1) {
            let texture = layer.texture[p];
            let mut count = 0u32;
            for c in layer.usable(p) {
                count = count.saturating_add(c.n_samples());
                self.min.push(c.min);
                self.max.push(c.max);
                self.clusters.push(WindowCluster::of(c, texture));
                self.columns.push((p % width) as u32);
            }
            self.max_pixel_count = self.max_pixel_count.max(count);
            // Fewer than 2^32 clusters: the capture's own index is u32.
            self.offsets.push(self.clusters.len() as u32);
        }
    }

    /// Whether pixel (x, y) holds a usable cluster.
    #[inline]
    pub fn has_clusters(&self, x: usize, y: usize) -> bool {
        let i = (y - self.y0) * self.width + x - self.x0;
        self.offsets[i + 1] > self.offsets[i]
    }

    /// The clusters of row `y` in columns `x0..=x1` (image columns, within those held).
    #[inline]
    pub fn row(&self, y: usize, x0: usize, x1: usize) -> RowClusters<'_> {
        let first = (y - self.y0) * self.width;
        let (a, b) = (first + x0 - self.x0, first + x1 + 1 - self.x0);
        let range = self.offsets[a] as usize..self.offsets[b] as usize;
        RowClusters {
            min: &self.min[range.clone()],
            max: &self.max[range.clone()],
            clusters: &self.clusters[range.clone()],
            columns: &self.columns[range],
        }
    }
}
