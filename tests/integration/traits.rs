//! Trait measurement (`plantscan_core::traits`) on synthetic plants with
//! their true segmentation: invariance under similarities, a strongly
//! curled leaf, degenerate inputs.

use plantscan_core::segment::{ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use plantscan_core::synth::{self, Similarity, Species, SynthOptions, SynthPlant};
use plantscan_core::traits::{measure, PlantTraits, TraitsInput, TraitsOptions};
use plantscan_core::Error;

fn plant(
    sp: Species,
    stage: f64,
    seed: u64,
    transform: Option<Similarity>,
    holes: usize,
) -> SynthPlant {
    crate::common::synth_plant(sp, stage, seed, 60_000, holes, transform)
}

fn organs(p: &SynthPlant) -> Vec<u8> {
    p.organ
        .iter()
        .map(|&o| match o {
            synth::ORGAN_STEM => ORGAN_STEM,
            synth::ORGAN_LEAF => ORGAN_LEAF,
            _ => ORGAN_NONE,
        })
        .collect()
}

fn traits_of(p: &SynthPlant) -> PlantTraits {
    let organ = organs(p);
    let mut input = TraitsInput::new(&p.cloud.positions, &organ, &p.leaf, p.truth.frame.up);
    input.scale_cm_per_unit = Some(1.0 / p.truth.frame.scale);
    measure(&input, &TraitsOptions::default()).unwrap()
}

/// Measured stem height and its absolute percentage error.
fn stem_height_ape(t: &PlantTraits, p: &SynthPlant) -> (f64, f64) {
    let h = t.plant.stem_height.expect("stem height");
    (
        h,
        100.0 * (h - p.truth.stem_height).abs() / p.truth.stem_height,
    )
}

fn rel(a: Option<f64>, b: Option<f64>) -> f64 {
    match (a, b) {
        (Some(a), Some(b)) => (a - b).abs() / a.abs().max(b.abs()).max(1e-12),
        (None, None) => 0.0,
        _ => f64::INFINITY,
    }
}

#[test]
fn traits_invariant_under_similarity() {
    let base = plant(Species::Chilli, 0.5, 4, None, 2);
    let a = traits_of(&base);
    assert_eq!(a.units, "cm");
    for (k, sim) in [
        Similarity::random(11),
        Similarity::y_up(),
        Similarity::scaled(0.01),
        Similarity::scaled(25.0),
    ]
    .into_iter()
    .enumerate()
    {
        let moved = plant(Species::Chilli, 0.5, 4, Some(sim), 2);
        let b = traits_of(&moved);
        assert_eq!(a.leaves.len(), b.leaves.len(), "case {k}");
        let mut worst = (0.0, String::new());
        let mut check = |what: String, x: Option<f64>, y: Option<f64>| {
            let r = rel(x, y);
            if r > worst.0 {
                worst = (r, what);
            }
        };
        check(
            "stem_height".into(),
            a.plant.stem_height,
            b.plant.stem_height,
        );
        check(
            "plant_height".into(),
            a.plant.plant_height,
            b.plant.plant_height,
        );
        for (la, lb) in a.leaves.iter().zip(&b.leaves) {
            check(format!("leaf {} length", la.id), la.length, lb.length);
            check(format!("leaf {} width", la.id), la.width, lb.width);
            check(
                format!("leaf {} chord", la.id),
                la.width_chord,
                lb.width_chord,
            );
            check(
                format!("leaf {} length_thesis", la.id),
                la.length_thesis,
                lb.length_thesis,
            );
            check(
                format!("leaf {} width_thesis", la.id),
                la.width_thesis,
                lb.width_thesis,
            );
        }
        assert!(
            worst.0 <= 0.005,
            "case {k}: {} differs by {:.3} % after the similarity",
            worst.1,
            100.0 * worst.0
        );
    }
}

#[test]
fn curled_leaf_length_within_two_percent() {
    // Mature maize: the lowest leaves arch and droop through 120°+.
    let p = plant(Species::Maize, 0.8, 1, None, 0);
    let t = traits_of(&p);
    let curled: Vec<_> = p
        .truth
        .leaves
        .iter()
        .filter(|l| l.curl_deg >= 120.0)
        .collect();
    assert!(
        !curled.is_empty(),
        "no leaf curled through 120° in this plant"
    );
    for tl in curled {
        let l = t.leaves.iter().find(|l| l.id == tl.id).unwrap();
        let e = l.length.unwrap() / tl.length - 1.0;
        let et = l.length_thesis.unwrap() / tl.length - 1.0;
        println!(
            "leaf {} curl {:.0}°: default {:+.2} %, thesis {:+.2} %",
            tl.id,
            tl.curl_deg,
            100.0 * e,
            100.0 * et
        );
        assert!(
            e.abs() <= 0.02,
            "leaf {} (curl {:.0}°): default length {:.3} vs truth {:.3} cm ({:+.2} %; thesis {:+.2} %)",
            tl.id,
            tl.curl_deg,
            l.length.unwrap(),
            tl.length,
            100.0 * e,
            100.0 * et
        );
    }
}

/// Young lettuce, seed 2 (the evaluation's density): its inner leaves are
/// broad, cupped, wavy and curled upward — crescents seen from above —
/// and a midrib through geodesic-slice centroids ran out to one distal
/// corner (+50…+65 %). The flattened blade's symmetry axis finds the apex.
#[test]
fn crescent_lettuce_leaves_follow_the_symmetry_axis() {
    let p = crate::common::eval_plant(Species::Lettuce, 0.3, 2);
    let organ = organs(&p);
    let mut input = TraitsInput::new(&p.cloud.positions, &organ, &p.leaf, p.truth.frame.up);
    input.scale_cm_per_unit = Some(1.0 / p.truth.frame.scale);
    let errors = |opts: &TraitsOptions| -> Vec<f64> {
        let t = measure(&input, opts).unwrap();
        p.truth
            .leaves
            .iter()
            .map(|tl| {
                let l = t.leaves.iter().find(|l| l.id == tl.id).unwrap();
                100.0 * (l.length.unwrap() / tl.length - 1.0)
            })
            .collect()
    };
    let flat = errors(&TraitsOptions::default());
    let slices = errors(&TraitsOptions {
        flat_midrib: false,
        ..TraitsOptions::default()
    });
    let mape = |v: &[f64]| v.iter().map(|e| e.abs()).sum::<f64>() / v.len() as f64;
    let worst = |v: &[f64]| v.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    eprintln!("flat midrib: {flat:.1?}\nslice midrib: {slices:.1?}");
    // The corner leaves show without the flattening (the test's premise).
    assert!(
        worst(&slices) > 40.0,
        "slice midrib worst {:.1} %",
        worst(&slices)
    );
    assert!(
        worst(&flat) < 25.0,
        "flat midrib worst {:.1} %",
        worst(&flat)
    );
    assert!(
        mape(&flat) < 0.6 * mape(&slices),
        "MAPE {:.2} vs {:.2} %",
        mape(&flat),
        mape(&slices)
    );
}

/// Stem height along a stem whose top leaf's petiole continues the main
/// chain (young chilli and tomato): the thin-tail cut and the spline
/// centreline keep the highest attachment at its node. Before them the
/// young chilli read +15…+25 %.
#[test]
fn stem_height_of_young_stemmed_plants_within_three_percent() {
    let mut apes = Vec::new();
    for (sp, seed) in [
        (Species::Chilli, 2),
        (Species::Chilli, 3),
        (Species::Tomato, 1),
    ] {
        // The evaluation's density (150 000 points; traits_eval).
        let p = crate::common::eval_plant(sp, 0.3, seed);
        let t = traits_of(&p);
        let (h, ape) = stem_height_ape(&t, &p);
        eprintln!(
            "{sp:?} seed {seed}: stem {h:.3} vs {:.3} cm ({ape:.2} %)",
            p.truth.stem_height
        );
        assert!(ape < 6.0, "{sp:?} seed {seed}: {ape:.2} %");
        apes.push(ape);
    }
    let mape = apes.iter().sum::<f64>() / apes.len() as f64;
    assert!(mape <= 3.0, "stem height MAPE {mape:.2} %");
}

/// Cauliflower: 9 or 18 petioles leave a short, thick stem a few
/// millimetres apart and bend up towards their blades. Each petiole's own
/// line back to the centreline missed its node by up to a stem diameter
/// (a near-parallel one slid to the stem's base), and the top leaf's
/// petiole continued the main chain, so that leaf attached at its blade's
/// base: 0.3 seed 1 read +55 % (the top leaf), 0.8 seed 2 +45 %. Joins
/// less the plant's median gap (`stem::pool_petiole_joins`) read +0.6 %
/// and +9 %.
#[test]
fn stem_height_of_a_cauliflower_from_its_petioles_joins() {
    for (stage, seed, tol) in [(0.3, 1, 6.0), (0.8, 2, 15.0)] {
        let p = crate::common::eval_plant(Species::Cauliflower, stage, seed);
        let t = traits_of(&p);
        let (h, ape) = stem_height_ape(&t, &p);
        eprintln!(
            "cauliflower {stage} seed {seed}: stem {h:.3} vs {:.3} cm ({ape:.2} %)",
            p.truth.stem_height
        );
        assert!(ape < tol, "cauliflower {stage} seed {seed}: {ape:.2} %");
    }
}

/// A young lettuce (short, thick stem; lettuce 0.3 seed 4 of traits_eval):
/// its lowest stem point sits 4σ of noise below the stem's end, and when
/// that point alone was the source of the stem's geodesic slices they
/// were arcs spreading from one side, the base landed 0.44 cm off the axis
/// and the stem height read +66 %. The band from the 5th-lowest point, the
/// rank-based low edge and the blades followed back to the stem surface
/// give a base on the axis and +2.5 %.
#[test]
fn young_lettuce_stem_base_on_the_axis() {
    let p = crate::common::eval_plant(Species::Lettuce, 0.3, 4);
    let t = traits_of(&p);
    let b = nalgebra::Point3::from(t.plant.stem_base.expect("stem base"));
    let off = (b - p.truth.stem.base_model).norm() / p.truth.frame.scale;
    let (h, ape) = stem_height_ape(&t, &p);
    eprintln!(
        "base {off:.3} cm off; stem {h:.3} vs {:.3} cm ({ape:.2} %)",
        p.truth.stem_height
    );
    assert!(off < 0.1, "stem base {off:.3} cm from the truth");
    assert!(ape < 6.0, "stem height {ape:.2} %");
}

/// Stem diameter at the base from the stem tube's hollow circles. A
/// mature cauliflower's thick stem is sparse (40–170 points per 0.5 cm)
/// and ringed by petioles: the centreline's own ring radius read 0.95 cm
/// for 1.53 (a diameter 38 % short); the hollow circles read it within
/// 0.1 %. A young chilli's thin stem (radius 0.19 cm) carries noise of a
/// quarter of its radius: +6 %.
#[test]
fn stem_diameter_of_a_thick_sparse_stem_and_a_thin_noisy_one() {
    for (sp, stage, seed, tol) in [
        (Species::Cauliflower, 0.8, 2, 3.0),
        (Species::Chilli, 0.3, 1, 10.0),
    ] {
        let p = crate::common::eval_plant(sp, stage, seed);
        let t = traits_of(&p);
        let d = t.plant.stem_diameter.expect("stem diameter");
        let truth = 2.0 * p.truth.stem.radius_base;
        let ape = 100.0 * (d - truth).abs() / truth;
        eprintln!("{sp:?} {stage} {seed}: diameter {d:.3} vs {truth:.3} cm ({ape:.2} %)");
        assert!(ape < tol, "{sp:?}: stem diameter {d:.3} vs {truth:.3} cm");
    }
}

/// A sparse tomato (30 000 points with the ground: ~10–20 stem points per
/// slice; the plant of `cli/tests/colmap.rs`'s synthetic workspace): its
/// stem's slices fall apart into arcs, and at a node the petiole's first
/// piece held more points than either arc; the main chain stepped into the
/// largest piece, left the stem into a petiole and read 4.6 cm (13.7 cm
/// with the lowest point as the source) for 16.3. The heaviest path stays
/// on the stem.
#[test]
fn sparse_stem_is_followed_past_its_petioles() {
    let mut o = SynthOptions::preset(Species::Tomato, 0.6).with_seed(11);
    o.target_points = Some(30_000);
    o.transform = Some(Similarity::random(111));
    let p = synth::generate(&o).unwrap();
    let t = traits_of(&p);
    let (h, ape) = stem_height_ape(&t, &p);
    let len = t.plant.stem_length.expect("stem length");
    eprintln!(
        "stem {h:.3} vs {:.3} cm ({ape:.2} %), length {len:.3} vs {:.3}",
        p.truth.stem_height, p.truth.stem.length
    );
    assert!(ape < 10.0, "stem height {ape:.2} %");
    assert!(
        (len / p.truth.stem.length - 1.0).abs() < 0.1,
        "stem length {len:.3} vs {:.3}",
        p.truth.stem.length
    );
}

#[test]
fn degenerate_inputs_give_clear_results() {
    // nalgebra is not a dependency of this crate: take the point and vector
    // types from a synthetic plant (identity frame, z up).
    let p = plant(Species::Tomato, 0.4, 2, None, 0);
    let up = p.truth.frame.up;
    let o = p.cloud.positions[0];
    let d = p.cloud.positions[1] - o;
    let x = (d - up * d.dot(&up)).normalize();
    let at = |a: f64, b: f64| o + x * a + up * b;
    let opts = TraitsOptions::default();
    // Nothing labelled.
    let pts = vec![at(0.0, 0.0); 5];
    let none = vec![ORGAN_NONE; 5];
    let zero = vec![0u32; 5];
    let e = measure(&TraitsInput::new(&pts, &none, &zero, up), &opts).unwrap_err();
    assert!(matches!(e, Error::InvalidInput(_)), "{e}");
    // Mismatched lengths, zero up.
    let e = measure(&TraitsInput::new(&pts, &none[..3], &zero, up), &opts).unwrap_err();
    assert!(e.to_string().contains("organ codes"), "{e}");
    let leaf = vec![ORGAN_LEAF; 5];
    let ones = vec![1u32; 5];
    let e = measure(&TraitsInput::new(&pts, &leaf, &ones, up * 0.0), &opts).unwrap_err();
    assert!(e.to_string().contains("up"), "{e}");
    // NaN on a labelled point.
    let mut bad = pts.clone();
    bad[2].x = f64::NAN;
    let e = measure(&TraitsInput::new(&bad, &leaf, &ones, up), &opts).unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");

    // 1, 2, 3 leaf points; identical points; collinear points; no stem.
    for k in 1..=3 {
        let pts: Vec<_> = (0..k).map(|i| at(i as f64, 1.0)).collect();
        let t = measure(
            &TraitsInput::new(&pts, &vec![ORGAN_LEAF; k], &vec![1; k], up),
            &opts,
        )
        .unwrap();
        assert_eq!(t.plant.leaf_count, 1);
        let l = &t.leaves[0];
        assert!(l.partial && !l.notes.is_empty(), "{k} points: {l:?}");
        assert!(l.width.is_none());
        assert!(t.plant.stem_height.is_none());
        assert!(t.method.notes.iter().any(|n| n.contains("no stem")));
    }
    let same = vec![at(1.0, 3.0); 50];
    let t = measure(
        &TraitsInput::new(&same, &[ORGAN_LEAF; 50], &[3; 50], up),
        &opts,
    )
    .unwrap();
    assert!(t.leaves[0].length.is_none() && t.leaves[0].partial);
    let line: Vec<_> = (0..200).map(|i| at(0.01 * i as f64, 1.0)).collect();
    let t = measure(
        &TraitsInput::new(&line, &[ORGAN_LEAF; 200], &[2; 200], up),
        &opts,
    )
    .unwrap();
    let l = &t.leaves[0];
    let len = l.length.expect("a line has a length");
    assert!((len - 1.99).abs() < 0.1, "collinear length {len}");
    assert!(l.width_thesis.unwrap_or(0.0) < 1e-9);
    // A real plant whose stem labels are removed: leaves still measured.
    let organ: Vec<u8> = organs(&p)
        .into_iter()
        .map(|o| if o == ORGAN_STEM { ORGAN_NONE } else { o })
        .collect();
    let t = measure(
        &TraitsInput::new(&p.cloud.positions, &organ, &p.leaf, up),
        &opts,
    )
    .unwrap();
    assert_eq!(t.plant.leaf_count, p.truth.leaf_count);
    assert!(t.plant.stem_height.is_none());
    assert!(t.leaves.iter().all(|l| l.length.is_some()));
    assert_eq!(t.units, "model units");
    // Invalid options.
    let o = TraitsOptions {
        neighbors: 2,
        ..TraitsOptions::default()
    };
    assert!(o.validate().is_err());
}
