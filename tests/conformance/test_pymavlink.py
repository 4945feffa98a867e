"""uav-sim as pymavlink sees it: the PX4 SITL identity, mode decoding, the parameter protocol with
PX4's bytewise integers, and the offboard rule (no switch without a setpoint stream)."""

import math
import os
import struct
import time

os.environ["MAVLINK20"] = "1"  # PX4 speaks MAVLink 2; pymavlink picks its dialect at import.
from pymavlink import mavutil  # noqa: E402

import pytest  # noqa: E402
from conftest import free_udp_port, uav_sim  # noqa: E402

NAN = float("nan")


@pytest.fixture()
def px4():
    """A simulator sending its onboard link to a free port, and pymavlink listening there."""
    port = free_udp_port()
    with uav_sim(port):
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
        try:
            hb = conn.wait_heartbeat(timeout=20)
            assert hb is not None, "no heartbeat from uav-sim"
            yield conn, hb
        finally:
            conn.close()


def recv(conn, kind, timeout=5.0, cond=lambda m: True):
    deadline = time.time() + timeout
    while time.time() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=deadline - time.time())
        if m is not None and cond(m):
            return m
    return None


def command(conn, cmd, *params):
    p = list(params) + [NAN] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = recv(conn, "COMMAND_ACK", cond=lambda m: m.command == cmd)
    assert ack is not None, f"no COMMAND_ACK for {cmd}"
    return ack.result


def test_heartbeat_is_px4_sitl(px4):
    conn, hb = px4
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
    # Boot mode with GPS is Hold: custom_mode 0x03040000, base_mode 29 (px4-mavlink.md, table 1.2).
    assert hb.custom_mode == 0x03040000 and hb.base_mode == 29
    assert mavutil.mode_string_v10(hb) in ("LOITER", "AUTO.LOITER", "HOLD")
    assert hb.get_header().mlen > 0 and conn.mavlink20()


def test_parameters_use_px4_bytewise_integers(px4):
    conn, _ = px4
    conn.mav.param_request_list_send(1, 1)
    params = {}
    count = None
    deadline = time.time() + 10
    while time.time() < deadline and (count is None or len(params) < count):
        m = recv(conn, "PARAM_VALUE", timeout=2)
        if m is None:
            break
        count = m.param_count
        params[m.param_id] = m
    assert count is not None and len(params) == count, f"{len(params)} of {count} parameters"
    sysid = params["MAV_SYS_ID"]
    assert sysid.param_type == mavutil.mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 1, "bytewise int32"
    assert math.isclose(params["MIS_TAKEOFF_ALT"].param_value, 2.5)
    # PARAM_SET is echoed with the new value.
    conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 1.5, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = recv(conn, "PARAM_VALUE", cond=lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert echo is not None and math.isclose(echo.param_value, 1.5)


def test_offboard_needs_a_setpoint_stream(px4):
    conn, _ = px4
    offboard = (1, 6, 0)
    assert command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE, *offboard) == \
        mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    text = recv(conn, "STATUSTEXT", cond=lambda m: "offboard" in m.text.lower())
    assert text is not None, "the refusal is explained"
    # Stream a hold point (mask 2552: position + yaw) at 20 Hz for 1.5 s, then switch.
    end = time.time() + 1.5
    while time.time() < end:
        conn.mav.set_position_target_local_ned_send(
            0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 2552, 1.5, 1.5, -1.5, 0, 0, 0, 0, 0, 0, 0, 0)
        # Keep reading meanwhile, as a real client does, so telemetry does not pile up.
        pause = time.time() + 0.05
        while time.time() < pause:
            conn.recv_match(blocking=True, timeout=max(0.0, pause - time.time()))
    assert command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE, *offboard) == mavutil.mavlink.MAV_RESULT_ACCEPTED
    hb = recv(conn, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1 and m.custom_mode == 0x00060000)
    assert hb is not None, "the heartbeat shows OFFBOARD"
    assert hb.base_mode == 17, "OFFBOARD sets the attitude flag only, as PX4"


def test_unknown_commands_are_acked_unsupported(px4):
    conn, _ = px4
    assert command(conn, mavutil.mavlink.MAV_CMD_DO_SET_HOME, 1) == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
    # REQUEST_MESSAGE(AUTOPILOT_VERSION): the message first, then the ack.
    conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, NAN, NAN, NAN, NAN, NAN, NAN)
    first = recv(conn, ["AUTOPILOT_VERSION", "COMMAND_ACK"],
                 cond=lambda m: m.get_type() == "AUTOPILOT_VERSION" or m.command == 512)
    assert first is not None and first.get_type() == "AUTOPILOT_VERSION"


def test_mission_download_is_an_empty_list(px4):
    # QGroundControl downloads missions, fences and rally points on connect; each is an empty list.
    conn, _ = px4
    for mission_type in (0, 1, 2):
        conn.mav.mission_request_list_send(1, 1, mission_type)
        count = recv(conn, "MISSION_COUNT", cond=lambda m: m.mission_type == mission_type)
        assert count is not None and count.count == 0
