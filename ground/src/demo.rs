//! `uav-ground demo`: simulator, drones and ground station as separate processes on loopback, in
//! Zenoh peer mode with no router.
//!
//! It starts `uav-sim` and one `uav-drone` per drone (fc, health, mapping, planner, detection and
//! mission nodes) next to this binary (MAVLink between them on free loopback UDP ports, PX4's
//! `PORT+i` per instance), waits until every drone is alive, reports health and has its PX4 link,
//! then sends `start` to each drone's mission: it takes off, explores its points in a map it builds
//! from its depth camera, inspects the markers it finds and lands, while the ground follows
//! `mission/status` and the simulator's ground truth. With `--drones N` each drone flies its own
//! area of the world (`uav_autonomy::fleet`), spawned on the free floor nearest below its first point. It prints the status
//! table, writes `status.json`, `mission.json`, the recording, the `.rrd` and the report into the
//! output folder and stops the drones, then the simulator, with SIGTERM.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{Context, bail};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tokio::process::{Child, Command};
use uav_protocol::keys;
use uav_protocol::msg::{Collision, CommandKind, PoseStamped};
use uav_protocol::security::{self, Transport};
use uav_protocol::testing::free_udp_port;
use uav_protocol::{Bus, Clock, Id};

use uav_autonomy::fleet::Area;
use uav_autonomy::world::World;
use uav_planning::offload::OffloadPolicy;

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
    /// Drones in the world, each in its own area (`uav_autonomy::fleet`), ids 1..=N.
    pub drones: usize,
    /// Also serve the flight live to Foxglove on this port (`crate::foxglove_live`).
    pub foxglove_port: Option<u16>,
    /// Plain TCP on loopback instead of mutual TLS with keys made for the flight.
    pub insecure: bool,
}

/// Most drones one demo flies (each is a process with its own cameras: the machine sets the limit).
pub const MAX_DRONES: usize = 4;

impl DemoOptions {
    /// Every option checked before anything starts: a bad one is refused here, with its name,
    /// rather than by a child process whose reason would sit in its log.
    pub fn validate(&self) -> anyhow::Result<()> {
        let (lo, hi) = uav_protocol::clock::SPEED_RANGE;
        if !(lo..=hi).contains(&self.speed) {
            bail!("--speed {}: must be within {lo}..={hi} simulated seconds per second", self.speed);
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0) {
            bail!("--timeout-s {}: must be a positive number of seconds", self.timeout_s);
        }
        if let Some(pct) = self.offload_cpu_pct
            && !(0.0..=100.0).contains(&pct)
        {
            bail!("--offload-cpu-pct {pct}: must be within 0..=100 percent");
        }
        if let Some(s) = self.ground_planner_s
            && !(s.is_finite() && s >= 0.0)
        {
            bail!("--ground-planner-s {s}: must be a finite number of seconds, 0 or more");
        }
        if let Some(f) = &self.faults {
            let text = std::fs::read_to_string(f)
                .with_context(|| format!("--faults: cannot read {}", f.display()))?;
            text.parse::<toml::Table>().with_context(|| format!("--faults {}: not TOML", f.display()))?;
        }
        Ok(())
    }
}

/// The last lines of a child's log, where its fatal reason is: printed by the parent, so the
/// reason is not hidden in a file.
fn last_words(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let tail = &lines[lines.len().saturating_sub(3)..];
    if tail.is_empty() { "(its log is empty)".into() } else { tail.join("\n  ") }
}

/// What the demo saw.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// Status of every drone at the end.
    pub drones: Vec<DroneStatus>,
    /// Simulation time seen by the ground, s.
    pub sim_time_s: f64,
    /// Each drone's flight, in id order.
    pub flights: Vec<FlightSummary>,
    /// `mission.json`.
    pub result: MissionResult,
}

/// Figures of one drone's flight, from the simulator's ground truth.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FlightSummary {
    /// Drone id.
    pub drone: String,
    /// Highest true altitude, m.
    pub max_true_altitude_m: f64,
    /// True position at the end, m.
    pub final_true_position_m: [f64; 3],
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
    /// Mission time, the drone's (`MissionStatus::elapsed_s`), s.
    pub mission_time_s: f64,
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

/// The flight's Zenoh configuration for its processes: the closed loopback one, connecting to the
/// demo's `endpoint`.
fn flight_zenoh_json5(endpoint: &str) -> String {
    let base = uav_protocol::config::LOOPBACK_ZENOH_JSON5.trim_end();
    let body = base.strip_suffix('}').unwrap_or(base);
    format!(
        "{body}  // The demo's endpoint, where every process of this flight meets.\n  connect: {{ endpoints: [\"{endpoint}\"] }},\n}}\n"
    )
}

/// Left out of the demo's recording (see `run`).
pub const RECORD_EXCLUDE: [&str; 2] = ["uav/*/sensor/depth", "uav/*/sensor/rgb"];

/// Runs the demo; `Ok` only if every drone came up and flew its mission, and the mission succeeded
/// (every exploration point reached, every marker inspected, no collision).
pub async fn run(opts: &DemoOptions) -> anyhow::Result<DemoOutcome> {
    opts.validate()?;
    // Ctrl-C or SIGTERM ends the flight, not the process: what it started is stopped and the
    // recording closed below (a terminated demo once left uav-drone waiting forever to land on a
    // simulator that was gone).
    let mut interrupted = uav_protocol::cli::shutdown_signal();
    let world = World::load(&opts.world)?;
    let mission_text = match &opts.mission {
        Some(f) => std::fs::read_to_string(f)
            .with_context(|| format!("cannot read the mission file {}", f.display()))?,
        None => uav_autonomy::executive::DEFAULT_MISSION.to_string(),
    };
    let origin =
        opts.mission.as_ref().map_or_else(|| "the built-in mission".to_string(), |f| f.display().to_string());
    let mission = uav_autonomy::executive::Mission::parse(&mission_text, &origin)?;
    let fleet = fleet(&world, opts.drones)?;
    std::fs::create_dir_all(&opts.out).with_context(|| format!("cannot create {}", opts.out.display()))?;
    // The flight's own network: its processes meet at the demo's endpoint with scouting off, over
    // mutual TLS with keys made for this flight (unless --insecure), so two demos on one host (or a
    // stranger on it) never hear each other. The file stays beside the recording: it says how the
    // flight's processes met.
    let endpoint = format!("quic/127.0.0.1:{}", free_udp_port()?);
    let zenoh_file = opts.out.join("zenoh.json5");
    std::fs::write(&zenoh_file, flight_zenoh_json5(&endpoint))
        .with_context(|| format!("cannot write {}", zenoh_file.display()))?;
    let keys_dir = opts.out.join("keys");
    let transport = if opts.insecure {
        Transport::Insecure
    } else {
        crate::keys::ensure(&keys_dir, &crate::keys::members(fleet.iter().map(|d| d.id.as_str())))?;
        Transport::Secure { keys: keys_dir.clone(), identity: security::GROUND.to_string() }
    };
    let config = uav_protocol::config::zenoh_config_from(
        uav_protocol::config::LOOPBACK_ZENOH_JSON5,
        "the demo's zenoh configuration",
        &[],
        std::slice::from_ref(&endpoint),
        &transport,
    )?;
    let bus = Bus::open(config).await?;
    let _ground_token = bus.liveliness_token(&keys::ground_alive(&Id::new("ground")?)).await?;
    let clock = bus.sim_clock().await?;
    // Everything the flight puts on the network goes into the recording, from before the
    // processes start, but the raw camera streams: they would be gigabytes for the plant, and the
    // map deltas, detections and inspection captures hold what the drone made of them.
    let recording_path = opts.out.join("mission.mcap");
    let file = std::fs::File::create(&recording_path)
        .with_context(|| format!("cannot create {}", recording_path.display()))?;
    let (stop_recording, recording_stopped) = tokio::sync::watch::channel(false);
    // What is flown, for the report's header.
    let about = std::collections::BTreeMap::from([
        ("site".to_string(), world.name.clone()),
        ("world_file".to_string(), opts.world.display().to_string()),
        ("mission_file".to_string(), origin.clone()),
        ("seed".to_string(), opts.seed.to_string()),
        ("drones".to_string(), fleet.iter().map(|d| d.id.to_string()).collect::<Vec<_>>().join(" ")),
    ]);
    let recording = {
        let (bus, clock) = (bus.clone(), clock.clone());
        let opts = crate::record::RecordOptions {
            about,
            keys: vec!["uav/**".to_string(), "sim/**".to_string()],
            exclude: RECORD_EXCLUDE.map(String::from).to_vec(),
            duration: None,
            flush_every: Duration::from_secs(1),
            foxglove: Some(Some(world.clone())),
            thin: crate::record::Thinning::defaults(),
        };
        tokio::spawn(async move {
            let mut stopped = recording_stopped;
            crate::record::record(&bus, &clock, opts, std::io::BufWriter::new(file), async move {
                let _ = stopped.wait_for(|s| *s).await;
            })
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
    // Foxglove live, when asked: ready before the drones fly, so a viewer sees the take-off.
    let foxglove = match opts.foxglove_port {
        Some(port) => {
            let (bus, clock, world, mut stopped) =
                (bus.clone(), clock.clone(), world.clone(), stop_recording.subscribe());
            let (ready_tx, ready) = tokio::sync::oneshot::channel();
            let task = tokio::spawn(async move {
                let opts = crate::foxglove_live::LiveOptions {
                    host: "127.0.0.1".into(),
                    port,
                    keys: vec!["uav/**".into(), "sim/**".into()],
                    world: Some(world),
                };
                let ready = move |port| {
                    let _ = ready_tx.send(port);
                };
                crate::foxglove_live::serve(&bus, &clock, opts, ready, async move {
                    let _ = stopped.wait_for(|s| *s).await;
                })
                .await
            });
            match ready.await {
                Ok(port) => println!(
                    "demo: live in Foxglove at ws://127.0.0.1:{port} (Open connection, Foxglove WebSocket)"
                ),
                Err(_) => match task.await {
                    Ok(Err(e)) => bail!("--foxglove-port {port}: {e}"),
                    _ => bail!("--foxglove-port {port}: the server did not start"),
                },
            }
            Some(task)
        }
        None => None,
    };
    let mut connect = vec!["--zenoh-config".to_string(), zenoh_file.display().to_string()];
    match &transport {
        Transport::Insecure => connect.push("--insecure".into()),
        Transport::Secure { keys, .. } => {
            connect.extend(["--keys-dir".to_string(), keys.display().to_string()]);
        }
    }
    let mavlink_port = free_udp_port()?;
    let mut sim_args = vec![
        "--world".to_string(),
        opts.world.display().to_string(),
        "--speed".into(),
        opts.speed.to_string(),
        "--vehicles".into(),
        fleet.len().to_string(),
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
    if fleet.len() > 1 {
        // Each drone starts in its own area, on the free floor nearest below its first point.
        for d in &fleet {
            let p = d.area.apply(&world).start_xy();
            sim_args.extend(["--spawn".to_string(), format!("{},{}", p[0], p[1])]);
        }
    }
    if let Some(f) = &opts.faults {
        sim_args.extend(["--faults".to_string(), f.display().to_string()]);
    }
    sim_args.extend(connect.iter().cloned());
    let mut sim = spawn(&sibling("uav-sim")?, &sim_args, &opts.out.join("uav-sim.log"))?;
    // The drones' configuration: the built-in one with the offload policy asked for.
    let mut offload = format!("policy = \"{}\"\n", opts.offload.name());
    if let Some(pct) = opts.offload_cpu_pct {
        let _ = writeln!(offload, "cpu_threshold_pct = {pct:?}");
    }
    // The ground planner, unless offloading is off; it may be told to leave mid-mission. It plans
    // in the world's volume within each request's area.
    let (stop_planner, planner_stopped) = tokio::sync::watch::channel(false);
    let planner = (opts.offload != OffloadPolicy::Never).then(|| {
        let host = crate::plan_host::PlanHost {
            drones: fleet.iter().map(|d| d.id.clone()).collect(),
            ground_id: "ground".into(),
            bounds: world.bounds,
            budget_factor: uav_planning::offload::OffloadConfig::default().ground_budget_factor,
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
    let mut children = Vec::new();
    for (k, d) in fleet.iter().enumerate() {
        // Its own file: PX4 SITL's instance k is MAVLink system k + 1.
        let drone_config = opts.out.join(format!("{}.toml", d.stem));
        let text =
            format!("# Written by uav-ground demo.\n[fc]\nsystem_id = {}\n\n[offload]\n{offload}", k + 1);
        std::fs::write(&drone_config, text)
            .with_context(|| format!("cannot write {}", drone_config.display()))?;
        let mut args = vec![
            "run".to_string(),
            "--sim-time".into(),
            "--id".into(),
            d.id.to_string(),
            "--fc-url".into(),
            format!("udpin://127.0.0.1:{}", mavlink_port + k as u16),
            "--world".into(),
            opts.world.display().to_string(),
            "--nodes".into(),
            "fc,health,mapping,planner,detection,mission".into(),
            "--config".into(),
            drone_config.display().to_string(),
        ];
        if !d.area.is_whole() {
            let c = &d.area.claim;
            args.extend([
                "--area".to_string(),
                format!("{},{},{},{}", c.min[0], c.min[1], c.max[0], c.max[1]),
            ]);
        }
        args.extend(connect.iter().cloned());
        children.push(spawn(&sibling("uav-drone")?, &args, &opts.out.join(format!("{}.log", d.stem)))?);
    }
    println!("demo: simulator and {} drone(s) started; logs in {}", fleet.len(), opts.out.display());

    let deadline = tokio::time::Instant::now() + uav_protocol::clock::duration_s(opts.timeout_s);
    let flown = async {
        let result = loop {
            if tokio::time::Instant::now() > deadline {
                break Err(anyhow::anyhow!(
                    "the drones did not come up within {} s; see the logs in {}",
                    opts.timeout_s,
                    opts.out.display()
                ));
            }
            if let Ok(Some(code)) = sim.try_wait() {
                let log = opts.out.join("uav-sim.log");
                break Err(anyhow::anyhow!(
                    "uav-sim exited early ({code}):\n  {}\n(all of it in {})",
                    last_words(&log),
                    log.display()
                ));
            }
            if let Some((d, code)) = fleet
                .iter()
                .zip(&mut children)
                .find_map(|(d, c)| c.try_wait().ok().flatten().map(|code| (d, code)))
            {
                let log = opts.out.join(format!("{}.log", d.stem));
                break Err(anyhow::anyhow!(
                    "uav-drone {} exited early ({code}):\n  {}\n(all of it in {})",
                    d.id,
                    last_words(&log),
                    log.display()
                ));
            }
            let drones = status::collect(&bus, Duration::from_millis(1500)).await?;
            let ready = fleet.iter().all(|f| {
                drones.iter().any(|d| {
                    d.id == f.id.as_str() && d.alive && d.cpu_pct.is_some() && d.fc_connected == Some(true)
                })
            });
            if ready && clock.now_ns() > 0 {
                break Ok(());
            }
        };
        match result {
            Ok(()) => {
                println!("demo: {} drone(s) up with their PX4 links; flying", fleet.len());
                let remaining = deadline.saturating_duration_since(tokio::time::Instant::now());
                let flights = fleet.iter().zip(&children).map(|(d, child)| {
                    let (bus, clock, text, id, pid) =
                        (bus.clone(), clock.clone(), mission_text.clone(), d.id.clone(), child.id());
                    tokio::spawn(async move { fly(&bus, &clock, &id, &text, pid).await })
                });
                let flights: Vec<_> = flights.collect();
                match tokio::time::timeout(remaining, collect_flights(flights)).await {
                    Ok(Ok(flown)) => {
                        let drones = status::collect(&bus, Duration::from_millis(1500)).await?;
                        let parts = fleet
                            .iter()
                            .zip(&flown)
                            .map(|(d, (_, seen))| {
                                MissionResult::build(
                                    &world,
                                    &d.area,
                                    d.id.as_str(),
                                    &mission,
                                    opts.seed,
                                    seen,
                                )
                            })
                            .collect();
                        let areas: Vec<_> = fleet.iter().map(|d| d.area).collect();
                        let result =
                            MissionResult::fleet(&world, &areas, &mission, parts).context("no drone flew")?;
                        Ok(DemoOutcome {
                            drones,
                            sim_time_s: uav_protocol::clock::ns_to_secs(clock.now_ns()),
                            flights: flown.into_iter().map(|(f, _)| f).collect(),
                            result,
                        })
                    }
                    Ok(Err(e)) => Err(e),
                    Err(_) => Err(anyhow::anyhow!("the flight did not finish within {} s", opts.timeout_s)),
                }
            }
            Err(e) => Err(e),
        }
    };
    let result = tokio::select! {
        r = flown => r,
        _ = interrupted.wait_for(|stop| *stop) => {
            println!("demo: interrupted: stopping the drones and the simulator");
            Err(anyhow::anyhow!("interrupted (Ctrl-C or SIGTERM); every process it started was stopped"))
        }
    };
    // The drones first: stopped in flight they land, which needs the simulator running.
    for child in &mut children {
        stop(child, Duration::from_secs(5)).await;
    }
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
    if let Some(task) = foxglove {
        match task.await {
            Ok(Ok(n)) => tracing::info!("demo: {n} samples served to Foxglove"),
            Ok(Err(e)) => println!("demo: the Foxglove server failed: {e}"),
            Err(e) => println!("demo: the Foxglove server failed: {e}"),
        }
    }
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
    for f in &outcome.flights {
        println!(
            "demo: drone {} explored {} of {} points, inspected {} of {} spots found ({} skipped) with {} plans, flew to {:.2} m and landed at ({:.2}, {:.2}, {:.2}) after {:.1} s of mission time, {} collision(s)",
            f.drone,
            f.exploration_points_reached,
            f.exploration_points_total,
            f.spots_inspected,
            f.spots_found,
            f.spots_skipped,
            f.plans,
            f.max_true_altitude_m,
            f.final_true_position_m[0],
            f.final_true_position_m[1],
            f.final_true_position_m[2],
            f.mission_time_s,
            f.collisions
        );
    }
    let json = serde_json::json!({
        "schema_version": crate::json::SCHEMA_VERSION,
        "world": opts.world.display().to_string(),
        "sim_clock_s": outcome.sim_time_s,
        "flights": outcome.flights,
        "drones": outcome.drones,
    });
    let path = opts.out.join("status.json");
    std::fs::write(&path, crate::json::to_string(&json)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("demo: wrote {}", path.display());
    for m in &outcome.result.markers {
        let reason = if m.reason.is_empty() { String::new() } else { format!(": {}", m.reason) };
        println!(
            "demo: marker {} {} by drone {} ({} captures){reason}",
            m.id,
            m.status,
            m.drone,
            m.viewpoints.len()
        );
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
    std::fs::write(&path, crate::json::to_string(&outcome.result)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("demo: wrote {}", path.display());
    bus.close().await?;
    let failures = &outcome.result.failures;
    if !failures.is_empty() {
        bail!("the mission did not succeed: {}", failures.join("; "));
    }
    Ok(outcome)
}

/// One drone of the demo.
struct FleetDrone {
    id: Id,
    area: Area,
    /// Its files' stem in the output folder (`.log`, `.toml`).
    stem: String,
}

/// Drones 1..=n, each with its area of `world` and its files (`uav-drone.*` for a drone alone).
fn fleet(world: &World, n: usize) -> anyhow::Result<Vec<FleetDrone>> {
    if !(1..=MAX_DRONES).contains(&n) {
        bail!("--drones {n}: must be within 1..={MAX_DRONES}");
    }
    let areas = uav_autonomy::fleet::split(world, n).map_err(|e| anyhow::anyhow!("--drones {n}: {e}"))?;
    areas
        .into_iter()
        .enumerate()
        .map(|(k, area)| {
            let id = Id::new((k + 1).to_string())?;
            let stem = if n == 1 { "uav-drone".to_string() } else { format!("uav-drone-{id}") };
            Ok(FleetDrone { id, area, stem })
        })
        .collect()
}

/// Waits for every drone's flight, in order; the first failure ends the wait.
async fn collect_flights(
    flights: Vec<tokio::task::JoinHandle<anyhow::Result<(FlightSummary, Observer)>>>,
) -> anyhow::Result<Vec<(FlightSummary, Observer)>> {
    let mut flown = Vec::with_capacity(flights.len());
    for f in flights {
        flown.push(f.await.map_err(|e| anyhow::anyhow!("a flight task failed: {e}"))??);
    }
    Ok(flown)
}

/// Starts the mission on drone `id` and follows its status until it completes (or fails).
async fn mission(
    bus: &Bus,
    id: &Id,
    summary: &std::sync::Mutex<FlightSummary>,
    seen: &std::sync::Mutex<Observer>,
    text: &str,
) -> anyhow::Result<()> {
    let status = bus.subscriber(&keys::mission_status(id)).await?;
    let ack = crate::control::send(bus, id, CommandKind::Start, text.to_string(), 1, Duration::from_secs(30))
        .await?;
    if !ack.accepted {
        bail!("drone {id} refused the mission: {}", ack.reason);
    }
    println!("demo: drone {id}: mission started: {}", ack.reason);
    loop {
        let s = status.recv_valid().await?.msg;
        if let Ok(mut o) = seen.lock() {
            o.status(&s);
        }
        if let Ok(mut f) = summary.lock() {
            f.mission_time_s = s.elapsed_s;
            f.exploration_points_reached = s.exploration_points_reached;
            f.exploration_points_total = s.exploration_points_total;
            f.plans = s.plans_onboard;
            f.spots_found = s.spots_found;
            f.spots_inspected = s.spots_inspected;
            f.spots_skipped = s.spots_skipped;
            f.last_error.clone_from(&s.last_error);
        }
        // Every way a mission ends; mission.json says whether it succeeded.
        if s.phase.has_ended() {
            return Ok(());
        }
    }
}

/// Drone `vehicle`'s flight: the mission started and followed to its end, watched on the
/// simulator's ground truth (the lockstep host flies with it too). `drone_pid` is the onboard
/// process, for its CPU time.
pub async fn fly(
    bus: &Bus,
    clock: &Clock,
    vehicle: &Id,
    mission_text: &str,
    drone_pid: Option<u32>,
) -> anyhow::Result<(FlightSummary, Observer)> {
    let truth = bus.subscriber(&keys::truth_pose(vehicle)).await?;
    let collisions = bus.subscriber(&keys::truth_collision(vehicle)).await?;
    let captures = bus.subscriber(&keys::capture(vehicle)).await?;
    let targets = bus.subscriber(&keys::targets(vehicle)).await?;
    let executive = bus.subscriber(&keys::executive(vehicle)).await?;
    let detections = bus.subscriber(&keys::detections(vehicle)).await?;
    let summary = std::sync::Arc::new(std::sync::Mutex::new(FlightSummary {
        drone: vehicle.to_string(),
        ..FlightSummary::default()
    }));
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
                    pose = truth.recv_valid() => match pose {
                        Ok(r) => {
                            record(&summary, &r.msg);
                            observe(&|o| o.truth(&r.msg));
                        }
                        Err(e) => tracing::warn!("demo: truth pose: {e}"),
                    },
                    c = collisions.recv_valid() => match c {
                        Ok(r) => {
                            note_collision(&summary, &r.msg);
                            observe(&|o| o.collision(&r.msg));
                        }
                        Err(e) => tracing::warn!("demo: collision: {e}"),
                    },
                    c = captures.recv_valid() => match c {
                        Ok(r) => observe(&|o| o.capture(&r.msg)),
                        Err(e) => tracing::warn!("demo: capture: {e}"),
                    },
                    t = targets.recv_valid() => match t {
                        Ok(r) => observe(&|o| o.target(&r.msg)),
                        Err(e) => tracing::warn!("demo: target: {e}"),
                    },
                    x = executive.recv_valid() => match x {
                        Ok(r) => observe(&|o| o.executive(&r.msg)),
                        Err(e) => tracing::warn!("demo: executive: {e}"),
                    },
                    d = detections.recv_valid() => match d {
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
    let flown = mission(bus, vehicle, &summary, &seen, mission_text).await;
    if let (Some(before), Some(after)) = (cpu0, drone_pid.and_then(uav_protocol::proc_stats::process_cpu_s))
        && let Ok(mut o) = seen.lock()
    {
        o.onboard_cpu(after - before);
    }
    // Let the last truth samples arrive.
    tokio::time::sleep(Duration::from_millis(300)).await;
    watcher.abort();
    flown?;
    let s = summary.lock().map_err(|_| anyhow::anyhow!("flight summary poisoned"))?.clone();
    let seen = std::mem::take(&mut *seen.lock().map_err(|_| anyhow::anyhow!("observer poisoned"))?);
    Ok((s, seen))
}

fn record(summary: &std::sync::Mutex<FlightSummary>, pose: &PoseStamped) {
    if let Ok(mut s) = summary.lock() {
        let p = pose.pose.position;
        s.max_true_altitude_m = s.max_true_altitude_m.max(p.z);
        s.final_true_position_m = [p.x, p.y, p.z];
    }
}

fn note_collision(summary: &std::sync::Mutex<FlightSummary>, c: &Collision) {
    tracing::warn!("demo: collision with {} at {:?}", c.obstacle, c.position);
    if let Ok(mut s) = summary.lock() {
        s.collisions = s.collisions.max(c.count);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn options() -> DemoOptions {
        DemoOptions {
            world: "config/worlds/arena_5x5.json".into(),
            speed: 5.0,
            out: std::env::temp_dir(),
            timeout_s: 900.0,
            mission: None,
            seed: 1,
            headless: true,
            faults: None,
            offload: OffloadPolicy::Auto,
            offload_cpu_pct: None,
            ground_planner_s: None,
            drones: 1,
            foxglove_port: None,
            insecure: false,
        }
    }

    #[test]
    fn every_option_is_checked_before_anything_starts() {
        assert!(options().validate().is_ok());
        let refused = |o: DemoOptions| o.validate().unwrap_err().to_string();
        assert!(
            refused(DemoOptions { speed: 0.05, ..options() })
                .starts_with("--speed 0.05: must be within 0.1..=1000")
        );
        assert!(refused(DemoOptions { timeout_s: 0.0, ..options() }).starts_with("--timeout-s 0"));
        assert!(
            refused(DemoOptions { offload_cpu_pct: Some(150.0), ..options() })
                .starts_with("--offload-cpu-pct 150")
        );
        assert!(
            refused(DemoOptions { ground_planner_s: Some(f64::NAN), ..options() })
                .starts_with("--ground-planner-s NaN")
        );
        let missing = refused(DemoOptions { faults: Some("/nonexistent/faults.toml".into()), ..options() });
        assert!(missing.contains("--faults: cannot read /nonexistent/faults.toml"), "{missing}");
    }

    #[test]
    fn a_childs_last_words_are_the_end_of_its_log() {
        let log = std::env::temp_dir().join(format!("uav-demo-last-words-{}.log", std::process::id()));
        std::fs::write(&log, "starting\n\nlistening\nuav-sim: --speed 0.05: out of range\n\n").unwrap();
        assert_eq!(last_words(&log), "starting\n  listening\n  uav-sim: --speed 0.05: out of range");
        std::fs::write(&log, "").unwrap();
        assert_eq!(last_words(&log), "(its log is empty)");
        let _ = std::fs::remove_file(&log);
    }
}
