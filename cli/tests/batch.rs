//! End-to-end tests of `plantscan batch`: result folders equal to
//! `plantscan measure`, summary/growth tables, a bad input skipped, resume.

use std::path::Path;

mod common;
use common::*;

fn synth(dir: &Path, name: &str, species: &str, seed: &str) {
    let out = dir.join(format!("{name}.d"));
    let o = plantscan(&[
        "-q",
        "synth",
        "--species",
        species,
        "--points",
        "15000",
        "--seed",
        seed,
        "--out",
        p(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::rename(out.join("plant.ply"), dir.join(format!("{name}.ply"))).unwrap();
}

fn json_of(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// traits.json without the wall times. Leaf areas are compared exactly:
/// the Poisson solver's parallel sums are fixed-chunk and ordered, so batch
/// (its own rayon pool) and measure give the same bits.
fn untimed(mut v: serde_json::Value) -> serde_json::Value {
    v["method"]["timings"] = serde_json::Value::Null;
    v
}

#[test]
fn batch_measures_summarises_skips_bad_input_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("in");
    std::fs::create_dir_all(&inp).unwrap();
    synth(&inp, "plantA_2026-03-01", "maize", "1");
    synth(&inp, "plantA_2026-03-08", "maize", "2");
    synth(&inp, "plantB_2026-03-01", "tomato", "3");
    std::fs::write(inp.join("broken.ply"), "ply\nformat nonsense\n").unwrap();
    let out = dir.path().join("out");

    let o = plantscan(&["--json", "batch", p(&inp), "--out", p(&out), "--jobs", "2"]);
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (s["ok"].as_u64(), s["failed"].as_u64()),
        (Some(3), Some(1)),
        "{s}"
    );
    assert!(
        s["failures"][0]["error"]
            .as_str()
            .unwrap()
            .contains("broken.ply"),
        "{s}"
    );

    // Each result folder is what `plantscan measure` writes.
    let single = dir.path().join("single");
    let o = plantscan(&[
        "-q",
        "measure",
        p(&inp.join("plantB_2026-03-01.ply")),
        "--out",
        p(&single),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = out.join("plantB_2026-03-01");
    for f in [
        "segmented.ply",
        "segmentation.json",
        "traits.csv",
        "batch.json",
    ] {
        assert!(b.join(f).is_file(), "{f}");
    }
    assert_eq!(
        untimed(json_of(&b.join("traits.json"))),
        untimed(json_of(&single.join("traits.json")))
    );
    assert_eq!(
        std::fs::read(b.join("traits.csv")).unwrap(),
        std::fs::read(single.join("traits.csv")).unwrap()
    );

    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let rows: Vec<&str> = summary.lines().collect();
    assert_eq!(rows.len(), 5, "{summary}");
    assert!(
        rows[0].starts_with("id,plant,date,input,status"),
        "{summary}"
    );
    let broken = rows.iter().find(|r| r.starts_with("broken,")).unwrap();
    assert!(broken.contains(",failed,"), "{broken}");
    let leaf_count = json_of(&b.join("traits.json"))["plant"]["leaf_count"]
        .as_u64()
        .unwrap();
    let brow = rows
        .iter()
        .find(|r| r.starts_with("plantB_2026-03-01,"))
        .unwrap();
    assert!(
        brow.starts_with("plantB_2026-03-01,plantB,2026-03-01,"),
        "{brow}"
    );
    let header: Vec<&str> = rows[0].split(',').collect();
    let lc = header.iter().position(|h| *h == "leaf_count").unwrap();
    assert_eq!(
        brow.split(',').nth(lc),
        Some(leaf_count.to_string().as_str())
    );

    let growth = std::fs::read_to_string(out.join("growth.csv")).unwrap();
    let g: Vec<&str> = growth.lines().collect();
    assert_eq!(g.len(), 4, "{growth}");
    assert!(g[1].starts_with("plantA,2026-03-01,0,"), "{growth}");
    assert!(g[2].starts_with("plantA,2026-03-08,7,"), "{growth}");
    assert!(g[3].starts_with("plantB,2026-03-01,0,"), "{growth}");

    // Resume: nothing changed → skipped; a changed input is redone.
    synth(&inp, "plantA_2026-03-08", "maize", "5");
    std::fs::remove_file(inp.join("broken.ply")).unwrap();
    let o = plantscan(&["--json", "batch", p(&inp), "--out", p(&out), "--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (s["ok"].as_u64(), s["skipped"].as_u64()),
        (Some(1), Some(2)),
        "{s}"
    );
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(summary
        .lines()
        .any(|r| r.starts_with("plantA_2026-03-08,") && r.contains(",ok,")));
}

#[test]
fn manifest_gives_plant_and_date() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), "scan1", "chilli", "4");
    std::fs::write(
        dir.path().join("m.csv"),
        "path,plant,date\nscan1.ply,p7,2026-01-31\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = plantscan(&[
        "-q",
        "batch",
        "--manifest",
        p(&dir.path().join("m.csv")),
        "--out",
        p(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert!(
        summary
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("scan1,p7,2026-01-31,"),
        "{summary}"
    );
    assert!(out.join("growth.csv").is_file());
    // A manifest without a path column is an input error.
    std::fs::write(dir.path().join("bad.csv"), "file,plant\nscan1.ply,p7\n").unwrap();
    let o = plantscan(&[
        "-q",
        "batch",
        "--manifest",
        p(&dir.path().join("bad.csv")),
        "--out",
        p(&out),
    ]);
    assert_eq!(o.status.code(), Some(3));
}
