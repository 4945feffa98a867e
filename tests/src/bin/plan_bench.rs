//! `plan-bench`: our RRT* against OMPL's RRTstar on the same problems with the same validity model,
//! in one run: the plant world's standard problems, a 0.35 m sphere, budgets 50 / 200 / 1000 ms, ten
//! seeds. Per budget: success rate and median path length relative to a reference optimum (the
//! shortest 5 cm grid path, shortcut to taut), raw and simplified (80% searching, 20% simplifying,
//! the same split for both), and each validity checker's rate on random states; our map-based
//! checker's rate too.
//!
//! Usage: `cargo run --release -p uav-e2e --bin plan-bench -- [--seeds 10] [--ompl BIN]`
//! (or `scripts/plan-bench.sh`, which builds the OMPL reference).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::process::Command;

use anyhow::{Context, bail};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uav_autonomy::map::{MapParams, OccupancyMap};
use uav_autonomy::plan::env::{DroneShape, Environment, UnknownPolicy, Validity};
use uav_autonomy::plan::grid::shortest_grid_path;
use uav_autonomy::plan::in_map::{PlanSettings, plan};
use uav_autonomy::plan::{Status, Termination, path_length, simplify, standard_problems};
use uav_protocol::clock::Stopwatch;

/// Printed for `--help` and with an unknown flag.
const USAGE: &str = "usage: plan-bench [--seeds 10] [--ompl BIN]";

const RADIUS_M: f64 = 0.35;
const BUDGETS_MS: [f64; 3] = [50.0, 200.0, 1000.0];

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn rate(validity: &Validity<'_>, bounds: &uav_autonomy::world::Bounds) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let states: Vec<Point3<f64>> = (0..2_000_000)
        .map(|_| {
            Point3::new(
                rng.random_range(bounds.min[0]..bounds.max[0]),
                rng.random_range(bounds.min[1]..bounds.max[1]),
                rng.random_range(bounds.min[2]..bounds.max[2]),
            )
        })
        .collect();
    let watch = Stopwatch::start();
    let valid = states.iter().filter(|p| validity.is_valid(p)).count();
    std::hint::black_box(valid);
    states.len() as f64 / watch.elapsed().as_secs_f64()
}

fn main() -> anyhow::Result<()> {
    let mut seeds = 10u64;
    let mut ompl = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seeds" => seeds = args.next().context("--seeds N")?.parse()?,
            "--ompl" => ompl = Some(args.next().context("--ompl BIN")?),
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    let world = uav_e2e::plant_scans::plant();
    let env = Environment::world(&world);
    let validity = Validity::new(&env, DroneShape::Sphere { radius_m: RADIUS_M }, 0.0, 0.05);
    let problems = standard_problems(&world);
    // Reference optima: the shortest 5 cm grid path pulled taut by a long simplification.
    let optima: Vec<f64> = problems
        .iter()
        .map(|p| {
            let grid = shortest_grid_path(&validity, &p.start, &p.goal, 0.05)
                .expect("every standard problem is solvable");
            path_length(&simplify::simplify(&grid, &validity, &Termination::iterations(20_000), 7))
        })
        .collect();
    println!(
        "plant world, {} problems, sphere {RADIUS_M} m, {seeds} seeds; optima {:?} m",
        problems.len(),
        optima.iter().map(|o| (o * 100.0).round() / 100.0).collect::<Vec<_>>()
    );
    // (budget, mode) -> (solved, runs, ratios) for ours and OMPL's.
    let mut ours: BTreeMap<(u64, &str), (u32, u32, Vec<f64>)> = BTreeMap::new();
    for seed in 1..=seeds {
        for (i, p) in problems.iter().enumerate() {
            for budget in BUDGETS_MS {
                for (mode, simplify) in [("raw", false), ("simplified", true)] {
                    let out = plan(
                        &env,
                        p,
                        &PlanSettings {
                            radius_m: RADIUS_M,
                            margin_m: 0.0,
                            budget_ms: budget,
                            seed,
                            simplify,
                            resolution_m: 0.05,
                            deterministic: false,
                        },
                    );
                    let e = ours.entry((budget as u64, mode)).or_default();
                    e.1 += 1;
                    if out.solution.status == Status::Exact {
                        e.0 += 1;
                        e.2.push(path_length(&out.path) / optima[i]);
                    }
                }
            }
        }
    }
    let ours_rate = rate(&validity, &world.bounds);
    let mut theirs: BTreeMap<(u64, String), (u32, u32, Vec<f64>)> = BTreeMap::new();
    let mut theirs_rate = f64::NAN;
    if let Some(bin) = &ompl {
        let mut text = String::new();
        let b = &world.bounds;
        writeln!(
            text,
            "bounds {} {} {} {} {} {}",
            b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
        )?;
        writeln!(text, "radius {RADIUS_M}")?;
        for bx in &world.boxes {
            let h = bx.half_extents();
            writeln!(
                text,
                "box {} {} {} {} {} {} {}",
                bx.center[0],
                bx.center[1],
                bx.center[2],
                h.x,
                h.y,
                h.z,
                bx.yaw_deg.to_radians()
            )?;
        }
        for p in &problems {
            writeln!(
                text,
                "problem {} {} {} {} {} {} {}",
                p.start.x, p.start.y, p.start.z, p.goal.x, p.goal.y, p.goal.z, p.goal_tolerance_m
            )?;
        }
        writeln!(text, "budgets {}", BUDGETS_MS.map(|b| b.to_string()).join(" "))?;
        let file = std::env::temp_dir().join(format!("plan-bench-{}.txt", std::process::id()));
        std::fs::write(&file, text)?;
        for seed in 1..=seeds {
            let out =
                Command::new(bin).arg(&file).arg(seed.to_string()).output().context("running ompl_ref")?;
            if !out.status.success() {
                bail!("ompl_ref failed: {}", String::from_utf8_lossy(&out.stderr));
            }
            for line in String::from_utf8_lossy(&out.stdout).lines() {
                let w: Vec<&str> = line.split_whitespace().collect();
                match w.as_slice() {
                    ["run", i, budget, mode, solved, length, _] => {
                        let e = theirs.entry((budget.parse()?, (*mode).to_string())).or_default();
                        e.1 += 1;
                        if *solved == "1" {
                            e.0 += 1;
                            e.2.push(length.parse::<f64>()? / optima[i.parse::<usize>()?]);
                        }
                    }
                    ["checks_per_s", r, ..] => theirs_rate = r.parse()?,
                    _ => {}
                }
            }
        }
        let _ = std::fs::remove_file(&file);
    }
    println!(
        "{:>8} {:>11} | {:>8} {:>13} | {:>8} {:>13}",
        "budget", "path", "ours ok", "ours median", "OMPL ok", "OMPL median"
    );
    for ((budget, mode), (ok, n, ratios)) in &ours {
        let t = theirs.get(&(*budget, (*mode).to_string()));
        let (tok, tn, tmed) = t.map_or((0, 0, f64::NAN), |(a, b, r)| (*a, *b, median(r.clone())));
        println!(
            "{budget:>6}ms {mode:>11} | {:>7.0}% {:>+12.2}% | {:>7} {:>+12.2}%",
            f64::from(*ok) / f64::from(*n) * 100.0,
            (median(ratios.clone()) - 1.0) * 100.0,
            if tn == 0 { "-".to_string() } else { format!("{:.0}%", f64::from(tok) / f64::from(tn) * 100.0) },
            (tmed - 1.0) * 100.0,
        );
    }
    println!(
        "validity checks/s, exact sphere against the plant's boxes: ours {:.2} M, OMPL's checker {:.2} M",
        ours_rate / 1e6,
        theirs_rate / 1e6
    );
    // The map-based checker: the plant mapped from 100 depth frames.
    let mut map = OccupancyMap::new(MapParams::default())?;
    for scan in uav_e2e::plant_scans::scans(100, 2) {
        let (o, pts) = scan.in_world();
        map.insert_scan(&o, &pts);
    }
    let map_env = Environment::map_with_field(map, world.bounds, UnknownPolicy::Free);
    let map_validity = Validity::new(&map_env, DroneShape::Sphere { radius_m: RADIUS_M }, 0.0, 0.05);
    println!(
        "validity checks/s against the 0.1 m occupancy map: {:.2} M",
        rate(&map_validity, &world.bounds) / 1e6
    );
    Ok(())
}
