//! Synthetic-plant generation benchmarks: 100k- and 1M-point plants.

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::synth::{generate, Species, SynthOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("synth");
    g.sample_size(10);
    for (sp, n) in [
        (Species::Maize, 100_000),
        (Species::Lettuce, 100_000),
        (Species::Maize, 1_000_000),
        (Species::Cauliflower, 1_000_000),
    ] {
        let mut o = SynthOptions::preset(sp, 1.0);
        o.target_points = Some(n);
        o.holes = 10;
        o.outliers = 0.01;
        g.bench_function(format!("{sp}_{}k", n / 1000), |b| {
            b.iter(|| generate(black_box(&o)).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
