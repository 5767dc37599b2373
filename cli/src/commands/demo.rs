//! `plantscan demo`: the whole pipeline (cleaning, then `auto` segmentation
//! through [`plantscan_core::pipeline`]) on a built-in synthetic plant, with
//! the result compared against the plant's exact ground truth.

use std::path::PathBuf;

use anyhow::{Context, Result};
use plantscan_core::io::{self, WriteOptions};
use plantscan_core::metrics::{adjusted_rand_index, match_instances};
use plantscan_core::pipeline::{self, SegmentPipelineOptions};
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_STEM};
use plantscan_core::synth::{self, Species, SynthOptions};
use serde_json::json;

use crate::progress::Stage;
use crate::Global;

/// Arguments of `plantscan demo`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Examples:\n  plantscan demo\n  plantscan demo --species maize --points 400000 --out demo/"
)]
pub struct Args {
    /// Species of the synthetic plant.
    #[arg(long, default_value = "tomato")]
    pub species: Species,
    /// Growth stage from 0 (seedling) to 1 (mature).
    #[arg(long, default_value_t = 0.7, value_parser = super::parse_unit_interval)]
    pub stage: f64,
    /// Approximate number of points.
    #[arg(long, default_value_t = 200_000)]
    pub points: usize,
    /// Random seed.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Also write the synthetic plant and the results into this folder.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let mut opts = SynthOptions::preset(a.species, a.stage);
    opts.seed = a.seed;
    opts.target_points = Some(a.points);
    opts.ground = true;
    opts.pot = true;
    opts.outliers = 0.02;
    opts.noise = opts.noise.max(0.02);
    opts.holes = opts.holes.max(2);
    opts.validate()?;

    let stage = Stage::start("synthesizing a plant", g.quiet);
    let plant = synth::generate(&opts)?;
    let synth_s = stage.done();
    let t = &plant.truth;

    let stage = Stage::start("cleaning and segmenting", g.quiet);
    let result = pipeline::segment_cloud(&plant.cloud, &SegmentPipelineOptions::default())?;
    let pipeline_s = stage.done();
    let clean_s = result.timings.get("clean").copied().unwrap_or(0.0);
    let segment_s = result.timings.get("segment").copied().unwrap_or(0.0);
    let report = result
        .clean_report
        .as_ref()
        .context("the demo pipeline cleans")?;
    let seg = &result.segmentation;

    // Compare what cleaning kept with the truth labels.
    let kept = &result.segmented_mask;
    let count = |organ: &[u8], pred: &dyn Fn(usize) -> bool| {
        organ.iter().enumerate().filter(|&(i, _)| pred(i)).count()
    };
    let is_plant = |i: usize| matches!(plant.organ[i], 1 | 2);
    let plant_total = count(&plant.organ, &is_plant);
    let plant_kept = count(&plant.organ, &|i| is_plant(i) && kept[i]);
    let bg_total = count(&plant.organ, &|i| plant.organ[i] == 0);
    let bg_removed = count(&plant.organ, &|i| plant.organ[i] == 0 && !kept[i]);
    let out_total = count(&plant.organ, &|i| plant.organ[i] == 3);
    let out_removed = count(&plant.organ, &|i| plant.organ[i] == 3 && !kept[i]);
    let pct = |a: usize, b: usize| {
        if b == 0 {
            100.0
        } else {
            100.0 * a as f64 / b as f64
        }
    };
    // Segmentation against the truth, over the plant points: ARI (truth
    // label = leaf id on blades, 0 on the stem; predicted: leaf id, 0 for
    // stem, -1 unlabelled) and organ accuracy.
    let (mut t_lab, mut p_lab, mut organ_ok) = (Vec::new(), Vec::new(), 0usize);
    for i in 0..plant.cloud.len() {
        if !is_plant(i) {
            continue;
        }
        t_lab.push(if plant.organ[i] == 2 {
            plant.leaf[i] as i64
        } else {
            0
        });
        p_lab.push(match seg.organ[i] {
            ORGAN_LEAF => seg.leaf[i] as i64,
            ORGAN_STEM => 0,
            _ => -1,
        });
        organ_ok += usize::from(seg.organ[i] == plant.organ[i]);
    }
    let ari = adjusted_rand_index(&t_lab, &p_lab);
    let organ_acc = pct(organ_ok, plant_total);
    let up_err_deg = report
        .up
        .dot(&t.frame.up)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();

    // Traits of the segmented plant, in cm (the synthetic cloud's scale is
    // known), leaves matched to the truth by IoU over their points.
    let stage = Stage::start("measuring traits", g.quiet);
    let traits =
        super::measure::measure_segmented(&plant.cloud, &result, Some(1.0 / t.frame.scale))?;
    let traits_s = stage.done();
    let leaf_label = |organ: &[u8], leaf: &[u32]| -> Vec<i64> {
        organ
            .iter()
            .zip(leaf)
            .map(|(&o, &l)| if o == ORGAN_LEAF { l as i64 } else { 0 })
            .collect()
    };
    let matching = match_instances(
        &leaf_label(&plant.organ, &plant.leaf),
        &leaf_label(&seg.organ, &seg.leaf),
        Some(0),
    );
    let leaf_rows: Vec<serde_json::Value> = t
        .leaves
        .iter()
        .map(|lt| {
            let m = matching.matches.iter().find(|m| m.truth == lt.id as i64);
            let pred = m.and_then(|m| m.pred);
            let l = pred.and_then(|id| traits.leaves.iter().find(|l| l.id as i64 == id));
            json!({
                "truth_id": lt.id,
                "id": pred,
                "iou": m.map(|m| m.iou),
                "length": l.and_then(|l| l.length),
                "width": l.and_then(|l| l.width),
                "length_thesis": l.and_then(|l| l.length_thesis),
                "width_thesis": l.and_then(|l| l.width_thesis),
                "partial": l.map(|l| l.partial),
                "length_truth": lt.length,
                "width_truth": lt.flattened_width,
            })
        })
        .collect();

    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output folder {}", dir.display()))?;
        synth::write_plant(dir, &plant)?;
        let wopts = WriteOptions {
            protect: vec![dir.join("plant.ply"), dir.join("truth.ply")],
            ..Default::default()
        };
        io::write_ply_cloud(&dir.join("clean.ply"), &plant.cloud.filter(kept).0, &wopts)?;
        io::write_ply_cloud(
            &dir.join(super::segment::PLY_NAME),
            &super::segment::labelled_cloud(&plant.cloud, seg),
            &wopts,
        )?;
    }

    let summary = json!({
        "species": a.species.to_string(),
        "stage": a.stage,
        "points": plant.cloud.len(),
        "truth": {
            "leaf_count": t.leaf_count,
            "stem_height_cm": t.stem_height,
            "plant_height_cm": t.plant_height,
            "leaf_area_cm2": t.total_leaf_area,
        },
        "clean": {
            "plant_points_kept_pct": pct(plant_kept, plant_total),
            "background_removed_pct": pct(bg_removed, bg_total),
            "outliers_removed_pct": pct(out_removed, out_total),
            "up_error_deg": up_err_deg,
            "ground_found": report.ground.is_some(),
            "output_points": report.output_points,
        },
        "segment": {
            "method": seg.method,
            "leaf_count": seg.leaf_count(),
            "leaf_count_truth": t.leaf_count,
            "ari_plant_points": ari,
            "organ_accuracy_pct": organ_acc,
            "stem_points": result.counts.stem,
            "leaf_points": result.counts.leaf,
            "up_source": result.up_origin,
        },
        "traits": {
            "units": traits.units,
            "stem_height": traits.plant.stem_height,
            "stem_height_truth": t.stem_height,
            "stem_diameter": traits.plant.stem_diameter,
            "stem_diameter_truth": 2.0 * t.stem.radius_base,
            "plant_height": traits.plant.plant_height,
            "plant_height_truth": t.plant_height,
            "leaf_count": traits.plant.leaf_count,
            "leaf_count_truth": t.leaf_count,
            "leaves": leaf_rows,
        },
        "seconds": {"synth": synth_s, "clean": clean_s, "segment": segment_s, "pipeline": pipeline_s, "traits": traits_s},
        "out": a.out,
    });
    if g.json {
        return super::print_json(&summary);
    }
    if g.quiet {
        return Ok(());
    }
    println!(
        "plantscan demo — synthetic {} at stage {:.1}, {} points (ground, pot, {} outliers, noise, holes)",
        a.species,
        a.stage,
        plant.cloud.len(),
        out_total
    );
    println!();
    println!(
        "truth       {} leaves, stem height {:.2} cm, plant height {:.2} cm, leaf area {:.1} cm²",
        t.leaf_count, t.stem_height, t.plant_height, t.total_leaf_area
    );
    println!();
    println!("cleaning    {:.2} s", clean_s);
    println!(
        "  plant points kept     {:>6.2}%  ({plant_kept} of {plant_total})",
        pct(plant_kept, plant_total)
    );
    println!(
        "  ground/pot removed    {:>6.2}%  ({bg_removed} of {bg_total})",
        pct(bg_removed, bg_total)
    );
    println!(
        "  outliers removed      {:>6.2}%  ({out_removed} of {out_total})",
        pct(out_removed, out_total)
    );
    println!(
        "  up axis error         {:>6.2}°  (from {:?})",
        up_err_deg, report.up_source
    );
    for s in &report.steps {
        println!(
            "  step {:<20} removed {:>8}{}",
            s.name,
            s.removed,
            if s.skipped { " (skipped)" } else { "" }
        );
    }
    println!();
    println!("segmentation ({}) {:.2} s", seg.method, segment_s);
    println!(
        "  leaves                {:>6}   (truth {}){}",
        seg.leaf_count(),
        t.leaf_count,
        if seg.leaf_count() == t.leaf_count {
            ", exact"
        } else {
            ""
        }
    );
    println!("  ARI over plant points {ari:>8.3}");
    println!("  organ accuracy        {organ_acc:>6.2}%  (stem/leaf, plant points)");
    println!(
        "  stem points {}, leaf points {}",
        result.counts.stem, result.counts.leaf
    );
    println!();
    println!("traits (cm) {traits_s:.2} s");
    let f = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |x| format!("{x:.2}"));
    println!(
        "  stem height {} (truth {:.2}), stem diameter {} (truth {:.2}), plant height {} (truth {:.2}), {} leaves (truth {})",
        f(traits.plant.stem_height),
        t.stem_height,
        f(traits.plant.stem_diameter),
        2.0 * t.stem.radius_base,
        f(traits.plant.plant_height),
        t.plant_height,
        traits.plant.leaf_count,
        t.leaf_count
    );
    println!(
        "  {:>5} {:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}  partial",
        "truth", "leaf", "length", "truth", "len_th", "width", "truth", "wid_th"
    );
    for r in &leaf_rows {
        let g = |k: &str| f(r[k].as_f64());
        println!(
            "  {:>5} {:>4} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}  {}",
            r["truth_id"].as_u64().unwrap_or(0),
            r["id"]
                .as_i64()
                .map_or_else(|| "-".to_string(), |v| v.to_string()),
            g("length"),
            g("length_truth"),
            g("length_thesis"),
            g("width"),
            g("width_truth"),
            g("width_thesis"),
            if r["partial"].as_bool() == Some(true) {
                "yes"
            } else {
                ""
            }
        );
    }
    if let Some(dir) = &a.out {
        println!();
        println!(
            "wrote {}/{{plant.ply, truth.ply, truth.json, clean.ply, segmented.ply}}",
            dir.display()
        );
    }
    Ok(())
}
