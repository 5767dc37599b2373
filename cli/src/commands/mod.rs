//! One module per subcommand, plus the helpers they share.

pub mod batch;
pub mod clean;
pub mod colmap;
pub mod demo;
pub mod info;
pub mod measure;
pub mod mesh;
pub mod meshlab;
pub mod segment;
pub mod synth;

use std::path::{Path, PathBuf};

use anyhow::Result;
use plantscan_core::io::{self, ReadOptions, ReadReport};
use plantscan_core::{Error, PointCloud};

use crate::exit::CliError;

/// Reads a cloud, mapping "cannot open/read" to the input exit code; the
/// reader logs its warnings (dropped NaN points, skipped elements).
pub fn read_input(path: &Path) -> Result<(PointCloud, ReadReport)> {
    read_input_with(path, &ReadOptions::default())
}

/// [`read_input`] with explicit reader options.
pub fn read_input_with(path: &Path, opts: &ReadOptions) -> Result<(PointCloud, ReadReport)> {
    match io::read_cloud(path, opts) {
        // The reader has logged its warnings (silenced by --quiet).
        Ok((cloud, report)) => Ok((cloud, report)),
        Err(Error::Io { path, source }) => {
            Err(CliError::Input(format!("cannot read {}: {source}", path.display())).into())
        }
        Err(e) => Err(e.into()),
    }
}

/// Parses `X,Y,Z` into a unit vector.
pub fn parse_vec3(s: &str) -> std::result::Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers like 0,0,1, got `{s}`"
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .map_err(|_| format!("`{p}` is not a number"))?;
        if !v[i].is_finite() {
            return Err(format!("`{p}` is not finite"));
        }
    }
    if v.iter().map(|x| x * x).sum::<f64>() == 0.0 {
        return Err("the vector must not be zero".into());
    }
    Ok(v)
}

/// Parses a number in `[0, 1]`.
pub fn parse_unit_interval(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be between 0 and 1, got {v}"))
    }
}

/// The default output beside `input`: `DIR/STEM.SUFFIX.ply`.
pub fn beside(input: &Path, suffix: &str) -> PathBuf {
    let stem = input
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "cloud".into());
    input.with_file_name(format!("{stem}.{suffix}.ply"))
}

/// Prints a JSON value on stdout.
pub fn print_json(v: &serde_json::Value) -> Result<()> {
    print_text(&serde_json::to_string_pretty(v)?)
}

/// Prints `text` and a newline on stdout; a closed pipe (`| head`) is not
/// an error.
pub fn print_text(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
