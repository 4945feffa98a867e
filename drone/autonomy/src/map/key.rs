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

/// Cells per side of a voxel face across a ray, for the one-ray-per-sub-voxel insertion (3 main
/// axes x 4 cells: 12 flags, they fit a 16-bit mark beside its 2 state bits).
pub const SUBVOXELS_ACROSS: u8 = 2;
const _: () = assert!(SUBVOXELS_ACROSS == 2, "key_and_subvoxel splits each axis in halves");

/// A voxel key packed in one word, 21 bits per axis (x lowest), each offset to be non-negative:
/// the ray walk steps, compares and splits it with single integer operations.
pub type PackedKey = u64;

const FIELD_BITS: u32 = 21;
const FIELD_OFFSET: i64 = 1 << 20;
const FIELD_MASK: u64 = (1 << FIELD_BITS) - 1;

/// Packs a key (every key of OctoMap's range fits).
#[inline]
pub fn pack(k: &VoxelKey) -> PackedKey {
    let f = |v: i32| ((i64::from(v) + FIELD_OFFSET) as u64) & FIELD_MASK;
    f(k[0]) | (f(k[1]) << FIELD_BITS) | (f(k[2]) << (2 * FIELD_BITS))
}

/// The key of a packed key.
#[inline]
pub fn unpack(p: PackedKey) -> VoxelKey {
    let f = |shift: u32| (((p >> shift) & FIELD_MASK) as i64 - FIELD_OFFSET) as i32;
    [f(0), f(FIELD_BITS), f(2 * FIELD_BITS)]
}

/// What adding one step along `axis` in direction `sign` adds to a packed key (wrapping).
#[inline]
pub fn packed_step(axis: usize, sign: i32) -> u64 {
    let unit = 1u64 << (FIELD_BITS * axis as u32);
    if sign >= 0 { unit } else { unit.wrapping_neg() }
}

/// The axis a direction moves along most (x on ties, then y).
#[inline]
fn main_axis(d: &nalgebra::Vector3<f32>) -> usize {
    let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
    if ax >= ay && ax >= az {
        0
    } else if ay >= az {
        1
    } else {
        2
    }
}

/// Which part of its voxel a point lies in across a ray along `main`: the voxel's face across the
/// main axis cut into `SUBVOXELS_ACROSS`^2 cells, numbered per main axis (12 in all, they fit a
/// 16-bit mark beside its 2 state bits). By main axis and which half of the voxel the point is in
/// along x, y, z (bits 0-2): the halves of the two other axes, the first after the main axis in
/// x-y-z order counting double.
const SUBVOXEL_OF: [[u8; 8]; 3] = {
    let mut table = [[0; 8]; 3];
    let mut main = 0;
    while main < 3 {
        let mut halves = 0;
        while halves < 8 {
            let (a, b) = ((main + 1) % 3, (main + 2) % 3);
            let (half_a, half_b) = (((halves >> a) & 1) as u8, ((halves >> b) & 1) as u8);
            table[main][halves] = main as u8 * 4 + half_a * 2 + half_b;
            halves += 1;
        }
        main += 1;
    }
    table
};

/// `floor(x)` for `|x| < 2^31`, without the range checks of a saturating `as i32` (the caller
/// has made them): adding 1.5 * 2^52 leaves `x` rounded to the nearest integer in the low bits of
/// the sum, and subtracting it back says whether that rounded up.
#[inline]
fn floor_small(x: f64) -> i32 {
    const ROUNDER: f64 = 6_755_399_441_055_744.0;
    let sum = x + ROUNDER;
    let nearest = sum.to_bits() as i32;
    // Wrapping: callers may floor what they then ignore (`NearKeys::batch`: points beyond range).
    nearest.wrapping_sub(i32::from(sum - ROUNDER > x))
}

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

    /// The key of a coordinate, or `None` outside OctoMap's key range (the tree could not hold it)
    /// or for NaN.
    #[inline]
    pub fn key_of_coord(&self, coord: f64) -> Option<i32> {
        self.half_key(coord).map(|h| h >> 1)
    }

    /// `floor(2 * coord / resolution)`: the key in all bits but the lowest, which says which half
    /// of its voxel the coordinate lies in. One floor gives both, exactly (doubling is exact, and
    /// `floor(2s) >> 1 == floor(s)`). `None` outside the key range or for NaN.
    #[inline]
    fn half_key(&self, coord: f64) -> Option<i32> {
        let scaled = self.factor * coord;
        // `floor(scaled)` is in the range exactly when `scaled` is; NaN fails both tests.
        let limit = f64::from(OCTOMAP_KEY_OFFSET);
        if !(scaled >= -limit && scaled < limit) {
            return None;
        }
        Some(floor_small(2.0 * scaled))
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

    /// The packed key of a point seen from `origin`, and which part of its voxel it lies in across
    /// the ray (`SUBVOXEL_OF`): points along the ray share their path; points beside each other do
    /// not quite.
    #[inline]
    pub fn key_and_subvoxel(&self, origin: &Point3<f32>, p: &Point3<f32>) -> Option<(PackedKey, u8)> {
        let h =
            [self.half_key(f64::from(p.x))?, self.half_key(f64::from(p.y))?, self.half_key(f64::from(p.z))?];
        let halves = (h[0] & 1) | ((h[1] & 1) << 1) | ((h[2] & 1) << 2);
        let sub = SUBVOXEL_OF[main_axis(&(p - origin))][halves as usize];
        Some((pack(&[h[0] >> 1, h[1] >> 1, h[2] >> 1]), sub))
    }

    /// Keys of the points within `range_m` of `origin`, or `None` when some such point could be
    /// too large for the fast floor (or `origin` or the range is not finite).
    pub fn near(&self, origin: &Point3<f32>, range_m: f64) -> Option<NearKeys> {
        // Far below 2^51, where `floor_small` stops being exact; NaN fails the test.
        let fits = |c: f32| (f64::from(c).abs() + range_m) * self.factor < (1u64 << 40) as f64;
        (range_m >= 0.0 && fits(origin.x) && fits(origin.y) && fits(origin.z))
            .then_some(NearKeys { twice_factor: 2.0 * self.factor })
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
    pub fn ray_keys(&self, origin: &Point3<f32>, end: &Point3<f32>, mut visit: impl FnMut(VoxelKey)) -> bool {
        self.ray_walk(origin, end, |p| visit(unpack(p)))
    }

    /// `ray_keys` with packed keys: the insertion's hot loop.
    #[inline]
    pub fn ray_walk(
        &self,
        origin: &Point3<f32>,
        end: &Point3<f32>,
        mut visit: impl FnMut(PackedKey),
    ) -> bool {
        let (Some(key_origin), Some(key_end)) = (self.key(origin), self.key(end)) else { return false };
        if key_origin == key_end {
            return true;
        }
        let mut key = pack(&key_origin);
        let end_key = pack(&key_end);
        visit(key);
        let mut direction = end - origin;
        let length = direction.norm();
        direction /= length;
        let mut step = [0u64; 3];
        let mut t_max = [f64::MAX; 3];
        let mut t_delta = [f64::MAX; 3];
        for i in 0..3 {
            let d = direction[i];
            if d != 0.0 {
                let sign = if d > 0.0 { 1 } else { -1 };
                step[i] = packed_step(i, sign);
                // OctoMap adds the half voxel rounded to f32 to a border computed in f64.
                let border = self.centre_coord(key_origin[i])
                    + f64::from((f64::from(sign) * self.resolution_m * 0.5) as f32);
                t_max[i] = (border - f64::from(origin[i])) / f64::from(d);
                t_delta[i] = self.resolution_m / f64::from(d.abs());
            }
        }
        let length = f64::from(length);
        // Three scalars rather than arrays indexed by the axis: an indexed store and reload here is
        // a store-forwarding wait on every step.
        let ([sx, sy, sz], [dx, dy, dz]) = (step, t_delta);
        let [mut tx, mut ty, mut tz] = t_max;
        loop {
            // OctoMap's choice: x if strictly smallest, else y if smaller than z, else z.
            // (Never NaN: finite, or f64::MAX on an axis the ray does not move along.)
            if tx < ty && tx < tz {
                key = key.wrapping_add(sx);
                tx += dx;
            } else if tx >= ty && ty < tz {
                key = key.wrapping_add(sy);
                ty += dy;
            } else {
                key = key.wrapping_add(sz);
                tz += dz;
            }
            // Inaccurate stepping can walk past the end without meeting its key: stop at the length.
            if key == end_key || (tx > length && ty > length && tz > length) {
                return true;
            }
            visit(key);
        }
    }

    /// Backward ray walks from `origin`, what depends on it alone computed once; `None` when it is
    /// outside the key range.
    pub fn rays_from(&self, origin: &Point3<f32>) -> Option<RaysFrom> {
        let key = self.key(origin)?;
        let mut border = [[0.0; 2]; 3];
        for (i, b) in border.iter_mut().enumerate() {
            for (s, sign) in [-1.0, 1.0].into_iter().enumerate() {
                // As `ray_walk`: the half voxel rounded to f32 added to a border in f64.
                b[s] = self.centre_coord(key[i]) + f64::from((sign * self.resolution_m * 0.5) as f32)
                    - f64::from(origin[i]);
            }
        }
        Some(RaysFrom { grid: *self, origin: *origin, key, border })
    }
}

/// Rays from one origin walked back from their ends: the insertion's hot loop (every ray of a scan
/// starts at the sensor).
#[derive(Debug, Clone, Copy)]
pub struct RaysFrom {
    grid: Grid,
    origin: Point3<f32>,
    /// The origin's key.
    key: VoxelKey,
    /// Per axis, per direction (decreasing, increasing): from the origin to the border of its
    /// voxel the ray crosses first, m.
    border: [[f64; 2]; 3],
}

impl RaysFrom {
    /// The voxels of `ray_walk(origin, end)` from the end back towards the origin, until `visit`
    /// says stop (returns true): the walk of a ray whose near part other rays of the scan have
    /// already walked. The crossing times are computed in closed form from the origin's borders,
    /// so the voxels are OctoMap's but where its accumulated rounding breaks a tie the other way.
    /// Returns false (visiting nothing) when `end` is outside the key range.
    #[inline]
    pub fn walk_back(&self, end: &Point3<f32>, visit: impl FnMut(PackedKey) -> bool) -> bool {
        self.walk_back_with(end, &mut VisitKeys(visit))
    }

    /// `walk_back` telling `visit` which axis each step is along.
    #[inline]
    pub fn walk_back_with(&self, end: &Point3<f32>, visit: &mut impl BackWalk) -> bool {
        let Some(key_end) = self.grid.key(end) else { return false };
        let direction = end - self.origin;
        let length = direction.norm();
        let mut key = pack(&key_end);
        // Per axis: the step back, the distance (along the ray, m) at which the forward walk
        // entered the current voxel's slab of that axis, the slab thickness along the ray, and a
        // distance below which the entry means the walk is back in the origin's slab (half a slab
        // short of its first border: far from the rounding of the repeated subtractions).
        let mut sign = [0i32; 3];
        let mut entry = [f64::MIN; 3];
        let mut spacing = [0.0f64; 3];
        let mut last = [0.0f64; 3];
        let mut steps = 0;
        for i in 0..3 {
            let d = f64::from(direction[i] / length);
            let left = (key_end[i] - self.key[i]).abs();
            if d != 0.0 && left > 0 {
                sign[i] = if d > 0.0 { -1 } else { 1 };
                spacing[i] = self.grid.resolution_m / d.abs();
                let first = self.border[i][usize::from(d > 0.0)] / d;
                entry[i] = first + f64::from(left - 1) * spacing[i];
                last[i] = first - 0.5 * spacing[i];
                steps += left;
            }
        }
        visit.start(key, sign);
        let [sx, sy, sz] = [0, 1, 2].map(|i| packed_step(i, sign[i]));
        let [dx, dy, dz] = spacing;
        let [lx, ly, lz] = last;
        let [mut ex, mut ey, mut ez] = entry;
        for _ in 0..steps {
            // Back across the border crossed last going forward (on a tie OctoMap steps y before
            // x and z before both, so back along x first, then y). An axis back in the origin's
            // slab is out of the race (once per axis and ray: a branch, cheaper than a select).
            // The axis is a branch too, though it is the walk's most mispredicted one: a race
            // chosen with selects (crossings in 2^-40 m fixed point, the same voxels) cut
            // callgrind's mispredicts from 9.5 M to 2.7-4.1 M per 20 frames but took 1.24-1.29 G
            // instructions against 0.84 G (dynamic axis: per-axis state no longer in registers,
            // and a block lookup on every step or a crossing branch as hard to predict), and was
            // no faster.
            let stop = if ex >= ey && ex >= ez {
                key = key.wrapping_add(sx);
                ex -= dx;
                if ex < lx {
                    std::hint::cold_path();
                    ex = f64::MIN;
                }
                visit.step::<0>(key)
            } else if ey >= ez {
                key = key.wrapping_add(sy);
                ey -= dy;
                if ey < ly {
                    std::hint::cold_path();
                    ey = f64::MIN;
                }
                visit.step::<1>(key)
            } else {
                key = key.wrapping_add(sz);
                ez -= dz;
                if ez < lz {
                    std::hint::cold_path();
                    ez = f64::MIN;
                }
                visit.step::<2>(key)
            };
            if stop {
                break;
            }
        }
        true
    }
}

/// What a backward walk (`RaysFrom::walk_back_with`) tells as it goes: a visitor that follows the
/// axis of each step can keep its own position (a voxel's index in its block) by steps too.
pub trait BackWalk {
    /// The walk starts in the voxel of the ray's end (not visited: the forward walk excludes it)
    /// and steps along each axis by `sign` (-1, 1, or 0 where it does not move along the axis).
    fn start(&mut self, end: PackedKey, sign: [i32; 3]);
    /// The walk stepped along `AXIS` into `key`; true stops it.
    fn step<const AXIS: usize>(&mut self, key: PackedKey) -> bool;
}

/// `Grid::key_and_subvoxel` for points within a range of one origin (`Grid::near`): no such
/// point is NaN or too large to floor, so the key range is checked once, on the integers, and the
/// packed key is built without masks. The insertion's hit pass.
#[derive(Debug, Clone, Copy)]
pub struct NearKeys {
    /// `2 / resolution` (doubling is exact: `floor` of it is `Grid::half_key`'s).
    twice_factor: f64,
}

/// `NearKeys` offsets each half key by this, to be non-negative inside the key range.
const HALF_KEY_OFFSET: i32 = 2 * OCTOMAP_KEY_OFFSET;
/// ... and below this.
const HALF_KEY_LIMIT: u32 = 2 * HALF_KEY_OFFSET as u32;
/// What turns a key plus `OCTOMAP_KEY_OFFSET` into its packed field, on all three fields at once.
const PACKED_FROM_OCTOMAP: u64 = {
    let field = (FIELD_OFFSET - OCTOMAP_KEY_OFFSET as i64) as u64;
    field | (field << FIELD_BITS) | (field << (2 * FIELD_BITS))
};

/// Points per `PointKeys` batch.
pub const BATCH_POINTS: usize = 256;

/// What the hit pass needs of a batch of points: per point, where it lies (`HIT`, `BEYOND`,
/// `OFF_GRID`), and for a hit its packed key and sub-voxel. Structure of arrays, so that
/// `NearKeys::batch` fills it without branches (vectorised).
pub struct PointKeys {
    /// `HIT`, `BEYOND`, `OFF_GRID` or `NO_POINT`.
    pub kind: [u8; BATCH_POINTS],
    /// The packed key of a hit.
    pub packed: [PackedKey; BATCH_POINTS],
    /// The sub-voxel of a hit (`Grid::key_and_subvoxel`).
    pub sub: [u8; BATCH_POINTS],
    /// The squared distance from the origin, summed in `f32` (NaN for no point).
    pub d_sq: [f32; BATCH_POINTS],
}

/// Within the range, with a key.
pub const HIT: u8 = 0;
/// Beyond the range (or NaN).
pub const BEYOND: u8 = 1;
/// Within the range but outside OctoMap's key range.
pub const OFF_GRID: u8 = 2;
/// No point: a coordinate is NaN (an organized scan's pixel without a reading).
pub const NO_POINT: u8 = 3;

impl Default for PointKeys {
    fn default() -> Self {
        Self {
            kind: [HIT; BATCH_POINTS],
            packed: [0; BATCH_POINTS],
            sub: [0; BATCH_POINTS],
            d_sq: [0.0; BATCH_POINTS],
        }
    }
}

impl NearKeys {
    /// The packed key and sub-voxel of `p`, `offset` (`p - origin`) away from the origin, or
    /// `None` outside the key range: equal to `Grid::key_and_subvoxel(origin, p)`.
    #[inline]
    pub fn key_and_subvoxel(
        &self,
        offset: &nalgebra::Vector3<f32>,
        p: &Point3<f32>,
    ) -> Option<(PackedKey, u8)> {
        let (packed, sub, on_grid) = self.key_parts(offset, p);
        on_grid.then_some((packed, sub))
    }

    /// `key_and_subvoxel` without a branch: the key and sub-voxel (meaningless off the grid), and
    /// whether the point is on it.
    #[inline]
    fn key_parts(self, offset: &nalgebra::Vector3<f32>, p: &Point3<f32>) -> (PackedKey, u8, bool) {
        let h = |c: f32| floor_small(self.twice_factor * f64::from(c)).wrapping_add(HALF_KEY_OFFSET);
        let (x, y, z) = (h(p.x), h(p.y), h(p.z));
        // One test for the three: a negative one sets the top bit.
        let on_grid = ((x | y | z) as u32) < HALF_KEY_LIMIT;
        let (hx, hy, hz) = ((x & 1) as u8, (y & 1) as u8, (z & 1) as u8);
        // `SUBVOXEL_OF` in arithmetic and selects (a table lookup does not vectorise).
        let (ax, ay, az) = (offset.x.abs(), offset.y.abs(), offset.z.abs());
        let sub = if ax >= ay && ax >= az {
            hy * 2 + hz
        } else if ay >= az {
            4 + hz * 2 + hx
        } else {
            8 + hx * 2 + hy
        };
        let field = |h: i32| ((h >> 1) as u32) as u64;
        let packed = (field(x) | (field(y) << FIELD_BITS) | (field(z) << (2 * FIELD_BITS)))
            .wrapping_add(PACKED_FROM_OCTOMAP);
        (packed, sub, on_grid)
    }

    /// Fills `out` for `points` (at most `BATCH_POINTS`) seen from `origin`: within range when
    /// the squared distance, summed in `f32` and compared in `f64` as OctoMap does, is at most
    /// `range_sq`.
    pub fn batch(&self, origin: &Point3<f32>, range_sq: f64, points: &[Point3<f32>], out: &mut PointKeys) {
        for (i, p) in points.iter().enumerate().take(BATCH_POINTS) {
            let d = p - origin;
            let d_sq = d.x * d.x + d.y * d.y + d.z * d.z;
            let within = f64::from(d_sq) <= range_sq;
            let (packed, sub, on_grid) = self.key_parts(&d, p);
            out.kind[i] = if d_sq.is_nan() {
                NO_POINT
            } else if !within {
                BEYOND
            } else if on_grid {
                HIT
            } else {
                OFF_GRID
            };
            out.packed[i] = packed;
            out.sub[i] = sub;
            out.d_sq[i] = d_sq;
        }
    }
}

/// A backward walk's keys to a closure.
struct VisitKeys<F>(F);

impl<F: FnMut(PackedKey) -> bool> BackWalk for VisitKeys<F> {
    fn start(&mut self, _: PackedKey, _: [i32; 3]) {}

    #[inline]
    fn step<const AXIS: usize>(&mut self, key: PackedKey) -> bool {
        (self.0)(key)
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::*;

    fn keys(g: &Grid, a: [f32; 3], b: [f32; 3]) -> Vec<VoxelKey> {
        let mut out = Vec::new();
        g.ray_keys(&Point3::from(a), &Point3::from(b), |k| out.push(k));
        out
    }

    #[test]
    fn packed_keys_round_trip_and_step() {
        for k in [[0, 0, 0], [-32_768, 32_767, -1], [5, -7, 9]] {
            assert_eq!(unpack(pack(&k)), k);
        }
        assert_eq!(unpack(pack(&[0, -1, 3]).wrapping_add(packed_step(1, -1))), [0, -2, 3]);
        assert_eq!(unpack(pack(&[-1, 0, 0]).wrapping_add(packed_step(0, 1))), [0, 0, 0]);
    }

    #[test]
    fn keys_floor_towards_negative_infinity() {
        let g = Grid::new(0.1);
        assert_eq!(g.key(&Point3::new(0.05, -0.05, 0.0)), Some([0, -1, 0]));
        assert_eq!(g.key(&Point3::new(-0.15, 0.15, 3276.75)), Some([-2, 1, 32_767]));
        // f32 first, as OctoMap: -0.1 is -0.100000001, in voxel -2.
        assert_eq!(g.key(&Point3::new(-0.1, 0.0, 0.0)), Some([-2, 0, 0]));
        assert_eq!(g.key(&Point3::new(0.0, 0.0, 3276.9)), None, "outside the tree");
        assert_eq!(g.key_of_coord(-3276.8), Some(-32_768), "the lowest key");
        assert_eq!(g.key_of_coord(f64::NAN), None, "NaN has no voxel");
        assert_eq!(g.key_and_subvoxel(&Point3::origin(), &Point3::new(f32::NAN, 0.0, 0.0)), None);
        assert!((g.centre_coord(-1) + 0.05).abs() < 1e-12);
    }

    #[test]
    fn floor_small_is_floor() {
        for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 65_535.999, -65_536.0, 1e-300, -1e-300] {
            assert_eq!(floor_small(x), x.floor() as i32, "{x}");
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100_000 {
            let x = rng.random_range(-70_000.0..70_000.0f64);
            assert_eq!(floor_small(x), x.floor() as i32, "{x}");
        }
    }

    #[test]
    fn point_keys_are_floors_of_the_scaled_coordinates() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for resolution_m in [0.05, 0.1, 0.2] {
            let g = Grid::new(resolution_m);
            let origin = Point3::new(0.3f32, -0.2, 1.1);
            for _ in 0..200_000 {
                let p = Point3::new(
                    rng.random_range(-30.0..30.0f32),
                    rng.random_range(-30.0..30.0f32),
                    rng.random_range(-5.0..10.0f32),
                );
                let floor = |c: f32| (g.factor * f64::from(c)).floor() as i32;
                let want = [floor(p.x), floor(p.y), floor(p.z)];
                assert_eq!(g.key(&p), Some(want), "{p}");
                assert_eq!(g.key_and_subvoxel(&origin, &p).map(|(k, _)| unpack(k)), Some(want), "{p}");
            }
        }
    }

    #[test]
    fn near_keys_are_the_checked_keys() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for resolution_m in [0.05, 0.1, 0.2] {
            let g = Grid::new(resolution_m);
            // Near the top and the bottom of the key range, so some points fall outside it.
            let top = f32::from(i16::MAX) * resolution_m as f32;
            for origin in [Point3::new(0.3f32, -0.2, 1.1), Point3::new(top - 2.0, 1.0, -top + 2.0)] {
                let near = g.near(&origin, 8.0).unwrap();
                for _ in 0..100_000 {
                    let p = origin + nalgebra::Vector3::from_fn(|_, _| rng.random_range(-8.0..8.0f32));
                    assert_eq!(
                        near.key_and_subvoxel(&(p - origin), &p),
                        g.key_and_subvoxel(&origin, &p),
                        "{p}"
                    );
                }
                // A batch: the same keys, and where each point lies.
                let mut points: Vec<Point3<f32>> = (0..BATCH_POINTS - 3)
                    .map(|_| origin + nalgebra::Vector3::from_fn(|_, _| rng.random_range(-6.0..6.0f32)))
                    .collect();
                points.extend([Point3::new(f32::NAN, 0.0, 0.0), Point3::new(1e30, 0.0, 0.0), origin]);
                let mut keys = PointKeys::default();
                near.batch(&origin, 25.0, &points, &mut keys);
                for (i, p) in points.iter().enumerate() {
                    let d = p - origin;
                    let within = f64::from(d.x * d.x + d.y * d.y + d.z * d.z) <= 25.0;
                    let kind = match g.key_and_subvoxel(&origin, p) {
                        _ if d.x.is_nan() => NO_POINT,
                        _ if !within => BEYOND,
                        None => OFF_GRID,
                        Some(hit) => {
                            assert_eq!((keys.packed[i], keys.sub[i]), hit, "{p}");
                            HIT
                        }
                    };
                    assert_eq!(keys.kind[i], kind, "{p}");
                }
            }
        }
        let g = Grid::new(0.1);
        assert!(g.near(&Point3::new(f32::NAN, 0.0, 0.0), 8.0).is_none());
        assert!(g.near(&Point3::origin(), f64::INFINITY).is_none());
        assert!(g.near(&Point3::origin(), -1.0).is_none(), "no range: points may be anywhere");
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

    #[test]
    fn the_backward_walk_visits_the_forward_walk_reversed() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut differ = 0;
        for n in 0..2000 {
            let g = Grid::new(if n % 2 == 0 { 0.1 } else { 0.05 });
            let mut point = || {
                Point3::new(
                    rng.random_range(-4.0..4.0f32),
                    rng.random_range(-4.0..4.0),
                    rng.random_range(-1.0..3.0),
                )
            };
            let (a, b) = (point(), point());
            let forward = keys(&g, a.into(), b.into());
            let mut back = Vec::new();
            let rays = g.rays_from(&a).unwrap();
            assert!(rays.walk_back(&b, |k| {
                back.push(unpack(k));
                false
            }));
            back.reverse();
            if back != forward {
                differ += 1;
            }
            let mut first = None;
            rays.walk_back(&b, |k| first.replace(k).is_none());
            assert_eq!(first.map(unpack), forward.last().copied(), "stops when told");
        }
        // Only where the forward walk's accumulated rounding breaks a near-tie differently.
        assert!(differ <= 2, "{differ} of 2000 rays differ");
    }
}
