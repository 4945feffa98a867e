//! Anytime RRT* (Karaman and Frazzoli), with OMPL's defaults as the starting point (range a fifth of
//! the space's extent, goal bias 0.05, rewiring radius from the Karaman-Frazzoli bound times 1.1)
//! and the improvements that pay here: a straight-line attempt first, informed sampling once a
//! solution exists (samples that cannot shorten it are skipped), lazy collision checking (a new
//! node's candidate parents are checked in order of cost and the first valid wins; rewiring checks
//! an edge only when it would shorten), a hash-grid nearest-neighbour index. Deterministic for a seed.

use nalgebra::{Point3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::env::Validity;
use super::nn;
use super::{Problem, Solution, Status, Termination, path_length};

/// RRT* settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RrtStarConfig {
    /// Longest edge, m (`None`: a fifth of the bounds' diagonal, OMPL's default).
    pub range_m: Option<f64>,
    /// Chance a sample is the goal.
    pub goal_bias: f64,
    /// Factor on the Karaman-Frazzoli rewiring radius (OMPL: 1.1).
    pub rewire_factor: f64,
    /// Sample only where a shorter path could pass once one is known.
    pub informed: bool,
    /// Random seed.
    pub seed: u64,
}

impl Default for RrtStarConfig {
    fn default() -> Self {
        Self { range_m: None, goal_bias: 0.05, rewire_factor: 1.1, informed: true, seed: 1 }
    }
}

#[derive(Debug, Clone)]
struct Node {
    at: Point3<f64>,
    parent: u32,
    cost: f64,
    children: Vec<u32>,
}

const ROOT: u32 = u32::MAX;

/// The tree and its bookkeeping.
struct Tree {
    nodes: Vec<Node>,
    index: nn::Grid,
}

impl Tree {
    fn add(&mut self, at: Point3<f64>, parent: u32, cost: f64) -> u32 {
        let id = self.nodes.len() as u32;
        if parent != ROOT {
            self.nodes[parent as usize].children.push(id);
        }
        self.nodes.push(Node { at, parent, cost, children: Vec::new() });
        self.index.insert(at);
        id
    }

    /// Re-parents `node` under `parent` at `cost` and updates the costs below it.
    fn reparent(&mut self, node: u32, parent: u32, cost: f64) {
        let old = self.nodes[node as usize].parent;
        if old != ROOT {
            self.nodes[old as usize].children.retain(|&c| c != node);
        }
        self.nodes[parent as usize].children.push(node);
        self.nodes[node as usize].parent = parent;
        let delta = cost - self.nodes[node as usize].cost;
        let mut stack = vec![node];
        while let Some(n) = stack.pop() {
            self.nodes[n as usize].cost += delta;
            stack.extend_from_slice(&self.nodes[n as usize].children);
        }
    }

    fn path_to(&self, mut node: u32) -> Vec<Point3<f64>> {
        let mut path = Vec::new();
        while node != ROOT {
            path.push(self.nodes[node as usize].at);
            node = self.nodes[node as usize].parent;
        }
        path.reverse();
        path
    }
}

/// Uniform samples in the prolate spheroid of paths from `a` to `b` no longer than `c_best`.
struct Informed {
    centre: Point3<f64>,
    rotation: Rotation3<f64>,
    c_min: f64,
}

impl Informed {
    fn new(a: &Point3<f64>, b: &Point3<f64>) -> Self {
        let axis = b - a;
        let c_min = axis.norm();
        let rotation = Rotation3::rotation_between(&Vector3::x(), &axis).unwrap_or_else(|| {
            // Opposite to x: a half turn about z.
            Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
        });
        Self { centre: a + axis / 2.0, rotation, c_min }
    }

    fn sample(&self, c_best: f64, rng: &mut ChaCha8Rng) -> Point3<f64> {
        let ball = loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm_squared() <= 1.0 {
                break v;
            }
        };
        let r1 = c_best / 2.0;
        let r2 = (c_best * c_best - self.c_min * self.c_min).max(0.0).sqrt() / 2.0;
        self.centre + self.rotation * Vector3::new(ball.x * r1, ball.y * r2, ball.z * r2)
    }
}

impl super::Planner for RrtStarConfig {
    fn name(&self) -> &'static str {
        "rrt_star"
    }

    fn solve(&self, problem: &Problem, validity: &Validity<'_>, stop: &Termination<'_>) -> Solution {
        solve(problem, validity, self, stop)
    }
}

/// Solves `problem` with RRT* until `stop`.
///
/// Across the paper's arena, keeping a 0.35 m sphere off every box:
///
/// ```
/// use nalgebra::Point3;
/// use uav_autonomy::plan::env::{DroneShape, Environment, Validity};
/// use uav_autonomy::plan::rrt_star::{RrtStarConfig, solve};
/// use uav_autonomy::plan::{Problem, Status, Termination};
/// use uav_autonomy::world::World;
///
/// let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds");
/// let world = World::load(&dir.join("arena_5x5.json")).unwrap();
/// let env = Environment::world(&world);
/// let validity = Validity::new(&env, DroneShape::Sphere { radius_m: 0.35 }, 0.0, 0.05);
/// let problem = Problem {
///     start: Point3::new(0.5, 0.5, 1.5),
///     goal: Point3::new(4.5, 4.5, 1.5),
///     goal_tolerance_m: 0.1,
/// };
/// let solution = solve(&problem, &validity, &RrtStarConfig::default(), &Termination::iterations(2_000));
/// assert_eq!(solution.status, Status::Exact);
/// assert!(solution.path.windows(2).all(|s| validity.motion_valid(&s[0], &s[1])));
/// ```
pub fn solve(
    problem: &Problem,
    validity: &Validity<'_>,
    config: &RrtStarConfig,
    stop: &Termination<'_>,
) -> Solution {
    let counts_before = validity.counts();
    let finish = |status: Status, path: Vec<Point3<f64>>, iterations: u64| {
        let (s, m) = validity.counts();
        let cost_m = if path.is_empty() { f64::INFINITY } else { path_length(&path) };
        Solution {
            status,
            path,
            cost_m,
            iterations,
            state_checks: s - counts_before.0,
            motion_checks: m - counts_before.1,
        }
    };
    let bounds = *validity.env().bounds();
    if !bounds.contains(&problem.start) || !validity.is_valid(&problem.start) {
        return finish(Status::InvalidStart, Vec::new(), 0);
    }
    if !bounds.contains(&problem.goal) || !validity.is_valid(&problem.goal) {
        return finish(Status::InvalidGoal, Vec::new(), 0);
    }
    // The straight line, when free, is the optimum.
    if validity.motion_valid(&problem.start, &problem.goal) {
        return finish(Status::Exact, vec![problem.start, problem.goal], 0);
    }
    let (lo, hi) = (Vector3::from(bounds.min), Vector3::from(bounds.max));
    let extent = (hi - lo).norm();
    let range = config.range_m.unwrap_or(0.2 * extent).max(1e-3);
    // Karaman-Frazzoli: r = gamma (log n / n)^(1/d), gamma > 2 (1 + 1/d)^(1/d) (mu(X_free) / zeta_d)^(1/d).
    let dim = 3.0f64;
    let volume = (hi - lo).iter().product::<f64>();
    let unit_ball = 4.0 / 3.0 * std::f64::consts::PI;
    let gamma =
        config.rewire_factor * 2.0 * (1.0 + 1.0 / dim).powf(1.0 / dim) * (volume / unit_ball).powf(1.0 / dim);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut tree = Tree { nodes: Vec::new(), index: nn::Grid::new(range / 2.0) };
    tree.add(problem.start, ROOT, 0.0);
    let informed = Informed::new(&problem.start, &problem.goal);
    let mut goal_nodes: Vec<u32> = Vec::new();
    let mut best = (f64::INFINITY, ROOT);
    let mut iterations = 0u64;
    let mut neighbours: Vec<(usize, f64)> = Vec::new();
    while !stop.done(iterations, best.0) {
        iterations += 1;
        let sample = if rng.random_bool(config.goal_bias.clamp(0.0, 1.0)) {
            problem.goal
        } else if config.informed && best.0.is_finite() {
            informed.sample(best.0, &mut rng)
        } else {
            Point3::new(
                rng.random_range(lo.x..hi.x),
                rng.random_range(lo.y..hi.y),
                rng.random_range(lo.z..hi.z),
            )
        };
        // A sample that cannot lie on a shorter path is skipped (informed pruning).
        if (sample - problem.start).norm() + (sample - problem.goal).norm() >= best.0 {
            continue;
        }
        let Some((near, d)) = tree.index.nearest(&sample) else { break };
        let from = tree.nodes[near].at;
        let new = if d > range { from + (sample - from) * (range / d) } else { sample };
        if !bounds.contains(&new) || !validity.is_valid(&new) {
            continue;
        }
        let n = tree.nodes.len() as f64 + 1.0;
        let radius = (gamma * (n.ln() / n).powf(1.0 / dim)).min(range);
        neighbours.clear();
        tree.index.within(&new, radius, |i, dist| neighbours.push((i, dist)));
        if !neighbours.iter().any(|&(i, _)| i == near) {
            neighbours.push((near, (new - from).norm()));
        }
        // Lazy: candidate parents in order of the cost through them; the first valid edge wins.
        neighbours.sort_by(|a, b| (tree.nodes[a.0].cost + a.1).total_cmp(&(tree.nodes[b.0].cost + b.1)));
        let Some(&(parent, dist)) =
            neighbours.iter().find(|&&(i, _)| validity.motion_valid(&tree.nodes[i].at, &new))
        else {
            continue;
        };
        let cost = tree.nodes[parent].cost + dist;
        let id = tree.add(new, parent as u32, cost);
        // Rewire: a neighbour whose cost drops through the new node, when the edge is free.
        for &(i, dist) in &neighbours {
            if i == parent {
                continue;
            }
            let through = cost + dist;
            if through + 1e-9 < tree.nodes[i].cost && validity.motion_valid(&new, &tree.nodes[i].at) {
                tree.reparent(i as u32, id, through);
            }
        }
        if (new - problem.goal).norm() <= problem.goal_tolerance_m {
            goal_nodes.push(id);
        }
        // Rewiring may have shortened any goal node.
        best = goal_nodes
            .iter()
            .map(|&g| (tree.nodes[g as usize].cost, g))
            .fold((f64::INFINITY, ROOT), |a, b| if b.0 < a.0 { b } else { a });
    }
    if best.1 != ROOT {
        return finish(Status::Exact, tree.path_to(best.1), iterations);
    }
    if tree.nodes.len() > 1 {
        let nearest = (0..tree.nodes.len()).min_by(|&a, &b| {
            (tree.nodes[a].at - problem.goal).norm().total_cmp(&(tree.nodes[b].at - problem.goal).norm())
        });
        if let Some(n) = nearest
            && n != 0
        {
            return finish(Status::Approximate, tree.path_to(n as u32), iterations);
        }
    }
    finish(Status::Timeout, Vec::new(), iterations)
}
