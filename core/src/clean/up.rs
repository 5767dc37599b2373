//! Up-axis estimation from the plant's own shape (when there is no ground).
//!
//! Plants are narrow at the bottom (the stem) and spread at the top (the
//! leaves), and hold most of their mass above mid-height. Every candidate
//! direction — the six signed principal axes, the six signed coordinate
//! axes (datasets come z-up, y-up or arbitrary) and 200 directions spread
//! evenly over the sphere, then a finer set around the best — is scored:
//!
//! `score = ln(r_all / r_base) + 2 (median height − ½) − ½ offset
//!          + 3 (alignment − ⅓)`
//!
//! with heights normalised to `[0, 1]` over the 1st–99th percentile range,
//! `r_base` the lateral RMS spread of the lowest 10 %, `r_all` that of the
//! whole plant, and `offset` the lateral distance of the base from the
//! plant's centre relative to `r_all` (the stem stands under the canopy),
//! and `alignment = dᵀ T d / tr T` the agreement with the leaves'
//! orientation: `T` is the planarity-weighted tensor `Σ n nᵀ` of local
//! surface normals, and leaves mostly face up (the dominant axis of `T` is
//! within a few degrees of vertical for tomato, chilli, lettuce and
//! cauliflower; not for maize, whose leaves stand in one vertical plane).
//! Alignment gives the up *line*; the other terms its *sign*.
//! The best direction is then refined along the stem: when the lowest 15 %
//! of the plant is a line (linearity ≥ 0.9) within 35° of it, the up axis
//! is that line; otherwise, when the dominant normal axis of the leaves is
//! within 25° of it, that axis. The confidence grows with the margin between the best
//! score and the best score at least 30° away; rosettes (lettuce) give low
//! confidence, upright plants with a visible stem high confidence.

use nalgebra::{Point3, Vector3};

use rayon::prelude::*;

use crate::geometry::Pca;
use crate::spatial::SpatialIndex;

/// Result of [`estimate_up_from_shape`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct UpEstimate {
    /// Unit up direction.
    pub up: Vector3<f64>,
    /// Confidence in `[0, 1]`.
    pub confidence: f64,
    /// Score of the chosen candidate.
    pub score: f64,
    /// Best score among candidates at least 30° away.
    pub runner_up_score: f64,
    /// Whether the direction was refined along a detected stem.
    pub stem_refined: bool,
    /// Human-readable explanation.
    pub notes: Vec<String>,
}

/// Weight of the leaf-orientation term of the score.
const ALIGN_WEIGHT: f64 = 3.0;

/// Planarity-weighted `Σ n nᵀ` of local surface normals (16 nearest
/// neighbours of every point of `pts`).
fn normal_tensor(pts: &[Point3<f64>]) -> nalgebra::Matrix3<f64> {
    let idx = SpatialIndex::new(pts);
    let local: Vec<Option<(Vector3<f64>, f64)>> = idx.map_knn(16, |i, nb| {
        if nb.len() < 5 {
            return None;
        }
        let mut sel: Vec<&Point3<f64>> = nb.iter().map(|n| &pts[n.index]).collect();
        sel.push(&pts[i]);
        let p = Pca::fit(sel)?;
        Some((p.axes[2], p.planarity()))
    });
    local
        .iter()
        .flatten()
        .fold(nalgebra::Matrix3::zeros(), |m, (n, w)| {
            m + n * n.transpose() * *w
        })
}

/// Largest number of points used (an evenly strided subsample).
const MAX_POINTS: usize = 10_000;

/// `n` directions spread evenly over the unit sphere (Fibonacci lattice).
fn sphere_directions(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Estimates the up axis of a plant-only cloud from its shape; `None` when
/// there are fewer than 10 finite points or they span no volume.
pub fn estimate_up_from_shape(points: &[Point3<f64>]) -> Option<UpEstimate> {
    let finite: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    if finite.len() < 10 {
        return None;
    }
    let step = finite.len().div_ceil(MAX_POINTS);
    let pts: Vec<Point3<f64>> = finite.iter().step_by(step).copied().collect();
    let pca = Pca::fit(&pts)?;
    if pca.variances[0].is_nan() || pca.variances[0] <= 0.0 {
        return None;
    }
    // Leaf orientation: the planarity-weighted tensor of local normals.
    // Leaves tend to face up, so its dominant axis is close to vertical for
    // most plants.
    let tensor = normal_tensor(&pts);
    let trace = tensor.trace();
    let align = |d: &Vector3<f64>| {
        if trace > 0.0 {
            (d.transpose() * tensor * d)[(0, 0)] / trace
        } else {
            1.0 / 3.0
        }
    };
    let dominant = Pca::from_covariance(Point3::origin(), tensor).axes[0];
    let mut cands: Vec<Vector3<f64>> = Vec::new();
    for a in pca
        .axes
        .iter()
        .copied()
        .chain([dominant, Vector3::x(), Vector3::y(), Vector3::z()])
    {
        for d in [a, -a] {
            if d.norm() > 0.5 {
                cands.push(d.normalize());
            }
        }
    }
    cands.extend(sphere_directions(200));
    let score_all = |cands: &[Vector3<f64>]| -> Vec<(f64, Vector3<f64>)> {
        cands
            .par_iter()
            .filter_map(|d| score(&pts, d).map(|s| (s + ALIGN_WEIGHT * (align(d) - 1.0 / 3.0), *d)))
            .collect()
    };
    let mut scored = score_all(&cands);
    let &(_, coarse) = scored.iter().max_by(|a, b| a.0.total_cmp(&b.0))?;
    // Finer directions around the best: rings at 3, 6 and 9 degrees.
    let fine = crate::geometry::cone_directions(&coarse, &[3.0, 6.0, 9.0], 12);
    scored.extend(score_all(&fine));
    let &(best, dir) = scored.iter().max_by(|a, b| a.0.total_cmp(&b.0))?;
    let runner = scored
        .iter()
        .filter(|(_, d)| d.dot(&dir) < 30f64.to_radians().cos())
        .map(|(s, _)| *s)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut notes = Vec::new();
    // Stem refinement.
    let (up, stem_refined) = match stem_direction(&pts, &dir) {
        Some(s) => {
            notes.push(format!(
                "refined along the stem ({:.1} deg from the best candidate)",
                s.dot(&dir).clamp(-1.0, 1.0).acos().to_degrees()
            ));
            (s, true)
        }
        None => {
            // Else the leaves' dominant normal axis, when it agrees.
            let d = if dominant.dot(&dir) < 0.0 {
                -dominant
            } else {
                dominant
            };
            if d.dot(&dir) >= 25f64.to_radians().cos() {
                notes.push(format!(
                    "refined along the leaves' dominant normal ({:.1} deg from the best candidate)",
                    d.dot(&dir).clamp(-1.0, 1.0).acos().to_degrees()
                ));
                (d, false)
            } else {
                (dir, false)
            }
        }
    };
    let margin = if runner.is_finite() {
        best - runner
    } else {
        best
    };
    let mut confidence = (1.0 - (-margin).exp()).clamp(0.0, 1.0);
    if stem_refined {
        confidence = (confidence + 0.2).min(1.0);
    } else {
        confidence *= 0.8;
    }
    notes.push(format!(
        "shape score {best:.2} vs {runner:.2} for the best direction >= 30 deg away"
    ));
    if confidence < 0.5 {
        notes.push(
            "low confidence: the plant's shape does not show a clear narrow base; pass the up \
             axis explicitly if known"
                .into(),
        );
    }
    Some(UpEstimate {
        up,
        confidence,
        score: best,
        runner_up_score: runner,
        stem_refined,
        notes,
    })
}

/// Normalised heights along `d` (1st–99th percentile → [0, 1]).
fn heights(pts: &[Point3<f64>], d: &Vector3<f64>) -> Option<Vec<f64>> {
    let h: Vec<f64> = pts.iter().map(|p| p.coords.dot(d)).collect();
    let mut s = h.clone();
    let n = s.len();
    let lo = *s.select_nth_unstable_by((n - 1) / 100, f64::total_cmp).1;
    let hi = *s
        .select_nth_unstable_by((n - 1) * 99 / 100, f64::total_cmp)
        .1;
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        return None;
    }
    Some(h.iter().map(|x| (x - lo) / (hi - lo)).collect())
}

/// Lateral (perpendicular to `d`) RMS spread and centroid of `pts[sel]`.
fn lateral(pts: &[Point3<f64>], sel: &[usize], d: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let n = sel.len().max(1) as f64;
    let lat = |p: &Point3<f64>| p.coords - d * p.coords.dot(d);
    let c = sel.iter().fold(Vector3::zeros(), |a, &i| a + lat(&pts[i])) / n;
    let v = sel
        .iter()
        .map(|&i| (lat(&pts[i]) - c).norm_squared())
        .sum::<f64>()
        / n;
    (v.sqrt(), c)
}

fn score(pts: &[Point3<f64>], d: &Vector3<f64>) -> Option<f64> {
    let t = heights(pts, d)?;
    let base: Vec<usize> = (0..pts.len()).filter(|&i| t[i] <= 0.1).collect();
    if base.len() < 3 {
        return None;
    }
    let all: Vec<usize> = (0..pts.len()).collect();
    let (r_all, c_all) = lateral(pts, &all, d);
    let (r_base, c_base) = lateral(pts, &base, d);
    if r_all.is_nan() || r_all <= 0.0 {
        return None;
    }
    let mut ts = t.clone();
    let mid = ts.len() / 2;
    let median = *ts.select_nth_unstable_by(mid, f64::total_cmp).1;
    let offset = (c_base - c_all).norm() / r_all;
    let narrow = (r_all / r_base.max(1e-3 * r_all)).ln();
    Some(narrow + 2.0 * (median - 0.5) - 0.5 * offset)
}

/// The stem's direction when the bottom 15 % along `d` is a line within 35°
/// of `d`, oriented like `d`.
fn stem_direction(pts: &[Point3<f64>], d: &Vector3<f64>) -> Option<Vector3<f64>> {
    let t = heights(pts, d)?;
    let base: Vec<Point3<f64>> = (0..pts.len())
        .filter(|&i| (0.0..=0.15).contains(&t[i]))
        .map(|i| pts[i])
        .collect();
    if base.len() < 10 {
        return None;
    }
    let pca = Pca::fit(&base)?;
    let axis = pca.axes[0];
    if pca.linearity() < 0.9 || axis.dot(d).abs() < 35f64.to_radians().cos() {
        return None;
    }
    Some(if axis.dot(d) < 0.0 { -axis } else { axis })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    /// A stem (radius 0.005, height 0.3) with four leaf discs spreading on
    /// top, in a z-up frame.
    fn toy_plant() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..600 {
            let z = i as f64 * 0.0005;
            let a = i as f64 * 2.4;
            pts.push(Point3::new(0.005 * a.cos(), 0.005 * a.sin(), z));
        }
        for leaf in 0..4 {
            let az = leaf as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
            let (c, s) = (az.cos(), az.sin());
            for i in 0..40 {
                for j in 0..15 {
                    let along = 0.005 + i as f64 * 0.004;
                    let across = (j as f64 - 7.0) * 0.003;
                    let z = 0.25 + leaf as f64 * 0.02 + 0.2 * along;
                    pts.push(Point3::new(
                        c * along - s * across,
                        s * along + c * across,
                        z,
                    ));
                }
            }
        }
        pts
    }

    #[test]
    fn finds_up_in_any_frame() {
        let plant = toy_plant();
        let axes = [
            Rotation3::identity(),
            Rotation3::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2),
            Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(1.0, 2.0, -0.5)), 2.1),
        ];
        for rot in axes {
            let pts: Vec<_> = plant.iter().map(|p| rot * p * 7.0).collect();
            let est = estimate_up_from_shape(&pts).unwrap();
            let truth = rot * Vector3::z();
            let angle = est.up.dot(&truth).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle < 3.0, "angle {angle}: {est:?}");
            assert!(est.stem_refined);
            assert!(est.confidence > 0.5, "{est:?}");
        }
        assert!(estimate_up_from_shape(&plant[..5]).is_none());
        assert!(estimate_up_from_shape(&[Point3::origin(); 50]).is_none());
    }
}
