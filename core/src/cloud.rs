//! The point-cloud and mesh data model shared by every part of plantscan.
//!
//! Positions are `f64` (see ARCHITECTURE.md: SfM and georeferenced clouds have
//! large offsets, and trait geometry — arc lengths, areas — accumulates many
//! small differences; 24 bytes a point is 24 MB per million points, which is
//! cheap next to the cost of a wrong centimetre). Colours are kept as `f32` in
//! `[0, 1]`, which represents 8- and 16-bit channels exactly enough to round
//! trip, and remember their on-disk depth. Any other per-point property is
//! carried through by name with its original scalar type.

use nalgebra::{Point3, Vector3};

use crate::error::{Error, Result};

/// Storage depth of colour channels, remembered so writes match reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum ColorDepth {
    /// 8-bit unsigned channels (`uchar`), the common case.
    #[default]
    U8,
    /// 16-bit unsigned channels (`ushort`).
    U16,
    /// Floating-point channels in `[0, 1]`.
    F32,
}

/// Values of one named per-element property, in their original scalar type.
#[derive(Debug, Clone, PartialEq)]
pub enum PropertyValues {
    /// `char` / `int8`
    I8(Vec<i8>),
    /// `uchar` / `uint8`
    U8(Vec<u8>),
    /// `short` / `int16`
    I16(Vec<i16>),
    /// `ushort` / `uint16`
    U16(Vec<u16>),
    /// `int` / `int32`
    I32(Vec<i32>),
    /// `uint` / `uint32`
    U32(Vec<u32>),
    /// `float` / `float32`
    F32(Vec<f32>),
    /// `double` / `float64`
    F64(Vec<f64>),
}

macro_rules! for_each_variant {
    ($self:expr, $v:ident => $body:expr) => {
        match $self {
            PropertyValues::I8($v) => $body,
            PropertyValues::U8($v) => $body,
            PropertyValues::I16($v) => $body,
            PropertyValues::U16($v) => $body,
            PropertyValues::I32($v) => $body,
            PropertyValues::U32($v) => $body,
            PropertyValues::F32($v) => $body,
            PropertyValues::F64($v) => $body,
        }
    };
}

macro_rules! map_variant {
    ($self:expr, $v:ident => $body:expr) => {
        match $self {
            PropertyValues::I8($v) => PropertyValues::I8($body),
            PropertyValues::U8($v) => PropertyValues::U8($body),
            PropertyValues::I16($v) => PropertyValues::I16($body),
            PropertyValues::U16($v) => PropertyValues::U16($body),
            PropertyValues::I32($v) => PropertyValues::I32($body),
            PropertyValues::U32($v) => PropertyValues::U32($body),
            PropertyValues::F32($v) => PropertyValues::F32($body),
            PropertyValues::F64($v) => PropertyValues::F64($body),
        }
    };
}

impl PropertyValues {
    /// Number of values.
    pub fn len(&self) -> usize {
        for_each_variant!(self, v => v.len())
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as `f64` (exact for every stored type). Panics if out of range.
    #[allow(clippy::unnecessary_cast)]
    pub fn get_f64(&self, i: usize) -> f64 {
        for_each_variant!(self, v => v[i] as f64)
    }

    /// All values as `f64`.
    #[allow(clippy::unnecessary_cast)]
    pub fn to_f64(&self) -> Vec<f64> {
        for_each_variant!(self, v => v.iter().map(|&x| x as f64).collect())
    }

    /// Integer values as `i64`; `None` for floating-point properties.
    pub fn to_i64(&self) -> Option<Vec<i64>> {
        Some(match self {
            PropertyValues::I8(v) => v.iter().map(|&x| x as i64).collect(),
            PropertyValues::U8(v) => v.iter().map(|&x| x as i64).collect(),
            PropertyValues::I16(v) => v.iter().map(|&x| x as i64).collect(),
            PropertyValues::U16(v) => v.iter().map(|&x| x as i64).collect(),
            PropertyValues::I32(v) => v.iter().map(|&x| x as i64).collect(),
            PropertyValues::U32(v) => v.iter().map(|&x| x as i64).collect(),
            PropertyValues::F32(_) | PropertyValues::F64(_) => return None,
        })
    }

    /// Appends values given as `f64`, converted to this property's type
    /// (saturating for integers).
    pub fn extend_from_f64(&mut self, values: &[f64]) {
        match self {
            PropertyValues::I8(v) => v.extend(values.iter().map(|&x| x as i8)),
            PropertyValues::U8(v) => v.extend(values.iter().map(|&x| x as u8)),
            PropertyValues::I16(v) => v.extend(values.iter().map(|&x| x as i16)),
            PropertyValues::U16(v) => v.extend(values.iter().map(|&x| x as u16)),
            PropertyValues::I32(v) => v.extend(values.iter().map(|&x| x as i32)),
            PropertyValues::U32(v) => v.extend(values.iter().map(|&x| x as u32)),
            PropertyValues::F32(v) => v.extend(values.iter().map(|&x| x as f32)),
            PropertyValues::F64(v) => v.extend_from_slice(values),
        }
    }

    /// The values at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> PropertyValues {
        map_variant!(self, v => indices.iter().map(|&i| v[i]).collect())
    }

    /// The PLY name of the scalar type (`uchar`, `int`, `float`, ...).
    pub fn ply_type_name(&self) -> &'static str {
        match self {
            PropertyValues::I8(_) => "char",
            PropertyValues::U8(_) => "uchar",
            PropertyValues::I16(_) => "short",
            PropertyValues::U16(_) => "ushort",
            PropertyValues::I32(_) => "int",
            PropertyValues::U32(_) => "uint",
            PropertyValues::F32(_) => "float",
            PropertyValues::F64(_) => "double",
        }
    }
}

/// A named per-element property.
#[derive(Debug, Clone, PartialEq)]
pub struct Property {
    /// Property name as in the file (`label`, `quality`, `confidence`, ...).
    pub name: String,
    /// One value per element.
    pub values: PropertyValues,
}

/// A point cloud: positions plus optional normals, colours and named
/// properties, all with one entry per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions, in model units.
    pub positions: Vec<Point3<f64>>,
    /// Optional per-point normals (not necessarily unit length on read).
    pub normals: Option<Vec<Vector3<f64>>>,
    /// Optional per-point RGB colours, channels in `[0, 1]`.
    pub colors: Option<Vec<[f32; 3]>>,
    /// Optional per-point alpha in `[0, 1]`.
    pub alpha: Option<Vec<f32>>,
    /// On-disk depth of the colour channels.
    pub color_depth: ColorDepth,
    /// Every other per-point property, in file order.
    pub properties: Vec<Property>,
}

impl PointCloud {
    /// A cloud with positions only.
    pub fn from_positions(positions: Vec<Point3<f64>>) -> Self {
        PointCloud {
            positions,
            ..Default::default()
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Checks that every attribute has one entry per point and that property
    /// names are unique.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let check = |what: &str, len: usize| {
            if len != n {
                Err(Error::InvalidInput(format!(
                    "point cloud has {n} positions but {len} {what}"
                )))
            } else {
                Ok(())
            }
        };
        if let Some(v) = &self.normals {
            check("normals", v.len())?;
        }
        if let Some(v) = &self.colors {
            check("colours", v.len())?;
        }
        if let Some(v) = &self.alpha {
            check("alpha values", v.len())?;
        }
        for (i, p) in self.properties.iter().enumerate() {
            check(&format!("values of property `{}`", p.name), p.values.len())?;
            if self.properties[..i].iter().any(|q| q.name == p.name) {
                return Err(Error::InvalidInput(format!(
                    "property `{}` appears twice",
                    p.name
                )));
            }
        }
        Ok(())
    }

    /// The property called `name`, if any.
    pub fn property(&self, name: &str) -> Option<&Property> {
        self.properties.iter().find(|p| p.name == name)
    }

    /// Adds or replaces the property called `name`.
    pub fn set_property(&mut self, name: &str, values: PropertyValues) {
        if let Some(p) = self.properties.iter_mut().find(|p| p.name == name) {
            p.values = values;
        } else {
            self.properties.push(Property {
                name: name.to_string(),
                values,
            });
        }
    }

    /// Removes and returns the property called `name`.
    pub fn remove_property(&mut self, name: &str) -> Option<Property> {
        let i = self.properties.iter().position(|p| p.name == name)?;
        Some(self.properties.remove(i))
    }

    /// A new cloud with the points at `indices` (in that order), every
    /// attribute carried along. Panics if an index is out of range.
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        PointCloud {
            positions: indices.iter().map(|&i| self.positions[i]).collect(),
            normals: self
                .normals
                .as_ref()
                .map(|v| indices.iter().map(|&i| v[i]).collect()),
            colors: self
                .colors
                .as_ref()
                .map(|v| indices.iter().map(|&i| v[i]).collect()),
            alpha: self
                .alpha
                .as_ref()
                .map(|v| indices.iter().map(|&i| v[i]).collect()),
            color_depth: self.color_depth,
            properties: self
                .properties
                .iter()
                .map(|p| Property {
                    name: p.name.clone(),
                    values: p.values.select(indices),
                })
                .collect(),
        }
    }

    /// A new cloud with the points where `keep` is true, and the kept indices.
    /// Panics if `keep.len() != self.len()`.
    pub fn filter(&self, keep: &[bool]) -> (PointCloud, Vec<usize>) {
        assert_eq!(keep.len(), self.len(), "mask length must equal point count");
        let idx: Vec<usize> = (0..self.len()).filter(|&i| keep[i]).collect();
        (self.select(&idx), idx)
    }

    /// Axis-aligned bounding box `(min, max)`, or `None` for an empty cloud.
    pub fn bounding_box(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let first = *self.positions.first()?;
        let (mut lo, mut hi) = (first, first);
        for p in &self.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Some((lo, hi))
    }

    /// Mean of the positions, or `None` for an empty cloud.
    pub fn centroid(&self) -> Option<Point3<f64>> {
        if self.is_empty() {
            return None;
        }
        let s = self
            .positions
            .iter()
            .fold(Vector3::zeros(), |a, p| a + p.coords);
        Some(Point3::from(s / self.len() as f64))
    }

    /// Appends `other`'s points. Attributes present in only one of the two
    /// clouds are filled with zeros (normals, properties) or mid-grey
    /// (colours) for the other's points; properties are matched by name and
    /// a type mismatch converts the appended values to this cloud's type.
    pub fn append(&mut self, other: &PointCloud) {
        let n0 = self.len();
        let n1 = other.len();
        fn merge<T: Clone>(
            a: &mut Option<Vec<T>>,
            b: &Option<Vec<T>>,
            n0: usize,
            n1: usize,
            fill: T,
        ) {
            match (a.as_mut(), b) {
                (Some(a), Some(b)) => a.extend_from_slice(b),
                (Some(a), None) => a.extend(std::iter::repeat_n(fill, n1)),
                (None, Some(b)) => {
                    let mut v = vec![fill; n0];
                    v.extend_from_slice(b);
                    *a = Some(v);
                }
                (None, None) => {}
            }
        }
        self.positions.extend_from_slice(&other.positions);
        merge(&mut self.normals, &other.normals, n0, n1, Vector3::zeros());
        merge(&mut self.colors, &other.colors, n0, n1, [0.5, 0.5, 0.5]);
        merge(&mut self.alpha, &other.alpha, n0, n1, 1.0);
        for p in &mut self.properties {
            let extra: Vec<f64> = match other.property(&p.name) {
                Some(q) => q.values.to_f64(),
                None => vec![0.0; n1],
            };
            p.values.extend_from_f64(&extra);
        }
        for q in &other.properties {
            if self.property(&q.name).is_none() {
                let mut values = map_variant!(&q.values, _v => vec![Default::default(); n0]);
                values.extend_from_f64(&q.values.to_f64());
                self.properties.push(Property {
                    name: q.name.clone(),
                    values,
                });
            }
        }
    }
}

/// A triangle mesh: vertices (with all point attributes) and faces.
///
/// Polygons read from files are fan-triangulated; per-face properties are
/// then repeated for each triangle of the polygon.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices and their attributes.
    pub vertices: PointCloud,
    /// Triangles as vertex indices, counter-clockwise seen from the front.
    pub faces: Vec<[u32; 3]>,
    /// Per-face properties (e.g. `leaf`), one value per triangle.
    pub face_properties: Vec<Property>,
}

impl Mesh {
    /// Checks vertex attributes, face indices and face-property lengths.
    pub fn validate(&self) -> Result<()> {
        self.vertices.validate()?;
        let n = self.vertices.len();
        if let Some((fi, f)) = self
            .faces
            .iter()
            .enumerate()
            .find(|(_, f)| f.iter().any(|&i| i as usize >= n))
        {
            return Err(Error::InvalidInput(format!(
                "face {fi} references vertex {:?} but the mesh has {n} vertices",
                f
            )));
        }
        for p in &self.face_properties {
            if p.values.len() != self.faces.len() {
                return Err(Error::InvalidInput(format!(
                    "mesh has {} faces but {} values of face property `{}`",
                    self.faces.len(),
                    p.values.len(),
                    p.name
                )));
            }
        }
        Ok(())
    }

    /// Sum of triangle areas, in squared model units.
    pub fn area(&self) -> f64 {
        let p = &self.vertices.positions;
        self.faces
            .iter()
            .map(|f| {
                let (a, b, c) = (p[f[0] as usize], p[f[1] as usize], p[f[2] as usize]);
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud3() -> PointCloud {
        let mut c = PointCloud::from_positions(vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 2.0, 3.0),
            Point3::new(-1.0, 5.0, 0.5),
        ]);
        c.colors = Some(vec![[0.0, 0.5, 1.0]; 3]);
        c.set_property("label", PropertyValues::I32(vec![7, 8, 9]));
        c
    }

    #[test]
    fn select_and_filter_carry_attributes() {
        let c = cloud3();
        let s = c.select(&[2, 0]);
        assert_eq!(s.positions, vec![c.positions[2], c.positions[0]]);
        assert_eq!(
            s.property("label").unwrap().values,
            PropertyValues::I32(vec![9, 7])
        );
        let (f, idx) = c.filter(&[false, true, true]);
        assert_eq!(idx, vec![1, 2]);
        assert_eq!(f.len(), 2);
        assert_eq!(f.colors.as_ref().unwrap().len(), 2);
        f.validate().unwrap();
    }

    #[test]
    fn validate_catches_length_mismatch_and_duplicates() {
        let mut c = cloud3();
        c.alpha = Some(vec![1.0; 2]);
        assert!(c.validate().is_err());
        let mut c = cloud3();
        c.properties.push(c.properties[0].clone());
        assert!(c.validate().is_err());
    }

    #[test]
    fn bbox_centroid() {
        let c = cloud3();
        let (lo, hi) = c.bounding_box().unwrap();
        assert_eq!(lo, Point3::new(-1.0, 0.0, 0.0));
        assert_eq!(hi, Point3::new(1.0, 5.0, 3.0));
        let m = c.centroid().unwrap();
        assert!((m - Point3::new(0.0, 7.0 / 3.0, 3.5 / 3.0)).norm() < 1e-12);
        assert!(PointCloud::default().bounding_box().is_none());
    }

    #[test]
    fn append_fills_missing_attributes() {
        let mut a = cloud3();
        let mut b = PointCloud::from_positions(vec![Point3::new(9.0, 9.0, 9.0)]);
        b.set_property("quality", PropertyValues::F32(vec![0.25]));
        a.append(&b);
        a.validate().unwrap();
        assert_eq!(a.len(), 4);
        assert_eq!(a.property("label").unwrap().values.get_f64(3), 0.0);
        assert_eq!(
            a.property("quality").unwrap().values.to_f64(),
            vec![0.0, 0.0, 0.0, 0.25]
        );
        assert_eq!(a.colors.as_ref().unwrap()[3], [0.5, 0.5, 0.5]);
    }

    #[test]
    fn mesh_area_and_validate() {
        let m = Mesh {
            vertices: PointCloud::from_positions(vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(2.0, 0.0, 0.0),
                Point3::new(0.0, 3.0, 0.0),
            ]),
            faces: vec![[0, 1, 2]],
            face_properties: vec![],
        };
        assert!((m.area() - 3.0).abs() < 1e-12);
        m.validate().unwrap();
        let bad = Mesh {
            faces: vec![[0, 1, 3]],
            ..m
        };
        assert!(bad.validate().is_err());
    }
}
