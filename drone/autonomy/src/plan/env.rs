//! What the planner plans in: the drone's shape against an environment (exact world geometry, or
//! the occupancy map with a policy for unknown space), OMPL's state validity checker and motion
//! validator, each counting its calls.

use std::cell::Cell;

use nalgebra::{Point3, Vector3};
use parry3d::math::{Pose, Vector as PVector};
use parry3d::query;
use parry3d::shape::{Capsule, Cuboid};

use super::field::DistanceField;
use crate::map::{Occupancy, OccupancyMap};
use crate::world::{Bounds, World};

/// The drone's collision shape, safety margin included by the checker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DroneShape {
    /// A sphere of this radius, m.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// A vertical capsule (a sphere swept up and down: a drone with a gimbal or legs below it),
    /// the same at every heading: rounding radius and half the segment length, m.
    Capsule {
        /// Rounding radius, m.
        radius_m: f64,
        /// Half the axis segment, m.
        half_length_m: f64,
    },
}

impl DroneShape {
    /// Radius of a sphere containing the shape, m.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Self::Sphere { radius_m } => radius_m,
            Self::Capsule { radius_m, half_length_m } => radius_m + half_length_m,
        }
    }
}

/// Unknown space in a map: free (re-checked as the map grows, the paper's semi-unknown setting) or
/// occupied (conservative).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnknownPolicy {
    /// Plan through it.
    Free,
    /// Avoid it.
    Occupied,
}

/// A box of the world prepared for fast distance queries.
#[derive(Debug, Clone)]
struct PreparedBox {
    centre: Vector3<f64>,
    /// cos and sin of -yaw (world to box).
    cos: f64,
    sin: f64,
    half: Vector3<f64>,
    /// The box for parry3d (which works in f32).
    pose: Pose,
    cuboid: Cuboid,
}

impl PreparedBox {
    #[inline]
    fn distance(&self, p: &Point3<f64>) -> f64 {
        let d = p.coords - self.centre;
        let local = Vector3::new(self.cos * d.x - self.sin * d.y, self.sin * d.x + self.cos * d.y, d.z);
        let q = local.abs() - self.half;
        q.map(|c| c.max(0.0)).norm() + q.max().min(0.0)
    }
}

/// An environment: obstacles and the flight volume.
#[derive(Debug, Clone)]
pub enum Environment {
    /// Exact world geometry (boxes, and the bounds as walls).
    World {
        /// Flight volume.
        bounds: Bounds,
        /// Obstacles.
        boxes: Vec<PreparedBoxHandle>,
    },
    /// An occupancy map.
    Map {
        /// Flight volume.
        bounds: Bounds,
        /// The map (shared: a follower applies deltas copy-on-write while a plan still reads it).
        map: std::sync::Arc<OccupancyMap>,
        /// Unknown space.
        unknown: UnknownPolicy,
        /// The distance field that bounds the map's clearance scans, built at the first query
        /// (`None`: scan without one).
        field: Option<std::sync::Arc<std::sync::OnceLock<Option<DistanceField>>>>,
    },
}

/// How far beyond the bounds the distance field reaches, m.
const FIELD_PAD_M: f64 = 1.0;

/// The map's clearance at `p` capped at `limit_m`, its scan bounded by the field: the nearest
/// occupied cube lies within [`DistanceField::scan_radius`], and farther than the centre distance
/// less a voxel diagonal.
fn field_clearance(map: &OccupancyMap, field: Option<&DistanceField>, p: &Point3<f64>, limit_m: f64) -> f64 {
    let Some((field, centre_m)) = field.and_then(|f| Some((f, f.centre_distance(map, p)?))) else {
        return map.clearance(p, limit_m).unwrap_or(limit_m);
    };
    let diagonal = map.resolution_m() * 3f64.sqrt();
    // Occupied voxels outside the field's box are not in it: the shortcut holds only where the
    // box reaches `limit_m` around `p` in every direction.
    if centre_m - diagonal > limit_m && field.reaches(p, limit_m) {
        return limit_m;
    }
    map.clearance(p, limit_m.min(centre_m + diagonal)).unwrap_or(limit_m)
}

/// Opaque prepared box (public only so `Environment` can be matched).
#[derive(Debug, Clone)]
pub struct PreparedBoxHandle(PreparedBox);

impl Environment {
    /// The exact geometry of `world`.
    pub fn world(world: &World) -> Self {
        let boxes = world
            .boxes
            .iter()
            .map(|b| {
                let yaw = b.yaw_deg.to_radians();
                let half = b.half_extents();
                PreparedBoxHandle(PreparedBox {
                    centre: Vector3::from(b.center),
                    cos: yaw.cos(),
                    sin: -yaw.sin(),
                    half,
                    pose: Pose::new(
                        PVector::new(b.center[0] as f32, b.center[1] as f32, b.center[2] as f32),
                        PVector::new(0.0, 0.0, yaw as f32),
                    ),
                    cuboid: Cuboid::new(PVector::new(half.x as f32, half.y as f32, half.z as f32)),
                })
            })
            .collect();
        Self::World { bounds: world.bounds, boxes }
    }

    /// An occupancy map with `unknown` space treated as given, inside `bounds`.
    pub fn map(map: impl Into<std::sync::Arc<OccupancyMap>>, bounds: Bounds, unknown: UnknownPolicy) -> Self {
        Self::Map { bounds, map: map.into(), unknown, field: None }
    }

    /// The same with a distance field bounding its clearance scans, built at the first query
    /// (tens of milliseconds over the plant): for the planner, which asks thousands of times;
    /// a check of one path is faster without.
    pub fn map_with_field(
        map: impl Into<std::sync::Arc<OccupancyMap>>,
        bounds: Bounds,
        unknown: UnknownPolicy,
    ) -> Self {
        Self::Map { bounds, map: map.into(), unknown, field: Some(std::sync::Arc::default()) }
    }

    /// How much nearer than the truth an obstacle may look, m: a map's voxel edge (a surface
    /// anywhere in a voxel makes all of it occupied), nothing for the exact geometry.
    pub fn quantization_m(&self) -> f64 {
        match self {
            Self::World { .. } => 0.0,
            Self::Map { map, .. } => map.resolution_m(),
        }
    }

    /// The flight volume.
    pub fn bounds(&self) -> &Bounds {
        match self {
            Self::World { bounds, .. } | Self::Map { bounds, .. } => bounds,
        }
    }

    /// Distance from `p` to the nearest obstacle, capped at `limit_m` (bounds walls not included).
    pub fn obstacle_distance(&self, p: &Point3<f64>, limit_m: f64) -> f64 {
        match self {
            Self::World { boxes, .. } => boxes.iter().map(|b| b.0.distance(p)).fold(limit_m, f64::min),
            Self::Map { map, unknown, field, bounds } => {
                let mut d = match field {
                    Some(field) if *unknown == UnknownPolicy::Free => {
                        let field = field.get_or_init(|| DistanceField::build(map, bounds, FIELD_PAD_M));
                        field_clearance(map, field.as_ref(), p, limit_m)
                    }
                    _ => map.clearance(p, limit_m).unwrap_or(limit_m),
                };
                if *unknown == UnknownPolicy::Occupied {
                    if map.state_at(p) == Occupancy::Unknown {
                        return 0.0;
                    }
                    d = d.min(map.clearance_to(p, limit_m, Occupancy::Unknown).unwrap_or(limit_m));
                }
                d
            }
        }
    }

    /// Distance from `p` to the nearest space the map has not observed within `radius_m` across
    /// and `half_height_m` up and down, capped at `radius_m` (a world is all known).
    pub fn unknown_beside(&self, p: &Point3<f64>, radius_m: f64, half_height_m: f64) -> f64 {
        match self {
            Self::World { .. } => radius_m,
            Self::Map { map, .. } => map
                .nearest_in(p, &Vector3::new(radius_m, radius_m, half_height_m), Occupancy::Unknown)
                .map_or(radius_m, |d| d.min(radius_m)),
        }
    }

    /// Distance from a capsule at `p` to the nearest world box (parry3d), capped at `limit_m`.
    fn capsule_distance(&self, p: &Point3<f64>, capsule: &Capsule, limit_m: f64) -> f64 {
        match self {
            Self::World { boxes, .. } => {
                let at = Pose::translation(p.x as f32, p.y as f32, p.z as f32);
                let reach = f64::from(capsule.half_height() + capsule.radius);
                boxes
                    .iter()
                    .filter(|b| b.0.distance(p) < limit_m + reach)
                    // parry reports 0 for shapes that overlap: count that as a collision.
                    .map(|b| match query::distance(&at, capsule, &b.0.pose, &b.0.cuboid) {
                        Ok(d) if d.distance > 0.0 => f64::from(d.distance),
                        _ => -1e-3,
                    })
                    .fold(limit_m, f64::min)
            }
            // The map's voxels against a capsule: bounded by the capsule's bounding sphere.
            Self::Map { .. } => {
                let reach = f64::from(capsule.half_height() + capsule.radius);
                self.obstacle_distance(p, limit_m + reach) - reach
            }
        }
    }
}

/// OMPL's state validity checker and motion validator for one drone shape in one environment.
#[derive(Debug)]
pub struct Validity<'a> {
    env: &'a Environment,
    shape: DroneShape,
    margin_m: f64,
    /// Motion checks: states at least a tenth of this apart, m.
    resolution_m: f64,
    state_checks: Cell<u64>,
    motion_checks: Cell<u64>,
}

impl<'a> Validity<'a> {
    /// A checker for `shape` plus `margin_m` in `env`, motions checked every `resolution_m` at most.
    pub fn new(env: &'a Environment, shape: DroneShape, margin_m: f64, resolution_m: f64) -> Self {
        Self {
            env,
            shape,
            margin_m,
            resolution_m: resolution_m.max(1e-3),
            state_checks: Cell::new(0),
            motion_checks: Cell::new(0),
        }
    }

    /// The environment.
    pub fn env(&self) -> &Environment {
        self.env
    }

    /// How far the drone's shape (with the margin) is from touching anything at `p`: negative when
    /// in collision, capped at `limit_m`. The bounds count as walls.
    pub fn clearance(&self, p: &Point3<f64>, limit_m: f64) -> f64 {
        self.state_checks.set(self.state_checks.get() + 1);
        let b = self.env.bounds();
        let reach = self.reach_m();
        let walls =
            (0..3).map(|i| (p[i] - b.min[i]).min(b.max[i] - p[i])).fold(f64::INFINITY, f64::min) - reach;
        let obstacles = match self.shape {
            DroneShape::Sphere { radius_m } => {
                self.env.obstacle_distance(p, limit_m + radius_m + self.margin_m) - radius_m - self.margin_m
            }
            DroneShape::Capsule { radius_m, half_length_m } => {
                let capsule = Capsule::new_z(half_length_m as f32, radius_m as f32);
                self.env.capsule_distance(p, &capsule, limit_m + self.margin_m) - self.margin_m
            }
        };
        walls.min(obstacles).min(limit_m)
    }

    /// How far the shape with its margin reaches from its centre, m (what the walls must leave).
    pub fn reach_m(&self) -> f64 {
        self.shape.bounding_radius() + self.margin_m
    }

    /// True if the drone fits at `p`.
    pub fn is_valid(&self, p: &Point3<f64>) -> bool {
        self.clearance(p, self.resolution_m) >= 0.0
    }

    /// Checks the straight motion `a` to `b`: `Ok(())` if every state on it is valid, else the last
    /// valid state before the first invalid one (`a` itself if `a` is invalid). Steps by the
    /// clearance (a shape that far from everything cannot collide before it moves that far), and by
    /// a tenth of the resolution at least, so a motion grazing an obstacle may dip into it by that
    /// much at most (the safety margin covers it).
    pub fn check_motion(&self, a: &Point3<f64>, b: &Point3<f64>) -> Result<(), Point3<f64>> {
        self.motion_checks.set(self.motion_checks.get() + 1);
        let length = (b - a).norm();
        let dir = if length > 0.0 { (b - a) / length } else { Vector3::zeros() };
        let (mut t, mut last_valid) = (0.0f64, *a);
        loop {
            let p = a + dir * t.min(length);
            let c = self.clearance(&p, length - t + self.resolution_m);
            if c < 0.0 {
                return Err(last_valid);
            }
            last_valid = p;
            if t >= length {
                return Ok(());
            }
            t += c.max(self.resolution_m / 10.0).min(length - t).max(1e-6);
        }
    }

    /// True if the straight motion is valid.
    pub fn motion_valid(&self, a: &Point3<f64>, b: &Point3<f64>) -> bool {
        self.check_motion(a, b).is_ok()
    }

    /// (state checks, motion checks) so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.state_checks.get(), self.motion_checks.get())
    }
}
