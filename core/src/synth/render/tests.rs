use super::*;
use crate::spatial::SpatialIndex;
use crate::synth::{generate, Species, ORGAN_OUTLIER};

fn plant(species: Species, pot: bool) -> SynthOptions {
    let mut o = SynthOptions::preset(species, 0.5).with_seed(11);
    o.pot = pot;
    o.noise = 0.0;
    o.density = 40.0;
    o.shuffle = false;
    o
}

fn small(images: usize, rings: usize, w: usize, h: usize, ss: usize) -> RenderOptions {
    RenderOptions {
        images,
        rings,
        width: w,
        height: h,
        supersample: ss,
        ..RenderOptions::default()
    }
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Label of a truth point: (organ, leaf id).
fn kind_label(k: SurfaceKind) -> Option<(u8, u32)> {
    let leaf = if let SurfaceKind::Leaf(id) = k { id } else { 0 };
    k.organ().map(|o| (o, leaf))
}

#[test]
fn options_are_validated() {
    let p = plant(Species::Tomato, false);
    let bad = [
        RenderOptions {
            images: 0,
            ..RenderOptions::default()
        },
        RenderOptions {
            rings: 5,
            images: 4,
            ..RenderOptions::default()
        },
        RenderOptions {
            width: 8,
            ..RenderOptions::default()
        },
        RenderOptions {
            supersample: 2,
            ..RenderOptions::default()
        },
        RenderOptions {
            fov_deg: f64::NAN,
            ..RenderOptions::default()
        },
        RenderOptions {
            elevation_deg: (10.0, 95.0),
            ..RenderOptions::default()
        },
        RenderOptions {
            distance: (0.1, 1.0),
            ..RenderOptions::default()
        },
    ];
    for o in bad {
        let e = Renderer::new(&p, &o).unwrap_err();
        assert!(matches!(e, Error::InvalidOption { .. }), "{o:?}: {e}");
    }
}

#[test]
fn camera_rings_look_at_the_plant() {
    let p = plant(Species::Chilli, true);
    let o = small(14, 3, 320, 240, 1);
    let r = Renderer::new(&p, &o).unwrap();
    let cams = r.cameras();
    assert_eq!(cams.len(), 14);
    // 5 + 5 + 4 images, rings bottom to top, evenly spaced azimuths.
    let per_ring: Vec<usize> = (0..3)
        .map(|k| cams.iter().filter(|c| c.ring == k).count())
        .collect();
    assert_eq!(per_ring, vec![5, 5, 4]);
    let (target, radius) = r.target();
    let mut last_height = f64::NEG_INFINITY;
    for k in 0..3 {
        let ring: Vec<&Camera> = cams.iter().filter(|c| c.ring == k).collect();
        let h = ring[0].center().z;
        assert!(h > last_height + 1.0, "ring {k} not above the previous one");
        last_height = h;
        for (a, b) in ring.iter().zip(ring.iter().skip(1)) {
            let step = b.azimuth_deg - a.azimuth_deg;
            assert!((step - 360.0 / ring.len() as f64).abs() < 1e-9);
        }
    }
    for c in cams {
        // Rotation orthonormal; quaternion gives the same rotation.
        let rt = c.rotation.transpose() * c.rotation;
        assert!((rt - Matrix3::identity()).norm() < 1e-12);
        let [w, x, y, z] = c.quaternion_wxyz();
        assert!(w >= 0.0);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        assert!((q.to_rotation_matrix().matrix() - c.rotation).norm() < 1e-12);
        // The target projects to the image centre; image up is world up.
        let (u, v, zc) = c.project(&target).unwrap();
        assert!((u - 160.0).abs() < 1e-6 && (v - 120.0).abs() < 1e-6);
        assert!(zc > radius);
        let (_, v_up, _) = c.project(&(target + Vector3::z())).unwrap();
        assert!(v_up < v);
        // Unproject inverts project.
        let q = Point3::new(1.0, -2.0, 5.0);
        let (u, v, z) = c.project(&q).unwrap();
        assert!((c.unproject(u, v, z) - q).norm() < 1e-9);
        assert!(
            (c.center() - Point3::from(-(c.rotation.transpose() * c.translation))).norm() < 1e-12
        );
    }
}

#[test]
fn projected_truth_points_land_on_their_surface() {
    let p = plant(Species::Tomato, true);
    let truth = generate(&p).unwrap();
    let (w, h) = (320usize, 240usize);
    let r = Renderer::new(&p, &small(6, 2, w, h, 1)).unwrap();
    let kinds = r.surfaces();
    for vi in [0, 4] {
        let v = r.render_view(vi).unwrap();
        let cam = &r.cameras()[vi];
        let label = |px: usize| {
            let s = v.surface[px];
            (s > 0).then(|| kind_label(kinds[s as usize - 1])).flatten()
        };
        let (mut leaf_in, mut leaf_same, mut inside, mut front) = (0usize, 0usize, 0usize, 0usize);
        let mut front_organ = [0usize; 4];
        let mut errs = Vec::new();
        for (i, q) in truth.cloud.positions.iter().enumerate() {
            if truth.organ[i] == ORGAN_OUTLIER {
                continue;
            }
            let Some((u, vv, z)) = cam.project(q) else {
                continue;
            };
            if !(u >= 1.0 && vv >= 1.0 && u < w as f64 - 1.0 && vv < h as f64 - 1.0) {
                continue;
            }
            inside += 1;
            let px = vv as usize * w + u as usize;
            let own = (truth.organ[i], truth.leaf[i]);
            if truth.leaf[i] > 0 {
                leaf_in += 1;
                if label(px) == Some(own) {
                    leaf_same += 1;
                }
                // Depth interpolated bilinearly between the four pixel
                // centres around the point, where they all see its leaf.
                let (x0, y0) = ((u - 0.5).floor() as usize, (vv - 0.5).floor() as usize);
                let (fx, fy) = (u - 0.5 - x0 as f64, vv - 0.5 - y0 as f64);
                let c = [
                    y0 * w + x0,
                    y0 * w + x0 + 1,
                    (y0 + 1) * w + x0,
                    (y0 + 1) * w + x0 + 1,
                ];
                if c.iter().all(|&k| label(k) == Some(own)) {
                    let d = |k: usize| v.depth[c[k]] as f64;
                    let top = d(0) + (d(1) - d(0)) * fx;
                    let bot = d(2) + (d(3) - d(2)) * fx;
                    // Tolerance: 0.05 cm plus half the depth change across
                    // the four centres (grazing views, curvature).
                    let spread = (0..4).map(d).fold(f64::NEG_INFINITY, f64::max)
                        - (0..4).map(d).fold(f64::INFINITY, f64::min);
                    errs.push((top + (bot - top) * fy - z, 0.05 + 0.5 * spread));
                }
            }
            // A truth point must never be in front of what was rendered
            // (3×3 neighbourhood: pixel centres beside a silhouette).
            let mut dmin = f64::INFINITY;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (x, y) = (u as i64 + dx, vv as i64 + dy);
                    let d = v.depth[y as usize * w + x as usize] as f64;
                    if d > 0.0 {
                        dmin = dmin.min(d);
                    }
                }
            }
            if z < dmin - 0.5 {
                front += 1;
                front_organ[truth.organ[i] as usize] += 1;
            }
        }
        let frac = leaf_same as f64 / leaf_in as f64;
        // Signed error: rendered depth − the point's z. Below −tol the
        // point is hidden behind another part of its own (curled) leaf;
        // above +tol the renderer drew a surface behind a visible point.
        let visible: Vec<f64> = errs
            .iter()
            .filter(|(e, tol)| e.abs() < *tol)
            .map(|(e, _)| e.abs())
            .collect();
        let behind = errs.iter().filter(|(e, tol)| e > tol).count();
        let n = errs.len();
        let med = quantile(visible.clone(), 0.5);
        eprintln!(
            "view {vi}: {inside} points in view, {leaf_in} on leaves, {frac:.3} of those on their own leaf's pixel; \
             of {n} with 4 such pixel centres around: {} within tolerance (median {med:.4} cm), {behind} behind the rendered depth; \
             {front} in front (by organ {front_organ:?})",
            visible.len()
        );
        // Most blade points are visible from one view; a wrong projection
        // (flipped axis, wrong pose) would put few on their own leaf.
        assert!(
            frac > 0.4,
            "only {frac:.3} of the leaf points on their leaf"
        );
        assert!(n > 1000);
        assert!(
            visible.len() as f64 > 0.7 * n as f64,
            "{} of {n} at their depth",
            visible.len()
        );
        // Depth at the point = its camera z, to a fraction of a millimetre.
        assert!(med < 0.01, "median depth error {med} cm");
        assert!(
            (behind as f64) < 0.01 * n as f64,
            "{behind} of {n} points behind the rendered depth"
        );
        assert!(
            (front as f64) < 0.005 * inside as f64,
            "{front} truth points in front of the rendered surface"
        );
    }
}

#[test]
fn depth_back_projects_onto_the_truth_surfaces_in_the_output_frame() {
    let mut p = plant(Species::Maize, false);
    let sim = Similarity::random(3);
    p.transform = Some(sim);
    let truth = generate(&p).unwrap();
    let index = SpatialIndex::new(&truth.cloud.positions);
    let r = Renderer::new(&p, &small(4, 1, 240, 180, 1)).unwrap();
    let kinds = r.surfaces();
    for vi in [0, 2] {
        let v = r.render_view(vi).unwrap();
        let cam = &r.cameras()[vi];
        let mut d = Vec::new();
        for row in 0..180 {
            for col in 0..240 {
                let i = row * 240 + col;
                let s = v.surface[i];
                if s == 0 || kinds[s as usize - 1] == SurfaceKind::Backdrop {
                    continue;
                }
                assert!(v.depth[i] > 0.0);
                let x = cam.unproject(col as f64 + 0.5, row as f64 + 0.5, v.depth[i] as f64);
                d.push(index.nearest(&x).unwrap().distance / sim.scale);
            }
        }
        assert!(d.len() > 5000, "{} plant/ground pixels", d.len());
        let (med, p99) = (quantile(d.clone(), 0.5), quantile(d, 0.99));
        eprintln!("view {vi}: distance to truth median {med:.4} p99 {p99:.4} cm");
        // Truth spacing at 40 points/cm² is about 0.16 cm.
        assert!(med < 0.1, "median {med} cm");
        assert!(p99 < 0.25, "p99 {p99} cm");
    }
}

#[test]
fn normals_are_unit_face_the_camera_and_agree_with_the_depth() {
    let p = plant(Species::Chilli, true);
    let r = Renderer::new(&p, &small(3, 1, 240, 180, 1)).unwrap();
    let v = r.render_view(1).unwrap();
    let cam = &r.cameras()[1];
    let (w, h) = (240, 180);
    let back = |col: usize, row: usize| {
        let z = v.depth[row * w + col] as f64;
        Vector3::new(
            (col as f64 + 0.5 - cam.cx) / cam.fx * z,
            (row as f64 + 0.5 - cam.cy) / cam.fy * z,
            z,
        )
    };
    let mut angles = Vec::new();
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let n = Vector3::new(v.normal[3 * i], v.normal[3 * i + 1], v.normal[3 * i + 2])
                .cast::<f64>();
            if v.depth[i] == 0.0 {
                assert_eq!(n, Vector3::zeros());
                assert_eq!(v.surface[i], 0);
                continue;
            }
            assert!((n.norm() - 1.0).abs() < 1e-5, "|n| = {}", n.norm());
            let x = back(col, row);
            assert!(n.dot(&x) < 0.0, "normal facing away at {col},{row}");
            // Normal from the depth map where the 4-neighbourhood is one
            // smooth surface.
            if row == 0 || col == 0 || row == h - 1 || col == w - 1 {
                continue;
            }
            let nb = [i - 1, i + 1, i - w, i + w];
            if nb.iter().any(|&j| v.surface[j] != v.surface[i]) {
                continue;
            }
            let (l, rr, u, d) = (
                back(col - 1, row),
                back(col + 1, row),
                back(col, row - 1),
                back(col, row + 1),
            );
            if (l - rr).norm() > 0.03 * x.z || (u - d).norm() > 0.03 * x.z {
                continue; // depth edge
            }
            let g = (rr - l).cross(&(d - u));
            let Some(g) = g.try_normalize(1e-12) else {
                continue;
            };
            angles.push(g.dot(&n).abs().clamp(0.0, 1.0).acos().to_degrees());
        }
    }
    assert!(angles.len() > 5000);
    let (med, p90) = (quantile(angles.clone(), 0.5), quantile(angles, 0.9));
    eprintln!("normal vs depth-derived: median {med:.2}°, p90 {p90:.2}°");
    assert!(med < 3.0, "median angle {med}°");
    assert!(p90 < 15.0, "p90 angle {p90}°");
}

#[test]
fn rendering_is_deterministic_and_thread_independent() {
    let p = plant(Species::Lettuce, true);
    let o = small(2, 1, 96, 72, 3);
    let a = Renderer::new(&p, &o).unwrap().render_view(1).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let b = pool.install(|| Renderer::new(&p, &o).unwrap().render_view(1).unwrap());
    assert_eq!(a, b);
    // Another seed is another plant (and other textures).
    let c = Renderer::new(&p.clone().with_seed(12), &o)
        .unwrap()
        .render_view(1)
        .unwrap();
    assert_ne!(a.rgb, c.rgb);

    // Files: same bytes twice; sizes and PNG content as documented.
    let t1 = tempfile::tempdir().unwrap();
    let t2 = tempfile::tempdir().unwrap();
    let r = Renderer::new(&p, &o).unwrap();
    write_rendering(t1.path(), &r).unwrap();
    write_rendering(t2.path(), &r).unwrap();
    for f in [
        "cameras.json",
        "images/0000.png",
        "images/0001.png",
        "depth/0001.bin",
        "normal/0001.bin",
    ] {
        let x = std::fs::read(t1.path().join(f)).unwrap();
        let y = std::fs::read(t2.path().join(f)).unwrap();
        assert!(x == y, "{f} differs between two runs");
    }
    let depth = std::fs::read(t1.path().join("depth/0001.bin")).unwrap();
    assert_eq!(depth.len(), 96 * 72 * 4);
    let d: Vec<f32> = depth
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    assert_eq!(d, a.depth);
    let normal = std::fs::read(t1.path().join("normal/0001.bin")).unwrap();
    assert_eq!(normal.len(), 96 * 72 * 12);
    let img = image::load_from_memory(&std::fs::read(t1.path().join("images/0001.png")).unwrap())
        .unwrap()
        .to_rgb8();
    assert_eq!((img.width(), img.height()), (96, 72));
    assert_eq!(img.as_raw(), &a.rgb);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(t1.path().join("cameras.json")).unwrap())
            .unwrap();
    let im = &json["images"][1];
    assert_eq!(im["name"], "0001.png");
    assert_eq!(im["depth"], "depth/0001.bin");
    let cam = &r.cameras()[1];
    let q = cam.quaternion_wxyz();
    for (k, qk) in q.iter().enumerate() {
        assert_eq!(im["qvec_wxyz"][k].as_f64().unwrap(), *qk);
    }
    assert_eq!(im["fx"].as_f64().unwrap(), cam.fx);
}

/// Harris corners per 1000 leaf pixels (leaf pixels whose 7×7 window is
/// all leaf).
fn leaf_corner_density(v: &View, kinds: &[SurfaceKind]) -> f64 {
    let (w, h) = (v.width, v.height);
    let gray: Vec<f64> = (0..w * h)
        .map(|i| {
            (0.299 * v.rgb[3 * i] as f64
                + 0.587 * v.rgb[3 * i + 1] as f64
                + 0.114 * v.rgb[3 * i + 2] as f64)
                / 255.0
        })
        .collect();
    let is_leaf = |i: usize| {
        v.surface[i] > 0 && matches!(kinds[v.surface[i] as usize - 1], SurfaceKind::Leaf(_))
    };
    let mut ix = vec![0.0; w * h];
    let mut iy = vec![0.0; w * h];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            ix[i] = 0.5 * (gray[i + 1] - gray[i - 1]);
            iy[i] = 0.5 * (gray[i + w] - gray[i - w]);
        }
    }
    let mut resp = vec![0.0; w * h];
    for y in 2..h - 2 {
        for x in 2..w - 2 {
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for dy in 0..5 {
                for dx in 0..5 {
                    let j = (y + dy - 2) * w + x + dx - 2;
                    a += ix[j] * ix[j];
                    b += ix[j] * iy[j];
                    c += iy[j] * iy[j];
                }
            }
            resp[y * w + x] = a * c - b * b - 0.04 * (a + c) * (a + c);
        }
    }
    let (mut leaf_px, mut corners) = (0usize, 0usize);
    for y in 3..h - 3 {
        for x in 3..w - 3 {
            let i = y * w + x;
            let all_leaf = (0..7).all(|dy| (0..7).all(|dx| is_leaf((y + dy - 3) * w + x + dx - 3)));
            if !all_leaf {
                continue;
            }
            leaf_px += 1;
            let r = resp[i];
            if r > 1e-5
                && (0..3).all(|dy| (0..3).all(|dx| resp[(y + dy - 1) * w + x + dx - 1] <= r))
            {
                corners += 1;
            }
        }
    }
    assert!(leaf_px > 2000, "{leaf_px} leaf pixels");
    1000.0 * corners as f64 / leaf_px as f64
}

#[test]
fn leaves_have_texture_for_feature_detectors() {
    let p = plant(Species::Tomato, false);
    let mut o = small(2, 1, 320, 240, 3);
    o.distance = (0.8, 0.8);
    let r = Renderer::new(&p, &o).unwrap();
    let kinds = r.surfaces();
    let tex = leaf_corner_density(&r.render_view(0).unwrap(), &kinds);
    o.texture = false;
    let plain = Renderer::new(&p, &o).unwrap();
    let flat = leaf_corner_density(&plain.render_view(0).unwrap(), &kinds);
    eprintln!("Harris corners per 1000 leaf pixels: textured {tex:.2}, plain {flat:.2}");
    assert!(tex > 5.0, "textured leaves: {tex} corners per 1000 px");
    assert!(
        tex > 4.0 * flat,
        "texture adds few corners: {tex} vs {flat}"
    );
}
