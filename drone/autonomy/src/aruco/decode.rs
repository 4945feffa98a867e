//! Reading a candidate's cells and matching them against a dictionary: perspective removal by
//! sampling each cell's interior through the square-to-quad homography, Otsu's threshold over the
//! samples, the black-border check, and the Hamming match in the four rotations.

use super::dictionary::Dictionary;
use super::homography::SquareToQuad;
use super::image::GrayImage;
use super::quad::Quad;

/// Samples per cell side (a 3x3 grid in the cell's inner half, clear of blur from its neighbours).
const SAMPLES_PER_CELL: usize = 3;
const SAMPLE_SPAN: f64 = 0.5;
/// Cells per side with the border of the largest dictionaries (8x8 data).
const MAX_SIDE: usize = 10;

/// The cells of a candidate, border included: `(n + 2)²` mean levels, row-major from corner 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Cells {
    /// Cells per side, border included.
    pub side: usize,
    /// Mean level of each cell.
    pub means: Vec<f32>,
    /// Midpoint between the dark and bright classes Otsu's method splits the samples into.
    pub threshold: f32,
    /// Mean of the bright samples minus mean of the dark ones.
    pub contrast: f32,
}

/// Decoding settings (OpenCV's names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodeParams {
    /// Below this standard deviation of the samples the candidate is uniform, not a marker.
    pub min_otsu_std_dev: f32,
    /// Border cells allowed to be white, as a fraction of the data cells.
    pub max_erroneous_bits_in_border_rate: f32,
    /// Fraction of the dictionary's correction capacity used.
    pub error_correction_rate: f32,
    /// A bit is only corrected when its cell is this close to the threshold, as a fraction of the
    /// contrast: a decoy with a clearly different bit is not a marker with a flipped one.
    pub max_corrected_bit_confidence: f32,
}

/// A decoded candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decoded {
    /// Marker id.
    pub id: u32,
    /// Bits corrected.
    pub hamming: u32,
    /// How many more bits the read code is from any other id than from this one (in any
    /// rotation): an exact read of a dictionary whose ids are `d` bits apart has at least `d`.
    pub margin_bits: u32,
    /// Quarter turns: the marker's top-left corner is the candidate's corner `rotation`.
    pub rotation: usize,
}

/// Otsu's threshold of a 256-bin histogram: the level maximizing the between-class variance.
fn otsu(histogram: &[u32; 256]) -> f32 {
    let total: f64 = histogram.iter().map(|&c| f64::from(c)).sum();
    let weighted: f64 = histogram.iter().enumerate().map(|(i, &c)| i as f64 * f64::from(c)).sum();
    let (mut below, mut below_sum, mut best, mut best_level) = (0.0, 0.0, -1.0, 0usize);
    for (level, &count) in histogram.iter().enumerate() {
        below += f64::from(count);
        below_sum += level as f64 * f64::from(count);
        let above = total - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let diff = below_sum / below - (weighted - below_sum) / above;
        let between = below * above * diff * diff;
        if between > best {
            best = between;
            best_level = level;
        }
    }
    best_level as f32 + 0.5
}

fn std_dev(values: &[f32]) -> f32 {
    let n = values.len().max(1) as f32;
    let mean = values.iter().sum::<f32>() / n;
    (values.iter().map(|s| (s - mean).powi(2)).sum::<f32>() / n).sqrt()
}

/// Samples the `side` x `side` cells of `quad`; `None` if the quad is degenerate or uniform.
pub fn sample_cells(image: &GrayImage, quad: &Quad, side: usize, min_std_dev: f32) -> Option<Cells> {
    let corners = quad.map(|p| [f64::from(p[0]), f64::from(p[1])]);
    let map = SquareToQuad::new(&corners)?;
    // Most candidates are plain rectangles of the scene: one sample per cell centre finds them
    // uniform before the full reading.
    let mut centres = [0.0f32; MAX_SIDE * MAX_SIDE];
    let side = side.min(MAX_SIDE);
    for (i, c) in centres.iter_mut().take(side * side).enumerate() {
        let [x, y] =
            map.map(((i % side) as f64 + 0.5) / side as f64, ((i / side) as f64 + 0.5) / side as f64);
        *c = image.sample(x as f32, y as f32);
    }
    if std_dev(&centres[..side * side]) < min_std_dev {
        return None;
    }
    let mut samples = Vec::with_capacity(side * side * SAMPLES_PER_CELL * SAMPLES_PER_CELL);
    let step = SAMPLE_SPAN / SAMPLES_PER_CELL as f64;
    let first = 0.5 - SAMPLE_SPAN / 2.0 + step / 2.0;
    for r in 0..side {
        for c in 0..side {
            for i in 0..SAMPLES_PER_CELL {
                for j in 0..SAMPLES_PER_CELL {
                    let u = (c as f64 + first + j as f64 * step) / side as f64;
                    let v = (r as f64 + first + i as f64 * step) / side as f64;
                    let [x, y] = map.map(u, v);
                    samples.push(image.sample(x as f32, y as f32));
                }
            }
        }
    }
    if std_dev(&samples) < min_std_dev {
        return None;
    }
    let mut histogram = [0u32; 256];
    for &s in &samples {
        histogram[s.clamp(0.0, 255.0) as usize] += 1;
    }
    let split = otsu(&histogram);
    let (mut dark, mut dark_n, mut bright, mut bright_n) = (0.0, 0.0, 0.0, 0.0);
    for &s in &samples {
        if s > split {
            bright += s;
            bright_n += 1.0;
        } else {
            dark += s;
            dark_n += 1.0;
        }
    }
    let (bright, dark) = (bright / f32::max(bright_n, 1.0), dark / f32::max(dark_n, 1.0));
    let contrast = bright - dark;
    // Any level between two well separated clusters splits them alike; the midpoint between the
    // classes' means is the one farthest from both, so noise flips the fewest cells.
    let threshold = f32::midpoint(bright, dark);
    let per_cell = SAMPLES_PER_CELL * SAMPLES_PER_CELL;
    let means = samples.chunks_exact(per_cell).map(|c| c.iter().sum::<f32>() / per_cell as f32).collect();
    Some(Cells { side, means, threshold, contrast })
}

impl Cells {
    fn white(&self, r: usize, c: usize) -> bool {
        self.means[r * self.side + c] > self.threshold
    }

    /// How sure the cell's colour is: distance from the threshold over half the contrast.
    fn confidence(&self, r: usize, c: usize) -> f32 {
        (self.means[r * self.side + c] - self.threshold).abs() / (self.contrast / 2.0).max(1.0)
    }

    /// White cells in the border ring.
    pub fn border_errors(&self) -> u32 {
        let s = self.side;
        let ring = |r: usize, c: usize| r == 0 || c == 0 || r == s - 1 || c == s - 1;
        (0..s * s).filter(|&i| ring(i / s, i % s) && self.white(i / s, i % s)).count() as u32
    }

    /// Data cell (`r`, `c`) of the candidate turned by `rotation` quarter turns, i.e. read with
    /// corner `rotation` as the top-left.
    fn rotated(&self, rotation: usize, r: usize, c: usize) -> (usize, usize) {
        let n = self.side - 2;
        let (mut r, mut c) = (r, c);
        for _ in 0..rotation {
            // Starting one corner later turns the grid: new (r, c) reads old (c, n - 1 - r).
            (r, c) = (c, n - 1 - r);
        }
        (r + 1, c + 1)
    }

    /// The data bits read with corner `rotation` as the top-left, in the dictionary's layout.
    fn code(&self, rotation: usize) -> u64 {
        let n = self.side - 2;
        let mut code = 0u64;
        for r in 0..n {
            for c in 0..n {
                let (rr, cc) = self.rotated(rotation, r, c);
                code = code << 1 | u64::from(self.white(rr, cc));
            }
        }
        code
    }

    /// Matches the cells against `dictionary`: the id, the bits corrected and the rotation.
    pub fn identify(&self, dictionary: &Dictionary, params: &DecodeParams) -> Option<Decoded> {
        let n = dictionary.marker_size;
        if self.side != n + 2 {
            return None;
        }
        let max_border = ((n * n) as f32 * params.max_erroneous_bits_in_border_rate) as u32;
        if self.border_errors() > max_border {
            return None;
        }
        let allowed = (dictionary.max_correction_bits as f32 * params.error_correction_rate) as u32;
        let codes: [u64; 4] = std::array::from_fn(|k| self.code(k));
        let (mut best, mut best_id, mut best_rotation) = (u32::MAX, 0u32, 0usize);
        // The nearest id other than the best one.
        let mut runner_up = u32::MAX;
        for id in 0..dictionary.len() as u32 {
            let Some(marker) = dictionary.code(id) else { continue };
            let nearest = codes.iter().enumerate().map(|(k, code)| ((code ^ marker).count_ones(), k)).min();
            let Some((d, k)) = nearest else { continue };
            if d < best {
                runner_up = best;
                (best, best_id, best_rotation) = (d, id, k);
            } else {
                runner_up = runner_up.min(d);
            }
        }
        if best > allowed {
            return None;
        }
        if best > 0 {
            // Every corrected bit must be one the image was unsure of.
            let wrong = codes[best_rotation] ^ dictionary.code(best_id)?;
            for bit in 0..n * n {
                if wrong >> (n * n - 1 - bit) & 1 == 1 {
                    let (rr, cc) = self.rotated(best_rotation, bit / n, bit % n);
                    if self.confidence(rr, cc) > params.max_corrected_bit_confidence {
                        return None;
                    }
                }
            }
        }
        let margin_bits = runner_up.saturating_sub(best).min((n * n) as u32);
        Some(Decoded { id: best_id, hamming: best, margin_bits, rotation: best_rotation })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn otsu_splits_two_levels() {
        let mut h = [0u32; 256];
        h[20] = 50;
        h[200] = 30;
        let t = otsu(&h);
        assert!(t > 20.0 && t < 200.0, "{t}");
        assert_eq!(otsu(&[0; 256]), 0.5);
    }
}
