//! `uav-sim`: the simulated vehicle and its sensors.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use uav_autonomy::world::World;
use uav_protocol::Bus;
use uav_protocol::cli::{CommonArgs, exit_code, init_logging, shutdown_signal};
use uav_protocol::config::{check_range, load_validated};
use uav_sim::Simulation;
use uav_sim::config::{MAX_VEHICLES, RawSimConfig, SPEED_RANGE};

/// Simulates the inspection drone's world: vehicles that speak MAVLink as PX4 SITL does (onboard link
/// to udp 14540+i, GCS link to 14550), simulation time on sim/clock and ground truth on sim/truth/**.
/// Runs until Ctrl-C or SIGTERM.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// World file in the shared schema (config/worlds/*.json).
    #[arg(long, value_name = "FILE")]
    world: PathBuf,
    /// Simulated seconds per real second (overrides clock.speed).
    #[arg(long, value_name = "X")]
    speed: Option<f64>,
    /// Autopilot sensor profile: gps (PX4 SITL) or vio (indoor: no global position until an origin is
    /// set) (overrides physics.profile).
    #[arg(long, value_name = "PROFILE")]
    profile: Option<uav_sim::px4::Profile>,
    /// Number of vehicles, each a PX4 instance with its own ports and id (overrides physics.vehicles).
    #[arg(long, value_name = "N")]
    vehicles: Option<u32>,
    /// UDP port the onboard link sends to, where the companion listens (PX4's `-o`, default 14540;
    /// instance i uses PORT+i) (overrides mavlink.onboard_remote_port).
    #[arg(long, value_name = "PORT")]
    mavlink_port: Option<u16>,
    /// Do not render or publish camera images (overrides cameras.enabled).
    #[arg(long)]
    no_cameras: bool,
    /// RGB frames per simulated second (overrides cameras.rgb.rate_hz; 0.1..=120).
    #[arg(long, value_name = "HZ")]
    rgb_rate: Option<f64>,
    /// Do not run the GCS link (to 14550) (overrides mavlink.gcs_link).
    #[arg(long)]
    no_gcs_link: bool,
    /// Fault schedule (TOML: [[fault]] at_s, kind, ...; see the uav-sim docs).
    #[arg(long, value_name = "FILE")]
    faults: Option<PathBuf>,
    /// Spawn point (x,y on the floor, m) of each vehicle in order, repeatable: one per vehicle gives
    /// each its own; vehicles without one follow vehicle 0 at vehicle.spacing_m (overrides
    /// vehicle.spawn for vehicle 0).
    #[arg(long, value_name = "X,Y", value_parser = |s: &str| uav_protocol::cli::parse_numbers::<2>(s, "X,Y"), allow_negative_numbers = true)]
    spawn: Vec<[f64; 2]>,
    /// Seed of every random process (overrides physics.seed).
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// ROS domain in which the simulator shows ROS 2 its time as `/clock` (node `/uav_sim`, as
    /// rmw_zenoh does; for `use_sim_time`: every stamp is simulation time).
    #[arg(long, value_name = "ID", default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=232))]
    ros2_domain: u32,
    /// Do not show `/clock` to ROS 2.
    #[arg(long)]
    no_ros2: bool,
}

#[tokio::main]
async fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    exit_code("uav-sim", run(cli).await)
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let mut config = load_validated::<RawSimConfig>(cli.common.config.as_deref())?;
    if let Some(speed) = cli.speed {
        config.speed = check_range("--speed", "--speed", speed, SPEED_RANGE.0, SPEED_RANGE.1)?;
    }
    if let Some(profile) = cli.profile {
        config.profile = profile;
    }
    if let Some(n) = cli.vehicles {
        let max = f64::from(MAX_VEHICLES);
        config.vehicles = check_range("--vehicles", "--vehicles", f64::from(n), 1.0, max)? as u32;
    }
    if let Some(port) = cli.mavlink_port {
        config.mavlink.onboard_remote_port = port;
        // A fixed local port would clash with a PX4 SITL or another simulator on the same machine.
        config.mavlink.onboard_local_port = 0;
    }
    if let (Some(hz), Some(cams)) = (cli.rgb_rate, config.cameras.as_mut()) {
        if !(0.1..=120.0).contains(&hz) {
            anyhow::bail!("--rgb-rate {hz}: must be within 0.1..=120 frames per simulated second");
        }
        cams.rgb.rate_hz = hz;
    }
    if cli.no_cameras {
        config.cameras = None;
    }
    if cli.no_gcs_link {
        config.mavlink.gcs_link = false;
    }
    if cli.spawn.len() > config.vehicles as usize {
        anyhow::bail!("--spawn: {} spawn points for {} vehicle(s)", cli.spawn.len(), config.vehicles);
    }
    config.spawns = cli.spawn;
    if let Some(seed) = cli.seed {
        config.seed = seed;
    }
    let world = World::load(&cli.world)?;
    let mut sim = Simulation::new(world, &config)?;
    if let Some(path) = &cli.faults {
        sim.set_faults(load_validated::<uav_sim::faults::RawFaults>(Some(path))?);
    }
    let bus = Bus::open(cli.common.zenoh_config(uav_protocol::security::SIM)?).await?;
    let shutdown = shutdown_signal();
    let face =
        (!cli.no_ros2).then(|| tokio::spawn(clock_face(bus.clone(), cli.ros2_domain, shutdown.clone())));
    let end = uav_sim::run(sim, &config, &bus, shutdown).await;
    if let Some(face) = face {
        face.abort();
    }
    bus.close().await?;
    let end_ns = end?;
    tracing::info!("simulation ended at t = {:.2} s", uav_protocol::clock::ns_to_secs(end_ns));
    Ok(())
}

/// `sim/clock` as ROS 2's `/clock` (the same bytes), with rclcpp's clock QoS: best effort, keep last 1.
async fn clock_face(bus: Bus, domain: u32, shutdown: tokio::sync::watch::Receiver<bool>) {
    use uav_protocol::msg::{Clock, Message};
    use uav_protocol::rmw_zenoh::{Distro, Qos};
    use uav_protocol::ros2::{FaceConfig, Topic, serve};
    let config = FaceConfig { domain, distro: Distro::Jazzy, namespace: "/".into(), node: "uav_sim".into() };
    let clock = Topic {
        key: uav_protocol::keys::sim_clock().as_str().to_string(),
        name: "/clock".into(),
        type_name: Clock::TYPE_NAME,
        qos: Qos { reliable: false, transient_local: false, depth: 1 },
        derive: None,
    };
    if let Err(e) = serve(&bus, &config, vec![clock], Vec::new(), shutdown).await {
        tracing::warn!("no /clock for ROS 2: {e}");
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_subcommand_is_well_formed_beside_the_common_arguments() {
        use clap::CommandFactory as _;
        super::Cli::command().debug_assert();
    }
}
