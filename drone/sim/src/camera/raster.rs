//! A z-buffer rasterizer for the scene's planar faces: each face is clipped against the near plane,
//! projected, split into triangles and filled row span by row span, so the cost follows the pixels
//! covered rather than the pixels times the boxes. The result is a G-buffer (depth along the optical
//! axis and which face) that the colour and depth cameras shade.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{Pinhole, Surface};

/// Nearest depth drawn, m (closer geometry is clipped away, like a real camera's minimum focus).
const Z_NEAR_M: f64 = 0.02;

/// A planar convex face of the scene, wound either way, with its outward (visible-side) normal.
#[derive(Debug, Clone)]
pub(crate) struct Face {
    pub corners: Vec<Point3<f64>>,
    pub normal: Vector3<f64>,
    pub surface: Surface,
}

/// Per pixel: inverse depth along the optical axis (1/m, 0 where nothing was drawn; nearer is
/// larger, and it is linear across the screen, so the fill compares it without dividing) and the
/// face.
#[derive(Debug, Clone)]
pub(crate) struct GBuffer {
    pub width: usize,
    pub inv_z: Vec<f32>,
    pub face: Vec<u32>,
}

impl GBuffer {
    /// Depth at pixel `i`, m.
    pub fn z(&self, i: usize) -> f64 {
        1.0 / f64::from(self.inv_z[i])
    }
}

/// No face drawn at a pixel.
pub(crate) const NO_FACE: u32 = u32::MAX;

fn clip_near(poly: &[Point3<f64>]) -> Vec<Point3<f64>> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let (ia, ib) = (a.z >= Z_NEAR_M, b.z >= Z_NEAR_M);
        if ia {
            out.push(a);
        }
        if ia != ib {
            let t = (Z_NEAR_M - a.z) / (b.z - a.z);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// Draws `faces` seen through `camera` from `camera_from_world`.
pub(crate) fn rasterize(faces: &[Face], camera: &Pinhole, camera_from_world: &Isometry3<f64>) -> GBuffer {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut g = GBuffer { width: w, inv_z: vec![0.0; w * h], face: vec![NO_FACE; w * h] };
    for (index, face) in faces.iter().enumerate() {
        let corners: Vec<Point3<f64>> = face.corners.iter().map(|c| camera_from_world * c).collect();
        // Back faces: the visible side must face the camera.
        let normal = camera_from_world.rotation * face.normal;
        if normal.dot(&corners[0].coords) >= 0.0 {
            continue;
        }
        let poly = clip_near(&corners);
        if poly.len() < 3 {
            continue;
        }
        // Screen position and 1/z of every vertex: 1/z is linear across the screen.
        let screen: Vec<(f64, f64, f64)> = poly
            .iter()
            .map(|p| (camera.fx * p.x / p.z + camera.cx, camera.fy * p.y / p.z + camera.cy, 1.0 / p.z))
            .collect();
        for k in 1..screen.len() - 1 {
            fill(&mut g, h, [screen[0], screen[k], screen[k + 1]], index as u32);
        }
    }
    g
}

/// Fills one triangle, row span by row span, keeping the nearest depth.
fn fill(g: &mut GBuffer, h: usize, tri: [(f64, f64, f64); 3], face: u32) {
    let [(x0, y0, q0), (x1, y1, q1), (x2, y2, q2)] = tri;
    let area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
    if area.abs() < 1e-12 {
        return;
    }
    let w = g.width;
    let y_min = y0.min(y1).min(y2).floor().max(0.0) as usize;
    let y_max = (y0.max(y1).max(y2).ceil() as usize).min(h);
    // Edge functions e_i(x, y) = a_i x + b_i y + c_i, positive inside for either winding once
    // multiplied by the sign of the area.
    let s = area.signum();
    let edge = |(xa, ya): (f64, f64), (xb, yb): (f64, f64)| {
        let a = (ya - yb) * s;
        let b = (xb - xa) * s;
        (a, b, -(a * xa + b * ya))
    };
    let edges = [edge((x1, y1), (x2, y2)), edge((x2, y2), (x0, y0)), edge((x0, y0), (x1, y1))];
    let inv_area = 1.0 / area.abs();
    for py in y_min..y_max {
        let yc = py as f64 + 0.5;
        // The span where all three edges are non-negative.
        let (mut lo, mut hi) = (0.0f64, w as f64);
        let mut empty = false;
        for &(a, b, c) in &edges {
            let rest = b * yc + c;
            if a.abs() < 1e-12 {
                if rest < 0.0 {
                    empty = true;
                }
                continue;
            }
            let x = -rest / a;
            if a > 0.0 { lo = lo.max(x) } else { hi = hi.min(x) }
        }
        if empty || lo >= hi {
            continue;
        }
        // Pixel centres x + 0.5 inside [lo, hi].
        let first = (lo - 0.5).ceil().max(0.0) as usize;
        let last = ((hi - 0.5).floor() as isize).min(w as isize - 1);
        if last < first as isize {
            continue;
        }
        // 1/z at the span's first pixel centre, then stepped: it is linear in x.
        let xc = first as f64 + 0.5;
        let l0 = (edges[0].0 * xc + edges[0].1 * yc + edges[0].2) * inv_area;
        let l1 = (edges[1].0 * xc + edges[1].1 * yc + edges[1].2) * inv_area;
        let mut q = l0 * q0 + l1 * q1 + (1.0 - l0 - l1) * q2;
        let dq = (edges[0].0 * (q0 - q2) + edges[1].0 * (q1 - q2)) * inv_area;
        let row = py * w;
        for px in first..=last as usize {
            let qf = q as f32;
            let i = row + px;
            if qf > g.inv_z[i] {
                g.inv_z[i] = qf;
                g.face[i] = face;
            }
            q += dq;
        }
    }
}
