//! Dense files, NVM import, up axis and scale, workspace discovery.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use plantscan_colmap::dense::{parse_array, parse_vis, vis_bytes, DenseArray};
use plantscan_colmap::frame::{
    parse_length_cm, scale_from_known_distance, up_from_reconstruction, Endpoint, KnownDistance,
};
use plantscan_colmap::io::{write_model, ModelFormat};
use plantscan_colmap::nvm::parse_nvm;
use plantscan_colmap::synthetic::{synthetic_model, SyntheticOptions};
use plantscan_colmap::workspace::{discover, CloudKind};
use plantscan_core::io::{write_ply_cloud, WriteOptions};
use plantscan_core::{Error, FormatProblem};

fn problem(e: &Error) -> FormatProblem {
    match e {
        Error::Format { problem, .. } => problem.clone(),
        other => panic!("expected a format error, got {other:?}"),
    }
}

#[test]
fn array_layout_is_channel_planar_row_major() {
    // 3 wide, 2 high, 2 channels, hand-built: value = 100·ch + 10·row + col.
    let mut b = b"3&2&2&".to_vec();
    for ch in 0..2 {
        for row in 0..2 {
            for col in 0..3 {
                b.extend_from_slice(&((100 * ch + 10 * row + col) as f32).to_le_bytes());
            }
        }
    }
    let a = parse_array(&b, Path::new("d.bin")).unwrap();
    assert_eq!((a.width, a.height, a.channels), (3, 2, 2));
    for ch in 0..2 {
        for row in 0..2 {
            for col in 0..3 {
                assert_eq!(
                    a.get(row, col, ch),
                    Some((100 * ch + 10 * row + col) as f32)
                );
            }
        }
    }
    assert_eq!(a.get(2, 0, 0), None);
    assert_eq!(a.to_bytes(), b);
    let mut z = DenseArray::zeros(4, 5, 3).unwrap();
    assert!(z.set(4, 3, 2, 7.5));
    assert!(!z.set(5, 0, 0, 1.0));
    let back = parse_array(&z.to_bytes(), Path::new("n.bin")).unwrap();
    assert_eq!(back, z);
    assert_eq!(back.data[2 * 20 + 4 * 4 + 3], 7.5);
}

#[test]
fn bad_arrays_are_typed_errors() {
    let p = Path::new("depth.bin");
    let good = DenseArray::zeros(2, 2, 1).unwrap().to_bytes();
    for len in 0..good.len() {
        assert!(parse_array(&good[..len], p).is_err(), "cut at {len}");
    }
    let mut extra = good.clone();
    extra.push(0);
    assert_eq!(
        problem(&parse_array(&extra, p).unwrap_err()),
        FormatProblem::HeaderBodyMismatch
    );
    for h in [
        &b"x&2&1&"[..],
        b"2&2&",
        b"2,2,1,",
        b"99999999999999999999999&1&1&",
    ] {
        assert!(parse_array(h, p).is_err());
    }
    // Huge dimensions: an error, not an allocation.
    let e = parse_array(b"4000000000&4000000000&3&", p).unwrap_err();
    assert!(matches!(
        problem(&e),
        FormatProblem::TooLarge | FormatProblem::Truncated
    ));
}

#[test]
fn vis_round_trip_and_bad_input() {
    let v = vec![vec![0, 3, 7], vec![], vec![u32::MAX]];
    let b = vis_bytes(&v);
    assert_eq!(b.len(), 8 + 4 * 3 + 4 * 4);
    assert_eq!(parse_vis(&b, Path::new("fused.ply.vis")).unwrap(), v);
    for len in 0..b.len() {
        assert!(
            parse_vis(&b[..len], Path::new("v")).is_err(),
            "cut at {len}"
        );
    }
    let mut huge = b.clone();
    huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    assert_eq!(
        problem(&parse_vis(&huge, Path::new("v")).unwrap_err()),
        FormatProblem::TooLarge
    );
    let mut n = b.clone();
    n[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(parse_vis(&n, Path::new("v")).is_err());
}

const NVM: &str = "NVM_V3

2
img0.jpg 1000 1 0 0 0 0 0 -5 0.0001 0
img1.jpg 1000 0.70710678118654757 0 0.70710678118654757 0 5 0 0 0 0

2
0 0 0 255 128 0 2 0 0 0 0 1 0 0.5 -0.5
1 1 1 10 20 30 1 1 5 -3 4
0
";

#[test]
fn nvm_fixture_value_by_value() {
    let m = parse_nvm(NVM, Path::new("s.nvm")).unwrap();
    assert_eq!(m.cameras.len(), 2);
    assert_eq!(m.cameras[0].name, "img0.jpg");
    assert_eq!(m.cameras[0].focal, 1000.0);
    assert_eq!(m.cameras[0].center, [0.0, 0.0, -5.0]);
    assert_eq!(m.cameras[0].radial, 0.0001);
    assert_eq!(m.points.len(), 2);
    assert_eq!(m.points[0].rgb, [255, 128, 0]);
    assert_eq!(m.points[0].measurements.len(), 2);
    assert_eq!(m.points[0].measurements[1].xy, [0.5, -0.5]);
    assert_eq!(m.points[1].measurements[0].feature, 5);
    assert!(!m.more_models);
    let rec = m.to_reconstruction();
    rec.validate(Path::new("s.nvm")).unwrap();
    // Camera centres survive the R, C -> cam_from_world conversion.
    for (k, c) in m.cameras.iter().enumerate() {
        let got = rec.images[&(k as u32 + 1)].cam_from_world.center();
        assert!((got - Point3::from(c.center)).norm() < 1e-12, "{got:?}");
    }
    // A point projects through the converted camera: point 1 at (0,0,0) is
    // straight ahead of camera 0 (at z = -5, R = I) → principal point.
    let im = &rec.images[&1];
    let q = im.cam_from_world.apply(&Point3::new(0.0, 0.0, 0.0));
    assert_eq!((q.x, q.y, q.z), (0.0, 0.0, 5.0));
    let cam = &rec.cameras[&1];
    assert_eq!(cam.params[3], -0.0001 * 1000.0 * 1000.0);
    assert_eq!(im.points2d[0].xy, [cam.params[1], cam.params[2]]);
    assert_eq!(rec.points3d.len(), 2);
}

#[test]
fn nvm_bad_input() {
    let p = Path::new("s.nvm");
    assert_eq!(
        problem(&parse_nvm("", p).unwrap_err()),
        FormatProblem::Truncated
    );
    assert_eq!(
        problem(&parse_nvm("PLY\n", p).unwrap_err()),
        FormatProblem::NotThisFormat
    );
    assert_eq!(
        problem(&parse_nvm("NVM_V3_R9T\n1\n", p).unwrap_err()),
        FormatProblem::Unsupported
    );
    assert_eq!(
        problem(&parse_nvm("NVM_V3\n99999999999\n", p).unwrap_err()),
        FormatProblem::TooLarge
    );
    // Every truncation of the fixture (at token boundaries) is an error or
    // a shorter valid file, never a panic.
    for len in 0..NVM.len() {
        let _ = parse_nvm(&NVM[..len], p);
    }
    let bad_index = NVM.replace("1 1 1 10 20 30 1 1 5", "1 1 1 10 20 30 1 7 5");
    assert!(parse_nvm(&bad_index, p)
        .unwrap_err()
        .to_string()
        .contains("image index 7"));
}

fn small_synthetic(seed: u64) -> plantscan_colmap::synthetic::SyntheticModel {
    let mut o = SyntheticOptions {
        points: 600,
        seed,
        ..Default::default()
    };
    o.plant.transform = Some(plantscan_core::synth::Similarity::random(seed + 100));
    o.plant.target_points = Some(20_000);
    synthetic_model(&o).unwrap()
}

#[test]
fn up_from_cameras_recovers_the_synthetic_up() {
    for seed in 0..5 {
        let s = small_synthetic(seed);
        s.rec.validate(Path::new("synthetic")).unwrap();
        assert!(s.rec.points3d.len() > 300, "{}", s.rec.points3d.len());
        let up = up_from_reconstruction(&s.rec).unwrap();
        let ang = up.vector().angle(&s.up).to_degrees();
        assert!(ang < 2.0, "seed {seed}: {ang:.2}° ({up:?})");
        assert_eq!(up.method, "camera plane");
        assert!(up.agreement > 0.99);
        // One ring only, or a tilted capture: still the right side.
        let mut one = s.rec.clone();
        one.images.retain(|id, _| *id <= 12);
        let u1 = up_from_reconstruction(&one).unwrap();
        assert!(u1.vector().angle(&s.up).to_degrees() < 2.0);
    }
}

#[test]
fn known_distance_gives_the_true_scale() {
    let s = small_synthetic(3);
    let a = s.rec.images[&1].name.clone();
    let b = s.rec.images[&7].name.clone();
    let ca = s.rec.images[&1].cam_from_world.center();
    let cb = s.rec.images[&7].cam_from_world.center();
    let true_cm = (ca - cb).norm() * s.cm_per_unit;
    let kd = KnownDistance {
        a: Endpoint::parse(&a).unwrap(),
        b: Endpoint::parse(&format!("image:{b}")).unwrap(),
        length_cm: true_cm,
    };
    let sc = scale_from_known_distance(&s.rec, &kd).unwrap();
    let got = sc.cm_per_unit.unwrap();
    assert!(
        (got / s.cm_per_unit - 1.0).abs() < 1e-9,
        "{got} vs {}",
        s.cm_per_unit
    );
    assert!(sc.source.contains(&a) && sc.source.contains("cm"));
    // Between two 3D points.
    let ids: Vec<u64> = s.rec.points3d.keys().copied().take(2).collect();
    let pa = Point3::from(s.rec.points3d[&ids[0]].xyz);
    let pb = Point3::from(s.rec.points3d[&ids[1]].xyz);
    let kd = KnownDistance {
        a: Endpoint::parse(&format!("point:{}", ids[0])).unwrap(),
        b: Endpoint::parse(&format!("point:{}", ids[1])).unwrap(),
        length_cm: (pa - pb).norm() * s.cm_per_unit,
    };
    let got = scale_from_known_distance(&s.rec, &kd)
        .unwrap()
        .cm_per_unit
        .unwrap();
    assert!((got / s.cm_per_unit - 1.0).abs() < 1e-9);
    // Unknown endpoints and degenerate distances are option errors.
    let kd = KnownDistance {
        a: Endpoint::Image("nope.png".into()),
        b: Endpoint::Image(a.clone()),
        length_cm: 1.0,
    };
    assert!(matches!(
        scale_from_known_distance(&s.rec, &kd),
        Err(Error::InvalidOption { .. })
    ));
    let kd = KnownDistance {
        a: Endpoint::Image(a.clone()),
        b: Endpoint::Image(a),
        length_cm: 1.0,
    };
    assert!(scale_from_known_distance(&s.rec, &kd).is_err());
    assert!(Endpoint::parse("point:x").is_err());
    assert_eq!(parse_length_cm("25cm"), Ok(25.0));
    assert_eq!(parse_length_cm("0.3 m"), Ok(30.0));
    assert_eq!(parse_length_cm("120mm"), Ok(12.0));
    assert_eq!(parse_length_cm("2in"), Ok(5.08));
    assert!(parse_length_cm("12").is_err());
    assert!(parse_length_cm("-1cm").is_err());
    assert!(parse_length_cm("1 furlong").is_err());
}

#[test]
fn discovery_picks_the_densest_cloud_and_warns_on_sparse_only() {
    let s = small_synthetic(1);
    let d = tempfile::tempdir().unwrap();
    let root = d.path();
    write_model(&root.join("sparse/0"), &s.rec, ModelFormat::Binary, &[]).unwrap();
    std::fs::create_dir_all(root.join("images")).unwrap();
    let w = discover(root).unwrap();
    assert_eq!(
        w.sparse_model.as_deref(),
        Some(root.join("sparse/0").as_path())
    );
    let c = w.densest().unwrap();
    assert_eq!(c.kind, CloudKind::Sparse);
    assert_eq!(c.points, s.rec.points3d.len() as u64);
    assert!(
        w.warnings.iter().any(|m| m.contains("rough")),
        "{:?}",
        w.warnings
    );
    assert!(w.images_dir.is_some());
    // Add a dense workspace with a fused cloud.
    let dense = root.join("dense");
    std::fs::create_dir_all(dense.join("stereo/depth_maps")).unwrap();
    write_model(&dense.join("sparse"), &s.rec, ModelFormat::Text, &[]).unwrap();
    write_ply_cloud(
        &dense.join("fused.ply"),
        &s.plant.cloud,
        &WriteOptions::default(),
    )
    .unwrap();
    std::fs::write(
        dense.join("fused.ply.vis"),
        vis_bytes(&vec![vec![0]; s.plant.cloud.len()]),
    )
    .unwrap();
    std::fs::write(
        dense.join("stereo/depth_maps/a.png.geometric.bin"),
        DenseArray::zeros(2, 2, 1).unwrap().to_bytes(),
    )
    .unwrap();
    let w = discover(root).unwrap();
    let c = w.densest().unwrap();
    assert_eq!(c.kind, CloudKind::Fused);
    assert_eq!(c.points, s.plant.cloud.len() as u64);
    assert!(c.vis.is_some());
    assert_eq!(w.depth_maps, 1);
    assert!(!w.warnings.iter().any(|m| m.contains("rough")));
    assert_eq!(w.other_models.len(), 1);
    // Not a folder.
    assert!(discover(&root.join("missing")).is_err());
}

#[test]
fn camera_up_matches_ground_plane_on_synthetic_plant() {
    let s = small_synthetic(2);
    let up = up_from_reconstruction(&s.rec).unwrap();
    let c = &s.plant.cloud;
    let g = plantscan_colmap::frame::ground_check(&c.positions, c.colors.as_deref(), &up.vector())
        .unwrap();
    assert!(g.agrees, "{g:?}");
    let n = Vector3::from(g.normal.unwrap());
    assert!(n.angle(&s.up).to_degrees() < 2.0);
}

#[test]
fn discovery_finds_visualsfm_nvm_and_pmvs_cloud() {
    let d = tempfile::tempdir().unwrap();
    let root = d.path();
    std::fs::write(root.join("scene.nvm"), NVM).unwrap();
    let models = root.join("scene.nvm.cmvs/00/models");
    std::fs::create_dir_all(&models).unwrap();
    let s = small_synthetic(0);
    write_ply_cloud(
        &models.join("option-0000.ply"),
        &s.plant.cloud,
        &WriteOptions::default(),
    )
    .unwrap();
    let w = discover(root).unwrap();
    assert_eq!(w.nvm.as_deref(), Some(root.join("scene.nvm").as_path()));
    assert!(w.sparse_model.is_none());
    let c = w.densest().unwrap();
    assert_eq!(c.kind, CloudKind::Pmvs);
    assert_eq!(c.points, s.plant.cloud.len() as u64);
    assert!(w
        .clouds
        .iter()
        .any(|c| c.kind == CloudKind::NvmSparse && c.points == 2));
}
