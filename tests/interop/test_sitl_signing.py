"""MAVLink 2 signing of `wind-sitl --signing-key`, checked by a third-party signer: pymavlink's own
signing. The simulator follows PX4's rules: unsigned commands are dropped (HEARTBEAT may come
unsigned), a command signed with the right key is obeyed, a replayed frame is dropped, and each
refusal is said in a STATUSTEXT at most once a second.
"""
import os

from test_sitl_pymavlink import Gcs


KEY = bytes(range(100, 132))


def key_file(tmp_path):
    p = tmp_path / "signing.key"
    p.write_text(KEY.hex() + "\n")
    os.chmod(p, 0o600)
    return p


def acks(gcs, command, sim_seconds):
    """COMMAND_ACKs for `command` seen while running `sim_seconds` of simulated time."""
    got = []
    start = None

    def done(m):
        nonlocal start
        if m.get_type() == "COMMAND_ACK" and m.command == command:
            got.append(m.result)
        if m.get_type() == "ATTITUDE":
            start = m.time_boot_ms if start is None else start
            return m.time_boot_ms - start >= sim_seconds * 1000
        return False

    gcs.pump(done, wall_timeout=sim_seconds * 10 + 10)
    return got


def armed(gcs):
    gcs.pump(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, wall_timeout=5)
    return bool(gcs.heartbeat_msg.base_mode & 128)


def test_unsigned_arm_is_ignored_signed_is_obeyed_replay_is_dropped(tmp_path):
    g = Gcs("px4", extra=["--signing-key", str(key_file(tmp_path))])
    try:
        g.run_for(1.5)  # the estimator's origin; the vehicle's frames (signed) read unchecked

        # An unsigned ARM: no answer, still disarmed, and the vehicle says why.
        g.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert acks(g, 400, 2.0) == []
        assert not armed(g)
        dropped = [t for _, t in g.texts if t.startswith("Signing: dropped")]
        assert dropped and "unsigned" in dropped[-1], g.texts

        # A flood of unsigned commands: the notice stays at one a second.
        before = len([t for _, t in g.texts if t.startswith("Signing: dropped")])
        for _ in range(3):
            for _ in range(20):
                g.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            assert acks(g, 400, 1.0) == []
        notices = len([t for _, t in g.texts if t.startswith("Signing: dropped")]) - before
        print(f"60 unsigned ARMs over 3 s: {notices} STATUSTEXT notices")
        assert 2 <= notices <= 4, g.texts
        times = [t for t, text in g.texts if text.startswith("Signing: dropped")]
        assert all(b - a >= 990 for a, b in zip(times, times[1:])), times

        # pymavlink signs with the right key: the ARM is obeyed.
        g.conn.setup_signing(KEY, sign_outgoing=True, link_id=1)
        g.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert acks(g, 400, 1.0) == [0]
        assert armed(g)

        # A signed frame sent twice: the copy's timestamp is not newer, so it is dropped.
        msg = g.conn.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        g.conn.mav.send(msg)
        assert acks(g, 512, 1.0) == [0]
        g.conn.write(msg.get_msgbuf())
        assert acks(g, 512, 1.5) == []
        replayed = [t for _, t in g.texts if t.startswith("Signing: dropped")][-1]
        assert "1 replayed" in replayed, g.texts

        # Signed with another key: the DISARM is dropped too (unanswered). pymavlink
        # then refuses the vehicle's frames as well, so it listens with the right key back.
        g.conn.setup_signing(bytes(32 * [7]), sign_outgoing=True, link_id=1)
        g.conn.mav.command_long_send(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)
        g.conn.setup_signing(KEY, sign_outgoing=True, link_id=1)
        assert acks(g, 400, 1.5) == []
        bad = [t for _, t in g.texts if t.startswith("Signing: dropped")][-1]
        assert "1 bad signature" in bad, g.texts
    finally:
        g.close()


def test_first_setup_signing_is_accepted_unsigned_and_then_enforced():
    g = Gcs("px4")
    try:
        g.run_for(1.5)
        # No key yet: the first SETUP_SIGNING may come unsigned (PX4's rule).
        g.conn.mav.setup_signing_send(1, 1, list(KEY), 0)
        g.pump(lambda m: m.get_type() == "STATUSTEXT" and "new key set" in m.text, wall_timeout=10)
        # From now on an unsigned ARM is dropped, and a second, unsigned SETUP_SIGNING too.
        g.conn.mav.setup_signing_send(1, 1, [1] * 32, 0)
        g.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert acks(g, 400, 1.5) == []
        assert not any("new key set" in t for _, t in g.texts[1:]), g.texts
        # Signed with the first key: obeyed.
        g.conn.setup_signing(KEY, sign_outgoing=True, link_id=2)
        g.conn.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert acks(g, 400, 1.0) == [0]
        assert armed(g)
        # Armed, a signed key change is refused.
        g.conn.mav.setup_signing_send(1, 1, [1] * 32, 0)
        g.pump(lambda m: m.get_type() == "STATUSTEXT" and "refused while armed" in m.text, wall_timeout=10)
    finally:
        g.close()
