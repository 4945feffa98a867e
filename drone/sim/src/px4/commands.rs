//! Incoming MAVLink: commands with PX4's acknowledgement rules, setpoints with PX4's type_mask
//! semantics, parameters, origin, external vision and timesync.

// PX4 still accepts SET_GPS_GLOBAL_ORIGIN, GET_MESSAGE_INTERVAL and BODY_NED, which MAVLink deprecated;
// so must its stand-in.
#![allow(deprecated)]

use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, GPS_GLOBAL_ORIGIN_DATA, MESSAGE_INTERVAL_DATA, MISSION_COUNT_DATA,
    MavCmd, MavFrame, MavMessage, MavResult, MavSeverity, PositionTargetTypemask as Mask,
    SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA,
};
use nalgebra::{UnitQuaternion, Vector3};
use uav_fc::frames;
use uav_fc::modes::Px4Mode;
use uav_protocol::StampNs;

use super::streams::StreamTable;
use super::{GeoOrigin, Px4, Sensors};
use crate::vehicle::Target;

/// PX4's "magic" ARM_DISARM param2 that forces the action.
const FORCE_MAGIC: f32 = 21196.0;

impl Px4 {
    /// Handles one message from `from`; returns the replies for the link it came on.
    pub fn handle(
        &mut self,
        now_ns: StampNs,
        from: &MavHeader,
        msg: &MavMessage,
        streams: &mut StreamTable,
        s: &Sensors,
    ) -> Vec<MavMessage> {
        let mut out = Vec::new();
        match msg {
            MavMessage::COMMAND_LONG(c) if self.for_us(c.target_system, c.target_component) => {
                out.extend(self.command(now_ns, *from, c, streams, s));
            }
            MavMessage::COMMAND_INT(c) if self.for_us(c.target_system, c.target_component) => {
                // The NaN bit pattern sent as an int is refused, as PX4 does.
                const NAN_AS_INT: i32 = 0x7ff8_0000;
                if c.x == NAN_AS_INT && c.y == NAN_AS_INT {
                    out.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                        command: c.command,
                        result: MavResult::MAV_RESULT_DENIED,
                        progress: 0,
                        result_param2: 0,
                        target_system: from.system_id as u8,
                        target_component: from.component_id,
                    }));
                    return out;
                }
                // COMMAND_INT carries the same commands: x/y are lat/lon * 1e7 for the commands with
                // a location, passed through raw for the others; INT32_MAX means "not set".
                let scale = if located(c.command) { 1e-7 } else { 1.0 };
                let coordinate =
                    |v: i32| if v == i32::MAX { f32::NAN } else { (f64::from(v) * scale) as f32 };
                let as_long = COMMAND_LONG_DATA {
                    param1: c.param1,
                    param2: c.param2,
                    param3: c.param3,
                    param4: c.param4,
                    param5: coordinate(c.x),
                    param6: coordinate(c.y),
                    param7: c.z,
                    command: c.command,
                    target_system: c.target_system,
                    target_component: c.target_component,
                    confirmation: 0,
                };
                out.extend(self.command(now_ns, *from, &as_long, streams, s));
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)
                if self.for_us(sp.target_system, sp.target_component) =>
            {
                self.setpoint(now_ns, sp, s);
            }
            MavMessage::PARAM_REQUEST_LIST(p) if self.for_us(p.target_system, p.target_component) => {
                out.extend((0..self.params.len()).filter_map(|i| self.params.value_message(i)));
            }
            MavMessage::PARAM_REQUEST_READ(p) if self.for_us(p.target_system, p.target_component) => {
                let index = if p.param_index >= 0 {
                    Some(p.param_index as usize)
                } else {
                    p.param_id.to_str().ok().and_then(|name| self.params.index_of(name))
                };
                out.extend(index.and_then(|i| self.params.value_message(i)));
            }
            MavMessage::PARAM_SET(p) if self.for_us(p.target_system, p.target_component) => {
                let name = p.param_id.to_str().unwrap_or_default().to_string();
                match self.params.set(&name, p.param_value, p.param_type) {
                    Ok(i) => out.extend(self.params.value_message(i)),
                    Err(e) => self.say(MavSeverity::MAV_SEVERITY_ERROR, &format!("param set failed: {e:?}")),
                }
            }
            MavMessage::MISSION_REQUEST_LIST(m) if self.for_us(m.target_system, m.target_component) => {
                // No missions, fences or rally points here: an empty list of the type asked for, so
                // QGroundControl's initial download completes.
                out.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: 0,
                    target_system: from.system_id as u8,
                    target_component: from.component_id,
                    mission_type: m.mission_type,
                    opaque_id: 0,
                }));
            }
            MavMessage::SET_GPS_GLOBAL_ORIGIN(o) if o.target_system == self.sysid || o.target_system == 0 => {
                self.set_origin(
                    GeoOrigin {
                        lat_deg: f64::from(o.latitude) * 1e-7,
                        lon_deg: f64::from(o.longitude) * 1e-7,
                        alt_m: f64::from(o.altitude) * 1e-3,
                    },
                    s,
                );
                out.push(self.origin_message());
            }
            MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                // A request: answer with our time, echoing theirs (mavlink_timesync.cpp).
                out.push(MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: now_ns as i64,
                    ts1: t.ts1,
                    target_system: from.system_id as u8,
                    target_component: from.component_id,
                }));
            }
            // Client heartbeats only matter for GCS-loss failsafes, which PX4 disables by default
            // (NAV_DLL_ACT 0); timesync answers need no action.
            MavMessage::HEARTBEAT(_) | MavMessage::TIMESYNC(_) => {}
            MavMessage::ODOMETRY(o) => {
                let position_ned = Vector3::new(f64::from(o.x), f64::from(o.y), f64::from(o.z));
                if position_ned.iter().all(|c| c.is_finite()) {
                    self.external_vision = Some((now_ns, frames::ned_to_enu(&position_ned)));
                }
            }
            MavMessage::VISION_POSITION_ESTIMATE(v) => {
                let position_ned = Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z));
                if position_ned.iter().all(|c| c.is_finite()) {
                    self.external_vision = Some((now_ns, frames::ned_to_enu(&position_ned)));
                }
            }
            MavMessage::COMMAND_LONG(_)
            | MavMessage::COMMAND_INT(_)
            | MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)
            | MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_)
            | MavMessage::SET_GPS_GLOBAL_ORIGIN(_) => self.counters.not_for_us += 1,
            _ => self.counters.unhandled += 1,
        }
        out
    }

    fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == self.sysid || target_system == 0)
            && (target_component == 1 || target_component == 0)
    }

    fn set_origin(&mut self, origin: GeoOrigin, s: &Sensors) {
        self.origin = Some(origin);
        // With an origin the EKF has a global position; home is set where the vehicle is.
        if self.home.is_none() {
            self.home = Some(s.estimate.position);
        }
        self.say(MavSeverity::MAV_SEVERITY_INFO, "EKF global origin set");
    }

    pub(super) fn origin_message(&self) -> MavMessage {
        let o = self.origin.unwrap_or(super::SITL_ORIGIN);
        MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
            latitude: (o.lat_deg * 1e7) as i32,
            longitude: (o.lon_deg * 1e7) as i32,
            altitude: (o.alt_m * 1e3) as i32,
            time_usec: 0,
        })
    }

    fn command(
        &mut self,
        now_ns: StampNs,
        from: MavHeader,
        c: &COMMAND_LONG_DATA,
        streams: &mut StreamTable,
        s: &Sensors,
    ) -> Vec<MavMessage> {
        let mut out = Vec::new();
        let result = if let Some(bad) = unsupported_param(c) {
            self.say(
                MavSeverity::MAV_SEVERITY_ERROR,
                &format!("param{bad} not supported for {}", c.command as u32),
            );
            MavResult::MAV_RESULT_DENIED
        } else if near_int32_max(c.param5) && near_int32_max(c.param6) {
            // "looks like INT32_MAX sent in COMMAND_LONG"
            MavResult::MAV_RESULT_DENIED
        } else {
            match c.command {
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(now_ns, c, s),
                MavCmd::MAV_CMD_DO_SET_MODE => self.set_mode(now_ns, c, s),
                MavCmd::MAV_CMD_NAV_TAKEOFF => self.request_mode(now_ns, Px4Mode::Takeoff, s),
                MavCmd::MAV_CMD_NAV_LAND => self.request_mode(now_ns, Px4Mode::Land, s),
                MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => self.request_mode(now_ns, Px4Mode::Rtl, s),
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                    if streams.set_interval(c.param1 as u32, c.param2) {
                        MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        MavResult::MAV_RESULT_FAILED
                    }
                }
                MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => {
                    out.push(Self::interval_message(streams, c.param1 as u32));
                    MavResult::MAV_RESULT_ACCEPTED
                }
                MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                    // The message first, then the ACK (handle_request_message_command).
                    let id = c.param1 as u32;
                    let reply = if id == MESSAGE_INTERVAL_ID {
                        Some(Self::interval_message(streams, c.param2 as u32))
                    } else {
                        self.build(id, now_ns, s)
                    };
                    match reply {
                        Some(m) => {
                            out.push(m);
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        None => MavResult::MAV_RESULT_DENIED,
                    }
                }
                MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN => {
                    if c.param5.is_finite() && c.param6.is_finite() {
                        let origin = GeoOrigin {
                            lat_deg: f64::from(c.param5),
                            lon_deg: f64::from(c.param6),
                            alt_m: if c.param7.is_finite() { f64::from(c.param7) } else { 0.0 },
                        };
                        self.set_origin(origin, s);
                        out.push(self.origin_message());
                        MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        MavResult::MAV_RESULT_DENIED
                    }
                }
                _ => MavResult::MAV_RESULT_UNSUPPORTED,
            }
        };
        out.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: c.command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: from.system_id as u8,
            target_component: from.component_id,
        }));
        out
    }

    fn arm_disarm(&mut self, now_ns: StampNs, c: &COMMAND_LONG_DATA, s: &Sensors) -> MavResult {
        let forced = (c.param2 - FORCE_MAGIC).abs() < 0.5;
        match c.param1.round() as i32 {
            1 if self.armed => MavResult::MAV_RESULT_ACCEPTED,
            1 => {
                // Over MAVLink the magic number does not bypass the preflight checks (PX4 >= 1.13).
                if let Some(why) = self.arming_blocker(now_ns, s) {
                    self.say(MavSeverity::MAV_SEVERITY_CRITICAL, &format!("Arming denied: {why}"));
                    return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                self.armed = true;
                self.took_off = false;
                self.failsafe = false;
                self.say(MavSeverity::MAV_SEVERITY_INFO, "Armed by external command");
                MavResult::MAV_RESULT_ACCEPTED
            }
            0 if !self.armed => MavResult::MAV_RESULT_ACCEPTED,
            0 => {
                if !s.truth.on_ground && !forced {
                    self.say(MavSeverity::MAV_SEVERITY_CRITICAL, "Disarming denied: not landed");
                    return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                }
                self.disarm();
                self.say(MavSeverity::MAV_SEVERITY_INFO, "Disarmed by external command");
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => {
                self.say(MavSeverity::MAV_SEVERITY_ERROR, "Unsupported ARM_DISARM param");
                MavResult::MAV_RESULT_DENIED
            }
        }
    }

    fn set_mode(&mut self, now_ns: StampNs, c: &COMMAND_LONG_DATA, s: &Sensors) -> MavResult {
        let base = c.param1 as u8;
        let mode = if base & uav_fc::modes::FLAG_CUSTOM != 0 {
            Px4Mode::from_main_sub(c.param2 as u8, if c.param3.is_finite() { c.param3 as u8 } else { 0 })
        } else if base & uav_fc::modes::FLAG_AUTO != 0 {
            Some(Px4Mode::Mission)
        } else if base & uav_fc::modes::FLAG_MANUAL != 0 && base & uav_fc::modes::FLAG_GUIDED != 0 {
            Some(Px4Mode::Posctl)
        } else if base & uav_fc::modes::FLAG_MANUAL != 0 && base & uav_fc::modes::FLAG_STABILIZE != 0 {
            Some(Px4Mode::Stabilized)
        } else if base & uav_fc::modes::FLAG_MANUAL != 0 {
            Some(Px4Mode::Manual)
        } else {
            None
        };
        if let Some(mode) = mode {
            self.request_mode(now_ns, mode, s)
        } else {
            self.say(MavSeverity::MAV_SEVERITY_ERROR, "Unsupported mode");
            MavResult::MAV_RESULT_DENIED
        }
    }

    /// A user mode change: ACCEPTED if the mode can run (AUTO.LAND always can), TEMPORARILY_REJECTED
    /// with the reason in a STATUSTEXT otherwise.
    fn request_mode(&mut self, now_ns: StampNs, mode: Px4Mode, s: &Sensors) -> MavResult {
        if mode == self.mode {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let blocked = if mode == Px4Mode::Land { None } else { self.cannot_run(mode, now_ns, s) };
        if let Some(why) = blocked {
            self.say(MavSeverity::MAV_SEVERITY_CRITICAL, &format!("{mode} not possible: {why}"));
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        let mode = if mode == Px4Mode::Land && !Self::local_position_valid(now_ns, s) {
            Px4Mode::Descend
        } else {
            mode
        };
        self.failsafe = false;
        self.enter(mode, s);
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn interval_message(streams: &StreamTable, id: u32) -> MavMessage {
        MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            interval_us: streams.interval_us(id),
            message_id: id as u16,
        })
    }

    /// SET_POSITION_TARGET_LOCAL_NED (handle_message_set_position_target_local_ned): every valid one
    /// is proof of life for offboard, in any mode; the target is used only in OFFBOARD.
    fn setpoint(&mut self, now_ns: StampNs, sp: &SET_POSITION_TARGET_LOCAL_NED_DATA, s: &Sensors) {
        let frame = sp.coordinate_frame;
        if frame != MavFrame::MAV_FRAME_LOCAL_NED && frame != MavFrame::MAV_FRAME_BODY_NED {
            self.counters.bad_setpoints += 1;
            self.say(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                &format!("coordinate frame {} unsupported", frame as u32),
            );
            return;
        }
        let m = sp.type_mask;
        let take = |ignore: Mask, v: f32| if m.contains(ignore) { f64::NAN } else { f64::from(v) };
        let mut pos = Vector3::new(
            take(Mask::POSITION_TARGET_TYPEMASK_X_IGNORE, sp.x),
            take(Mask::POSITION_TARGET_TYPEMASK_Y_IGNORE, sp.y),
            take(Mask::POSITION_TARGET_TYPEMASK_Z_IGNORE, sp.z),
        );
        let mut vel = Vector3::new(
            take(Mask::POSITION_TARGET_TYPEMASK_VX_IGNORE, sp.vx),
            take(Mask::POSITION_TARGET_TYPEMASK_VY_IGNORE, sp.vy),
            take(Mask::POSITION_TARGET_TYPEMASK_VZ_IGNORE, sp.vz),
        );
        let mut acc = Vector3::new(
            take(Mask::POSITION_TARGET_TYPEMASK_AX_IGNORE, sp.afx),
            take(Mask::POSITION_TARGET_TYPEMASK_AY_IGNORE, sp.afy),
            take(Mask::POSITION_TARGET_TYPEMASK_AZ_IGNORE, sp.afz),
        );
        if m.contains(Mask::POSITION_TARGET_TYPEMASK_FORCE_SET) && acc.iter().any(|a| a.is_finite()) {
            self.counters.bad_setpoints += 1;
            return;
        }
        if frame == MavFrame::MAV_FRAME_BODY_NED {
            // Position is not supported in BODY_NED; velocity turns with yaw only, acceleration with the
            // full attitude.
            pos = Vector3::repeat(f64::NAN);
            let q_ned = frames::enu_flu_to_ned_frd(&s.estimate.attitude);
            let yaw_only = UnitQuaternion::from_euler_angles(0.0, 0.0, q_ned.euler_angles().2);
            vel = yaw_only * vel;
            acc = q_ned * acc;
        }
        let any = |v: &Vector3<f64>| v.iter().any(|c| c.is_finite());
        if !any(&pos) && !any(&vel) && !any(&acc) {
            self.counters.bad_setpoints += 1;
            return;
        }
        let yaw = take(Mask::POSITION_TARGET_TYPEMASK_YAW_IGNORE, sp.yaw);
        let yaw_rate = take(Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE, sp.yaw_rate);
        self.offboard_last_ns = Some(now_ns);
        self.offboard_raw = Some(sp.clone());
        self.offboard_target = Some(Target {
            position: frames::ned_to_enu(&pos),
            velocity: frames::ned_to_enu(&vel),
            acceleration: frames::ned_to_enu(&acc),
            yaw_rad: frames::yaw_ned_to_enu(yaw),
            yaw_rate_rad_s: frames::yaw_rate_ned_to_enu(yaw_rate),
        });
    }
}

/// Commands whose COMMAND_INT x/y are a location (lat/lon * 1e7), as PX4 lists them.
fn located(command: MavCmd) -> bool {
    matches!(
        command,
        MavCmd::MAV_CMD_NAV_LAND
            | MavCmd::MAV_CMD_NAV_TAKEOFF
            | MavCmd::MAV_CMD_DO_REPOSITION
            | MavCmd::MAV_CMD_DO_SET_HOME
            | MavCmd::MAV_CMD_DO_SET_ROI_LOCATION
            | MavCmd::MAV_CMD_DO_ORBIT
            | MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN
    )
}

/// MESSAGE_INTERVAL's id, answered by REQUEST_MESSAGE with param2 as the asked-about message.
const MESSAGE_INTERVAL_ID: u32 = 244;

fn near_int32_max(v: f32) -> bool {
    // i32::MAX is not an f32: it rounds to 2^31, exactly 1 away.
    (f64::from(v) - f64::from(i32::MAX)).abs() <= 1.0
}

/// The first parameter a command does not support but was given a value other than NaN or 0
/// (`mavlink_command_params.hpp`, PX4 main since 2026-07).
fn unsupported_param(c: &COMMAND_LONG_DATA) -> Option<usize> {
    let supported: &[usize] = match c.command {
        MavCmd::MAV_CMD_DO_SET_MODE => &[1, 2, 3],
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => &[1, 2],
        MavCmd::MAV_CMD_NAV_TAKEOFF => &[1, 4, 5, 6, 7],
        MavCmd::MAV_CMD_NAV_LAND => &[1, 2, 4, 5, 6, 7],
        _ => return None,
    };
    let params = [c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7];
    (1..=7).find(|i| !(supported.contains(i) || params[i - 1].is_nan() || params[i - 1] == 0.0))
}
