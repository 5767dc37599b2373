//! A rendered capture (`plantscan synth --render`, docs/render.md) as COLMAP
//! sees it: the exact sparse model of its cameras ([`read_rendering`]) and a
//! dense workspace laid out as `colmap image_undistorter` writes it, with the
//! renderer's true depth and normal maps in place of `patch_match_stereo`'s
//! ([`write_dense_workspace`]), so the real `colmap stereo_fusion` can run
//! on it without CUDA.
//!
//! Layout written (`colmap/mvs/workspace.cc`, `colmap/controllers/
//! undistorters`):
//!
//! ```text
//! OUT/images/NAME                              the rendered PNGs (copied)
//! OUT/sparse/{cameras,images,points3D}.bin     the true PINHOLE cameras and poses
//! OUT/stereo/depth_maps/NAME.geometric.bin     true depth (COLMAP array, 1 channel)
//! OUT/stereo/normal_maps/NAME.geometric.bin    true normal (3 channels, planar)
//! OUT/stereo/consistency_graphs/               empty, as the undistorter leaves it
//! OUT/stereo/patch-match.cfg, fusion.cfg       every image
//! ```
//!
//! `stereo_fusion` takes the images each one is fused with from the 3D
//! points the images share (`Model::GetMaxOverlappingImages`), so the
//! sparse model gets points too: a grid of pixels of every view,
//! back-projected with the true depth and observed in every other view
//! where the true depth there agrees (the surface is seen, not hidden).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point3, Vector3};
use plantscan_core::io::write_atomic;
use plantscan_core::{Error, FormatProblem, Result};

use crate::dense::DenseArray;
use crate::model::{
    Camera, CameraModel, Image, Point2D, Point3D, Reconstruction, Rigid3, TrackElement,
};
use crate::{write_model, ModelFormat};

/// One image of `cameras.json` (the fields used here).
#[derive(Debug, Clone, serde::Deserialize)]
struct JsonImage {
    id: u32,
    name: String,
    image: String,
    depth: String,
    normal: String,
    width: u64,
    height: u64,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    qvec_wxyz: [f64; 4],
    tvec: [f64; 3],
}

#[derive(Debug, Clone, serde::Deserialize)]
struct JsonCameras {
    format: String,
    images: Vec<JsonImage>,
}

/// One view of a rendered capture, as read from its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedView {
    /// Image id (1-based, as in `cameras.json` and the sparse model).
    pub id: u32,
    /// Image name (`0000.png`).
    pub name: String,
    /// The PNG file.
    pub image: PathBuf,
    /// True depth (camera-frame z, 0 = no surface), row-major `height × width`.
    pub depth: Vec<f32>,
    /// True normal in the camera frame, row-major `height × width × 3`.
    pub normal: Vec<f32>,
}

/// A rendered capture: its exact model (cameras and poses, no points) and
/// every view's true maps.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendering {
    /// The capture folder.
    pub dir: PathBuf,
    /// Cameras (one per distinct intrinsics) and images with their true
    /// `cam_from_world`; no 3D points.
    pub model: Reconstruction,
    /// The views, in image-id order.
    pub views: Vec<RenderedView>,
}

fn read_f32s(path: &Path, n: usize) -> Result<Vec<f32>> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if b.len() != 4 * n {
        return Err(Error::format(
            path,
            if b.len() < 4 * n {
                FormatProblem::Truncated
            } else {
                FormatProblem::HeaderBodyMismatch
            },
            format!(
                "cameras.json gives {n} floats ({} bytes), the file has {} bytes",
                4 * n,
                b.len()
            ),
        ));
    }
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// Reads a rendered capture folder (`cameras.json`, `depth/*.bin`,
/// `normal/*.bin`; the PNGs are only checked to exist).
pub fn read_rendering(dir: &Path) -> Result<Rendering> {
    let cj = dir.join("cameras.json");
    let text = std::fs::read_to_string(&cj).map_err(|e| Error::io(&cj, e))?;
    let bad = |d: String| Error::format(&cj, FormatProblem::BadValue, d);
    let j: JsonCameras = serde_json::from_str(&text)
        .map_err(|e| Error::format(&cj, FormatProblem::BadHeader, e.to_string()))?;
    if j.format != "plantscan-render" {
        return Err(bad(format!(
            "format is `{}`, expected `plantscan-render`",
            j.format
        )));
    }
    if j.images.is_empty() {
        return Err(bad("no images".into()));
    }
    let mut model = Reconstruction::default();
    let mut views = Vec::with_capacity(j.images.len());
    for im in &j.images {
        let what = format!("image {} ({})", im.id, im.name);
        let params = [im.fx, im.fy, im.cx, im.cy];
        let finite = params
            .iter()
            .chain(&im.qvec_wxyz)
            .chain(&im.tvec)
            .all(|v| v.is_finite());
        if !finite || im.fx <= 0.0 || im.fy <= 0.0 || im.width == 0 || im.height == 0 {
            return Err(bad(format!(
                "{what}: size, intrinsics and pose must be finite and positive"
            )));
        }
        if model.images.contains_key(&im.id) {
            return Err(bad(format!("{what}: duplicate id")));
        }
        let cam_id =
            match model.cameras.values().find(|c| {
                c.width == im.width && c.height == im.height && c.params == params.to_vec()
            }) {
                Some(c) => c.id,
                None => {
                    let id = model.cameras.len() as u32 + 1;
                    model.cameras.insert(
                        id,
                        Camera {
                            id,
                            model: CameraModel::Pinhole,
                            width: im.width,
                            height: im.height,
                            params: params.to_vec(),
                        },
                    );
                    id
                }
            };
        model.images.insert(
            im.id,
            Image {
                id: im.id,
                cam_from_world: Rigid3 {
                    q: im.qvec_wxyz,
                    t: im.tvec,
                },
                camera_id: cam_id,
                name: im.name.clone(),
                points2d: Vec::new(),
            },
        );
        let n = (im.width * im.height) as usize;
        let image = dir.join(&im.image);
        if !image.is_file() {
            return Err(Error::io(
                &image,
                std::io::Error::new(std::io::ErrorKind::NotFound, format!("{what}: no image")),
            ));
        }
        views.push(RenderedView {
            id: im.id,
            name: im.name.clone(),
            image,
            depth: read_f32s(&dir.join(&im.depth), n)?,
            normal: read_f32s(&dir.join(&im.normal), 3 * n)?,
        });
    }
    views.sort_by_key(|v| v.id);
    Ok(Rendering {
        dir: dir.to_path_buf(),
        model,
        views,
    })
}

/// Options of [`write_dense_workspace`].
#[derive(Debug, Clone, PartialEq)]
pub struct DenseWorkspaceOptions {
    /// Pixel step of the grid of sparse points seeded in every view (≥ 1).
    pub grid_step: usize,
    /// A seeded point is observed in another view when that view's true
    /// depth at its pixel is within this fraction of the point's depth
    /// (`(0, 1)`).
    pub depth_tolerance: f64,
    /// Fewest views that must see a sparse point for it to be kept (≥ 2).
    pub min_track: usize,
}

impl Default for DenseWorkspaceOptions {
    fn default() -> Self {
        DenseWorkspaceOptions {
            grid_step: 8,
            depth_tolerance: 0.01,
            min_track: 2,
        }
    }
}

impl DenseWorkspaceOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if self.grid_step == 0 {
            return Err(Error::option("grid_step", "must be at least 1 pixel"));
        }
        if !(self.depth_tolerance > 0.0 && self.depth_tolerance < 1.0) {
            return Err(Error::option(
                "depth_tolerance",
                format!("must be in (0, 1), got {}", self.depth_tolerance),
            ));
        }
        if self.min_track < 2 {
            return Err(Error::option(
                "min_track",
                format!("must be at least 2 views, got {}", self.min_track),
            ));
        }
        Ok(())
    }
}

/// What [`write_dense_workspace`] wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DenseWorkspaceReport {
    /// Images (and depth/normal map pairs).
    pub images: usize,
    /// Sparse points seeded from the true depth.
    pub points: usize,
    /// Their observations.
    pub observations: usize,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

struct View<'a> {
    r: Matrix3<f64>,
    t: Vector3<f64>,
    k: [f64; 4],
    w: usize,
    h: usize,
    v: &'a RenderedView,
}

impl View<'_> {
    /// Pixel `(u, v)` and camera-frame depth of a world point, if it lies
    /// in front of the camera and inside the image.
    fn project(&self, x: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.r * x + self.t;
        if c.z <= 0.0 {
            return None;
        }
        let u = self.k[0] * c.x / c.z + self.k[2];
        let v = self.k[1] * c.y / c.z + self.k[3];
        (u >= 0.0 && v >= 0.0 && u < self.w as f64 && v < self.h as f64).then_some((u, v, c.z))
    }
    fn depth_at(&self, u: f64, v: f64) -> f32 {
        self.v.depth[(v as usize) * self.w + u as usize]
    }
}

/// The sparse points of [`write_dense_workspace`] added to `rec` (whose
/// images must be those of `views`): every `step`-th pixel of every view
/// with a surface, back-projected with its true depth, observed by every
/// view whose true depth at the projected pixel agrees within `tol`
/// (relative); points seen by fewer than `min_track` views are dropped.
/// Returns the number of points added.
pub fn seed_points(
    rec: &mut Reconstruction,
    views: &[RenderedView],
    o: &DenseWorkspaceOptions,
) -> Result<usize> {
    o.validate()?;
    let mut vs = Vec::with_capacity(views.len());
    for v in views {
        let im = rec
            .images
            .get(&v.id)
            .ok_or_else(|| Error::option("views", format!("image {} is not in the model", v.id)))?;
        let cam = &rec.cameras[&im.camera_id];
        let (w, h) = (cam.width as usize, cam.height as usize);
        if v.depth.len() != w * h {
            return Err(Error::option(
                "views",
                format!(
                    "image {}: depth map has {} values, not {w}×{h}",
                    v.id,
                    v.depth.len()
                ),
            ));
        }
        vs.push(View {
            r: im.cam_from_world.matrix(),
            t: im.cam_from_world.translation(),
            k: [cam.params[0], cam.params[1], cam.params[2], cam.params[3]],
            w,
            h,
            v,
        });
    }
    let mut kps: BTreeMap<u32, Vec<Point2D>> = BTreeMap::new();
    let mut next_id = rec.points3d.keys().next_back().map_or(1, |k| k + 1);
    let mut added = 0;
    for a in &vs {
        let ri = a.r.transpose();
        for row in (o.grid_step / 2..a.h).step_by(o.grid_step) {
            for col in (o.grid_step / 2..a.w).step_by(o.grid_step) {
                let z = f64::from(a.v.depth[row * a.w + col]);
                if !(z > 0.0 && z.is_finite()) {
                    continue;
                }
                let (u, v) = (col as f64 + 0.5, row as f64 + 0.5);
                let xc = Vector3::new((u - a.k[2]) / a.k[0] * z, (v - a.k[3]) / a.k[1] * z, z);
                let x = ri * (xc - a.t);
                let mut obs = vec![(a.v.id, u, v)];
                for b in vs.iter().filter(|b| b.v.id != a.v.id) {
                    if let Some((ub, vb, zb)) = b.project(&x) {
                        let d = f64::from(b.depth_at(ub, vb));
                        if d > 0.0 && (d - zb).abs() <= o.depth_tolerance * zb {
                            obs.push((b.v.id, ub, vb));
                        }
                    }
                }
                if obs.len() < o.min_track {
                    continue;
                }
                let mut track = Vec::with_capacity(obs.len());
                for (id, u, v) in obs {
                    let list = kps.entry(id).or_default();
                    track.push(TrackElement {
                        image_id: id,
                        point2d_idx: list.len() as u32,
                    });
                    list.push(Point2D {
                        xy: [u, v],
                        point3d_id: Some(next_id),
                    });
                }
                rec.points3d.insert(
                    next_id,
                    Point3D {
                        xyz: [x.x, x.y, x.z],
                        rgb: [128, 128, 128],
                        error: 0.0,
                        track,
                    },
                );
                next_id += 1;
                added += 1;
            }
        }
    }
    for (id, list) in kps {
        if let Some(im) = rec.images.get_mut(&id) {
            im.points2d.extend(list);
        }
    }
    Ok(added)
}

/// COLMAP's array layout of a renderer map (row-major, channels
/// interleaved) → channel-planar.
fn to_dense_array(data: &[f32], w: usize, h: usize, ch: usize) -> DenseArray {
    let mut a = DenseArray {
        width: w,
        height: h,
        channels: ch,
        data: vec![0.0; w * h * ch],
    };
    for (i, px) in data.chunks_exact(ch).enumerate() {
        for (c, v) in px.iter().enumerate() {
            a.data[c * w * h + i] = *v;
        }
    }
    a
}

/// Writes the dense workspace of the rendered capture in `render_dir` into
/// `out` (layout in the [module docs](self)); never over a file of the
/// capture. Then `colmap stereo_fusion --workspace_path OUT --input_type
/// geometric --output_path OUT/fused.ply` fuses the true maps.
pub fn write_dense_workspace(
    render_dir: &Path,
    out: &Path,
    o: &DenseWorkspaceOptions,
) -> Result<DenseWorkspaceReport> {
    o.validate()?;
    let r = read_rendering(render_dir)?;
    let mut rec = r.model.clone();
    seed_points(&mut rec, &r.views, o)?;
    let protect: Vec<PathBuf> = std::iter::once(render_dir.join("cameras.json"))
        .chain(r.views.iter().map(|v| v.image.clone()))
        .collect();
    let mut files = write_model(&out.join("sparse"), &rec, ModelFormat::Binary, &protect)?;
    let stereo = out.join("stereo");
    for d in [
        out.join("images"),
        stereo.join("depth_maps"),
        stereo.join("normal_maps"),
        stereo.join("consistency_graphs"),
    ] {
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let mut fusion = String::new();
    let mut patch = String::new();
    for v in &r.views {
        let cam = &rec.cameras[&rec.images[&v.id].camera_id];
        let (w, h) = (cam.width as usize, cam.height as usize);
        let img = out.join("images").join(&v.name);
        let bytes = std::fs::read(&v.image).map_err(|e| Error::io(&v.image, e))?;
        write_atomic(&img, &protect, |f| f.write_all(&bytes))?;
        files.push(img);
        for (sub, data, ch) in [("depth_maps", &v.depth, 1), ("normal_maps", &v.normal, 3)] {
            let p = stereo.join(sub).join(format!("{}.geometric.bin", v.name));
            let b = to_dense_array(data, w, h, ch).to_bytes();
            write_atomic(&p, &protect, |f| f.write_all(&b))?;
            files.push(p);
        }
        fusion.push_str(&format!("{}\n", v.name));
        patch.push_str(&format!("{}\n__auto__, 20\n", v.name));
    }
    for (name, text) in [("fusion.cfg", &fusion), ("patch-match.cfg", &patch)] {
        let p = stereo.join(name);
        write_atomic(&p, &protect, |f| f.write_all(text.as_bytes()))?;
        files.push(p);
    }
    Ok(DenseWorkspaceReport {
        images: r.views.len(),
        points: rec.points3d.len(),
        observations: rec.points3d.values().map(|p| p.track.len()).sum(),
        files,
    })
}

/// The camera centres of a rendering's images in world coordinates, by
/// image name.
pub fn camera_centers(model: &Reconstruction) -> BTreeMap<String, Point3<f64>> {
    model
        .images
        .values()
        .map(|im| (im.name.clone(), im.cam_from_world.center()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::read_array;
    use crate::read_model;
    use plantscan_core::synth::render::{write_rendering, RenderOptions, Renderer};
    use plantscan_core::synth::{Species, SynthOptions};

    /// A tiny rendered capture: 6 views of 48×36 on one ring.
    fn capture(dir: &Path) {
        let mut p = SynthOptions::preset(Species::Tomato, 0.5).with_seed(3);
        p.pot = true;
        let r = RenderOptions {
            images: 6,
            rings: 1,
            width: 48,
            height: 36,
            supersample: 1,
            ..RenderOptions::default()
        };
        write_rendering(dir, &Renderer::new(&p, &r).unwrap()).unwrap();
    }

    #[test]
    fn dense_workspace_holds_the_true_cameras_maps_and_covisible_points() {
        let t = tempfile::tempdir().unwrap();
        let cap = t.path().join("cap");
        let ws = t.path().join("ws");
        capture(&cap);
        let o = DenseWorkspaceOptions {
            grid_step: 3,
            ..Default::default()
        };
        let rep = write_dense_workspace(&cap, &ws, &o).unwrap();
        assert_eq!(rep.images, 6);
        let r = read_rendering(&cap).unwrap();
        // The model read back (validated: tracks and keypoints agree).
        let (m, _) = read_model(&ws.join("sparse")).unwrap();
        assert_eq!(m.cameras.len(), 1);
        assert_eq!(m.cameras, r.model.cameras);
        assert_eq!(m.cameras[&1].model, CameraModel::Pinhole);
        let cj: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cap.join("cameras.json")).unwrap())
                .unwrap();
        for (k, j) in cj["images"].as_array().unwrap().iter().enumerate() {
            let im = &m.images[&(k as u32 + 1)];
            assert_eq!(im.name, j["name"].as_str().unwrap());
            for i in 0..4 {
                assert_eq!(im.cam_from_world.q[i], j["qvec_wxyz"][i].as_f64().unwrap());
            }
            for i in 0..3 {
                assert_eq!(im.cam_from_world.t[i], j["tvec"][i].as_f64().unwrap());
                let c = im.cam_from_world.center();
                assert!((c[i] - j["center"][i].as_f64().unwrap()).abs() < 1e-9);
            }
        }
        // Points: seen by ≥ 2 views, each keypoint is the projection of the
        // point, at a pixel whose true depth is the point's depth.
        assert_eq!(rep.points, m.points3d.len());
        assert!(rep.points > 50, "{} points", rep.points);
        let cam = &m.cameras[&1];
        let (fx, fy, cx, cy) = (cam.params[0], cam.params[1], cam.params[2], cam.params[3]);
        let mut multi = 0;
        for p in m.points3d.values() {
            assert!(p.track.len() >= 2);
            multi += usize::from(p.track.len() >= 3);
            let x = Point3::from(p.xyz);
            for te in &p.track {
                let im = &m.images[&te.image_id];
                let c = im.cam_from_world.apply(&x);
                let kp = im.points2d[te.point2d_idx as usize].xy;
                assert!((fx * c.x / c.z + cx - kp[0]).abs() < 1e-6);
                assert!((fy * c.y / c.z + cy - kp[1]).abs() < 1e-6);
                let d =
                    r.views[te.image_id as usize - 1].depth[kp[1] as usize * 48 + kp[0] as usize];
                assert!((f64::from(d) - c.z).abs() <= 0.01 * c.z, "{d} vs {}", c.z);
            }
        }
        assert!(multi > 0, "no point seen by three views");
        // Maps: depth as it is, normals from interleaved to planar.
        for v in &r.views {
            let d = read_array(&ws.join(format!("stereo/depth_maps/{}.geometric.bin", v.name)))
                .unwrap();
            assert_eq!((d.width, d.height, d.channels), (48, 36, 1));
            assert_eq!(d.data, v.depth);
            let n = read_array(&ws.join(format!("stereo/normal_maps/{}.geometric.bin", v.name)))
                .unwrap();
            assert_eq!((n.width, n.height, n.channels), (48, 36, 3));
            for (row, col) in [(0, 0), (17, 23), (35, 47), (20, 5)] {
                for ch in 0..3 {
                    assert_eq!(
                        n.get(row, col, ch),
                        Some(v.normal[(row * 48 + col) * 3 + ch])
                    );
                }
            }
            assert!(v.depth.iter().any(|z| *z > 0.0));
            assert_eq!(
                std::fs::read(ws.join("images").join(&v.name)).unwrap(),
                std::fs::read(&v.image).unwrap()
            );
        }
        let fusion = std::fs::read_to_string(ws.join("stereo/fusion.cfg")).unwrap();
        assert_eq!(
            fusion.lines().collect::<Vec<_>>(),
            r.views.iter().map(|v| v.name.as_str()).collect::<Vec<_>>()
        );
        let pm = std::fs::read_to_string(ws.join("stereo/patch-match.cfg")).unwrap();
        assert_eq!(pm.lines().count(), 12);
        assert!(ws.join("stereo/consistency_graphs").is_dir());
        // Denser grid → more points.
        let ws2 = t.path().join("ws2");
        let rep2 = write_dense_workspace(&cap, &ws2, &DenseWorkspaceOptions::default()).unwrap();
        assert!(rep2.points < rep.points);
    }

    #[test]
    fn bad_captures_and_options_are_refused() {
        let t = tempfile::tempdir().unwrap();
        let cap = t.path().join("cap");
        capture(&cap);
        let ws = t.path().join("ws");
        for o in [
            DenseWorkspaceOptions {
                grid_step: 0,
                ..Default::default()
            },
            DenseWorkspaceOptions {
                depth_tolerance: f64::NAN,
                ..Default::default()
            },
            DenseWorkspaceOptions {
                min_track: 1,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                write_dense_workspace(&cap, &ws, &o),
                Err(Error::InvalidOption { .. })
            ));
        }
        // A truncated depth map names the file.
        let d = cap.join("depth/0002.bin");
        let b = std::fs::read(&d).unwrap();
        std::fs::write(&d, &b[..b.len() - 4]).unwrap();
        let e = write_dense_workspace(&cap, &ws, &Default::default()).unwrap_err();
        assert!(e.to_string().contains("0002.bin"), "{e}");
        // Not a rendering.
        std::fs::write(
            cap.join("cameras.json"),
            "{\"format\": \"x\", \"images\": []}",
        )
        .unwrap();
        let e = read_rendering(&cap).unwrap_err();
        assert!(e.to_string().contains("cameras.json"), "{e}");
        std::fs::remove_file(cap.join("cameras.json")).unwrap();
        assert!(read_rendering(&cap).is_err());
        assert!(!ws.join("sparse").exists());
    }
}
