//! The default cleaning pipeline (see the [module docs](super)).

use nalgebra::{Point3, Vector3};

use super::component::{keep_plant_components, ComponentOptions};
use super::ground::{detect_ground, GroundDetection, GroundOptions};
use super::outliers::{radius_outlier_mask, statistical_outlier_mask, RorOptions, SorOptions};
use super::up::estimate_up_from_shape;
use super::vegetation::{pot_zone_top, vegetation_mask, VegetationMode, VegetationOptions};
use super::voxel::{voxel_downsample, VoxelOptions};
use super::{unit, StepReport, MIN_POINTS, SPACING_SAMPLES};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::geometry::Plane;
use crate::spatial::{SpacingStats, SpatialIndex};

/// Options of [`clean`]. `None` disables a step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CleanOptions {
    /// Known up direction (any length); overrides the estimate, orients the
    /// ground plane and restricts it to within
    /// [`GroundOptions::max_tilt_deg`] of this direction. Default `None`.
    pub up: Option<Vector3<f64>>,
    /// Voxel down-sampling first. Default `None` (off).
    pub voxel: Option<VoxelOptions>,
    /// Ground detection and removal. Default on.
    pub ground: Option<GroundOptions>,
    /// Vegetation colour mask (see [`VegetationMode`]). Default `Auto`.
    pub vegetation: VegetationOptions,
    /// Radius outlier removal. Default `None` (off).
    pub ror: Option<RorOptions>,
    /// Statistical outlier removal. Default on: k = 16, std ratio 2, never
    /// removing points within 3 × the median mean neighbour distance, nor
    /// points attached to kept ones.
    pub sor: Option<SorOptions>,
    /// Keeping the plant's connected components. Default on.
    pub component: Option<ComponentOptions>,
}

impl Default for CleanOptions {
    fn default() -> Self {
        CleanOptions {
            up: None,
            voxel: None,
            ground: Some(GroundOptions::default()),
            vegetation: VegetationOptions::default(),
            ror: None,
            sor: Some(SorOptions {
                k: 16,
                std_ratio: 2.0,
                protect_ratio: Some(3.0),
                rescue_attached: true,
            }),
            component: Some(ComponentOptions::default()),
        }
    }
}

impl CleanOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if let Some(u) = &self.up {
            if unit(u).is_none() {
                return Err(Error::option(
                    "up",
                    format!("must be a finite non-zero vector, got {u:?}"),
                ));
            }
        }
        if let Some(v) = &self.voxel {
            v.validate()?;
        }
        if let Some(g) = &self.ground {
            g.validate()?;
        }
        self.vegetation.validate()?;
        if let Some(r) = &self.ror {
            r.validate()?;
        }
        if let Some(s) = &self.sor {
            s.validate()?;
        }
        if let Some(c) = &self.component {
            c.validate()?;
        }
        Ok(())
    }
}

/// Where the up axis of a [`CleanReport`] comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum UpSource {
    /// [`CleanOptions::up`].
    Override,
    /// The ground plane's normal.
    GroundPlane,
    /// The plant's shape ([`estimate_up_from_shape`]).
    PlantShape,
    /// Nothing worked; +z assumed (confidence 0).
    Assumed,
}

/// What [`clean`] did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CleanReport {
    /// Points in the input cloud.
    pub input_points: usize,
    /// Points in the output cloud.
    pub output_points: usize,
    /// Every step, in order.
    pub steps: Vec<StepReport>,
    /// Unit up direction.
    pub up: Vector3<f64>,
    /// Where `up` comes from.
    pub up_source: UpSource,
    /// Confidence in `up`, in `[0, 1]`: 1 for an override, 0.95 for an
    /// accepted ground plane, the shape estimate's own confidence otherwise
    /// (below 0.5: treat as a guess).
    pub up_confidence: f64,
    /// The ground plane (normal = up toward the plant), if one was found.
    pub ground: Option<Plane>,
    /// Ground detection details (every candidate plane and its tests).
    pub ground_detection: Option<GroundDetection>,
    /// Nearest-neighbour spacing of the input (after down-sampling), which
    /// `Auto` lengths of the ground and voxel steps refer to.
    pub spacing: SpacingStats,
    /// Spacing of the points left after ground and colour removal, which
    /// `Auto` lengths of the outlier and component steps refer to.
    pub plant_spacing: SpacingStats,
    /// General remarks.
    pub notes: Vec<String>,
}

/// Result of [`clean`].
#[derive(Debug, Clone, PartialEq)]
pub struct Cleaned {
    /// The plant.
    pub cloud: PointCloud,
    /// Input index of every output point; with down-sampling, the smallest
    /// input index of the output point's voxel.
    pub kept: Vec<usize>,
    /// With down-sampling: the output point of every input point
    /// (`u32::MAX` when removed). `None` without down-sampling.
    pub output_of: Option<Vec<u32>>,
    /// What was done.
    pub report: CleanReport,
}

/// Cleans a plant point cloud (see the [module docs](super) for the
/// steps). Errors: invalid options, an empty cloud or one with fewer than
/// [`MIN_POINTS`] distinct finite points, and a cloud with nothing above
/// its ground.
pub fn clean(cloud: &PointCloud, opts: &CleanOptions) -> Result<Cleaned> {
    opts.validate()?;
    cloud.validate()?;
    if cloud.is_empty() {
        return Err(Error::InvalidInput(
            "cannot clean an empty point cloud".into(),
        ));
    }
    let n_in = cloud.len();
    let mut steps = Vec::new();
    let mut notes = Vec::new();
    let up_hint = opts.up.as_ref().and_then(unit);

    // 1. Non-finite points.
    let finite: Vec<bool> = cloud
        .positions
        .iter()
        .map(|p| p.iter().all(|c| c.is_finite()))
        .collect();
    let n_bad = finite.iter().filter(|&&f| !f).count();
    if n_bad > 0 {
        let mut r = StepReport::new("non_finite", n_in);
        r.count_mask(&finite);
        r.note(format!(
            "{n_bad} point(s) with NaN or infinite coordinates removed"
        ));
        steps.push(r);
    }

    // 2. Optional down-sampling; `work` is the cloud the steps run on.
    let (work_owned, voxel_map) = match &opts.voxel {
        None => (None, None),
        Some(v) => {
            let vx = voxel_downsample(cloud, v, None)?;
            steps.push(vx.report.clone());
            (Some(vx.cloud), Some((vx.voxel_of, vx.first)))
        }
    };
    let work: &PointCloud = work_owned.as_ref().unwrap_or(cloud);
    let pts = &work.positions;
    let n = work.len();
    let mut alive: Vec<bool> = if work_owned.is_some() {
        vec![true; n]
    } else {
        finite
    };

    // Spacing of the whole cloud.
    let index0 = SpatialIndex::new(pts);
    let spacing = index0.spacing_stats_sampled(SPACING_SAMPLES);
    if index0.distinct_len() < MIN_POINTS || spacing.median.is_nan() || spacing.median <= 0.0 {
        return Err(Error::InvalidInput(format!(
            "need at least {MIN_POINTS} distinct finite points to clean a cloud, got {} \
             ({n_in} points in total)",
            index0.distinct_len()
        )));
    }
    let s0 = spacing.median;

    // 3. Ground.
    let mut detection = None;
    let mut ground_plane = None;
    match &opts.ground {
        None => steps.push(StepReport::skipped("ground", n, "disabled")),
        Some(g) => {
            let det = detect_ground(pts, work.colors.as_deref(), s0, up_hint, g)?;
            if det.only_ground {
                return Err(Error::InvalidInput(format!(
                    "no plant above the ground: {:.0} % of the points lie on one non-green plane \
                     and almost nothing above it",
                    100.0 * det.candidates[0].inlier_fraction
                )));
            }
            let keep = det.keep_mask(pts);
            let before = alive.iter().filter(|&&a| a).count();
            for (a, k) in alive.iter_mut().zip(&keep) {
                *a &= *k;
            }
            let mut r = det.report(&keep);
            r.input = before;
            r.kept = alive.iter().filter(|&&a| a).count();
            r.removed = before - r.kept;
            steps.push(r);
            ground_plane = det.plane;
            detection = Some(det);
        }
    }
    let left = alive.iter().filter(|&&a| a).count();
    if ground_plane.is_some() && left < 10.max(n / 2000) {
        return Err(Error::InvalidInput(format!(
            "no plant above the ground: the ground plane and the points below it hold all but \
             {left} of {n} points"
        )));
    }

    // 4. Vegetation colour.
    steps.push(vegetation_step(
        work,
        &mut alive,
        ground_plane.as_ref(),
        s0,
        &opts.vegetation,
    )?);

    // Index of the remaining points (reuse the first when nothing went).
    let sub: Vec<usize> = (0..n).filter(|&i| alive[i]).collect();
    let (index1, sub_pts) = if sub.len() == index0.indexed_len() && sub.len() == n {
        (index0, None)
    } else {
        drop(index0);
        let sp: Vec<Point3<f64>> = sub.iter().map(|&i| pts[i]).collect();
        (SpatialIndex::new(&sp), Some(sp))
    };
    let sub_pts: &[Point3<f64>] = sub_pts.as_deref().unwrap_or(pts);
    let plant_spacing = index1.spacing_stats_sampled(SPACING_SAMPLES);
    let s1 = if plant_spacing.median > 0.0 {
        plant_spacing.median
    } else {
        s0
    };
    let mut keep1 = vec![true; sub.len()];

    // 5. Radius outliers (optional), then statistical outliers.
    if let Some(ror) = &opts.ror {
        let (k, r) = radius_outlier_mask(&index1, ror, Some(s1))?;
        keep1.iter_mut().zip(&k).for_each(|(a, b)| *a &= *b);
        steps.push(r);
    }
    match &opts.sor {
        None => steps.push(StepReport::skipped(
            "statistical_outliers",
            sub.len(),
            "disabled",
        )),
        Some(sor) => {
            let (k, mut r) = statistical_outlier_mask(&index1, sor)?;
            let before = keep1.iter().filter(|&&a| a).count();
            keep1.iter_mut().zip(&k).for_each(|(a, b)| *a &= *b);
            r.input = before;
            r.kept = keep1.iter().filter(|&&a| a).count();
            r.removed = before - r.kept;
            steps.push(r);
        }
    }

    // 6. Plant component.
    match &opts.component {
        None => steps.push(StepReport::skipped(
            "plant_component",
            sub.len(),
            "disabled",
        )),
        Some(c) => {
            let (k, r) = keep_plant_components(sub_pts, &index1, Some(&keep1), s1, c)?;
            keep1 = k;
            steps.push(r);
        }
    }
    drop(index1);
    let kept_work: Vec<usize> = sub
        .iter()
        .zip(&keep1)
        .filter(|(_, &k)| k)
        .map(|(&i, _)| i)
        .collect();
    if kept_work.is_empty() {
        return Err(Error::InvalidInput(
            "cleaning removed every point: no plant found".into(),
        ));
    }

    // 7. Up axis.
    let (up, up_source, up_confidence) = if let Some(u) = up_hint {
        (u, UpSource::Override, 1.0)
    } else if let Some(g) = &ground_plane {
        (g.normal, UpSource::GroundPlane, 0.95)
    } else {
        let plant: Vec<Point3<f64>> = kept_work.iter().map(|&i| pts[i]).collect();
        match estimate_up_from_shape(&plant) {
            Some(e) => {
                notes.push(format!(
                    "no ground plane: up estimated from the plant's shape (confidence {:.2})",
                    e.confidence
                ));
                notes.extend(e.notes.iter().cloned());
                (e.up, UpSource::PlantShape, e.confidence)
            }
            None => {
                notes.push("up axis could not be estimated: +z assumed".into());
                (Vector3::z(), UpSource::Assumed, 0.0)
            }
        }
    };
    if let (Some(u), Some(g)) = (up_hint, &ground_plane) {
        let ang = g.normal.dot(&u).clamp(-1.0, 1.0).acos().to_degrees();
        notes.push(format!(
            "ground normal is {ang:.1} deg from the given up axis"
        ));
    }

    // Output.
    let out = work.select(&kept_work);
    let (kept, output_of) = match voxel_map {
        None => (kept_work, None),
        Some((voxel_of, first)) => {
            let mut out_of_voxel = vec![u32::MAX; n];
            for (o, &v) in kept_work.iter().enumerate() {
                out_of_voxel[v] = o as u32;
            }
            let output_of = voxel_of
                .iter()
                .map(|&v| {
                    if v == u32::MAX {
                        u32::MAX
                    } else {
                        out_of_voxel[v as usize]
                    }
                })
                .collect();
            (
                kept_work.iter().map(|&v| first[v]).collect(),
                Some(output_of),
            )
        }
    };
    let report = CleanReport {
        input_points: n_in,
        output_points: out.len(),
        steps,
        up,
        up_source,
        up_confidence,
        ground: ground_plane.map(|g| {
            if g.normal.dot(&up) < 0.0 {
                g.flipped()
            } else {
                g
            }
        }),
        ground_detection: detection,
        spacing,
        plant_spacing,
        notes,
    };
    Ok(Cleaned {
        cloud: out,
        kept,
        output_of,
        report,
    })
}

/// The vegetation step of the pipeline: updates `alive`, returns its report.
fn vegetation_step(
    work: &PointCloud,
    alive: &mut [bool],
    ground: Option<&Plane>,
    spacing: f64,
    opts: &VegetationOptions,
) -> Result<StepReport> {
    let n_alive = alive.iter().filter(|&&a| a).count();
    let Some(colors) = work.colors.as_ref() else {
        return Ok(StepReport::skipped(
            "vegetation",
            n_alive,
            "no colours: vegetation mask not used (a pot, if any, is not removed by colour)",
        ));
    };
    if opts.mode == VegetationMode::Never {
        return Ok(StepReport::skipped("vegetation", n_alive, "disabled"));
    }
    let idx: Vec<usize> = (0..alive.len()).filter(|&i| alive[i]).collect();
    let cols: Vec<[f32; 3]> = idx.iter().map(|&i| colors[i]).collect();
    let mask = vegetation_mask(&cols, opts)?;
    let mut r = mask.report;
    r.input = n_alive;
    if !mask.usable {
        r.skipped = true;
        r.kept = n_alive;
        r.removed = 0;
        return Ok(r);
    }
    let remove: Vec<bool> = match (opts.mode, ground) {
        (VegetationMode::Always, _) => mask.is_vegetation.iter().map(|&v| !v).collect(),
        (_, Some(g)) => {
            let h: Vec<f64> = idx
                .iter()
                .map(|&i| g.signed_distance(&work.positions[i]))
                .collect();
            let hmax = h.iter().copied().fold(0.0f64, f64::max);
            let slab = (2.0 * spacing).max(hmax / 100.0);
            let top = pot_zone_top(&h, &mask.is_vegetation, slab);
            r.param("pot_zone_top", top);
            r.note(format!(
                "non-vegetation points removed up to {top:.6} above the ground (pot zone)"
            ));
            h.iter()
                .zip(&mask.is_vegetation)
                .map(|(&hh, &v)| !v && hh < top)
                .collect()
        }
        (_, None) => {
            r.skipped = true;
            r.kept = n_alive;
            r.removed = 0;
            r.note("no ground plane: colour not used to remove points (mode Auto)");
            return Ok(r);
        }
    };
    let mut removed = 0;
    for (&i, &rm) in idx.iter().zip(&remove) {
        if rm {
            alive[i] = false;
            removed += 1;
        }
    }
    r.removed = removed;
    r.kept = n_alive - removed;
    Ok(r)
}
