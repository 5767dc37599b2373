//! What every front end reports, in one place: the pipeline options named
//! as the user spells them ([`pipeline_options`]), traits of a segmented
//! cloud ([`measure_segmented`]), leaf areas and meshes
//! ([`fill_leaf_areas`]), the `segmentation.json` document
//! ([`segmentation_json`]) and the `traits.csv` table ([`traits_csv`]).
//!
//! `plantscan measure`, `plantscan batch` and the Python bindings call these
//! functions, so a cloud measured from any of them gives the same numbers
//! (`docs/traits.md`, `docs/segment-output.md`).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;
use serde_json::{json, Value};

use crate::clean::CleanOptions;
use crate::cloud::{Mesh, PointCloud};
use crate::error::{Error, Result};
use crate::io::ReadReport;
use crate::pipeline::{Method, PipelineResult, SegmentPipelineOptions};
use crate::segment::auto::AutoOptions;
use crate::segment::dbscan::DbscanOptions;
use crate::segment::euclidean::EuclideanOptions;
use crate::segment::kmeans::KmeansOptions;
use crate::segment::{ORGAN_LEAF, ORGAN_STEM};
use crate::traits::{self, PlantTraits, TraitsInput, TraitsOptions};

/// Names of the segmentation methods, as the CLI and Python spell them.
pub const METHODS: [&str; 4] = ["auto", "euclidean", "dbscan", "kmeans"];

/// The pipeline options for a method named `method` (one of [`METHODS`]):
/// `radius` (euclidean r_th, dbscan eps; model units, default chosen from
/// the cloud) and `min_points` (euclidean smallest cluster, dbscan min_pts)
/// apply only to euclidean and dbscan; `clean` = clean with the defaults
/// first; `up` = the known up direction. Validated; option errors name the
/// options `method`, `radius`, `min-points` and `up`.
pub fn pipeline_options(
    method: &str,
    radius: Option<f64>,
    min_points: Option<usize>,
    up: Option<[f64; 3]>,
    clean: bool,
) -> Result<SegmentPipelineOptions> {
    let only = |name: &'static str, given: bool| {
        if given {
            Err(Error::option(
                name,
                format!("applies only to method euclidean or dbscan, not to method {method}"),
            ))
        } else {
            Ok(())
        }
    };
    let method = match method {
        "auto" | "kmeans" => {
            only("radius", radius.is_some())?;
            only("min-points", min_points.is_some())?;
            if method == "auto" {
                Method::Auto(AutoOptions::default())
            } else {
                Method::Kmeans(KmeansOptions::default())
            }
        }
        "euclidean" => {
            let d = EuclideanOptions::default();
            Method::Euclidean(EuclideanOptions {
                radius,
                min_points: min_points.unwrap_or(d.min_points),
                ..d
            })
        }
        "dbscan" => {
            let d = DbscanOptions::default();
            Method::Dbscan(DbscanOptions {
                eps: radius,
                min_pts: min_points.unwrap_or(d.min_pts),
                ..d
            })
        }
        other => {
            return Err(Error::option(
                "method",
                format!(
                    "unknown method `{other}`; expected one of {}",
                    METHODS.join(", ")
                ),
            ))
        }
    };
    let opts = SegmentPipelineOptions {
        clean: clean.then(CleanOptions::default),
        method,
        up: up.map(|u| Vector3::new(u[0], u[1], u[2])),
    };
    opts.validate().map_err(|e| match e {
        // Name the options as the user spells them.
        Error::InvalidOption { name, message } => Error::InvalidOption {
            name: match name {
                "radius" | "eps" => "radius",
                "min_points" | "min_pts" => "min-points",
                n => n,
            },
            message,
        },
        e => e,
    })?;
    Ok(opts)
}

/// Centimetres per model unit of a unit name (`mm`, `cm`, `m`).
pub fn cm_per_unit(units: &str) -> Result<f64> {
    match units {
        "mm" => Ok(0.1),
        "cm" => Ok(1.0),
        "m" => Ok(100.0),
        u => Err(Error::option(
            "units",
            format!("unknown units `{u}`; expected mm, cm or m"),
        )),
    }
}

/// Checks a scale in centimetres per model unit (finite, > 0).
pub fn check_scale(scale: Option<f64>) -> Result<Option<f64>> {
    match scale {
        Some(s) if !(s.is_finite() && s > 0.0) => Err(Error::option(
            "scale",
            format!("cm per model unit must be finite and > 0, got {s}"),
        )),
        s => Ok(s),
    }
}

/// The scale of a measurement from a scale (cm per model unit) or a unit
/// name, as every front end takes them: at most one of the two; `None`
/// when neither is given (traits stay in model units).
pub fn resolve_scale(scale: Option<f64>, units: Option<&str>) -> Result<Option<f64>> {
    match (scale, units) {
        (Some(_), Some(_)) => Err(Error::option("scale", "give a scale or units, not both")),
        (s, None) => check_scale(s),
        (None, Some(u)) => cm_per_unit(u).map(Some),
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
) -> Result<PlantTraits> {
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
/// (model units) as one mesh with a per-face `leaf` (empty unless
/// `keep_meshes`). `plantscan measure`, batch, colmap, Python and the
/// MeshLab traits filter all fill areas through this function.
pub fn fill_leaf_areas(
    t: &mut PlantTraits,
    cloud: &PointCloud,
    r: &PipelineResult,
    keep_meshes: bool,
) -> Result<Mesh> {
    let opts = crate::mesh::AreaOptions {
        keep_meshes,
        ..Default::default()
    };
    fill_leaf_areas_with(t, cloud, r, &opts)
}

/// [`fill_leaf_areas`] with explicit area options (octree depth, trimming;
/// meshes kept when `opts.keep_meshes`), as the MeshLab leaf-meshes filter
/// sets them.
pub fn fill_leaf_areas_with(
    t: &mut PlantTraits,
    cloud: &PointCloud,
    r: &PipelineResult,
    opts: &crate::mesh::AreaOptions,
) -> Result<Mesh> {
    let seg = &r.segmentation;
    let up = Vector3::from(t.up);
    let (areas, mesh) = leaf_meshes(cloud, Some(&seg.organ), &seg.leaf, up, opts)?;
    let s2 = t.scale_cm_per_unit.map_or(1.0, |s| s * s);
    for la in &areas {
        if let Some(l) = t.leaves.iter_mut().find(|l| l.id == la.id) {
            l.area = la.area.map(|a| a * s2);
            if let Some(reason) = &la.reason {
                l.notes.push(format!("area: {reason}"));
            }
        }
    }
    t.plant.leaf_area = crate::mesh::plant_leaf_area(&areas).map(|a| a * s2);
    Ok(mesh)
}

/// Per-leaf areas (model units², increasing leaf id) and trimmed screened
/// Poisson meshes of labelled points: the finite points with `leaf >= 1`
/// (and, when `organ` is given, organ leaf), normals facing away from the
/// plant axis along `up`. The meshes (kept only with `opts.keep_meshes`)
/// come back as one mesh with a per-face int `leaf`. What
/// [`fill_leaf_areas`] measures, also for clouds labelled elsewhere (the
/// MeshLab leaf-meshes filter on a layer that has a `leaf` attribute).
pub fn leaf_meshes(
    cloud: &PointCloud,
    organ: Option<&[u8]>,
    leaf: &[u32],
    up: Vector3<f64>,
    opts: &crate::mesh::AreaOptions,
) -> Result<(Vec<crate::mesh::LeafArea>, Mesh)> {
    use crate::mesh::{combine_leaf_meshes, leaf_areas};
    let n = cloud.positions.len();
    if leaf.len() != n || organ.is_some_and(|o| o.len() != n) {
        return Err(Error::InvalidInput(format!(
            "leaf meshes: {n} points but {} leaf / {} organ labels",
            leaf.len(),
            organ.map_or(n, <[u8]>::len)
        )));
    }
    let (mut pos, mut ids) = (Vec::new(), Vec::new());
    for (i, p) in cloud.positions.iter().enumerate() {
        let is_leaf = organ.is_none_or(|o| o[i] == ORGAN_LEAF);
        if is_leaf && leaf[i] >= 1 && p.iter().all(|c| c.is_finite()) {
            pos.push(*p);
            ids.push(leaf[i]);
        }
    }
    let areas = leaf_areas(&pos, &ids, up, opts)?;
    let parts: Vec<(u32, &Mesh)> = areas
        .iter()
        .filter_map(|la| la.mesh.as_ref().map(|m| (la.id, m)))
        .collect();
    let mesh = combine_leaf_meshes(&parts);
    Ok((areas, mesh))
}

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.2}")).unwrap_or_else(|| "-".into())
}

/// The short trait table printed by `plantscan measure` and logged by the
/// MeshLab traits filter.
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

fn xyz(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The `segmentation.json` document (fields in `docs/segment-output.md`).
/// `input`/`read` describe the file read (`null` for in-memory clouds),
/// `outputs` the files written (`null` when none), `seconds` the front
/// end's stage timings.
pub fn segmentation_json(
    input: Option<&Path>,
    read: Option<&ReadReport>,
    opts: &SegmentPipelineOptions,
    r: &PipelineResult,
    outputs: Option<(&Path, &Path)>,
    seconds: Value,
) -> Value {
    let s = &r.segmentation;
    let c = &r.counts;
    let clean = r.clean_report.as_ref().map(|cr| {
        json!({
            "input_points": cr.input_points,
            "output_points": cr.output_points,
            "ground_found": cr.ground.is_some(),
            "up": xyz(&cr.up),
            "up_source": cr.up_source,
            "up_confidence": cr.up_confidence,
            "spacing_median": cr.spacing.median,
            "plant_spacing_median": cr.plant_spacing.median,
            "steps": cr.steps.iter().map(|st| json!({
                "name": st.name,
                "input": st.input,
                "removed": st.removed,
                "skipped": st.skipped,
                "parameters": st.parameters,
                "notes": st.notes,
            })).collect::<Vec<_>>(),
            "notes": cr.notes,
        })
    });
    json!({
        "plantscan_version": env!("CARGO_PKG_VERSION"),
        "input": input,
        "input_format": read.map(|r| r.format.to_string()),
        "outputs": outputs.map(|o| json!({"cloud": o.0, "report": o.1})),
        "method": s.method,
        "options": opts,
        "parameters": s.parameters,
        "points": {
            "input": c.input,
            "non_finite": c.non_finite,
            "after_cleaning": c.segmented,
            "removed_by_cleaning": c.removed_by_cleaning,
            "stem": c.stem,
            "leaf": c.leaf,
            "noise": c.noise,
            "organ_0": c.input - c.stem - c.leaf,
        },
        "up": {
            "axis": r.up.as_ref().map(xyz),
            "source": r.up_origin,
        },
        "leaf_count": s.leaf_count(),
        "leaves": s.leaves,
        "clean": clean,
        "seconds": seconds,
        "method_seconds": s.timings,
        "notes": s.notes,
        "read_warnings": read.map(|r| r.warnings.clone()).unwrap_or_default(),
    })
}

fn num(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// Unit suffix of the CSV column names: `cm` or `units`.
pub fn unit_suffix(t: &PlantTraits) -> &'static str {
    if t.scale_cm_per_unit.is_some() {
        "cm"
    } else {
        "units"
    }
}

/// The plant-level columns of `traits.csv` (also the trait columns of
/// `plantscan batch`'s `summary.csv`), names with the unit suffix `u`.
pub fn plant_columns(u: &str) -> Vec<String> {
    vec![
        format!("stem_height_{u}"),
        format!("stem_height_straight_{u}"),
        format!("stem_length_{u}"),
        format!("stem_diameter_{u}"),
        format!("plant_height_{u}"),
        format!("top_above_ground_{u}"),
        "leaf_count".into(),
        "partial_leaves".into(),
    ]
}

/// The values of [`plant_columns`] for `t` (empty = not measured).
pub fn plant_values(t: &PlantTraits) -> Vec<String> {
    let p = &t.plant;
    vec![
        num(p.stem_height),
        num(p.stem_height_straight),
        num(p.stem_length),
        num(p.stem_diameter),
        num(p.plant_height),
        num(p.top_above_ground),
        p.leaf_count.to_string(),
        p.partial_leaves.to_string(),
    ]
}

/// `traits.csv`: a header, one `plant` row, then one `leaf` row per leaf
/// (columns in `docs/traits.md`; empty cells = not measured / not
/// applicable).
pub fn traits_csv(t: &PlantTraits) -> String {
    let u = unit_suffix(t);
    let mut cols: Vec<String> = vec![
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
    ];
    cols.extend(plant_columns(u));
    let mut s = cols.join(",");
    s.push('\n');
    let p = &t.plant;
    let mut row: Vec<String> = vec![
        "plant".into(),
        String::new(),
        (p.stem_points + p.leaf_points).to_string(),
    ];
    row.extend(std::iter::repeat_n(String::new(), 15));
    row.extend(plant_values(t));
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
        row.extend(std::iter::repeat_n(String::new(), plant_columns(u).len()));
        let _ = writeln!(s, "{}", row.join(","));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_from_a_number_or_units_never_both() {
        assert_eq!(resolve_scale(None, None).unwrap(), None);
        assert_eq!(resolve_scale(Some(0.37), None).unwrap(), Some(0.37));
        assert_eq!(resolve_scale(None, Some("mm")).unwrap(), Some(0.1));
        assert_eq!(resolve_scale(None, Some("m")).unwrap(), Some(100.0));
        for (s, u) in [
            (Some(1.0), Some("cm")),
            (Some(f64::NAN), None),
            (Some(0.0), None),
            (None, Some("inch")),
        ] {
            let e = resolve_scale(s, u).unwrap_err();
            assert!(matches!(e, Error::InvalidOption { .. }), "{e}");
        }
    }

    #[test]
    fn options_named_as_spelled() {
        let e = pipeline_options("auto", Some(0.1), None, None, true).unwrap_err();
        assert!(
            matches!(e, Error::InvalidOption { name: "radius", .. }),
            "{e}"
        );
        let e = pipeline_options("dbscan", Some(-1.0), None, None, true).unwrap_err();
        assert!(
            matches!(e, Error::InvalidOption { name: "radius", .. }),
            "{e}"
        );
        let e = pipeline_options("nope", None, None, None, true).unwrap_err();
        assert!(
            matches!(e, Error::InvalidOption { name: "method", .. }),
            "{e}"
        );
        let o = pipeline_options(
            "euclidean",
            Some(0.5),
            Some(7),
            Some([0.0, 1.0, 0.0]),
            false,
        )
        .unwrap();
        assert!(o.clean.is_none());
        assert_eq!(
            o.method,
            Method::Euclidean(EuclideanOptions {
                radius: Some(0.5),
                min_points: 7,
                ..EuclideanOptions::default()
            })
        );
        assert!(check_scale(Some(0.0)).is_err());
        assert!(check_scale(Some(f64::NAN)).is_err());
        assert_eq!(cm_per_unit("mm").unwrap(), 0.1);
        assert!(cm_per_unit("inch").is_err());
    }
}
