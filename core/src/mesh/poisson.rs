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
//! * **Density.** Per vertex, the samples around it weighted by a radial
//!   biweight kernel `(1 − r²/a²)²` (`a` ≈ 1.63 cells of the depth whose
//!   cells are about twice the sample spacing), divided by its median at
//!   the samples (≈ 1 on well-sampled surface, → 0 on the closure far from
//!   the samples) — the input of [`super::trim`]. The kernel is radial
//!   rather than the grid's splat-and-interpolate hat product, so the
//!   density does not depend on where the surface falls in the cells: a
//!   trilinear splat read back by trilinear interpolation puts the
//!   half-density contour of a straight edge up to 0.07 cells off the
//!   edge, by the edge's phase in the cells (an axis-aligned cylinder patch
//!   was +1.9 %, the same patch tilted +0.3 %).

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
    /// Extract the closure far from the samples (blocks of the first
    /// sparse level that the density does not reach) coarsely: the contour
    /// on each block's boundary, on the finest lattice, closed by a fan per
    /// loop. Still watertight, far fewer faces; the trimmed surface is the
    /// same. `false`: marching tetrahedra on every finest cube. Default
    /// true.
    pub coarse_closure: bool,
    /// Normal coherence below which a sample's normal is splatted one level
    /// finer than the splat level (`[0, 1]`; 0 = every sample at the splat
    /// level). The coherence of a sample is `|V(s)| / A(s)`: the splatted
    /// normal field at the sample over the splatted area weight there — 1
    /// where the normals around agree, lower where the surface turns within
    /// a splat cell (ruffles, folds). Repeated level by level with the
    /// samples still incoherent, down to the finest level the noise bound
    /// (`noise_cells`) allows. Default 0.94: with the bound, the synthetic
    /// leaf-area MAPE went 7.2 → 5.1 % at 20 000 points and 5.0 → 4.0 % at
    /// 60 000 (without it 0.94 took chilli at 60 000 points 4 → 20 %: the
    /// noise is as large as the finer cells there; docs/mesh.md).
    pub fine_coherence: f64,
    /// Noise bound of the finer splat (`fine_coherence`): a normal goes to
    /// a finer level only if that level's cell `h` satisfies
    /// `h ≥ noise_cells · σ² / s`, with σ the estimated noise of the
    /// samples ([`PoissonReport::noise`]) and `s` the median sample
    /// spacing — `h ≥ noise_cells · σ` where the noise equals the spacing,
    /// stricter where it exceeds it (the normals are noise there too), so
    /// the surface does not follow the noise. 0 = no bound. Default 4.
    pub noise_cells: f64,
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
            coarse_closure: true,
            fine_coherence: 0.94,
            noise_cells: 4.0,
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
        if !(0.0..=1.0).contains(&self.fine_coherence) {
            return Err(Error::option(
                "fine_coherence",
                format!("must be in [0, 1], got {}", self.fine_coherence),
            ));
        }
        if !(self.noise_cells.is_finite() && self.noise_cells >= 0.0) {
            return Err(Error::option(
                "noise_cells",
                format!("must be finite and ≥ 0, got {}", self.noise_cells),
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
    /// Samples whose normal was splatted at each level (as `levels`).
    pub splat_samples: Vec<usize>,
    /// Estimated position noise σ of the samples (model units): median
    /// over (at most ~4 000, evenly strided) samples of the RMS residual of
    /// a quadric fitted to the samples within 2.5 spacings (residual
    /// degrees of freedom accounted for). Computed only when the finer
    /// splat is on (`fine_coherence` > 0 and `noise_cells` > 0), else 0.
    pub noise: f64,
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
    /// Level index (into the octree levels) its normal is splatted at.
    lvl: u8,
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

    /// Calls `f` with every occupied cell of this level that the box of
    /// half-width `r` around `p` (unit coordinates) touches, in z, y, x
    /// order (a fixed order: sums over it have the same bits every run).
    fn for_each_cell_near(&self, p: &[f64; 3], r: f64, mut f: impl FnMut(usize)) {
        let res = self.res as f64;
        let lo: [i64; 3] = std::array::from_fn(|k| ((p[k] - r) * res).floor() as i64);
        let hi: [i64; 3] = std::array::from_fn(|k| ((p[k] + r) * res).floor() as i64);
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let cn = self.get(x, y, z);
                    if cn != NONE {
                        f(cn as usize);
                    }
                }
            }
        }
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

/// Morton (Z-order) key of a cell: the bits of x, y, z interleaved.
#[inline]
fn morton(c: [u32; 3]) -> u64 {
    let spread = |v: u32| -> u64 {
        let mut x = v as u64 & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
        x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
        x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
        x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
        x = (x | (x << 2)) & 0x1249_2492_4924_9249;
        x
    };
    spread(c[0]) | (spread(c[1]) << 1) | (spread(c[2]) << 2)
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

/// The cell (by its minimum corner) of a level with `res` cells per axis
/// that has node `n` as its corner `e`; `None` outside the lattice.
#[inline]
fn cell_at_corner(n: [u32; 3], e: usize, res: i64) -> Option<[i64; 3]> {
    let m: [i64; 3] = std::array::from_fn(|k| n[k] as i64 - bit(e, k) as i64);
    (!m.iter().any(|&c| c < 0 || c >= res)).then_some(m)
}

/// Calls `f(e, w, s)` for every sample `s` in the (up to 8) cells of level
/// `l` that have active node `i` as their corner `e`, with `w` the
/// trilinear weights of `s` in that cell (so `w[e]` is the weight of node
/// `i`). The one stencil loop of the splats (normal field and
/// density).
#[inline]
fn for_each_cell_sample(
    l: &Level,
    bins: &(Vec<u32>, Vec<u32>),
    samples: &[Sample],
    i: usize,
    mut f: impl FnMut(usize, &[f64; 8], &Sample),
) {
    let (start, order) = bins;
    let res = l.res as i64;
    for e in 0..8 {
        let Some(m) = cell_at_corner(l.coords[i], e, res) else {
            continue;
        };
        let cn = l.nbr[i][offset_index(
            -(bit(e, 0) as i32),
            -(bit(e, 1) as i32),
            -(bit(e, 2) as i32),
        )];
        if cn == NONE {
            continue;
        }
        for &si in &order[start[cn as usize] as usize..start[cn as usize + 1] as usize] {
            let s = &samples[si as usize];
            let t: [f64; 3] =
                std::array::from_fn(|k| (s.p[k] * l.res as f64 - m[k] as f64).clamp(0.0, 1.0));
            f(e, &trilinear(t), s);
        }
    }
}

/// Index of the pair `(a, b)` of cell corners in a packed symmetric 8×8.
#[inline]
fn sym8(a: usize, b: usize) -> usize {
    let (i, j) = if a <= b { (a, b) } else { (b, a) };
    i * 8 - i * (i + 1) / 2 + j
}

/// Per cell of level `l` that holds samples (named by its minimum-corner
/// node), the packed symmetric screening matrix
/// `α Σ_s a_s φ_a(s) φ_b(s)` over its 8 corners, and for every stored node
/// the index of its cell's matrix ([`NONE`]: no samples).
fn screening_per_cell(
    l: &Level,
    bins: &(Vec<u32>, Vec<u32>),
    samples: &[Sample],
    alpha: f64,
) -> (Vec<[f64; 36]>, Vec<u32>) {
    let (start, order) = bins;
    let cells: Vec<u32> = (0..l.coords.len() as u32)
        .filter(|&c| start[c as usize + 1] > start[c as usize])
        .collect();
    let mats: Vec<[f64; 36]> = cells
        .par_iter()
        .map(|&c| {
            let m = l.coords[c as usize];
            let mut acc = [0.0; 36];
            for &si in &order[start[c as usize] as usize..start[c as usize + 1] as usize] {
                let s = &samples[si as usize];
                let t: [f64; 3] =
                    std::array::from_fn(|k| (s.p[k] * l.res as f64 - m[k] as f64).clamp(0.0, 1.0));
                let w = trilinear(t);
                for a in 0..8 {
                    let wa = alpha * s.w * w[a];
                    for b in a..8 {
                        acc[sym8(a, b)] += wa * w[b];
                    }
                }
            }
            acc
        })
        .collect();
    let mut of = vec![NONE; l.coords.len()];
    for (k, &c) in cells.iter().enumerate() {
        of[c as usize] = k as u32;
    }
    (mats, of)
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

/// Chunk length of the parallel reductions. Fixed, so that every sum is
/// split the same way whatever the number of threads.
const CHUNK: usize = 4096;

/// `a · b`, bit-identical for any number of threads (fixed chunking, the
/// chunk sums collected and added in order).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let parts: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// `y = A x` for the active block; `cols` name the columns with every
/// absent or inactive neighbour pointing at `x[n]`, which is 0 (no
/// branch in the inner loop).
fn matvec(rows: &[[f32; 27]], cols: &[[u32; 27]], x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(1024).enumerate().for_each(|(ci, ys)| {
        let base = ci * 1024;
        for (k, yi) in ys.iter_mut().enumerate() {
            let (r, nb) = (&rows[base + k], &cols[base + k]);
            let mut s = 0.0;
            for o in 0..27 {
                s += r[o] as f64 * x[nb[o] as usize];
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
    let cols: Vec<[u32; 27]> = nbr[..n]
        .par_iter()
        .map(|nb| nb.map(|j| if (j as usize) < n { j } else { n as u32 }))
        .collect();
    let mut z: Vec<f64> = r.par_iter().zip(&inv_diag).map(|(a, b)| a * b).collect();
    // p has one more entry, always 0: the column of absent neighbours.
    let mut p = z.clone();
    p.push(0.0);
    let mut rz = dot(&r, &z);
    let mut ap = vec![0.0; n];
    let mut it = 0;
    let mut rel = 1.0;
    while it < max_iter {
        matvec(rows, &cols, &p, &mut ap);
        let pap = dot(&p[..n], &ap);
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
        p[..n]
            .par_iter_mut()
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
            lvl: 0,
        })
        .collect();
    // Samples in Morton order of their finest cell (stable: ties keep the
    // input order), so that the samples of any cell at any level are
    // contiguous in memory for the splats.
    let mut samples = samples;
    {
        let res = 1u32 << opts.depth;
        let mut keyed: Vec<(u64, Sample)> = samples
            .into_par_iter()
            .map(|s| (morton(cell_of(&s.p, res).0), s))
            .collect();
        keyed.par_sort_by_key(|k| k.0);
        samples = keyed.into_iter().map(|k| k.1).collect();
    }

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
    // ob[a][b]: stencil entry of corner b seen from corner a of a cell.
    let ob: [[usize; 8]; 8] = std::array::from_fn(|a| {
        std::array::from_fn(|b| {
            offset_index(
                bit(b, 0) as i32 - bit(a, 0) as i32,
                bit(b, 1) as i32 - bit(a, 1) as i32,
                bit(b, 2) as i32 - bit(a, 2) as i32,
            )
        })
    });
    for l in &levels {
        let bins = bin_samples(l, &samples);
        let h = 1.0 / l.res as f64;
        let res = l.res as i64;
        // Screening `α Σ a_s B_a(s) B_b(s)` once per cell holding samples
        // (symmetric 8×8), then gathered by the 8 corners of each cell.
        let (screen, screen_of) = if alpha > 0.0 {
            screening_per_cell(l, &bins, &samples, alpha)
        } else {
            (Vec::new(), vec![NONE; l.coords.len()])
        };
        let rows: Vec<[f32; 27]> = (0..l.n_active)
            .into_par_iter()
            .map(|i| {
                let n = l.coords[i];
                let mut row = [0.0f64; 27];
                for a in 0..8 {
                    if cell_at_corner(n, a, res).is_none() {
                        continue;
                    }
                    for b in 0..8 {
                        row[ob[a][b]] += h * kref[a][b];
                    }
                }
                for a in 0..8 {
                    let cn = l.nbr[i][ob[a][0]];
                    let k = if cn == NONE {
                        NONE
                    } else {
                        screen_of[cn as usize]
                    };
                    if k != NONE {
                        let m = &screen[k as usize];
                        for b in 0..8 {
                            row[ob[a][b]] += m[sym8(a, b)];
                        }
                    }
                }
                row.map(|v| v as f32)
            })
            .collect();
        rows_by_level.push(rows);
        bins_by_level.push(bins);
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
    // Each sample's splat level: the splat level, or finer while the
    // normals around it, splatted at the current level by the samples
    // still there, are incoherent (`fine_coherence`).
    for s in samples.iter_mut() {
        s.lvl = ls as u8;
    }
    let mut noise = 0.0;
    if opts.fine_coherence > 0.0 {
        // Finest level a normal may go to: cells ≥ noise_cells × σ.
        let mut finest = nl - 1;
        if opts.noise_cells > 0.0 {
            let spacing = a_med.max(0.0).sqrt();
            let r = NOISE_RADIUS * spacing;
            let mut gl = nl - 1;
            while gl > 0 && (1.0 / levels[gl].res as f64) < r {
                gl -= 1;
            }
            noise = noise_sigma(&levels[gl], &bins_by_level[gl], &samples, r);
            // Cell ≥ c σ²/s: c σ where the spacing is σ, stricter where the
            // noise exceeds the spacing (there the normals are noise too).
            let bound = opts.noise_cells * noise * noise / spacing.max(f64::MIN_POSITIVE);
            while finest > ls && (1.0 / levels[finest].res as f64) < bound {
                finest -= 1;
            }
        }
        for cur in ls..finest {
            let l = &levels[cur];
            let bins = &bins_by_level[cur];
            let splat4: Vec<[f64; 4]> = (0..l.n_active)
                .into_par_iter()
                .map(|i| {
                    let mut acc = [0.0; 4];
                    for_each_cell_sample(l, bins, &samples, i, |e, w, s| {
                        if s.lvl as usize == cur {
                            let wa = w[e] * s.w;
                            for k in 0..3 {
                                acc[k] += wa * s.n[k];
                            }
                            acc[3] += wa;
                        }
                    });
                    acc
                })
                .collect();
            // Incoherence 1 − |V|/A per sample still at this level.
            let incoh: Vec<f64> = samples
                .par_iter()
                .map(|s| {
                    if s.lvl as usize != cur {
                        return f64::NAN;
                    }
                    let (c, t) = cell_of(&s.p, l.res);
                    let acc = gather_trilinear(l, c.map(|x| x as i64), &trilinear(t), &splat4);
                    if acc[3] <= 0.0 {
                        return f64::NAN;
                    }
                    let v = (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt();
                    1.0 - v / acc[3]
                })
                .collect();
            let bound = 1.0 - opts.fine_coherence;
            let finer: Vec<bool> = incoh.iter().map(|&x| x > bound).collect();
            let mut any = false;
            for (s, f) in samples.iter_mut().zip(finer) {
                if f {
                    s.lvl += 1;
                    any = true;
                }
            }
            if !any {
                break;
            }
        }
    }
    let mut per_level = vec![0usize; nl];
    for s in &samples {
        per_level[s.lvl as usize] += 1;
    }
    let splat = |li: usize| -> Vec<[f64; 3]> {
        let l = &levels[li];
        let bins = &bins_by_level[li];
        let h = 1.0 / l.res as f64;
        let inv_h3 = 1.0 / (h * h * h);
        let mut v: Vec<[f64; 3]> = (0..l.n_active)
            .into_par_iter()
            .map(|i| {
                let mut acc = [0.0; 3];
                for_each_cell_sample(l, bins, &samples, i, |e, w, s| {
                    if s.lvl as usize == li {
                        let wa = w[e] * s.w * inv_h3;
                        for k in 0..3 {
                            acc[k] += wa * s.n[k];
                        }
                    }
                });
                acc
            })
            .collect();
        v.resize(l.coords.len(), [0.0; 3]);
        v
    };
    // V_d per splat level (empty: no sample there).
    let v_by: Vec<Vec<[f64; 3]>> = (0..nl)
        .map(|d| {
            if d >= ls && (d == ls || per_level[d] > 0) {
                splat(d)
            } else {
                Vec::new()
            }
        })
        .collect();
    // ∫V·∇B_i on level `li` for a field `v` given on its stored nodes.
    let integrate = |li: usize, v: &[[f64; 3]]| -> Vec<f64> {
        let l = &levels[li];
        let h = 1.0 / l.res as f64;
        let res = l.res as i64;
        (0..l.n_active)
            .into_par_iter()
            .map(|i| {
                let n = l.coords[i];
                let mut acc = 0.0;
                for a in 0..8 {
                    if cell_at_corner(n, a, res).is_none() {
                        continue;
                    }
                    for b in 0..8 {
                        let j = l.nbr[i][ob[a][b]];
                        if j != NONE {
                            let vj = &v[j as usize];
                            let g = &gref[a][b];
                            acc += h * h * (vj[0] * g[0] + vj[1] * g[1] + vj[2] * g[2]);
                        }
                    }
                }
                acc
            })
            .collect()
    };
    // Level li ≥ ls: the fields splatted at li and coarser, prolongated
    // and integrated exactly there, plus the finer fields' integrals
    // restricted.
    let mut finer_part: Vec<f64> = Vec::new();
    for li in (ls..nl).rev() {
        let mut v = prolong_field(&levels, ls, li, &v_by[ls]);
        for d in ls + 1..=li {
            if v_by[d].is_empty() {
                continue;
            }
            let vf = prolong_field(&levels, d, li, &v_by[d]);
            for (a, b) in v.iter_mut().zip(&vf) {
                for k in 0..3 {
                    a[k] += b[k];
                }
            }
        }
        let mut b = integrate(li, &v);
        if !finer_part.is_empty() {
            let r = restrict(&levels[li], &levels[li + 1], &finer_part);
            for (a, x) in b.iter_mut().zip(&r) {
                *a += x;
            }
            finer_part = r;
        }
        if li > ls {
            // What level li's own field adds to the coarser levels.
            if !v_by[li].is_empty() {
                let e = integrate(li, &v_by[li]);
                if finer_part.is_empty() {
                    finer_part = e;
                } else {
                    for (a, x) in finer_part.iter_mut().zip(&e) {
                        *a += x;
                    }
                }
            }
        }
        rhs_by_level[li] = b;
    }
    for li in (0..ls).rev() {
        rhs_by_level[li] = restrict(&levels[li], &levels[li + 1], &rhs_by_level[li + 1]);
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
    // Fixed chunks summed in order: the same bits for any thread count.
    let parts: Vec<(f64, f64)> = samples
        .par_chunks(CHUNK)
        .map(|ch| {
            ch.iter().fold((0.0, 0.0), |a, s| {
                (a.0 + s.w, a.1 + s.w * point_value(&levels, top, &s.p))
            })
        })
        .collect();
    let (sw, swv) = parts.iter().fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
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
        let bins = &bins_by_level[dl];
        (0..l.coords.len())
            .into_par_iter()
            .map(|i| {
                let mut acc = 0.0;
                if i < l.n_active {
                    for_each_cell_sample(l, bins, &samples, i, |e, w, _| acc += w[e]);
                }
                acc
            })
            .collect()
    };
    // The density itself: a radial biweight kernel of radius
    // `DENSITY_RADIUS` cells of level `dl` (the spread of the grid's
    // splat-and-interpolate kernel, but shift- and rotation-invariant, so
    // its half-value contour at a straight edge of a sampled sheet is the
    // edge for any placement of the sheet in the grid). Normalised by its
    // median at (at most ~20 000, evenly strided) samples.
    let radius = DENSITY_RADIUS / levels[dl].res as f64;
    let kgrid = KernelGrid::new(&levels[dl], &bins_by_level[dl], &samples);
    let kd = |p: &[f64; 3]| kgrid.density(radius, p);
    let stride = samples.len().div_ceil(20_000).max(1);
    let mut ds: Vec<f64> = samples
        .par_iter()
        .step_by(stride)
        .map(|s| kd(&s.p))
        .collect();
    ds.sort_unstable_by(f64::total_cmp);
    let dens_median = ds[ds.len() / 2].max(f64::MIN_POSITIVE);
    timings.insert("iso_density".into(), t.elapsed().as_secs_f64());

    // Extraction.
    let t = Instant::now();
    // Blocks (cells of the first complete-to-sparse level) the density
    // reaches: extracted at full resolution; the rest of the closure per
    // block (see `extract`). Density is 0 outside, so trimming at any
    // threshold > 0 keeps exactly the same surface.
    let start_li = (dfull.max(d0) - d0) as usize;
    let rb = levels[start_li].res;
    let mut fine_blocks = Sparse::new(rb);
    if opts.coarse_closure {
        let l = &levels[dl];
        for (i, n) in l.coords[..l.n_active].iter().enumerate() {
            if dens_grid[i] <= 0.0 {
                continue;
            }
            // Cells within two of the node's hat support (cells n − 1 and
            // n of level dl): every point within `DENSITY_RADIUS` cells of
            // a sample lies in them.
            let range = |k: usize| -> (u32, u32) {
                let (a, b) = (n[k] as i64 - 2, n[k] as i64 + 1);
                let (a, b) = if l.d >= levels[start_li].d {
                    let sh = l.d - levels[start_li].d;
                    (a.max(0) >> sh, b >> sh)
                } else {
                    let sh = levels[start_li].d - l.d;
                    (a.max(0) << sh, b << sh)
                };
                (a as u32, (b as u32).min(rb - 1))
            };
            let (rx, ry, rz) = (range(0), range(1), range(2));
            for z in rz.0..=rz.1 {
                for y in ry.0..=ry.1 {
                    for x in rx.0..=rx.1 {
                        fine_blocks.set(x, y, z, 1);
                    }
                }
            }
        }
    }
    let fine = |b: [u32; 3]| -> bool {
        !opts.coarse_closure || fine_blocks.get(b[0] as i64, b[1] as i64, b[2] as i64) != NONE
    };
    let (verts, tris) = extract(&levels, start_li, iso, &fine);
    let res = levels[top].res as f64;
    let mut verts = verts;
    verts.par_sort_unstable_by(|a, b| a.0.cmp(&b.0));
    verts.dedup_by_key(|v| v.0);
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
    let td = Instant::now();
    let density: Vec<f64> = unit.par_iter().map(|p| kd(p) / dens_median).collect();
    timings.insert("vertex_density".into(), td.elapsed().as_secs_f64());
    drop(bins_by_level);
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
            splat_samples: per_level,
            noise: noise * size,
            dropped_triangles: dropped,
            timings,
        },
    })
}

/// A field given on the stored nodes of level `from` (zero beyond its
/// active nodes), prolongated exactly (trilinearly) to the stored nodes of
/// the finer or equal level `to`.
fn prolong_field(levels: &[Level], from: usize, to: usize, v: &[[f64; 3]]) -> Vec<[f64; 3]> {
    if from == to {
        return v.to_vec();
    }
    let lsl = &levels[from];
    let l = &levels[to];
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
            gather_trilinear(lsl, cc.map(|x| x as i64), &w, v)
        })
        .collect()
}

/// `Σ_e w[e] v[node e]` over the 8 corners of cell `c` of level `l`
/// (corner `e` at `c + bits(e)`), counting only active nodes and skipping
/// zero weights: the trilinear read-back of a field given on the active
/// nodes.
#[inline]
fn gather_trilinear<const N: usize>(
    l: &Level,
    c: [i64; 3],
    w: &[f64; 8],
    v: &[[f64; N]],
) -> [f64; N] {
    let mut acc = [0.0; N];
    for (e, &we) in w.iter().enumerate() {
        if we == 0.0 {
            continue;
        }
        let j = l.get(
            c[0] + bit(e, 0) as i64,
            c[1] + bit(e, 1) as i64,
            c[2] + bit(e, 2) as i64,
        );
        if (j as usize) < l.n_active {
            for k in 0..N {
                acc[k] += we * v[j as usize][k];
            }
        }
    }
    acc
}

/// Right-hand side on the active nodes of `fine` restricted exactly to the
/// active nodes of the next coarser level `coarse` (`B^c = Σ w B^f`).
fn restrict(coarse: &Level, fine: &Level, bf: &[f64]) -> Vec<f64> {
    (0..coarse.n_active)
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
        .collect()
}

/// Radius (in sample spacings, `√` of the median area weight) within which
/// the noise estimate takes its nearest samples.
const NOISE_RADIUS: f64 = 3.5;

/// Samples per quadric fit of the noise estimate (14 residual degrees of
/// freedom).
const NOISE_NEIGHBOURS: usize = 20;

/// At most about this many samples (evenly strided) estimate the noise.
const NOISE_SAMPLES: usize = 4000;

/// Noise σ of the samples (unit coordinates): the median over evenly
/// strided samples of `√(RSS / (m − 6))`, the residual of the
/// least-squares quadric `w = a u² + b uv + c v² + d u + e v + f` in the
/// PCA frame of the `m` = [`NOISE_NEIGHBOURS`] nearest samples within `r`
/// (binned at level `l`; samples with fewer are skipped). Smooth curvature is absorbed by the quadric, so on a
/// surface smooth at the scale `r` this is the noise along the normal.
fn noise_sigma(l: &Level, bins: &(Vec<u32>, Vec<u32>), samples: &[Sample], r: f64) -> f64 {
    use nalgebra::{Matrix3, Matrix6, Vector6};
    let (start, order) = bins;
    let stride = samples.len().div_ceil(NOISE_SAMPLES).max(1);
    let nk = NOISE_NEIGHBOURS;
    let mut sig: Vec<f64> = samples
        .par_iter()
        .step_by(stride)
        .filter_map(|s| {
            let p = &s.p;
            let mut cand: Vec<(f64, u32, [f64; 3])> = Vec::with_capacity(64);
            l.for_each_cell_near(p, r, |cn| {
                for &si in &order[start[cn] as usize..start[cn + 1] as usize] {
                    let q = &samples[si as usize].p;
                    let d: [f64; 3] = std::array::from_fn(|k| (q[k] - p[k]) / r);
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if d2 < 1.0 {
                        cand.push((d2, si, d));
                    }
                }
            });
            if cand.len() < nk {
                return None;
            }
            cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let nb: Vec<[f64; 3]> = cand[..nk].iter().map(|c| c.2).collect();
            let m = nk;
            let mut c = [0.0; 3];
            for d in &nb {
                for k in 0..3 {
                    c[k] += d[k] / m as f64;
                }
            }
            let mut cov: Matrix3<f64> = Matrix3::zeros();
            for d in &nb {
                for i in 0..3 {
                    for j in 0..3 {
                        cov[(i, j)] += (d[i] - c[i]) * (d[j] - c[j]);
                    }
                }
            }
            let eig = cov.symmetric_eigen();
            let mut ix = [0usize, 1, 2];
            ix.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
            let ax: [nalgebra::Vector3<f64>; 3] =
                std::array::from_fn(|k| eig.eigenvectors.column(ix[k]).into_owned());
            let local: Vec<[f64; 3]> = nb
                .iter()
                .map(|d| {
                    let v = nalgebra::Vector3::new(d[0] - c[0], d[1] - c[1], d[2] - c[2]);
                    [ax[0].dot(&v), ax[1].dot(&v), ax[2].dot(&v)]
                })
                .collect();
            let row =
                |q: &[f64; 3]| Vector6::new(q[0] * q[0], q[0] * q[1], q[1] * q[1], q[0], q[1], 1.0);
            let mut ata: Matrix6<f64> = Matrix6::zeros();
            let mut atb: Vector6<f64> = Vector6::zeros();
            for q in &local {
                let a = row(q);
                ata += a * a.transpose();
                atb += a * q[2];
            }
            let coef = ata.cholesky()?.solve(&atb);
            let rss: f64 = local
                .iter()
                .map(|q| (q[2] - row(q).dot(&coef)).powi(2))
                .sum();
            Some((rss / (m - 6) as f64).sqrt() * r)
        })
        .collect();
    if sig.is_empty() {
        return 0.0;
    }
    sig.sort_unstable_by(f64::total_cmp);
    sig[sig.len() / 2]
}

/// Radius of the density kernel in cells of the density level: the
/// biweight `(1 − r²/a²)²` with `a = √(8/3)` cells has, on a plane, the
/// per-axis variance `h²/3` of the trilinear splat followed by trilinear
/// interpolation.
const DENSITY_RADIUS: f64 = 1.632_993_161_855_452;

/// The samples binned at one level for the radial density kernel: their
/// positions copied in bin order (each cell's samples contiguous), so a
/// query streams through memory.
struct KernelGrid<'a> {
    l: &'a Level,
    start: &'a [u32],
    pos: Vec<[f64; 3]>,
}

impl<'a> KernelGrid<'a> {
    fn new(l: &'a Level, bins: &'a (Vec<u32>, Vec<u32>), samples: &[Sample]) -> Self {
        let pos = bins
            .1
            .par_iter()
            .map(|&si| samples[si as usize].p)
            .collect();
        KernelGrid {
            l,
            start: &bins.0,
            pos,
        }
    }

    /// Sample count around `p` weighted by the biweight kernel of radius
    /// `a` (unit coordinates). Cells and their samples are visited in a
    /// fixed order: the same bits for any thread count, and the same bits
    /// as the plain sum through the bins.
    fn density(&self, a: f64, p: &[f64; 3]) -> f64 {
        let a2 = a * a;
        let mut acc = 0.0;
        self.l.for_each_cell_near(p, a, |cn| {
            let range = self.start[cn] as usize..self.start[cn + 1] as usize;
            for q in &self.pos[range] {
                let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                // Branch-free: beyond the radius t = 0 adds +0 (the same
                // bits as skipping the sample).
                let t = (1.0 - d2 / a2).max(0.0);
                acc += t * t;
            }
        });
        acc
    }
}

type Verts = Vec<(u64, [f64; 3])>;

/// Keys of the fan centres of coarse blocks (above every edge key).
const CENTRE_KEY: u64 = 1 << 63;

/// Lattice id of a finest-level node.
#[inline]
fn node_id(n: [u64; 3], rn: u64) -> u64 {
    n[0] + rn * (n[1] + rn * n[2])
}

/// Iso-crossing on the finest-lattice edge from node `a` along the corner
/// offset `dir` (bits x, y, z; `a` is the edge's minimum end), with values
/// `fa` at `a` and `fb` at the other end. The one definition of a vertex
/// position, shared by every cube and block that uses the edge.
#[inline]
fn edge_point(a: [u64; 3], dir: usize, fa: f64, fb: f64, iso: f64) -> [f64; 3] {
    let t = ((iso - fa) / (fb - fa)).clamp(0.0, 1.0);
    std::array::from_fn(|k| a[k] as f64 + t * bit(dir, k) as f64)
}

/// Iso-surface extraction (see the module docs): the cells of level
/// `start_li` are blocks; in each, the cubes where `χ` crosses `iso` are
/// found top down. Blocks where `fine(block)` (the sampled surface) get
/// marching tetrahedra on every crossing finest-level cube; the other
/// blocks (the closure far from the samples) get their contour on the
/// block's boundary — on the finest lattice, exactly the segments the
/// neighbouring cubes make — closed by one fan per loop. Returns vertices
/// `(key, lattice position)` (edge keys may repeat: same key, same bits)
/// and triangles as keys.
fn extract(
    levels: &[Level],
    start_li: usize,
    iso: f64,
    fine: &(dyn Fn([u32; 3]) -> bool + Sync),
) -> (Verts, Vec<[u64; 3]>) {
    let top = levels.len() - 1;
    let dmax = levels[top].d;
    let rn = (1u64 << dmax) + 1;
    let r0 = levels[start_li].res;
    let parts: Vec<(Verts, Vec<[u64; 3]>)> = (0..r0 * r0 * r0)
        .into_par_iter()
        .map(|bi| {
            let c = [bi % r0, (bi / r0) % r0, bi / (r0 * r0)];
            let leaves = crossing_leaves(levels, start_li, c, iso);
            let mut verts = Vec::new();
            let mut tris = Vec::new();
            if leaves.is_empty() {
                return (verts, tris);
            }
            if start_li == top || fine(c) {
                for (li, lc) in leaves {
                    mt_leaf(levels, li, lc, rn, iso, &mut verts, &mut tris);
                }
            } else {
                let key = CENTRE_KEY | ((bi as u64) << 20);
                contour_block(
                    levels, start_li, c, &leaves, rn, iso, key, &mut verts, &mut tris,
                );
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

/// The cells inside block `c` of level `start_li` that are leaves (no finer
/// corrections) and whose corner values straddle `iso`, found top down.
fn crossing_leaves(
    levels: &[Level],
    start_li: usize,
    c: [u32; 3],
    iso: f64,
) -> Vec<(usize, [u32; 3])> {
    let top = levels.len() - 1;
    let mut out = Vec::new();
    let mut stack = vec![(start_li, c)];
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
}

/// Canonical node values of the finest lattice inside one block or leaf,
/// computed on first use.
struct LazyNodes<'a> {
    levels: &'a [Level],
    base: [u64; 3],
    s1: usize,
    vals: Vec<f64>,
}

impl<'a> LazyNodes<'a> {
    fn new(levels: &'a [Level], base: [u64; 3], s: usize) -> Self {
        LazyNodes {
            levels,
            base,
            s1: s + 1,
            vals: vec![f64::NAN; (s + 1).pow(3)],
        }
    }

    /// Value at local node `p` (`0..=s` per axis).
    #[inline]
    fn get(&mut self, p: [usize; 3]) -> f64 {
        let i = (p[2] * self.s1 + p[1]) * self.s1 + p[0];
        if self.vals[i].is_nan() {
            self.vals[i] = node_value(
                self.levels,
                self.levels.len() - 1,
                std::array::from_fn(|k| (self.base[k] + p[k] as u64) as i64),
            );
        }
        self.vals[i]
    }
}

/// Marching tetrahedra on every crossing finest-level cube of leaf cell `c`
/// of level `li` (owned vertices only: the edges from each cube's corner
/// 0). A leaf is trilinear in its corners, so is every sub-box, and a
/// trilinear function takes its extremes at the corners: sub-boxes whose
/// corners do not straddle `iso` are skipped without evaluating inside.
fn mt_leaf(
    levels: &[Level],
    li: usize,
    c: [u32; 3],
    rn: u64,
    iso: f64,
    verts: &mut Verts,
    tris: &mut Vec<[u64; 3]>,
) {
    let top = levels.len() - 1;
    let s = 1usize << (levels[top].d - levels[li].d);
    let base: [u64; 3] = std::array::from_fn(|k| c[k] as u64 * s as u64);
    let mut nodes = LazyNodes::new(levels, base, s);
    let mut stack = vec![([0usize; 3], s)];
    while let Some((o, sz)) = stack.pop() {
        let f: [f64; 8] =
            std::array::from_fn(|e| nodes.get(std::array::from_fn(|k| o[k] + sz * bit(e, k))));
        let lo = f.iter().filter(|&&v| v < iso).count();
        if lo == 0 || lo == 8 {
            continue;
        }
        if sz == 1 {
            let cell = std::array::from_fn(|k| base[k] + o[k] as u64);
            mt_cell(&f, cell, rn, iso, verts, tris);
        } else {
            let h = sz / 2;
            for e in 0..8 {
                stack.push((std::array::from_fn(|k| o[k] + h * bit(e, k)), h));
            }
        }
    }
}

/// Contour of `χ = iso` on the boundary of block `c` (level `li`) on the
/// finest lattice — each boundary square split along its minimum-to-maximum
/// diagonal, as the Freudenthal split of the cubes on either side does, so
/// the segments are exactly those of the neighbouring cubes' tetrahedra —
/// chained into loops, each closed by a fan around its vertex centroid
/// (keys `key_base + loop`). Faces are oriented with `χ` increasing
/// outward, as [`mt_cell`]'s. Only the faces of the crossing `leaves` are
/// visited, subdivided where their (bilinear) corners straddle `iso`.
#[allow(clippy::too_many_arguments)]
fn contour_block(
    levels: &[Level],
    li: usize,
    c: [u32; 3],
    leaves: &[(usize, [u32; 3])],
    rn: u64,
    iso: f64,
    key_base: u64,
    verts: &mut Verts,
    tris: &mut Vec<[u64; 3]>,
) {
    let top = levels.len() - 1;
    let dmax = levels[top].d;
    let s = 1usize << (dmax - levels[li].d);
    let base: [u64; 3] = std::array::from_fn(|k| c[k] as u64 * s as u64);
    let mut nodes = LazyNodes::new(levels, base, s);
    // Vertex on the edge between local nodes p and q (componentwise
    // ordered: an axis edge or a face diagonal).
    let vertex = |nodes: &mut LazyNodes, p: [usize; 3], q: [usize; 3]| -> (u64, [f64; 3]) {
        let (a, b) = if (0..3).all(|k| p[k] <= q[k]) {
            (p, q)
        } else {
            (q, p)
        };
        let dir = (0..3).map(|k| (b[k] - a[k]) << k).sum::<usize>();
        let ga: [u64; 3] = std::array::from_fn(|k| base[k] + a[k] as u64);
        let key = node_id(ga, rn) * 8 + dir as u64;
        let (fa, fb) = (nodes.get(a), nodes.get(b));
        (key, edge_point(ga, dir, fa, fb, iso))
    };
    // Oriented segments (from, to): seen from outside the block, with the
    // triangle counter-clockwise, a lone low corner A gives the segment
    // from edge (A, prev) to edge (A, next); a lone high corner the reverse.
    type End = (u64, [f64; 3]);
    let mut segs: Vec<(End, End)> = Vec::new();
    for &(lli, lc) in leaves {
        let ls = 1usize << (dmax - levels[lli].d);
        let lo: [usize; 3] = std::array::from_fn(|k| lc[k] as usize * ls - base[k] as usize);
        for k in 0..3 {
            let (u, w) = match k {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            };
            // e_u × e_w = +e_k except for k = 1.
            let sigma = if k == 1 { -1 } else { 1 };
            for side in [0, s] {
                let face = if side == 0 { lo[k] } else { lo[k] + ls };
                if face != side {
                    continue;
                }
                let ccw = sigma * if side == 0 { -1 } else { 1 } > 0;
                let node = |i: usize, j: usize| -> [usize; 3] {
                    let mut p = [0; 3];
                    p[k] = side;
                    p[u] = i;
                    p[w] = j;
                    p
                };
                let mut stack = vec![(lo[u], lo[w], ls)];
                while let Some((i, j, sz)) = stack.pop() {
                    let q = [
                        node(i, j),
                        node(i + sz, j),
                        node(i + sz, j + sz),
                        node(i, j + sz),
                    ];
                    let nl = q.iter().filter(|&&p| nodes.get(p) < iso).count();
                    if nl == 0 || nl == 4 {
                        continue;
                    }
                    if sz > 1 {
                        let h = sz / 2;
                        for (di, dj) in [(0, 0), (h, 0), (0, h), (h, h)] {
                            stack.push((i + di, j + dj, h));
                        }
                        continue;
                    }
                    for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                        let t = if ccw { t } else { [t[2], t[1], t[0]] };
                        let low: [bool; 3] = std::array::from_fn(|m| nodes.get(t[m]) < iso);
                        let nl = low.iter().filter(|&&x| x).count();
                        if nl == 0 || nl == 3 {
                            continue;
                        }
                        let lone = (0..3).find(|&m| low[m] == (nl == 1)).unwrap_or(0);
                        let (next, prev) = (t[(lone + 1) % 3], t[(lone + 2) % 3]);
                        let ep = vertex(&mut nodes, t[lone], prev);
                        let en = vertex(&mut nodes, t[lone], next);
                        segs.push(if nl == 1 { (ep, en) } else { (en, ep) });
                    }
                }
            }
        }
    }
    if segs.is_empty() {
        return;
    }
    // Chain into loops (every vertex starts one segment and ends one).
    let mut order: Vec<usize> = (0..segs.len()).collect();
    order.sort_unstable_by_key(|&i| segs[i].0 .0);
    let find = |key: u64| -> Option<usize> {
        order
            .binary_search_by_key(&key, |&i| segs[i].0 .0)
            .ok()
            .map(|p| order[p])
    };
    let mut used = vec![false; segs.len()];
    let mut n_loops = 0u64;
    for start in 0..segs.len() {
        if used[start] {
            continue;
        }
        let mut lp = Vec::new();
        let mut cur = start;
        while !used[cur] {
            used[cur] = true;
            lp.push(cur);
            match find(segs[cur].1 .0) {
                Some(nx) => cur = nx,
                None => break,
            }
        }
        let mut ctr = [0.0; 3];
        for &i in &lp {
            for k in 0..3 {
                ctr[k] += segs[i].0 .1[k];
            }
        }
        let ck = key_base + n_loops;
        n_loops += 1;
        verts.push((ck, ctr.map(|v| v / lp.len() as f64)));
        for &i in &lp {
            let (p, q) = (segs[i].0, segs[i].1);
            verts.push(p);
            verts.push(q);
            tris.push([ck, p.0, q.0]);
        }
    }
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
        node_id(
            [
                cell[0] + bit(c, 0) as u64,
                cell[1] + bit(c, 1) as u64,
                cell[2] + bit(c, 2) as u64,
            ],
            rn,
        )
    };
    // Owned vertices: edges from corner 0.
    for dir in 1..8usize {
        if inside[0] != inside[dir] {
            verts.push((
                node_id(0) * 8 + dir as u64,
                edge_point(cell, dir, f[0], f[dir], iso),
            ));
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

    /// Differential test of the vertex density against brute force: the
    /// binned kernel sum equals the biweight sum over every sample, at
    /// points on, near and away from the samples.
    #[test]
    fn kernel_density_equals_the_brute_force_sum() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let d = 6;
        let res = 1u32 << d;
        // A curved, noisy sheet in the middle of the box plus a clump.
        let mut samples: Vec<Sample> = (0..3000)
            .map(|i| {
                let (u, v) = (0.3 + 0.4 * rnd(), 0.3 + 0.4 * rnd());
                let z = if i % 10 == 0 {
                    0.6 + 0.01 * rnd()
                } else {
                    0.5 + 0.1 * (6.0 * u).sin() * v + 0.004 * (rnd() - 0.5)
                };
                Sample {
                    p: [u, v, z],
                    n: [0.0, 0.0, 1.0],
                    w: 1.0,
                    lvl: 0,
                }
            })
            .collect();
        samples.sort_by_key(|s| morton(cell_of(&s.p, res).0));
        let seeds: Vec<[u32; 3]> = samples.iter().map(|s| cell_of(&s.p, res).0).collect();
        let level = build_level(d, &dilate(res, &seeds), false);
        let bins = bin_samples(&level, &samples);
        let grid = KernelGrid::new(&level, &bins, &samples);
        let a = DENSITY_RADIUS / res as f64;
        let brute = |p: &[f64; 3]| -> f64 {
            samples
                .iter()
                .map(|s| {
                    let d2: f64 = (0..3).map(|k| (s.p[k] - p[k]).powi(2)).sum();
                    let t = (1.0 - d2 / (a * a)).max(0.0);
                    t * t
                })
                .sum()
        };
        let mut nonzero = 0;
        for i in 0..400 {
            let s = &samples[(i * 7) % samples.len()];
            // Offsets up to 2 kernel radii: inside, at and beyond the support.
            let off: [f64; 3] = std::array::from_fn(|_| (rnd() - 0.5) * 4.0 * a);
            let p: [f64; 3] =
                std::array::from_fn(|k| s.p[k] + if i % 4 == 0 { 0.0 } else { off[k] });
            let (got, want) = (grid.density(a, &p), brute(&p));
            assert!(
                (got - want).abs() <= 1e-12 * want.max(1.0),
                "at {p:?}: binned {got} vs brute force {want}"
            );
            if want > 0.0 {
                nonzero += 1;
            }
        }
        assert!(
            nonzero > 200,
            "too few points inside the support: {nonzero}"
        );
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

    /// Points on a spherical cap (an open, curved sheet), deterministic.
    fn cap(n: usize, r: f64) -> Vec<Point3<f64>> {
        fib_sphere(n, r)
            .into_iter()
            .filter(|p| p.z - 0.5 > 0.3 * r)
            .collect()
    }

    #[test]
    fn coarse_closure_is_watertight_and_trims_to_the_same_surface() {
        // A bowl (sphere without its top): the closure spans the wide
        // opening far from the samples; a wide box keeps it inside.
        let pts: Vec<Point3<f64>> = fib_sphere(20_000, 2.0)
            .into_iter()
            .filter(|p| p.z - 0.5 < 0.3 * 2.0)
            .collect();
        let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let run = |coarse: bool| {
            reconstruct(
                &oc,
                &PoissonOptions {
                    depth: 8,
                    scale: 2.0,
                    coarse_closure: coarse,
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let (c, f) = (run(true), run(false));
        let (tc, tf) = (topology(&c.mesh.faces), topology(&f.mesh.faces));
        assert!(tf.is_watertight(), "{tf:?}");
        assert!(tc.is_watertight(), "{tc:?}");
        assert_eq!(tc.euler, tf.euler, "{tc:?} vs {tf:?}");
        assert!(
            c.mesh.faces.len() < f.mesh.faces.len(),
            "coarse closure: {} faces vs {}",
            c.mesh.faces.len(),
            f.mesh.faces.len()
        );
        eprintln!(
            "faces coarse {} full {}",
            c.mesh.faces.len(),
            f.mesh.faces.len()
        );
        // Where the closure leaves the box: still manifold and oriented.
        let pm = reconstruct(&oc, &PoissonOptions::default()).unwrap();
        let t = topology(&pm.mesh.faces);
        assert_eq!(t.nonmanifold_edges + t.misoriented_edges, 0, "{t:?}");
        assert_eq!(c.density.len(), c.mesh.vertices.len());
        for t in [0.1, 0.5, 0.9] {
            let o = crate::mesh::trim::TrimOptions {
                threshold: t,
                ..Default::default()
            };
            let (_, rc) = crate::mesh::trim::trim(&c.mesh, &c.density, &o).unwrap();
            let (_, rf) = crate::mesh::trim::trim(&f.mesh, &f.density, &o).unwrap();
            assert!(
                (rc.area / rf.area - 1.0).abs() < 1e-9,
                "trim {t}: {} vs {}",
                rc.area,
                rf.area
            );
        }
    }

    #[test]
    fn bit_identical_with_one_and_two_threads() {
        let pts = cap(12_000, 2.0);
        let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| reconstruct(&oc, &PoissonOptions::default()).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.report.iso_value.to_bits(), b.report.iso_value.to_bits());
        assert_eq!(a.mesh.faces, b.mesh.faces);
        assert_eq!(a.mesh.vertices.positions, b.mesh.vertices.positions);
        assert_eq!(a.mesh.area().to_bits(), b.mesh.area().to_bits());
    }

    /// A square sheet 4 × 4 with ruffles of amplitude 0.12 and wavelength
    /// 0.5 across half of it (y > 0), flat elsewhere.
    fn ruffled(n: usize) -> Vec<Point3<f64>> {
        let mut st = 7u64;
        let mut next = || {
            st = st
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (st >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let (x, y) = (4.0 * next() - 2.0, 4.0 * next() - 2.0);
                let z = if y > 0.0 {
                    0.12 * (2.0 * std::f64::consts::PI * x / 0.5).sin() * (y / 0.5).min(1.0)
                } else {
                    0.0
                };
                Point3::new(x, y, z)
            })
            .collect()
    }

    #[test]
    fn incoherent_normals_are_splatted_finer_and_deterministic() {
        let pts = ruffled(20_000);
        let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let o = PoissonOptions {
            depth: 7,
            samples_per_node: 4.0,
            fine_coherence: 0.94,
            ..Default::default()
        };
        let run = |threads: usize, o: &PoissonOptions| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| reconstruct(&oc, o).unwrap())
        };
        let (a, b) = (run(1, &o), run(2, &o));
        let sp = &a.report.splat_samples;
        let first = sp.iter().position(|&c| c > 0).unwrap();
        let finer: usize = sp[first + 1..].iter().sum();
        // Some (the ruffled half), not all, samples go finer.
        assert!(
            finer > pts.len() / 10 && finer < pts.len() * 9 / 10,
            "splat levels {sp:?}"
        );
        assert_eq!(sp.iter().sum::<usize>(), pts.len());
        assert_eq!(a.mesh.faces, b.mesh.faces);
        assert_eq!(a.mesh.vertices.positions, b.mesh.vertices.positions);
        assert_eq!(a.density, b.density);
        // Finer splats follow the ruffles: the sheet's area within 1 of
        // the centre (inside the sampled square) grows toward the truth.
        let coarse = run(
            2,
            &PoissonOptions {
                fine_coherence: 0.0,
                ..o.clone()
            },
        );
        assert_eq!(
            coarse
                .report
                .splat_samples
                .iter()
                .filter(|&&c| c > 0)
                .count(),
            1
        );
        let inner = |m: &PoissonMesh| -> f64 {
            let vp = &m.mesh.vertices.positions;
            m.mesh
                .faces
                .iter()
                .filter(|f| {
                    let c = (vp[f[0] as usize].coords + vp[f[1] as usize].coords) * 0.5;
                    c.x.abs() < 1.0 && c.y > 0.6 && c.y < 1.6 && c.z.abs() < 0.5
                })
                .map(|f| {
                    let (p, q, r) = (vp[f[0] as usize], vp[f[1] as usize], vp[f[2] as usize]);
                    0.5 * (q - p).cross(&(r - p)).norm()
                })
                .sum()
        };
        // Truth of the ruffled strip |x| < 1, 0.6 < y < 1.6.
        let k = 2.0 * std::f64::consts::PI / 0.5;
        let steps = 20_000;
        let line: f64 = (0..steps)
            .map(|i| {
                let x = -1.0 + 2.0 * (i as f64 + 0.5) / steps as f64;
                (1.0 + (0.12 * k * (k * x).cos()).powi(2)).sqrt() * 2.0 / steps as f64
            })
            .sum();
        let truth = line * 1.0;
        let (ef, ec) = (inner(&a) / truth - 1.0, inner(&coarse) / truth - 1.0);
        assert!(ef.abs() < ec.abs(), "fine {ef:+.4} coarse {ec:+.4}");
    }

    #[test]
    fn noise_estimate_follows_the_noise_and_bounds_the_finer_splat() {
        // A gently curved sheet with gaussian noise σ along z (Box-Muller
        // from a fixed LCG): the estimate is within 20 % of σ, and with
        // noise the size of the spacing no sample goes finer.
        let sheet = |n: usize, sigma: f64| -> Vec<Point3<f64>> {
            let mut st = 11u64;
            let mut next = || {
                st = st
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((st >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            (0..n)
                .map(|_| {
                    let (x, y) = (4.0 * next() - 2.0, 4.0 * next() - 2.0);
                    let g =
                        (-2.0 * next().ln()).sqrt() * (2.0 * std::f64::consts::PI * next()).cos();
                    Point3::new(x, y, 0.1 * x * x + sigma * g)
                })
                .collect()
        };
        let spacing = 4.0 / (20_000f64).sqrt();
        for sigma in [0.3 * spacing, 1.5 * spacing] {
            let pts = sheet(20_000, sigma);
            let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
            let m = reconstruct(
                &oc,
                &PoissonOptions {
                    depth: 7,
                    fine_coherence: 0.999,
                    ..Default::default()
                },
            )
            .unwrap();
            // Noise above the spacing is underestimated (the 20 nearest
            // samples span little more than the noise): 0.64 at 1.5 s.
            let r = m.report.noise / sigma;
            let ok = if sigma < spacing { 0.8..1.2 } else { 0.5..1.2 };
            assert!(ok.contains(&r), "σ {sigma}: estimate {}", m.report.noise);
            let sp = &m.report.splat_samples;
            let first = sp.iter().position(|&c| c > 0).unwrap();
            let finer: usize = sp[first + 1..].iter().sum();
            if sigma > spacing {
                assert_eq!(finer, 0, "splat levels {sp:?}");
            }
        }
        // Without the bound the noisy sheet's normals do go finer.
        let pts = sheet(20_000, 1.5 * spacing);
        let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let m = reconstruct(
            &oc,
            &PoissonOptions {
                depth: 7,
                fine_coherence: 0.999,
                noise_cells: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let sp = &m.report.splat_samples;
        let first = sp.iter().position(|&c| c > 0).unwrap();
        assert!(sp[first + 1..].iter().sum::<usize>() > 0, "{sp:?}");
    }

    #[test]
    fn options_are_validated() {
        let bad = [
            PoissonOptions {
                fine_coherence: 1.5,
                ..Default::default()
            },
            PoissonOptions {
                noise_cells: -1.0,
                ..Default::default()
            },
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
