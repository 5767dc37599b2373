//! Simple labelled test scenes for the cleaning steps (tests and benches).
//!
//! A scene is built in a canonical z-up frame in metres — a square ground
//! (brown), a pot (terracotta cylinder with dark soil), a plant (a vertical
//! cylinder stem and tilted, curved elliptic leaves, one of them broad and
//! nearly horizontal), and uniform outliers — with every part sampled at the
//! same surface density, then moved to any frame (rotation, translation,
//! scale). Each point carries its [`SceneLabel`], so tests can measure
//! exactly what a cleaning step kept. For realistic plants with full ground
//! truth see [`crate::synth`].

use nalgebra::{Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::cloud::PointCloud;
use crate::geometry::Plane;

/// What a scene point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum SceneLabel {
    /// The ground plane.
    Ground,
    /// Pot wall and soil.
    Pot,
    /// Plant stem.
    Stem,
    /// Plant leaf.
    Leaf,
    /// Uniform outlier.
    Outlier,
}

impl SceneLabel {
    /// Stem or leaf.
    pub fn is_plant(self) -> bool {
        matches!(self, SceneLabel::Stem | SceneLabel::Leaf)
    }
}

/// A similarity transform `x ↦ scale · rotation · x + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Rotation.
    pub rotation: UnitQuaternion<f64>,
    /// Translation (applied after rotation and scale).
    pub translation: Vector3<f64>,
    /// Uniform scale (> 0).
    pub scale: f64,
}

impl Default for Frame {
    fn default() -> Self {
        Frame {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }
}

impl Frame {
    /// The canonical z-up frame rotated so that up is +y.
    pub fn y_up() -> Frame {
        Frame {
            rotation: UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                -std::f64::consts::FRAC_PI_2,
            ),
            ..Default::default()
        }
    }

    /// A random rotation and translation (seeded) with the given scale.
    pub fn random(seed: u64, scale: f64) -> Frame {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let q: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
        let rotation =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        let translation = Vector3::new(
            rng.random_range(-50.0..50.0),
            rng.random_range(-50.0..50.0),
            rng.random_range(-50.0..50.0),
        ) * scale;
        Frame {
            rotation,
            translation,
            scale,
        }
    }

    /// Maps a point.
    pub fn point(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p.coords * self.scale + self.translation)
    }

    /// Maps a direction (rotation only).
    pub fn direction(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }
}

/// Options of [`build_scene`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    /// Number of surface points (ground, pot and plant), before outliers.
    pub points: usize,
    /// Include the ground square.
    pub ground: bool,
    /// Half the side of the ground square, in canonical metres (default
    /// 0.35, at least 0.1; the plant spreads about 0.25 from its stem).
    pub ground_half_size: f64,
    /// Include the pot (wall and soil).
    pub pot: bool,
    /// Include the broad, nearly horizontal leaf.
    pub broad_leaf: bool,
    /// Outliers, as a fraction of `points`, uniform in the scene's box.
    pub outlier_fraction: f64,
    /// Give the points colours.
    pub colors: bool,
    /// Gaussian position noise, in canonical metres.
    pub noise: f64,
    /// Random seed.
    pub seed: u64,
    /// Output frame.
    pub frame: Frame,
}

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions {
            points: 200_000,
            ground: true,
            ground_half_size: GROUND_HALF,
            pot: true,
            broad_leaf: true,
            outlier_fraction: 0.05,
            colors: true,
            noise: 0.0003,
            seed: 1,
            frame: Frame::default(),
        }
    }
}

/// A labelled scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The points.
    pub cloud: PointCloud,
    /// Label of every point.
    pub labels: Vec<SceneLabel>,
    /// True up direction in the output frame.
    pub up: Vector3<f64>,
    /// True ground plane in the output frame (normal up), if any.
    pub ground: Option<Plane>,
}

impl Scene {
    /// Number of points with label `l`.
    pub fn count(&self, l: SceneLabel) -> usize {
        self.labels.iter().filter(|&&x| x == l).count()
    }
}

/// One leaf: attachment height, azimuth, length, width, tilt above the
/// horizontal (rad), droop (m⁻¹).
struct Leaf {
    h: f64,
    az: f64,
    len: f64,
    wid: f64,
    tilt: f64,
    droop: f64,
}

const GROUND_HALF: f64 = 0.35;
const POT_R: f64 = 0.07;
const POT_H: f64 = 0.10;
const SOIL_Z: f64 = 0.09;
const STEM_R: f64 = 0.005;
const STEM_TOP: f64 = 0.45;

fn leaves(broad: bool) -> Vec<Leaf> {
    let d = std::f64::consts::PI / 180.0;
    let mut v = vec![
        Leaf {
            h: 0.20,
            az: 0.0,
            len: 0.18,
            wid: 0.08,
            tilt: 20.0 * d,
            droop: 3.0,
        },
        Leaf {
            h: 0.26,
            az: 140.0 * d,
            len: 0.20,
            wid: 0.09,
            tilt: 10.0 * d,
            droop: 5.0,
        },
        Leaf {
            h: 0.32,
            az: 260.0 * d,
            len: 0.16,
            wid: 0.07,
            tilt: 35.0 * d,
            droop: 2.0,
        },
        Leaf {
            h: 0.40,
            az: 60.0 * d,
            len: 0.14,
            wid: 0.06,
            tilt: 45.0 * d,
            droop: 1.0,
        },
    ];
    if broad {
        v.push(Leaf {
            h: 0.14,
            az: 200.0 * d,
            len: 0.22,
            wid: 0.18,
            tilt: 3.0 * d,
            droop: 0.0,
        });
    }
    v
}

/// Builds a scene (see the [module docs](self)).
pub fn build_scene(opts: &SceneOptions) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let pi = std::f64::consts::PI;
    let leaves = leaves(opts.broad_leaf);
    // Areas.
    let ground_area = if opts.ground {
        4.0 * opts.ground_half_size.max(0.1).powi(2)
            - if opts.pot { pi * POT_R * POT_R } else { 0.0 }
    } else {
        0.0
    };
    let (wall_area, soil_area) = if opts.pot {
        (2.0 * pi * POT_R * POT_H, pi * (POT_R - 0.002).powi(2))
    } else {
        (0.0, 0.0)
    };
    let stem_bottom = if opts.pot { SOIL_Z } else { 0.0 };
    let stem_area = 2.0 * pi * STEM_R * (STEM_TOP - stem_bottom);
    let leaf_areas: Vec<f64> = leaves.iter().map(|l| pi * l.len * l.wid / 4.0).collect();
    let total = ground_area + wall_area + soil_area + stem_area + leaf_areas.iter().sum::<f64>();
    let count = |a: f64| ((a / total) * opts.points as f64).round() as usize;

    let mut pos: Vec<Point3<f64>> = Vec::with_capacity(opts.points * 11 / 10);
    let mut lab: Vec<SceneLabel> = Vec::with_capacity(pos.capacity());
    let mut col: Vec<[f32; 3]> = Vec::with_capacity(pos.capacity());
    let mut push = |p: Point3<f64>, l: SceneLabel, c: [f32; 3], rng: &mut ChaCha8Rng| {
        pos.push(p);
        lab.push(l);
        let j = 0.04f32;
        col.push(c.map(|x| (x + rng.random_range(-j..j)).clamp(0.0, 1.0)));
    };
    // Ground (not under the pot).
    let mut g = 0;
    while g < count(ground_area) {
        let gh = opts.ground_half_size.max(0.1);
        let (x, y) = (rng.random_range(-gh..gh), rng.random_range(-gh..gh));
        if opts.pot && x * x + y * y < POT_R * POT_R {
            continue;
        }
        push(
            Point3::new(x, y, 0.0),
            SceneLabel::Ground,
            [0.42, 0.32, 0.22],
            &mut rng,
        );
        g += 1;
    }
    if opts.pot {
        for _ in 0..count(wall_area) {
            let a = rng.random_range(0.0..2.0 * pi);
            let z = rng.random_range(0.0..POT_H);
            push(
                Point3::new(POT_R * a.cos(), POT_R * a.sin(), z),
                SceneLabel::Pot,
                [0.72, 0.38, 0.24],
                &mut rng,
            );
        }
        for _ in 0..count(soil_area) {
            let (r, a) = (
                (POT_R - 0.002) * rng.random::<f64>().sqrt(),
                rng.random_range(0.0..2.0 * pi),
            );
            if r < STEM_R {
                continue;
            }
            push(
                Point3::new(r * a.cos(), r * a.sin(), SOIL_Z),
                SceneLabel::Pot,
                [0.30, 0.22, 0.15],
                &mut rng,
            );
        }
    }
    for _ in 0..count(stem_area) {
        let a = rng.random_range(0.0..2.0 * pi);
        let z = rng.random_range(stem_bottom..STEM_TOP);
        push(
            Point3::new(STEM_R * a.cos(), STEM_R * a.sin(), z),
            SceneLabel::Stem,
            [0.35, 0.55, 0.25],
            &mut rng,
        );
    }
    for (l, &area) in leaves.iter().zip(&leaf_areas) {
        let e1 = Vector3::new(
            l.az.cos() * l.tilt.cos(),
            l.az.sin() * l.tilt.cos(),
            l.tilt.sin(),
        );
        let e2 = Vector3::new(-l.az.sin(), l.az.cos(), 0.0);
        let base = Point3::new(STEM_R * l.az.cos(), STEM_R * l.az.sin(), l.h);
        for _ in 0..count(area) {
            let (r, a) = (rng.random::<f64>().sqrt(), rng.random_range(0.0..2.0 * pi));
            let s = 0.5 * l.len * (1.0 + r * a.cos());
            let w = 0.5 * l.wid * r * a.sin();
            let p = base + e1 * s + e2 * w - Vector3::z() * (l.droop * s * s);
            let shade = rng.random_range(0.75..1.1f32);
            push(
                p,
                SceneLabel::Leaf,
                [0.2 * shade, 0.5 * shade, 0.15 * shade],
                &mut rng,
            );
        }
    }
    // Noise on the surfaces.
    if opts.noise > 0.0 {
        for p in pos.iter_mut() {
            let n: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
            *p += Vector3::from(n) * opts.noise;
        }
    }
    // Outliers, uniform in the scene's box.
    let (mut lo, mut hi) = (
        Point3::new(f64::MAX, f64::MAX, f64::MAX),
        Point3::new(f64::MIN, f64::MIN, f64::MIN),
    );
    for p in &pos {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if !opts.ground {
        let pad = (hi - lo) * 0.1;
        lo -= pad;
        hi += pad;
    }
    let n_out = (opts.outlier_fraction * opts.points as f64).round() as usize;
    for _ in 0..n_out {
        let p = Point3::new(
            rng.random_range(lo.x..hi.x),
            rng.random_range(lo.y..hi.y),
            rng.random_range(lo.z.max(0.0).min(hi.z)..hi.z),
        );
        let c: [f32; 3] = [rng.random(), rng.random(), rng.random()];
        pos.push(p);
        lab.push(SceneLabel::Outlier);
        col.push(c);
    }
    // Output frame.
    let f = opts.frame;
    let positions: Vec<Point3<f64>> = pos.iter().map(|p| f.point(p)).collect();
    let up = f.direction(&Vector3::z());
    let ground = opts
        .ground
        .then(|| Plane::from_point_normal(&f.point(&Point3::origin()), &up))
        .flatten();
    let mut cloud = PointCloud::from_positions(positions);
    if opts.colors {
        cloud.colors = Some(col);
    }
    Scene {
        cloud,
        labels: lab,
        up,
        ground,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_parts_and_frames() {
        let s = build_scene(&SceneOptions {
            points: 20_000,
            ..Default::default()
        });
        assert_eq!(s.labels.len(), s.cloud.len());
        assert!(s.count(SceneLabel::Ground) > 10_000);
        assert!(s.count(SceneLabel::Pot) > 500);
        assert!(s.count(SceneLabel::Leaf) > 1000);
        assert_eq!(s.count(SceneLabel::Outlier), 1000);
        s.cloud.validate().unwrap();
        let f = Frame::random(3, 0.01);
        let t = build_scene(&SceneOptions {
            points: 20_000,
            frame: f,
            ..Default::default()
        });
        let d0 = (s.cloud.positions[1] - s.cloud.positions[0]).norm();
        let d1 = (t.cloud.positions[1] - t.cloud.positions[0]).norm();
        assert!((d1 - 0.01 * d0).abs() < 1e-12);
        let g = t.ground.unwrap();
        assert!(g.signed_distance(&t.cloud.positions[0]).abs() < 0.01 * 0.002);
        assert!((Frame::y_up().direction(&Vector3::z()) - Vector3::y()).norm() < 1e-12);
    }
}
