//! Ground detection: the dominant plane below the plant, if there is one.
//!
//! 1. A deterministic random subsample (at most
//!    [`GroundOptions::max_samples`] points) keeps the cost independent of
//!    the cloud size.
//! 2. RANSAC ([`ransac_plane`]) finds the plane with the most inliers within
//!    [`GroundOptions::ransac_threshold`], refined by least squares.
//! 3. The plane is oriented toward the plant (the side holding most
//!    points, or the side of a given up hint) and **tested**; a plant-only
//!    cloud has no ground, and a broad flat leaf must not be taken for it.
//!    Each candidate is accepted only if all of these hold
//!    ([`GroundEvidence`]):
//!    * *extreme*: almost nothing lies below it
//!      (`below_fraction ≤ max_below_fraction`);
//!    * *supported*: it holds a real share of the points
//!      (`inlier_fraction ≥ min_inlier_fraction`);
//!    * *surrounds the plant*: seen from above the plant's centre, plane
//!      points exist in most directions (`surround ≥ min_surround`) — a leaf
//!      hangs off the stem to one side;
//!    * *extends beyond the plant*: its in-plane radius is at least
//!      `min_extent_ratio` × the plant's (× ½ when colours show it is not
//!      green), and it is *filled* (`fill ≥ min_fill`, colourless clouds
//!      only): a ground is a continuous surface, a set of leaves is not;
//!    * *not green* (when colours exist): at most `max_green_fraction` of its
//!      points have ExG − ExR > 0.
//!
//!    If the best plane fails, its inliers are set aside and the next best
//!    plane is tried, up to [`GroundOptions::max_candidates`].
//! 4. Points closer than the removal threshold above the plane, and all
//!    points below it, are ground. The threshold is the larger of
//!    [`GroundOptions::removal_threshold`] and 3.5 × the plane's robust
//!    noise (1.4826 × MAD of the residuals), so rough soil goes too.

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rayon::prelude::*;

use super::vegetation::excess_green_minus_red;
use super::{unit, Length, StepReport};
use crate::error::{Error, Result};
use crate::geometry::{ransac_plane, Plane, RansacPlaneOptions};

/// Options of ground detection and removal.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroundOptions {
    /// RANSAC inlier distance. Default `Auto(2.0)`.
    pub ransac_threshold: Length,
    /// Points closer than this above the ground (and all points below it)
    /// are removed; raised to 3.5 × the plane's robust noise when larger.
    /// Default `Auto(3.0)`.
    pub removal_threshold: Length,
    /// RANSAC hypotheses per candidate plane. Default 1000.
    pub iterations: usize,
    /// Largest subsample used for detection. Default 30 000.
    pub max_samples: usize,
    /// Seed of the subsample and of RANSAC. Default 0.
    pub seed: u64,
    /// Candidate planes tried before concluding there is no ground.
    /// Default 3.
    pub max_candidates: usize,
    /// Largest fraction of points allowed clearly below a ground plane.
    /// Default 0.05.
    pub max_below_fraction: f64,
    /// Smallest fraction of points on a ground plane. Default 0.05.
    pub min_inlier_fraction: f64,
    /// Smallest fraction of 16 directions, around the plant's centre, in
    /// which the plane extends beyond a quarter of the plant's radius.
    /// Default 0.75.
    pub min_surround: f64,
    /// Smallest ratio of the plane's in-plane radius (90th percentile) to
    /// the plant's, halved when colours show a non-green plane. Default 1.0.
    pub min_extent_ratio: f64,
    /// Smallest occupied fraction of the plane's disc (colourless clouds).
    /// Default 0.6.
    pub min_fill: f64,
    /// Largest fraction of vegetation-coloured (ExG − ExR > 0) plane points.
    /// Default 0.5.
    pub max_green_fraction: f64,
    /// With an up hint, only planes whose normal is within this angle of it
    /// are considered, in degrees. Default 30.
    pub max_tilt_deg: f64,
}

impl Default for GroundOptions {
    fn default() -> Self {
        GroundOptions {
            ransac_threshold: Length::Auto(2.0),
            removal_threshold: Length::Auto(3.0),
            iterations: 1000,
            max_samples: 30_000,
            seed: 0,
            max_candidates: 3,
            max_below_fraction: 0.05,
            min_inlier_fraction: 0.05,
            min_surround: 0.75,
            min_extent_ratio: 1.0,
            min_fill: 0.6,
            max_green_fraction: 0.5,
            max_tilt_deg: 30.0,
        }
    }
}

impl GroundOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        self.ransac_threshold
            .validate("ground.ransac_threshold", false)?;
        self.removal_threshold
            .validate("ground.removal_threshold", true)?;
        if self.iterations == 0 {
            return Err(Error::option("ground.iterations", "must be at least 1"));
        }
        if self.max_samples < 100 {
            return Err(Error::option("ground.max_samples", "must be at least 100"));
        }
        if self.max_candidates == 0 {
            return Err(Error::option("ground.max_candidates", "must be at least 1"));
        }
        let frac = |name: &'static str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(Error::option(name, format!("must be in [0, 1], got {v}")))
            }
        };
        frac("ground.max_below_fraction", self.max_below_fraction)?;
        frac("ground.min_inlier_fraction", self.min_inlier_fraction)?;
        frac("ground.min_surround", self.min_surround)?;
        frac("ground.min_fill", self.min_fill)?;
        frac("ground.max_green_fraction", self.max_green_fraction)?;
        if !(self.min_extent_ratio >= 0.0 && self.min_extent_ratio.is_finite()) {
            return Err(Error::option(
                "ground.min_extent_ratio",
                format!("must be finite and >= 0, got {}", self.min_extent_ratio),
            ));
        }
        if !(self.max_tilt_deg > 0.0 && self.max_tilt_deg <= 90.0) {
            return Err(Error::option(
                "ground.max_tilt_deg",
                format!("must be in (0, 90], got {}", self.max_tilt_deg),
            ));
        }
        Ok(())
    }
}

/// Measurements on one candidate plane, and the decision.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GroundEvidence {
    /// The candidate, normal oriented toward the plant.
    pub plane: Plane,
    /// Fraction of the subsample on the plane.
    pub inlier_fraction: f64,
    /// Fraction of the subsample clearly below the plane.
    pub below_fraction: f64,
    /// Fraction of the subsample above the plane.
    pub above_fraction: f64,
    /// Fraction of 16 directions around the plant's centre in which the
    /// plane extends beyond a quarter of the plant's radius.
    pub surround: f64,
    /// Plane radius / plant radius (90th percentiles, in the plane).
    pub extent_ratio: f64,
    /// Occupied fraction of the plane's disc.
    pub fill: f64,
    /// Fraction of plane points with ExG − ExR > 0 (`None` without colours).
    pub green_fraction: Option<f64>,
    /// Whether the candidate is the ground.
    pub accepted: bool,
    /// Why (failed tests, or "all tests passed").
    pub reasons: Vec<String>,
}

/// Result of [`detect_ground`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GroundDetection {
    /// The ground plane, normal pointing up toward the plant, if one was
    /// accepted.
    pub plane: Option<Plane>,
    /// Every candidate tried, in order.
    pub candidates: Vec<GroundEvidence>,
    /// RANSAC threshold used, in model units.
    pub ransac_threshold: f64,
    /// Removal threshold used, in model units (0 without ground).
    pub removal_threshold: f64,
    /// Robust noise (σ) of the accepted plane's points, in model units.
    pub noise: f64,
    /// The cloud is essentially one non-green plane (≥ 90 % of points on
    /// it, < 1 % above): a ground with no plant. Only set when colours
    /// exist (without colour a single flat leaf looks the same).
    pub only_ground: bool,
}

impl GroundDetection {
    /// Keep-mask: `false` for ground points (closer than the removal
    /// threshold above the plane, or below it) and non-finite points. All
    /// finite points are kept when there is no ground.
    pub fn keep_mask(&self, points: &[Point3<f64>]) -> Vec<bool> {
        let finite = |p: &Point3<f64>| p.iter().all(|c| c.is_finite());
        match &self.plane {
            None => points.par_iter().map(finite).collect(),
            Some(pl) => points
                .par_iter()
                .map(|p| finite(p) && pl.signed_distance(p) >= self.removal_threshold)
                .collect(),
        }
    }

    /// A report of the detection (counts filled from `keep`).
    pub fn report(&self, keep: &[bool]) -> StepReport {
        let mut r = StepReport::new("ground", keep.len());
        r.count_mask(keep);
        r.param("ransac_threshold", self.ransac_threshold);
        match &self.plane {
            Some(pl) => {
                r.param("removal_threshold", self.removal_threshold);
                r.param("noise", self.noise);
                r.param("height", pl.offset);
                r.note(format!(
                    "ground plane normal ({:.4}, {:.4}, {:.4}), offset {:.6}: removed points \
                     below it or less than {:.6} above",
                    pl.normal.x, pl.normal.y, pl.normal.z, pl.offset, self.removal_threshold
                ));
            }
            None => {
                r.skipped = true;
                r.note("no ground plane: nothing removed");
            }
        }
        for (i, c) in self.candidates.iter().enumerate() {
            r.note(format!(
                "candidate {i}: {} (inliers {:.3}, below {:.3}, surround {:.2}, extent {:.2}, \
                 fill {:.2}{}): {}",
                if c.accepted { "ground" } else { "not ground" },
                c.inlier_fraction,
                c.below_fraction,
                c.surround,
                c.extent_ratio,
                c.fill,
                c.green_fraction
                    .map_or(String::new(), |g| format!(", green {g:.2}")),
                c.reasons.join("; ")
            ));
        }
        r
    }
}

/// Detects the ground plane of `points` (see the [module docs](self)).
/// `spacing` is the cloud's median nearest-neighbour spacing; `up_hint`
/// restricts and orients candidates.
pub fn detect_ground(
    points: &[Point3<f64>],
    colors: Option<&[[f32; 3]]>,
    spacing: f64,
    up_hint: Option<Vector3<f64>>,
    opts: &GroundOptions,
) -> Result<GroundDetection> {
    opts.validate()?;
    if let Some(c) = colors {
        if c.len() != points.len() {
            return Err(Error::InvalidInput(format!(
                "{} colours for {} points",
                c.len(),
                points.len()
            )));
        }
    }
    let thr = opts.ransac_threshold.resolve(spacing);
    let removal = opts.removal_threshold.resolve(spacing);
    let mut out = GroundDetection {
        plane: None,
        candidates: Vec::new(),
        ransac_threshold: thr,
        removal_threshold: 0.0,
        noise: 0.0,
        only_ground: false,
    };
    if !(thr > 0.0 && thr.is_finite()) {
        return Ok(out);
    }
    // Deterministic subsample of finite points.
    let finite: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].iter().all(|c| c.is_finite()))
        .collect();
    let sample: Vec<usize> = if finite.len() <= opts.max_samples {
        finite
    } else {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5EED);
        let mut s: Vec<usize> = rand::seq::index::sample(&mut rng, finite.len(), opts.max_samples)
            .into_iter()
            .map(|j| finite[j])
            .collect();
        s.sort_unstable();
        s
    };
    if sample.len() < 3 {
        return Ok(out);
    }
    let sp: Vec<Point3<f64>> = sample.iter().map(|&i| points[i]).collect();
    let green: Option<Vec<bool>> = colors.map(|c| {
        sample
            .iter()
            .map(|&i| excess_green_minus_red(c[i]) > 0.0)
            .collect()
    });
    let hint = up_hint.as_ref().and_then(unit);
    let mut remaining: Vec<usize> = (0..sp.len()).collect();
    for cand in 0..opts.max_candidates {
        let pts: Vec<Point3<f64>> = remaining.iter().map(|&j| sp[j]).collect();
        let ropts = RansacPlaneOptions {
            threshold: thr,
            iterations: opts.iterations,
            seed: opts.seed.wrapping_add(cand as u64),
            normal_hint: hint.map(|h| (h, opts.max_tilt_deg.to_radians())),
            refine_rounds: 3,
        };
        let Some(fit) = ransac_plane(&pts, &ropts) else {
            break;
        };
        if (fit.inliers.len() as f64) < 0.5 * opts.min_inlier_fraction * sp.len() as f64
            || fit.inliers.len() < 3
        {
            break;
        }
        let ev = evaluate(&sp, green.as_deref(), fit.plane, thr, removal, hint, opts);
        let accepted = ev.0.accepted;
        let noise = ev.1;
        let plane = ev.0.plane;
        if cand == 0
            && ev.0.inlier_fraction >= 0.9
            && ev.0.above_fraction < 0.01
            && ev
                .0
                .green_fraction
                .is_some_and(|g| g <= opts.max_green_fraction)
        {
            out.only_ground = true;
        }
        out.candidates.push(ev.0);
        if accepted {
            out.plane = Some(plane);
            out.noise = noise;
            out.removal_threshold = removal.max(3.5 * noise);
            break;
        }
        let inl: std::collections::HashSet<usize> = fit.inliers.into_iter().collect();
        remaining = remaining
            .into_iter()
            .enumerate()
            .filter(|(k, _)| !inl.contains(k))
            .map(|(_, j)| j)
            .collect();
        if remaining.len() < 3 {
            break;
        }
    }
    Ok(out)
}

/// Measures one candidate on the subsample; returns the evidence and the
/// plane's robust noise.
fn evaluate(
    sp: &[Point3<f64>],
    green: Option<&[bool]>,
    plane: Plane,
    thr: f64,
    removal: f64,
    hint: Option<Vector3<f64>>,
    opts: &GroundOptions,
) -> (GroundEvidence, f64) {
    let n = sp.len() as f64;
    let mut plane = plane;
    let d: Vec<f64> = sp.iter().map(|p| plane.signed_distance(p)).collect();
    // Robust noise of the plane's points.
    let mut near: Vec<f64> = d
        .iter()
        .filter(|x| x.abs() <= 3.0 * thr)
        .map(|x| x.abs())
        .collect();
    near.sort_unstable_by(f64::total_cmp);
    let noise = if near.is_empty() {
        0.0
    } else {
        1.4826 * near[near.len() / 2]
    };
    let band = thr.max(removal).max(3.5 * noise);
    let above = d.iter().filter(|&&x| x > band).count();
    let below = d.iter().filter(|&&x| x < -band).count();
    let flip = match hint {
        Some(h) => plane.normal.dot(&h) < 0.0,
        None => below > above,
    };
    let (above, below) = if flip {
        plane = plane.flipped();
        (below, above)
    } else {
        (above, below)
    };
    let sgn = if flip { -1.0 } else { 1.0 };
    let is_in = |k: usize| d[k].abs() <= thr;
    let is_above = |k: usize| sgn * d[k] > band;
    let inliers: Vec<usize> = (0..sp.len()).filter(|&k| is_in(k)).collect();
    let ups: Vec<usize> = (0..sp.len()).filter(|&k| is_above(k)).collect();
    // In-plane coordinates.
    let nrm = plane.normal;
    let (u, v) = crate::geometry::perpendicular_basis(&nrm);
    let uv = |k: usize| [sp[k].coords.dot(&u), sp[k].coords.dot(&v)];
    let median = |mut x: Vec<f64>| {
        x.sort_unstable_by(f64::total_cmp);
        if x.is_empty() {
            0.0
        } else {
            x[x.len() / 2]
        }
    };
    let pct = |mut x: Vec<f64>, q: f64| {
        x.sort_unstable_by(f64::total_cmp);
        if x.is_empty() {
            0.0
        } else {
            x[((x.len() - 1) as f64 * q).round() as usize]
        }
    };
    let in_uv: Vec<[f64; 2]> = inliers.iter().map(|&k| uv(k)).collect();
    let up_uv: Vec<[f64; 2]> = ups.iter().map(|&k| uv(k)).collect();
    let ci = [
        in_uv.iter().map(|p| p[0]).sum::<f64>() / in_uv.len().max(1) as f64,
        in_uv.iter().map(|p| p[1]).sum::<f64>() / in_uv.len().max(1) as f64,
    ];
    let cp = [
        median(up_uv.iter().map(|p| p[0]).collect()),
        median(up_uv.iter().map(|p| p[1]).collect()),
    ];
    let dist = |p: &[f64; 2], c: &[f64; 2]| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
    let r_in = pct(in_uv.iter().map(|p| dist(p, &ci)).collect(), 0.9);
    let r_plant = pct(up_uv.iter().map(|p| dist(p, &ci)).collect(), 0.9);
    let r_plant_own = pct(up_uv.iter().map(|p| dist(p, &cp)).collect(), 0.9);
    let extent_ratio = if r_plant > 0.0 {
        r_in / r_plant
    } else if r_in > 0.0 {
        f64::INFINITY
    } else {
        0.0
    };
    // Surround: sectors around the plant's centre holding plane points
    // beyond a quarter of the plant's radius.
    const SECTORS: usize = 16;
    let mut covered = [false; SECTORS];
    let r0 = 0.25 * r_plant_own;
    for p in &in_uv {
        let (dx, dy) = (p[0] - cp[0], p[1] - cp[1]);
        if (dx * dx + dy * dy).sqrt() > r0 {
            let ang = dy.atan2(dx) + std::f64::consts::PI;
            let s = ((ang / (2.0 * std::f64::consts::PI)) * SECTORS as f64) as usize;
            covered[s.min(SECTORS - 1)] = true;
        }
    }
    let surround = if ups.is_empty() {
        0.0
    } else {
        covered.iter().filter(|&&c| c).count() as f64 / SECTORS as f64
    };
    // Fill: occupied cells of a grid over the plane's disc.
    let fill = if in_uv.len() < 10 || r_in <= 0.0 {
        0.0
    } else {
        let area = std::f64::consts::PI * r_in * r_in;
        let cell = (area * 0.9 / in_uv.len() as f64).sqrt() * 3.0;
        let mut occ = std::collections::HashSet::new();
        for p in &in_uv {
            if dist(p, &ci) <= r_in {
                occ.insert((
                    ((p[0] - ci[0]) / cell).floor() as i64,
                    ((p[1] - ci[1]) / cell).floor() as i64,
                ));
            }
        }
        let m = (r_in / cell).ceil() as i64 + 1;
        let mut total = 0usize;
        for i in -m..=m {
            for j in -m..=m {
                let c = [(i as f64 + 0.5) * cell, (j as f64 + 0.5) * cell];
                if (c[0] * c[0] + c[1] * c[1]).sqrt() <= r_in {
                    total += 1;
                }
            }
        }
        let hit = occ
            .iter()
            .filter(|(i, j)| {
                let c = [(*i as f64 + 0.5) * cell, (*j as f64 + 0.5) * cell];
                (c[0] * c[0] + c[1] * c[1]).sqrt() <= r_in
            })
            .count();
        if total == 0 {
            0.0
        } else {
            (hit as f64 / total as f64).min(1.0)
        }
    };
    let green_fraction = green
        .map(|g| inliers.iter().filter(|&&k| g[k]).count() as f64 / inliers.len().max(1) as f64);
    let inlier_fraction = inliers.len() as f64 / n;
    let below_fraction = below as f64 / n;
    let above_fraction = above as f64 / n;
    let mut reasons = Vec::new();
    if below_fraction > opts.max_below_fraction {
        reasons.push(format!(
            "{:.1} % of points lie below it (max {:.1} %): not at the bottom of the cloud",
            100.0 * below_fraction,
            100.0 * opts.max_below_fraction
        ));
    }
    if inlier_fraction < opts.min_inlier_fraction {
        reasons.push(format!(
            "supports only {:.1} % of points (min {:.1} %)",
            100.0 * inlier_fraction,
            100.0 * opts.min_inlier_fraction
        ));
    }
    if ups.is_empty() {
        reasons.push("nothing above it".into());
    }
    if surround < opts.min_surround {
        reasons.push(format!(
            "does not surround the plant (in {:.0} % of directions, min {:.0} %)",
            100.0 * surround,
            100.0 * opts.min_surround
        ));
    }
    let non_green_colour = green_fraction.is_some_and(|g| g <= opts.max_green_fraction);
    let min_extent = if non_green_colour {
        0.5 * opts.min_extent_ratio
    } else {
        opts.min_extent_ratio
    };
    if extent_ratio < min_extent {
        reasons.push(format!(
            "does not extend beyond the plant (radius ratio {extent_ratio:.2} < {min_extent:.2})"
        ));
    }
    if green_fraction.is_none() && fill < opts.min_fill {
        reasons.push(format!(
            "not a continuous surface (fill {fill:.2} < {:.2})",
            opts.min_fill
        ));
    }
    if let Some(g) = green_fraction {
        if g > opts.max_green_fraction {
            reasons.push(format!(
                "{:.0} % of its points are vegetation-coloured (max {:.0} %): a leaf",
                100.0 * g,
                100.0 * opts.max_green_fraction
            ));
        }
    }
    let accepted = reasons.is_empty();
    if accepted {
        reasons.push("all tests passed".into());
    }
    (
        GroundEvidence {
            plane,
            inlier_fraction,
            below_fraction,
            above_fraction,
            surround,
            extent_ratio,
            fill,
            green_fraction,
            accepted,
            reasons,
        },
        noise,
    )
}
