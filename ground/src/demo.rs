//! `uav-ground demo`: simulator, drone and ground station as separate processes on loopback, in Zenoh
//! peer mode with no router.
//!
//! It starts `uav-sim` and `uav-drone` (fc, health, mapping, planner and mission nodes) next to this
//! binary (MAVLink between them on a free loopback UDP port), waits until the drone is alive, reports
//! health and has its PX4 link, then sends `start` to the drone's mission: it takes off, explores the
//! world's points in a map it builds from its depth camera (planning around what it sees) and lands,
//! while the ground follows `mission/status` and the simulator's ground truth. It prints the status
//! table, writes `status.json` (with the flight's figures) into the output folder and stops the drone,
//! then the simulator, with SIGTERM. Detection and inspection of spots come with the executive.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{Context, bail};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tokio::process::{Child, Command};
use uav_protocol::keys;
use uav_protocol::msg::{Collision, CommandKind, MissionPhase, PoseStamped};
use uav_protocol::testing::{free_tcp_endpoint, free_udp_port};
use uav_protocol::{Bus, Clock, Id};

use uav_drone::config_offload::OffloadPolicy;

use crate::result::{MissionResult, Observer};
use crate::status::{self, DroneStatus};

/// Demo settings.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// World file.
    pub world: PathBuf,
    /// Simulation speed-up.
    pub speed: f64,
    /// Output folder.
    pub out: PathBuf,
    /// Give up after this long (real seconds).
    pub timeout_s: f64,
    /// Mission file for the executive (`None`: the drone's built-in explore-and-inspect mission).
    pub mission: Option<PathBuf>,
    /// Seed of the simulator's random processes.
    pub seed: u64,
    /// Write the `.rrd` only; without it a Rerun viewer is also started live when `rerun` is on
    /// the PATH.
    pub headless: bool,
    /// Fault file for the simulator (`config/faults/`).
    pub faults: Option<PathBuf>,
    /// The drone's offload policy; unless `Never` this ground hosts a planner for it.
    pub offload: OffloadPolicy,
    /// The drone's saturation threshold for `auto`, percent of all cores (0 forces offloading);
    /// `None` keeps its default.
    pub offload_cpu_pct: Option<f64>,
    /// The ground planner leaves after this many simulated seconds (a ground lost mid-mission).
    pub ground_planner_s: Option<f64>,
}

/// What the demo saw.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// Status of every drone at the end.
    pub drones: Vec<DroneStatus>,
    /// Simulation time seen by the ground, s.
    pub sim_time_s: f64,
    /// The scripted flight.
    pub flight: FlightSummary,
    /// `mission.json`.
    pub result: MissionResult,
}

/// Figures of the scripted flight, from the simulator's ground truth.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FlightSummary {
    /// Highest true altitude, m.
    pub max_altitude_m: f64,
    /// True position at the end, m.
    pub final_position_m: [f64; 3],
    /// Collisions reported by the simulator.
    pub collisions: u64,
    /// Exploration points reached, of the mission's total.
    pub exploration_points_reached: u32,
    /// Exploration points in the mission.
    pub exploration_points_total: u32,
    /// Plans the drone requested.
    pub plans: u32,
    /// Inspection targets the drone found, inspected and skipped.
    pub spots_found: u32,
    /// Of them, inspected.
    pub spots_inspected: u32,
    /// Of them, skipped (with the reason in the executive state).
    pub spots_skipped: u32,
    /// The mission's last error, empty if none.
    pub last_error: String,
    /// Simulated time from the takeoff command to the landed ack, s.
    pub flight_time_s: f64,
}

/// True if `program` is an executable file in a folder of the PATH.
fn on_path(program: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|d| d.join(program).is_file()))
}

fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot locate uav-ground")?;
    let path = exe.with_file_name(name);
    if !path.exists() {
        bail!("{} not found next to {}: build it first (scripts/demo.sh does)", name, exe.display());
    }
    Ok(path)
}

fn spawn(program: &Path, args: &[String], log: &Path) -> anyhow::Result<Child> {
    let log_file = std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("cannot start {}", program.display()))
}

/// Ends a child with SIGTERM, then SIGKILL after `grace`.
async fn stop(child: &mut Child, grace: Duration) {
    if let Some(pid) = child.id().and_then(|p| i32::try_from(p).ok()) {
        let _ = kill(Pid::from_raw(pid), Signal::SIGTERM);
    }
    if tokio::time::timeout(grace, child.wait()).await.is_err() {
        let _ = child.kill().await;
    }
}

/// Left out of the demo's recording (see `run`).
pub const RECORD_EXCLUDE: [&str; 2] = ["uav/*/sensor/depth", "uav/*/sensor/rgb"];

/// Runs the demo; `Ok` only if the drone came up, flew the mission and the mission succeeded
/// (every exploration point reached, every marker inspected, no collision).
pub async fn run(opts: &DemoOptions) -> anyhow::Result<DemoOutcome> {
    let world = uav_autonomy::world::World::load(&opts.world)?;
    let mission_text = match &opts.mission {
        Some(f) => std::fs::read_to_string(f)
            .with_context(|| format!("cannot read the mission file {}", f.display()))?,
        None => uav_autonomy::executive::DEFAULT_MISSION.to_string(),
    };
    let origin =
        opts.mission.as_ref().map_or_else(|| "the built-in mission".to_string(), |f| f.display().to_string());
    let mission =
        uav_autonomy::executive::Mission::parse(&mission_text, &origin).map_err(|e| anyhow::anyhow!(e))?;
    std::fs::create_dir_all(&opts.out).with_context(|| format!("cannot create {}", opts.out.display()))?;
    let endpoint = free_tcp_endpoint()?;
    let bus =
        Bus::open(uav_protocol::config::zenoh_config(None, &[], std::slice::from_ref(&endpoint))?).await?;
    let _ground_token = bus.liveliness_token(&keys::ground_alive(&Id::new("ground")?)).await?;
    let clock = bus.sim_clock().await?;
    // Everything the flight puts on the network goes into the recording, from before the
    // processes start, but the raw camera streams: they would be gigabytes for the plant, and the
    // map deltas, detections and inspection captures hold what the drone made of them.
    let recording_path = opts.out.join("mission.mcap");
    let file = std::fs::File::create(&recording_path)
        .with_context(|| format!("cannot create {}", recording_path.display()))?;
    let (stop_recording, recording_stopped) = tokio::sync::watch::channel(false);
    let recording = {
        let (bus, clock) = (bus.clone(), clock.clone());
        tokio::spawn(async move {
            let mut stopped = recording_stopped;
            crate::record::record(
                &bus,
                &clock,
                &["uav/**".to_string(), "sim/**".to_string()],
                &RECORD_EXCLUDE.map(String::from),
                std::io::BufWriter::new(file),
                None,
                Duration::from_secs(1),
                async move {
                    let _ = stopped.wait_for(|s| *s).await;
                },
            )
            .await
        })
    };
    // The viewer: always the .rrd, and live in a Rerun viewer unless headless.
    let rrd_path = opts.out.join("mission.rrd");
    let mut sinks = vec![crate::view::Sink::Save(rrd_path.clone())];
    if !opts.headless {
        if on_path("rerun") {
            sinks.push(crate::view::Sink::Spawn);
        } else {
            println!(
                "demo: no `rerun` on the PATH: not showing the flight live (open {} later)",
                rrd_path.display()
            );
        }
    }
    let viewers: Vec<_> = sinks
        .into_iter()
        .map(|sink| {
            let (bus, world, mut stopped) = (bus.clone(), world.clone(), stop_recording.subscribe());
            tokio::spawn(async move {
                let opts = crate::view::ViewOptions { sink, world: Some(world), image_rate_hz: 0.2 };
                crate::view::run(&bus, &opts, async move {
                    let _ = stopped.wait_for(|s| *s).await;
                })
                .await
            })
        })
        .collect();
    let connect = ["--connect".to_string(), endpoint.clone()];
    let mavlink_port = free_udp_port()?;
    let mut sim_args = vec![
        "--world".to_string(),
        opts.world.display().to_string(),
        "--speed".into(),
        opts.speed.to_string(),
        "--mavlink-port".into(),
        mavlink_port.to_string(),
        "--no-gcs-link".into(),
        "--seed".into(),
        opts.seed.to_string(),
        // The depth camera feeds the map; colour images feed the marker detection, which looks at
        // a few per second.
        "--rgb-rate".into(),
        "5".into(),
    ];
    if let Some(f) = &opts.faults {
        sim_args.extend(["--faults".to_string(), f.display().to_string()]);
    }
    sim_args.extend(connect.iter().cloned());
    let mut sim = spawn(&sibling("uav-sim")?, &sim_args, &opts.out.join("uav-sim.log"))?;
    let mut drone_args = vec![
        "run".to_string(),
        "--sim-time".into(),
        "--id".into(),
        "1".into(),
        "--fc-url".into(),
        format!("udpin://127.0.0.1:{mavlink_port}"),
        "--world".into(),
        opts.world.display().to_string(),
        "--nodes".into(),
        "fc,health,mapping,planner,detection,mission".into(),
    ];
    // The drone's configuration: the built-in one with the offload policy asked for.
    let drone_config = opts.out.join("drone.toml");
    let mut offload = format!("policy = \"{}\"\n", opts.offload.name());
    if let Some(pct) = opts.offload_cpu_pct {
        let _ = writeln!(offload, "cpu_threshold_pct = {pct:?}");
    }
    std::fs::write(&drone_config, format!("# Written by uav-ground demo.\n[offload]\n{offload}"))
        .with_context(|| format!("cannot write {}", drone_config.display()))?;
    drone_args.extend(["--config".to_string(), drone_config.display().to_string()]);
    drone_args.extend(connect.iter().cloned());
    // The ground planner, unless offloading is off; it may be told to leave mid-mission.
    let (stop_planner, planner_stopped) = tokio::sync::watch::channel(false);
    // The drone runs its built-in [mapping]: the mirror must use the same voxels.
    let drone_map =
        uav_protocol::config::load_validated::<uav_drone::config::RawDroneConfig>(None)?.mapping.map;
    let planner = (opts.offload != OffloadPolicy::Never).then(|| {
        let host = crate::plan_host::PlanHost {
            drones: vec![Id::new("1").expect("a valid id")],
            ground_id: "ground".into(),
            bounds: world.bounds,
            map: drone_map.clone(),
            budget_factor: uav_drone::config_offload::OffloadConfig::default().ground_budget_factor,
        };
        let (bus, clock) = (bus.clone(), clock.clone());
        tokio::spawn(async move { crate::plan_host::run(&bus, &clock, &host, planner_stopped).await })
    });
    if let Some(after_s) = opts.ground_planner_s {
        let (clock, stop_planner) = (clock.clone(), stop_planner.clone());
        tokio::spawn(async move {
            clock.sleep_until(uav_protocol::clock::secs_to_ns(after_s)).await;
            println!("demo: the ground planner leaves at {after_s:.0} s");
            let _ = stop_planner.send(true);
        });
    }
    let mut drone = spawn(&sibling("uav-drone")?, &drone_args, &opts.out.join("uav-drone.log"))?;
    println!("demo: simulator and drone started; logs in {}", opts.out.display());

    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(opts.timeout_s);
    let result = loop {
        if tokio::time::Instant::now() > deadline {
            break Err(anyhow::anyhow!(
                "drone 1 did not come up within {} s; see the logs in {}",
                opts.timeout_s,
                opts.out.display()
            ));
        }
        if let Ok(Some(code)) = sim.try_wait() {
            break Err(anyhow::anyhow!(
                "uav-sim exited early ({code}); see {}",
                opts.out.join("uav-sim.log").display()
            ));
        }
        if let Ok(Some(code)) = drone.try_wait() {
            break Err(anyhow::anyhow!(
                "uav-drone exited early ({code}); see {}",
                opts.out.join("uav-drone.log").display()
            ));
        }
        let drones = status::collect(&bus, Duration::from_millis(1500)).await?;
        let ready = drones
            .iter()
            .any(|d| d.id == "1" && d.alive && d.cpu_pct.is_some() && d.fc_connected == Some(true));
        if ready && clock.now_ns() > 0 {
            break Ok(());
        }
    };
    let result = match result {
        Ok(()) => {
            println!("demo: drone 1 is up with its PX4 link; flying");
            let remaining = deadline.saturating_duration_since(tokio::time::Instant::now());
            match tokio::time::timeout(remaining, fly(&bus, &clock, &mission_text, drone.id())).await {
                Ok(Ok((flight, seen))) => {
                    let drones = status::collect(&bus, Duration::from_millis(1500)).await?;
                    Ok(DemoOutcome {
                        drones,
                        sim_time_s: uav_protocol::clock::ns_to_secs(clock.now_ns()),
                        flight,
                        result: MissionResult::build(&world, &mission, opts.seed, &seen),
                    })
                }
                Ok(Err(e)) => Err(e),
                Err(_) => Err(anyhow::anyhow!("the flight did not finish within {} s", opts.timeout_s)),
            }
        }
        Err(e) => Err(e),
    };
    // The drone first: stopped in flight it lands, which needs the simulator running.
    stop(&mut drone, Duration::from_secs(5)).await;
    stop(&mut sim, Duration::from_secs(5)).await;
    let _ = stop_recording.send(true);
    let _ = stop_planner.send(true);
    if let Some(p) = planner {
        match p.await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => println!("demo: the ground planner failed: {e:#}"),
            Err(e) => println!("demo: the ground planner failed: {e}"),
        }
    }
    let recorded = recording.await.map_err(|e| anyhow::anyhow!("the recorder failed: {e}"))?;
    for v in viewers {
        match v.await {
            Ok(Ok(n)) => tracing::info!("demo: {n} messages shown"),
            Ok(Err(e)) => println!("demo: the viewer failed: {e:#}"),
            Err(e) => println!("demo: the viewer failed: {e}"),
        }
    }
    let outcome = result?;
    let recorded = recorded.with_context(|| format!("recording {}", recording_path.display()))?;
    println!(
        "demo: recorded {} messages on {} channels to {}",
        recorded.messages,
        recorded.channels.len(),
        recording_path.display()
    );
    print!("{}", status::render_table(&outcome.drones));
    println!("demo: simulation time {:.1} s", outcome.sim_time_s);
    println!(
        "demo: explored {} of {} points, inspected {} of {} spots found ({} skipped) with {} plans, flew to {:.2} m and landed at ({:.2}, {:.2}, {:.2}) in {:.1} s of simulated time, {} collision(s)",
        outcome.flight.exploration_points_reached,
        outcome.flight.exploration_points_total,
        outcome.flight.spots_inspected,
        outcome.flight.spots_found,
        outcome.flight.spots_skipped,
        outcome.flight.plans,
        outcome.flight.max_altitude_m,
        outcome.flight.final_position_m[0],
        outcome.flight.final_position_m[1],
        outcome.flight.final_position_m[2],
        outcome.flight.flight_time_s,
        outcome.flight.collisions
    );
    let json = serde_json::json!({
        "world": opts.world.display().to_string(),
        "sim_time_s": outcome.sim_time_s,
        "flight": outcome.flight,
        "drones": outcome.drones,
    });
    let path = opts.out.join("status.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("demo: wrote {}", path.display());
    for m in &outcome.result.markers {
        let reason = if m.reason.is_empty() { String::new() } else { format!(": {}", m.reason) };
        println!("demo: marker {} {} ({} captures){reason}", m.id, m.status, m.viewpoints.len());
    }
    println!("demo: wrote {} (open it with `rerun {}`)", rrd_path.display(), rrd_path.display());
    let report = std::fs::File::open(&recording_path).map_err(anyhow::Error::from).and_then(|f| {
        crate::report::report(
            std::io::BufReader::new(f),
            &recording_path.display().to_string(),
            &opts.out.join("report"),
        )
    });
    match report {
        Ok(r) => println!("demo: wrote {} ({} spots, {} images)", r.html.display(), r.spots, r.images),
        Err(e) => println!("demo: no report: {e:#}"),
    }
    let path = opts.out.join("mission.json");
    std::fs::write(&path, serde_json::to_string_pretty(&outcome.result)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("demo: wrote {}", path.display());
    bus.close().await?;
    let failures = outcome.result.failures();
    if !failures.is_empty() {
        bail!("the mission did not succeed: {}", failures.join("; "));
    }
    Ok(outcome)
}

/// Starts the mission on drone 1 and follows its status until it completes (or fails).
async fn mission(
    bus: &Bus,
    summary: &std::sync::Mutex<FlightSummary>,
    seen: &std::sync::Mutex<Observer>,
    text: &str,
) -> anyhow::Result<()> {
    let id = Id::new("1")?;
    let status = bus.subscriber(&keys::mission_status(&id)).await?;
    let ack =
        crate::control::send(bus, &id, CommandKind::Start, text.to_string(), 1, Duration::from_secs(30))
            .await?;
    if !ack.accepted {
        bail!("the drone refused the mission: {}", ack.reason);
    }
    println!("demo: mission started: {}", ack.reason);
    loop {
        let s = status.recv().await?.msg;
        if let Ok(mut o) = seen.lock() {
            o.status(&s);
        }
        if let Ok(mut f) = summary.lock() {
            f.exploration_points_reached = s.exploration_points_reached;
            f.exploration_points_total = s.exploration_points_total;
            f.plans = s.plans_onboard;
            f.spots_found = s.spots_found;
            f.spots_inspected = s.spots_inspected;
            f.spots_skipped = s.spots_skipped;
            f.last_error.clone_from(&s.last_error);
        }
        // Every way a mission ends; mission.json says whether it succeeded.
        if matches!(
            s.phase,
            MissionPhase::Completed | MissionPhase::Failed | MissionPhase::Aborted | MissionPhase::Landed
        ) {
            return Ok(());
        }
    }
}

/// The flight: the mission, watched on the simulator's ground truth.
async fn fly(
    bus: &Bus,
    clock: &Clock,
    mission_text: &str,
    drone_pid: Option<u32>,
) -> anyhow::Result<(FlightSummary, Observer)> {
    let vehicle = Id::new("1")?;
    let truth = bus.subscriber(&keys::truth_pose(&vehicle)).await?;
    let collisions = bus.subscriber(&keys::truth_collision(&vehicle)).await?;
    let captures = bus.subscriber(&keys::capture(&vehicle)).await?;
    let targets = bus.subscriber(&keys::targets(&vehicle)).await?;
    let executive = bus.subscriber(&keys::executive(&vehicle)).await?;
    let detections = bus.subscriber(&keys::detections(&vehicle)).await?;
    let summary = std::sync::Arc::new(std::sync::Mutex::new(FlightSummary::default()));
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Observer::default()));
    let watcher = {
        let (summary, observer) = (summary.clone(), seen.clone());
        let observe = move |f: &dyn Fn(&mut Observer)| {
            if let Ok(mut o) = observer.lock() {
                f(&mut o);
            }
        };
        tokio::spawn(async move {
            loop {
                tokio::select! {
                    pose = truth.recv() => match pose {
                        Ok(r) => {
                            record(&summary, &r.msg);
                            observe(&|o| o.truth(&r.msg));
                        }
                        Err(e) => tracing::warn!("demo: truth pose: {e}"),
                    },
                    c = collisions.recv() => match c {
                        Ok(r) => {
                            note_collision(&summary, &r.msg);
                            observe(&|o| o.collisions(r.msg.count));
                        }
                        Err(e) => tracing::warn!("demo: collision: {e}"),
                    },
                    c = captures.recv() => match c {
                        Ok(r) => observe(&|o| o.capture(&r.msg)),
                        Err(e) => tracing::warn!("demo: capture: {e}"),
                    },
                    t = targets.recv() => match t {
                        Ok(r) => observe(&|o| o.target(&r.msg)),
                        Err(e) => tracing::warn!("demo: target: {e}"),
                    },
                    x = executive.recv() => match x {
                        Ok(r) => observe(&|o| o.executive(&r.msg)),
                        Err(e) => tracing::warn!("demo: executive: {e}"),
                    },
                    d = detections.recv() => match d {
                        Ok(r) => observe(&|o| o.detections(&r.msg)),
                        Err(e) => tracing::warn!("demo: detections: {e}"),
                    },
                }
            }
        })
    };
    let t0 = clock.now_ns();
    if let Ok(mut o) = seen.lock() {
        o.started(t0);
    }
    let cpu0 = drone_pid.and_then(uav_protocol::proc_stats::process_cpu_s);
    let flown = mission(bus, &summary, &seen, mission_text).await;
    if let (Some(before), Some(after)) = (cpu0, drone_pid.and_then(uav_protocol::proc_stats::process_cpu_s))
        && let Ok(mut o) = seen.lock()
    {
        o.onboard_cpu(after - before);
    }
    // Let the last truth samples arrive.
    tokio::time::sleep(Duration::from_millis(300)).await;
    watcher.abort();
    flown?;
    let mut s = summary.lock().map_err(|_| anyhow::anyhow!("flight summary poisoned"))?.clone();
    s.flight_time_s = uav_protocol::clock::ns_to_secs(clock.now_ns().saturating_sub(t0));
    let seen = std::mem::take(&mut *seen.lock().map_err(|_| anyhow::anyhow!("observer poisoned"))?);
    Ok((s, seen))
}

fn record(summary: &std::sync::Mutex<FlightSummary>, pose: &PoseStamped) {
    if let Ok(mut s) = summary.lock() {
        let p = pose.pose.position;
        s.max_altitude_m = s.max_altitude_m.max(p.z);
        s.final_position_m = [p.x, p.y, p.z];
    }
}

fn note_collision(summary: &std::sync::Mutex<FlightSummary>, c: &Collision) {
    tracing::warn!("demo: collision with {} at {:?}", c.obstacle, c.position);
    if let Ok(mut s) = summary.lock() {
        s.collisions = s.collisions.max(c.count);
    }
}
