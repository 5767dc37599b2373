//! The Rust side alone: the flat-array entry points against the core called
//! directly, errors and panics turned into messages.

use super::*;
use plantscan_core::synth::{self, Species, SynthOptions};

fn plant() -> PointCloud {
    let mut o = SynthOptions::preset(Species::Tomato, 0.4).with_seed(7);
    o.target_points = Some(6_000);
    synth::generate(&o).unwrap().cloud
}

fn flat(c: &PointCloud) -> (Vec<f64>, Vec<f32>) {
    (
        c.positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect(),
        c.colors
            .as_ref()
            .map(|cs| cs.iter().flatten().copied().collect())
            .unwrap_or_default(),
    )
}

fn seg_params(method: u8) -> SegmentParams {
    SegmentParams {
        method,
        radius: 0.0,
        min_points: 0,
        clean: true,
        up_x: 0.0,
        up_y: 0.0,
        up_z: 0.0,
    }
}

#[test]
fn guard_turns_a_panic_into_an_error_message() {
    let r: Result<(), String> = guard("test", || panic!("boom {}", 42));
    let e = r.unwrap_err();
    assert!(e.contains("boom 42") && e.contains("internal error"), "{e}");
    let r: Result<u8, String> = guard("test", || Err(Error::InvalidInput("bad".into())));
    assert!(r.unwrap_err().contains("bad"));
}

#[test]
fn bad_arrays_are_errors_not_panics() {
    let p = seg_params(0);
    assert!(segment_cloud(&[], &[], &[], &p)
        .unwrap_err()
        .contains("no vertices"));
    assert!(segment_cloud(&[1.0, 2.0], &[], &[], &p)
        .unwrap_err()
        .contains("whole number"));
    assert!(segment_cloud(&[0.0; 6], &[0.5; 3], &[], &p)
        .unwrap_err()
        .contains("colour"));
    let nan = vec![f64::NAN; 300];
    assert!(segment_cloud(&nan, &[], &[], &p).is_err());
    assert!(measure_traits(&nan, &[], &[], &p, 0.0).is_err());
    assert!(measure_traits(&[0.0; 3], &[], &[], &p, -1.0)
        .unwrap_err()
        .contains("scale"));
    let c = CleanParams {
        up_x: 0.0,
        up_y: 0.0,
        up_z: 0.0,
        voxel_size: -1.0,
        ground: true,
        vegetation: 0,
        sor_k: 16,
        sor_std: 2.0,
        ror_radius: 0.0,
        ror_min: 4,
        all_components: false,
    };
    assert!(clean_cloud(&[0.0; 3], &[], &[], &c)
        .unwrap_err()
        .contains("voxel_size"));
}

#[test]
fn radius_for_auto_is_refused_like_the_cli() {
    let mut p = seg_params(0);
    p.radius = 0.3;
    let e = segment_options(&p).unwrap_err().to_string();
    assert!(e.contains("radius"), "{e}");
    p.method = 1;
    assert!(segment_options(&p).is_ok());
}

#[test]
fn flat_segmentation_equals_the_pipeline() {
    let c = plant();
    let (pos, col) = flat(&c);
    let p = seg_params(0);
    let r = segment_flat(&pos, &col, &[], &p).unwrap();
    let direct = pipeline::segment_cloud(&c, &segment_options(&p).unwrap()).unwrap();
    let s = &direct.segmentation;
    assert_eq!(r.organ.len(), c.len());
    assert!(r.organ.iter().zip(&s.organ).all(|(&a, &b)| a == b as i32));
    assert!(r.leaf.iter().zip(&s.leaf).all(|(&a, &b)| a == b as i32));
    assert_eq!(r.leaf_count as usize, s.leaf_count());
    assert!(r.leaf_count >= 2, "{} leaves", r.leaf_count);
    assert_eq!(r.stem_points + r.leaf_points + r.unlabelled_points, c.len());
    assert_eq!(r.colors.len(), 3 * c.len());
}

#[test]
fn euclidean_reports_its_radius() {
    let c = plant();
    let (pos, col) = flat(&c);
    let r = segment_flat(&pos, &col, &[], &seg_params(1)).unwrap();
    assert!(r.radius.is_finite() && r.radius > 0.0, "{}", r.radius);
    let a = segment_flat(&pos, &col, &[], &seg_params(0)).unwrap();
    assert!(a.radius.is_nan());
}

#[test]
fn flat_traits_equal_measure_segmented() {
    let c = plant();
    let (pos, col) = flat(&c);
    let p = seg_params(0);
    let t = traits_flat(&pos, &col, &[], &p, 1.0).unwrap();
    let r = pipeline::segment_cloud(&c, &segment_options(&p).unwrap()).unwrap();
    let d = measure_segmented(&c, &r, Some(1.0)).unwrap();
    assert_eq!(t.leaf_count as usize, d.plant.leaf_count);
    assert_eq!(t.leaf_id.len(), d.leaves.len());
    assert_eq!(t.stem_height, d.plant.stem_height.unwrap_or(f64::NAN));
    for (k, l) in d.leaves.iter().enumerate() {
        assert_eq!(t.leaf_id[k], l.id);
        assert_eq!(
            t.leaf_length[k].to_bits(),
            l.length.unwrap_or(f64::NAN).to_bits()
        );
    }
    assert_eq!(t.units, "cm");
    assert!(t.table.contains("leaves"));
    let j: serde_json::Value = serde_json::from_str(&t.json).unwrap();
    assert_eq!(j["plant"]["leaf_count"], d.plant.leaf_count);
}

#[test]
fn cleaning_keeps_a_subset_with_sources() {
    let c = plant();
    let (pos, col) = flat(&c);
    let p = CleanParams {
        up_x: 0.0,
        up_y: 0.0,
        up_z: 0.0,
        voxel_size: 0.0,
        ground: true,
        vegetation: 0,
        sor_k: 16,
        sor_std: 2.0,
        ror_radius: 0.0,
        ror_min: 4,
        all_components: false,
    };
    let r = clean_flat(&pos, &col, &[], &p).unwrap();
    let n = r.source.len();
    assert!(n > 0 && n < c.len(), "{n} of {}", c.len());
    assert_eq!(r.positions.len(), 3 * n);
    for (k, &s) in r.source.iter().enumerate() {
        assert_eq!(r.positions[3 * k], pos[3 * s as usize]);
    }
    assert!(r.ground_found);
    assert!(r.log.contains("ground"), "{}", r.log);
}
