//! `lockstep-bench`: the whole mission in the lockstep host (`uav_e2e::lockstep`), run twice with
//! the same seed. Prints each run's simulated and wall time, how much faster than real time it went,
//! the mission's figures, what the acceptance check finds wrong with the inspections
//! (`uav_e2e::inspection`), and whether the two `mission.json` are identical.
//!
//! Usage: `lockstep-bench [--world FILE] [--mission FILE] [--seed N] [--runs N]` (default: the
//! plant, `explore_inspect.toml`, seed 1, 2 runs). Build it in release for the figure. With
//! `RUST_LOG` set, the drone's and the simulator's log goes to stderr (off otherwise: it costs time).

use std::path::{Path, PathBuf};

use anyhow::Context;
use uav_autonomy::executive::Mission;
use uav_e2e::inspection::inspection_problems;
use uav_e2e::lockstep::{LockstepMission, fly};

/// Printed for `--help` and with an unknown flag.
const USAGE: &str = "usage: lockstep-bench [--world FILE] [--mission FILE] [--seed N] [--runs N]";

fn main() -> anyhow::Result<()> {
    if std::env::var_os("RUST_LOG").is_some() {
        uav_protocol::cli::init_logging();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut world: PathBuf = root.join("config/worlds/plant_20x10.json");
    let mut mission: PathBuf = root.join("config/missions/explore_inspect.toml");
    let (mut seed, mut runs) = (1u64, 2usize);
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--world" => world = value()?.into(),
            "--mission" => mission = value()?.into(),
            "--seed" => seed = value()?.parse().context("--seed")?,
            "--runs" => runs = value()?.parse().context("--runs")?,
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    let mission_text =
        std::fs::read_to_string(&mission).with_context(|| format!("cannot read {}", mission.display()))?;
    let m =
        LockstepMission::new(uav_autonomy::world::World::load(&world)?, mission_text.clone(), seed, 1800.0);
    let parsed = Mission::parse(&mission_text, &mission.display().to_string())?;
    let mut results = Vec::new();
    for k in 1..=runs.max(1) {
        let run = fly(&m)?;
        let r = &run.result;
        println!(
            "run {k}: {:.1} s simulated in {:.1} s: {:.1}x real time; mission {:.1} s, {:.1} m, {}/{} points, {} of {} markers inspected, {} collision(s), {}{}",
            run.sim_s,
            run.wall_s,
            run.sim_s / run.wall_s.max(1e-9),
            r.mission_time_s,
            r.distance_m,
            r.exploration_points_reached,
            r.exploration_points_total,
            r.markers.iter().filter(|m| m.status == "inspected").count(),
            r.markers.len(),
            r.collisions,
            r.phase,
            if r.failures.is_empty() { String::new() } else { format!(" ({})", r.failures.join("; ")) },
        );
        let json = serde_json::to_value(r)?;
        for p in inspection_problems(&json, &m.world, &parsed) {
            println!("  inspection: {p}");
        }
        results.push(json.to_string());
    }
    if results.len() > 1 {
        let same = results.windows(2).all(|w| w[0] == w[1]);
        println!("mission.json identical across {} runs: {same}", results.len());
    }
    Ok(())
}
