//! `plantscan colmap`: a COLMAP (or VisualSFM) workspace → the densest
//! cloud → the `measure` pipeline, with the up axis from the cameras and the
//! scale from `--scale` / `--known-distance`; `colmap convert` (text ↔
//! binary, like `colmap model_converter`) and `colmap analyze` (the counts
//! `colmap model_analyzer` prints). See docs/colmap.md.

use std::path::{Path, PathBuf};

use anyhow::Result;
use plantscan_colmap::frame::{self, KnownDistance, ScaleInfo};
use plantscan_colmap::io::{write_model, ModelFormat};
use plantscan_colmap::workspace;
use plantscan_colmap::{ModelStats, Reconstruction};
use plantscan_core::Error;
use serde_json::json;

use super::measure::{self, Units};
use super::segment;
use crate::exit::CliError;
use crate::progress::Stage;
use crate::Global;

/// File name of the bridge's report in the output folder.
pub const COLMAP_JSON: &str = "colmap.json";

/// Arguments of `plantscan colmap`.
#[derive(Debug, clap::Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_help = "Reads a COLMAP workspace (sparse/0 or sparse/, dense/fused.ply or dense/*/fused.ply, \
images/, database.db noted) or a VisualSFM folder (*.nvm + PMVS .ply), takes the densest cloud, \
sets the up axis from the cameras (cross-checked with the ground plane) and runs the `measure` \
pipeline. Writes what `measure` writes plus DIR/colmap.json (cloud used, up axis, scale source, \
warnings). SfM scale is arbitrary: lengths are in cm only with --scale or --known-distance.\n\n\
Examples:\n  \
plantscan colmap project/ --out traits/ --known-distance img_000.jpg img_018.jpg 42cm\n  \
plantscan colmap project/ --out traits/ --known-distance point:120 point:4411 10mm\n  \
plantscan colmap project/ --out traits/ --scale 3.7\n  \
plantscan colmap convert project/sparse/0 model_txt/ --output-type txt\n  \
plantscan --json colmap analyze project/sparse/0"
)]
pub struct Args {
    /// `convert` or `analyze` (without one: measure a workspace).
    #[command(subcommand)]
    pub action: Option<Action>,
    /// The workspace folder (or a model folder, or an .nvm file).
    #[arg(required = true)]
    pub workspace: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long, short, value_name = "DIR", required = true)]
    pub out: Option<PathBuf>,
    /// Centimetres per model unit.
    #[arg(long, value_name = "CM_PER_UNIT", allow_hyphen_values = true)]
    pub scale: Option<f64>,
    /// Units the model is in (when the SfM was scaled already).
    #[arg(long, value_enum, conflicts_with_all = ["scale", "known_distance"])]
    pub units: Option<Units>,
    /// A known distance: two ends (`IMAGE_NAME` / `image:NAME` = its camera
    /// centre, `point:ID` = a 3D point) and the length with units (mm, cm,
    /// m, in).
    #[arg(
        long,
        num_args = 3,
        value_names = ["A", "B", "LENGTH"],
        conflicts_with = "scale"
    )]
    pub known_distance: Option<Vec<String>>,
    /// Known up direction X,Y,Z (default: from the cameras).
    #[arg(long, value_parser = super::parse_vec3, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// Cleaning, segmentation method, PLY encoding (as `measure`).
    #[command(flatten)]
    pub seg: measure::SegmentFlags,
}

/// `colmap` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// Convert a sparse model between text and binary (like `colmap
    /// model_converter`); an .nvm input is converted to a COLMAP model.
    Convert(ConvertArgs),
    /// Print what `colmap model_analyzer` prints for a model.
    Analyze(AnalyzeArgs),
}

/// Model encodings on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OutputType {
    /// cameras.txt, images.txt, points3D.txt (+ rigs.txt, frames.txt).
    Txt,
    /// cameras.bin, images.bin, points3D.bin (+ rigs.bin, frames.bin).
    Bin,
}

/// Arguments of `plantscan colmap convert`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// Input model folder (text or binary) or .nvm file.
    pub input: PathBuf,
    /// Output folder (created if missing).
    pub output: PathBuf,
    /// Output encoding.
    #[arg(long, value_enum)]
    pub output_type: OutputType,
}

/// Arguments of `plantscan colmap analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// Model folder, workspace folder or .nvm file.
    pub model: PathBuf,
}

fn input_err(e: Error) -> anyhow::Error {
    anyhow::Error::new(e)
}

/// Loads cameras from a model folder, workspace or .nvm
/// (`plantscan_colmap::workspace::load_model`); returns the model, where it
/// came from and the reader's notes.
fn load_model(path: &Path) -> Result<(Reconstruction, String, Vec<String>)> {
    let m = workspace::load_model(path).map_err(input_err)?;
    Ok((m.rec, m.from, m.notes))
}

fn analyze(a: AnalyzeArgs, g: Global) -> Result<()> {
    let (rec, from, notes) = load_model(&a.model)?;
    let st = ModelStats::of(&rec);
    if g.json {
        return super::print_json(&json!({ "model": from, "stats": st, "notes": notes }));
    }
    if !g.quiet {
        for n in &notes {
            eprintln!("note: {n}");
        }
    }
    super::print_text(&st.to_text())
}

fn convert(a: ConvertArgs, g: Global) -> Result<()> {
    let (rec, from, notes) = load_model(&a.input)?;
    let format = match a.output_type {
        OutputType::Txt => ModelFormat::Text,
        OutputType::Bin => ModelFormat::Binary,
    };
    let mut protect: Vec<PathBuf> = ["cameras", "images", "points3D", "rigs", "frames"]
        .iter()
        .flat_map(|n| ["bin", "txt"].map(|e| a.input.join(format!("{n}.{e}"))))
        .filter(|p| p.is_file())
        .collect();
    if a.input.is_file() {
        protect.push(a.input.clone());
    }
    let files = write_model(&a.output, &rec, format, &protect)?;
    if g.json {
        return super::print_json(&json!({
            "input": from,
            "output": files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "stats": ModelStats::of(&rec),
            "notes": notes,
        }));
    }
    if !g.quiet {
        for n in &notes {
            eprintln!("note: {n}");
        }
        let st = ModelStats::of(&rec);
        println!(
            "{from}: {} cameras, {} images, {} points → {}",
            st.cameras,
            st.images,
            st.points,
            a.output.display()
        );
    }
    Ok(())
}

/// `--known-distance A B LENGTH` parsed.
fn known_distance(v: &[String]) -> Result<KnownDistance, Error> {
    let [a, b, len] = v else {
        return Err(Error::option("known-distance", "expects A B LENGTH"));
    };
    KnownDistance::parse(a, b, len)
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    match a.action {
        Some(Action::Convert(c)) => return convert(c, g),
        Some(Action::Analyze(c)) => return analyze(c, g),
        None => {}
    }
    let (Some(wsp), Some(out)) = (a.workspace.clone(), a.out.clone()) else {
        return Err(Error::option("workspace", "give WORKSPACE and --out DIR").into());
    };
    let kd = a
        .known_distance
        .as_deref()
        .map(known_distance)
        .transpose()?;
    let mut scale = match (a.scale, a.units) {
        (Some(s), _) => ScaleInfo::given(s)?,
        (None, Some(u)) => ScaleInfo::units(&format!("{u:?}").to_lowercase())?,
        _ => ScaleInfo::unknown(),
    };
    let opened = workspace::open_workspace(&wsp).map_err(input_err)?;
    let mut warnings = opened.warnings.clone();
    let chosen = &opened.chosen;
    let cams = opened.model.as_ref();
    if let Some(kd) = &kd {
        let Some(m) = cams else {
            return Err(Error::option(
                "known-distance",
                "needs a sparse model or .nvm (camera centres / 3D points)",
            )
            .into());
        };
        scale = frame::scale_from_known_distance(&m.rec, kd)?;
    }

    // The cloud.
    let stage = Stage::start("reading", g.quiet);
    let (cloud, read) = match opened.read_cloud() {
        Err(Error::Io { path, source }) => {
            return Err(CliError::Input(format!("cannot read {}: {source}", path.display())).into())
        }
        r => r?,
    };
    let label = chosen.path.clone();
    let read_s = stage.done();

    // Up axis: --up, else the cameras' (or the ground plane's when it agrees).
    let stage = Stage::start("checking the ground plane", g.quiet || a.up.is_some());
    let uc = frame::choose_up(
        a.up,
        cams.map(|m| &m.rec),
        &cloud.positions,
        cloud.colors.as_deref(),
    )?;
    stage.done();
    let (up, up_json) = (uc.up, uc.report);
    warnings.extend(uc.warnings);
    for w in &warnings {
        log::warn!("{w}");
    }

    let opts = segment::options(&measure::segment_args(&label, &out, up, a.seg))?;
    let mut outs: Vec<PathBuf> = measure::output_paths(&out).to_vec();
    outs.push(out.join(COLMAP_JSON));
    for o in &outs {
        segment::check_outputs(&label, &[o.as_path()])?;
    }
    let s = segment::segment_loaded(&label, cloud, read, read_s, &opts, g)?;
    let (t, _) = measure::measure_and_write(
        &label,
        &out,
        a.seg.ascii,
        "colmap",
        &opts,
        &s,
        scale.cm_per_unit,
        Some(false),
        g,
    )?;
    let report = opened.report_json(
        &up_json,
        s.result.up.map(|u| [u.x, u.y, u.z]),
        &scale,
        &warnings,
        &t,
    );
    let text = serde_json::to_string_pretty(&report)?;
    plantscan_core::io::write_atomic(&out.join(COLMAP_JSON), std::slice::from_ref(&label), |w| {
        w.write_all(text.as_bytes())?;
        w.write_all(b"\n")
    })?;
    if g.json {
        return super::print_text(&text);
    }
    if !g.quiet {
        println!(
            "cloud: {} ({:?}, {} points)",
            chosen.path.display(),
            chosen.kind,
            chosen.points
        );
        println!(
            "up: {}",
            up_json
                .get("source")
                .and_then(|v| v.as_str())
                .unwrap_or("estimated by the pipeline (no cameras)")
        );
        println!("scale: {}", scale.source);
        measure::print_summary(
            &label,
            &out,
            &s.result.segmentation.method,
            s.pipeline_s,
            &t,
            g,
        )?;
        println!("  → {}", out.join(COLMAP_JSON).display());
    }
    Ok(())
}
