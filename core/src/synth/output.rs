//! Writing a synthetic plant to disk: `plant.ply`, `truth.ply`, `truth.json`,
//! through the project's PLY writer ([`crate::io::write_ply_cloud`]) and
//! atomic writes ([`crate::io::write_atomic`]: temporary sibling + rename, so
//! readers never see a half-written file and only the three named files are
//! ever replaced).

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::io::{write_atomic, write_ply_cloud, WriteOptions};

use super::SynthPlant;

/// Writes `dir/plant.ply` (the cloud: `double x y z`, `uchar red green
/// blue`, binary little-endian), `dir/truth.ply` (the same points plus `int
/// organ` and `int leaf`) and `dir/truth.json` (the [`super::Truth`],
/// pretty-printed). Creates `dir` if needed. Other files in `dir` are left
/// alone; the three files are replaced atomically.
pub fn write_plant(dir: &Path, plant: &SynthPlant) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let t = &plant.truth;
    let opts = WriteOptions {
        comments: vec![
            "plantscan synthetic plant (plantscan_core::synth)".to_string(),
            format!("species {} stage {} seed {}", t.species, t.stage, t.seed),
            format!("units {}", t.frame.units),
        ],
        ..WriteOptions::default()
    };
    write_ply_cloud(&dir.join("plant.ply"), &plant.cloud, &opts)?;
    let mut labelled_opts = opts.clone();
    labelled_opts
        .comments
        .push("organ: 0 background, 1 stem/petiole, 2 leaf blade, 3 outlier; leaf: id or 0".into());
    write_ply_cloud(
        &dir.join("truth.ply"),
        &plant.labelled_cloud(),
        &labelled_opts,
    )?;
    let json = t.to_json();
    write_atomic(&dir.join("truth.json"), &[], |w: &mut dyn Write| {
        w.write_all(json.as_bytes())?;
        w.write_all(b"\n")
    })
}
