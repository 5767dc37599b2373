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
