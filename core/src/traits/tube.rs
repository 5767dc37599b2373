//! A stem's cross-section as a hollow circle.
//!
//! A scan samples a stem's surface only, so a cross-section's points lie
//! on a circle with nothing inside it; petioles and leaf bases leaving the
//! stem lie outside it. [`hollow_circle`] finds the circle with the most
//! points on it and few inside (random three-point circles), then refits
//! the points near the best one (Kåsa centre, mean-distance radius, on a
//! band as wide as their spread): the centroid of such a section is pulled
//! towards the petioles, and a plain circle fit through all of them is
//! bent by them.

/// A circle in a cross-section's plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Circle {
    /// Centre.
    pub c: [f64; 2],
    /// Radius.
    pub r: f64,
    /// Points within the band of the circle.
    pub on: usize,
    /// Of 12 equal sectors round the centre, how many hold points of the
    /// band (a circle through a short arc is poorly determined).
    pub sectors: usize,
}

/// Bounds of the search in [`hollow_circle`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct CircleSearch {
    /// Half-width of the band of points on the circle.
    pub band: f64,
    /// Smallest and largest radius.
    pub r_min: f64,
    pub r_max: f64,
    /// Largest distance of the centre from the origin of the section.
    pub max_offset: f64,
}

/// Circumcircle of three points; `None` when they are (nearly) collinear.
fn circumcircle(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<([f64; 2], f64)> {
    let (bx, by) = (b[0] - a[0], b[1] - a[1]);
    let (cx, cy) = (c[0] - a[0], c[1] - a[1]);
    let d = 2.0 * (bx * cy - by * cx);
    let scale = (bx * bx + by * by).max(cx * cx + cy * cy);
    // Also rejects NaN.
    if d.is_nan() || d.abs() <= 1e-9 * scale {
        return None;
    }
    let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
    let ux = (cy * b2 - by * c2) / d;
    let uy = (bx * c2 - cx * b2) / d;
    Some(([a[0] + ux, a[1] + uy], ux.hypot(uy)))
}

/// Score of a circle: points on it, minus twice the points inside it.
fn score(p: &[[f64; 2]], c: [f64; 2], r: f64, band: f64) -> (i64, usize) {
    // Squared distances against squared bounds (no square roots).
    let lo = (r - band).max(0.0);
    let (lo2, hi2) = (lo * lo, (r + band) * (r + band));
    let (mut on, mut inside) = (0usize, 0usize);
    for q in p {
        let (x, y) = (q[0] - c[0], q[1] - c[1]);
        let d2 = x * x + y * y;
        if d2 < lo2 {
            inside += 1;
        } else if d2 <= hi2 {
            on += 1;
        }
    }
    (on as i64 - 2 * inside as i64, on)
}

/// Least-squares (Kåsa) circle through 2-D points (given relative to a
/// point near their centre, for conditioning): solves x² + y² = a x + b y
/// + d. `None` with fewer than `min` points or a degenerate fit.
pub(crate) fn kasa(p: impl IntoIterator<Item = [f64; 2]>, min: usize) -> Option<([f64; 2], f64)> {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = nalgebra::Vector3::zeros();
    let mut k = 0;
    for [x, y] in p {
        let row = nalgebra::Vector3::new(x, y, 1.0);
        m += row * row.transpose();
        rhs += row * (x * x + y * y);
        k += 1;
    }
    if k < min {
        return None;
    }
    let s = m.lu().solve(&rhs)?;
    let (cx, cy) = (0.5 * s.x, 0.5 * s.y);
    let r2 = s.z + cx * cx + cy * cy;
    (r2 > 0.0 && r2.is_finite()).then(|| ([cx, cy], r2.sqrt()))
}

/// Kåsa circle through the points within `band` of `(c, r)`.
fn refit(p: &[[f64; 2]], c: [f64; 2], r: f64, band: f64) -> Option<([f64; 2], f64)> {
    let near = p
        .iter()
        .map(|q| [q[0] - c[0], q[1] - c[1]])
        .filter(|&[x, y]| ((x * x + y * y).sqrt() - r).abs() <= band);
    let (d, r2) = kasa(near, 6)?;
    Some(([c[0] + d[0], c[1] + d[1]], r2))
}

/// The hollow circle of a cross-section's points (module docs), searched
/// from `init` (centre, radius) with `tries` random three-point circles;
/// deterministic for given points. `None` with fewer than 8 points or no
/// circle within the bounds.
pub(crate) fn hollow_circle(
    p: &[[f64; 2]],
    init: ([f64; 2], f64),
    bounds: &CircleSearch,
    tries: usize,
) -> Option<Circle> {
    let n = p.len();
    if n < 8 {
        return None;
    }
    let ok = |c: [f64; 2], r: f64| {
        r.is_finite()
            && r >= bounds.r_min
            && r <= bounds.r_max
            && c[0].hypot(c[1]) <= bounds.max_offset
    };
    let mut best: Option<(i64, [f64; 2], f64)> = None;
    let mut consider = |c: [f64; 2], r: f64| {
        if ok(c, r) {
            let (s, _) = score(p, c, r, bounds.band);
            if best.is_none_or(|b| s > b.0) {
                best = Some((s, c, r));
            }
        }
    };
    consider(init.0, init.1);
    // SplitMix64 over the point count: the same points give the same circle.
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ n as u64;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    };
    for _ in 0..tries {
        let (i, j, k) = (next(), next(), next());
        if i == j || j == k || i == k {
            continue;
        }
        if let Some((c, r)) = circumcircle(p[i], p[j], p[k]) {
            consider(c, r);
        }
    }
    let (_, mut c, mut r) = best?;
    // The search's band may be narrower than the noise, and its penalty
    // on points inside shrinks the circle into the noisy ring: refit on a
    // band three robust deviations wide (at least the search's), with the
    // radius the mean distance of the band's points.
    let mut band = bounds.band;
    for _ in 0..3 {
        let dev: Vec<f64> = p
            .iter()
            .map(|q| (q[0] - c[0]).hypot(q[1] - c[1]) - r)
            .filter(|d| d.abs() <= 2.0 * band)
            .map(f64::abs)
            .collect();
        if let Some(mad) = super::stats::median(&dev) {
            band = (3.0 * 1.4826 * mad)
                .max(bounds.band)
                .min((0.5 * r).max(bounds.band));
        }
        match refit(p, c, r, band) {
            Some((c2, _)) => {
                let d: Vec<f64> = p
                    .iter()
                    .map(|q| (q[0] - c2[0]).hypot(q[1] - c2[1]))
                    .filter(|d| (d - r).abs() <= band)
                    .collect();
                if d.len() < 6 {
                    break;
                }
                let r2 = d.iter().sum::<f64>() / d.len() as f64;
                if !ok(c2, r2) {
                    break;
                }
                (c, r) = (c2, r2);
            }
            None => break,
        }
    }
    let (_, on) = score(p, c, r, band);
    let mut occupied = [false; 12];
    for q in p {
        let (x, y) = (q[0] - c[0], q[1] - c[1]);
        if ((x * x + y * y).sqrt() - r).abs() <= band {
            let a = y.atan2(x) + std::f64::consts::PI;
            occupied[((a / std::f64::consts::TAU * 12.0) as usize).min(11)] = true;
        }
    }
    let sectors = occupied.iter().filter(|&&o| o).count();
    Some(Circle { c, r, on, sectors })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn a_ring_with_a_petiole_beside_it() {
        // A stem section (radius 1.3 at (0.4, -0.2), noise 0.03, 120
        // points) and a petiole's section beside it (radius 0.3 at 1.9
        // from the stem's centre, 60 points): the centroid of all points
        // sits 0.3 off the axis and a plain circle fit bends towards the
        // petiole; the hollow circle is the stem.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut p = Vec::new();
        let (cx, cy) = (0.4, -0.2);
        for _ in 0..120 {
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            let r = 1.3 + 0.03 * (rng.random::<f64>() - 0.5) * 2.0;
            p.push([cx + r * a.cos(), cy + r * a.sin()]);
        }
        for _ in 0..60 {
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            p.push([cx + 1.9 + 0.3 * a.cos(), cy + 0.3 * a.sin()]);
        }
        let m = [
            p.iter().map(|q| q[0]).sum::<f64>() / p.len() as f64,
            p.iter().map(|q| q[1]).sum::<f64>() / p.len() as f64,
        ];
        assert!((m[0] - cx).hypot(m[1] - cy) > 0.25);
        let (plain, _) = refit(&p, m, 1.0, f64::INFINITY).unwrap();
        assert!((plain[0] - cx).hypot(plain[1] - cy) > 0.1, "{plain:?}");
        let b = CircleSearch {
            band: 0.06,
            r_min: 0.2,
            r_max: 4.0,
            max_offset: 3.0,
        };
        let c = hollow_circle(&p, (m, 1.0), &b, 300).unwrap();
        assert!((c.c[0] - cx).hypot(c.c[1] - cy) < 0.02, "{c:?}");
        assert!((c.r - 1.3).abs() < 0.02, "{c:?}");
        assert!(c.on >= 110, "{c:?}");
        assert_eq!(c.sectors, 12, "{c:?}");
        // Deterministic.
        assert_eq!(hollow_circle(&p, (m, 1.0), &b, 300), Some(c));
        // Too few points, or no circle within the bounds.
        assert_eq!(hollow_circle(&p[..7], (m, 1.0), &b, 300), None);
        let tight = CircleSearch { r_max: 0.1, ..b };
        assert_eq!(hollow_circle(&p, (m, 1.0), &tight, 300), None);
    }

    /// A random stem section: a noisy arc of 200–360° of a circle, 0–2
    /// petiole sections beside it and a few scattered points outside.
    fn section(rng: &mut ChaCha8Rng) -> (Vec<[f64; 2]>, [f64; 2], f64) {
        let c = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];
        let r: f64 = rng.random_range(0.2..2.0);
        let tau = std::f64::consts::TAU;
        let (a0, span) = (
            rng.random_range(0.0..tau),
            rng.random_range(200f64..360.0).to_radians(),
        );
        let mut p = Vec::new();
        for _ in 0..rng.random_range(80..200) {
            let a = a0 + rng.random_range(0.0..span);
            let rr = r * (1.0 + 0.02 * (rng.random::<f64>() - 0.5) * 2.0);
            p.push([c[0] + rr * a.cos(), c[1] + rr * a.sin()]);
        }
        for _ in 0..rng.random_range(0..3) {
            let (a, d) = (rng.random_range(0.0..tau), r * rng.random_range(1.3..2.0));
            let pr = r * rng.random_range(0.2..0.35);
            for _ in 0..rng.random_range(20..50) {
                let b = rng.random_range(0.0..tau);
                p.push([
                    c[0] + d * a.cos() + pr * b.cos(),
                    c[1] + d * a.sin() + pr * b.sin(),
                ]);
            }
        }
        for _ in 0..5 {
            let (a, d) = (rng.random_range(0.0..tau), r * rng.random_range(1.5..3.0));
            p.push([c[0] + d * a.cos(), c[1] + d * a.sin()]);
        }
        (p, c, r)
    }

    #[test]
    fn random_sections_and_their_similar_copies() {
        // 40 random sections, searched from a guess 20 % off in radius and
        // 0.3 r off in centre: the stem's circle within 5 % of its radius.
        // A rotated, scaled and shifted copy of a section (guess and
        // bounds moved with it) gives the moved circle.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for case in 0..40 {
            let (p, c, r) = section(&mut rng);
            let init = ([c[0] + 0.3 * r, c[1] - 0.1 * r], 1.2 * r);
            let b = CircleSearch {
                band: 0.03 * r,
                r_min: 0.3 * init.1,
                r_max: 3.0 * init.1,
                max_offset: 2.0 * init.1,
            };
            // Bounds are about the section's origin: shift it to the guess.
            let shift = |q: &[f64; 2]| [q[0] - init.0[0], q[1] - init.0[1]];
            let local: Vec<[f64; 2]> = p.iter().map(shift).collect();
            let h = hollow_circle(&local, ([0.0, 0.0], init.1), &b, 300).unwrap();
            let (hx, hy) = (h.c[0] + init.0[0], h.c[1] + init.0[1]);
            let e = (hx - c[0]).hypot(hy - c[1]).max((h.r - r).abs());
            assert!(e < 0.05 * r, "case {case}: {h:?} vs {c:?} r {r}");
            let (th, k, t): (f64, f64, [f64; 2]) = (
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.1..10.0),
                [3.0, -7.0],
            );
            let (cs, sn) = (th.cos(), th.sin());
            let mv = |q: &[f64; 2]| {
                [
                    k * (cs * q[0] - sn * q[1]) + t[0],
                    k * (sn * q[0] + cs * q[1]) + t[1],
                ]
            };
            let moved: Vec<[f64; 2]> = local.iter().map(mv).collect();
            let bm = CircleSearch {
                band: k * b.band,
                r_min: k * b.r_min,
                r_max: k * b.r_max,
                max_offset: k * b.max_offset,
            };
            let hm = hollow_circle(
                &moved
                    .iter()
                    .map(|q| [q[0] - t[0], q[1] - t[1]])
                    .collect::<Vec<_>>(),
                ([0.0, 0.0], k * init.1),
                &bm,
                300,
            )
            .unwrap();
            let want = mv(&h.c);
            let e = (hm.c[0] + t[0] - want[0]).hypot(hm.c[1] + t[1] - want[1]);
            assert!(
                e < 0.01 * k * r && (hm.r - k * h.r).abs() < 0.01 * k * r,
                "case {case}: {hm:?}"
            );
        }
    }
}
