//! Cleaning benchmarks: the full pipeline on a 1M-point plant with ground,
//! pot and outliers (target: under 3 s on two cores), and its main steps.

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::clean::scene::{build_scene, Frame, SceneOptions};
use plantscan_core::clean::{
    clean, detect_ground, statistical_outlier_mask, CleanOptions, GroundOptions, SorOptions,
};
use plantscan_core::spatial::SpatialIndex;
use std::hint::black_box;
use std::time::Instant;

fn bench(c: &mut Criterion) {
    let scene = build_scene(&SceneOptions {
        points: 950_000,
        outlier_fraction: 50_000.0 / 950_000.0,
        frame: Frame::random(7, 0.01),
        ..Default::default()
    });
    let cloud = &scene.cloud;
    eprintln!("scene: {} points", cloud.len());
    // One timed run with a per-step breakdown, for the record.
    let t = Instant::now();
    let out = clean(cloud, &CleanOptions::default()).unwrap();
    eprintln!(
        "clean: {:.3} s, {} -> {} points",
        t.elapsed().as_secs_f64(),
        cloud.len(),
        out.cloud.len()
    );
    for s in &out.report.steps {
        eprintln!("  {:<22} removed {:>8}", s.name, s.removed);
    }

    let mut g = c.benchmark_group("clean_1M");
    g.sample_size(10);
    g.bench_function("pipeline", |b| {
        b.iter(|| clean(black_box(cloud), &CleanOptions::default()).unwrap())
    });
    // A smaller ground, so that most points are plant and pot.
    let heavy = build_scene(&SceneOptions {
        points: 950_000,
        ground_half_size: 0.15,
        outlier_fraction: 50_000.0 / 950_000.0,
        frame: Frame::random(7, 0.01),
        ..Default::default()
    });
    g.bench_function("pipeline_plant_heavy", |b| {
        b.iter(|| clean(black_box(&heavy.cloud), &CleanOptions::default()).unwrap())
    });
    drop(heavy);
    let index = SpatialIndex::new(&cloud.positions);
    let spacing = index.spacing_stats_sampled(20_000).median;
    g.bench_function("ground_detection", |b| {
        b.iter(|| {
            detect_ground(
                &cloud.positions,
                cloud.colors.as_deref(),
                spacing,
                None,
                &GroundOptions::default(),
            )
            .unwrap()
        })
    });
    g.bench_function("sor_k16_all_points", |b| {
        let opts = SorOptions {
            k: 16,
            ..Default::default()
        };
        b.iter(|| statistical_outlier_mask(&index, &opts).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
