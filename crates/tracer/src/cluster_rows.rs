//! The clusters of a render between passes, stored compactly: per image row and layer,
//! the clusters of the row's pixels one after the other, and how many each pixel has.
//!
//! A pass takes one row at a time (rows in parallel): each pixel's clusters are copied
//! into a work buffer with room for one more batch, samples are added and merged down,
//! and the row keeps what is left. So the render holds only the clusters it has (the
//! capture's, at most `max_clusters` per pixel layer), not `max_clusters + batch` slots
//! for every pixel layer, and the capture's cluster section is these rows in layer-major
//! order: it is written from them without a second copy (`formats/capture.md`).

use piaf_format::ClusterStatistics;

/// Every pixel layer's clusters, row by row.
#[derive(Debug, Clone)]
pub(crate) struct ClusterRows {
    width: usize,
    n_layers: usize,
    rows: Vec<ClusterRow>,
}

/// The clusters of one image row.
#[derive(Debug, Clone)]
pub(crate) struct ClusterRow {
    /// Clusters per pixel layer, layer-major: layer × width + column.
    lens: Vec<u16>,
    /// Per layer, the row's clusters in column order, darkest first within a pixel.
    clusters: Vec<Vec<ClusterStatistics>>,
}

/// One pixel's clusters during a pass: per layer, `cap` slots of which `len` are in use.
pub(crate) struct PixelClusters<'a> {
    items: &'a mut [ClusterStatistics],
    lens: &'a mut [usize],
    cap: usize,
}

impl PixelClusters<'_> {
    /// The slots of `layer` and the number in use.
    pub fn layer(&mut self, layer: usize) -> (&mut [ClusterStatistics], &mut usize) {
        let cap = self.cap;
        (
            &mut self.items[layer * cap..(layer + 1) * cap],
            &mut self.lens[layer],
        )
    }
}

impl ClusterRows {
    /// No clusters yet.
    pub fn new(width: usize, height: usize, n_layers: usize) -> Self {
        let row = ClusterRow {
            lens: vec![0; width * n_layers],
            clusters: vec![Vec::new(); n_layers],
        };
        Self {
            width,
            n_layers,
            rows: vec![row; height],
        }
    }

    /// Fills every pixel layer, layer by layer and pixel by pixel in index order:
    /// `fill(layer, pixel, out)` appends the pixel layer's clusters to `out` (at most
    /// `u16::MAX`).
    pub fn from_fn<E>(
        width: usize,
        height: usize,
        n_layers: usize,
        mut fill: impl FnMut(usize, usize, &mut Vec<ClusterStatistics>) -> Result<(), E>,
    ) -> Result<Self, E> {
        let mut rows = Self::new(width, height, n_layers);
        for layer in 0..n_layers {
            for (y, row) in rows.rows.iter_mut().enumerate() {
                let out = &mut row.clusters[layer];
                for x in 0..width {
                    let before = out.len();
                    fill(layer, y * width + x, out)?;
                    row.lens[layer * width + x] = (out.len() - before) as u16;
                }
                out.shrink_to_fit();
            }
        }
        Ok(rows)
    }

    pub fn matches(&self, width: usize, height: usize, n_layers: usize) -> bool {
        self.width == width && self.rows.len() == height && self.n_layers == n_layers
    }

    pub fn rows_mut(&mut self) -> &mut [ClusterRow] {
        &mut self.rows
    }

    /// The capture's CSR cluster index: `n_layers × pixels + 1` offsets, layer-major.
    pub fn cluster_index(&self) -> Vec<u32> {
        let mut index = Vec::with_capacity(self.n_layers * self.width * self.rows.len() + 1);
        let mut at = 0u32;
        index.push(at);
        for layer in 0..self.n_layers {
            for row in &self.rows {
                for &n in &row.lens[layer * self.width..(layer + 1) * self.width] {
                    at += n as u32;
                    index.push(at);
                }
            }
        }
        index
    }

    /// The capture's cluster section as pieces, one per layer and row, layer-major.
    pub fn pieces(&self) -> Vec<&[ClusterStatistics]> {
        (0..self.n_layers)
            .flat_map(|layer| self.rows.iter().map(move |r| &r.clusters[layer][..]))
            .collect()
    }

    /// Bytes of cluster storage allocated (what the rows' vectors reserve).
    #[cfg(test)]
    pub fn heap_bytes(&self) -> usize {
        let cluster = std::mem::size_of::<ClusterStatistics>();
        self.rows
            .iter()
            .map(|r| {
                2 * r.lens.capacity()
                    + r.clusters
                        .iter()
                        .map(|c| c.capacity() * cluster)
                        .sum::<usize>()
            })
            .sum()
    }

    /// Clusters held.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.rows
            .iter()
            .flat_map(|r| &r.clusters)
            .map(|c| c.len())
            .sum()
    }
}

/// Buffers a pass reuses from row to row (one per thread).
#[derive(Default)]
pub(crate) struct PassScratch {
    items: Vec<ClusterStatistics>,
    lens: Vec<usize>,
    /// The row's clusters after the pass, per layer, before they are moved into it.
    after: Vec<Vec<ClusterStatistics>>,
}

impl ClusterRow {
    /// One pass over the row: `pixel(column, clusters)` is called for each pixel in
    /// order with its clusters in slots of `cap` per layer (room for the pass's new
    /// clusters), and the row keeps what it leaves there.
    pub fn pass(
        &mut self,
        cap: usize,
        scratch: &mut PassScratch,
        mut pixel: impl FnMut(usize, &mut PixelClusters<'_>),
    ) {
        let n_layers = self.clusters.len();
        let width = self.lens.len() / n_layers.max(1);
        let PassScratch { items, lens, after } = scratch;
        items.resize(n_layers * cap, ClusterStatistics::default());
        lens.resize(n_layers, 0);
        after.resize_with(n_layers, Vec::new);
        after.iter_mut().for_each(Vec::clear);
        let mut read = [0usize; crate::integrator::MAX_TRACE_LAYERS];
        for x in 0..width {
            for layer in 0..n_layers {
                let n = self.lens[layer * width + x] as usize;
                let from = &self.clusters[layer][read[layer]..read[layer] + n];
                items[layer * cap..layer * cap + n].copy_from_slice(from);
                read[layer] += n;
                lens[layer] = n;
            }
            pixel(x, &mut PixelClusters { items, lens, cap });
            for layer in 0..n_layers {
                let n = lens[layer];
                after[layer].extend_from_slice(&items[layer * cap..layer * cap + n]);
                self.lens[layer * width + x] = n as u16;
            }
        }
        // One allocation of exactly what the row holds (a render keeps only its
        // clusters), made before the old one is freed.
        for (old, new) in self.clusters.iter_mut().zip(after.iter()) {
            *old = new.to_vec();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cluster(l: f32) -> ClusterStatistics {
        ClusterStatistics::from_sample([l; 3], [l; 3])
    }

    /// Rows filled pixel by pixel give back each pixel layer's clusters through the
    /// index and pieces, in the capture's layer-major order; a pass sees each pixel's
    /// clusters and keeps what it leaves.
    #[test]
    fn rows_keep_each_pixel_layers_clusters_in_capture_order() {
        let (w, h, layers) = (3, 2, 2);
        // Pixel layer (layer, p) holds p % 3 clusters of luminance 100·layer + 10·p + k.
        let value = |layer: usize, p: usize, k: usize| (100 * layer + 10 * p + k) as f32;
        let mut rows = ClusterRows::from_fn(w, h, layers, |layer, p, out| {
            out.extend((0..p % 3).map(|k| cluster(value(layer, p, k))));
            Ok::<(), ()>(())
        })
        .unwrap();
        let index = rows.cluster_index();
        let all: Vec<ClusterStatistics> = rows.pieces().concat();
        assert_eq!(index.len(), layers * w * h + 1);
        assert_eq!(*index.last().unwrap() as usize, all.len());
        for layer in 0..layers {
            for p in 0..w * h {
                let i = layer * w * h + p;
                let got = &all[index[i] as usize..index[i + 1] as usize];
                let expected: Vec<_> = (0..p % 3).map(|k| cluster(value(layer, p, k))).collect();
                assert_eq!(got, &expected[..], "layer {layer} pixel {p}");
            }
        }
        // A pass that appends one cluster to layer 1 and empties layer 0 of column 1.
        let mut scratch = PassScratch::default();
        for (y, row) in rows.rows_mut().iter_mut().enumerate() {
            row.pass(4, &mut scratch, |x, pixel| {
                let p = y * w + x;
                let (items, len) = pixel.layer(1);
                assert_eq!(*len, p % 3, "the pass sees the pixel's clusters");
                assert_eq!(
                    items[..*len].first().map(|c| c.min),
                    (p % 3 > 0).then(|| value(1, p, 0))
                );
                items[*len] = cluster(1000.0);
                *len += 1;
                if x == 1 {
                    *pixel.layer(0).1 = 0;
                }
            });
        }
        let index = rows.cluster_index();
        let all: Vec<ClusterStatistics> = rows.pieces().concat();
        for p in 0..w * h {
            let of = |layer: usize| {
                let i = layer * w * h + p;
                all[index[i] as usize..index[i + 1] as usize].to_vec()
            };
            let layer0: Vec<_> = if p % w == 1 {
                vec![]
            } else {
                (0..p % 3).map(|k| cluster(value(0, p, k))).collect()
            };
            let mut layer1: Vec<_> = (0..p % 3).map(|k| cluster(value(1, p, k))).collect();
            layer1.push(cluster(1000.0));
            assert_eq!(of(0), layer0, "pixel {p}");
            assert_eq!(of(1), layer1, "pixel {p}");
        }
        assert_eq!(rows.len(), all.len());
    }
}
