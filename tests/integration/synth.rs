//! Synthetic plants: determinism, exact truth, sampling, transform, outputs.

use plantscan_core::synth::{
    self, exg_minus_exr, Similarity, Species, SynthOptions, ORGAN_BACKGROUND, ORGAN_LEAF,
    ORGAN_OUTLIER, ORGAN_STEM,
};
use plantscan_core::Error;

/// A small, fast plant.
fn small(species: Species, stage: f64, seed: u64) -> SynthOptions {
    let mut o = SynthOptions::preset(species, stage).with_seed(seed);
    o.target_points = Some(15_000);
    o
}

#[test]
fn deterministic_and_seed_dependent() {
    let mut o = small(Species::Tomato, 0.7, 42);
    o.holes = 5;
    o.outliers = 0.02;
    o.pot = true;
    o.transform = Some(Similarity::random(3));
    let a = synth::generate(&o).unwrap();
    let b = synth::generate(&o).unwrap();
    assert_eq!(a.cloud, b.cloud);
    assert_eq!(a.organ, b.organ);
    assert_eq!(a.leaf, b.leaf);
    assert_eq!(a.truth.to_json(), b.truth.to_json());
    // (Thread-count independence is a unit test in `synth`.)
    let d = synth::generate(&o.clone().with_seed(43)).unwrap();
    assert_ne!(a.cloud.positions, d.cloud.positions);
}

#[test]
fn every_species_and_stage_generates_consistent_labels() {
    for sp in Species::ALL {
        for stage in [0.0, 1.0] {
            let p = synth::generate(&small(sp, stage, 7)).unwrap();
            let t = &p.truth;
            let n = p.cloud.len();
            assert_eq!(p.organ.len(), n);
            assert_eq!(p.leaf.len(), n);
            assert_eq!(p.cloud.colors.as_ref().unwrap().len(), n);
            p.cloud.validate().unwrap();
            assert_eq!(t.leaves.len(), t.leaf_count);
            assert!(t.leaf_count >= 3, "{sp} {stage}");
            // Every leaf id 1..=n occurs, only on blade points.
            let mut per_leaf = vec![0usize; t.leaf_count + 1];
            for (o, l) in p.organ.iter().zip(&p.leaf) {
                assert_eq!(*o == ORGAN_LEAF, *l > 0);
                per_leaf[*l as usize] += 1;
            }
            for l in &t.leaves {
                assert_eq!(per_leaf[l.id as usize], l.point_count, "{sp} leaf {}", l.id);
                assert!(l.point_count > 0, "{sp} {stage} leaf {} empty", l.id);
            }
            let count = |o: u8| p.organ.iter().filter(|&&x| x == o).count();
            assert_eq!(count(ORGAN_LEAF), t.counts.leaf);
            assert_eq!(count(ORGAN_STEM), t.counts.stem);
            assert_eq!(count(ORGAN_BACKGROUND), t.counts.background);
            assert_eq!(count(ORGAN_OUTLIER), t.counts.outlier);
            assert_eq!(n, t.counts.total);
            // About the requested number of points.
            assert!((n as f64 - 15_000.0).abs() < 300.0, "{sp} {stage}: {n}");
            // Sensible sizes.
            assert!(t.stem_height > 0.0 && t.plant_height > t.stem_height * 0.5);
            assert_eq!(t.stem.height, *t.stem.node_arclengths.last().unwrap());
            let sum: f64 = t.leaves.iter().map(|l| l.area).sum();
            assert!((sum - t.total_leaf_area).abs() < 1e-9 * sum);
            // JSON round trip.
            let back = synth::Truth::from_json(&t.to_json()).unwrap();
            assert_eq!(&back, t);
        }
    }
}

#[test]
fn growth_stage_scales_the_plant() {
    for sp in Species::ALL {
        let a = synth::generate(&small(sp, 0.0, 1)).unwrap().truth;
        let b = synth::generate(&small(sp, 1.0, 1)).unwrap().truth;
        assert!(b.leaf_count > a.leaf_count, "{sp}");
        assert!(b.total_leaf_area > 5.0 * a.total_leaf_area, "{sp}");
        assert!(b.plant_height > 2.0 * a.plant_height, "{sp}");
        assert!(b.stem_height > a.stem_height, "{sp}");
    }
    let maize = synth::generate(&small(Species::Maize, 1.0, 1))
        .unwrap()
        .truth;
    let max_curl = maize.leaves.iter().map(|l| l.curl_deg).fold(0.0, f64::max);
    assert!(max_curl >= 120.0, "maize max curl {max_curl}");
}

#[test]
fn flat_leaves_have_exact_truth() {
    for sp in Species::ALL {
        let mut o = small(sp, 0.8, 5);
        o.curl = 0.0;
        let p = synth::generate(&o).unwrap();
        for l in &p.truth.leaves {
            let g = &l.geometry;
            assert_eq!(
                (g.curl_deg, g.fold_deg, g.cup_deg, g.wave_deg),
                (0.0, 0.0, 0.0, 0.0)
            );
            let straight = (l.apex - l.stipule).norm();
            assert!((straight - l.length).abs() < 1e-9 * l.length, "{sp}");
            assert!((l.chord_width - l.flattened_width).abs() < 1e-9, "{sp}");
            assert!((l.flattened_width - 2.0 * g.half_width).abs() < 1e-12);
            assert!(
                (l.area - l.flat_area).abs() < 1e-9 * l.area,
                "{sp}: {} {}",
                l.area,
                l.flat_area
            );
        }
    }
    // Analytic check of ∫ 2 w ds for the chilli profile w ∝ u^p (1−u)^q:
    // 2·W·L·B(p+1, q+1) / (u*^p (1−u*)^q).
    let mut o = small(Species::Chilli, 1.0, 5);
    o.curl = 0.0;
    let p = synth::generate(&o).unwrap();
    let l = &p.truth.leaves[0];
    let [u0, pp, q] = l.geometry.profile;
    assert_eq!(u0, 0.0);
    let beta = (plantscan_core::numeric::ln_gamma(pp + 1.0)
        + plantscan_core::numeric::ln_gamma(q + 1.0)
        - plantscan_core::numeric::ln_gamma(pp + q + 2.0))
    .exp();
    let us = pp / (pp + q);
    let exact = 2.0 * l.geometry.half_width * l.length * beta / (us.powf(pp) * (1.0 - us).powf(q));
    assert!((l.area - exact).abs() < 1e-9 * exact, "{} {exact}", l.area);
}

#[test]
fn curled_leaf_truth_is_converged_and_consistent() {
    let p = synth::generate(&small(Species::Maize, 1.0, 9)).unwrap();
    for l in &p.truth.leaves {
        assert!(
            l.area_error < 1e-6 * l.area,
            "area error {} of {}",
            l.area_error,
            l.area
        );
        // Folding, cupping and waves only add area to the flattened blade.
        assert!(l.area >= l.flat_area * (1.0 - 1e-9));
        // A straight line is shorter than the curled midrib; chords shorter
        // than the flattened cross-sections.
        assert!((l.apex - l.stipule).norm() < l.length);
        assert!(l.chord_width <= l.flattened_width + 1e-12);
        // The rebuilt surface reproduces the recorded points.
        let s = l.geometry.surface();
        assert!((s.apex() - l.apex).norm() < 1e-12);
        assert!((s.point(0.0, 0.0) - l.stipule).norm() < 1e-12);
        // An independent fine-triangulation area agrees.
        let tri = triangulated_area(&s, l.length, 600, 60);
        assert!((tri - l.area).abs() < 2e-4 * l.area, "{tri} vs {}", l.area);
    }
}

fn triangulated_area(s: &synth::LeafSurface, len: f64, ns: usize, nt: usize) -> f64 {
    let mut a = 0.0;
    let grid: Vec<Vec<_>> = (0..=ns)
        .map(|i| {
            (0..=nt)
                .map(|j| {
                    s.point(
                        len * i as f64 / ns as f64,
                        -1.0 + 2.0 * j as f64 / nt as f64,
                    )
                })
                .collect()
        })
        .collect();
    for i in 0..ns {
        for j in 0..nt {
            let (p00, p10, p01, p11) = (
                grid[i][j],
                grid[i + 1][j],
                grid[i][j + 1],
                grid[i + 1][j + 1],
            );
            a += 0.5 * (p10 - p00).cross(&(p11 - p00)).norm();
            a += 0.5 * (p11 - p00).cross(&(p01 - p00)).norm();
        }
    }
    a
}

#[test]
fn points_lie_on_the_surface_with_the_requested_noise() {
    for (noise, sp) in [(0.0, Species::Cauliflower), (0.05, Species::Maize)] {
        let mut o = small(sp, 0.6, 11);
        o.noise = noise;
        o.ground = false;
        o.shuffle = false;
        let p = synth::generate(&o).unwrap();
        let t = &p.truth;
        let mut sq = 0.0;
        let mut k = 0usize;
        for (i, &l) in p.leaf.iter().enumerate().step_by(13) {
            if l == 0 {
                continue;
            }
            let s = t.leaves[l as usize - 1].geometry.surface();
            let (_, _, d) = s.closest_point(&p.cloud.positions[i]);
            if noise == 0.0 {
                assert!(d < 1e-7, "{sp}: distance {d}");
            }
            sq += d * d;
            k += 1;
        }
        let rms = (sq / k as f64).sqrt();
        if noise > 0.0 {
            assert!(
                rms > 0.8 * noise && rms < 1.25 * noise,
                "{sp}: rms {rms} for σ {noise}"
            );
        }
    }
}

#[test]
fn point_density_matches_and_is_uniform() {
    let mut o = small(Species::Tomato, 0.8, 13);
    o.target_points = None;
    o.density = 40.0;
    o.noise = 0.0;
    o.ground = false;
    let p = synth::generate(&o).unwrap();
    let t = &p.truth;
    let area: f64 = t.total_leaf_area;
    let dens = t.counts.leaf as f64 / area;
    assert!((dens - 40.0).abs() < 0.4, "{dens}");
    let stem_dens = t.counts.stem as f64 / t.stem_area;
    assert!((stem_dens - 40.0).abs() < 2.0, "{stem_dens}");
    // Uniform within a curled blade: the share of points in the basal half
    // matches the basal half's share of the area.
    let l = t
        .leaves
        .iter()
        .max_by(|a, b| a.area.total_cmp(&b.area))
        .unwrap();
    let s = l.geometry.surface();
    // Every 3rd point of the leaf (the shuffle makes this a random subset).
    let pts: Vec<_> = (0..p.leaf.len())
        .filter(|&i| p.leaf[i] == l.id)
        .step_by(3)
        .collect();
    let basal = pts
        .iter()
        .filter(|&&i| s.closest_point(&p.cloud.positions[i]).0 < 0.5 * l.length)
        .count();
    let half = triangulated_area_range(&s, 0.0, 0.5 * l.length, 300, 40);
    let share = basal as f64 / pts.len() as f64;
    let expect = half / l.area;
    let sigma = (expect * (1.0 - expect) / pts.len() as f64).sqrt();
    assert!(
        (share - expect).abs() < 4.0 * sigma + 0.005,
        "{share} vs {expect}"
    );
}

fn triangulated_area_range(s: &synth::LeafSurface, s0: f64, s1: f64, ns: usize, nt: usize) -> f64 {
    let mut a = 0.0;
    for i in 0..ns {
        for j in 0..nt {
            let (sa, sb) = (
                s0 + (s1 - s0) * i as f64 / ns as f64,
                s0 + (s1 - s0) * (i + 1) as f64 / ns as f64,
            );
            let (ta, tb) = (
                -1.0 + 2.0 * j as f64 / nt as f64,
                -1.0 + 2.0 * (j + 1) as f64 / nt as f64,
            );
            let (p00, p10, p01, p11) = (
                s.point(sa, ta),
                s.point(sb, ta),
                s.point(sa, tb),
                s.point(sb, tb),
            );
            a += 0.5 * (p10 - p00).cross(&(p11 - p00)).norm();
            a += 0.5 * (p11 - p00).cross(&(p01 - p00)).norm();
        }
    }
    a
}

#[test]
fn transform_maps_points_and_truth() {
    let base = small(Species::Chilli, 0.8, 17);
    let a = synth::generate(&base).unwrap();
    let sim = Similarity::random(99);
    let mut o = base.clone();
    o.transform = Some(sim);
    let b = synth::generate(&o).unwrap();
    assert_eq!(a.leaf, b.leaf);
    let tol = 1e-9 * (1.0 + sim.translation_vector().norm());
    for (p, q) in a.cloud.positions.iter().zip(&b.cloud.positions).step_by(97) {
        assert!((sim.apply(p) - q).norm() < tol);
    }
    let f = &b.truth.frame;
    assert_eq!(f.scale, sim.scale);
    for (la, lb) in a.truth.leaves.iter().zip(&b.truth.leaves) {
        // cm values unchanged; model points mapped.
        assert_eq!(la.length, lb.length);
        assert_eq!(la.apex, lb.apex);
        assert!((lb.apex_model - sim.apply(&la.apex)).norm() < tol);
        assert!((lb.stipule_model - sim.apply(&la.stipule)).norm() < tol);
        assert!((f.point_to_cm(&lb.apex_model) - la.apex).norm() < 1e-9);
        // Distances scale by the scale.
        let d_cm = (la.apex - la.stipule).norm();
        let d_model = (lb.apex_model - lb.stipule_model).norm();
        assert!((d_model - sim.scale * d_cm).abs() < 1e-9 * (1.0 + d_model) + tol);
    }
    // The ground plane in the model frame contains the stem base (z = 0).
    assert_eq!(b.truth.stem.base.z, 0.0);
    assert!(
        f.ground_plane
            .signed_distance(&b.truth.stem.base_model)
            .abs()
            < tol
    );
    assert!((b.truth.stem.base_model - sim.apply(&a.truth.stem.base)).norm() < tol);
    // y-up output.
    let mut o = base.clone();
    o.transform = Some(Similarity::y_up());
    let c = synth::generate(&o).unwrap();
    let up = c.truth.frame.up;
    assert!(up.x.abs() < 1e-15 && (up.y - 1.0).abs() < 1e-15 && up.z.abs() < 1e-15);
    let top = c
        .cloud
        .positions
        .iter()
        .zip(&c.organ)
        .filter(|(_, &o)| o == ORGAN_LEAF)
        .map(|(p, _)| p.y)
        .fold(f64::MIN, f64::max);
    assert!((top - c.truth.plant_top_z).abs() < 0.3);
}

#[test]
fn outliers_ground_pot_and_holes() {
    let mut o = small(Species::Lettuce, 0.7, 19);
    o.outliers = 0.1;
    let p = synth::generate(&o).unwrap();
    let t = &p.truth;
    let others = t.counts.total - t.counts.outlier;
    assert_eq!(t.counts.outlier, (0.1 * others as f64).round() as usize);
    assert!(t.counts.ground > 0 && t.counts.pot == 0);
    // Ground points: near z = 0, within the unevenness plus noise.
    for (q, &org) in p.cloud.positions.iter().zip(&p.organ) {
        if org == ORGAN_BACKGROUND {
            assert!(
                q.z.abs() < 2.0 * t.ground_unevenness + 6.0 * o.noise,
                "{}",
                q.z
            );
        }
    }
    // No ground, no pot: no background points.
    let mut o2 = small(Species::Lettuce, 0.7, 19);
    o2.ground = false;
    let p2 = synth::generate(&o2).unwrap();
    assert_eq!(p2.truth.counts.background, 0);
    // A pot lifts the base to the soil surface.
    let mut o3 = small(Species::Chilli, 0.7, 19);
    o3.pot = true;
    let p3 = synth::generate(&o3).unwrap();
    let pot = p3.truth.pot.as_ref().unwrap();
    assert_eq!(p3.truth.stem.base.z, pot.soil_z);
    assert!(p3.truth.counts.pot > 0);
    assert!((p3.truth.plant_height - (p3.truth.plant_top_z - pot.soil_z)).abs() < 1e-12);
    for l in &p3.truth.leaves {
        assert!(l.top_z > pot.height);
    }
    // Holes remove points but not truth area.
    let mut o4 = small(Species::Lettuce, 0.7, 19);
    let full = synth::generate(&o4).unwrap();
    o4.holes = 12;
    let holed = synth::generate(&o4).unwrap();
    let removed: usize = holed.truth.leaves.iter().map(|l| l.hole_points).sum();
    assert!(removed > 0);
    assert_eq!(holed.truth.counts.leaf + removed, full.truth.counts.leaf);
    assert_eq!(
        holed.truth.leaves.iter().map(|l| l.holes).sum::<usize>(),
        12
    );
    for (a, b) in full.truth.leaves.iter().zip(&holed.truth.leaves) {
        assert_eq!(a.area, b.area);
    }
}

#[test]
fn heights_match_the_noise_free_points() {
    let mut o = small(Species::Tomato, 0.6, 23);
    o.noise = 0.0;
    o.target_points = Some(60_000);
    let p = synth::generate(&o).unwrap();
    let t = &p.truth;
    let top = p
        .cloud
        .positions
        .iter()
        .zip(&p.organ)
        .filter(|(_, &o)| o == ORGAN_LEAF || o == ORGAN_STEM)
        .map(|(q, _)| q.z)
        .fold(f64::MIN, f64::max);
    assert!(top <= t.plant_top_z + 1e-9);
    assert!(top > t.plant_top_z - 0.5, "{top} vs {}", t.plant_top_z);
    assert_eq!(t.plant_height, t.plant_top_z);
    // Stem height along the curved centreline ≥ the node's z.
    let last = t.stem.centreline.point(t.stem_height);
    assert!(t.stem_height >= last.z - 1e-9);
}

#[test]
fn colours_separate_vegetation_from_background() {
    for sp in Species::ALL {
        let mut o = small(sp, 0.8, 29);
        o.pot = true;
        let p = synth::generate(&o).unwrap();
        let cols = p.cloud.colors.as_ref().unwrap();
        let (mut veg_ok, mut veg, mut bg_ok, mut bg) = (0, 0, 0, 0);
        for (c, &org) in cols.iter().zip(&p.organ) {
            match org {
                ORGAN_LEAF | ORGAN_STEM => {
                    veg += 1;
                    veg_ok += (exg_minus_exr(*c) > 0.0) as usize;
                }
                ORGAN_BACKGROUND => {
                    bg += 1;
                    bg_ok += (exg_minus_exr(*c) < 0.0) as usize;
                }
                _ => {}
            }
        }
        assert!(veg_ok as f64 > 0.99 * veg as f64, "{sp}: {veg_ok}/{veg}");
        assert!(bg_ok as f64 > 0.99 * bg as f64, "{sp}: {bg_ok}/{bg}");
    }
}

#[test]
fn invalid_options_are_refused() {
    let bad = [
        SynthOptions {
            stage: 1.5,
            ..SynthOptions::default()
        },
        SynthOptions {
            density: 0.0,
            ..SynthOptions::default()
        },
        SynthOptions {
            noise: -1.0,
            ..SynthOptions::default()
        },
        SynthOptions {
            outliers: 2.0,
            ..SynthOptions::default()
        },
        SynthOptions {
            leaf_count: Some(0),
            ..SynthOptions::default()
        },
        SynthOptions {
            transform: Some(Similarity::scaled(0.0)),
            ..SynthOptions::default()
        },
        SynthOptions {
            density: 1e9,
            ..SynthOptions::default()
        },
    ];
    for o in bad {
        assert!(
            matches!(synth::generate(&o), Err(Error::InvalidOption { .. })),
            "{o:?}"
        );
    }
    let mut o = small(Species::Maize, 0.5, 1);
    o.leaf_count = Some(6);
    assert_eq!(synth::generate(&o).unwrap().truth.leaf_count, 6);
}

#[test]
fn write_plant_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let mut o = small(Species::Chilli, 0.5, 31);
    o.target_points = Some(3000);
    let p = synth::generate(&o).unwrap();
    std::fs::write(dir.path().join("keep.txt"), "x").unwrap();
    synth::write_plant(dir.path(), &p).unwrap();
    synth::write_plant(dir.path(), &p).unwrap(); // overwrites its own files
    let n = p.cloud.len();
    let check = |name: &str, rec: usize, props: &[&str]| {
        let bytes = std::fs::read(dir.path().join(name)).unwrap();
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        let header = std::str::from_utf8(&bytes[..end]).unwrap();
        assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
        assert!(header.contains(&format!("element vertex {n}\n")));
        for prop in props {
            assert!(header.contains(prop), "{name}: {prop}");
        }
        assert_eq!(bytes.len() - end, n * rec, "{name}");
        // First point decodes.
        let x = f64::from_le_bytes(bytes[end..end + 8].try_into().unwrap());
        assert_eq!(x, p.cloud.positions[0].x);
        bytes[end..].to_vec()
    };
    check(
        "plant.ply",
        27,
        &["property double x", "property uchar red"],
    );
    let body = check(
        "truth.ply",
        35,
        &["property int organ", "property int leaf"],
    );
    let leaf0 = i32::from_le_bytes(body[31..35].try_into().unwrap());
    assert_eq!(leaf0 as u32, p.leaf[0]);
    // Round trip through the project's reader: bit-identical.
    let ro = plantscan_core::io::ReadOptions::default();
    let (back, _) = plantscan_core::io::read_cloud(&dir.path().join("plant.ply"), &ro).unwrap();
    assert_eq!(back.positions, p.cloud.positions);
    assert_eq!(back.colors, p.cloud.colors);
    let (back, _) = plantscan_core::io::read_cloud(&dir.path().join("truth.ply"), &ro).unwrap();
    assert_eq!(back.positions, p.cloud.positions);
    let labels = |name: &str| back.property(name).unwrap().values.to_i64().unwrap();
    assert!(labels("organ")
        .iter()
        .zip(&p.organ)
        .all(|(a, &b)| *a == b as i64));
    assert!(labels("leaf")
        .iter()
        .zip(&p.leaf)
        .all(|(a, &b)| *a == b as i64));
    let json = std::fs::read_to_string(dir.path().join("truth.json")).unwrap();
    assert_eq!(synth::Truth::from_json(&json).unwrap(), p.truth);
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}"); // no temporaries left behind
}

#[test]
#[ignore = "prints the presets; run with --ignored --nocapture"]
fn print_presets() {
    for sp in Species::ALL {
        for stage in [0.0, 0.5, 1.0] {
            let o = SynthOptions::preset(sp, stage);
            let t0 = std::time::Instant::now();
            let p = synth::generate(&o).unwrap();
            let t = &p.truth;
            let maxl = t.leaves.iter().map(|l| l.length).fold(0.0, f64::max);
            let maxw = t
                .leaves
                .iter()
                .map(|l| l.flattened_width)
                .fold(0.0, f64::max);
            let maxc = t.leaves.iter().map(|l| l.curl_deg).fold(f64::MIN, f64::max);
            println!(
                "{sp:12} {stage:.1}: leaves {:2} stem_h {:6.2} plant_h {:6.2} maxL {:5.1} maxW {:5.1} curl {:5.1} leafA {:7.0} pts {:8} (leaf {:7} stem {:6} bg {:7}) {:.0} ms",
                t.leaf_count, t.stem_height, t.plant_height, maxl, maxw, maxc, t.total_leaf_area,
                t.counts.total, t.counts.leaf, t.counts.stem, t.counts.background,
                t0.elapsed().as_secs_f64() * 1e3
            );
        }
    }
}

#[test]
#[ignore = "timing; run in release with --ignored --nocapture"]
fn timing_1m() {
    for sp in Species::ALL {
        for n in [100_000, 1_000_000] {
            let mut o = SynthOptions::preset(sp, 1.0);
            o.target_points = Some(n);
            let t0 = std::time::Instant::now();
            let p = synth::generate(&o).unwrap();
            println!(
                "{sp}: {} points in {:.0} ms",
                p.cloud.len(),
                t0.elapsed().as_secs_f64() * 1e3
            );
        }
    }
}
