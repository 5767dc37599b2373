//! `plantscan clean`: remove ground, pot, outliers and background; keep the plant.

use std::path::PathBuf;

use anyhow::Result;
use nalgebra::Vector3;
use plantscan_core::clean::{self, CleanOptions, Length, RorOptions, VegetationMode, VoxelOptions};
use plantscan_core::io::{self, PlyEncoding, WriteOptions};

use crate::progress::Stage;
use crate::Global;

/// Arguments of `plantscan clean`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Lengths are in model units, or a multiple of the cloud's median point spacing \
written `3x` (scale-free, the default for every length).\n\nExamples:\n  \
plantscan clean plant.ply                        writes plant.clean.ply beside the input\n  \
plantscan clean scan.pcd --up 0,1,0 --out scan-clean.ply\n  \
plantscan clean sfm.ply --voxel 2x --json"
)]
pub struct Args {
    /// Input cloud (.ply, .pcd, .xyz/.txt/.csv/.pts).
    pub cloud: PathBuf,
    /// Output PLY (default: INPUT.clean.ply beside the input).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Known up direction X,Y,Z (default: estimated from the ground or the plant).
    #[arg(long, value_parser = super::parse_vec3, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// Voxel down-sampling first, voxel edge as LENGTH (default: off).
    #[arg(long, value_name = "LENGTH")]
    pub voxel: Option<Length>,
    /// Do not look for a ground plane.
    #[arg(long)]
    pub no_ground: bool,
    /// Colour vegetation mask: auto (near the ground only), always, never.
    #[arg(long, default_value = "auto", value_parser = parse_mode)]
    pub vegetation: VegetationMode,
    /// Statistical outlier removal: neighbours k (0 = off).
    #[arg(long, default_value_t = 16)]
    pub sor_k: usize,
    /// Statistical outlier removal: standard-deviation ratio.
    #[arg(long, default_value_t = 2.0)]
    pub sor_std: f64,
    /// Radius outlier removal radius as LENGTH (default: off).
    #[arg(long, value_name = "LENGTH")]
    pub ror_radius: Option<Length>,
    /// Radius outlier removal: fewest neighbours to keep a point.
    #[arg(long, default_value_t = 4)]
    pub ror_min: usize,
    /// Keep every component, not only the plant's.
    #[arg(long)]
    pub all_components: bool,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
}

fn parse_mode(s: &str) -> std::result::Result<VegetationMode, String> {
    match s {
        "auto" => Ok(VegetationMode::Auto),
        "always" | "on" => Ok(VegetationMode::Always),
        "never" | "off" => Ok(VegetationMode::Never),
        _ => Err(format!("expected auto, always or never, got `{s}`")),
    }
}

/// The cleaning options the arguments describe.
pub fn options(a: &Args) -> CleanOptions {
    let mut o = CleanOptions {
        up: a.up.map(|u| Vector3::new(u[0], u[1], u[2])),
        voxel: a.voxel.map(|size| VoxelOptions { size }),
        ..CleanOptions::default()
    };
    if a.no_ground {
        o.ground = None;
    }
    o.vegetation.mode = a.vegetation;
    if a.sor_k == 0 {
        o.sor = None;
    } else if let Some(s) = o.sor.as_mut() {
        s.k = a.sor_k;
        s.std_ratio = a.sor_std;
    }
    o.ror = a.ror_radius.map(|radius| RorOptions {
        radius,
        min_neighbors: a.ror_min,
    });
    if a.all_components {
        o.component = None;
    }
    o
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let opts = options(&a);
    opts.validate()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| super::beside(&a.cloud, "clean"));
    let stage = Stage::start("reading", g.quiet);
    let (cloud, read) = super::read_input(&a.cloud)?;
    let read_s = stage.done();
    let stage = Stage::start("cleaning", g.quiet);
    let cleaned = clean::clean(&cloud, &opts)?;
    let clean_s = stage.done();
    let stage = Stage::start("writing", g.quiet);
    let wopts = WriteOptions {
        encoding: if a.ascii {
            PlyEncoding::Ascii
        } else {
            PlyEncoding::BinaryLittleEndian
        },
        protect: vec![a.cloud.clone()],
        comments: vec![format!(
            "plantscan clean of {}",
            a.cloud
                .file_name()
                .map(|s| s.to_string_lossy())
                .unwrap_or_default()
        )],
    };
    io::write_ply_cloud(&out, &cleaned.cloud, &wopts)?;
    let write_s = stage.done();
    let r = &cleaned.report;
    if g.json {
        return super::print_json(&serde_json::json!({
            "input": a.cloud,
            "output": out,
            "dropped_non_finite": read.dropped_non_finite,
            "report": r,
            "options": opts,
            "seconds": {"read": read_s, "clean": clean_s, "write": write_s},
        }));
    }
    if !g.quiet {
        println!(
            "{}: {} → {} points ({:.1}% kept) in {:.2} s",
            a.cloud.display(),
            r.input_points,
            r.output_points,
            100.0 * r.output_points as f64 / r.input_points.max(1) as f64,
            clean_s
        );
        for s in &r.steps {
            let params: Vec<String> = s
                .parameters
                .iter()
                .map(|(k, v)| format!("{k}={v:.4}"))
                .collect();
            println!(
                "  {:<22} {:>9} removed{}  {}",
                s.name,
                s.removed,
                if s.skipped { " (skipped)" } else { "" },
                params.join(" ")
            );
            for n in &s.notes {
                println!("  {:<22} {n}", "");
            }
        }
        println!(
            "  up {:.3},{:.3},{:.3} from {:?} (confidence {:.2}){}",
            r.up.x,
            r.up.y,
            r.up.z,
            r.up_source,
            r.up_confidence,
            if r.ground.is_some() {
                ", ground plane found"
            } else {
                ", no ground plane"
            }
        );
        println!("  → {}", out.display());
    }
    Ok(())
}
