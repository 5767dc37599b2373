//! `open_workspace` / `load_model` / `choose_up` / `KnownDistance::parse`:
//! the workspace path shared by `plantscan colmap` and the Python bindings.

use nalgebra::Vector3;
use plantscan_colmap::frame::{choose_up, KnownDistance};
use plantscan_colmap::synthetic::{synthetic_model, write_synthetic_workspace, SyntheticOptions};
use plantscan_colmap::workspace::{load_model, open_workspace, CloudKind};
use plantscan_core::Error;

#[test]
fn opens_the_synthetic_workspace_like_the_cli() {
    let mut o = SyntheticOptions {
        points: 500,
        seed: 4,
        ..Default::default()
    };
    o.plant.transform = Some(plantscan_core::synth::Similarity::random(104));
    o.plant.target_points = Some(15_000);
    let m = synthetic_model(&o).unwrap();
    let d = tempfile::tempdir().unwrap();
    let ws = d.path().join("ws");
    write_synthetic_workspace(&ws, &m).unwrap();

    // A file inside the workspace opens its folder.
    let ow = open_workspace(&ws.join("truth.json")).unwrap();
    assert_eq!(ow.root, ws);
    assert_eq!(ow.chosen.kind, CloudKind::Fused);
    let model = ow.model.as_ref().expect("sparse model loaded");
    assert_eq!(model.rec, m.rec);
    assert!(model.from.ends_with("0"), "{}", model.from);
    let (cloud, read) = ow.read_cloud().unwrap();
    assert_eq!(cloud.positions, m.plant.cloud.positions);
    assert_eq!(read.points_in_file, m.plant.cloud.len());

    // Up: the cameras' (or the agreeing ground normal), near the truth.
    let uc = choose_up(
        None,
        Some(&model.rec),
        &cloud.positions,
        cloud.colors.as_deref(),
    )
    .unwrap();
    let up = Vector3::from(uc.up.unwrap());
    assert!(up.angle(&m.up).to_degrees() < 2.0, "{up:?} vs {:?}", m.up);
    assert!(uc.report["source"].as_str().is_some());
    let given = choose_up(
        Some([1.0, 0.0, 0.0]),
        Some(&model.rec),
        &cloud.positions,
        None,
    )
    .unwrap();
    assert_eq!(given.up, Some([1.0, 0.0, 0.0]));
    assert_eq!(given.report["source"], "--up");
    let none = choose_up(None, None, &cloud.positions, None).unwrap();
    assert!(none.up.is_none() && none.report.is_null());

    let doc = ow.report_json(
        &uc.report,
        uc.up,
        &plantscan_colmap::frame::ScaleInfo::unknown(),
        &[],
        &42,
    );
    assert_eq!(doc["cloud"]["kind"], "Fused");
    assert_eq!(doc["traits"], 42);
    assert_eq!(doc["workspace"], ws.display().to_string());
}

#[test]
fn errors_name_what_is_wrong() {
    let d = tempfile::tempdir().unwrap();
    let e = open_workspace(d.path()).unwrap_err();
    assert!(e.to_string().contains("no cloud found"), "{e}");
    let e = load_model(d.path()).unwrap_err();
    assert!(e.to_string().contains("no COLMAP sparse model"), "{e}");
    for (a, b, l) in [
        ("point:x", "b.jpg", "1cm"),
        ("a.jpg", "b.jpg", "12 furlongs"),
    ] {
        match KnownDistance::parse(a, b, l) {
            Err(Error::InvalidOption { name, .. }) => assert_eq!(name, "known-distance"),
            other => panic!("{a} {b} {l}: {other:?}"),
        }
    }
    let kd = KnownDistance::parse("a.jpg", "point:7", "10mm").unwrap();
    assert!((kd.length_cm - 1.0).abs() < 1e-12);
}
