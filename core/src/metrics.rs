//! Segmentation quality metrics: adjusted Rand index (Hubert & Arabie 1985),
//! per-instance IoU with optimal one-to-one matching (Hungarian algorithm),
//! and instance-count error.
//!
//! Labels are plain integers; which label value means "ignore" is the
//! caller's choice (filter the points first).

use std::collections::HashMap;

/// Contingency table of two labelings of the same points.
#[derive(Debug, Clone)]
struct Contingency {
    /// `table[(i, j)]` = points with truth class `i` and prediction class `j`.
    cells: HashMap<(usize, usize), u64>,
    truth_sizes: Vec<u64>,
    pred_sizes: Vec<u64>,
}

fn dense_ids(labels: &[i64]) -> (Vec<usize>, Vec<i64>) {
    let mut map: HashMap<i64, usize> = HashMap::new();
    let mut ids = Vec::new();
    let dense = labels
        .iter()
        .map(|&l| {
            *map.entry(l).or_insert_with(|| {
                ids.push(l);
                ids.len() - 1
            })
        })
        .collect();
    (dense, ids)
}

impl Contingency {
    fn new(truth: &[i64], pred: &[i64]) -> Contingency {
        assert_eq!(truth.len(), pred.len(), "labelings must have equal length");
        let (t, truth_ids) = dense_ids(truth);
        let (p, pred_ids) = dense_ids(pred);
        let mut cells = HashMap::new();
        let mut truth_sizes = vec![0u64; truth_ids.len()];
        let mut pred_sizes = vec![0u64; pred_ids.len()];
        for (&a, &b) in t.iter().zip(&p) {
            *cells.entry((a, b)).or_insert(0) += 1;
            truth_sizes[a] += 1;
            pred_sizes[b] += 1;
        }
        Contingency {
            cells,
            truth_sizes,
            pred_sizes,
        }
    }
}

fn comb2(n: u64) -> f64 {
    let n = n as f64;
    n * (n - 1.0) / 2.0
}

/// Adjusted Rand index of two labelings of the same points, in `[-1, 1]`
/// (1 = identical partitions up to renaming, ~0 = chance).
///
/// Follows Hubert & Arabie (1985). Degenerate cases, where the expected and
/// maximum index coincide (e.g. both labelings put every point in one
/// cluster, or fewer than two points), return 1.0 when the partitions are
/// identical and 0.0 otherwise, as scikit-learn does.
///
/// Panics if the slices differ in length.
pub fn adjusted_rand_index(truth: &[i64], pred: &[i64]) -> f64 {
    let n = truth.len() as u64;
    if n < 2 {
        return 1.0;
    }
    let c = Contingency::new(truth, pred);
    let index: f64 = c.cells.values().map(|&v| comb2(v)).sum();
    let a: f64 = c.truth_sizes.iter().map(|&v| comb2(v)).sum();
    let b: f64 = c.pred_sizes.iter().map(|&v| comb2(v)).sum();
    let total = comb2(n);
    let expected = a * b / total;
    let max = 0.5 * (a + b);
    let denom = max - expected;
    if denom.abs() < 1e-12 * total.max(1.0) {
        // Both partitions trivial in the same way.
        return if (index - max).abs() < 1e-9 { 1.0 } else { 0.0 };
    }
    (index - expected) / denom
}

/// One matched pair of a truth instance and a predicted instance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InstanceMatch {
    /// Truth label.
    pub truth: i64,
    /// Predicted label, `None` when the truth instance is unmatched.
    pub pred: Option<i64>,
    /// Intersection over union (0 when unmatched).
    pub iou: f64,
    /// Points of the truth instance.
    pub truth_points: u64,
}

/// Result of matching predicted instances to truth instances.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InstanceMatching {
    /// One entry per truth instance, in increasing truth label order.
    pub matches: Vec<InstanceMatch>,
    /// Predicted instances not matched to any truth instance.
    pub unmatched_pred: Vec<i64>,
    /// Mean IoU over truth instances (unmatched count as 0).
    pub mean_iou: f64,
    /// Predicted instance count minus truth instance count.
    pub count_error: i64,
}

/// Matches predicted instances to truth instances one-to-one so that the
/// total IoU is maximal (Hungarian algorithm), ignoring points whose truth
/// or prediction equals `ignore` (e.g. 0 for "not a leaf"): they are left
/// out of both instance sets but still count in the union of the instance
/// they belong to.
///
/// Panics if the slices differ in length.
pub fn match_instances(truth: &[i64], pred: &[i64], ignore: Option<i64>) -> InstanceMatching {
    assert_eq!(truth.len(), pred.len(), "labelings must have equal length");
    let keep = |l: i64| Some(l) != ignore;
    let mut t_ids: Vec<i64> = truth.iter().copied().filter(|&l| keep(l)).collect();
    t_ids.sort_unstable();
    t_ids.dedup();
    let mut p_ids: Vec<i64> = pred.iter().copied().filter(|&l| keep(l)).collect();
    p_ids.sort_unstable();
    p_ids.dedup();
    let t_index: HashMap<i64, usize> = t_ids.iter().enumerate().map(|(i, &l)| (l, i)).collect();
    let p_index: HashMap<i64, usize> = p_ids.iter().enumerate().map(|(i, &l)| (l, i)).collect();
    let mut t_size = vec![0u64; t_ids.len()];
    let mut p_size = vec![0u64; p_ids.len()];
    let mut inter: HashMap<(usize, usize), u64> = HashMap::new();
    for (&a, &b) in truth.iter().zip(pred) {
        let ta = t_index.get(&a).copied();
        let pb = p_index.get(&b).copied();
        if let Some(i) = ta {
            t_size[i] += 1;
        }
        if let Some(j) = pb {
            p_size[j] += 1;
        }
        if let (Some(i), Some(j)) = (ta, pb) {
            *inter.entry((i, j)).or_insert(0) += 1;
        }
    }
    let (nt, np) = (t_ids.len(), p_ids.len());
    let mut iou = vec![vec![0.0; np]; nt];
    for (&(i, j), &v) in &inter {
        iou[i][j] = v as f64 / (t_size[i] + p_size[j] - v) as f64;
    }
    let assignment = hungarian_max(&iou, nt, np);
    let mut matched_pred = vec![false; np];
    let mut matches = Vec::with_capacity(nt);
    for i in 0..nt {
        let (pred, v) = match assignment[i] {
            Some(j) if iou[i][j] > 0.0 => {
                matched_pred[j] = true;
                (Some(p_ids[j]), iou[i][j])
            }
            _ => (None, 0.0),
        };
        matches.push(InstanceMatch {
            truth: t_ids[i],
            pred,
            iou: v,
            truth_points: t_size[i],
        });
    }
    let mean_iou = if nt == 0 {
        if np == 0 {
            1.0
        } else {
            0.0
        }
    } else {
        matches.iter().map(|m| m.iou).sum::<f64>() / nt as f64
    };
    InstanceMatching {
        matches,
        unmatched_pred: (0..np)
            .filter(|&j| !matched_pred[j])
            .map(|j| p_ids[j])
            .collect(),
        mean_iou,
        count_error: np as i64 - nt as i64,
    }
}

/// Maximum-weight assignment on an `n × m` weight matrix (rows to distinct
/// columns); `result[i]` is row `i`'s column or `None` when `n > m` leaves it
/// out. O(k³) with k = max(n, m) (Kuhn–Munkres with potentials).
pub fn hungarian_max(w: &[Vec<f64>], n: usize, m: usize) -> Vec<Option<usize>> {
    let k = n.max(m);
    if k == 0 {
        return vec![];
    }
    let maxw = w
        .iter()
        .flat_map(|r| r.iter().copied())
        .fold(0.0f64, f64::max);
    // Cost matrix (minimisation), padded square with zero-weight dummies.
    let cost = |i: usize, j: usize| -> f64 {
        if i < n && j < m {
            maxw - w[i][j]
        } else {
            maxw
        }
    };
    // 1-indexed potentials formulation (e-maxx).
    let inf = f64::INFINITY;
    let mut u = vec![0.0; k + 1];
    let mut v = vec![0.0; k + 1];
    let mut p = vec![0usize; k + 1];
    let mut way = vec![0usize; k + 1];
    for i in 1..=k {
        p[0] = i;
        let mut j0 = 0usize;
        let mut minv = vec![inf; k + 1];
        let mut used = vec![false; k + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0usize;
            for j in 1..=k {
                if !used[j] {
                    let cur = cost(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=k {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut result = vec![None; n];
    for (j, &i) in p.iter().enumerate().skip(1) {
        if i >= 1 && i <= n && j <= m {
            result[i - 1] = Some(j - 1);
        }
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ari_identical_and_renamed() {
        let a = [0, 0, 1, 1, 2, 2];
        let b = [5, 5, 9, 9, 7, 7];
        assert!((adjusted_rand_index(&a, &b) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ari_hand_computed() {
        // truth {0,0,0,1,1,1}, pred {0,0,1,1,2,2}
        // contingency: [2,1,0],[0,1,2]; sum C(nij,2) = 1+0+0+0+0+1 = 2
        // a = C(3,2)*2 = 6; b = C(2,2)*3 = 3; total = C(6,2) = 15
        // expected = 6*3/15 = 1.2; max = 4.5; ARI = (2-1.2)/(4.5-1.2) = 0.8/3.3
        let t = [0, 0, 0, 1, 1, 1];
        let p = [0, 0, 1, 1, 2, 2];
        let want = 0.8 / 3.3;
        assert!((adjusted_rand_index(&t, &p) - want).abs() < 1e-12);
        // symmetric
        assert!((adjusted_rand_index(&p, &t) - want).abs() < 1e-12);
    }

    #[test]
    fn ari_sklearn_reference_values() {
        // sklearn.metrics.adjusted_rand_score([0,0,1,2],[0,0,1,1]) = 0.5714285714285715
        let v = adjusted_rand_index(&[0, 0, 1, 2], &[0, 0, 1, 1]);
        assert!((v - 0.5714285714285715).abs() < 1e-12, "{v}");
        // adjusted_rand_score([0,0,1,1],[0,1,0,1]) = -0.5
        let v = adjusted_rand_index(&[0, 0, 1, 1], &[0, 1, 0, 1]);
        assert!((v + 0.5).abs() < 1e-12, "{v}");
    }

    #[test]
    fn ari_degenerate() {
        assert_eq!(adjusted_rand_index(&[], &[]), 1.0);
        assert_eq!(adjusted_rand_index(&[3], &[4]), 1.0);
        assert_eq!(adjusted_rand_index(&[1, 1, 1], &[2, 2, 2]), 1.0);
        // all singletons both sides
        assert_eq!(adjusted_rand_index(&[1, 2, 3], &[4, 5, 6]), 1.0);
        // one cluster vs all singletons
        assert_eq!(adjusted_rand_index(&[1, 1, 1], &[1, 2, 3]), 0.0);
    }

    #[test]
    fn hungarian_beats_greedy() {
        // greedy would take (0,0)=0.9 then (1,1)=0.1: total 1.0; optimum is 0.8+0.8
        let w = vec![vec![0.9, 0.8], vec![0.8, 0.1]];
        let a = hungarian_max(&w, 2, 2);
        assert_eq!(a, vec![Some(1), Some(0)]);
    }

    #[test]
    fn hungarian_rectangular_against_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let n = rng.random_range(1..6);
            let m = rng.random_range(1..6);
            let w: Vec<Vec<f64>> = (0..n)
                .map(|_| (0..m).map(|_| rng.random::<f64>()).collect())
                .collect();
            let a = hungarian_max(&w, n, m);
            let got: f64 = a
                .iter()
                .enumerate()
                .filter_map(|(i, j)| j.map(|j| w[i][j]))
                .sum();
            // distinct columns
            let mut cols: Vec<usize> = a.iter().flatten().copied().collect();
            let len = cols.len();
            cols.sort();
            cols.dedup();
            assert_eq!(cols.len(), len);
            assert_eq!(len, n.min(m));
            let best = brute(&w, 0, &mut vec![false; m]);
            assert!((got - best).abs() < 1e-9, "{got} vs {best}");
        }
        fn brute(w: &[Vec<f64>], i: usize, used: &mut Vec<bool>) -> f64 {
            if i == w.len() {
                return 0.0;
            }
            let mut best = brute(w, i + 1, used); // row left out
            for j in 0..used.len() {
                if !used[j] {
                    used[j] = true;
                    best = best.max(w[i][j] + brute(w, i + 1, used));
                    used[j] = false;
                }
            }
            best
        }
    }

    #[test]
    fn instance_matching_hand_computed() {
        // truth leaves 1 (4 pts), 2 (2 pts); 0 = ignore
        let t = [1, 1, 1, 1, 2, 2, 0, 0];
        let p = [7, 7, 7, 8, 8, 8, 0, 9];
        let m = match_instances(&t, &p, Some(0));
        // leaf1 vs 7: inter 3, union 4 → 0.75; leaf2 vs 8: inter 2, union 3 → 2/3
        assert_eq!(m.matches[0].pred, Some(7));
        assert!((m.matches[0].iou - 0.75).abs() < 1e-12);
        assert_eq!(m.matches[1].pred, Some(8));
        assert!((m.matches[1].iou - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(m.unmatched_pred, vec![9]);
        assert_eq!(m.count_error, 1);
        assert!((m.mean_iou - (0.75 + 2.0 / 3.0) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn instance_matching_empty() {
        let m = match_instances(&[0, 0], &[0, 0], Some(0));
        assert!(m.matches.is_empty());
        assert_eq!(m.mean_iou, 1.0);
        assert_eq!(m.count_error, 0);
    }
}
