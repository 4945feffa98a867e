//! Planners on every shipped world over fixed problems, checked independently; the simplifier; the
//! quintic trajectories' boundary conditions and limits.

use nalgebra::Point3;

use super::env::{DroneShape, Environment, Validity};
use super::grid::shortest_grid_path_m;
use super::rrt_star::{RrtStarConfig, solve};
use super::simplify::simplify;
use super::trajectory::{Heading, Limits, Quintic, Trajectory, unwrap_near};
use super::{Planner, Problem, Status, Termination, path_length, standard_problems};
use crate::world::World;

fn world(name: &str) -> World {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds");
    World::load(&dir.join(name)).unwrap()
}

const RADIUS_M: f64 = 0.35;

/// Independent check: every centimetre of the path keeps the sphere off every box and wall (to
/// within the motion validator's guarantee, a tenth of its 5 cm resolution).
fn path_is_free(w: &World, path: &[Point3<f64>]) -> bool {
    path.windows(2).all(|seg| {
        let n = ((seg[1] - seg[0]).norm() / 0.01).ceil().max(1.0) as usize;
        (0..=n).all(|k| {
            let p = seg[0] + (seg[1] - seg[0]) * (k as f64 / n as f64);
            let walls = (0..3).all(|i| {
                p[i] - w.bounds.min[i] >= RADIUS_M - 0.005 && w.bounds.max[i] - p[i] >= RADIUS_M - 0.005
            });
            walls && w.boxes.iter().all(|b| b.signed_distance(&p) >= RADIUS_M - 0.005)
        })
    })
}

/// Every planner of the library, for the table-driven test.
fn planners(seed: u64) -> Vec<Box<dyn Planner>> {
    vec![Box::new(RrtStarConfig { seed, ..RrtStarConfig::default() })]
}

#[test]
fn every_planner_solves_every_world_with_free_and_near_optimal_paths() {
    for name in ["arena_5x5.json", "plant_20x10.json"] {
        let w = world(name);
        let env = Environment::world(&w);
        let v = Validity::new(&env, DroneShape::Sphere { radius_m: RADIUS_M }, 0.0, 0.05);
        for (i, problem) in standard_problems(&w).iter().enumerate() {
            for planner in planners(i as u64 + 1) {
                let raw = planner.solve(problem, &v, &Termination::iterations(4_000));
                assert_eq!(raw.status, Status::Exact, "{name} problem {i}: {:?}", raw.status);
                assert!(path_is_free(&w, &raw.path), "{name} problem {i}: raw path collides");
                assert!((raw.path[0] - problem.start).norm() < 1e-9);
                assert!((raw.path.last().unwrap() - problem.goal).norm() <= problem.goal_tolerance_m);
                let short = simplify(&raw.path, &v, &Termination::iterations(500), 1);
                assert!(path_is_free(&w, &short), "{name} problem {i}: simplified path collides");
                assert!(path_length(&short) <= raw.cost_m + 1e-9);
                let optimum = shortest_grid_path_m(&v, &problem.start, &problem.goal, 0.1);
                let ratio = path_length(&short) / optimum;
                assert!(ratio < 1.08, "{name} problem {i}: simplified path {ratio:.3} of the grid optimum");
                assert!(
                    raw.cost_m / optimum < 1.35,
                    "{name} problem {i}: raw path {:.3} of the grid optimum",
                    raw.cost_m / optimum
                );
                eprintln!(
                    "{name} problem {i} {}: raw {:.3}, simplified {ratio:.3} of the grid optimum",
                    planner.name(),
                    raw.cost_m / optimum
                );
            }
        }
    }
}

#[test]
fn the_same_seed_plans_the_same_path() {
    let w = world("plant_20x10.json");
    let env = Environment::world(&w);
    let v = Validity::new(&env, DroneShape::Sphere { radius_m: RADIUS_M }, 0.0, 0.05);
    let p = &standard_problems(&w)[0];
    let a = solve(p, &v, &RrtStarConfig::default(), &Termination::iterations(1_500));
    let b = solve(p, &v, &RrtStarConfig::default(), &Termination::iterations(1_500));
    assert_eq!(a.path, b.path);
    assert!(a.state_checks > 0 && a.motion_checks > 0);
}

#[test]
fn bad_problems_get_a_status_not_a_crash() {
    let w = world("plant_20x10.json");
    let env = Environment::world(&w);
    let v = Validity::new(&env, DroneShape::Sphere { radius_m: RADIUS_M }, 0.1, 0.05);
    let inside = Point3::from(w.boxes[0].center);
    let free = Point3::from(w.exploration_points[0]);
    let run = |start, goal| {
        solve(
            &Problem { start, goal, goal_tolerance_m: 0.1 },
            &v,
            &RrtStarConfig::default(),
            &Termination::iterations(200),
        )
        .status
    };
    assert_eq!(run(inside, free), Status::InvalidStart);
    assert_eq!(run(free, inside), Status::InvalidGoal);
    assert_eq!(run(free, Point3::new(50.0, 0.0, 1.0)), Status::InvalidGoal, "outside the bounds");
    assert_eq!(run(Point3::new(f64::NAN, 0.0, 0.0), free), Status::InvalidStart);
    // Too few iterations to get anywhere.
    let far = Point3::from(w.exploration_points[9]);
    let s = solve(
        &Problem { start: free, goal: far, goal_tolerance_m: 0.1 },
        &v,
        &RrtStarConfig::default(),
        &Termination::iterations(1),
    );
    assert!(matches!(s.status, Status::Timeout | Status::Approximate), "{:?}", s.status);
}

#[test]
fn a_capsule_is_checked_with_its_length() {
    let w = world("arena_5x5.json");
    let env = Environment::world(&w);
    let sphere = Validity::new(&env, DroneShape::Sphere { radius_m: 0.2 }, 0.0, 0.05);
    let capsule = Validity::new(&env, DroneShape::Capsule { radius_m: 0.2, half_length_m: 0.3 }, 0.0, 0.05);
    // Just above the floor in the open: the sphere fits, the tall capsule does not.
    let p = Point3::new(2.0, 4.0, 0.3);
    assert!(sphere.is_valid(&p));
    assert!(!capsule.is_valid(&p));
    assert!(capsule.is_valid(&Point3::new(2.0, 4.0, 1.2)));
    // Above box_sw (top at 0.5 m): the sphere clears it at 0.75 m, the capsule reaches down to it.
    let above = Point3::new(1.0, 0.9, 0.75);
    assert!(sphere.is_valid(&above));
    assert!(!capsule.is_valid(&above));
}

#[test]
fn quintic_segments_meet_their_boundary_conditions_exactly() {
    let q = Quintic::new([1.0, 0.5, -0.2], [4.0, -0.3, 0.1], 2.5);
    let [p0, v0, a0] = q.eval(0.0);
    let [p1, v1, a1] = q.eval(2.5);
    for (got, want) in [(p0, 1.0), (v0, 0.5), (a0, -0.2), (p1, 4.0), (v1, -0.3), (a1, 0.1)] {
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}

#[test]
fn trajectories_pass_their_waypoints_within_the_limits_with_continuous_yaw() {
    let path = [
        Point3::new(1.0, 1.0, 1.5),
        Point3::new(4.0, 1.5, 1.5),
        Point3::new(4.5, 6.0, 2.0),
        Point3::new(1.0, 6.5, 1.0),
    ];
    let limits = Limits { speed_m_s: 0.3, accel_m_s2: 0.4, yaw_rate_rad_s: 0.5, yaw_accel_rad_s2: 0.4 };
    let traj = Trajectory::through(&path, &limits, Heading::AlongPath, 3.0);
    // Every waypoint is a segment's start (turns on the spot add segments that stay at one).
    let mut t_at = 0.0;
    let mut starts = Vec::new();
    for s in &traj.segments {
        starts.push(traj.sample(t_at + 1e-9).unwrap().position);
        t_at += s.duration_s;
    }
    for (i, p) in path[..3].iter().enumerate() {
        assert!(starts.iter().any(|s| (s - p).norm() < 1e-6), "waypoint {i}");
    }
    let end = traj.sample(traj.duration_s()).unwrap();
    assert!((end.position - path[3]).norm() < 1e-9 && end.velocity.norm() < 1e-9);
    let start = traj.sample(0.0).unwrap();
    assert!((start.yaw_rad - 3.0).abs() < 1e-9, "starts at the current heading");
    let mut previous = start.yaw_rad;
    let n = 2_000;
    for k in 0..=n {
        let s = traj.sample(traj.duration_s() * f64::from(k) / f64::from(n)).unwrap();
        assert!(s.velocity.norm() <= 0.3 * 1.01, "speed {}", s.velocity.norm());
        assert!(s.acceleration.norm() <= 0.4 * 1.01, "acceleration {}", s.acceleration.norm());
        assert!(s.yaw_rate_rad_s.abs() <= 0.5 * 1.01);
        assert!((s.yaw_rad - previous).abs() < 0.05, "yaw jumps at sample {k}");
        previous = s.yaw_rad;
    }
    // The heading ends along the last segment's direction.
    let last = path[3] - path[2];
    assert!((unwrap_near(last.y.atan2(last.x), end.yaw_rad) - end.yaw_rad).abs() < 1e-9);
}

#[test]
fn a_locked_heading_faces_its_point_all_along() {
    let marker = Point3::new(3.0, 3.0, 1.0);
    let path = [Point3::new(1.0, 1.0, 1.0), Point3::new(5.0, 1.0, 1.0), Point3::new(5.0, 5.0, 1.5)];
    let traj = Trajectory::through(&path, &Limits::default(), Heading::LockedOn(marker), 0.5);
    let mut previous: Option<(f64, f64)> = None;
    for k in 0..=400 {
        let t = traj.duration_s() * f64::from(k) / 400.0;
        let s = traj.sample(t).unwrap();
        let to = marker - s.position;
        assert!((unwrap_near(to.y.atan2(to.x), s.yaw_rad) - s.yaw_rad).abs() < 1e-9);
        if let Some((t0, y0)) = previous {
            // The reported yaw rate is the derivative of the yaw.
            let numeric = (s.yaw_rad - y0) / (t - t0);
            assert!((numeric - s.yaw_rate_rad_s).abs() < 0.02, "{numeric} vs {}", s.yaw_rate_rad_s);
        }
        previous = Some((t, s.yaw_rad));
    }
}

#[test]
fn a_locked_heading_turns_within_the_yaw_limits() {
    // Passing 0.3 m beside the point at 1 m/s would swing the locked heading at 3 rad/s: the
    // segment is timed for the heading flown, so it passes slower.
    let marker = Point3::new(1.0, 0.3, 1.0);
    let path = [Point3::new(0.0, 0.0, 1.0), Point3::new(2.0, 0.0, 1.0)];
    let limits = Limits { speed_m_s: 1.0, ..Limits::default() };
    let start_yaw = (0.3f64).atan2(1.0);
    let traj = Trajectory::through(&path, &limits, Heading::LockedOn(marker), start_yaw);
    let n = 800;
    let dt = traj.duration_s() / f64::from(n);
    let mut rates = Vec::new();
    for k in 0..=n {
        let s = traj.sample(dt * f64::from(k)).unwrap();
        assert!(s.yaw_rate_rad_s.abs() <= limits.yaw_rate_rad_s, "{} rad/s at {k}", s.yaw_rate_rad_s);
        rates.push(s.yaw_rate_rad_s);
    }
    let peak_accel = rates.windows(2).map(|w| ((w[1] - w[0]) / dt).abs()).fold(0.0, f64::max);
    assert!(peak_accel <= limits.yaw_accel_rad_s2 * 1.02, "{peak_accel} rad/s^2");
}

#[test]
fn a_turn_on_the_spot_never_runs_the_trajectory_backwards() {
    // Leaving facing backwards along a 5 cm first segment: the yaw rate stretches that segment to
    // seconds, and a waypoint still given cruise speed would swing the drone 0.2 m behind its
    // start (into the wall it stood 0.55 m from, in a generated plant).
    let path = [
        Point3::new(0.55, 0.6, 1.55),
        Point3::new(0.6, 0.6, 1.55),
        Point3::new(0.87, 0.59, 1.54),
        Point3::new(5.4, 2.0, 1.4),
    ];
    let traj = Trajectory::through(&path, &Limits::default(), Heading::AlongPath, std::f64::consts::PI);
    let dir = (path[3] - path[0]).normalize();
    let behind = (0..=1000)
        .map(|k| traj.sample(traj.duration_s() * f64::from(k) / 1000.0).unwrap().position)
        .map(|p| -(p - path[0]).dot(&dir))
        .fold(0.0, f64::max);
    assert!(behind < 0.01, "the trajectory runs {behind:.3} m behind its start");
    // A turn on the spot first, then on through the gently turning waypoints.
    assert_eq!(traj.segments.len(), 4);
    let at = traj.sample(traj.segments[..3].iter().map(|s| s.duration_s).sum()).unwrap();
    assert!((at.position - path[2]).norm() < 1e-6, "{at:?}");
}

#[test]
fn stopping_at_waypoints_keeps_the_trajectory_on_the_path_where_the_curve_bulges() {
    // A right-angle corner: the curve through it cuts inside and swings out; stopping there
    // keeps every sample on the two straight segments.
    let path = [Point3::new(0.0, 0.0, 1.5), Point3::new(3.0, 0.0, 1.5), Point3::new(3.0, 3.0, 1.5)];
    let limits = Limits::default();
    let off_path = |p: &Point3<f64>| p.y.abs().min((p.x - 3.0).abs());
    let worst = |traj: &Trajectory| {
        (0..=500)
            .map(|k| traj.sample(traj.duration_s() * f64::from(k) / 500.0).unwrap().position)
            .map(|p| off_path(&p))
            .fold(0.0, f64::max)
    };
    // (Along the path, a right angle is flown turn-then-go: a fixed heading keeps the curve.)
    let curved = Trajectory::through(&path, &limits, Heading::Fixed(0.0), 0.0);
    let stopping = Trajectory::stopping_at_waypoints(&path, &limits, Heading::Fixed(0.0), 0.0);
    assert!(worst(&curved) > 0.01, "the curve leaves the path: {}", worst(&curved));
    assert!(worst(&stopping) < 1e-9, "{}", worst(&stopping));
    let corner = stopping.sample(stopping.segments[0].duration_s).unwrap();
    assert!(corner.velocity.norm() < 1e-9 && (corner.position - path[1]).norm() < 1e-9);
}

#[test]
fn along_the_path_the_heading_follows_the_direction_of_travel() {
    // Sharp and gentle turns, a climb with no heading of its own, and a start facing away.
    let path = [
        Point3::new(0.0, 0.0, 1.5),
        Point3::new(3.0, 0.0, 1.5),
        Point3::new(6.0, 1.0, 1.5),
        Point3::new(6.0, 4.0, 1.5),
        Point3::new(6.02, 4.0, 2.5),
        Point3::new(2.0, 5.0, 2.5),
    ];
    let limits = Limits::default();
    let traj = Trajectory::through(&path, &limits, Heading::AlongPath, 2.5);
    let n = 4_000;
    let mut worst_deg: f64 = 0.0;
    for k in 0..=n {
        let s = traj.sample(traj.duration_s() * f64::from(k) / f64::from(n)).unwrap();
        assert!(s.yaw_rate_rad_s.abs() <= limits.yaw_rate_rad_s * 1.01, "yaw rate {}", s.yaw_rate_rad_s);
        if s.velocity.x.hypot(s.velocity.y) > 0.1 {
            let travel = s.velocity.y.atan2(s.velocity.x);
            worst_deg = worst_deg.max((unwrap_near(travel, s.yaw_rad) - s.yaw_rad).abs().to_degrees());
        }
    }
    assert!(worst_deg <= 15.0, "the heading is {worst_deg:.1} deg off the direction of travel");
    // The gentle turn at (3, 0) is blended: passed moving, not stopped at.
    let mut t_at = 0.0;
    let mut passed = None;
    for s in &traj.segments {
        t_at += s.duration_s;
        let end = traj.sample(t_at).unwrap();
        if (end.position - path[1]).norm() < 1e-6 {
            passed = Some(end.velocity.norm());
        }
    }
    assert!(passed.is_some_and(|v| v > 0.1), "through (3, 0) at {passed:?} m/s");
    // The yaw acceleration is within its limit (numerically, from the yaw rate).
    let dt = 0.01;
    let steps = (traj.duration_s() / dt) as u32;
    for k in 1..steps {
        let t = f64::from(k) * dt;
        let (a, b) = (traj.sample(t - dt).unwrap(), traj.sample(t).unwrap());
        let accel = (b.yaw_rate_rad_s - a.yaw_rate_rad_s) / dt;
        assert!(accel.abs() <= limits.yaw_accel_rad_s2 * 1.05, "yaw acceleration {accel} at {t:.2} s");
    }
    // The start faces away: the drone turns on the spot before it moves.
    let first = &traj.segments[0];
    let moved = (traj.sample(first.duration_s).unwrap().position - path[0]).norm();
    assert!(moved < 1e-9, "moved {moved} m while turning");
}
