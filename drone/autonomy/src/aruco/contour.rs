//! Border following (Suzuki and Abe, 1985, as OpenCV's `findContours`) on a binary image held in a
//! padded label buffer. Every border is traced so the labels stay consistent, but only outer
//! borders (the outline of each dark region, at any nesting depth) are returned: a marker's black
//! frame is such a region.

/// Neighbour directions, counter-clockwise on screen from east: E, NE, N, NW, W, SW, S, SE.
const DIRECTIONS: [(i32, i32); 8] = [(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)];

/// Label of a foreground pixel a border passed through whose east neighbour is background
/// (Suzuki and Abe's negative labels).
const VISITED_EAST_BACKGROUND: u8 = 3;
/// Label of any other foreground pixel a border passed through (their positive labels).
const VISITED: u8 = 2;

/// Bytes per word in the run search.
const WORD: usize = 8;
const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
const HIGH: u64 = 0x8080_8080_8080_8080;

/// The high bit of every non-zero byte of `w`.
#[inline]
fn nonzero_bytes(w: u64) -> u64 {
    (((w & LOW7) + LOW7) | w) & HIGH
}

/// The first index whose label is non-zero (`nonzero`) or zero, eight labels per step as one
/// 64-bit word: most runs are either long (a word or more skipped per step) or, in noisy images,
/// short (found in the first word).
#[inline]
fn find(labels: &[u8], nonzero: bool) -> Option<usize> {
    let mut words = labels.chunks_exact(WORD);
    for (k, word) in words.by_ref().enumerate() {
        let w = u64::from_le_bytes(word.try_into().unwrap_or([0; WORD]));
        let hits = if nonzero { nonzero_bytes(w) } else { !nonzero_bytes(w) & HIGH };
        if hits != 0 {
            return Some(k * WORD + hits.trailing_zeros() as usize / 8);
        }
    }
    let tail = words.remainder();
    tail.iter().position(|&v| (v != 0) == nonzero).map(|i| labels.len() - tail.len() + i)
}

/// A reusable border tracer for images of one size.
#[derive(Debug, Clone)]
pub struct Tracer {
    width: usize,
    height: usize,
    /// `(width + 2) * (height + 2)` labels with a zero frame: 0 background, 1 unvisited foreground,
    /// `VISITED` or `VISITED_EAST_BACKGROUND` once a border passed. Suzuki and Abe number each
    /// border (±n) for the hierarchy; without a hierarchy only the sign matters, and one byte per
    /// pixel quarters the memory every pass reads.
    labels: Vec<u8>,
    offsets: [isize; 8],
}

impl Tracer {
    /// A tracer for `width` x `height` images.
    pub fn new(width: usize, height: usize) -> Self {
        let stride = (width + 2) as isize;
        let offsets = DIRECTIONS.map(|(dx, dy)| dx as isize + dy as isize * stride);
        Self { width, height, labels: vec![0; (width + 2) * (height + 2)], offsets }
    }

    /// The label buffer, to be filled with 0/1 inside the frame (see `Integral::threshold_into`).
    pub fn labels_mut(&mut self) -> &mut [u8] {
        &mut self.labels
    }

    /// Traces every border and appends to `out` the outer borders whose length (in border pixels)
    /// lies in `min_len..=max_len`, as image coordinates. Consumes the binary image.
    pub fn outer_borders(&mut self, min_len: usize, max_len: usize, out: &mut Vec<Vec<[i32; 2]>>) {
        let stride = self.width + 2;
        let mut points = Vec::new();
        for y in 1..=self.height {
            let row = y * stride;
            // Only the first and last pixel of a run of non-zero labels can start a border, and
            // tracing never zeroes a label, so the runs found here stay runs.
            let mut x = 1;
            while x <= self.width {
                let Some(skip) = find(&self.labels[row + x..=row + self.width], true) else { break };
                let first = row + x + skip;
                let len = find(&self.labels[first..=row + self.width], false)
                    .unwrap_or(row + self.width + 1 - first);
                let last = first + len - 1;
                x = last - row + 2;
                // Outer border at the run's start (entered from the west); else a hole border at
                // its end (entered from the east), as the paper's raster scan would find them.
                if self.labels[first] == 1 {
                    points.clear();
                    self.follow(first, 4, Some((&mut points, max_len)));
                    if (min_len..=max_len).contains(&points.len()) {
                        out.push(
                            points
                                .iter()
                                .map(|&q| [(q % stride) as i32 - 1, (q / stride) as i32 - 1])
                                .collect(),
                        );
                    }
                    if first == last {
                        continue;
                    }
                }
                if matches!(self.labels[last], 1 | VISITED) {
                    self.follow(last, 0, None);
                }
            }
        }
    }

    /// Follows the border through `start` (steps 3.1-3.5 of the paper), labelling it, recording up
    /// to `max_len + 1` of its pixels when asked.
    fn follow(&mut self, start: usize, from: usize, mut record: Option<(&mut Vec<usize>, usize)>) {
        let at = |p: usize, d: usize, offsets: &[isize; 8]| p.wrapping_add_signed(offsets[d]);
        // 3.1: clockwise from the entry side, the first non-zero neighbour.
        let Some(first) =
            (0..8).map(|k| (from + 8 - k) & 7).find(|&d| self.labels[at(start, d, &self.offsets)] != 0)
        else {
            self.labels[start] = VISITED_EAST_BACKGROUND; // an isolated pixel
            if let Some((points, _)) = record {
                points.push(start);
            }
            return;
        };
        let second = at(start, first, &self.offsets);
        let (offsets, labels) = (self.offsets, &mut self.labels);
        let (mut here, mut back) = (start, first);
        loop {
            // 3.3: counter-clockwise from just after the previous pixel, the next non-zero one.
            let mut d = back;
            let mut east_is_background = false;
            let next = loop {
                d = (d + 1) & 7;
                let q = here.wrapping_add_signed(offsets[d]);
                if labels[q] != 0 {
                    break q;
                }
                east_is_background |= d == 0;
            };
            // 3.4
            if east_is_background {
                labels[here] = VISITED_EAST_BACKGROUND;
            } else if labels[here] == 1 {
                labels[here] = VISITED;
            }
            if let Some((points, max_len)) = record.as_mut()
                && points.len() <= *max_len
            {
                points.push(here);
            }
            // 3.5: back at the start, about to repeat the first step.
            if next == start && here == second {
                return;
            }
            back = (d + 4) & 7;
            here = next;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn borders(rows: &[&str]) -> Vec<Vec<[i32; 2]>> {
        let (w, h) = (rows[0].len(), rows.len());
        let mut t = Tracer::new(w, h);
        for (y, row) in rows.iter().enumerate() {
            for (x, c) in row.bytes().enumerate() {
                t.labels_mut()[(y + 1) * (w + 2) + x + 1] = u8::from(c == b'#');
            }
        }
        let mut out = Vec::new();
        t.outer_borders(1, 1000, &mut out);
        out
    }

    #[test]
    fn a_square_ring_has_one_outer_border_traced_in_order() {
        let out = borders(&["......", ".####.", ".#..#.", ".#..#.", ".####.", "......"]);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!(out[0].len(), 12);
        assert_eq!(out[0][0], [1, 1]);
        // Every step moves to an 8-neighbour, and the border closes.
        for (a, b) in out[0].iter().zip(out[0].iter().cycle().skip(1)) {
            assert!((a[0] - b[0]).abs() <= 1 && (a[1] - b[1]).abs() <= 1, "{a:?} -> {b:?}");
        }
    }

    #[test]
    fn nested_regions_each_have_an_outer_border() {
        let out = borders(&["#########", "#.......#", "#.##.##.#", "#.##.##.#", "#.......#", "#########"]);
        assert_eq!(out.len(), 3, "{out:?}");
        let starts: Vec<[i32; 2]> = out.iter().map(|b| b[0]).collect();
        assert_eq!(starts, [[0, 0], [2, 2], [5, 2]]);
    }

    #[test]
    fn run_search_finds_the_first_match_in_blocks_and_tails() {
        let mut v = vec![0u8; 40];
        assert_eq!(find(&v, true), None);
        assert_eq!(find(&v, false), Some(0));
        v[37] = 5;
        assert_eq!(find(&v, true), Some(37));
        v[17] = 3;
        assert_eq!(find(&v, true), Some(17));
        assert_eq!(find(&v[17..], false), Some(1));
        assert_eq!(find(&[], true), None);
    }

    #[test]
    fn lines_pixels_and_full_images_are_handled() {
        assert_eq!(borders(&["#"]), vec![vec![[0, 0]]]);
        let line = borders(&["####"]);
        assert_eq!(line.len(), 1);
        assert_eq!(line[0].len(), 6, "a one-pixel line is walked out and back");
        assert_eq!(borders(&["...", "..."]).len(), 0);
        assert_eq!(borders(&["###", "###"])[0].len(), 6);
    }
}
