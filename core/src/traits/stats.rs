//! Small statistics used to place the ends of sampled curves: where does a
//! leaf (or a cross-section) really end, given that the last sampled point
//! falls short of the true end (sampling gap) or beyond it (noise)?

use crate::numeric::ln_gamma;

/// Complementary error function (Numerical Recipes `erfcc`, |error| < 1.2e-7).
pub(crate) fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// `G(z) = φ(z) − z·Φc(z)`: the expected number of points beyond position
/// `e + σz` for unit linear density and unit noise, divided by σ.
fn g_tail(z: f64) -> f64 {
    let phi = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let phic = 0.5 * erfc(z / std::f64::consts::SQRT_2);
    (phi - z * phic).max(0.0)
}

/// Expected distance from the last sampled point to the true end of a
/// segment sampled with uniform linear density `lambda` (points per unit
/// length) and blurred by gaussian noise of standard deviation `sigma`
/// along the segment: `E[e − max]`. Positive = the last point falls short
/// (the sampling gap `1/λ` when `σ = 0`), negative = noise carries it
/// beyond the end.
pub(crate) fn expected_gap(lambda: f64, sigma: f64) -> f64 {
    if !(lambda > 0.0 && lambda.is_finite()) {
        return 0.0;
    }
    let mu = lambda * sigma;
    if mu.is_nan() || mu <= 1e-3 {
        return 1.0 / lambda;
    }
    // E[(max − e)/σ] = ∫₀^∞ (1 − e^{−μG}) dz − ∫_{−∞}^0 e^{−μG} dz.
    let hi = 8.0;
    let lo = -(12.0 / mu + 8.0);
    let steps = 2000;
    let h = (hi - lo) / steps as f64;
    let mut acc = 0.0;
    for s in 0..=steps {
        let z = lo + h * s as f64;
        let e = (-mu * g_tail(z)).exp();
        let f = if z >= 0.0 { 1.0 - e } else { -e };
        let wgt = if s == 0 || s == steps { 0.5 } else { 1.0 };
        acc += wgt * f;
    }
    -acc * h * sigma
}

/// Where the sampled values `s` really end on the high side, from the
/// order statistics of the largest ones. Points are taken as a Poisson
/// process whose expected count beyond `E − d` grows as `c·d^α` near the
/// end (α = 1 for a blunt end, 1 + q for a tip whose width shrinks as
/// `d^q`); the k-th largest value then has expectation
/// `E − a·Γ(k + 1/α)/Γ(k)`. The values within 3σ of the largest are left
/// out (gaussian noise of σ carries them beyond the end); the model is
/// fitted to the others among the largest values within 15 % of the range
/// of the end (at least 40 or a tenth of all, at most 400), by weighted least squares (weights `1/k`), for α on a grid in
/// [1, 4], keeping the best. Returns `(E, α)`; `E` is clamped to
/// `[s₁ − 3σ, s₁ + (s₁ − s_K)]`. `None` with fewer than 5 values.
pub(crate) fn fit_end(s: &[f64], sigma: f64) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = s.iter().copied().filter(|x| x.is_finite()).collect();
    if v.len() < 5 {
        return None;
    }
    v.sort_unstable_by(|a, b| b.total_cmp(a));
    let s1 = v[0];
    let range = s1 - v[v.len() - 1];
    let span = (0.15 * range).max(6.0 * sigma);
    let k = v
        .partition_point(|&x| x >= s1 - span)
        .max(40.min(v.len() / 10))
        .clamp(5, 400.min(v.len()));
    let top = &v[..k];
    let sk = top[k - 1];
    if s1.is_nan() || s1 <= sk {
        return Some((s1, 1.0));
    }
    let k0 = top
        .partition_point(|&x| x > s1 - 3.0 * sigma)
        .min(k.saturating_sub(5));
    let mut best: Option<(f64, f64, f64)> = None;
    let mut alpha = 1.0;
    while alpha <= 4.0 + 1e-9 {
        let ia = 1.0 / alpha;
        let (mut sw, mut sg, mut ss, mut sgg, mut sgs) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let gs: Vec<f64> = (1..=k)
            .map(|j| (ln_gamma(j as f64 + ia) - ln_gamma(j as f64)).exp())
            .collect();
        for j in k0..k {
            let (g, y) = (gs[j], top[j]);
            let w = 1.0 / (j + 1) as f64;
            sw += w;
            sg += w * g;
            ss += w * y;
            sgg += w * g * g;
            sgs += w * g * y;
        }
        let det = sw * sgg - sg * sg;
        if det > 0.0 {
            let slope = (sw * sgs - sg * ss) / det; // = −a
            let e = (ss - slope * sg) / sw;
            let res: f64 = (k0..k)
                .map(|j| (top[j] - e - slope * gs[j]).powi(2) / (j + 1) as f64)
                .sum();
            if slope < 0.0 && best.is_none_or(|b| res < b.0) {
                best = Some((res, e, alpha));
            }
        }
        alpha += 0.125;
    }
    let (_, e, a) = best?;
    Some((e.clamp(s1 - 3.0 * sigma, s1 + (s1 - sk)), a))
}

/// Median of a slice (NaN-free), `None` when empty.
pub(crate) fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut w = v.to_vec();
    w.sort_unstable_by(|a, b| a.total_cmp(b));
    let n = w.len();
    Some(if n % 2 == 1 {
        w[n / 2]
    } else {
        0.5 * (w[n / 2 - 1] + w[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn expected_gap_matches_simulation() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for &(lambda, sigma) in &[(20.0f64, 0.0f64), (20.0, 0.05), (50.0, 0.05), (5.0, 0.3)] {
            let len = 4.0;
            let n = (lambda * len) as usize;
            let noise = Normal::new(0.0, sigma.max(1e-12)).unwrap();
            let trials = 4000;
            let mut acc = 0.0;
            for _ in 0..trials {
                let mut m = f64::NEG_INFINITY;
                for _ in 0..n {
                    let x = rng.random::<f64>() * len + noise.sample(&mut rng);
                    m = m.max(x);
                }
                acc += len - m;
            }
            let sim = acc / trials as f64;
            let model = expected_gap(lambda, sigma);
            assert!(
                (sim - model).abs() < 0.08 / lambda + 0.01 * sigma,
                "λ {lambda} σ {sigma}: simulated {sim}, model {model}"
            );
        }
    }

    #[test]
    fn fit_end_removes_the_gap_bias_of_a_pointed_tip() {
        // Points uniform on a triangle-like tip (width ∝ d, α = 2), end at
        // 10: the largest value falls short by ~0.44 on average; the fit
        // must remove most of that bias.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (mut fit, mut raw) = (0.0, 0.0);
        let trials = 400;
        for _ in 0..trials {
            let s: Vec<f64> = (0..400)
                .map(|_| 10.0 - 10.0 * rng.random::<f64>().sqrt())
                .collect();
            raw += s.iter().copied().fold(f64::MIN, f64::max) - 10.0;
            fit += fit_end(&s, 0.0).unwrap().0 - 10.0;
        }
        let (fit, raw) = (fit / trials as f64, raw / trials as f64);
        assert!(raw < -0.3, "raw bias {raw}");
        assert!(
            fit.abs() < 0.3 * raw.abs(),
            "fit bias {fit} vs raw bias {raw}"
        );
    }
}
