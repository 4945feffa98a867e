//! `ros2-face-bench`: what the drone's ROS 2 face costs. A "drone" Zenoh session publishes the
//! drone's keys at the key table's rates (the colour camera at `--rgb-hz`, the demo's 5) with payloads
//! of the real sizes (640x480 rgb8, 424x240 16UC1 depth, a 10,000-point map cloud) for `--seconds`,
//! three times: the face off; on with no ROS 2 machine listening; on with a ROS 2 subscriber to every
//! topic (`<domain>/**`, as rviz2 plus `ros2 bag record -a` would be). The other end is a second
//! process (this binary again) connected on loopback, so each process's CPU is its own. Per case it
//! prints the drone process's CPU seconds per second, the bytes per second on the loopback interface
//! and what the ROS 2 side received.
//!
//! Usage: `cargo run --release -p uav-drone --bin ros2-face-bench -- [--seconds 10] [--rgb-hz 5]`.

use std::process::Stdio;
use std::time::Duration;

use anyhow::{Context, bail};
use tokio::sync::watch;
use uav_drone::nodes::ros2;
use uav_protocol::clock::Stopwatch;
use uav_protocol::keys::{self, Id, KeySpec};
use uav_protocol::msg::{
    CameraInfo, ExecutiveState, FcState, Health, Image, Message, MissionStatus, Odometry, PointCloud2,
    PoseStamped, TFMessage,
};
use uav_protocol::testing::{free_tcp_endpoint, loopback_config};
use uav_protocol::{Bus, Clock, codec};

const USAGE: &str = "usage: ros2-face-bench [--seconds 10] [--rgb-hz 5]";

/// Bytes the loopback interface has received so far.
fn loopback_bytes() -> u64 {
    let text = std::fs::read_to_string("/proc/net/dev").unwrap_or_default();
    text.lines()
        .find_map(|l| l.trim_start().strip_prefix("lo:"))
        .and_then(|rest| rest.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// One key's load: the key, its table row, its rate and one encoded sample.
struct Load {
    key: String,
    spec: &'static KeySpec,
    hz: f64,
    sample: Vec<u8>,
}

fn load(id: &Id, rgb_hz: f64) -> anyhow::Result<Vec<Load>> {
    fn row<T: Message>(key: &keys::Key<T>, hz: f64, msg: &T) -> anyhow::Result<Load> {
        Ok(Load { key: key.as_str().to_string(), spec: key.spec(), hz, sample: codec::encode(msg)? })
    }
    let image = |w: u32, h: u32, encoding: &str, bpp: u32| Image {
        width: w,
        height: h,
        encoding: encoding.into(),
        step: w * bpp,
        data: vec![7; (w * h * bpp) as usize],
        ..Image::default()
    };
    let cloud = PointCloud2 {
        width: 10_000,
        height: 1,
        point_step: 12,
        row_step: 120_000,
        data: vec![1; 120_000],
        ..PointCloud2::default()
    };
    Ok(vec![
        row(&keys::pose(id), keys::POSE.rate_hz, &PoseStamped::default())?,
        row(&keys::odom(id), keys::ODOM.rate_hz, &Odometry::default())?,
        row(&keys::fc_state(id), keys::FC_STATE.rate_hz, &FcState::default())?,
        row(&keys::rgb(id), rgb_hz, &image(640, 480, "rgb8", 3))?,
        row(&keys::rgb_info(id), keys::RGB_INFO.rate_hz, &CameraInfo::default())?,
        row(&keys::depth(id), keys::DEPTH.rate_hz, &image(424, 240, "16UC1", 2))?,
        row(&keys::depth_info(id), keys::DEPTH_INFO.rate_hz, &CameraInfo::default())?,
        row(&keys::map_cloud(id), keys::MAP_CLOUD.rate_hz, &cloud)?,
        row(&keys::tf_static(id), keys::TF_STATIC.rate_hz, &TFMessage::default())?,
        row(&keys::mission_status(id), keys::MISSION_STATUS.rate_hz, &MissionStatus::default())?,
        row(&keys::executive(id), keys::EXECUTIVE.rate_hz, &ExecutiveState::default())?,
        row(&keys::health(id), keys::HEALTH.rate_hz, &Health::default())?,
    ])
}

/// The ROS 2 side, in its own process: connects, subscribes to the domain if asked, and prints
/// `<samples> <bytes>` after `seconds`.
async fn peer(endpoint: &str, subscribe: bool, seconds: f64) -> anyhow::Result<()> {
    let bus = Bus::open(loopback_config(&[], &[endpoint.to_string()])?).await?;
    let session = bus.session().context("a Zenoh session")?;
    let (count, bytes) = (
        std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0)),
        std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0)),
    );
    let _sub = if subscribe {
        let (c, b) = (count.clone(), bytes.clone());
        Some(
            session
                .declare_subscriber("0/**")
                .callback(move |s| {
                    c.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    b.fetch_add(s.payload().len() as u64, std::sync::atomic::Ordering::Relaxed);
                })
                .await
                .map_err(|e| anyhow::anyhow!("subscribe: {e}"))?,
        )
    } else {
        None
    };
    tokio::time::sleep(uav_protocol::clock::duration_s(seconds)).await;
    println!(
        "{} {}",
        count.load(std::sync::atomic::Ordering::Relaxed),
        bytes.load(std::sync::atomic::Ordering::Relaxed)
    );
    Ok(())
}

struct Case {
    name: &'static str,
    face: bool,
    subscribe: bool,
}

async fn run_case(case: &Case, seconds: f64, rgb_hz: f64) -> anyhow::Result<()> {
    let endpoint = free_tcp_endpoint()?;
    let bus = Bus::open(loopback_config(std::slice::from_ref(&endpoint), &[])?).await?;
    let exe = std::env::current_exe()?;
    let child = tokio::process::Command::new(exe)
        .args([
            "--peer",
            &endpoint,
            "--subscribe",
            &case.subscribe.to_string(),
            "--seconds",
            &(seconds + 3.0).to_string(),
        ])
        .stdout(Stdio::piped())
        .spawn()?;
    let id = Id::new("1")?;
    let (stop, stopped) = watch::channel(false);
    let face = case
        .face
        .then(|| {
            let (bus, clock) = (bus.clone(), Clock::real());
            let config = ros2::face(&id, &ros2::RawRos2::default().validate("bench")?);
            let (topics, services) = (ros2::topics(&id), ros2::services(&id, &bus, &clock));
            anyhow::Ok(tokio::spawn(async move {
                uav_protocol::ros2::serve(&bus, &config, topics, services, stopped).await
            }))
        })
        .transpose()?;
    // The peer connects and, when it subscribes, its subscription reaches this session.
    tokio::time::sleep(Duration::from_secs(2)).await;
    let mut publishers = Vec::new();
    for Load { key, spec, hz, sample } in load(&id, rgb_hz)? {
        publishers.push((bus.raw_publisher(&key, spec.qos, spec.type_name).await?, hz, sample));
    }
    let (cpu0, lo0, watch) =
        (uav_protocol::proc_stats::process_cpu_s(std::process::id()), loopback_bytes(), Stopwatch::start());
    let mut tasks = tokio::task::JoinSet::new();
    for (publisher, hz, bytes) in publishers {
        tasks.spawn(async move {
            let mut tick = tokio::time::interval(uav_protocol::clock::duration_s(1.0 / hz));
            let until = Stopwatch::start();
            while until.elapsed().as_secs_f64() < seconds {
                tick.tick().await;
                let _ = publisher.put(bytes.clone()).await;
            }
        });
    }
    while tasks.join_next().await.is_some() {}
    let elapsed_s = watch.elapsed().as_secs_f64();
    let (cpu1, lo1) = (uav_protocol::proc_stats::process_cpu_s(std::process::id()), loopback_bytes());
    let out = child.wait_with_output().await?;
    let _ = stop.send(true);
    if let Some(face) = face {
        face.await??;
    }
    let heard = String::from_utf8_lossy(&out.stdout);
    let cpu = match (cpu0, cpu1) {
        (Some(a), Some(b)) => (b - a) / elapsed_s,
        _ => f64::NAN,
    };
    println!(
        "{:<34} drone CPU {:>5.1}% of a core, loopback {:>7.2} MB/s, ROS 2 side heard: {} (samples, bytes)",
        case.name,
        cpu * 100.0,
        (lo1 - lo0) as f64 / elapsed_s / 1e6,
        heard.trim()
    );
    Ok(())
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let (mut seconds, mut rgb_hz, mut peer_of, mut subscribe) = (10.0, 5.0, None, false);
    while let Some(flag) = args.next() {
        let mut value = || args.next().with_context(|| format!("{flag} needs a value\n{USAGE}"));
        match flag.as_str() {
            "--seconds" => seconds = value()?.parse()?,
            "--rgb-hz" => rgb_hz = value()?.parse()?,
            "--peer" => peer_of = Some(value()?),
            "--subscribe" => subscribe = value()?.parse()?,
            _ => bail!("unknown argument {flag}\n{USAGE}"),
        }
    }
    if !(seconds > 0.0 && rgb_hz > 0.0) {
        bail!("--seconds and --rgb-hz must be positive\n{USAGE}");
    }
    if let Some(endpoint) = peer_of {
        return peer(&endpoint, subscribe, seconds).await;
    }
    println!(
        "ros2-face-bench: {seconds} s per case, the drone's keys at the table's rates, rgb at {rgb_hz} Hz"
    );
    for case in [
        Case { name: "face off", face: false, subscribe: false },
        Case { name: "face on, no ROS 2 subscriber", face: true, subscribe: false },
        Case { name: "face on, ROS 2 subscribes to all", face: true, subscribe: true },
    ] {
        run_case(&case, seconds, rgb_hz).await?;
    }
    Ok(())
}
