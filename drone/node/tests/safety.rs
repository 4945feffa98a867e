//! The fc node's safety rules against the simulated PX4, each with the fault that triggers it:
//! an estimate freeze is caught within 0.5 s and the drone lands; a lost PX4 link is reported within
//! 3 s; setpoints outside the geofence are refused; stopping the process in flight lands.

use std::time::Duration;

use nalgebra::Vector3;
use tokio::sync::watch;
use uav_autonomy::world::World;
use uav_drone::config::{DroneConfig, RawDroneConfig};
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::config::load_validated;
use uav_protocol::msg::{FcCommand, FcCommandAck, FcCommandKind, FcState, FlightMode, Header};
use uav_protocol::{Bus, Id, keys};
use uav_sim::config::RawSimConfig;
use uav_sim::faults::{Fault, FaultKind};
use uav_sim::{Simulation, testing};

// Sped up, but not so much that a scheduling stall of the loaded test machine (tens of ms) becomes
// a simulated second that swamps the half-second figures measured here.
const SPEED: f64 = 5.0;

fn arena() -> World {
    let dir = uav_protocol::config::source_config_dir().unwrap();
    World::load(&dir.join("worlds/arena_5x5.json")).unwrap()
}

struct Rig {
    paced: testing::Paced,
    ground: Bus,
    drone_bus: Bus,
    stop: watch::Sender<bool>,
    node: tokio::task::JoinHandle<Result<(), uav_drone::nodes::fc::FcNodeError>>,
    id: Id,
}

/// Simulator with `faults`, the fc node on its own Zenoh session, and a "ground" session.
async fn rig(faults: Vec<Fault>) -> Rig {
    let mut sim_config = load_validated::<RawSimConfig>(None).unwrap();
    sim_config.mavlink.onboard_local_port = 0;
    sim_config.mavlink.onboard_remote_port = 0;
    sim_config.mavlink.gcs_link = false;
    let world = arena();
    let bounds = world.bounds;
    let mut sim = Simulation::new(world, &sim_config).unwrap();
    sim.set_faults(faults);
    let port = sim.crafts[0].links[0].local_addr().unwrap().port();
    let paced = testing::spawn(sim, SPEED, 600.0);
    let (drone_bus, ground, _) = uav_protocol::testing::loopback_pair().await.unwrap();
    let mut config: DroneConfig = load_validated::<RawDroneConfig>(None).unwrap();
    config.fc.url = format!("udpout://127.0.0.1:{port}");
    let id = Id::new("1").unwrap();
    let (stop, stop_rx) = watch::channel(false);
    let node = tokio::spawn(uav_drone::nodes::fc::run(
        uav_protocol::NodeContext::new(id.clone(), drone_bus.clone(), paced.clock.clone(), stop_rx),
        config.fc,
        Some(bounds),
    ));
    Rig { paced, ground, drone_bus, stop, node, id }
}

impl Rig {
    async fn command(&self, command: FcCommandKind, altitude_m: f64) -> FcCommandAck {
        let cmd = FcCommand { header: Header::default(), command, altitude_m };
        // A service declared a moment ago may not be known to the other session yet: a bounded retry.
        for _ in 0..20 {
            match self.ground.query(&keys::fc_cmd(&self.id), &cmd, Duration::from_secs(30)).await {
                Ok(ack) => return ack,
                Err(e) => eprintln!("fc/cmd not answered yet ({e}); retrying"),
            }
            self.paced.clock.sleep(NS_PER_S / 5).await;
        }
        panic!("fc/cmd never answered");
    }

    /// Waits (simulated time, at most `timeout_s`) for an fc state matching `pred`.
    async fn state(&self, timeout_s: f64, pred: impl Fn(&FcState) -> bool) -> Option<FcState> {
        let sub = self.ground.subscriber(&keys::fc_state(&self.id)).await.unwrap();
        let deadline = self.paced.clock.now_ns() + secs_to_ns(timeout_s);
        loop {
            tokio::select! {
                s = sub.recv() => {
                    let s = s.unwrap().msg;
                    if pred(&s) {
                        return Some(s);
                    }
                }
                () = self.paced.clock.sleep_until(deadline) => return None,
            }
        }
    }

    async fn take_off(&self) {
        // The node is up (its service declared) once it publishes its state; connected once PX4 is.
        self.state(10.0, |s| s.connected).await.expect("fc node up and linked to PX4");
        let t0 = self.paced.clock.now_ns();
        let ack = self.command(FcCommandKind::Takeoff, 1.5).await;
        eprintln!(
            "takeoff from {:.2} s done at {:.2} s: {:?}",
            t0 as f64 / 1e9,
            self.paced.clock.now_ns() as f64 / 1e9,
            self.paced.now()
        );
        assert!(ack.accepted, "{}", ack.reason);
    }

    async fn finish(self) -> Simulation {
        self.stop.send_replace(true);
        tokio::time::timeout(Duration::from_secs(30), self.node).await.unwrap().unwrap().unwrap();
        self.drone_bus.close().await.unwrap();
        self.ground.close().await.unwrap();
        self.paced.stop().await
    }
}

async fn bounded(test: impl Future<Output = ()>) {
    tokio::time::timeout(Duration::from_secs(90), test).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_estimate_freeze_is_caught_within_half_a_second_and_the_drone_lands() {
    bounded(async {
        // Late enough for Zenoh's start-up (up to 15 s of simulated time here) and the takeoff.
        let freeze_at_s = 30.0;
        let freeze = Fault {
            at_ns: secs_to_ns(freeze_at_s),
            vehicle: None,
            kind: FaultKind::EstimateFreeze { duration_ns: 3 * NS_PER_S },
        };
        let rig = rig(vec![freeze]).await;
        rig.take_off().await;
        assert!(rig.paced.clock.now_ns() < secs_to_ns(freeze_at_s), "took off before the fault");
        let caught =
            rig.state(30.0, |s| s.status_text.contains("pose stale")).await.expect("stale pose reported");
        let delay_s = caught.header.stamp.as_secs_f64() - freeze_at_s;
        eprintln!("estimate freeze caught after {delay_s:.3} s");
        assert!(delay_s <= 0.5, "caught after {delay_s:.3} s");
        // The drone lands instead of flying on; PX4 disarms after touchdown.
        rig.state(30.0, |s| !s.armed).await.expect("landed and disarmed");
        let truth = rig.paced.now();
        assert_eq!(truth.position.z, 0.0);
        assert_eq!(truth.collisions, 0);
        rig.finish().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_px4_link_is_reported_within_3_s() {
    bounded(async {
        // Late enough for Zenoh's start-up (up to 15 s of simulated time here) and the takeoff.
        let loss_at_s = 30.0;
        let loss = Fault {
            at_ns: secs_to_ns(loss_at_s),
            vehicle: None,
            // Long enough for the 3 s heartbeat timeout, short enough that PX4 is still failing safe
            // (Return, then landing) when the link comes back.
            kind: FaultKind::MavlinkLoss { duration_ns: 4_500_000_000, probability: 1.0 },
        };
        let rig = rig(vec![loss]).await;
        rig.take_off().await;
        let lost = rig.state(30.0, |s| !s.connected).await.expect("link loss reported");
        let delay_s = lost.header.stamp.as_secs_f64() - loss_at_s;
        eprintln!("link loss reported after {delay_s:.3} s");
        assert!(delay_s <= 3.3, "reported after {delay_s:.3} s");
        // Meanwhile both sides acted: PX4 lost the setpoints and failed safe (Return), and the drone saw
        // its pose go stale and asked for a landing, which goes through once the link is back. Either
        // way the vehicle comes down, and the drone reports what PX4 is doing.
        let back = rig
            .state(20.0, |s| {
                s.connected
                    && (s.failsafe
                        || matches!(s.mode, FlightMode::Rtl | FlightMode::Land | FlightMode::Descend))
            })
            .await
            .expect("PX4's failsafe or the drone's landing reported after the outage");
        assert!(back.connected);
        rig.state(30.0, |s| !s.armed).await.expect("landed and disarmed");
        assert_eq!(rig.paced.now().position.z, 0.0);
        rig.finish().await;
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn setpoints_outside_the_geofence_are_refused_and_shutdown_lands() {
    bounded(async {
        let rig = rig(Vec::new()).await;
        rig.take_off().await;
        let start = rig.paced.now().position;
        let mut publisher = rig.ground.publisher(&keys::setpoint(&rig.id)).await.unwrap();
        let outside = uav_fc::flight::hold_setpoint(Vector3::new(9.0, 2.0, 1.5), 0.0, 0);
        for _ in 0..10 {
            publisher.put(&outside).await.unwrap();
            rig.paced.clock.sleep(NS_PER_S / 10).await;
        }
        let refused = rig.state(2.0, |s| s.status_text.contains("geofence")).await.expect("refusal reported");
        assert!(refused.armed);
        let moved = (rig.paced.now().position - start).norm();
        assert!(moved < 0.2, "the vehicle stayed put ({moved:.2} m)");
        // Stopping the node in flight lands the vehicle before the node ends.
        let sim = rig.finish().await;
        assert!(!sim.crafts[0].px4.armed());
        assert_eq!(sim.crafts[0].vehicle.state.position.z, 0.0);
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_interrupted_command_still_answers() {
    bounded(async {
        let rig = rig(Vec::new()).await;
        rig.state(10.0, |s| s.connected).await.expect("fc node up and linked to PX4");
        let cmd = FcCommand { header: Header::default(), command: FcCommandKind::Takeoff, altitude_m: 1.5 };
        let (ground, id) = (rig.ground.clone(), rig.id.clone());
        let takeoff = tokio::spawn(async move {
            for _ in 0..20 {
                if let Ok(ack) = ground.query(&keys::fc_cmd(&id), &cmd, Duration::from_secs(30)).await {
                    return ack;
                }
            }
            panic!("fc/cmd never answered");
        });
        // Climbing: a landing replaces the takeoff, and the takeoff's requester hears why.
        rig.state(20.0, |s| s.armed).await.expect("armed for the takeoff");
        let land = rig.command(FcCommandKind::Land, 0.0).await;
        let interrupted = takeoff.await.unwrap();
        assert!(
            !interrupted.accepted && interrupted.reason.contains("interrupted: replaced by Land"),
            "{interrupted:?}"
        );
        assert!(land.accepted, "{}", land.reason);
        rig.finish().await;
    })
    .await;
}
