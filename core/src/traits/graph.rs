//! The surface graph of a point set (symmetrised k-nearest-neighbour graph)
//! and multi-source geodesic (shortest-path) distances on it.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Point3;

use crate::spatial::SpatialIndex;

/// Marker for "none / unreached".
pub(crate) const NONE: u32 = u32::MAX;

/// Undirected weighted graph in compressed-row form.
#[derive(Debug, Clone, Default)]
pub(crate) struct Graph {
    offsets: Vec<usize>,
    nbr: Vec<u32>,
    w: Vec<f64>,
}

impl Graph {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Neighbours of `i` with edge lengths.
    pub fn edges(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = self.offsets[i]..self.offsets[i + 1];
        self.nbr[r.clone()]
            .iter()
            .zip(&self.w[r])
            .map(|(&j, &w)| (j as usize, w))
    }

    /// Symmetrised kNN graph of the indexed points (edge length = Euclidean
    /// distance).
    pub fn knn(index: &SpatialIndex, k: usize) -> Graph {
        let n = index.len();
        let rows: Vec<Vec<(u32, f64)>> = index.map_knn(k, |_, nb| {
            nb.iter().map(|x| (x.index as u32, x.distance)).collect()
        });
        let mut deg = vec![0usize; n];
        for (i, r) in rows.iter().enumerate() {
            deg[i] += r.len();
            for &(j, _) in r {
                deg[j as usize] += 1;
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        for d in &deg {
            offsets.push(offsets.last().copied().unwrap_or(0) + d);
        }
        let total = offsets[n];
        let mut nbr = vec![0u32; total];
        let mut w = vec![0.0; total];
        let mut fill: Vec<usize> = offsets[..n].to_vec();
        for (i, r) in rows.iter().enumerate() {
            for &(j, d) in r {
                nbr[fill[i]] = j;
                w[fill[i]] = d;
                fill[i] += 1;
                let ju = j as usize;
                nbr[fill[ju]] = i as u32;
                w[fill[ju]] = d;
                fill[ju] += 1;
            }
        }
        Graph { offsets, nbr, w }
    }
}

#[derive(Clone, Copy, PartialEq)]
struct Item(f64, u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// Geodesic distances from a set of sources.
#[derive(Debug, Clone)]
pub(crate) struct Geodesic {
    /// Distance per vertex (`INFINITY` when unreachable).
    pub dist: Vec<f64>,
    /// Number of straight bridges added between graph components.
    pub bridges: usize,
}

/// Multi-source Dijkstra on `graph` (vertex `i` at `points[i]`). When the
/// graph has several components, the nearest unreached point is joined to
/// the reached set by a straight edge (a "bridge", e.g. across an occlusion
/// hole), at most `max_bridges` times; points still unreached keep an
/// infinite distance.
pub(crate) fn geodesic(
    points: &[Point3<f64>],
    graph: &Graph,
    sources: &[usize],
    max_bridges: usize,
) -> Geodesic {
    let n = graph.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut heap = BinaryHeap::new();
    for &s in sources {
        if s < n && dist[s] > 0.0 {
            dist[s] = 0.0;
            heap.push(Item(0.0, s as u32));
        }
    }
    let mut bridges = 0;
    let mut reached = 0usize;
    loop {
        while let Some(Item(d, u)) = heap.pop() {
            let u = u as usize;
            if d > dist[u] {
                continue;
            }
            reached += 1;
            for (v, w) in graph.edges(u) {
                let nd = d + w;
                if nd < dist[v] {
                    dist[v] = nd;
                    heap.push(Item(nd, v as u32));
                }
            }
        }
        if reached >= n || reached == 0 || bridges >= max_bridges {
            break;
        }
        // Bridge: the unreached point nearest to the reached set.
        let done: Vec<usize> = (0..n).filter(|&i| dist[i].is_finite()).collect();
        let todo: Vec<usize> = (0..n).filter(|&i| !dist[i].is_finite()).collect();
        let sub: Vec<Point3<f64>> = done.iter().map(|&i| points[i]).collect();
        let idx = SpatialIndex::new(&sub);
        let mut best: Option<(f64, usize, usize)> = None;
        for &u in &todo {
            if let Some(nb) = idx.nearest(&points[u]) {
                if best.is_none_or(|b| nb.distance < b.0) {
                    best = Some((nb.distance, done[nb.index], u));
                }
            }
        }
        let Some((d, from, to)) = best else { break };
        bridges += 1;
        dist[to] = dist[from] + d;
        heap.push(Item(dist[to], to as u32));
    }
    Geodesic { dist, bridges }
}
