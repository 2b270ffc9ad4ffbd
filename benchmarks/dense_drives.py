"""Dense drives against emulated robots, judged on the emulator's truth: does the guard hold on robots?

Each drive runs ``benchmarks/data/dense-20.toml`` (twenty 0.6 m x 0.4 m vehicles forming a grid with
0.3 m between neighbours) against ``formationlab robots``' ARCOS emulator in its own process, with
command and status latency, packet loss and pose noise, while the emulator writes its true poses
(``--truth``). Per drive: how the drive ended, the guard's interventions, the time to form (every vehicle
within 0.1 m of its slot) against the same scenario simulated with the same robots (their acceleration,
latency and rounding as ``[vehicles]`` and ``[plant]`` fields), and, from the truth alone (this script's
own geometry), the samples with touching footprints and the smallest gap between two footprints.

    python benchmarks/dense_drives.py [--drives 50] [--seconds 40] [--latency 100] [--loss 0.05]
                                      [--noise 0.03] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

import formationlab as fl
from formationlab.core.neighbours import candidate_pairs
from formationlab.core.shapes import footprint_corners, polygon_distance
from formationlab.robots.arcos.emulator import free_port_range
from formationlab.robots.drive import drive
from formationlab.robots.truth import read_truth

#: What the drive says of its own timing (the guard assumes each send within its slack of its phase).
LIVE = ("skipped_cycles", "beyond_guard_slack", "send_late_max_ms", "guard_rechecked", "dead_man_stops")
SCENARIO = Path(__file__).with_name("data") / "dense-20.toml"
#: What the emulated robots do (the ARCOS emulator's p3dx: 0.3 m/s², 100 deg/s²), for the simulated run.
ROBOTS = {"vehicles.accel": 0.3, "vehicles.rot_accel": math.radians(100.0), "plant.quantize": [0.001, 1.0]}


def _serve(n: int, port: int, starts: Any, opts: dict[str, Any], truth: str, ready: Any, done: Any) -> None:
    from formationlab.robots.arcos import ArcosEmulator
    from formationlab.robots.truth import TruthWriter

    emu = ArcosEmulator(n, port=port, starts=starts, watchdog=2.0, **opts).start()
    writer = TruthWriter(emu, Path(truth), [f"127.0.0.1:{port + i}" for i in range(n)]).start()
    ready.set()
    done.wait()
    writer.close()
    emu.close()


def true_contacts(poses: np.ndarray, footprints: np.ndarray) -> tuple[int, float]:
    """``(samples with touching footprints, smallest gap between two footprints [m])`` of (T, N, 3) poses."""
    rho = 0.5 * np.hypot(footprints[:, 0], footprints[:, 1])
    touching, gap = 0, math.inf
    for frame in poses:
        i, j = candidate_pairs(frame[:, :2], 2.0 * float(rho.max()) + 1.0)
        if i.size == 0:
            continue
        corners = footprint_corners(frame, footprints)
        d = polygon_distance(corners[i], corners[j])
        touching += bool((d <= 0).any())
        gap = min(gap, float(d.min()))
    return touching, gap


def _formed(t: np.ndarray, poses: np.ndarray, slots: np.ndarray, within: float = 0.1) -> float | None:
    d = np.hypot(*(poses[..., :2] - slots).transpose(2, 0, 1))
    ok = (d <= within).all(axis=1)
    return float(t[int(np.argmax(ok))]) if ok.any() else None


def one_drive(seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """One drive of the dense file against the emulator, judged on its truth."""
    scenario = fl.load_scenario(str(SCENARIO), overrides={"seed": seed, "t_final": args.seconds})
    starts = fl.Simulation(scenario, seed).start
    n = starts.shape[0]
    port = free_port_range(n)
    opts = {"latency": args.latency / 1e3, "loss": args.loss, "noise": args.noise, "seed": seed}
    ctx = mp.get_context("spawn")
    ready, done = ctx.Event(), ctx.Event()
    with tempfile.TemporaryDirectory() as tmp:
        truth_path = str(Path(tmp) / "truth.csv")
        proc = ctx.Process(target=_serve, args=(n, port, starts, opts, truth_path, ready, done))
        proc.start()
        ready.wait(60)
        from formationlab.robots.arcos import ArcosLink

        link = ArcosLink([f"127.0.0.1:{port + i}" for i in range(n)])
        try:
            out = drive(
                scenario,
                link,
                seed=seed,
                pose_noise=args.pose_noise,
                latency=args.latency / 1e3,
                connect_timeout=30.0,
            )
        finally:
            done.set()
            proc.join(30)
        truth = read_truth(truth_path)
        names = [truth.find(f"127.0.0.1:{port + i}") for i in range(n)]
        span = min(float(truth.times[m][-1]) for m in names)
        wall = np.arange(max(float(truth.times[m][0]) for m in names), span, 0.05)
        true_poses = truth.at(names, wall)
    result = out.result
    touching, gap = true_contacts(true_poses, np.asarray(result.footprints))
    sim = fl.run_scenario(
        fl.load_scenario(str(SCENARIO), overrides={**ROBOTS, "t_final": args.seconds}), rng=seed
    )[0]
    return {
        "seed": seed,
        "status": out.status,
        "reason": out.reason,
        "seconds": float(result.t[-1]),
        "guard_interventions": sum(
            len(e.get("robots", ())) for e in result.events if e.get("type") == "guard"
        ),
        "true_contact_samples": touching,
        "true_min_gap_m": gap,
        "formed_drive_s": _formed(result.t, result.poses, result.world_slots()),
        "formed_sim_s": _formed(sim.t, sim.poses, sim.world_slots()),
        **{k: out.live.get(k) for k in LIVE},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--latency", type=float, default=100.0, help="emulator's added delay [ms]")
    ap.add_argument("--loss", type=float, default=0.05)
    ap.add_argument("--noise", type=float, default=0.03, help="emulator's pose noise sigma [m, rad]")
    ap.add_argument("--pose-noise", type=float, default=0.1, help="drive's bound on the pose error [m, rad]")
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    rows = []
    for seed in range(1, args.drives + 1):
        rows.append(one_drive(seed, args))
        print(json.dumps(rows[-1]), flush=True)
    contact = sum(r["true_contact_samples"] > 0 for r in rows)
    print(
        f"{len(rows)} drives: {contact} with true contact; smallest true gap "
        f"{min(r['true_min_gap_m'] for r in rows):.3f} m"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
