//! The frame of an SfM reconstruction: which way is up, and how large a
//! model unit is.
//!
//! **Up from the cameras.** A plant capture circles the plant with cameras
//! held roughly level, above the ground, looking at it. Two estimates:
//! the normal of the plane through the camera centres (a ring, or rings at
//! a few heights, is flat), and the mean of the cameras' "up" image axis
//! (−y of the camera, COLMAP's image y points down) in world coordinates,
//! whose sideways parts cancel around a ring. The plane normal is used,
//! turned toward the image-axis estimate, when the two agree within
//! [`AGREE_DEG`]; otherwise the image-axis estimate is used and the
//! disagreement reported. With fewer than three cameras, or cameras on a
//! line, only the image axes count. The result is cross-checked with the
//! ground plane of the cloud ([`ground_check`]).
//!
//! **Scale.** SfM's scale is arbitrary. It comes from `--scale`, or from a
//! known distance between two 3D points or two camera centres
//! ([`KnownDistance`]); [`ScaleInfo::source`] says which.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use plantscan_core::clean::{detect_ground, GroundOptions};
use plantscan_core::spatial::SpatialIndex;
use plantscan_core::{Error, Result};

use crate::model::Reconstruction;

/// Largest angle between the camera-plane normal and the image-axis
/// estimate for the plane normal to be used.
pub const AGREE_DEG: f64 = 30.0;

/// The up axis estimated from the cameras.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CameraUp {
    /// Unit up vector in model coordinates.
    pub up: [f64; 3],
    /// How it was obtained: `camera plane` or `camera image axes`.
    pub method: String,
    /// Cameras used.
    pub cameras: usize,
    /// Angle between the two estimates, degrees (`None` without a plane).
    pub estimates_angle_deg: Option<f64>,
    /// RMS distance of the centres from their plane over the RMS distance
    /// from their centroid (0 = perfectly flat ring).
    pub flatness: Option<f64>,
    /// Fraction of cameras whose image "up" axis points to the chosen side.
    pub agreement: f64,
    /// Notes.
    pub notes: Vec<String>,
}

impl CameraUp {
    /// The up vector.
    pub fn vector(&self) -> Vector3<f64> {
        Vector3::from(self.up)
    }
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b) / (a.norm() * b.norm()))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

/// Up from camera centres and their world-frame "image up" directions
/// (−y axis of each camera), see the [module docs](self).
pub fn up_from_cameras(centers: &[Point3<f64>], image_up: &[Vector3<f64>]) -> Result<CameraUp> {
    if centers.is_empty() || centers.len() != image_up.len() {
        return Err(Error::InvalidInput(format!(
            "up from cameras: {} centres and {} directions",
            centers.len(),
            image_up.len()
        )));
    }
    if centers.iter().any(|c| !c.iter().all(|v| v.is_finite()))
        || image_up.iter().any(|v| !v.iter().all(|x| x.is_finite()))
    {
        return Err(Error::InvalidInput(
            "up from cameras: non-finite pose".into(),
        ));
    }
    let n = centers.len();
    let axes: Vector3<f64> = image_up.iter().map(|v| v.normalize()).sum();
    let mut notes = Vec::new();
    let axes_dir = if axes.norm() > 1e-9 * n as f64 {
        Some(axes.normalize())
    } else {
        None
    };
    let mut plane = None;
    let mut flatness = None;
    if n >= 3 {
        let c: Vector3<f64> = centers.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
        let mut cov = Matrix3::zeros();
        for p in centers {
            let d = p.coords - c;
            cov += d * d.transpose();
        }
        cov /= n as f64;
        let eig = SymmetricEigen::new(cov);
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let (l1, l2, l3) = (
            eig.eigenvalues[idx[0]],
            eig.eigenvalues[idx[1]],
            eig.eigenvalues[idx[2]].max(0.0),
        );
        if l1 > 0.0 && l2 > 1e-6 * l1 {
            let normal: Vector3<f64> = eig.eigenvectors.column(idx[2]).into_owned();
            flatness = Some((l3 / (l1 + l2 + l3)).sqrt());
            plane = Some(normal.normalize());
        } else {
            notes.push("camera centres are (nearly) on a line: no plane".into());
        }
    } else {
        notes.push(format!("{n} camera(s): too few for a plane"));
    }
    let (up, method, est_angle) = match (plane, axes_dir) {
        (Some(p), Some(a)) => {
            let p = if p.dot(&a) < 0.0 { -p } else { p };
            let ang = angle_deg(&p, &a);
            if ang <= AGREE_DEG {
                (p, "camera plane", Some(ang))
            } else {
                notes.push(format!(
                    "camera-plane normal and mean image-up axis differ by {ang:.1}° (> {AGREE_DEG}°): cameras not on a level ring; using the image axes"
                ));
                (a, "camera image axes", Some(ang))
            }
        }
        (None, Some(a)) => (a, "camera image axes", None),
        (Some(p), None) => {
            notes.push(
                "image-up axes cancel out: the plane normal's sign is a guess (+ toward the first camera's up)"
                    .into(),
            );
            let p = if p.dot(&image_up[0]) < 0.0 { -p } else { p };
            (p, "camera plane", None)
        }
        (None, None) => {
            return Err(Error::InvalidInput(
                "up from cameras: no plane and the image axes cancel out".into(),
            ))
        }
    };
    let agreement = image_up.iter().filter(|v| v.dot(&up) > 0.0).count() as f64 / n as f64;
    Ok(CameraUp {
        up: [up.x, up.y, up.z],
        method: method.into(),
        cameras: n,
        estimates_angle_deg: est_angle,
        flatness,
        agreement,
        notes,
    })
}

/// [`up_from_cameras`] for the images of a reconstruction.
pub fn up_from_reconstruction(rec: &Reconstruction) -> Result<CameraUp> {
    let mut c = Vec::with_capacity(rec.images.len());
    let mut u = Vec::with_capacity(rec.images.len());
    for im in rec.images.values() {
        if !im.cam_from_world.is_valid() {
            continue;
        }
        c.push(im.cam_from_world.center());
        // Camera −y in world: the second row of R, negated.
        let r = im.cam_from_world.matrix();
        u.push(-Vector3::new(r[(1, 0)], r[(1, 1)], r[(1, 2)]));
    }
    if c.is_empty() {
        return Err(Error::InvalidInput(
            "the model has no image with a valid pose".into(),
        ));
    }
    up_from_cameras(&c, &u)
}

/// The ground plane of the cloud compared with the camera up axis.
#[derive(Debug, Clone, serde::Serialize)]
pub struct GroundCheck {
    /// The ground normal found, oriented toward the camera up.
    pub normal: Option<[f64; 3]>,
    /// Angle between ground normal and camera up, degrees.
    pub angle_deg: Option<f64>,
    /// True when a ground was found within [`AGREE_DEG`] of the camera up.
    pub agrees: bool,
}

/// Looks for the ground plane of `points` (core's RANSAC ground, no up
/// hint) and compares its normal with `up`.
pub fn ground_check(
    points: &[Point3<f64>],
    colors: Option<&[[f32; 3]]>,
    up: &Vector3<f64>,
) -> Result<GroundCheck> {
    if points.len() < 10 {
        return Ok(GroundCheck {
            normal: None,
            angle_deg: None,
            agrees: false,
        });
    }
    let idx = SpatialIndex::new(points);
    let spacing = idx.spacing_stats_sampled(20_000).median;
    let g = detect_ground(points, colors, spacing, None, &GroundOptions::default())?;
    Ok(match g.plane {
        Some(p) => {
            let n = if p.normal.dot(up) < 0.0 {
                -p.normal
            } else {
                p.normal
            };
            let a = angle_deg(&n, up);
            GroundCheck {
                normal: Some([n.x, n.y, n.z]),
                angle_deg: Some(a),
                agrees: a <= AGREE_DEG,
            }
        }
        None => GroundCheck {
            normal: None,
            angle_deg: None,
            agrees: false,
        },
    })
}

/// One end of a known distance.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum Endpoint {
    /// A 3D point of the sparse model, by id (`point:ID`).
    Point3D(u64),
    /// The camera centre of an image, by name (`image:NAME` or `NAME`).
    Image(String),
}

impl Endpoint {
    /// Parses `point:ID`, `image:NAME` or a bare image name.
    pub fn parse(s: &str) -> std::result::Result<Endpoint, String> {
        if let Some(id) = s.strip_prefix("point:") {
            return id
                .parse()
                .map(Endpoint::Point3D)
                .map_err(|_| format!("`{id}` is not a 3D point id"));
        }
        let name = s.strip_prefix("image:").unwrap_or(s);
        if name.is_empty() {
            return Err("empty image name".into());
        }
        Ok(Endpoint::Image(name.to_string()))
    }

    fn locate(&self, rec: &Reconstruction) -> Result<Point3<f64>> {
        match self {
            Endpoint::Point3D(id) => rec
                .points3d
                .get(id)
                .map(|p| Point3::from(p.xyz))
                .ok_or_else(|| {
                    Error::option("known-distance", format!("no 3D point with id {id}"))
                }),
            Endpoint::Image(name) => rec
                .image_by_name(name)
                .map(|im| im.cam_from_world.center())
                .ok_or_else(|| {
                    Error::option(
                        "known-distance",
                        format!("no registered image named `{name}`"),
                    )
                }),
        }
    }

    fn describe(&self) -> String {
        match self {
            Endpoint::Point3D(id) => format!("3D point {id}"),
            Endpoint::Image(n) => format!("camera centre of {n}"),
        }
    }
}

/// Parses a length with units (`25cm`, `0.3 m`, `120mm`, `2in`) into
/// centimetres.
pub fn parse_length_cm(s: &str) -> std::result::Result<f64, String> {
    let s = s.trim();
    let split = s
        .find(|c: char| c.is_ascii_alphabetic())
        .ok_or_else(|| format!("`{s}` has no units (mm, cm, m, in)"))?;
    let (v, u) = s.split_at(split);
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("`{}` is not a number", v.trim()))?;
    let f = match u.trim() {
        "mm" => 0.1,
        "cm" => 1.0,
        "m" => 100.0,
        "in" => 2.54,
        other => return Err(format!("unknown unit `{other}` (mm, cm, m, in)")),
    };
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("length must be > 0, got {v}"));
    }
    Ok(v * f)
}

/// A distance between two endpoints whose true length is known.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct KnownDistance {
    /// First end.
    pub a: Endpoint,
    /// Second end.
    pub b: Endpoint,
    /// True length, cm.
    pub length_cm: f64,
}

impl KnownDistance {
    /// Parses `A B LENGTH` as `plantscan colmap --known-distance` takes them
    /// (ends: `IMAGE_NAME` / `image:NAME` / `point:ID`; length with units
    /// mm, cm, m, in); errors name the option `known-distance`.
    pub fn parse(a: &str, b: &str, length: &str) -> Result<KnownDistance> {
        let e = |m: String| Error::option("known-distance", m);
        Ok(KnownDistance {
            a: Endpoint::parse(a).map_err(e)?,
            b: Endpoint::parse(b).map_err(e)?,
            length_cm: parse_length_cm(length).map_err(e)?,
        })
    }
}

/// The up axis `plantscan colmap` measures with ([`choose_up`]).
#[derive(Debug, Clone)]
pub struct UpChoice {
    /// The axis (`None`: neither given nor found; the pipeline estimates
    /// its own).
    pub up: Option<[f64; 3]>,
    /// How it was chosen (`colmap.json`'s `up`: `source`, `up`, and the
    /// `cameras` / `ground` estimates; `null` without a model).
    pub report: serde_json::Value,
    /// Remarks for the user (disagreements, camera-estimate notes, no up).
    pub warnings: Vec<String>,
}

/// The up axis of a workspace: `given` when set, else the cameras' axis
/// ([`up_from_reconstruction`]) replaced by the ground plane's normal of
/// `points` when that agrees with it ([`ground_check`]), else none.
pub fn choose_up(
    given: Option<[f64; 3]>,
    rec: Option<&Reconstruction>,
    points: &[Point3<f64>],
    colors: Option<&[[f32; 3]]>,
) -> Result<UpChoice> {
    let mut warnings = Vec::new();
    if let Some(u) = given {
        return Ok(UpChoice {
            up: Some(u),
            report: serde_json::json!({"source": "--up", "up": u}),
            warnings,
        });
    }
    let Some(rec) = rec else {
        return Ok(UpChoice {
            up: None,
            report: serde_json::Value::Null,
            warnings,
        });
    };
    match up_from_reconstruction(rec) {
        Ok(cu) => {
            let gc = ground_check(points, colors, &cu.vector())?;
            let (u, src) = match (gc.agrees, gc.normal) {
                (true, Some(n)) => (n, "ground plane normal, oriented by the cameras"),
                _ => {
                    if gc.normal.is_some() {
                        warnings.push(format!(
                            "ground plane normal is {:.1}° from the camera up axis: using the cameras'",
                            gc.angle_deg.unwrap_or(f64::NAN)
                        ));
                    }
                    (cu.up, "cameras")
                }
            };
            warnings.extend(cu.notes.iter().cloned());
            Ok(UpChoice {
                up: Some(u),
                report: serde_json::json!({"source": src, "up": u, "cameras": cu, "ground": gc}),
                warnings,
            })
        }
        Err(e) => {
            warnings.push(format!("no up axis from the cameras: {e}"));
            Ok(UpChoice {
                up: None,
                report: serde_json::Value::Null,
                warnings,
            })
        }
    }
}

/// Where the metric scale came from.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ScaleInfo {
    /// Centimetres per model unit (`None` = unknown: lengths in model units).
    pub cm_per_unit: Option<f64>,
    /// Human-readable source.
    pub source: String,
    /// The model-unit distance a known distance measured.
    pub model_distance: Option<f64>,
}

impl ScaleInfo {
    /// No scale known.
    pub fn unknown() -> ScaleInfo {
        ScaleInfo {
            cm_per_unit: None,
            source: "none: SfM scale is arbitrary, lengths are in model units (give --scale or --known-distance)".into(),
            model_distance: None,
        }
    }
    /// A scale given directly.
    pub fn given(cm_per_unit: f64) -> Result<ScaleInfo> {
        if !(cm_per_unit.is_finite() && cm_per_unit > 0.0) {
            return Err(Error::option(
                "scale",
                format!("cm per model unit must be finite and > 0, got {cm_per_unit}"),
            ));
        }
        Ok(ScaleInfo {
            cm_per_unit: Some(cm_per_unit),
            source: format!("--scale {cm_per_unit} cm per model unit"),
            model_distance: None,
        })
    }
    /// The scale of a model already in `units` (`mm`, `cm` or `m`).
    pub fn units(units: &str) -> Result<ScaleInfo> {
        let cm = plantscan_core::report::cm_per_unit(units)?;
        Ok(ScaleInfo {
            cm_per_unit: Some(cm),
            source: format!("--units {}", units.to_ascii_lowercase()),
            model_distance: None,
        })
    }
}

/// The scale implied by a known distance in `rec`.
pub fn scale_from_known_distance(rec: &Reconstruction, kd: &KnownDistance) -> Result<ScaleInfo> {
    let (a, b) = (kd.a.locate(rec)?, kd.b.locate(rec)?);
    let d = (a - b).norm();
    if !(d.is_finite() && d > 0.0) {
        return Err(Error::option(
            "known-distance",
            format!(
                "{} and {} coincide in the model: no scale",
                kd.a.describe(),
                kd.b.describe()
            ),
        ));
    }
    Ok(ScaleInfo {
        cm_per_unit: Some(kd.length_cm / d),
        source: format!(
            "--known-distance: {} cm between {} and {} ({d:.6} model units)",
            kd.length_cm,
            kd.a.describe(),
            kd.b.describe()
        ),
        model_distance: Some(d),
    })
}
