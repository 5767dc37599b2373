//! Writes a synthetic COLMAP workspace (see
//! `plantscan_colmap::synthetic::write_synthetic_workspace`):
//! `cargo run -p plantscan-colmap --example synthetic_workspace -- OUT_DIR [SEED] [POINTS]`.
//! Used by `scripts/test-colmap.sh`.

use std::path::PathBuf;
use std::process::ExitCode;

use plantscan_colmap::synthetic::{synthetic_model, write_synthetic_workspace, SyntheticOptions};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first().map(PathBuf::from) else {
        eprintln!("usage: synthetic_workspace OUT_DIR [SEED] [POINTS]");
        return ExitCode::from(2);
    };
    let mut o = SyntheticOptions::default();
    if let Some(s) = args.get(1).and_then(|s| s.parse().ok()) {
        o.seed = s;
        o.plant.seed = s;
        o.plant.transform = Some(plantscan_core::synth::Similarity::random(s + 100));
    }
    if let Some(n) = args.get(2).and_then(|s| s.parse().ok()) {
        o.points = n;
    }
    match synthetic_model(&o).and_then(|m| write_synthetic_workspace(&out, &m).map(|f| (m, f))) {
        Ok((m, files)) => {
            println!(
                "{}: {} images, {} points, {} fused points, {} files",
                out.display(),
                m.rec.images.len(),
                m.rec.points3d.len(),
                m.plant.cloud.len(),
                files.len()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
