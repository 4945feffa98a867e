//! Free space for the drone's shape on a grid, and what is reachable through it: a world is only
//! worth flying if every exploration point and viewpoint it expects the drone to reach is.

use std::collections::VecDeque;

use nalgebra::Point3;

use crate::world::World;

/// The grid's cell side, m.
pub const CELL_M: f64 = 0.1;

/// The world's clearance on a grid of [`CELL_M`] cells, and the cells reachable from a start by
/// a sphere of `radius_m` moving between face neighbours.
pub struct Reach {
    origin: [f64; 3],
    dims: [usize; 3],
    /// Per cell: distance from its centre to the nearest box or wall of the bounds, m.
    clearance_m: Vec<f32>,
    /// Per cell: reached from the start.
    reached: Vec<bool>,
    radius_m: f64,
}

impl Reach {
    /// Clearances of `world`'s cells (nothing reached yet).
    pub fn new(world: &World, radius_m: f64) -> Self {
        let b = &world.bounds;
        let dims: [usize; 3] =
            std::array::from_fn(|i| ((b.max[i] - b.min[i]) / CELL_M).floor().max(1.0) as usize);
        let n = dims[0] * dims[1] * dims[2];
        let mut me =
            Self { origin: b.min, dims, clearance_m: vec![0.0; n], reached: vec![false; n], radius_m };
        // The walls first, then each box only over the cells near it: a box farther than the
        // radius cannot make a cell unfree, and the exact distance matters only below it.
        for k in 0..n {
            let p = me.centre(k);
            let walls = (0..3).map(|i| (p[i] - b.min[i]).min(b.max[i] - p[i])).fold(f64::INFINITY, f64::min);
            me.clearance_m[k] = walls as f32;
        }
        let reach = radius_m + 2.0 * CELL_M;
        for bx in &world.boxes {
            let corners = bx.corners();
            let lo: [usize; 3] = std::array::from_fn(|i| {
                let m = corners.iter().map(|c| c[i]).fold(f64::INFINITY, f64::min) - reach;
                me.index_of(i, m)
            });
            let hi: [usize; 3] = std::array::from_fn(|i| {
                let m = corners.iter().map(|c| c[i]).fold(f64::NEG_INFINITY, f64::max) + reach;
                me.index_of(i, m)
            });
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let k = me.flat([x, y, z]);
                        let d = bx.signed_distance(&me.centre(k)) as f32;
                        me.clearance_m[k] = me.clearance_m[k].min(d);
                    }
                }
            }
        }
        me
    }

    fn index_of(&self, axis: usize, m: f64) -> usize {
        (((m - self.origin[axis]) / CELL_M).floor().max(0.0) as usize).min(self.dims[axis] - 1)
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    fn cell(&self, k: usize) -> [usize; 3] {
        [k % self.dims[0], (k / self.dims[0]) % self.dims[1], k / (self.dims[0] * self.dims[1])]
    }

    /// The centre of cell `k`.
    fn centre(&self, k: usize) -> Point3<f64> {
        let c = self.cell(k);
        Point3::new(
            self.origin[0] + (c[0] as f64 + 0.5) * CELL_M,
            self.origin[1] + (c[1] as f64 + 0.5) * CELL_M,
            self.origin[2] + (c[2] as f64 + 0.5) * CELL_M,
        )
    }

    /// The cell holding `p`, if it is inside the grid.
    fn cell_of(&self, p: &Point3<f64>) -> Option<usize> {
        let c: [f64; 3] = std::array::from_fn(|i| ((p[i] - self.origin[i]) / CELL_M).floor());
        (0..3)
            .all(|i| c[i] >= 0.0 && (c[i] as usize) < self.dims[i])
            .then(|| self.flat(c.map(|v| v as usize)))
    }

    fn free(&self, k: usize) -> bool {
        f64::from(self.clearance_m[k]) >= self.radius_m
    }

    /// Marks every cell reachable from `start` (whose cell must be free): breadth first over face
    /// neighbours. Returns false if `start`'s cell is not free.
    pub fn flood_from(&mut self, start: &Point3<f64>) -> bool {
        let Some(s) = self.cell_of(start) else { return false };
        if !self.free(s) {
            return false;
        }
        let mut queue = VecDeque::from([s]);
        self.reached[s] = true;
        while let Some(k) = queue.pop_front() {
            let c = self.cell(k);
            for axis in 0..3 {
                for up in [false, true] {
                    let mut n = c;
                    if up {
                        if c[axis] + 1 >= self.dims[axis] {
                            continue;
                        }
                        n[axis] += 1;
                    } else {
                        let Some(v) = c[axis].checked_sub(1) else { continue };
                        n[axis] = v;
                    }
                    let j = self.flat(n);
                    if !self.reached[j] && self.free(j) {
                        self.reached[j] = true;
                        queue.push_back(j);
                    }
                }
            }
        }
        true
    }

    /// True if the drone reaches `p` from the start: its cell was reached, or, for a point on a
    /// cell's edge, a neighbouring cell within half a cell of it was and `p` itself is clear.
    pub fn reaches(&self, p: &Point3<f64>, world: &World) -> bool {
        if world.clearance_m(p) + world.drone.radius_m < self.radius_m {
            return false;
        }
        let h = CELL_M / 2.0;
        [-h, h].iter().any(|&dx| {
            [-h, h].iter().any(|&dy| {
                [-h, h].iter().any(|&dz| {
                    self.cell_of(&Point3::new(p.x + dx, p.y + dy, p.z + dz)).is_some_and(|k| self.reached[k])
                })
            })
        })
    }
}
