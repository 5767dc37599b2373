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
        fine_coherence: num("--coh", PoissonOptions::default().fine_coherence),
        noise_cells: num("--nc", PoissonOptions::default().noise_cells),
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
        ("rect", vec![]),
        ("rect-tilted", vec![]),
        ("cylinder-tilted", vec![]),
    ];
    let verbose = args.iter().any(|a| a == "--verbose");
    let extra = args.iter().any(|a| a == "--controls");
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
        if verbose {
            strips(
                &opts,
                &pts,
                |q| (r * q.y.atan2(q.x), q.z),
                r * span,
                h,
                "cylinder",
            );
        }
        // Controls: the same patch unrolled flat (axis-aligned and tilted),
        // and the cylinder tilted against the grid.
        for (k, name) in [(4usize, "rect"), (5, "rect-tilted"), (6, "cylinder-tilted")] {
            if !extra {
                break;
            }
            let rot = if k == 4 {
                nalgebra::Rotation3::identity()
            } else {
                nalgebra::Rotation3::from_euler_angles(0.4, -0.3, 0.2)
            };
            let mut g = Rng(seed + 1);
            let pts: Vec<Point3<f64>> = (0..n)
                .map(|_| {
                    let (t, z) = (span * g.next(), h * g.next());
                    let rr = r + noise * g.gauss();
                    let p = if k == 6 {
                        Vector3::new(rr * t.cos(), rr * t.sin(), z)
                    } else {
                        Vector3::new(3.0 + rr - r, r * t, z)
                    };
                    Point3::from(rot * p)
                })
                .collect();
            rows[k].1.push(area(&pts) / (r * span * h) - 1.0);
            if verbose {
                let inv = rot.inverse();
                if k == 6 {
                    strips(
                        &opts,
                        &pts,
                        |q| {
                            let q = inv * q;
                            (r * q.y.atan2(q.x), q.z)
                        },
                        r * span,
                        h,
                        name,
                    );
                } else {
                    strips(
                        &opts,
                        &pts,
                        |q| {
                            let q = inv * q;
                            (q.y, q.z)
                        },
                        r * span,
                        h,
                        name,
                    );
                }
            }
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
        if v.is_empty() {
            continue;
        }
        let s: Vec<String> = v.iter().map(|x| format!("{:+.2}", 100.0 * x)).collect();
        println!(
            "{name:<18} mean {:+.2} %  [{}]",
            100.0 * v.iter().sum::<f64>() / v.len() as f64,
            s.join(" ")
        );
    }
}

/// Where a patch's extra trimmed area lies: `uv` maps a point to the
/// patch's own coordinates (`[0, uw] × [0, vh]` is the true patch).
/// Prints the interior error and, per edge, the excess area of the 10 %
/// strip and the mesh area outside the patch by distance beyond its edge
/// (in units of the median spacing).
fn strips(
    opts: &AreaOptions,
    pts: &[Point3<f64>],
    uv: impl Fn(&Point3<f64>) -> (f64, f64),
    uw: f64,
    vh: f64,
    name: &str,
) {
    let mut o = opts.clone();
    o.keep_meshes = true;
    let la = leaf_area(1, pts, Point3::origin(), Vector3::z(), &o).unwrap();
    let m = la.mesh.unwrap();
    let vp = &m.vertices.positions;
    let spacing = (uw * vh / pts.len() as f64).sqrt();
    let (mut inner, mut e) = (0.0, [0.0f64; 4]);
    let mut beyond = [0.0f64; 8];
    for f in &m.faces {
        let (a, b, c) = (vp[f[0] as usize], vp[f[1] as usize], vp[f[2] as usize]);
        let ar = 0.5 * (b - a).cross(&(c - a)).norm();
        let cen = Point3::from((a.coords + b.coords + c.coords) / 3.0);
        let (u, v) = uv(&cen);
        let out = (-u).max(u - uw).max(-v).max(v - vh);
        if out > 0.0 {
            let k = ((out / spacing / 0.5) as usize).min(7);
            beyond[k] += ar;
        }
        let (ui, vi) = (u > 0.1 * uw && u < 0.9 * uw, v > 0.1 * vh && v < 0.9 * vh);
        if ui && vi {
            inner += ar;
        } else if !vi && v < 0.5 * vh {
            e[0] += ar;
        } else if !vi {
            e[1] += ar;
        } else if u < 0.5 * uw {
            e[2] += ar;
        } else {
            e[3] += ar;
        }
    }
    let (vt, ut) = (uw * 0.1 * vh, 0.1 * uw * 0.8 * vh);
    let b: Vec<String> = beyond.iter().map(|x| format!("{x:.3}")).collect();
    println!(
        "  {name}: interior {:+.2} %; excess at v = 0, v = h {:+.3} {:+.3}, at u = 0, u = w {:+.3} {:+.3}; \
         outside by 0.5 spacings ({spacing:.4}): [{}]",
        100.0 * (inner / (0.64 * uw * vh) - 1.0),
        e[0] - vt,
        e[1] - vt,
        e[2] - ut,
        e[3] - ut,
        b.join(" ")
    );
}
