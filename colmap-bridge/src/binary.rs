//! COLMAP's binary sparse-model files (`cameras.bin`, `images.bin`,
//! `points3D.bin`, and 4.x `rigs.bin`, `frames.bin`), byte for byte as
//! `colmap/scene/reconstruction_io_binary.cc` reads and writes them:
//! little-endian, `u64` record counts, `camera_t`/`image_t`/`rig_t`/
//! `frame_t`/`point2D_t` = `u32`, `point3D_t` = `u64` (`u64::MAX` = none),
//! camera model id and sensor type `i32`, image names NUL-terminated.
//!
//! Every count is checked against the bytes left before anything is
//! allocated: a count that claims more records than the rest of the file
//! could hold is an error ([`FormatProblem::TooLarge`]), never an
//! allocation. Errors name the file and the record.

use std::collections::BTreeMap;
use std::path::Path;

use plantscan_core::{Error, FormatProblem, Result};

use crate::model::{
    Camera, CameraModel, Frame, Image, Point2D, Point3D, Reconstruction, Rig, Rigid3, SensorId,
    TrackElement,
};

/// `point3D_t` value meaning "no 3D point".
pub const INVALID_POINT3D_ID: u64 = u64::MAX;

/// Smallest possible record sizes in bytes, used to bound counts.
const MIN_CAMERA: usize = 4 + 4 + 8 + 8 + 2 * 8;
const MIN_IMAGE: usize = 4 + 7 * 8 + 4 + 1 + 8;
const POINT2D: usize = 8 + 8 + 8;
const MIN_POINT3D: usize = 8 + 3 * 8 + 3 + 8 + 8;
const TRACK_EL: usize = 4 + 4;
const MIN_RIG: usize = 4 + 4;
const MIN_SENSOR: usize = 4 + 4 + 1;
const MIN_FRAME: usize = 4 + 4 + 7 * 8 + 4;
const DATA_ID: usize = 4 + 4 + 8;

/// A bounds-checked little-endian reader over a whole file.
struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    path: &'a Path,
    /// Record kind for messages ("camera", "image", ...).
    kind: &'static str,
    /// Index of the record being read.
    record: u64,
    /// Records the header announced.
    total: u64,
}

impl<'a> Reader<'a> {
    fn new(b: &'a [u8], path: &'a Path, kind: &'static str) -> Self {
        Reader {
            b,
            pos: 0,
            path,
            kind,
            record: 0,
            total: 0,
        }
    }

    fn remaining(&self) -> usize {
        self.b.len() - self.pos
    }

    fn where_(&self) -> String {
        format!(
            "{} record {} of {} (byte {})",
            self.kind,
            self.record + 1,
            self.total,
            self.pos
        )
    }

    fn err(&self, problem: FormatProblem, detail: impl std::fmt::Display) -> Error {
        Error::format(self.path, problem, format!("{}: {detail}", self.where_()))
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        if self.remaining() < n {
            return Err(self.err(
                FormatProblem::Truncated,
                format!(
                    "file ends inside {what} ({} bytes needed, {} left)",
                    n,
                    self.remaining()
                ),
            ));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.take(1, what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32> {
        let s = self.take(4, what)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn i32(&mut self, what: &str) -> Result<i32> {
        Ok(self.u32(what)? as i32)
    }
    fn u64(&mut self, what: &str) -> Result<u64> {
        let s = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    fn f64(&mut self, what: &str) -> Result<f64> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    fn rigid(&mut self, what: &str) -> Result<Rigid3> {
        let mut v = [0.0; 7];
        for x in &mut v {
            *x = self.f64(what)?;
        }
        Ok(Rigid3 {
            q: [v[0], v[1], v[2], v[3]],
            t: [v[4], v[5], v[6]],
        })
    }

    /// Reads a `u64` count of items of at least `min_size` bytes each and
    /// checks the rest of the file can hold them.
    fn count(&mut self, what: &str, min_size: usize) -> Result<usize> {
        let n = self.u64(what)?;
        self.bound(n, what, min_size)
    }

    fn bound(&self, n: u64, what: &str, min_size: usize) -> Result<usize> {
        let cap = (self.remaining() / min_size) as u64;
        if n > cap {
            return Err(self.err(
                FormatProblem::TooLarge,
                format!(
                    "{what} = {n}, but the {} bytes left hold at most {cap}",
                    self.remaining()
                ),
            ));
        }
        Ok(n as usize)
    }

    fn header(&mut self, min_size: usize) -> Result<usize> {
        let what = format!("{} count", self.kind);
        let n = self.u64(&what)?;
        self.total = n;
        let n = self.bound(n, &what, min_size)?;
        Ok(n)
    }

    fn finish(&self) -> Result<()> {
        if self.remaining() != 0 {
            return Err(Error::format(
                self.path,
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "{} bytes after the last of the {} {} records the header announced",
                    self.remaining(),
                    self.total,
                    self.kind
                ),
            ));
        }
        Ok(())
    }

    fn duplicate(&self, id: impl std::fmt::Display) -> Error {
        self.err(
            FormatProblem::BadValue,
            format!("duplicate {} id {id}", self.kind),
        )
    }
}

/// Parses `cameras.bin`.
pub fn read_cameras(bytes: &[u8], path: &Path) -> Result<BTreeMap<u32, Camera>> {
    let mut r = Reader::new(bytes, path, "camera");
    let n = r.header(MIN_CAMERA)?;
    let mut out = BTreeMap::new();
    for i in 0..n {
        r.record = i as u64;
        let id = r.u32("camera_id")?;
        let model_id = r.i32("model_id")?;
        let model = CameraModel::from_id(model_id).ok_or_else(|| {
            r.err(
                FormatProblem::BadValue,
                format!("camera {id}: unknown camera model id {model_id}"),
            )
        })?;
        let width = r.u64("width")?;
        let height = r.u64("height")?;
        let np = model.num_params();
        r.bound(np as u64, "parameters", 8)?;
        let mut params = Vec::with_capacity(np);
        for _ in 0..np {
            params.push(r.f64("params")?);
        }
        let cam = Camera {
            id,
            model,
            width,
            height,
            params,
        };
        if out.insert(id, cam).is_some() {
            return Err(r.duplicate(id));
        }
    }
    r.finish()?;
    Ok(out)
}

/// Parses `images.bin`.
pub fn read_images(bytes: &[u8], path: &Path) -> Result<BTreeMap<u32, Image>> {
    let mut r = Reader::new(bytes, path, "image");
    let n = r.header(MIN_IMAGE)?;
    let mut out = BTreeMap::new();
    for i in 0..n {
        r.record = i as u64;
        let id = r.u32("image_id")?;
        let cam_from_world = r.rigid("cam_from_world")?;
        let camera_id = r.u32("camera_id")?;
        let rest = &r.b[r.pos..];
        let Some(len) = rest.iter().position(|&c| c == 0) else {
            return Err(r.err(
                FormatProblem::Truncated,
                format!("image {id}: name has no terminating NUL"),
            ));
        };
        let name = std::str::from_utf8(&rest[..len])
            .map_err(|_| {
                r.err(
                    FormatProblem::BadValue,
                    format!("image {id}: name is not UTF-8"),
                )
            })?
            .to_string();
        r.pos += len + 1;
        let np = r.count("num_points2D", POINT2D)?;
        let mut points2d = Vec::with_capacity(np);
        for _ in 0..np {
            let x = r.f64("point2D x")?;
            let y = r.f64("point2D y")?;
            let pid = r.u64("point3D_id")?;
            points2d.push(Point2D {
                xy: [x, y],
                point3d_id: (pid != INVALID_POINT3D_ID).then_some(pid),
            });
        }
        let im = Image {
            id,
            cam_from_world,
            camera_id,
            name,
            points2d,
        };
        if out.insert(id, im).is_some() {
            return Err(r.duplicate(id));
        }
    }
    r.finish()?;
    Ok(out)
}

/// Parses `points3D.bin`.
pub fn read_points3d(bytes: &[u8], path: &Path) -> Result<BTreeMap<u64, Point3D>> {
    let mut r = Reader::new(bytes, path, "point3D");
    let n = r.header(MIN_POINT3D)?;
    // Points come sorted by id from COLMAP: collect, then build the map in
    // one pass (sorted input builds a BTreeMap in linear time).
    let mut v: Vec<(u64, Point3D)> = Vec::with_capacity(n);
    let mut sorted = true;
    for i in 0..n {
        r.record = i as u64;
        let id = r.u64("point3D_id")?;
        let xyz = [r.f64("x")?, r.f64("y")?, r.f64("z")?];
        let s = r.take(3, "rgb")?;
        let rgb = [s[0], s[1], s[2]];
        let error = r.f64("error")?;
        let nt = r.count("track_length", TRACK_EL)?;
        let mut track = Vec::with_capacity(nt);
        for _ in 0..nt {
            let image_id = r.u32("track image_id")?;
            let point2d_idx = r.u32("track point2D_idx")?;
            track.push(TrackElement {
                image_id,
                point2d_idx,
            });
        }
        if let Some((last, _)) = v.last() {
            if *last >= id {
                sorted = false;
            }
        }
        v.push((
            id,
            Point3D {
                xyz,
                rgb,
                error,
                track,
            },
        ));
    }
    r.finish()?;
    if !sorted {
        v.sort_by_key(|p| p.0);
    }
    if let Some(w) = v.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(Error::format(
            path,
            FormatProblem::BadValue,
            format!("duplicate point3D id {}", w[0].0),
        ));
    }
    Ok(v.into_iter().collect())
}

/// Parses `rigs.bin` (COLMAP 4.x).
pub fn read_rigs(bytes: &[u8], path: &Path) -> Result<BTreeMap<u32, Rig>> {
    let mut r = Reader::new(bytes, path, "rig");
    let n = r.header(MIN_RIG)?;
    let mut out = BTreeMap::new();
    for i in 0..n {
        r.record = i as u64;
        let id = r.u32("rig_id")?;
        let ns = r.u32("num_sensors")?;
        // The reference sensor takes 8 bytes, every other one at least 9.
        let ns = r.bound(u64::from(ns), "num_sensors", 8)?;
        if ns > 1 {
            r.bound(ns as u64 - 1, "num_sensors", MIN_SENSOR)?;
        }
        let mut rig = Rig {
            ref_sensor: None,
            sensors: Vec::new(),
        };
        if ns > 0 {
            rig.ref_sensor = Some(SensorId {
                kind: r.i32("ref sensor type")?,
                id: r.u32("ref sensor id")?,
            });
            rig.sensors.reserve(ns - 1);
            for _ in 1..ns {
                let s = SensorId {
                    kind: r.i32("sensor type")?,
                    id: r.u32("sensor id")?,
                };
                let pose = match r.u8("has_pose")? {
                    0 => None,
                    _ => Some(r.rigid("sensor_from_rig")?),
                };
                rig.sensors.push((s, pose));
            }
        }
        if out.insert(id, rig).is_some() {
            return Err(r.duplicate(id));
        }
    }
    r.finish()?;
    Ok(out)
}

/// Parses `frames.bin` (COLMAP 4.x).
pub fn read_frames(bytes: &[u8], path: &Path) -> Result<BTreeMap<u32, Frame>> {
    let mut r = Reader::new(bytes, path, "frame");
    let n = r.header(MIN_FRAME)?;
    let mut out = BTreeMap::new();
    for i in 0..n {
        r.record = i as u64;
        let id = r.u32("frame_id")?;
        let rig_id = r.u32("rig_id")?;
        let rig_from_world = r.rigid("rig_from_world")?;
        let nd = r.u32("num_data_ids")?;
        let nd = r.bound(u64::from(nd), "num_data_ids", DATA_ID)?;
        let mut data_ids = Vec::with_capacity(nd);
        for _ in 0..nd {
            let s = SensorId {
                kind: r.i32("data sensor type")?,
                id: r.u32("data sensor id")?,
            };
            data_ids.push((s, r.u64("data id")?));
        }
        let f = Frame {
            rig_id,
            rig_from_world,
            data_ids,
        };
        if out.insert(id, f).is_some() {
            return Err(r.duplicate(id));
        }
    }
    r.finish()?;
    Ok(out)
}

fn put_rigid(out: &mut Vec<u8>, p: &Rigid3) {
    for v in p.q.iter().chain(&p.t) {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// `cameras.bin` bytes (cameras in id order, as COLMAP writes them).
pub fn write_cameras(rec: &Reconstruction) -> Vec<u8> {
    let mut o = Vec::with_capacity(8 + rec.cameras.len() * 128);
    o.extend_from_slice(&(rec.cameras.len() as u64).to_le_bytes());
    for c in rec.cameras.values() {
        o.extend_from_slice(&c.id.to_le_bytes());
        o.extend_from_slice(&c.model.id().to_le_bytes());
        o.extend_from_slice(&c.width.to_le_bytes());
        o.extend_from_slice(&c.height.to_le_bytes());
        for p in &c.params {
            o.extend_from_slice(&p.to_le_bytes());
        }
    }
    o
}

/// `images.bin` bytes.
pub fn write_images(rec: &Reconstruction) -> Vec<u8> {
    let mut o = Vec::new();
    o.extend_from_slice(&(rec.images.len() as u64).to_le_bytes());
    for im in rec.images.values() {
        o.extend_from_slice(&im.id.to_le_bytes());
        put_rigid(&mut o, &im.cam_from_world);
        o.extend_from_slice(&im.camera_id.to_le_bytes());
        o.extend_from_slice(im.name.as_bytes());
        o.push(0);
        o.extend_from_slice(&(im.points2d.len() as u64).to_le_bytes());
        for p in &im.points2d {
            o.extend_from_slice(&p.xy[0].to_le_bytes());
            o.extend_from_slice(&p.xy[1].to_le_bytes());
            o.extend_from_slice(&p.point3d_id.unwrap_or(INVALID_POINT3D_ID).to_le_bytes());
        }
    }
    o
}

/// `points3D.bin` bytes.
pub fn write_points3d(rec: &Reconstruction) -> Vec<u8> {
    let mut o = Vec::with_capacity(8 + rec.points3d.len() * (MIN_POINT3D + 4 * TRACK_EL));
    o.extend_from_slice(&(rec.points3d.len() as u64).to_le_bytes());
    for (id, p) in &rec.points3d {
        o.extend_from_slice(&id.to_le_bytes());
        for v in &p.xyz {
            o.extend_from_slice(&v.to_le_bytes());
        }
        o.extend_from_slice(&p.rgb);
        o.extend_from_slice(&p.error.to_le_bytes());
        o.extend_from_slice(&(p.track.len() as u64).to_le_bytes());
        for t in &p.track {
            o.extend_from_slice(&t.image_id.to_le_bytes());
            o.extend_from_slice(&t.point2d_idx.to_le_bytes());
        }
    }
    o
}

/// `rigs.bin` bytes.
pub fn write_rigs(rec: &Reconstruction) -> Vec<u8> {
    let mut o = Vec::new();
    o.extend_from_slice(&(rec.rigs.len() as u64).to_le_bytes());
    for (id, rig) in &rec.rigs {
        o.extend_from_slice(&id.to_le_bytes());
        let ns = rig.ref_sensor.map_or(0, |_| 1 + rig.sensors.len()) as u32;
        o.extend_from_slice(&ns.to_le_bytes());
        if let Some(s) = rig.ref_sensor {
            o.extend_from_slice(&s.kind.to_le_bytes());
            o.extend_from_slice(&s.id.to_le_bytes());
            for (s, pose) in &rig.sensors {
                o.extend_from_slice(&s.kind.to_le_bytes());
                o.extend_from_slice(&s.id.to_le_bytes());
                match pose {
                    Some(p) => {
                        o.push(1);
                        put_rigid(&mut o, p);
                    }
                    None => o.push(0),
                }
            }
        }
    }
    o
}

/// `frames.bin` bytes.
pub fn write_frames(rec: &Reconstruction) -> Vec<u8> {
    let mut o = Vec::new();
    o.extend_from_slice(&(rec.frames.len() as u64).to_le_bytes());
    for (id, f) in &rec.frames {
        o.extend_from_slice(&id.to_le_bytes());
        o.extend_from_slice(&f.rig_id.to_le_bytes());
        put_rigid(&mut o, &f.rig_from_world);
        o.extend_from_slice(&(f.data_ids.len() as u32).to_le_bytes());
        for (s, d) in &f.data_ids {
            o.extend_from_slice(&s.kind.to_le_bytes());
            o.extend_from_slice(&s.id.to_le_bytes());
            o.extend_from_slice(&d.to_le_bytes());
        }
    }
    o
}
