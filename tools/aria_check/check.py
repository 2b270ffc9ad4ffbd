"""By hand: a stock ARIA client (AriaCoda ArRobot over ArTcpConnection) against formationlab's ARCOS emulator."""
import math, subprocess, sys, time, os
from formationlab.robots.arcos import ArcosEmulator
from formationlab.robots.link import relative
for sub, start in [("p3dx", (1.0, 2.0, math.pi / 2)), ("amigo", (-3.0, 0.5, -2.5)), ("amigo-sh", (0.0, 0.0, 0.0))]:
    with ArcosEmulator(1, port=18201, subtypes=(sub,), starts=[start], watchdog=2.0) as emu:
        env = dict(os.environ, ARIA="/work/scratch/aria/AriaCoda")
        out = subprocess.run(["./drive_client", "18201", "250", "-15", "4000"], capture_output=True, text=True, env=env, timeout=40).stdout
        with emu.lock:
            r = emu.robots[0]; r.advance(time.monotonic()); truth = (r.x, r.y, r.theta)
    lines = [l for l in out.splitlines() if l.startswith("RESULT")]
    stopped = dict(kv.split("=") for kv in lines[-1].split()[2:])
    rel = relative(start, truth)
    aria = (float(stopped["x"]) / 1000, float(stopped["y"]) / 1000, math.radians(float(stopped["th"])))
    err = math.hypot(rel[0] - aria[0], rel[1] - aria[1])
    print(sub, lines[0], "| truth rel start (m,deg):", [round(rel[0], 4), round(rel[1], 4), round(math.degrees(rel[2]), 3)],
          "| ARIA:", [round(aria[0], 4), round(aria[1], 4), round(math.degrees(aria[2]), 3)], f"| pos err {err*1000:.2f} mm, heading err {math.degrees(abs(math.remainder(rel[2]-aria[2], 2*math.pi))):.3f} deg")
