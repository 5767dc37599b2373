//! Segmentation baselines (thesis Euclidean region growing, automatic
//! radius, DBSCAN, k-means): brute-force differential tests, synthetic-plant
//! quality floors, degenerate inputs.

use plantscan_core::metrics::adjusted_rand_index;
use plantscan_core::segment::radius::{self, plant_ari, truth_labels};
use plantscan_core::segment::{
    dbscan, euclidean, kmeans, Segmentation, ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM,
};
use plantscan_core::synth::{self, Species, SynthOptions};
use plantscan_core::{Error, PointCloud};

/// A point as plain coordinates (the test crate does not depend on nalgebra).
type P = [f64; 3];

/// Positions for the library from plain coordinates.
fn cloud(raw: &[P]) -> PointCloud {
    PointCloud::from_positions(raw.iter().map(|&p| p.into()).collect())
}

fn dist(a: &P, b: &P) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// splitmix64: a tiny deterministic generator (the test crate has no `rand`).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Random clouds of a few shapes: uniform, clumped, clumped with duplicates.
fn clouds(seed: u64) -> Vec<Vec<P>> {
    let mut rng = Rng(seed);
    let mut out = Vec::new();
    out.push(
        (0..300)
            .map(|_| [rng.unit(), rng.unit(), rng.unit()])
            .collect(),
    );
    let centres: Vec<P> = (0..8)
        .map(|_| [rng.unit() * 3.0, rng.unit() * 3.0, rng.unit()])
        .collect();
    let mut clumped: Vec<P> = (0..400)
        .map(|i| {
            let c = centres[i % 8];
            let s = 0.05 + 0.1 * (i % 3) as f64;
            [
                c[0] + s * rng.unit(),
                c[1] + s * rng.unit(),
                c[2] + s * rng.unit(),
            ]
        })
        .collect();
    out.push(clumped.clone());
    let dup: Vec<P> = clumped.iter().step_by(5).copied().collect();
    clumped.extend(dup);
    out.push(clumped);
    out
}

/// Brute-force union–find partition of the `r`-graph (inclusive).
fn brute_components(pts: &[P], r: f64) -> Vec<usize> {
    let n = pts.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for i in 0..n {
        for j in i + 1..n {
            if dist(&pts[i], &pts[j]) <= r {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    (0..n).map(|i| find(&mut parent, i)).collect()
}

/// True when no pair distance is within `tol` of `r` (ties would make the
/// comparison depend on rounding).
fn no_ties(pts: &[P], r: f64, tol: f64) -> bool {
    pts.iter()
        .enumerate()
        .all(|(i, p)| pts[i + 1..].iter().all(|q| (dist(p, q) - r).abs() > tol))
}

/// One label per point from a segmentation: stem 0, leaf id, noise unique.
fn seg_labels(s: &Segmentation) -> Vec<i64> {
    radius::prediction_labels(s)
}

fn same_partition(a: &[i64], b: &[i64]) -> bool {
    let n = a.len();
    (0..n).all(|i| (0..n).all(|j| (a[i] == a[j]) == (b[i] == b[j])))
}

#[test]
fn euclidean_matches_brute_force_union_find() {
    for seed in 1..=3 {
        for raw in clouds(seed) {
            let pts = cloud(&raw).positions;
            for r in [0.03, 0.071, 0.13, 0.29] {
                if !no_ties(&raw, r, 1e-9) {
                    continue;
                }
                let want = brute_components(&raw, r);
                let want: Vec<i64> = want.iter().map(|&c| c as i64).collect();
                let opts = euclidean::EuclideanOptions {
                    radius: Some(r),
                    min_points: 1,
                    up: None,
                };
                let seg = euclidean::segment(&pts, &opts).unwrap();
                assert!(seg.organ.iter().all(|&o| o != ORGAN_NONE));
                assert!(
                    same_partition(&seg_labels(&seg), &want),
                    "seed {seed} r {r}: partitions differ"
                );
                assert_eq!(seg.parameters["radius"], r);
                // Leaves are numbered 1..=n with consistent per-leaf counts.
                for (k, l) in seg.leaves.iter().enumerate() {
                    assert_eq!(l.id as usize, k + 1);
                    assert_eq!(l.points, seg.leaf.iter().filter(|&&x| x == l.id).count());
                }
            }
        }
    }
}

#[test]
fn clusters_below_min_points_are_noise() {
    // Clusters of 9, 10 and 30 points, 5 apart; spacing 0.1 within each.
    let mut raw = Vec::new();
    for (c, n) in [(0.0, 30usize), (5.0, 9), (10.0, 10)] {
        for i in 0..n {
            raw.push([c + 0.1 * i as f64, 0.0, c]);
        }
    }
    let pts = cloud(&raw).positions;
    let seg = euclidean::segment(&pts, &euclidean::EuclideanOptions::with_radius(0.15)).unwrap();
    assert!(seg.organ[..30].iter().all(|&o| o == ORGAN_STEM));
    assert!(seg.organ[30..39].iter().all(|&o| o == ORGAN_NONE));
    assert!(seg.leaf[30..39].iter().all(|&l| l == 0));
    assert!(seg.organ[39..].iter().all(|&o| o == ORGAN_LEAF));
    assert_eq!(seg.leaf_count(), 1);
    assert_eq!(seg.parameters["noise_points"], 9.0);
    let mut o = euclidean::EuclideanOptions::with_radius(0.15);
    o.min_points = 9;
    assert_eq!(euclidean::segment(&pts, &o).unwrap().leaf_count(), 2);
}

/// Plant points of a synthetic plant (no ground), default noise.
fn plant(species: Species, stage: f64, seed: u64) -> synth::SynthPlant {
    let mut o = SynthOptions::preset(species, stage).with_seed(seed);
    o.ground = false;
    synth::generate(&o).unwrap()
}

#[test]
fn automatic_radius_segments_easy_plants() {
    // Young tomato and cauliflower: separated blades on petioles. Measured
    // mean ARI of the automatic radius is about 0.8 (bench/README.md); the
    // floor leaves room for platform differences, not for regressions.
    let mut aris = Vec::new();
    for (sp, seed) in [
        (Species::Tomato, 1),
        (Species::Tomato, 2),
        (Species::Tomato, 3),
        (Species::Cauliflower, 1),
        (Species::Cauliflower, 2),
    ] {
        let p = plant(sp, 0.3, seed);
        let seg = euclidean::segment(&p.cloud.positions, &euclidean::EuclideanOptions::default())
            .unwrap();
        let r = seg.parameters["radius"];
        let m = seg.parameters["radius_multiple"];
        assert!(
            r > 0.0 && (1.0..=8.0).contains(&m),
            "radius {r} ({m} x spacing)"
        );
        assert!(
            seg.leaf_count() >= 2,
            "{sp:?} {seed}: {} leaves",
            seg.leaf_count()
        );
        let a = plant_ari(&seg, &p.organ, &p.leaf).unwrap();
        // The oracle is at least as good as the automatic choice.
        let truth = truth_labels(&p.organ, &p.leaf);
        let cands: Vec<f64> = radius::log_space(0.8 * r, 1.25 * r, 9)
            .into_iter()
            .chain([r])
            .collect();
        let best = radius::best_radius_by_ari(&p.cloud.positions, &truth, &cands).unwrap();
        assert!(best.ari >= a - 1e-12, "oracle {} < auto {a}", best.ari);
        aris.push(a);
    }
    let mean = aris.iter().sum::<f64>() / aris.len() as f64;
    assert!(mean >= 0.65, "mean ARI {mean:.3} ({aris:?})");
}

#[test]
fn oracle_curve_and_errors() {
    let p = plant(Species::Chilli, 0.3, 1);
    let truth = truth_labels(&p.organ, &p.leaf);
    let cands = [0.2, 0.4, 0.6];
    let s = radius::best_radius_by_ari(&p.cloud.positions, &truth, &cands).unwrap();
    assert_eq!(s.curve.len(), 3);
    assert!(s.curve.iter().any(|&(r, a)| r == s.radius && a == s.ari));
    assert!(s.curve.iter().all(|&(_, a)| a <= s.ari));
    assert!(matches!(
        radius::best_radius_by_ari(&p.cloud.positions, &truth, &[]),
        Err(Error::InvalidOption { .. })
    ));
    assert!(matches!(
        radius::best_radius_by_ari(&p.cloud.positions, &truth[1..], &cands),
        Err(Error::InvalidInput(_))
    ));
}

/// Brute-force DBSCAN with the documented rules: core = at least `min_pts`
/// points (self included) within `eps`; clusters = components of core
/// points; a border point joins the cluster of its nearest core point
/// (ties: smaller index); the rest is noise (-1).
fn brute_dbscan(pts: &[P], eps: f64, min_pts: usize) -> (Vec<bool>, Vec<i64>) {
    let n = pts.len();
    let d = |i: usize, j: usize| dist(&pts[i], &pts[j]);
    let core: Vec<bool> = (0..n)
        .map(|i| (0..n).filter(|&j| d(i, j) <= eps).count() >= min_pts)
        .collect();
    let mut label = vec![-1i64; n];
    let mut next = 0;
    for s in 0..n {
        if !core[s] || label[s] >= 0 {
            continue;
        }
        let mut stack = vec![s];
        label[s] = next;
        while let Some(i) = stack.pop() {
            for j in 0..n {
                if core[j] && label[j] < 0 && d(i, j) <= eps {
                    label[j] = next;
                    stack.push(j);
                }
            }
        }
        next += 1;
    }
    for i in 0..n {
        if core[i] {
            continue;
        }
        let best = (0..n)
            .filter(|&j| core[j] && d(i, j) <= eps)
            .min_by(|&a, &b| d(i, a).total_cmp(&d(i, b)).then(a.cmp(&b)));
        if let Some(j) = best {
            label[i] = label[j];
        }
    }
    (core, label)
}

#[test]
fn dbscan_matches_brute_force() {
    for seed in 4..=6 {
        for raw in clouds(seed) {
            let pts = cloud(&raw).positions;
            for (eps, min_pts) in [(0.05, 3), (0.09, 5), (0.13, 10), (0.2, 4)] {
                if !no_ties(&raw, eps, 1e-9) {
                    continue;
                }
                let (core, want) = brute_dbscan(&raw, eps, min_pts);
                let index = plantscan_core::spatial::SpatialIndex::new(&pts);
                let c = dbscan::cluster(&pts, &index, eps, min_pts);
                assert_eq!(c.core, core, "seed {seed} eps {eps}: core points");
                let got: Vec<i64> = c
                    .labels
                    .iter()
                    .enumerate()
                    .map(|(i, &l)| {
                        if l == euclidean::NOISE {
                            -(i as i64) - 1
                        } else {
                            l as i64
                        }
                    })
                    .collect();
                let want_u: Vec<i64> = want
                    .iter()
                    .enumerate()
                    .map(|(i, &l)| if l < 0 { -(i as i64) - 1 } else { l })
                    .collect();
                assert!(
                    same_partition(&got, &want_u),
                    "seed {seed} eps {eps} min_pts {min_pts}: partitions differ"
                );
                // Through the segmentation: noise is organ 0.
                let seg = dbscan::segment(&pts, &dbscan::DbscanOptions::new(eps, min_pts)).unwrap();
                for (organ, w) in seg.organ.iter().zip(&want) {
                    assert_eq!(*organ == ORGAN_NONE, *w < 0);
                }
            }
        }
    }
}

#[test]
fn dbscan_automatic_eps_on_a_plant() {
    let p = plant(Species::Tomato, 0.3, 2);
    let seg = dbscan::segment(&p.cloud.positions, &dbscan::DbscanOptions::default()).unwrap();
    let eps = seg.parameters["eps"];
    let s = seg.parameters["spacing_median"];
    assert!(eps > s && eps < 10.0 * s, "eps {eps}, spacing {s}");
    assert!(seg.leaf_count() >= 2);
    let a = plant_ari(&seg, &p.organ, &p.leaf).unwrap();
    assert!(a > 0.5, "ARI {a}");
}

#[test]
fn kmeans_is_deterministic_and_finds_blobs() {
    let mut rng = Rng(9);
    let mut raw = Vec::new();
    for c in 0..4 {
        for _ in 0..150 {
            raw.push([
                c as f64 * 5.0 + rng.unit(),
                rng.unit(),
                (c % 2) as f64 * 5.0 + rng.unit(),
            ]);
        }
    }
    let pts = cloud(&raw).positions;
    let o = kmeans::KmeansOptions::default();
    let a = kmeans::segment(&pts, &o).unwrap();
    let b = kmeans::segment(&pts, &o).unwrap();
    assert_eq!(a.organ, b.organ);
    assert_eq!(a.leaf, b.leaf);
    assert_eq!(a.leaves, b.leaves);
    assert_eq!(a.parameters["k"], 4.0, "{:?}", a.notes);
    let truth: Vec<i64> = (0..pts.len()).map(|i| (i / 150) as i64).collect();
    assert!((adjusted_rand_index(&truth, &seg_labels(&a)) - 1.0).abs() < 1e-12);
    let fixed = kmeans::segment(&pts, &kmeans::KmeansOptions::with_k(2)).unwrap();
    assert_eq!(fixed.parameters["k"], 2.0);
    assert_eq!(fixed.leaf_count(), 1);
}

/// Runs every method with automatic parameters and with fixed ones.
fn all_methods(c: &PointCloud) -> Vec<(String, plantscan_core::Result<Segmentation>)> {
    let pts = &c.positions;
    vec![
        (
            "euclidean auto".into(),
            euclidean::segment(pts, &euclidean::EuclideanOptions::default()),
        ),
        (
            "euclidean r".into(),
            euclidean::segment(pts, &euclidean::EuclideanOptions::with_radius(0.5)),
        ),
        (
            "dbscan auto".into(),
            dbscan::segment(pts, &dbscan::DbscanOptions::default()),
        ),
        (
            "dbscan eps".into(),
            dbscan::segment(pts, &dbscan::DbscanOptions::new(0.5, 3)),
        ),
        (
            "kmeans auto".into(),
            kmeans::segment(pts, &kmeans::KmeansOptions::default()),
        ),
        (
            "kmeans k".into(),
            kmeans::segment(pts, &kmeans::KmeansOptions::with_k(3)),
        ),
    ]
}

#[test]
fn degenerate_inputs_give_clear_results() {
    let nan = f64::NAN;
    let cases: Vec<(&str, Vec<P>)> = vec![
        ("empty", vec![]),
        ("one point", vec![[1.0, 2.0, 3.0]]),
        ("identical", vec![[1.0, 2.0, 3.0]; 50]),
        ("all NaN", vec![[nan, 0.0, 0.0]; 5]),
        (
            "some NaN",
            (0..60)
                .map(|i| {
                    if i % 10 == 0 {
                        [nan, 0.0, 0.0]
                    } else {
                        [0.1 * i as f64, 0.0, 0.0]
                    }
                })
                .collect(),
        ),
    ];
    for (name, raw) in cases {
        let c = cloud(&raw);
        let pts = &c.positions;
        for (method, res) in all_methods(&c) {
            let seg = res.unwrap_or_else(|e| panic!("{name} / {method}: {e}"));
            assert_eq!(seg.organ.len(), pts.len(), "{name} / {method}");
            assert_eq!(seg.leaf.len(), pts.len());
            for (i, p) in pts.iter().enumerate() {
                if !p.x.is_finite() {
                    assert_eq!(seg.organ[i], ORGAN_NONE, "{name} / {method}: NaN point");
                }
            }
            for l in &seg.leaves {
                assert!(l.stipule.is_some_and(|s| s.x.is_finite()));
                assert!(l.apex.is_some_and(|s| s.x.is_finite()));
            }
            match name {
                "empty" | "all NaN" => assert_eq!(seg.leaf_count(), 0),
                "identical" => {
                    // One location: one cluster, the stem (k-means: k clamped).
                    assert!(
                        seg.organ.iter().all(|&o| o == ORGAN_STEM) || method.starts_with("dbscan"),
                        "{name} / {method}: {:?}",
                        seg.notes
                    );
                    assert_eq!(seg.leaf_count(), 0, "{name} / {method}");
                }
                _ => {}
            }
        }
    }
    // The identical cloud is core everywhere for DBSCAN (50 points at one place).
    let same = cloud(&[[1.0, 2.0, 3.0]; 50]).positions;
    let seg = dbscan::segment(&same, &dbscan::DbscanOptions::new(0.5, 10)).unwrap();
    assert!(seg.organ.iter().all(|&o| o == ORGAN_STEM));
}

#[test]
fn invalid_options_are_errors() {
    let pts = cloud(&[[0.0, 0.0, 0.0]; 3]).positions;
    assert!(matches!(
        dbscan::segment(&pts, &dbscan::DbscanOptions::new(-1.0, 3)),
        Err(Error::InvalidOption { name: "eps", .. })
    ));
    assert!(matches!(
        dbscan::segment(&pts, &dbscan::DbscanOptions::new(1.0, 0)),
        Err(Error::InvalidOption {
            name: "min_pts",
            ..
        })
    ));
    assert!(matches!(
        kmeans::segment(&pts, &kmeans::KmeansOptions::with_k(0)),
        Err(Error::InvalidOption { name: "k", .. })
    ));
    let o = kmeans::KmeansOptions {
        k_max: 1,
        ..Default::default()
    };
    assert!(matches!(
        kmeans::segment(&pts, &o),
        Err(Error::InvalidOption { .. })
    ));
    assert!(matches!(
        euclidean::segment(
            &pts,
            &euclidean::EuclideanOptions::with_radius(f64::INFINITY)
        ),
        Err(Error::InvalidOption { name: "radius", .. })
    ));
}
