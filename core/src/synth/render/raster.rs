//! A z-buffer triangle rasteriser for a pinhole camera: near-plane clipping,
//! edge functions evaluated at sample centres, perspective-correct
//! barycentrics. Produces, per sample, the depth (z along the optical axis),
//! the triangle and its barycentric coordinates; shading is done afterwards
//! (deferred), once per visible sample.

use nalgebra::{Matrix3, Point3, Vector3};

use super::mesh::Mesh;

/// No triangle covers the sample.
pub(crate) const NO_TRI: u32 = u32::MAX;

/// A pinhole camera in the plant frame (cm): `x_cam = R·x + t`, pixel
/// `(fx·x/z + cx, fy·y/z + cy)` with pixel `(0, 0)` covering `[0, 1]²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PinholeCm {
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: usize,
    pub height: usize,
}

impl PinholeCm {
    /// Camera-frame coordinates of a plant-frame point.
    pub fn cam_coords(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.r * p.coords + self.t
    }
}

/// The sample buffers of one view (`ss × ss` samples per pixel).
#[derive(Debug, Clone)]
pub(crate) struct Samples {
    pub w: usize,
    pub h: usize,
    pub depth: Vec<f32>,
    pub tri: Vec<u32>,
    /// Barycentric weights of vertices 1 and 2 (vertex 0: `1 − b1 − b2`).
    pub bary: Vec<[f32; 2]>,
}

/// Near clipping plane (cm in front of the camera).
const NEAR: f64 = 0.5;

#[derive(Clone, Copy)]
struct ClipVert {
    c: Vector3<f64>,
    b: [f64; 3],
}

fn lerp_vert(a: &ClipVert, b: &ClipVert, t: f64) -> ClipVert {
    ClipVert {
        c: a.c + (b.c - a.c) * t,
        b: [
            a.b[0] + (b.b[0] - a.b[0]) * t,
            a.b[1] + (b.b[1] - a.b[1]) * t,
            a.b[2] + (b.b[2] - a.b[2]) * t,
        ],
    }
}

/// Rasterises the mesh with `ss × ss` samples per pixel.
pub(crate) fn rasterise(mesh: &Mesh, cam: &PinholeCm, ss: usize) -> Samples {
    let (w, h) = (cam.width * ss, cam.height * ss);
    let mut out = Samples {
        w,
        h,
        depth: vec![f32::INFINITY; w * h],
        tri: vec![NO_TRI; w * h],
        bary: vec![[0.0; 2]; w * h],
    };
    let s = ss as f64;
    let (fx, fy, cx, cy) = (cam.fx * s, cam.fy * s, cam.cx * s, cam.cy * s);
    let cam_pos: Vec<Vector3<f64>> = mesh.pos.iter().map(|p| cam.cam_coords(p)).collect();
    let mut poly: Vec<ClipVert> = Vec::with_capacity(4);
    for (ti, tri) in mesh.tris.iter().enumerate() {
        let v = [
            cam_pos[tri[0] as usize],
            cam_pos[tri[1] as usize],
            cam_pos[tri[2] as usize],
        ];
        let behind = v.iter().filter(|c| c.z < NEAR).count();
        if behind == 3 {
            continue;
        }
        // Quick frustum reject on the projected bounding box (only when all
        // vertices are in front).
        if behind == 0 {
            let xs = v.map(|c| fx * c.x / c.z + cx);
            let ys = v.map(|c| fy * c.y / c.z + cy);
            let (x0, x1) = (
                xs.iter().cloned().fold(f64::INFINITY, f64::min),
                xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            );
            let (y0, y1) = (
                ys.iter().cloned().fold(f64::INFINITY, f64::min),
                ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            );
            if x1 < 0.0 || y1 < 0.0 || x0 > w as f64 || y0 > h as f64 {
                continue;
            }
        }
        poly.clear();
        let verts = [
            ClipVert {
                c: v[0],
                b: [1.0, 0.0, 0.0],
            },
            ClipVert {
                c: v[1],
                b: [0.0, 1.0, 0.0],
            },
            ClipVert {
                c: v[2],
                b: [0.0, 0.0, 1.0],
            },
        ];
        if behind == 0 {
            poly.extend_from_slice(&verts);
        } else {
            for (k, a) in verts.iter().enumerate() {
                let b = &verts[(k + 1) % 3];
                let (ina, inb) = (a.c.z >= NEAR, b.c.z >= NEAR);
                if ina {
                    poly.push(*a);
                }
                if ina != inb {
                    let t = (NEAR - a.c.z) / (b.c.z - a.c.z);
                    poly.push(lerp_vert(a, b, t));
                }
            }
        }
        for k in 1..poly.len().saturating_sub(1) {
            raster_tri(
                &mut out,
                [&poly[0], &poly[k], &poly[k + 1]],
                (fx, fy, cx, cy),
                ti as u32,
            );
        }
    }
    out
}

#[inline]
fn edge(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}

fn raster_tri(out: &mut Samples, v: [&ClipVert; 3], k: (f64, f64, f64, f64), ti: u32) {
    let (fx, fy, cx, cy) = k;
    let p = v.map(|q| (fx * q.c.x / q.c.z + cx, fy * q.c.y / q.c.z + cy));
    let iz = v.map(|q| 1.0 / q.c.z);
    let area = edge(p[0], p[1], p[2]);
    if area.abs() < 1e-12 || !area.is_finite() {
        return;
    }
    let inv_area = 1.0 / area;
    let xmin = p.iter().map(|q| q.0).fold(f64::INFINITY, f64::min);
    let xmax = p.iter().map(|q| q.0).fold(f64::NEG_INFINITY, f64::max);
    let ymin = p.iter().map(|q| q.1).fold(f64::INFINITY, f64::min);
    let ymax = p.iter().map(|q| q.1).fold(f64::NEG_INFINITY, f64::max);
    let i0 = ((xmin - 0.5).ceil().max(0.0)) as usize;
    let j0 = ((ymin - 0.5).ceil().max(0.0)) as usize;
    let i1 = (xmax - 0.5).floor().min(out.w as f64 - 1.0);
    let j1 = (ymax - 0.5).floor().min(out.h as f64 - 1.0);
    if i1 < 0.0 || j1 < 0.0 {
        return;
    }
    let (i1, j1) = (i1 as usize, j1 as usize);
    const EPS: f64 = -1e-9;
    for j in j0..=j1 {
        let y = j as f64 + 0.5;
        let row = j * out.w;
        for i in i0..=i1 {
            let q = (i as f64 + 0.5, y);
            let l0 = edge(p[1], p[2], q) * inv_area;
            let l1 = edge(p[2], p[0], q) * inv_area;
            let l2 = 1.0 - l0 - l1;
            if l0 < EPS || l1 < EPS || l2 < EPS {
                continue;
            }
            let izq = l0 * iz[0] + l1 * iz[1] + l2 * iz[2];
            if izq <= 0.0 {
                continue;
            }
            let z = 1.0 / izq;
            let idx = row + i;
            if (z as f32) < out.depth[idx] {
                let (w0, w1, w2) = (l0 * iz[0] * z, l1 * iz[1] * z, l2 * iz[2] * z);
                let b1 = w0 * v[0].b[1] + w1 * v[1].b[1] + w2 * v[2].b[1];
                let b2 = w0 * v[0].b[2] + w1 * v[1].b[2] + w2 * v[2].b[2];
                out.depth[idx] = z as f32;
                out.tri[idx] = ti;
                out.bary[idx] = [b1 as f32, b2 as f32];
            }
        }
    }
}
