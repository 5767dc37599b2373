//! The thesis-baseline column of the segmentation report: mean ARI over
//! plant points per species for Euclidean region growing with the automatic
//! radius, with the per-plant best radius (ARI oracle), DBSCAN (automatic
//! eps), and k-means (silhouette k; and the oracle k = true organ count).
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_eval            # the table
//! cargo run --release -p plantscan-core --example seg_eval -- --study # + rule study
//! cargo run --release -p plantscan-core --example seg_eval -- --points 150000 --holes 6
//! ```
//!
//! Plants: 5 species × stages 0.3 and 0.8 × seeds 1–3, synthetic preset
//! defaults (10 points/cm², noise σ = 0.05 cm), no ground (a cleaned plant).
//! `--points N --holes H` give the table on the set of `seg_eval_auto`
//! (N points per plant, H occlusion holes), so the thesis baseline stands
//! beside `auto` on the same plants.
//! `--study` adds two harder variants (3× denser; 2× noisier) and compares
//! the candidate automatic-radius and automatic-eps rules.

use plantscan_core::metrics::adjusted_rand_index;
use plantscan_core::segment::auto;
use plantscan_core::segment::euclidean::NOISE;
use plantscan_core::segment::radius::{self, cluster_labels, plant_ari, truth_labels};
use plantscan_core::segment::{dbscan, euclidean, kmeans};
use plantscan_core::spatial::SpatialIndex;
use plantscan_core::synth::{self, Species, SynthOptions};

const SPECIES: [Species; 5] = [
    Species::Chilli,
    Species::Tomato,
    Species::Maize,
    Species::Lettuce,
    Species::Cauliflower,
];

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Methods of the main table.
const METHODS: [&str; 8] = [
    "auto",
    "auto-up-known",
    "euclidean-auto",
    "euclidean-best-r",
    "dbscan-auto",
    "dbscan-best-eps",
    "kmeans-auto",
    "kmeans-true-k",
];

fn evaluate(p: &synth::SynthPlant) -> Vec<f64> {
    let pts = &p.cloud.positions;
    let truth = truth_labels(&p.organ, &p.leaf);
    let index = SpatialIndex::new(pts);
    let eu = euclidean::segment_with_index(pts, &index, &euclidean::EuclideanOptions::default())
        .unwrap();
    let r_auto = eu.parameters["radius"];
    let s = radius::median_spacing(&index);
    let mut cands = radius::log_space(1.2 * s, 6.0 * s, 50);
    cands.push(r_auto);
    let best = radius::best_radius_by_ari(pts, &truth, &cands).unwrap();
    let db = dbscan::segment_with_index(pts, &index, &dbscan::DbscanOptions::default()).unwrap();
    let db_best = radius::log_space(1.2 * s, 8.0 * s, 40)
        .into_iter()
        .map(|e| {
            let c = dbscan::cluster(pts, &index, e, dbscan::DEFAULT_MIN_PTS);
            adjusted_rand_index(&truth, &cluster_labels(&c.labels))
        })
        .fold(f64::NEG_INFINITY, f64::max);
    let km = kmeans::segment(pts, &kmeans::KmeansOptions::default()).unwrap();
    let k_true = p.truth.leaf_count + 1;
    let km_true = kmeans::segment(pts, &kmeans::KmeansOptions::with_k(k_true)).unwrap();
    let au = auto::segment(&p.cloud, &auto::AutoOptions::default()).unwrap();
    let au_known = auto::segment(
        &p.cloud,
        &auto::AutoOptions {
            up: Some(p.truth.frame.up),
            ..Default::default()
        },
    )
    .unwrap();
    vec![
        plant_ari(&au, &p.organ, &p.leaf).unwrap(),
        plant_ari(&au_known, &p.organ, &p.leaf).unwrap(),
        plant_ari(&eu, &p.organ, &p.leaf).unwrap(),
        best.ari,
        plant_ari(&db, &p.organ, &p.leaf).unwrap(),
        db_best,
        plant_ari(&km, &p.organ, &p.leaf).unwrap(),
        plant_ari(&km_true, &p.organ, &p.leaf).unwrap(),
    ]
}

/// What the plants of a run differ in from the preset.
#[derive(Clone, Copy, Default)]
struct Set {
    /// Points per plant (`SynthOptions::target_points`); preset density if `None`.
    points: Option<usize>,
    /// Occlusion holes; the preset's if `None`.
    holes: Option<usize>,
}

fn plant(
    sp: Species,
    stage: f64,
    seed: u64,
    density: f64,
    noise: f64,
    set: Set,
) -> synth::SynthPlant {
    let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
    o.ground = false;
    o.density = density;
    o.noise = noise;
    o.target_points = set.points;
    if let Some(h) = set.holes {
        o.holes = h;
    }
    synth::generate(&o).unwrap()
}

fn table(set: Set) {
    println!(
        "| species | plants | points (mean) | {} |",
        METHODS.join(" | ")
    );
    println!("|---|---|---|{}", "---|".repeat(METHODS.len()));
    let mut all: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
    for sp in SPECIES {
        let mut per: Vec<Vec<f64>> = vec![Vec::new(); METHODS.len()];
        let mut npts = Vec::new();
        for stage in [0.3, 0.8] {
            for seed in 1..=3 {
                let p = plant(sp, stage, seed, 10.0, 0.05, set);
                npts.push(p.cloud.len() as f64);
                for (m, a) in evaluate(&p).into_iter().enumerate() {
                    per[m].push(a);
                    all[m].push(a);
                }
            }
        }
        let cells: Vec<String> = per.iter().map(|v| format!("{:.3}", mean(v))).collect();
        println!(
            "| {sp:?} | {} | {:.0} | {} |",
            npts.len(),
            mean(&npts),
            cells.join(" | ")
        );
    }
    let cells: Vec<String> = all.iter().map(|v| format!("**{:.3}**", mean(v))).collect();
    println!("| **all** | {} | | {} |", all[0].len(), cells.join(" | "));
}

/// Candidate automatic-radius rules, evaluated on a log-spaced sweep.
fn study() {
    let mults = radius::log_space(1.2, 6.0, 50);
    let fixed = [2.2, 2.4, 2.6, 2.8, 3.0];
    let noise_f = [0.03, 0.05, 0.08];
    let mut rules: Vec<String> = vec![
        "oracle (best of sweep)".into(),
        "auto_radius (bisection)".into(),
    ];
    rules.extend(fixed.iter().map(|m| format!("fixed {m} x spacing")));
    rules.extend(
        noise_f
            .iter()
            .map(|f| format!("smallest with noise <= {}%", f * 100.0)),
    );
    rules.push("widest cluster-count plateau (>= 2 clusters)".into());
    rules.push("knee of cluster count vs radius".into());
    let eps_q = [0.6, 0.7, 0.8, 0.9];
    let mut eps_rules: Vec<String> = vec!["oracle (best of sweep)".into()];
    eps_rules.extend(eps_q.iter().map(|q| format!("{}% core points", q * 100.0)));
    eps_rules.push("knee (Kneedle) of k-distance".into());
    let variants = [
        ("default", 10.0, 0.05),
        ("3x denser", 30.0, 0.05),
        ("2x noisier", 10.0, 0.1),
    ];
    let mut res = vec![vec![Vec::new(); variants.len()]; rules.len()];
    let mut eres = vec![vec![Vec::new(); variants.len()]; eps_rules.len()];
    for (vi, &(_, density, noise)) in variants.iter().enumerate() {
        for sp in SPECIES {
            for stage in [0.3, 0.8] {
                for seed in 1..=3 {
                    let p = plant(sp, stage, seed, density, noise, Set::default());
                    let pts = &p.cloud.positions;
                    let truth = truth_labels(&p.organ, &p.leaf);
                    let index = SpatialIndex::new(pts);
                    let s = radius::median_spacing(&index);
                    let n = index.indexed_len() as f64;
                    // Sweep: ARI, clusters >= 10, noise fraction.
                    let sweep: Vec<(f64, usize, f64)> = mults
                        .iter()
                        .map(|m| {
                            let c = index.components(m * s);
                            let keep = c.sizes.iter().take_while(|&&z| z >= 10).count() as u32;
                            let lab: Vec<u32> = c
                                .labels
                                .iter()
                                .map(|&l| if l >= keep { NOISE } else { l })
                                .collect();
                            let kept: usize = c.sizes[..keep as usize].iter().sum();
                            let a = adjusted_rand_index(&truth, &cluster_labels(&lab));
                            (a, keep as usize, 1.0 - kept as f64 / n)
                        })
                        .collect();
                    let at = |m: f64| {
                        let i = (0..mults.len())
                            .min_by(|&a, &b| (mults[a] - m).abs().total_cmp(&(mults[b] - m).abs()))
                            .unwrap();
                        sweep[i].0
                    };
                    let mut vals =
                        vec![sweep.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max)];
                    let eu = euclidean::segment_with_index(
                        pts,
                        &index,
                        &euclidean::EuclideanOptions::default(),
                    )
                    .unwrap();
                    vals.push(plant_ari(&eu, &p.organ, &p.leaf).unwrap());
                    vals.extend(fixed.iter().map(|&m| at(m)));
                    for f in noise_f {
                        let i = sweep
                            .iter()
                            .position(|x| x.2 <= f)
                            .unwrap_or(mults.len() - 1);
                        vals.push(sweep[i].0);
                    }
                    // Widest plateau of equal cluster count (>= 2).
                    let (mut best, mut bi, mut i) = (0usize, 0usize, 0usize);
                    while i < sweep.len() {
                        let mut j = i;
                        while j + 1 < sweep.len() && sweep[j + 1].1 == sweep[i].1 {
                            j += 1;
                        }
                        if sweep[i].1 >= 2 && j - i + 1 > best {
                            best = j - i + 1;
                            bi = (i + j) / 2;
                        }
                        i = j + 1;
                    }
                    vals.push(sweep[bi].0);
                    // Knee of log(count) vs log(radius) after the peak count.
                    let pk = (0..sweep.len()).max_by_key(|&i| sweep[i].1).unwrap();
                    let xs: Vec<f64> = mults[pk..].iter().map(|m| m.ln()).collect();
                    let ys: Vec<f64> = sweep[pk..]
                        .iter()
                        .map(|x| (x.1.max(1) as f64).ln())
                        .collect();
                    let (x0, y0, x1, y1) = (xs[0], ys[0], *xs.last().unwrap(), *ys.last().unwrap());
                    let knee = (0..xs.len())
                        .max_by(|&a, &b| {
                            let d = |k: usize| {
                                ((y1 - y0) * xs[k] - (x1 - x0) * ys[k] + x1 * y0 - y1 * x0).abs()
                            };
                            d(a).total_cmp(&d(b))
                        })
                        .unwrap();
                    vals.push(sweep[pk + knee].0);
                    for (r, v) in vals.into_iter().enumerate() {
                        res[r][vi].push(v);
                    }
                    // DBSCAN eps rules (min_pts = 10).
                    let mp = dbscan::DEFAULT_MIN_PTS;
                    let kd = dbscan::k_distances(&index, mp - 1, 20_000);
                    let ari_eps = |e: f64| {
                        let c = dbscan::cluster(pts, &index, e, mp);
                        adjusted_rand_index(&truth, &cluster_labels(&c.labels))
                    };
                    let mut ev = vec![radius::log_space(1.2 * s, 8.0 * s, 40)
                        .into_iter()
                        .map(ari_eps)
                        .fold(f64::NEG_INFINITY, f64::max)];
                    for q in eps_q {
                        ev.push(ari_eps(kd[((kd.len() - 1) as f64 * q).round() as usize]));
                    }
                    ev.push(ari_eps(dbscan::knee(&kd).unwrap_or(s)));
                    for (r, v) in ev.into_iter().enumerate() {
                        eres[r][vi].push(v);
                    }
                }
            }
        }
    }
    let header: Vec<&str> = variants.iter().map(|v| v.0).collect();
    println!("\nAutomatic radius rules (Euclidean, min_points 10): mean ARI over plant points, 30 plants per column\n");
    println!("| rule | {} | all |", header.join(" | "));
    println!("|---|{}---|", "---|".repeat(variants.len()));
    for (r, name) in rules.iter().enumerate() {
        let cols: Vec<String> = res[r].iter().map(|v| format!("{:.3}", mean(v))).collect();
        let all: Vec<f64> = res[r].iter().flatten().copied().collect();
        println!("| {name} | {} | {:.3} |", cols.join(" | "), mean(&all));
    }
    println!("\nAutomatic eps rules (DBSCAN, min_pts 10): mean ARI over plant points\n");
    println!("| rule | {} | all |", header.join(" | "));
    println!("|---|{}---|", "---|".repeat(variants.len()));
    for (r, name) in eps_rules.iter().enumerate() {
        let cols: Vec<String> = eres[r].iter().map(|v| format!("{:.3}", mean(v))).collect();
        let all: Vec<f64> = eres[r].iter().flatten().copied().collect();
        println!("| {name} | {} | {:.3} |", cols.join(" | "), mean(&all));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| -> Option<usize> {
        let i = args.iter().position(|a| a == name)?;
        args.get(i + 1)?.parse().ok()
    };
    table(Set {
        points: get("--points"),
        holes: get("--holes"),
    });
    if std::env::args().any(|a| a == "--study") {
        study();
    }
}
