//! `offload-bench`: the same plan requests answered by the drone's planner (its budget) and by a
//! ground planner (`ground_budget_factor` times it) over a real Zenoh link, in one run.
//!
//! Two Zenoh sessions on loopback: the "drone" one publishes the plant map (built from the
//! simulator's depth scans along the route, the drone's own `[mapping]`) and hosts
//! `plan/onboard`; the "ground" one mirrors that map from the delta, as the ground's plan host
//! does, and hosts `plan/ground`. Both are `uav_planning::service::run`. For each request it
//! prints, per host: latency as the drone sees it, compute time, the link's share (latency less
//! compute: the round trip), path cost, and what accepting a ground path costs the drone (the
//! check of that path against its own map, the only onboard work left when it offloads).
//!
//! Usage: `cargo run --release -p uav-e2e --bin offload-bench -- [--seeds 5] [--budget-ms 300]
//! [--frames 120]` (or `scripts/offload-bench.sh`).

use std::time::Duration;

use anyhow::{Context, bail};
use nalgebra::Point3;
use tokio::sync::watch;
use uav_autonomy::map::OccupancyMap;
use uav_autonomy::plan::env::{DroneShape, Environment, UnknownPolicy, Validity};
use uav_autonomy::plan::standard_problems;
use uav_drone::config::RawDroneConfig;
use uav_drone::nodes::navigator::NavConfig;
use uav_planning::map_wire::{delta_to_msg, snapshot_to_msg};
use uav_planning::mirror::MapMirror;
use uav_planning::offload::OffloadConfig;
use uav_planning::service::{self as planner, PlanService};
use uav_protocol::clock::Stopwatch;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{self, Header, PlanReply, PlanRequest, PlanStatus};
use uav_protocol::{Bus, Clock};

/// Printed for `--help` and with an unknown flag.
const USAGE: &str = "usage: offload-bench [--seeds 5] [--budget-ms 300] [--frames 120]";

struct Args {
    seeds: u64,
    budget_ms: u32,
    frames: usize,
}

fn args() -> anyhow::Result<Args> {
    let mut a = Args { seeds: 5, budget_ms: NavConfig::default().budget_ms, frames: 120 };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--seeds" => a.seeds = value()?.parse().context("--seeds")?,
            "--budget-ms" => a.budget_ms = value()?.parse().context("--budget-ms")?,
            "--frames" => a.frames = value()?.parse().context("--frames")?,
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    Ok(a)
}

/// One answer as the drone saw it.
struct Answer {
    latency_ms: f64,
    reply: PlanReply,
    /// The drone's check of the returned path against its own map, ms.
    check_ms: f64,
}

fn point(p: &Point3<f64>) -> msg::Point {
    msg::Point { x: p.x, y: p.y, z: p.z }
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The drone's acceptance check of `path`: every segment free for its sphere in its map.
fn check_path(validity: &Validity<'_>, path: &[msg::Point]) -> bool {
    let pts: Vec<Point3<f64>> = path.iter().map(|p| Point3::new(p.x, p.y, p.z)).collect();
    pts.windows(2).all(|w| validity.check_motion(&w[0], &w[1]).is_ok())
}

async fn ask(
    bus: &Bus,
    key: &keys::ServiceKey<PlanRequest, PlanReply>,
    request: &PlanRequest,
) -> anyhow::Result<(f64, PlanReply)> {
    let watch = Stopwatch::start();
    let reply: PlanReply = bus.query(key, request, Duration::from_secs(30)).await?;
    Ok((watch.elapsed_ms(), reply))
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let a = args()?;
    let world = uav_e2e::plant_scans::plant();
    let params = uav_protocol::config::load_validated::<RawDroneConfig>(None)?.mapping.map;
    let mut map = OccupancyMap::new(params.clone())?;
    for scan in uav_e2e::plant_scans::scans(a.frames, 1) {
        let (origin, points) = scan.in_world();
        map.insert_scan(&origin, &points);
    }
    let (free, occupied) = map.counts();
    let version = map.version();
    println!(
        "plant map from {} depth frames: {occupied} occupied, {free} free voxels of {} m, version {version}",
        a.frames, params.resolution_m
    );

    let (drone, ground, _endpoint) = uav_protocol::testing::loopback_pair().await?;
    let id = Id::new("1")?;
    let clock = Clock::real();
    let (stop, stopped) = watch::channel(false);
    let factor = OffloadConfig::default().ground_budget_factor;
    let services = [
        (drone.clone(), PlanService::onboard(&id)),
        (ground.clone(), PlanService::ground(&id, "bench", factor)),
    ];
    let mut hosts = tokio::task::JoinSet::new();
    for (bus, service) in services {
        let (id, clock, stopped) = (id.clone(), clock.clone(), stopped.clone());
        hosts.spawn(planner::run(
            uav_protocol::NodeContext::new(id, bus, clock, stopped),
            world.bounds,
            MapMirror::new(params.clone()),
            service,
        ));
    }
    // The drone's side of the map: the whole map as one delta, and the snapshot for late joiners.
    let snapshot = map.snapshot();
    let snapshots = drone.queryable(&keys::map_snapshot(&id)).await?;
    let reply = snapshot_to_msg(&snapshot, clock.now_ns());
    tokio::spawn(async move {
        while let Ok((_, request)) = snapshots.recv().await {
            let _ = request.reply(&reply).await;
        }
    });
    let mut deltas = drone.publisher(&keys::map_delta(&id)).await?;

    let problems = standard_problems(&world);
    let request = |p: &uav_autonomy::plan::Problem, seed: u64, n: u64| PlanRequest {
        header: Header::new(clock.now_ns(), "world"),
        request_id: n,
        requester: id.to_string(),
        start: point(&p.start),
        start_velocity: msg::Vector3 { x: 1.0, y: 0.0, z: 0.0 },
        goal: point(&p.goal),
        goal_tolerance_m: p.goal_tolerance_m,
        map_version: version,
        budget_ms: a.budget_ms,
        radius_m: NavConfig::default().radius_m,
        cruise_speed_m_s: 0.5,
        seed,
        ..PlanRequest::default()
    };
    // Both planners have the map when both answer at its version (bounded wait).
    let keys_by_host = [keys::plan_onboard(&id), keys::plan_ground(&id)];
    let mut synced = false;
    for _ in 0..50 {
        deltas.put(&delta_to_msg(&snapshot, clock.now_ns())).await?;
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut probe = request(&problems[0], 0, 0);
        probe.budget_ms = 1;
        let mut at = Vec::new();
        for key in &keys_by_host {
            at.push(ask(&drone, key, &probe).await.map_or(0, |(_, r)| r.map_version));
        }
        if at.iter().all(|v| *v == version) {
            synced = true;
            break;
        }
    }
    if !synced {
        bail!("the planners did not mirror the map within 10 s");
    }

    // What each plan's environment builds at its first query (the drone's path check goes without).
    let watch = Stopwatch::start();
    std::hint::black_box(uav_autonomy::plan::field::DistanceField::build(&map, &world.bounds, 1.0));
    println!("a planning environment's distance field over the plant: {:.1} ms to build", watch.elapsed_ms());
    let env = Environment::map(std::sync::Arc::new(map), world.bounds, UnknownPolicy::Free);
    let validity =
        Validity::new(&env, DroneShape::Sphere { radius_m: NavConfig::default().radius_m }, 0.0, 0.05);
    let mut answers: [Vec<Answer>; 2] = [Vec::new(), Vec::new()];
    let mut n = 1;
    for seed in 1..=a.seeds {
        for p in &problems {
            let req = request(p, seed, n);
            n += 1;
            for (host, key) in keys_by_host.iter().enumerate() {
                let (latency_ms, reply) = ask(&drone, key, &req).await?;
                let watch = Stopwatch::start();
                let ok = check_path(&validity, &reply.path);
                let check_ms = watch.elapsed_ms();
                std::hint::black_box(ok);
                answers[host].push(Answer { latency_ms, reply, check_ms });
            }
        }
    }
    let _ = stop.send(true);
    while hosts.join_next().await.is_some() {}

    println!(
        "{} requests ({} problems x {} seeds), onboard budget {} ms, ground x{factor}, drone radius {} m, loopback TCP\n",
        answers[0].len(),
        problems.len(),
        a.seeds,
        a.budget_ms,
        NavConfig::default().radius_m
    );
    println!(
        "| host | exact | latency ms p50 / p95 | compute ms p50 | round trip ms p50 / max | exact cost m p50 | cost / onboard's, both exact, p50 | drone's check of the path ms p50 |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    // Costs of exact answers only (an approximate path stops short of the goal).
    let exact_cost = |x: &Answer| (x.reply.status == PlanStatus::Exact).then_some(x.reply.cost_m);
    let onboard_cost: Vec<Option<f64>> = answers[0].iter().map(exact_cost).collect();
    for (host, name) in ["onboard", "ground"].iter().enumerate() {
        let xs = &answers[host];
        let exact = xs.iter().filter(|x| x.reply.status == PlanStatus::Exact).count();
        let lat: Vec<f64> = xs.iter().map(|x| x.latency_ms).collect();
        let rtt: Vec<f64> = xs.iter().map(|x| (x.latency_ms - x.reply.compute_time_ms).max(0.0)).collect();
        let ratio: Vec<f64> =
            xs.iter().zip(&onboard_cost).filter_map(|(x, c)| Some(exact_cost(x)? / (*c)?)).collect();
        println!(
            "| {name} | {exact}/{} | {:.0} / {:.0} | {:.0} | {:.2} / {:.2} | {:.2} | {:.3} | {:.2} |",
            xs.len(),
            percentile(lat.clone(), 0.5),
            percentile(lat, 0.95),
            percentile(xs.iter().map(|x| x.reply.compute_time_ms).collect(), 0.5),
            percentile(rtt.clone(), 0.5),
            percentile(rtt, 1.0),
            percentile(xs.iter().filter_map(exact_cost).collect(), 0.5),
            percentile(ratio, 0.5),
            percentile(xs.iter().map(|x| x.check_ms).collect(), 0.5),
        );
    }
    drone.close().await?;
    ground.close().await?;
    Ok(())
}
