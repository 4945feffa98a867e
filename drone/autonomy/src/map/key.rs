//! Voxel keys and ray traversal with OctoMap's exact arithmetic, so both maps label the same voxels.
//!
//! OctoMap stores points as `f32` and computes keys and ray steps in `f64`: `key = floor(coord *
//! (1 / resolution))` and the ray walk of `OcTreeBaseImpl::computeRayKeys` (Amanatides-Woo with
//! borders from voxel centres). Both are reproduced operation for operation; our key is OctoMap's key
//! minus its `tree_max_val` (32768), so 0 is the voxel whose corner is the world origin.

use nalgebra::Point3;

/// Half the key range of OctoMap's 16-level tree: its key of our key 0.
pub const OCTOMAP_KEY_OFFSET: i32 = 32_768;

/// A voxel's integer coordinates: `floor(coord / resolution)` per axis.
pub type VoxelKey = [i32; 3];

/// Key arithmetic for one resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Voxel edge, m.
    pub resolution_m: f64,
    /// 1 / resolution, as OctoMap computes it once.
    factor: f64,
}

impl Grid {
    /// A grid of `resolution_m` voxels.
    pub fn new(resolution_m: f64) -> Self {
        Self { resolution_m, factor: 1.0 / resolution_m }
    }

    /// The key of a coordinate, or `None` outside OctoMap's key range (the tree could not hold it).
    #[inline]
    pub fn key_of_coord(&self, coord: f64) -> Option<i32> {
        let scaled = (self.factor * coord).floor();
        (scaled >= -f64::from(OCTOMAP_KEY_OFFSET) && scaled < f64::from(OCTOMAP_KEY_OFFSET))
            .then_some(scaled as i32)
    }

    /// The key of a point (`f32`, as OctoMap's `point3d`).
    #[inline]
    pub fn key(&self, p: &Point3<f32>) -> Option<VoxelKey> {
        Some([
            self.key_of_coord(f64::from(p.x))?,
            self.key_of_coord(f64::from(p.y))?,
            self.key_of_coord(f64::from(p.z))?,
        ])
    }

    /// The key of a point given in `f64` (queries; rounded to `f32` first, as OctoMap's API does).
    pub fn key_f64(&self, p: &Point3<f64>) -> Option<VoxelKey> {
        self.key(&p.cast::<f32>())
    }

    /// Centre of a voxel along one axis, m.
    #[inline]
    pub fn centre_coord(&self, key: i32) -> f64 {
        (f64::from(key) + 0.5) * self.resolution_m
    }

    /// Centre of a voxel, m.
    pub fn centre(&self, key: &VoxelKey) -> Point3<f64> {
        Point3::new(self.centre_coord(key[0]), self.centre_coord(key[1]), self.centre_coord(key[2]))
    }

    /// Calls `visit` with every key OctoMap's `computeRayKeys(origin, end)` yields: the voxels the
    /// segment passes through, the origin's included and the end's excluded; none when both lie in
    /// one voxel. Returns false (visiting nothing) when an end is outside the key range.
    #[inline]
    pub fn ray_keys(&self, origin: &Point3<f32>, end: &Point3<f32>, mut visit: impl FnMut(VoxelKey)) -> bool {
        let (Some(key_origin), Some(key_end)) = (self.key(origin), self.key(end)) else { return false };
        if key_origin == key_end {
            return true;
        }
        visit(key_origin);
        let mut direction = end - origin;
        let length = direction.norm();
        direction /= length;
        let mut step = [0i32; 3];
        let mut t_max = [f64::MAX; 3];
        let mut t_delta = [f64::MAX; 3];
        for i in 0..3 {
            let d = direction[i];
            step[i] = if d > 0.0 {
                1
            } else if d < 0.0 {
                -1
            } else {
                0
            };
            if step[i] != 0 {
                let border = self.centre_coord(key_origin[i])
                    + f64::from((f64::from(step[i]) * self.resolution_m * 0.5) as f32);
                t_max[i] = (border - f64::from(origin[i])) / f64::from(d);
                t_delta[i] = self.resolution_m / f64::from(d.abs());
            }
        }
        let length = f64::from(length);
        let mut key = key_origin;
        loop {
            let dim = if t_max[0] < t_max[1] {
                if t_max[0] < t_max[2] { 0 } else { 2 }
            } else if t_max[1] < t_max[2] {
                1
            } else {
                2
            };
            key[dim] += step[dim];
            t_max[dim] += t_delta[dim];
            // Inaccurate stepping can walk past the end without meeting its key: stop at the length.
            if key == key_end || t_max[0].min(t_max[1]).min(t_max[2]) > length {
                return true;
            }
            visit(key);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(g: &Grid, a: [f32; 3], b: [f32; 3]) -> Vec<VoxelKey> {
        let mut out = Vec::new();
        g.ray_keys(&Point3::from(a), &Point3::from(b), |k| out.push(k));
        out
    }

    #[test]
    fn keys_floor_towards_negative_infinity() {
        let g = Grid::new(0.1);
        assert_eq!(g.key(&Point3::new(0.05, -0.05, 0.0)), Some([0, -1, 0]));
        assert_eq!(g.key(&Point3::new(-0.15, 0.15, 3276.75)), Some([-2, 1, 32_767]));
        // f32 first, as OctoMap: -0.1 is -0.100000001, in voxel -2.
        assert_eq!(g.key(&Point3::new(-0.1, 0.0, 0.0)), Some([-2, 0, 0]));
        assert_eq!(g.key(&Point3::new(0.0, 0.0, 3276.9)), None, "outside the tree");
        assert!((g.centre_coord(-1) + 0.05).abs() < 1e-12);
    }

    #[test]
    fn an_axis_ray_visits_the_voxels_before_its_end() {
        let g = Grid::new(0.1);
        let ray = keys(&g, [0.05, 0.05, 0.05], [0.55, 0.05, 0.05]);
        assert_eq!(ray, (0..5).map(|x| [x, 0, 0]).collect::<Vec<_>>());
        assert!(keys(&g, [0.01, 0.01, 0.01], [0.09, 0.02, 0.03]).is_empty(), "one voxel: no free cells");
        let back = keys(&g, [0.55, 0.05, 0.05], [0.05, 0.05, 0.05]);
        assert_eq!(back, (1..=5).rev().map(|x| [x, 0, 0]).collect::<Vec<_>>());
    }

    #[test]
    fn a_diagonal_ray_is_connected_and_ends_near_its_end() {
        let g = Grid::new(0.05);
        let (a, b) = ([0.013f32, -0.2, 1.1], [2.71f32, 1.33, -0.4]);
        let ray = keys(&g, a, b);
        assert_eq!(ray[0], g.key(&Point3::from(a)).unwrap());
        for w in ray.windows(2) {
            let d: i32 = (0..3).map(|i| (w[0][i] - w[1][i]).abs()).sum();
            assert_eq!(d, 1, "face neighbours: {w:?}");
        }
        let end = g.key(&Point3::from(b)).unwrap();
        let last = ray.last().unwrap();
        // Next to the end, or one short where rounding put the end on a border (OctoMap stops there).
        assert!((0..3).map(|i| (last[i] - end[i]).abs()).sum::<i32>() <= 2, "{last:?} {end:?}");
        assert!(!ray.contains(&end));
    }
}
