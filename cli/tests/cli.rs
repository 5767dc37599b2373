//! End-to-end tests of the `plantscan` binary: real processes, real files,
//! exit codes and JSON output.

use std::path::Path;
use std::process::{Command, Output};

fn plantscan(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_plantscan"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("plantscan runs")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).expect("utf-8 stdout")
}

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_str(&ok(out)).expect("stdout is JSON")
}

fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 temp path")
}

#[test]
fn synth_info_clean_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let plant_dir = dir.path().join("plant");
    let s = json(&plantscan(&[
        "--json",
        "synth",
        "--species",
        "chilli",
        "--points",
        "20000",
        "--pot",
        "--outliers",
        "0.02",
        "--seed",
        "3",
        "--out",
        p(&plant_dir),
    ]));
    assert!(s["leaf_count"].as_u64().unwrap() >= 3);
    for f in ["plant.ply", "truth.ply", "truth.json"] {
        assert!(plant_dir.join(f).is_file(), "{f} written");
    }
    let cloud = plant_dir.join("plant.ply");
    let info = json(&plantscan(&["--json", "info", p(&cloud)]));
    let n = info["points"].as_u64().unwrap();
    assert_eq!(n, s["points"].as_u64().unwrap());
    assert_eq!(info["colors"], "U8");
    let truth_info = json(&plantscan(&[
        "--json",
        "info",
        p(&plant_dir.join("truth.ply")),
    ]));
    let names: Vec<&str> = truth_info["properties"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"organ") && names.contains(&"leaf"),
        "{names:?}"
    );

    let out = dir.path().join("clean.ply");
    let c = json(&plantscan(&[
        "--json",
        "clean",
        p(&cloud),
        "--out",
        p(&out),
    ]));
    let kept = c["report"]["output_points"].as_u64().unwrap();
    assert!(
        kept > 0 && kept < n,
        "cleaning removed something: {kept} of {n}"
    );
    assert!(c["report"]["ground"].is_object(), "ground plane found");
    let after = json(&plantscan(&["--json", "info", p(&out)]));
    assert_eq!(after["points"].as_u64().unwrap(), kept);

    // Default output goes beside the input, not over it.
    ok(&plantscan(&["--quiet", "clean", p(&cloud)]));
    assert!(plant_dir.join("plant.clean.ply").is_file());
}

#[test]
fn synth_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    for d in ["a", "b"] {
        ok(&plantscan(&[
            "--quiet",
            "synth",
            "--species",
            "maize",
            "--points",
            "5000",
            "--seed",
            "11",
            "--out",
            p(&dir.path().join(d)),
        ]));
    }
    for f in ["plant.ply", "truth.ply", "truth.json"] {
        let a = std::fs::read(dir.path().join("a").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("b").join(f)).unwrap();
        assert!(a == b, "{f} differs between identical runs");
    }
}

#[test]
fn demo_runs_and_reports() {
    // The README's demo as shipped (seed 7): one of its tomato blades is cut
    // off its petiole by an occlusion hole, which cleaning must keep.
    let v = json(&plantscan(&["--json", "demo"]));
    assert!(
        v["clean"]["plant_points_kept_pct"].as_f64().unwrap() >= 99.0,
        "{v}"
    );
    assert!(
        v["clean"]["background_removed_pct"].as_f64().unwrap() >= 99.0,
        "{v}"
    );
    assert!(
        v["clean"]["outliers_removed_pct"].as_f64().unwrap() >= 95.0,
        "{v}"
    );
    assert!(v["truth"]["leaf_count"].as_u64().unwrap() > 0);
}

#[test]
fn exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    // Missing input → 3, message names the file.
    let missing = dir.path().join("nope.ply");
    let out = plantscan(&["info", p(&missing)]);
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.ply"));
    // Garbage input → 3.
    let junk = dir.path().join("junk.ply");
    std::fs::write(&junk, b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nend_header\n\x01\x02").unwrap();
    let out = plantscan(&["info", p(&junk)]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("junk.ply"));
    // Output over the input → 4, and the input is untouched.
    let plant = dir.path().join("p");
    ok(&plantscan(&[
        "--quiet",
        "synth",
        "--points",
        "3000",
        "--out",
        p(&plant),
    ]));
    let cloud = plant.join("plant.ply");
    let before = std::fs::read(&cloud).unwrap();
    let out = plantscan(&["clean", p(&cloud), "--out", p(&cloud)]);
    assert_eq!(
        out.status.code(),
        Some(4),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read(&cloud).unwrap(), before, "input untouched");
    // Bad option values → 2.
    assert_eq!(
        plantscan(&["clean", p(&cloud), "--up", "0,0,0"])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(
        plantscan(&["synth", "--stage", "7", "--out", p(&plant)])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(
        plantscan(&["--threads", "0", "info", p(&cloud)])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(plantscan(&["frobnicate"]).status.code(), Some(2));
}
