//! Nearest-neighbour index for the planner's tree: a uniform hash grid of cells about the size of
//! the rewiring radius. Insertion is O(1); radius queries touch the few cells the ball overlaps, and
//! nearest queries search rings of cells outwards, so both stay fast as the tree grows (a linear
//! scan does not past a few thousand nodes).

use std::collections::HashMap;

use nalgebra::Point3;

/// The index over the points `0..n` of the tree.
#[derive(Debug, Clone)]
pub struct Grid {
    cell_m: f64,
    cells: HashMap<[i32; 3], Vec<u32>>,
    points: Vec<Point3<f64>>,
}

impl Grid {
    /// An empty index with cells `cell_m` wide.
    pub fn new(cell_m: f64) -> Self {
        Self { cell_m: cell_m.max(1e-3), cells: HashMap::new(), points: Vec::new() }
    }

    fn cell(&self, p: &Point3<f64>) -> [i32; 3] {
        [
            (p.x / self.cell_m).floor() as i32,
            (p.y / self.cell_m).floor() as i32,
            (p.z / self.cell_m).floor() as i32,
        ]
    }

    /// Adds point `points.len()`.
    pub fn insert(&mut self, p: Point3<f64>) {
        let c = self.cell(&p);
        self.cells.entry(c).or_default().push(self.points.len() as u32);
        self.points.push(p);
    }

    /// Calls `visit(index, distance)` for every point within `r` of `q`.
    pub fn within(&self, q: &Point3<f64>, r: f64, mut visit: impl FnMut(usize, f64)) {
        let lo = self.cell(&(q - nalgebra::Vector3::repeat(r)));
        let hi = self.cell(&(q + nalgebra::Vector3::repeat(r)));
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                for z in lo[2]..=hi[2] {
                    for &i in self.cells.get(&[x, y, z]).into_iter().flatten() {
                        let d = (self.points[i as usize] - q).norm();
                        if d <= r {
                            visit(i as usize, d);
                        }
                    }
                }
            }
        }
    }

    /// The nearest point to `q` and its distance (`None` when empty).
    pub fn nearest(&self, q: &Point3<f64>) -> Option<(usize, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let c = self.cell(q);
        let mut best: Option<(usize, f64)> = None;
        // Ring k holds the cells at Chebyshev distance k; a point in ring k is at least
        // (k - 1) cells away, so once the best is nearer than that the search is over.
        for k in 0i32.. {
            if let Some((_, d)) = best
                && d <= f64::from(k - 1).max(0.0) * self.cell_m
            {
                break;
            }
            if best.is_none() && k >= 4 {
                // Nothing near: a scan beats growing rings.
                return self
                    .points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| (i, (p - q).norm()))
                    .min_by(|a, b| a.1.total_cmp(&b.1));
            }
            for x in -k..=k {
                for y in -k..=k {
                    for z in -k..=k {
                        if x.abs().max(y.abs()).max(z.abs()) != k {
                            continue;
                        }
                        for &i in self.cells.get(&[c[0] + x, c[1] + y, c[2] + z]).into_iter().flatten() {
                            let d = (self.points[i as usize] - q).norm();
                            if best.is_none_or(|(_, b)| d < b) {
                                best = Some((i as usize, d));
                            }
                        }
                    }
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn answers_like_a_linear_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut g = Grid::new(0.7);
        let pts: Vec<Point3<f64>> = (0..500)
            .map(|_| {
                Point3::new(
                    rng.random_range(0.0..20.0),
                    rng.random_range(0.0..10.0),
                    rng.random_range(0.0..4.0),
                )
            })
            .collect();
        for p in &pts {
            g.insert(*p);
        }
        for _ in 0..200 {
            let q = Point3::new(
                rng.random_range(-5.0..25.0),
                rng.random_range(-5.0..15.0),
                rng.random_range(-1.0..5.0),
            );
            let scan = pts
                .iter()
                .enumerate()
                .map(|(i, p)| (i, (p - q).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert_eq!(g.nearest(&q).unwrap().0, scan.0);
            let mut found = Vec::new();
            g.within(&q, 1.3, |i, _| found.push(i));
            found.sort_unstable();
            let want: Vec<usize> =
                pts.iter().enumerate().filter(|(_, p)| (*p - q).norm() <= 1.3).map(|(i, _)| i).collect();
            assert_eq!(found, want);
        }
    }
}
