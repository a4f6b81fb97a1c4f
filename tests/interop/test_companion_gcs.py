"""The README's two-process flow, with a pymavlink ground station on the vehicle's second link.

`wind-sitl --autopilot ardupilot --param GUID_OPTIONS=8` serves the companion on one UDP link
and the ground station on another; `wind-driver fly` flies the default mission. The ground
station, like QGroundControl on 14550, must see the companion through the vehicle (its
HEARTBEAT, its WIND_COV) and get an answer when it commands it: the simulator routes MAVLink
between its links as ArduPilot does.

Needs target/debug/wind-sitl and target/debug/wind-driver (`cargo test` builds both);
override with WIND_SITL / WIND_DRIVER.
"""
import json
import os
import socket
import statistics
import subprocess
import time

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

from pymavlink import mavutil  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SITL = os.environ.get("WIND_SITL", os.path.join(ROOT, "target", "debug", "wind-sitl"))
DRIVER = os.environ.get("WIND_DRIVER", os.path.join(ROOT, "target", "debug", "wind-driver"))
COMPANION = 191
WIND_EAST = 3.0  # m/s, the simulator's constant wind


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ardupilot_two_process_flow_seen_from_a_ground_station(tmp_path):
    companion_port, gcs_port = free_port(), free_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255,
                                     source_component=190)
    sim = subprocess.Popen(
        [SITL, "--autopilot", "ardupilot", "--param", "GUID_OPTIONS=8", "--wind", f"const:0,{WIND_EAST},0",
         "--speed", "4", "--link", f"udpout:127.0.0.1:{companion_port}",
         "--link", f"udpout:127.0.0.1:{gcs_port}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    fly = subprocess.Popen(
        [DRIVER, "fly", "--connect", f"udpin:127.0.0.1:{companion_port}", "--json",
         "--out", str(tmp_path / "logs")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = {"HEARTBEAT": 0, "WIND_COV": 0}
    acks, winds, vehicle_params = [], [], {}
    asked = False
    last_hb = 0.0
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and fly.poll() is None:
            now = time.monotonic()
            if now - last_hb >= 1.0:
                gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                       0, 0, 0)
                last_hb = now
                if not vehicle_params:
                    gcs.mav.param_request_read_send(1, 1, b"GUID_OPTIONS", -1)
            m = gcs.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            t = m.get_type()
            if t == "PARAM_VALUE" and m.get_srcComponent() == 1:
                vehicle_params[m.param_id] = m.param_value
            if m.get_srcComponent() != COMPANION:
                continue
            if t in seen:
                seen[t] += 1
            if t == "WIND_COV":
                winds.append((m.wind_x, m.wind_y))
                if len(winds) >= 15 and not asked:
                    # Ask the companion itself for its estimate, and for something it does not do.
                    gcs.mav.command_long_send(1, COMPANION, 512, 0, 231, 0, 0, 0, 0, 0, 0)
                    gcs.mav.command_long_send(1, COMPANION, 400, 0, 0, 0, 0, 0, 0, 0, 0)
                    asked = True
            if t == "COMMAND_ACK":
                acks.append((m.command, m.result))
        out, err = fly.communicate(timeout=30)
    finally:
        for p in (fly, sim):
            if p.poll() is None:
                p.terminate()
                p.wait(timeout=5)
    summary = json.loads(out.decode().strip().splitlines()[-1])
    print(f"ground station saw from the companion: {seen}, acks {acks}, , "
          f"vehicle GUID_OPTIONS {vehicle_params.get('GUID_OPTIONS')}, "
          f"flight {summary.get('flight_time_s')} s, rmse {summary.get('rmse_m')} m")
    assert vehicle_params.get("GUID_OPTIONS") == 8, vehicle_params
    assert summary["completed"], (summary, err.decode()[-2000:])
    assert fly.returncode == 0, err.decode()[-2000:]
    assert seen["HEARTBEAT"] >= 5, seen
    assert seen["WIND_COV"] >= 15, seen
    # The median estimate over the flight (the first samples converge, the last are the
    # landing, near the ground).
    north = statistics.median(n for n, _ in winds)
    east = statistics.median(e for _, e in winds)
    print(f"median wind estimate N {north:.2f} E {east:.2f} m/s")
    # Through the simulator's EKF telemetry the estimate runs about 9 % high in this flight
    # (mission median 3.27 m/s, with or without the estimate's altitude drift); the landing's
    # samples, which the drift lengthens or shortens, moved the whole median from 3.2x to 3.35.
    assert abs(north) < 0.3 and abs(east - WIND_EAST) < 0.5, (north, east)
    assert (512, 0) in acks, acks  # REQUEST_MESSAGE accepted
    assert (400, 3) in acks, acks  # arming is the autopilot's business: UNSUPPORTED
