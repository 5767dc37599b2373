//! Plant traits from a segmented plant: leaf length and width (also for
//! curled leaves), stem height, plant height, leaf count, and per-leaf
//! geometry (stipule, apex, inclination, azimuth, a partial-leaf flag).
//!
//! The input is independent of the segmenter: positions, one organ code per
//! point ([`ORGAN_NONE`], [`ORGAN_STEM`], [`ORGAN_LEAF`]), one leaf id per
//! point (≥ 1 on leaf points), the up axis and optionally per-leaf hints,
//! the ground plane and the scale ([`TraitsInput`]). [`measure`] returns a
//! serde-serialisable [`PlantTraits`] (the `traits.json` of `plantscan
//! measure`).
//!
//! Two methods are computed side by side on every leaf:
//! * **default** (`length`, `width`, `width_chord`): a midrib that follows
//!   the surface. Geodesic distances from the leaf base on the leaf's kNN
//!   graph order the points; slice-wise midrib samples (the points nearest
//!   the middle of each slice across the blade) form a smoothed polyline;
//!   its ends are placed from the order statistics of the points beyond
//!   them (the last sampled point falls short of a pointed tip), or at the
//!   contact with the stem. Widths are measured on cross-sections
//!   perpendicular to that midrib: the arc length across the surface
//!   (flattened width) and the straight edge-to-edge distance (chord).
//! * **thesis** (`length_thesis`, `width_thesis`): the seed thesis's Eq. 6.1
//!   and 6.2 — stipule = the leaf point nearest the stem, apex = the leaf
//!   point farthest from it, a polyline through 5 intermediate band
//!   centroids; width = the largest distance between the outermost points of
//!   25 bands along the apex–stipule line.
//!
//! Stem height follows the (possibly bent) stem: the stem points are sliced
//! by geodesic distance from its base, each slice split into connected
//! pieces, the main stem followed piece by piece (petioles branch off), and
//! every leaf's attachment found on that centreline — directly for sessile
//! leaves, by extrapolating the petiole back into the stem otherwise.
//!
//! Every definition and unit is in `docs/traits.md`.

mod flat;
mod graph;
mod leaf;
mod stats;
mod stem;
mod thesis;
mod tube;

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geometry::Plane;
use crate::segment::{LeafInfo, ORGAN_LEAF, ORGAN_STEM};
use crate::spatial::SpatialIndex;

/// What [`measure`] works on. Build with [`TraitsInput::new`] and set the
/// optional fields.
#[derive(Debug, Clone, Copy)]
pub struct TraitsInput<'a> {
    /// Point positions (model units).
    pub positions: &'a [Point3<f64>],
    /// Organ code per point ([`crate::segment::ORGAN_NONE`],
    /// [`ORGAN_STEM`], [`ORGAN_LEAF`]); other codes are ignored.
    pub organ: &'a [u8],
    /// Leaf id per point (≥ 1 on leaf points; ignored elsewhere).
    pub leaf: &'a [u32],
    /// Up direction of the plant (any length).
    pub up: Vector3<f64>,
    /// Per-leaf hints of the segmenter (stipule used when the plant has no
    /// stem points).
    pub leaf_info: Option<&'a [LeafInfo]>,
    /// Ground plane (model units), for `plant.top_above_ground`.
    pub ground: Option<Plane>,
    /// Centimetres per model unit; `None` = report model units.
    pub scale_cm_per_unit: Option<f64>,
}

impl<'a> TraitsInput<'a> {
    /// An input without hints, ground plane or scale.
    pub fn new(
        positions: &'a [Point3<f64>],
        organ: &'a [u8],
        leaf: &'a [u32],
        up: Vector3<f64>,
    ) -> Self {
        TraitsInput {
            positions,
            organ,
            leaf,
            up,
            leaf_info: None,
            ground: None,
            scale_cm_per_unit: None,
        }
    }
}

/// Options of [`measure`]. Every length is relative (to the point spacing
/// or the leaf length), so the defaults fit any scale.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TraitsOptions {
    /// Neighbours per point in the surface graphs. Default 10.
    pub neighbors: usize,
    /// Largest number of slices along a leaf for the midrib. Default 32.
    pub midrib_slices: usize,
    /// Cross-sections along a leaf for the width. Default 40.
    pub width_sections: usize,
    /// Thickness of a width cross-section, as a fraction of the leaf length
    /// (at least 3 point spacings). Default 0.08.
    pub section_thickness: f64,
    /// Leaves with fewer points get straight-line estimates and the
    /// `partial` flag. Default 30.
    pub min_leaf_points: usize,
    /// A leaf whose points cover less than this fraction of its outline is
    /// flagged `partial`. Default 0.9.
    pub partial_coverage: f64,
    /// Place leaf ends and section edges beyond the last sampled points
    /// (sampling-gap and noise correction). Default true.
    pub end_correction: bool,
    /// How the default midrib is drawn. Default [`Midrib::Stiff`].
    pub midrib: Midrib,
    /// With [`Midrib::Stiff`], the midrib of a broad blade (flattened
    /// width / length ≥ 0.25) is the blade's reflection-symmetry axis in a
    /// flattening of its surface (landmark Isomap), not the slice
    /// centroids. Default true.
    pub flat_midrib: bool,
    /// Stem ring centres from a circle fit (Kåsa, in the plane normal to
    /// up) to each main slice piece instead of its robust centroid: the
    /// right axis where a thick, sparse stem's slices fall apart into
    /// arcs. Default false (it puts the stem base right — plant height
    /// 0.61 → 0.25 % — but the rosettes' top attachments sit above their
    /// nodes, and their stem height gets worse; docs/traits.md).
    pub stem_ring_fit: bool,
    /// A sessile blade's attachment is found by following the blade's
    /// base direction back to the stem surface and taking the centreline
    /// point level with that entry (the narrow first part of a blade carries
    /// few points, so its lowest points sit above the node). Default true.
    pub attach_follow_blade: bool,
    /// A petiole's attachment is where its pieces join the main stem's
    /// less the plant's median gap between join and node, measured on the
    /// petioles whose lines back to the centreline are well conditioned
    /// (`pool_petiole_joins` in `traits/stem.rs`); otherwise each petiole's own line.
    /// Default true.
    pub attach_pool_joins: bool,
}

/// Midrib of the default leaf method (`docs/traits.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Midrib {
    /// Slice centroids along the distance from the leaf base (geodesic;
    /// straight-line where that is safe), fitted by a stiff cubic spline
    /// with knots about two leaf widths apart.
    Stiff,
    /// The geodesic slice centroids as they are (the previous default:
    /// wanders round holes).
    Geodesic,
}

impl Default for TraitsOptions {
    fn default() -> Self {
        TraitsOptions {
            neighbors: 10,
            midrib_slices: 32,
            width_sections: 40,
            section_thickness: 0.08,
            min_leaf_points: 30,
            partial_coverage: 0.9,
            end_correction: true,
            midrib: Midrib::Stiff,
            flat_midrib: true,
            stem_ring_fit: false,
            attach_follow_blade: true,
            attach_pool_joins: true,
        }
    }
}

impl TraitsOptions {
    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if !(4..=64).contains(&self.neighbors) {
            return Err(Error::option(
                "neighbors",
                format!("must be in 4..=64, got {}", self.neighbors),
            ));
        }
        if !(4..=1000).contains(&self.midrib_slices) {
            return Err(Error::option(
                "midrib_slices",
                format!("must be in 4..=1000, got {}", self.midrib_slices),
            ));
        }
        if !(3..=1000).contains(&self.width_sections) {
            return Err(Error::option(
                "width_sections",
                format!("must be in 3..=1000, got {}", self.width_sections),
            ));
        }
        if !(self.section_thickness.is_finite() && (0.001..=0.5).contains(&self.section_thickness))
        {
            return Err(Error::option(
                "section_thickness",
                format!(
                    "must be a fraction of the leaf length in [0.001, 0.5], got {}",
                    self.section_thickness
                ),
            ));
        }
        if !(5..=1_000_000).contains(&self.min_leaf_points) {
            return Err(Error::option(
                "min_leaf_points",
                format!("must be in 5..=1000000, got {}", self.min_leaf_points),
            ));
        }
        if !(self.partial_coverage.is_finite() && (0.0..=1.0).contains(&self.partial_coverage)) {
            return Err(Error::option(
                "partial_coverage",
                format!("must be in [0, 1], got {}", self.partial_coverage),
            ));
        }
        Ok(())
    }
}

/// Traits of a whole plant (`traits.json`). Lengths are in `units`;
/// points are in the input's coordinates (model units).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlantTraits {
    /// `"cm"` when the scale is known, otherwise `"model units"`.
    pub units: String,
    /// Centimetres per model unit, when known.
    pub scale_cm_per_unit: Option<f64>,
    /// Unit up vector used.
    pub up: [f64; 3],
    /// Plant-level traits.
    pub plant: PlantSummary,
    /// One entry per leaf id, increasing.
    pub leaves: Vec<LeafTraits>,
    /// Parameters, timings and remarks.
    pub method: MethodInfo,
}

/// Plant-level traits. Lengths in the output units; `None` when the trait
/// cannot be measured (e.g. no stem points), with a remark in
/// `method.notes`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlantSummary {
    /// Length along the stem centreline from its base to the highest leaf
    /// attachment.
    pub stem_height: Option<f64>,
    /// Straight distance from the stem base to the highest leaf attachment
    /// (what a ruler held from base to node reads; ≤ `stem_height`).
    pub stem_height_straight: Option<f64>,
    /// Length along the stem centreline from its base to the stem apex.
    pub stem_length: Option<f64>,
    /// Stem diameter at its base, from the stem tube's cross-sections
    /// (circles through the stem's surface points, petioles left out),
    /// fitted along the lower half of the stem for its taper.
    pub stem_diameter: Option<f64>,
    /// Height of the highest plant point above the stem base (along up);
    /// above the lowest plant point when there are no stem points.
    pub plant_height: Option<f64>,
    /// Height of the highest plant point above the ground plane, when one
    /// was given.
    pub top_above_ground: Option<f64>,
    /// Number of leaves (distinct leaf ids with points).
    pub leaf_count: usize,
    /// Sum of the leaves' one-sided areas (filled by the area stage,
    /// `crate::mesh::area`; `None` here).
    pub leaf_area: Option<f64>,
    /// Number of leaves flagged `partial`.
    pub partial_leaves: usize,
    /// Id of the leaf with the highest attachment.
    pub highest_leaf: Option<u32>,
    /// Stem base (model coordinates).
    pub stem_base: Option<[f64; 3]>,
    /// Highest plant point (model coordinates).
    pub plant_top: Option<[f64; 3]>,
    /// Points labelled stem.
    pub stem_points: usize,
    /// Points labelled leaf (with an id).
    pub leaf_points: usize,
}

/// Traits of one leaf. Lengths in the output units, angles in degrees,
/// points in model coordinates.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LeafTraits {
    /// Leaf id (the `leaf` value of its points).
    pub id: u32,
    /// Number of points.
    pub points: usize,
    /// Length along the surface-following midrib, stipule → apex (default
    /// method).
    pub length: Option<f64>,
    /// Flattened width: the largest arc length across the surface of a
    /// cross-section perpendicular to the midrib.
    pub width: Option<f64>,
    /// Chord width: the largest straight distance between the two edges of
    /// a cross-section.
    pub width_chord: Option<f64>,
    /// Thesis Eq. 6.1: polyline stipule → 5 band centroids → apex.
    pub length_thesis: Option<f64>,
    /// Thesis Eq. 6.2: largest distance between the outermost points of 25
    /// bands along the apex–stipule line.
    pub width_thesis: Option<f64>,
    /// One-sided leaf area (filled by the area stage; `None` here).
    pub area: Option<f64>,
    /// Midrib start (blade base), default method.
    pub stipule: Option<[f64; 3]>,
    /// Midrib end (tip), default method.
    pub apex: Option<[f64; 3]>,
    /// Mean of the leaf points.
    pub centroid: Option<[f64; 3]>,
    /// Distance along the midrib from the stipule to the widest section.
    pub widest_at: Option<f64>,
    /// Angle between the blade's best-fit plane and the horizontal (0 =
    /// flat, 90 = vertical).
    pub inclination_deg: Option<f64>,
    /// Direction of stipule → apex in the horizontal plane, counter-clockwise
    /// about up from the model x axis projected on that plane (y if x is
    /// vertical), in [0, 360).
    pub azimuth_deg: Option<f64>,
    /// Elevation of stipule → apex above the horizontal (−90..90).
    pub elevation_deg: Option<f64>,
    /// Total turning of the midrib tangent from stipule to apex (degrees;
    /// 0 = straight).
    pub midrib_turn_deg: Option<f64>,
    /// Where the leaf attaches to the stem centreline (model coordinates).
    pub attachment: Option<[f64; 3]>,
    /// Length along the stem centreline from the stem base to `attachment`.
    pub attachment_height: Option<f64>,
    /// Estimated fraction of the leaf outline covered by points (1 =
    /// complete; holes and bites lower it).
    pub coverage: Option<f64>,
    /// Interior gaps (holes) found across cross-sections.
    pub holes: usize,
    /// The leaf looks incomplete (a hole, a bite or too few points): its
    /// length / width may be underestimated.
    pub partial: bool,
    /// Remarks (fallbacks used, degenerate geometry).
    pub notes: Vec<String>,
}

/// How the traits were computed.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MethodInfo {
    /// Method names: `"default"` (surface midrib) and `"thesis"`.
    pub name: String,
    /// Options used.
    pub options: TraitsOptions,
    /// Parameters actually used (model units unless the name says).
    pub parameters: BTreeMap<String, f64>,
    /// Wall time of each stage, seconds.
    pub timings: BTreeMap<String, f64>,
    /// Remarks.
    pub notes: Vec<String>,
}

fn arr(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// Measures every trait (see the [module docs](self)).
///
/// Errors: mismatched array lengths, a non-finite or zero up vector, a
/// non-finite or non-positive scale, non-finite labelled positions, or a
/// plant with neither stem nor leaf points.
pub fn measure(input: &TraitsInput, opts: &TraitsOptions) -> Result<PlantTraits> {
    opts.validate()?;
    let t_all = Instant::now();
    let n = input.positions.len();
    if input.organ.len() != n || input.leaf.len() != n {
        return Err(Error::InvalidInput(format!(
            "traits: {} positions but {} organ codes and {} leaf ids",
            n,
            input.organ.len(),
            input.leaf.len()
        )));
    }
    let un = input.up.norm();
    if !(un.is_finite() && un > 0.0) {
        return Err(Error::option("up", "must be a finite, non-zero vector"));
    }
    let up = input.up / un;
    if let Some(s) = input.scale_cm_per_unit {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::option(
                "scale",
                format!("cm per unit must be finite and > 0, got {s}"),
            ));
        }
    }
    let mut by_leaf: BTreeMap<u32, Vec<Point3<f64>>> = BTreeMap::new();
    let mut stem_pts: Vec<Point3<f64>> = Vec::new();
    for i in 0..n {
        let p = input.positions[i];
        let labelled =
            input.organ[i] == ORGAN_STEM || (input.organ[i] == ORGAN_LEAF && input.leaf[i] >= 1);
        if labelled && !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return Err(Error::InvalidInput(format!(
                "traits: point {i} has non-finite coordinates"
            )));
        }
        match input.organ[i] {
            ORGAN_STEM => stem_pts.push(p),
            ORGAN_LEAF if input.leaf[i] >= 1 => by_leaf.entry(input.leaf[i]).or_default().push(p),
            _ => {}
        }
    }
    if stem_pts.is_empty() && by_leaf.is_empty() {
        return Err(Error::InvalidInput(
            "traits: no stem or leaf points (nothing is labelled as a plant organ)".into(),
        ));
    }
    let mut notes = Vec::new();
    let mut timings = BTreeMap::new();
    let mut parameters = BTreeMap::new();

    // Stem.
    let t = Instant::now();
    let stem_index = if stem_pts.is_empty() {
        None
    } else {
        Some(SpatialIndex::new(&stem_pts))
    };
    let stem_model = stem::StemModel::build(&stem_pts, stem_index.as_ref(), &up, opts);
    match (&stem_model, stem_pts.len()) {
        (_, 0) => notes.push("no stem points: stem height not measured".to_string()),
        (None, k) => notes.push(format!(
            "stem too small or degenerate ({k} points): stem height not measured"
        )),
        (Some(m), _) => {
            parameters.insert("stem_spacing".into(), m.spacing);
            parameters.insert("stem_slice".into(), m.slice);
        }
    }
    timings.insert("stem".into(), t.elapsed().as_secs_f64());

    // Plant axis (fallback leaf-base reference without stem points).
    let all_plant: Vec<&Point3<f64>> = stem_pts.iter().chain(by_leaf.values().flatten()).collect();
    let centroid =
        all_plant.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / all_plant.len() as f64;
    let axis = (Point3::from(centroid), up);

    // Leaves (parallel).
    let t = Instant::now();
    let hints: BTreeMap<u32, Point3<f64>> = input
        .leaf_info
        .map(|li| {
            li.iter()
                .filter_map(|l| l.stipule.map(|s| (l.id, s)))
                .collect()
        })
        .unwrap_or_default();
    let leaf_list: Vec<(&u32, &Vec<Point3<f64>>)> = by_leaf.iter().collect();
    let stem_ref = stem_index.as_ref().map(|ix| (ix, stem_pts.as_slice()));
    let measured: Vec<(leaf::LeafMeasure, thesis::ThesisMeasure)> = leaf_list
        .par_iter()
        .map(|(id, pts)| {
            let ctx = leaf::LeafContext {
                stem: stem_ref,
                hint: hints.get(id).copied(),
                axis,
                up,
            };
            let base = leaf::base_reference(pts, &ctx);
            let m = leaf::measure_leaf(pts, &ctx, &base, opts);
            let th = thesis::measure_leaf(pts, &ctx, &base);
            (m, th)
        })
        .collect();
    timings.insert("leaves".into(), t.elapsed().as_secs_f64());

    // Attachments and plant-level traits.
    let sc = input.scale_cm_per_unit.unwrap_or(1.0);
    let mut leaves = Vec::with_capacity(leaf_list.len());
    let mut highest: Option<(f64, u32, Point3<f64>, bool)> = None;
    let mut spacings = Vec::new();
    let mut sigmas = Vec::new();
    let mut atts: Vec<Option<stem::Attachment>> = measured
        .iter()
        .map(|(m, th)| {
            let sm = stem_model.as_ref()?;
            let (b, dir) = match m.attach_base.or(m.stipule) {
                Some(b) => (b, m.attach_dir.filter(|_| opts.attach_follow_blade)),
                None => (th.stipule?, None),
            };
            sm.attachment(&b, dir.as_ref(), &stem_pts, stem_index.as_ref()?)
        })
        .collect();
    // Petioles re-measured from their joins with the main stem.
    if let (Some(sm), true) = (stem_model.as_ref(), opts.attach_pool_joins) {
        stem::pool_petiole_joins(
            &mut atts,
            sm.length(),
            |s| sm.point_at(s),
            |s0, b, s| sm.top_petiole_join(s0, b, s),
        );
    }
    // An unsure attachment (base away from the stem) still counts when the
    // base is no farther than the petioles this plant's sure leaves show
    // (a petiole the stem labels missed); farther ones are left out of
    // stem height unless no leaf is sure.
    let reach_bound = 1.25
        * atts
            .iter()
            .flatten()
            .filter(|a| a.sure)
            .map(|a| a.reach)
            .fold(0.0, f64::max);
    let trusted = |a: &stem::Attachment| a.sure || a.reach <= reach_bound;
    for (((id, pts), (m, th)), att) in leaf_list.iter().zip(&measured).zip(&atts) {
        let att = *att;
        spacings.extend(m.spacing);
        sigmas.extend(m.sigma);
        if let Some(a) = att {
            // Trusted attachments outrank the others; the highest wins.
            let key = (trusted(&a), a.s);
            if highest.is_none_or(|x| (key.0 && !x.3) || (key.0 == x.3 && key.1 > x.0)) {
                highest = Some((a.s, **id, a.point, key.0));
            }
        }
        let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len() as f64;
        let (azimuth, elevation) = match (m.stipule, m.apex) {
            (Some(s), Some(a)) => angles(&(a - s), &up),
            _ => (None, None),
        };
        let mut leaf_notes = m.notes.clone();
        leaf_notes.extend(th.notes.iter().cloned());
        if att.is_some_and(|a| !trusted(&a)) {
            leaf_notes.push(
                "attachment: the leaf's base is away from the stem (projected; unsure)".into(),
            );
        }
        leaves.push(LeafTraits {
            id: **id,
            points: pts.len(),
            length: m.length.map(|v| v * sc),
            width: m.width.map(|v| v * sc),
            width_chord: m.chord.map(|v| v * sc),
            length_thesis: th.length.map(|v| v * sc),
            width_thesis: th.width.map(|v| v * sc),
            area: None,
            stipule: m.stipule.as_ref().map(arr),
            apex: m.apex.as_ref().map(arr),
            centroid: Some([c.x, c.y, c.z]),
            widest_at: m.widest_at.map(|v| v * sc),
            inclination_deg: m.inclination_deg,
            azimuth_deg: azimuth,
            elevation_deg: elevation,
            midrib_turn_deg: m.turn_deg,
            attachment: att.map(|a| arr(&a.point)),
            attachment_height: att.map(|a| a.s * sc),
            coverage: m.coverage,
            holes: m.holes,
            partial: m.partial,
            notes: leaf_notes,
        });
    }
    if let Some(v) = stats::median(&spacings) {
        parameters.insert("leaf_spacing_median".into(), v);
    }
    if let Some(v) = stats::median(&sigmas) {
        parameters.insert("leaf_noise_median".into(), v);
    }

    // Plant top: mean of the three highest plant points.
    let mut hs: Vec<(f64, usize)> = all_plant
        .iter()
        .enumerate()
        .map(|(i, p)| (p.coords.dot(&up), i))
        .collect();
    let k = hs.len().min(3);
    hs.select_nth_unstable_by(k - 1, |a, b| b.0.total_cmp(&a.0));
    let top_h = hs[..k].iter().map(|x| x.0).sum::<f64>() / k as f64;
    let top_pt = *all_plant[hs[..k]
        .iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(0, |x| x.1)];
    let base = stem_model.as_ref().map(|s| s.base);
    let base_h = match base {
        Some(b) => b.coords.dot(&up),
        None => all_plant
            .iter()
            .map(|p| p.coords.dot(&up))
            .fold(f64::INFINITY, f64::min),
    };
    let top_above_ground = input.ground.and_then(|g| {
        let nn = g.normal.norm();
        if !(nn.is_finite() && nn > 0.0 && g.offset.is_finite()) {
            return None;
        }
        let (nrm, off) = if g.normal.dot(&up) < 0.0 {
            (-g.normal / nn, -g.offset / nn)
        } else {
            (g.normal / nn, g.offset / nn)
        };
        // Height of the top above the plane along up.
        let c = nrm.dot(&up);
        if c.abs() < 1e-6 {
            return None;
        }
        let d = nrm.dot(&top_pt.coords) - off + (top_h - top_pt.coords.dot(&up)) * c;
        Some(d / c)
    });
    let stem_height = highest.and_then(|(h, _, _, _)| stem_model.as_ref().map(|_| h));
    let stem_height_straight = match (highest, base) {
        (Some((_, _, p, _)), Some(b)) => Some((p - b).norm()),
        _ => None,
    };
    if stem_model.is_some() && highest.is_none() && !by_leaf.is_empty() {
        notes.push("no leaf attachment found on the stem: stem height not measured".into());
    }
    let plant = PlantSummary {
        stem_height: stem_height.map(|v| v * sc),
        stem_height_straight: stem_height_straight.map(|v| v * sc),
        stem_length: stem_model.as_ref().map(|s| s.length() * sc),
        stem_diameter: stem_model
            .as_ref()
            .and_then(|s| s.base_diameter())
            .map(|v| v * sc),
        plant_height: Some((top_h - base_h).max(0.0) * sc),
        top_above_ground: top_above_ground.map(|v| v * sc),
        leaf_count: leaves.len(),
        leaf_area: None,
        partial_leaves: leaves.iter().filter(|l| l.partial).count(),
        highest_leaf: highest.map(|h| h.1),
        stem_base: base.as_ref().map(arr),
        plant_top: Some(arr(&top_pt)),
        stem_points: stem_pts.len(),
        leaf_points: by_leaf.values().map(Vec::len).sum(),
    };
    timings.insert("total".into(), t_all.elapsed().as_secs_f64());
    Ok(PlantTraits {
        units: if input.scale_cm_per_unit.is_some() {
            "cm".into()
        } else {
            "model units".into()
        },
        scale_cm_per_unit: input.scale_cm_per_unit,
        up: [up.x, up.y, up.z],
        plant,
        leaves,
        method: MethodInfo {
            name: "default (surface midrib, geodesic sections) + thesis (Eq. 6.1, 6.2)".into(),
            options: *opts,
            parameters,
            timings,
            notes,
        },
    })
}

/// Azimuth (degrees in [0, 360)) and elevation (degrees) of direction `d`.
fn angles(d: &Vector3<f64>, up: &Vector3<f64>) -> (Option<f64>, Option<f64>) {
    let len = d.norm();
    if !(len > 0.0 && len.is_finite()) {
        return (None, None);
    }
    let (e1, e2) = horizontal_frame(up);
    let h = d - up * d.dot(up);
    let elev = (d.dot(up) / len).clamp(-1.0, 1.0).asin().to_degrees();
    let az = if h.norm() > 1e-12 * len {
        let a = h.dot(&e2).atan2(h.dot(&e1)).to_degrees();
        Some(if a < 0.0 { a + 360.0 } else { a })
    } else {
        None
    };
    (az, Some(elev))
}

/// Horizontal reference axes: the model x axis projected on the plane
/// normal to `up` (y when x is nearly vertical), and `up × e1`.
pub(crate) fn horizontal_frame(up: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let mut e1 = Vector3::x() - up * up.x;
    if e1.norm() < 0.1 {
        e1 = Vector3::y() - up * up.y;
    }
    let e1 = e1.normalize();
    (e1, up.cross(&e1))
}
