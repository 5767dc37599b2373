//! Segmentation benchmarks on a 1M-point synthetic plant (plant points
//! only, as after cleaning): the thesis's Euclidean region growing with a
//! fixed radius (target: under 1 s on two cores, from the raw points), with
//! the automatic radius, DBSCAN and k-means.
//!
//! `cargo bench -p plantscan-core --bench segment -- 'euclidean_fixed|components|dbscan_'`
//! runs the speed-target subset (the automatic-radius and k-means benches
//! take minutes).

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::segment::{dbscan, euclidean, kmeans, radius};
use plantscan_core::spatial::SpatialIndex;
use plantscan_core::synth::{self, Species, SynthOptions};
use std::hint::black_box;
use std::time::Instant;

fn bench(c: &mut Criterion) {
    let mut o = SynthOptions::preset(Species::Tomato, 0.8).with_seed(7);
    o.ground = false;
    o.target_points = Some(1_000_000);
    let plant = synth::generate(&o).unwrap();
    let pts = &plant.cloud.positions;
    let index = SpatialIndex::new(pts);
    let spacing = radius::median_spacing(&index);
    // The automatic radius of this cloud, fixed for the timed runs.
    let t = Instant::now();
    let auto = radius::auto_radius(&index, 10);
    eprintln!(
        "{} points, median spacing {spacing:.4}; automatic radius {:.4} ({:.2} x) in {:.3} s \
         ({} evaluations)",
        pts.len(),
        auto.radius,
        auto.multiple,
        t.elapsed().as_secs_f64(),
        auto.evaluations
    );
    let r = auto.radius;
    let seg = euclidean::segment(pts, &euclidean::EuclideanOptions::with_radius(r)).unwrap();
    eprintln!(
        "euclidean r = {r:.4}: {} leaves; timings {:?}",
        seg.leaf_count(),
        seg.timings
    );
    let eps = dbscan::auto_eps(&index, dbscan::DEFAULT_MIN_PTS).eps;
    let dopts = dbscan::DbscanOptions::new(eps, dbscan::DEFAULT_MIN_PTS);
    let d = dbscan::segment(pts, &dopts).unwrap();
    eprintln!(
        "dbscan eps = {eps:.4}: {} leaves; timings {:?}",
        d.leaf_count(),
        d.timings
    );

    let mut g = c.benchmark_group("segment_1M");
    g.sample_size(10);
    g.bench_function("euclidean_fixed_radius", |b| {
        b.iter(|| {
            euclidean::segment(black_box(pts), &euclidean::EuclideanOptions::with_radius(r))
                .unwrap()
        })
    });
    g.bench_function("components_grid", |b| {
        b.iter(|| euclidean::components(black_box(pts), r))
    });
    g.bench_function("components_index_prebuilt", |b| {
        b.iter(|| index.components(r))
    });
    g.bench_function("euclidean_auto_radius", |b| {
        b.iter(|| {
            euclidean::segment(black_box(pts), &euclidean::EuclideanOptions::default()).unwrap()
        })
    });
    g.bench_function("dbscan_cluster_points", |b| {
        b.iter(|| dbscan::cluster_points(black_box(pts), eps, dbscan::DEFAULT_MIN_PTS))
    });
    g.bench_function("dbscan_fixed_eps", |b| {
        b.iter(|| dbscan::segment(black_box(pts), &dopts).unwrap())
    });
    g.bench_function("dbscan_auto_eps", |b| {
        b.iter(|| dbscan::segment(black_box(pts), &dbscan::DbscanOptions::default()).unwrap())
    });
    g.bench_function("kmeans_k14", |b| {
        b.iter(|| kmeans::segment(black_box(pts), &kmeans::KmeansOptions::with_k(14)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
