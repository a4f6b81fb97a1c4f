"""An upstream PX4 SITL (SIH) instance for the interop tests, from ../shared/px4-sitl or
$WIND_PX4_SITL. Without it the real-PX4 tests skip, saying so; with CI=true they fail."""

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


class LoggedProcess:
    """A child process whose output goes to `self.log`, stopped with `stop_signal` (then killed
    after 5 s). Subclasses start `self.proc` and open `self.log`."""

    stop_signal = signal.SIGTERM

    def output(self):
        self.log.seek(0)
        return self.log.read().decode(errors="replace")[-4000:]

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(self.stop_signal)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self.log.close()


class RealPx4(LoggedProcess):
    """PX4 instance N: its ground-station link listens on UDP 18570 + N (`port`, where MAVSDK
    talks first, as QGC does) and its onboard link, a companion's, on 14580 + N
    (`onboard_port`). Its system id is N + 1."""

    def __init__(self, home, instance):
        self.instance, self.sysid = instance, instance + 1
        self.port, self.onboard_port = 18570 + instance, 14580 + instance
        self.work = Path(tempfile.mkdtemp(prefix=f"wd-px4-{instance}-"))
        bin_dir = self.work / "bin"
        bin_dir.mkdir()
        # PX4 runs its startup commands through px4-NAME links to its binary; a copied build may
        # hold them as small text files, so make real links.
        (bin_dir / "px4").symlink_to(home / "bin" / "px4")
        for f in (home / "bin").iterdir():
            if f.name.startswith("px4-"):
                if f.read_text(errors="replace").strip() == "px4":
                    (bin_dir / f.name).symlink_to("px4")
                else:
                    (bin_dir / f.name).write_bytes(f.read_bytes())
        self.log = open(self.work / "px4.log", "w+b")
        env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim")
        self.proc = subprocess.Popen([str(bin_dir / "px4"), "-d", "-i", str(instance), str(home / "etc")],
                                     cwd=self.work, env=env, stdin=subprocess.DEVNULL,
                                     stdout=self.log, stderr=subprocess.STDOUT)

    # PX4's shell stops cleanly on SIGINT.
    stop_signal = signal.SIGINT

    def stop(self):
        super().stop()
        shutil.rmtree(self.work, ignore_errors=True)


def real_px4_home():
    home = Path(os.environ.get("WIND_PX4_SITL", REPO.parent / "shared" / "px4-sitl"))
    if (home / "bin" / "px4").is_file():
        return home
    msg = f"real PX4 interop NOT RUN: no PX4 SITL at {home} (set WIND_PX4_SITL)"
    if os.environ.get("CI") == "true":
        pytest.fail(msg)
    pytest.skip(msg)
