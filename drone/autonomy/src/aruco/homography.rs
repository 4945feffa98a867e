//! The projective map from the unit square to a quadrilateral, in closed form (Heckbert, 1989):
//! (0,0), (1,0), (1,1), (0,1) go to the quad's corners 0..3.

use nalgebra::Matrix3;

/// `[x, y, 1] ~ H [u, v, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquareToQuad {
    /// The homography.
    pub h: Matrix3<f64>,
}

impl SquareToQuad {
    /// The map onto `quad`; `None` when three corners are collinear.
    pub fn new(quad: &[[f64; 2]; 4]) -> Option<Self> {
        let [[x0, y0], [x1, y1], [x2, y2], [x3, y3]] = *quad;
        let (dx1, dx2, dx3) = (x1 - x2, x3 - x2, x0 - x1 + x2 - x3);
        let (dy1, dy2, dy3) = (y1 - y2, y3 - y2, y0 - y1 + y2 - y3);
        let det = dx1 * dy2 - dx2 * dy1;
        if det.abs() < 1e-12 {
            return None;
        }
        let g = (dx3 * dy2 - dx2 * dy3) / det;
        let h = (dx1 * dy3 - dx3 * dy1) / det;
        #[rustfmt::skip]
        let m = Matrix3::new(
            x1 - x0 + g * x1, x3 - x0 + h * x3, x0,
            y1 - y0 + g * y1, y3 - y0 + h * y3, y0,
            g, h, 1.0,
        );
        m.iter().all(|v| v.is_finite()).then_some(Self { h: m })
    }

    /// The image of (`u`, `v`).
    #[inline]
    pub fn map(&self, u: f64, v: f64) -> [f64; 2] {
        let m = &self.h;
        let w = m[(2, 0)] * u + m[(2, 1)] * v + m[(2, 2)];
        [(m[(0, 0)] * u + m[(0, 1)] * v + m[(0, 2)]) / w, (m[(1, 0)] * u + m[(1, 1)] * v + m[(1, 2)]) / w]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_and_centre_map_as_a_projective_square() {
        let quad = [[10.0, 10.0], [50.0, 14.0], [46.0, 60.0], [12.0, 40.0]];
        let m = SquareToQuad::new(&quad).unwrap();
        for (uv, q) in [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]].iter().zip(&quad) {
            let p = m.map(uv[0], uv[1]);
            assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9, "{p:?} vs {q:?}");
        }
        // The centre maps to the intersection of the diagonals.
        let c = m.map(0.5, 0.5);
        let cross = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        };
        assert!(cross(quad[0], quad[2], c).abs() < 1e-6 && cross(quad[1], quad[3], c).abs() < 1e-6);
        assert!(SquareToQuad::new(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]).is_none());
    }
}
