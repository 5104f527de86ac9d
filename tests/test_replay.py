"""Replay: a synthetic log converted to .rrd that `rerun rrd verify` accepts, with the values
read back from the recording; trial slices, chunking, damaged logs and bad inputs."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from graspexp import replay as replay_mod
from graspexp.errors import GraspexpError, LogError
from graspexp.log import RunLog, TrialLog, scan
from graspexp.records import TrialRecord
from graspexp.se3 import Pose, axis_angle_to_quat

RERUN = Path(sys.executable).with_name("rerun")
HEADER = {"object": "no_such_object", "mode": "empirical", "seed": 1}


def rerun_cli() -> str:
    exe = str(RERUN) if RERUN.exists() else shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun CLI not installed")
    return exe


def synthetic_log(path: Path, n: int = 3, chunk_size: int = 512 * 1024) -> None:
    """n trials with links, object (true, estimated), grasp, F/T, gap, joints, plan, image;
    chunk_size: the MCAP chunk size in bytes (small: a trial spans several chunks).

    /tf: five link-only messages per trial (t = 0.3 + 0.1 k s) and one with the objects, the
    grasp and link1 at (0.05, 0, 0.05) (t = 0.25 s). In trial 2's last sample (t = 0.7 s)
    link6's pose and joint1 are NaN (stored as null)."""
    with RunLog(path, HEADER, chunk_size=chunk_size) as log:
        for i in range(n):
            tl = TrialLog(i)
            obj = Pose(np.array([0.45, 0.0, 0.01]), axis_angle_to_quat(np.array([0, 0, 1.0]), i))
            est = Pose(obj.position + np.array([0.004, -0.003, 0.0]), obj.quaternion)
            grasp = Pose(np.array([0.0, 0.0, 0.12]), np.array([0.0, 1.0, 0.0, 0.0]))
            tl.state(0.0, "estimate_pose", "ok", "sample_grasp")
            tl.pose(0.0, "object_true", obj)
            tl.pose(0.0, "object_estimated", est)
            tl.image(0.0, "stereo_left", np.full((8, 10, 3), 40 * i, np.uint8))
            tl.state(0.1, "sample_grasp", "ok", "plan")
            tl.plan(0.2, "ok", planning_s=0.05)
            link1 = Pose(np.array([0.05, 0.0, 0.05]), np.array([1.0, 0, 0, 0]))
            tl.frames(
                0.25, {"object": obj, "object_estimated": est, "grasp": est @ grasp, "link1": link1}
            )
            for k in range(5):
                t = 0.3 + 0.1 * k
                links = {  # link j: yaw 0.1 j about z
                    f"link{j}": Pose(
                        np.array([0.05 * j, 0.0, 0.1 * j + k * 0.01]),
                        axis_angle_to_quat(np.array([0, 0, 1.0]), 0.1 * j),
                    )
                    for j in range(1, 7)
                }
                joints = np.full(6, 0.1 * k)
                if (i, k) == (2, 4):
                    links["link6"] = Pose(np.full(3, np.nan), np.array([1.0, 0, 0, 0]))
                    joints[0] = np.nan
                tl.frames(t, links)
                tl.joints(t, joints)
                tl.ft(t, [0.1, 0.0, -2.0 - k], [0.0, 0.01, 0.0], residual_force=[0, 0, 0.1 * k])
                tl.gripper(t, 0.08 - 0.015 * k)
            tl.state(0.8, "close", "void" if i == 1 else "ok", "void_grasp" if i == 1 else "lift")
            tl.text(0.8, "done")
            log.write_trial(
                tl,
                TrialRecord(
                    outcome="e_r" if i == 1 else "s",
                    reason="void_grasp" if i == 1 else "success",
                    mode="empirical", seed=i, grasp_in_object=grasp, grasp_in_world=est @ grasp,
                    object_to_world_true=obj, object_to_world_estimated=est, density_value=0.5,
                    wall_s=0.1,
                ),
            )  # fmt: skip


def recorded_rows(rrd: Path) -> dict[str, list[dict]]:
    """Temporal rows of a recording by entity path, sorted by (sim_time, trial): each row a dict
    of the times (sim_time in ns, trial) and component values (e.g. "Scalars:scalars": [0.2])."""
    import pyarrow as pa
    import rerun as rr

    rows: dict[str, list[dict]] = {}
    for chunk in rr.chunk.RrdReader(rrd).stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        cols = {}
        for name in batch.schema.names:
            if name.startswith("rerun.controls"):
                continue
            col = batch.column(name)
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            cols[name] = col.to_pylist()
        for i in range(chunk.num_rows):
            rows.setdefault(chunk.entity_path, []).append({k: v[i] for k, v in cols.items()})
    for entity_rows in rows.values():
        entity_rows.sort(key=lambda r: (r["sim_time"], r["trial"]))
    return rows


def static_components(rrd: Path) -> dict[str, set[str]]:
    """Component names logged statically, by entity path."""
    import rerun as rr

    out: dict[str, set[str]] = {}
    for chunk in rr.chunk.RrdReader(rrd).stream():
        if chunk.is_static:
            names = chunk.to_record_batch().schema.names
            out.setdefault(chunk.entity_path, set()).update(names)
    return out


def entity_paths(rrd: Path) -> set[str]:
    out = subprocess.run(
        [rerun_cli(), "rrd", "print", str(rrd)], capture_output=True, text=True, check=True
    ).stdout
    return set(re.findall(r" - (/[^ ]+) - ", out))


def test_replay_writes_a_recording_rerun_verifies(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log)
    out = tmp_path / "replay.rrd"
    summary = replay_mod.replay(log, out)
    assert summary.trials == 3 and summary.messages > 3 * 20 and summary.damage is None
    assert out.is_file() and not (tmp_path / "replay.rrd.tmp").exists()
    res = subprocess.run([rerun_cli(), "rrd", "verify", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    paths = entity_paths(out)
    expected = {
        "/world/robot/link1",
        "/world/robot/link6",
        "/world/robot/skeleton",
        "/world/object/true",
        "/world/object/estimated",
        "/world/grasp",
        "/world/grasp/glyph",
        "/ft/force/z",
        "/ft/residual_force/z",
        "/gripper/gap",
        "/joints/joint3",
        "/fsm",
        "/plan",
        "/trials",
        "/counts/s",
        "/cameras/stereo_left",
        "/log",
    }
    assert expected <= paths, expected - paths
    assert "/world/object/true/mesh" not in paths  # unknown object: axes only
    assert any("no mesh for object 'no_such_object'" in line for line in summary.lines())


def test_replay_draws_the_object_mesh(tmp_path, monkeypatch):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=1)
    tetra = SimpleNamespace(
        vertices=np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float),
        faces=np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
    )
    seen = []
    monkeypatch.setattr(replay_mod, "_object_mesh", lambda header: seen.append(header) or tetra)
    out = tmp_path / "mesh.rrd"
    replay_mod.replay(log, out)
    assert seen and seen[0]["object"] == "no_such_object"
    paths = entity_paths(out)
    assert {"/world/object/true/mesh", "/world/object/estimated/mesh"} <= paths


def test_replay_of_a_damaged_log_keeps_what_precedes_the_damage(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=3)
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    for frac in np.linspace(0.9, 0.1, 17):  # a cut inside the data, after the first trial
        cut.write_bytes(data[: int(len(data) * frac)])
        if 1 <= len(scan(cut).trials) < 3:
            break
    summary = replay_mod.replay(cut, tmp_path / "cut.rrd")
    assert 1 <= summary.trials < 3
    assert summary.damage and any("damaged" in line for line in summary.lines())
    res = subprocess.run([rerun_cli(), "rrd", "verify", str(tmp_path / "cut.rrd")])
    assert res.returncode == 0


def test_bad_inputs_raise_log_error(tmp_path):
    with pytest.raises(LogError, match="not found"):
        replay_mod.replay(tmp_path / "missing.mcap", tmp_path / "x.rrd")
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"PK\x03\x04 not an mcap at all")
    with pytest.raises(LogError, match="not an MCAP file"):
        replay_mod.replay(foreign, tmp_path / "x.rrd")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match="no run header"):
        replay_mod.replay(empty, tmp_path / "x.rrd")
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=1)
    with pytest.raises(LogError, match=r"must end in \.rrd"):
        replay_mod.replay(log, tmp_path / "x.txt")
    assert not (tmp_path / "x.rrd").exists() and not (tmp_path / "x.txt").exists()


def test_cli_replay(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=1)
    graspexp = Path(sys.executable).with_name("graspexp")
    res = subprocess.run([str(graspexp), "replay", str(log)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "replayed" in res.stdout and (tmp_path / "trials.rrd").is_file()
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello")
    res = subprocess.run([str(graspexp), "replay", str(bad)], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip() == f"error: {bad}: not an MCAP file"


def test_cli_replay_trials(tmp_path, monkeypatch, capsys):
    from graspexp import cli

    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=2)
    out = tmp_path / "s.rrd"
    monkeypatch.setattr(
        sys, "argv", ["graspexp", "replay", str(log), "--trials", "1:", "--out", str(out)]
    )
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code in (0, None)
    assert "of 1 trials" in capsys.readouterr().out
    assert {r["trial"] for r in recorded_rows(out)["/trials"]} == {1}
    monkeypatch.setattr(sys, "argv", ["graspexp", "replay", str(log), "--trials", "x"])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().startswith("error: --trials 'x': expected A:B")


def at(rows: list[dict], sim_ns: int) -> dict:
    (row,) = [r for r in rows if r["sim_time"] == sim_ns]
    return row


def test_replay_values_on_the_log_timeline(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log)
    out = tmp_path / "replay.rrd"
    replay_mod.replay(log, out)
    rows = recorded_rows(out)
    starts = {t.trial: round(t.t_start_s * 1e9) for t in scan(log).trials}
    ends = {t.trial: round((t.t_start_s + t.sim_s) * 1e9) for t in scan(log).trials}
    k, i = 2, 1  # the third motion sample (t = 0.5 s) of trial 1
    t = starts[i] + 500_000_000
    joint = at(rows["/joints/joint3"], t)
    assert joint["trial"] == i and joint["Scalars:scalars"] == pytest.approx([0.1 * k])
    assert len(rows["/joints/joint3"]) == 3 * 5 and len(rows["/joints/joint1"]) == 3 * 5 - 1
    assert at(rows["/gripper/gap"], t)["Scalars:scalars"] == pytest.approx([0.08 - 0.015 * k])
    assert at(rows["/ft/force/z"], t)["Scalars:scalars"] == pytest.approx([-2.0 - k])
    assert at(rows["/ft/residual_force/z"], t)["Scalars:scalars"] == pytest.approx([0.1 * k])
    assert "/gripper/command" not in rows  # logged as null: no rows
    # A /tf link (a message without a trial field) takes its trial's index.
    link = at(rows["/world/robot/link2"], t)
    assert link["trial"] == i
    assert link["Transform3D:translation"][0] == pytest.approx([0.1, 0.0, 0.2 + 0.01 * k])
    yaw = [0.0, 0.0, np.sin(0.1), np.cos(0.1)]  # 0.2 rad about z, (x, y, z, w)
    assert link["Transform3D:quaternion"][0] == pytest.approx(yaw, abs=1e-6)
    strip = np.array(at(rows["/world/robot/skeleton"], t)["LineStrips3D:strips"][0])
    assert strip.shape == (6, 3)
    assert strip[:, 2] == pytest.approx([0.1 * j + 0.01 * k for j in range(1, 7)])
    # A /tf message with objects and a link.
    link1 = at(rows["/world/robot/link1"], starts[i] + 250_000_000)
    assert link1["Transform3D:translation"][0] == pytest.approx([0.05, 0.0, 0.05])
    assert len(rows["/world/robot/link1"]) == 3 * 6
    grasp = at(rows["/world/grasp"], starts[i] + 250_000_000)
    assert grasp["Transform3D:quaternion"][0] == pytest.approx(
        [np.cos(i / 2), np.sin(i / 2), 0.0, 0.0], abs=1e-6
    )  # yaw i about z, then a half turn about x: (x, y, z, w) = (cos, sin, 0, 0)(i / 2)
    # NaN (null) samples are no rows; the rest of their message is kept.
    t_nan = starts[2] + 700_000_000
    assert [r for r in rows["/world/robot/link6"] if r["sim_time"] == t_nan] == []
    link5 = at(rows["/world/robot/link5"], t_nan)["Transform3D:translation"][0]
    assert link5 == pytest.approx([0.25, 0.0, 0.54])
    strip = np.array(at(rows["/world/robot/skeleton"], t_nan)["LineStrips3D:strips"][0])
    assert strip.shape == (5, 3)
    assert [r for r in rows["/joints/joint1"] if r["sim_time"] == t_nan] == []
    assert at(rows["/joints/joint2"], t_nan)["Scalars:scalars"] == pytest.approx([0.4])
    # The object's true pose: yaw i about z, as (x, y, z, w); from /tf, the pose topic and the
    # trial record, in that order on the timeline.
    true_rows = rows["/world/object/true"]
    assert next(r["sim_time"] for r in true_rows if r["trial"] == i) == starts[i]
    q_xyzw = [0.0, 0.0, np.sin(i / 2), np.cos(i / 2)]
    record_pose = at(true_rows, ends[i])
    assert record_pose["Transform3D:translation"][0] == pytest.approx([0.45, 0.0, 0.01])
    assert record_pose["Transform3D:quaternion"][0] == pytest.approx(q_xyzw, abs=1e-6)
    est = at(rows["/world/object/estimated"], starts[i])
    assert est["Transform3D:translation"][0] == pytest.approx([0.454, -0.003, 0.01])
    # Text: the trial's outcome, FSM transitions, the plan; running counts per record.
    trials = rows["/trials"]
    assert [r["trial"] for r in trials] == [0, 1, 2]
    assert trials[1]["TextLog:text"] == ["trial 1: e_r (void_grasp), density 0.5"]
    assert trials[1]["TextLog:level"] == ["WARN"] and trials[0]["TextLog:level"] == ["INFO"]
    assert [r["sim_time"] for r in trials] == [ends[j] for j in range(3)]
    fsm = [r["TextLog:text"][0] for r in rows["/fsm"] if r["trial"] == 1]
    assert fsm == [
        "trial 1: estimate_pose --ok--> sample_grasp",
        "trial 1: sample_grasp --ok--> plan",
        "trial 1: close --void--> void_grasp",
    ]
    assert rows["/plan"][0]["TextLog:text"] == ["trial 0: plan ok in 0.050 s"]
    assert [r["Scalars:scalars"][0] for r in rows["/counts/s"]] == [1, 1, 2]
    assert [r["Scalars:scalars"][0] for r in rows["/counts/e_r"]] == [0, 1, 1]
    assert [r["trial"] for r in rows["/cameras/stereo_left"]] == [0, 1, 2]
    assert rows["/log"][0]["TextLog:text"] == ["done"]
    # Every temporal row has the three timelines.
    for entity, entity_rows in rows.items():
        assert {"sim_time", "wall_time", "trial"} <= set(entity_rows[0]), entity
    statics = static_components(out)
    assert "TransformAxes3D:axis_length" in statics["/world/robot/link4"]
    assert "SeriesLines:colors" in statics["/ft/torque/x"]


def test_chunking_does_not_change_the_recording(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log)
    one = recorded_rows(replay_mod.replay(log, tmp_path / "a.rrd", chunk_rows=1).out)
    big = recorded_rows(replay_mod.replay(log, tmp_path / "b.rrd", chunk_rows=10_000).out)
    assert one == big and len(one["/world/robot/link1"]) == 18


def test_replay_a_slice_of_trials(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=4)
    out = tmp_path / "slice.rrd"
    summary = replay_mod.replay(log, out, trials="1:3")
    assert summary.trials == 2
    res = subprocess.run([rerun_cli(), "rrd", "verify", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    rows = recorded_rows(out)
    for entity in ("/joints/joint1", "/world/robot/link1", "/trials", "/fsm"):
        assert {r["trial"] for r in rows[entity]} == {1, 2}, entity
    # The running counts include the skipped trial 0 (s): after trial 1 (e_r) s = 1, e_r = 1.
    assert [r["Scalars:scalars"][0] for r in rows["/counts/s"]] == [1, 2]
    assert [r["Scalars:scalars"][0] for r in rows["/counts/e_r"]] == [1, 1]
    empty = replay_mod.replay(log, tmp_path / "none.rrd", trials="10:")
    assert empty.trials == 0 and empty.messages == 0
    assert any("no trial of the log is in --trials 10:" in line for line in empty.lines())


def test_parse_trial_range():
    parse = replay_mod.parse_trial_range
    assert parse("3:10") == (3, 10)
    assert parse("3:") == (3, None) and parse(":7") == (None, 7) and parse("5") == (5, 6)
    for bad in ("a:b", "1:2:3", "-1:4", "5:5", "7:3", ""):
        with pytest.raises(GraspexpError, match="--trials"):
            parse(bad)


def test_a_damaged_logs_trial_in_flight_keeps_its_index(tmp_path):
    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=3, chunk_size=2048)  # a trial spans several chunks
    data = log.read_bytes()
    cut = tmp_path / "cut.mcap"
    kept = None
    for size in range(len(data) - 500, len(data) // 3, -500):  # cut inside the last trial
        cut.write_bytes(data[:size])
        info = scan(cut)
        if len(info.trials) == 2 and info.messages > info.last_trial_message + 5:
            kept = info
            break
    assert kept is not None, "no cut leaves part of the last trial"
    rows = recorded_rows(replay_mod.replay(cut, tmp_path / "cut.rrd").out)
    assert {r["trial"] for r in rows["/trials"]} == {0, 1}
    in_flight = {r["trial"] for r in rows["/joints/joint1"]} - {0, 1}
    assert in_flight == {2}
    assert {r["trial"] for r in rows["/world/robot/link1"]} <= {0, 1, 2}


@pytest.mark.parametrize("chunk_size", [512 * 1024, 2048])
def test_a_slice_read_through_the_index_is_the_slice_read_whole(tmp_path, monkeypatch, chunk_size):
    """A complete log's slice comes through the MCAP index (only its chunks are read); the
    recording is the one the whole, streaming read gives, for open and closed ranges, and
    with trials that span several chunks."""
    from graspexp import log as log_mod

    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=5, chunk_size=chunk_size)
    for text in ("1:3", "0:1", "3:", ":2", "4"):
        lo, hi = replay_mod.parse_trial_range(text)
        sliced = log_mod.read_trial_slice(log, lo, hi)
        assert sliced is not None and sliced.header["object"] == HEADER["object"]
        whole = {m.log_time for m in log_mod.read_messages(log)}
        assert {m.log_time for m in sliced.messages} < whole  # a part: the index was used
        indexed = recorded_rows(replay_mod.replay(log, tmp_path / "i.rrd", trials=text).out)
        with monkeypatch.context() as m:
            m.setattr(replay_mod, "read_trial_slice", lambda *a: None)
            streamed = recorded_rows(replay_mod.replay(log, tmp_path / "s.rrd", trials=text).out)
        assert indexed == streamed, text


def test_a_cut_log_has_no_index_and_is_read_whole(tmp_path):
    from graspexp import log as log_mod

    log = tmp_path / "trials.mcap"
    synthetic_log(log, n=3)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:-300])  # the summary and footer are gone
    assert log_mod.read_trial_slice(cut, 1, 2) is None
    summary = replay_mod.replay(cut, tmp_path / "cut.rrd", trials="1:2")
    assert summary.trials == 1 and summary.damage is not None
