//! Surface meshes from point clouds and leaf area (`docs/mesh.md`).
//!
//! Geometry only, no pipeline: [`normals`] (PCA normals, MST orientation),
//! [`poisson`] (screened Poisson reconstruction on an adaptive octree with a
//! cascadic conjugate-gradient solver, marching-tetrahedra extraction and
//! per-vertex sampling density), [`trim`] (density trimming, small-piece
//! removal, interior hole filling, topology checks) and [`area`] (per-leaf
//! area with an independent local-triangulation cross-check).

pub mod area;
mod grid;
pub mod normals;
pub mod poisson;
pub mod trim;

pub use area::{
    enclosed_trim_density, leaf_area, leaf_areas, plant_leaf_area, AreaOptions, LeafArea,
};
pub use normals::{estimate_normals, NormalOptions, Orientation, OrientedCloud};
pub use poisson::{reconstruct, PoissonMesh, PoissonOptions, PoissonReport};
pub use trim::{
    enclosed_density, topology, trim, EnclosedOptions, Topology, TrimOptions, TrimReport,
};

use crate::cloud::{Mesh, PointCloud, Property, PropertyValues};

/// Concatenates meshes into one, with an int face property `leaf` holding
/// each part's id.
pub fn combine_leaf_meshes(parts: &[(u32, &Mesh)]) -> Mesh {
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    let mut leaf = Vec::new();
    for (id, m) in parts {
        let base = pos.len() as u32;
        pos.extend_from_slice(&m.vertices.positions);
        for f in &m.faces {
            faces.push([f[0] + base, f[1] + base, f[2] + base]);
            leaf.push(*id as i32);
        }
    }
    Mesh {
        vertices: PointCloud::from_positions(pos),
        faces,
        face_properties: vec![Property {
            name: "leaf".into(),
            values: PropertyValues::I32(leaf),
        }],
    }
}
