//! Evaluation of `segment::auto` on labelled real scans (TrackPlant3D
//! `x y z label` files: label 0 = stem, ≥ 1 = leaf instance). Prints per
//! species the mean ARI over all points and the leaf-count accuracy, with
//! the up axis estimated from the shape and with the dataset's known up
//! axis (Pheno4D maize and `tomato2_*`: z-up; the PlantNet scans: y-up).
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_eval_real -- <gt dir> [--max N]
//!     [--species maize,...] [--verbose] [--dump DIR]
//! ```
//! `--dump DIR` writes `DIR/<file>.csv` (x, y, z, true label, predicted
//! label with the up axis known: -1 none, 0 stem, ≥ 1 leaf) for viewing.
//! `--verbose` prints one line per file (points, true and predicted leaf
//! counts, ARI, stem/leaf organ accuracy, up known) and, per true label, the
//! predicted labels that hold it.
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
    let verbose = args.iter().any(|a| a == "--verbose");
    let dump: Option<std::path::PathBuf> = args
        .iter()
        .position(|a| a == "--dump")
        .and_then(|i| args.get(i + 1))
        .map(Into::into);
    let only: Option<Vec<String>> = args
        .iter()
        .position(|a| a == "--species")
        .and_then(|i| args.get(i + 1))
        .map(|s| s.split(',').map(str::to_string).collect());
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let mut species: Vec<_> = std::fs::read_dir(root)?.filter_map(|e| e.ok()).collect();
    species.sort_by_key(|e| e.file_name());
    for sp in species {
        if !sp.path().is_dir() {
            continue;
        }
        let name = sp.file_name().to_string_lossy().to_string();
        if only.as_ref().is_some_and(|o| !o.contains(&name)) {
            continue;
        }
        let mut files: Vec<_> = std::fs::read_dir(sp.path())?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "txt"))
            .collect();
        files.sort();
        // Evenly spread subset when --max is given.
        let step = files.len().div_ceil(max.min(files.len()).max(1)).max(1);
        for f in files.iter().step_by(step) {
            let a = acc.entry(name.clone()).or_default();
            if let Err(e) = eval_file(f, &name, a, verbose, dump.as_deref()) {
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

fn eval_file(
    f: &Path,
    species: &str,
    a: &mut Acc,
    verbose: bool,
    dump: Option<&Path>,
) -> Result<(), Box<dyn std::error::Error>> {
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
    let mut counts = [0usize; 2];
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
        counts[k] = s.leaf_count();
        if let (1, Some(dir)) = (k, dump) {
            use std::io::Write;
            std::fs::create_dir_all(dir)?;
            let mut w =
                std::io::BufWriter::new(std::fs::File::create(dir.join(format!("{fname}.csv")))?);
            writeln!(w, "x,y,z,label,pred")?;
            for (i, p) in cloud.positions.iter().enumerate() {
                writeln!(w, "{},{},{},{},{}", p.x, p.y, p.z, labels[i], pred[i])?;
            }
            if verbose {
                println!("   params {:?}", s.parameters);
            }
        }
        if k == 1 && verbose {
            let organ_ok = labels
                .iter()
                .zip(&pred)
                .filter(|(&t, &p)| (t == 0) == (p == 0) && p >= 0)
                .count();
            println!(
                "{fname:<40} {:>7} pts  leaves {:>2} est {:>2} known {:>2}  ARI est {:.3} known {:.3}  organ {:.1}%",
                cloud.len(),
                truth_leaves,
                counts[0],
                counts[1],
                res[0],
                res[1],
                100.0 * organ_ok as f64 / cloud.len().max(1) as f64
            );
            let mut by: BTreeMap<i64, BTreeMap<i64, usize>> = BTreeMap::new();
            for (&t, &p) in labels.iter().zip(&pred) {
                *by.entry(t).or_default().entry(p).or_default() += 1;
            }
            for (t, m) in &by {
                let n: usize = m.values().sum();
                let parts: Vec<String> = m
                    .iter()
                    .filter(|(_, &c)| c * 50 >= n)
                    .map(|(p, c)| format!("{p}:{}%", 100 * c / n))
                    .collect();
                println!("   truth {t:>3} ({n:>6}) -> {}", parts.join(" "));
            }
        }
    }
    a.n += 1;
    for k in 0..2 {
        a.ari[k] += res[k];
        a.ok[k] += usize::from(ok[k]);
    }
    Ok(())
}
