//! `plantscan info`: what is in a point-cloud file.

use std::path::PathBuf;

use anyhow::Result;
use plantscan_core::spatial::SpatialIndex;
use serde_json::json;

use crate::progress::Stage;
use crate::Global;

/// Arguments of `plantscan info`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example:\n  plantscan info plant.ply --json")]
pub struct Args {
    /// Point cloud or mesh (.ply, .pcd, .xyz/.txt/.csv/.pts).
    pub cloud: PathBuf,
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let stage = Stage::start("reading", g.quiet);
    let (cloud, report) = super::read_input(&a.cloud)?;
    let read_s = stage.done();
    let bbox = cloud.bounding_box();
    let spacing = if cloud.len() >= 2 {
        let stage = Stage::start("measuring point spacing", g.quiet);
        let idx = SpatialIndex::new(&cloud.positions);
        let s = idx.spacing_stats();
        stage.done();
        Some(s)
    } else {
        None
    };
    let props: Vec<_> = cloud
        .properties
        .iter()
        .map(|p| json!({"name": p.name, "type": p.values.ply_type_name()}))
        .collect();
    let v = json!({
        "file": a.cloud,
        "format": format!("{:?}", report.format),
        "points": cloud.len(),
        "points_in_file": report.points_in_file,
        "dropped_non_finite": report.dropped_non_finite,
        "faces": report.faces,
        "normals": cloud.normals.is_some(),
        "colors": cloud.colors.as_ref().map(|_| format!("{:?}", cloud.color_depth)),
        "alpha": cloud.alpha.is_some(),
        "properties": props,
        "bbox_min": bbox.map(|b| [b.0.x, b.0.y, b.0.z]),
        "bbox_max": bbox.map(|b| [b.1.x, b.1.y, b.1.z]),
        "spacing": spacing.as_ref().map(|s| json!({"median": s.median, "mean": s.mean, "p95": s.p95})),
        "warnings": report.warnings,
        "read_seconds": read_s,
    });
    if g.json {
        return super::print_json(&v);
    }
    if g.quiet {
        return Ok(());
    }
    println!("file        {}", a.cloud.display());
    println!("format      {:?}", report.format);
    println!(
        "points      {}{}",
        cloud.len(),
        if report.dropped_non_finite > 0 {
            format!(" ({} non-finite points dropped)", report.dropped_non_finite)
        } else {
            String::new()
        }
    );
    if report.faces > 0 {
        println!("faces       {}", report.faces);
    }
    let mut attrs = Vec::new();
    if cloud.normals.is_some() {
        attrs.push("normals".to_string());
    }
    if cloud.colors.is_some() {
        attrs.push(format!("colours ({:?})", cloud.color_depth));
    }
    if cloud.alpha.is_some() {
        attrs.push("alpha".into());
    }
    for p in &cloud.properties {
        attrs.push(format!("{} ({})", p.name, p.values.ply_type_name()));
    }
    println!(
        "attributes  {}",
        if attrs.is_empty() {
            "none".into()
        } else {
            attrs.join(", ")
        }
    );
    if let Some((lo, hi)) = bbox {
        let e = hi - lo;
        println!("bbox min    {:.6} {:.6} {:.6}", lo.x, lo.y, lo.z);
        println!("bbox max    {:.6} {:.6} {:.6}", hi.x, hi.y, hi.z);
        println!("extent      {:.6} {:.6} {:.6}", e.x, e.y, e.z);
    }
    if let Some(s) = spacing {
        println!("spacing     median {:.6}, mean {:.6}, 95% {:.6} (nearest-neighbour distance, model units)", s.median, s.mean, s.p95);
    }
    Ok(())
}
