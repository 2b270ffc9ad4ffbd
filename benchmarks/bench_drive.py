"""The live loop's timing on loopback: 50 robots at 20 Hz over ROS 2 (Zenoh) and over ARCOS (50 TCP links).

The emulator runs in a separate process, as the robots (or MobileSim, or rmw_zenohd) would. The loop is
the real one (``formationlab.robots.drive.drive``) with a 50-robot leader-follower column at dt = 0.05 s.
Measured per cycle: the lateness of each cycle's start against its deadline (the jitter) and the period;
per command: the delay from the loop calling ``send`` to the emulator applying it (both sides read
``time.monotonic()``, which is the system-wide CLOCK_MONOTONIC on Linux, so the stamps compare across
processes). The target of the issue is a p99 jitter of at most 5 ms.

    python benchmarks/bench_drive.py --robots 50 --seconds 20 [--links ros2 arcos] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import socket
import time
from typing import Any

import numpy as np

import formationlab as fl
from formationlab.robots.arcos.emulator import free_port_range
from formationlab.robots.drive import drive


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(kind: str, n: int, where: Any, starts: Any, ready: Any, done: Any, out: Any) -> None:
    if kind == "ros2":
        from formationlab.robots.ros2 import Ros2Emulator

        emu: Any = Ros2Emulator(n, endpoint=where, starts=starts, v_max=2.5, watchdog=2.0).start()
    else:
        from formationlab.robots.arcos import ArcosEmulator

        emu = ArcosEmulator(n, port=where, starts=starts, watchdog=2.0).start()
    ready.set()
    done.wait()
    if kind == "ros2":
        out.put([(int(e[0]), float(e[2])) for e in emu.command_log if e[1] >= 0])
    else:
        out.put([(int(i), float(t)) for i, t in emu.command_log])
    emu.close()


class _Timed:
    """A link that notes when each ``send`` starts (the benchmark's own bookkeeping)."""

    def __init__(self, link: Any) -> None:
        self.link = link
        self.sends: list[float] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.link, name)

    def send(self, commands: Any) -> None:
        self.sends.append(time.monotonic())
        self.link.send(commands)


def run(kind: str, n: int, seconds: float) -> dict[str, Any]:
    scenario = fl.load_scenario(
        "sl-column-1", overrides={"formation.n_followers": n - 1, "dt": 0.05, "t_final": seconds}
    )
    starts = fl.Simulation(scenario, 1).start
    ctx = mp.get_context("spawn")
    ready, done, out = ctx.Event(), ctx.Event(), ctx.Queue()
    if kind == "ros2":
        from formationlab.robots.ros2 import Ros2Link

        where: Any = f"tcp/127.0.0.1:{_free_port()}"
        link: Any = Ros2Link([f"robot{i}" for i in range(n)], endpoint=where)
    else:
        from formationlab.robots.arcos import ArcosLink

        where = free_port_range(n)
        link = ArcosLink([f"127.0.0.1:{where + i}" for i in range(n)])
    proc = ctx.Process(target=_serve, args=(kind, n, where, starts, ready, done, out))
    proc.start()
    ready.wait(60)
    timed = _Timed(link)
    try:
        result = drive(scenario, timed, seed=1, stale=1.0, connect_timeout=20.0).result
    finally:
        done.set()
        applied = out.get(timeout=60)
        proc.join(30)
    ok = ~result["cycle_skipped"]
    lateness = result["cycle_lateness"][ok][1:]
    period = result["cycle_period"][ok][2:]
    # the k-th command each robot received is the k-th send (commands are never reordered on one link)
    sends = np.array(timed.sends)
    per_robot: dict[int, list[float]] = {}
    for i, t in applied:
        per_robot.setdefault(i, []).append(t)
    delays = []
    for times in per_robot.values():
        m = min(len(times), len(sends))
        delays.extend(np.asarray(times[:m]) - sends[:m])
    d = np.asarray(delays)
    d = d[(d > 0) & (d < 1.0)]  # the final stop commands (not sends of the loop) fall out here
    q = lambda a, p: float(np.percentile(a, p) * 1e3) if a.size else float("nan")  # noqa: E731
    return {
        "link": kind,
        "robots": n,
        "rate_hz": 1.0 / scenario.dt,
        "cycles": int(ok.sum()),
        "late_cycles": int((result["cycle_lateness"] > 0.0005 + 0.1 * scenario.dt).sum()),
        "skipped_cycles": int((~ok).sum()),
        "jitter_p50_ms": q(np.abs(lateness), 50),
        "jitter_p99_ms": q(np.abs(lateness), 99),
        "period_p50_ms": q(period, 50),
        "period_p99_ms": q(period, 99),
        "compute_p50_ms": q(result["cycle_compute"][ok], 50),
        "latency_p50_ms": q(d, 50),
        "latency_p99_ms": q(d, 99),
        "commands_matched": int(d.size),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--links", nargs="+", default=["ros2", "arcos"], choices=["ros2", "arcos"])
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    rows = [run(kind, args.robots, args.seconds) for kind in args.links]
    keys = list(rows[0])
    print(" | ".join(keys))
    for r in rows:
        print(" | ".join(f"{r[k]:.2f}" if isinstance(r[k], float) else str(r[k]) for k in keys))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=2)


if __name__ == "__main__":
    main()
