//! Screened Poisson surface reconstruction (Kazhdan & Hoppe, "Screened
//! Poisson Surface Reconstruction", ACM TOG 2013) on an adaptive octree.
//!
//! * **Octree.** The oriented samples are scaled into the unit cube (padded
//!   by [`PoissonOptions::scale`]). Levels `0..=full_depth` are complete
//!   grids; finer levels keep only the cells near the samples: at the finest
//!   depth `D` the cells holding samples and their 26 neighbours, at every
//!   coarser sparse level the parents of the next finer level's cells and
//!   their neighbours (so each level's cells cover the next's, one cell
//!   wider).
//! * **Finite elements.** Degree-1 B-splines (trilinear hats) on the nodes of
//!   each level. The spaces are nested, so the implicit function
//!   `χ = Σ_d Σ_{i ∈ active(d)} x_i^d B_i^d` is stored as nodal values per
//!   level: the coarse function prolongated (exactly) plus the level's
//!   correction on its active nodes (the corners of its cells). Nodes one
//!   ring beyond hold the prolongated coarse values only.
//! * **Energy.** `E(χ) = ∫|∇χ − V|² + α Σ_s a_s χ(s)²` with `V` the normals
//!   splatted (trilinearly, weight `a_s` = area per sample) at depth `D`.
//!   Its Galerkin system `(L + αS) x = b` is assembled per level from exact
//!   element integrals (Neumann boundary on the unit cube); `b` at depth `D`
//!   is `∫V·∇B_i`, restricted exactly to the coarser levels.
//! * **Solver.** Cascadic multigrid: coarse → fine, each level solves for
//!   its correction with Jacobi-preconditioned conjugate gradients on the
//!   residual of the prolongated coarser solution (full levels to a
//!   tolerance, sparse levels a fixed number of iterations), rayon-parallel.
//! * **Iso-surface.** Iso-value = `a_s`-weighted mean of `χ` at the samples.
//!   The function is piecewise trilinear on the finest lattice everywhere,
//!   so the surface is extracted by marching tetrahedra (Freudenthal split
//!   of every finest-level cube, identical in neighbouring cubes) on every
//!   finest-level cube where `χ` crosses the iso-value; cubes are found top
//!   down (a coarse cell without finer corrections is trilinear in its
//!   corners and skipped unless they change sign). Node values are computed
//!   canonically (one definition per lattice node), so neighbouring cubes
//!   agree and the mesh is watertight and edge-manifold wherever it does not
//!   leave the box; faces are oriented with `χ` increasing outward (the
//!   side the normals point to).
//! * **Density.** Per vertex, the sample count splatted at the depth whose
//!   cells are about twice the sample spacing, interpolated at the vertex
//!   and divided by its median at the samples (≈ 1 on well-sampled surface,
//!   → 0 on the closure far from the samples) — the input of
//!   [`super::trim`].

// Index loops over fixed-size stencils read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Point3;
use rayon::prelude::*;

use super::grid::{offset_index, offset_of, Sparse, NONE};
use super::normals::OrientedCloud;
use crate::cloud::{Mesh, PointCloud, PropertyValues};
use crate::error::{Error, Result};

/// Options of [`reconstruct`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoissonOptions {
    /// Finest octree depth `D` (cells of `1/2^D` of the padded box),
    /// `2..=10`. Default 8.
    pub depth: u32,
    /// Levels `0..=full_depth` are complete grids (`≤ depth`). Default 5.
    pub full_depth: u32,
    /// Screening weight `α` (0 = plain Poisson). Default 4 (PoissonRecon's
    /// classic default).
    pub point_weight: f64,
    /// Box padding: the box edge is `scale ×` the largest extent of the
    /// samples (`≥ 1.05`). Default 1.2.
    pub scale: f64,
    /// Samples per finest splat cell: the normal field is splatted at the
    /// finest depth whose cells hold about this many samples (as
    /// PoissonRecon's `--samplesPerNode`). Default 1.5.
    pub samples_per_node: f64,
    /// Conjugate-gradient iterations on each sparse level. Default 24.
    pub cg_iterations: usize,
    /// Relative residual at which a level's solve stops. Default 1e-5.
    pub cg_tolerance: f64,
    /// Largest number of iterations on the complete (coarse) levels.
    /// Default 300.
    pub cg_max_full: usize,
}

impl Default for PoissonOptions {
    fn default() -> Self {
        PoissonOptions {
            depth: 8,
            full_depth: 5,
            point_weight: 4.0,
            scale: 1.2,
            samples_per_node: 1.5,
            cg_iterations: 24,
            cg_tolerance: 1e-5,
            cg_max_full: 300,
        }
    }
}

impl PoissonOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(2..=10).contains(&self.depth) {
            return Err(Error::option(
                "depth",
                format!("must be in 2..=10, got {}", self.depth),
            ));
        }
        if self.full_depth > self.depth {
            return Err(Error::option(
                "full_depth",
                format!(
                    "must be at most depth ({}), got {}",
                    self.depth, self.full_depth
                ),
            ));
        }
        if !(self.point_weight.is_finite() && self.point_weight >= 0.0) {
            return Err(Error::option(
                "point_weight",
                format!("must be finite and ≥ 0, got {}", self.point_weight),
            ));
        }
        if !(self.scale.is_finite() && self.scale >= 1.05) {
            return Err(Error::option(
                "scale",
                format!("must be finite and ≥ 1.05, got {}", self.scale),
            ));
        }
        if !(self.samples_per_node.is_finite() && self.samples_per_node > 0.0) {
            return Err(Error::option(
                "samples_per_node",
                format!("must be finite and > 0, got {}", self.samples_per_node),
            ));
        }
        if self.cg_iterations == 0 || self.cg_max_full == 0 {
            return Err(Error::option(
                "cg_iterations",
                "conjugate-gradient iteration counts must be ≥ 1",
            ));
        }
        if !(self.cg_tolerance.is_finite() && self.cg_tolerance > 0.0) {
            return Err(Error::option(
                "cg_tolerance",
                format!("must be finite and > 0, got {}", self.cg_tolerance),
            ));
        }
        Ok(())
    }
}

/// What one octree level held and how its solve went.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LevelReport {
    /// Depth of the level.
    pub depth: u32,
    /// Active nodes (unknowns of the level).
    pub active: usize,
    /// Stored nodes (active + the ring holding coarse values).
    pub stored: usize,
    /// CG iterations run.
    pub iterations: usize,
    /// Final relative residual of the level's correction system.
    pub residual: f64,
}

/// Report of [`reconstruct`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoissonReport {
    /// Finest depth.
    pub depth: u32,
    /// Depth of the density estimate.
    pub density_depth: u32,
    /// Iso-value of the extracted surface.
    pub iso_value: f64,
    /// Finest cell edge in model units.
    pub cell_size: f64,
    /// Per level, coarse to fine.
    pub levels: Vec<LevelReport>,
    /// Triangles dropped because a vertex lay on the box's upper faces
    /// (0 unless the surface leaves the box).
    pub dropped_triangles: usize,
    /// Wall time of each stage, seconds.
    pub timings: BTreeMap<String, f64>,
}

/// Result of [`reconstruct`].
#[derive(Debug, Clone)]
pub struct PoissonMesh {
    /// The iso-surface (model units); vertex property `density` (f32) as
    /// [`PoissonMesh::density`].
    pub mesh: Mesh,
    /// Relative sampling density per vertex (≈ 1 on sampled surface).
    pub density: Vec<f64>,
    /// What was done.
    pub report: PoissonReport,
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    p: [f64; 3],
    n: [f64; 3],
    w: f64,
}

struct Level {
    d: u32,
    res: u32,
    idx: Sparse,
    coords: Vec<[u32; 3]>,
    n_active: usize,
    nbr: Vec<[u32; 27]>,
    u: Vec<f64>,
}

impl Level {
    #[inline]
    fn get(&self, x: i64, y: i64, z: i64) -> u32 {
        self.idx.get(x, y, z)
    }
}

/// 1D element integrals on [0,1] of the hats φ0 = 1−t, φ1 = t.
const M1: [[f64; 2]; 2] = [[1.0 / 3.0, 1.0 / 6.0], [1.0 / 6.0, 1.0 / 3.0]];
const S1: [[f64; 2]; 2] = [[1.0, -1.0], [-1.0, 1.0]];

#[inline]
fn bit(c: usize, k: usize) -> usize {
    (c >> k) & 1
}

/// `∫_cube ∇φ_a·∇φ_b` on the unit cube.
fn stiffness() -> [[f64; 8]; 8] {
    let mut k = [[0.0; 8]; 8];
    for (a, row) in k.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate() {
            for ax in 0..3 {
                let mut t = S1[bit(a, ax)][bit(b, ax)];
                for o in 0..3 {
                    if o != ax {
                        t *= M1[bit(a, o)][bit(b, o)];
                    }
                }
                *v += t;
            }
        }
    }
    k
}

/// `∫_cube φ_b ∇φ_a` on the unit cube.
fn div_table() -> [[[f64; 3]; 8]; 8] {
    let mut g = [[[0.0; 3]; 8]; 8];
    for (a, row) in g.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate() {
            for (ax, vk) in v.iter_mut().enumerate() {
                let mut t = if bit(a, ax) == 1 { 0.5 } else { -0.5 };
                for o in 0..3 {
                    if o != ax {
                        t *= M1[bit(a, o)][bit(b, o)];
                    }
                }
                *vk = t;
            }
        }
    }
    g
}

#[inline]
fn trilinear(t: [f64; 3]) -> [f64; 8] {
    let mut w = [0.0; 8];
    for (c, wc) in w.iter_mut().enumerate() {
        let mut v = 1.0;
        for k in 0..3 {
            v *= if bit(c, k) == 1 { t[k] } else { 1.0 - t[k] };
        }
        *wc = v;
    }
    w
}

#[inline]
fn cell_of(p: &[f64; 3], res: u32) -> ([u32; 3], [f64; 3]) {
    let mut c = [0u32; 3];
    let mut t = [0.0; 3];
    for k in 0..3 {
        let x = p[k] * res as f64;
        let ci = (x.floor() as i64).clamp(0, res as i64 - 1);
        c[k] = ci as u32;
        t[k] = (x - ci as f64).clamp(0.0, 1.0);
    }
    (c, t)
}

fn dilate(res: u32, seeds: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut set = Sparse::new(res);
    let mut out = Vec::with_capacity(seeds.len() * 4);
    for c in seeds {
        for o in 0..27 {
            let d = offset_of(o);
            let x = c[0] as i64 + d[0] as i64;
            let y = c[1] as i64 + d[1] as i64;
            let z = c[2] as i64 + d[2] as i64;
            if x < 0 || y < 0 || z < 0 || x >= res as i64 || y >= res as i64 || z >= res as i64 {
                continue;
            }
            if set.get(x, y, z) == NONE {
                set.set(x as u32, y as u32, z as u32, 1);
                out.push([x as u32, y as u32, z as u32]);
            }
        }
    }
    out
}

#[inline]
fn lin_key(n: &[u32; 3]) -> u64 {
    ((n[2] as u64) << 42) | ((n[1] as u64) << 21) | n[0] as u64
}

fn build_level(d: u32, cells: &[[u32; 3]], full: bool) -> Level {
    let res = 1u32 << d;
    let mut idx = Sparse::new(res + 1);
    let mut active: Vec<[u32; 3]> = Vec::with_capacity(cells.len() * 2);
    if full {
        for z in 0..=res {
            for y in 0..=res {
                for x in 0..=res {
                    active.push([x, y, z]);
                }
            }
        }
    } else {
        for c in cells {
            for e in 0..8 {
                let n = [
                    c[0] + bit(e, 0) as u32,
                    c[1] + bit(e, 1) as u32,
                    c[2] + bit(e, 2) as u32,
                ];
                if idx.get(n[0] as i64, n[1] as i64, n[2] as i64) == NONE {
                    idx.set(n[0], n[1], n[2], 0);
                    active.push(n);
                }
            }
        }
        active.par_sort_unstable_by_key(lin_key);
    }
    let n_active = active.len();
    let mut ring = Vec::new();
    if !full {
        for n in &active {
            for o in 0..27 {
                let dd = offset_of(o);
                let x = n[0] as i64 + dd[0] as i64;
                let y = n[1] as i64 + dd[1] as i64;
                let z = n[2] as i64 + dd[2] as i64;
                if x < 0 || y < 0 || z < 0 || x > res as i64 || y > res as i64 || z > res as i64 {
                    continue;
                }
                if idx.get(x, y, z) == NONE {
                    idx.set(x as u32, y as u32, z as u32, 0);
                    ring.push([x as u32, y as u32, z as u32]);
                }
            }
        }
        ring.par_sort_unstable_by_key(lin_key);
    }
    let mut coords = active;
    coords.extend(ring);
    for (i, n) in coords.iter().enumerate() {
        idx.set(n[0], n[1], n[2], i as u32);
    }
    let nbr: Vec<[u32; 27]> = coords[..n_active]
        .par_iter()
        .map(|n| {
            let mut r = [NONE; 27];
            for (o, ro) in r.iter_mut().enumerate() {
                let dd = offset_of(o);
                *ro = idx.get(
                    n[0] as i64 + dd[0] as i64,
                    n[1] as i64 + dd[1] as i64,
                    n[2] as i64 + dd[2] as i64,
                );
            }
            r
        })
        .collect();
    let u = vec![0.0; coords.len()];
    Level {
        d,
        res,
        idx,
        coords,
        n_active,
        nbr,
        u,
    }
}

/// Samples binned by the (active) node at the minimum corner of their cell
/// at this level: `(start, order)` with `order[start[i]..start[i+1]]` the
/// samples of the cell whose minimum corner is stored node `i`.
fn bin_samples(l: &Level, samples: &[Sample]) -> (Vec<u32>, Vec<u32>) {
    let node: Vec<u32> = samples
        .par_iter()
        .map(|s| {
            let (c, _) = cell_of(&s.p, l.res);
            l.get(c[0] as i64, c[1] as i64, c[2] as i64)
        })
        .collect();
    let mut start = vec![0u32; l.coords.len() + 1];
    for &n in &node {
        debug_assert!(n != NONE && (n as usize) < l.n_active);
        if n != NONE {
            start[n as usize + 1] += 1;
        }
    }
    for i in 0..l.coords.len() {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; start[l.coords.len()] as usize];
    for (s, &n) in node.iter().enumerate() {
        if n != NONE {
            order[fill[n as usize] as usize] = s as u32;
            fill[n as usize] += 1;
        }
    }
    (start, order)
}

/// A set of at most 8 weighted lattice nodes of one level.
#[derive(Clone, Copy)]
struct Frontier {
    n: usize,
    nodes: [[i64; 3]; 8],
    w: [f64; 8],
}

impl Frontier {
    fn new() -> Self {
        Frontier {
            n: 0,
            nodes: [[0; 3]; 8],
            w: [0.0; 8],
        }
    }

    #[inline]
    fn add(&mut self, node: [i64; 3], w: f64) {
        for i in 0..self.n {
            if self.nodes[i] == node {
                self.w[i] += w;
                return;
            }
        }
        if self.n < 8 {
            self.nodes[self.n] = node;
            self.w[self.n] = w;
            self.n += 1;
        }
    }
}

/// Value of the hierarchical function given as a weighted node set at level
/// `li`: stored nodes give their value, others are interpolated from the
/// next coarser level (canonical: depends only on the frontier).
fn eval_frontier(levels: &[Level], li: usize, mut cur: Frontier) -> f64 {
    let mut val = 0.0;
    let mut l = li;
    loop {
        let lev = &levels[l];
        let mut next = Frontier::new();
        for i in 0..cur.n {
            let [x, y, z] = cur.nodes[i];
            let j = lev.get(x, y, z);
            if j != NONE {
                val += cur.w[i] * lev.u[j as usize];
            } else if l > 0 {
                let br = |c: i64| -> [(i64, f64); 2] {
                    if c % 2 == 0 {
                        [(c / 2, 1.0), (0, 0.0)]
                    } else {
                        [((c - 1) / 2, 0.5), ((c + 1) / 2, 0.5)]
                    }
                };
                let (bx, by, bz) = (br(x), br(y), br(z));
                for &(cz, wz) in &bz {
                    if wz == 0.0 {
                        continue;
                    }
                    for &(cy, wy) in &by {
                        if wy == 0.0 {
                            continue;
                        }
                        for &(cx, wx) in &bx {
                            if wx == 0.0 {
                                continue;
                            }
                            next.add([cx, cy, cz], cur.w[i] * wx * wy * wz);
                        }
                    }
                }
            }
        }
        if next.n == 0 || l == 0 {
            return val;
        }
        cur = next;
        l -= 1;
    }
}

/// Canonical value at lattice node `n` of level `li`.
#[inline]
fn node_value(levels: &[Level], li: usize, n: [i64; 3]) -> f64 {
    let mut f = Frontier::new();
    f.add(n, 1.0);
    eval_frontier(levels, li, f)
}

/// Value at a point of the unit cube (trilinear in the finest level `li`).
fn point_value(levels: &[Level], li: usize, p: &[f64; 3]) -> f64 {
    let (c, t) = cell_of(p, levels[li].res);
    let w = trilinear(t);
    let mut f = Frontier::new();
    for (e, &we) in w.iter().enumerate() {
        if we != 0.0 {
            f.add(
                [
                    (c[0] as usize + bit(e, 0)) as i64,
                    (c[1] as usize + bit(e, 1)) as i64,
                    (c[2] as usize + bit(e, 2)) as i64,
                ],
                we,
            );
        }
    }
    eval_frontier(levels, li, f)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.par_chunks(4096)
        .zip(b.par_chunks(4096))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .sum()
}

fn matvec(rows: &[[f32; 27]], nbr: &[[u32; 27]], n_active: usize, x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(1024).enumerate().for_each(|(ci, ys)| {
        let base = ci * 1024;
        for (k, yi) in ys.iter_mut().enumerate() {
            let i = base + k;
            let (r, nb) = (&rows[i], &nbr[i]);
            let mut s = 0.0;
            for o in 0..27 {
                let j = nb[o];
                if (j as usize) < n_active {
                    s += r[o] as f64 * x[j as usize];
                }
            }
            *yi = s;
        }
    });
}

/// Jacobi-preconditioned CG for the active block; returns
/// `(x, iterations, relative residual)`.
fn cg(
    rows: &[[f32; 27]],
    nbr: &[[u32; 27]],
    rhs: &[f64],
    max_iter: usize,
    tol: f64,
) -> (Vec<f64>, usize, f64) {
    let n = rhs.len();
    let inv_diag: Vec<f64> = rows
        .par_iter()
        .map(|r| {
            let d = r[13] as f64;
            if d > 0.0 {
                1.0 / d
            } else {
                1.0
            }
        })
        .collect();
    let mut x = vec![0.0; n];
    let mut r = rhs.to_vec();
    let b_norm = dot(&r, &r).sqrt();
    if b_norm == 0.0 {
        return (x, 0, 0.0);
    }
    let mut z: Vec<f64> = r.par_iter().zip(&inv_diag).map(|(a, b)| a * b).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut ap = vec![0.0; n];
    let mut it = 0;
    let mut rel = 1.0;
    while it < max_iter {
        matvec(rows, nbr, n, &p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 || !pap.is_finite() {
            break;
        }
        let alpha = rz / pap;
        x.par_iter_mut()
            .zip(&p)
            .for_each(|(xi, pi)| *xi += alpha * pi);
        r.par_iter_mut()
            .zip(&ap)
            .for_each(|(ri, ai)| *ri -= alpha * ai);
        it += 1;
        rel = dot(&r, &r).sqrt() / b_norm;
        if rel < tol {
            break;
        }
        z.par_iter_mut()
            .zip(r.par_iter().zip(&inv_diag))
            .for_each(|(zi, (ri, di))| *zi = ri * di);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut()
            .zip(&z)
            .for_each(|(pi, zi)| *pi = zi + beta * *pi);
    }
    (x, it, rel)
}

/// Reconstructs the screened Poisson surface of an oriented cloud.
///
/// Errors: invalid options, fewer than 4 samples, non-finite samples, or
/// samples that all coincide.
pub fn reconstruct(cloud: &OrientedCloud, opts: &PoissonOptions) -> Result<PoissonMesh> {
    opts.validate()?;
    cloud.check()?;
    let t_all = Instant::now();
    let mut timings = BTreeMap::new();
    let n = cloud.points.len();
    if n < 4 {
        return Err(Error::InvalidInput(format!(
            "poisson: need at least 4 oriented points, got {n}"
        )));
    }
    // Bounding box → unit cube.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &cloud.points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    if !(extent > 0.0 && extent.is_finite()) {
        return Err(Error::InvalidInput(
            "poisson: all points coincide (no extent)".into(),
        ));
    }
    let size = extent * opts.scale;
    let origin: [f64; 3] = std::array::from_fn(|k| 0.5 * (lo[k] + hi[k]) - 0.5 * size);
    let inv = 1.0 / size;
    let samples: Vec<Sample> = cloud
        .points
        .par_iter()
        .zip(&cloud.normals)
        .zip(&cloud.weights)
        .map(|((p, nrm), &w)| Sample {
            p: std::array::from_fn(|k| (p[k] - origin[k]) * inv),
            n: [nrm.x, nrm.y, nrm.z],
            w: w * inv * inv,
        })
        .collect();

    // Octree levels, fine to coarse.
    let t = Instant::now();
    let dmax = opts.depth;
    let dfull = opts.full_depth.min(dmax);
    let d0 = dfull.min(2);
    let mut cells_by_level: Vec<Vec<[u32; 3]>> = vec![Vec::new(); dmax as usize + 1];
    {
        let res = 1u32 << dmax;
        let seeds: Vec<[u32; 3]> = samples.iter().map(|s| cell_of(&s.p, res).0).collect();
        let mut cur = if dmax > dfull {
            dilate(res, &seeds)
        } else {
            Vec::new()
        };
        for d in (dfull + 1..=dmax).rev() {
            let next_seeds: Vec<[u32; 3]> =
                cur.iter().map(|c| [c[0] / 2, c[1] / 2, c[2] / 2]).collect();
            let mut ps = next_seeds;
            ps.sort_unstable_by_key(lin_key);
            ps.dedup();
            cells_by_level[d as usize] = std::mem::take(&mut cur);
            if d - 1 > dfull {
                cur = dilate(1 << (d - 1), &ps);
            }
        }
    }
    let mut levels: Vec<Level> = (d0..=dmax)
        .map(|d| build_level(d, &cells_by_level[d as usize], d <= dfull))
        .collect();
    drop(cells_by_level);
    timings.insert("octree".into(), t.elapsed().as_secs_f64());

    // System per level.
    let t = Instant::now();
    let kref = stiffness();
    let gref = div_table();
    let alpha = opts.point_weight;
    let nl = levels.len();
    let mut rows_by_level: Vec<Vec<[f32; 27]>> = Vec::with_capacity(nl);
    let mut bins_by_level: Vec<(Vec<u32>, Vec<u32>)> = Vec::with_capacity(nl);
    for l in &levels {
        let (start, order) = bin_samples(l, &samples);
        let h = 1.0 / l.res as f64;
        let res = l.res as i64;
        let rows: Vec<[f32; 27]> = (0..l.n_active)
            .into_par_iter()
            .map(|i| {
                let n = l.coords[i];
                let mut row = [0.0f64; 27];
                for e in 0..8 {
                    let m = [
                        n[0] as i64 - bit(e, 0) as i64,
                        n[1] as i64 - bit(e, 1) as i64,
                        n[2] as i64 - bit(e, 2) as i64,
                    ];
                    if m.iter().any(|&c| c < 0 || c >= res) {
                        continue;
                    }
                    let a = e;
                    let mut ob = [0usize; 8];
                    for (b, o) in ob.iter_mut().enumerate() {
                        *o = offset_index(
                            bit(b, 0) as i32 - bit(a, 0) as i32,
                            bit(b, 1) as i32 - bit(a, 1) as i32,
                            bit(b, 2) as i32 - bit(a, 2) as i32,
                        );
                        row[*o] += h * kref[a][b];
                    }
                    if alpha > 0.0 {
                        let cn = l.nbr[i][offset_index(
                            -(bit(e, 0) as i32),
                            -(bit(e, 1) as i32),
                            -(bit(e, 2) as i32),
                        )];
                        if cn == NONE {
                            continue;
                        }
                        let (s0, s1) =
                            (start[cn as usize] as usize, start[cn as usize + 1] as usize);
                        for &si in &order[s0..s1] {
                            let s = &samples[si as usize];
                            let t: [f64; 3] = std::array::from_fn(|k| {
                                (s.p[k] * l.res as f64 - m[k] as f64).clamp(0.0, 1.0)
                            });
                            let w = trilinear(t);
                            let wa = alpha * s.w * w[a];
                            for b in 0..8 {
                                row[ob[b]] += wa * w[b];
                            }
                        }
                    }
                }
                row.map(|v| v as f32)
            })
            .collect();
        rows_by_level.push(rows);
        bins_by_level.push((start, order));
    }
    // Normal field V splatted at the splat level (cells holding about
    // `samples_per_node` samples), ∫V·∇B_i computed exactly on that level
    // and every finer one (V prolongated), restricted to the coarser ones.
    let mut rhs_by_level: Vec<Vec<f64>> = vec![Vec::new(); nl];
    let a_med = {
        let mut w: Vec<f64> = samples.iter().map(|s| s.w).collect();
        w.sort_unstable_by(f64::total_cmp);
        w[w.len() / 2]
    };
    let mut ls = nl - 1;
    while ls > 0 && (1.0 / levels[ls].res as f64).powi(2) < opts.samples_per_node * a_med {
        ls -= 1;
    }
    let v_splat: Vec<[f64; 3]> = {
        let l = &levels[ls];
        let (start, order) = &bins_by_level[ls];
        let h = 1.0 / l.res as f64;
        let res = l.res as i64;
        let inv_h3 = 1.0 / (h * h * h);
        let v: Vec<[f64; 3]> = (0..l.n_active)
            .into_par_iter()
            .map(|i| {
                let n = l.coords[i];
                let mut acc = [0.0; 3];
                for e in 0..8 {
                    let m = [
                        n[0] as i64 - bit(e, 0) as i64,
                        n[1] as i64 - bit(e, 1) as i64,
                        n[2] as i64 - bit(e, 2) as i64,
                    ];
                    if m.iter().any(|&c| c < 0 || c >= res) {
                        continue;
                    }
                    let cn = l.nbr[i][offset_index(
                        -(bit(e, 0) as i32),
                        -(bit(e, 1) as i32),
                        -(bit(e, 2) as i32),
                    )];
                    if cn == NONE {
                        continue;
                    }
                    for &si in &order[start[cn as usize] as usize..start[cn as usize + 1] as usize]
                    {
                        let s = &samples[si as usize];
                        let t: [f64; 3] = std::array::from_fn(|k| {
                            (s.p[k] * l.res as f64 - m[k] as f64).clamp(0.0, 1.0)
                        });
                        let wa = trilinear(t)[e] * s.w * inv_h3;
                        for k in 0..3 {
                            acc[k] += wa * s.n[k];
                        }
                    }
                }
                acc
            })
            .collect();
        v
    };
    for li in ls..nl {
        let l = &levels[li];
        let h = 1.0 / l.res as f64;
        let res = l.res as i64;
        let v: Vec<[f64; 3]> = if li == ls {
            let mut v = v_splat.clone();
            v.resize(l.coords.len(), [0.0; 3]);
            v
        } else {
            let lsl = &levels[ls];
            let f = (1u32 << (l.d - lsl.d)) as f64;
            l.coords
                .par_iter()
                .map(|c| {
                    let p = [c[0] as f64 / f, c[1] as f64 / f, c[2] as f64 / f];
                    let cc = [
                        p[0].floor().min(lsl.res as f64 - 1.0),
                        p[1].floor().min(lsl.res as f64 - 1.0),
                        p[2].floor().min(lsl.res as f64 - 1.0),
                    ];
                    let w = trilinear([p[0] - cc[0], p[1] - cc[1], p[2] - cc[2]]);
                    let mut acc = [0.0; 3];
                    for (e, we) in w.iter().enumerate() {
                        if *we == 0.0 {
                            continue;
                        }
                        let j = lsl.get(
                            cc[0] as i64 + bit(e, 0) as i64,
                            cc[1] as i64 + bit(e, 1) as i64,
                            cc[2] as i64 + bit(e, 2) as i64,
                        );
                        if (j as usize) < lsl.n_active {
                            for k in 0..3 {
                                acc[k] += we * v_splat[j as usize][k];
                            }
                        }
                    }
                    acc
                })
                .collect()
        };
        let b: Vec<f64> = (0..l.n_active)
            .into_par_iter()
            .map(|i| {
                let n = l.coords[i];
                let mut acc = 0.0;
                for e in 0..8 {
                    let m = [
                        n[0] as i64 - bit(e, 0) as i64,
                        n[1] as i64 - bit(e, 1) as i64,
                        n[2] as i64 - bit(e, 2) as i64,
                    ];
                    if m.iter().any(|&c| c < 0 || c >= res) {
                        continue;
                    }
                    let a = e;
                    for b in 0..8 {
                        let o = offset_index(
                            bit(b, 0) as i32 - bit(a, 0) as i32,
                            bit(b, 1) as i32 - bit(a, 1) as i32,
                            bit(b, 2) as i32 - bit(a, 2) as i32,
                        );
                        let j = l.nbr[i][o];
                        if j != NONE {
                            let vj = &v[j as usize];
                            let g = &gref[a][b];
                            acc += h * h * (vj[0] * g[0] + vj[1] * g[1] + vj[2] * g[2]);
                        }
                    }
                }
                acc
            })
            .collect();
        rhs_by_level[li] = b;
    }
    for li in (0..ls).rev() {
        let (coarse, fine) = (&levels[li], &levels[li + 1]);
        let bf = &rhs_by_level[li + 1];
        let bc: Vec<f64> = (0..coarse.n_active)
            .into_par_iter()
            .map(|i| {
                let c = coarse.coords[i];
                let mut acc = 0.0;
                for o in 0..27 {
                    let dd = offset_of(o);
                    let j = fine.get(
                        2 * c[0] as i64 + dd[0] as i64,
                        2 * c[1] as i64 + dd[1] as i64,
                        2 * c[2] as i64 + dd[2] as i64,
                    );
                    if (j as usize) < fine.n_active {
                        let w: f64 = dd.iter().map(|&x| if x == 0 { 1.0 } else { 0.5 }).product();
                        acc += w * bf[j as usize];
                    }
                }
                acc
            })
            .collect();
        rhs_by_level[li] = bc;
    }
    timings.insert("assemble".into(), t.elapsed().as_secs_f64());

    // Cascadic solve, coarse to fine.
    let t = Instant::now();
    let mut reports = Vec::with_capacity(nl);
    for li in 0..nl {
        let u: Vec<f64> = if li == 0 {
            vec![0.0; levels[0].coords.len()]
        } else {
            let (done, rest) = levels.split_at(li);
            let l = &rest[0];
            l.coords
                .par_iter()
                .map(|c| {
                    let mut f = Frontier::new();
                    let br = |c: u32| -> [(i64, f64); 2] {
                        if c % 2 == 0 {
                            [((c / 2) as i64, 1.0), (0, 0.0)]
                        } else {
                            [(((c - 1) / 2) as i64, 0.5), (c.div_ceil(2) as i64, 0.5)]
                        }
                    };
                    let (bx, by, bz) = (br(c[0]), br(c[1]), br(c[2]));
                    for &(z, wz) in &bz {
                        for &(y, wy) in &by {
                            for &(x, wx) in &bx {
                                let w = wx * wy * wz;
                                if w != 0.0 {
                                    f.add([x, y, z], w);
                                }
                            }
                        }
                    }
                    eval_frontier(done, li - 1, f)
                })
                .collect()
        };
        let l = &levels[li];
        let rows = &rows_by_level[li];
        let b = &rhs_by_level[li];
        let na = l.n_active;
        let resid: Vec<f64> = (0..na)
            .into_par_iter()
            .map(|i| {
                let mut s = 0.0;
                for o in 0..27 {
                    let j = l.nbr[i][o];
                    if j != NONE {
                        s += rows[i][o] as f64 * u[j as usize];
                    }
                }
                b[i] - s
            })
            .collect();
        let full = l.d <= dfull;
        let (max_it, tol) = if full {
            (opts.cg_max_full, opts.cg_tolerance)
        } else {
            (opts.cg_iterations, opts.cg_tolerance)
        };
        let (x, iters, rel) = cg(rows, &l.nbr, &resid, max_it, tol);
        let mut u = u;
        u[..na].par_iter_mut().zip(&x).for_each(|(a, b)| *a += b);
        levels[li].u = u;
        reports.push(LevelReport {
            depth: levels[li].d,
            active: na,
            stored: levels[li].coords.len(),
            iterations: iters,
            residual: rel,
        });
    }
    drop(rows_by_level);
    timings.insert("solve".into(), t.elapsed().as_secs_f64());

    // Iso-value.
    let t = Instant::now();
    let top = nl - 1;
    let (sw, swv) = samples
        .par_iter()
        .map(|s| (s.w, s.w * point_value(&levels, top, &s.p)))
        .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let iso = if sw > 0.0 { swv / sw } else { 0.0 };

    // Density level: cells about twice the sample spacing.
    let mut wsorted: Vec<f64> = samples.iter().map(|s| s.w).collect();
    wsorted.sort_unstable_by(f64::total_cmp);
    let spacing = wsorted[wsorted.len() / 2].max(0.0).sqrt();
    let mut dl = top;
    while dl > 0 && (1.0 / levels[dl].res as f64) < 2.0 * spacing {
        dl -= 1;
    }
    let dens_grid: Vec<f64> = {
        let l = &levels[dl];
        let (start, order) = &bins_by_level[dl];
        let res = l.res as i64;
        (0..l.coords.len())
            .into_par_iter()
            .map(|i| {
                if i >= l.n_active {
                    return 0.0;
                }
                let n = l.coords[i];
                let mut acc = 0.0;
                for e in 0..8 {
                    let m = [
                        n[0] as i64 - bit(e, 0) as i64,
                        n[1] as i64 - bit(e, 1) as i64,
                        n[2] as i64 - bit(e, 2) as i64,
                    ];
                    if m.iter().any(|&c| c < 0 || c >= res) {
                        continue;
                    }
                    let cn = l.nbr[i][offset_index(
                        -(bit(e, 0) as i32),
                        -(bit(e, 1) as i32),
                        -(bit(e, 2) as i32),
                    )];
                    if cn == NONE {
                        continue;
                    }
                    for &si in &order[start[cn as usize] as usize..start[cn as usize + 1] as usize]
                    {
                        let s = &samples[si as usize];
                        let t: [f64; 3] = std::array::from_fn(|k| {
                            (s.p[k] * l.res as f64 - m[k] as f64).clamp(0.0, 1.0)
                        });
                        acc += trilinear(t)[e];
                    }
                }
                acc
            })
            .collect()
    };
    drop(bins_by_level);
    let dens_at = |p: &[f64; 3]| -> f64 {
        let l = &levels[dl];
        let (c, t) = cell_of(p, l.res);
        let w = trilinear(t);
        let mut v = 0.0;
        for (e, we) in w.iter().enumerate() {
            let j = l.get(
                (c[0] as usize + bit(e, 0)) as i64,
                (c[1] as usize + bit(e, 1)) as i64,
                (c[2] as usize + bit(e, 2)) as i64,
            );
            if j != NONE {
                v += we * dens_grid[j as usize];
            }
        }
        v
    };
    let mut ds: Vec<f64> = samples.par_iter().map(|s| dens_at(&s.p)).collect();
    ds.sort_unstable_by(f64::total_cmp);
    let dens_median = ds[ds.len() / 2].max(f64::MIN_POSITIVE);
    timings.insert("iso_density".into(), t.elapsed().as_secs_f64());

    // Extraction.
    let t = Instant::now();
    let (verts, tris) = extract(&levels, (dfull.max(d0) - d0) as usize, iso);
    let res = levels[top].res as f64;
    let mut verts = verts;
    verts.par_sort_unstable_by_key(|v| v.0);
    let keys: Vec<u64> = verts.iter().map(|v| v.0).collect();
    let mapped: Vec<Option<[u32; 3]>> = tris
        .par_iter()
        .map(|t| {
            let a = keys.binary_search(&t[0]).ok()?;
            let b = keys.binary_search(&t[1]).ok()?;
            let c = keys.binary_search(&t[2]).ok()?;
            Some([a as u32, b as u32, c as u32])
        })
        .collect();
    let dropped = mapped.iter().filter(|m| m.is_none()).count();
    let faces: Vec<[u32; 3]> = mapped.into_iter().flatten().collect();
    let unit: Vec<[f64; 3]> = verts
        .iter()
        .map(|v| std::array::from_fn(|k| v.1[k] / res))
        .collect();
    let density: Vec<f64> = unit.par_iter().map(|p| dens_at(p) / dens_median).collect();
    let positions: Vec<Point3<f64>> = unit
        .iter()
        .map(|p| {
            Point3::new(
                origin[0] + p[0] * size,
                origin[1] + p[1] * size,
                origin[2] + p[2] * size,
            )
        })
        .collect();
    let mut vc = PointCloud::from_positions(positions);
    vc.set_property(
        "density",
        PropertyValues::F32(density.iter().map(|&d| d as f32).collect()),
    );
    let mesh = Mesh {
        vertices: vc,
        faces,
        face_properties: Vec::new(),
    };
    timings.insert("extract".into(), t.elapsed().as_secs_f64());
    timings.insert("total".into(), t_all.elapsed().as_secs_f64());
    Ok(PoissonMesh {
        mesh,
        density,
        report: PoissonReport {
            depth: dmax,
            density_depth: levels[dl].d,
            iso_value: iso,
            cell_size: size / res,
            levels: reports,
            dropped_triangles: dropped,
            timings,
        },
    })
}

type Verts = Vec<(u64, [f64; 3])>;

/// Marching tetrahedra over every finest-level cube where `χ` crosses
/// `iso`; returns owned vertices `(edge key, lattice position)` and
/// triangles as edge keys.
fn extract(levels: &[Level], start_li: usize, iso: f64) -> (Verts, Vec<[u64; 3]>) {
    let top = levels.len() - 1;
    let dmax = levels[top].d;
    // Leaf cells with a sign change, top-down.
    let l0 = &levels[start_li];
    let r0 = l0.res;
    let tops: Vec<[u32; 3]> = (0..r0 * r0 * r0)
        .map(|i| [i % r0, (i / r0) % r0, i / (r0 * r0)])
        .collect();
    let leaves: Vec<(usize, [u32; 3])> = tops
        .par_iter()
        .flat_map_iter(|c| {
            let mut out = Vec::new();
            let mut stack = vec![(start_li, *c)];
            while let Some((li, c)) = stack.pop() {
                let has_finer = li < top && {
                    let f = &levels[li + 1];
                    let mut any = false;
                    'o: for dz in 0..3 {
                        for dy in 0..3 {
                            for dx in 0..3 {
                                let j = f.get(
                                    2 * c[0] as i64 + dx,
                                    2 * c[1] as i64 + dy,
                                    2 * c[2] as i64 + dz,
                                );
                                if (j as usize) < f.n_active {
                                    any = true;
                                    break 'o;
                                }
                            }
                        }
                    }
                    any
                };
                if has_finer {
                    for e in 0..8 {
                        stack.push((
                            li + 1,
                            [
                                2 * c[0] + bit(e, 0) as u32,
                                2 * c[1] + bit(e, 1) as u32,
                                2 * c[2] + bit(e, 2) as u32,
                            ],
                        ));
                    }
                } else {
                    let mut lo = false;
                    let mut hi = false;
                    for e in 0..8 {
                        let v = node_value(
                            levels,
                            li,
                            [
                                (c[0] as usize + bit(e, 0)) as i64,
                                (c[1] as usize + bit(e, 1)) as i64,
                                (c[2] as usize + bit(e, 2)) as i64,
                            ],
                        );
                        if v < iso {
                            lo = true;
                        } else {
                            hi = true;
                        }
                    }
                    if lo && hi {
                        out.push((li, c));
                    }
                }
            }
            out
        })
        .collect();
    let rn = (1u64 << dmax) + 1;
    let parts: Vec<(Verts, Vec<[u64; 3]>)> = leaves
        .par_iter()
        .map(|&(li, c)| {
            let s = 1usize << (dmax - levels[li].d);
            let s1 = s + 1;
            let base = [c[0] as usize * s, c[1] as usize * s, c[2] as usize * s];
            let mut vals = vec![0.0; s1 * s1 * s1];
            for z in 0..s1 {
                for y in 0..s1 {
                    for x in 0..s1 {
                        vals[(z * s1 + y) * s1 + x] = node_value(
                            levels,
                            top,
                            [
                                (base[0] + x) as i64,
                                (base[1] + y) as i64,
                                (base[2] + z) as i64,
                            ],
                        );
                    }
                }
            }
            let mut verts = Vec::new();
            let mut tris = Vec::new();
            for z in 0..s {
                for y in 0..s {
                    for x in 0..s {
                        let mut f = [0.0; 8];
                        for (e, fe) in f.iter_mut().enumerate() {
                            *fe = vals[((z + bit(e, 2)) * s1 + y + bit(e, 1)) * s1 + x + bit(e, 0)];
                        }
                        let cell = [
                            (base[0] + x) as u64,
                            (base[1] + y) as u64,
                            (base[2] + z) as u64,
                        ];
                        mt_cell(&f, cell, rn, iso, &mut verts, &mut tris);
                    }
                }
            }
            (verts, tris)
        })
        .collect();
    let nv = parts.iter().map(|p| p.0.len()).sum();
    let nt = parts.iter().map(|p| p.1.len()).sum();
    let mut verts = Vec::with_capacity(nv);
    let mut tris = Vec::with_capacity(nt);
    for (v, t) in parts {
        verts.extend(v);
        tris.extend(t);
    }
    (verts, tris)
}

const PERMS: [[usize; 3]; 6] = [
    [0, 1, 2],
    [0, 2, 1],
    [1, 0, 2],
    [1, 2, 0],
    [2, 0, 1],
    [2, 1, 0],
];

#[inline]
fn corner_vec(c: usize) -> [f64; 3] {
    [bit(c, 0) as f64, bit(c, 1) as f64, bit(c, 2) as f64]
}

/// Marching tetrahedra in one cube with corner values `f` (corner `c` at
/// `cell + bits(c)`).
fn mt_cell(
    f: &[f64; 8],
    cell: [u64; 3],
    rn: u64,
    iso: f64,
    verts: &mut Verts,
    tris: &mut Vec<[u64; 3]>,
) {
    let inside: [bool; 8] = std::array::from_fn(|c| f[c] < iso);
    if inside.iter().all(|&b| b) || inside.iter().all(|&b| !b) {
        return;
    }
    let node_id = |c: usize| -> u64 {
        let x = cell[0] + bit(c, 0) as u64;
        let y = cell[1] + bit(c, 1) as u64;
        let z = cell[2] + bit(c, 2) as u64;
        x + rn * (y + rn * z)
    };
    let cross = |a: usize, b: usize| -> [f64; 3] {
        // a ⊂ b in bits
        let t = ((iso - f[a]) / (f[b] - f[a])).clamp(0.0, 1.0);
        let pa = corner_vec(a);
        let pb = corner_vec(b);
        std::array::from_fn(|k| cell[k] as f64 + pa[k] + t * (pb[k] - pa[k]))
    };
    // Owned vertices: edges from corner 0.
    for dir in 1..8usize {
        if inside[0] != inside[dir] {
            verts.push((node_id(0) * 8 + dir as u64, cross(0, dir)));
        }
    }
    for p in &PERMS {
        let c1 = 1usize << p[0];
        let c2 = c1 | (1 << p[1]);
        let tc = [0usize, c1, c2, 7];
        let mask: usize = (0..4).map(|i| (inside[tc[i]] as usize) << i).sum();
        if mask == 0 || mask == 15 {
            continue;
        }
        // Edge key between tet vertices i, j (tc[i] ⊂ tc[j] for i < j).
        let key = |i: usize, j: usize| -> (u64, ()) {
            let (a, b) = if i < j {
                (tc[i], tc[j])
            } else {
                (tc[j], tc[i])
            };
            (node_id(a) * 8 + (a ^ b) as u64, ())
        };
        // Orientation from the edge midpoints (never degenerate): normal
        // from the inside (χ < iso) towards the outside.
        let mid = |i: usize, j: usize| -> [f64; 3] {
            let (a, b) = (corner_vec(tc[i]), corner_vec(tc[j]));
            std::array::from_fn(|k| 0.5 * (a[k] + b[k]))
        };
        let crs = |a: &[f64; 3], b: &[f64; 3]| -> [f64; 3] {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let mut g = [0.0; 3];
        for (i, &c) in tc.iter().enumerate() {
            let v = corner_vec(c);
            let s = if mask & (1 << i) != 0 { -1.0 } else { 1.0 };
            for k in 0..3 {
                g[k] += s * v[k];
            }
        }
        let mut emit = |a: (usize, usize), b: (usize, usize), c: (usize, usize)| {
            let (ma, mb, mc) = (mid(a.0, a.1), mid(b.0, b.1), mid(c.0, c.1));
            let u: [f64; 3] = std::array::from_fn(|k| mb[k] - ma[k]);
            let v: [f64; 3] = std::array::from_fn(|k| mc[k] - ma[k]);
            let nrm = crs(&u, &v);
            let s: f64 = (0..3).map(|k| nrm[k] * g[k]).sum();
            let (ka, kb, kc) = (key(a.0, a.1).0, key(b.0, b.1).0, key(c.0, c.1).0);
            if s >= 0.0 {
                tris.push([ka, kb, kc]);
            } else {
                tris.push([ka, kc, kb]);
            }
        };
        let ins: Vec<usize> = (0..4).filter(|&i| mask & (1 << i) != 0).collect();
        let outs: Vec<usize> = (0..4).filter(|&i| mask & (1 << i) == 0).collect();
        match ins.len() {
            1 | 3 => {
                let (lone, others) = if ins.len() == 1 {
                    (ins[0], &outs)
                } else {
                    (outs[0], &ins)
                };
                emit((lone, others[0]), (lone, others[1]), (lone, others[2]));
            }
            _ => {
                let (i0, i1, o0, o1) = (ins[0], ins[1], outs[0], outs[1]);
                let q = [(i0, o0), (i0, o1), (i1, o1), (i1, o0)];
                emit(q[0], q[1], q[2]);
                emit(q[0], q[2], q[3]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::normals::{estimate_normals, NormalOptions};
    use crate::mesh::trim::topology;

    pub(crate) fn fib_sphere(n: usize, r: f64) -> Vec<Point3<f64>> {
        let g = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let rr = (1.0 - z * z).sqrt();
                let t = g * i as f64;
                Point3::new(r * rr * t.cos() + 1.0, r * rr * t.sin() - 2.0, r * z + 0.5)
            })
            .collect()
    }

    fn signed_volume(m: &Mesh) -> f64 {
        let p = &m.vertices.positions;
        m.faces
            .iter()
            .map(|f| {
                let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum()
    }

    #[test]
    fn closed_sphere_area_within_one_percent_and_watertight() {
        let r = 1.5;
        let pts = fib_sphere(20_000, r);
        let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let o = PoissonOptions {
            depth: 7,
            ..Default::default()
        };
        let pm = reconstruct(&oc, &o).unwrap();
        let truth = 4.0 * std::f64::consts::PI * r * r;
        let a = pm.mesh.area();
        let vol0 = signed_volume(&pm.mesh);
        eprintln!(
            "r_area {} r_vol {}",
            (a / (4.0 * std::f64::consts::PI)).sqrt(),
            (vol0 * 3.0 / (4.0 * std::f64::consts::PI)).cbrt()
        );
        assert!(
            (a / truth - 1.0).abs() < 0.01,
            "area {a} vs {truth}: {:?}",
            pm.report
        );
        let t = topology(&pm.mesh.faces);
        assert!(t.is_watertight(), "{t:?}");
        assert_eq!(t.euler, 2, "{t:?}");
        assert_eq!(pm.report.dropped_triangles, 0);
        let vol = signed_volume(&pm.mesh);
        let tv = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        assert!(
            (vol / tv - 1.0).abs() < 0.03,
            "outward orientation: volume {vol} vs {tv}"
        );
        // Density ≈ 1 on the sampled sphere.
        let mut d = pm.density.clone();
        d.sort_unstable_by(f64::total_cmp);
        let med = d[d.len() / 2];
        assert!(med > 0.7 && med < 1.3, "median density {med}");
    }

    #[test]
    fn options_are_validated() {
        let bad = [
            PoissonOptions {
                depth: 1,
                ..Default::default()
            },
            PoissonOptions {
                depth: 11,
                ..Default::default()
            },
            PoissonOptions {
                full_depth: 9,
                ..Default::default()
            },
            PoissonOptions {
                point_weight: -1.0,
                ..Default::default()
            },
            PoissonOptions {
                scale: 1.0,
                ..Default::default()
            },
            PoissonOptions {
                cg_iterations: 0,
                ..Default::default()
            },
        ];
        for b in bad {
            assert!(b.validate().is_err(), "{b:?}");
        }
        let oc = OrientedCloud {
            points: vec![Point3::origin(); 3],
            normals: vec![nalgebra::Vector3::z(); 3],
            weights: vec![1.0; 3],
        };
        assert!(reconstruct(&oc, &PoissonOptions::default()).is_err());
        let oc = OrientedCloud {
            points: vec![Point3::origin(); 10],
            normals: vec![nalgebra::Vector3::z(); 10],
            weights: vec![1.0; 10],
        };
        assert!(reconstruct(&oc, &PoissonOptions::default()).is_err());
    }
}
