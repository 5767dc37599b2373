//! Trimming a Poisson surface to the sampled sheet (as PoissonRecon's
//! SurfaceTrimmer) and mesh topology checks.
//!
//! 1. **Density clip**: every triangle is cut along the line where the
//!    (linearly interpolated) vertex density equals the threshold; the part
//!    at or above it is kept (new vertices on cut edges are shared, so the
//!    result stays manifold).
//! 2. **Components**: vertex-connected pieces smaller than
//!    `min_component ×` the largest are removed (the closure's islands).
//! 3. **Holes**: in each remaining piece the longest boundary loop is the
//!    outline; every other loop is an interior hole and is filled (a fan
//!    around its centroid) when its length is at most `max_hole ×` the
//!    outline's — so gaps inside the leaf close, the outline never grows.

use std::collections::HashMap;

use nalgebra::Point3;

use crate::cloud::{Mesh, PointCloud, PropertyValues};
use crate::error::{Error, Result};
use crate::geometry::Pca;

/// Options of [`trim`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrimOptions {
    /// Relative density below which the surface is removed (`(0, 10)`;
    /// 1 = the median density at the samples). Default 0.5: for a sharp
    /// edge blurred by a symmetric kernel, half the interior density is
    /// where the samples end.
    pub threshold: f64,
    /// Pieces with less than this fraction of the largest piece's area are
    /// dropped (`[0, 1]`). Default 0.1.
    pub min_component: f64,
    /// Fill interior holes. Default true.
    pub fill_holes: bool,
    /// Largest hole to fill, as a fraction of its piece's outline length
    /// (`[0, 1]`). Default 0.5.
    pub max_hole: f64,
}

impl Default for TrimOptions {
    fn default() -> Self {
        TrimOptions {
            threshold: 0.5,
            min_component: 0.1,
            fill_holes: true,
            max_hole: 0.5,
        }
    }
}

impl TrimOptions {
    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if !(self.threshold.is_finite() && self.threshold > 0.0 && self.threshold < 10.0) {
            return Err(Error::option(
                "trim",
                format!(
                    "relative density threshold must be in (0, 10), got {}",
                    self.threshold
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.min_component) {
            return Err(Error::option(
                "min_component",
                format!("must be in [0, 1], got {}", self.min_component),
            ));
        }
        if !(0.0..=1.0).contains(&self.max_hole) {
            return Err(Error::option(
                "max_hole",
                format!("must be in [0, 1], got {}", self.max_hole),
            ));
        }
        Ok(())
    }
}

/// What [`trim`] did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TrimReport {
    /// Area before trimming.
    pub area_before: f64,
    /// Area after the density clip.
    pub area_clipped: f64,
    /// Pieces kept / dropped.
    pub components_kept: usize,
    /// Pieces dropped as too small.
    pub components_dropped: usize,
    /// Holes filled and their total area.
    pub holes_filled: usize,
    /// Area added by hole filling.
    pub hole_area: f64,
    /// Final area.
    pub area: f64,
}

fn tri_area(p: &[Point3<f64>], f: &[u32; 3]) -> f64 {
    let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
    0.5 * (b - a).cross(&(c - a)).norm()
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// Trims `mesh` with per-vertex relative `density` (see the module docs).
/// The result has no vertex properties but `density`.
pub fn trim(mesh: &Mesh, density: &[f64], opts: &TrimOptions) -> Result<(Mesh, TrimReport)> {
    opts.validate()?;
    let pos = &mesh.vertices.positions;
    if density.len() != pos.len() {
        return Err(Error::InvalidInput(format!(
            "trim: {} vertices but {} density values",
            pos.len(),
            density.len()
        )));
    }
    let thr = opts.threshold;
    let mut rep = TrimReport {
        area_before: mesh.area(),
        ..Default::default()
    };
    // 1. Clip.
    let mut vp: Vec<Point3<f64>> = pos.clone();
    let mut vd: Vec<f64> = density.to_vec();
    let mut cut: HashMap<(u32, u32), u32> = HashMap::new();
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(mesh.faces.len());
    for f in &mesh.faces {
        let keep: [bool; 3] = std::array::from_fn(|i| density[f[i] as usize] >= thr);
        let nk = keep.iter().filter(|&&k| k).count();
        if nk == 3 {
            faces.push(*f);
            continue;
        }
        if nk == 0 {
            continue;
        }
        let mut cut_vertex = |a: u32, b: u32| -> u32 {
            let key = (a.min(b), a.max(b));
            *cut.entry(key).or_insert_with(|| {
                let (da, db) = (density[key.0 as usize], density[key.1 as usize]);
                let t = ((thr - da) / (db - da)).clamp(0.0, 1.0);
                let (pa, pb) = (pos[key.0 as usize], pos[key.1 as usize]);
                vp.push(pa + (pb - pa) * t);
                vd.push(thr);
                (vp.len() - 1) as u32
            })
        };
        // Rotate so that the odd vertex is first.
        let odd = if nk == 1 {
            (0..3).find(|&i| keep[i]).unwrap_or(0)
        } else {
            (0..3).find(|&i| !keep[i]).unwrap_or(0)
        };
        let (a, b, c) = (f[odd], f[(odd + 1) % 3], f[(odd + 2) % 3]);
        let ab = cut_vertex(a, b);
        let ac = cut_vertex(a, c);
        if nk == 1 {
            faces.push([a, ab, ac]);
        } else {
            faces.push([ab, b, c]);
            faces.push([ab, c, ac]);
        }
    }
    rep.area_clipped = faces.iter().map(|f| tri_area(&vp, f)).sum();
    // 2. Components (vertex-connected).
    let nv = vp.len();
    let mut parent: Vec<u32> = (0..nv as u32).collect();
    for f in &faces {
        let r0 = find(&mut parent, f[0]);
        for &v in &f[1..] {
            let r = find(&mut parent, v);
            if r != r0 {
                parent[r as usize] = r0;
            }
        }
    }
    let mut comp_area: HashMap<u32, f64> = HashMap::new();
    let fr: Vec<u32> = faces.iter().map(|f| find(&mut parent, f[0])).collect();
    for (f, r) in faces.iter().zip(&fr) {
        *comp_area.entry(*r).or_default() += tri_area(&vp, f);
    }
    let largest = comp_area.values().copied().fold(0.0, f64::max);
    let keep_comp = |r: &u32| comp_area[r] >= opts.min_component * largest && comp_area[r] > 0.0;
    rep.components_kept = comp_area.keys().filter(|r| keep_comp(r)).count();
    rep.components_dropped = comp_area.len() - rep.components_kept;
    let mut kept: Vec<[u32; 3]> = Vec::with_capacity(faces.len());
    let mut kept_root: Vec<u32> = Vec::with_capacity(faces.len());
    for (f, r) in faces.iter().zip(&fr) {
        if keep_comp(r) {
            kept.push(*f);
            kept_root.push(*r);
        }
    }
    // 3. Holes.
    if opts.fill_holes && !kept.is_empty() {
        let loops = boundary_loops(&kept);
        // Loops per component root.
        let mut by_root: HashMap<u32, Vec<(Vec<u32>, f64)>> = HashMap::new();
        for lp in loops {
            let len: f64 = (0..lp.len())
                .map(|i| (vp[lp[i] as usize] - vp[lp[(i + 1) % lp.len()] as usize]).norm())
                .sum();
            let r = find(&mut parent, lp[0]);
            by_root.entry(r).or_default().push((lp, len));
        }
        let mut roots: Vec<u32> = by_root.keys().copied().collect();
        roots.sort_unstable();
        for r in roots {
            let ls = &by_root[&r];
            let outline = ls.iter().map(|l| l.1).fold(0.0, f64::max);
            let mut skipped_outline = false;
            for (lp, len) in ls {
                if !skipped_outline && *len == outline {
                    skipped_outline = true;
                    continue;
                }
                if *len > opts.max_hole * outline || lp.len() < 3 {
                    continue;
                }
                let c = lp.iter().fold(nalgebra::Vector3::zeros(), |a, &v| {
                    a + vp[v as usize].coords
                }) / lp.len() as f64;
                vp.push(Point3::from(c));
                vd.push(thr);
                let ci = (vp.len() - 1) as u32;
                let mut added = 0.0;
                for i in 0..lp.len() {
                    // Boundary edge a→b belongs to a face as a→b; the fill
                    // uses it reversed.
                    let (a, b) = (lp[i], lp[(i + 1) % lp.len()]);
                    let f = [b, a, ci];
                    added += tri_area(&vp, &f);
                    kept.push(f);
                }
                rep.holes_filled += 1;
                rep.hole_area += added;
            }
        }
    }
    // Compact vertices.
    let mut map = vec![u32::MAX; vp.len()];
    let mut np = Vec::new();
    let mut nd = Vec::new();
    for f in &mut kept {
        for v in f.iter_mut() {
            if map[*v as usize] == u32::MAX {
                map[*v as usize] = np.len() as u32;
                np.push(vp[*v as usize]);
                nd.push(vd[*v as usize]);
            }
            *v = map[*v as usize];
        }
    }
    let mut vc = PointCloud::from_positions(np);
    vc.set_property(
        "density",
        PropertyValues::F32(nd.iter().map(|&d| d as f32).collect()),
    );
    let out = Mesh {
        vertices: vc,
        faces: kept,
        face_properties: Vec::new(),
    };
    rep.area = out.area();
    Ok((out, rep))
}

/// Options of [`enclosed_density`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EnclosedOptions {
    /// Density threshold of the trim that follows.
    pub threshold: f64,
    /// Neighbourhood radius (model units): samples this close to a vertex
    /// decide whether it is enclosed. Should exceed the largest gap to fill.
    pub radius: f64,
    /// A vertex is enclosed when the directions to the samples within
    /// `radius`, in their tangent plane, leave no angular gap wider than this
    /// (radians, `(0, π)`): a point outside a convex outline sees a gap
    /// ≥ π, a point inside a notch bitten into it a gap < π.
    pub max_gap: f64,
    /// The surface normal at a vertex must make at most this angle with
    /// the samples' plane normal (`|cos|` ≥ `min_cos`, `[0, 1]`): the
    /// surface across a gap continues the sheet, the closure folds away.
    pub min_cos: f64,
    /// Samples closer than this to the vertex are ignored in the gap test
    /// (model units; a few noise σ): noise scatters samples beyond the
    /// outline, and those must not enclose the surface just outside it.
    pub min_distance: f64,
}

/// Per-vertex density for [`trim`] with the low-density vertices that lie
/// *inside the sampled outline* raised to `2 × threshold`, so the clip keeps
/// them: gaps in the samples that the surrounding samples enclose
/// (occlusion holes, including bites into the margin) are kept as surface,
/// the surface beyond the outline is not. A vertex is tested only when it is
/// reached from the dense surface through enclosed vertices (breadth-first
/// over mesh edges) and its surface normal lies within `acos(min_cos)` of
/// the samples' plane normal, so the closure, which folds away from the
/// sheet at the outline, is never entered.
/// Enclosed = the directions from the vertex to the samples within
/// `radius` (decimated to one per cell of `radius / 8`; those closer than
/// `min_distance` ignored), projected on the
/// samples' tangent plane (their PCA plane within `radius / 2`), leave no angular
/// gap wider than `max_gap`. Returns `density` unchanged when there are no
/// samples or nothing is enclosed.
pub fn enclosed_density(
    mesh: &Mesh,
    density: &[f64],
    samples: &[Point3<f64>],
    opts: &EnclosedOptions,
) -> Vec<f64> {
    let pos = &mesh.vertices.positions;
    let mut out = density.to_vec();
    let (thr, r) = (opts.threshold, opts.radius);
    if density.len() != pos.len()
        || samples.is_empty()
        || !(r.is_finite() && r > 0.0)
        || !(opts.max_gap > 0.0 && opts.max_gap < std::f64::consts::PI)
    {
        return out;
    }
    // Decimated samples: the first of each cell of r / 8.
    let cell = r / 8.0;
    let mut seen: std::collections::HashSet<[i64; 3]> = Default::default();
    let dec: Vec<Point3<f64>> = samples
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .filter(|p| seen.insert(std::array::from_fn(|i| (p[i] / cell).floor() as i64)))
        .copied()
        .collect();
    if dec.len() < 3 {
        return out;
    }
    let index = crate::spatial::SpatialIndex::new(&dec);
    // Vertex adjacency (CSR).
    let nv = pos.len();
    let mut deg = vec![0u32; nv + 1];
    let mut normal = vec![nalgebra::Vector3::zeros(); nv];
    for f in &mesh.faces {
        if f.iter().any(|&v| v as usize >= nv) {
            return out;
        }
        let (a, b, c) = (pos[f[0] as usize], pos[f[1] as usize], pos[f[2] as usize]);
        let n = (b - a).cross(&(c - a));
        for &v in f {
            deg[v as usize + 1] += 2;
            normal[v as usize] += n;
        }
    }
    for i in 0..nv {
        deg[i + 1] += deg[i];
    }
    let mut adj = vec![0u32; deg[nv] as usize];
    let mut fill = deg.clone();
    for f in &mesh.faces {
        for i in 0..3 {
            let v = f[i] as usize;
            for j in [1, 2] {
                adj[fill[v] as usize] = f[(i + j) % 3];
                fill[v] += 1;
            }
        }
    }
    let min_d2 = opts.min_distance.max(0.0).powi(2);
    let mut near: Vec<Point3<f64>> = Vec::new();
    let mut angles: Vec<f64> = Vec::new();
    let mut enclosed = |v: usize| -> bool {
        let p = pos[v];
        near.clear();
        index.for_each_within(&p, r, |nb| near.push(dec[nb.index]));
        // Tangent plane of the samples (not of the mesh, which bends away
        // beyond the outline): their PCA plane within r / 2.
        let Some(pca) = Pca::fit(near.iter().filter(|q| (*q - p).norm() <= 0.5 * r)) else {
            return false;
        };
        let [e1, e2, e3] = pca.axes;
        // The surface must run along the sheet (the closure beyond the
        // outline folds away from it).
        let Some(n) = normal[v].try_normalize(1e-300) else {
            return false;
        };
        if pca.variances[1] <= 0.0 || n.dot(&e3).abs() < opts.min_cos {
            return false;
        }
        angles.clear();
        for q in &near {
            let d = q - p;
            if d.norm_squared() < min_d2 {
                continue;
            }
            let (x, y) = (d.dot(&e1), d.dot(&e2));
            if x * x + y * y > 1e-24 * r * r {
                angles.push(y.atan2(x));
            }
        }
        if angles.len() < 3 {
            return false;
        }
        angles.sort_unstable_by(f64::total_cmp);
        let wrap = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
        let gap = angles.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max);
        gap < opts.max_gap
    };
    let mut visited: Vec<bool> = density.iter().map(|&d| d >= thr).collect();
    let mut queue: std::collections::VecDeque<u32> =
        (0..nv as u32).filter(|&v| visited[v as usize]).collect();
    while let Some(v) = queue.pop_front() {
        for &u in &adj[deg[v as usize] as usize..deg[v as usize + 1] as usize] {
            let u = u as usize;
            if visited[u] {
                continue;
            }
            visited[u] = true;
            if enclosed(u) {
                out[u] = 2.0 * thr;
                queue.push_back(u as u32);
            }
        }
    }
    out
}

/// Boundary loops: directed edges `a→b` of faces whose reverse is in no
/// face, chained head to tail. Each loop lists its vertices in the order of
/// the faces' winding.
pub fn boundary_loops(faces: &[[u32; 3]]) -> Vec<Vec<u32>> {
    let mut dir: HashMap<(u32, u32), u32> = HashMap::with_capacity(faces.len() * 3);
    for f in faces {
        for i in 0..3 {
            *dir.entry((f[i], f[(i + 1) % 3])).or_default() += 1;
        }
    }
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    let mut bedges: Vec<(u32, u32)> = dir
        .keys()
        .filter(|(a, b)| !dir.contains_key(&(*b, *a)))
        .copied()
        .collect();
    bedges.sort_unstable();
    for &(a, b) in &bedges {
        next.entry(a).or_default().push(b);
    }
    let mut used: HashMap<(u32, u32), bool> = HashMap::new();
    let mut loops = Vec::new();
    for &(a0, b0) in &bedges {
        if used.contains_key(&(a0, b0)) {
            continue;
        }
        let mut lp = vec![a0];
        used.insert((a0, b0), true);
        let mut cur = b0;
        let mut guard = 0usize;
        while cur != a0 && guard <= bedges.len() {
            guard += 1;
            lp.push(cur);
            let nx = next
                .get(&cur)
                .and_then(|v| v.iter().find(|&&n| !used.contains_key(&(cur, n))).copied());
            match nx {
                Some(n) => {
                    used.insert((cur, n), true);
                    cur = n;
                }
                None => break,
            }
        }
        if cur == a0 && lp.len() >= 3 {
            loops.push(lp);
        }
    }
    loops
}

/// Topology of a triangle mesh (see [`topology`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Topology {
    /// Vertices referenced by faces.
    pub vertices: usize,
    /// Undirected edges.
    pub edges: usize,
    /// Faces.
    pub faces: usize,
    /// Edges in exactly one face.
    pub boundary_edges: usize,
    /// Edges in more than two faces.
    pub nonmanifold_edges: usize,
    /// Edges used twice in the same direction (inconsistent orientation).
    pub misoriented_edges: usize,
    /// Faces with a repeated vertex index.
    pub degenerate_faces: usize,
    /// `V − E + F`.
    pub euler: i64,
}

impl Topology {
    /// Closed, edge-manifold and consistently oriented.
    pub fn is_watertight(&self) -> bool {
        self.boundary_edges == 0
            && self.nonmanifold_edges == 0
            && self.misoriented_edges == 0
            && self.degenerate_faces == 0
            && self.faces > 0
    }
}

/// Counts edges by use (see [`Topology`]).
pub fn topology(faces: &[[u32; 3]]) -> Topology {
    let mut und: HashMap<(u32, u32), (u32, u32)> = HashMap::with_capacity(faces.len() * 2);
    let mut verts = std::collections::HashSet::new();
    let mut degenerate = 0;
    for f in faces {
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            degenerate += 1;
        }
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            verts.insert(a);
            let e = und.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
    }
    let mut t = Topology {
        vertices: verts.len(),
        edges: und.len(),
        faces: faces.len(),
        boundary_edges: 0,
        nonmanifold_edges: 0,
        misoriented_edges: 0,
        degenerate_faces: degenerate,
        euler: 0,
    };
    for (fw, bw) in und.values() {
        match fw + bw {
            1 => t.boundary_edges += 1,
            2 if *fw != 1 => t.misoriented_edges += 1,
            2 => {}
            _ => t.nonmanifold_edges += 1,
        }
    }
    t.euler = t.vertices as i64 - t.edges as i64 + t.faces as i64;
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: u32) -> Mesh {
        let mut p = Vec::new();
        for y in 0..=n {
            for x in 0..=n {
                p.push(Point3::new(x as f64, y as f64, 0.0));
            }
        }
        let id = |x: u32, y: u32| y * (n + 1) + x;
        let mut f = Vec::new();
        for y in 0..n {
            for x in 0..n {
                f.push([id(x, y), id(x + 1, y), id(x + 1, y + 1)]);
                f.push([id(x, y), id(x + 1, y + 1), id(x, y + 1)]);
            }
        }
        Mesh {
            vertices: PointCloud::from_positions(p),
            faces: f,
            face_properties: vec![],
        }
    }

    #[test]
    fn clip_keeps_the_dense_half_exactly() {
        let m = grid(10);
        // density = x / 5: threshold 1 at x = 5 → area 50 of 100.
        let d: Vec<f64> = m.vertices.positions.iter().map(|p| p.x / 5.0).collect();
        let o = TrimOptions {
            threshold: 1.0,
            ..Default::default()
        };
        let (t, r) = trim(&m, &d, &o).unwrap();
        assert!((r.area - 50.0).abs() < 1e-9, "{}", r.area);
        let topo = topology(&t.faces);
        assert_eq!(topo.nonmanifold_edges + topo.misoriented_edges, 0);
        assert_eq!(topo.euler, 1);
    }

    #[test]
    fn interior_hole_is_filled_outline_kept() {
        let m = grid(10);
        // Low density in a small square hole in the middle.
        let d: Vec<f64> = m
            .vertices
            .positions
            .iter()
            .map(|p| {
                if (p.x - 5.0).abs() < 1.5 && (p.y - 5.0).abs() < 1.5 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let o = TrimOptions::default();
        let (_, no_fill) = trim(
            &m,
            &d,
            &TrimOptions {
                fill_holes: false,
                ..o.clone()
            },
        )
        .unwrap();
        assert!(no_fill.area < 99.0);
        let (t, r) = trim(&m, &d, &o).unwrap();
        assert_eq!(r.holes_filled, 1);
        assert!((r.area - 100.0).abs() < 0.5, "{}", r.area);
        let topo = topology(&t.faces);
        assert_eq!(topo.misoriented_edges, 0);
        assert_eq!(topo.euler, 1, "a disc again");
        assert_eq!(boundary_loops(&t.faces).len(), 1);
    }

    #[test]
    fn small_islands_dropped() {
        let mut m = grid(10);
        let base = m.vertices.positions.len() as u32;
        m.vertices.positions.extend([
            Point3::new(20.0, 0.0, 0.0),
            Point3::new(21.0, 0.0, 0.0),
            Point3::new(20.0, 1.0, 0.0),
        ]);
        m.faces.push([base, base + 1, base + 2]);
        let d = vec![1.0; m.vertices.positions.len()];
        let (_, r) = trim(&m, &d, &TrimOptions::default()).unwrap();
        assert_eq!(r.components_dropped, 1);
        assert!((r.area - 100.0).abs() < 1e-9);
    }

    /// A 20 × 20 sheet in a 30 × 30 grid, optionally with a half-disc
    /// (radius 5) bitten out of its top edge: per-vertex density (1 on the
    /// sampled sheet, 0 elsewhere) and the samples (0.5 lattice).
    fn bitten_sheet(bite: bool) -> (Mesh, Vec<f64>, Vec<Point3<f64>>) {
        let m = grid(30);
        let inside = |x: f64, y: f64| {
            (5.0..=25.0).contains(&x)
                && (5.0..=25.0).contains(&y)
                && !(bite && (x - 15.0).powi(2) + (y - 25.0).powi(2) < 25.0)
        };
        let d = m
            .vertices
            .positions
            .iter()
            .map(|p| if inside(p.x, p.y) { 1.0 } else { 0.0 })
            .collect();
        let mut s = Vec::new();
        for i in 0..=60 {
            for j in 0..=60 {
                let (x, y) = (i as f64 * 0.5, j as f64 * 0.5);
                if inside(x, y) {
                    s.push(Point3::new(x, y, 0.0));
                }
            }
        }
        (m, d, s)
    }

    #[test]
    fn enclosed_density_fills_a_bite_not_beyond_the_outline() {
        let o = EnclosedOptions {
            threshold: 0.5,
            radius: (400.0 / std::f64::consts::PI).sqrt(),
            max_gap: 150f64.to_radians(),
            min_cos: 30f64.to_radians().cos(),
            min_distance: 1.0,
        };
        let t = TrimOptions::default();
        // Convex outline: nothing beyond it is kept.
        let (m, d, s) = bitten_sheet(false);
        let full = trim(&m, &d, &t).unwrap().1.area;
        let e = enclosed_density(&m, &d, &s, &o);
        assert_eq!(e, d, "no vertex outside a convex outline is enclosed");
        // Bite into the margin (half disc centred on the edge, 39 — the
        // shallowest kind): 16 of it kept again; the band at its mouth,
        // where the gap is near 180°, stays open.
        let (m, d, s) = bitten_sheet(true);
        let bitten = trim(&m, &d, &t).unwrap().1.area;
        assert!(full - bitten > 30.0, "{full} {bitten}");
        let e = enclosed_density(&m, &d, &s, &o);
        let (tm, r) = trim(&m, &e, &t).unwrap();
        assert!(
            r.area - bitten > 0.3 * (full - bitten),
            "{full} {bitten} {}",
            r.area
        );
        assert!(r.area <= full + 1e-9, "{full} {}", r.area);
        let topo = topology(&tm.faces);
        assert_eq!(topo.nonmanifold_edges + topo.misoriented_edges, 0);
        // Bad input: no samples, NaN samples, mismatched lengths.
        assert_eq!(enclosed_density(&m, &d, &[], &o), d);
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 10];
        assert_eq!(enclosed_density(&m, &d, &nan, &o), d);
        assert_eq!(enclosed_density(&m, &d[1..], &s, &o), d[1..].to_vec());
    }

    #[test]
    fn tetrahedron_topology() {
        let f = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
        let t = topology(&f);
        assert!(t.is_watertight());
        assert_eq!(t.euler, 2);
        let mut g = f.clone();
        g[0] = [0, 1, 2];
        assert!(!topology(&g).is_watertight());
        assert!(trim(&grid(2), &[1.0], &TrimOptions::default()).is_err());
    }
}
