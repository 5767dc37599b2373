//! The parametric leaf blade.
//!
//! A blade is a surface `P(s, t)` over `s ∈ [0, L]` (arc length along the
//! midrib, cm) and `t ∈ [−1, 1]` (across the blade, −1 left edge, +1 right
//! edge). In the leaf's local frame (`x` = horizontal direction the leaf
//! points to, `y` = horizontal, to the leaf's left→right is +y, `z` = up):
//!
//! * **Midrib** `M(s)` lies in the vertical `x–z` plane and is parametrised
//!   by arc length: its tangent `T = (cos θ, 0, sin θ)` has elevation
//!   `θ(s)`, piecewise linear in `s` over [`CURL_SEGMENTS`] equal segments,
//!   interpolating `θ0 − C·(s/L)^γ` (C = curl, positive = the tip bends
//!   down). Each segment is an exact circular arc, so `|M'(s)| = 1` and the
//!   midrib arc length is `L` exactly; `θ(0) − θ(L) = C` exactly.
//! * **Cross-section** at `s` lies in the plane normal to `T`, spanned by
//!   `B' = cos φ·B + sin φ·N` and `N' = −sin φ·B + cos φ·N` (`B = +y`,
//!   `N = T × B`, the blade's upper normal; `φ(s) = Φ·s/L` the twist). It is
//!   `w(s)·c(t)` where `c` is a planar curve parametrised by arc length in
//!   `t` (|c'(t)| = 1): each half is a circular arc whose tangent leaves the
//!   midrib at the fold angle `a` above `B'` and turns by `β` (cup) by the
//!   edge, `ψ(v) = a + β·v`, `v = |t|`. Margin waves modulate β along `s`.
//!   So the cross-section arc length at `s` is `2·w(s)` exactly.
//! * **Width profile** `w(s) = W·(u + u0)^p (1 − u)^q / max`, `u = s/L`;
//!   `max_s w = W` exactly (the maximum is at `u* = (p − q·u0)/(p + q)`).
//!
//! The blade is placed by a rotation about z by the azimuth and a translation
//! to the stipule (blade base, where the midrib starts).

use nalgebra::{Point3, Vector3};

use super::quad::{gauss_legendre, tanh_sinh};
use super::surface::Surface;

/// Number of constant-curvature segments of the midrib.
pub const CURL_SEGMENTS: usize = 64;

/// Every parameter of one leaf blade: enough to rebuild the exact surface
/// (it is stored in `truth.json`). Lengths in cm in the plant frame, angles
/// in degrees.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LeafGeometry {
    /// Midrib arc length `L` (stipule → apex).
    pub length: f64,
    /// Maximum half-width `W` (flattened width = `2·W`).
    pub half_width: f64,
    /// Width profile `[u0, p, q]`: `w ∝ (u + u0)^p (1 − u)^q`, `p, q ≥ 0.5`.
    pub profile: [f64; 3],
    /// Midrib elevation at the stipule (above horizontal).
    pub elevation_deg: f64,
    /// Total midrib bending `C = θ(0) − θ(L)`; positive = the tip bends down.
    pub curl_deg: f64,
    /// Curvature distribution exponent `γ` (`θ = θ0 − C·(s/L)^γ`).
    pub curl_gamma: f64,
    /// V-fold: angle of each half-blade above the flat direction at the
    /// midrib (the dihedral at the midrib is `180° − 2·fold`).
    pub fold_deg: f64,
    /// U-cup: further rotation of the cross-section tangent from midrib to
    /// edge (edge tangent angle = `fold + cup`, before waves).
    pub cup_deg: f64,
    /// Margin wave amplitude: the cup of each half varies by
    /// `± wave·(s/L)·sin(2π·n·s/L + phase)`.
    pub wave_deg: f64,
    /// Number of waves `n` along the blade.
    pub wave_count: f64,
    /// Wave phases `[right (t > 0), left (t < 0)]`, radians.
    pub wave_phase: [f64; 2],
    /// Total twist `Φ` of the cross-section about the midrib, base to apex.
    pub twist_deg: f64,
    /// Stipule: the blade base, where the midrib starts (cm, plant frame).
    pub stipule: Point3<f64>,
    /// Azimuth of the leaf's vertical plane (direction the midrib starts
    /// toward), degrees counter-clockwise from +x.
    pub azimuth_deg: f64,
}

/// A [`LeafGeometry`] prepared for fast evaluation.
#[derive(Debug, Clone)]
pub struct LeafSurface {
    geom: LeafGeometry,
    /// Knots `(x, z, θ)` of the midrib in the local frame.
    knots: Vec<(f64, f64, f64)>,
    seg: f64,
    fmax: f64,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    sin_fold: f64,
    cos_fold: f64,
    cup: f64,
    wave: f64,
    twist: f64,
}

/// The `s`-dependent part of an evaluation (local frame).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slice {
    m: Vector3<f64>,
    tt: Vector3<f64>,
    bb: Vector3<f64>,
    nn: Vector3<f64>,
    bb_s: Vector3<f64>,
    nn_s: Vector3<f64>,
    beta: [(f64, f64); 2],
    w: f64,
    dw: f64,
}

/// Position and partial derivatives at one parameter point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LeafEval {
    pub p: Point3<f64>,
    pub ps: Vector3<f64>,
    pub pt: Vector3<f64>,
}

/// `sin(x)/x`, stable near 0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// `(sinc(x), sinc′(x))` given `sin x` and `cos x`.
fn sinc_dsinc(x: f64, s: f64, c: f64) -> (f64, f64) {
    if x.abs() < 1e-3 {
        let x2 = x * x;
        (1.0 - x2 / 6.0 + x2 * x2 / 120.0, -x / 3.0 + x * x2 / 30.0)
    } else {
        (s / x, (x * c - s) / (x * x))
    }
}

impl LeafGeometry {
    /// Prepares the surface for evaluation.
    pub fn surface(&self) -> LeafSurface {
        LeafSurface::new(self.clone())
    }

    /// Relative position `u* ∈ [0, 1]` of the widest cross-section.
    pub fn widest_at(&self) -> f64 {
        let [u0, p, q] = self.profile;
        ((p - q * u0) / (p + q)).clamp(0.0, 1.0)
    }

    /// `∫0^L 2·w(s) ds` — the area of the flattened blade (equal to the
    /// surface area when curl, fold, cup, wave are zero), computed by
    /// tanh–sinh quadrature to 1e-13; for `u0 = 0` it is analytically
    /// `2·W·L·B(p+1, q+1)/max`.
    pub fn flat_area(&self) -> f64 {
        let s = self.surface();
        2.0 * self.length * tanh_sinh(|u| s.profile(u), 1e-14, 14).value * self.half_width
    }
}

impl LeafSurface {
    /// Builds the evaluation tables.
    pub fn new(geom: LeafGeometry) -> LeafSurface {
        let l = geom.length;
        let c = geom.curl_deg.to_radians();
        let th0 = geom.elevation_deg.to_radians();
        let seg = l / CURL_SEGMENTS as f64;
        let theta = |k: usize| th0 - c * (k as f64 / CURL_SEGMENTS as f64).powf(geom.curl_gamma);
        let mut knots = Vec::with_capacity(CURL_SEGMENTS + 1);
        let (mut x, mut z) = (0.0, 0.0);
        knots.push((x, z, theta(0)));
        for k in 0..CURL_SEGMENTS {
            let (ta, tb) = (theta(k), theta(k + 1));
            let half = 0.5 * (tb - ta);
            let mid = 0.5 * (ta + tb);
            x += seg * mid.cos() * sinc(half);
            z += seg * mid.sin() * sinc(half);
            knots.push((x, z, tb));
        }
        let [u0, p, q] = geom.profile;
        let us = geom.widest_at();
        let fmax = (us + u0).powf(p) * (1.0 - us).powf(q);
        let az = geom.azimuth_deg.to_radians();
        LeafSurface {
            e1: Vector3::new(az.cos(), az.sin(), 0.0),
            e2: Vector3::new(-az.sin(), az.cos(), 0.0),
            sin_fold: geom.fold_deg.to_radians().sin(),
            cos_fold: geom.fold_deg.to_radians().cos(),
            cup: geom.cup_deg.to_radians(),
            wave: geom.wave_deg.to_radians(),
            twist: geom.twist_deg.to_radians(),
            knots,
            seg,
            fmax,
            geom,
        }
    }

    /// The parameters.
    pub fn geometry(&self) -> &LeafGeometry {
        &self.geom
    }

    /// Normalised width profile `f(u) = w/W` at `u = s/L`.
    pub(crate) fn profile(&self, u: f64) -> f64 {
        let [u0, p, q] = self.geom.profile;
        let u = u.clamp(0.0, 1.0);
        (u + u0).powf(p) * (1.0 - u).powf(q) / self.fmax
    }

    /// Half-width `w(s)` (cm).
    pub fn half_width_at(&self, s: f64) -> f64 {
        self.geom.half_width * self.profile(s / self.geom.length)
    }

    /// `(w, dw/ds)`.
    fn width(&self, s: f64) -> (f64, f64) {
        let l = self.geom.length;
        let [u0, p, q] = self.geom.profile;
        let u = (s / l).clamp(0.0, 1.0);
        let w = self.geom.half_width * (u + u0).powf(p) * (1.0 - u).powf(q) / self.fmax;
        if w <= 0.0 {
            return (0.0, 0.0);
        }
        (w, w * (p / (u + u0) - q / (1.0 - u)) / l)
    }

    /// Cup of one side at `s` and its derivative.
    fn beta(&self, s: f64, side: usize) -> (f64, f64) {
        let l = self.geom.length;
        let u = s / l;
        let k = std::f64::consts::TAU * self.geom.wave_count;
        let ph = k * u + self.geom.wave_phase[side];
        (
            self.cup + self.wave * u * ph.sin(),
            self.wave * (ph.sin() + u * k * ph.cos()) / l,
        )
    }

    /// Midrib position (local), tangent angle and its slope at `s`.
    fn midrib(&self, s: f64) -> (f64, f64, f64, f64) {
        let s = s.clamp(0.0, self.geom.length);
        let k = ((s / self.seg) as usize).min(CURL_SEGMENTS - 1);
        let (xk, zk, tk) = self.knots[k];
        let tn = self.knots[k + 1].2;
        let slope = (tn - tk) / self.seg;
        let d = s - k as f64 * self.seg;
        let half = 0.5 * slope * d;
        let mid = tk + half;
        let sc = d * sinc(half);
        (
            xk + sc * mid.cos(),
            zk + sc * mid.sin(),
            tk + slope * d,
            slope,
        )
    }

    fn to_global(&self, v: Vector3<f64>) -> Vector3<f64> {
        self.e1 * v.x + self.e2 * v.y + Vector3::z() * v.z
    }

    /// Everything that depends on `s` only.
    pub(crate) fn slice(&self, s: f64) -> Slice {
        let l = self.geom.length;
        let (mx, mz, th, slope) = self.midrib(s);
        let (st, ct) = th.sin_cos();
        let tt = Vector3::new(ct, 0.0, st);
        let n0 = Vector3::new(-st, 0.0, ct);
        let b0 = Vector3::y();
        let phi = self.twist * s / l;
        let dphi = self.twist / l;
        let (sp, cp) = phi.sin_cos();
        let bb = b0 * cp + n0 * sp;
        let nn = -b0 * sp + n0 * cp;
        let (w, dw) = self.width(s);
        Slice {
            m: Vector3::new(mx, 0.0, mz),
            tt,
            bb,
            nn,
            bb_s: nn * dphi - tt * (slope * sp),
            nn_s: -bb * dphi - tt * (slope * cp),
            beta: [self.beta(s, 0), self.beta(s, 1)],
            w,
            dw,
        }
    }

    /// Evaluation at `t` on a precomputed slice.
    pub(crate) fn eval_on(&self, sl: &Slice, t: f64) -> LeafEval {
        let (side, sign) = if t >= 0.0 { (0, 1.0) } else { (1, -1.0) };
        let v = t.abs().min(1.0);
        let (beta, dbeta) = sl.beta[side];
        let m = 0.5 * beta * v;
        let (s_m, c_m) = m.sin_cos();
        // a = fold + m, by angle addition from the precomputed fold.
        let (sa, ca) = (
            self.sin_fold * c_m + self.cos_fold * s_m,
            self.cos_fold * c_m - self.sin_fold * s_m,
        );
        let (sm, dsm) = sinc_dsinc(m, s_m, c_m);
        let sy = v * ca * sm;
        let sz = v * sa * sm;
        let dsy_db = 0.5 * v * v * (ca * dsm - sa * sm);
        let dsz_db = 0.5 * v * v * (sa * dsm + ca * sm);
        let (cy, cz) = (sign * sy, sz);
        let (cys, czs) = (sign * dsy_db * dbeta, dsz_db * dbeta);
        // ψ = fold + β·v = a + m
        let (spsi, cpsi) = (sa * c_m + ca * s_m, ca * c_m - sa * s_m);
        let (cyt, czt) = (cpsi, sign * spsi);

        let w = sl.w;
        let off = sl.bb * cy + sl.nn * cz;
        let p_loc = sl.m + off * w;
        let ps_loc =
            sl.tt + off * sl.dw + (sl.bb_s * cy + sl.nn_s * cz + sl.bb * cys + sl.nn * czs) * w;
        let pt_loc = (sl.bb * cyt + sl.nn * czt) * w;
        LeafEval {
            p: self.geom.stipule + self.to_global(p_loc),
            ps: self.to_global(ps_loc),
            pt: self.to_global(pt_loc),
        }
    }

    /// Full evaluation: position and partial derivatives.
    pub(crate) fn eval_full(&self, s: f64, t: f64) -> LeafEval {
        self.eval_on(&self.slice(s), t)
    }

    /// The surface point at `(s, t)`.
    pub fn point(&self, s: f64, t: f64) -> Point3<f64> {
        self.eval_full(s, t).p
    }

    /// The midrib point at arc length `s`.
    pub fn midrib_point(&self, s: f64) -> Point3<f64> {
        self.point(s, 0.0)
    }

    /// Apex (`P(L, 0)`).
    pub fn apex(&self) -> Point3<f64> {
        self.point(self.geom.length, 0.0)
    }

    /// One-sided surface area `∫0^L ∫−1^1 |P_s × P_t| dt ds`.
    ///
    /// The integrand is analytic inside each constant-curvature midrib
    /// segment (the curvature jumps at the knots) and on each half-blade (the
    /// V-fold is a kink at `t = 0`), with square-root-type behaviour of
    /// `w(s)` at the stipule and apex. So: Gauss–Legendre in `t` on each
    /// half, Gauss–Legendre in `s` on each interior segment, tanh–sinh on the
    /// first and last segments. The resolution (`n` `s` nodes per segment,
    /// `2n` `t` nodes per half) is doubled from `n = 3` until two successive
    /// levels agree to 1e-7 relative (or `n = 48`); returns `(finest value,
    /// |finest − previous|)`. The convergence is exponential, so that
    /// difference bounds the error of the *coarser* level: the returned finer
    /// value is typically accurate to ~1e-11 relative.
    pub fn area_with_error(&self) -> (f64, f64) {
        let inner = |s: f64, x: &[f64], wt: &[f64]| -> f64 {
            let sl = self.slice(s);
            let mut acc = 0.0;
            for (xi, wi) in x.iter().zip(wt) {
                let v = 0.5 * (xi + 1.0);
                for t in [v, -v] {
                    let e = self.eval_on(&sl, t);
                    acc += 0.5 * wi * e.ps.cross(&e.pt).norm();
                }
            }
            acc
        };
        let h = self.seg;
        let run = |ns: usize, nt: usize, tol: f64| -> (f64, f64) {
            let (xt, wt) = gauss_legendre(nt);
            let (xs, ws) = gauss_legendre(ns);
            let mut total = 0.0;
            let mut err = 0.0;
            for k in 0..CURL_SEGMENTS {
                let a = k as f64 * h;
                if k == 0 || k == CURL_SEGMENTS - 1 {
                    let r = tanh_sinh(|u| h * inner(a + u * h, &xt, &wt), tol, 8);
                    total += r.value;
                    err += r.error;
                } else {
                    for (x, w) in xs.iter().zip(&ws) {
                        total += 0.5 * h * w * inner(a + 0.5 * h * (x + 1.0), &xt, &wt);
                    }
                }
            }
            (total, err)
        };
        // Double the resolution until two successive levels agree.
        let mut prev = run(3, 6, 1e-9).0;
        let mut ns = 6;
        loop {
            let (cur, ts_err) = run(ns, 2 * ns, 1e-11);
            let err = (cur - prev).abs().max(ts_err);
            if err <= 1e-7 * cur.abs() || ns >= 48 {
                return (cur, err);
            }
            prev = cur;
            ns *= 2;
        }
    }

    /// Chord width: `max_s |P(s, 1) − P(s, −1)|`, by a 512-step scan and a
    /// golden-section refinement (to ~1e-10 cm).
    pub fn chord_width(&self) -> f64 {
        let l = self.geom.length;
        let f = |s: f64| (self.point(s, 1.0) - self.point(s, -1.0)).norm();
        let n = 512;
        let mut best = (0.0, 0.0);
        for i in 0..=n {
            let s = l * i as f64 / n as f64;
            let v = f(s);
            if v > best.0 {
                best = (v, s);
            }
        }
        let (mut a, mut b) = (
            (best.1 - l / n as f64).max(0.0),
            (best.1 + l / n as f64).min(l),
        );
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
        let (mut fc, mut fd) = (f(c), f(d));
        for _ in 0..80 {
            if fc > fd {
                b = d;
                d = c;
                fd = fc;
                c = b - g * (b - a);
                fc = f(c);
            } else {
                a = c;
                c = d;
                fc = fd;
                d = a + g * (b - a);
                fd = f(d);
            }
        }
        best.0.max(fc).max(fd)
    }

    /// Minimum over the surface (on a 48×17 lattice) of
    /// `1 − κ·o`, where `o` is the offset of the point from the midrib along
    /// the midrib normal and `κ` its curvature: below 0 the blade would fold
    /// through itself along `s`.
    pub(crate) fn min_offset_factor(&self) -> f64 {
        let l = self.geom.length;
        let mut m: f64 = 1.0;
        for i in 0..=48 {
            let s = l * i as f64 / 48.0;
            let (_, _, th, slope) = self.midrib(s);
            let n0 = self.to_global(Vector3::new(-th.sin(), 0.0, th.cos()));
            let sl = self.slice(s);
            let mid = self.eval_on(&sl, 0.0).p;
            for j in 0..=16 {
                let t = -1.0 + 2.0 * j as f64 / 16.0;
                let o = (self.eval_on(&sl, t).p - mid).dot(&n0);
                m = m.min(1.0 - slope * o);
            }
        }
        m
    }

    /// The points of an `(ns+1) × (nt+1)` parameter lattice, row by row.
    pub(crate) fn lattice(&self, ns: usize, nt: usize) -> impl Iterator<Item = Point3<f64>> + '_ {
        let l = self.geom.length;
        (0..=ns).flat_map(move |i| {
            let sl = self.slice(l * i as f64 / ns as f64);
            (0..=nt).map(move |j| self.eval_on(&sl, -1.0 + 2.0 * j as f64 / nt as f64).p)
        })
    }

    /// The closest surface point to `x`: `(s, t, distance)`. A 64×17 lattice
    /// search, then damped Gauss–Newton (Levenberg–Marquardt, box-constrained
    /// to the domain) from the four best lattice points.
    pub fn closest_point(&self, x: &Point3<f64>) -> (f64, f64, f64) {
        let l = self.geom.length;
        let mut cand: Vec<(f64, f64, f64)> = Vec::with_capacity(64 * 17);
        // Cell-centre lattice in s: never start on the degenerate apex/base.
        for i in 0..64 {
            let s = l * (i as f64 + 0.5) / 64.0;
            let sl = self.slice(s);
            for j in 0..=16 {
                let t = -1.0 + 2.0 * j as f64 / 16.0;
                cand.push(((self.eval_on(&sl, t).p - x).norm_squared(), s, t));
            }
        }
        cand.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best = cand[0];
        for &(d0, s0, t0) in cand.iter().take(4) {
            let (mut bs, mut bt, mut bd) = (s0, t0, d0);
            let mut lambda = 1e-3;
            for _ in 0..100 {
                let e = self.eval_full(bs, bt);
                let r = e.p - x;
                let (a11, a12, a22) = (e.ps.dot(&e.ps), e.ps.dot(&e.pt), e.pt.dot(&e.pt));
                let (g1, g2) = (e.ps.dot(&r), e.pt.dot(&r));
                let scale = a11.max(a22).max(1e-300);
                let (m11, m22) = (
                    a11 + lambda * (a11 + 1e-9 * scale),
                    a22 + lambda * (a22 + 1e-9 * scale),
                );
                let det = m11 * m22 - a12 * a12;
                if det == 0.0 || !det.is_finite() {
                    break;
                }
                let ds = -(m22 * g1 - a12 * g2) / det;
                let dt = -(m11 * g2 - a12 * g1) / det;
                let ns = (bs + ds).clamp(0.0, l);
                let nt = (bt + dt).clamp(-1.0, 1.0);
                let nd = (self.point(ns, nt) - x).norm_squared();
                if nd < bd {
                    let small = (ns - bs).abs() <= 1e-13 * l && (nt - bt).abs() <= 1e-13;
                    (bs, bt, bd) = (ns, nt, nd);
                    lambda = (lambda / 4.0).max(1e-12);
                    if small {
                        break;
                    }
                } else {
                    lambda *= 8.0;
                    if lambda > 1e12 {
                        break;
                    }
                }
            }
            if bd < best.0 {
                best = (bd, bs, bt);
            }
        }
        (best.1, best.2, best.0.sqrt())
    }
}

impl Surface for LeafSurface {
    fn domain(&self) -> [f64; 4] {
        [0.0, self.geom.length, -1.0, 1.0]
    }

    fn eval(&self, u: f64, v: f64) -> Point3<f64> {
        self.point(u, v)
    }

    fn eval_n(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let e = self.eval_full(u, v);
        (e.p, e.ps.cross(&e.pt))
    }

    fn eval_row(&self, u: f64, vs: &[f64]) -> Vec<Point3<f64>> {
        let sl = self.slice(u);
        vs.iter().map(|&v| self.eval_on(&sl, v).p).collect()
    }

    fn area_element_row(&self, u: f64, vs: &[f64]) -> Vec<f64> {
        let sl = self.slice(u);
        vs.iter()
            .map(|&v| {
                let e = self.eval_on(&sl, v);
                e.ps.cross(&e.pt).norm()
            })
            .collect()
    }

    fn grid(&self) -> (usize, usize) {
        (
            ((self.geom.length / 0.4).ceil() as usize).clamp(24, 256),
            12,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn flat(l: f64, w: f64) -> LeafGeometry {
        LeafGeometry {
            length: l,
            half_width: w,
            profile: [0.0, 0.8, 1.2],
            elevation_deg: 0.0,
            curl_deg: 0.0,
            curl_gamma: 1.0,
            fold_deg: 0.0,
            cup_deg: 0.0,
            wave_deg: 0.0,
            wave_count: 3.0,
            wave_phase: [0.0, 1.0],
            twist_deg: 0.0,
            stipule: Point3::new(1.0, 2.0, 3.0),
            azimuth_deg: 30.0,
        }
    }

    #[test]
    fn flat_leaf_is_exact() {
        let g = flat(8.0, 1.7);
        let s = g.surface();
        // midrib length = straight distance
        assert!(((s.apex() - g.stipule).norm() - 8.0).abs() < 1e-12);
        // widths
        assert!((s.chord_width() - 3.4).abs() < 1e-9);
        // area = ∫ 2w ds = 2 W L B(p+1, q+1) / max
        let [_, p, q] = g.profile;
        let beta = (crate::numeric::ln_gamma(p + 1.0) + crate::numeric::ln_gamma(q + 1.0)
            - crate::numeric::ln_gamma(p + q + 2.0))
        .exp();
        let us = p / (p + q);
        let fmax = us.powf(p) * (1.0 - us).powf(q);
        let exact = 2.0 * 1.7 * 8.0 * beta / fmax;
        let (a, err) = s.area_with_error();
        assert!((a - exact).abs() < 1e-9 * exact, "{a} {exact} {err}");
        assert!((g.flat_area() - exact).abs() < 1e-10 * exact);
    }

    #[test]
    fn cross_section_is_arc_length_parametrised() {
        let mut g = flat(10.0, 2.0);
        g.curl_deg = 90.0;
        g.fold_deg = 25.0;
        g.cup_deg = 30.0;
        g.wave_deg = 20.0;
        g.twist_deg = 40.0;
        let s = g.surface();
        for &sv in &[1.0, 3.3, 5.0, 9.0] {
            let n = 4000;
            let mut len = 0.0;
            let mut prev = s.point(sv, -1.0);
            for j in 1..=n {
                let p = s.point(sv, -1.0 + 2.0 * j as f64 / n as f64);
                len += (p - prev).norm();
                prev = p;
            }
            assert!(
                (len - 2.0 * s.half_width_at(sv)).abs() < 1e-5,
                "{sv}: {len}"
            );
        }
        // midrib arc length = L
        let n = 4000;
        let mut len = 0.0;
        let mut prev = s.midrib_point(0.0);
        for j in 1..=n {
            let p = s.midrib_point(10.0 * j as f64 / n as f64);
            len += (p - prev).norm();
            prev = p;
        }
        assert!((len - 10.0).abs() < 1e-5, "{len}");
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let mut g = flat(10.0, 2.0);
        g.curl_deg = 120.0;
        g.curl_gamma = 1.7;
        g.fold_deg = 20.0;
        g.cup_deg = 30.0;
        g.wave_deg = 25.0;
        g.twist_deg = 40.0;
        g.profile = [0.3, 1.5, 0.8];
        let s = g.surface();
        for &(sv, t) in &[(2.3, 0.4), (7.7, -0.8), (5.01, 0.99), (0.5, -0.1)] {
            let e = s.eval_full(sv, t);
            let h = 1e-6;
            let ps = (s.point(sv + h, t) - s.point(sv - h, t)) / (2.0 * h);
            let pt = (s.point(sv, t + h) - s.point(sv, t - h)) / (2.0 * h);
            assert!((ps - e.ps).norm() < 1e-6, "{sv} {t}: {ps} {}", e.ps);
            assert!((pt - e.pt).norm() < 1e-6, "{sv} {t}");
        }
    }

    #[test]
    fn curled_area_converges() {
        let mut g = flat(30.0, 3.0);
        g.curl_deg = 140.0;
        g.curl_gamma = 1.8;
        g.fold_deg = 20.0;
        g.cup_deg = 10.0;
        g.wave_deg = 15.0;
        g.wave_count = 8.0;
        g.twist_deg = 30.0;
        g.profile = [0.3, 1.5, 0.8];
        let s = g.surface();
        let (a, err) = s.area_with_error();
        assert!(err < 1e-8 * a, "{a} {err}");
        // Folding and waves only add area relative to the flattened blade.
        assert!(a > g.flat_area());
        assert!(s.min_offset_factor() > 0.0);
    }

    #[test]
    fn closest_point_recovers_parameters() {
        let mut g = flat(10.0, 2.0);
        g.curl_deg = 60.0;
        g.fold_deg = 15.0;
        let s = g.surface();
        let p = s.point(4.0, 0.3);
        let (sv, t, d) = s.closest_point(&p);
        assert!(d < 1e-9 && (sv - 4.0).abs() < 1e-6 && (t - 0.3).abs() < 1e-6);
    }
}
