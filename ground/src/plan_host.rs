//! Offloaded planning: the ground hosts the drone's own planner service (`uav_planning::service`)
//! for each drone, on `uav/<id>/plan/ground`, with a larger budget. Each mirrors its drone's map
//! from the deltas (a snapshot on join, whose voxels it follows), exactly as the onboard planner
//! does. The drone decides when
//! to ask (`[offload]` in its configuration) and checks every path it gets back.

use tokio::sync::watch;
use uav_autonomy::world::Bounds;
use uav_planning::mirror::MapMirror;
use uav_planning::service::{self as planner, PlanService};
use uav_protocol::keys::Id;
use uav_protocol::{Bus, Clock};

/// What the ground planner needs.
#[derive(Debug, Clone)]
pub struct PlanHost {
    /// The drones it plans for.
    pub drones: Vec<Id>,
    /// This ground station's id (in each reply's `planner_host`).
    pub ground_id: String,
    /// The flight volume.
    pub bounds: Bounds,
    /// The ground plans with this many times the budget of each request.
    pub budget_factor: f64,
}

/// Serves every drone's `plan/ground` until `stop` turns true.
pub async fn run(
    bus: &Bus,
    clock: &Clock,
    host: &PlanHost,
    stop: watch::Receiver<bool>,
) -> anyhow::Result<()> {
    let mut tasks = tokio::task::JoinSet::new();
    for id in &host.drones {
        let service = PlanService::ground(id, &host.ground_id, host.budget_factor);
        let ctx = uav_protocol::NodeContext::new(id.clone(), bus.clone(), clock.clone(), stop.clone());
        tasks.spawn(planner::run(ctx, host.bounds, MapMirror::following(), service));
        tracing::info!(
            "plan host: planning for drone {id} on {}",
            uav_protocol::keys::plan_ground(id).as_str()
        );
    }
    while let Some(done) = tasks.join_next().await {
        done??;
    }
    Ok(())
}
