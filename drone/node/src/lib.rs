//! The onboard process: nodes that wire the autonomy library to Zenoh and to PX4 through `uav-fc`
//! (flight controller, mapping, perception, planner, executive, health). All run in one process by
//! default; `--nodes` selects a subset so they can be split across processes or machines.

pub mod config;
pub mod nodes;
pub mod proc_stats;

use tokio::sync::watch;
use uav_protocol::host::ZenohHost;
use uav_protocol::keys::{self, Id};
use uav_protocol::{Bus, BusError, Clock};

use crate::config::DroneConfig;

/// Runs the selected nodes for drone `id` on `bus` until `shutdown` turns true. The drone is visible
/// as `uav/<id>/alive` for as long as this runs.
pub async fn run(
    id: Id,
    config: &DroneConfig,
    nodes: &[String],
    bus: Bus,
    clock: Clock,
    shutdown: watch::Receiver<bool>,
) -> Result<(), BusError> {
    let token = bus.liveliness_token(&keys::drone_alive(&id)).await?;
    let mut host = ZenohHost::new(bus.clone(), clock);
    for name in nodes {
        match name.as_str() {
            "health" => {
                host.add(Box::new(nodes::health::HealthNode::new(
                    id.clone(),
                    config.health_rate_hz,
                    host.monitor(),
                )));
            }
            // `config::check_nodes` rejects every other name before we get here.
            other => tracing::error!("unknown node {other}"),
        }
    }
    tracing::info!("drone {id} up with nodes {}", nodes.join(","));
    host.run(shutdown).await?;
    drop(token);
    Ok(())
}
