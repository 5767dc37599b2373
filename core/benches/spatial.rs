//! Spatial-index benchmarks: build and k-nearest queries on a 1M-point cloud.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Point3;
use plantscan_core::spatial::SpatialIndex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// A million points on a wavy surface (a point cloud is a 2D manifold).
fn surface_cloud(n: usize) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..n)
        .map(|_| {
            let (x, y): (f64, f64) = (rng.random(), rng.random());
            let z = 0.1 * (6.0 * x).sin() * (4.0 * y).cos() + 0.002 * rng.random::<f64>();
            Point3::new(x, y, z)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let pts = surface_cloud(1_000_000);
    let mut g = c.benchmark_group("spatial_1M");
    g.sample_size(10);
    g.bench_function("build", |b| b.iter(|| SpatialIndex::new(black_box(&pts))));
    let idx = SpatialIndex::new(&pts);
    g.bench_function("knn16_all_map", |b| {
        b.iter(|| idx.map_knn(16, |_, nb| nb.last().map_or(0.0, |n| n.distance)))
    });
    g.bench_function("build_plus_knn16_all", |b| {
        b.iter(|| {
            let idx = SpatialIndex::new(black_box(&pts));
            idx.map_knn(16, |_, nb| nb.last().map_or(0.0, |n| n.distance))
        })
    });
    g.bench_function("spacing_stats_sampled_20k", |b| {
        b.iter(|| idx.spacing_stats_sampled(20_000))
    });
    g.bench_function("radius_count_all_3x_spacing", |b| {
        let r = 3.0 * idx.spacing_stats_sampled(20_000).median;
        b.iter(|| idx.radius_count_all(r))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
