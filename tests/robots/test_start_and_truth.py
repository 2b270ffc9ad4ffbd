"""Where the robots start, and the emulator's truth beside the record.

Against the ARCOS emulator in its MobileSim mode, which places robots as AMRISim does (robot k at (0, -k m)):
a drive that assumes the scenario's start is refused with exit 2 and a line per robot; ``--place`` puts
them at their start and the formation forms on the truth; ``show --truth`` judges a live run on the
poses the emulator wrote.
"""

import json
import math
import re
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from robot_helpers import Lateness, cli, fig510c_start, free_port_range

import formationlab as fl
from formationlab.robots.arcos import ArcosEmulator, ArcosLink
from formationlab.robots.drive import drive
from formationlab.robots.session import drive_to_folder
from formationlab.robots.start import StartCheck, StartRefused
from formationlab.robots.truth import COLUMNS, TruthWriter, judge_on_truth, read_truth

#: real time against emulated robots: on one test worker at a time, and run again under load in CI
pytestmark = [pytest.mark.realtime, pytest.mark.xdist_group("realtime")]

SUBTYPES = ("p3dx", "amigo", "amigo")


def _robots(emu):
    return ",".join(emu.addresses)


def _run(args, timeout=120):
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout)


def test_a_drive_whose_robots_are_not_at_the_scenario_start_is_refused(tmp_path):
    """AMRISim's own placement, the scenario's start assumed: exit 2, one line per robot that is off."""
    with ArcosEmulator(3, port=0, mode="mobilesim", subtypes=SUBTYPES) as emu:
        proc = _run(("drive fig5.10a --link arcos --robots", _robots(emu), "--out", tmp_path / "run"))
        moved = emu.truth()
        commands = emu.stats["commands"]
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    # robot 0 stands at (0, 0, 0), fig5.10a's leader start; robots 1 and 2 are 1.7 m and 3.6 m off
    assert len(lines) == 2, proc.stderr
    assert lines[0].startswith("formationlab: error: robot 1 (127.0.0.1:")
    assert "stands at (0.000 m, -1.000 m, 0.0 deg) (the simulator's SIMSTAT)" in lines[0]
    assert "1.735 m and 4.6 deg off, allowed 0.1 m, 5 deg (--start-tolerance)" in lines[0]
    assert lines[1].startswith("robot 2 (127.0.0.1:")
    assert "3.564 m" in lines[1]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "run").exists()
    assert np.abs(moved[:, 3:]).max() == 0.0  # no robot was moved
    assert commands > 0  # it did talk to them


def test_the_start_check_tolerance_and_a_measured_start(tmp_path):
    start = fig510c_start()
    off = start + np.array([[0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.0, 0.0, math.radians(7)]])
    scenario = fl.load_scenario("fig5.10c")
    with ArcosEmulator(3, port=0, mode="mobilesim", subtypes=SUBTYPES, starts=off) as emu:
        with pytest.raises(StartRefused) as refused:
            drive(scenario, ArcosLink(emu.addresses), seed=1, duration=0.3)
        assert str(refused.value).count("\n") == 0  # one robot off: robot 2, turned 7 degrees
        assert str(refused.value).startswith("robot 2 (")
        wide = StartCheck(distance=0.05, heading=math.radians(8))
        with pytest.raises(
            StartRefused, match=r"^robot 1 \(.*: 0\.0[56]\d m and 0\.\d deg off, allowed 0\.05 m, 8 deg"
        ):
            drive(scenario, ArcosLink(emu.addresses), seed=1, duration=0.3, start=wide)
        # the user says where the robots stand: measured, never refused
        run = drive(scenario, ArcosLink(emu.addresses), seed=1, duration=0.3, initial=off)
    assert run.status == "done"
    assert run.live["start"]["source"] == "the simulator's SIMSTAT"
    assert np.allclose(run.result.poses[0], off, atol=1e-3)
    bad = _run(("drive fig5.10c --link local --start-tolerance 0.1 --out", tmp_path / "x"))
    assert bad.returncode == 2
    assert bad.stderr.strip() == (
        "formationlab: error: --start-tolerance = '0.1': expected M,DEG (metres, degrees), e.g. 0.1,5"
    )


def test_pose_source_simstat_drives_on_the_true_pose_and_checks_the_start():
    scenario = fl.load_scenario("fig5.10c")
    with ArcosEmulator(3, port=0, mode="mobilesim", subtypes=SUBTYPES) as emu:
        link = ArcosLink(emu.addresses)
        with pytest.raises(StartRefused, match="the pose source"):
            drive(scenario, link, seed=1, duration=0.3, poses=link.simstat_source())
        link = ArcosLink(emu.addresses)
        run = drive(
            scenario, link, seed=1, duration=2.0, poses=link.simstat_source(), start=StartCheck(place=True)
        )
        truth = emu.truth()
    assert run.status == "done", run.reason
    assert np.allclose(run.result.poses[0], fig510c_start(), atol=0.01)  # whole mm and degrees
    assert np.abs(run.result.poses[-1, :, :2] - truth[:, :2]).max() < 0.05  # a cycle of travel at most


def test_place_needs_a_link_that_can_place(tmp_path):
    proc = _run(("drive fig5.10c --link local --place --out", tmp_path / "run"))
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        "formationlab: error: --place: the local link cannot place robots (only ARCOS simulators can)"
    )
    proc = _run(("drive fig5.10c --link local --pose-source simstat --out", tmp_path / "run"))
    assert proc.returncode == 2
    assert "--pose-source simstat: only with --link arcos" in proc.stderr


def test_truth_writer_writes_a_csv_any_tool_reads_with_the_placement_as_a_jump(tmp_path):
    path = tmp_path / "truth.csv"
    with ArcosEmulator(2, port=0, mode="mobilesim") as emu:
        writer = TruthWriter(emu, path, emu.addresses, period=0.05).start()
        with ArcosLink(emu.addresses) as link:
            link.open(3.0)
            time.sleep(0.2)
            link.place(np.array([[1.0, 2.0, 0.5], [-1.0, -2.0, -0.5]]))
            time.sleep(0.2)
        writer.close()
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    rows = [line.split(",") for line in lines[1:]]
    assert {r[2] for r in rows} == set(emu.addresses)
    truth = read_truth(path)
    t, p = truth.times[emu.addresses[1]], truth.poses[emu.addresses[1]]
    jump = int(np.argmax(np.hypot(*np.diff(p[:, :2], axis=0).T)))
    # the rows just before and just after the move are microseconds apart: no glide between the poses
    assert t[jump + 1] - t[jump] < 0.01
    assert np.allclose(p[jump], [0.0, -1.0, 0.0])
    assert np.allclose(p[jump + 1], [-1.0, -2.0, math.radians(-29)])
    assert np.all(np.diff(t) >= 0)


def _drive_placed(name, tmp_path, results):
    """One figure: the MobileSim-mode emulator writing its truth, ``drive --place``, ``show --truth``."""
    port = free_port_range(3)
    truth = tmp_path / f"{name}.csv"
    emu = ArcosEmulator(3, port=port, mode="mobilesim", subtypes=SUBTYPES).start()
    writer = TruthWriter(emu, truth, emu.addresses).start()
    try:
        run = tmp_path / name
        d = _run(("drive", name, "--link arcos --place --no-plots --robots", _robots(emu), "--out", run), 180)
    finally:
        writer.close()
        emu.close()
    shown = _run(("show", run, "--truth", truth, "--json"))
    results[name] = (d, shown)


@pytest.mark.slow  # 55 s of driving in real time, the three figures at once
def test_drive_place_forms_fig510abc_on_the_truth(tmp_path):
    """Against the emulator in its MobileSim mode, ``drive --place`` forms fig5.10a-c with true slot
    errors under 0.05 m, judged on the emulator's truth."""
    results = {}
    threads = [
        threading.Thread(target=_drive_placed, args=(n, tmp_path, results))
        for n in ("fig5.10a", "fig5.10b", "fig5.10c")
    ]
    with Lateness() as late:
        for t in threads:
            t.start()
        for t in threads:
            t.join(240)
    # a pose is compared with the truth at the time it was received: a busy machine delays that by as
    # much as it delays this process's threads, at the largest speed these figures allow (0.6 m/s)
    slack = 0.6 * late.worst()
    assert set(results) == {"fig5.10a", "fig5.10b", "fig5.10c"}
    for name, (d, shown) in results.items():
        assert d.returncode == 0, (name, d.stderr)
        assert shown.returncode == 0, (name, shown.stderr)
        out = json.loads(shown.stdout)
        truth = out["truth"]
        on_truth = {c["id"]: c for c in truth["summary"]["claims"]}
        assert all(c["passed"] for c in on_truth.values()), (name, on_truth)
        followers = truth["robots"][1:]
        assert max(r["final_slot_error_true_m"] for r in followers) < 0.05, (name, followers)
        # the placed odometry agrees with the truth: the recorded poses are where the robots were
        assert max(r["max_pose_error_m"] for r in truth["robots"]) < 0.02 + slack, (name, truth["robots"])
        assert out["live"]["start"]["source"] == "read back after --place"


def _field(row, column, value=None):
    """A truth row's field (``value`` None), or the row with that field replaced."""
    parts = row.split(",")
    if value is None:
        return parts[COLUMNS.index(column)]
    parts[COLUMNS.index(column)] = value
    return ",".join(parts)


def test_show_truth_refuses_bad_files_in_one_line(tmp_path):
    scenario = fl.load_scenario("fig5.10c")
    truth = tmp_path / "truth.csv"
    with ArcosEmulator(3, port=0, subtypes=SUBTYPES, starts=fig510c_start()) as emu:
        writer = TruthWriter(emu, truth, emu.addresses).start()
        drive_to_folder(
            scenario, ArcosLink(emu.addresses), tmp_path / "run", seed=1, duration=1.0, plots=False
        )
        writer.close()
    judged = judge_on_truth(tmp_path / "run", truth)
    assert [r["in_truth"] for r in judged["robots"]] == emu.addresses
    run = tmp_path / "run"
    good = truth.read_text().splitlines()
    head, rows = good[0], good[1:]
    renamed = [_field(r, "name", _field(r, "name").replace(":", ";")) for r in rows]
    cases = {
        "missing.csv": (None, r"--truth = \S+missing\.csv: no such file$"),
        "header.csv": ("time,x,y\n1,2,3", r"line 1 must be the header wall_time,robot,name,x,y,theta"),
        "word.csv": (
            "\n".join([head, *rows[:2], _field(rows[2], "x", "abc")]),
            r"line 4, x = 'abc': not a number$",
        ),
        "nan.csv": (
            "\n".join([head, *rows[:2], _field(rows[2], "y", "nan")]),
            r"line 4, y = 'nan': allowed are finite",
        ),
        "back.csv": (
            "\n".join([head, rows[3], rows[0]]),
            r"line 3, wall_time = .*earlier than the row before",
        ),
        "other.csv": ("\n".join([head, *renamed]), r"robot '127\.0\.0\.1:\d+' of the run is not in it"),
        "old.csv": (
            "\n".join([head, *[_field(r, "wall_time", str(1000 + k)) for k, r in enumerate(rows)]]),
            r"the run lasts from",
        ),
        "short.csv": ("\n".join([head, rows[0]]), r"needs at least two rows per robot"),
    }
    for name, (text, pattern) in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text + "\n")
        proc = _run(("show", run, "--truth", path))
        assert proc.returncode == 2, (name, proc.stdout)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, (name, proc.stderr)
        assert lines[0].startswith("formationlab: error: "), (name, lines)
        assert re.search(pattern, lines[0]), (name, lines[0])
    sim_run = tmp_path / "simrun"
    assert _run(("run fig5.10c --t-final 1 --no-plots --out", sim_run)).returncode == 0
    proc = _run(("show", sim_run, "--truth", truth))
    assert proc.returncode == 2
    assert proc.stderr.strip().endswith("is not a live run (written by 'formationlab drive')")


def test_robots_truth_and_mode_flags(tmp_path):
    proc = _run(("robots --link arcos --count 1 --truth", tmp_path / "t.txt"))
    assert proc.returncode == 2
    assert (
        proc.stderr.strip()
        == f"formationlab: error: --truth = {tmp_path / 't.txt'}: expected a .csv file name"
    )
    proc = _run(("robots --link ros2 --count 1 --mode mobilesim",))
    assert proc.returncode == 2
    assert proc.stderr.strip() == "formationlab: error: --mode = mobilesim: only with --link arcos"
    # the command line: the emulator writes its truth until it is stopped
    port = free_port_range(2)
    path = tmp_path / "t.csv"
    with subprocess.Popen(
        cli(f"robots --link arcos --count 2 --mode mobilesim --port {port} --truth", path),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    ) as emu:
        try:
            assert emu.stdout.readline().startswith("emulating 2 arcos robot(s)")
            time.sleep(0.5)
        finally:
            emu.send_signal(signal.SIGINT)  # Ctrl-C: the emulator stops and closes its truth file
            emu.wait(10)
    truth = read_truth(path)
    assert sorted(truth.times) == [f"127.0.0.1:{port}", f"127.0.0.1:{port + 1}"]
    assert np.allclose(truth.poses[f"127.0.0.1:{port + 1}"][0], [0.0, -1.0, 0.0])
