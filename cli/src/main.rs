//! The `plantscan` command-line tool: plant traits from point clouds.
//!
//! Thin layer over `plantscan-core`: argument parsing, progress, human and
//! JSON output, exit codes. All the work lives in the library.

mod commands;
mod exit;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// plantscan — plant traits from 3D point clouds.
///
/// Turns a point cloud of a plant (laser scan, SfM/phone capture, COLMAP
/// output) into traits: leaf count, leaf length and width, stem height,
/// plant height. Run `plantscan demo` to see the whole pipeline on a
/// built-in synthetic plant.
#[derive(Debug, Parser)]
#[command(name = "plantscan", version, about, long_about = None, propagate_version = true)]
#[command(after_help = "Examples:\n  \
    plantscan demo                                  run everything on a built-in synthetic plant\n  \
    plantscan synth --species maize --out maize/    write a synthetic maize plant with ground truth\n  \
    plantscan info maize/plant.ply                  what is in a cloud\n  \
    plantscan clean maize/plant.ply --out clean.ply remove ground, pot and outliers\n  \
    plantscan segment maize/plant.ply --out seg/    stem and leaves, every point labelled\n  \
    plantscan measure maize/plant.ply --out m/      leaf length/width, stem height, leaf count\n\n\
    Exit codes: 0 success, 1 internal error, 2 bad usage or option, 3 unreadable or invalid input,\n\
    4 output refused or not writable.")]
struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true, value_name = "N")]
    threads: Option<usize>,

    /// Print a machine-readable JSON summary on stdout instead of text.
    #[arg(long, global = true)]
    json: bool,

    /// Print nothing but errors (and the JSON summary if --json).
    #[arg(long, short, global = true)]
    quiet: bool,

    /// More log output (-v info, -vv debug).
    #[arg(long, short, global = true, action = clap::ArgAction::Count)]
    verbose: u8,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Synthesize a plant with exact ground truth (cloud, labels, truth.json).
    Synth(commands::synth::Args),
    /// Clean a cloud: ground/pot, outliers, background; keep the plant.
    Clean(commands::clean::Args),
    /// Segment a cloud into stem and individual leaves (every point labelled).
    Segment(commands::segment::Args),
    /// Measure traits: leaf length/width, stem and plant height, leaf count.
    Measure(commands::measure::Args),
    /// Describe a point-cloud file: format, points, attributes, extent, spacing.
    Info(commands::info::Args),
    /// Run the whole pipeline on a built-in synthetic plant; no input needed.
    Demo(commands::demo::Args),
    /// Measure many clouds in parallel (resumable): a folder each + summary.csv.
    Batch(commands::batch::Args),
    /// COLMAP/VisualSFM workspace → traits; `convert` and `analyze` models.
    Colmap(commands::colmap::Args),
    /// Screened Poisson surface of a cloud (optionally trimmed to the samples).
    Mesh(commands::mesh::Args),
    /// MeshLab plugin: `install` it where pymeshlab or MeshLab loads it.
    Meshlab(commands::meshlab::Args),
}

/// Options shared by every command once parsed.
#[derive(Debug, Clone, Copy)]
pub struct Global {
    /// `--json` given.
    pub json: bool,
    /// `--quiet` given.
    pub quiet: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        _ => "debug",
    };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(level))
        .format_timestamp(None)
        .format_target(false)
        .init();
    if let Some(n) = cli.threads {
        if n == 0 {
            eprintln!("error: --threads must be at least 1");
            return ExitCode::from(exit::USAGE);
        }
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("error: cannot start {n} threads: {e}");
            return ExitCode::from(exit::INTERNAL);
        }
    }
    let g = Global {
        json: cli.json,
        quiet: cli.quiet,
    };
    let result = match cli.command {
        Command::Synth(a) => commands::synth::run(a, g),
        Command::Clean(a) => commands::clean::run(a, g),
        Command::Segment(a) => commands::segment::run(a, g),
        Command::Measure(a) => commands::measure::run(a, g),
        Command::Info(a) => commands::info::run(a, g),
        Command::Demo(a) => commands::demo::run(a, g),
        Command::Batch(a) => commands::batch::run(a, g),
        Command::Colmap(a) => commands::colmap::run(a, g),
        Command::Mesh(a) => commands::mesh::run(a, g),
        Command::Meshlab(a) => commands::meshlab::run(a, g),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit::code_for(&e))
        }
    }
}
