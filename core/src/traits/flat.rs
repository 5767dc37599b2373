//! A leaf flattened into the plane (landmark Isomap of its surface-graph
//! geodesic distances), and the midrib as the blade's reflection-symmetry
//! axis through the base in that plane.
//!
//! On a broad, cupped, wavy blade curled upward (inner lettuce leaves) the
//! geodesic slices far from the base hold one distal corner only, and a
//! midrib through slice centroids runs out to that corner. Flattened, the
//! cup and the curl vanish and the blade is a planar outline, symmetric
//! about its midrib: the axis through the base that best maps the outline
//! onto itself. The midrib samples are then the 3D centroids of the points
//! near that axis, binned along it.

use nalgebra::{DMatrix, Point3, Vector2};

use super::graph::{geodesic, Graph};
use crate::spatial::SpatialIndex;

/// Points kept for the embedding.
const FLAT_POINTS: usize = 1500;
/// Landmarks of the landmark-MDS embedding.
const LANDMARKS: usize = 30;

/// Points whose reflections score a candidate axis.
const SCORE_POINTS: usize = 700;

/// The flattened leaf: 2D coordinates of a subset of the leaf points.
pub(crate) struct Flat {
    /// Indices (into the leaf points) of the embedded points.
    pub idx: Vec<usize>,
    /// Their 2D coordinates.
    pub xy: Vec<Vector2<f64>>,
    /// 2D position of the base.
    pub base: Vector2<f64>,
}

/// A deterministic, well-spread subset of `0..n` of at most `m` indices
/// (a multiplicative permutation, so point order does not alias).
fn spread_subset(n: usize, m: usize) -> Vec<usize> {
    if n <= m {
        return (0..n).collect();
    }
    let gcd = |mut a: usize, mut b: usize| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let mut p = (0.618_033_988_75 * n as f64) as usize | 1;
    while gcd(p, n) != 1 {
        p += 2;
    }
    let mut v: Vec<usize> = (0..m).map(|k| (k * p) % n).collect();
    v.sort_unstable();
    v
}

/// Flattens the leaf `pts` (base = the points `sources`) by landmark MDS of
/// geodesic distances on a kNN graph of a subset of the points.
pub(crate) fn flatten(pts: &[Point3<f64>], sources: &[usize], k: usize) -> Option<Flat> {
    let idx = spread_subset(pts.len(), FLAT_POINTS);
    let m = idx.len();
    if m < 50 {
        return None;
    }
    let sp: Vec<Point3<f64>> = idx.iter().map(|&i| pts[i]).collect();
    let index = SpatialIndex::new(&sp);
    let h = index.spacing_stats().median;
    if !(h > 0.0 && h.is_finite()) {
        return None;
    }
    let graph = Graph::knn(&index, k);
    // Base: the subset point nearest the centroid of the base points.
    let mut c = nalgebra::Vector3::zeros();
    for &s in sources {
        c += pts[s].coords;
    }
    let c = Point3::from(c / sources.len().max(1) as f64);
    let b = index.nearest(&c)?.index;
    let from_base = geodesic(&sp, &graph, &[b], 64).dist;
    // Landmarks by farthest-point sampling in geodesic distance.
    let nl = LANDMARKS.min(m / 4);
    let mut lm: Vec<Vec<f64>> = Vec::with_capacity(nl);
    let mut mind = from_base.clone();
    for _ in 0..nl {
        let far = (0..m)
            .filter(|&i| mind[i].is_finite())
            .max_by(|&a, &b| mind[a].total_cmp(&mind[b]))?;
        let d = geodesic(&sp, &graph, &[far], 64).dist;
        for i in 0..m {
            mind[i] = mind[i].min(d[i]);
        }
        lm.push(d);
    }
    // Unreached points: drop them.
    let keep: Vec<usize> = (0..m)
        .filter(|&i| lm.iter().all(|d| d[i].is_finite()) && from_base[i].is_finite())
        .collect();
    if keep.len() < 50 {
        return None;
    }
    // Landmark indices: where each landmark's own distance is 0.
    let lidx: Vec<usize> = lm
        .iter()
        .map(|d| (0..m).find(|&i| d[i] == 0.0).unwrap_or(0))
        .collect();
    let nl = lm.len();
    let mut d2 = DMatrix::<f64>::zeros(nl, nl);
    for a in 0..nl {
        for bb in 0..nl {
            let x = 0.5 * (lm[a][lidx[bb]] + lm[bb][lidx[a]]);
            d2[(a, bb)] = x * x;
        }
    }
    let col_mean: Vec<f64> = (0..nl)
        .map(|j| (0..nl).map(|i| d2[(i, j)]).sum::<f64>() / nl as f64)
        .collect();
    let all_mean = col_mean.iter().sum::<f64>() / nl as f64;
    let mut bm = DMatrix::<f64>::zeros(nl, nl);
    for i in 0..nl {
        for j in 0..nl {
            bm[(i, j)] = -0.5 * (d2[(i, j)] - col_mean[i] - col_mean[j] + all_mean);
        }
    }
    let eig = bm.symmetric_eigen();
    let mut order: Vec<usize> = (0..nl).collect();
    order.sort_unstable_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (l1, l2) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    if !(l1 > 0.0 && l2 > 0.0) {
        return None;
    }
    let v1: Vec<f64> = (0..nl)
        .map(|j| eig.eigenvectors[(j, order[0])] / l1.sqrt())
        .collect();
    let v2: Vec<f64> = (0..nl)
        .map(|j| eig.eigenvectors[(j, order[1])] / l2.sqrt())
        .collect();
    let embed = |i: usize| -> Vector2<f64> {
        let (mut x, mut y) = (0.0, 0.0);
        for j in 0..nl {
            let dd = lm[j][i] * lm[j][i] - col_mean[j];
            x += v1[j] * dd;
            y += v2[j] * dd;
        }
        Vector2::new(-0.5 * x, -0.5 * y)
    };
    let base = embed(b);
    let xy: Vec<Vector2<f64>> = keep.iter().map(|&i| embed(i)).collect();
    Some(Flat {
        idx: keep.iter().map(|&i| idx[i]).collect(),
        xy,
        base,
    })
}

/// Reflection-symmetry axis of the flattened leaf through its base: the
/// unit direction `u` (pointing into the blade) minimising the mean
/// (capped) distance of the reflected points to the point set.
pub(crate) fn symmetry_axis(flat: &Flat) -> Option<Vector2<f64>> {
    let p3: Vec<Point3<f64>> = flat.xy.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
    let ix = SpatialIndex::new(&p3);
    // Spacing in the plane (the embedding shrinks or stretches a little).
    let h2 = ix.spacing_stats().median;
    if !(h2 > 0.0 && h2.is_finite()) {
        return None;
    }
    let cap = 6.0 * h2;
    let b = flat.base;
    let stride = flat.xy.len().div_ceil(SCORE_POINTS).max(1);
    let score = |th: f64| -> f64 {
        let u = Vector2::new(th.cos(), th.sin());
        let mut s = 0.0;
        for p in flat.xy.iter().step_by(stride) {
            let d = p - b;
            let r = b + u * (2.0 * d.dot(&u)) - d;
            let q = Point3::new(r.x, r.y, 0.0);
            s += ix.nearest(&q).map_or(cap, |n| n.distance.min(cap));
        }
        s
    };
    let mut best = (f64::INFINITY, 0.0);
    let n0 = 90;
    for j in 0..n0 {
        let th = std::f64::consts::PI * j as f64 / n0 as f64;
        let sc = score(th);
        if sc < best.0 {
            best = (sc, th);
        }
    }
    let step0 = std::f64::consts::PI / n0 as f64;
    let mut step = step0 / 4.0;
    for _ in 0..3 {
        let c = best.1;
        for j in -4..=4 {
            let th = c + step * j as f64;
            let sc = score(th);
            if sc < best.0 {
                best = (sc, th);
            }
        }
        step /= 4.0;
    }
    let mut u = Vector2::new(best.1.cos(), best.1.sin());
    let mean = flat.xy.iter().fold(Vector2::zeros(), |a, p| a + (p - b)) / flat.xy.len() as f64;
    if mean.dot(&u) < 0.0 {
        u = -u;
    }
    Some(u)
}

/// Midrib samples of the flattened leaf: the 3D centroids of the points
/// within a narrow band about the symmetry axis, in `nb` bins along it up
/// to `reach` of the farthest band point.
pub(crate) fn axis_samples(
    pts: &[Point3<f64>],
    flat: &Flat,
    u: &Vector2<f64>,
    nb: usize,
    reach: f64,
) -> Vec<Point3<f64>> {
    let w = Vector2::new(-u.y, u.x);
    let xs: Vec<(f64, f64)> = flat
        .xy
        .iter()
        .map(|p| {
            let d = p - flat.base;
            (d.dot(u), d.dot(&w))
        })
        .collect();
    let xmax = xs.iter().map(|x| x.0).fold(0.0, f64::max);
    if xmax <= 0.0 {
        return Vec::new();
    }
    // Band: a few spacings, or 6 % of the extent along the axis.
    let p3: Vec<Point3<f64>> = flat.xy.iter().map(|p| Point3::new(p.x, p.y, 0.0)).collect();
    let h2 = SpatialIndex::new(&p3).spacing_stats().median;
    let band = (2.5 * h2).max(0.06 * xmax);
    let inb: Vec<usize> = (0..xs.len())
        .filter(|&i| xs[i].1.abs() <= band && xs[i].0 >= 0.0)
        .collect();
    let bmax = inb.iter().map(|&i| xs[i].0).fold(0.0, f64::max);
    if bmax <= 0.0 {
        return Vec::new();
    }
    let dx = bmax / nb as f64;
    let mut sum = vec![nalgebra::Vector3::zeros(); nb];
    let mut cnt = vec![0usize; nb];
    for &i in &inb {
        let b = ((xs[i].0 / dx) as usize).min(nb - 1);
        sum[b] += pts[flat.idx[i]].coords;
        cnt[b] += 1;
    }
    let mut out = Vec::new();
    for b in 0..nb {
        if (b as f64 + 0.5) * dx > reach * bmax {
            break;
        }
        if cnt[b] >= 3 {
            out.push(Point3::from(sum[b] / cnt[b] as f64));
        }
    }
    out
}

/// Lateral extent (5–95 % quantiles across the axis) over the extent along
/// it (99 % quantile) of the flattened leaf: about width / length.
pub(crate) fn aspect(flat: &Flat, u: &Vector2<f64>) -> f64 {
    let w = Vector2::new(-u.y, u.x);
    let mut x: Vec<f64> = flat.xy.iter().map(|p| (p - flat.base).dot(u)).collect();
    let mut y: Vec<f64> = flat.xy.iter().map(|p| (p - flat.base).dot(&w)).collect();
    x.sort_unstable_by(|a, b| a.total_cmp(b));
    y.sort_unstable_by(|a, b| a.total_cmp(b));
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    let len = q(&x, 0.99);
    if len > 0.0 {
        (q(&y, 0.95) - q(&y, 0.05)) / len
    } else {
        0.0
    }
}
