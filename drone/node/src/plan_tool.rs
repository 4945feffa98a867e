//! `uav-drone plan`: one planning problem offline, against a world file or a `.bt` map, printed as
//! text or JSON. Bad input (a start inside an obstacle, a goal outside the bounds) is a status,
//! printed with the reason; every status but `exact` makes the command fail (non-zero exit), as a
//! script that plans and then flies needs.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Point3;
use serde_json::json;
use uav_autonomy::plan::env::{Environment, UnknownPolicy};
use uav_autonomy::plan::{Problem, Status, path_length};
use uav_autonomy::world::{Bounds, World};

use uav_autonomy::plan::in_map::{PlanSettings, plan, plan_in_map};

/// Arguments of `uav-drone plan`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanArgs {
    /// World file: its boxes are the obstacles and its bounds the flight volume.
    #[arg(long, value_name = "WORLD.json")]
    pub world: Option<PathBuf>,
    /// OctoMap .bt map to plan in (bounds from --world if given, else the map's known space).
    #[arg(long, value_name = "MAP.bt")]
    pub map: Option<PathBuf>,
    /// Start, m: X,Y,Z.
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub start: Point3<f64>,
    /// Goal, m: X,Y,Z.
    #[arg(long, value_parser = parse_point, allow_hyphen_values = true)]
    pub goal: Point3<f64>,
    /// Drone sphere radius, m.
    #[arg(long, default_value_t = 0.35)]
    pub radius: f64,
    /// Safety margin added to the radius, m.
    #[arg(long, default_value_t = 0.0)]
    pub margin: f64,
    /// A state this close to the goal solves the problem, m.
    #[arg(long, default_value_t = 0.05)]
    pub goal_tolerance: f64,
    /// Planning time, ms.
    #[arg(long, default_value_t = 200.0)]
    pub budget_ms: f64,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Shortcut and reduce the path within the budget.
    #[arg(long)]
    pub simplify: bool,
    /// Unknown map space: free or occupied.
    #[arg(long, default_value = "free", value_parser = ["free", "occupied"])]
    pub unknown: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Parses `X,Y,Z`.
pub fn parse_point(s: &str) -> Result<Point3<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|c| c.trim().parse::<f64>().map_err(|_| format!("{c:?} is not a number")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Point3::new(x, y, z)),
        _ => Err(format!("{s:?}: expected X,Y,Z (three finite numbers)")),
    }
}

/// What the command prints, and why it failed if the status is not `exact`.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// The printout (text or JSON).
    pub printed: String,
    /// Why there is no exact path, if there is none.
    pub failure: Option<String>,
}

/// Why `status` is not a success, in the terms of the problem; `None` for an exact path.
fn why_not(
    status: Status,
    env: &Environment,
    problem: &Problem,
    reach_m: f64,
    budget_ms: f64,
    path: &[Point3<f64>],
) -> Option<String> {
    let place = |what: &str, p: &Point3<f64>| {
        let at = format!("the {what} ({:.2}, {:.2}, {:.2})", p.x, p.y, p.z);
        let b = env.bounds();
        if !b.contains(p) {
            return format!(
                "{at} is outside the flight volume ({:.2}..{:.2}, {:.2}..{:.2}, {:.2}..{:.2})",
                b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2]
            );
        }
        let wall_m = (0..3).map(|i| (p[i] - b.min[i]).min(b.max[i] - p[i])).fold(f64::INFINITY, f64::min);
        let clear_m = env.obstacle_distance(p, reach_m + 1.0).min(wall_m);
        if clear_m < 0.0 {
            return format!("{at} is inside an obstacle, {:.2} m deep", -clear_m);
        }
        format!(
            "{at} has {clear_m:.2} m to the nearest obstacle or wall where the drone needs {reach_m:.2} m (radius and margin)"
        )
    };
    match status {
        Status::Exact => None,
        Status::InvalidStart => Some(place("start", &problem.start)),
        Status::InvalidGoal => Some(place("goal", &problem.goal)),
        Status::Timeout => Some(format!(
            "no path found within the budget of {budget_ms:.0} ms (a larger --budget-ms may find one)"
        )),
        Status::NoSolution => {
            Some("no path: the goal is not connected to the start through space the drone fits in".into())
        }
        Status::Approximate => {
            let end = path.last().map_or(f64::NAN, |e| (e - problem.goal).norm());
            Some(format!("no exact path: the nearest the search came ends {end:.2} m from the goal"))
        }
    }
}

/// Runs the command: what it prints, and why it failed.
pub fn run(args: &PlanArgs) -> anyhow::Result<Planned> {
    let world = args.world.as_ref().map(|w| World::load(w)).transpose()?;
    let problem = Problem { start: args.start, goal: args.goal, goal_tolerance_m: args.goal_tolerance };
    let settings = PlanSettings {
        radius_m: args.radius,
        margin_m: args.margin,
        budget_ms: args.budget_ms,
        seed: args.seed,
        simplify: args.simplify,
        resolution_m: 0.05,
        deterministic: false,
    };
    let (out, env) = match (&args.map, &world) {
        (Some(path), _) => {
            let map = crate::map_tool::read(path)?;
            let bounds = if let Some(w) = &world {
                w.bounds
            } else {
                let (lo, hi) =
                    map.known_bounds().with_context(|| format!("{}: the map is empty", path.display()))?;
                Bounds { min: lo.into(), max: hi.into() }
            };
            let unknown =
                if args.unknown == "occupied" { UnknownPolicy::Occupied } else { UnknownPolicy::Free };
            let map = std::sync::Arc::new(map);
            // As the drone plans: the height band, the unseen backs of seen surfaces.
            let out = plan_in_map(map.clone(), bounds, unknown, &problem, &settings);
            (out, Environment::map(map, bounds, unknown))
        }
        (None, Some(w)) => {
            let env = Environment::world(w);
            (plan(&env, &problem, &settings), env)
        }
        (None, None) => anyhow::bail!("give --world WORLD.json or --map MAP.bt to plan in"),
    };
    let s = &out.solution;
    let failure = why_not(s.status, &env, &problem, args.radius + args.margin, args.budget_ms, &out.path);
    let length = if out.path.is_empty() { None } else { Some(path_length(&out.path)) };
    if args.json {
        let doc = json!({
            "status": s.status.as_str(),
            "reason": failure,
            "path": out.path.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
            "length_m": length,
            "raw_length_m": if s.path.is_empty() { None } else { Some(s.cost_m) },
            "iterations": s.iterations,
            "state_checks": s.state_checks,
            "motion_checks": s.motion_checks,
            "time_ms": out.time_ms,
        });
        return Ok(Planned { printed: format!("{doc}\n"), failure });
    }
    let mut text = format!(
        "status: {}\niterations: {}\nstate checks: {}\nmotion checks: {}\ntime: {:.1} ms\n",
        s.status.as_str(),
        s.iterations,
        s.state_checks,
        s.motion_checks,
        out.time_ms
    );
    if let Some(why) = &failure {
        let _ = writeln!(text, "reason: {why}");
    }
    if let Some(l) = length {
        let _ = writeln!(text, "length: {l:.3} m ({} waypoints)", out.path.len());
        for p in &out.path {
            let _ = writeln!(text, "  {:.3},{:.3},{:.3}", p.x, p.y, p.z);
        }
    }
    Ok(Planned { printed: text, failure })
}

#[cfg(test)]
mod tests {
    use uav_autonomy::map::bt;

    use super::*;

    const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

    fn args(start: [f64; 3], goal: [f64; 3]) -> PlanArgs {
        PlanArgs {
            world: None,
            map: None,
            start: Point3::from(start),
            goal: Point3::from(goal),
            radius: 0.45,
            margin: 0.0,
            goal_tolerance: 0.05,
            budget_ms: 300.0,
            seed: 1,
            simplify: true,
            unknown: "free".into(),
            json: true,
        }
    }

    fn status(out: &Planned) -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(&out.printed).unwrap()["status"].clone()
    }

    #[test]
    fn plans_in_a_world_and_in_a_bt_map_as_the_drone_does() {
        let mut a = args([1.2, 5.0, 1.5], [10.5, 6.0, 1.5]);
        a.world = Some(format!("{ROOT}/config/worlds/plant_20x10.json").into());
        assert_eq!(status(&run(&a).unwrap()), "exact", "round the plant's wall W1");
        // A wall at x = 3.05 seen from its west side, written as .bt: a goal 0.4 m from its unseen
        // back (0.5 m from the face seen) is still reached, as the drone's planner reaches it.
        let map = uav_autonomy::plan::in_map::wall_seen_from_its_west_side();
        let path = std::env::temp_dir().join(format!("uav-plan-tool-{}.bt", std::process::id()));
        bt::write(&map, &mut std::fs::File::create(&path).unwrap()).unwrap();
        let mut a = args([2.0, 2.0, 1.5], [3.6, 2.0, 1.5]);
        a.map = Some(path.clone());
        a.world = Some(format!("{ROOT}/config/worlds/arena_5x5.json").into());
        let out = run(&a).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(status(&out), "exact", "{out:?}");
        assert_eq!(out.failure, None);
    }

    #[test]
    fn nothing_to_plan_in_and_a_goal_in_a_box_are_answered() {
        let e = run(&args([1.0, 1.0, 1.5], [2.0, 2.0, 1.5])).unwrap_err().to_string();
        assert!(e.contains("--world") && e.contains("--map"), "{e}");
        let mut a = args([1.2, 5.0, 1.5], [4.0, 7.5, 1.5]);
        a.world = Some(format!("{ROOT}/config/worlds/plant_20x10.json").into());
        let inside = run(&a).unwrap();
        assert_eq!(status(&inside), "invalid_goal", "inside tank A");
        let why = inside.failure.unwrap();
        assert_eq!(why, "the goal (4.00, 7.50, 1.50) is inside an obstacle, 1.50 m deep");
        a.goal = Point3::new(4.0, 5.9, 1.5);
        let near = run(&a).unwrap().failure.unwrap();
        assert!(
            near.ends_with(
                "has 0.10 m to the nearest obstacle or wall where the drone needs 0.45 m (radius and margin)"
            ),
            "{near}"
        );
        a.goal = Point3::new(4.0, 7.5, 30.0);
        assert!(run(&a).unwrap().failure.unwrap().contains("outside the flight volume"));
        a.json = false;
        a.goal = Point3::new(10.5, 6.0, 1.5);
        a.budget_ms = 0.0;
        let out = run(&a).unwrap();
        assert!(
            out.printed.contains("status: timeout\n") && out.printed.contains("reason: no path found within"),
            "{}",
            out.printed
        );
    }
}
