//! `plantscan measure`: clean → segment → traits. Writes the labelled cloud
//! and report of `plantscan segment` plus `traits.json` / `traits.csv`
//! (`docs/traits.md`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use nalgebra::Vector3;
use plantscan_core::io;
use plantscan_core::pipeline::PipelineResult;
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_STEM};
use plantscan_core::traits::{self, PlantTraits, TraitsInput, TraitsOptions};
use plantscan_core::{Error, PointCloud};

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
    /// Centimetres per model unit.
    pub fn cm_per_unit(self) -> f64 {
        match self {
            Units::Mm => 0.1,
            Units::Cm => 1.0,
            Units::M => 100.0,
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
    /// Segment the cloud as it is: no ground, pot or outlier removal.
    #[arg(long)]
    pub no_clean: bool,
    /// Segmentation method.
    #[arg(long, value_enum, default_value = "auto")]
    pub method: MethodName,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
    /// Also write DIR/leaves.ply: the trimmed Poisson mesh of every leaf
    /// (per-face int `leaf`).
    #[arg(long)]
    pub meshes: bool,
    /// Skip the leaf-area stage (area stays null).
    #[arg(long, conflicts_with = "meshes")]
    pub no_area: bool,
}

/// File name of the leaf meshes in the output folder.
pub const LEAVES_PLY: &str = "leaves.ply";

/// Centimetres per model unit from `--scale` / `--units` (`None` = model
/// units); a non-finite or non-positive scale is an option error.
pub fn scale(a: &Args) -> Result<Option<f64>, Error> {
    match (a.scale, a.units) {
        (Some(_), Some(_)) => Err(Error::option("scale", "give --scale or --units, not both")),
        (Some(s), None) if !(s.is_finite() && s > 0.0) => Err(Error::option(
            "scale",
            format!("cm per model unit must be finite and > 0, got {s}"),
        )),
        (Some(s), None) => Ok(Some(s)),
        (None, u) => Ok(u.map(Units::cm_per_unit)),
    }
}

/// Measures the traits of a segmented cloud: the finite stem and leaf
/// points of `cloud` with their labels from `r` (leaf ids unchanged), the
/// pipeline's up axis (`+z` if it has none), its leaf hints and the
/// cleaner's ground plane.
pub fn measure_segmented(
    cloud: &PointCloud,
    r: &PipelineResult,
    scale_cm_per_unit: Option<f64>,
) -> Result<PlantTraits, Error> {
    let seg = &r.segmentation;
    let (mut pos, mut organ, mut leaf) = (Vec::new(), Vec::new(), Vec::new());
    for (i, p) in cloud.positions.iter().enumerate() {
        let o = seg.organ[i];
        let finite = p.iter().all(|c| c.is_finite());
        if finite && (o == ORGAN_STEM || o == ORGAN_LEAF) {
            pos.push(*p);
            organ.push(o);
            leaf.push(seg.leaf[i]);
        }
    }
    let mut input = TraitsInput::new(&pos, &organ, &leaf, r.up.unwrap_or_else(Vector3::z));
    input.leaf_info = Some(&seg.leaves);
    input.ground = r.clean_report.as_ref().and_then(|c| c.ground);
    input.scale_cm_per_unit = scale_cm_per_unit;
    let mut t = traits::measure(&input, &TraitsOptions::default())?;
    if r.up.is_none() {
        t.method
            .notes
            .push("no up axis from the pipeline: +z assumed".into());
    }
    Ok(t)
}

/// Fills `area` per leaf and `plant.leaf_area` (cm² when the scale is
/// known) from trimmed screened Poisson meshes of the leaves
/// (`plantscan_core::mesh::area`); leaves without an area get the reason in
/// their notes, disagreeing estimators a note too. Returns all leaf meshes
/// (model units) as one mesh with a per-face `leaf`.
pub fn fill_leaf_areas(
    t: &mut PlantTraits,
    cloud: &PointCloud,
    r: &PipelineResult,
    keep_meshes: bool,
) -> Result<plantscan_core::Mesh, Error> {
    use plantscan_core::mesh::{combine_leaf_meshes, leaf_areas, plant_leaf_area, AreaOptions};
    let seg = &r.segmentation;
    let (mut pos, mut leaf) = (Vec::new(), Vec::new());
    for (i, p) in cloud.positions.iter().enumerate() {
        if seg.organ[i] == ORGAN_LEAF && seg.leaf[i] >= 1 && p.iter().all(|c| c.is_finite()) {
            pos.push(*p);
            leaf.push(seg.leaf[i]);
        }
    }
    let opts = AreaOptions {
        keep_meshes,
        ..Default::default()
    };
    let up = Vector3::from(t.up);
    let areas = leaf_areas(&pos, &leaf, up, &opts)?;
    let s2 = t.scale_cm_per_unit.map_or(1.0, |s| s * s);
    for la in &areas {
        if let Some(l) = t.leaves.iter_mut().find(|l| l.id == la.id) {
            l.area = la.area.map(|a| a * s2);
            if let Some(reason) = &la.reason {
                l.notes.push(format!("area: {reason}"));
            }
        }
    }
    t.plant.leaf_area = plant_leaf_area(&areas).map(|a| a * s2);
    let parts: Vec<(u32, &plantscan_core::Mesh)> = areas
        .iter()
        .filter_map(|la| la.mesh.as_ref().map(|m| (la.id, m)))
        .collect();
    Ok(combine_leaf_meshes(&parts))
}

fn num(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// Unit suffix of the CSV column names: `cm` or `units`.
fn unit_suffix(t: &PlantTraits) -> &'static str {
    if t.scale_cm_per_unit.is_some() {
        "cm"
    } else {
        "units"
    }
}

/// `traits.csv`: a header, one `plant` row, then one `leaf` row per leaf
/// (columns in `docs/traits.md`; empty cells = not measured / not
/// applicable).
pub fn traits_csv(t: &PlantTraits) -> String {
    let u = unit_suffix(t);
    let cols: Vec<String> = [
        "kind".to_string(),
        "id".into(),
        "points".into(),
        format!("length_{u}"),
        format!("width_{u}"),
        format!("width_chord_{u}"),
        format!("length_thesis_{u}"),
        format!("width_thesis_{u}"),
        format!("area_{u}2"),
        format!("widest_at_{u}"),
        "inclination_deg".into(),
        "azimuth_deg".into(),
        "elevation_deg".into(),
        "midrib_turn_deg".into(),
        format!("attachment_height_{u}"),
        "coverage".into(),
        "holes".into(),
        "partial".into(),
        format!("stem_height_{u}"),
        format!("stem_height_straight_{u}"),
        format!("stem_length_{u}"),
        format!("plant_height_{u}"),
        format!("top_above_ground_{u}"),
        "leaf_count".into(),
        "partial_leaves".into(),
    ]
    .into();
    let mut s = cols.join(",");
    s.push('\n');
    let p = &t.plant;
    let plant_tail = [
        num(p.stem_height),
        num(p.stem_height_straight),
        num(p.stem_length),
        num(p.plant_height),
        num(p.top_above_ground),
        p.leaf_count.to_string(),
        p.partial_leaves.to_string(),
    ];
    let mut row: Vec<String> = vec![
        "plant".into(),
        String::new(),
        (p.stem_points + p.leaf_points).to_string(),
    ];
    row.extend(std::iter::repeat_n(String::new(), 15));
    row.extend(plant_tail);
    let _ = writeln!(s, "{}", row.join(","));
    for l in &t.leaves {
        let mut row = vec![
            "leaf".to_string(),
            l.id.to_string(),
            l.points.to_string(),
            num(l.length),
            num(l.width),
            num(l.width_chord),
            num(l.length_thesis),
            num(l.width_thesis),
            num(l.area),
            num(l.widest_at),
            num(l.inclination_deg),
            num(l.azimuth_deg),
            num(l.elevation_deg),
            num(l.midrib_turn_deg),
            num(l.attachment_height),
            num(l.coverage),
            l.holes.to_string(),
            l.partial.to_string(),
        ];
        row.extend(std::iter::repeat_n(String::new(), 7));
        let _ = writeln!(s, "{}", row.join(","));
    }
    s
}

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into())
}

/// The short trait table printed by `measure` (and `demo`).
pub fn trait_table(t: &PlantTraits) -> String {
    let mut s = String::new();
    let p = &t.plant;
    let _ = writeln!(
        s,
        "plant: {} leaves, stem height {}, plant height {} ({})",
        p.leaf_count,
        cell(p.stem_height),
        cell(p.plant_height),
        t.units
    );
    let _ = writeln!(
        s,
        "  {:>4} {:>9} {:>9} {:>9} {:>9}  partial",
        "leaf", "length", "width", "len_th", "wid_th"
    );
    for l in &t.leaves {
        let _ = writeln!(
            s,
            "  {:>4} {:>9} {:>9} {:>9} {:>9}  {}",
            l.id,
            cell(l.length),
            cell(l.width),
            cell(l.length_thesis),
            cell(l.width_thesis),
            if l.partial { "yes" } else { "" }
        );
    }
    s.trim_end().to_string()
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let scale = scale(&a)?;
    let sa = segment::Args {
        cloud: a.cloud.clone(),
        out: a.out.clone(),
        method: a.method,
        radius: None,
        min_points: None,
        up: a.up,
        no_clean: a.no_clean,
        ascii: a.ascii,
    };
    let opts = segment::options(&sa)?;
    let tj = a.out.join(TRAITS_JSON);
    let tc = a.out.join(TRAITS_CSV);
    segment::check_outputs(
        &a.cloud,
        &[
            &a.out.join(segment::PLY_NAME),
            &a.out.join(segment::JSON_NAME),
            &tj,
            &tc,
            &a.out.join(LEAVES_PLY),
        ],
    )?;
    let s = segment::read_and_segment(&a.cloud, &opts, g)?;

    let stage = Stage::start("measuring traits", g.quiet);
    let mut t = measure_segmented(&s.cloud, &s.result, scale)
        .with_context(|| a.cloud.display().to_string())?;
    stage.done();
    let leaf_meshes = if a.no_area {
        None
    } else {
        let stage = Stage::start("leaf areas", g.quiet);
        let m = fill_leaf_areas(&mut t, &s.cloud, &s.result, a.meshes)
            .with_context(|| a.cloud.display().to_string())?;
        stage.done();
        Some(m)
    };

    segment::write_segment_outputs(&a.cloud, &a.out, a.ascii, "measure", &opts, &s, g)?;
    let protect = [a.cloud.clone()];
    let text = serde_json::to_string_pretty(&t)?;
    io::write_atomic(&tj, &protect, |w| {
        w.write_all(text.as_bytes())?;
        w.write_all(b"\n")
    })?;
    let csv = traits_csv(&t);
    io::write_atomic(&tc, &protect, |w| w.write_all(csv.as_bytes()))?;
    if let (true, Some(m)) = (a.meshes, &leaf_meshes) {
        let wo = io::WriteOptions {
            encoding: if a.ascii {
                io::PlyEncoding::Ascii
            } else {
                io::PlyEncoding::default()
            },
            protect: protect.to_vec(),
            comments: vec!["plantscan measure: trimmed screened Poisson leaf meshes".into()],
        };
        io::write_ply_mesh(&a.out.join(LEAVES_PLY), m, &wo)?;
    }

    if g.json {
        return super::print_text(&text);
    }
    if !g.quiet {
        println!(
            "{}: {} ({}, {:.2} s)",
            a.cloud.display(),
            s.result.segmentation.method,
            t.units,
            s.pipeline_s + t.method.timings.get("total").copied().unwrap_or(0.0)
        );
        super::print_text(&trait_table(&t))?;
        println!("  → {}", out_list(&a.out).join(", "));
    }
    Ok(())
}

fn out_list(dir: &Path) -> Vec<String> {
    [
        segment::PLY_NAME,
        segment::JSON_NAME,
        TRAITS_JSON,
        TRAITS_CSV,
    ]
    .iter()
    .map(|n| dir.join(n).display().to_string())
    .collect()
}
