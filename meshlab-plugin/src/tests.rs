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
    assert!(measure_traits(&nan, &[], &[], &p, 0.0, true).is_err());
    assert!(measure_traits(&[0.0; 3], &[], &[], &p, -1.0, false)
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
    let t = traits_flat(&pos, &col, &[], &p, 1.0, false).unwrap();
    let r = pipeline::segment_cloud(&c, &segment_options(&p).unwrap()).unwrap();
    let d = measure_segmented(&c, &r, Some(1.0)).unwrap();
    assert_eq!(t.leaf_count as usize, d.plant.leaf_count);
    assert_eq!(t.leaf_id.len(), d.leaves.len());
    assert_eq!(t.stem_height, d.plant.stem_height.unwrap_or(f64::NAN));
    assert_eq!(
        t.stem_diameter.to_bits(),
        d.plant.stem_diameter.unwrap_or(f64::NAN).to_bits()
    );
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

fn mesh_params(separate: bool) -> MeshParams {
    MeshParams {
        depth: 0,
        trim: 0.5,
        fill_holes: true,
        scale: 0.0,
        separate,
        label_up_x: 0.0,
        label_up_y: 0.0,
        label_up_z: 0.0,
    }
}

#[test]
fn traits_with_area_are_the_cores_fill_leaf_areas() {
    let c = plant();
    let (pos, col) = flat(&c);
    let p = seg_params(0);
    let t = traits_flat(&pos, &col, &[], &p, 2.0, true).unwrap();
    let r = pipeline::segment_cloud(&c, &segment_options(&p).unwrap()).unwrap();
    let mut d = measure_segmented(&c, &r, Some(2.0)).unwrap();
    fill_leaf_areas(&mut d, &c, &r, false).unwrap();
    let want: Vec<f64> = d
        .leaves
        .iter()
        .map(|l| l.area.unwrap_or(f64::NAN))
        .collect();
    assert!(
        want.iter().filter(|a| a.is_finite()).count() >= 2,
        "{want:?}"
    );
    assert_eq!(t.leaf_area.len(), want.len());
    for (g, w) in t.leaf_area.iter().zip(&want) {
        assert!(g == w || (g.is_nan() && w.is_nan()), "{g} vs {w}");
    }
    assert_eq!(t.plant_leaf_area, d.plant.leaf_area.unwrap());
    assert!(t.table.contains("leaf area (cm²)"), "{}", t.table);
    // without area: NaN, as `plantscan measure --no-area`
    let n = traits_flat(&pos, &col, &[], &p, 2.0, false).unwrap();
    assert!(n.leaf_area.iter().all(|a| a.is_nan()) && n.plant_leaf_area.is_nan());
}

fn faces_by_leaf(face_leaf: &[i32]) -> std::collections::BTreeMap<i32, usize> {
    let mut m = std::collections::BTreeMap::new();
    for &l in face_leaf {
        *m.entry(l).or_insert(0) += 1;
    }
    m
}

#[test]
fn leaf_meshes_equal_measure_meshes_whether_segmented_here_or_labelled_before() {
    let c = plant();
    let (pos, col) = flat(&c);
    let p = seg_params(0);
    // the CLI's path: measure_segmented + fill_leaf_areas(keep_meshes)
    let r = pipeline::segment_cloud(&c, &segment_options(&p).unwrap()).unwrap();
    let mut d = measure_segmented(&c, &r, None).unwrap();
    let mesh = fill_leaf_areas(&mut d, &c, &r, true).unwrap();
    let want_faces = match &mesh.face_properties[0].values {
        plantscan_core::cloud::PropertyValues::I32(v) => faces_by_leaf(v),
        v => panic!("{v:?}"),
    };
    assert!(want_faces.len() >= 2, "{want_faces:?}");

    // segmented by the filter, one mesh with per-face leaf ids
    let one = leaf_meshes_flat(&pos, &col, &[], &[], &[], &p, &mesh_params(false)).unwrap();
    assert!(one.segmented && one.parts.is_empty());
    assert_eq!(one.faces.len(), 3 * mesh.faces.len());
    assert_eq!(faces_by_leaf(&one.face_leaf), want_faces);
    assert_eq!(one.face_colors.len(), one.faces.len());
    assert_eq!(
        one.leaf_id,
        d.leaves.iter().map(|l| l.id).collect::<Vec<_>>()
    );
    for (a, l) in one.leaf_area.iter().zip(&d.leaves) {
        assert_eq!(a.to_bits(), l.area.unwrap_or(f64::NAN).to_bits());
    }

    // labelled by the segmentation filter (labels + its up axis), one part per leaf
    let s = segment_flat(&pos, &col, &[], &p).unwrap();
    let mut m = mesh_params(true);
    (m.label_up_x, m.label_up_y, m.label_up_z) = (s.up_x, s.up_y, s.up_z);
    let sep = leaf_meshes_flat(&pos, &col, &[], &s.organ, &s.leaf, &p, &m).unwrap();
    assert!(!sep.segmented);
    assert_eq!(sep.parts.len(), want_faces.len());
    for part in &sep.parts {
        assert_eq!(
            part.faces.len() / 3,
            want_faces[&(part.id as i32)],
            "leaf {}",
            part.id
        );
        assert!(part
            .faces
            .iter()
            .all(|&v| (v as usize) < part.positions.len() / 3));
        let k = d.leaves.iter().position(|l| l.id == part.id).unwrap();
        let want = d.leaves[k].area.unwrap();
        assert!(
            (part.area - want).abs() <= 1e-9 * want,
            "{} vs {want}",
            part.area
        );
        assert_eq!(part.color.len(), 3);
    }
    assert!(sep.log.contains("total leaf area"), "{}", sep.log);

    // a scale gives cm²
    let mut m2 = mesh_params(true);
    m2.scale = 10.0;
    let cm = leaf_meshes_flat(&pos, &col, &[], &[], &[], &p, &m2).unwrap();
    assert!((cm.total_area - 100.0 * one.total_area).abs() <= 1e-9 * cm.total_area);
    assert_eq!(cm.units, "cm");
}

#[test]
fn leaf_meshes_refuse_leafless_layers_and_bad_parameters() {
    let c = plant();
    let (pos, col) = flat(&c);
    let p = seg_params(0);
    let n = c.len();
    let zeros = vec![0; n];
    let e = leaf_meshes(&pos, &col, &[], &[], &zeros, &p, &mesh_params(true)).unwrap_err();
    assert!(e.contains("no leaves"), "{e}");
    let mut m = mesh_params(true);
    m.depth = 12;
    let e = leaf_meshes(&pos, &col, &[], &[], &[], &p, &m).unwrap_err();
    assert!(e.contains("depth"), "{e}");
    let mut m = mesh_params(true);
    m.trim = 0.0;
    let e = leaf_meshes(&pos, &col, &[], &[], &[], &p, &m).unwrap_err();
    assert!(e.contains("trim"), "{e}");
    let e = leaf_meshes(&pos, &col, &[], &[], &[1, 2], &p, &mesh_params(true)).unwrap_err();
    assert!(e.contains("labels"), "{e}");
    let mut neg = vec![1; n];
    neg[0] = -1;
    let e = leaf_meshes(&pos, &col, &[], &[], &neg, &p, &mesh_params(true)).unwrap_err();
    assert!(e.contains("negative"), "{e}");
}
