//! Cleaning pipeline on labelled test scenes: ground, pot and outliers
//! removed, the plant kept, the up axis found, in arbitrary frames.

use plantscan_core::clean::scene::{build_scene, Frame, Scene, SceneLabel, SceneOptions};
use plantscan_core::clean::{clean, CleanOptions, Cleaned, UpSource};
use plantscan_core::{Error, PointCloud};

/// Fraction of the points of each label kept by a cleaning result.
struct Kept {
    ground: f64,
    pot: f64,
    plant: f64,
    outliers: f64,
    plant_removed: usize,
}

fn kept(scene: &Scene, c: &Cleaned) -> Kept {
    let mut keep = vec![false; scene.labels.len()];
    for &i in &c.kept {
        keep[i] = true;
    }
    let frac = |f: &dyn Fn(SceneLabel) -> bool| {
        let (mut k, mut n) = (0usize, 0usize);
        for (l, &kk) in scene.labels.iter().zip(&keep) {
            if f(*l) {
                n += 1;
                k += kk as usize;
            }
        }
        if n == 0 {
            f64::NAN
        } else {
            k as f64 / n as f64
        }
    };
    let plant_removed = scene
        .labels
        .iter()
        .zip(&keep)
        .filter(|(l, &k)| l.is_plant() && !k)
        .count();
    Kept {
        ground: frac(&|l| l == SceneLabel::Ground),
        pot: frac(&|l| l == SceneLabel::Pot),
        plant: frac(&|l| l.is_plant()),
        outliers: frac(&|l| l == SceneLabel::Outlier),
        plant_removed,
    }
}

/// Angle between two directions given as anything convertible to `[f64; 3]`
/// (nalgebra vectors), in degrees.
fn angle_deg(a: impl Into<[f64; 3]>, b: impl Into<[f64; 3]>) -> f64 {
    let (a, b) = (a.into(), b.into());
    let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let na = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let nb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
    (dot / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// One line per case, visible with `--nocapture`.
fn log(name: &str, k: &Kept, c: &Cleaned) {
    eprintln!(
        "[clean] {name}: kept ground {:.4} pot {:.4} plant {:.5} ({} plant pts removed) outliers {:.4}; \
         up {:?} {:.2}",
        k.ground, k.pot, k.plant, k.plant_removed, k.outliers, c.report.up_source, c.report.up_confidence
    );
}

fn summary(k: &Kept, c: &Cleaned) -> String {
    format!(
        "kept: ground {:.4}, pot {:.4}, plant {:.4} ({} removed), outliers {:.4}; up {:?} ({:?}, {:.2})\n{}",
        k.ground,
        k.pot,
        k.plant,
        k.plant_removed,
        k.outliers,
        c.report.up,
        c.report.up_source,
        c.report.up_confidence,
        serde_json::to_string_pretty(&c.report).unwrap()
    )
}

fn scene(points: usize, f: impl FnOnce(&mut SceneOptions)) -> Scene {
    let mut o = SceneOptions {
        points,
        ..Default::default()
    };
    f(&mut o);
    build_scene(&o)
}

#[test]
fn ground_pot_and_outliers_removed_in_any_frame() {
    let frames = [
        ("identity", Frame::default()),
        ("rotated x0.01", Frame::random(11, 0.01)),
        ("rotated x100", Frame::random(12, 100.0)),
        ("y-up", Frame::y_up()),
    ];
    for (name, frame) in frames {
        let s = scene(120_000, |o| o.frame = frame);
        let c = clean(&s.cloud, &CleanOptions::default()).unwrap();
        let k = kept(&s, &c);
        let msg = format!("{name}: {}", summary(&k, &c));
        log(name, &k, &c);
        assert!(k.ground <= 0.01, "{msg}");
        assert!(k.pot <= 0.05, "{msg}");
        assert!(k.plant >= 0.99, "{msg}");
        assert!(k.outliers <= 0.05, "{msg}");
        assert_eq!(c.report.up_source, UpSource::GroundPlane, "{msg}");
        assert!(angle_deg(c.report.up, s.up) < 1.0, "{msg}");
        let g = c.report.ground.unwrap();
        let truth = s.ground.unwrap();
        assert!(angle_deg(g.normal, truth.normal) < 1.0, "{msg}");
        // Ground height within a millimetre (canonical units) at the pot.
        let at_pot = frame.point(&[0.0, 0.0, 0.0].into());
        assert!(
            g.signed_distance(&at_pot).abs() < 0.001 * frame.scale,
            "{msg}"
        );
        c.cloud.validate().unwrap();
        assert_eq!(c.cloud.len(), c.kept.len());
        assert_eq!(c.report.output_points, c.cloud.len());
    }
}

#[test]
fn colourless_scene_loses_ground_and_outliers_but_keeps_the_plant() {
    let s = scene(120_000, |o| {
        o.colors = false;
        o.frame = Frame::random(5, 3.0);
    });
    let c = clean(&s.cloud, &CleanOptions::default()).unwrap();
    let k = kept(&s, &c);
    let msg = summary(&k, &c);
    log("colourless", &k, &c);
    assert!(k.ground <= 0.01, "{msg}");
    assert!(k.plant >= 0.99, "{msg}");
    assert!(k.outliers <= 0.05, "{msg}");
    assert!(angle_deg(c.report.up, s.up) < 1.0, "{msg}");
    let veg = c
        .report
        .steps
        .iter()
        .find(|s| s.name == "vegetation")
        .unwrap();
    assert!(veg.skipped, "{msg}");
}

#[test]
fn plant_only_clouds_keep_every_point() {
    // z-up, y-up and an arbitrary frame; a broad nearly horizontal leaf;
    // with and without colours. No ground, no outliers: nothing to remove.
    let frames = [
        ("z-up", Frame::default()),
        ("y-up", Frame::y_up()),
        ("arbitrary", Frame::random(21, 0.05)),
    ];
    for (name, frame) in frames {
        for colors in [true, false] {
            let s = scene(60_000, |o| {
                o.ground = false;
                o.pot = false;
                o.outlier_fraction = 0.0;
                o.colors = colors;
                o.frame = frame;
            });
            let c = clean(&s.cloud, &CleanOptions::default()).unwrap();
            let k = kept(&s, &c);
            let msg = format!("{name} colours {colors}: {}", summary(&k, &c));
            log(&format!("plant-only {name} colours {colors}"), &k, &c);
            assert_eq!(k.plant_removed, 0, "{msg}");
            assert!(c.report.ground.is_none(), "{msg}");
            assert_eq!(c.report.up_source, UpSource::PlantShape, "{msg}");
            assert!(angle_deg(c.report.up, s.up) < 5.0, "{msg}");
        }
    }
}

#[test]
fn ground_smaller_than_the_plant() {
    // The ground patch (0.3 m) is narrower than the leaves' spread (0.5 m).
    for colors in [true, false] {
        let s = scene(100_000, |o| {
            o.ground_half_size = 0.15;
            o.colors = colors;
            o.frame = Frame::random(31, 2.0);
        });
        let c = clean(&s.cloud, &CleanOptions::default()).unwrap();
        let k = kept(&s, &c);
        let msg = summary(&k, &c);
        log(&format!("tight ground, colours {colors}"), &k, &c);
        assert!(k.plant >= 0.99, "{msg}");
        if colors {
            assert!(k.ground <= 0.01, "{msg}");
            assert!(angle_deg(c.report.up, s.up) < 1.0, "{msg}");
        }
    }
}

#[test]
fn plant_only_cloud_with_outliers() {
    let s = scene(80_000, |o| {
        o.ground = false;
        o.pot = false;
        o.outlier_fraction = 0.03;
        o.frame = Frame::random(8, 20.0);
    });
    let c = clean(&s.cloud, &CleanOptions::default()).unwrap();
    let k = kept(&s, &c);
    let msg = summary(&k, &c);
    log("plant-only with outliers", &k, &c);
    assert!(k.plant >= 0.99, "{msg}");
    assert!(k.outliers <= 0.05, "{msg}");
    assert!(c.report.ground.is_none(), "{msg}");
    assert!(angle_deg(c.report.up, s.up) < 5.0, "{msg}");
}

#[test]
fn up_override_is_used() {
    let s = scene(60_000, |o| o.frame = Frame::random(2, 1.0));
    let opts = CleanOptions {
        up: Some(s.up * 3.0),
        ..Default::default()
    };
    let c = clean(&s.cloud, &opts).unwrap();
    assert_eq!(c.report.up_source, UpSource::Override);
    assert!(angle_deg(c.report.up, s.up) < 1e-9);
    let k = kept(&s, &c);
    assert!(k.ground <= 0.01 && k.plant >= 0.99, "{}", summary(&k, &c));
    // A wrong override (sideways) finds no ground, but loses no plant.
    let mut side = s.up;
    side.x += 0.3;
    side.y -= 0.7;
    let side = s.up.cross(&side).normalize();
    let opts = CleanOptions {
        up: Some(side),
        ..Default::default()
    };
    let c = clean(&s.cloud, &opts).unwrap();
    let k = kept(&s, &c);
    assert!(k.plant >= 0.99, "{}", summary(&k, &c));
}

#[test]
fn voxel_downsampling_in_the_pipeline() {
    let s = scene(100_000, |o| o.frame = Frame::random(4, 0.01));
    let opts = CleanOptions {
        voxel: Some(Default::default()),
        ..Default::default()
    };
    let c = clean(&s.cloud, &opts).unwrap();
    let map = c.output_of.as_ref().unwrap();
    assert_eq!(map.len(), s.cloud.len());
    assert!(c.cloud.len() < s.cloud.len() / 2);
    // Plant points mostly map to an output point; ground ones do not.
    let frac = |want: &dyn Fn(SceneLabel) -> bool| {
        let (mut m, mut n) = (0, 0);
        for (l, &o) in s.labels.iter().zip(map) {
            if want(*l) {
                n += 1;
                m += (o != u32::MAX) as usize;
            }
        }
        m as f64 / n as f64
    };
    assert!(frac(&|l| l.is_plant()) >= 0.99);
    assert!(frac(&|l| l == SceneLabel::Ground) <= 0.02);
    for (o, &i) in c.kept.iter().enumerate() {
        assert_eq!(map[i] as usize, o);
    }
}

#[test]
fn errors_and_degenerate_inputs() {
    let o = CleanOptions::default();
    assert!(matches!(
        clean(&PointCloud::default(), &o),
        Err(Error::InvalidInput(_))
    ));
    let one = PointCloud::from_positions(vec![[1.0, 2.0, 3.0].into()]);
    assert!(matches!(clean(&one, &o), Err(Error::InvalidInput(_))));
    let same = PointCloud::from_positions(vec![[1.0, 2.0, 3.0].into(); 1000]);
    assert!(matches!(clean(&same, &o), Err(Error::InvalidInput(_))));
    let nan = PointCloud::from_positions(vec![[f64::NAN, 0.0, 0.0].into(); 10]);
    assert!(matches!(clean(&nan, &o), Err(Error::InvalidInput(_))));
    // NaN points among good ones are dropped and reported.
    let mut s = scene(30_000, |_| {});
    s.cloud.positions[5] = [f64::NAN, 1.0, 1.0].into();
    s.cloud.positions[6] = [0.0, f64::INFINITY, 1.0].into();
    let c = clean(&s.cloud, &o).unwrap();
    assert!(!c.kept.contains(&5) && !c.kept.contains(&6));
    assert_eq!(c.report.steps[0].name, "non_finite");
    assert_eq!(c.report.steps[0].removed, 2);
    // Ground only: a clear error.
    let g = scene(30_000, |o| {
        o.pot = false;
        o.outlier_fraction = 0.0;
    });
    let idx: Vec<usize> = (0..g.cloud.len())
        .filter(|&i| g.labels[i] == SceneLabel::Ground)
        .collect();
    let ground_only = g.cloud.select(&idx);
    match clean(&ground_only, &o) {
        Err(Error::InvalidInput(m)) => assert!(m.contains("no plant"), "{m}"),
        other => panic!("expected an error, got {:?}", other.map(|c| c.report)),
    }
    // Tiny and degenerate clouds never panic: lines, planes, few points.
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for n in [2usize, 3, 4, 5, 8, 20, 100, 1000] {
        for kind in 0..4 {
            let pts: Vec<_> = (0..n)
                .map(|i| {
                    let (a, b, c) = (rnd(), rnd(), rnd());
                    match kind {
                        0 => [a, b, c],
                        1 => [a, 0.0, 0.0],            // a line
                        2 => [a, b, 1.0],              // a plane
                        _ => [(i % 3) as f64, 0.0, c], // duplicates in x
                    }
                    .into()
                })
                .collect();
            let mut cloud = PointCloud::from_positions(pts);
            if kind == 2 {
                cloud.colors = Some(vec![[0.4, 0.3, 0.2]; n]);
            }
            let _ = clean(&cloud, &o);
        }
    }
    // Bad options.
    let bad = CleanOptions {
        up: Some([0.0; 3].into()),
        ..Default::default()
    };
    assert!(matches!(
        clean(&s.cloud, &bad),
        Err(Error::InvalidOption { .. })
    ));
}

#[test]
fn report_serialises_to_json() {
    let s = scene(20_000, |_| {});
    let c = clean(&s.cloud, &CleanOptions::default()).unwrap();
    let v: serde_json::Value = serde_json::to_value(&c.report).unwrap();
    assert!(v["steps"].as_array().unwrap().len() >= 4);
    assert!(v["spacing"]["median"].as_f64().unwrap() > 0.0);
    assert_eq!(v["up_source"], "GroundPlane");
}

mod on_synthetic_plants {
    //! The pipeline on `synth` plants of every species.

    use super::{angle_deg, clean, CleanOptions, UpSource};
    use plantscan_core::synth::{
        self, Similarity, Species, SynthOptions, ORGAN_BACKGROUND, ORGAN_LEAF, ORGAN_OUTLIER,
        ORGAN_STEM,
    };

    struct Rates {
        background: f64,
        plant: f64,
        outliers: f64,
        plant_removed: usize,
        up_err: f64,
        up_source: UpSource,
        confidence: f64,
    }

    fn run(o: &SynthOptions) -> Rates {
        let p = synth::generate(o).unwrap();
        let c = clean(&p.cloud, &CleanOptions::default()).unwrap();
        let mut keep = vec![false; p.cloud.len()];
        for &i in &c.kept {
            keep[i] = true;
        }
        let rate = |want: &dyn Fn(u8) -> bool| {
            let (mut k, mut n) = (0usize, 0usize);
            for (&org, &kk) in p.organ.iter().zip(&keep) {
                if want(org) {
                    n += 1;
                    k += kk as usize;
                }
            }
            if n == 0 {
                f64::NAN
            } else {
                k as f64 / n as f64
            }
        };
        let plant = |o: u8| o == ORGAN_STEM || o == ORGAN_LEAF;
        Rates {
            background: rate(&|o| o == ORGAN_BACKGROUND),
            plant: rate(&plant),
            outliers: rate(&|o| o == ORGAN_OUTLIER),
            plant_removed: p
                .organ
                .iter()
                .zip(&keep)
                .filter(|(&o, &k)| plant(o) && !k)
                .count(),
            up_err: angle_deg(c.report.up, p.truth.frame.up),
            up_source: c.report.up_source,
            confidence: c.report.up_confidence,
        }
    }

    fn log(name: &str, r: &Rates) {
        eprintln!(
            "[clean/synth] {name}: kept background {:.4} plant {:.5} ({} removed) outliers {:.4}; \
             up {:?} err {:.2} deg conf {:.2}",
            r.background, r.plant, r.plant_removed, r.outliers, r.up_source, r.up_err, r.confidence
        );
    }

    #[test]
    fn with_ground_pot_and_outliers() {
        for (i, sp) in Species::ALL.into_iter().enumerate() {
            for pot in [false, true] {
                let mut o = SynthOptions::preset(sp, 0.7).with_seed(100 + i as u64);
                o.target_points = Some(60_000);
                o.outliers = 0.03;
                o.holes = 4;
                o.pot = pot;
                o.transform = Some(if pot {
                    Similarity::random(7 + i as u64)
                } else {
                    Similarity::y_up()
                });
                let r = run(&o);
                let name = format!("{sp:?} pot {pot}");
                log(&name, &r);
                assert!(r.background <= 0.01, "{name}");
                assert!(r.plant >= 0.99, "{name}");
                // Synthetic outliers fill the plant's (flat, for rosettes)
                // bounding box, so more of them lie within a few spacings
                // of a leaf, where no method can tell them apart.
                assert!(r.outliers <= 0.10, "{name}");
                assert_eq!(r.up_source, UpSource::GroundPlane, "{name}");
                assert!(r.up_err < 2.0, "{name}");
            }
        }
    }

    #[test]
    fn plant_only() {
        for (i, sp) in Species::ALL.into_iter().enumerate() {
            let mut o = SynthOptions::preset(sp, 0.7).with_seed(200 + i as u64);
            o.target_points = Some(40_000);
            o.ground = false;
            o.transform = Some(Similarity::random(30 + i as u64));
            let r = run(&o);
            let name = format!("{sp:?} plant-only");
            log(&name, &r);
            assert_eq!(r.plant_removed, 0, "{name}");
            assert_eq!(r.up_source, UpSource::PlantShape, "{name}");
            // Leaves facing up give the up axis; maize (leaves in one
            // vertical plane, drooping) defeats the shape cues, which the
            // confidence must then admit.
            if sp == Species::Maize {
                assert!(r.up_err < 10.0 || r.confidence < 0.3, "{name}");
            } else {
                assert!(r.up_err < 10.0, "{name}");
            }
        }
    }
}
