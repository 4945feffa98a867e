//! `fc-link-bench`: the drone's flight-controller link measured in one run with the simulator.
//!
//! The simulator (in-process, real time), the drone's fc node (real Zenoh session, real clock) and a
//! UDP proxy between them that timestamps every frame on the wire:
//! - setpoint stream jitter: intervals between consecutive SET_POSITION_TARGET_LOCAL_NED frames at
//!   the configured 50 Hz while the drone hovers in offboard (no new setpoints, so only the stream);
//! - MAVLink-to-Zenoh pose latency: from an ODOMETRY frame leaving the proxy to the PoseStamped it
//!   becomes arriving at a Zenoh subscriber in another session (matched by position).
//!
//! Usage: `cargo run -p uav-e2e --bin fc-link-bench [--release] -- [SECONDS]` (default 20).

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, bail};
use mavlink::dialects::common::MavMessage;
use tokio::net::UdpSocket;
use tokio::sync::watch;
use uav_autonomy::world::World;
use uav_drone::config::{DroneConfig, RawDroneConfig};
use uav_fc::wire;
use uav_protocol::clock::Stopwatch;
use uav_protocol::config::{load_validated, source_config_dir};
use uav_protocol::msg::{FcCommand, FcCommandAck, FcCommandKind, Header};
use uav_protocol::{Clock, Id, keys};
use uav_sim::Simulation;
use uav_sim::config::RawSimConfig;

type PositionKey = [u32; 3];

#[derive(Default)]
struct Log {
    setpoints_s: Vec<f64>,
    odometry_s: HashMap<PositionKey, f64>,
}

fn key_of(x: f32, y: f32, z: f32) -> PositionKey {
    [x.to_bits(), y.to_bits(), z.to_bits()]
}

/// Forwards datagrams between the drone (first sender on `front`) and the simulator at `sim`,
/// logging what crosses.
async fn proxy(
    front: UdpSocket,
    sim: SocketAddr,
    wall: Stopwatch,
    log: Arc<Mutex<Log>>,
) -> anyhow::Result<()> {
    let back = UdpSocket::bind("127.0.0.1:0").await?;
    back.connect(sim).await?;
    let mut drone: Option<SocketAddr> = None;
    let (mut a, mut b) = ([0u8; 4096], [0u8; 4096]);
    loop {
        tokio::select! {
            r = front.recv_from(&mut a) => {
                let (n, from) = r?;
                drone = Some(from);
                let t = wall.elapsed().as_secs_f64();
                for (_, msg) in wire::decode(&a[..n]).frames {
                    if let MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) = msg
                        && let Ok(mut l) = log.lock()
                    {
                        l.setpoints_s.push(t);
                    }
                }
                back.send(&a[..n]).await?;
            }
            r = back.recv(&mut b) => {
                let n = r?;
                let Some(to) = drone else { continue };
                // Timestamp just before the frame goes to the drone.
                let t = wall.elapsed().as_secs_f64();
                for (_, msg) in wire::decode(&b[..n]).frames {
                    if let MavMessage::ODOMETRY(o) = msg
                        && let Ok(mut l) = log.lock()
                    {
                        // ODOMETRY is NED; the pose is ENU: (x, y, z)_enu = (y, x, -z)_ned.
                        l.odometry_s.insert(key_of(o.y, o.x, -o.z), t);
                    }
                }
                front.send_to(&b[..n], to).await?;
            }
        }
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> anyhow::Result<()> {
    let seconds: f64 =
        std::env::args().nth(1).map_or(Ok(20.0), |s| s.parse()).context("SECONDS must be a number")?;
    let mut sim_config = load_validated::<RawSimConfig>(None)?;
    sim_config.mavlink.onboard_local_port = 0;
    sim_config.mavlink.onboard_remote_port = 0;
    sim_config.mavlink.gcs_link = false;
    let dir = source_config_dir().context("cannot find the config directory")?;
    let world = World::load(&dir.join("worlds/arena_5x5.json"))?;
    let sim = Simulation::new(world, &sim_config)?;
    let sim_addr = sim.crafts[0].links[0].local_addr()?;
    // Real time: jitter and latency are about the wall clock. The simulator gets its own thread and
    // runtime, as it would be its own process (or PX4's own board).
    // The proxy runs there too: it timestamps frames where PX4 would receive and send them.
    let wall = Stopwatch::start();
    let log = Arc::new(Mutex::new(Log::default()));
    let (port_tx, port_rx) = tokio::sync::oneshot::channel();
    let (sim_stop, sim_stop_rx) = tokio::sync::oneshot::channel::<()>();
    let sim_log = log.clone();
    let sim_thread = std::thread::Builder::new().name("uav-sim".into()).spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        rt.block_on(async move {
            let paced = uav_sim::testing::spawn(sim, 1.0, seconds + 60.0);
            let front = UdpSocket::bind("127.0.0.1:0").await?;
            let _ = port_tx.send(front.local_addr()?.port());
            let proxy_task = tokio::spawn(proxy(front, sim_addr, wall, sim_log));
            let _ = sim_stop_rx.await;
            proxy_task.abort();
            paced.stop().await;
            anyhow::Ok(())
        })
    })?;
    let front_port = port_rx.await?;

    let (drone_bus, ground, _) = uav_protocol::testing::loopback_pair().await?;
    let mut config: DroneConfig = load_validated::<RawDroneConfig>(None)?;
    config.fc.url = format!("udpout://127.0.0.1:{front_port}");
    config.fc.setpoint_rate_hz = 50.0;
    let id = Id::new("1")?;
    let (stop, stop_rx) = watch::channel(false);
    let node = tokio::spawn(uav_drone::nodes::fc::run(
        uav_protocol::NodeContext::new(id.clone(), drone_bus.clone(), Clock::real(), stop_rx),
        config.fc,
        None,
    ));

    // Up, linked, airborne.
    let states = ground.subscriber(&keys::fc_state(&id)).await?;
    tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            if let Ok(s) = states.recv().await
                && s.msg.connected
            {
                break;
            }
        }
    })
    .await
    .context("the fc node did not link to the simulator")?;
    let takeoff = FcCommand { header: Header::default(), command: FcCommandKind::Takeoff, altitude_m: 1.5 };
    let ack: FcCommandAck = ground.query(&keys::fc_cmd(&id), &takeoff, Duration::from_secs(30)).await?;
    if !ack.accepted {
        bail!("takeoff refused: {}", ack.reason);
    }
    drop(states);

    // Measure: the hover's setpoint stream and every pose.
    let poses = ground.subscriber(&keys::pose(&id)).await?;
    if let Ok(mut l) = log.lock() {
        l.setpoints_s.clear();
        l.odometry_s.clear();
    }
    // The floor this machine sets: a bare 50 Hz timer in the same process, measured at the same time.
    let baseline = tokio::spawn(async move {
        let mut ticks = Vec::new();
        let mut timer = tokio::time::interval(Duration::from_millis(20));
        timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        while ticks.len() < (seconds * 50.0) as usize {
            timer.tick().await;
            ticks.push(wall.elapsed().as_secs_f64());
        }
        ticks
    });
    let start = wall.elapsed().as_secs_f64();
    let mut latencies_ms = Vec::new();
    while wall.elapsed().as_secs_f64() - start < seconds {
        let Ok(Ok(p)) = tokio::time::timeout(Duration::from_secs(1), poses.recv()).await else { continue };
        let t = wall.elapsed().as_secs_f64();
        let q = p.msg.pose.position;
        let k = key_of(q.x as f32, q.y as f32, q.z as f32);
        if let Some(sent) = log.lock().ok().and_then(|l| l.odometry_s.get(&k).copied()) {
            latencies_ms.push((t - sent) * 1e3);
        }
    }
    let setpoints = log.lock().map(|l| l.setpoints_s.clone()).unwrap_or_default();
    let _ = ground
        .query(
            &keys::fc_cmd(&id),
            &FcCommand { command: FcCommandKind::Land, ..takeoff },
            Duration::from_secs(30),
        )
        .await;
    stop.send_replace(true);
    let _ = tokio::time::timeout(Duration::from_secs(10), node).await;
    let _ = sim_stop.send(());
    sim_thread.join().map_err(|_| anyhow::anyhow!("the simulator thread panicked"))??;

    let ticks = baseline.await?;
    let mut timer_ms: Vec<f64> = ticks.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    timer_ms.sort_by(f64::total_cmp);
    let mut intervals_ms: Vec<f64> = setpoints.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    intervals_ms.sort_by(f64::total_cmp);
    let mut jitter_ms: Vec<f64> = intervals_ms.iter().map(|i| (i - 20.0).abs()).collect();
    jitter_ms.sort_by(f64::total_cmp);
    latencies_ms.sort_by(f64::total_cmp);
    let mean = intervals_ms.iter().sum::<f64>() / intervals_ms.len().max(1) as f64;
    println!(
        "fc-link-bench: {seconds:.0} s of hover in offboard against uav-sim, real time, loopback UDP + Zenoh"
    );
    println!(
        "setpoint stream at 50 Hz: {} intervals, mean {mean:.2} ms ({:.1} Hz), p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; |interval - 20 ms| p50 {:.2} ms, p99 {:.2} ms",
        intervals_ms.len(),
        1e3 / mean,
        percentile(&intervals_ms, 0.5),
        percentile(&intervals_ms, 0.99),
        intervals_ms.last().copied().unwrap_or(f64::NAN),
        percentile(&jitter_ms, 0.5),
        percentile(&jitter_ms, 0.99),
    );
    println!(
        "baseline: a bare 50 Hz tokio timer in the same run: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        percentile(&timer_ms, 0.5),
        percentile(&timer_ms, 0.99),
        timer_ms.last().copied().unwrap_or(f64::NAN),
    );
    println!(
        "MAVLink ODOMETRY -> Zenoh pose: {} matched, p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        latencies_ms.len(),
        percentile(&latencies_ms, 0.5),
        percentile(&latencies_ms, 0.99),
        latencies_ms.last().copied().unwrap_or(f64::NAN),
    );
    Ok(())
}
