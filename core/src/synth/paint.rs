//! Point colours: greens for vegetation, browns for soil, terracotta or dark
//! plastic for the pot, with per-organ variation, per-point texture and a
//! simple diffuse shading from a fixed sun direction, so that vegetation
//! indices (ExG − ExR) separate plant from background as they do in photos.

use nalgebra::{Point3, Vector3};
use rand::Rng;

/// How one part is coloured.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Paint {
    /// A blade: base HSV (hue in degrees) and half-width (to draw the
    /// lighter midrib vein).
    Leaf { hsv: [f64; 3] },
    /// Stem or petiole.
    Stem { hsv: [f64; 3] },
    /// Soil (ground or pot soil), with position-dependent mottling.
    Soil { hsv: [f64; 3] },
    /// A pot: base RGB.
    Pot { rgb: [f64; 3] },
}

/// HSV (h in degrees, s and v in [0, 1]) to RGB.
pub(crate) fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [f64; 3] {
    let h = h.rem_euclid(360.0) / 60.0;
    let s = s.clamp(0.0, 1.0);
    let v = v.clamp(0.0, 1.0);
    let c = v * s;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

fn hash2(a: i64, b: i64, seed: u64) -> f64 {
    let mut z = seed
        ^ (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1] over the plane, cell size `cell`.
fn value_noise(x: f64, y: f64, cell: f64, seed: u64) -> f64 {
    let (fx, fy) = (x / cell, y / cell);
    let (ix, iy) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - ix, fy - iy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let (ix, iy) = (ix as i64, iy as i64);
    let a = hash2(ix, iy, seed);
    let b = hash2(ix + 1, iy, seed);
    let c = hash2(ix, iy + 1, seed);
    let d = hash2(ix + 1, iy + 1, seed);
    let ab = a + (b - a) * sx;
    let cd = c + (d - c) * sx;
    ab + (cd - ab) * sy
}

/// Quantises a channel to the 8-bit grid (so a PLY round trip is exact).
fn q8(x: f64) -> f32 {
    ((x.clamp(0.0, 1.0) * 255.0).round() / 255.0) as f32
}

impl Paint {
    /// Colour of a point at `p` with unit normal `n`; `vein` in [0, 1] is 1
    /// on the midrib (leaves only).
    pub fn colour<R: Rng>(
        &self,
        p: &Point3<f64>,
        n: &Vector3<f64>,
        vein: f64,
        seed: u64,
        rng: &mut R,
    ) -> [f32; 3] {
        let light = Vector3::new(0.35, 0.25, 1.0).normalize();
        let tex = 1.0 + 0.16 * (rng.random::<f64>() - 0.5);
        let rgb = match *self {
            Paint::Leaf { hsv } => {
                let shade = 0.62 + 0.38 * n.dot(&light).abs();
                let h = hsv[0] + 4.0 * (rng.random::<f64>() - 0.5);
                let s = hsv[1] * (1.0 - 0.2 * vein);
                let v = hsv[2] * (1.0 + 0.18 * vein) * shade * tex;
                hsv_to_rgb(h, s, v)
            }
            Paint::Stem { hsv } => {
                let shade = 0.7 + 0.3 * n.dot(&light).max(0.0);
                hsv_to_rgb(hsv[0], hsv[1], hsv[2] * shade * tex)
            }
            Paint::Soil { hsv } => {
                let m = value_noise(p.x, p.y, 1.5, seed);
                let fine = value_noise(p.x, p.y, 0.35, seed ^ 0x51);
                let shade = 0.8 + 0.2 * n.dot(&light).max(0.0);
                let v = hsv[2] * (0.75 + 0.35 * m + 0.15 * fine) * shade * tex;
                hsv_to_rgb(hsv[0] + 8.0 * (m - 0.5), hsv[1], v)
            }
            Paint::Pot { rgb } => {
                let shade = 0.7 + 0.3 * n.dot(&light).max(0.0);
                [
                    rgb[0] * shade * tex,
                    rgb[1] * shade * tex,
                    rgb[2] * shade * tex,
                ]
            }
        };
        let j = 0.012;
        [
            q8(rgb[0] + j * (rng.random::<f64>() - 0.5)),
            q8(rgb[1] + j * (rng.random::<f64>() - 0.5)),
            q8(rgb[2] + j * (rng.random::<f64>() - 0.5)),
        ]
    }
}

/// A uniformly random colour (outliers), on the 8-bit grid.
pub(crate) fn random_colour<R: Rng>(rng: &mut R) -> [f32; 3] {
    [
        q8(rng.random::<f64>()),
        q8(rng.random::<f64>()),
        q8(rng.random::<f64>()),
    ]
}

/// Excess green minus excess red on chromatic coordinates:
/// `ExG = 2g − r − b`, `ExR = 1.4r − g`, with `r = R/(R+G+B)` etc.
pub fn exg_minus_exr(c: [f32; 3]) -> f64 {
    let sum = (c[0] + c[1] + c[2]) as f64;
    if sum <= 0.0 {
        return 0.0;
    }
    let (r, g, b) = (c[0] as f64 / sum, c[1] as f64 / sum, c[2] as f64 / sum);
    (2.0 * g - r - b) - (1.4 * r - g)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn vegetation_index_separates() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let p = Point3::new(1.0, 2.0, 0.0);
        let n = Vector3::z();
        for sp in super::super::Species::ALL {
            let par = sp.params();
            let (h, s, v) = par.leaf_hsv;
            let (hs, ss, vs) = par.stem_hsv;
            for _ in 0..200 {
                let c = Paint::Leaf { hsv: [h, s, v] }.colour(&p, &n, 0.0, 3, &mut rng);
                assert!(exg_minus_exr(c) > 0.05, "{sp} leaf {c:?}");
                let c = Paint::Stem { hsv: [hs, ss, vs] }.colour(&p, &n, 0.0, 3, &mut rng);
                assert!(exg_minus_exr(c) > 0.05, "{sp} stem {c:?}");
            }
        }
        for _ in 0..200 {
            let c = Paint::Soil {
                hsv: [30.0, 0.5, 0.35],
            }
            .colour(&p, &n, 0.0, 3, &mut rng);
            assert!(exg_minus_exr(c) < -0.1, "soil {c:?}");
            let c = Paint::Pot {
                rgb: [0.72, 0.36, 0.22],
            }
            .colour(&p, &n, 0.0, 3, &mut rng);
            assert!(exg_minus_exr(c) < -0.1, "pot {c:?}");
        }
    }
}
