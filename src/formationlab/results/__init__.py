"""What a run leaves: its trajectory, its summary, its claims checked, and its files.

``trajectory.py`` is the one result container (``Trajectory``: poses, commands and each controller's
channels); ``summary.py`` the one summary builder (``summarize``, the keys of ``summary.json``);
``claims.py`` the checks of the chapter's claims (``CLAIM_KINDS``, ``evaluate_claims``); ``io.py`` run
folders written atomically and read back checked (``save_result``, ``load_result``, ``read_summary``);
``export.py`` CSV and ``mcap.py`` MCAP (Foxglove) export; ``bounds.py`` a lower bound on a swarm
run's establishment time. Nothing here runs a simulation.

To add a claim kind: a check ``(result, params, reference) -> float`` in ``claims.py`` and a
``ClaimKind`` entry (comparison, parameters with defaults, description, controller) in the table of its
controller that ``CLAIM_KINDS`` joins; ``[[claims]] kind = "NAME"`` then reads its parameters in any
scenario of that controller. tests/results/test_claims_can_fail.py wants a case where it fails, and
docs/scenarios.md lists it (docs/extending.md). A summary key is added in ``summary.py``'s key lists.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from formationlab import _lazy

if TYPE_CHECKING:
    from formationlab.results.claims import CLAIM_KINDS, ClaimKind, ClaimSpec, evaluate_claims, kinds_for
    from formationlab.results.export import export_run, write_csv
    from formationlab.results.io import RunFileError, load_result, read_summary, save_result
    from formationlab.results.summary import SUMMARY_KEYS, summarize
    from formationlab.results.trajectory import CHANNELS, Trajectory, TrajectoryError

_LAZY: dict[str, tuple[str, ...]] = {
    "formationlab.results.claims": ("CLAIM_KINDS", "ClaimKind", "ClaimSpec", "evaluate_claims", "kinds_for"),
    "formationlab.results.export": ("export_run", "write_csv"),
    "formationlab.results.io": ("RunFileError", "load_result", "read_summary", "save_result"),
    "formationlab.results.summary": ("SUMMARY_KEYS", "summarize"),
    "formationlab.results.trajectory": ("CHANNELS", "Trajectory", "TrajectoryError"),
}

__all__ = [
    "CHANNELS",
    "CLAIM_KINDS",
    "SUMMARY_KEYS",
    "ClaimKind",
    "ClaimSpec",
    "RunFileError",
    "Trajectory",
    "TrajectoryError",
    "evaluate_claims",
    "export_run",
    "kinds_for",
    "load_result",
    "read_summary",
    "save_result",
    "summarize",
    "write_csv",
]

__getattr__, __dir__ = _lazy.attach(__name__, _LAZY)
