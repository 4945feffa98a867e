//! Planning in a drone's occupancy map as its planner does: RRT* and the simplifier under a
//! budget (wall time, or counted checks for lockstep runs), a start inside the margin stepped out
//! of, a goal a little too near an obstacle or a wall moved to the nearest place with room, the
//! unseen backs of seen surfaces kept solid, and the mission's heights tried before the whole
//! volume.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Point3, Vector3};

use super::env::{DroneShape, Environment, UnknownPolicy, Validity};
use super::rrt_star::{self, RrtStarConfig};
use super::{Problem, Solution, Status, Termination, simplify};
use crate::map::OccupancyMap;
use crate::world::Bounds;

/// The share of a budget RRT* gets; the simplifier has the rest.
const SEARCH_SHARE: f64 = 0.8;

/// One planning run's inputs beyond the problem.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanSettings {
    /// Drone sphere radius, m.
    pub radius_m: f64,
    /// Safety margin on top, m.
    pub margin_m: f64,
    /// Wall-clock budget, ms.
    pub budget_ms: f64,
    /// Seed.
    pub seed: u64,
    /// Run the simplifier.
    pub simplify: bool,
    /// Motion check resolution, m.
    pub resolution_m: f64,
    /// Count the budget in budget checks ([`MS_PER_CHECK`] each, about one search iteration)
    /// instead of wall time: a lockstep host's plans then repeat exactly.
    pub deterministic: bool,
}

/// What one budget check counts for in a deterministic plan, ms: about an iteration's cost on
/// this project's two-core machine.
pub const MS_PER_CHECK: f64 = 0.1;

/// The budget spent so far: wall time, or a count of checks.
struct Meter {
    started: Instant,
    checks: Option<std::sync::atomic::AtomicU64>,
}

impl Meter {
    // Measuring how long the work takes is not reading the time: no simulated clock would do.
    #[expect(clippy::disallowed_methods, reason = "a monotonic budget stopwatch, as uav_protocol's")]
    fn new(deterministic: bool) -> Self {
        Self { started: Instant::now(), checks: deterministic.then(std::sync::atomic::AtomicU64::default) }
    }

    /// Spent, ms, counting this check.
    fn check_ms(&self) -> f64 {
        match &self.checks {
            Some(c) => (c.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1) as f64 * MS_PER_CHECK,
            None => self.started.elapsed().as_secs_f64() * 1e3,
        }
    }

    /// Spent, ms.
    fn spent_ms(&self) -> f64 {
        match &self.checks {
            Some(c) => c.load(std::sync::atomic::Ordering::Relaxed) as f64 * MS_PER_CHECK,
            None => self.started.elapsed().as_secs_f64() * 1e3,
        }
    }
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanOutcome {
    /// RRT*'s solution (its path raw).
    pub solution: Solution,
    /// The path after simplification (the raw one when not simplified).
    pub path: Vec<Point3<f64>>,
    /// Budget spent, ms (wall time, or counted checks when deterministic).
    pub time_ms: f64,
}

/// Plans `problem` in `env` within the budget.
pub fn plan(env: &Environment, problem: &Problem, settings: &PlanSettings) -> PlanOutcome {
    let meter = Meter::new(settings.deterministic);
    let validity = Validity::new(
        env,
        DroneShape::Sphere { radius_m: settings.radius_m },
        settings.margin_m,
        settings.resolution_m,
    );
    let budget_ms = settings.budget_ms.max(0.0);
    let search_ms = if settings.simplify { budget_ms * SEARCH_SHARE } else { budget_ms };
    let search_stop = || meter.check_ms() >= search_ms;
    let stop = Termination { max_iterations: None, good_enough_m: None, stop: Some(&search_stop) };
    let config = RrtStarConfig { seed: settings.seed, ..RrtStarConfig::default() };
    // A drone that drifted within its margin of an obstacle is not stuck: it plans from the
    // nearest free point and steps out to it first.
    let repaired =
        (!validity.is_valid(&problem.start)).then(|| nearest_free(&validity, &problem.start)).flatten();
    let goal_repaired = repaired_goal(&validity, &problem.goal);
    let from = Problem {
        start: repaired.unwrap_or(problem.start),
        goal: goal_repaired.unwrap_or(problem.goal),
        ..problem.clone()
    };
    let solution = rrt_star::solve(&from, &validity, &config, &stop);
    let mut path = if settings.simplify && solution.path.len() > 2 {
        let total_stop = || meter.check_ms() >= budget_ms;
        let stop = Termination { max_iterations: None, good_enough_m: None, stop: Some(&total_stop) };
        // Shortcuts keep more room than the search needs: pulled taut at the bare radius, a path
        // grazes every corner it passes once tracking errors count (a ground plan with four times
        // the budget touched a pipe rack so); where a shortcut cannot keep it, the search's own
        // segment stays.
        let roomy = Validity::new(
            env,
            DroneShape::Sphere { radius_m: settings.radius_m },
            settings.margin_m + SHORTCUT_MARGIN_M,
            settings.resolution_m,
        );
        simplify::simplify(&solution.path, &roomy, &stop, settings.seed)
    } else {
        solution.path.clone()
    };
    if repaired.is_some() && !path.is_empty() {
        path.insert(0, problem.start);
    }
    PlanOutcome { solution, path, time_ms: meter.spent_ms() }
}

/// For a goal the drone does not fit at in the map, though near a place it does (a voxel is
/// occupied wherever in it a surface lies, depth noise may mark the one in front, and the mapped
/// walls drift with the estimate: a point 0.5 m from a wall looked 0.30 m from it), or one nearer
/// the flight volume's walls than [`GOAL_WALLS_MARGIN_M`] more than the drone needs: the nearest
/// point with the whole radius, and off the walls so, within [`GOAL_REPAIR_M`], where the path
/// ends. The goal is then reached to within the navigator's arrival tolerance. None if the goal
/// is good as it is, or no such point is near.
fn repaired_goal(validity: &Validity<'_>, goal: &Point3<f64>) -> Option<Point3<f64>> {
    let b = validity.env().bounds();
    let reach = validity.reach_m() + GOAL_WALLS_MARGIN_M;
    let off_walls = |p: &Point3<f64>| (0..3).all(|i| p[i] - b.min[i] >= reach && b.max[i] - p[i] >= reach);
    let good = |p: &Point3<f64>| validity.is_valid(p) && off_walls(p);
    if good(goal) {
        return None;
    }
    nearest_within(&good, goal, GOAL_REPAIR_M)
}

/// Room a goal keeps from the flight volume's walls beyond the drone's radius and margin, m. The
/// walls are the world file's, exact, where the estimate drifts from them and the map's obstacles
/// are a voxel generous: in generated halls the drone grazed a wall hovering at exploration points
/// 0.5 m from it (0.15 m to spare for the 0.35 m drone). Paths may pass nearer, as through a gap.
pub const GOAL_WALLS_MARGIN_M: f64 = 0.1;

/// How far a goal may be moved to the nearest point with room for the drone, m: less than the
/// navigator's arrival tolerance (0.25 m).
pub const GOAL_REPAIR_M: f64 = 0.2;

/// Room shortcuts keep beyond the radius and margin the search keeps, m.
pub const SHORTCUT_MARGIN_M: f64 = 0.1;

/// How far a path's centre may leave the heights between its start and goal before the planner
/// looks beyond them, m.
pub const VERTICAL_SLACK_M: f64 = 0.5;

/// The flight volume cut to the heights of `problem`'s start and goal, widened by the drone's
/// `radius_m` (the bounds count as walls) and [`VERTICAL_SLACK_M`].
pub fn height_band(bounds: &Bounds, problem: &Problem, radius_m: f64) -> Bounds {
    let reach = radius_m + VERTICAL_SLACK_M;
    let lo = problem.start.z.min(problem.goal.z) - reach;
    let hi = problem.start.z.max(problem.goal.z) + reach;
    let mut band = *bounds;
    band.min[2] = band.min[2].max(lo);
    band.max[2] = band.max[2].min(hi);
    band
}

/// Plans with the unseen backs of seen surfaces solid
/// ([`OccupancyMap::with_unseen_backs`], where
/// unknown space is free), or in the map as it is where that leaves no valid start or goal (one
/// beside such a back); in the height band first ([`plan_banded`]). A gap the backs close is not
/// tried again without them: the share of the budget that would take starves the long plans (the
/// plant's longest standard problem failed within 300 ms when each of four tries, band or whole,
/// backs or not, got 60% of what was left).
pub fn plan_in_map(
    map: Arc<OccupancyMap>,
    bounds: Bounds,
    unknown: UnknownPolicy,
    problem: &Problem,
    settings: &PlanSettings,
) -> PlanOutcome {
    if unknown != UnknownPolicy::Free {
        return plan(&Environment::map_with_field(map, bounds, unknown), problem, settings);
    }
    // The copy and the checks count in the budget (wall time: a few milliseconds over the plant).
    let meter = Meter::new(settings.deterministic);
    let solid = Arc::new(map.with_unseen_backs());
    // Two clearance scans, without the distance field a plan builds.
    let ends_free = {
        let env = Environment::map(Arc::clone(&solid), bounds, unknown);
        let shape = DroneShape::Sphere { radius_m: settings.radius_m };
        let validity = Validity::new(&env, shape, settings.margin_m, settings.resolution_m);
        validity.is_valid(&problem.goal)
            && (validity.is_valid(&problem.start) || nearest_free(&validity, &problem.start).is_some())
    };
    let prepared_ms = meter.spent_ms();
    let rest = PlanSettings { budget_ms: (settings.budget_ms - prepared_ms).max(0.0), ..settings.clone() };
    let outcome = plan_banded(if ends_free { solid } else { map }, bounds, problem, &rest);
    PlanOutcome { time_ms: prepared_ms + outcome.time_ms, ..outcome }
}

/// Plans in the height band first, then, if that found no exact path, in the whole volume with
/// the budget left. With unknown space free, a path that dives under what the depth camera has
/// seen goes where it has not: a plant run planned under the mapped upper part of a wall's end,
/// at 0.6 m, and clipped its unseen lower corner. Paths at the mission's heights stay where the
/// drone has been looking.
fn plan_banded(
    map: Arc<OccupancyMap>,
    bounds: Bounds,
    problem: &Problem,
    settings: &PlanSettings,
) -> PlanOutcome {
    let unknown = UnknownPolicy::Free;
    let band = height_band(&bounds, problem, settings.radius_m);
    if band.min[2] <= bounds.min[2] && band.max[2] >= bounds.max[2] {
        return plan(&Environment::map_with_field(map, bounds, unknown), problem, settings);
    }
    let first = PlanSettings { budget_ms: settings.budget_ms * BAND_SHARE, ..settings.clone() };
    let banded = plan(&Environment::map_with_field(map.clone(), band, unknown), problem, &first);
    if banded.solution.status == Status::Exact {
        return banded;
    }
    let rest = PlanSettings { budget_ms: (settings.budget_ms - banded.time_ms).max(0.0), ..settings.clone() };
    let whole = plan(&Environment::map_with_field(map, bounds, unknown), problem, &rest);
    PlanOutcome { time_ms: banded.time_ms + whole.time_ms, ..whole }
}

/// The share of the budget the height band gets first.
const BAND_SHARE: f64 = 0.7;

/// How far a start in collision may be moved to the nearest free point, m.
const START_REPAIR_M: f64 = 0.3;

/// The free point nearest `p` within `START_REPAIR_M` (on a 5 cm grid), if any.
fn nearest_free(validity: &Validity<'_>, p: &Point3<f64>) -> Option<Point3<f64>> {
    nearest_within(&|q| validity.is_valid(q), p, START_REPAIR_M)
}

/// The point nearest `p` within `reach_m` (on a 5 cm grid) that is `good`, if any.
fn nearest_within(good: &dyn Fn(&Point3<f64>) -> bool, p: &Point3<f64>, reach_m: f64) -> Option<Point3<f64>> {
    let step = 0.05;
    let n = (reach_m / step).round() as i32;
    let mut offsets: Vec<Vector3<f64>> = (-n..=n)
        .flat_map(|i| {
            (-n..=n).flat_map(move |j| {
                (-n..=n).map(move |k| Vector3::new(f64::from(i), f64::from(j), f64::from(k)) * step)
            })
        })
        .filter(|o| o.norm() <= reach_m + 1e-9)
        .collect();
    offsets.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    offsets.into_iter().map(|o| p + o).find(|q| good(q))
}

/// A wall at x = 3.05 (y 0-4, z 0.5-2.5) seen from its west side only: the voxels behind its face
/// are unknown (a fixture for the tests of planning past unseen backs, here and in the
/// drone's `plan` tool).
pub fn wall_seen_from_its_west_side() -> OccupancyMap {
    let mut map = OccupancyMap::new(crate::map::MapParams::default()).expect("default parameters");
    for i in 0..40 {
        for k in 0..20 {
            let (y, z) = (0.05 + 0.1 * i as f32, 0.55 + 0.1 * k as f32);
            map.insert_scan(&Point3::new(0.05, y, z), &[Point3::new(3.05, y, z)]);
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_at_the_missions_heights_rather_than_dive_under_what_was_seen() {
        use crate::map::{MapParams, OccupancyMap};
        // A wall across the room at x = 3, seen from y = 3 only above 1 m; a gap at its end
        // (y > 5). Under the seen part, unknown space counts as free: the short way is a dive.
        let mut map = OccupancyMap::new(MapParams { resolution_m: 0.1, ..MapParams::default() }).unwrap();
        let hits: Vec<Point3<f32>> = (0..50)
            .flat_map(|i| {
                (0..20).map(move |k| Point3::new(3.05, 0.05 + 0.1 * i as f32, 1.05 + 0.1 * k as f32))
            })
            .filter(|p| p.y < 5.0)
            .collect();
        // And the gap seen through to the far side of the room, along its edge (unseen, the voxels
        // beside the wall's end would count solid, and the 1 m gap would not fit the drone).
        let through: Vec<Point3<f32>> = (0..10)
            .flat_map(|j| {
                (0..20).map(move |k| Point3::new(5.95, 5.05 + 0.1 * j as f32, 1.05 + 0.1 * k as f32))
            })
            .collect();
        for _ in 0..3 {
            map.insert_scan(&Point3::new(1.0, 3.0, 2.0), &hits);
            map.insert_scan(&Point3::new(1.0, 5.05, 2.0), &through);
        }
        let bounds = Bounds { min: [0.0, 0.0, 0.0], max: [6.0, 6.0, 3.0] };
        let problem = Problem {
            start: Point3::new(1.0, 1.0, 1.5),
            goal: Point3::new(5.0, 1.0, 1.5),
            goal_tolerance_m: 0.05,
        };
        let band = height_band(&bounds, &problem, 0.45);
        assert!((band.min[2] - 0.55).abs() < 1e-9 && (band.max[2] - 2.45).abs() < 1e-9, "{band:?}");
        let settings = PlanSettings {
            radius_m: 0.45,
            margin_m: 0.0,
            budget_ms: 400.0,
            seed: 3,
            simplify: true,
            resolution_m: 0.05,
            deterministic: false,
        };
        let out = plan_in_map(Arc::new(map), bounds, UnknownPolicy::Free, &problem, &settings);
        assert_eq!(out.solution.status, Status::Exact);
        let lowest = out.path.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        assert!(lowest >= 1.5 - VERTICAL_SLACK_M - 1e-6, "the path dived to {lowest:.2} m: {:?}", out.path);
        assert!(out.path.iter().any(|p| p.y > 4.9), "it went round the wall's end: {:?}", out.path);
    }

    #[test]
    fn paths_keep_clear_of_a_surfaces_unseen_back_yet_reach_a_goal_beside_it() {
        // The voxels behind the wall's face are unknown, free to an open-minded planner.
        let map = wall_seen_from_its_west_side();
        let bounds = Bounds { min: [0.0, 0.0, 0.0], max: [6.0, 6.0, 3.0] };
        let settings = PlanSettings {
            radius_m: 0.45,
            margin_m: 0.0,
            budget_ms: 400.0,
            seed: 5,
            simplify: true,
            resolution_m: 0.05,
            deterministic: true,
        };
        let map = Arc::new(map);
        let solid = Environment::map(map.with_unseen_backs(), bounds, UnknownPolicy::Free);
        let backs_kept = Validity::new(&solid, DroneShape::Sphere { radius_m: 0.45 }, 0.0, 0.05);
        let plan_to = |goal: Point3<f64>| {
            let problem = Problem { start: Point3::new(2.0, 2.0, 1.5), goal, goal_tolerance_m: 0.05 };
            plan_in_map(map.clone(), bounds, UnknownPolicy::Free, &problem, &settings)
        };
        // Round the wall's end to its east side: every segment clear of the solid back.
        let out = plan_to(Point3::new(4.0, 2.0, 1.5));
        assert_eq!(out.solution.status, Status::Exact);
        assert!(
            out.path.windows(2).all(|w| backs_kept.motion_valid(&w[0], &w[1])),
            "the path grazes the wall's unseen back: {:?}",
            out.path
        );
        // A goal 0.4 m from the back (0.5 m from what was seen) is still reached.
        let beside = Point3::new(3.6, 2.0, 1.5);
        assert!(!backs_kept.is_valid(&beside));
        let out = plan_to(beside);
        assert_eq!(out.solution.status, Status::Exact, "{:?}", out.path);
    }

    #[test]
    fn a_start_inside_the_margin_steps_out_first() {
        let world = crate::world::World::from_json(
            r#"{"name": "t", "bounds": {"min": [0, 0, 0], "max": [6, 6, 3]},
            "boxes": [{"name": "wall", "center": [3, 4, 1.5], "size": [6, 0.2, 3]}],
            "markers": [], "exploration_points": [], "drone": {"radius_m": 0.35}}"#,
            "t.json",
        )
        .unwrap();
        let env = Environment::world(&world);
        // 0.35 m from the wall's face: inside the 0.45 m the planner keeps.
        let start = Point3::new(1.0, 3.55, 1.5);
        let problem = Problem { start, goal: Point3::new(5.0, 1.0, 1.5), goal_tolerance_m: 0.05 };
        let settings = PlanSettings {
            radius_m: 0.45,
            margin_m: 0.0,
            budget_ms: 50.0,
            seed: 1,
            simplify: true,
            resolution_m: 0.05,
            deterministic: false,
        };
        let out = plan(&env, &problem, &settings);
        assert_eq!(out.solution.status, Status::Exact);
        assert_eq!(out.path[0], start, "the path begins where the drone is");
        let validity = Validity::new(&env, DroneShape::Sphere { radius_m: 0.45 }, 0.0, 0.05);
        assert!(
            validity.is_valid(&out.path[1]) && out.path[1].y < 3.5,
            "then it is clear: {:?}",
            out.path[1]
        );
        // Deep inside an obstacle there is nothing near to step out to.
        let buried = Problem { start: Point3::new(3.0, 4.0, 1.5), ..problem };
        assert_eq!(plan(&env, &buried, &settings).solution.status, Status::InvalidStart);
    }
}
