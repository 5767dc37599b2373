//! Generates the C++ side of the `cxx` bridge (`src/lib.rs`): the header
//! `plantscan-meshlab/src/lib.rs.h` under `target/cxxbridge/`, included by
//! the MeshLab plugin, and its glue code, bundled into the staticlib.

fn main() {
    cxx_build::bridge("src/lib.rs")
        .flag_if_supported("-std=c++17")
        .compile("plantscan-meshlab-bridge");
    println!("cargo:rerun-if-changed=src/lib.rs");
}
