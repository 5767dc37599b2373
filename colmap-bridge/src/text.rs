//! COLMAP's text sparse-model files (`cameras.txt`, `images.txt`,
//! `points3D.txt`, and 4.x `rigs.txt`, `frames.txt`) as
//! `colmap/scene/reconstruction_io_text.cc` reads and writes them: `#`
//! comments, space-separated fields, two lines per image (the second, the
//! keypoints, may be empty), `-1` for "no 3D point". Numbers are written
//! with 17 significant digits ([`g17`]), so text ↔ binary is exact both
//! here and in COLMAP.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

use plantscan_core::{Error, FormatProblem, Result};

use crate::analyze::ModelStats;
use crate::model::{
    sensor_type_from_name, sensor_type_name, Camera, CameraModel, Frame, Image, Point2D, Point3D,
    Reconstruction, Rig, Rigid3, SensorId, TrackElement,
};

/// Tokens of one data line, with its line number for messages.
struct Line<'a> {
    path: &'a Path,
    no: usize,
    toks: std::str::SplitWhitespace<'a>,
    kind: &'static str,
}

impl<'a> Line<'a> {
    fn new(path: &'a Path, no: usize, s: &'a str, kind: &'static str) -> Self {
        Line {
            path,
            no,
            toks: s.split_whitespace(),
            kind,
        }
    }
    fn err(&self, problem: FormatProblem, detail: impl std::fmt::Display) -> Error {
        Error::format(
            self.path,
            problem,
            format!("line {} ({} record): {detail}", self.no, self.kind),
        )
    }
    fn next_tok(&mut self, what: &str) -> Result<&'a str> {
        self.toks
            .next()
            .ok_or_else(|| self.err(FormatProblem::Truncated, format!("missing {what}")))
    }
    fn parse<T: FromStr>(&mut self, what: &str) -> Result<T> {
        let t = self.next_tok(what)?;
        t.parse().map_err(|_| {
            self.err(
                FormatProblem::BadValue,
                format!("{what} `{t}` is not valid"),
            )
        })
    }
    fn rigid(&mut self, what: &str) -> Result<Rigid3> {
        let mut v = [0.0; 7];
        for x in &mut v {
            *x = self.parse(what)?;
        }
        Ok(Rigid3 {
            q: [v[0], v[1], v[2], v[3]],
            t: [v[4], v[5], v[6]],
        })
    }
    fn sensor(&mut self, what: &str) -> Result<SensorId> {
        let t = self.next_tok(what)?;
        let kind = sensor_type_from_name(t).ok_or_else(|| {
            self.err(
                FormatProblem::BadValue,
                format!("unknown sensor type `{t}`"),
            )
        })?;
        Ok(SensorId {
            kind,
            id: self.parse(what)?,
        })
    }
    fn end(&mut self) -> Result<()> {
        match self.toks.next() {
            None => Ok(()),
            Some(t) => Err(self.err(
                FormatProblem::HeaderBodyMismatch,
                format!("unexpected extra field `{t}`"),
            )),
        }
    }
}

/// Data lines (not empty, not comments) with 1-based line numbers.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

fn dup(path: &Path, no: usize, kind: &str, id: impl std::fmt::Display) -> Error {
    Error::format(
        path,
        FormatProblem::BadValue,
        format!("line {no}: duplicate {kind} id {id}"),
    )
}

/// Parses `cameras.txt`.
pub fn read_cameras(text: &str, path: &Path) -> Result<BTreeMap<u32, Camera>> {
    let mut out = BTreeMap::new();
    for (no, l) in data_lines(text) {
        let mut t = Line::new(path, no, l, "camera");
        let id: u32 = t.parse("CAMERA_ID")?;
        let name = t.next_tok("MODEL")?;
        let model = match CameraModel::from_name(name) {
            Some(m) => m,
            // COLMAP's reader accepts names only; a number is accepted here too.
            None => name
                .parse::<i32>()
                .ok()
                .and_then(CameraModel::from_id)
                .ok_or_else(|| {
                    t.err(
                        FormatProblem::BadValue,
                        format!("camera {id}: unknown camera model `{name}`"),
                    )
                })?,
        };
        let width = t.parse("WIDTH")?;
        let height = t.parse("HEIGHT")?;
        let mut params = Vec::with_capacity(model.num_params());
        for _ in 0..model.num_params() {
            params.push(t.parse("PARAMS")?);
        }
        t.end()?;
        let cam = Camera {
            id,
            model,
            width,
            height,
            params,
        };
        if out.insert(id, cam).is_some() {
            return Err(dup(path, no, "camera", id));
        }
    }
    Ok(out)
}

/// Parses `images.txt`.
pub fn read_images(text: &str, path: &Path) -> Result<BTreeMap<u32, Image>> {
    let mut out = BTreeMap::new();
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    while let Some((no, l)) = lines.next() {
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let mut t = Line::new(path, no, l, "image");
        let id: u32 = t.parse("IMAGE_ID")?;
        let cam_from_world = t.rigid("QW QX QY QZ TX TY TZ")?;
        let camera_id = t.parse("CAMERA_ID")?;
        // The name is the rest of the line (COLMAP stops at the first
        // space; single spaces inside names survive here).
        let name = t.next_tok("NAME")?.to_string();
        let name = t.toks.by_ref().fold(name, |a, b| a + " " + b);
        // The keypoint line follows immediately (it may be empty; a missing
        // last line means no keypoints, as in COLMAP).
        let mut points2d = Vec::new();
        if let Some((no2, l2)) = lines.next() {
            let mut t2 = Line::new(path, no2, l2, "image keypoints");
            let n = l2.split_whitespace().count();
            if n % 3 != 0 {
                return Err(t2.err(
                    FormatProblem::BadValue,
                    format!("image {id}: {n} fields, expected triples X Y POINT3D_ID"),
                ));
            }
            points2d.reserve(n / 3);
            for _ in 0..n / 3 {
                let x = t2.parse("X")?;
                let y = t2.parse("Y")?;
                let p = t2.next_tok("POINT3D_ID")?;
                let point3d_id = if p == "-1" {
                    None
                } else {
                    Some(p.parse::<u64>().map_err(|_| {
                        t2.err(
                            FormatProblem::BadValue,
                            format!("image {id}: POINT3D_ID `{p}` is not valid"),
                        )
                    })?)
                };
                points2d.push(Point2D {
                    xy: [x, y],
                    point3d_id,
                });
            }
        }
        let im = Image {
            id,
            cam_from_world,
            camera_id,
            name,
            points2d,
        };
        if out.insert(id, im).is_some() {
            return Err(dup(path, no, "image", id));
        }
    }
    Ok(out)
}

/// Parses `points3D.txt`.
pub fn read_points3d(text: &str, path: &Path) -> Result<BTreeMap<u64, Point3D>> {
    let mut out = BTreeMap::new();
    for (no, l) in data_lines(text) {
        let mut t = Line::new(path, no, l, "point3D");
        let id: u64 = t.parse("POINT3D_ID")?;
        let xyz = [t.parse("X")?, t.parse("Y")?, t.parse("Z")?];
        let rgb = [t.parse("R")?, t.parse("G")?, t.parse("B")?];
        let error = t.parse("ERROR")?;
        let rest: Vec<&str> = t.toks.by_ref().collect();
        if rest.len() % 2 != 0 {
            return Err(t.err(
                FormatProblem::BadValue,
                format!("point {id}: odd number of track fields ({})", rest.len()),
            ));
        }
        let mut track = Vec::with_capacity(rest.len() / 2);
        for pair in rest.chunks(2) {
            let parse = |s: &str, what: &str| {
                s.parse::<u32>().map_err(|_| {
                    t.err(
                        FormatProblem::BadValue,
                        format!("point {id}: track {what} `{s}` is not valid"),
                    )
                })
            };
            track.push(TrackElement {
                image_id: parse(pair[0], "IMAGE_ID")?,
                point2d_idx: parse(pair[1], "POINT2D_IDX")?,
            });
        }
        let p = Point3D {
            xyz,
            rgb,
            error,
            track,
        };
        if out.insert(id, p).is_some() {
            return Err(dup(path, no, "point3D", id));
        }
    }
    Ok(out)
}

/// Parses `rigs.txt` (COLMAP 4.x).
pub fn read_rigs(text: &str, path: &Path) -> Result<BTreeMap<u32, Rig>> {
    let mut out = BTreeMap::new();
    for (no, l) in data_lines(text) {
        let mut t = Line::new(path, no, l, "rig");
        let id: u32 = t.parse("RIG_ID")?;
        let ns: u64 = t.parse("NUM_SENSORS")?;
        let mut rig = Rig {
            ref_sensor: None,
            sensors: Vec::new(),
        };
        if ns > 0 {
            rig.ref_sensor = Some(t.sensor("REF_SENSOR")?);
            for _ in 1..ns {
                let s = t.sensor("SENSOR")?;
                let has: u8 = t.parse("HAS_POSE")?;
                let pose = if has == 1 {
                    Some(t.rigid("sensor_from_rig")?)
                } else {
                    None
                };
                rig.sensors.push((s, pose));
            }
        }
        t.end()?;
        if out.insert(id, rig).is_some() {
            return Err(dup(path, no, "rig", id));
        }
    }
    Ok(out)
}

/// Parses `frames.txt` (COLMAP 4.x).
pub fn read_frames(text: &str, path: &Path) -> Result<BTreeMap<u32, Frame>> {
    let mut out = BTreeMap::new();
    for (no, l) in data_lines(text) {
        let mut t = Line::new(path, no, l, "frame");
        let id: u32 = t.parse("FRAME_ID")?;
        let rig_id = t.parse("RIG_ID")?;
        let rig_from_world = t.rigid("RIG_FROM_WORLD")?;
        let nd: u32 = t.parse("NUM_DATA_IDS")?;
        let mut data_ids = Vec::new();
        for _ in 0..nd {
            let s = t.sensor("DATA_ID sensor")?;
            data_ids.push((s, t.parse("DATA_ID")?));
        }
        t.end()?;
        let f = Frame {
            rig_id,
            rig_from_world,
            data_ids,
        };
        if out.insert(id, f).is_some() {
            return Err(dup(path, no, "frame", id));
        }
    }
    Ok(out)
}

/// `v` as C's `%.17g` (what COLMAP writes with `precision(17)`): 17
/// significant digits, trailing zeros dropped. Shortest round-trip output
/// would be exact for Rust but not for COLMAP's reader, which parses with
/// `std::stold` and rounds twice (long double, then double); 17 digits
/// survive that.
pub fn g17(v: f64) -> String {
    if v.is_nan() {
        return "nan".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "inf".into() } else { "-inf".into() };
    }
    if v == 0.0 {
        return if v.is_sign_negative() {
            "-0".into()
        } else {
            "0".into()
        };
    }
    let e = format!("{v:.16e}");
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let neg = mant.starts_with('-');
    let digits: String = mant.chars().filter(char::is_ascii_digit).collect();
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let body = if !(-4..17).contains(&exp) {
        let m = trim(format!("{}.{}", &digits[..1], &digits[1..]));
        format!("{m}e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
    } else if exp < 0 {
        trim(format!("0.{}{digits}", "0".repeat((-exp - 1) as usize)))
    } else {
        let p = exp as usize + 1;
        trim(format!("{}.{}", &digits[..p], &digits[p..]))
    };
    if neg {
        format!("-{body}")
    } else {
        body
    }
}

fn num(s: &mut String, v: f64) {
    s.push_str(&g17(v));
}

fn rigid(s: &mut String, p: &Rigid3) {
    for (i, v) in p.q.iter().chain(&p.t).enumerate() {
        if i > 0 {
            s.push(' ');
        }
        num(s, *v);
    }
}

fn sensor(s: &mut String, id: &SensorId) {
    match sensor_type_name(id.kind) {
        Some(n) => s.push_str(n),
        None => {
            let _ = write!(s, "{}", id.kind);
        }
    }
    let _ = write!(s, " {}", id.id);
}

/// `cameras.txt` text.
pub fn write_cameras(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# Camera list with one line of data per camera:\n");
    s.push_str("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let _ = writeln!(s, "# Number of cameras: {}", rec.cameras.len());
    for c in rec.cameras.values() {
        let _ = write!(s, "{} {} {} {}", c.id, c.model.name(), c.width, c.height);
        for p in &c.params {
            s.push(' ');
            num(&mut s, *p);
        }
        s.push('\n');
    }
    s
}

/// `images.txt` text.
pub fn write_images(rec: &Reconstruction) -> String {
    let st = ModelStats::of(rec);
    let mut s = String::new();
    s.push_str("# Image list with two lines of data per image:\n");
    s.push_str("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    s.push_str("#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    let _ = writeln!(
        s,
        "# Number of images: {}, mean observations per image: {}",
        rec.images.len(),
        st.mean_observations_per_image
    );
    for im in rec.images.values() {
        let _ = write!(s, "{} ", im.id);
        rigid(&mut s, &im.cam_from_world);
        let _ = writeln!(s, " {} {}", im.camera_id, im.name);
        for (i, p) in im.points2d.iter().enumerate() {
            if i > 0 {
                s.push(' ');
            }
            num(&mut s, p.xy[0]);
            s.push(' ');
            num(&mut s, p.xy[1]);
            match p.point3d_id {
                Some(id) => {
                    let _ = write!(s, " {id}");
                }
                None => s.push_str(" -1"),
            }
        }
        s.push('\n');
    }
    s
}

/// `points3D.txt` text.
pub fn write_points3d(rec: &Reconstruction) -> String {
    let st = ModelStats::of(rec);
    let mut s = String::with_capacity(rec.points3d.len() * 96);
    s.push_str("# 3D point list with one line of data per point:\n");
    s.push_str("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
    let _ = writeln!(
        s,
        "# Number of points: {}, mean track length: {}",
        rec.points3d.len(),
        st.mean_track_length
    );
    for (id, p) in &rec.points3d {
        let _ = write!(s, "{id}");
        for v in &p.xyz {
            s.push(' ');
            num(&mut s, *v);
        }
        let _ = write!(s, " {} {} {} ", p.rgb[0], p.rgb[1], p.rgb[2]);
        num(&mut s, p.error);
        for t in &p.track {
            let _ = write!(s, " {} {}", t.image_id, t.point2d_idx);
        }
        s.push('\n');
    }
    s
}

/// `rigs.txt` text.
pub fn write_rigs(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# Rig calib list with one line of data per calib:\n");
    s.push_str("#   RIG_ID, NUM_SENSORS, REF_SENSOR_TYPE, REF_SENSOR_ID, SENSORS[] as (SENSOR_TYPE, SENSOR_ID, HAS_POSE, [QW, QX, QY, QZ, TX, TY, TZ])\n");
    let _ = writeln!(s, "# Number of rigs: {}", rec.rigs.len());
    for (id, rig) in &rec.rigs {
        let ns = rig.ref_sensor.map_or(0, |_| 1 + rig.sensors.len());
        let _ = write!(s, "{id} {ns}");
        if let Some(r) = &rig.ref_sensor {
            s.push(' ');
            sensor(&mut s, r);
            for (sid, pose) in &rig.sensors {
                s.push(' ');
                sensor(&mut s, sid);
                match pose {
                    Some(p) => {
                        s.push_str(" 1 ");
                        rigid(&mut s, p);
                    }
                    None => s.push_str(" 0"),
                }
            }
        }
        s.push('\n');
    }
    s
}

/// `frames.txt` text.
pub fn write_frames(rec: &Reconstruction) -> String {
    let mut s = String::new();
    s.push_str("# Frame list with one line of data per frame:\n");
    s.push_str("#   FRAME_ID, RIG_ID, RIG_FROM_WORLD[QW, QX, QY, QZ, TX, TY, TZ], NUM_DATA_IDS, DATA_IDS[] as (SENSOR_TYPE, SENSOR_ID, DATA_ID)\n");
    let _ = writeln!(s, "# Number of frames: {}", rec.frames.len());
    for (id, f) in &rec.frames {
        let _ = write!(s, "{id} {} ", f.rig_id);
        rigid(&mut s, &f.rig_from_world);
        let _ = write!(s, " {}", f.data_ids.len());
        for (sid, d) in &f.data_ids {
            s.push(' ');
            sensor(&mut s, sid);
            let _ = write!(s, " {d}");
        }
        s.push('\n');
    }
    s
}
