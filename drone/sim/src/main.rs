//! `uav-sim`: the simulated vehicle and its sensors.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use uav_autonomy::world::World;
use uav_protocol::Bus;
use uav_protocol::cli::{CommonArgs, exit_code, init_logging, shutdown_signal};
use uav_protocol::config::{check_range, load_validated};
use uav_sim::config::{RawSimConfig, SPEED_RANGE};

/// Simulates the inspection drone's world and publishes simulation time on sim/clock; runs until
/// Ctrl-C or SIGTERM.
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
    let world = World::load(&cli.world)?;
    let bus = Bus::open(cli.common.zenoh_config()?).await?;
    let end = uav_sim::run(&world, &config, &bus, shutdown_signal()).await;
    bus.close().await?;
    let end_ns = end?;
    tracing::info!("simulation ended at t = {:.2} s", uav_protocol::clock::ns_to_secs(end_ns));
    Ok(())
}
