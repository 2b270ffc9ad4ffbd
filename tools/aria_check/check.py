"""By hand: a stock ARIA client (AriaCoda's ArRobot over ArTcpConnection) against the ARCOS emulator.

Build AriaCoda (``make lib/libAria.a``) and our client ``drive.cpp`` (see README.md here), then run
``ARIA=/path/to/AriaCoda python tools/aria_check/check.py /path/to/drive_client``. For each subtype it
starts an emulated robot at an odd start pose, lets the client connect, enable the motors, drive 4 s at
250 mm/s and -15 deg/s and stop, and compares the pose ARIA reports with the emulator's truth.
"""

import math
import os
import subprocess
import sys
import time

from formationlab.robots.arcos import ArcosEmulator
from formationlab.robots.link import relative

CASES = [("p3dx", (1.0, 2.0, math.pi / 2)), ("amigo", (-3.0, 0.5, -2.5)), ("amigo-sh", (0.0, 0.0, 0.0))]


def main(client: str) -> None:
    for sub, start in CASES:
        with ArcosEmulator(1, port=18201, subtypes=(sub,), starts=[start], watchdog=2.0) as emu:
            run = subprocess.run(
                [client, "18201", "250", "-15", "4000"],
                capture_output=True,
                text=True,
                env=dict(os.environ),
                timeout=40,
            )
            with emu.lock:
                r = emu.robots[0]
                r.advance(time.monotonic())
                truth = (r.x, r.y, r.theta)
        lines = [line for line in run.stdout.splitlines() if line.startswith("RESULT")]
        stopped = dict(kv.split("=") for kv in lines[-1].split()[2:])
        rel = relative(start, truth)
        aria = (float(stopped["x"]) / 1000, float(stopped["y"]) / 1000, math.radians(float(stopped["th"])))
        err = math.hypot(rel[0] - aria[0], rel[1] - aria[1])
        dth = math.degrees(abs(math.remainder(rel[2] - aria[2], 2 * math.pi)))
        print(f"{sub}: {lines[0]}")
        print(f"  truth (from start) {rel[0]:.4f} m {rel[1]:.4f} m {math.degrees(rel[2]):.3f} deg")
        print(f"  ARIA               {aria[0]:.4f} m {aria[1]:.4f} m {math.degrees(aria[2]):.3f} deg")
        print(f"  error {err * 1000:.2f} mm, {dth:.3f} deg")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "./drive_client")
