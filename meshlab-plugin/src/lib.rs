//! The Rust side of plantscan's MeshLab plugin (`libfilter_plantscan.so`).
//!
//! The C++ plugin (`meshlab-plugin/cpp/`) copies a MeshLab layer into flat
//! arrays (positions `x0 y0 z0 x1 …` as `f64`, colours `r g b` in `[0, 1]`,
//! normals), calls one entry point of the [`cxx`] bridge below, and writes
//! the plain result struct back into the layer. No MeshLab or VCG type
//! crosses the bridge.
//!
//! Every entry point returns `Result` and runs inside
//! [`std::panic::catch_unwind`]: a panic unwinding into C++ would abort the
//! host (the user's MeshLab session, with unsaved work). A panic becomes an
//! `Err` like any other error, which `cxx` throws as `rust::Error` and the
//! plugin rethrows as MeshLab's `MLException`.
//!
//! The values match the CLI: [`measure_traits`] with default parameters is
//! `plantscan measure` (clean, auto segmentation, traits with default
//! options; the same steps as `cli/src/commands/measure.rs`), and the
//! pytest suite checks that they are equal.
#![warn(missing_docs)]

use std::any::Any;
use std::fmt::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};

use nalgebra::{Point3, Vector3};
use plantscan_core::clean::{self, CleanOptions, Length, RorOptions, VegetationMode, VoxelOptions};
use plantscan_core::mesh::AreaOptions;
use plantscan_core::pipeline::{self, Method, PipelineResult, SegmentPipelineOptions};
use plantscan_core::segment::auto::AutoOptions;
use plantscan_core::segment::dbscan::DbscanOptions;
use plantscan_core::segment::euclidean::EuclideanOptions;
use plantscan_core::segment::kmeans::KmeansOptions;
use plantscan_core::segment::organ_leaf_color;
use plantscan_core::{Error, PointCloud};

pub use ffi::{
    CleanParams, CleanResult, LeafMeshesResult, LeafPart, MeshParams, SegmentParams, SegmentResult,
    TraitsResult,
};

/// The bridge: plain structs and flat arrays only.
#[cxx::bridge(namespace = "plantscan_ml")]
mod ffi {
    /// Parameters of "Plant: clean point cloud" (`compute_plant_cleaning`).
    #[derive(Debug, Clone)]
    struct CleanParams {
        /// Known up direction; all three 0 = not given.
        up_x: f64,
        /// See `up_x`.
        up_y: f64,
        /// See `up_x`.
        up_z: f64,
        /// Voxel down-sampling edge in model units; 0 = no down-sampling.
        voxel_size: f64,
        /// Detect and remove the ground / pot plane.
        ground: bool,
        /// Vegetation colour mask: 0 auto, 1 always, 2 never.
        vegetation: u8,
        /// Statistical outlier removal neighbours; 0 = off.
        sor_k: u32,
        /// Statistical outlier removal standard-deviation ratio.
        sor_std: f64,
        /// Radius outlier removal radius in model units; 0 = off.
        ror_radius: f64,
        /// Radius outlier removal: fewest other points within the radius.
        ror_min: u32,
        /// Keep every connected component, not just the plant's.
        all_components: bool,
    }

    /// The cleaned cloud.
    #[derive(Debug, Clone)]
    struct CleanResult {
        /// Output positions, 3 per point.
        positions: Vec<f64>,
        /// Output colours, 3 per point in `[0, 1]` (empty: input had none).
        colors: Vec<f32>,
        /// Input index of every output point (with down-sampling: the
        /// smallest input index of its voxel).
        source: Vec<u32>,
        /// Input points.
        input_points: usize,
        /// Whether a ground plane was found.
        ground_found: bool,
        /// Unit up axis.
        up_x: f64,
        /// See `up_x`.
        up_y: f64,
        /// See `up_x`.
        up_z: f64,
        /// What each step did, one line each.
        log: String,
    }

    /// Parameters of segmentation (and of the segmentation that
    /// "Plant: measure traits" runs first).
    #[derive(Debug, Clone)]
    struct SegmentParams {
        /// 0 auto, 1 euclidean, 2 dbscan, 3 kmeans.
        method: u8,
        /// euclidean radius / dbscan eps in model units; 0 = automatic.
        radius: f64,
        /// euclidean smallest cluster / dbscan min_pts; 0 = default.
        min_points: u32,
        /// Clean (ground, pot, outliers) before segmenting.
        clean: bool,
        /// Known up direction; all three 0 = not given.
        up_x: f64,
        /// See `up_x`.
        up_y: f64,
        /// See `up_x`.
        up_z: f64,
    }

    /// Labels of every input point, in input order.
    #[derive(Debug, Clone)]
    struct SegmentResult {
        /// Organ per point: 0 unlabelled/removed/non-finite, 1 stem, 2 leaf.
        organ: Vec<i32>,
        /// Leaf id per point (>= 1 on leaf points, else 0).
        leaf: Vec<i32>,
        /// Display colour per point, 3 bytes (stem brown, leaves by id).
        colors: Vec<u8>,
        /// Method name.
        method: String,
        /// euclidean radius / dbscan eps actually used; NaN for methods
        /// without one.
        radius: f64,
        /// Number of leaves.
        leaf_count: u32,
        /// Points labelled stem.
        stem_points: usize,
        /// Points labelled leaf.
        leaf_points: usize,
        /// Points left unlabelled (non-finite, removed by cleaning, noise).
        unlabelled_points: usize,
        /// Up axis used (NaN when none).
        up_x: f64,
        /// See `up_x`.
        up_y: f64,
        /// See `up_x`.
        up_z: f64,
        /// Parameters and notes, one line each.
        log: String,
    }

    /// Plant and per-leaf traits (`traits.json` of `plantscan measure`).
    #[derive(Debug, Clone)]
    struct TraitsResult {
        /// Number of leaves.
        leaf_count: u32,
        /// Stem height (cm with a scale, else model units); NaN = not measured.
        stem_height: f64,
        /// Stem diameter at the base; NaN = not measured.
        stem_diameter: f64,
        /// Plant height; NaN = not measured.
        plant_height: f64,
        /// Leaf ids, one per leaf.
        leaf_id: Vec<u32>,
        /// Leaf length per leaf; NaN = not measured.
        leaf_length: Vec<f64>,
        /// Leaf width per leaf; NaN = not measured.
        leaf_width: Vec<f64>,
        /// Leaf area per leaf (cm² with a scale, else model units²); NaN =
        /// not measured (or areas not asked for).
        leaf_area: Vec<f64>,
        /// Sum of the leaf areas; NaN = none measured.
        plant_leaf_area: f64,
        /// `cm` or `model units`.
        units: String,
        /// The trait table as `plantscan measure` prints it.
        table: String,
        /// The `traits.json` document.
        json: String,
    }

    /// Parameters of "Plant: leaf meshes (screened Poisson)"
    /// (`generate_plant_leaf_meshes`).
    #[derive(Debug, Clone)]
    struct MeshParams {
        /// Octree depth (2..=10); 0 = from each leaf's extent and spacing.
        depth: u32,
        /// Trimming: relative sampling density below which the surface is
        /// cut away (0 < t < 10; 1 = the median density at the samples).
        trim: f64,
        /// Fill interior holes after trimming.
        fill_holes: bool,
        /// Centimetres per model unit for the reported areas; 0 = model units.
        scale: f64,
        /// One part per leaf (true) or one mesh with a per-face leaf id.
        separate: bool,
        /// Up axis stored with existing labels (all three 0 = unknown); the
        /// `up_*` of the segmentation parameters win when given.
        label_up_x: f64,
        /// See `label_up_x`.
        label_up_y: f64,
        /// See `label_up_x`.
        label_up_z: f64,
    }

    /// One leaf's trimmed mesh, with only the vertices its faces use.
    #[derive(Debug, Clone)]
    struct LeafPart {
        /// Leaf id.
        id: u32,
        /// Vertex positions, 3 per vertex (model units).
        positions: Vec<f64>,
        /// Triangles, 3 vertex indices each.
        faces: Vec<u32>,
        /// Area (cm² with a scale, else model units²).
        area: f64,
        /// Display colour of the leaf, 3 bytes (as the segmentation's).
        color: Vec<u8>,
    }

    /// Leaf meshes and their areas.
    #[derive(Debug, Clone)]
    struct LeafMeshesResult {
        /// With `separate`: one part per meshed leaf, increasing id.
        parts: Vec<LeafPart>,
        /// Without `separate`: all leaf meshes, vertex positions (3 each).
        positions: Vec<f64>,
        /// Without `separate`: triangles (3 indices each).
        faces: Vec<u32>,
        /// Without `separate`: leaf id of every triangle.
        face_leaf: Vec<i32>,
        /// Without `separate`: display colour of every triangle, 3 bytes.
        face_colors: Vec<u8>,
        /// Every leaf, increasing id (also those without a mesh).
        leaf_id: Vec<u32>,
        /// Area per leaf of `leaf_id`; NaN = no area (reason in the log).
        leaf_area: Vec<f64>,
        /// Sum of the leaf areas; NaN = none.
        total_area: f64,
        /// `cm` or `model units`.
        units: String,
        /// Whether the layer was segmented first (it had no `leaf` labels).
        segmented: bool,
        /// One line per leaf, then the total.
        log: String,
    }

    extern "Rust" {
        /// Cleans a cloud (see [`CleanParams`]).
        fn clean_cloud(
            positions: &[f64],
            colors: &[f32],
            normals: &[f64],
            params: &CleanParams,
        ) -> Result<CleanResult>;
        /// Segments a cloud into stem and leaves.
        fn segment_cloud(
            positions: &[f64],
            colors: &[f32],
            normals: &[f64],
            params: &SegmentParams,
        ) -> Result<SegmentResult>;
        /// Segments then measures; `scale_cm_per_unit` 0 = model units;
        /// `area` = also the leaf areas (as `plantscan measure`).
        fn measure_traits(
            positions: &[f64],
            colors: &[f32],
            normals: &[f64],
            params: &SegmentParams,
            scale_cm_per_unit: f64,
            area: bool,
        ) -> Result<TraitsResult>;
        /// Leaf meshes of a layer labelled by `leaf` (one per point, with
        /// `organ` or empty), or, with `leaf` empty, of the segmentation
        /// `params` describes.
        fn leaf_meshes(
            positions: &[f64],
            colors: &[f32],
            normals: &[f64],
            organ: &[i32],
            leaf: &[i32],
            params: &SegmentParams,
            mesh: &MeshParams,
        ) -> Result<LeafMeshesResult>;
        /// The plantscan version the plugin was built from.
        fn plantscan_version() -> String;
    }
}

/// Runs `f`, turning both its error and a panic into the message the plugin
/// shows (`what` names the filter).
pub fn guard<T>(what: &str, f: impl FnOnce() -> Result<T, Error>) -> Result<T, String> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(format!("plantscan {what}: {e}")),
        Err(p) => Err(format!(
            "plantscan {what}: internal error (please report it): {}",
            panic_message(p.as_ref())
        )),
    }
}

fn panic_message(p: &(dyn Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic".to_string()
    }
}

/// A [`PointCloud`] from flat arrays: `positions` 3 per point, `colors`
/// and `normals` empty or 3 per point.
pub fn cloud_from(positions: &[f64], colors: &[f32], normals: &[f64]) -> Result<PointCloud, Error> {
    if positions.len() % 3 != 0 {
        return Err(Error::InvalidInput(format!(
            "{} position values is not a whole number of points",
            positions.len()
        )));
    }
    let n = positions.len() / 3;
    if n == 0 {
        return Err(Error::InvalidInput(
            "the layer has no vertices (an empty mesh or point cloud)".into(),
        ));
    }
    for (name, len) in [("colour", colors.len()), ("normal", normals.len())] {
        if len != 0 && len != 3 * n {
            return Err(Error::InvalidInput(format!(
                "{len} {name} values for {n} points"
            )));
        }
    }
    let mut cloud = PointCloud::from_positions(
        positions
            .chunks_exact(3)
            .map(|p| Point3::new(p[0], p[1], p[2]))
            .collect(),
    );
    if !colors.is_empty() {
        cloud.colors = Some(colors.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
    }
    if !normals.is_empty() {
        cloud.normals = Some(
            normals
                .chunks_exact(3)
                .map(|v| Vector3::new(v[0], v[1], v[2]))
                .collect(),
        );
    }
    Ok(cloud)
}

fn given_up(x: f64, y: f64, z: f64) -> Option<Vector3<f64>> {
    (x != 0.0 || y != 0.0 || z != 0.0).then(|| Vector3::new(x, y, z))
}

/// The cleaning options `p` describes (as `plantscan clean`'s flags).
pub fn clean_options(p: &CleanParams) -> Result<CleanOptions, Error> {
    let positive = |name: &'static str, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(Error::option(name, format!("must be >= 0, got {v}")))
        }
    };
    let voxel = positive("voxel_size", p.voxel_size)?;
    let ror = positive("ror_radius", p.ror_radius)?;
    let mut o = CleanOptions {
        up: given_up(p.up_x, p.up_y, p.up_z),
        voxel: (voxel > 0.0).then_some(VoxelOptions {
            size: Length::Absolute(voxel),
        }),
        ..CleanOptions::default()
    };
    if !p.ground {
        o.ground = None;
    }
    o.vegetation.mode = match p.vegetation {
        0 => VegetationMode::Auto,
        1 => VegetationMode::Always,
        2 => VegetationMode::Never,
        v => return Err(Error::option("vegetation", format!("unknown mode {v}"))),
    };
    if p.sor_k == 0 {
        o.sor = None;
    } else if let Some(s) = o.sor.as_mut() {
        s.k = p.sor_k as usize;
        s.std_ratio = p.sor_std;
    }
    o.ror = (ror > 0.0).then_some(RorOptions {
        radius: Length::Absolute(ror),
        min_neighbors: p.ror_min as usize,
    });
    if p.all_components {
        o.component = None;
    }
    o.validate()?;
    Ok(o)
}

/// The pipeline options `p` describes (as `plantscan segment`'s flags:
/// 0 = not given; a radius or minimum for a method without one is an
/// option error).
pub fn segment_options(p: &SegmentParams) -> Result<SegmentPipelineOptions, Error> {
    let radius = (p.radius != 0.0).then_some(p.radius);
    let min_points = (p.min_points != 0).then_some(p.min_points as usize);
    let method = match p.method {
        0 | 3 => {
            for (name, given) in [
                ("radius", radius.is_some()),
                ("min_points", min_points.is_some()),
            ] {
                if given {
                    return Err(Error::option(
                        name,
                        "applies only to the euclidean and dbscan methods (leave it 0)",
                    ));
                }
            }
            if p.method == 0 {
                Method::Auto(AutoOptions::default())
            } else {
                Method::Kmeans(KmeansOptions::default())
            }
        }
        1 => {
            let d = EuclideanOptions::default();
            Method::Euclidean(EuclideanOptions {
                radius,
                min_points: min_points.unwrap_or(d.min_points),
                ..d
            })
        }
        2 => {
            let d = DbscanOptions::default();
            Method::Dbscan(DbscanOptions {
                eps: radius,
                min_pts: min_points.unwrap_or(d.min_pts),
                ..d
            })
        }
        m => return Err(Error::option("method", format!("unknown method {m}"))),
    };
    let opts = SegmentPipelineOptions {
        clean: p.clean.then(CleanOptions::default),
        method,
        up: given_up(p.up_x, p.up_y, p.up_z),
    };
    opts.validate()?;
    Ok(opts)
}

/// Cleans a cloud given as flat arrays.
pub fn clean_flat(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    p: &CleanParams,
) -> Result<CleanResult, Error> {
    let opts = clean_options(p)?;
    let cloud = cloud_from(positions, colors, normals)?;
    let c = clean::clean(&cloud, &opts)?;
    let r = &c.report;
    let mut log = String::new();
    for st in &r.steps {
        let _ = write!(
            log,
            "{}: {} of {} removed{}",
            st.name,
            st.removed,
            st.input,
            if st.skipped { " (skipped)" } else { "" }
        );
        for n in &st.notes {
            let _ = write!(log, "; {n}");
        }
        log.push('\n');
    }
    for n in &r.notes {
        let _ = writeln!(log, "{n}");
    }
    Ok(CleanResult {
        positions: c
            .cloud
            .positions
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect(),
        colors: c
            .cloud
            .colors
            .as_ref()
            .map(|cs| cs.iter().flatten().copied().collect())
            .unwrap_or_default(),
        source: c.kept.iter().map(|&i| i as u32).collect(),
        input_points: r.input_points,
        ground_found: r.ground.is_some(),
        up_x: r.up.x,
        up_y: r.up.y,
        up_z: r.up.z,
        log,
    })
}

fn params_log(r: &PipelineResult) -> String {
    let s = &r.segmentation;
    let mut log = String::new();
    for (k, v) in &s.parameters {
        let _ = writeln!(log, "{k} = {v}");
    }
    for n in &s.notes {
        let _ = writeln!(log, "note: {n}");
    }
    log
}

/// Segments a cloud given as flat arrays.
pub fn segment_flat(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    p: &SegmentParams,
) -> Result<SegmentResult, Error> {
    let opts = segment_options(p)?;
    let cloud = cloud_from(positions, colors, normals)?;
    let r = pipeline::segment_cloud(&cloud, &opts)?;
    let s = &r.segmentation;
    let radius = s
        .parameters
        .get("radius")
        .or_else(|| s.parameters.get("eps"))
        .copied()
        .unwrap_or(f64::NAN);
    let up = r.up.unwrap_or(Vector3::repeat(f64::NAN));
    Ok(SegmentResult {
        organ: s.organ.iter().map(|&o| o as i32).collect(),
        leaf: s.leaf.iter().map(|&l| l as i32).collect(),
        colors: s
            .organ
            .iter()
            .zip(&s.leaf)
            .flat_map(|(&o, &l)| organ_leaf_color(o, l).map(|c| (c * 255.0).round() as u8))
            .collect(),
        method: s.method.clone(),
        radius,
        leaf_count: s.leaf_count() as u32,
        stem_points: r.counts.stem,
        leaf_points: r.counts.leaf,
        unlabelled_points: r.counts.input - r.counts.stem - r.counts.leaf,
        up_x: up.x,
        up_y: up.y,
        up_z: up.z,
        log: params_log(&r),
    })
}

/// Traits of a segmented cloud, their table and leaf areas, exactly as
/// `plantscan measure` computes and prints them (one implementation, in the
/// core).
pub use plantscan_core::report::{
    fill_leaf_areas, fill_leaf_areas_with, leaf_meshes as core_leaf_meshes, measure_segmented,
    trait_table,
};

fn check_scale(scale: f64) -> Result<Option<f64>, Error> {
    if !(scale.is_finite() && scale >= 0.0) {
        return Err(Error::option(
            "scale",
            format!("cm per model unit must be finite and >= 0 (0 = model units), got {scale}"),
        ));
    }
    Ok((scale > 0.0).then_some(scale))
}

fn area_lines(t: &plantscan_core::traits::PlantTraits) -> String {
    let u = if t.scale_cm_per_unit.is_some() {
        "cm²"
    } else {
        "model units²"
    };
    let cell = |v: Option<f64>| v.map_or("-".to_string(), |a| format!("{a:.4}"));
    let mut s = format!("leaf area ({u}): total {}", cell(t.plant.leaf_area));
    for l in &t.leaves {
        let _ = write!(s, "\n  leaf {:>3}: {}", l.id, cell(l.area));
        for n in l.notes.iter().filter(|n| n.starts_with("area:")) {
            let _ = write!(s, " ({n})");
        }
    }
    s
}

/// Segments then measures a cloud given as flat arrays; `scale` is cm per
/// model unit (0 = lengths in model units); `area` also fills the leaf
/// areas (`plantscan measure` without `--no-area`).
pub fn traits_flat(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    p: &SegmentParams,
    scale: f64,
    area: bool,
) -> Result<TraitsResult, Error> {
    let scale = check_scale(scale)?;
    let opts = segment_options(p)?;
    let cloud = cloud_from(positions, colors, normals)?;
    let r = pipeline::segment_cloud(&cloud, &opts)?;
    let mut t = measure_segmented(&cloud, &r, scale)?;
    let mut table = trait_table(&t);
    if area {
        fill_leaf_areas(&mut t, &cloud, &r, false)?;
        table.push('\n');
        table.push_str(&area_lines(&t));
    }
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    Ok(TraitsResult {
        leaf_count: t.plant.leaf_count as u32,
        stem_height: nan(t.plant.stem_height),
        stem_diameter: nan(t.plant.stem_diameter),
        plant_height: nan(t.plant.plant_height),
        leaf_id: t.leaves.iter().map(|l| l.id).collect(),
        leaf_length: t.leaves.iter().map(|l| nan(l.length)).collect(),
        leaf_width: t.leaves.iter().map(|l| nan(l.width)).collect(),
        leaf_area: t.leaves.iter().map(|l| nan(l.area)).collect(),
        plant_leaf_area: nan(t.plant.leaf_area),
        units: t.units.clone(),
        table,
        json: serde_json::to_string_pretty(&t)
            .map_err(|e| Error::InvalidInput(format!("traits as JSON: {e}")))?,
    })
}

/// The area options `m` describes (validated; errors name `depth` and
/// `trim`), meshes kept.
pub fn area_options(m: &MeshParams) -> Result<AreaOptions, Error> {
    let mut o = AreaOptions {
        depth: (m.depth != 0).then_some(m.depth),
        keep_meshes: true,
        ..AreaOptions::default()
    };
    o.trim.threshold = m.trim;
    o.trim.fill_holes = m.fill_holes;
    o.validate()?;
    Ok(o)
}

/// The labels of a layer: `leaf` (one per point, >= 0) and `organ` (one per
/// point or empty).
fn labels(n: usize, organ: &[i32], leaf: &[i32]) -> Result<(Option<Vec<u8>>, Vec<u32>), Error> {
    if leaf.len() != n || !(organ.is_empty() || organ.len() == n) {
        return Err(Error::InvalidInput(format!(
            "{} leaf and {} organ labels for {n} points",
            leaf.len(),
            organ.len()
        )));
    }
    let leaf = leaf
        .iter()
        .map(|&l| u32::try_from(l))
        .collect::<Result<Vec<u32>, _>>()
        .map_err(|_| Error::InvalidInput("the `leaf` attribute has negative values".into()))?;
    let organ = (!organ.is_empty()).then(|| {
        organ
            .iter()
            .map(|&o| u8::try_from(o).unwrap_or(u8::MAX))
            .collect()
    });
    Ok((organ, leaf))
}

fn leaf_color(id: u32) -> [u8; 3] {
    organ_leaf_color(plantscan_core::segment::ORGAN_LEAF, id).map(|c| (c * 255.0).round() as u8)
}

/// Leaf meshes of a cloud given as flat arrays: from its labels (`leaf`
/// one per point; `organ` one per point or empty) or, with `leaf` empty,
/// segmented first as `p` says (then exactly `plantscan measure --meshes`'s
/// `leaves.ply`, through [`fill_leaf_areas_with`]).
pub fn leaf_meshes_flat(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    organ: &[i32],
    leaf: &[i32],
    p: &SegmentParams,
    m: &MeshParams,
) -> Result<LeafMeshesResult, Error> {
    let scale = check_scale(m.scale)?;
    let aopts = area_options(m)?;
    let opts = segment_options(p)?;
    let cloud = cloud_from(positions, colors, normals)?;
    let mut log = String::new();
    let segmented = leaf.is_empty();
    let (ids, areas, mesh) = if segmented {
        let r = pipeline::segment_cloud(&cloud, &opts)?;
        let mut t = measure_segmented(&cloud, &r, scale)?;
        let mesh = fill_leaf_areas_with(&mut t, &cloud, &r, &aopts)?;
        for l in &t.leaves {
            for n in l.notes.iter().filter(|n| n.starts_with("area:")) {
                let _ = writeln!(log, "leaf {}: {n}", l.id);
            }
        }
        let ids: Vec<u32> = t.leaves.iter().map(|l| l.id).collect();
        let areas: Vec<Option<f64>> = t.leaves.iter().map(|l| l.area).collect();
        (ids, areas, mesh)
    } else {
        let (organ, leaf) = labels(cloud.len(), organ, leaf)?;
        let up = opts
            .up
            .or_else(|| given_up(m.label_up_x, m.label_up_y, m.label_up_z))
            .unwrap_or_else(|| {
                let _ = writeln!(
                    log,
                    "note: no up axis with the labels or in the parameters: +z assumed"
                );
                Vector3::z()
            });
        if !(up.iter().all(|c| c.is_finite()) && up.norm() > 0.0) {
            return Err(Error::option("up", "must be a finite, non-zero vector"));
        }
        let up = up / up.norm();
        let (la, mesh) = core_leaf_meshes(&cloud, organ.as_deref(), &leaf, up, &aopts)?;
        let s2 = scale.map_or(1.0, |s| s * s);
        for l in &la {
            if let Some(reason) = &l.reason {
                let _ = writeln!(log, "leaf {}: area: {reason}", l.id);
            }
        }
        let ids = la.iter().map(|l| l.id).collect();
        let areas = la.iter().map(|l| l.area.map(|a| a * s2)).collect();
        (ids, areas, mesh)
    };
    if ids.is_empty() {
        return Err(Error::InvalidInput(
            "no leaves to mesh: the layer has no leaf points (segment a plant first, or check \
             its `leaf` attribute)"
                .into(),
        ));
    }
    let face_leaf: Vec<i32> = match mesh.face_properties.iter().find(|p| p.name == "leaf") {
        Some(plantscan_core::cloud::Property {
            values: plantscan_core::cloud::PropertyValues::I32(v),
            ..
        }) => v.clone(),
        _ => vec![0; mesh.faces.len()],
    };
    if mesh.faces.is_empty() {
        return Err(Error::InvalidInput(format!(
            "no leaf could be meshed ({} leaves): {}",
            ids.len(),
            log.trim_end().replace('\n', "; ")
        )));
    }
    let units = if scale.is_some() { "cm" } else { "model units" };
    let area_of = |id: u32| {
        ids.iter()
            .position(|&i| i == id)
            .and_then(|k| areas[k])
            .unwrap_or(f64::NAN)
    };
    let mut parts = Vec::new();
    if m.separate {
        let mut ids_with_faces: Vec<i32> = face_leaf.clone();
        ids_with_faces.dedup();
        for id in ids_with_faces {
            let mut map = vec![u32::MAX; mesh.vertices.len()];
            let (mut pos, mut faces) = (Vec::new(), Vec::new());
            for (f, _) in mesh.faces.iter().zip(&face_leaf).filter(|(_, l)| **l == id) {
                for &v in f {
                    let v = v as usize;
                    if map[v] == u32::MAX {
                        map[v] = (pos.len() / 3) as u32;
                        let q = mesh.vertices.positions[v];
                        pos.extend_from_slice(&[q.x, q.y, q.z]);
                    }
                    faces.push(map[v]);
                }
            }
            parts.push(LeafPart {
                id: id as u32,
                positions: pos,
                faces,
                area: area_of(id as u32),
                color: leaf_color(id as u32).to_vec(),
            });
        }
    }
    let total: Vec<f64> = areas.iter().flatten().copied().collect();
    let total_area = if total.is_empty() {
        f64::NAN
    } else {
        total.iter().sum()
    };
    let u2 = if scale.is_some() {
        "cm²"
    } else {
        "model units²"
    };
    let mut lines = String::new();
    for (k, id) in ids.iter().enumerate() {
        let faces = face_leaf.iter().filter(|&&l| l == *id as i32).count();
        match areas[k] {
            Some(a) => {
                let _ = writeln!(lines, "leaf {id}: area {a:.4} {u2}, {faces} faces");
            }
            None => {
                let _ = writeln!(lines, "leaf {id}: no area, no mesh");
            }
        }
    }
    let _ = write!(
        lines,
        "plantscan leaf meshes: {} of {} leaves meshed, total leaf area {total_area:.4} {u2}",
        ids.iter()
            .filter(|&&id| face_leaf.contains(&(id as i32)))
            .count(),
        ids.len()
    );
    log.push_str(&lines);
    let (positions, faces, face_leaf) = if m.separate {
        (Vec::new(), Vec::new(), Vec::new())
    } else {
        (
            mesh.vertices
                .positions
                .iter()
                .flat_map(|p| [p.x, p.y, p.z])
                .collect(),
            mesh.faces.iter().flatten().copied().collect(),
            face_leaf,
        )
    };
    let face_colors = face_leaf
        .iter()
        .flat_map(|&l| leaf_color(l as u32))
        .collect();
    Ok(LeafMeshesResult {
        parts,
        face_colors,
        positions,
        faces,
        face_leaf,
        leaf_area: ids.iter().map(|&id| area_of(id)).collect(),
        leaf_id: ids,
        total_area,
        units: units.to_string(),
        segmented,
        log,
    })
}

fn clean_cloud(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    params: &CleanParams,
) -> Result<CleanResult, String> {
    guard("clean", || clean_flat(positions, colors, normals, params))
}

fn segment_cloud(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    params: &SegmentParams,
) -> Result<SegmentResult, String> {
    guard("segmentation", || {
        segment_flat(positions, colors, normals, params)
    })
}

fn measure_traits(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    params: &SegmentParams,
    scale_cm_per_unit: f64,
    area: bool,
) -> Result<TraitsResult, String> {
    guard("traits", || {
        traits_flat(positions, colors, normals, params, scale_cm_per_unit, area)
    })
}

fn leaf_meshes(
    positions: &[f64],
    colors: &[f32],
    normals: &[f64],
    organ: &[i32],
    leaf: &[i32],
    params: &SegmentParams,
    mesh: &MeshParams,
) -> Result<LeafMeshesResult, String> {
    guard("leaf meshes", || {
        leaf_meshes_flat(positions, colors, normals, organ, leaf, params, mesh)
    })
}

fn plantscan_version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}

#[cfg(test)]
mod tests;
