//! Evaluation of `segment::auto` over the synthetic set: species × stage ×
//! seed, printing ARI over plant points, leaf count vs truth, organ accuracy
//! and time, then a per-species summary.
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_eval_auto -- \
//!     [--points 150000] [--seeds 1,2,3] [--stages 0.3,0.8] [--species maize,...]
//!     [--holes 6] [--frame none|random|yup|small|large] [--clean]
//!     [--dump DIR] [--window BINS]
//! ```
//!
//! `--dump DIR` writes `DIR/<species>-<stage>-<seed>.csv` (x, y, z, true
//! organ, true leaf, predicted organ, predicted leaf) for viewing.

mod common;

use std::collections::BTreeMap;
use std::time::Instant;

use plantscan_core::clean::{clean, CleanOptions};
use plantscan_core::metrics::adjusted_rand_index;
use plantscan_core::segment::auto::{segment, AutoOptions};
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_STEM};
use plantscan_core::synth::{self, Similarity, Species, SynthOptions};

/// One evaluated plant.
struct Row {
    species: Species,
    ari: f64,
    count_ok: bool,
    organ_acc: f64,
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
    let frame = args.get("--frame").unwrap_or_else(|| "none".into());
    let with_clean = args.has("--clean");
    let verbose = args.has("--verbose");
    let give_up = args.has("--give-up");
    println!(
        "{:<12} {:>5} {:>4} {:>8} {:>6} {:>6} {:>7} {:>8} {:>7} {:>6}",
        "species", "stage", "seed", "points", "leaves", "truth", "ARI", "organ%", "time s", "up°"
    );
    let mut rows = Vec::new();
    for &sp in &species {
        for &stage in &stages {
            for &seed in &seeds {
                let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
                o.target_points = Some(points);
                o.holes = holes;
                o.ground = with_clean;
                o.outliers = if with_clean { 0.01 } else { 0.0 };
                o.transform = match frame.as_str() {
                    "random" => Some(Similarity::random(seed)),
                    "yup" => Some(Similarity::y_up()),
                    "small" => Some(Similarity::scaled(0.01)),
                    "large" => Some(Similarity::scaled(100.0)),
                    _ => None,
                };
                let plant = synth::generate(&o)?;
                let (cloud, t_organ, t_leaf) = if with_clean {
                    let c = clean(&plant.cloud, &CleanOptions::default())?;
                    let idx = &c.kept;
                    (
                        c.cloud.clone(),
                        idx.iter().map(|&i| plant.organ[i]).collect::<Vec<u8>>(),
                        idx.iter().map(|&i| plant.leaf[i]).collect::<Vec<u32>>(),
                    )
                } else {
                    (plant.cloud.clone(), plant.organ.clone(), plant.leaf.clone())
                };
                let t = Instant::now();
                let mut ao = AutoOptions::default();
                args.set("--bin", &mut ao.bin_width);
                args.set("--window", &mut ao.bin_window);
                args.set("--apex", &mut ao.apex_max);
                args.set("--crumb", &mut ao.min_leaf_fraction);
                args.set("--split", &mut ao.split_ratio);
                args.set("--resplit", &mut ao.resplit_angle);
                if give_up {
                    ao.up = Some(plant.truth.frame.up);
                }
                let seg = segment(&cloud, &ao)?;
                let est_up = nalgebra::Vector3::new(
                    seg.parameters["up_x"],
                    seg.parameters["up_y"],
                    seg.parameters["up_z"],
                );
                let up_err = est_up
                    .dot(&plant.truth.frame.up)
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees();
                let dt = t.elapsed().as_secs_f64();
                let mut truth = Vec::new();
                let mut pred = Vec::new();
                let mut organ_ok = 0usize;
                for i in 0..cloud.len() {
                    let to = t_organ[i];
                    if to != 1 && to != 2 {
                        continue;
                    }
                    truth.push(if to == 2 { t_leaf[i] as i64 } else { 0 });
                    pred.push(match seg.organ[i] {
                        ORGAN_LEAF => seg.leaf[i] as i64,
                        ORGAN_STEM => 0,
                        _ => -1,
                    });
                    if seg.organ[i] == to {
                        organ_ok += 1;
                    }
                }
                let ari = adjusted_rand_index(&truth, &pred);
                let organ_acc = organ_ok as f64 / truth.len().max(1) as f64;
                let tc = plant.truth.leaf_count;
                println!(
                    "{:<12} {:>5.2} {:>4} {:>8} {:>6} {:>6} {:>7.4} {:>8.2} {:>7.2} {:>6.1}",
                    sp.to_string(),
                    stage,
                    seed,
                    cloud.len(),
                    seg.leaf_count(),
                    tc,
                    ari,
                    100.0 * organ_acc,
                    dt,
                    up_err
                );
                if let Some(dir) = args.get("--dump") {
                    use std::io::Write;
                    std::fs::create_dir_all(&dir)?;
                    let f = std::fs::File::create(format!("{dir}/{sp}-{stage}-{seed}.csv"))?;
                    let mut w = std::io::BufWriter::new(f);
                    writeln!(w, "x,y,z,t_organ,t_leaf,organ,leaf")?;
                    for i in 0..cloud.len() {
                        let p = cloud.positions[i];
                        writeln!(
                            w,
                            "{},{},{},{},{},{},{}",
                            p.x, p.y, p.z, t_organ[i], t_leaf[i], seg.organ[i], seg.leaf[i]
                        )?;
                    }
                }
                if verbose {
                    // Where the loss is: ARI with the organ errors fixed
                    // (stem points called leaf back to stem, leaf points
                    // called stem to their truth leaf's majority label),
                    // and with the leaf instances fixed (leaf points called
                    // leaf get their true leaf).
                    let mut major: BTreeMap<i64, BTreeMap<i64, usize>> = BTreeMap::new();
                    for (t, p) in truth.iter().zip(&pred) {
                        if *t > 0 && *p > 0 {
                            *major.entry(*t).or_default().entry(*p).or_insert(0) += 1;
                        }
                    }
                    let maj = |t: i64| {
                        major
                            .get(&t)
                            .and_then(|m| m.iter().max_by_key(|(_, &c)| c).map(|(p, _)| *p))
                            .unwrap_or(1_000_000 + t)
                    };
                    let fix_organ: Vec<i64> = truth
                        .iter()
                        .zip(&pred)
                        .map(|(&t, &p)| match (t > 0, p > 0) {
                            (false, _) => 0,
                            (true, true) => p,
                            (true, false) => maj(t),
                        })
                        .collect();
                    let fix_inst: Vec<i64> = truth
                        .iter()
                        .zip(&pred)
                        .map(|(&t, &p)| if t > 0 && p > 0 { t } else { p })
                        .collect();
                    println!(
                        "   ARI organ-fixed {:.4} instance-fixed {:.4}",
                        adjusted_rand_index(&truth, &fix_organ),
                        adjusted_rand_index(&truth, &fix_inst)
                    );
                    // Per (truth, predicted) cell: count and the range of
                    // heights (5th–95th percentile, % of the plant's height).
                    let up = plant.truth.frame.up;
                    let hs: Vec<f64> = (0..cloud.len())
                        .filter(|&i| t_organ[i] == 1 || t_organ[i] == 2)
                        .map(|i| cloud.positions[i].coords.dot(&up))
                        .collect();
                    let (h0, h1) = hs
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                            (a.min(x), b.max(x))
                        });
                    let mut cont: BTreeMap<i64, BTreeMap<i64, Vec<f64>>> = BTreeMap::new();
                    for ((t, p), h) in truth.iter().zip(&pred).zip(&hs) {
                        cont.entry(*t)
                            .or_default()
                            .entry(*p)
                            .or_default()
                            .push(100.0 * (h - h0) / (h1 - h0).max(1e-12));
                    }
                    for (t, ps) in &mut cont {
                        let tot: usize = ps.values().map(Vec::len).sum();
                        let parts: Vec<String> = ps
                            .iter_mut()
                            .filter(|(_, c)| c.len() * 50 >= tot)
                            .map(|(p, c)| {
                                c.sort_by(f64::total_cmp);
                                let q = |f: f64| c[((c.len() - 1) as f64 * f) as usize];
                                format!(
                                    "{p}:{:.0}%[h{:.0}-{:.0}]",
                                    100.0 * c.len() as f64 / tot as f64,
                                    q(0.05),
                                    q(0.95)
                                )
                            })
                            .collect();
                        println!("   truth {t:>3} ({tot:>6}) -> {}", parts.join(" "));
                    }
                    println!("   params {:?}", seg.parameters);
                    println!("   timings {:?}", seg.timings);
                    for note in &seg.notes {
                        println!("   note: {note}");
                    }
                }
                rows.push(Row {
                    species: sp,
                    ari,
                    count_ok: seg.leaf_count() == tc,
                    organ_acc,
                });
            }
        }
    }
    println!();
    println!(
        "{:<12} {:>4} {:>9} {:>9} {:>10} {:>9}",
        "species", "n", "mean ARI", "min ARI", "count ok%", "organ%"
    );
    let mut by: BTreeMap<String, Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        by.entry(r.species.to_string()).or_default().push(r);
    }
    for (sp, rs) in &by {
        let n = rs.len() as f64;
        println!(
            "{:<12} {:>4} {:>9.4} {:>9.4} {:>10.1} {:>9.2}",
            sp,
            rs.len(),
            rs.iter().map(|r| r.ari).sum::<f64>() / n,
            rs.iter().map(|r| r.ari).fold(1.0, f64::min),
            100.0 * rs.iter().filter(|r| r.count_ok).count() as f64 / n,
            100.0 * rs.iter().map(|r| r.organ_acc).sum::<f64>() / n
        );
    }
    Ok(())
}
