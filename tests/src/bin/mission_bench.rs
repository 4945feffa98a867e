//! `mission-bench`: the whole mission as real processes (simulator, drone, ground on loopback), once
//! with the attention policy (`config/missions/explore_inspect.toml`) and once with the naive one
//! (`explore_then_inspect.toml`: finish exploring, then go back to inspect), same world and seed.
//! Prints mission time and distance (simulated, from the truth), the delay from each marker's first
//! sighting to the end of its inspection, the onboard process's CPU time per simulated second, and
//! how much faster than real time the run went.
//!
//! With `--compare offload` the two runs are instead the attention mission with every plan onboard
//! (`--offload never`) and under forced saturation (`auto` with a zero CPU threshold), with where
//! the plans were computed: how often the drone offloaded, and the onboard CPU that saved.
//!
//! Usage: `scripts/mission-bench.sh [--world FILE] [--speed X] [--seed N] [--out DIR]
//! [--compare policy|offload]`. The
//! binaries it starts are the ones next to it (the dev profile, optimized as the demo is). The real
//! time factor is that of processes paced by the simulator at `--speed`, not of a lockstep host.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, bail};
use uav_protocol::clock::Stopwatch;

/// Printed for `--help` and with an unknown flag.
const USAGE: &str =
    "usage: mission-bench [--world FILE] [--speed X] [--seed N] [--out DIR] [--compare policy|offload]";

struct Args {
    world: PathBuf,
    speed: f64,
    seed: u64,
    out: PathBuf,
    offload: bool,
}

fn args() -> anyhow::Result<Args> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut a = Args {
        world: root.join("config/worlds/plant_20x10.json"),
        speed: 5.0,
        seed: 1,
        out: std::env::temp_dir().join("mission-bench"),
        offload: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--world" => a.world = value()?.into(),
            "--speed" => a.speed = value()?.parse().context("--speed")?,
            "--seed" => a.seed = value()?.parse().context("--seed")?,
            "--out" => a.out = value()?.into(),
            "--compare" => match value()?.as_str() {
                "policy" => a.offload = false,
                "offload" => a.offload = true,
                other => bail!("--compare {other}: policy or offload"),
            },
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    Ok(a)
}

fn ground() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let path = exe.with_file_name("uav-ground");
    if !path.exists() {
        bail!(
            "{} not found: build uav-sim, uav-drone and uav-ground in the same profile first",
            path.display()
        );
    }
    Ok(path)
}

/// One mission with `mission` and `extra` demo flags; its `mission.json` and the wall-clock
/// seconds it took.
fn run(a: &Args, name: &str, mission: &Path, extra: &[&str]) -> anyhow::Result<(serde_json::Value, f64)> {
    let out = a.out.join(name);
    let watch = Stopwatch::start();
    let status = Command::new(ground()?)
        .arg("demo")
        .arg("--world")
        .arg(&a.world)
        .arg("--mission")
        .arg(mission)
        .args(extra)
        .args(["--speed", &a.speed.to_string(), "--seed", &a.seed.to_string(), "--out"])
        .arg(&out)
        .status()
        .context("starting uav-ground")?;
    let wall_s = watch.elapsed().as_secs_f64();
    let text = std::fs::read_to_string(out.join("mission.json"))
        .with_context(|| format!("{name}: no mission.json (the demo exited {status})"))?;
    Ok((serde_json::from_str(&text)?, wall_s))
}

fn main() -> anyhow::Result<()> {
    let a = args()?;
    let missions = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/missions");
    let runs: [(&str, &str, &[&str]); 2] = if a.offload {
        [
            ("never", "explore_inspect.toml", &["--offload", "never"]),
            ("auto-saturated", "explore_inspect.toml", &["--offload", "auto", "--offload-cpu-pct", "0"]),
        ]
    } else {
        [("attention", "explore_inspect.toml", &[]), ("naive", "explore_then_inspect.toml", &[])]
    };
    let mut rows = Vec::new();
    for (name, file, extra) in runs {
        let (r, wall_s) = run(&a, name, &missions.join(file), extra)?;
        rows.push((name, r, wall_s));
    }
    println!("\nworld {}, seed {}, --speed {}", a.world.display(), a.seed, a.speed);
    println!(
        "| policy | mission time s | distance m | points | inspected | collisions | sighting -> inspected s (per marker) | onboard CPU s per sim s | sim s per wall s | plans onboard / ground / fallbacks | ground round trip ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, r, wall_s) in &rows {
        let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
        let markers = r["markers"].as_array().cloned().unwrap_or_default();
        let inspected = markers.iter().filter(|m| m["status"] == "inspected").count();
        let delays: Vec<String> = markers
            .iter()
            .map(|m| match (m["first_seen_s"].as_f64(), m["inspected_s"].as_f64()) {
                (Some(s), Some(i)) => format!("{}: {:.0}", m["id"], i - s),
                _ => format!("{}: {}", m["id"], m["status"].as_str().unwrap_or("?")),
            })
            .collect();
        println!(
            "| {name} | {:.1} | {:.1} | {}/{} | {inspected}/{} | {} | {} | {:.3} | {:.1} | {} / {} / {} | {} |",
            f("mission_time_s"),
            f("distance_m"),
            r["exploration_points_reached"],
            r["exploration_points_total"],
            markers.len(),
            r["collisions"],
            delays.join(", "),
            f("onboard_cpu_s_per_sim_s"),
            f("mission_time_s") / wall_s,
            r["planner"]["onboard"],
            r["planner"]["ground"],
            r["planner"]["fallbacks"],
            r["planner"]["ground_rtt_ms"].as_f64().map_or("-".into(), |ms| format!("{ms:.1}")),
        );
    }
    Ok(())
}
