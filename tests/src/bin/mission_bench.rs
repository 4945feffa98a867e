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
//! With `--compare paper` the runs are the paper's two experiments as this project flies them: the
//! plant simulation (`plant_20x10.json`, `explore_inspect.toml`) and the arena test with its 0.1 m
//! markers stated in the mission (`arena_5x5_paper.json`, `arena_paper.toml`), printed beside the
//! figures the paper reports (`../shared/reference/paper.txt`, section IV).
//!
//! Usage: `scripts/mission-bench.sh [--world FILE] [--speed X] [--seed N] [--out DIR]
//! [--compare policy|offload|paper]`. The
//! binaries it starts are the ones next to it (the dev profile, optimized as the demo is). The real
//! time factor is that of processes paced by the simulator at `--speed`, not of a lockstep host.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, bail};
use uav_protocol::clock::Stopwatch;

/// Printed for `--help` and with an unknown flag.
const USAGE: &str =
    "usage: mission-bench [--world FILE] [--speed X] [--seed N] [--out DIR] [--compare policy|offload|paper]";

struct Args {
    world: PathBuf,
    speed: f64,
    seed: u64,
    out: PathBuf,
    compare: Compare,
}

/// What the two runs compare.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Compare {
    Policy,
    Offload,
    Paper,
}

fn args() -> anyhow::Result<Args> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut a = Args {
        world: root.join("config/worlds/plant_20x10.json"),
        speed: 5.0,
        seed: 1,
        out: std::env::temp_dir().join("mission-bench"),
        compare: Compare::Policy,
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
                "policy" => a.compare = Compare::Policy,
                "offload" => a.compare = Compare::Offload,
                "paper" => a.compare = Compare::Paper,
                other => bail!("--compare {other}: policy, offload or paper"),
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

/// One mission with `mission` on `world` and `extra` demo flags; its `mission.json` and the
/// wall-clock seconds it took.
fn run(
    a: &Args,
    name: &str,
    world: &Path,
    mission: &Path,
    extra: &[&str],
) -> anyhow::Result<(serde_json::Value, f64)> {
    let out = a.out.join(name);
    let watch = Stopwatch::start();
    let status = Command::new(ground()?)
        .arg("demo")
        .arg("--world")
        .arg(world)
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
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    if a.compare == Compare::Paper {
        let mut ours = Vec::new();
        for (name, world, mission) in [
            ("plant", "plant_20x10.json", "explore_inspect.toml"),
            ("arena", "arena_5x5_paper.json", "arena_paper.toml"),
        ] {
            let mission = config.join("missions").join(mission);
            let (r, _) = run(&a, name, &config.join("worlds").join(world), &mission, &[])?;
            let cruise_m_s =
                uav_autonomy::executive::Mission::parse(&std::fs::read_to_string(&mission)?, "m")
                    .map_err(anyhow::Error::msg)?
                    .cruise_m_s;
            ours.push((r, cruise_m_s));
        }
        print_paper_table(&ours[0], &ours[1], a.seed);
        return Ok(());
    }
    let runs: [(&str, &str, &[&str]); 2] = if a.compare == Compare::Offload {
        [
            ("never", "explore_inspect.toml", &["--offload", "never"]),
            ("auto-saturated", "explore_inspect.toml", &["--offload", "auto", "--offload-cpu-pct", "0"]),
        ]
    } else {
        [("attention", "explore_inspect.toml", &[]), ("naive", "explore_then_inspect.toml", &[])]
    };
    let mut rows = Vec::new();
    for (name, file, extra) in runs {
        let (r, wall_s) = run(&a, name, &a.world, &config.join("missions").join(file), extra)?;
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
            .map(|m| match (m["first_seen_at_s"].as_f64(), m["inspected_at_s"].as_f64()) {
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

/// The paper's figures (section IV) beside ours: `plant` and `arena` are each run's
/// `mission.json` and the mission's cruise speed.
fn print_paper_table(plant: &(serde_json::Value, f64), arena: &(serde_json::Value, f64), seed: u64) {
    let first_seen = |r: &serde_json::Value| {
        let markers = r["markers"].as_array().cloned().unwrap_or_default();
        markers.iter().filter_map(|m| m["first_seen_at_s"].as_f64()).reduce(f64::min)
    };
    let inspected = |r: &serde_json::Value| {
        let markers = r["markers"].as_array().cloned().unwrap_or_default();
        let done = markers.iter().filter(|m| m["status"] == "inspected").count();
        format!("{done} of {}", markers.len())
    };
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().map_or("-".into(), |v| format!("{v:.1}"));
    let cpu = |r: &serde_json::Value| {
        r["onboard_cpu_s_per_sim_s"].as_f64().map_or("-".into(), |v| format!("{:.0}% of one core", v * 100.0))
    };
    let secs = |v: Option<f64>| v.map_or("-".into(), |s| format!("{s:.1}"));
    let ((p, p_cruise), (a, a_cruise)) = (plant, arena);
    println!("\nthe paper's experiments, seed {seed}, as processes");
    println!(
        "| figure | paper: plant (simulation) | ours: plant | paper: arena (real, 0.1 m markers) | ours: arena (0.1 m stated) |"
    );
    println!("|---|---|---|---|---|");
    println!(
        "| first marker detected, s | about 60 | {} | on the way to the first point | {} |",
        secs(first_seen(p)),
        secs(first_seen(a))
    );
    println!(
        "| mission time, s | not given | {} | about 300 (five minutes) | {} |",
        f(p, "mission_time_s"),
        f(a, "mission_time_s")
    );
    println!("| distance, m | not given | {} | not given | {} |", f(p, "distance_m"), f(a, "distance_m"));
    println!("| cruise speed, m/s | not given | {p_cruise} | 0.3 | {a_cruise} |");
    println!(
        "| exploration points | 10 | {}/{} | 4 | {}/{} |",
        p["exploration_points_reached"],
        p["exploration_points_total"],
        a["exploration_points_reached"],
        a["exploration_points_total"]
    );
    println!("| spots inspected | one shown (Fig. 7) | {} | 2 of 2 | {} |", inspected(p), inspected(a));
    println!(
        "| companion CPU | not given | {} | 86% average (RealSense drivers the heaviest) | {} |",
        cpu(p),
        cpu(a)
    );
}
