//! Helpers shared by the format readers and writers: scalar kinds, fast
//! column decoding from binary buffers, ASCII number parsing, plausibility
//! checks of declared sizes, and the non-finite policy.

use std::path::Path;

use nalgebra::Point3;

use crate::cloud::{Mesh, PointCloud, PropertyValues};
use crate::error::{Error, FormatProblem, Result};

use super::{NonFinitePolicy, ReadReport};

/// The eight scalar types every format here can store.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Kind {
    /// Size in bytes.
    pub(crate) fn size(self) -> usize {
        match self {
            Kind::I8 | Kind::U8 => 1,
            Kind::I16 | Kind::U16 => 2,
            Kind::I32 | Kind::U32 | Kind::F32 => 4,
            Kind::F64 => 8,
        }
    }

    /// True for `F32` and `F64`.
    pub(crate) fn is_float(self) -> bool {
        matches!(self, Kind::F32 | Kind::F64)
    }

    /// The kind of stored property values.
    pub(crate) fn of_values(v: &PropertyValues) -> Kind {
        match v {
            PropertyValues::I8(_) => Kind::I8,
            PropertyValues::U8(_) => Kind::U8,
            PropertyValues::I16(_) => Kind::I16,
            PropertyValues::U16(_) => Kind::U16,
            PropertyValues::I32(_) => Kind::I32,
            PropertyValues::U32(_) => Kind::U32,
            PropertyValues::F32(_) => Kind::F32,
            PropertyValues::F64(_) => Kind::F64,
        }
    }

    /// An empty vector of this kind with room for `n` values.
    pub(crate) fn empty_values(self, n: usize) -> PropertyValues {
        match self {
            Kind::I8 => PropertyValues::I8(Vec::with_capacity(n)),
            Kind::U8 => PropertyValues::U8(Vec::with_capacity(n)),
            Kind::I16 => PropertyValues::I16(Vec::with_capacity(n)),
            Kind::U16 => PropertyValues::U16(Vec::with_capacity(n)),
            Kind::I32 => PropertyValues::I32(Vec::with_capacity(n)),
            Kind::U32 => PropertyValues::U32(Vec::with_capacity(n)),
            Kind::F32 => PropertyValues::F32(Vec::with_capacity(n)),
            Kind::F64 => PropertyValues::F64(Vec::with_capacity(n)),
        }
    }
}

/// One typed scalar value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Num {
    I8(i8),
    U8(u8),
    I16(i16),
    U16(u16),
    I32(i32),
    U32(u32),
    F32(f32),
    F64(f64),
}

impl Num {
    /// The value as `f64` (exact for every kind).
    pub(crate) fn to_f64(self) -> f64 {
        match self {
            Num::I8(v) => v.into(),
            Num::U8(v) => v.into(),
            Num::I16(v) => v.into(),
            Num::U16(v) => v.into(),
            Num::I32(v) => v.into(),
            Num::U32(v) => v.into(),
            Num::F32(v) => v.into(),
            Num::F64(v) => v,
        }
    }

    /// The value as an integer; `None` for floating-point kinds.
    pub(crate) fn to_i64(self) -> Option<i64> {
        Some(match self {
            Num::I8(v) => v.into(),
            Num::U8(v) => v.into(),
            Num::I16(v) => v.into(),
            Num::U16(v) => v.into(),
            Num::I32(v) => v.into(),
            Num::U32(v) => v.into(),
            Num::F32(_) | Num::F64(_) => return None,
        })
    }

    /// Colour channel in `[0, 1]` (by the kind's full range for integers).
    pub(crate) fn to_color(self) -> f32 {
        match self {
            Num::U8(v) => f32::from(v) / 255.0,
            Num::U16(v) => f32::from(v) / 65535.0,
            Num::F32(v) => v,
            Num::F64(v) => v as f32,
            other => other.to_f64() as f32,
        }
    }

    /// Reads one value of `kind` at the start of `b` (which must be long
    /// enough: callers check sizes first).
    pub(crate) fn read(b: &[u8], kind: Kind, big: bool) -> Num {
        macro_rules! rd {
            ($t:ty, $n:literal) => {{
                let a: [u8; $n] = b[..$n].try_into().expect("length checked by caller");
                if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }
            }};
        }
        match kind {
            Kind::I8 => Num::I8(b[0] as i8),
            Kind::U8 => Num::U8(b[0]),
            Kind::I16 => Num::I16(rd!(i16, 2)),
            Kind::U16 => Num::U16(rd!(u16, 2)),
            Kind::I32 => Num::I32(rd!(i32, 4)),
            Kind::U32 => Num::U32(rd!(u32, 4)),
            Kind::F32 => Num::F32(rd!(f32, 4)),
            Kind::F64 => Num::F64(rd!(f64, 8)),
        }
    }

    /// Appends the binary encoding.
    pub(crate) fn write_bin(self, out: &mut Vec<u8>, big: bool) {
        macro_rules! wr {
            ($v:expr) => {
                if big {
                    out.extend_from_slice(&$v.to_be_bytes())
                } else {
                    out.extend_from_slice(&$v.to_le_bytes())
                }
            };
        }
        match self {
            Num::I8(v) => wr!(v),
            Num::U8(v) => wr!(v),
            Num::I16(v) => wr!(v),
            Num::U16(v) => wr!(v),
            Num::I32(v) => wr!(v),
            Num::U32(v) => wr!(v),
            Num::F32(v) => wr!(v),
            Num::F64(v) => wr!(v),
        }
    }

    /// Appends the shortest decimal text that parses back to the same value.
    pub(crate) fn write_ascii(self, out: &mut Vec<u8>) {
        use std::io::Write;
        // Writing into a Vec cannot fail.
        let _ = match self {
            Num::I8(v) => write!(out, "{v}"),
            Num::U8(v) => write!(out, "{v}"),
            Num::I16(v) => write!(out, "{v}"),
            Num::U16(v) => write!(out, "{v}"),
            Num::I32(v) => write!(out, "{v}"),
            Num::U32(v) => write!(out, "{v}"),
            Num::F32(v) => write!(out, "{v}"),
            Num::F64(v) => write!(out, "{v}"),
        };
    }

    /// Parses an ASCII token as `kind`. Integers also accept an integral
    /// floating-point spelling (`3.0`, `1e2`); out-of-range values fail.
    pub(crate) fn parse(tok: &[u8], kind: Kind) -> Option<Num> {
        let s = std::str::from_utf8(tok).ok()?;
        if kind.is_float() {
            return match kind {
                Kind::F32 => s.parse::<f32>().ok().map(Num::F32),
                _ => s.parse::<f64>().ok().map(Num::F64),
            };
        }
        let i: i64 = match s.parse::<i64>() {
            Ok(i) => i,
            Err(_) => {
                let f = s.parse::<f64>().ok()?;
                if f.fract() != 0.0 || !f.is_finite() || f.abs() > 9.0e15 {
                    return None;
                }
                f as i64
            }
        };
        Some(match kind {
            Kind::I8 => Num::I8(i.try_into().ok()?),
            Kind::U8 => Num::U8(i.try_into().ok()?),
            Kind::I16 => Num::I16(i.try_into().ok()?),
            Kind::U16 => Num::U16(i.try_into().ok()?),
            Kind::I32 => Num::I32(i.try_into().ok()?),
            Kind::U32 => Num::U32(i.try_into().ok()?),
            Kind::F32 | Kind::F64 => unreachable!("handled above"),
        })
    }

    /// Value `i` of `values`, typed. Panics when out of range.
    pub(crate) fn of(values: &PropertyValues, i: usize) -> Num {
        match values {
            PropertyValues::I8(v) => Num::I8(v[i]),
            PropertyValues::U8(v) => Num::U8(v[i]),
            PropertyValues::I16(v) => Num::I16(v[i]),
            PropertyValues::U16(v) => Num::U16(v[i]),
            PropertyValues::I32(v) => Num::I32(v[i]),
            PropertyValues::U32(v) => Num::U32(v[i]),
            PropertyValues::F32(v) => Num::F32(v[i]),
            PropertyValues::F64(v) => Num::F64(v[i]),
        }
    }

    /// Appends this value to `values`, converting when the kinds differ.
    pub(crate) fn push_to(self, values: &mut PropertyValues) {
        match (values, self) {
            (PropertyValues::I8(v), Num::I8(x)) => v.push(x),
            (PropertyValues::U8(v), Num::U8(x)) => v.push(x),
            (PropertyValues::I16(v), Num::I16(x)) => v.push(x),
            (PropertyValues::U16(v), Num::U16(x)) => v.push(x),
            (PropertyValues::I32(v), Num::I32(x)) => v.push(x),
            (PropertyValues::U32(v), Num::U32(x)) => v.push(x),
            (PropertyValues::F32(v), Num::F32(x)) => v.push(x),
            (PropertyValues::F64(v), Num::F64(x)) => v.push(x),
            (values, x) => values.extend_from_f64(&[x.to_f64()]),
        }
    }
}

/// A colour channel in `[0, 1]` encoded in `kind` (rounded, clamped).
pub(crate) fn color_num(c: f32, kind: Kind) -> Num {
    let c = if c.is_nan() { 0.0 } else { c };
    match kind {
        Kind::U8 => Num::U8((c.clamp(0.0, 1.0) * 255.0).round() as u8),
        Kind::U16 => Num::U16((c.clamp(0.0, 1.0) * 65535.0).round() as u16),
        _ => Num::F32(c),
    }
}

/// `float` when every component is exactly representable as `f32` (so
/// writing `float` loses nothing), `double` otherwise.
pub(crate) fn vector_kind<'a>(mut vs: impl Iterator<Item = &'a nalgebra::Vector3<f64>>) -> Kind {
    if vs.all(|v| v.iter().all(|&c| c.is_nan() || f64::from(c as f32) == c)) {
        Kind::F32
    } else {
        Kind::F64
    }
}

pub(crate) fn f_num(v: f64, kind: Kind) -> Num {
    if kind == Kind::F32 {
        Num::F32(v as f32)
    } else {
        Num::F64(v)
    }
}

/// Decodes one fixed-offset column of `n` rows of `stride` bytes.
///
/// The caller guarantees `data.len() >= n * stride` and
/// `off + kind.size() <= stride`.
fn column<U, F>(
    data: &[u8],
    n: usize,
    stride: usize,
    off: usize,
    kind: Kind,
    big: bool,
    f: F,
) -> Vec<U>
where
    F: Fn(Num) -> U,
{
    debug_assert!(data.len() >= n * stride && off + kind.size() <= stride);
    macro_rules! col {
        ($t:ty, $n:literal, $wrap:path) => {{
            let rows = data.chunks_exact(stride).take(n);
            if big {
                rows.map(|r| {
                    let a: [u8; $n] = r[off..off + $n].try_into().expect("sized");
                    f($wrap(<$t>::from_be_bytes(a)))
                })
                .collect()
            } else {
                rows.map(|r| {
                    let a: [u8; $n] = r[off..off + $n].try_into().expect("sized");
                    f($wrap(<$t>::from_le_bytes(a)))
                })
                .collect()
            }
        }};
    }
    match kind {
        Kind::I8 => col!(i8, 1, Num::I8),
        Kind::U8 => col!(u8, 1, Num::U8),
        Kind::I16 => col!(i16, 2, Num::I16),
        Kind::U16 => col!(u16, 2, Num::U16),
        Kind::I32 => col!(i32, 4, Num::I32),
        Kind::U32 => col!(u32, 4, Num::U32),
        Kind::F32 => col!(f32, 4, Num::F32),
        Kind::F64 => col!(f64, 8, Num::F64),
    }
}

/// Decodes three columns of each row together (x y z, normals, rgb) into
/// one value per row, in a single pass over the rows.
///
/// Same preconditions as the single-column decoder, for every offset.
#[allow(clippy::too_many_arguments)]
pub(crate) fn column3<U, F>(
    data: &[u8],
    n: usize,
    stride: usize,
    offs: [usize; 3],
    kinds: [Kind; 3],
    big: bool,
    f: F,
) -> Vec<U>
where
    F: Fn([Num; 3]) -> U,
{
    let rows = data.chunks_exact(stride).take(n);
    macro_rules! same {
        ($t:ty, $n:literal, $wrap:path) => {{
            let rd = |r: &[u8], o: usize| {
                let a: [u8; $n] = r[o..o + $n].try_into().expect("sized");
                $wrap(if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                })
            };
            rows.map(|r| f([rd(r, offs[0]), rd(r, offs[1]), rd(r, offs[2])]))
                .collect()
        }};
    }
    if kinds[0] == kinds[1] && kinds[1] == kinds[2] {
        match kinds[0] {
            Kind::I8 => same!(i8, 1, Num::I8),
            Kind::U8 => same!(u8, 1, Num::U8),
            Kind::I16 => same!(i16, 2, Num::I16),
            Kind::U16 => same!(u16, 2, Num::U16),
            Kind::I32 => same!(i32, 4, Num::I32),
            Kind::U32 => same!(u32, 4, Num::U32),
            Kind::F32 => same!(f32, 4, Num::F32),
            Kind::F64 => same!(f64, 8, Num::F64),
        }
    } else {
        rows.map(|r| {
            f([
                Num::read(&r[offs[0]..], kinds[0], big),
                Num::read(&r[offs[1]..], kinds[1], big),
                Num::read(&r[offs[2]..], kinds[2], big),
            ])
        })
        .collect()
    }
}

/// Decodes a column as `f64` (coordinates, normals).
pub(crate) fn column_f64(
    data: &[u8],
    n: usize,
    stride: usize,
    off: usize,
    kind: Kind,
    big: bool,
) -> Vec<f64> {
    column(data, n, stride, off, kind, big, Num::to_f64)
}

/// Decodes a colour column, normalised to `[0, 1]`.
pub(crate) fn column_color(
    data: &[u8],
    n: usize,
    stride: usize,
    off: usize,
    kind: Kind,
    big: bool,
) -> Vec<f32> {
    column(data, n, stride, off, kind, big, Num::to_color)
}

/// Decodes a column keeping its type.
pub(crate) fn column_values(
    data: &[u8],
    n: usize,
    stride: usize,
    off: usize,
    kind: Kind,
    big: bool,
) -> PropertyValues {
    macro_rules! typed {
        ($variant:ident) => {
            PropertyValues::$variant(column(data, n, stride, off, kind, big, |x| match x {
                Num::$variant(v) => v,
                _ => unreachable!("column kind is fixed"),
            }))
        };
    }
    match kind {
        Kind::I8 => typed!(I8),
        Kind::U8 => typed!(U8),
        Kind::I16 => typed!(I16),
        Kind::U16 => typed!(U16),
        Kind::I32 => typed!(I32),
        Kind::U32 => typed!(U32),
        Kind::F32 => typed!(F32),
        Kind::F64 => typed!(F64),
    }
}

/// Decodes a packed `0xAARRGGBB` column (PCD `rgb` / `rgba`, 4 bytes).
pub(crate) fn column_packed(
    data: &[u8],
    n: usize,
    stride: usize,
    off: usize,
    big: bool,
) -> Vec<u32> {
    column(data, n, stride, off, Kind::U32, big, |x| match x {
        Num::U32(v) => v,
        _ => unreachable!("column kind is fixed"),
    })
}

/// Refuses declared sizes the data cannot hold, before anything is
/// allocated for them.
///
/// `need` is the minimum number of bytes the declared contents take (`None`
/// when that overflowed). When fewer bytes are available, the file is
/// reported as [`FormatProblem::Truncated`] if at least half of them are
/// there (it looks cut off), and as [`FormatProblem::TooLarge`] otherwise
/// (the declared count is implausible for this file).
pub(crate) fn check_available(
    path: &Path,
    what: &str,
    need: Option<u64>,
    available: usize,
) -> Result<()> {
    let available = available as u64;
    match need {
        Some(need) if need <= available => Ok(()),
        Some(need) if need <= available.saturating_mul(2).saturating_add(1024) => {
            Err(Error::format(
                path,
                FormatProblem::Truncated,
                format!("{what} need at least {need} bytes but only {available} bytes are left"),
            ))
        }
        Some(need) => Err(Error::format(
            path,
            FormatProblem::TooLarge,
            format!(
                "{what} need at least {need} bytes but only {available} bytes are left in the file"
            ),
        )),
        None => Err(Error::format(
            path,
            FormatProblem::TooLarge,
            format!("{what}: declared size overflows"),
        )),
    }
}

/// Refuses a count above the configured limit.
pub(crate) fn check_limit(path: &Path, what: &str, count: u64, max: u64) -> Result<()> {
    if count > max {
        return Err(Error::format(
            path,
            FormatProblem::TooLarge,
            format!(
                "{what}: {count} elements exceed the limit of {max} (ReadOptions::max_elements)"
            ),
        ));
    }
    Ok(())
}

/// Builds positions from three coordinate columns of equal length.
pub(crate) fn positions_from(x: Vec<f64>, y: Vec<f64>, z: Vec<f64>) -> Vec<Point3<f64>> {
    x.into_iter()
        .zip(y)
        .zip(z)
        .map(|((x, y), z)| Point3::new(x, y, z))
        .collect()
}

/// Applies the non-finite policy to a freshly read cloud: under `Drop`, removes
/// points whose coordinates are NaN or infinite and records them in the
/// report; under `Refuse`, fails naming the first such point; under `Keep`,
/// only records them. Returns the map
/// from old to new index (`u32::MAX` for dropped points) when something was
/// dropped.
pub(crate) fn apply_non_finite(
    path: &Path,
    cloud: &mut PointCloud,
    policy: NonFinitePolicy,
    report: &mut ReadReport,
) -> Result<Option<Vec<u32>>> {
    let bad = |p: &Point3<f64>| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
    let Some(first) = cloud.positions.iter().position(bad) else {
        return Ok(None);
    };
    if policy == NonFinitePolicy::Refuse {
        let p = cloud.positions[first];
        return Err(Error::format(
            path,
            FormatProblem::NonFinite,
            format!(
                "point {first} has coordinates ({}, {}, {}) (NonFinitePolicy::Refuse)",
                p.x, p.y, p.z
            ),
        ));
    }
    let keep: Vec<bool> = cloud.positions.iter().map(|p| !bad(p)).collect();
    if policy == NonFinitePolicy::Keep {
        let kept: Vec<usize> = (0..keep.len()).filter(|&i| !keep[i]).collect();
        report.warnings.push(format!(
            "{} of {} points have NaN or infinite coordinates (first at index {first}); kept in place",
            kept.len(),
            report.points_in_file
        ));
        report.non_finite_indices = kept;
        return Ok(None);
    }
    let dropped: Vec<usize> = (0..keep.len()).filter(|&i| !keep[i]).collect();
    let mut remap = vec![u32::MAX; keep.len()];
    let mut next = 0u32;
    for (i, &k) in keep.iter().enumerate() {
        if k {
            remap[i] = next;
            next += 1;
        }
    }
    let (kept, _) = cloud.filter(&keep);
    *cloud = kept;
    report.dropped_non_finite = dropped.len();
    report.warnings.push(format!(
        "dropped {} of {} points with NaN or infinite coordinates (first at index {})",
        dropped.len(),
        report.points_in_file,
        first
    ));
    report.dropped_indices = dropped;
    Ok(Some(remap))
}

/// Applies the non-finite policy to a mesh: vertices are dropped as for a
/// cloud, faces are re-indexed, and faces that used a dropped vertex are
/// removed (with their properties).
pub(crate) fn apply_non_finite_mesh(
    path: &Path,
    mesh: &mut Mesh,
    policy: NonFinitePolicy,
    report: &mut ReadReport,
) -> Result<()> {
    let Some(remap) = apply_non_finite(path, &mut mesh.vertices, policy, report)? else {
        return Ok(());
    };
    let mut keep_faces = Vec::with_capacity(mesh.faces.len());
    let mut faces = Vec::with_capacity(mesh.faces.len());
    for (fi, f) in mesh.faces.iter().enumerate() {
        let g = [
            remap[f[0] as usize],
            remap[f[1] as usize],
            remap[f[2] as usize],
        ];
        if g.contains(&u32::MAX) {
            continue;
        }
        keep_faces.push(fi);
        faces.push(g);
    }
    let removed = mesh.faces.len() - faces.len();
    if removed > 0 {
        report.warnings.push(format!(
            "removed {removed} faces that used a dropped (non-finite) vertex"
        ));
        report.dropped_faces += removed;
        for p in &mut mesh.face_properties {
            p.values = p.values.select(&keep_faces);
        }
    }
    mesh.faces = faces;
    report.triangles = mesh.faces.len();
    Ok(())
}

/// Iterates over lines of `data` (split at `\n`, a trailing `\r` removed),
/// yielding `(1-based line number, line)`.
pub(crate) fn lines(data: &[u8]) -> impl Iterator<Item = (usize, &[u8])> {
    let data = data.strip_suffix(b"\n").unwrap_or(data);
    let mut it = if data.is_empty() {
        None
    } else {
        Some(data.split(|&b| b == b'\n'))
    };
    let mut n = 0usize;
    std::iter::from_fn(move || {
        let line = it.as_mut()?.next()?;
        n += 1;
        Some((n, line.strip_suffix(b"\r").unwrap_or(line)))
    })
}

/// Whitespace-separated tokens of a line.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| b.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

/// A short printable excerpt of bytes for error messages.
pub(crate) fn excerpt(b: &[u8]) -> String {
    let s = String::from_utf8_lossy(&b[..b.len().min(40)]).into_owned();
    if b.len() > 40 {
        format!("{s}...")
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_numbers() {
        assert_eq!(Num::parse(b"255", Kind::U8), Some(Num::U8(255)));
        assert_eq!(Num::parse(b"256", Kind::U8), None);
        assert_eq!(Num::parse(b"-1", Kind::U8), None);
        assert_eq!(Num::parse(b"3.0", Kind::I32), Some(Num::I32(3)));
        assert_eq!(Num::parse(b"3.5", Kind::I32), None);
        assert_eq!(Num::parse(b"1e2", Kind::I16), Some(Num::I16(100)));
        assert_eq!(Num::parse(b"0.1", Kind::F32), Some(Num::F32(0.1)));
        assert!(matches!(Num::parse(b"nan", Kind::F64), Some(Num::F64(v)) if v.is_nan()));
        assert_eq!(Num::parse(b"abc", Kind::F64), None);
        assert_eq!(Num::parse(b"\xff", Kind::F64), None);
    }

    #[test]
    fn binary_round_trip_of_nums() {
        for big in [false, true] {
            for n in [
                Num::I8(-3),
                Num::U8(200),
                Num::I16(-30000),
                Num::U16(60000),
                Num::I32(-7),
                Num::U32(4_000_000_000),
                Num::F32(1.5e-7),
                Num::F64(-2.25e300),
            ] {
                let mut b = Vec::new();
                n.write_bin(&mut b, big);
                let kind = match n {
                    Num::I8(_) => Kind::I8,
                    Num::U8(_) => Kind::U8,
                    Num::I16(_) => Kind::I16,
                    Num::U16(_) => Kind::U16,
                    Num::I32(_) => Kind::I32,
                    Num::U32(_) => Kind::U32,
                    Num::F32(_) => Kind::F32,
                    Num::F64(_) => Kind::F64,
                };
                assert_eq!(b.len(), kind.size());
                assert_eq!(Num::read(&b, kind, big), n);
            }
        }
    }

    #[test]
    fn lines_and_tokens() {
        let l: Vec<_> = lines(b"a b\r\n\nc\n").collect();
        assert_eq!(l, vec![(1, &b"a b"[..]), (2, &b""[..]), (3, &b"c"[..])]);
        assert_eq!(lines(b"").count(), 0);
        let t: Vec<_> = tokens(b"  1\t2  3 ").collect();
        assert_eq!(t, vec![&b"1"[..], b"2", b"3"]);
    }

    #[test]
    fn availability_kinds() {
        let p = Path::new("f.ply");
        assert!(check_available(p, "v", Some(10), 10).is_ok());
        let e = check_available(p, "v", Some(15), 10).unwrap_err();
        assert!(matches!(
            e,
            Error::Format {
                problem: FormatProblem::Truncated,
                ..
            }
        ));
        let e = check_available(p, "v", Some(1 << 40), 10).unwrap_err();
        assert!(matches!(
            e,
            Error::Format {
                problem: FormatProblem::TooLarge,
                ..
            }
        ));
        let e = check_available(p, "v", None, 10).unwrap_err();
        assert!(matches!(
            e,
            Error::Format {
                problem: FormatProblem::TooLarge,
                ..
            }
        ));
    }
}
