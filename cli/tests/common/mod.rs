//! What the end-to-end tests of the `plantscan` binary share: run it, check
//! its exit status (printing both streams when it failed), read its JSON.
//! Each test binary uses a subset, hence the `dead_code` allowance.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `plantscan ARGS` in `dir` (the current directory when `None`).
pub fn plantscan_in(dir: Option<&Path>, args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_plantscan"));
    c.args(args).env("NO_COLOR", "1");
    if let Some(d) = dir {
        c.current_dir(d);
    }
    c.output().expect("plantscan runs")
}

/// Runs `plantscan ARGS`.
pub fn plantscan(args: &[&str]) -> Output {
    plantscan_in(None, args)
}

/// Exit code and both streams, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Stdout of a run that must have succeeded.
pub fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}", text(out));
    String::from_utf8(out.stdout.clone()).expect("utf-8 stdout")
}

/// Stdout, as JSON, of a run that must have succeeded.
pub fn json(out: &Output) -> serde_json::Value {
    serde_json::from_str(&ok(out)).expect("stdout is JSON")
}

/// A temporary path as `&str` (they are UTF-8 here).
pub fn p(path: &Path) -> &str {
    path.to_str().expect("utf-8 temp path")
}
