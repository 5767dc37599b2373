//! Command-line arguments shared by the evaluation examples
//! (`seg_eval_auto`, `traits_eval`, `area_eval`): `--name value` options,
//! flags, comma-separated lists, and the synthetic set's selection.
#![allow(dead_code)]

use std::str::FromStr;

use plantscan_core::synth::Species;

/// The example's arguments (program name skipped).
pub struct Args(Vec<String>);

impl Args {
    pub fn from_env() -> Args {
        Args(std::env::args().skip(1).collect())
    }

    /// The value after `name`, if given.
    pub fn get(&self, name: &str) -> Option<String> {
        let i = self.0.iter().position(|a| a == name)?;
        self.0.get(i + 1).cloned()
    }

    /// The value after `name` parsed, or `default` (also when unparsable).
    pub fn parse_or<T: FromStr>(&self, name: &str, default: T) -> T {
        self.get(name)
            .and_then(|s| s.parse().ok())
            .unwrap_or(default)
    }

    /// The comma-separated list after `name`, or `default`.
    pub fn list_or<T: FromStr>(&self, name: &str, default: Vec<T>) -> Vec<T> {
        self.get(name).map_or(default, |s| list(&s))
    }

    /// Overwrites `field` with the value after `name`, when given and
    /// parsable (experiment overrides of library defaults).
    pub fn set<T: FromStr>(&self, name: &str, field: &mut T) {
        if let Some(v) = self.get(name).and_then(|s| s.parse().ok()) {
            *field = v;
        }
    }

    /// Whether the flag `name` is present.
    pub fn has(&self, name: &str) -> bool {
        self.0.iter().any(|a| a == name)
    }
}

/// Comma-separated values (unparsable ones skipped).
pub fn list<T: FromStr>(s: &str) -> Vec<T> {
    s.split(',').filter_map(|x| x.trim().parse().ok()).collect()
}

/// Which synthetic plants to evaluate: `--points`, `--seeds`, `--stages`,
/// `--species`, `--holes`.
pub struct SetArgs {
    pub points: usize,
    pub seeds: Vec<u64>,
    pub stages: Vec<f64>,
    pub species: Vec<Species>,
    pub holes: usize,
}

impl SetArgs {
    /// The evaluation set's defaults: 150 000 points, seeds 1–3, stages
    /// 0.3 and 0.8, every species, 6 holes.
    pub fn parse(a: &Args) -> SetArgs {
        SetArgs {
            points: a.parse_or("--points", 150_000),
            seeds: a.list_or("--seeds", vec![1, 2, 3]),
            stages: a.list_or("--stages", vec![0.3, 0.8]),
            species: a.list_or("--species", Species::ALL.to_vec()),
            holes: a.parse_or("--holes", 6),
        }
    }
}
