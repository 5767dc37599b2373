//! `traits::measure` on 400 000-point synthetic plants (mature tomato and
//! maize, true segmentation, 6 holes). Budget: `plantscan measure` (clean +
//! segment + traits) under 10 s, so traits should take well under a few
//! seconds.

use criterion::{criterion_group, criterion_main, Criterion};
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use plantscan_core::synth::{self, Species, SynthOptions};
use plantscan_core::traits::{measure, TraitsInput, TraitsOptions};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("traits_400k");
    g.sample_size(10);
    for sp in [Species::Tomato, Species::Maize] {
        let mut o = SynthOptions::preset(sp, 0.8).with_seed(1);
        o.target_points = Some(400_000);
        o.ground = false;
        o.holes = 6;
        let plant = synth::generate(&o).expect("synthetic plant");
        let organ: Vec<u8> = plant
            .organ
            .iter()
            .map(|&o| match o {
                synth::ORGAN_STEM => ORGAN_STEM,
                synth::ORGAN_LEAF => ORGAN_LEAF,
                _ => ORGAN_NONE,
            })
            .collect();
        let opts = TraitsOptions::default();
        g.bench_function(sp.to_string(), |b| {
            b.iter(|| {
                let input = TraitsInput::new(
                    black_box(&plant.cloud.positions),
                    &organ,
                    &plant.leaf,
                    plant.truth.frame.up,
                );
                measure(&input, &opts).expect("traits")
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
