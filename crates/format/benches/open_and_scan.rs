//! Opening a capture and scanning its clusters, against a plain read of the same mapped
//! bytes (issue targets: the cluster scan reaches at least half of the plain-read
//! bandwidth; open time does not grow with the cluster data).
//!
//! `cargo bench -p piaf-format --bench open_and_scan`. Writes a ~260 MB capture
//! (1024 × 1024 pixels, 3 layers, 1–3 clusters per pixel layer) to a temporary directory.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use piaf_format::{Capture, CaptureData, CaptureHeader, ClusterStatistics, tiny_capture};

const SIDE: u32 = 1024;
const SPP: u32 = 12;

fn big_capture() -> CaptureData {
    let mut header = CaptureHeader::with_paper_defaults(SIDE, SIDE);
    header.samples_per_pixel = SPP;
    header.piaf_version = "bench".into();
    let pixels = header.n_pixels();
    let pixel_layers = pixels * header.n_layers();
    let mut cluster_index = Vec::with_capacity(pixel_layers + 1);
    let mut clusters = Vec::with_capacity(pixel_layers * 7 / 3);
    cluster_index.push(0u32);
    for i in 0..pixel_layers {
        let k = 1 + (i % 3) as u32;
        for j in 0..k {
            let n = SPP / k;
            let l = j as f32;
            clusters.push(
                ClusterStatistics::from_parts([l; 3], [l; 3], l, l + 0.5, n, false)
                    .expect("small counts"),
            );
        }
        cluster_index.push(clusters.len() as u32);
    }
    CaptureData {
        header,
        cluster_index,
        clusters,
        depth: vec![1.0; pixels],
        normal: vec![[0.0, 0.0, 1.0]; pixels],
        texture: vec![[0.5; 3]; pixel_layers],
        emission: vec![[0.0; 3]; pixels],
        radiance: vec![[0.5; 3]; pixels],
        sample_count: vec![SPP; pixels],
        extra_sections: Vec::new(),
    }
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temporary directory");
    let big = dir.path().join("big.capture");
    let tiny = dir.path().join("tiny.capture");
    big_capture()
        .write_atomic(&big)
        .expect("writing the big capture");
    tiny_capture()
        .write_atomic(&tiny)
        .expect("writing the tiny capture");

    let mut g = c.benchmark_group("open");
    g.bench_function("tiny (1.4 kB)", |b| {
        b.iter(|| black_box(Capture::open(&tiny).unwrap()))
    });
    g.bench_function("1024x1024, 3 layers (~260 MB)", |b| {
        b.iter(|| black_box(Capture::open(&big).unwrap()))
    });
    g.finish();

    let capture = Capture::open(&big).expect("opening the big capture");
    let cluster_bytes = std::mem::size_of_val(capture.clusters());
    let mut g = c.benchmark_group("scan");
    g.throughput(Throughput::Bytes(cluster_bytes as u64));
    g.sample_size(20);
    g.bench_function("sum cluster counts", |b| {
        b.iter(|| {
            let n: u64 = capture
                .clusters()
                .iter()
                .map(|c| c.n_samples() as u64)
                .sum();
            black_box(n)
        })
    });
    g.bench_function("plain read of the same mapped bytes", |b| {
        // The cluster section starts 64-byte aligned and 36 × n bytes hold whole u32s.
        let words: &[u32] = bytemuck::cast_slice(capture.clusters());
        b.iter(|| black_box(words.iter().fold(0u32, |a, &w| a.wrapping_add(w))))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
