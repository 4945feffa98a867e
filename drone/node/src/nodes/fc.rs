//! The fc node: the bridge between PX4 (MAVLink, through `uav-fc`) and the rest of the drone (Zenoh).
//!
//! It publishes the pose and odometry in the world frame with the measurement's stamp, and the
//! flight-controller state; turns setpoints from `uav/<id>/fc/setpoint` into the offboard stream;
//! forwards VIO odometry from `uav/<id>/vio/odom` to PX4's EKF; serves flight commands on
//! `uav/<id>/fc/cmd`; and keeps the vehicle safe on its own: a stale pose
//! (an estimate freeze) holds or lands within half a second instead of flying on, setpoints outside
//! the geofence are refused, a lost PX4 link is reported, and stopping the process lands or holds.
//!
//! Unlike the pure nodes it owns I/O (the MAVLink link), so it runs as its own task rather than under
//! the node host.

use nalgebra::Vector3;
use tokio::sync::watch;
use uav_autonomy::world::Bounds;
use uav_fc::client::{ClientConfig, FcClient, Telemetry};
use uav_fc::flight::FlightError;
use uav_fc::link::{self, Fc};
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::keys::{self, Id};
use uav_protocol::msg::{
    FcCommand, FcCommandAck, FcCommandKind, FcState, FlightMode, Header, LandedState, Odometry, Pose,
    PoseStamped, PoseWithCovariance, Setpoint, Twist, TwistWithCovariance,
};
use uav_protocol::{Bus, BusError, Clock, StampNs};

use crate::config::{FcConfig, SafetyAction};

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
/// Safety checks run at this rate, Hz (a stale pose is caught within stale_pose_s + 1/rate).
const SAFETY_RATE_HZ: f64 = 50.0;
/// After the link comes back, how long fresh poses get to arrive before the stale check resumes, s.
const RECONNECT_GRACE_S: f64 = 0.2;

/// Longest wait for the vehicle to land when the process stops, s.
const SHUTDOWN_LAND_TIMEOUT_S: f64 = 60.0;

/// Why the node refuses the executive's setpoints for now.
#[derive(Debug, Clone, PartialEq)]
enum Override {
    /// The pose went stale; the safety action was taken.
    StalePose,
}

/// Runs the fc node for drone `id` until `shutdown`.
pub async fn run(
    id: Id,
    config: FcConfig,
    geofence: Option<Bounds>,
    bus: Bus,
    clock: Clock,
    mut shutdown: watch::Receiver<bool>,
) -> Result<(), FcNodeError> {
    let conn = link::open(&config.url, config.signing_key).await?;
    let client = FcClient::new(ClientConfig {
        system_id: config.system_id,
        target_system: config.system_id,
        setpoint_rate_hz: config.setpoint_rate_hz,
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
    let mut last_pose_stamp: StampNs = 0;
    let mut override_reason: Option<Override> = None;
    let mut refusal = String::new();
    let mut was_connected = false;
    // When the link (re)appeared: poses from before an outage are old by nature, so the stale check
    // waits for fresh ones.
    let mut connected_since_ns: StampNs = 0;
    let safety_period = secs_to_ns(1.0 / SAFETY_RATE_HZ);
    let state_period = secs_to_ns(1.0 / config.state_rate_hz);
    let mut next_safety = clock.now_ns();
    let mut next_state = clock.now_ns();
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
                if let (Some((p, stamp)), Some((q, _))) = (t.position, t.attitude)
                    && stamp > last_pose_stamp
                {
                    last_pose_stamp = stamp;
                    let header = Header::new(stamp, "world");
                    pose_pub.put(&PoseStamped { header: header.clone(), pose: Pose::new(p, q) }).await?;
                    odom_pub.put(&odometry(header, &t)).await?;
                }
            }
            sample = setpoints.recv() => {
                match sample {
                    Ok(s) => {
                        if override_reason.is_some() {
                            continue;
                        }
                        let here = fc.telemetry().position.map(|(p, _)| p);
                        match check_geofence(&s.msg, here, geofence.as_ref(), config.geofence_margin_m) {
                            Ok(()) => fc.set_setpoint(Some(s.msg)).await.map_err(FcNodeError::Link)?,
                            Err(why) => {
                                if refusal != why {
                                    tracing::warn!("fc: setpoint refused: {why}");
                                }
                                refusal = why;
                            }
                        }
                    }
                    Err(e) => tracing::warn!("fc: bad setpoint sample: {e}"),
                }
            }
            sample = vision.recv() => match sample {
                Ok(s) => fc.send_vision(s.msg).await.map_err(FcNodeError::Link)?,
                Err(e) => tracing::warn!("fc: bad VIO sample: {e}"),
            },
            request = commands.recv() => {
                match request {
                    Ok((cmd, request)) => {
                        if let Some(Operation { task, safety: true, .. }) = &operation
                            && !task.is_finished()
                        {
                            let ack = ack(&cmd, Err("a safety action is in progress".into()));
                            let ack = FcCommandAck { header: Header::new(clock.now_ns(), ""), ..ack };
                            if let Err(e) = request.reply(&ack).await {
                                tracing::warn!("fc: cannot answer {:?}: {e}", cmd.command);
                            }
                            continue;
                        }
                        // A new command from the executive or the operator lifts a safety override
                        // and replaces whatever operation was running.
                        override_reason = None;
                        if let Some(op) = operation.take() {
                            op.interrupt(format!("replaced by {:?}", cmd.command));
                        }
                        let fc = fc.clone();
                        let clock = clock.clone();
                        let (interrupt, interrupted) = tokio::sync::oneshot::channel::<String>();
                        let task = tokio::spawn(async move {
                            // An interrupted operation still answers, with why it did not finish.
                            let ack = tokio::select! {
                                biased;
                                ack = execute(&fc, &cmd) => ack,
                                why = interrupted => ack(&cmd, Err(format!("interrupted: {}", why.unwrap_or_default()))),
                            };
                            let ack = FcCommandAck { header: Header::new(clock.now_ns(), ""), ..ack };
                            if let Err(e) = request.reply(&ack).await {
                                tracing::warn!("fc: cannot answer {:?}: {e}", cmd.command);
                            }
                        });
                        operation = Some(Operation { task, safety: false, interrupt: Some(interrupt) });
                    }
                    Err(e) => tracing::warn!("fc: bad command: {e}"),
                }
            }
            () = clock.sleep_until(next_safety.min(next_state)) => {}
        }
        let now = clock.now_ns();
        if now >= next_safety {
            next_safety = now + safety_period;
            let t = fc.telemetry();
            if t.connected != was_connected {
                // Link changes are news: publish the state now rather than at the next period.
                next_state = now;
                connected_since_ns = now;
                if t.connected {
                    tracing::info!("fc: PX4 connected");
                } else if was_connected {
                    tracing::error!("fc: PX4 link lost (no heartbeat for 3 s)");
                }
                was_connected = t.connected;
            }
            let settled =
                now.saturating_sub(connected_since_ns) > secs_to_ns(config.stale_pose_s + RECONNECT_GRACE_S);
            if override_reason.is_none()
                && settled
                && flying(&t)
                && pose_age_ns(&t) > secs_to_ns(config.stale_pose_s)
            {
                tracing::error!(
                    "fc: pose stale for {:.2} s while flying; {:?}",
                    pose_age_ns(&t) as f64 / NS_PER_S as f64,
                    config.stale_action
                );
                override_reason = Some(Override::StalePose);
                refusal = format!("pose stale: {SAFETY_ACTION}");
                next_state = now;
                if let Some(op) = operation.take() {
                    op.interrupt("the pose went stale: safety action taken".into());
                }
                let fc = fc.clone();
                let action = config.stale_action;
                let task = tokio::spawn(async move {
                    if let Err(e) = safety(&fc, action).await {
                        tracing::error!("fc: safety action failed: {e}");
                    }
                });
                operation = Some(Operation { task, safety: true, interrupt: None });
            }
        }
        if now >= next_state {
            next_state = now + state_period;
            state_pub.put(&fc_state(now, &fc.telemetry(), &refusal)).await?;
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
    state_pub.put(&fc_state(clock.now_ns(), &fc.telemetry(), &refusal)).await?;
    drop(fc);
    link_task.abort();
    Ok(())
}

fn flying(t: &Telemetry) -> bool {
    t.connected && t.armed && t.landed_state != LandedState::OnGround
}

/// How old the pose is compared with the autopilot's other messages: an estimate freeze is a pose
/// that stops while PX4 keeps talking. Measured against our clock instead, a stall of this process
/// (or a sped-up simulation outrunning it) would look like a freeze; and a silent link is the
/// link-loss check's business.
/// The pose's age: on the autopilot's clock when it stamps its messages (so a descheduled drone
/// process is not taken for a frozen estimate), else since its arrival on ours.
fn pose_age_ns(t: &Telemetry) -> u64 {
    t.estimate_age_ns()
        .or_else(|| t.position.map(|(_, stamp)| t.last_message_ns.saturating_sub(stamp)))
        .unwrap_or(u64::MAX)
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
        FcCommandKind::Takeoff if !(0.3..=50.0).contains(&cmd.altitude_m) => {
            return ack(cmd, Err(format!("takeoff altitude {} m outside 0.3..=50", cmd.altitude_m)));
        }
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

fn ack(cmd: &FcCommand, result: Result<(), String>) -> FcCommandAck {
    FcCommandAck {
        header: Header::default(),
        command: cmd.command,
        accepted: result.is_ok(),
        reason: result.err().unwrap_or_default(),
    }
}

/// How far ahead a velocity setpoint is checked against the geofence, s: about the time to stop.
const FENCE_LOOKAHEAD_S: f64 = 1.5;

/// Refuses a setpoint outside the geofence shrunk by `margin_m`: a position outside it, or a velocity
/// (without a position) that would carry the vehicle at `here` out of it within the look-ahead;
/// and any infinite component.
fn check_geofence(
    sp: &Setpoint,
    here: Option<Vector3<f64>>,
    fence: Option<&Bounds>,
    margin_m: f64,
) -> Result<(), String> {
    let p: Vector3<f64> = sp.position.into();
    let v: Vector3<f64> = sp.velocity.into();
    let a: Vector3<f64> = sp.acceleration.into();
    let yaws = [sp.yaw_rad, sp.yaw_rate_rad_s];
    if p.iter().chain(v.iter()).chain(a.iter()).chain(yaws.iter()).any(|x| x.is_infinite()) {
        return Err("a setpoint component is infinite".into());
    }
    let Some(fence) = fence else { return Ok(()) };
    let inside = |q: &Vector3<f64>| {
        (0..3).all(|i| {
            // The floor itself is allowed (landing); a NaN axis is not controlled.
            let lo = if i == 2 { fence.min[2] } else { fence.min[i] + margin_m };
            let hi = fence.max[i] - margin_m;
            !q[i].is_finite() || (lo..=hi).contains(&q[i])
        })
    };
    if !inside(&p) {
        return Err(format!(
            "setpoint ({:.2}, {:.2}, {:.2}) is outside the geofence {:?}..{:?} less {margin_m} m",
            p.x, p.y, p.z, fence.min, fence.max
        ));
    }
    if let Some(here) = here {
        // Velocity on axes without a position: where it leads within the look-ahead.
        let ahead = Vector3::from_fn(|i, _| {
            if p[i].is_nan() && v[i].is_finite() { here[i] + v[i] * FENCE_LOOKAHEAD_S } else { f64::NAN }
        });
        if !inside(&ahead) {
            return Err(format!(
                "velocity ({:.2}, {:.2}, {:.2}) m/s would leave the geofence",
                v.x, v.y, v.z
            ));
        }
    }
    Ok(())
}

fn odometry(header: Header, t: &Telemetry) -> Odometry {
    let (p, q) = match (t.position, t.attitude) {
        (Some((p, _)), Some((q, _))) => (p, q),
        _ => (Vector3::zeros(), nalgebra::UnitQuaternion::identity()),
    };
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

fn fc_state(now_ns: StampNs, t: &Telemetry, refusal: &str) -> FcState {
    FcState {
        header: Header::new(now_ns, ""),
        connected: t.connected,
        armed: t.armed,
        mode: t.mode.map_or(FlightMode::Unknown, uav_fc::modes::Px4Mode::flight_mode),
        custom_mode: t.custom_mode,
        landed_state: t.landed_state,
        battery_voltage_v: t.battery_voltage_v,
        battery_remaining: t.battery_remaining,
        offboard_signal_ok: t.mode == Some(uav_fc::modes::Px4Mode::Offboard),
        failsafe: t.failsafe,
        estimator_reset_counter: t.reset_counter,
        link_rtt_ms: t.rtt_ns.map_or(f32::NAN, |ns| ns as f32 / 1e6),
        status_text: if refusal.is_empty() {
            t.status_text.clone()
        } else {
            format!("{refusal}; PX4: {}", t.status_text)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, z: f64) -> Setpoint {
        uav_fc::flight::hold_setpoint(Vector3::new(x, y, z), 0.0, 0)
    }

    #[test]
    fn geofence_refuses_setpoints_near_or_outside_the_bounds() {
        let fence = Bounds { min: [0.0, 0.0, 0.0], max: [5.0, 5.0, 3.0] };
        let here = Some(Vector3::new(4.0, 2.5, 1.5));
        assert!(check_geofence(&at(2.5, 2.5, 1.5), here, Some(&fence), 0.3).is_ok());
        assert!(check_geofence(&at(2.5, 2.5, 0.0), here, Some(&fence), 0.3).is_ok(), "landing on the floor");
        assert!(check_geofence(&at(4.8, 2.5, 1.5), here, Some(&fence), 0.3).is_err());
        assert!(check_geofence(&at(-1.0, 2.5, 1.5), here, Some(&fence), 0.3).is_err());
        assert!(
            check_geofence(&at(2.5, 2.5, 2.9), here, Some(&fence), 0.3).unwrap_err().contains("geofence")
        );
        assert!(check_geofence(&at(f64::NAN, 2.5, 1.5), here, Some(&fence), 0.3).is_ok(), "x not controlled");
        assert!(check_geofence(&at(99.0, 0.0, 0.0), here, None, 0.3).is_ok());
        assert!(check_geofence(&at(f64::INFINITY, 2.5, 1.5), here, None, 0.3).is_err(), "infinite");
        // Velocity only: towards the near wall at 1 m/s leaves the fence within the look-ahead.
        let mut towards_wall = at(f64::NAN, f64::NAN, 1.5);
        towards_wall.velocity = uav_protocol::msg::Vector3 { x: 1.0, y: 0.0, z: 0.0 };
        assert!(check_geofence(&towards_wall, here, Some(&fence), 0.3).unwrap_err().contains("velocity"));
        towards_wall.velocity.x = -1.0;
        assert!(check_geofence(&towards_wall, here, Some(&fence), 0.3).is_ok(), "away from it");
    }
}
