//! Species and their growth-stage presets.
//!
//! Each [`Species`] has a table of parameters ([`SpeciesParams`]) giving the
//! seedling (stage 0) and mature (stage 1) values of leaf count, stem height,
//! leaf size and the shape knobs (curl, fold, cup, wave, twist). Intermediate
//! stages interpolate: counts and angles linearly, lengths geometrically (so a
//! plant halfway through its growth has the geometric mean of the sizes).

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};

/// Plant species the generator knows.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Species {
    /// Chilli pepper (*Capsicum annuum*): small ovate–lanceolate leaves on
    /// petioles, spiral phyllotaxis.
    Chilli,
    /// Tomato (*Solanum lycopersicum*): large ovate leaves on long petioles
    /// (the compound leaf is simplified to one blade), spiral phyllotaxis.
    Tomato,
    /// Maize (*Zea mays*): long strap leaves leaving the stem at the collar,
    /// distichous (180°), arching and drooping, wavy margins, twisted.
    Maize,
    /// Lettuce (*Lactuca sativa*): rosette of broad obovate, cupped, wavy
    /// leaves on a near-zero stem.
    Lettuce,
    /// Cauliflower (*Brassica oleracea*): rosette of large oblong leaves on a
    /// short thick stem, glaucous blue-green.
    Cauliflower,
}

impl Species {
    /// Every species, in declaration order.
    pub const ALL: [Species; 5] = [
        Species::Chilli,
        Species::Tomato,
        Species::Maize,
        Species::Lettuce,
        Species::Cauliflower,
    ];

    /// The lowercase name used by `Display`, `FromStr` and serde.
    pub fn name(self) -> &'static str {
        match self {
            Species::Chilli => "chilli",
            Species::Tomato => "tomato",
            Species::Maize => "maize",
            Species::Lettuce => "lettuce",
            Species::Cauliflower => "cauliflower",
        }
    }

    /// True for monocots (no petiole, blade leaves the stem at the collar).
    pub fn is_monocot(self) -> bool {
        matches!(self, Species::Maize)
    }

    /// True for rosette species (near-zero or short stem, leaves from the
    /// centre).
    pub fn is_rosette(self) -> bool {
        matches!(self, Species::Lettuce | Species::Cauliflower)
    }

    /// The preset parameter table of this species.
    pub fn params(self) -> SpeciesParams {
        match self {
            Species::Chilli => SpeciesParams {
                leaves: (4.0, 18.0),
                stem_height: (2.5, 30.0),
                stem_radius: (0.15, 0.45),
                first_node: 0.18,
                internode_gamma: 1.0,
                leaf_length: (3.0, 10.0),
                leaf_growth: 1.3,
                width_ratio: (0.42, 0.42),
                profile: (0.0, 0.8, 1.2),
                petiole_frac: 0.35,
                petiole_radius_frac: 0.3,
                divergence_deg: 137.5,
                size_profile: SizeProfile::Bump {
                    peak: 0.45,
                    width: 0.45,
                    min: 0.4,
                },
                elevation_deg: (35.0, 50.0),
                petiole_elevation_deg: 50.0,
                curl_deg: (15.0, 35.0),
                inner_curl_deg: None,
                curl_gamma: 1.0,
                fold_deg: 12.0,
                cup_deg: 10.0,
                wave_deg: 0.0,
                wave_count: 3.0,
                twist_deg: 5.0,
                lean_deg: 5.0,
                bend_deg: 10.0,
                leaf_hsv: (105.0, 0.65, 0.40),
                stem_hsv: (80.0, 0.50, 0.50),
                pot_radius: 8.0,
            },
            Species::Tomato => SpeciesParams {
                leaves: (3.0, 12.0),
                stem_height: (3.0, 55.0),
                stem_radius: (0.2, 0.65),
                first_node: 0.15,
                internode_gamma: 1.0,
                leaf_length: (4.0, 25.0),
                leaf_growth: 1.3,
                width_ratio: (0.6, 0.6),
                profile: (0.0, 0.6, 1.0),
                petiole_frac: 0.3,
                petiole_radius_frac: 0.3,
                divergence_deg: 137.5,
                size_profile: SizeProfile::Bump {
                    peak: 0.4,
                    width: 0.5,
                    min: 0.35,
                },
                elevation_deg: (30.0, 55.0),
                petiole_elevation_deg: 45.0,
                curl_deg: (20.0, 70.0),
                inner_curl_deg: None,
                curl_gamma: 1.3,
                fold_deg: 8.0,
                cup_deg: 15.0,
                wave_deg: 8.0,
                wave_count: 4.0,
                twist_deg: 10.0,
                lean_deg: 6.0,
                bend_deg: 12.0,
                leaf_hsv: (95.0, 0.60, 0.42),
                stem_hsv: (78.0, 0.45, 0.52),
                pot_radius: 10.0,
            },
            Species::Maize => SpeciesParams {
                leaves: (3.0, 13.0),
                stem_height: (2.0, 80.0),
                stem_radius: (0.25, 1.3),
                first_node: 0.03,
                internode_gamma: 1.15,
                leaf_length: (8.0, 85.0),
                leaf_growth: 0.7,
                width_ratio: (0.16, 0.10),
                profile: (0.3, 1.5, 0.8),
                petiole_frac: 0.0,
                petiole_radius_frac: 0.0,
                divergence_deg: 180.0,
                size_profile: SizeProfile::Bump {
                    peak: 0.65,
                    width: 0.4,
                    min: 0.3,
                },
                elevation_deg: (60.0, 75.0),
                petiole_elevation_deg: 0.0,
                curl_deg: (25.0, 150.0),
                inner_curl_deg: None,
                curl_gamma: 1.8,
                fold_deg: 18.0,
                cup_deg: 5.0,
                wave_deg: 12.0,
                wave_count: 10.0,
                twist_deg: 35.0,
                lean_deg: 4.0,
                bend_deg: 6.0,
                leaf_hsv: (88.0, 0.58, 0.48),
                stem_hsv: (82.0, 0.45, 0.55),
                pot_radius: 12.0,
            },
            Species::Lettuce => SpeciesParams {
                leaves: (5.0, 26.0),
                stem_height: (0.3, 2.5),
                stem_radius: (0.3, 1.2),
                first_node: 0.1,
                internode_gamma: 1.0,
                leaf_length: (4.0, 20.0),
                leaf_growth: 1.3,
                width_ratio: (0.85, 0.85),
                profile: (0.0, 1.6, 0.6),
                petiole_frac: 0.0,
                petiole_radius_frac: 0.0,
                divergence_deg: 137.5,
                size_profile: SizeProfile::Rosette { inner: 0.45 },
                elevation_deg: (15.0, 70.0),
                petiole_elevation_deg: 0.0,
                curl_deg: (20.0, 30.0),
                inner_curl_deg: Some(-40.0),
                curl_gamma: 1.0,
                fold_deg: 5.0,
                cup_deg: 45.0,
                wave_deg: 35.0,
                wave_count: 7.0,
                twist_deg: 10.0,
                lean_deg: 2.0,
                bend_deg: 2.0,
                leaf_hsv: (86.0, 0.55, 0.62),
                stem_hsv: (80.0, 0.45, 0.62),
                pot_radius: 9.0,
            },
            Species::Cauliflower => SpeciesParams {
                leaves: (4.0, 22.0),
                stem_height: (1.0, 12.0),
                stem_radius: (0.35, 2.0),
                first_node: 0.1,
                internode_gamma: 1.2,
                leaf_length: (6.0, 50.0),
                leaf_growth: 1.3,
                width_ratio: (0.45, 0.45),
                profile: (0.0, 0.9, 0.5),
                petiole_frac: 0.15,
                petiole_radius_frac: 0.25,
                divergence_deg: 137.5,
                size_profile: SizeProfile::Rosette { inner: 0.5 },
                elevation_deg: (35.0, 70.0),
                petiole_elevation_deg: 40.0,
                curl_deg: (25.0, 60.0),
                inner_curl_deg: Some(10.0),
                curl_gamma: 1.5,
                fold_deg: 15.0,
                cup_deg: 25.0,
                wave_deg: 15.0,
                wave_count: 5.0,
                twist_deg: 10.0,
                lean_deg: 3.0,
                bend_deg: 4.0,
                leaf_hsv: (140.0, 0.32, 0.50),
                stem_hsv: (100.0, 0.30, 0.62),
                pot_radius: 14.0,
            },
        }
    }
}

impl fmt::Display for Species {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Species {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let lower = s.trim().to_ascii_lowercase();
        Species::ALL
            .into_iter()
            .find(|sp| sp.name() == lower || (lower == "chili" && *sp == Species::Chilli))
            .ok_or_else(|| {
                Error::option(
                    "species",
                    format!(
                        "unknown species `{s}`; expected one of chilli, tomato, maize, lettuce, cauliflower"
                    ),
                )
            })
    }
}

/// How the blade length varies with the node index within one plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SizeProfile {
    /// A bump over the relative node position `x` in `[0, 1]` (0 = lowest):
    /// `min + (1 − min)·exp(−((x − peak)/width)²)`; youngest top leaves small.
    Bump {
        /// Position of the largest leaf.
        peak: f64,
        /// Width of the bump.
        width: f64,
        /// Relative size far from the peak.
        min: f64,
    },
    /// Rosette: outer (oldest) leaves largest, shrinking to `inner` at the
    /// centre: `1 − (1 − inner)·x^1.3`.
    Rosette {
        /// Relative size of the innermost leaf.
        inner: f64,
    },
}

impl SizeProfile {
    /// Relative size at relative node position `x` in `[0, 1]`.
    pub fn factor(&self, x: f64) -> f64 {
        match *self {
            SizeProfile::Bump { peak, width, min } => {
                min + (1.0 - min) * (-((x - peak) / width).powi(2)).exp()
            }
            SizeProfile::Rosette { inner } => 1.0 - (1.0 - inner) * x.powf(1.3),
        }
    }
}

/// Preset parameters of a species: `(seedling, mature)` pairs are the values
/// at stage 0 and stage 1. Lengths in cm, angles in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeciesParams {
    /// Leaf count (rounded after interpolation).
    pub leaves: (f64, f64),
    /// Stem height: centreline arc length from the base to the top node.
    pub stem_height: (f64, f64),
    /// Stem radius at the base (the top is 60 % of it).
    pub stem_radius: (f64, f64),
    /// Arc-length position of the lowest node as a fraction of stem height.
    pub first_node: f64,
    /// Node spacing exponent: node `i` of `n` sits at
    /// `first + (1 − first)·(i/(n−1))^gamma` of the stem height.
    pub internode_gamma: f64,
    /// Blade length (midrib arc length) of the largest leaf; grows as
    /// `L0 + (L1 − L0)·stage^leaf_growth`.
    pub leaf_length: (f64, f64),
    /// Exponent of the blade-length growth curve (< 1: leaves reach their
    /// size early, as in maize).
    pub leaf_growth: f64,
    /// Flattened width over blade length, `2·W / L`.
    pub width_ratio: (f64, f64),
    /// Width profile `(u0, p, q)`: `w(u) ∝ (u + u0)^p (1 − u)^q`.
    pub profile: (f64, f64, f64),
    /// Petiole length over blade length (0: sessile / collar leaves).
    pub petiole_frac: f64,
    /// Petiole radius over the stem radius at its node.
    pub petiole_radius_frac: f64,
    /// Divergence angle between successive leaves (137.5° spiral, 180°
    /// distichous).
    pub divergence_deg: f64,
    /// Blade size along the node sequence.
    pub size_profile: SizeProfile,
    /// Blade elevation at the stipule for the lowest and the top leaf.
    pub elevation_deg: (f64, f64),
    /// Petiole elevation where it leaves the stem.
    pub petiole_elevation_deg: f64,
    /// Total midrib bending of the lowest leaf, seedling and mature (positive
    /// = the tip bends down).
    pub curl_deg: (f64, f64),
    /// Midrib bending of the innermost (top) leaf, if it differs from the
    /// general rule (rosettes: inner leaves cup upward).
    pub inner_curl_deg: Option<f64>,
    /// Curvature distribution exponent `γ`: the tangent angle falls as
    /// `θ0 − C·(s/L)^γ` (γ > 1: bending concentrated toward the tip).
    pub curl_gamma: f64,
    /// V-fold angle of each half-blade at the midrib.
    pub fold_deg: f64,
    /// Additional U-cupping: the edge tangent is raised by this much more.
    pub cup_deg: f64,
    /// Margin wave amplitude (edge tangent-angle oscillation).
    pub wave_deg: f64,
    /// Number of margin waves along the blade.
    pub wave_count: f64,
    /// Total twist of the cross-section about the midrib, base to apex.
    pub twist_deg: f64,
    /// Maximum stem lean at the base (from vertical).
    pub lean_deg: f64,
    /// Maximum total stem bend along its length.
    pub bend_deg: f64,
    /// Base leaf colour `(hue°, saturation, value)`.
    pub leaf_hsv: (f64, f64, f64),
    /// Base stem colour `(hue°, saturation, value)`.
    pub stem_hsv: (f64, f64, f64),
    /// Pot top radius (cm), when a pot is requested.
    pub pot_radius: f64,
}

/// Linear interpolation of a `(seedling, mature)` pair.
pub(crate) fn lerp(p: (f64, f64), stage: f64) -> f64 {
    p.0 + (p.1 - p.0) * stage
}

/// Power-curve interpolation `p0 + (p1 − p0)·stage^a`.
pub(crate) fn powerp(p: (f64, f64), stage: f64, a: f64) -> f64 {
    p.0 + (p.1 - p.0) * stage.powf(a)
}

/// Geometric interpolation of a positive `(seedling, mature)` pair.
pub(crate) fn gerp(p: (f64, f64), stage: f64) -> f64 {
    p.0 * (p.1 / p.0).powf(stage)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for sp in Species::ALL {
            assert_eq!(sp.to_string().parse::<Species>().unwrap(), sp);
            let json = serde_json::to_string(&sp).unwrap();
            assert_eq!(json, format!("\"{}\"", sp.name()));
            assert_eq!(serde_json::from_str::<Species>(&json).unwrap(), sp);
        }
        assert_eq!("Chili".parse::<Species>().unwrap(), Species::Chilli);
        assert!("cactus".parse::<Species>().is_err());
    }

    #[test]
    fn interpolation() {
        assert_eq!(lerp((2.0, 4.0), 0.5), 3.0);
        assert!((gerp((2.0, 8.0), 0.5) - 4.0).abs() < 1e-12);
        let b = SizeProfile::Bump {
            peak: 0.5,
            width: 0.3,
            min: 0.2,
        };
        assert!((b.factor(0.5) - 1.0).abs() < 1e-12);
        assert!(b.factor(0.0) < 1.0);
    }
}
