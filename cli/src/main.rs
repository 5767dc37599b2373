//! The `plantscan` command-line tool.
fn main() {}
