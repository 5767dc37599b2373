//! Synthetic plants with exact ground truth — plantscan's own test and
//! benchmark data.
//!
//! [`generate`] builds a plant of a [`Species`] at a growth stage from
//! parametric surfaces, samples points uniformly over their true surface
//! area, adds the imperfections of real scans (noise, occlusion holes,
//! outliers, ground, pot) and returns the cloud with per-point labels and a
//! [`Truth`] record whose values are exact or converged numerical integrals
//! of the very surfaces the points were drawn from.
//!
//! # Frames and units
//! The plant is built in the **plant frame**: centimetres, z up, ground plane
//! z = 0, stem base on the z axis. The optional [`SynthOptions::transform`]
//! (a [`Similarity`]) then maps it to the output frame: `x_out = scale·R·x_cm
//! + t`; model units are `scale × cm`. Truth lengths and areas are in cm and
//! cm² (multiply by `scale` / `scale²`); truth points are given in both frames
//! (`apex` and `apex_model`, ...). See [`FrameTruth`].
//!
//! # Plant model
//! * **Stem**: a tube (radius tapering from the base to 60 % at the apex,
//!   80 % for rosettes) around a circular-arc centreline in a vertical plane
//!   (lean at the base plus a gentle bend), from the base (ground, or the
//!   pot's soil surface) past the highest node to a hemispherical apex cap.
//! * **Nodes** along the centreline; one leaf per node, azimuths following
//!   the species' phyllotaxis (137.5° spiral; 180° distichous for maize),
//!   with jitter.
//! * **Petioles** (chilli, tomato, cauliflower): tubes around a circular arc
//!   from the node on the stem axis to the stipule, in the leaf's vertical
//!   plane, meeting the blade tangentially. Petioles are labelled as **stem**
//!   (organ 1, leaf 0). Sessile / collar leaves (maize, lettuce) start on the
//!   stem surface.
//! * **Blades**: [`LeafGeometry`] surfaces (midrib curl, V-fold, U-cup,
//!   margin waves, twist; see the `leaf` docs). Leaves that would pierce the
//!   ground or the pot are uncurled (then raised) until they clear it by 3 mm;
//!   the truth records the final shape.
//! * **Tomato** leaves are compound in reality; here each is one large ovate
//!   blade on a long petiole (a documented simplification).
//!
//! # Sampling
//! Points are drawn exactly uniformly by area on the exact surfaces (rejection
//! sampling in the parameter domain, see `surface`), `round(density × area)`
//! per surface — blades, stem, petioles, cap, ground, pot alike. Then
//! occlusion holes (discs in the blade's flattened `(s, t·w(s))` domain; the
//! truth area stays that of the FULL blade), isotropic gaussian noise
//! (σ = `noise` cm per axis), uniform outliers in the 10 %-expanded bounding
//! box, the transform, and a deterministic shuffle of the point order.
//!
//! # Labels
//! `organ`: 0 background (ground, pot, pot soil), 1 stem (stem, apex cap,
//! petioles), 2 leaf blade, 3 outlier. `leaf`: the leaf id (1..=leaf_count,
//! in node order from the base) for blade points, 0 otherwise.
//!
//! # Determinism
//! Same options (including seed) → bit-identical output, independent of the
//! number of threads: all randomness comes from ChaCha8 streams tied to fixed
//! work chunks.
//!
//! The precise definitions of every truth quantity are in
//! `docs/synthetic-plants.md`.

mod frame;
mod leaf;
mod output;
mod paint;
mod quad;
pub mod render;
mod scene;
mod species;
mod stem;
mod surface;
mod truth;

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::cloud::{ColorDepth, PointCloud, PropertyValues};
use crate::error::{Error, Result};

pub use frame::Similarity;
pub use leaf::{LeafGeometry, LeafSurface, CURL_SEGMENTS};
pub use output::write_plant;
pub use paint::exg_minus_exr;
pub use species::{SizeProfile, Species, SpeciesParams};
pub use stem::Arc;
pub use truth::{FrameTruth, LeafTruth, PointCounts, PotTruth, StemTruth, Truth};

use paint::Paint;
use scene::{Ground, PotPart, PotSurface};
use surface::{Sample, Sampler, Surface};

/// Organ label of background points (ground, pot, pot soil).
pub const ORGAN_BACKGROUND: u8 = 0;
/// Organ label of stem points (stem, apex cap, petioles).
pub const ORGAN_STEM: u8 = 1;
/// Organ label of leaf-blade points.
pub const ORGAN_LEAF: u8 = 2;
/// Organ label of outlier points.
pub const ORGAN_OUTLIER: u8 = 3;

/// Upper bound on the number of points one call may generate.
pub const MAX_POINTS: usize = 100_000_000;

/// Options of [`generate`]. Start from [`SynthOptions::preset`] and adjust.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SynthOptions {
    /// Species.
    pub species: Species,
    /// Growth stage in `[0, 1]`: 0 seedling, 1 mature. Scales leaf count,
    /// leaf size, stem height and radius, curl.
    pub stage: f64,
    /// Leaf count, overriding the preset for the stage (1..=80).
    pub leaf_count: Option<usize>,
    /// Sampling density, points per cm² of true surface (blades, stem,
    /// petioles, ground and pot alike). Ignored when `target_points` is set.
    pub density: f64,
    /// Standard deviation of the gaussian position noise, cm per axis.
    pub noise: f64,
    /// Number of occlusion holes cut in blades (distributed over the leaves
    /// by area).
    pub holes: usize,
    /// Outlier points, as a fraction of the other points (`[0, 1]`).
    pub outliers: f64,
    /// Add a soil-coloured ground square.
    pub ground: bool,
    /// Grow the plant in a pot (stem base on the pot's soil surface).
    pub pot: bool,
    /// Multiplier on the preset blade deformation: curl, fold, cup, margin
    /// waves and twist (0 = perfectly flat, straight blades; `[0, 3]`).
    pub curl: f64,
    /// Transform from the plant frame (cm, z up) to the output frame;
    /// `None` = identity.
    pub transform: Option<Similarity>,
    /// Seed of every random choice.
    pub seed: u64,
    /// If set, the density is chosen so the cloud has about this many points
    /// (before holes; outliers included).
    pub target_points: Option<usize>,
    /// Shuffle the point order (as real files are not ordered by organ).
    pub shuffle: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions::preset(Species::Tomato, 0.5)
    }
}

impl SynthOptions {
    /// The preset of a species at a growth stage (clamped to `[0, 1]`):
    /// density 10 points/cm², noise 0.05 cm, no holes, no outliers, ground,
    /// no pot, curl ×1, identity transform, seed 0, shuffled.
    pub fn preset(species: Species, stage: f64) -> Self {
        SynthOptions {
            species,
            stage: if stage.is_finite() {
                stage.clamp(0.0, 1.0)
            } else {
                0.5
            },
            leaf_count: None,
            density: 10.0,
            noise: 0.05,
            holes: 0,
            outliers: 0.0,
            ground: true,
            pot: false,
            curl: 1.0,
            transform: None,
            seed: 0,
            target_points: None,
            shuffle: true,
        }
    }

    /// The same options with another seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Checks every option.
    pub fn validate(&self) -> Result<()> {
        if !(self.stage.is_finite() && (0.0..=1.0).contains(&self.stage)) {
            return Err(Error::option(
                "stage",
                format!("must be in [0, 1], got {}", self.stage),
            ));
        }
        if let Some(n) = self.leaf_count {
            if !(1..=80).contains(&n) {
                return Err(Error::option(
                    "leaf_count",
                    format!("must be in 1..=80, got {n}"),
                ));
            }
        }
        if self.target_points.is_none() && !(self.density.is_finite() && self.density > 0.0) {
            return Err(Error::option(
                "density",
                format!("must be finite and > 0 points/cm², got {}", self.density),
            ));
        }
        if !(self.noise.is_finite() && (0.0..=5.0).contains(&self.noise)) {
            return Err(Error::option(
                "noise",
                format!("must be in [0, 5] cm, got {}", self.noise),
            ));
        }
        if self.holes > 10_000 {
            return Err(Error::option(
                "holes",
                format!("at most 10000, got {}", self.holes),
            ));
        }
        if !(self.outliers.is_finite() && (0.0..=1.0).contains(&self.outliers)) {
            return Err(Error::option(
                "outliers",
                format!("must be a fraction in [0, 1], got {}", self.outliers),
            ));
        }
        if !(self.curl.is_finite() && (0.0..=3.0).contains(&self.curl)) {
            return Err(Error::option(
                "curl",
                format!("must be in [0, 3], got {}", self.curl),
            ));
        }
        if let Some(t) = &self.transform {
            t.validate()?;
        }
        if let Some(n) = self.target_points {
            if !(1..=MAX_POINTS).contains(&n) {
                return Err(Error::option(
                    "target_points",
                    format!("must be in 1..={MAX_POINTS}, got {n}"),
                ));
            }
        }
        Ok(())
    }
}

/// A synthetic plant: the cloud, per-point labels and the truth.
#[derive(Debug, Clone)]
pub struct SynthPlant {
    /// The points (output frame) with RGB colours (8-bit grid, `U8` depth).
    pub cloud: PointCloud,
    /// Organ label per point: [`ORGAN_BACKGROUND`], [`ORGAN_STEM`],
    /// [`ORGAN_LEAF`], [`ORGAN_OUTLIER`].
    pub organ: Vec<u8>,
    /// Leaf id per point (≥ 1 on blade points, 0 elsewhere).
    pub leaf: Vec<u32>,
    /// Ground truth.
    pub truth: Truth,
}

impl SynthPlant {
    /// The cloud with `organ` and `leaf` added as `int` properties (what
    /// `truth.ply` holds).
    pub fn labelled_cloud(&self) -> PointCloud {
        let mut c = self.cloud.clone();
        c.set_property(
            "organ",
            PropertyValues::I32(self.organ.iter().map(|&o| o as i32).collect()),
        );
        c.set_property(
            "leaf",
            PropertyValues::I32(self.leaf.iter().map(|&l| l as i32).collect()),
        );
        c
    }

    /// Indices of the points of leaf `id`.
    pub fn leaf_indices(&self, id: u32) -> Vec<usize> {
        (0..self.leaf.len())
            .filter(|&i| self.leaf[i] == id)
            .collect()
    }

    /// Indices of the points with organ label `organ`.
    pub fn organ_indices(&self, organ: u8) -> Vec<usize> {
        (0..self.organ.len())
            .filter(|&i| self.organ[i] == organ)
            .collect()
    }
}

/// What a sampled surface is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Stem,
    Petiole,
    Leaf(usize),
    Ground,
    Pot(PotPart),
}

pub(crate) struct Part<'a> {
    surface: Box<dyn Surface + 'a>,
    kind: Kind,
    area: f64,
    paint: Paint,
}

/// A 64-bit mix of a seed and a tag (splitmix64).
fn mix(seed: u64, tag: u64) -> u64 {
    let mut z = seed ^ tag.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The surfaces of the scene with their kinds and paints, in a fixed order
/// (stem, cap, petioles, blades, ground, pot outer/inner/rim/soil), drawing
/// the soil colour and ground waves from `rng` (after [`scene::build`]).
/// `leaf_areas` gives the blade areas (0 when `None`). Returns the parts, the
/// ground half size and the ground unevenness amplitude.
pub(crate) fn scene_parts(
    opts: &SynthOptions,
    model: &scene::PlantModel,
    petioles: &[(usize, stem::Tube)],
    leaf_areas: Option<&[f64]>,
    footprint: f64,
    rng: &mut ChaCha8Rng,
) -> (Vec<Part<'static>>, Option<f64>, f64) {
    let stem_paint = Paint::Stem {
        hsv: model.stem_hsv,
    };
    let mut parts: Vec<Part> = Vec::new();
    let tube = model.stem_tube();
    parts.push(Part {
        area: tube.area(),
        surface: Box::new(tube),
        kind: Kind::Stem,
        paint: stem_paint,
    });
    let cap = model.stem_cap();
    parts.push(Part {
        area: cap.area(),
        surface: Box::new(cap),
        kind: Kind::Stem,
        paint: stem_paint,
    });
    for (_, t) in petioles {
        parts.push(Part {
            area: t.area(),
            surface: Box::new(*t),
            kind: Kind::Petiole,
            paint: stem_paint,
        });
    }
    for (i, l) in model.leaves.iter().enumerate() {
        parts.push(Part {
            area: leaf_areas.map_or(0.0, |a| a[i]),
            surface: Box::new(l.surface.clone()),
            kind: Kind::Leaf(i),
            paint: Paint::Leaf { hsv: l.hsv },
        });
    }
    let soil_hsv = [
        rng.random_range(22.0..34.0),
        rng.random_range(0.42..0.6),
        rng.random_range(0.26..0.42),
    ];
    let mut ground_half = None;
    let ground_amp = (0.1 + 0.005 * footprint).min(0.3);
    if opts.ground {
        let mut half = (1.25 * footprint).max(6.0);
        if let Some(p) = &model.pot {
            half = half.max(1.6 * p.top_radius);
        }
        ground_half = Some(half);
        let hole = model.pot.map_or(0.0, |p| p.bottom_radius);
        let g = Ground::new(half, ground_amp, hole, rng);
        parts.push(Part {
            area: g.area(),
            surface: Box::new(g),
            kind: Kind::Ground,
            paint: Paint::Soil { hsv: soil_hsv },
        });
    }
    if let Some(pot) = model.pot {
        for part in [PotPart::Outer, PotPart::Inner, PotPart::Rim, PotPart::Soil] {
            let s = PotSurface {
                pot,
                part,
                stem_radius: model.r_base,
            };
            let paint = if part == PotPart::Soil {
                Paint::Soil {
                    hsv: [soil_hsv[0], soil_hsv[1], soil_hsv[2] * 0.8],
                }
            } else {
                scene::pot_paint(&pot)
            };
            parts.push(Part {
                area: s.area(),
                surface: Box::new(s),
                kind: Kind::Pot(part),
                paint,
            });
        }
    }

    (parts, ground_half, ground_amp)
}

/// Generates a synthetic plant. See the [module docs](self).
pub fn generate(opts: &SynthOptions) -> Result<SynthPlant> {
    opts.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(mix(opts.seed, 1));
    let model = scene::build(opts, &mut rng);
    let sp = opts.species.params();

    // Per-leaf truth geometry (parallel, order-preserving).
    let leaf_geo: Vec<(f64, f64, f64, f64)> = model
        .leaves
        .par_iter()
        .map(|l| {
            let (area, err) = l.surface.area_with_error();
            let chord = l.surface.chord_width();
            let top = surface::extreme_z(&l.surface, 1.0).0;
            (area, err, chord, top)
        })
        .collect();

    let footprint = model.footprint_radius();
    let mut top_z = surface::extreme_z(&model.stem_tube(), 1.0)
        .0
        .max(surface::extreme_z(&model.stem_cap(), 1.0).0);
    let petioles = model.petiole_tubes();
    for (_, t) in &petioles {
        top_z = top_z.max(surface::extreme_z(t, 1.0).0);
    }
    for g in &leaf_geo {
        top_z = top_z.max(g.3);
    }

    // Surfaces to sample.
    let leaf_areas: Vec<f64> = leaf_geo.iter().map(|g| g.0).collect();
    let (parts, ground_half, ground_amp) = scene_parts(
        opts,
        &model,
        &petioles,
        Some(&leaf_areas),
        footprint,
        &mut rng,
    );

    // Density.
    let total_area: f64 = parts.iter().map(|p| p.area).sum();
    let density = match opts.target_points {
        Some(n) => n as f64 / (total_area * (1.0 + opts.outliers)),
        None => opts.density,
    };
    let expected = density * total_area * (1.0 + opts.outliers);
    if expected.is_nan() || expected > MAX_POINTS as f64 {
        return Err(Error::option(
            "density",
            format!(
                "{density} points/cm² over {total_area:.0} cm² would give {expected:.0} points (limit {MAX_POINTS})"
            ),
        ));
    }

    // Sample every part (parallel over parts and chunks; deterministic).
    let mut samples: Vec<Vec<Sample>> = parts
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let n = (density * p.area).round() as usize;
            let sampler = Sampler::new(p.surface.as_ref());
            sampler.sample(p.surface.as_ref(), n, mix(opts.seed, 1000 + i as u64))
        })
        .collect();

    // Occlusion holes, in the flattened (s, t·w(s)) domain of blades.
    let leaf_part = |li: usize| parts.iter().position(|p| p.kind == Kind::Leaf(li));
    let nleaves = model.leaves.len();
    let mut hole_points = vec![0usize; nleaves];
    let mut hole_count = vec![0usize; nleaves];
    if opts.holes > 0 && nleaves > 0 {
        let mut hrng = ChaCha8Rng::seed_from_u64(mix(opts.seed, 2));
        let total_leaf: f64 = leaf_geo.iter().map(|g| g.0).sum();
        let mut holes_by_leaf: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); nleaves];
        for _ in 0..opts.holes {
            let mut r = hrng.random::<f64>() * total_leaf;
            let mut li = nleaves - 1;
            for (i, g) in leaf_geo.iter().enumerate() {
                if r < g.0 {
                    li = i;
                    break;
                }
                r -= g.0;
            }
            let surf = &model.leaves[li].surface;
            let s = &samples[leaf_part(li).expect("leaf part")];
            if s.is_empty() {
                continue;
            }
            let c = s[hrng.random_range(0..s.len())];
            let geom = surf.geometry();
            let radius = (geom.half_width * hrng.random_range(0.3..0.7)).min(0.25 * geom.length);
            holes_by_leaf[li].push((c.u, c.v * surf.half_width_at(c.u), radius));
            hole_count[li] += 1;
        }
        for li in 0..nleaves {
            if holes_by_leaf[li].is_empty() {
                continue;
            }
            let pi = leaf_part(li).expect("leaf part");
            let surf = &model.leaves[li].surface;
            let before = samples[pi].len();
            samples[pi].retain(|p| {
                let sig = p.v * surf.half_width_at(p.u);
                !holes_by_leaf[li]
                    .iter()
                    .any(|&(s0, g0, r)| (p.u - s0).powi(2) + (sig - g0).powi(2) < r * r)
            });
            hole_points[li] = before - samples[pi].len();
        }
    }

    // Flatten.
    let n_surface: usize = samples.iter().map(|s| s.len()).sum();
    let mut positions: Vec<Point3<f64>> = Vec::with_capacity(n_surface);
    let mut normals: Vec<Vector3<f64>> = Vec::with_capacity(n_surface);
    let mut part_of: Vec<u32> = Vec::with_capacity(n_surface);
    let mut vein: Vec<f32> = Vec::with_capacity(n_surface);
    let mut organ: Vec<u8> = Vec::with_capacity(n_surface);
    let mut leaf: Vec<u32> = Vec::with_capacity(n_surface);
    let mut counts = PointCounts::default();
    let mut leaf_points = vec![0usize; nleaves];
    let mut stem_area = 0.0;
    for (pi, (p, s)) in parts.iter().zip(&samples).enumerate() {
        let (o, l) = match p.kind {
            Kind::Stem | Kind::Petiole => {
                stem_area += p.area;
                counts.stem += s.len();
                (ORGAN_STEM, 0)
            }
            Kind::Leaf(i) => {
                counts.leaf += s.len();
                leaf_points[i] = s.len();
                (ORGAN_LEAF, i as u32 + 1)
            }
            Kind::Ground => {
                counts.ground += s.len();
                (ORGAN_BACKGROUND, 0)
            }
            Kind::Pot(_) => {
                counts.pot += s.len();
                (ORGAN_BACKGROUND, 0)
            }
        };
        for q in s {
            positions.push(q.p);
            normals.push(q.n);
            part_of.push(pi as u32);
            let v = if let Kind::Leaf(i) = p.kind {
                let w = model.leaves[i].surface.geometry().half_width;
                let sig = (q.v * model.leaves[i].surface.half_width_at(q.u)).abs();
                (1.0 - sig / (0.05 * w)).max(0.0) as f32
            } else {
                0.0
            };
            vein.push(v);
            organ.push(o);
            leaf.push(l);
        }
    }
    counts.background = counts.ground + counts.pot;
    drop(samples);

    // Colour and noise, in fixed chunks with their own streams.
    const CHUNK: usize = 8192;
    let noise = opts.noise;
    let cseed = mix(opts.seed, 3);
    let mut colors: Vec<[f32; 3]> = vec![[0.0; 3]; n_surface];
    positions
        .par_chunks_mut(CHUNK)
        .zip(colors.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, (pos, col))| {
            let mut r = ChaCha8Rng::seed_from_u64(cseed);
            r.set_stream(c as u64);
            let base = c * CHUNK;
            for k in 0..pos.len() {
                let i = base + k;
                let p = &parts[part_of[i] as usize];
                col[k] = p
                    .paint
                    .colour(&pos[k], &normals[i], vein[i] as f64, cseed, &mut r);
                if noise > 0.0 {
                    let d = Vector3::new(
                        StandardNormal.sample(&mut r),
                        StandardNormal.sample(&mut r),
                        StandardNormal.sample(&mut r),
                    );
                    pos[k] += d * noise;
                }
            }
        });
    drop(normals);
    drop(part_of);
    drop(vein);

    // Outliers.
    let n_out = (opts.outliers * n_surface as f64).round() as usize;
    if n_out > 0 {
        let (lo, hi) = bbox(&positions).unwrap_or((Point3::origin(), Point3::new(1.0, 1.0, 1.0)));
        let ext = (hi - lo).map(|e| e.max(1.0));
        let (lo, hi) = (lo - ext * 0.1, hi + ext * 0.1);
        let mut orng = ChaCha8Rng::seed_from_u64(mix(opts.seed, 4));
        for _ in 0..n_out {
            positions.push(Point3::new(
                orng.random_range(lo.x..hi.x),
                orng.random_range(lo.y..hi.y),
                orng.random_range(lo.z..hi.z),
            ));
            colors.push(paint::random_colour(&mut orng));
            organ.push(ORGAN_OUTLIER);
            leaf.push(0);
        }
    }
    counts.outlier = n_out;
    counts.total = positions.len();

    // Transform.
    let sim = opts.transform.unwrap_or_default();
    if sim != Similarity::identity() {
        positions.par_iter_mut().for_each(|p| *p = sim.apply(p));
    }

    // Shuffle.
    if opts.shuffle && positions.len() > 1 {
        let mut srng = ChaCha8Rng::seed_from_u64(mix(opts.seed, 5));
        let n = positions.len();
        let mut perm: Vec<u32> = (0..n as u32).collect();
        for i in (1..n).rev() {
            let j = srng.random_range(0..=i as u32) as usize;
            perm.swap(i, j);
        }
        positions = perm.par_iter().map(|&i| positions[i as usize]).collect();
        colors = perm.par_iter().map(|&i| colors[i as usize]).collect();
        organ = perm.par_iter().map(|&i| organ[i as usize]).collect();
        leaf = perm.par_iter().map(|&i| leaf[i as usize]).collect();
    }

    // Truth.
    let frame = FrameTruth::new(&sim);
    let leaves: Vec<LeafTruth> = model
        .leaves
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let g = l.surface.geometry();
            let apex = l.surface.apex();
            LeafTruth {
                id: i as u32 + 1,
                node_index: l.node_index,
                length: g.length,
                flattened_width: 2.0 * g.half_width,
                chord_width: leaf_geo[i].2,
                widest_at: g.widest_at() * g.length,
                area: leaf_geo[i].0,
                area_error: leaf_geo[i].1,
                flat_area: g.flat_area(),
                apex,
                stipule: g.stipule,
                node: l.node,
                apex_model: sim.apply(&apex),
                stipule_model: sim.apply(&g.stipule),
                node_model: sim.apply(&l.node),
                node_arclength: l.node_u,
                stem_radius_at_node: l.stem_radius,
                petiole_length: l.petiole.map_or(0.0, |p| p.0.length),
                petiole_radius: l.petiole.map_or(0.0, |p| p.1),
                point_count: leaf_points[i],
                hole_points: hole_points[i],
                holes: hole_count[i],
                curl_deg: g.curl_deg,
                fold_deg: g.fold_deg,
                edge_angle_deg: g.fold_deg + g.cup_deg,
                elevation_deg: g.elevation_deg,
                azimuth_deg: g.azimuth_deg,
                top_z: leaf_geo[i].3,
                geometry: g.clone(),
            }
        })
        .collect();
    let stem_top = model.stem.point(model.stem.length);
    let base = model.stem.origin;
    let stem_truth = StemTruth {
        base,
        base_model: sim.apply(&base),
        top: stem_top,
        height: model.stem_height,
        length: model.stem.length,
        radius_base: model.r_base,
        radius_top: model.r_top,
        lean_deg: model.lean_deg,
        bend_deg: model.stem.delev.to_degrees(),
        centreline: model.stem,
        node_arclengths: model.nodes.clone(),
    };
    let mut options = opts.clone();
    options.density = density;
    let truth = Truth {
        version: 1,
        species: opts.species,
        stage: opts.stage,
        seed: opts.seed,
        options,
        frame,
        leaf_count: nleaves,
        stem_height: model.stem_height,
        plant_height: top_z - model.base_z,
        plant_top_z: top_z,
        total_leaf_area: leaf_geo.iter().map(|g| g.0).sum(),
        stem_area,
        footprint_radius: footprint,
        stem: stem_truth,
        leaves,
        pot: model.pot.map(|p| PotTruth {
            top_radius: p.top_radius,
            bottom_radius: p.bottom_radius,
            height: p.height,
            soil_z: p.soil_z,
            colour: if p.dark { "dark" } else { "terracotta" }.to_string(),
        }),
        ground_half_size: ground_half,
        ground_unevenness: if opts.ground { ground_amp } else { 0.0 },
        counts,
    };
    let _ = sp;

    let cloud = PointCloud {
        positions,
        normals: None,
        colors: Some(colors),
        alpha: None,
        color_depth: ColorDepth::U8,
        properties: Vec::new(),
    };
    Ok(SynthPlant {
        cloud,
        organ,
        leaf,
        truth,
    })
}

fn bbox(p: &[Point3<f64>]) -> Option<(Point3<f64>, Point3<f64>)> {
    let first = *p.first()?;
    Some(
        p.iter()
            .fold((first, first), |(lo, hi), q| (lo.inf(q), hi.sup(q))),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn independent_of_thread_count() {
        let mut o = SynthOptions::preset(Species::Maize, 0.6).with_seed(5);
        o.target_points = Some(30_000);
        o.holes = 3;
        o.outliers = 0.01;
        let a = generate(&o).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let b = pool.install(|| generate(&o).unwrap());
        let pool3 = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let c = pool3.install(|| generate(&o).unwrap());
        assert_eq!(a.cloud, b.cloud);
        assert_eq!(a.cloud, c.cloud);
        assert_eq!(a.leaf, b.leaf);
        assert_eq!(a.organ, c.organ);
        assert_eq!(a.truth, b.truth);
    }
}
