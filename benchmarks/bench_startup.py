"""Start-up: how long ``formationlab --version``, ``formationlab list`` and ``import formationlab`` take.

Each is run as a fresh process (the way a person at a terminal meets it), several times; printed: the
median, the fastest and the slowest wall-clock time, and a bare ``python -c pass`` as the floor that no
command can go below on this machine.

    python benchmarks/bench_startup.py [--repeat 9] [--python /path/to/venv/bin/python]

``--python`` times another environment's interpreter (a base install without extras, say); the commands
run as ``PYTHON -m formationlab``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

CASES = {
    "python -c pass (floor)": ["-c", "pass"],
    "import formationlab": ["-c", "import formationlab"],
    "formationlab --version": ["-m", "formationlab", "--version"],
    "formationlab list": ["-m", "formationlab", "list"],
}


def _time(python: str, args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run([python, *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9, help="runs of each command (default 9)")
    parser.add_argument("--python", default=sys.executable, help="the interpreter to time")
    opts = parser.parse_args()
    print(f"{opts.python}: {opts.repeat} fresh processes each")
    print(f"{'command':<26} {'median':>8} {'min':>8} {'max':>8}")
    for label, args in CASES.items():
        _time(opts.python, args)  # a first run fills the file system's caches
        times = [_time(opts.python, args) for _ in range(opts.repeat)]
        print(f"{label:<26} {statistics.median(times):>7.3f}s {min(times):>7.3f}s {max(times):>7.3f}s")


if __name__ == "__main__":
    main()
