//! Never into unseen space: planning may count unknown space as passable (most of a hall is unknown
//! when the drone plans through it), but the drone only flies where its map knows the way to be
//! free as far as it would need to stop. [`unseen_ahead`] finds the first point of a trajectory,
//! within the stopping distance from where the drone is, whose voxel the map has never observed;
//! the navigator then stops short of it, turns its camera there, and lets the map see.

use nalgebra::Point3;
use uav_autonomy::map::{Occupancy, OccupancyMap};
use uav_autonomy::plan::trajectory::Trajectory;

/// The way must be known this far beyond the stopping distance, m (a voxel: the drone stops on a
/// known voxel, not at the edge of an unknown one).
pub const SEEN_BEYOND_M: f64 = 0.1;
/// Space within this of where the drone is counts as known free: the drone is in it (a voxel
/// straight above or below the camera is never in its view, and climbing into it is no risk), m.
pub const BODY_M: f64 = 0.15;
/// The trajectory is sampled this often ahead, s.
const STEP_S: f64 = 0.05;
/// Beyond the time to stop, how far ahead in time the check looks, s: a turn on the spot does not
/// move the drone, and what lies past it is only seen once the turn is done.
const AHEAD_S: f64 = 0.5;

/// What the navigator did about unseen space ahead, over its flights.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeenReport {
    /// Times it stopped short of unseen space.
    pub stops: u32,
    /// Of those, times it turned its camera towards it first (it lay outside the field of view).
    pub looks: u32,
    /// Times a point stayed unseen after it stopped and looked (below or above the camera's view),
    /// and the drone flew into it anyway.
    pub blind: u32,
}

/// The distance to stop from `speed_m_s` braking at `accel_m_s2`, m.
pub fn stopping_distance_m(speed_m_s: f64, accel_m_s2: f64) -> f64 {
    speed_m_s * speed_m_s / (2.0 * accel_m_s2.max(1e-3))
}

/// The first point of `trajectory` after `t` that lies in a voxel `map` has never observed (not
/// within [`BODY_M`] of where the drone is), within the stopping distance from `t`'s speed braking
/// at `accel_m_s2` (at least [`BODY_M`]), plus [`SEEN_BEYOND_M`]; the time ahead is bounded by the time to stop plus
/// [`AHEAD_S`].
pub fn unseen_ahead(
    map: &OccupancyMap,
    trajectory: &Trajectory,
    t: f64,
    accel_m_s2: f64,
) -> Option<Point3<f64>> {
    let now = trajectory.sample(t)?;
    let speed = now.velocity.norm();
    // At least a voxel beyond the body, so a slow drone still looks before it moves on.
    let reach_m = stopping_distance_m(speed, accel_m_s2).max(BODY_M) + SEEN_BEYOND_M;
    let until_s = (t + speed / accel_m_s2.max(1e-3) + AHEAD_S).min(trajectory.duration_s());
    let (mut u, mut travelled_m, mut previous) = (t, 0.0, now.position);
    while u < until_s && travelled_m <= reach_m {
        u = (u + STEP_S).min(until_s);
        let s = trajectory.sample(u)?;
        travelled_m += (s.position - previous).norm();
        previous = s.position;
        if (s.position - now.position).norm() > BODY_M && map.state_at(&s.position) == Occupancy::Unknown {
            return Some(s.position);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_autonomy::map::MapParams;
    use uav_autonomy::plan::trajectory::{Heading, Limits};

    /// A map that has seen free space from the origin along +x out to `seen_m`.
    fn seen_along_x(seen_m: f32) -> OccupancyMap {
        let mut map = OccupancyMap::new(MapParams::default()).unwrap();
        let origin = Point3::new(0.0f32, 0.0, 1.5);
        // A wall of returns at `seen_m` straight ahead: the rays carve the way free up to it.
        let points: Vec<Point3<f32>> = (-3..=3)
            .flat_map(|j| (-3..=3).map(move |k| Point3::new(seen_m, j as f32 * 0.05, 1.5 + k as f32 * 0.05)))
            .collect();
        map.insert_scan(&origin, &points);
        map
    }

    #[test]
    fn only_unseen_space_within_the_stopping_distance_counts() {
        let map = seen_along_x(3.0);
        let limits = Limits::default();
        // Straight on through the seen stretch and out beyond it.
        let path = [Point3::new(0.0, 0.0, 1.5), Point3::new(6.0, 0.0, 1.5)];
        let traj = Trajectory::through(&path, &limits, Heading::AlongPath, 0.0);
        let at_rest = unseen_ahead(&map, &traj, 0.0, limits.accel_m_s2);
        assert_eq!(at_rest, None, "the first metres are seen");
        // Where the drone cruises with the edge of the seen space within its stopping distance.
        let t_edge = (0..2000)
            .map(|k| f64::from(k) * 0.01)
            .find(|&t| {
                let s = traj.sample(t).unwrap();
                s.position.x + stopping_distance_m(s.velocity.norm(), limits.accel_m_s2) + SEEN_BEYOND_M > 3.1
            })
            .unwrap();
        let unseen = unseen_ahead(&map, &traj, t_edge, limits.accel_m_s2).expect("unseen ahead");
        assert!(unseen.x > 2.9, "{unseen:?}");
        assert_eq!(unseen_ahead(&map, &traj, t_edge - 0.5, limits.accel_m_s2), None);
    }

    #[test]
    fn what_lies_past_a_turn_on_the_spot_waits_for_the_turn() {
        // Facing away from the seen stretch: the turn on the spot first, then the seen way.
        let map = seen_along_x(3.0);
        let path = [Point3::new(0.0, 0.0, 1.5), Point3::new(2.0, 0.0, 1.5)];
        let traj = Trajectory::through(&path, &Limits::default(), Heading::AlongPath, 3.0);
        let steps = (traj.duration_s() / 0.01) as u32;
        assert!((0..=steps).all(|k| unseen_ahead(&map, &traj, f64::from(k) * 0.01, 0.5).is_none()));
        // The same move sideways, into space never seen: found before the drone leaves its voxel.
        let side = [Point3::new(0.0, 0.0, 1.5), Point3::new(0.0, 2.0, 1.5)];
        let traj = Trajectory::through(&side, &Limits::default(), Heading::AlongPath, 1.5);
        let (t, p) = (0..1000)
            .map(|k| f64::from(k) * 0.01)
            .find_map(|t| unseen_ahead(&map, &traj, t, 0.5).map(|p| (t, p)))
            .expect("unseen beside the seen stretch");
        let at = traj.sample(t).unwrap().position;
        assert!(p.y > at.y && at.y < 0.1, "found at {p:?} from {at:?}");
    }
}
