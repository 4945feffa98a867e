//! Never into unseen space: planning may count unknown space as passable (most of a hall is unknown
//! when the drone plans through it), but the drone only flies where its map knows the way to be
//! free as far as it would need to stop. [`unseen_ahead`] finds the first point of a trajectory,
//! within the stopping distance from where the drone is, whose voxel the map has never observed:
//! on the centre line, or on the leading half of the drone's sphere beside it ([`leading_edge`]:
//! a path planned past an unseen corner keeps its centre line in seen space while the body
//! sweeps the corner). The navigator then stops short of it, turns its camera there, and lets
//! the map see.

use nalgebra::{Point3, Vector3};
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
/// Points on the leading half of the sphere's horizontal circle, from one side through straight
/// ahead to the other (22.5 degrees apart: a voxel at the plant's 0.45 m radius is 0.1 m wide).
const LEADING_POINTS: u32 = 9;
/// Slower than this across, the drone moves straight up or down: its sphere leads with its
/// bottom or top, which the centre line covers, m/s.
const ACROSS_M_S: f64 = 0.02;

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

/// Where the drone's sphere of `radius_m` at `position`, moving at `velocity`, meets new space
/// first: [`LEADING_POINTS`] on the half of its horizontal circle that leads (none when it moves
/// straight up or down). Obstacles stand on the floor, so the circle at the drone's height is
/// where its side meets them; above and below it the camera cannot see.
pub fn leading_edge(
    position: &Point3<f64>,
    velocity: &Vector3<f64>,
    radius_m: f64,
) -> impl Iterator<Item = Point3<f64>> + use<> {
    let across = velocity.xy();
    let moving = across.norm() > ACROSS_M_S && radius_m > 0.0;
    let heading = across.y.atan2(across.x);
    let position = *position;
    (0..LEADING_POINTS).filter(move |_| moving).map(move |k| {
        let a = heading - std::f64::consts::FRAC_PI_2
            + std::f64::consts::PI * f64::from(k) / f64::from(LEADING_POINTS - 1);
        position + Vector3::new(a.cos(), a.sin(), 0.0) * radius_m
    })
}

/// The first point of `trajectory` after `t` that lies in a voxel `map` has never observed, on its
/// centre line (not within [`BODY_M`] of where the drone is) or on the [`leading_edge`] of its
/// sphere of `radius_m` (not inside the sphere where the drone is), within the stopping distance
/// from `t`'s speed braking at `accel_m_s2` (at least [`BODY_M`]), plus [`SEEN_BEYOND_M`], along
/// the way; the time ahead is bounded by the time to stop plus [`AHEAD_S`].
pub fn unseen_ahead(
    map: &OccupancyMap,
    trajectory: &Trajectory,
    t: f64,
    accel_m_s2: f64,
    radius_m: f64,
) -> Option<Point3<f64>> {
    let now = trajectory.sample(t)?;
    let speed = now.velocity.norm();
    // At least a voxel beyond the body, so a slow drone still looks before it moves on.
    let reach_m = stopping_distance_m(speed, accel_m_s2).max(BODY_M) + SEEN_BEYOND_M;
    let until_s = (t + speed / accel_m_s2.max(1e-3) + AHEAD_S).min(trajectory.duration_s());
    let unseen = |p: &Point3<f64>| map.state_at(p) == Occupancy::Unknown;
    let (mut u, mut travelled_m, mut previous) = (t, 0.0, now.position);
    while u < until_s && travelled_m <= reach_m {
        u = (u + STEP_S).min(until_s);
        let s = trajectory.sample(u)?;
        travelled_m += (s.position - previous).norm();
        previous = s.position;
        if (s.position - now.position).norm() > BODY_M && unseen(&s.position) {
            return Some(s.position);
        }
        let beside = leading_edge(&s.position, &s.velocity, radius_m)
            .find(|p| (p - now.position).norm() > radius_m && unseen(p));
        if beside.is_some() {
            return beside;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_autonomy::map::MapParams;
    use uav_autonomy::plan::trajectory::{Heading, Limits};

    /// A map that has seen free space from the origin along +x out to `seen_m`, in a strip 0.3 m wide.
    fn seen_along_x(seen_m: f32) -> OccupancyMap {
        seen_fan(seen_m, 0.15)
    }

    /// A map that has seen, from the origin, a wall at `x = seen_m` from `y = -half_width_m` to
    /// `half_width_m`, and the fan of free space in front of it.
    fn seen_fan(seen_m: f32, half_width_m: f32) -> OccupancyMap {
        let mut map = OccupancyMap::new(MapParams::default()).unwrap();
        let origin = Point3::new(0.0f32, 0.0, 1.5);
        // A wall of returns at `seen_m` straight ahead: the rays carve the way free up to it.
        let across = (half_width_m / 0.05).round() as i32;
        let points: Vec<Point3<f32>> = (-across..=across)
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
        let at_rest = unseen_ahead(&map, &traj, 0.0, limits.accel_m_s2, 0.0);
        assert_eq!(at_rest, None, "the first metres are seen");
        // Where the drone cruises with the edge of the seen space within its stopping distance.
        let t_edge = (0..2000)
            .map(|k| f64::from(k) * 0.01)
            .find(|&t| {
                let s = traj.sample(t).unwrap();
                s.position.x + stopping_distance_m(s.velocity.norm(), limits.accel_m_s2) + SEEN_BEYOND_M > 3.1
            })
            .unwrap();
        let unseen = unseen_ahead(&map, &traj, t_edge, limits.accel_m_s2, 0.0).expect("unseen ahead");
        assert!(unseen.x > 2.9, "{unseen:?}");
        assert_eq!(unseen_ahead(&map, &traj, t_edge - 0.5, limits.accel_m_s2, 0.0), None);
    }

    #[test]
    fn what_lies_past_a_turn_on_the_spot_waits_for_the_turn() {
        // Facing away from the seen stretch: the turn on the spot first, then the seen way.
        let map = seen_along_x(3.0);
        let path = [Point3::new(0.0, 0.0, 1.5), Point3::new(2.0, 0.0, 1.5)];
        let traj = Trajectory::through(&path, &Limits::default(), Heading::AlongPath, 3.0);
        let steps = (traj.duration_s() / 0.01) as u32;
        assert!((0..=steps).all(|k| unseen_ahead(&map, &traj, f64::from(k) * 0.01, 0.5, 0.0).is_none()));
        // The same move sideways, into space never seen: found before the drone leaves its voxel.
        let side = [Point3::new(0.0, 0.0, 1.5), Point3::new(0.0, 2.0, 1.5)];
        let traj = Trajectory::through(&side, &Limits::default(), Heading::AlongPath, 1.5);
        let (t, p) = (0..1000)
            .map(|k| f64::from(k) * 0.01)
            .find_map(|t| unseen_ahead(&map, &traj, t, 0.5, 0.0).map(|p| (t, p)))
            .expect("unseen beside the seen stretch");
        let at = traj.sample(t).unwrap().position;
        assert!(p.y > at.y && at.y < 0.1, "found at {p:?} from {at:?}");
    }

    #[test]
    fn an_unseen_side_counts_where_the_sphere_sweeps_it_and_straight_up_does_not() {
        let limits = Limits::default();
        let path = [Point3::new(1.5, 0.0, 1.5), Point3::new(2.5, 0.0, 1.5)];
        let traj = Trajectory::through(&path, &limits, Heading::AlongPath, 0.0);
        let steps = (traj.duration_s() / 0.01) as u32;
        let first = |map: &OccupancyMap, radius_m: f64| {
            (0..=steps)
                .find_map(|k| unseen_ahead(map, &traj, f64::from(k) * 0.01, limits.accel_m_s2, radius_m))
        };
        // Its centre line seen, its sides not: the body would sweep them.
        let narrow = seen_fan(3.0, 0.15);
        assert_eq!(first(&narrow, 0.0), None, "the centre line is seen");
        let beside = first(&narrow, 0.3).expect("the unseen side");
        assert!(beside.y.abs() > 0.2, "{beside:?}");
        // The whole way seen wide: nothing to stop for.
        assert_eq!(first(&seen_fan(3.0, 2.0), 0.3), None);
        // Climbing on the spot: the sphere leads with its top, which the centre line covers.
        let up = Vector3::new(0.0, 0.0, 0.5);
        assert_eq!(leading_edge(&Point3::new(1.5, 0.0, 1.5), &up, 0.3).count(), 0);
        let east = Vector3::new(0.5, 0.0, 0.0);
        let edge: Vec<_> = leading_edge(&Point3::new(1.5, 0.0, 1.5), &east, 0.3).collect();
        assert!(
            edge.iter()
                .all(|p| p.x >= 1.5 - 1e-9 && ((p - Point3::new(1.5, 0.0, 1.5)).norm() - 0.3).abs() < 1e-9)
        );
        assert!(edge.iter().any(|p| (p.x - 1.8).abs() < 1e-9), "straight ahead: {edge:?}");
    }
}
