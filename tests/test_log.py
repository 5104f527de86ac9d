"""The run log: written and read back equal, killed and recovered, resumed, truncated, foreign."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspexp.errors import LogError
from graspexp.log import (
    FT_TOPIC,
    GRIPPER_TOPIC,
    JOINTS_TOPIC,
    PLAN_TOPIC,
    STATE_TOPIC,
    TF_TOPIC,
    TRIAL_TOPIC,
    RunLog,
    TrialLog,
    pose_from_foxglove,
    read_header,
    read_messages,
    read_trials,
    scan,
    to_json_value,
)
from graspexp.records import OUTCOMES, TrialRecord
from graspexp.se3 import Pose, quat_angle, random_quaternions

HEADER = {"object": "pan", "mode": "initial", "seed": 7, "workers": 2, "config": {"k": [1, 2]}}


def make_trial(i: int, rng: np.random.Generator) -> tuple[TrialLog, TrialRecord]:
    """A trial with a few messages of each kind and a record whose content depends on i."""
    tl = TrialLog(i)
    q = random_quaternions(3, rng)
    obj = Pose(np.array([0.4, 0.1 * (i % 3), 0.02]), q[0])
    est = Pose(obj.position + 0.005, q[1])
    grasp = Pose(np.array([0.0, 0.05, 0.1]), q[2])
    tl.state(0.0, "estimate_pose", "ok", "sample_grasp")
    tl.state(0.5, "sample_grasp", "ok", "plan")
    for k in range(3):
        tl.joints(0.5 + 0.1 * k, np.linspace(0, 1, 6) * k, names=[f"joint{j}" for j in range(1, 7)])
        tl.ft(0.5 + 0.1 * k, [0.0, 0.0, -9.81 * k], [0.01, 0.0, 0.0], collision=False)
    tl.gripper(0.9, 0.085 - 0.01 * i % 0.08, command=0.0)
    tl.plan(0.6, "ok", path=np.zeros((2, 6)), planning_s=0.2)
    tl.frames(0.7, {"link1": obj, "object": obj, "object_estimated": est, "grasp": est @ grasp})
    tl.pose(0.7, "object_true", obj)
    tl.text(0.8, f"trial {i}")
    record = TrialRecord(
        outcome=OUTCOMES[i % 4], reason=f"reason_{i % 4}", seed=7 + i, worker=i % 2,
        worker_trial=i // 2, grasp_in_object=grasp, grasp_in_world=est @ grasp,
        object_to_world_true=obj, object_to_world_estimated=est if i % 5 else None,
        density_value=float(i) / 3, wall_s=0.01 * i, path=("estimate_pose", "sample_grasp"),
        perception={"i": i},
    )  # fmt: skip
    return tl, record


def write_log(path, n, start=0, **kw):
    rng = np.random.default_rng(0)
    with RunLog(path, HEADER, fsync_every_s=None, **kw) as log:
        records = [log.write_trial(*make_trial(i, rng)) for i in range(start, start + n)]
    return records


def test_written_and_read_back_equal(tmp_path):
    path = tmp_path / "trials.mcap"
    rng = np.random.default_rng(0)
    written, logs = [], []
    with RunLog(path, HEADER, fsync_every_s=None) as log:
        for i in range(6):
            tl, rec = make_trial(i, rng)
            logs.append((tl, rec))
            written.append(log.write_trial(tl, rec))
        assert log.next_trial == 6 and log.completed == frozenset(range(6))
    got = read_trials(path)
    assert got == written
    # The stored record keeps every field given, numbered by the log, timed by its messages.
    for i, ((tl, rec), stored) in enumerate(zip(logs, got, strict=True)):
        assert stored.trial == i and stored.perception == rec.perception
        assert stored.seed == rec.seed and stored.path == rec.path
        np.testing.assert_array_equal(stored.grasp_in_object.quaternion, rec.grasp_in_object[1])
        assert stored.sim_s == pytest.approx(tl.duration)
    trial_msgs = [m.data for m in read_messages(path, [TRIAL_TOPIC])]
    assert trial_msgs[1]["grasp_in_object"]["quaternion"] == list(logs[1][1].grasp_in_object[1])
    assert "candidate_rank" not in trial_msgs[0]  # an event that did not happen is not stored
    hdr = read_header(path)
    assert {k: hdr[k] for k in HEADER} == HEADER
    assert hdr["graspexp_version"] and hdr["format"] == "graspexp.log/1"
    info = scan(path)
    assert info.finished and info.damage is None

    msgs = list(read_messages(path))
    by_topic: dict[str, list] = {}
    for m in msgs:
        by_topic.setdefault(m.topic, []).append(m)
    assert len(by_topic[TRIAL_TOPIC]) == 6
    assert len(by_topic[STATE_TOPIC]) == 12 and len(by_topic[JOINTS_TOPIC]) == 18
    assert by_topic[FT_TOPIC][2].data["force"] == [0.0, 0.0, -9.81 * 2]
    assert by_topic[GRIPPER_TOPIC][0].schema == "graspexp.Gripper"
    assert by_topic[PLAN_TOPIC][0].data["status"] == "ok"
    assert by_topic["/graspexp/log"][3].data["message"] == "trial 3"
    # Times: trial-local simulated seconds shifted by the run clock; trials do not overlap.
    starts = [r.t_start_s for r in got]
    for r, nxt in zip(got, starts[1:], strict=False):
        assert nxt > r.t_start_s + r.sim_s
    st_ = by_topic[STATE_TOPIC]
    assert st_[3].log_time == round((starts[1] + 0.5) * 1e9)
    assert all(m.publish_time > 1_600_000_000 * 10**9 for m in msgs)  # wall clock, UNIX ns
    # Foxglove transforms carry {x, y, z, w}; converting back gives the same rotation.
    tf = by_topic[TF_TOPIC][4].data["transforms"]
    frames = {t["child_frame_id"]: t for t in tf}
    obj_true = logs[4][1].object_to_world_true
    back = pose_from_foxglove(frames["object"])
    assert np.allclose(back.position, obj_true.position)
    assert quat_angle(back.quaternion, obj_true.quaternion) < 1e-9
    assert frames["object"]["timestamp"] == {
        "sec": int(by_topic[TF_TOPIC][4].log_time // 10**9),
        "nsec": int(by_topic[TF_TOPIC][4].log_time % 10**9),
    }
    # Topics filter.
    assert [m.topic for m in read_messages(path, [TRIAL_TOPIC])] == [TRIAL_TOPIC] * 6


def test_standard_mcap_reader_sees_schemas(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "trials.mcap"
    write_log(path, 2)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        names = {s.name: s for s in summary.schemas.values()}
        assert names["graspexp.Trial"].encoding == "jsonschema"
        schema = json.loads(names["foxglove.FrameTransforms"].data)
        assert set(schema["properties"]["transforms"]["items"]["properties"]) >= {
            "parent_frame_id",
            "child_frame_id",
            "translation",
            "rotation",
        }
        assert all(c.message_encoding == "json" for c in summary.channels.values())
        n = sum(1 for _ in reader.iter_messages(topics=[TRIAL_TOPIC]))
        assert n == 2


def test_frame_arrays_writes_what_frames_writes():
    rng = np.random.default_rng(4)
    names = ["link1", "link2", "gripper"]
    pos, quat = rng.normal(size=(3, 3)), random_quaternions(3, rng)
    a, b = TrialLog(0), TrialLog(0)
    a.frames(0.5, {n: Pose(p, q) for n, p, q in zip(names, pos, quat, strict=True)})
    b.frame_arrays(0.5, names, pos, quat)
    assert a.messages[0][0] == b.messages[0][0] == TF_TOPIC
    assert a.messages[0][3] == b.messages[0][3]
    with pytest.raises(ValueError, match="differ in length"):
        b.frame_arrays(0.5, names[:2], pos, quat)


def _motion(rng: np.random.Generator, k: int, n: int):
    t = np.sort(rng.uniform(0.0, 3.0, size=k))
    q, ft, res = rng.normal(size=(k, 6)), rng.normal(size=(k, 6)), rng.normal(size=(k, 6))
    gap = rng.uniform(0.0, 0.085, size=k)
    pos = rng.normal(size=(k, n, 3))
    quat = random_quaternions(k * n, rng).reshape(k, n, 4)
    return t, q, ft, res, gap, pos, quat


def test_samples_gives_the_messages_of_the_per_sample_calls(tmp_path):
    rng = np.random.default_rng(5)
    names = ["link1", "link2", "gripper", "finger_left"]
    t, q, ft, res, gap, pos, quat = _motion(rng, 7, len(names))
    a, b = TrialLog(3), TrialLog(3)
    for i in range(len(t)):
        a.joints(t[i], q[i])
        a.ft(t[i], ft[i, :3], ft[i, 3:], residual_force=res[i, :3], residual_torque=res[i, 3:])
        a.gripper(t[i], float(gap[i]))
        a.frame_arrays(t[i], names, pos[i], quat[i])
    b.samples(t, q, ft, res, gap, names, pos, quat)
    assert len(a.messages) == len(b.messages) == 4 * len(t)
    for x, y in zip(a.messages, b.messages, strict=True):
        assert (x[0], x[1]) == (y[0], y[1])
        assert json.loads(json.dumps(to_json_value(x[3]))) == json.loads(json.dumps(y[3]))
    # written, both read back the same (the wall clock aside)
    paths = []
    for name, tl in (("a", a), ("b", b)):
        with RunLog(tmp_path / f"{name}.mcap", HEADER, fsync_every_s=None) as log:
            log.write_trial(tl, replace(make_trial(3, np.random.default_rng(0))[1], wall_s=0.1))
        paths.append(tmp_path / f"{name}.mcap")
    ma, mb = (list(read_messages(p)) for p in paths)
    assert [(m.topic, m.log_time, m.data) for m in ma] == [
        (m.topic, m.log_time, m.data) for m in mb
    ]


def test_samples_refuses_bad_shapes_and_times():
    rng = np.random.default_rng(6)
    names = ["link1", "link2"]
    good = _motion(rng, 4, len(names))
    tl = TrialLog(0)
    cuts = [(1, good[1][:3]), (2, good[2][:, :5]), (4, good[4][:, None]), (5, good[5][:, :1])]
    for i, bad in cuts:
        args = list(good)
        args[i] = bad
        with pytest.raises(ValueError, match="samples: expected"):
            tl.samples(*args[:5], names, *args[5:])
    with pytest.raises(ValueError, match="samples: expected"):
        tl.samples(*good[:5], names[:1], *good[5:])
    for t_bad in (-0.1, np.nan):
        t = good[0].copy()
        t[2] = t_bad
        with pytest.raises(ValueError, match="must be a finite number"):
            tl.samples(t, *good[1:5], names, *good[5:])
    assert tl.messages == []
    tl.samples(*(a[:0] for a in good[:5]), names, *(a[:0] for a in good[5:]))
    assert tl.messages == []


def test_fsync_interval_is_checked(tmp_path):
    with pytest.raises(ValueError, match="fsync_every_s"):
        RunLog(tmp_path / "a.mcap", HEADER, fsync_every_s=-1.0)


def test_duplicates_are_refused(tmp_path):
    rng = np.random.default_rng(1)
    with RunLog(tmp_path / "a.mcap", HEADER, fsync_every_s=None) as log:
        tl, rec = make_trial(0, rng)
        log.write_trial(tl, rec)
        with pytest.raises(LogError, match="trial 0 is already logged"):
            log.write_trial(tl, rec)
    assert len(read_trials(tmp_path / "a.mcap")) == 1
    with pytest.raises(LogError, match="log exists"):
        RunLog(tmp_path / "a.mcap", HEADER)


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    sys.path.insert(0, sys.argv[2])
    from test_log import HEADER, make_trial
    from graspexp.log import RunLog
    rng = np.random.default_rng(0)
    pause = float(sys.argv[3])
    log = RunLog(sys.argv[1], HEADER, fsync_every_s=None, chunk_size=2048)
    i = 0
    while True:
        tl, rec = make_trial(i, rng)
        time.sleep(pause)  # the trial in flight
        log.write_trial(tl, rec)
        print(i, flush=True)
        i += 1
    """
)


def run_and_kill(path, n_done: int, pause: float) -> list[int]:
    """Start a writer, SIGKILL it after it reported n_done trials; the indices it reported."""
    here = os.path.dirname(__file__)
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), here, str(pause)],
        stdout=subprocess.PIPE,
        text=True,
    )
    reported = []
    try:
        while len(reported) < n_done:
            line = proc.stdout.readline()
            assert line, "writer died"
            reported.append(int(line))
    finally:
        proc.send_signal(signal.SIGKILL)
        # Read through the text wrapper: lines it already buffered would be skipped by
        # communicate(timeout=...), which reads the pipe's file descriptor directly.
        rest = proc.stdout.read()
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return reported + [int(x) for x in rest.split()]


@pytest.mark.parametrize("pause", [0.05, 0.0])
def test_sigkill_loses_at_most_the_trial_in_flight(tmp_path, pause):
    path = tmp_path / "trials.mcap"
    reported = run_and_kill(path, 4, pause)
    got = read_trials(path)
    assert [r.trial for r in got] == list(range(len(got)))
    assert len(reported) <= len(got) <= len(reported) + 1
    info = scan(path)
    assert not info.finished and info.header["seed"] == HEADER["seed"]
    # Resume continues the numbering, to a quota, with no trial lost or doubled.
    rng = np.random.default_rng(5)
    with RunLog(path, HEADER, resume=True, fsync_every_s=None) as log:
        assert log.recovered == len(got) and log.next_trial == len(got)
        assert log.trials == got
        for i in range(log.next_trial, 12):
            log.write_trial(*make_trial(i, rng))
    final = read_trials(path)
    assert [r.trial for r in final] == list(range(12))
    assert final[: len(got)] == got
    info = scan(path)
    assert info.finished and len(info.resumes) == 1
    assert info.resumes[0]["recovered_trials"] == len(got)
    assert not (tmp_path / "trials.mcap.tmp").exists()


def test_resume_twice_and_header_mismatch(tmp_path):
    path = tmp_path / "trials.mcap"
    first = write_log(path, 3)
    with pytest.raises(LogError, match="cannot resume: seed is 7 in the log, 8 now"):
        RunLog(path, {**HEADER, "seed": 8}, resume=True)
    rng = np.random.default_rng(2)
    with RunLog(path, HEADER, resume=True, fsync_every_s=None) as log:
        clock = log.clock_s
        assert clock > first[-1].t_start_s + first[-1].sim_s
        rec = log.write_trial(*make_trial(3, rng))
        assert rec.t_start_s == pytest.approx(clock)
        with pytest.raises(LogError, match="already logged"):
            log.write_trial(*make_trial(1, rng))
    with RunLog(path, HEADER, resume=True, fsync_every_s=None) as log:
        assert log.recovered == 4
        # Out-of-order indices (parallel workers) are fine; holes stay holes.
        log.write_trial(*make_trial(6, rng))
        log.write_trial(*make_trial(5, rng))
        assert log.next_trial == 7
    got = read_trials(path)
    assert [r.trial for r in got] == [0, 1, 2, 3, 5, 6]
    assert got[:3] == first
    assert len(scan(path).resumes) == 2
    # A resume of a missing file starts a fresh log.
    with RunLog(tmp_path / "new.mcap", HEADER, resume=True, fsync_every_s=None) as log:
        assert log.recovered == 0 and log.next_trial == 0


def test_resume_drops_the_partial_trial(tmp_path):
    """Messages written after the last record (a trial cut short) are not kept by resume."""
    path = tmp_path / "trials.mcap"
    write_log(path, 3, chunk_size=256)  # trials span several chunks
    data = path.read_bytes()
    full = scan(path)
    cut_path = tmp_path / "cut.mcap"

    def cut_scan(n):
        cut_path.write_bytes(data[:n])
        return scan(cut_path)

    lo, hi = 0, len(data)  # the longest cut with 2 complete trials: bisect on the count
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if len(cut_scan(mid).trials) < 3 else (lo, mid)
    s = cut_scan(lo)
    assert len(s.trials) == 2 and s.messages > s.last_trial_message + 1
    assert full.messages > s.messages
    with RunLog(cut_path, HEADER, resume=True, fsync_every_s=None) as log:
        assert log.next_trial == 2
    s2 = scan(cut_path)
    assert s2.messages == s.last_trial_message + 1  # the orphans are gone
    assert [r.trial for r in s2.trials] == [0, 1]


def test_truncation_at_any_offset_recovers_a_prefix(tmp_path):
    path = tmp_path / "trials.mcap"
    written = write_log(path, 8, chunk_size=1024)
    data = path.read_bytes()
    rng = np.random.default_rng(3)
    offsets = sorted({*rng.integers(0, len(data), 150).tolist(), *range(0, 40), len(data)})
    counts = []
    cut = tmp_path / "cut.mcap"
    for n in offsets:
        cut.write_bytes(data[:n])
        got = read_trials(cut)
        assert got == written[: len(got)], n
        counts.append(len(got))
    assert counts == sorted(counts)  # more bytes never lose a trial
    assert counts[-1] == 8
    # Resume of a cut file keeps exactly the recovered trials.
    for n in offsets[::25]:
        cut.write_bytes(data[:n])
        before = read_trials(cut)
        with RunLog(cut, HEADER, resume=True, fsync_every_s=None) as log:
            assert log.trials == before
        assert read_trials(cut) == before


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.data())
def test_corrupted_bytes_never_crash_the_reader(tmp_path, data):
    path = tmp_path / "trials.mcap"
    if not path.exists():
        write_log(path, 4, chunk_size=1024)
    raw = bytearray(path.read_bytes())
    for _ in range(data.draw(st.integers(1, 5))):
        pos = data.draw(st.integers(0, len(raw) - 1))
        raw[pos] = data.draw(st.integers(0, 255))
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    try:
        got = read_trials(bad)
        list(read_messages(bad))
    except LogError as exc:
        assert str(bad) in str(exc) and "\n" not in str(exc)
    else:
        assert all(isinstance(r, TrialRecord) for r in got)


def test_foreign_and_missing_files(tmp_path):
    with pytest.raises(LogError, match="not found"):
        read_trials(tmp_path / "none.mcap")
    foreign = tmp_path / "foreign.mcap"
    foreign.write_text("trial,outcome\n0,s\n")
    with pytest.raises(LogError, match=r"foreign\.mcap: not an MCAP file"):
        read_trials(foreign)
    with pytest.raises(LogError, match="not an MCAP file"):
        RunLog(foreign, HEADER, resume=True)
    assert foreign.read_text().startswith("trial")  # untouched
    # A valid MCAP file from another program.
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with other.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="x")
        w.finish()
    with pytest.raises(LogError, match="not a graspexp log"):
        read_trials(other)
    # An empty file (killed before the header) holds no trials.
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert read_trials(empty) == []
