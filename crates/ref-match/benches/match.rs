//! Matching and verification throughput, in image pairs per second:
//! - `mnn/<N>`: mutual nearest neighbours between N and N random 128-D unit descriptors (a
//!   quarter of them planted near-duplicates), in the global rayon pool;
//! - `ransac_homography/<w>`: RANSAC homography (default configuration) on 1000
//!   correspondences with inlier ratio w, 0.5 px noise;
//! - `ransac_wrong_pair/{homography,fundamental}`: RANSAC on 500 uncorrelated correspondences
//!   (uniform in 640 x 480 on both sides), the case of a wrong retrieval candidate: almost no
//!   inliers, so every one of the 10000 iterations runs.
//!
//! `cargo bench -p ref-match --bench match`; the OpenCV comparison is the `pair_bench` example.

use ref_testkit::matching as common;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use ref_match::{GeometricModel, MatchConfig, RansacConfig, mutual_nearest_neighbours, verify};
use std::hint::black_box;
use std::time::Duration;

fn mnn(c: &mut Criterion) {
    let mut group = c.benchmark_group("mnn");
    group.throughput(Throughput::Elements(1)).sample_size(10).measurement_time(Duration::from_secs(5));
    for n in [1024, 2048, 8192] {
        let (a, b) = common::planted_descriptors(n as u64, n, n, 128, n / 4, 0.05);
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |bench, _| {
            bench.iter(|| mutual_nearest_neighbours(black_box(&a), black_box(&b), 128, &MatchConfig::default()))
        });
    }
    group.finish();
}

fn ransac(c: &mut Criterion) {
    let mut group = c.benchmark_group("ransac_homography");
    group.throughput(Throughput::Elements(1)).sample_size(20).measurement_time(Duration::from_secs(4));
    for w in [0.2, 0.5, 0.8] {
        let scene = common::homography_scene(9, 1000, 1.0 - w, 0.5, 24.0);
        group.bench_with_input(BenchmarkId::from_parameter(w), &w, |bench, _| {
            bench.iter(|| verify(black_box(&scene.correspondences), &RansacConfig::default()))
        });
    }
    group.finish();
}

fn ransac_wrong_pair(c: &mut Criterion) {
    let mut group = c.benchmark_group("ransac_wrong_pair");
    group.throughput(Throughput::Elements(1)).sample_size(20).measurement_time(Duration::from_secs(6));
    let data = common::uncorrelated_correspondences(17, 500);
    for model in [GeometricModel::Homography, GeometricModel::Fundamental] {
        let config = RansacConfig { model, ..Default::default() };
        let name = format!("{model:?}").to_lowercase();
        group.bench_function(name, |bench| bench.iter(|| verify(black_box(&data), &config)));
    }
    group.finish();
}

criterion_group!(benches, mnn, ransac, ransac_wrong_pair);
criterion_main!(benches);
