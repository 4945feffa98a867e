//! The real binaries as separate processes on loopback: `uav-ground demo` starts `uav-sim` and
//! `uav-drone`, must see the drone alive, healthy, on simulation time and linked to the simulated
//! PX4 over MAVLink/UDP, and flies it: take off to 1.5 m, hover, land, checked on ground truth.

use std::path::PathBuf;
use std::process::Command;

pub(crate) fn bin(name: &str) -> PathBuf {
    // Test executables live in <target>/<profile>/deps; binaries one level up.
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(|d| d.parent()).unwrap();
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is not built: scripts/test.sh builds the binaries before testing",
        path.display()
    );
    path
}

/// A peer on this host that listens to the demo, and how it tries to get in.
enum Listener {
    /// The embedded default over plain TCP (`--insecure`, multicast scouting on), as a second
    /// demo or a curious peer would be.
    Scout,
    /// A fleet of its own, named `ground` like the demo's operator, at the demo's endpoint (read
    /// from the demo's zenoh.json5): the right address and name, the wrong authority.
    Foreign(PathBuf),
    /// The demo's own `ground` identity at the same endpoint: what the foreign peer would hear
    /// if certificates did not matter.
    Member,
}

/// Runs `who` beside the demo writing to `out` until `stop`, and returns how many samples it
/// heard on `keys`.
fn listen(
    who: Listener,
    out: PathBuf,
    keys: &'static [&'static str],
    stop: std::sync::mpsc::Receiver<()>,
) -> std::thread::JoinHandle<u64> {
    use uav_protocol::security::{GROUND, Transport};
    let name = match &who {
        Listener::Scout => "scout",
        Listener::Foreign(_) => "foreign",
        Listener::Member => "member",
    };
    std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            let runtime =
                tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
            runtime.block_on(async move {
                let flight = out.join("zenoh.json5");
                let transport = match &who {
                    Listener::Scout => None,
                    Listener::Foreign(dir) => {
                        Some(Transport::Secure { keys: dir.clone(), identity: GROUND.into() })
                    }
                    Listener::Member => {
                        Some(Transport::Secure { keys: out.join("keys"), identity: GROUND.into() })
                    }
                };
                let mut bus = None;
                let mut heard = 0;
                // Bounded by the demo's own timeout; the test ends it sooner.
                for _ in 0..3_000 {
                    if stop.try_recv().is_ok() {
                        break;
                    }
                    if bus.is_none() {
                        let config = match &transport {
                            None => {
                                uav_protocol::config::zenoh_config(None, &[], &[], &Transport::Insecure).ok()
                            }
                            // The demo writes its keys, then its network's file.
                            Some(t) if flight.exists() => {
                                uav_protocol::config::zenoh_config(Some(&flight), &[], &[], t).ok()
                            }
                            Some(_) => None,
                        };
                        if let Some(config) = config {
                            let b = uav_protocol::Bus::open(config).await.unwrap();
                            let mut subs = Vec::new();
                            for key in keys {
                                subs.push(
                                    b.raw_subscriber(key, uav_protocol::keys::Qos::Reliable).await.unwrap(),
                                );
                            }
                            bus = Some((b, subs));
                        }
                    }
                    for sub in bus.iter().flat_map(|(_, subs)| subs) {
                        while let Ok(Some(_)) = sub.try_recv() {
                            heard += 1;
                        }
                    }
                    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                }
                heard
            })
        })
        .unwrap()
}

#[test]
fn demo_runs_sim_drone_and_ground_as_processes() {
    let _alone = alone();
    let out = std::env::temp_dir().join(format!("uav-e2e-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let foreign = std::env::temp_dir().join(format!("uav-e2e-foreign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&foreign);
    uav_ground::keys::init(&foreign, &[uav_protocol::security::GROUND.to_string()]).unwrap();
    let everything: &[&str] = &["uav/**", "sim/**"];
    let (stops, listeners): (Vec<_>, Vec<_>) = [
        (Listener::Scout, everything),
        (Listener::Foreign(foreign.clone()), everything),
        // Poses only: a control, light enough not to slow the flight.
        (Listener::Member, &["uav/*/pose"][..]),
    ]
    .into_iter()
    .map(|(who, keys)| {
        let (stop, stopped) = std::sync::mpsc::sync_channel(1);
        (stop, listen(who, out.clone(), keys, stopped))
    })
    .unzip();
    let world = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/worlds/arena_5x5.json");
    let mission = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/missions/arena.toml");
    let output = Command::new(bin("uav-ground"))
        .args([
            "demo",
            "--world",
            world,
            "--mission",
            mission,
            "--speed",
            "10",
            "--timeout-s",
            "150",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "demo failed:\n{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    for stop in stops {
        stop.send(()).unwrap();
    }
    let heard: Vec<u64> = listeners.into_iter().map(|l| l.join().unwrap()).collect();
    eprintln!("heard: scout {}, another fleet {}, a member (poses) {}", heard[0], heard[1], heard[2]);
    // The demo's processes meet by the endpoint the demo gives them, with the keys it made for
    // them, and nobody else does: two demos on one host must not fly on each other's battery,
    // and a peer with the right address and name but another authority hears nothing.
    assert_eq!(heard[0], 0, "a peer found by scouting heard the demo");
    assert_eq!(heard[1], 0, "a peer of another fleet heard the demo");
    assert!(heard[2] > 1_000, "a member heard the poses: {} samples", heard[2]);
    std::fs::remove_dir_all(&foreign).unwrap();
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("status.json")).unwrap()).unwrap();
    let drone = &status["drones"][0];
    assert_eq!(drone["id"], "1");
    assert_eq!(drone["alive"], true);
    assert!(drone["memory_rss_bytes"].as_u64().unwrap() > 0);
    assert_eq!(drone["fc_connected"], true);
    assert!(
        drone["link_rtt_ms"].as_f64().is_some_and(|ms| ms >= 0.0),
        "TIMESYNC round trip measured: {drone}"
    );
    assert_eq!(drone["armed"], false, "disarmed after landing");
    assert!(drone["cpu_pct"].as_f64().unwrap() > 0.0, "the drone measures its CPU");
    assert!(status["sim_clock_s"].as_f64().unwrap() > 0.0);
    let flight = &status["flights"][0];
    // It took off to 1.5 m; paths may climb over the boxes (below the 3 m ceiling).
    let top = flight["max_true_altitude_m"].as_f64().unwrap();
    assert!((1.35..3.0).contains(&top), "{flight}");
    assert!(flight["final_true_position_m"][2].as_f64().unwrap().abs() < 1e-6, "landed: {flight}");
    assert_eq!(flight["collisions"], 0);
    // The mission explored every point of the arena.
    assert_eq!(flight["exploration_points_total"], 4, "{flight}");
    assert_eq!(flight["exploration_points_reached"], 4, "{flight}");
    // Both markers inspected where the true geometry puts their viewpoints, looking at them.
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("mission.json")).unwrap()).unwrap();
    check_inspections(&result, world, mission);
    // Every JSON output as its schema says, checked by an independent validator.
    let findings: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report/findings.json")).unwrap()).unwrap();
    for (name, doc) in [("status", &status), ("mission", &result), ("findings", &findings)] {
        let wrong = uav_e2e::schemas::violations(name, doc);
        assert!(wrong.is_empty(), "{name}.json against its schema: {wrong:#?}");
    }
    assert_eq!(result["success"], true);
    // One mission time everywhere: mission.json, status.json, the report's findings.
    let mission_s = result["mission_time_s"].as_f64().unwrap();
    assert_eq!(flight["mission_time_s"].as_f64(), Some(mission_s), "status.json's flight");
    assert_eq!(findings["drones"][0]["mission_time_s"].as_f64(), Some(mission_s), "the report's");
    for m in result["markers"].as_array().unwrap() {
        let spot =
            findings["drones"][0]["spots"].as_array().unwrap().iter().find(|s| s["marker_id"] == m["id"]);
        let reported = spot.and_then(|s| s["inspected_at_s"].as_f64());
        assert_eq!(reported, m["inspected_at_s"].as_f64(), "marker {}: inspected at", m["id"]);
    }
    // The report: the page and the five images of each marker.
    let index = std::fs::read_to_string(out.join("report/index.html")).unwrap();
    for id in [1, 2] {
        let spot = format!("spot_drone1_marker{id}.html");
        assert!(index.contains(&spot), "the overview links {spot}");
        let page = std::fs::read_to_string(out.join("report").join(&spot)).unwrap();
        for view in ["approach", "TL", "TR", "BR", "BL"] {
            for name in
                [format!("drone1_marker{id}_{view}.png"), format!("drone1_marker{id}_{view}_crop.png")]
            {
                assert!(page.contains(&name) && out.join("report").join(&name).is_file(), "{name}");
            }
        }
    }
    // Recordings that stay small: the .rrd under 5 MB per simulated minute.
    let minutes = status["sim_clock_s"].as_f64().unwrap() / 60.0;
    let rrd_mb = out.join("mission.rrd").metadata().unwrap().len() as f64 / 1e6;
    let mcap_mb = out.join("mission.mcap").metadata().unwrap().len() as f64 / 1e6;
    println!("recordings: .rrd {rrd_mb:.2} MB, .mcap {mcap_mb:.2} MB for {minutes:.2} simulated minutes");
    assert!(rrd_mb > 0.0 && rrd_mb / minutes < 5.0, ".rrd: {rrd_mb:.2} MB in {minutes:.2} min");
    // The flight's recording is complete, with the drone's pose and mission status in it.
    assert!(stdout.contains("mission.mcap"), "{stdout}");
    let bytes = std::fs::read(out.join("mission.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary: the recorder finished");
    let topics: Vec<&str> = summary.channels.values().map(|c| c.topic.as_str()).collect();
    // The recording's last mission status says the same mission time, to the millisecond.
    let last_status = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "uav/1/mission/status")
        .filter_map(|m| uav_protocol::codec::decode::<uav_protocol::msg::MissionStatus>(&m.data).ok())
        .last()
        .expect("mission statuses in the recording");
    assert!(
        (last_status.elapsed_s - mission_s).abs() <= 0.0005 + 1e-9,
        "{} s against {mission_s} s",
        last_status.elapsed_s
    );
    for wanted in ["uav/1/pose", "uav/1/mission/status", "sim/clock"] {
        assert!(topics.contains(&wanted), "{wanted} not in {topics:?}");
    }
    assert!(
        !topics.contains(&"uav/1/sensor/depth") && !topics.contains(&"uav/1/sensor/rgb"),
        "raw streams are left out"
    );
    assert!(topics.contains(&"uav/1/capture"), "the inspection captures are in");
    // Log times are UTC (the flight's date in Foxglove), the simulated clock anchored in the file.
    #[expect(clippy::disallowed_methods, reason = "the wall clock is what the file is checked against")]
    let now_ns =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64;
    let first_ns = summary.stats.as_ref().unwrap().message_start_time;
    assert!(now_ns.abs_diff(first_ns) < 3_600_000_000_000, "first log time {first_ns} ns is not today");
    let clock = summary.metadata_indexes.iter().find(|m| m.name == "clock");
    assert!(clock.is_some(), "the anchor is in the file");
    // The children's logs are files, not terminals: plain text, no colour codes.
    for log in ["uav-sim.log", "uav-drone.log"] {
        let text = std::fs::read_to_string(out.join(log)).unwrap();
        assert!(!text.is_empty() && !text.contains('\x1b'), "{log} has terminal control codes");
    }
    // The autopilot link was signed: the simulator (a PX4 without a key) took the drone's.
    let sim_log = std::fs::read_to_string(out.join("uav-sim.log")).unwrap();
    assert!(sim_log.contains("MAVLink signing on: a key came by SETUP_SIGNING"), "{sim_log}");
    let _ = std::fs::remove_dir_all(&out);
}

/// The processes whose parent is `pid` (from /proc).
fn children_of(pid: u32) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|child| {
            let stat = std::fs::read_to_string(format!("/proc/{child}/stat")).unwrap_or_default();
            // pid (comm) state ppid ...: the comm may hold spaces, so read after its ')'.
            stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<u32>().ok())
                == Some(pid)
        })
        .collect()
}

/// True while `pid` is a process that has not exited (a zombie has).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| s.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with('Z')))
}

#[test]
fn a_terminated_demo_stops_every_process_it_started_and_closes_its_recording() {
    use std::io::BufRead as _;
    let _alone = alone();
    let out = std::env::temp_dir().join(format!("uav-e2e-sigterm-{}", std::process::id()));
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut demo = Command::new(bin("uav-ground"))
        .args(["demo", "--headless", "--speed", "5", "--timeout-s", "300"])
        .args(["--world", &format!("{root}/config/worlds/arena_5x5.json")])
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Until it flies (bounded by the demo's own timeout).
    let mut lines = std::io::BufReader::new(demo.stdout.take().unwrap()).lines();
    let flying = lines.by_ref().map_while(Result::ok).any(|l| l.contains("flying"));
    assert!(flying, "the demo never flew");
    let started = children_of(demo.id());
    assert!(started.len() >= 2, "the simulator and the drone: {started:?}");
    let term = Command::new("kill").args(["-TERM", &demo.id().to_string()]).status().unwrap();
    assert!(term.success());
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = demo.wait().unwrap();
    assert!(!status.success(), "an interrupted demo is not a successful one");
    assert!(rest.iter().any(|l| l.contains("interrupted")), "{rest:?}");
    let left: Vec<u32> = started.into_iter().filter(|&p| running(p)).collect();
    assert!(left.is_empty(), "still running after the demo ended: {left:?}");
    // What was recorded until then is a whole file.
    let bytes = std::fs::read(out.join("mission.mcap")).unwrap();
    assert!(mcap::Summary::read(&bytes).unwrap().is_some(), "the recording was closed");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn binaries_explain_bad_input() {
    let out = Command::new(bin("uav-sim")).args(["--world", "/nonexistent.json"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent.json") && err.contains("cannot read"), "{err}");
    let out = Command::new(bin("uav-drone")).args(["run", "--nodes", "warp"]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("'warp'") && err.contains("possible values: fc, health"), "{err}");
    let out = Command::new(bin("uav-drone")).args(["run", "--fc-url", "carrier-pigeon"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("udpin://"), "the error lists the URL forms");
    let out =
        Command::new(bin("uav-sim")).args(["--world", "x.json", "--profile", "lidar"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("gps or vio"));
    // A plan with no exact path fails, after printing the status and why.
    let plant = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/worlds/plant_20x10.json");
    let out = Command::new(bin("uav-drone"))
        .args(["plan", "--world", plant, "--start", "1.2,5,1.5", "--goal", "4,7.5,1.5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("status: invalid_goal"));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("the goal (4.00, 7.50, 1.50) is inside an obstacle")
    );
    let out = Command::new(bin("uav-ground")).args(["--id", "a/b", "status"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "clap usage errors exit 2");
    // Mission control with no drone around: a clear answer, not a hang. (Peer mode on a test-only
    // config: nothing else on this machine can answer.)
    let zenoh = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/zenoh/loopback.json5");
    // Without the fleet's keys, the secure default says where they should be and how to make them.
    let out = Command::new(bin("uav-ground"))
        .args(["--zenoh-config", zenoh, "--keys-dir", "/nonexistent/keys", "stop"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(said.contains("/nonexistent/keys/ca.crt") && said.contains("keys init"), "{said}");
    let out = Command::new(bin("uav-ground"))
        .args(["--zenoh-config", zenoh, "--insecure", "stop"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no drone is alive"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(bin("uav-ground"))
        .args(["--zenoh-config", zenoh, "--insecure", "start", "--drone", "9", "--timeout-s", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("drone 9 is not on the network (alive: none; waited 3 s"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for b in ["uav-sim", "uav-drone", "uav-ground"] {
        let out = Command::new(bin(b)).arg("--help").output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && help.contains("--zenoh-config") && help.contains("--connect"),
            "{b}: {help}"
        );
    }
}

#[test]
fn bench_binaries_answer_help_and_name_an_unknown_flag() {
    let benches = [
        env!("CARGO_BIN_EXE_aruco-bench"),
        env!("CARGO_BIN_EXE_lockstep-bench"),
        env!("CARGO_BIN_EXE_map-bench"),
        env!("CARGO_BIN_EXE_mission-bench"),
        env!("CARGO_BIN_EXE_offload-bench"),
        env!("CARGO_BIN_EXE_plan-bench"),
    ];
    for b in benches {
        let out = Command::new(b).arg("--help").output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success() && help.starts_with("usage: "), "{b}: {help}");
        let out = Command::new(b).arg("--bogus").env_remove("RUST_BACKTRACE").output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains("unknown flag --bogus") && err.contains("usage: "),
            "{b}: {err}"
        );
    }
}

/// Asserts the acceptance of the inspections in `result` (`uav_e2e::inspection`).
pub(crate) fn check_inspections(result: &serde_json::Value, world: &str, mission: &str) {
    let world = uav_autonomy::world::World::load(std::path::Path::new(world)).unwrap();
    let mission =
        uav_autonomy::executive::Mission::parse(&std::fs::read_to_string(mission).unwrap(), "m").unwrap();
    let problems = uav_e2e::inspection::inspection_problems(result, &world, &mission);
    assert!(problems.is_empty(), "{problems:#?}\n{result}");
}

/// The demo tests fly alone: three simulations on two cores would each fall behind. Lockstep runs
/// do not mind the load and share the machine with each other, but not with a demo.
static HEAVY: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// Held while a demo flies as processes: nothing else heavy runs meanwhile.
pub(crate) fn alone() -> std::sync::RwLockWriteGuard<'static, ()> {
    HEAVY.write().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Held while a lockstep run flies: other lockstep runs may, a demo may not.
pub(crate) fn beside_lockstep_runs() -> std::sync::RwLockReadGuard<'static, ()> {
    HEAVY.read().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Runs the arena demo with `extra` arguments; its success, its output and its mission.json.
fn arena_demo(name: &str, extra: &[&str]) -> (bool, String, serde_json::Value) {
    demo(name, "arena_5x5.json", "arena.toml", 10.0, extra)
}

/// Runs the demo on `world` with `mission` (files in config/) at `speed`, with `extra` arguments
/// (`{root}` is the source tree): its success, its output and its mission.json.
fn demo(
    name: &str,
    world: &str,
    mission: &str,
    speed: f64,
    extra: &[&str],
) -> (bool, String, serde_json::Value) {
    let _alone = alone();
    let out = std::env::temp_dir().join(format!("uav-e2e-{name}-{}", std::process::id()));
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let output = Command::new(bin("uav-ground"))
        .args(["demo", "--headless", "--speed", &speed.to_string(), "--timeout-s", "400"])
        .args(["--world", &format!("{root}/config/worlds/{world}")])
        .args(["--mission", &format!("{root}/config/missions/{mission}")])
        .args(extra.iter().map(|a| a.replace("{root}", root)))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout =
        format!("{}\n{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    let text = std::fs::read_to_string(out.join("mission.json"));
    let result: serde_json::Value = match text {
        Ok(t) => serde_json::from_str(&t).unwrap(),
        Err(e) => panic!("no mission.json ({e}):\n{stdout}"),
    };
    let _ = std::fs::remove_dir_all(&out);
    (output.status.success(), stdout, result)
}

#[test]
fn an_estimate_freeze_hands_the_drone_to_the_safety_action_and_ends_the_mission() {
    let (ok, stdout, result) =
        arena_demo("freeze", &["--faults", "{root}/config/faults/arena_estimate_freeze.toml"]);
    assert!(!ok, "an aborted mission is not a success:\n{stdout}");
    assert_eq!(result["phase"], "Aborted", "{result}");
    let why = result["last_error"].as_str().unwrap();
    assert!(why.contains("pose stale") && why.contains("took over"), "{why}");
    assert_eq!(result["collisions"], 0, "{result}");
}

#[test]
fn an_obstacle_appearing_on_the_route_is_flown_around() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let (ok, stdout, result) =
        arena_demo("obstacle", &["--faults", "{root}/config/faults/arena_obstacle.toml"]);
    assert!(ok, "{stdout}");
    assert_eq!(result["collisions"], 0, "{result}");
    check_inspections(
        &result,
        &format!("{root}/config/worlds/arena_5x5.json"),
        &format!("{root}/config/missions/arena.toml"),
    );
}

#[test]
fn the_plant_mission_explores_every_point_and_inspects_all_three_markers() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let (ok, stdout, result) = demo("plant", "plant_20x10.json", "explore_inspect.toml", 6.0, &[]);
    assert!(ok, "{stdout}");
    assert_eq!(result["exploration_points_reached"], 10, "{result}");
    check_inspections(
        &result,
        &format!("{root}/config/worlds/plant_20x10.json"),
        &format!("{root}/config/missions/explore_inspect.toml"),
    );
}

/// Two drones in the plant, each in its own area: every point and marker covered once, each drone
/// kept to its area on the simulator's truth, no collision with anything or each other.
#[test]
fn two_drones_share_the_plant_each_in_its_own_area() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let world_file = format!("{root}/config/worlds/plant_20x10.json");
    let (ok, stdout, result) =
        demo("fleet", "plant_20x10.json", "explore_inspect.toml", 4.0, &["--drones", "2"]);
    assert!(ok, "{stdout}");
    assert_eq!(result["exploration_points_reached"], 10, "{result}");
    check_inspections(&result, &world_file, &format!("{root}/config/missions/explore_inspect.toml"));
    let world = uav_autonomy::world::World::load(std::path::Path::new(&world_file)).unwrap();
    let areas = uav_autonomy::fleet::split(&world, 2).unwrap();
    let drones = result["drones"].as_array().unwrap();
    assert_eq!(drones.len(), 2, "{result}");
    for (d, area) in drones.iter().zip(&areas) {
        assert!((d["area_max_xy_m"][0].as_f64().unwrap() - area.claim.max[0]).abs() < 1e-3, "{d}");
        assert_eq!(d["phase"], "Completed", "{d}");
        assert_eq!(d["collisions"], 0, "{d}");
        let total = area.apply(&world).exploration_points.len();
        assert!(total >= 3, "a fair share: {d}");
        assert_eq!(d["exploration_points_reached"], total, "{d}");
    }
    // Each marker inspected by its owner, every capture taken inside the owner's flight bounds.
    let flight: Vec<_> = areas.iter().map(uav_autonomy::fleet::Area::flight_bounds).collect();
    for m in result["markers"].as_array().unwrap() {
        let owner = if m["id"] == 1 { "1" } else { "2" };
        assert_eq!(m["drone"], owner, "{m}");
        let bounds = flight[owner.parse::<usize>().unwrap() - 1];
        for v in m["viewpoints"].as_array().unwrap() {
            let p = nalgebra::Point3::new(
                v["true_position_m"][0].as_f64().unwrap(),
                v["true_position_m"][1].as_f64().unwrap(),
                v["true_position_m"][2].as_f64().unwrap(),
            );
            assert!(bounds.contains(&p), "marker {} {}: {p} outside {bounds:?}", m["id"], v["name"]);
        }
    }
}

/// `auto` under forced saturation (a zero CPU threshold): the plans go to the ground while it is
/// there, and onboard once it has left.
#[test]
fn under_saturation_plans_go_to_the_ground_and_fall_back_onboard_when_it_leaves() {
    let (ok, stdout, result) =
        arena_demo("offload", &["--offload", "auto", "--offload-cpu-pct", "0", "--ground-planner-s", "110"]);
    assert!(ok, "{stdout}");
    let planner = &result["planner"];
    let (ground, onboard) = (planner["ground"].as_u64().unwrap(), planner["onboard"].as_u64().unwrap());
    assert!(ground > 0, "plans went to the ground while it was there: {result}");
    assert!(onboard > 0, "and were made onboard once it left: {result}");
    assert!(planner["fallbacks"].as_u64().unwrap() >= 1, "the first plan after it left fell back: {result}");
    let rtt_ms = planner["ground_rtt_ms"].as_f64().expect("a measured round trip");
    assert!((0.0..200.0).contains(&rtt_ms), "loopback round trip {rtt_ms} ms");
    assert!(stdout.contains("the ground planner leaves"), "{stdout}");
    assert_eq!(result["collisions"], 0);
}
