"""Rebuild every image in docs/img that the README and docs/ show, from fresh runs.

Usage, from the repository root, with formationlab installed (``pip install -e '.[viz]'``):

    python tools/regenerate_images.py [--out runs/regenerate-images] [--jobs 2] [--only NAME ...]

Each image is made the way the page that shows it says, through the command line a reader would use:

* ``formationlab run NAME`` at the scenario's own seed (1), its ``trajectories.png`` and, where a page
  shows them, ``errors.png``, ``lambda.png`` or ``distance.png`` copied to ``docs/img/NAME-KIND.png``;
  ``fig5.9b-intercept`` is fig5.9b with the three settings of docs/swarm-control.md ("Aiming at the
  intercept");
* ``pso-stability.png``: ``formationlab pso-stability --w 0.7298 --c1 2 --c2 2 --plot ...``;
* ``deadlock-headon-zoom.png``: the Python block of docs/swarm-control.md that writes it, run as printed;
* ``fig5.8c-animation.gif``: ``formationlab animate RUN`` (the default GIF) of the fig5.8c run;
* ``viewer.png``: ``formationlab animate RUN --format html`` of the same run, opened at t = 45 s in
  headless Chromium (``chromium --headless --screenshot``; Debian: ``apt-get install chromium``). Without
  a Chromium the old screenshot is kept, the script says so and exits with status 1.

``--only`` takes image names without ``.png``/``.gif`` (e.g. ``narrow-passage-lf-trajectories viewer``).
Time: about 5 minutes on two cores (fig5.3-fig5.7 tune their gains online: 35 s each).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
IMG = ROOT / "docs" / "img"
INTERCEPT = ["swarm.aim=intercept", "swarm.assignment=bottleneck", "swarm.min_release_steps=4"]

#: run name -> (scenario, --set overrides, the plots the docs show)
RUNS: dict[str, tuple[str, list[str], tuple[str, ...]]] = {
    "fig5.1a": ("fig5.1a", [], ("trajectories",)),
    "fig5.1b": ("fig5.1b", [], ("trajectories", "errors")),
    "fig5.2a": ("fig5.2a", [], ("trajectories",)),
    "fig5.2b": ("fig5.2b", [], ("trajectories",)),
    "fig5.3": ("fig5.3", [], ("trajectories", "errors", "lambda")),
    "fig5.4": ("fig5.4", [], ("trajectories", "errors", "lambda")),
    "fig5.5": ("fig5.5", [], ("trajectories", "errors")),
    "fig5.6": ("fig5.6", [], ("trajectories", "errors")),
    "fig5.7": ("fig5.7", [], ("trajectories", "errors")),
    "narrow-passage-lf": ("narrow-passage-lf", [], ("trajectories",)),
    "fig5.8a": ("fig5.8a", [], ("trajectories",)),
    "fig5.8b": ("fig5.8b", [], ("trajectories",)),
    "fig5.8c": ("fig5.8c", [], ("trajectories", "distance")),
    "fig5.8d": ("fig5.8d", [], ("trajectories",)),
    "fig5.9a": ("fig5.9a", [], ("trajectories", "distance")),
    "fig5.9b": ("fig5.9b", [], ("trajectories",)),
    "fig5.9c": ("fig5.9c", [], ("trajectories",)),
    "fig5.9d": ("fig5.9d", [], ("trajectories",)),
    "fig5.9b-intercept": ("fig5.9b", INTERCEPT, ("trajectories",)),
    "fig5.8c-bicycle": ("fig5.8c-bicycle", [], ("trajectories",)),
    "narrow-passage": ("narrow-passage", [], ("trajectories", "distance")),
    "mixed-sizes": ("mixed-sizes", [], ("trajectories", "distance")),
    "deadlock-headon": ("deadlock-headon", [], ("trajectories", "distance")),
    "static-50": ("static-50", [], ("trajectories", "distance")),
}
EXTRA = ("pso-stability", "deadlock-headon-zoom", "fig5.8c-animation", "viewer")


def _cli(*args: str, cwd: Path = ROOT) -> None:
    cmd = [sys.executable, "-m", "formationlab", *args]
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[2:])}: exit {proc.returncode}\n{proc.stderr[-2000:]}")


def _run(out: Path, name: str) -> list[str]:
    scenario, overrides, _ = RUNS[name]
    sets = [a for o in overrides for a in ("--set", o)]
    _cli("run", scenario, *sets, "--out", str(out / name), "--force")
    return [name]


def _chromium() -> str | None:
    for exe in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(exe)
        if path:
            return path
    return None


def _screenshot(page: Path, fragment: str, png: Path, size: tuple[int, int]) -> bool:
    exe = _chromium()
    if exe is None:
        print("viewer.png: no chromium on PATH (Debian: apt-get install chromium); the old one is kept")
        return False
    args = [exe, "--headless", "--disable-gpu", "--hide-scrollbars", "--no-first-run", "--mute-audio"]
    args += ["--force-device-scale-factor=1", f"--window-size={size[0]},{size[1]}"]
    args += ["--virtual-time-budget=4000", f"--user-data-dir={png.parent / 'chromium-profile'}"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        args.append("--no-sandbox")  # chromium refuses to run as root with its sandbox
    proc = subprocess.run(
        [*args, f"--screenshot={png}", f"{page.resolve().as_uri()}#{fragment}"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    if proc.returncode != 0 or not png.is_file():
        print(f"viewer.png: chromium failed ({proc.returncode}): {proc.stderr[-500:]}")
        return False
    return True


def _zoom_block(out: Path) -> None:
    """docs/swarm-control.md's block that writes deadlock-headon-zoom.png, run in ``out``."""
    page = (ROOT / "docs" / "swarm-control.md").read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```python\n(.*?)```", page, re.S) if "deadlock-headon-zoom.png" in b)
    script = out / "deadlock_headon_zoom.py"
    script.write_text(block, encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], cwd=out, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"deadlock-headon-zoom block: exit {proc.returncode}\n{proc.stderr[-2000:]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "regenerate-images", help="run folders")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (each on one core)")
    ap.add_argument("--only", nargs="*", default=None, help="image names, e.g. narrow-passage-trajectories")
    args = ap.parse_args(argv)
    images = {f"{run}-{kind}": (run, kind) for run, (_, _, kinds) in RUNS.items() for kind in kinds}
    wanted = set(args.only) if args.only else {*images, *EXTRA}
    unknown = wanted - {*images, *EXTRA}
    if unknown:
        print(f"--only: unknown image {', '.join(sorted(unknown))}; known: {', '.join([*images, *EXTRA])}")
        return 2
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    runs = {images[w][0] for w in wanted if w in images}
    if wanted & {"fig5.8c-animation", "viewer"}:
        runs.add("fig5.8c")  # the animation and the viewer are of the fig5.8c run
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        for done in pool.map(lambda n: _run(out, n), sorted(runs)):
            print("ran", *done, flush=True)
    ok = True
    for img in sorted(wanted & set(images)):
        run, kind = images[img]
        shutil.copyfile(out / run / f"{kind}.png", IMG / f"{img}.png")
    if "pso-stability" in wanted:
        plot = str(IMG / "pso-stability.png")
        _cli("pso-stability", "--w", "0.7298", "--c1", "2", "--c2", "2", "--plot", plot)
    if "deadlock-headon-zoom" in wanted:
        _zoom_block(out)
        shutil.copyfile(out / "deadlock-headon-zoom.png", IMG / "deadlock-headon-zoom.png")
    if "fig5.8c-animation" in wanted:
        _cli("animate", str(out / "fig5.8c"), "--out", str(IMG / "fig5.8c-animation.gif"))
    if "viewer" in wanted:
        page = out / "fig5.8c" / "animation.html"
        _cli("animate", str(out / "fig5.8c"), "--format", "html", "--out", str(page))
        shot = out / "viewer.png"
        if _screenshot(page, "t=45", shot, (1200, 820)):
            shutil.copyfile(shot, IMG / "viewer.png")
        else:
            ok = False
    for img in sorted(wanted):
        path = next(IMG.glob(f"{img}.*"))
        print(f"{path.relative_to(ROOT)}  {path.stat().st_size / 1e3:.0f} kB")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
