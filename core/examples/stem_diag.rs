//! Dev diagnostic (not a test): per plant, the measured stem base and each
//! leaf's measured attachment height against the truth, TRUE labels.
//! `cargo run --release -p plantscan-core --example stem_diag -- lettuce 0.8 3 [--ring-fit]`
use nalgebra::Point3;
use plantscan_core::segment::{ORGAN_LEAF, ORGAN_NONE, ORGAN_STEM};
use plantscan_core::synth::{self, Species, SynthOptions};
use plantscan_core::traits::{measure, TraitsInput, TraitsOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let sp: Species = a[0].parse().map_err(|_| "species")?;
    let stage: f64 = a[1].parse()?;
    let seed: u64 = a[2].parse()?;
    let mut o = SynthOptions::preset(sp, stage).with_seed(seed);
    o.target_points = Some(150_000);
    o.holes = 6;
    o.ground = false;
    let plant = synth::generate(&o)?;
    let truth = &plant.truth;
    let organ: Vec<u8> = plant
        .organ
        .iter()
        .map(|&o| match o {
            synth::ORGAN_STEM => ORGAN_STEM,
            synth::ORGAN_LEAF => ORGAN_LEAF,
            _ => ORGAN_NONE,
        })
        .collect();
    let mut input = TraitsInput::new(&plant.cloud.positions, &organ, &plant.leaf, truth.frame.up);
    input.scale_cm_per_unit = Some(1.0 / truth.frame.scale);
    let topts = TraitsOptions {
        stem_ring_fit: a.iter().any(|x| x == "--ring-fit"),
        ..Default::default()
    };
    let tr = measure(&input, &topts)?;
    let st = &truth.stem;
    {
        // Stem-organ points near the base (cm): height histogram of the lowest 2 cm.
        let mut hist = [0usize; 10];
        let mut rmax = [0.0f64; 10];
        for (p, &o) in plant.cloud.positions.iter().zip(&organ) {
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
