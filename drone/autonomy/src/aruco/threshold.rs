//! Adaptive thresholding (OpenCV's `ADAPTIVE_THRESH_MEAN_C`, `THRESH_BINARY_INV`): a pixel is
//! foreground when it is darker than the mean of its window by more than a constant. One integral
//! image serves every window size.

use super::image::GrayImage;

/// Summed-area table: `sum[(y * (w + 1)) + x]` is the sum of the pixels above and left of (x, y).
#[derive(Debug, Clone, Default)]
pub struct Integral {
    width: usize,
    height: usize,
    sum: Vec<u32>,
}

/// A window's sum from its table corners (below-right, below-left, above-right, above-left).
#[inline]
fn window_sum(b1: u32, b0: u32, t1: u32, t0: u32) -> u32 {
    b1.wrapping_sub(b0).wrapping_sub(t1).wrapping_add(t0)
}

/// 1 when `pixel` is at or below its window's mean less `offset`, exactly, in integers:
/// (p + offset) * area <= total.
#[inline]
fn dark(pixel: u8, offset: u32, area: u32, total: u32) -> u8 {
    u8::from(u64::from(u32::from(pixel) + offset) * u64::from(area) <= u64::from(total))
}

impl Integral {
    /// Builds the table for `image` in place, keeping the memory for the next frame of its size
    /// (window sums are exact: the table wraps in u32, and so do their differences).
    pub fn rebuild(&mut self, image: &GrayImage) {
        let (w, h) = (image.width, image.height);
        if (self.width, self.height) != (w, h) || self.sum.len() != (w + 1) * (h + 1) {
            // The zero first row and column are never written again.
            *self = Self { width: w, height: h, sum: vec![0u32; (w + 1) * (h + 1)] };
        }
        let sum = &mut self.sum;
        for y in 0..h {
            let mut row = 0u32;
            let (above, here) = sum.split_at_mut((y + 1) * (w + 1));
            let above = &above[y * (w + 1) + 1..][..w];
            // One pass: the running row sum is the only serial chain.
            for ((h, &a), &p) in here[1..=w].iter_mut().zip(above).zip(&image.data[y * w..(y + 1) * w]) {
                row = row.wrapping_add(u32::from(p));
                *h = row.wrapping_add(a);
            }
        }
    }

    /// Writes the inverted binary image for a `window` x `window` mean (odd, at least 3) minus
    /// `offset` into `out`, 1 where dark, at `out[(y + 1) * (w + 2) + x + 1]`, leaving the one-pixel
    /// frame untouched. Windows are clipped at the image borders.
    pub fn threshold_into(&self, image: &GrayImage, window: usize, offset: u8, out: &mut [u8]) {
        let (w, h) = (self.width, self.height);
        let stride = w + 2;
        let r = window / 2;
        let bounds: Vec<(usize, usize)> = (0..w).map(|x| (x.saturating_sub(r), (x + r + 1).min(w))).collect();
        let offset = u32::from(offset);
        for y in 0..h {
            let (y0, y1) = (y.saturating_sub(r), (y + r + 1).min(h));
            let top = &self.sum[y0 * (w + 1)..(y0 + 1) * (w + 1)];
            let bottom = &self.sum[y1 * (w + 1)..(y1 + 1) * (w + 1)];
            let rows = (y1 - y0) as u32;
            let pixels = &image.data[y * w..(y + 1) * w];
            let line = &mut out[(y + 1) * stride + 1..(y + 1) * stride + 1 + w];
            let inner_from = r.min(w);
            let inner_to = w.saturating_sub(r).max(inner_from);
            for x in (0..inner_from).chain(inner_to..w) {
                let (x0, x1) = bounds[x];
                let total = window_sum(bottom[x1], bottom[x0], top[x1], top[x0]);
                line[x] = dark(pixels[x], offset, rows * (x1 - x0) as u32, total);
            }
            // Away from the sides every window is whole: one area, shifted slices, vectorizable.
            if inner_to > inner_from {
                let n = inner_to - inner_from;
                let (b1, b0) = (&bottom[inner_from + r + 1..][..n], &bottom[inner_from - r..][..n]);
                let (t1, t0) = (&top[inner_from + r + 1..][..n], &top[inner_from - r..][..n]);
                let px = &pixels[inner_from..inner_to];
                let line = &mut line[inner_from..inner_to];
                let area = rows * (2 * r + 1) as u32;
                // In f32 when exact (every value an integer below 2^24), because SSE2 multiplies
                // and compares four f32 lanes where it has no 32-bit integer multiply or unsigned
                // compare; in u64 for windows too large for that.
                if u64::from(area) * 510 < 1 << 24 {
                    let (area, offset) = (area as f32, offset as f32);
                    for (i, o) in line.iter_mut().enumerate() {
                        let total = window_sum(b1[i], b0[i], t1[i], t0[i]) as i32 as f32;
                        *o = u8::from((f32::from(px[i]) + offset) * area <= total);
                    }
                } else {
                    for (i, o) in line.iter_mut().enumerate() {
                        *o = dark(px[i], offset, area, window_sum(b1[i], b0[i], t1[i], t0[i]));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn integral(image: &GrayImage) -> Integral {
        let mut integral = Integral::default();
        integral.rebuild(image);
        integral
    }

    #[test]
    fn dark_pixels_in_bright_surroundings_are_foreground() {
        let mut image = GrayImage::filled(9, 7, 200);
        image.data[3 * 9 + 4] = 20;
        image.data[0] = 195; // darker than its window's mean (197.5) by less than the offset
        let integral = integral(&image);
        let mut out = vec![9u8; 11 * 9];
        integral.threshold_into(&image, 3, 7, &mut out);
        let fg: Vec<(usize, usize)> = (0..7)
            .flat_map(|y| (0..9).map(move |x| (x, y)))
            .filter(|&(x, y)| out[(y + 1) * 11 + x + 1] == 1)
            .collect();
        assert_eq!(fg, [(4, 3)]);
        assert_eq!(out[0], 9, "the frame is left alone");
        assert_eq!(integral.sum.last().copied(), Some(image.data.iter().map(|&p| u32::from(p)).sum()));
    }

    /// The mean of each window clipped to the image, pixel by pixel.
    fn naive(image: &GrayImage, window: usize, offset: u8) -> Vec<u8> {
        let (w, h, r) = (image.width, image.height, window / 2);
        let mut out = vec![0u8; (w + 2) * (h + 2)];
        for y in 0..h {
            for x in 0..w {
                let (ys, xs) =
                    (y.saturating_sub(r)..(y + r + 1).min(h), x.saturating_sub(r)..(x + r + 1).min(w));
                let area = (ys.len() * xs.len()) as u64;
                let total: u64 =
                    ys.flat_map(|yy| xs.clone().map(move |xx| u64::from(image.data[yy * w + xx]))).sum();
                out[(y + 1) * (w + 2) + x + 1] =
                    u8::from((u64::from(image.data[y * w + x]) + u64::from(offset)) * area <= total);
            }
        }
        out
    }

    #[test]
    fn every_window_size_matches_the_plain_definition() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (w, h) = (211, 197);
        let mut image = GrayImage::filled(w, h, 0);
        image.data.iter_mut().for_each(|p| *p = rng.random());
        let integral = integral(&image);
        // 183 px windows are too large for the f32 path; 255 offsets the largest sums.
        for (window, offset) in [(3, 7), (7, 7), (23, 7), (23, 255), (183, 7), (183, 255)] {
            let mut out = vec![0u8; (w + 2) * (h + 2)];
            integral.threshold_into(&image, window, offset, &mut out);
            assert!(out == naive(&image, window, offset), "window {window}, offset {offset}");
        }
    }

    #[test]
    fn constant_images_have_no_foreground() {
        for level in [0, 128, 255] {
            let image = GrayImage::filled(5, 4, level);
            let mut out = vec![0u8; 7 * 6];
            integral(&image).threshold_into(&image, 13, 7, &mut out);
            assert!(out.iter().all(|&v| v == 0));
        }
    }
}
