//! Triangle mesh of the synthetic scene: every sampled surface of
//! [`crate::synth::generate`] (stem, cap, petioles, blades, ground, pot)
//! tessellated on a parameter grid with exact positions and normals, plus
//! an optional backdrop mat.

use nalgebra::{Point3, Vector3};

use super::super::paint::Paint;
use super::super::scene::{PlantModel, PotPart};
use super::super::surface::Surface;
use super::super::{mix, Kind, Part};
use super::texture::Material;
use super::SurfaceKind;

/// One part of the mesh.
#[derive(Debug, Clone, Copy)]
pub(crate) struct MeshPart {
    pub kind: SurfaceKind,
    pub material: Material,
    pub seed: u64,
}

/// The scene mesh, in the plant frame (cm).
#[derive(Debug, Clone, Default)]
pub(crate) struct Mesh {
    pub pos: Vec<Point3<f64>>,
    pub nrm: Vec<Vector3<f32>>,
    pub tex: Vec<[f32; 2]>,
    pub tris: Vec<[u32; 3]>,
    pub tri_part: Vec<u16>,
    pub parts: Vec<MeshPart>,
}

impl Mesh {
    /// Tessellates `s` on an `nu × nv` grid; `tex` maps `(u, v, position)`
    /// to texture coordinates. Cells whose four corners all fail
    /// [`Surface::keep`] are left out.
    fn add<F>(&mut self, s: &dyn Surface, nu: usize, nv: usize, part: MeshPart, tex: F)
    where
        F: Fn(f64, f64, &Point3<f64>) -> [f64; 2],
    {
        let [u0, u1, v0, v1] = s.domain();
        let pid = self.parts.len() as u16;
        self.parts.push(part);
        let base = self.pos.len() as u32;
        let (eu, ev) = (1e-4 * (u1 - u0), 1e-4 * (v1 - v0));
        for i in 0..=nu {
            let u = u0 + (u1 - u0) * i as f64 / nu as f64;
            for j in 0..=nv {
                let v = v0 + (v1 - v0) * j as f64 / nv as f64;
                let p = s.eval(u, v);
                // Normals slightly inside the domain: blades and caps have
                // degenerate rows (zero width) at their ends.
                let (_, n) = s.eval_n(u.clamp(u0 + eu, u1 - eu), v.clamp(v0 + ev, v1 - ev));
                let len = n.norm();
                let n = if len.is_finite() && len > 1e-300 {
                    n / len
                } else {
                    Vector3::z()
                };
                self.pos.push(p);
                self.nrm.push(n.cast::<f32>());
                let t = tex(u, v, &p);
                self.tex.push([t[0] as f32, t[1] as f32]);
            }
        }
        let idx = |i: usize, j: usize| base + (i * (nv + 1) + j) as u32;
        let at = |i: usize, j: usize| {
            (
                u0 + (u1 - u0) * i as f64 / nu as f64,
                v0 + (v1 - v0) * j as f64 / nv as f64,
            )
        };
        for i in 0..nu {
            for j in 0..nv {
                // A cell is kept if any corner is: masked regions (the
                // ground under the pot) are hidden, and no gap opens at
                // their border.
                let kept =
                    [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
                        .iter()
                        .any(|&(a, b)| {
                            let (u, v) = at(a, b);
                            s.keep(u, v)
                        });
                if !kept {
                    continue;
                }
                let (a, b, c, d) = (idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1));
                self.tris.push([a, b, c]);
                self.tris.push([a, c, d]);
                self.tri_part.push(pid);
                self.tri_part.push(pid);
            }
        }
    }

    /// Number of triangles.
    pub fn triangles(&self) -> usize {
        self.tris.len()
    }
}

/// A flat square (the backdrop mat) at height `z`, half size `half`.
struct Plane {
    half: f64,
    z: f64,
}

impl Surface for Plane {
    fn domain(&self) -> [f64; 4] {
        [-self.half, self.half, -self.half, self.half]
    }
    fn eval(&self, u: f64, v: f64) -> Point3<f64> {
        Point3::new(u, v, self.z)
    }
    fn eval_n(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        (self.eval(u, v), Vector3::z())
    }
    fn grid(&self) -> (usize, usize) {
        (1, 1)
    }
}

/// Builds the mesh of the scene parts (from [`super::super::scene_parts`]).
pub(crate) fn build(
    parts: &[Part<'static>],
    model: &PlantModel,
    ground_half: Option<f64>,
    backdrop: bool,
    tex_seed: u64,
) -> Mesh {
    let mut mesh = Mesh::default();
    let seed_of = |i: usize| mix(tex_seed, 0x7e57 + i as u64);
    for (i, p) in parts.iter().enumerate() {
        let seed = seed_of(i);
        let [u0, u1, v0, v1] = p.surface.domain();
        let (du, dv) = (u1 - u0, v1 - v0);
        match p.kind {
            Kind::Leaf(li) => {
                let l = &model.leaves[li];
                let g = l.surface.geometry();
                let hsv = match p.paint {
                    Paint::Leaf { hsv } => hsv,
                    _ => [110.0, 0.6, 0.45],
                };
                let nu = ((g.length / 0.2).ceil() as usize).clamp(16, 500);
                // Even, so the midrib (v = 0, the fold's crease) is a mesh line.
                let nv = ((g.half_width / 0.2).ceil() as usize).clamp(4, 40) * 2;
                let part = MeshPart {
                    kind: SurfaceKind::Leaf(li as u32 + 1),
                    material: Material::Leaf {
                        hsv,
                        half_width: g.half_width,
                        length: g.length,
                    },
                    seed,
                };
                let surf = &l.surface;
                mesh.add(p.surface.as_ref(), nu, nv, part, |u, v, _| {
                    [u, v * surf.half_width_at(u)]
                });
            }
            Kind::Stem | Kind::Petiole => {
                let hsv = match p.paint {
                    Paint::Stem { hsv } => hsv,
                    _ => [100.0, 0.5, 0.5],
                };
                // Tubes are (arc length, φ); the cap (part 1, after the stem
                // tube) is (polar angle, φ).
                let is_cap = i == 1;
                let (nu, nv) = if is_cap {
                    (8, 32)
                } else {
                    (((du / 0.25).ceil() as usize).clamp(4, 600), 32)
                };
                let r = model.r_base;
                let part = MeshPart {
                    kind: SurfaceKind::Stem,
                    material: Material::Stem { hsv },
                    seed,
                };
                mesh.add(p.surface.as_ref(), nu, nv, part, move |u, v, _| {
                    if is_cap {
                        [u * r, v]
                    } else {
                        [u, v]
                    }
                });
            }
            Kind::Ground => {
                let hsv = match p.paint {
                    Paint::Soil { hsv } => hsv,
                    _ => [28.0, 0.5, 0.35],
                };
                let n = ((du / 0.5).ceil() as usize).clamp(16, 400);
                let part = MeshPart {
                    kind: SurfaceKind::Ground,
                    material: Material::Soil { hsv },
                    seed,
                };
                mesh.add(p.surface.as_ref(), n, n, part, |_, _, q| [q.x, q.y]);
            }
            Kind::Pot(pp) => {
                let pot = model.pot.expect("pot part without a pot");
                let rgb = match p.paint {
                    Paint::Pot { rgb } => rgb,
                    Paint::Soil { hsv } => hsv,
                    _ => [0.5, 0.5, 0.5],
                };
                let (kind, material, nu, nv) = match pp {
                    PotPart::Outer => (
                        SurfaceKind::Pot,
                        Material::PotPrinted { rgb },
                        192,
                        ((dv / 0.4).ceil() as usize).clamp(4, 200),
                    ),
                    PotPart::Inner => (
                        SurfaceKind::Pot,
                        Material::PotPlain { rgb },
                        192,
                        ((dv / 0.4).ceil() as usize).clamp(2, 200),
                    ),
                    PotPart::Rim => (SurfaceKind::Pot, Material::PotPlain { rgb }, 2, 192),
                    PotPart::Soil => {
                        let hsv = match p.paint {
                            Paint::Soil { hsv } => hsv,
                            _ => [28.0, 0.5, 0.3],
                        };
                        (
                            SurfaceKind::PotSoil,
                            Material::Soil { hsv },
                            ((du / 0.3).ceil() as usize).clamp(4, 200),
                            192,
                        )
                    }
                };
                let part = MeshPart {
                    kind,
                    material,
                    seed,
                };
                let rt = pot.top_radius;
                mesh.add(p.surface.as_ref(), nu, nv, part, move |u, v, q| match pp {
                    PotPart::Outer | PotPart::Inner => [u * rt, v],
                    PotPart::Rim | PotPart::Soil => [q.x, q.y],
                });
            }
        }
    }
    if backdrop {
        // Below the lowest ground vertex, four times the ground's size.
        let zmin = mesh.pos.iter().map(|p| p.z).fold(0.0f64, f64::min);
        let half = 4.0 * ground_half.unwrap_or(30.0).max(10.0);
        let plane = Plane {
            half,
            z: zmin - 0.5,
        };
        let n = 64;
        let part = MeshPart {
            kind: SurfaceKind::Backdrop,
            material: Material::Mat,
            seed: seed_of(parts.len()),
        };
        mesh.add(&plane, n, n, part, |_, _, q| [q.x, q.y]);
    }
    mesh
}
