"""Bit-identical results: hashes of a fixed set of reference runs, recorded once after the stream split.

A refactor must leave them unchanged. After a deliberate change of results, regenerate the file with
``python tests/sim/test_reference_hashes.py`` and say so in the commit.
"""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import formationlab as fl

HASHES = Path(__file__).with_name("reference_hashes.json")
#: (scenario, seed, t_final, overrides): every kind of run, short.
RUNS = [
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


def run_hash(name, seed, t_final, overrides):
    result, _ = fl.run_scenario(fl.load_scenario(name, overrides=overrides), rng=seed, t_final=t_final)
    h = hashlib.sha256()
    for key in ("t", "poses", "commands", "footprints"):
        h.update(key.encode())
        h.update(np.ascontiguousarray(getattr(result, key)).tobytes())
    for key in sorted(result.channels):
        h.update(key.encode())
        h.update(np.ascontiguousarray(result[key]).tobytes())
    h.update(json.dumps(result.events, sort_keys=True).encode())
    return h.hexdigest()


def _key(run):
    name, seed, t_final, overrides = run
    return f"{name} seed={seed} t_final={t_final:g} {json.dumps(overrides, sort_keys=True)}"


@pytest.mark.parametrize("run", RUNS, ids=_key)
def test_reference_run_is_bit_identical(run):
    recorded = json.loads(HASHES.read_text(encoding="utf-8"))
    assert run_hash(*run) == recorded[_key(run)]


def test_a_changed_run_changes_its_hash():
    name, seed, t_final, overrides = RUNS[0]
    assert run_hash(name, seed + 1, t_final, overrides) != run_hash(name, seed, t_final, overrides)


if __name__ == "__main__":
    HASHES.write_text(json.dumps({_key(r): run_hash(*r) for r in RUNS}, indent=1) + "\n", encoding="utf-8")
    sys.stdout.write(f"wrote {HASHES}\n")
