//! Oriented normals for surface reconstruction.
//!
//! 1. **PCA normal** of every point from its `k` nearest neighbours (the
//!    point included): the eigenvector of the smallest covariance
//!    eigenvalue.
//! 2. **Consistent orientation** by minimum-spanning-tree propagation
//!    (Hoppe et al. 1992): Prim's algorithm over the symmetrised kNN graph
//!    with edge weight `1 − |n_i·n_j|` (the Riemannian graph); each point
//!    takes the sign that agrees with its tree parent.
//! 3. **Global sign per connected component**: the majority of the normals
//!    points toward the viewpoint when one is given, otherwise away from the
//!    axis through the centroid along `up` (the plant's outside).
//!
//! Each point also gets an **area weight** `a = π r_k² / k` (`r_k` = distance
//! to its k-th neighbour): the surface area it stands for, used by the
//! Poisson solver to make the normal field and the screening term
//! independent of the sampling density.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::Pca;
use crate::spatial::SpatialIndex;

/// Points with unit normals and per-point area weights (model units²).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OrientedCloud {
    /// Positions.
    pub points: Vec<Point3<f64>>,
    /// Unit normals, one per point.
    pub normals: Vec<Vector3<f64>>,
    /// Surface area each point stands for (> 0).
    pub weights: Vec<f64>,
}

impl OrientedCloud {
    /// Checks lengths, finiteness, unit normals and positive weights.
    pub fn check(&self) -> Result<()> {
        let n = self.points.len();
        if self.normals.len() != n || self.weights.len() != n {
            return Err(Error::InvalidInput(format!(
                "oriented cloud: {n} points but {} normals and {} weights",
                self.normals.len(),
                self.weights.len()
            )));
        }
        for i in 0..n {
            let (p, nn, w) = (&self.points[i], &self.normals[i], self.weights[i]);
            if !(p.iter().all(|c| c.is_finite()) && nn.iter().all(|c| c.is_finite())) {
                return Err(Error::InvalidInput(format!(
                    "oriented cloud: point {i} has a non-finite position or normal"
                )));
            }
            if (nn.norm() - 1.0).abs() > 1e-3 {
                return Err(Error::InvalidInput(format!(
                    "oriented cloud: normal {i} is not a unit vector (length {})",
                    nn.norm()
                )));
            }
            if !(w.is_finite() && w > 0.0) {
                return Err(Error::InvalidInput(format!(
                    "oriented cloud: weight {i} must be finite and > 0, got {w}"
                )));
            }
        }
        Ok(())
    }

    /// An oriented cloud from given normals (normalised here; zero normals
    /// are an error) with area weights from the `k`-th neighbour distance.
    pub fn from_normals(
        points: Vec<Point3<f64>>,
        normals: Vec<Vector3<f64>>,
        k: usize,
    ) -> Result<OrientedCloud> {
        if points.len() != normals.len() {
            return Err(Error::InvalidInput(format!(
                "{} points but {} normals",
                points.len(),
                normals.len()
            )));
        }
        let mut nn = Vec::with_capacity(normals.len());
        for (i, v) in normals.iter().enumerate() {
            let l = v.norm();
            if !(l.is_finite() && l > 0.0) {
                return Err(Error::InvalidInput(format!(
                    "normal {i} is zero or not finite"
                )));
            }
            nn.push(v / l);
        }
        let index = SpatialIndex::new(&points);
        let k = k.max(3);
        let weights = area_weights(&index.map_knn(k, |_, nb| nb.last().map(|n| n.distance)), k);
        let c = OrientedCloud {
            points,
            normals: nn,
            weights,
        };
        c.check()?;
        Ok(c)
    }
}

/// How to orient the normals when no neighbour relation decides.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Orientation {
    /// Toward a viewpoint (camera centre).
    Toward([f64; 3]),
    /// Away from the axis through the points' centroid along this up
    /// direction (for a plant: its outside).
    AwayFromAxis([f64; 3]),
}

/// Options of [`estimate_normals`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NormalOptions {
    /// Neighbours per PCA fit and in the orientation graph (≥ 3). Default 12.
    pub k: usize,
    /// Global sign rule. Default: away from the `+z` axis.
    pub orientation: Orientation,
}

impl Default for NormalOptions {
    fn default() -> Self {
        NormalOptions {
            k: 12,
            orientation: Orientation::AwayFromAxis([0.0, 0.0, 1.0]),
        }
    }
}

impl NormalOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(3..=200).contains(&self.k) {
            return Err(Error::option(
                "k",
                format!("neighbours must be in 3..=200, got {}", self.k),
            ));
        }
        let v = match self.orientation {
            Orientation::Toward(v) | Orientation::AwayFromAxis(v) => v,
        };
        if !v.iter().all(|c| c.is_finite()) {
            return Err(Error::option("orientation", "must be finite"));
        }
        if let Orientation::AwayFromAxis(u) = self.orientation {
            if u.iter().map(|c| c * c).sum::<f64>() == 0.0 {
                return Err(Error::option("orientation", "up axis must be non-zero"));
            }
        }
        Ok(())
    }
}

fn area_weights(kth: &[Option<f64>], k: usize) -> Vec<f64> {
    let mut raw: Vec<f64> = kth
        .iter()
        .map(|d| d.map_or(0.0, |r| std::f64::consts::PI * r * r / k as f64))
        .collect();
    let mut s: Vec<f64> = raw.iter().copied().filter(|&w| w > 0.0).collect();
    s.sort_unstable_by(f64::total_cmp);
    let med = s.get(s.len() / 2).copied().unwrap_or(1.0);
    for w in &mut raw {
        *w = if *w > 0.0 {
            w.clamp(0.25 * med, 4.0 * med)
        } else {
            med
        };
    }
    raw
}

#[derive(PartialEq)]
struct Item(f64, u32, u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on weight, ties by index (deterministic).
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

/// PCA normals, MST-oriented, signed per component (see the module docs).
///
/// Errors: invalid options, fewer than 3 points, non-finite points, or
/// points that all coincide.
pub fn estimate_normals(points: &[Point3<f64>], opts: &NormalOptions) -> Result<OrientedCloud> {
    opts.validate()?;
    let n = points.len();
    if n < 3 {
        return Err(Error::InvalidInput(format!(
            "normals: need at least 3 points, got {n}"
        )));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(Error::InvalidInput(format!(
            "normals: point {i} has non-finite coordinates"
        )));
    }
    let index = SpatialIndex::new(points);
    if index.distinct_len() < 3 {
        return Err(Error::InvalidInput(
            "normals: fewer than 3 distinct points".into(),
        ));
    }
    let k = opts.k.min(n - 1);
    let knn = index.knn_all(k);
    let fits: Vec<(Vector3<f64>, Option<f64>)> = (0..n)
        .into_par_iter()
        .map(|i| {
            let nb = knn.get(i);
            let mut mean = points[i].coords;
            for q in nb {
                mean += points[q.index].coords;
            }
            mean /= (nb.len() + 1) as f64;
            let mut cov = Matrix3::zeros();
            let d = points[i].coords - mean;
            cov += d * d.transpose();
            for q in nb {
                let d = points[q.index].coords - mean;
                cov += d * d.transpose();
            }
            let pca = Pca::from_covariance(Point3::from(mean), cov);
            let nrm = pca.axes[2];
            let nrm = if nrm.norm() > 0.5 { nrm } else { Vector3::z() };
            (nrm, nb.last().map(|x| x.distance))
        })
        .collect();
    let mut normals: Vec<Vector3<f64>> = fits.iter().map(|f| f.0).collect();
    let kth: Vec<Option<f64>> = fits.iter().map(|f| f.1).collect();
    let weights = area_weights(&kth, k.max(1));

    // Symmetrised adjacency.
    let mut deg = vec![0u32; n + 1];
    for i in 0..n {
        for q in knn.get(i) {
            deg[i + 1] += 1;
            deg[q.index + 1] += 1;
        }
    }
    for i in 0..n {
        deg[i + 1] += deg[i];
    }
    let mut fill = deg.clone();
    let mut adj = vec![0u32; deg[n] as usize];
    for i in 0..n {
        for q in knn.get(i) {
            adj[fill[i] as usize] = q.index as u32;
            fill[i] += 1;
            adj[fill[q.index] as usize] = i as u32;
            fill[q.index] += 1;
        }
    }
    // Prim per component; record components.
    let mut done = vec![false; n];
    let mut comp = vec![u32::MAX; n];
    let mut ncomp = 0u32;
    let mut heap = BinaryHeap::new();
    for seed in 0..n {
        if done[seed] {
            continue;
        }
        heap.push(Item(0.0, seed as u32, seed as u32));
        while let Some(Item(_, v, parent)) = heap.pop() {
            let v = v as usize;
            if done[v] {
                continue;
            }
            done[v] = true;
            comp[v] = ncomp;
            if v != parent as usize && normals[v].dot(&normals[parent as usize]) < 0.0 {
                normals[v] = -normals[v];
            }
            for &w in &adj[deg[v] as usize..deg[v + 1] as usize] {
                if !done[w as usize] {
                    let wt = 1.0 - normals[v].dot(&normals[w as usize]).abs();
                    heap.push(Item(wt, w, v as u32));
                }
            }
        }
        ncomp += 1;
    }
    // Global sign per component.
    let centroid = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n as f64;
    let mut votes = vec![0.0f64; ncomp as usize];
    for i in 0..n {
        let s = match opts.orientation {
            Orientation::Toward(v) => {
                let d = Vector3::new(v[0], v[1], v[2]) - points[i].coords;
                normals[i].dot(&d).signum()
            }
            Orientation::AwayFromAxis(u) => {
                let u = Vector3::new(u[0], u[1], u[2]).normalize();
                let mut r = points[i].coords - centroid;
                r -= u * r.dot(&u);
                let d = normals[i].dot(&r);
                if d.abs() < 1e-300 {
                    0.0
                } else {
                    d.signum()
                }
            }
        };
        votes[comp[i] as usize] += s;
    }
    for i in 0..n {
        if votes[comp[i] as usize] < 0.0 {
            normals[i] = -normals[i];
        }
    }
    Ok(OrientedCloud {
        points: points.to_vec(),
        normals,
        weights,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(n: usize, r: f64) -> Vec<Point3<f64>> {
        // Fibonacci sphere.
        let g = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let rr = (1.0 - z * z).sqrt();
                let t = g * i as f64;
                Point3::new(r * rr * t.cos(), r * rr * t.sin(), r * z)
            })
            .collect()
    }

    #[test]
    fn sphere_normals_point_outward() {
        let pts = sphere(3000, 2.0);
        let c = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let bad = c
            .points
            .iter()
            .zip(&c.normals)
            .filter(|(p, n)| p.coords.normalize().dot(n) < 0.95)
            .count();
        assert_eq!(bad, 0, "{bad} normals not radial-outward");
        let total: f64 = c.weights.iter().sum();
        let truth = 4.0 * std::f64::consts::PI * 4.0;
        assert!(
            (total / truth - 1.0).abs() < 0.25,
            "weights sum {total} vs {truth}"
        );
    }

    #[test]
    fn toward_viewpoint_flips_a_plane() {
        let pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 0.0))
            .collect();
        let mut o = NormalOptions {
            orientation: Orientation::Toward([5.0, 5.0, -10.0]),
            ..Default::default()
        };
        let c = estimate_normals(&pts, &o).unwrap();
        assert!(c.normals.iter().all(|n| n.z < -0.99));
        o.orientation = Orientation::Toward([5.0, 5.0, 10.0]);
        let c = estimate_normals(&pts, &o).unwrap();
        assert!(c.normals.iter().all(|n| n.z > 0.99));
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let o = NormalOptions::default();
        assert!(estimate_normals(&[], &o).is_err());
        assert!(estimate_normals(&[Point3::origin(); 10], &o).is_err());
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 5];
        assert!(estimate_normals(&nan, &o).is_err());
        let bad = NormalOptions {
            k: 1,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }
}
