"""The experiment loop with a stand-in robot: quotas, seeds, workers, kill and resume."""

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import fake_runner
import numpy as np
import pytest

from graspexp import experiment, ray_workers
from graspexp.errors import ConfigError, GraspexpError, WorkerError
from graspexp.experiment import RunSpec
from graspexp.log import read_header, read_trials
from graspexp.records import TrialRecord
from graspexp.se3 import Pose
from graspexp.workers import trial_seed

HERE = Path(__file__).parent


def spec(tmp_path, **kw):
    args = dict(object="pan", mode="initial", run_dir=tmp_path / "run", density_path=None, seed=7,
                workers=1, max_trials=500, successes=6, runner=fake_runner.make)  # fmt: skip
    args.update(kw)
    return RunSpec(**args)


def test_run_meets_quota_and_summary_matches_log(tmp_path):
    s = spec(tmp_path)
    summary = experiment.run(s, progress=False)
    records = read_trials(s.log_path)
    assert [r.trial for r in records] == list(range(len(records)))
    assert summary["s"] == 6 == sum(r.outcome == "s" for r in records)
    assert records[-1].outcome == "s"  # the run stops at the quota's last success
    for key in ("e_r", "e_p", "ignored"):
        assert summary[key] == sum(r.outcome == key for r in records)
    assert summary["trials"] == len(records) == summary["trials_this_session"]
    assert summary["quota_met"] is True
    assert [r.seed for r in records] == [trial_seed(7, 0, k) for k in range(len(records))]
    assert json.loads(s.summary_path.read_text()) == summary
    assert summary["timing"]["physics_s"] == pytest.approx(0.01 * len(records))


def test_trial_quota_counts_only_counted_trials(tmp_path):
    s = spec(tmp_path, mode="best_achievable", successes=None, trials=9)
    summary = experiment.run(s, progress=False)
    assert summary["s"] + summary["e_r"] + summary["e_p"] == 9


def test_workers_are_reproducible(tmp_path):
    def outcomes(run_dir):
        s = spec(tmp_path, run_dir=run_dir, workers=2, successes=8)
        experiment.run(s, progress=False)
        recs = read_trials(s.log_path)
        return sorted((r.worker, r.worker_trial, r.seed, r.outcome) for r in recs)

    a = outcomes(tmp_path / "a")
    assert a == outcomes(tmp_path / "b")
    per_worker = Counter(w for w, _, _, o in a if o == "s")
    assert per_worker == {0: 4, 1: 4}


def test_the_empirical_grasps_do_not_depend_on_which_worker_finished_first():
    def rec(w, k, outcome):
        g = Pose(np.array([w, k, 0.0]), np.array([1.0, 0, 0, 0]))
        return TrialRecord(outcome, "r", worker=w, worker_trial=k, grasp_in_object=g)

    chain0 = [rec(0, 0, "s"), rec(0, 1, "e_r"), rec(0, 2, "s")]
    chain1 = [rec(1, 0, "s"), rec(1, 1, "s")]
    one = experiment.successful_grasps([chain1[0], chain0[0], chain0[1], chain1[1], chain0[2]])
    other = experiment.successful_grasps([*chain0, *chain1])
    assert [tuple(g.position) for g in one] == [tuple(g.position) for g in other]
    assert [tuple(g.position[:2]) for g in one] == [(0, 0), (0, 2), (1, 0), (1, 1)]


def test_a_worker_that_dies_is_noticed_and_the_run_resumes(tmp_path, monkeypatch):
    """Worker 1's process exits at its 5th trial without a word: the run stops within
    seconds with one line saying so, and --resume finishes it, no trial lost or doubled."""
    monkeypatch.setenv("FAKE_RUNNER_DIE", "1:4")
    s = spec(tmp_path, workers=2, successes=20)
    t0 = time.monotonic()
    with pytest.raises(WorkerError, match=r"worker 1 died \(exit code 3\).*--resume") as info:
        experiment.run(s, progress=False)
    assert time.monotonic() - t0 < 60 and "\n" not in str(info.value)
    before = read_trials(s.log_path)
    assert sum(r.worker == 1 for r in before) == 4
    monkeypatch.delenv("FAKE_RUNNER_DIE")
    summary = experiment.run(s, resume=True, progress=False)
    after = read_trials(s.log_path)
    assert after[: len(before)] == before and summary["s"] == 20
    keys = [(r.worker, r.worker_trial) for r in after]
    assert len(keys) == len(set(keys))
    assert all(r.seed == trial_seed(7, r.worker, r.worker_trial) for r in after)


def test_existing_log_needs_resume_and_bad_quotas_are_refused(tmp_path):
    s = spec(tmp_path)
    experiment.run(s, progress=False)
    with pytest.raises(GraspexpError, match="--resume"):
        experiment.run(s, progress=False)
    with pytest.raises(ConfigError, match="impossible quota"):
        spec(tmp_path, successes=50, max_trials=10)
    with pytest.raises(ConfigError, match="exactly one quota"):
        spec(tmp_path, trials=3)
    with pytest.raises(ConfigError, match="mode"):
        spec(tmp_path, mode="explore")


def test_killed_run_resumes_without_loss_or_double_counting(tmp_path):
    run_dir = tmp_path / "run"
    code = (
        "from pathlib import Path; from graspexp import experiment; import fake_runner; "
        "experiment.run(experiment.RunSpec(object='pan', mode='initial', "
        f"run_dir=Path({str(run_dir)!r}), density_path=None, seed=3, workers=2, "
        "max_trials=600, successes=60, "
        "runner=fake_runner.make), progress=False)"
    )
    env = {**os.environ, "PYTHONPATH": f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "FAKE_RUNNER_DELAY": "0.03"}  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True)
    log = run_dir / "trials.mcap"
    deadline = time.time() + 60
    while time.time() < deadline:
        if log.exists() and len(read_trials(log)) >= 10:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the main process and its workers, like kill -9
    proc.wait()
    before = read_trials(log)
    assert 10 <= len(before) and sum(r.outcome == "s" for r in before) < 60

    s = RunSpec(object="pan", mode="initial", run_dir=run_dir, density_path=None, seed=3,
                workers=2, max_trials=600, successes=60, runner=fake_runner.make)  # fmt: skip
    summary = experiment.run(s, resume=True, progress=False)
    after = read_trials(log)
    assert after[: len(before)] == before
    assert [r.trial for r in after] == list(range(len(after)))
    keys = [(r.worker, r.worker_trial) for r in after]
    assert len(set(keys)) == len(keys)
    for w in (0, 1):
        ks = sorted(k for ww, k in keys if ww == w)
        assert ks == list(range(len(ks)))
    assert summary["s"] == 60 and summary["trials"] == len(after)
    assert all(r.seed == trial_seed(3, r.worker, r.worker_trial) for r in after)


def test_symmetric_images_of_grasps():
    import numpy as np

    from graspexp.se3 import Pose, axis_angle_to_quat

    half_turn_y = axis_angle_to_quat([0, 1, 0], np.pi)
    identity = np.array([1.0, 0, 0, 0])
    g = Pose(np.array([0.01, 0.05, 0.02]), axis_angle_to_quat([1, 0, 0], 0.3))
    p, q = experiment.symmetric_images(
        g.position[None], g.quaternion[None], (identity, half_turn_y)
    )
    assert p.shape == (2, 3) and q.shape == (2, 4)
    np.testing.assert_allclose(p[0], g.position)
    np.testing.assert_allclose(p[1], [-0.01, 0.05, -0.02], atol=1e-12)
    # The image is the same world grasp seen from the symmetric frame: F g == (F S) g'.
    frame = Pose(np.array([0.4, 0.1, 0.0]), axis_angle_to_quat([0, 0, 1], 0.7))
    twin = frame @ Pose(np.zeros(3), half_turn_y)
    a, b = frame @ g, twin @ Pose(p[1], q[1])
    np.testing.assert_allclose(a.position, b.position, atol=1e-12)
    assert abs(abs(np.dot(a.quaternion, b.quaternion)) - 1) < 1e-12


def test_the_local_backend_needs_no_ray_and_ray_missing_is_one_line(monkeypatch):
    code = ("import sys; from graspexp import cli, experiment, reproduce; "
            "experiment.make_backend('local'); experiment.make_backend('ray'); "
            "assert 'ray' not in sys.modules, 'ray imported'")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(
        GraspexpError, match=r"^--backend ray needs Ray: pip install graspexp\[ray\]$"
    ):
        ray_workers.import_ray()
    with pytest.raises(ConfigError, match="--backend 'slurm'"):
        experiment.make_backend("slurm")
    with pytest.raises(ConfigError, match="--address goes with --backend ray"):
        experiment.make_backend("local", "auto")


# --------------------------------------------------------------------------- learn --initial


def _teacher_density(path, shift=0.0, seed=0, bandwidth=0.02):
    """A density of 30 grasps around (shift, 0, 0.05) m, wider than the paper's kernels."""
    from graspexp.density import GraspDensity
    from graspexp.se3 import random_quaternions

    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    p = rng.normal([shift, 0.0, 0.05], 0.01, (30, 3))
    d = GraspDensity(p, random_quaternions(30, rng), position_bandwidth=bandwidth,
                     orientation_bandwidth=np.radians(10))  # fmt: skip
    d.save(path)
    return d


def _learn(out, **kw):
    from tests.test_reproduce import make_fake  # grasps drawn from the run's density

    args = dict(out=out, seed=3, workers=1, successes=4, progress=False, runner=make_fake)
    return experiment.learn("pan", **{**args, **kw})


def test_learn_from_a_given_density_explores_it_and_weighs_by_it(tmp_path):
    from graspexp.density import GraspDensity

    given = _teacher_density(tmp_path / "teacher.npz", shift=0.3)
    summary = _learn(tmp_path / "out", initial=tmp_path / "teacher.npz")
    copy = experiment.density_path(tmp_path / "out", "initial")
    assert copy.read_bytes() == (tmp_path / "teacher.npz").read_bytes()
    records = read_trials(summary["log_path"])
    grasps = np.array([r.grasp_in_object.position for r in records])
    assert np.all(np.abs(grasps[:, 0] - 0.3) < 0.15)  # drawn from the teacher's, far from 0
    header = read_header(summary["log_path"])
    assert header["initial_density"]["file"] == str(tmp_path / "teacher.npz")
    assert summary["initial_density"] == header["initial_density"]
    # eq. 15 with h the given density, the config's (paper's) bandwidths, not the file's
    empirical = GraspDensity.load(summary["density_path"])
    ok = [r.grasp_in_object for r in sorted(records, key=lambda r: r.worker_trial)
          if r.outcome == "s"]  # fmt: skip
    p, q = np.array([g.position for g in ok]), np.array([g.quaternion for g in ok])
    expect = 1.0 / (given.evaluate(p, q) + given.peak_kernel_value / len(given))
    np.testing.assert_allclose(empirical.weights, expect / expect.sum(), rtol=1e-9)
    assert empirical.position_bandwidth == 0.010
    assert np.isclose(empirical.orientation_bandwidth, np.radians(5))


def test_resume_keeps_the_initial_density_the_run_started_from(tmp_path):
    _teacher_density(tmp_path / "a.npz", shift=0.3)
    _teacher_density(tmp_path / "b.npz", shift=-0.3, seed=1)
    out = tmp_path / "out"
    _learn(out, initial=tmp_path / "a.npz")
    log = out / "initial" / experiment.LOG_NAME
    before = log.read_bytes()
    with pytest.raises(GraspexpError, match=r"cannot resume with --initial .*b\.npz.*a\.npz"):
        _learn(out, initial=tmp_path / "b.npz", resume=True)
    assert log.read_bytes() == before  # refused before anything is written
    assert experiment.density_path(out, "initial").read_bytes() == (tmp_path / "a.npz").read_bytes()
    assert _learn(out, initial=tmp_path / "a.npz", resume=True)["s"] == 4
    assert _learn(out, resume=True)["s"] == 4  # without --initial: its copy, unchanged
    _teacher_density(experiment.density_path(out, "initial"), shift=-0.3, seed=1)
    with pytest.raises(GraspexpError, match="no longer that density"):
        _learn(out, resume=True)
    # a run from the vision density (here: one already in place) takes no --initial on resume
    vision = tmp_path / "vision"
    _teacher_density(experiment.density_path(vision, "initial"), shift=0.0)
    _learn(vision)
    assert "initial_density" not in read_header(vision / "initial" / "trials.mcap")
    with pytest.raises(GraspexpError, match="started from the vision initial density"):
        _learn(vision, initial=tmp_path / "a.npz", resume=True)


def test_learn_with_a_bad_initial_file_is_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"junk")
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "graspexp.cli", "learn", "pan", "--out", str(out),
         "--initial", str(bad)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {bad}: damaged"), r.stderr
    assert not out.exists()
