//! Delimited-text point clouds: XYZ, TXT, CSV, PTS, ASC.
//!
//! One point per line; columns separated by spaces, tabs, commas or
//! semicolons. The column heuristic (header names, `label`, colours,
//! normals, `scalar_k`) is described in the [`io` module docs](super).
//! Values are parsed as `f64`; properties are `int` when every value is an
//! integer that fits, `double` otherwise.
//!
//! [`write_xyz`] writes a header line of names (`x y z nx ny nz r g b a
//! <properties>`) and one line per point, space separated, colours as
//! integers for 8- and 16-bit depth and as floats otherwise. Text does not
//! keep property types, so a write–read round trip preserves values but not
//! necessarily types.

use std::path::Path;

use super::common::{apply_non_finite, excerpt, lines, Num};
use super::{write_atomic, Format, ReadOptions, ReadReport, WriteOptions};
use crate::cloud::{ColorDepth, PointCloud, PropertyValues};
use crate::error::{Error, FormatProblem, Result};

/// Parses a complete delimited-text cloud held in memory (the path in errors
/// and in the report is `<memory>`).
pub fn parse_xyz_bytes(bytes: &[u8], opts: &ReadOptions) -> Result<(PointCloud, ReadReport)> {
    parse(bytes, Path::new("<memory>"), opts)
}

/// The fields of one line: split at whitespace, `,` and `;`.
pub(crate) fn split_fields(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|&b| b.is_ascii_whitespace() || b == b',' || b == b';')
        .filter(|t| !t.is_empty())
}

/// True when the token is written as an integer (sign and digits only).
fn is_int_token(t: &[u8]) -> bool {
    let d = t
        .strip_prefix(b"-")
        .or_else(|| t.strip_prefix(b"+"))
        .unwrap_or(t);
    !d.is_empty() && d.iter().all(u8::is_ascii_digit)
}

/// One column of values with what is known about them.
struct Col {
    values: Vec<f64>,
    all_int: bool,
}

impl Col {
    fn all(&self, f: impl Fn(f64) -> bool) -> bool {
        self.values.iter().all(|&v| f(v))
    }
    /// `int` if every value is an integer token fitting `i32`.
    fn into_values(self) -> PropertyValues {
        if self.all_int && self.all(|v| (i32::MIN as f64..=i32::MAX as f64).contains(&v)) {
            PropertyValues::I32(self.values.iter().map(|&v| v as i32).collect())
        } else {
            PropertyValues::F64(self.values)
        }
    }
}

/// The colour depth three columns look like, if they look like colours.
fn color_like(cols: &[&Col]) -> Option<ColorDepth> {
    if cols.iter().any(|c| c.values.is_empty()) {
        return None;
    }
    if cols
        .iter()
        .all(|c| c.all_int && c.all(|v| (0.0..=255.0).contains(&v)))
    {
        return Some(ColorDepth::U8);
    }
    if cols.iter().all(|c| c.all(|v| (0.0..=1.0).contains(&v))) && cols.iter().any(|c| !c.all_int) {
        return Some(ColorDepth::F32);
    }
    None
}

/// Header colour columns may also be 16-bit.
fn header_color_depth(cols: &[&Col]) -> Option<ColorDepth> {
    color_like(cols).or_else(|| {
        cols.iter()
            .all(|c| c.all_int && c.all(|v| (0.0..=65535.0).contains(&v)))
            .then_some(ColorDepth::U16)
    })
}

fn scale(d: ColorDepth) -> f64 {
    match d {
        ColorDepth::U8 => 255.0,
        ColorDepth::U16 => 65535.0,
        ColorDepth::F32 => 1.0,
    }
}

/// Roles of columns.
#[derive(Clone, Copy, PartialEq)]
enum Role {
    Coord(usize),
    Normal(usize),
    Color(usize),
    Alpha,
    Prop,
}

/// Parses delimited text in memory; `path` is used in messages only.
pub(crate) fn parse(
    bytes: &[u8],
    path: &Path,
    opts: &ReadOptions,
) -> Result<(PointCloud, ReadReport)> {
    let mut report = ReadReport::new(path, Format::Xyz);
    let mut header: Option<Vec<String>> = None;
    let mut cols: Vec<Col> = Vec::new();
    let mut first_data_line = 0usize;
    let mut rows = 0usize;
    let mut seen_any = false;
    let mut pts_count: Option<u64> = None;
    for (line_no, line) in lines(bytes) {
        let t = line.trim_ascii();
        if t.is_empty() || t.starts_with(b"#") || (seen_any && t.starts_with(b"//")) {
            if let Some(c) = t.strip_prefix(b"#") {
                report
                    .comments
                    .push(String::from_utf8_lossy(c).trim().to_string());
            }
            continue;
        }
        let first = !seen_any;
        seen_any = true;
        let toks: Vec<&[u8]> = split_fields(t.strip_prefix(b"//").unwrap_or(t)).collect();
        let parsed: Vec<Option<f64>> = toks
            .iter()
            .map(|tok| {
                std::str::from_utf8(tok)
                    .ok()
                    .and_then(|s| s.parse::<f64>().ok())
            })
            .collect();
        if first && parsed.iter().any(Option::is_none) {
            let names: std::result::Result<Vec<String>, _> = toks
                .iter()
                .map(|t| std::str::from_utf8(t).map(str::to_string))
                .collect();
            let names = names.map_err(|_| {
                Error::format(
                    path,
                    FormatProblem::BadHeader,
                    format!("line {line_no}: the header line is not valid UTF-8"),
                )
            })?;
            header = Some(names);
            continue;
        }
        if first && toks.len() == 1 && is_int_token(toks[0]) && header.is_none() {
            // PTS: the first line is the number of points.
            pts_count = parsed[0].map(|v| v as u64);
            continue;
        }
        if cols.is_empty() {
            if let Some(h) = &header {
                if h.len() != toks.len() {
                    return Err(Error::format(
                        path,
                        FormatProblem::HeaderBodyMismatch,
                        format!(
                            "line {line_no} has {} columns but the header names {}",
                            toks.len(),
                            h.len()
                        ),
                    ));
                }
            }
            if toks.len() < 3 {
                return Err(Error::format(
                    path,
                    FormatProblem::MissingProperty,
                    format!(
                        "line {line_no} has {} columns; at least 3 (x y z) are needed",
                        toks.len()
                    ),
                ));
            }
            first_data_line = line_no;
            cols = (0..toks.len())
                .map(|_| Col {
                    values: Vec::new(),
                    all_int: true,
                })
                .collect();
        }
        if toks.len() != cols.len() {
            return Err(Error::format(
                path,
                FormatProblem::HeaderBodyMismatch,
                format!(
                    "line {line_no} has {} columns but line {first_data_line} has {}",
                    toks.len(),
                    cols.len()
                ),
            ));
        }
        for (k, (tok, v)) in toks.iter().zip(parsed).enumerate() {
            let v = v.ok_or_else(|| {
                Error::format(
                    path,
                    FormatProblem::BadValue,
                    format!(
                        "line {line_no}, column {}: `{}` is not a number",
                        k + 1,
                        excerpt(tok)
                    ),
                )
            })?;
            let c = &mut cols[k];
            c.values.push(v);
            c.all_int &= is_int_token(tok);
        }
        rows += 1;
        if rows as u64 > opts.max_elements {
            return Err(Error::format(
                path,
                FormatProblem::TooLarge,
                format!(
                    "more than {} points (ReadOptions::max_elements)",
                    opts.max_elements
                ),
            ));
        }
    }
    if let Some(n) = pts_count {
        if n != rows as u64 {
            report.warn(format!(
                "the first line announces {n} points but the file has {rows}"
            ));
        }
    }
    report.points_in_file = rows;

    // Assign roles.
    let ncols = cols.len().max(header.as_ref().map_or(0, Vec::len));
    if cols.is_empty() {
        cols = (0..ncols)
            .map(|_| Col {
                values: Vec::new(),
                all_int: true,
            })
            .collect();
    }
    let mut roles = vec![Role::Prop; ncols];
    let mut names: Vec<String> = vec![String::new(); ncols];
    let mut depth = ColorDepth::U8;
    if let Some(h) = &header {
        if ncols < 3 {
            return Err(Error::format(
                path,
                FormatProblem::MissingProperty,
                "the header names fewer than 3 columns",
            ));
        }
        let lower: Vec<String> = h.iter().map(|s| s.to_ascii_lowercase()).collect();
        let find = |set: &[&str]| -> Option<[usize; 3]> {
            let mut out = [0; 3];
            for (k, n) in set.iter().enumerate() {
                out[k] = lower.iter().position(|l| l == n)?;
            }
            Some(out)
        };
        let coords = find(&["x", "y", "z"]).unwrap_or_else(|| {
            report.warn("the header has no x, y, z columns; using the first three columns");
            [0, 1, 2]
        });
        for (k, &i) in coords.iter().enumerate() {
            roles[i] = Role::Coord(k);
        }
        let free = |ix: &[usize; 3], roles: &[Role]| ix.iter().all(|&i| roles[i] == Role::Prop);
        if let Some(ix) =
            find(&["nx", "ny", "nz"]).or_else(|| find(&["normal_x", "normal_y", "normal_z"]))
        {
            if free(&ix, &roles) {
                for (k, &i) in ix.iter().enumerate() {
                    roles[i] = Role::Normal(k);
                }
            }
        }
        if let Some(ix) = find(&["r", "g", "b"]).or_else(|| find(&["red", "green", "blue"])) {
            let d = header_color_depth(&[&cols[ix[0]], &cols[ix[1]], &cols[ix[2]]]);
            if let (true, Some(d)) = (free(&ix, &roles), d) {
                depth = d;
                for (k, &i) in ix.iter().enumerate() {
                    roles[i] = Role::Color(k);
                }
                if let Some(a) = lower.iter().position(|l| l == "a" || l == "alpha") {
                    let s = scale(d);
                    if roles[a] == Role::Prop && cols[a].all(|v| (0.0..=s).contains(&v)) {
                        roles[a] = Role::Alpha;
                    }
                }
            }
        }
        for (i, n) in h.iter().enumerate() {
            let mut name = n.clone();
            let mut k = 2;
            while names.contains(&name) {
                name = format!("{n}_{k}");
                k += 1;
            }
            if name != *n {
                report.warn(format!("column name `{n}` repeats; renamed to `{name}`"));
            }
            names[i] = name;
        }
    } else if ncols > 0 {
        roles[..3].copy_from_slice(&[Role::Coord(0), Role::Coord(1), Role::Coord(2)]);
        let pts_colors = (pts_count.is_some() && ncols == 7)
            .then(|| color_like(&[&cols[4], &cols[5], &cols[6]]))
            .flatten();
        if ncols == 4 {
            names[3] = "label".into();
        } else if let Some(d) = pts_colors {
            // Leica PTS: x y z intensity r g b.
            names[3] = "intensity".into();
            depth = d;
            for k in 0..3 {
                roles[4 + k] = Role::Color(k);
            }
        } else if ncols >= 6 {
            if let Some(d) = color_like(&[&cols[3], &cols[4], &cols[5]]) {
                depth = d;
                for k in 0..3 {
                    roles[3 + k] = Role::Color(k);
                }
            } else if rows > 0
                && (0..rows).all(|i| {
                    let (a, b, c) = (cols[3].values[i], cols[4].values[i], cols[5].values[i]);
                    ((a * a + b * b + c * c).sqrt() - 1.0).abs() <= 0.01
                })
            {
                for k in 0..3 {
                    roles[3 + k] = Role::Normal(k);
                }
                if ncols >= 9 {
                    if let Some(d) = color_like(&[&cols[6], &cols[7], &cols[8]]) {
                        depth = d;
                        for k in 0..3 {
                            roles[6 + k] = Role::Color(k);
                        }
                    }
                }
            }
        }
        let mut k = 0;
        for i in 3..ncols {
            if roles[i] == Role::Prop && names[i].is_empty() {
                k += 1;
                names[i] = format!("scalar_{k}");
            }
        }
    }

    // Assemble.
    let has_normals = roles.iter().any(|r| matches!(r, Role::Normal(_)));
    let has_colors = roles.iter().any(|r| matches!(r, Role::Color(_)));
    let mut coords: [Vec<f64>; 3] = Default::default();
    let mut normals: [Vec<f64>; 3] = Default::default();
    let mut colors: [Vec<f64>; 3] = Default::default();
    let mut alpha: Option<Vec<f64>> = None;
    let mut props = Vec::new();
    for ((col, role), name) in cols.into_iter().zip(roles).zip(names) {
        match role {
            Role::Coord(k) => coords[k] = col.values,
            Role::Normal(k) => normals[k] = col.values,
            Role::Color(k) => colors[k] = col.values,
            Role::Alpha => alpha = Some(col.values),
            Role::Prop => props.push(crate::cloud::Property {
                name,
                values: col.into_values(),
            }),
        }
    }
    let [x, y, z] = coords;
    let mut cloud = PointCloud::from_positions(super::common::positions_from(x, y, z));
    if has_normals {
        let [a, b, c] = normals;
        cloud.normals = Some(
            a.into_iter()
                .zip(b)
                .zip(c)
                .map(|((a, b), c)| nalgebra::Vector3::new(a, b, c))
                .collect(),
        );
    }
    if has_colors {
        let s = scale(depth);
        let [r, g, b] = colors;
        cloud.colors = Some(
            r.into_iter()
                .zip(g)
                .zip(b)
                .map(|((r, g), b)| [(r / s) as f32, (g / s) as f32, (b / s) as f32])
                .collect(),
        );
        cloud.alpha = alpha.map(|a| a.into_iter().map(|v| (v / s) as f32).collect());
        cloud.color_depth = depth;
    }
    cloud.properties = props;
    apply_non_finite(path, &mut cloud, opts.non_finite, &mut report)?;
    Ok((cloud, report))
}

/// Writes a cloud as delimited text (see the [module docs](self))
/// atomically, refusing to overwrite `opts.protect`; `opts.comments` become
/// `#` lines at the top.
pub fn write_xyz(path: &Path, cloud: &PointCloud, opts: &WriteOptions) -> Result<()> {
    let bytes = to_xyz_bytes(cloud, &opts.comments)?;
    write_atomic(path, &opts.protect, |w| w.write_all(&bytes))
}

/// Encodes a cloud as delimited text.
pub fn to_xyz_bytes(cloud: &PointCloud, comments: &[String]) -> Result<Vec<u8>> {
    cloud.validate()?;
    let mut names: Vec<&str> = vec!["x", "y", "z"];
    if cloud.normals.is_some() {
        names.extend(["nx", "ny", "nz"]);
    }
    if cloud.colors.is_some() {
        names.extend(["r", "g", "b"]);
        if cloud.alpha.is_some() {
            names.push("a");
        }
    }
    for p in &cloud.properties {
        let n = p.name.as_str();
        if n.is_empty()
            || n.bytes()
                .any(|b| b.is_ascii_whitespace() || b == b',' || b == b';' || b.is_ascii_control())
            || n.starts_with('#')
        {
            return Err(Error::InvalidInput(format!(
                "property name `{n}` cannot be written to a text cloud"
            )));
        }
        if names.iter().any(|m| m.eq_ignore_ascii_case(n)) {
            return Err(Error::InvalidInput(format!(
                "property `{n}` collides with a standard column name"
            )));
        }
        names.push(n);
    }
    let mut out = Vec::new();
    for c in comments {
        out.extend_from_slice(format!("# {}\n", super::one_line(c)).as_bytes());
    }
    out.extend_from_slice(names.join(" ").as_bytes());
    out.push(b'\n');
    let color = |v: f32| match cloud.color_depth {
        ColorDepth::U8 => super::common::color_num(v, super::common::Kind::U8),
        ColorDepth::U16 => super::common::color_num(v, super::common::Kind::U16),
        ColorDepth::F32 => Num::F32(v),
    };
    for i in 0..cloud.len() {
        let mut vals: Vec<Num> = cloud.positions[i].iter().map(|&v| Num::F64(v)).collect();
        if let Some(n) = &cloud.normals {
            vals.extend(n[i].iter().map(|&v| Num::F64(v)));
        }
        if let Some(c) = &cloud.colors {
            vals.extend(c[i].iter().map(|&v| color(v)));
            if let Some(a) = &cloud.alpha {
                vals.push(color(a[i]));
            }
        }
        for p in &cloud.properties {
            vals.push(Num::of(&p.values, i));
        }
        for (j, v) in vals.into_iter().enumerate() {
            if j > 0 {
                out.push(b' ');
            }
            v.write_ascii(&mut out);
        }
        out.push(b'\n');
    }
    Ok(out)
}
