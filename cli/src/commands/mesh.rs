//! `plantscan mesh`: screened Poisson surface of any cloud (`docs/mesh.md`).

use std::path::PathBuf;

use anyhow::Result;
use nalgebra::Vector3;
use plantscan_core::io::{self, PlyEncoding, WriteOptions};
use plantscan_core::mesh::{
    estimate_normals, reconstruct, trim, NormalOptions, Orientation, OrientedCloud, PoissonOptions,
    TrimOptions,
};
use plantscan_core::Error;

use crate::progress::Stage;
use crate::Global;

/// Arguments of `plantscan mesh`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Normals: the cloud's own (nx, ny, nz) when present, else PCA normals \
oriented by minimum-spanning-tree propagation, pointing away from the vertical axis through \
the centroid (--up) or toward --viewpoint. The mesh has a per-vertex float `density` (relative \
sampling density, 1 = median at the samples). --trim T removes the surface where the density \
is below T (e.g. 0.5) and fills small interior holes; without it the closed surface is \
written.\n\nExamples:\n  \
plantscan mesh leaf.ply --out leaf.mesh.ply --trim 0.5\n  \
plantscan mesh plant.ply --out plant.mesh.ply --depth 9"
)]
pub struct Args {
    /// Input cloud (.ply, .pcd, .xyz/.txt/.csv/.pts).
    pub cloud: PathBuf,
    /// Output mesh (.ply).
    #[arg(long, short, value_name = "MESH.ply")]
    pub out: PathBuf,
    /// Octree depth (2..=10).
    #[arg(long, default_value_t = 8)]
    pub depth: u32,
    /// Trim below this relative density (0 < T < 10); default: no trim.
    #[arg(long, value_name = "T")]
    pub trim: Option<f64>,
    /// Screening weight.
    #[arg(long, default_value_t = 4.0)]
    pub point_weight: f64,
    /// Neighbours for PCA normals.
    #[arg(long, default_value_t = 12)]
    pub k: usize,
    /// Up direction X,Y,Z for orienting estimated normals.
    #[arg(long, value_parser = super::parse_vec3, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// Orient estimated normals toward this point X,Y,Z (a camera centre).
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true, conflicts_with = "up")]
    pub viewpoint: Option<[f64; 3]>,
    /// Ignore normals stored in the file and estimate them.
    #[arg(long)]
    pub estimate_normals: bool,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
}

fn parse_point(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{x}` is not a number"))
        })
        .collect::<std::result::Result<_, _>>()?;
    if v.len() != 3 || !v.iter().all(|x| x.is_finite()) {
        return Err(format!(
            "expected three finite numbers like 0,0,10, got `{s}`"
        ));
    }
    Ok([v[0], v[1], v[2]])
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let popt = PoissonOptions {
        depth: a.depth,
        full_depth: 5.min(a.depth),
        point_weight: a.point_weight,
        ..Default::default()
    };
    popt.validate()?;
    let topt = a.trim.map(|t| TrimOptions {
        threshold: t,
        ..Default::default()
    });
    if let Some(t) = &topt {
        t.validate()?;
    }
    let nopt = NormalOptions {
        k: a.k,
        orientation: match (a.viewpoint, a.up) {
            (Some(v), _) => Orientation::Toward(v),
            (None, Some(u)) => Orientation::AwayFromAxis(u),
            (None, None) => Orientation::AwayFromAxis([0.0, 0.0, 1.0]),
        },
    };
    nopt.validate()?;
    super::segment::check_outputs(&a.cloud, &[&a.out])?;
    let (cloud, _) = super::read_input(&a.cloud)?;
    if cloud.is_empty() {
        return Err(
            Error::InvalidInput(format!("{}: the cloud has no points", a.cloud.display())).into(),
        );
    }
    let stage = Stage::start("normals", g.quiet);
    let oc = match (&cloud.normals, a.estimate_normals) {
        (Some(n), false) => OrientedCloud::from_normals(cloud.positions.clone(), n.clone(), a.k)
            .map_err(|e| Error::InvalidInput(format!("{}: {e}", a.cloud.display())))?,
        _ => estimate_normals(&cloud.positions, &nopt)
            .map_err(|e| Error::InvalidInput(format!("{}: {e}", a.cloud.display())))?,
    };
    stage.done();
    let stage = Stage::start("poisson", g.quiet);
    let pm = reconstruct(&oc, &popt)
        .map_err(|e| Error::InvalidInput(format!("{}: {e}", a.cloud.display())))?;
    stage.done();
    let untrimmed = pm.mesh.area();
    let (mesh, trim_report) = match &topt {
        Some(t) => {
            let (m, r) = trim(&pm.mesh, &pm.density, t)?;
            (m, Some(r))
        }
        None => (pm.mesh.clone(), None),
    };
    let wo = WriteOptions {
        encoding: if a.ascii {
            PlyEncoding::Ascii
        } else {
            PlyEncoding::default()
        },
        protect: vec![a.cloud.clone()],
        comments: vec![format!(
            "plantscan mesh: screened Poisson depth {}, trim {:?}",
            a.depth, a.trim
        )],
    };
    io::write_ply_mesh(&a.out, &mesh, &wo)?;
    let _ = Vector3::<f64>::zeros();
    let summary = serde_json::json!({
        "input": a.cloud.display().to_string(),
        "output": a.out.display().to_string(),
        "points": cloud.len(),
        "vertices": mesh.vertices.len(),
        "faces": mesh.faces.len(),
        "area": mesh.area(),
        "untrimmed_area": untrimmed,
        "poisson": pm.report,
        "trim": trim_report,
    });
    if g.json {
        return super::print_json(&summary);
    }
    if !g.quiet {
        println!(
            "{}: {} points → {} faces, area {:.6} (untrimmed {:.6}), {:.2} s → {}",
            a.cloud.display(),
            cloud.len(),
            mesh.faces.len(),
            mesh.area(),
            untrimmed,
            pm.report.timings.get("total").copied().unwrap_or(0.0),
            a.out.display()
        );
    }
    Ok(())
}
