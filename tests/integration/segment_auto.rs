//! `segment::auto`: accuracy per species on small synthetic plants,
//! invariance under similarity transforms and y-up, degenerate inputs.

use plantscan_core::clean::{clean, estimate_up_from_shape, CleanOptions};
use plantscan_core::metrics::adjusted_rand_index;
use plantscan_core::segment::auto::{segment, segment_points, AutoOptions};
use plantscan_core::segment::{Segmentation, ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use plantscan_core::synth::{self, Similarity, Species, SynthOptions, SynthPlant};
use plantscan_core::{Error, PointCloud};

fn plant(species: Species, stage: f64, seed: u64, transform: Option<Similarity>) -> SynthPlant {
    crate::common::synth_plant(species, stage, seed, 40_000, 4, transform)
}

/// (ARI over plant points, organ accuracy).
fn score(p: &SynthPlant, s: &Segmentation) -> (f64, f64) {
    score_truth(&p.organ, &p.leaf, s)
}

/// (ARI over plant points, organ accuracy) against true organs and leaf
/// ids given per point of the segmented cloud.
fn score_truth(organ: &[u8], leaf: &[u32], s: &Segmentation) -> (f64, f64) {
    let mut t = Vec::new();
    let mut q = Vec::new();
    let mut ok = 0usize;
    for i in 0..organ.len() {
        let o = organ[i];
        if o != 1 && o != 2 {
            continue;
        }
        t.push(if o == 2 { leaf[i] as i64 } else { 0 });
        q.push(match s.organ[i] {
            ORGAN_LEAF => s.leaf[i] as i64,
            ORGAN_STEM => 0,
            _ => -1,
        });
        ok += usize::from(s.organ[i] == o);
    }
    (adjusted_rand_index(&t, &q), ok as f64 / t.len() as f64)
}

/// Segments `p` with its true up axis (as the cleaner provides it from the
/// ground) and checks the result's consistency.
fn segment_known_up(p: &SynthPlant) -> Segmentation {
    let opts = AutoOptions {
        up: Some(p.truth.frame.up),
        ..Default::default()
    };
    let s = segment(&p.cloud, &opts).unwrap();
    check_consistency(&s, p.cloud.len());
    s
}

/// [`segment_known_up`], then prints and returns
/// (ARI over plant points, organ accuracy).
fn segment_and_score(p: &SynthPlant, label: &str) -> (f64, f64) {
    let s = segment_known_up(p);
    let (ari, organ) = score(p, &s);
    eprintln!(
        "{label}: ARI {ari:.3} organ {organ:.3} leaves {} / {}",
        s.leaf_count(),
        p.truth.leaf_count
    );
    (ari, organ)
}

fn check_consistency(s: &Segmentation, n: usize) {
    assert_eq!(s.method, "auto");
    assert_eq!(s.organ.len(), n);
    assert_eq!(s.leaf.len(), n);
    for (i, l) in s.leaves.iter().enumerate() {
        assert_eq!(l.id as usize, i + 1);
        assert!(l.points > 0);
        assert!(l.stipule.is_some() && l.apex.is_some());
    }
    for i in 0..n {
        if s.leaf[i] > 0 {
            assert_eq!(s.organ[i], ORGAN_LEAF);
            assert!(s.leaf[i] as usize <= s.leaves.len());
        }
    }
}

/// Thresholds measured on these exact plants with the up axis known (as
/// the cleaner provides it from the ground), a margin below the measured
/// values; the full table is `examples/seg_eval_auto.rs`.
#[test]
fn accuracy_per_species_with_known_up() {
    let cases = [
        // Measured 0.978 / 0.985, 0.988 / 0.996 and 0.977 / 0.976 since the
        // petiole ends where the blade outgrows it (not at a whole bin).
        (Species::Tomato, 0.8, 0.96, 0.975),
        (Species::Chilli, 0.8, 0.97, 0.985),
        (Species::Cauliflower, 0.3, 0.95, 0.965),
        // Maize: 0.839 / 0.971 before the upright-base retry, 0.804 / 0.921
        // with it (which gains 0.77 -> 0.86 on maize with ground, cleaned).
        (Species::Maize, 0.3, 0.78, 0.9),
        // Lettuce: ARI 0.372 / organ 0.986 / 11 of 22 leaves before the
        // sparse-cloud branch length, 0.501 / 0.848 / 23 of 22 with it,
        // 0.374 / 0.743 / 10 of 22 with the bin look-ahead (`bin_window`
        // 0.5: nested cups that part within a bin and touch again within
        // half a bin stay together, the inner head is walked as stem). The
        // look-ahead was kept for what it gains on every other species at
        // 40 k points and after cleaning (docs/segmentation.md, session 8);
        // this floor guards against losing more.
        (Species::Lettuce, 0.8, 0.35, 0.7),
    ];
    for (sp, stage, min_ari, min_organ) in cases {
        let p = plant(sp, stage, 1, None);
        let (ari, organ) = segment_and_score(&p, &format!("{sp} {stage}"));
        assert!(ari >= min_ari, "{sp} {stage}: ARI {ari:.3} < {min_ari}");
        assert!(
            organ >= min_organ,
            "{sp} {stage}: organ {organ:.3} < {min_organ}"
        );
    }
}

/// A maize top leaf that continues the stem's direction is a strip, not a
/// tube: the stem walk stops where the cross-section stops being ring-like
/// (this plant: organ accuracy 0.940 before, 57 % of the top leaf's lower
/// part walked as stem; 0.984 with the strip rule).
#[test]
fn maize_top_leaf_is_not_walked_as_stem() {
    let p = crate::common::eval_plant(Species::Maize, 0.3, 2);
    let (ari, organ) = segment_and_score(&p, "maize 0.3 seed 2");
    assert!(organ >= 0.97, "organ accuracy {organ:.3}");
    assert!(ari >= 0.95, "ARI {ari:.3}");
}

/// Two maize leaves that cross: the shortest paths reach the outer half of
/// leaf 4 through leaf 6, and the fused-leaf split made it a seventh leaf
/// (ARI 0.767, 7 of 6 leaves). It touches no stem point and begins past
/// the middle of leaf 4's geodesic span, so it joins leaf 4 (0.906, 6).
#[test]
fn a_crossed_leafs_outer_part_rejoins_its_leaf() {
    let p = crate::common::eval_plant(Species::Maize, 0.3, 3);
    let s = segment_known_up(&p);
    let (ari, organ) = score(&p, &s);
    eprintln!(
        "maize 0.3 seed 3: ARI {ari:.3} organ {organ:.3} leaves {}",
        s.leaf_count()
    );
    assert_eq!(s.leaf_count(), p.truth.leaf_count);
    assert!(ari >= 0.88, "ARI {ari:.3}");
    assert!(
        s.notes
            .iter()
            .any(|n| n.contains("detached leaf fragments")),
        "{:?}",
        s.notes
    );
}

/// A mature lettuce on the ground, cleaned (ground and outliers removed):
/// its short stem hides under the leaves, so the base is a small patch
/// whose running width (one spacing) made the stem walk reject the head
/// (9 leaf tips) as "too wide" and walk an outer leaf instead; the head
/// was then one leaf and no apex re-split candidate (ARI 0.309, 10 of 22
/// leaves; with the width floor 0.516, 13 of 22). The thin running width
/// came from stray points resuming the base's segment past its split; since
/// the skeleton ends a split segment for good, the running width is the
/// base patch's, the walk is cut one bin later, and the head's widest first
/// slices (5.6–6.4 wide) are now stem: ARI 0.516 → 0.492, organ accuracy
/// 0.934 → 0.878, 13 of 22 leaves.
#[test]
fn lettuce_on_the_ground_walks_into_its_head() {
    let mut o = SynthOptions::preset(Species::Lettuce, 0.8).with_seed(2);
    o.target_points = Some(150_000);
    o.holes = 6;
    o.ground = true;
    o.outliers = 0.01;
    let p = synth::generate(&o).unwrap();
    let c = clean(&p.cloud, &CleanOptions::default()).unwrap();
    let organ: Vec<u8> = c.kept.iter().map(|&i| p.organ[i]).collect();
    let leaf: Vec<u32> = c.kept.iter().map(|&i| p.leaf[i]).collect();
    let opts = AutoOptions {
        up: Some(p.truth.frame.up),
        ..Default::default()
    };
    let s = segment(&c.cloud, &opts).unwrap();
    check_consistency(&s, c.cloud.len());
    let (ari, organ_acc) = score_truth(&organ, &leaf, &s);
    eprintln!(
        "lettuce 0.8 seed 2 cleaned: ARI {ari:.3} organ {organ_acc:.3} leaves {} / {}",
        s.leaf_count(),
        p.truth.leaf_count
    );
    assert!(ari >= 0.45, "ARI {ari:.3}");
    assert!(organ_acc >= 0.85, "organ accuracy {organ_acc:.3}");
    assert!(s.leaf_count() >= 12, "leaf count {}", s.leaf_count());
}

/// Raw clouds of 40 k points (a bin is a few random points across): a
/// sampling gap inside one bin that closes again right after it used to
/// start two branches that stayed apart to the leaf's tip, over-splitting
/// leaves (before the bin look-ahead, `bin_window` 0: tomato 0.3 seed 3
/// ARI 0.807 with 9 of 6 leaves, maize 0.3 seed 1 0.703 with 10 of 6,
/// chilli 0.8 seed 2 0.516 with 13 of 15; with it 0.998 / 6, 0.978 / 6,
/// 0.983 / 16).
#[test]
fn raw_forty_thousand_points_keep_their_leaves_whole() {
    for (sp, stage, seed, exact) in [
        (Species::Tomato, 0.3, 3, true),
        (Species::Maize, 0.3, 1, true),
        (Species::Chilli, 0.8, 2, false),
    ] {
        let p = crate::common::synth_plant(sp, stage, seed, 40_000, 6, None);
        let s = segment_known_up(&p);
        let (ari, organ) = score(&p, &s);
        let label = format!("{sp} {stage} seed {seed}");
        eprintln!(
            "{label}: ARI {ari:.3} organ {organ:.3} leaves {} / {}",
            s.leaf_count(),
            p.truth.leaf_count
        );
        assert!(ari >= 0.95, "{label}: ARI {ari:.3}");
        assert!(organ >= 0.97, "{label}: organ accuracy {organ:.3}");
        if exact {
            assert_eq!(s.leaf_count(), p.truth.leaf_count, "{label}: leaf count");
        }
    }
}

/// The same plant in other frames (rotated + translated + scaled, y-up,
/// ×0.01, ×100), up axis estimated: the same segmentation quality.
#[test]
fn invariant_under_similarity_and_y_up() {
    let frames = [
        None,
        Some(Similarity::random(5)),
        Some(Similarity::y_up()),
        Some(Similarity::scaled(0.01)),
        Some(Similarity::scaled(100.0)),
    ];
    let mut results = Vec::new();
    for f in frames {
        let p = plant(Species::Tomato, 0.8, 2, f);
        let s = segment(&p.cloud, &AutoOptions::default()).unwrap();
        check_consistency(&s, p.cloud.len());
        let (ari, organ) = score(&p, &s);
        let up_err = up_error(&p, &s);
        eprintln!(
            "frame {:?}: ARI {ari:.3} organ {organ:.3} leaves {} up error {up_err:.1} deg",
            f.map(|s| s.scale),
            s.leaf_count()
        );
        results.push((ari, organ, s.leaf_count()));
    }
    let (a0, o0, n0) = results[0];
    assert!(a0 >= 0.95, "identity frame ARI {a0:.3}");
    for &(a, o, n) in &results[1..] {
        // Measured: 0.980 (identity, x0.01, x100) vs 0.985 (random frame,
        // y-up): the shape-based up estimate differs by ~0.3 deg between
        // frames and auto's discrete branch decisions follow it.
        assert!((a - a0).abs() <= 0.02, "ARI {a:.3} vs {a0:.3}");
        assert!((o - o0).abs() <= 0.02, "organ {o:.3} vs {o0:.3}");
        assert!(n.abs_diff(n0) <= 1, "leaf count {n} vs {n0}");
    }
}

#[test]
fn degenerate_inputs_give_errors_not_panics() {
    let opts = AutoOptions::default();
    assert!(matches!(
        segment(&PointCloud::default(), &opts),
        Err(Error::InvalidInput(_))
    ));
    let one = vec![[1.0, 2.0, 3.0].into()];
    assert!(matches!(
        segment_points(&one, &opts),
        Err(Error::InvalidInput(_))
    ));
    let same = vec![[1.0, 2.0, 3.0].into(); 1000];
    assert!(matches!(
        segment_points(&same, &opts),
        Err(Error::InvalidInput(_))
    ));
    let nan = vec![[f64::NAN, 0.0, 0.0].into(); 100];
    assert!(matches!(
        segment_points(&nan, &opts),
        Err(Error::InvalidInput(_))
    ));
    // A flat square: no extent along its normal.
    let flat: Vec<_> = (0..2500)
        .map(|i| [(i % 50) as f64, (i / 50) as f64, 0.0].into())
        .collect();
    let up = AutoOptions {
        up: Some([0.0, 0.0, 1.0].into()),
        ..Default::default()
    };
    assert!(segment_points(&flat, &up).is_err());
    // Bad options.
    let bad = AutoOptions {
        up: Some([0.0, 0.0, 0.0].into()),
        ..Default::default()
    };
    assert!(matches!(
        segment_points(&flat, &bad),
        Err(Error::InvalidOption { .. })
    ));
    let bad = AutoOptions {
        bin_width: f64::NAN,
        ..Default::default()
    };
    assert!(bad.validate().is_err());
}

#[test]
fn nan_points_and_no_plant_give_clear_results() {
    // A plant with some NaN points: those get organ 0, the rest is segmented.
    let p = plant(Species::Chilli, 0.5, 3, None);
    let mut pts = p.cloud.positions.clone();
    for i in (0..pts.len()).step_by(97) {
        pts[i] = [f64::NAN, 0.0, f64::INFINITY].into();
    }
    let s = segment_points(&pts, &AutoOptions::default()).unwrap();
    check_consistency(&s, pts.len());
    for i in (0..pts.len()).step_by(97) {
        assert_eq!(s.organ[i], ORGAN_NONE);
    }
    assert!(s.leaf_count() >= 3);
    // Random noise in a cube and a straight line: no panic, a result.
    let mut x = 12345u64;
    let mut rnd = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let cube: Vec<_> = (0..5000).map(|_| [rnd(), rnd(), rnd()].into()).collect();
    let s = segment_points(&cube, &AutoOptions::default()).unwrap();
    check_consistency(&s, cube.len());
    let line: Vec<_> = (0..3000)
        .map(|i| [0.001 * rnd(), 0.001 * rnd(), i as f64 * 0.01].into())
        .collect();
    let s = segment_points(&line, &AutoOptions::default()).unwrap();
    check_consistency(&s, line.len());
    assert_eq!(s.leaf_count(), 0);
}

/// Angle (degrees) between the up axis `s` estimated and the truth.
fn up_error(p: &SynthPlant, s: &Segmentation) -> f64 {
    let u = p.truth.frame.up;
    let dot = s.parameters["up_x"] * u.x + s.parameters["up_y"] * u.y + s.parameters["up_z"] * u.z;
    dot.clamp(-1.0, 1.0).acos().to_degrees()
}

/// A young chilli is about as wide as tall, and its shape-based up estimate
/// leans off the stem (seed 1 at the evaluation density: 12.9°; auto then
/// read 24° and 9 leaves for 8); a lettuce is near round, and its estimate
/// can come out upside down (171°, 178°). Neither estimate's base is a cut
/// stem end, and auto then also tries tilts of the estimate and its
/// reverse.
#[test]
fn up_axis_of_a_bushy_young_plant_and_a_round_head() {
    let cases = [
        (Species::Chilli, 0.3, 1, None, true),
        (Species::Chilli, 0.3, 1, Some(Similarity::random(101)), true),
        (Species::Lettuce, 0.3, 1, None, false),
        (
            Species::Lettuce,
            0.8,
            2,
            Some(Similarity::random(102)),
            false,
        ),
    ];
    for (sp, stage, seed, frame, dense) in cases {
        let p = if dense {
            crate::common::synth_plant(
                sp,
                stage,
                seed,
                crate::common::EVAL_POINTS,
                crate::common::EVAL_HOLES,
                frame,
            )
        } else {
            plant(sp, stage, seed, frame)
        };
        let u = p.truth.frame.up;
        let shape = estimate_up_from_shape(&p.cloud.positions).unwrap();
        let shape_err = shape.up.dot(&u).clamp(-1.0, 1.0).acos().to_degrees();
        let s = segment(&p.cloud, &AutoOptions::default()).unwrap();
        let err = up_error(&p, &s);
        eprintln!(
            "{sp} {stage} seed {seed} frame {:?}: shape estimate {shape_err:.1} deg off, auto {err:.1} deg, {} leaves, notes {:?}",
            frame.map(|f| f.scale),
            s.leaf_count(),
            s.notes
        );
        // Measured: chilli 2.7 / 2.9 deg (the stem leans 0-5 deg; before
        // the tilts 24 / 14.5), lettuce 2.9 / 5.5 deg.
        assert!(
            shape_err > 10.0,
            "{sp} {stage} seed {seed}: not a hard case"
        );
        assert!(err < 8.0, "{sp} {stage} seed {seed}: up error {err:.1} deg");
        if sp == Species::Chilli {
            assert_eq!(
                s.leaf_count(),
                p.truth.leaves.len(),
                "{sp} {stage} seed {seed}"
            );
        }
    }
}

/// Maize's arching leaves fool the shape-based up estimate (it was 120–130°
/// off on these plants); auto checks that the base it implies is a cut stem
/// end (a ring) and otherwise takes the axis whose base is.
#[test]
fn maize_up_axis_from_the_stem_end_in_any_frame() {
    for (seed, frame) in [
        (1, None),
        (3, Some(Similarity::random(11))),
        (2, Some(Similarity::y_up())),
    ] {
        let p = plant(Species::Maize, 0.3, seed, frame);
        let s = segment(&p.cloud, &AutoOptions::default()).unwrap();
        let u = p.truth.frame.up;
        let err = up_error(&p, &s);
        let (ari, _) = score(&p, &s);
        let known = AutoOptions {
            up: Some(u),
            ..Default::default()
        };
        let (ari_known, _) = score(&p, &segment(&p.cloud, &known).unwrap());
        eprintln!(
            "maize seed {seed}: up error {err:.1} deg, ARI {ari:.3} (up known {ari_known:.3}), notes {:?}",
            s.notes
        );
        // Measured: up error 0.9 / 4.4 / 3.0 deg; ARI 0.768 / 0.794 / 0.578
        // (0.839 / 0.788 / 0.804 with the true up: at this density a few
        // degrees still move auto's discrete branch decisions).
        assert!(err < 10.0, "maize seed {seed}: up error {err:.1} deg");
        assert!(
            ari >= 0.5 && ari >= ari_known - 0.3,
            "maize seed {seed}: ARI {ari:.3} vs {ari_known:.3} with the up axis known"
        );
    }
}
