//! The autopilot against the rules of `px4-mavlink.md`, driven in-process on simulated time.

// MAVSDK still sends the deprecated REQUEST_AUTOPILOT_CAPABILITIES on retries.
#![allow(deprecated)]

use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_LONG_DATA, MavCmd, MavFrame, MavMessage, MavResult, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
    PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use uav_fc::modes::Px4Mode;
use uav_fc::wire;

use super::streams::{LinkMode, StreamTable, id};
use super::{Profile, Px4, Sensors};
use crate::battery::Battery;
use crate::estimator::{Estimator, EstimatorParams};
use crate::vehicle::{GRAVITY_M_S2, Vehicle, VehicleParams};

const CLIENT: MavHeader = MavHeader { system_id: 245, component_id: 190, sequence: 0 };
const DT_NS: u64 = 4_000_000;

/// One vehicle and its autopilot, no network.
struct Rig {
    px4: Px4,
    vehicle: Vehicle,
    estimator: Estimator,
    battery: Battery,
    streams: StreamTable,
    now_ns: u64,
}

impl Rig {
    fn new(profile: Profile) -> Self {
        let vehicle = Vehicle::new(VehicleParams::default(), Vector3::new(1.0, 1.0, 0.0), 0.0);
        let quiet = EstimatorParams {
            position_noise_m: 0.0,
            velocity_noise_m_s: 0.0,
            drift_m_per_sqrt_s: 0.0,
            yaw_drift_rad_per_sqrt_s: 0.0,
        };
        let estimator = Estimator::new(quiet, ChaCha8Rng::seed_from_u64(1), &vehicle.state);
        let px4 = Px4::new(1, profile, &estimator.latest().0);
        Self {
            px4,
            vehicle,
            estimator,
            battery: Battery::new(5000.0, 18.0),
            streams: StreamTable::new(LinkMode::Onboard),
            now_ns: 0,
        }
    }

    fn send(&mut self, msg: &MavMessage) -> Vec<MavMessage> {
        let (e, t) = self.estimator.latest();
        let s = Sensors::of(&e, t, &self.vehicle.state, &self.battery, 0, 5.0);
        self.px4.handle(self.now_ns, &CLIENT, msg, &mut self.streams, &s)
    }

    fn command(&mut self, command: MavCmd, params: [f32; 7]) -> MavResult {
        let replies = self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }));
        match replies.last() {
            Some(MavMessage::COMMAND_ACK(a)) => {
                assert_eq!(a.command, command);
                assert_eq!((a.target_system, a.target_component), (245, 190), "ack goes back to the sender");
                a.result
            }
            other => panic!("no ack: {other:?}"),
        }
    }

    fn set_mode(&mut self, mode: Px4Mode) -> MavResult {
        let (p1, p2, p3) = mode.set_mode_params(self.px4.armed());
        self.command(MavCmd::MAV_CMD_DO_SET_MODE, [p1, p2, p3, f32::NAN, f32::NAN, f32::NAN, f32::NAN])
    }

    fn arm(&mut self, arm: bool) -> MavResult {
        let p1 = if arm { 1.0 } else { 0.0 };
        self.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [p1, f32::NAN, f32::NAN, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
        )
    }

    /// Steps for `seconds`, streaming `setpoint` at 20 Hz if given.
    fn run(&mut self, seconds: f64, setpoint: Option<&MavMessage>) {
        let steps = (seconds * 250.0) as u64;
        for k in 0..steps {
            self.now_ns += DT_NS;
            if let Some(sp) = setpoint
                && k % 12 == 0
            {
                self.send(sp);
            }
            let (e, t) = self.estimator.latest();
            let s = Sensors::of(&e, t, &self.vehicle.state, &self.battery, 0, 5.0);
            let target = self.px4.update(self.now_ns, 0.004, &s);
            let control = *self.estimator.control();
            self.vehicle.step(0.004, target.as_ref(), &control, &Vector3::zeros());
            self.battery.drain(0.004, self.vehicle.state.thrust_m_s2 / GRAVITY_M_S2);
            self.estimator.update(self.now_ns, 0.004, &self.vehicle.state);
        }
    }
}

/// SET_POSITION_TARGET_LOCAL_NED holding NED `(north, east, down)` with mask 2552 (position + yaw).
fn position_setpoint(north: f32, east: f32, down: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: north,
        y: east,
        z: down,
        yaw: 0.0,
        type_mask: PositionTargetTypemask::from_bits_truncate(2552),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

#[test]
fn heartbeat_bytes_match_the_reference_table() {
    // (mode, custom_mode, base_mode disarmed) from px4-mavlink.md section 1.2.
    let table = [
        (Px4Mode::Posctl, 196_608u32, 81u8),
        (Px4Mode::Hold, 50_593_792, 29),
        (Px4Mode::Takeoff, 33_816_576, 29),
        (Px4Mode::Land, 100_925_440, 29),
        (Px4Mode::Rtl, 84_148_224, 29),
        (Px4Mode::Offboard, 393_216, 17),
    ];
    let mut rig = Rig::new(Profile::Gps);
    for (mode, custom, base) in table {
        rig.px4.mode = mode;
        let bytes =
            wire::encode(MavHeader { system_id: 1, component_id: 1, sequence: 0 }, &rig.px4.heartbeat());
        // MAVLink 2: 10 header bytes, then custom_mode (u32 LE), type, autopilot, base_mode, status, version.
        assert_eq!(bytes[7..10], [0, 0, 0], "message id 0");
        assert_eq!(bytes[10..14], custom.to_le_bytes(), "{mode}");
        assert_eq!(bytes[14], 2, "MAV_TYPE_QUADROTOR");
        assert_eq!(bytes[15], 12, "MAV_AUTOPILOT_PX4");
        assert_eq!(bytes[16], base, "{mode}");
        assert_eq!(bytes[17], 3, "MAV_STATE_STANDBY");
    }
}

#[test]
fn sys_status_bits_follow_the_profile() {
    let bits = |profile| {
        let mut rig = Rig::new(profile);
        rig.run(0.1, None);
        let (e, t) = rig.estimator.latest();
        let s = Sensors {
            estimate: &e,
            estimate_stamp_ns: t,
            truth: &rig.vehicle.state,
            battery: &rig.battery,
            reset_counter: 0,
            ceiling_m: 5.0,
        };
        let MavMessage::SYS_STATUS(st) = rig.px4.build(id::SYS_STATUS, rig.now_ns, &s).unwrap() else {
            panic!()
        };
        let bytes = wire::encode(MavHeader::default(), &MavMessage::SYS_STATUS(st.clone()));
        (st, bytes)
    };
    let (gps, gps_bytes) = bits(Profile::Gps);
    let gps_bit = mavlink::dialects::common::MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
    let prearm = mavlink::dialects::common::MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    assert!(gps.onboard_control_sensors_present.contains(gps_bit));
    assert!(gps.onboard_control_sensors_health.contains(gps_bit | prearm), "armable in Hold with GPS");
    // Golden bytes: present, enabled, health as u32 LE at the start of the payload.
    assert_eq!(gps_bytes[10..14], gps.onboard_control_sensors_present.bits().to_le_bytes());
    let (vio, _) = bits(Profile::Vio);
    assert!(!vio.onboard_control_sensors_present.contains(gps_bit), "no GPS indoors");
    assert!(vio.onboard_control_sensors_health.contains(gps_bit), "absent components report healthy, as PX4");
    assert!(!vio.onboard_control_sensors_health.contains(prearm), "POSCTL needs manual control");
}

#[test]
fn offboard_needs_a_setpoint_stream_first() {
    let mut rig = Rig::new(Profile::Gps);
    assert_eq!(rig.set_mode(Px4Mode::Offboard), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    let sp = position_setpoint(1.0, 1.0, -1.5);
    rig.run(1.0, Some(&sp));
    assert_eq!(rig.set_mode(Px4Mode::Offboard), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(rig.px4.mode(), Px4Mode::Offboard);
    assert_eq!(rig.arm(true), MavResult::MAV_RESULT_ACCEPTED);
    rig.run(8.0, Some(&sp));
    let p = rig.vehicle.state.position;
    assert!((p - Vector3::new(1.0, 1.0, 1.5)).norm() < 0.05, "flew to the setpoint: {p:?}");
}

#[test]
fn losing_the_offboard_stream_triggers_the_failsafe_chain() {
    // GPS: COM_OBL_RC_ACT = 0 (Position) without manual control becomes NAV_RCL_ACT = Return.
    let mut rig = Rig::new(Profile::Gps);
    let sp = position_setpoint(1.0, 1.0, -1.5);
    rig.run(1.0, Some(&sp));
    rig.set_mode(Px4Mode::Offboard);
    rig.arm(true);
    rig.run(5.0, Some(&sp));
    rig.run(1.2, None);
    assert_eq!(rig.px4.mode(), Px4Mode::Rtl);
    assert!(rig.px4.failsafe());
    rig.run(30.0, None);
    assert!(!rig.px4.armed(), "returned, landed and disarmed");
    assert!((rig.vehicle.state.position.xy() - Vector3::new(1.0, 1.0, 0.0).xy()).norm() < 0.3);

    // VIO without an origin: Return cannot run, so Land.
    let mut rig = Rig::new(Profile::Vio);
    rig.run(1.0, Some(&sp));
    assert_eq!(rig.set_mode(Px4Mode::Offboard), MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(rig.arm(true), MavResult::MAV_RESULT_ACCEPTED, "arming in offboard works indoors");
    rig.run(5.0, Some(&sp));
    rig.run(1.2, None);
    assert_eq!(rig.px4.mode(), Px4Mode::Land);
}

#[test]
fn takeoff_ends_in_hold_and_auto_disarm_follows_px4() {
    let mut rig = Rig::new(Profile::Gps);
    assert_eq!(rig.arm(true), MavResult::MAV_RESULT_ACCEPTED);
    rig.run(10.5, None);
    assert!(!rig.px4.armed(), "COM_DISARM_PRFLT: 10 s without takeoff");

    let alt = PARAM_SET_DATA {
        param_value: 1.5,
        target_system: 1,
        target_component: 1,
        param_id: "MIS_TAKEOFF_ALT".into(),
        param_type: mavlink::dialects::common::MavParamType::MAV_PARAM_TYPE_REAL32,
    };
    let echo = rig.send(&MavMessage::PARAM_SET(alt));
    assert!(matches!(&echo[..], [MavMessage::PARAM_VALUE(v)] if (v.param_value - 1.5).abs() < 1e-6));
    assert_eq!(rig.arm(true), MavResult::MAV_RESULT_ACCEPTED);
    let nan = f32::NAN;
    assert_eq!(rig.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [nan; 7]), MavResult::MAV_RESULT_ACCEPTED);
    rig.run(6.0, None);
    assert_eq!(rig.px4.mode(), Px4Mode::Hold);
    assert!((rig.vehicle.state.position.z - 1.5).abs() < 0.15, "{}", rig.vehicle.state.position.z);
    assert_eq!(rig.arm(false), MavResult::MAV_RESULT_TEMPORARILY_REJECTED, "not landed");
    assert_eq!(rig.command(MavCmd::MAV_CMD_NAV_LAND, [nan; 7]), MavResult::MAV_RESULT_ACCEPTED);
    rig.run(6.0, None);
    assert!(!rig.px4.armed(), "COM_DISARM_LAND: 2 s after touchdown");
}

#[test]
fn commands_follow_px4_ack_rules() {
    let mut rig = Rig::new(Profile::Vio);
    let nan = f32::NAN;
    assert_eq!(rig.command(MavCmd::MAV_CMD_DO_SET_HOME, [nan; 7]), MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!(
        rig.command(MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, [nan; 7]),
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    // REQUEST_MESSAGE: the message, then the ACK; HOME_POSITION is denied without a home.
    let request = |rig: &mut Rig, msg_id: u32| {
        rig.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: msg_id as f32,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }))
    };
    let r = request(&mut rig, id::AUTOPILOT_VERSION);
    assert!(
        matches!(&r[..], [MavMessage::AUTOPILOT_VERSION(_), MavMessage::COMMAND_ACK(a)] if a.result == MavResult::MAV_RESULT_ACCEPTED)
    );
    let r = request(&mut rig, id::HOME_POSITION);
    assert!(matches!(&r[..], [MavMessage::COMMAND_ACK(a)] if a.result == MavResult::MAV_RESULT_DENIED));
    assert_eq!(
        rig.set_mode(Px4Mode::Hold),
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        "Hold needs a global position"
    );
    // An origin enables home and Hold.
    let origin = [nan, nan, nan, nan, 47.0, 8.0, 400.0];
    assert_eq!(rig.command(MavCmd::MAV_CMD_DO_SET_GLOBAL_ORIGIN, origin), MavResult::MAV_RESULT_ACCEPTED);
    let r = request(&mut rig, id::HOME_POSITION);
    assert!(matches!(&r[..], [MavMessage::HOME_POSITION(_), MavMessage::COMMAND_ACK(_)]));
    assert_eq!(rig.set_mode(Px4Mode::Hold), MavResult::MAV_RESULT_ACCEPTED);
    // Unsupported parameters with a value are denied; ARM with 0/21196 is a forced disarm, never an arm.
    assert_eq!(
        rig.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 3.0, 5.0, nan, nan, nan]),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        rig.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0, nan, nan, nan, nan, nan]),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert!(!rig.px4.armed());
    assert_eq!(
        rig.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [3.0, nan, nan, nan, nan, nan, nan]),
        MavResult::MAV_RESULT_DENIED
    );
    // Messages for another system are ignored and counted.
    let other = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: 0,
        target_system: 7,
        target_component: 1,
        param_id: "".into(),
    });
    assert!(rig.send(&other).is_empty());
    assert_eq!(rig.px4.counters.not_for_us, 1);
}

#[test]
fn unsupported_frames_are_dropped_with_a_statustext() {
    let mut rig = Rig::new(Profile::Gps);
    let MavMessage::SET_POSITION_TARGET_LOCAL_NED(mut sp) = position_setpoint(1.0, 1.0, -1.5) else {
        unreachable!()
    };
    sp.coordinate_frame = MavFrame::MAV_FRAME_BODY_FRD;
    rig.run(1.0, Some(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)));
    assert!(rig.px4.counters.bad_setpoints > 0);
    assert_eq!(rig.set_mode(Px4Mode::Offboard), MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
    assert!(rig.px4.take_broadcast().iter().any(
        |m| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("unsupported"))
    ));
}
