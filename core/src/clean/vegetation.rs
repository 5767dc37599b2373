//! Colour-based vegetation mask: excess green minus excess red.
//!
//! On chromatic coordinates `r = R/(R+G+B)`, `g`, `b`, Meyer & Neto (2008)
//! define `ExG = 2g − r − b`, `ExR = 1.4r − g` and classify vegetation by
//! `ExG − ExR = 3g − 2.4r − b > 0`. Here the threshold is chosen
//! automatically by Otsu's method on the histogram of `ExG − ExR`, and the
//! mask is only declared *usable* when the histogram is clearly bimodal —
//! a valley at most half as high as the lower of the two peaks around the
//! threshold — with one class on each side of Meyer & Neto's zero
//! (soil/pot vs. plant).
//! Otherwise (a single mode, an already all-vegetation cloud, or a
//! non-green plant) the mask is reported as unusable and the pipeline keeps
//! every point.

use super::StepReport;
use crate::error::{Error, Result};

/// `ExG − ExR` of an RGB colour (channels in `[0, 1]`), in `[-2.4, 3]`.
/// Black (all channels ≈ 0) is treated as grey.
pub fn excess_green_minus_red(rgb: [f32; 3]) -> f32 {
    let s = rgb[0] + rgb[1] + rgb[2];
    if !s.is_finite() || s <= 1e-6 {
        // grey: 3/3 − 2.4/3 − 1/3
        return -0.4 / 3.0;
    }
    let (r, g, b) = (rgb[0] / s, rgb[1] / s, rgb[2] / s);
    3.0 * g - 2.4 * r - b
}

/// When the pipeline applies the vegetation mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum VegetationMode {
    /// Only when a ground plane was found, and only in the *pot zone*
    /// (from the ground up to where vegetation takes over), so brownish
    /// plant parts higher up are never removed. The default.
    #[default]
    Auto,
    /// Everywhere, whenever the mask is usable.
    Always,
    /// Never.
    Never,
}

/// Options of the vegetation mask.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VegetationOptions {
    /// When to apply it (see [`VegetationMode`]).
    pub mode: VegetationMode,
    /// A fixed `ExG − ExR` threshold instead of Otsu's (points above are
    /// vegetation); must be in `[-2.4, 3]`. Default `None`.
    pub threshold: Option<f32>,
    /// Smallest Otsu effectiveness `η = σ²_between / σ²_total` in `(0, 1)`
    /// (a single Gaussian gives 0.64; uniform outlier colours lower it).
    /// Default 0.5.
    pub min_effectiveness: f64,
    /// Largest ratio of the histogram's valley (between the two peaks on
    /// either side of the threshold, smoothed) to the lower peak, in
    /// `(0, 1]`, for the histogram to count as bimodal. Default 0.5.
    pub max_valley_ratio: f64,
    /// Smallest fraction of points in each class. Default 0.01.
    pub min_class_fraction: f64,
}

impl Default for VegetationOptions {
    fn default() -> Self {
        VegetationOptions {
            mode: VegetationMode::Auto,
            threshold: None,
            min_effectiveness: 0.5,
            max_valley_ratio: 0.5,
            min_class_fraction: 0.01,
        }
    }
}

impl VegetationOptions {
    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        if let Some(t) = self.threshold {
            if !(-2.4..=3.0).contains(&t) {
                return Err(Error::option(
                    "vegetation.threshold",
                    format!("must be within [-2.4, 3], got {t}"),
                ));
            }
        }
        if !(self.min_effectiveness > 0.0 && self.min_effectiveness < 1.0) {
            return Err(Error::option(
                "vegetation.min_effectiveness",
                format!("must be in (0, 1), got {}", self.min_effectiveness),
            ));
        }
        if !(self.max_valley_ratio > 0.0 && self.max_valley_ratio <= 1.0) {
            return Err(Error::option(
                "vegetation.max_valley_ratio",
                format!("must be in (0, 1], got {}", self.max_valley_ratio),
            ));
        }
        if !(0.0..0.5).contains(&self.min_class_fraction) {
            return Err(Error::option(
                "vegetation.min_class_fraction",
                format!("must be in [0, 0.5), got {}", self.min_class_fraction),
            ));
        }
        Ok(())
    }
}

/// Result of [`vegetation_mask`].
#[derive(Debug, Clone, PartialEq)]
pub struct VegetationMask {
    /// `ExG − ExR` above the threshold, per point.
    pub is_vegetation: Vec<bool>,
    /// Threshold used.
    pub threshold: f32,
    /// Otsu effectiveness of the threshold (1 = perfectly separated).
    pub effectiveness: f64,
    /// Fraction of points classified as vegetation.
    pub vegetation_fraction: f64,
    /// Whether the mask separates vegetation from non-vegetation reliably
    /// enough to remove points; see `report.notes` for why not.
    pub usable: bool,
    /// Parameters and decision.
    pub report: StepReport,
}

/// Otsu's threshold of `values` (256 bins over their range) and its
/// effectiveness; `None` when all values are equal.
pub fn otsu(values: &[f32]) -> Option<(f32, f64)> {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        return None;
    }
    const BINS: usize = 256;
    let w = (hi - lo) as f64 / BINS as f64;
    let mut hist = [0u64; BINS];
    for &v in values.iter().filter(|v| v.is_finite()) {
        let b = (((v - lo) as f64 / w) as usize).min(BINS - 1);
        hist[b] += 1;
    }
    let n: u64 = hist.iter().sum();
    let centre = |b: usize| lo as f64 + (b as f64 + 0.5) * w;
    let total_mean = (0..BINS).map(|b| hist[b] as f64 * centre(b)).sum::<f64>() / n as f64;
    let total_var = (0..BINS)
        .map(|b| hist[b] as f64 * (centre(b) - total_mean).powi(2))
        .sum::<f64>()
        / n as f64;
    let (mut best, mut best_t) = (-1.0, 0usize);
    let (mut w0, mut s0) = (0.0f64, 0.0f64);
    for (t, &h) in hist.iter().enumerate().take(BINS - 1) {
        w0 += h as f64;
        s0 += h as f64 * centre(t);
        let w1 = n as f64 - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let m0 = s0 / w0;
        let m1 = (total_mean * n as f64 - s0) / w1;
        let between = w0 * w1 * (m0 - m1).powi(2) / (n as f64 * n as f64);
        if between > best {
            best = between;
            best_t = t;
        }
    }
    let thr = lo as f64 + (best_t + 1) as f64 * w;
    let eff = if total_var > 0.0 {
        (best / total_var).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Some((thr as f32, eff))
}

/// Depth of the valley of the histogram of `values` around `threshold`:
/// the lowest (smoothed) bin between the highest bin below and the highest
/// bin above the threshold, divided by the lower of those two peaks (1 for
/// a single mode split in two, near 0 for well-separated modes).
pub fn valley_ratio(values: &[f32], threshold: f32) -> f64 {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        return 1.0;
    }
    const BINS: usize = 128;
    let w = (hi - lo) as f64 / BINS as f64;
    let mut hist = [0.0f64; BINS];
    for &v in values.iter().filter(|v| v.is_finite()) {
        hist[(((v - lo) as f64 / w) as usize).min(BINS - 1)] += 1.0;
    }
    // 5-bin moving average.
    let smooth: Vec<f64> = (0..BINS)
        .map(|b| {
            let (a, z) = (b.saturating_sub(2), (b + 2).min(BINS - 1));
            hist[a..=z].iter().sum::<f64>() / (z - a + 1) as f64
        })
        .collect();
    let t = ((((threshold - lo) as f64) / w) as usize).min(BINS - 1);
    let argmax = |r: std::ops::Range<usize>| {
        r.clone()
            .max_by(|&a, &b| smooth[a].total_cmp(&smooth[b]))
            .unwrap_or(r.start)
    };
    if t == 0 || t >= BINS - 1 {
        return 1.0;
    }
    let (pl, ph) = (argmax(0..t), argmax(t..BINS));
    let peak = smooth[pl].min(smooth[ph]);
    if peak <= 0.0 || ph <= pl {
        return 1.0;
    }
    let valley = smooth[pl..=ph]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    (valley / peak).clamp(0.0, 1.0)
}

/// Classifies colours into vegetation / non-vegetation and decides whether
/// the split is trustworthy (see the [module docs](self)).
pub fn vegetation_mask(colors: &[[f32; 3]], opts: &VegetationOptions) -> Result<VegetationMask> {
    opts.validate()?;
    let mut report = StepReport::new("vegetation", colors.len());
    let exgr: Vec<f32> = colors.iter().map(|&c| excess_green_minus_red(c)).collect();
    let (threshold, effectiveness, fixed) = match opts.threshold {
        Some(t) => (t, f64::NAN, true),
        None => match otsu(&exgr) {
            Some((t, e)) => (t, e, false),
            None => (0.0, 0.0, false),
        },
    };
    let is_vegetation: Vec<bool> = exgr.iter().map(|&v| v > threshold).collect();
    let nv = is_vegetation.iter().filter(|&&v| v).count();
    let n = colors.len().max(1) as f64;
    let vegetation_fraction = nv as f64 / n;
    let class_mean = |veg: bool| {
        let (s, c) = exgr
            .iter()
            .zip(&is_vegetation)
            .filter(|(_, &v)| v == veg)
            .fold((0.0f64, 0usize), |(s, c), (&x, _)| (s + x as f64, c + 1));
        if c > 0 {
            s / c as f64
        } else {
            f64::NAN
        }
    };
    let (m_low, m_high) = (class_mean(false), class_mean(true));
    let valley = if fixed {
        0.0
    } else {
        valley_ratio(&exgr, threshold)
    };
    report.param("threshold", threshold as f64);
    if !fixed {
        report.param("otsu_effectiveness", effectiveness);
        report.param("valley_ratio", valley);
    }
    report.param("vegetation_fraction", vegetation_fraction);
    report.param(
        "mean_exg_exr_vegetation",
        if m_high.is_nan() { 0.0 } else { m_high },
    );
    report.param(
        "mean_exg_exr_other",
        if m_low.is_nan() { 0.0 } else { m_low },
    );
    let minf = opts.min_class_fraction;
    let usable = if colors.is_empty() {
        report.note("no points");
        false
    } else if vegetation_fraction > 1.0 - minf.max(1e-9) || vegetation_fraction == 1.0 {
        report.note(format!(
            "already all vegetation ({:.1} % above the threshold): nothing to remove by colour",
            100.0 * vegetation_fraction
        ));
        false
    } else if vegetation_fraction < minf || nv == 0 {
        report.note(format!(
            "almost no vegetation-coloured points ({:.2} %): colour not used (non-green plant?)",
            100.0 * vegetation_fraction
        ));
        false
    } else if fixed {
        report.note(format!("fixed threshold ExG-ExR > {threshold}"));
        true
    } else if effectiveness < opts.min_effectiveness {
        report.note(format!(
            "colour histogram not bimodal (Otsu effectiveness {effectiveness:.3} < {}): colour not used",
            opts.min_effectiveness
        ));
        false
    } else if valley > opts.max_valley_ratio {
        report.note(format!(
            "colour histogram not bimodal (valley {valley:.2} of the lower peak > {}): colour not used",
            opts.max_valley_ratio
        ));
        false
    } else if !(m_low < 0.0 && m_high > 0.0) {
        report.note(format!(
            "the two colour classes (mean ExG-ExR {m_low:.3} and {m_high:.3}) are not \
             non-vegetation vs vegetation: colour not used"
        ));
        false
    } else {
        report.note(format!(
            "bimodal colours: Otsu threshold ExG-ExR > {threshold:.3} (effectiveness \
             {effectiveness:.3}, valley {valley:.2})"
        ));
        true
    };
    Ok(VegetationMask {
        is_vegetation,
        threshold,
        effectiveness,
        vegetation_fraction,
        usable,
        report,
    })
}

/// Top of the *pot zone*: walking up from the ground in slabs of
/// `slab` thickness, the zone continues while slabs hold a substantial share
/// of non-vegetation points (≥ 20 %, or at least half the median count of
/// the zone's slabs so far — a pot wall under overhanging leaves), allowing
/// gaps of two slabs, and never goes above 80 % of the plant height
/// (a short rosette may sit in a pot taller than itself). `heights` are heights above the
/// ground of the points, `is_vegetation` their colour class.
pub fn pot_zone_top(heights: &[f64], is_vegetation: &[bool], slab: f64) -> f64 {
    let hmax = heights
        .iter()
        .copied()
        .filter(|h| h.is_finite())
        .fold(0.0f64, f64::max);
    if slab.is_nan() || slab <= 0.0 || hmax <= 0.0 {
        return 0.0;
    }
    let cap = 0.8 * hmax;
    let nslab = ((cap / slab).ceil() as usize).clamp(1, 10_000);
    let mut total = vec![0usize; nslab];
    let mut other = vec![0usize; nslab];
    for (h, &v) in heights.iter().zip(is_vegetation) {
        if !(h.is_finite() && *h >= 0.0) {
            continue;
        }
        let s = (h / slab) as usize;
        if s < nslab {
            total[s] += 1;
            if !v {
                other[s] += 1;
            }
        }
    }
    let mut top = 0.0;
    let mut gap = 0;
    // Empty slabs at the bottom (removed with the ground) do not count.
    let first = total.iter().position(|&t| t > 0).unwrap_or(nslab);
    // Non-vegetation counts of the slabs in the zone so far: a pot wall
    // gives about the same count per slab up to its rim, even where leaves
    // hanging over it outnumber it.
    let mut zone_counts: Vec<usize> = Vec::new();
    for s in first..nslab {
        let typical = if zone_counts.is_empty() {
            usize::MAX
        } else {
            let mut z = zone_counts.clone();
            let mid = z.len() / 2;
            *z.select_nth_unstable(mid).1
        };
        let pot_like = other[s] >= 10 && (other[s] * 5 >= total[s] || other[s] * 2 >= typical);
        if pot_like {
            top = (s + 1) as f64 * slab;
            gap = 0;
            zone_counts.push(other[s]);
        } else {
            gap += 1;
            if gap > 2 {
                break;
            }
        }
    }
    top.min(cap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn jitter(rng: &mut rand_chacha::ChaCha8Rng, c: [f32; 3], a: f32) -> [f32; 3] {
        c.map(|x| (x + rng.random_range(-a..a)).clamp(0.0, 1.0))
    }

    #[test]
    fn exg_exr_signs() {
        assert!(excess_green_minus_red([0.2, 0.5, 0.15]) > 0.0);
        assert!(
            excess_green_minus_red([0.5, 0.6, 0.2]) > 0.0,
            "yellow-green"
        );
        assert!(excess_green_minus_red([0.45, 0.33, 0.2]) < 0.0, "brown");
        assert!(
            excess_green_minus_red([0.75, 0.4, 0.25]) < 0.0,
            "terracotta"
        );
        assert!(excess_green_minus_red([0.5, 0.5, 0.5]) < 0.0, "grey");
        let d = excess_green_minus_red([0.0, 0.0, 0.0]) - excess_green_minus_red([0.3, 0.3, 0.3]);
        assert!(d.abs() < 1e-6);
    }

    #[test]
    fn otsu_splits_bimodal_and_rejects_unimodal() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut colors: Vec<[f32; 3]> = (0..3000)
            .map(|_| jitter(&mut rng, [0.45, 0.33, 0.2], 0.05))
            .collect();
        colors.extend((0..2000).map(|_| jitter(&mut rng, [0.25, 0.55, 0.18], 0.05)));
        let m = vegetation_mask(&colors, &VegetationOptions::default()).unwrap();
        assert!(m.usable, "{:?}", m.report);
        assert!(m.is_vegetation[..3000].iter().all(|&v| !v));
        assert!(m.is_vegetation[3000..].iter().all(|&v| v));
        assert!(m.effectiveness > 0.9);
        // All-green plant with shading: not usable.
        let green: Vec<[f32; 3]> = (0..3000)
            .map(|_| {
                let s = rng.random_range(0.4..1.0);
                jitter(&mut rng, [0.25 * s, 0.55 * s, 0.18 * s], 0.03)
            })
            .collect();
        let m = vegetation_mask(&green, &VegetationOptions::default()).unwrap();
        assert!(!m.usable, "{:?}", m.report);
        // Identical colours: no threshold, not usable, no panic.
        let m = vegetation_mask(&[[0.1, 0.2, 0.3]; 10], &VegetationOptions::default()).unwrap();
        assert!(!m.usable);
        let m = vegetation_mask(&[], &VegetationOptions::default()).unwrap();
        assert!(!m.usable);
        let bad = VegetationOptions {
            threshold: Some(9.0),
            ..Default::default()
        };
        assert!(vegetation_mask(&green, &bad).is_err());
    }

    #[test]
    fn valley_test_tells_one_mode_from_two() {
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let one: Vec<f32> = (0..20_000)
            .map(|_| Normal::new(0.3f32, 0.2).unwrap().sample(&mut rng))
            .collect();
        let (t, _) = otsu(&one).unwrap();
        assert!(valley_ratio(&one, t) > 0.8);
        let mut two: Vec<f32> = (0..12_000)
            .map(|_| Normal::new(-0.3f32, 0.1).unwrap().sample(&mut rng))
            .collect();
        two.extend((0..8_000).map(|_| Normal::new(0.6f32, 0.15).unwrap().sample(&mut rng)));
        // Plus 15 % uniform "outlier" colours, which lower Otsu's η.
        two.extend((0..3_000).map(|_| rng.random_range(-2.4f32..3.0)));
        let (t, eff) = otsu(&two).unwrap();
        assert!(t > -0.2 && t < 0.4, "{t}");
        assert!(eff < 0.75, "{eff}");
        assert!(valley_ratio(&two, t) < 0.2);
    }

    #[test]
    fn pot_zone_is_found() {
        // Pot (non-veg) from 0 to 0.12, stem + leaves (veg) above, up to 0.5.
        let mut h = Vec::new();
        let mut v = Vec::new();
        for i in 0..1200 {
            h.push(i as f64 * 0.0001);
            v.push(i % 40 == 0); // a little stem inside the pot
        }
        for i in 0..4000 {
            h.push(0.12 + i as f64 * 0.0001);
            v.push(true);
        }
        let top = pot_zone_top(&h, &v, 0.01);
        assert!((0.115..=0.135).contains(&top), "{top}");
        // No pot: zone is empty.
        let top = pot_zone_top(&h[1200..], &v[1200..], 0.01);
        assert_eq!(top, 0.0);
    }
}
