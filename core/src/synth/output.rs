//! Writing a synthetic plant to disk: `plant.ply`, `truth.ply`, `truth.json`.
//!
//! A minimal private binary little-endian PLY writer (`double x y z`,
//! `uchar red green blue`, optional `int` properties); each file is written to
//! a temporary sibling and renamed into place, so readers never see a
//! half-written file and only the three named files are ever replaced.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

use super::SynthPlant;

/// Writes `bytes` to `path` atomically (temporary sibling + rename).
fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp: PathBuf = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let f = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
        write(&mut w)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Writes a binary PLY of the plant's points, with `organ` and `leaf` int
/// properties when `labels` is true.
fn write_ply(path: &Path, plant: &SynthPlant, labels: bool) -> Result<()> {
    let cloud = &plant.cloud;
    let n = cloud.len();
    let colors = cloud.colors.as_deref();
    write_atomic(path, |w| {
        let mut header = String::new();
        header.push_str("ply\nformat binary_little_endian 1.0\n");
        header.push_str("comment plantscan synthetic plant (plantscan_core::synth)\n");
        header.push_str(&format!(
            "comment species {} stage {} seed {}\n",
            plant.truth.species, plant.truth.stage, plant.truth.seed
        ));
        header.push_str(&format!("comment units {}\n", plant.truth.frame.units));
        header.push_str(&format!("element vertex {n}\n"));
        header.push_str("property double x\nproperty double y\nproperty double z\n");
        if colors.is_some() {
            header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
        }
        if labels {
            header.push_str("property int organ\nproperty int leaf\n");
        }
        header.push_str("end_header\n");
        w.write_all(header.as_bytes())?;
        let rec = 24 + if colors.is_some() { 3 } else { 0 } + if labels { 8 } else { 0 };
        let mut buf = Vec::with_capacity(rec * 8192);
        for start in (0..n).step_by(8192) {
            buf.clear();
            for i in start..(start + 8192).min(n) {
                let p = &cloud.positions[i];
                buf.extend_from_slice(&p.x.to_le_bytes());
                buf.extend_from_slice(&p.y.to_le_bytes());
                buf.extend_from_slice(&p.z.to_le_bytes());
                if let Some(c) = colors {
                    for ch in c[i] {
                        buf.push((ch.clamp(0.0, 1.0) * 255.0).round() as u8);
                    }
                }
                if labels {
                    buf.extend_from_slice(&(plant.organ[i] as i32).to_le_bytes());
                    buf.extend_from_slice(&(plant.leaf[i] as i32).to_le_bytes());
                }
            }
            w.write_all(&buf)?;
        }
        Ok(())
    })
}

/// Writes `dir/plant.ply` (the cloud: `double x y z`, `uchar red green
/// blue`, binary little-endian), `dir/truth.ply` (the same points plus `int
/// organ` and `int leaf`) and `dir/truth.json` (the [`super::Truth`],
/// pretty-printed). Creates `dir` if needed. Other files in `dir` are left
/// alone; the three files are replaced atomically.
pub fn write_plant(dir: &Path, plant: &SynthPlant) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_ply(&dir.join("plant.ply"), plant, false)?;
    write_ply(&dir.join("truth.ply"), plant, true)?;
    let json = plant.truth.to_json();
    write_atomic(&dir.join("truth.json"), |w| {
        w.write_all(json.as_bytes())?;
        w.write_all(b"\n")
    })
}
