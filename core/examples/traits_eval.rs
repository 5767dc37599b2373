//! Evaluation of `traits::measure` over the synthetic set (species × stage
//! × seed, curled leaves, noise and occlusion holes): leaf length and
//! width MAPE of the default method and of the thesis formulas side by side
//! on the same leaves, stem height, stem diameter and plant height MAPE, leaf count — with
//! the TRUE segmentation, and for information with `segment::auto` labels
//! (leaves matched to the truth by `metrics::match_instances`).
//!
//! ```text
//! cargo run --release -p plantscan-core --example traits_eval -- \
//!     [--points 150000] [--seeds 1,2,3] [--stages 0.3,0.8] [--species maize,...]
//!     [--holes 6] [--no-auto] [--verbose] [--geodesic-midrib] [--no-flat]
//!     [--ring-fit] [--no-follow-blade] [--no-pool-joins]
//! ```

mod common;

use std::collections::BTreeMap;
use std::time::Instant;

use plantscan_core::metrics::match_instances;
use plantscan_core::segment::auto::{segment, AutoOptions};
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use plantscan_core::synth::{self, Species, SynthOptions};
use plantscan_core::traits::{measure, PlantTraits, TraitsInput, TraitsOptions};

/// Absolute percentage errors collected for one species and labelling.
#[derive(Default)]
struct Acc {
    len: Vec<f64>,
    len_t: Vec<f64>,
    wid: Vec<f64>,
    wid_t: Vec<f64>,
    chord: Vec<f64>,
    stem: Vec<f64>,
    diam: Vec<f64>,
    height: Vec<f64>,
    count_ok: Vec<bool>,
    leaves_truth: usize,
    leaves_matched: usize,
    // Partial flag vs truth holes: (flagged & holed, flagged, holed).
    tp: usize,
    flagged: usize,
    holed: usize,
    time: Vec<f64>,
}

fn ape(est: Option<f64>, truth: f64) -> Option<f64> {
    est.map(|e| 100.0 * (e - truth).abs() / truth)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Adds the errors of `traits` (leaf ids mapped to truth ids by `map`).
fn score(
    acc: &mut Acc,
    traits: &PlantTraits,
    plant: &synth::SynthPlant,
    map: &BTreeMap<u32, u32>,
    verbose: bool,
) {
    let truth = &plant.truth;
    acc.leaves_truth += truth.leaf_count;
    for l in &traits.leaves {
        let Some(tid) = map.get(&l.id) else { continue };
        let Some(t) = truth.leaf(*tid) else { continue };
        acc.leaves_matched += 1;
        let e = (
            ape(l.length, t.length),
            ape(l.length_thesis, t.length),
            ape(l.width, t.flattened_width),
            ape(l.width_thesis, t.flattened_width),
            ape(l.width_chord, t.chord_width),
        );
        // A leaf without a value counts as 100 % wrong.
        acc.len.push(e.0.unwrap_or(100.0));
        acc.len_t.push(e.1.unwrap_or(100.0));
        acc.wid.push(e.2.unwrap_or(100.0));
        acc.wid_t.push(e.3.unwrap_or(100.0));
        acc.chord.push(e.4.unwrap_or(100.0));
        let holed = t.holes > 0;
        acc.holed += holed as usize;
        acc.flagged += l.partial as usize;
        acc.tp += (holed && l.partial) as usize;
        if verbose {
            println!(
                "    leaf {:>2}->{:>2} n {:>6} L {:>7.3}/{:>7.3} ({:+5.1}% th {:+5.1}%) W {:>6.3}/{:>6.3} ({:+5.1}% th {:+5.1}%) chord {:+5.1}% curl {:>5.1}/{:>5.1} holes {} partial {} cov {:.2} dS {:.2} dA {:.2}",
                l.id,
                tid,
                l.points,
                l.length.unwrap_or(f64::NAN),
                t.length,
                l.length.map_or(f64::NAN, |v| 100.0 * (v / t.length - 1.0)),
                l.length_thesis.map_or(f64::NAN, |v| 100.0 * (v / t.length - 1.0)),
                l.width.unwrap_or(f64::NAN),
                t.flattened_width,
                l.width.map_or(f64::NAN, |v| 100.0 * (v / t.flattened_width - 1.0)),
                l.width_thesis.map_or(f64::NAN, |v| 100.0 * (v / t.flattened_width - 1.0)),
                l.width_chord.map_or(f64::NAN, |v| 100.0 * (v / t.chord_width - 1.0)),
                l.midrib_turn_deg.unwrap_or(f64::NAN),
                t.curl_deg,
                t.holes,
                l.partial,
                l.coverage.unwrap_or(f64::NAN),
                l.stipule.map_or(f64::NAN, |p| {
                    (nalgebra::Point3::from(p) - t.stipule_model).norm() / truth.frame.scale
                }),
                l.apex.map_or(f64::NAN, |p| {
                    (nalgebra::Point3::from(p) - t.apex_model).norm() / truth.frame.scale
                }),
            );
        }
    }
    acc.stem
        .push(ape(traits.plant.stem_height, truth.stem_height).unwrap_or(100.0));
    acc.diam
        .push(ape(traits.plant.stem_diameter, 2.0 * truth.stem.radius_base).unwrap_or(100.0));
    acc.height
        .push(ape(traits.plant.plant_height, truth.plant_height).unwrap_or(100.0));
    acc.count_ok
        .push(traits.plant.leaf_count == truth.leaf_count);
}

fn print_table(title: &str, by: &BTreeMap<Species, Acc>) {
    println!();
    println!("{title}");
    println!(
        "{:<12} {:>6} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8}",
        "species",
        "plants",
        "leaves",
        "L MAPE%",
        "L thes%",
        "W MAPE%",
        "W thes%",
        "chord%",
        "stem%",
        "diam%",
        "height%",
        "count%",
        "time s"
    );
    let mut all = Acc::default();
    let row = |name: &str, a: &Acc| {
        println!(
            "{:<12} {:>6} {:>7} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>7.0} {:>8.3}",
            name,
            a.stem.len(),
            format!("{}/{}", a.leaves_matched, a.leaves_truth),
            mean(&a.len),
            mean(&a.len_t),
            mean(&a.wid),
            mean(&a.wid_t),
            mean(&a.chord),
            mean(&a.stem),
            mean(&a.diam),
            mean(&a.height),
            100.0 * a.count_ok.iter().filter(|&&b| b).count() as f64 / a.count_ok.len().max(1) as f64,
            mean(&a.time),
        );
    };
    for (sp, a) in by {
        row(sp.name(), a);
        all.len.extend(&a.len);
        all.len_t.extend(&a.len_t);
        all.wid.extend(&a.wid);
        all.wid_t.extend(&a.wid_t);
        all.chord.extend(&a.chord);
        all.stem.extend(&a.stem);
        all.diam.extend(&a.diam);
        all.height.extend(&a.height);
        all.count_ok.extend(&a.count_ok);
        all.time.extend(&a.time);
        all.leaves_truth += a.leaves_truth;
        all.leaves_matched += a.leaves_matched;
        all.tp += a.tp;
        all.flagged += a.flagged;
        all.holed += a.holed;
    }
    row("all", &all);
    println!(
        "partial flag vs truth holes: {} leaves with holes, {} flagged, {} both (recall {:.0}%, precision {:.0}%)",
        all.holed,
        all.flagged,
        all.tp,
        100.0 * all.tp as f64 / all.holed.max(1) as f64,
        100.0 * all.tp as f64 / all.flagged.max(1) as f64
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = common::Args::from_env();
    let common::SetArgs {
        points,
        seeds,
        stages,
        species,
        holes,
    } = common::SetArgs::parse(&args);
    let auto = !args.has("--no-auto");
    let verbose = args.has("--verbose");
    let mut opts = TraitsOptions::default();
    if args.has("--geodesic-midrib") {
        opts.midrib = plantscan_core::traits::Midrib::Geodesic;
    }
    if args.has("--no-flat") {
        opts.flat_midrib = false;
    }
    if args.has("--no-follow-blade") {
        opts.attach_follow_blade = false;
    }
    if args.has("--no-pool-joins") {
        opts.attach_pool_joins = false;
    }
    if args.has("--ring-fit") {
        opts.stem_ring_fit = true;
    }
    println!(
        "synthetic set: {} species × stages {:?} × seeds {:?}, {} points, {} holes, default noise; TraitsOptions::default()",
        species.len(),
        stages,
        seeds,
        points,
        holes
    );
    let mut by_true: BTreeMap<Species, Acc> = BTreeMap::new();
    let mut by_auto: BTreeMap<Species, Acc> = BTreeMap::new();
    for &sp in &species {
        for &stage in &stages {
            for &seed in &seeds {
                let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
                o.target_points = Some(points);
                o.holes = holes;
                o.ground = false;
                let plant = synth::generate(&o)?;
                let truth = &plant.truth;
                let up = truth.frame.up;
                let scale = Some(1.0 / truth.frame.scale);
                // TRUE segmentation (background/outliers → none).
                let organ: Vec<u8> = plant
                    .organ
                    .iter()
                    .map(|&o| match o {
                        synth::ORGAN_STEM => ORGAN_STEM,
                        synth::ORGAN_LEAF => ORGAN_LEAF,
                        _ => ORGAN_NONE,
                    })
                    .collect();
                let mut input = TraitsInput::new(&plant.cloud.positions, &organ, &plant.leaf, up);
                input.scale_cm_per_unit = scale;
                let t = Instant::now();
                let tr = measure(&input, &opts)?;
                let dt = t.elapsed().as_secs_f64();
                let acc = by_true.entry(sp).or_default();
                acc.time.push(dt);
                println!(
                    "{:<12} stage {:.1} seed {} pts {:>7} leaves {:>2} stem {:>7.3}/{:>7.3} cm diam {:>6.3}/{:>6.3} cm height {:>7.3}/{:>7.3} cm  {:.3} s",
                    sp.name(),
                    stage,
                    seed,
                    plant.cloud.len(),
                    tr.plant.leaf_count,
                    tr.plant.stem_height.unwrap_or(f64::NAN),
                    truth.stem_height,
                    tr.plant.stem_diameter.unwrap_or(f64::NAN),
                    2.0 * truth.stem.radius_base,
                    tr.plant.plant_height.unwrap_or(f64::NAN),
                    truth.plant_height,
                    dt
                );
                let ids: BTreeMap<u32, u32> = tr.leaves.iter().map(|l| (l.id, l.id)).collect();
                score(acc, &tr, &plant, &ids, verbose);

                if auto {
                    let seg = segment(&plant.cloud, &AutoOptions::default())?;
                    let est_up = nalgebra::Vector3::new(
                        seg.parameters["up_x"],
                        seg.parameters["up_y"],
                        seg.parameters["up_z"],
                    );
                    let mut input =
                        TraitsInput::new(&plant.cloud.positions, &seg.organ, &seg.leaf, est_up);
                    input.scale_cm_per_unit = scale;
                    input.leaf_info = Some(&seg.leaves);
                    let t = Instant::now();
                    let ta = measure(&input, &opts)?;
                    let dt = t.elapsed().as_secs_f64();
                    let (tl, pl): (Vec<i64>, Vec<i64>) = (0..plant.cloud.len())
                        .filter(|&i| {
                            plant.organ[i] == synth::ORGAN_STEM
                                || plant.organ[i] == synth::ORGAN_LEAF
                        })
                        .map(|i| {
                            (
                                if plant.organ[i] == synth::ORGAN_LEAF {
                                    plant.leaf[i] as i64
                                } else {
                                    0
                                },
                                if seg.organ[i] == ORGAN_LEAF {
                                    seg.leaf[i] as i64
                                } else {
                                    0
                                },
                            )
                        })
                        .unzip();
                    let m = match_instances(&tl, &pl, Some(0));
                    let map: BTreeMap<u32, u32> = m
                        .matches
                        .iter()
                        .filter(|x| x.iou >= 0.5)
                        .filter_map(|x| Some((x.pred? as u32, x.truth as u32)))
                        .collect();
                    let acc = by_auto.entry(sp).or_default();
                    acc.time.push(dt);
                    if verbose {
                        println!(
                            "  auto: {} leaves, stem {:.3} cm",
                            ta.plant.leaf_count,
                            ta.plant.stem_height.unwrap_or(f64::NAN)
                        );
                    }
                    score(acc, &ta, &plant, &map, verbose);
                }
            }
        }
    }
    print_table(
        "TRUE segmentation (synth labels); MAPE over all truth leaves, default vs thesis on the same leaves",
        &by_true,
    );
    if auto {
        print_table(
            "segment::auto labels, leaves matched to truth (IoU ≥ 0.5); for information",
            &by_auto,
        );
    }
    Ok(())
}
