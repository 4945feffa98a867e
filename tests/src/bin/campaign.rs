//! `campaign`: flies generated worlds (and, with `--shared`, the shared ones) in the lockstep host
//! and prints one table, a row per run as each ends and all in order at the end, with the summary
//! line (`uav_e2e::campaign`). Exits 0 only if every run succeeded, or, with `--min-success PCT`,
//! if at least that share did.
//!
//! Worlds alternate plant, arena, plant, ... (or `--sites plant` / `arena`), generator seeds
//! `--first-world` on; each flies simulator seeds 1..=`--seeds`. The drone measures each marker's
//! side with its depth camera, as for a user's site; `--sizes known` states them in
//! `[detection.marker_sizes]` instead. With `--save DIR` each world goes to `DIR/worlds/` (load one with
//! `uav-ground demo --world`), each `mission.json` to `DIR/results/`, each flight (true and estimated
//! position, setpoint, phase and task every 0.1 s) to `DIR/traces/` and the table to
//! `DIR/campaign.txt`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use uav_autonomy::worldgen::Site;
use uav_e2e::campaign::{CaseWorld, Flight, ROOT, run_all, table};

/// Printed for `--help` and with an unknown flag.
const USAGE: &str =
    "usage: campaign [--worlds N] [--seeds K] [--jobs J] [--sites plant,arena] [--first-world S]
                [--shared] [--sizes known|default] [--limit-s S] [--save DIR] [--min-success PCT]";

struct Args {
    worlds: u64,
    seeds: u64,
    jobs: usize,
    sites: Vec<Site>,
    first_world: u64,
    shared: bool,
    flight: Flight,
    save: Option<PathBuf>,
    min_success_pct: f64,
}

fn parse() -> anyhow::Result<Args> {
    let mut a = Args {
        worlds: 10,
        seeds: 1,
        jobs: 2,
        sites: vec![Site::Plant, Site::Arena],
        first_world: 1,
        shared: false,
        flight: Flight::default(),
        save: None,
        min_success_pct: 100.0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value\n{USAGE}"));
        match flag.as_str() {
            "--worlds" => a.worlds = value()?.parse().context("--worlds")?,
            "--seeds" => a.seeds = value()?.parse().context("--seeds")?,
            "--jobs" => a.jobs = value()?.parse().context("--jobs")?,
            "--first-world" => a.first_world = value()?.parse().context("--first-world")?,
            "--sites" => {
                a.sites = value()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, String>>()
                    .map_err(anyhow::Error::msg)?;
            }
            "--shared" => a.shared = true,
            "--sizes" => {
                a.flight.sizes_known = match value()?.as_str() {
                    "known" => true,
                    "default" => false,
                    other => anyhow::bail!("--sizes {other}: known or default\n{USAGE}"),
                }
            }
            "--limit-s" => a.flight.limit_s = value()?.parse().context("--limit-s")?,
            "--save" => a.save = Some(value()?.into()),
            "--min-success" => a.min_success_pct = value()?.parse().context("--min-success")?,
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    anyhow::ensure!(a.seeds >= 1 && a.jobs >= 1, "--seeds and --jobs must be at least 1\n{USAGE}");
    anyhow::ensure!(!a.sites.is_empty(), "--sites names no site\n{USAGE}");
    anyhow::ensure!(
        a.flight.limit_s.is_finite() && a.flight.limit_s > 0.0,
        "--limit-s must be positive\n{USAGE}"
    );
    Ok(a)
}

fn main() -> anyhow::Result<std::process::ExitCode> {
    if std::env::var_os("RUST_LOG").is_some() {
        uav_protocol::cli::init_logging();
    }
    let mut a = parse()?;
    a.flight.traces = a.save.as_ref().map(|d| d.join("traces"));
    let mut worlds = Vec::new();
    if a.shared {
        for (file, site) in
            [("config/worlds/plant_20x10.json", Site::Plant), ("config/worlds/arena_5x5.json", Site::Arena)]
        {
            worlds.push(CaseWorld::file(&Path::new(ROOT).join(file), site)?);
        }
    }
    for k in 0..a.worlds {
        let site = a.sites[(k as usize) % a.sites.len()];
        worlds.push(CaseWorld::generated(site, a.first_world + k)?);
    }
    if let Some(dir) = &a.save {
        std::fs::create_dir_all(dir.join("worlds"))?;
        std::fs::create_dir_all(dir.join("results"))?;
        std::fs::create_dir_all(dir.join("traces"))?;
        for w in &worlds {
            let path = dir.join("worlds").join(format!("{}.json", w.world.name));
            std::fs::write(&path, serde_json::to_string_pretty(&w.world)?)?;
        }
    }
    let cases: Vec<(CaseWorld, u64)> =
        worlds.iter().flat_map(|w| (1..=a.seeds).map(move |s| (w.clone(), s))).collect();
    println!("campaign: {} worlds x {} seeds on {} jobs", worlds.len(), a.seeds, a.jobs);
    let rows = run_all(cases, a.jobs, &a.flight, &|r| {
        // Each result as its run ends: a campaign cut short keeps what it flew.
        if let (Some(dir), Some(result)) = (&a.save, &r.result) {
            let path = dir.join("results").join(format!("{}-seed{}.json", r.world, r.seed));
            let written = uav_ground::json::to_string(result)
                .map_err(|e| e.to_string())
                .and_then(|t| std::fs::write(&path, t).map_err(|e| e.to_string()));
            if let Err(e) = written {
                eprintln!("campaign: {}: {e}", path.display());
            }
        }
        println!(
            "  {} seed {}: {} ({:.0} s simulated in {:.0} s){}",
            r.world,
            r.seed,
            if r.ok { "ok" } else { "FAILED" },
            r.mission_s,
            r.wall_s,
            if r.why.is_empty() { String::new() } else { format!(": {}", r.why.join("; ")) }
        );
    });
    let text = table(&rows);
    println!("\n{text}");
    if let Some(dir) = &a.save {
        std::fs::write(dir.join("campaign.txt"), &text)?;
    }
    let ok = rows.iter().filter(|r| r.ok).count() as f64;
    let pct = 100.0 * ok / (rows.len().max(1) as f64);
    // A verdict, not an error: one line and the exit code, no backtrace under RUST_BACKTRACE.
    if pct < a.min_success_pct {
        eprintln!("campaign: {pct:.1}% of runs succeeded, below {}%", a.min_success_pct);
        return Ok(std::process::ExitCode::FAILURE);
    }
    Ok(std::process::ExitCode::SUCCESS)
}
