"""`formationlab export RUN --format mcap|csv`: files read back with independent readers."""

import csv
import math
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest

from formationlab.cli import main
from formationlab.results.export import CSV_COLUMNS, csv_columns
from formationlab.results.io import load_result
from formationlab.scenarios import builtin_text


def _cli(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def test_mcap_reads_back_with_the_mcap_reader(capsys, deadlock_run: Path, tmp_path: Path):
    reader_mod = pytest.importorskip("mcap.reader", reason="the [robots] extra writes MCAP")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    out = tmp_path / "run.mcap"
    code, text, err = _cli(capsys, "export", deadlock_run, "--format", "mcap", "--out", out)
    assert code == 0, err
    assert f"wrote {out}" in text
    r = load_result(deadlock_run)
    T, n = r.t.size, r.n_robots
    counts: Counter[str] = Counter()
    odom = defaultdict(dict)
    cmd = defaultdict(dict)
    events = []
    boxes = []
    with open(out, "rb") as fh:
        reader = reader_mod.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        summary = reader.get_summary()
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        for _, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            topic = channel.topic
            if topic.endswith("/odom"):
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                assert stamp == message.log_time
                p = msg.pose.pose
                odom[topic][message.log_time] = (p.position.x, p.position.y, _yaw(p.orientation))
            elif topic.endswith("/cmd_vel"):
                cmd[topic][message.log_time] = (msg.linear.x, msg.angular.z)
            elif topic == "/formationlab/events":
                events.append((message.log_time, msg.data))
            elif topic == "/formationlab/footprints":
                boxes.append(msg.markers)
    assert types["/robot0/odom"] == "nav_msgs/msg/Odometry"
    assert types["/robot0/cmd_vel"] == "geometry_msgs/msg/Twist"
    assert types["/formationlab/footprints"] == "visualization_msgs/msg/MarkerArray"
    for i in range(n):
        assert counts[f"/robot{i}/odom"] == T
        assert counts[f"/robot{i}/cmd_vel"] == T - 1
        assert counts[f"/robot{i}/slot"] == T
    assert counts["/formationlab/events"] == len(r.events) > 0
    assert counts["/formationlab/footprints"] == T
    # the values and the simulation-time stamps (ns) against result.npz
    for i in range(n):
        for k in (0, T // 2, T - 1):
            ns = round(float(r.t[k]) * 1e9)
            x, y, yaw = odom[f"/robot{i}/odom"][ns]
            assert (x, y) == pytest.approx(tuple(r.poses[k, i, :2]), abs=1e-12)
            assert math.remainder(yaw - r.poses[k, i, 2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        for k in (0, T - 2):
            ns = round(float(r.t[k]) * 1e9)
            assert cmd[f"/robot{i}/cmd_vel"][ns] == pytest.approx(tuple(r.commands[k, i]), abs=1e-12)
    reverse = [v for v, _ in cmd["/robot0/cmd_vel"].values() if v < 0]
    assert reverse, "the release's backward move is in the commands"
    assert events[0][0] == round(float(r.events[0]["t"]) * 1e9)
    assert '"deadlock"' in "".join(d for _, d in events)
    first = boxes[0]
    assert len(first) == n
    assert (first[0].scale.x, first[0].scale.y) == pytest.approx(tuple(r.footprints[0]))
    assert (first[1].pose.position.x, first[1].pose.position.y) == pytest.approx(tuple(r.poses[0, 1, :2]))


def test_csv_has_a_row_per_sample_and_robot(capsys, swarm_run: Path, tmp_path: Path):
    code, _, err = _cli(capsys, "export", swarm_run, "--format", "csv")
    assert code == 0, err
    path = swarm_run / "result.csv"
    r = load_result(swarm_run)
    with open(path, encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS == csv_columns(r)
    assert len(rows) == r.t.size * r.n_robots
    k, i = 37, 4
    row = rows[k * r.n_robots + i]
    assert (float(row["t"]), int(row["robot"])) == (r.t[k], i)
    assert [float(row[c]) for c in ("x", "y", "theta")] == list(r.poses[k, i])  # repr round-trips exactly
    assert [float(row[c]) for c in ("v", "omega")] == list(r.commands[k, i])
    assert [float(row[c]) for c in ("slot_x", "slot_y")] == list(r.world_slots()[k, i])
    frozen = np.array(
        [[int(rows[k * r.n_robots + j]["frozen"]) for j in range(r.n_robots)] for k in range(5)]
    )
    assert np.array_equal(frozen, r["frozen"][:5].astype(int))
    assert frozen.any()  # fig5.8c starts with freezes
    last = rows[-1]
    assert last["v"] == last["omega"] == last["frozen"] == ""  # no command after the last sample


def test_csv_of_a_leader_follower_run_has_the_errors(capsys, lf_run: Path, tmp_path: Path):
    out = tmp_path / "lf.csv"
    assert _cli(capsys, "export", lf_run, "--format", "csv", "--out", out)[0] == 0
    r = load_result(lf_run)
    with open(out, encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[-3:] == ["e_x", "e_y", "e_theta"]
    assert rows[0]["e_x"] == ""  # the leader
    assert float(rows[1]["e_y"]) == r["errors"][0, 1, 1]


def test_export_of_a_builtin_still_prints_its_toml(capsys):
    code, out, err = _cli(capsys, "export", "fig5.8c")
    assert code == 0
    assert err == ""
    assert out == builtin_text("fig5.8c")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["fig5.8c", "--out", "x.toml"], "--out needs a run folder"),
        (["nowhere", "--format", "csv"], "result.npz: no such file"),
        (["{run}", "--format", "csv", "--out", "x.mcap"], "--out = x.mcap: expected a .csv"),
        (["{run}", "--format", "json"], "invalid choice"),
        (["no-such-scenario"], "no-such-scenario"),
    ],
)
def test_export_bad_input_is_one_line_and_exit_2(capsys, swarm_run: Path, args, needle):
    code, _, err = _cli(capsys, "export", *(a.replace("{run}", str(swarm_run)) for a in args))
    assert code == 2
    assert needle in err
    assert err.count("\n") == 1
