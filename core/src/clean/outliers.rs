//! Statistical and radius outlier removal.
//!
//! * **Statistical outlier removal** (SOR), as PCL's
//!   `StatisticalOutlierRemoval` and Open3D's `remove_statistical_outlier`
//!   define it: for every point, the mean distance `d̄ᵢ` to its `k` nearest
//!   neighbours; over all points, the mean `μ` and the sample standard
//!   deviation `σ` of `d̄ᵢ`; points with `d̄ᵢ > μ + std_ratio · σ` are
//!   outliers. An optional floor ([`SorOptions::protect_ratio`]) never
//!   removes points whose `d̄ᵢ` is within a multiple of the median `d̄`: on
//!   a clean plant-only cloud `σ` is tiny and plain SOR would shave off leaf
//!   edges and sparser patches. Optionally ([`SorOptions::rescue_attached`])
//!   a flagged point is kept when one of its `k` neighbours is close
//!   (within twice the median mean neighbour distance) and kept,
//!   repeatedly — the tip of a thin petiole is attached to the plant, an
//!   outlier is not.
//! * **Radius outlier removal** (ROR), as PCL's `RadiusOutlierRemoval`:
//!   points with fewer than `min_neighbors` *other* points within `radius`
//!   are outliers.
//!
//! Points with non-finite coordinates are always removed by both.

use nalgebra::Point3;
use rayon::prelude::*;

use super::{check_cloud, spacing_of, Filtered, Length, StepReport};
use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::spatial::SpatialIndex;

/// Options of statistical outlier removal.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SorOptions {
    /// Number of nearest neighbours whose mean distance is taken (≥ 1;
    /// PCL's `meanK`, Open3D's `nb_neighbors`). Default 20.
    pub k: usize,
    /// Standard-deviation multiplier of the threshold (PCL's
    /// `stddevMulThresh`, Open3D's `std_ratio`); finite. Default 2.0.
    pub std_ratio: f64,
    /// Never remove a point whose mean neighbour distance is at most this
    /// multiple of the median mean neighbour distance (`None`: plain
    /// PCL/Open3D behaviour); must be ≥ 1. Scale-free, and insensitive to
    /// how regularly the surface is sampled. Default `None`; the [`clean`]
    /// pipeline uses 3.
    ///
    /// [`clean`]: super::clean
    pub protect_ratio: Option<f64>,
    /// Keep flagged points with a kept neighbour (among their `k` nearest)
    /// within twice the median mean neighbour distance, repeatedly.
    /// Default `false`; the [`clean`] pipeline uses `true`.
    ///
    /// [`clean`]: super::clean
    pub rescue_attached: bool,
}

impl Default for SorOptions {
    fn default() -> Self {
        SorOptions {
            k: 20,
            std_ratio: 2.0,
            protect_ratio: None,
            rescue_attached: false,
        }
    }
}

impl SorOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::option("sor.k", "must be at least 1"));
        }
        if !self.std_ratio.is_finite() {
            return Err(Error::option(
                "sor.std_ratio",
                format!("must be finite, got {}", self.std_ratio),
            ));
        }
        if let Some(r) = self.protect_ratio {
            if !(r.is_finite() && r >= 1.0) {
                return Err(Error::option(
                    "sor.protect_ratio",
                    format!("must be finite and >= 1, got {r}"),
                ));
            }
        }
        Ok(())
    }
}

/// Options of radius outlier removal.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RorOptions {
    /// Search radius. Default `Auto(3.0)` (3 × median spacing).
    pub radius: Length,
    /// Minimum number of *other* points within `radius` for a point to be
    /// kept (PCL semantics). Default 5.
    pub min_neighbors: usize,
}

impl Default for RorOptions {
    fn default() -> Self {
        RorOptions {
            radius: Length::Auto(3.0),
            min_neighbors: 5,
        }
    }
}

impl RorOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        self.radius.validate("ror.radius", false)
    }
}

/// SOR keep-mask over the points of `index` (one entry per point given to
/// the index; non-indexed points are removed).
pub fn statistical_outlier_mask(
    index: &SpatialIndex,
    opts: &SorOptions,
) -> Result<(Vec<bool>, StepReport)> {
    opts.validate()?;
    let mut report = StepReport::new("statistical_outliers", index.len());
    report.param("k", opts.k as f64);
    report.param("std_ratio", opts.std_ratio);
    let mean_d: Vec<f64> = index.map_knn(opts.k, |_, nb| {
        if nb.is_empty() {
            f64::NAN
        } else {
            nb.iter().map(|n| n.distance).sum::<f64>() / nb.len() as f64
        }
    });
    let valid: Vec<f64> = mean_d.iter().copied().filter(|d| !d.is_nan()).collect();
    if valid.len() < 2 {
        let keep: Vec<bool> = (0..index.len()).map(|i| index.is_indexed(i)).collect();
        report.count_mask(&keep);
        report.skipped = true;
        report.note("fewer than two indexed points: no statistics, nothing removed");
        return Ok((keep, report));
    }
    let n = valid.len() as f64;
    let mu = valid.iter().sum::<f64>() / n;
    let var = valid.iter().map(|d| (d - mu) * (d - mu)).sum::<f64>() / (n - 1.0);
    let sigma = var.sqrt();
    let threshold = mu + opts.std_ratio * sigma;
    let median = {
        let mut v = valid.clone();
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    report.param("median_distance", median);
    let floor = match opts.protect_ratio {
        None => f64::NEG_INFINITY,
        Some(r) => {
            report.param("protect_ratio", r);
            report.param("protected_below", r * median);
            r * median
        }
    };
    report.param("mean_distance", mu);
    report.param("std_distance", sigma);
    report.param("threshold", threshold);
    let mut keep: Vec<bool> = mean_d
        .iter()
        .map(|&d| !d.is_nan() && (d <= threshold || d <= floor))
        .collect();
    if opts.rescue_attached {
        let reach = 2.0 * median;
        let mut rescued = 0usize;
        // Close neighbours of every flagged point (flagged points are few).
        let flagged: Vec<usize> = (0..keep.len())
            .filter(|&i| !keep[i] && !mean_d[i].is_nan())
            .collect();
        let close: Vec<Vec<u32>> = flagged
            .par_iter()
            .map(|&i| {
                index
                    .neighbors_of(i, opts.k)
                    .iter()
                    .filter(|n| n.distance <= reach)
                    .map(|n| n.index as u32)
                    .collect()
            })
            .collect();
        let mut pending: Vec<usize> = (0..flagged.len()).collect();
        for _round in 0..100 {
            let before = pending.len();
            pending.retain(|&f| {
                let attached = close[f].iter().any(|&j| keep[j as usize]);
                if attached {
                    keep[flagged[f]] = true;
                    rescued += 1;
                }
                !attached
            });
            if pending.len() == before {
                break;
            }
        }
        report.param("rescued", rescued as f64);
        if rescued > 0 {
            report.note(format!(
                "{rescued} flagged point(s) kept: attached to kept points (a neighbour within \
                 {reach:.6})"
            ));
        }
    }
    report.count_mask(&keep);
    let nan = mean_d.len() - valid.len();
    if nan > 0 {
        report.note(format!("{nan} non-finite point(s) removed"));
    }
    report.note(format!(
        "removed points whose mean distance to their {} nearest neighbours exceeds {threshold:.6} \
         (mean {mu:.6} + {} x std {sigma:.6}){}",
        opts.k,
        opts.std_ratio,
        if floor > 0.0 {
            format!(", unless at most {floor:.6}")
        } else {
            String::new()
        }
    ));
    Ok((keep, report))
}

/// ROR keep-mask over the points of `index` (non-indexed points are
/// removed). `spacing` resolves an `Auto` radius; computed when `None` and
/// needed.
pub fn radius_outlier_mask(
    index: &SpatialIndex,
    opts: &RorOptions,
    spacing: Option<f64>,
) -> Result<(Vec<bool>, StepReport)> {
    opts.validate()?;
    let s = match (spacing, opts.radius) {
        (Some(s), _) => s,
        (None, Length::Absolute(_)) => 0.0,
        (None, Length::Auto(_)) => spacing_of(index)?.median,
    };
    let r = opts.radius.resolve(s);
    let mut report = StepReport::new("radius_outliers", index.len());
    report.param("radius", r);
    report.param("min_neighbors", opts.min_neighbors as f64);
    let counts = index.radius_count_all(r);
    let keep: Vec<bool> = (0..index.len())
        .map(|i| index.is_indexed(i) && counts[i] >= opts.min_neighbors)
        .collect();
    report.count_mask(&keep);
    report.note(format!(
        "removed points with fewer than {} other points within {r:.6}",
        opts.min_neighbors
    ));
    Ok((keep, report))
}

/// Statistical outlier removal on a cloud (see the [module docs](self)).
pub fn remove_statistical_outliers(cloud: &PointCloud, opts: &SorOptions) -> Result<Filtered> {
    opts.validate()?;
    check_cloud(cloud)?;
    let index = SpatialIndex::new(&cloud.positions);
    let (keep, report) = statistical_outlier_mask(&index, opts)?;
    Ok(Filtered::from_mask(cloud, &keep, report))
}

/// Radius outlier removal on a cloud (see the [module docs](self)).
pub fn remove_radius_outliers(cloud: &PointCloud, opts: &RorOptions) -> Result<Filtered> {
    opts.validate()?;
    check_cloud(cloud)?;
    let index = SpatialIndex::new(&cloud.positions);
    let (keep, report) = radius_outlier_mask(&index, opts, None)?;
    Ok(Filtered::from_mask(cloud, &keep, report))
}

/// Mean distance to the `k` nearest neighbours of every point (NaN for
/// non-indexed points); exposed for diagnostics and tests.
pub fn mean_knn_distances(points: &[Point3<f64>], k: usize) -> Vec<f64> {
    SpatialIndex::new(points).map_knn(k, |_, nb| {
        if nb.is_empty() {
            f64::NAN
        } else {
            nb.iter().map(|n| n.distance).sum::<f64>() / nb.len() as f64
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A 100 × 100 grid (spacing 0.01) plus 50 uniform outliers above it.
    fn grid_with_outliers() -> (Vec<Point3<f64>>, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut pts = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                pts.push(Point3::new(
                    i as f64 * 0.01,
                    j as f64 * 0.01,
                    rng.random_range(-0.001..0.001),
                ));
            }
        }
        let n = pts.len();
        for _ in 0..50 {
            pts.push(Point3::new(
                rng.random_range(0.0..1.0),
                rng.random_range(0.0..1.0),
                rng.random_range(0.1..1.0),
            ));
        }
        (pts, n)
    }

    #[test]
    fn sor_matches_definition_and_removes_outliers() {
        let (pts, n) = grid_with_outliers();
        let index = SpatialIndex::new(&pts);
        let opts = SorOptions::default();
        let (keep, rep) = statistical_outlier_mask(&index, &opts).unwrap();
        // Reference implementation of the definition.
        let d = mean_knn_distances(&pts, 20);
        let mu = d.iter().sum::<f64>() / d.len() as f64;
        let sd = (d.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (d.len() - 1) as f64).sqrt();
        for i in 0..pts.len() {
            assert_eq!(keep[i], d[i] <= mu + 2.0 * sd, "point {i}");
        }
        assert!(keep[n..].iter().all(|&k| !k), "every outlier removed");
        assert_eq!(rep.removed, keep.iter().filter(|&&k| !k).count());
        assert!((rep.parameters["threshold"] - (mu + 2.0 * sd)).abs() < 1e-12);
    }

    #[test]
    fn sor_floor_protects_clean_surfaces() {
        // A clean grid: plain SOR removes its border; the floor keeps all.
        let (pts, n) = grid_with_outliers();
        let pts = &pts[..n];
        let index = SpatialIndex::new(pts);
        let (keep, _) = statistical_outlier_mask(&index, &SorOptions::default()).unwrap();
        assert!(keep.iter().any(|&k| !k), "plain SOR trims the border");
        let opts = SorOptions {
            protect_ratio: Some(3.0),
            ..Default::default()
        };
        let (keep, rep) = statistical_outlier_mask(&index, &opts).unwrap();
        assert_eq!(rep.removed, 0, "{rep:?}");
        assert!(keep.iter().all(|&k| k));
    }

    #[test]
    fn rescue_keeps_thin_attached_structures() {
        // A grid with a thin "petiole" (a line of points) sticking out
        // sideways, and two isolated outliers.
        let (mut pts, n) = grid_with_outliers();
        pts.truncate(n);
        for i in 1..=60 {
            pts.push(Point3::new(0.99 + i as f64 * 0.02, 0.5, 0.0));
        }
        let n_line = pts.len();
        pts.push(Point3::new(3.0, 3.0, 3.0));
        pts.push(Point3::new(-2.0, 0.5, 1.0));
        let index = SpatialIndex::new(&pts);
        let plain = SorOptions {
            protect_ratio: Some(3.0),
            ..Default::default()
        };
        let (keep, _) = statistical_outlier_mask(&index, &plain).unwrap();
        assert!(
            keep[n..n_line].iter().any(|&k| !k),
            "the line's tip is flagged"
        );
        let rescue = SorOptions {
            rescue_attached: true,
            ..plain
        };
        let (keep, rep) = statistical_outlier_mask(&index, &rescue).unwrap();
        assert!(keep[..n_line].iter().all(|&k| k), "{rep:?}");
        assert!(!keep[n_line] && !keep[n_line + 1]);
        assert!(rep.parameters["rescued"] > 0.0);
    }

    #[test]
    fn ror_counts_other_points() {
        let (pts, n) = grid_with_outliers();
        let index = SpatialIndex::new(&pts);
        let opts = RorOptions {
            radius: Length::Absolute(0.0111),
            min_neighbors: 2,
        };
        let (keep, rep) = radius_outlier_mask(&index, &opts, None).unwrap();
        assert!(
            keep[..n].iter().all(|&k| k),
            "grid points have >= 2 neighbours"
        );
        assert!(keep[n..].iter().filter(|&&k| k).count() <= 2);
        assert_eq!(rep.parameters["radius"], 0.0111);
        // Corner points have exactly 2 others within 0.0111.
        let strict = RorOptions {
            min_neighbors: 4,
            ..opts
        };
        let (keep, _) = radius_outlier_mask(&index, &strict, None).unwrap();
        assert!(!keep[0], "a corner has fewer than 4 neighbours");
        assert!(keep[101], "an interior point has 4");
    }

    #[test]
    fn bad_options_and_degenerate_clouds() {
        let bad = SorOptions {
            k: 0,
            ..Default::default()
        };
        assert!(matches!(bad.validate(), Err(Error::InvalidOption { .. })));
        let bad = SorOptions {
            std_ratio: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let bad = SorOptions {
            protect_ratio: Some(0.5),
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let bad = RorOptions {
            radius: Length::Auto(-1.0),
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        assert!(
            remove_statistical_outliers(&PointCloud::default(), &SorOptions::default()).is_err()
        );
        // One point: kept, no panic.
        let one = PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0)]);
        let f = remove_statistical_outliers(&one, &SorOptions::default()).unwrap();
        assert_eq!(f.cloud.len(), 1);
        // NaN points are removed, others untouched.
        let mut pts: Vec<_> = (0..30).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        pts[4] = Point3::new(f64::NAN, 0.0, 0.0);
        let f = remove_statistical_outliers(
            &PointCloud::from_positions(pts),
            &SorOptions {
                k: 3,
                std_ratio: 5.0,
                protect_ratio: None,
                rescue_attached: false,
            },
        )
        .unwrap();
        assert_eq!(f.cloud.len(), 29);
        assert!(!f.kept.contains(&4));
        // Identical points: ROR with an auto radius cannot infer a scale.
        let same = PointCloud::from_positions(vec![Point3::new(1.0, 1.0, 1.0); 10]);
        assert!(remove_radius_outliers(&same, &RorOptions::default()).is_err());
        let f = remove_statistical_outliers(&same, &SorOptions::default()).unwrap();
        assert_eq!(f.cloud.len(), 10);
    }
}
