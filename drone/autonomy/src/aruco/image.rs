//! The grey image the detector works on, and bilinear sampling with OpenCV's pixel convention
//! (pixel u's centre at coordinate u).

/// An 8-bit single-channel image, row-major, no padding.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct GrayImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// `width * height` grey levels.
    pub data: Vec<u8>,
}

/// A pixel buffer the detector cannot read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The encoding is not one of `mono8`, `rgb8`, `bgr8`, `rgba8`, `bgra8`.
    #[error("unsupported pixel encoding `{0}` (expected mono8, rgb8, bgr8, rgba8 or bgra8)")]
    Encoding(String),
    /// The buffer is shorter than the size says.
    #[error("image of {width}x{height} with row step {step} needs {need} bytes, got {got}")]
    Truncated {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
        /// Row step, bytes.
        step: usize,
        /// Bytes needed.
        need: usize,
        /// Bytes given.
        got: usize,
    },
}

impl GrayImage {
    /// A constant image.
    pub fn filled(width: usize, height: usize, level: u8) -> Self {
        Self { width, height, data: vec![level; width * height] }
    }

    /// Converts a ROS-style pixel buffer (`encoding`, row `step` in bytes) to grey with OpenCV's
    /// weights (0.299 R + 0.587 G + 0.114 B, in fixed point).
    pub fn from_encoded(
        encoding: &str,
        width: usize,
        height: usize,
        step: usize,
        data: &[u8],
    ) -> Result<Self, ImageError> {
        // Channel count and the offsets of R, G, B within a pixel.
        let (channels, rgb) = match encoding {
            "mono8" | "8UC1" => (1, [0, 0, 0]),
            "rgb8" => (3, [0, 1, 2]),
            "bgr8" => (3, [2, 1, 0]),
            "rgba8" => (4, [0, 1, 2]),
            "bgra8" => (4, [2, 1, 0]),
            other => return Err(ImageError::Encoding(other.into())),
        };
        let row_bytes = width.saturating_mul(channels);
        let need = if height == 0 { 0 } else { step.saturating_mul(height - 1).saturating_add(row_bytes) };
        if step < row_bytes || data.len() < need {
            return Err(ImageError::Truncated { width, height, step, need, got: data.len() });
        }
        let mut out = Vec::with_capacity(width * height);
        for row in (0..height).map(|y| &data[y * step..y * step + row_bytes]) {
            if channels == 1 {
                out.extend_from_slice(row);
            } else {
                out.extend(row.chunks_exact(channels).map(|p| {
                    let [r, g, b] = rgb.map(|i| u32::from(p[i]));
                    // 2^14-scaled weights, rounded: 4899 + 9617 + 1868 = 16384.
                    ((r * 4899 + g * 9617 + b * 1868 + 8192) >> 14) as u8
                }));
            }
        }
        Ok(Self { width, height, data: out })
    }

    /// The level at integer pixel (`x`, `y`), clamped to the image.
    #[inline]
    pub fn at_clamped(&self, x: isize, y: isize) -> u8 {
        let x = x.clamp(0, self.width as isize - 1) as usize;
        let y = y.clamp(0, self.height as isize - 1) as usize;
        self.data[y * self.width + x]
    }

    /// Bilinear sample at (`x`, `y`) (pixel centres at integers), clamped at the borders; `0.0`
    /// for an empty image.
    #[inline]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        if self.data.is_empty() || !x.is_finite() || !y.is_finite() {
            return 0.0;
        }
        // Inside the image, truncation is the floor (and cheaper: without SSE4.1 `floor` is a call).
        let (tx, ty) = (x as isize, y as isize);
        let inside =
            x >= 0.0 && y >= 0.0 && (tx as usize) + 1 < self.width && (ty as usize) + 1 < self.height;
        let ((ax, ay), [a, b, c, d]) = if inside {
            let i = ty as usize * self.width + tx as usize;
            let below = i + self.width;
            (
                (x - tx as f32, y - ty as f32),
                [self.data[i], self.data[i + 1], self.data[below], self.data[below + 1]],
            )
        } else {
            let (fx, fy) = (x.floor(), y.floor());
            let (x0, y0) = (fx as isize, fy as isize);
            (
                (x - fx, y - fy),
                [
                    self.at_clamped(x0, y0),
                    self.at_clamped(x0 + 1, y0),
                    self.at_clamped(x0, y0 + 1),
                    self.at_clamped(x0 + 1, y0 + 1),
                ],
            )
        };
        let top = f32::from(a) + ax * (f32::from(b) - f32::from(a));
        let bottom = f32::from(c) + ax * (f32::from(d) - f32::from(c));
        top + ay * (bottom - top)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_conversion_uses_opencv_weights_and_checks_sizes() {
        let rgb = [255, 0, 0, 0, 255, 0, 0, 0, 255, 9, 9, 9];
        let g = GrayImage::from_encoded("rgb8", 2, 2, 6, &rgb).unwrap();
        assert_eq!(g.data, [76, 150, 29, 9]);
        let bgr = GrayImage::from_encoded("bgr8", 2, 2, 6, &rgb).unwrap();
        assert_eq!(bgr.data, [29, 150, 76, 9]);
        assert!(matches!(
            GrayImage::from_encoded("rgb8", 2, 2, 6, &rgb[..11]),
            Err(ImageError::Truncated { .. })
        ));
        assert!(matches!(GrayImage::from_encoded("16UC1", 1, 1, 2, &[0, 0]), Err(ImageError::Encoding(_))));
        assert_eq!(GrayImage::from_encoded("mono8", 0, 0, 0, &[]).unwrap().data, Vec::<u8>::new());
    }

    #[test]
    fn bilinear_sampling_puts_pixel_centres_at_integers() {
        let g = GrayImage { width: 2, height: 2, data: vec![0, 100, 100, 200] };
        assert!((g.sample(0.0, 0.0) - 0.0).abs() < 1e-4);
        assert!((g.sample(0.5, 0.5) - 100.0).abs() < 1e-4);
        assert!((g.sample(1.0, 0.0) - 100.0).abs() < 1e-4);
        assert!((g.sample(-3.0, 9.0) - 100.0).abs() < 1e-4, "clamped");
        assert_eq!(GrayImage::default().sample(0.0, 0.0), 0.0);
        assert_eq!(g.sample(f32::NAN, 0.0), 0.0);
    }
}
