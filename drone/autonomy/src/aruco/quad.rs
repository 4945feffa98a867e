//! From a border to a marker candidate: Douglas-Peucker polygon fitting (OpenCV's `approxPolyDP`
//! on a closed curve), then the four-corner, convexity, size and image-margin filters.

/// A convex quadrilateral, corners clockwise on screen (image y down).
pub type Quad = [[f32; 2]; 4];

/// Filters on candidate quadrilaterals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadFilter {
    /// Douglas-Peucker tolerance as a fraction of the border's length.
    pub approx_rate: f32,
    /// Shortest side as a fraction of the perimeter.
    pub min_corner_distance_rate: f32,
    /// Closest a corner may be to the image border, px.
    pub min_distance_to_border_px: f32,
}

/// Squared distance from `p` to the line through `a` and `b` (to `a` when they coincide).
pub(super) fn line_distance2(p: [i32; 2], a: [i32; 2], b: [i32; 2]) -> i64 {
    let (dx, dy) = (i64::from(b[0] - a[0]), i64::from(b[1] - a[1]));
    let (px, py) = (i64::from(p[0] - a[0]), i64::from(p[1] - a[1]));
    let len2 = dx * dx + dy * dy;
    if len2 == 0 {
        return px * px + py * py;
    }
    let cross = dx * py - dy * px;
    // Compared against eps² * len2 by the caller; keep it exact in integers.
    cross * cross / len2.max(1)
}

/// Vertex indices of the Douglas-Peucker approximation of the closed curve `points` with
/// tolerance `eps` px, in curve order; empty once the splits pass `max_vertices` (a ragged curve
/// that will not become a quadrilateral: most borders in a noisy image).
pub fn approx_closed(points: &[[i32; 2]], eps: f32, max_vertices: usize) -> Vec<usize> {
    let n = points.len();
    if n < 3 {
        return (0..n).collect();
    }
    let d2 = |a: [i32; 2], b: [i32; 2]| {
        let (x, y) = (i64::from(a[0] - b[0]), i64::from(a[1] - b[1]));
        x * x + y * y
    };
    // Two mutually far points split the closed curve into two open chains.
    let far_from = |i: usize| (0..n).max_by_key(|&j| d2(points[i], points[j])).unwrap_or(0);
    let a = far_from(0);
    let b = far_from(a);
    let eps2 = (f64::from(eps) * f64::from(eps)) as i64;
    let mut vertices = vec![a];
    let mut splits = 2;
    let eps_sq = f64::from(eps) * f64::from(eps);
    // The curve from `a` round to `a` again, in one slice: no index wraps in the loops below.
    let mut ring = Vec::with_capacity(n + 1);
    ring.extend_from_slice(&points[a..]);
    ring.extend_from_slice(&points[..=a]);
    let mid = (b + n - a) % n;
    for (from, to) in [(0, mid), (mid, n)] {
        let mut keep = vec![false; to - from + 1];
        let mut stack = vec![(from, to)];
        while let Some((i, j)) = stack.pop() {
            let (pi, pj) = (ring[i], ring[j]);
            let (dx, dy) = (i64::from(pj[0] - pi[0]), i64::from(pj[1] - pi[1]));
            // Along one segment the squared distance is cross² / |pj - pi|²: compare crosses.
            let cross = |p: [i32; 2]| (dx * i64::from(p[1] - pi[1]) - dy * i64::from(p[0] - pi[0])).abs();
            let worst = (i + 1..j).map(|k| (cross(ring[k]), k)).max();
            let len2 = (dx * dx + dy * dy).max(1);
            if let Some((c, k)) = worst
                && (c * c) as f64 > eps_sq * len2 as f64
            {
                keep[k - from] = true;
                splits += 1;
                if splits > max_vertices {
                    return Vec::new();
                }
                stack.push((i, k));
                stack.push((k, j));
            }
        }
        keep[to - from] = true;
        vertices.extend((from + 1..=to).filter(|&k| keep[k - from]).map(|k| (a + k) % n));
    }
    vertices.pop(); // `a` again
    // The first splits can land mid-side (the farthest point from a line along one side may lie
    // anywhere on the opposite, parallel side): drop vertices that sit on the line through their
    // neighbours, as OpenCV's final pass does.
    let mut i = 0;
    while vertices.len() > 3 && i < vertices.len() {
        let m = vertices.len();
        let (prev, next) = (vertices[(i + m - 1) % m], vertices[(i + 1) % m]);
        if line_distance2(points[vertices[i]], points[prev], points[next]) <= eps2 {
            vertices.remove(i);
            i = i.saturating_sub(1);
        } else {
            i += 1;
        }
    }
    vertices
}

impl QuadFilter {
    /// The candidate quadrilateral `border` makes in a `width` x `height` image, if any.
    pub fn candidate(&self, border: &[[i32; 2]], width: usize, height: usize) -> Option<Quad> {
        // Up to twice the corners before the final pass drops those on a side.
        let vertices = approx_closed(border, border.len() as f32 * self.approx_rate, 8);
        let [a, b, c, d] = vertices[..] else { return None };
        let mut quad = [a, b, c, d].map(|i| [border[i][0] as f32, border[i][1] as f32]);
        let cross = |o: [f32; 2], p: [f32; 2], q: [f32; 2]| {
            (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])
        };
        let turns = [0, 1, 2, 3].map(|i| cross(quad[i], quad[(i + 1) % 4], quad[(i + 2) % 4]));
        if !(turns.iter().all(|&t| t > 0.0) || turns.iter().all(|&t| t < 0.0)) {
            return None; // not convex
        }
        if turns[0] < 0.0 {
            quad.swap(1, 3);
        }
        let side2 = |i: usize| {
            let (p, q) = (quad[i], quad[(i + 1) % 4]);
            (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)
        };
        let perimeter: f32 = (0..4).map(|i| side2(i).sqrt()).sum();
        let min_side = perimeter * self.min_corner_distance_rate;
        if (0..4).any(|i| side2(i) < min_side * min_side) {
            return None;
        }
        let m = self.min_distance_to_border_px;
        let inside = |p: &[f32; 2]| {
            p[0] >= m && p[1] >= m && p[0] <= width as f32 - 1.0 - m && p[1] <= height as f32 - 1.0 - m
        };
        quad.iter().all(inside).then_some(quad)
    }
}

/// `quad` with every side moved outwards by `px` (the border follower returns the outermost dark
/// pixels' centres; the printed edge lies half a pixel further out).
pub fn expand(quad: &Quad, px: f32) -> Quad {
    let line = |i: usize| {
        let (a, b) = (quad[i], quad[(i + 1) % 4]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt().max(1e-6);
        let n = [dy / len, -dx / len]; // outward for a clockwise quad
        (n, n[0] * a[0] + n[1] * a[1] + px)
    };
    let mut out = *quad;
    for (i, corner) in out.iter_mut().enumerate() {
        let ((n1, d1), (n2, d2)) = (line((i + 3) % 4), line(i));
        let det = n1[0] * n2[1] - n1[1] * n2[0];
        if det.abs() > 1e-6 {
            *corner = [(d1 * n2[1] - d2 * n1[1]) / det, (n1[0] * d2 - n2[0] * d1) / det];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_border(x0: i32, y0: i32, side: i32) -> Vec<[i32; 2]> {
        let mut b = Vec::new();
        b.extend((0..side).map(|i| [x0 + i, y0]));
        b.extend((0..side).map(|i| [x0 + side, y0 + i]));
        b.extend((0..side).map(|i| [x0 + side - i, y0 + side]));
        b.extend((0..side).map(|i| [x0, y0 + side - i]));
        b
    }

    const FILTER: QuadFilter =
        QuadFilter { approx_rate: 0.03, min_corner_distance_rate: 0.05, min_distance_to_border_px: 3.0 };

    #[test]
    fn a_square_border_gives_its_four_corners_clockwise() {
        let quad = FILTER.candidate(&square_border(10, 20, 30), 100, 100).unwrap();
        let mut corners: Vec<[i32; 2]> = quad.iter().map(|p| [p[0] as i32, p[1] as i32]).collect();
        let turn = (quad[1][0] - quad[0][0]) * (quad[2][1] - quad[0][1])
            - (quad[1][1] - quad[0][1]) * (quad[2][0] - quad[0][0]);
        assert!(turn > 0.0, "clockwise on screen");
        corners.sort_unstable();
        assert_eq!(corners, [[10, 20], [10, 50], [40, 20], [40, 50]]);
        // Reversed traversal gives the same orientation.
        let mut reversed = square_border(10, 20, 30);
        reversed.reverse();
        let q2 = FILTER.candidate(&reversed, 100, 100).unwrap();
        let turn2 =
            (q2[1][0] - q2[0][0]) * (q2[2][1] - q2[0][1]) - (q2[1][1] - q2[0][1]) * (q2[2][0] - q2[0][0]);
        assert!(turn2 > 0.0);
    }

    #[test]
    fn non_quads_and_quads_at_the_border_are_rejected() {
        assert!(FILTER.candidate(&square_border(1, 20, 30), 100, 100).is_none(), "touches the left edge");
        let triangle: Vec<[i32; 2]> = (0..30)
            .map(|i| [i, 0])
            .chain((0..30).map(|i| [30 - i, i]))
            .chain((0..30).map(|i| [0, 30 - i]))
            .collect();
        let shifted: Vec<[i32; 2]> = triangle.iter().map(|p| [p[0] + 10, p[1] + 10]).collect();
        assert!(FILTER.candidate(&shifted, 100, 100).is_none());
        assert!(FILTER.candidate(&[[5, 5], [6, 5]], 100, 100).is_none());
        assert!(approx_closed(&[], 1.0, 8).is_empty());
    }

    #[test]
    fn expanding_moves_every_side_out() {
        let q = expand(&[[10.0, 10.0], [20.0, 10.0], [20.0, 20.0], [10.0, 20.0]], 0.5);
        assert_eq!(q, [[9.5, 9.5], [20.5, 9.5], [20.5, 20.5], [9.5, 20.5]]);
    }
}
