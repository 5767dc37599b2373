//! plantscan integration tests: one binary, one module per area.
mod clean;
mod common;
mod io;
mod mesh;
mod segment_auto;
mod segment_baselines;
mod synth;
mod traits;
