//! Numerical quadrature used for the ground-truth areas: Gauss–Legendre rules
//! (smooth integrands) and tanh–sinh (double-exponential) quadrature, which
//! converges exponentially even with the square-root-type endpoint behaviour
//! of leaf width profiles at the stipule and apex.

/// Gauss–Legendre nodes and weights on `[-1, 1]` (Newton iteration on the
/// Legendre recurrence, accurate to rounding).
pub(crate) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    let m = n.div_ceil(2);
    for i in 0..m {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, 0.0);
            for j in 0..n {
                let p2 = p1;
                p1 = p0;
                p0 = ((2 * j + 1) as f64 * z * p1 - j as f64 * p2) / (j + 1) as f64;
            }
            dp = n as f64 * (z * p0 - p1) / (z * z - 1.0);
            let dz = p0 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        x[i] = -z;
        x[n - 1 - i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
        w[n - 1 - i] = w[i];
    }
    (x, w)
}

/// Result of an adaptive integration.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Integral {
    /// The finest estimate.
    pub value: f64,
    /// |finest − previous| estimate, a (pessimistic) error estimate.
    pub error: f64,
}

/// tanh–sinh quadrature of `f` over `(0, 1)`, refining the step by halves
/// until two successive levels agree to `rel_tol` (or `max_level` is hit).
/// `f` is never evaluated at the endpoints. The abscissae are truncated at
/// |t| ≤ 3, where the weights are below 1e-13 of the central one.
pub(crate) fn tanh_sinh<F: Fn(f64) -> f64>(f: F, rel_tol: f64, max_level: u32) -> Integral {
    const T_MAX: f64 = 3.0;
    let half_pi = std::f64::consts::FRAC_PI_2;
    let node = |t: f64| -> (f64, f64) {
        let v = half_pi * t.sinh();
        let e = (-2.0 * v.abs()).exp();
        // u = 1/(1+e^{-2v}); computed to full relative precision near both ends.
        let small = e / (1.0 + e); // the endpoint-near value
        let u = if v >= 0.0 { 1.0 - small } else { small };
        let uu = small * (1.0 - small); // u (1 − u)
        (u, half_pi * t.cosh() * 2.0 * uu)
    };
    let mut h = 0.5;
    // Level 0: nodes at multiples of h.
    let mut sum = {
        let (u, w) = node(0.0);
        let mut s = w * f(u);
        let mut k = 1;
        while k as f64 * h <= T_MAX {
            let t = k as f64 * h;
            for tt in [t, -t] {
                let (u, w) = node(tt);
                if u > 0.0 && u < 1.0 {
                    s += w * f(u);
                }
            }
            k += 1;
        }
        s
    };
    let mut prev = sum * h;
    let mut err = f64::INFINITY;
    for _level in 1..=max_level {
        h *= 0.5;
        // New nodes: odd multiples of h.
        let mut k = 1;
        while k as f64 * h <= T_MAX {
            let t = k as f64 * h;
            for tt in [t, -t] {
                let (u, w) = node(tt);
                if u > 0.0 && u < 1.0 {
                    sum += w * f(u);
                }
            }
            k += 2;
        }
        let est = sum * h;
        err = (est - prev).abs();
        prev = est;
        if err <= rel_tol * est.abs() {
            break;
        }
    }
    Integral {
        value: prev,
        error: err,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials() {
        for n in [2, 5, 16, 33] {
            let (x, w) = gauss_legendre(n);
            let s: f64 = w.iter().sum();
            assert!((s - 2.0).abs() < 1e-13, "{n}");
            // ∫ x^(2n−2) over [-1,1] = 2/(2n−1)
            let k = 2 * n - 2;
            let v: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(k as i32)).sum();
            assert!((v - 2.0 / (k as f64 + 1.0)).abs() < 1e-12, "{n}");
        }
    }

    #[test]
    fn tanh_sinh_handles_endpoint_singularities() {
        // ∫0^1 sqrt(u (1−u)) du = π/8
        let r = tanh_sinh(|u| (u * (1.0 - u)).sqrt(), 1e-13, 12);
        assert!(
            (r.value - std::f64::consts::PI / 8.0).abs() < 1e-12,
            "{r:?}"
        );
        // ∫0^1 u^0.3 (1−u)^0.6 du = B(1.3, 1.6)
        let r = tanh_sinh(|u| u.powf(0.3) * (1.0 - u).powf(0.6), 1e-13, 12);
        assert!((r.value - 0.438_833_071_463_988_6).abs() < 1e-12, "{r:?}");
        // Integrable singularities lose the tail beyond the truncation (~3e-7 here).
        let r = tanh_sinh(|u| u.powf(-0.5), 1e-12, 12);
        assert!((r.value - 2.0).abs() < 1e-6, "{r:?}");
    }
}
