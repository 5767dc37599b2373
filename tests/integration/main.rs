//! plantscan integration tests: one binary, one module per area.
mod synth;
mod clean;
mod io;
