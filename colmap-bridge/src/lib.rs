//! # plantscan-colmap
//!
//! The COLMAP (and VisualSFM) bridge of plantscan: sparse models in text
//! and binary ([`model`], [`binary`], [`text`], [`io`]), the statistics
//! `colmap model_analyzer` prints ([`analyze`]), dense workspaces
//! ([`dense`]), workspace discovery ([`workspace`]), the up axis and metric
//! scale of an SfM frame ([`frame`]), VisualSFM `.nvm` import ([`nvm`]), and
//! a seeded synthetic model for tests ([`synthetic`]).
//!
//! Errors are `plantscan_core::Error`; every file error names the file and
//! the record. Nothing here panics on malformed input, and counts are
//! checked against the file size before anything is allocated.
#![warn(missing_docs)]

pub mod align;
pub mod analyze;
pub mod binary;
pub mod dense;
pub mod frame;
pub mod io;
pub mod model;
pub mod nvm;
pub mod rendered;
pub mod synthetic;
pub mod text;
pub mod workspace;

pub use analyze::ModelStats;
pub use io::{read_model, write_model, ModelFormat};
pub use model::{Camera, CameraModel, Image, Point2D, Point3D, Reconstruction, Rigid3};
