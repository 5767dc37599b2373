//! Evaluation of `segment::auto` on labelled real scans (TrackPlant3D
//! `x y z label` files: label 0 = stem, ≥ 1 = leaf instance). Prints per
//! species the mean ARI over all points and the leaf-count accuracy, with
//! the up axis estimated from the shape and with the dataset's known up
//! axis (Pheno4D maize and `tomato2_*`: z-up; the PlantNet scans: y-up).
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_eval_real -- <gt dir> [--max N]
//! ```
//! The data are not part of plantscan (no licence); see scripts/eval-real.sh.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::Vector3;
use plantscan_core::io::{read_cloud, ReadOptions};
use plantscan_core::metrics::adjusted_rand_index;
use plantscan_core::segment::auto::{segment, AutoOptions};
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_STEM};

/// Per-species accumulator: (files, ARI sum, count ok) for estimated/known up.
#[derive(Default)]
struct Acc {
    n: usize,
    ari: [f64; 2],
    ok: [usize; 2],
    fail: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = args
        .first()
        .ok_or("usage: seg_eval_real <gt dir> [--max N]")?;
    let max: usize = args
        .iter()
        .position(|a| a == "--max")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(usize::MAX);
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let mut species: Vec<_> = std::fs::read_dir(root)?.filter_map(|e| e.ok()).collect();
    species.sort_by_key(|e| e.file_name());
    for sp in species {
        if !sp.path().is_dir() {
            continue;
        }
        let name = sp.file_name().to_string_lossy().to_string();
        let mut files: Vec<_> = std::fs::read_dir(sp.path())?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "txt"))
            .collect();
        files.sort();
        // Evenly spread subset when --max is given.
        let step = files.len().div_ceil(max.min(files.len()).max(1)).max(1);
        for f in files.iter().step_by(step) {
            let a = acc.entry(name.clone()).or_default();
            if let Err(e) = eval_file(f, &name, a) {
                eprintln!("{}: {e}", f.display());
                a.fail += 1;
            }
        }
    }
    println!(
        "{:<10} {:>5} {:>12} {:>14} {:>12} {:>14} {:>6}",
        "species",
        "files",
        "ARI (est up)",
        "count ok (est)",
        "ARI (known)",
        "count ok (known)",
        "errors"
    );
    for (sp, a) in &acc {
        let n = a.n.max(1) as f64;
        println!(
            "{:<10} {:>5} {:>12.3} {:>13.1}% {:>12.3} {:>15.1}% {:>6}",
            sp,
            a.n,
            a.ari[0] / n,
            100.0 * a.ok[0] as f64 / n,
            a.ari[1] / n,
            100.0 * a.ok[1] as f64 / n,
            a.fail
        );
    }
    Ok(())
}

fn eval_file(f: &Path, species: &str, a: &mut Acc) -> Result<(), Box<dyn std::error::Error>> {
    let (cloud, _) = read_cloud(f, &ReadOptions::default())?;
    let labels = cloud
        .property("label")
        .and_then(|p| p.values.to_i64())
        .ok_or("no integer label property")?;
    let fname = f
        .file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let z_up = species == "maize" || fname.contains("tomato2_");
    let known = if z_up { Vector3::z() } else { Vector3::y() };
    let truth_leaves = {
        let mut l: Vec<i64> = labels.iter().copied().filter(|&l| l >= 1).collect();
        l.sort_unstable();
        l.dedup();
        l.len()
    };
    let mut res = [0.0; 2];
    let mut ok = [false; 2];
    for (k, up) in [None, Some(known)].into_iter().enumerate() {
        let opts = AutoOptions {
            up,
            ..Default::default()
        };
        let s = segment(&cloud, &opts)?;
        let pred: Vec<i64> = (0..cloud.len())
            .map(|i| match s.organ[i] {
                ORGAN_LEAF => s.leaf[i] as i64,
                ORGAN_STEM => 0,
                _ => -1,
            })
            .collect();
        res[k] = adjusted_rand_index(&labels, &pred);
        ok[k] = s.leaf_count() == truth_leaves;
    }
    a.n += 1;
    for k in 0..2 {
        a.ari[k] += res[k];
        a.ok[k] += usize::from(ok[k]);
    }
    Ok(())
}
