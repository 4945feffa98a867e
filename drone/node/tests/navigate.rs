//! An autonomous flight in the simulator with every real part (its own test binary, so no other
//! simulation shares the machine with it): uav-sim (PX4-like MAVLink over UDP,
//! depth camera on Zenoh), the fc, mapping and planner nodes and the navigator, each on real Zenoh
//! sessions. The drone flies across the arena over the central stack it has not mapped yet: the
//! first plan (unknown space free) is the straight line, the depth camera maps the stack, the
//! navigator sees the way blocked and replans; then a box appears on the new route (the obstacle
//! fault) and it replans again. It arrives without touching anything.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;
use std::time::Duration;

use nalgebra::Point3;
use tokio::sync::watch;
use uav_autonomy::world::World;
use uav_drone::config::NodeKind;
use uav_drone::config::{DroneConfig, RawDroneConfig};
use uav_drone::nodes::navigator::{NavConfig, Navigator};
use uav_drone::nodes::{fc, mapping};
use uav_planning::service as planner;
use uav_protocol::clock::NS_PER_S;
use uav_protocol::config::load_validated;
use uav_protocol::msg::{FcCommand, FcCommandAck, FcCommandKind, FcState, Header};
use uav_protocol::{Id, keys};
use uav_sim::Simulation;
use uav_sim::config::RawSimConfig;

fn arena() -> World {
    let dir = uav_protocol::config::source_config_dir().unwrap();
    World::load(&dir.join("worlds/arena_5x5.json")).unwrap()
}

/// The arena simulated at 2x with its depth camera at 5 Hz, running on its own Zenoh session.
struct SimRig {
    sim_bus: uav_protocol::Bus,
    drone_bus: uav_protocol::Bus,
    port: u16,
    world: World,
    stop_sim: watch::Sender<bool>,
    sim_task: tokio::task::JoinHandle<Result<u64, uav_sim::SimError>>,
}

async fn sim_rig(faults: Vec<uav_sim::faults::Fault>) -> SimRig {
    let mut sim_config = load_validated::<RawSimConfig>(None).unwrap();
    sim_config.mavlink.onboard_local_port = 0;
    sim_config.mavlink.onboard_remote_port = 0;
    sim_config.mavlink.gcs_link = false;
    sim_config.speed = 2.0;
    let cams = sim_config.cameras.as_mut().unwrap();
    cams.rgb.rate_hz = 0.2;
    cams.depth.rate_hz = 5.0;
    let world = arena();
    let mut sim = Simulation::new(world.clone(), &sim_config).unwrap();
    sim.set_faults(faults);
    let port = sim.crafts[0].links[0].local_addr().unwrap().port();
    let (sim_bus, drone_bus, _) = uav_protocol::testing::loopback_pair().await.unwrap();
    let (stop_sim, stop_sim_rx) = watch::channel(false);
    let sim_task = {
        let bus = sim_bus.clone();
        tokio::spawn(async move { uav_sim::run(sim, &sim_config, &bus, stop_sim_rx).await })
    };
    SimRig { sim_bus, drone_bus, port, world, stop_sim, sim_task }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_drone_flies_across_the_arena_replanning_around_what_it_maps() {
    let run = async {
        // A crate that appears between the stack and the goal while the drone is still on its way.
        let crate_fault = uav_sim::faults::Fault {
            at_ns: 12 * NS_PER_S,
            vehicle: None,
            kind: uav_sim::faults::FaultKind::Obstacle(uav_autonomy::world::WorldBox {
                name: "crate".into(),
                kind: "cardboard".into(),
                center: [3.05, 3.05, 1.5],
                size: [0.3, 0.3, 0.3],
                yaw_deg: 0.0,
            }),
        };
        let SimRig { sim_bus, drone_bus, port, world, stop_sim, sim_task } = sim_rig(vec![crate_fault]).await;
        // The drone stops first (the fc node lands on the way out, which needs the simulator).
        let (stop, stop_rx) = watch::channel(false);
        let clock = drone_bus.sim_clock().await.unwrap();
        let id = Id::new("1").unwrap();
        let mut config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
        config.fc.url = format!("udpout://127.0.0.1:{port}");
        config.mapping.depth.stride = 2;
        let ctx =
            uav_protocol::NodeContext::new(id.clone(), drone_bus.clone(), clock.clone(), stop_rx.clone());
        let fc_task = tokio::spawn(fc::run(ctx.clone(), config.fc.clone(), Some(world.bounds)));
        let stats = Arc::new(mapping::MappingStats::default());
        let mut host = uav_protocol::host::ZenohHost::new(drone_bus.clone(), clock.clone());
        host.add(Box::new(mapping::MappingNode::new(
            id.clone(),
            &config.mapping,
            config.cameras.body_from_depth,
            clock.now_ns(),
            stats.clone(),
        )));
        host.add(Box::new(planner::PlannerNode::new(
            id.clone(),
            world.bounds,
            uav_planning::mirror::MapMirror::new(config.mapping.map.clone()),
            planner::PlanService::onboard(&id),
            false,
        )));
        let nodes_task = tokio::spawn(host.run(stop_rx.clone()));
        let collisions = sim_bus.subscriber(&keys::truth_collision(&id)).await.unwrap();
        let states = drone_bus.subscriber(&keys::fc_state(&id)).await.unwrap();
        // Linked to PX4, then take off.
        loop {
            let s: FcState = states.recv().await.unwrap().msg;
            if s.connected {
                break;
            }
        }
        let cmd = FcCommand { header: Header::default(), command: FcCommandKind::Takeoff, altitude_m: 1.5 };
        let mut ack: Option<FcCommandAck> = None;
        for _ in 0..20 {
            if let Ok(a) = drone_bus.query(&keys::fc_cmd(&id), &cmd, Duration::from_mins(1)).await {
                ack = Some(a);
                break;
            }
            clock.sleep(NS_PER_S / 5).await;
        }
        assert!(ack.expect("fc/cmd answered").accepted);
        let nav_config = NavConfig { radius_m: 0.35, cruise_m_s: 0.5, ..NavConfig::default() };
        let mut nav = Navigator::new(
            id.clone(),
            drone_bus.clone(),
            clock.clone(),
            nav_config,
            world.bounds,
            config.mapping.map.clone(),
        )
        .await
        .unwrap();
        let goal = Point3::new(3.5, 3.5, 1.5);
        eprintln!("flight starts at {:.1} s", clock.now_ns() as f64 / 1e9);
        if let Err(e) = nav.fly_to(&goal).await {
            // What the fc node said last, to tell a planning failure from a safety override.
            let mut last = None;
            while let Ok(Some(s)) = states.try_recv() {
                last = Some(s.msg);
            }
            panic!("did not arrive: {e}; {:?}; last fc state {last:?}", nav.report);
        }
        eprintln!(
            "arrived at {:.1} s: {:?}; mapping {} frames ({} dropped)",
            clock.now_ns() as f64 / 1e9,
            nav.report,
            stats.integrated_frames.load(std::sync::atomic::Ordering::Relaxed),
            stats.dropped_frames.load(std::sync::atomic::Ordering::Relaxed)
        );
        assert!(
            nav.report.replans >= 1,
            "the stack, unknown at first, blocks the straight line: {:?}",
            nav.report
        );
        if let Some(c) = collisions.try_recv().unwrap() {
            panic!("touched something: {:?}", c.msg);
        }
        stop.send_replace(true);
        fc_task.await.unwrap().unwrap();
        nodes_task.await.unwrap().unwrap();
        stop_sim.send_replace(true);
        sim_task.await.unwrap().unwrap();
    };
    tokio::time::timeout(Duration::from_mins(4), run).await.unwrap();
}

/// Waits (simulated time, bounded) for a mission status matching `pred`.
async fn status_until(
    sub: &uav_protocol::bus::Subscriber<uav_protocol::msg::MissionStatus>,
    what: &str,
    pred: impl Fn(&uav_protocol::msg::MissionStatus) -> bool,
) -> uav_protocol::msg::MissionStatus {
    for _ in 0..2_000 {
        let s = sub.recv().await.unwrap().msg;
        if pred(&s) {
            return s;
        }
    }
    panic!("mission never reached: {what}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mission_explores_the_arena_holds_and_resumes_on_command() {
    use uav_protocol::msg::{CommandKind, MissionCommand, MissionPhase};
    let run = async {
        let SimRig { sim_bus, drone_bus, port, world, stop_sim, sim_task } = sim_rig(Vec::new()).await;
        let clock = drone_bus.sim_clock().await.unwrap();
        let id = Id::new("1").unwrap();
        let mut config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
        config.fc.url = format!("udpout://127.0.0.1:{port}");
        config.mapping.depth.stride = 2;
        let (stop, stop_rx) = watch::channel(false);
        let nodes = [NodeKind::Fc, NodeKind::Mapping, NodeKind::Planner, NodeKind::Mission];
        let drone = {
            let (bus, clock, world) = (drone_bus.clone(), clock.clone(), world.clone());
            tokio::spawn(async move {
                uav_drone::run(
                    Id::new("1").unwrap(),
                    &config,
                    &nodes,
                    Some(uav_drone::Workspace::whole(world)),
                    bus,
                    clock,
                    stop_rx,
                )
                .await
            })
        };
        let ground = sim_bus.clone();
        let status = ground.subscriber(&keys::mission_status(&id)).await.unwrap();
        let truth = ground.subscriber(&keys::truth_pose(&id)).await.unwrap();
        let collisions = ground.subscriber(&keys::truth_collision(&id)).await.unwrap();
        let send = |command| {
            let (ground, id) = (ground.clone(), id.clone());
            async move {
                let cmd = MissionCommand {
                    header: Header::default(),
                    command,
                    mission: String::new(),
                    issuer: "test".into(),
                    sequence: 1,
                };
                for _ in 0..50 {
                    if let Ok(ack) = ground.query(&keys::cmd(&id), &cmd, Duration::from_secs(10)).await {
                        return ack;
                    }
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                panic!("uav/1/cmd never answered");
            }
        };
        assert!(!send(CommandKind::Resume).await.accepted, "nothing to resume before a start");
        let start = send(CommandKind::Start).await;
        assert!(start.accepted, "{}", start.reason);
        assert!(!send(CommandKind::Start).await.accepted, "one mission at a time");
        status_until(&status, "the first point reached", |s| s.exploration_points_reached >= 1).await;
        let hold = send(CommandKind::Hold).await;
        assert!(hold.accepted && hold.phase == MissionPhase::Holding, "{hold:?}");
        // Held: the vehicle stays put over three simulated seconds.
        clock.sleep(NS_PER_S).await;
        let at = |p: &uav_protocol::msg::PoseStamped| {
            nalgebra::Vector3::new(p.pose.position.x, p.pose.position.y, p.pose.position.z)
        };
        let first = at(&truth.recv().await.unwrap().msg);
        clock.sleep(3 * NS_PER_S).await;
        let later = at(&truth.recv().await.unwrap().msg);
        assert!((later - first).norm() < 0.15, "moved {:.2} m while holding", (later - first).norm());
        let resume = send(CommandKind::Resume).await;
        assert!(resume.accepted, "{}", resume.reason);
        let done = status_until(&status, "completion", |s| {
            matches!(s.phase, MissionPhase::Completed | MissionPhase::Failed)
        })
        .await;
        assert_eq!(done.phase, MissionPhase::Completed, "{}", done.last_error);
        assert_eq!((done.exploration_points_reached, done.exploration_points_total), (4, 4));
        if let Some(c) = collisions.try_recv().unwrap() {
            panic!("touched something: {:?}", c.msg);
        }
        stop.send_replace(true);
        drone.await.unwrap().unwrap();
        stop_sim.send_replace(true);
        sim_task.await.unwrap().unwrap();
    };
    tokio::time::timeout(Duration::from_mins(4), run).await.unwrap();
}
