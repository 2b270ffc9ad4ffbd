import json
import subprocess
import sys

import numpy as np
import pytest

import formationlab
from formationlab.results.leader import _ARRAYS, Result, atomic_write, load_result, save_result, summarize


def _toy(errors_follower, dt=1.0, tol=0.1):
    """A 2-robot result whose follower has the given position-error history (e_x only)."""
    T = len(errors_follower)
    errors = np.full((T, 2, 3), np.nan)
    errors[:, 1, 0] = errors_follower
    errors[:, 1, 1:] = 0.0
    poses = np.zeros((T, 2, 3))
    poses[:, 1, 0] = -3.0 - np.arange(T) * 0.1
    return Result(
        scenario="toy",
        seed=0,
        dt=dt,
        tolerance=tol,
        t=np.arange(T) * dt,
        poses=poses,
        commands=np.zeros((T - 1, 2, 2)),
        errors=errors,
        margin=np.column_stack([np.full(T, np.nan), np.linspace(-1, 1, T)]),
        saturated=np.zeros((T - 1, 2, 2), dtype=bool),
        parent=np.array([-1, 0]),
        offsets=np.array([[np.nan] * 4, [0, 0, 1, 0]]),
        slots=np.array([[0.0, 0.0], [-1.0, 0.0]]),
        segments=np.array([[10.0, 1.0, 0.0]]),
        lam=np.stack([np.full((T - 1, 2), np.nan), np.full((T - 1, 2), 0.5)], axis=1),
        tune_fallback=np.zeros((T - 1, 2), dtype=bool),
        tune_fitness=np.full((T - 1, 2), np.nan),
    )


def test_settle_metrics_on_hand_made_history():
    s = summarize(_toy([1.0, 0.5, 0.05, 0.2, 0.08, 0.03, 0.01]))
    assert s["settle_time"] == 4.0  # 0.2 at t = 3 is the last excursion above 0.1
    assert s["max_error_after_settle"] == pytest.approx(0.08)
    assert s["rms_error_after_settle"] == pytest.approx(np.sqrt(np.mean([0.08**2, 0.03**2, 0.01**2])))
    assert s["min_separation"] == pytest.approx(3.0)
    assert s["zero_dynamics_violations"] == 4  # margins -1, -2/3, -1/3, 0 (<= 0 counts)
    assert s["saturated_fraction"] == 0.0


def test_never_settling_gives_null():
    s = summarize(_toy([1.0, 0.5, 0.3]))
    assert s["settle_time"] is None
    assert s["max_error_after_settle"] is None
    json.dumps(s, allow_nan=False)


def test_save_and_load_round_trip(tmp_path):
    r = _toy([1.0, 0.05, 0.01])
    paths = save_result(r, summarize(r), tmp_path)
    assert sorted(p.name for p in paths) == ["result.npz", "summary.json"]
    back = load_result(tmp_path)
    for name in _ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name))
    assert back.scenario == "toy"
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    target = tmp_path / "x.json"
    target.write_text("old")

    def boom(tmp):
        tmp.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_load_result_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"result\.npz"):
        load_result(tmp_path)
    np.savez(tmp_path / "result.npz", t=np.zeros(3))
    with pytest.raises(ValueError, match="missing"):
        load_result(tmp_path)


def test_public_api_is_curated():
    assert sorted(formationlab.__all__) == sorted(set(formationlab.__all__))
    for name in formationlab.__all__:
        assert hasattr(formationlab, name), name


def test_import_does_not_pull_matplotlib():
    code = "import sys, formationlab; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_plots_are_written(tmp_path):
    from formationlab.viz.plots import plot_errors, plot_trajectories, save_plots

    r = _toy(np.linspace(1.0, 0.0, 20))
    paths = save_plots(r, tmp_path)
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ax = plot_trajectories(r)
    assert len(ax.patches) == 2 * 9  # a triangle per robot at 9 instants (start + 8 marks)
    assert ax.patches[0].get_facecolor()[3] == 0.0  # the start pose is hollow
    assert ax.patches[1].get_facecolor()[3] == 1.0
    axes = plot_errors(r)
    assert len(axes) == 3
    assert len(axes[0].lines) == 1  # one follower
