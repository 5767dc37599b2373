//! PLY (Stanford polygon file) reading and writing.
//!
//! The header is parsed here (strictly, with typed errors, into `ply-rs`'s
//! [`Header`] types) and written with `ply-rs`'s header writer. Bodies are
//! decoded by this module, not by `ply-rs`: the whole file is read into
//! memory and, for binary elements without list properties (the vertex
//! element of nearly every cloud), each property is decoded as a column
//! straight from the buffer at a fixed stride. Elements with lists (faces)
//! and ASCII bodies go through a row decoder that checks every value.
//!
//! Reading: `format ascii | binary_little_endian | binary_big_endian 1.0`;
//! scalar types `char uchar short ushort int uint float double` and their
//! `int8 ... float64` spellings. The `vertex` element must have scalar `x`,
//! `y` and `z` (any type). Recognised vertex properties: `nx ny nz` or
//! `normal_x normal_y normal_z` (normals); `red green blue`,
//! `diffuse_red diffuse_green diffuse_blue` or `r g b` of type `uchar`,
//! `ushort`, `float` or `double` (colours, with
//! [`ColorDepth`] from the type of red) and `alpha`
//! / `diffuse_alpha` / `a`. Every other scalar vertex property becomes a
//! [`Property`] with its name and type; vertex list properties are skipped
//! with a warning. The `face` element's `vertex_indices` (or `vertex_index`)
//! list, of any integer types, gives polygons that are fan-triangulated
//! (`[v0, vk, vk+1]`); its other scalar properties become face properties,
//! repeated for each triangle of a polygon. Polygons with fewer than three
//! vertices are dropped (counted in [`ReadReport::dropped_faces`]). Any other
//! element is skipped with a warning. Comments are returned in
//! [`ReadReport::comments`].
//!
//! An ASCII body must have one element per line (blank lines are ignored)
//! with exactly the declared values; data after the last element is an
//! error. Trailing bytes after a binary body are ignored with a warning.

use std::path::Path;

use ply_rs::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Header, PropertyDef, PropertyType, ScalarType,
    Version,
};

use super::common::{
    apply_non_finite_mesh, check_available, check_limit, color_num, column3, column_color,
    column_f64, column_values, excerpt, f_num, positions_from, vector_kind, Kind, Num,
};
use super::{one_line, write_atomic, Format, ReadOptions, ReadReport, WriteOptions};
use crate::cloud::{ColorDepth, Mesh, PointCloud, Property, PropertyValues};
use crate::error::{Error, FormatProblem, Result};
use crate::io::PlyEncoding;

/// Parses a complete PLY file held in memory (the path in errors and in the
/// report is `<memory>`). Faces are read; see the [module docs](self).
pub fn parse_ply_bytes(bytes: &[u8], opts: &ReadOptions) -> Result<(Mesh, ReadReport)> {
    parse(bytes, Path::new("<memory>"), opts, true)
}

/// Parses the header of a PLY file held in memory. Returns the header and
/// the offset of the first body byte.
pub fn parse_ply_header(bytes: &[u8]) -> Result<(Header, usize)> {
    parse_header(bytes, Path::new("<memory>"), u64::MAX).map(|h| (h.header, h.body_start))
}

/// The `ply-rs` scalar type of a property kind.
fn scalar_type(kind: Kind) -> ScalarType {
    match kind {
        Kind::I8 => ScalarType::Char,
        Kind::U8 => ScalarType::UChar,
        Kind::I16 => ScalarType::Short,
        Kind::U16 => ScalarType::UShort,
        Kind::I32 => ScalarType::Int,
        Kind::U32 => ScalarType::UInt,
        Kind::F32 => ScalarType::Float,
        Kind::F64 => ScalarType::Double,
    }
}

fn kind_of(t: &ScalarType) -> Kind {
    match t {
        ScalarType::Char => Kind::I8,
        ScalarType::UChar => Kind::U8,
        ScalarType::Short => Kind::I16,
        ScalarType::UShort => Kind::U16,
        ScalarType::Int => Kind::I32,
        ScalarType::UInt => Kind::U32,
        ScalarType::Float => Kind::F32,
        ScalarType::Double => Kind::F64,
    }
}

fn parse_scalar_type(s: &str) -> Option<ScalarType> {
    Some(match s {
        "char" | "int8" => ScalarType::Char,
        "uchar" | "uint8" => ScalarType::UChar,
        "short" | "int16" => ScalarType::Short,
        "ushort" | "uint16" => ScalarType::UShort,
        "int" | "int32" => ScalarType::Int,
        "uint" | "uint32" => ScalarType::UInt,
        "float" | "float32" => ScalarType::Float,
        "double" | "float64" => ScalarType::Double,
        _ => return None,
    })
}

// ---------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------

struct ParsedHeader {
    header: Header,
    /// Element definitions in file order (the `Header` map keeps the order
    /// too; this avoids clones while decoding).
    elements: Vec<ElementDef>,
    body_start: usize,
    /// Number of header lines (for line numbers in ASCII body errors).
    header_lines: usize,
}

fn parse_header(bytes: &[u8], path: &Path, max_elements: u64) -> Result<ParsedHeader> {
    let bad = |detail: String| Error::format(path, FormatProblem::BadHeader, detail);
    let first_nl = bytes.iter().take(8).position(|&b| b == b'\n');
    let magic_ok = match first_nl {
        Some(i) => {
            let l = &bytes[..i];
            l.strip_suffix(b"\r").unwrap_or(l).trim_ascii_end() == b"ply"
        }
        None => false,
    };
    if !magic_ok {
        return Err(Error::format(
            path,
            FormatProblem::NotThisFormat,
            format!(
                "a PLY file starts with the line `ply`, this one with `{}`",
                excerpt(bytes.split(|&b| b == b'\n').next().unwrap_or(b""))
            ),
        ));
    }
    let mut pos = first_nl.unwrap_or(0) + 1;
    let mut line_no = 1usize;
    let mut format: Option<(Encoding, Version)> = None;
    let mut comments = Vec::new();
    let mut obj_infos = Vec::new();
    let mut elements: Vec<ElementDef> = Vec::new();
    loop {
        let Some(len) = bytes[pos..].iter().position(|&b| b == b'\n') else {
            // `end_header` as the very last bytes: a valid file with an
            // empty body.
            if bytes[pos..].trim_ascii() == b"end_header" {
                pos = bytes.len();
                line_no += 1;
                break;
            }
            return Err(Error::format(
                path,
                FormatProblem::Truncated,
                format!(
                    "the file ends inside the header (line {}, no `end_header`)",
                    line_no + 1
                ),
            ));
        };
        let raw = &bytes[pos..pos + len];
        pos += len + 1;
        line_no += 1;
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let line = std::str::from_utf8(raw)
            .map_err(|_| bad(format!("header line {line_no} is not valid UTF-8")))?;
        let mut toks = line.split_ascii_whitespace();
        let Some(keyword) = toks.next() else { continue };
        let rest: Vec<&str> = toks.collect();
        match keyword {
            "end_header" => break,
            "comment" => {
                let c = line.trim_start();
                let c = c.strip_prefix("comment").unwrap_or(c);
                comments.push(
                    c.strip_prefix([' ', '\t'])
                        .unwrap_or(c)
                        .trim_end()
                        .to_string(),
                );
            }
            "obj_info" => obj_infos.push(rest.join(" ")),
            "format" => {
                let (enc, ver) = match rest.as_slice() {
                    [enc, ver] => (*enc, *ver),
                    _ => {
                        return Err(bad(format!(
                            "line {line_no}: expected `format <encoding> 1.0`, found `{line}`"
                        )))
                    }
                };
                let enc = match enc {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::BinaryLittleEndian,
                    "binary_big_endian" => Encoding::BinaryBigEndian,
                    other => {
                        return Err(Error::format(
                            path,
                            FormatProblem::Unsupported,
                            format!("line {line_no}: unknown encoding `{other}` (expected ascii, binary_little_endian or binary_big_endian)"),
                        ))
                    }
                };
                let version = parse_version(ver)
                    .ok_or_else(|| bad(format!("line {line_no}: bad version `{ver}`")))?;
                if let Some((e, v)) = &format {
                    if *e != enc || *v != version {
                        return Err(bad(format!(
                            "line {line_no}: a second, different `format` line"
                        )));
                    }
                }
                format = Some((enc, version));
            }
            "element" => {
                let [name, count] = rest.as_slice() else {
                    return Err(bad(format!(
                        "line {line_no}: expected `element <name> <count>`, found `{line}`"
                    )));
                };
                let count: u64 = count.parse().map_err(|_| {
                    if !count.is_empty() && count.bytes().all(|b| b.is_ascii_digit()) {
                        Error::format(
                            path,
                            FormatProblem::TooLarge,
                            format!("line {line_no}: element count {count} is too large"),
                        )
                    } else {
                        bad(format!(
                            "line {line_no}: element count `{count}` is not a non-negative integer"
                        ))
                    }
                })?;
                check_limit(path, &format!("element `{name}`"), count, max_elements)?;
                if elements.iter().any(|e| e.name == *name) {
                    return Err(bad(format!(
                        "line {line_no}: element `{name}` is declared twice"
                    )));
                }
                let mut e = ElementDef::new(name.to_string());
                e.count = usize::try_from(count).map_err(|_| {
                    Error::format(
                        path,
                        FormatProblem::TooLarge,
                        format!("line {line_no}: element count {count} is too large"),
                    )
                })?;
                elements.push(e);
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(bad(format!(
                        "line {line_no}: `property` before any `element`"
                    )));
                };
                let ty_err = |t: &str| bad(format!("line {line_no}: unknown property type `{t}`"));
                let (data_type, name) = match rest.as_slice() {
                    ["list", count_ty, item_ty, name] => {
                        let c = parse_scalar_type(count_ty).ok_or_else(|| ty_err(count_ty))?;
                        let i = parse_scalar_type(item_ty).ok_or_else(|| ty_err(item_ty))?;
                        if kind_of(&c).is_float() {
                            return Err(bad(format!("line {line_no}: a list count cannot be of type `{count_ty}`")));
                        }
                        (PropertyType::List(c, i), *name)
                    }
                    [ty, name] if *ty != "list" => {
                        (PropertyType::Scalar(parse_scalar_type(ty).ok_or_else(|| ty_err(ty))?), *name)
                    }
                    _ => return Err(bad(format!("line {line_no}: expected `property <type> <name>` or `property list <count type> <item type> <name>`, found `{line}`"))),
                };
                if element.properties.contains_key(name) {
                    return Err(bad(format!(
                        "line {line_no}: property `{name}` of element `{}` is declared twice",
                        element.name
                    )));
                }
                element
                    .properties
                    .add(PropertyDef::new(name.to_string(), data_type));
            }
            "ply" => return Err(bad(format!("line {line_no}: unexpected second `ply` line"))),
            other => {
                return Err(bad(format!(
                    "line {line_no}: unknown header keyword `{}`",
                    excerpt(other.as_bytes())
                )))
            }
        }
    }
    let Some((encoding, version)) = format else {
        return Err(bad("the header has no `format` line".into()));
    };
    let mut header = Header::new();
    header.encoding = encoding;
    header.version = version;
    header.comments = comments;
    header.obj_infos = obj_infos;
    for e in &elements {
        header.elements.add(e.clone());
    }
    Ok(ParsedHeader {
        header,
        elements,
        body_start: pos,
        header_lines: line_no,
    })
}

fn parse_version(s: &str) -> Option<Version> {
    let (maj, min) = s.split_once('.').unwrap_or((s, "0"));
    Some(Version {
        major: maj.parse().ok()?,
        minor: min.parse().ok()?,
    })
}

// ---------------------------------------------------------------------------
// Decoding plan
// ---------------------------------------------------------------------------

/// Where the values of one property go.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    /// Ignored.
    Skip,
    /// Into sink `i`.
    Sink(usize),
    /// The face's vertex index list.
    Indices,
}

/// A growing output column.
enum Sink {
    F64(Vec<f64>),
    Color(Vec<f32>),
    Values(PropertyValues),
    /// Decoded directly into a grouped attribute (see [`Direct`]).
    Done,
}

/// Vertex attributes decoded in one pass by the binary fast path.
#[derive(Default)]
struct Direct {
    positions: Option<Vec<nalgebra::Point3<f64>>>,
    normals: Option<Vec<nalgebra::Vector3<f64>>>,
    colors: Option<Vec<[f32; 3]>>,
}

impl Sink {
    fn push(&mut self, v: Num) {
        match self {
            Sink::F64(c) => c.push(v.to_f64()),
            Sink::Color(c) => c.push(v.to_color()),
            Sink::Values(c) => v.push_to(c),
            Sink::Done => {}
        }
    }
    fn reserve(&mut self, n: usize) {
        match self {
            Sink::F64(c) => c.reserve(n),
            Sink::Color(c) => c.reserve(n),
            Sink::Values(c) => reserve_values(c, n),
            Sink::Done => {}
        }
    }
    fn into_f64(self) -> Vec<f64> {
        match self {
            Sink::F64(v) => v,
            _ => unreachable!("planned as f64"),
        }
    }
    fn into_color(self) -> Vec<f32> {
        match self {
            Sink::Color(v) => v,
            _ => unreachable!("planned as colour"),
        }
    }
    fn into_values(self) -> PropertyValues {
        match self {
            Sink::Values(v) => v,
            _ => unreachable!("planned as values"),
        }
    }
}

/// What the vertex element's sinks mean.
struct VertexPlan {
    coords: [usize; 3],
    normals: Option<[usize; 3]>,
    colors: Option<[usize; 3]>,
    alpha: Option<usize>,
    depth: ColorDepth,
    props: Vec<(String, usize)>,
}

/// What the face element's sinks mean.
struct FacePlan {
    props: Vec<(String, usize)>,
}

fn reserve_values(v: &mut PropertyValues, n: usize) {
    match v {
        PropertyValues::I8(v) => v.reserve(n),
        PropertyValues::U8(v) => v.reserve(n),
        PropertyValues::I16(v) => v.reserve(n),
        PropertyValues::U16(v) => v.reserve(n),
        PropertyValues::I32(v) => v.reserve(n),
        PropertyValues::U32(v) => v.reserve(n),
        PropertyValues::F32(v) => v.reserve(n),
        PropertyValues::F64(v) => v.reserve(n),
    }
}

fn scalar_kind(p: Option<&PropertyDef>) -> Option<Kind> {
    match &p?.data_type {
        PropertyType::Scalar(t) => Some(kind_of(t)),
        PropertyType::List(..) => None,
    }
}

fn is_color_kind(k: Kind) -> bool {
    matches!(k, Kind::U8 | Kind::U16 | Kind::F32 | Kind::F64)
}

fn plan_vertex(
    path: &Path,
    e: &ElementDef,
    roles: &mut [Role],
    sinks: &mut Vec<Sink>,
    report: &mut ReadReport,
) -> Result<VertexPlan> {
    let index_of = |name: &str| e.properties.keys().position(|k| k == name);
    let mut add = |roles: &mut [Role], name: &str, sink: Sink| -> usize {
        let i = index_of(name).expect("planned property exists");
        sinks.push(sink);
        roles[i] = Role::Sink(sinks.len() - 1);
        sinks.len() - 1
    };
    let mut coords = [0; 3];
    for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
        match e.properties.get(name).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(_)) => {
                coords[k] = add(roles, name, Sink::F64(Vec::new()));
            }
            Some(PropertyType::List(..)) => {
                return Err(Error::format(
                    path,
                    FormatProblem::MissingProperty,
                    format!("vertex property `{name}` is a list, not a coordinate"),
                ))
            }
            None => {
                return Err(Error::format(
                    path,
                    FormatProblem::MissingProperty,
                    format!("the vertex element has no `{name}` property"),
                ))
            }
        }
    }
    let find_set = |sets: &[[&'static str; 3]], ok: &dyn Fn(Kind) -> bool| {
        sets.iter().copied().find(|s| {
            s.iter()
                .all(|n| scalar_kind(e.properties.get(*n)).is_some_and(ok))
        })
    };
    let normals = find_set(
        &[["nx", "ny", "nz"], ["normal_x", "normal_y", "normal_z"]],
        &|_| true,
    )
    .map(|s| s.map(|name| add(roles, name, Sink::F64(Vec::new()))));
    let color_sets = [
        ["red", "green", "blue"],
        ["diffuse_red", "diffuse_green", "diffuse_blue"],
        ["r", "g", "b"],
    ];
    let set = find_set(&color_sets, &is_color_kind);
    let mut depth_kind = None;
    let colors = set.map(|s| {
        depth_kind = scalar_kind(e.properties.get(s[0]));
        s.map(|name| add(roles, name, Sink::Color(Vec::new())))
    });
    let alpha_names: &[&str] = match set {
        Some(s) if s[0] == "diffuse_red" => &["diffuse_alpha", "alpha"],
        Some(s) if s[0] == "r" => &["a", "alpha"],
        _ => &["alpha", "diffuse_alpha"],
    };
    let alpha = alpha_names
        .iter()
        .find(|name| scalar_kind(e.properties.get(**name)).is_some_and(is_color_kind))
        .map(|name| {
            if depth_kind.is_none() {
                depth_kind = scalar_kind(e.properties.get(*name));
            }
            add(roles, name, Sink::Color(Vec::new()))
        });
    let depth = match depth_kind {
        Some(Kind::U16) => ColorDepth::U16,
        Some(Kind::F32 | Kind::F64) => ColorDepth::F32,
        _ => ColorDepth::U8,
    };
    let mut props = Vec::new();
    for (i, p) in e.properties.values().enumerate() {
        if roles[i] != Role::Skip {
            continue;
        }
        match &p.data_type {
            PropertyType::Scalar(t) => {
                sinks.push(Sink::Values(kind_of(t).empty_values(0)));
                roles[i] = Role::Sink(sinks.len() - 1);
                props.push((p.name.clone(), sinks.len() - 1));
            }
            PropertyType::List(..) => {
                report.warn(format!("skipped vertex list property `{}`", p.name));
            }
        }
    }
    Ok(VertexPlan {
        coords,
        normals,
        colors,
        alpha,
        depth,
        props,
    })
}

fn plan_face(
    path: &Path,
    e: &ElementDef,
    roles: &mut [Role],
    sinks: &mut Vec<Sink>,
    report: &mut ReadReport,
) -> Result<Option<FacePlan>> {
    let idx = e.properties.values().position(|p| {
        (p.name == "vertex_indices" || p.name == "vertex_index")
            && matches!(p.data_type, PropertyType::List(..))
    });
    let Some(idx) = idx else {
        report.warn("skipped the `face` element: it has no `vertex_indices` list");
        return Ok(None);
    };
    if let PropertyType::List(_, t) = &e.properties.values().nth(idx).expect("found").data_type {
        if kind_of(t).is_float() {
            return Err(Error::format(
                path,
                FormatProblem::Unsupported,
                "face vertex indices of a floating-point type",
            ));
        }
    }
    roles[idx] = Role::Indices;
    let mut props = Vec::new();
    for (i, p) in e.properties.values().enumerate() {
        if i == idx {
            continue;
        }
        match &p.data_type {
            PropertyType::Scalar(t) => {
                sinks.push(Sink::Values(kind_of(t).empty_values(0)));
                roles[i] = Role::Sink(sinks.len() - 1);
                props.push((p.name.clone(), sinks.len() - 1));
            }
            PropertyType::List(..) => {
                report.warn(format!("skipped face list property `{}`", p.name));
            }
        }
    }
    Ok(Some(FacePlan { props }))
}

// ---------------------------------------------------------------------------
// Row decoding (ASCII, and binary elements with lists)
// ---------------------------------------------------------------------------

type RowResult<T> = std::result::Result<T, (FormatProblem, String)>;

trait Source {
    fn begin(&mut self) -> RowResult<()>;
    fn scalar(&mut self, kind: Kind) -> RowResult<Num>;
    fn skip(&mut self, kind: Kind) -> RowResult<()>;
    /// Reads a list count and checks the list can be present.
    fn list_len(&mut self, count: Kind, item: Kind) -> RowResult<usize>;
    fn end(&mut self) -> RowResult<()>;
}

struct Bin<'a> {
    data: &'a [u8],
    pos: usize,
    big: bool,
}

impl Bin<'_> {
    fn need(&self, n: usize) -> RowResult<()> {
        if self.data.len() - self.pos < n {
            Err((
                FormatProblem::Truncated,
                "the file ends inside this element".into(),
            ))
        } else {
            Ok(())
        }
    }
}

impl Source for Bin<'_> {
    fn begin(&mut self) -> RowResult<()> {
        Ok(())
    }
    fn scalar(&mut self, kind: Kind) -> RowResult<Num> {
        self.need(kind.size())?;
        let v = Num::read(&self.data[self.pos..], kind, self.big);
        self.pos += kind.size();
        Ok(v)
    }
    fn skip(&mut self, kind: Kind) -> RowResult<()> {
        self.need(kind.size())?;
        self.pos += kind.size();
        Ok(())
    }
    fn list_len(&mut self, count: Kind, item: Kind) -> RowResult<usize> {
        let n = self.scalar(count)?.to_i64().unwrap_or(-1);
        if n < 0 {
            return Err((FormatProblem::BadValue, format!("negative list length {n}")));
        }
        let bytes = (n as u64).saturating_mul(item.size() as u64);
        if bytes > (self.data.len() - self.pos) as u64 {
            return Err((
                FormatProblem::Truncated,
                format!("a list of {n} values does not fit in the rest of the file"),
            ));
        }
        Ok(n as usize)
    }
    fn end(&mut self) -> RowResult<()> {
        Ok(())
    }
}

struct Ascii<'a> {
    data: &'a [u8],
    pos: usize,
    line_no: usize,
    line: &'a [u8],
    cpos: usize,
}

impl<'a> Ascii<'a> {
    fn token(&mut self) -> RowResult<&'a [u8]> {
        let line = self.line;
        let mut i = self.cpos;
        while i < line.len() && line[i].is_ascii_whitespace() {
            i += 1;
        }
        if i == line.len() {
            return Err((
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "line {}: fewer values than the header declares",
                    self.line_no
                ),
            ));
        }
        let start = i;
        while i < line.len() && !line[i].is_ascii_whitespace() {
            i += 1;
        }
        self.cpos = i;
        Ok(&line[start..i])
    }

    /// Non-blank content after the last element, if any (its line number).
    fn trailing(&mut self) -> Option<usize> {
        for (n, l) in super::common::lines(self.data.get(self.pos..).unwrap_or(&[])) {
            if !l.trim_ascii().is_empty() {
                return Some(self.line_no + n);
            }
        }
        None
    }
}

impl Source for Ascii<'_> {
    fn begin(&mut self) -> RowResult<()> {
        loop {
            if self.pos >= self.data.len() {
                return Err((
                    FormatProblem::Truncated,
                    format!(
                        "the file ends (after line {}) before this element",
                        self.line_no
                    ),
                ));
            }
            let rest = &self.data[self.pos..];
            let len = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
            self.line = &rest[..len];
            self.pos += len + 1;
            self.line_no += 1;
            self.cpos = 0;
            if !self.line.trim_ascii().is_empty() {
                return Ok(());
            }
        }
    }
    fn scalar(&mut self, kind: Kind) -> RowResult<Num> {
        let t = self.token()?;
        Num::parse(t, kind).ok_or_else(|| {
            (
                FormatProblem::BadValue,
                format!(
                    "line {}: `{}` is not a valid {}",
                    self.line_no,
                    excerpt(t),
                    scalar_name(kind)
                ),
            )
        })
    }
    fn skip(&mut self, _kind: Kind) -> RowResult<()> {
        self.token().map(|_| ())
    }
    fn list_len(&mut self, count: Kind, _item: Kind) -> RowResult<usize> {
        let n = self.scalar(count)?.to_i64().unwrap_or(-1);
        if n < 0 {
            return Err((
                FormatProblem::BadValue,
                format!("line {}: negative list length {n}", self.line_no),
            ));
        }
        // Each value takes at least two bytes of the line (digit, separator).
        if n as u64 > (self.line.len() - self.cpos) as u64 / 2 + 1 {
            return Err((
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "line {}: a list of {n} values is longer than the line",
                    self.line_no
                ),
            ));
        }
        Ok(n as usize)
    }
    fn end(&mut self) -> RowResult<()> {
        if self.line[self.cpos..]
            .iter()
            .any(|b| !b.is_ascii_whitespace())
        {
            return Err((
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "line {}: more values than the header declares",
                    self.line_no
                ),
            ));
        }
        Ok(())
    }
}

fn scalar_name(kind: Kind) -> &'static str {
    match kind {
        Kind::I8 => "char",
        Kind::U8 => "uchar",
        Kind::I16 => "short",
        Kind::U16 => "ushort",
        Kind::I32 => "int",
        Kind::U32 => "uint",
        Kind::F32 => "float",
        Kind::F64 => "double",
    }
}

/// State of face decoding.
struct Faces {
    vertex_count: usize,
    tris: Vec<[u32; 3]>,
    dropped: usize,
}

/// Decodes all rows of one element through `src`.
fn decode_rows<S: Source>(
    src: &mut S,
    e: &ElementDef,
    roles: &[Role],
    sinks: &mut [Sink],
    faces: &mut Faces,
) -> std::result::Result<(), (usize, FormatProblem, String)> {
    let props: Vec<&PropertyDef> = e.properties.values().collect();
    // The count was checked against the bytes present, so this is bounded.
    for role in roles {
        if let Role::Sink(i) = role {
            sinks[*i].reserve(e.count);
        }
    }
    let mut row: Vec<(usize, Num)> = Vec::with_capacity(props.len());
    let mut idx: Vec<u32> = Vec::new();
    for r in 0..e.count {
        let fail = |(p, m): (FormatProblem, String)| (r, p, m);
        src.begin().map_err(fail)?;
        row.clear();
        let mut repeat = 1usize;
        for (p, role) in props.iter().zip(roles) {
            match (&p.data_type, role) {
                (PropertyType::Scalar(t), Role::Sink(s)) => {
                    row.push((*s, src.scalar(kind_of(t)).map_err(fail)?))
                }
                (PropertyType::Scalar(t), _) => src.skip(kind_of(t)).map_err(fail)?,
                (PropertyType::List(c, t), Role::Indices) => {
                    let (ck, ik) = (kind_of(c), kind_of(t));
                    let n = src.list_len(ck, ik).map_err(fail)?;
                    idx.clear();
                    for _ in 0..n {
                        let v = src.scalar(ik).map_err(fail)?.to_i64().unwrap_or(-1);
                        if v < 0 || v as u64 >= faces.vertex_count as u64 || v > u32::MAX as i64 {
                            return Err((
                                r,
                                FormatProblem::BadValue,
                                format!(
                                    "vertex index {v} is out of range (the file has {} vertices)",
                                    faces.vertex_count
                                ),
                            ));
                        }
                        idx.push(v as u32);
                    }
                    if idx.len() < 3 {
                        faces.dropped += 1;
                        repeat = 0;
                    } else {
                        repeat = idx.len() - 2;
                        for k in 1..idx.len() - 1 {
                            faces.tris.push([idx[0], idx[k], idx[k + 1]]);
                        }
                    }
                }
                (PropertyType::List(c, t), _) => {
                    let ik = kind_of(t);
                    let n = src.list_len(kind_of(c), ik).map_err(fail)?;
                    for _ in 0..n {
                        src.skip(ik).map_err(fail)?;
                    }
                }
            }
        }
        src.end().map_err(fail)?;
        for &(s, v) in &row {
            for _ in 0..repeat {
                sinks[s].push(v);
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------

/// Binary fast path for the vertex element: decodes positions, normals and
/// colours in one pass each, straight into their final vectors, and marks
/// their sinks [`Sink::Done`]. `data` holds exactly `e.count` rows.
fn decode_direct(
    e: &ElementDef,
    roles: &[Role],
    sinks: &mut [Sink],
    vp: &VertexPlan,
    data: &[u8],
    big: bool,
) -> Direct {
    let stride = data.len() / e.count.max(1);
    let n = e.count;
    // Offset and kind of the property feeding each sink.
    let mut at = vec![(0usize, Kind::U8); sinks.len()];
    let mut off = 0;
    for (p, role) in e.properties.values().zip(roles) {
        if let PropertyType::Scalar(t) = &p.data_type {
            if let Role::Sink(s) = role {
                at[*s] = (off, kind_of(t));
            }
            off += kind_of(t).size();
        }
    }
    let mut group = |ix: [usize; 3]| {
        for i in ix {
            sinks[i] = Sink::Done;
        }
        (ix.map(|i| at[i].0), ix.map(|i| at[i].1))
    };
    let (o, k) = group(vp.coords);
    let positions = column3(data, n, stride, o, k, big, |[x, y, z]| {
        nalgebra::Point3::new(x.to_f64(), y.to_f64(), z.to_f64())
    });
    let normals = vp.normals.map(|ix| {
        let (o, k) = group(ix);
        column3(data, n, stride, o, k, big, |[x, y, z]| {
            nalgebra::Vector3::new(x.to_f64(), y.to_f64(), z.to_f64())
        })
    });
    let colors = vp.colors.map(|ix| {
        let (o, k) = group(ix);
        column3(data, n, stride, o, k, big, |[r, g, b]| {
            [r.to_color(), g.to_color(), b.to_color()]
        })
    });
    Direct {
        positions: Some(positions),
        normals,
        colors,
    }
}

/// Minimum body bytes of one element: binary sizes of its scalars and list
/// counts; in ASCII one byte per value (a loose bound that only guards
/// allocations: the row decoder reports precise errors).
fn min_element_bytes(e: &ElementDef, ascii: bool) -> u64 {
    e.properties
        .values()
        .map(|p| match (&p.data_type, ascii) {
            (_, true) => 1,
            (PropertyType::Scalar(t), false) => kind_of(t).size() as u64,
            (PropertyType::List(c, _), false) => kind_of(c).size() as u64,
        })
        .sum()
}

/// The fixed row size of an element without lists.
fn fixed_stride(e: &ElementDef) -> Option<usize> {
    e.properties
        .values()
        .map(|p| match &p.data_type {
            PropertyType::Scalar(t) => Some(kind_of(t).size()),
            PropertyType::List(..) => None,
        })
        .sum()
}

/// Parses a PLY file in memory; `path` is used in messages only. With
/// `want_faces` false, decoding stops after the vertex element.
pub(crate) fn parse(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
    want_faces: bool,
) -> Result<(Mesh, ReadReport)> {
    let ph = parse_header(bytes, path, opts.max_elements)?;
    let mut report = ReadReport::new(path, Format::Ply);
    report.comments = ph.header.comments.clone();
    let body = &bytes[ph.body_start..];
    let ascii = ph.header.encoding == Encoding::Ascii;
    let big = ph.header.encoding == Encoding::BinaryBigEndian;

    // Refuse counts the body cannot hold, before allocating anything.
    let mut need: Option<u64> = Some(0);
    for e in &ph.elements {
        need = need.and_then(|n| {
            n.checked_add((e.count as u64).checked_mul(min_element_bytes(e, ascii))?)
        });
        check_available(
            path,
            &format!(
                "the {} `{}` elements declared in the header",
                e.count, e.name
            ),
            need,
            body.len(),
        )?;
    }

    let Some(vertex_pos) = ph.elements.iter().position(|e| e.name == "vertex") else {
        return Err(Error::format(
            path,
            FormatProblem::MissingProperty,
            "the file has no `vertex` element",
        ));
    };
    let vertex_count = ph.elements[vertex_pos].count;
    report.points_in_file = vertex_count;

    let mut sinks: Vec<Sink> = Vec::new();
    let mut vplan: Option<VertexPlan> = None;
    let mut fplan: Option<FacePlan> = None;
    let mut faces = Faces {
        vertex_count,
        tris: Vec::new(),
        dropped: 0,
    };
    let mut bin = Bin {
        data: body,
        pos: 0,
        big,
    };
    let mut asc = Ascii {
        data: body,
        pos: 0,
        line_no: ph.header_lines,
        line: b"",
        cpos: 0,
    };
    let mut stopped_early = false;
    let mut direct = Direct::default();
    for (ei, e) in ph.elements.iter().enumerate() {
        if !want_faces && ei > vertex_pos {
            stopped_early = true;
            if e.name == "face" {
                report.faces = e.count;
            }
            break;
        }
        let mut roles = vec![Role::Skip; e.properties.len()];
        if ei == vertex_pos {
            vplan = Some(plan_vertex(path, e, &mut roles, &mut sinks, &mut report)?);
        } else if e.name == "face" && fplan.is_none() {
            fplan = plan_face(path, e, &mut roles, &mut sinks, &mut report)?;
            if fplan.is_some() {
                report.faces = e.count;
                faces.tris.reserve(e.count);
            }
        } else {
            report.warn(format!(
                "skipped element `{}` ({} entries)",
                e.name, e.count
            ));
        }
        if e.properties.is_empty() || e.count == 0 {
            continue;
        }
        let stride = fixed_stride(e);
        let result = match (ascii, stride) {
            (false, Some(stride)) => {
                // Fast path: fixed-size binary rows, decoded column by column.
                let n = e.count;
                let len = n * stride; // no overflow: checked against the body above
                if body.len() - bin.pos < len {
                    return Err(Error::format(
                        path,
                        FormatProblem::Truncated,
                        format!(
                            "the file ends inside the {} `{}` elements ({len} bytes needed, {} left)",
                            n,
                            e.name,
                            body.len() - bin.pos
                        ),
                    ));
                }
                let data = &body[bin.pos..bin.pos + len];
                if let (true, Some(vp)) = (ei == vertex_pos, &vplan) {
                    direct = decode_direct(e, &roles, &mut sinks, vp, data, big);
                }
                let mut off = 0;
                for (p, role) in e.properties.values().zip(&roles) {
                    let PropertyType::Scalar(t) = &p.data_type else {
                        unreachable!("fixed stride has no lists")
                    };
                    let k = kind_of(t);
                    if let Role::Sink(s) = *role {
                        sinks[s] = match &sinks[s] {
                            Sink::Done => Sink::Done,
                            Sink::F64(_) => Sink::F64(column_f64(data, n, stride, off, k, big)),
                            Sink::Color(_) => {
                                Sink::Color(column_color(data, n, stride, off, k, big))
                            }
                            Sink::Values(_) => {
                                Sink::Values(column_values(data, n, stride, off, k, big))
                            }
                        };
                    }
                    off += k.size();
                }
                bin.pos += len;
                Ok(())
            }
            (false, None) => decode_rows(&mut bin, e, &roles, &mut sinks, &mut faces),
            (true, _) => decode_rows(&mut asc, e, &roles, &mut sinks, &mut faces),
        };
        result.map_err(|(row, problem, detail)| {
            Error::format(
                path,
                problem,
                format!("element `{}` number {row}: {detail}", e.name),
            )
        })?;
    }
    if !stopped_early {
        if ascii {
            if let Some(line) = asc.trailing() {
                return Err(Error::format(
                    path,
                    FormatProblem::HeaderBodyMismatch,
                    format!("data after the last declared element, at line {line}"),
                ));
            }
        } else if bin.pos < body.len() {
            report.warn(format!(
                "ignored {} bytes after the last declared element",
                body.len() - bin.pos
            ));
        }
    }
    if faces.dropped > 0 {
        report.warn(format!(
            "dropped {} faces with fewer than 3 vertices",
            faces.dropped
        ));
        report.dropped_faces = faces.dropped;
    }

    // Assemble.
    let vp = vplan.expect("vertex element planned");
    let mut taken: Vec<Option<Sink>> = sinks.into_iter().map(Some).collect();
    let mut take = |i: usize| taken[i].take().expect("each sink is used once");
    let positions = match direct.positions {
        Some(p) => p,
        None => {
            let [x, y, z] = vp.coords.map(|i| take(i).into_f64());
            positions_from(x, y, z)
        }
    };
    let mut cloud = PointCloud::from_positions(positions);
    cloud.normals = vp.normals.map(|ix| {
        if let Some(n) = direct.normals.take() {
            return n;
        }
        let [a, b, c] = ix.map(|i| take(i).into_f64());
        a.into_iter()
            .zip(b)
            .zip(c)
            .map(|((a, b), c)| nalgebra::Vector3::new(a, b, c))
            .collect()
    });
    cloud.colors = vp.colors.map(|ix| {
        if let Some(c) = direct.colors.take() {
            return c;
        }
        let [r, g, b] = ix.map(|i| take(i).into_color());
        r.into_iter()
            .zip(g)
            .zip(b)
            .map(|((r, g), b)| [r, g, b])
            .collect()
    });
    cloud.alpha = vp.alpha.map(|i| take(i).into_color());
    cloud.color_depth = vp.depth;
    cloud.properties = vp
        .props
        .into_iter()
        .map(|(name, i)| Property {
            name,
            values: take(i).into_values(),
        })
        .collect();
    let face_properties = fplan
        .map(|fp| {
            fp.props
                .into_iter()
                .map(|(name, i)| Property {
                    name,
                    values: take(i).into_values(),
                })
                .collect()
        })
        .unwrap_or_default();
    let mut mesh = Mesh {
        vertices: cloud,
        faces: faces.tris,
        face_properties,
    };
    report.triangles = mesh.faces.len();
    apply_non_finite_mesh(path, &mut mesh, opts.non_finite, &mut report)?;
    Ok((mesh, report))
}

// ---------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------

/// One written vertex column.
enum Col<'a> {
    Pos(usize, Kind),
    Normal(usize, Kind),
    Color(usize, Kind),
    Alpha(Kind),
    Prop(&'a PropertyValues),
}

fn check_name(name: &str, taken: &[&str], what: &str) -> Result<()> {
    if name.is_empty() || name.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(Error::InvalidInput(format!(
            "{what} name `{name}` cannot be written to PLY (empty, or contains whitespace)"
        )));
    }
    if taken.contains(&name) {
        return Err(Error::InvalidInput(format!(
            "{what} `{name}` collides with a standard PLY property written for the cloud"
        )));
    }
    Ok(())
}

fn depth_kind(d: ColorDepth) -> Kind {
    match d {
        ColorDepth::U8 => Kind::U8,
        ColorDepth::U16 => Kind::U16,
        ColorDepth::F32 => Kind::F32,
    }
}

fn vertex_columns(cloud: &PointCloud) -> Vec<(&str, Col<'_>)> {
    let pk = vector_kind(cloud.positions.iter().map(|p| &p.coords));
    let mut cols: Vec<(&str, Col)> = vec![
        ("x", Col::Pos(0, pk)),
        ("y", Col::Pos(1, pk)),
        ("z", Col::Pos(2, pk)),
    ];
    if let Some(n) = &cloud.normals {
        let nk = vector_kind(n.iter());
        cols.extend([
            ("nx", Col::Normal(0, nk)),
            ("ny", Col::Normal(1, nk)),
            ("nz", Col::Normal(2, nk)),
        ]);
    }
    let ck = depth_kind(cloud.color_depth);
    if cloud.colors.is_some() {
        cols.extend([
            ("red", Col::Color(0, ck)),
            ("green", Col::Color(1, ck)),
            ("blue", Col::Color(2, ck)),
        ]);
    }
    if cloud.alpha.is_some() {
        cols.push(("alpha", Col::Alpha(ck)));
    }
    for p in &cloud.properties {
        cols.push((p.name.as_str(), Col::Prop(&p.values)));
    }
    cols
}

fn col_kind(c: &Col) -> Kind {
    match c {
        Col::Pos(_, k) | Col::Normal(_, k) => *k,
        Col::Color(_, k) | Col::Alpha(k) => *k,
        Col::Prop(v) => Kind::of_values(v),
    }
}

fn col_value(c: &Col, cloud: &PointCloud, i: usize) -> Num {
    match c {
        Col::Pos(k, kind) => f_num(cloud.positions[i][*k], *kind),
        Col::Normal(k, kind) => f_num(cloud.normals.as_ref().expect("checked")[i][*k], *kind),
        Col::Color(k, kind) => color_num(cloud.colors.as_ref().expect("checked")[i][*k], *kind),
        Col::Alpha(kind) => color_num(cloud.alpha.as_ref().expect("checked")[i], *kind),
        Col::Prop(v) => Num::of(v, i),
    }
}

fn build_header(cloud: &PointCloud, mesh: Option<&Mesh>, opts: &WriteOptions) -> Result<Vec<u8>> {
    cloud.validate()?;
    if let Some(m) = mesh {
        m.validate()?;
    }
    let cols = vertex_columns(cloud);
    let standard: Vec<&str> = cols
        .iter()
        .filter(|(_, c)| !matches!(c, Col::Prop(_)))
        .map(|(n, _)| *n)
        .collect();
    let mut header = Header::new();
    header.encoding = match opts.encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => Encoding::BinaryBigEndian,
    };
    header.comments = opts.comments.iter().map(|c| one_line(c)).collect();
    let mut v = ElementDef::new("vertex".to_string());
    v.count = cloud.len();
    for (name, c) in &cols {
        if matches!(c, Col::Prop(_)) {
            check_name(name, &standard, "property")?;
        }
        v.properties.add(PropertyDef::new(
            name.to_string(),
            PropertyType::Scalar(scalar_type(col_kind(c))),
        ));
    }
    header.elements.add(v);
    if let Some(m) = mesh {
        let mut f = ElementDef::new("face".to_string());
        f.count = m.faces.len();
        let index_type = if cloud.len() > i32::MAX as usize {
            ScalarType::UInt
        } else {
            ScalarType::Int
        };
        f.properties.add(PropertyDef::new(
            "vertex_indices".to_string(),
            PropertyType::List(ScalarType::UChar, index_type),
        ));
        for p in &m.face_properties {
            check_name(
                &p.name,
                &["vertex_indices", "vertex_index"],
                "face property",
            )?;
            f.properties.add(PropertyDef::new(
                p.name.clone(),
                PropertyType::Scalar(scalar_type(Kind::of_values(&p.values))),
            ));
        }
        header.elements.add(f);
    }
    let mut buf = Vec::new();
    ply_rs::writer::Writer::<DefaultElement>::new()
        .write_header(&mut buf, &header)
        .map_err(|e| Error::InvalidInput(format!("cannot write PLY header: {e}")))?;
    Ok(buf)
}

fn write_body(
    cloud: &PointCloud,
    mesh: Option<&Mesh>,
    enc: PlyEncoding,
    out: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let cols = vertex_columns(cloud);
    let big = enc == PlyEncoding::BinaryBigEndian;
    let ascii = enc == PlyEncoding::Ascii;
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 20);
    let put = |buf: &mut Vec<u8>, v: Num, first: bool| {
        if ascii {
            if !first {
                buf.push(b' ');
            }
            v.write_ascii(buf);
        } else {
            v.write_bin(buf, big);
        }
    };
    for i in 0..cloud.len() {
        for (j, (_, c)) in cols.iter().enumerate() {
            put(&mut buf, col_value(c, cloud, i), j == 0);
        }
        if ascii {
            buf.push(b'\n');
        }
        if buf.len() >= (1 << 20) - 4096 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    if let Some(m) = mesh {
        let wide = cloud.len() > i32::MAX as usize;
        for (fi, f) in m.faces.iter().enumerate() {
            put(&mut buf, Num::U8(3), true);
            for &v in f {
                put(
                    &mut buf,
                    if wide {
                        Num::U32(v)
                    } else {
                        Num::I32(v as i32)
                    },
                    false,
                );
            }
            for p in &m.face_properties {
                put(&mut buf, Num::of(&p.values, fi), false);
            }
            if ascii {
                buf.push(b'\n');
            }
            if buf.len() >= (1 << 20) - 4096 {
                out.write_all(&buf)?;
                buf.clear();
            }
        }
    }
    out.write_all(&buf)
}

/// Writes `cloud` (with the faces of `mesh` if given) to `path` atomically.
pub(crate) fn write_mesh_parts(
    path: &Path,
    cloud: &PointCloud,
    mesh: Option<&Mesh>,
    opts: &WriteOptions,
) -> Result<()> {
    // Build the header first so that invalid input is reported as such.
    let header = build_header(cloud, mesh, opts)?;
    write_atomic(path, &opts.protect, |w| {
        w.write_all(&header)?;
        write_body(cloud, mesh, opts.encoding, w)
    })
}

/// Encodes a mesh (or, with no faces and `faces: false`, a cloud) as PLY
/// bytes in memory.
pub fn to_ply_bytes(mesh: &Mesh, with_faces: bool, opts: &WriteOptions) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let m = with_faces.then_some(mesh);
    let header = build_header(&mesh.vertices, m, opts)?;
    out.extend_from_slice(&header);
    write_body(&mesh.vertices, m, opts.encoding, &mut out).map_err(|e| Error::io("<memory>", e))?;
    Ok(out)
}
