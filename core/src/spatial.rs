//! Spatial index: k-nearest-neighbour and radius queries over a point set.
//!
//! [`SpatialIndex`] wraps a [kiddo](https://docs.rs/kiddo) k-d tree so that
//! the rest of plantscan never depends on kiddo's (fast-changing) API. On top
//! of single queries it offers parallel batch helpers (rayon) for the
//! per-point neighbourhood work of the cleaning and segmentation stages, and
//! the nearest-neighbour spacing statistics ([`SpacingStats`]) that make
//! parameters scale-free: photogrammetry (SfM) clouds have arbitrary units,
//! so distances are best expressed as multiples of the median spacing.
//!
//! # Robustness
//!
//! * **Non-finite points** (NaN or infinite coordinates) and points with a
//!   coordinate of magnitude ≥ [`MAX_COORDINATE`] (whose squared distances
//!   would overflow) are *not indexed*: queries never return them, and the
//!   batch helpers give them an empty neighbourhood. They keep their index,
//!   so results always refer to positions in the slice given to
//!   [`SpatialIndex::new`].
//! * **Duplicate points**: exact duplicates are collapsed to one tree entry
//!   per distinct location and expanded again in results, so a cloud of a
//!   million identical points neither degrades the tree (one leaf with every
//!   point) nor makes queries quadratic.
//! * **Degenerate queries**: a non-finite query point, `k = 0` or a negative /
//!   NaN radius give an empty result (never a panic); `k` larger than the
//!   number of indexed points returns them all.
//!
//! Distances are Euclidean (not squared), in model units. Results are
//! deterministic: k-nearest results are sorted by `(distance, index)`; radius
//! results are unsorted unless stated otherwise.

use std::num::NonZero;
use std::sync::atomic::{AtomicU32, Ordering};

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;
use rayon::prelude::*;

/// Points with a coordinate of at least this magnitude are not indexed
/// (their squared distances would overflow `f64`).
pub const MAX_COORDINATE: f64 = 1e150;

/// Number of distinct locations processed per rayon task in batch helpers.
const CHUNK: usize = 512;

/// Smallest number of distinct locations for which batch helpers use the
/// uniform grid.
const GRID_MIN: usize = 20_000;

/// Largest mean number of candidates per query for which the grid beats
/// the tree.
const GRID_MAX_CANDIDATES: f64 = 600.0;

type Tree = ImmutableKdTree<f64, 3>;
type Metric = SquaredEuclidean<f64>;

/// One query result: a point of the indexed set and its distance to the query.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Neighbor {
    /// Index of the point in the slice given to [`SpatialIndex::new`].
    pub index: usize,
    /// Euclidean distance to the query point, in model units.
    pub distance: f64,
}

/// The k nearest neighbours of every point, stored flat (see
/// [`SpatialIndex::knn_all`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KnnTable {
    /// The `k` that was asked for (rows may be shorter, see [`KnnTable::get`]).
    pub k: usize,
    /// Row `i` is `neighbors[offsets[i]..offsets[i + 1]]`; `len() + 1` entries.
    pub offsets: Vec<usize>,
    /// All rows, concatenated; each row sorted by `(distance, index)`.
    pub neighbors: Vec<Neighbor>,
}

impl KnnTable {
    /// Number of rows (= number of points given to the index).
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbours of point `i`, nearest first. Shorter than `k` only when
    /// fewer than `k` other points are indexed, and empty for points that
    /// are not indexed. Panics if `i >= len()`.
    pub fn get(&self, i: usize) -> &[Neighbor] {
        &self.neighbors[self.offsets[i]..self.offsets[i + 1]]
    }
}

/// Distribution of nearest-neighbour distances (to the nearest *distinct*
/// location, so exact duplicates do not drag it to zero), in model units.
///
/// All fields are 0 when fewer than two distinct locations are indexed
/// (`count` is then 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SpacingStats {
    /// Number of distinct locations the statistics are computed over.
    pub count: usize,
    /// Smallest nearest-neighbour distance.
    pub min: f64,
    /// 5th percentile.
    pub p05: f64,
    /// 25th percentile.
    pub p25: f64,
    /// Median: the reference length for scale-free ("auto") parameters.
    pub median: f64,
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest nearest-neighbour distance.
    pub max: f64,
}

impl SpacingStats {
    /// Statistics of a list of distances (NaN values are ignored).
    pub fn from_distances(mut d: Vec<f64>) -> SpacingStats {
        d.retain(|x| !x.is_nan());
        if d.is_empty() {
            return SpacingStats::default();
        }
        d.sort_unstable_by(f64::total_cmp);
        let n = d.len();
        let q = |p: f64| {
            // Linear interpolation between closest ranks.
            let pos = p * (n - 1) as f64;
            let lo = pos.floor() as usize;
            let hi = pos.ceil() as usize;
            let t = pos - lo as f64;
            d[lo] * (1.0 - t) + d[hi] * t
        };
        let mean = d.iter().sum::<f64>() / n as f64;
        let var = d.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        SpacingStats {
            count: n,
            min: d[0],
            p05: q(0.05),
            p25: q(0.25),
            median: q(0.5),
            mean,
            std: var.sqrt(),
            p75: q(0.75),
            p95: q(0.95),
            max: d[n - 1],
        }
    }
}

/// Connected components of a radius graph (see [`SpatialIndex::components`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Components {
    /// Component of every input point, `0..sizes.len()`, numbered by
    /// decreasing size (ties by smallest member index); [`Components::NONE`]
    /// for points that are masked out or not indexed.
    pub labels: Vec<u32>,
    /// Number of points in each component, decreasing.
    pub sizes: Vec<usize>,
}

impl Components {
    /// Label of points that belong to no component.
    pub const NONE: u32 = u32::MAX;

    /// Number of components.
    pub fn count(&self) -> usize {
        self.sizes.len()
    }
}

/// A static k-d tree over a set of 3D points (see the [module docs](self)).
pub struct SpatialIndex {
    tree: Tree,
    /// Number of points given to `new` (indexed or not).
    n: usize,
    /// Distinct indexed locations, in Morton (Z-curve) order; tree item `u`
    /// is `unique[u]`.
    unique: Vec<[f64; 3]>,
    /// Original indices grouped by distinct location: the points at
    /// `unique[u]` are `orig[start[u]..start[u + 1]]` (ascending).
    orig: Vec<u32>,
    /// CSR offsets into `orig`, `unique.len() + 1` entries.
    start: Vec<u32>,
    /// Distinct location of every input point (`u32::MAX`: not indexed).
    loc: Vec<u32>,
    /// Number of indexed points (`orig.len()`).
    indexed: usize,
    /// Bounding box of the indexed points.
    lo: [f64; 3],
    hi: [f64; 3],
    /// Batch helpers use a uniform grid from this many distinct locations
    /// on (below it kiddo alone is as fast); tests lower it.
    grid_min: usize,
}

impl std::fmt::Debug for SpatialIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpatialIndex")
            .field("points", &self.n)
            .field("indexed", &self.indexed)
            .field("distinct", &self.unique.len())
            .finish()
    }
}

/// Spreads the low 21 bits of `x` to every third bit.
fn part1by2(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | (x << 32)) & 0x1f00000000ffff;
    x = (x | (x << 16)) & 0x1f0000ff0000ff;
    x = (x | (x << 8)) & 0x100f00f00f00f00f;
    x = (x | (x << 4)) & 0x10c30c30c30c30c3;
    x = (x | (x << 2)) & 0x1249249249249249;
    x
}

fn indexable(p: &Point3<f64>) -> bool {
    p.iter().all(|c| c.abs() < MAX_COORDINATE)
}

fn finite_query(q: &Point3<f64>) -> Option<[f64; 3]> {
    if q.iter().all(|c| c.is_finite()) {
        Some([q.x, q.y, q.z])
    } else {
        None
    }
}

fn neighbor_less(a: &Neighbor, b: &Neighbor) -> bool {
    a.distance
        .total_cmp(&b.distance)
        .then(a.index.cmp(&b.index))
        .is_lt()
}

/// Sorts by `(distance, index)`; insertion sort for the short, nearly sorted
/// lists kiddo returns.
fn sort_neighbors(v: &mut [Neighbor]) {
    if v.len() > 48 {
        v.sort_unstable_by(|a, b| {
            a.distance
                .total_cmp(&b.distance)
                .then(a.index.cmp(&b.index))
        });
        return;
    }
    for i in 1..v.len() {
        let x = v[i];
        let mut j = i;
        while j > 0 && neighbor_less(&x, &v[j - 1]) {
            v[j] = v[j - 1];
            j -= 1;
        }
        v[j] = x;
    }
}

impl SpatialIndex {
    /// Builds the index (parallel). Cost is `O(n log n)`: about 0.3 s for a
    /// million points on two cores.
    ///
    /// # Panics
    ///
    /// If `points.len() >= u32::MAX` (indices are stored as `u32`; that is
    /// a 100 GB cloud).
    pub fn new(points: &[Point3<f64>]) -> SpatialIndex {
        let n = points.len();
        assert!(
            n < u32::MAX as usize,
            "SpatialIndex supports fewer than 2^32 - 1 points"
        );
        // Bounding box of the indexable points.
        let (lo, hi) = bounds_where(points, indexable);
        let scale: [f64; 3] = std::array::from_fn(|k| {
            let s = ((1u64 << 21) - 1) as f64 / (hi[k] - lo[k]);
            if s.is_finite() && s > 0.0 {
                s
            } else {
                0.0
            }
        });
        // Morton key per indexable point; -0.0 normalised to 0.0 so equal
        // positions compare equal bitwise.
        let mut keyed: Vec<(u64, u32)> = points
            .par_iter()
            .enumerate()
            .filter(|(_, p)| indexable(p))
            .map(|(i, p)| {
                let mut key = 0u64;
                for k in 0..3 {
                    let q = ((p[k] - lo[k]) * scale[k]).clamp(0.0, ((1u64 << 21) - 1) as f64);
                    key |= part1by2(q as u64) << k;
                }
                (key, i as u32)
            })
            .collect();
        let norm = |i: u32| -> [f64; 3] {
            let p = &points[i as usize];
            [p.x + 0.0, p.y + 0.0, p.z + 0.0]
        };
        keyed.par_sort_unstable_by(|a, b| {
            a.0.cmp(&b.0).then_with(|| {
                let (p, q) = (norm(a.1), norm(b.1));
                p[0].total_cmp(&q[0])
                    .then(p[1].total_cmp(&q[1]))
                    .then(p[2].total_cmp(&q[2]))
                    .then(a.1.cmp(&b.1))
            })
        });
        let indexed = keyed.len();
        let mut unique = Vec::with_capacity(indexed);
        let mut start = Vec::with_capacity(indexed + 1);
        let mut orig = Vec::with_capacity(indexed);
        for (j, &(_, i)) in keyed.iter().enumerate() {
            let p = norm(i);
            if j == 0 || unique.last() != Some(&p) {
                unique.push(p);
                start.push(j as u32);
            }
            orig.push(i);
        }
        start.push(indexed as u32);
        drop(keyed);
        let mut loc = vec![u32::MAX; n];
        for u in 0..unique.len() {
            for &i in &orig[start[u] as usize..start[u + 1] as usize] {
                loc[i as usize] = u as u32;
            }
        }
        let tree = Tree::new_from_slice(&unique)
            .expect("fewer than 2^32 items always fit the kd-tree's u32 items");
        SpatialIndex {
            tree,
            n,
            unique,
            orig,
            start,
            loc,
            indexed,
            lo,
            hi,
            grid_min: GRID_MIN,
        }
    }

    /// Number of points given to [`SpatialIndex::new`] (indexed or not).
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when no point was given.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of indexed points (finite, with coordinates below
    /// [`MAX_COORDINATE`]).
    pub fn indexed_len(&self) -> usize {
        self.indexed
    }

    /// Number of distinct indexed locations (exact duplicates counted once).
    pub fn distinct_len(&self) -> usize {
        self.unique.len()
    }

    /// Whether point `i` is indexed. Panics if `i >= len()`.
    pub fn is_indexed(&self, i: usize) -> bool {
        self.loc[i] != u32::MAX
    }

    fn members(&self, u: usize) -> &[u32] {
        &self.orig[self.start[u] as usize..self.start[u + 1] as usize]
    }

    /// The nearest indexed point to `q`, or `None` when nothing is indexed or
    /// `q` is not finite. Among exact duplicates the smallest index is
    /// returned.
    pub fn nearest(&self, q: &Point3<f64>) -> Option<Neighbor> {
        let q = finite_query(q)?;
        if self.unique.is_empty() {
            return None;
        }
        let r = self.tree.query(&q).nearest_one::<Metric>().execute();
        let u = r.item as usize;
        Some(Neighbor {
            index: self.members(u)[0] as usize,
            distance: r.distance.sqrt(),
        })
    }

    /// The `k` nearest indexed points to `q`, sorted by `(distance, index)`.
    /// Fewer when fewer points are indexed; empty for `k = 0` or a
    /// non-finite `q`.
    pub fn knn(&self, q: &Point3<f64>, k: usize) -> Vec<Neighbor> {
        let mut out = Vec::with_capacity(k.min(self.indexed));
        self.knn_into(q, k, &mut out);
        out
    }

    /// [`SpatialIndex::knn`] into a caller-owned buffer (cleared first), for
    /// hot loops.
    pub fn knn_into(&self, q: &Point3<f64>, k: usize, out: &mut Vec<Neighbor>) {
        out.clear();
        let Some(q) = finite_query(q) else { return };
        let Some(kk) = NonZero::new(k.min(self.unique.len())) else {
            return;
        };
        let res = self.tree.query(&q).nearest_n::<Metric>(kk).execute();
        self.expand_knn(&res, k, out);
    }

    /// The `k` nearest *other* points of indexed point `i` (exact duplicates
    /// of `i` come first, at distance 0). Empty if `i` is not indexed.
    /// Panics if `i >= len()`. For every point use [`SpatialIndex::knn_all`]
    /// or [`SpatialIndex::map_knn`].
    pub fn neighbors_of(&self, i: usize, k: usize) -> Vec<Neighbor> {
        assert!(i < self.n, "point index out of range");
        let mut out = Vec::new();
        let u = self.loc[i];
        if u != u32::MAX {
            self.knn_of_group(u as usize, k, &mut out);
            if let Some(p) = out.iter().position(|n| n.index == i) {
                out.remove(p);
            }
            out.truncate(k);
        }
        out
    }

    /// Expands kiddo results over distinct locations into point results,
    /// keeping the first `k` by `(distance, index)`.
    fn expand_knn(
        &self,
        res: &[kiddo::QueryResultItem<(), u32, f64>],
        k: usize,
        out: &mut Vec<Neighbor>,
    ) {
        for r in res {
            let d = r.distance.sqrt();
            for &m in self.members(r.item as usize) {
                out.push(Neighbor {
                    index: m as usize,
                    distance: d,
                });
            }
        }
        sort_neighbors(out);
        out.truncate(k);
    }

    /// Neighbours of distinct location `u` (including its own members):
    /// the first `k + 1` points by `(distance, index)`.
    fn knn_of_group(&self, u: usize, k: usize, out: &mut Vec<Neighbor>) {
        out.clear();
        let want = k.saturating_add(1).min(self.unique.len());
        let Some(kk) = NonZero::new(want) else { return };
        let res = self
            .tree
            .query(&self.unique[u])
            .nearest_n::<Metric>(kk)
            .execute();
        self.expand_knn(&res, k.saturating_add(1), out);
    }

    /// Calls `f` for every indexed point within distance `r` of `q`
    /// (inclusive), in no particular order. Nothing for a non-finite `q` or
    /// a negative / NaN `r`.
    pub fn for_each_within<F: FnMut(Neighbor)>(&self, q: &Point3<f64>, r: f64, mut f: F) {
        let Some(q) = finite_query(q) else { return };
        if r.is_nan() || r < 0.0 || self.unique.is_empty() {
            return;
        }
        self.tree
            .query(&q)
            .within::<Metric>(r * r)
            .unsorted()
            .visit(|res| {
                let d = res.distance.sqrt();
                for &m in self.members(res.item as usize) {
                    f(Neighbor {
                        index: m as usize,
                        distance: d,
                    });
                }
            });
    }

    /// Every indexed point within distance `r` of `q` (inclusive),
    /// **unsorted**. See [`SpatialIndex::radius_sorted`].
    pub fn radius(&self, q: &Point3<f64>, r: f64) -> Vec<Neighbor> {
        let mut out = Vec::new();
        self.radius_into(q, r, &mut out);
        out
    }

    /// [`SpatialIndex::radius`] sorted by `(distance, index)`.
    pub fn radius_sorted(&self, q: &Point3<f64>, r: f64) -> Vec<Neighbor> {
        let mut out = self.radius(q, r);
        sort_neighbors(&mut out);
        out
    }

    /// [`SpatialIndex::radius`] into a caller-owned buffer (cleared first).
    pub fn radius_into(&self, q: &Point3<f64>, r: f64, out: &mut Vec<Neighbor>) {
        out.clear();
        self.for_each_within(q, r, |n| out.push(n));
    }

    /// Number of indexed points within distance `r` of `q` (inclusive).
    pub fn radius_count(&self, q: &Point3<f64>, r: f64) -> usize {
        let Some(q) = finite_query(q) else { return 0 };
        if r.is_nan() || r < 0.0 || self.unique.is_empty() {
            return 0;
        }
        let mut c = 0usize;
        self.tree
            .query(&q)
            .within::<Metric>(r * r)
            .unsorted()
            .visit(|res| c += self.members(res.item as usize).len());
        c
    }

    /// Runs `per_group(u, candidates, scratch, group_buffer) -> G` for every
    /// distinct location in parallel and scatters the per-point results
    /// `per_point(g, group_buffer, i, point_buffer)` back to input order;
    /// non-indexed points get `missing(i)`.
    ///
    /// Without a grid, locations are visited in Morton order (neighbouring
    /// queries share cache) and `candidates` is empty. With a grid, they are
    /// visited cell by cell and `candidates` holds every location of the
    /// cell's 3 × 3 × 3 block: all locations within `grid.cell`.
    fn par_map_groups<G, T, FG, FP, FM>(
        &self,
        grid: Option<&Grid>,
        per_group: FG,
        per_point: FP,
        missing: FM,
    ) -> Vec<T>
    where
        G: Send,
        T: Send,
        FG: Fn(usize, &[(u32, [f64; 3])], &mut Vec<(f64, u32)>, &mut Vec<Neighbor>) -> G + Sync,
        FP: Fn(&G, &[Neighbor], usize, &mut Vec<Neighbor>) -> T + Sync,
        FM: Fn(usize) -> T + Sync,
    {
        let run = |ids: &mut dyn Iterator<Item = (usize, &[(u32, [f64; 3])])>,
                   scratch: &mut Vec<(f64, u32)>,
                   out: &mut Vec<(u32, T)>| {
            let mut buf = Vec::new();
            let mut group = Vec::new();
            for (u, cands) in ids {
                group.clear();
                let g = per_group(u, cands, scratch, &mut group);
                for &m in self.members(u) {
                    out.push((m, per_point(&g, &group, m as usize, &mut buf)));
                }
            }
        };
        let chunks: Vec<Vec<(u32, T)>> = match grid {
            None => {
                let nu = self.unique.len();
                (0..nu.div_ceil(CHUNK))
                    .into_par_iter()
                    .map(|c| {
                        let lo = c * CHUNK;
                        let hi = (lo + CHUNK).min(nu);
                        let mut out =
                            Vec::with_capacity(self.start[hi] as usize - self.start[lo] as usize);
                        let mut scratch = Vec::new();
                        run(&mut (lo..hi).map(|u| (u, &[][..])), &mut scratch, &mut out);
                        out
                    })
                    .collect()
            }
            Some(grid) => {
                let ranges = grid.task_ranges(CHUNK);
                ranges
                    .into_par_iter()
                    .map(|(c0, c1)| {
                        let mut out = Vec::new();
                        let mut scratch = Vec::new();
                        let mut cands = Vec::new();
                        for c in c0..c1 {
                            grid.block(c, &self.unique, &mut cands);
                            let ids = grid.members(c);
                            run(
                                &mut ids.iter().map(|&u| (u as usize, &cands[..])),
                                &mut scratch,
                                &mut out,
                            );
                        }
                        out
                    })
                    .collect()
            }
        };
        let mut slots: Vec<Option<T>> = Vec::with_capacity(self.n);
        slots.resize_with(self.n, || None);
        for chunk in chunks {
            for (i, t) in chunk {
                slots[i as usize] = Some(t);
            }
        }
        slots
            .into_par_iter()
            .enumerate()
            .map(|(i, s)| s.unwrap_or_else(|| missing(i)))
            .collect()
    }

    /// A grid of cell `cell` over the distinct locations, when there are
    /// enough of them and the grid would hold few candidates per query.
    fn grid(&self, cell: f64) -> Option<Grid> {
        if self.unique.len() < self.grid_min.max(2) {
            return None;
        }
        let g = Grid::new(&self.unique, self.lo, self.hi, cell)?;
        (g.mean_candidates() <= GRID_MAX_CANDIDATES).then_some(g)
    }

    /// A grid for k-nearest queries: cells of 1.3 × the median distance to
    /// the `k + 1`-th nearest location (estimated on a sample), so that most
    /// queries are answered exactly from their block.
    fn knn_grid(&self, k: usize) -> Option<Grid> {
        let nu = self.unique.len();
        if nu < self.grid_min.max(2) {
            return None;
        }
        let want = NonZero::new((k + 1).min(nu))?;
        let m = 256.min(nu);
        let mut d: Vec<f64> = (0..m)
            .into_par_iter()
            .map(|s| {
                let u = s * nu / m;
                let res = self
                    .tree
                    .query(&self.unique[u])
                    .nearest_n::<Metric>(want)
                    .execute();
                res.last().map_or(0.0, |r| r.distance.sqrt())
            })
            .collect();
        let mid = d.len() / 2;
        let median = *d.select_nth_unstable_by(mid, f64::total_cmp).1;
        if median.is_nan() || median <= 0.0 {
            return None;
        }
        self.grid(1.3 * median)
    }

    /// Fills `group` with the `k + 1` nearest points of location `u` (its own
    /// members included), from the grid block `cands` when that provably
    /// gives the exact answer, else from the tree.
    fn knn_of_group_grid(
        &self,
        u: usize,
        k: usize,
        cands: &[(u32, [f64; 3])],
        cell: f64,
        scratch: &mut Vec<(f64, u32)>,
        group: &mut Vec<Neighbor>,
    ) {
        group.clear();
        let want = k.saturating_add(1).min(self.unique.len());
        if want == 0 {
            return;
        }
        if cands.len() >= want {
            // Every location within `cell` of `u` is in the block; keep only
            // those. When at least `want` remain, the `want` nearest of them
            // are the exact answer.
            let q = self.unique[u];
            let c2 = cell * cell;
            scratch.clear();
            scratch.extend(cands.iter().filter_map(|&(v, p)| {
                let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                (d2 <= c2).then_some((d2, v))
            }));
            if scratch.len() >= want {
                let cmp = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
                if scratch.len() > want {
                    scratch.select_nth_unstable_by(want - 1, cmp);
                }
                for &(d2, v) in &scratch[..want] {
                    let d = d2.sqrt();
                    for &m in self.members(v as usize) {
                        group.push(Neighbor {
                            index: m as usize,
                            distance: d,
                        });
                    }
                }
                sort_neighbors(group);
                group.truncate(k.saturating_add(1));
                return;
            }
        }
        self.knn_of_group(u, k, group);
    }

    /// Parallel map over the k nearest *other* points of every input point:
    /// returns `f(i, neighbours_of_i)` for every `i` in input order.
    /// Neighbours are sorted by `(distance, index)`; exact duplicates of `i`
    /// come first at distance 0; the slice is empty for points that are not
    /// indexed and shorter than `k` when fewer than `k + 1` points are
    /// indexed. This is the allocation-free hot path (one buffer per task).
    pub fn map_knn<T, F>(&self, k: usize, f: F) -> Vec<T>
    where
        T: Send,
        F: Fn(usize, &[Neighbor]) -> T + Sync,
    {
        let grid = if k == 0 { None } else { self.knn_grid(k) };
        let cell = grid.as_ref().map_or(0.0, |g| g.cell);
        self.par_map_groups(
            grid.as_ref(),
            |u, cands, scratch, group| self.knn_of_group_grid(u, k, cands, cell, scratch, group),
            |_, g, i, buf| {
                buf.clear();
                buf.extend(g.iter().filter(|n| n.index != i).take(k));
                f(i, buf)
            },
            |i| f(i, &[]),
        )
    }

    /// The k nearest other points of every input point (see
    /// [`SpatialIndex::map_knn`] for the conventions). Memory is
    /// `16 · k · n` bytes; prefer [`SpatialIndex::map_knn`] when only a
    /// summary per point is needed.
    pub fn knn_all(&self, k: usize) -> KnnTable {
        let rows: Vec<Vec<Neighbor>> = self.map_knn(k, |_, nb| nb.to_vec());
        let mut offsets = Vec::with_capacity(rows.len() + 1);
        offsets.push(0);
        let mut neighbors = Vec::with_capacity(rows.iter().map(Vec::len).sum());
        for r in rows {
            neighbors.extend_from_slice(&r);
            offsets.push(neighbors.len());
        }
        KnnTable {
            k,
            offsets,
            neighbors,
        }
    }

    /// Parallel map over the points within distance `r` (inclusive) of every
    /// input point, excluding the point itself: returns `f(i, neighbours)`
    /// in input order. Neighbours are **unsorted**; empty for non-indexed
    /// points or an invalid `r`.
    pub fn map_radius<T, F>(&self, r: f64, f: F) -> Vec<T>
    where
        T: Send,
        F: Fn(usize, &[Neighbor]) -> T + Sync,
    {
        let valid = r >= 0.0 && r.is_finite();
        let grid = if valid { self.grid(r) } else { None };
        self.par_map_groups(
            grid.as_ref(),
            |u, cands, _, v| {
                if !valid {
                    return;
                }
                let mut push = |w: usize, d2: f64| {
                    let d = d2.sqrt();
                    for &m in self.members(w) {
                        v.push(Neighbor {
                            index: m as usize,
                            distance: d,
                        });
                    }
                };
                if cands.is_empty() {
                    self.tree
                        .query(&self.unique[u])
                        .within::<Metric>(r * r)
                        .unsorted()
                        .visit(|res| push(res.item as usize, res.distance));
                } else {
                    let q = self.unique[u];
                    for &(w, p) in cands {
                        let d2 =
                            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                        if d2 <= r * r {
                            push(w as usize, d2);
                        }
                    }
                }
            },
            |_, g, i, buf| {
                buf.clear();
                buf.extend(g.iter().filter(|n| n.index != i));
                f(i, buf)
            },
            |i| f(i, &[]),
        )
    }

    /// Number of other points within distance `r` (inclusive) of every input
    /// point, in input order (0 for non-indexed points).
    pub fn radius_count_all(&self, r: f64) -> Vec<usize> {
        let valid = r >= 0.0 && r.is_finite();
        let grid = if valid { self.grid(r) } else { None };
        self.par_map_groups(
            grid.as_ref(),
            |u, cands, _, _| {
                let mut c = 0usize;
                if !valid {
                    return c;
                }
                if cands.is_empty() {
                    self.tree
                        .query(&self.unique[u])
                        .within::<Metric>(r * r)
                        .unsorted()
                        .visit(|res| c += self.members(res.item as usize).len());
                } else {
                    let q = self.unique[u];
                    for &(w, p) in cands {
                        let d2 =
                            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                        if d2 <= r * r {
                            c += self.members(w as usize).len();
                        }
                    }
                }
                c
            },
            |&c, _, _, _| c.saturating_sub(1),
            |_| 0,
        )
    }

    /// Distance from every distinct location to the nearest other distinct
    /// location, for a deterministic subset of at most `max_samples`
    /// locations (evenly strided through the Morton order, so the sample
    /// covers the whole cloud). Empty when fewer than two distinct locations.
    pub fn nearest_distinct_distances(&self, max_samples: usize) -> Vec<f64> {
        let nu = self.unique.len();
        if nu < 2 || max_samples == 0 {
            return Vec::new();
        }
        let m = max_samples.min(nu);
        let two = NonZero::new(2).expect("2 is non-zero");
        (0..m)
            .into_par_iter()
            .with_min_len(256)
            .map(|s| {
                let u = (s as u128 * nu as u128 / m as u128) as usize;
                let res = self
                    .tree
                    .query(&self.unique[u])
                    .nearest_n::<Metric>(two)
                    .execute();
                // The location itself is at distance 0; any other is > 0.
                res.iter()
                    .map(|r| r.distance)
                    .filter(|&d| d > 0.0)
                    .fold(f64::INFINITY, f64::min)
                    .sqrt()
            })
            .collect()
    }

    /// Nearest-neighbour spacing statistics over every distinct location
    /// (parallel; ~0.2 s per million points on two cores).
    pub fn spacing_stats(&self) -> SpacingStats {
        SpacingStats::from_distances(self.nearest_distinct_distances(usize::MAX))
    }

    /// [`SpatialIndex::spacing_stats`] on an evenly strided deterministic
    /// sample of at most `max_samples` distinct locations: with 20 000
    /// samples the median is within about 1 % of the exact one, at a tiny
    /// fraction of the cost.
    pub fn spacing_stats_sampled(&self, max_samples: usize) -> SpacingStats {
        SpacingStats::from_distances(self.nearest_distinct_distances(max_samples))
    }

    /// Mean nearest-neighbour distance over every distinct location (0 when
    /// fewer than two).
    pub fn mean_spacing(&self) -> f64 {
        self.spacing_stats().mean
    }

    /// Connected components of the graph linking indexed points closer than
    /// `r` (inclusive). Parallel (lock-free union–find).
    pub fn components(&self, r: f64) -> Components {
        self.components_impl(r, None)
    }

    /// [`SpatialIndex::components`] of the sub-graph induced by the points
    /// with `mask[i] == true`; other points get [`Components::NONE`].
    /// Panics if `mask.len() != len()`.
    pub fn components_masked(&self, r: f64, mask: &[bool]) -> Components {
        assert_eq!(mask.len(), self.n, "mask length must equal point count");
        self.components_impl(r, Some(mask))
    }

    fn components_impl(&self, r: f64, mask: Option<&[bool]>) -> Components {
        let nu = self.unique.len();
        // A distinct location is active when any of its points is; exact
        // duplicates are trivially connected.
        let active: Vec<bool> = (0..nu)
            .into_par_iter()
            .map(|u| match mask {
                None => true,
                Some(m) => self.members(u).iter().any(|&i| m[i as usize]),
            })
            .collect();
        let parent: Vec<AtomicU32> = (0..nu as u32).map(AtomicU32::new).collect();
        let grid = if r >= 0.0 && r.is_finite() {
            self.grid(r)
        } else {
            None
        };
        if let Some(grid) = &grid {
            // Every adjacent pair lies in one cell or in two neighbouring
            // cells: visit each cell with itself and its 13 "forward"
            // neighbours, so every cell pair is examined exactly once and
            // no candidate list is built.
            let r2 = r * r;
            let unique = &self.unique;
            let link = |a: &[u32], b: Option<&[u32]>| {
                for (k, &u) in a.iter().enumerate() {
                    if !active[u as usize] {
                        continue;
                    }
                    let q = unique[u as usize];
                    let others = match b {
                        Some(b) => b,
                        None => &a[k + 1..],
                    };
                    for &v in others {
                        let p = unique[v as usize];
                        let d2 =
                            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2);
                        if d2 <= r2 && active[v as usize] {
                            uf_union(&parent, u, v);
                        }
                    }
                }
            };
            grid.task_ranges(CHUNK)
                .into_par_iter()
                .for_each(|(c0, c1)| {
                    for c in c0..c1 {
                        let mc = grid.members(c);
                        link(mc, None);
                        grid.for_each_forward_cell(c, |cc| link(mc, Some(grid.members(cc))));
                    }
                });
        } else if r >= 0.0 {
            let r2 = r * r;
            (0..nu).into_par_iter().with_min_len(CHUNK).for_each(|u| {
                if !active[u] {
                    return;
                }
                self.tree
                    .query(&self.unique[u])
                    .within::<Metric>(r2)
                    .unsorted()
                    .visit(|res| {
                        let v = res.item as usize;
                        if v > u && active[v] {
                            uf_union(&parent, u as u32, v as u32);
                        }
                    });
            });
        }
        // Root of every active location, then component sizes in points.
        let roots: Vec<u32> = (0..nu)
            .into_par_iter()
            .map(|u| {
                if active[u] {
                    uf_find(&parent, u as u32)
                } else {
                    Components::NONE
                }
            })
            .collect();
        let mut size = vec![0usize; nu];
        let mut first = vec![u32::MAX; nu];
        for (u, &root) in roots.iter().enumerate() {
            if root == Components::NONE {
                continue;
            }
            for &i in self.members(u) {
                if mask.is_none_or(|m| m[i as usize]) {
                    size[root as usize] += 1;
                    first[root as usize] = first[root as usize].min(i);
                }
            }
        }
        let mut comps: Vec<u32> = (0..nu as u32).filter(|&u| size[u as usize] > 0).collect();
        comps.sort_unstable_by(|&a, &b| {
            size[b as usize]
                .cmp(&size[a as usize])
                .then(first[a as usize].cmp(&first[b as usize]))
        });
        let mut relabel = vec![Components::NONE; nu];
        for (c, &root) in comps.iter().enumerate() {
            relabel[root as usize] = c as u32;
        }
        let mut labels = vec![Components::NONE; self.n];
        for (u, &root) in roots.iter().enumerate() {
            if root == Components::NONE {
                continue;
            }
            for &i in self.members(u) {
                if mask.is_none_or(|m| m[i as usize]) {
                    labels[i as usize] = relabel[root as usize];
                }
            }
        }
        Components {
            labels,
            sizes: comps.iter().map(|&c| size[c as usize]).collect(),
        }
    }
}

/// A fast, non-cryptographic hasher for grid cell keys.
#[derive(Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// Distinct locations bucketed in a uniform grid of cubes of side `cell`:
/// every location within `cell` of a point of a cell lies in that cell's
/// 3 × 3 × 3 block. Cells are stored in Morton order.
struct Grid {
    cell: f64,
    /// Cell coordinates (offset by one so that neighbours never underflow).
    coords: Vec<[u32; 3]>,
    /// CSR offsets into `ids`, one more than cells.
    start: Vec<u32>,
    /// Location ids grouped by cell.
    ids: Vec<u32>,
    /// Morton key of cell coordinates → cell number.
    lookup: std::collections::HashMap<u64, u32, std::hash::BuildHasherDefault<CellHasher>>,
}

fn morton3(c: [u32; 3]) -> u64 {
    part1by2(c[0] as u64) | (part1by2(c[1] as u64) << 1) | (part1by2(c[2] as u64) << 2)
}

impl Grid {
    /// `None` when `cell` is not positive or the grid would need more than
    /// 2^20 cells along an axis.
    fn new(unique: &[[f64; 3]], lo: [f64; 3], hi: [f64; 3], cell: f64) -> Option<Grid> {
        if !(cell > 0.0 && cell.is_finite()) {
            return None;
        }
        let too_many = |k: usize| {
            let c = (hi[k] - lo[k]) / cell;
            c.is_nan() || c >= (1u64 << 20) as f64
        };
        if (0..3).any(too_many) {
            return None;
        }
        let coord = |p: &[f64; 3]| -> [u32; 3] {
            std::array::from_fn(|k| ((p[k] - lo[k]) / cell).floor().max(0.0) as u32 + 1)
        };
        let mut keyed: Vec<(u64, u32)> = unique
            .par_iter()
            .enumerate()
            .map(|(u, p)| (morton3(coord(p)), u as u32))
            .collect();
        keyed.par_sort_unstable();
        let mut coords = Vec::new();
        let mut start = Vec::new();
        let mut lookup = std::collections::HashMap::default();
        for (j, &(key, u)) in keyed.iter().enumerate() {
            if j == 0 || keyed[j - 1].0 != key {
                lookup.insert(key, coords.len() as u32);
                coords.push(coord(&unique[u as usize]));
                start.push(j as u32);
            }
        }
        start.push(keyed.len() as u32);
        let ids = keyed.into_iter().map(|(_, u)| u).collect();
        Some(Grid {
            cell,
            coords,
            start,
            ids,
            lookup,
        })
    }

    fn cells(&self) -> usize {
        self.coords.len()
    }

    fn members(&self, c: usize) -> &[u32] {
        &self.ids[self.start[c] as usize..self.start[c + 1] as usize]
    }

    /// Cell numbers of the (up to 27) occupied cells of `c`'s block.
    fn for_each_block_cell(&self, c: usize, mut f: impl FnMut(usize)) {
        let [x, y, z] = self.coords[c];
        for dz in 0..3 {
            for dy in 0..3 {
                for dx in 0..3 {
                    let key = morton3([x + dx - 1, y + dy - 1, z + dz - 1]);
                    if let Some(&cc) = self.lookup.get(&key) {
                        f(cc as usize);
                    }
                }
            }
        }
    }

    /// Cell numbers of the occupied cells among the 13 neighbours of `c`
    /// that come after it in (z, y, x) lexicographic offset order: over all
    /// cells, every pair of neighbouring cells is visited exactly once.
    fn for_each_forward_cell(&self, c: usize, mut f: impl FnMut(usize)) {
        let [x, y, z] = self.coords[c];
        for dz in 0..3u32 {
            for dy in 0..3u32 {
                for dx in 0..3u32 {
                    if (dz, dy, dx) <= (1, 1, 1) {
                        continue;
                    }
                    let key = morton3([x + dx - 1, y + dy - 1, z + dz - 1]);
                    if let Some(&cc) = self.lookup.get(&key) {
                        f(cc as usize);
                    }
                }
            }
        }
    }

    /// Every location (id and position) of `c`'s block, into `out`.
    fn block(&self, c: usize, unique: &[[f64; 3]], out: &mut Vec<(u32, [f64; 3])>) {
        out.clear();
        self.for_each_block_cell(c, |cc| {
            out.extend(self.members(cc).iter().map(|&u| (u, unique[u as usize])));
        });
    }

    /// Mean block size seen by a location, estimated on about 500 cells.
    fn mean_candidates(&self) -> f64 {
        let step = (self.cells() / 500).max(1);
        let (mut num, mut den) = (0.0, 0.0);
        for c in (0..self.cells()).step_by(step) {
            let mut b = 0usize;
            self.for_each_block_cell(c, |cc| b += self.members(cc).len());
            let m = self.members(c).len() as f64;
            num += m * b as f64;
            den += m;
        }
        if den > 0.0 {
            num / den
        } else {
            0.0
        }
    }

    /// Consecutive cell ranges holding about `per_task` locations each.
    fn task_ranges(&self, per_task: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut c0 = 0;
        for c in 0..self.cells() {
            if (self.start[c + 1] - self.start[c0]) as usize >= per_task {
                out.push((c0, c + 1));
                c0 = c + 1;
            }
        }
        if c0 < self.cells() {
            out.push((c0, self.cells()));
        }
        out
    }
}

/// Lock-free find with path halving. Parents always point to smaller
/// indices, so the forest stays acyclic under concurrent updates.
pub(crate) fn uf_find(parent: &[AtomicU32], mut x: u32) -> u32 {
    loop {
        let p = parent[x as usize].load(Ordering::Relaxed);
        if p == x {
            return x;
        }
        let g = parent[p as usize].load(Ordering::Relaxed);
        if g != p {
            let _ = parent[x as usize].compare_exchange_weak(
                p,
                g,
                Ordering::Relaxed,
                Ordering::Relaxed,
            );
        }
        x = p;
    }
}

/// Lock-free union: links the larger root under the smaller one.
pub(crate) fn uf_union(parent: &[AtomicU32], a: u32, b: u32) {
    let (mut a, mut b) = (a, b);
    loop {
        a = uf_find(parent, a);
        b = uf_find(parent, b);
        if a == b {
            return;
        }
        let (hi, lo) = if a > b { (a, b) } else { (b, a) };
        if parent[hi as usize]
            .compare_exchange(hi, lo, Ordering::AcqRel, Ordering::Relaxed)
            .is_ok()
        {
            return;
        }
    }
}

/// Axis-aligned bounds (`lo`, `hi`) of the points passing `keep`, in
/// parallel; `lo > hi` (infinite) when none does.
pub(crate) fn bounds_where(
    points: &[Point3<f64>],
    keep: impl Fn(&Point3<f64>) -> bool + Sync,
) -> ([f64; 3], [f64; 3]) {
    points
        .par_iter()
        .filter(|p| keep(p))
        .fold(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(mut lo, mut hi), p| {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
                (lo, hi)
            },
        )
        .reduce(
            || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(a, b), (c, d)| {
                (
                    std::array::from_fn(|k| a[k].min(c[k])),
                    std::array::from_fn(|k| b[k].max(d[k])),
                )
            },
        )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute(points: &[Point3<f64>], q: &Point3<f64>) -> Vec<Neighbor> {
        let mut v: Vec<Neighbor> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| indexable(p))
            .map(|(i, p)| Neighbor {
                index: i,
                distance: (p - q).norm(),
            })
            .collect();
        sort_neighbors(&mut v);
        v
    }

    fn uniform(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| Point3::new(rng.random(), rng.random(), rng.random()))
            .collect()
    }

    /// Named test clouds: uniform, clustered, duplicates, line, plane, grid.
    fn clouds() -> Vec<(&'static str, Vec<Point3<f64>>)> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut out = vec![("uniform", uniform(&mut rng, 2000))];
        let centres = uniform(&mut rng, 5);
        let clustered = (0..2000)
            .map(|i| {
                let c = centres[i % 5];
                c + nalgebra::Vector3::new(
                    rng.random::<f64>() * 0.01,
                    rng.random::<f64>() * 0.01,
                    rng.random::<f64>() * 0.01,
                )
            })
            .collect();
        out.push(("clustered", clustered));
        let base = uniform(&mut rng, 300);
        let mut dups: Vec<_> = (0..1500).map(|i| base[i % 300]).collect();
        dups.extend(std::iter::repeat_n(Point3::new(0.5, 0.5, 0.5), 500));
        out.push(("duplicates", dups));
        out.push((
            "line",
            (0..1000)
                .map(|_| Point3::new(rng.random::<f64>() * 10.0, 2.0, 3.0))
                .collect(),
        ));
        out.push((
            "plane",
            (0..1500)
                .map(|_| Point3::new(rng.random(), rng.random(), -1.0))
                .collect(),
        ));
        let mut grid = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                for k in 0..12 {
                    grid.push(Point3::new(i as f64, j as f64 * 0.5, k as f64 * 2.0));
                }
            }
        }
        out.push(("grid", grid));
        out.push(("identical", vec![Point3::new(1.0, -2.0, 3.0); 3000]));
        let mut with_nan = uniform(&mut rng, 500);
        with_nan[3] = Point3::new(f64::NAN, 0.0, 0.0);
        with_nan[10] = Point3::new(0.0, f64::INFINITY, 0.0);
        with_nan[20] = Point3::new(0.0, 0.0, 1e200);
        out.push(("non-finite", with_nan));
        out.push(("single", vec![Point3::new(0.0, 0.0, 0.0)]));
        out.push(("empty", vec![]));
        out
    }

    fn queries(rng: &mut ChaCha8Rng, points: &[Point3<f64>]) -> Vec<Point3<f64>> {
        let mut q = uniform(rng, 20);
        q.extend(points.iter().step_by(97).copied().filter(indexable));
        q.push(Point3::new(100.0, -50.0, 3.0));
        q
    }

    /// Distances must agree exactly in rank; indices may differ only among
    /// (near-)ties.
    fn assert_same_knn(got: &[Neighbor], want: &[Neighbor], what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: length");
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g.distance - w.distance).abs() <= 1e-12 * (1.0 + w.distance),
                "{what}: {g:?} vs {w:?}"
            );
        }
        for w in got.windows(2) {
            assert!(w[0].distance <= w[1].distance, "{what}: not sorted");
        }
    }

    #[test]
    fn knn_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for (name, pts) in clouds() {
            let idx = SpatialIndex::new(&pts);
            assert_eq!(idx.len(), pts.len());
            for q in queries(&mut rng, &pts) {
                let b = brute(&pts, &q);
                for k in [0, 1, 2, 5, 16, 40, 5000] {
                    let got = idx.knn(&q, k);
                    let want = &b[..k.min(b.len())];
                    assert_same_knn(&got, want, &format!("{name} k={k}"));
                }
                match idx.nearest(&q) {
                    None => assert!(b.is_empty(), "{name}: nearest missing"),
                    Some(n) => assert!((n.distance - b[0].distance).abs() < 1e-12),
                }
            }
        }
    }

    #[test]
    fn radius_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for (name, pts) in clouds() {
            let idx = SpatialIndex::new(&pts);
            for q in queries(&mut rng, &pts) {
                let b = brute(&pts, &q);
                for r in [0.0, 0.01, 0.05, 0.2, 1.0, 5.0] {
                    let mut got = idx.radius(&q, r);
                    assert_eq!(got.len(), idx.radius_count(&q, r), "{name}: count");
                    got.sort_by_key(|n| n.index);
                    // Points clearly inside must be found, clearly outside not.
                    let tol = 1e-9;
                    for n in &b {
                        let found = got.binary_search_by_key(&n.index, |g| g.index).is_ok();
                        if n.distance < r - tol {
                            assert!(found, "{name} r={r}: missed {n:?}");
                        } else if n.distance > r + tol {
                            assert!(!found, "{name} r={r}: spurious {n:?}");
                        }
                    }
                    let sorted = idx.radius_sorted(&q, r);
                    assert!(sorted.windows(2).all(|w| w[0].distance <= w[1].distance));
                }
            }
        }
    }

    #[test]
    fn batch_helpers_match_single_queries() {
        for ((name, pts), grid) in clouds()
            .into_iter()
            .flat_map(|c| [(c.clone(), false), (c, true)])
        {
            let mut idx = SpatialIndex::new(&pts);
            if grid {
                idx.grid_min = 0;
            }
            let k = 8;
            let table = idx.knn_all(k);
            assert_eq!(table.len(), pts.len());
            let counts = idx.radius_count_all(0.05);
            let radius_lists = idx.map_radius(0.05, |i, nb| {
                assert!(nb.iter().all(|n| n.index != i && n.distance <= 0.05));
                nb.len()
            });
            for (i, p) in pts.iter().enumerate() {
                if !indexable(p) {
                    assert!(table.get(i).is_empty());
                    assert_eq!(counts[i], 0);
                    continue;
                }
                let mut b = brute(&pts, p);
                b.retain(|n| n.index != i);
                let want = &b[..k.min(b.len())];
                assert_same_knn(table.get(i), want, &format!("{name} knn_all({i})"));
                assert!(table.get(i).iter().all(|n| n.index != i));
                assert_same_knn(&idx.neighbors_of(i, k), want, name);
                let within = b.iter().filter(|n| n.distance <= 0.05).count();
                assert_eq!(counts[i], within, "{name} radius_count_all({i})");
                assert_eq!(radius_lists[i], within);
            }
            for k in [1, 30] {
                let table = idx.knn_all(k);
                for (i, p) in pts.iter().enumerate().step_by(3) {
                    if indexable(p) {
                        let mut b = brute(&pts, p);
                        b.retain(|n| n.index != i);
                        let want = &b[..k.min(b.len())];
                        assert_same_knn(table.get(i), want, &format!("{name} k={k} ({i})"));
                    }
                }
            }
        }
    }

    #[test]
    fn degenerate_queries_do_not_panic() {
        let pts = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let idx = SpatialIndex::new(&pts);
        let nan = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(idx.knn(&nan, 3).is_empty());
        assert!(idx.nearest(&nan).is_none());
        assert!(idx.radius(&nan, 1.0).is_empty());
        assert_eq!(idx.radius_count(&pts[0], f64::NAN), 0);
        assert_eq!(idx.radius_count(&pts[0], -1.0), 0);
        assert_eq!(idx.knn(&pts[0], usize::MAX).len(), 2);
        assert_eq!(idx.radius_count_all(f64::NAN), vec![0, 0]);
        let empty = SpatialIndex::new(&[]);
        assert!(empty.is_empty());
        assert!(empty.knn(&pts[0], 3).is_empty());
        assert!(empty.nearest(&pts[0]).is_none());
        assert_eq!(empty.spacing_stats(), SpacingStats::default());
        assert_eq!(empty.components(1.0).count(), 0);
        assert!(empty.knn_all(4).is_empty());
    }

    #[test]
    fn many_identical_points_stay_fast() {
        // 200k copies of one point plus a few others: the per-location
        // grouping keeps every query cheap.
        let mut pts = vec![Point3::new(0.25, 0.25, 0.25); 200_000];
        pts.push(Point3::new(1.0, 1.0, 1.0));
        pts.push(Point3::new(1.0, 1.0, 2.0));
        let idx = SpatialIndex::new(&pts);
        assert_eq!(idx.distinct_len(), 3);
        let t = std::time::Instant::now();
        let d = idx.map_knn(4, |_, nb| nb.last().map_or(-1.0, |n| n.distance));
        assert!(t.elapsed().as_secs_f64() < 5.0);
        assert_eq!(d[0], 0.0);
        assert!((d[200_000] - 1.0).abs() < 1e-12 || d[200_000] > 1.0);
        let s = idx.spacing_stats();
        assert_eq!(s.count, 3);
        assert!((s.min - 1.0).abs() < 1e-12);
        let c = idx.components(0.1);
        assert_eq!(c.sizes, vec![200_000, 1, 1]);
    }

    #[test]
    fn spacing_of_a_regular_grid() {
        let mut pts = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                pts.push(Point3::new(i as f64 * 0.1, j as f64 * 0.1, 0.0));
            }
        }
        let idx = SpatialIndex::new(&pts);
        let s = idx.spacing_stats();
        assert_eq!(s.count, 900);
        assert!((s.median - 0.1).abs() < 1e-9);
        assert!((s.max - 0.1).abs() < 1e-9 && (s.min - 0.1).abs() < 1e-9);
        assert!(s.std < 1e-9);
        assert!((idx.mean_spacing() - 0.1).abs() < 1e-9);
        let sampled = idx.spacing_stats_sampled(100);
        assert_eq!(sampled.count, 100);
        assert!((sampled.median - 0.1).abs() < 1e-9);
    }

    #[test]
    fn components_match_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for ((name, pts), grid) in clouds()
            .into_iter()
            .flat_map(|c| [(c.clone(), false), (c, true)])
        {
            let mut idx = SpatialIndex::new(&pts);
            if grid {
                idx.grid_min = 0;
            }
            let r = 0.06;
            let mask: Vec<bool> = (0..pts.len()).map(|_| rng.random_bool(0.7)).collect();
            for m in [None, Some(&mask[..])] {
                let c = match m {
                    None => idx.components(r),
                    Some(m) => idx.components_masked(r, m),
                };
                // Brute-force union–find over all pairs.
                let n = pts.len();
                let on = |i: usize| indexable(&pts[i]) && m.is_none_or(|m| m[i]);
                let mut parent: Vec<usize> = (0..n).collect();
                fn find(p: &mut [usize], mut x: usize) -> usize {
                    while p[x] != x {
                        p[x] = p[p[x]];
                        x = p[x];
                    }
                    x
                }
                for i in 0..n {
                    for j in i + 1..n {
                        if on(i) && on(j) && (pts[i] - pts[j]).norm() <= r - 1e-12 {
                            let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                }
                let mut sizes = std::collections::HashMap::new();
                for i in (0..n).filter(|&i| on(i)) {
                    *sizes.entry(find(&mut parent, i)).or_insert(0usize) += 1;
                }
                let mut want: Vec<usize> = sizes.into_values().collect();
                want.sort_unstable_by(|a, b| b.cmp(a));
                assert_eq!(c.sizes, want, "{name}");
                for i in 0..n {
                    assert_eq!(c.labels[i] == Components::NONE, !on(i), "{name} {i}");
                    for j in (i + 1..n).step_by(7) {
                        if on(i) && on(j) {
                            let same = find(&mut parent, i) == find(&mut parent, j);
                            assert_eq!(c.labels[i] == c.labels[j], same, "{name} {i} {j}");
                        }
                    }
                }
            }
        }
    }

    fn arb_cloud() -> impl Strategy<Value = Vec<Point3<f64>>> {
        // Small integer lattice coordinates make ties and duplicates common.
        prop::collection::vec((-5i32..5, -5i32..5, -3i32..3), 0..120).prop_map(|v| {
            v.into_iter()
                .map(|(x, y, z)| Point3::new(x as f64 * 0.5, y as f64, z as f64 * 0.25))
                .collect()
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn prop_knn_invariants(pts in arb_cloud(), k in 0usize..20, qx in -3.0f64..3.0, qy in -6.0f64..6.0) {
            let idx = SpatialIndex::new(&pts);
            let q = Point3::new(qx, qy, 0.1);
            let got = idx.knn(&q, k);
            prop_assert_eq!(got.len(), k.min(pts.len()));
            prop_assert!(got.windows(2).all(|w| (w[0].distance, w[0].index) <= (w[1].distance, w[1].index)));
            let mut seen: Vec<usize> = got.iter().map(|n| n.index).collect();
            seen.sort_unstable();
            seen.dedup();
            prop_assert_eq!(seen.len(), got.len());
            for n in &got {
                prop_assert!((n.distance - (pts[n.index] - q).norm()).abs() < 1e-12);
            }
            let b = brute(&pts, &q);
            if let Some(last) = got.last() {
                // Nothing outside the result is strictly closer than its farthest.
                let closer = b.iter().filter(|n| n.distance < last.distance - 1e-12).count();
                prop_assert!(closer < got.len());
            }
        }

        #[test]
        fn prop_radius_invariants(pts in arb_cloud(), r in 0.0f64..3.0, qx in -3.0f64..3.0) {
            let idx = SpatialIndex::new(&pts);
            let q = Point3::new(qx, 0.3, 0.0);
            let got = idx.radius(&q, r);
            prop_assert_eq!(got.len(), idx.radius_count(&q, r));
            for n in &got {
                prop_assert!(n.distance <= r * (1.0 + 1e-12));
            }
            let want = pts.iter().filter(|p| (*p - q).norm() <= r * (1.0 - 1e-12)).count();
            prop_assert!(got.len() >= want);
        }

        #[test]
        fn prop_knn_all_excludes_self(pts in arb_cloud(), k in 1usize..10, grid in any::<bool>()) {
            let mut idx = SpatialIndex::new(&pts);
            if grid {
                idx.grid_min = 0;
            }
            let t = idx.knn_all(k);
            for i in 0..pts.len() {
                let row = t.get(i);
                prop_assert_eq!(row.len(), k.min(pts.len() - 1));
                prop_assert!(row.iter().all(|n| n.index != i));
            }
        }
    }
}
