//! Benchmark: pose round trip between two processes over Zenoh on loopback, through the typed bus and
//! through bare Zenoh put/subscribe of the same bytes, in one run. Prints p50/p99 latency and delivered
//! messages per second for both, and the typed bus's overhead.
//!
//! With `--keys-dir DIR` (a fleet from `uav-ground keys init`, with `ground` and `uav1`) it also runs the
//! typed bus over mutual TLS on QUIC, the secure default, and prints what the security costs.
//!
//! `bus-latency [--samples N] [--burst N] [--keys-dir DIR]`; the echo side is this binary re-run as
//! `bus-latency echo`.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use uav_protocol::clock::Stopwatch;
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{Header, PoseStamped};
use uav_protocol::security::Transport;
use uav_protocol::testing::{free_tcp_endpoint, free_udp_port, loopback_config_as};
use uav_protocol::{Bus, codec};
use zenoh::qos::{CongestionControl, Priority};

#[derive(Debug, Parser)]
#[command(about = "Pose round trip over Zenoh: typed bus vs bare zenoh")]
struct Cli {
    /// Sequential round trips per mode.
    #[arg(long, default_value_t = 5000)]
    samples: usize,
    /// Poses in the pipelined throughput run per mode.
    #[arg(long, default_value_t = 20000)]
    burst: usize,
    /// A fleet's keys: also measure the typed bus over mutual TLS (QUIC), as `ground` and `uav1`.
    #[arg(long = "keys-dir", value_name = "DIR")]
    keys: Option<PathBuf>,
    #[command(subcommand)]
    role: Option<Role>,
}

#[derive(Debug, Subcommand)]
enum Role {
    /// Echo every pose back (run by the benchmark itself).
    Echo {
        #[arg(long)]
        connect: String,
        #[arg(long)]
        mode: Mode,
        #[arg(long = "keys-dir")]
        keys: Option<PathBuf>,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
enum Mode {
    Typed,
    Bare,
}

/// Poses in flight during the throughput run: within every latest-wins queue, so nothing is dropped.
const WINDOW: usize = 2;
// Bare Zenoh uses keys of its own so its subscribers never see the typed run's samples.
const PING: &str = "bench/bare/ping";
const PONG: &str = "bench/bare/pong";
/// The echo answers as drone 1 (`uav1`): access control lets a drone speak only for its own keys.
const ECHO_ID: &str = "1";

fn id(s: &str) -> Id {
    Id::new(s).expect("static id")
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.role {
        Some(Role::Echo { connect, mode, keys }) => echo(&connect, mode, keys.as_deref()).await,
        None => {
            // Rounds alternate the modes so machine noise and warm-up hit all alike.
            let (mut typed, mut bare, mut secure) = (Vec::new(), Vec::new(), Vec::new());
            let (samples, burst) = (cli.samples / ROUNDS, cli.burst / ROUNDS);
            for _ in 0..ROUNDS {
                typed.push(measure(Mode::Typed, None, samples, burst).await?);
                bare.push(measure(Mode::Bare, None, samples, burst).await?);
                if let Some(keys) = &cli.keys {
                    secure.push(measure(Mode::Typed, Some(keys), samples, burst).await?);
                }
            }
            let (typed, bare) = (Figures::median(&typed), Figures::median(&bare));
            println!("{:<16} {:>10} {:>10} {:>14}", "mode", "p50 us", "p99 us", "poses/s");
            for (name, r) in [("typed tcp", &typed), ("bare tcp", &bare)] {
                println!("{name:<16} {:>10.1} {:>10.1} {:>14.0}", r.p50_us, r.p99_us, r.rate);
            }
            let cost = |a: &Figures, b: &Figures| {
                format!(
                    "p50 {:+.1}%, p99 {:+.1}%, rate {:+.1}%",
                    (a.p50_us / b.p50_us - 1.0) * 100.0,
                    (a.p99_us / b.p99_us - 1.0) * 100.0,
                    (a.rate / b.rate - 1.0) * 100.0
                )
            };
            if !secure.is_empty() {
                let secure = Figures::median(&secure);
                println!(
                    "{:<16} {:>10.1} {:>10.1} {:>14.0}",
                    "typed quic mtls", secure.p50_us, secure.p99_us, secure.rate
                );
                println!("mutual TLS (QUIC) against plain TCP: {}", cost(&secure, &typed));
            }
            println!("typed-bus overhead: {}", cost(&typed, &bare));
            Ok(())
        }
    }
}

/// The endpoint and the transport of a run: plain TCP, or mutual TLS on QUIC as `identity`.
fn transport(keys: Option<&Path>, identity: &str) -> Transport {
    match keys {
        Some(keys) => Transport::Secure { keys: keys.to_path_buf(), identity: identity.into() },
        None => Transport::Insecure,
    }
}

struct Figures {
    p50_us: f64,
    p99_us: f64,
    rate: f64,
}

/// Alternating rounds per mode.
const ROUNDS: usize = 5;

impl Figures {
    /// Per-figure median over rounds.
    fn median(rounds: &[Self]) -> Self {
        let med = |f: fn(&Self) -> f64| {
            let mut v: Vec<f64> = rounds.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        Self { p50_us: med(|r| r.p50_us), p99_us: med(|r| r.p99_us), rate: med(|r| r.rate) }
    }
}

fn pose(seq: u64) -> PoseStamped {
    PoseStamped { header: Header::new(seq, "world"), ..PoseStamped::default() }
}

/// A bare Zenoh publisher with the QoS the typed bus gives latest-wins keys, for a like-for-like run.
async fn bare_publisher(
    session: &zenoh::Session,
    key: &'static str,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::DataHigh)
        .express(true)
        .await
        .map_err(|e| anyhow::anyhow!(e))
}

async fn echo(connect: &str, mode: Mode, keys: Option<&Path>) -> anyhow::Result<()> {
    let bus = Bus::open(loopback_config_as(&[], &[connect.to_string()], &transport(keys, "uav1"))?).await?;
    match mode {
        Mode::Typed => {
            let sub = bus.subscriber(&keys::pose(&id("bench"))).await?;
            let mut publisher = bus.publisher(&keys::pose(&id(ECHO_ID))).await?;
            while let Ok(r) = tokio::time::timeout(Duration::from_secs(10), sub.recv()).await {
                publisher.put(&r?.msg).await?;
            }
        }
        Mode::Bare => {
            let session = bus.session().ok_or_else(|| anyhow::anyhow!("not a Zenoh bus"))?;
            let sub = session.declare_subscriber(PING).await.map_err(|e| anyhow::anyhow!(e))?;
            let publisher = bare_publisher(session, PONG).await?;
            while let Ok(Ok(sample)) = tokio::time::timeout(Duration::from_secs(10), sub.recv_async()).await {
                publisher.put(sample.payload().clone()).await.map_err(|e| anyhow::anyhow!(e))?;
            }
        }
    }
    Ok(())
}

async fn measure(mode: Mode, keys: Option<&Path>, samples: usize, burst: usize) -> anyhow::Result<Figures> {
    let endpoint = match keys {
        Some(_) => format!("quic/127.0.0.1:{}", free_udp_port()?),
        None => free_tcp_endpoint()?,
    };
    let config = loopback_config_as(std::slice::from_ref(&endpoint), &[], &transport(keys, "ground"))?;
    let bus = Bus::open(config).await?;
    let mode_arg = if mode == Mode::Typed { "typed" } else { "bare" };
    let mut echo = tokio::process::Command::new(std::env::current_exe()?);
    echo.args(["echo", "--connect", &endpoint, "--mode", mode_arg]);
    if let Some(keys) = keys {
        echo.arg("--keys-dir").arg(keys);
    }
    let mut child = echo.stdin(Stdio::null()).kill_on_drop(true).spawn()?;
    let session = bus.session().ok_or_else(|| anyhow::anyhow!("not a Zenoh bus"))?.clone();
    let typed_sub = bus.subscriber(&keys::pose(&id(ECHO_ID))).await?;
    let mut typed_pub = bus.publisher(&keys::pose(&id("bench"))).await?;
    let bare_sub = session.declare_subscriber(PONG).await.map_err(|e| anyhow::anyhow!(e))?;
    let bare_pub = bare_publisher(&session, PING).await?;
    let bytes = codec::encode(&pose(0))?;
    let send =
        async |typed_pub: &mut uav_protocol::bus::Publisher<PoseStamped>, seq: u64| -> anyhow::Result<()> {
            match mode {
                Mode::Typed => typed_pub.put(&pose(seq)).await?,
                Mode::Bare => bare_pub.put(bytes.clone()).await.map_err(|e| anyhow::anyhow!(e))?,
            }
            Ok(())
        };
    let recv = async || -> anyhow::Result<()> {
        match mode {
            Mode::Typed => drop(typed_sub.recv().await?),
            Mode::Bare => drop(bare_sub.recv_async().await.map_err(|e| anyhow::anyhow!(e))?),
        }
        Ok(())
    };
    // Wait until the echo answers (bounded).
    let mut up = false;
    for _ in 0..100 {
        send(&mut typed_pub, 0).await?;
        if tokio::time::timeout(Duration::from_millis(100), recv()).await.is_ok() {
            up = true;
            break;
        }
    }
    anyhow::ensure!(up, "echo process did not answer");
    // Late answers to the start-up probes would overfill the small latest-wins queues: drain them.
    while tokio::time::timeout(Duration::from_millis(100), recv()).await.is_ok() {}
    let mut rtts_us = Vec::with_capacity(samples);
    for seq in 0..samples {
        let watch = Stopwatch::start();
        send(&mut typed_pub, seq as u64).await?;
        if tokio::time::timeout(Duration::from_secs(1), recv()).await.is_ok() {
            rtts_us.push(watch.elapsed().as_secs_f64() * 1e6);
        }
    }
    // Throughput: pipelined with at most WINDOW poses in flight, so neither side's latest-wins
    // queue overflows and both modes carry the same load.
    let watch = Stopwatch::start();
    let (mut sent, mut delivered) = (0usize, 0usize);
    let mut losses = 0usize;
    while delivered < burst && losses < 20 {
        while sent < burst && sent - delivered < WINDOW {
            send(&mut typed_pub, sent as u64).await?;
            sent += 1;
        }
        if tokio::time::timeout(Duration::from_millis(500), recv()).await.is_err() {
            // A dropped pose: forget it and keep the window moving.
            sent = sent.saturating_sub(1).max(delivered);
            losses += 1;
            continue;
        }
        delivered += 1;
    }
    let rate = delivered as f64 / watch.elapsed().as_secs_f64();
    child.kill().await.ok();
    drop(bus);
    rtts_us.sort_by(f64::total_cmp);
    anyhow::ensure!(!rtts_us.is_empty(), "no round trip completed");
    let pct = |p: f64| rtts_us[((rtts_us.len() - 1) as f64 * p) as usize];
    Ok(Figures { p50_us: pct(0.5), p99_us: pct(0.99), rate })
}
