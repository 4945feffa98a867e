//! Outer borders of the dark regions of a binary image held in a padded label buffer: the borders
//! Suzuki and Abe's border following (1985, OpenCV's `findContours`) returns as outer, one per
//! 8-connected region at any nesting depth (a marker's black frame is such a region).
//!
//! Suzuki and Abe trace every border, holes included, only so that their labels tell a region's
//! first pixel from a hole's edge; and they trace each border to its end. Here the regions are found
//! first, by labelling runs with a union-find, so only outer borders are traced, each from its
//! region's first pixel in raster order (where the raster scan meets it), and a trace stops once the
//! border is longer than any candidate. The pixels visited, their order and the borders' order are
//! theirs (a test compares with the full algorithm); in a noisy image, where dark specks merge into
//! large ragged regions full of holes, this is most of the detector's time saved.

/// Neighbour directions, counter-clockwise on screen from east: E, NE, N, NW, W, SW, S, SE.
const DIRECTIONS: [(i32, i32); 8] = [(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)];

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

/// A run of foreground pixels in one row: label-buffer indices of its first and last pixel.
#[derive(Debug, Clone, Copy)]
struct Run {
    first: u32,
    last: u32,
}

/// Borders found in one pass, their points back to back (no allocation per border).
#[derive(Debug, Clone, Default)]
pub struct Borders {
    points: Vec<[i32; 2]>,
    ends: Vec<usize>,
}

impl Borders {
    /// Forgets every border, keeping the memory.
    pub fn clear(&mut self) {
        self.points.clear();
        self.ends.clear();
    }

    /// Each border's pixels, image coordinates, in tracing order.
    pub fn iter(&self) -> impl Iterator<Item = &[[i32; 2]]> {
        let starts = std::iter::once(0).chain(self.ends.iter().copied());
        starts.zip(&self.ends).map(|(from, &to)| &self.points[from..to])
    }
}

/// A reusable border finder for images of one size.
#[derive(Debug, Clone)]
pub struct Tracer {
    width: usize,
    height: usize,
    /// `(width + 2) * (height + 2)` labels with a zero frame: 0 background, 1 foreground (the
    /// neighbour masks of the trace are built from them as bits).
    labels: Vec<u8>,
    offsets: [isize; 8],
    /// Every run in raster order; for each, the run it was merged into (a smaller index: the root
    /// of a region is its first run) and, at a root, its region's figures.
    runs: Vec<Run>,
    parent: Vec<u32>,
    regions: Vec<Region>,
}

/// What the runs of a region add up to, kept at its root.
#[derive(Debug, Clone, Copy, Default)]
struct Region {
    pixels: u32,
    /// Columns and rows spanned, label-buffer coordinates.
    x: [u32; 2],
    y: [u32; 2],
}

impl Region {
    /// The perimeter of the region's bounding box, px: a digital convex outline walks at most
    /// this far, one step per pixel of the box's sides.
    fn box_perimeter(&self) -> usize {
        2 * ((self.x[1] - self.x[0] + 1) + (self.y[1] - self.y[0] + 1)) as usize
    }
}

/// The root of run `i`, halving the path on the way.
#[inline]
fn root(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let up = parent[parent[i as usize] as usize];
        parent[i as usize] = up;
        i = up;
    }
    i
}

impl Tracer {
    /// A tracer for `width` x `height` images.
    pub fn new(width: usize, height: usize) -> Self {
        let stride = (width + 2) as isize;
        let offsets = DIRECTIONS.map(|(dx, dy)| dx as isize + dy as isize * stride);
        Self {
            width,
            height,
            labels: vec![0; (width + 2) * (height + 2)],
            offsets,
            runs: Vec::new(),
            parent: Vec::new(),
            regions: Vec::new(),
        }
    }

    /// The label buffer, to be filled with 0/1 inside the frame (see `Integral::threshold_into`).
    pub fn labels_mut(&mut self) -> &mut [u8] {
        &mut self.labels
    }

    /// Appends to `out` the outer borders whose length (in border pixels, as Suzuki and Abe count
    /// them) lies in `min_len..=max_len` and is at most `max_box_ratio` times the perimeter of the
    /// region's bounding box, as image coordinates, in raster order of their first pixel.
    ///
    /// The ratio tells ragged outlines (noise specks merged into a region full of inlets) from
    /// the near-convex outline of a quadrilateral, which is no longer than its box's perimeter
    /// but for pixels its edge noise moves; their trace stops as soon as it passes the bound.
    pub fn outer_borders(&mut self, min_len: usize, max_len: usize, max_box_ratio: f32, out: &mut Borders) {
        self.label_regions();
        let stride = self.width + 2;
        let mut points = Vec::new();
        for i in 0..self.runs.len() {
            if self.parent[i] != i as u32 {
                continue;
            }
            let region = self.regions[i];
            // A border visits each of its pixels at most four times: smaller regions cannot reach
            // `min_len`.
            if (region.pixels as usize) * 4 < min_len {
                continue;
            }
            // `as` saturates: an infinite ratio is no limit.
            let ragged = (max_box_ratio * region.box_perimeter() as f32) as usize;
            let limit = max_len.min(ragged);
            points.clear();
            self.trace(self.runs[i].first as usize, limit, &mut points);
            if (min_len..=limit).contains(&points.len()) {
                out.points.extend(points.iter().map(|&q| [(q % stride) as i32 - 1, (q / stride) as i32 - 1]));
                out.ends.push(out.points.len());
            }
        }
    }

    /// Finds the runs of every row and merges those that touch (8-connected) into regions, each
    /// region's figures gathered at its root as it grows.
    fn label_regions(&mut self) {
        let stride = self.width + 2;
        self.runs.clear();
        self.parent.clear();
        self.regions.clear();
        let mut previous = 0..0;
        for y in 1..=self.height {
            let row = y * stride;
            let end = row + self.width;
            let current = self.runs.len();
            let mut x = row + 1;
            while x <= end {
                let Some(skip) = find(&self.labels[x..=end], true) else { break };
                let first = x + skip;
                let len = find(&self.labels[first..=end], false).unwrap_or(end + 1 - first);
                let last = first + len - 1;
                self.runs.push(Run { first: first as u32, last: last as u32 });
                self.parent.push(self.parent.len() as u32);
                let columns = [(first - row) as u32, (last - row) as u32];
                self.regions.push(Region { pixels: len as u32, x: columns, y: [y as u32; 2] });
                x = last + 2;
            }
            // Runs of the row above touch a run when their columns overlap or meet diagonally.
            let mut j = previous.start;
            for i in current..self.runs.len() {
                let run = self.runs[i];
                let (first, last) = (run.first - stride as u32, run.last - stride as u32);
                while j < previous.end && self.runs[j].last + 1 < first {
                    j += 1;
                }
                // Only this run's merges move its root while it is being joined.
                let (mut k, mut mine) = (j, i as u32);
                while k < previous.end && self.runs[k].first <= last + 1 {
                    let theirs = root(&mut self.parent, k as u32);
                    if theirs != mine {
                        // The smaller index is the earlier run: the root stays the region's first.
                        let (low, high) = (mine.min(theirs) as usize, mine.max(theirs) as usize);
                        self.parent[high] = low as u32;
                        let (merged, into) = (self.regions[high], &mut self.regions[low]);
                        into.pixels += merged.pixels;
                        into.x = [into.x[0].min(merged.x[0]), into.x[1].max(merged.x[1])];
                        into.y = [into.y[0].min(merged.y[0]), into.y[1].max(merged.y[1])];
                        mine = low as u32;
                    }
                    k += 1;
                }
                // The last run above that touched may touch the next run too.
                j = k.saturating_sub(1).max(j);
            }
            previous = current..self.runs.len();
        }
    }

    /// Follows the outer border from `start`, a region's first pixel (its west neighbour is
    /// background), as steps 3.1-3.5 of the paper do, recording its pixels; stops after
    /// `max_len + 1` of them.
    fn trace(&self, start: usize, max_len: usize, points: &mut Vec<usize>) {
        let (offsets, labels) = (&self.offsets, &self.labels);
        let at = |p: usize, d: usize| p.wrapping_add_signed(offsets[d]);
        // 3.1: clockwise from the west, the first non-zero neighbour.
        let Some(first) = (0..8).map(|k| (4 + 8 - k) & 7).find(|&d| labels[at(start, d)] != 0) else {
            points.push(start); // an isolated pixel
            return;
        };
        let second = at(start, first);
        let (mut here, mut back) = (start, first);
        loop {
            // 3.3: counter-clockwise from just after the previous pixel, the next non-zero one,
            // found in the bit mask of the eight neighbours (bit d for direction d) rather than
            // one branch per neighbour: in ragged outlines those branches are coin flips.
            let mask = (0..8).fold(0u8, |m, d| m | labels[at(here, d)] << d);
            // `back` is non-zero (the pixel came from there), so some bit is set.
            let d = (back + 1 + mask.rotate_right(((back + 1) & 7) as u32).trailing_zeros() as usize) & 7;
            let next = at(here, d);
            points.push(here);
            // 3.5: back at the start, about to repeat the first step.
            if points.len() > max_len || (next == start && here == second) {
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
        let mut out = Borders::default();
        t.outer_borders(1, 1000, f32::INFINITY, &mut out);
        out.iter().map(<[_]>::to_vec).collect()
    }

    /// Suzuki and Abe's full algorithm (every border traced and labelled, each to its end), the
    /// reference for the outer borders `Tracer` finds without tracing holes.
    fn suzuki(mut labels: Vec<u8>, w: usize, h: usize, min_len: usize, max_len: usize) -> Vec<Vec<[i32; 2]>> {
        const EAST_BACKGROUND: u8 = 3;
        const VISITED: u8 = 2;
        let stride = w + 2;
        let offsets = DIRECTIONS.map(|(dx, dy)| dx as isize + dy as isize * stride as isize);
        let at = |p: usize, d: usize| p.wrapping_add_signed(offsets[d]);
        let follow = |labels: &mut Vec<u8>, start: usize, from: usize, points: &mut Vec<usize>| {
            let Some(first) = (0..8).map(|k| (from + 8 - k) & 7).find(|&d| labels[at(start, d)] != 0) else {
                labels[start] = EAST_BACKGROUND;
                points.push(start);
                return;
            };
            let second = at(start, first);
            let (mut here, mut back) = (start, first);
            loop {
                let (mut d, mut east_is_background) = (back, false);
                let next = loop {
                    d = (d + 1) & 7;
                    if labels[at(here, d)] != 0 {
                        break at(here, d);
                    }
                    east_is_background |= d == 0;
                };
                if east_is_background {
                    labels[here] = EAST_BACKGROUND;
                } else if labels[here] == 1 {
                    labels[here] = VISITED;
                }
                points.push(here);
                if next == start && here == second {
                    return;
                }
                back = (d + 4) & 7;
                here = next;
            }
        };
        let mut out = Vec::new();
        for y in 1..=h {
            for x in 1..=w {
                let p = y * stride + x;
                let mut points = Vec::new();
                if labels[p] == 1 && labels[p - 1] == 0 {
                    follow(&mut labels, p, 4, &mut points);
                    if (min_len..=max_len).contains(&points.len()) {
                        out.push(
                            points
                                .iter()
                                .map(|&q| [(q % stride) as i32 - 1, (q / stride) as i32 - 1])
                                .collect(),
                        );
                    }
                } else if matches!(labels[p], 1 | VISITED) && labels[p + 1] == 0 {
                    follow(&mut labels, p, 0, &mut points);
                }
            }
        }
        out
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

        /// Random images from sparse specks to percolating noise, with nested shapes.
        #[test]
        fn outer_borders_are_suzuki_abes(w in 1usize..40, h in 1usize..40, density in 0.0f64..1.0,
                                          seed in 0u64..1_000_000, min_len in 1usize..30, max_len in 1usize..200) {
            use rand::{Rng, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut t = Tracer::new(w, h);
            for y in 0..h {
                for x in 0..w {
                    t.labels_mut()[(y + 1) * (w + 2) + x + 1] = u8::from(rng.random_bool(density));
                }
            }
            let expected = suzuki(t.labels.clone(), w, h, min_len, max_len);
            let mut out = Borders::default();
            t.outer_borders(min_len, max_len, f32::INFINITY, &mut out);
            proptest::prop_assert_eq!(out.iter().map(<[_]>::to_vec).collect::<Vec<_>>(), expected.clone());
            // With the ratio, the same less those longer than `ratio` times their box's perimeter.
            let box_perimeter = |b: &[[i32; 2]]| {
                let span = |axis: usize| b.iter().map(|p| p[axis]).max().unwrap_or(0) - b.iter().map(|p| p[axis]).min().unwrap_or(0) + 1;
                2 * (span(0) + span(1)) as usize
            };
            let ratio = 1.0 + (seed % 7) as f32 * 0.25;
            let kept: Vec<_> = expected.into_iter().filter(|b| b.len() <= (ratio * box_perimeter(b) as f32) as usize).collect();
            out.clear();
            t.outer_borders(min_len, max_len, ratio, &mut out);
            proptest::prop_assert_eq!(out.iter().map(<[_]>::to_vec).collect::<Vec<_>>(), kept);
        }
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
