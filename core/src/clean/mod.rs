//! Automatic cleaning: outliers, down-sampling, ground and pot, vegetation
//! colour, and keeping the plant.
//!
//! The seed thesis removed background and outliers by hand in MeshLab
//! (7–12 minutes per plant); this module does it automatically. Each step is
//! available on its own — an options struct with documented units and a
//! `validate()`, and a [`StepReport`] saying what was removed and why — and
//! [`clean`] chains them.
//!
//! # Scale-free lengths
//!
//! Photogrammetry (SfM) clouds come in arbitrary units, so every length
//! option is a [`Length`]: either [`Length::Auto`] — a multiple of the
//! cloud's median nearest-neighbour spacing — or [`Length::Absolute`] in
//! model units. Reports always give the value actually used, in model units.
//!
//! # The default pipeline ([`clean`])
//!
//! 1. **Input check**: points with non-finite coordinates are dropped;
//!    fewer than [`MIN_POINTS`] distinct locations is an error (nothing to
//!    clean, and no scale to infer).
//! 2. **Voxel down-sampling** — only when [`CleanOptions::voxel`] is set.
//! 3. **Ground** ([`ground`]): RANSAC on a subsample, least-squares
//!    refinement, then a set of tests decides whether the plane really is
//!    the ground (plane at an extreme of the cloud, extending beyond the
//!    plant, not green). If it is: its normal (oriented toward the plant) is
//!    the up axis, and the ground and everything below it are removed.
//!    Plant-only clouds (laser scans, hand-cleaned SfM) have no ground and
//!    keep every point, including broad flat leaves.
//! 4. **Vegetation colour** ([`vegetation`]): when the cloud has colours and
//!    a ground was found, non-vegetation points (ExG − ExR below an Otsu
//!    threshold) are removed in the *pot zone* — from the ground up to the
//!    height where vegetation takes over — which removes the pot and soil
//!    without touching brownish plant parts higher up. Skipped (and
//!    reported) when colours are absent, not bimodal, or already all
//!    vegetation.
//! 5. **Statistical outliers** ([`outliers`]): PCL/Open3D-style SOR
//!    (k = 16, std ratio 2) on the remaining points, which never removes a
//!    point whose mean neighbour distance is within 3 × the median, nor a
//!    point attached to kept points (thin petiole tips).
//! 6. **Plant component** ([`component`]): connected components of a radius
//!    graph (`Auto(5.0)`); the largest is the plant, and nearby or large
//!    components are kept too (losing a leaf is worse than keeping a stray
//!    point).
//! 7. **Up axis**: [`CleanOptions::up`] if given; else the ground normal;
//!    else estimated from the plant's shape ([`up`]), with a confidence.
//!
//! `Auto` lengths of the ground and voxel steps refer to the spacing of the
//! input; those of the outlier and component steps to the spacing of the
//! points left after ground and colour removal (both are reported), since
//! ground and plant are often sampled at different densities.
//!
//! Not handled: without colours a pot is not removed (it is attached to the
//! plant through the soil; the report says so), and the shape-based up axis
//! is unreliable for plants whose leaves do not face up (maize: its
//! confidence is then low).
//!
//! Radius outlier removal ([`outliers::radius_outlier_mask`]) and voxel
//! down-sampling ([`voxel::voxel_downsample`]) are available as separate
//! steps.

use std::collections::BTreeMap;

use nalgebra::Vector3;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::spatial::{SpacingStats, SpatialIndex};

pub mod component;
pub mod ground;
pub mod outliers;
pub mod scene;
pub mod up;
pub mod vegetation;
pub mod voxel;

mod pipeline;

pub use component::{keep_plant_components, ComponentOptions};
pub use ground::{detect_ground, GroundDetection, GroundEvidence, GroundOptions};
pub use outliers::{
    radius_outlier_mask, remove_radius_outliers, remove_statistical_outliers,
    statistical_outlier_mask, RorOptions, SorOptions,
};
pub use pipeline::{clean, CleanOptions, CleanReport, Cleaned, UpSource};
pub use up::{estimate_up_from_shape, UpEstimate};
pub use vegetation::{excess_green_minus_red, vegetation_mask, VegetationMode, VegetationOptions};
pub use voxel::{voxel_downsample, VoxelOptions, Voxelized};

/// Smallest number of distinct point locations the cleaning steps accept.
pub const MIN_POINTS: usize = 4;

/// Number of distinct locations sampled to estimate the spacing.
pub(crate) const SPACING_SAMPLES: usize = 20_000;

/// A length option: a multiple of the median nearest-neighbour spacing, or
/// an absolute value in model units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Length {
    /// `Auto(m)`: `m` × the cloud's median nearest-neighbour spacing
    /// ([`SpacingStats::median`]). Use this for clouds of unknown scale.
    Auto(f64),
    /// An absolute length in model units.
    Absolute(f64),
}

impl Length {
    /// The length in model units for a cloud of median spacing `spacing`.
    pub fn resolve(&self, spacing: f64) -> f64 {
        match *self {
            Length::Auto(m) => m * spacing,
            Length::Absolute(v) => v,
        }
    }

    /// Checks that the value is finite and positive (or non-negative when
    /// `allow_zero`), naming the option `name` in the error.
    pub fn validate(&self, name: &'static str, allow_zero: bool) -> Result<()> {
        let v = match *self {
            Length::Auto(m) => m,
            Length::Absolute(v) => v,
        };
        let ok = v.is_finite() && (v > 0.0 || (allow_zero && v == 0.0));
        if ok {
            Ok(())
        } else {
            Err(Error::option(
                name,
                format!(
                    "must be a finite {} length, got {self}",
                    if allow_zero {
                        "non-negative"
                    } else {
                        "positive"
                    }
                ),
            ))
        }
    }
}

impl std::fmt::Display for Length {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Length::Auto(m) => write!(f, "auto:{m}"),
            Length::Absolute(v) => write!(f, "{v}"),
        }
    }
}

impl std::str::FromStr for Length {
    type Err = String;

    /// Parses `auto:M` or `Mx` (M × median spacing) or a plain number
    /// (model units).
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        let s = s.trim();
        let parse = |t: &str| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| format!("expected a number, `Mx` or `auto:M`, got `{s}`"))
        };
        if let Some(m) = s.strip_prefix("auto:") {
            Ok(Length::Auto(parse(m)?))
        } else if let Some(m) = s.strip_suffix('x') {
            Ok(Length::Auto(parse(m)?))
        } else {
            Ok(Length::Absolute(parse(s)?))
        }
    }
}

/// What one cleaning step did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StepReport {
    /// Step name (`"ground"`, `"statistical_outliers"`, ...).
    pub name: String,
    /// Points given to the step.
    pub input: usize,
    /// Points the step removed.
    pub removed: usize,
    /// Points the step kept (`input - removed`).
    pub kept: usize,
    /// True when the step did not run (see `notes` for why).
    pub skipped: bool,
    /// Parameters actually used, lengths in model units.
    pub parameters: BTreeMap<String, f64>,
    /// Human-readable decisions and reasons.
    pub notes: Vec<String>,
}

impl StepReport {
    /// A report for step `name` on `input` points with nothing removed yet.
    pub fn new(name: &str, input: usize) -> StepReport {
        StepReport {
            name: name.to_string(),
            input,
            kept: input,
            ..Default::default()
        }
    }

    /// Sets `removed`/`kept` from a keep-mask.
    pub fn count_mask(&mut self, keep: &[bool]) {
        self.input = keep.len();
        self.kept = keep.iter().filter(|&&k| k).count();
        self.removed = self.input - self.kept;
    }

    /// Records a parameter.
    pub fn param(&mut self, name: &str, value: f64) {
        self.parameters.insert(name.to_string(), value);
    }

    /// Records a note.
    pub fn note(&mut self, note: impl Into<String>) {
        self.notes.push(note.into());
    }

    /// A skipped step: nothing removed, with the reason.
    pub fn skipped(name: &str, input: usize, reason: impl Into<String>) -> StepReport {
        let mut r = StepReport::new(name, input);
        r.skipped = true;
        r.note(reason);
        r
    }
}

/// The result of a stand-alone filtering step on a cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Filtered {
    /// The kept points with all their attributes.
    pub cloud: PointCloud,
    /// Input index of every output point.
    pub kept: Vec<usize>,
    /// What was removed and why.
    pub report: StepReport,
}

impl Filtered {
    pub(crate) fn from_mask(cloud: &PointCloud, keep: &[bool], report: StepReport) -> Filtered {
        let (cloud, kept) = cloud.filter(keep);
        Filtered {
            cloud,
            kept,
            report,
        }
    }
}

/// Checks a cloud for the stand-alone steps: consistent attributes and at
/// least [`MIN_POINTS`] points.
pub(crate) fn check_cloud(cloud: &PointCloud) -> Result<()> {
    cloud.validate()?;
    if cloud.is_empty() {
        return Err(Error::InvalidInput(
            "cannot clean an empty point cloud".into(),
        ));
    }
    Ok(())
}

/// The median spacing of an index, as an error when it cannot be defined
/// and a length is needed.
pub(crate) fn spacing_of(index: &SpatialIndex) -> Result<SpacingStats> {
    let s = index.spacing_stats_sampled(SPACING_SAMPLES);
    if index.distinct_len() < MIN_POINTS || !(s.median > 0.0 && s.median.is_finite()) {
        return Err(Error::InvalidInput(format!(
            "need at least {MIN_POINTS} distinct finite points to infer the cloud's scale, \
             got {} ({} points in total)",
            index.distinct_len(),
            index.len()
        )));
    }
    Ok(s)
}

/// Whether `v` is a usable direction (finite, non-zero).
pub(crate) fn unit(v: &Vector3<f64>) -> Option<Vector3<f64>> {
    if v.iter().all(|c| c.is_finite()) {
        v.try_normalize(1e-300)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_parse_resolve_validate() {
        assert_eq!("3x".parse::<Length>().unwrap(), Length::Auto(3.0));
        assert_eq!("auto:2.5".parse::<Length>().unwrap(), Length::Auto(2.5));
        assert_eq!("0.01".parse::<Length>().unwrap(), Length::Absolute(0.01));
        assert!("abc".parse::<Length>().is_err());
        assert_eq!(Length::Auto(3.0).resolve(0.5), 1.5);
        assert_eq!(Length::Absolute(2.0).resolve(0.5), 2.0);
        assert!(Length::Auto(0.0).validate("x", false).is_err());
        assert!(Length::Auto(0.0).validate("x", true).is_ok());
        assert!(Length::Absolute(f64::NAN).validate("x", true).is_err());
        assert!(Length::Absolute(-1.0).validate("x", true).is_err());
        let e = Length::Auto(-1.0).validate("radius", false).unwrap_err();
        assert!(e.to_string().contains("radius"));
    }
}
