//! A Euclidean distance field over the occupancy map's voxel centres, built once per planning
//! environment (Felzenszwalb and Huttenlocher's separable squared-distance transform: three passes
//! of a lower envelope of parabolas, linear in the voxels).
//!
//! The planner asks for the clearance of a point out to long ranges (a motion check steps by it),
//! and the map's own answer scans every voxel in a box of that size. The field bounds the scan: the
//! nearest occupied cube to a point lies within the field's centre distance plus one voxel
//! diagonal, so the exact scan needs that radius only, and none at all when the obstacle is beyond
//! the range asked for. The answers are the map's own, to the last bit; only faster.

use nalgebra::Point3;

use crate::map::{OccupancyMap, VoxelKey};
use crate::world::Bounds;

/// Squared centre distances, in voxels, over a box of voxel keys.
#[derive(Debug, Clone)]
pub struct DistanceField {
    lo: VoxelKey,
    dims: [usize; 3],
    resolution_m: f64,
    d2: Vec<f32>,
}

/// "No occupied voxel in the box" (larger than any squared distance in it).
const FAR: f32 = 1e12;

/// One row's squared distance transform in place (`f` holds 0 at sites, `FAR` elsewhere, or the
/// previous pass's values); `v` and `z` are scratch of at least `f.len()` and `f.len() + 1`.
fn transform_row(f: &mut [f32], out: &mut [f32], v: &mut [usize], z: &mut [f32]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0;
    v[0] = 0;
    z[0] = f32::NEG_INFINITY;
    z[1] = f32::INFINITY;
    let sq = |q: usize| (q * q) as f32;
    // The lower envelope of the parabolas rooted at each q; z[0] = -inf ends every pop.
    for q in 1..n {
        let mut s;
        loop {
            let p = v[k];
            s = ((f[q] + sq(q)) - (f[p] + sq(p))) / (2.0 * (q as f32 - p as f32));
            if s > z[k] {
                break;
            }
            k -= 1;
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f32::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f32 {
            k += 1;
        }
        let d = q as f32 - v[k] as f32;
        *o = d * d + f[v[k]];
    }
    f.copy_from_slice(&out[..n]);
}

impl DistanceField {
    /// The field of `map`'s occupied voxels over `bounds` grown by `pad_m` (occupied voxels
    /// outside that box are not seen: pad by the largest clearance that matters).
    pub fn build(map: &OccupancyMap, bounds: &Bounds, pad_m: f64) -> Option<Self> {
        let g = map.grid();
        let lo_p = Point3::from(bounds.min) - nalgebra::Vector3::repeat(pad_m);
        let hi_p = Point3::from(bounds.max) + nalgebra::Vector3::repeat(pad_m);
        let (lo, hi) = (g.key_f64(&lo_p)?, g.key_f64(&hi_p)?);
        let dims = [0, 1, 2].map(|i| usize::try_from(hi[i] - lo[i] + 1).unwrap_or(0));
        let cells = dims.iter().product::<usize>();
        if cells == 0 || cells > 64_000_000 {
            return None;
        }
        let mut d2 = vec![FAR; cells];
        let index = |k: &VoxelKey| {
            let r = [0, 1, 2].map(|i| usize::try_from(k[i] - lo[i]).ok().filter(|&v| v < dims[i]));
            Some(r[0]? + dims[0] * (r[1]? + dims[1] * r[2]?))
        };
        for c in map.occupied_in_box(&lo_p, &hi_p) {
            if let Some(i) = g.key_f64(&c).as_ref().and_then(index) {
                d2[i] = 0.0;
            }
        }
        let longest = dims.iter().copied().max().unwrap_or(0);
        let (mut row, mut out) = (vec![0.0f32; longest], vec![0.0f32; longest]);
        let (mut v, mut z) = (vec![0usize; longest], vec![0.0f32; longest + 1]);
        let strides = [1, dims[0], dims[0] * dims[1]];
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let n = dims[axis];
            for j in 0..dims[a] {
                for k in 0..dims[b] {
                    let base = j * strides[a] + k * strides[b];
                    for (q, r) in row.iter_mut().enumerate().take(n) {
                        *r = d2[base + q * strides[axis]];
                    }
                    transform_row(&mut row[..n], &mut out, &mut v, &mut z);
                    for (q, r) in row.iter().enumerate().take(n) {
                        d2[base + q * strides[axis]] = *r;
                    }
                }
            }
        }
        Some(Self { lo, dims, resolution_m: map.resolution_m(), d2 })
    }

    /// Distance from the centre of the voxel holding `p` to the nearest occupied voxel centre, m
    /// (infinite if none in the box); `None` outside the box.
    pub fn centre_distance(&self, map: &OccupancyMap, p: &Point3<f64>) -> Option<f64> {
        let k = map.grid().key_f64(p)?;
        let r = [0, 1, 2].map(|i| usize::try_from(k[i] - self.lo[i]).ok().filter(|&v| v < self.dims[i]));
        let d2 = self.d2[r[0]? + self.dims[0] * (r[1]? + self.dims[1] * r[2]?)];
        Some(if d2 >= FAR { f64::INFINITY } else { f64::from(d2).sqrt() * self.resolution_m })
    }

    /// True if the box covers every point within `radius_m` of `p`.
    pub fn reaches(&self, p: &Point3<f64>, radius_m: f64) -> bool {
        (0..3).all(|i| {
            let lo = f64::from(self.lo[i]) * self.resolution_m;
            let hi = (f64::from(self.lo[i]) + self.dims[i] as f64) * self.resolution_m;
            p[i] - radius_m >= lo && p[i] + radius_m <= hi
        })
    }

    /// How far around `p` the exact scan must look for the nearest occupied cube: the centre
    /// distance plus a voxel diagonal (the nearest centre is at most half a diagonal farther from
    /// `p` than from its voxel's centre, and the cube another half nearer), m.
    pub fn scan_radius(&self, map: &OccupancyMap, p: &Point3<f64>) -> Option<f64> {
        self.centre_distance(map, p).map(|d| d + self.resolution_m * 3f64.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapParams;

    #[test]
    fn the_transform_matches_brute_force() {
        let mut map = OccupancyMap::new(MapParams { resolution_m: 0.1, ..MapParams::default() }).unwrap();
        // A few hits from one origin: occupied voxels scattered on a wall and a post.
        let origin = Point3::new(0.05f32, 0.05, 1.05);
        let hits: Vec<Point3<f32>> = (0..40)
            .map(|i| Point3::new(2.05, -1.0 + 0.05 * i as f32, 1.05 + 0.1 * (i % 5) as f32))
            .chain((0..10).map(|i| Point3::new(1.05, 0.95, 0.55 + 0.1 * i as f32)))
            .collect();
        for _ in 0..3 {
            map.insert_scan(&origin, &hits);
        }
        let bounds = Bounds { min: [-1.0, -1.5, 0.0], max: [3.0, 1.5, 2.5] };
        let field = DistanceField::build(&map, &bounds, 0.5).unwrap();
        let occupied = map.occupied_in_box(&Point3::new(-2.0, -2.0, -1.0), &Point3::new(4.0, 2.0, 3.0));
        assert!(occupied.len() > 20);
        for p in [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(1.9, 0.1, 1.2),
            Point3::new(1.0, 1.4, 2.4),
            Point3::new(-0.9, -1.4, 0.1),
        ] {
            let centre = map.grid().centre(&map.grid().key_f64(&p).unwrap());
            let want = occupied.iter().map(|c| (c - centre).norm()).fold(f64::INFINITY, f64::min);
            let got = field.centre_distance(&map, &p).unwrap();
            assert!((got - want).abs() < 1e-4, "at {p}: {got} against {want}");
            // The exact clearance lies within the scan radius.
            let exact = map.clearance(&p, 10.0).unwrap();
            assert!(exact <= field.scan_radius(&map, &p).unwrap() + 1e-9);
        }
        assert!(field.centre_distance(&map, &Point3::new(9.0, 0.0, 1.0)).is_none(), "outside the box");
    }

    #[test]
    fn the_environment_answers_as_the_map_does() {
        use rand::{Rng, SeedableRng};
        let mut map = OccupancyMap::new(MapParams { resolution_m: 0.1, ..MapParams::default() }).unwrap();
        let origin = Point3::new(0.05f32, 0.05, 1.05);
        let hits: Vec<Point3<f32>> =
            (0..200).map(|i| Point3::new(2.55, -2.0 + 0.02 * i as f32, 0.3 + 0.01 * i as f32)).collect();
        map.insert_scan(&origin, &hits);
        map.insert_scan(&origin, &hits);
        // Bounds that cut through the wall: voxels outside the field's box still count.
        let bounds = Bounds { min: [-1.0, -1.0, 0.0], max: [2.0, 1.0, 2.5] };
        let env = crate::plan::env::Environment::map_with_field(
            map.clone(),
            bounds,
            crate::plan::env::UnknownPolicy::Free,
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..3000 {
            let p = Point3::new(
                rng.random_range(-1.5..3.5),
                rng.random_range(-2.5..2.5),
                rng.random_range(0.0..3.0),
            );
            let limit = rng.random_range(0.05..6.0);
            let want = map.clearance(&p, limit).unwrap_or(limit);
            assert_eq!(env.obstacle_distance(&p, limit), want, "at {p} within {limit}");
        }
    }
}
