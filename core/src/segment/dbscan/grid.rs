//! Exact DBSCAN and radius-graph components over a uniform grid built on
//! the points themselves (no k-d tree).
//!
//! * **Cells** are cubes of side `h` just above `eps`, sorted by (z, y, x);
//!   every point within `eps` of a point lies in its 3 × 3 × 3 block. A
//!   *row* is the run of cells with one (y, z); the rows are sorted by
//!   (z, y), so the block's rows of one `dz` are consecutive and move
//!   forward with the row (one pointer per `dz`, no hash lookup), and in
//!   each of the 9 rows the block is one contiguous window of cells that
//!   follows x with two pointers. A cell's candidates are therefore 9
//!   contiguous slices of the coordinate arrays (stored as separate x, y, z
//!   arrays), shared by all points of the cell.
//! * **Exact duplicates** are collapsed into one weighted location (as in
//!   [`crate::spatial::SpatialIndex`]), so a million identical points cost
//!   one test.
//! * **Core points**: neighbours (with weights, the point itself included)
//!   are counted window by window, own row first, stopping at `min_pts`.
//! * **Clusters and border points in one sweep**: lock-free union–find
//!   over core locations, each pair examined once (the forward half of the
//!   block), a candidate already linked under the current root skipped
//!   without a `find`; each non-core location records its nearest core
//!   location (ties: smaller point index), whose cluster it joins.
//!
//! Measured on a 1M-point tomato (eps = 2.6 × spacing, about 4 points per
//! cell): about 0.7 CPU-seconds in all, against about 2.3 for the k-d tree
//! implementation (`bench/README.md`). Cells of side `eps/√3` (every cell a
//! clique, Gunawan 2013) were tried first: at this density they hold 1.3
//! points, and the 5 × 5 × 5 blocks cost more than they save.
//!
//! Distances are compared exactly as in [`crate::spatial`] (squared
//! differences summed in x, y, z order, `d² ≤ eps²`); the cell side is
//! wide enough to cover the rounding of the cell coordinates (see
//! [`CellGrid::new`]), so the results are those of the k-d tree
//! implementation.

use std::sync::atomic::{AtomicU32, Ordering};

use nalgebra::Point3;
use rayon::prelude::*;

use crate::spatial::{uf_find, uf_union, Components, MAX_COORDINATE};

/// Relative widening of the cell side beyond `eps`.
const MARGIN: f64 = 1e-6;

/// Bits per row coordinate in a row key.
const BITS: u32 = 21;

/// Largest number of cells along y or z (coordinates are offset by 1 so
/// that neighbours never underflow).
const MAX_CELLS: f64 = ((1u64 << BITS) - 8) as f64;

/// Largest ratio of the coordinates' magnitude to `eps`: beyond it the
/// rounding of coordinates is no longer far below the margins.
const MAX_MAGNITUDE_RATIO: f64 = 1e8;

/// Cells along x have side `h / XK` and windows reach `XK` cells either
/// way. 1 (plain cubes) measured best; 2–4 (finer x cells, narrower
/// windows, fewer points sharing them) were 5–15 % slower.
const XK: u32 = 1;

/// Locations per parallel task (rows are grouped up to this size).
const TASK_LOCATIONS: usize = 2048;

/// `a < b`, false when either is NaN.
fn below(a: f64, b: f64) -> bool {
    a < b
}

/// Order-preserving map of a finite `f64` (with −0 normalised) to `u64`.
fn order_bits(x: f64) -> u64 {
    let b = (x + 0.0).to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | (1 << 63)
    }
}

/// One neighbouring row's window: locations `lo..hi` of a row ending at
/// `end`, and whether the row lies after the own row in (z, y) order.
#[derive(Clone, Copy, Default)]
struct Window {
    lo: u32,
    hi: u32,
    end: u32,
    forward: bool,
}

/// Distinct locations sorted by cell (see the [module docs](self)).
pub(crate) struct CellGrid {
    eps2: f64,
    /// Number of points given (indexable or not).
    n: usize,
    /// x cell (side `eps (1 + 10⁻⁶) / XK`) of every location.
    xc: Vec<u32>,
    /// Coordinates of the distinct locations, sorted by (row, x, y, z).
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    /// Points at location `u` are `orig[start[u]..start[u + 1]]`, ascending.
    start: Vec<u32>,
    orig: Vec<u32>,
    /// Locations of row `r` are `row_start[r]..row_start[r + 1]`.
    row_start: Vec<u32>,
    /// `(z << BITS) | y` of every row, ascending.
    row_key: Vec<u64>,
    /// Row ranges of the parallel tasks.
    tasks: Vec<(usize, usize)>,
}

/// Raw DBSCAN result of the sweep, in original point order.
pub(crate) struct GridClustering {
    pub labels: Vec<u32>,
    pub core: Vec<bool>,
    pub count: usize,
}

impl CellGrid {
    /// The grid for radius `eps`, or `None` when `eps` is not finite and
    /// positive, the cloud would need more than about 2²¹ cells along y or
    /// z (2³¹ along x), or its coordinates exceed 10⁸ × `eps` in magnitude
    /// (then the caller uses the k-d tree).
    ///
    /// Exactness: the cell side is `h = eps (1 + 10⁻⁶)`. A computed cell
    /// coordinate `⌊(c − lo) / h⌋` is off by at most about
    /// `4 · 2⁻⁵³ · max(|c|, |lo|) / h < 10⁻⁸` cells, so two points whose
    /// cells are two apart along an axis are more than `eps (1 + 10⁻⁷)`
    /// apart, and their computed squared distance exceeds the computed
    /// `eps²`: the block holds every pair the k-d tree would accept.
    pub fn new(points: &[Point3<f64>], eps: f64) -> Option<CellGrid> {
        if !(eps > 0.0 && eps.is_finite()) {
            return None;
        }
        let h = eps * (1.0 + MARGIN);
        let ok = |p: &Point3<f64>| p.iter().all(|c| c.abs() < MAX_COORDINATE);
        let (lo, hi) = crate::spatial::bounds_where(points, ok);
        if lo[0] <= hi[0] {
            let magnitude = (0..3).fold(0.0f64, |m, k| m.max(lo[k].abs()).max(hi[k].abs()));
            if !below(magnitude / eps, MAX_MAGNITUDE_RATIO)
                || (1..3).any(|k| !below((hi[k] - lo[k]) / h, MAX_CELLS))
                || !below((hi[0] - lo[0]) / h * XK as f64, (u32::MAX / 2) as f64)
            {
                return None;
            }
        }
        let mut keyed: Vec<(u64, u64, u32)> = points
            .par_iter()
            .enumerate()
            .filter(|(_, p)| ok(p))
            .map(|(i, p)| {
                let c = |k: usize| ((p[k] - lo[k]) / h).floor() as u64 + 1;
                ((c(2) << BITS) | c(1), order_bits(p.x), i as u32)
            })
            .collect();
        keyed.par_sort_unstable();
        // Runs with equal (row, x) but different y, z: sort by (y, z, index)
        // so that exact duplicates are adjacent.
        let yz = |i: u32| {
            let p = &points[i as usize];
            (order_bits(p.y), order_bits(p.z), i)
        };
        let mut j = 0;
        while j < keyed.len() {
            let mut k = j + 1;
            while k < keyed.len() && keyed[k].0 == keyed[j].0 && keyed[k].1 == keyed[j].1 {
                k += 1;
            }
            if k - j > 1 {
                keyed[j..k].sort_unstable_by_key(|t| yz(t.2));
            }
            j = k;
        }
        let norm = |i: u32| {
            let p = &points[i as usize];
            [p.x + 0.0, p.y + 0.0, p.z + 0.0]
        };
        let mut pos: Vec<[f64; 3]> = Vec::with_capacity(keyed.len());
        let mut start = Vec::with_capacity(keyed.len() + 1);
        let mut row_start = Vec::new();
        let mut row_key = Vec::new();
        for (j, &(row, _, i)) in keyed.iter().enumerate() {
            let p = norm(i);
            if row_key.last() != Some(&row) {
                row_start.push(pos.len() as u32);
                row_key.push(row);
                pos.push(p);
                start.push(j as u32);
            } else if pos.last() != Some(&p) {
                pos.push(p);
                start.push(j as u32);
            }
        }
        start.push(keyed.len() as u32);
        row_start.push(pos.len() as u32);
        let orig = keyed.into_iter().map(|t| t.2).collect();
        let xs = pos.par_iter().map(|p| p[0]).collect();
        let ys = pos.par_iter().map(|p| p[1]).collect();
        let zs = pos.par_iter().map(|p| p[2]).collect();
        let hx = h / XK as f64;
        let xc = pos
            .par_iter()
            .map(|p| ((p[0] - lo[0]) / hx).floor() as u32)
            .collect();
        drop(pos);
        let mut tasks = Vec::new();
        let mut r0 = 0;
        for r in 0..row_key.len() {
            if (row_start[r + 1] - row_start[r0]) as usize >= TASK_LOCATIONS {
                tasks.push((r0, r + 1));
                r0 = r + 1;
            }
        }
        if r0 < row_key.len() {
            tasks.push((r0, row_key.len()));
        }
        Some(CellGrid {
            eps2: eps * eps,
            n: points.len(),
            xc,
            xs,
            ys,
            zs,
            start,
            orig,
            row_start,
            row_key,
            tasks,
        })
    }

    fn locations(&self) -> usize {
        self.xs.len()
    }

    fn weight(&self, u: usize) -> usize {
        (self.start[u + 1] - self.start[u]) as usize
    }

    fn members(&self, u: usize) -> &[u32] {
        &self.orig[self.start[u] as usize..self.start[u + 1] as usize]
    }

    #[inline]
    fn at(&self, u: usize) -> [f64; 3] {
        [self.xs[u], self.ys[u], self.zs[u]]
    }

    /// Calls `f(u, windows)` for every location `u` of rows `rows.0..rows.1`,
    /// in order. `windows[0]` is the own row's, then the rows sharing a
    /// side, then the corner rows; every location within `eps` of `u` lies
    /// in one of the windows.
    fn sweep(&self, rows: (usize, usize), mut f: impl FnMut(std::ops::Range<usize>, &[Window])) {
        // Slot (dz + 1) * 3 + (dy + 1) by priority: own row, side rows, corners.
        const PRIORITY: [usize; 9] = [4, 3, 5, 1, 7, 0, 2, 6, 8];
        let mask = (1u64 << BITS) - 1;
        let nr = self.row_key.len();
        let key = |z: u64, y: u64| (z << BITS) | y;
        let Some(&k0) = self.row_key.get(rows.0) else {
            return;
        };
        let (y0, z0) = (k0 & mask, k0 >> BITS);
        // First row at or after (z + dz, y − 1), per dz.
        let mut ptr: [usize; 3] = std::array::from_fn(|d| {
            let lo = key(z0 + d as u64 - 1, y0 - 1);
            self.row_key.partition_point(|&k| k < lo)
        });
        let mut slots: [Option<Window>; 9] = [None; 9];
        let mut win = [Window::default(); 9];
        let xc = &self.xc[..];
        for r in rows.0..rows.1 {
            let (y, z) = (self.row_key[r] & mask, self.row_key[r] >> BITS);
            for (d, p) in ptr.iter_mut().enumerate() {
                let zz = z + d as u64 - 1;
                let (lo, hi) = (key(zz, y - 1), key(zz, y + 1));
                while *p < nr && self.row_key[*p] < lo {
                    *p += 1;
                }
                let mut q = *p;
                while q < nr && self.row_key[q] <= hi {
                    let dy = (self.row_key[q] & mask) + 1 - y;
                    slots[d * 3 + dy as usize] = Some(Window {
                        lo: self.row_start[q],
                        hi: self.row_start[q],
                        end: self.row_start[q + 1],
                        forward: q > r,
                    });
                    q += 1;
                }
            }
            let mut nw = 0;
            for s in PRIORITY {
                if let Some(w) = slots[s].take() {
                    win[nw] = w;
                    nw += 1;
                }
            }
            let (a, e) = (self.row_start[r] as usize, self.row_start[r + 1] as usize);
            let mut u0 = a;
            while u0 < e {
                let cx = xc[u0];
                let mut u1 = u0 + 1;
                while u1 < e && xc[u1] == cx {
                    u1 += 1;
                }
                for wd in &mut win[..nw] {
                    let row = &xc[..wd.end as usize];
                    let mut lo = wd.lo as usize;
                    while lo < row.len() && row[lo] + XK < cx {
                        lo += 1;
                    }
                    let mut hi = (wd.hi as usize).max(lo);
                    while hi < row.len() && row[hi] <= cx + XK {
                        hi += 1;
                    }
                    wd.lo = lo as u32;
                    wd.hi = hi as u32;
                }
                f(u0..u1, &win[..nw]);
                u0 = u1;
            }
        }
    }

    /// Core flag of every location.
    fn core_flags(&self, min_pts: usize) -> Vec<bool> {
        let weight: Vec<u32> = (0..self.locations())
            .into_par_iter()
            .map(|u| self.weight(u) as u32)
            .collect();
        let unit = weight.iter().all(|&w| w == 1);
        let parts: Vec<Vec<bool>> = self
            .tasks
            .par_iter()
            .map(|&rows| {
                let mut out = Vec::new();
                self.sweep(rows, |chunk, windows| {
                    for u in chunk {
                        let p = self.at(u);
                        let mut count = 0usize;
                        for wd in windows {
                            let (lo, hi) = (wd.lo as usize, wd.hi as usize);
                            let (xs, ys, zs) =
                                (&self.xs[lo..hi], &self.ys[lo..hi], &self.zs[lo..hi]);
                            if unit {
                                for j in 0..xs.len() {
                                    let d2 = (xs[j] - p[0]).powi(2)
                                        + (ys[j] - p[1]).powi(2)
                                        + (zs[j] - p[2]).powi(2);
                                    count += (d2 <= self.eps2) as usize;
                                }
                            } else {
                                let ws = &weight[lo..hi];
                                for j in 0..xs.len() {
                                    let d2 = (xs[j] - p[0]).powi(2)
                                        + (ys[j] - p[1]).powi(2)
                                        + (zs[j] - p[2]).powi(2);
                                    count += if d2 <= self.eps2 { ws[j] as usize } else { 0 };
                                }
                            }
                            if count >= min_pts {
                                break;
                            }
                        }
                        out.push(count >= min_pts);
                    }
                });
                out
            })
            .collect();
        parts.concat()
    }

    /// One sweep for the clusters and the border points: the root of every
    /// core location's cluster (`u32::MAX` elsewhere) and, for every other
    /// location, its nearest core location within `eps` (ties: smaller
    /// point index; `u32::MAX` if none).
    fn link(&self, core: &[bool], nearest: bool) -> (Vec<u32>, Vec<u32>) {
        let nu = self.locations();
        let parent: Vec<AtomicU32> = (0..nu as u32).map(AtomicU32::new).collect();
        let parts: Vec<Vec<u32>> = self
            .tasks
            .par_iter()
            .map(|&rows| {
                let mut near = Vec::new();
                self.sweep(rows, |chunk, windows| {
                    for u in chunk {
                        let p = self.at(u);
                        if core[u] {
                            let mut root = uf_find(&parent, u as u32);
                            for (k, wd) in windows.iter().enumerate() {
                                let lo = if k == 0 {
                                    u + 1
                                } else if wd.forward {
                                    wd.lo as usize
                                } else {
                                    continue;
                                };
                                let hi = (wd.hi as usize).max(lo);
                                let (xs, ys, zs) =
                                    (&self.xs[lo..hi], &self.ys[lo..hi], &self.zs[lo..hi]);
                                let cs = &core[lo..hi];
                                for j in 0..xs.len() {
                                    let d2 = (xs[j] - p[0]).powi(2)
                                        + (ys[j] - p[1]).powi(2)
                                        + (zs[j] - p[2]).powi(2);
                                    if d2 <= self.eps2 && cs[j] {
                                        let v = lo + j;
                                        if parent[v].load(Ordering::Relaxed) != root {
                                            uf_union(&parent, u as u32, v as u32);
                                            root = uf_find(&parent, u as u32);
                                        }
                                    }
                                }
                            }
                            if nearest {
                                near.push(u32::MAX);
                            }
                            continue;
                        }
                        if !nearest {
                            continue;
                        }
                        let mut best = (f64::INFINITY, u32::MAX, u32::MAX);
                        for wd in windows {
                            let (lo, hi) = (wd.lo as usize, wd.hi as usize);
                            let (xs, ys, zs) =
                                (&self.xs[lo..hi], &self.ys[lo..hi], &self.zs[lo..hi]);
                            let cs = &core[lo..hi];
                            for j in 0..xs.len() {
                                let d2 = (xs[j] - p[0]).powi(2)
                                    + (ys[j] - p[1]).powi(2)
                                    + (zs[j] - p[2]).powi(2);
                                if d2 <= self.eps2 && cs[j] {
                                    let v = lo + j;
                                    let (d, i) = (d2.sqrt(), self.members(v)[0]);
                                    if d < best.0 || (d == best.0 && i < best.1) {
                                        best = (d, i, v as u32);
                                    }
                                }
                            }
                        }
                        near.push(best.2);
                    }
                });
                near
            })
            .collect();
        let roots = (0..nu)
            .into_par_iter()
            .map(|u| {
                if core[u] {
                    uf_find(&parent, u as u32)
                } else {
                    u32::MAX
                }
            })
            .collect();
        (roots, parts.concat())
    }

    /// Cluster label of every core location (`u32::MAX` elsewhere),
    /// numbered by decreasing number of points, ties by smallest point
    /// index; and the cluster sizes.
    fn number(&self, roots: &[u32]) -> (Vec<u32>, Vec<usize>) {
        let nu = self.locations();
        let mut size = vec![0usize; nu];
        let mut first = vec![u32::MAX; nu];
        for (u, &root) in roots.iter().enumerate() {
            if root != u32::MAX {
                size[root as usize] += self.weight(u);
                first[root as usize] = first[root as usize].min(self.members(u)[0]);
            }
        }
        let mut comps: Vec<u32> = (0..nu as u32).filter(|&c| size[c as usize] > 0).collect();
        comps.sort_unstable_by(|&a, &b| {
            size[b as usize]
                .cmp(&size[a as usize])
                .then(first[a as usize].cmp(&first[b as usize]))
        });
        let mut relabel = vec![u32::MAX; nu];
        for (k, &root) in comps.iter().enumerate() {
            relabel[root as usize] = k as u32;
        }
        let label = roots
            .par_iter()
            .map(|&r| {
                if r == u32::MAX {
                    u32::MAX
                } else {
                    relabel[r as usize]
                }
            })
            .collect();
        (label, comps.iter().map(|&c| size[c as usize]).collect())
    }

    /// Per-location values to per-point values (`missing` for points not
    /// indexed).
    fn scatter<T: Copy>(&self, per_location: &[T], missing: T) -> Vec<T> {
        let mut out = vec![missing; self.n];
        for (u, &v) in per_location.iter().enumerate() {
            for &i in self.members(u) {
                out[i as usize] = v;
            }
        }
        out
    }

    /// Connected components of the radius graph at `eps` over every
    /// indexable point (as [`crate::spatial::SpatialIndex::components`]).
    pub fn components(&self) -> Components {
        let core = vec![true; self.locations()];
        let (roots, _) = self.link(&core, false);
        let (label, sizes) = self.number(&roots);
        Components {
            labels: self.scatter(&label, Components::NONE),
            sizes,
        }
    }

    /// DBSCAN at `eps` (see [`super::cluster`] for the rules).
    pub fn dbscan(&self, min_pts: usize) -> GridClustering {
        let core = if min_pts <= 1 {
            vec![true; self.locations()]
        } else {
            self.core_flags(min_pts)
        };
        let (roots, near) = self.link(&core, true);
        let (label, sizes) = self.number(&roots);
        // Border locations take the label of their nearest core location.
        let labels: Vec<u32> = (0..self.locations())
            .into_par_iter()
            .map(|u| match (core[u], near[u]) {
                (true, _) => label[u],
                (false, u32::MAX) => u32::MAX,
                (false, v) => label[v as usize],
            })
            .collect();
        GridClustering {
            labels: self.scatter(&labels, u32::MAX),
            core: self.scatter(&core, false),
            count: sizes.len(),
        }
    }
}
