//! Ground truth of a synthetic plant (`truth.json`).
//!
//! All lengths are in **centimetres** and all points are given in the
//! **plant frame** (cm, z up, ground plane z = 0, stem base on the z axis)
//! unless the field name ends in `_model`, which is the same point in the
//! output frame ([`FrameTruth`]). Convert lengths with
//! `model = frame.scale × cm` and areas with `model = frame.scale² × cm²`.
//! Angles are in degrees. See `docs/synthetic-plants.md` for the precise
//! definition of every quantity.

use nalgebra::{Point3, Vector3};

use super::frame::Similarity;
use super::leaf::LeafGeometry;
use super::species::Species;
use super::SynthOptions;

/// The output frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameTruth {
    /// Human-readable units of the output cloud, e.g. `"cm"` or
    /// `"model units = 0.01 × cm"`.
    pub units: String,
    /// Model units per centimetre.
    pub scale: f64,
    /// The transform plant (cm) → model frame.
    pub similarity: Similarity,
    /// The homogeneous matrix `[scale·R t; 0 0 0 1]`, row-major:
    /// `x_model = matrix · [x_cm, 1]`.
    pub matrix: [[f64; 4]; 4],
    /// The plant's up direction (+z of the plant frame) in the model frame.
    pub up: Vector3<f64>,
    /// The ground plane z = 0 in the model frame: unit normal (= `up`) and
    /// offset, `normal · x = offset`.
    pub ground_plane: crate::geometry::Plane,
}

impl FrameTruth {
    /// The frame record of a similarity.
    pub fn new(sim: &Similarity) -> FrameTruth {
        let m = sim.matrix4();
        let mut matrix = [[0.0; 4]; 4];
        for (i, row) in matrix.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = m[(i, j)];
            }
        }
        let up = sim.apply_direction(&Vector3::z());
        let origin = sim.apply(&Point3::origin());
        let units = if sim.scale == 1.0 {
            "cm".to_string()
        } else {
            format!("model units = {} × cm", sim.scale)
        };
        FrameTruth {
            units,
            scale: sim.scale,
            similarity: *sim,
            matrix,
            up,
            ground_plane: crate::geometry::Plane {
                normal: up,
                offset: up.dot(&origin.coords),
            },
        }
    }

    /// A length in cm expressed in model units.
    pub fn length_to_model(&self, cm: f64) -> f64 {
        cm * self.scale
    }

    /// An area in cm² expressed in squared model units.
    pub fn area_to_model(&self, cm2: f64) -> f64 {
        cm2 * self.scale * self.scale
    }

    /// A plant-frame point in the model frame.
    pub fn point_to_model(&self, p: &Point3<f64>) -> Point3<f64> {
        self.similarity.apply(p)
    }

    /// A model-frame point in the plant frame (cm).
    pub fn point_to_cm(&self, p: &Point3<f64>) -> Point3<f64> {
        self.similarity.inverse_apply(p)
    }
}

/// Truth of one leaf blade.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LeafTruth {
    /// Leaf id, as in the `leaf` labels (1-based, in node order from the
    /// stem base up).
    pub id: u32,
    /// Index of the attachment node (0 = lowest).
    pub node_index: usize,
    /// Midrib arc length, stipule → apex (cm). Exact.
    pub length: f64,
    /// Flattened width: max over `s` of the cross-section arc length
    /// (= `2·half_width`, what a ruler on the flattened leaf reads; cm). Exact.
    pub flattened_width: f64,
    /// Chord width: max over `s` of the straight 3D distance between the two
    /// blade edges at `s` (cm). Numerical, ~1e-10 cm.
    pub chord_width: f64,
    /// Position of the widest cross-section along the midrib (cm from the
    /// stipule). Exact.
    pub widest_at: f64,
    /// One-sided surface area of the FULL blade, holes included (cm²).
    pub area: f64,
    /// Estimated absolute error of `area` (difference of two quadrature
    /// resolutions; typically < 1e-9 relative).
    pub area_error: f64,
    /// Area of the flattened blade, `∫ 2 w(s) ds` (cm²).
    pub flat_area: f64,
    /// Apex: the midrib's end (cm).
    pub apex: Point3<f64>,
    /// Stipule: the blade's base, where the midrib starts and the petiole
    /// (if any) ends (cm).
    pub stipule: Point3<f64>,
    /// Attachment node on the stem centreline (cm).
    pub node: Point3<f64>,
    /// Apex in the model frame.
    pub apex_model: Point3<f64>,
    /// Stipule in the model frame.
    pub stipule_model: Point3<f64>,
    /// Node in the model frame.
    pub node_model: Point3<f64>,
    /// Arc length of the node along the stem centreline from the stem base (cm).
    pub node_arclength: f64,
    /// Stem radius at the node (cm).
    pub stem_radius_at_node: f64,
    /// Petiole centreline arc length from the node (on the stem axis) to the
    /// stipule (cm); 0 for sessile / collar leaves (maize, lettuce), whose
    /// stipule is on the stem surface.
    pub petiole_length: f64,
    /// Petiole radius (cm); 0 when there is no petiole.
    pub petiole_radius: f64,
    /// Number of points labelled with this leaf (after holes).
    pub point_count: usize,
    /// Number of points removed from this leaf by occlusion holes.
    pub hole_points: usize,
    /// Number of holes cut in this leaf.
    pub holes: usize,
    /// Total midrib bending `θ(stipule) − θ(apex)` (degrees, positive = tip
    /// bends down).
    pub curl_deg: f64,
    /// V-fold angle of each half-blade at the midrib (degrees).
    pub fold_deg: f64,
    /// Angle of the blade edge's cross-section tangent above the flat
    /// direction, fold + cup, before margin waves (degrees).
    pub edge_angle_deg: f64,
    /// Elevation of the midrib at the stipule (degrees above horizontal).
    pub elevation_deg: f64,
    /// Azimuth of the leaf's vertical plane (degrees from +x).
    pub azimuth_deg: f64,
    /// Highest z of the blade surface (cm).
    pub top_z: f64,
    /// The complete blade parameters (rebuild the exact surface with
    /// [`LeafGeometry::surface`]).
    pub geometry: LeafGeometry,
}

/// Truth of the stem.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StemTruth {
    /// Stem base: the centreline's start, on the ground or the pot's soil
    /// surface (cm).
    pub base: Point3<f64>,
    /// Stem base in the model frame.
    pub base_model: Point3<f64>,
    /// Top of the centreline (apex of the stem, above the highest node; cm).
    pub top: Point3<f64>,
    /// Centreline arc length from the base to the highest node (cm) =
    /// [`Truth::stem_height`].
    pub height: f64,
    /// Whole centreline arc length, base to stem apex (cm).
    pub length: f64,
    /// Radius at the base (cm).
    pub radius_base: f64,
    /// Radius at the stem apex (cm).
    pub radius_top: f64,
    /// Lean of the stem at its base from vertical (degrees).
    pub lean_deg: f64,
    /// Change of the tangent's elevation from base to apex (degrees;
    /// negative = bending away from vertical).
    pub bend_deg: f64,
    /// The centreline.
    pub centreline: super::stem::Arc,
    /// Node arc lengths from the base, lowest first (cm).
    pub node_arclengths: Vec<f64>,
}

/// The pot, when present.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PotTruth {
    /// Outer radius at the rim (cm).
    pub top_radius: f64,
    /// Outer radius at the bottom (cm).
    pub bottom_radius: f64,
    /// Rim height above the ground (cm).
    pub height: f64,
    /// Soil surface height above the ground (cm).
    pub soil_z: f64,
    /// Colour name: `terracotta` or `dark`.
    pub colour: String,
}

/// Point counts by label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct PointCounts {
    /// All points.
    pub total: usize,
    /// Organ 0 (ground and pot).
    pub background: usize,
    /// Organ 1 (stem and petioles).
    pub stem: usize,
    /// Organ 2 (leaf blades).
    pub leaf: usize,
    /// Organ 3 (outliers).
    pub outlier: usize,
    /// Of `background`, the ground.
    pub ground: usize,
    /// Of `background`, the pot and its soil.
    pub pot: usize,
}

/// Everything known about a synthetic plant (serialised as `truth.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Truth {
    /// Format version of this record.
    pub version: u32,
    /// Species.
    pub species: Species,
    /// Growth stage in `[0, 1]`.
    pub stage: f64,
    /// Seed.
    pub seed: u64,
    /// The options the plant was generated with (after `target_points`
    /// resolution: `density` is the density actually used).
    pub options: SynthOptions,
    /// The output frame.
    pub frame: FrameTruth,
    /// Number of leaves (= number of distinct non-zero `leaf` labels that
    /// exist in the plant, even if holes removed all points of one).
    pub leaf_count: usize,
    /// Stem height: centreline arc length from the stem base to the highest
    /// leaf attachment node (cm).
    pub stem_height: f64,
    /// Plant height: highest z of the noise-free plant surface (stem,
    /// petioles, blades) minus the z of the stem base (cm). Equal to
    /// `plant_top_z` without a pot; with a pot it is measured from the soil.
    pub plant_height: f64,
    /// Highest z of the noise-free plant surface above the ground plane
    /// z = 0 (cm).
    pub plant_top_z: f64,
    /// Sum of the leaves' `area` (cm²).
    pub total_leaf_area: f64,
    /// Surface area of the stem and petioles that was sampled (cm²).
    pub stem_area: f64,
    /// Horizontal radius of the plant around the stem axis (max distance
    /// of a blade or petiole point from the z axis; cm).
    pub footprint_radius: f64,
    /// The stem.
    pub stem: StemTruth,
    /// The leaves, by id.
    pub leaves: Vec<LeafTruth>,
    /// The pot, if any.
    pub pot: Option<PotTruth>,
    /// Half side of the square ground patch, if any (cm).
    pub ground_half_size: Option<f64>,
    /// Amplitude of the ground's unevenness (cm).
    pub ground_unevenness: f64,
    /// Point counts.
    pub counts: PointCounts,
}

impl Truth {
    /// Serialises to pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("truth serialises")
    }

    /// Parses `truth.json`.
    pub fn from_json(s: &str) -> crate::Result<Truth> {
        serde_json::from_str(s)
            .map_err(|e| crate::Error::InvalidInput(format!("bad truth.json: {e}")))
    }

    /// The leaf with id `id`.
    pub fn leaf(&self, id: u32) -> Option<&LeafTruth> {
        self.leaves.iter().find(|l| l.id == id)
    }
}
