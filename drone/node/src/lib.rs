//! The onboard process: nodes that wire the autonomy library to Zenoh and to PX4 through `uav-fc`
//! (flight controller, mapping, perception, planner, executive, health). All run in one process by
//! default; `--nodes` selects a subset so they can be split across processes or machines.

pub mod camera_info;
pub mod config;
pub mod config_detection;
pub mod config_mission;
pub mod config_sensing;
pub mod detect_tool;
pub mod image_io;
pub mod map_tool;
pub mod nodes;
pub mod plan_tool;

use tokio::sync::watch;
use uav_autonomy::fleet::Area;
use uav_autonomy::world::{Bounds, World};
use uav_protocol::host::ZenohHost;
use uav_protocol::keys::{self, Id};
use uav_protocol::{Bus, BusError, Clock, NodeContext};

use crate::config::{DroneConfig, NodeKind};

/// Why the onboard process stopped.
#[derive(Debug, thiserror::Error)]
pub enum DroneError {
    /// Zenoh failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The fc node failed.
    #[error("fc node: {0}")]
    Fc(#[from] nodes::fc::FcNodeError),
    /// A node cannot run with what it was given.
    #[error("{0}")]
    Setup(String),
}

/// Where a drone works: the world file and its own area of it (`uav_autonomy::fleet`).
#[derive(Debug, Clone)]
pub struct Workspace {
    /// The world file.
    pub world: World,
    /// This drone's area: the whole world when it flies alone.
    pub area: Area,
}

impl Workspace {
    /// All of `world`, for a drone alone.
    pub fn whole(world: World) -> Self {
        Self { area: Area::whole(&world.bounds), world }
    }

    /// The world as this drone sees it: its flight bounds and the exploration points it owns.
    pub fn local(&self) -> World {
        self.area.apply(&self.world)
    }
}

/// Runs the selected nodes for drone `id` on `bus` until `shutdown` turns true. The drone is visible
/// as `uav/<id>/alive` for as long as this runs. In the `workspace`, the drone's flight bounds limit
/// the setpoints the fc node forwards and the planner's volume; the mission explores the points of
/// its area and inspects the markers it owns.
pub async fn run(
    id: Id,
    config: &DroneConfig,
    nodes: &[NodeKind],
    workspace: Option<Workspace>,
    bus: Bus,
    clock: Clock,
    shutdown: watch::Receiver<bool>,
) -> Result<(), DroneError> {
    let token = bus.liveliness_token(&keys::drone_alive(&id)).await?;
    let mut host = ZenohHost::new(bus.clone(), clock.clone());
    let world = workspace.as_ref().map(Workspace::local);
    let geofence: Option<Bounds> = world.as_ref().map(|w| w.bounds);
    let mut fc_task = None;
    let mut tasks = tokio::task::JoinSet::new();
    let mapping_stats = std::sync::Arc::new(nodes::mapping::MappingStats::default());
    let detection_stats = std::sync::Arc::new(nodes::detection::DetectionStats::default());
    // The planner (its flight volume), the mission (its points) and detection (viewpoints stay in
    // the bounds) need the mission area.
    let needs_world = |node: &str| {
        world
            .clone()
            .ok_or_else(|| DroneError::Setup(format!("the {node} node needs the mission area: pass --world")))
    };
    let ctx = NodeContext::new(id.clone(), bus.clone(), clock.clone(), shutdown.clone());
    // Whatever else runs, viewers learn where the cameras sit.
    host.add(Box::new(nodes::frames::FramesNode::new(id.clone(), &config.cameras)));
    // One face per drone: the process with the fc node has it (it forwards every process's keys).
    if config.ros2.enabled && nodes.contains(&NodeKind::Fc) && bus.session().is_some() {
        let (face, bus, topics) =
            (nodes::ros2::face(&id, &config.ros2), bus.clone(), nodes::ros2::topics(&id));
        let services = nodes::ros2::services(&id, &bus, &clock);
        let stop = shutdown.clone();
        tasks.spawn(async move {
            uav_protocol::ros2::serve(&bus, &face, topics, services, stop).await?;
            Ok(())
        });
    }
    for node in nodes {
        match node {
            NodeKind::Fc => {
                let task = nodes::fc::run(ctx.clone(), config.fc.clone(), geofence);
                fc_task = Some(tokio::spawn(task));
            }
            NodeKind::Health => {
                let node = nodes::health::HealthNode::new(id.clone(), config.health_rate_hz, host.monitor());
                let node = if nodes.contains(&NodeKind::Mapping) {
                    node.with_mapping(mapping_stats.clone())
                } else {
                    node
                };
                let node = if nodes.contains(&NodeKind::Detection) {
                    node.with_detection(detection_stats.clone())
                } else {
                    node
                };
                host.add(Box::new(node));
            }
            NodeKind::Planner => {
                host.add(Box::new(uav_planning::service::PlannerNode::new(
                    id.clone(),
                    needs_world("planner")?.bounds,
                    uav_planning::mirror::MapMirror::new(config.mapping.map.clone()),
                    uav_planning::service::PlanService::onboard(&id),
                    clock.is_lockstep(),
                )));
            }
            NodeKind::Mission => {
                let world = needs_world("mission")?;
                let area = workspace.as_ref().map_or_else(|| Area::whole(&world.bounds), |w| w.area);
                let setup = nodes::mission::MissionSetup {
                    world,
                    area,
                    map: config.mapping.map.clone(),
                    nav: nodes::navigator::NavConfig {
                        offload: config.offload,
                        ..nodes::navigator::NavConfig::default()
                    },
                    detection: config.detection.clone(),
                    body_from_rgb: config.cameras.body_from_rgb,
                    config: config.mission,
                };
                tasks.spawn(nodes::mission::run(ctx.clone(), setup));
            }
            NodeKind::Detection => {
                let world = needs_world("detection")?;
                host.add(Box::new(nodes::detection::DetectionNode::new(
                    id.clone(),
                    config.detection.clone(),
                    config.cameras.clone(),
                    (world.bounds, world.drone.radius_m),
                    config.mapping.map.clone(),
                    detection_stats.clone(),
                )));
            }
            NodeKind::Mapping => {
                host.add(Box::new(nodes::mapping::MappingNode::new(
                    id.clone(),
                    &config.mapping,
                    config.cameras.body_from_depth,
                    clock.now_ns(),
                    mapping_stats.clone(),
                )));
            }
        }
    }
    tracing::info!(
        "drone {id} up with nodes {}",
        nodes.iter().map(|n| n.name()).collect::<Vec<_>>().join(",")
    );
    host.run(shutdown).await?;
    while let Some(done) = tasks.join_next().await {
        match done {
            Ok(result) => result?,
            Err(e) => tracing::error!("a node panicked: {e}"),
        }
    }
    // The fc node may still be landing the vehicle; the process stays alive until it is done.
    if let Some(task) = fc_task {
        match task.await {
            Ok(result) => result?,
            Err(e) => tracing::error!("fc node panicked: {e}"),
        }
    }
    drop(token);
    Ok(())
}
