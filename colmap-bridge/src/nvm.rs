//! VisualSFM `.nvm` (NVM_V3) import.
//!
//! Layout: a `NVM_V3` line (optionally `NVM_V3 FixedK fx cx fy cy`), a
//! camera count, one line per camera `name focal qw qx qy qz cx cy cz r 0`
//! (the quaternion is the world-to-camera rotation R, `c` the camera
//! centre, `r` the radial distortion VisualSFM applies to measurements),
//! a point count, one line per point `x y z r g b n` followed by `n`
//! measurements `image_index feature_index x y` (pixels relative to the
//! image centre), then further models, ended by a `0` count. Only the first
//! model is read (more are reported). `NVM_V3_R9T` files (rotation
//! matrices) are refused as unsupported.

use std::path::Path;

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};
use plantscan_core::{Error, FormatProblem, Result};

use crate::model::{
    Camera, CameraModel, Image, Point2D, Point3D, Reconstruction, Rigid3, TrackElement,
};

/// A VisualSFM camera.
#[derive(Debug, Clone, PartialEq)]
pub struct NvmCamera {
    /// Image file name.
    pub name: String,
    /// Focal length in pixels.
    pub focal: f64,
    /// World-to-camera rotation `[qw, qx, qy, qz]`.
    pub q: [f64; 4],
    /// Camera centre.
    pub center: [f64; 3],
    /// Radial distortion (VisualSFM's, on measurements).
    pub radial: f64,
}

/// One measurement of a point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NvmMeasurement {
    /// Camera index (0-based, into [`NvmModel::cameras`]).
    pub image: u32,
    /// Feature index in that image.
    pub feature: u32,
    /// Position relative to the image centre, pixels.
    pub xy: [f64; 2],
}

/// A VisualSFM point.
#[derive(Debug, Clone, PartialEq)]
pub struct NvmPoint {
    /// Position.
    pub xyz: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
    /// Measurements.
    pub measurements: Vec<NvmMeasurement>,
}

/// The first model of an `.nvm` file.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NvmModel {
    /// Cameras.
    pub cameras: Vec<NvmCamera>,
    /// Points.
    pub points: Vec<NvmPoint>,
    /// True when the file holds further models (not read).
    pub more_models: bool,
}

struct Toks<'a> {
    it: std::iter::Peekable<std::iter::Enumerate<std::str::Lines<'a>>>,
    cur: std::str::SplitWhitespace<'a>,
    line: usize,
    path: &'a Path,
}

impl<'a> Toks<'a> {
    fn next(&mut self) -> Option<&'a str> {
        loop {
            if let Some(t) = self.cur.next() {
                return Some(t);
            }
            let (i, l) = self.it.next()?;
            self.line = i + 1;
            self.cur = l.split_whitespace();
        }
    }
    fn err(&self, p: FormatProblem, d: impl std::fmt::Display) -> Error {
        Error::format(self.path, p, format!("line {}: {d}", self.line))
    }
    fn tok(&mut self, what: &str) -> Result<&'a str> {
        self.next()
            .ok_or_else(|| self.err(FormatProblem::Truncated, format!("file ends before {what}")))
    }
    fn parse<T: std::str::FromStr>(&mut self, what: &str) -> Result<T> {
        let t = self.tok(what)?;
        t.parse().map_err(|_| {
            self.err(
                FormatProblem::BadValue,
                format!("{what} `{t}` is not valid"),
            )
        })
    }
}

/// Parses an `.nvm` file's text.
pub fn parse_nvm(text: &str, path: &Path) -> Result<NvmModel> {
    let mut lines = text.lines().enumerate().peekable();
    let Some((_, first)) = lines.next() else {
        return Err(Error::format(path, FormatProblem::Truncated, "empty file"));
    };
    let mut head = first.split_whitespace();
    match head.next() {
        Some("NVM_V3") => {}
        Some("NVM_V3_R9T") => {
            return Err(Error::format(
                path,
                FormatProblem::Unsupported,
                "NVM_V3_R9T (rotation-matrix cameras) is not supported; export NVM_V3",
            ))
        }
        _ => {
            return Err(Error::format(
                path,
                FormatProblem::NotThisFormat,
                "does not start with NVM_V3",
            ))
        }
    }
    let mut t = Toks {
        it: lines,
        cur: "".split_whitespace(),
        line: 1,
        path,
    };
    let bytes_left = text.len() as u64;
    let nc: u64 = t.parse("camera count")?;
    // A camera line has at least 11 fields of ≥ 1 character and a space.
    if nc > bytes_left / 22 {
        return Err(t.err(
            FormatProblem::TooLarge,
            format!("camera count {nc} is more than the file can hold"),
        ));
    }
    let mut m = NvmModel::default();
    for i in 0..nc {
        let name = t.tok("camera name")?.to_string();
        let focal = t.parse("focal length")?;
        let q = [
            t.parse("qw")?,
            t.parse("qx")?,
            t.parse("qy")?,
            t.parse("qz")?,
        ];
        let center = [t.parse("cx")?, t.parse("cy")?, t.parse("cz")?];
        let radial = t.parse("radial distortion")?;
        let zero: f64 = t.parse("camera line terminator 0")?;
        if zero != 0.0 {
            return Err(t.err(
                FormatProblem::BadValue,
                format!(
                    "camera {}: expected 0 at the end of the line, got {zero}",
                    i + 1
                ),
            ));
        }
        m.cameras.push(NvmCamera {
            name,
            focal,
            q,
            center,
            radial,
        });
    }
    let np: u64 = match t.next() {
        None => 0,
        Some(s) => s
            .parse()
            .map_err(|_| t.err(FormatProblem::BadValue, format!("point count `{s}`")))?,
    };
    if np > bytes_left / 14 {
        return Err(t.err(
            FormatProblem::TooLarge,
            format!("point count {np} is more than the file can hold"),
        ));
    }
    m.points.reserve(np as usize);
    for i in 0..np {
        let xyz = [t.parse("x")?, t.parse("y")?, t.parse("z")?];
        let rgb = [t.parse("r")?, t.parse("g")?, t.parse("b")?];
        let nm: u64 = t.parse("measurement count")?;
        if nm > bytes_left / 8 {
            return Err(t.err(
                FormatProblem::TooLarge,
                format!("point {}: measurement count {nm} is too large", i + 1),
            ));
        }
        let mut ms = Vec::with_capacity(nm as usize);
        for _ in 0..nm {
            let image: u32 = t.parse("image index")?;
            if image as usize >= m.cameras.len() {
                return Err(t.err(
                    FormatProblem::BadValue,
                    format!(
                        "point {}: image index {image}, but there are {} cameras",
                        i + 1,
                        m.cameras.len()
                    ),
                ));
            }
            ms.push(NvmMeasurement {
                image,
                feature: t.parse("feature index")?,
                xy: [t.parse("x")?, t.parse("y")?],
            });
        }
        m.points.push(NvmPoint {
            xyz,
            rgb,
            measurements: ms,
        });
    }
    // A further model starts with a non-zero camera count.
    if let Some(s) = t.next() {
        m.more_models = s.parse::<u64>().is_ok_and(|n| n > 0);
    }
    Ok(m)
}

/// Reads an `.nvm` file.
pub fn read_nvm(path: &Path) -> Result<NvmModel> {
    let b = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let s = String::from_utf8_lossy(&b);
    parse_nvm(&s, path)
}

/// The number of points of the first model (reads the file).
pub fn point_count(path: &Path) -> Result<u64> {
    Ok(read_nvm(path)?.points.len() as u64)
}

impl NvmModel {
    /// As a COLMAP reconstruction: one `SIMPLE_RADIAL` camera per image
    /// with `k = −r·f²` (first-order inverse of VisualSFM's measurement
    /// distortion), the principal point at the centre of an image as large
    /// as the measurements span (the `.nvm` has no image sizes), image ids
    /// and camera ids = index + 1, point ids = index + 1.
    pub fn to_reconstruction(&self) -> Reconstruction {
        let mut rec = Reconstruction::default();
        let mut half = vec![[1.0f64, 1.0f64]; self.cameras.len()];
        for p in &self.points {
            for ms in &p.measurements {
                let h = &mut half[ms.image as usize];
                h[0] = h[0].max(ms.xy[0].abs().ceil());
                h[1] = h[1].max(ms.xy[1].abs().ceil());
            }
        }
        for (i, c) in self.cameras.iter().enumerate() {
            let id = i as u32 + 1;
            let (w, h) = ((2.0 * half[i][0]) as u64, (2.0 * half[i][1]) as u64);
            rec.cameras.insert(
                id,
                Camera {
                    id,
                    model: CameraModel::SimpleRadial,
                    width: w,
                    height: h,
                    params: vec![
                        c.focal,
                        w as f64 / 2.0,
                        h as f64 / 2.0,
                        -c.radial * c.focal * c.focal,
                    ],
                },
            );
            let r =
                UnitQuaternion::from_quaternion(Quaternion::new(c.q[0], c.q[1], c.q[2], c.q[3]));
            let t = -(r * Vector3::from(c.center));
            rec.images.insert(
                id,
                Image {
                    id,
                    cam_from_world: Rigid3::from_rotation_translation(&r, &t),
                    camera_id: id,
                    name: c.name.clone(),
                    points2d: Vec::new(),
                },
            );
        }
        for (k, p) in self.points.iter().enumerate() {
            let pid = k as u64 + 1;
            let mut track = Vec::with_capacity(p.measurements.len());
            for ms in &p.measurements {
                let id = ms.image + 1;
                let (Some(im), Some(cam)) = (rec.images.get_mut(&id), rec.cameras.get(&id)) else {
                    continue;
                };
                if track.iter().any(|t: &TrackElement| t.image_id == id) {
                    continue; // a point seen twice in one image: keep the first
                }
                track.push(TrackElement {
                    image_id: id,
                    point2d_idx: im.points2d.len() as u32,
                });
                im.points2d.push(Point2D {
                    xy: [ms.xy[0] + cam.params[1], ms.xy[1] + cam.params[2]],
                    point3d_id: Some(pid),
                });
            }
            rec.points3d.insert(
                pid,
                Point3D {
                    xyz: p.xyz,
                    rgb: p.rgb,
                    error: -1.0,
                    track,
                },
            );
        }
        rec
    }

    /// Camera centres.
    pub fn centers(&self) -> Vec<Point3<f64>> {
        self.cameras
            .iter()
            .map(|c| Point3::from(c.center))
            .collect()
    }
}
