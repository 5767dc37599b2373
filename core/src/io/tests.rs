//! Tests of the readers and writers (all data generated here).

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

use super::pcd::{self, PcdEncoding};
use super::*;
use crate::cloud::{ColorDepth, Mesh, PointCloud, Property, PropertyValues};
use crate::error::{Error, FormatProblem};

// ---------------------------------------------------------------------------
// Fixtures
// ---------------------------------------------------------------------------

/// A cloud with every attribute: normals, colours exactly representable in
/// `depth`, alpha, and one property of every type (extremes included).
fn full_cloud(n: usize, depth: ColorDepth) -> PointCloud {
    let ch = |i: usize, k: usize| -> f32 {
        match depth {
            ColorDepth::U8 => ((i * 37 + k * 91) % 256) as f32 / 255.0,
            ColorDepth::U16 => ((i * 4099 + k * 7) % 65536) as f32 / 65535.0,
            ColorDepth::F32 => ((i * 13 + k) as f32 * 0.0137).fract(),
        }
    };
    let mut c = PointCloud::from_positions(
        (0..n)
            .map(|i| {
                let t = i as f64;
                Point3::new(t * 0.1 + 1e-9, -t * 1.7e3, (t * 0.3).sin() * 1e6)
            })
            .collect(),
    );
    c.normals = Some(
        (0..n)
            .map(|i| Vector3::new((i as f64).cos(), (i as f64).sin(), 0.123456789))
            .collect(),
    );
    c.colors = Some((0..n).map(|i| [ch(i, 0), ch(i, 1), ch(i, 2)]).collect());
    c.alpha = Some((0..n).map(|i| ch(i, 3)).collect());
    c.color_depth = depth;
    let pick = |i: usize, lo: f64, hi: f64| {
        if i % 3 == 0 {
            lo
        } else if i % 3 == 1 {
            hi
        } else {
            (i as f64).min(hi)
        }
    };
    c.properties = vec![
        prop(
            "p_i8",
            PropertyValues::I8((0..n).map(|i| pick(i, -128.0, 127.0) as i8).collect()),
        ),
        prop(
            "p_u8",
            PropertyValues::U8((0..n).map(|i| pick(i, 0.0, 255.0) as u8).collect()),
        ),
        prop(
            "p_i16",
            PropertyValues::I16((0..n).map(|i| pick(i, -32768.0, 32767.0) as i16).collect()),
        ),
        prop(
            "p_u16",
            PropertyValues::U16((0..n).map(|i| pick(i, 0.0, 65535.0) as u16).collect()),
        ),
        prop(
            "label",
            PropertyValues::I32(
                (0..n)
                    .map(|i| pick(i, i32::MIN as f64, i32::MAX as f64) as i32)
                    .collect(),
            ),
        ),
        prop(
            "p_u32",
            PropertyValues::U32(
                (0..n)
                    .map(|i| pick(i, 0.0, u32::MAX as f64) as u32)
                    .collect(),
            ),
        ),
        prop(
            "quality",
            PropertyValues::F32((0..n).map(|i| i as f32 * 0.1 - 3.0).collect()),
        ),
        prop(
            "p_f64",
            PropertyValues::F64((0..n).map(|i| (i as f64).sqrt() * 1e-300).collect()),
        ),
    ];
    c.validate().unwrap();
    c
}

fn prop(name: &str, values: PropertyValues) -> Property {
    Property {
        name: name.to_string(),
        values,
    }
}

fn full_mesh(n: usize, depth: ColorDepth) -> Mesh {
    let vertices = full_cloud(n, depth);
    let faces: Vec<[u32; 3]> = (0..n.saturating_sub(2) as u32)
        .map(|i| [i, i + 1, i + 2])
        .collect();
    let nf = faces.len();
    Mesh {
        vertices,
        faces,
        face_properties: vec![
            prop(
                "leaf",
                PropertyValues::U8((0..nf).map(|i| (i % 7) as u8).collect()),
            ),
            prop(
                "area",
                PropertyValues::F64((0..nf).map(|i| i as f64 * 0.25).collect()),
            ),
            prop(
                "id",
                PropertyValues::I32((0..nf).map(|i| -(i as i32)).collect()),
            ),
        ],
    }
}

fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Asserts a format error of `kind` that names the file.
#[track_caller]
fn assert_format_err<T: std::fmt::Debug>(
    r: crate::error::Result<T>,
    kind: FormatProblem,
    path: &Path,
) -> String {
    match r {
        Err(e @ Error::Format { .. }) => {
            let Error::Format {
                problem, path: p, ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!(*problem, kind, "wrong kind: {e}");
            assert_eq!(p, path);
            let msg = e.to_string();
            assert!(
                msg.contains(&path.display().to_string()),
                "message does not name the file: {msg}"
            );
            msg
        }
        other => panic!("expected a {kind:?} format error, got {other:?}"),
    }
}

fn opts() -> ReadOptions {
    ReadOptions::default()
}

const ENCODINGS: [PlyEncoding; 3] = [
    PlyEncoding::Ascii,
    PlyEncoding::BinaryLittleEndian,
    PlyEncoding::BinaryBigEndian,
];

// ---------------------------------------------------------------------------
// PLY round trips
// ---------------------------------------------------------------------------

#[test]
fn ply_cloud_round_trip_every_encoding_and_depth() {
    let d = tempfile::tempdir().unwrap();
    for enc in ENCODINGS {
        for depth in [ColorDepth::U8, ColorDepth::U16, ColorDepth::F32] {
            let c = full_cloud(50, depth);
            let p = d.path().join(format!("c_{enc:?}_{depth:?}.ply"));
            let wo = WriteOptions {
                encoding: enc,
                comments: vec!["made by a test".into(), "two\nlines".into()],
                ..Default::default()
            };
            write_ply_cloud(&p, &c, &wo).unwrap();
            let (back, report) = read_cloud(&p, &opts()).unwrap();
            assert_eq!(back, c, "{enc:?} {depth:?}");
            assert_eq!(report.format, Format::Ply);
            assert_eq!(report.points_in_file, 50);
            assert_eq!(
                report.comments,
                vec!["made by a test".to_string(), "two lines".into()]
            );
            assert!(report.warnings.is_empty(), "{:?}", report.warnings);
        }
    }
}

#[test]
fn ply_mesh_round_trip_with_face_properties() {
    let d = tempfile::tempdir().unwrap();
    for enc in ENCODINGS {
        let m = full_mesh(30, ColorDepth::U8);
        let p = d.path().join(format!("m_{enc:?}.ply"));
        write_ply_mesh(
            &p,
            &m,
            &WriteOptions {
                encoding: enc,
                ..Default::default()
            },
        )
        .unwrap();
        let (back, report) = read_mesh(&p, &opts()).unwrap();
        assert_eq!(back, m, "{enc:?}");
        assert_eq!(report.faces, 28);
        assert_eq!(report.triangles, 28);
        // read_cloud ignores the faces.
        let (c, r) = read_cloud(&p, &opts()).unwrap();
        assert_eq!(c, m.vertices);
        assert_eq!((r.faces, r.triangles), (28, 0));
    }
}

#[test]
fn ply_empty_cloud_and_mesh_round_trip() {
    let d = tempfile::tempdir().unwrap();
    for enc in ENCODINGS {
        let p = d.path().join("e.ply");
        let m = full_mesh(0, ColorDepth::U8);
        write_ply_mesh(
            &p,
            &m,
            &WriteOptions {
                encoding: enc,
                ..Default::default()
            },
        )
        .unwrap();
        let (back, _) = read_mesh(&p, &opts()).unwrap();
        assert_eq!(back, m);
        assert!(back.vertices.is_empty());
    }
}

#[test]
fn ply_coordinates_written_as_float_only_when_exact() {
    let m = Mesh {
        vertices: PointCloud::from_positions(vec![Point3::new(0.5, 1.25, -3.0)]),
        ..Default::default()
    };
    let ascii = WriteOptions {
        encoding: PlyEncoding::Ascii,
        ..Default::default()
    };
    let b = ply::to_ply_bytes(&m, false, &ascii).unwrap();
    assert!(String::from_utf8_lossy(&b).contains("property float x"));
    let m2 = Mesh {
        vertices: PointCloud::from_positions(vec![Point3::new(0.1, 1.25, -3.0)]),
        ..Default::default()
    };
    let b = ply::to_ply_bytes(&m2, false, &ascii).unwrap();
    assert!(String::from_utf8_lossy(&b).contains("property double x"));
    let (back, _) = ply::parse_ply_bytes(&b, &opts()).unwrap();
    assert_eq!(back.vertices.positions, m2.vertices.positions);
}

#[test]
fn ply_write_rejects_bad_clouds() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("x.ply");
    let mut c = full_cloud(3, ColorDepth::U8);
    c.properties
        .push(prop("red", PropertyValues::U8(vec![1, 2, 3])));
    assert!(matches!(
        write_ply_cloud(&p, &c, &WriteOptions::default()),
        Err(Error::InvalidInput(_))
    ));
    let mut c = full_cloud(3, ColorDepth::U8);
    c.properties
        .push(prop("has space", PropertyValues::U8(vec![1, 2, 3])));
    assert!(matches!(
        write_ply_cloud(&p, &c, &WriteOptions::default()),
        Err(Error::InvalidInput(_))
    ));
    let mut c = full_cloud(3, ColorDepth::U8);
    c.alpha = Some(vec![1.0]);
    assert!(matches!(
        write_ply_cloud(&p, &c, &WriteOptions::default()),
        Err(Error::InvalidInput(_))
    ));
    let mut m = full_mesh(4, ColorDepth::U8);
    m.faces.push([0, 1, 9]);
    assert!(matches!(
        write_ply_mesh(&p, &m, &WriteOptions::default()),
        Err(Error::InvalidInput(_))
    ));
    assert!(!p.exists(), "nothing written for invalid input");
}

// ---------------------------------------------------------------------------
// PLY parsing of files from other writers
// ---------------------------------------------------------------------------

#[test]
fn ply_ascii_polygons_aliases_comments_and_skipped_elements() {
    let src = "ply\r\nformat ascii 1.0\r\ncomment hello world\r\nobj_info something\r\n\
        element vertex 4\r\nproperty float32 x\r\nproperty float32 y\r\nproperty float32 z\r\n\
        property uchar diffuse_red\r\nproperty uchar diffuse_green\r\nproperty uchar diffuse_blue\r\n\
        property list uchar float texcoord\r\nproperty short confidence\r\n\
        element face 2\r\nproperty uchar flags\r\nproperty list int uint vertex_index\r\nproperty float w\r\n\
        element edge 1\r\nproperty int vertex1\r\nproperty int vertex2\r\n\
        end_header\r\n\
        0 0 0 255 0 0 2 0.5 0.5 -7\r\n1 0 0 0 255 0 0 8\r\n\r\n1 1 0 0 0 255 1 9 300\r\n0 1 0 1 2 3 0 -1\r\n\
        5 4 0 1 2 3 0.5\r\n6 2 0 1 2.5\r\n0 1\r\n";
    let (m, r) = ply::parse_ply_bytes(src.as_bytes(), &opts()).unwrap();
    let c = &m.vertices;
    assert_eq!(c.len(), 4);
    assert_eq!(c.positions[2], Point3::new(1.0, 1.0, 0.0));
    assert_eq!(c.colors.as_ref().unwrap()[0], [1.0, 0.0, 0.0]);
    assert_eq!(
        c.colors.as_ref().unwrap()[3],
        [1.0 / 255.0, 2.0 / 255.0, 3.0 / 255.0]
    );
    assert_eq!(c.color_depth, ColorDepth::U8);
    assert_eq!(
        c.properties,
        vec![prop(
            "confidence",
            PropertyValues::I16(vec![-7, 8, 300, -1])
        )]
    );
    // A quad gives two triangles, each with the face's properties; a
    // two-vertex face is dropped.
    assert_eq!(m.faces, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!(
        m.face_properties,
        vec![
            prop("flags", PropertyValues::U8(vec![5, 5])),
            prop("w", PropertyValues::F32(vec![0.5, 0.5]))
        ]
    );
    assert_eq!((r.faces, r.triangles, r.dropped_faces), (2, 2, 1));
    assert_eq!(r.comments, vec!["hello world".to_string()]);
    let w = r.warnings.join("\n");
    assert!(
        w.contains("texcoord") && w.contains("`edge`") && w.contains("fewer than 3"),
        "{w}"
    );
}

/// Builds a binary PLY by hand: header text + body bytes.
fn bin_ply(big: bool, header_body: &str, body: impl FnOnce(&mut Vec<u8>, bool)) -> Vec<u8> {
    let enc = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = format!("ply\nformat {enc} 1.0\n{header_body}end_header\n").into_bytes();
    body(&mut b, big);
    b
}

fn put<T: Copy + ToBytes>(b: &mut Vec<u8>, big: bool, v: T) {
    b.extend_from_slice(&if big { v.be() } else { v.le() });
}

trait ToBytes {
    fn le(self) -> Vec<u8>;
    fn be(self) -> Vec<u8>;
}
macro_rules! to_bytes {
    ($($t:ty),*) => {$(
        impl ToBytes for $t {
            fn le(self) -> Vec<u8> { self.to_le_bytes().to_vec() }
            fn be(self) -> Vec<u8> { self.to_be_bytes().to_vec() }
        }
    )*};
}
to_bytes!(i8, u8, i16, u16, i32, u32, f32, f64);

#[test]
fn ply_binary_with_lists_in_other_elements_both_endians() {
    for big in [false, true] {
        // An element with lists *before* the vertex element, int16
        // coordinates, ushort colours, and faces with uint counts.
        let bytes = bin_ply(
            big,
            "element camera 2\nproperty list uchar double view\nproperty float f\n\
             element vertex 3\nproperty short x\nproperty short y\nproperty double z\n\
             property ushort red\nproperty ushort green\nproperty ushort blue\nproperty ushort alpha\n\
             property list ushort char junk\n\
             element face 1\nproperty list uint ushort vertex_indices\nproperty char leaf\n",
            |b, big| {
                // camera 0: 2 doubles; camera 1: 0 items.
                put(b, big, 2u8);
                put(b, big, 1.5f64);
                put(b, big, 2.5f64);
                put(b, big, 7.0f32);
                put(b, big, 0u8);
                put(b, big, 8.0f32);
                for i in 0..3i16 {
                    put(b, big, i);
                    put(b, big, -i);
                    put(b, big, f64::from(i) * 0.5);
                    for c in [0u16, 65535, 1000, 65535] {
                        put(b, big, c);
                    }
                    put(b, big, i as u16); // junk list of i items
                    for _ in 0..i {
                        put(b, big, -1i8);
                    }
                }
                put(b, big, 3u32);
                for v in [2u16, 1, 0] {
                    put(b, big, v);
                }
                put(b, big, -4i8);
            },
        );
        let (m, r) = ply::parse_ply_bytes(&bytes, &opts()).unwrap();
        let c = &m.vertices;
        assert_eq!(
            c.positions,
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, -1.0, 0.5),
                Point3::new(2.0, -2.0, 1.0)
            ]
        );
        assert_eq!(c.color_depth, ColorDepth::U16);
        assert_eq!(c.colors.as_ref().unwrap()[1], [0.0, 1.0, 1000.0 / 65535.0]);
        assert_eq!(c.alpha.as_ref().unwrap(), &vec![1.0; 3]);
        assert!(c.properties.is_empty());
        assert_eq!(m.faces, vec![[2, 1, 0]]);
        assert_eq!(
            m.face_properties,
            vec![prop("leaf", PropertyValues::I8(vec![-4]))]
        );
        assert!(
            r.warnings.iter().any(|w| w.contains("camera")),
            "{:?}",
            r.warnings
        );
        assert!(
            r.warnings.iter().any(|w| w.contains("junk")),
            "{:?}",
            r.warnings
        );
    }
}

#[test]
fn ply_float_colours_and_normal_aliases() {
    let src = "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\n\
        property float normal_x\nproperty float normal_y\nproperty float normal_z\n\
        property float r\nproperty float g\nproperty float b\nend_header\n\
        1 2 3 0 0 1 0.25 0.5 1\n4 5 6 1 0 0 0 0 0\n";
    let (m, _) = ply::parse_ply_bytes(src.as_bytes(), &opts()).unwrap();
    let c = m.vertices;
    assert_eq!(c.normals.unwrap()[0], Vector3::new(0.0, 0.0, 1.0));
    assert_eq!(c.colors.unwrap()[0], [0.25, 0.5, 1.0]);
    assert_eq!(c.color_depth, ColorDepth::F32);
}

#[test]
fn ply_int_colours_of_other_types_stay_properties() {
    let src = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
        property int red\nproperty int green\nproperty int blue\nend_header\n1 2 3 4 5 6\n";
    let (m, _) = ply::parse_ply_bytes(src.as_bytes(), &opts()).unwrap();
    assert!(m.vertices.colors.is_none());
    assert_eq!(m.vertices.properties.len(), 3);
}

#[test]
fn ply_header_without_final_newline_and_zero_points() {
    let src = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header";
    let (m, r) = ply::parse_ply_bytes(src, &opts()).unwrap();
    assert!(m.vertices.is_empty());
    assert_eq!(r.points_in_file, 0);
}

#[test]
fn ply_trailing_binary_bytes_warn() {
    let mut b = bin_ply(
        false,
        "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n",
        |b, _| {
            for v in [1f32, 2., 3.] {
                b.extend_from_slice(&v.to_le_bytes());
            }
        },
    );
    b.extend_from_slice(b"\n\n");
    let (m, r) = ply::parse_ply_bytes(&b, &opts()).unwrap();
    assert_eq!(m.vertices.len(), 1);
    assert!(r.warnings.iter().any(|w| w.contains("2 bytes")));
}

// ---------------------------------------------------------------------------
// Bad input: every case is a typed error naming the file
// ---------------------------------------------------------------------------

const XYZ_HEADER: &str = "element vertex 2\nproperty float x\nproperty float y\nproperty float z\n";

fn ascii_ply(header_body: &str, body: &str) -> Vec<u8> {
    format!("ply\nformat ascii 1.0\n{header_body}end_header\n{body}").into_bytes()
}

#[test]
fn bad_ply_inputs_give_typed_errors_naming_the_file() {
    use FormatProblem::*;
    let d = tempfile::tempdir().unwrap();
    let good_bin = bin_ply(false, XYZ_HEADER, |b, _| {
        for v in [1f32, 2., 3., 4., 5., 6.] {
            b.extend_from_slice(&v.to_le_bytes());
        }
    });
    let cases: Vec<(&str, Vec<u8>, FormatProblem, &str)> = vec![
        ("empty", vec![], Truncated, "empty"),
        ("not ply", b"hello world\n1 2 3\n".to_vec(), NotThisFormat, "starts with"),
        ("truncated body", good_bin[..good_bin.len() - 5].to_vec(), Truncated, "bytes"),
        ("ascii too few lines", ascii_ply(XYZ_HEADER, "1 2 3\n"), Truncated, "ends"),
        ("ascii extra value", ascii_ply(XYZ_HEADER, "1 2 3\n4 5 6 7\n"), HeaderBodyMismatch, "line 9"),
        ("ascii missing value", ascii_ply(XYZ_HEADER, "1 2 3\n4 5\n"), HeaderBodyMismatch, "line 9"),
        ("ascii extra line", ascii_ply(XYZ_HEADER, "1 2 3\n4 5 6\n7 8 9\n"), HeaderBodyMismatch, "line 10"),
        ("ascii bad number", ascii_ply(XYZ_HEADER, "1 2 3\n4 x 6\n"), BadValue, "`x`"),
        ("missing z", ascii_ply("element vertex 1\nproperty float x\nproperty float y\n", "1 2\n"), MissingProperty, "`z`"),
        ("no vertex element", ascii_ply("element point 1\nproperty float x\n", "1\n"), MissingProperty, "vertex"),
        ("absurd count", ascii_ply("element vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\n", "1 2 3\n"), TooLarge, "99999999999"),
        ("overflowing count", ascii_ply("element vertex 99999999999999999999999\nproperty float x\n", ""), TooLarge, "too large"),
        ("implausible count", bin_ply(false, "element vertex 900000000\nproperty float x\nproperty float y\nproperty float z\n", |b, _| b.extend_from_slice(&[0; 100])), TooLarge, "900000000"),
        ("huge binary count", bin_ply(false, "element vertex 4000000000\nproperty double x\nproperty double y\nproperty double z\n", |_, _| {}), TooLarge, "4000000000"),
        ("index out of range", ascii_ply(&format!("{XYZ_HEADER}element face 1\nproperty list uchar int vertex_indices\n"), "1 2 3\n4 5 6\n3 0 1 2\n"), BadValue, "out of range"),
        ("negative index", ascii_ply(&format!("{XYZ_HEADER}element face 1\nproperty list uchar int vertex_indices\n"), "1 2 3\n4 5 6\n3 0 1 -1\n"), BadValue, "-1"),
        ("huge binary list", bin_ply(false, "element vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uint int vertex_indices\n", |b, _| b.extend_from_slice(&u32::MAX.to_le_bytes())), Truncated, "list"),
        ("invalid utf-8 header", b"ply\nformat ascii 1.0\ncomment \xff\xfe\nend_header\n".to_vec(), BadHeader, "UTF-8"),
        ("no end_header", b"ply\nformat ascii 1.0\nelement vertex 1\n".to_vec(), Truncated, "end_header"),
        ("no format", b"ply\nelement vertex 0\nproperty float x\nend_header\n".to_vec(), BadHeader, "format"),
        ("unknown type", ascii_ply("element vertex 0\nproperty float128 x\n", ""), BadHeader, "float128"),
        ("unknown keyword", ascii_ply("elephant vertex 0\n", ""), BadHeader, "elephant"),
        ("property first", ascii_ply("property float x\n", ""), BadHeader, "before"),
        ("duplicate property", ascii_ply("element vertex 0\nproperty float x\nproperty float x\n", ""), BadHeader, "twice"),
        ("duplicate element", ascii_ply("element vertex 0\nelement vertex 0\n", ""), BadHeader, "twice"),
        ("float list count", ascii_ply("element vertex 0\nproperty list float int x\n", ""), BadHeader, "count"),
        ("unknown encoding", b"ply\nformat binary_middle_endian 1.0\nend_header\n".to_vec(), Unsupported, "binary_middle_endian"),
        ("uchar out of range", ascii_ply("element vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\n", "1 2 3 256\n"), BadValue, "256"),
        ("face before missing vertices", ascii_ply("element face 1\nproperty list uchar int vertex_indices\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n", "3 0 1 2\n"), BadValue, "0 vertices"),
    ];
    for (name, bytes, kind, needle) in cases {
        let p = write_file(d.path(), &format!("{}.ply", name.replace(' ', "_")), &bytes);
        let msg = assert_format_err(read_mesh(&p, &opts()), kind.clone(), &p);
        assert!(msg.contains(needle), "{name}: `{needle}` not in: {msg}");
        // The byte-level parser never panics on the same input either.
        let _ = ply::parse_ply_bytes(&bytes, &opts());
    }
}

#[test]
fn max_elements_limit_is_enforced_before_reading() {
    let d = tempfile::tempdir().unwrap();
    let c = full_cloud(10, ColorDepth::U8);
    let p = d.path().join("c.ply");
    write_ply_cloud(&p, &c, &WriteOptions::default()).unwrap();
    let o = ReadOptions {
        max_elements: 9,
        ..Default::default()
    };
    let msg = assert_format_err(read_cloud(&p, &o), FormatProblem::TooLarge, &p);
    assert!(msg.contains("max_elements"), "{msg}");
    let q = d.path().join("c.pcd");
    pcd::write_pcd(&q, &c, PcdEncoding::Binary, &WriteOptions::default()).unwrap();
    assert_format_err(read_cloud(&q, &o), FormatProblem::TooLarge, &q);
    let x = d.path().join("c.xyz");
    xyz::write_xyz(&x, &c, &WriteOptions::default()).unwrap();
    assert_format_err(read_cloud(&x, &o), FormatProblem::TooLarge, &x);
}

#[test]
fn non_finite_points_are_dropped_or_refused() {
    let d = tempfile::tempdir().unwrap();
    let mut m = full_mesh(6, ColorDepth::U8);
    m.vertices.positions[1].x = f64::NAN;
    m.vertices.positions[4].z = f64::INFINITY;
    for enc in ENCODINGS {
        let p = d.path().join("nan.ply");
        write_ply_mesh(
            &p,
            &m,
            &WriteOptions {
                encoding: enc,
                ..Default::default()
            },
        )
        .unwrap();
        let (back, r) = read_mesh(&p, &opts()).unwrap();
        assert_eq!(r.points_in_file, 6);
        assert_eq!(r.dropped_non_finite, 2);
        assert_eq!(r.dropped_indices, vec![1, 4]);
        assert!(
            r.warnings.iter().any(|w| w.contains("NaN")),
            "{:?}",
            r.warnings
        );
        assert_eq!(back.vertices, m.vertices.select(&[0, 2, 3, 5]));
        // Faces [0,1,2] [1,2,3] [2,3,4] [3,4,5] all touch vertex 1 or 4.
        assert!(back.faces.is_empty());
        assert_eq!(r.dropped_faces, 4);
        assert!(back.face_properties.iter().all(|p| p.values.is_empty()));
        let refuse = ReadOptions {
            non_finite: NonFinitePolicy::Refuse,
            ..Default::default()
        };
        let msg = assert_format_err(read_mesh(&p, &refuse), FormatProblem::NonFinite, &p);
        assert!(msg.contains("point 1"), "{msg}");
        // Keep: every row in place with its attributes, faces untouched.
        let keep = ReadOptions {
            non_finite: NonFinitePolicy::Keep,
            ..Default::default()
        };
        let (kept, r) = read_mesh(&p, &keep).unwrap();
        assert_eq!((r.dropped_non_finite, r.dropped_faces), (0, 0));
        assert!(r.dropped_indices.is_empty());
        assert_eq!(r.non_finite_indices, vec![1, 4]);
        assert!(r
            .warnings
            .iter()
            .any(|w| w.contains("2 of 6") && w.contains("kept")));
        let v = &kept.vertices;
        assert_eq!(v.len(), 6);
        assert!(v.positions[1].x.is_nan() && v.positions[4].z == f64::INFINITY);
        for i in [0, 2, 3, 5] {
            assert_eq!(v.positions[i], m.vertices.positions[i]);
        }
        assert_eq!(v.colors, m.vertices.colors);
        assert_eq!(v.properties, m.vertices.properties);
        assert_eq!(kept.faces, m.faces);
    }
    // Faces that avoid the dropped vertex are re-indexed.
    let mut m = full_mesh(5, ColorDepth::U8);
    m.faces = vec![[0, 2, 3], [1, 2, 3], [2, 3, 4]];
    m.face_properties = vec![prop("k", PropertyValues::U8(vec![10, 11, 12]))];
    m.vertices.positions[1].y = f64::NAN;
    let p = d.path().join("nan2.ply");
    write_ply_mesh(&p, &m, &WriteOptions::default()).unwrap();
    let (back, r) = read_mesh(&p, &opts()).unwrap();
    assert_eq!(back.faces, vec![[0, 1, 2], [1, 2, 3]]);
    assert_eq!(
        back.face_properties[0].values,
        PropertyValues::U8(vec![10, 12])
    );
    assert_eq!((r.triangles, r.dropped_faces), (2, 1));
}

// ---------------------------------------------------------------------------
// PCD
// ---------------------------------------------------------------------------

#[test]
fn pcd_round_trip_every_encoding() {
    let d = tempfile::tempdir().unwrap();
    for enc in [
        PcdEncoding::Ascii,
        PcdEncoding::Binary,
        PcdEncoding::BinaryCompressed,
    ] {
        for with_alpha in [false, true] {
            let mut c = full_cloud(40, ColorDepth::U8);
            if !with_alpha {
                c.alpha = None;
            }
            let p = d.path().join(format!("c_{enc:?}.pcd"));
            let wo = WriteOptions {
                comments: vec!["pcd test".into()],
                ..Default::default()
            };
            pcd::write_pcd(&p, &c, enc, &wo).unwrap();
            let (back, r) = read_cloud(&p, &opts()).unwrap();
            assert_eq!(back, c, "{enc:?}");
            assert_eq!(r.format, Format::Pcd);
            assert_eq!(r.comments, vec!["pcd test".to_string()]);
            assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        }
        // Empty and positions-only clouds.
        for c in [
            PointCloud::default(),
            PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0)]),
        ] {
            let p = d.path().join("small.pcd");
            pcd::write_pcd(&p, &c, enc, &WriteOptions::default()).unwrap();
            assert_eq!(read_cloud(&p, &opts()).unwrap().0, c);
        }
    }
}

#[test]
fn pcd_from_other_writers() {
    // PCL style: rgb as a float bit pattern (binary) / packed integer
    // (ascii), padding, a COUNT 3 field, an organised cloud with NaN points.
    let rgb = f32::from_bits(0x00ff8001);
    let mut b =
        b"# .PCD v0.7 - Point Cloud Data file format\nVERSION .7\nFIELDS x y z _ rgb hist\n\
        SIZE 4 4 4 1 4 2\nTYPE F F F U F U\nCOUNT 1 1 1 3 1 3\nWIDTH 2\nHEIGHT 2\n\
        VIEWPOINT 0 0 0 1 0 0 0\nDATA binary\n"
            .to_vec();
    for i in 0..4u16 {
        let x = if i == 2 { f32::NAN } else { f32::from(i) };
        for v in [x, 1.0, 2.0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&[9, 9, 9]);
        b.extend_from_slice(&rgb.to_le_bytes());
        for k in 0..3u16 {
            b.extend_from_slice(&(i * 10 + k).to_le_bytes());
        }
    }
    let (c, r) = pcd::parse_pcd_bytes(&b, &opts()).unwrap();
    assert_eq!(r.points_in_file, 4);
    assert_eq!(r.dropped_indices, vec![2]);
    assert_eq!(c.len(), 3);
    assert_eq!(
        c.colors.as_ref().unwrap()[0],
        [1.0, 128.0 / 255.0, 1.0 / 255.0]
    );
    let names: Vec<_> = c.properties.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["hist_0", "hist_1", "hist_2"]);
    assert_eq!(c.properties[1].values, PropertyValues::U16(vec![1, 11, 31]));

    // ASCII: TYPE F rgb written either as the packed integer or as the float.
    let a = format!(
        "VERSION 0.7\nFIELDS x y z rgb label\nSIZE 4 4 4 4 8\nTYPE F F F F I\nCOUNT 1 1 1 1 1\nWIDTH 2\nPOINTS 2\nDATA ascii\n\
         1 2 3 {} -5\n4 5 6 {:e} 7\n",
        0x00ff8001u32, rgb
    );
    let (c, r) = pcd::parse_pcd_bytes(a.as_bytes(), &opts()).unwrap();
    assert_eq!(
        c.colors.as_ref().unwrap()[0],
        [1.0, 128.0 / 255.0, 1.0 / 255.0]
    );
    assert_eq!(
        c.colors.as_ref().unwrap()[1],
        [1.0, 128.0 / 255.0, 1.0 / 255.0]
    );
    assert_eq!(c.properties[0].values, PropertyValues::F64(vec![-5.0, 7.0]));
    assert!(r.warnings.iter().any(|w| w.contains("8-byte")));
}

#[test]
fn pcd_normals_and_rgba() {
    let a = "VERSION 0.7\nFIELDS x y z normal_x normal_y normal_z curvature rgba\nSIZE 8 8 8 4 4 4 4 4\n\
        TYPE F F F F F F F U\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n0.5 1 2 0 0 1 0.01 4278255360\n";
    let (c, _) = pcd::parse_pcd_bytes(a.as_bytes(), &opts()).unwrap();
    assert_eq!(c.normals.as_ref().unwrap()[0], Vector3::new(0.0, 0.0, 1.0));
    assert_eq!(c.colors.as_ref().unwrap()[0], [0.0, 1.0, 0.0]);
    assert_eq!(c.alpha.as_ref().unwrap()[0], 1.0);
    assert_eq!(c.properties[0].name, "curvature");
}

#[test]
fn bad_pcd_inputs() {
    use FormatProblem::*;
    let d = tempfile::tempdir().unwrap();
    let head = |fields: &str, n: &str, data: &str| {
        format!("VERSION 0.7\nFIELDS {fields}\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA {data}\n")
    };
    let mut bin = head("x y z", "2", "binary").into_bytes();
    bin.extend_from_slice(&[0u8; 20]);
    let mut compressed = head("x y z", "1", "binary_compressed").into_bytes();
    compressed.extend_from_slice(&5u32.to_le_bytes());
    compressed.extend_from_slice(&12u32.to_le_bytes());
    compressed.extend_from_slice(&[0xff, 1, 2, 3, 4]);
    let mut lying = head("x y z", "1000000", "binary_compressed").into_bytes();
    lying.extend_from_slice(&4u32.to_le_bytes());
    lying.extend_from_slice(&12_000_000u32.to_le_bytes());
    lying.extend_from_slice(&[0xff, 1, 2, 3]);
    let cases: Vec<(&str, Vec<u8>, FormatProblem, &str)> = vec![
        ("empty", vec![], Truncated, "empty"),
        ("not pcd", b"ply\nformat ascii 1.0\n".to_vec(), NotThisFormat, "VERSION"),
        ("no data line", b"VERSION 0.7\nFIELDS x y z\n".to_vec(), Truncated, "DATA"),
        ("missing z", "VERSION 0.7\nFIELDS x y w\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n".as_bytes().to_vec(), MissingProperty, "`z`"),
        ("size mismatch", b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n".to_vec(), BadHeader, "SIZE"),
        ("bad type size", b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 2\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n".to_vec(), BadHeader, "SIZE 2"),
        ("truncated binary", bin, Truncated, "bytes"),
        ("ascii short", format!("{}1 2 3\n", head("x y z", "2", "ascii")).into_bytes(), Truncated, "1 points"),
        ("ascii long", format!("{}1 2 3\n4 5 6\n7 8 9\n", head("x y z", "2", "ascii")).into_bytes(), HeaderBodyMismatch, "line 12"),
        ("ascii width", format!("{}1 2 3\n4 5\n", head("x y z", "2", "ascii")).into_bytes(), HeaderBodyMismatch, "line 11"),
        ("ascii bad value", format!("{}1 2 3\n4 five 6\n", head("x y z", "2", "ascii")).into_bytes(), BadValue, "five"),
        ("absurd points", head("x y z", "900000000", "binary").into_bytes(), TooLarge, "900000000"),
        ("corrupt lzf", compressed, BadValue, "LZF"),
        ("lying lzf sizes", lying, TooLarge, "compressed"),
        ("unknown data", head("x y z", "1", "zip").into_bytes(), Unsupported, "zip"),
        ("utf8", b"VERSION 0.7\nFIELDS x y \xff\n".to_vec(), BadHeader, "UTF-8"),
        ("too many values", b"VERSION 0.7\nFIELDS x y z h\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 70000\nPOINTS 0\nDATA ascii\n".to_vec(), TooLarge, "70003"),
    ];
    for (name, bytes, kind, needle) in cases {
        let p = write_file(d.path(), &format!("{}.pcd", name.replace(' ', "_")), &bytes);
        let msg = assert_format_err(read_cloud(&p, &opts()), kind.clone(), &p);
        assert!(msg.contains(needle), "{name}: `{needle}` not in: {msg}");
    }
}

// ---------------------------------------------------------------------------
// XYZ
// ---------------------------------------------------------------------------

fn xyz_read(text: &str) -> (PointCloud, ReadReport) {
    xyz::parse_xyz_bytes(text.as_bytes(), &opts()).unwrap()
}

#[test]
fn xyz_variants() {
    let (c, _) = xyz_read("1 2 3\n4 5 6\n");
    assert_eq!(c.positions[1], Point3::new(4.0, 5.0, 6.0));
    assert!(c.properties.is_empty() && c.colors.is_none());

    // x y z label, tabs, comments and blank lines.
    let (c, r) = xyz_read("# scanner export\n1\t2\t3\t0\n\n4\t5\t6\t12\n");
    assert_eq!(
        c.properties,
        vec![prop("label", PropertyValues::I32(vec![0, 12]))]
    );
    assert_eq!(r.comments, vec!["scanner export".to_string()]);
    let (c, _) = xyz_read("1 2 3 0.5\n4 5 6 1\n");
    assert_eq!(
        c.properties,
        vec![prop("label", PropertyValues::F64(vec![0.5, 1.0]))]
    );

    // CSV header.
    let (c, _) = xyz_read("x,y,z,label\n1,2,3,4\n5,6,7,8\n");
    assert_eq!(
        c.properties,
        vec![prop("label", PropertyValues::I32(vec![4, 8]))]
    );
    // CloudCompare header with colours, other column order.
    let (c, _) = xyz_read("//X Y Z R G B Intensity\n1 2 3 255 0 128 0.5\n");
    assert_eq!(c.colors.as_ref().unwrap()[0], [1.0, 0.0, 128.0 / 255.0]);
    assert_eq!(
        c.properties,
        vec![prop("Intensity", PropertyValues::F64(vec![0.5]))]
    );
    let (c, _) = xyz_read("z;y;x\n1;2;3\n");
    assert_eq!(c.positions[0], Point3::new(3.0, 2.0, 1.0));

    // 0–255 colours in columns 4–6 without a header.
    let (c, _) = xyz_read("1 2 3 255 0 10\n4 5 6 3 4 5\n");
    assert_eq!(c.color_depth, ColorDepth::U8);
    assert_eq!(
        c.colors.as_ref().unwrap()[1],
        [3.0 / 255.0, 4.0 / 255.0, 5.0 / 255.0]
    );
    // [0, 1] float colours plus an extra column.
    let (c, _) = xyz_read("1 2 3 0.5 0.25 1.0 7\n");
    assert_eq!(c.color_depth, ColorDepth::F32);
    assert_eq!(c.colors.as_ref().unwrap()[0], [0.5, 0.25, 1.0]);
    assert_eq!(
        c.properties,
        vec![prop("scalar_1", PropertyValues::I32(vec![7]))]
    );
    // Not colours: scalars.
    let (c, _) = xyz_read("1 2 3 -5 300 2.5\n");
    assert!(c.colors.is_none());
    let names: Vec<_> = c.properties.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["scalar_1", "scalar_2", "scalar_3"]);
    // Unit normals then [0, 1] colours then one more column (10 columns).
    let (c, _) = xyz_read("3.8,28.1,108.2,0.6,0.0,-0.8,0.17,0.24,0.14,0.47\n5.2,28.6,110.5,0.0,-1.0,0.0,0.16,0.4,0.0,0.23\n");
    assert_eq!(c.normals.as_ref().unwrap()[0], Vector3::new(0.6, 0.0, -0.8));
    assert_eq!(c.colors.as_ref().unwrap()[1], [0.16, 0.4, 0.0]);
    assert_eq!(
        c.properties,
        vec![prop("scalar_1", PropertyValues::F64(vec![0.47, 0.23]))]
    );
    // PTS: a point count line first.
    let (c, r) = xyz_read("2\n1 2 3 -100 255 255 255\n4 5 6 -90 0 0 0\n");
    assert_eq!(c.len(), 2);
    assert_eq!(c.colors.as_ref().unwrap()[0], [1.0, 1.0, 1.0]);
    assert_eq!(
        c.properties,
        vec![prop("intensity", PropertyValues::I32(vec![-100, -90]))]
    );
    assert!(r.warnings.is_empty());
    // Only a header / only comments: empty cloud.
    assert!(xyz_read("x y z\n").0.is_empty());
    assert!(xyz_read("# nothing\n").0.is_empty());
}

#[test]
fn bad_xyz_inputs() {
    use FormatProblem::*;
    let d = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, &[u8], FormatProblem, &str)> = vec![
        (
            "ragged",
            b"1 2 3\n4 5 6\n7 8 9 10\n",
            HeaderBodyMismatch,
            "line 3",
        ),
        (
            "bad token",
            b"1 2 3\n4 five 6\n",
            BadValue,
            "line 2, column 2",
        ),
        ("two columns", b"1 2\n3 4\n", MissingProperty, "at least 3"),
        (
            "header mismatch",
            b"x y z label\n1 2 3\n",
            HeaderBodyMismatch,
            "header",
        ),
        ("empty", b"", Truncated, "empty"),
        ("nan refused", b"1 2 3\nnan 1 1\n", NonFinite, "point 1"),
    ];
    for (name, bytes, kind, needle) in cases {
        let p = write_file(d.path(), &format!("{}.xyz", name.replace(' ', "_")), bytes);
        let o = ReadOptions {
            non_finite: NonFinitePolicy::Refuse,
            ..Default::default()
        };
        let msg = assert_format_err(read_cloud(&p, &o), kind.clone(), &p);
        assert!(msg.contains(needle), "{name}: `{needle}` not in: {msg}");
    }
    let (c, r) = xyz_read("1 2 3\nnan 1 1\n4 5 6\n");
    assert_eq!((c.len(), r.dropped_indices.clone()), (2, vec![1]));
    let p = write_file(d.path(), "keep.xyz", b"1 2 3\nnan 1 1\n4 5 6\n");
    let keep = ReadOptions {
        non_finite: NonFinitePolicy::Keep,
        ..Default::default()
    };
    let (c, r) = read_cloud(&p, &keep).unwrap();
    assert_eq!((c.len(), r.non_finite_indices.clone()), (3, vec![1]));
    assert!(c.positions[1].x.is_nan() && c.positions[2].x == 4.0);
}

#[test]
fn xyz_round_trip_values() {
    let d = tempfile::tempdir().unwrap();
    let mut c = full_cloud(20, ColorDepth::U8);
    c.properties
        .retain(|p| matches!(p.values, PropertyValues::I32(_) | PropertyValues::F64(_)));
    for name in ["c.xyz", "c.txt", "c.csv"] {
        let p = d.path().join(name);
        write_cloud(&p, &c, &WriteOptions::default()).unwrap();
        let (back, _) = read_cloud(&p, &opts()).unwrap();
        assert_eq!(back, c);
    }
}

// ---------------------------------------------------------------------------
// Detection, dispatch, protection
// ---------------------------------------------------------------------------

#[test]
fn format_detection() {
    assert_eq!(
        Format::from_extension(Path::new("a/b.PLY")),
        Some(Format::Ply)
    );
    assert_eq!(
        Format::from_extension(Path::new("b.pcd")),
        Some(Format::Pcd)
    );
    assert_eq!(
        Format::from_extension(Path::new("b.pts")),
        Some(Format::Xyz)
    );
    assert_eq!(Format::from_extension(Path::new("b.las")), None);
    assert_eq!(Format::sniff(b"ply\nformat ascii 1.0\n"), Some(Format::Ply));
    assert_eq!(
        Format::sniff(b"# .PCD v0.7\nVERSION 0.7\n"),
        Some(Format::Pcd)
    );
    assert_eq!(Format::sniff(b"FIELDS x y z\n"), Some(Format::Pcd));
    assert_eq!(Format::sniff(b"# comment\n1.0 2 3\n"), Some(Format::Xyz));
    assert_eq!(Format::sniff(b"x,y,z\n1,2,3\n"), Some(Format::Xyz));
    assert_eq!(Format::sniff(b"\x7fELF\x02\x01"), None);

    let d = tempfile::tempdir().unwrap();
    let c = full_cloud(5, ColorDepth::U8);
    // Unknown extensions are sniffed.
    for (name, enc) in [("a.bin", "ply"), ("b.dat", "pcd"), ("c.data", "xyz")] {
        let p = d.path().join(name);
        let bytes = match enc {
            "ply" => ply::to_ply_bytes(
                &Mesh {
                    vertices: c.clone(),
                    ..Default::default()
                },
                false,
                &WriteOptions::default(),
            )
            .unwrap(),
            "pcd" => pcd::to_pcd_bytes(&c, PcdEncoding::Binary, &[]).unwrap(),
            _ => b"1 2 3\n".to_vec(),
        };
        std::fs::write(&p, bytes).unwrap();
        read_cloud(&p, &opts()).unwrap();
    }
    let p = write_file(d.path(), "junk.bin", b"\x00\x01\x02garbage");
    assert!(matches!(read_cloud(&p, &opts()), Err(Error::UnknownFormat { path }) if path == p));
    let missing = d.path().join("missing.ply");
    let e = read_cloud(&missing, &opts()).unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("missing.ply"));
    assert!(matches!(
        write_cloud(&d.path().join("x.las"), &c, &WriteOptions::default()),
        Err(Error::UnknownFormat { .. })
    ));
}

#[test]
fn writers_refuse_protected_inputs_and_leave_them_intact() {
    let d = tempfile::tempdir().unwrap();
    let c = full_cloud(5, ColorDepth::U8);
    for name in ["in.ply", "in.pcd", "in.xyz"] {
        let input = d.path().join(name);
        write_cloud(&input, &c, &WriteOptions::default()).unwrap();
        let before = std::fs::read(&input).unwrap();
        let wo = WriteOptions {
            protect: vec![input.clone()],
            ..Default::default()
        };
        let other = full_cloud(2, ColorDepth::U8);
        let e = write_cloud(&input, &other, &wo).unwrap_err();
        assert!(
            matches!(&e, Error::WouldOverwriteInput { path } if path == &input),
            "{e}"
        );
        if name == "in.ply" {
            let m = Mesh {
                vertices: other.clone(),
                ..Default::default()
            };
            assert!(matches!(
                write_ply_mesh(&input, &m, &wo),
                Err(Error::WouldOverwriteInput { .. })
            ));
        }
        assert_eq!(std::fs::read(&input).unwrap(), before);
    }
}

// ---------------------------------------------------------------------------
// Property tests
// ---------------------------------------------------------------------------

fn arb_values(n: usize) -> impl Strategy<Value = PropertyValues> {
    prop_oneof![
        proptest::collection::vec(any::<i8>(), n).prop_map(PropertyValues::I8),
        proptest::collection::vec(any::<u8>(), n).prop_map(PropertyValues::U8),
        proptest::collection::vec(any::<i16>(), n).prop_map(PropertyValues::I16),
        proptest::collection::vec(any::<u16>(), n).prop_map(PropertyValues::U16),
        proptest::collection::vec(any::<i32>(), n).prop_map(PropertyValues::I32),
        proptest::collection::vec(any::<u32>(), n).prop_map(PropertyValues::U32),
        proptest::collection::vec(
            proptest::num::f32::NORMAL | proptest::num::f32::ZERO | proptest::num::f32::SUBNORMAL,
            n
        )
        .prop_map(PropertyValues::F32),
        proptest::collection::vec(proptest::num::f64::NORMAL | proptest::num::f64::ZERO, n)
            .prop_map(PropertyValues::F64),
    ]
}

fn arb_cloud() -> impl Strategy<Value = PointCloud> {
    (0usize..12, any::<bool>(), 0u8..4, any::<bool>(), 0usize..4).prop_flat_map(
        |(n, normals, color, alpha, nprops)| {
            let coord = proptest::num::f64::NORMAL | proptest::num::f64::ZERO;
            (
                proptest::collection::vec((coord, coord, coord), n),
                proptest::collection::vec((coord, coord, coord), if normals { n } else { 0 }),
                proptest::collection::vec(
                    (0u16..=65535, 0u16..=65535, 0u16..=65535, 0u16..=65535),
                    n,
                ),
                proptest::collection::vec(arb_values(n), nprops),
            )
                .prop_map(move |(pos, nrm, col, props)| {
                    let mut c = PointCloud::from_positions(
                        pos.into_iter()
                            .map(|(x, y, z)| Point3::new(x, y, z))
                            .collect(),
                    );
                    if normals {
                        c.normals = Some(
                            nrm.into_iter()
                                .map(|(x, y, z)| Vector3::new(x, y, z))
                                .collect(),
                        );
                    }
                    let (depth, s) = match color {
                        1 => (ColorDepth::U8, 255.0),
                        2 => (ColorDepth::U16, 65535.0),
                        _ => (ColorDepth::F32, 65535.0),
                    };
                    let q = |v: u16| {
                        let v = f32::from(v) % (s + 1.0);
                        if depth == ColorDepth::F32 {
                            v / 65536.0
                        } else {
                            v / s
                        }
                    };
                    if color > 0 {
                        c.color_depth = depth;
                        c.colors =
                            Some(col.iter().map(|&(r, g, b, _)| [q(r), q(g), q(b)]).collect());
                        if alpha {
                            c.alpha = Some(col.iter().map(|&(_, _, _, a)| q(a)).collect());
                        }
                    }
                    c.properties = props
                        .into_iter()
                        .enumerate()
                        .map(|(i, values)| prop(&format!("prop{i}"), values))
                        .collect();
                    c
                })
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_clouds_round_trip_exactly_through_ply(c in arb_cloud()) {
        for enc in ENCODINGS {
            let m = Mesh { vertices: c.clone(), ..Default::default() };
            let bytes = ply::to_ply_bytes(&m, false, &WriteOptions { encoding: enc, ..Default::default() }).unwrap();
            let (back, report) = ply::parse_ply_bytes(&bytes, &opts()).unwrap();
            prop_assert_eq!(&back.vertices, &c);
            prop_assert_eq!(report.points_in_file, c.len());
        }
    }

    #[test]
    fn random_clouds_round_trip_through_pcd(mut c in arb_cloud()) {
        // PCD colours are 8-bit.
        if let Some(col) = &mut c.colors {
            for v in col.iter_mut().flatten() {
                *v = (*v * 255.0).round() / 255.0;
            }
            if let Some(a) = &mut c.alpha {
                for v in a.iter_mut() {
                    *v = (*v * 255.0).round() / 255.0;
                }
            }
            c.color_depth = ColorDepth::U8;
        } else {
            c.alpha = None;
        }
        for enc in [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed] {
            let bytes = pcd::to_pcd_bytes(&c, enc, &[]).unwrap();
            let (back, _) = pcd::parse_pcd_bytes(&bytes, &opts()).unwrap();
            prop_assert_eq!(&back, &c);
        }
    }

    #[test]
    fn random_meshes_round_trip_through_ply(c in arb_cloud(), seed in any::<u64>(), nf in 0usize..10) {
        let n = c.len() as u64;
        let mut s = seed;
        let mut next = || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 33) % n.max(1) };
        let faces: Vec<[u32; 3]> = if n == 0 { vec![] } else { (0..nf).map(|_| [next() as u32, next() as u32, next() as u32]).collect() };
        let nfaces = faces.len();
        let m = Mesh {
            vertices: c,
            faces,
            face_properties: vec![prop("f", PropertyValues::U16((0..nfaces as u16).collect()))],
        };
        for enc in ENCODINGS {
            let bytes = ply::to_ply_bytes(&m, true, &WriteOptions { encoding: enc, ..Default::default() }).unwrap();
            let (back, _) = ply::parse_ply_bytes(&bytes, &opts()).unwrap();
            prop_assert_eq!(&back, &m);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = ply::parse_ply_bytes(&bytes, &opts());
        let _ = pcd::parse_pcd_bytes(&bytes, &opts());
        let _ = xyz::parse_xyz_bytes(&bytes, &opts());
        let mut with_header = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        with_header.extend_from_slice(&bytes);
        let _ = ply::parse_ply_bytes(&with_header, &opts());
    }
}
