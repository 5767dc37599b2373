//! Stems and petioles: tubes around circular-arc centrelines.
//!
//! A centreline is a circular arc in a vertical plane, parametrised by arc
//! length `u ∈ [0, length]`: its tangent elevation (angle above horizontal)
//! changes linearly from `elev0` to `elev0 + delev`. Straight lines
//! (`delev = 0`) are the special case. The arc length is exact by
//! construction, so "stem height along the stem" is exact.

use nalgebra::{Point3, Vector3};

use super::surface::Surface;

/// `sin(x)/x`, stable near 0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// A circular-arc centreline in a vertical plane.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Arc {
    /// Start point (cm, plant frame).
    pub origin: Point3<f64>,
    /// Horizontal direction of the plane (unit, z = 0).
    pub dir: Vector3<f64>,
    /// Tangent elevation at the start, radians above horizontal.
    pub elev0: f64,
    /// Total change of elevation along the arc, radians.
    pub delev: f64,
    /// Arc length (cm).
    pub length: f64,
}

impl Arc {
    /// Curvature signed so that positive turns the tangent upward.
    pub fn curvature(&self) -> f64 {
        if self.length > 0.0 {
            self.delev / self.length
        } else {
            0.0
        }
    }

    /// Position, tangent and in-plane normal (`T` rotated +90° in the
    /// vertical plane) at arc length `u` (extrapolates beyond the ends).
    pub fn frame(&self, u: f64) -> (Point3<f64>, Vector3<f64>, Vector3<f64>) {
        let k = self.curvature();
        let half = 0.5 * k * u;
        let mid = self.elev0 + half;
        let sc = u * sinc(half);
        let z = Vector3::z();
        let p = self.origin + self.dir * (sc * mid.cos()) + z * (sc * mid.sin());
        let e = self.elev0 + k * u;
        let t = self.dir * e.cos() + z * e.sin();
        let n = -self.dir * e.sin() + z * e.cos();
        (p, t, n)
    }

    /// Position at arc length `u`.
    pub fn point(&self, u: f64) -> Point3<f64> {
        self.frame(u).0
    }

    /// The horizontal binormal `z × dir` (constant); `(T, B, N)` is
    /// right-handed, so `T × B` points along the radial direction `N`.
    pub fn binormal(&self) -> Vector3<f64> {
        Vector3::z().cross(&self.dir)
    }

    /// Distance of `p` from the line through `point(u)` along `frame(u).1`.
    pub(crate) fn distance_to_tangent_line(&self, u: f64, p: &Point3<f64>) -> f64 {
        let (c, t, _) = self.frame(u);
        let d = p - c;
        (d - t * d.dot(&t)).norm()
    }
}

/// A tube of linearly varying radius around an [`Arc`], over the arc-length
/// range `[u_start, u_end]`; parameters `(u, φ)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tube {
    pub arc: Arc,
    pub r0: f64,
    pub r1: f64,
    pub u_start: f64,
    pub u_end: f64,
}

impl Tube {
    /// Radius at arc length `u` (linear from `r0` at 0 to `r1` at `u_end`).
    pub fn radius(&self, u: f64) -> f64 {
        if self.u_end > 0.0 {
            self.r0 + (self.r1 - self.r0) * (u / self.u_end)
        } else {
            self.r0
        }
    }
}

impl Surface for Tube {
    fn domain(&self) -> [f64; 4] {
        [self.u_start, self.u_end, 0.0, std::f64::consts::TAU]
    }

    fn eval(&self, u: f64, v: f64) -> Point3<f64> {
        let (c, _, n) = self.arc.frame(u);
        let b = self.arc.binormal();
        c + (n * v.cos() + b * v.sin()) * self.radius(u)
    }

    fn eval_n(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let (c, t, n) = self.arc.frame(u);
        let b = self.arc.binormal();
        let r = self.radius(u);
        let dr = if self.u_end > 0.0 {
            (self.r1 - self.r0) / self.u_end
        } else {
            0.0
        };
        let k = self.arc.curvature();
        let radial = n * v.cos() + b * v.sin();
        // dN/du = −k T
        let pu = t * (1.0 - k * r * v.cos()) + radial * dr;
        let pv = (-n * v.sin() + b * v.cos()) * r;
        (c + radial * r, pu.cross(&pv))
    }

    fn grid(&self) -> (usize, usize) {
        let len = self.u_end - self.u_start;
        (((len / 0.5).ceil() as usize).clamp(4, 400), 16)
    }
}

/// A hemispherical cap closing a tube at arc length `u` (the stem apex);
/// parameters `(polar angle from the tangent ∈ [0, π/2], φ)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Cap {
    pub arc: Arc,
    pub u: f64,
    pub radius: f64,
}

impl Surface for Cap {
    fn domain(&self) -> [f64; 4] {
        [0.0, std::f64::consts::FRAC_PI_2, 0.0, std::f64::consts::TAU]
    }

    fn eval(&self, a: f64, v: f64) -> Point3<f64> {
        let (c, t, n) = self.arc.frame(self.u);
        let b = self.arc.binormal();
        c + ((n * v.cos() + b * v.sin()) * a.sin() + t * a.cos()) * self.radius
    }

    fn grid(&self) -> (usize, usize) {
        (6, 12)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_is_arc_length_parametrised() {
        let a = Arc {
            origin: Point3::new(1.0, 0.0, 0.0),
            dir: Vector3::new(0.6, 0.8, 0.0),
            elev0: 1.4,
            delev: -0.5,
            length: 20.0,
        };
        let n = 20000;
        let mut len = 0.0;
        let mut prev = a.point(0.0);
        for i in 1..=n {
            let p = a.point(20.0 * i as f64 / n as f64);
            len += (p - prev).norm();
            prev = p;
        }
        assert!((len - 20.0).abs() < 1e-6);
        let (_, t, nn) = a.frame(7.0);
        let h = 1e-6;
        let d = (a.point(7.0 + h) - a.point(7.0 - h)) / (2.0 * h);
        assert!((d - t).norm() < 1e-8);
        assert!(t.dot(&nn).abs() < 1e-15 && t.dot(&a.binormal()).abs() < 1e-15);
    }

    #[test]
    fn tube_area_matches_cylinder() {
        let arc = Arc {
            origin: Point3::origin(),
            dir: Vector3::x(),
            elev0: std::f64::consts::FRAC_PI_2,
            delev: -0.3,
            length: 10.0,
        };
        let t = Tube {
            arc,
            r0: 0.5,
            r1: 0.5,
            u_start: 0.0,
            u_end: 10.0,
        };
        // Pappus: a tube around a planar arc has area 2π r L (curvature cancels).
        let expect = std::f64::consts::TAU * 0.5 * 10.0;
        assert!((t.area() - expect).abs() < 1e-9 * expect);
    }
}
