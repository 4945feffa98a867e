//! The flight: connect, arm, take off to 1.5 m, fly a 2 m square at 0.3 m/s, land, disarm;
//! asserted on the simulator's ground truth, in both profiles.

use std::time::Duration;

use nalgebra::Vector3;
use uav_autonomy::world::World;
use uav_fc::client::{ClientConfig, FcClient};
use uav_fc::flight::hold_setpoint;
use uav_fc::link;
use uav_protocol::Clock;
use uav_protocol::clock::NS_PER_S;
use uav_protocol::config::load_validated;
use uav_protocol::msg::Setpoint;
use uav_sim::config::{RawSimConfig, SimConfig};
use uav_sim::px4::Profile;
use uav_sim::{Simulation, testing};

/// Simulated seconds per real second in these tests.
const SPEED: f64 = 20.0;

/// A simulator on free ports that talks only to whoever sends to it first, so tests in parallel
/// cannot cross-talk.
pub fn config(profile: Profile) -> SimConfig {
    let mut c = load_validated::<RawSimConfig>(None).unwrap();
    c.profile = profile;
    c.mavlink.onboard_local_port = 0;
    c.mavlink.onboard_remote_port = 0;
    c.mavlink.gcs_link = false;
    c
}

pub fn arena() -> World {
    let dir = uav_protocol::config::source_config_dir().unwrap();
    World::load(&dir.join("worlds/arena_5x5.json")).unwrap()
}

/// A client for vehicle `system_id` of a simulation paced at `SPEED`. Its clock is the
/// simulation's, so MAVSDK's 0.5 s command timeout would be 25 ms of real time: a loaded machine
/// (CI runs these tests side by side on two cores) can stall the link task that long, and an arm
/// that PX4 took came back as "no answer". The timeout is the 0.5 s in real time instead.
fn paced_client(system_id: u8) -> FcClient {
    let default = ClientConfig::default();
    FcClient::new(ClientConfig {
        system_id,
        target_system: system_id,
        command_timeout_s: default.command_timeout_s * SPEED,
        ..default
    })
}

/// A simulator with `config` running at `SPEED`, and a client linked to vehicle 0 (signed with `key`).
async fn fly_with(config: &SimConfig, key: Option<[u8; 32]>) -> (testing::Paced, link::Fc) {
    let sim = Simulation::new(arena(), config).unwrap();
    let port = sim.crafts[0].links[0].local_addr().unwrap().port();
    let paced = testing::spawn(sim, SPEED, 600.0);
    let conn = link::open(&format!("udpout://127.0.0.1:{port}"), key).await.unwrap();
    let (fc, _link) = link::spawn(conn, paced_client(1), paced.clock.clone());
    (paced, fc)
}

/// Distance from `p` to the segment `a`-`b`.
fn to_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (a + ab * t - p).norm()
}

/// Takes off to 1.5 m, flies the 2 m square at 0.3 m/s and comes back over the start; returns the
/// start and the worst distance of `position()` (truth, or telemetry on real PX4) from the square.
async fn square(fc: &link::Fc, clock: &Clock, position: impl Fn() -> Vector3<f64>) -> (Vector3<f64>, f64) {
    let hold = fc.takeoff(1.5, 20.0).await.unwrap();
    let start: Vector3<f64> = hold.position.into();
    let p = position();
    assert!((p.z - start.z).abs() < 0.15, "altitude after takeoff {p:?}");

    // The square: +x, +y, -x, -y, 2 m each, at 0.3 m/s, as a moving position setpoint with the
    // velocity as feed-forward, heading along the leg.
    let corners =
        [(2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0)].map(|(x, y)| start + Vector3::new(x, y, 0.0));
    let speed = 0.3;
    let mut from = start;
    let mut worst_m: f64 = 0.0;
    for to in corners {
        let leg = to - from;
        let yaw = leg.y.atan2(leg.x);
        let duration_s = leg.norm() / speed;
        let t0 = clock.now_ns();
        loop {
            let t = (clock.now_ns() - t0) as f64 / NS_PER_S as f64;
            let s = (t / duration_s).min(1.0);
            let velocity = if s < 1.0 { leg / leg.norm() * speed } else { Vector3::zeros() };
            let sp =
                Setpoint { velocity: velocity.into(), ..hold_setpoint(from + leg * s, yaw, clock.now_ns()) };
            fc.set_setpoint(Some(sp)).await.unwrap();
            worst_m = worst_m.max(to_segment(&position(), &from, &to));
            if s >= 1.0 {
                break;
            }
            clock.sleep(NS_PER_S / 20).await;
        }
        from = to;
    }
    // Settle over the start point before landing there, as a pilot would.
    clock.sleep(3 * NS_PER_S).await;
    (start, worst_m)
}

async fn fly_square(profile: Profile) {
    let (paced, fc) = fly_with(&config(profile), None).await;
    let clock = paced.clock.clone();

    let (start, worst_m) = square(&fc, &clock, || paced.now().position).await;
    fc.land(20.0).await.unwrap();
    let truth = paced.now();
    let (p, collisions) = (truth.position, truth.collisions);
    let sim = paced.stop().await;
    assert!(worst_m < 0.2, "{profile:?}: worst distance from the square {worst_m:.3} m");
    assert!((p.xy() - start.xy()).norm() < 0.3, "landed at the start: {p:?}");
    assert_eq!(p.z, 0.0);
    assert_eq!(collisions, 0);
    assert!(!sim.crafts[0].px4.armed());
    eprintln!("{profile:?}: worst distance from the square {worst_m:.3} m");
}

/// The same flight against a real PX4 SITL (`make px4_sitl gz_x500` or any PX4 sending its onboard
/// link to udp 14540), checked on PX4's own telemetry: `cargo test -p uav-sim --test main --
/// --ignored px4_sitl` with one running.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs a PX4 SITL running with its onboard link to udp 14540 (not installable here)"]
async fn flies_a_square_on_real_px4_sitl() {
    let run = async {
        let conn = link::open("udpin://0.0.0.0:14540", None).await.unwrap();
        let clock = Clock::real();
        let (fc, _link) = link::spawn(conn, FcClient::new(ClientConfig::default()), clock.clone());
        let telemetry = fc.clone();
        let (start, worst_m) = square(&fc, &clock, move || telemetry.telemetry().position.unwrap().0).await;
        fc.land(60.0).await.unwrap();
        let p = fc.telemetry().position.unwrap().0;
        assert!(worst_m < 0.3, "PX4 SITL: worst distance from the square {worst_m:.3} m");
        assert!((p.xy() - start.xy()).norm() < 0.5, "landed near the start: {p:?}");
        eprintln!("PX4 SITL: worst distance from the square {worst_m:.3} m");
    };
    tokio::time::timeout(Duration::from_mins(5), run).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flies_a_square_in_the_gps_profile() {
    tokio::time::timeout(Duration::from_mins(1), fly_square(Profile::Gps)).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn flies_a_square_in_the_vio_profile() {
    tokio::time::timeout(Duration::from_mins(1), fly_square(Profile::Vio)).await.unwrap();
}

/// Switching to offboard without a setpoint stream is refused (PX4's proof of life); the client
/// reports it with PX4's reason, then recovers by streaming first. Losing the stream in flight
/// triggers PX4's failsafe, which the client sees in the heartbeat.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn offboard_rules_and_failsafe_are_reported() {
    let run = async {
        let (paced, fc) = fly_with(&config(Profile::Gps), None).await;
        fc.wait_until(uav_fc::flight::Step::Connect, 10.0, |t| t.connected && t.position.is_some())
            .await
            .unwrap();
        let err = fc.set_mode(uav_fc::modes::Px4Mode::Offboard).await.unwrap_err();
        let text = err.to_string();
        assert!(text.contains("temporarily rejected") && text.contains("offboard signal"), "{text}");
        let hold = fc.takeoff(1.0, 20.0).await.unwrap();
        assert_eq!(fc.telemetry().mode, Some(uav_fc::modes::Px4Mode::Offboard));
        // Stop streaming: PX4 leaves offboard after COM_OF_LOSS_T and returns (NAV_RCL_ACT).
        fc.set_setpoint(None).await.unwrap();
        let t = fc.wait_until(uav_fc::flight::Step::Stream, 5.0, |t| t.failsafe).await.unwrap();
        assert_eq!(t.mode, Some(uav_fc::modes::Px4Mode::Rtl));
        assert!(t.status_text.contains("Failsafe"), "{}", t.status_text);
        // Taking control back: stream, switch, hold where the vehicle is.
        fc.start_offboard(hold).await.unwrap();
        fc.land(20.0).await.unwrap();
        assert!(!paced.now().armed);
        paced.stop().await;
    };
    tokio::time::timeout(Duration::from_mins(1), run).await.unwrap();
}

/// PX4's own takeoff (AUTO.TAKEOFF to MIS_TAKEOFF_ALT, set over the parameter protocol) ends in Hold.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn auto_takeoff_sets_the_altitude_parameter_and_holds() {
    let run = async {
        let (paced, fc) = fly_with(&config(Profile::Gps), None).await;
        fc.takeoff_auto(1.2, 20.0).await.unwrap();
        assert!((paced.now().position.z - 1.2).abs() < 0.2, "{:?}", paced.now());
        fc.land(20.0).await.unwrap();
        paced.stop().await;
    };
    tokio::time::timeout(Duration::from_mins(1), run).await.unwrap();
}

/// MAVLink 2 signing: with the simulator's key the client flies it; without, its commands are
/// dropped unanswered, as PX4 drops unsigned frames once signing is on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn signed_links_need_the_key() {
    let run = async {
        let key_hex = "5a".repeat(32);
        let key = uav_fc::wire::parse_signing_key(&key_hex).unwrap();
        let mut c = config(Profile::Gps);
        c.mavlink.signing_key = key_hex;
        let (paced, intruder) = fly_with(&c, None).await;
        intruder.wait_until(uav_fc::flight::Step::Connect, 10.0, |t| t.connected).await.unwrap();
        let outcome = intruder
            .command(
                mavlink::dialects::common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                uav_fc::client::params2(1.0, f32::NAN),
            )
            .await
            .unwrap();
        assert_eq!(outcome, uav_fc::client::CommandOutcome::Timeout, "unsigned commands are ignored");
        drop(intruder);
        paced.stop().await;
        // A fresh simulator (the first peer locks the link, as PX4 does): the signed client flies.
        let (paced, fc) = fly_with(&c, Some(key)).await;
        fc.takeoff(1.0, 20.0).await.unwrap();
        fc.land(20.0).await.unwrap();
        paced.stop().await;
    };
    tokio::time::timeout(Duration::from_mins(1), run).await.unwrap();
}

/// Signing provisioned as the drone does it by default: a simulator without a key (a PX4 out of the
/// box) takes the client's from SETUP_SIGNING over real UDP, then signs, and drops unsigned and
/// forged frames (an intruder's disarm in flight), counted, without the link moving to them.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_px4_without_a_key_takes_the_drones_and_then_drops_unsigned_frames() {
    let run = async {
        let key = [0x3c; 32];
        let sim = Simulation::new(arena(), &config(Profile::Gps)).unwrap();
        let port = sim.crafts[0].links[0].local_addr().unwrap().port();
        let paced = testing::spawn(sim, SPEED, 600.0);
        let conn = link::open(&format!("udpout://127.0.0.1:{port}"), Some(key)).await.unwrap();
        let client = FcClient::new(ClientConfig {
            provision_signing: Some(uav_fc::wire::SigningKey(key)),
            ..paced_client(1).config().clone()
        });
        let (fc, _link) = link::spawn(conn, client, paced.clock.clone());
        fc.takeoff(1.0, 20.0).await.unwrap();
        // Unsigned, then signed with another key: both dropped unanswered.
        for intruder_key in [None, Some([0x77; 32])] {
            let conn = link::open(&format!("udpout://127.0.0.1:{port}"), intruder_key).await.unwrap();
            let (intruder, _task) = link::spawn(conn, paced_client(1), paced.clock.clone());
            let outcome = intruder
                .command(
                    mavlink::dialects::common::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    uav_fc::client::params2(0.0, 21196.0),
                )
                .await
                .unwrap();
            assert_eq!(outcome, uav_fc::client::CommandOutcome::Timeout, "{intruder_key:?}");
        }
        assert!(fc.telemetry().armed, "still flying");
        fc.land(20.0).await.unwrap();
        let sim = paced.stop().await;
        let link = &sim.crafts[0].links[0];
        assert_eq!(link.signing_key(), Some(key));
        assert!(link.stats.rx_rejected >= 8, "{:?}", link.stats);
    };
    tokio::time::timeout(Duration::from_mins(1), run).await.unwrap();
}

/// Two vehicles in one world: PX4 instance numbering (system ids 1 and 2, their own ports), each
/// flown by its own client without disturbing the other.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_vehicles_are_two_px4_instances() {
    let run = async {
        let mut c = config(Profile::Gps);
        c.vehicles = 2;
        let sim = Simulation::new(arena(), &c).unwrap();
        let ports: Vec<u16> = sim.crafts.iter().map(|c| c.links[0].local_addr().unwrap().port()).collect();
        assert_ne!(ports[0], ports[1]);
        let paced = testing::spawn(sim, SPEED, 600.0);
        let mut handles = Vec::new();
        for (i, port) in ports.iter().enumerate() {
            let conn = link::open(&format!("udpout://127.0.0.1:{port}"), None).await.unwrap();
            handles.push(link::spawn(conn, paced_client(i as u8 + 1), paced.clock.clone()).0);
        }
        for fc in &handles {
            fc.wait_until(uav_fc::flight::Step::Connect, 10.0, |t| t.connected && t.position.is_some())
                .await
                .unwrap();
        }
        // Vehicle 2 spawns spacing_m further along x.
        let x = |fc: &link::Fc| fc.telemetry().position.unwrap().0.x;
        assert!((x(&handles[1]) - x(&handles[0]) - 1.0).abs() < 0.05);
        handles[1].takeoff(1.0, 20.0).await.unwrap();
        let on_ground = handles[0].telemetry();
        assert!(!on_ground.armed && on_ground.position.unwrap().0.z.abs() < 0.05, "vehicle 1 undisturbed");
        handles[1].land(20.0).await.unwrap();
        let sim = paced.stop().await;
        assert_eq!(sim.crafts[1].px4.sysid(), 2);
        assert_eq!(uav_sim::vehicle_id(1).as_str(), "2");
    };
    tokio::time::timeout(Duration::from_mins(1), run).await.unwrap();
}
