//! Phase timings of the Euclidean and DBSCAN baselines on one PLY file
//! (development aid; the reported numbers come from the criterion bench
//! `segment` and `bench/peer_dbscan.sh`).
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_phases -- CLOUD.PLY EPS RADIUS [REPEAT] [tree]
//! ```

use std::time::Instant;

use plantscan_core::io::{read_cloud, ReadOptions};
use plantscan_core::segment::{dbscan, euclidean};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let (cloud, _) = read_cloud(std::path::Path::new(&a[0]), &ReadOptions::default())?;
    let eps: f64 = a[1].parse()?;
    let r: f64 = a[2].parse()?;
    let repeat: usize = a.get(3).map_or(Ok(3), |s| s.parse())?;
    let pts = &cloud.positions;
    for _ in 0..repeat {
        let t = Instant::now();
        let c = dbscan::cluster_points(pts, eps, 10);
        let tc = t.elapsed().as_secs_f64();
        if a.get(4).is_some_and(|m| m == "grid") {
            println!("cluster_points {tc:.3}");
            continue;
        }
        let e = euclidean::segment(pts, &euclidean::EuclideanOptions::with_radius(r))?;
        let d = dbscan::segment(pts, &dbscan::DbscanOptions::new(eps, 10))?;
        println!(
            "dbscan::cluster_points {tc:.3} ({} clusters) | euclidean {:?} | dbscan {:?}",
            c.count, e.timings, d.timings
        );
    }
    Ok(())
}
