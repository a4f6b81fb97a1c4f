"""MAVSDK interoperability: the simulator must look like a healthy vehicle to MAVSDK.

Uses the native MAVSDK binding from PyPI (`mavsdk` >= 4, the C++ library wrapped with
ctypes; no mavsdk_server). It starts `wind-sitl` on a free UDP port, connects MAVSDK to
it and checks, with numbers, the telemetry, action and offboard plugins.

Run:  .venv-mavsdk/bin/python -m pytest tests/interop/test_sitl_mavsdk.py -q -s
The binary is taken from $WIND_SITL, else <repo>/target/debug/wind-sitl.
"""

import asyncio
import json
import math
import os
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
from real_px4 import LoggedProcess, RealPx4, real_px4_home

try:
    import mavsdk  # noqa: F401
except ImportError as e:
    # In CI a missing client is a failure, never a quiet skip of the whole module.
    if os.environ.get("CI") == "true":
        raise
    pytest.skip(f"MAVSDK interop NOT RUN: {e}", allow_module_level=True)

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync, OffboardError  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import (  # noqa: E402
    FixType,
    FlightMode,
    LandedState,
    TelemetryAsync,
)

REPO = Path(__file__).resolve().parents[2]
SITL = Path(os.environ.get("WIND_SITL", REPO / "target" / "debug" / "wind-sitl"))

HOME_LAT, HOME_LON = 47.3977, 8.5456  # PX4 SITL default home
DEG_TOL = 1e-3  # ~100 m
TEST_TIMEOUT_S = 45.0  # hard bound of one test's coroutine

# PX4 custom_mode for OFFBOARD: main mode 6 in bits 16..23; ArduPilot Copter GUIDED is 4.
PX4_CUSTOM_MODE_OFFBOARD = 6 << 16
APM_COPTER_GUIDED = 4


class Clock:
    """Prints the time of each phase (visible with pytest -s)."""

    def __init__(self, name):
        self.name, self.t0 = name, time.monotonic()

    def __call__(self, phase):
        print(f"[{self.name} +{time.monotonic() - self.t0:5.2f} s] {phase}")


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Sim(LoggedProcess):
    """A running wind-sitl listening on udpin:127.0.0.1:port."""

    def __init__(self, autopilot):
        assert SITL.is_file(), f"wind-sitl binary not found at {SITL} (set WIND_SITL or build it)"
        self.port = _free_udp_port()
        self.sysid = 1
        self.log = tempfile.TemporaryFile(mode="w+b")
        self.proc = subprocess.Popen(
            [str(SITL), "--autopilot", autopilot,
             "--link", f"udpin:127.0.0.1:{self.port}",
             "--speed", "1", "--ekf-delay", "1"],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT,
        )


@pytest.fixture
def sim_factory():
    sims = []

    def start(autopilot):
        sim = Sim(autopilot)
        sims.append(sim)
        return sim

    yield start
    for sim in sims:
        sim.stop()


def run(coro):
    asyncio.run(asyncio.wait_for(coro, TEST_TIMEOUT_S))


async def first(agen, pred, timeout, what):
    """First item of the async generator for which pred(item) holds, within timeout seconds."""
    last = []

    async def scan():
        try:
            async for item in agen:
                last[:] = [item]
                if pred(item):
                    return item
        finally:
            await agen.aclose()

    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        got = last[0] if last else "nothing"
        raise AssertionError(f"{what}: not seen within {timeout} s; last received: {got}") from None


async def connect(mavsdk, sim):
    await mavsdk.add_any_connection(f"udpout://127.0.0.1:{sim.port}")
    system = await mavsdk.first_autopilot(timeout_s=15.0)
    assert system is not None, f"no autopilot discovered in 15 s; sim output:\n{sim.output()}"
    assert await system.is_connected()
    return system


HEALTH_FLAGS = (
    "is_gyrometer_calibration_ok",
    "is_accelerometer_calibration_ok",
    "is_magnetometer_calibration_ok",
    "is_local_position_ok",
    "is_global_position_ok",
    "is_home_position_ok",
    "is_armable",
)


async def assert_healthy(tel):
    t0 = time.monotonic()
    health = await first(tel.subscribe_health(),
                         lambda h: all(getattr(h, f) for f in HEALTH_FLAGS), 15.0,
                         "all Health flags True")
    print(f"health all True after {time.monotonic() - t0:.2f} s: {health}")
    assert await tel.health_all_ok()


async def heartbeat_custom_mode(direct, pred, timeout, what, sysid=1):
    msg = await first(direct.subscribe_message("HEARTBEAT"),
                      lambda m: m.system_id == sysid and m.component_id == 1
                      and pred(json.loads(m.fields_json)), timeout, what)
    return json.loads(msg.fields_json)


async def arm(action, tel):
    await action.arm()
    assert await first(tel.subscribe_armed(), bool, 5.0, "armed True")


async def start_offboard(offboard, attitude):
    """MAVSDK's documented pattern: one setpoint, then offboard.start() at once (MAVSDK
    repeats the setpoint at 20 Hz). Real PX4 accepts it, so the simulator must on the first try.
    """
    await offboard.set_attitude(attitude)
    await offboard.start()


async def check_telemetry_on_ground(tel, battery_current=True):
    """Every stream a ground station needs, awaited concurrently (several come at 0.5-1 Hz)."""

    async def attitude():
        q = await first(tel.subscribe_attitude_quaternion(), lambda q: not math.isnan(q.w), 5.0,
                        "attitude_quaternion")
        norm = math.sqrt(q.w**2 + q.x**2 + q.y**2 + q.z**2)
        assert abs(norm - 1.0) < 1e-3, q
        e = await first(tel.subscribe_attitude_euler(), lambda e: not math.isnan(e.roll_deg),
                        5.0, "attitude_euler")
        assert abs(e.roll_deg) < 5.0 and abs(e.pitch_deg) < 5.0, e
        return q, e

    async def local_position():
        pv = await first(tel.subscribe_position_velocity_ned(),
                         lambda p: not math.isnan(p.position.down_m), 5.0,
                         "position_velocity_ned")
        assert abs(pv.position.north_m) < 0.5 and abs(pv.position.east_m) < 0.5, pv
        assert abs(pv.position.down_m) < 0.5 and abs(pv.velocity.down_m_s) < 0.3, pv
        return pv

    async def global_and_home():
        pos = await first(tel.subscribe_position(), lambda p: not math.isnan(p.latitude_deg),
                          5.0, "position")
        assert abs(pos.latitude_deg - HOME_LAT) < DEG_TOL, pos
        assert abs(pos.longitude_deg - HOME_LON) < DEG_TOL, pos
        assert abs(pos.relative_altitude_m) < 1.0, pos
        home = await first(tel.subscribe_home(), lambda h: not math.isnan(h.latitude_deg), 5.0,
                           "home")
        assert abs(home.latitude_deg - HOME_LAT) < DEG_TOL, home
        assert abs(home.longitude_deg - HOME_LON) < DEG_TOL, home
        assert abs(home.absolute_altitude_m - pos.absolute_altitude_m) < 1.0, (home, pos)
        return pos, home

    async def landed():
        state = await first(tel.subscribe_landed_state(), lambda s: s != LandedState.UNKNOWN,
                            5.0, "landed_state")
        assert state == LandedState.ON_GROUND, state
        return state

    async def in_air():
        flag = await first(tel.subscribe_in_air(), lambda a: True, 5.0, "in_air")
        assert flag is False, flag
        return flag

    async def battery():
        bat = await first(tel.subscribe_battery(), lambda b: not math.isnan(b.voltage_v), 5.0,
                          "battery")
        assert 10.0 < bat.voltage_v < 30.0, bat
        assert 0.0 < bat.remaining_percent <= 100.0, bat
        # BATTERY_STATUS: current and consumed charge are known (NaN without it); on the
        # ground the avionics alone draw well under 1 A.
        if not battery_current:
            return bat
        bat = await first(tel.subscribe_battery(),
                          lambda b: not math.isnan(b.current_battery_a)
                          and not math.isnan(b.capacity_consumed_ah), 5.0,
                          "battery current and consumed charge")
        assert 0.0 <= bat.current_battery_a < 1.0, bat
        assert 0.0 <= bat.capacity_consumed_ah < 0.01, bat
        return bat

    async def gps():
        info = await first(tel.subscribe_gps_info(), lambda g: g.fix_type >= FixType.FIX_3D,
                           5.0, "gps_info with 3D fix")
        assert info.num_satellites >= 6, info
        return info

    async def flight_mode():
        mode = await first(tel.subscribe_flight_mode(), lambda m: True, 5.0, "flight_mode")
        assert mode != FlightMode.UNKNOWN, mode
        return mode

    results = await asyncio.gather(attitude(), local_position(), global_and_home(), landed(),
                                   in_air(), battery(), gps(), flight_mode())
    flat = [x for r in results for x in (r if isinstance(r, tuple) else (r,))]
    print("  on ground:", *map(str, flat), sep="\n    ")


async def climb_in_offboard(tel, offboard, direct, custom_mode, min_climb_m, timeout, sysid=1,
                            battery_current=True):
    """After offboard.start(): mode, in_air and the altitude gained (positive up, metres)."""
    hb, _ = await asyncio.gather(
        heartbeat_custom_mode(direct, lambda f: f["custom_mode"] == custom_mode, 3.0,
                              f"HEARTBEAT custom_mode {custom_mode}", sysid),
        first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, 3.0,
              "flight_mode OFFBOARD"))
    assert hb["base_mode"] & 128, hb  # MAV_MODE_FLAG_SAFETY_ARMED
    assert await offboard.is_active()

    down0 = (await tel.position_velocity_ned()).position.down_m
    t0 = time.monotonic()
    pv = await first(tel.subscribe_position_velocity_ned(),
                     lambda p: p.position.down_m < down0 - min_climb_m, timeout,
                     f"climb of {min_climb_m} m")
    print(f"climbed {down0 - pv.position.down_m:.2f} m in {time.monotonic() - t0:.2f} s "
          f"(vz down {pv.velocity.down_m_s:.2f} m/s)")
    assert pv.velocity.down_m_s < 0.0, pv
    await asyncio.gather(
        first(tel.subscribe_in_air(), bool, 5.0, "in_air True"),
        first(tel.subscribe_landed_state(), lambda s: s == LandedState.IN_AIR, 5.0,
              "landed_state IN_AIR"))
    if not battery_current:
        return down0 - pv.position.down_m
    # The rotors now draw the battery: several amps, the pack sags below its resting voltage.
    bat = await first(tel.subscribe_battery(), lambda b: b.current_battery_a > 5.0, 5.0,
                      "battery current > 5 A in the air")
    print(f"in the air: {bat.current_battery_a:.1f} A at {bat.voltage_v:.2f} V")
    assert bat.voltage_v < 16.6, bat
    return down0 - pv.position.down_m


async def px4_flow(sim, name, battery_current=True):
    """Discovery, health, telemetry on the ground, arming, MAVSDK's offboard pattern, a climb,
    offboard.stop() to Hold: the same assertions for the bundled PX4 and a real one."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        clock = Clock(name)
        system = await connect(mavsdk, sim)
        assert await system.autopilot_type() == Autopilot.PX4
        tel, action = TelemetryAsync(system), ActionAsync(system)
        offboard, direct = OffboardAsync(system), MavlinkDirectAsync(system)
        clock("discovered")

        await assert_healthy(tel)
        clock("healthy")
        await check_telemetry_on_ground(tel, battery_current)
        clock("telemetry checked")

        await arm(action, tel)
        clock("armed")
        await start_offboard(offboard, Attitude(0.0, 0.0, 0.0, 0.6))
        clock("offboard.start() accepted at once after one setpoint")
        climbed = await climb_in_offboard(tel, offboard, direct, PX4_CUSTOM_MODE_OFFBOARD,
                                          min_climb_m=1.0, timeout=10.0, sysid=sim.sysid,
                                          battery_current=battery_current)
        assert climbed > 1.0
        clock("climbed, in air")

        await offboard.stop()
        assert not await offboard.is_active()
        await first(tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 3.0,
                    "flight_mode HOLD after offboard.stop()")
        clock("offboard stopped, HOLD")
        assert sim.proc.poll() is None, f"vehicle exited early:\n{sim.output()}"


def test_px4_mavsdk_telemetry_action_offboard(sim_factory):
    sim = sim_factory("px4")
    t0 = time.monotonic()
    run(px4_flow(sim, "px4"))
    print(f"px4 test body: {time.monotonic() - t0:.1f} s")


def test_real_px4_mavsdk_same_assertions():
    """The bundled PX4 personality's test against a real PX4: where they differ, the
    personality is wrong (or the assertion was about the personality, not PX4)."""
    px4 = RealPx4(real_px4_home(), 3)
    try:
        t0 = time.monotonic()
        # SIH's simulated battery reports no current (NaN) and no charge used: a vehicle with a
        # power module does, and the bundled personality models one, so only there is it checked.
        run(px4_flow(px4, "real px4", battery_current=False))
        print(f"real px4 test body: {time.monotonic() - t0:.1f} s")
    finally:
        px4.stop()


def test_ardupilot_mavsdk_guided(sim_factory):
    sim = sim_factory("ardupilot")

    async def body():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk:
            clock = Clock("ardupilot")
            system = await connect(mavsdk, sim)
            assert await system.autopilot_type() == Autopilot.ARDUPILOT
            clock("discovered")
            tel, action = TelemetryAsync(system), ActionAsync(system)
            offboard, direct = OffboardAsync(system), MavlinkDirectAsync(system)

            await assert_healthy(tel)
            gps = await first(tel.subscribe_gps_info(), lambda g: g.fix_type >= FixType.FIX_3D,
                              5.0, "gps_info with 3D fix")
            assert gps.num_satellites >= 6, gps
            pos = await first(tel.subscribe_position(),
                              lambda p: not math.isnan(p.latitude_deg), 5.0, "position")
            assert abs(pos.latitude_deg - HOME_LAT) < DEG_TOL, pos
            assert abs(pos.longitude_deg - HOME_LON) < DEG_TOL, pos
            clock("healthy, GPS and position ok")

            await arm(action, tel)
            clock("armed")
            # MAVSDK maps offboard on ArduPilot Copter to GUIDED (custom_mode 4); thrust in
            # SET_ATTITUDE_TARGET is a climb-rate demand there (0.5 = hold altitude).
            await start_offboard(offboard, Attitude(0.0, 0.0, 0.0, 0.6))
            climbed = await climb_in_offboard(tel, offboard, direct, APM_COPTER_GUIDED,
                                              min_climb_m=0.3, timeout=10.0)
            assert climbed > 0.3
            clock("GUIDED, climbed, in air")
            await offboard.stop()
            assert not await offboard.is_active()
            assert sim.proc.poll() is None, f"sim exited early:\n{sim.output()}"

    t0 = time.monotonic()
    run(body())
    print(f"ardupilot test body: {time.monotonic() - t0:.1f} s")
