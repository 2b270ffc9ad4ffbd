"""Driving emulated robots from Python: in-process robots, then ARCOS robots emulated on loopback.

``formationlab drive`` is ``drive_to_folder`` (robots/session.py) around ``drive`` (robots/drive.py): each
control period it reads every robot's newest pose through a Link, steps the scenario's controller, clips
the commands to the robots' limits and sends them, in real time. Here, for 4 s each:

1. ``LocalLink`` (robots/local.py): the robots move inside this process, as ``--link local``. The live
   run is compared with the simulation of the same scenario and seed.
2. The ARCOS emulator of ``formationlab robots`` (one Pioneer, two AmigoBots, one TCP port each on
   127.0.0.1) in a background thread, and ``ArcosLink`` to it, as ``--link arcos``; the run folder is
   written as ``drive`` writes it.

Run from the repository root: ``python examples/drive_emulated_robots.py`` (about 12 seconds, real time).
"""

import tempfile
from pathlib import Path

import numpy as np

import formationlab as fl
from formationlab.robots.drive import drive
from formationlab.robots.local import LocalLink
from formationlab.robots.session import drive_to_folder, make_emulator, make_link

SCENARIO, SEED, SECONDS = "fig5.10c", 1, 4.0


def start_emulator(starts: np.ndarray):
    """The ARCOS emulator on the first free block of three ports from 18101 on; ``(emulator, port)``."""
    for port in range(18101, 18901, 100):
        emulator = make_emulator("arcos", 3, port=port, starts=starts, subtypes=("p3dx", "amigo", "amigo"))
        try:
            return emulator.start(), port
        except OSError:  # a port in use: try the next block
            emulator.close()
    raise RuntimeError("no free block of three ports in 18101..18900")


if __name__ == "__main__":
    scenario = fl.load_scenario(SCENARIO)
    sim = fl.Simulation(scenario, SEED, t_final=SECONDS)
    simulated = sim.run()

    # 1. in-process robots, where the scenario's start poses put them
    live = drive(scenario, LocalLink(sim.start), seed=SEED, duration=SECONDS)
    info = live.live
    gap = np.hypot(*(live.result.poses[-1, :, :2] - simulated.poses[-1, :, :2]).T).max()
    print(
        f"local: {live.status} ({live.reason}), {info['cycles']} cycles, {info['late_cycles']} late, "
        f"period p50 {info['period_ms']['p50']:.1f} ms; "
        f"end poses within {gap:.3f} m of the simulation"
    )
    assert live.status == "done"
    assert gap < 0.5

    # 2. ARCOS robots on loopback, driven over TCP
    emulator, port = start_emulator(sim.start)
    try:
        link = make_link("arcos", [f"127.0.0.1:{port + k}" for k in range(3)])
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp) / "live"
            outcome = drive_to_folder(scenario, link, folder, seed=SEED, duration=SECONDS, plots=False)
            names = sorted(p.name for p in outcome.written)
    finally:
        emulator.close()
    stats = outcome.summary["live"]["link"]
    claims = {c["id"]: c["passed"] for c in outcome.summary["claims"]}
    print(
        f"arcos on 127.0.0.1:{port}..{port + 2}: {outcome.run.status}, {stats['sent']} packets sent, "
        f"{stats['sips']} status packets received; wrote {', '.join(names)}"
    )
    print(f"claims after {SECONDS:g} s (a full run is {scenario.t_final:g} s): {claims}")
    assert outcome.exit_code == 0
    assert stats["sips"] > 0
    assert claims["apart"]
    print("drive emulated robots: OK")
