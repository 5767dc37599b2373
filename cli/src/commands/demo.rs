//! `plantscan demo`: the whole pipeline on a built-in synthetic plant, with
//! the result compared against the plant's exact ground truth.

use std::path::PathBuf;

use anyhow::{Context, Result};
use plantscan_core::clean::{self, CleanOptions};
use plantscan_core::io::{self, WriteOptions};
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

    let stage = Stage::start("cleaning", g.quiet);
    let cleaned = clean::clean(&plant.cloud, &CleanOptions::default())?;
    let clean_s = stage.done();

    // Compare what cleaning kept with the truth labels.
    let mut kept = vec![false; plant.cloud.len()];
    for &i in &cleaned.kept {
        kept[i] = true;
    }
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
    let up_err_deg = cleaned
        .report
        .up
        .dot(&t.frame.up)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();

    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output folder {}", dir.display()))?;
        synth::write_plant(dir, &plant)?;
        io::write_ply_cloud(
            &dir.join("clean.ply"),
            &cleaned.cloud,
            &WriteOptions {
                protect: vec![dir.join("plant.ply"), dir.join("truth.ply")],
                ..Default::default()
            },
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
            "ground_found": cleaned.report.ground.is_some(),
            "output_points": cleaned.cloud.len(),
        },
        "seconds": {"synth": synth_s, "clean": clean_s},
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
        up_err_deg, cleaned.report.up_source
    );
    for s in &cleaned.report.steps {
        println!(
            "  step {:<20} removed {:>8}{}",
            s.name,
            s.removed,
            if s.skipped { " (skipped)" } else { "" }
        );
    }
    if let Some(dir) = &a.out {
        println!();
        println!(
            "wrote {}/{{plant.ply, truth.ply, truth.json, clean.ply}}",
            dir.display()
        );
    }
    Ok(())
}
