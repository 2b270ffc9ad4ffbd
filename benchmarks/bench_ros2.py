"""How long Ros2Link.open() takes and how long a command takes from send() to the robot, on loopback.

The emulator (the Zenoh router and the robots) runs in a separate process, as rmw_zenohd and the robot
drivers would; each command's delay is measured by the emulator from the Twist's attachment timestamp
(the sender's ``time.time_ns()`` just before the put) to the moment it applies the command (one clock:
the same machine). ``--inproc`` runs the emulator in the link's process instead (one GIL for both).

    python benchmarks/bench_ros2.py --robots 1 50 --commands 200 --rate 50
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import socket
import time
from typing import Any

import numpy as np

from formationlab.robots.ros2 import Ros2Emulator, Ros2Link


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _serve(n: int, endpoint: str, ready: Any, done: Any, out: Any) -> None:
    emu = Ros2Emulator(n, endpoint=endpoint, watchdog=0.0).start()
    ready.set()
    done.wait()
    out.put([e[3] for e in emu.command_log])
    emu.close()


def run(n: int, commands: int, rate: float, inproc: bool) -> dict[str, float]:
    endpoint = _free_endpoint()
    if inproc:
        emu = Ros2Emulator(n, endpoint=endpoint, watchdog=0.0).start()
    else:
        ctx = mp.get_context("spawn")
        ready, done, out = ctx.Event(), ctx.Event(), ctx.Queue()
        proc = ctx.Process(target=_serve, args=(n, endpoint, ready, done, out))
        proc.start()
        ready.wait(30)
    link = Ros2Link([f"robot{i}" for i in range(n)], endpoint=endpoint)
    t0 = time.perf_counter()
    link.open(10.0)
    open_s = time.perf_counter() - t0
    cmd = np.zeros((n, 2))
    send_s = []
    for k in range(commands):
        cmd[:, 0] = 0.001 * (k % 100)
        t = time.perf_counter()
        link.send(cmd)
        send_s.append(time.perf_counter() - t)
        time.sleep(max(0.0, 1.0 / rate - (time.perf_counter() - t)))
    time.sleep(0.3)
    stats = link.stats()
    link.close()
    if inproc:
        delays = [e[3] for e in emu.command_log]
        emu.close()
    else:
        done.set()
        delays = out.get(timeout=30)
        proc.join(10)
    d = np.array([x for x in delays if np.isfinite(x)])
    return {
        "robots": n,
        "open_s": open_s,
        "send_ms_p50": 1e3 * float(np.median(send_s)),
        "delay_ms_p50": 1e3 * float(np.percentile(d, 50)),
        "delay_ms_p99": 1e3 * float(np.percentile(d, 99)),
        "delay_ms_max": 1e3 * float(d.max()),
        "applied": len(d),
        "sent": stats["sent"],
        "odom_received": stats["received"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, nargs="+", default=[1, 50])
    ap.add_argument("--commands", type=int, default=200)
    ap.add_argument("--rate", type=float, default=50.0, help="commands per second")
    ap.add_argument("--inproc", action="store_true", help="run the emulator in this process")
    args = ap.parse_args()
    print("robots  open [s]  send() p50 [ms]  delay p50 / p99 / max [ms]  applied/sent  odom received")
    for n in args.robots:
        r = run(n, args.commands, args.rate, args.inproc)
        print(
            f"{r['robots']:6d}  {r['open_s']:8.3f}  {r['send_ms_p50']:15.2f}  "
            f"{r['delay_ms_p50']:8.2f} / {r['delay_ms_p99']:6.2f} / {r['delay_ms_max']:6.2f}  "
            f"{r['applied']:6d}/{r['sent']:<6d}  {r['odom_received']}"
        )


if __name__ == "__main__":
    main()
