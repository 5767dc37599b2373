//! `plantscan measure`: clean → segment → traits. Writes the labelled cloud
//! and report of `plantscan segment` plus `traits.json` / `traits.csv`
//! (`docs/traits.md`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plantscan_core::io;
use plantscan_core::report;
use plantscan_core::traits::PlantTraits;
use plantscan_core::Error;

use super::segment::{self, MethodName};
use crate::progress::Stage;
use crate::Global;

/// File name of the traits document in the output folder.
pub const TRAITS_JSON: &str = "traits.json";
/// File name of the traits table in the output folder.
pub const TRAITS_CSV: &str = "traits.csv";

/// Units a cloud can be declared in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Units {
    /// Millimetres (0.1 cm per unit).
    Mm,
    /// Centimetres (1 cm per unit).
    Cm,
    /// Metres (100 cm per unit).
    M,
}

impl Units {
    /// The unit's name as `report::cm_per_unit` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Units::Mm => "mm",
            Units::Cm => "cm",
            Units::M => "m",
        }
    }
}

/// Arguments of `plantscan measure`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Writes DIR/segmented.ply and DIR/segmentation.json (as `plantscan segment`), \
DIR/traits.json (plant and per-leaf traits: length, width, thesis Eq. 6.1/6.2 values, stipule, \
apex, partial flag, ...; leaf ids are the `leaf` values of segmented.ply) and DIR/traits.csv \
(one row per leaf plus a plant row). Lengths are in cm when the scale is known (--scale or \
--units), otherwise in model units; see docs/traits.md.\n\nExamples:\n  \
plantscan measure plant.ply --out traits/\n  \
plantscan measure scan.ply --out traits/ --units mm\n  \
plantscan --json measure sfm.ply --out traits/ --scale 0.37 --up 0,1,0"
)]
pub struct Args {
    /// Input cloud (.ply, .pcd, .xyz/.txt/.csv/.pts).
    pub cloud: PathBuf,
    /// Output folder (created if missing).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// Scale, up axis and segmentation (shared with `batch`).
    #[command(flatten)]
    pub opts: MeasureFlags,
    /// Also write DIR/leaves.ply: the trimmed Poisson mesh of every leaf
    /// (per-face int `leaf`).
    #[arg(long)]
    pub meshes: bool,
    /// Skip the leaf-area stage (area stays null).
    #[arg(long, conflicts_with = "meshes")]
    pub no_area: bool,
}

/// The options of `measure` that change its results, shared with `batch`
/// (which stores them in `batch.json` to know when a result is stale).
#[derive(Debug, Clone, clap::Args)]
pub struct MeasureFlags {
    /// Centimetres per model unit (lengths then in cm).
    #[arg(
        long,
        value_name = "CM_PER_UNIT",
        allow_hyphen_values = true,
        conflicts_with = "units"
    )]
    pub scale: Option<f64>,
    /// Units the cloud is in (lengths then in cm).
    #[arg(long, value_enum)]
    pub units: Option<Units>,
    /// Known up direction X,Y,Z (default: from the ground, else estimated).
    #[arg(long, value_parser = super::parse_vec3, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// Cleaning, segmentation method, PLY encoding (shared with `colmap`).
    #[command(flatten)]
    pub seg: SegmentFlags,
}

/// Cleaning, segmentation method and PLY encoding: the flags `measure`,
/// `batch` and `colmap` share.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct SegmentFlags {
    /// Segment the cloud as it is: no ground, pot or outlier removal.
    #[arg(long)]
    pub no_clean: bool,
    /// Segmentation method.
    #[arg(long, value_enum, default_value = "auto")]
    pub method: MethodName,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
}

impl MeasureFlags {
    /// Centimetres per model unit from `--scale` / `--units` (`None` =
    /// model units); a non-finite or non-positive scale is an option error.
    pub fn cm_per_unit(&self) -> Result<Option<f64>, Error> {
        report::resolve_scale(self.scale, self.units.map(Units::name))
    }
}

/// File name of the leaf meshes in the output folder.
pub const LEAVES_PLY: &str = "leaves.ply";

pub use plantscan_core::report::{fill_leaf_areas, measure_segmented, trait_table, traits_csv};

/// What [`measure_into`] produced.
pub struct Measured {
    /// The traits (as in `traits.json`).
    pub traits: PlantTraits,
    /// `traits.json` as written.
    pub json: String,
    /// Segmentation method used.
    pub method: String,
    /// Seconds spent in the pipeline (cleaning and segmentation).
    pub pipeline_s: f64,
}

/// Reads `a.cloud`, measures it and writes the four outputs into `a.out`
/// (what `plantscan measure` does before printing; `plantscan batch` calls
/// it once per input).
pub fn measure_into(a: &Args, g: Global) -> Result<Measured> {
    let scale = a.opts.cm_per_unit()?;
    let sa = segment_args(&a.cloud, &a.out, a.opts.up, a.opts.seg);
    let opts = segment::options(&sa)?;
    let mut outs = output_paths(&a.out).to_vec();
    if a.meshes {
        outs.push(a.out.join(LEAVES_PLY));
    }
    segment::check_outputs(
        &a.cloud,
        &outs.iter().map(PathBuf::as_path).collect::<Vec<_>>(),
    )?;
    let s = segment::read_and_segment(&a.cloud, &opts, g)?;
    let area = (!a.no_area).then_some(a.meshes);
    let (traits, json) = measure_and_write(
        &a.cloud,
        &a.out,
        a.opts.seg.ascii,
        "measure",
        &opts,
        &s,
        scale,
        area,
        g,
    )?;
    Ok(Measured {
        traits,
        json,
        method: s.result.segmentation.method.clone(),
        pipeline_s: s.pipeline_s,
    })
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let m = measure_into(&a, g)?;
    if g.json {
        return super::print_text(&m.json);
    }
    print_summary(&a.cloud, &a.out, &m.method, m.pipeline_s, &m.traits, g)
}

/// The `plantscan segment` arguments `measure` (and `batch`, `colmap`)
/// run with.
pub fn segment_args(
    cloud: &Path,
    out: &Path,
    up: Option<[f64; 3]>,
    f: SegmentFlags,
) -> segment::Args {
    segment::Args {
        cloud: cloud.to_path_buf(),
        out: out.to_path_buf(),
        method: f.method,
        radius: None,
        min_points: None,
        up,
        no_clean: f.no_clean,
        ascii: f.ascii,
    }
}

/// The four files `measure` writes in `dir`.
pub fn output_paths(dir: &Path) -> [PathBuf; 4] {
    [
        dir.join(segment::PLY_NAME),
        dir.join(segment::JSON_NAME),
        dir.join(TRAITS_JSON),
        dir.join(TRAITS_CSV),
    ]
}

/// Measures the traits of a segmented cloud and writes the `segment`
/// outputs plus `traits.json` / `traits.csv` into `out`, never over
/// `input`; returns the traits and the traits document's text. `area`:
/// `None` skips the leaf areas, `Some(meshes)` fills them and with `true`
/// also writes `leaves.ply`. Shared by `measure`, `batch` and `colmap`.
#[allow(clippy::too_many_arguments)]
pub fn measure_and_write(
    input: &Path,
    out: &Path,
    ascii: bool,
    command: &str,
    opts: &plantscan_core::pipeline::SegmentPipelineOptions,
    s: &segment::Segmented,
    scale: Option<f64>,
    area: Option<bool>,
    g: Global,
) -> Result<(PlantTraits, String)> {
    let stage = Stage::start("measuring traits", g.quiet);
    let mut t = measure_segmented(&s.cloud, &s.result, scale)
        .with_context(|| input.display().to_string())?;
    stage.done();
    let leaf_meshes = if let Some(meshes) = area {
        let stage = Stage::start("leaf areas", g.quiet);
        let m = fill_leaf_areas(&mut t, &s.cloud, &s.result, meshes)
            .with_context(|| input.display().to_string())?;
        stage.done();
        Some(m)
    } else {
        None
    };

    segment::write_segment_outputs(input, out, ascii, command, opts, s, g)?;
    let [_, _, tj, tc] = output_paths(out);
    let protect = [input.to_path_buf()];
    let text = serde_json::to_string_pretty(&t)?;
    io::write_atomic(&tj, &protect, |w| {
        w.write_all(text.as_bytes())?;
        w.write_all(b"\n")
    })?;
    let csv = traits_csv(&t);
    io::write_atomic(&tc, &protect, |w| w.write_all(csv.as_bytes()))?;
    if let (Some(true), Some(m)) = (area, &leaf_meshes) {
        let wo = io::WriteOptions {
            encoding: if ascii {
                io::PlyEncoding::Ascii
            } else {
                io::PlyEncoding::default()
            },
            protect: protect.to_vec(),
            comments: vec![format!(
                "plantscan {command}: trimmed screened Poisson leaf meshes"
            )],
        };
        io::write_ply_mesh(&out.join(LEAVES_PLY), m, &wo)?;
    }
    Ok((t, text))
}

/// Prints the human summary of a measurement (nothing with `--quiet`).
pub fn print_summary(
    input: &Path,
    out: &Path,
    method: &str,
    pipeline_s: f64,
    t: &PlantTraits,
    g: Global,
) -> Result<()> {
    if !g.quiet {
        println!(
            "{}: {} ({}, {:.2} s)",
            input.display(),
            method,
            t.units,
            pipeline_s + t.method.timings.get("total").copied().unwrap_or(0.0)
        );
        super::print_text(&trait_table(t))?;
        let list: Vec<String> = output_paths(out)
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        println!("  → {}", list.join(", "));
    }
    Ok(())
}
