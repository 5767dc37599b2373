//! PCD (Point Cloud Library) reading and writing.
//!
//! Reading: header keywords `VERSION FIELDS SIZE TYPE COUNT WIDTH HEIGHT
//! VIEWPOINT POINTS DATA` (case-insensitive, `#` comment lines kept in
//! [`ReadReport::comments`]); `DATA ascii`, `binary` (little endian, row by
//! row) and `binary_compressed` (LZF-compressed, field by field). Field
//! types `I`/`U` of 1, 2, 4 or 8 bytes and `F` of 4 or 8 bytes (8-byte
//! integers become `double` properties, with a warning). Fields:
//!
//! * `x y z` (required) — positions;
//! * `normal_x normal_y normal_z` — normals;
//! * `rgb` / `rgba` of 4 bytes (type `F`, `U` or `I`: the bit pattern is
//!   used) — packed `0xAARRGGBB` 8-bit colours (`rgba` also gives alpha; the
//!   high byte of `rgb` is ignored). In ASCII data an integer token is the
//!   packed value itself and a float token is reinterpreted bit for bit, so
//!   files written either way read correctly;
//! * `_` — padding, skipped;
//! * anything else — a [`Property`] of the matching type; a field with
//!   `COUNT` k > 1 gives properties `name_0 ... name_{k-1}` (k ≤ 256; larger
//!   fields are skipped with a warning).
//!
//! Writing ([`write_pcd`]): `x y z` (and normals) as `F 4` when every value
//! is exactly representable as `f32` and `F 8` otherwise; colours packed as
//! `rgb` / `rgba` `U 4` (8 bits a channel: 16-bit and float colours are
//! quantised); every property with its type. Alpha without colours is
//! written as a float property `alpha`.

use std::path::Path;

use super::common::{
    apply_non_finite, check_available, check_limit, color_num, column_f64, column_packed,
    column_values, excerpt, f_num, lines, tokens, vector_kind, Kind, Num,
};
use super::{one_line, write_atomic, Format, ReadOptions, ReadReport, WriteOptions};
use crate::cloud::{ColorDepth, PointCloud, Property, PropertyValues};
use crate::error::{Error, FormatProblem, Result};

/// The `DATA` encoding of a PCD file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PcdEncoding {
    /// `DATA ascii`: one point per line.
    Ascii,
    /// `DATA binary`: little-endian rows.
    #[default]
    Binary,
    /// `DATA binary_compressed`: LZF-compressed columns.
    BinaryCompressed,
}

/// Parses a complete PCD file held in memory (the path in errors and in the
/// report is `<memory>`).
pub fn parse_pcd_bytes(bytes: &[u8], opts: &ReadOptions) -> Result<(PointCloud, ReadReport)> {
    parse(bytes, Path::new("<memory>"), opts)
}

/// Most values a point may have (sum of `COUNT`s), to bound per-field
/// bookkeeping.
const MAX_COMPONENTS: usize = 1 << 16;

/// One declared field.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    ty: u8,
    count: usize,
}

impl Field {
    /// The storage kind; `None` for 8-byte integers.
    fn kind(&self) -> Option<Kind> {
        Some(match (self.ty, self.size) {
            (b'I', 1) => Kind::I8,
            (b'U', 1) => Kind::U8,
            (b'I', 2) => Kind::I16,
            (b'U', 2) => Kind::U16,
            (b'I', 4) => Kind::I32,
            (b'U', 4) => Kind::U32,
            (b'F', 4) => Kind::F32,
            (b'F', 8) => Kind::F64,
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Data {
    Ascii,
    Binary,
    Compressed,
}

struct PcdHeader {
    fields: Vec<Field>,
    points: usize,
    data: Data,
    body_start: usize,
    header_lines: usize,
    comments: Vec<String>,
    warnings: Vec<String>,
}

fn parse_header(bytes: &[u8], path: &Path, max_elements: u64) -> Result<PcdHeader> {
    let bad = |d: String| Error::format(path, FormatProblem::BadHeader, d);
    let mut names: Option<Vec<String>> = None;
    let mut sizes: Option<Vec<usize>> = None;
    let mut types: Option<Vec<u8>> = None;
    let mut counts: Option<Vec<usize>> = None;
    let (mut width, mut height, mut points): (Option<u64>, Option<u64>, Option<u64>) =
        (None, None, None);
    let mut comments = Vec::new();
    let mut warnings = Vec::new();
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut saw_keyword = false;
    let data = loop {
        if pos >= bytes.len() {
            return Err(Error::format(
                path,
                if saw_keyword {
                    FormatProblem::Truncated
                } else {
                    FormatProblem::NotThisFormat
                },
                "the file ends inside the header (no `DATA` line)",
            ));
        }
        let rest = &bytes[pos..];
        let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
        let raw = &rest[..len];
        pos += len + 1;
        line_no += 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let line = std::str::from_utf8(raw)
            .map_err(|_| bad(format!("header line {line_no} is not valid UTF-8")))?;
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        if let Some(c) = t.strip_prefix('#') {
            let c = c.trim();
            if !c.starts_with(".PCD") {
                comments.push(c.to_string());
            }
            continue;
        }
        let mut toks = t.split_ascii_whitespace();
        let keyword = toks.next().unwrap_or("").to_ascii_uppercase();
        let vals: Vec<&str> = toks.collect();
        let nums = |what: &str| -> Result<Vec<u64>> {
            vals.iter()
                .map(|v| {
                    v.parse::<u64>().map_err(|_| {
                        bad(format!(
                            "line {line_no}: {what} value `{}` is not a non-negative integer",
                            excerpt(v.as_bytes())
                        ))
                    })
                })
                .collect()
        };
        let one = |what: &str| -> Result<u64> {
            match nums(what)?.as_slice() {
                [v] => Ok(*v),
                _ => Err(bad(format!(
                    "line {line_no}: {what} needs exactly one value"
                ))),
            }
        };
        if !saw_keyword && !matches!(keyword.as_str(), "VERSION" | "FIELDS") {
            return Err(Error::format(
                path,
                FormatProblem::NotThisFormat,
                format!(
                    "a PCD header starts with VERSION or FIELDS, this file with `{}`",
                    excerpt(t.as_bytes())
                ),
            ));
        }
        saw_keyword = true;
        match keyword.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => names = Some(vals.iter().map(|s| s.to_string()).collect()),
            "SIZE" => {
                sizes = Some(
                    nums("SIZE")?
                        .into_iter()
                        .map(|v| v.min(1 << 20) as usize)
                        .collect(),
                )
            }
            "TYPE" => {
                let mut ts = Vec::new();
                for v in &vals {
                    match v.to_ascii_uppercase().as_str() {
                        "I" => ts.push(b'I'),
                        "U" => ts.push(b'U'),
                        "F" => ts.push(b'F'),
                        _ => {
                            return Err(bad(format!(
                                "line {line_no}: unknown TYPE `{}` (expected I, U or F)",
                                excerpt(v.as_bytes())
                            )))
                        }
                    }
                }
                types = Some(ts);
            }
            "COUNT" => {
                counts = Some(
                    nums("COUNT")?
                        .into_iter()
                        .map(|v| v.min(1 << 20) as usize)
                        .collect(),
                )
            }
            "WIDTH" => width = Some(one("WIDTH")?),
            "HEIGHT" => height = Some(one("HEIGHT")?),
            "POINTS" => points = Some(one("POINTS")?),
            "VIEWPOINT" => {
                if vals.len() != 7 || vals.iter().any(|v| v.parse::<f64>().is_err()) {
                    warnings.push(format!(
                        "ignored a malformed VIEWPOINT line (line {line_no})"
                    ));
                }
            }
            "DATA" => {
                break match vals.first().map(|v| v.to_ascii_lowercase()).as_deref() {
                    Some("ascii") => Data::Ascii,
                    Some("binary") => Data::Binary,
                    Some("binary_compressed") => Data::Compressed,
                    _ => {
                        return Err(Error::format(
                            path,
                            FormatProblem::Unsupported,
                            format!("line {line_no}: unknown DATA encoding `{}` (expected ascii, binary or binary_compressed)", vals.join(" ")),
                        ))
                    }
                };
            }
            other => {
                return Err(bad(format!(
                    "line {line_no}: unknown header keyword `{}`",
                    excerpt(other.as_bytes())
                )))
            }
        }
    };
    let names = names.ok_or_else(|| bad("the header has no FIELDS line".into()))?;
    let sizes = sizes.ok_or_else(|| bad("the header has no SIZE line".into()))?;
    let types = types.ok_or_else(|| bad("the header has no TYPE line".into()))?;
    let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
    if sizes.len() != names.len() || types.len() != names.len() || counts.len() != names.len() {
        return Err(bad(format!(
            "FIELDS has {} entries but SIZE has {}, TYPE {} and COUNT {}",
            names.len(),
            sizes.len(),
            types.len(),
            counts.len()
        )));
    }
    let mut fields = Vec::with_capacity(names.len());
    for (i, name) in names.into_iter().enumerate() {
        let f = Field {
            name,
            size: sizes[i],
            ty: types[i],
            count: counts[i],
        };
        let valid = matches!((f.ty, f.size), (b'I' | b'U', 1 | 2 | 4 | 8) | (b'F', 4 | 8));
        if !valid {
            return Err(bad(format!(
                "field `{}` has TYPE {} with SIZE {}, which PCD does not allow",
                f.name, f.ty as char, f.size
            )));
        }
        if f.count == 0 {
            return Err(bad(format!("field `{}` has COUNT 0", f.name)));
        }
        if f.name != "_" && fields.iter().any(|g: &Field| g.name == f.name) {
            return Err(bad(format!("field `{}` is declared twice", f.name)));
        }
        fields.push(f);
    }
    let components: usize = fields.iter().map(|f| f.count).sum();
    if components > MAX_COMPONENTS {
        return Err(Error::format(
            path,
            FormatProblem::TooLarge,
            format!("the fields have {components} values a point in all (at most {MAX_COMPONENTS} are supported)"),
        ));
    }
    let wh = match (width, height) {
        (Some(w), Some(h)) => w.checked_mul(h),
        (Some(w), None) => Some(w),
        _ => None,
    };
    let points = match (points, wh) {
        (Some(p), Some(wh)) => {
            if p != wh {
                warnings.push(format!(
                    "POINTS {p} differs from WIDTH × HEIGHT; using POINTS"
                ));
            }
            p
        }
        (Some(p), None) => p,
        (None, Some(wh)) => wh,
        (None, None) => return Err(bad("the header has neither POINTS nor WIDTH".into())),
    };
    check_limit(path, "POINTS", points, max_elements)?;
    let points = usize::try_from(points).map_err(|_| {
        Error::format(
            path,
            FormatProblem::TooLarge,
            format!("POINTS {points} is too large"),
        )
    })?;
    Ok(PcdHeader {
        fields,
        points,
        data,
        body_start: pos.min(bytes.len()),
        header_lines: line_no,
        comments,
        warnings,
    })
}

/// Where one field component goes.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    Skip,
    Coord(usize),
    Normal(usize),
    Packed {
        alpha: bool,
    },
    /// Property `i`, typed.
    Prop(usize),
    /// Property `i` from an 8-byte integer, stored as f64.
    Wide(usize, bool),
}

/// One column to decode: field component at byte offset within a row.
#[derive(Debug, Clone, Copy)]
struct Column {
    field: usize,
    component: usize,
    target: Target,
}

struct Plan {
    columns: Vec<Column>,
    prop_names: Vec<(String, Kind)>,
    has_normals: bool,
    has_color: bool,
    has_alpha: bool,
}

fn plan(path: &Path, h: &PcdHeader, report: &mut ReadReport) -> Result<Plan> {
    let find = |n: &str| h.fields.iter().position(|f| f.name == n);
    for n in ["x", "y", "z"] {
        match find(n) {
            None => {
                return Err(Error::format(
                    path,
                    FormatProblem::MissingProperty,
                    format!("the PCD file has no `{n}` field"),
                ))
            }
            Some(i) if h.fields[i].count != 1 => {
                return Err(Error::format(
                    path,
                    FormatProblem::BadHeader,
                    format!("field `{n}` has COUNT {}, expected 1", h.fields[i].count),
                ))
            }
            _ => {}
        }
    }
    let normals = ["normal_x", "normal_y", "normal_z"]
        .iter()
        .all(|n| find(n).is_some_and(|i| h.fields[i].count == 1));
    let mut columns = Vec::new();
    let mut prop_names = Vec::new();
    let (mut has_color, mut has_alpha) = (false, false);
    for (fi, f) in h.fields.iter().enumerate() {
        let col = |target| Column {
            field: fi,
            component: 0,
            target,
        };
        let name = f.name.as_str();
        match name {
            "x" | "y" | "z" => columns.push(col(Target::Coord(
                name.as_bytes()[0] as usize - b'x' as usize,
            ))),
            "normal_x" | "normal_y" | "normal_z" if normals => columns.push(col(Target::Normal(
                name.as_bytes()[7] as usize - b'x' as usize,
            ))),
            "rgb" | "rgba" if f.size == 4 && f.count == 1 && !has_color => {
                has_color = true;
                has_alpha = name == "rgba";
                columns.push(col(Target::Packed { alpha: has_alpha }));
            }
            "_" => {}
            _ if f.count > 256 => {
                report.warn(format!("skipped field `{name}` with COUNT {}", f.count));
            }
            _ => {
                for c in 0..f.count {
                    let pname = if f.count == 1 {
                        name.to_string()
                    } else {
                        format!("{name}_{c}")
                    };
                    let target = match f.kind() {
                        Some(k) => {
                            prop_names.push((pname, k));
                            Target::Prop(prop_names.len() - 1)
                        }
                        None => {
                            if c == 0 {
                                report.warn(format!(
                                    "field `{name}`: 8-byte integers are stored as double"
                                ));
                            }
                            prop_names.push((pname, Kind::F64));
                            Target::Wide(prop_names.len() - 1, f.ty == b'I')
                        }
                    };
                    columns.push(Column {
                        field: fi,
                        component: c,
                        target,
                    });
                }
            }
        }
    }
    Ok(Plan {
        columns,
        prop_names,
        has_normals: normals,
        has_color,
        has_alpha,
    })
}

/// Decoded columns.
struct Out {
    coords: [Vec<f64>; 3],
    normals: [Vec<f64>; 3],
    packed: Vec<u32>,
    props: Vec<PropertyValues>,
}

impl Out {
    fn new(p: &Plan, n: usize) -> Out {
        let v = |on: bool| {
            if on {
                Vec::with_capacity(n)
            } else {
                Vec::new()
            }
        };
        Out {
            coords: [v(true), v(true), v(true)],
            normals: [v(p.has_normals), v(p.has_normals), v(p.has_normals)],
            packed: if p.has_color {
                Vec::with_capacity(n)
            } else {
                Vec::new()
            },
            props: p
                .prop_names
                .iter()
                .map(|(_, k)| k.empty_values(n))
                .collect(),
        }
    }
}

/// Decodes the columns of binary data laid out as `n` rows of `stride`
/// bytes, where field component `(f, c)` is at `offset(f, c)` of `data(f)`.
fn decode_binary<'a>(
    plan: &Plan,
    h: &PcdHeader,
    out: &mut Out,
    locate: impl Fn(usize, usize) -> (&'a [u8], usize, usize),
) {
    let n = h.points;
    for col in &plan.columns {
        let f = &h.fields[col.field];
        let (data, stride, off) = locate(col.field, col.component);
        let kind = f.kind();
        match col.target {
            Target::Skip => {}
            Target::Coord(k) => out.coords[k] = any_f64(data, n, stride, off, f),
            Target::Normal(k) => out.normals[k] = any_f64(data, n, stride, off, f),
            Target::Packed { .. } => out.packed = column_packed(data, n, stride, off, false),
            Target::Prop(i) => {
                out.props[i] = column_values(data, n, stride, off, kind.expect("typed"), false)
            }
            Target::Wide(i, signed) => {
                out.props[i] = PropertyValues::F64(wide_column(data, n, stride, off, signed))
            }
        }
    }
}

/// Decodes 8-byte integers as `f64`.
fn wide_column(data: &[u8], n: usize, stride: usize, off: usize, signed: bool) -> Vec<f64> {
    data.chunks_exact(stride)
        .take(n)
        .map(|r| {
            let a: [u8; 8] = r[off..off + 8].try_into().expect("sized");
            if signed {
                i64::from_le_bytes(a) as f64
            } else {
                u64::from_le_bytes(a) as f64
            }
        })
        .collect()
}

/// Decodes a column of any field type as `f64`.
fn any_f64(data: &[u8], n: usize, stride: usize, off: usize, f: &Field) -> Vec<f64> {
    match f.kind() {
        Some(k) => column_f64(data, n, stride, off, k, false),
        None => wide_column(data, n, stride, off, f.ty == b'I'),
    }
}

/// Parses one ASCII token of field `f`.
fn parse_token(tok: &[u8], f: &Field, target: Target) -> Option<Num> {
    match target {
        Target::Packed { .. } => {
            let s = std::str::from_utf8(tok).ok()?;
            if let Ok(v) = s.parse::<u64>() {
                return u32::try_from(v).ok().map(Num::U32);
            }
            if let Ok(v) = s.parse::<i64>() {
                return i32::try_from(v).ok().map(|v| Num::U32(v as u32));
            }
            s.parse::<f32>().ok().map(|v| Num::U32(v.to_bits()))
        }
        Target::Wide(..) => {
            let s = std::str::from_utf8(tok).ok()?;
            s.parse::<i64>()
                .map(|v| v as f64)
                .or_else(|_| s.parse::<u64>().map(|v| v as f64))
                .ok()
                .map(Num::F64)
        }
        _ => match f.kind() {
            Some(k) => Num::parse(tok, k),
            None => parse_token(tok, f, Target::Wide(0, true)),
        },
    }
}

fn decode_ascii(path: &Path, plan: &Plan, h: &PcdHeader, body: &[u8], out: &mut Out) -> Result<()> {
    // Component index -> target, in row order.
    let mut targets: Vec<(usize, Target)> = Vec::new();
    for (fi, f) in h.fields.iter().enumerate() {
        for c in 0..f.count {
            let t = plan
                .columns
                .iter()
                .find(|col| col.field == fi && col.component == c)
                .map_or(Target::Skip, |col| col.target);
            targets.push((fi, t));
        }
    }
    let width = targets.len();
    let mut read = 0usize;
    for (ln, line) in lines(body) {
        let line_no = h.header_lines + ln;
        if line.trim_ascii().is_empty() {
            continue;
        }
        if read == h.points {
            return Err(Error::format(
                path,
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "line {line_no}: more points than the {} the header declares",
                    h.points
                ),
            ));
        }
        let mut k = 0usize;
        for tok in tokens(line) {
            let Some(&(fi, target)) = targets.get(k) else {
                k += 1;
                break;
            };
            k += 1;
            if target == Target::Skip {
                continue;
            }
            let v = parse_token(tok, &h.fields[fi], target).ok_or_else(|| {
                Error::format(
                    path,
                    FormatProblem::BadValue,
                    format!(
                        "line {line_no}: `{}` is not a valid value of field `{}`",
                        excerpt(tok),
                        h.fields[fi].name
                    ),
                )
            })?;
            match target {
                Target::Skip => {}
                Target::Coord(a) => out.coords[a].push(v.to_f64()),
                Target::Normal(a) => out.normals[a].push(v.to_f64()),
                Target::Packed { .. } => out.packed.push(match v {
                    Num::U32(p) => p,
                    _ => 0,
                }),
                Target::Prop(i) | Target::Wide(i, _) => v.push_to(&mut out.props[i]),
            }
        }
        if k != width {
            return Err(Error::format(
                path,
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "line {line_no} has {} values, the header declares {width} per point",
                    if k > width {
                        "more".to_string()
                    } else {
                        k.to_string()
                    }
                ),
            ));
        }
        read += 1;
    }
    if read < h.points {
        return Err(Error::format(
            path,
            FormatProblem::Truncated,
            format!(
                "the file has {read} points, the header declares {}",
                h.points
            ),
        ));
    }
    Ok(())
}

/// Parses a PCD file in memory; `path` is used in messages only.
pub(crate) fn parse(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(PointCloud, ReadReport)> {
    let h = parse_header(bytes, path, opts.max_elements)?;
    let mut report = ReadReport::new(path, Format::Pcd);
    report.comments = h.comments.clone();
    report.warnings = h.warnings.clone();
    report.points_in_file = h.points;
    let plan = plan(path, &h, &mut report)?;
    let body = &bytes[h.body_start..];
    let n = h.points;
    // Row size in bytes; sizes and counts are capped at 2^20 each.
    let stride: u64 = h.fields.iter().map(|f| (f.size * f.count) as u64).sum();
    let need = (n as u64).checked_mul(stride);
    let mut out;
    match h.data {
        Data::Ascii => {
            // At least one byte a value: a loose bound that only guards the
            // allocations; the decoder reports precise errors.
            let min_row = h.fields.iter().map(|f| f.count as u64).sum::<u64>();
            check_available(
                path,
                &format!("the {n} points declared in the header"),
                (n as u64).checked_mul(min_row),
                body.len(),
            )?;
            out = Out::new(&plan, n);
            if n > 0 {
                decode_ascii(path, &plan, &h, body, &mut out)?;
            }
        }
        Data::Binary => {
            check_available(
                path,
                &format!("the {n} points declared in the header"),
                need,
                body.len(),
            )?;
            out = Out::new(&plan, 0);
            let stride = stride as usize;
            let mut offsets = Vec::with_capacity(h.fields.len());
            let mut o = 0usize;
            for f in &h.fields {
                offsets.push(o);
                o += f.size * f.count;
            }
            if n > 0 {
                let data = &body[..n * stride];
                decode_binary(&plan, &h, &mut out, |fi, c| {
                    (data, stride, offsets[fi] + c * h.fields[fi].size)
                });
            }
            let extra = body.len() - n * stride;
            if extra > 0 {
                report.warn(format!("ignored {extra} bytes after the last point"));
            }
        }
        Data::Compressed => {
            let header_err = |d: String| Error::format(path, FormatProblem::Truncated, d);
            if body.len() < 8 {
                return Err(header_err(
                    "the file ends before the compressed-data sizes".into(),
                ));
            }
            let csize = u32::from_le_bytes(body[0..4].try_into().expect("4 bytes")) as usize;
            let usize_ = u32::from_le_bytes(body[4..8].try_into().expect("4 bytes")) as u64;
            if need != Some(usize_) {
                return Err(Error::format(
                    path,
                    FormatProblem::HeaderBodyMismatch,
                    format!(
                        "uncompressed size {usize_} does not match {n} points of {stride} bytes"
                    ),
                ));
            }
            check_available(
                path,
                "the compressed data",
                Some(csize as u64),
                body.len() - 8,
            )?;
            // LZF expands at most ~88 times (3 bytes -> 264); refuse claims
            // beyond that before allocating.
            if usize_ > (csize as u64).saturating_mul(90).saturating_add(64) {
                return Err(Error::format(
                    path,
                    FormatProblem::TooLarge,
                    format!("{csize} compressed bytes cannot hold {usize_} bytes of points"),
                ));
            }
            let raw = lzf_decompress(&body[8..8 + csize], usize_ as usize).ok_or_else(|| {
                Error::format(path, FormatProblem::BadValue, "corrupt LZF-compressed data")
            })?;
            out = Out::new(&plan, 0);
            let mut starts = Vec::with_capacity(h.fields.len());
            let mut o = 0usize;
            for f in &h.fields {
                starts.push(o);
                o += f.size * f.count * n;
            }
            if n > 0 {
                decode_binary(&plan, &h, &mut out, |fi, c| {
                    let f = &h.fields[fi];
                    (
                        &raw[starts[fi]..starts[fi] + n * f.size * f.count],
                        f.size * f.count,
                        c * f.size,
                    )
                });
            }
            if body.len() > 8 + csize {
                report.warn(format!(
                    "ignored {} bytes after the compressed data",
                    body.len() - 8 - csize
                ));
            }
        }
    }

    let [x, y, z] = out.coords;
    let mut cloud = PointCloud::from_positions(super::common::positions_from(x, y, z));
    if plan.has_normals {
        let [a, b, c] = out.normals;
        cloud.normals = Some(
            a.into_iter()
                .zip(b)
                .zip(c)
                .map(|((a, b), c)| nalgebra::Vector3::new(a, b, c))
                .collect(),
        );
    }
    if plan.has_color {
        let ch = |v: u32, s: u32| ((v >> s) & 0xff) as f32 / 255.0;
        cloud.colors = Some(
            out.packed
                .iter()
                .map(|&v| [ch(v, 16), ch(v, 8), ch(v, 0)])
                .collect(),
        );
        if plan.has_alpha {
            cloud.alpha = Some(out.packed.iter().map(|&v| ch(v, 24)).collect());
        }
        cloud.color_depth = ColorDepth::U8;
    }
    cloud.properties = plan
        .prop_names
        .into_iter()
        .zip(out.props)
        .map(|((name, _), values)| Property { name, values })
        .collect();
    cloud
        .validate()
        .map_err(|e| Error::format(path, FormatProblem::BadHeader, e.to_string()))?;
    apply_non_finite(path, &mut cloud, opts.non_finite, &mut report)?;
    Ok((cloud, report))
}

// ---------------------------------------------------------------------------
// LZF
// ---------------------------------------------------------------------------

/// Decompresses LZF data (liblzf format, as used by PCL) that must expand to
/// exactly `out_len` bytes; `None` if the data are corrupt.
pub(crate) fn lzf_decompress(input: &[u8], out_len: usize) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(out_len);
    let mut i = 0;
    while i < input.len() {
        let ctrl = input[i] as usize;
        i += 1;
        if ctrl < 32 {
            let len = ctrl + 1;
            if i + len > input.len() || out.len() + len > out_len {
                return None;
            }
            out.extend_from_slice(&input[i..i + len]);
            i += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                len += *input.get(i)? as usize;
                i += 1;
            }
            len += 2;
            let back = ((ctrl & 0x1f) << 8) + *input.get(i)? as usize + 1;
            i += 1;
            if back > out.len() || out.len() + len > out_len {
                return None;
            }
            let start = out.len() - back;
            for k in 0..len {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    (out.len() == out_len).then_some(out)
}

/// Compresses with LZF (liblzf-compatible output).
pub(crate) fn lzf_compress(input: &[u8]) -> Vec<u8> {
    const HLOG: u32 = 14;
    let mut table = vec![0usize; 1 << HLOG];
    let mut out = Vec::with_capacity(input.len() + input.len() / 32 + 16);
    let flush = |out: &mut Vec<u8>, lit: &[u8]| {
        for chunk in lit.chunks(32) {
            out.push((chunk.len() - 1) as u8);
            out.extend_from_slice(chunk);
        }
    };
    let n = input.len();
    let (mut i, mut lit_start) = (0usize, 0usize);
    while i + 2 < n {
        let h =
            ((u32::from(input[i]) << 16 | u32::from(input[i + 1]) << 8 | u32::from(input[i + 2]))
                .wrapping_mul(2654435761)
                >> (32 - HLOG)) as usize;
        let cand = table[h];
        table[h] = i + 1;
        if cand > 0 {
            let r = cand - 1;
            let off = i - r - 1;
            if off < 8192 && input[r..r + 3] == input[i..i + 3] {
                let max = (n - i).min(264);
                let mut len = 3;
                while len < max && input[r + len] == input[i + len] {
                    len += 1;
                }
                flush(&mut out, &input[lit_start..i]);
                let l = len - 2;
                if l < 7 {
                    out.push(((l << 5) | (off >> 8)) as u8);
                } else {
                    out.push(((7 << 5) | (off >> 8)) as u8);
                    out.push((l - 7) as u8);
                }
                out.push((off & 0xff) as u8);
                i += len;
                lit_start = i;
                continue;
            }
        }
        i += 1;
    }
    flush(&mut out, &input[lit_start..]);
    out
}

// ---------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------

/// One written column.
enum WCol<'a> {
    Pos(usize, Kind),
    Normal(usize, Kind),
    Packed(bool),
    Prop(&'a PropertyValues),
}

impl WCol<'_> {
    fn kind(&self) -> Kind {
        match self {
            WCol::Pos(_, k) | WCol::Normal(_, k) => *k,
            WCol::Packed(_) => Kind::U32,
            WCol::Prop(v) => Kind::of_values(v),
        }
    }
    fn value(&self, c: &PointCloud, i: usize) -> Num {
        match self {
            WCol::Pos(k, kind) => f_num(c.positions[i][*k], *kind),
            WCol::Normal(k, kind) => f_num(c.normals.as_ref().expect("checked")[i][*k], *kind),
            WCol::Packed(alpha) => {
                let ch = |v: f32| match color_num(v, Kind::U8) {
                    Num::U8(b) => u32::from(b),
                    _ => 0,
                };
                let [r, g, b] = c.colors.as_ref().expect("checked")[i];
                let a = if *alpha {
                    ch(c.alpha.as_ref().expect("checked")[i])
                } else {
                    0
                };
                Num::U32(a << 24 | ch(r) << 16 | ch(g) << 8 | ch(b))
            }
            WCol::Prop(v) => Num::of(v, i),
        }
    }
}

fn type_char(k: Kind) -> char {
    match k {
        Kind::I8 | Kind::I16 | Kind::I32 => 'I',
        Kind::U8 | Kind::U16 | Kind::U32 => 'U',
        Kind::F32 | Kind::F64 => 'F',
    }
}

/// Encodes a cloud as PCD bytes.
pub fn to_pcd_bytes(
    cloud: &PointCloud,
    encoding: PcdEncoding,
    comments: &[String],
) -> Result<Vec<u8>> {
    cloud.validate()?;
    let mut cols: Vec<(String, WCol)> = Vec::new();
    let pk = vector_kind(cloud.positions.iter().map(|p| &p.coords));
    for (k, n) in ["x", "y", "z"].into_iter().enumerate() {
        cols.push((n.into(), WCol::Pos(k, pk)));
    }
    if let Some(nv) = &cloud.normals {
        let nk = vector_kind(nv.iter());
        for (k, n) in ["normal_x", "normal_y", "normal_z"].into_iter().enumerate() {
            cols.push((n.into(), WCol::Normal(k, nk)));
        }
    }
    let alpha_prop;
    if cloud.colors.is_some() {
        let a = cloud.alpha.is_some();
        cols.push((if a { "rgba" } else { "rgb" }.into(), WCol::Packed(a)));
    } else if let Some(a) = &cloud.alpha {
        alpha_prop = PropertyValues::F32(a.clone());
        cols.push(("alpha".into(), WCol::Prop(&alpha_prop)));
    }
    let standard: Vec<String> = cols.iter().map(|(n, _)| n.clone()).collect();
    for p in &cloud.properties {
        if p.name.is_empty() || p.name.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(Error::InvalidInput(format!(
                "property name `{}` cannot be written to PCD (empty, or contains whitespace)",
                p.name
            )));
        }
        if standard.contains(&p.name) {
            return Err(Error::InvalidInput(format!(
                "property `{}` collides with a standard PCD field written for the cloud",
                p.name
            )));
        }
        cols.push((p.name.clone(), WCol::Prop(&p.values)));
    }
    let n = cloud.len();
    let mut out = Vec::new();
    let mut head = String::from("# .PCD v0.7 - Point Cloud Data file format\n");
    for c in comments {
        head.push_str(&format!("# {}\n", one_line(c)));
    }
    let join =
        |f: &dyn Fn(&WCol) -> String| cols.iter().map(|(_, c)| f(c)).collect::<Vec<_>>().join(" ");
    head.push_str("VERSION 0.7\n");
    head.push_str(&format!(
        "FIELDS {}\n",
        cols.iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>()
            .join(" ")
    ));
    head.push_str(&format!(
        "SIZE {}\n",
        join(&|c| c.kind().size().to_string())
    ));
    head.push_str(&format!(
        "TYPE {}\n",
        join(&|c| type_char(c.kind()).to_string())
    ));
    head.push_str(&format!("COUNT {}\n", join(&|_| "1".to_string())));
    head.push_str(&format!(
        "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
    ));
    head.push_str(match encoding {
        PcdEncoding::Ascii => "DATA ascii\n",
        PcdEncoding::Binary => "DATA binary\n",
        PcdEncoding::BinaryCompressed => "DATA binary_compressed\n",
    });
    out.extend_from_slice(head.as_bytes());
    match encoding {
        PcdEncoding::Ascii => {
            for i in 0..n {
                for (j, (_, c)) in cols.iter().enumerate() {
                    if j > 0 {
                        out.push(b' ');
                    }
                    c.value(cloud, i).write_ascii(&mut out);
                }
                out.push(b'\n');
            }
        }
        PcdEncoding::Binary => {
            for i in 0..n {
                for (_, c) in &cols {
                    c.value(cloud, i).write_bin(&mut out, false);
                }
            }
        }
        PcdEncoding::BinaryCompressed => {
            let mut raw = Vec::new();
            for (_, c) in &cols {
                for i in 0..n {
                    c.value(cloud, i).write_bin(&mut raw, false);
                }
            }
            let packed = lzf_compress(&raw);
            let too_big = |what| {
                Error::InvalidInput(format!(
                    "cloud too large for binary_compressed PCD ({what})"
                ))
            };
            out.extend_from_slice(
                &u32::try_from(packed.len())
                    .map_err(|_| too_big("compressed"))?
                    .to_le_bytes(),
            );
            out.extend_from_slice(
                &u32::try_from(raw.len())
                    .map_err(|_| too_big("uncompressed"))?
                    .to_le_bytes(),
            );
            out.extend_from_slice(&packed);
        }
    }
    Ok(out)
}

/// Writes a cloud as PCD v0.7 (see the [module docs](self)) atomically,
/// refusing to overwrite `opts.protect`; `opts.comments` become `#` lines
/// (`opts.encoding` is not used: the PCD encoding is `encoding`).
pub fn write_pcd(
    path: &Path,
    cloud: &PointCloud,
    encoding: PcdEncoding,
    opts: &WriteOptions,
) -> Result<()> {
    let bytes = to_pcd_bytes(cloud, encoding, &opts.comments)?;
    write_atomic(path, &opts.protect, |w| w.write_all(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lzf_round_trip_and_corruption() {
        let data: Vec<u8> = (0..20000u32)
            .flat_map(|i| ((i / 7) as u16).to_le_bytes())
            .collect();
        let c = lzf_compress(&data);
        assert!(c.len() < data.len() / 2, "compresses repetitive data");
        assert_eq!(lzf_decompress(&c, data.len()).unwrap(), data);
        assert_eq!(lzf_decompress(&c, data.len() + 1), None);
        assert_eq!(lzf_decompress(&[0xff], 10), None);
        // A back reference before the start.
        assert_eq!(lzf_decompress(&[0x20, 0x05], 3), None);
        // Literal "ab" then a reference copying 3 bytes from 2 back: "ababa".
        assert_eq!(
            lzf_decompress(&[0x01, b'a', b'b', 0x20, 0x01], 5).unwrap(),
            b"ababa"
        );
        let empty = lzf_compress(&[]);
        assert_eq!(lzf_decompress(&empty, 0).unwrap(), Vec::<u8>::new());
        let random: Vec<u8> = (0..5000u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        assert_eq!(
            lzf_decompress(&lzf_compress(&random), random.len()).unwrap(),
            random
        );
    }
}
