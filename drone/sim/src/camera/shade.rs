//! Colour shading of a rasterized frame, the hot loop of the RGB camera.
//!
//! Every face is planar, so a pixel's position in the face's own 2D frame (its marker frame's x and
//! y axes, m) is `s = s_eye + z * (a·u + b·v + c)`: one division for z and a few multiply-adds per
//! pixel, in f32, instead of a 3D point and a world-to-marker transform. Texture and markers are
//! both looked up in those plane coordinates.

use nalgebra::{Isometry3, Vector3};

use super::raster::{GBuffer, NO_FACE};
use super::{Pinhole, Scene, Surface, base_colour, marker_frame};

/// Texture lattice, cells per metre (5 cm stains and grain).
const TEXTURE_CELLS_PER_M: f32 = 20.0;
/// Keeps lattice indices positive so truncation is the floor (worlds are far smaller than this).
const TEXTURE_OFFSET_CELLS: f32 = 65_536.0;

/// A plane coordinate as an affine function of the pixel, scaled by depth.
#[derive(Debug, Clone, Copy)]
struct PlaneAxis {
    /// The coordinate of the camera centre, m.
    eye_m: f32,
    /// Change per pixel column, per metre of depth.
    per_u: f32,
    /// Change per pixel row, per metre of depth.
    per_v: f32,
    /// The remainder at pixel (0, 0), per metre of depth.
    at_origin: f32,
}

impl PlaneAxis {
    fn new(axis: &Vector3<f64>, eye: &Vector3<f64>, rot: &nalgebra::Matrix3<f64>, camera: &Pinhole) -> Self {
        // A pixel's ray is c0 (u + 0.5 - cx) / fx + c1 (v + 0.5 - cy) / fy + c2 with c the columns of
        // world_from_camera's rotation; the point is eye + ray * z.
        let (a, b, c) = (axis.dot(&rot.column(0)), axis.dot(&rot.column(1)), axis.dot(&rot.column(2)));
        Self {
            eye_m: axis.dot(eye) as f32,
            per_u: (a / camera.fx) as f32,
            per_v: (b / camera.fy) as f32,
            at_origin: (a * (0.5 - camera.cx) / camera.fx + b * (0.5 - camera.cy) / camera.fy + c) as f32,
        }
    }

    #[inline]
    fn at(&self, row: f32, u: f32, z: f32) -> f32 {
        self.eye_m + z * (self.per_u * u + row)
    }

    fn row(&self, v: f32) -> f32 {
        self.per_v * v + self.at_origin
    }
}

/// A marker in its face's plane coordinates.
#[derive(Debug, Clone)]
struct PlaneMarker {
    centre: [f32; 2],
    /// Half side of the black square, m.
    half_m: f32,
    cell_m: f32,
    id: u32,
    /// Pixels that can show it (with its margin): columns and rows, inclusive.
    screen: [std::ops::RangeInclusive<usize>; 2],
}

/// One face's look for one frame.
#[derive(Debug, Clone)]
struct FaceLook {
    lit: [f32; 3],
    /// Lighting factor (for marker ink and paper).
    shade: f32,
    s: PlaneAxis,
    t: PlaneAxis,
    /// Texture salt: neighbouring faces do not share a pattern.
    salt: u32,
    markers: Vec<PlaneMarker>,
}

fn looks(scene: &Scene, camera: &Pinhole, world_from_camera: &Isometry3<f64>) -> Vec<FaceLook> {
    let light = Vector3::new(0.3, 0.5, 1.0).normalize();
    let rot = world_from_camera.rotation.to_rotation_matrix().into_inner();
    let eye = world_from_camera.translation.vector;
    scene
        .faces
        .iter()
        .enumerate()
        .map(|(index, f)| {
            let shade = 0.45 + 0.55 * f.normal.dot(&light).max(0.0);
            let lit = base_colour(f.surface, &scene.world).map(|c| (c * shade) as f32);
            let on_face: Vec<_> = scene.markers.iter().filter(|m| m.face == index).collect();
            // The marker's own axes when there is one (every marker frame of a normal is the same),
            // else the frame a marker on this face would have.
            let frame = on_face.first().map_or_else(
                || marker_frame(f.corners[0].coords, f.normal).rotation,
                |m| m.world_from_marker.rotation,
            );
            let (x, y) = (frame * Vector3::x(), frame * Vector3::y());
            let markers = on_face
                .iter()
                .map(|m| {
                    let c = m.world_from_marker.translation.vector;
                    let cells = scene.dictionary.marker_size + 2;
                    let reach = m.side_m / 2.0 * (1.0 + 2.0 / cells as f64);
                    PlaneMarker {
                        screen: screen_box(camera, world_from_camera, &c, &(x * reach), &(y * reach)),
                        centre: [x.dot(&c) as f32, y.dot(&c) as f32],
                        half_m: (m.side_m / 2.0) as f32,
                        cell_m: (m.side_m / cells as f64) as f32,
                        id: m.id,
                    }
                })
                .collect();
            let salt = match f.surface {
                Surface::Floor => 1,
                Surface::Wall => 2,
                Surface::Box(i) => 3 + i as u32,
            };
            FaceLook {
                lit,
                shade: shade as f32,
                s: PlaneAxis::new(&x, &eye, &rot, camera),
                t: PlaneAxis::new(&y, &eye, &rot, camera),
                salt: salt.wrapping_mul(0x2545_F491),
                markers,
            }
        })
        .collect()
}

/// The pixel box holding the square `centre ± x ± y` (world), the whole image if part of it is
/// behind the camera.
fn screen_box(
    camera: &Pinhole,
    world_from_camera: &Isometry3<f64>,
    centre: &Vector3<f64>,
    x: &Vector3<f64>,
    y: &Vector3<f64>,
) -> [std::ops::RangeInclusive<usize>; 2] {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let whole = [0..=w.saturating_sub(1), 0..=h.saturating_sub(1)];
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        let p = world_from_camera.inverse_transform_point(&(centre + x * a + y * b).into());
        if p.z < 1e-3 {
            return whole;
        }
        let px = [camera.fx * p.x / p.z + camera.cx, camera.fy * p.y / p.z + camera.cy];
        for k in 0..2 {
            lo[k] = lo[k].min(px[k]);
            hi[k] = hi[k].max(px[k]);
        }
    }
    let clamp = |k: usize, limit: usize| {
        let (a, b) = ((lo[k] - 1.0).max(0.0) as usize, ((hi[k] + 1.0).max(0.0) as usize).min(limit - 1));
        a..=b
    };
    if w == 0 || h == 0 { whole } else { [clamp(0, w), clamp(1, h)] }
}

/// Grain in 0.9..1.1 from a hash of the lattice cell at plane coordinates (s, t).
#[inline]
fn grain(s: f32, t: f32, salt: u32) -> f32 {
    // `as` truncates; the offset keeps the value positive so that is the floor.
    let i = (s * TEXTURE_CELLS_PER_M + TEXTURE_OFFSET_CELLS) as u32;
    let j = (t * TEXTURE_CELLS_PER_M + TEXTURE_OFFSET_CELLS) as u32;
    let mut h = i.wrapping_mul(0x9E37_79B1) ^ j.wrapping_mul(0x85EB_CA77) ^ salt;
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    0.9 + 0.2 / 65_535.0 * (h & 0xffff) as f32
}

/// `Some(white)` where (s, t) falls inside one of the markers or its one-cell white margin.
fn marker_shade(markers: &[PlaneMarker], s: f32, t: f32, scene: &Scene) -> Option<bool> {
    let cells = scene.dictionary.marker_size + 2;
    for m in markers {
        let (x, y) = (s - m.centre[0], t - m.centre[1]);
        if x.abs() > m.half_m + m.cell_m || y.abs() > m.half_m + m.cell_m {
            continue;
        }
        if x.abs() > m.half_m || y.abs() > m.half_m {
            return Some(true);
        }
        let col = (((x + m.half_m) / m.cell_m) as usize).min(cells - 1);
        let row = (((m.half_m - y) / m.cell_m) as usize).min(cells - 1);
        return scene.dictionary.printed_cell(m.id, row, col);
    }
    None
}

/// Shades the G-buffer `g` into interleaved `rgb8`; `noise(row)` fills a row with the grey levels to
/// add (the same on the three channels, as a sensor's read noise mostly is).
///
/// Rows are taken a run of one face at a time: within a run every parameter is constant, so the
/// loops are straight arithmetic over slices that the compiler vectorizes.
pub(super) fn shade(
    scene: &Scene,
    camera: &Pinhole,
    world_from_camera: &Isometry3<f64>,
    g: &GBuffer,
    data: &mut [u8],
    mut noise: impl FnMut(&mut [f32]),
) {
    let looks = looks(scene, camera, world_from_camera);
    let w = g.width;
    let (mut noise_row, mut grain_row) = (vec![0.0f32; w], vec![0.0f32; w]);
    for (v, (faces, pixels)) in g.face.chunks_exact(w).zip(data.chunks_exact_mut(w * 3)).enumerate() {
        noise(&mut noise_row);
        let inv_z = &g.inv_z[v * w..(v + 1) * w];
        let mut start = 0;
        while start < w {
            let face = faces[start];
            let end = faces[start..].iter().position(|&f| f != face).map_or(w, |n| start + n);
            if face != NO_FACE {
                let look = &looks[face as usize];
                let run = Run { look, v: v as f32, start };
                let out = &mut pixels[start * 3..end * 3];
                run.grains(&inv_z[start..end], &mut grain_row[start..end]);
                for ((px, &k), &n) in
                    out.chunks_exact_mut(3).zip(&grain_row[start..end]).zip(&noise_row[start..end])
                {
                    for (o, c) in px.iter_mut().zip(look.lit) {
                        // `as` saturates to 0..=255 (and NaN to 0): no clamp needed.
                        *o = (c * k + n) as u8;
                    }
                }
                // Markers redrawn over the pixels that can show them.
                for m in look.markers.iter().filter(|m| m.screen[1].contains(&v)) {
                    let (a, b) = (start.max(*m.screen[0].start()), end.min(m.screen[0].end() + 1));
                    if a < b {
                        let sub = Run { look, v: v as f32, start: a };
                        sub.with_markers(scene, &inv_z[a..b], &noise_row[a..b], &mut pixels[a * 3..b * 3]);
                    }
                }
            }
            start = end;
        }
    }
}

/// A run of pixels of one face in one row.
struct Run<'a> {
    look: &'a FaceLook,
    v: f32,
    start: usize,
}

impl Run<'_> {
    fn grains(&self, inv_z: &[f32], out: &mut [f32]) {
        let (s_row, t_row) = (self.look.s.row(self.v), self.look.t.row(self.v));
        for (k, (o, &q)) in out.iter_mut().zip(inv_z).enumerate() {
            let (z, u) = (1.0 / q, (self.start + k) as f32);
            *o = grain(self.look.s.at(s_row, u, z), self.look.t.at(t_row, u, z), self.look.salt);
        }
    }

    /// Markers are drawn anti-aliased, as a real sensor integrates light over each pixel: a
    /// 3x3 grid of samples per pixel (the depth of the pixel's centre for all of them; it changes
    /// by far less than a pixel's worth across one). Without it their edges snap to pixel
    /// boundaries, half a pixel of corner error that tilts the pose of a small marker by degrees.
    fn with_markers(&self, scene: &Scene, inv_z: &[f32], noise: &[f32], out: &mut [u8]) {
        const SUB: [f32; 3] = [-1.0 / 3.0, 0.0, 1.0 / 3.0];
        let look = self.look;
        let rows: [(f32, f32); 3] = SUB.map(|dv| (look.s.row(self.v + dv), look.t.row(self.v + dv)));
        for (k, ((px, &q), &n)) in out.chunks_exact_mut(3).zip(inv_z).zip(noise).enumerate() {
            let (z, u) = (1.0 / q, (self.start + k) as f32);
            let (mut level, mut on_marker) = ([0.0f32; 3], false);
            for &(s_row, t_row) in &rows {
                for du in SUB {
                    let (s, t) = (look.s.at(s_row, u + du, z), look.t.at(t_row, u + du, z));
                    let rgb = match marker_shade(&look.markers, s, t, scene) {
                        Some(white) => {
                            on_marker = true;
                            [if white { 235.0 } else { 20.0 } * look.shade; 3]
                        }
                        None => look.lit,
                    };
                    let g = grain(s, t, look.salt);
                    for (l, c) in level.iter_mut().zip(rgb) {
                        *l += c * g / 9.0;
                    }
                }
            }
            if on_marker {
                for (o, l) in px.iter_mut().zip(level) {
                    *o = (l + n) as u8;
                }
            }
        }
    }
}
