//! Per-leaf diagnosis of the trimmed Poisson area against the exact leaf
//! surface of the synthetic truth: how much of the true blade the trimmed
//! mesh covers (and where the uncovered part lies: margin, base, apex,
//! interior), how much mesh lies off the true surface, and the mesh area
//! over the covered truth area (< 1: the surface is smoothed flat). The
//! truth is a 240 × 120 lattice on the exact blade `LeafSurface` with area
//! weights; "covered" = within half a Poisson cell + 3 σ of the trimmed mesh.
//!
//! Columns: `err%` trimmed area vs truth, `clip%` after the density clip
//! only, `unc%` uncovered truth (margin band of 1.5 cells / base u < 0.05 /
//! apex u > 0.95 / inner), `off%` trimmed mesh area off the true surface,
//! `smooth` on-surface mesh area / covered truth area, `holes` filled,
//! `flip%` estimated normals whose sign disagrees with the true normal's
//! (after the best global sign).
//!
//! ```text
//! cargo run --release -p plantscan-core --example area_diag -- \
//!     [--species lettuce] [--seeds 1] [--points 20000] [--holes 0] [--noise 0.05]
//!     [--curl 1] [--trim 0.5] [--cell 1.0] [--spn 1.5] [--alpha 4]
//!     [--gap DEG] [--encr R] [--tilt DEG] [--true-normals] [--levels] [--map SEED:LEAF] [--dump DIR]
//! ```
//! `--true-normals` replaces the estimated normals by the exact ones;
//! `--map` prints a coverage map of one leaf in `(s, t)` (`.` covered, `t`
//! removed by trimming, `o` surface within 3× the tolerance, `X` missing);
//! `--dump` writes the trimmed meshes as PLY.

use nalgebra::{Point3, Vector3};
use plantscan_core::mesh::{
    enclosed_trim_density, estimate_normals, reconstruct, trim, AreaOptions, NormalOptions,
    Orientation, PoissonOptions, TrimOptions,
};
use plantscan_core::spatial::SpatialIndex;
use plantscan_core::synth::{self, Species, SynthOptions};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let num = |k: &str, d: f64| get(k).and_then(|s| s.parse().ok()).unwrap_or(d);
    let species: Species = get("--species")
        .and_then(|s| s.parse().ok())
        .unwrap_or(Species::Lettuce);
    let seeds: Vec<u64> = get("--seeds")
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or(vec![1]);
    let points = num("--points", 20000.0) as usize;
    let thr = num("--trim", 0.5);
    let cell = num("--cell", 1.0);
    let dump = get("--dump");
    println!(
        "{:>4} {:>3} {:>5} {:>2} {:>6} {:>8} {:>7} {:>7} | {:>6} {:>6} {:>6} {:>6} {:>6} | {:>6} {:>6} {:>5} {:>5}",
        "seed", "id", "pts", "d", "cell", "truth", "err%", "clip%", "unc%", "marg", "base", "apex",
        "inner", "off%", "smooth", "holes", "flip%"
    );
    let mut tot = [0.0f64; 8];
    for &seed in &seeds {
        let mut so = SynthOptions::preset(species, 0.7);
        so.seed = seed;
        so.target_points = Some(points);
        so.holes = num("--holes", 0.0) as usize;
        so.noise = num("--noise", 0.05);
        so.curl = num("--curl", 1.0);
        so.ground = false;
        let plant = synth::generate(&so).expect("synth");
        let up = plant.truth.frame.up;
        for tr in &plant.truth.leaves {
            let pts: Vec<Point3<f64>> = plant
                .cloud
                .positions
                .iter()
                .zip(&plant.leaf)
                .filter(|(_, &l)| l == tr.id)
                .map(|(p, _)| *p)
                .collect();
            if pts.len() < 20 {
                continue;
            }
            let index = SpatialIndex::new(&pts);
            let spacing = index.spacing_stats_sampled(20_000).median;
            let (lo, hi) = pts.iter().fold(
                (
                    Vector3::repeat(f64::INFINITY),
                    Vector3::repeat(f64::NEG_INFINITY),
                ),
                |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
            );
            let po = PoissonOptions {
                samples_per_node: num("--spn", 1.5),
                point_weight: num("--alpha", 4.0),
                fine_coherence: num("--coh", PoissonOptions::default().fine_coherence),
                noise_cells: num("--nc", PoissonOptions::default().noise_cells),
                ..Default::default()
            };
            let extent = (hi - lo).max();
            let cells = extent * po.scale / (cell * spacing);
            let depth = (cells.max(1.0).log2().ceil() as u32).clamp(4, 8);
            let oc = estimate_normals(
                &pts,
                &NormalOptions {
                    k: 12,
                    orientation: Orientation::AwayFromAxis([up.x, up.y, up.z]),
                },
            )
            .expect("normals");
            // Orientation check against the true surface normal.
            let surf0 = tr.geometry.surface();
            let mut true_n = Vec::with_capacity(pts.len());
            let mut agree = 0usize;
            for (p, n) in pts.iter().zip(&oc.normals) {
                let pc = plant.truth.frame.point_to_cm(p);
                let (s, t, _) = surf0.closest_point(&pc);
                let h = 1e-4;
                let l = tr.geometry.length;
                let ps = surf0.point((s + h).min(l), t) - surf0.point((s - h).max(0.0), t);
                let pt = surf0.point(s, (t + h).min(1.0)) - surf0.point(s, (t - h).max(-1.0));
                let tn = ps.cross(&pt).try_normalize(1e-300).unwrap_or(*n);
                if tn.dot(n) > 0.0 {
                    agree += 1;
                }
                true_n.push(tn);
            }
            let flip = agree.min(pts.len() - agree) as f64 / pts.len() as f64;
            let oc = if args.iter().any(|a| a == "--true-normals") {
                let sign = if 2 * agree >= pts.len() { 1.0 } else { -1.0 };
                let mut o = oc.clone();
                o.normals = true_n.iter().map(|n| n * sign).collect();
                o
            } else {
                oc
            };
            let pm = reconstruct(
                &oc,
                &PoissonOptions {
                    depth,
                    full_depth: po.full_depth.min(depth),
                    ..po
                },
            )
            .expect("poisson");
            let ao = AreaOptions {
                enclosed_gap_deg: num("--gap", AreaOptions::default().enclosed_gap_deg),
                enclosed_radius: num("--encr", AreaOptions::default().enclosed_radius),
                enclosed_max_tilt_deg: num("--tilt", AreaOptions::default().enclosed_max_tilt_deg),
                trim: TrimOptions {
                    threshold: thr,
                    ..Default::default()
                },
                ..Default::default()
            };
            let density = enclosed_trim_density(&pm.mesh, &pm.density, &pts, pm.report.noise, &ao);
            let (tm, rep) = trim(
                &pm.mesh,
                &density,
                &TrimOptions {
                    threshold: thr,
                    ..Default::default()
                },
            )
            .expect("trim");
            let csize = pm.report.cell_size;
            if args.iter().any(|a| a == "--levels") {
                println!(
                    "report: cell {:.4} density depth {} iso {:.4} noise {:.4} (true {:.4}) splat {:?} levels {:?}",
                    pm.report.cell_size,
                    pm.report.density_depth,
                    pm.report.iso_value,
                    pm.report.noise,
                    so.noise * plant.truth.frame.scale,
                    pm.report.splat_samples,
                    pm.report
                        .levels
                        .iter()
                        .map(|l| (l.depth, l.iterations, l.residual))
                        .collect::<Vec<_>>()
                );
            }
            // Truth lattice with area weights.
            let surf = tr.geometry.surface();
            let l = tr.geometry.length;
            let (ns, nt) = (240usize, 120usize);
            let (ds, dt) = (l / ns as f64, 2.0 / nt as f64);
            let mut lat = Vec::with_capacity(ns * nt);
            let mut w = Vec::with_capacity(ns * nt);
            let mut cls = Vec::with_capacity(ns * nt);
            for i in 0..ns {
                let s = (i as f64 + 0.5) * ds;
                for j in 0..nt {
                    let t = -1.0 + (j as f64 + 0.5) * dt;
                    let ps = surf.point((s + 0.5 * ds).min(l), t)
                        - surf.point((s - 0.5 * ds).max(0.0), t);
                    let pt = surf.point(s, t + 0.5 * dt) - surf.point(s, t - 0.5 * dt);
                    lat.push(plant.truth.frame.point_to_model(&surf.point(s, t)));
                    w.push(ps.cross(&pt).norm() * plant.truth.frame.scale.powi(2));
                    let u = s / l;
                    let half_w = surf.half_width_at(s);
                    // Margin band: within 1.5 cells of the blade edge.
                    let edge = (1.0 - t.abs()) * half_w * plant.truth.frame.scale;
                    cls.push(if u < 0.05 {
                        1
                    } else if u > 0.95 {
                        2
                    } else if edge < 1.5 * csize {
                        0
                    } else {
                        3
                    });
                }
            }
            let truth = plant.truth.frame.area_to_model(tr.area);
            let wsum: f64 = w.iter().sum();
            // Mesh sample points: vertices + centroids.
            let mp = &tm.vertices.positions;
            let mut msample: Vec<Point3<f64>> = Vec::new();
            for f in &tm.faces {
                let c = (mp[f[0] as usize].coords
                    + mp[f[1] as usize].coords
                    + mp[f[2] as usize].coords)
                    / 3.0;
                msample.push(Point3::from(c));
            }
            let mi = SpatialIndex::new(&msample);
            let tol = 0.5 * csize + 3.0 * so.noise;
            let mut unc = [0.0f64; 4];
            let mut covered = 0.0;
            for ((p, wi), c) in lat.iter().zip(&w).zip(&cls) {
                let d = mi
                    .knn(p, 12)
                    .iter()
                    .map(|n| {
                        let f = tm.faces[n.index];
                        point_triangle(
                            p,
                            &mp[f[0] as usize],
                            &mp[f[1] as usize],
                            &mp[f[2] as usize],
                        )
                    })
                    .fold(f64::INFINITY, f64::min);
                if d > tol {
                    unc[*c] += wi;
                } else {
                    covered += wi;
                }
            }
            // Off-surface mesh area.
            let li = SpatialIndex::new(&lat);
            let (mut off, mut on) = (0.0, 0.0);
            for f in &tm.faces {
                let (a, b, c) = (mp[f[0] as usize], mp[f[1] as usize], mp[f[2] as usize]);
                let ar = 0.5 * (b - a).cross(&(c - a)).norm();
                let cen = Point3::from((a.coords + b.coords + c.coords) / 3.0);
                let d = li.nearest(&cen).map_or(f64::INFINITY, |n| n.distance);
                if d > tol {
                    off += ar;
                } else {
                    on += ar;
                }
            }
            if get("--map")
                .map(|m| m == format!("{seed}:{}", tr.id))
                .unwrap_or(false)
            {
                println!("geometry {:?}", tr.geometry);
                let up_ = &pm.mesh.vertices.positions;
                let mut us: Vec<Point3<f64>> = Vec::new();
                for f in &pm.mesh.faces {
                    us.push(Point3::from(
                        (up_[f[0] as usize].coords
                            + up_[f[1] as usize].coords
                            + up_[f[2] as usize].coords)
                            / 3.0,
                    ));
                }
                let ui = SpatialIndex::new(&us);
                let dist =
                    |idx: &SpatialIndex, m: &plantscan_core::cloud::Mesh, p: &Point3<f64>| {
                        let vp = &m.vertices.positions;
                        idx.knn(p, 12)
                            .iter()
                            .map(|n| {
                                let f = m.faces[n.index];
                                point_triangle(
                                    p,
                                    &vp[f[0] as usize],
                                    &vp[f[1] as usize],
                                    &vp[f[2] as usize],
                                )
                            })
                            .fold(f64::INFINITY, f64::min)
                    };
                // rows: s (every 6th), cols: t (every 4th)
                for i in (0..ns).step_by(6) {
                    let mut line = String::new();
                    for j in (0..nt).step_by(4) {
                        let p = &lat[i * nt + j];
                        let c = if dist(&mi, &tm, p) <= tol {
                            '.'
                        } else {
                            let du = dist(&ui, &pm.mesh, p);
                            if du <= tol {
                                't'
                            } else if du <= 3.0 * tol {
                                'o'
                            } else {
                                'X'
                            }
                        };
                        line.push(c);
                    }
                    println!("  s={:5.2} {line}", (i as f64 + 0.5) * ds);
                }
            }
            let pc = |x: f64| 100.0 * x / truth;
            println!(
                "{:>4} {:>3} {:>5} {:>2} {:>6.3} {:>8.2} {:>+7.2} {:>+7.2} | {:>6.2} {:>6.2} {:>6.2} {:>6.2} {:>6.2} | {:>6.2} {:>6.3} {:>5} {:>5.1} lat {:.4} truth holes {} ({} pts) filled {:.2}",
                seed,
                tr.id,
                pts.len(),
                depth,
                csize,
                truth,
                pc(rep.area - truth),
                pc(rep.area_clipped - truth),
                pc(unc.iter().sum()),
                pc(unc[0]),
                pc(unc[1]),
                pc(unc[2]),
                pc(unc[3]),
                pc(off),
                on / covered,
                rep.holes_filled,
                100.0 * flip,
                wsum / truth,
                tr.holes,
                tr.hole_points,
                pc(rep.hole_area)
            );
            tot[0] += (rep.area - truth).abs() / truth;
            tot[1] += 1.0;
            tot[2] += (rep.area - truth) / truth;
            for k in 0..4 {
                tot[3 + k] += unc[k] / truth;
            }
            tot[7] += off / truth;
            if let Some(dir) = &dump {
                std::fs::create_dir_all(dir).ok();
                let p = std::path::Path::new(dir).join(format!("s{seed}_l{}.ply", tr.id));
                plantscan_core::io::write_ply_mesh(&p, &tm, &Default::default()).ok();
            }
        }
    }
    let n = tot[1];
    println!(
        "MAPE {:.2} %, mean signed {:+.2} %, uncovered margin {:.2} base {:.2} apex {:.2} inner {:.2} %, off-surface {:.2} %",
        100.0 * tot[0] / n,
        100.0 * tot[2] / n,
        100.0 * tot[3] / n,
        100.0 * tot[4] / n,
        100.0 * tot[5] / n,
        100.0 * tot[6] / n,
        100.0 * tot[7] / n
    );
}

/// Distance from `p` to the triangle `abc` (Ericson, closest point).
fn point_triangle(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}
