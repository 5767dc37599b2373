//! Trimmed-area error on the geometry shapes of `tests/integration/mesh.rs`
//! (flat disc, cylinder patch, sphere cap; closed sphere untrimmed) with
//! options from the command line, several seeds and densities.
//!
//! ```text
//! cargo run --release -p plantscan-core --example shape_eval -- \
//!     [--spn 1.5] [--alpha 4] [--trim 0.5] [--seeds 1,2,3] [--n 8000] [--noise 0.01]
//! ```

use nalgebra::{Point3, Vector3};
use plantscan_core::mesh::{
    estimate_normals, leaf_area, reconstruct, AreaOptions, NormalOptions, PoissonOptions,
    TrimOptions,
};
use std::f64::consts::PI;

/// Deterministic uniform numbers in [0, 1) (splitmix64), as the tests.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let num = |k: &str, d: f64| get(k).and_then(|s| s.parse().ok()).unwrap_or(d);
    let seeds: Vec<u64> = get("--seeds")
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or(vec![1, 2, 3]);
    let n = num("--n", 8000.0) as usize;
    let noise = num("--noise", 0.01);
    let poisson = PoissonOptions {
        samples_per_node: num("--spn", PoissonOptions::default().samples_per_node),
        point_weight: num("--alpha", PoissonOptions::default().point_weight),
        ..Default::default()
    };
    let opts = AreaOptions {
        poisson: poisson.clone(),
        trim: TrimOptions {
            threshold: num("--trim", TrimOptions::default().threshold),
            ..Default::default()
        },
        ..Default::default()
    };
    let area = |pts: &[Point3<f64>]| {
        leaf_area(1, pts, Point3::origin(), Vector3::z(), &opts)
            .unwrap()
            .area
            .unwrap_or(f64::NAN)
    };
    println!(
        "n {n} noise {noise} {poisson:?} trim {:?}",
        opts.trim.threshold
    );
    let mut rows: Vec<(&str, Vec<f64>)> = vec![
        ("disc", vec![]),
        ("cylinder", vec![]),
        ("cap", vec![]),
        ("sphere(untrimmed)", vec![]),
    ];
    for &seed in &seeds {
        // Disc r = 5, tilted.
        let mut g = Rng(seed);
        let r = 5.0;
        let pts: Vec<Point3<f64>> = (0..n)
            .map(|_| {
                let (a, t) = (r * g.next().sqrt(), 2.0 * PI * g.next());
                let p = Vector3::new(a * t.cos(), a * t.sin(), noise * g.gauss());
                let rot = nalgebra::Rotation3::from_euler_angles(0.4, -0.3, 0.2);
                Point3::new(1.0, 2.0, 3.0) + rot * p
            })
            .collect();
        rows[0].1.push(area(&pts) / (PI * r * r) - 1.0);
        // Cylinder patch.
        let (r, span, h) = (3.0, 2.0 * PI / 3.0, 6.0);
        let mut g = Rng(seed + 1);
        let pts: Vec<Point3<f64>> = (0..n)
            .map(|_| {
                let (t, z) = (span * g.next(), h * g.next());
                let rr = r + noise * g.gauss();
                Point3::new(rr * t.cos(), rr * t.sin(), z)
            })
            .collect();
        rows[1].1.push(area(&pts) / (r * span * h) - 1.0);
        {
            // Where the cylinder's extra area lies.
            let mut o = opts.clone();
            o.keep_meshes = true;
            let la = leaf_area(1, &pts, Point3::origin(), Vector3::z(), &o).unwrap();
            let m = la.mesh.unwrap();
            let vp = &m.vertices.positions;
            let (mut inner, mut rsum, mut asum) = (0.0, 0.0, 0.0);
            let (mut zlo, mut zhi, mut tlo, mut thi) = (0.0, 0.0, 0.0, 0.0);
            for f in &m.faces {
                let (a, b, c) = (vp[f[0] as usize], vp[f[1] as usize], vp[f[2] as usize]);
                let ar = 0.5 * (b - a).cross(&(c - a)).norm();
                let cen = (a.coords + b.coords + c.coords) / 3.0;
                let rr = (cen.x * cen.x + cen.y * cen.y).sqrt();
                let t = cen.y.atan2(cen.x);
                rsum += rr * ar;
                asum += ar;
                let (ti, zi) = (
                    t > 0.1 * span && t < 0.9 * span,
                    cen.z > 0.1 * h && cen.z < 0.9 * h,
                );
                if ti && zi {
                    inner += ar;
                } else if !zi && cen.z < 0.5 * h {
                    zlo += ar;
                } else if !zi {
                    zhi += ar;
                } else if t < 0.5 * span {
                    tlo += ar;
                } else {
                    thi += ar;
                }
            }
            // Truth of each strip: z strips r·span·0.1h, t strips r·0.1span·0.8h.
            let (zt, tt) = (r * span * 0.1 * h, r * 0.1 * span * 0.8 * h);
            println!(
                "  cylinder seed {seed}: area-weighted mean radius {:.4} (true {r}); interior {:+.2} %; \
                 excess area at the arc edges (z = 0, h) {:+.3} {:+.3}, at the straight edges {:+.3} {:+.3}",
                rsum / asum,
                100.0 * (inner / (r * 0.8 * span * 0.8 * h) - 1.0),
                zlo - zt,
                zhi - zt,
                tlo - tt,
                thi - tt
            );
        }
        // Sphere cap.
        let (r, theta) = (4.0, PI / 3.0);
        let mut g = Rng(seed + 2);
        let pts: Vec<Point3<f64>> = (0..n)
            .map(|_| {
                let z = theta.cos() + (1.0 - theta.cos()) * g.next();
                let t = 2.0 * PI * g.next();
                let s = (1.0 - z * z).sqrt();
                let rr = r + noise * g.gauss();
                Point3::new(rr * s * t.cos(), rr * s * t.sin(), rr * z)
            })
            .collect();
        rows[2]
            .1
            .push(area(&pts) / (2.0 * PI * r * r * (1.0 - theta.cos())) - 1.0);
        // Closed sphere, untrimmed, depth 7.
        let r = 2.0;
        let mut g = Rng(seed + 3);
        let pts: Vec<Point3<f64>> = (0..30_000)
            .map(|_| {
                let z = 2.0 * g.next() - 1.0;
                let t = 2.0 * PI * g.next();
                let s = (1.0 - z * z).sqrt();
                Point3::new(r * s * t.cos() - 3.0, r * s * t.sin(), r * z + 7.0)
            })
            .collect();
        let oc = estimate_normals(&pts, &NormalOptions::default()).unwrap();
        let pm = reconstruct(
            &oc,
            &PoissonOptions {
                depth: 7,
                ..poisson.clone()
            },
        )
        .unwrap();
        rows[3].1.push(pm.mesh.area() / (4.0 * PI * r * r) - 1.0);
    }
    for (name, v) in rows {
        let s: Vec<String> = v.iter().map(|x| format!("{:+.2}", 100.0 * x)).collect();
        println!(
            "{name:<18} mean {:+.2} %  [{}]",
            100.0 * v.iter().sum::<f64>() / v.len() as f64,
            s.join(" ")
        );
    }
}
