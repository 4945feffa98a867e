"""MAVSDK-Python (the gRPC wrapper and its bundled mavsdk_server) flies uav-sim in the gps profile the
way its official examples fly PX4 SITL: connect, wait for health, arm, take off, offboard position
NED, land, disarm."""

import asyncio

import mavsdk_grpc as mavsdk
from mavsdk_grpc.offboard import PositionNedYaw

from conftest import free_tcp_port, free_udp_port, uav_sim


async def fly(port):
    drone = mavsdk.System(port=free_tcp_port())
    await drone.connect(system_address=f"udpin://0.0.0.0:{port}")
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    async for health in drone.telemetry.health():
        if health.is_global_position_ok and health.is_home_position_ok and health.is_armable:
            break
    await drone.action.set_takeoff_altitude(1.5)
    await drone.action.arm()
    await drone.action.takeoff()
    async for position in drone.telemetry.position():
        if position.relative_altitude_m > 1.3:
            break
    # offboard_position_ned.py: a setpoint first, then start, then move.
    await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -1.5, 0.0))
    await drone.offboard.start()
    await drone.offboard.set_position_ned(PositionNedYaw(1.0, 0.5, -1.5, 90.0))
    async for pv in drone.telemetry.position_velocity_ned():
        p = pv.position
        if abs(p.north_m - 1.0) < 0.1 and abs(p.east_m - 0.5) < 0.1:
            break
    await drone.offboard.stop()  # Hold, which needs the global position of the gps profile
    await drone.action.land()
    async for in_air in drone.telemetry.in_air():
        if not in_air:
            break
    async for armed in drone.telemetry.armed():
        if not armed:
            break
    mode = None
    async for m in drone.telemetry.flight_mode():
        mode = m
        break
    return mode


def test_mavsdk_flies_the_simulator():
    port = free_udp_port()
    with uav_sim(port):
        mode = asyncio.run(asyncio.wait_for(fly(port), timeout=120))
    assert mode is not None
