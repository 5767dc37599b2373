//! File I/O through the public API: round trips of every format and
//! encoding, input protection, and typed errors that name the file.

use std::path::Path;

use plantscan_core::io::{
    self, pcd, Format, NonFinitePolicy, PlyEncoding, ReadOptions, WriteOptions,
};
use plantscan_core::{
    ColorDepth, Error, FormatProblem, Mesh, PointCloud, Property, PropertyValues,
};

fn cloud(n: usize, depth: ColorDepth) -> PointCloud {
    let scale = match depth {
        ColorDepth::U8 => 255.0,
        ColorDepth::U16 => 65535.0,
        ColorDepth::F32 => 1024.0,
    };
    let mut c = PointCloud::from_positions(
        (0..n)
            .map(|i| [i as f64 * 0.01, (i as f64).sqrt(), 1e5 + i as f64 / 3.0].into())
            .collect(),
    );
    c.normals = Some(
        (0..n)
            .map(|i| [0.0, (i as f64).cos(), (i as f64).sin()].into())
            .collect(),
    );
    c.colors = Some(
        (0..n)
            .map(|i| [(i % 7) as f32 / scale, (i % 11) as f32 / scale, 1.0])
            .collect(),
    );
    c.alpha = Some((0..n).map(|i| (i % 3) as f32 / scale).collect());
    c.color_depth = depth;
    let p = |name: &str, values| Property {
        name: name.to_string(),
        values,
    };
    c.properties = vec![
        p(
            "a_i8",
            PropertyValues::I8((0..n).map(|i| (i as i8).wrapping_mul(-3)).collect()),
        ),
        p(
            "a_u8",
            PropertyValues::U8((0..n).map(|i| i as u8).collect()),
        ),
        p(
            "a_i16",
            PropertyValues::I16((0..n).map(|i| -(i as i16)).collect()),
        ),
        p(
            "a_u16",
            PropertyValues::U16((0..n).map(|i| i as u16 * 300).collect()),
        ),
        p(
            "label",
            PropertyValues::I32((0..n).map(|i| (i % 5) as i32 - 1).collect()),
        ),
        p(
            "a_u32",
            PropertyValues::U32((0..n).map(|i| u32::MAX - i as u32).collect()),
        ),
        p(
            "a_f32",
            PropertyValues::F32((0..n).map(|i| i as f32 / 7.0).collect()),
        ),
        p(
            "a_f64",
            PropertyValues::F64((0..n).map(|i| i as f64 / 7.0).collect()),
        ),
    ];
    c
}

fn mesh(n: usize) -> Mesh {
    let vertices = cloud(n, ColorDepth::U8);
    let faces: Vec<[u32; 3]> = (0..n as u32 - 2).map(|i| [i, i + 2, i + 1]).collect();
    let nf = faces.len();
    Mesh {
        vertices,
        faces,
        face_properties: vec![Property {
            name: "leaf".into(),
            values: PropertyValues::U16((0..nf as u16).collect()),
        }],
    }
}

#[test]
fn ply_meshes_and_clouds_round_trip_in_every_encoding() {
    let dir = tempfile::tempdir().unwrap();
    for encoding in [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let wo = WriteOptions {
            encoding,
            comments: vec!["integration".into()],
            ..Default::default()
        };
        let m = mesh(25);
        let p = dir.path().join("mesh.ply");
        io::write_ply_mesh(&p, &m, &wo).unwrap();
        let (back, report) = io::read_mesh(&p, &ReadOptions::default()).unwrap();
        assert_eq!(back, m, "{encoding:?}");
        assert_eq!(report.format, Format::Ply);
        assert_eq!(report.comments, vec!["integration".to_string()]);
        for depth in [ColorDepth::U8, ColorDepth::U16, ColorDepth::F32] {
            let c = cloud(40, depth);
            let p = dir.path().join("cloud.ply");
            io::write_ply_cloud(&p, &c, &wo).unwrap();
            let (back, _) = io::read_cloud(&p, &ReadOptions::default()).unwrap();
            assert_eq!(back, c, "{encoding:?} {depth:?}");
        }
    }
}

#[test]
fn pcd_and_text_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let c = cloud(30, ColorDepth::U8);
    for enc in [
        pcd::PcdEncoding::Ascii,
        pcd::PcdEncoding::Binary,
        pcd::PcdEncoding::BinaryCompressed,
    ] {
        let p = dir.path().join("c.pcd");
        pcd::write_pcd(&p, &c, enc, &WriteOptions::default()).unwrap();
        let (back, r) = io::read_cloud(&p, &ReadOptions::default()).unwrap();
        assert_eq!(back, c, "{enc:?}");
        assert_eq!(r.format, Format::Pcd);
    }
    // Text keeps values; integer properties come back as int, others as double.
    let mut t = c.clone();
    t.properties
        .retain(|p| p.name == "label" || p.name == "a_f64");
    let p = dir.path().join("c.csv");
    io::write_cloud(&p, &t, &WriteOptions::default()).unwrap();
    let (back, r) = io::read_cloud(&p, &ReadOptions::default()).unwrap();
    assert_eq!(back, t);
    assert_eq!(r.format, Format::Xyz);
}

#[test]
fn writing_never_overwrites_a_protected_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("scan.ply");
    io::write_ply_mesh(&input, &mesh(10), &WriteOptions::default()).unwrap();
    let before = std::fs::read(&input).unwrap();
    let (m, _) = io::read_mesh(&input, &ReadOptions::default()).unwrap();
    let wo = WriteOptions {
        protect: vec![input.clone()],
        ..Default::default()
    };
    let e = io::write_ply_mesh(&input, &m, &wo).unwrap_err();
    assert!(
        matches!(&e, Error::WouldOverwriteInput { path } if path == &input),
        "{e}"
    );
    assert!(e.to_string().contains("scan.ply"));
    // Also through another spelling of the same path.
    let other_spelling = dir.path().join(".").join("scan.ply");
    assert!(matches!(
        io::write_cloud(&other_spelling, &m.vertices, &wo),
        Err(Error::WouldOverwriteInput { .. })
    ));
    assert_eq!(std::fs::read(&input).unwrap(), before);
    // A missing output directory is an error, not created.
    let e = io::write_ply_mesh(&dir.path().join("nope/out.ply"), &m, &wo).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("does not exist"),
        "{e}"
    );
    assert!(!dir.path().join("nope").exists());
}

fn expect_format_error<T: std::fmt::Debug>(
    r: plantscan_core::Result<T>,
    kind: FormatProblem,
    path: &Path,
) {
    match r {
        Err(e @ Error::Format { .. }) => {
            assert!(e.to_string().contains(&path.display().to_string()), "{e}");
            let Error::Format { problem, .. } = e else {
                unreachable!()
            };
            assert_eq!(problem, kind);
        }
        other => panic!("expected {kind:?}, got {other:?}"),
    }
}

#[test]
fn corrupt_files_give_typed_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.ply");
    io::write_ply_mesh(&good, &mesh(50), &WriteOptions::default()).unwrap();
    let bytes = std::fs::read(&good).unwrap();

    let cut = dir.path().join("cut.ply");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    expect_format_error(
        io::read_mesh(&cut, &ReadOptions::default()),
        FormatProblem::Truncated,
        &cut,
    );

    let empty = dir.path().join("empty.pcd");
    std::fs::write(&empty, b"").unwrap();
    expect_format_error(
        io::read_cloud(&empty, &ReadOptions::default()),
        FormatProblem::Truncated,
        &empty,
    );

    let huge = dir.path().join("huge.ply");
    std::fs::write(
        &huge,
        b"ply\nformat binary_little_endian 1.0\nelement vertex 800000000\nproperty double x\nproperty double y\nproperty double z\nend_header\n\0\0\0\0",
    )
    .unwrap();
    expect_format_error(
        io::read_cloud(&huge, &ReadOptions::default()),
        FormatProblem::TooLarge,
        &huge,
    );

    let not_ply = dir.path().join("text.ply");
    std::fs::write(&not_ply, b"1 2 3\n").unwrap();
    expect_format_error(
        io::read_cloud(&not_ply, &ReadOptions::default()),
        FormatProblem::NotThisFormat,
        &not_ply,
    );

    let ragged = dir.path().join("ragged.xyz");
    std::fs::write(&ragged, b"1 2 3\n1 2\n").unwrap();
    expect_format_error(
        io::read_cloud(&ragged, &ReadOptions::default()),
        FormatProblem::HeaderBodyMismatch,
        &ragged,
    );

    let nan = dir.path().join("nan.xyz");
    std::fs::write(&nan, b"1 2 3\ninf 2 3\n5 6 7\n").unwrap();
    let refuse = ReadOptions {
        non_finite: NonFinitePolicy::Refuse,
        ..Default::default()
    };
    expect_format_error(
        io::read_cloud(&nan, &refuse),
        FormatProblem::NonFinite,
        &nan,
    );
    let (c, r) = io::read_cloud(&nan, &ReadOptions::default()).unwrap();
    assert_eq!(
        (c.len(), r.dropped_non_finite, r.dropped_indices),
        (2, 1, vec![1])
    );
}
