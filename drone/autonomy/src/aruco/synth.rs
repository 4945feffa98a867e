//! Rendering markers into grey images with known truth, for the detector's tests and benchmark:
//! every sub-pixel sample is a ray through the full camera model (distortion included) meeting the
//! marker's plane, so edges are anti-aliased and corners exact to the supersampling.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::dictionary::Dictionary;
use super::image::GrayImage;
use super::pose::model_corners;
use crate::camera::CameraModel;

/// A marker placed in front of the camera.
#[derive(Debug, Clone)]
pub struct Placed<'a> {
    /// Its dictionary.
    pub dictionary: &'a Dictionary,
    /// Its id; `None` draws random data cells (a decoy that is no marker of the dictionary, when
    /// checked by the caller).
    pub id: Option<u32>,
    /// Random cells for a decoy, row-major (ignored for a real id).
    pub decoy_bits: u64,
    /// Marker frame in the camera's optical frame.
    pub camera_from_marker: Isometry3<f64>,
    /// Side of the black square, m.
    pub side_m: f64,
    /// White margin around it, in cells.
    pub margin_cells: f64,
    /// Grey level of black ink and of white paper.
    pub levels: [u8; 2],
}

impl Placed<'_> {
    /// The true corners TL, TR, BR, BL in the image.
    pub fn corners(&self, camera: &CameraModel) -> Option<[[f64; 2]; 4]> {
        let c = model_corners(self.side_m).map(|m| camera.project(&(self.camera_from_marker * m)));
        Some([c[0]?, c[1]?, c[2]?, c[3]?])
    }

    /// The printed level at marker-plane point (`x`, `y`), m, or `None` off the paper.
    fn level(&self, x: f64, y: f64) -> Option<u8> {
        let n = self.dictionary.marker_size;
        let cell = self.side_m / (n + 2) as f64;
        let (col, row) = ((x + self.side_m / 2.0) / cell, (self.side_m / 2.0 - y) / cell);
        let outer = n as f64 + 2.0 + self.margin_cells;
        if col < -self.margin_cells || row < -self.margin_cells || col >= outer || row >= outer {
            return None;
        }
        if col < 0.0 || row < 0.0 || col >= (n + 2) as f64 || row >= (n + 2) as f64 {
            return Some(self.levels[1]);
        }
        let (r, c) = (row as usize, col as usize);
        let white = if r == 0 || c == 0 || r == n + 1 || c == n + 1 {
            false
        } else if let Some(id) = self.id {
            self.dictionary.cell(id, r - 1, c - 1).unwrap_or(false)
        } else {
            self.decoy_bits >> (n * n - 1 - ((r - 1) * n + c - 1)) & 1 == 1
        };
        Some(self.levels[usize::from(white)])
    }
}

/// Draws `marker` over `image` with `supersample`² samples per pixel.
pub fn draw(image: &mut GrayImage, camera: &CameraModel, marker: &Placed<'_>, supersample: usize) {
    let s = supersample.max(1);
    let outer =
        marker.side_m / 2.0 * (1.0 + 2.0 * marker.margin_cells / (marker.dictionary.marker_size + 2) as f64);
    let paper = [
        Point3::new(-outer, outer, 0.0),
        Point3::new(outer, outer, 0.0),
        Point3::new(outer, -outer, 0.0),
        Point3::new(-outer, -outer, 0.0),
    ];
    let Some(px) =
        paper.iter().map(|p| camera.project(&(marker.camera_from_marker * p))).collect::<Option<Vec<_>>>()
    else {
        return;
    };
    // The projected paper's box, widened for the curvature distortion gives straight edges.
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &px {
        (x0, y0, x1, y1) = (x0.min(p[0]), y0.min(p[1]), x1.max(p[0]), y1.max(p[1]));
    }
    let pad = 0.05 * (x1 - x0).max(y1 - y0) + 2.0;
    let clampx = |v: f64| v.clamp(0.0, image.width as f64 - 1.0) as usize;
    let clampy = |v: f64| v.clamp(0.0, image.height as f64 - 1.0) as usize;
    let (x0, x1, y0, y1) = (clampx(x0 - pad), clampx(x1 + pad), clampy(y0 - pad), clampy(y1 + pad));
    let inverse = marker.camera_from_marker.inverse();
    let normal = marker.camera_from_marker.rotation * Vector3::z();
    let origin = marker.camera_from_marker.translation.vector;
    let plane_d = normal.dot(&origin);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (mut sum, mut hits) = (0u32, 0u32);
            for i in 0..s {
                for j in 0..s {
                    let u = x as f64 - 0.5 + (j as f64 + 0.5) / s as f64;
                    let v = y as f64 - 0.5 + (i as f64 + 0.5) / s as f64;
                    let [nx, ny] = camera.undistort([u, v]);
                    let ray = Vector3::new(nx, ny, 1.0);
                    let along = normal.dot(&ray);
                    if along.abs() < 1e-12 {
                        continue;
                    }
                    let depth = plane_d / along;
                    if depth <= 0.0 {
                        continue;
                    }
                    let m = inverse * Point3::from(ray * depth);
                    if let Some(level) = marker.level(m.x, m.y) {
                        sum += u32::from(level);
                        hits += 1;
                    }
                }
            }
            if hits > 0 {
                let total = (s * s) as u32;
                let i = y * image.width + x;
                let mixed = sum + u32::from(image.data[i]) * (total - hits);
                image.data[i] = ((mixed + total / 2) / total) as u8;
            }
        }
    }
}

/// A cluttered background: a base level, gradient and random grey rectangles.
pub fn clutter(width: usize, height: usize, rng: &mut ChaCha8Rng, rectangles: usize) -> GrayImage {
    let base = rng.random_range(60.0..200.0);
    let (gx, gy) = (rng.random_range(-0.15..0.15), rng.random_range(-0.15..0.15));
    let mut image = GrayImage::filled(width, height, 0);
    for y in 0..height {
        for x in 0..width {
            image.data[y * width + x] = (base + gx * x as f64 + gy * y as f64).clamp(0.0, 255.0) as u8;
        }
    }
    for _ in 0..rectangles {
        let (w, h) = (rng.random_range(4..width / 3), rng.random_range(4..height / 3));
        let (x, y) = (rng.random_range(0..width - w), rng.random_range(0..height - h));
        let level = rng.random_range(0..=255u8);
        for row in image.data.chunks_exact_mut(width).skip(y).take(h) {
            row[x..x + w].fill(level);
        }
    }
    image
}

/// Gaussian blur of standard deviation `sigma_px` (separable, kernel to 3 sigma, clamped edges).
pub fn blur(image: &mut GrayImage, sigma_px: f64) {
    if sigma_px <= 0.0 || image.data.is_empty() {
        return;
    }
    let r = (3.0 * sigma_px).ceil() as isize;
    let kernel: Vec<f64> = (-r..=r).map(|k| (-(k * k) as f64 / (2.0 * sigma_px * sigma_px)).exp()).collect();
    let total: f64 = kernel.iter().sum();
    let (w, h) = (image.width as isize, image.height as isize);
    let pass = |src: &GrayImage, horizontal: bool| -> Vec<u8> {
        let mut out = vec![0u8; src.data.len()];
        for y in 0..h {
            for x in 0..w {
                let acc: f64 = (-r..=r)
                    .zip(&kernel)
                    .map(|(k, wk)| {
                        let (sx, sy) = if horizontal { (x + k, y) } else { (x, y + k) };
                        wk * f64::from(src.at_clamped(sx, sy))
                    })
                    .sum();
                out[(y * w + x) as usize] = (acc / total).round().clamp(0.0, 255.0) as u8;
            }
        }
        out
    };
    image.data = pass(image, true);
    image.data = pass(image, false);
}

/// Adds Gaussian noise of standard deviation `sigma` grey levels.
pub fn add_noise(image: &mut GrayImage, sigma: f64, rng: &mut ChaCha8Rng) {
    if sigma <= 0.0 {
        return;
    }
    for p in &mut image.data {
        // Box-Muller.
        let (u1, u2): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random());
        let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        *p = (f64::from(*p) + sigma * g).round().clamp(0.0, 255.0) as u8;
    }
}

/// Scales every level by `gain` (low light).
pub fn scale(image: &mut GrayImage, gain: f64) {
    for p in &mut image.data {
        *p = (f64::from(*p) * gain).round().clamp(0.0, 255.0) as u8;
    }
}
