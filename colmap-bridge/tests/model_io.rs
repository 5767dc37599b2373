//! Sparse-model I/O: round trips, hand-written fixtures, bad input.

use std::path::Path;

use plantscan_colmap::binary;
use plantscan_colmap::io::{read_model, write_model, ModelFormat};
use plantscan_colmap::model::{CameraModel, Reconstruction, CAMERA_MODELS};
use plantscan_colmap::synthetic::all_models_reconstruction;
use plantscan_colmap::text;
use plantscan_colmap::ModelStats;
use plantscan_core::{Error, FormatProblem};

fn p(name: &str) -> &Path {
    Path::new(name)
}

fn problem(e: &Error) -> FormatProblem {
    match e {
        Error::Format { problem, .. } => problem.clone(),
        other => panic!("expected a format error, got {other:?}"),
    }
}

fn from_bin(rec: &Reconstruction) -> Reconstruction {
    let mut r = Reconstruction {
        cameras: binary::read_cameras(&binary::write_cameras(rec), p("cameras.bin")).unwrap(),
        images: binary::read_images(&binary::write_images(rec), p("images.bin")).unwrap(),
        points3d: binary::read_points3d(&binary::write_points3d(rec), p("points3D.bin")).unwrap(),
        ..Default::default()
    };
    r.rigs = binary::read_rigs(&binary::write_rigs(rec), p("rigs.bin")).unwrap();
    r.frames = binary::read_frames(&binary::write_frames(rec), p("frames.bin")).unwrap();
    r
}

fn from_txt(rec: &Reconstruction) -> Reconstruction {
    Reconstruction {
        cameras: text::read_cameras(&text::write_cameras(rec), p("cameras.txt")).unwrap(),
        images: text::read_images(&text::write_images(rec), p("images.txt")).unwrap(),
        points3d: text::read_points3d(&text::write_points3d(rec), p("points3D.txt")).unwrap(),
        rigs: text::read_rigs(&text::write_rigs(rec), p("rigs.txt")).unwrap(),
        frames: text::read_frames(&text::write_frames(rec), p("frames.txt")).unwrap(),
    }
}

#[test]
fn camera_model_table_matches_colmap() {
    // Ids are the table index, names unique, counts per COLMAP's models.
    let expect = [
        3, 4, 4, 5, 8, 8, 12, 5, 4, 5, 12, 16, 4, 5, 3, 4, 6, 2, 5, 8,
    ];
    for (i, (m, id, name, n)) in CAMERA_MODELS.iter().enumerate() {
        assert_eq!(*id as usize, i);
        assert_eq!(m.id(), *id);
        assert_eq!(m.num_params(), expect[i], "{name}");
        assert_eq!(CameraModel::from_name(name), Some(*m));
        assert_eq!(CameraModel::from_id(*id), Some(*m));
        assert_eq!(*n, expect[i]);
    }
    assert_eq!(CameraModel::from_id(20), None);
    assert_eq!(CameraModel::from_id(-1), None);
    assert!(CameraModel::ThinPrismFisheye.in_colmap_3_8());
    assert!(!CameraModel::RadTanThinPrismFisheye.in_colmap_3_8());
}

#[test]
fn round_trip_every_camera_model_bin_txt_bin() {
    for seed in 0..4 {
        let rec = all_models_reconstruction(seed, 25, 200, seed % 2 == 0);
        assert_eq!(rec.cameras.len(), CAMERA_MODELS.len());
        rec.validate(p("m")).unwrap();
        let b = from_bin(&rec);
        assert_eq!(b, rec, "binary round trip, seed {seed}");
        let t = from_txt(&b);
        assert_eq!(t, rec, "text round trip, seed {seed}");
        // Binary bytes after going through text are identical.
        assert_eq!(binary::write_points3d(&t), binary::write_points3d(&rec));
        assert_eq!(binary::write_images(&t), binary::write_images(&rec));
        assert_eq!(binary::write_cameras(&t), binary::write_cameras(&rec));
        assert_eq!(binary::write_frames(&t), binary::write_frames(&rec));
        assert_eq!(binary::write_rigs(&t), binary::write_rigs(&rec));
    }
}

#[test]
fn model_folder_round_trip_and_detection() {
    let d = tempfile::tempdir().unwrap();
    let rec = all_models_reconstruction(9, 10, 50, true);
    let bin = d.path().join("bin");
    let files = write_model(&bin, &rec, ModelFormat::Binary, &[]).unwrap();
    assert_eq!(files.len(), 5);
    let (r, rep) = read_model(&bin).unwrap();
    assert_eq!(r, rec);
    assert_eq!(rep.format, ModelFormat::Binary);
    assert!(rep.rigs_and_frames);
    let txt = d.path().join("txt");
    write_model(&txt, &r, ModelFormat::Text, &[]).unwrap();
    let (r2, rep2) = read_model(&txt).unwrap();
    assert_eq!(r2, rec);
    assert_eq!(rep2.format, ModelFormat::Text);
    // A 3.x model has no rigs/frames files.
    let mut legacy = rec.clone();
    legacy.rigs.clear();
    legacy.frames.clear();
    let l = d.path().join("legacy");
    assert_eq!(
        write_model(&l, &legacy, ModelFormat::Binary, &[])
            .unwrap()
            .len(),
        3
    );
    assert!(!read_model(&l).unwrap().1.rigs_and_frames);
    // Only one of rigs/frames: ignored with a note.
    std::fs::copy(bin.join("rigs.bin"), l.join("rigs.bin")).unwrap();
    let (r3, rep3) = read_model(&l).unwrap();
    assert!(r3.rigs.is_empty());
    assert!(
        rep3.notes.iter().any(|n| n.contains("ignored")),
        "{:?}",
        rep3.notes
    );
    // Not a model.
    let e = read_model(d.path()).unwrap_err();
    assert_eq!(problem(&e), FormatProblem::NotThisFormat);
    // Never over an input.
    let protect = vec![bin.join("cameras.bin")];
    assert!(matches!(
        write_model(&bin, &rec, ModelFormat::Binary, &protect),
        Err(Error::WouldOverwriteInput { .. })
    ));
}

const CAMERAS_TXT: &str = "# Camera list with one line of data per camera:
#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
# Number of cameras: 2
1 SIMPLE_PINHOLE 3072 2304 2559.81 1536 1152
7 OPENCV 640 480 500.5 501.25 320 240 -0.01 0.002 1e-5 -2e-5
";

const IMAGES_TXT: &str = "# Image list with two lines of data per image:
#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME
#   POINTS2D[] as (X, Y, POINT3D_ID)
# Number of images: 2, mean observations per image: 2
1 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 1 P1180141.JPG
2362.39 248.498 58396 1784.7 268.254 59027 1784.7 268.254 -1
2 1 0 0 0 0.5 -0.25 2 7 sub/P1180142.JPG

";

const POINTS_TXT: &str = "# 3D point list with one line of data per point:
#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)
# Number of points: 2, mean track length: 1
58396 0.5 -1.5 2.25 255 0 17 0.75 1 0
59027 -3 4 5.5 1 2 3 -1 1 1
";

#[test]
fn hand_written_text_fixture_value_by_value() {
    let cams = text::read_cameras(CAMERAS_TXT, p("cameras.txt")).unwrap();
    assert_eq!(cams.len(), 2);
    let c1 = &cams[&1];
    assert_eq!(c1.model, CameraModel::SimplePinhole);
    assert_eq!((c1.width, c1.height), (3072, 2304));
    assert_eq!(c1.params, vec![2559.81, 1536.0, 1152.0]);
    let c7 = &cams[&7];
    assert_eq!(c7.model, CameraModel::OpenCv);
    assert_eq!(
        c7.params,
        vec![500.5, 501.25, 320.0, 240.0, -0.01, 0.002, 1e-5, -2e-5]
    );
    let ims = text::read_images(IMAGES_TXT, p("images.txt")).unwrap();
    assert_eq!(ims.len(), 2);
    let i1 = &ims[&1];
    assert_eq!(
        i1.cam_from_world.q,
        [0.851773, 0.0165051, 0.503764, -0.142941]
    );
    assert_eq!(i1.cam_from_world.t, [-0.737434, 1.02973, 3.74354]);
    assert_eq!(i1.camera_id, 1);
    assert_eq!(i1.name, "P1180141.JPG");
    assert_eq!(i1.points2d.len(), 3);
    assert_eq!(i1.points2d[0].xy, [2362.39, 248.498]);
    assert_eq!(i1.points2d[0].point3d_id, Some(58396));
    assert_eq!(i1.points2d[1].point3d_id, Some(59027));
    assert_eq!(i1.points2d[2].point3d_id, None);
    let i2 = &ims[&2];
    assert_eq!(i2.name, "sub/P1180142.JPG");
    assert_eq!(i2.camera_id, 7);
    assert!(i2.points2d.is_empty());
    // Camera centre of image 2: -R^T t with R = identity.
    let c = i2.cam_from_world.center();
    assert_eq!([c.x, c.y, c.z], [-0.5, 0.25, -2.0]);
    let pts = text::read_points3d(POINTS_TXT, p("points3D.txt")).unwrap();
    let a = &pts[&58396];
    assert_eq!(a.xyz, [0.5, -1.5, 2.25]);
    assert_eq!(a.rgb, [255, 0, 17]);
    assert_eq!(a.error, 0.75);
    assert_eq!(a.track.len(), 1);
    assert_eq!((a.track[0].image_id, a.track[0].point2d_idx), (1, 0));
    let rec = Reconstruction {
        cameras: cams,
        images: ims,
        points3d: pts,
        ..Default::default()
    };
    rec.validate(p("m")).unwrap();
    // Statistics as model_analyzer computes them: 2 observations (image 1),
    // 2 points, 2 images; error mean over the point with a known error.
    let s = ModelStats::of(&rec);
    assert_eq!(
        (
            s.cameras,
            s.images,
            s.registered_images,
            s.points,
            s.observations
        ),
        (2, 2, 2, 2, 2)
    );
    assert_eq!(s.mean_track_length, 1.0);
    assert_eq!(s.mean_observations_per_image, 1.0);
    assert_eq!(s.mean_reprojection_error, 0.75);
    assert!(s.to_text().contains("Mean reprojection error: 0.750000px"));
}

/// Little-endian helpers for hand-built binary files.
fn le(v: &mut Vec<u8>, bytes: &[u8]) {
    v.extend_from_slice(bytes);
}

fn hand_cameras() -> Vec<u8> {
    let mut v = Vec::new();
    le(&mut v, &1u64.to_le_bytes());
    le(&mut v, &3u32.to_le_bytes()); // camera_id
    le(&mut v, &2i32.to_le_bytes()); // SIMPLE_RADIAL
    le(&mut v, &800u64.to_le_bytes());
    le(&mut v, &600u64.to_le_bytes());
    for x in [700.0f64, 400.0, 300.0, -0.05] {
        le(&mut v, &x.to_le_bytes());
    }
    v
}

fn hand_images() -> Vec<u8> {
    let mut v = Vec::new();
    le(&mut v, &1u64.to_le_bytes());
    le(&mut v, &42u32.to_le_bytes());
    for x in [0.0f64, 1.0, 0.0, 0.0, 1.0, 2.0, 3.0] {
        le(&mut v, &x.to_le_bytes());
    }
    le(&mut v, &3u32.to_le_bytes());
    le(&mut v, b"a b.png\0");
    le(&mut v, &2u64.to_le_bytes());
    for (x, y, id) in [(10.5f64, 20.25f64, 9u64), (1.0, 2.0, u64::MAX)] {
        le(&mut v, &x.to_le_bytes());
        le(&mut v, &y.to_le_bytes());
        le(&mut v, &id.to_le_bytes());
    }
    v
}

fn hand_points() -> Vec<u8> {
    let mut v = Vec::new();
    le(&mut v, &1u64.to_le_bytes());
    le(&mut v, &9u64.to_le_bytes());
    for x in [1.5f64, -2.5, 1e-9] {
        le(&mut v, &x.to_le_bytes());
    }
    le(&mut v, &[10, 20, 30]);
    le(&mut v, &0.125f64.to_le_bytes());
    le(&mut v, &1u64.to_le_bytes());
    le(&mut v, &42u32.to_le_bytes());
    le(&mut v, &0u32.to_le_bytes());
    v
}

#[test]
fn hand_written_binary_fixture_value_by_value() {
    let cams = binary::read_cameras(&hand_cameras(), p("cameras.bin")).unwrap();
    let c = &cams[&3];
    assert_eq!(c.model, CameraModel::SimpleRadial);
    assert_eq!((c.width, c.height), (800, 600));
    assert_eq!(c.params, vec![700.0, 400.0, 300.0, -0.05]);
    let ims = binary::read_images(&hand_images(), p("images.bin")).unwrap();
    let im = &ims[&42];
    assert_eq!(im.name, "a b.png");
    assert_eq!(im.cam_from_world.q, [0.0, 1.0, 0.0, 0.0]);
    assert_eq!(im.cam_from_world.t, [1.0, 2.0, 3.0]);
    assert_eq!(im.points2d[0].xy, [10.5, 20.25]);
    assert_eq!(im.points2d[0].point3d_id, Some(9));
    assert_eq!(im.points2d[1].point3d_id, None);
    // 180° about x: centre = -R^T t = (-1, 2, 3).
    let ctr = im.cam_from_world.center();
    assert!((ctr - nalgebra::Point3::new(-1.0, 2.0, 3.0)).norm() < 1e-12);
    let pts = binary::read_points3d(&hand_points(), p("points3D.bin")).unwrap();
    let pt = &pts[&9];
    assert_eq!(pt.xyz, [1.5, -2.5, 1e-9]);
    assert_eq!(pt.rgb, [10, 20, 30]);
    assert_eq!(pt.error, 0.125);
    assert_eq!(pt.track[0].image_id, 42);
    let rec = Reconstruction {
        cameras: cams,
        images: ims,
        points3d: pts,
        ..Default::default()
    };
    rec.validate(p("m")).unwrap();
    // The writer reproduces the hand-built bytes exactly.
    assert_eq!(binary::write_cameras(&rec), hand_cameras());
    assert_eq!(binary::write_images(&rec), hand_images());
    assert_eq!(binary::write_points3d(&rec), hand_points());
    // The name with a space survives text too.
    let t = from_txt(&rec);
    assert_eq!(t.images[&42].name, "a b.png");
    assert_eq!(t, rec);
}

#[test]
fn truncated_binary_files_are_typed_errors_at_every_length() {
    let rec = all_models_reconstruction(3, 6, 20, true);
    let files: [(&str, Vec<u8>); 5] = [
        ("cameras.bin", binary::write_cameras(&rec)),
        ("images.bin", binary::write_images(&rec)),
        ("points3D.bin", binary::write_points3d(&rec)),
        ("rigs.bin", binary::write_rigs(&rec)),
        ("frames.bin", binary::write_frames(&rec)),
    ];
    for (name, bytes) in &files {
        for len in 0..bytes.len() {
            let cut = &bytes[..len];
            let path = Path::new(name);
            let r = match *name {
                "cameras.bin" => binary::read_cameras(cut, path).map(|_| ()),
                "images.bin" => binary::read_images(cut, path).map(|_| ()),
                "points3D.bin" => binary::read_points3d(cut, path).map(|_| ()),
                "rigs.bin" => binary::read_rigs(cut, path).map(|_| ()),
                _ => binary::read_frames(cut, path).map(|_| ()),
            };
            let e = r.expect_err("a truncated file must not parse");
            let pr = problem(&e);
            assert!(
                matches!(pr, FormatProblem::Truncated | FormatProblem::TooLarge),
                "{name} cut at {len}: {e}"
            );
            assert!(e.to_string().contains(name), "{e}");
        }
    }
}

#[test]
fn wrong_and_huge_counts_are_errors_not_allocations() {
    let good = hand_points();
    // Count one too many: the record is missing (truncated) or too large.
    let mut more = good.clone();
    more[..8].copy_from_slice(&2u64.to_le_bytes());
    let e = binary::read_points3d(&more, p("points3D.bin")).unwrap_err();
    assert!(matches!(
        problem(&e),
        FormatProblem::TooLarge | FormatProblem::Truncated
    ));
    // One too few: bytes left over.
    let mut fewer = good.clone();
    fewer[..8].copy_from_slice(&0u64.to_le_bytes());
    let e = binary::read_points3d(&fewer, p("points3D.bin")).unwrap_err();
    assert_eq!(problem(&e), FormatProblem::HeaderBodyMismatch);
    // Huge counts at every level: header, track length, points2D count.
    for huge in [u64::MAX, 1 << 40, u64::MAX / 8] {
        let mut h = good.clone();
        h[..8].copy_from_slice(&huge.to_le_bytes());
        let e = binary::read_points3d(&h, p("points3D.bin")).unwrap_err();
        assert_eq!(problem(&e), FormatProblem::TooLarge, "{e}");
        let mut t = good.clone();
        // Track length sits after id (8), xyz (24), rgb (3), error (8).
        let at = 8 + 8 + 24 + 3 + 8;
        t[at..at + 8].copy_from_slice(&huge.to_le_bytes());
        let e = binary::read_points3d(&t, p("points3D.bin")).unwrap_err();
        assert_eq!(problem(&e), FormatProblem::TooLarge, "{e}");
        assert!(e.to_string().contains("record 1 of 1"), "{e}");
        let mut im = hand_images();
        let at = 8 + 4 + 56 + 4 + 8; // after the NUL-terminated name
        im[at..at + 8].copy_from_slice(&huge.to_le_bytes());
        let e = binary::read_images(&im, p("images.bin")).unwrap_err();
        assert_eq!(problem(&e), FormatProblem::TooLarge, "{e}");
        let mut c = hand_cameras();
        c[..8].copy_from_slice(&huge.to_le_bytes());
        assert_eq!(
            problem(&binary::read_cameras(&c, p("cameras.bin")).unwrap_err()),
            FormatProblem::TooLarge
        );
    }
}

#[test]
fn unknown_camera_model_and_bad_text_are_typed_errors() {
    for bad_id in [20i32, -1, 99, i32::MAX] {
        let mut c = hand_cameras();
        c[12..16].copy_from_slice(&bad_id.to_le_bytes());
        let e = binary::read_cameras(&c, p("cameras.bin")).unwrap_err();
        assert_eq!(problem(&e), FormatProblem::BadValue);
        assert!(
            e.to_string()
                .contains(&format!("unknown camera model id {bad_id}")),
            "{e}"
        );
        assert!(e.to_string().contains("camera 3"), "{e}");
    }
    let cases: [(&str, &str, FormatProblem); 7] = [
        (
            "cameras",
            "1 NOT_A_MODEL 10 10 1 2 3\n",
            FormatProblem::BadValue,
        ),
        (
            "cameras",
            "1 PINHOLE 10 10 1 2 3\n",
            FormatProblem::Truncated,
        ),
        (
            "cameras",
            "1 PINHOLE 10 10 1 2 3 4 5\n",
            FormatProblem::HeaderBodyMismatch,
        ),
        (
            "cameras",
            "x PINHOLE 10 10 1 2 3 4\n",
            FormatProblem::BadValue,
        ),
        (
            "images",
            "1 1 0 0 0 0 0 0 1 a.png\n1 2\n",
            FormatProblem::BadValue,
        ),
        (
            "images",
            "1 1 0 0 0 0 0 1 a.png\n\n",
            FormatProblem::BadValue,
        ),
        ("points3D", "1 0 0 0 300 0 0 0.5\n", FormatProblem::BadValue),
    ];
    for (kind, txt, want) in cases {
        let path = Path::new(kind);
        let e = match kind {
            "cameras" => text::read_cameras(txt, path).map(|_| ()),
            "images" => text::read_images(txt, path).map(|_| ()),
            _ => text::read_points3d(txt, path).map(|_| ()),
        }
        .unwrap_err();
        assert_eq!(problem(&e), want, "{kind} `{txt}`: {e}");
        assert!(e.to_string().contains("line "), "{e}");
    }
    // Odd track.
    let e = text::read_points3d("1 0 0 0 1 2 3 0.5 4\n", p("points3D.txt")).unwrap_err();
    assert_eq!(problem(&e), FormatProblem::BadValue);
    // Duplicate ids.
    let e =
        text::read_cameras("1 PINHOLE 1 1 1 1 1 1\n1 PINHOLE 1 1 1 1 1 1\n", p("c")).unwrap_err();
    assert!(e.to_string().contains("duplicate camera id 1"), "{e}");
}

#[test]
fn dangling_references_fail_validation() {
    let base = Reconstruction {
        cameras: text::read_cameras(CAMERAS_TXT, p("c")).unwrap(),
        images: text::read_images(IMAGES_TXT, p("i")).unwrap(),
        points3d: text::read_points3d(POINTS_TXT, p("p")).unwrap(),
        ..Default::default()
    };
    base.validate(p("m")).unwrap();
    let mut r = base.clone();
    r.cameras.remove(&7);
    assert!(r
        .validate(p("m"))
        .unwrap_err()
        .to_string()
        .contains("unknown camera 7"));
    let mut r = base.clone();
    r.points3d.remove(&59027);
    assert!(r
        .validate(p("m"))
        .unwrap_err()
        .to_string()
        .contains("unknown 3D point 59027"));
    let mut r = base.clone();
    r.points3d.get_mut(&58396).unwrap().track[0].point2d_idx = 2;
    assert!(r.validate(p("m")).is_err());
    let mut r = base.clone();
    r.points3d.get_mut(&58396).unwrap().track[0].image_id = 5;
    assert!(r
        .validate(p("m"))
        .unwrap_err()
        .to_string()
        .contains("58396"));
    let mut r = base.clone();
    let mut extra = r.points3d[&58396].clone();
    extra.track[0].image_id = 5;
    r.points3d.insert(1, extra);
    assert!(r
        .validate(p("m"))
        .unwrap_err()
        .to_string()
        .contains("unknown image 5"));
    let mut r = base;
    r.cameras.get_mut(&1).unwrap().params.pop();
    assert!(r.validate(p("m")).is_err());
}

#[test]
fn g17_matches_printf_and_round_trips() {
    use plantscan_colmap::text::g17;
    // Values checked against C's printf("%.17g").
    let cases = [
        (0.5, "0.5"),
        (1.0, "1"),
        (-2.25, "-2.25"),
        (420.92547995592747, "420.92547995592747"),
        (0.1, "0.10000000000000001"),
        (1e-7, "9.9999999999999995e-08"),
        (1e21, "1e+21"),
        (123456789012345680.0, "1.2345678901234568e+17"),
        (0.0001, "0.0001"),
        (1e-5, "1.0000000000000001e-05"),
        (-0.0, "-0"),
        (0.0, "0"),
    ];
    for (v, want) in cases {
        assert_eq!(g17(v), want, "{v:e}");
    }
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20_000 {
        let v = f64::from_bits(rng.random::<u64>());
        if v.is_finite() {
            assert_eq!(
                g17(v).parse::<f64>().unwrap().to_bits(),
                v.to_bits(),
                "{v:e}"
            );
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]
    /// Random byte edits of valid files: a value or a typed error, never a
    /// panic (the fuzz targets do this at scale).
    #[test]
    fn mutated_binary_files_never_panic(
        which in 0usize..5,
        edits in proptest::collection::vec((0usize..4096, proptest::prelude::any::<u8>()), 1..8),
    ) {
        let rec = all_models_reconstruction(1, 4, 10, true);
        let mut b = match which {
            0 => binary::write_cameras(&rec),
            1 => binary::write_images(&rec),
            2 => binary::write_points3d(&rec),
            3 => binary::write_rigs(&rec),
            _ => binary::write_frames(&rec),
        };
        for (at, v) in edits {
            let n = b.len();
            b[at % n] = v;
        }
        let path = Path::new("m.bin");
        let _ = match which {
            0 => binary::read_cameras(&b, path).map(|_| ()),
            1 => binary::read_images(&b, path).map(|_| ()),
            2 => binary::read_points3d(&b, path).map(|_| ()),
            3 => binary::read_rigs(&b, path).map(|_| ()),
            _ => binary::read_frames(&b, path).map(|_| ()),
        };
    }
}
