//! Leaf-area evaluation over the synthetic set: per-leaf MAPE against the
//! one-sided blade area of the truth (`LeafTruth::area`, holes included)
//! for plantscan (trimmed screened Poisson), the untrimmed Poisson surface
//! (= thesis style: triangle area of a closed Poisson mesh) and the
//! local-Delaunay cross-check, on the TRUE leaf labels.
//!
//! ```text
//! cargo run --release -p plantscan-core --example area_eval -- \
//!     [--points 100000] [--seeds 1,2] [--species maize,tomato,...]
//!     [--holes 4] [--noise 0.05] [--curl 1.0] [--verbose]
//!     [--spn S] [--alpha A] [--coh C] [--nc N] [--trim T] [--cell C] [--gap DEG] [--encr R] [--tilt DEG]   (option overrides)
//! ```

mod common;

use std::time::Instant;

use plantscan_core::mesh::{leaf_areas, AreaOptions};
use plantscan_core::synth::{self, Species, SynthOptions};

fn mape(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        100.0 * v.iter().sum::<f64>() / v.len() as f64
    }
}

fn main() {
    let args = common::Args::from_env();
    let points: usize = args.parse_or("--points", 100_000);
    let seeds: Vec<u64> = args.list_or("--seeds", vec![1, 2]);
    let species: Vec<Species> = args.list_or("--species", Species::ALL.to_vec());
    let holes: usize = args.parse_or("--holes", 4);
    let noise: f64 = args.parse_or("--noise", 0.05);
    let curl: f64 = args.parse_or("--curl", 1.0);
    let verbose = args.has("--verbose");
    let mut opts = AreaOptions::default();
    // Overrides for experiments (defaults = the library's).
    args.set("--spn", &mut opts.poisson.samples_per_node);
    args.set("--alpha", &mut opts.poisson.point_weight);
    args.set("--coh", &mut opts.poisson.fine_coherence);
    args.set("--nc", &mut opts.poisson.noise_cells);
    args.set("--trim", &mut opts.trim.threshold);
    args.set("--gap", &mut opts.enclosed_gap_deg);
    args.set("--encr", &mut opts.enclosed_radius);
    args.set("--tilt", &mut opts.enclosed_max_tilt_deg);
    args.set("--cell", &mut opts.cell_spacing);
    println!(
        "area_eval: {points} points/plant, seeds {seeds:?}, holes {holes}, noise {noise} cm, curl {curl}"
    );
    println!(
        "{:<12} {:>6} {:>9} {:>11} {:>9} {:>9} {:>8} {:>7}",
        "species", "leaves", "trimmed%", "untrimmed%", "check%", "flagged", "null", "time_s"
    );
    let (mut all_t, mut all_u, mut all_c) = (Vec::new(), Vec::new(), Vec::new());
    for sp in &species {
        let (mut et, mut eu, mut ec) = (Vec::new(), Vec::new(), Vec::new());
        let (mut flagged, mut nulls, mut nleaves) = (0, 0, 0);
        let mut time = 0.0;
        for &seed in &seeds {
            let mut so = SynthOptions::preset(*sp, 0.7);
            so.seed = seed;
            so.target_points = Some(points);
            so.holes = holes;
            so.noise = noise;
            so.curl = curl;
            so.ground = false;
            let plant = synth::generate(&so).expect("synth");
            let up = plant.truth.frame.up;
            let t = Instant::now();
            let res = leaf_areas(&plant.cloud.positions, &plant.leaf, up, &opts).expect("areas");
            time += t.elapsed().as_secs_f64();
            for la in &res {
                let Some(tr) = plant.truth.leaves.iter().find(|l| l.id == la.id) else {
                    continue;
                };
                nleaves += 1;
                let truth = plant.truth.frame.area_to_model(tr.area);
                match la.area {
                    Some(a) => et.push((a - truth).abs() / truth),
                    None => nulls += 1,
                }
                if let Some(a) = la.untrimmed {
                    eu.push((a - truth).abs() / truth);
                }
                if let Some(a) = la.check {
                    ec.push((a - truth).abs() / truth);
                }
                if la.disagree {
                    flagged += 1;
                }
                if verbose {
                    println!(
                        "  {sp:?} seed {seed} leaf {:>2}: {:>5} pts depth {:?} truth {:>9.3} trimmed {:>9.3} untrimmed {:>9.3} check {:>9.3} {}",
                        la.id,
                        la.points,
                        la.depth,
                        truth,
                        la.area.unwrap_or(f64::NAN),
                        la.untrimmed.unwrap_or(f64::NAN),
                        la.check.unwrap_or(f64::NAN),
                        la.reason.clone().unwrap_or_default()
                    );
                }
            }
        }
        println!(
            "{:<12} {:>6} {:>9.2} {:>11.2} {:>9.2} {:>9} {:>8} {:>7.2}",
            format!("{sp:?}"),
            nleaves,
            mape(&et),
            mape(&eu),
            mape(&ec),
            flagged,
            nulls,
            time
        );
        all_t.extend(et);
        all_u.extend(eu);
        all_c.extend(ec);
    }
    println!(
        "{:<12} {:>6} {:>9.2} {:>11.2} {:>9.2}",
        "all",
        all_t.len(),
        mape(&all_t),
        mape(&all_u),
        mape(&all_c)
    );
}
