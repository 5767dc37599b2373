//! `plantscan batch`: `plantscan measure` over many inputs, in parallel,
//! resumable, one result folder per input plus `summary.csv` (and
//! `growth.csv` for time series). See `docs/batch.md`.
//!
//! Inputs are classified by [`InputKind`]; a new kind (COLMAP workspaces)
//! plugs in there and in [`measure_one`] — everything else (ids, hashes,
//! resume, summary) is kind-independent.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plantscan_core::io::{self, Format};
use plantscan_core::report;
use plantscan_core::Error;
use rayon::prelude::*;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

use super::measure;
use crate::Global;

/// Per-input marker file: written last, after every output, so its presence
/// with a matching hash and options means the input is done.
pub const DONE_NAME: &str = "batch.json";
/// The table of all inputs, one row each.
pub const SUMMARY_CSV: &str = "summary.csv";
/// Traits over dates, per plant (written when some input has a date).
pub const GROWTH_CSV: &str = "growth.csv";

/// Arguments of `plantscan batch`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "For every input, DIR/<id>/ gets the files of `plantscan measure` \
(segmented.ply, segmentation.json, traits.json, traits.csv) and batch.json (input path, SHA-256 \
of its content, options). DIR/summary.csv has one row per input: id, plant, date, status, \
plant traits, mean leaf length/width, error. Inputs named PLANT_YYYY-MM-DD.ext (or listed in \
--manifest with path,plant,date) form time series: DIR/growth.csv lists each plant's traits \
by date. Re-running skips inputs whose content and options are unchanged (--force redoes \
them). A bad input is reported and skipped; the exit code is then 3 (some inputs failed).\n\n\
Examples:\n  \
plantscan batch scans/*.ply --out results/\n  \
plantscan batch scans/ --out results/ --jobs 2 --units mm\n  \
plantscan batch --manifest plants.csv --out results/"
)]
pub struct Args {
    /// Input clouds, or folders of clouds (.ply, .pcd, .xyz/.txt/.csv/.pts).
    #[arg(value_name = "INPUTS")]
    pub inputs: Vec<PathBuf>,
    /// Output folder (one sub-folder per input, summary.csv).
    #[arg(long, short, value_name = "DIR")]
    pub out: PathBuf,
    /// CSV with a header naming columns `path`, and optionally `plant` and
    /// `date` (YYYY-MM-DD); paths relative to the manifest's folder.
    #[arg(long, value_name = "CSV")]
    pub manifest: Option<PathBuf>,
    /// Inputs processed at once (default: all cores). Each input's own
    /// work shares the same threads.
    #[arg(long, short, value_name = "N")]
    pub jobs: Option<usize>,
    /// Redo inputs even when their results are up to date.
    #[arg(long)]
    pub force: bool,
    /// Scale, up axis and segmentation (as `measure`).
    #[command(flatten)]
    pub opts: measure::MeasureFlags,
}

/// What an input is; decides how it is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    /// A point-cloud file.
    Cloud,
    /// A COLMAP workspace (folder with `sparse/` or `dense/`): recognised,
    /// not measured yet (extension point for the COLMAP reader).
    Colmap,
}

/// One input of the batch.
#[derive(Debug, Clone)]
pub struct Item {
    /// Path as given (or resolved from the manifest).
    pub path: PathBuf,
    /// Kind of input.
    pub kind: InputKind,
    /// Result folder name, unique in the batch.
    pub id: String,
    /// Plant id (time series key).
    pub plant: String,
    /// Date `YYYY-MM-DD`, when known.
    pub date: Option<String>,
}

/// How one input ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// `ok`, `skipped` (up to date) or `failed`.
    pub status: &'static str,
    /// traits.json (ok/skipped).
    pub traits: Option<Value>,
    /// Error message (failed).
    pub error: Option<String>,
    /// Wall time, seconds.
    pub seconds: f64,
}

fn is_date(s: &str) -> bool {
    let b = s.as_bytes();
    b.len() == 10
        && b[4] == b'-'
        && b[7] == b'-'
        && b.iter()
            .enumerate()
            .all(|(i, c)| i == 4 || i == 7 || c.is_ascii_digit())
        && (1..=12).contains(&s[5..7].parse::<u32>().unwrap_or(0))
        && (1..=31).contains(&s[8..10].parse::<u32>().unwrap_or(0))
}

/// Plant id and date from a file stem `PLANT_YYYY-MM-DD` (also `-` or `.`
/// before the date, or the date first: `YYYY-MM-DD_PLANT`).
pub fn plant_and_date(stem: &str) -> (String, Option<String>) {
    if stem.len() > 11 {
        let (head, tail) = stem.split_at(stem.len() - 10);
        if is_date(tail) && head.ends_with(['_', '-', '.']) {
            return (head[..head.len() - 1].to_string(), Some(tail.to_string()));
        }
        let (head, tail) = stem.split_at(10);
        if is_date(head) && tail.starts_with(['_', '-', '.']) {
            return (tail[1..].to_string(), Some(head.to_string()));
        }
    }
    (stem.to_string(), None)
}

fn is_cloud_file(p: &Path) -> bool {
    p.is_file() && Format::from_extension(p).is_some()
}

fn classify(p: &Path) -> Option<InputKind> {
    if p.is_dir() && (p.join("sparse").is_dir() || p.join("dense").is_dir()) {
        Some(InputKind::Colmap)
    } else if p.is_file() {
        Some(InputKind::Cloud)
    } else {
        None
    }
}

/// Parses a manifest: header with `path` and optional `plant`, `date`.
/// A manifest row: path, plant, date.
type Row = (PathBuf, Option<String>, Option<String>);

fn read_manifest(path: &Path) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        crate::exit::CliError::Input(format!("cannot read {}: {e}", path.display()))
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let cells = |l: &str| -> Vec<String> {
        l.split(',')
            .map(|c| c.trim().trim_matches('"').to_string())
            .collect()
    };
    let header = cells(lines.next().unwrap_or_default());
    let col = |n: &str| header.iter().position(|h| h.eq_ignore_ascii_case(n));
    let bad = |msg: String| -> anyhow::Error {
        Error::format(path, plantscan_core::FormatProblem::BadValue, msg).into()
    };
    let pc = col("path").ok_or_else(|| bad("the header has no `path` column".into()))?;
    let (plc, dc) = (col("plant"), col("date"));
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        let c = cells(l);
        let get = |k: Option<usize>| k.and_then(|k| c.get(k)).filter(|s| !s.is_empty()).cloned();
        let p = get(Some(pc)).ok_or_else(|| bad(format!("row {}: empty path", i + 2)))?;
        let date = get(dc);
        if let Some(d) = &date {
            if !is_date(d) {
                return Err(bad(format!("row {}: date `{d}` is not YYYY-MM-DD", i + 2)));
            }
        }
        out.push((base.join(p), get(plc), date));
    }
    Ok(out)
}

/// The batch's inputs: the given paths (folders expanded to the clouds in
/// them, sorted) and the manifest's rows; unique ids.
pub fn collect_inputs(a: &Args) -> Result<Vec<Item>> {
    let mut raw: Vec<Row> = Vec::new();
    for p in &a.inputs {
        if p.is_dir() && classify(p) != Some(InputKind::Colmap) {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| {
                    crate::exit::CliError::Input(format!("cannot read {}: {e}", p.display()))
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| is_cloud_file(f))
                .collect();
            files.sort();
            raw.extend(files.into_iter().map(|f| (f, None, None)));
        } else {
            raw.push((p.clone(), None, None));
        }
    }
    if let Some(m) = &a.manifest {
        raw.extend(read_manifest(m)?);
    }
    if raw.is_empty() {
        return Err(Error::option(
            "inputs",
            "no inputs: give clouds, folders of clouds or --manifest",
        )
        .into());
    }
    let mut used = BTreeMap::<String, usize>::new();
    let mut items = Vec::with_capacity(raw.len());
    for (path, plant, date) in raw {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "input".into());
        let (p2, d2) = plant_and_date(&stem);
        let (plant, date) = match (plant, date) {
            (Some(p), d) => (p, d.or(d2)),
            (None, Some(d)) => (p2, Some(d)),
            (None, None) => (p2, d2),
        };
        let base: String = stem
            .chars()
            .map(|c| {
                if c.is_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let n = used.entry(base.clone()).or_insert(0);
        *n += 1;
        let id = if *n == 1 { base } else { format!("{base}-{n}") };
        items.push(Item {
            kind: classify(&path).unwrap_or(InputKind::Cloud),
            path,
            id,
            plant,
            date,
        });
    }
    Ok(items)
}

/// SHA-256 of a file's content (hex).
pub fn content_hash(path: &Path) -> Result<String, Error> {
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// The options that change results, as stored in `batch.json`.
fn options_key(a: &Args) -> Value {
    json!({
        "plantscan_version": env!("CARGO_PKG_VERSION"),
        "method": format!("{:?}", a.opts.seg.method).to_lowercase(),
        "scale": a.opts.scale,
        "units": a.opts.units.map(|u| format!("{u:?}").to_lowercase()),
        "up": a.opts.up,
        "no_clean": a.opts.seg.no_clean,
        "ascii": a.opts.seg.ascii,
    })
}

/// The finished result of `item` in `dir` when its hash and options match.
fn up_to_date(dir: &Path, hash: &str, options: &Value) -> Option<Value> {
    let done: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(DONE_NAME)).ok()?).ok()?;
    if done.get("sha256")?.as_str()? != hash || done.get("options")? != options {
        return None;
    }
    serde_json::from_str(&std::fs::read_to_string(dir.join(measure::TRAITS_JSON)).ok()?).ok()
}

/// Measures one input into `dir` (the extension point for new kinds).
fn measure_one(item: &Item, dir: &Path, a: &Args) -> Result<Value> {
    match item.kind {
        InputKind::Cloud => {
            let ma = measure::Args {
                cloud: item.path.clone(),
                out: dir.to_path_buf(),
                opts: a.opts.clone(),
                meshes: false,
                no_area: false,
            };
            let quiet = Global {
                json: false,
                quiet: true,
            };
            let m = measure::measure_into(&ma, quiet)?;
            Ok(serde_json::from_str(&m.json)?)
        }
        InputKind::Colmap => Err(Error::InvalidInput(format!(
            "{}: COLMAP workspaces are not supported by `batch` yet; export the dense cloud \
             (fused.ply) and give that",
            item.path.display()
        ))
        .into()),
    }
}

/// Runs one input: skip if up to date, else measure and mark done. Never
/// panics out (a panic is an error of this input).
fn process(item: &Item, a: &Args, options: &Value) -> Outcome {
    let t = Instant::now();
    let dir = a.out.join(&item.id);
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<(bool, Value)> {
        let hash = match item.kind {
            InputKind::Cloud => content_hash(&item.path)
                .map_err(|e| crate::exit::CliError::Input(format!("cannot read {e}")))?,
            InputKind::Colmap => String::new(),
        };
        if !a.force {
            if let Some(t) = up_to_date(&dir, &hash, options) {
                return Ok((true, t));
            }
        }
        // A stale marker must not survive a failed re-run.
        let _ = std::fs::remove_file(dir.join(DONE_NAME));
        let traits = measure_one(item, &dir, a)?;
        let done = json!({
            "input": item.path,
            "sha256": hash,
            "options": options,
            "plant": item.plant,
            "date": item.date,
        });
        let text = serde_json::to_string_pretty(&done)?;
        io::write_atomic(
            &dir.join(DONE_NAME),
            std::slice::from_ref(&item.path),
            |w| w.write_all(text.as_bytes()),
        )?;
        Ok((false, traits))
    }));
    let seconds = t.elapsed().as_secs_f64();
    match r {
        Ok(Ok((skipped, traits))) => Outcome {
            status: if skipped { "skipped" } else { "ok" },
            traits: Some(traits),
            error: None,
            seconds,
        },
        Ok(Err(e)) => Outcome {
            status: "failed",
            traits: None,
            error: Some(format!("{e:#}")),
            seconds,
        },
        Err(p) => Outcome {
            status: "failed",
            traits: None,
            error: Some(format!(
                "internal error: {}",
                p.downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_default()
            )),
            seconds,
        },
    }
}

/// Plant trait keys of `traits.json` in summary column order (names as in
/// [`report::plant_columns`] without the unit suffix).
const PLANT_KEYS: [&str; 8] = [
    "stem_height",
    "stem_height_straight",
    "stem_length",
    "stem_diameter",
    "plant_height",
    "top_above_ground",
    "leaf_count",
    "partial_leaves",
];

fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn num_cell(v: Option<&Value>) -> String {
    match v {
        Some(Value::Number(n)) => n.to_string(),
        _ => String::new(),
    }
}

fn leaf_mean(t: &Value, key: &str) -> String {
    let vals: Vec<f64> = t["leaves"]
        .as_array()
        .map(|ls| ls.iter().filter_map(|l| l[key].as_f64()).collect())
        .unwrap_or_default();
    if vals.is_empty() {
        String::new()
    } else {
        format!("{}", vals.iter().sum::<f64>() / vals.len() as f64)
    }
}

/// Trait columns (with unit suffix `u`) and their values for one result.
fn trait_columns(u: &str) -> Vec<String> {
    let mut c = report::plant_columns(u);
    c.push(format!("leaf_length_mean_{u}"));
    c.push(format!("leaf_width_mean_{u}"));
    c
}

fn trait_values(t: Option<&Value>) -> Vec<String> {
    match t {
        None => vec![String::new(); PLANT_KEYS.len() + 2],
        Some(t) => {
            let mut v: Vec<String> = PLANT_KEYS
                .iter()
                .map(|k| num_cell(t["plant"].get(*k)))
                .collect();
            v.push(leaf_mean(t, "length"));
            v.push(leaf_mean(t, "width"));
            v
        }
    }
}

/// `summary.csv`: one row per input, in input order.
pub fn summary_csv(items: &[Item], outcomes: &[Outcome], unit: &str) -> String {
    let mut head = vec!["id", "plant", "date", "input", "status", "seconds", "units"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    head.extend(trait_columns(unit));
    head.push("error".into());
    let mut s = head.join(",") + "\n";
    for (it, o) in items.iter().zip(outcomes) {
        let t = o.traits.as_ref();
        let mut row = vec![
            csv_cell(&it.id),
            csv_cell(&it.plant),
            it.date.clone().unwrap_or_default(),
            csv_cell(&it.path.display().to_string()),
            o.status.to_string(),
            format!("{:.3}", o.seconds),
            t.and_then(|t| t["units"].as_str())
                .unwrap_or("")
                .to_string(),
        ];
        row.extend(trait_values(t));
        row.push(csv_cell(o.error.as_deref().unwrap_or("")));
        s += &(row.join(",") + "\n");
    }
    s
}

/// Days from 0000-03-01 (proleptic Gregorian) of `YYYY-MM-DD`.
fn day_number(d: &str) -> i64 {
    let (y, m, dd) = (
        d[0..4].parse::<i64>().unwrap_or(0),
        d[5..7].parse::<i64>().unwrap_or(1),
        d[8..10].parse::<i64>().unwrap_or(1),
    );
    let (y, m) = if m <= 2 { (y - 1, m + 9) } else { (y, m - 3) };
    365 * y + y / 4 - y / 100 + y / 400 + (153 * m + 2) / 5 + dd - 1
}

/// `growth.csv`: for every plant with dated results, its traits by date
/// (`days` since its first date), sorted by plant then date; `None` when
/// no input has a date.
pub fn growth_csv(items: &[Item], outcomes: &[Outcome], unit: &str) -> Option<String> {
    let mut rows: Vec<(&str, &str, &Item, &Outcome)> = items
        .iter()
        .zip(outcomes)
        .filter_map(|(it, o)| {
            let d = it.date.as_deref()?;
            o.traits.as_ref()?;
            Some((it.plant.as_str(), d, it, o))
        })
        .collect();
    if rows.is_empty() {
        return None;
    }
    rows.sort_by(|a, b| (a.0, a.1).cmp(&(b.0, b.1)));
    let mut head: Vec<String> = ["plant", "date", "days", "id"].map(String::from).into();
    head.extend(trait_columns(unit));
    let mut s = head.join(",") + "\n";
    let mut first: BTreeMap<&str, i64> = BTreeMap::new();
    for (plant, date, it, o) in rows {
        let d0 = *first.entry(plant).or_insert_with(|| day_number(date));
        let mut row = vec![
            csv_cell(plant),
            date.to_string(),
            (day_number(date) - d0).to_string(),
            csv_cell(&it.id),
        ];
        row.extend(trait_values(o.traits.as_ref()));
        s += &(row.join(",") + "\n");
    }
    Some(s)
}

/// Runs the command.
pub fn run(a: Args, g: Global) -> Result<()> {
    let t0 = Instant::now();
    a.opts.cm_per_unit()?;
    if a.jobs == Some(0) {
        return Err(Error::option("jobs", "must be at least 1").into());
    }
    let items = collect_inputs(&a)?;
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    let options = options_key(&a);
    let unit = if a.opts.scale.is_some() || a.opts.units.is_some() {
        "cm"
    } else {
        "units"
    };

    let bar = ProgressBar::with_draw_target(
        Some(items.len() as u64),
        if g.quiet {
            ProgressDrawTarget::hidden()
        } else {
            ProgressDrawTarget::stderr()
        },
    );
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} plants, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = a.jobs {
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let outcomes: Vec<Outcome> = pool.install(|| {
        items
            .par_iter()
            .with_max_len(1)
            .map(|it| {
                let o = process(it, &a, &options);
                if let Some(e) = &o.error {
                    bar.suspend(|| log::error!("{}: {e}", it.path.display()));
                }
                bar.set_message(format!("({} {})", it.id, o.status));
                bar.inc(1);
                o
            })
            .collect()
    });
    bar.finish_and_clear();

    let protect: Vec<PathBuf> = items.iter().map(|i| i.path.clone()).collect();
    let summary = summary_csv(&items, &outcomes, unit);
    let sp = a.out.join(SUMMARY_CSV);
    io::write_atomic(&sp, &protect, |w| w.write_all(summary.as_bytes()))?;
    let growth = growth_csv(&items, &outcomes, unit);
    let gp = a.out.join(GROWTH_CSV);
    if let Some(gcsv) = &growth {
        io::write_atomic(&gp, &protect, |w| w.write_all(gcsv.as_bytes()))?;
    }
    let count = |s: &str| outcomes.iter().filter(|o| o.status == s).count();
    let (ok, skipped, failed) = (count("ok"), count("skipped"), count("failed"));
    let secs = t0.elapsed().as_secs_f64();
    if g.json {
        super::print_json(&json!({
            "inputs": items.len(), "ok": ok, "skipped": skipped, "failed": failed,
            "seconds": secs, "summary": sp, "growth": growth.as_ref().map(|_| &gp),
            "failures": items.iter().zip(&outcomes).filter(|(_, o)| o.error.is_some())
                .map(|(i, o)| json!({"input": i.path, "error": o.error})).collect::<Vec<_>>(),
        }))?;
    } else if !g.quiet {
        println!(
            "{} inputs: {ok} measured, {skipped} up to date, {failed} failed ({secs:.1} s) → {}{}",
            items.len(),
            sp.display(),
            if growth.is_some() {
                format!(", {}", gp.display())
            } else {
                String::new()
            }
        );
    }
    if failed > 0 {
        return Err(Error::InvalidInput(format!(
            "{failed} of {} inputs failed (see {} and the messages above)",
            items.len(),
            sp.display()
        ))
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plant_ids_and_dates_from_names() {
        assert_eq!(
            plant_and_date("plantA_2026-03-01"),
            ("plantA".into(), Some("2026-03-01".into()))
        );
        assert_eq!(
            plant_and_date("2026-03-01-p7"),
            ("p7".into(), Some("2026-03-01".into()))
        );
        assert_eq!(
            plant_and_date("plantA_2026-13-01"),
            ("plantA_2026-13-01".into(), None)
        );
        assert_eq!(plant_and_date("scan"), ("scan".into(), None));
        assert_eq!(day_number("2026-03-01") - day_number("2026-02-01"), 28);
        assert_eq!(day_number("2024-03-01") - day_number("2024-02-01"), 29);
        assert_eq!(day_number("2027-01-01") - day_number("2026-01-01"), 365);
    }
}
