//! The PX4 client as a state machine (sans-IO): MAVLink messages and time in, messages out. It keeps
//! the link alive (1 Hz heartbeat as an onboard computer), tracks the autopilot (connected on its
//! compid-1 heartbeat, lost after 3 s without one), sends commands the way MAVSDK does (COMMAND_LONG,
//! NaN in unused parameters, 0.5 s timeout, 3 retries, acks matched by command id), streams the
//! offboard setpoint, answers and runs TIMESYNC, and turns telemetry into the world frame.
//! [`crate::link`] moves the bytes; the same machine runs against a real PX4 or the simulator.

use std::collections::VecDeque;

use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage,
    MavModeFlag, MavResult, MavState, MavType, PARAM_SET_DATA, PositionTargetTypemask,
    SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA,
};
use nalgebra::{UnitQuaternion, Vector3};
use uav_protocol::StampNs;
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::msg::{LandedState, Odometry, Setpoint};

use crate::frames;
use crate::modes::Px4Mode;
use crate::params::ParamValue;

/// Our MAVLink identity and the timing rules.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// Our system id (the vehicle's, as a companion computer on the same vehicle).
    pub system_id: u8,
    /// Our component id (`MAV_COMP_ID_ONBOARD_COMPUTER` = 191).
    pub component_id: u8,
    /// The autopilot's system id.
    pub target_system: u8,
    /// Setpoint stream rate, Hz (20-50).
    pub setpoint_rate_hz: f64,
    /// Command ack timeout, s.
    pub command_timeout_s: f64,
    /// Retries after the first attempt.
    pub command_retries: u32,
    /// Autopilot heartbeat timeout, s.
    pub link_timeout_s: f64,
    /// Streams to request on every (re)connection: (MAVLink message id, Hz). PX4's onboard defaults
    /// are 30 Hz for ODOMETRY; the drone's pose key runs at 50.
    pub stream_rates_hz: Vec<(u32, f64)>,
    /// The key the link signs with, given to the autopilot (SETUP_SIGNING) with each heartbeat
    /// while it is not heard: a PX4 without a key takes it, as QGroundControl provisions one, and
    /// signs back; one that has it already is heard at once.
    pub provision_signing: Option<crate::wire::SigningKey>,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            system_id: 1,
            component_id: 191,
            target_system: 1,
            setpoint_rate_hz: 30.0,
            command_timeout_s: 0.5,
            command_retries: 3,
            link_timeout_s: 3.0,
            // ODOMETRY, ATTITUDE_QUATERNION, EXTENDED_SYS_STATE, BATTERY_STATUS.
            stream_rates_hz: vec![(331, 50.0), (31, 50.0), (245, 5.0), (147, 1.0)],
            provision_signing: None,
        }
    }
}

/// How a command ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// ACCEPTED.
    Accepted,
    /// TEMPORARILY_REJECTED: the autopilot cannot do it now (no offboard signal, no position);
    /// retrying later may work.
    TemporarilyRejected,
    /// DENIED.
    Denied,
    /// UNSUPPORTED.
    Unsupported,
    /// FAILED.
    Failed,
    /// CANCELLED.
    Cancelled,
    /// No ack after every retry.
    Timeout,
}

impl CommandOutcome {
    /// True when retrying later may succeed.
    pub fn is_retryable(self) -> bool {
        matches!(self, Self::TemporarilyRejected | Self::Timeout)
    }
}

impl std::fmt::Display for CommandOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Accepted => "accepted",
            Self::TemporarilyRejected => "temporarily rejected",
            Self::Denied => "denied",
            Self::Unsupported => "unsupported",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
            Self::Timeout => "no answer",
        })
    }
}

/// Identifies a command sent through [`FcClient::command`].
pub type CommandId = u64;

#[derive(Debug, Clone)]
struct PendingParam {
    id: CommandId,
    msg: PARAM_SET_DATA,
    value: ParamValue,
    retry: Retry,
}

#[derive(Debug, Clone)]
struct Pending {
    id: CommandId,
    msg: COMMAND_LONG_DATA,
    retry: Retry,
}

/// The send-and-retry schedule shared by commands and parameter sets: sent, then resent after each
/// timeout, until the retries run out.
#[derive(Debug, Clone, Copy, Default)]
struct Retry {
    sent_ns: Option<StampNs>,
    attempts: u32,
    /// After an IN_PROGRESS ack: no resend or timeout before this time.
    patient_until_ns: StampNs,
}

/// What a [`Retry`] says to do now.
enum Attempt {
    Send,
    Wait,
    Expired,
}

impl Retry {
    /// When the next send or the expiry is due.
    fn due_ns(&self, timeout_ns: u64) -> StampNs {
        self.sent_ns.map_or(0, |t| (t + timeout_ns).max(self.patient_until_ns))
    }

    /// Decides at `now_ns`, counting the attempt when it says send.
    fn attempt(&mut self, now_ns: StampNs, timeout_ns: u64, retries: u32) -> Attempt {
        if self.sent_ns.is_some() && now_ns < self.due_ns(timeout_ns) {
            return Attempt::Wait;
        }
        if self.attempts > retries {
            return Attempt::Expired;
        }
        self.attempts += 1;
        self.sent_ns = Some(now_ns);
        Attempt::Send
    }
}

/// What the client knows about the autopilot, in the world frame.
#[derive(Debug, Clone, Default)]
pub struct Telemetry {
    /// A compid-1 heartbeat arrived within the link timeout.
    pub connected: bool,
    /// Armed (HEARTBEAT base_mode).
    pub armed: bool,
    /// Decoded mode, `None` if unknown.
    pub mode: Option<Px4Mode>,
    /// Raw custom_mode.
    pub custom_mode: u32,
    /// HEARTBEAT system_status is CRITICAL or EMERGENCY (a failsafe is acting).
    pub failsafe: bool,
    /// From EXTENDED_SYS_STATE.
    pub landed_state: LandedState,
    /// Battery voltage, V (NaN until known).
    pub battery_voltage_v: f32,
    /// Remaining charge 0..1 (NaN until known).
    pub battery_remaining: f32,
    /// World position (ENU), m, and its measurement time on our clock.
    pub position: Option<(Vector3<f64>, StampNs)>,
    /// World velocity (ENU), m/s.
    pub velocity: Option<Vector3<f64>>,
    /// `world_from_body` (ENU from FLU) and its measurement time.
    pub attitude: Option<(UnitQuaternion<f64>, StampNs)>,
    /// Body angular rate (FLU), rad/s.
    pub rate_body: Option<Vector3<f64>>,
    /// ODOMETRY reset counter (jumps in the estimate).
    pub reset_counter: u8,
    /// Latest STATUSTEXT.
    pub status_text: String,
    /// Round trip of the last TIMESYNC, ns.
    pub rtt_ns: Option<u64>,
    /// A HOME_POSITION has been received.
    pub home_known: bool,
    /// When the latest message from the autopilot arrived, on our clock.
    pub last_message_ns: StampNs,
    /// The newest timestamp the autopilot has put on a message, µs since its boot: its "now".
    pub autopilot_time_us: u64,
    /// The autopilot's timestamp of `position`, µs since its boot.
    pub position_time_us: Option<u64>,
}

impl Telemetry {
    /// How old the position estimate is on the autopilot's own clock (its newest timestamp less
    /// the estimate's), ns: an estimate that stopped updating, untouched by the link's delay or by
    /// this process being descheduled (which on our clock would look the same).
    pub fn estimate_age_ns(&self) -> Option<u64> {
        self.position_time_us.map(|p| self.autopilot_time_us.saturating_sub(p).saturating_mul(1000))
    }
}

/// The client.
#[derive(Debug)]
pub struct FcClient {
    config: ClientConfig,
    telemetry: Telemetry,
    last_heartbeat_ns: Option<StampNs>,
    next_heartbeat_ns: StampNs,
    queue: VecDeque<Pending>,
    next_command_id: CommandId,
    outcomes: Vec<(CommandId, CommandOutcome)>,
    setpoint: Option<SET_POSITION_TARGET_LOCAL_NED_DATA>,
    next_setpoint_ns: StampNs,
    next_timesync_ns: StampNs,
    /// Autopilot clock minus ours, ns, once TIMESYNC has converged.
    clock_offset_ns: Option<i64>,
    outbox: Vec<MavMessage>,
    /// Frames from other systems or components than the autopilot.
    pub foreign_frames: u64,
    /// Last external-vision position sent (ENU) and the reset counter sent with it.
    vision: Option<(Vector3<f64>, u8)>,
    /// Commands the client sent on its own (stream rates): their outcomes are not the caller's.
    fire_and_forget: Vec<CommandId>,
    params: Vec<PendingParam>,
}

/// Extra wait after an IN_PROGRESS ack before a command times out, s (MAVSDK waits 3 s in all).
const IN_PROGRESS_EXTRA_S: f64 = 2.5;

/// A jump of the external-vision position larger than this between two samples is a relocalisation:
/// the reset counter increments so the EKF resets instead of fusing the jump, m.
const VISION_JUMP_M: f64 = 0.5;

impl FcClient {
    /// A client that has not heard from the autopilot yet.
    pub fn new(config: ClientConfig) -> Self {
        Self {
            config,
            telemetry: Telemetry {
                battery_voltage_v: f32::NAN,
                battery_remaining: f32::NAN,
                ..Telemetry::default()
            },
            last_heartbeat_ns: None,
            next_heartbeat_ns: 0,
            queue: VecDeque::new(),
            next_command_id: 1,
            outcomes: Vec::new(),
            setpoint: None,
            next_setpoint_ns: 0,
            next_timesync_ns: 0,
            clock_offset_ns: None,
            outbox: Vec::new(),
            foreign_frames: 0,
            vision: None,
            fire_and_forget: Vec::new(),
            params: Vec::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// What is known about the autopilot.
    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// Our header for outgoing frames (the link fills the sequence).
    pub fn header(&self) -> MavHeader {
        MavHeader {
            system_id: u32::from(self.config.system_id),
            component_id: self.config.component_id,
            sequence: 0,
        }
    }

    /// Converts an autopilot timestamp (µs since its boot) to our clock, once synchronised.
    fn to_local_ns(&self, remote_us: u64, arrival_ns: StampNs) -> StampNs {
        match self.clock_offset_ns {
            Some(offset) => {
                let local = (remote_us as i64).saturating_mul(1000).saturating_sub(offset);
                // A stamp from the future is an unsynchronised clock, not a measurement.
                (local.max(0) as u64).min(arrival_ns)
            }
            None => arrival_ns,
        }
    }

    /// Handles a frame from the link.
    pub fn on_message(&mut self, now_ns: StampNs, header: &MavHeader, msg: &MavMessage) {
        if header.system_id != u32::from(self.config.target_system) {
            self.foreign_frames += 1;
            return;
        }
        // TIMESYNC requests may come from any component; everything else must be the autopilot's.
        if let MavMessage::TIMESYNC(t) = msg {
            self.on_timesync(now_ns, t);
            return;
        }
        if header.component_id != 1 {
            self.foreign_frames += 1;
            return;
        }
        let t = &mut self.telemetry;
        t.last_message_ns = now_ns;
        if let Some(us) = autopilot_time_us(msg) {
            // Time going back by more than a message's lateness is a reboot: start again from it.
            t.autopilot_time_us = if us.saturating_add(AUTOPILOT_REBOOT_US) < t.autopilot_time_us {
                us
            } else {
                t.autopilot_time_us.max(us)
            };
        }
        match msg {
            MavMessage::HEARTBEAT(h) => {
                self.last_heartbeat_ns = Some(now_ns);
                let reconnected = !t.connected;
                t.connected = true;
                t.armed = h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                t.custom_mode = h.custom_mode;
                t.mode = if h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) {
                    Px4Mode::from_custom_mode(h.custom_mode)
                } else {
                    None
                };
                t.failsafe =
                    matches!(h.system_status, MavState::MAV_STATE_CRITICAL | MavState::MAV_STATE_EMERGENCY);
                if reconnected {
                    // The autopilot may have rebooted: its clock and estimate start over.
                    self.clock_offset_ns = None;
                    self.telemetry.position = None;
                    self.telemetry.attitude = None;
                    self.request_streams();
                }
            }
            MavMessage::EXTENDED_SYS_STATE(e) => {
                t.landed_state = match e.landed_state {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
                    MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
                    MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::Takeoff,
                    MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
                    MavLandedState::MAV_LANDED_STATE_UNDEFINED => LandedState::Undefined,
                };
            }
            MavMessage::SYS_STATUS(s) => {
                if s.voltage_battery != u16::MAX {
                    t.battery_voltage_v = f32::from(s.voltage_battery) / 1000.0;
                }
                if s.battery_remaining >= 0 {
                    t.battery_remaining = f32::from(s.battery_remaining) / 100.0;
                }
            }
            MavMessage::BATTERY_STATUS(b) if b.battery_remaining >= 0 => {
                t.battery_remaining = f32::from(b.battery_remaining) / 100.0;
            }
            MavMessage::ODOMETRY(o) if o.frame_id == MavFrame::MAV_FRAME_LOCAL_NED => {
                let stamp = self.to_local_ns(o.time_usec, now_ns);
                let t = &mut self.telemetry;
                let p = Vector3::new(f64::from(o.x), f64::from(o.y), f64::from(o.z));
                if p.iter().all(|c| c.is_finite()) {
                    t.position = Some((frames::ned_to_enu(&p), stamp));
                    t.position_time_us = Some(o.time_usec);
                }
                if let Some(q) = frames::quat_from_wxyz_f32(o.q) {
                    t.attitude = Some((frames::ned_frd_to_enu_flu(&q), stamp));
                    let v = Vector3::new(f64::from(o.vx), f64::from(o.vy), f64::from(o.vz));
                    if v.iter().all(|c| c.is_finite()) {
                        // PX4's ODOMETRY velocity is in the body frame (child BODY_FRD).
                        let v_ned = if o.child_frame_id == MavFrame::MAV_FRAME_BODY_FRD { q * v } else { v };
                        t.velocity = Some(frames::ned_to_enu(&v_ned));
                    }
                }
                let rate =
                    Vector3::new(f64::from(o.rollspeed), f64::from(o.pitchspeed), f64::from(o.yawspeed));
                if rate.iter().all(|c| c.is_finite()) {
                    t.rate_body = Some(frames::frd_to_flu(&rate));
                }
                t.reset_counter = o.reset_counter;
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                let stamp = self.to_local_ns(u64::from(l.time_boot_ms) * 1000, now_ns);
                let t = &mut self.telemetry;
                let p = Vector3::new(f64::from(l.x), f64::from(l.y), f64::from(l.z));
                // ODOMETRY is the richer source; LOCAL_POSITION_NED fills in when it is not streamed.
                if p.iter().all(|c| c.is_finite()) && t.position.is_none_or(|(_, s)| stamp > s) {
                    t.position = Some((frames::ned_to_enu(&p), stamp));
                    t.position_time_us = Some(u64::from(l.time_boot_ms) * 1000);
                    let v = Vector3::new(f64::from(l.vx), f64::from(l.vy), f64::from(l.vz));
                    t.velocity = Some(frames::ned_to_enu(&v));
                }
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                let stamp = self.to_local_ns(u64::from(a.time_boot_ms) * 1000, now_ns);
                let t = &mut self.telemetry;
                if let Some(q) = frames::quat_from_wxyz_f32([a.q1, a.q2, a.q3, a.q4])
                    && t.attitude.is_none_or(|(_, s)| stamp > s)
                {
                    t.attitude = Some((frames::ned_frd_to_enu_flu(&q), stamp));
                }
            }
            MavMessage::STATUSTEXT(s) => {
                t.status_text = s.text.to_str().unwrap_or("(not UTF-8)").trim_end_matches('\0').to_string();
                tracing::info!("PX4: {}", t.status_text);
            }
            MavMessage::HOME_POSITION(_) => t.home_known = true,
            MavMessage::PARAM_VALUE(v) => {
                // PX4 echoes a PARAM_SET with the value it now holds.
                let name = v.param_id.to_str().unwrap_or_default().trim_end_matches('\0').to_string();
                let value = ParamValue::decode(v.param_value, v.param_type);
                if let Some(i) = self.params.iter().position(|p| {
                    p.retry.sent_ns.is_some()
                        && p.msg.param_id.to_str().is_ok_and(|n| n.trim_end_matches('\0') == name)
                }) {
                    let p = self.params.remove(i);
                    let outcome = if value == Some(p.value) {
                        CommandOutcome::Accepted
                    } else {
                        CommandOutcome::Denied
                    };
                    self.outcomes.push((p.id, outcome));
                }
            }
            MavMessage::COMMAND_ACK(a) => {
                self.on_ack(now_ns, a.command, a.result, a.target_system, a.target_component);
            }
            _ => {}
        }
    }

    fn on_timesync(&mut self, now_ns: StampNs, t: &TIMESYNC_DATA) {
        if t.tc1 == 0 {
            // The autopilot asks: answer with our clock, echoing its stamp.
            self.outbox.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: now_ns as i64,
                ts1: t.ts1,
                target_system: self.config.target_system,
                target_component: 1,
            }));
        } else if (t.target_system == 0 || t.target_system == self.config.system_id)
            && (t.target_component == 0 || t.target_component == self.config.component_id)
            && let Ok(sent) = u64::try_from(t.ts1)
        {
            // An answer to ours: ts1 is our send time, tc1 the autopilot's time at reply.
            if sent <= now_ns {
                let rtt = now_ns - sent;
                self.telemetry.rtt_ns = Some(rtt);
                // Samples with a long round trip say little about the offset.
                if rtt < 50_000_000 {
                    let Some(sample) = t.tc1.checked_sub((sent + rtt / 2) as i64) else { return };
                    self.clock_offset_ns = Some(match self.clock_offset_ns {
                        // A jump of more than 10 ms is a new clock (a reboot), not noise: restart.
                        Some(old) if old.abs_diff(sample) < 10_000_000 => old + (sample - old) / 8,
                        _ => sample,
                    });
                }
            }
        }
    }

    fn on_ack(
        &mut self,
        now_ns: StampNs,
        command: MavCmd,
        result: MavResult,
        target_system: u8,
        target_component: u8,
    ) {
        // An ack addressed to someone else is not ours (MAVSDK checks the same).
        if target_system != 0
            && (target_system != self.config.system_id || target_component != self.config.component_id)
        {
            return;
        }
        let Some(index) =
            self.queue.iter().position(|p| p.msg.command == command && p.retry.sent_ns.is_some())
        else {
            return;
        };
        // An ack sooner than half a round trip after the send cannot answer it: it is a late
        // duplicate for an earlier command with the same id (retried because its ack was slow).
        if let (Some(sent), Some(rtt)) = (self.queue[index].retry.sent_ns, self.telemetry.rtt_ns)
            && now_ns < sent.saturating_add(rtt / 2)
        {
            return;
        }
        let outcome = match result {
            MavResult::MAV_RESULT_ACCEPTED => CommandOutcome::Accepted,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED => CommandOutcome::TemporarilyRejected,
            MavResult::MAV_RESULT_UNSUPPORTED => CommandOutcome::Unsupported,
            MavResult::MAV_RESULT_FAILED => CommandOutcome::Failed,
            MavResult::MAV_RESULT_CANCELLED => CommandOutcome::Cancelled,
            // IN_PROGRESS: the autopilot works on it and will ack again; wait, as MAVSDK does, for
            // a longer timeout instead of resending.
            MavResult::MAV_RESULT_IN_PROGRESS => {
                if let Some(p) = self.queue.get_mut(index) {
                    p.retry.patient_until_ns = now_ns + secs_to_ns(IN_PROGRESS_EXTRA_S);
                }
                return;
            }
            _ => CommandOutcome::Denied,
        };
        if let Some(p) = self.queue.remove(index) {
            self.outcomes.push((p.id, outcome));
        }
    }

    /// Queues a COMMAND_LONG; `params` with NaN where unused. Commands with the same id go one at a
    /// time, as MAVSDK sends them.
    pub fn command(&mut self, command: MavCmd, params: [f32; 7]) -> CommandId {
        let id = self.next_command_id;
        self.next_command_id += 1;
        self.queue.push_back(Pending {
            id,
            msg: COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command,
                target_system: self.config.target_system,
                target_component: 1,
                confirmation: 0,
            },
            retry: Retry::default(),
        });
        id
    }

    /// Queues a VIO odometry sample (world ENU pose, body FLU twist) for PX4's EKF as ODOMETRY: frame
    /// LOCAL_FRD (the VIO's own heading), child BODY_FRD, estimator VIO, with the reset counter
    /// incremented on jumps. Send at 30-50 Hz; EKF2 does not fuse slower streams.
    pub fn send_vision(&mut self, odom: &Odometry) {
        let p: Vector3<f64> = odom.pose.pose.position.into();
        let Some(q) = odom.pose.pose.orientation.to_unit() else { return };
        if !p.iter().all(|c| c.is_finite()) {
            return;
        }
        let reset = match self.vision {
            Some((last, counter)) if (p - last).norm() > VISION_JUMP_M => counter.wrapping_add(1),
            Some((_, counter)) => counter,
            None => 0,
        };
        self.vision = Some((p, reset));
        let p_frd = frames::enu_to_ned(&p);
        let q_frd = frames::enu_flu_to_ned_frd(&q);
        let v_body = frames::flu_to_frd(&odom.twist.twist.linear.into());
        let w_body = frames::flu_to_frd(&odom.twist.twist.angular.into());
        // ROS covariance: 6x6 row-major in (x, y, z, roll, pitch, yaw) of ENU/FLU; MAVLink wants the
        // upper-right triangle in FRD order, NaN first when unknown (all zero in ROS).
        let c = &odom.pose.covariance;
        let mut pose_covariance = [f32::NAN; 21];
        if c.iter().any(|v| *v != 0.0) {
            pose_covariance = [0.0; 21];
            // Diagonal entries: x <- ENU y, y <- ENU x, z, roll, pitch <- FLU pitch, yaw.
            for (index, enu) in [(0, 7), (6, 0), (11, 14), (15, 21), (18, 28), (20, 35)] {
                pose_covariance[index] = c[enu] as f32;
            }
        }
        let ts = self.clock_offset_ns.map_or(odom.header.stamp.as_ns(), |o| {
            (odom.header.stamp.as_ns() as i64).saturating_add(o).max(0) as u64
        });
        self.outbox.push(MavMessage::ODOMETRY(mavlink::dialects::common::ODOMETRY_DATA {
            time_usec: ts / 1000,
            x: p_frd.x as f32,
            y: p_frd.y as f32,
            z: p_frd.z as f32,
            q: frames::quat_to_wxyz_f32(&q_frd),
            vx: v_body.x as f32,
            vy: v_body.y as f32,
            vz: v_body.z as f32,
            rollspeed: w_body.x as f32,
            pitchspeed: w_body.y as f32,
            yawspeed: w_body.z as f32,
            pose_covariance,
            velocity_covariance: [f32::NAN; 21],
            frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            reset_counter: reset,
            estimator_type: mavlink::dialects::common::MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
            quality: 100,
        }));
    }

    /// SET_MESSAGE_INTERVAL for every configured stream (their acks are not waited for: PX4 keeps its
    /// default rate when it refuses).
    fn request_streams(&mut self) {
        let rates = self.config.stream_rates_hz.clone();
        for (id, hz) in rates {
            let interval_us = (1e6 / hz.max(0.01)) as f32;
            let nan = f32::NAN;
            let cmd = self.command(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [id as f32, interval_us, nan, nan, nan, nan, nan],
            );
            self.fire_and_forget.push(cmd);
        }
    }

    /// Sets a PX4 parameter (PARAM_SET, bytewise integers); done when PX4 echoes the new value, with
    /// the same timeout and retries as commands. `Denied` if PX4 echoes another value.
    pub fn set_param(&mut self, name: &str, value: ParamValue) -> CommandId {
        let id = self.next_command_id;
        self.next_command_id += 1;
        let (param_value, param_type) = value.encode();
        self.params.push(PendingParam {
            id,
            msg: PARAM_SET_DATA {
                param_value,
                target_system: self.config.target_system,
                target_component: 1,
                param_id: name.into(),
                param_type,
            },
            value,
            retry: Retry::default(),
        });
        id
    }

    /// Outcomes of finished commands since the last call.
    pub fn take_outcomes(&mut self) -> Vec<(CommandId, CommandOutcome)> {
        let mut outcomes = std::mem::take(&mut self.outcomes);
        outcomes.retain(|(id, outcome)| {
            let own = self.fire_and_forget.contains(id);
            if own && *outcome != CommandOutcome::Accepted {
                tracing::warn!("PX4 kept its default rate for a stream: SET_MESSAGE_INTERVAL {outcome}");
            }
            !own
        });
        self.fire_and_forget.retain(|id| self.queue.iter().any(|p| p.id == *id));
        outcomes
    }

    /// Starts (or replaces) the setpoint stream with a world-frame setpoint; `None` stops it. The new
    /// setpoint goes out on the next poll, then at the stream rate.
    pub fn set_setpoint(&mut self, setpoint: Option<&Setpoint>, now_ns: StampNs) {
        self.setpoint = setpoint.map(|sp| self.to_mavlink(sp, now_ns));
        self.next_setpoint_ns = 0;
    }

    /// True while a setpoint is being streamed.
    pub fn streaming(&self) -> bool {
        self.setpoint.is_some()
    }

    /// A world setpoint as SET_POSITION_TARGET_LOCAL_NED with the type_mask PX4 expects: a bit set for
    /// every NaN (ignored) component.
    pub fn to_mavlink(&self, sp: &Setpoint, now_ns: StampNs) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        let p = frames::enu_to_ned(&sp.position.into());
        let v = frames::enu_to_ned(&sp.velocity.into());
        let a = frames::enu_to_ned(&sp.acceleration.into());
        let yaw = frames::yaw_enu_to_ned(sp.yaw_rad);
        let yaw_rate = frames::yaw_rate_enu_to_ned(sp.yaw_rate_rad_s);
        let mut mask = PositionTargetTypemask::empty();
        let bits = [
            (p.x, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE),
            (p.y, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE),
            (p.z, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE),
            (v.x, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE),
            (v.y, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE),
            (v.z, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE),
            (a.x, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE),
            (a.y, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE),
            (a.z, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE),
            (yaw, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE),
            (yaw_rate, PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE),
        ];
        for (value, bit) in bits {
            if !value.is_finite() {
                mask |= bit;
            }
        }
        let f = |x: f64| if x.is_finite() { x as f32 } else { 0.0 };
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: (now_ns / 1_000_000) as u32,
            x: f(p.x),
            y: f(p.y),
            z: f(p.z),
            vx: f(v.x),
            vy: f(v.y),
            vz: f(v.z),
            afx: f(a.x),
            afy: f(a.y),
            afz: f(a.z),
            yaw: f(yaw),
            yaw_rate: f(yaw_rate),
            type_mask: mask,
            target_system: self.config.target_system,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        }
    }

    /// Everything due at `now_ns`: heartbeat, setpoint, command (re)sends, timesync, answers.
    pub fn poll(&mut self, now_ns: StampNs) -> Vec<MavMessage> {
        let mut out = std::mem::take(&mut self.outbox);
        if self
            .last_heartbeat_ns
            .is_some_and(|t| now_ns.saturating_sub(t) > secs_to_ns(self.config.link_timeout_s))
            && self.telemetry.connected
        {
            tracing::warn!("PX4 link lost: no heartbeat for {} s", self.config.link_timeout_s);
            self.telemetry.connected = false;
        }
        if now_ns >= self.next_heartbeat_ns {
            self.next_heartbeat_ns = now_ns + NS_PER_S;
            out.push(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
            if let Some(key) = self.config.provision_signing
                && !self.telemetry.connected
            {
                out.push(crate::wire::setup_signing(self.config.target_system, key.0));
            }
        }
        if let Some(sp) = &self.setpoint
            && now_ns >= self.next_setpoint_ns
        {
            // Keep the stream's phase (due + period) so a late poll does not stretch every interval;
            // after a stall longer than a period, restart from now rather than burst.
            let period = (NS_PER_S as f64 / self.config.setpoint_rate_hz) as u64;
            let next = self.next_setpoint_ns + period;
            self.next_setpoint_ns =
                if self.next_setpoint_ns == 0 || next <= now_ns { now_ns + period } else { next };
            let mut sp = sp.clone();
            sp.time_boot_ms = (now_ns / 1_000_000) as u32;
            out.push(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp));
        }
        if self.telemetry.connected && now_ns >= self.next_timesync_ns {
            self.next_timesync_ns = now_ns + NS_PER_S;
            out.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: now_ns as i64,
                target_system: self.config.target_system,
                target_component: 1,
            }));
        }
        self.poll_commands(now_ns, &mut out);
        out
    }

    /// When the next poll has something to do (a heartbeat, a setpoint, a command timeout), so the
    /// link task can sleep exactly until then.
    pub fn next_due_ns(&self) -> StampNs {
        let timeout = secs_to_ns(self.config.command_timeout_s);
        let mut due = self.next_heartbeat_ns;
        if self.setpoint.is_some() {
            due = due.min(self.next_setpoint_ns);
        }
        if self.telemetry.connected {
            due = due.min(self.next_timesync_ns);
        }
        // Only the first queued command per id can go out; those behind it wait for it.
        let mut in_flight: Vec<MavCmd> = Vec::new();
        for p in &self.queue {
            if in_flight.contains(&p.msg.command) {
                continue;
            }
            in_flight.push(p.msg.command);
            due = due.min(p.retry.due_ns(timeout));
        }
        for p in &self.params {
            due = due.min(p.retry.due_ns(timeout));
        }
        if !self.outbox.is_empty() {
            due = 0;
        }
        due
    }

    fn poll_commands(&mut self, now_ns: StampNs, out: &mut Vec<MavMessage>) {
        let timeout = secs_to_ns(self.config.command_timeout_s);
        let mut in_flight: Vec<MavCmd> = Vec::new();
        let retries = self.config.command_retries;
        let mut expired = Vec::new();
        for p in &mut self.queue {
            if in_flight.contains(&p.msg.command) {
                continue;
            }
            in_flight.push(p.msg.command);
            match p.retry.attempt(now_ns, timeout, retries) {
                Attempt::Send => out.push(MavMessage::COMMAND_LONG(p.msg.clone())),
                Attempt::Expired => expired.push(p.id),
                Attempt::Wait => {}
            }
        }
        for p in &mut self.params {
            match p.retry.attempt(now_ns, timeout, retries) {
                Attempt::Send => out.push(MavMessage::PARAM_SET(p.msg.clone())),
                Attempt::Expired => expired.push(p.id),
                Attempt::Wait => {}
            }
        }
        for id in expired {
            self.queue.retain(|p| p.id != id);
            self.params.retain(|p| p.id != id);
            self.outcomes.push((id, CommandOutcome::Timeout));
        }
    }
}

/// An autopilot timestamp this far behind the newest one is a reboot, not a late message, µs.
const AUTOPILOT_REBOOT_US: u64 = 5_000_000;

/// The autopilot's timestamp on `msg`, µs since its boot, for the kinds that carry one (HIGHRES_IMU
/// and ATTITUDE stream fastest on PX4; an estimate's own messages carry the estimate's time).
fn autopilot_time_us(msg: &MavMessage) -> Option<u64> {
    let ms = |t: u32| Some(u64::from(t) * 1000);
    match msg {
        MavMessage::ODOMETRY(m) => Some(m.time_usec),
        MavMessage::HIGHRES_IMU(m) => Some(m.time_usec),
        MavMessage::ALTITUDE(m) => Some(m.time_usec),
        MavMessage::ATTITUDE(m) => ms(m.time_boot_ms),
        MavMessage::ATTITUDE_QUATERNION(m) => ms(m.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(m) => ms(m.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(m) => ms(m.time_boot_ms),
        MavMessage::POSITION_TARGET_LOCAL_NED(m) => ms(m.time_boot_ms),
        MavMessage::SYSTEM_TIME(m) => ms(m.time_boot_ms),
        _ => None,
    }
}

/// `[p1, p2, NaN...]`: the parameters of a command that uses the first two.
pub fn params2(p1: f32, p2: f32) -> [f32; 7] {
    [p1, p2, f32::NAN, f32::NAN, f32::NAN, f32::NAN, f32::NAN]
}

#[cfg(test)]
mod tests;
