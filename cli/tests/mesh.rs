//! End-to-end tests of `plantscan mesh` and `plantscan measure --meshes`:
//! watertight untrimmed output, trimmed output, bad input, inputs never
//! overwritten, and `leaves.ply` face ids matching `traits.json`.

use std::collections::BTreeSet;
use std::path::Path;

use nalgebra::Point3;
use plantscan_core::io::{read_mesh, write_ply_cloud, ReadOptions, WriteOptions};
use plantscan_core::mesh::topology;
use plantscan_core::{Mesh, PointCloud, PropertyValues};

mod common;
use common::*;

fn mesh_of(path: &Path) -> Mesh {
    read_mesh(path, &ReadOptions::default())
        .expect("readable mesh")
        .0
}

/// A Fibonacci sphere of `n` points, radius `r`, written to `path`.
fn sphere_cloud(path: &Path, n: usize, r: f64, cap: bool) {
    let g = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let pts: Vec<Point3<f64>> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let rr = (1.0 - z * z).sqrt();
            let t = g * i as f64;
            Point3::new(r * rr * t.cos() + 2.0, r * rr * t.sin(), r * z + 1.0)
        })
        .filter(|q| !cap || q.z - 1.0 > 0.4 * r)
        .collect();
    write_ply_cloud(
        path,
        &PointCloud::from_positions(pts),
        &WriteOptions::default(),
    )
    .unwrap();
}

#[test]
fn mesh_untrimmed_sphere_is_watertight_and_trim_opens_a_cap() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = dir.path().join("sphere.ply");
    let r = 1.5;
    sphere_cloud(&sphere, 15_000, r, false);
    let out = dir.path().join("sphere.mesh.ply");
    let j = json(&plantscan(&[
        "--json",
        "mesh",
        p(&sphere),
        "--out",
        p(&out),
        "--depth",
        "7",
    ]));
    let m = mesh_of(&out);
    assert_eq!(j["faces"].as_u64().unwrap() as usize, m.faces.len());
    let t = topology(&m.faces);
    assert!(t.is_watertight(), "{t:?}");
    assert_eq!(t.euler, 2, "{t:?}");
    let truth = 4.0 * std::f64::consts::PI * r * r;
    let a = m.area();
    assert!((a / truth - 1.0).abs() < 0.02, "sphere area {a} vs {truth}");
    assert!(m.vertices.property("density").is_some(), "density written");

    // An open cap: untrimmed it closes into a balloon, trimmed it is the
    // sheet (with a boundary), of about the cap's area.
    let cap = dir.path().join("cap.ply");
    sphere_cloud(&cap, 20_000, r, true);
    let closed = dir.path().join("cap.closed.ply");
    let trimmed = dir.path().join("cap.trimmed.ply");
    let jc = json(&plantscan(&[
        "--json",
        "mesh",
        p(&cap),
        "--out",
        p(&closed),
    ]));
    let jt = json(&plantscan(&[
        "--json",
        "mesh",
        p(&cap),
        "--out",
        p(&trimmed),
        "--trim",
        "0.5",
    ]));
    let cap_truth = 2.0 * std::f64::consts::PI * r * r * (1.0 - 0.4);
    let at = mesh_of(&trimmed).area();
    assert!(
        (at / cap_truth - 1.0).abs() < 0.03,
        "trimmed cap {at} vs {cap_truth}"
    );
    assert!((jt["area"].as_f64().unwrap() / at - 1.0).abs() < 1e-6);
    let ac = mesh_of(&closed).area();
    assert!(ac > 1.5 * at, "untrimmed {ac} vs trimmed {at}");
    assert!(jc["trim"].is_null() && !jt["trim"].is_null());
    let tt = topology(&mesh_of(&trimmed).faces);
    assert!(tt.boundary_edges > 0 && tt.nonmanifold_edges == 0, "{tt:?}");
}

#[test]
fn mesh_bad_input_exits_3_and_never_overwrites_the_input() {
    let dir = tempfile::tempdir().unwrap();
    // Malformed file.
    let bad = dir.path().join("bad.ply");
    std::fs::write(
        &bad,
        b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
    )
    .unwrap();
    let out = dir.path().join("o.ply");
    let r = plantscan(&["mesh", p(&bad), "--out", p(&out)]);
    assert_eq!(r.status.code(), Some(3), "{r:?}");
    assert!(String::from_utf8_lossy(&r.stderr).contains("bad.ply"));
    assert!(!out.exists());
    // Too few / identical points.
    let same = dir.path().join("same.ply");
    let pts = vec![Point3::new(1.0, 1.0, 1.0); 30];
    write_ply_cloud(
        &same,
        &PointCloud::from_positions(pts),
        &WriteOptions::default(),
    )
    .unwrap();
    let r = plantscan(&["mesh", p(&same), "--out", p(&out)]);
    assert_eq!(r.status.code(), Some(3), "{r:?}");
    assert!(!out.exists());
    // Output = input: refused, input untouched.
    let sphere = dir.path().join("s.ply");
    sphere_cloud(&sphere, 3000, 1.0, false);
    let before = std::fs::read(&sphere).unwrap();
    let r = plantscan(&["mesh", p(&sphere), "--out", p(&sphere), "--depth", "5"]);
    assert_ne!(r.status.code(), Some(0), "{r:?}");
    assert_eq!(std::fs::read(&sphere).unwrap(), before, "input unchanged");
}

#[test]
fn measure_meshes_face_leaf_ids_match_traits() {
    let dir = tempfile::tempdir().unwrap();
    let plant = dir.path().join("plant");
    json(&plantscan(&[
        "--json",
        "synth",
        "--species",
        "tomato",
        "--points",
        "12000",
        "--seed",
        "4",
        "--out",
        p(&plant),
    ]));
    let out = dir.path().join("m");
    let t = json(&plantscan(&[
        "--json",
        "measure",
        p(&plant.join("plant.ply")),
        "--out",
        p(&out),
        "--meshes",
    ]));
    let m = mesh_of(&out.join("leaves.ply"));
    let leaf = m
        .face_properties
        .iter()
        .find(|q| q.name == "leaf")
        .expect("per-face leaf");
    let PropertyValues::I32(ids) = &leaf.values else {
        panic!("leaf is an int face property");
    };
    assert_eq!(ids.len(), m.faces.len());
    let in_mesh: BTreeSet<i64> = ids.iter().map(|&i| i as i64).collect();
    let with_area: BTreeSet<i64> = t["leaves"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["area"].as_f64().is_some())
        .map(|l| l["id"].as_i64().unwrap())
        .collect();
    assert!(!with_area.is_empty());
    assert_eq!(in_mesh, with_area, "mesh leaves = leaves with an area");
    // Each leaf's faces sum to its area in traits.json (cm² when a scale
    // is known, else model units).
    let s2 = t["scale_cm_per_unit"].as_f64().unwrap_or(1.0).powi(2);
    let pos = &m.vertices.positions;
    for l in t["leaves"].as_array().unwrap() {
        let Some(area) = l["area"].as_f64() else {
            continue;
        };
        let id = l["id"].as_i64().unwrap() as i32;
        let a: f64 = m
            .faces
            .iter()
            .zip(ids)
            .filter(|(_, &i)| i == id)
            .map(|(f, _)| {
                let (a, b, c) = (pos[f[0] as usize], pos[f[1] as usize], pos[f[2] as usize]);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum();
        assert!(
            (a * s2 / area - 1.0).abs() < 1e-4,
            "leaf {id}: faces {a} vs traits {area}"
        );
    }
}
