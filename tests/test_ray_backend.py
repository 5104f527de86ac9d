"""The Ray backend on a real local Ray instance (no mock): the local backend's trials, message
for message, and an actor killed mid-run (SIGKILL) loses at most the trial in flight."""

import json
import os
import shutil
import time
from pathlib import Path

import fake_runner
import numpy as np
import pytest
import ray

from graspexp import experiment, ray_workers
from graspexp.density import GraspDensity
from graspexp.errors import GraspexpError, WorkerError
from graspexp.experiment import RunSpec
from graspexp.log import read_trials
from graspexp.log.compare import diff_logs
from graspexp.workers import trial_seed

HERE = Path(__file__).parent


@pytest.fixture(scope="module")
def cluster():
    """A local Ray instance of two CPUs for the module; its workers import fake_runner."""
    old = os.environ.get("PYTHONPATH")
    # fake_runner, and tests.test_reproduce's stand-in robot for the sweep
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), str(HERE.parent), old) if p)
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 object_store_memory=ray_workers.OBJECT_STORE_BYTES)  # fmt: skip
    finally:
        if old is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = old
    yield
    ray.shutdown()


def spec(run_dir, **kw):
    args = dict(object="pan", mode="initial", run_dir=run_dir, density_path=None, seed=11,
                workers=2, max_trials=500, successes=10, runner=fake_runner.make)  # fmt: skip
    args.update(kw)
    return RunSpec(**args)


def assert_same_trials(a: Path, b: Path) -> None:
    """The two logs hold the same trials (by worker and worker_trial), message for message,
    each numbered in its log's order of arrival, none twice."""
    n, diffs = diff_logs(a, b)
    assert diffs == [] and n == len(read_trials(a)) == len(read_trials(b))
    for log in (a, b):
        records = read_trials(log)
        assert [r.trial for r in records] == list(range(len(records)))
        keys = [(r.worker, r.worker_trial) for r in records]
        assert len(set(keys)) == len(keys)
        for w in {k[0] for k in keys}:
            ks = sorted(k for ww, k in keys if ww == w)
            assert ks == list(range(len(ks)))


def test_ray_gives_the_local_backends_trials(cluster, tmp_path):
    local = spec(tmp_path / "local")
    remote = spec(tmp_path / "ray")
    a = experiment.run(local, progress=False)
    b = experiment.run(remote, progress=False, backend=ray_workers.RayBackend())
    assert_same_trials(local.log_path, remote.log_path)
    assert b["backend"] == "ray" and a["backend"] == "local"
    for key in ("s", "e_r", "e_p", "ignored", "trials", "r_rp", "r_r", "sim_s"):
        assert a[key] == b[key]
    assert b["s"] == 10 and {r.worker for r in read_trials(remote.log_path)} == {0, 1}


def test_a_killed_actor_is_restarted_and_no_trial_is_lost_or_doubled(cluster, tmp_path):
    """Worker 1's actor is killed (SIGKILL) in its 4th trial: a fresh actor runs that trial
    again and the chain goes on, so the log is the one the local backend writes."""
    marker = tmp_path / "killed"
    local = spec(tmp_path / "local", successes=12)
    remote = spec(tmp_path / "ray", successes=12, runner=fake_runner.Killer(1, 3, marker))
    experiment.run(local, progress=False)
    summary = experiment.run(remote, progress=False, backend=ray_workers.RayBackend())
    assert int(marker.read_text()) != os.getpid()  # an actor's process died, not the driver
    assert summary["s"] == 12
    assert_same_trials(local.log_path, remote.log_path)
    records = read_trials(remote.log_path)
    assert all(r.seed == trial_seed(11, r.worker, r.worker_trial) for r in records)


def test_an_actor_that_keeps_dying_stops_the_run_resumable(cluster, tmp_path, monkeypatch):
    """Past MAX_RESTARTS deaths of one chain the run stops with one line; the log holds the
    trials that finished and --resume (here on the local backend) completes it."""
    monkeypatch.setattr(ray_workers, "MAX_RESTARTS", 1)
    dying = spec(tmp_path / "run", successes=12, runner=fake_runner.Dier(1, 2))
    with pytest.raises(WorkerError, match=r"worker 1's Ray actor died 2 times.*--resume") as info:
        experiment.run(dying, progress=False, backend=ray_workers.RayBackend())
    assert "\n" not in str(info.value)
    before = read_trials(dying.log_path)
    assert sum(r.worker == 1 for r in before) == 4  # two actors, two trials each
    summary = experiment.run(spec(tmp_path / "run", successes=12), resume=True, progress=False)
    after = read_trials(dying.log_path)
    assert after[: len(before)] == before and summary["s"] == 12
    local = spec(tmp_path / "local", successes=12)
    experiment.run(local, progress=False)
    assert_same_trials(local.log_path, dying.log_path)


def test_a_user_error_in_an_actor_is_one_line(cluster, tmp_path):
    s = spec(tmp_path / "run", runner=fake_runner.Refuser())
    with pytest.raises(GraspexpError, match=r"^worker \d: ConfigError: no such thing$"):
        experiment.run(s, progress=False, backend=ray_workers.RayBackend())


def test_a_simulated_learn_run_is_the_same_on_both_backends(cluster, tmp_path):
    """The real robot: `learn pan --successes 2 --workers 2` on each backend (the initial
    density built once), the same trials message for message and the same empirical density."""
    kw = dict(successes=2, workers=2, seed=2, overrides=["learn.max_trials=200"], progress=False)
    a = experiment.learn("pan", out=tmp_path / "local", **kw)
    initial = experiment.density_path(tmp_path / "ray", "initial")
    initial.parent.mkdir(parents=True)
    shutil.copy(experiment.density_path(tmp_path / "local", "initial"), initial)
    b = experiment.learn("pan", out=tmp_path / "ray", backend=ray_workers.RayBackend(), **kw)
    assert_same_trials(Path(a["log_path"]), Path(b["log_path"]))
    assert a["s"] == b["s"] == 2
    one, other = (GraspDensity.load(s["density_path"]) for s in (a, b))
    for field in ("positions", "quaternions", "weights"):
        np.testing.assert_array_equal(getattr(one, field), getattr(other, field))


def test_a_sweep_runs_every_seed_on_the_cluster(cluster, tmp_path):
    """`reproduce --seeds` on Ray: every seed's rows through the cluster's actors, and the
    same logs as the local backend's."""
    from graspexp import sweep
    from tests.test_reproduce import _initial, _quick_config, make_fake

    cfg = _quick_config(tmp_path)
    logs = {}
    for backend in ("local", "ray"):
        out = tmp_path / backend
        for s in (1, 2):
            _initial(experiment.density_path(out / f"seed_{s}" / "pan", "initial"))
        address = "auto" if backend == "ray" else None
        sweep.sweep(out, [1, 2], config=cfg, quick=True, progress=False, runner=make_fake,
                    workers=2, backend=backend, address=address)  # fmt: skip
        logs[backend] = out
    for s in (1, 2):
        for row in ("initial", "empirical", "best_achievable"):
            log = Path(f"seed_{s}") / "pan" / row / "trials.mcap"
            assert_same_trials(logs["local"] / log, logs["ray"] / log)
    assert (logs["ray"] / "sweep.json").read_text() == (logs["local"] / "sweep.json").read_text()


def test_an_actor_runs_from_its_own_copies_of_the_runs_files(tmp_path):
    """The density and the discriminative row's success model lie on the driver's disk: an
    actor gets their bytes and reads its copies (the driver's files gone, the chain runs)."""
    from graspexp.discriminative import SuccessModel
    from graspexp.records import TrialRecord
    from graspexp.se3 import Pose
    from graspexp.workers import ChainState
    from tests.test_reproduce import _initial, make_fake

    density, model = tmp_path / "initial.npz", tmp_path / "model.npz"
    _initial(density)
    grasp = Pose(np.array([0.0, 0.1, 0.02]), np.array([0.0, 1.0, 0.0, 0.0]))
    SuccessModel.from_records([TrialRecord("s", "r", grasp_in_object=grasp)]).save(model)
    s = spec(tmp_path / "run", mode="discriminative", density_path=density,
             success_model_path=model, workers=1, successes=1, runner=make_fake)  # fmt: skip
    shipped = ray_workers.shipped_files(s)
    assert shipped == [("density_path", density), ("success_model_path", model)]
    actor = ray_workers.ChainActor(s, 0, ChainState(), tuple(n for n, _ in shipped),
                                   *(p.read_bytes() for _, p in shipped))  # fmt: skip
    got = actor.chain.spec
    for name, path in shipped:
        copy = getattr(got, name)
        assert copy != path and copy.read_bytes() == path.read_bytes()
        path.unlink()
    facts, _ = next(actor.run())
    assert facts.outcome in ("s", "e_r", "e_p", "ignored")
    actor.close()
    assert not got.density_path.exists() and not got.success_model_path.exists()


# --------------------------------------------------------------------------- runs as tasks

OBJECTS = ("pan", "basket")


def _reproduce(out, cfg, runner, backend, **kw):
    from graspexp.reproduce import reproduce
    from tests.test_reproduce import _initial

    for obj in OBJECTS:
        if not experiment.density_path(out / obj, "initial").is_file():
            _initial(experiment.density_path(out / obj, "initial"))
    return reproduce(out, config=cfg, quick=True, progress=False, runner=runner, workers=1,
                     backend=backend, **kw)  # fmt: skip


def _same_runs(a: Path, b: Path) -> None:
    for obj in OBJECTS:
        for row in ("initial", "empirical", "best_achievable", "discriminative"):
            assert_same_trials(a / obj / row / "trials.mcap", b / obj / row / "trials.mcap")
        one, other = (GraspDensity.load(experiment.density_path(d / obj, "empirical"))
                      for d in (a, b))  # fmt: skip
        np.testing.assert_array_equal(one.weights, other.weights)


def test_a_ray_reproduction_gives_every_run_the_local_trials(cluster, tmp_path):
    """Two objects' protocols, their runs as Ray tasks (several at once on two CPUs): each
    run's log holds the local backend's trials and its summary the same counts."""
    from tests.test_reproduce import _quick_config, make_fake

    cfg = _quick_config(tmp_path, OBJECTS)
    _reproduce(tmp_path / "local", cfg, make_fake, "local")
    lines = []
    report = _reproduce(tmp_path / "ray", cfg, make_fake, ray_workers.RayBackend(),
                        log=lines.append)  # fmt: skip
    assert report.is_file()
    _same_runs(tmp_path / "local", tmp_path / "ray")
    for obj in OBJECTS:
        for row in ("initial", "empirical", "best_achievable"):
            a, b = (json.loads((d / obj / row / "summary.json").read_text())
                    for d in (tmp_path / "local", tmp_path / "ray"))  # fmt: skip
            assert {k: a[k] for k in ("s", "e_r", "e_p", "ignored", "trials")} == {
                k: b[k] for k in ("s", "e_r", "e_p", "ignored", "trials")}  # fmt: skip
            assert b["backend"] == "ray"
    assert any(line.startswith("basket best_achievable done: s=") for line in lines)
    assert lines[-2].endswith("[10 of 10 steps ended, 0 running, 0 waiting]")


def test_independent_runs_are_in_flight_at_once(cluster, tmp_path):
    """The pan's empirical and best-achievable runs each wait, at their first trial, for the
    other's to have begun: on Ray they are tasks in flight together; the local backend, one
    run after another, cannot meet the rendezvous."""
    from tests.test_reproduce import _quick_config

    cfg = _quick_config(tmp_path, ("pan",))
    modes = ("empirical", "best_achievable")
    (tmp_path / "meet_local").mkdir()
    local = fake_runner.Rendezvous(tmp_path / "meet_local", modes, 1.0)
    with pytest.raises(RuntimeError, match="rendezvous: empirical waited"):
        _reproduce(tmp_path / "local", cfg, local, "local", objects=["pan"])
    (tmp_path / "meet_ray").mkdir()
    met = fake_runner.Rendezvous(tmp_path / "meet_ray", modes, 60.0)
    _reproduce(tmp_path / "ray", cfg, met, ray_workers.RayBackend(), objects=["pan"])
    assert sorted(p.name for p in (tmp_path / "meet_ray").iterdir()) == [
        "best_achievable.0", "empirical.0"]  # fmt: skip


def test_a_failing_run_is_one_line_the_others_finish_and_resume_completes(cluster, tmp_path):
    """The basket's empirical run fails (its robot cannot be built): one line says so, every
    other run finishes (the basket's best-achievable and discriminative ones too: they do not
    need the empirical run), no report is written, and --resume runs what is left: the local
    backend's logs."""
    from graspexp.reproduce import reproduce
    from tests.test_reproduce import _quick_config, make_fake

    cfg = _quick_config(tmp_path, OBJECTS)
    out, lines = tmp_path / "ray", []
    with pytest.raises(GraspexpError, match=r"^1 of 10 steps failed \(basket empirical\).*--resume"
                       ) as info:  # fmt: skip
        _reproduce(out, cfg, fake_runner.FailIn("basket", "empirical"),
                   ray_workers.RayBackend(), log=lines.append)  # fmt: skip
    assert "\n" not in str(info.value)
    failed = [line for line in lines if "FAILED" in line]
    assert len(failed) == 1 and failed[0].startswith("basket empirical: FAILED after ")
    assert failed[0].endswith("RemoteError: worker 0: RuntimeError: robot on fire")
    assert not (out / "report.md").exists()
    assert not (out / "basket" / "empirical" / "summary.json").exists()
    for obj, row in (("pan", "initial"), ("pan", "empirical"), ("pan", "best_achievable"),
                     ("pan", "discriminative"), ("basket", "initial"),
                     ("basket", "best_achievable"), ("basket", "discriminative")):  # fmt: skip
        assert json.loads((out / obj / row / "summary.json").read_text())["quota_met"]
    finished = {p: p.read_bytes() for p in out.glob("pan/*/trials.mcap")}
    report = reproduce(out, config=cfg, quick=True, progress=False, runner=make_fake,
                       workers=1, resume=True, backend=ray_workers.RayBackend())  # fmt: skip
    assert report.is_file()
    assert {p: p.read_bytes() for p in finished} == finished  # finished runs are kept
    _reproduce(tmp_path / "local", cfg, make_fake, "local")
    _same_runs(tmp_path / "local", out)


def test_a_task_runs_elsewhere_and_a_user_error_stays_one(cluster):
    backend = ray_workers.RayBackend()
    assert backend.call(_pid) != os.getpid()
    with pytest.raises(GraspexpError, match=r"^mesh: no such file$"):
        backend.call(_refuse, "mesh: no such file")
    assert backend.parallel_runs(1) == 3 and backend.parallel_runs(2) == 2


def _pid():
    return os.getpid()


def _refuse(message):
    from graspexp.errors import MeshError

    raise MeshError(message)


def _pids_titled(title: str) -> list[int]:
    """The processes whose command line is `title` (Ray names a worker by its task's name)."""
    found = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and (d / "cmdline").read_bytes().split(b"\0")[0] == title.encode():
                found.append(int(d.name))
        except OSError:
            continue
    return found


def test_a_killed_run_task_is_started_again_from_the_log(cluster, tmp_path):
    """The run's own task is killed (SIGKILL) mid-run, its actors with it: the driver starts
    it again from the chains as it logged them, and the log is the local backend's."""
    import signal
    import threading

    slow = fake_runner.Slow(0.05)
    local = spec(tmp_path / "local", seed=4242, successes=30, runner=slow)
    remote = spec(tmp_path / "ray", seed=4242, successes=30, runner=slow)
    experiment.run(local, progress=False)
    done = {}
    t = threading.Thread(target=lambda: done.update(
        experiment.run(remote, progress=False, backend=ray_workers.RayBackend())))  # fmt: skip
    t.start()
    title, killed, t0 = "ray::graspexp run pan initial seed 4242", [], time.monotonic()
    while not killed and t.is_alive() and time.monotonic() - t0 < 120:
        pids = _pids_titled(title)
        if pids and remote.log_path.exists() and len(read_trials(remote.log_path)) >= 4:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])
        time.sleep(0.05)
    t.join(timeout=300)
    assert killed and done["s"] == 30
    assert_same_trials(local.log_path, remote.log_path)
