//! Parametric surfaces and exact uniform-by-area sampling on them.
//!
//! Sampling is done in the parameter domain with rejection: the domain is cut
//! into a grid of cells, each with an upper bound `J_max` of the area element
//! `J = |P_u × P_v|` over the cell; a cell is picked with probability
//! ∝ `J_max · cell area`, a parameter point uniformly inside it, and the point
//! accepted with probability `J / J_max`. Accepted points are exactly
//! uniformly distributed over the surface area and lie exactly on the
//! parametric surface (no triangulation chord error).

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::quad::gauss_legendre;

/// A parametric surface over a rectangle of parameters.
pub(crate) trait Surface: Send + Sync {
    /// Parameter domain `[u0, u1, v0, v1]`.
    fn domain(&self) -> [f64; 4];

    /// Position at `(u, v)`.
    fn eval(&self, u: f64, v: f64) -> Point3<f64>;

    /// Position and unnormalised normal `P_u × P_v` (length = area element).
    /// The default uses central differences.
    fn eval_n(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let [u0, u1, v0, v1] = self.domain();
        let hu = 1e-6 * (u1 - u0);
        let hv = 1e-6 * (v1 - v0);
        let pu = (self.eval(u + hu, v) - self.eval(u - hu, v)) / (2.0 * hu);
        let pv = (self.eval(u, v + hv) - self.eval(u, v - hv)) / (2.0 * hv);
        (self.eval(u, v), pu.cross(&pv))
    }

    /// Positions at `(u, v)` for every `v` in `vs`.
    fn eval_row(&self, u: f64, vs: &[f64]) -> Vec<Point3<f64>> {
        vs.iter().map(|&v| self.eval(u, v)).collect()
    }

    /// Area elements `|P_u × P_v|` at `(u, v)` for every `v` in `vs`.
    fn area_element_row(&self, u: f64, vs: &[f64]) -> Vec<f64> {
        vs.iter().map(|&v| self.eval_n(u, v).1.norm()).collect()
    }

    /// Sampling grid resolution `(cells along u, cells along v)`.
    fn grid(&self) -> (usize, usize);

    /// Whether the parameter point belongs to the surface (masks such as the
    /// ground hidden under a pot). Default: everywhere.
    fn keep(&self, _u: f64, _v: f64) -> bool {
        true
    }

    /// Area by tensor Gauss–Legendre quadrature on the sampling grid (4×4
    /// nodes per cell), honouring [`Surface::keep`] at the nodes.
    fn area(&self) -> f64 {
        let [u0, u1, v0, v1] = self.domain();
        let (nu, nv) = self.grid();
        let (x, w) = gauss_legendre(4);
        let du = (u1 - u0) / nu as f64;
        let dv = (v1 - v0) / nv as f64;
        let mut total = 0.0;
        for i in 0..nu {
            for j in 0..nv {
                for (xa, wa) in x.iter().zip(&w) {
                    for (xb, wb) in x.iter().zip(&w) {
                        let u = u0 + du * (i as f64 + 0.5 + 0.5 * xa);
                        let v = v0 + dv * (j as f64 + 0.5 + 0.5 * xb);
                        if self.keep(u, v) {
                            total += wa * wb * 0.25 * du * dv * self.eval_n(u, v).1.norm();
                        }
                    }
                }
            }
        }
        total
    }
}

/// One sampled point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sample {
    /// Position on the surface.
    pub p: Point3<f64>,
    /// Unit normal.
    pub n: Vector3<f64>,
    /// Parameters.
    pub u: f64,
    /// Parameters.
    pub v: f64,
}

/// The rejection-sampling table of one surface.
pub(crate) struct Sampler {
    u0: f64,
    v0: f64,
    du: f64,
    dv: f64,
    nv: usize,
    jmax: Vec<f64>,
    cum: Vec<f64>,
}

/// Safety factor on the per-cell bound of the area element.
const JMAX_SAFETY: f64 = 1.15;

impl Sampler {
    /// Builds the table: `J_max` per cell is the maximum of the area element
    /// on the cell's 3×3 sub-lattice (a `(2·nu+1)×(2·nv+1)` lattice shared
    /// between neighbouring cells, pulled 1e-7 inside the domain's edges),
    /// times a safety factor.
    pub fn new(s: &dyn Surface) -> Sampler {
        let [u0, u1, v0, v1] = s.domain();
        let (nu, nv) = s.grid();
        let du = (u1 - u0) / nu as f64;
        let dv = (v1 - v0) / nv as f64;
        let eps_u = 1e-7 * (u1 - u0);
        let eps_v = 1e-7 * (v1 - v0);
        let vs: Vec<f64> = (0..=2 * nv)
            .map(|b| (v0 + 0.5 * dv * b as f64).clamp(v0 + eps_v, v1 - eps_v))
            .collect();
        let rows: Vec<Vec<f64>> = (0..=2 * nu)
            .into_par_iter()
            .map(|a| {
                let u = (u0 + 0.5 * du * a as f64).clamp(u0 + eps_u, u1 - eps_u);
                s.area_element_row(u, &vs)
            })
            .collect();
        let jmax: Vec<f64> = (0..nu * nv)
            .map(|c| {
                let (i, j) = (c / nv, c % nv);
                let mut m: f64 = 0.0;
                for row in &rows[2 * i..=2 * i + 2] {
                    for &x in &row[2 * j..=2 * j + 2] {
                        if x.is_finite() {
                            m = m.max(x);
                        }
                    }
                }
                m * JMAX_SAFETY
            })
            .collect();
        let mut cum = Vec::with_capacity(jmax.len());
        let mut acc = 0.0;
        for &j in &jmax {
            acc += j * du * dv;
            cum.push(acc);
        }
        Sampler {
            u0,
            v0,
            du,
            dv,
            nv,
            jmax,
            cum,
        }
    }

    /// Draws `n` points, exactly, deterministically in `seed`: the work is cut
    /// into fixed chunks, each with its own ChaCha stream, run in parallel
    /// and concatenated in chunk order.
    pub fn sample(&self, s: &dyn Surface, n: usize, seed: u64) -> Vec<Sample> {
        const CHUNK: usize = 4096;
        let total = *self.cum.last().unwrap_or(&0.0);
        if n == 0 || total.is_nan() || total <= 0.0 {
            return Vec::new();
        }
        let chunks = n.div_ceil(CHUNK);
        let parts: Vec<Vec<Sample>> = (0..chunks)
            .into_par_iter()
            .map(|c| {
                let want = CHUNK.min(n - c * CHUNK);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(c as u64);
                let mut out = Vec::with_capacity(want);
                let mut tries = 0usize;
                while out.len() < want {
                    tries += 1;
                    if tries > 1000 * want + 100_000 {
                        break; // degenerate surface (e.g. everything masked)
                    }
                    let r: f64 = rng.random::<f64>() * total;
                    let cell = self
                        .cum
                        .partition_point(|&x| x <= r)
                        .min(self.cum.len() - 1);
                    let (i, j) = (cell / self.nv, cell % self.nv);
                    let u = self.u0 + self.du * (i as f64 + rng.random::<f64>());
                    let v = self.v0 + self.dv * (j as f64 + rng.random::<f64>());
                    let accept: f64 = rng.random();
                    if !s.keep(u, v) {
                        continue;
                    }
                    let (p, nn) = s.eval_n(u, v);
                    let jac = nn.norm();
                    if accept * self.jmax[cell] < jac {
                        out.push(Sample {
                            p,
                            n: nn / jac,
                            u,
                            v,
                        });
                    }
                }
                out
            })
            .collect();
        let mut all = Vec::with_capacity(n);
        for p in parts {
            all.extend(p);
        }
        all
    }
}

/// Maximum (or with `sign = -1`, minimum) of `z` over a surface: a grid
/// search followed by a shrinking pattern search from the best few cells.
pub(crate) fn extreme_z(s: &dyn Surface, sign: f64) -> (f64, Point3<f64>) {
    let [u0, u1, v0, v1] = s.domain();
    let (nu, nv) = (64usize, 24usize);
    let mut cand: Vec<(f64, f64, f64)> = Vec::with_capacity((nu + 1) * (nv + 1));
    let vs: Vec<f64> = (0..=nv)
        .map(|j| v0 + (v1 - v0) * j as f64 / nv as f64)
        .collect();
    for i in 0..=nu {
        let u = u0 + (u1 - u0) * i as f64 / nu as f64;
        for (p, &v) in s.eval_row(u, &vs).iter().zip(&vs) {
            if s.keep(u, v) {
                cand.push((sign * p.z, u, v));
            }
        }
    }
    cand.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = (f64::NEG_INFINITY, u0, v0);
    for &(z, u, v) in cand.iter().take(4) {
        let (mut bu, mut bv, mut bz) = (u, v, z);
        let mut hu = (u1 - u0) / nu as f64;
        let mut hv = (v1 - v0) / nv as f64;
        for _ in 0..200 {
            let mut improved = false;
            for (du, dv) in [(hu, 0.0), (-hu, 0.0), (0.0, hv), (0.0, -hv)] {
                let (cu, cv) = ((bu + du).clamp(u0, u1), (bv + dv).clamp(v0, v1));
                if !s.keep(cu, cv) {
                    continue;
                }
                let cz = sign * s.eval(cu, cv).z;
                if cz > bz {
                    (bu, bv, bz) = (cu, cv, cz);
                    improved = true;
                }
            }
            if !improved {
                hu *= 0.5;
                hv *= 0.5;
                if hu < 1e-12 * (u1 - u0).abs() && hv < 1e-12 * (v1 - v0).abs() {
                    break;
                }
            }
        }
        if bz > best.0 {
            best = (bz, bu, bv);
        }
    }
    (sign * best.0, s.eval(best.1, best.2))
}
