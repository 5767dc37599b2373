//! The seed thesis's leaf formulas (reference method).
//!
//! * Stipule `s` = the leaf point nearest the stem; apex `a` = the leaf
//!   point farthest from `s`.
//! * Length (Eq. 6.1): the apex–stipule segment is cut at 1/6 … 5/6 of its
//!   length; the midrib points `b … f` are the centroids of the leaf points
//!   whose projection on the segment lies within ±1/24 of its length of
//!   each cut; length = |s b| + |b c| + … + |f a|.
//! * Width (Eq. 6.2): the leaf points are projected on the apex–stipule
//!   line and split into 25 equal bands; in each band the outermost points
//!   are the two extremes along the leaf's width direction (its second
//!   principal axis, made perpendicular to the apex–stipule line); width =
//!   the largest 3D distance between a band's two outermost points.

use nalgebra::Point3;

use super::leaf::{BaseRef, LeafContext};
use crate::geometry::Pca;

/// Thesis results for one leaf (model units).
#[derive(Debug, Clone, Default)]
pub(crate) struct ThesisMeasure {
    pub length: Option<f64>,
    pub width: Option<f64>,
    pub stipule: Option<Point3<f64>>,
    pub notes: Vec<String>,
}

/// Number of width bands (Eq. 6.2).
const BANDS: usize = 25;

/// Measures one leaf with the thesis formulas.
pub(crate) fn measure_leaf(
    pts: &[Point3<f64>],
    _ctx: &LeafContext,
    base: &BaseRef,
) -> ThesisMeasure {
    let mut out = ThesisMeasure::default();
    if pts.len() < 2 {
        return out;
    }
    let Some(si) = (0..pts.len()).min_by(|&a, &b| base.dist[a].total_cmp(&base.dist[b])) else {
        return out;
    };
    let s = pts[si];
    let Some(a) = pts
        .iter()
        .copied()
        .max_by(|p, q| (p - s).norm_squared().total_cmp(&(q - s).norm_squared()))
    else {
        return out;
    };
    out.stipule = Some(s);
    let d = (a - s).norm();
    if d.is_nan() || d <= 0.0 {
        out.notes.push("thesis: stipule and apex coincide".into());
        return out;
    }
    let axis = (a - s) / d;
    let proj: Vec<f64> = pts.iter().map(|p| (p - s).dot(&axis)).collect();
    // Eq. 6.1.
    let mut poly = vec![s];
    for j in 1..=5 {
        let c = j as f64 * d / 6.0;
        let half = d / 24.0;
        let mut sum = nalgebra::Vector3::zeros();
        let mut cnt = 0usize;
        for (p, &t) in pts.iter().zip(&proj) {
            if (t - c).abs() <= half {
                sum += p.coords;
                cnt += 1;
            }
        }
        if cnt > 0 {
            poly.push(Point3::from(sum / cnt as f64));
        }
    }
    poly.push(a);
    out.length = Some(poly.windows(2).map(|w| (w[1] - w[0]).norm()).sum());
    // Eq. 6.2.
    let Some(pca) = Pca::fit(pts.iter()) else {
        return out;
    };
    let mut lat = pca.axes[1] - axis * pca.axes[1].dot(&axis);
    if lat.norm() < 1e-6 {
        lat = pca.axes[0] - axis * pca.axes[0].dot(&axis);
    }
    if lat.norm() < 1e-9 || pca.variances[1] <= 1e-12 * pca.variances[0] {
        out.width = Some(0.0);
        out.notes.push("thesis: collinear points, width 0".into());
        return out;
    }
    let lat = lat.normalize();
    let mut lo: Vec<Option<(f64, usize)>> = vec![None; BANDS];
    let mut hi: Vec<Option<(f64, usize)>> = vec![None; BANDS];
    for (i, (p, &t)) in pts.iter().zip(&proj).enumerate() {
        let b = ((t / d * BANDS as f64).floor().max(0.0) as usize).min(BANDS - 1);
        let x = (p - s).dot(&lat);
        if lo[b].is_none_or(|v| x < v.0) {
            lo[b] = Some((x, i));
        }
        if hi[b].is_none_or(|v| x > v.0) {
            hi[b] = Some((x, i));
        }
    }
    let w = (0..BANDS)
        .filter_map(|b| Some((pts[hi[b]?.1] - pts[lo[b]?.1]).norm()))
        .fold(0.0, f64::max);
    out.width = Some(w);
    out
}
