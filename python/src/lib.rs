//! Python bindings of plantscan: the native module `plantscan._plantscan`.
//!
//! The Python package `plantscan` (python/plantscan/) wraps these functions
//! with keyword defaults, docstrings and type stubs; everything here works
//! on numpy arrays and returns plain Python objects. The pipeline, reports
//! and trait documents come from `plantscan_core` (`report` module), the
//! same code the CLI runs, so results are identical.
//!
//! Conventions:
//! * Arrays out of Rust are handed to numpy without copying (the `Vec`
//!   becomes the array's buffer); arrays into Rust are copied once into
//!   the core's data model (one `memcpy` for contiguous float64 input).
//! * Every long call releases the GIL ([`Python::detach`]); Ctrl-C is
//!   honoured between stages ([`Python::check_signals`]).
//! * Core errors become `PlantscanError` subclasses with the core's
//!   message; a panic becomes `InternalError`, never a crash.
#![warn(missing_docs)]

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use plantscan_core::clean::{self as core_clean, CleanOptions};
use plantscan_core::cloud::{ColorDepth, PointCloud, PropertyValues};
use plantscan_core::io::{self, NonFinitePolicy, PlyEncoding, ReadOptions, WriteOptions};
use plantscan_core::pipeline::{self, SegmentPipelineOptions};
use plantscan_core::synth::{self as core_synth, Species, SynthOptions};
use plantscan_core::traits::PlantTraits;
use plantscan_core::{report, Error};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

create_exception!(
    _plantscan,
    PlantscanError,
    PyException,
    "Base class of every error plantscan raises."
);
create_exception!(
    _plantscan,
    InputError,
    PlantscanError,
    "An input that cannot be read or worked on (missing or malformed file, empty cloud, NaN, too few points)."
);
create_exception!(
    _plantscan,
    OptionError,
    PlantscanError,
    "An invalid option value (the message names the option)."
);
create_exception!(
    _plantscan,
    OutputError,
    PlantscanError,
    "An output that was refused (would overwrite an input) or cannot be written."
);
create_exception!(
    _plantscan,
    InternalError,
    PlantscanError,
    "A bug in plantscan (a panic caught at the boundary); please report it."
);

/// The Python exception for a core error; I/O errors count as input errors
/// when reading and as output errors when writing.
fn py_err(e: Error, writing: bool) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidOption { .. } => OptionError::new_err(msg),
        Error::WouldOverwriteInput { .. } => OutputError::new_err(msg),
        Error::Io { .. } if writing => OutputError::new_err(msg),
        Error::Io { .. }
        | Error::Format { .. }
        | Error::UnknownFormat { .. }
        | Error::InvalidInput(_) => InputError::new_err(msg),
    }
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

/// Runs `f` without the GIL, turning a panic into `InternalError` and a
/// core error into its Python exception.
fn run<T: Send>(
    py: Python<'_>,
    writing: bool,
    f: impl FnOnce() -> Result<T, Error> + Send,
) -> PyResult<T> {
    let r = py.detach(|| catch_unwind(AssertUnwindSafe(f)));
    match r {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(py_err(e, writing)),
        Err(p) => Err(InternalError::new_err(format!(
            "internal error (please report): {}",
            panic_message(p)
        ))),
    }
}

/// `Vec<[T; 3]>`-like rows (any `Copy` type of three `E`s laid out as
/// `[E; 3]`) as a flat `Vec<E>`, reusing the allocation.
fn flatten3<R: Copy, E: Copy>(v: Vec<R>) -> Vec<E> {
    assert_eq!(std::mem::size_of::<R>(), 3 * std::mem::size_of::<E>());
    assert_eq!(std::mem::align_of::<R>(), std::mem::align_of::<E>());
    let mut v = std::mem::ManuallyDrop::new(v);
    let (ptr, len, cap) = (v.as_mut_ptr(), v.len(), v.capacity());
    // SAFETY: R is three E's (size and alignment checked above; nalgebra's
    // Point3/Vector3 are repr(C) over [E; 3], arrays are [E; 3]), so the
    // buffer of `len` R's is a valid buffer of `3 len` E's with capacity
    // `3 cap`, allocated with the same alignment.
    unsafe { Vec::from_raw_parts(ptr as *mut E, len * 3, cap * 3) }
}

/// An `(n, 3)` numpy array owning `v` (no copy).
fn rows3<'py, R: Copy, E: numpy::Element + Copy>(
    py: Python<'py>,
    v: Vec<R>,
) -> PyResult<Bound<'py, PyArray2<E>>> {
    let n = v.len();
    let flat: Vec<E> = flatten3(v);
    let a = Array2::from_shape_vec((n, 3), flat)
        .map_err(|e| InternalError::new_err(format!("internal error: {e}")))?;
    Ok(PyArray2::from_owned_array(py, a))
}

/// Reads an `(n, 3)` float array into rows.
fn read_rows<T: numpy::Element + Copy, R>(
    a: &PyReadonlyArray2<'_, T>,
    what: &str,
    make: impl Fn(T, T, T) -> R,
) -> PyResult<Vec<R>> {
    let s = a.shape();
    if s[1] != 3 {
        return Err(InputError::new_err(format!(
            "{what} must have shape (n, 3), got ({}, {})",
            s[0], s[1]
        )));
    }
    if let Ok(sl) = a.as_slice() {
        return Ok(sl.chunks_exact(3).map(|c| make(c[0], c[1], c[2])).collect());
    }
    let v = a.as_array();
    Ok(v.rows()
        .into_iter()
        .map(|r| make(r[0], r[1], r[2]))
        .collect())
}

/// A core point cloud from numpy arrays (points required; colours in
/// `[0, 1]`, float32; normals float64), checked.
fn cloud_from(
    points: PyReadonlyArray2<'_, f64>,
    colors: Option<PyReadonlyArray2<'_, f32>>,
    normals: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<PointCloud> {
    let mut c = PointCloud::from_positions(read_rows(&points, "points", Point3::new)?);
    if let Some(col) = colors {
        c.colors = Some(read_rows(&col, "colors", |r, g, b| [r, g, b])?);
        c.color_depth = ColorDepth::U8;
    }
    if let Some(n) = normals {
        c.normals = Some(read_rows(&n, "normals", Vector3::new)?);
    }
    c.validate().map_err(|e| py_err(e, false))?;
    Ok(c)
}

fn json_to_py<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

fn value_to_py<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v)
        .map_err(|e| InternalError::new_err(format!("internal error: {e}")))?;
    json_to_py(py, &text)
}

fn property_to_py<'py>(py: Python<'py>, v: PropertyValues) -> Bound<'py, PyAny> {
    match v {
        PropertyValues::I8(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::U8(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::I16(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::U16(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::I32(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::U32(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::F32(x) => PyArray1::from_vec(py, x).into_any(),
        PropertyValues::F64(x) => PyArray1::from_vec(py, x).into_any(),
    }
}

/// A cloud as a dict of numpy arrays: points, colors, normals, alpha,
/// color_depth, properties (name → 1-D array in its file type).
fn cloud_to_py<'py>(py: Python<'py>, c: PointCloud) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let depth = match c.color_depth {
        ColorDepth::U8 => "u8",
        ColorDepth::U16 => "u16",
        ColorDepth::F32 => "f32",
    };
    d.set_item("points", rows3::<_, f64>(py, c.positions)?)?;
    match c.colors {
        Some(col) => d.set_item("colors", rows3::<_, f32>(py, col)?)?,
        None => d.set_item("colors", py.None())?,
    }
    match c.normals {
        Some(n) => d.set_item("normals", rows3::<_, f64>(py, n)?)?,
        None => d.set_item("normals", py.None())?,
    }
    match c.alpha {
        Some(a) => d.set_item("alpha", PyArray1::from_vec(py, a))?,
        None => d.set_item("alpha", py.None())?,
    }
    d.set_item("color_depth", depth)?;
    let props = PyDict::new(py);
    for p in c.properties {
        props.set_item(p.name, property_to_py(py, p.values))?;
    }
    d.set_item("properties", props)?;
    Ok(d)
}

fn policy(non_finite: &str) -> PyResult<NonFinitePolicy> {
    match non_finite {
        "drop" => Ok(NonFinitePolicy::Drop),
        "keep" => Ok(NonFinitePolicy::Keep),
        "refuse" => Ok(NonFinitePolicy::Refuse),
        o => Err(OptionError::new_err(format!(
            "invalid option `non_finite`: expected drop, keep or refuse, got `{o}`"
        ))),
    }
}

/// Reads a point cloud file (PLY, PCD, XYZ/TXT/CSV/PTS) into a dict of
/// numpy arrays plus `info` (format, points in file, dropped non-finite
/// points, warnings).
#[pyfunction]
#[pyo3(signature = (path, non_finite = "drop"))]
fn read_cloud<'py>(
    py: Python<'py>,
    path: PathBuf,
    non_finite: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = ReadOptions {
        non_finite: policy(non_finite)?,
        ..Default::default()
    };
    let (cloud, rep) = run(py, false, || io::read_cloud(&path, &opts))?;
    let d = cloud_to_py(py, cloud)?;
    let info = PyDict::new(py);
    info.set_item("path", &rep.path)?;
    info.set_item("format", rep.format.to_string())?;
    info.set_item("points_in_file", rep.points_in_file)?;
    info.set_item("dropped_non_finite", rep.dropped_non_finite)?;
    info.set_item("non_finite_indices", rep.non_finite_indices)?;
    info.set_item("comments", rep.comments)?;
    info.set_item("warnings", rep.warnings)?;
    d.set_item("info", info)?;
    Ok(d)
}

/// Writes a cloud (PLY, or by extension PCD/XYZ); never over `protect`.
#[pyfunction]
#[pyo3(signature = (path, points, colors = None, normals = None, properties = None, ascii = false))]
fn write_cloud(
    py: Python<'_>,
    path: PathBuf,
    points: PyReadonlyArray2<'_, f64>,
    colors: Option<PyReadonlyArray2<'_, f32>>,
    normals: Option<PyReadonlyArray2<'_, f64>>,
    properties: Option<Bound<'_, PyDict>>,
    ascii: bool,
) -> PyResult<()> {
    let mut cloud = cloud_from(points, colors, normals)?;
    if let Some(props) = properties {
        for (k, v) in props.iter() {
            let name: String = k.extract()?;
            let values = if let Ok(a) = v.extract::<PyReadonlyArray1<'_, i32>>() {
                PropertyValues::I32(a.as_array().to_vec())
            } else if let Ok(a) = v.extract::<PyReadonlyArray1<'_, u8>>() {
                PropertyValues::U8(a.as_array().to_vec())
            } else if let Ok(a) = v.extract::<PyReadonlyArray1<'_, u32>>() {
                PropertyValues::U32(a.as_array().to_vec())
            } else if let Ok(a) = v.extract::<PyReadonlyArray1<'_, f32>>() {
                PropertyValues::F32(a.as_array().to_vec())
            } else {
                let a: PyReadonlyArray1<'_, f64> = v.extract().map_err(|_| {
                    OptionError::new_err(format!(
                        "invalid option `properties`: `{name}` must be a 1-D numpy array \
                         of int32, uint8, uint32, float32 or float64"
                    ))
                })?;
                PropertyValues::F64(a.as_array().to_vec())
            };
            if values.len() != cloud.len() {
                return Err(InputError::new_err(format!(
                    "property `{name}` has {} values for {} points",
                    values.len(),
                    cloud.len()
                )));
            }
            cloud.set_property(&name, values);
        }
    }
    let opts = WriteOptions {
        encoding: if ascii {
            PlyEncoding::Ascii
        } else {
            PlyEncoding::BinaryLittleEndian
        },
        protect: vec![],
        comments: vec!["plantscan (python)".into()],
    };
    run(py, true, || io::write_cloud(&path, &cloud, &opts))
}

fn up_vec(up: Option<[f64; 3]>) -> Option<Vector3<f64>> {
    up.map(|u| Vector3::new(u[0], u[1], u[2]))
}

/// Cleans a cloud with the default cleaner (ground, pot, outliers, stray
/// components). Returns (kept input indices, cleaned cloud dict, report).
#[pyfunction]
#[allow(clippy::type_complexity)]
#[pyo3(signature = (points, colors = None, normals = None, up = None))]
fn clean<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    colors: Option<PyReadonlyArray2<'_, f32>>,
    normals: Option<PyReadonlyArray2<'_, f64>>,
    up: Option<[f64; 3]>,
) -> PyResult<(
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyDict>,
    Bound<'py, PyAny>,
)> {
    let cloud = cloud_from(points, colors, normals)?;
    let opts = CleanOptions {
        up: up_vec(up),
        ..CleanOptions::default()
    };
    let c = run(py, false, || core_clean::clean(&cloud, &opts))?;
    drop(cloud);
    let report = value_to_py(py, &c.report)?;
    let kept: Vec<u64> = c.kept.iter().map(|&k| k as u64).collect();
    Ok((
        PyArray1::from_vec(py, kept),
        cloud_to_py(py, c.cloud)?,
        report,
    ))
}

/// Cleans (optionally) and segments; returns (organ uint8, leaf uint32,
/// info dict = segmentation.json without file fields).
#[pyfunction]
#[pyo3(signature = (points, colors = None, normals = None, method = "auto", radius = None, min_points = None, up = None, clean = true))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn segment<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    colors: Option<PyReadonlyArray2<'_, f32>>,
    normals: Option<PyReadonlyArray2<'_, f64>>,
    method: &str,
    radius: Option<f64>,
    min_points: Option<usize>,
    up: Option<[f64; 3]>,
    clean: bool,
) -> PyResult<(
    Bound<'py, PyArray1<u8>>,
    Bound<'py, PyArray1<u32>>,
    Bound<'py, PyAny>,
)> {
    let opts = report::pipeline_options(method, radius, min_points, up, clean)
        .map_err(|e| py_err(e, false))?;
    let cloud = cloud_from(points, colors, normals)?;
    let (r, doc) = run(py, false, || {
        let t = std::time::Instant::now();
        let r = pipeline::segment_cloud(&cloud, &opts)?;
        let secs = t.elapsed().as_secs_f64();
        let seconds = serde_json::json!({
            "clean": r.timings.get("clean"),
            "segment": r.timings.get("segment"),
            "pipeline": secs,
        });
        let doc = report::segmentation_json(None, None, &opts, &r, None, seconds);
        Ok((r, doc))
    })?;
    let info = value_to_py(py, &doc)?;
    let seg = r.segmentation;
    Ok((
        PyArray1::from_vec(py, seg.organ),
        PyArray1::from_vec(py, seg.leaf),
        info,
    ))
}

fn scale_of(scale: Option<f64>, units: Option<&str>) -> PyResult<Option<f64>> {
    report::resolve_scale(scale, units).map_err(|e| py_err(e, false))
}

/// Segments and measures a cloud held in `cloud`, checking Ctrl-C between
/// the stages; with `area`, fills the leaf areas as `plantscan measure`
/// does (`report::fill_leaf_areas`). Returns the traits and the pipeline's
/// up axis.
fn measure_traits(
    py: Python<'_>,
    cloud: &PointCloud,
    opts: &SegmentPipelineOptions,
    scale: Option<f64>,
    area: bool,
) -> PyResult<(PlantTraits, Option<[f64; 3]>)> {
    let r = run(py, false, || pipeline::segment_cloud(cloud, opts))?;
    py.check_signals()?;
    let mut t = run(py, false, || report::measure_segmented(cloud, &r, scale))?;
    if area {
        py.check_signals()?;
        run(py, false, || {
            report::fill_leaf_areas(&mut t, cloud, &r, false).map(drop)
        })?;
    }
    Ok((t, r.up.map(|u| [u.x, u.y, u.z])))
}

fn to_json_text(v: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string_pretty(v)
        .map_err(|e| InternalError::new_err(format!("internal error: {e}")))
}

/// [`measure_traits`] as the traits.json text.
fn measure_cloud(
    py: Python<'_>,
    cloud: PointCloud,
    opts: SegmentPipelineOptions,
    scale: Option<f64>,
    area: bool,
) -> PyResult<String> {
    to_json_text(&measure_traits(py, &cloud, &opts, scale, area)?.0)
}

/// Cleans, segments and measures an in-memory cloud (leaf areas unless
/// `area` is false); returns the traits.json document as a dict.
#[pyfunction]
#[pyo3(signature = (points, colors = None, normals = None, scale = None, units = None, up = None, method = "auto", clean = true, area = true))]
#[allow(clippy::too_many_arguments)]
fn measure<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    colors: Option<PyReadonlyArray2<'_, f32>>,
    normals: Option<PyReadonlyArray2<'_, f64>>,
    scale: Option<f64>,
    units: Option<&str>,
    up: Option<[f64; 3]>,
    method: &str,
    clean: bool,
    area: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let scale = scale_of(scale, units)?;
    let opts =
        report::pipeline_options(method, None, None, up, clean).map_err(|e| py_err(e, false))?;
    let cloud = cloud_from(points, colors, normals)?;
    let text = measure_cloud(py, cloud, opts, scale, area)?;
    json_to_py(py, &text)
}

/// Reads a file as `plantscan measure` does (non-finite rows kept in
/// place) and measures it (leaf areas unless `area` is false); returns the
/// traits.json document as a dict.
#[pyfunction]
#[pyo3(signature = (path, scale = None, units = None, up = None, method = "auto", clean = true, area = true))]
#[allow(clippy::too_many_arguments)]
fn measure_file<'py>(
    py: Python<'py>,
    path: PathBuf,
    scale: Option<f64>,
    units: Option<&str>,
    up: Option<[f64; 3]>,
    method: &str,
    clean: bool,
    area: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let scale = scale_of(scale, units)?;
    let opts =
        report::pipeline_options(method, None, None, up, clean).map_err(|e| py_err(e, false))?;
    let ropts = ReadOptions {
        non_finite: NonFinitePolicy::Keep,
        ..Default::default()
    };
    let (cloud, _) = run(py, false, || io::read_cloud(&path, &ropts))?;
    py.check_signals()?;
    let text = measure_cloud(py, cloud, opts, scale, area).map_err(|e| {
        // Name the file, as the CLI does.
        let msg = format!("{}: {}", path.display(), e.value(py));
        PyErr::from_type(e.get_type(py), msg)
    })?;
    json_to_py(py, &text)
}

/// Per-leaf trimmed screened Poisson meshes and areas
/// (`plantscan_core::mesh::leaf_areas`, the code behind `plantscan measure
/// --meshes`): the points with a leaf id ≥ 1 (and organ 2 when `organ` is
/// given), `up` = the plant's up axis (normalised; default +z). Returns one
/// dict per leaf, increasing id: `id`, `points`, `vertices` (m×3 float64),
/// `faces` (k×3 uint32), `area` / `untrimmed` / `check` (the local
/// triangulation cross-check) / `difference` / `disagree`, `depth`,
/// `reason` (why `area` is None, or a remark).
#[pyfunction]
#[pyo3(signature = (points, leaf, organ = None, up = None, depth = None, trim = None, min_points = None, k = None, fill_holes = None))]
#[allow(clippy::too_many_arguments)]
fn leaf_meshes<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    leaf: PyReadonlyArray1<'_, u32>,
    organ: Option<PyReadonlyArray1<'_, u8>>,
    up: Option<[f64; 3]>,
    depth: Option<u32>,
    trim: Option<f64>,
    min_points: Option<usize>,
    k: Option<usize>,
    fill_holes: Option<bool>,
) -> PyResult<Bound<'py, PyList>> {
    use plantscan_core::mesh::{leaf_areas, AreaOptions};
    let pos = read_rows(&points, "points", Point3::new)?;
    let leaf = leaf.as_array();
    let organ = organ.as_ref().map(|o| o.as_array());
    for (what, n) in [
        ("leaf", Some(leaf.len())),
        ("organ", organ.map(|o| o.len())),
    ] {
        if let Some(n) = n.filter(|&n| n != pos.len()) {
            return Err(InputError::new_err(format!(
                "{what} has {n} values for {} points",
                pos.len()
            )));
        }
    }
    let u = Vector3::from(up.unwrap_or([0.0, 0.0, 1.0]));
    let un = u.norm();
    if !(un.is_finite() && un > 0.0) {
        return Err(OptionError::new_err(format!(
            "invalid option `up`: must be a finite non-zero vector, got {:?}",
            [u.x, u.y, u.z]
        )));
    }
    let u = u / un;
    let d = AreaOptions::default();
    let mut opts = AreaOptions {
        depth,
        keep_meshes: true,
        min_points: min_points.unwrap_or(d.min_points),
        k: k.unwrap_or(d.k),
        ..d
    };
    if let Some(t) = trim {
        opts.trim.threshold = t;
    }
    if let Some(f) = fill_holes {
        opts.trim.fill_holes = f;
    }
    opts.validate().map_err(|e| py_err(e, false))?;
    // The points `report::fill_leaf_areas` takes: labelled leaf points,
    // finite coordinates.
    let (mut lp, mut ll) = (Vec::new(), Vec::new());
    for (i, p) in pos.iter().enumerate() {
        let is_leaf = organ.is_none_or(|o| o[i] == plantscan_core::segment::ORGAN_LEAF);
        if is_leaf && leaf[i] >= 1 && p.iter().all(|c| c.is_finite()) {
            lp.push(*p);
            ll.push(leaf[i]);
        }
    }
    drop(pos);
    let areas = run(py, false, || leaf_areas(&lp, &ll, u, &opts))?;
    let out = PyList::empty(py);
    for la in areas {
        let d = PyDict::new(py);
        d.set_item("id", la.id)?;
        d.set_item("points", la.points)?;
        let (v, f) = match la.mesh {
            Some(m) => (m.vertices.positions, m.faces),
            None => (Vec::new(), Vec::new()),
        };
        d.set_item("vertices", rows3::<_, f64>(py, v)?)?;
        d.set_item("faces", rows3::<_, u32>(py, f)?)?;
        d.set_item("area", la.area)?;
        d.set_item("untrimmed", la.untrimmed)?;
        d.set_item("check", la.check)?;
        d.set_item("difference", la.difference)?;
        d.set_item("disagree", la.disagree)?;
        d.set_item("depth", la.depth)?;
        d.set_item("reason", la.reason)?;
        out.append(d)?;
    }
    Ok(out)
}

/// Reads a mesh (PLY with faces; other formats give no faces): a cloud
/// dict for the vertices plus `faces` (k×3 uint32) and `face_properties`
/// (name → 1-D array, e.g. the per-face `leaf` of `leaves.ply`).
#[pyfunction]
fn read_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let (m, rep) = run(py, false, || io::read_mesh(&path, &ReadOptions::default()))?;
    let d = cloud_to_py(py, m.vertices)?;
    d.set_item("faces", rows3::<_, u32>(py, m.faces)?)?;
    let props = PyDict::new(py);
    for p in m.face_properties {
        props.set_item(p.name, property_to_py(py, p.values))?;
    }
    d.set_item("face_properties", props)?;
    let info = PyDict::new(py);
    info.set_item("path", &rep.path)?;
    info.set_item("format", rep.format.to_string())?;
    info.set_item("warnings", rep.warnings)?;
    d.set_item("info", info)?;
    Ok(d)
}

/// Synthesizes a plant with exact ground truth; returns a dict with the
/// cloud arrays, per-point truth labels (organ, leaf) and truth.
#[pyfunction]
#[pyo3(signature = (species = "tomato", seed = 1, stage = 0.5, points = None, leaves = None, noise = None, outliers = None, holes = None, curl = None, ground = true, pot = false, random_frame = false))]
#[allow(clippy::too_many_arguments)]
fn synth<'py>(
    py: Python<'py>,
    species: &str,
    seed: u64,
    stage: f64,
    points: Option<usize>,
    leaves: Option<usize>,
    noise: Option<f64>,
    outliers: Option<f64>,
    holes: Option<usize>,
    curl: Option<f64>,
    ground: bool,
    pot: bool,
    random_frame: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let sp: Species = species.parse().map_err(|e| py_err(e, false))?;
    if !stage.is_finite() || !(0.0..=1.0).contains(&stage) {
        return Err(OptionError::new_err(format!(
            "invalid option `stage`: must be in [0, 1], got {stage}"
        )));
    }
    let mut o = SynthOptions::preset(sp, stage);
    o.seed = seed;
    o.leaf_count = leaves.or(o.leaf_count);
    o.target_points = points.or(o.target_points);
    if let Some(v) = noise {
        o.noise = v;
    }
    if let Some(v) = outliers {
        o.outliers = v;
    }
    if let Some(v) = holes {
        o.holes = v;
    }
    if let Some(v) = curl {
        o.curl = v;
    }
    o.ground = ground;
    o.pot = pot;
    if random_frame {
        o.transform = Some(core_synth::Similarity::random(seed));
    }
    o.validate().map_err(|e| py_err(e, false))?;
    let plant = run(py, false, || core_synth::generate(&o))?;
    let truth = value_to_py(py, &plant.truth)?;
    let d = cloud_to_py(py, plant.cloud)?;
    d.set_item("organ", PyArray1::from_vec(py, plant.organ))?;
    d.set_item("leaf", PyArray1::from_vec(py, plant.leaf))?;
    d.set_item("truth", truth)?;
    Ok(d)
}

/// The sparse model as Python objects: cameras (list of dicts), images and
/// points3D (dicts of numpy columns).
fn model_to_py<'py>(
    py: Python<'py>,
    rec: &plantscan_colmap::Reconstruction,
    d: &Bound<'py, PyDict>,
) -> PyResult<()> {
    let cams = PyList::empty(py);
    for c in rec.cameras.values() {
        let cd = PyDict::new(py);
        cd.set_item("id", c.id)?;
        cd.set_item("model", c.model.name())?;
        cd.set_item("width", c.width)?;
        cd.set_item("height", c.height)?;
        cd.set_item("params", PyArray1::from_vec(py, c.params.clone()))?;
        cams.append(cd)?;
    }
    d.set_item("cameras", cams)?;
    let im = PyDict::new(py);
    let ims: Vec<_> = rec.images.values().collect();
    let ids: Vec<u32> = ims.iter().map(|i| i.id).collect();
    let names: Vec<&str> = ims.iter().map(|i| i.name.as_str()).collect();
    let cam_ids: Vec<u32> = ims.iter().map(|i| i.camera_id).collect();
    let q: Vec<f64> = ims.iter().flat_map(|i| i.cam_from_world.q).collect();
    let t: Vec<[f64; 3]> = ims.iter().map(|i| i.cam_from_world.t).collect();
    let c: Vec<Point3<f64>> = ims.iter().map(|i| i.cam_from_world.center()).collect();
    let n2: Vec<u32> = ims.iter().map(|i| i.points2d.len() as u32).collect();
    let n3: Vec<u32> = ims.iter().map(|i| i.num_points3d() as u32).collect();
    im.set_item("id", PyArray1::from_vec(py, ids))?;
    im.set_item("name", PyList::new(py, names)?)?;
    im.set_item("camera_id", PyArray1::from_vec(py, cam_ids))?;
    let qa = Array2::from_shape_vec((ims.len(), 4), q)
        .map_err(|e| InternalError::new_err(format!("internal error: {e}")))?;
    im.set_item("quaternion", PyArray2::from_owned_array(py, qa))?;
    im.set_item("translation", rows3::<_, f64>(py, t)?)?;
    im.set_item("center", rows3::<_, f64>(py, c)?)?;
    im.set_item("points2d", PyArray1::from_vec(py, n2))?;
    im.set_item("points3d", PyArray1::from_vec(py, n3))?;
    d.set_item("images", im)?;
    let pd = PyDict::new(py);
    let pts: Vec<_> = rec.points3d.iter().collect();
    pd.set_item(
        "id",
        PyArray1::from_vec(py, pts.iter().map(|(id, _)| **id).collect()),
    )?;
    pd.set_item(
        "xyz",
        rows3::<_, f64>(py, pts.iter().map(|(_, p)| p.xyz).collect())?,
    )?;
    pd.set_item(
        "rgb",
        rows3::<_, u8>(py, pts.iter().map(|(_, p)| p.rgb).collect())?,
    )?;
    pd.set_item(
        "error",
        PyArray1::from_vec(py, pts.iter().map(|(_, p)| p.error).collect()),
    )?;
    pd.set_item(
        "track_length",
        PyArray1::from_vec(py, pts.iter().map(|(_, p)| p.track.len() as u32).collect()),
    )?;
    d.set_item("points3d", pd)?;
    Ok(())
}

/// Opens a COLMAP / VisualSFM workspace as `plantscan colmap` does
/// (discovery, densest cloud, cameras, up axis from the cameras checked
/// against the ground plane). Returns a dict: `workspace` (what discovery
/// found), `model` (where the cameras came from, or None), `cloud` (the
/// chosen cloud's arrays + `source` + `info`; None unless `cloud`),
/// `cameras`, `images`, `points3d`, `stats` (model_analyzer), `up`,
/// `up_axis`, `warnings`.
#[pyfunction]
#[pyo3(signature = (workspace, cloud = true))]
fn read_colmap<'py>(
    py: Python<'py>,
    workspace: PathBuf,
    cloud: bool,
) -> PyResult<Bound<'py, PyDict>> {
    use plantscan_colmap::{frame, workspace as ws, ModelStats};
    let (opened, read, up) = run(py, false, || {
        let o = ws::open_workspace(&workspace)?;
        let read = if cloud || o.model.is_none() {
            Some(o.read_cloud()?)
        } else {
            None
        };
        let up = match (&o.model, &read) {
            (Some(m), Some((c, _))) => Some(frame::choose_up(
                None,
                Some(&m.rec),
                &c.positions,
                c.colors.as_deref(),
            )?),
            _ => None,
        };
        Ok((o, read.filter(|_| cloud), up))
    })?;
    let d = PyDict::new(py);
    d.set_item("workspace", value_to_py(py, &opened.workspace)?)?;
    let mut warnings = opened.warnings.clone();
    match read {
        Some((c, rep)) => {
            let cd = cloud_to_py(py, c)?;
            cd.set_item("source", value_to_py(py, &opened.chosen)?)?;
            let info = PyDict::new(py);
            info.set_item("path", &rep.path)?;
            info.set_item("format", rep.format.to_string())?;
            info.set_item("points_in_file", rep.points_in_file)?;
            info.set_item("warnings", rep.warnings)?;
            cd.set_item("info", info)?;
            d.set_item("cloud", cd)?;
        }
        None => d.set_item("cloud", py.None())?,
    }
    match &opened.model {
        Some(m) => {
            d.set_item("model", &m.from)?;
            model_to_py(py, &m.rec, &d)?;
            d.set_item("stats", value_to_py(py, &ModelStats::of(&m.rec))?)?;
        }
        None => {
            for k in ["model", "stats", "cameras", "images", "points3d"] {
                d.set_item(k, py.None())?;
            }
        }
    }
    match up {
        Some(u) => {
            d.set_item("up", value_to_py(py, &u.report)?)?;
            d.set_item("up_axis", u.up)?;
            warnings.extend(u.warnings);
        }
        None => {
            d.set_item("up", py.None())?;
            d.set_item("up_axis", py.None())?;
        }
    }
    d.set_item("warnings", warnings)?;
    Ok(d)
}

/// Measures a COLMAP / VisualSFM workspace as `plantscan colmap` does and
/// returns its `colmap.json` document: the densest cloud, the up axis from
/// the cameras (or `up`), the scale from `scale` (cm per model unit) or
/// `known_distance` (`(A, B, LENGTH)` as on the command line) or `units`
/// (`"mm"`, `"cm"`, `"m"`: a model scaled already), leaf areas unless
/// `area` is false.
#[pyfunction]
#[pyo3(signature = (workspace, scale = None, known_distance = None, up = None, method = "auto", clean = true, area = true, units = None))]
#[allow(clippy::too_many_arguments)]
fn measure_colmap<'py>(
    py: Python<'py>,
    workspace: PathBuf,
    scale: Option<f64>,
    known_distance: Option<(String, String, String)>,
    up: Option<[f64; 3]>,
    method: &str,
    clean: bool,
    area: bool,
    units: Option<&str>,
) -> PyResult<Bound<'py, PyAny>> {
    use plantscan_colmap::frame::{self, KnownDistance, ScaleInfo};
    use plantscan_colmap::workspace as ws;
    let err = |e| py_err(e, false);
    let given_n = [scale.is_some(), known_distance.is_some(), units.is_some()]
        .iter()
        .filter(|&&g| g)
        .count();
    if given_n > 1 {
        return Err(OptionError::new_err(
            "invalid option `scale`: give one of scale, known_distance, units",
        ));
    }
    let kd = known_distance
        .map(|(a, b, l)| KnownDistance::parse(&a, &b, &l))
        .transpose()
        .map_err(err)?;
    let given = match units {
        Some(u) => Some(ScaleInfo::units(u).map_err(err)?),
        None => scale.map(ScaleInfo::given).transpose().map_err(err)?,
    };
    let (opened, cloud, scale, uc) = run(py, false, || {
        let o = ws::open_workspace(&workspace)?;
        let scale = match (&kd, &o.model) {
            (Some(kd), Some(m)) => frame::scale_from_known_distance(&m.rec, kd)?,
            (Some(_), None) => {
                return Err(Error::option(
                    "known-distance",
                    "needs a sparse model or .nvm (camera centres / 3D points)",
                ))
            }
            (None, _) => given.unwrap_or_else(ScaleInfo::unknown),
        };
        let (cloud, _) = o.read_cloud()?;
        let uc = frame::choose_up(
            up,
            o.model.as_ref().map(|m| &m.rec),
            &cloud.positions,
            cloud.colors.as_deref(),
        )?;
        Ok((o, cloud, scale, uc))
    })?;
    py.check_signals()?;
    let opts = report::pipeline_options(method, None, None, uc.up, clean).map_err(err)?;
    let label = opened.chosen.path.display().to_string();
    let (t, pipeline_up) = measure_traits(py, &cloud, &opts, scale.cm_per_unit, area)
        .map_err(|e| PyErr::from_type(e.get_type(py), format!("{label}: {}", e.value(py))))?;
    let mut warnings = opened.warnings.clone();
    warnings.extend(uc.warnings.iter().cloned());
    let doc = opened.report_json(&uc.report, pipeline_up, &scale, &warnings, &t);
    json_to_py(py, &to_json_text(&doc)?)
}

/// Writes a synthetic COLMAP workspace (`plantscan_colmap::synthetic`):
/// cameras on rings around a synthetic plant in a random frame and scale,
/// `sparse/0`, `dense/fused.ply` (+ `.vis`), `truth.json`. Returns the
/// files written, the true up axis and cm per model unit, and the truth.
#[pyfunction]
#[pyo3(signature = (path, species = "tomato", seed = 1, stage = 0.6, points = 30000, sparse_points = 800, per_ring = 12))]
#[allow(clippy::too_many_arguments)]
fn synth_colmap<'py>(
    py: Python<'py>,
    path: PathBuf,
    species: &str,
    seed: u64,
    stage: f64,
    points: usize,
    sparse_points: usize,
    per_ring: usize,
) -> PyResult<Bound<'py, PyDict>> {
    use plantscan_colmap::synthetic::{
        synthetic_model, write_synthetic_workspace, SyntheticOptions,
    };
    let sp: Species = species.parse().map_err(|e| py_err(e, false))?;
    if !stage.is_finite() || !(0.0..=1.0).contains(&stage) {
        return Err(OptionError::new_err(format!(
            "invalid option `stage`: must be in [0, 1], got {stage}"
        )));
    }
    let mut plant = SynthOptions::preset(sp, stage);
    plant.seed = seed;
    plant.transform = Some(core_synth::Similarity::random(seed + 100));
    plant.target_points = Some(points);
    plant.validate().map_err(|e| py_err(e, false))?;
    let o = SyntheticOptions {
        plant,
        points: sparse_points,
        per_ring,
        seed,
        ..Default::default()
    };
    let (m, files) = run(py, true, || {
        let m = synthetic_model(&o)?;
        let files = write_synthetic_workspace(&path, &m)?;
        Ok((m, files))
    })?;
    let d = PyDict::new(py);
    d.set_item("files", files)?;
    d.set_item("up", [m.up.x, m.up.y, m.up.z])?;
    d.set_item("cm_per_unit", m.cm_per_unit)?;
    d.set_item("truth", value_to_py(py, &m.plant.truth)?)?;
    Ok(d)
}

/// Names of the segmentation methods and the synthetic species.
#[pyfunction]
fn names<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("methods", PyList::new(py, report::METHODS)?)?;
    d.set_item(
        "species",
        PyList::new(py, Species::ALL.iter().map(|s| s.name()))?,
    )?;
    Ok(d)
}

/// Native part of the `plantscan` package.
#[pymodule]
fn _plantscan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("PlantscanError", py.get_type::<PlantscanError>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("OptionError", py.get_type::<OptionError>())?;
    m.add("OutputError", py.get_type::<OutputError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add_function(wrap_pyfunction!(read_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(write_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(clean, m)?)?;
    m.add_function(wrap_pyfunction!(segment, m)?)?;
    m.add_function(wrap_pyfunction!(measure, m)?)?;
    m.add_function(wrap_pyfunction!(measure_file, m)?)?;
    m.add_function(wrap_pyfunction!(leaf_meshes, m)?)?;
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(synth, m)?)?;
    m.add_function(wrap_pyfunction!(synth_colmap, m)?)?;
    m.add_function(wrap_pyfunction!(read_colmap, m)?)?;
    m.add_function(wrap_pyfunction!(measure_colmap, m)?)?;
    m.add_function(wrap_pyfunction!(names, m)?)?;
    Ok(())
}
