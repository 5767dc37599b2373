//! Helper of `bench/peer_poisson.sh`: makes the oriented clouds and times
//! plantscan's screened Poisson on them.
//!
//! ```text
//! poisson_peer gen DIR          # DIR/leaves.ply (100k leaf points) and
//!                               # DIR/plant.ply (1M-point plant), oriented
//!                               # (nx, ny, nz), + DIR/truth.json areas
//! poisson_peer run CLOUD DEPTH  # JSON: time and areas of plantscan
//! ```

use std::time::Instant;

use plantscan_core::io::{self, ReadOptions, WriteOptions};
use plantscan_core::mesh::{
    estimate_normals, reconstruct, trim, NormalOptions, Orientation, OrientedCloud, PoissonOptions,
    TrimOptions,
};
use plantscan_core::synth::{self, Species, SynthOptions};
use plantscan_core::PointCloud;

fn oriented(points: Vec<nalgebra::Point3<f64>>, up: [f64; 3]) -> PointCloud {
    let oc = estimate_normals(
        &points,
        &NormalOptions {
            orientation: Orientation::AwayFromAxis(up),
            ..Default::default()
        },
    )
    .expect("normals");
    let mut c = PointCloud::from_positions(oc.points);
    c.normals = Some(oc.normals);
    c
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    match a.first().map(String::as_str) {
        Some("gen") => {
            let dir = std::path::PathBuf::from(&a[1]);
            std::fs::create_dir_all(&dir).unwrap();
            let mut so = SynthOptions::preset(Species::Tomato, 0.8);
            so.seed = 5;
            so.ground = false;
            so.target_points = Some(125_000);
            let p = synth::generate(&so).unwrap();
            let mut leaf_pts: Vec<_> = (0..p.leaf.len())
                .filter(|&i| p.leaf[i] >= 1)
                .map(|i| p.cloud.positions[i])
                .collect();
            leaf_pts.truncate(100_000);
            let up = p.truth.frame.up;
            let c = oriented(leaf_pts, [up.x, up.y, up.z]);
            io::write_ply_cloud(&dir.join("leaves.ply"), &c, &WriteOptions::default()).unwrap();
            let leaves_area = p.truth.frame.area_to_model(p.truth.total_leaf_area);
            so.target_points = Some(1_000_000);
            let q = synth::generate(&so).unwrap();
            let c = oriented(q.cloud.positions.clone(), [up.x, up.y, up.z]);
            io::write_ply_cloud(&dir.join("plant.ply"), &c, &WriteOptions::default()).unwrap();
            let plant_area = q
                .truth
                .frame
                .area_to_model(q.truth.total_leaf_area + q.truth.stem_area);
            let j = serde_json::json!({"leaves.ply": leaves_area, "plant.ply": plant_area,
                "note": "leaves.ply: first 100k leaf points (truncation cuts a few % of area off the last leaf); one-sided truth area in model units"});
            std::fs::write(
                dir.join("truth.json"),
                serde_json::to_string_pretty(&j).unwrap(),
            )
            .unwrap();
        }
        Some("run") => {
            let (c, _) =
                io::read_cloud(std::path::Path::new(&a[1]), &ReadOptions::default()).unwrap();
            let depth: u32 = a[2].parse().unwrap();
            let t = Instant::now();
            let oc = OrientedCloud::from_normals(
                c.positions.clone(),
                c.normals.clone().expect("normals"),
                12,
            )
            .unwrap();
            let pm = reconstruct(
                &oc,
                &PoissonOptions {
                    depth,
                    ..Default::default()
                },
            )
            .unwrap();
            let secs = t.elapsed().as_secs_f64();
            let (tm, _) = trim(&pm.mesh, &pm.density, &TrimOptions::default()).unwrap();
            let j = serde_json::json!({"time_s": secs, "area_untrimmed": pm.mesh.area(), "area_trimmed": tm.area(),
                "faces": pm.mesh.faces.len(), "report": pm.report});
            println!("{}", serde_json::to_string(&j).unwrap());
        }
        _ => eprintln!("usage: poisson_peer gen DIR | run CLOUD DEPTH"),
    }
}
