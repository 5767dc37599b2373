//! Diagnostic: how the kNN edges between two *different* true leaves look
//! (direction against the end normals, normal agreement, planarity), next to
//! the edges inside one leaf — is a contact between nested leaves two stacked
//! sheets (edge along the normals) or a seam (edge in the sheets' plane)?
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_eval_sheets -- \
//!     [--species lettuce] [--stage 0.8] [--seed 1] [--points 150000] [--keep 0.43]
//! ```
//! `--keep` subsamples the cloud (about the working set's density).

use plantscan_core::geometry::Pca;
use plantscan_core::spatial::SpatialIndex;
use plantscan_core::synth::{self, Species, SynthOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let sp: Species = get("--species").map_or(Species::Lettuce, |s| s.parse().unwrap());
    let stage: f64 = get("--stage").map_or(0.8, |s| s.parse().unwrap());
    let seed: u64 = get("--seed").map_or(1, |s| s.parse().unwrap());
    let points: usize = get("--points").map_or(150_000, |s| s.parse().unwrap());
    let keep: f64 = get("--keep").map_or(0.43, |s| s.parse().unwrap());
    // Only edges whose both ends lie on true leaves >= this id.
    let min_leaf: u32 = get("--min-leaf").map_or(1, |s| s.parse().unwrap());
    let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
    o.target_points = Some(points);
    o.holes = 6;
    o.ground = false;
    let p = synth::generate(&o)?;
    let step = (1.0 / keep).max(1.0);
    let idx: Vec<usize> = (0..)
        .map(|k| (k as f64 * step) as usize)
        .take_while(|&i| i < p.cloud.len())
        .collect();
    let pts: Vec<_> = idx.iter().map(|&i| p.cloud.positions[i]).collect();
    let leaf: Vec<u32> = idx
        .iter()
        .map(|&i| if p.organ[i] == 2 { p.leaf[i] } else { 0 })
        .collect();
    let index = SpatialIndex::new(&pts);
    let k = 10;
    let rows = index.map_knn(k, |i, nb| {
        let fit = Pca::fit(nb.iter().map(|n| &pts[n.index]).chain([&pts[i]]));
        let (n, pl) = fit.map_or((nalgebra::Vector3::z(), 0.0), |f| {
            let l = f.variances;
            (
                f.axes[2],
                if l[0] > 0.0 {
                    (l[1] - l[2]) / l[0]
                } else {
                    0.0
                },
            )
        });
        (nb.iter().map(|x| x.index).collect::<Vec<_>>(), n, pl)
    });
    // [same, cross] × histograms.
    let mut cnt = [0usize; 2];
    let mut along = [[0usize; 5]; 2]; // min(|e·n_i|, |e·n_j|) buckets 0-.2-.4-.6-.8-1
    let mut nn = [[0usize; 5]; 2]; // |n_i·n_j|
    let mut plan = [[0usize; 5]; 2]; // min planarity
    for (i, (nb, ni, pi)) in rows.iter().enumerate() {
        if leaf[i] == 0 {
            continue;
        }
        for &j in nb {
            if leaf[j] == 0 || j < i || leaf[i] < min_leaf || leaf[j] < min_leaf {
                continue;
            }
            let c = usize::from(leaf[j] != leaf[i]);
            let (_, nj, pj) = &rows[j];
            let e = pts[j] - pts[i];
            let d = e.norm();
            if d <= 0.0 {
                continue;
            }
            let e = e / d;
            let a = e.dot(ni).abs().min(e.dot(nj).abs());
            let b = |x: f64| ((x * 5.0) as usize).min(4);
            cnt[c] += 1;
            along[c][b(a)] += 1;
            nn[c][b(ni.dot(nj).abs())] += 1;
            plan[c][b(pi.min(*pj))] += 1;
        }
    }
    println!("{sp} {stage} seed {seed}: {} points", pts.len());
    for (c, name) in ["same leaf", "two leaves"].iter().enumerate() {
        let f = |h: &[usize; 5]| {
            h.iter()
                .map(|&x| format!("{:5.1}", 100.0 * x as f64 / cnt[c].max(1) as f64))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!("{name:<10} edges {:>8}", cnt[c]);
        println!("  min|e.n| 0-.2-.4-.6-.8-1  {}", f(&along[c]));
        println!("  |ni.nj|                   {}", f(&nn[c]));
        println!("  min planarity             {}", f(&plan[c]));
    }
    Ok(())
}
