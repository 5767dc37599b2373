//! Automatic choice of the region-growing radius `r_th`, the ARI oracle,
//! and the evaluation helpers of the segmentation reports.
//!
//! The thesis picked `r_th` by hand for every plant. [`auto_radius`] picks it
//! from the cloud alone; [`best_radius_by_ari`] is the oracle used in the
//! side-by-side reports ("best `r_th` per plant, chosen by ARI against the
//! truth").

use nalgebra::Point3;
use rayon::prelude::*;

use super::euclidean::{drop_small, NOISE};
use super::{Segmentation, ORGAN_LEAF, ORGAN_STEM};
use crate::error::{Error, Result};
use crate::metrics::adjusted_rand_index;
use crate::spatial::SpatialIndex;

/// Samples used to estimate the median nearest-neighbour spacing.
const SPACING_SAMPLES: usize = 20_000;

/// The automatic radius is the smallest at which at most this fraction of
/// the indexed points is noise (see [`auto_radius`] for the evidence).
pub const AUTO_NOISE_FRACTION: f64 = 0.05;

/// Search range of the automatic radius, in multiples of the median
/// nearest-neighbour spacing.
pub const AUTO_RANGE: (f64, f64) = (1.0, 8.0);

/// Relative precision of the automatic radius (bisection stops when the
/// bracket is narrower than this ratio).
const AUTO_TOLERANCE: f64 = 1.005;

/// An automatically chosen radius.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RadiusChoice {
    /// The radius, model units.
    pub radius: f64,
    /// Median nearest-neighbour spacing (distinct locations), model units.
    pub spacing: f64,
    /// `radius / spacing` (0 when the spacing is 0).
    pub multiple: f64,
    /// Fraction of the indexed points that are noise at `radius`.
    pub noise_fraction: f64,
    /// Number of radius-graph evaluations the search took.
    pub evaluations: usize,
    /// How it was chosen, for [`Segmentation::notes`].
    pub note: String,
}

/// Median nearest-neighbour spacing of the indexed points (over a
/// deterministic sample of 20 000 distinct locations; 0 when fewer than two
/// distinct locations).
pub fn median_spacing(index: &SpatialIndex) -> f64 {
    index.spacing_stats_sampled(SPACING_SAMPLES).median
}

/// Fraction of the indexed points that lie in radius-graph components with
/// fewer than `min_points` points (0 when nothing is indexed).
pub fn noise_fraction(index: &SpatialIndex, radius: f64, min_points: usize) -> f64 {
    let n = index.indexed_len();
    if n == 0 {
        return 0.0;
    }
    let c = index.components(radius);
    let noise: usize = c.sizes.iter().filter(|&&s| s < min_points).sum();
    noise as f64 / n as f64
}

/// Chooses `r_th` from the cloud alone: **the smallest radius at which at
/// most 5 % ([`AUTO_NOISE_FRACTION`]) of the points are noise** (in
/// clusters below `min_points`).
///
/// The noise fraction can only fall as the radius grows (clusters only
/// merge), so the radius is found by bisection on a log scale between 1 and
/// 8 times the median nearest-neighbour spacing ([`AUTO_RANGE`]), to 0.5 %;
/// about ten radius-graph evaluations.
///
/// Why: on sampled surfaces the radius graph percolates sharply — below the
/// threshold the plant shatters into fragments, above it leaves, stem and
/// touching leaves merge. The best ARI sits right at the threshold, where
/// thin structures (petioles, leaf tips) are still broken but blades hold
/// together. "95 % of the points are in real clusters" finds that
/// threshold per cloud; on 90 synthetic plants (5 species × 2 stages ×
/// 3 seeds × {default, 3× denser, 2× noisier}) it scored a mean ARI of
/// 0.54 against 0.60 for the per-plant oracle; the best fixed multiple of
/// the spacing (2.6×) scored 0.52 at the default density but only 0.35 on
/// the denser and noisier clouds; the widest cluster-count plateau 0.12 and
/// the knee of the cluster-count curve 0.05 (full table in
/// `bench/README.md`).
///
/// With fewer than two distinct indexed locations the radius is 0 (exact
/// duplicates are still adjacent). If even 8 × spacing leaves more than 5 %
/// noise (a very sparse or outlier-ridden cloud), 8 × spacing is used and
/// the note says so.
pub fn auto_radius(index: &SpatialIndex, min_points: usize) -> RadiusChoice {
    let spacing = median_spacing(index);
    if spacing <= 0.0 || !spacing.is_finite() {
        return RadiusChoice {
            radius: 0.0,
            spacing: 0.0,
            multiple: 0.0,
            noise_fraction: 0.0,
            evaluations: 0,
            note: "automatic radius: fewer than two distinct points, radius 0".into(),
        };
    }
    let target = AUTO_NOISE_FRACTION;
    let mut evaluations = 0;
    let mut eval = |r: f64| {
        evaluations += 1;
        noise_fraction(index, r, min_points)
    };
    let (mut lo, mut hi) = (AUTO_RANGE.0 * spacing, AUTO_RANGE.1 * spacing);
    let f_hi = eval(hi);
    let (radius, noise, note) = if f_hi > target {
        (
            hi,
            f_hi,
            format!(
                "automatic radius: even {} x median spacing leaves {:.1} % noise; using it",
                AUTO_RANGE.1,
                100.0 * f_hi
            ),
        )
    } else {
        let f_lo = eval(lo);
        if f_lo <= target {
            (lo, f_lo, String::new())
        } else {
            let mut f_best = f_hi;
            while hi / lo > AUTO_TOLERANCE {
                let mid = (lo * hi).sqrt();
                let f = eval(mid);
                if f <= target {
                    hi = mid;
                    f_best = f;
                } else {
                    lo = mid;
                }
            }
            (hi, f_best, String::new())
        }
    };
    let multiple = radius / spacing;
    let note = if note.is_empty() {
        format!(
            "automatic radius {radius:.6} = {multiple:.3} x median spacing {spacing:.6} \
             (smallest with <= {:.0} % noise: {:.2} %)",
            100.0 * target,
            100.0 * noise
        )
    } else {
        note
    };
    RadiusChoice {
        radius,
        spacing,
        multiple,
        noise_fraction: noise,
        evaluations,
        note,
    }
}

/// `count` radii log-spaced from `lo` to `hi` multiples of the median
/// spacing (inclusive). Empty when the spacing is 0 or the range is invalid.
pub fn candidate_radii(index: &SpatialIndex, lo: f64, hi: f64, count: usize) -> Vec<f64> {
    let s = median_spacing(index);
    log_space(s * lo, s * hi, count)
}

/// `count` values log-spaced from `a` to `b` (inclusive); empty unless
/// `0 < a <= b` are finite and `count > 0`.
pub fn log_space(a: f64, b: f64, count: usize) -> Vec<f64> {
    if !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b) || count == 0 {
        return Vec::new();
    }
    if count == 1 {
        return vec![a];
    }
    let (la, lb) = (a.ln(), b.ln());
    (0..count)
        .map(|k| (la + (lb - la) * k as f64 / (count - 1) as f64).exp())
        .collect()
}

/// One radius of a sweep.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SweepPoint {
    /// The radius.
    pub radius: f64,
    /// Clusters with at least `min_points` points.
    pub clusters: usize,
    /// Points in smaller clusters (noise) or not indexed.
    pub noise: usize,
    /// Size of the largest cluster.
    pub largest: usize,
}

/// Cluster statistics of the radius graph at every radius of `radii`.
pub fn sweep(index: &SpatialIndex, radii: &[f64], min_points: usize) -> Vec<SweepPoint> {
    radii
        .iter()
        .map(|&r| {
            let c = index.components(r);
            let clusters = c.sizes.iter().take_while(|&&s| s >= min_points).count();
            let kept: usize = c.sizes[..clusters].iter().sum();
            SweepPoint {
                radius: r,
                clusters,
                noise: index.len() - kept,
                largest: c.sizes.first().copied().unwrap_or(0),
            }
        })
        .collect()
}

/// The result of [`best_radius_by_ari`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RadiusScore {
    /// The candidate with the highest ARI (the smallest such on ties).
    pub radius: f64,
    /// Its ARI.
    pub ari: f64,
    /// `(radius, ARI)` for every candidate, in the order given.
    pub curve: Vec<(f64, f64)>,
}

/// The oracle: the candidate radius whose Euclidean clustering (clusters
/// below `min_points` = noise, each noise point its own label) has the
/// highest adjusted Rand index against `truth` (one label per point; the
/// caller passes the points to score, e.g. plant points only — see
/// [`truth_labels`]).
///
/// The stem/leaf mapping is a relabelling of clusters, so this is also the
/// ARI of [`super::euclidean::segment`] at that radius (as computed by
/// [`plant_ari`]).
pub fn best_radius_by_ari_with(
    points: &[Point3<f64>],
    truth: &[i64],
    candidates: &[f64],
    min_points: usize,
) -> Result<RadiusScore> {
    if truth.len() != points.len() {
        return Err(Error::InvalidInput(format!(
            "{} truth labels for {} points",
            truth.len(),
            points.len()
        )));
    }
    if candidates.is_empty() {
        return Err(Error::option("candidates", "at least one radius is needed"));
    }
    if let Some(r) = candidates.iter().find(|r| !(r.is_finite() && **r >= 0.0)) {
        return Err(Error::option(
            "candidates",
            format!("radii must be finite and >= 0, got {r}"),
        ));
    }
    let index = SpatialIndex::new(points);
    let curve: Vec<(f64, f64)> = candidates
        .iter()
        .map(|&r| {
            let labels = drop_small(index.components(r), min_points.max(1));
            (r, adjusted_rand_index(truth, &cluster_labels(&labels)))
        })
        .collect();
    let (radius, ari) =
        curve
            .iter()
            .copied()
            .fold((f64::NAN, f64::NEG_INFINITY), |best, (r, a)| {
                if a > best.1 || (a == best.1 && r < best.0) {
                    (r, a)
                } else {
                    best
                }
            });
    Ok(RadiusScore { radius, ari, curve })
}

/// [`best_radius_by_ari_with`] with the default minimum cluster size (10).
pub fn best_radius_by_ari(
    points: &[Point3<f64>],
    truth: &[i64],
    candidates: &[f64],
) -> Result<RadiusScore> {
    best_radius_by_ari_with(points, truth, candidates, 10)
}

/// Cluster labels for the ARI: cluster ids as they are, each noise point its
/// own negative label.
pub fn cluster_labels(labels: &[u32]) -> Vec<i64> {
    labels
        .par_iter()
        .enumerate()
        .map(|(i, &l)| {
            if l == NOISE {
                -(i as i64) - 1
            } else {
                l as i64
            }
        })
        .collect()
}

/// Truth labels for the ARI from synthetic (or manual) labels: the leaf id
/// on blade points (organ 2), 0 on stem points (organ 1, petioles included),
/// -1 elsewhere (background, outliers: filter them out before scoring).
pub fn truth_labels(organ: &[u8], leaf: &[u32]) -> Vec<i64> {
    organ
        .iter()
        .zip(leaf)
        .map(|(&o, &l)| match o {
            ORGAN_STEM => 0,
            ORGAN_LEAF => l as i64,
            _ => -1,
        })
        .collect()
}

/// Predicted labels for the ARI: the leaf id on leaf points, 0 on stem
/// points, and a distinct negative label per noise point (noise is "not
/// assigned", not one big cluster).
pub fn prediction_labels(seg: &Segmentation) -> Vec<i64> {
    seg.organ
        .iter()
        .zip(&seg.leaf)
        .enumerate()
        .map(|(i, (&o, &l))| match o {
            ORGAN_STEM => 0,
            ORGAN_LEAF => l as i64,
            _ => -(i as i64) - 1,
        })
        .collect()
}

/// ARI of a segmentation over the **plant points** (truth organ 1 or 2)
/// against the truth (leaf id per blade, one label for the stem system).
/// This is the number of the project's segmentation report. Returns
/// [`Error::InvalidInput`] on length mismatches.
pub fn plant_ari(seg: &Segmentation, organ: &[u8], leaf: &[u32]) -> Result<f64> {
    if organ.len() != seg.organ.len() || leaf.len() != seg.organ.len() {
        return Err(Error::InvalidInput(format!(
            "segmentation has {} points, truth has {} organ and {} leaf labels",
            seg.organ.len(),
            organ.len(),
            leaf.len()
        )));
    }
    let t = truth_labels(organ, leaf);
    let p = prediction_labels(seg);
    let (t, p): (Vec<i64>, Vec<i64>) = t.into_iter().zip(p).filter(|(t, _)| *t >= 0).unzip();
    Ok(adjusted_rand_index(&t, &p))
}
