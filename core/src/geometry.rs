//! Small geometric primitives shared by the pipeline stages: principal
//! component analysis of point sets and oriented planes.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Principal axes of a point set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pca {
    /// Mean of the points.
    pub mean: Point3<f64>,
    /// Unit axes, sorted by decreasing variance (`axes[0]` = direction of
    /// largest spread, `axes[2]` = normal of the best-fit plane).
    pub axes: [Vector3<f64>; 3],
    /// Variances along `axes`, decreasing, non-negative.
    pub variances: [f64; 3],
}

impl Pca {
    /// PCA of the points yielded by `points`; `None` when there are none.
    pub fn fit<'a, I>(points: I) -> Option<Pca>
    where
        I: IntoIterator<Item = &'a Point3<f64>>,
        I::IntoIter: Clone,
    {
        let it = points.into_iter();
        let mut n = 0usize;
        let mut sum = Vector3::zeros();
        for p in it.clone() {
            n += 1;
            sum += p.coords;
        }
        if n == 0 {
            return None;
        }
        let mean = sum / n as f64;
        let mut cov = Matrix3::zeros();
        for p in it {
            let d = p.coords - mean;
            cov += d * d.transpose();
        }
        cov /= n as f64;
        Some(Self::from_covariance(Point3::from(mean), cov))
    }

    /// PCA from a mean and a (symmetric) covariance matrix.
    pub fn from_covariance(mean: Point3<f64>, cov: Matrix3<f64>) -> Pca {
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let axes = order.map(|i| {
            let v: Vector3<f64> = eig.eigenvectors.column(i).into();
            let n = v.norm();
            if n > 0.0 && n.is_finite() {
                v / n
            } else {
                Vector3::zeros()
            }
        });
        let variances = order.map(|i| eig.eigenvalues[i].max(0.0));
        Pca {
            mean,
            axes,
            variances,
        }
    }

    /// Linearity `(λ1 − λ2) / λ1` in `[0, 1]` (1 = a line).
    pub fn linearity(&self) -> f64 {
        let [l1, l2, _] = self.variances;
        if l1 > 0.0 {
            (l1 - l2) / l1
        } else {
            0.0
        }
    }

    /// Planarity `(λ2 − λ3) / λ1` in `[0, 1]` (1 = a plane).
    pub fn planarity(&self) -> f64 {
        let [l1, l2, l3] = self.variances;
        if l1 > 0.0 {
            (l2 - l3) / l1
        } else {
            0.0
        }
    }
}

/// An oriented plane `normal · x = offset` with a unit normal.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// Unit normal; for a ground plane it points up, toward the plant.
    pub normal: Vector3<f64>,
    /// Signed distance of the plane from the origin along `normal`.
    pub offset: f64,
}

impl Plane {
    /// The plane through `point` with normal `normal` (normalised here).
    /// `None` if the normal is zero or not finite.
    pub fn from_point_normal(point: &Point3<f64>, normal: &Vector3<f64>) -> Option<Plane> {
        let n = normal.try_normalize(1e-300)?;
        if !n.iter().all(|x| x.is_finite()) {
            return None;
        }
        Some(Plane {
            normal: n,
            offset: n.dot(&point.coords),
        })
    }

    /// The plane through three points; `None` if they are collinear.
    pub fn from_points(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> Option<Plane> {
        let n = (b - a).cross(&(c - a));
        if n.norm() <= 1e-12 * (b - a).norm().max((c - a).norm()).powi(2) {
            return None;
        }
        Self::from_point_normal(a, &n)
    }

    /// Signed distance of `p` from the plane (positive on the normal's side).
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }

    /// The same plane with the normal reversed.
    pub fn flipped(&self) -> Plane {
        Plane {
            normal: -self.normal,
            offset: -self.offset,
        }
    }
}

/// Total-least-squares plane through `points` (the PCA plane: through the
/// mean, normal along the direction of least variance) and the RMS of the
/// point-to-plane distances. `None` for fewer than three points or when the
/// points do not span a plane (all identical or collinear).
pub fn fit_plane<'a, I>(points: I) -> Option<(Plane, f64)>
where
    I: IntoIterator<Item = &'a Point3<f64>>,
    I::IntoIter: Clone,
{
    let it = points.into_iter();
    if it.clone().take(3).count() < 3 {
        return None;
    }
    let pca = Pca::fit(it)?;
    // Collinear or identical points: the two smallest variances are ~0.
    if pca.variances[1].is_nan()
        || pca.variances[1] <= 1e-24 * pca.variances[0].max(f64::MIN_POSITIVE)
    {
        return None;
    }
    let plane = Plane::from_point_normal(&pca.mean, &pca.axes[2])?;
    Some((plane, pca.variances[2].sqrt()))
}

/// Options of [`ransac_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacPlaneOptions {
    /// Inlier distance threshold, in model units (> 0).
    pub threshold: f64,
    /// Number of random 3-point hypotheses (run in parallel).
    pub iterations: usize,
    /// Seed of the deterministic sampler: the same seed gives the same plane
    /// whatever the number of threads.
    pub seed: u64,
    /// Only accept planes whose normal is within this angle (radians) of
    /// the given direction (either sign), e.g. a known up axis.
    pub normal_hint: Option<(Vector3<f64>, f64)>,
    /// Least-squares refinement rounds on the inliers (each round refits and
    /// recounts; stops early when the inlier count does not grow).
    pub refine_rounds: usize,
}

impl Default for RansacPlaneOptions {
    fn default() -> Self {
        RansacPlaneOptions {
            threshold: 1.0,
            iterations: 1000,
            seed: 0,
            normal_hint: None,
            refine_rounds: 3,
        }
    }
}

/// Result of [`ransac_plane`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// The fitted plane (normal sign arbitrary).
    pub plane: Plane,
    /// Indices of the points within the threshold of `plane`, ascending.
    pub inliers: Vec<usize>,
    /// RMS distance of the inliers to the plane.
    pub rms: f64,
}

/// RANSAC plane detection followed by least-squares refinement on the
/// inliers. Hypotheses are evaluated in parallel, each drawn from its own
/// generator seeded from `(seed, iteration)`, and the best count wins (ties:
/// lowest iteration), so results are deterministic. Non-finite points are
/// never inliers. `None` when no hypothesis can be formed (fewer than three
/// distinct non-collinear finite points, or none satisfying `normal_hint`)
/// or `threshold` is not positive and finite.
pub fn ransac_plane(points: &[Point3<f64>], opts: &RansacPlaneOptions) -> Option<PlaneFit> {
    use rand::{Rng, SeedableRng};
    use rayon::prelude::*;

    let thr = opts.threshold;
    if !(thr > 0.0 && thr.is_finite()) || points.len() < 3 {
        return None;
    }
    let finite: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].iter().all(|c| c.is_finite()))
        .collect();
    if finite.len() < 3 {
        return None;
    }
    let hint_ok = |pl: &Plane| match opts.normal_hint {
        None => true,
        Some((dir, angle)) => {
            let d = dir.try_normalize(1e-300);
            d.is_none_or(|d| pl.normal.dot(&d).abs() >= angle.cos())
        }
    };
    let count = |pl: &Plane| {
        finite
            .iter()
            .filter(|&&i| pl.signed_distance(&points[i]).abs() <= thr)
            .count()
    };
    let best = (0..opts.iterations.max(1))
        .into_par_iter()
        .filter_map(|it| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                opts.seed ^ (it as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            for _ in 0..8 {
                let a = finite[rng.random_range(0..finite.len())];
                let b = finite[rng.random_range(0..finite.len())];
                let c = finite[rng.random_range(0..finite.len())];
                if a == b || b == c || a == c {
                    continue;
                }
                if let Some(pl) = Plane::from_points(&points[a], &points[b], &points[c]) {
                    if hint_ok(&pl) {
                        return Some((count(&pl), it, pl));
                    }
                }
            }
            None
        })
        .reduce_with(|x, y| {
            if (y.0, std::cmp::Reverse(y.1)) > (x.0, std::cmp::Reverse(x.1)) {
                y
            } else {
                x
            }
        })?;
    let (mut n_best, _, mut plane) = best;
    let inliers_of = |pl: &Plane| -> Vec<usize> {
        finite
            .iter()
            .copied()
            .filter(|&i| pl.signed_distance(&points[i]).abs() <= thr)
            .collect()
    };
    let mut inliers = inliers_of(&plane);
    for _ in 0..opts.refine_rounds {
        let Some((refit, _)) = fit_plane(inliers.iter().map(|&i| &points[i])) else {
            break;
        };
        if !hint_ok(&refit) {
            break;
        }
        let new_inliers = inliers_of(&refit);
        if new_inliers.len() < n_best {
            break;
        }
        let grew = new_inliers.len() > n_best;
        n_best = new_inliers.len();
        plane = refit;
        inliers = new_inliers;
        if !grew {
            break;
        }
    }
    let rms = if inliers.is_empty() {
        0.0
    } else {
        (inliers
            .iter()
            .map(|&i| plane.signed_distance(&points[i]).powi(2))
            .sum::<f64>()
            / inliers.len() as f64)
            .sqrt()
    };
    Some(PlaneFit {
        plane,
        inliers,
        rms,
    })
}

/// Two unit vectors that, with the unit `n`, form a right-handed
/// orthonormal frame `(e1, e2, n)`: `e1 = n × a` normalised (`a` the x axis,
/// or y when `n` is near x) and `e2 = n × e1`.
pub fn perpendicular_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = n.cross(&a).normalize();
    (e1, n.cross(&e1))
}

/// Unit directions on cones around the unit `axis`: for each tilt (degrees)
/// `azimuths` directions evenly spaced around it, in tilt order.
pub fn cone_directions(
    axis: &Vector3<f64>,
    tilts_deg: &[f64],
    azimuths: usize,
) -> Vec<Vector3<f64>> {
    let (e1, e2) = perpendicular_basis(axis);
    let mut out = Vec::with_capacity(tilts_deg.len() * azimuths);
    for &tilt in tilts_deg {
        let t = tilt.to_radians();
        for k in 0..azimuths {
            let phi = std::f64::consts::TAU * k as f64 / azimuths as f64;
            out.push((axis * t.cos() + (e1 * phi.cos() + e2 * phi.sin()) * t.sin()).normalize());
        }
    }
    out
}

#[cfg(test)]
mod tests {

    #[test]
    fn cone_directions_are_unit_at_their_tilts_and_evenly_spread() {
        for axis in [
            Vector3::z(),
            Vector3::x(),
            Vector3::new(1.0, -2.0, 0.5).normalize(),
        ] {
            let (e1, e2) = perpendicular_basis(&axis);
            assert!(e1.dot(&axis).abs() < 1e-12 && e2.dot(&axis).abs() < 1e-12);
            assert!((e1.norm() - 1.0).abs() < 1e-12 && (e2.norm() - 1.0).abs() < 1e-12);
            assert!((e1.cross(&e2) - axis).norm() < 1e-12);
            let d = cone_directions(&axis, &[10.0, 30.0], 8);
            assert_eq!(d.len(), 16);
            for (i, v) in d.iter().enumerate() {
                let tilt = if i < 8 { 10.0 } else { 30.0 };
                assert!((v.norm() - 1.0).abs() < 1e-12);
                assert!((v.dot(&axis).acos().to_degrees() - tilt).abs() < 1e-9);
            }
            // Neighbours on a ring are 45° apart around the axis.
            let lat = |v: &Vector3<f64>| (v - axis * v.dot(&axis)).normalize();
            assert!((lat(&d[0]).dot(&lat(&d[1])).acos().to_degrees() - 45.0).abs() < 1e-9);
        }
    }
    use super::*;

    #[test]
    fn pca_of_a_line_and_a_plane() {
        let line: Vec<_> = (0..50)
            .map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0))
            .collect();
        let p = Pca::fit(&line).unwrap();
        let dir = Vector3::new(1.0, 2.0, 0.0).normalize();
        assert!(p.axes[0].dot(&dir).abs() > 1.0 - 1e-9);
        assert!(p.linearity() > 0.999);
        let mut plane = Vec::new();
        for i in 0..20 {
            for j in 0..10 {
                plane.push(Point3::new(i as f64, j as f64, 5.0));
            }
        }
        let p = Pca::fit(&plane).unwrap();
        assert!(p.axes[2].z.abs() > 1.0 - 1e-9);
        assert!(p.variances[2] < 1e-12);
        assert!(Pca::fit(&Vec::<Point3<f64>>::new()).is_none());
    }

    #[test]
    fn plane_distances() {
        let pl = Plane::from_points(
            &Point3::new(0.0, 0.0, 1.0),
            &Point3::new(1.0, 0.0, 1.0),
            &Point3::new(0.0, 1.0, 1.0),
        )
        .unwrap();
        assert!((pl.signed_distance(&Point3::new(3.0, 4.0, 3.0)) - 2.0).abs() < 1e-12);
        assert!((pl.flipped().signed_distance(&Point3::new(3.0, 4.0, 3.0)) + 2.0).abs() < 1e-12);
        assert!(Plane::from_points(
            &Point3::new(0.0, 0.0, 0.0),
            &Point3::new(1.0, 1.0, 1.0),
            &Point3::new(2.0, 2.0, 2.0)
        )
        .is_none());
    }

    #[test]
    fn least_squares_and_ransac_planes() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = Vector3::new(0.3, -0.2, 1.0).normalize();
        let (u, v) = (
            n.cross(&Vector3::x()).normalize(),
            n.cross(&Vector3::x()).normalize().cross(&n),
        );
        let mut pts: Vec<Point3<f64>> = (0..2000)
            .map(|_| {
                let (a, b): (f64, f64) = (rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
                Point3::from(u * a + v * b + n * (2.0 + rng.random_range(-0.01..0.01)))
            })
            .collect();
        let (pl, rms) = fit_plane(&pts).unwrap();
        assert!(pl.normal.dot(&n).abs() > 1.0 - 1e-6);
        assert!(rms < 0.01);
        // 40 % clutter.
        pts.extend((0..1300).map(|_| {
            Point3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
            )
        }));
        pts.push(Point3::new(f64::NAN, 0.0, 0.0));
        let opts = RansacPlaneOptions {
            threshold: 0.03,
            iterations: 200,
            seed: 9,
            ..Default::default()
        };
        let fit = ransac_plane(&pts, &opts).unwrap();
        assert!(fit.plane.normal.dot(&n).abs() > 1.0 - 1e-5);
        assert!(fit.inliers.len() >= 2000 && fit.inliers.len() < 2100);
        assert_eq!(fit, ransac_plane(&pts, &opts).unwrap(), "deterministic");
        // A hint excluding the true normal finds no plane like it.
        let hinted = RansacPlaneOptions {
            normal_hint: Some((u, 0.2)),
            ..opts
        };
        let other = ransac_plane(&pts, &hinted).unwrap();
        assert!(other.plane.normal.dot(&u).abs() >= 0.2f64.cos() - 1e-9);
        assert!(other.inliers.len() < 1000);
        assert!(fit_plane(&[Point3::origin(); 5]).is_none());
        assert!(ransac_plane(&pts[..2], &opts).is_none());
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(ransac_plane(&line, &opts).is_none());
        assert!(fit_plane(&line).is_none());
    }
}
