//! k-means on the point coordinates — a baseline of the thesis's comparison.
//!
//! Lloyd's algorithm seeded by k-means++ (Arthur & Vassilvitskii 2007) from a
//! ChaCha8 stream of [`KmeansOptions::seed`]. **Deterministic**: the same
//! input and options give the same labels whatever the number of threads
//! (assignments are per point; centre sums are reduced over fixed chunks in
//! a fixed order). An emptied cluster is re-seeded at the point farthest
//! from its centre.
//!
//! With `k` unset, it is chosen by the **mean silhouette** over
//! `k_min..=k_max`, computed on a deterministic subsample of
//! [`KmeansOptions::sample`] points (k-means is run on the subsample for
//! every candidate `k`; the full cloud is then clustered once with the
//! winner).
//!
//! Clusters are mapped to stem and leaves as for [`super::euclidean`]
//! ([`super::euclidean::map_clusters`]). k-means has no noise: every finite
//! point gets a cluster; non-finite points are noise (organ 0).

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::euclidean::{map_clusters, up_axis, NOISE};
use super::Segmentation;
use crate::error::{Error, Result};

/// Points per chunk of the deterministic parallel reductions.
const CHUNK: usize = 8192;

/// Options of [`segment`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct KmeansOptions {
    /// Number of clusters; `None` = chosen by silhouette in
    /// `k_min..=k_max`.
    pub k: Option<usize>,
    /// Smallest candidate `k` of the automatic choice (≥ 2).
    pub k_min: usize,
    /// Largest candidate `k` of the automatic choice.
    pub k_max: usize,
    /// Subsample size of the automatic choice.
    pub sample: usize,
    /// Seed of the k-means++ initialisation and the subsample.
    pub seed: u64,
    /// Maximum number of Lloyd iterations.
    pub max_iter: usize,
    /// The plant's up direction; `None` = `+z`.
    pub up: Option<Vector3<f64>>,
}

impl Default for KmeansOptions {
    fn default() -> Self {
        KmeansOptions {
            k: None,
            k_min: 2,
            k_max: 30,
            sample: 2000,
            seed: 0,
            max_iter: 100,
            up: None,
        }
    }
}

impl KmeansOptions {
    /// Options with a fixed `k` and the other defaults.
    pub fn with_k(k: usize) -> Self {
        KmeansOptions {
            k: Some(k),
            ..Default::default()
        }
    }

    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if self.k == Some(0) {
            return Err(Error::option("k", "must be at least 1"));
        }
        if self.k.is_none() {
            if self.k_min < 2 {
                return Err(Error::option(
                    "k_min",
                    "must be at least 2 (the silhouette needs two clusters)",
                ));
            }
            if self.k_max < self.k_min {
                return Err(Error::option(
                    "k_max",
                    format!("must be >= k_min ({}), got {}", self.k_min, self.k_max),
                ));
            }
            if self.sample < 2 {
                return Err(Error::option("sample", "must be at least 2"));
            }
        }
        if self.max_iter == 0 {
            return Err(Error::option("max_iter", "must be at least 1"));
        }
        up_axis(self.up)?;
        Ok(())
    }
}

/// The result of [`kmeans`].
#[derive(Debug, Clone, PartialEq)]
pub struct Kmeans {
    /// Cluster of every point, `0..centers.len()`.
    pub labels: Vec<u32>,
    /// Cluster centres.
    pub centers: Vec<Point3<f64>>,
    /// Sum of squared distances of the points to their centres.
    pub inertia: f64,
    /// Lloyd iterations run.
    pub iterations: usize,
}

fn nearest_center(p: &Point3<f64>, centers: &[Point3<f64>]) -> (u32, f64) {
    let mut best = (0u32, f64::INFINITY);
    for (c, q) in centers.iter().enumerate() {
        let d = (p - q).norm_squared();
        if d < best.1 {
            best = (c as u32, d);
        }
    }
    best
}

/// Deterministic parallel sum of `f(i)` over `0..n`.
fn det_sum(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    let parts: Vec<f64> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| (c * CHUNK..((c + 1) * CHUNK).min(n)).map(&f).sum())
        .collect();
    parts.iter().sum()
}

/// k-means++ seeding.
fn seed_centers(points: &[Point3<f64>], k: usize, rng: &mut ChaCha8Rng) -> Vec<Point3<f64>> {
    let n = points.len();
    let mut centers = vec![points[rng.random_range(0..n)]];
    let mut d2: Vec<f64> = points
        .par_iter()
        .map(|p| (p - centers[0]).norm_squared())
        .collect();
    while centers.len() < k {
        let total = det_sum(n, |i| d2[i]);
        let next = if total > 0.0 {
            let target = rng.random::<f64>() * total;
            let mut acc = 0.0;
            let mut pick = n - 1;
            for (i, &d) in d2.iter().enumerate() {
                acc += d;
                if acc > target && d > 0.0 {
                    pick = i;
                    break;
                }
            }
            pick
        } else {
            // Every point coincides with a centre: any point will do.
            rng.random_range(0..n)
        };
        let c = points[next];
        centers.push(c);
        d2.par_iter_mut()
            .zip(points.par_iter())
            .for_each(|(d, p)| *d = d.min((p - c).norm_squared()));
    }
    centers
}

/// Lloyd's k-means of finite `points` with `k ≥ 1` clusters (clamped to the
/// number of points), k-means++ seeded from `seed`. Empty input gives an
/// empty result. Deterministic (see the [module docs](self)).
pub fn kmeans(points: &[Point3<f64>], k: usize, seed: u64, max_iter: usize) -> Kmeans {
    let n = points.len();
    let k = k.min(n);
    if n == 0 || k == 0 {
        return Kmeans {
            labels: Vec::new(),
            centers: Vec::new(),
            inertia: 0.0,
            iterations: 0,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut centers = seed_centers(points, k, &mut rng);
    let mut labels = vec![u32::MAX; n];
    let mut iterations = 0;
    for _ in 0..max_iter {
        iterations += 1;
        let changed: usize = labels
            .par_iter_mut()
            .zip(points.par_iter())
            .map(|(l, p)| {
                let (c, _) = nearest_center(p, &centers);
                let ch = usize::from(*l != c);
                *l = c;
                ch
            })
            .sum();
        if changed == 0 {
            break;
        }
        // Centre sums over fixed chunks, reduced in chunk order.
        let parts: Vec<(Vec<Vector3<f64>>, Vec<usize>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut s = vec![Vector3::zeros(); k];
                let mut m = vec![0usize; k];
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    s[labels[i] as usize] += points[i].coords;
                    m[labels[i] as usize] += 1;
                }
                (s, m)
            })
            .collect();
        let mut sum = vec![Vector3::zeros(); k];
        let mut cnt = vec![0usize; k];
        for (s, m) in parts {
            for c in 0..k {
                sum[c] += s[c];
                cnt[c] += m[c];
            }
        }
        for c in 0..k {
            if cnt[c] > 0 {
                centers[c] = Point3::from(sum[c] / cnt[c] as f64);
            } else {
                // Re-seed an emptied cluster at the worst-served point.
                let far = (0..n)
                    .into_par_iter()
                    .map(|i| ((points[i] - centers[labels[i] as usize]).norm_squared(), i))
                    .reduce(
                        || (f64::NEG_INFINITY, usize::MAX),
                        |a, b| {
                            if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                                b
                            } else {
                                a
                            }
                        },
                    );
                centers[c] = points[far.1];
            }
        }
    }
    // Final assignment to the final centres.
    labels
        .par_iter_mut()
        .zip(points.par_iter())
        .for_each(|(l, p)| *l = nearest_center(p, &centers).0);
    let inertia = det_sum(n, |i| {
        (points[i] - centers[labels[i] as usize]).norm_squared()
    });
    Kmeans {
        labels,
        centers,
        inertia,
        iterations,
    }
}

/// Mean silhouette coefficient (Rousseeuw 1987) of a labelling with labels
/// `0..k`: for each point `(b − a) / max(a, b)`, `a` its mean distance to
/// the rest of its cluster, `b` the smallest mean distance to another
/// cluster; 0 for points alone in their cluster. `O(n²)`: meant for
/// subsamples. Returns 0 for fewer than two clusters.
pub fn silhouette(points: &[Point3<f64>], labels: &[u32], k: usize) -> f64 {
    let n = points.len();
    if n < 2 || k < 2 {
        return 0.0;
    }
    let mut size = vec![0usize; k];
    for &l in labels {
        size[l as usize] += 1;
    }
    if size.iter().filter(|&&s| s > 0).count() < 2 {
        return 0.0;
    }
    let s: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| {
            let li = labels[i] as usize;
            if size[li] < 2 {
                return 0.0;
            }
            let mut sum = vec![0.0; k];
            for j in 0..n {
                sum[labels[j] as usize] += (points[i] - points[j]).norm();
            }
            let a = sum[li] / (size[li] - 1) as f64;
            let b = (0..k)
                .filter(|&c| c != li && size[c] > 0)
                .map(|c| sum[c] / size[c] as f64)
                .fold(f64::INFINITY, f64::min);
            let m = a.max(b);
            if m > 0.0 {
                (b - a) / m
            } else {
                0.0
            }
        })
        .collect();
    s.iter().sum::<f64>() / n as f64
}

/// The automatic `k`: the candidate with the highest mean silhouette on a
/// deterministic random subsample (ties: the smaller `k`). Also returns
/// `(k, silhouette)` for every candidate tried. `points` must be finite.
pub fn choose_k(points: &[Point3<f64>], opts: &KmeansOptions) -> (usize, Vec<(usize, f64)>) {
    let n = points.len();
    let m = opts.sample.min(n);
    let sample: Vec<Point3<f64>> = if m == n {
        points.to_vec()
    } else {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5eed_5a3b_1e00_0001);
        rand::seq::index::sample(&mut rng, n, m)
            .into_iter()
            .map(|i| points[i])
            .collect()
    };
    let hi = opts.k_max.min(m.saturating_sub(1));
    let scores: Vec<(usize, f64)> = (opts.k_min..=hi)
        .map(|k| {
            let km = kmeans(&sample, k, opts.seed, opts.max_iter);
            (k, silhouette(&sample, &km.labels, k))
        })
        .collect();
    let best = scores
        .iter()
        .copied()
        .fold(None::<(usize, f64)>, |b, (k, s)| match b {
            Some((_, bs)) if bs >= s => b,
            _ => Some((k, s)),
        })
        .map_or(1, |(k, _)| k);
    (best, scores)
}

/// k-means segmentation of `points` (see the [module docs](self)).
/// An empty cloud gives an empty segmentation.
pub fn segment(points: &[Point3<f64>], opts: &KmeansOptions) -> Result<Segmentation> {
    opts.validate()?;
    let t0 = Instant::now();
    let mut timings = BTreeMap::new();
    let mut notes = Vec::new();
    let mut parameters = BTreeMap::new();
    let finite: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].iter().all(|c| c.is_finite()))
        .collect();
    let pts: Vec<Point3<f64>> = finite.iter().map(|&i| points[i]).collect();
    let k = match opts.k {
        Some(k) => k,
        None => {
            let t = Instant::now();
            let (k, scores) = choose_k(&pts, opts);
            timings.insert("choose_k".into(), t.elapsed().as_secs_f64());
            if let Some(&(_, s)) = scores.iter().find(|(kk, _)| *kk == k) {
                parameters.insert("silhouette".into(), s);
            }
            notes.push(format!(
                "automatic k = {k} (best mean silhouette of k = {}..={} on {} points)",
                opts.k_min,
                opts.k_max,
                opts.sample.min(pts.len())
            ));
            k
        }
    };
    if k > pts.len() && !pts.is_empty() {
        notes.push(format!(
            "k = {k} exceeds the {} finite points; clamped",
            pts.len()
        ));
    }
    let t = Instant::now();
    let km = kmeans(&pts, k, opts.seed, opts.max_iter);
    timings.insert("kmeans".into(), t.elapsed().as_secs_f64());
    parameters.insert("k".into(), km.centers.len() as f64);
    parameters.insert("iterations".into(), km.iterations as f64);
    parameters.insert("inertia".into(), km.inertia);
    let mut labels = vec![NOISE; points.len()];
    for (j, &i) in finite.iter().enumerate() {
        labels[i] = km.labels[j];
    }
    let t = Instant::now();
    let mut seg = map_clusters(points, &labels, up_axis(opts.up)?, "kmeans");
    timings.insert("mapping".into(), t.elapsed().as_secs_f64());
    timings.insert("total".into(), t0.elapsed().as_secs_f64());
    let nonfinite = points.len() - finite.len();
    if nonfinite > 0 {
        notes.push(format!("{nonfinite} non-finite points were labelled noise"));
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

    fn blobs() -> Vec<Point3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut v = Vec::new();
        for c in 0..3 {
            for _ in 0..20_000 {
                v.push(Point3::new(
                    c as f64 * 4.0 + rng.random::<f64>(),
                    rng.random::<f64>(),
                    rng.random::<f64>(),
                ));
            }
        }
        v
    }

    #[test]
    fn independent_of_the_thread_count() {
        let pts = blobs();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| kmeans(&pts, 5, 11, 50))
        };
        let a = run(1);
        let b = run(3);
        assert_eq!(a, b);
        assert_eq!(a.centers.len(), 5);
        assert!(a.inertia > 0.0);
    }

    #[test]
    fn silhouette_prefers_the_true_k() {
        let pts = blobs();
        let (k, scores) = choose_k(&pts, &KmeansOptions::default());
        assert_eq!(k, 3, "{scores:?}");
        assert_eq!(scores.len(), 29);
    }

    #[test]
    fn small_and_degenerate_inputs() {
        assert!(kmeans(&[], 3, 0, 10).labels.is_empty());
        let one = [Point3::new(1.0, 1.0, 1.0)];
        let r = kmeans(&one, 3, 0, 10);
        assert_eq!(r.labels, vec![0]);
        assert_eq!(r.centers.len(), 1);
        let same = vec![Point3::new(1.0, 1.0, 1.0); 10];
        let r = kmeans(&same, 4, 0, 10);
        assert_eq!(r.inertia, 0.0);
        assert_eq!(silhouette(&same, &r.labels, 4), 0.0);
    }
}
