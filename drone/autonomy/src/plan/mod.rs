//! Path planning in OMPL's vocabulary: an environment and a validity checker (`env.rs`), a problem
//! definition, planners solved under a termination condition (`rrt_star.rs`), a path simplifier
//! (`simplify.rs`), quintic trajectories through the path (`trajectory.rs`, eq. 1 of the paper), and
//! all of it put together to plan in a drone's map as its planner does (`in_map.rs`).
//!
//! No clock is read here: a planning-time budget reaches the planner as a `Termination` whose
//! `stop` closure the caller builds from its own clock, so the library stays pure and tests can
//! stop on iteration counts and be deterministic. `in_map` builds that closure from a monotonic
//! stopwatch (how long the work took, never the time of day), or from a count of checks when the
//! host runs in lockstep.

pub mod env;
pub mod field;
pub mod grid;
pub mod in_map;
mod nn;
pub mod rrt_star;
pub mod simplify;
pub mod trajectory;

use nalgebra::Point3;

use crate::world::Bounds;

/// A planning problem: from `start` to within `goal_tolerance_m` of `goal`, minimising path length.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Start, m (world).
    pub start: Point3<f64>,
    /// Goal, m (world).
    pub goal: Point3<f64>,
    /// A state this close to the goal solves the problem, m.
    pub goal_tolerance_m: f64,
}

/// How a planning attempt ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// A path to the goal region.
    Exact,
    /// No path to the goal; the path ends at the state nearest to it.
    Approximate,
    /// Stopped before any path was found.
    Timeout,
    /// The start is in collision or outside the bounds.
    InvalidStart,
    /// The goal is in collision or outside the bounds.
    InvalidGoal,
    /// The planner proved there is none (or gave up on its own).
    NoSolution,
}

impl Status {
    /// The name on the wire and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Approximate => "approximate",
            Self::Timeout => "timeout",
            Self::InvalidStart => "invalid_start",
            Self::InvalidGoal => "invalid_goal",
            Self::NoSolution => "no_solution",
        }
    }
}

/// A planner in OMPL's sense: solves a problem with a validity checker until a termination
/// condition holds.
pub trait Planner {
    /// The planner's name in reports.
    fn name(&self) -> &'static str;
    /// Plans `problem` until `stop`.
    fn solve(&self, problem: &Problem, validity: &env::Validity<'_>, stop: &Termination<'_>) -> Solution;
}

/// When to stop: any of the conditions set (OMPL's composable termination conditions).
pub struct Termination<'a> {
    /// Stop after this many iterations.
    pub max_iterations: Option<u64>,
    /// Stop once a path at most this long is found, m.
    pub good_enough_m: Option<f64>,
    /// Stop when this returns true (a deadline, a cancel flag); asked every few iterations.
    pub stop: Option<&'a dyn Fn() -> bool>,
}

impl Termination<'_> {
    /// Stop after `n` iterations.
    pub fn iterations(n: u64) -> Self {
        Self { max_iterations: Some(n), good_enough_m: None, stop: None }
    }

    /// True if planning should stop now.
    pub fn done(&self, iterations: u64, best_m: f64) -> bool {
        self.max_iterations.is_some_and(|n| iterations >= n)
            || self.good_enough_m.is_some_and(|g| best_m <= g)
            || self.stop.is_some_and(|f| f())
    }
}

impl std::fmt::Debug for Termination<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Termination")
            .field("max_iterations", &self.max_iterations)
            .field("good_enough_m", &self.good_enough_m)
            .field("stop", &self.stop.is_some())
            .finish()
    }
}

/// A planner's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// How it ended.
    pub status: Status,
    /// Waypoints from the start (empty unless exact or approximate).
    pub path: Vec<Point3<f64>>,
    /// Path length, m (infinite without a path).
    pub cost_m: f64,
    /// Iterations run.
    pub iterations: u64,
    /// State validity checks made.
    pub state_checks: u64,
    /// Motion checks made.
    pub motion_checks: u64,
}

/// The fixed problem set of a world that tests and benchmarks share: each exploration point to the
/// one half the list further on (pairs closer than 1 m left out), goal tolerance 5 cm.
pub fn standard_problems(world: &crate::world::World) -> Vec<Problem> {
    let pts: Vec<Point3<f64>> = world.exploration_points.iter().map(|p| Point3::from(*p)).collect();
    let n = pts.len();
    (0..n)
        .map(|i| Problem { start: pts[i], goal: pts[(i + n / 2) % n], goal_tolerance_m: 0.05 })
        .filter(|p| (p.goal - p.start).norm() > 1.0)
        .collect()
}

/// Length of a polyline, m.
pub fn path_length(path: &[Point3<f64>]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// True if `p` lies in `bounds` (boundary included).
pub fn in_bounds(bounds: &Bounds, p: &Point3<f64>) -> bool {
    bounds.contains(p)
}

#[cfg(test)]
mod tests;
