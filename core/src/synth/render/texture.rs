//! Procedural, deterministic surface textures with high-frequency detail, so
//! that feature detectors (SIFT) find stable, distinctive keypoints: leaf
//! venation, areoles, mottling and spots; stem striations; soil speckle and
//! pebbles; a printed pattern on the pot; a patterned backdrop mat.
//!
//! Every texture is a pure function of texture coordinates in centimetres
//! (so its detail keeps its size on the surface whatever the view) and a
//! per-part seed.

use super::super::paint::hsv_to_rgb;

/// What a part looks like; coordinates `(a, b)` are in cm unless noted.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Material {
    /// A blade: `(s, σ)` = arc length along the midrib from the stipule and
    /// signed lateral flattened distance; `half_width` W, `length` L.
    Leaf {
        hsv: [f64; 3],
        half_width: f64,
        length: f64,
    },
    /// Stem, petiole or apex cap: `(u, φ)` (arc length, angle in radians).
    Stem { hsv: [f64; 3] },
    /// Ground or pot soil: `(x, y)`.
    Soil { hsv: [f64; 3] },
    /// Outer pot wall with a printed pattern: `(φ·r_top, z)`.
    PotPrinted { rgb: [f64; 3] },
    /// Inner wall or rim: `(a, b)` any planar coordinates.
    PotPlain { rgb: [f64; 3] },
    /// The backdrop mat below the ground: `(x, y)`.
    Mat,
}

/// splitmix64 of a seed and two integer cell coordinates.
#[inline]
fn hash(a: i64, b: i64, seed: u64) -> u64 {
    let mut z = seed
        ^ (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform in [0, 1) from a hash, picking 16-bit lane `k` (0..4).
#[inline]
fn unit(h: u64, k: u32) -> f64 {
    ((h >> (16 * k)) & 0xFFFF) as f64 / 65536.0
}

/// Smooth value noise in [0, 1], cell size `cell`.
fn value_noise(x: f64, y: f64, cell: f64, seed: u64) -> f64 {
    let (fx, fy) = (x / cell, y / cell);
    let (ix, iy) = (fx.floor(), fy.floor());
    let (tx, ty) = (fx - ix, fy - iy);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let (ix, iy) = (ix as i64, iy as i64);
    let a = unit(hash(ix, iy, seed), 0);
    let b = unit(hash(ix + 1, iy, seed), 0);
    let c = unit(hash(ix, iy + 1, seed), 0);
    let d = unit(hash(ix + 1, iy + 1, seed), 0);
    let ab = a + (b - a) * sx;
    let cd = c + (d - c) * sx;
    ab + (cd - ab) * sy
}

/// Three octaves of value noise, in [0, 1].
fn fbm(x: f64, y: f64, cell: f64, seed: u64) -> f64 {
    0.55 * value_noise(x, y, cell, seed)
        + 0.3 * value_noise(x, y, cell * 0.43, seed ^ 0xA1)
        + 0.15 * value_noise(x, y, cell * 0.19, seed ^ 0xB2)
}

/// Worley (cellular) noise: distance to the nearest and second-nearest
/// feature point (one per cell) and the hash of the nearest one's cell.
fn worley(x: f64, y: f64, cell: f64, seed: u64) -> (f64, f64, u64) {
    let (fx, fy) = (x / cell, y / cell);
    let (ix, iy) = (fx.floor() as i64, fy.floor() as i64);
    let (mut d1, mut d2, mut h1) = (f64::INFINITY, f64::INFINITY, 0u64);
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (cx, cy) = (ix + dx, iy + dy);
            let h = hash(cx, cy, seed);
            let px = cx as f64 + unit(h, 0);
            let py = cy as f64 + unit(h, 1);
            let d = (px - fx).hypot(py - fy);
            if d < d1 {
                d2 = d1;
                d1 = d;
                h1 = h;
            } else if d < d2 {
                d2 = d;
            }
        }
    }
    (d1 * cell, d2 * cell, h1)
}

/// Random round spots: one candidate per cell of size `cell`, present with
/// probability `p`, radius in `[r0, r1]`. Returns the spot's coverage in
/// [0, 1] (soft edge) and its hash.
fn spots(x: f64, y: f64, cell: f64, p: f64, r0: f64, r1: f64, seed: u64) -> (f64, u64) {
    let (fx, fy) = (x / cell, y / cell);
    let (ix, iy) = (fx.floor() as i64, fy.floor() as i64);
    let mut best = (0.0, 0u64);
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (cx, cy) = (ix + dx, iy + dy);
            let h = hash(cx, cy, seed);
            if unit(h, 2) >= p {
                continue;
            }
            let px = (cx as f64 + unit(h, 0)) * cell;
            let py = (cy as f64 + unit(h, 1)) * cell;
            let r = r0 + (r1 - r0) * unit(h, 3);
            let d = (px - x).hypot(py - y);
            let edge = 0.25 * r;
            let c = ((r - d) / edge + 0.5).clamp(0.0, 1.0);
            if c > best.0 {
                best = (c, h);
            }
        }
    }
    best
}

fn mix3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale3(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Smooth line mask: 1 on a line at distance `d` 0, 0 beyond `w`.
#[inline]
fn line(d: f64, w: f64) -> f64 {
    (1.0 - d.abs() / w).clamp(0.0, 1.0)
}

impl Material {
    /// The plain base colour (no texture) — what [`Material::albedo`] gives
    /// with texturing off.
    pub fn base(&self) -> [f64; 3] {
        match *self {
            Material::Leaf { hsv, .. } | Material::Stem { hsv } | Material::Soil { hsv } => {
                hsv_to_rgb(hsv[0], hsv[1], hsv[2])
            }
            Material::PotPrinted { rgb } | Material::PotPlain { rgb } => rgb,
            Material::Mat => [0.42, 0.44, 0.5],
        }
    }

    /// Albedo (RGB in [0, 1]) at texture coordinates `(a, b)`.
    pub fn albedo(&self, a: f64, b: f64, seed: u64) -> [f64; 3] {
        match *self {
            Material::Leaf {
                hsv,
                half_width,
                length,
            } => leaf(a, b, hsv, half_width, length, seed),
            Material::Stem { hsv } => {
                // Longitudinal striations and small lenticel dots.
                let stripes = value_noise(a * 0.6, b * 6.0, 1.0, seed);
                let fine = value_noise(a, b * 2.0, 0.12, seed ^ 0x11);
                let (dot, _) = spots(a, b * 0.4, 0.35, 0.45, 0.04, 0.08, seed ^ 0x22);
                let h = hsv[0] + 10.0 * (stripes - 0.5);
                let v = hsv[2] * (0.7 + 0.45 * stripes + 0.2 * (fine - 0.5)) * (1.0 - 0.45 * dot);
                hsv_to_rgb(h, hsv[1] * (1.0 - 0.3 * dot), v)
            }
            Material::Soil { hsv } => soil(a, b, hsv, seed),
            Material::PotPrinted { rgb } => pot_print(a, b, rgb, seed),
            Material::PotPlain { rgb } => {
                let n = fbm(a, b, 0.6, seed);
                scale3(rgb, 0.75 + 0.5 * n)
            }
            Material::Mat => mat(a, b, seed),
        }
    }
}

fn leaf(s: f64, sig: f64, hsv: [f64; 3], w: f64, l: f64, seed: u64) -> [f64; 3] {
    let scale = (w / 2.0).clamp(0.5, 2.0);
    let aw = sig.abs();
    // Midrib, wider at the base.
    let rib_w = (0.06 * w + 0.05) * (1.0 - 0.6 * s / l.max(1e-9));
    let rib = line(aw, rib_w.max(0.02));
    // Secondary veins running out from the midrib towards the apex and
    // margin, alternating sides, slightly wavy.
    let spacing = 0.55 * scale;
    let q = s - 0.9 * aw + 0.08 * (value_noise(s, sig, 0.7, seed ^ 0x31) - 0.5);
    let side = if sig >= 0.0 { 0.0 } else { 0.5 };
    let ph = (q / spacing + side).rem_euclid(1.0);
    let sec = line(ph.min(1.0 - ph) * spacing, 0.035 * scale) * (1.0 - aw / w.max(1e-9)).max(0.0);
    // Areoles: the network of fine veins between the secondaries.
    let (d1, d2, _) = worley(s, sig, 0.22 * scale, seed ^ 0x41);
    let net = line(d2 - d1, 0.025 * scale);
    // Mottling and spots.
    let m = fbm(s, sig, 0.9 * scale, seed ^ 0x51);
    let (spot, sh) = spots(s, sig, 0.4 * scale, 0.5, 0.05, 0.14, seed ^ 0x61);
    let mut h = hsv[0] + 16.0 * (m - 0.5);
    let mut sat = hsv[1] * (0.8 + 0.4 * m);
    // Leaves are lifted towards a mid-tone so that their detail has
    // contrast in 8 bits.
    let mut v = hsv[2].max(0.5) * (0.55 + 0.8 * m);
    let vein = rib.max(0.85 * sec).max(0.5 * net);
    v *= 1.0 + 0.7 * vein;
    sat *= 1.0 - 0.4 * vein;
    if spot > 0.0 {
        // Dark necrotic or pale yellow spots.
        if unit(sh, 3) < 0.5 {
            v *= 1.0 - 0.7 * spot;
        } else {
            h -= 30.0 * spot;
            sat *= 1.0 - 0.4 * spot;
            v *= 1.0 + 0.8 * spot;
        }
    }
    sat = sat.clamp(0.0, 1.0);
    hsv_to_rgb(h, sat, v.min(1.0))
}

fn soil(x: f64, y: f64, hsv: [f64; 3], seed: u64) -> [f64; 3] {
    let m = fbm(x, y, 1.6, seed);
    let fine = value_noise(x, y, 0.09, seed ^ 0x71);
    let base = hsv_to_rgb(
        hsv[0] + 8.0 * (m - 0.5),
        hsv[1],
        hsv[2] * (0.65 + 0.5 * m + 0.3 * (fine - 0.5)),
    );
    // Pebbles: lighter grey-brown stones of 2–7 mm with a dark rim.
    let (d1, _, h) = worley(x, y, 0.7, seed ^ 0x81);
    let r = 0.1 + 0.25 * unit(h, 2);
    let present = unit(h, 3) < 0.55;
    if present && d1 < r {
        let g = 0.35 + 0.45 * unit(h, 2);
        let tint = [g * 1.05, g * 0.95, g * 0.85];
        let shade = 0.8 + 0.2 * (1.0 - d1 / r);
        let speck = value_noise(x, y, 0.05, seed ^ 0x91);
        let inner = scale3(tint, shade * (0.85 + 0.3 * speck));
        let rim = ((d1 - 0.8 * r) / (0.2 * r)).clamp(0.0, 1.0);
        return mix3(inner, scale3(base, 0.5), rim);
    }
    // Dark crumbs.
    let (c, _) = spots(x, y, 0.25, 0.4, 0.02, 0.05, seed ^ 0xA1);
    scale3(base, 1.0 - 0.5 * c)
}

fn pot_print(a: f64, z: f64, rgb: [f64; 3], seed: u64) -> [f64; 3] {
    let n = fbm(a, z, 0.5, seed);
    let base = scale3(rgb, 0.8 + 0.4 * n);
    let palette = [
        [0.92, 0.9, 0.85],
        [0.08, 0.08, 0.1],
        [0.95, 0.8, 0.15],
        [0.15, 0.3, 0.75],
        [0.8, 0.15, 0.15],
    ];
    // Printed glyphs on a jittered 1.1 cm lattice: discs, squares, rings,
    // crosses of random colour and size.
    let cell = 1.1;
    let (ix, iz) = ((a / cell).floor() as i64, (z / cell).floor() as i64);
    let h = hash(ix, iz, seed ^ 0xC1);
    let cx = (ix as f64 + 0.3 + 0.4 * unit(h, 0)) * cell;
    let cz = (iz as f64 + 0.3 + 0.4 * unit(h, 1)) * cell;
    let r = cell * (0.15 + 0.18 * unit(h, 2));
    let (dx, dz) = (a - cx, z - cz);
    let col = palette[(h >> 60) as usize % palette.len()];
    let shape = (h >> 56) & 3;
    let d = dx.hypot(dz);
    let cover = match shape {
        0 => ((r - d) / 0.03).clamp(0.0, 1.0),
        1 => ((r - dx.abs().max(dz.abs())) / 0.03).clamp(0.0, 1.0),
        2 => line(d - r, 0.07),
        _ => (line(dx, 0.06).max(line(dz, 0.06))) * ((r - d) / 0.03).clamp(0.0, 1.0),
    };
    // A thin band line every 2.5 cm of height.
    let band = line(((z / 2.5).rem_euclid(1.0) - 0.5) * 2.5, 0.05);
    let c = mix3(base, col, cover);
    mix3(c, palette[1], 0.8 * band)
}

fn mat(x: f64, y: f64, seed: u64) -> [f64; 3] {
    // A grey-blue mat with cells of random lightness, fine grain and dots.
    let (d1, d2, h) = worley(x, y, 3.0, seed);
    let g = 0.3 + 0.35 * unit(h, 2);
    let edge = line(d2 - d1, 0.12);
    let grain = fbm(x, y, 0.5, seed ^ 0xD1);
    let (dot, dh) = spots(x, y, 0.9, 0.5, 0.1, 0.25, seed ^ 0xE1);
    let k = g * (0.8 + 0.4 * grain) * (1.0 - 0.6 * edge);
    let base = [k * 0.92, k * 0.97, k * 1.12];
    let dc = if unit(dh, 3) < 0.5 {
        [0.9, 0.9, 0.92]
    } else {
        [0.1, 0.1, 0.14]
    };
    mix3(base, dc, dot)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_deterministic_and_bounded() {
        let mats = [
            Material::Leaf {
                hsv: [110.0, 0.6, 0.5],
                half_width: 2.0,
                length: 10.0,
            },
            Material::Stem {
                hsv: [100.0, 0.5, 0.5],
            },
            Material::Soil {
                hsv: [28.0, 0.5, 0.35],
            },
            Material::PotPrinted {
                rgb: [0.72, 0.36, 0.22],
            },
            Material::PotPlain {
                rgb: [0.13, 0.13, 0.14],
            },
            Material::Mat,
        ];
        for m in mats {
            let mut distinct = std::collections::BTreeSet::new();
            for i in 0..400 {
                let (a, b) = (0.037 * i as f64, 0.5 - 0.011 * i as f64);
                let c = m.albedo(a, b, 7);
                assert_eq!(c, m.albedo(a, b, 7));
                for x in c {
                    assert!((0.0..=1.5).contains(&x), "{m:?} {c:?}");
                }
                distinct.insert((c[1] * 1000.0) as i64);
            }
            // Varied, not a flat colour.
            assert!(distinct.len() > 40, "{m:?}: {}", distinct.len());
        }
    }
}
