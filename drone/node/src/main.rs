//! `uav-drone`: the onboard process.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use uav_drone::config::{NodeKind, RawDroneConfig, check_nodes};
use uav_protocol::cli::{CommonArgs, exit_code, init_logging, shutdown_signal};
use uav_protocol::config::load_validated;
use uav_protocol::{Bus, Clock};

/// The onboard process of the inspection drone: hosts its nodes over Zenoh.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the onboard nodes until Ctrl-C or SIGTERM; the drone is visible as uav/<id>/alive.
    Run {
        /// Comma-separated nodes to host (default: the config file's `nodes`).
        #[arg(long, value_delimiter = ',', value_enum)]
        nodes: Vec<NodeKind>,
        /// Follow simulation time published on sim/clock instead of the wall clock.
        #[arg(long)]
        sim_time: bool,
        /// MAVLink URL of the autopilot (overrides fc.url), e.g. udpin://0.0.0.0:14540 or
        /// serial:///dev/ttyACM0:921600.
        #[arg(long, value_name = "URL")]
        fc_url: Option<String>,
        /// World file of the mission area: its bounds are the geofence for setpoints, the planner's
        /// flight volume and the mission's exploration points.
        #[arg(long, value_name = "FILE")]
        world: Option<std::path::PathBuf>,
        /// This drone's area of the world when several share it (`uav-ground demo --drones N`
        /// gives each one): the strip it owns, its flight bounds that strip less a gap beside each
        /// neighbour; it explores the points and inspects the markers in it.
        #[arg(long, value_name = "XMIN,YMIN,XMAX,YMAX", value_parser = |s: &str| uav_protocol::cli::parse_numbers::<4>(s, "XMIN,YMIN,XMAX,YMAX"),
              allow_negative_numbers = true, requires = "world")]
        area: Option<[f64; 4]>,
    },
    /// Plan one path offline (RRT* under a time budget) in a world file or a .bt map.
    Plan(uav_drone::plan_tool::PlanArgs),
    /// Detect markers in image files: one JSON line per image (ids, corners, poses with --camera).
    Detect(uav_drone::detect_tool::DetectArgs),
    /// The occupancy map offline: build an OctoMap .bt from PCD scans, or describe one.
    #[command(subcommand)]
    Map(MapCommand),
}

#[derive(Debug, Subcommand)]
enum MapCommand {
    /// Insert PCD scans in order (points in the sensor frame, VIEWPOINT the sensor pose in the
    /// world, as PCL writes them) and write the map as an OctoMap .bt file.
    Build {
        /// Voxel edge, m.
        #[arg(long, default_value_t = 0.1)]
        resolution: f64,
        /// Rays beyond this clear free space up to it and insert no hit, m (negative: no limit).
        #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
        max_range: f64,
        /// Walk every point's ray, as OctoMap does (exact labels), instead of one per endpoint
        /// sub-voxel (several times faster, 99.9% alike).
        #[arg(long)]
        every_ray: bool,
        /// Output .bt file.
        #[arg(long, value_name = "FILE")]
        out: std::path::PathBuf,
        /// Scans (.pcd, ascii or binary).
        #[arg(required = true, value_name = "SCAN.pcd")]
        scans: Vec<std::path::PathBuf>,
    },
    /// Print a .bt map's resolution, voxel counts, free and occupied volume and bounds.
    Info {
        /// The map.
        map: std::path::PathBuf,
    },
}

#[tokio::main]
async fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    exit_code("uav-drone", run(cli).await)
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let config = load_validated::<RawDroneConfig>(cli.common.config.as_deref())?;
    let (nodes, sim_time, world, area, fc_url) = match cli.command {
        Command::Run { nodes, sim_time, world, area, fc_url } => (nodes, sim_time, world, area, fc_url),
        Command::Map(MapCommand::Build { resolution, max_range, every_ray, out, scans }) => {
            let params = uav_autonomy::map::MapParams {
                resolution_m: resolution,
                max_range_m: max_range,
                every_ray,
                ..config.mapping.map.clone()
            };
            let map = uav_drone::map_tool::build(params, &scans, &out)?;
            println!("{}wrote {}", uav_drone::map_tool::info(&map), out.display());
            return Ok(());
        }
        Command::Detect(args) => {
            uav_drone::detect_tool::run(&args, std::io::stdout().lock())?;
            return Ok(());
        }
        Command::Plan(args) => {
            let planned = uav_drone::plan_tool::run(&args)?;
            print!("{}", planned.printed);
            // The printout went out first: a script sees the status and the path it has.
            return planned.failure.map_or(Ok(()), |why| Err(anyhow::anyhow!(why)));
        }
        Command::Map(MapCommand::Info { map }) => {
            print!("{}", uav_drone::map_tool::info(&uav_drone::map_tool::read(&map)?));
            return Ok(());
        }
    };
    let mut config = config;
    if let Some(url) = fc_url {
        uav_fc::link::check_url(&url)?;
        config.fc.url = url;
    }
    let workspace = match world {
        Some(path) => {
            let world = uav_autonomy::world::World::load(&path)?;
            let area = match area {
                Some([x0, y0, x1, y1]) => uav_autonomy::fleet::Area::new(&world.bounds, [x0, y0], [x1, y1])
                    .map_err(|e| anyhow::anyhow!("--area: {e}"))?,
                None => uav_autonomy::fleet::Area::whole(&world.bounds),
            };
            Some(uav_drone::Workspace { world, area })
        }
        None => None,
    };
    let nodes =
        if nodes.is_empty() { config.nodes.clone() } else { check_nodes("--nodes", "--nodes", &nodes)? };
    let member = uav_protocol::security::drone_identity(cli.common.id.as_str());
    // Secure by default on the autopilot link too: the drone's MAVLink signing key from its keys
    // folder, unless drone.toml names one (in-memory links never leave the process).
    if config.fc.signing_key.is_none() && !config.fc.url.starts_with("memory://") {
        let transport = cli.common.transport(&member);
        if let Some(hex) = uav_protocol::security::mavlink_key(&transport)? {
            let key = uav_fc::wire::parse_signing_key(&hex).map_err(|e| {
                anyhow::anyhow!(
                    "the MAVLink signing key of `{member}` in {}: {e}",
                    cli.common.keys_dir().display()
                )
            })?;
            config.fc.signing_key = Some(key);
        }
    }
    let bus = Bus::open(cli.common.zenoh_config(&member)?).await?;
    let clock = if sim_time { bus.sim_clock().await? } else { Clock::real() };
    let result = uav_drone::run(
        cli.common.id.clone(),
        &config,
        &nodes,
        workspace,
        bus.clone(),
        clock,
        shutdown_signal(),
    )
    .await;
    bus.close().await?;
    Ok(result?)
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_subcommand_is_well_formed_beside_the_common_arguments() {
        use clap::CommandFactory as _;
        super::Cli::command().debug_assert();
    }
}
