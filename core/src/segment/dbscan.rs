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
//! # Algorithm and cost
//!
//! Exact grid DBSCAN over the points themselves, no k-d tree
//! ([`cluster_points`]; details in the `grid` submodule): cubes of side
//! just above `eps`, sorted by (z, y, x) so that a cell's 3 × 3 × 3 block is
//! 9 contiguous slices found by moving pointers; duplicates collapsed;
//! neighbour counts that stop at `min_pts`; then one sweep that unions
//! core points (lock-free union–find, each pair once) and finds each
//! border point's nearest core point. About 0.7 CPU-seconds per million
//! points of a plant (0.35–0.4 s on two idle cores), 3× less than the k-d
//! tree implementation it replaced, which remains the fallback (eps not
//! finite and positive, more than about 2 million cells along an axis, or
//! coordinates above 10⁸ × eps) and the reference of the differential
//! tests: the results are identical, border points included.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::euclidean::{indexable, map_clusters, up_axis, NOISE};
use super::Segmentation;
use crate::error::{Error, Result};
use crate::spatial::{Components, SpatialIndex};

mod grid;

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
/// exact rules. `eps < 0` or NaN makes every point noise (unless
/// `min_pts` is 1).
///
/// Runs the exact cell-grid algorithm ([`cluster_points`]); the index is
/// used only when the grid does not apply (see there).
///
/// Panics if `index.len() != points.len()`.
pub fn cluster(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    eps: f64,
    min_pts: usize,
) -> Clustering {
    assert_eq!(index.len(), points.len(), "index built over other points");
    match grid_cluster(points, eps, min_pts) {
        Some(c) => c,
        None => cluster_tree(points, index, eps, min_pts),
    }
}

/// [`cluster`] without a prebuilt index: what [`segment`] runs for a given
/// `eps`. Exact grid DBSCAN over the points themselves (no k-d tree): cells
/// of side just under `eps / √3`, so a cell with `min_pts` points holds
/// only core points and the core points of a cell are connected; neighbour
/// counts stop at `min_pts`; clusters are a parallel union–find over cells.
/// Falls back to the k-d tree ([`SpatialIndex`]) when the grid does not
/// apply: `eps` not finite and positive, more than about 2 million cells
/// along an axis, or a pathological cloud whose block scans would exceed a
/// work budget. Results are the same either way.
pub fn cluster_points(points: &[Point3<f64>], eps: f64, min_pts: usize) -> Clustering {
    match grid_cluster(points, eps, min_pts) {
        Some(c) => c,
        None => cluster_tree(points, &SpatialIndex::new(points), eps, min_pts),
    }
}

fn grid_cluster(points: &[Point3<f64>], eps: f64, min_pts: usize) -> Option<Clustering> {
    let g = grid::CellGrid::new(points, eps)?.dbscan(min_pts.max(1));
    Some(Clustering {
        labels: g.labels,
        core: g.core,
        count: g.count,
    })
}

/// Connected components of the radius graph at `r` over `points` (the
/// Euclidean clustering; same result as [`SpatialIndex::components`]),
/// without a k-d tree: the cell grid of [`cluster_points`] with every
/// point a core point. `None` when the grid does not apply (see
/// [`cluster_points`]); use the index then.
pub(crate) fn grid_components(points: &[Point3<f64>], r: f64) -> Option<Components> {
    Some(grid::CellGrid::new(points, r)?.components())
}

/// The k-d tree implementation (the reference of the differential tests
/// and the fallback of the grid): one neighbour count per point, the
/// radius-graph components of the core points, one query per non-core
/// point.
fn cluster_tree(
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

/// DBSCAN segmentation of `points` (see the [module docs](self)). With a
/// given `eps` no k-d tree is built ([`cluster_points`]); the automatic
/// `eps` builds a [`SpatialIndex`].
pub fn segment(points: &[Point3<f64>], opts: &DbscanOptions) -> Result<Segmentation> {
    opts.validate()?;
    super::with_optional_index(points, opts.eps.is_none(), |index| run(points, index, opts))
}

/// [`segment`] with a prebuilt index over the same `points`.
pub fn segment_with_index(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    opts: &DbscanOptions,
) -> Result<Segmentation> {
    opts.validate()?;
    super::check_index(points, index)?;
    run(points, Some(index), opts)
}

/// [`segment`] with an optional index (required for the automatic `eps`).
fn run(
    points: &[Point3<f64>],
    index: Option<&SpatialIndex>,
    opts: &DbscanOptions,
) -> Result<Segmentation> {
    let t0 = Instant::now();
    let mut timings = BTreeMap::new();
    let mut notes = Vec::new();
    let mut parameters = BTreeMap::new();
    let eps = match (opts.eps, index) {
        (Some(e), _) => e,
        (None, None) => {
            return Err(Error::InvalidInput(
                "the automatic eps needs a spatial index".into(),
            ))
        }
        (None, Some(index)) => {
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
    let c = match index {
        Some(index) => cluster(points, index, eps, opts.min_pts),
        None => cluster_points(points, eps, opts.min_pts),
    };
    timings.insert("dbscan".into(), t.elapsed().as_secs_f64());
    parameters.insert(
        "core_points".into(),
        c.core.iter().filter(|&&b| b).count() as f64,
    );
    let t = Instant::now();
    let mut seg = map_clusters(points, &c.labels, up_axis(opts.up)?, "dbscan");
    timings.insert("mapping".into(), t.elapsed().as_secs_f64());
    timings.insert("total".into(), t0.elapsed().as_secs_f64());
    let not_indexed = points.iter().filter(|p| !indexable(p)).count();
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    /// Brute-force DBSCAN core flags and the partition of the core points
    /// (O(n²), same comparison `d² ≤ eps²` as everywhere).
    fn brute(points: &[Point3<f64>], eps: f64, min_pts: usize) -> (Vec<bool>, Vec<usize>) {
        let n = points.len();
        let ok = |i: usize| indexable(&points[i]);
        let d2 = |i: usize, j: usize| {
            let (p, q) = (&points[i], &points[j]);
            (p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)
        };
        let core: Vec<bool> = (0..n)
            .map(|i| ok(i) && (0..n).filter(|&j| ok(j) && d2(i, j) <= eps * eps).count() >= min_pts)
            .collect();
        let mut comp: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for i in 0..n {
            for j in i + 1..n {
                if core[i] && core[j] && d2(i, j) <= eps * eps {
                    let (a, b) = (find(&mut comp, i), find(&mut comp, j));
                    comp[a.max(b)] = a.min(b);
                }
            }
        }
        let roots = (0..n).map(|i| find(&mut comp, i)).collect();
        (core, roots)
    }

    /// Asserts the grid, the k-d tree implementation and the brute force
    /// agree: grid == tree byte for byte (labels, core flags, count), and
    /// both match the brute-force core flags and core partition.
    fn check(points: &[Point3<f64>], eps: f64, min_pts: usize) {
        let index = SpatialIndex::new(points);
        let tree = cluster_tree(points, &index, eps, min_pts);
        let grid = cluster_points(points, eps, min_pts);
        assert_eq!(grid, tree, "grid vs k-d tree, eps {eps} min_pts {min_pts}");
        assert_eq!(cluster(points, &index, eps, min_pts), tree);
        if !(eps > 0.0 && eps.is_finite()) {
            // Degenerate eps: the k-d tree's conventions (no neighbours),
            // unchanged; nothing to compare with the brute force.
            return;
        }
        let (core, roots) = brute(points, eps, min_pts);
        assert_eq!(grid.core, core, "core flags");
        for i in (0..points.len()).filter(|&i| core[i]) {
            for j in (i + 1..points.len()).filter(|&j| core[j]) {
                assert_eq!(
                    grid.labels[i] == grid.labels[j],
                    roots[i] == roots[j],
                    "core points {i} {j}"
                );
            }
        }
        // Border points: within eps of a core point and labelled with the
        // cluster of one; noise: within eps of none.
        for i in (0..points.len()).filter(|&i| !core[i]) {
            let near_core = (0..points.len()).any(|j| {
                core[j] && (points[i] - points[j]).norm_squared() <= eps * eps * (1.0 + 1e-12)
            });
            if grid.labels[i] == NOISE {
                assert!(
                    !near_core || !indexable(&points[i]),
                    "point {i} should be border"
                );
            }
        }
        // Euclidean components: grid == index, byte for byte.
        assert_eq!(
            super::super::euclidean::components(points, eps),
            index.components(eps),
            "components at {eps}"
        );
    }

    fn arb_cloud() -> impl Strategy<Value = Vec<Point3<f64>>> {
        // Lattice coordinates (ties, exact duplicates, distances exactly
        // eps) mixed with dense blobs and scattered points.
        let lattice = prop::collection::vec((-6i32..6, -6i32..6, -3i32..3), 0..150).prop_map(|v| {
            v.into_iter()
                .map(|(x, y, z)| Point3::new(x as f64 * 0.5, y as f64 * 0.5, z as f64 * 0.25))
                .collect::<Vec<_>>()
        });
        let blobs = (any::<u64>(), 1usize..6, 0usize..250).prop_map(|(seed, k, n)| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let centres: Vec<Point3<f64>> = (0..k)
                .map(|_| Point3::new(rng.random::<f64>() * 4.0, rng.random::<f64>() * 4.0, 0.0))
                .collect();
            (0..n)
                .map(|i| {
                    let c = centres[i % k];
                    let s = if i % 7 == 0 { 2.0 } else { 0.3 };
                    c + Vector3::new(
                        (rng.random::<f64>() - 0.5) * s,
                        (rng.random::<f64>() - 0.5) * s,
                        (rng.random::<f64>() - 0.5) * s * 0.2,
                    )
                })
                .collect::<Vec<_>>()
        });
        (lattice, blobs, 0usize..40).prop_map(|(mut a, b, dups)| {
            a.extend(b);
            if !a.is_empty() {
                for k in 0..dups {
                    let p = a[(k * 7919) % a.len()];
                    a.push(p);
                }
            }
            a
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn prop_grid_equals_tree_and_brute_force(
            pts in arb_cloud(),
            eps in prop::sample::select(vec![0.1, 0.25, 0.5, 0.51, 0.7, 1.0, 1.3]),
            min_pts in 1usize..12,
        ) {
            check(&pts, eps, min_pts);
        }
    }

    #[test]
    fn dense_sparse_and_degenerate_clouds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // A plant-like surface (a wavy sheet) at several eps / min_pts.
        let sheet: Vec<Point3<f64>> = (0..4000)
            .map(|_| {
                let (u, v) = (rng.random::<f64>() * 3.0, rng.random::<f64>() * 2.0);
                Point3::new(u, v, 0.3 * (2.0 * u).sin() + rng.random::<f64>() * 0.01)
            })
            .collect();
        for (eps, m) in [(0.03, 4), (0.05, 10), (0.08, 10), (0.2, 30)] {
            check(&sheet, eps, m);
        }
        // Non-finite and out-of-range points are noise.
        let mut bad = sheet[..500].to_vec();
        bad[3] = Point3::new(f64::NAN, 0.0, 0.0);
        bad[9] = Point3::new(0.0, f64::INFINITY, 0.0);
        bad[11] = Point3::new(0.0, 0.0, 1e200);
        check(&bad, 0.1, 5);
        let c = cluster_points(&bad, 0.1, 5);
        for i in [3, 9, 11] {
            assert_eq!(c.labels[i], NOISE);
            assert!(!c.core[i]);
        }
        // Empty, single, all identical.
        check(&[], 0.1, 3);
        check(&[Point3::new(1.0, 2.0, 3.0)], 0.1, 1);
        check(&[Point3::new(1.0, 2.0, 3.0)], 0.1, 2);
        check(&vec![Point3::new(-1.0, 2.0, 0.5); 300], 0.1, 10);
        // Large offsets (georeferenced clouds) and tiny eps.
        let far: Vec<Point3<f64>> = sheet[..800]
            .iter()
            .map(|p| Point3::new(p.x + 4.0e5, p.y - 6.0e6, p.z + 300.0))
            .collect();
        check(&far, 0.05, 4);
        // Fallback cases: eps not positive / not finite, coordinates too
        // large for the grid's margin.
        for eps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            check(&sheet[..300], eps, 1);
            check(&sheet[..300], eps, 3);
        }
        let huge: Vec<Point3<f64>> = sheet[..300].iter().map(|p| p * 1e12).collect();
        check(&huge, 1e10, 3);
    }

    #[test]
    fn a_million_identical_points_are_one_cluster() {
        let mut pts = vec![Point3::new(0.5, 0.5, 0.5); 1_000_000];
        pts.push(Point3::new(5.0, 5.0, 5.0));
        let c = cluster_points(&pts, 0.1, 10);
        assert_eq!(c.count, 1);
        assert!(c.core[..1_000_000].iter().all(|&b| b));
        assert_eq!(c.labels[1_000_000], NOISE);
        let comps = super::super::euclidean::components(&pts, 0.1);
        assert_eq!(comps.sizes, vec![1_000_000, 1]);
    }
}
