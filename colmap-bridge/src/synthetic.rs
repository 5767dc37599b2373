//! A seeded synthetic sparse model: cameras on rings around a synthetic
//! plant (`plantscan_core::synth`), its surface points projected into every
//! camera that sees them (in frame, in front; no occlusion test), pixel
//! noise, keypoints without 3D points. The world frame is the plant's
//! output frame, so scale and up are arbitrary and known. Used by tests,
//! benches and `scripts/test-colmap.sh`; not a renderer.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use plantscan_core::io::{write_atomic, write_ply_cloud, WriteOptions};
use plantscan_core::synth::{self, Similarity, SynthOptions, SynthPlant};
use plantscan_core::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::io::ModelFormat;
use crate::model::{
    Camera, CameraModel, Image, Point2D, Point3D, Reconstruction, Rigid3, TrackElement,
};

/// Options of [`synthetic_model`].
#[derive(Debug, Clone)]
pub struct SyntheticOptions {
    /// The plant.
    pub plant: SynthOptions,
    /// Camera rings as `(elevation degrees, distance in plant heights)`.
    pub rings: Vec<(f64, f64)>,
    /// Pictures per ring.
    pub per_ring: usize,
    /// 3D points (sampled from the plant's points).
    pub points: usize,
    /// Camera model (every model's projection is pinhole here; distortion
    /// parameters are written but zero).
    pub model: CameraModel,
    /// Image size.
    pub width: u64,
    /// Image size.
    pub height: u64,
    /// Gaussian keypoint noise, pixels.
    pub noise_px: f64,
    /// Extra keypoints without a 3D point per image.
    pub unmatched: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for SyntheticOptions {
    fn default() -> Self {
        let mut plant = SynthOptions::preset(synth::Species::Tomato, 0.6);
        plant.transform = Some(Similarity::random(7));
        plant.target_points = Some(60_000);
        SyntheticOptions {
            plant,
            rings: vec![(15.0, 2.2), (40.0, 2.0), (65.0, 1.8)],
            per_ring: 12,
            points: 2_000,
            model: CameraModel::Pinhole,
            width: 640,
            height: 480,
            noise_px: 0.3,
            unmatched: 20,
            seed: 1,
        }
    }
}

/// A synthetic model and what is true about it.
#[derive(Debug, Clone)]
pub struct SyntheticModel {
    /// The model.
    pub rec: Reconstruction,
    /// The plant (its cloud is in the model frame).
    pub plant: SynthPlant,
    /// True up (model frame).
    pub up: Vector3<f64>,
    /// True centimetres per model unit.
    pub cm_per_unit: f64,
}

/// Parameters of `model` with focal length `f`, principal point `(cx, cy)`
/// and zero distortion.
pub fn default_params(model: CameraModel, f: f64, cx: f64, cy: f64) -> Vec<f64> {
    let mut p = vec![0.0; model.num_params()];
    // Single-focal models start `f, cx, cy`; two-focal models `fx, fy, cx, cy`;
    // equirectangular has `w, h`.
    match model {
        CameraModel::Equirectangular => {
            p[0] = 2.0 * cx;
            p[1] = 2.0 * cy;
        }
        CameraModel::SimplePinhole
        | CameraModel::SimpleRadial
        | CameraModel::Radial
        | CameraModel::SimpleRadialFisheye
        | CameraModel::RadialFisheye
        | CameraModel::SimpleDivision
        | CameraModel::SimpleFisheye
        | CameraModel::BrownConrady => {
            p[0] = f;
            p[1] = cx;
            p[2] = cy;
        }
        _ => {
            p[0] = f;
            p[1] = f;
            p[2] = cx;
            p[3] = cy;
        }
    }
    p
}

/// Builds the model (see the [module docs](self)).
pub fn synthetic_model(o: &SyntheticOptions) -> Result<SyntheticModel> {
    if o.rings.is_empty() || o.per_ring == 0 || o.points == 0 || o.width == 0 || o.height == 0 {
        return Err(Error::option(
            "synthetic",
            "needs at least one ring, one camera per ring, one point and a non-empty image",
        ));
    }
    let plant = synth::generate(&o.plant)?;
    let sim = o.plant.transform.unwrap_or_default();
    let up = sim.apply_direction(&Vector3::z());
    let h = plant.truth.plant_height.max(1.0);
    let target_p = Point3::new(0.0, 0.0, 0.45 * h);
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let (w, hgt) = (o.width as f64, o.height as f64);
    let f = 0.9 * w.max(hgt);
    let mut rec = Reconstruction::default();
    rec.cameras.insert(
        1,
        Camera {
            id: 1,
            model: o.model,
            width: o.width,
            height: o.height,
            params: default_params(o.model, f, w / 2.0, hgt / 2.0),
        },
    );
    // Poses in the plant frame, then mapped to the model frame.
    let r_sim: Matrix3<f64> = sim.rotation_matrix();
    let mut poses = Vec::new();
    for (k, &(elev, dist)) in o.rings.iter().enumerate() {
        let e = elev.to_radians();
        for j in 0..o.per_ring {
            let az = std::f64::consts::TAU * (j as f64 + 0.37 * k as f64) / o.per_ring as f64;
            let c_p =
                target_p + dist * h * Vector3::new(e.cos() * az.cos(), e.cos() * az.sin(), e.sin());
            let fwd = (target_p - c_p).normalize();
            let right = fwd.cross(&Vector3::z()).normalize();
            let down = fwd.cross(&right);
            // Rows of world(plant)->cam: right, down, forward; in model frame
            // multiply by R_simᵀ.
            let r_pc = Matrix3::from_rows(&[right.transpose(), down.transpose(), fwd.transpose()]);
            let r_w = r_pc * r_sim.transpose();
            let c_w = sim.apply(&c_p);
            let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_w));
            let t = -(rot * c_w.coords);
            poses.push(Rigid3::from_rotation_translation(&rot, &t));
        }
    }
    let n_img = poses.len();
    let mut images: Vec<Image> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| Image {
            id: i as u32 + 1,
            cam_from_world: *p,
            camera_id: 1,
            name: format!("ring{}_{:03}.png", i / o.per_ring, i % o.per_ring),
            points2d: Vec::new(),
        })
        .collect();
    let cam = &rec.cameras[&1];
    let (fx, cx, cy) = (f, w / 2.0, hgt / 2.0);
    let _ = cam;
    let noise = rand_distr_normal(o.noise_px);
    let cloud = &plant.cloud;
    let mut pid = 0u64;
    let mut tries = 0usize;
    while (pid as usize) < o.points && tries < o.points * 20 {
        tries += 1;
        let i = rng.random_range(0..cloud.len());
        let x = cloud.positions[i];
        let rgb = cloud
            .colors
            .as_ref()
            .map(|c| c[i].map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8))
            .unwrap_or([128, 128, 128]);
        let mut obs = Vec::new();
        for (k, p) in poses.iter().enumerate() {
            let q = p.apply(&x);
            if q.z <= 1e-9 {
                continue;
            }
            let u = fx * q.x / q.z + cx + noise(&mut rng);
            let v = fx * q.y / q.z + cy + noise(&mut rng);
            if u >= 0.0 && u < w && v >= 0.0 && v < hgt {
                obs.push((k, u, v));
            }
        }
        if obs.len() < 2 {
            continue;
        }
        pid += 1;
        let mut track = Vec::with_capacity(obs.len());
        for (k, u, v) in obs {
            let im = &mut images[k];
            track.push(TrackElement {
                image_id: im.id,
                point2d_idx: im.points2d.len() as u32,
            });
            im.points2d.push(Point2D {
                xy: [u, v],
                point3d_id: Some(pid),
            });
        }
        let err = o.noise_px * (1.0 + 0.5 * rng.random::<f64>());
        rec.points3d.insert(
            pid,
            Point3D {
                xyz: [x.x, x.y, x.z],
                rgb,
                error: err,
                track,
            },
        );
    }
    for im in &mut images {
        for _ in 0..o.unmatched {
            im.points2d.push(Point2D {
                xy: [rng.random_range(0.0..w), rng.random_range(0.0..hgt)],
                point3d_id: None,
            });
        }
    }
    debug_assert_eq!(images.len(), n_img);
    for im in images {
        rec.images.insert(im.id, im);
    }
    Ok(SyntheticModel {
        rec,
        cm_per_unit: 1.0 / sim.scale,
        plant,
        up,
    })
}

/// A gaussian sampler (Box–Muller) with standard deviation `sd`.
fn rand_distr_normal(sd: f64) -> impl Fn(&mut ChaCha8Rng) -> f64 {
    move |rng: &mut ChaCha8Rng| {
        if sd == 0.0 {
            return 0.0;
        }
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random();
        sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A model with one camera of every model, for round-trip tests: random
/// parameters, `images` images with random poses and keypoints, `points`
/// points with consistent tracks, and (if `rigs_frames`) one rig per camera
/// and one frame per image as COLMAP 4.x writes them.
pub fn all_models_reconstruction(
    seed: u64,
    images: usize,
    points: usize,
    rigs_frames: bool,
) -> Reconstruction {
    use crate::model::{Frame, Rig, SensorId, CAMERA_MODELS};
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rec = Reconstruction::default();
    for (k, (m, _, _, np)) in CAMERA_MODELS.iter().enumerate() {
        let id = 10 + 3 * k as u32;
        rec.cameras.insert(
            id,
            Camera {
                id,
                model: *m,
                width: rng.random_range(1..5000),
                height: rng.random_range(1..5000),
                params: (0..*np)
                    .map(|_| rng.random_range(-2000.0..2000.0))
                    .collect(),
            },
        );
    }
    let cam_ids: Vec<u32> = rec.cameras.keys().copied().collect();
    for i in 0..images {
        let id = 1 + 2 * i as u32;
        let q = UnitQuaternion::from_euler_angles(
            rng.random_range(-3.0..3.0),
            rng.random_range(-1.5..1.5),
            rng.random_range(-3.0..3.0),
        );
        let t = Vector3::new(
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
            rng.random_range(-10.0..10.0),
        );
        rec.images.insert(
            id,
            Image {
                id,
                cam_from_world: Rigid3::from_rotation_translation(&q, &t),
                camera_id: cam_ids[i % cam_ids.len()],
                name: format!("dir/img_{i:04}.jpg"),
                points2d: (0..rng.random_range(0..30))
                    .map(|_| Point2D {
                        xy: [rng.random_range(0.0..4000.0), rng.random_range(0.0..3000.0)],
                        point3d_id: None,
                    })
                    .collect(),
            },
        );
    }
    let img_ids: Vec<u32> = rec.images.keys().copied().collect();
    for k in 0..points {
        let pid = 5 + 7 * k as u64;
        let mut track = Vec::new();
        if !img_ids.is_empty() {
            for _ in 0..rng.random_range(0..5usize) {
                let iid = img_ids[rng.random_range(0..img_ids.len())];
                if track.iter().any(|t: &TrackElement| t.image_id == iid) {
                    continue;
                }
                let im = rec.images.get_mut(&iid).expect("image exists");
                track.push(TrackElement {
                    image_id: iid,
                    point2d_idx: im.points2d.len() as u32,
                });
                im.points2d.push(Point2D {
                    xy: [rng.random_range(0.0..4000.0), rng.random_range(0.0..3000.0)],
                    point3d_id: Some(pid),
                });
            }
        }
        rec.points3d.insert(
            pid,
            Point3D {
                xyz: [
                    rng.random_range(-1e3..1e3),
                    rng.random_range(-1e-3..1e-3),
                    rng.random::<f64>() * 1e12,
                ],
                rgb: [rng.random(), rng.random(), rng.random()],
                error: if k % 5 == 0 { -1.0 } else { rng.random() },
                track,
            },
        );
    }
    if rigs_frames {
        for (i, cid) in cam_ids.iter().enumerate() {
            let mut sensors = Vec::new();
            if i == 0 {
                // One rig with a second sensor with a pose and an IMU without.
                sensors.push((
                    SensorId {
                        kind: 0,
                        id: cam_ids[1],
                    },
                    Some(Rigid3 {
                        q: [1.0, 0.0, 0.0, 0.0],
                        t: [0.1, -0.2, 0.3],
                    }),
                ));
                sensors.push((SensorId { kind: 1, id: 99 }, None));
            }
            rec.rigs.insert(
                *cid,
                Rig {
                    ref_sensor: Some(SensorId { kind: 0, id: *cid }),
                    sensors,
                },
            );
        }
        rec.rigs.insert(
            7777,
            Rig {
                ref_sensor: None,
                sensors: Vec::new(),
            },
        );
        for im in rec.images.values() {
            rec.frames.insert(
                im.id,
                Frame {
                    rig_id: im.camera_id,
                    rig_from_world: im.cam_from_world,
                    data_ids: vec![(
                        SensorId {
                            kind: 0,
                            id: im.camera_id,
                        },
                        u64::from(im.id),
                    )],
                },
            );
        }
    }
    rec
}

/// Writes `m` as a COLMAP workspace in `root`: `sparse/0` (binary),
/// `dense/sparse` (binary), `dense/fused.ply` (the plant's cloud, in the
/// model frame) with `dense/fused.ply.vis` (the images each point projects
/// into), an empty `images/`, and `truth.json` (the plant's truth plus the
/// model's up and scale). Returns the files written.
pub fn write_synthetic_workspace(root: &Path, m: &SyntheticModel) -> Result<Vec<PathBuf>> {
    let mut files =
        crate::io::write_model(&root.join("sparse/0"), &m.rec, ModelFormat::Binary, &[])?;
    let dense = root.join("dense");
    files.extend(crate::io::write_model(
        &dense.join("sparse"),
        &m.rec,
        ModelFormat::Binary,
        &[],
    )?);
    for d in [
        root.join("images"),
        dense.join("images"),
        dense.join("stereo/depth_maps"),
    ] {
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let cloud = &m.plant.cloud;
    let ply = dense.join("fused.ply");
    write_ply_cloud(&ply, cloud, &WriteOptions::default())?;
    files.push(ply);
    // Visibility: indices (0-based, image order) of the images a point
    // projects into.
    let poses: Vec<(&Image, &Camera)> = m
        .rec
        .images
        .values()
        .map(|im| (im, &m.rec.cameras[&im.camera_id]))
        .collect();
    let vis: Vec<Vec<u32>> = cloud
        .positions
        .iter()
        .map(|x| {
            poses
                .iter()
                .enumerate()
                .filter(|(_, (im, cam))| {
                    let q = im.cam_from_world.apply(x);
                    let (f, cx, cy) = (
                        cam.params[0],
                        cam.width as f64 / 2.0,
                        cam.height as f64 / 2.0,
                    );
                    q.z > 0.0 && {
                        let u = f * q.x / q.z + cx;
                        let v = f * q.y / q.z + cy;
                        (0.0..cam.width as f64).contains(&u)
                            && (0.0..cam.height as f64).contains(&v)
                    }
                })
                .map(|(k, _)| k as u32)
                .collect()
        })
        .collect();
    let vp = dense.join("fused.ply.vis");
    let vb = crate::dense::vis_bytes(&vis);
    write_atomic(&vp, &[], |w| w.write_all(&vb))?;
    files.push(vp);
    let truth = serde_json::json!({
        "plant": m.plant.truth,
        "up": [m.up.x, m.up.y, m.up.z],
        "cm_per_unit": m.cm_per_unit,
    });
    let tp = root.join("truth.json");
    let text =
        serde_json::to_string_pretty(&truth).map_err(|e| Error::InvalidInput(e.to_string()))?;
    write_atomic(&tp, &[], |w| w.write_all(text.as_bytes()))?;
    files.push(tp);
    Ok(files)
}
