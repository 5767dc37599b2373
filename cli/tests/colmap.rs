//! End-to-end tests of `plantscan colmap` on synthetic COLMAP workspaces
//! (cameras on rings around a synthetic plant, the plant's cloud as
//! `dense/fused.ply`, arbitrary frame and scale).

use nalgebra::Vector3;
use plantscan_colmap::io::{read_model, write_model, ModelFormat};
use plantscan_colmap::synthetic::{
    synthetic_model, write_synthetic_workspace, SyntheticModel, SyntheticOptions,
};

mod common;
use common::*;

fn model(seed: u64, cloud_points: usize) -> SyntheticModel {
    let mut o = SyntheticOptions {
        points: 800,
        seed,
        ..Default::default()
    };
    o.plant.seed = seed;
    o.plant.transform = Some(plantscan_core::synth::Similarity::random(seed + 100));
    o.plant.target_points = Some(cloud_points);
    synthetic_model(&o).unwrap()
}

#[test]
fn workspace_to_traits_with_known_distance_between_cameras() {
    let m = model(11, 30_000);
    let d = tempfile::tempdir().unwrap();
    let ws = d.path().join("ws");
    write_synthetic_workspace(&ws, &m).unwrap();
    let (a, b) = (&m.rec.images[&1], &m.rec.images[&19]);
    let true_cm = (a.cam_from_world.center() - b.cam_from_world.center()).norm() * m.cm_per_unit;
    let len = format!("{true_cm:.6}cm");
    let out = d.path().join("out");
    let j: serde_json::Value = serde_json::from_str(&ok(&plantscan(&[
        "--json",
        "--quiet",
        "colmap",
        p(&ws),
        "--out",
        p(&out),
        "--known-distance",
        &a.name,
        &b.name,
        &len,
    ])))
    .unwrap();
    assert_eq!(j["cloud"]["kind"], "Fused");
    assert_eq!(j["cloud"]["points"], m.plant.cloud.len() as u64);
    let cpu = j["scale"]["cm_per_unit"].as_f64().unwrap();
    assert!(
        (cpu / m.cm_per_unit - 1.0).abs() < 1e-5,
        "{cpu} vs {}",
        m.cm_per_unit
    );
    assert!(j["scale"]["source"]
        .as_str()
        .unwrap()
        .contains("known-distance"));
    let up: Vec<f64> = serde_json::from_value(j["up"]["up"].clone()).unwrap();
    let up = Vector3::new(up[0], up[1], up[2]);
    assert!(up.angle(&m.up).to_degrees() < 1.0, "{up:?} vs {:?}", m.up);
    for f in [
        "segmented.ply",
        "segmentation.json",
        "traits.json",
        "traits.csv",
        "colmap.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    // The same numbers `plantscan measure` gives on the same cloud with the
    // true up axis and scale: the bridge's frame and scale are the truth's.
    let mout = d.path().join("measure");
    let up_s = format!("{},{},{}", m.up.x, m.up.y, m.up.z);
    let scale_s = format!("{}", m.cm_per_unit);
    let fused = ws.join("dense/fused.ply");
    let mj: serde_json::Value = serde_json::from_str(&ok(&plantscan(&[
        "--json",
        "--quiet",
        "measure",
        p(&fused),
        "--out",
        p(&mout),
        "--scale",
        &scale_s,
        "--up",
        &up_s,
    ])))
    .unwrap();
    let t = &j["traits"]["plant"];
    let mt = &mj["plant"];
    assert_eq!(t["leaf_count"], mt["leaf_count"]);
    let sh = t["stem_height"].as_f64().unwrap();
    let msh = mt["stem_height"].as_f64().unwrap();
    assert!(
        (sh / msh - 1.0).abs() < 0.01,
        "stem height {sh} vs measure {msh}"
    );
    // And near the plant's truth (the pipeline's own accuracy is the traits
    // issue's business: loose bounds here).
    let truth = &m.plant.truth;
    assert!(
        (sh / truth.stem_height - 1.0).abs() < 0.20,
        "stem height {sh} vs truth {}",
        truth.stem_height
    );
    let lc = t["leaf_count"].as_u64().unwrap() as i64;
    assert!(
        (lc - truth.leaf_count as i64).abs() <= 1,
        "{lc} vs {}",
        truth.leaf_count
    );
    // Wrong known distance: the scale, and so the stem height, follow it.
    let out2 = d.path().join("out2");
    let half = format!("{:.6}cm", true_cm / 2.0);
    let j2: serde_json::Value = serde_json::from_str(&ok(&plantscan(&[
        "--json",
        "--quiet",
        "colmap",
        p(&ws),
        "--out",
        p(&out2),
        "--known-distance",
        &a.name,
        &b.name,
        &half,
    ])))
    .unwrap();
    let sh2 = j2["traits"]["plant"]["stem_height"].as_f64().unwrap();
    assert!(
        (sh2 / (sh / 2.0) - 1.0).abs() < 0.02,
        "{sh2} vs {}",
        sh / 2.0
    );
}

#[test]
fn analyze_and_convert_match_the_model() {
    let m = model(5, 5_000);
    let d = tempfile::tempdir().unwrap();
    let bin = d.path().join("bin");
    write_model(&bin, &m.rec, ModelFormat::Binary, &[]).unwrap();
    let j: serde_json::Value =
        serde_json::from_str(&ok(&plantscan(&["--json", "colmap", "analyze", p(&bin)]))).unwrap();
    let st = &j["stats"];
    // Expected counts computed here from the tracks (the analyzer counts
    // keypoints of images).
    let obs: usize = m.rec.points3d.values().map(|p| p.track.len()).sum();
    assert_eq!(st["cameras"], 1);
    assert_eq!(st["images"], m.rec.images.len());
    assert_eq!(st["registered_images"], m.rec.images.len());
    assert_eq!(st["points"], m.rec.points3d.len());
    assert_eq!(st["observations"], obs);
    let mtl = st["mean_track_length"].as_f64().unwrap();
    assert!((mtl - obs as f64 / m.rec.points3d.len() as f64).abs() < 1e-12);
    let err: f64 =
        m.rec.points3d.values().map(|p| p.error).sum::<f64>() / m.rec.points3d.len() as f64;
    assert!((st["mean_reprojection_error"].as_f64().unwrap() - err).abs() < 1e-12);
    // Text output has model_analyzer's lines.
    let text = ok(&plantscan(&["colmap", "analyze", p(&bin)]));
    assert!(
        text.contains(&format!("Points: {}", m.rec.points3d.len())),
        "{text}"
    );
    assert!(text.contains("Mean reprojection error: "), "{text}");
    // bin -> txt -> bin: identical bytes; text equals the model.
    let txt = d.path().join("txt");
    ok(&plantscan(&[
        "colmap",
        "convert",
        p(&bin),
        p(&txt),
        "--output-type",
        "txt",
    ]));
    let (rt, _) = read_model(&txt).unwrap();
    assert_eq!(rt, m.rec);
    let bin2 = d.path().join("bin2");
    ok(&plantscan(&[
        "colmap",
        "convert",
        p(&txt),
        p(&bin2),
        "--output-type",
        "bin",
    ]));
    for f in ["cameras.bin", "images.bin", "points3D.bin"] {
        assert_eq!(
            std::fs::read(bin.join(f)).unwrap(),
            std::fs::read(bin2.join(f)).unwrap(),
            "{f}"
        );
    }
    // Converting onto itself is refused (exit 4), inputs untouched.
    let before = std::fs::read(bin.join("points3D.bin")).unwrap();
    let o = plantscan(&[
        "colmap",
        "convert",
        p(&bin),
        p(&bin),
        "--output-type",
        "bin",
    ]);
    assert_eq!(
        o.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(std::fs::read(bin.join("points3D.bin")).unwrap(), before);
}

#[test]
fn bad_models_exit_3_naming_the_file() {
    let m = model(2, 5_000);
    assert_eq!(m.rec.points3d.len(), 800);
    let d = tempfile::tempdir().unwrap();
    let bin = d.path().join("bin");
    write_model(&bin, &m.rec, ModelFormat::Binary, &[]).unwrap();
    let p3 = bin.join("points3D.bin");
    let b = std::fs::read(&p3).unwrap();
    std::fs::write(&p3, &b[..b.len() - 3]).unwrap();
    let o = plantscan(&["colmap", "analyze", p(&bin)]);
    assert_eq!(o.status.code(), Some(3));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("points3D.bin") && err.contains("record 800 of 800"),
        "{err}"
    );
    // Huge count.
    let mut h = b.clone();
    h[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&p3, &h).unwrap();
    let o = plantscan(&["colmap", "analyze", p(&bin)]);
    assert_eq!(o.status.code(), Some(3));
    // Not a model at all.
    let o = plantscan(&["colmap", "analyze", p(d.path())]);
    assert_eq!(o.status.code(), Some(3));
    // Bad --known-distance: usage error.
    let o = plantscan(&[
        "colmap",
        p(d.path()),
        "--out",
        p(&d.path().join("o")),
        "--known-distance",
        "a",
        "b",
        "12",
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn sparse_only_workspace_warns_that_traits_are_rough() {
    let m = model(4, 5_000);
    let d = tempfile::tempdir().unwrap();
    let ws = d.path().join("ws");
    write_model(&ws.join("sparse/0"), &m.rec, ModelFormat::Binary, &[]).unwrap();
    let out = d.path().join("out");
    let o = plantscan(&["colmap", p(&ws), "--out", p(&out), "--scale", "2.5"]);
    let err = String::from_utf8_lossy(&o.stderr);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(err.contains("rough"), "stderr: {err}\nstdout: {text}");
    if o.status.success() {
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("colmap.json")).unwrap())
                .unwrap();
        assert_eq!(j["cloud"]["kind"], "Sparse");
        assert_eq!(j["scale"]["cm_per_unit"], 2.5);
    }
}
