"""Short reference runs: stored values compared at a stated tolerance, and hashes for refactors.

Two different questions, two tools:

* **Did the results change?** ``test_reference_runs.py`` compares every reference run with the values
  stored in ``reference_values.npz`` (poses and commands every ``STRIDE``-th sample, and the events) at
  ``ATOL``. The numbers may differ in their last bits from one machine or one numpy to another (numpy picks
  SIMD code for ``sin``, ``exp``, ... by the processor it runs on), so the comparison is not bit for bit.
  ``python tests/sim/reference_runs.py record`` writes the file again after a deliberate change of results.
* **Did a refactor keep every bit?** On one machine, in one environment, results must agree bit for bit.
  ``python tests/sim/reference_runs.py hash > before.txt`` before a change and ``... hash > after.txt``
  after it, then ``diff before.txt after.txt``: a refactor leaves no difference.

Bit-for-bit agreement *within* one environment (backends, executors, replay, a run folder read back) is
tested where it must hold: tests/sim/test_determinism.py, tests/sim/test_replay.py and the parity tests.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

import formationlab as fl

VALUES = Path(__file__).with_name("reference_values.npz")
#: (scenario, seed, t_final, overrides): every kind of run, short.
RUNS: list[tuple[str, int, float, dict[str, Any]]] = [
    ("fig5.1a", 3, 10.0, {}),
    ("fig5.2b", 1, 10.0, {}),
    ("fig5.3", 2, 8.0, {}),
    ("fig5.3", 2, 5.0, {"tuning.mode": "literal"}),
    ("fig5.4", 5, 4.0, {"tuning.mode": "offline"}),
    ("fig5.1b", 0, 6.0, {"integrator": "rk4"}),
    ("fig5.8a", 1, 20.0, {}),
    ("deadlock-headon", 0, 30.0, {}),
    ("formation-change", 2, 75.0, {}),  # past the change at 70 s: a reassignment
    ("fig5.8c-bicycle", 3, 15.0, {}),
]
#: Every STRIDE-th sample of poses and commands is stored (and the last one).
STRIDE = 10
#: Poses [m, rad] and commands [m/s, rad/s] agree with the stored values to this absolute tolerance. Runs
#: on a processor with other SIMD maths (emulated with NPY_DISABLE_CPU_FEATURES) differ by at most about
#: 1e-12 here; 1e-6 leaves room for the last bits to grow over a run, and is still a millionth of a metre:
#: any change of the controller, the plant or a stream moves the numbers by far more.
ATOL = 1e-6


def key(run: tuple[str, int, float, dict[str, Any]]) -> str:
    """The run's name in the stored file and in test ids."""
    name, seed, t_final, overrides = run
    return f"{name} seed={seed} t_final={t_final:g} {json.dumps(overrides, sort_keys=True)}"


def simulate(run: tuple[str, int, float, dict[str, Any]]) -> fl.Trajectory:
    """The reference run itself."""
    name, seed, t_final, overrides = run
    result, _ = fl.run_scenario(fl.load_scenario(name, overrides=overrides), rng=seed, t_final=t_final)
    return result


def sampled(result: fl.Trajectory) -> dict[str, np.ndarray]:
    """What is stored of a run: poses and commands every STRIDE-th sample, and the events as JSON."""
    k_p = np.unique(np.r_[np.arange(0, result.poses.shape[0], STRIDE), result.poses.shape[0] - 1])
    k_c = np.unique(np.r_[np.arange(0, result.commands.shape[0], STRIDE), result.commands.shape[0] - 1])
    events = json.dumps(result.events, sort_keys=True)
    return {
        "poses": result.poses[k_p],
        "commands": result.commands[k_c],
        "events": np.frombuffer(events.encode(), dtype=np.uint8),
    }


def run_hash(result: fl.Trajectory) -> str:
    """A SHA-256 of every array and event of a run: equal only when every bit is."""
    h = hashlib.sha256()
    for name in ("t", "poses", "commands", "footprints"):
        h.update(name.encode())
        h.update(np.ascontiguousarray(getattr(result, name)).tobytes())
    for name in sorted(result.channels):
        h.update(name.encode())
        h.update(np.ascontiguousarray(result[name]).tobytes())
    h.update(json.dumps(result.events, sort_keys=True).encode())
    return h.hexdigest()


def record() -> None:
    """Write reference_values.npz from this environment's runs."""
    arrays = {}
    for i, run in enumerate(RUNS):
        for name, value in sampled(simulate(run)).items():
            arrays[f"{i}/{name}"] = value
        arrays[f"{i}/key"] = np.frombuffer(key(run).encode(), dtype=np.uint8)
    np.savez_compressed(VALUES, **arrays)
    sys.stdout.write(f"wrote {VALUES}\n")


def stored(i: int) -> dict[str, Any]:
    """The stored values of ``RUNS[i]``: its key, poses, commands and events."""
    with np.load(VALUES) as z:
        return {
            "key": z[f"{i}/key"].tobytes().decode(),
            "poses": z[f"{i}/poses"],
            "commands": z[f"{i}/commands"],
            "events": json.loads(z[f"{i}/events"].tobytes().decode()),
        }


if __name__ == "__main__":
    if sys.argv[1:] == ["record"]:
        record()
    elif sys.argv[1:] == ["hash"]:
        for run in RUNS:
            sys.stdout.write(f"{run_hash(simulate(run))}  {key(run)}\n")
    else:
        sys.stderr.write("usage: python tests/sim/reference_runs.py record|hash\n")
        raise SystemExit(2)
