//! Working set (voxel subsample), surface kNN graph, components, bridging
//! and Dijkstra geodesics.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::spatial::SpatialIndex;

/// Sentinel for "no index".
pub const NONE: u32 = u32::MAX;

/// A voxel subsample of the finite input points.
pub struct WorkingSet {
    /// Voxel centroids.
    pub points: Vec<Point3<f64>>,
    /// Working point of every input point ([`NONE`] for non-finite input).
    pub of_input: Vec<u32>,
    /// Input points per working point.
    pub counts: Vec<u32>,
    /// Voxel edge used (0 when no voxelisation was needed).
    pub voxel: f64,
}

fn finite(p: &Point3<f64>) -> bool {
    p.iter().all(|c| c.is_finite() && c.abs() < 1e150)
}

/// Packs voxel coordinates (21 bits each) of every valid point.
fn voxel_keys(points: &[Point3<f64>], valid: &[u32], lo: &Point3<f64>, v: f64) -> Vec<(u64, u32)> {
    valid
        .par_iter()
        .map(|&i| {
            let p = &points[i as usize];
            let mut key = 0u64;
            for k in 0..3 {
                let c = ((p[k] - lo[k]) / v)
                    .floor()
                    .clamp(0.0, ((1u64 << 21) - 1) as f64) as u64;
                key |= c << (21 * k);
            }
            (key, i)
        })
        .collect()
}

fn count_unique(keys: &mut [(u64, u32)]) -> usize {
    keys.par_sort_unstable();
    if keys.is_empty() {
        return 0;
    }
    1 + keys.windows(2).filter(|w| w[0].0 != w[1].0).count()
}

/// Builds the working set: at most `max` voxel centroids.
pub fn working_set(points: &[Point3<f64>], max: usize) -> WorkingSet {
    let valid: Vec<u32> = (0..points.len() as u32)
        .filter(|&i| finite(&points[i as usize]))
        .collect();
    let mut of_input = vec![NONE; points.len()];
    if valid.is_empty() {
        return WorkingSet {
            points: Vec::new(),
            of_input,
            counts: Vec::new(),
            voxel: 0.0,
        };
    }
    let mut lo = points[valid[0] as usize];
    let mut hi = lo;
    for &i in &valid {
        let p = &points[i as usize];
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let diag = (hi - lo).norm();
    let max = max.max(16);
    let floor_v = if diag > 0.0 { diag / 1.9e6 } else { 1.0 };
    let mut v = floor_v;
    if valid.len() > max && diag > 0.0 {
        // Spacing of an evenly strided subsample, scaled to the full density
        // (surface sampling: spacing ∝ 1/sqrt(density)).
        let m = 20_000.min(valid.len());
        let step = valid.len() / m;
        let sub: Vec<Point3<f64>> = valid
            .iter()
            .step_by(step.max(1))
            .map(|&i| points[i as usize])
            .collect();
        let s_sub = SpatialIndex::new(&sub).spacing_stats_sampled(5000).median;
        let s = s_sub * (sub.len() as f64 / valid.len() as f64).sqrt();
        v = (s * (valid.len() as f64 / max as f64).sqrt()).max(floor_v);
    }
    let mut keys = voxel_keys(points, &valid, &lo, v);
    let mut count = count_unique(&mut keys);
    let mut iter = 0;
    while count > max && iter < 12 {
        v *= (count as f64 / max as f64).sqrt().max(1.02) * 1.02;
        keys = voxel_keys(points, &valid, &lo, v);
        count = count_unique(&mut keys);
        iter += 1;
    }
    let mut wp = Vec::with_capacity(count);
    let mut counts = Vec::with_capacity(count);
    let mut start = 0;
    while start < keys.len() {
        let mut end = start + 1;
        while end < keys.len() && keys[end].0 == keys[start].0 {
            end += 1;
        }
        let id = wp.len() as u32;
        let mut sum = Vector3::zeros();
        for &(_, i) in &keys[start..end] {
            sum += points[i as usize].coords;
            of_input[i as usize] = id;
        }
        wp.push(Point3::from(sum / (end - start) as f64));
        counts.push((end - start) as u32);
        start = end;
    }
    WorkingSet {
        points: wp,
        of_input,
        counts,
        voxel: if valid.len() > max { v } else { 0.0 },
    }
}

/// Symmetric graph in CSR form with edge lengths.
pub struct Graph {
    /// Row offsets (`n + 1`).
    pub offsets: Vec<u32>,
    /// Neighbour indices.
    pub targets: Vec<u32>,
    /// Edge lengths.
    pub lengths: Vec<f32>,
}

impl Graph {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Neighbours of `i` with edge lengths.
    pub fn neighbors(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let (a, b) = (self.offsets[i] as usize, self.offsets[i + 1] as usize);
        self.targets[a..b]
            .iter()
            .zip(&self.lengths[a..b])
            .map(|(&t, &l)| (t as usize, l as f64))
    }

    /// Builds the CSR graph from undirected edges (duplicates removed).
    pub fn from_edges(n: usize, mut edges: Vec<(u32, u32, f32)>) -> Graph {
        let m = edges.len();
        edges.reserve(m);
        for e in 0..m {
            let (a, b, l) = edges[e];
            edges.push((b, a, l));
        }
        edges.par_sort_unstable_by(|x, y| (x.0, x.1).cmp(&(y.0, y.1)));
        edges.dedup_by(|x, y| x.0 == y.0 && x.1 == y.1);
        let mut offsets = vec![0u32; n + 1];
        for e in &edges {
            offsets[e.0 as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        Graph {
            offsets,
            targets: edges.iter().map(|e| e.1).collect(),
            lengths: edges.iter().map(|e| e.2).collect(),
        }
    }
}

/// Result of [`knn_graph`].
pub struct KnnGraph {
    /// The graph.
    pub graph: Graph,
    /// Typical point spacing (square root of the area per point, from the
    /// median distance to the k-th neighbour).
    pub spacing: f64,
    /// Unit normal of every point's kNN neighbourhood (smallest PCA axis,
    /// unsigned).
    pub normals: Vec<Vector3<f64>>,
}

/// kNN graph over the working points, with edges longer than a cap removed
/// and edges that cross between two stacked surfaces pruned.
pub fn knn_graph(points: &[Point3<f64>], k: usize) -> KnnGraph {
    let index = SpatialIndex::new(points);
    struct Row {
        nb: Vec<(u32, f32)>,
        first: f64,
        kth: f64,
        normal: Vector3<f64>,
        planarity: f64,
    }
    let rows: Vec<Row> = index.map_knn(k, |i, nb| {
        let p = points[i];
        let mut mean = p.coords;
        for n in nb {
            mean += points[n.index].coords;
        }
        mean /= (nb.len() + 1) as f64;
        let mut cov = nalgebra::Matrix3::zeros();
        let d0 = p.coords - mean;
        cov += d0 * d0.transpose();
        for n in nb {
            let d = points[n.index].coords - mean;
            cov += d * d.transpose();
        }
        let pca = crate::geometry::Pca::from_covariance(Point3::from(mean), cov);
        let l = pca.variances;
        let planarity = if l[0] > 0.0 {
            (l[1] - l[2]) / l[0]
        } else {
            0.0
        };
        Row {
            nb: nb
                .iter()
                .map(|n| (n.index as u32, n.distance as f32))
                .collect(),
            first: nb.first().map_or(f64::NAN, |n| n.distance),
            kth: nb.last().map_or(f64::NAN, |n| n.distance),
            normal: pca.axes[2],
            planarity,
        }
    });
    let med = |mut v: Vec<f64>| -> f64 {
        v.retain(|x| x.is_finite());
        if v.is_empty() {
            return 0.0;
        }
        let m = v.len() / 2;
        *v.select_nth_unstable_by(m, f64::total_cmp).1
    };
    let first = med(rows.iter().map(|r| r.first).collect());
    let kth = med(rows.iter().map(|r| r.kth).collect());
    // Area per point from the k-th neighbour distance (r_k² π ≈ k / density):
    // the same for grid-like (voxel) and random (raw scan) sampling.
    let spacing = if kth > 0.0 {
        kth * (std::f64::consts::PI / k as f64).sqrt()
    } else {
        first
    };
    let cap = (2.5 * kth).max(first);
    let mut edges = Vec::with_capacity(points.len() * k);
    for (i, r) in rows.iter().enumerate() {
        for &(j, d) in &r.nb {
            if (d as f64) <= cap && j as usize != i {
                // Cross-surface edge: both ends on planar patches, the edge
                // along both normals (two parallel sheets).
                let pj = &rows[j as usize];
                if d > 0.0 && r.planarity > 0.5 && pj.planarity > 0.5 {
                    let e = (points[j as usize] - points[i]) / d as f64;
                    if e.dot(&r.normal).abs() > 0.8 && e.dot(&pj.normal).abs() > 0.8 {
                        continue;
                    }
                }
                edges.push((i as u32, j, d));
            }
        }
    }
    let graph = Graph::from_edges(points.len(), edges);
    let normals = rows.iter().map(|r| r.normal).collect();
    KnnGraph {
        graph,
        spacing,
        normals,
    }
}

/// Union–find with path halving.
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }

    /// Representative of `x`.
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = p;
            x = p;
        }
        x
    }

    /// Joins the sets of `a` and `b` (the smaller representative wins).
    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }
}

/// Connects every component of `graph` to the largest one by its shortest
/// link (one extra edge per component). Returns the new graph and the
/// number of bridges added.
pub fn bridge_components(points: &[Point3<f64>], graph: Graph) -> (Graph, usize) {
    let n = graph.len();
    let mut uf = UnionFind::new(n);
    for i in 0..n {
        for (j, _) in graph.neighbors(i) {
            uf.union(i as u32, j as u32);
        }
    }
    let roots: Vec<u32> = (0..n as u32).map(|i| uf.find(i)).collect();
    let mut size = vec![0u32; n];
    for &r in &roots {
        size[r as usize] += 1;
    }
    let main = match (0..n).max_by_key(|&r| (size[r], Reverse(r))) {
        Some(m) => m as u32,
        None => return (graph, 0),
    };
    if size[main as usize] as usize == n {
        return (graph, 0);
    }
    let main_idx: Vec<u32> = (0..n as u32)
        .filter(|&i| roots[i as usize] == main)
        .collect();
    let main_pts: Vec<Point3<f64>> = main_idx.iter().map(|&i| points[i as usize]).collect();
    let index = SpatialIndex::new(&main_pts);
    // Best link of every other component.
    let links: Vec<(u32, u32, u32, f64)> = (0..n as u32)
        .into_par_iter()
        .filter(|&i| roots[i as usize] != main)
        .filter_map(|i| {
            index
                .nearest(&points[i as usize])
                .map(|nb| (roots[i as usize], i, main_idx[nb.index], nb.distance))
        })
        .collect();
    let mut best: std::collections::HashMap<u32, (u32, u32, f64)> = Default::default();
    for (r, i, j, d) in links {
        let e = best.entry(r).or_insert((i, j, f64::INFINITY));
        if d < e.2 || (d == e.2 && i < e.0) {
            *e = (i, j, d);
        }
    }
    let mut edges: Vec<(u32, u32, f32)> = Vec::with_capacity(graph.targets.len() / 2 + best.len());
    for i in 0..n {
        for (j, l) in graph.neighbors(i) {
            if i < j {
                edges.push((i as u32, j as u32, l as f32));
            }
        }
    }
    let bridges = best.len();
    for (_, (i, j, d)) in best {
        edges.push((i, j, d as f32));
    }
    (Graph::from_edges(n, edges), bridges)
}

/// Single-source Dijkstra: distances and shortest-path-tree predecessors
/// ([`NONE`] for the source and unreachable vertices). `allowed` restricts
/// the vertices.
pub fn dijkstra(
    graph: &Graph,
    sources: &[u32],
    allowed: Option<&dyn Fn(usize) -> bool>,
) -> (Vec<f64>, Vec<u32>) {
    let n = graph.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut pred = vec![NONE; n];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        dist[s as usize] = 0.0;
        heap.push(Reverse((0u64, s)));
    }
    while let Some(Reverse((dk, u))) = heap.pop() {
        let d = f64::from_bits(dk);
        let u = u as usize;
        if d > dist[u] {
            continue;
        }
        for (v, l) in graph.neighbors(u) {
            if let Some(a) = allowed {
                if !a(v) {
                    continue;
                }
            }
            let nd = d + l;
            if nd < dist[v] {
                dist[v] = nd;
                pred[v] = u as u32;
                heap.push(Reverse((nd.to_bits(), v as u32)));
            }
        }
    }
    (dist, pred)
}
