//! Level-set skeleton: geodesic bins, connected components per bin, and the
//! tree of branch segments they form.
//!
//! Every working point inherits the segment of its shortest-path-tree
//! predecessor. In each geodesic bin the points of one segment are split
//! into connected components (graph edges inside the bin); when a segment
//! falls apart into several components, it ends for good and each
//! component starts a child segment; a point that still inherits it later
//! (its predecessor lies before the split, over an edge that skips bins)
//! joins a descendant in its component or starts a child of its own.
//! Components that hold several segments (two branches that touch again
//! further out) keep their segments apart — labels follow the shortest
//! paths — and the contact is recorded as a *rejoin*, which the
//! simplification uses to undo splits around holes.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::graph::{Graph, UnionFind, NONE};
use nalgebra::Point3;

/// One connected component of one segment in one bin.
#[derive(Debug, Clone)]
pub struct Node {
    /// Segment.
    pub seg: u32,
    /// Bin index.
    pub bin: u32,
    /// Working points.
    pub count: u32,
    /// Sum of positions.
    pub sum: Vector3<f64>,
    /// Sum of squared norms of positions.
    pub sumsq: f64,
}

/// The level-set skeleton.
pub struct Skeleton {
    /// Segment of every working point ([`NONE`] when unreachable).
    pub seg_of: Vec<u32>,
    /// Parent segment ([`NONE`] for the root segment 0).
    pub parent: Vec<u32>,
    /// Smallest geodesic distance in each segment.
    pub g_start: Vec<f64>,
    /// Largest geodesic distance in each segment.
    pub g_end: Vec<f64>,
    /// Working points per segment.
    pub count: Vec<u32>,
    /// All nodes.
    pub nodes: Vec<Node>,
    /// Pairs of segments that share a bin component, with the number of
    /// bins in which they do.
    pub rejoins: Vec<(u32, u32, u32)>,
    /// Number of bins every segment has points in.
    pub bins: Vec<u32>,
}

/// Builds the skeleton from geodesic distances `g` and predecessors.
pub fn build(
    points: &[Point3<f64>],
    graph: &Graph,
    g: &[f64],
    pred: &[u32],
    delta: f64,
    window: f64,
) -> Skeleton {
    let n = points.len();
    let bin = |i: usize| (g[i] / delta) as u32;
    let mut order: Vec<u32> = (0..n as u32)
        .filter(|&i| g[i as usize].is_finite())
        .collect();
    order.sort_unstable_by(|&a, &b| g[a as usize].total_cmp(&g[b as usize]).then(a.cmp(&b)));
    let comp = bin_components(graph, g, &order, &bin, delta, window);
    let mut seg_of = vec![NONE; n];
    let mut inh = vec![NONE; n];
    let mut parent = vec![NONE];
    let mut ended = vec![false];
    let mut nodes: Vec<Node> = Vec::new();
    let mut rejoin_bins: HashMap<(u32, u32), u32> = HashMap::new();
    let mut local: HashMap<(u32, u32), usize> = HashMap::new();
    let mut start = 0;
    while start < order.len() {
        let (b, end) = bin_run(&order, start, &bin);
        let range = &order[start..end];
        local.clear();
        // (component, inherited) groups of this bin.
        let mut groups: Vec<(u32, u32)> = Vec::new();
        let mut group_of: Vec<usize> = Vec::with_capacity(range.len());
        for &p in range {
            let p = p as usize;
            let q = pred[p];
            inh[p] = if q == NONE {
                0
            } else if bin(q as usize) == b {
                inh[q as usize]
            } else {
                seg_of[q as usize]
            };
            if inh[p] == NONE {
                inh[p] = 0;
            }
            let c = comp[p];
            let key = (c, inh[p]);
            let gi = *local.entry(key).or_insert_with(|| {
                groups.push(key);
                groups.len() - 1
            });
            group_of.push(gi);
        }
        // A segment that split in an earlier bin has ended; points that
        // still inherit it (their predecessor lies before the split, over
        // an edge that skips bins) join a descendant in the same
        // component, else start a child of their own: an ended segment
        // never resumes past its children.
        let descends = |mut s: u32, from: u32| {
            while s != NONE {
                if s == from {
                    return true;
                }
                s = parent[s as usize];
            }
            false
        };
        let mut into: Vec<usize> = (0..groups.len()).collect();
        for gi in 0..groups.len() {
            let (c, l) = groups[gi];
            if ended[l as usize] {
                if let Some(gj) = (0..groups.len()).find(|&gj| {
                    let (c2, l2) = groups[gj];
                    c2 == c && l2 != l && !ended[l2 as usize] && descends(l2, l)
                }) {
                    into[gi] = gj;
                }
            }
        }
        for gi in group_of.iter_mut() {
            *gi = into[*gi];
        }
        // Segment of every group: continue when the inherited segment has
        // one group in this bin, else start children.
        let mut per_label: HashMap<u32, u32> = HashMap::new();
        for (gi, &(_, l)) in groups.iter().enumerate() {
            if into[gi] == gi {
                *per_label.entry(l).or_insert(0) += 1;
            }
        }
        let mut group_seg = vec![NONE; groups.len()];
        for (gi, &(_, l)) in groups.iter().enumerate() {
            if into[gi] != gi {
                continue;
            }
            if per_label[&l] == 1 && !ended[l as usize] {
                group_seg[gi] = l;
            } else {
                parent.push(l);
                ended.push(false);
                group_seg[gi] = (parent.len() - 1) as u32;
            }
        }
        for (&l, &k) in &per_label {
            if k > 1 {
                ended[l as usize] = true;
            }
        }
        let mut node_of = vec![usize::MAX; groups.len()];
        for (gi, &s) in group_seg.iter().enumerate() {
            if s != NONE {
                node_of[gi] = nodes.len();
                nodes.push(Node {
                    seg: s,
                    bin: b,
                    count: 0,
                    sum: Vector3::zeros(),
                    sumsq: 0.0,
                });
            }
        }
        for (k, &p) in range.iter().enumerate() {
            let gi = group_of[k];
            let s = group_seg[gi];
            seg_of[p as usize] = s;
            let nd = &mut nodes[node_of[gi]];
            let c = points[p as usize].coords;
            nd.count += 1;
            nd.sum += c;
            nd.sumsq += c.norm_squared();
        }
        // Rejoins: components holding several segments.
        let mut by_comp: HashMap<u32, Vec<u32>> = HashMap::new();
        for (gi, &(c, _)) in groups.iter().enumerate() {
            if group_seg[gi] != NONE {
                by_comp.entry(c).or_default().push(group_seg[gi]);
            }
        }
        for (_, segs) in by_comp {
            if segs.len() >= 2 && segs.len() <= 8 {
                for a in 0..segs.len() {
                    for bb in a + 1..segs.len() {
                        let key = (segs[a].min(segs[bb]), segs[a].max(segs[bb]));
                        *rejoin_bins.entry(key).or_insert(0) += 1;
                    }
                }
            }
        }
        start = end;
    }
    let ns = parent.len();
    let mut g_start = vec![f64::INFINITY; ns];
    let mut g_end = vec![f64::NEG_INFINITY; ns];
    let mut count = vec![0u32; ns];
    for i in 0..n {
        let s = seg_of[i];
        if s != NONE {
            let s = s as usize;
            g_start[s] = g_start[s].min(g[i]);
            g_end[s] = g_end[s].max(g[i]);
            count[s] += 1;
        }
    }
    for s in 0..ns {
        if count[s] == 0 {
            g_start[s] = 0.0;
            g_end[s] = 0.0;
        }
    }
    let mut rejoins: Vec<(u32, u32, u32)> = rejoin_bins
        .into_iter()
        .map(|((a, b), c)| (a, b, c))
        .collect();
    rejoins.sort_unstable();
    let mut bins = vec![0u32; ns];
    for nd in &nodes {
        bins[nd.seg as usize] += 1;
    }
    Skeleton {
        seg_of,
        parent,
        g_start,
        g_end,
        count,
        nodes,
        rejoins,
        bins,
    }
}

/// The bin of `order[start]` and the end of its run in `order` (sorted by
/// geodesic distance, so a bin's points are contiguous).
fn bin_run(order: &[u32], start: usize, bin: &impl Fn(usize) -> u32) -> (u32, usize) {
    let b = bin(order[start] as usize);
    let mut end = start;
    while end < order.len() && bin(order[end] as usize) == b {
        end += 1;
    }
    (b, end)
}

/// Component of every point of `order` (sorted by geodesic distance)
/// within its bin: the points of bin `b` joined by graph edges among the
/// points up to `window` bins past the bin's end. With `window` 0 a bin's
/// components are its own; with 0.5 a gap that closes again within half a
/// bin is no split (random sampling at a few points across a bin leaves
/// such gaps all along a leaf). Component ids are unique within a bin only.
fn bin_components(
    graph: &Graph,
    g: &[f64],
    order: &[u32],
    bin: &impl Fn(usize) -> u32,
    delta: f64,
    window: f64,
) -> Vec<u32> {
    let n = g.len();
    let mut comp = vec![NONE; n];
    let mut loc = vec![NONE; n];
    let mut start = 0;
    while start < order.len() {
        let (b, end) = bin_run(order, start, bin);
        let mut wend = end;
        if window > 0.0 {
            let lim = (b as f64 + 1.0 + window) * delta;
            while wend < order.len() && g[order[wend] as usize] < lim {
                wend += 1;
            }
        }
        let win = &order[start..wend];
        for (k, &p) in win.iter().enumerate() {
            loc[p as usize] = k as u32;
        }
        let mut uf = UnionFind::new(win.len());
        for &p in win {
            let i = p as usize;
            for (j, _) in graph.neighbors(i) {
                if j > i && loc[j] != NONE {
                    uf.union(loc[i], loc[j]);
                }
            }
        }
        for &p in &order[start..end] {
            comp[p as usize] = uf.find(loc[p as usize]);
        }
        for &p in win {
            loc[p as usize] = NONE;
        }
        start = end;
    }
    comp
}

/// When a child branch counts as a part of its own at its parent's
/// junction (see [`significant`]).
pub struct SplitRule {
    /// The child must be longer than this many times the width where it
    /// parts from its parent.
    pub split_ratio: f64,
    /// Smallest width used for that (the stem diameter, or 0).
    pub width_floor: f64,
    /// The child must be at least twice this long (the shortest tip kept).
    pub l_min: f64,
    /// Smallest subtree, in working points.
    pub min_points: u64,
}

/// Whether child `c` of `tree` is long and big enough to be split off at
/// its parent's junction: its subtree's geodesic length is at least
/// `split_ratio` × max(the width of the parent's last slice before the
/// child's first bin `b0`, `width_floor`) and 2 `l_min`, and it holds at
/// least `min_points` working points (`points`). `parent` holds the
/// parent's slices in bin order, read through `bin` and `width`.
#[allow(clippy::too_many_arguments)]
pub fn significant<S>(
    tree: &Tree,
    c: u32,
    b0: u32,
    parent: &[S],
    bin: impl Fn(&S) -> u32,
    width: impl Fn(&S) -> f64,
    points: u64,
    rule: &SplitRule,
) -> bool {
    let w = if tree.parent[c as usize] == NONE {
        0.0
    } else {
        parent
            .iter()
            .rev()
            .find(|s| bin(s) < b0)
            .or(parent.last())
            .map_or(0.0, width)
    };
    significant_at(tree, c, w, points, rule)
}

/// [`significant`] against a given width `w` where the child parts.
pub fn significant_at(tree: &Tree, c: u32, w: f64, points: u64, rule: &SplitRule) -> bool {
    let len = tree.sub_end[c as usize] - tree.g_start[c as usize];
    len >= rule.split_ratio * w.max(rule.width_floor)
        && len >= 2.0 * rule.l_min
        && points >= rule.min_points
}

/// The simplified segment tree: segments merged into representatives.
pub struct Tree {
    /// Representative of every segment.
    pub rep: Vec<u32>,
    /// Alive (representative) segments.
    pub alive: Vec<u32>,
    /// Alive children of every alive segment (empty otherwise).
    pub children: Vec<Vec<u32>>,
    /// Alive parent of every alive segment ([`NONE`] for the root).
    pub parent: Vec<u32>,
    /// Number of tips (childless alive segments) in every alive subtree.
    pub tips: Vec<u32>,
    /// Smallest geodesic distance of every alive segment (incl. merged).
    pub g_start: Vec<f64>,
    /// Largest geodesic distance over every alive subtree.
    pub sub_end: Vec<f64>,
}

impl Tree {
    /// The alive segments of the subtree rooted at `r` (`r` first).
    pub fn subtree(&self, r: u32) -> Vec<u32> {
        let mut out = Vec::new();
        let mut stack = vec![r];
        while let Some(s) = stack.pop() {
            out.push(s);
            stack.extend(self.children[s as usize].iter().copied());
        }
        out
    }

    /// Working points of every alive subtree, given each alive segment's own.
    pub fn subtree_points(&self, own: impl Fn(u32) -> u64) -> HashMap<u32, u64> {
        let mut sub: HashMap<u32, u64> = HashMap::new();
        for &s in self.alive.iter().rev() {
            let kids: u64 = self.children[s as usize]
                .iter()
                .map(|k| sub.get(k).copied().unwrap_or(0))
                .sum();
            sub.insert(s, own(s) + kids);
        }
        sub
    }
}

/// Simplifies the skeleton's tree: absorbs short or small tip branches into
/// their parent, merges chains, then merges sibling tips that rejoin (the
/// two sides of a hole).
pub fn simplify(sk: &Skeleton, l_min: f64, p_min: u32) -> Tree {
    // Fraction of the shorter branch's bins the two must share.
    let lasting_fraction = 0.6;
    let ns = sk.parent.len();
    let mut uf = UnionFind::new(ns);
    let mut orig_children: Vec<Vec<u32>> = vec![Vec::new(); ns];
    for s in 1..ns {
        let p = sk.parent[s];
        if p != NONE {
            orig_children[p as usize].push(s as u32);
        }
    }
    let mut sub_end = sk.g_end.clone();
    let mut sub_count: Vec<u64> = sk.count.iter().map(|&c| c as u64).collect();
    let mut alive_children: Vec<Vec<u32>> = vec![Vec::new(); ns];
    for s in (0..ns).rev() {
        for &c in &orig_children[s] {
            sub_end[s] = sub_end[s].max(sub_end[c as usize]);
            sub_count[s] += sub_count[c as usize];
        }
        let mut kids: Vec<u32> = Vec::new();
        for &c in &orig_children[s] {
            let cu = c as usize;
            if alive_children[cu].is_empty()
                && (sub_end[cu] - sk.g_start[cu] < l_min || sub_count[cu] < p_min as u64)
            {
                uf.union(s as u32, c);
            } else {
                kids.push(c);
            }
        }
        if kids.len() == 1 {
            let c = kids[0];
            uf.union(s as u32, c);
            kids = std::mem::take(&mut alive_children[c as usize]);
        }
        alive_children[s] = kids;
    }
    let mut tree = finish(sk, &mut uf);
    // Rejoining sibling tips (both sides of a hole, or of a gap in the
    // sampling) are one branch.
    let mut changed = false;
    for &(a, b, shared) in &sk.rejoins {
        let (ra, rb) = (uf.find(a), uf.find(b));
        if ra == rb {
            continue;
        }
        let (pa, pb) = (tree.parent[ra as usize], tree.parent[rb as usize]);
        if pa == NONE || pa != pb {
            continue;
        }
        // Single tips that touch again, or branches that stay joined over
        // most of their common length (the two sides of a hole running on
        // to the tip as one band).
        let lasting = shared >= 3
            && shared as f64
                >= lasting_fraction * sk.bins[a as usize].min(sk.bins[b as usize]) as f64;
        if (tree.tips[ra as usize] == 1 && tree.tips[rb as usize] == 1) || lasting {
            uf.union(ra, rb);
            changed = true;
        }
    }
    if changed {
        tree = finish(sk, &mut uf);
        // Parents left with a single child absorb it.
        loop {
            let mut any = false;
            for &s in &tree.alive.clone() {
                if tree.children[s as usize].len() == 1 {
                    uf.union(s, tree.children[s as usize][0]);
                    any = true;
                }
            }
            if !any {
                break;
            }
            tree = finish(sk, &mut uf);
        }
    }
    tree
}

fn finish(sk: &Skeleton, uf: &mut UnionFind) -> Tree {
    let ns = sk.parent.len();
    let rep: Vec<u32> = (0..ns as u32).map(|s| uf.find(s)).collect();
    let alive: Vec<u32> = (0..ns as u32).filter(|&s| rep[s as usize] == s).collect();
    let mut parent = vec![NONE; ns];
    let mut children: Vec<Vec<u32>> = vec![Vec::new(); ns];
    let mut g_start = vec![f64::INFINITY; ns];
    for (s, &r) in rep.iter().enumerate() {
        if sk.count[s] > 0 {
            g_start[r as usize] = g_start[r as usize].min(sk.g_start[s]);
        }
    }
    for &s in &alive {
        if s == 0 {
            continue;
        }
        // Alive parent: the representative of the first original ancestor
        // outside this segment's merged set.
        let mut p = sk.parent[s as usize];
        while p != NONE && rep[p as usize] == s {
            p = sk.parent[p as usize];
        }
        if p != NONE {
            let rp = rep[p as usize];
            parent[s as usize] = rp;
            children[rp as usize].push(s);
        }
    }
    // Merged siblings may carry original segments whose parents are inside
    // other merged sets; the walk above uses the representative's own chain.
    let mut tips = vec![0u32; ns];
    let mut sub_end = vec![f64::NEG_INFINITY; ns];
    for (s, &r) in rep.iter().enumerate() {
        if sk.count[s] > 0 {
            sub_end[r as usize] = sub_end[r as usize].max(sk.g_end[s]);
        }
    }
    for &s in alive.iter().rev() {
        let su = s as usize;
        if children[su].is_empty() {
            tips[su] = 1;
        }
        let p = parent[su];
        if p != NONE {
            tips[p as usize] += tips[su];
            sub_end[p as usize] = sub_end[p as usize].max(sub_end[su]);
        }
    }
    Tree {
        rep,
        alive,
        children,
        parent,
        tips,
        g_start,
        sub_end,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bin 0 holds two pairs of points with no edge between them; one pair
    /// is joined through a point 0.2 bins past the bin (a sampling gap that
    /// closes at once), the other only 0.8 bins past it.
    fn gap_case() -> (Graph, Vec<f64>, Vec<u32>) {
        // 0, 1: bin 0, joined by 2 (g 1.2); 3, 4: bin 0, joined by 5 (g 1.8).
        let g: Vec<f64> = vec![0.5, 0.6, 1.2, 0.5, 0.6, 1.8];
        let edges = vec![(0, 2, 1.0), (1, 2, 1.0), (3, 5, 1.0), (4, 5, 1.0)];
        let graph = Graph::from_edges(g.len(), edges);
        let mut order: Vec<u32> = (0..g.len() as u32).collect();
        order.sort_by(|&a, &b| g[a as usize].total_cmp(&g[b as usize]).then(a.cmp(&b)));
        (graph, g, order)
    }

    #[test]
    fn a_gap_that_closes_within_the_window_is_no_split() {
        let (graph, g, order) = gap_case();
        let bin = |i: usize| g[i] as u32;
        let c0 = bin_components(&graph, &g, &order, &bin, 1.0, 0.0);
        assert_ne!(c0[0], c0[1]);
        assert_ne!(c0[3], c0[4]);
        let c = bin_components(&graph, &g, &order, &bin, 1.0, 0.5);
        assert_eq!(c[0], c[1], "joined 0.2 bins past the bin");
        assert_ne!(c[3], c[4], "joined only 0.8 bins past the bin");
        assert_ne!(c[0], c[3]);
        let c = bin_components(&graph, &g, &order, &bin, 1.0, 1.0);
        assert_eq!(c[3], c[4]);
    }

    #[test]
    fn the_window_removes_the_transient_branches() {
        let (graph, g, _) = gap_case();
        let points: Vec<Point3<f64>> = g.iter().map(|&x| Point3::new(x, 0.0, 0.0)).collect();
        // Shortest-path predecessors: bin-0 points are sources.
        let pred = vec![NONE, NONE, 0, NONE, NONE, 3];
        // Without the window bin 0 holds four components of the root: four
        // child branches; with it, three (0+1, 3, 4).
        assert_eq!(build(&points, &graph, &g, &pred, 1.0, 0.0).parent.len(), 5);
        assert_eq!(build(&points, &graph, &g, &pred, 1.0, 0.5).parent.len(), 4);
    }

    #[test]
    fn an_ended_segment_never_resumes_past_its_children() {
        // 0 → 1 (bins 0, 1) split in bin 2 into 2 and 3 (no edge between).
        // In bin 3, 4 and 6 hang from 1 over edges that skip bin 2: 4 alone
        // (a branch of its own from the junction), 6 beside 5, which
        // continues 2.
        let g: Vec<f64> = vec![0.5, 1.5, 2.5, 2.5, 3.5, 3.5, 3.6];
        let points: Vec<Point3<f64>> = (0..g.len())
            .map(|i| Point3::new(g[i], i as f64, 0.0))
            .collect();
        let edges = vec![
            (0, 1, 1.0),
            (1, 2, 1.0),
            (1, 3, 1.0),
            (1, 4, 2.0),
            (2, 5, 1.0),
            (1, 6, 2.1),
            (5, 6, 1.0),
        ];
        let graph = Graph::from_edges(g.len(), edges);
        let pred = vec![NONE, 0, 1, 1, 1, 2, 1];
        let sk = build(&points, &graph, &g, &pred, 1.0, 0.0);
        let root = sk.seg_of[1];
        assert_eq!(sk.seg_of[0], root);
        assert_ne!(sk.seg_of[2], sk.seg_of[3]);
        assert_eq!(sk.parent[sk.seg_of[2] as usize], root);
        let s4 = sk.seg_of[4];
        assert_ne!(s4, root, "the split segment resumed");
        assert_eq!(sk.parent[s4 as usize], root);
        assert!(s4 != sk.seg_of[2] && s4 != sk.seg_of[3]);
        assert_eq!(sk.seg_of[6], sk.seg_of[5], "joins the child beside it");
        assert_eq!(sk.seg_of[5], sk.seg_of[2]);
        // Every node belongs to a real segment.
        assert!(sk.nodes.iter().all(|n| n.seg != NONE && n.count > 0));
    }

    #[test]
    fn significance_uses_the_parting_width_and_the_floor() {
        // Root 0 with children 1 (long) and 2 (short).
        let tree = Tree {
            rep: vec![0, 1, 2],
            alive: vec![0, 1, 2],
            children: vec![vec![1, 2], vec![], vec![]],
            parent: vec![NONE, 0, 0],
            tips: vec![2, 1, 1],
            g_start: vec![0.0, 10.0, 10.0],
            sub_end: vec![30.0, 30.0, 13.0],
        };
        // Parent slices (bin, width): the last one before bin 10 is 2.0.
        let parent = [(8u32, 1.0), (9, 2.0), (12, 9.0)];
        let rule = |floor: f64| SplitRule {
            split_ratio: 4.0,
            width_floor: floor,
            l_min: 1.0,
            min_points: 50,
        };
        let sig = |c: u32, floor: f64, pts: u64| {
            significant(&tree, c, 10, &parent, |s| s.0, |s| s.1, pts, &rule(floor))
        };
        assert!(sig(1, 0.0, 50)); // 20 >= 4 x 2
        assert!(!sig(1, 6.0, 50)); // 20 < 4 x 6 (floor)
        assert!(!sig(1, 0.0, 49)); // too few points
        assert!(!sig(2, 0.0, 50)); // 3 < 4 x 2
    }
}
