//! Outgoing MAVLink: each stream message built from the autopilot state and the estimate, in NED/FRD
//! through `uav_fc::frames`, with PX4's field conventions.

use mavlink::dialects::common::{
    ALTITUDE_DATA, ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, AUTOPILOT_VERSION_DATA, BATTERY_STATUS_DATA,
    EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, GpsFixType, HEARTBEAT_DATA,
    HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavBatteryFunction, MavBatteryType,
    MavEstimatorType, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavProtocolCapability, MavState,
    MavSysStatusSensor as Sensor, MavType, MavVtolState, ODOMETRY_DATA, POSITION_TARGET_LOCAL_NED_DATA,
    SYS_STATUS_DATA, TIMESYNC_DATA,
};
use nalgebra::Vector3;
use uav_fc::frames;
use uav_fc::modes::Px4Mode;
use uav_protocol::StampNs;

use super::streams::id;
use super::{GeoOrigin, Px4, Sensors};

/// Earth radius for the flat-earth projection, m.
const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// PX4 v1.17.0 release as `major<<24 | minor<<16 | patch<<8 | type` (type 255 = release).
const FLIGHT_SW_VERSION: u32 = 1 << 24 | 17 << 16 | 255;

/// The SYS_STATUS sensor bits PX4 reports; health is set unless the component fails, so absent
/// components are "healthy" too (SYS_STATUS.hpp).
fn reported() -> Sensor {
    Sensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | Sensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | Sensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | Sensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | Sensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
        | Sensor::MAV_SYS_STATUS_SENSOR_GPS
        | Sensor::MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        | Sensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | Sensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | Sensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | Sensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | Sensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | Sensor::MAV_SYS_STATUS_AHRS
        | Sensor::MAV_SYS_STATUS_LOGGING
        | Sensor::MAV_SYS_STATUS_SENSOR_BATTERY
}

impl Px4 {
    fn time_boot_ms(now_ns: StampNs) -> u32 {
        (now_ns / 1_000_000) as u32
    }

    /// The geodetic position of a world point (flat earth around the origin).
    fn geodetic(origin: &GeoOrigin, p_enu: &Vector3<f64>) -> (i32, i32, i32) {
        let lat = origin.lat_deg + (p_enu.y / EARTH_RADIUS_M).to_degrees();
        let lon =
            origin.lon_deg + (p_enu.x / (EARTH_RADIUS_M * origin.lat_deg.to_radians().cos())).to_degrees();
        ((lat * 1e7) as i32, (lon * 1e7) as i32, ((origin.alt_m + p_enu.z) * 1e3) as i32)
    }

    /// HEARTBEAT exactly as PX4 fills it.
    pub fn heartbeat(&self) -> MavMessage {
        let system_status = if self.mode == Px4Mode::Termination {
            MavState::MAV_STATE_FLIGHT_TERMINATION
        } else if self.armed && self.failsafe {
            MavState::MAV_STATE_CRITICAL
        } else if self.armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        };
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::from_bits_truncate(self.mode.base_mode(self.armed)),
            system_status,
            mavlink_version: 3,
        })
    }

    /// SYS_STATUS: sensor bits per profile, PREARM_CHECK when arming would pass, battery.
    pub fn sys_status(&self, now_ns: StampNs, s: &Sensors) -> MavMessage {
        let mut present = reported()
            - Sensor::MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            - Sensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE;
        if self.profile == super::Profile::Vio {
            present -= Sensor::MAV_SYS_STATUS_SENSOR_GPS;
        }
        let mut health = reported();
        if !Self::local_position_valid(now_ns, s) {
            health -= Sensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL;
        }
        if self.arming_blocker(now_ns, s).is_none() || self.armed {
            health |= Sensor::MAV_SYS_STATUS_PREARM_CHECK;
        }
        let enabled = present | (reported() - health);
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: present,
            onboard_control_sensors_enabled: enabled,
            onboard_control_sensors_health: health,
            load: 250,
            voltage_battery: (s.battery.voltage_v() * 1e3) as u16,
            current_battery: (s.battery.current_a * 100.0) as i16,
            battery_remaining: (s.battery.remaining() * 100.0).round() as i8,
            ..Default::default()
        })
    }

    /// The stream or requested message `msg_id`, or `None` if it cannot be produced now (HOME_POSITION
    /// without a home, GPS messages without a global position).
    #[expect(clippy::too_many_lines, reason = "a table: one arm per MAVLink message PX4 streams")]
    pub fn build(&self, msg_id: u32, now_ns: StampNs, s: &Sensors) -> Option<MavMessage> {
        let est = s.estimate;
        let p = frames::enu_to_ned(&est.position);
        let v = frames::enu_to_ned(&est.velocity);
        let q = frames::enu_flu_to_ned_frd(&est.attitude);
        let rate = frames::flu_to_frd(&s.truth.rate_body);
        let t_ms = Self::time_boot_ms(now_ns);
        let global = self.global_position_valid(now_ns, s).then_some(self.origin).flatten();
        Some(match msg_id {
            id::HEARTBEAT => self.heartbeat(),
            id::SYS_STATUS => self.sys_status(now_ns, s),
            id::EXTENDED_SYS_STATE => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: self.landed_state(s),
            }),
            id::LOCAL_POSITION_NED => MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: (s.estimate_stamp_ns / 1_000_000) as u32,
                x: p.x as f32,
                y: p.y as f32,
                z: p.z as f32,
                vx: v.x as f32,
                vy: v.y as f32,
                vz: v.z as f32,
            }),
            id::ODOMETRY => {
                // PX4 sends frame LOCAL_NED, child BODY_FRD (velocity in body axes), estimator AUTOPILOT.
                let v_body = q.inverse() * v;
                let mut pose_covariance = [f32::NAN; 21];
                let mut velocity_covariance = [f32::NAN; 21];
                for i in [0, 6, 11] {
                    pose_covariance[i] = 1e-4;
                    velocity_covariance[i] = 1e-4;
                }
                for i in [15, 18, 20] {
                    pose_covariance[i] = 1e-4;
                }
                MavMessage::ODOMETRY(ODOMETRY_DATA {
                    time_usec: s.estimate_stamp_ns / 1000,
                    x: p.x as f32,
                    y: p.y as f32,
                    z: p.z as f32,
                    q: frames::quat_to_wxyz_f32(&q),
                    vx: v_body.x as f32,
                    vy: v_body.y as f32,
                    vz: v_body.z as f32,
                    rollspeed: rate.x as f32,
                    pitchspeed: rate.y as f32,
                    yawspeed: rate.z as f32,
                    pose_covariance,
                    velocity_covariance,
                    frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                    child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                    reset_counter: s.reset_counter,
                    estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
                    quality: 100,
                })
            }
            id::ATTITUDE => {
                let (roll, pitch, yaw) = q.euler_angles();
                MavMessage::ATTITUDE(ATTITUDE_DATA {
                    time_boot_ms: t_ms,
                    roll: roll as f32,
                    pitch: pitch as f32,
                    yaw: yaw as f32,
                    rollspeed: rate.x as f32,
                    pitchspeed: rate.y as f32,
                    yawspeed: rate.z as f32,
                })
            }
            id::ATTITUDE_QUATERNION => {
                let [q1, q2, q3, q4] = frames::quat_to_wxyz_f32(&q);
                MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: t_ms,
                    q1,
                    q2,
                    q3,
                    q4,
                    rollspeed: rate.x as f32,
                    pitchspeed: rate.y as f32,
                    yawspeed: rate.z as f32,
                    repr_offset_q: [0.0; 4],
                })
            }
            id::ALTITUDE => {
                let home_z = self.home.map_or(0.0, |h| h.z);
                let amsl = global.map_or(f32::NAN, |o| (o.alt_m + est.position.z) as f32);
                MavMessage::ALTITUDE(ALTITUDE_DATA {
                    time_usec: now_ns / 1000,
                    altitude_monotonic: est.position.z as f32,
                    altitude_amsl: amsl,
                    altitude_local: est.position.z as f32,
                    altitude_relative: (est.position.z - home_z) as f32,
                    altitude_terrain: f32::NAN,
                    bottom_clearance: est.position.z as f32,
                })
            }
            id::GLOBAL_POSITION_INT => {
                let o = global?;
                let (lat, lon, alt) = Self::geodetic(&o, &est.position);
                let home_z = self.home.map_or(0.0, |h| h.z);
                let yaw_ned = frames::yaw_enu_to_ned(est.attitude.euler_angles().2).to_degrees();
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: t_ms,
                    lat,
                    lon,
                    alt,
                    relative_alt: ((est.position.z - home_z) * 1e3) as i32,
                    vx: (v.x * 100.0) as i16,
                    vy: (v.y * 100.0) as i16,
                    vz: (v.z * 100.0) as i16,
                    hdg: (yaw_ned.rem_euclid(360.0) * 100.0) as u16,
                })
            }
            id::GPS_RAW_INT => {
                if self.profile == super::Profile::Vio {
                    return None;
                }
                let o = self.origin?;
                let (lat, lon, alt) = Self::geodetic(&o, &s.truth.position);
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: now_ns / 1000,
                    lat,
                    lon,
                    alt,
                    eph: 90,
                    epv: 120,
                    vel: (s.truth.velocity.xy().norm() * 100.0) as u16,
                    cog: u16::MAX,
                    fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                    satellites_visible: 12,
                    ..Default::default()
                })
            }
            id::HOME_POSITION => {
                // Only with a global home (HOME_POSITION.hpp: valid_hpos).
                let home = self.home?;
                let o = self.origin?;
                let (latitude, longitude, altitude) = Self::geodetic(&o, &home);
                let h = frames::enu_to_ned(&home);
                MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                    latitude,
                    longitude,
                    altitude,
                    x: h.x as f32,
                    y: h.y as f32,
                    z: h.z as f32,
                    q: [1.0, 0.0, 0.0, 0.0],
                    approach_x: f32::NAN,
                    approach_y: f32::NAN,
                    approach_z: f32::NAN,
                    time_usec: now_ns / 1000,
                })
            }
            id::GPS_GLOBAL_ORIGIN => {
                self.origin?;
                self.origin_message()
            }
            id::BATTERY_STATUS => {
                let mut voltages = [u16::MAX; 10];
                let cell_mv = (s.battery.voltage_v() / 4.0 * 1e3) as u16;
                voltages[..4].fill(cell_mv);
                MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                    current_consumed: s.battery.consumed_mah as i32,
                    energy_consumed: -1,
                    temperature: i16::MAX,
                    voltages,
                    current_battery: (s.battery.current_a * 100.0) as i16,
                    id: 0,
                    battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                    mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                    battery_remaining: (s.battery.remaining() * 100.0).round() as i8,
                    ..Default::default()
                })
            }
            id::TIMESYNC => MavMessage::TIMESYNC(TIMESYNC_DATA {
                tc1: 0,
                ts1: now_ns as i64,
                target_system: 0,
                target_component: 0,
            }),
            id::POSITION_TARGET_LOCAL_NED => {
                let sp = self.offboard_raw.as_ref()?;
                MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
                    time_boot_ms: t_ms,
                    x: sp.x,
                    y: sp.y,
                    z: sp.z,
                    vx: sp.vx,
                    vy: sp.vy,
                    vz: sp.vz,
                    afx: sp.afx,
                    afy: sp.afy,
                    afz: sp.afz,
                    yaw: sp.yaw,
                    yaw_rate: sp.yaw_rate,
                    type_mask: sp.type_mask,
                    coordinate_frame: sp.coordinate_frame,
                })
            }
            id::AUTOPILOT_VERSION => MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
                // PX4's capabilities minus FTP, which this simulator does not implement.
                capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
                    | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                uid: 0x5549_4d00 + u64::from(self.sysid),
                flight_sw_version: FLIGHT_SW_VERSION,
                ..Default::default()
            }),
            _ => return None,
        })
    }

    fn landed_state(&self, s: &Sensors) -> MavLandedState {
        if s.truth.on_ground {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else if self.mode == Px4Mode::Takeoff {
            MavLandedState::MAV_LANDED_STATE_TAKEOFF
        } else if matches!(self.mode, Px4Mode::Land | Px4Mode::Descend) {
            MavLandedState::MAV_LANDED_STATE_LANDING
        } else {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        }
    }
}
