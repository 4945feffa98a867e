//! `uav-ground`: the operator's side.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use uav_ground::config::RawGroundConfig;
use uav_ground::{demo, status};
use uav_protocol::Bus;
use uav_protocol::cli::{CommonArgs, exit_code, init_logging};
use uav_protocol::config::load_validated;

/// Ground station of the inspection drones: status, mission control, recording, viewing, demo.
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
    /// List every drone on the network (from liveliness) with its latest mode, mission and health.
    Status {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Start the simulator and a drone on loopback, fly the exploration mission, stop them.
    Demo {
        /// World file in the shared schema.
        #[arg(long, value_name = "FILE", default_value = "config/worlds/plant_20x10.json")]
        world: PathBuf,
        /// Simulation speed-up (the plant's mission is about 330 simulated seconds).
        #[arg(long, value_name = "X", default_value_t = 5.0)]
        speed: f64,
        /// Output folder for logs and results.
        #[arg(long, value_name = "DIR", default_value = "out/demo")]
        out: PathBuf,
        /// Give up after this many real seconds.
        #[arg(long, value_name = "S", default_value_t = 900.0)]
        timeout_s: f64,
    },
}

#[tokio::main]
async fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    exit_code("uav-ground", run(cli).await)
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    let config = load_validated::<RawGroundConfig>(cli.common.config.as_deref())?;
    match cli.command {
        Command::Status { json } => {
            let bus = Bus::open(cli.common.zenoh_config()?).await?;
            let drones = status::collect(&bus, Duration::from_secs_f64(config.status_listen_s)).await?;
            if json {
                println!("{}", serde_json::to_string_pretty(&drones)?);
            } else {
                print!("{}", status::render_table(&drones));
            }
            bus.close().await?;
        }
        Command::Demo { world, speed, out, timeout_s } => {
            demo::run(&demo::DemoOptions { world, speed, out, timeout_s }).await?;
        }
    }
    Ok(())
}
