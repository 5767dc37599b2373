//! Building the plant: stem, nodes, petioles, blades, pot and ground, from
//! the species preset, the growth stage and the seed.

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::leaf::{LeafGeometry, LeafSurface};
use super::paint::Paint;
use super::species::{gerp, lerp, powerp};
use super::stem::{Arc, Cap, Tube};
use super::surface::Surface;
use super::SynthOptions;

/// Clearance kept between blades and the ground / pot rim (cm).
const CLEARANCE: f64 = 0.3;

/// The pot.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pot {
    pub top_radius: f64,
    pub bottom_radius: f64,
    pub height: f64,
    pub soil_z: f64,
    pub wall: f64,
    pub dark: bool,
}

impl Pot {
    /// Outer radius at height `z`.
    pub fn outer_radius(&self, z: f64) -> f64 {
        self.bottom_radius + (self.top_radius - self.bottom_radius) * z / self.height
    }
}

/// One leaf with its attachment.
#[derive(Debug, Clone)]
pub(crate) struct LeafModel {
    pub surface: LeafSurface,
    pub node_index: usize,
    pub node_u: f64,
    pub node: Point3<f64>,
    pub stem_radius: f64,
    /// Petiole centreline, radius and the arc length where it leaves the stem.
    pub petiole: Option<(Arc, f64, f64)>,
    pub hsv: [f64; 3],
}

/// The whole plant geometry.
#[derive(Debug, Clone)]
pub(crate) struct PlantModel {
    pub stem: Arc,
    pub stem_height: f64,
    pub r_base: f64,
    pub r_top: f64,
    pub lean_deg: f64,
    pub nodes: Vec<f64>,
    pub leaves: Vec<LeafModel>,
    pub pot: Option<Pot>,
    pub base_z: f64,
    pub stem_hsv: [f64; 3],
}

fn normal<R: Rng>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

impl PlantModel {
    /// The stem tube.
    pub fn stem_tube(&self) -> Tube {
        Tube {
            arc: self.stem,
            r0: self.r_base,
            r1: self.r_top,
            u_start: 0.0,
            u_end: self.stem.length,
        }
    }

    /// The stem apex cap.
    pub fn stem_cap(&self) -> Cap {
        Cap {
            arc: self.stem,
            u: self.stem.length,
            radius: self.r_top,
        }
    }

    /// Radius of the stem at arc length `u`.
    pub fn stem_radius(&self, u: f64) -> f64 {
        self.stem_tube().radius(u)
    }

    /// Petiole tubes `(leaf index, tube)` for the leaves that have one.
    pub fn petiole_tubes(&self) -> Vec<(usize, Tube)> {
        self.leaves
            .iter()
            .enumerate()
            .filter_map(|(i, l)| {
                l.petiole.map(|(arc, r, u0)| {
                    (
                        i,
                        Tube {
                            arc,
                            r0: r,
                            r1: r * 0.85,
                            u_start: u0,
                            u_end: arc.length,
                        },
                    )
                })
            })
            .filter(|(_, t)| t.u_end - t.u_start > 1e-6)
            .collect()
    }

    /// Max horizontal distance of blade and petiole lattice points from the
    /// z axis.
    pub fn footprint_radius(&self) -> f64 {
        let mut r = self.r_base;
        for l in &self.leaves {
            for p in l.surface.lattice(64, 8) {
                r = r.max(p.x.hypot(p.y));
            }
        }
        r
    }
}

/// The lowest admissible height at horizontal position `(x, y)`: the ground,
/// or inside a pot its soil, over the pot wall its rim (sloping away outside).
fn floor_z(x: f64, y: f64, pot: Option<&Pot>) -> f64 {
    let r = x.hypot(y);
    match pot {
        Some(pot) if r <= pot.outer_radius(pot.soil_z) - pot.wall - 0.3 => pot.soil_z,
        Some(pot) if r <= pot.top_radius + 1.0 => pot.height,
        Some(pot) if r <= pot.top_radius + 3.0 => {
            pot.height - (r - pot.top_radius - 1.0) * 0.5 * pot.height
        }
        _ => 0.0,
    }
}

/// Lowest clearance of a blade above the floor (negative = too low), on a
/// 48×9 lattice. The clearance required is [`CLEARANCE`], or the stipule's
/// own height above the floor if that is less (rosette blades start at the
/// soil).
fn clearance(s: &LeafSurface, pot: Option<&Pot>) -> f64 {
    let st = s.geometry().stipule;
    let needed = CLEARANCE.min((st.z - floor_z(st.x, st.y, pot)).max(0.0));
    s.lattice(48, 8)
        .map(|p| p.z - floor_z(p.x, p.y, pot) - needed + 1e-9)
        .fold(f64::INFINITY, f64::min)
}

/// Builds the plant geometry.
pub(crate) fn build(opts: &SynthOptions, rng: &mut ChaCha8Rng) -> PlantModel {
    let sp = opts.species.params();
    let st = opts.stage;
    let n = opts
        .leaf_count
        .unwrap_or_else(|| lerp(sp.leaves, st).round() as usize)
        .max(1);
    let deg = f64::to_radians;

    // Pot and base.
    let pot = opts.pot.then(|| {
        let top_radius = sp.pot_radius * (0.8 + 0.2 * st) * rng.random_range(0.95..1.05);
        let height = 1.7 * top_radius;
        Pot {
            top_radius,
            bottom_radius: 0.72 * top_radius,
            height,
            soil_z: height - 1.5,
            wall: 0.5,
            dark: rng.random_bool(0.5),
        }
    });
    let base_z = pot.map_or(0.0, |p| p.soil_z);

    // Stem.
    let stem_height = gerp(sp.stem_height, st) * rng.random_range(0.92..1.08);
    let r_base = gerp(sp.stem_radius, st) * rng.random_range(0.9..1.1);
    let r_top = if opts.species.is_rosette() {
        0.8 * r_base
    } else {
        0.6 * r_base
    };
    let lean_deg = sp.lean_deg * rng.random::<f64>();
    let bend_deg = sp.bend_deg * rng.random_range(-1.0..1.0);
    let lean_az = rng.random_range(0.0..std::f64::consts::TAU);
    let apex_ext = (2.0 * r_top).max(0.3);
    let stem = Arc {
        origin: Point3::new(0.0, 0.0, base_z),
        dir: Vector3::new(lean_az.cos(), lean_az.sin(), 0.0),
        elev0: deg(90.0 - lean_deg),
        delev: deg(bend_deg),
        length: stem_height + apex_ext,
    };

    // Nodes.
    let nodes: Vec<f64> = (0..n)
        .map(|i| {
            if n == 1 {
                stem_height
            } else {
                let x = i as f64 / (n - 1) as f64;
                stem_height * (sp.first_node + (1.0 - sp.first_node) * x.powf(sp.internode_gamma))
            }
        })
        .collect();
    let mut model = PlantModel {
        stem,
        stem_height,
        r_base,
        r_top,
        lean_deg,
        nodes: nodes.clone(),
        leaves: Vec::with_capacity(n),
        pot,
        base_z,
        stem_hsv: [sp.stem_hsv.0, sp.stem_hsv.1, sp.stem_hsv.2],
    };

    let az0 = rng.random_range(0.0..360.0);
    let blade_len = powerp(sp.leaf_length, st, sp.leaf_growth);
    let width_ratio = lerp(sp.width_ratio, st);
    let curl_lower = lerp(sp.curl_deg, st);
    let k = opts.curl;
    let jitter_az = if opts.species.is_monocot() { 8.0 } else { 6.0 };
    for (i, &u_node) in nodes.iter().enumerate() {
        let x = if n == 1 {
            0.5
        } else {
            i as f64 / (n - 1) as f64
        };
        let azimuth_deg =
            (az0 + i as f64 * sp.divergence_deg + jitter_az * normal(rng)).rem_euclid(360.0);
        let az = deg(azimuth_deg);
        let dir = Vector3::new(az.cos(), az.sin(), 0.0);
        let length = blade_len * sp.size_profile.factor(x) * rng.random_range(0.92..1.08);
        let half_width = 0.5 * width_ratio * length * rng.random_range(0.92..1.08);
        let mut elevation_deg = lerp(sp.elevation_deg, x) + 4.0 * normal(rng);
        let base_curl = match sp.inner_curl_deg {
            Some(inner) => lerp((curl_lower, inner), x),
            None => curl_lower * (1.0 - 0.45 * x),
        };
        let mut curl_deg = base_curl * k * rng.random_range(0.85..1.15);
        let fold_deg = sp.fold_deg * k * rng.random_range(0.8..1.2);
        let mut cup_deg = sp.cup_deg * k * rng.random_range(0.8..1.2);
        let wave_deg = sp.wave_deg * k * rng.random_range(0.7..1.3);
        let wave_count = sp.wave_count * rng.random_range(0.8..1.2);
        let wave_phase = [
            rng.random_range(0.0..std::f64::consts::TAU),
            rng.random_range(0.0..std::f64::consts::TAU),
        ];
        let mut twist_deg = sp.twist_deg * k * rng.random_range(0.5..1.0);
        if rng.random_bool(0.5) {
            twist_deg = -twist_deg;
        }

        let (node, _, _) = stem.frame(u_node);
        let stem_radius = model.stem_radius(u_node);
        let petiole_elev = sp.petiole_elevation_deg + 5.0 * normal(rng);
        let petiole_len = if sp.petiole_frac > 0.0 {
            sp.petiole_frac * length * rng.random_range(0.85..1.15) + stem_radius
        } else {
            0.0
        };
        let petiole_r = (sp.petiole_radius_frac * stem_radius).max(0.05);

        let mut attempt = 0;
        let leaf = loop {
            let petiole_arc = (petiole_len > 0.0).then(|| Arc {
                origin: node,
                dir,
                elev0: deg(petiole_elev),
                delev: deg(elevation_deg - petiole_elev),
                length: petiole_len,
            });
            let stipule = match &petiole_arc {
                Some(a) => a.point(a.length),
                None => node + dir * stem_radius,
            };
            let geom = LeafGeometry {
                length,
                half_width,
                profile: [sp.profile.0, sp.profile.1, sp.profile.2],
                elevation_deg,
                curl_deg,
                curl_gamma: sp.curl_gamma,
                fold_deg,
                cup_deg,
                wave_deg,
                wave_count,
                wave_phase,
                twist_deg,
                stipule,
                azimuth_deg,
            };
            let surface = geom.surface();
            attempt += 1;
            let ok_ground = clearance(&surface, pot.as_ref()) >= 0.0;
            let ok_self = !ok_ground || surface.min_offset_factor() > 0.2;
            if (ok_ground && ok_self) || attempt > 40 {
                let petiole = petiole_arc.map(|a| {
                    // Where the petiole leaves the stem surface.
                    let inside =
                        |u: f64| stem.distance_to_tangent_line(u_node, &a.point(u)) < stem_radius;
                    let (mut lo, mut hi) = (0.0, a.length);
                    if inside(hi) {
                        lo = hi;
                    } else {
                        for _ in 0..60 {
                            let mid = 0.5 * (lo + hi);
                            if inside(mid) {
                                lo = mid;
                            } else {
                                hi = mid;
                            }
                        }
                    }
                    (a, petiole_r, lo)
                });
                break LeafModel {
                    surface,
                    node_index: i,
                    node_u: u_node,
                    node,
                    stem_radius,
                    petiole,
                    hsv: [0.0; 3],
                };
            }
            if !ok_self {
                cup_deg *= 0.8;
                twist_deg *= 0.8;
                curl_deg *= 0.9;
            }
            if !ok_ground {
                if curl_deg > 3.0 {
                    curl_deg *= 0.85;
                } else {
                    elevation_deg = (elevation_deg + 3.0).min(85.0);
                }
            }
        };
        // Colour: per-leaf variation, older (lower) leaves slightly yellower.
        let (h, s, v) = sp.leaf_hsv;
        let hsv = [
            h + 5.0 * normal(rng) - 8.0 * (1.0 - x) * st,
            (s + 0.05 * normal(rng)).clamp(0.2, 0.9),
            (v * (1.0 + 0.08 * normal(rng))).clamp(0.15, 0.9),
        ];
        model.leaves.push(LeafModel { hsv, ..leaf });
    }
    model
}

/// The ground: a square height field with mild unevenness, z = 0 at the
/// origin, hidden under the pot.
#[derive(Debug, Clone)]
pub(crate) struct Ground {
    pub half: f64,
    waves: [(f64, f64, f64, f64); 4],
    z0: f64,
    hole_radius: f64,
}

impl Ground {
    pub fn new<R: Rng>(half: f64, amp: f64, hole_radius: f64, rng: &mut R) -> Ground {
        let mut waves = [(0.0, 0.0, 0.0, 0.0); 4];
        let mut total = 0.0;
        for w in &mut waves {
            let lambda = rng.random_range(8.0..30.0);
            let dir = rng.random_range(0.0..std::f64::consts::TAU);
            let k = std::f64::consts::TAU / lambda;
            let a = rng.random_range(0.3..1.0);
            total += a;
            *w = (
                k * dir.cos(),
                k * dir.sin(),
                rng.random_range(0.0..std::f64::consts::TAU),
                a,
            );
        }
        for w in &mut waves {
            w.3 *= amp / total;
        }
        let mut g = Ground {
            half,
            waves,
            z0: 0.0,
            hole_radius,
        };
        g.z0 = g.height(0.0, 0.0);
        g
    }

    fn height(&self, x: f64, y: f64) -> f64 {
        self.waves
            .iter()
            .map(|&(kx, ky, ph, a)| a * (kx * x + ky * y + ph).sin())
            .sum::<f64>()
            - self.z0
    }
}

impl Surface for Ground {
    fn domain(&self) -> [f64; 4] {
        [-self.half, self.half, -self.half, self.half]
    }

    fn eval(&self, u: f64, v: f64) -> Point3<f64> {
        Point3::new(u, v, self.height(u, v))
    }

    fn eval_n(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let (mut z, mut gx, mut gy) = (-self.z0, 0.0, 0.0);
        for &(kx, ky, ph, a) in &self.waves {
            let (s, c) = (kx * u + ky * v + ph).sin_cos();
            z += a * s;
            gx += a * c * kx;
            gy += a * c * ky;
        }
        (Point3::new(u, v, z), Vector3::new(-gx, -gy, 1.0))
    }

    fn grid(&self) -> (usize, usize) {
        // The area element is within a few % of 1: coarse cells suffice.
        let n = ((2.0 * self.half / 4.0).ceil() as usize).clamp(8, 64);
        (n, n)
    }

    fn keep(&self, u: f64, v: f64) -> bool {
        u * u + v * v >= self.hole_radius * self.hole_radius
    }
}

/// Which pot surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PotPart {
    /// Outer wall, parameters (φ, z).
    Outer,
    /// Inner wall from the soil to the rim, parameters (φ, z).
    Inner,
    /// Rim annulus, parameters (ρ, φ).
    Rim,
    /// Soil disc, parameters (ρ, φ).
    Soil,
}

/// A pot surface.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PotSurface {
    pub pot: Pot,
    pub part: PotPart,
    /// Radius of the stem at the soil (soil hidden under it).
    pub stem_radius: f64,
}

impl Surface for PotSurface {
    fn domain(&self) -> [f64; 4] {
        let p = &self.pot;
        let tau = std::f64::consts::TAU;
        match self.part {
            PotPart::Outer => [0.0, tau, 0.0, p.height],
            PotPart::Inner => [0.0, tau, p.soil_z, p.height],
            PotPart::Rim => [p.top_radius - p.wall, p.top_radius, 0.0, tau],
            PotPart::Soil => [
                self.stem_radius,
                p.outer_radius(p.soil_z) - p.wall,
                0.0,
                tau,
            ],
        }
    }

    fn eval(&self, u: f64, v: f64) -> Point3<f64> {
        let p = &self.pot;
        match self.part {
            PotPart::Outer => {
                let r = p.outer_radius(v);
                Point3::new(r * u.cos(), r * u.sin(), v)
            }
            PotPart::Inner => {
                let r = p.outer_radius(v) - p.wall;
                Point3::new(r * u.cos(), r * u.sin(), v)
            }
            PotPart::Rim => Point3::new(u * v.cos(), u * v.sin(), p.height),
            PotPart::Soil => Point3::new(
                u * v.cos(),
                u * v.sin(),
                p.soil_z + 0.04 * (1.7 * u * v.cos()).sin() * (1.3 * u * v.sin()).cos(),
            ),
        }
    }

    fn eval_n(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let [u0, u1, v0, v1] = self.domain();
        let hu = 1e-6 * (u1 - u0);
        let hv = 1e-6 * (v1 - v0);
        let pu = (self.eval(u + hu, v) - self.eval(u - hu, v)) / (2.0 * hu);
        let pv = (self.eval(u, v + hv) - self.eval(u, v - hv)) / (2.0 * hv);
        let mut n = pu.cross(&pv);
        // Orient: outward on the outer wall, inward on the inner wall, up on
        // horizontal parts.
        let p = self.eval(u, v);
        let radial = Vector3::new(p.x, p.y, 0.0);
        let flip = match self.part {
            PotPart::Outer => n.dot(&radial) < 0.0,
            PotPart::Inner => n.dot(&radial) > 0.0,
            PotPart::Rim | PotPart::Soil => n.z < 0.0,
        };
        if flip {
            n = -n;
        }
        (p, n)
    }

    fn grid(&self) -> (usize, usize) {
        match self.part {
            PotPart::Outer | PotPart::Inner => (48, 8),
            PotPart::Rim => (2, 48),
            PotPart::Soil => (8, 48),
        }
    }
}

/// The colour model of a pot.
pub(crate) fn pot_paint(pot: &Pot) -> Paint {
    if pot.dark {
        Paint::Pot {
            rgb: [0.13, 0.13, 0.14],
        }
    } else {
        Paint::Pot {
            rgb: [0.72, 0.36, 0.22],
        }
    }
}
