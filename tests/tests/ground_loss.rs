//! The ground station killed mid-mission: the simulator and the drone run as processes, a ground
//! station (`uav-ground plan-host`, a real process holding a ground liveliness token and serving
//! the drone's offloaded plans) is started with them, the operator starts the arena mission with
//! `uav-ground start`, and once plans have gone to the ground the ground process gets SIGKILL.
//! The drone must notice the lost link, plan onboard from then on (falling back within the
//! deadline), finish the mission and land, without a collision on the simulator's truth; with
//! `[mission] ground_lost = "land"` it must end the mission and land instead; with `"hold"` it
//! must hover in place until a ground station is back (a second one is started), then finish.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use uav_protocol::msg::{Collision, MissionPhase, MissionStatus};
use uav_protocol::testing::{free_tcp_endpoint, free_udp_port, loopback_config};
use uav_protocol::{Bus, Id, keys};

use crate::processes::{alone, bin};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

fn s_args(v: &[&str]) -> Vec<String> {
    v.iter().map(ToString::to_string).collect()
}

/// A child killed when dropped, whatever the test's outcome.
struct Process(Child);

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn spawn(name: &str, args: &[String], log: &std::path::Path) -> Process {
    let log = std::fs::File::create(log).unwrap();
    Process(
        Command::new(bin(name))
            // Plain TCP on loopback: this test is about the ground going away, not its keys
            // (the demo's processes test flies over mutual TLS).
            .arg("--insecure")
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    )
}

/// What a flight with a killed ground station came to.
struct Flown {
    /// The last mission status.
    last: MissionStatus,
    /// The simulator's collision count.
    collisions: u64,
    /// The folder with the logs.
    out: std::path::PathBuf,
    /// Simulated time the mission spent holding before a ground came back, s.
    held_s: f64,
    /// How far the true position wandered meanwhile, m.
    hold_drift_m: f64,
}

/// Seconds of simulated holding after which a new ground station is started (`revive`).
const HOLD_BEFORE_REVIVAL_S: f64 = 6.0;

/// Flies the arena mission with `drone_toml` (forced offloading, and what else it says), kills
/// the ground station after two ground plans and, with `revive`, starts another once the mission
/// has held for [`HOLD_BEFORE_REVIVAL_S`].
fn fly_and_kill_the_ground(name: &str, drone_toml: &str, revive: bool) -> Flown {
    let _alone = alone();
    let out = std::env::temp_dir().join(format!("uav-e2e-ground-loss-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let endpoint = free_tcp_endpoint().unwrap();
    let port = free_udp_port().unwrap();
    let world = format!("{ROOT}/config/worlds/arena_5x5.json");
    let s = s_args;
    // The drone offloads every plan it can (a zero CPU threshold: forced saturation).
    let config = out.join("drone.toml");
    std::fs::write(&config, format!("[offload]\npolicy = \"auto\"\ncpu_threshold_pct = 0.0\n{drone_toml}"))
        .unwrap();
    // At 4x, not 8x: PX4's command acks are awaited 0.5 s of simulated time, 62 ms of wall time at
    // 8x, and a take-off failed there once, its arm unacknowledged four times, while the lockstep
    // and campaign tests held both cores.
    let _sim = spawn(
        "uav-sim",
        &s(&["--world", &world, "--speed", "4", "--mavlink-port", &port.to_string(), "--no-gcs-link"])
            .into_iter()
            .chain(s(&["--rgb-rate", "5", "--listen", &endpoint]))
            .collect::<Vec<_>>(),
        &out.join("uav-sim.log"),
    );
    let _drone = spawn(
        "uav-drone",
        &s(&[
            "run",
            "--sim-time",
            "--id",
            "1",
            "--fc-url",
            &format!("udpin://127.0.0.1:{port}"),
            "--world",
            &world,
        ])
        .into_iter()
        .chain(s(&["--nodes", "fc,health,mapping,planner,detection,mission", "--connect", &endpoint]))
        .chain(["--config".to_string(), config.display().to_string()])
        .collect::<Vec<_>>(),
        &out.join("uav-drone.log"),
    );
    let mut ground = spawn(
        "uav-ground",
        &s(&["plan-host", "--world", &world, "--drone", "1", "--id", "station", "--connect", &endpoint]),
        &out.join("plan-host.log"),
    );

    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let result = runtime.block_on(async {
        let bus = Bus::open(loopback_config(&[], std::slice::from_ref(&endpoint)).unwrap()).await.unwrap();
        let id = Id::new("1").unwrap();
        let status = bus.subscriber(&keys::mission_status(&id)).await.unwrap();
        let truth = bus.subscriber(&keys::truth_collision(&id)).await.unwrap();
        let truth_pose = bus.subscriber(&keys::truth_pose(&id)).await.unwrap();
        let fc = bus.subscriber(&keys::fc_state(&id)).await.unwrap();
        // Up: the drone's PX4 link is up and its mission node sees the ground (bounded).
        let (mut linked, mut seen) = (false, false);
        let mut last: Option<MissionStatus> = None;
        for _ in 0..240 {
            tokio::select! {
                s = status.recv() => if let Ok(s) = s { seen |= s.msg.ground_link_ok; last = Some(s.msg) },
                f = fc.recv() => if let Ok(f) = f { linked |= f.msg.connected },
                () = tokio::time::sleep(Duration::from_millis(500)) => {}
            }
            if linked && seen {
                break;
            }
        }
        assert!(linked && seen, "the drone came up and saw the ground station (logs in {})", out.display());
        let mut started = false;
        for _ in 0..10 {
            let start = Command::new(bin("uav-ground"))
                .args(["start", "--drone", "1", "--mission", &format!("{ROOT}/config/missions/arena.toml")])
                .args(["--insecure", "--connect", &endpoint])
                .output()
                .unwrap();
            if start.status.success() {
                started = true;
                break;
            }
            // The fc link may still be coming up: the drone refuses with a reason; ask again.
            tokio::time::sleep(Duration::from_secs(2)).await;
        }
        assert!(started, "the mission started");
        let (mut killed, mut collisions) = (false, 0u64);
        // The hold: its first status stamp, where the vehicle was then, how far it went, and
        // whether the second ground station has been started.
        let (mut hold_from_ns, mut hold_at, mut drift_m, mut revived): (Option<u64>, Option<nalgebra::Vector3<f64>>, f64, bool) =
            (None, None, 0.0, false);
        let mut held_s = 0.0;
        let deadline = tokio::time::Instant::now() + Duration::from_mins(5);
        while tokio::time::Instant::now() < deadline {
            tokio::select! {
                s = status.recv() => {
                    let Ok(s) = s else { break };
                    let s = s.msg;
                    if !killed && s.plans_ground >= 2 {
                        ground.0.kill().unwrap();
                        let _ = ground.0.wait();
                        killed = true;
                    }
                    if killed && !revived && s.phase == MissionPhase::Holding {
                        let from = *hold_from_ns.get_or_insert(s.header.stamp.as_ns());
                        held_s = (s.header.stamp.as_ns() - from) as f64 * 1e-9;
                        if revive && held_s >= HOLD_BEFORE_REVIVAL_S {
                            ground = spawn(
                                "uav-ground",
                                &s_args(&["plan-host", "--world", &world, "--drone", "1", "--id", "station2", "--connect", &endpoint]),
                                &out.join("plan-host-2.log"),
                            );
                            revived = true;
                        }
                    }
                    let ended = s.phase.has_ended();
                    last = Some(s);
                    if ended {
                        break;
                    }
                }
                c = truth.recv() => if let Ok(c) = c {
                    let c: Collision = c.msg;
                    collisions = collisions.max(c.count);
                },
                p = truth_pose.recv() => if let Ok(p) = p && hold_from_ns.is_some() && !revived {
                    let q = p.msg.pose.position;
                    let here = nalgebra::Vector3::new(q.x, q.y, q.z);
                    drift_m = drift_m.max((here - *hold_at.get_or_insert(here)).norm());
                },
            }
        }
        assert!(killed, "plans went to the ground station before it was killed: {last:?}");
        (last.unwrap(), collisions, held_s, drift_m)
    });
    let (last, collisions, held_s, hold_drift_m) = result;
    println!(
        "after the ground station was killed: {last:?}; held {held_s:.1} s, drifting {hold_drift_m:.3} m"
    );
    Flown { last, collisions, out, held_s, hold_drift_m }
}

#[test]
fn the_mission_goes_on_when_the_ground_station_is_killed_and_plans_fall_back_onboard() {
    let Flown { last: result, collisions, out, .. } = fly_and_kill_the_ground("continue", "", false);
    assert_eq!(result.phase, MissionPhase::Completed, "{result:?} (logs in {})", out.display());
    assert!(!result.ground_link_ok, "the drone saw the ground station go");
    assert!(result.plans_ground >= 2 && result.plans_onboard > 0, "{result:?}");
    assert!(result.plan_fallbacks >= 1, "the first plan after the kill fell back onboard: {result:?}");
    assert_eq!(result.exploration_points_reached, result.exploration_points_total, "{result:?}");
    assert!(result.spots_inspected >= 1 && result.spots_inspected == result.spots_found, "{result:?}");
    assert_eq!(collisions, 0);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn with_ground_lost_land_the_drone_lands_when_the_ground_station_is_killed() {
    let Flown { last: result, collisions, out, .. } = fly_and_kill_the_ground(
        "land",
        "[mission]\nground_lost = \"land\"\nground_lost_after_s = 1.0\n",
        false,
    );
    assert_eq!(result.phase, MissionPhase::Aborted, "{result:?} (logs in {})", out.display());
    assert!(result.last_error.contains("ground link lost: landed"), "{result:?}");
    assert!(
        result.exploration_points_reached < result.exploration_points_total,
        "it ended early: {result:?}"
    );
    assert_eq!(collisions, 0);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn with_ground_lost_hold_the_drone_hovers_until_a_ground_station_is_back() {
    let flown = fly_and_kill_the_ground(
        "hold",
        "[mission]\nground_lost = \"hold\"\nground_lost_after_s = 1.0\n",
        true,
    );
    let (result, out) = (&flown.last, &flown.out);
    assert!(
        flown.held_s >= HOLD_BEFORE_REVIVAL_S,
        "it held until the new ground came: {:.1} s",
        flown.held_s
    );
    assert!(flown.hold_drift_m < 0.3, "it hovered in place: {:.3} m", flown.hold_drift_m);
    assert_eq!(
        result.phase,
        MissionPhase::Completed,
        "then went on and finished: {result:?} (logs in {})",
        out.display()
    );
    assert!(result.ground_link_ok, "the second ground station is seen: {result:?}");
    assert!(result.last_error.contains("held until a ground station came back"), "{result:?}");
    assert_eq!(result.exploration_points_reached, result.exploration_points_total, "{result:?}");
    assert!(result.spots_inspected >= 1 && result.spots_inspected == result.spots_found, "{result:?}");
    assert_eq!(flown.collisions, 0);
    let _ = std::fs::remove_dir_all(out);
}
