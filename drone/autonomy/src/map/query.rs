//! What the planner and the viewers ask of the map: occupied voxels in a box, the first occupied
//! voxel along a ray, clearance (distance to the nearest occupied voxel), the known bounds and a
//! 2D slice.

use nalgebra::{Point3, Vector3};

use super::blocks::{BLOCK_BITS, BLOCK_EDGE, UNKNOWN, split};
use super::{Occupancy, OccupancyMap, VoxelKey};

/// A horizontal slice of the map, row-major from its minimum corner, as `nav_msgs/OccupancyGrid`
/// lays it out (-1 unknown, 0 free, 100 occupied).
#[derive(Debug, Clone, PartialEq)]
pub struct GridSlice {
    /// World position of cell (0, 0)'s corner, m.
    pub origin_m: [f64; 2],
    /// Cell edge, m.
    pub resolution_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
    /// Height of the slice, m.
    pub z_m: f64,
    /// `width * height` cells.
    pub cells: Vec<i8>,
}

/// The first occupied voxel along a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// The voxel.
    pub key: VoxelKey,
    /// Distance from the origin to where the ray enters it, m.
    pub distance_m: f64,
}

impl OccupancyMap {
    /// Key range of `[lo, hi]` (inclusive), clamped to the known keys; `None` if they do not meet.
    fn key_box(&self, lo: &Point3<f64>, hi: &Point3<f64>) -> Option<(VoxelKey, VoxelKey)> {
        let (known_lo, known_hi) = self.known_keys?;
        let g = self.grid();
        let mut a = [0; 3];
        let mut b = [0; 3];
        for i in 0..3 {
            let l = g.key_of_coord(lo[i]).unwrap_or(i32::MIN).max(known_lo[i]);
            let h = g.key_of_coord(hi[i]).unwrap_or(i32::MAX).min(known_hi[i]);
            if l > h {
                return None;
            }
            (a[i], b[i]) = (l, h);
        }
        Some((a, b))
    }

    /// Calls `visit` with each voxel of the key box `[a, b]` in that state, block by block: a block
    /// never created is all unknown, and one without occupied voxels is skipped when looking for them.
    fn for_each_in(&self, (a, b): (VoxelKey, VoxelKey), state: Occupancy, mut visit: impl FnMut(VoxelKey)) {
        let shift = |k: i32| k >> BLOCK_BITS;
        for bz in shift(a[2])..=shift(b[2]) {
            for by in shift(a[1])..=shift(b[1]) {
                for bx in shift(a[0])..=shift(b[0]) {
                    let slot = self.blocks.find(&[bx, by, bz]);
                    let block = slot.map(|s| self.blocks.block(s));
                    match (block, state) {
                        (None, Occupancy::Free | Occupancy::Occupied) => continue,
                        (Some(blk), Occupancy::Occupied) if blk.occupied == 0 => continue,
                        _ => {}
                    }
                    let lo = [bx << BLOCK_BITS, by << BLOCK_BITS, bz << BLOCK_BITS];
                    let range = |i: usize| a[i].max(lo[i])..=b[i].min(lo[i] + BLOCK_EDGE - 1);
                    for z in range(2) {
                        for y in range(1) {
                            for x in range(0) {
                                let key = [x, y, z];
                                let lo = block.map_or(UNKNOWN, |blk| blk.log_odds[split(&key).1]);
                                if self.rule.classify(lo) == state {
                                    visit(key);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Centres of the occupied voxels with a centre in `[lo, hi]`.
    pub fn occupied_in_box(&self, lo: &Point3<f64>, hi: &Point3<f64>) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        if let Some(range) = self.key_box(lo, hi) {
            self.for_each_in(range, Occupancy::Occupied, |k| out.push(self.grid().centre(&k)));
        }
        out.retain(|c| (0..3).all(|i| c[i] >= lo[i] && c[i] <= hi[i]));
        out
    }

    /// Distance from `p` to the nearest point of an occupied voxel (its cube, not its centre), if
    /// one lies within `radius_m`: the clearance a drone-shaped check needs.
    pub fn clearance(&self, p: &Point3<f64>, radius_m: f64) -> Option<f64> {
        self.clearance_to(p, radius_m, Occupancy::Occupied)
    }

    /// Distance from `p` to the nearest voxel in `state` within `radius_m` (unknown voxels lie
    /// everywhere outside the known bounds too).
    pub fn clearance_to(&self, p: &Point3<f64>, radius_m: f64, state: Occupancy) -> Option<f64> {
        self.nearest_in(p, &Vector3::repeat(radius_m), state).filter(|&d| d <= radius_m)
    }

    /// Distance from `p` to the nearest voxel in `state` whose cube meets the box `p ± half`.
    pub fn nearest_in(&self, p: &Point3<f64>, half: &Vector3<f64>, state: Occupancy) -> Option<f64> {
        let range = if state == Occupancy::Unknown {
            let g = self.grid();
            (g.key_f64(&(p - half))?, g.key_f64(&(p + half))?)
        } else {
            self.key_box(&(p - half), &(p + half))?
        };
        let res_half = self.resolution_m() / 2.0;
        let mut best = f64::INFINITY;
        self.for_each_in(range, state, |k| {
            let c = self.grid().centre(&k);
            let outside = (p - c).map(|d| (d.abs() - res_half).max(0.0));
            best = best.min(outside.norm());
        });
        best.is_finite().then_some(best)
    }

    /// The first occupied voxel along the ray from `origin` in `direction` within `max_m`.
    pub fn cast_ray(&self, origin: &Point3<f64>, direction: &Vector3<f64>, max_m: f64) -> Option<RayHit> {
        let d = direction.try_normalize(1e-12)?;
        let g = self.grid();
        let mut key = g.key_f64(origin)?;
        let res = self.resolution_m();
        let mut step = [0; 3];
        let mut t_max = [f64::INFINITY; 3];
        let mut t_delta = [f64::INFINITY; 3];
        for i in 0..3 {
            if d[i] != 0.0 {
                step[i] = if d[i] > 0.0 { 1 } else { -1 };
                let border = g.centre_coord(key[i]) + f64::from(step[i]) * res / 2.0;
                t_max[i] = (border - origin[i]) / d[i];
                t_delta[i] = res / d[i].abs();
            }
        }
        let mut t = 0.0;
        let max_steps = 3 * ((max_m / res).ceil() as usize + 2);
        for _ in 0..max_steps {
            if t > max_m {
                return None;
            }
            if self.state(&key) == Occupancy::Occupied {
                return Some(RayHit { key, distance_m: t });
            }
            let dim = (0..3).min_by(|&a, &b| t_max[a].total_cmp(&t_max[b])).unwrap_or(0);
            t = t_max[dim];
            key[dim] += step[dim];
            t_max[dim] += t_delta[dim];
        }
        None
    }

    /// The box spanned by the known voxels (their outer faces), m.
    pub fn known_bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        let (lo, hi) = self.known_keys?;
        let res = self.resolution_m();
        let corner = |k: &VoxelKey, add: i32| {
            Point3::new(f64::from(k[0] + add) * res, f64::from(k[1] + add) * res, f64::from(k[2] + add) * res)
        };
        Some((corner(&lo, 0), corner(&hi, 1)))
    }

    /// The horizontal slice through height `z_m` over the known bounds.
    pub fn slice(&self, z_m: f64) -> Option<GridSlice> {
        let (lo, hi) = self.known_keys?;
        let kz = self.grid().key_of_coord(z_m)?;
        let (width, height) = ((hi[0] - lo[0] + 1) as usize, (hi[1] - lo[1] + 1) as usize);
        let mut cells = Vec::with_capacity(width * height);
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                cells.push(match self.state(&[x, y, kz]) {
                    Occupancy::Unknown => -1,
                    Occupancy::Free => 0,
                    Occupancy::Occupied => 100,
                });
            }
        }
        let res = self.resolution_m();
        Some(GridSlice {
            origin_m: [f64::from(lo[0]) * res, f64::from(lo[1]) * res],
            resolution_m: res,
            width,
            height,
            z_m,
            cells,
        })
    }
}
