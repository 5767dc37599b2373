//! Dev diagnostic (not a test): per plant, the measured stem base and each
//! leaf's measured attachment height against the truth, TRUE labels (or
//! `--auto`: the pipeline's labels, cleaned, up given, as `plantscan measure
//! --up`).
//! `cargo run --release -p plantscan-core --example stem_diag -- lettuce 0.8 3 [--ring-fit] [--no-follow-blade]`
//! `  [--auto] [--points 150000] [--holes 6] [--ground] [--transform SEED] [--dump out.ply]`
//! The synthetic COLMAP workspace of `cli/tests/colmap.rs`
//! `workspace_to_traits_with_known_distance_between_cameras` is
//! `tomato 0.6 11 --auto --points 30000 --holes 0 --ground --transform 111`.
use nalgebra::Point3;
use plantscan_core::pipeline::{segment_cloud, SegmentPipelineOptions};
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use plantscan_core::synth::{self, Similarity, Species, SynthOptions};
use plantscan_core::traits::{measure, TraitsInput, TraitsOptions};

fn flag<T: std::str::FromStr>(a: &[String], name: &str) -> Option<T> {
    let i = a.iter().position(|x| x == name)?;
    a.get(i + 1)?.parse().ok()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let sp: Species = a[0].parse().map_err(|_| "species")?;
    let stage: f64 = a[1].parse()?;
    let seed: u64 = a[2].parse()?;
    let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
    o.target_points = Some(flag(&a, "--points").unwrap_or(150_000));
    o.holes = flag(&a, "--holes").unwrap_or(6);
    o.ground = a.iter().any(|x| x == "--ground");
    o.transform = flag(&a, "--transform").map(Similarity::random);
    let plant = synth::generate(&o)?;
    let truth = &plant.truth;
    let true_organ: Vec<u8> = plant
        .organ
        .iter()
        .map(|&o| match o {
            synth::ORGAN_STEM => ORGAN_STEM,
            synth::ORGAN_LEAF => ORGAN_LEAF,
            _ => ORGAN_NONE,
        })
        .collect();
    let auto = a.iter().any(|x| x == "--auto");
    let (pos, organ, leaf, tru, seg) = if auto {
        let opts = SegmentPipelineOptions {
            up: Some(truth.frame.up),
            ..Default::default()
        };
        let r = segment_cloud(&plant.cloud, &opts)?;
        let s = &r.segmentation;
        let (mut p, mut og, mut lf, mut t) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (i, x) in plant.cloud.positions.iter().enumerate() {
            if s.organ[i] == ORGAN_STEM || s.organ[i] == ORGAN_LEAF {
                p.push(*x);
                og.push(s.organ[i]);
                lf.push(s.leaf[i]);
                t.push(true_organ[i]);
            }
        }
        (p, og, lf, t, Some(r))
    } else {
        let t = true_organ.clone();
        (
            plant.cloud.positions.clone(),
            t.clone(),
            plant.leaf.clone(),
            t,
            None,
        )
    };
    let mut input = TraitsInput::new(&pos, &organ, &leaf, truth.frame.up);
    input.scale_cm_per_unit = Some(1.0 / truth.frame.scale);
    if let Some(r) = &seg {
        input.leaf_info = Some(&r.segmentation.leaves);
        input.ground = r.clean_report.as_ref().and_then(|c| c.ground);
    }
    let topts = TraitsOptions {
        stem_ring_fit: a.iter().any(|x| x == "--ring-fit"),
        attach_follow_blade: !a.iter().any(|x| x == "--no-follow-blade"),
        ..Default::default()
    };
    let tr = measure(&input, &topts)?;
    if auto {
        // Stem labels against the truth, and the lowest stem-labelled points.
        let mut conf = [[0usize; 3]; 3];
        for (&m, &t) in organ.iter().zip(&tru) {
            conf[m.min(2) as usize][t.min(2) as usize] += 1;
        }
        println!("labels [auto][truth] (none, stem, leaf): {conf:?}");
        let mut low: Vec<(f64, usize)> = pos
            .iter()
            .enumerate()
            .filter(|(i, _)| organ[*i] == ORGAN_STEM)
            .map(|(i, p)| (truth.frame.point_to_cm(p).z, i))
            .collect();
        low.sort_by(|x, y| x.0.total_cmp(&y.0));
        for (z, i) in low.iter().take(12) {
            let q = truth.frame.point_to_cm(&pos[*i]);
            println!(
                "  low stem pt z {z:7.3} r {:6.3} truth organ {}",
                q.x.hypot(q.y),
                tru[*i]
            );
        }
        if let Some(path) = flag::<String>(&a, "--dump") {
            // Plant-frame cm, auto organ, true organ, leaf id.
            let mut f = String::new();
            for i in 0..pos.len() {
                let q = truth.frame.point_to_cm(&pos[i]);
                f.push_str(&format!(
                    "{} {} {} {} {} {}\n",
                    q.x, q.y, q.z, organ[i], tru[i], leaf[i]
                ));
            }
            std::fs::write(&path, f)?;
        }
    }
    let st = &truth.stem;
    {
        // Stem-organ points near the base (cm): height histogram of the lowest 2 cm.
        let mut hist = [0usize; 10];
        let mut rmax = [0.0f64; 10];
        for (p, &o) in pos.iter().zip(&organ) {
            if o != ORGAN_STEM {
                continue;
            }
            let q = truth.frame.point_to_cm(p);
            if q.z < 2.0 && q.z >= 0.0 {
                let k = (q.z / 0.2) as usize;
                hist[k] += 1;
                rmax[k] = rmax[k].max((q.x * q.x + q.y * q.y).sqrt());
            }
        }
        println!("stem pts per 2 mm from z 0: {hist:?}");
        println!(
            "max radial per bin: {:?}",
            rmax.map(|r| (r * 100.0).round() / 100.0)
        );
    }
    let mb = tr
        .plant
        .stem_base
        .map(|b| truth.frame.point_to_cm(&Point3::from(b)));
    println!(
        "stem truth height {:.3} length {:.3} r {:.2}..{:.2} base {:?}; measured height {:?} length {:?} base {:?} highest {:?}",
        st.height, st.length, st.radius_base, st.radius_top, st.base, tr.plant.stem_height, tr.plant.stem_length, mb, tr.plant.highest_leaf
    );
    for l in &truth.leaves {
        let m = tr.leaves.iter().find(|x| x.id == l.id);
        let stip = m
            .and_then(|m| m.stipule)
            .map(|s| truth.frame.point_to_cm(&Point3::from(s)));
        let att = m
            .and_then(|m| m.attachment)
            .map(|s| truth.frame.point_to_cm(&Point3::from(s)));
        let apx = m
            .and_then(|m| m.apex)
            .map(|s| truth.frame.point_to_cm(&Point3::from(s)));
        println!(
            "  apex truth {:6.2} {:6.2} {:6.2} meas {} | length truth {:.2} meas {:?} curl {:.1}",
            l.apex.x,
            l.apex.y,
            l.apex.z,
            apx.map_or("-".into(), |p| format!(
                "{:6.2} {:6.2} {:6.2}",
                p.x, p.y, p.z
            )),
            l.length,
            m.and_then(|m| m.length),
            l.curl_deg,
        );
        println!(
            "  node truth {:6.2} {:6.2} {:6.2} attach meas {}",
            l.node.x,
            l.node.y,
            l.node.z,
            att.map_or("-".into(), |p| format!(
                "{:6.2} {:6.2} {:6.2}",
                p.x, p.y, p.z
            )),
        );
        println!(
            "leaf {:>2} node {:>2} s {:6.3} meas {:>8} | stipule truth {:6.2} {:6.2} {:6.2} meas {} | pts {} petiole {:.2}",
            l.id,
            l.node_index,
            l.node_arclength,
            m.and_then(|m| m.attachment_height).map_or("-".into(), |v| format!("{v:.3}")),
            l.stipule.x, l.stipule.y, l.stipule.z,
            stip.map_or("-".into(), |p| format!("{:6.2} {:6.2} {:6.2}", p.x, p.y, p.z)),
            l.point_count,
            l.petiole_length
        );
    }
    Ok(())
}
