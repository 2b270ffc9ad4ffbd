"""The reference runs agree with their stored values (reference_runs.py says why at a tolerance, and how a
refactor checks every bit instead)."""

import json

import numpy as np
import pytest
import reference_runs as rr


@pytest.mark.parametrize("i", range(len(rr.RUNS)), ids=[rr.key(r) for r in rr.RUNS])
def test_reference_run_matches_its_stored_values(i):
    want = rr.stored(i)
    assert want["key"] == rr.key(rr.RUNS[i])  # the stored file lists the runs in the same order
    got = rr.sampled(rr.simulate(rr.RUNS[i]))
    np.testing.assert_allclose(got["poses"], want["poses"], rtol=0, atol=rr.ATOL, equal_nan=True)
    np.testing.assert_allclose(got["commands"], want["commands"], rtol=0, atol=rr.ATOL, equal_nan=True)
    assert json.loads(got["events"].tobytes().decode()) == want["events"]


def test_another_seed_is_far_outside_the_tolerance():
    """The comparison can fail: the first run with the next seed differs by far more than ATOL."""
    name, seed, t_final, overrides = rr.RUNS[0]
    other = rr.sampled(rr.simulate((name, seed + 1, t_final, overrides)))
    assert np.nanmax(np.abs(other["poses"] - rr.stored(0)["poses"])) > 1e3 * rr.ATOL


_PERTURBED = ("sin", "cos", "exp", "arctan2", "hypot", "sqrt", "tan", "arctan")


def _one_ulp_off(f):
    def g(*args, **kwargs):
        r = f(*args, **kwargs)
        if isinstance(r, np.ndarray) and r.dtype == np.float64:
            r *= 1 + 2.0**-52
        elif isinstance(r, np.float64):
            r = np.float64(r * (1 + 2.0**-52))
        return r

    return g


@pytest.mark.slow
@pytest.mark.parametrize("i", [2, 4, 8], ids=[rr.key(rr.RUNS[i]) for i in (2, 4, 8)])
def test_maths_one_ulp_off_stays_far_inside_the_tolerance(i, monkeypatch):
    """Another processor's or numpy's maths (a last-bit difference in sin, exp, ...) is what the tolerance
    is for: with every such function one unit in the last place off, the PSO-tuned, offline-tuned and swarm
    runs stay within a thousandth of ATOL (measured: at most about 1e-13)."""
    for name in _PERTURBED:
        monkeypatch.setattr(np, name, _one_ulp_off(getattr(np, name)))
    got = rr.sampled(rr.simulate(rr.RUNS[i]))
    want = rr.stored(i)
    moved = np.nanmax(np.abs(got["poses"] - want["poses"]))
    assert 0 < moved < 1e-3 * rr.ATOL  # 0 would mean the perturbation never reached the run
    assert np.nanmax(np.abs(got["commands"] - want["commands"])) < 1e-3 * rr.ATOL
