//! Screened Poisson at depth 8 on a 100 000-point oriented leaf set
//! (synthetic tomato leaves; normals estimated once outside the loop), and
//! the normal estimation itself. Target: reconstruct < 2 s on 2 cores.

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::mesh::{estimate_normals, reconstruct, NormalOptions, PoissonOptions};
use plantscan_core::synth::{self, Species, SynthOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut so = SynthOptions::preset(Species::Tomato, 0.8);
    so.seed = 5;
    so.ground = false;
    so.target_points = Some(125_000);
    let p = synth::generate(&so).expect("synthetic plant");
    let mut pts: Vec<_> = (0..p.leaf.len())
        .filter(|&i| p.leaf[i] >= 1)
        .map(|i| p.cloud.positions[i])
        .collect();
    pts.truncate(100_000);
    let oc = estimate_normals(&pts, &NormalOptions::default()).expect("normals");
    let mut g = c.benchmark_group("mesh_100k");
    g.sample_size(10);
    g.bench_function("poisson_depth8", |b| {
        b.iter(|| black_box(reconstruct(&oc, &PoissonOptions::default()).expect("poisson")))
    });
    g.bench_function("normals_k12", |b| {
        b.iter(|| black_box(estimate_normals(&pts, &NormalOptions::default()).expect("normals")))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
