//! Segmentation of a cleaned plant cloud into stem and individual leaves.
//!
//! Methods (see ARCHITECTURE.md for the measured comparison):
//! - [`euclidean`]: the seed thesis's region growing (two points adjacent
//!   when closer than `r_th`, clusters = connected components, small
//!   clusters are noise), with an automatic `r_th` ([`radius`]).
//! - [`dbscan`] and [`kmeans`]: baselines for side-by-side reports.
//! - [`auto`]: the default — organ classification plus leaf instances that
//!   works on touching leaves, rosettes and dense clouds.
//!
//! Every method returns a [`Segmentation`] with one organ code and one leaf
//! id per input point, in input order.

pub mod auto;
pub mod dbscan;
pub mod euclidean;
pub mod kmeans;
pub mod radius;

use nalgebra::Point3;

use crate::error::{Error, Result};
use crate::spatial::SpatialIndex;

/// Runs a method body `run` on `points`, building a k-d tree over them
/// first only when `needs_index` (automatic radius or eps); the build time
/// is added to the timings as `index` and to `total`.
pub(crate) fn with_optional_index(
    points: &[Point3<f64>],
    needs_index: bool,
    run: impl FnOnce(Option<&SpatialIndex>) -> Result<Segmentation>,
) -> Result<Segmentation> {
    if !needs_index {
        return run(None);
    }
    let t = std::time::Instant::now();
    let index = SpatialIndex::new(points);
    let build = t.elapsed().as_secs_f64();
    let mut seg = run(Some(&index))?;
    seg.timings.insert("index".into(), build);
    *seg.timings.entry("total".into()).or_insert(0.0) += build;
    Ok(seg)
}

/// Checks that a prebuilt `index` covers `points`.
pub(crate) fn check_index(points: &[Point3<f64>], index: &SpatialIndex) -> Result<()> {
    if index.len() != points.len() {
        return Err(Error::InvalidInput(format!(
            "spatial index covers {} points but {} were given",
            index.len(),
            points.len()
        )));
    }
    Ok(())
}

/// Organ code of a point: background, removed or noise.
pub const ORGAN_NONE: u8 = 0;
/// Organ code of a point: stem (incl. petioles and branches).
pub const ORGAN_STEM: u8 = 1;
/// Organ code of a point: leaf blade.
pub const ORGAN_LEAF: u8 = 2;

/// Per-leaf information of a segmentation.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LeafInfo {
    /// Leaf id (≥ 1), equal to the `leaf` value of its points.
    pub id: u32,
    /// Number of points.
    pub points: usize,
    /// Where the leaf meets the stem (or its petiole), model units.
    pub stipule: Option<Point3<f64>>,
    /// The leaf tip, model units.
    pub apex: Option<Point3<f64>>,
}

/// The result of a segmentation method.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Segmentation {
    /// Method name (`auto`, `euclidean`, `dbscan`, `kmeans`).
    pub method: String,
    /// Organ code per input point ([`ORGAN_NONE`], [`ORGAN_STEM`], [`ORGAN_LEAF`]).
    pub organ: Vec<u8>,
    /// Leaf id per input point (≥ 1 on leaf points, 0 elsewhere).
    pub leaf: Vec<u32>,
    /// One entry per leaf id, in increasing id order (ids are 1..=n).
    pub leaves: Vec<LeafInfo>,
    /// Parameters actually used (e.g. the chosen radius), model units.
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// Wall time of each stage, seconds.
    pub timings: std::collections::BTreeMap<String, f64>,
    /// Remarks (warnings, automatic choices made).
    pub notes: Vec<String>,
}

impl Segmentation {
    /// Number of leaves.
    pub fn leaf_count(&self) -> usize {
        self.leaves.len()
    }
}

/// A display colour for leaf `id` (RGB in `[0, 1]`): distinct hues spaced by
/// the golden angle, so neighbouring ids differ; stem points are drawn
/// brown and unlabelled points grey by [`organ_leaf_color`].
pub fn leaf_color(id: u32) -> [f32; 3] {
    let h = (id as f64 * 0.618_033_988_749_895).fract();
    let (s, v) = (0.75, 0.95);
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match i as u32 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r as f32, g as f32, b as f32]
}

/// The display colour of a point with organ code `organ` and leaf id `leaf`.
pub fn organ_leaf_color(organ: u8, leaf: u32) -> [f32; 3] {
    match organ {
        ORGAN_STEM => [0.55, 0.35, 0.17],
        ORGAN_LEAF if leaf > 0 => leaf_color(leaf),
        _ => [0.6, 0.6, 0.6],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaf_colours_are_distinct_and_in_range() {
        let cols: Vec<[f32; 3]> = (1..=40).map(leaf_color).collect();
        for (i, a) in cols.iter().enumerate() {
            assert!(a.iter().all(|c| (0.0..=1.0).contains(c)));
            if let Some(b) = cols.get(i + 1) {
                let d: f32 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
                assert!(d > 0.2, "leaves {} and {} look alike", i + 1, i + 2);
            }
        }
        assert_ne!(
            organ_leaf_color(ORGAN_STEM, 0),
            organ_leaf_color(ORGAN_NONE, 0)
        );
    }
}
