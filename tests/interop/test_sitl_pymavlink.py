"""Interoperability of `wind-sitl` with pymavlink 2.4.50 on the vehicle's onboard link.

Run by `.ci/run` (`python -m pytest tests/interop`). Needs the debug binary built by
`cargo build -p wind-driver-sitl`; override with WIND_SITL=/path/to/wind-sitl.
The PX4 flow runs twice with the same assertions: against the bundled PX4 personality and
against upstream PX4 SITL (`real_px4`); where they differ, the personality is wrong.
Timing is judged on the vehicle's own clock (time_boot_ms), so a loaded machine does not
make the assertions flaky.
"""
import os
import socket
import subprocess
import time

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")

import pytest  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from real_px4 import RealPx4, real_px4_home  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SITL = os.environ.get("WIND_SITL", os.path.join(ROOT, "target", "debug", "wind-sitl"))

PX4_HOLD = (4 << 16) | (3 << 24)
PX4_RTL = (4 << 16) | (5 << 24)
PX4_OFFBOARD = 6 << 16
LANDED_IN_AIR = 2
# PX4's onboard link (mode "onboard"), as upstream PX4 SITL streamed it: Hz.
PX4_ONBOARD_RATES = [("HEARTBEAT", 1), ("ATTITUDE", 100), ("ATTITUDE_QUATERNION", 50), ("LOCAL_POSITION_NED", 30),
                     ("ODOMETRY", 30), ("HIGHRES_IMU", 50), ("GLOBAL_POSITION_INT", 50), ("GPS_RAW_INT", 8),
                     ("SYS_STATUS", 5), ("EXTENDED_SYS_STATE", 5), ("ATTITUDE_TARGET", 10), ("HOME_POSITION", 0.5),
                     ("BATTERY_STATUS", 0.5)]


def free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Gcs:
    """pymavlink on a vehicle's link, with a clock taken from the vehicle's ATTITUDE time_boot_ms.
    By default it starts the bundled simulator; `real` is a running RealPx4 to talk to instead,
    on its onboard link."""

    def __init__(self, autopilot, extra=(), real=None):
        self.real = real
        if real is None:
            self.port, self.sysid = free_port(), 1
            args = [SITL, "--autopilot", autopilot, "--link", f"udpin:127.0.0.1:{self.port}", "--speed", "1",
                    "--ekf-delay", "1", *extra]
            self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        else:
            self.port, self.sysid = real.onboard_port, real.sysid
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.port}", source_system=255, source_component=190)
        self.counts = {}  # every message type since the start
        self.sim_ms = 0
        self.seen = {}
        self.last_hb_sent = 0.0
        self.heartbeat_msg = None
        self.texts = []
        self.chunked = []  # texts reassembled from MAVLink 2 chunks (id != 0)
        self._chunks = {}
        self.setpoint = None  # (q, thrust) streamed at 20 Hz while set
        self.last_sp_sent = 0.0
        self.last_sp_sim_ms = None

    def close(self):
        if self.real is not None:
            self.real.stop()
            return
        self.proc.terminate()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        assert self.proc.returncode in (0, -15), self.proc.stderr.read().decode()

    def _send_periodic(self):
        now = time.monotonic()
        if now - self.last_hb_sent >= 1.0:
            self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_hb_sent = now
        if self.setpoint is not None and now - self.last_sp_sent >= 0.05:
            q, thrust = self.setpoint
            self.conn.mav.set_attitude_target_send(0, self.sysid, 1, 7, q, 0, 0, 0, thrust)
            self.last_sp_sent = now
            self.last_sp_sim_ms = self.sim_ms

    def pump(self, until=None, wall_timeout=30.0):
        """Receive (and keep sending heartbeats/setpoints) until `until(msg)` is true."""
        deadline = time.monotonic() + wall_timeout
        while time.monotonic() < deadline:
            self._send_periodic()
            m = self.conn.recv_match(blocking=True, timeout=0.01)
            if m is None:
                continue
            t = m.get_type()
            self.seen[t] = self.seen.get(t, 0) + 1
            self.counts[t] = self.counts.get(t, 0) + 1
            if t == "ATTITUDE":
                self.sim_ms = m.time_boot_ms
            elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.heartbeat_msg = m
            elif t == "STATUSTEXT":
                if m.id == 0:
                    self.texts.append((self.sim_ms, m.text.rstrip("\t")))
                else:
                    # MAVLink 2 chunks: same id, chunk_seq 0.., the last one shorter than 50.
                    parts = self._chunks.setdefault(m.id, {})
                    parts[m.chunk_seq] = m.text
                    if len(m.text) < 50:
                        whole = "".join(parts[i] for i in sorted(parts)).rstrip("\t")
                        del self._chunks[m.id]
                        self.texts.append((self.sim_ms, whole))
                        self.chunked.append((len(parts), whole))
            if until is not None and until(m):
                return m
        if until is not None:
            raise AssertionError(f"timed out; seen {self.seen}; texts {self.texts}")
        return None

    def run_for(self, sim_seconds):
        start = None
        def done(m):
            nonlocal start
            if m.get_type() != "ATTITUDE":
                return False
            start = m.time_boot_ms if start is None else start
            return m.time_boot_ms - start >= sim_seconds * 1000
        return self.pump(done, wall_timeout=sim_seconds * 10 + 10)

    def command(self, cmd, *params):
        p = list(params) + [0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        ack = self.pump(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, wall_timeout=10)
        return ack.result

    def request(self, msg_id, name):
        """REQUEST_MESSAGE: True when accepted and the message came (PX4 sends it before its ACK)."""
        before = self.counts.get(name, 0)
        if self.command(512, msg_id) != 0:
            return False
        if self.counts.get(name, 0) == before:
            self.pump(lambda m: m.get_type() == name, wall_timeout=5)
        return True

    def heartbeat(self, pred, wall_timeout=5):
        return self.pump(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and pred(m),
                         wall_timeout=wall_timeout)

    def param_set(self, name, value, ptype):
        self.conn.mav.param_set_send(self.sysid, 1, name.encode(), value, ptype)
        return self.pump(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, wall_timeout=10).param_value

    def param_read(self, name):
        self.conn.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        return self.pump(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, wall_timeout=10).param_value


@pytest.fixture
def px4(tmp_path):
    g = Gcs("px4", extra=["--record", str(tmp_path / "px4.tlog")])
    g.tlog = tmp_path / "px4.tlog"
    yield g
    g.close()
    check_tlog(g.tlog)


def check_tlog(path):
    """pymavlink reads the simulator's tlog: both directions, monotonic timestamps."""
    log = mavutil.mavlink_connection(str(path))
    counts, last_ts, n = {}, 0.0, 0
    while True:
        m = log.recv_match()
        if m is None:
            break
        n += 1
        key = (m.get_type(), m.get_srcSystem())
        counts[key] = counts.get(key, 0) + 1
        assert m._timestamp >= last_ts
        last_ts = m._timestamp
    assert n > 1000, n
    assert counts.get(("HEARTBEAT", 1), 0) >= 5, counts
    # The whole session is there: ATTITUDE (100 Hz) and ATTITUDE_TARGET (10 Hz) keep their ratio.
    att, target = counts.get(("ATTITUDE", 1), 0), counts.get(("ATTITUDE_TARGET", 1), 1)
    assert att > 500 and abs(att / target - 10.0) < 1.0, counts
    assert counts.get(("SET_ATTITUDE_TARGET", 255), 0) > 20, counts
    assert counts.get(("COMMAND_LONG", 255), 0) >= 4, counts


@pytest.fixture
def ardupilot():
    g = Gcs("ardupilot")
    yield g
    g.close()


def measure_rates(gcs, window_s=4.0):
    """Message counts per simulated second over a window."""
    gcs.run_for(1.5)  # estimator origin (1 s) and stream start
    gcs.seen = {}
    gcs.run_for(window_s)
    return {k: v / window_s for k, v in gcs.seen.items()}


def check(rates, name, hz):
    got = rates.get(name, 0.0)
    assert abs(got - hz) <= 0.2 * hz + (0.5 if hz <= 1 else 0), f"{name}: {got:.2f} Hz, expected {hz} +-20% ({rates})"


def climb_and_failsafe(gcs, engage, hover, failsafe_seen):
    q = [1.0, 0.0, 0.0, 0.0]
    gcs.setpoint = (q, hover * 1.3)
    engage()
    z0 = None
    def climbed(m):
        nonlocal z0
        if m.get_type() == "LOCAL_POSITION_NED":
            z0 = m.z if z0 is None else z0
            return m.z < z0 - 1.0
        return False
    gcs.pump(climbed, wall_timeout=30)
    gcs.pump(lambda m: m.get_type() == "EXTENDED_SYS_STATE" and m.landed_state == LANDED_IN_AIR, wall_timeout=10)
    # Stop streaming and time the failsafe on the vehicle's clock.
    gcs.setpoint = None
    t_stop = gcs.last_sp_sim_ms
    gcs.pump(failsafe_seen, wall_timeout=20)
    delay = (gcs.sim_ms - t_stop) / 1000.0
    # The GCS reads the vehicle clock from 100 Hz ATTITUDE, so each end is known to 10 ms.
    assert 0.98 <= delay <= 1.5, f"failsafe after {delay:.3f} s"
    return delay


def px4_flow(px4, name):
    """The PX4 assertions, the same for the bundled personality and for real PX4."""
    rates = measure_rates(px4)
    print(f"{name} onboard-link rates: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(rates.items())))
    for msg, hz in PX4_ONBOARD_RATES:
        check(rates, msg, hz)
    assert px4.heartbeat_msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
    assert px4.param_read("MPC_THR_HOVER") == pytest.approx(0.5)
    # SET_MESSAGE_INTERVAL takes effect on this link; REQUEST_MESSAGE is answered.
    assert px4.command(511, 245, 500000) == 0
    assert px4.command(511, 331, -1) == 0
    after = measure_rates(px4, window_s=3.0)
    check(after, "EXTENDED_SYS_STATE", 2)
    assert after.get("ODOMETRY", 0) == 0, after
    assert px4.request(148, "AUTOPILOT_VERSION")
    assert px4.request(242, "HOME_POSITION")
    # OFFBOARD without a setpoint stream, disarmed: taken (PX4's user intention), but arming
    # is then refused, with a reason longer than one STATUSTEXT that arrives whole in chunks.
    assert px4.command(176, 1, 6, 0) == 0
    px4.heartbeat(lambda m: m.custom_mode == PX4_OFFBOARD and not m.base_mode & 128, wall_timeout=5)
    # base_mode: custom mode only, no stream to stabilise on (real PX4: 1).
    assert px4.heartbeat_msg.base_mode == 1, px4.heartbeat_msg.base_mode
    assert px4.command(400, 1) == mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    px4.pump(lambda m: any(t.startswith("Arming denied") for _, t in px4.chunked), wall_timeout=5)
    n, whole = px4.chunked[-1]
    print(f"{name}: chunked STATUSTEXT ({n} chunks): {whole}")
    assert n >= 2 and len(whole) > 50, (n, whole)
    assert px4.command(176, 1, 4, 3) == 0
    px4.heartbeat(lambda m: m.custom_mode == PX4_HOLD, wall_timeout=5)
    assert px4.heartbeat_msg.base_mode == 29, px4.heartbeat_msg.base_mode  # auto, guided, stabilize, custom

    def engage():
        px4.run_for(1.5)  # the companion's own pre-stream (PX4 would take one fresh setpoint)
        assert px4.command(176, 1, 6, 0) == 0
        # Real PX4 refuses to arm until its heading reference settles (a few seconds after boot).
        for _ in range(10):
            if px4.command(400, 1) == 0:
                break
            px4.run_for(1.0)
        # PX4 reports mode and arming in its next 1 Hz HEARTBEAT.
        px4.heartbeat(lambda m: m.custom_mode == PX4_OFFBOARD and m.base_mode & 128, wall_timeout=5)
        assert px4.heartbeat_msg.base_mode == 145, px4.heartbeat_msg.base_mode  # armed, stabilize, custom

    def failsafe_text(m):
        return m.get_type() == "STATUSTEXT" and m.text.startswith("Failsafe activated")

    delay = climb_and_failsafe(px4, engage, 0.5, failsafe_text)
    print(f"{name}: offboard-loss failsafe after {delay:.3f} s")
    assert any(t == "Takeoff detected" for _, t in px4.texts), px4.texts
    # Without RC the offboard-loss action (COM_OBL_RC_ACT 0, Position) falls back to Return.
    px4.heartbeat(lambda m: m.custom_mode == PX4_RTL and m.base_mode & 128, wall_timeout=5)
    assert px4.heartbeat_msg.base_mode == 157, px4.heartbeat_msg.base_mode  # armed, auto, guided, stabilize, custom
    # In the air without a stream, OFFBOARD is acknowledged but refused in a STATUSTEXT.
    assert px4.command(176, 1, 6, 0) == 0
    px4.pump(lambda m: any("Offboard is currently not available" in t for _, t in px4.texts), wall_timeout=5)
    px4.run_for(1.5)
    assert px4.heartbeat_msg.custom_mode == PX4_RTL


def test_px4_message_set_rates_offboard_and_failsafe(px4):
    px4_flow(px4, "bundled px4")


def test_real_px4_pymavlink_same_assertions():
    """The bundled personality's flow against upstream PX4 SITL, on its onboard link."""
    g = Gcs("px4", real=RealPx4(real_px4_home(), 2))
    try:
        px4_flow(g, "real px4")
    finally:
        g.close()


def test_ardupilot_guided_nogps_thrust_and_timeout(ardupilot):
    ap = ardupilot
    rates = measure_rates(ap)
    for name, hz in [("HEARTBEAT", 1), ("ATTITUDE", 100), ("LOCAL_POSITION_NED", 50), ("SYS_STATUS", 1),
                     ("EKF_STATUS_REPORT", 1), ("EXTENDED_SYS_STATE", 1)]:
        check(rates, name, hz)
    assert ap.heartbeat_msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert ap.param_set("GUID_OPTIONS", 8, mavutil.mavlink.MAV_PARAM_TYPE_INT32) == 8
    assert ap.param_set("GUID_TIMEOUT", 1.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32) == pytest.approx(1.0)
    hover = ap.param_read("MOT_THST_HOVER")

    def engage():
        assert ap.command(176, 1, 20) == 0
        assert ap.command(400, 1) == 0
        ap.pump(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.custom_mode == 20
                and m.base_mode & 128, wall_timeout=5)

    delay = climb_and_failsafe(ap, engage, hover,
                               lambda m: m.get_type() == "STATUSTEXT" and "timed out" in m.text)
    print(f"ArduPilot guided timeout after {delay:.3f} s")
    # Still armed and in GUIDED_NOGPS: ArduPilot levels and holds altitude, it does not land.
    ap.run_for(1.0)
    assert ap.heartbeat_msg.base_mode & 128 and ap.heartbeat_msg.custom_mode == 20
    # ArduCopter: stabilize and manual input always; no guided bit without position control.
    assert ap.heartbeat_msg.base_mode == 209, ap.heartbeat_msg.base_mode
