//! Reading and writing a whole sparse model folder (`sparse/0`).

use std::path::{Path, PathBuf};

use plantscan_core::io::write_atomic;
use plantscan_core::{Error, FormatProblem, Result};

use crate::model::Reconstruction;
use crate::{binary, text};

/// On-disk encoding of a sparse model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ModelFormat {
    /// `*.bin`.
    Binary,
    /// `*.txt`.
    Text,
}

impl ModelFormat {
    /// File extension.
    pub fn ext(self) -> &'static str {
        match self {
            ModelFormat::Binary => "bin",
            ModelFormat::Text => "txt",
        }
    }
}

/// What [`read_model`] found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ModelReadReport {
    /// The folder.
    pub dir: PathBuf,
    /// Encoding.
    pub format: ModelFormat,
    /// True when `rigs` and `frames` files were present and read (COLMAP
    /// 4.x model).
    pub rigs_and_frames: bool,
    /// Notes for the user.
    pub notes: Vec<String>,
}

/// Which encoding the folder holds: binary if `cameras.bin`, `images.bin`
/// and `points3D.bin` are all there, else text if the three `.txt` are;
/// `None` if neither set is complete.
pub fn detect_format(dir: &Path) -> Option<ModelFormat> {
    [ModelFormat::Binary, ModelFormat::Text]
        .into_iter()
        .find(|f| {
            ["cameras", "images", "points3D"]
                .iter()
                .all(|n| dir.join(format!("{n}.{}", f.ext())).is_file())
        })
}

fn read_bytes(p: &Path) -> Result<Vec<u8>> {
    std::fs::read(p).map_err(|e| Error::io(p, e))
}

fn read_string(p: &Path) -> Result<String> {
    let b = read_bytes(p)?;
    String::from_utf8(b)
        .map_err(|e| Error::format(p, FormatProblem::BadValue, format!("not UTF-8 text: {e}")))
}

/// Reads the model in `dir` (binary preferred), including COLMAP 4.x
/// `rigs`/`frames` when present, and checks its cross references
/// ([`Reconstruction::validate`]).
pub fn read_model(dir: &Path) -> Result<(Reconstruction, ModelReadReport)> {
    let format = detect_format(dir).ok_or_else(|| {
        Error::format(
            dir,
            FormatProblem::NotThisFormat,
            "not a COLMAP sparse model folder: needs cameras, images and points3D, all .bin or all .txt",
        )
    })?;
    let f = |n: &str| dir.join(format!("{n}.{}", format.ext()));
    let mut rec = Reconstruction::default();
    let mut notes = Vec::new();
    match format {
        ModelFormat::Binary => {
            rec.cameras = binary::read_cameras(&read_bytes(&f("cameras"))?, &f("cameras"))?;
            rec.images = binary::read_images(&read_bytes(&f("images"))?, &f("images"))?;
            rec.points3d = binary::read_points3d(&read_bytes(&f("points3D"))?, &f("points3D"))?;
        }
        ModelFormat::Text => {
            rec.cameras = text::read_cameras(&read_string(&f("cameras"))?, &f("cameras"))?;
            rec.images = text::read_images(&read_string(&f("images"))?, &f("images"))?;
            rec.points3d = text::read_points3d(&read_string(&f("points3D"))?, &f("points3D"))?;
        }
    }
    let (rigs, frames) = (f("rigs"), f("frames"));
    let rigs_and_frames = match (rigs.is_file(), frames.is_file()) {
        (true, true) => {
            match format {
                ModelFormat::Binary => {
                    rec.rigs = binary::read_rigs(&read_bytes(&rigs)?, &rigs)?;
                    rec.frames = binary::read_frames(&read_bytes(&frames)?, &frames)?;
                }
                ModelFormat::Text => {
                    rec.rigs = text::read_rigs(&read_string(&rigs)?, &rigs)?;
                    rec.frames = text::read_frames(&read_string(&frames)?, &frames)?;
                }
            }
            notes.push(format!(
                "COLMAP 4.x model: {} rigs and {} frames read; image poses are taken from images.{} (cam_from_world)",
                rec.rigs.len(),
                rec.frames.len(),
                format.ext()
            ));
            true
        }
        (false, false) => false,
        (r, _) => {
            notes.push(format!(
                "only {} is present; rigs and frames are ignored",
                if r { rigs.display() } else { frames.display() }
            ));
            false
        }
    };
    rec.validate(dir)?;
    Ok((
        rec,
        ModelReadReport {
            dir: dir.to_path_buf(),
            format,
            rigs_and_frames,
            notes,
        },
    ))
}

/// The files [`write_model`] writes for `rec`.
pub fn model_files(dir: &Path, rec: &Reconstruction, format: ModelFormat) -> Vec<PathBuf> {
    let mut names = vec!["cameras", "images", "points3D"];
    if !rec.rigs.is_empty() || !rec.frames.is_empty() {
        names.extend(["rigs", "frames"]);
    }
    names
        .iter()
        .map(|n| dir.join(format!("{n}.{}", format.ext())))
        .collect()
}

/// Writes `rec` into `dir` (created if missing), each file atomically,
/// never over a path in `protect`. `rigs`/`frames` are written only when the
/// model has some (COLMAP 3.8 ignores them; 4.x creates one rig per camera
/// when they are absent).
pub fn write_model(
    dir: &Path,
    rec: &Reconstruction,
    format: ModelFormat,
    protect: &[PathBuf],
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let files = model_files(dir, rec, format);
    for p in &files {
        let name = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        let bytes: Vec<u8> = match (format, name) {
            (ModelFormat::Binary, "cameras") => binary::write_cameras(rec),
            (ModelFormat::Binary, "images") => binary::write_images(rec),
            (ModelFormat::Binary, "points3D") => binary::write_points3d(rec),
            (ModelFormat::Binary, "rigs") => binary::write_rigs(rec),
            (ModelFormat::Binary, _) => binary::write_frames(rec),
            (ModelFormat::Text, "cameras") => text::write_cameras(rec).into_bytes(),
            (ModelFormat::Text, "images") => text::write_images(rec).into_bytes(),
            (ModelFormat::Text, "points3D") => text::write_points3d(rec).into_bytes(),
            (ModelFormat::Text, "rigs") => text::write_rigs(rec).into_bytes(),
            (ModelFormat::Text, _) => text::write_frames(rec).into_bytes(),
        };
        write_atomic(p, protect, |w| w.write_all(&bytes))?;
    }
    Ok(files)
}
