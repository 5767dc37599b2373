//! `plantscan segment`: stem and individual leaves, every input point
//! labelled in input order (the output contract, `docs/segment-output.md`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plantscan_core::cloud::{ColorDepth, PointCloud, PropertyValues};
use plantscan_core::io::{
    self, NonFinitePolicy, PlyEncoding, ReadOptions, ReadReport, WriteOptions,
};
use plantscan_core::pipeline::{self, PipelineResult, SegmentPipelineOptions};
use plantscan_core::report;
use plantscan_core::segment::{organ_leaf_color, Segmentation};
use plantscan_core::Error;
use serde_json::json;

use crate::progress::Stage;
use crate::Global;

/// File name of the labelled cloud in the output folder.
pub const PLY_NAME: &str = "segmented.ply";
/// File name of the report in the output folder.
pub const JSON_NAME: &str = "segmentation.json";

/// A segmentation method, as spelled on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodName {
    /// Organ classification and leaf instances, no parameters (default).
    Auto,
    /// The seed thesis's Euclidean region growing (radius r_th).
    Euclidean,
    /// DBSCAN baseline (eps, min_pts).
    Dbscan,
    /// k-means baseline (k chosen by silhouette).
    Kmeans,
}

/// Arguments of `plantscan segment`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Writes DIR/segmented.ply (every input point, in input order, with the \
input's properties plus int properties `organ` — 0 background/removed/noise, 1 stem, 2 leaf — \
and `leaf` — leaf id >= 1 on leaf points, else 0 — coloured by leaf) and DIR/segmentation.json \
(counts, method, parameters actually used, per-leaf stipule/apex, timings); see \
docs/segment-output.md.\n\nExamples:\n  \
plantscan segment plant.ply --out seg/\n  \
plantscan segment scan.pcd --out seg/ --up 0,1,0 --no-clean\n  \
plantscan segment plant.ply --out thesis/ --method euclidean --radius 0.4 --min-points 10"
)]
pub struct Args {
    /// Input cloud (.ply, .pcd, .xyz/.txt/.csv/.pts).
    pub cloud: PathBuf,
    /// Output folder (created if missing).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// Segmentation method.
    #[arg(long, value_enum, default_value = "auto")]
    pub method: MethodName,
    /// euclidean: adjacency radius r_th; dbscan: eps; model units
    /// (default: chosen from the cloud).
    #[arg(long, value_name = "R", allow_hyphen_values = true)]
    pub radius: Option<f64>,
    /// euclidean: smallest cluster (default 10); dbscan: min_pts (default 10).
    #[arg(long, value_name = "N")]
    pub min_points: Option<usize>,
    /// Known up direction X,Y,Z (default: from the ground, else estimated).
    #[arg(long, value_parser = super::parse_vec3, allow_hyphen_values = true)]
    pub up: Option<[f64; 3]>,
    /// Segment the cloud as it is: no ground, pot or outlier removal.
    #[arg(long)]
    pub no_clean: bool,
    /// Write ASCII PLY instead of binary.
    #[arg(long)]
    pub ascii: bool,
}

/// The pipeline options the arguments describe; options that do not apply
/// to the chosen method are usage errors.
pub fn options(a: &Args) -> Result<SegmentPipelineOptions, Error> {
    report::pipeline_options(
        method_str(a.method),
        a.radius,
        a.min_points,
        a.up,
        !a.no_clean,
    )
}

pub fn method_str(m: MethodName) -> &'static str {
    match m {
        MethodName::Auto => "auto",
        MethodName::Euclidean => "euclidean",
        MethodName::Dbscan => "dbscan",
        MethodName::Kmeans => "kmeans",
    }
}

/// Whether `a` and `b` name the same existing file (canonical path, or on
/// Unix the same device and inode).
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Refuses, before any work, outputs that would replace the input.
pub fn check_outputs(input: &Path, outputs: &[&Path]) -> Result<(), Error> {
    for o in outputs {
        if same_file(input, o) {
            return Err(Error::WouldOverwriteInput {
                path: o.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// A property name not used by `cloud`: `name`, else `input_name`,
/// `input_input_name`, ...
fn free_name(cloud: &PointCloud, name: &str, reserved: &[&str]) -> String {
    let mut n = name.to_string();
    while cloud.property(&n).is_some() || reserved.contains(&n.as_str()) {
        n = format!("input_{n}");
    }
    n
}

/// Colour channel values in their on-disk depth.
fn channel_values(v: impl Iterator<Item = f32>, depth: ColorDepth) -> PropertyValues {
    match depth {
        ColorDepth::U8 => PropertyValues::U8(v.map(|c| (c * 255.0).round() as u8).collect()),
        ColorDepth::U16 => PropertyValues::U16(v.map(|c| (c * 65535.0).round() as u16).collect()),
        ColorDepth::F32 => PropertyValues::F32(v.collect()),
    }
}

/// The labelled cloud: every input point with its attributes; the input's
/// colours and alpha moved to `input_red/green/blue/alpha` (and any input
/// property called `organ`, `leaf`, ... renamed `input_...`); display
/// colours by leaf; int properties `organ` and `leaf`.
pub fn labelled_cloud(input: &PointCloud, seg: &Segmentation) -> PointCloud {
    const ADDED: [&str; 6] = [
        "organ",
        "leaf",
        "input_red",
        "input_green",
        "input_blue",
        "input_alpha",
    ];
    let mut out = input.clone();
    // Make room for the added names.
    for p in out.properties.iter_mut() {
        if ADDED.contains(&p.name.as_str()) {
            let mut n = format!("input_{}", p.name);
            while ADDED.contains(&n.as_str()) || input.property(&n).is_some() {
                n = format!("input_{n}");
            }
            p.name = n;
        }
    }
    let depth = input.color_depth;
    if let Some(c) = out.colors.take() {
        for (k, name) in ["input_red", "input_green", "input_blue"]
            .iter()
            .enumerate()
        {
            let n = free_name(&out, name, &[]);
            out.set_property(&n, channel_values(c.iter().map(|c| c[k]), depth));
        }
    }
    if let Some(a) = out.alpha.take() {
        let n = free_name(&out, "input_alpha", &[]);
        out.set_property(&n, channel_values(a.into_iter(), depth));
    }
    out.colors = Some(
        seg.organ
            .iter()
            .zip(&seg.leaf)
            .map(|(&o, &l)| organ_leaf_color(o, l))
            .collect(),
    );
    out.color_depth = ColorDepth::U8;
    out.set_property(
        "organ",
        PropertyValues::I32(seg.organ.iter().map(|&o| o as i32).collect()),
    );
    out.set_property(
        "leaf",
        PropertyValues::I32(seg.leaf.iter().map(|&l| l as i32).collect()),
    );
    out
}

/// The input cloud (every row, non-finite ones kept in place), what the
/// reader reported, and the pipeline's result, with stage timings.
pub struct Segmented {
    /// The input cloud as read ([`NonFinitePolicy::Keep`]).
    pub cloud: PointCloud,
    /// What the reader reported.
    pub read: ReadReport,
    /// The pipeline's result (labels in input order).
    pub result: PipelineResult,
    /// Seconds spent reading.
    pub read_s: f64,
    /// Seconds spent in the pipeline.
    pub pipeline_s: f64,
}

/// Reads `input` keeping non-finite rows in place and runs the pipeline.
pub fn read_and_segment(
    input: &Path,
    opts: &SegmentPipelineOptions,
    g: Global,
) -> Result<Segmented> {
    let stage = Stage::start("reading", g.quiet);
    let ropts = ReadOptions {
        non_finite: NonFinitePolicy::Keep,
        ..Default::default()
    };
    let (cloud, read) = super::read_input_with(input, &ropts)?;
    let read_s = stage.done();
    segment_loaded(input, cloud, read, read_s, opts, g)
}

/// Runs the pipeline on a cloud already loaded from `input` (named in
/// errors), e.g. by `plantscan colmap`.
pub fn segment_loaded(
    input: &Path,
    cloud: PointCloud,
    read: ReadReport,
    read_s: f64,
    opts: &SegmentPipelineOptions,
    g: Global,
) -> Result<Segmented> {
    let stage = Stage::start(
        if opts.clean.is_some() {
            "cleaning and segmenting"
        } else {
            "segmenting"
        },
        g.quiet,
    );
    let result =
        pipeline::segment_cloud(&cloud, opts).with_context(|| input.display().to_string())?;
    let pipeline_s = stage.done();
    Ok(Segmented {
        cloud,
        read,
        result,
        read_s,
        pipeline_s,
    })
}

/// Writes `DIR/segmented.ply` and `DIR/segmentation.json` (creating `dir`),
/// never over `input`; returns the report's text. `command` names the
/// command in the PLY comment.
pub fn write_segment_outputs(
    input: &Path,
    dir: &Path,
    ascii: bool,
    command: &str,
    opts: &SegmentPipelineOptions,
    s: &Segmented,
    g: Global,
) -> Result<String> {
    let ply = dir.join(PLY_NAME);
    let report = dir.join(JSON_NAME);
    let r = &s.result;
    let stage = Stage::start("writing", g.quiet);
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let out_cloud = labelled_cloud(&s.cloud, &r.segmentation);
    let wopts = write_options(input, ascii, command, &r.segmentation.method);
    io::write_ply_cloud(&ply, &out_cloud, &wopts)?;
    drop(out_cloud);
    let write_ply_s = stage.done();
    let seconds = json!({
        "read": s.read_s,
        "clean": r.timings.get("clean"),
        "segment": r.timings.get("segment"),
        "pipeline": s.pipeline_s,
        "write_cloud": write_ply_s,
    });
    let doc = report::segmentation_json(
        Some(input),
        Some(&s.read),
        opts,
        r,
        Some((&ply, &report)),
        seconds,
    );
    let text = serde_json::to_string_pretty(&doc)?;
    io::write_atomic(&report, &wopts.protect, |w| {
        w.write_all(text.as_bytes())?;
        w.write_all(b"\n")
    })?;
    Ok(text)
}

/// Write options protecting `input`, with a comment naming the command.
pub fn write_options(input: &Path, ascii: bool, command: &str, method: &str) -> WriteOptions {
    WriteOptions {
        encoding: if ascii {
            PlyEncoding::Ascii
        } else {
            PlyEncoding::BinaryLittleEndian
        },
        protect: vec![input.to_path_buf()],
        comments: vec![format!(
            "plantscan {command} ({method}) of {}",
            input
                .file_name()
                .map(|s| s.to_string_lossy())
                .unwrap_or_default()
        )],
    }
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let opts = options(&a)?;
    let ply = a.out.join(PLY_NAME);
    let report = a.out.join(JSON_NAME);
    check_outputs(&a.cloud, &[&ply, &report])?;
    let s = read_and_segment(&a.cloud, &opts, g)?;
    let text = write_segment_outputs(&a.cloud, &a.out, a.ascii, "segment", &opts, &s, g)?;
    let r = &s.result;
    let seg_s = s.pipeline_s;

    if g.json {
        return super::print_text(&text);
    }
    if !g.quiet {
        let s = &r.segmentation;
        let c = &r.counts;
        println!(
            "{}: {} leaves, {} stem points, {} leaf points ({}, {:.2} s)",
            a.cloud.display(),
            s.leaf_count(),
            c.stem,
            c.leaf,
            s.method,
            seg_s
        );
        let up =
            r.up.map(|u| format!("{:.3},{:.3},{:.3}", u.x, u.y, u.z))
                .unwrap_or_else(|| "?".into());
        println!(
            "  {} input points, {} segmented, {} organ 0 (non-finite {}, removed by cleaning {}, noise {}); up {up} ({:?})",
            c.input,
            c.segmented,
            c.input - c.stem - c.leaf,
            c.non_finite,
            c.removed_by_cleaning,
            c.noise,
            r.up_origin
        );
        for key in ["radius", "eps"] {
            if let Some(v) = s.parameters.get(key) {
                println!("  {key} {v:.6} (model units)");
            }
        }
        println!("  → {}, {}", ply.display(), report.display());
    }
    Ok(())
}
