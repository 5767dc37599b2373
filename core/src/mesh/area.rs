//! Leaf area: per-leaf screened Poisson surface, trimmed to the sampled
//! sheet ([`super::trim`]); the area is the sum of its triangle areas.
//!
//! A second, independent estimate triangulates the points in their own
//! tangent planes ([`local_delaunay_area`]): for each point, the Delaunay
//! triangles around it among its neighbours projected on its PCA plane
//! (found as the neighbours that bound its 2D Voronoi cell), kept when
//! every edge is shorter than `alpha`, each contributing a third of its 3D
//! area. When the two differ by more than [`AreaOptions::disagree`] the leaf
//! is flagged.
//!
//! Degenerate leaves (fewer than [`AreaOptions::min_points`] points, points
//! on a line, no surface left after trimming) get `area: None` and a
//! reason.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::normals::{estimate_normals, NormalOptions, Orientation};
use super::poisson::{reconstruct, PoissonOptions};
use super::trim::{enclosed_density, trim, EnclosedOptions, TrimOptions};
use crate::cloud::Mesh;
use crate::error::{Error, Result};
use crate::geometry::Pca;
use crate::spatial::SpatialIndex;

/// Default of [`AreaOptions::enclosed_gap_deg`].
pub const ENCLOSED_GAP_DEG: f64 = 150.0;

/// Options of [`leaf_area`] / [`leaf_areas`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AreaOptions {
    /// Octree depth; `None` = from the leaf's extent and spacing (finest
    /// cell ≈ `cell_spacing ×` the median spacing, depth 4..=8).
    pub depth: Option<u32>,
    /// Finest cell edge in median spacings when `depth` is automatic.
    /// Default 1.0.
    pub cell_spacing: f64,
    /// Neighbours for normals. Default 12.
    pub k: usize,
    /// Poisson options (its `depth` is replaced per leaf).
    pub poisson: PoissonOptions,
    /// Trimming.
    pub trim: TrimOptions,
    /// Fewer points than this: no area. Default 20.
    pub min_points: usize,
    /// Relative difference between the two estimates above which a leaf is
    /// flagged. Default 0.15.
    pub disagree: f64,
    /// Longest edge of the cross-check triangulation, in median
    /// nearest-neighbour spacings (random sampling has Delaunay edges of
    /// several spacings). Default 8.
    pub alpha: f64,
    /// Keep the trimmed meshes in the result. Default false.
    pub keep_meshes: bool,
    /// Keep the surface across gaps that the leaf's samples enclose
    /// (occlusion holes, also where they bite into the margin;
    /// [`enclosed_density`]): the largest angular gap, in degrees, the
    /// samples around a vertex may leave in its tangent plane for it to
    /// count as inside the outline (< 180: a point beyond a convex outline
    /// sees ≥ 180). 0 = off.
    pub enclosed_gap_deg: f64,
    /// Neighbourhood radius of the enclosure test, in radii of the disc
    /// with the area of the densely sampled surface. Default 1.
    pub enclosed_radius: f64,
    /// Largest angle (degrees) between the surface and the samples' plane
    /// for the enclosure test to keep a vertex. Default 30.
    pub enclosed_max_tilt_deg: f64,
}

impl Default for AreaOptions {
    fn default() -> Self {
        AreaOptions {
            depth: None,
            cell_spacing: 1.0,
            k: 12,
            poisson: PoissonOptions::default(),
            trim: TrimOptions::default(),
            min_points: 20,
            disagree: 0.15,
            alpha: 8.0,
            keep_meshes: false,
            enclosed_gap_deg: ENCLOSED_GAP_DEG,
            enclosed_radius: 1.0,
            enclosed_max_tilt_deg: 30.0,
        }
    }
}

impl AreaOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if let Some(d) = self.depth {
            if !(2..=10).contains(&d) {
                return Err(Error::option(
                    "depth",
                    format!("must be in 2..=10, got {d}"),
                ));
            }
        }
        if !(self.cell_spacing.is_finite() && self.cell_spacing > 0.0) {
            return Err(Error::option("cell_spacing", "must be finite and > 0"));
        }
        if !(self.disagree.is_finite() && self.disagree > 0.0) {
            return Err(Error::option("disagree", "must be finite and > 0"));
        }
        if !(self.alpha.is_finite() && self.alpha > 1.0) {
            return Err(Error::option("alpha", "must be finite and > 1"));
        }
        if !(self.enclosed_gap_deg.is_finite() && (0.0..180.0).contains(&self.enclosed_gap_deg)) {
            return Err(Error::option("enclosed_gap_deg", "must be in [0, 180)"));
        }
        if !(self.enclosed_radius.is_finite() && self.enclosed_radius > 0.0) {
            return Err(Error::option("enclosed_radius", "must be finite and > 0"));
        }
        if !(self.enclosed_max_tilt_deg.is_finite()
            && (0.0..=90.0).contains(&self.enclosed_max_tilt_deg))
        {
            return Err(Error::option("enclosed_max_tilt_deg", "must be in [0, 90]"));
        }
        if self.min_points < 4 {
            return Err(Error::option("min_points", "must be at least 4"));
        }
        NormalOptions {
            k: self.k,
            ..Default::default()
        }
        .validate()?;
        self.poisson.validate()?;
        self.trim.validate()
    }
}

/// Area of one leaf.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LeafArea {
    /// Leaf id.
    pub id: u32,
    /// Points of the leaf.
    pub points: usize,
    /// Trimmed Poisson area (model units²); `None` with a `reason`.
    pub area: Option<f64>,
    /// Untrimmed Poisson area (the closed surface).
    pub untrimmed: Option<f64>,
    /// Local-Delaunay cross-check area.
    pub check: Option<f64>,
    /// `|area − check| / area`.
    pub difference: Option<f64>,
    /// The two estimates differ by more than the tolerance.
    pub disagree: bool,
    /// Octree depth used.
    pub depth: Option<u32>,
    /// Why `area` is `None`, or other remarks.
    pub reason: Option<String>,
    /// Trimmed mesh (only with `keep_meshes`).
    #[serde(skip)]
    pub mesh: Option<Mesh>,
}

/// Median distance to the nearest distinct neighbour.
fn median_spacing(index: &SpatialIndex) -> f64 {
    index.spacing_stats_sampled(20_000).median
}

/// Area of the leaf given by `points` (see the module docs). `axis_up` and
/// `axis_point` define the plant axis the normals face away from.
pub fn leaf_area(
    id: u32,
    points: &[Point3<f64>],
    axis_point: Point3<f64>,
    axis_up: Vector3<f64>,
    opts: &AreaOptions,
) -> Result<LeafArea> {
    opts.validate()?;
    let mut out = LeafArea {
        id,
        points: points.len(),
        area: None,
        untrimmed: None,
        check: None,
        difference: None,
        disagree: false,
        depth: None,
        reason: None,
        mesh: None,
    };
    let pts: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    if pts.len() < opts.min_points {
        out.reason = Some(format!(
            "too few points for an area ({} < {})",
            pts.len(),
            opts.min_points
        ));
        return Ok(out);
    }
    let Some(pca) = Pca::fit(&pts) else {
        out.reason = Some("no points".into());
        return Ok(out);
    };
    let [l1, l2, _] = pca.variances;
    if l1 <= 0.0 || l2 <= 1e-12 * l1 {
        out.reason = Some("points are collinear or coincide: no area".into());
        return Ok(out);
    }
    let index = SpatialIndex::new(&pts);
    if index.distinct_len() < opts.min_points {
        out.reason = Some(format!(
            "too few distinct points for an area ({} < {})",
            index.distinct_len(),
            opts.min_points
        ));
        return Ok(out);
    }
    let spacing = median_spacing(&index);
    // Cross-check first (independent of the mesh).
    let check = local_delaunay_area(&pts, &index, 32, opts.alpha * spacing);
    out.check = (check > 0.0).then_some(check);
    // Depth from extent / spacing.
    let (lo, hi) = pts.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    );
    let extent = (hi - lo).max();
    let depth = opts.depth.unwrap_or_else(|| {
        let cells = extent * opts.poisson.scale / (opts.cell_spacing * spacing.max(1e-300));
        (cells.max(1.0).log2().ceil() as u32).clamp(4, 8)
    });
    out.depth = Some(depth);
    let nopt = NormalOptions {
        k: opts.k,
        orientation: Orientation::AwayFromAxis([axis_up.x, axis_up.y, axis_up.z]),
    };
    let _ = axis_point;
    let oc = estimate_normals(&pts, &nopt)?;
    let popt = PoissonOptions {
        depth,
        full_depth: opts.poisson.full_depth.min(depth),
        ..opts.poisson.clone()
    };
    let pm = reconstruct(&oc, &popt)?;
    out.untrimmed = Some(pm.mesh.area());
    let density = enclosed_trim_density(&pm.mesh, &pm.density, &pts, pm.report.noise, opts);
    let (tm, tr) = trim(&pm.mesh, &density, &opts.trim)?;
    if tr.area.is_nan() || tr.area <= 0.0 {
        out.reason = Some("no surface left after trimming".into());
        return Ok(out);
    }
    out.area = Some(tr.area);
    if let Some(c) = out.check {
        let d = (tr.area - c).abs() / tr.area;
        out.difference = Some(d);
        if d > opts.disagree {
            out.disagree = true;
            out.reason = Some(format!(
                "area estimates disagree by {:.0} % (poisson {:.4}, local triangulation {:.4})",
                100.0 * d,
                tr.area,
                c
            ));
        }
    }
    if opts.keep_meshes {
        out.mesh = Some(tm);
    }
    Ok(out)
}

/// The density [`leaf_area`] trims by: `density` with the vertices inside
/// the sampled outline raised ([`enclosed_density`], radius
/// `enclosed_radius ×` the radius of the disc with the area of the surface
/// at or above the trim threshold; samples closer than the larger of an
/// eighth of it and 3 × `noise` (σ) ignored); `density` itself when
/// `enclosed_gap_deg` is 0.
pub fn enclosed_trim_density(
    mesh: &Mesh,
    density: &[f64],
    points: &[Point3<f64>],
    noise: f64,
    opts: &AreaOptions,
) -> Vec<f64> {
    let thr = opts.trim.threshold;
    if opts.enclosed_gap_deg <= 0.0 || density.len() != mesh.vertices.positions.len() {
        return density.to_vec();
    }
    let p = &mesh.vertices.positions;
    let dense: f64 = mesh
        .faces
        .iter()
        .filter(|f| {
            f.iter()
                .all(|&v| density.get(v as usize).is_some_and(|&d| d >= thr))
        })
        .map(|f| {
            let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum();
    let radius = opts.enclosed_radius * (dense / std::f64::consts::PI).sqrt();
    enclosed_density(
        mesh,
        density,
        points,
        &EnclosedOptions {
            threshold: thr,
            radius,
            max_gap: opts.enclosed_gap_deg.to_radians(),
            min_cos: opts.enclosed_max_tilt_deg.to_radians().cos(),
            min_distance: (radius / 8.0).max(if noise.is_finite() { 3.0 * noise } else { 0.0 }),
        },
    )
}

/// [`leaf_area`] for every leaf id ≥ 1 in `leaf` (parallel over leaves),
/// increasing id. The axis is the centroid of the leaf points along `up`.
pub fn leaf_areas(
    positions: &[Point3<f64>],
    leaf: &[u32],
    up: Vector3<f64>,
    opts: &AreaOptions,
) -> Result<Vec<LeafArea>> {
    opts.validate()?;
    if positions.len() != leaf.len() {
        return Err(Error::InvalidInput(format!(
            "leaf areas: {} positions but {} leaf ids",
            positions.len(),
            leaf.len()
        )));
    }
    let mut by: std::collections::BTreeMap<u32, Vec<Point3<f64>>> = Default::default();
    for (p, &l) in positions.iter().zip(leaf) {
        if l >= 1 && p.iter().all(|c| c.is_finite()) {
            by.entry(l).or_default().push(*p);
        }
    }
    let all: Vec<&Point3<f64>> = by.values().flatten().collect();
    let c = if all.is_empty() {
        Point3::origin()
    } else {
        Point3::from(all.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / all.len() as f64)
    };
    let list: Vec<(u32, Vec<Point3<f64>>)> = by.into_iter().collect();
    list.par_iter()
        .map(|(id, pts)| leaf_area(*id, pts, c, up, opts))
        .collect()
}

/// Sum of the per-leaf areas, `None` when no leaf has one.
pub fn plant_leaf_area(leaves: &[LeafArea]) -> Option<f64> {
    let v: Vec<f64> = leaves.iter().filter_map(|l| l.area).collect();
    (!v.is_empty()).then(|| v.iter().sum())
}

/// Local tangent-plane Delaunay area (see the module docs): independent of
/// the Poisson mesh. `alpha` = longest kept edge (model units); `k`
/// neighbours per point (clamped to 6..=48; fewer than ~24 miss natural
/// neighbours of randomly sampled points and undercount).
pub fn local_delaunay_area(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    k: usize,
    alpha: f64,
) -> f64 {
    let k = k.clamp(6, 48);
    let parts: Vec<f64> = index.map_knn(k, |i, nb| {
        if nb.len() < 3 {
            return 0.0;
        }
        let p = points[i];
        let pca = match Pca::fit(std::iter::once(&p).chain(nb.iter().map(|q| &points[q.index]))) {
            Some(x) => x,
            None => return 0.0,
        };
        let (u, v) = (pca.axes[0], pca.axes[1]);
        let q2: Vec<[f64; 2]> = nb
            .iter()
            .map(|q| {
                let d = points[q.index] - p;
                [d.dot(&u), d.dot(&v)]
            })
            .collect();
        // Voronoi cell of the origin: start with a square of half side
        // alpha, clip by the bisectors; edge labels = neighbour or NONE.
        let r = alpha;
        let mut poly: Vec<([f64; 2], usize)> = vec![
            ([-r, -r], usize::MAX),
            ([r, -r], usize::MAX),
            ([r, r], usize::MAX),
            ([-r, r], usize::MAX),
        ];
        for (j, q) in q2.iter().enumerate() {
            let c = 0.5 * (q[0] * q[0] + q[1] * q[1]);
            if c <= 0.0 {
                continue;
            }
            let inside = |x: &[f64; 2]| x[0] * q[0] + x[1] * q[1] <= c;
            let mut np: Vec<([f64; 2], usize)> = Vec::with_capacity(poly.len() + 1);
            for a in 0..poly.len() {
                let (pa, la) = poly[a];
                let (pb, _) = poly[(a + 1) % poly.len()];
                let (ia, ib) = (inside(&pa), inside(&pb));
                let cross = || {
                    let fa = pa[0] * q[0] + pa[1] * q[1] - c;
                    let fb = pb[0] * q[0] + pb[1] * q[1] - c;
                    let t = fa / (fa - fb);
                    [pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1])]
                };
                // Vertex a starts edge a (label la).
                match (ia, ib) {
                    (true, true) => np.push((pa, la)),
                    (true, false) => {
                        np.push((pa, la));
                        np.push((cross(), j));
                    }
                    (false, true) => np.push((cross(), la)),
                    (false, false) => {}
                }
            }
            poly = np;
            if poly.len() < 3 {
                return 0.0;
            }
        }
        // Consecutive edges labelled by neighbours a, b → triangle (p, a, b).
        let mut area = 0.0;
        for e in 0..poly.len() {
            let la = poly[e].1;
            let lb = poly[(e + 1) % poly.len()].1;
            if la == usize::MAX || lb == usize::MAX || la == lb {
                continue;
            }
            let (qa, qb) = (points[nb[la].index], points[nb[lb].index]);
            if (qa - p).norm() > alpha || (qb - p).norm() > alpha || (qb - qa).norm() > alpha {
                continue;
            }
            area += 0.5 * (qa - p).cross(&(qb - p)).norm() / 3.0;
        }
        area
    });
    parts.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(n: usize, side: f64) -> Vec<Point3<f64>> {
        // Jittered grid, deterministic.
        let mut v = Vec::new();
        let h = side / n as f64;
        for y in 0..n {
            for x in 0..n {
                let j = ((x * 7919 + y * 104729) % 1000) as f64 / 1000.0 - 0.5;
                let k = ((x * 15485863 + y * 32452843) % 1000) as f64 / 1000.0 - 0.5;
                v.push(Point3::new(
                    (x as f64 + 0.5 + 0.4 * j) * h,
                    (y as f64 + 0.5 + 0.4 * k) * h,
                    0.0,
                ));
            }
        }
        v
    }

    #[test]
    fn local_delaunay_area_of_a_square() {
        let pts = square(60, 6.0);
        let idx = SpatialIndex::new(&pts);
        let a = local_delaunay_area(&pts, &idx, 32, 0.4);
        // Hull of the samples is about one spacing smaller than the square.
        assert!(a > 0.9 * 36.0 && a < 36.0, "{a}");
    }

    #[test]
    fn leaf_area_is_bit_identical_with_one_and_two_threads() {
        // A bent sheet: normals, Poisson, trimming and the cross-check.
        let pts: Vec<Point3<f64>> = square(90, 6.0)
            .into_iter()
            .map(|p| Point3::new(p.x, p.y, 0.05 * p.x * p.x))
            .collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                leaf_area(
                    1,
                    &pts,
                    Point3::origin(),
                    Vector3::z(),
                    &AreaOptions::default(),
                )
                .unwrap()
            })
        };
        let (a, b) = (run(1), run(2));
        let bits = |x: Option<f64>| x.map(f64::to_bits);
        assert!(a.area.is_some());
        assert_eq!(bits(a.area), bits(b.area));
        assert_eq!(bits(a.untrimmed), bits(b.untrimmed));
        assert_eq!(bits(a.check), bits(b.check));
    }

    #[test]
    fn degenerate_leaves_have_no_area_and_a_reason() {
        let o = AreaOptions::default();
        let few: Vec<Point3<f64>> = (0..10)
            .map(|i| Point3::new(i as f64, 0.0, (i * i) as f64))
            .collect();
        let r = leaf_area(1, &few, Point3::origin(), Vector3::z(), &o).unwrap();
        assert!(r.area.is_none() && r.reason.as_deref().unwrap().contains("too few"));
        let line: Vec<Point3<f64>> = (0..100)
            .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        let r = leaf_area(2, &line, Point3::origin(), Vector3::z(), &o).unwrap();
        assert!(r.area.is_none() && r.reason.as_deref().unwrap().contains("collinear"));
        let same = vec![Point3::new(1.0, 1.0, 1.0); 50];
        let r = leaf_area(3, &same, Point3::origin(), Vector3::z(), &o).unwrap();
        assert!(r.area.is_none());
    }
}
