//! DBSCAN (Ester et al. 1996) — a baseline of the thesis's comparison.
//!
//! * A point is a **core point** when at least `min_pts` points (itself
//!   included, as in scikit-learn and Open3D) lie within `eps` of it
//!   (inclusive).
//! * **Clusters** are the connected components of the core points under the
//!   `eps` adjacency (exact; the lock-free radius-graph components of the
//!   [`SpatialIndex`]).
//! * **Border points** (not core, within `eps` of a core point) join the
//!   cluster of their **nearest** core point (ties: the smaller index). This
//!   is deterministic; scikit-learn and Open3D give a border point to
//!   whichever cluster reaches it first in their scan order, so border
//!   points reachable from two clusters may differ — core points never do.
//! * Every other point is **noise** (organ 0).
//!
//! Clusters are mapped to stem and leaves exactly as for
//! [`super::euclidean`] ([`super::euclidean::map_clusters`]): the cluster at
//! the plant base is the stem, every other cluster a leaf.
//!
//! With `eps` unset it is chosen from the cloud ([`auto_eps`]: the radius
//! that makes 70 % of the points core points).
//!
//! Cost: one parallel neighbour count, one radius-graph pass over the core
//! points and one query per non-core point — a few tenths of a second per
//! million points on two cores.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::euclidean::{map_clusters, up_axis, NOISE};
use super::Segmentation;
use crate::error::{Error, Result};
use crate::spatial::SpatialIndex;

/// Options of [`segment`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct DbscanOptions {
    /// Neighbourhood radius, model units; `None` = automatic ([`auto_eps`]).
    pub eps: Option<f64>,
    /// Minimum number of points (the point itself included) within `eps` of
    /// a core point.
    pub min_pts: usize,
    /// The plant's up direction; `None` = `+z` (see
    /// [`super::euclidean::EuclideanOptions::up`]).
    pub up: Option<Vector3<f64>>,
}

/// Default `min_pts` (see [`auto_eps`] for how it was chosen).
pub const DEFAULT_MIN_PTS: usize = 10;

impl Default for DbscanOptions {
    fn default() -> Self {
        DbscanOptions {
            eps: None,
            min_pts: DEFAULT_MIN_PTS,
            up: None,
        }
    }
}

impl DbscanOptions {
    /// Options with a fixed `eps` and `min_pts`.
    pub fn new(eps: f64, min_pts: usize) -> Self {
        DbscanOptions {
            eps: Some(eps),
            min_pts,
            up: None,
        }
    }

    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if let Some(e) = self.eps {
            if !(e.is_finite() && e > 0.0) {
                return Err(Error::option(
                    "eps",
                    format!("must be finite and > 0 (model units), got {e}"),
                ));
            }
        }
        if self.min_pts == 0 {
            return Err(Error::option("min_pts", "must be at least 1"));
        }
        up_axis(self.up)?;
        Ok(())
    }
}

/// Raw DBSCAN result (before the stem/leaf mapping).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Clustering {
    /// Cluster of every point, `0..count` (numbered by decreasing core-point
    /// count, ties by smallest index), or [`NOISE`].
    pub labels: Vec<u32>,
    /// Whether each point is a core point.
    pub core: Vec<bool>,
    /// Number of clusters.
    pub count: usize,
}

/// DBSCAN of the indexed points (non-indexed points are noise); `index`
/// must have been built over `points`. See the [module docs](self) for the
/// exact rules. `eps < 0` or NaN makes every point noise.
///
/// Panics if `index.len() != points.len()`.
pub fn cluster(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    eps: f64,
    min_pts: usize,
) -> Clustering {
    let n = index.len();
    assert_eq!(n, points.len(), "index built over other points");
    let counts = index.radius_count_all(eps);
    let core: Vec<bool> = (0..n)
        .into_par_iter()
        .map(|i| index.is_indexed(i) && counts[i] + 1 >= min_pts)
        .collect();
    drop(counts);
    let comps = index.components_masked(eps, &core);
    let count = comps.count();
    let core_labels = comps.labels;
    let labels: Vec<u32> = (0..n)
        .into_par_iter()
        .with_min_len(1024)
        .map(|i| {
            if core[i] {
                return core_labels[i];
            }
            if !index.is_indexed(i) {
                return NOISE;
            }
            // Border point: the cluster of the nearest core point.
            let mut best: Option<(f64, usize)> = None;
            index.for_each_within(&points[i], eps, |nb| {
                if core[nb.index] {
                    let cand = (nb.distance, nb.index);
                    if best.is_none_or(|b| cand.0 < b.0 || (cand.0 == b.0 && cand.1 < b.1)) {
                        best = Some(cand);
                    }
                }
            });
            best.map_or(NOISE, |(_, j)| core_labels[j])
        })
        .collect();
    Clustering {
        labels,
        core,
        count,
    }
}

/// An automatically chosen `eps`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpsChoice {
    /// The radius, model units.
    pub eps: f64,
    /// Median nearest-neighbour spacing, model units.
    pub spacing: f64,
    /// What was done, for the notes.
    pub note: String,
}

/// Fraction of the points that the automatic `eps` makes core points.
pub const AUTO_CORE_FRACTION: f64 = 0.7;

/// Chooses `eps` from the cloud: **the 70th percentile
/// ([`AUTO_CORE_FRACTION`]) of the distance from each point to its
/// `(min_pts − 1)`-th nearest other point**, i.e. the radius that makes
/// 70 % of the points core points (over a deterministic sample of 20 000
/// points).
///
/// Evidence (90 synthetic plants: 5 species × 2 stages × 3 seeds × {default,
/// 3× denser, 2× noisier}, ARI over plant points): with `min_pts = 10` this
/// rule scored a mean ARI of 0.62 against 0.65 for the per-plant best
/// `eps`; the classic knee of the sorted k-distance curve (Kneedle) scored
/// 0.32 (0.53 at its best `min_pts`, 4), because on evenly sampled surfaces
/// the knee sits in the tail of outliers and sparse edges, far above the
/// radius at which thin structures (petioles) stop holding core points.
/// Percentiles from 60 % to 95 % and `min_pts` from 4 to 24 were tried; 70 %
/// with `min_pts = 10` was best (`bench/README.md`).
///
/// Falls back to the median spacing when fewer than `min_pts` points are
/// indexed (0 for a single location).
pub fn auto_eps(index: &SpatialIndex, min_pts: usize) -> EpsChoice {
    let spacing = super::radius::median_spacing(index);
    let k = min_pts.saturating_sub(1).max(1);
    let kd = k_distances(index, k, 20_000);
    let (eps, note) = match quantile(&kd, AUTO_CORE_FRACTION) {
        Some(e) if e > 0.0 => (
            e,
            format!(
                "automatic eps {e:.6} (70th percentile of the {k}-th-neighbour distance; \
                 {:.2} x median spacing)",
                if spacing > 0.0 { e / spacing } else { 0.0 }
            ),
        ),
        _ => (
            spacing,
            format!("automatic eps: too few points for the {k}-th-neighbour distance; median spacing {spacing:.6}"),
        ),
    };
    EpsChoice { eps, spacing, note }
}

/// The `q`-quantile (nearest rank) of an ascending slice; `None` if empty.
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    Some(sorted[i])
}

/// Distance from a deterministic, evenly strided sample of at most
/// `samples` indexed points to their `k`-th nearest other point, sorted
/// ascending (points with fewer than `k` others are skipped).
pub fn k_distances(index: &SpatialIndex, k: usize, samples: usize) -> Vec<f64> {
    let idx: Vec<usize> = (0..index.len()).filter(|&i| index.is_indexed(i)).collect();
    if idx.is_empty() || k == 0 || samples == 0 {
        return Vec::new();
    }
    let m = samples.min(idx.len());
    let mut d: Vec<f64> = (0..m)
        .into_par_iter()
        .with_min_len(256)
        .filter_map(|s| {
            let i = idx[(s as u128 * idx.len() as u128 / m as u128) as usize];
            let nb = index.neighbors_of(i, k);
            (nb.len() == k).then(|| nb[k - 1].distance)
        })
        .collect();
    d.sort_unstable_by(f64::total_cmp);
    d
}

/// Knee of an ascending curve (Kneedle: the point farthest below the chord
/// of the normalised curve). `None` for fewer than three values or a flat
/// curve. (The classic DBSCAN `eps` heuristic on the k-distance curve; kept
/// for the comparison in `bench/README.md`, not used by [`auto_eps`].)
pub fn knee(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    if n < 3 {
        return None;
    }
    let (y0, y1) = (sorted[0], sorted[n - 1]);
    if y1 <= y0 {
        return None;
    }
    let (mut best, mut at) = (f64::NEG_INFINITY, 0);
    for (i, &y) in sorted.iter().enumerate() {
        let x = i as f64 / (n - 1) as f64;
        let d = x - (y - y0) / (y1 - y0);
        if d > best {
            best = d;
            at = i;
        }
    }
    Some(sorted[at])
}

/// DBSCAN segmentation of `points` (see the [module docs](self)).
pub fn segment(points: &[Point3<f64>], opts: &DbscanOptions) -> Result<Segmentation> {
    opts.validate()?;
    let t = Instant::now();
    let index = SpatialIndex::new(points);
    let build = t.elapsed().as_secs_f64();
    let mut seg = segment_with_index(points, &index, opts)?;
    seg.timings.insert("index".into(), build);
    *seg.timings.entry("total".into()).or_insert(0.0) += build;
    Ok(seg)
}

/// [`segment`] with a prebuilt index over the same `points`.
pub fn segment_with_index(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    opts: &DbscanOptions,
) -> Result<Segmentation> {
    opts.validate()?;
    if index.len() != points.len() {
        return Err(Error::InvalidInput(format!(
            "spatial index covers {} points but {} were given",
            index.len(),
            points.len()
        )));
    }
    let t0 = Instant::now();
    let mut timings = BTreeMap::new();
    let mut notes = Vec::new();
    let mut parameters = BTreeMap::new();
    let eps = match opts.eps {
        Some(e) => e,
        None => {
            let t = Instant::now();
            let c = auto_eps(index, opts.min_pts);
            timings.insert("eps".into(), t.elapsed().as_secs_f64());
            parameters.insert("spacing_median".into(), c.spacing);
            notes.push(c.note);
            c.eps
        }
    };
    parameters.insert("eps".into(), eps);
    parameters.insert("min_pts".into(), opts.min_pts as f64);
    let t = Instant::now();
    let c = cluster(points, index, eps, opts.min_pts);
    timings.insert("dbscan".into(), t.elapsed().as_secs_f64());
    parameters.insert(
        "core_points".into(),
        c.core.iter().filter(|&&b| b).count() as f64,
    );
    let t = Instant::now();
    let mut seg = map_clusters(points, &c.labels, up_axis(opts.up)?, "dbscan");
    timings.insert("mapping".into(), t.elapsed().as_secs_f64());
    timings.insert("total".into(), t0.elapsed().as_secs_f64());
    let not_indexed = points.len() - index.indexed_len();
    if not_indexed > 0 {
        notes.push(format!(
            "{not_indexed} non-finite (or out-of-range) points were labelled noise"
        ));
    }
    seg.parameters.append(&mut parameters);
    seg.timings = timings;
    notes.append(&mut seg.notes);
    seg.notes = notes;
    Ok(seg)
}
