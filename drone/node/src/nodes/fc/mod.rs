//! The fc node: the bridge between PX4 (MAVLink, through `uav-fc`) and the rest of the drone (Zenoh).
//!
//! It publishes the pose and odometry in the world frame with the measurement's stamp, and the
//! flight-controller state; turns setpoints from `uav/<id>/fc/setpoint` into the offboard stream;
//! forwards VIO odometry from `uav/<id>/vio/odom` to PX4's EKF; serves flight commands on
//! `uav/<id>/fc/cmd`; and keeps the vehicle safe on its own: a stale pose
//! (an estimate freeze) holds or lands within half a second instead of flying on, setpoints outside
//! the geofence are refused, a lost PX4 link is reported, and stopping the process lands or holds.
//!
//! Its decisions (which poses are new, which setpoints and commands pass, when the pose is stale,
//! when the state goes out) are a state machine, [`guard::FcGuard`], tested on simulated time; this
//! module is its shell: the MAVLink link (which it owns, so it runs as its own task rather than under
//! the node host), the Zenoh keys, and the flight operation running.

mod geofence;
mod guard;

use nalgebra::Vector3;
use uav_autonomy::world::Bounds;
use uav_fc::client::{ClientConfig, FcClient, Telemetry};
use uav_fc::flight::FlightError;
use uav_fc::link::{self, Fc};
use uav_protocol::bus::Responder;
use uav_protocol::keys::{self};
use uav_protocol::msg::{
    FcCommand, FcCommandAck, FcCommandKind, Header, Odometry, Pose, PoseStamped, PoseWithCovariance, Twist,
    TwistWithCovariance,
};
use uav_protocol::{BusError, Clock, NodeContext};

use crate::config::{FcConfig, SafetyAction};
use guard::{FcGuard, flying};

/// Why the fc node stopped.
#[derive(Debug, thiserror::Error)]
pub enum FcNodeError {
    /// The MAVLink link could not be opened.
    #[error(transparent)]
    Link(#[from] link::LinkError),
    /// Zenoh failed.
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// The state's `status_text` says this while the node's own safety action (hold or land on a stale
/// pose) owns the vehicle, until a new command; the mission watches for it.
pub const SAFETY_ACTION: &str = "safety action taken";
/// Longest wait for the vehicle to land when the process stops, s.
const SHUTDOWN_LAND_TIMEOUT_S: f64 = 60.0;

/// Runs the fc node for drone `id` until `shutdown`.
pub async fn run(ctx: NodeContext, config: FcConfig, geofence: Option<Bounds>) -> Result<(), FcNodeError> {
    let NodeContext { id, bus, clock, mut shutdown } = ctx;
    let conn = link::open(&config.url, config.signing_key).await?;
    let client = FcClient::new(ClientConfig {
        system_id: config.system_id,
        target_system: config.system_id,
        setpoint_rate_hz: config.setpoint_rate_hz,
        // A link that signs gives the autopilot its key (in-memory links do not sign).
        provision_signing: config
            .signing_key
            .filter(|_| !config.url.starts_with("memory://"))
            .map(uav_fc::wire::SigningKey),
        ..ClientConfig::default()
    });
    let (fc, link_task) = link::spawn(conn, client, clock.clone());
    tracing::info!("fc: listening for PX4 on {}", config.url);
    let mut pose_pub = bus.publisher(&keys::pose(&id)).await?;
    let mut odom_pub = bus.publisher(&keys::odom(&id)).await?;
    let mut state_pub = bus.publisher(&keys::fc_state(&id)).await?;
    let setpoints = bus.subscriber(&keys::setpoint(&id)).await?;
    // External vision (a VIO camera on real hardware) goes to PX4's EKF.
    let vision = bus.subscriber(&keys::vio_odom(&id)).await?;
    let commands = bus.queryable(&keys::fc_cmd(&id)).await?;
    let mut telemetry = fc.subscribe();

    // One flight operation at a time: a new command aborts the running one; a safety action aborts
    // it too and cannot be pre-empted by commands until it is done.
    let mut operation: Option<Operation> = None;
    let mut guard = FcGuard::new(&config, geofence, clock.now_ns());
    loop {
        tokio::select! {
            biased;
            _ = shutdown.changed() => break,
            changed = telemetry.changed() => {
                if changed.is_err() {
                    tracing::error!("fc: the MAVLink link task stopped");
                    break;
                }
                let t = telemetry.borrow_and_update().clone();
                if let Some(stamp) = guard.fresh_pose(&t) {
                    let header = Header::new(stamp, "world");
                    pose_pub.put(&pose_stamped(header.clone(), &t)).await?;
                    odom_pub.put(&odometry(header, &t)).await?;
                }
            }
            sample = setpoints.recv() => match sample {
                Ok(s) => {
                    let here = fc.telemetry().position.map(|(p, _)| p);
                    if guard.admit_setpoint(&s.msg, here) {
                        fc.set_setpoint(Some(s.msg)).await.map_err(FcNodeError::Link)?;
                    }
                }
                Err(e) => uav_protocol::bus::note_malformed(keys::setpoint(&id).as_str(), &e),
            },
            sample = vision.recv() => match sample {
                Ok(s) => fc.send_vision(s.msg).await.map_err(FcNodeError::Link)?,
                Err(e) => uav_protocol::bus::note_malformed(keys::vio_odom(&id).as_str(), &e),
            },
            request = commands.recv() => match request {
                Ok((cmd, request)) => {
                    let safety_running = operation.as_ref().is_some_and(Operation::is_safety_running);
                    let here = fc.telemetry().position.map(|(p, _)| p);
                    if let Err(why) = guard.admit_command(&cmd, here, safety_running) {
                        answer(&request, &clock, ack(&cmd, Err(why))).await;
                    } else {
                        if let Some(op) = operation.take() {
                            op.interrupt(format!("replaced by {:?}", cmd.command));
                        }
                        operation = Some(Operation::command(fc.clone(), clock.clone(), cmd, request));
                    }
                }
                Err(e) => tracing::warn!("fc: bad command: {e}"),
            },
            () = clock.sleep_until(guard.wake_ns()) => {}
        }
        let now = clock.now_ns();
        // Telemetry comes at 100 Hz and more: read it only when a check is due.
        if now < guard.wake_ns() {
            continue;
        }
        let t = fc.telemetry();
        let due = guard.check(now, &t);
        if let Some(action) = due.take {
            if let Some(op) = operation.take() {
                op.interrupt("the pose went stale: safety action taken".into());
            }
            operation = Some(Operation::safety(fc.clone(), action));
        }
        if let Some(silent_s) = due.silent_s {
            tracing::warn!("fc: waiting for a PX4 heartbeat on {} ({silent_s} s so far)", config.url);
        }
        if due.publish_state {
            state_pub.put(&guard.state(now, &t)).await?;
        }
    }
    if let Some(op) = operation.take() {
        op.interrupt("the drone is shutting down".into());
    }
    let t = fc.telemetry();
    if flying(&t) {
        tracing::warn!("fc: stopping while flying: {:?}", config.shutdown_action);
        let land = match config.shutdown_action {
            SafetyAction::Land => true,
            // An offboard hold ends with this process, and PX4 would then fail safe on its own:
            // land instead where PX4 cannot hold by itself.
            SafetyAction::Hold => match fc.hold().await {
                Ok(uav_fc::flight::Hold::Px4) => false,
                Ok(uav_fc::flight::Hold::Offboard) => {
                    tracing::warn!("fc: PX4 cannot hold here without this process; landing instead");
                    true
                }
                Err(e) => {
                    tracing::error!("fc: hold on shutdown failed ({e}); landing instead");
                    true
                }
            },
        };
        if land && let Err(e) = fc.land(SHUTDOWN_LAND_TIMEOUT_S).await {
            tracing::error!("fc: landing on shutdown failed: {e}");
        }
    }
    state_pub.put(&guard.state(clock.now_ns(), &fc.telemetry())).await?;
    drop(fc);
    link_task.abort();
    Ok(())
}

/// The safety action: land (always possible on PX4) or hold.
async fn safety(fc: &Fc, action: SafetyAction) -> Result<(), FlightError> {
    match action {
        SafetyAction::Land => fc.land(SHUTDOWN_LAND_TIMEOUT_S).await,
        SafetyAction::Hold => fc.hold().await.map(|_| ()),
    }
}

/// Runs one flight command to its end.
async fn execute(fc: &Fc, cmd: &FcCommand) -> FcCommandAck {
    let result = match cmd.command {
        FcCommandKind::Arm => fc.arm().await,
        FcCommandKind::Disarm => fc.disarm().await,
        FcCommandKind::Takeoff => fc.takeoff(cmd.altitude_m, 30.0).await.map(|_| ()),
        FcCommandKind::Land => fc.land(SHUTDOWN_LAND_TIMEOUT_S).await,
        FcCommandKind::Hold => fc.hold().await.map(|_| ()),
        FcCommandKind::Offboard => {
            let t = fc.telemetry();
            match t.position {
                Some((p, _)) => {
                    let yaw = t.attitude.map_or(0.0, |(q, _)| q.euler_angles().2);
                    fc.start_offboard(uav_fc::flight::hold_setpoint(p, yaw, fc.clock().now_ns())).await
                }
                None => return ack(cmd, Err("no position yet".into())),
            }
        }
    };
    ack(cmd, result.map_err(|e| e.to_string()))
}

/// The flight operation running: a command's (which answers even when interrupted) or a safety
/// action (which commands cannot pre-empt).
struct Operation {
    task: tokio::task::JoinHandle<()>,
    safety: bool,
    interrupt: Option<tokio::sync::oneshot::Sender<String>>,
}

impl Operation {
    /// Runs `cmd` to its end, or until interrupted, and answers `request` either way.
    fn command(fc: Fc, clock: Clock, cmd: FcCommand, request: Responder<FcCommandAck>) -> Self {
        let (interrupt, interrupted) = tokio::sync::oneshot::channel::<String>();
        let task = tokio::spawn(async move {
            let ack = tokio::select! {
                biased;
                ack = execute(&fc, &cmd) => ack,
                why = interrupted => ack(&cmd, Err(format!("interrupted: {}", why.unwrap_or_default()))),
            };
            answer(&request, &clock, ack).await;
        });
        Self { task, safety: false, interrupt: Some(interrupt) }
    }

    /// Runs the safety action.
    fn safety(fc: Fc, action: SafetyAction) -> Self {
        let task = tokio::spawn(async move {
            if let Err(e) = safety(&fc, action).await {
                tracing::error!("fc: safety action failed: {e}");
            }
        });
        Self { task, safety: true, interrupt: None }
    }

    /// A safety action that has not finished.
    fn is_safety_running(&self) -> bool {
        self.safety && !self.task.is_finished()
    }

    /// Stops it; a command's operation answers its requester with `why`.
    fn interrupt(self, why: String) {
        match self.interrupt {
            Some(tx) if !self.task.is_finished() => {
                let _ = tx.send(why);
            }
            _ => self.task.abort(),
        }
    }
}

/// Answers a flight command, stamped now.
async fn answer(request: &Responder<FcCommandAck>, clock: &Clock, ack: FcCommandAck) {
    let ack = FcCommandAck { header: Header::new(clock.now_ns(), ""), ..ack };
    if let Err(e) = request.reply(&ack).await {
        tracing::warn!("fc: cannot answer {:?}: {e}", ack.command);
    }
}

fn ack(cmd: &FcCommand, result: Result<(), String>) -> FcCommandAck {
    FcCommandAck {
        header: Header::default(),
        command: cmd.command,
        accepted: result.is_ok(),
        reason: result.err().unwrap_or_default(),
    }
}

/// The telemetry's pose (a whole one: [`FcGuard::fresh_pose`] says when).
fn pose_stamped(header: Header, t: &Telemetry) -> PoseStamped {
    let (p, q) = whole_pose(t);
    PoseStamped { header, pose: Pose::new(p, q) }
}

fn whole_pose(t: &Telemetry) -> (Vector3<f64>, nalgebra::UnitQuaternion<f64>) {
    match (t.position, t.attitude) {
        (Some((p, _)), Some((q, _))) => (p, q),
        _ => (Vector3::zeros(), nalgebra::UnitQuaternion::identity()),
    }
}

fn odometry(header: Header, t: &Telemetry) -> Odometry {
    let (p, q) = whole_pose(t);
    // ROS convention: the twist is in the child (body) frame.
    let v_body = q.inverse() * t.velocity.unwrap_or_default();
    let w_body = t.rate_body.unwrap_or_default();
    Odometry {
        header,
        child_frame_id: "body".into(),
        pose: PoseWithCovariance { pose: Pose::new(p, q), covariance: [0.0; 36] },
        twist: TwistWithCovariance {
            twist: Twist { linear: v_body.into(), angular: w_body.into() },
            covariance: [0.0; 36],
        },
    }
}
