//! A ROS 2 peer that checks the drone's ROS 2 face with `ros2-client` (an rmw_zenoh client written
//! apart from ours): it connects to the Zenoh network, waits until its graph shows the drone's node
//! and topics, reads poses and `/tf` with their attachments, checks each sender's GID against the
//! liveliness token that announced it, calls the mission services it is asked to, and prints one
//! JSON report. Exit status 0 only if every check passed. Every wait is bounded.
//!
//! `uav-ros2-peer --connect tcp/127.0.0.1:7447 --namespace /uav1 [--domain 0] [--timeout-s 60]
//! [--call start,hold,resume,land] [--airborne-m 0.8]`

// A peer from outside the system: its deadlines are the wall clock's, not a node's Clock.
#![allow(clippy::disallowed_methods)]

use std::process::ExitCode;
use std::thread::sleep;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ros2_client::zenoh::{Context, ContextOptions, Node};
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile, ServiceTypeName};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use zenoh::Wait;

/// `RIHS01` of `geometry_msgs/msg/PoseStamped`, as rmw_zenoh's design document gives it.
const POSE_STAMPED_HASH: &str = "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8";

#[derive(Debug, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}
#[derive(Debug, Deserialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}
#[derive(Debug, Deserialize)]
struct Point {
    x: f64,
    y: f64,
    z: f64,
}
#[derive(Debug, Deserialize)]
struct Quaternion {
    _x: f64,
    _y: f64,
    _z: f64,
    _w: f64,
}
#[derive(Debug, Deserialize)]
struct Pose {
    position: Point,
    _orientation: Quaternion,
}
#[derive(Debug, Deserialize)]
struct PoseStamped {
    header: Header,
    pose: Pose,
}
#[derive(Debug, Deserialize)]
struct Transform {
    _translation: Point,
    _rotation: Quaternion,
}
#[derive(Debug, Deserialize)]
struct TransformStamped {
    header: Header,
    child_frame_id: String,
    _transform: Transform,
}
#[derive(Debug, Deserialize)]
struct TfMessage {
    transforms: Vec<TransformStamped>,
}
#[derive(Debug, Deserialize)]
struct Clock {
    clock: Time,
}
#[derive(Debug, Serialize)]
struct TriggerRequest {
    structure_needs_at_least_one_member: u8,
}
#[derive(Debug, Deserialize)]
struct TriggerResponse {
    success: bool,
    message: String,
}

struct Args {
    connect: String,
    namespace: String,
    domain: u16,
    timeout: Duration,
    calls: Vec<String>,
    airborne_m: f64,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        connect: String::new(),
        namespace: "/uav1".into(),
        domain: 0,
        timeout: Duration::from_secs(60),
        calls: Vec::new(),
        airborne_m: 0.8,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--connect" => args.connect = value()?,
            "--namespace" => args.namespace = value()?,
            "--domain" => args.domain = value()?.parse().map_err(|e| format!("--domain: {e}"))?,
            "--timeout-s" => {
                args.timeout = Duration::from_secs(value()?.parse().map_err(|e| format!("--timeout-s: {e}"))?)
            }
            "--call" => args.calls = value()?.split(',').map(str::to_string).collect(),
            "--airborne-m" => args.airborne_m = value()?.parse().map_err(|e| format!("--airborne-m: {e}"))?,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if args.connect.is_empty() {
        return Err("--connect ENDPOINT is required".into());
    }
    Ok(args)
}

fn context(args: &Args) -> Result<Context, String> {
    let mut config = zenoh::Config::default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| format!("{k}: {e}"));
    set(&mut config, "mode", "\"peer\"")?;
    set(&mut config, "connect/endpoints", &format!("[\"{}\"]", args.connect))?;
    set(&mut config, "listen/endpoints", "[\"tcp/127.0.0.1:0\"]")?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    Context::with_options(ContextOptions::new().domain_id(args.domain).zenoh_config(config))
        .map_err(|e| format!("open context: {e}"))
}

/// Polls `f` every 100 ms until it gives a value or `deadline` passes.
fn until<T>(deadline: Instant, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        sleep(Duration::from_millis(100));
    }
}

/// Every `@ros2_lv` token of the domain, as the raw Zenoh session sees them.
fn tokens(ctx: &Context, domain: u16) -> Vec<String> {
    let Ok(replies) = ctx.session().liveliness().get(format!("@ros2_lv/{domain}/**")).wait() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            out.push(sample.key_expr().as_str().to_string());
        }
    }
    out.sort();
    out
}

fn unix_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64)
}

fn run(
    args: &Args,
    report: &mut serde_json::Map<String, Value>,
    failures: &mut Vec<String>,
) -> Result<(), String> {
    let deadline = Instant::now() + args.timeout;
    let ctx = context(args)?;
    let node = ctx
        .new_node(
            NodeName::new("/ros2_peer", "checker").map_err(|e| e.to_string())?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| format!("create node: {e}"))?;
    let drone = format!("{}/drone", args.namespace);
    let pose_topic = format!("{}/pose", args.namespace);
    // The graph: the drone's node and its pose publisher.
    let seen = until(deadline, || {
        (ctx.node_names().contains(&drone) && ctx.publisher_count(&pose_topic) > 0).then_some(())
    });
    report.insert("nodes".into(), json!(ctx.node_names()));
    if seen.is_none() {
        failures.push(format!("the graph never showed node {drone} publishing {pose_topic}"));
        return Ok(());
    }
    let all = tokens(&ctx, args.domain);
    let of_drone: Vec<&String> =
        all.iter().filter(|t| t.contains(&format!("/{}/drone", mangle(&args.namespace)))).collect();
    report.insert("tokens".into(), json!(of_drone));
    let pose_token = of_drone
        .iter()
        .find(|t| {
            t.split('/').nth(5) == Some("MP") && t.split('/').nth(9) == Some(mangle(&pose_topic).as_str())
        })
        .map(|t| t.to_string());
    let Some(pose_token) = pose_token else {
        failures.push(format!("no publisher token for {pose_topic}"));
        return Ok(());
    };
    let chunks: Vec<&str> = pose_token.split('/').collect();
    if chunks.len() != 13
        || chunks[10] != "geometry_msgs::msg::dds_::PoseStamped_"
        || chunks[11] != POSE_STAMPED_HASH
    {
        failures.push(format!("the pose token names the wrong type or hash: {pose_token}"));
    }
    for topic in ["pose", "odom", "camera/image", "camera/camera_info", "map/cloud", "mission/status"] {
        let name = format!("{}/{topic}", args.namespace);
        if ctx.publisher_count(&name) == 0 {
            failures.push(format!("no publisher of {name} in the graph"));
        }
    }
    for topic in ["/tf", "/tf_static"] {
        if ctx.publisher_count(topic) == 0 {
            failures.push(format!("no publisher of {topic} in the graph"));
        }
    }
    pose_checks(args, &node, &pose_token, deadline, report, failures)?;
    tf_check(args, &node, deadline, report, failures)?;
    clock_check(&node, deadline, report, failures)?;
    calls(args, &node, deadline, report, failures)
}

/// A subscription of `namespace`/`name`, of ROS 2 type `(package, type)`, with the default QoS.
fn subscribe<M: serde::de::DeserializeOwned>(
    node: &Node,
    namespace: &str,
    name: &str,
    (package, type_name): (&str, &str),
) -> Result<ros2_client::zenoh::Subscription<M>, String> {
    let topic = node.create_topic(
        &Name::new(namespace, name).map_err(|e| e.to_string())?,
        MessageTypeName::new(package, type_name),
        &QosProfile::subscription_default(),
    );
    node.create_subscription::<M>(&topic, None).map_err(|e| format!("subscribe to {name}: {e}"))
}

fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

fn pose_checks(
    args: &Args,
    node: &Node,
    pose_token: &str,
    deadline: Instant,
    report: &mut serde_json::Map<String, Value>,
    failures: &mut Vec<String>,
) -> Result<(), String> {
    let sub = subscribe::<PoseStamped>(node, &args.namespace, "pose", ("geometry_msgs", "PoseStamped"))?;
    let mut samples = Vec::new();
    until(deadline, || {
        while let Ok(Some((pose, info))) = sub.try_take() {
            samples.push((pose, info));
        }
        (samples.len() >= 5).then_some(())
    });
    let expected_gid = xxhash_rust::xxh3::xxh3_128(pose_token.as_bytes()).to_le_bytes();
    let sequences: Vec<i64> = samples.iter().map(|(_, i)| i.sequence_number()).collect();
    let gids_match = samples.iter().all(|(_, i)| i.publisher_gid().to_bytes16() == expected_gid);
    let now = unix_ns();
    let fresh = samples
        .iter()
        .all(|(_, i)| i.source_timestamp().is_some_and(|t| (t.to_nanos() - now).abs() < 60_000_000_000));
    let last = samples.last().map(|(p, _)| {
        json!({"frame_id": p.header.frame_id, "stamp_s": p.header.stamp.sec as f64 + p.header.stamp.nanosec as f64 * 1e-9,
               "position": [p.pose.position.x, p.pose.position.y, p.pose.position.z]})
    });
    report.insert(
        "pose".into(),
        json!({"samples": samples.len(), "sequences": sequences, "gid_matches_token": gids_match,
               "source_timestamps_fresh": fresh, "last": last}),
    );
    if samples.len() < 5 {
        failures.push(format!("{} poses where 5 were awaited", samples.len()));
    }
    if !sequences.windows(2).all(|w| w[1] > w[0]) {
        failures.push(format!("pose sequence numbers do not increase: {sequences:?}"));
    }
    if !gids_match {
        failures.push("a pose's GID is not XXH3-128 of its publisher's token".into());
    }
    if !fresh {
        failures.push("a pose's source timestamp is not within a minute of now".into());
    }
    if samples.iter().any(|(p, _)| p.header.frame_id != "world") {
        failures.push("a pose is not in the world frame".into());
    }
    Ok(())
}

fn tf_check(
    args: &Args,
    node: &Node,
    deadline: Instant,
    report: &mut serde_json::Map<String, Value>,
    failures: &mut Vec<String>,
) -> Result<(), String> {
    let sub = subscribe::<TfMessage>(node, "/", "tf", ("tf2_msgs", "TFMessage"))?;
    let body = format!("{}/base_link", args.namespace.trim_start_matches('/'));
    let tf = until(deadline, || match sub.try_take() {
        Ok(Some((tf, _))) => tf.transforms.into_iter().find(|t| t.child_frame_id == body),
        _ => None,
    });
    report.insert(
        "tf".into(),
        json!(tf.as_ref().map(|t| [t.header.frame_id.clone(), t.child_frame_id.clone()])),
    );
    if tf.is_none() {
        failures.push(format!("no /tf from world to {body}"));
    }
    Ok(())
}

/// The simulator's time on `/clock`, for `use_sim_time`: it advances.
fn clock_check(
    node: &Node,
    deadline: Instant,
    report: &mut serde_json::Map<String, Value>,
    failures: &mut Vec<String>,
) -> Result<(), String> {
    let sub = subscribe::<Clock>(node, "/", "clock", ("rosgraph_msgs", "Clock"))?;
    let mut times = Vec::new();
    until(deadline, || {
        while let Ok(Some((c, _))) = sub.try_take() {
            times.push(c.clock.sec as f64 + c.clock.nanosec as f64 * 1e-9);
        }
        (times.len() >= 3).then_some(())
    });
    report.insert("clock_s".into(), json!(times.iter().take(3).collect::<Vec<_>>()));
    if times.len() < 3 || !times.windows(2).all(|w| w[1] > w[0]) {
        failures.push(format!("/clock does not advance: {times:?}"));
    }
    Ok(())
}

fn calls(
    args: &Args,
    node: &Node,
    deadline: Instant,
    report: &mut serde_json::Map<String, Value>,
    failures: &mut Vec<String>,
) -> Result<(), String> {
    let mut answers = serde_json::Map::new();
    for name in &args.calls {
        if name == "hold" && !airborne(args, node, deadline)? {
            failures.push(format!("not airborne ({} m) before the hold", args.airborne_m));
        }
        let client = node
            .create_client::<TriggerRequest, TriggerResponse>(
                &Name::new(&args.namespace, name).map_err(|e| e.to_string())?,
                &ServiceTypeName::new("std_srvs", "Trigger"),
            )
            .map_err(|e| format!("client {name}: {e}"))?;
        // A fresh client may ask before the route to the server is known: ask again until the deadline.
        let response =
            until(deadline, || client.call(TriggerRequest { structure_needs_at_least_one_member: 0 }).ok());
        match response {
            Some(r) => {
                if !r.success {
                    failures.push(format!("{name} refused: {}", r.message));
                }
                answers.insert(name.clone(), json!({"success": r.success, "message": r.message}));
            }
            None => failures.push(format!("no answer to {name}")),
        }
        sleep(Duration::from_secs(1));
    }
    report.insert("calls".into(), Value::Object(answers));
    Ok(())
}

/// Waits until the drone's pose is above `--airborne-m`.
fn airborne(args: &Args, node: &Node, deadline: Instant) -> Result<bool, String> {
    let sub = subscribe::<PoseStamped>(node, &args.namespace, "pose", ("geometry_msgs", "PoseStamped"))?;
    Ok(until(deadline, || match sub.try_take() {
        Ok(Some((p, _))) => (p.pose.position.z > args.airborne_m).then_some(()),
        _ => None,
    })
    .is_some())
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("uav-ros2-peer: {e}");
            return ExitCode::from(2);
        }
    };
    let mut report = serde_json::Map::new();
    let mut failures = Vec::new();
    if let Err(e) = run(&args, &mut report, &mut failures) {
        failures.push(e);
    }
    report.insert("failures".into(), json!(failures));
    println!("{}", Value::Object(report));
    if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) }
}
