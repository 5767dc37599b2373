//! Euclidean region growing — the seed thesis's segmentation (Paturkar 2022).
//!
//! Two points are **adjacent** when they are within the radius `r_th` of
//! each other (inclusive; the thesis says "closer than", which differs only
//! on a set of measure zero); a **cluster** is a connected component of that
//! radius graph; clusters with fewer than [`EuclideanOptions::min_points`]
//! points (10 in the thesis) are **noise**. `r_th` is either given or chosen
//! from the cloud itself ([`super::radius::auto_radius`]).
//!
//! # From clusters to organs and leaves ([`map_clusters`])
//!
//! As in the thesis, the cluster that contains the **plant base** is the
//! stem and every other cluster is one leaf:
//!
//! * **Base**: the lowest points along the up axis ([`EuclideanOptions::up`],
//!   default `+z`). The lowest `max(1, m / 1000)` clustered points
//!   (`m` = number of clustered points, at most 1000) vote; the cluster with
//!   most votes is the stem (ties: the cluster of the lowest point). Voting
//!   keeps one stray low fragment from becoming the stem.
//! * **Leaf ids** `1..=n` are given in order of the height (along `up`) of
//!   each leaf cluster's lowest point, bottom first; ties by size (larger
//!   first), then by smallest point index. This roughly follows the node
//!   order of the synthetic truth (leaves numbered from the stem base up).
//! * **Stipule** of a leaf: its point nearest to the stem cluster (the
//!   thesis's attachment point). **Apex**: the leaf point farthest from the
//!   stipule (the thesis measures leaf length as the stipule–apex distance).
//!
//! Points that are not finite (NaN / infinite) are never indexed by the
//! [`SpatialIndex`] and end up as noise (organ 0), with a note.
//!
//! # Limits (why this is a baseline)
//!
//! Leaves that touch each other or the stem are connected by the radius
//! graph and merge into one cluster; a radius below the sampling spacing
//! shatters the plant into fragments instead. The thesis reported 42 %
//! (maize) and 31 % (lettuce) good segmentations for this reason; the
//! measured ARI on the synthetic set is in `bench/README.md`.
//!
//! # Speed
//!
//! With a given radius no k-d tree is built: the components come from the
//! exact grid of [`super::dbscan::cluster_points`] (every point a core
//! point), then the mapping. Numbers (`cargo bench -p plantscan-core
//! --bench segment`) in `bench/README.md`.

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::{LeafInfo, Segmentation, ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use crate::error::{Error, Result};
use crate::spatial::{Components, SpatialIndex};

/// Cluster label of points that belong to no cluster (noise, not indexed).
pub const NOISE: u32 = u32::MAX;

/// Options of [`segment`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct EuclideanOptions {
    /// The adjacency radius `r_th`, model units; `None` = automatic
    /// ([`super::radius::auto_radius`]).
    pub radius: Option<f64>,
    /// Clusters with fewer points are noise (thesis: 10).
    pub min_points: usize,
    /// The plant's up direction (any length); `None` = `+z`. The base (the
    /// lowest points along it) decides which cluster is the stem.
    pub up: Option<Vector3<f64>>,
}

impl Default for EuclideanOptions {
    fn default() -> Self {
        EuclideanOptions {
            radius: None,
            min_points: 10,
            up: None,
        }
    }
}

impl EuclideanOptions {
    /// Options with a fixed radius and the other defaults.
    pub fn with_radius(radius: f64) -> Self {
        EuclideanOptions {
            radius: Some(radius),
            ..Default::default()
        }
    }

    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if let Some(r) = self.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::option(
                    "radius",
                    format!("must be finite and > 0 (model units), got {r}"),
                ));
            }
        }
        if self.min_points == 0 {
            return Err(Error::option(
                "min_points",
                "must be at least 1 (the thesis uses 10)",
            ));
        }
        up_axis(self.up)?;
        Ok(())
    }
}

/// The unit up axis of an optional direction (`None` = `+z`).
pub(crate) fn up_axis(up: Option<Vector3<f64>>) -> Result<Vector3<f64>> {
    match up {
        None => Ok(Vector3::z()),
        Some(u) => {
            let n = u.norm();
            if n.is_finite() && n > 0.0 && u.iter().all(|c| c.is_finite()) {
                Ok(u / n)
            } else {
                Err(Error::option(
                    "up",
                    format!("must be a finite non-zero vector, got {u:?}"),
                ))
            }
        }
    }
}

/// Segments `points` by Euclidean region growing (see the
/// [module docs](self)). With a given radius no k-d tree is built (the
/// components come from the grid of [`super::dbscan::cluster_points`]);
/// the automatic radius builds a [`SpatialIndex`]. Use
/// [`segment_with_index`] to reuse one.
///
/// An empty cloud gives an empty segmentation. Non-finite points are noise.
pub fn segment(points: &[Point3<f64>], opts: &EuclideanOptions) -> Result<Segmentation> {
    opts.validate()?;
    super::with_optional_index(points, opts.radius.is_none(), |index| {
        run(points, index, opts)
    })
}

/// [`segment`] with a prebuilt index over the same `points`.
///
/// Returns [`Error::InvalidInput`] if the index was built over a different
/// number of points.
pub fn segment_with_index(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    opts: &EuclideanOptions,
) -> Result<Segmentation> {
    opts.validate()?;
    super::check_index(points, index)?;
    run(points, Some(index), opts)
}

/// [`segment`] with an optional index (required for the automatic radius).
fn run(
    points: &[Point3<f64>],
    index: Option<&SpatialIndex>,
    opts: &EuclideanOptions,
) -> Result<Segmentation> {
    let t0 = Instant::now();
    let mut notes = Vec::new();
    let mut parameters = BTreeMap::new();
    let mut timings = BTreeMap::new();
    let radius = match (opts.radius, index) {
        (Some(r), _) => r,
        (None, None) => {
            return Err(Error::InvalidInput(
                "the automatic radius needs a spatial index".into(),
            ))
        }
        (None, Some(index)) => {
            let t = Instant::now();
            let choice = super::radius::auto_radius(index, opts.min_points);
            timings.insert("radius".into(), t.elapsed().as_secs_f64());
            parameters.insert("spacing_median".into(), choice.spacing);
            parameters.insert("radius_multiple".into(), choice.multiple);
            parameters.insert("radius_noise_fraction".into(), choice.noise_fraction);
            notes.push(choice.note);
            choice.radius
        }
    };
    parameters.insert("radius".into(), radius);
    parameters.insert("min_points".into(), opts.min_points as f64);

    let t = Instant::now();
    // The grid's components equal the index's (tested); the index is only
    // the fallback for clouds the grid does not cover.
    let comps = match (super::dbscan::grid_components(points, radius), index) {
        (Some(c), _) => c,
        (None, Some(index)) => index.components(radius),
        (None, None) => components(points, radius),
    };
    timings.insert("components".into(), t.elapsed().as_secs_f64());

    let t = Instant::now();
    let labels = drop_small(comps, opts.min_points);
    let up = up_axis(opts.up)?;
    let mut seg = map_clusters(points, &labels, up, "euclidean");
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

/// Connected components of the radius graph at `r` (the Euclidean
/// clustering before the `min_points` filter), exactly as
/// [`SpatialIndex::components`] but without building a k-d tree: the grid
/// of [`super::dbscan::cluster_points`] with every point a core point
/// (falls back to the index where the grid does not apply).
pub fn components(points: &[Point3<f64>], r: f64) -> Components {
    super::dbscan::grid_components(points, r)
        .unwrap_or_else(|| SpatialIndex::new(points).components(r))
}

/// Whether [`SpatialIndex`] indexes `p` (finite, below
/// [`crate::spatial::MAX_COORDINATE`]).
pub(crate) fn indexable(p: &Point3<f64>) -> bool {
    p.iter().all(|c| c.abs() < crate::spatial::MAX_COORDINATE)
}

/// Cluster labels of radius-graph components, with components smaller than
/// `min_points` (and unindexed points) set to [`NOISE`]. Kept clusters are
/// renumbered `0..` by decreasing size.
pub(crate) fn drop_small(comps: Components, min_points: usize) -> Vec<u32> {
    let keep = comps.sizes.iter().take_while(|&&s| s >= min_points).count() as u32;
    let mut labels = comps.labels;
    labels.par_iter_mut().for_each(|l| {
        if *l >= keep {
            *l = NOISE;
        }
    });
    labels
}

/// Maps a clustering to the segmentation contract the thesis's way: the
/// cluster containing the plant base (lowest points along the unit vector
/// `up`) is the stem, every other cluster is a leaf (see the
/// [module docs](self) for ids, stipules and apices). `cluster[i]` is any
/// cluster id, or [`NOISE`] (→ organ 0). Used by every baseline method
/// (`euclidean`, `dbscan`, `kmeans`).
///
/// Panics if `cluster.len() != points.len()`.
pub fn map_clusters(
    points: &[Point3<f64>],
    cluster: &[u32],
    up: Vector3<f64>,
    method: &str,
) -> Segmentation {
    assert_eq!(points.len(), cluster.len(), "one cluster label per point");
    let n = points.len();
    let height = |i: usize| points[i].coords.dot(&up);
    // Dense cluster ids and sizes.
    let max_id = cluster
        .iter()
        .filter(|&&c| c != NOISE)
        .max()
        .map_or(0, |&m| m as usize + 1);
    let mut size = vec![0usize; max_id];
    let mut lowest = vec![(f64::INFINITY, usize::MAX); max_id];
    let mut first = vec![usize::MAX; max_id];
    for (i, &c) in cluster.iter().enumerate() {
        if c == NOISE {
            continue;
        }
        let c = c as usize;
        size[c] += 1;
        first[c] = first[c].min(i);
        let h = height(i);
        if (h, i) < lowest[c] || lowest[c].1 == usize::MAX {
            lowest[c] = (h, i);
        }
    }
    let clustered: Vec<usize> = (0..n).filter(|&i| cluster[i] != NOISE).collect();
    let mut notes = Vec::new();
    let mut parameters = BTreeMap::new();
    let n_clusters = size.iter().filter(|&&s| s > 0).count();
    parameters.insert("clusters".into(), n_clusters as f64);
    parameters.insert("noise_points".into(), (n - clustered.len()) as f64);

    let mut organ = vec![ORGAN_NONE; n];
    let mut leaf = vec![0u32; n];
    if clustered.is_empty() {
        if n > 0 {
            notes.push("every point is noise: no cluster reached the minimum size".into());
        }
        return Segmentation {
            method: method.into(),
            organ,
            leaf,
            leaves: Vec::new(),
            parameters,
            timings: BTreeMap::new(),
            notes,
        };
    }

    // The stem: vote among the lowest clustered points.
    let m = (clustered.len() / 1000).clamp(1, 1000);
    let mut low = clustered.clone();
    let key = |&i: &usize| (height(i), i);
    let cmp = |a: &usize, b: &usize| {
        let (ha, ia) = key(a);
        let (hb, ib) = key(b);
        ha.total_cmp(&hb).then(ia.cmp(&ib))
    };
    if m < low.len() {
        low.select_nth_unstable_by(m - 1, cmp);
        low.truncate(m);
    }
    low.sort_unstable_by(cmp);
    let mut votes: BTreeMap<u32, usize> = BTreeMap::new();
    for &i in &low {
        *votes.entry(cluster[i]).or_insert(0) += 1;
    }
    let best_votes = votes.values().copied().max().unwrap_or(0);
    let stem = low
        .iter()
        .map(|&i| cluster[i])
        .find(|c| votes[c] == best_votes)
        .expect("at least one clustered point");

    // Leaf ids: other clusters by the height of their lowest point.
    let mut others: Vec<usize> = (0..max_id)
        .filter(|&c| size[c] > 0 && c != stem as usize)
        .collect();
    others.sort_unstable_by(|&a, &b| {
        lowest[a]
            .0
            .total_cmp(&lowest[b].0)
            .then(size[b].cmp(&size[a]))
            .then(first[a].cmp(&first[b]))
    });
    let mut leaf_of = vec![0u32; max_id];
    for (k, &c) in others.iter().enumerate() {
        leaf_of[c] = k as u32 + 1;
    }
    organ
        .par_iter_mut()
        .zip(leaf.par_iter_mut())
        .zip(cluster.par_iter())
        .for_each(|((o, l), &c)| {
            if c == NOISE {
                return;
            }
            if c == stem {
                *o = ORGAN_STEM;
            } else {
                *o = ORGAN_LEAF;
                *l = leaf_of[c as usize];
            }
        });

    let leaves = leaf_geometry(points, &organ, &leaf, others.len());
    if others.is_empty() {
        notes.push(
            "one cluster holds the whole plant: no leaf was separated (touching \
             leaves, or a radius too large)"
                .into(),
        );
    }
    parameters.insert("leaves".into(), others.len() as f64);
    Segmentation {
        method: method.into(),
        organ,
        leaf,
        leaves,
        parameters,
        timings: BTreeMap::new(),
        notes,
    }
}

/// Stipule (leaf point nearest to the stem points) and apex (leaf point
/// farthest from the stipule) of leaves `1..=count`.
fn leaf_geometry(
    points: &[Point3<f64>],
    organ: &[u8],
    leaf: &[u32],
    count: usize,
) -> Vec<LeafInfo> {
    if count == 0 {
        return Vec::new();
    }
    let stem_pts: Vec<Point3<f64>> = points
        .iter()
        .zip(organ)
        .filter(|(_, &o)| o == ORGAN_STEM)
        .map(|(p, _)| *p)
        .collect();
    let stem_index = SpatialIndex::new(&stem_pts);
    // Per leaf: (points, nearest (distance, index) to the stem).
    let mut leaf_points: Vec<Vec<usize>> = vec![Vec::new(); count + 1];
    for (i, &l) in leaf.iter().enumerate() {
        if organ[i] == ORGAN_LEAF {
            leaf_points[l as usize].push(i);
        }
    }
    (1..=count)
        .into_par_iter()
        .map(|id| {
            let pts = &leaf_points[id];
            let stipule = nearest_to(points, pts, &stem_index).map(|i| points[i]);
            let apex = stipule.and_then(|s| {
                pts.iter()
                    .map(|&i| ((points[i] - s).norm_squared(), i))
                    .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)))
                    .map(|(_, i)| points[i])
            });
            LeafInfo {
                id: id as u32,
                points: pts.len(),
                stipule,
                apex,
            }
        })
        .collect()
}

/// The point of `pts` nearest to the indexed set (ties: smaller index),
/// exactly, without querying every point: points are bucketed in a coarse
/// grid (16 cells across the bounding box); a cell whose centre is at
/// distance `d` from the set holds no point closer than `d − half diagonal`,
/// so cells are visited by that bound and the search stops once the bound
/// exceeds the best distance found.
fn nearest_to(points: &[Point3<f64>], pts: &[usize], index: &SpatialIndex) -> Option<usize> {
    let first = *pts.first()?;
    let (mut lo, mut hi) = (points[first], points[first]);
    for &i in pts {
        lo = lo.inf(&points[i]);
        hi = hi.sup(&points[i]);
    }
    let cell = (hi - lo).norm() / 16.0;
    let mut best = (f64::INFINITY, usize::MAX);
    let consider = |i: usize, best: &mut (f64, usize)| {
        if let Some(nb) = index.nearest(&points[i]) {
            if nb.distance < best.0 || (nb.distance == best.0 && i < best.1) {
                *best = (nb.distance, i);
            }
        }
    };
    if !(cell.is_finite() && cell > 0.0) || pts.len() < 64 {
        for &i in pts {
            consider(i, &mut best);
        }
        return (best.1 != usize::MAX).then_some(best.1);
    }
    let key = |p: &Point3<f64>| -> [i64; 3] {
        std::array::from_fn(|k| ((p[k] - lo[k]) / cell).floor() as i64)
    };
    let mut cells: std::collections::HashMap<[i64; 3], Vec<usize>> = Default::default();
    for &i in pts {
        cells.entry(key(&points[i])).or_default().push(i);
    }
    let half = 0.5 * cell * 3f64.sqrt();
    let mut order: Vec<(f64, [i64; 3])> = cells
        .keys()
        .filter_map(|k| {
            let c = Point3::new(
                lo.x + (k[0] as f64 + 0.5) * cell,
                lo.y + (k[1] as f64 + 0.5) * cell,
                lo.z + (k[2] as f64 + 0.5) * cell,
            );
            index.nearest(&c).map(|nb| (nb.distance - half, *k))
        })
        .collect();
    order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    for (bound, k) in order {
        if bound > best.0 {
            break;
        }
        for &i in &cells[&k] {
            consider(i, &mut best);
        }
    }
    (best.1 != usize::MAX).then_some(best.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(c: Point3<f64>, n: usize, step: f64) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| c + Vector3::new(step * (i % 5) as f64, step * (i / 5) as f64, 0.0))
            .collect()
    }

    #[test]
    fn stem_is_the_base_cluster_and_leaves_are_ordered_by_height() {
        // A vertical "stem" at the origin and two horizontal "leaves".
        let mut pts: Vec<Point3<f64>> = (0..40)
            .map(|i| Point3::new(0.0, 0.0, i as f64 * 0.1))
            .collect();
        pts.extend(blob(Point3::new(2.0, 0.0, 3.0), 30, 0.1)); // higher leaf
        pts.extend(blob(Point3::new(-2.0, 0.0, 1.0), 30, 0.1)); // lower leaf
        pts.push(Point3::new(9.0, 9.0, 9.0)); // noise
        let seg = segment(&pts, &EuclideanOptions::with_radius(0.15)).unwrap();
        assert!(seg.organ[..40].iter().all(|&o| o == ORGAN_STEM));
        assert!(seg.leaf[40..70].iter().all(|&l| l == 2));
        assert!(seg.leaf[70..100].iter().all(|&l| l == 1));
        assert_eq!(seg.organ[100], ORGAN_NONE);
        assert_eq!(seg.leaf_count(), 2);
        // Stipule of the lower leaf: its point nearest the stem (x = -2 + 0.4).
        let l1 = &seg.leaves[0];
        assert_eq!(l1.points, 30);
        let s = l1.stipule.unwrap();
        assert!((s.x + 1.6).abs() < 1e-12, "{s:?}");
        let a = l1.apex.unwrap();
        assert!((a.x + 2.0).abs() < 1e-12, "{a:?}");
        assert_eq!(seg.parameters["radius"], 0.15);
    }

    #[test]
    fn up_axis_changes_the_stem() {
        let mut pts = blob(Point3::new(0.0, 0.0, 0.0), 20, 0.1);
        pts.extend(blob(Point3::new(0.0, 0.0, 5.0), 20, 0.1));
        let mut o = EuclideanOptions::with_radius(0.15);
        let a = segment(&pts, &o).unwrap();
        assert_eq!(a.organ[0], ORGAN_STEM);
        o.up = Some(Vector3::new(0.0, 0.0, -2.0));
        let b = segment(&pts, &o).unwrap();
        assert_eq!(b.organ[0], ORGAN_LEAF);
        assert_eq!(b.organ[20], ORGAN_STEM);
    }

    #[test]
    fn pruned_stipule_search_is_exact() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for trial in 0..20 {
            let stem: Vec<Point3<f64>> = (0..300)
                .map(|i| Point3::new(rng.random::<f64>() * 0.1, 0.0, i as f64 * 0.01))
                .collect();
            let off = 0.5 + trial as f64 * 0.1;
            let leaf: Vec<Point3<f64>> = (0..2000)
                .map(|_| {
                    Point3::new(
                        off + rng.random::<f64>(),
                        rng.random::<f64>() - 0.5,
                        rng.random::<f64>() * 3.0,
                    )
                })
                .collect();
            let index = SpatialIndex::new(&stem);
            let ids: Vec<usize> = (0..leaf.len()).collect();
            let want = ids
                .iter()
                .map(|&i| (index.nearest(&leaf[i]).unwrap().distance, i))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
                .unwrap()
                .1;
            assert_eq!(nearest_to(&leaf, &ids, &index), Some(want));
        }
    }

    #[test]
    fn invalid_options_are_rejected() {
        let pts = vec![Point3::origin()];
        for o in [
            EuclideanOptions::with_radius(0.0),
            EuclideanOptions::with_radius(f64::NAN),
            EuclideanOptions {
                min_points: 0,
                ..Default::default()
            },
            EuclideanOptions {
                up: Some(Vector3::zeros()),
                ..Default::default()
            },
        ] {
            assert!(matches!(
                segment(&pts, &o),
                Err(Error::InvalidOption { .. })
            ));
        }
    }
}
