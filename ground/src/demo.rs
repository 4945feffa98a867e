//! `uav-ground demo`: simulator, drone and ground station as separate processes on loopback, in Zenoh
//! peer mode with no router.
//!
//! So far the demo proves the path sim -> drone -> ground: it starts `uav-sim` and `uav-drone` next to
//! this binary, waits until the drone is alive on the network, reports health and follows simulation
//! time, prints the status table, writes `status.json` into the output folder and stops both processes
//! with SIGTERM. The flown mission joins as the drone's nodes land.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{Context, bail};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tokio::process::{Child, Command};
use uav_protocol::keys;
use uav_protocol::testing::free_tcp_endpoint;
use uav_protocol::{Bus, Id};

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
}

/// What the demo saw.
#[derive(Debug, Clone)]
pub struct DemoOutcome {
    /// Status of every drone at the end.
    pub drones: Vec<DroneStatus>,
    /// Simulation time seen by the ground, s.
    pub sim_time_s: f64,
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

/// Runs the demo; `Ok` only if the drone came up, reported health and followed simulation time.
pub async fn run(opts: &DemoOptions) -> anyhow::Result<DemoOutcome> {
    std::fs::create_dir_all(&opts.out).with_context(|| format!("cannot create {}", opts.out.display()))?;
    let endpoint = free_tcp_endpoint()?;
    let bus =
        Bus::open(uav_protocol::config::zenoh_config(None, &[], std::slice::from_ref(&endpoint))?).await?;
    let _ground_token = bus.liveliness_token(&keys::ground_alive(&Id::new("ground")?)).await?;
    let clock = bus.sim_clock().await?;
    let connect = ["--connect".to_string(), endpoint.clone()];
    let mut sim_args = vec![
        "--world".to_string(),
        opts.world.display().to_string(),
        "--speed".into(),
        opts.speed.to_string(),
    ];
    sim_args.extend(connect.iter().cloned());
    let mut sim = spawn(&sibling("uav-sim")?, &sim_args, &opts.out.join("uav-sim.log"))?;
    let mut drone_args = vec!["run".to_string(), "--sim-time".into(), "--id".into(), "1".into()];
    drone_args.extend(connect.iter().cloned());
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
        let ready = drones.iter().any(|d| d.id == "1" && d.alive && d.cpu_pct.is_some());
        if ready && clock.now_ns() > 0 {
            break Ok(DemoOutcome { drones, sim_time_s: uav_protocol::clock::ns_to_secs(clock.now_ns()) });
        }
    };
    stop(&mut drone, Duration::from_secs(5)).await;
    stop(&mut sim, Duration::from_secs(5)).await;
    let outcome = result?;
    print!("{}", status::render_table(&outcome.drones));
    println!("demo: simulation time {:.1} s", outcome.sim_time_s);
    let json = serde_json::json!({ "world": opts.world.display().to_string(), "sim_time_s": outcome.sim_time_s, "drones": outcome.drones });
    let path = opts.out.join("status.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("demo: wrote {}", path.display());
    bus.close().await?;
    Ok(outcome)
}
