//! Synthetic plants as the integration tests use them: plant only (no
//! ground), a given density and number of occlusion holes.

use plantscan_core::synth::{self, Similarity, Species, SynthOptions, SynthPlant};

/// The evaluation set's density (`seg_eval_auto`, `traits_eval`).
pub const EVAL_POINTS: usize = 150_000;
/// The evaluation set's occlusion holes per plant.
pub const EVAL_HOLES: usize = 6;

/// A plant-only synthetic plant of about `points` points with `holes`
/// occlusion holes, optionally moved by `transform`.
pub fn synth_plant(
    sp: Species,
    stage: f64,
    seed: u64,
    points: usize,
    holes: usize,
    transform: Option<Similarity>,
) -> SynthPlant {
    let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
    o.target_points = Some(points);
    o.ground = false;
    o.holes = holes;
    o.transform = transform;
    synth::generate(&o).unwrap()
}

/// A plant of the evaluation set (its density and holes, no transform).
pub fn eval_plant(sp: Species, stage: f64, seed: u64) -> SynthPlant {
    synth_plant(sp, stage, seed, EVAL_POINTS, EVAL_HOLES, None)
}
