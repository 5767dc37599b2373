//! Rendering a synthetic plant as a photographic capture: textured images
//! from camera rings around the plant, with the exact pinhole cameras and
//! the true depth and normal map of every view (the input of a real
//! structure-from-motion run, and its ground truth).
//!
//! The scene is the very one [`super::generate`] samples (same options, same
//! seed → same stem, blades, petioles, ground and pot), tessellated finely
//! from the exact parametric surfaces (see `mesh`), plus an optional
//! patterned backdrop mat below the ground. A software z-buffer rasteriser
//! (`raster`) renders each view with `supersample²` samples per pixel;
//! colours are procedural textures (`texture`: leaf venation, areoles,
//! mottling and spots; soil speckle and pebbles; a printed pot; a patterned
//! mat) under Lambert shading from a fixed sun, so the same surface point
//! has the same colour in every view.
//!
//! # Frames and conventions
//! * World frame = the plant's **output frame** (after
//!   [`super::SynthOptions::transform`]; centimetres, z up, when there is
//!   none), the frame of `plant.ply` and `truth.ply`.
//! * Cameras follow COLMAP: `x_cam = R·x_world + t`, camera x right, y down,
//!   z forward (the optical axis); pixel `(u, v) = (fx·x/z + cx, fy·y/z +
//!   cy)` with the image's top-left corner at `(0, 0)`, so the centre of
//!   pixel `(col, row)` is `(col + 0.5, row + 0.5)`. Intrinsics are an ideal
//!   pinhole (COLMAP `PINHOLE`), no distortion.
//! * Depth = camera-frame `z` of the surface seen through the pixel centre,
//!   in world (model) units; 0 where no surface. Normal = unit surface
//!   normal in the camera frame, oriented towards the camera; 0 where no
//!   surface. Both are taken at the pixel centre (the central sample; the
//!   supersampling factor is odd), colours are the mean over all samples.
//!
//! File layout written by [`write_rendering`]: `docs/render.md`.

mod mesh;
mod raster;
mod texture;

#[cfg(test)]
mod tests;

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::io::write_atomic;

use super::{mix, scene, scene_parts, Similarity, SynthOptions};
use mesh::Mesh;
use raster::{PinholeCm, NO_TRI};

/// What kind of surface a pixel sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SurfaceKind {
    /// Stem, apex cap or petiole (organ 1 in the truth cloud).
    Stem,
    /// Leaf blade with its id (1-based, as in the truth).
    Leaf(u32),
    /// The ground square.
    Ground,
    /// The pot's walls and rim.
    Pot,
    /// The soil in the pot.
    PotSoil,
    /// The backdrop mat (not part of the truth cloud).
    Backdrop,
}

impl SurfaceKind {
    /// The organ label of the truth cloud ([`super::ORGAN_STEM`], ...), or
    /// `None` for the backdrop, which the truth cloud does not contain.
    pub fn organ(&self) -> Option<u8> {
        match self {
            SurfaceKind::Stem => Some(super::ORGAN_STEM),
            SurfaceKind::Leaf(_) => Some(super::ORGAN_LEAF),
            SurfaceKind::Ground | SurfaceKind::Pot | SurfaceKind::PotSoil => {
                Some(super::ORGAN_BACKGROUND)
            }
            SurfaceKind::Backdrop => None,
        }
    }
}

/// Options of the renderer. Start from [`RenderOptions::default`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RenderOptions {
    /// Total number of images (1..=10000), shared out over the rings
    /// (the first `images % rings` rings get one more).
    pub images: usize,
    /// Number of camera rings (1..=32).
    pub rings: usize,
    /// Image width in pixels (16..=8192).
    pub width: usize,
    /// Image height in pixels (16..=8192).
    pub height: usize,
    /// Horizontal field of view, degrees (10..=120).
    pub fov_deg: f64,
    /// Samples per pixel along each axis (odd, 1..=7) for anti-aliasing.
    pub supersample: usize,
    /// Camera elevation above the horizontal of the lowest and highest
    /// ring, degrees (each in `[-30, 89]`).
    pub elevation_deg: (f64, f64),
    /// Camera distance of the lowest and highest ring as multiples of the
    /// distance at which the plant's bounding sphere just fills the
    /// shorter image side (each in `[0.5, 10]`).
    pub distance: (f64, f64),
    /// Draw the patterned backdrop mat below the ground.
    pub backdrop: bool,
    /// Procedural textures (false: plain base colours, for comparison).
    pub texture: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            images: 36,
            rings: 3,
            width: 640,
            height: 480,
            fov_deg: 50.0,
            supersample: 3,
            elevation_deg: (20.0, 55.0),
            distance: (0.8, 1.05),
            backdrop: true,
            texture: true,
        }
    }
}

impl RenderOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if !(1..=10_000).contains(&self.images) {
            return Err(Error::option(
                "images",
                format!("must be in 1..=10000, got {}", self.images),
            ));
        }
        if !(1..=32).contains(&self.rings) || self.rings > self.images {
            return Err(Error::option(
                "rings",
                format!(
                    "must be in 1..=32 and at most the number of images ({}), got {}",
                    self.images, self.rings
                ),
            ));
        }
        for (name, v) in [("width", self.width), ("height", self.height)] {
            if !(16..=8192).contains(&v) {
                return Err(Error::option(
                    name,
                    format!("must be in 16..=8192 pixels, got {v}"),
                ));
            }
        }
        if !(self.fov_deg.is_finite() && (10.0..=120.0).contains(&self.fov_deg)) {
            return Err(Error::option(
                "fov_deg",
                format!("must be in [10, 120] degrees, got {}", self.fov_deg),
            ));
        }
        if !(1..=7).contains(&self.supersample) || self.supersample % 2 == 0 {
            return Err(Error::option(
                "supersample",
                format!("must be odd, in 1..=7, got {}", self.supersample),
            ));
        }
        let (e0, e1) = self.elevation_deg;
        for e in [e0, e1] {
            if !(e.is_finite() && (-30.0..=89.0).contains(&e)) {
                return Err(Error::option(
                    "elevation_deg",
                    format!("must be in [-30, 89] degrees, got {e}"),
                ));
            }
        }
        let (d0, d1) = self.distance;
        for d in [d0, d1] {
            if !(d.is_finite() && (0.5..=10.0).contains(&d)) {
                return Err(Error::option(
                    "distance",
                    format!("must be in [0.5, 10] (multiples of the fitting distance), got {d}"),
                ));
            }
        }
        Ok(())
    }
}

/// One camera: pinhole intrinsics and pose in the world (output) frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Image file name (`0000.png`, ...).
    pub name: String,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Focal length in pixels, x.
    pub fx: f64,
    /// Focal length in pixels, y.
    pub fy: f64,
    /// Principal point x, pixels (image left edge = 0).
    pub cx: f64,
    /// Principal point y, pixels (image top edge = 0).
    pub cy: f64,
    /// Rotation of `cam_from_world` (`x_cam = R·x_world + t`).
    pub rotation: Matrix3<f64>,
    /// Translation of `cam_from_world`, world units.
    pub translation: Vector3<f64>,
    /// Ring index (0 = lowest).
    pub ring: usize,
    /// Azimuth of the camera around the plant, degrees (plant frame).
    pub azimuth_deg: f64,
    /// Elevation of the camera above the target, degrees (plant frame).
    pub elevation_deg: f64,
}

impl Camera {
    /// `cam_from_world` rotation as a unit quaternion `[w, x, y, z]` with
    /// `w ≥ 0` (COLMAP's `QW QX QY QZ`).
    pub fn quaternion_wxyz(&self) -> [f64; 4] {
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation));
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        [s * q.w, s * q.i, s * q.j, s * q.k]
    }

    /// Camera centre in the world frame, `−Rᵀ·t`.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.transpose() * self.translation))
    }

    /// Camera-frame coordinates of a world point.
    pub fn to_camera(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rotation * p.coords + self.translation
    }

    /// Pixel coordinates `(u, v)` and depth `z` of a world point, `None`
    /// behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64, f64)> {
        let c = self.to_camera(p);
        (c.z > 0.0).then(|| {
            (
                self.fx * c.x / c.z + self.cx,
                self.fy * c.y / c.z + self.cy,
                c.z,
            )
        })
    }

    /// The world point at depth `z` (camera-frame z) through pixel
    /// coordinates `(u, v)`.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let c = Vector3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z);
        Point3::from(self.rotation.transpose() * (c - self.translation))
    }
}

/// One rendered view. Buffers are row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// 8-bit sRGB colour, 3 bytes per pixel.
    pub rgb: Vec<u8>,
    /// Camera-frame z of the surface at the pixel centre, world units; 0 =
    /// no surface.
    pub depth: Vec<f32>,
    /// Unit camera-frame normal (x, y, z per pixel) facing the camera; 0 =
    /// no surface.
    pub normal: Vec<f32>,
    /// Surface seen at the pixel centre: index into
    /// [`Renderer::surfaces`] plus one; 0 = nothing (sky).
    pub surface: Vec<u16>,
}

/// A prepared scene and its cameras; renders views on demand.
#[derive(Debug, Clone)]
pub struct Renderer {
    opts: RenderOptions,
    mesh: Mesh,
    cams_cm: Vec<PinholeCm>,
    cameras: Vec<Camera>,
    sim: Similarity,
    target: Point3<f64>,
    radius: f64,
}

/// Direction towards the sun (plant frame).
fn sun() -> Vector3<f64> {
    Vector3::new(0.35, 0.25, 1.0).normalize()
}

const SKY: [f64; 3] = [0.80, 0.82, 0.86];

fn srgb8(x: f64) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The `cam_from_world` rotation of a camera at `c` looking at `target`
/// with world z up on the image's upward direction.
fn look_at(c: &Point3<f64>, target: &Point3<f64>) -> Matrix3<f64> {
    let f = (target - c).normalize();
    let mut right = f.cross(&Vector3::z());
    if right.norm() < 1e-9 {
        right = Vector3::x();
    }
    let right = right.normalize();
    let down = f.cross(&right);
    Matrix3::from_rows(&[right.transpose(), down.transpose(), f.transpose()])
}

impl Renderer {
    /// Builds the scene of `plant` (the options given to
    /// [`super::generate`]) and the camera rings.
    pub fn new(plant: &SynthOptions, opts: &RenderOptions) -> Result<Renderer> {
        plant.validate()?;
        opts.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(mix(plant.seed, 1));
        let model = scene::build(plant, &mut rng);
        let footprint = model.footprint_radius();
        let petioles = model.petiole_tubes();
        let (parts, ground_half, _) =
            scene_parts(plant, &model, &petioles, None, footprint, &mut rng);
        let mesh = mesh::build(
            &parts,
            &model,
            ground_half,
            opts.backdrop,
            mix(plant.seed, 0x7e4d),
        );

        // The plant's bounding sphere (stem, blades, pot).
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        for (t, &p) in mesh.tris.iter().zip(&mesh.tri_part) {
            if matches!(
                mesh.parts[p as usize].kind,
                SurfaceKind::Stem | SurfaceKind::Leaf(_) | SurfaceKind::Pot
            ) {
                for &v in t {
                    let q = &mesh.pos[v as usize];
                    lo = lo.inf(q);
                    hi = hi.sup(q);
                }
            }
        }
        if !(lo.x.is_finite() && hi.x.is_finite()) {
            return Err(Error::option("plant", "the scene has no plant surface"));
        }
        let target = Point3::from((lo.coords + hi.coords) * 0.5);
        let radius = ((hi - lo).norm() * 0.5).max(1.0);

        let (w, h) = (opts.width as f64, opts.height as f64);
        let fx = 0.5 * w / (0.5 * opts.fov_deg.to_radians()).tan();
        let half_min = (0.5 * w.min(h) / fx).atan();
        let fit = radius / half_min.sin();
        let sim = plant.transform.unwrap_or_default();
        let rs = Matrix3::from_fn(|i, j| sim.rotation[i][j]);
        let ts = Vector3::from(sim.translation);
        let mut cams_cm = Vec::with_capacity(opts.images);
        let mut cameras = Vec::with_capacity(opts.images);
        let k = opts.rings;
        for ring in 0..k {
            let n = opts.images / k + usize::from(ring < opts.images % k);
            let x = if k == 1 {
                0.5
            } else {
                ring as f64 / (k - 1) as f64
            };
            let elev = opts.elevation_deg.0 + (opts.elevation_deg.1 - opts.elevation_deg.0) * x;
            let dist = fit * (opts.distance.0 + (opts.distance.1 - opts.distance.0) * x);
            let step = 360.0 / n as f64;
            for i in 0..n {
                let az = (i as f64 + 0.5 * ring as f64) * step;
                let (ar, er) = (az.to_radians(), elev.to_radians());
                let c = target
                    + Vector3::new(er.cos() * ar.cos(), er.cos() * ar.sin(), er.sin()) * dist;
                let r = look_at(&c, &target);
                let t = -(r * c.coords);
                let cam = PinholeCm {
                    r,
                    t,
                    fx,
                    fy: fx,
                    cx: 0.5 * w,
                    cy: 0.5 * h,
                    width: opts.width,
                    height: opts.height,
                };
                // World (output) frame: x_out = s·Rs·x + ts, camera
                // coordinates scaled by s.
                let r_out = r * rs.transpose();
                let t_out = t * sim.scale - r_out * ts;
                cameras.push(Camera {
                    name: format!("{:04}.png", cameras.len()),
                    width: opts.width,
                    height: opts.height,
                    fx,
                    fy: fx,
                    cx: 0.5 * w,
                    cy: 0.5 * h,
                    rotation: r_out,
                    translation: t_out,
                    ring,
                    azimuth_deg: az,
                    elevation_deg: elev,
                });
                cams_cm.push(cam);
            }
        }
        Ok(Renderer {
            opts: opts.clone(),
            mesh,
            cams_cm,
            cameras,
            sim,
            target,
            radius,
        })
    }

    /// The cameras, in image order.
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// The options.
    pub fn options(&self) -> &RenderOptions {
        &self.opts
    }

    /// The kinds of the scene's surfaces ([`View::surface`] − 1 indexes it).
    pub fn surfaces(&self) -> Vec<SurfaceKind> {
        self.mesh.parts.iter().map(|p| p.kind).collect()
    }

    /// Number of triangles of the scene mesh.
    pub fn triangles(&self) -> usize {
        self.mesh.triangles()
    }

    /// The point the cameras look at and the radius of the plant's bounding
    /// sphere, plant frame (cm).
    pub fn target(&self) -> (Point3<f64>, f64) {
        (self.target, self.radius)
    }

    /// Renders view `i` (`i < cameras().len()`).
    pub fn render_view(&self, i: usize) -> Result<View> {
        let cam = self.cams_cm.get(i).ok_or_else(|| {
            Error::option(
                "view",
                format!("no view {i}: there are {}", self.cams_cm.len()),
            )
        })?;
        let ss = self.opts.supersample;
        let samples = raster::rasterise(&self.mesh, cam, ss);
        let (w, h) = (cam.width, cam.height);
        let centre = cam.r.transpose() * (-cam.t);
        let light = sun();
        let mesh = &self.mesh;
        let texture = self.opts.texture;
        let scale = self.sim.scale;
        let mut view = View {
            width: w,
            height: h,
            rgb: vec![0; w * h * 3],
            depth: vec![0.0; w * h],
            normal: vec![0.0; w * h * 3],
            surface: vec![0; w * h],
        };
        let mid = ss / 2;
        view.rgb
            .par_chunks_mut(w * 3)
            .zip(view.depth.par_chunks_mut(w))
            .zip(view.normal.par_chunks_mut(w * 3))
            .zip(view.surface.par_chunks_mut(w))
            .enumerate()
            .for_each(|(row, (((rgb, depth), normal), surface))| {
                for col in 0..w {
                    let mut acc = [0.0f64; 3];
                    for sj in 0..ss {
                        for si in 0..ss {
                            let idx = (row * ss + sj) * samples.w + col * ss + si;
                            let t = samples.tri[idx];
                            if t == NO_TRI {
                                for (a, s) in acc.iter_mut().zip(SKY) {
                                    *a += s;
                                }
                                continue;
                            }
                            let tri = mesh.tris[t as usize];
                            let [b1, b2] = samples.bary[idx];
                            let wts = [1.0 - b1 as f64 - b2 as f64, b1 as f64, b2 as f64];
                            let mut p = Vector3::zeros();
                            let mut n = Vector3::zeros();
                            let mut tx = [0.0f64; 2];
                            for (&v, &wt) in tri.iter().zip(&wts) {
                                let v = v as usize;
                                p += mesh.pos[v].coords * wt;
                                n += mesh.nrm[v].cast::<f64>() * wt;
                                tx[0] += mesh.tex[v][0] as f64 * wt;
                                tx[1] += mesh.tex[v][1] as f64 * wt;
                            }
                            let mut n = n.try_normalize(1e-12).unwrap_or_else(Vector3::z);
                            if n.dot(&(p - centre)) > 0.0 {
                                n = -n;
                            }
                            let part = &mesh.parts[mesh.tri_part[t as usize] as usize];
                            let albedo = if texture {
                                part.material.albedo(tx[0], tx[1], part.seed)
                            } else {
                                part.material.base()
                            };
                            let shade = 0.38 + 0.62 * n.dot(&light).max(0.0);
                            for (a, c) in acc.iter_mut().zip(albedo) {
                                *a += c * shade;
                            }
                            if si == mid && sj == mid {
                                depth[col] = (samples.depth[idx] as f64 * scale) as f32;
                                let nc = cam.r * n;
                                normal[3 * col] = nc.x as f32;
                                normal[3 * col + 1] = nc.y as f32;
                                normal[3 * col + 2] = nc.z as f32;
                                surface[col] = mesh.tri_part[t as usize] + 1;
                            }
                        }
                    }
                    let k = 1.0 / (ss * ss) as f64;
                    for (o, a) in rgb[3 * col..3 * col + 3].iter_mut().zip(acc) {
                        *o = srgb8(a * k);
                    }
                }
            });
        Ok(view)
    }
}

/// What [`write_rendering`] wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RenderReport {
    /// Number of views written.
    pub images: usize,
    /// Triangles in the scene mesh.
    pub triangles: usize,
    /// Wall-clock seconds spent rendering and writing.
    pub seconds: f64,
}

fn write_f32(path: &Path, data: &[f32]) -> Result<()> {
    write_atomic(path, &[], |w: &mut dyn Write| {
        let mut buf = Vec::with_capacity(data.len() * 4);
        for x in data {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        w.write_all(&buf)
    })
}

fn write_png(path: &Path, v: &View) -> Result<()> {
    use image::ImageEncoder;
    write_atomic(path, &[], |w: &mut dyn Write| {
        image::codecs::png::PngEncoder::new(w)
            .write_image(
                &v.rgb,
                v.width as u32,
                v.height as u32,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(std::io::Error::other)
    })
}

/// The `cameras.json` document (format in `docs/render.md`).
pub fn cameras_json(r: &Renderer) -> serde_json::Value {
    let sim = &r.sim;
    let images: Vec<serde_json::Value> = r
        .cameras
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let stem = c.name.trim_end_matches(".png");
            let rot: Vec<[f64; 3]> = (0..3)
                .map(|k| [c.rotation[(k, 0)], c.rotation[(k, 1)], c.rotation[(k, 2)]])
                .collect();
            serde_json::json!({
                "id": i + 1,
                "name": c.name,
                "image": format!("images/{}", c.name),
                "depth": format!("depth/{stem}.bin"),
                "normal": format!("normal/{stem}.bin"),
                "width": c.width,
                "height": c.height,
                "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                "qvec_wxyz": c.quaternion_wxyz(),
                "tvec": [c.translation.x, c.translation.y, c.translation.z],
                "rotation": rot,
                "center": c.center().coords.as_slice(),
                "ring": c.ring,
                "azimuth_deg": c.azimuth_deg,
                "elevation_deg": c.elevation_deg,
            })
        })
        .collect();
    serde_json::json!({
        "format": "plantscan-render",
        "version": 1,
        "model": "PINHOLE",
        "convention": "x_cam = R x_world + t (COLMAP cam_from_world); camera x right, y down, z forward; pixel (u, v) = (fx x/z + cx, fy y/z + cy), top-left image corner at (0, 0), pixel centres at +0.5",
        "world": "plant output frame (plant.ply / truth.ply); model units = scale x cm",
        "world_from_plant_cm": sim,
        "depth_format": "float32 little-endian, row-major height x width, camera-frame z at the pixel centre in world units, 0 = no surface",
        "normal_format": "float32 little-endian, row-major height x width x 3 (nx ny nz interleaved), unit normal in the camera frame facing the camera, 0 0 0 = no surface",
        "options": r.opts,
        "images": images,
    })
}

/// Renders every view and writes `dir/images/NNNN.png`, `dir/depth/NNNN.bin`,
/// `dir/normal/NNNN.bin` (in parallel over views) and then
/// `dir/cameras.json`. Creates the folders; each file is written atomically.
pub fn write_rendering(dir: &Path, r: &Renderer) -> Result<RenderReport> {
    let start = std::time::Instant::now();
    let sub: Vec<PathBuf> = ["images", "depth", "normal"]
        .iter()
        .map(|s| dir.join(s))
        .collect();
    for d in &sub {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    (0..r.cameras.len()).into_par_iter().try_for_each(|i| {
        let v = r.render_view(i)?;
        let name = &r.cameras[i].name;
        let stem = name.trim_end_matches(".png");
        write_png(&sub[0].join(name), &v)?;
        write_f32(&sub[1].join(format!("{stem}.bin")), &v.depth)?;
        write_f32(&sub[2].join(format!("{stem}.bin")), &v.normal)
    })?;
    let json = serde_json::to_string_pretty(&cameras_json(r))
        .map_err(|e| Error::option("cameras", e.to_string()))?;
    write_atomic(&dir.join("cameras.json"), &[], |w: &mut dyn Write| {
        w.write_all(json.as_bytes())?;
        w.write_all(b"\n")
    })?;
    Ok(RenderReport {
        images: r.cameras.len(),
        triangles: r.triangles(),
        seconds: start.elapsed().as_secs_f64(),
    })
}
