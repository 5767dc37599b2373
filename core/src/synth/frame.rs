//! Similarity transforms from the plant's centimetre frame to the output frame.

use nalgebra::{Matrix3, Matrix4, Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};

/// A similarity transform `x_out = scale · R · x_cm + translation`, mapping
/// the plant frame (centimetres, z up, ground at z = 0) to the output
/// ("model") frame. Model units are therefore `scale × cm`: a length of
/// `d` cm is `scale · d` model units, an area of `a` cm² is `scale² · a`.
///
/// Stored as plain row-major arrays so `truth.json` is unambiguous.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Similarity {
    /// Rotation matrix, row-major (`rotation[i][j]` is row `i`, column `j`);
    /// orthonormal with determinant +1.
    pub rotation: [[f64; 3]; 3],
    /// Translation, in model units.
    pub translation: [f64; 3],
    /// Uniform scale, model units per centimetre (> 0).
    pub scale: f64,
}

impl Default for Similarity {
    fn default() -> Self {
        Similarity::identity()
    }
}

impl Similarity {
    /// The identity: output in centimetres, z up.
    pub fn identity() -> Self {
        Similarity {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [0.0; 3],
            scale: 1.0,
        }
    }

    /// From a rotation matrix, translation and scale.
    pub fn new(rotation: Matrix3<f64>, translation: Vector3<f64>, scale: f64) -> Self {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = rotation[(i, j)];
            }
        }
        Similarity {
            rotation: r,
            translation: [translation.x, translation.y, translation.z],
            scale,
        }
    }

    /// Y-up output (the convention of most SfM and graphics tools):
    /// `(x, y, z)_cm ↦ (x, z, −y)`, so the plant's up (+z) becomes +y.
    pub fn y_up() -> Self {
        Similarity {
            rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
            translation: [0.0; 3],
            scale: 1.0,
        }
    }

    /// A pure uniform scale, e.g. `0.01` for metres or `10.0` for millimetres.
    pub fn scaled(scale: f64) -> Self {
        Similarity {
            scale,
            ..Similarity::identity()
        }
    }

    /// A random similarity, deterministic in `seed`: a uniformly random
    /// rotation, a log-uniform scale in `[0.005, 20]` (metres to beyond
    /// millimetres) and a translation of up to ±1000 cm·scale per axis (large
    /// offsets like georeferenced or SfM clouds).
    pub fn random(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f4a3_e000_0001);
        // Uniform random unit quaternion (Shoemake).
        let (u1, u2, u3): (f64, f64, f64) = (rng.random(), rng.random(), rng.random());
        let tau = std::f64::consts::TAU;
        let q = nalgebra::Quaternion::new(
            (1.0 - u1).sqrt() * (tau * u2).cos(),
            (1.0 - u1).sqrt() * (tau * u2).sin(),
            u1.sqrt() * (tau * u3).sin(),
            u1.sqrt() * (tau * u3).cos(),
        );
        let rot = UnitQuaternion::from_quaternion(q).to_rotation_matrix();
        let scale = (0.005f64.ln() + rng.random::<f64>() * (20.0f64 / 0.005).ln()).exp();
        let t = Vector3::new(
            rng.random_range(-1000.0..1000.0),
            rng.random_range(-1000.0..1000.0),
            rng.random_range(-1000.0..1000.0),
        ) * scale;
        Similarity::new(*rot.matrix(), t, scale)
    }

    /// `self` followed by `next`: `next.apply(self.apply(x))`.
    pub fn then(&self, next: &Similarity) -> Similarity {
        let r = next.rotation_matrix() * self.rotation_matrix();
        let t = next.scale * (next.rotation_matrix() * self.translation_vector())
            + next.translation_vector();
        Similarity::new(r, t, self.scale * next.scale)
    }

    /// The rotation as a matrix.
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }

    /// The translation as a vector.
    pub fn translation_vector(&self) -> Vector3<f64> {
        Vector3::from(self.translation)
    }

    /// The homogeneous 4×4 matrix `[s·R t; 0 1]`.
    pub fn matrix4(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        let sr = self.rotation_matrix() * self.scale;
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&sr);
        m.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&self.translation_vector());
        m
    }

    /// Maps a point from the plant (cm) frame to the output frame.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.scale * (self.rotation_matrix() * p.coords) + self.translation_vector())
    }

    /// Maps a direction (rotation only, no scale).
    pub fn apply_direction(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation_matrix() * v
    }

    /// Maps a point from the output frame back to the plant (cm) frame.
    pub fn inverse_apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(
            self.rotation_matrix().transpose() * (p.coords - self.translation_vector())
                / self.scale,
        )
    }

    /// Checks the rotation is orthonormal with determinant +1 (to 1e-9) and
    /// the scale and translation are finite, scale > 0.
    pub fn validate(&self) -> Result<()> {
        if !(self.scale.is_finite() && self.scale > 0.0) {
            return Err(Error::option(
                "transform",
                format!("scale must be finite and > 0, got {}", self.scale),
            ));
        }
        if !self.translation.iter().all(|v| v.is_finite()) {
            return Err(Error::option("transform", "translation must be finite"));
        }
        let r = self.rotation_matrix();
        if !r.iter().all(|v| v.is_finite()) {
            return Err(Error::option("transform", "rotation must be finite"));
        }
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        if err > 1e-9 || (r.determinant() - 1.0).abs() > 1e-9 {
            return Err(Error::option(
                "transform",
                "rotation must be orthonormal with determinant +1",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn y_up_maps_z_to_y() {
        let s = Similarity::y_up();
        s.validate().unwrap();
        let up = s.apply_direction(&Vector3::z());
        assert!((up - Vector3::y()).norm() < 1e-15);
    }

    #[test]
    fn random_is_valid_and_invertible() {
        for seed in 0..20 {
            let s = Similarity::random(seed);
            s.validate().unwrap();
            let p = Point3::new(1.0, -2.0, 3.5);
            let q = s.inverse_apply(&s.apply(&p));
            assert!((p - q).norm() < 1e-9, "{seed}");
            let m = s.matrix4();
            let h = m * p.to_homogeneous();
            assert!((Point3::from_homogeneous(h).unwrap() - s.apply(&p)).norm() < 1e-9);
        }
        assert_eq!(Similarity::random(3), Similarity::random(3));
    }

    #[test]
    fn composition() {
        let a = Similarity::random(1);
        let b = Similarity::y_up().then(&Similarity::scaled(0.01));
        let p = Point3::new(4.0, 5.0, 6.0);
        let ab = a.then(&b);
        assert!((ab.apply(&p) - b.apply(&a.apply(&p))).norm() < 1e-9);
        assert!(Similarity::scaled(-1.0).validate().is_err());
    }
}
