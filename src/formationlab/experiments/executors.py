"""Where a sweep's runs execute: this process, local worker processes, or a Dask cluster.

A :class:`RunTask` is all a worker needs (picklable, the same whichever process runs it); :func:`execute`
yields each task's result as it finishes, in any order. Which executor ran a task, how many jobs there
were and in what order they finished changes no bit of a result. A new executor is one generator here
and its name in :data:`EXECUTORS`.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from formationlab._errors import Param, naming
from formationlab.experiments.runner import run_scenario
from formationlab.results.trajectory import Trajectory
from formationlab.scenarios import AnyScenario, ScenarioError, load_scenario, parse_scenario

__all__ = ["EXECUTORS", "RunTask", "execute", "run_task"]

#: Where the runs of a sweep execute.
EXECUTORS = ("local", "dask")


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep, all a worker needs: picklable, and the same whichever process runs it.

    ``scenario`` is a built-in name, or ``text`` holds the scenario file (so that a remote Dask worker
    needs no shared file system); ``source`` and ``name`` are what loading that file would record.
    """

    index: int
    scenario: str
    overrides: Mapping[str, Any]
    seed: int
    text: str | None = None
    source: str = ""
    name: str = ""
    case: int = 0

    def load(self) -> AnyScenario:
        """The scenario with this run's overrides."""
        if self.text is None:
            loaded: AnyScenario = load_scenario(self.scenario, overrides=dict(self.overrides))
            return loaded
        scenario: AnyScenario = parse_scenario(
            self.text, source=self.source, default_name=self.name, overrides=dict(self.overrides)
        )
        return scenario


def run_task(task: RunTask) -> tuple[Trajectory, dict[str, Any]]:
    """Run one task (in a worker process): ``(result, summary)`` as ``formationlab run`` makes them."""
    return run_scenario(task.load(), rng=task.seed)


def _local(
    tasks: Sequence[RunTask], jobs: int
) -> Iterator[tuple[RunTask, tuple[Trajectory, dict[str, Any]]]]:
    if jobs <= 1 or len(tasks) <= 1:
        for task in tasks:
            yield task, run_task(task)
        return
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

    context = multiprocessing.get_context("forkserver" if os.name == "posix" else "spawn")
    if os.name == "posix":  # workers fork from a server that imported the package once
        context.set_forkserver_preload([__name__])
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=context) as pool:
        pending: dict[Future[tuple[Trajectory, dict[str, Any]]], RunTask] = {}
        queue = iter(tasks)
        for task in itertools.islice(queue, 2 * jobs):  # a bounded queue: results are written as they come
            pending[pool.submit(run_task, task)] = task
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                task = pending.pop(future)
                yield task, future.result()
                for nxt in itertools.islice(queue, 1):
                    pending[pool.submit(run_task, nxt)] = nxt


def _dask(
    tasks: Sequence[RunTask], jobs: int, scheduler: str | None
) -> Iterator[tuple[RunTask, tuple[Trajectory, dict[str, Any]]]]:
    import importlib

    try:
        dist: Any = importlib.import_module("distributed")
    except ImportError:
        raise naming(
            ScenarioError,
            Param("executor", "dask"),
            ": needs dask.distributed: pip install 'formationlab[dask]'",
        ) from None
    import logging

    if not tasks:  # everything finished already: no cluster to start
        return
    cluster = None
    if scheduler is None:
        cluster = dist.LocalCluster(
            n_workers=max(1, min(jobs, len(tasks))),  # never more workers than runs
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # the scheduler's web server (dashboard, /health) on a free loopback port: None means the
            # default 8787 on every interface, taken by another cluster on the same machine
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
        )
        client = dist.Client(cluster)
    else:
        try:
            client = dist.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise naming(
                ScenarioError, Param("scheduler"), f" = {scheduler}: cannot reach the Dask scheduler ({exc})"
            ) from None
    try:
        futures = {
            client.submit(run_task, t, key=f"formationlab-run-{t.index}-{os.getpid()}", pure=False): t
            for t in tasks
        }
        for future in dist.as_completed(futures):
            yield futures[future], future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def execute(
    tasks: Sequence[RunTask], *, jobs: int = 1, executor: str = "local", scheduler: str | None = None
) -> Iterator[tuple[RunTask, tuple[Trajectory, dict[str, Any]]]]:
    """Run the tasks, yielding ``(task, (result, summary))`` as each finishes (in any order)."""
    if executor == "dask":
        return _dask(tasks, jobs, scheduler)
    if scheduler is not None:
        raise naming(
            ScenarioError, Param("scheduler"), f" = {scheduler}: only with ", Param("executor", "dask")
        )
    return _local(tasks, jobs)
