//! The default leaf method: a midrib that follows the surface, and widths
//! on cross-sections perpendicular to it.

use nalgebra::{Point3, Vector2, Vector3};

use super::flat::{aspect, axis_samples, flatten, symmetry_axis};
use super::graph::{geodesic, Graph};
use super::stats::{expected_gap, fit_end, median};
use super::{Midrib, TraitsOptions};
use crate::geometry::Pca;
use crate::spatial::SpatialIndex;

/// What a leaf is measured against.
#[derive(Clone, Copy)]
pub(crate) struct LeafContext<'a> {
    /// Index and positions of the stem points.
    pub stem: Option<(&'a SpatialIndex, &'a [Point3<f64>])>,
    /// Segmenter's stipule hint.
    pub hint: Option<Point3<f64>>,
    /// Plant axis (point, unit up) when there is no stem.
    pub axis: (Point3<f64>, Vector3<f64>),
    /// Unit up.
    pub up: Vector3<f64>,
}

/// Distance of every leaf point to what the leaf base is attached to.
pub(crate) struct BaseRef {
    /// Per leaf point: distance to the stem (or hint, or plant axis).
    pub dist: Vec<f64>,
    /// The stem point touching the leaf (or the hint).
    pub contact: Option<Point3<f64>>,
    /// `"stem"`, `"hint"` or `"axis"`.
    pub kind: &'static str,
}

/// The stem contact of a leaf: per point the distance to the nearest stem
/// point; the thesis's stipule is the argmin. Without stem points the
/// segmenter's hint, else the plant's vertical axis, stand in for the stem.
pub(crate) fn base_reference(pts: &[Point3<f64>], ctx: &LeafContext) -> BaseRef {
    if let Some((ix, sp)) = ctx.stem {
        let near: Vec<(f64, usize)> = pts
            .iter()
            .map(|p| {
                ix.nearest(p)
                    .map_or((f64::INFINITY, 0), |n| (n.distance, n.index))
            })
            .collect();
        let best = near
            .iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .filter(|b| b.0.is_finite());
        return BaseRef {
            contact: best.map(|b| sp[b.1]),
            dist: near.iter().map(|x| x.0).collect(),
            kind: "stem",
        };
    }
    if let Some(h) = ctx.hint {
        return BaseRef {
            dist: pts.iter().map(|p| (p - h).norm()).collect(),
            contact: Some(h),
            kind: "hint",
        };
    }
    let (a, up) = ctx.axis;
    BaseRef {
        dist: pts
            .iter()
            .map(|p| {
                let d = p - a;
                (d - up * d.dot(&up)).norm()
            })
            .collect(),
        contact: None,
        kind: "axis",
    }
}

/// Result of the default method for one leaf (model units).
#[derive(Debug, Clone, Default)]
pub(crate) struct LeafMeasure {
    pub length: Option<f64>,
    pub width: Option<f64>,
    pub chord: Option<f64>,
    pub stipule: Option<Point3<f64>>,
    pub apex: Option<Point3<f64>>,
    pub widest_at: Option<f64>,
    pub inclination_deg: Option<f64>,
    pub turn_deg: Option<f64>,
    pub coverage: Option<f64>,
    pub holes: usize,
    pub partial: bool,
    pub notes: Vec<String>,
    pub spacing: Option<f64>,
    pub sigma: Option<f64>,
    /// Base for the stem attachment when it differs from `stipule`.
    pub attach_base: Option<Point3<f64>>,
    /// Unit direction of the slice midrib at the attachment base, into the
    /// blade: the blade's narrow first part carries few points, so the stem
    /// attachment follows it back to the stem surface.
    pub attach_dir: Option<Vector3<f64>>,
}

/// A polyline parametrised by arc length, extended by straight lines
/// beyond both ends.
#[derive(Debug, Clone)]
pub(crate) struct Polyline {
    pub v: Vec<Point3<f64>>,
    pub cum: Vec<f64>,
}

impl Polyline {
    /// Builds from vertices, dropping repeated ones. Needs ≥ 2 distinct.
    pub fn new(pts: Vec<Point3<f64>>) -> Option<Polyline> {
        let mut v: Vec<Point3<f64>> = Vec::with_capacity(pts.len());
        for p in pts {
            if v.last().is_none_or(|q| (p - q).norm() > 0.0) {
                v.push(p);
            }
        }
        if v.len() < 2 {
            return None;
        }
        let mut cum = vec![0.0];
        for w in v.windows(2) {
            cum.push(cum.last().copied().unwrap_or(0.0) + (w[1] - w[0]).norm());
        }
        Some(Polyline { v, cum })
    }

    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap_or(&0.0)
    }

    pub fn segments(&self) -> usize {
        self.v.len() - 1
    }

    /// Arc-length parameter and distance of the closest point to `p` over
    /// segments `lo..=hi` (the first segment extended backwards, the last
    /// forwards).
    pub fn project_range(&self, p: &Point3<f64>, lo: usize, hi: usize) -> (f64, f64) {
        let last = self.segments() - 1;
        let hi = hi.min(last);
        let mut best = (0.0, f64::INFINITY);
        for j in lo.min(hi)..=hi {
            let a = self.v[j];
            let d = self.v[j + 1] - a;
            let l2 = d.norm_squared();
            let mut t = (p - a).dot(&d) / l2;
            if j > 0 {
                t = t.max(0.0);
            }
            if j < last {
                t = t.min(1.0);
            }
            let q = a + d * t;
            let dist = (p - q).norm();
            if dist < best.1 {
                best = (self.cum[j] + t * l2.sqrt(), dist);
            }
        }
        best
    }

    fn segment_at(&self, s: f64) -> usize {
        let j = self.cum.partition_point(|&c| c <= s);
        j.saturating_sub(1).min(self.segments() - 1)
    }

    /// Point at arc length `s` (extrapolated beyond the ends).
    pub fn point_at(&self, s: f64) -> Point3<f64> {
        let j = self.segment_at(s);
        let d = self.v[j + 1] - self.v[j];
        let l = d.norm();
        self.v[j] + d * ((s - self.cum[j]) / l)
    }

    /// Unit chord direction from `s − span` to `s + span` (a tangent that
    /// ignores small wiggles).
    pub fn smooth_tangent(&self, s: f64, span: f64) -> Vector3<f64> {
        let d = self.point_at(s + span) - self.point_at(s - span);
        if d.norm() > 0.0 {
            d.normalize()
        } else {
            self.tangent_at(s)
        }
    }

    /// Unit tangent at arc length `s`.
    pub fn tangent_at(&self, s: f64) -> Vector3<f64> {
        let j = self.segment_at(s);
        (self.v[j + 1] - self.v[j]).normalize()
    }
}

fn centroid<'a>(it: impl Iterator<Item = &'a Point3<f64>>) -> Option<Point3<f64>> {
    let mut n = 0usize;
    let mut s = Vector3::zeros();
    for p in it {
        s += p.coords;
        n += 1;
    }
    (n > 0).then(|| Point3::from(s / n as f64))
}

/// `[1, 2, 1] / 4` smoothing of the interior vertices.
fn smooth_polyline(v: &mut [Point3<f64>]) {
    if v.len() < 3 {
        return;
    }
    let s0 = v.to_vec();
    for j in 1..s0.len() - 1 {
        v[j] = Point3::from((s0[j - 1].coords + 2.0 * s0[j].coords + s0[j + 1].coords) / 4.0);
    }
}

/// The points of the cross-section at `sc`: arc-length coordinate within
/// `thick` of `sc` and distance to the plane through `m0` normal to `t`
/// within `thick / 2`.
fn slab(
    pts: &[Point3<f64>],
    order: &[usize],
    sorted: &[f64],
    sc: f64,
    thick: f64,
    m0: &Point3<f64>,
    t: &Vector3<f64>,
) -> Vec<usize> {
    let a = sorted.partition_point(|&x| x < sc - thick);
    let b = sorted.partition_point(|&x| x <= sc + thick);
    order[a..b]
        .iter()
        .copied()
        .filter(|&i| (pts[i] - m0).dot(t).abs() <= 0.5 * thick)
        .collect()
}

/// Arc-length coordinate of every point along the extended polyline.
fn project_all(mid: &Polyline, pts: &[Point3<f64>]) -> Vec<f64> {
    let last = mid.segments() - 1;
    pts.iter()
        .map(|p| mid.project_range(p, 0, last).0)
        .collect()
}

fn min_max(v: &[f64]) -> (f64, f64) {
    v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| {
        (a.0.min(x), a.1.max(x))
    })
}

/// At most `max` of `idx`, evenly strided (deterministic).
fn subsample(idx: &[usize], max: usize) -> Vec<usize> {
    if idx.len() <= max {
        return idx.to_vec();
    }
    (0..max).map(|k| idx[k * idx.len() / max]).collect()
}

/// Narrowest flattened blade (width / length) whose midrib is its symmetry axis.
const FLAT_MIN_ASPECT: f64 = 0.25;

/// Smallest fraction of sections whose interior gap reveals a hole.
const HOLE_GAP_SPACINGS: f64 = 8.0;
const HOLE_GAP_FRACTION: f64 = 0.15;

/// Measures one leaf with the default method.
pub(crate) fn measure_leaf(
    pts: &[Point3<f64>],
    ctx: &LeafContext,
    base: &BaseRef,
    opts: &TraitsOptions,
) -> LeafMeasure {
    let mut out = LeafMeasure::default();
    let n = pts.len();
    if n < 3 {
        out.partial = true;
        out.notes
            .push(format!("only {n} point(s): length and width not measured"));
        return out;
    }
    let index = SpatialIndex::new(pts);
    let h = index.spacing_stats().median;
    if !(h > 0.0 && h.is_finite()) {
        out.partial = true;
        out.notes
            .push("all points identical: length and width not measured".into());
        return out;
    }
    out.spacing = Some(h);
    if let Some(pca) = Pca::fit(pts.iter()) {
        let nrm = pca.axes[2];
        if pca.variances[1] > 1e-12 * pca.variances[0] && nrm.norm() > 0.5 {
            out.inclination_deg = Some(nrm.dot(&ctx.up).abs().clamp(0.0, 1.0).acos().to_degrees());
        }
    }
    if let Some(pca) = Pca::fit(pts.iter()) {
        if pca.variances[1] <= 1e-12 * pca.variances[0] {
            // Collinear: the extent along the line, from the end nearer the base.
            let e = pca.axes[0];
            let proj: Vec<f64> = pts.iter().map(|p| (p - pca.mean).dot(&e)).collect();
            let lo = (0..n)
                .min_by(|&a, &b| proj[a].total_cmp(&proj[b]))
                .unwrap_or(0);
            let hi = (0..n)
                .max_by(|&a, &b| proj[a].total_cmp(&proj[b]))
                .unwrap_or(0);
            let (a, b) = if base.dist[lo] <= base.dist[hi] {
                (lo, hi)
            } else {
                (hi, lo)
            };
            out.partial = true;
            out.notes
                .push("collinear points: length = extent along the line, no width".into());
            out.stipule = Some(pts[a]);
            out.apex = Some(pts[b]);
            out.length = Some((pts[b] - pts[a]).norm());
            return out;
        }
    }
    if n < opts.min_leaf_points {
        out.partial = true;
        out.notes.push(format!(
            "only {n} points (< {}): straight stipule–apex length, no width",
            opts.min_leaf_points
        ));
        straight_fallback(pts, base, &mut out);
        return out;
    }

    // Geodesic distance from the leaf base.
    let graph = Graph::knn(&index, opts.neighbors);
    let dmin = base.dist.iter().copied().fold(f64::INFINITY, f64::min);
    let sources: Vec<usize> = (0..n).filter(|&i| base.dist[i] <= dmin + 2.0 * h).collect();
    let geo = geodesic(pts, &graph, &sources, 64);
    if geo.bridges > 0 {
        out.notes.push(format!(
            "leaf graph in {} pieces, joined by straight bridges",
            geo.bridges + 1
        ));
    }
    let gmax = finite_max(&geo.dist);
    if gmax.is_nan() || gmax <= 0.0 {
        out.partial = true;
        out.notes.push("degenerate leaf (no extent)".into());
        straight_fallback(pts, base, &mut out);
        return out;
    }

    // Midrib: slice centroids along the geodesic distance from the base,
    // smoothed into a stiff curve (see `stiff_midrib`).
    let nb = ((gmax / (3.0 * h)).round() as usize).clamp(4, opts.midrib_slices);
    let raw = Polyline::new(slice_samples(pts, &geo.dist, nb, h));
    let Some(raw) = raw else {
        out.partial = true;
        out.notes
            .push("too few midrib samples: straight stipule–apex length".into());
        straight_fallback(pts, base, &mut out);
        return out;
    };
    let mut mid = match opts.midrib {
        Midrib::Geodesic => raw,
        Midrib::Stiff => stiff_midrib(pts, &raw, h).unwrap_or(raw),
    };
    // Where the distance from the base grows along the whole midrib (no
    // curl back toward the base) and the midrib turns little,
    // straight-line distance slices the blade as well as geodesic distance
    // and, unlike it, is not bent round holes: redraw the midrib with it.
    if opts.midrib == Midrib::Stiff && shell_safe(&mid) {
        if let Some(c) = centroid(sources.iter().map(|&i| &pts[i])) {
            let ed: Vec<f64> = pts.iter().map(|p| (p - c).norm()).collect();
            let emax = finite_max(&ed);
            let nbe = ((emax / (3.0 * h)).round() as usize).clamp(4, opts.midrib_slices);
            if let Some(e) = Polyline::new(slice_samples(pts, &ed, nbe, h))
                .and_then(|raw_e| stiff_midrib(pts, &raw_e, h))
            {
                mid = e;
            }
        }
    }
    // Broad blades: the midrib is the symmetry axis of the flattened blade
    // (`flat`); the stem attachment keeps the base found on the midrib
    // above (see docs/traits.md).
    let flat_mid = if opts.midrib == Midrib::Stiff && opts.flat_midrib {
        flat_midrib(pts, &sources, nb, h, opts)
    } else {
        None
    };
    let first = place_ends(pts, ctx, base, &mid, nb, gmax, h, opts);
    out.attach_dir = base_direction(&mid, first.start, first.tip, h);
    let (mid, ends) = match flat_mid {
        Some(f) => {
            out.attach_base = Some(mid.point_at(first.start));
            let e = place_ends(pts, ctx, base, &f, nb, gmax, h, opts);
            (f, e)
        }
        None => (mid, first),
    };
    let Ends {
        s,
        sigma,
        tip,
        start,
        note,
    } = ends;
    out.notes.extend(note);
    let length = tip - start;
    if length.is_nan() || length <= 0.0 {
        out.partial = true;
        out.notes.push("degenerate midrib".into());
        straight_fallback(pts, base, &mut out);
        return out;
    }
    out.length = Some(length);
    out.stipule = Some(mid.point_at(start));
    out.apex = Some(mid.point_at(tip));
    let a = mid.point_at(start + 0.15 * length) - mid.point_at(start);
    let b = mid.point_at(tip) - mid.point_at(tip - 0.15 * length);
    if a.norm() > 0.0 && b.norm() > 0.0 {
        out.turn_deg = Some(
            (a.normalize().dot(&b.normalize()))
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees(),
        );
    }

    // Cross-sections.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_unstable_by(|&i, &j| s[i].total_cmp(&s[j]));
    let sorted_s: Vec<f64> = order.iter().map(|&i| s[i]).collect();
    let nw = opts.width_sections;
    let thick = (opts.section_thickness * length).max(3.0 * h);
    let step = length / nw as f64;
    let mut secs: Vec<Option<Section>> = Vec::with_capacity(nw);
    for j in 0..nw {
        let sc = start + (j as f64 + 0.5) * step;
        let (m0, t) = (
            mid.point_at(sc),
            mid.smooth_tangent(sc, 0.05 * length + 2.0 * h),
        );
        let idx = slab(pts, &order, &sorted_s, sc, thick, &m0, &t);
        if idx.len() < 8 {
            secs.push(None);
            continue;
        }
        let idx = subsample(&idx, 3000);
        secs.push(section(pts, &idx, &m0, &t, &ctx.up));
    }
    out.sigma = Some(sigma);
    let mut flat = vec![0.0; nw];
    let mut chord = vec![0.0; nw];
    let mut hole_sec = vec![false; nw];
    let mut dens = Vec::new();
    for (j, sec) in secs.iter().enumerate() {
        let Some(x) = sec else { continue };
        let gap = if opts.end_correction {
            expected_gap(x.lambda, sigma)
        } else {
            0.0
        };
        flat[j] = (x.flat_raw + 2.0 * gap).max(0.0);
        let ea = x.ends[0] + x.dirs[0] * gap;
        let eb = x.ends[1] + x.dirs[1] * gap;
        chord[j] = (eb - ea).norm();
        hole_sec[j] =
            x.max_gap > (HOLE_GAP_SPACINGS / x.lambda).max(HOLE_GAP_FRACTION * x.flat_raw);
        if j >= nw / 4 && j < nw - nw / 4 && flat[j] > 0.0 {
            dens.push(x.m as f64 / (thick * flat[j]));
        }
    }
    let smooth = |v: &[f64]| -> Vec<f64> {
        (0..v.len())
            .map(|j| {
                let mut w = [v[j.saturating_sub(1)], v[j], v[(j + 1).min(v.len() - 1)]];
                w.sort_unstable_by(|a, b| a.total_cmp(b));
                w[1]
            })
            .collect()
    };
    let fs = smooth(&flat);
    let cs = smooth(&chord);
    let (jmax, wmax) = fs
        .iter()
        .enumerate()
        .fold((0, 0.0), |a, (j, &w)| if w > a.1 { (j, w) } else { a });
    if wmax > 0.0 {
        out.width = Some(wmax);
        out.widest_at = Some((jmax as f64 + 0.5) * step);
        out.chord = Some(cs.iter().copied().fold(0.0, f64::max));
    } else {
        out.notes
            .push("no cross-section wide enough: width not measured".into());
    }
    // Coverage: points found vs points expected over the outline.
    if let Some(rho) = median(&dens) {
        let area: f64 = flat.iter().sum::<f64>() * step;
        if area > 0.0 && rho > 0.0 {
            out.coverage = Some((n as f64 / (rho * area)).min(1.5));
        }
    }
    let mut holes = 0;
    for j in 0..nw {
        if hole_sec[j] && (j == 0 || !hole_sec[j - 1]) {
            holes += 1;
        }
    }
    out.holes = holes;
    out.partial = holes > 0 || out.coverage.is_none_or(|c| c < opts.partial_coverage);
    out
}

/// The midrib of a broad blade from its flattening: the stiff fit of the
/// samples along its symmetry axis; `None` for narrow blades (width /
/// length below [`FLAT_MIN_ASPECT`]) or when the flattening fails.
fn flat_midrib(
    pts: &[Point3<f64>],
    sources: &[usize],
    nb: usize,
    h: f64,
    opts: &TraitsOptions,
) -> Option<Polyline> {
    let fl = flatten(pts, sources, opts.neighbors)?;
    let u = symmetry_axis(&fl).filter(|u| aspect(&fl, u) >= FLAT_MIN_ASPECT)?;
    let mut smp = axis_samples(pts, &fl, &u, nb, 0.9);
    smooth_polyline(&mut smp);
    Polyline::new(smp).and_then(|r| stiff_midrib(pts, &r, h))
}

/// Where a leaf starts and ends on a midrib.
struct Ends {
    /// Arc-length coordinate of every point.
    s: Vec<f64>,
    /// Noise: RMS distance of section points to their section curves.
    sigma: f64,
    /// Arc length of the tip.
    tip: f64,
    /// Arc length of the base.
    start: f64,
    /// Why the base came from the point distribution, if it did.
    note: Option<String>,
}

/// Noise of the points about the surface: RMS distance of the points of
/// cross-sections perpendicular to `mid` to their section curves.
fn noise_sigma(
    pts: &[Point3<f64>],
    up: &Vector3<f64>,
    mid: &Polyline,
    s: &[f64],
    nb: usize,
    h: f64,
) -> f64 {
    let n = pts.len();
    let (lo, hi) = min_max(s);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_unstable_by(|&i, &j| s[i].total_cmp(&s[j]));
    let sorted: Vec<f64> = order.iter().map(|&i| s[i]).collect();
    // Sections only over the polyline itself (not its extensions).
    let (lo, hi) = (lo.max(0.0), hi.min(mid.length()));
    let nr = nb.max(8);
    let step = (hi - lo) / nr as f64;
    let thick = (1.5 * step).max(3.0 * h);
    let (mut r2, mut rn) = (0.0, 0usize);
    for j in 0..nr {
        let sc = lo + (j as f64 + 0.5) * step;
        let (m0, t) = (
            mid.point_at(sc),
            mid.smooth_tangent(sc, 0.05 * (hi - lo) + 2.0 * h),
        );
        let idx = slab(pts, &order, &sorted, sc, thick, &m0, &t);
        if idx.len() < 8 {
            continue;
        }
        let idx = subsample(&idx, 600);
        if let Some(sec) = section(pts, &idx, &m0, &t, up) {
            r2 += sec.resid2;
            rn += sec.resid_n;
        }
    }
    if rn > 0 {
        (r2 / rn as f64).sqrt()
    } else {
        0.0
    }
}

/// The ends of the leaf on `mid`: the tip from the order statistics of the
/// points' arc-length coordinates, the base at the stem contact's
/// projection when it lies near the start, else from the order statistics.
#[allow(clippy::too_many_arguments)]
fn place_ends(
    pts: &[Point3<f64>],
    ctx: &LeafContext,
    base: &BaseRef,
    mid: &Polyline,
    nb: usize,
    gmax: f64,
    h: f64,
    opts: &TraitsOptions,
) -> Ends {
    let s = project_all(mid, pts);
    let sigma = noise_sigma(pts, &ctx.up, mid, &s, nb, h);
    let nseg = mid.segments();
    let (smin, smax) = min_max(&s);
    let tip = if opts.end_correction {
        fit_end(&s, sigma).map_or(smax, |x| x.0)
    } else {
        smax
    };
    let neg: Vec<f64> = s.iter().map(|x| -x).collect();
    let fitted_base = if opts.end_correction {
        fit_end(&neg, sigma).map_or(smin, |x| -x.0)
    } else {
        smin
    };
    let mut start = fitted_base;
    let mut note = None;
    if let Some(c) = base.contact {
        let (sc, dc) = mid.project_range(&c, 0, 3.min(nseg - 1));
        let window = (0.2 * gmax).max(5.0 * h);
        if base.kind != "axis" && sc >= smin - window && sc <= smin + 3.0 * h && dc <= window {
            start = sc;
        } else {
            note = Some(format!(
                "base from the point distribution ({} contact {:.3} units off the midrib)",
                base.kind, dc
            ));
        }
    }
    Ends {
        s,
        sigma,
        tip,
        start,
        note,
    }
}

/// Unit direction of `mid` from `start` into the blade: the chord over
/// [`BASE_DIR_FRACTION`] of the length (at least 3 spacings), so noise near
/// the base does not tilt it; `None` for a degenerate midrib.
fn base_direction(mid: &Polyline, start: f64, tip: f64, h: f64) -> Option<Vector3<f64>> {
    let len = tip - start;
    if !(len.is_finite() && len > 0.0) {
        return None;
    }
    let span = (BASE_DIR_FRACTION * len).max(3.0 * h).min(len);
    let d = mid.point_at(start + span) - mid.point_at(start);
    let n = d.norm();
    (n.is_finite() && n > 0.0).then(|| d / n)
}

/// Part of the leaf length over which the base direction is taken (0.03,
/// 0.05 and 0.2 give the same stem heights within 0.1 %: the stiff midrib
/// is straight there).
const BASE_DIR_FRACTION: f64 = 0.1;

/// Largest finite value (NaN for none).
fn finite_max(v: &[f64]) -> f64 {
    v.iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(f64::NAN, f64::max)
}

/// Midrib samples: the leaf points are sliced by `dist` (distance from the
/// base) into `nb` slices; per slice up to 85 % of the largest distance
/// (beyond, slices of broad or wavy blades break into corners), the
/// centroid of the points in the middle of the slice across the blade;
/// lightly smoothed.
fn slice_samples(pts: &[Point3<f64>], dist: &[f64], nb: usize, h: f64) -> Vec<Point3<f64>> {
    let dmax = finite_max(dist);
    let mut samples: Vec<Point3<f64>> = Vec::new();
    if dmax.is_nan() || dmax <= 0.0 {
        return samples;
    }
    let dg = dmax / nb as f64;
    let mut bins: Vec<Vec<usize>> = vec![Vec::new(); nb];
    for (i, &d) in dist.iter().enumerate() {
        if d.is_finite() {
            bins[((d / dg) as usize).min(nb - 1)].push(i);
        }
    }
    for (b, idx) in bins.iter().enumerate() {
        if (b as f64 + 0.5) * dg > 0.85 * dmax {
            break;
        }
        if idx.len() < 3 {
            continue;
        }
        let Some(pca) = Pca::fit(idx.iter().map(|&i| &pts[i])) else {
            continue;
        };
        let e = pca.axes[0];
        let xs: Vec<f64> = idx.iter().map(|&i| (pts[i] - pca.mean).dot(&e)).collect();
        let mut x = xs.clone();
        x.sort_unstable_by(|a, b| a.total_cmp(b));
        let nx = x.len();
        let m = 0.5 * (x[(nx - 1) / 2] + x[nx / 2]);
        let half = (0.12 * (x[nx - 1] - x[0])).max(2.0 * h);
        let c = centroid(
            idx.iter()
                .zip(&xs)
                .filter(|(_, &xi)| (xi - m).abs() <= half)
                .map(|(&i, _)| &pts[i]),
        )
        .unwrap_or(pca.mean);
        samples.push(c);
    }
    smooth_polyline(&mut samples);
    samples
}

/// Largest midrib turn for which straight-line distance slices a leaf.
const SHELL_MAX_TURN_DEG: f64 = 45.0;

/// True when the straight-line distance from the midrib's start grows
/// along all of it and the midrib turns by less than
/// [`SHELL_MAX_TURN_DEG`].
fn shell_safe(mid: &Polyline) -> bool {
    let len = mid.length();
    let n = 32;
    let p0 = mid.point_at(0.0);
    let mut last = 0.0;
    for j in 1..=n {
        let d = (mid.point_at(len * j as f64 / n as f64) - p0).norm();
        if d <= last {
            return false;
        }
        last = d;
    }
    let a = mid.point_at(0.15 * len) - p0;
    let b = mid.point_at(len) - mid.point_at(0.85 * len);
    a.norm() > 0.0
        && b.norm() > 0.0
        && a.normalize().dot(&b.normalize()) > SHELL_MAX_TURN_DEG.to_radians().cos()
}

/// The stiff midrib: a least-squares cubic B-spline through the slice
/// samples, with knots about two leaf widths apart, so the midrib cannot
/// bend within a width. Slice centroids of a blade with holes, cups or
/// waves wander across it by a fraction of its width; a curve through them
/// measured 3× the length error of the thesis's straight bands. The blade
/// width is taken as a high quantile of the points' distance to the
/// samples' polyline. (A principal curve iterated on the points instead —
/// Hastie & Stuetzle — was measured unstable on broad blades: the
/// projection of the blade's edges amplifies any wiggle into an S.)
fn stiff_midrib(pts: &[Point3<f64>], raw: &Polyline, h: f64) -> Option<Polyline> {
    let len = raw.length();
    if len.is_nan() || len <= 4.0 * h {
        return None;
    }
    let s = project_all(raw, pts);
    let mut dist: Vec<f64> = pts
        .iter()
        .zip(&s)
        .filter(|(_, &si)| (0.0..=len).contains(&si))
        .map(|(p, &si)| (p - raw.point_at(si)).norm())
        .collect();
    if dist.len() < 16 {
        return None;
    }
    dist.sort_unstable_by(|a, b| a.total_cmp(b));
    let half_w = dist[dist.len() * 9 / 10].max(2.0 * h);
    let k = ((len / (4.0 * half_w)).ceil() as usize).clamp(1, 12);
    let nres = 64;
    let sres: Vec<f64> = (0..=nres).map(|j| len * j as f64 / nres as f64).collect();
    let res: Vec<Point3<f64>> = sres.iter().map(|&t| raw.point_at(t)).collect();
    Polyline::new(fit_spline(&res, &sres, len, k)?).filter(|p| p.segments() >= 2)
}

/// Least-squares uniform cubic B-spline through `(s_i, p_i)` for
/// `s_i ∈ [0, len]` with `k` intervals, lightly regularised by the second
/// differences of the control points; returns the curve sampled at
/// `8k + 1` points.
pub(crate) fn fit_spline(
    pts: &[Point3<f64>],
    s: &[f64],
    len: f64,
    k: usize,
) -> Option<Vec<Point3<f64>>> {
    use nalgebra::{DMatrix, DVector};
    let m = k + 3;
    let basis = |u: f64| -> (usize, [f64; 4]) {
        let u = u.clamp(0.0, k as f64 - 1e-9);
        let i = u.floor() as usize;
        let t = u - i as f64;
        let t2 = t * t;
        let t3 = t2 * t;
        (
            i,
            [
                (1.0 - t).powi(3) / 6.0,
                (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
                (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
                t3 / 6.0,
            ],
        )
    };
    let mut a = DMatrix::<f64>::zeros(m, m);
    let mut rhs = [
        DVector::<f64>::zeros(m),
        DVector::zeros(m),
        DVector::zeros(m),
    ];
    let mut used = 0usize;
    for (p, &si) in pts.iter().zip(s) {
        if !(0.0..=len).contains(&si) {
            continue;
        }
        used += 1;
        let (i, b) = basis(si / len * k as f64);
        for r in 0..4 {
            for c in 0..4 {
                a[(i + r, i + c)] += b[r] * b[c];
            }
            for (d, rh) in rhs.iter_mut().enumerate() {
                rh[i + r] += b[r] * p.coords[d];
            }
        }
    }
    if used < m + 1 {
        return None;
    }
    // Second-difference penalty, small against the data term.
    let lambda = 1e-3 * used as f64 / m as f64;
    for j in 0..m - 2 {
        let w = [1.0, -2.0, 1.0];
        for r in 0..3 {
            for c in 0..3 {
                a[(j + r, j + c)] += lambda * w[r] * w[c];
            }
        }
    }
    let chol = a.cholesky()?;
    let ctrl: Vec<DVector<f64>> = rhs.iter().map(|r| chol.solve(r)).collect();
    let n = 8 * k;
    Some(
        (0..=n)
            .map(|j| {
                let (i, b) = basis(j as f64 / n as f64 * k as f64);
                let mut q = [0.0; 3];
                for (d, c) in ctrl.iter().enumerate() {
                    q[d] = (0..4).map(|r| b[r] * c[i + r]).sum();
                }
                Point3::new(q[0], q[1], q[2])
            })
            .collect(),
    )
}

/// Straight-line estimates for tiny or degenerate leaves: stipule = the
/// point nearest the base reference, apex = the point farthest from it.
fn straight_fallback(pts: &[Point3<f64>], base: &BaseRef, out: &mut LeafMeasure) {
    let Some(si) = (0..pts.len()).min_by(|&a, &b| base.dist[a].total_cmp(&base.dist[b])) else {
        return;
    };
    let s = pts[si];
    let Some(a) = pts
        .iter()
        .max_by(|a, b| (*a - s).norm().total_cmp(&(*b - s).norm()))
    else {
        return;
    };
    out.stipule = Some(s);
    out.apex = Some(*a);
    out.length = Some((a - s).norm());
}

/// One cross-section of a leaf.
#[derive(Debug, Clone)]
struct Section {
    /// Arc length across, from the first to the last sampled point.
    flat_raw: f64,
    /// The two extreme ends (3D).
    ends: [Point3<f64>; 2],
    /// Outward unit directions at the ends (3D).
    dirs: [Vector3<f64>; 2],
    /// Points per unit length across.
    lambda: f64,
    /// Largest step between consecutive points across (an interior hole
    /// shows as a long step).
    max_gap: f64,
    /// The arc-length midpoint of the section curve (3D; checked by the
    /// tests, no longer used by the method).
    #[cfg_attr(not(test), allow(dead_code))]
    mid: Point3<f64>,
    /// Points.
    m: usize,
    /// Sum of squared distances of the points to the section curve.
    resid2: f64,
    /// Number of residuals.
    resid_n: usize,
}

/// The cross-section of the points `idx` in the plane through `m0` normal
/// to `t`: the points are projected on the plane, ordered by geodesic
/// distance (2D kNN graph) from the outermost one, binned along that order;
/// the bin centroids form the section curve.
fn section(
    pts: &[Point3<f64>],
    idx: &[usize],
    m0: &Point3<f64>,
    t: &Vector3<f64>,
    up: &Vector3<f64>,
) -> Option<Section> {
    let (u1, u2) = crate::geometry::perpendicular_basis(t);
    let q: Vec<Vector2<f64>> = idx
        .iter()
        .map(|&i| {
            let d = pts[i] - m0;
            Vector2::new(d.dot(&u1), d.dot(&u2))
        })
        .collect();
    let m = q.len();
    let mean = q.iter().fold(Vector2::zeros(), |a, p| a + p) / m as f64;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in &q {
        let d = p - mean;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let ang = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut e = Vector2::new(ang.cos(), ang.sin());
    // Orient the lateral axis by the frame-free rule (t × e)·up ≥ 0, so the
    // section is walked from the same edge whatever the cloud's frame.
    if t.cross(&(u1 * e.x + u2 * e.y)).dot(up) < 0.0 {
        e = -e;
    }
    let p3: Vec<Point3<f64>> = q.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
    let src = (0..m).min_by(|&a, &b| q[a].dot(&e).total_cmp(&q[b].dot(&e)))?;
    let ix = SpatialIndex::new(&p3);
    let g = Graph::knn(&ix, 6);
    let geo = geodesic(&p3, &g, &[src], 32);
    let tmax = geo
        .dist
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    if tmax.is_nan() || tmax <= 0.0 {
        return None;
    }
    let nbx = (m / 10).clamp(3, 12);
    let dt = tmax / nbx as f64;
    let mut sum = vec![Vector2::zeros(); nbx];
    let mut cnt = vec![0usize; nbx];
    let mut bin_of = vec![usize::MAX; m];
    let mut taus: Vec<f64> = Vec::with_capacity(m);
    for i in 0..m {
        let d = geo.dist[i];
        if !d.is_finite() {
            continue;
        }
        taus.push(d);
        let b = ((d / dt) as usize).min(nbx - 1);
        bin_of[i] = b;
        sum[b] += q[i];
        cnt[b] += 1;
    }
    let cents: Vec<(usize, Vector2<f64>)> = (0..nbx)
        .filter(|&b| cnt[b] > 0)
        .map(|b| (b, sum[b] / cnt[b] as f64))
        .collect();
    if cents.len() < 2 {
        return None;
    }
    let mut poly = 0.0;
    for w in cents.windows(2) {
        poly += (w[1].1 - w[0].1).norm();
    }
    let (b0, c0) = cents[0];
    let (bl, cl) = cents[cents.len() - 1];
    let d0 = (cents[1].1 - c0).normalize();
    let dl = (cl - cents[cents.len() - 2].1).normalize();
    let mut ua = 0.0f64;
    let mut ub = 0.0f64;
    for i in 0..m {
        if bin_of[i] == b0 {
            ua = ua.min((q[i] - c0).dot(&d0));
        }
        if bin_of[i] == bl {
            ub = ub.max((q[i] - cl).dot(&dl));
        }
    }
    let flat_raw = poly - ua + ub;
    // Residuals to the centroid polyline.
    let mut resid2 = 0.0;
    for (i, p) in q.iter().enumerate() {
        if bin_of[i] == usize::MAX {
            continue;
        }
        let mut best = f64::INFINITY;
        for w in cents.windows(2) {
            let (a, b) = (w[0].1, w[1].1);
            let d = b - a;
            let tt = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            best = best.min((p - (a + d * tt)).norm_squared());
        }
        resid2 += best;
    }
    taus.sort_unstable_by(|a, b| a.total_cmp(b));
    let max_gap = taus.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    let to3 = |v: Vector2<f64>| m0 + u1 * v.x + u2 * v.y;
    let dir3 = |v: Vector2<f64>| u1 * v.x + u2 * v.y;
    let mut path = vec![c0 + d0 * ua];
    path.extend(cents.iter().map(|c| c.1));
    path.push(cl + dl * ub);
    let mut rest = 0.5 * flat_raw;
    let mut midp = path[0];
    for w in path.windows(2) {
        let l = (w[1] - w[0]).norm();
        if l >= rest {
            midp = w[0] + (w[1] - w[0]) * (rest / l.max(1e-300));
            break;
        }
        rest -= l;
        midp = w[1];
    }
    Some(Section {
        flat_raw,
        ends: [to3(c0 + d0 * ua), to3(cl + dl * ub)],
        dirs: [-dir3(d0), dir3(dl)],
        lambda: taus.len() as f64 / flat_raw.max(1e-300),
        max_gap,
        mid: to3(midp),
        m: taus.len(),
        resid2,
        resid_n: taus.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn section_of_a_flat_strip() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for trial in 0..20 {
            let pts: Vec<Point3<f64>> = (0..600)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-0.09..0.09),
                        rng.random_range(-0.8..0.9),
                        rng.random_range(-0.05..0.05),
                    )
                })
                .collect();
            let idx: Vec<usize> = (0..pts.len()).collect();
            let s = section(&pts, &idx, &Point3::origin(), &Vector3::x(), &Vector3::z()).unwrap();
            println!(
                "{trial}: flat {:.3} mid {:?} ends {:?}",
                s.flat_raw, s.mid, s.ends
            );
            assert!((s.flat_raw - 1.7).abs() < 0.05, "flat {}", s.flat_raw);
            assert!((s.mid.y - 0.05).abs() < 0.03, "mid {:?}", s.mid);
        }
    }
}

#[cfg(test)]
mod tests2 {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn section_of_a_cupped_arc() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let nz = Normal::new(0.0, 0.05).unwrap();
        let r = 2.0;
        let half = 80f64.to_radians();
        let m = 1500;
        let pts: Vec<Point3<f64>> = (0..m)
            .map(|_| {
                let a = rng.random_range(-half..half);
                Point3::new(
                    rng.random_range(-0.15..0.15) + nz.sample(&mut rng),
                    r * a.sin() + nz.sample(&mut rng),
                    r * (1.0 - a.cos()) + nz.sample(&mut rng),
                )
            })
            .collect();
        let idx: Vec<usize> = (0..pts.len()).collect();
        let s = section(&pts, &idx, &Point3::origin(), &Vector3::x(), &Vector3::z()).unwrap();
        println!(
            "flat {:.3} (true {:.3}) mid {:?} sigma^2 {}",
            s.flat_raw,
            2.0 * half * r,
            s.mid,
            s.resid2 / s.resid_n as f64
        );
        assert!((s.flat_raw - 2.0 * half * r).abs() < 0.1);
    }
}
