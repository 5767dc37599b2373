//! Surface reconstruction and leaf area (`plantscan_core::mesh`): known
//! shapes, watertightness of the untrimmed surface, degenerate leaves and
//! synthetic leaves against the truth.

use nalgebra::{Point3, Vector3};
use plantscan_core::mesh::{
    estimate_normals, leaf_area, leaf_areas, reconstruct, topology, AreaOptions, NormalOptions,
    PoissonOptions,
};
use plantscan_core::synth::{self, Species, SynthOptions};
use std::f64::consts::PI;

/// Deterministic uniform numbers in [0, 1) (splitmix64).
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

fn disc(n: usize, r: f64, noise: f64, seed: u64) -> Vec<Point3<f64>> {
    let mut g = Rng(seed);
    (0..n)
        .map(|_| {
            let (a, t) = (r * g.next().sqrt(), 2.0 * PI * g.next());
            // Tilted plane through (1, 2, 3).
            let p = Vector3::new(a * t.cos(), a * t.sin(), noise * g.gauss());
            let rot = nalgebra::Rotation3::from_euler_angles(0.4, -0.3, 0.2);
            Point3::new(1.0, 2.0, 3.0) + rot * p
        })
        .collect()
}

fn area_of(pts: &[Point3<f64>]) -> plantscan_core::mesh::LeafArea {
    leaf_area(
        1,
        pts,
        Point3::origin(),
        Vector3::z(),
        &AreaOptions::default(),
    )
    .unwrap()
}

fn rel(a: f64, truth: f64) -> f64 {
    eprintln!("area {a} truth {truth} rel {:+.4}", a / truth - 1.0);
    (a - truth).abs() / truth
}

#[test]
fn flat_disc_area_within_1_5_percent() {
    let r = 5.0;
    let truth = PI * r * r;
    let la = area_of(&disc(8000, r, 0.01, 1));
    let a = la.area.expect("area");
    assert!(rel(a, truth) < 0.015, "disc {a} vs {truth}: {la:?}");
    // The closed Poisson surface is about twice the sheet.
    let u = la.untrimmed.unwrap();
    assert!(u > 1.7 * truth, "untrimmed {u}");
    let c = la.check.unwrap();
    assert!(rel(c, truth) < 0.15, "cross-check {c} vs {truth}");
    assert!(!la.disagree);
}

fn cylinder_patch(rot: nalgebra::Rotation3<f64>, seed: u64) -> Vec<Point3<f64>> {
    let (r, span, h) = (3.0, 2.0 * PI / 3.0, 6.0);
    let mut g = Rng(seed);
    (0..8000)
        .map(|_| {
            let (t, z) = (span * g.next(), h * g.next());
            let rr = r + 0.01 * g.gauss();
            Point3::from(rot * Vector3::new(rr * t.cos(), rr * t.sin(), z))
        })
        .collect()
}

#[test]
fn cylinder_patch_area_within_1_5_percent_aligned_or_tilted() {
    // With the grid-sampled density the axis-aligned patch (edges in grid
    // planes) was +1.85 % and the tilted one +0.3 %: the trim contour of a
    // splat-and-interpolate kernel depends on where an edge falls in the
    // cells. The radial kernel density is placement-invariant.
    let (r, span, h) = (3.0, 2.0 * PI / 3.0, 6.0);
    let truth = r * span * h;
    let mut got = Vec::new();
    for rot in [
        nalgebra::Rotation3::identity(),
        nalgebra::Rotation3::from_euler_angles(0.4, -0.3, 0.2),
    ] {
        let la = area_of(&cylinder_patch(rot, 2));
        let a = la.area.expect("area");
        assert!(
            rel(a, truth) < 0.015,
            "cylinder patch {a} vs {truth}: {la:?}"
        );
        got.push(a);
    }
    assert!(
        rel(got[0], got[1]) < 0.006,
        "aligned {} vs tilted {}: the trimmed area depends on the placement in the grid",
        got[0],
        got[1]
    );
}

#[test]
fn sphere_cap_area_within_1_5_percent() {
    let (r, theta) = (4.0, PI / 3.0);
    let truth = 2.0 * PI * r * r * (1.0 - theta.cos());
    let mut g = Rng(3);
    let pts: Vec<Point3<f64>> = (0..8000)
        .map(|_| {
            // Uniform on the cap: z uniform in [cos θ, 1].
            let z = theta.cos() + (1.0 - theta.cos()) * g.next();
            let t = 2.0 * PI * g.next();
            let s = (1.0 - z * z).sqrt();
            let rr = r + 0.01 * g.gauss();
            Point3::new(rr * s * t.cos(), rr * s * t.sin(), rr * z)
        })
        .collect();
    let la = area_of(&pts);
    let a = la.area.expect("area");
    assert!(rel(a, truth) < 0.015, "cap {a} vs {truth}: {la:?}");
}

#[test]
fn closed_sphere_untrimmed_is_watertight_within_1_percent() {
    let r = 2.0;
    let mut g = Rng(4);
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
            ..Default::default()
        },
    )
    .unwrap();
    let truth = 4.0 * PI * r * r;
    let a = pm.mesh.area();
    assert!(rel(a, truth) < 0.01, "sphere {a} vs {truth}");
    let t = topology(&pm.mesh.faces);
    assert_eq!(t.boundary_edges, 0, "{t:?}");
    assert_eq!(t.nonmanifold_edges, 0, "{t:?}");
    assert_eq!(t.misoriented_edges, 0, "{t:?}");
    assert_eq!(t.euler, 2, "{t:?}");
    assert!(t.is_watertight());
    assert_eq!(pm.density.len(), pm.mesh.vertices.len());
}

#[test]
fn untrimmed_open_sheet_is_closed_too() {
    // Poisson closes an open disc into a balloon: still watertight.
    let oc = estimate_normals(&disc(4000, 3.0, 0.0, 5), &NormalOptions::default()).unwrap();
    let pm = reconstruct(
        &oc,
        &PoissonOptions {
            depth: 6,
            ..Default::default()
        },
    )
    .unwrap();
    // The balloon may leave the padded box (open there), but every edge
    // is shared by at most two faces with opposite orientation.
    let t = topology(&pm.mesh.faces);
    assert_eq!(t.nonmanifold_edges, 0, "{t:?}");
    assert_eq!(t.misoriented_edges, 0, "{t:?}");
    assert_eq!(t.degenerate_faces, 0, "{t:?}");
}

#[test]
fn degenerate_leaves_get_null_area_with_reason() {
    let o = AreaOptions::default();
    let few = disc(12, 1.0, 0.0, 6);
    let la = leaf_area(1, &few, Point3::origin(), Vector3::z(), &o).unwrap();
    assert!(la.area.is_none() && la.reason.is_some());
    let line: Vec<Point3<f64>> = (0..200)
        .map(|i| Point3::new(0.1 * i as f64, 0.0, 1.0))
        .collect();
    let la = leaf_area(2, &line, Point3::origin(), Vector3::z(), &o).unwrap();
    assert!(la.area.is_none());
    assert!(la.reason.unwrap().contains("collinear"));
    let same = vec![Point3::new(0.5, 0.5, 0.5); 100];
    let la = leaf_area(3, &same, Point3::origin(), Vector3::z(), &o).unwrap();
    assert!(la.area.is_none() && la.reason.is_some());
}

#[test]
fn synthetic_leaves_area_close_to_truth() {
    let mut so = SynthOptions::preset(Species::Tomato, 0.6);
    so.seed = 11;
    so.target_points = Some(12_000);
    so.ground = false;
    so.holes = 2;
    let plant = synth::generate(&so).unwrap();
    let res = leaf_areas(
        &plant.cloud.positions,
        &plant.leaf,
        plant.truth.frame.up,
        &AreaOptions::default(),
    )
    .unwrap();
    assert_eq!(res.len(), plant.truth.leaves.len());
    let mut errs = Vec::new();
    for la in &res {
        let tr = plant.truth.leaves.iter().find(|l| l.id == la.id).unwrap();
        let truth = plant.truth.frame.area_to_model(tr.area);
        let a = la.area.expect("every synthetic leaf has an area");
        errs.push(rel(a, truth));
        // Untrimmed Poisson (thesis style) is far off: the closed balloon.
        assert!(la.untrimmed.unwrap() > 1.5 * truth);
    }
    let mape = errs.iter().sum::<f64>() / errs.len() as f64;
    assert!(mape < 0.08, "leaf area MAPE {mape}: {errs:?}");
}
