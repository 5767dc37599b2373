//! Renderer benchmarks: scene set-up and one 640×480 view (3×3 samples per
//! pixel) of a potted tomato; images/s = 1 / the view time per thread.

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::synth::render::{RenderOptions, Renderer};
use plantscan_core::synth::{Species, SynthOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("render");
    g.sample_size(10);
    let mut plant = SynthOptions::preset(Species::Tomato, 0.6).with_seed(1);
    plant.pot = true;
    let opts = RenderOptions {
        images: 24,
        rings: 2,
        ..RenderOptions::default()
    };
    g.bench_function("scene_tomato_pot", |b| {
        b.iter(|| Renderer::new(black_box(&plant), &opts).unwrap())
    });
    let r = Renderer::new(&plant, &opts).unwrap();
    // One thread per view, as `write_rendering` runs them.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    g.bench_function("view_640x480_ss3_1thread", |b| {
        b.iter(|| pool.install(|| r.render_view(black_box(5)).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
