//! Point-cloud and mesh file formats (PLY, PCD, XYZ/TXT) and atomic writes.
//!
//! # Reading
//!
//! [`read_cloud`] reads any supported format into a [`PointCloud`];
//! [`read_mesh`] reads a PLY mesh (other formats and PLY files without faces
//! give a mesh with no faces). Both return a [`ReadReport`] saying what was
//! read, what was dropped and why. The format is chosen from the file
//! extension (`.ply`; `.pcd`; `.xyz`, `.txt`, `.csv`, `.pts`, `.asc`) and,
//! when the extension is unknown, sniffed from the first bytes (see
//! [`Format::detect`]).
//!
//! Every malformed file gives a typed [`Error::Format`] that names the file
//! and says what is wrong; no input makes the readers panic, and declared
//! element counts are checked against the bytes actually present (and against
//! [`ReadOptions::max_elements`]) *before* anything is allocated for them.
//! Zero-point files are valid and give an empty cloud; an empty (0-byte)
//! file is an error.
//!
//! ## Non-finite coordinates
//!
//! Points whose `x`, `y` or `z` is NaN or infinite (common in organised PCD
//! clouds and in some scanner exports) are handled by
//! [`ReadOptions::non_finite`]:
//!
//! * [`NonFinitePolicy::Drop`] (the default) removes them with all their
//!   attributes. The report gives their number
//!   ([`ReadReport::dropped_non_finite`]) and their indices in the file
//!   ([`ReadReport::dropped_indices`]), and a warning is added. In a mesh,
//!   faces that use a dropped vertex are removed too and the other faces are
//!   re-indexed.
//! * [`NonFinitePolicy::Refuse`] fails with
//!   [`FormatProblem::NonFinite`],
//!   naming the first offending point.
//! * [`NonFinitePolicy::Keep`] keeps them in place (listed in
//!   [`ReadReport::non_finite_indices`]), for outputs that must keep the
//!   input's rows (`plantscan segment`).
//!
//! Non-finite normals, colours or properties are kept as they are.
//!
//! ## PLY
//!
//! See [`ply`]: ASCII and binary (both endiannesses); coordinates of any
//! scalar type; `nx ny nz` (or `normal_x ...`) normals; `red green blue`
//! (or `diffuse_red ...`) colours and `alpha` as `uchar`, `ushort`, `float`
//! or `double`; faces from a `vertex_indices` / `vertex_index` list,
//! fan-triangulated; every other vertex or face scalar property is kept with
//! its name and type. Other elements are skipped with a warning.
//!
//! ## PCD
//!
//! See [`pcd`]: version 0.7 (and 0.6-style headers), `ascii`, `binary` and
//! `binary_compressed` (LZF) data.
//!
//! ## XYZ / TXT / CSV / PTS — the column heuristic
//!
//! See [`xyz`]. One point per line, columns separated by spaces, tabs,
//! commas or semicolons; blank lines and lines starting with `#` are
//! ignored; a first line holding a single integer (the PTS point count) is
//! skipped. If the first data line contains a token that is not a number it
//! is a header of column names (a leading `//`, as CloudCompare writes, is
//! removed); names are matched case-insensitively: `x y z`, `nx ny nz` /
//! `normal_x ...`, `r g b` / `red green blue` (+ `a` / `alpha`), anything
//! else becomes a property of that name. Without a header:
//!
//! 1. columns 1–3 are `x y z`;
//! 2. with exactly 4 columns, the 4th is `label` (`int` if every value is an
//!    integer, `double` otherwise);
//! 3. with 6 or more columns, columns 4–6 are `r g b` if they all look like
//!    colours: every value an integer in 0–255 (8-bit colours) or every value
//!    in `[0, 1]` with at least one written with a decimal point (float
//!    colours);
//! 4. otherwise, with 6 or more columns, columns 4–6 are normals if every
//!    row's `(c4, c5, c6)` has unit length (±0.01), and then columns 7–9 are
//!    tested as colours as in 3;
//! 5. every remaining column is a property `scalar_1`, `scalar_2`, ... (`int`
//!    if all its values are integers that fit, `double` otherwise).
//!
//! A row with a different number of columns than the first one is an error
//! naming the line.
//!
//! # Writing
//!
//! [`write_ply_cloud`] and [`write_ply_mesh`] write PLY (binary little endian
//! by default, see [`WriteOptions`]): `x y z` as `double` (positions are
//! `f64` in memory, so this round-trips exactly), normals `nx ny nz` as
//! `double`, colours as `red green blue` (+ `alpha`) in the cloud's
//! [`ColorDepth`](crate::cloud::ColorDepth), then every property with its
//! name and type; faces as `list uchar int vertex_indices` followed by the
//! face properties. [`pcd::write_pcd`] and [`xyz::write_xyz`] write the other
//! formats, and [`write_cloud`] picks the format from the extension.
//!
//! Every write goes through [`write_atomic`]: the data go to a temporary file
//! in the target's directory which is renamed over the target only when
//! complete, so a failed write never leaves a partial file; and a target that
//! is one of the protected inputs (compared by canonical path and, on Unix,
//! by device and inode, so symlinks and hard links are caught) is refused
//! with [`Error::WouldOverwriteInput`].

use std::path::{Path, PathBuf};

use crate::cloud::{Mesh, PointCloud};
use crate::error::{Error, FormatProblem, Result};

mod atomic;
pub(crate) mod common;
pub mod pcd;
pub mod ply;
pub mod xyz;

#[cfg(test)]
mod tests;

pub use atomic::write_atomic;

/// A supported file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Stanford PLY (ASCII or binary), clouds and meshes.
    Ply,
    /// Point Cloud Library PCD (ASCII, binary, binary_compressed).
    Pcd,
    /// Delimited text: `.xyz`, `.txt`, `.csv`, `.pts`, `.asc`.
    Xyz,
}

impl Format {
    /// The format named by the file extension (case-insensitive), if any.
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(Format::Ply),
            "pcd" => Some(Format::Pcd),
            "xyz" | "txt" | "csv" | "pts" | "asc" | "xyzn" | "xyzrgb" => Some(Format::Xyz),
            _ => None,
        }
    }

    /// The format recognised from the first bytes of a file: `ply` + newline
    /// for PLY; a `# .PCD` comment or a `VERSION` / `FIELDS` line for PCD;
    /// a first non-comment line of numbers (or of names followed by a line
    /// of numbers) for XYZ.
    pub fn sniff(bytes: &[u8]) -> Option<Format> {
        if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
            return Some(Format::Ply);
        }
        let mut data_lines = 0;
        for (_, line) in common::lines(&bytes[..bytes.len().min(4096)]) {
            let t = trim_ascii(line);
            if t.is_empty() {
                continue;
            }
            if t.starts_with(b"# .PCD") || t.starts_with(b"VERSION") || t.starts_with(b"FIELDS") {
                return Some(Format::Pcd);
            }
            if t.starts_with(b"#") {
                continue;
            }
            let numeric = xyz::split_fields(t)
                .all(|tok| std::str::from_utf8(tok).is_ok_and(|s| s.parse::<f64>().is_ok()));
            if numeric {
                return Some(Format::Xyz);
            }
            data_lines += 1;
            if data_lines > 1 {
                return None;
            }
        }
        None
    }

    /// The format of `path` with contents `bytes`: the extension if it is
    /// known, otherwise the content.
    pub fn detect(path: &Path, bytes: &[u8]) -> Result<Format> {
        Format::from_extension(path)
            .or_else(|| Format::sniff(bytes))
            .ok_or_else(|| Error::UnknownFormat {
                path: path.to_path_buf(),
            })
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::Ply => "PLY",
            Format::Pcd => "PCD",
            Format::Xyz => "XYZ",
        })
    }
}

/// What to do with points whose coordinates are NaN or infinite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NonFinitePolicy {
    /// Remove them (counted in [`ReadReport`], with a warning).
    #[default]
    Drop,
    /// Fail with [`FormatProblem::NonFinite`].
    Refuse,
    /// Keep them as they are, with all their attributes, so that point `i`
    /// of the cloud is row `i` of the file (for outputs that must mirror the
    /// input row by row). Nothing is dropped: [`ReadReport::dropped_indices`]
    /// stays empty, [`ReadReport::non_finite_indices`] lists them and a
    /// warning is added. Every later step must cope with them (the cleaning
    /// and segmentation pipelines do).
    Keep,
}

/// Options for the readers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReadOptions {
    /// Policy for NaN / infinite coordinates (default: drop them).
    pub non_finite: NonFinitePolicy,
    /// Largest element count accepted for any element (points, faces, or any
    /// other PLY element); larger declared counts are refused with
    /// [`FormatProblem::TooLarge`] before reading. Default 1,000,000,000.
    pub max_elements: u64,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions {
            non_finite: NonFinitePolicy::Drop,
            max_elements: 1_000_000_000,
        }
    }
}

/// What a reader found and did.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadReport {
    /// The file read (`<memory>` for the byte-level parsers).
    pub path: PathBuf,
    /// Its format.
    pub format: Format,
    /// Number of points (vertices) in the file, before dropping any.
    pub points_in_file: usize,
    /// Number of points dropped for non-finite coordinates.
    pub dropped_non_finite: usize,
    /// File indices (0-based) of the dropped points, ascending.
    pub dropped_indices: Vec<usize>,
    /// File indices (0-based) of the points with non-finite coordinates that
    /// were kept ([`NonFinitePolicy::Keep`]), ascending; empty otherwise.
    pub non_finite_indices: Vec<usize>,
    /// Number of faces (polygons) the file declares; 0 for formats without
    /// faces.
    pub faces: usize,
    /// Number of triangles in the returned mesh after fan triangulation and
    /// dropping (always 0 from [`read_cloud`], which ignores faces).
    pub triangles: usize,
    /// Faces dropped: polygons with fewer than 3 vertices, and (with
    /// [`NonFinitePolicy::Drop`]) triangles using a dropped vertex.
    pub dropped_faces: usize,
    /// Header comments (PLY `comment` lines, PCD `#` lines), in order.
    pub comments: Vec<String>,
    /// Everything unusual that did not stop the read (skipped elements or
    /// fields, dropped points, lossy conversions). Also logged.
    pub warnings: Vec<String>,
}

impl ReadReport {
    /// An empty report for `path` in `format`.
    pub fn new(path: &Path, format: Format) -> Self {
        ReadReport {
            path: path.to_path_buf(),
            format,
            points_in_file: 0,
            dropped_non_finite: 0,
            dropped_indices: Vec::new(),
            non_finite_indices: Vec::new(),
            faces: 0,
            triangles: 0,
            dropped_faces: 0,
            comments: Vec::new(),
            warnings: Vec::new(),
        }
    }

    pub(crate) fn warn(&mut self, message: impl Into<String>) {
        self.warnings.push(message.into());
    }

    /// Logs the warnings (once, at the end of a file read).
    fn log_warnings(&self) {
        for w in &self.warnings {
            log::warn!("{}: {w}", self.path.display());
        }
    }
}

/// Reads the whole file, naming it in any error; an empty file is an error.
fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.is_empty() {
        return Err(Error::format(
            path,
            FormatProblem::Truncated,
            "the file is empty (0 bytes)",
        ));
    }
    Ok(bytes)
}

/// Reads a point cloud from a PLY, PCD or XYZ/TXT file (faces of a PLY mesh
/// are ignored).
pub fn read_cloud(path: &Path, opts: &ReadOptions) -> Result<(PointCloud, ReadReport)> {
    let bytes = read_bytes(path)?;
    let result = match Format::detect(path, &bytes)? {
        Format::Ply => ply::parse(&bytes, path, opts, false).map(|(m, mut r)| {
            // Faces stored before the vertex element were decoded; drop them.
            r.triangles = 0;
            (m.vertices, r)
        }),
        Format::Pcd => pcd::parse(&bytes, path, opts),
        Format::Xyz => xyz::parse(&bytes, path, opts),
    };
    if let Ok((_, report)) = &result {
        report.log_warnings();
    }
    result
}

/// Reads a mesh from a PLY file; any other format (and a PLY file without a
/// face element) gives a mesh with no faces.
pub fn read_mesh(path: &Path, opts: &ReadOptions) -> Result<(Mesh, ReadReport)> {
    let bytes = read_bytes(path)?;
    let result = match Format::detect(path, &bytes)? {
        Format::Ply => ply::parse(&bytes, path, opts, true),
        Format::Pcd => pcd::parse(&bytes, path, opts).map(|(c, r)| (mesh_of(c), r)),
        Format::Xyz => xyz::parse(&bytes, path, opts).map(|(c, r)| (mesh_of(c), r)),
    };
    if let Ok((_, report)) = &result {
        report.log_warnings();
    }
    result
}

fn mesh_of(vertices: PointCloud) -> Mesh {
    Mesh {
        vertices,
        faces: Vec::new(),
        face_properties: Vec::new(),
    }
}

/// PLY body encoding for writing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyEncoding {
    /// Human-readable text (shortest exact decimal for every value).
    Ascii,
    /// Binary, little endian (the default: compact and fast).
    #[default]
    BinaryLittleEndian,
    /// Binary, big endian.
    BinaryBigEndian,
}

/// Options for the writers.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct WriteOptions {
    /// PLY encoding (default binary little endian). For PCD, `Ascii` gives
    /// `DATA ascii` and both binary encodings give `DATA binary`.
    pub encoding: PlyEncoding,
    /// Input files that must never be overwritten: writing to any of them
    /// (or to a symlink or hard link to one) fails with
    /// [`Error::WouldOverwriteInput`].
    pub protect: Vec<PathBuf>,
    /// Header comments to write (PLY `comment` lines, PCD `#` lines).
    /// Line breaks inside a comment are replaced by spaces.
    pub comments: Vec<String>,
}

/// Writes a point cloud as PLY (see the [module docs](self#writing)).
pub fn write_ply_cloud(path: &Path, cloud: &PointCloud, opts: &WriteOptions) -> Result<()> {
    ply::write_mesh_parts(path, cloud, None, opts)
}

/// Writes a mesh as PLY: vertices as [`write_ply_cloud`], then a `face`
/// element with `list uchar int vertex_indices` and the face properties.
pub fn write_ply_mesh(path: &Path, mesh: &Mesh, opts: &WriteOptions) -> Result<()> {
    ply::write_mesh_parts(path, &mesh.vertices, Some(mesh), opts)
}

/// Writes a point cloud in the format named by the extension of `path`:
/// PLY ([`write_ply_cloud`]), PCD ([`pcd::write_pcd`], ASCII when
/// `opts.encoding` is [`PlyEncoding::Ascii`], binary otherwise) or XYZ/TXT/CSV
/// ([`xyz::write_xyz`]). An unknown extension is
/// [`Error::UnknownFormat`].
pub fn write_cloud(path: &Path, cloud: &PointCloud, opts: &WriteOptions) -> Result<()> {
    match Format::from_extension(path) {
        Some(Format::Ply) => write_ply_cloud(path, cloud, opts),
        Some(Format::Pcd) => {
            let enc = if opts.encoding == PlyEncoding::Ascii {
                pcd::PcdEncoding::Ascii
            } else {
                pcd::PcdEncoding::Binary
            };
            pcd::write_pcd(path, cloud, enc, opts)
        }
        Some(Format::Xyz) => xyz::write_xyz(path, cloud, opts),
        None => Err(Error::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}

/// `line` without leading and trailing ASCII whitespace.
pub(crate) fn trim_ascii(line: &[u8]) -> &[u8] {
    line.trim_ascii()
}

/// One comment line: line breaks replaced by spaces.
pub(crate) fn one_line(comment: &str) -> String {
    comment.replace(['\r', '\n'], " ")
}
