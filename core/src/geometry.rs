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

#[cfg(test)]
mod tests {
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
}
