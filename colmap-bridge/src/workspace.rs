//! Finding what a COLMAP (or VisualSFM) workspace folder holds, and
//! choosing the densest cloud.
//!
//! Looked for, relative to the folder: a sparse model in `.` itself,
//! `sparse/0`, `sparse/`, `sparse/N` (lowest N), `dense/sparse`,
//! `dense/N/sparse`; fused clouds `fused.ply`, `dense/fused.ply`,
//! `dense/*/fused.ply` (each with its `.vis` when present); `images/`,
//! `database.db` (noted, not read), `stereo/depth_maps`,
//! `stereo/normal_maps` (also under `dense/` and `dense/*/`); a VisualSFM
//! `*.nvm` with its PMVS clouds (`*.nvm.cmvs/*/models/*.ply`, `*.ply`
//! beside it).

use std::path::{Path, PathBuf};

use plantscan_core::io::ply::parse_ply_header;
use plantscan_core::{Error, FormatProblem, Result};

use crate::io::detect_format;

/// Where a cloud comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum CloudKind {
    /// COLMAP `stereo_fusion` output.
    Fused,
    /// PMVS/CMVS output next to a VisualSFM `.nvm`.
    Pmvs,
    /// The sparse model's 3D points.
    Sparse,
    /// The points of a VisualSFM `.nvm`.
    NvmSparse,
}

/// One cloud found in the workspace.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CloudCandidate {
    /// The file (PLY) or model folder (sparse) or `.nvm`.
    pub path: PathBuf,
    /// Kind.
    pub kind: CloudKind,
    /// Number of points (from the header).
    pub points: u64,
    /// `fused.ply.vis` beside a fused cloud, if present.
    pub vis: Option<PathBuf>,
}

/// What a workspace folder holds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Workspace {
    /// The folder given.
    pub root: PathBuf,
    /// The sparse model folder used for cameras (first found).
    pub sparse_model: Option<PathBuf>,
    /// Other sparse model folders found (not used).
    pub other_models: Vec<PathBuf>,
    /// A VisualSFM `.nvm` file.
    pub nvm: Option<PathBuf>,
    /// `images/`.
    pub images_dir: Option<PathBuf>,
    /// `database.db` (found; not read).
    pub database: Option<PathBuf>,
    /// Depth-map files (`*.bin`) found.
    pub depth_maps: usize,
    /// Normal-map files (`*.bin`) found.
    pub normal_maps: usize,
    /// Every cloud found, densest first.
    pub clouds: Vec<CloudCandidate>,
    /// Warnings for the user (sparse-only cloud, ...).
    pub warnings: Vec<String>,
}

impl Workspace {
    /// The densest cloud.
    pub fn densest(&self) -> Option<&CloudCandidate> {
        self.clouds.first()
    }
}

fn subdirs(p: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(p)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn files_with_ext(p: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(p)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.is_file() && p.extension().and_then(|e| e.to_str()) == Some(ext))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Vertex count of a PLY file from its header.
pub fn ply_vertex_count(path: &Path) -> Result<u64> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut buf = Vec::with_capacity(1 << 16);
    f.by_ref()
        .take(1 << 16)
        .read_to_end(&mut buf)
        .map_err(|e| Error::io(path, e))?;
    let (h, _) = parse_ply_header(&buf).map_err(|e| match e {
        Error::Format {
            problem, detail, ..
        } => Error::format(path, problem, detail),
        other => other,
    })?;
    Ok(h.elements.get("vertex").map_or(0, |e| e.count as u64))
}

/// Number of 3D points of a sparse model from its `points3D` header
/// (binary) or data lines (text).
pub fn sparse_point_count(dir: &Path) -> Result<u64> {
    match detect_format(dir) {
        Some(crate::ModelFormat::Binary) => {
            use std::io::Read;
            let p = dir.join("points3D.bin");
            let mut b = [0u8; 8];
            std::fs::File::open(&p)
                .and_then(|mut f| f.read_exact(&mut b))
                .map_err(|e| Error::io(&p, e))?;
            Ok(u64::from_le_bytes(b))
        }
        Some(crate::ModelFormat::Text) => {
            let p = dir.join("points3D.txt");
            let s = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
            Ok(s.lines()
                .filter(|l| {
                    let l = l.trim();
                    !l.is_empty() && !l.starts_with('#')
                })
                .count() as u64)
        }
        None => Err(Error::format(
            dir,
            FormatProblem::NotThisFormat,
            "not a sparse model",
        )),
    }
}

fn count_bins(dirs: &[PathBuf], sub: &str) -> usize {
    dirs.iter()
        .map(|d| files_with_ext(&d.join("stereo").join(sub), "bin").len())
        .sum()
}

/// Looks through `root` (see the [module docs](self)).
pub fn discover(root: &Path) -> Result<Workspace> {
    if !root.is_dir() {
        return Err(Error::io(
            root,
            std::io::Error::new(std::io::ErrorKind::NotFound, "not a folder"),
        ));
    }
    let mut models = vec![
        root.to_path_buf(),
        root.join("sparse/0"),
        root.join("sparse"),
    ];
    models.extend(
        subdirs(&root.join("sparse"))
            .into_iter()
            .filter(|d| d.file_name() != Some("0".as_ref())),
    );
    let dense = root.join("dense");
    let dense_dirs: Vec<PathBuf> = std::iter::once(dense.clone())
        .chain(subdirs(&dense))
        .collect();
    models.extend(dense_dirs.iter().map(|d| d.join("sparse")));
    let found: Vec<PathBuf> = models
        .into_iter()
        .filter(|d| detect_format(d).is_some())
        .collect();

    let mut clouds = Vec::new();
    let mut warnings = Vec::new();
    let mut fused = vec![root.join("fused.ply")];
    fused.extend(dense_dirs.iter().map(|d| d.join("fused.ply")));
    for f in fused.into_iter().filter(|f| f.is_file()) {
        match ply_vertex_count(&f) {
            Ok(n) => {
                let vis = f.with_file_name("fused.ply.vis");
                clouds.push(CloudCandidate {
                    path: f,
                    kind: CloudKind::Fused,
                    points: n,
                    vis: vis.is_file().then_some(vis),
                });
            }
            Err(e) => warnings.push(format!("skipping unreadable cloud: {e}")),
        }
    }
    let nvms = files_with_ext(root, "nvm");
    if nvms.len() > 1 {
        warnings.push(format!(
            "{} .nvm files; using {}",
            nvms.len(),
            nvms[0].display()
        ));
    }
    let nvm = nvms.first().cloned();
    if let Some(nv) = &nvm {
        let mut plys = files_with_ext(root, "ply");
        plys.retain(|p| p.file_name() != Some("fused.ply".as_ref()));
        let cmvs = PathBuf::from(format!("{}.cmvs", nv.display()));
        for d in subdirs(&cmvs) {
            plys.extend(files_with_ext(&d.join("models"), "ply"));
        }
        for p in plys {
            match ply_vertex_count(&p) {
                Ok(n) => clouds.push(CloudCandidate {
                    path: p,
                    kind: CloudKind::Pmvs,
                    points: n,
                    vis: None,
                }),
                Err(e) => warnings.push(format!("skipping unreadable cloud: {e}")),
            }
        }
        if let Ok(n) = crate::nvm::point_count(nv) {
            clouds.push(CloudCandidate {
                path: nv.clone(),
                kind: CloudKind::NvmSparse,
                points: n,
                vis: None,
            });
        }
    }
    if let Some(m) = found.first() {
        match sparse_point_count(m) {
            Ok(n) => clouds.push(CloudCandidate {
                path: m.clone(),
                kind: CloudKind::Sparse,
                points: n,
                vis: None,
            }),
            Err(e) => warnings.push(format!("sparse model points unreadable: {e}")),
        }
    }
    clouds.sort_by_key(|c| std::cmp::Reverse(c.points));
    if let Some(c) = clouds.first() {
        if matches!(c.kind, CloudKind::Sparse | CloudKind::NvmSparse) {
            warnings.push(format!(
                "only a sparse cloud ({} points): traits from sparse SfM points are rough; run dense reconstruction (stereo_fusion) for measurements",
                c.points
            ));
        }
    }
    if found.is_empty() && nvm.is_none() {
        warnings.push(
            "no sparse model and no .nvm: no cameras, so no up axis or camera-based scale".into(),
        );
    }
    let mut dirs = vec![root.to_path_buf()];
    dirs.extend(dense_dirs.iter().cloned());
    let images = [root.join("images"), dense.join("images")]
        .into_iter()
        .find(|p| p.is_dir());
    let db = root.join("database.db");
    Ok(Workspace {
        root: root.to_path_buf(),
        sparse_model: found.first().cloned(),
        other_models: found.iter().skip(1).cloned().collect(),
        nvm,
        images_dir: images,
        database: db.is_file().then_some(db),
        depth_maps: count_bins(&dirs, "depth_maps"),
        normal_maps: count_bins(&dirs, "normal_maps"),
        clouds,
        warnings,
    })
}

/// A sparse model and where it came from ([`load_model`]).
#[derive(Debug, Clone)]
pub struct LoadedModel {
    /// The model.
    pub rec: crate::Reconstruction,
    /// The folder or file it was read from (`(VisualSFM)` after an .nvm).
    pub from: String,
    /// The reader's notes (e.g. an .nvm with more than one model).
    pub notes: Vec<String>,
}

/// Loads the cameras of a model folder (text or binary), a workspace
/// (its [`Workspace::sparse_model`], else its .nvm) or an `.nvm` file.
pub fn load_model(path: &Path) -> Result<LoadedModel> {
    if path.is_file()
        && path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("nvm"))
    {
        let m = crate::nvm::read_nvm(path)?;
        let mut notes = Vec::new();
        if m.more_models {
            notes.push("the .nvm holds more than one model; only the first is used".into());
        }
        return Ok(LoadedModel {
            rec: m.to_reconstruction(),
            from: format!("{} (VisualSFM)", path.display()),
            notes,
        });
    }
    if detect_format(path).is_some() {
        let (rec, rep) = crate::io::read_model(path)?;
        return Ok(LoadedModel {
            rec,
            from: path.display().to_string(),
            notes: rep.notes,
        });
    }
    let ws = discover(path)?;
    if let Some(m) = &ws.sparse_model {
        let (rec, rep) = crate::io::read_model(m)?;
        return Ok(LoadedModel {
            rec,
            from: m.display().to_string(),
            notes: rep.notes,
        });
    }
    if let Some(n) = &ws.nvm {
        return load_model(n);
    }
    Err(Error::format(
        path,
        FormatProblem::NotThisFormat,
        "no COLMAP sparse model (cameras/images/points3D .bin or .txt) and no .nvm found",
    ))
}

/// A workspace as `plantscan colmap` opens it ([`open_workspace`]).
#[derive(Debug, Clone)]
pub struct OpenedWorkspace {
    /// The folder searched (the parent when a file was given).
    pub root: PathBuf,
    /// What discovery found.
    pub workspace: Workspace,
    /// The densest cloud ([`Workspace::densest`]).
    pub chosen: CloudCandidate,
    /// The sparse model or .nvm, when there is one.
    pub model: Option<LoadedModel>,
    /// Discovery warnings, then the model's notes.
    pub warnings: Vec<String>,
}

/// Discovers the workspace at `path` (a folder, or a file in it), picks the
/// densest cloud and loads the cameras; errors when no cloud is found.
pub fn open_workspace(path: &Path) -> Result<OpenedWorkspace> {
    let root = if path.is_file() {
        path.parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| ".".into())
    } else {
        path.to_path_buf()
    };
    let ws = discover(&root)?;
    let mut warnings = ws.warnings.clone();
    let Some(chosen) = ws.densest().cloned() else {
        return Err(Error::format(
            &root,
            FormatProblem::NotThisFormat,
            "no cloud found: no fused.ply, no PMVS .ply, no sparse model, no .nvm",
        ));
    };
    let model = if ws.sparse_model.is_some() || ws.nvm.is_some() {
        Some(load_model(&root)?)
    } else {
        None
    };
    if let Some(m) = &model {
        warnings.extend(m.notes.iter().cloned());
    }
    Ok(OpenedWorkspace {
        root,
        workspace: ws,
        chosen,
        model,
        warnings,
    })
}

impl OpenedWorkspace {
    /// The `colmap.json` document of `plantscan colmap` (also what
    /// `plantscan.measure_colmap` returns in Python): the workspace found,
    /// the cloud used, the up axis (`up` = [`crate::frame::UpChoice::report`],
    /// `pipeline_up` = the axis the pipeline measured with), the scale, all
    /// warnings and the traits.
    pub fn report_json(
        &self,
        up: &serde_json::Value,
        pipeline_up: Option<[f64; 3]>,
        scale: &crate::frame::ScaleInfo,
        warnings: &[String],
        traits: &impl serde::Serialize,
    ) -> serde_json::Value {
        let ws = &self.workspace;
        serde_json::json!({
            "workspace": self.root.display().to_string(),
            "cloud": self.chosen,
            "clouds_found": ws.clouds,
            "sparse_model": ws.sparse_model,
            "images_dir": ws.images_dir,
            "database": ws.database,
            "depth_maps": ws.depth_maps,
            "normal_maps": ws.normal_maps,
            "up": up,
            "pipeline_up": pipeline_up,
            "scale": scale,
            "warnings": warnings,
            "traits": traits,
        })
    }

    /// Reads the chosen cloud as `plantscan colmap` does: a fused or PMVS
    /// `.ply` with non-finite rows kept in place, a sparse cloud from the
    /// model's 3D points.
    pub fn read_cloud(
        &self,
    ) -> Result<(plantscan_core::PointCloud, plantscan_core::io::ReadReport)> {
        use plantscan_core::io::{self, Format, NonFinitePolicy, ReadOptions, ReadReport};
        match (self.chosen.kind, &self.model) {
            (CloudKind::Fused | CloudKind::Pmvs, _) => {
                let ropts = ReadOptions {
                    non_finite: NonFinitePolicy::Keep,
                    ..Default::default()
                };
                io::read_cloud(&self.chosen.path, &ropts)
            }
            (CloudKind::Sparse | CloudKind::NvmSparse, Some(m)) => {
                let c = m.rec.to_cloud();
                let mut r = ReadReport::new(&self.chosen.path, Format::Ply);
                r.points_in_file = c.len();
                Ok((c, r))
            }
            (CloudKind::Sparse | CloudKind::NvmSparse, None) => Err(Error::InvalidInput(format!(
                "{}: a sparse cloud without its model",
                self.chosen.path.display()
            ))),
        }
    }
}
