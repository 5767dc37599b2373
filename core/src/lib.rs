//! # plantscan-core
//!
//! Plant phenotyping from 3D point clouds: the data model ([`cloud`]), file
//! I/O ([`io`]), a spatial index ([`spatial`]), automatic cleaning
//! ([`clean`]), segmentation into stem and leaves ([`segment`]) and the
//! pipeline that chains cleaning and segmentation ([`pipeline`]), metrics
//! ([`metrics`]), and synthetic plants with exact ground truth ([`synth`]).
//! See `ARCHITECTURE.md` at the repository root for how the parts fit.
#![warn(missing_docs)]

pub mod clean;
pub mod cloud;
pub mod error;
pub mod geometry;
pub mod io;
pub mod mesh;
pub mod metrics;
pub mod numeric;
pub mod pipeline;
pub mod report;
pub mod segment;
pub mod spatial;
pub mod synth;
pub mod traits;

pub use cloud::{ColorDepth, Mesh, PointCloud, Property, PropertyValues};
pub use error::{Error, FormatProblem, Result};
