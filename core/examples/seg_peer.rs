//! Timings of plantscan's DBSCAN and Euclidean clustering on one PLY file,
//! for the side-by-side peer comparison (`bench/peer_dbscan.sh`).
//!
//! ```text
//! cargo run --release -p plantscan-core --example seg_peer -- CLOUD.PLY OUT_DIR [--eps E] [--min-pts M] [--repeat N]
//! ```
//!
//! Timed (best of N): `dbscan::cluster_points` (grid DBSCAN from the raw
//! points), `dbscan::segment` (+ stem/leaf mapping), `euclidean::components`
//! (radius-graph components) and `euclidean::segment` — all with the
//! given `eps`, none building a k-d tree.
//!
//! Prints one JSON object (parameters, best-of-N wall times in seconds) and
//! writes `OUT_DIR/dbscan_labels.txt` (raw DBSCAN cluster per point, -1 =
//! noise) and `OUT_DIR/euclidean_labels.txt` (radius-graph component per
//! point at radius `eps`: DBSCAN with `min_pts = 1`). Without `--eps`, the
//! automatic DBSCAN eps is used (and reported) so the peers can reuse it.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use plantscan_core::io::{read_cloud, ReadOptions};
use plantscan_core::segment::euclidean::NOISE;
use plantscan_core::segment::{dbscan, euclidean};
use plantscan_core::spatial::SpatialIndex;

fn best_of<T>(n: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..n.max(1) {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.expect("at least one run"))
}

fn write_labels(path: &PathBuf, labels: &[u32]) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    for &l in labels {
        if l == NOISE {
            writeln!(w, "-1")?;
        } else {
            writeln!(w, "{l}")?;
        }
    }
    w.flush()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 2 {
        eprintln!("usage: seg_peer CLOUD.PLY OUT_DIR [--eps E] [--min-pts M] [--repeat N]");
        std::process::exit(2);
    }
    let (input, out) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]));
    let mut eps: Option<f64> = None;
    let mut min_pts = dbscan::DEFAULT_MIN_PTS;
    let mut repeat = 3;
    let mut i = 2;
    while i + 1 < args.len() {
        match args[i].as_str() {
            "--eps" => eps = Some(args[i + 1].parse()?),
            "--min-pts" => min_pts = args[i + 1].parse()?,
            "--repeat" => repeat = args[i + 1].parse()?,
            other => return Err(format!("unknown option {other}").into()),
        }
        i += 2;
    }
    std::fs::create_dir_all(&out)?;
    let (cloud, _) = read_cloud(&input, &ReadOptions::default())?;
    let pts = &cloud.positions;
    let index = SpatialIndex::new(pts);
    let (eps_time, eps) = match eps {
        Some(e) => (0.0, e),
        None => {
            let t = Instant::now();
            let e = dbscan::auto_eps(&index, min_pts).eps;
            (t.elapsed().as_secs_f64(), e)
        }
    };
    drop(index);
    // DBSCAN: everything from the raw points to the labels (what the peers
    // time: they build their k-d trees inside the call; plantscan builds
    // its grid), and the full segmentation with the stem/leaf mapping.
    let (t_dbscan, clustering) = best_of(repeat, || dbscan::cluster_points(pts, eps, min_pts));
    let dopts = dbscan::DbscanOptions::new(eps, min_pts);
    let (t_dbscan_seg, _) = best_of(repeat, || dbscan::segment(pts, &dopts).unwrap());
    // Euclidean clustering = radius-graph components at eps.
    let (t_comp, comps) = best_of(repeat, || euclidean::components(pts, eps));
    let eopts = euclidean::EuclideanOptions::with_radius(eps);
    let (t_eu_seg, seg) = best_of(repeat, || euclidean::segment(pts, &eopts).unwrap());
    write_labels(&out.join("dbscan_labels.txt"), &clustering.labels)?;
    write_labels(&out.join("euclidean_labels.txt"), &comps.labels)?;
    let core = clustering.core.iter().filter(|&&c| c).count();
    println!(
        "{}",
        serde_json::json!({
            "points": pts.len(),
            "threads": rayon::current_num_threads(),
            "eps": eps,
            "min_pts": min_pts,
            "auto_eps_seconds": eps_time,
            "dbscan_seconds": t_dbscan,
            "dbscan_segment_seconds": t_dbscan_seg,
            "dbscan_clusters": clustering.count,
            "dbscan_core_points": core,
            "euclidean_components_seconds": t_comp,
            "euclidean_segment_seconds": t_eu_seg,
            "euclidean_components": comps.count(),
            "euclidean_leaves_min10": seg.leaf_count(),
        })
    );
    Ok(())
}
