use mavlink::dialects::common::{COMMAND_ACK_DATA, HEARTBEAT_DATA, MavModeFlag, TIMESYNC_DATA};

use super::*;

const PX4: MavHeader = MavHeader { system_id: 1, component_id: 1, sequence: 0 };
const MS: u64 = 1_000_000;

fn heartbeat(mode: Px4Mode, armed: bool) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: mode.custom_mode(),
        base_mode: MavModeFlag::from_bits_truncate(mode.base_mode(armed)),
        ..Default::default()
    })
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: 1,
        target_component: 191,
    })
}

fn ack_for(command: MavCmd, _param1: f32) -> MavMessage {
    ack(command, MavResult::MAV_RESULT_ACCEPTED)
}

fn commands(out: &[MavMessage]) -> usize {
    out.iter().filter(|m| matches!(m, MavMessage::COMMAND_LONG(_))).count()
}

#[test]
fn connects_on_the_autopilot_heartbeat_and_loses_it_after_3_s() {
    let mut c = FcClient::new(ClientConfig::default());
    let out = c.poll(0);
    assert!(matches!(&out[0], MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER));
    assert!(!c.telemetry().connected);
    // A heartbeat from another component (a camera) does not count.
    c.on_message(10 * MS, &MavHeader { component_id: 100, ..PX4 }, &heartbeat(Px4Mode::Hold, false));
    assert!(!c.telemetry().connected);
    c.on_message(20 * MS, &PX4, &heartbeat(Px4Mode::Offboard, true));
    assert!(c.telemetry().connected && c.telemetry().armed);
    // On connection the client asks for the stream rates it needs.
    let intervals: Vec<_> = c
        .poll(25 * MS)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_LONG(l) if l.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                Some((l.param1, l.param2))
            }
            _ => None,
        })
        .collect();
    assert!(intervals.contains(&(331.0, 20_000.0)), "ODOMETRY at 50 Hz: {intervals:?}");
    for id in [331.0f32, 31.0, 245.0, 147.0] {
        c.on_message(26 * MS, &PX4, &ack_for(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id));
    }
    assert!(c.take_outcomes().is_empty(), "the client's own commands are not reported");
    assert_eq!(c.telemetry().mode, Some(Px4Mode::Offboard));
    c.poll(3000 * MS);
    assert!(c.telemetry().connected);
    c.poll(3021 * MS);
    assert!(!c.telemetry().connected);
}

#[test]
fn commands_retry_three_times_then_time_out() {
    let mut c = FcClient::new(ClientConfig::default());
    let id = c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, params2(1.0, f32::NAN));
    let mut sent = 0;
    let mut t = 0;
    while t <= 3000 * MS {
        let out = c.poll(t);
        sent += commands(&out);
        if let Some(MavMessage::COMMAND_LONG(cmd)) =
            out.iter().find(|m| matches!(m, MavMessage::COMMAND_LONG(_)))
        {
            assert!(cmd.param3.is_nan() && cmd.param7.is_nan(), "unused params are NaN");
        }
        t += 10 * MS;
    }
    assert_eq!(sent, 4, "first attempt plus 3 retries");
    assert_eq!(c.take_outcomes(), vec![(id, CommandOutcome::Timeout)]);
}

#[test]
fn acks_match_by_command_and_same_commands_queue() {
    let mut c = FcClient::new(ClientConfig::default());
    let mode =
        c.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 6.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN]);
    let arm = c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, params2(1.0, f32::NAN));
    let arm_again = c.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, params2(1.0, f32::NAN));
    assert_eq!(commands(&c.poll(0)), 2, "one in flight per command id");
    c.on_message(
        MS,
        &PX4,
        &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
    );
    c.on_message(MS, &PX4, &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED));
    let outcomes = c.take_outcomes();
    assert_eq!(outcomes, vec![(arm, CommandOutcome::TemporarilyRejected), (mode, CommandOutcome::Accepted)]);
    assert!(outcomes[0].1.is_retryable());
    assert_eq!(commands(&c.poll(2 * MS)), 1, "the queued arm goes out now");
    // An ack for another client is ignored.
    let mut other = ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_ACCEPTED);
    if let MavMessage::COMMAND_ACK(a) = &mut other {
        a.target_component = 190;
    }
    c.on_message(3 * MS, &PX4, &other);
    assert!(c.take_outcomes().is_empty());
    c.on_message(4 * MS, &PX4, &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(c.take_outcomes(), vec![(arm_again, CommandOutcome::Accepted)]);
}

#[test]
fn setpoints_use_px4_type_masks_in_local_ned() {
    let c = FcClient::new(ClientConfig::default());
    let nan = f64::NAN;
    let position_yaw = Setpoint {
        position: uav_protocol::msg::Point { x: 1.0, y: 2.0, z: 1.5 },
        velocity: uav_protocol::msg::Vector3 { x: nan, y: nan, z: nan },
        acceleration: uav_protocol::msg::Vector3 { x: nan, y: nan, z: nan },
        yaw_rad: 0.0,
        yaw_rate_rad_s: nan,
        ..Default::default()
    };
    let m = c.to_mavlink(&position_yaw, 0);
    assert_eq!(m.type_mask.bits(), 2552, "MAVSDK's position + yaw mask");
    assert_eq!((m.x, m.y, m.z), (2.0, 1.0, -1.5), "ENU (1, 2, 1.5) is NED (2, 1, -1.5)");
    assert!((f64::from(m.yaw) - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "facing east");
    let velocity = Setpoint {
        position: uav_protocol::msg::Point { x: nan, y: nan, z: nan },
        velocity: uav_protocol::msg::Vector3 { x: 0.3, y: 0.0, z: 0.0 },
        ..position_yaw
    };
    assert_eq!(c.to_mavlink(&velocity, 0).type_mask.bits(), 2503, "MAVSDK's velocity + yaw mask");
}

#[test]
fn setpoints_stream_at_the_configured_rate() {
    let mut c = FcClient::new(ClientConfig { setpoint_rate_hz: 20.0, ..ClientConfig::default() });
    c.set_setpoint(Some(&Setpoint::default()), 0);
    let mut n = 0;
    for k in 0..1000u64 {
        n += c
            .poll(k * MS)
            .iter()
            .filter(|m| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)))
            .count();
    }
    assert_eq!(n, 20);
    c.set_setpoint(None, 1000 * MS);
    assert!(!c.streaming());
}

#[test]
fn timesync_is_answered_and_measured() {
    let mut c = FcClient::new(ClientConfig::default());
    let request =
        MavMessage::TIMESYNC(TIMESYNC_DATA { tc1: 0, ts1: 123, target_system: 0, target_component: 0 });
    c.on_message(5 * MS, &PX4, &request);
    let out = c.poll(5 * MS);
    assert!(out.iter().any(|m| matches!(m, MavMessage::TIMESYNC(t) if t.tc1 == 5_000_000 && t.ts1 == 123)));
    c.on_message(6 * MS, &PX4, &heartbeat(Px4Mode::Hold, false));
    let ours = c.poll(10 * MS);
    let Some(MavMessage::TIMESYNC(sent)) =
        ours.iter().find(|m| matches!(m, MavMessage::TIMESYNC(t) if t.tc1 == 0))
    else {
        panic!("no timesync request");
    };
    // The autopilot's clock runs 1 s ahead; the reply arrives 2 ms later.
    let reply = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: sent.ts1 + 1_001_000_000,
        ts1: sent.ts1,
        target_system: 1,
        target_component: 191,
    });
    c.on_message(12 * MS, &PX4, &reply);
    assert_eq!(c.telemetry().rtt_ns, Some(2 * MS));
    assert_eq!(c.clock_offset_ns, Some(1_000_000_000));
}

#[test]
fn vision_goes_out_as_px4_wants_it() {
    let mut c = FcClient::new(ClientConfig::default());
    let mut odom = Odometry::default();
    odom.pose.pose.position = uav_protocol::msg::Point { x: 1.0, y: 2.0, z: 1.5 };
    c.send_vision(&odom);
    odom.pose.pose.position.x = 3.0;
    c.send_vision(&odom);
    let out = c.poll(0);
    let sent: Vec<_> = out
        .iter()
        .filter_map(|m| if let MavMessage::ODOMETRY(o) = m { Some(o.clone()) } else { None })
        .collect();
    assert_eq!(sent.len(), 2);
    assert_eq!((sent[0].x, sent[0].y, sent[0].z), (2.0, 1.0, -1.5), "ENU to the VIO's FRD frame");
    assert_eq!(sent[0].frame_id, MavFrame::MAV_FRAME_LOCAL_FRD);
    assert_eq!(sent[0].child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
    assert_eq!(sent[0].estimator_type, mavlink::dialects::common::MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO);
    assert!(sent[0].pose_covariance[0].is_nan(), "unknown covariance is NaN first");
    assert_eq!((sent[0].reset_counter, sent[1].reset_counter), (0, 1), "a 2 m jump is a reset");
}

#[test]
fn in_progress_waits_longer_without_resending() {
    let mut c = FcClient::new(ClientConfig::default());
    let id = c.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]);
    assert_eq!(commands(&c.poll(0)), 1);
    c.on_message(100 * MS, &PX4, &ack(MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_IN_PROGRESS));
    let mut resent = 0;
    for t in (110..2500).step_by(10) {
        resent += commands(&c.poll(t * MS));
    }
    assert_eq!(resent, 0, "no resend while the autopilot works on it");
    c.on_message(2500 * MS, &PX4, &ack(MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(c.take_outcomes(), vec![(id, CommandOutcome::Accepted)]);
}

#[test]
fn a_late_duplicate_ack_does_not_complete_the_next_command() {
    let mut c = FcClient::new(ClientConfig::default());
    c.on_message(0, &PX4, &heartbeat(Px4Mode::Hold, false));
    // Measure a 100 ms round trip.
    let request = c.poll(0).into_iter().find_map(|m| match m {
        MavMessage::TIMESYNC(t) if t.tc1 == 0 => Some(t),
        _ => None,
    });
    let ts1 = request.unwrap().ts1;
    c.on_message(
        100 * MS,
        &PX4,
        &MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: ts1 + 50 * MS as i64,
            ts1,
            target_system: 1,
            target_component: 191,
        }),
    );
    let arm = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
    let first = c.command(arm, params2(1.0, f32::NAN));
    let second = c.command(arm, params2(1.0, f32::NAN));
    c.poll(200 * MS);
    c.on_message(300 * MS, &PX4, &ack(arm, MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(c.take_outcomes(), vec![(first, CommandOutcome::Accepted)]);
    c.poll(300 * MS); // the second goes out now
    // The first command's duplicate ack arrives 10 ms later: too soon to answer the second.
    c.on_message(310 * MS, &PX4, &ack(arm, MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
    assert!(c.take_outcomes().is_empty());
    c.on_message(400 * MS, &PX4, &ack(arm, MavResult::MAV_RESULT_ACCEPTED));
    assert_eq!(c.take_outcomes(), vec![(second, CommandOutcome::Accepted)]);
}

#[test]
fn the_estimate_age_is_read_on_the_autopilots_clock() {
    use mavlink::dialects::common::{ATTITUDE_QUATERNION_DATA, ODOMETRY_DATA};
    let odometry = |time_usec: u64| {
        MavMessage::ODOMETRY(ODOMETRY_DATA {
            time_usec,
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            q: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
    };
    let attitude = |time_boot_ms: u32| {
        MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
            time_boot_ms,
            q1: 1.0,
            ..Default::default()
        })
    };
    let mut c = FcClient::new(ClientConfig::default());
    assert_eq!(c.telemetry().estimate_age_ns(), None);
    c.on_message(10 * MS, &PX4, &odometry(100_000_000));
    c.on_message(11 * MS, &PX4, &attitude(100_000));
    assert_eq!(c.telemetry().estimate_age_ns(), Some(0));
    // This process was descheduled for 400 ms: the messages arrive late, all at once, but on the
    // autopilot's clock the estimate is as fresh as ever.
    c.on_message(420 * MS, &PX4, &attitude(100_020));
    c.on_message(420 * MS, &PX4, &odometry(100_020_000));
    assert_eq!(c.telemetry().estimate_age_ns(), Some(0));
    // The estimate freezes while the autopilot's clock goes on.
    c.on_message(700 * MS, &PX4, &odometry(100_020_000));
    c.on_message(700 * MS, &PX4, &attitude(100_300));
    assert_eq!(c.telemetry().estimate_age_ns(), Some(280 * MS));
    // A reboot starts the clock again.
    c.on_message(800 * MS, &PX4, &attitude(50));
    c.on_message(801 * MS, &PX4, &odometry(60_000));
    assert_eq!(c.telemetry().estimate_age_ns(), Some(0));
}

#[test]
fn a_signing_client_gives_the_autopilot_its_key_until_it_is_heard() {
    let key = crate::wire::SigningKey([9; 32]);
    let mut c = FcClient::new(ClientConfig { provision_signing: Some(key), ..ClientConfig::default() });
    let setups = |out: &[MavMessage]| {
        out.iter()
            .filter(|m| matches!(m, MavMessage::SETUP_SIGNING(s) if s.secret_key == [9; 32] && s.target_system == 1))
            .count()
    };
    assert_eq!(setups(&c.poll(0)), 1, "with the first heartbeat");
    assert_eq!(setups(&c.poll(500 * MS)), 0, "once a second");
    assert_eq!(setups(&c.poll(1000 * MS)), 1);
    c.on_message(1100 * MS, &PX4, &heartbeat(Px4Mode::Hold, false));
    assert_eq!(setups(&c.poll(2000 * MS)), 0, "heard: it has the key");
    assert_eq!(format!("{key:?}"), "SigningKey(..)", "the key stays out of logs");
    // Lost (a PX4 rebooted without its key sends unsigned, which the link drops): again.
    c.poll(5200 * MS);
    assert!(!c.telemetry().connected);
    assert_eq!(setups(&c.poll(6300 * MS)), 1);
}
