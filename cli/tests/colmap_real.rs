//! Cross-checks with the real COLMAP 3.8 binary and pycolmap 4.2.1. Ignored
//! by default: `scripts/test-colmap.sh` installs both and runs
//! `cargo test -p plantscan --test colmap_real -- --ignored`.
//! `COLMAP` names the colmap binary (default `colmap`), `PYCOLMAP_PYTHON` a
//! Python with pycolmap (the pycolmap test fails without it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use plantscan_colmap::io::{read_model, write_model, ModelFormat};
use plantscan_colmap::model::{Camera, CAMERA_MODELS};
use plantscan_colmap::synthetic::{default_params, synthetic_model, SyntheticOptions};
use plantscan_colmap::{ModelStats, Reconstruction};

fn run(cmd: &mut Command) -> Output {
    let o = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        o.status.success(),
        "{cmd:?}: exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn colmap() -> Command {
    Command::new(std::env::var("COLMAP").unwrap_or_else(|_| "colmap".into()))
}

fn plantscan() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plantscan"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The synthetic plant model with one camera per COLMAP 3.8 camera model
/// (ids 0–10), images assigned round robin.
fn model_all_38_cameras() -> Reconstruction {
    let m = synthetic_model(&SyntheticOptions::default()).unwrap();
    let mut rec = m.rec;
    rec.cameras.clear();
    let models: Vec<_> = CAMERA_MODELS
        .iter()
        .filter(|e| e.0.in_colmap_3_8())
        .collect();
    for (k, (model, ..)) in models.iter().enumerate() {
        let id = k as u32 + 1;
        let mut params = default_params(*model, 576.0 + k as f64, 320.0, 240.0);
        // Non-zero distortion values so every parameter is checked.
        for (i, p) in params.iter_mut().enumerate().skip(4) {
            *p = 1e-3 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 };
        }
        rec.cameras.insert(
            id,
            Camera {
                id,
                model: *model,
                width: 640,
                height: 480,
                params,
            },
        );
    }
    let n = rec.cameras.len() as u32;
    for im in rec.images.values_mut() {
        im.camera_id = (im.id - 1) % n + 1;
    }
    rec
}

/// Parses `Label: value` lines as colmap model_analyzer prints them
/// (stdout or the glog stream on stderr).
fn analyzer_values(text: &str) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    for line in text.lines() {
        // glog prefix "I1215 00:00:00.000 model.cc:123] " precedes the text.
        let line = line.rsplit("] ").next().unwrap_or(line);
        if let Some((k, v)) = line.split_once(": ") {
            let v = v.trim().trim_end_matches("px");
            if let Ok(x) = v.parse::<f64>() {
                m.insert(k.trim().to_string(), x);
            }
        }
    }
    m
}

fn check_stats(label: &str, colmap: &BTreeMap<String, f64>, st: &ModelStats) {
    let exact = [
        ("Cameras", st.cameras),
        ("Images", st.images),
        ("Registered images", st.registered_images),
        ("Points", st.points),
        ("Observations", st.observations),
    ];
    for (k, v) in exact {
        assert_eq!(colmap.get(k).copied(), Some(v as f64), "{label}: {k}");
    }
    let approx = [
        ("Mean track length", st.mean_track_length),
        (
            "Mean observations per image",
            st.mean_observations_per_image,
        ),
        ("Mean reprojection error", st.mean_reprojection_error),
    ];
    for (k, v) in approx {
        let c = colmap[k];
        // colmap prints %f: 6 decimals.
        assert!(
            (c - v).abs() <= 5e-7 + 1e-9 * v.abs(),
            "{label}: {k} colmap {c} plantscan {v}"
        );
    }
}

fn plantscan_stats(dir: &Path) -> ModelStats {
    let o = run(plantscan().args(["--json", "colmap", "analyze", s(dir)]));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let st = &j["stats"];
    let u = |k: &str| st[k].as_u64().unwrap() as usize;
    let f = |k: &str| st[k].as_f64().unwrap();
    ModelStats {
        cameras: u("cameras"),
        images: u("images"),
        registered_images: u("registered_images"),
        points: u("points"),
        observations: u("observations"),
        mean_track_length: f("mean_track_length"),
        mean_observations_per_image: f("mean_observations_per_image"),
        mean_reprojection_error: f("mean_reprojection_error"),
        rigs: u("rigs"),
        frames: u("frames"),
    }
}

fn tmp() -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().to_path_buf();
    (d, p)
}

#[test]
#[ignore = "needs the colmap binary (scripts/test-colmap.sh)"]
fn colmap_reads_what_plantscan_writes_and_counts_agree() {
    let (_d, t) = tmp();
    let rec = model_all_38_cameras();
    let bin = t.join("ps_bin");
    write_model(&bin, &rec, ModelFormat::Binary, &[]).unwrap();
    let o = run(colmap().args(["model_analyzer", "--path", s(&bin)]));
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let cv = analyzer_values(&text);
    let ps = plantscan_stats(&bin);
    check_stats("plantscan-written binary", &cv, &ps);
    assert_eq!(ps.cameras, 11);
    eprintln!("model_analyzer agrees: {cv:?}");
}

#[test]
#[ignore = "needs the colmap binary (scripts/test-colmap.sh)"]
fn model_converter_text_equals_plantscan_convert_value_for_value() {
    let (_d, t) = tmp();
    let rec = model_all_38_cameras();
    let bin = t.join("ps_bin");
    write_model(&bin, &rec, ModelFormat::Binary, &[]).unwrap();
    let ctxt = t.join("colmap_txt");
    std::fs::create_dir_all(&ctxt).unwrap();
    run(colmap().args([
        "model_converter",
        "--input_path",
        s(&bin),
        "--output_path",
        s(&ctxt),
        "--output_type",
        "TXT",
    ]));
    let ptxt = t.join("ps_txt");
    run(plantscan().args([
        "colmap",
        "convert",
        s(&bin),
        s(&ptxt),
        "--output-type",
        "txt",
    ]));
    let (c, _) = read_model(&ctxt).unwrap();
    let (p, _) = read_model(&ptxt).unwrap();
    // Value for value: COLMAP prints 17 significant digits, plantscan the
    // shortest round trip; both parse to the same doubles. COLMAP 3.8
    // renormalises quaternions on read, so those may differ in the last
    // bits.
    assert_eq!(p, rec);
    same_model("colmap model_converter TXT", &c, &p);
    // And COLMAP's binary from plantscan's text is the same model again.
    let cbin = t.join("colmap_bin");
    std::fs::create_dir_all(&cbin).unwrap();
    run(colmap().args([
        "model_converter",
        "--input_path",
        s(&ptxt),
        "--output_path",
        s(&cbin),
        "--output_type",
        "BIN",
    ]));
    same_model(
        "colmap model_converter BIN",
        &read_model(&cbin).unwrap().0,
        &rec,
    );
}

/// Equal models, quaternions to 1e-15 (COLMAP renormalises them), with the
/// first difference named.
fn same_model(label: &str, a: &Reconstruction, b: &Reconstruction) {
    assert_eq!(a.cameras, b.cameras, "{label}: cameras");
    assert_eq!(a.points3d.len(), b.points3d.len(), "{label}: point count");
    for (id, p) in &b.points3d {
        assert_eq!(a.points3d.get(id), Some(p), "{label}: point {id}");
    }
    assert_eq!(
        a.images.keys().collect::<Vec<_>>(),
        b.images.keys().collect::<Vec<_>>(),
        "{label}: image ids"
    );
    for (id, im) in &b.images {
        let o = &a.images[id];
        assert_eq!(o.name, im.name, "{label}: image {id} name");
        assert_eq!(o.camera_id, im.camera_id, "{label}: image {id} camera");
        assert_eq!(
            o.cam_from_world.t, im.cam_from_world.t,
            "{label}: image {id} t"
        );
        for k in 0..4 {
            let d = (o.cam_from_world.q[k] - im.cam_from_world.q[k]).abs();
            assert!(d <= 1e-15, "{label}: image {id} q[{k}] differs by {d}");
        }
        assert_eq!(
            o.points2d.len(),
            im.points2d.len(),
            "{label}: image {id} keypoint count"
        );
        for (k, (x, y)) in o.points2d.iter().zip(&im.points2d).enumerate() {
            assert!(x == y, "{label}: image {id} keypoint {k}: {x:?} vs {y:?}");
        }
    }
}

fn python() -> Command {
    let py = std::env::var("PYCOLMAP_PYTHON")
        .expect("PYCOLMAP_PYTHON must name a Python with pycolmap 4.2.1 (scripts/test-colmap.sh)");
    let mut c = Command::new(py);
    c.arg(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scripts/colmap_pycolmap.py"
    ));
    c
}

fn py_stats(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap()
}

fn check_py(label: &str, py: &serde_json::Value, st: &ModelStats) {
    for k in [
        "cameras",
        "images",
        "registered_images",
        "points",
        "observations",
        "rigs",
        "frames",
    ] {
        let ours = serde_json::to_value(st).unwrap()[k].clone();
        assert_eq!(py[k], ours, "{label}: {k}");
    }
    for k in [
        "mean_track_length",
        "mean_observations_per_image",
        "mean_reprojection_error",
    ] {
        let a = py[k].as_f64().unwrap();
        let b = serde_json::to_value(st).unwrap()[k].as_f64().unwrap();
        assert!(
            (a - b).abs() <= 1e-9 * (1.0 + a.abs()),
            "{label}: {k} {a} vs {b}"
        );
    }
}

#[test]
#[ignore = "needs pycolmap 4.2.1 (scripts/test-colmap.sh)"]
fn plantscan_reads_pycolmap_4x_models() {
    let (_d, t) = tmp();
    assert_eq!(
        py_stats(&run(python().args([
            "synth",
            s(&t.join("syn_bin")),
            s(&t.join("syn_txt"))
        ])))["version"],
        "4.2.1"
    );
    // pycolmap's own synthetic model: two rigs of two cameras, frames.
    let o = run(python().args(["synth", s(&t.join("syn_bin")), s(&t.join("syn_txt"))]));
    let py = py_stats(&o);
    for dir in ["syn_bin", "syn_txt"] {
        let p = t.join(dir);
        let ext = if dir.ends_with("bin") { "bin" } else { "txt" };
        assert!(p.join(format!("rigs.{ext}")).is_file());
        assert!(p.join(format!("frames.{ext}")).is_file());
        let st = plantscan_stats(&p);
        check_py(dir, &py, &st);
        let (rec, rep) = read_model(&p).unwrap();
        assert!(rep.rigs_and_frames);
        assert!(rec
            .rigs
            .values()
            .all(|r| r.sensors.len() == 1 && r.sensors[0].1.is_some()));
        assert_eq!(
            rec.frames.values().map(|f| f.data_ids.len()).sum::<usize>(),
            rec.images.len()
        );
    }
    let (b, _) = read_model(&t.join("syn_bin")).unwrap();
    let (x, _) = read_model(&t.join("syn_txt")).unwrap();
    assert_eq!(
        b, x,
        "pycolmap's binary and text models are the same model to plantscan"
    );
    // A model plantscan wrote, rewritten by pycolmap as 4.x: same cameras,
    // images, points; one rig per camera, one frame per image added.
    let rec = model_all_38_cameras();
    let bin = t.join("ps_bin");
    write_model(&bin, &rec, ModelFormat::Binary, &[]).unwrap();
    let o = run(python().args([
        "rewrite",
        s(&bin),
        s(&t.join("py_bin")),
        s(&t.join("py_txt")),
    ]));
    let py = py_stats(&o);
    for dir in ["py_bin", "py_txt"] {
        let (r, rep) = read_model(&t.join(dir)).unwrap();
        assert!(rep.rigs_and_frames, "{dir}");
        assert_eq!(r.rigs.len(), rec.cameras.len(), "{dir}");
        assert_eq!(r.frames.len(), rec.images.len(), "{dir}");
        assert_eq!(r.cameras, rec.cameras, "{dir}");
        assert_eq!(r.points3d, rec.points3d, "{dir}");
        for (id, im) in &rec.images {
            let o = &r.images[id];
            assert_eq!((&o.name, o.camera_id), (&im.name, im.camera_id));
            assert!(
                o.points2d == im.points2d,
                "{dir}: image {id} keypoints differ"
            );
            for k in 0..4 {
                assert!((o.cam_from_world.q[k] - im.cam_from_world.q[k]).abs() < 1e-12);
            }
            for k in 0..3 {
                assert!((o.cam_from_world.t[k] - im.cam_from_world.t[k]).abs() < 1e-9);
            }
        }
        check_py(dir, &py, &plantscan_stats(&t.join(dir)));
    }
}
