//! Automatic stem/leaf segmentation without per-plant parameters.
//!
//! Stages (see `docs/segmentation.md` for the design and measurements):
//!
//! 1. **Working set**: a voxel subsample of at most
//!    [`AutoOptions::max_working_points`] points (voxel centroids); every
//!    input point takes its voxel's labels at the end.
//! 2. **Surface graph**: k-nearest-neighbour graph, long edges removed,
//!    edges between two stacked sheets (both ends planar, edge along both
//!    normals) pruned; every further connected component is bridged to the
//!    largest by its shortest link.
//! 3. **Up axis and base**: [`AutoOptions::up`] or the shape-based estimate
//!    of [`crate::clean::estimate_up_from_shape`]; the base is the lowest
//!    point nearest the plant's lateral centre, grown to the connected
//!    bottom slab (the stem's cut end).
//! 4. **Geodesics**: Dijkstra from the base over the graph.
//! 5. **Level-set skeleton**: geodesic bins of `bin_width × spacing`; in
//!    every bin the points of each branch are split into connected
//!    components; a branch that falls apart starts child branches. Labels
//!    follow the shortest-path tree, so touching leaves stay apart.
//! 6. **Simplification**: short or tiny tip branches are absorbed, chains
//!    merged, sibling tips that touch again further out (the two sides of a
//!    hole) merged.
//! 7. **Stem and leaves**: the stem is the chain from the base that carries
//!    the most tips (ties: the most upward); every branch leaving it is one
//!    leaf; a wide tail of the stem chain is the top leaf. The stem diameter
//!    is estimated from the slices near the base; the thin leading part of a
//!    leaf branch is its petiole (organ stem).
//! 8. **Apex re-split**: the leaves at the stem's apex (where a rosette's
//!    young leaves stay nested and fused) are decomposed again from their
//!    own base, over edge costs that add the angle between the end normals
//!    ([`AutoOptions::resplit_angle`]).
//! 9. **Stipule and apex**: the blade's first slice centre, and the blade
//!    point geodesically farthest from it.

mod graph;
mod resplit;
mod skeleton;

use std::collections::{BTreeMap, HashMap};
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::{LeafInfo, Segmentation, ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::geometry::{cone_directions, perpendicular_basis};
use graph::NONE;

/// Options of [`segment`]. The defaults need no tuning per plant: every
/// length is relative to the working set's point spacing.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct AutoOptions {
    /// Up direction of the plant (any length); `None` = estimate from the
    /// plant's shape.
    pub up: Option<Vector3<f64>>,
    /// Largest number of working points (voxel centroids). Default 60 000.
    pub max_working_points: usize,
    /// Neighbours per point in the surface graph. Default 10.
    pub neighbors: usize,
    /// Geodesic bin width, in multiples of the working spacing. Default 3.
    pub bin_width: f64,
    /// Look-ahead of a bin's connected components, in bins: the points of
    /// one bin are one component when they connect through graph edges up
    /// to this far past the bin's end, so a sampling gap that closes again
    /// right away is no branch split (raw scans at 15–80 k points: a bin
    /// is a few random points across). 0 = the bin's own edges only.
    /// Default 0.5.
    pub bin_window: f64,
    /// Shortest branch kept as a leaf candidate, in bins. Default 4.
    pub min_branch_bins: f64,
    /// Smallest branch kept, in working points. Default 25.
    pub min_branch_points: usize,
    /// A leaf branch is split at a junction when at least two children are
    /// longer (geodesically) than this many times the width where they part
    /// (and than the stem diameter). Default 4.
    pub split_ratio: f64,
    /// Longest stem tip past the highest junction, in stem diameters; a
    /// longer tip is the top leaf. Default 3.
    pub apex_max: f64,
    /// Leaves with fewer points than this fraction of the median leaf are
    /// fragments and join their best-connected neighbour. Default 0.06:
    /// the smallest true leaf of the synthetic set is 17 % of the median,
    /// but true leaves of the real TrackPlant3D scans can be 6–10 % of it
    /// (0.1 merged them; docs/segmentation.md).
    pub min_leaf_fraction: f64,
    /// The same for a leaf with no graph edge to a stem point (petioles
    /// included): a small leaf grows from the stem, a sliver of another
    /// leaf need not touch it. Default 0.1; a value below
    /// `min_leaf_fraction` acts as `min_leaf_fraction`.
    pub min_loose_leaf_fraction: f64,
    /// Weight λ of the normal-angle edge cost (`length + λ·s·angle`, per
    /// radian) used to re-split fused leaf clusters; 0 disables the
    /// re-split. Default 2.
    pub resplit_angle: f64,
}

impl Default for AutoOptions {
    fn default() -> Self {
        AutoOptions {
            up: None,
            max_working_points: 60_000,
            neighbors: 10,
            bin_width: 3.0,
            bin_window: 0.5,
            min_branch_bins: 4.0,
            min_branch_points: 25,
            split_ratio: 4.0,
            apex_max: 3.0,
            min_leaf_fraction: 0.06,
            min_loose_leaf_fraction: 0.1,
            resplit_angle: 2.0,
        }
    }
}

impl AutoOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if let Some(u) = &self.up {
            let n = u.norm();
            if !(n.is_finite() && n > 0.0) {
                return Err(Error::option("up", "must be a finite, non-zero vector"));
            }
        }
        if !(1_000..=10_000_000).contains(&self.max_working_points) {
            return Err(Error::option(
                "max_working_points",
                format!(
                    "must be in 1000..=10000000, got {}",
                    self.max_working_points
                ),
            ));
        }
        if !(4..=64).contains(&self.neighbors) {
            return Err(Error::option(
                "neighbors",
                format!("must be in 4..=64, got {}", self.neighbors),
            ));
        }
        if !(self.bin_width.is_finite() && (0.5..=50.0).contains(&self.bin_width)) {
            return Err(Error::option(
                "bin_width",
                format!("must be in [0.5, 50] spacings, got {}", self.bin_width),
            ));
        }
        if !(self.bin_window.is_finite() && (0.0..=4.0).contains(&self.bin_window)) {
            return Err(Error::option(
                "bin_window",
                format!("must be in [0, 4] bins, got {}", self.bin_window),
            ));
        }
        if !(self.min_branch_bins.is_finite() && (0.0..=1000.0).contains(&self.min_branch_bins)) {
            return Err(Error::option(
                "min_branch_bins",
                format!("must be in [0, 1000], got {}", self.min_branch_bins),
            ));
        }
        if !(self.split_ratio.is_finite() && (0.0..=1000.0).contains(&self.split_ratio)) {
            return Err(Error::option(
                "split_ratio",
                format!("must be in [0, 1000], got {}", self.split_ratio),
            ));
        }
        if !(self.apex_max.is_finite() && (0.0..=1000.0).contains(&self.apex_max)) {
            return Err(Error::option(
                "apex_max",
                format!("must be in [0, 1000], got {}", self.apex_max),
            ));
        }
        if !(self.min_leaf_fraction.is_finite() && (0.0..=1.0).contains(&self.min_leaf_fraction)) {
            return Err(Error::option(
                "min_leaf_fraction",
                format!("must be in [0, 1], got {}", self.min_leaf_fraction),
            ));
        }
        if !(self.min_loose_leaf_fraction.is_finite()
            && (0.0..=1.0).contains(&self.min_loose_leaf_fraction))
        {
            return Err(Error::option(
                "min_loose_leaf_fraction",
                format!("must be in [0, 1], got {}", self.min_loose_leaf_fraction),
            ));
        }
        if !(self.resplit_angle.is_finite() && (0.0..=1000.0).contains(&self.resplit_angle)) {
            return Err(Error::option(
                "resplit_angle",
                format!("must be in [0, 1000], got {}", self.resplit_angle),
            ));
        }
        if self.min_branch_points > 1_000_000 {
            return Err(Error::option(
                "min_branch_points",
                format!("must be at most 1000000, got {}", self.min_branch_points),
            ));
        }
        Ok(())
    }
}

/// Fewest distinct finite points [`segment`] works on.
pub const MIN_POINTS: usize = 10;

/// Segments a plant cloud (see the [module docs](self)).
pub fn segment(cloud: &PointCloud, opts: &AutoOptions) -> Result<Segmentation> {
    segment_points(&cloud.positions, opts)
}

/// The base of the plant for one up direction: the bottom slab of the stem.
struct Base {
    /// Working points of the slab (the geodesic sources).
    sources: Vec<u32>,
    /// How much the slab looks like a cut tube end, in `[0, 1]` (see
    /// [`ring_score`]).
    ring: f64,
    /// Mean distance of the slab's points from its centre, across `up`.
    radius: f64,
}

/// The lowest point (within 2 % of the height range) nearest the lateral
/// centre of the lowest 10 %, grown over the connected slab 2 spacings
/// thick; when that slab is no stem end (ring), the lowest point of the
/// upright surface, and then (only with `up_given`) the lowest point under
/// the lateral centre of all points; `None` when the points have no extent
/// along `up`.
fn find_base(
    wp: &[Point3<f64>],
    g: &graph::Graph,
    up: &Vector3<f64>,
    spacing: f64,
    up_given: bool,
) -> Option<Base> {
    let m = wp.len();
    let h: Vec<f64> = wp.iter().map(|p| p.coords.dot(up)).collect();
    let (hmin, hmax) = h
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let ext = hmax - hmin;
    if ext.is_nan() || ext <= 0.0 {
        return None;
    }
    let lat = |p: &Point3<f64>| p.coords - up * p.coords.dot(up);
    let low: Vec<usize> = {
        let mut s: Vec<f64> = h.clone();
        let k = m / 10;
        let t = *s.select_nth_unstable_by(k, f64::total_cmp).1;
        (0..m).filter(|&i| h[i] <= t).collect()
    };
    let low_c = low.iter().fold(Vector3::zeros(), |a, &i| a + lat(&wp[i])) / low.len() as f64;
    let root = (0..m)
        .filter(|&i| h[i] <= hmin + 0.02 * ext)
        .min_by(|&a, &b| {
            (lat(&wp[a]) - low_c)
                .norm()
                .total_cmp(&(lat(&wp[b]) - low_c).norm())
        })
        .unwrap_or(0);
    let slab = h[root] + 2.0 * spacing;
    let (d, _) = graph::dijkstra(g, &[root as u32], Some(&|v| h[v] <= slab));
    let sources: Vec<u32> = (0..m as u32)
        .filter(|&i| d[i as usize].is_finite())
        .collect();
    let (ring, radius) = ring_score(wp, &sources, up);
    let first = Base {
        sources,
        ring,
        radius,
    };
    if first.ring >= RING_MIN {
        return Some(first);
    }
    // The lowest point may lie on a leaf resting flat near the ground (a
    // rosette on the soil): try the lowest point, near the centre, of the
    // surface that stands upright (local normal across `up`) — the stem.
    let upright = |i: usize| -> bool {
        let nb: Vec<Point3<f64>> = g.neighbors(i).map(|(j, _)| wp[j]).chain([wp[i]]).collect();
        crate::geometry::Pca::fit(nb.iter()).is_some_and(|p| p.axes[2].dot(up).abs() < 0.4)
    };
    let alt = (0..m)
        .filter(|&i| h[i] <= hmin + 0.15 * ext && upright(i))
        .min_by(|&a, &b| {
            let ka = (h[a] - hmin) + (lat(&wp[a]) - low_c).norm();
            let kb = (h[b] - hmin) + (lat(&wp[b]) - low_c).norm();
            ka.total_cmp(&kb)
        });
    let slab_at = |r: usize| -> Base {
        let top = h[r] + 2.0 * spacing;
        let (d, _) = graph::dijkstra(g, &[r as u32], Some(&|v| h[v] <= top));
        let sources: Vec<u32> = (0..m as u32)
            .filter(|&i| d[i as usize].is_finite())
            .collect();
        let (ring, radius) = ring_score(wp, &sources, up);
        Base {
            sources,
            ring,
            radius,
        }
    };
    if let Some(r2) = alt.filter(|&r| r != root) {
        let second = slab_at(r2);
        if second.ring >= RING_MIN && second.ring > first.ring {
            return Some(second);
        }
    }
    // Neither is a stem end (a rosette whose short stem hides under leaves
    // drooping below its foot): with the up axis given, the lowest point
    // under the plant's lateral centre — the centre of all points, not of
    // the low ones, which the drooping leaves pull aside. (Along an
    // estimated axis that centre means little: lettuce with the up
    // estimated lost 0.53 → 0.45 with it.)
    let all_c = wp.iter().fold(Vector3::zeros(), |a, p| a + lat(p)) / m as f64;
    let central = (0..m)
        .filter(|&i| h[i] <= hmin + 0.15 * ext)
        .min_by(|&a, &b| {
            let ka = (h[a] - hmin) + (lat(&wp[a]) - all_c).norm();
            let kb = (h[b] - hmin) + (lat(&wp[b]) - all_c).norm();
            ka.total_cmp(&kb)
        });
    match central.filter(|&r| up_given && r != root) {
        Some(r3) => {
            let third = slab_at(r3);
            Some(if third.ring >= first.ring {
                third
            } else {
                first
            })
        }
        None => Some(first),
    }
}

/// How much the points `sel`, projected on the plane normal to `up`, look
/// like a ring (a stem cut across) rather than a segment (a leaf tip) or a
/// filled patch (a leaf lying across `up`): isotropy `λ₂/λ₁` of the 2-D
/// spread times hollowness `1 − 2·CV(radius)` clamped to `[0, 1]` (a ring
/// has a near-constant radius, CV ≈ 0; a disc CV ≈ 0.47; a segment is not
/// isotropic). Fewer than 8 points score 0. Also returns the mean radius.
fn ring_score(wp: &[Point3<f64>], sel: &[u32], up: &Vector3<f64>) -> (f64, f64) {
    if sel.len() < 8 {
        return (0.0, 0.0);
    }
    let (a, b) = perpendicular_basis(up);
    let q: Vec<(f64, f64)> = sel
        .iter()
        .map(|&i| {
            let p = wp[i as usize].coords;
            (p.dot(&a), p.dot(&b))
        })
        .collect();
    let n = q.len() as f64;
    let (mx, my) = q.iter().fold((0.0, 0.0), |s, p| (s.0 + p.0, s.1 + p.1));
    let (mx, my) = (mx / n, my / n);
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for &(x, y) in &q {
        sxx += (x - mx) * (x - mx);
        syy += (y - my) * (y - my);
        sxy += (x - mx) * (y - my);
    }
    let tr = sxx + syy;
    if tr <= 0.0 {
        return (0.0, 0.0);
    }
    let disc = ((sxx - syy).powi(2) + 4.0 * sxy * sxy).sqrt();
    let (l1, l2) = ((tr + disc) / 2.0, (tr - disc) / 2.0);
    let iso = (l2 / l1).clamp(0.0, 1.0);
    let r: Vec<f64> = q.iter().map(|&(x, y)| (x - mx).hypot(y - my)).collect();
    let mr = r.iter().sum::<f64>() / n;
    let sd = (r.iter().map(|x| (x - mr).powi(2)).sum::<f64>() / n).sqrt();
    let hollow = if mr > 0.0 {
        (1.0 - 2.0 * sd / mr).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (iso * hollow, mr)
}

/// Smallest ring score of a base accepted as a stem cut end.
const RING_MIN: f64 = 0.35;

/// A stem-walk slice whose cross-section isotropy (`λ₂/λ₁` across the
/// running direction) is below this is a strip (a leaf), not a tube: maize
/// stem slices measured ≥ 0.2 even with leaf bases fused to them, the top
/// leaf continuing the stem ≤ 0.1.
const STRIP_ISO: f64 = 0.15;

/// The strip rule applies only after a tube: the median isotropy of the
/// stem-like slices walked so far is at least this (with a wrong up axis
/// the walk may start on a leaf; lettuce with the up estimated lost 0.53 →
/// 0.45 with 0.3).
const TUBE_ISO: f64 = 0.45;

/// A whorl, not stem: a chain branch between two junctions, at least
/// [`WHORL_MIN_SLICES`] slices long, whose width grows steadily from its
/// start — its middle third at least [`WHORL_MID`] and its last three
/// slices more than [`WHORL_OUT`] times its first three — is leaves rolled
/// one inside the other (the top of a young maize or sorghum plant), which
/// part only at its top. The stem ends at the branch's start, and the
/// branch is a leaf subtree (TrackPlant3D maize, up estimated: ARI 0.749 →
/// 0.814). Measured: maize whorls widen 2.2–2.7× over 17–24 slices (middle
/// third ≥ 1.4×); tomato junctions widened by leaf bases 1.9–3.2× over
/// 6–10 slices and tobacco stems 2–3× over 12–13, which the minimum length
/// keeps stem; 1.6–2.0 and 12–16 slices all gave maize 0.810–0.814.
const WHORL_MIN_SLICES: usize = 14;
/// See [`WHORL_MIN_SLICES`].
const WHORL_MID: f64 = 1.35;
/// See [`WHORL_MIN_SLICES`].
const WHORL_OUT: f64 = 1.6;

/// The entry width (median of the first three) of a chain branch whose
/// slice widths, in walk order, make it a whorl ([`WHORL_MIN_SLICES`]).
fn whorl_entry_width(widths: impl Iterator<Item = f64>) -> Option<f64> {
    let ws: Vec<f64> = widths.collect();
    let n = ws.len();
    if n < WHORL_MIN_SLICES {
        return None;
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let w_in = median(&ws[..3]);
    let w_mid = median(&ws[n / 3..(2 * n).div_ceil(3)]);
    let w_out = median(&ws[n - 3..]);
    (w_in > 0.0 && w_mid >= WHORL_MID * w_in && w_out > WHORL_OUT * w_in).then_some(w_in)
}

/// Smallest running stem width the stem walk compares a child's width
/// with, as a fraction of the stem diameter (lettuce 0.8 seed 2 with ground,
/// cleaned: the running width was 0.20 against a stem diameter of 3.6, and
/// the head, 9 leaf tips, failed the width-ratio gate at 12.3; ARI 0.309 →
/// 0.516). The 0.20 came from 9 stray points that resumed the base's
/// segment past its split (bins 2–3), which the skeleton no longer allows;
/// there the running width is now the base patch's 4.39 and the floor does
/// not fire. It stays for any base whose first slices are that thin.
const RW_FLOOR: f64 = 0.5;

/// Tilts (degrees) of the shape's up estimate tried by [`choose_up`] when
/// its base is no stem end.
const CONE_TILTS_DEG: [f64; 3] = [10.0, 20.0, 30.0];
/// Azimuths per tilt in [`choose_up`].
const CONE_AZIMUTHS: usize = 8;

/// The up axis when none is given: the shape estimate `e` if its base is a
/// cut stem end; otherwise, of the candidates — `e` tilted by
/// [`CONE_TILTS_DEG`], `-e` and its tilts, the signed principal and
/// coordinate axes more than 30° from `e` — the one whose base looks most
/// like a stem end (highest ring score, at least [`RING_MIN`]), refined
/// along the stem's bottom; otherwise `e` as it is.
///
/// The cone: a young bushy plant (chilli 0.3) is about as wide as tall, and
/// its shape estimate leans 6-25° off the stem, where the lowest point is a
/// leaf's edge, not the stem's cut end; `-e`: a lettuce head is near round,
/// and its estimate came out upside down (147-179°) on 4 of 12 plants.
/// Measured (`seg_eval_auto --seeds 1,2,3`, up estimated, identity frame):
/// chilli ARI 0.958 → 0.988 and leaf count exact 83 → 100 %, lettuce ARI
/// 0.591 → 0.620 and organ accuracy 88.7 → 92.9 %, the others within
/// 0.001.
fn choose_up(
    wp: &[Point3<f64>],
    g: &graph::Graph,
    spacing: f64,
    e: &crate::clean::UpEstimate,
    notes: &mut Vec<String>,
) -> Option<(Vector3<f64>, Base)> {
    let first = find_base(wp, g, &e.up, spacing, false)?;
    if first.ring >= RING_MIN {
        notes.push(format!(
            "up axis estimated from the shape (confidence {:.2}); its base is a stem end (ring {:.2})",
            e.confidence, first.ring
        ));
        return Some((e.up, first));
    }
    let pca = crate::geometry::Pca::fit(wp.iter())?;
    let mut best: Option<(f64, Vector3<f64>, Base)> = None;
    // Tilts of the shape estimate (a bushy young plant's shape leans it by
    // 6-25 degrees), its reverse and the reverse's tilts (a round lettuce
    // head's came out upside down), then the principal and coordinate axes.
    let mut cands = cone_directions(&e.up, &CONE_TILTS_DEG, CONE_AZIMUTHS);
    cands.push(-e.up);
    cands.extend(cone_directions(&-e.up, &CONE_TILTS_DEG, CONE_AZIMUTHS));
    for a in pca
        .axes
        .iter()
        .copied()
        .chain([Vector3::x(), Vector3::y(), Vector3::z()])
    {
        for d in [a, -a] {
            if d.dot(&e.up) > 30f64.to_radians().cos() {
                continue;
            }
            cands.push(d);
        }
    }
    // Independent candidates, scored in parallel; the first best wins (the
    // result does not depend on the thread count).
    let bases: Vec<Option<Base>> = cands
        .par_iter()
        .map(|d| find_base(wp, g, d, spacing, false))
        .collect();
    for (d, b) in cands.into_iter().zip(bases) {
        let Some(b) = b else {
            continue;
        };
        if b.ring > best.as_ref().map_or(RING_MIN, |x| x.0) {
            best = Some((b.ring, d, b));
        }
    }
    match best {
        Some((ring, d, _)) => {
            let up = refine_along_stem(wp, g, spacing, d);
            let base = find_base(wp, g, &up, spacing, false)?;
            notes.push(format!(
                "shape-based up axis rejected (its base is no stem end, ring {:.2}); \
                 up from the axis whose base is (ring {ring:.2}), refined along the stem",
                first.ring
            ));
            Some((up, base))
        }
        None => {
            notes.push(format!(
                "up axis estimated from the shape (confidence {:.2}); no stem end found at the base",
                e.confidence
            ));
            Some((e.up, first))
        }
    }
}

/// `d` refined along the stem bottom, twice: the direction from the
/// centroid of the points within 3 base radii (geodesically) of the base to
/// that of the points 3–6 radii away (kept within 45° of `d`).
fn refine_along_stem(
    wp: &[Point3<f64>],
    g: &graph::Graph,
    spacing: f64,
    d: Vector3<f64>,
) -> Vector3<f64> {
    let mut up = d;
    for _ in 0..2 {
        let Some(b0) = find_base(wp, g, &up, spacing, false) else {
            break;
        };
        let r = b0.radius.max(spacing);
        let (dist, _) = graph::dijkstra(g, &b0.sources, None);
        let (mut c1, mut n1, mut c2, mut n2) = (Vector3::zeros(), 0usize, Vector3::zeros(), 0usize);
        for (i, &t) in dist.iter().enumerate() {
            if t <= 3.0 * r {
                c1 += wp[i].coords;
                n1 += 1;
            } else if t <= 6.0 * r {
                c2 += wp[i].coords;
                n2 += 1;
            }
        }
        if n1 == 0 || n2 == 0 {
            break;
        }
        let ax = c2 / n2 as f64 - c1 / n1 as f64;
        if ax.norm() <= 0.0 || ax.normalize().dot(&d) < 45f64.to_radians().cos() {
            break;
        }
        up = ax.normalize();
    }
    up
}

/// Per-slice statistics of one branch in one bin.
#[derive(Debug, Clone, Copy)]
struct Slice {
    bin: u32,
    count: u32,
    sum: Vector3<f64>,
    sumsq: f64,
    /// Sum of outer products of positions (only for the alive branches'
    /// slices; zero elsewhere).
    outer: nalgebra::Matrix3<f64>,
}

impl Slice {
    fn centroid(&self) -> Vector3<f64> {
        self.sum / self.count.max(1) as f64
    }

    /// Isotropy `λ₂/λ₁` of the slice's points across `dir` (1 for a ring,
    /// 0 for a segment); 1 when unknown.
    fn isotropy(&self, dir: &Vector3<f64>) -> f64 {
        if self.count < 3 || self.outer == nalgebra::Matrix3::zeros() {
            return 1.0;
        }
        let n = self.count as f64;
        let m = self.sum / n;
        let cov = self.outer / n - m * m.transpose();
        let p = nalgebra::Matrix3::identity() - dir * dir.transpose();
        let c = p * cov * p;
        let mut e: Vec<f64> = c.symmetric_eigenvalues().iter().copied().collect();
        e.sort_by(|a, b| b.total_cmp(a));
        if e[0] > 0.0 {
            (e[1] / e[0]).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// Width across the branch: 2 × RMS radius, slab thickness removed.
    fn width(&self, delta: f64) -> f64 {
        let c = self.count.max(1) as f64;
        let m = self.sum / c;
        let var = self.sumsq / c - m.norm_squared() - delta * delta / 12.0;
        2.0 * var.max(0.0).sqrt()
    }
}

/// Geodesic distance where a leaf branch's petiole ends, from its slices
/// (`bins`, `widths`, in order from the stem): `None` when the first slice
/// is wider than `thr` (no petiole). The leading slices up to `thr` are the
/// petiole's candidates; their lower third gives the petiole width `w_p`
/// (a tube: constant width). The blade starts narrow and widens, so the
/// slice width stays near `w_p` until the blade outgrows the tube: the end
/// is where the line through the first two slices wider than 1.5 `w_p`
/// comes down to `w_p` (the first of them among the last three candidates
/// or later), kept between two bins before the first of them
/// and the end of the last candidate. Without such a rise the candidates'
/// end is used (a whole bin per slice).
fn petiole_end_at(bins: &[u32], widths: &[f64], thr: f64, delta: f64) -> Option<f64> {
    let n = widths.iter().take_while(|&&w| w <= thr).count();
    if n == 0 {
        return None;
    }
    let coarse = (bins[n - 1] + 1) as f64 * delta;
    let mut lead: Vec<f64> = widths[..n].to_vec();
    lead.sort_by(f64::total_cmp);
    let wp = lead[n / 3];
    let Some(j) = (n.saturating_sub(3)..widths.len().saturating_sub(1))
        .find(|&j| widths[j] > 1.5 * wp && widths[j + 1] > widths[j] && bins[j + 1] == bins[j] + 1)
    else {
        return Some(coarse);
    };
    let slope = widths[j + 1] - widths[j];
    let hinge = (bins[j] as f64 + 0.5 - (widths[j] - wp) / slope) * delta;
    let lo = bins[j].saturating_sub(2) as f64 * delta;
    Some(hinge.clamp(lo.min(coarse), coarse))
}

/// Joins every crumb — a leaf with fewer points (working points weighted by
/// the input points they stand for, `counts`) than `fraction` of the median
/// leaf, or than `loose_fraction` of it when no graph edge joins it to a
/// stem point — to the label it shares the most graph edges with: another
/// leaf, or the stem (its points become stem). A crumb voting for a crumb
/// follows the chain. Leaf ids are renumbered `1..=n` in order; returns
/// `(n, crumbs merged)`.
fn merge_crumbs(
    graph: &graph::Graph,
    counts: &[u32],
    organ: &mut [u8],
    leaf: &mut [u32],
    n_leaves: usize,
    fraction: f64,
    loose_fraction: f64,
) -> (usize, usize) {
    let m = leaf.len();
    let mut size = vec![0u64; n_leaves + 1];
    let mut stem_edges = vec![0u64; n_leaves + 1];
    for (i, &l) in leaf.iter().enumerate() {
        let l = l as usize;
        if l > 0 && l <= n_leaves {
            size[l] += counts[i] as u64;
            stem_edges[l] += graph
                .neighbors(i)
                .filter(|&(j, _)| organ[j] == ORGAN_STEM)
                .count() as u64;
        }
    }
    let mut sorted: Vec<u64> = size[1..].iter().copied().filter(|&c| c > 0).collect();
    sorted.sort_unstable();
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0) as f64;
    // Target label per crumb: u32::MAX = stem.
    const STEM: u32 = u32::MAX;
    let mut votes: Vec<HashMap<u32, u32>> = vec![HashMap::new(); n_leaves + 1];
    let is_crumb = |id: usize| {
        let below = |f: f64| (size[id] as f64) < f * median;
        size[id] > 0 && (below(fraction) || (stem_edges[id] == 0 && below(loose_fraction)))
    };
    for i in 0..m {
        let id = leaf[i] as usize;
        if id == 0 || id > n_leaves || !is_crumb(id) {
            continue;
        }
        for (j, _) in graph.neighbors(i) {
            let key = match (organ[j], leaf[j]) {
                (ORGAN_LEAF, l) if l as usize != id && l > 0 => l,
                (ORGAN_STEM, _) => STEM,
                _ => continue,
            };
            *votes[id].entry(key).or_insert(0) += 1;
        }
    }
    let mut target: HashMap<u32, u32> = HashMap::new();
    for (id, v) in votes.iter().enumerate() {
        if let Some((&t, _)) = v.iter().max_by_key(|(&k, &v)| (v, std::cmp::Reverse(k))) {
            target.insert(id as u32, t);
        }
    }
    // Follow chains (a crumb voting for another crumb).
    let resolve = |mut id: u32| -> u32 {
        for _ in 0..64 {
            match target.get(&id) {
                Some(&t) if t != STEM => id = t,
                Some(_) => return STEM,
                None => return id,
            }
        }
        id
    };
    let mut new_id = vec![0u32; n_leaves + 1];
    let mut next = 0u32;
    for id in 1..=n_leaves as u32 {
        if size[id as usize] > 0 && !target.contains_key(&id) {
            next += 1;
            new_id[id as usize] = next;
        }
    }
    for i in 0..m {
        let l = leaf[i];
        if l == 0 || l as usize > n_leaves {
            continue;
        }
        let r = resolve(l);
        if r == STEM || new_id[r as usize] == 0 {
            organ[i] = ORGAN_STEM;
            leaf[i] = 0;
        } else {
            leaf[i] = new_id[r as usize];
        }
    }
    (next as usize, target.len())
}

/// Joins every detached fragment to the leaf it continues (see the call in
/// [`segment_points`]): leaf `l` with no graph edge to a stem point, whose
/// most-adjacent leaf `t` is not an apex leaf, and whose smallest geodesic
/// distance lies past the middle of `t`'s geodesic span. Leaf ids are
/// renumbered `1..=n` in order; returns `(n, fragments joined)`.
fn merge_detached_fragments(
    graph: &graph::Graph,
    g: &[f64],
    organ: &[u8],
    leaf: &mut [u32],
    apex: &[bool],
    n_leaves: usize,
) -> (usize, usize) {
    let n = n_leaves + 1;
    let mut stem_edges = vec![0u64; n];
    let mut points = vec![0u64; n];
    let mut g_lo = vec![f64::INFINITY; n];
    let mut g_hi = vec![f64::NEG_INFINITY; n];
    let mut shared: Vec<HashMap<u32, u64>> = vec![HashMap::new(); n];
    for i in 0..leaf.len() {
        let l = leaf[i] as usize;
        if l == 0 || l >= n {
            continue;
        }
        points[l] += 1;
        if g[i].is_finite() {
            g_lo[l] = g_lo[l].min(g[i]);
            g_hi[l] = g_hi[l].max(g[i]);
        }
        for (j, _) in graph.neighbors(i) {
            match (organ[j], leaf[j]) {
                (ORGAN_STEM, _) => stem_edges[l] += 1,
                (ORGAN_LEAF, k) if k > 0 && k as usize != l => {
                    *shared[l].entry(k).or_insert(0) += 1;
                }
                _ => {}
            }
        }
    }
    let mut uf = graph::UnionFind::new(n);
    let mut order: Vec<usize> = (1..n).filter(|&l| points[l] > 0).collect();
    order.sort_by_key(|&l| (points[l], l));
    let mut joined = 0;
    for &l in &order {
        if stem_edges[l] > 0 {
            continue;
        }
        let Some((&t, _)) = shared[l]
            .iter()
            .max_by_key(|(&k, &v)| (v, std::cmp::Reverse(k)))
        else {
            continue;
        };
        let t = t as usize;
        let past_middle = g_lo[l] - g_lo[t] > 0.5 * (g_hi[t] - g_lo[t]);
        if past_middle && !apex.get(t).copied().unwrap_or(true) {
            let (a, b) = (uf.find(l as u32), uf.find(t as u32));
            if a != b {
                uf.union(a, b);
                joined += 1;
            }
        }
    }
    if joined == 0 {
        return (n_leaves, 0);
    }
    let mut new_id: HashMap<u32, u32> = HashMap::new();
    for l in 1..n as u32 {
        if points[l as usize] > 0 {
            let r = uf.find(l);
            let next = new_id.len() as u32 + 1;
            new_id.entry(r).or_insert(next);
        }
    }
    for l in leaf.iter_mut() {
        if *l > 0 && (*l as usize) < n {
            *l = new_id[&uf.find(*l)];
        }
    }
    (new_id.len(), joined)
}

/// [`segment`] on bare positions.
pub fn segment_points(points: &[Point3<f64>], opts: &AutoOptions) -> Result<Segmentation> {
    opts.validate()?;
    if points.is_empty() {
        return Err(Error::InvalidInput(
            "auto segmentation: the cloud is empty".into(),
        ));
    }
    let mut timings = BTreeMap::new();
    let mut parameters = BTreeMap::new();
    let mut notes = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |name: &str, timings: &mut BTreeMap<String, f64>| {
        timings.insert(name.to_string(), clock.elapsed().as_secs_f64());
        clock = Instant::now();
    };

    // 1. Working set.
    let ws = graph::working_set(points, opts.max_working_points);
    let m = ws.points.len();
    if m < MIN_POINTS {
        return Err(Error::InvalidInput(format!(
            "auto segmentation needs at least {MIN_POINTS} distinct finite points, got {m}"
        )));
    }
    let skipped = ws.of_input.iter().filter(|&&w| w == NONE).count();
    if skipped > 0 {
        notes.push(format!("{skipped} non-finite points ignored (organ 0)"));
    }
    let centre = ws.points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / m as f64;
    let wp: Vec<Point3<f64>> = ws.points.iter().map(|p| p - centre).collect();
    parameters.insert("working_points".into(), m as f64);
    parameters.insert("voxel".into(), ws.voxel);
    lap("working_set", &mut timings);

    // 2. Surface graph.
    let kg = graph::knn_graph(&wp, opts.neighbors);
    let spacing = kg.spacing;
    let normals = kg.normals;
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::InvalidInput(
            "auto segmentation: degenerate point spacing".into(),
        ));
    }
    let (g_graph, bridges) = graph::bridge_components(&wp, kg.graph);
    parameters.insert("spacing".into(), spacing);
    parameters.insert("bridges".into(), bridges as f64);
    if bridges > 0 {
        notes.push(format!(
            "{bridges} separate pieces linked to the plant by their nearest point"
        ));
    }
    lap("graph", &mut timings);

    // 3. Up axis and base.
    let (up, base) = match opts.up {
        Some(u) => {
            notes.push("up axis given".into());
            let up = u.normalize();
            let base = find_base(&wp, &g_graph, &up, spacing, true).ok_or_else(|| {
                Error::InvalidInput(
                    "auto segmentation: the cloud has no extent along the up axis".into(),
                )
            })?;
            (up, base)
        }
        None => {
            let e = crate::clean::estimate_up_from_shape(&wp).ok_or_else(|| {
                Error::InvalidInput(
                    "auto segmentation: the points span no volume; cannot estimate the up axis"
                        .into(),
                )
            })?;
            choose_up(&wp, &g_graph, spacing, &e, &mut notes).ok_or_else(|| {
                Error::InvalidInput(
                    "auto segmentation: the cloud has no extent along the up axis".into(),
                )
            })?
        }
    };
    parameters.insert("up_x".into(), up.x);
    parameters.insert("up_y".into(), up.y);
    parameters.insert("up_z".into(), up.z);
    parameters.insert("base_ring".into(), base.ring);
    let sources = base.sources;
    parameters.insert("base_points".into(), sources.len() as f64);
    lap("up", &mut timings);

    // 4. Geodesics.
    let (g, pred) = graph::dijkstra(&g_graph, &sources, None);
    lap("geodesic", &mut timings);

    // 5. Skeleton.
    let delta = opts.bin_width * spacing;
    let sk = skeleton::build(&wp, &g_graph, &g, &pred, delta, opts.bin_window);
    parameters.insert("bin_width".into(), delta);
    parameters.insert("raw_branches".into(), sk.parent.len() as f64);

    // Stem diameter from the slices near the base: the biggest node of bins 1..=8.
    let stem_d = {
        let mut best: HashMap<u32, &skeleton::Node> = HashMap::new();
        for nd in &sk.nodes {
            if (1..=8).contains(&nd.bin) {
                let e = best.entry(nd.bin).or_insert(nd);
                if nd.count > e.count {
                    *e = nd;
                }
            }
        }
        let mut w: Vec<f64> = best
            .values()
            .map(|nd| {
                Slice {
                    bin: nd.bin,
                    count: nd.count,
                    sum: nd.sum,
                    sumsq: nd.sumsq,
                    outer: nalgebra::Matrix3::zeros(),
                }
                .width(delta)
            })
            .collect();
        w.sort_by(f64::total_cmp);
        if w.is_empty() {
            delta
        } else {
            w[w.len() / 2].max(spacing)
        }
    };
    parameters.insert("stem_diameter".into(), stem_d);

    // 6. Simplification.
    // Sparse clouds (few points per organ): the shortest branch kept is
    // at most 5 % of the plant's geodesic extent, but never below 2 bins.
    let g_max = g
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max);
    let l_min = (opts.min_branch_bins * delta).min((0.05 * g_max).max(2.0 * delta));
    parameters.insert("min_branch_length".into(), l_min);
    let tree = skeleton::simplify(&sk, l_min, opts.min_branch_points as u32);
    parameters.insert("branches".into(), tree.alive.len() as f64);
    lap("skeleton", &mut timings);

    // Slices per alive branch.
    let mut slices: HashMap<u32, Vec<Slice>> = HashMap::new();
    {
        let mut acc: HashMap<(u32, u32), Slice> = HashMap::new();
        for nd in &sk.nodes {
            let r = tree.rep[nd.seg as usize];
            let e = acc.entry((r, nd.bin)).or_insert(Slice {
                bin: nd.bin,
                count: 0,
                sum: Vector3::zeros(),
                sumsq: 0.0,
                outer: nalgebra::Matrix3::zeros(),
            });
            e.count += nd.count;
            e.sum += nd.sum;
            e.sumsq += nd.sumsq;
        }
        for ((r, _), s) in acc {
            slices.entry(r).or_default().push(s);
        }
        for v in slices.values_mut() {
            v.sort_by_key(|s| s.bin);
        }
        let mut outer: HashMap<(u32, u32), nalgebra::Matrix3<f64>> = HashMap::new();
        for i in 0..m {
            let sg = sk.seg_of[i];
            if sg != NONE && g[i].is_finite() {
                let c = wp[i].coords;
                *outer
                    .entry((tree.rep[sg as usize], (g[i] / delta) as u32))
                    .or_insert_with(nalgebra::Matrix3::zeros) += c * c.transpose();
            }
        }
        for (r, v) in slices.iter_mut() {
            for sl in v.iter_mut() {
                if let Some(o) = outer.get(&(*r, sl.bin)) {
                    sl.outer = *o;
                }
            }
        }
    }
    let empty: Vec<Slice> = Vec::new();
    let slices_of = |s: u32| slices.get(&s).unwrap_or(&empty);

    // 7. Stem: walk up from the base while the slices stay stem-like
    // (width close to the running stem width, direction close to the
    // running stem direction); at splits follow the child that continues
    // the stem best.
    let cos_max = 50f64.to_radians().cos();
    let mut hist: Vec<(Vector3<f64>, f64, f64)> = Vec::new();
    let running = |hist: &[(Vector3<f64>, f64, f64)]| -> (Vector3<f64>, f64) {
        let k = hist.len();
        let mut w: Vec<f64> = hist[k.saturating_sub(6)..].iter().map(|h| h.1).collect();
        w.sort_by(f64::total_cmp);
        let rw = w.get(w.len() / 2).copied().unwrap_or(stem_d).max(spacing);
        let dir = if k >= 4 {
            let d = hist[k - 1].0 - hist[k.saturating_sub(12)].0;
            if d.norm() > 0.0 {
                d.normalize()
            } else {
                up
            }
        } else {
            up
        };
        (dir, rw)
    };
    let bad_slice = |hist: &[(Vector3<f64>, f64, f64)], s: &Slice| -> bool {
        if hist.len() < 4 {
            return false;
        }
        let (dir, rw) = running(hist);
        let k = hist.len();
        let step = s.centroid() - hist[k.saturating_sub(3)].0;
        let turn = step.norm() > 0.0 && step.normalize().dot(&dir) < cos_max;
        // A strip (a leaf continuing the stem's direction) rather than a
        // tube: the cross-section across the running direction is a
        // segment, not a ring ([`STRIP_ISO`]); only after a tube, i.e.
        // when the stem-like slices so far are mostly ring-like
        // ([`TUBE_ISO`]: a wrong up axis may start the walk on a leaf).
        let strip =
            s.count >= 12 && s.width(delta) >= 3.0 * spacing && s.isotropy(&dir) < STRIP_ISO && {
                let mut iso: Vec<f64> = hist.iter().map(|h| h.2).collect();
                iso.sort_by(f64::total_cmp);
                iso[iso.len() / 2] >= TUBE_ISO
            };
        s.width(delta) > 2.5 * rw || turn || strip
    };
    // Significant tips per branch subtree (long tip branches only).
    let cos_gate = 75f64.to_radians().cos();
    let mut sig_tips = vec![0u32; tree.rep.len()];
    for &sg in tree.alive.iter().rev() {
        let su = sg as usize;
        if tree.children[su].is_empty() && tree.sub_end[su] - tree.g_start[su] >= 2.0 * l_min {
            sig_tips[su] += 1;
        }
        let p = tree.parent[su];
        if p != NONE {
            sig_tips[p as usize] += sig_tips[su];
        }
    }
    let mut chain: Vec<u32> = Vec::new();
    let mut cut: Option<(u32, u32)> = None; // (branch, first leaf bin)
    let mut pending: Option<(u32, u32)> = None; // a cut unless a child continues
    let mut cur = tree.rep[0];
    let mut whorl: Option<(u32, f64)> = None;
    loop {
        chain.push(cur);
        let ss = slices_of(cur);
        let mut j = 0;
        while j < ss.len() {
            let b0 = bad_slice(&hist, &ss[j]);
            if b0 {
                let persist = (j..(j + 3).min(ss.len())).all(|t| bad_slice(&hist, &ss[t]));
                if persist && (j + 3 <= ss.len() || tree.children[cur as usize].is_empty()) {
                    // Slices widened up to a junction (leaf bases fused to
                    // the stem just below where they part, over at most
                    // `apex_max` stem diameters) are no cut when a child
                    // continues the stem past the junction.
                    let run = (ss[ss.len() - 1].bin - ss[j].bin + 1) as f64 * delta;
                    let to_junction = !tree.children[cur as usize].is_empty()
                        && run <= opts.apex_max * stem_d
                        && (j..ss.len()).all(|t| bad_slice(&hist, &ss[t]));
                    if to_junction {
                        pending = Some((cur, ss[j].bin));
                        break;
                    }
                    cut = Some((cur, ss[j].bin));
                    break;
                }
            } else {
                // Slices widened by a leaf base still attached are not used
                // for the running width and direction.
                let w = ss[j].width(delta);
                if hist.len() < 4 || w <= 1.4 * running(&hist).1 {
                    let iso = ss[j].isotropy(&running(&hist).0);
                    hist.push((ss[j].centroid(), w, iso));
                }
            }
            j += 1;
        }
        if cut.is_some() {
            break;
        }
        let kids = &tree.children[cur as usize];
        if kids.is_empty() {
            break;
        }
        // A whorl ([`WHORL_MIN_SLICES`]): the stem ended at this branch's
        // start, and the branch with its subtree is a leaf subtree.
        if chain.len() > 1 {
            if let Some(w_in) = whorl_entry_width(ss.iter().map(|s| s.width(delta))) {
                whorl = Some((cur, w_in));
                chain.pop();
                break;
            }
        }
        let (dir, rw) = running(&hist);
        let anchor = if hist.is_empty() {
            ss.last().map_or(Vector3::zeros(), |s| s.centroid())
        } else {
            hist[hist.len() - hist.len().min(6)].0
        };
        let score = |c: u32| -> Option<f64> {
            // The child's subtree over its first three bins.
            let b0 = slices_of(c).first()?.bin;
            let mut agg: BTreeMap<u32, Slice> = BTreeMap::new();
            let mut stack = vec![c];
            while let Some(sg) = stack.pop() {
                for sl in slices_of(sg) {
                    if sl.bin < b0 + 3 {
                        let e = agg.entry(sl.bin).or_insert(Slice {
                            bin: sl.bin,
                            count: 0,
                            sum: Vector3::zeros(),
                            sumsq: 0.0,
                            outer: nalgebra::Matrix3::zeros(),
                        });
                        e.count += sl.count;
                        e.sum += sl.sum;
                        e.sumsq += sl.sumsq;
                    }
                }
                if slices_of(sg).first().is_some_and(|sl| sl.bin < b0 + 3) {
                    stack.extend(tree.children[sg as usize].iter().copied());
                }
            }
            let mut sum = Vector3::zeros();
            let mut cnt = 0u32;
            let mut w: Vec<f64> = Vec::new();
            for s in agg.values() {
                sum += s.sum;
                cnt += s.count;
                w.push(s.width(delta));
            }
            w.sort_by(f64::total_cmp);
            let wc = w[w.len() / 2].max(spacing);
            let d = sum / cnt.max(1) as f64 - anchor;
            let cosd = if d.norm() > 0.0 {
                d.normalize().dot(&dir)
            } else {
                1.0
            };
            // Against at least half the stem diameter: a base that is a
            // small patch (a rosette whose short stem hides under the
            // leaves on the ground, cleaned) gives a running width of about
            // one spacing, against which every child is "too wide".
            let ratio = wc / rw.max(RW_FLOOR * stem_d);
            if cosd < cos_gate || !(0.2..=4.0).contains(&ratio) {
                return None;
            }
            Some(sig_tips[c as usize] as f64 + 2.0 * cosd - 0.5 * ratio.ln().abs())
        };
        let best = kids
            .iter()
            .filter_map(|&k| score(k).map(|s| (s, k)))
            .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
        match best {
            // After slices widened up to the junction, the stem must
            // resume: the child carries at least two more leaves and its
            // first slices are stem-like again.
            Some((_, k))
                if pending.is_some()
                    && (sig_tips[k as usize] < 2
                        || slices_of(k).iter().take(3).any(|sl| bad_slice(&hist, sl))) =>
            {
                cut = pending.take();
                break;
            }
            Some((_, k)) => {
                pending = None;
                cur = k;
            }
            None => {
                cut = pending.take();
                break;
            }
        }
    }
    let in_chain: std::collections::HashSet<u32> = chain.iter().copied().collect();
    let last = *chain.last().expect("chain is never empty");

    // Leaf subtrees: children of chain branches outside the chain (all
    // children of the last one), plus the part of the last branch past a cut.
    let mut leaf_roots: Vec<u32> = Vec::new();
    for &c in &chain {
        for &k in &tree.children[c as usize] {
            if !in_chain.contains(&k) {
                leaf_roots.push(k);
            }
        }
    }
    // The stem ends a little past its highest node (the apex); a chain
    // tip running on for several stem diameters is the top leaf
    // continuing the stem's direction.
    let apex_bin = if tree.children[last as usize].is_empty() && chain.len() > 1 {
        let g0 = tree.g_start[last as usize];
        let len = tree.sub_end[last as usize] - g0;
        (len > opts.apex_max * stem_d && len >= l_min).then(|| ((g0 + 0.5 * stem_d) / delta) as u32)
    } else {
        None
    };
    let mut top_leaf_bin: Option<u32> = None;
    if let Some((c, b)) = cut {
        let ls = slices_of(c);
        let len = ls
            .last()
            .map_or(0.0, |s| (s.bin.saturating_sub(b) + 1) as f64 * delta);
        let sub_len = tree.sub_end[c as usize] - b as f64 * delta;
        if len.max(sub_len) >= l_min {
            // A cut in the chain's tip past the apex, after slices mostly
            // wider than 1.4 × the tube just past the apex (a bundle of
            // young leaves fused around the apex, which keeps a tube-like
            // cross-section for a while: lettuce; the rolled top leaf of a
            // young maize), is moved back to the apex. The tube's width is
            // that of the tip's first 4 slices from the apex on, at most
            // the stem diameter (which a flared stem foot inflates:
            // TrackPlant3D maize D01 3.37 for a 2.2-wide tube, 0.56 →
            // 0.83 ARI).
            top_leaf_bin = Some(match apex_bin {
                Some(a) if c == last && a < b => {
                    let mut w0: Vec<f64> = ls
                        .iter()
                        .filter(|s| s.bin >= a)
                        .take(4)
                        .map(|s| s.width(delta))
                        .collect();
                    w0.sort_by(f64::total_cmp);
                    let refw = w0.get(w0.len() / 2).copied().unwrap_or(stem_d).min(stem_d);
                    let wide = ls
                        .iter()
                        .filter(|s| (a..b).contains(&s.bin) && s.width(delta) > 1.4 * refw)
                        .count();
                    if 2 * wide >= (b - a) as usize {
                        a
                    } else {
                        b
                    }
                }
                _ => b,
            });
        }
    } else {
        top_leaf_bin = apex_bin;
    }
    leaf_roots.sort_by(|&a, &b| {
        tree.g_start[a as usize]
            .total_cmp(&tree.g_start[b as usize])
            .then(a.cmp(&b))
    });
    // Every leaf subtree is split at junctions whose children are all long
    // compared with the width where they part (leaves fused at their bases:
    // the top of a stem, a maize whorl, a rosette centre); short children
    // (margin lobes, the sides of a notch) stay with their leaf.
    let sub_points = tree.subtree_points(|sg| slices_of(sg).iter().map(|s| s.count as u64).sum());
    let subtree = |r: u32| tree.subtree(r);
    let rule = skeleton::SplitRule {
        split_ratio: opts.split_ratio,
        width_floor: stem_d,
        l_min,
        min_points: 2 * opts.min_branch_points as u64,
    };
    let significant = |c: u32| -> bool {
        // A whorl's children part where it is widest; their length is
        // measured against its entry width instead.
        if let Some((wb, w_in)) = whorl {
            if tree.parent[c as usize] == wb {
                let points = sub_points.get(&c).copied().unwrap_or(0);
                return skeleton::significant_at(&tree, c, w_in, points, &rule);
            }
        }
        skeleton::significant(
            &tree,
            c,
            slices_of(c).first().map_or(0, |s| s.bin),
            slices_of(tree.parent[c as usize]),
            |s| s.bin,
            |s| s.width(delta),
            sub_points.get(&c).copied().unwrap_or(0),
            &rule,
        )
    };
    // Per leaf root: seed groups (one per final leaf) and loose branches
    // (junctions and short children), assigned to the nearest seed later.
    let mut groups_of_root: Vec<(Vec<Vec<u32>>, Vec<u32>)> = Vec::new();
    for &r in &leaf_roots {
        let mut groups: Vec<Vec<u32>> = Vec::new();
        let mut loose: Vec<u32> = Vec::new();
        let mut stack = vec![r];
        while let Some(b) = stack.pop() {
            let kids = &tree.children[b as usize];
            let sig: Vec<u32> = if kids.len() >= 2 {
                kids.iter().copied().filter(|&c| significant(c)).collect()
            } else {
                Vec::new()
            };
            if sig.len() < 2 {
                groups.push(subtree(b));
                continue;
            }
            // Children that keep touching along their length (the two
            // sides of a hole near the junction) belong together.
            let mut owner: HashMap<u32, usize> = HashMap::new();
            for (ci, &c) in sig.iter().enumerate() {
                for sb in subtree(c) {
                    owner.insert(sb, ci);
                }
            }
            let mut shared: HashMap<(usize, usize), u32> = HashMap::new();
            for &(a, b2, n) in &sk.rejoins {
                let (ra, rb) = (tree.rep[a as usize], tree.rep[b2 as usize]);
                if let (Some(&i), Some(&j)) = (owner.get(&ra), owner.get(&rb)) {
                    if i != j {
                        *shared.entry((i.min(j), i.max(j))).or_insert(0) += n;
                    }
                }
            }
            let mut uf = graph::UnionFind::new(sig.len());
            let bins_of = |c: u32| (tree.sub_end[c as usize] - tree.g_start[c as usize]) / delta;
            for (&(i, j), &n) in &shared {
                if n >= 3 && n as f64 >= 0.2 * bins_of(sig[i]).min(bins_of(sig[j])) {
                    uf.union(i as u32, j as u32);
                }
            }
            let mut classes: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
            for (ci, &c) in sig.iter().enumerate() {
                classes.entry(uf.find(ci as u32)).or_default().push(c);
            }
            if classes.len() < 2 {
                groups.push(subtree(b));
                continue;
            }
            loose.push(b);
            for &c in kids {
                if !sig.contains(&c) {
                    loose.extend(subtree(c));
                }
            }
            for members in classes.into_values() {
                if members.len() == 1 {
                    stack.push(members[0]);
                } else {
                    groups.push(members.iter().flat_map(|&c| subtree(c)).collect());
                }
            }
        }
        if groups.len() == 1 {
            groups[0].append(&mut loose);
        }
        groups.sort_by(|a, b| {
            let ga = a
                .iter()
                .map(|&s| tree.g_start[s as usize])
                .fold(f64::INFINITY, f64::min);
            let gb = b
                .iter()
                .map(|&s| tree.g_start[s as usize])
                .fold(f64::INFINITY, f64::min);
            ga.total_cmp(&gb)
        });
        groups_of_root.push((groups, loose));
    }
    // Leaf ids in root order, then the cut remainder of the stem (one more leaf).
    const LOOSE: u32 = u32::MAX;
    let mut leaf_of_branch: HashMap<u32, (u32, u32)> = HashMap::new(); // branch -> (root index, leaf id or LOOSE)
    let mut next_id = 1u32;
    for (ri, (groups, loose)) in groups_of_root.iter().enumerate() {
        for grp in groups {
            for &b in grp {
                leaf_of_branch.insert(b, (ri as u32, next_id));
            }
            next_id += 1;
        }
        for &b in loose {
            leaf_of_branch.insert(b, (ri as u32, LOOSE));
        }
    }
    let top_id = next_id;
    let n_leaves = (next_id - 1) as usize + usize::from(top_leaf_bin.is_some());
    // Petiole: the leading thin slices of each leaf's first branch, ended
    // where the blade's width rises past the petiole's (see
    // [`petiole_end_at`]).
    let mut petiole_end: HashMap<u32, f64> = HashMap::new();
    for &r in &leaf_roots {
        let ls = slices_of(r);
        let widths: Vec<f64> = ls.iter().map(|s| s.width(delta)).collect();
        let wmax = widths.iter().copied().fold(0.0, f64::max);
        let thr = (0.8 * stem_d).min(0.35 * wmax);
        let bins: Vec<u32> = ls.iter().map(|s| s.bin).collect();
        if let Some(e) = petiole_end_at(&bins, &widths, thr, delta) {
            petiole_end.insert(r, e);
        }
    }
    let bin_of = |i: usize| (g[i] / delta) as u32;
    let mut w_organ = vec![ORGAN_NONE; m];
    let mut w_leaf = vec![0u32; m];
    let mut loose_points: Vec<Vec<u32>> = vec![Vec::new(); leaf_roots.len()];
    for i in 0..m {
        let s = sk.seg_of[i];
        if s == NONE {
            continue;
        }
        let r = tree.rep[s as usize];
        if in_chain.contains(&r) {
            if r == last && top_leaf_bin.is_some_and(|b| bin_of(i) >= b) {
                w_organ[i] = ORGAN_LEAF;
                w_leaf[i] = top_id;
            } else {
                w_organ[i] = ORGAN_STEM;
            }
        } else if let Some(&(ri, id)) = leaf_of_branch.get(&r) {
            let root_b = leaf_roots[ri as usize];
            if r == root_b && petiole_end.get(&r).is_some_and(|&e| g[i] < e) {
                w_organ[i] = ORGAN_STEM;
            } else {
                w_organ[i] = ORGAN_LEAF;
                if id == LOOSE {
                    w_leaf[i] = LOOSE;
                    loose_points[ri as usize].push(i as u32);
                } else {
                    w_leaf[i] = id;
                }
            }
        }
    }
    // Loose points take the leaf of the geodesically nearest seed point of
    // their own leaf subtree.
    for (ri, lp) in loose_points.iter().enumerate() {
        if lp.is_empty() {
            continue;
        }
        let ids: std::collections::HashSet<u32> = groups_of_root[ri]
            .0
            .iter()
            .filter_map(|grp| grp.first().and_then(|b| leaf_of_branch.get(b)).map(|x| x.1))
            .collect();
        let seeds: Vec<u32> = (0..m as u32)
            .filter(|&i| ids.contains(&w_leaf[i as usize]))
            .collect();
        let region = |v: usize| w_leaf[v] == LOOSE || ids.contains(&w_leaf[v]);
        let (d, pred) = graph::dijkstra(&g_graph, &seeds, Some(&region));
        let mut order: Vec<u32> = lp
            .iter()
            .copied()
            .filter(|&i| d[i as usize].is_finite())
            .collect();
        order.sort_by(|&a, &b| d[a as usize].total_cmp(&d[b as usize]));
        for &i in &order {
            let p = pred[i as usize];
            if p != NONE {
                w_leaf[i as usize] = w_leaf[p as usize];
            }
        }
        // Unreachable loose points (should not happen: they are connected
        // through their subtree) go to the first leaf of the subtree.
        let fallback = ids.iter().copied().min().unwrap_or(0);
        for &i in lp {
            if w_leaf[i as usize] == LOOSE {
                w_leaf[i as usize] = fallback;
            }
        }
    }
    // Crumbs: leaves far smaller than the median leaf (bits of stem surface
    // between holes, a sliver of a neighbouring leaf) join the label they
    // share the most graph edges with (stem or leaf); ids are renumbered.
    let (n_leaves, crumbs) = merge_crumbs(
        &g_graph,
        &ws.counts,
        &mut w_organ,
        &mut w_leaf,
        n_leaves,
        opts.min_leaf_fraction,
        opts.min_loose_leaf_fraction,
    );
    if crumbs > 0 {
        notes.push(format!(
            "{crumbs} leaf fragments below {:.0} % of the median leaf ({:.0} % if \
             clear of the stem) merged",
            100.0 * opts.min_leaf_fraction,
            100.0 * opts.min_leaf_fraction.max(opts.min_loose_leaf_fraction)
        ));
    }
    // Apex leaves: mostly made of the leaf subtrees leaving the chain's last
    // branch, or of the top leaf past the stem's end.
    let apex_root: std::collections::HashSet<u32> = leaf_roots
        .iter()
        .copied()
        .filter(|&r| tree.parent[r as usize] == last)
        .collect();
    let apex_leaves = |w_leaf: &[u32], n_leaves: usize| -> Vec<bool> {
        let mut votes = vec![(0usize, 0usize); n_leaves + 1];
        for (i, &wl) in w_leaf.iter().enumerate() {
            let l = wl as usize;
            let sg = sk.seg_of[i];
            if l == 0 || sg == NONE {
                continue;
            }
            let r = tree.rep[sg as usize];
            let at_apex = r == last
                || leaf_of_branch
                    .get(&r)
                    .is_some_and(|&(ri, _)| apex_root.contains(&leaf_roots[ri as usize]));
            votes[l].1 += 1;
            votes[l].0 += usize::from(at_apex);
        }
        votes.iter().map(|&(a, t)| t > 0 && 2 * a > t).collect()
    };
    // Detached fragments: a leaf with no graph edge to the stem (petioles
    // included) that begins past the middle of the geodesic span of the
    // leaf it shares the most edges with, that leaf not at the apex, is
    // that leaf's outer part, reached through a leaf crossing it (maize 0.3
    // seed 3: the tip of leaf 4, reached through leaf 6, was a seventh
    // leaf). Apex leaves are left alone: in a rosette the young leaves
    // hang off the fused apex without touching the stem.
    let apex = apex_leaves(&w_leaf, n_leaves);
    let (n_leaves, merged) =
        merge_detached_fragments(&g_graph, &g, &w_organ, &mut w_leaf, &apex, n_leaves);
    if merged > 0 {
        notes.push(format!(
            "{merged} detached leaf fragments joined the leaf they continue"
        ));
    }
    // Fused leaf clusters at the stem's apex: each decomposed again from
    // its own base with the normal-angle edge cost (see `resplit`).
    let n_leaves = if opts.resplit_angle > 0.0 && n_leaves > 0 {
        let mut sizes = vec![0usize; n_leaves + 1];
        for &l in &w_leaf {
            sizes[l as usize] += 1;
        }
        let mut s: Vec<usize> = sizes[1..].to_vec();
        s.sort_unstable();
        let median = s[s.len() / 2];
        let params = resplit::Params {
            delta,
            l_min,
            p_min: opts.min_branch_points as u32,
            split_ratio: opts.split_ratio,
            weight: opts.resplit_angle * spacing,
            min_part: ((resplit::MIN_PART * median as f64) as usize)
                .max(2 * opts.min_branch_points),
        };
        // Candidates: the leaves at the stem's apex (the leaf subtrees
        // leaving the chain's last branch, and the top leaf past the stem's
        // end), where a rosette's young leaves stay nested and fused. Not
        // the others: there the split also parts single leaves (chilli,
        // maize, cauliflower; docs/segmentation.md).
        let candidate = apex_leaves(&w_leaf, n_leaves);
        let n = resplit::resplit(
            &wp,
            &g_graph,
            &normals,
            &g,
            &mut w_leaf,
            &candidate,
            &params,
        );
        if n > n_leaves {
            notes.push(format!(
                "fused leaves at the apex re-split: {} more leaves",
                n - n_leaves
            ));
        }
        n
    } else {
        n_leaves
    };
    lap("label", &mut timings);

    // 9. Stipule and apex per leaf.
    let mut leaves = Vec::with_capacity(n_leaves);
    let mut per_leaf: Vec<Vec<u32>> = vec![Vec::new(); n_leaves];
    for i in 0..m {
        if w_leaf[i] > 0 {
            per_leaf[w_leaf[i] as usize - 1].push(i as u32);
        }
    }
    let mut w_points = vec![0usize; n_leaves];
    for i in 0..m {
        if w_leaf[i] > 0 {
            w_points[w_leaf[i] as usize - 1] += ws.counts[i] as usize;
        }
    }
    for (li, members) in per_leaf.iter().enumerate() {
        let id = li as u32 + 1;
        let (stipule, apex) = if members.is_empty() {
            (None, None)
        } else {
            let b0 = members
                .iter()
                .map(|&i| bin_of(i as usize))
                .min()
                .unwrap_or(0);
            let first: Vec<u32> = members
                .iter()
                .copied()
                .filter(|&i| bin_of(i as usize) <= b0)
                .collect();
            let c = first
                .iter()
                .fold(Vector3::zeros(), |a, &i| a + wp[i as usize].coords)
                / first.len() as f64;
            let st = *first
                .iter()
                .min_by(|&&a, &&b| {
                    (wp[a as usize].coords - c)
                        .norm()
                        .total_cmp(&(wp[b as usize].coords - c).norm())
                })
                .expect("first slice is not empty");
            let (d, _) = graph::dijkstra(&g_graph, &[st], Some(&|v| w_leaf[v] == id));
            let ap = members
                .iter()
                .copied()
                .filter(|&i| d[i as usize].is_finite())
                .max_by(|&a, &b| d[a as usize].total_cmp(&d[b as usize]).then(b.cmp(&a)))
                .unwrap_or(st);
            (
                Some(wp[st as usize] + centre),
                Some(wp[ap as usize] + centre),
            )
        };
        leaves.push(LeafInfo {
            id,
            points: w_points[li],
            stipule,
            apex,
        });
    }
    lap("apex", &mut timings);

    // Back to the input points.
    let mut organ = vec![ORGAN_NONE; points.len()];
    let mut leaf = vec![0u32; points.len()];
    for (i, &w) in ws.of_input.iter().enumerate() {
        if w != NONE {
            organ[i] = w_organ[w as usize];
            leaf[i] = w_leaf[w as usize];
        }
    }
    if n_leaves == 0 {
        notes.push("no leaf found: the cloud is a single unbranched structure".into());
    }
    lap("output", &mut timings);
    let total: f64 = timings.values().sum();
    timings.insert("total".into(), total);
    Ok(Segmentation {
        method: "auto".into(),
        organ,
        leaf,
        leaves,
        parameters,
        timings,
        notes,
    })
}
#[cfg(test)]
mod tests {
    use super::{
        merge_crumbs, merge_detached_fragments, petiole_end_at, segment, whorl_entry_width,
        AutoOptions, Slice,
    };
    use crate::cloud::PointCloud;
    use crate::segment::{ORGAN_LEAF, ORGAN_STEM};
    use nalgebra::{Matrix3, Point3, Vector3};
    use std::f64::consts::TAU;

    #[test]
    fn a_small_leaf_on_the_stem_stays_a_slivers_joins_its_neighbour() {
        // Stem 0..=3 (chain); leaves 1, 2, 3 of 100 points each (chains
        // off stem points 1, 2, 3); leaf 4, 8 points (8 % of the median)
        // off stem point 0: a small leaf, kept by default; leaf 5, 8
        // points beside leaf 1's tip and clear of the stem: a sliver,
        // joins leaf 1; leaf 6, 3 points off the stem (3 %): a crumb,
        // becomes stem.
        let mut leaf = vec![0u32; 4];
        let mut edges: Vec<(u32, u32, f32)> = vec![(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0)];
        let mut add = |id: u32, n: usize, from: usize| {
            let first = leaf.len();
            for k in 0..n {
                leaf.push(id);
                let a = if k == 0 { from } else { first + k - 1 };
                edges.push((a as u32, (first + k) as u32, 1.0));
            }
            first
        };
        let l1 = add(1, 100, 1);
        add(2, 100, 2);
        add(3, 100, 3);
        let l4 = add(4, 8, 0);
        let l5 = add(5, 8, l1 + 99);
        let l6 = add(6, 3, 0);
        let graph = super::graph::Graph::from_edges(leaf.len(), edges);
        let organ0: Vec<u8> = leaf
            .iter()
            .map(|&l| if l == 0 { ORGAN_STEM } else { ORGAN_LEAF })
            .collect();
        let counts = vec![1u32; leaf.len()];
        let o = AutoOptions::default();
        let (mut organ, mut w) = (organ0.clone(), leaf.clone());
        let (n, merged) = merge_crumbs(
            &graph,
            &counts,
            &mut organ,
            &mut w,
            6,
            o.min_leaf_fraction,
            o.min_loose_leaf_fraction,
        );
        assert_eq!((n, merged), (4, 2));
        assert!((l4..l4 + 8).all(|i| w[i] == 4 && organ[i] == ORGAN_LEAF));
        assert!((l5..l5 + 8).all(|i| w[i] == w[l1]));
        assert!((l6..l6 + 3).all(|i| w[i] == 0 && organ[i] == ORGAN_STEM));
        // At 10 % for every leaf (the former default) the small leaf is
        // merged too: into the stem it hangs from.
        let (mut organ, mut w) = (organ0, leaf);
        let (n, merged) = merge_crumbs(&graph, &counts, &mut organ, &mut w, 6, 0.1, 0.1);
        assert_eq!((n, merged), (3, 3));
        assert!((l4..l4 + 8).all(|i| w[i] == 0 && organ[i] == ORGAN_STEM));
    }

    #[test]
    fn a_detached_fragment_past_a_leafs_middle_joins_it() {
        // Stem 0-1; leaf 1 = 2..=11 (g 2..11) off the stem; leaf 2 = 12..=14
        // (g 9..11) beside leaf 1's outer part, no stem edge: a fragment;
        // leaf 3 = 15-16 (g 3, 4) beside leaf 1's base: a young leaf, kept;
        // leaf 5 = 19..=24 (g 2..7) an apex leaf, and leaf 4 = 17-18
        // (g 10, 11) past its middle: kept, apex leaves are left alone.
        let mut g = vec![0.0, 1.0];
        g.extend((2..=11).map(f64::from));
        g.extend([9.0, 10.0, 11.0, 3.0, 4.0, 10.0, 11.0]);
        g.extend((2..=7).map(f64::from));
        let mut edges = vec![(0, 1, 1.0), (1, 2, 1.0), (1, 19, 1.0)];
        edges.extend((2..11).map(|i| (i, i + 1, 1.0)));
        edges.extend([(12, 13, 1.0), (13, 14, 1.0), (12, 9, 1.0), (13, 10, 1.0)]);
        edges.extend([(15, 16, 1.0), (15, 3, 1.0), (16, 4, 1.0)]);
        edges.extend((19..24).map(|i| (i, i + 1, 1.0)));
        edges.extend([(17, 18, 1.0), (17, 24, 1.0)]);
        let graph = super::graph::Graph::from_edges(g.len(), edges);
        let mut organ = vec![ORGAN_LEAF; g.len()];
        organ[0] = ORGAN_STEM;
        organ[1] = ORGAN_STEM;
        let mut leaf = vec![0u32; g.len()];
        for (i, l) in leaf.iter_mut().enumerate().skip(2) {
            *l = match i {
                2..=11 => 1,
                12..=14 => 2,
                15 | 16 => 3,
                17 | 18 => 4,
                _ => 5,
            };
        }
        let labels = leaf.clone();
        let apex = vec![false, false, false, false, false, true];
        let (n, joined) = merge_detached_fragments(&graph, &g, &organ, &mut leaf, &apex, 5);
        assert_eq!((n, joined), (4, 1));
        assert!((12..=14).all(|i| leaf[i] == leaf[2]));
        assert!(leaf[15] != leaf[2] && leaf[17] != leaf[19] && leaf[17] != leaf[2]);
        let mut ids: Vec<u32> = leaf[2..].to_vec();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids, vec![1, 2, 3, 4]);
        assert_eq!(&leaf[..2], &[0, 0]);
        // With leaf 1 at the apex too, nothing is joined.
        let mut leaf2 = labels.clone();
        let apex2 = vec![false, true, false, false, false, true];
        let (n2, j2) = merge_detached_fragments(&graph, &g, &organ, &mut leaf2, &apex2, 5);
        assert_eq!((n2, j2), (5, 0));
        assert_eq!(leaf2, labels);
    }

    fn slice_of(points: &[Vector3<f64>]) -> Slice {
        Slice {
            bin: 0,
            count: points.len() as u32,
            sum: points.iter().sum(),
            sumsq: points.iter().map(|p| p.norm_squared()).sum(),
            outer: points.iter().map(|p| p * p.transpose()).sum(),
        }
    }

    #[test]
    fn isotropy_tells_a_tube_from_a_strip() {
        // A ring of radius 2 around the axis (1, 1, 1) through (5, -3, 7),
        // tilted: isotropic across its own axis, not across z.
        let axis = Vector3::new(1.0, 1.0, 1.0).normalize();
        let a = axis.cross(&Vector3::x()).normalize();
        let b = axis.cross(&a);
        let c = Vector3::new(5.0, -3.0, 7.0);
        let ring: Vec<Vector3<f64>> = (0..40)
            .map(|k| {
                let t = k as f64 * std::f64::consts::TAU / 40.0;
                c + 2.0 * (a * t.cos() + b * t.sin()) + axis * (0.01 * k as f64)
            })
            .collect();
        let s = slice_of(&ring);
        assert!(s.isotropy(&axis) > 0.95, "{}", s.isotropy(&axis));
        assert!(
            s.isotropy(&Vector3::z()) < 0.9,
            "{}",
            s.isotropy(&Vector3::z())
        );
        // A strip across the axis (a flat leaf cut across): a segment.
        let strip: Vec<Vector3<f64>> = (0..40)
            .map(|k| c + a * (k as f64 * 0.1) + b * (0.02 * (k % 3) as f64))
            .collect();
        assert!(slice_of(&strip).isotropy(&axis) < 0.01);
        // Unknown (no outer products): 1.
        let mut u = slice_of(&strip);
        u.outer = Matrix3::zeros();
        assert_eq!(u.isotropy(&axis), 1.0);
    }

    #[test]
    fn petiole_ends_where_the_blade_outgrows_the_tube() {
        // Bins 10..=21: a tube of width 0.25, then the blade widening by
        // 0.16 per bin from bin 19 (0.44); the line through bins 19 and 20
        // meets 0.25 at 19.5 - 0.19 / 0.16 = 18.3125 bins.
        let widths = [
            0.25, 0.26, 0.24, 0.25, 0.25, 0.26, 0.24, 0.25, 0.29, 0.44, 0.60, 0.76,
        ];
        let bins: Vec<u32> = (10..22).collect();
        let e = petiole_end_at(&bins, &widths, 0.5, 2.0).unwrap();
        assert!((e - 2.0 * 18.3125).abs() < 1e-9, "{e}");
        // Only whole bins without a rise: the end of the last narrow slice.
        let flat = [0.25; 6];
        let e = petiole_end_at(&bins[..6], &flat, 0.5, 2.0).unwrap();
        assert_eq!(e, 2.0 * 16.0);
        // A blade from the first slice: no petiole.
        assert_eq!(petiole_end_at(&bins[..3], &[0.8, 0.9, 1.0], 0.5, 2.0), None);
        // The hinge never moves more than two bins before the rise.
        let slow = [0.25, 0.25, 0.25, 0.26, 0.40, 0.41];
        let e = petiole_end_at(&bins[..6], &slow, 0.5, 1.0).unwrap();
        assert!((e - 12.0).abs() < 1e-9, "{e}");
    }

    #[test]
    fn a_whorl_widens_steadily_a_junction_only_at_its_end() {
        // Rolled leaves (young maize, TrackPlant3D D02): 2.5 → 7.5 over 24 slices.
        let whorl: Vec<f64> = (0..24).map(|k| 2.5 + 5.0 * k as f64 / 23.0).collect();
        assert_eq!(whorl_entry_width(whorl.iter().copied()), Some(whorl[1]));
        // A stem widened by leaf bases over its last slices only (tobacco):
        // the middle third is the stem's width.
        let junction: Vec<f64> = (0..16)
            .map(|k| {
                if k < 11 {
                    0.8
                } else {
                    0.8 + 0.4 * (k - 10) as f64
                }
            })
            .collect();
        assert_eq!(whorl_entry_width(junction.iter().copied()), None);
        // Too short (a tomato internode widening into a junction), and a
        // tube of constant width.
        assert_eq!(whorl_entry_width(whorl[..10].iter().copied()), None);
        assert_eq!(whorl_entry_width(std::iter::repeat_n(2.0, 30)), None);
    }

    /// Points on a surface `f(u, v)`, `u, v ∈ [0, 1]`, `nu × nv` of them,
    /// jittered by a fixed pattern.
    fn sheet(
        out: &mut Vec<Point3<f64>>,
        nu: usize,
        nv: usize,
        f: impl Fn(f64, f64) -> Point3<f64>,
    ) {
        for i in 0..nu {
            for j in 0..nv {
                let ju = 0.3 * (((i * 7 + j * 13) % 11) as f64 / 11.0 - 0.5);
                let jv = 0.3 * (((i * 5 + j * 3) % 7) as f64 / 7.0 - 0.5);
                out.push(f(
                    (i as f64 + 0.5 + ju) / nu as f64,
                    (j as f64 + 0.5 + jv) / nv as f64,
                ));
            }
        }
    }

    /// A young monocot (spacing ~0.25): a stem of radius 1 up to z = 16,
    /// where leaf 1 leaves it; above, the rolled leaves 2 and 3 make one
    /// tube that widens from radius 1 to 3 up to z = 40, where its two halves
    /// part and lean away from each other for 30 more.
    fn young_monocot() -> (Vec<Point3<f64>>, Vec<u32>) {
        let mut p = Vec::new();
        let mut label = Vec::new();
        // Stem, truth 0.
        sheet(&mut p, 25, 64, |u, v| {
            Point3::new((TAU * u).cos(), (TAU * u).sin(), 16.0 * v)
        });
        label.resize(p.len(), 0);
        // Leaf 1: an arching strap from the stem's side at z = 14-16.
        sheet(&mut p, 100, 10, |u, v| {
            let t = 25.0 * u;
            Point3::new(
                1.0 + t,
                3.0 * (v - 0.5),
                14.0 + 2.5 * v.min(0.5) + 0.5 * t - 0.012 * t * t,
            )
        });
        label.resize(p.len(), 1);
        // The whorl, z = 16-40, radius 1 → 3; then its +y half is leaf 2 and
        // its -y half leaf 3, drifting apart by 0.8 per unit of height.
        let n0 = p.len();
        sheet(&mut p, 50, 96, |u, v| {
            let r = 1.0 + 2.0 * v;
            Point3::new(r * (TAU * u).cos(), r * (TAU * u).sin(), 16.0 + 24.0 * v)
        });
        label.extend(p[n0..].iter().map(|q| if q.y >= 0.0 { 2 } else { 3 }));
        for (l, side) in [(2u32, 1.0), (3u32, -1.0)] {
            sheet(&mut p, 38, 120, |u, v| {
                let a = 0.5 * TAU * u;
                let z = 30.0 * v;
                Point3::new(3.0 * a.cos(), side * (3.0 * a.sin() + 0.8 * z), 40.0 + z)
            });
            label.resize(p.len(), l);
        }
        (p, label)
    }

    #[test]
    fn a_young_monocots_whorl_is_leaves_not_stem() {
        let (points, truth) = young_monocot();
        let cloud = PointCloud::from_positions(points.clone());
        let opts = AutoOptions {
            up: Some(Vector3::z()),
            ..Default::default()
        };
        let s = segment(&cloud, &opts).unwrap();
        assert_eq!(s.leaf_count(), 3, "{:?}", s.notes);
        // The stem below leaf 1 is stem; the whorl above z = 20 is leaf, its
        // +y and -y halves in different leaves, each with its own upper part.
        let (mut stem_ok, mut stem_n, mut whorl_leaf, mut whorl_n) = (0, 0, 0, 0);
        let mut pairs = std::collections::BTreeMap::new();
        for (i, p) in points.iter().enumerate() {
            if truth[i] == 0 && p.z < 13.0 {
                stem_n += 1;
                stem_ok += usize::from(s.organ[i] == ORGAN_STEM);
            }
            if truth[i] >= 2 && p.z > 20.0 {
                whorl_n += 1;
                whorl_leaf += usize::from(s.organ[i] == ORGAN_LEAF);
                if s.organ[i] == ORGAN_LEAF {
                    *pairs.entry((truth[i], s.leaf[i])).or_insert(0usize) += 1;
                }
            }
        }
        assert!(
            stem_ok as f64 >= 0.97 * stem_n as f64,
            "stem {stem_ok}/{stem_n}"
        );
        assert!(
            whorl_leaf as f64 >= 0.9 * whorl_n as f64,
            "whorl as leaf {whorl_leaf}/{whorl_n}"
        );
        // Each of leaves 2 and 3 is mostly one predicted leaf, not the same one.
        let best = |t: u32| {
            pairs
                .iter()
                .filter(|((tt, _), _)| *tt == t)
                .max_by_key(|(_, &n)| n)
                .map(|((_, l), _)| *l)
        };
        assert_ne!(best(2), best(3), "{pairs:?}");
    }
}
