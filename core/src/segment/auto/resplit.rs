//! Re-split of fused leaf clusters: nested, cupped rosette leaves touch
//! along most of their length, so the plant's geodesic level sets never
//! part them. Inside one final leaf the decomposition is run again, from
//! the leaf's own base, over an edge cost that adds the angle between the
//! two end normals (`length + λ·s·angle`): along one sheet the normal turns
//! slowly, across the seam where two sheets touch it jumps, so the two
//! leaves' geodesics part where the plain lengths keep them together.
//! Applied to the whole plant that cost distorts the bins on stems and
//! curved leaves (docs/segmentation.md); inside a leaf cluster only its
//! split is kept, and only into parts that are each big enough.

use super::graph::{dijkstra, Graph, NONE};
use super::skeleton;
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;

/// Parameters of [`resplit`].
pub struct Params {
    /// Geodesic bin width.
    pub delta: f64,
    /// Shortest tip branch kept.
    pub l_min: f64,
    /// Smallest branch kept, in working points.
    pub p_min: u32,
    /// Children must be longer than this many times the width where they part.
    pub split_ratio: f64,
    /// Added length per radian between the end normals (`λ·s`).
    pub weight: f64,
    /// Smallest part accepted, in working points.
    pub min_part: usize,
}

/// Smallest part of a re-split, as a fraction of the median leaf (parts
/// of 0.25 of it still cut margin lobes off lettuce leaves: 0.3 seed 3
/// 0.937 → 0.888 without the apex gate; the smallest true leaf is 0.35–0.4
/// of the median on the synthetic lettuce).
pub const MIN_PART: f64 = 0.4;

/// The graph with every edge's length raised by `λ·s·angle(n_i, n_j)`.
fn angle_graph(g: &Graph, normals: &[Vector3<f64>], w: f64) -> Graph {
    let mut lengths = g.lengths.clone();
    for i in 0..g.len() {
        let (a, b) = (g.offsets[i] as usize, g.offsets[i + 1] as usize);
        for (l, &j) in lengths[a..b].iter_mut().zip(&g.targets[a..b]) {
            let c = normals[i].dot(&normals[j as usize]).abs().min(1.0);
            *l += (w * c.acos()) as f32;
        }
    }
    Graph {
        offsets: g.offsets.clone(),
        targets: g.targets.clone(),
        lengths,
    }
}

/// Width across a slice (2 × RMS radius, slab thickness removed).
fn width(count: u32, sum: &Vector3<f64>, sumsq: f64, delta: f64) -> f64 {
    let c = count.max(1) as f64;
    let m = sum / c;
    let var = sumsq / c - m.norm_squared() - delta * delta / 12.0;
    2.0 * var.max(0.0).sqrt()
}

/// One slice of a branch: (bin, points, sum of positions, sum of squared
/// norms).
type SliceSums = (u32, u32, Vector3<f64>, f64);

/// Re-splits every leaf of `w_leaf` (ids `1..=n`, `n = candidate.len() - 1`)
/// marked in `candidate` whose own decomposition parts it into long
/// branches; returns the new leaf count (new leaves get the next ids).
pub fn resplit(
    wp: &[Point3<f64>],
    graph: &Graph,
    normals: &[Vector3<f64>],
    g: &[f64],
    w_leaf: &mut [u32],
    candidate: &[bool],
    p: &Params,
) -> usize {
    let m = wp.len();
    let n_leaves = candidate.len().saturating_sub(1);
    let wg = angle_graph(graph, normals, p.weight);
    let mut next = n_leaves as u32;
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); n_leaves + 1];
    for i in 0..m {
        if w_leaf[i] > 0 {
            members[w_leaf[i] as usize].push(i as u32);
        }
    }
    for id in 1..=n_leaves as u32 {
        let mem = &members[id as usize];
        if !candidate[id as usize] || mem.len() < 2 * p.min_part {
            continue;
        }
        let gmin = mem
            .iter()
            .map(|&i| g[i as usize])
            .fold(f64::INFINITY, f64::min);
        let sources: Vec<u32> = mem
            .iter()
            .copied()
            .filter(|&i| g[i as usize] < gmin + p.delta)
            .collect();
        let wl: &[u32] = w_leaf;
        let (d2, pred2) = dijkstra(&wg, &sources, Some(&|v| wl[v] == id));
        let sk = skeleton::build(wp, &wg, &d2, &pred2, p.delta, 0.0);
        let tree = skeleton::simplify(&sk, p.l_min, p.p_min);
        // Slices per alive branch, by bin.
        let mut sl: HashMap<u32, Vec<SliceSums>> = HashMap::new();
        {
            let mut acc: HashMap<(u32, u32), (u32, Vector3<f64>, f64)> = HashMap::new();
            for nd in &sk.nodes {
                let e = acc.entry((tree.rep[nd.seg as usize], nd.bin)).or_insert((
                    0,
                    Vector3::zeros(),
                    0.0,
                ));
                e.0 += nd.count;
                e.1 += nd.sum;
                e.2 += nd.sumsq;
            }
            for ((r, b), (c, s, q)) in acc {
                sl.entry(r).or_default().push((b, c, s, q));
            }
            for v in sl.values_mut() {
                v.sort_by_key(|x| x.0);
            }
        }
        let empty = Vec::new();
        let slices_of = |s: u32| sl.get(&s).unwrap_or(&empty);
        let sub_points = tree.subtree_points(|s| slices_of(s).iter().map(|x| x.1 as u64).sum());
        let subtree = |r: u32| tree.subtree(r);
        let rule = skeleton::SplitRule {
            split_ratio: p.split_ratio,
            width_floor: 0.0,
            l_min: p.l_min,
            min_points: p.min_part as u64,
        };
        let significant = |c: u32| -> bool {
            skeleton::significant(
                &tree,
                c,
                slices_of(c).first().map_or(0, |s| s.0),
                slices_of(tree.parent[c as usize]),
                |s| s.0,
                |s| width(s.1, &s.2, s.3, p.delta),
                sub_points.get(&c).copied().unwrap_or(0),
                &rule,
            )
        };
        let root = tree.rep[0];
        let mut groups: Vec<Vec<u32>> = Vec::new();
        let mut stack = vec![root];
        while let Some(b) = stack.pop() {
            let kids = &tree.children[b as usize];
            let sig: Vec<u32> = kids.iter().copied().filter(|&c| significant(c)).collect();
            if sig.len() < 2 {
                groups.push(subtree(b));
                continue;
            }
            stack.extend(sig);
        }
        if groups.len() < 2 {
            continue;
        }
        // Seeds: the groups' points; the rest (junctions, short children)
        // goes to the nearest seed (plain lengths, inside the leaf).
        let mut seg_group: HashMap<u32, u32> = HashMap::new();
        for (gi, grp) in groups.iter().enumerate() {
            for &s in grp {
                seg_group.insert(s, gi as u32);
            }
        }
        let mut part = vec![NONE; m];
        let mut seeds = Vec::new();
        for &i in mem {
            let s = sk.seg_of[i as usize];
            if s == NONE {
                continue;
            }
            if let Some(&gi) = seg_group.get(&tree.rep[s as usize]) {
                part[i as usize] = gi;
                seeds.push(i);
            }
        }
        let (d, pred) = dijkstra(graph, &seeds, Some(&|v| wl[v] == id));
        let mut order: Vec<u32> = mem
            .iter()
            .copied()
            .filter(|&i| part[i as usize] == NONE && d[i as usize].is_finite())
            .collect();
        order.sort_by(|&a, &b| d[a as usize].total_cmp(&d[b as usize]));
        for &i in &order {
            let q = pred[i as usize];
            if q != NONE {
                part[i as usize] = part[q as usize];
            }
        }
        let mut size = vec![0usize; groups.len()];
        for &i in mem {
            if part[i as usize] != NONE {
                size[part[i as usize] as usize] += 1;
            }
        }
        if size.iter().filter(|&&c| c >= p.min_part).count() < 2 {
            continue;
        }
        // Largest part keeps the id, the other big ones get new ids; a
        // small part joins the big part it shares the most edges with.
        let ng = groups.len();
        let keep = (0..ng).max_by_key(|&k| size[k]).unwrap_or(0);
        let mut new_id = vec![id; ng];
        for k in 0..ng {
            if k != keep && size[k] >= p.min_part {
                next += 1;
                new_id[k] = next;
            }
        }
        let mut votes = vec![vec![0u32; ng]; ng];
        for &i in mem {
            let a = part[i as usize];
            if a == NONE || size[a as usize] >= p.min_part {
                continue;
            }
            for (j, _) in graph.neighbors(i as usize) {
                let b = part[j];
                if wl[j] == id && b != NONE && size[b as usize] >= p.min_part {
                    votes[a as usize][b as usize] += 1;
                }
            }
        }
        for k in 0..ng {
            if size[k] < p.min_part {
                if let Some(b) = (0..ng)
                    .filter(|&b| votes[k][b] > 0)
                    .max_by_key(|&b| votes[k][b])
                {
                    new_id[k] = new_id[b];
                }
            }
        }
        for &i in mem {
            let k = part[i as usize];
            if k != NONE {
                w_leaf[i as usize] = new_id[k as usize];
            }
        }
    }
    next as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_graph_adds_the_normal_angle() {
        // Three points in a row; the middle one's normal is tilted 90°
        // from the first, 45° from the third.
        let edges = vec![(0u32, 1u32, 1.0f32), (1, 2, 2.0)];
        let g = Graph::from_edges(3, edges);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let normals = [
            Vector3::z(),
            Vector3::x(),
            Vector3::new(s, 0.0, -s), // sign ignored: 45° from x
        ];
        let w = angle_graph(&g, &normals, 2.0);
        let len = |a: usize, b: usize| w.neighbors(a).find(|&(j, _)| j == b).unwrap().1;
        let pi = std::f64::consts::PI;
        assert!((len(0, 1) - (1.0 + 2.0 * pi / 2.0)).abs() < 1e-5);
        assert!((len(1, 0) - len(0, 1)).abs() < 1e-9);
        assert!((len(1, 2) - (2.0 + 2.0 * pi / 4.0)).abs() < 1e-5);
        // The plain graph is unchanged.
        assert_eq!(g.neighbors(0).next().unwrap().1, 1.0);
    }
}
