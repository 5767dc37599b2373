//! Similarity alignment of two point sets (Umeyama 1991, "Least-squares
//! estimation of transformation parameters between two point patterns"):
//! the scale `s`, rotation `R` and translation `t` minimising
//! `Σ |dst_i − (s·R·src_i + t)|²`. Used to compare an SfM model's camera
//! centres (arbitrary frame and scale) with known ones.

use nalgebra::{Matrix3, Point3, Vector3};
use plantscan_core::{Error, Result};

/// A fitted similarity `x ↦ s·R·x + t` and its residuals.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SimilarityFit {
    /// Scale `s` (> 0).
    pub scale: f64,
    /// Rotation `R` (proper: det = +1).
    pub rotation: Matrix3<f64>,
    /// Translation `t`.
    pub translation: Vector3<f64>,
    /// Root-mean-square residual `|dst_i − f(src_i)|`, in `dst` units.
    pub rms: f64,
    /// Largest residual, in `dst` units.
    pub max: f64,
    /// Every residual, in input order.
    pub residuals: Vec<f64>,
}

impl SimilarityFit {
    /// `s·R·p + t`.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.scale * (self.rotation * p.coords) + self.translation)
    }
}

/// The least-squares similarity taking `src` onto `dst` (paired by index).
/// Errors (`Error::InvalidOption` naming `points`): different lengths,
/// fewer than 3 pairs, non-finite coordinates, or `src`/`dst` all on one
/// line (the rotation about it is then undetermined).
pub fn umeyama(src: &[Point3<f64>], dst: &[Point3<f64>]) -> Result<SimilarityFit> {
    let bad = |m: String| Error::option("points", m);
    if src.len() != dst.len() {
        return Err(bad(format!(
            "{} source points but {} target points",
            src.len(),
            dst.len()
        )));
    }
    if src.len() < 3 {
        return Err(bad(format!(
            "a similarity needs at least 3 point pairs, got {}",
            src.len()
        )));
    }
    if !src
        .iter()
        .chain(dst)
        .all(|p| p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(bad("non-finite coordinates".into()));
    }
    let n = src.len() as f64;
    let mean = |v: &[Point3<f64>]| v.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let (ms, md) = (mean(src), mean(dst));
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    let mut var_d = 0.0;
    for (a, b) in src.iter().zip(dst) {
        let (a, b) = (a.coords - ms, b.coords - md);
        cov += b * a.transpose();
        var_s += a.norm_squared();
        var_d += b.norm_squared();
    }
    cov /= n;
    var_s /= n;
    var_d /= n;
    let svd = cov.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Err(bad("SVD of the covariance failed".into()));
    };
    let sv = svd.singular_values;
    // Sorted descending by nalgebra; both sets must span a plane at least.
    let mut sorted = [sv[0], sv[1], sv[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if var_s <= 0.0 || var_d <= 0.0 || sorted[1] <= 1e-12 * (var_s * var_d).sqrt() {
        return Err(bad(
            "the points are (nearly) collinear or identical: rotation undetermined".into(),
        ));
    }
    let mut sgn = Matrix3::identity();
    if (u.determinant() * vt.determinant()) < 0.0 {
        // Flip the direction of the smallest singular value.
        let k = (0..3).min_by(|&a, &b| sv[a].total_cmp(&sv[b])).unwrap_or(2);
        sgn[(k, k)] = -1.0;
    }
    let rotation = u * sgn * vt;
    let trace: f64 = (0..3).map(|k| sv[k] * sgn[(k, k)]).sum();
    let scale = trace / var_s;
    let translation = md - scale * (rotation * ms);
    let mut fit = SimilarityFit {
        scale,
        rotation,
        translation,
        rms: 0.0,
        max: 0.0,
        residuals: Vec::with_capacity(src.len()),
    };
    for (a, b) in src.iter().zip(dst) {
        fit.residuals.push((fit.apply(a) - b).norm());
    }
    fit.rms = (fit.residuals.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    fit.max = fit.residuals.iter().copied().fold(0.0, f64::max);
    Ok(fit)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cloud(rng: &mut ChaCha8Rng, n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_similarity_with_and_without_noise() {
        for seed in 0..20u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let src = cloud(&mut rng, 3 + seed as usize * 2);
            let axis = nalgebra::Unit::new_normalize(Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(0.1..1.0),
            ));
            let r = Rotation3::from_axis_angle(&axis, rng.random_range(-3.0..3.0));
            let s = rng.random_range(0.01..50.0);
            let t = Vector3::new(
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
            );
            let dst: Vec<_> = src
                .iter()
                .map(|p| Point3::from(s * (r * p.coords) + t))
                .collect();
            let f = umeyama(&src, &dst).unwrap();
            assert!(
                (f.scale / s - 1.0).abs() < 1e-9,
                "{seed}: {} vs {s}",
                f.scale
            );
            assert!((f.rotation - r.matrix()).norm() < 1e-9, "{seed}");
            assert!(
                (f.translation - t).norm() < 1e-7 * (1.0 + t.norm()),
                "{seed}"
            );
            assert!(f.max < 1e-7 * s.max(1.0), "{seed}: {}", f.max);
            assert!((f.rotation.determinant() - 1.0).abs() < 1e-12);
            // Noise of σ in dst: rms of that order, scale close.
            let sigma = 0.01 * s;
            let noisy: Vec<_> = dst
                .iter()
                .map(|p| {
                    p + Vector3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    ) * sigma
                })
                .collect();
            let g = umeyama(&src, &noisy).unwrap();
            assert!(g.rms < 2.0 * sigma && g.rms > 0.0, "{seed}: {}", g.rms);
            assert_eq!(g.residuals.len(), src.len());
            assert!((g.scale / s - 1.0).abs() < 0.05, "{seed}");
        }
    }

    #[test]
    fn a_reflection_is_not_returned_as_a_rotation() {
        // dst is a mirror image of src: the best proper rotation leaves
        // residuals, never det = −1.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let src = cloud(&mut rng, 30);
        let dst: Vec<_> = src.iter().map(|p| Point3::new(p.x, p.y, -p.z)).collect();
        let f = umeyama(&src, &dst).unwrap();
        assert!((f.rotation.determinant() - 1.0).abs() < 1e-9);
        assert!(f.rms > 0.1, "{}", f.rms);
        let q = UnitQuaternion::from_matrix(&f.rotation);
        assert!(q.angle().is_finite());
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        let line: Vec<_> = (0..5).map(|i| p(i as f64, 2.0 * i as f64, 0.0)).collect();
        let plane: Vec<_> = (0..5).map(|i| p(i as f64, (i * i) as f64, 0.0)).collect();
        let same = vec![p(1.0, 1.0, 1.0); 5];
        let nan = vec![p(f64::NAN, 0.0, 0.0), p(1.0, 0.0, 0.0), p(0.0, 1.0, 0.0)];
        for (a, b) in [
            (&line, &plane),
            (&plane, &line),
            (&same, &plane),
            (&nan, &plane[..3].to_vec()),
            (&plane[..2].to_vec(), &plane[..2].to_vec()),
            (&plane, &plane[..4].to_vec()),
        ] {
            assert!(
                matches!(umeyama(a, b), Err(Error::InvalidOption { .. })),
                "{a:?} {b:?}"
            );
        }
        // A plane (camera ring) is enough.
        assert!(umeyama(&plane, &plane).unwrap().max < 1e-9);
    }
}
