//! `uav-drone plan`: one planning problem offline, against a world file or a `.bt` map, printed as
//! text or JSON. Bad input (a start inside an obstacle, a goal outside the bounds) is a status.

use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Point3;
use serde_json::json;
use uav_autonomy::plan::env::{Environment, UnknownPolicy};
use uav_autonomy::plan::{Problem, path_length};
use uav_autonomy::world::{Bounds, World};

use crate::nodes::planner::{PlanSettings, plan};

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

/// Runs the command and returns what it prints.
pub fn run(args: &PlanArgs) -> anyhow::Result<String> {
    let world = args.world.as_ref().map(|w| World::load(w)).transpose()?;
    let env = match (&args.map, &world) {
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
            Environment::map_with_field(map, bounds, unknown)
        }
        (None, Some(w)) => Environment::world(w),
        (None, None) => anyhow::bail!("give --world WORLD.json or --map MAP.bt to plan in"),
    };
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
    let out = plan(&env, &problem, &settings);
    let s = &out.solution;
    let length = if out.path.is_empty() { None } else { Some(path_length(&out.path)) };
    if args.json {
        let doc = json!({
            "status": s.status.as_str(),
            "path": out.path.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
            "length_m": length,
            "raw_length_m": if s.path.is_empty() { None } else { Some(s.cost_m) },
            "iterations": s.iterations,
            "state_checks": s.state_checks,
            "motion_checks": s.motion_checks,
            "time_ms": out.time_ms,
        });
        return Ok(format!("{doc}\n"));
    }
    let mut text = format!(
        "status: {}\niterations: {}\nstate checks: {}\nmotion checks: {}\ntime: {:.1} ms\n",
        s.status.as_str(),
        s.iterations,
        s.state_checks,
        s.motion_checks,
        out.time_ms
    );
    if let Some(l) = length {
        use std::fmt::Write as _;
        let _ = writeln!(text, "length: {l:.3} m ({} waypoints)", out.path.len());
        for p in &out.path {
            let _ = writeln!(text, "  {:.3},{:.3},{:.3}", p.x, p.y, p.z);
        }
    }
    Ok(text)
}
