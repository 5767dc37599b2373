//! `segment::auto` on 400 000-point synthetic plants (mature tomato and
//! maize, up axis estimated). Target: under 5 s each on two cores.

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::segment::auto::{segment, AutoOptions};
use plantscan_core::synth::{self, Species, SynthOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("segment_auto_400k");
    g.sample_size(10);
    for sp in [Species::Tomato, Species::Maize] {
        let mut o = SynthOptions::preset(sp, 0.8).with_seed(1);
        o.target_points = Some(400_000);
        o.ground = false;
        o.holes = 6;
        let plant = synth::generate(&o).expect("synthetic plant");
        let opts = AutoOptions::default();
        g.bench_function(sp.to_string(), |b| {
            b.iter(|| segment(black_box(&plant.cloud), &opts).expect("segmentation"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
