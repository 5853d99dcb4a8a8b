//! The tiny example capture of the spec (`formats/capture.md`, "A tiny capture"): 2×1
//! pixels, the paper's three layers, two samples per pixel. Its bytes are printed as a
//! hex dump in the spec and kept in `tests/data/`; tests check that all three agree.

use crate::cluster::ClusterStatistics;
use crate::data::{CaptureBuilder, CaptureData};
use crate::header::{CameraRecord, CaptureHeader, SceneIdentity};

/// The spec's example capture. Every value is fixed (no version string from the build),
/// so its bytes change only when the format does.
pub fn tiny_capture() -> CaptureData {
    let mut header = CaptureHeader::with_paper_defaults(2, 1);
    header.samples_per_pixel = 2;
    header.seed = 7;
    header.piaf_version = "0.1.0".into();
    header.scene = SceneIdentity {
        name: "tiny".into(),
        content_hash: String::new(),
    };
    header.camera = CameraRecord::default();
    let mut b = CaptureBuilder::new(header);
    let dark = ClusterStatistics::from_sample([0.0; 3], [0.0; 3]);
    let lit = ClusterStatistics::from_sample([0.25, 0.25, 0.25], [1.0, 1.0, 1.0]);
    let mut both = dark;
    both.merge(&lit).expect("two samples fit 31 bits");
    // Pixel 0: one shadowed and one lit direct sample; no indirect light.
    b.set_clusters(0, 0, &[dark, lit]);
    b.set_clusters(
        1,
        0,
        &[
            ClusterStatistics::from_parts([0.0; 3], [0.0; 3], 0.0, 0.0, 2, false)
                .expect("2 fits 31 bits"),
        ],
    );
    // Pixel 1: both direct samples in one cluster; layer v>=3 holds nothing.
    b.set_clusters(0, 1, &[both]);
    b.set_clusters(
        1,
        1,
        &[
            ClusterStatistics::from_parts([0.0; 3], [0.0; 3], 0.0, 0.0, 2, false)
                .expect("2 fits 31 bits"),
        ],
    );
    for layer in 2..3 {
        for pixel in 0..2 {
            b.set_clusters(
                layer,
                pixel,
                &[
                    ClusterStatistics::from_parts([0.0; 3], [0.0; 3], 0.0, 0.0, 2, false)
                        .expect("2 fits 31 bits"),
                ],
            );
        }
    }
    for pixel in 0..2 {
        b.depth[pixel] = 1.5;
        b.normal[pixel] = [0.0, 0.0, 1.0];
        b.radiance[pixel] = [0.125, 0.125, 0.125];
        b.sample_count[pixel] = 2;
        for layer in 0..3 {
            let i = b.pixel_layer_idx(layer, pixel);
            b.texture[i] = [0.5, 0.5, 0.5];
        }
    }
    b.build().expect("the tiny capture is consistent")
}

/// A valid capture with pseudo-random clusters and buffers, a pure function of its
/// arguments: `spp` samples per pixel split over at most `max_clusters` sorted,
/// disjoint clusters per pixel layer, some flagged as outliers. For tests of every stage.
pub fn random_capture(
    width: u32,
    height: u32,
    n_layers: usize,
    max_clusters: u32,
    spp: u32,
    seed: u64,
) -> CaptureData {
    let mut rng = SplitMix64(seed);
    let mut header = CaptureHeader::with_paper_defaults(width, height);
    header.layers.truncate(n_layers.min(3));
    while header.layers.len() < n_layers {
        let v = header.layers.len() as u32 + 1;
        header.layers.push(crate::header::LayerDescription {
            name: format!("v={v}"),
            first_vertex: v,
            last_vertex: Some(v),
        });
    }
    header.max_clusters = max_clusters;
    header.samples_per_pixel = spp;
    header.seed = seed;
    header.piaf_version = "test".into();
    header.scene.name = format!("random-{seed}");
    header
        .metadata
        .insert("generator".into(), "piaf_format::random_capture".into());
    let mut b = CaptureBuilder::new(header);
    let n_pixels = b.header.n_pixels();
    for pixel in 0..n_pixels {
        b.sample_count[pixel] = spp;
        b.depth[pixel] = rng.unit() * 10.0;
        b.normal[pixel] = [rng.unit(), rng.unit(), 1.0];
        b.emission[pixel] = [rng.unit() * 0.1; 3];
        let mut radiance = b.emission[pixel];
        for layer in 0..n_layers {
            let clusters = random_clusters(&mut rng, spp, max_clusters);
            for c in &clusters {
                for (r, v) in radiance.iter_mut().zip(c.radiance) {
                    *r += v / spp as f32;
                }
            }
            b.set_clusters(layer, pixel, &clusters);
            let i = b.pixel_layer_idx(layer, pixel);
            b.texture[i] = [rng.unit(), rng.unit(), rng.unit()];
        }
        b.radiance[pixel] = radiance;
    }
    b.build()
        .expect("random captures are consistent by construction")
}

fn random_clusters(rng: &mut SplitMix64, spp: u32, max_clusters: u32) -> Vec<ClusterStatistics> {
    if spp == 0 {
        return Vec::new();
    }
    let k = 1 + (rng.next() % max_clusters.min(spp) as u64) as u32;
    let mut left = spp;
    let mut lum = 0.0f32;
    (0..k)
        .map(|i| {
            let n = if i + 1 == k {
                left
            } else {
                1 + (rng.next() % (left - (k - i - 1)) as u64) as u32
            };
            left -= n;
            let min = lum + rng.unit() * 2.0;
            let max = if n == 1 { min } else { min + rng.unit() };
            lum = max;
            let mean = 0.5 * (min + max) * n as f32;
            ClusterStatistics::from_parts(
                [mean * 0.3; 3],
                [mean; 3],
                min,
                max,
                n,
                rng.next().is_multiple_of(7),
            )
            .expect("counts are at most spp")
        })
        .collect()
}

struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}
