"""Five attacks on a live drive, each against the emulators on loopback, each ending as docs/robots.md says.

* extreme status packets (valid checksums, a pose that jumps metres per cycle): exit 3, one line naming the
  robot, the jump and the limit;
* non-finite poses (ROS 2 odometry with NaN): exit 3, one line naming the robot;
* a second client's handshake on a robot's port, a garbage flood on it, 300 idle connections to it: the
  newcomer is refused with one line, the drive is not disturbed (exit 0, every pose fresh).
"""

import subprocess

import numpy as np
import pytest
from robot_helpers import cli, fig510c_start

from formationlab.robots.arcos import ArcosEmulator

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]

SUBTYPES = ("p3dx", "amigo", "amigo")


class JumpingEmulator(ArcosEmulator):
    """Robot ``who`` reports a pose that jumps by up to 29 m a status cycle, ``after`` s after OPEN.

    The packets are well formed (valid checksums): only their content is impossible.
    """

    def __init__(self, *args, who=1, after=1.5, **kwargs):
        super().__init__(*args, **kwargs)
        self.who, self.after = who, after
        self.opened_at = None
        self.jumps = 0
        self._jump_rng = np.random.default_rng(29)

    def _sip(self, r, now):
        if r.index != self.who:
            return super()._sip(r, now)
        if self.opened_at is None:
            self.opened_at = now
        if now - self.opened_at < self.after:
            return super()._sip(r, now)
        saved = r.origin
        dx, dy = self._jump_rng.uniform(-29.0, 29.0, 2)
        r.origin = (saved[0] + dx, saved[1] + dy, saved[2])
        try:
            self.jumps += 1
            return super()._sip(r, now)
        finally:
            r.origin = saved


def _drive(emu, tmp_path, *extra, duration=4.0):
    cmd = cli("drive fig5.10c --link arcos --no-plots --duration", str(duration), *extra)
    cmd += ["--robots", ",".join(emu.addresses), "--out", str(tmp_path / "run")]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _fault_line(err):
    """The one line drive writes when it stops the robots (besides its progress line)."""
    lines = [ln for ln in err.splitlines() if ln.startswith("formationlab:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_status_packets_that_jump_metres_a_cycle_stop_every_robot_exit_3(tmp_path):
    with JumpingEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start(), watchdog=10.0) as emu:
        proc = _drive(emu, tmp_path)
        _, err = proc.communicate(timeout=60)
        with emu.lock:
            targets = [(r.v_cmd, r.omega_cmd) for r in emu.robots]
        jumps = emu.jumps
    assert jumps > 0  # the attack happened
    assert proc.returncode == 3, err
    line = _fault_line(err)
    assert line.startswith("formationlab: implausible: robot 1 (" + emu.addresses[1] + ") moved "), line
    assert "can move at most" in line  # the jump and the limit, with what the limit is made of
    assert "1 m/s for" in line
    assert targets == [(0.0, 0.0)] * 3  # every robot was stopped by drive (its watchdog is 10 s)
