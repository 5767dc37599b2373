//! The sparse model: cameras, images, 3D points, and COLMAP 4.x rigs and
//! frames, with the ids and types COLMAP uses on disk.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Matrix3, Point3, Quaternion, UnitQuaternion, Vector3};
use plantscan_core::{Error, FormatProblem, Result};

/// A COLMAP camera model (`CameraModelId` in `colmap/sensor/models`).
///
/// Ids 0–10 exist in COLMAP 3.8; 11 (`RAD_TAN_THIN_PRISM_FISHEYE`) came in
/// 3.10, 12–16 in 3.11–4.x, 17–19 in COLMAP's main branch. Every one is
/// read and written; only the parameter count matters here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum CameraModel {
    /// `f, cx, cy`
    SimplePinhole,
    /// `fx, fy, cx, cy`
    Pinhole,
    /// `f, cx, cy, k`
    SimpleRadial,
    /// `f, cx, cy, k1, k2`
    Radial,
    /// `fx, fy, cx, cy, k1, k2, p1, p2`
    OpenCv,
    /// `fx, fy, cx, cy, k1, k2, k3, k4`
    OpenCvFisheye,
    /// `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6`
    FullOpenCv,
    /// `fx, fy, cx, cy, omega`
    Fov,
    /// `f, cx, cy, k`
    SimpleRadialFisheye,
    /// `f, cx, cy, k1, k2`
    RadialFisheye,
    /// `fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1`
    ThinPrismFisheye,
    /// `fx, fy, cx, cy, k0, k1, k2, k3, k4, k5, p0, p1, s0, s1, s2, s3`
    RadTanThinPrismFisheye,
    /// `f, cx, cy, k`
    SimpleDivision,
    /// `fx, fy, cx, cy, k`
    Division,
    /// `f, cx, cy`
    SimpleFisheye,
    /// `fx, fy, cx, cy`
    Fisheye,
    /// `fx, fy, cx, cy, alpha, beta`
    Eucm,
    /// `w, h`
    Equirectangular,
    /// `fx, fy, cx, cy, s`
    SkewedPinhole,
    /// `f, cx, cy, k1, k2, k3, p1, p2`
    BrownConrady,
}

/// `(model, id, name, number of parameters)` for every model.
pub const CAMERA_MODELS: [(CameraModel, i32, &str, usize); 20] = [
    (CameraModel::SimplePinhole, 0, "SIMPLE_PINHOLE", 3),
    (CameraModel::Pinhole, 1, "PINHOLE", 4),
    (CameraModel::SimpleRadial, 2, "SIMPLE_RADIAL", 4),
    (CameraModel::Radial, 3, "RADIAL", 5),
    (CameraModel::OpenCv, 4, "OPENCV", 8),
    (CameraModel::OpenCvFisheye, 5, "OPENCV_FISHEYE", 8),
    (CameraModel::FullOpenCv, 6, "FULL_OPENCV", 12),
    (CameraModel::Fov, 7, "FOV", 5),
    (
        CameraModel::SimpleRadialFisheye,
        8,
        "SIMPLE_RADIAL_FISHEYE",
        4,
    ),
    (CameraModel::RadialFisheye, 9, "RADIAL_FISHEYE", 5),
    (CameraModel::ThinPrismFisheye, 10, "THIN_PRISM_FISHEYE", 12),
    (
        CameraModel::RadTanThinPrismFisheye,
        11,
        "RAD_TAN_THIN_PRISM_FISHEYE",
        16,
    ),
    (CameraModel::SimpleDivision, 12, "SIMPLE_DIVISION", 4),
    (CameraModel::Division, 13, "DIVISION", 5),
    (CameraModel::SimpleFisheye, 14, "SIMPLE_FISHEYE", 3),
    (CameraModel::Fisheye, 15, "FISHEYE", 4),
    (CameraModel::Eucm, 16, "EUCM", 6),
    (CameraModel::Equirectangular, 17, "EQUIRECTANGULAR", 2),
    (CameraModel::SkewedPinhole, 18, "SKEWED_PINHOLE", 5),
    (CameraModel::BrownConrady, 19, "BROWN_CONRADY", 8),
];

impl CameraModel {
    fn entry(self) -> &'static (CameraModel, i32, &'static str, usize) {
        // The table is in id order and complete.
        &CAMERA_MODELS[self as usize]
    }
    /// The model with COLMAP id `id`.
    pub fn from_id(id: i32) -> Option<CameraModel> {
        usize::try_from(id)
            .ok()
            .and_then(|i| CAMERA_MODELS.get(i))
            .map(|e| e.0)
    }
    /// The model named `name` (`PINHOLE`, ...; exact spelling).
    pub fn from_name(name: &str) -> Option<CameraModel> {
        CAMERA_MODELS.iter().find(|e| e.2 == name).map(|e| e.0)
    }
    /// COLMAP's numeric id.
    pub fn id(self) -> i32 {
        self.entry().1
    }
    /// COLMAP's name.
    pub fn name(self) -> &'static str {
        self.entry().2
    }
    /// Number of parameters.
    pub fn num_params(self) -> usize {
        self.entry().3
    }
    /// True for the models COLMAP 3.8 knows (ids 0–10).
    pub fn in_colmap_3_8(self) -> bool {
        self.id() <= 10
    }
}

/// A camera (intrinsics).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Camera id (`camera_t`, u32).
    pub id: u32,
    /// Model.
    pub model: CameraModel,
    /// Image width in pixels.
    pub width: u64,
    /// Image height in pixels.
    pub height: u64,
    /// Parameters, exactly `model.num_params()` of them.
    pub params: Vec<f64>,
}

/// A rigid transform `x_to = R x_from + t`, rotation as a unit quaternion
/// stored `qw, qx, qy, qz` as COLMAP writes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid3 {
    /// Quaternion `[qw, qx, qy, qz]` (as stored; not renormalised).
    pub q: [f64; 4],
    /// Translation.
    pub t: [f64; 3],
}

impl Default for Rigid3 {
    fn default() -> Self {
        Rigid3 {
            q: [1.0, 0.0, 0.0, 0.0],
            t: [0.0; 3],
        }
    }
}

impl Rigid3 {
    /// From a rotation and translation.
    pub fn from_rotation_translation(r: &UnitQuaternion<f64>, t: &Vector3<f64>) -> Rigid3 {
        let q = r.quaternion();
        Rigid3 {
            q: [q.w, q.i, q.j, q.k],
            t: [t.x, t.y, t.z],
        }
    }
    /// The rotation (normalised).
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(Quaternion::new(self.q[0], self.q[1], self.q[2], self.q[3]))
    }
    /// The rotation matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.rotation().to_rotation_matrix().into_inner()
    }
    /// The translation.
    pub fn translation(&self) -> Vector3<f64> {
        Vector3::new(self.t[0], self.t[1], self.t[2])
    }
    /// For `cam_from_world`: the camera centre in world coordinates,
    /// `-Rᵀ t`.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(-(self.rotation().inverse() * self.translation()))
    }
    /// Applies the transform to a point.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        self.rotation() * p + self.translation()
    }
    /// True when all seven numbers are finite and the quaternion is not zero.
    pub fn is_valid(&self) -> bool {
        self.q.iter().chain(&self.t).all(|v| v.is_finite())
            && self.q.iter().map(|v| v * v).sum::<f64>() > 0.0
    }
}

/// A keypoint of an image and the 3D point it observes, if any.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point2D {
    /// Pixel coordinates (COLMAP convention: upper-left corner is (0, 0)).
    pub xy: [f64; 2],
    /// The 3D point id (`point3D_t`, u64); `None` = no 3D point (stored as
    /// `-1` in text, `u64::MAX` in binary).
    pub point3d_id: Option<u64>,
}

/// An image: pose, camera and keypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Image id (`image_t`, u32).
    pub id: u32,
    /// World-to-camera transform.
    pub cam_from_world: Rigid3,
    /// Camera id.
    pub camera_id: u32,
    /// File name relative to the image folder.
    pub name: String,
    /// Keypoints.
    pub points2d: Vec<Point2D>,
}

impl Image {
    /// Number of keypoints with a 3D point.
    pub fn num_points3d(&self) -> usize {
        self.points2d
            .iter()
            .filter(|p| p.point3d_id.is_some())
            .count()
    }
}

/// One observation of a 3D point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackElement {
    /// Image id.
    pub image_id: u32,
    /// Index of the keypoint in that image (`point2D_t`, u32).
    pub point2d_idx: u32,
}

/// A triangulated 3D point.
#[derive(Debug, Clone, PartialEq)]
pub struct Point3D {
    /// Position (model units).
    pub xyz: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
    /// Mean reprojection error in pixels (`-1` = unknown).
    pub error: f64,
    /// Observations.
    pub track: Vec<TrackElement>,
}

/// A sensor of a rig (`sensor_t`): type and id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct SensorId {
    /// Type as COLMAP numbers it: -1 invalid, 0 camera, 1 IMU.
    pub kind: i32,
    /// Sensor id (a camera id for cameras).
    pub id: u32,
}

/// The text spelling of a sensor type (`CAMERA`, `IMU`, `INVALID`).
pub fn sensor_type_name(kind: i32) -> Option<&'static str> {
    match kind {
        -1 => Some("INVALID"),
        0 => Some("CAMERA"),
        1 => Some("IMU"),
        _ => None,
    }
}

/// The sensor type of a text spelling (names or numbers).
pub fn sensor_type_from_name(s: &str) -> Option<i32> {
    match s {
        "INVALID" => Some(-1),
        "CAMERA" => Some(0),
        "IMU" => Some(1),
        _ => s.parse().ok().filter(|v| (-1..=1).contains(v)),
    }
}

/// A COLMAP 4.x rig: a reference sensor and others with optional poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Reference sensor (none for an empty rig).
    pub ref_sensor: Option<SensorId>,
    /// Other sensors and their `sensor_from_rig` poses, if known.
    pub sensors: Vec<(SensorId, Option<Rigid3>)>,
}

/// A COLMAP 4.x frame: one rig pose and the data captured at it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The rig.
    pub rig_id: u32,
    /// World-to-rig transform.
    pub rig_from_world: Rigid3,
    /// Data ids: sensor and data id (an image id for cameras).
    pub data_ids: Vec<(SensorId, u64)>,
}

/// A sparse reconstruction, keyed by COLMAP's ids.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reconstruction {
    /// Cameras by id.
    pub cameras: BTreeMap<u32, Camera>,
    /// Images by id.
    pub images: BTreeMap<u32, Image>,
    /// 3D points by id.
    pub points3d: BTreeMap<u64, Point3D>,
    /// COLMAP 4.x rigs by id (empty for 3.x models).
    pub rigs: BTreeMap<u32, Rig>,
    /// COLMAP 4.x frames by id (empty for 3.x models).
    pub frames: BTreeMap<u32, Frame>,
}

impl Reconstruction {
    /// Checks the cross references: every image's camera exists with the
    /// right parameter count, every keypoint's 3D point exists, every track
    /// element names an existing image and keypoint that points back, and
    /// frames name existing rigs. `dir` names the model in errors.
    pub fn validate(&self, dir: &Path) -> Result<()> {
        let bad = |file: &str, detail: String| {
            Error::format(dir.join(file), FormatProblem::BadValue, detail)
        };
        for c in self.cameras.values() {
            if c.params.len() != c.model.num_params() {
                return Err(bad(
                    "cameras",
                    format!(
                        "camera {}: {} has {} parameters, got {}",
                        c.id,
                        c.model.name(),
                        c.model.num_params(),
                        c.params.len()
                    ),
                ));
            }
        }
        for im in self.images.values() {
            if !self.cameras.contains_key(&im.camera_id) {
                return Err(bad(
                    "images",
                    format!(
                        "image {} ({}): unknown camera {}",
                        im.id, im.name, im.camera_id
                    ),
                ));
            }
            for (k, p) in im.points2d.iter().enumerate() {
                if let Some(pid) = p.point3d_id {
                    let Some(pt) = self.points3d.get(&pid) else {
                        return Err(bad(
                            "images",
                            format!(
                                "image {} ({}), keypoint {k}: unknown 3D point {pid}",
                                im.id, im.name
                            ),
                        ));
                    };
                    let back = pt
                        .track
                        .iter()
                        .any(|t| t.image_id == im.id && t.point2d_idx as usize == k);
                    if !back {
                        return Err(bad(
                            "points3D",
                            format!(
                                "3D point {pid}: track lacks image {} keypoint {k} that observes it",
                                im.id
                            ),
                        ));
                    }
                }
            }
        }
        for (pid, pt) in &self.points3d {
            for t in &pt.track {
                let Some(im) = self.images.get(&t.image_id) else {
                    return Err(bad(
                        "points3D",
                        format!("3D point {pid}: track names unknown image {}", t.image_id),
                    ));
                };
                match im.points2d.get(t.point2d_idx as usize) {
                    Some(p) if p.point3d_id == Some(*pid) => {}
                    Some(_) => {
                        return Err(bad(
                            "points3D",
                            format!(
                                "3D point {pid}: image {} keypoint {} does not point back to it",
                                t.image_id, t.point2d_idx
                            ),
                        ))
                    }
                    None => {
                        return Err(bad(
                            "points3D",
                            format!(
                                "3D point {pid}: image {} has {} keypoints, track names {}",
                                t.image_id,
                                im.points2d.len(),
                                t.point2d_idx
                            ),
                        ))
                    }
                }
            }
        }
        for (fid, f) in &self.frames {
            if !self.rigs.contains_key(&f.rig_id) {
                return Err(bad(
                    "frames",
                    format!("frame {fid}: unknown rig {}", f.rig_id),
                ));
            }
        }
        Ok(())
    }

    /// The camera centre of every image, by image id.
    pub fn camera_centers(&self) -> Vec<(u32, Point3<f64>)> {
        self.images
            .values()
            .map(|im| (im.id, im.cam_from_world.center()))
            .collect()
    }

    /// The image named `name`.
    pub fn image_by_name(&self, name: &str) -> Option<&Image> {
        self.images.values().find(|im| im.name == name)
    }

    /// The 3D points as a cloud with 8-bit colours, in id order.
    pub fn to_cloud(&self) -> plantscan_core::PointCloud {
        let mut c = plantscan_core::PointCloud::from_positions(
            self.points3d
                .values()
                .map(|p| Point3::new(p.xyz[0], p.xyz[1], p.xyz[2]))
                .collect(),
        );
        c.colors = Some(
            self.points3d
                .values()
                .map(|p| p.rgb.map(|v| f32::from(v) / 255.0))
                .collect(),
        );
        c.color_depth = plantscan_core::ColorDepth::U8;
        c
    }
}
