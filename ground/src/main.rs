//! `uav-ground`: the operator's side.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use uav_ground::config::RawGroundConfig;
use uav_ground::{control, demo, status};
use uav_planning::offload::OffloadPolicy;
use uav_protocol::Bus;
use uav_protocol::cli::{CommonArgs, exit_code, init_logging};
use uav_protocol::config::load_validated;
use uav_protocol::msg::CommandKind;
use uav_protocol::security;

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
    /// A live view of every drone's mission; ends when the missions end, or on Ctrl-C.
    Watch,
    /// Start a mission: the drone takes off and runs it (explore, detect, inspect, land).
    Start {
        /// Mission file for the executive (config/missions/*.toml; default: the drone's built-in
        /// explore-and-inspect mission).
        #[arg(long, value_name = "FILE")]
        mission: Option<PathBuf>,
        #[command(flatten)]
        target: Target,
    },
    /// End the mission and land.
    Stop(Target),
    /// Hold, then land.
    Abort(Target),
    /// Hold in place.
    Hold(Target),
    /// Resume after a hold.
    Resume(Target),
    /// Land now.
    Land(Target),
    /// Record every sample on the keys into an MCAP file (ROS 2 schemas, CDR, zstd chunks, indexed)
    /// until Ctrl-C, SIGTERM or --duration-s; Foxglove and the mcap tools open it.
    Record {
        /// Output file.
        out: PathBuf,
        /// Key expressions, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "uav/**,sim/**")]
        keys: Vec<String>,
        /// Key expressions to leave out, comma-separated (e.g. `uav/*/sensor/depth`).
        #[arg(long, value_delimiter = ',')]
        exclude: Vec<String>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S", value_parser = uav_protocol::cli::seconds)]
        duration_s: Option<f64>,
        /// Close and flush the current chunk this often, s: a killed recorder loses at most this much.
        #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = uav_protocol::cli::positive)]
        flush_s: f64,
        /// Draw this world's plant on `/plant` for Foxglove's 3D panel.
        #[arg(long, value_name = "FILE")]
        world: Option<PathBuf>,
        /// Keys written at most once per period, `KEYS=S`, comma-separated (`--thin=` for none:
        /// every sample at full rate).
        #[arg(long, value_delimiter = ',', default_value = "uav/*/map/cloud=5", value_name = "KEYS=S")]
        thin: Vec<String>,
        /// Leave out the standard channels Foxglove's panels read (`/tf`, the thinned camera,
        /// paths, targets): only the keys as they travelled.
        #[arg(long)]
        no_foxglove: bool,
    },
    /// Republish a recording on its keys with the original timing (scaled by --speed).
    Replay {
        /// The recording.
        input: PathBuf,
        /// Speed-up.
        #[arg(long, default_value_t = 1.0, value_parser = uav_protocol::cli::positive)]
        speed: f64,
        /// Key expressions to replay, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "**")]
        keys: Vec<String>,
    },
    /// Show every drone live in the Rerun viewer: world, map, pose and trail, plans, setpoints,
    /// markers and viewpoints, camera with detections, captures, the executive's task tree, and
    /// position/yaw coloured by the executive's command. Until Ctrl-C or --duration-s.
    View {
        /// Start a viewer (`rerun` on the PATH) and stream to it (the default).
        #[arg(long, conflicts_with_all = ["connect", "save"])]
        spawn: bool,
        /// Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
        #[arg(long, value_name = "URL", conflicts_with = "save")]
        connect: Option<String>,
        /// Write an .rrd file instead (`rerun FILE` opens it).
        #[arg(long, value_name = "OUT.rrd")]
        save: Option<PathBuf>,
        /// World file to draw (boxes, exploration points).
        #[arg(long, value_name = "FILE")]
        world: Option<PathBuf>,
        /// Colour images shown per second and drone.
        #[arg(long, value_name = "HZ", default_value_t = 1.0)]
        image_rate_hz: f64,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S", value_parser = uav_protocol::cli::seconds)]
        duration_s: Option<f64>,
    },
    /// Serve the drones live to Foxglove over its WebSocket protocol (in Foxglove: Open connection,
    /// Foxglove WebSocket, ws://HOST:PORT; import config/foxglove/layout.json for the panels): every
    /// key, and the standard channels a recording has (/tf, the camera, paths, targets, the plant).
    /// Until Ctrl-C or --duration-s.
    Foxglove {
        /// Address to listen on (0.0.0.0 for other hosts).
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// Port (0: any free one).
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// Key expressions, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "uav/**,sim/**")]
        keys: Vec<String>,
        /// Draw this world's plant on `/plant`.
        #[arg(long, value_name = "FILE")]
        world: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "S", value_parser = uav_protocol::cli::seconds)]
        duration_s: Option<f64>,
    },
    /// The inspection report of a recorded flight: an HTML page with the mission summary, the map's
    /// top view with the flown path, position and yaw by command, and every inspected spot with its
    /// captured images.
    Report {
        /// The recording (`uav-ground record`, or the demo's mission.mcap).
        input: PathBuf,
        /// Output folder (index.html and the images).
        #[arg(long, value_name = "DIR", default_value = "report")]
        out: PathBuf,
    },
    /// Host the planner for drones that offload their planning (`[offload]` in their drone.toml):
    /// their own planner code on uav/<id>/plan/ground, with a larger budget, on their mirrored maps.
    PlanHost {
        /// The flight volume (the drones' world file).
        #[arg(long, value_name = "FILE")]
        world: PathBuf,
        /// A drone to plan for (repeatable).
        #[arg(long = "drone", value_name = "ID", required = true)]
        drones: Vec<String>,
        /// Budget multiplier over each request's.
        #[arg(long, value_name = "X", default_value_t = 4.0)]
        budget_factor: f64,
    },
    /// Repair a recording a killed recorder left: every readable message into a complete file.
    Recover {
        /// The damaged recording.
        input: PathBuf,
        /// The repaired file.
        out: PathBuf,
    },
    /// The fleet's keys for mutual TLS: its certificate authority and one identity per member.
    /// Every process proves who it is with them; --insecure goes without, on loopback only.
    Keys {
        #[command(subcommand)]
        action: KeysAction,
    },
    /// Start the simulator and a drone on loopback, fly the exploration mission, stop them.
    Demo {
        /// World file in the shared schema.
        #[arg(long, value_name = "FILE", default_value = "config/worlds/plant_20x10.json")]
        world: PathBuf,
        /// Simulation speed-up (the plant's mission is about 750 simulated seconds).
        #[arg(long, value_name = "X", default_value_t = 5.0, value_parser = uav_protocol::cli::positive)]
        speed: f64,
        /// Output folder for logs and results.
        #[arg(long, value_name = "DIR", default_value = "out/demo")]
        out: PathBuf,
        /// Give up after this many real seconds.
        #[arg(long, value_name = "S", default_value_t = 900.0, value_parser = uav_protocol::cli::seconds)]
        timeout_s: f64,
        /// Mission file for the executive (config/missions/*.toml; default: the drone's built-in
        /// explore-and-inspect mission).
        #[arg(long, value_name = "FILE")]
        mission: Option<PathBuf>,
        /// Seed of the simulator's random processes (estimate noise and drift).
        #[arg(long, value_name = "N", default_value_t = 1)]
        seed: u64,
        /// Only write the .rrd; do not start a Rerun viewer live.
        #[arg(long)]
        headless: bool,
        /// Fault file for the simulator (config/faults/*.toml).
        #[arg(long, value_name = "FILE")]
        faults: Option<PathBuf>,
        /// Where the drone's plans are computed: auto (on this ground's planner when the drone's
        /// CPU is saturated), always, or never (no ground planner).
        #[arg(long, value_name = "POLICY", value_enum, default_value_t = OffloadPolicy::Auto)]
        offload: OffloadPolicy,
        /// With `--offload auto`: the drone's CPU threshold, percent of all cores, above which
        /// it offloads (0 forces offloading, as under saturation).
        #[arg(long, value_name = "PCT")]
        offload_cpu_pct: Option<f64>,
        /// The ground planner leaves after this many simulated seconds (a ground lost mid-mission).
        #[arg(long, value_name = "S", value_parser = uav_protocol::cli::seconds)]
        ground_planner_s: Option<f64>,
        /// Drones to fly (ids 1..=N, at most 4): the world is cut into one area per drone, each
        /// with its share of the exploration points, and each drone inspects the markers it owns.
        #[arg(long, value_name = "N", default_value_t = 1)]
        drones: usize,
        /// Also serve the flight live to Foxglove over its WebSocket protocol on this port
        /// (ws://127.0.0.1:PORT; 0 for any free one).
        #[arg(long, value_name = "PORT")]
        foxglove_port: Option<u16>,
    },
}

/// What `keys` does. The folder is --keys-dir (default `$UAV_KEYS`, else ~/.config/uav-inspection/keys).
#[derive(Debug, Subcommand)]
enum KeysAction {
    /// A new fleet: its authority, the ground station (`ground`), the simulator (`sim`) and drones
    /// `uav1`..`uavN`. A drone needs ca.crt and its own uav<ID>.crt and uav<ID>.key; ca.key stays here.
    Init {
        /// Drones to make identities for (ids 1..=N).
        #[arg(long, value_name = "N", default_value_t = 1)]
        drones: u32,
    },
    /// One more drone, `uav<ID>`, signed by the fleet's authority.
    AddDrone {
        /// The drone's id.
        id: uav_protocol::keys::Id,
        /// Replace an identity of that name (a renewal, or a lost key).
        #[arg(long)]
        force: bool,
    },
    /// Any other member (an observer, a second ground station), signed by the fleet's authority.
    Add {
        /// The member's name (its certificate's common name, which access control matches).
        name: String,
        /// Replace an identity of that name.
        #[arg(long)]
        force: bool,
    },
}

/// Which drone, and how long to wait for its answer.
#[derive(Debug, Clone, clap::Args)]
struct Target {
    /// Drone id (default: the only drone alive).
    #[arg(long, value_name = "ID")]
    drone: Option<String>,
    /// Wait this long for the acknowledgement, s.
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = uav_protocol::cli::seconds)]
    timeout_s: f64,
}

#[tokio::main]
async fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    exit_code("uav-ground", run(cli).await)
}

/// Sends one mission command and prints the drone's answer.
async fn command(
    common: &CommonArgs,
    kind: CommandKind,
    mission: String,
    target: &Target,
) -> anyhow::Result<()> {
    if !(target.timeout_s.is_finite() && target.timeout_s > 0.0) {
        anyhow::bail!("--timeout-s {}: must be a positive number of seconds", target.timeout_s);
    }
    let bus = Bus::open(common.zenoh_config(security::GROUND)?).await?;
    let result = async {
        let id = control::pick_drone(&bus, target.drone.as_deref()).await?;
        let ack =
            control::send(&bus, &id, kind, mission, 1, uav_protocol::clock::duration_s(target.timeout_s))
                .await?;
        println!("drone {id}: {kind:?} accepted: {} (phase {:?})", ack.reason, ack.phase);
        Ok::<(), control::ControlError>(())
    }
    .await;
    bus.close().await?;
    Ok(result?)
}

#[expect(clippy::too_many_lines, reason = "a table: one arm per subcommand, each a few calls")]
async fn run(cli: Cli) -> anyhow::Result<()> {
    let config = load_validated::<RawGroundConfig>(cli.common.config.as_deref())?;
    match cli.command {
        Command::Status { json } => {
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            let drones =
                status::collect(&bus, uav_protocol::clock::duration_s(config.status_listen_s)).await?;
            if json {
                // The layout of status.json, without the demo's flights.
                let doc = serde_json::json!({ "schema_version": uav_ground::json::SCHEMA_VERSION, "drones": drones });
                println!("{}", uav_ground::json::to_string(&doc)?);
            } else {
                print!("{}", status::render_table(&drones));
            }
            bus.close().await?;
        }
        Command::Record { out, keys, exclude, duration_s, flush_s, world, no_foxglove, thin } => {
            let thin = thin
                .iter()
                .filter(|t| !t.is_empty())
                .map(|t| t.parse::<uav_ground::record::Thinning>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| anyhow::anyhow!("--thin {e}"))?;
            let positive = |v: f64| v.is_finite() && v > 0.0;
            if duration_s.is_some_and(|d| !positive(d)) || !positive(flush_s) {
                anyhow::bail!("--duration-s and --flush-s must be positive numbers of seconds");
            }
            let world = world.map(|w| uav_autonomy::world::World::load(&w)).transpose()?;
            let file = std::fs::File::create(&out)
                .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", out.display()))?;
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            // A ground station while it records or shows: the drones see their link to it.
            let _token = bus.liveliness_token(&uav_protocol::keys::ground_alive(&cli.common.id)).await?;
            let stats = uav_ground::record::record(
                &bus,
                &uav_protocol::Clock::real(),
                uav_ground::record::RecordOptions {
                    about: std::collections::BTreeMap::new(),
                    keys,
                    exclude,
                    duration: duration_s.map(uav_protocol::clock::duration_s),
                    flush_every: uav_protocol::clock::duration_s(flush_s),
                    foxglove: (!no_foxglove).then_some(world),
                    thin,
                },
                std::io::BufWriter::new(file),
                async {
                    let mut signal = uav_protocol::cli::shutdown_signal();
                    let _ = signal.wait_for(|stop| *stop).await;
                },
            )
            .await;
            bus.close().await?;
            let stats = stats?;
            println!("{}: {} messages on {} channels", out.display(), stats.messages, stats.channels.len());
        }
        Command::Replay { input, speed, keys } => {
            if !(speed.is_finite() && speed > 0.0) {
                anyhow::bail!("--speed {speed}: must be a positive number");
            }
            let file = std::fs::File::open(&input)
                .map_err(|e| anyhow::anyhow!("{}: cannot open: {e}", input.display()))?;
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            let done = uav_ground::replay::replay(&bus, std::io::BufReader::new(file), &keys, speed, async {
                let mut signal = uav_protocol::cli::shutdown_signal();
                let _ = signal.wait_for(|stop| *stop).await;
            })
            .await;
            bus.close().await?;
            let done = done?;
            println!(
                "{}: {} messages replayed, {} left out by --keys",
                input.display(),
                done.messages,
                done.skipped
            );
            if let Some(why) = done.cut {
                anyhow::bail!(
                    "{}: stopped early, the rest is unreadable ({why}); `uav-ground recover` repairs it",
                    input.display()
                );
            }
        }
        Command::Recover { input, out } => {
            let file = std::fs::File::open(&input)
                .map_err(|e| anyhow::anyhow!("{}: cannot open: {e}", input.display()))?;
            let dest = std::fs::File::create(&out)
                .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", out.display()))?;
            let got =
                uav_ground::record::recover(std::io::BufReader::new(file), std::io::BufWriter::new(dest))?;
            match got.cut {
                Some(why) => println!(
                    "{}: {} messages recovered; the rest was unreadable: {why}",
                    out.display(),
                    got.messages
                ),
                None => println!("{}: {} messages, the recording was complete", out.display(), got.messages),
            }
        }
        Command::View { spawn: _, connect, save, world, image_rate_hz, duration_s } => {
            let sink = match (connect, save) {
                (Some(url), _) => uav_ground::view::Sink::Connect(url),
                (None, Some(path)) => uav_ground::view::Sink::Save(path),
                (None, None) => uav_ground::view::Sink::Spawn,
            };
            let world = world.map(|w| uav_autonomy::world::World::load(&w)).transpose()?;
            let opts = uav_ground::view::ViewOptions { sink, world, image_rate_hz };
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            // A ground station while it records or shows: the drones see their link to it.
            let _token = bus.liveliness_token(&uav_protocol::keys::ground_alive(&cli.common.id)).await?;
            let logged = uav_ground::view::run(&bus, &opts, stopped_or_after(duration_s)).await;
            bus.close().await?;
            println!("view: {} messages shown", logged?);
        }
        Command::Foxglove { host, port, keys, world, duration_s } => {
            let world = world.map(|w| uav_autonomy::world::World::load(&w)).transpose()?;
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            let _token = bus.liveliness_token(&uav_protocol::keys::ground_alive(&cli.common.id)).await?;
            let opts = uav_ground::foxglove_live::LiveOptions { host: host.clone(), port, keys, world };
            let served = uav_ground::foxglove_live::serve(
                &bus,
                &uav_protocol::Clock::real(),
                opts,
                |port| println!("foxglove: serving on ws://{host}:{port} (Foxglove: Open connection, Foxglove WebSocket)"),
                stopped_or_after(duration_s),
            )
            .await;
            bus.close().await?;
            println!("foxglove: {} samples served", served?);
        }
        Command::Report { input, out } => {
            let file = std::fs::File::open(&input)
                .map_err(|e| anyhow::anyhow!("{}: cannot open: {e}", input.display()))?;
            let done = uav_ground::report::report(
                std::io::BufReader::new(file),
                &input.display().to_string(),
                &out,
            )?;
            println!(
                "{}: {} drone(s), {} inspected spot(s), {} images",
                done.html.display(),
                done.drones,
                done.spots,
                done.images
            );
            if let Some(why) = done.cut {
                println!("the recording was cut short ({why}); the report holds what it had");
            }
        }
        Command::PlanHost { world, drones, budget_factor } => {
            if !(1.0..=100.0).contains(&budget_factor) {
                anyhow::bail!("--budget-factor {budget_factor}: must be within 1..=100");
            }
            let world = uav_autonomy::world::World::load(&world)?;
            let drones =
                drones.iter().map(|d| uav_protocol::Id::new(d.clone())).collect::<Result<Vec<_>, _>>()?;
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            let gid = cli.common.id.clone();
            let _token = bus.liveliness_token(&uav_protocol::keys::ground_alive(&gid)).await?;
            let clock = uav_protocol::Clock::real();
            let host = uav_ground::plan_host::PlanHost {
                drones,
                ground_id: gid.to_string(),
                bounds: world.bounds,
                budget_factor,
            };
            let (stop, stopped) = tokio::sync::watch::channel(false);
            let served =
                tokio::spawn(async move { uav_ground::plan_host::run(&bus, &clock, &host, stopped).await });
            let mut signal = uav_protocol::cli::shutdown_signal();
            let _ = signal.wait_for(|s| *s).await;
            let _ = stop.send(true);
            served.await??;
        }
        Command::Watch => {
            let bus = Bus::open(cli.common.zenoh_config(security::GROUND)?).await?;
            let result = uav_ground::watch::run(&bus, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await;
            bus.close().await?;
            result?;
        }
        Command::Start { mission, target } => {
            let text = match &mission {
                Some(path) => {
                    std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
                }
                None => String::new(),
            };
            command(&cli.common, CommandKind::Start, text, &target).await?;
        }
        Command::Stop(t) => command(&cli.common, CommandKind::Stop, String::new(), &t).await?,
        Command::Abort(t) => command(&cli.common, CommandKind::Abort, String::new(), &t).await?,
        Command::Hold(t) => command(&cli.common, CommandKind::Hold, String::new(), &t).await?,
        Command::Resume(t) => command(&cli.common, CommandKind::Resume, String::new(), &t).await?,
        Command::Land(t) => command(&cli.common, CommandKind::Land, String::new(), &t).await?,
        Command::Keys { action } => {
            let dir = cli.common.keys_dir();
            let written = match action {
                KeysAction::Init { drones } => {
                    uav_ground::keys::init(&dir, &uav_ground::keys::members(1..=drones))?
                }
                KeysAction::AddDrone { id, force } => {
                    uav_ground::keys::add(&dir, &security::drone_identity(id.as_str()), force)?
                }
                KeysAction::Add { name, force } => uav_ground::keys::add(&dir, &name, force)?,
            };
            for path in written {
                println!("{}", path.display());
            }
        }
        Command::Demo {
            world,
            speed,
            out,
            timeout_s,
            mission,
            seed,
            headless,
            faults,
            offload,
            offload_cpu_pct,
            ground_planner_s,
            drones,
            foxglove_port,
        } => {
            let opts = demo::DemoOptions {
                world,
                speed,
                out,
                timeout_s,
                mission,
                seed,
                headless,
                faults,
                offload,
                offload_cpu_pct,
                ground_planner_s,
                drones,
                foxglove_port,
                insecure: cli.common.insecure,
            };
            demo::run(&opts).await?;
        }
    }
    Ok(())
}

/// Resolves on Ctrl-C or SIGTERM, or after `duration_s` if given.
async fn stopped_or_after(duration_s: Option<f64>) {
    let mut signal = uav_protocol::cli::shutdown_signal();
    match duration_s {
        Some(s) => {
            let _ =
                tokio::time::timeout(uav_protocol::clock::duration_s(s), signal.wait_for(|stop| *stop)).await;
        }
        None => {
            let _ = signal.wait_for(|stop| *stop).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::Cli;

    #[test]
    fn negative_durations_and_a_zero_speed_are_usage_errors() {
        for args in [
            // `--timeout-s -1` is already refused, as an unknown flag; with `=` it reaches the value.
            &["uav-ground", "demo", "--timeout-s=-1"][..],
            &["uav-ground", "demo", "--speed", "0"],
            &["uav-ground", "land", "--timeout-s", "NaN"],
            &["uav-ground", "record", "out.mcap", "--flush-s", "0"],
        ] {
            let e = Cli::try_parse_from(args).err().unwrap_or_else(|| panic!("{args:?} parsed"));
            assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation, "{args:?}: {e}");
        }
        assert!(Cli::try_parse_from(["uav-ground", "demo", "--timeout-s", "30"]).is_ok());
    }

    #[test]
    fn every_subcommand_is_well_formed_beside_the_common_arguments() {
        use clap::CommandFactory as _;
        // A subcommand's own argument of a common argument's name panicked at parse time once
        // (`record --keys` against the fleet's keys folder).
        Cli::command().debug_assert();
        let record = ["uav-ground", "--keys-dir", "/k", "record", "o.mcap", "--keys", "uav/**"];
        assert!(Cli::try_parse_from(record).is_ok());
        assert!(Cli::try_parse_from(["uav-ground", "keys", "init", "--drones", "2"]).is_ok());
    }
}
