//! The drone's body in software: a PX4-like MAVLink endpoint (ports, heartbeat modes, acks, offboard
//! rules and failsafes as PX4 SITL), multirotor dynamics, RGB and depth cameras rendered from the world
//! file, an estimate that drifts like a VIO-fed EKF, fault injection and simulated time. Ground truth goes
//! on `sim/truth/**` for tests only.
//!
//! So far: world loading and simulated time on `sim/clock`; the vehicle, MAVLink and cameras follow.

pub mod config;

use std::time::Duration;

use tokio::sync::watch;
use uav_autonomy::world::World;
use uav_protocol::clock::{NS_PER_S, StampNs};
use uav_protocol::msg::{Clock as ClockMsg, Time};
use uav_protocol::{Bus, BusError, keys};

use crate::config::SimConfig;

/// Runs the simulation of `world` until `shutdown` turns true; returns the final simulation time.
pub async fn run(
    world: &World,
    config: &SimConfig,
    bus: &Bus,
    mut shutdown: watch::Receiver<bool>,
) -> Result<StampNs, BusError> {
    let mut clock_pub = bus.publisher(&keys::sim_clock()).await?;
    let step_ns = (NS_PER_S as f64 / config.clock_rate_hz) as u64;
    // Real time per step: the simulator paces itself against the OS timer at `speed`.
    let mut pace = tokio::time::interval(Duration::from_secs_f64(1.0 / config.clock_rate_hz / config.speed));
    pace.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tracing::info!("simulating {} at {}x", world.name, config.speed);
    let mut now_ns: StampNs = 0;
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            _ = pace.tick() => {}
        }
        now_ns += step_ns;
        clock_pub.put(&ClockMsg { clock: Time::from_ns(now_ns) }).await?;
    }
    Ok(now_ns)
}
