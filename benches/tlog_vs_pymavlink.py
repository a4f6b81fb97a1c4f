#!/usr/bin/env python3
"""The tlog reader side by side with pymavlink 2.4.50 on the same file.

Usage: .venv/bin/python benches/tlog_vs_pymavlink.py [FILE.tlog] [--copies N]

Without FILE it uses tests/data/tlogs/apm-copter-2013-v1.tlog repeated 4 times (64 748 messages).
Prints one JSON object: pymavlink's recv_match() decode rate, wind-driver's decode-only rate
(`bench --tlog`), the wall time of the whole `wind-driver replay --json` process, and the ratios.
Build first: cargo build --release.
"""
import json
import os
import subprocess
import sys
import tempfile
import time

from pymavlink import mavutil

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "wind-driver")


def pymavlink_rate(path):
    m = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    n = 0
    t = time.perf_counter()
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA":
            n += 1
    return n, n / (time.perf_counter() - t), time.perf_counter() - t


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    copies = 4
    if "--copies" in sys.argv:
        copies = int(sys.argv[sys.argv.index("--copies") + 1])
    if args:
        path = args[0]
    else:
        src = open(os.path.join(ROOT, "tests/data/tlogs/apm-copter-2013-v1.tlog"), "rb").read()
        fd, path = tempfile.mkstemp(suffix=".tlog")
        os.write(fd, src * copies)
        os.close(fd)
    n_py, rate_py, secs_py = pymavlink_rate(path)
    ours = json.loads(subprocess.check_output([BIN, "bench", "--tlog", path]))["tlog_decode"]
    t = time.perf_counter()
    rep = json.loads(subprocess.check_output([BIN, "replay", path, "--json"]))
    replay_s = time.perf_counter() - t
    print(json.dumps({
        "file": path,
        "messages_pymavlink": n_py,
        "messages_wind_driver": ours["messages"],
        "messages_replay": rep["messages"],
        "pymavlink_msgs_per_s": round(rate_py),
        "decode_msgs_per_s": ours["msgs_per_s"],
        "decode_speedup": round(ours["msgs_per_s"] / rate_py, 1),
        "pymavlink_decode_s": round(secs_py, 3),
        "replay_process_s": round(replay_s, 3),
        "replay_speedup": round(secs_py / replay_s, 1),
    }))


if __name__ == "__main__":
    main()
