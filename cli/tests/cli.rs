//! End-to-end tests of the `plantscan` binary: real processes, real files,
//! exit codes and JSON output.

use std::path::Path;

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
    // It segments too (auto, through the pipeline): floors well below the
    // measured ARI 0.79 / organ accuracy 97 % of this plant.
    let sg = &v["segment"];
    assert_eq!(sg["method"], "auto");
    assert_eq!(sg["leaf_count_truth"], v["truth"]["leaf_count"]);
    assert!(sg["leaf_count"].as_u64().unwrap() > 0, "{sg}");
    assert!(sg["ari_plant_points"].as_f64().unwrap() > 0.5, "{sg}");
    assert!(sg["organ_accuracy_pct"].as_f64().unwrap() > 90.0, "{sg}");
    // Traits next to the truth: one row per truth leaf, matched leaves
    // measured; plant height within 10 % (measured 0.0 % on this plant).
    let tr = &v["traits"];
    assert_eq!(tr["units"], "cm");
    assert_eq!(tr["leaf_count"], sg["leaf_count"]);
    let rows = tr["leaves"].as_array().unwrap();
    assert_eq!(
        rows.len() as u64,
        v["truth"]["leaf_count"].as_u64().unwrap()
    );
    let matched: Vec<_> = rows.iter().filter(|r| !r["id"].is_null()).collect();
    assert!(matched.len() * 2 >= rows.len(), "{tr}");
    for r in matched {
        assert!(r["length"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["length_truth"].as_f64().unwrap() > 0.0, "{r}");
    }
    let (ph, pt) = (
        tr["plant_height"].as_f64().unwrap(),
        tr["plant_height_truth"].as_f64().unwrap(),
    );
    assert!(
        (ph - pt).abs() < 0.1 * pt,
        "plant height {ph} vs truth {pt}"
    );
    // --quiet prints nothing; --out writes the segmented cloud.
    let dir = tempfile::tempdir().unwrap();
    let out = plantscan(&[
        "--quiet",
        "demo",
        "--points",
        "20000",
        "--out",
        p(dir.path()),
    ]);
    assert!(ok(&out).is_empty() && out.stderr.is_empty());
    let seg = read_all(&dir.path().join("segmented.ply"));
    let truth = read_all(&dir.path().join("truth.ply"));
    assert_eq!(seg.len(), truth.len());
    assert_eq!(ints(&seg, "organ").len(), truth.len());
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

// ---------------------------------------------------------------------------
// plantscan segment

use plantscan_core::io::{read_cloud, write_ply_cloud, NonFinitePolicy, ReadOptions, WriteOptions};
use plantscan_core::{PointCloud, PropertyValues};

mod common;
use common::*;

/// A synthetic plant written by `plantscan synth` into `dir/plant/`.
fn synth_plant(dir: &Path, species: &str, points: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = dir.join("plant");
    let mut args = vec![
        "--quiet",
        "synth",
        "--species",
        species,
        "--points",
        points,
        "--seed",
        "4",
        "--out",
        p(&out),
    ];
    args.extend_from_slice(extra);
    ok(&plantscan(&args));
    out.join("plant.ply")
}

fn read_all(path: &Path) -> PointCloud {
    let o = ReadOptions {
        non_finite: NonFinitePolicy::Keep,
        ..Default::default()
    };
    read_cloud(path, &o).expect("readable output").0
}

fn ints(c: &PointCloud, name: &str) -> Vec<i64> {
    let prop = c
        .property(name)
        .unwrap_or_else(|| panic!("property {name}"));
    assert!(
        matches!(prop.values, PropertyValues::I32(_)),
        "{name} is an int"
    );
    prop.values.to_i64().unwrap()
}

/// Checks segmented.ply against the input and segmentation.json; returns
/// (organ, leaf) of every row.
fn check_segment_output(input: &Path, out: &Path, j: &serde_json::Value) -> (Vec<i64>, Vec<i64>) {
    let inp = read_all(input);
    let seg = read_all(&out.join("segmented.ply"));
    assert_eq!(seg.len(), inp.len(), "every input point is written");
    for i in 0..inp.len() {
        let (a, b) = (inp.positions[i], seg.positions[i]);
        let same = (0..3).all(|k| a[k] == b[k] || (a[k].is_nan() && b[k].is_nan()));
        assert!(same, "row {i}: {a:?} vs {b:?}");
    }
    if let Some(cols) = &inp.colors {
        let red = seg.property("input_red").expect("input colours kept");
        for (i, c) in cols.iter().enumerate() {
            assert_eq!(red.values.get_f64(i), (c[0] * 255.0).round() as f64);
        }
    }
    assert!(seg.colors.is_some(), "display colours");
    let organ = ints(&seg, "organ");
    let leaf = ints(&seg, "leaf");
    let leaves = j["leaves"].as_array().unwrap();
    assert_eq!(leaves.len() as u64, j["leaf_count"].as_u64().unwrap());
    for (k, l) in leaves.iter().enumerate() {
        let id = l["id"].as_i64().unwrap();
        assert_eq!(id, k as i64 + 1);
        let n = leaf.iter().filter(|&&x| x == id).count() as u64;
        assert_eq!(n, l["points"].as_u64().unwrap(), "leaf {id} point count");
    }
    for i in 0..organ.len() {
        assert!((0..=2).contains(&organ[i]));
        assert_eq!(leaf[i] > 0, organ[i] == 2, "row {i}");
        assert!(leaf[i] <= leaves.len() as i64);
    }
    let pts = &j["points"];
    assert_eq!(pts["input"].as_u64().unwrap() as usize, inp.len());
    let count = |o: i64| organ.iter().filter(|&&x| x == o).count() as u64;
    assert_eq!(pts["stem"].as_u64().unwrap(), count(1));
    assert_eq!(pts["leaf"].as_u64().unwrap(), count(2));
    assert_eq!(pts["organ_0"].as_u64().unwrap(), count(0));
    // The file on disk is what --json printed.
    let file: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("segmentation.json")).unwrap()).unwrap();
    assert_eq!(&file, j);
    (organ, leaf)
}

#[test]
fn segment_writes_every_point_in_input_order() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "tomato", "15000", &["--outliers", "0.02"]);
    let out = dir.path().join("new").join("seg");
    let j = json(&plantscan(&[
        "--json",
        "segment",
        p(&cloud),
        "--out",
        p(&out),
    ]));
    assert_eq!(j["method"], "auto");
    assert_eq!(j["up"]["source"], "ground_plane");
    assert!(j["clean"]["ground_found"].as_bool().unwrap());
    let (organ, _) = check_segment_output(&cloud, &out, &j);
    // The ground (truth organ 0) is labelled 0, the plant mostly not.
    let truth = read_all(&cloud.with_file_name("truth.ply"));
    let t = ints(&truth, "organ");
    let ground: Vec<usize> = (0..t.len()).filter(|&i| t[i] == 0).collect();
    let zero = ground.iter().filter(|&&i| organ[i] == 0).count();
    assert!(
        zero as f64 > 0.99 * ground.len() as f64,
        "{zero} of {}",
        ground.len()
    );
    let plant: Vec<usize> = (0..t.len()).filter(|&i| t[i] == 1 || t[i] == 2).collect();
    let agree = plant.iter().filter(|&&i| organ[i] == t[i]).count();
    assert!(
        agree as f64 > 0.8 * plant.len() as f64,
        "organ agreement {agree} of {}",
        plant.len()
    );
    assert!(j["leaf_count"].as_u64().unwrap() > 0);

    // Human summary names the leaf count; a second run replaces the outputs.
    let text = ok(&plantscan(&["segment", p(&cloud), "--out", p(&out)]));
    assert!(
        text.contains(&format!("{} leaves", j["leaf_count"])),
        "{text}"
    );
}

#[test]
fn segment_every_method() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "chilli", "8000", &["--no-ground"]);
    for (method, extra) in [
        ("auto", vec![]),
        ("euclidean", vec![]),
        ("euclidean", vec!["--radius", "0.6", "--min-points", "5"]),
        ("dbscan", vec!["--min-points", "8"]),
        ("kmeans", vec!["--no-clean"]),
    ] {
        let out = dir.path().join(format!("{method}{}", extra.len()));
        let mut args = vec![
            "--json",
            "segment",
            p(&cloud),
            "--out",
            p(&out),
            "--method",
            method,
        ];
        args.extend_from_slice(&extra);
        let j = json(&plantscan(&args));
        assert_eq!(j["method"], method);
        check_segment_output(&cloud, &out, &j);
        match (method, extra.len()) {
            ("euclidean", 0) => assert!(j["parameters"]["radius"].as_f64().unwrap() > 0.0),
            ("euclidean", _) => {
                assert_eq!(j["parameters"]["radius"], 0.6);
                assert_eq!(j["options"]["method"]["options"]["min_points"], 5);
            }
            ("dbscan", _) => {
                assert!(j["parameters"]["eps"].as_f64().unwrap() > 0.0);
                assert_eq!(j["parameters"]["min_pts"], 8.0);
            }
            ("kmeans", _) => assert!(j["clean"].is_null()),
            _ => {}
        }
    }
}

#[test]
fn segment_bad_options_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "maize", "3000", &[]);
    let out = dir.path().join("seg");
    for bad in [
        vec!["--radius", "0.5"],
        vec!["--method", "kmeans", "--min-points", "3"],
        vec!["--method", "euclidean", "--radius", "-1"],
        vec!["--method", "dbscan", "--radius", "0"],
        vec!["--method", "euclidean", "--min-points", "0"],
        vec!["--method", "dbscan", "--radius", "nan"],
        vec!["--method", "spectral"],
        vec!["--up", "0,0,0"],
        vec!["--up", "1,2"],
    ] {
        let mut args = vec!["segment", p(&cloud), "--out", p(&out)];
        args.extend_from_slice(&bad);
        let o = plantscan(&args);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{bad:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let msg = String::from_utf8_lossy(
        &plantscan(&["segment", p(&cloud), "--out", p(&out), "--radius", "1"]).stderr,
    )
    .into_owned();
    assert!(msg.contains("radius") && msg.contains("euclidean"), "{msg}");
    assert_eq!(
        plantscan(&["segment", p(&cloud)]).status.code(),
        Some(2),
        "--out is required"
    );
    assert!(!out.exists(), "nothing written on usage errors");
}

#[test]
fn segment_bad_inputs_exit_3_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let write = |name: &str, bytes: &[u8]| {
        let f = d.join(name);
        std::fs::write(&f, bytes).unwrap();
        f
    };
    let ply = |pts: &[[f64; 3]]| {
        let mut s = format!(
            "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
            pts.len()
        );
        for q in pts {
            s += &format!("{} {} {}\n", q[0], q[1], q[2]);
        }
        s.into_bytes()
    };
    let cases = [
        d.join("missing.ply"),
        write(
            "malformed.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n",
        ),
        write("empty.xyz", b""),
        write("zero.ply", &ply(&[])),
        write("one.ply", &ply(&[[1.0, 2.0, 3.0]])),
        write("same.ply", &ply(&[[1.0, 2.0, 3.0]; 200])),
        write("allnan.xyz", b"nan 1 2\nnan 2 3\nnan 3 4\nnan 4 5\n"),
    ];
    for f in &cases {
        for extra in [&[][..], &["--no-clean", "--method", "euclidean"][..]] {
            let out = d.join("seg");
            let mut args = vec!["segment", p(f), "--out", p(&out)];
            args.extend_from_slice(extra);
            let o = plantscan(&args);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(3), "{}: {err}", f.display());
            let name = f.file_name().unwrap().to_str().unwrap();
            assert!(err.contains(name), "message names {name}: {err}");
            assert!(!out.join("segmented.ply").exists());
        }
    }
}

#[test]
fn segment_never_writes_over_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "chilli", "4000", &[]);
    let folder = cloud.parent().unwrap().to_path_buf();
    for name in ["segmented.ply", "segmentation.json"] {
        let input = folder.join(name);
        std::fs::copy(&cloud, &input).unwrap();
        let before = std::fs::read(&input).unwrap();
        // The input has the name of one of the outputs, in the output folder.
        let o = plantscan(&["segment", p(&input), "--out", p(&folder)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{name}: {err}");
        assert!(err.contains(name), "{err}");
        assert_eq!(std::fs::read(&input).unwrap(), before, "{name} untouched");
        std::fs::remove_file(&input).unwrap();
    }
    assert!(!folder.join("segmented.ply").exists());
    // Through a symlinked folder too.
    #[cfg(unix)]
    {
        let input = folder.join("segmented.ply");
        std::fs::copy(&cloud, &input).unwrap();
        let before = std::fs::read(&input).unwrap();
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&folder, &link).unwrap();
        let o = plantscan(&["segment", p(&input), "--out", p(&link)]);
        assert_eq!(o.status.code(), Some(4));
        assert_eq!(std::fs::read(&input).unwrap(), before);
    }
}

#[test]
fn segment_keeps_non_finite_rows_in_place() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "tomato", "8000", &[]);
    let mut c = read_all(&cloud);
    let bad = [0usize, 3, 1000, c.len() - 1];
    for &i in &bad {
        c.positions[i].x = f64::NAN;
    }
    c.positions[bad[1]].z = f64::INFINITY;
    for ascii in [false, true] {
        let input = dir.path().join(format!("nan{ascii}.ply"));
        let opts = WriteOptions {
            encoding: if ascii {
                plantscan_core::io::PlyEncoding::Ascii
            } else {
                Default::default()
            },
            ..Default::default()
        };
        write_ply_cloud(&input, &c, &opts).unwrap();
        let out = dir.path().join(format!("seg{ascii}"));
        let mut args = vec!["--json", "segment", p(&input), "--out", p(&out)];
        if ascii {
            args.push("--ascii");
        }
        let j = json(&plantscan(&args));
        assert_eq!(j["points"]["non_finite"], bad.len());
        let (organ, leaf) = check_segment_output(&input, &out, &j);
        for &i in &bad {
            assert_eq!((organ[i], leaf[i]), (0, 0), "row {i}");
        }
        assert!(organ.contains(&2));
        // With the default policy our reader drops exactly those rows.
        let (back, r) = read_cloud(&out.join("segmented.ply"), &ReadOptions::default()).unwrap();
        assert_eq!(r.dropped_indices, bad.to_vec());
        assert_eq!(back.len(), c.len() - bad.len());
    }
}

// ---------------------------------------------------------------------------
// plantscan measure

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).expect("valid JSON file")
}

#[test]
fn measure_writes_segmentation_and_traits() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "tomato", "12000", &[]);
    let out = dir.path().join("m").join("traits");
    let t = json(&plantscan(&[
        "--json",
        "measure",
        p(&cloud),
        "--out",
        p(&out),
        "--units",
        "mm",
    ]));
    for f in [
        "segmented.ply",
        "segmentation.json",
        "traits.json",
        "traits.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} written");
    }
    // stdout is traits.json; the segmentation outputs keep their contract.
    assert_eq!(read_json(&out.join("traits.json")), t);
    let sj = read_json(&out.join("segmentation.json"));
    let (organ, leaf) = check_segment_output(&cloud, &out, &sj);
    assert_eq!(t["units"], "cm");
    assert_eq!(t["scale_cm_per_unit"], 0.1);
    // Leaf ids are segmented.ply's leaf values, with their point counts.
    let leaves = t["leaves"].as_array().unwrap();
    assert!(!leaves.is_empty());
    assert_eq!(
        t["plant"]["leaf_count"].as_u64().unwrap() as usize,
        leaves.len()
    );
    let ply_ids: std::collections::BTreeSet<i64> =
        leaf.iter().copied().filter(|&l| l > 0).collect();
    assert_eq!(leaves.len(), ply_ids.len(), "every segmented leaf measured");
    for l in leaves {
        let id = l["id"].as_i64().unwrap();
        assert!(ply_ids.contains(&id), "leaf {id} in segmented.ply");
        let n = leaf.iter().filter(|&&x| x == id).count() as u64;
        assert_eq!(l["points"].as_u64().unwrap(), n, "leaf {id} points");
        for k in ["length", "width", "length_thesis", "width_thesis"] {
            assert!(l[k].as_f64().is_some_and(|v| v > 0.0), "leaf {id} {k}: {l}");
        }
        // Area from the trimmed Poisson mesh, or null with a reason.
        let has_area = l["area"].as_f64().is_some_and(|v| v > 0.0);
        let reason = l["notes"].to_string().contains("area:");
        assert!(
            has_area || (l["area"].is_null() && reason),
            "leaf {id} area: {l}"
        );
        assert!(l["stipule"].is_array() && l["apex"].is_array());
    }
    let stem = organ.iter().filter(|&&o| o == 1).count() as u64;
    assert_eq!(t["plant"]["stem_points"].as_u64().unwrap(), stem);
    assert!(t["plant"]["plant_height"].as_f64().unwrap() > 0.0);
    assert!(t["plant"]["leaf_area"].as_f64().is_some_and(|v| v > 0.0));

    // traits.csv: header with units, one plant row, one row per leaf.
    let csv = std::fs::read_to_string(out.join("traits.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    let header = &rows[0];
    assert_eq!(header[0], "kind");
    assert!(header.contains(&"length_cm") && header.contains(&"stem_height_cm"));
    assert!(rows.iter().all(|r| r.len() == header.len()), "rectangular");
    assert_eq!(rows.iter().filter(|r| r[0] == "plant").count(), 1);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let leaf_rows: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == "leaf").collect();
    assert_eq!(leaf_rows.len(), leaves.len());
    for (r, l) in leaf_rows.iter().zip(leaves) {
        assert_eq!(r[col("id")], l["id"].to_string());
        let v: f64 = r[col("length_cm")].parse().unwrap();
        assert_eq!(v, l["length"].as_f64().unwrap());
    }
    let plant_row = rows.iter().find(|r| r[0] == "plant").unwrap();
    assert_eq!(
        plant_row[col("leaf_count")],
        t["plant"]["leaf_count"].to_string()
    );

    // --units mm and --scale 0.1 describe the same scale.
    let out2 = dir.path().join("scaled");
    ok(&plantscan(&[
        "--quiet",
        "measure",
        p(&cloud),
        "--out",
        p(&out2),
        "--scale",
        "0.1",
    ]));
    let mut a = read_json(&out.join("traits.json"));
    let mut b = read_json(&out2.join("traits.json"));
    // Timings differ between runs; everything else must not.
    a["method"]["timings"] = serde_json::Value::Null;
    b["method"]["timings"] = serde_json::Value::Null;
    assert_eq!(a, b);

    // Without a scale, model units, said so; lengths 10× the mm→cm ones.
    let out3 = dir.path().join("model");
    let text = ok(&plantscan(&["measure", p(&cloud), "--out", p(&out3)]));
    assert!(text.contains("model units"), "{text}");
    let m = read_json(&out3.join("traits.json"));
    assert_eq!(m["units"], "model units");
    assert!(m["scale_cm_per_unit"].is_null());
    let (l0, l1) = (&leaves[0], &m["leaves"][0]);
    let ratio = l1["length"].as_f64().unwrap() / l0["length"].as_f64().unwrap();
    assert!((ratio - 10.0).abs() < 1e-9, "{ratio}");
    let csv = std::fs::read_to_string(out3.join("traits.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains("length_units"));
    assert!(
        text.contains(&format!("{} leaves", m["plant"]["leaf_count"])),
        "{text}"
    );
}

#[test]
fn measure_usage_input_and_output_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "chilli", "4000", &[]);
    let out = dir.path().join("m");
    let code = |extra: &[&str]| {
        let mut args = vec!["measure", p(&cloud), "--out", p(&out)];
        args.extend_from_slice(extra);
        let o = plantscan(&args);
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    for bad in [
        &["--scale", "0.1", "--units", "mm"][..],
        &["--scale", "0"],
        &["--scale", "-1"],
        &["--scale", "nan"],
        &["--scale", "inf"],
        &["--units", "inch"],
        &["--up", "0,0,0"],
        &["--method", "spectral"],
    ] {
        let (c, err) = code(bad);
        assert_eq!(c, Some(2), "{bad:?}: {err}");
    }
    assert!(code(&["--scale", "0"]).1.contains("scale"));
    assert!(!out.exists(), "nothing written on usage errors");

    // Unreadable / invalid input → 3, naming the file.
    let missing = dir.path().join("missing.ply");
    let o = plantscan(&["measure", p(&missing), "--out", p(&out)]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.ply"));
    let one = dir.path().join("one.xyz");
    std::fs::write(&one, b"1 2 3\n").unwrap();
    let o = plantscan(&["measure", p(&one), "--out", p(&out)]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("one.xyz"));
    assert!(!out.join("traits.json").exists());

    // An output over the input → 4, input untouched, nothing written.
    let folder = cloud.parent().unwrap().to_path_buf();
    for name in [
        "segmented.ply",
        "segmentation.json",
        "traits.json",
        "traits.csv",
    ] {
        let input = folder.join(name);
        std::fs::copy(&cloud, &input).unwrap();
        let before = std::fs::read(&input).unwrap();
        let o = plantscan(&["measure", p(&input), "--out", p(&folder)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(4), "{name}: {err}");
        assert!(err.contains(name), "{err}");
        assert_eq!(std::fs::read(&input).unwrap(), before, "{name} untouched");
        std::fs::remove_file(&input).unwrap();
        for f in ["segmented.ply", "traits.json", "traits.csv"] {
            assert!(!folder.join(f).exists(), "{name}: {f} not written");
        }
    }
}

#[test]
fn measure_keeps_non_finite_rows_and_leaf_ids() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = synth_plant(dir.path(), "tomato", "8000", &[]);
    let mut c = read_all(&cloud);
    let bad = [0usize, 5, 2000, c.len() - 1];
    for &i in &bad {
        c.positions[i].y = f64::NAN;
    }
    let input = dir.path().join("nan.ply");
    write_ply_cloud(&input, &c, &WriteOptions::default()).unwrap();
    let out = dir.path().join("m");
    let t = json(&plantscan(&[
        "--json",
        "measure",
        p(&input),
        "--out",
        p(&out),
        "--units",
        "cm",
    ]));
    let sj = read_json(&out.join("segmentation.json"));
    assert_eq!(sj["points"]["non_finite"], bad.len());
    let (organ, leaf) = check_segment_output(&input, &out, &sj);
    for &i in &bad {
        assert_eq!((organ[i], leaf[i]), (0, 0));
    }
    let ids: Vec<i64> = t["leaves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["id"].as_i64().unwrap())
        .collect();
    let seg_ids: Vec<i64> = sj["leaves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, seg_ids);
    assert_eq!(
        t["plant"]["leaf_points"].as_u64().unwrap(),
        sj["points"]["leaf"].as_u64().unwrap()
    );
}
