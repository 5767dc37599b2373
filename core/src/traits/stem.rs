//! The stem centreline and leaf attachments.
//!
//! Stem points (stem, stem apex, petioles) are linked in a kNN graph;
//! geodesic distance from the lowest points (the stem base) cuts them into
//! slices 3 spacings thick, and each slice into connected pieces. The main
//! stem is the heaviest path of linked pieces upward from a bottom piece
//! (petioles, and leaf bases labelled stem, are thinner or shorter than the
//! stem above them and branch off as separate pieces that end soon; a
//! sparse stem's slice may fall apart into arcs smaller than a petiole's
//! piece). Robust ring centres of the main
//! pieces, averaged over about a stem diameter, form the centreline; its
//! base is placed at the bottom cut of the tube (with the sampling-gap
//! correction). A leaf attaches where its base touches the main stem
//! (sessile blades) or where its petiole, followed back through the slice
//! pieces and extrapolated along its initial direction, meets the
//! centreline. Cross-sections of the tube along the centreline, fitted
//! with hollow circles ([`super::tube`]), give the stem's base diameter.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::graph::{geodesic, Graph, NONE};
use super::leaf::{fit_spline, Polyline};
use super::stats::{expected_gap, median};
use super::TraitsOptions;
use crate::spatial::SpatialIndex;

#[derive(Debug, Clone)]
struct Comp {
    count: u32,
    sum: Vector3<f64>,
    pred: u32,
}

/// The measured stem.
#[derive(Debug, Clone)]
pub(crate) struct StemModel {
    /// Stem base (bottom of the centreline).
    pub base: Point3<f64>,
    /// Median point spacing of the stem points.
    pub spacing: f64,
    /// Slice thickness (geodesic distance).
    pub slice: f64,
    line: Polyline,
    comp_of: Vec<u32>,
    comps: Vec<Comp>,
    on_main: Vec<bool>,
    radius: f64,
    up: Vector3<f64>,
    /// Cross-sections of the stem tube along the centreline: arc length
    /// and hollow-circle radius ([`StemModel::sections`]).
    sections: Vec<(f64, f64)>,
}

fn find(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        let g = p[p[x as usize] as usize];
        p[x as usize] = g;
        x = g;
    }
    x
}

impl StemModel {
    /// Builds the centreline; `None` for fewer than 20 stem points or a
    /// degenerate stem.
    pub fn build(
        pts: &[Point3<f64>],
        index: Option<&SpatialIndex>,
        up: &Vector3<f64>,
        opts: &TraitsOptions,
    ) -> Option<StemModel> {
        let n = pts.len();
        let index = index?;
        if n < 20 {
            return None;
        }
        let h = index.spacing_stats().median;
        if !(h > 0.0 && h.is_finite()) {
            return None;
        }
        let graph = Graph::knn(index, opts.neighbors);
        let hgt: Vec<f64> = pts.iter().map(|p| p.coords.dot(up)).collect();
        // The base band starts at the SOURCE_RANK-th lowest point, not the
        // lowest (measured: the lowest of a young lettuce's stem points sat
        // 4σ below the stem's end): a lone point carried down by noise would otherwise be the
        // only source, and the geodesic slices of a short, thick stem are
        // then arcs spreading from one side of it, not rings.
        let hmin = {
            let mut hs = hgt.clone();
            let k = SOURCE_RANK.min(n) - 1;
            *hs.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1
        };
        let sources: Vec<usize> = (0..n).filter(|&i| hgt[i] <= hmin + 2.0 * h).collect();
        let geo = geodesic(pts, &graph, &sources, 64);
        let dz = 3.0 * h;
        let sl: Vec<u32> = geo
            .dist
            .iter()
            .map(|&d| if d.is_finite() { (d / dz) as u32 } else { NONE })
            .collect();
        // Pieces of each slice (union–find over intra-slice edges).
        let mut parent: Vec<u32> = (0..n as u32).collect();
        for i in 0..n {
            if sl[i] == NONE {
                continue;
            }
            for (j, _) in graph.edges(i) {
                if sl[j] == sl[i] {
                    let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
                    if a != b {
                        parent[a.max(b) as usize] = a.min(b);
                    }
                }
            }
        }
        let mut comp_of = vec![NONE; n];
        let mut root_comp: HashMap<u32, u32> = HashMap::new();
        let mut comps: Vec<Comp> = Vec::new();
        let mut comp_slice: Vec<u32> = Vec::new();
        for i in 0..n {
            if sl[i] == NONE {
                continue;
            }
            let r = find(&mut parent, i as u32);
            let c = *root_comp.entry(r).or_insert_with(|| {
                comps.push(Comp {
                    count: 0,
                    sum: Vector3::zeros(),
                    pred: NONE,
                });
                comp_slice.push(sl[i]);
                comps.len() as u32 - 1
            });
            comp_of[i] = c;
            comps[c as usize].count += 1;
            comps[c as usize].sum += pts[i].coords;
        }
        // Links between pieces of consecutive slices.
        let mut links: HashMap<(u32, u32), u32> = HashMap::new();
        for i in 0..n {
            if sl[i] == NONE {
                continue;
            }
            for (j, _) in graph.edges(i) {
                if sl[j] != NONE && sl[j] == sl[i] + 1 {
                    *links.entry((comp_of[i], comp_of[j])).or_insert(0) += 1;
                }
            }
        }
        let mut best_pred: Vec<(u32, u32)> = vec![(0, NONE); comps.len()];
        let mut succ: Vec<Vec<u32>> = vec![Vec::new(); comps.len()];
        let mut link_list: Vec<((u32, u32), u32)> = links.into_iter().collect();
        link_list.sort_unstable();
        for ((a, b), c) in link_list {
            if c > best_pred[b as usize].0 {
                best_pred[b as usize] = (c, a);
            }
            succ[a as usize].push(b);
        }
        for (c, bp) in comps.iter_mut().zip(&best_pred) {
            c.pred = bp.1;
        }
        // Main stem: the heaviest path of linked pieces from a bottom piece.
        let counts: Vec<u32> = comps.iter().map(|c| c.count).collect();
        let mut chain = heaviest_chain(&comp_slice, &counts, &succ)?;
        let mut on_main = vec![false; comps.len()];
        for &c in &chain {
            on_main[c] = true;
        }
        // Points of the main pieces.
        let mut chain_pos = vec![usize::MAX; comps.len()];
        for (k, &c) in chain.iter().enumerate() {
            chain_pos[c] = k;
        }
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); chain.len()];
        for i in 0..n {
            if comp_of[i] != NONE {
                let k = chain_pos[comp_of[i] as usize];
                if k != usize::MAX {
                    members[k].push(i);
                }
            }
        }
        // Robust ring centres and radii.
        let mut centres = Vec::with_capacity(chain.len());
        let mut radii = Vec::new();
        for m in &members {
            let c0 = m.iter().fold(Vector3::zeros(), |a, &i| a + pts[i].coords) / m.len() as f64;
            let d: Vec<f64> = m.iter().map(|&i| (pts[i].coords - c0).norm()).collect();
            let r = median(&d).unwrap_or(0.0);
            let keep: Vec<usize> = m
                .iter()
                .zip(&d)
                .filter(|(_, &di)| di <= 1.6 * r + h)
                .map(|(&i, _)| i)
                .collect();
            let c = if keep.is_empty() {
                c0
            } else {
                keep.iter()
                    .fold(Vector3::zeros(), |a, &i| a + pts[i].coords)
                    / keep.len() as f64
            };
            let c = if opts.stem_ring_fit {
                ring_centre(pts, &keep, &c, up, 5.0 * (r + h)).unwrap_or(c)
            } else {
                c
            };
            centres.push(c);
            radii.push(r);
        }
        // A petiole that continues the main chain above the top node (the
        // stem's apex stub is short, so past it the top leaf's petiole is
        // the only piece left to follow) is a thin tail: cut it off, so
        // that leaf attaches at its node through the petiole.
        let counts: Vec<f64> = members.iter().map(|m| m.len() as f64).collect();
        if let Some(k) = thin_tail(&counts) {
            for &c in &chain[k..] {
                on_main[c] = false;
            }
            chain.truncate(k);
            members.truncate(k);
            centres.truncate(k);
            radii.truncate(k);
        }
        let radius = median(&radii).unwrap_or(0.0);
        // Average over about a stem diameter.
        let group = (((2.0 * radius).max(6.0 * h) / dz).ceil() as usize).max(1);
        let mut verts: Vec<Point3<f64>> = Vec::new();
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (gi, ch) in centres.chunks(group).enumerate() {
            let v = ch.iter().fold(Vector3::zeros(), |a, c| a + c) / ch.len() as f64;
            verts.push(Point3::from(v));
            groups.push(
                members[gi * group..(gi * group + ch.len())]
                    .iter()
                    .flatten()
                    .copied()
                    .collect(),
            );
        }
        if verts.len() < 2 {
            // A very short stem: one vertical segment through the points.
            let v = verts.first().copied()?;
            let lo = hgt.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = hgt.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let vh = v.coords.dot(up);
            verts = vec![v + up * (lo - vh), v + up * (hi - vh)];
            groups = vec![Vec::new(), Vec::new()];
        }
        let nv = verts.len();
        let t0 = (verts[1] - verts[0]).normalize();
        let tl = (verts[nv - 1] - verts[nv - 2]).normalize();
        let axial = |g: &Vec<usize>, v: &Point3<f64>, t: &Vector3<f64>| -> (f64, f64, f64) {
            let a: Vec<f64> = g.iter().map(|&i| (pts[i] - v).dot(t)).collect();
            let lo = a.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo, hi, a.len() as f64)
        };
        let mut base = verts[0];
        if !groups[0].is_empty() {
            let (lo, hi, cnt) = axial(&groups[0], &verts[0], &t0);
            let mut end = lo;
            if opts.end_correction && hi > lo {
                let radial: Vec<f64> = groups[0]
                    .iter()
                    .map(|&i| {
                        let d = pts[i] - verts[0];
                        (d - t0 * d.dot(&t0)).norm()
                    })
                    .collect();
                let rm = median(&radial).unwrap_or(0.0);
                let sig = (radial.iter().map(|r| (r - rm).powi(2)).sum::<f64>()
                    / radial.len() as f64)
                    .sqrt();
                let mut a: Vec<f64> = groups[0]
                    .iter()
                    .map(|&i| (pts[i] - verts[0]).dot(&t0))
                    .collect();
                a.sort_unstable_by(|x, y| x.total_cmp(y));
                end = low_edge(&a, cnt / (hi - lo), sig);
            }
            base = verts[0] + t0 * end;
        }
        let mut top = verts[nv - 1];
        if !groups[nv - 1].is_empty() {
            let (_, hi, _) = axial(&groups[nv - 1], &verts[nv - 1], &tl);
            top = verts[nv - 1] + tl * hi.max(0.0);
        }
        let mut line_v = vec![base];
        line_v.extend(verts);
        line_v.push(top);
        let raw = Polyline::new(line_v)?;
        let line = smooth_centreline(&raw, radius, h).unwrap_or(raw);
        let mut model = StemModel {
            base,
            spacing: h,
            slice: dz,
            line,
            comp_of,
            comps,
            on_main,
            radius,
            up: *up,
            sections: Vec::new(),
        };
        model.sections = model.sections(pts);
        Some(model)
    }

    /// Stem diameter at the base: the sections' radii fitted by a straight
    /// line along the lower half of the centreline (least squares; a stem
    /// tapers), evaluated at the base, doubled. `None` without two sound
    /// sections there.
    pub fn base_diameter(&self) -> Option<f64> {
        let half = 0.5 * self.line.length();
        let low: Vec<(f64, f64)> = self
            .sections
            .iter()
            .copied()
            .filter(|x| x.0 <= half)
            .collect();
        if low.len() < 2 {
            return None;
        }
        let n = low.len() as f64;
        let ms = low.iter().map(|x| x.0).sum::<f64>() / n;
        let mr = low.iter().map(|x| x.1).sum::<f64>() / n;
        let sxx = low.iter().map(|x| (x.0 - ms).powi(2)).sum::<f64>();
        let sxy = low.iter().map(|x| (x.0 - ms) * (x.1 - mr)).sum::<f64>();
        let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
        let r0 = mr - slope * ms;
        // A fit thrown by one odd section: the median radius instead.
        let rs: Vec<f64> = low.iter().map(|x| x.1).collect();
        let med = median(&rs)?;
        let r0 = if r0 > 0.5 * med && r0 < 2.0 * med {
            r0
        } else {
            med
        };
        (r0 > 0.0 && r0.is_finite()).then_some(2.0 * r0)
    }

    /// The stem tube's cross-sections: slabs about a radius thick across
    /// the centreline, each fitted with its hollow circle
    /// ([`super::tube`]: the stem's surface points on it, petioles and leaf
    /// bases outside). A section is kept when its circle lies within the
    /// search bounds and its points cover at least 4 of 12 sectors
    /// round it. Returns (arc length of the slab's middle, radius).
    fn sections(&self, pts: &[Point3<f64>]) -> Vec<(f64, f64)> {
        let (h, r0) = (self.spacing, self.radius);
        let len = self.line.length();
        if !(r0 > 0.0 && r0.is_finite() && len > 0.0) {
            return Vec::new();
        }
        let w = r0.max(4.0 * h);
        let ns = ((len / w).floor() as usize).min(10_000);
        if ns == 0 {
            return Vec::new();
        }
        // Slab of each point: its nearest of samples an eighth of a slab
        // apart along the centreline (an exact projection per point cost
        // more than the fits).
        let per = 8 * ns;
        let samples: Vec<Point3<f64>> = (0..per)
            .map(|j| self.line.point_at((j as f64 + 0.5) * len / per as f64))
            .collect();
        let sidx = SpatialIndex::new(&samples);
        let mut slabs: Vec<Vec<usize>> = vec![Vec::new(); ns];
        for (i, p) in pts.iter().enumerate() {
            if let Some(nb) = sidx.nearest(p) {
                slabs[nb.index / 8].push(i);
            }
        }
        // At most this many points per fit (every k-th of a denser slab).
        const MAX_SLAB_POINTS: usize = 1500;
        let bounds = super::tube::CircleSearch {
            band: 1.5 * h,
            r_min: 0.3 * r0,
            r_max: 3.0 * r0,
            max_offset: 2.0 * r0,
        };
        slabs
            .par_iter()
            .enumerate()
            .filter_map(|(k, m)| {
                let sm = (k as f64 + 0.5) * len / ns as f64;
                let c0 = self.line.point_at(sm);
                let t = self.line.smooth_tangent(sm, r0);
                let (e1, e2) = crate::geometry::perpendicular_basis(&t);
                let step = m.len().div_ceil(MAX_SLAB_POINTS).max(1);
                let p2: Vec<[f64; 2]> = m
                    .iter()
                    .step_by(step)
                    .map(|&i| {
                        let d = pts[i] - c0;
                        [d.dot(&e1), d.dot(&e2)]
                    })
                    .collect();
                let c = super::tube::hollow_circle(&p2, ([0.0, 0.0], r0), &bounds, 300)?;
                (c.sectors >= 4).then_some((sm, c.r))
            })
            .collect()
    }

    /// The centreline point at arc length `s` from the base.
    pub fn point_at(&self, s: f64) -> Point3<f64> {
        self.line.point_at(s.clamp(0.0, self.line.length()))
    }

    /// Where the petiole of a top leaf whose base `base` the main chain
    /// reached at arc length `s_leaf` joins the stem, given the top join
    /// `s0` below it: where the centreline, walked up from `s0`, first
    /// leaves the stem's line there (the tangent over the stem radius
    /// below `s0`) by more than the stem radius; `s0` itself when it does
    /// not before `s_leaf` but the base is more than two radii off that
    /// line (a blade on a petiole that runs with the chain); `None` for a
    /// base beside the stem's line, a leaf of the stem's top.
    pub fn top_petiole_join(&self, s0: f64, base: &Point3<f64>, s_leaf: f64) -> Option<f64> {
        let len = self.line.length();
        let span = self.tangent_span();
        if !(s0.is_finite() && s_leaf.is_finite() && span > 0.0 && span.is_finite()) {
            return None;
        }
        let s0 = s0.clamp(0.0, len);
        let t = self.line.smooth_tangent((s0 - span).max(0.0), span);
        let q = self.line.point_at(s0);
        let off = |p: &Point3<f64>| {
            let w = p - q;
            (w - t * w.dot(&t)).norm()
        };
        let step = 0.5 * self.spacing;
        let n = ((s_leaf.min(len) - s0) / step).ceil().clamp(0.0, 1e6) as usize;
        (1..=n)
            .map(|k| (s0 + k as f64 * step).min(len))
            .find(|&s| off(&self.line.point_at(s)) > self.radius)
            .or_else(|| (off(base) > 2.0 * self.radius).then_some(s0))
    }

    /// Half-span of the centreline tangents taken across a node (about a
    /// stem radius, so ring-centre wobble does not turn them).
    fn tangent_span(&self) -> f64 {
        self.radius.max(3.0 * self.spacing)
    }

    /// Centreline length from the base to the stem apex.
    pub fn length(&self) -> f64 {
        self.line.length()
    }

    fn project(&self, p: &Point3<f64>) -> (f64, Point3<f64>) {
        let (s, _) = self.line.project_range(p, 0, self.line.segments() - 1);
        let s = s.clamp(0.0, self.line.length());
        (s, self.line.point_at(s))
    }

    /// Where a leaf whose base is at `b` attaches: arc length from the stem
    /// base, the point on the centreline, and whether the evidence is
    /// sound — the base touches the main stem, or its petiole, followed
    /// back, points at the centreline. A base far from the stem (its
    /// blade's lowest part lost to a hole or hidden by another leaf) or a
    /// petiole line that misses the stem gives a projection only, marked
    /// unsure; stem height ignores unsure attachments when it has sure ones.
    ///
    /// `dir` (unit, from the base into the blade) is the blade's direction
    /// at its base: a sessile blade is followed back along it to the stem
    /// surface ([`StemModel::surface_entry`]), and attaches at the
    /// centreline's point level with that entry.
    pub fn attachment(
        &self,
        b: &Point3<f64>,
        dir: Option<&Vector3<f64>>,
        pts: &[Point3<f64>],
        index: &SpatialIndex,
    ) -> Option<Attachment> {
        let near = 2.0 * self.radius + 6.0 * self.spacing;
        let direct = |p: &Point3<f64>| {
            let (s, q) = self.project(p);
            Attachment {
                s,
                point: q,
                reach: (b - q).norm(),
                base: *b,
                sure: (p - q).norm() <= near,
                join: None,
            }
        };
        let q = index.nearest(b)?.index;
        let mut c = self.comp_of[q];
        if c == NONE || self.on_main[c as usize] {
            if let Some(e) = dir.and_then(|d| self.surface_entry(b, d, near, pts, index)) {
                let s = self.level_with(&e);
                let point = self.line.point_at(s);
                return Some(Attachment {
                    s,
                    point,
                    reach: (b - point).norm(),
                    base: *b,
                    sure: true,
                    join: None,
                });
            }
            return Some(direct(b));
        }
        // Follow the petiole down to the main stem.
        let mut branch = Vec::new();
        let mut guard = 0;
        while c != NONE && !self.on_main[c as usize] && guard < 100_000 {
            branch.push(c);
            c = self.comps[c as usize].pred;
            guard += 1;
        }
        if c == NONE || branch.is_empty() {
            return Some(direct(b));
        }
        branch.reverse();
        let junction = {
            let jc = &self.comps[c as usize];
            self.project(&Point3::from(jc.sum / jc.count as f64)).0
        };
        // Where the petiole's line is no use, its join still is.
        let join_only = |p: &Point3<f64>| Attachment {
            join: Some(PetioleJoin {
                s: junction,
                conditioned: false,
            }),
            ..direct(p)
        };
        let span = ((3.0 * self.radius).max(10.0 * self.spacing) / self.slice).ceil() as usize;
        let take = branch.len().min(span.max(2));
        let cents: Vec<Point3<f64>> = branch[..take]
            .iter()
            .map(|&k| {
                let cc = &self.comps[k as usize];
                Point3::from(cc.sum / cc.count as f64)
            })
            .collect();
        if cents.len() < 2 {
            return Some(join_only(&cents[0]));
        }
        let half = cents.len() / 2;
        let pa = Point3::from(
            cents[..half]
                .iter()
                .fold(Vector3::zeros(), |a, p| a + p.coords)
                / half as f64,
        );
        let pb = Point3::from(
            cents[half..]
                .iter()
                .fold(Vector3::zeros(), |a, p| a + p.coords)
                / (cents.len() - half) as f64,
        );
        let dir = pb - pa;
        if dir.norm() <= 1e-12 {
            return Some(join_only(&cents[0]));
        }
        let dir = dir.normalize();
        // Closest approach of the backward petiole line to the centreline.
        let mut best: Option<(f64, f64)> = None;
        let v = &self.line.v;
        for j in 0..v.len() - 1 {
            let (a, e) = (v[j], v[j + 1] - v[j]);
            let (sa, ta) = closest_segment_ray(&a, &e, &pa, &dir);
            let d = ((a + e * sa) - (pa + dir * ta)).norm();
            if best.is_none_or(|x| d < x.1) {
                best = Some((self.line.cum[j] + sa * e.norm(), d));
            }
        }
        let (s, d) = best?;
        let tangent = self.line.smooth_tangent(s, self.tangent_span());
        let angle = tangent.dot(&dir).abs().min(1.0).acos().to_degrees();
        let join = Some(PetioleJoin {
            s: junction,
            conditioned: branch.len() >= JOIN_MIN_PIECES && angle >= JOIN_MIN_ANGLE_DEG,
        });
        if d > 3.0 * self.radius + 5.0 * self.spacing {
            return Some(join_only(&cents[0]));
        }
        let point = self.line.point_at(s);
        Some(Attachment {
            s,
            point,
            reach: (b - point).norm(),
            base: *b,
            sure: true,
            join,
        })
    }
}

impl StemModel {
    /// Where the line from `b` back along `-dir` (`dir` unit, pointing into
    /// the blade) first comes within the stem radius of the centreline,
    /// walking at most `max` in quarter-spacing steps; `None` when `b` is
    /// already inside the tube, the line misses it, or `dir` is not finite.
    fn surface_entry(
        &self,
        b: &Point3<f64>,
        dir: &Vector3<f64>,
        max: f64,
        pts: &[Point3<f64>],
        index: &SpatialIndex,
    ) -> Option<Point3<f64>> {
        if !(dir.iter().all(|x| x.is_finite()) && (dir.norm() - 1.0).abs() < 1e-6) {
            return None;
        }
        // Inside the stem surface: nearer the centreline than the mean of
        // the nearest stem points (the local radius; a steep blade meets
        // the tube at a grazing angle, so a global radius a little off
        // would move the entry by that error × the blade's slope).
        let radial = |p: &Point3<f64>| (p - self.project(p).1).norm();
        let mut nb = Vec::new();
        let mut inside = |p: &Point3<f64>| {
            index.knn_into(p, SURFACE_NEIGHBOURS, &mut nb);
            if nb.is_empty() {
                return false;
            }
            let r = nb.iter().map(|x| radial(&pts[x.index])).sum::<f64>() / nb.len() as f64;
            radial(p) <= r
        };
        if !(self.radius > 0.0 && self.radius.is_finite()) || inside(b) {
            return None;
        }
        let step = 0.25 * self.spacing;
        let n = (max / step).ceil().min(100_000.0) as usize;
        let (mut lo, mut hi) = (0.0, f64::NAN);
        for k in 1..=n {
            let t = k as f64 * step;
            if inside(&(b - dir * t)) {
                hi = t;
                break;
            }
            lo = t;
        }
        if hi.is_nan() {
            return None;
        }
        for _ in 0..20 {
            let m = 0.5 * (lo + hi);
            if inside(&(b - dir * m)) {
                hi = m;
            } else {
                lo = m;
            }
        }
        Some(b - dir * hi)
    }

    /// Arc length of the centreline point level with `p` (same height
    /// along up) near its projection: a sessile blade leaves the stem
    /// sideways from its node, so the level point is the node even where
    /// the measured centreline tilts (the perpendicular projection then
    /// slides along it by the radius × the tilt).
    fn level_with(&self, p: &Point3<f64>) -> f64 {
        let (s0, q) = self.project(p);
        let t = self.line.smooth_tangent(s0, self.tangent_span());
        let tu = t.dot(&self.up);
        if tu < 0.3 {
            return s0;
        }
        let ds = ((p - q).dot(&self.up) / tu).clamp(-2.0 * self.radius, 2.0 * self.radius);
        (s0 + ds).clamp(0.0, self.line.length())
    }
}

/// Stem points whose mean distance from the centreline is the local
/// surface radius in [`StemModel::surface_entry`].
const SURFACE_NEIGHBOURS: usize = 16;

/// Where a leaf meets the stem centreline ([`StemModel::attachment`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Attachment {
    /// Arc length from the stem base.
    pub s: f64,
    /// The point on the centreline.
    pub point: Point3<f64>,
    /// Distance from the leaf's base to `point` (a petiole's span).
    pub reach: f64,
    /// The leaf's base that was followed to the stem.
    pub base: Point3<f64>,
    /// The leaf's base or petiole reaches the stem there (else a projection
    /// of a base far from the stem).
    pub sure: bool,
    /// For a leaf followed down its petiole: where the petiole's pieces
    /// join the main stem's ([`PetioleJoin`]).
    pub join: Option<PetioleJoin>,
}

/// Where a petiole's slice pieces join the main stem's, and how well its
/// line back to the centreline is conditioned.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PetioleJoin {
    /// Arc length of the main piece the petiole's first piece is linked
    /// to. It lies above the node, by about the stem radius times the
    /// cotangent of the petiole's angle plus the gap at which the petiole
    /// parts from the stem's surface: similar for a plant's leaves.
    pub s: f64,
    /// The petiole line is long enough ([`JOIN_MIN_PIECES`] pieces) and
    /// steep enough across the stem ([`JOIN_MIN_ANGLE_DEG`]) for its
    /// closest approach to the centreline to mean something.
    pub conditioned: bool,
}

/// Re-measures petiole attachments from their joins with the main stem.
///
/// A petiole's own line back to the centreline is short, and an arc
/// (petioles bend up towards the blade): its closest approach misses the
/// node by a good part of the stem radius, and by several radii when the
/// line runs nearly along the stem. The join (where the petiole's slice
/// pieces link to the main stem's) is measured well, and its gap above the
/// node is about the same for a plant's petioles: each petiole attachment
/// becomes its join less the median gap of the conditioned ones (at least
/// [`POOL_MIN_JOINS`]). Measured on the synthetic set with true labels,
/// seeds 1-3: stem height MAPE cauliflower 30.4 → 7.1 %, chilli 1.95 →
/// 0.4 %, tomato 0.75 → 0.5 % (docs/traits.md, "Session 13").
///
/// In a plant whose leaves mostly attach through petioles, a leaf whose
/// base sits on the main chain above every join is the top leaf: past the
/// top node the chain follows the largest piece, and the top leaf's
/// petiole is larger than the stem's apex stub, so the chain climbed it.
/// Its petiole's join is where the centreline leaves the stem's line
/// above the top join (`top_join_of`, [`StemModel::top_petiole_join`]), and
/// it attaches there less the gap, not at its blade's base (up to a
/// petiole's length above the node).
pub(crate) fn pool_petiole_joins(
    atts: &mut [Option<Attachment>],
    length: f64,
    point_at: impl Fn(f64) -> Point3<f64>,
    top_join_of: impl Fn(f64, &Point3<f64>, f64) -> Option<f64>,
) {
    let gaps: Vec<f64> = atts
        .iter()
        .flatten()
        .filter_map(|a| a.join.filter(|j| j.conditioned).map(|j| j.s - a.s))
        .collect();
    if gaps.len() < POOL_MIN_JOINS {
        return;
    }
    let Some(gap) = median(&gaps) else {
        return;
    };
    let gap = gap.max(0.0);
    let sure = atts.iter().flatten().filter(|a| a.sure).count();
    let joined = atts.iter().flatten().filter(|a| a.join.is_some()).count();
    let top_join = atts
        .iter()
        .flatten()
        .filter_map(|a| a.join.map(|j| j.s))
        .fold(f64::NEG_INFINITY, f64::max);
    let set = |a: &mut Attachment, s: f64| {
        let s = s.clamp(0.0, length);
        let point = point_at(s);
        a.reach = (a.base - point).norm();
        a.s = s;
        a.point = point;
    };
    for a in atts.iter_mut().flatten() {
        match a.join {
            Some(j) => set(a, j.s - gap),
            None if a.sure && 2 * joined >= sure && a.s > top_join => {
                if let Some(j) = top_join_of(top_join, &a.base, a.s) {
                    set(a, j - gap);
                }
            }
            None => {}
        }
    }
}

/// Fewest conditioned joins for [`pool_petiole_joins`].
pub(crate) const POOL_MIN_JOINS: usize = 3;

/// Fewest petiole pieces for a conditioned [`PetioleJoin`].
pub(crate) const JOIN_MIN_PIECES: usize = 4;
/// Smallest angle between petiole and stem for a conditioned
/// [`PetioleJoin`]; near-parallel lines meet the centreline anywhere.
pub(crate) const JOIN_MIN_ANGLE_DEG: f64 = 25.0;

/// The centreline as a least-squares cubic B-spline with knots about
/// [`KNOT_RADII`] stem radii apart (at least 20 spacings): ring centres
/// wobble by a fraction of the radius where petioles and noise pull them,
/// and the wobble adds to the arc length (2–4 % on thin stems); a stem
/// bends over many diameters, so the spline keeps its shape.
fn smooth_centreline(raw: &Polyline, radius: f64, h: f64) -> Option<Polyline> {
    let len = raw.length();
    if !(len.is_finite() && len > 4.0 * h) {
        return None;
    }
    let knot = (KNOT_RADII * radius).max(20.0 * h);
    let k = ((len / knot).ceil() as usize).clamp(1, 64);
    let nres = (16 * k).max(64);
    let s: Vec<f64> = (0..=nres).map(|j| len * j as f64 / nres as f64).collect();
    let p: Vec<Point3<f64>> = s.iter().map(|&t| raw.point_at(t)).collect();
    Polyline::new(fit_spline(&p, &s, len, k)?)
}

/// Knot spacing of the smoothed centreline, in stem radii.
const KNOT_RADII: f64 = 4.0;

/// The main chain up to session 8 (the test's reference): from the largest
/// bottom piece, always into the largest linked piece of the next slice.
#[cfg(test)]
fn greedy_chain(slice: &[u32], count: &[u32], succ: &[Vec<u32>]) -> Option<Vec<usize>> {
    let mut cur = (0..count.len())
        .filter(|&c| slice[c] == 0)
        .max_by_key(|&c| (count[c], std::cmp::Reverse(c)))?;
    let mut seen = vec![false; count.len()];
    let mut chain = vec![cur];
    seen[cur] = true;
    while let Some(&next) = succ[cur]
        .iter()
        .max_by_key(|&&c| (count[c as usize], std::cmp::Reverse(c)))
    {
        cur = next as usize;
        if seen[cur] {
            break;
        }
        seen[cur] = true;
        chain.push(cur);
    }
    Some(chain)
}

/// The main chain of slice pieces: the path upward through linked pieces
/// of consecutive slices that holds the most points (dynamic programming
/// from the top slice down). A sparse stem's slice falls apart into arcs,
/// so at a node the petiole's first piece can hold more points than any
/// one arc of the stem beside it, and a greedy step into the largest piece
/// leaves the stem there; the stem above a node holds more points than any
/// one petiole, so the heaviest path stays on it. Not above the top node,
/// where nothing forks any more: there the stem's apex stub is shorter than
/// the top leaf's petiole, and the step is into the largest next piece.
fn heaviest_chain(slice: &[u32], count: &[u32], succ: &[Vec<u32>]) -> Option<Vec<usize>> {
    let n = count.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_unstable_by_key(|&c| std::cmp::Reverse(slice[c]));
    let up = |c: usize| {
        succ[c]
            .iter()
            .map(|&s| s as usize)
            .filter(move |&s| slice[s] > slice[c])
    };
    let mut weight = vec![0u64; n];
    // Whether a piece or any piece above it forks (two or more pieces
    // linked above it): the stem below its top node does, a petiole and the
    // stem's apex stub above the top node do not.
    let mut forks = vec![false; n];
    for &c in &order {
        let best = up(c).max_by_key(|&s| (weight[s], std::cmp::Reverse(s)));
        weight[c] = count[c] as u64 + best.map_or(0, |s| weight[s]);
        forks[c] = up(c).count() >= 2 || up(c).any(|s| forks[s]);
    }
    let mut cur = (0..n)
        .filter(|&c| slice[c] == 0)
        .max_by_key(|&c| (weight[c], std::cmp::Reverse(c)))?;
    let mut chain = vec![cur];
    loop {
        // Above the top node (no continuation forks) the apex stub and the
        // top leaf's petiole are left, and the petiole, longer, is heavier:
        // there the largest next piece (the stub joins the stem's ring).
        let next = if up(cur).any(|s| forks[s]) {
            up(cur).max_by_key(|&s| (weight[s], std::cmp::Reverse(s)))
        } else {
            up(cur).max_by_key(|&s| (count[s], std::cmp::Reverse(s)))
        };
        let Some(next) = next else { break };
        cur = next;
        chain.push(cur);
    }
    Some(chain)
}

/// Start of a thin tail of the main chain, from the point counts of its
/// pieces (slices of equal thickness, so a count is proportional to the
/// tube's circumference): the longest suffix of at least [`TAIL_MIN`]
/// pieces and at most [`TAIL_MAX_FRACTION`] of the chain whose every count
/// is under [`TAIL_RATIO`] times both the median count of the [`TAIL_REF`]
/// pieces below it and the chain's median count (which must be at least
/// [`TAIL_MIN_COUNT`] points: sparse stems give no reliable counts).
/// Petioles are a third of the stem's radius or less; ring radii are no
/// use for this, noise inflates a thin tube's. A tapering stem, one side of
/// it lost to a hole, or a sparse upper stem stays above the ratio or the
/// length bound.
fn thin_tail(counts: &[f64]) -> Option<usize> {
    let n = counts.len();
    if n < 2 * TAIL_MIN + 2 {
        return None;
    }
    let global = median(counts)?;
    if global < TAIL_MIN_COUNT {
        return None;
    }
    let first = n - ((TAIL_MAX_FRACTION * n as f64).floor() as usize).max(TAIL_MIN);
    (first..=n - TAIL_MIN).find(|&k| {
        let lo = k.saturating_sub(TAIL_REF);
        median(&counts[lo..k]).is_some_and(|r| {
            let cap = TAIL_RATIO * r.min(global);
            r > 0.0 && counts[k..].iter().all(|&x| x < cap)
        })
    })
}

/// The base band of the stem starts at the height of its
/// `SOURCE_RANK`-th lowest point (rank max(n / 100, 5) was measured too:
/// lettuce stem height 17.5 % on seeds 1-6 against 12.6 %; docs/traits.md).
const SOURCE_RANK: usize = 5;

/// Where a tube sampled with axial density `lambda` and blurred by
/// gaussian noise `sigma` ends on the low side, from its sorted axial
/// coordinates `a`: a blurred end at `e` leaves `λσ·φ(0) ≈ 0.4·λσ` points
/// below `e` on average, so when that count is at least
/// [`LOW_EDGE_MIN_COUNT`] the end is the value of that rank (one point
/// carried far down by noise does not move it); otherwise the lowest value
/// minus the expected sampling gap ([`expected_gap`]).
fn low_edge(a: &[f64], lambda: f64, sigma: f64) -> f64 {
    let Some(&lo) = a.first() else {
        return f64::NAN;
    };
    let m = lambda * sigma * 0.398_942_280_401_432_7;
    if m.is_finite() && m >= LOW_EDGE_MIN_COUNT && a.len() as f64 > 4.0 * m {
        // The value whose rank (from 0.5 for the lowest) is m.
        let x = m - 0.5;
        let k = x.floor() as usize;
        let f = x - k as f64;
        return a[k] + f * (a[k + 1] - a[k]);
    }
    lo - expected_gap(lambda, sigma)
}

/// Smallest expected count below a blurred end for the rank estimate of
/// [`low_edge`].
const LOW_EDGE_MIN_COUNT: f64 = 3.0;

/// Fewest pieces in a thin tail ([`thin_tail`]).
const TAIL_MIN: usize = 3;
/// Longest thin tail, as a fraction of the main chain's pieces.
const TAIL_MAX_FRACTION: f64 = 0.25;
/// Pieces below a thin tail that give the stem's count there.
const TAIL_REF: usize = 8;
/// Largest tail count, as a fraction of the stem's count below it.
const TAIL_RATIO: f64 = 0.5;
/// Smallest median piece count for which counts are trusted.
const TAIL_MIN_COUNT: f64 = 12.0;

/// Closest points between the segment `a + s·e` (s ∈ [0, 1]) and the
/// backward ray `p + t·d` (t ≤ 0, `d` unit): returns `(s, t)`.
fn closest_segment_ray(
    a: &Point3<f64>,
    e: &Vector3<f64>,
    p: &Point3<f64>,
    d: &Vector3<f64>,
) -> (f64, f64) {
    let w = a - p;
    let ee = e.dot(e);
    let ed = e.dot(d);
    let we = w.dot(e);
    let wd = w.dot(d);
    let den = ee - ed * ed;
    let mut s = if den > 1e-12 * ee {
        ((ed * wd - we) / den).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (wd + s * ed).min(0.0);
    // Re-solve s for the clamped t.
    if ee > 0.0 {
        s = ((t * ed - we) / ee).clamp(0.0, 1.0);
        t = (wd + s * ed).min(0.0);
    }
    (s, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn att(s: f64, sure: bool, join: Option<(f64, bool)>) -> Option<Attachment> {
        Some(Attachment {
            s,
            point: Point3::new(0.0, 0.0, s),
            reach: 1.0,
            base: Point3::new(1.0, 0.0, s),
            sure,
            join: join.map(|(s, conditioned)| PetioleJoin { s, conditioned }),
        })
    }

    /// Pools on a straight vertical centreline 10 long whose top leaf's
    /// petiole leaves the stem's line at 6.5.
    fn pool(atts: &mut [Option<Attachment>]) {
        pool_petiole_joins(
            atts,
            10.0,
            |s| Point3::new(0.0, 0.0, s),
            |_, _, _| Some(6.5),
        );
    }

    #[test]
    fn petiole_joins_less_the_median_gap() {
        // Four conditioned petioles whose joins sit 1.0 ± 0.2 above their
        // lines' estimates, one near-parallel petiole whose line slid to the
        // base, and a top leaf whose base is on the chain above every join.
        let mut atts = vec![
            att(1.0, true, Some((2.2, true))),
            att(2.0, true, Some((2.9, true))),
            att(3.0, true, Some((4.0, true))),
            att(4.0, true, Some((5.1, true))),
            att(0.0, true, Some((6.0, false))),
            att(9.5, true, None),
            None,
        ];
        pool(&mut atts);
        let s: Vec<f64> = atts.iter().flatten().map(|a| a.s).collect();
        // Median gap of 1.1, 0.9, 1.0, 1.1 is 1.05; the chain leaves the
        // stem's line at 6.5.
        let want = [1.15, 1.85, 2.95, 4.05, 4.95, 5.45];
        for (g, w) in s.iter().zip(want) {
            assert!((g - w).abs() < 1e-9, "{s:?}");
        }
        let a = atts[4].unwrap();
        assert!((a.point.z - 4.95).abs() < 1e-9);
        assert!((a.reach - (a.base - a.point).norm()).abs() < 1e-12);
    }

    #[test]
    fn too_few_conditioned_joins_change_nothing() {
        let mut atts = vec![
            att(1.0, true, Some((2.2, true))),
            att(2.0, true, Some((2.9, true))),
            att(0.0, true, Some((6.0, false))),
            att(9.5, true, None),
        ];
        let before: Vec<f64> = atts.iter().flatten().map(|a| a.s).collect();
        pool(&mut atts);
        let after: Vec<f64> = atts.iter().flatten().map(|a| a.s).collect();
        assert_eq!(before, after);
    }

    #[test]
    fn a_sessile_plant_keeps_its_top_leaf_on_the_chain() {
        // Most leaves attach without petioles: a base on the chain above
        // the few joins is a leaf of the stem, not a petiole climbed.
        let mut atts = vec![
            att(1.0, true, Some((2.0, true))),
            att(2.0, true, Some((3.0, true))),
            att(3.0, true, Some((4.0, true))),
            att(4.5, true, None),
            att(5.5, true, None),
            att(6.5, true, None),
            att(7.5, true, None),
        ];
        pool(&mut atts);
        let a = atts.iter().flatten().last().unwrap();
        assert_eq!(a.s, 7.5);
    }

    #[test]
    fn thin_tail_finds_a_petiole_past_the_top_node() {
        let mut c: Vec<f64> = (0..40).map(|i| 200.0 + (i % 5) as f64 * 10.0).collect();
        c.extend([70.0, 65.0, 60.0, 62.0, 58.0, 30.0, 2.0]);
        assert_eq!(thin_tail(&c), Some(40));
    }

    #[test]
    fn heaviest_chain_stays_on_a_sparse_stem_past_a_petiole() {
        // Pieces: 0 the stem's bottom ring (slice 0); at slice 1 the ring
        // falls apart into two arcs (1, 2, 6 points each) beside the
        // petiole's first piece (3, 8 points); the arcs join again (4) and
        // the stem goes on (6, 8) to the next node, where another petiole
        // leaves (9); the first petiole thins out (5, 7).
        let slice = [0, 1, 1, 1, 2, 2, 3, 3, 4, 4];
        let count = [20, 6, 6, 8, 14, 4, 14, 3, 14, 5];
        let succ: Vec<Vec<u32>> = vec![
            vec![1, 2, 3],
            vec![4],
            vec![4],
            vec![5],
            vec![6],
            vec![7],
            vec![8, 9],
            vec![],
            vec![],
            vec![],
        ];
        let h = heaviest_chain(&slice, &count, &succ).unwrap();
        assert_eq!(h, vec![0, 1, 4, 6, 8]);
        // The greedy step into the largest piece leaves into the petiole.
        assert_eq!(
            greedy_chain(&slice, &count, &succ).unwrap(),
            vec![0, 3, 5, 7]
        );
        // Above the top node (nothing forks any more) the stub of the stem
        // (10 points, 1 slice) and the top leaf's longer petiole (8, 6, 6):
        // the petiole is heavier, the stub is the larger next piece.
        let slice = [0, 1, 1, 2, 3];
        let count = [20, 10, 8, 6, 6];
        let succ: Vec<Vec<u32>> = vec![vec![1, 2], vec![], vec![3], vec![4], vec![]];
        assert_eq!(heaviest_chain(&slice, &count, &succ).unwrap(), vec![0, 1]);
        // No bottom piece: no chain.
        assert!(heaviest_chain(&[1], &[5], &[vec![]]).is_none());
    }

    #[test]
    fn low_edge_of_a_noisy_tube_ignores_a_lone_low_point() {
        use rand::{Rng, SeedableRng};
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // 2000 points on [0, 1.3] (λ ≈ 1540), σ = 0.05, one at -4.5σ.
        let (lambda, sigma) = (2000.0 / 1.3, 0.05);
        let mut a: Vec<f64> = (0..2000)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut rng);
                rng.random_range(0.0..1.3) + sigma * z
            })
            .collect();
        a.push(-4.5 * sigma);
        a.sort_unstable_by(|x, y| x.total_cmp(y));
        let e = low_edge(&a, lambda, sigma);
        assert!(e.abs() < 0.2 * sigma, "edge {e}");
        // The lowest point minus the (noise) gap is more than twice as far.
        let old = a[0] - expected_gap(lambda, sigma);
        assert!(old.abs() > 2.0 * e.abs(), "old {old}, new {e}");
        // Sparse, noise-free: the lowest point minus the gap 1/λ.
        let b = [0.5, 0.7, 0.9, 1.1];
        assert!((low_edge(&b, 5.0, 0.0) - 0.3).abs() < 1e-12);
        assert!(low_edge(&[], 5.0, 0.1).is_nan());
    }

    #[test]
    fn thin_tail_ignores_taper_holes_and_short_ends() {
        // A stem tapering to 60 % of its base count: no tail.
        let taper: Vec<f64> = (0..50).map(|i| 200.0 - 1.6 * i as f64).collect();
        assert_eq!(thin_tail(&taper), None);
        // Half the ring lost to a hole below the top: the top is whole again.
        let mut hole = vec![200.0; 40];
        hole[30..36].fill(90.0);
        assert_eq!(thin_tail(&hole), None);
        // Two thin pieces at the very end are the apex closing, not a tail.
        let mut end = vec![200.0; 40];
        end.extend([60.0, 5.0]);
        assert_eq!(thin_tail(&end), None);
    }

    /// A tube (r 0.5, 10 long, spacing 0.1) with a solid flap stuck to its
    /// side at height 3: a leaf's sheath base labelled stem. The flap's
    /// pieces outnumber the tube's ring in the slices where it parts from
    /// the tube; following the largest next piece walked into it and ended
    /// the stem at 3.6 (maize 0.8 seed 1 with auto labels: 3.0 of 39.6 cm).
    #[test]
    fn main_chain_follows_the_heaviest_path_not_a_side_flap() {
        let h = 0.1;
        let mut pts = Vec::new();
        let nr = (2.0 * std::f64::consts::PI * 0.5 / h).round() as usize;
        for k in 0..=100 {
            for j in 0..nr {
                let a = 2.0 * std::f64::consts::PI * (j as f64 + 0.5 * (k % 2) as f64) / nr as f64;
                pts.push(Point3::new(0.5 * a.cos(), 0.5 * a.sin(), k as f64 * h));
            }
        }
        for i in 0..16 {
            for j in -5..=5 {
                for k in 0..=6 {
                    pts.push(Point3::new(
                        0.5 + i as f64 * h,
                        j as f64 * h,
                        3.0 + k as f64 * h,
                    ));
                }
            }
        }
        let index = SpatialIndex::new(&pts);
        let m =
            StemModel::build(&pts, Some(&index), &Vector3::z(), &TraitsOptions::default()).unwrap();
        assert!(
            (m.length() - 10.0).abs() < 0.3,
            "stem length {}",
            m.length()
        );
    }

    #[test]
    fn smoothing_removes_wobble_not_the_bend() {
        // A quarter circle of radius 10 with a ±0.05 wobble every 0.5.
        let n = 200;
        let r = 10.0;
        let v: Vec<Point3<f64>> = (0..=n)
            .map(|i| {
                let a = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
                let w = 0.05 * if i % 2 == 0 { 1.0 } else { -1.0 };
                Point3::new((r + w) * a.cos(), 0.0, (r + w) * a.sin())
            })
            .collect();
        let raw = Polyline::new(v).unwrap();
        let truth = std::f64::consts::FRAC_PI_2 * r;
        assert!(
            raw.length() > 1.02 * truth,
            "wobble should lengthen the raw line"
        );
        let s = smooth_centreline(&raw, 0.3, 0.01).unwrap();
        assert!(
            (s.length() - truth).abs() < 0.003 * truth,
            "{} vs {truth}",
            s.length()
        );
    }
}

/// Centre of the circle (Kåsa least squares) through the points `idx`
/// projected on the plane through `c` normal to `up`, at the height of
/// `c`: the centre of an arc of a thick, sparse stem (whose slice falls
/// apart into arcs), where the centroid sits inside the arc. `None` when
/// the fit is degenerate or its radius exceeds `rmax`.
fn ring_centre(
    pts: &[Point3<f64>],
    idx: &[usize],
    c: &Vector3<f64>,
    up: &Vector3<f64>,
    rmax: f64,
) -> Option<Vector3<f64>> {
    let (e1, e2) = crate::geometry::perpendicular_basis(up);
    let plane = idx.iter().map(|&i| {
        let d = pts[i].coords - c;
        [d.dot(&e1), d.dot(&e2)]
    });
    let ([cx, cy], r) = super::tube::kasa(plane, 8)?;
    (r <= rmax).then(|| c + e1 * cx + e2 * cy)
}

#[cfg(test)]
mod attach_tests {
    use super::*;

    #[test]
    fn a_steep_sessile_blade_is_followed_back_to_its_node() {
        // A vertical stem of radius 0.5 from z 0 to 2 (spacing ~0.03); a
        // blade leaves its surface at z 1 at 70° elevation, and its first
        // sampled point is 0.3 along it (the narrow base carries none).
        let (r, dz, na) = (0.5, 0.03, 104);
        let mut pts = Vec::new();
        for k in 0..=66 {
            for j in 0..na {
                let a = std::f64::consts::TAU * (j as f64 + 0.5 * (k % 2) as f64) / na as f64;
                pts.push(Point3::new(r * a.cos(), r * a.sin(), k as f64 * dz));
            }
        }
        let index = SpatialIndex::new(&pts);
        let up = Vector3::z();
        let m = StemModel::build(&pts, Some(&index), &up, &TraitsOptions::default()).unwrap();
        assert!(
            m.base.z.abs() < 0.03 && m.base.x.hypot(m.base.y) < 0.02,
            "{:?}",
            m.base
        );
        let e = 70f64.to_radians();
        let dir = Vector3::new(e.cos(), 0.0, e.sin());
        let b = Point3::new(r, 0.0, 1.0) + dir * 0.3;
        let a = m.attachment(&b, Some(&dir), &pts, &index).unwrap();
        assert!((a.s - 1.0).abs() < 0.03, "followed back: {}", a.s);
        assert!(a.sure);
        // Without the direction: the projection of the first point, 0.28 up.
        let p = m.attachment(&b, None, &pts, &index).unwrap();
        assert!(p.s > 1.2, "projected: {}", p.s);
        // A non-finite direction falls back to the projection.
        let nan = Vector3::new(f64::NAN, 0.0, 1.0);
        let q = m.attachment(&b, Some(&nan), &pts, &index).unwrap();
        assert!((q.s - p.s).abs() < 1e-12);
    }
}

#[cfg(test)]
mod ring_tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn ring_centre_of_an_arc_is_the_axis() {
        // A 100° arc of a 1.3-radius stem (a sparse thick stem's slice
        // piece), noise 0.05: the centroid sits ~1 radius off the axis.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let axis = Vector3::new(2.0, -1.0, 0.0);
        let idx: Vec<usize> = (0..80).collect();
        let pts: Vec<Point3<f64>> = idx
            .iter()
            .map(|_| {
                let a: f64 = rng.random_range(0.3..0.3 + 100f64.to_radians());
                let r = 1.3 + rng.random_range(-0.05..0.05);
                Point3::new(
                    axis.x + r * a.cos(),
                    axis.y + r * a.sin(),
                    rng.random_range(0.0..0.3),
                )
            })
            .collect();
        let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len() as f64;
        let off = |v: &Vector3<f64>| ((v.x - axis.x).powi(2) + (v.y - axis.y).powi(2)).sqrt();
        assert!(off(&c) > 0.8, "centroid offset {}", off(&c));
        let f = ring_centre(&pts, &idx, &c, &Vector3::z(), 10.0).unwrap();
        assert!(off(&f) < 0.1, "ring centre offset {}", off(&f));
        assert!((f.z - c.z).abs() < 1e-9);
        // A radius above the bound is refused.
        assert!(ring_centre(&pts, &idx, &c, &Vector3::z(), 1.0).is_none());
    }
}
