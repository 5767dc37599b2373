//! Keeping the plant: connected components of a radius graph.
//!
//! Points closer than [`ComponentOptions::radius`] are linked; the largest
//! component is the plant. Because losing plant points is worse than
//! keeping a few stray ones, other components are kept too when they are
//!
//! * **near** the kept set — some point within about
//!   [`ComponentOptions::keep_near`] of it (voxel test, so up to ~3.5 ×
//!   that in the worst case) — and hold at least
//!   [`ComponentOptions::min_near_points`] points (a leaf cut off by a
//!   small gap in an SfM reconstruction), repeated a few rounds so chains of
//!   fragments are kept; or
//! * **large**: at least [`ComponentOptions::keep_large_fraction`] of the
//!   largest component, wherever they are (reported, since it may be a
//!   second plant or a background object).

use std::collections::HashSet;

use nalgebra::Point3;

use super::{Length, StepReport};
use crate::error::{Error, Result};
use crate::spatial::{Components, SpatialIndex};

/// Options of the plant-component step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ComponentOptions {
    /// Linking radius of the graph. Default `Auto(5.0)`: irregularly
    /// (randomly) sampled surfaces have gaps of 3 × the median spacing at
    /// 0.2 % of their points, 5 × practically never.
    pub radius: Length,
    /// Components within this distance of the kept set are kept. Default
    /// `Auto(30.0)` (an occlusion hole can cut a blade off its petiole).
    pub keep_near: Length,
    /// Smallest near component kept, in points. Default 5.
    pub min_near_points: usize,
    /// Components of at least this fraction of the largest are always kept.
    /// Default 0.05.
    pub keep_large_fraction: f64,
}

impl Default for ComponentOptions {
    fn default() -> Self {
        ComponentOptions {
            radius: Length::Auto(5.0),
            keep_near: Length::Auto(30.0),
            min_near_points: 5,
            keep_large_fraction: 0.05,
        }
    }
}

impl ComponentOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        self.radius.validate("component.radius", false)?;
        self.keep_near.validate("component.keep_near", true)?;
        if !(self.keep_large_fraction > 0.0 && self.keep_large_fraction <= 1.0) {
            return Err(Error::option(
                "component.keep_large_fraction",
                format!("must be in (0, 1], got {}", self.keep_large_fraction),
            ));
        }
        Ok(())
    }
}

/// Keep-mask of the plant components among the points of `index` with
/// `mask[i]` (all indexed points when `None`); `points` are the positions
/// the index was built from and `spacing` their median spacing.
pub fn keep_plant_components(
    points: &[Point3<f64>],
    index: &SpatialIndex,
    mask: Option<&[bool]>,
    spacing: f64,
    opts: &ComponentOptions,
) -> Result<(Vec<bool>, StepReport)> {
    opts.validate()?;
    if points.len() != index.len() || mask.is_some_and(|m| m.len() != points.len()) {
        return Err(Error::InvalidInput(
            "points, index and mask lengths differ".into(),
        ));
    }
    let r = opts.radius.resolve(spacing);
    let near = opts.keep_near.resolve(spacing);
    let input = match mask {
        Some(m) => m.iter().filter(|&&k| k).count(),
        None => index.indexed_len(),
    };
    let mut report = StepReport::new("plant_component", input);
    report.param("radius", r);
    report.param("keep_near", near);
    report.param("min_near_points", opts.min_near_points as f64);
    report.param("keep_large_fraction", opts.keep_large_fraction);
    let comps = match mask {
        Some(m) => index.components_masked(r, m),
        None => index.components(r),
    };
    let nc = comps.count();
    report.param("components", nc as f64);
    if nc == 0 {
        let keep = vec![false; points.len()];
        report.kept = 0;
        report.removed = input;
        report.note("no points");
        return Ok((keep, report));
    }
    let mut kept_comp = vec![false; nc];
    kept_comp[0] = true;
    let largest = comps.sizes[0];
    let mut large = 0;
    for (kc, &size) in kept_comp.iter_mut().zip(&comps.sizes).skip(1) {
        if size as f64 >= opts.keep_large_fraction * largest as f64 {
            *kc = true;
            large += 1;
        }
    }
    // Near components: voxel test against the kept set, a few rounds.
    let mut near_kept = 0;
    if near > 0.0 && nc > 1 {
        let key = |p: &Point3<f64>| {
            (
                (p.x / near).floor() as i64,
                (p.y / near).floor() as i64,
                (p.z / near).floor() as i64,
            )
        };
        let mut occupied: HashSet<(i64, i64, i64)> = HashSet::new();
        let add = |occ: &mut HashSet<_>, comps: &Components, kept: &[bool]| {
            for (i, &l) in comps.labels.iter().enumerate() {
                if l != Components::NONE && kept[l as usize] {
                    occ.insert(key(&points[i]));
                }
            }
        };
        add(&mut occupied, &comps, &kept_comp);
        for _round in 0..3 {
            let mut newly = vec![false; nc];
            for (i, &l) in comps.labels.iter().enumerate() {
                if l == Components::NONE || kept_comp[l as usize] || newly[l as usize] {
                    continue;
                }
                if comps.sizes[l as usize] < opts.min_near_points {
                    continue;
                }
                let (x, y, z) = key(&points[i]);
                let hit = (-1..=1).any(|dx| {
                    (-1..=1)
                        .any(|dy| (-1..=1).any(|dz| occupied.contains(&(x + dx, y + dy, z + dz))))
                });
                if hit {
                    newly[l as usize] = true;
                }
            }
            if !newly.iter().any(|&b| b) {
                break;
            }
            for c in 0..nc {
                if newly[c] {
                    kept_comp[c] = true;
                    near_kept += 1;
                }
            }
            occupied.clear();
            add(&mut occupied, &comps, &kept_comp);
        }
    }
    let keep: Vec<bool> = comps
        .labels
        .iter()
        .map(|&l| l != Components::NONE && kept_comp[l as usize])
        .collect();
    report.kept = keep.iter().filter(|&&k| k).count();
    report.removed = input - report.kept;
    report.note(format!(
        "{nc} component(s) at radius {r:.6}: kept the largest ({largest} points){}{}",
        if near_kept > 0 {
            format!(", {near_kept} near it")
        } else {
            String::new()
        },
        if large > 0 {
            format!(", and {large} other large one(s) (possibly background or another plant)")
        } else {
            String::new()
        }
    ));
    Ok((keep, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(c: Point3<f64>, n: usize, step: f64) -> Vec<Point3<f64>> {
        let m = (n as f64).sqrt().ceil() as usize;
        (0..n)
            .map(|i| c + nalgebra::Vector3::new((i % m) as f64 * step, (i / m) as f64 * step, 0.0))
            .collect()
    }

    #[test]
    fn keeps_largest_near_and_large() {
        let s = 0.01;
        let mut pts = blob(Point3::origin(), 2500, s); // main 0.5 x 0.5
        let leaf = blob(Point3::new(0.55, 0.0, 0.0), 200, s); // 5 spacings gap
        let far_small = blob(Point3::new(5.0, 5.0, 5.0), 30, s);
        let far_large = blob(Point3::new(-5.0, 0.0, 0.0), 900, s);
        let stray = vec![Point3::new(0.2, 0.2, 0.3)]; // near but a single point
        let n0 = pts.len();
        pts.extend(&leaf);
        let n1 = pts.len();
        pts.extend(&far_small);
        let n2 = pts.len();
        pts.extend(&far_large);
        let n3 = pts.len();
        pts.extend(&stray);
        let index = SpatialIndex::new(&pts);
        let (keep, rep) =
            keep_plant_components(&pts, &index, None, s, &ComponentOptions::default()).unwrap();
        assert!(keep[..n0].iter().all(|&k| k));
        assert!(keep[n0..n1].iter().all(|&k| k), "near leaf kept");
        assert!(keep[n1..n2].iter().all(|&k| !k), "far small removed");
        assert!(keep[n2..n3].iter().all(|&k| k), "far large kept");
        assert!(!keep[n3], "stray point removed");
        assert_eq!(rep.removed, 31);
        // Masked: the main blob masked out, the far large one becomes main.
        let mask: Vec<bool> = (0..pts.len()).map(|i| i >= n0).collect();
        let (keep, _) =
            keep_plant_components(&pts, &index, Some(&mask), s, &ComponentOptions::default())
                .unwrap();
        assert!(keep[..n0].iter().all(|&k| !k));
        assert!(keep[n2..n3].iter().all(|&k| k));
    }
}
