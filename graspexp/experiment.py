"""The experiment loops: learn, evaluate, best-achievable (paper §5.2).

A run is a set of trials of one object in one mode, logged to `<run dir>/trials.mcap` and
summarized in `<run dir>/summary.json`. The log is the record of truth: the summary is computed
from it, and `--resume` continues a killed run from it.

Workers. Trials are independent given the density, so `workers` simulated robots each run a
chain of trials (graspexp/workers.py: its seeds, its share of the quota), reproducible for a
given seed and worker count on either backend: `local` (processes on this machine) or `ray`
(Ray actors on a cluster; graspexp/ray_workers.py). The main process writes each finished trial
to the log, numbered in the order trials finish (each record also holds `worker`,
`worker_trial` and `seed`, so any trial can be rerun alone).

Resume. Each worker's chain continues after its last logged trial, with a new robot that starts
by dropping the object anew.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Protocol

import numpy as np

from graspexp import report
from graspexp.config import RunConfig, load_experiment
from graspexp.density import GraspDensity
from graspexp.discriminative import failures_key, learn_success_model
from graspexp.errors import ConfigError, GraspexpError
from graspexp.given_initial import given_initial
from graspexp.log import RunLog, TrialLog, scan
from graspexp.objects import load_object, object_config_path, object_identity
from graspexp.ray_workers import RayBackend
from graspexp.records import MODES, Timing, TrialRecord
from graspexp.run_progress import RunProgress, step_progress
from graspexp.scene import build_scene
from graspexp.se3 import Pose
from graspexp.symmetries import symmetric_images
from graspexp.trial import make_runner
from graspexp.vision.calibration_error import run_calibration_error
from graspexp.vision.perception import Perception
from graspexp.workers import ChainState, Emit, LocalBackend

LOG_NAME = "trials.mcap"
SUMMARY_NAME = "summary.json"
BACKENDS = ("local", "ray")


class Backend(Protocol):
    """Where a run's chains of trials run: `run_chains(spec, chains, emit)` runs every
    unfinished chain from its ChainState (updated or not) and calls `emit(trial_log, record)` in
    this process for each trial as it finishes; a chain that dies raises WorkerError, the log
    left resumable. `close()` frees what the backend holds (a Ray instance it started)."""

    name: str

    def run_chains(self, spec: RunSpec, chains: list[ChainState], emit: Emit) -> None: ...

    def close(self) -> None: ...


def make_backend(name: str = "local", address: str | None = None) -> Backend:
    """The backend `name`: local (this machine's processes) or ray (Ray actors on the cluster
    at `address`, "auto" for the one running here; none: a Ray instance started here)."""
    if name == "local":
        if address is not None:
            raise ConfigError("--address goes with --backend ray")
        return LocalBackend()
    if name == "ray":
        return RayBackend(address)
    raise ConfigError(f"--backend {name!r}: expected one of {', '.join(BACKENDS)}")


class TrialRunner(Protocol):
    """What a worker drives: one simulated robot that runs trials one after another.

    `run(trial_log, seed)` runs one trial with `numpy.random.default_rng(seed)`, logs its
    messages into `trial_log` and returns its records.TrialRecord (the experiment sets the
    identity fields: mode, seed, worker, worker_trial, and the wall time). The runner keeps the
    chain's state (the object's pose, where the next trial starts) between calls.
    """

    def run(self, trial_log: TrialLog, seed: int) -> TrialRecord: ...


@dataclass(frozen=True)
class RunSpec:
    """Everything a run (and each of its worker processes) needs; picklable.

    quota: `successes` successes, or (best-achievable) `trials` counted trials (s + e_r + e_p),
    giving up after `max_trials` trials of all kinds. `object` is the object's name;
    `object_config`, for an object that is not in configs/objects/, the absolute path of its
    YAML file (what loads it: `object_source`). `runner` is the factory called as
    runner(spec, worker) -> TrialRunner in each worker (a module-level function: the spec is
    pickled to the worker processes); the default is the simulated robot of graspexp/trial.py.
    initial_source: for a learning run from a density given with `--initial` (not the vision
    one), {"file": the path given, "sha256": its content's}; the header records it.
    success_model_path: the discriminative row's p(s | x) (discriminative.SuccessModel's file),
    which it needs and no other row has.
    """

    object: str
    mode: str
    run_dir: Path
    density_path: Path | None
    seed: int
    workers: int
    max_trials: int
    successes: int | None = None
    trials: int | None = None
    config: RunConfig = field(default_factory=load_experiment)
    runner: Callable[[RunSpec, int], TrialRunner] = make_runner
    initial_source: dict | None = None
    object_config: str | None = None
    success_model_path: Path | None = None

    @property
    def object_source(self) -> str:
        """What `objects.load_object` loads: the YAML's path, else the object's name."""
        return self.object_config or self.object

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if (self.successes is None) == (self.trials is None):
            raise ConfigError("a run needs exactly one quota: successes or trials")
        quota = self.successes if self.successes is not None else self.trials
        if quota < 1:
            raise ConfigError(f"quota {quota}: must be at least 1")
        if self.workers < 1:
            raise ConfigError(f"workers {self.workers}: must be at least 1")
        if self.max_trials < quota:
            raise ConfigError(
                f"impossible quota: {quota} {'successes' if self.successes else 'trials'} "
                f"in at most {self.max_trials} trials"
            )
        if quota < self.workers:
            raise ConfigError(f"quota {quota} is smaller than the {self.workers} workers")
        if (self.mode == "discriminative") != (self.success_model_path is not None):
            raise ConfigError("a success model goes with the discriminative row, and only there")

    @property
    def log_path(self) -> Path:
        return self.run_dir / LOG_NAME

    @property
    def summary_path(self) -> Path:
        return self.run_dir / SUMMARY_NAME

    @property
    def quota(self) -> int:
        return self.successes if self.successes is not None else self.trials

    def header(self) -> dict:
        """The run's log header: its identity, its config, and the calibration errors its
        platform draws from its seed (None: exact calibration)."""
        error = run_calibration_error(self.config.platform, self.seed)
        given = {} if self.initial_source is None else {"initial_density": self.initial_source}
        where = {} if self.object_config is None else {"object_config": self.object_config}
        if self.success_model_path is not None:
            where["success_model"] = str(self.success_model_path)
        return {
            "object": self.object,
            **where,
            "mode": self.mode,
            "seed": self.seed,
            "workers": self.workers,
            "quota": {"successes": self.successes, "trials": self.trials},
            "max_trials": self.max_trials,
            "density": None if self.density_path is None else str(self.density_path),
            "config": self.config.to_json(),
            "calibration_error": None if error is None else error.to_json(),
            **given,
        }


def _renumber(tlog: TrialLog, index: int) -> TrialLog:
    """Give a worker's TrialLog its index in the run's log."""
    tlog.trial = index
    for _, _, _, payload in tlog.messages:
        if "trial" in payload:
            payload["trial"] = index
    return tlog


def _previous_logging_s(spec: RunSpec) -> float:
    try:
        return float(json.loads(spec.summary_path.read_text())["timing"]["logging_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0.0


def _refuse_existing(spec: RunSpec, resume: bool) -> None:
    if spec.log_path.exists() and not resume:
        raise GraspexpError(
            f"{spec.log_path} exists: pass --resume to continue that run, or choose another --out"
        )


def run(
    spec: RunSpec,
    *,
    resume: bool = False,
    progress: bool | None = None,
    backend: Backend | None = None,
) -> dict:
    """Run (or resume) one run to its quota; write and return its summary.

    A run folder that already holds a log is refused unless `resume`. Progress goes to stderr
    when it is a terminal (or when `progress` says so). `backend`: where the chains run
    (default: the local one).
    """
    return run_with_records(spec, resume=resume, progress=progress, backend=backend)[0]


def run_with_records(
    spec: RunSpec,
    *,
    resume: bool = False,
    progress: bool | None = None,
    backend: Backend | None = None,
) -> tuple[dict, list[dict]]:
    """`run`, also returning the log's trial records (those the writer recovered and wrote,
    as `read_trials` reads them back), from which the summary is computed."""
    _refuse_existing(spec, resume)
    spec.run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # Log writing happens here, not in the trials: its time is carried over from the summary
    # of the sessions that finished (a killed session's share is lost with its summary).
    logging_s = _previous_logging_s(spec) if resume else 0.0
    with RunLog(spec.log_path, spec.header(), resume=resume) as log:
        chains = [ChainState() for _ in range(spec.workers)]
        for rec in log.trials:
            w = rec.worker
            if not 0 <= w < spec.workers:
                raise GraspexpError(
                    f"{spec.log_path}: trial {rec.trial} came from worker {w}; resume with "
                    f"--workers {max(r.worker for r in log.trials) + 1} or more"
                )
            chains[w].add(rec)
        bar = RunProgress(
            f"{spec.object} {spec.mode}", spec.quota, spec.successes is not None, log.trials,
            sys.stderr.isatty() if progress is None else progress,
        )  # fmt: skip

        def emit(tlog: TrialLog, record: TrialRecord) -> None:
            nonlocal logging_s
            t = time.perf_counter()
            stored = log.write_trial(_renumber(tlog, log.next_trial), record)
            logging_s += time.perf_counter() - t
            bar.update(stored)

        backend = LocalBackend() if backend is None else backend
        try:
            backend.run_chains(spec, chains, emit)
        finally:
            bar.close()
        records = log.trials
    summary = summarize_run(
        spec, records, wall_s=time.perf_counter() - t0, session_trials=bar.new,
        logging_s=logging_s, backend=backend.name,
    )  # fmt: skip
    tmp = spec.summary_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(spec.summary_path)
    return summary, records


def summarize_run(
    spec: RunSpec,
    records: list[TrialRecord],
    *,
    wall_s: float,
    session_trials: int,
    logging_s: float,
    backend: str = "local",
) -> dict:
    """summary.json: counts and rates from the log's records, and where the time went.

    wall_s and trials_per_s describe this session (a resumed run's earlier sessions are in
    the log's trial records: trial_wall_s sums them all); timing sums the trials' own split.
    """
    sim_s = float(sum(r.sim_s for r in records))
    timing = {k.name: 0.0 for k in fields(Timing)}
    for r in records:
        for k in timing:
            timing[k] += float(getattr(r.timing, k))
    timing["logging_s"] = logging_s
    got = report.summarize(records)
    quota_met = got["s"] if spec.successes is not None else got["s"] + got["e_r"] + got["e_p"]
    header = spec.header()
    return {
        "object": spec.object,
        "mode": spec.mode,
        **got,
        **{k: header[k] for k in ("seed", "workers", "quota")},
        "backend": backend,
        "quota_met": quota_met >= spec.quota,
        "density": header["density"],
        **({"initial_density": spec.initial_source} if spec.initial_source else {}),
        "wall_s": wall_s,
        "trials_this_session": session_trials,
        "trials_per_s": session_trials / wall_s if wall_s > 0 else None,
        "sim_s": sim_s,
        "timing": timing,
        "trial_wall_s": float(sum(r.wall_s for r in records)),
    }


# --------------------------------------------------------------------------- the commands

DENSITY_DIR = "densities"
REPRODUCE_MANIFEST = "reproduce.json"
"""The protocol's record in a `graspexp reproduce` folder (graspexp.reproduce)."""
TEACHER_DIR = "teacher"
"""In a reproduce folder, the teacher-initialised runs (`reproduce --initial teacher`):
`teacher/<object>/{initial,empirical}/`, apart from the vision rows."""


def object_dir(obj: str, out: Path | None) -> Path:
    """The object's output folder: runs/NAME/ (the object's name) unless --out says otherwise."""
    return Path(out) if out is not None else Path("runs") / object_identity(obj)[0]


def _identity(obj: str) -> dict:
    """RunSpec's `object` and `object_config` keywords for an object name or YAML path."""
    name, source = object_identity(obj)
    return {"object": name, "object_config": None if source == name else source}


def density_path(obj_dir: Path, kind: str) -> Path:
    """Where the object's `initial` or `empirical` density lives."""
    return obj_dir / DENSITY_DIR / f"{kind}.npz"


def _setup(obj: str, config: Path | None, overrides, seed, workers):

    object_config_path(obj)  # an unknown object fails here, before anything is written
    run_config = load_experiment(config, list(overrides))
    cfg = run_config.experiment
    seed = cfg.seed if seed is None else int(seed)
    workers = cfg.workers if workers is None else int(workers)
    return cfg, seed, workers, run_config


def _runner(factory: Callable[[RunSpec, int], TrialRunner] | None) -> dict:
    """RunSpec's `runner` keyword when a factory is given (else RunSpec's default)."""
    return {} if factory is None else {"runner": factory}


@contextmanager
def open_backend(backend: str | Backend, address: str | None) -> Iterator[Backend]:
    """The backend named (closed afterwards), or the one given (its owner closes it)."""
    if not isinstance(backend, str):
        yield backend
        return
    made = make_backend(backend, address)
    try:
        yield made
    finally:
        made.close()


def _finish(summary: dict, spec: RunSpec, **paths: Path) -> dict:
    summary["log_path"] = str(spec.log_path)
    summary["summary_path"] = str(spec.summary_path)
    for k, v in paths.items():
        summary[f"{k}_path"] = str(v)
    spec.summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def ensure_initial_density(
    obj: str, path: Path, config: RunConfig, seed: int = 0, progress: bool | None = None
):
    """The object's initial density h (paper §4.3), loaded from `path` or built and saved there.

    Built from the cameras only: the object's visual model (3-D edge descriptors accumulated
    over views of the object turned in front of the rig) gives grasps across each edge.
    """

    if path.is_file():
        return GraspDensity.load(path)

    dens = config.experiment.density
    bandwidths = {
        "position_bandwidth": dens.position_bandwidth,
        "orientation_bandwidth": dens.orientation_bandwidth,
    }
    model = load_object(obj, progress=progress)
    scene = build_scene(model, config.platform)
    try:
        with (
            step_progress(f"{model.name}: visual model and initial density", progress),
            Perception(model, scene) as perception,
        ):
            h = perception.initial_density(np.random.default_rng(seed), **bandwidths)
    finally:
        scene.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    h.save(path)
    return h


def successful_grasps(records: list[TrialRecord]) -> list[Pose]:
    """The grasps (in the object frame) of the successes, worker by worker in each worker's
    order, not in the log's: the order in which workers finish depends on the machine's load,
    and a seed and a worker count must fix the empirical density too."""
    chains = sorted(records, key=lambda r: (r.worker, r.worker_trial))
    return [r.grasp_in_object for r in chains if r.outcome == "s"]


def learn(
    obj: str,
    *,
    config: Path | None = None,
    out: Path | None = None,
    seed: int | None = None,
    workers: int | None = None,
    resume: bool = False,
    successes: int | None = None,
    overrides=(),
    progress: bool | None = None,
    runner: Callable[[RunSpec, int], TrialRunner] | None = None,
    backend: str | Backend = "local",
    address: str | None = None,
    initial: Path | None = None,
) -> dict:
    """Explore grasps drawn from the initial density until the quota of successes, then build
    the empirical density from the successes with importance weights 1 / (h(x) + C) (eq. 15).

    runner: the TrialRunner factory (default: RunSpec's, the simulated robot). backend: a
    Backend, or the name of one to make with `address` (make_backend) for this run.
    initial: a density file (GraspDensity.save's .npz: a teacher's, `graspexp density
    from-grasps`) to explore from instead of the vision density; it is copied to the object's
    densities/initial.npz, so it is the h of eq. 15 too, the run header records its file and
    sha256 (graspexp/given_initial.py: what --resume then allows), and the empirical density
    takes the config's bandwidths (experiment.yaml `density`) rather than the given file's.
    """

    cfg, seed, workers, run_config = _setup(obj, config, overrides, seed, workers)
    root = object_dir(obj, out)
    initial_path = density_path(root, "initial")
    spec = RunSpec(
        **_identity(obj), mode="initial", run_dir=root / "initial", density_path=initial_path,
        seed=seed, workers=workers, max_trials=cfg.learn.max_trials,
        successes=successes if successes is not None else cfg.learn.successes,
        config=run_config, **_runner(runner),
    )  # fmt: skip
    _refuse_existing(spec, resume)  # before building anything
    spec = given_initial(spec, initial, initial_path, resume)
    initial = ensure_initial_density(spec.object_source, initial_path, run_config,
                                     progress=progress)  # fmt: skip
    with open_backend(backend, address) as chosen:
        summary, records = run_with_records(spec, resume=resume, progress=progress, backend=chosen)
    grasps = successful_grasps(records)
    if not grasps:
        raise GraspexpError(
            f"{spec.log_path}: no successful grasp in {summary['trials']} trials: "
            "no empirical density can be built"
        )

    positions, quaternions = symmetric_images(
        np.array([g.position for g in grasps]),
        np.array([g.quaternion for g in grasps]),
        load_object(spec.object_source).symmetries,
    )
    bandwidths = {} if spec.initial_source is None else {
        "position_bandwidth": cfg.density.position_bandwidth,
        "orientation_bandwidth": cfg.density.orientation_bandwidth,
    }  # fmt: skip
    empirical = GraspDensity.importance_weighted(
        positions, quaternions, initial, c=cfg.density.importance_c, **bandwidths
    )
    empirical_path = density_path(root, "empirical")
    empirical.save(empirical_path)
    return _finish(summary, spec, density=empirical_path)


def success_model_path(obj_dir: Path, failures) -> Path:
    """Where the object's success model learned with these failure classes lives."""
    return obj_dir / DENSITY_DIR / f"success_model_{failures_key(failures)}.npz"


def ensure_success_model(obj: str, obj_dir: Path, config: RunConfig, failures=None) -> Path:
    """The object's p(s | x) file (success_model_path) for the config's failure classes, or
    the `failures` named: learned from its initial row's log unless it is there
    (discriminative.learn_success_model)."""
    failures = tuple(config.experiment.discriminative.failures if failures is None else failures)
    path = success_model_path(obj_dir, failures)
    if not path.is_file():
        learn_success_model(obj, obj_dir / "initial" / LOG_NAME, path, config, failures)
    return path


def evaluate(
    obj: str,
    *,
    best_achievable: bool = False,
    discriminative: bool = False,
    config: Path | None = None,
    out: Path | None = None,
    seed: int | None = None,
    workers: int | None = None,
    resume: bool = False,
    successes: int | None = None,
    trials: int | None = None,
    overrides=(),
    progress: bool | None = None,
    runner: Callable[[RunSpec, int], TrialRunner] | None = None,
    backend: str | Backend = "local",
    address: str | None = None,
) -> dict:
    """Grasp with the empirical density: random samples until `successes` successes, or
    (best_achievable) `trials` counted trials of the best reachable grasp (paper §5.2), or
    (discriminative) until `successes` successes, each trial the best of
    `discriminative.candidates` samples by the success model p(s | x) learned from the
    initial row (ensure_success_model; paper §4.5). backend, address: as learn's."""
    cfg, seed, workers, run_config = _setup(obj, config, overrides, seed, workers)
    root = object_dir(obj, out)
    path = density_path(root, "empirical")
    if best_achievable and discriminative:
        raise ConfigError("--best-achievable and --discriminative are two rows: run one at a time")
    if not path.is_file():
        raise GraspexpError(f"{path}: no empirical density; run `graspexp learn {obj}` first")
    if best_achievable:
        if successes is not None:
            raise ConfigError("--best-achievable runs a number of --trials, not --successes")
        spec = RunSpec(
            **_identity(obj), mode="best_achievable", run_dir=root / "best_achievable",
            density_path=path, seed=seed, workers=workers,
            max_trials=max(cfg.evaluate.max_trials, 10 * (trials or cfg.best_achievable.trials)),
            trials=trials if trials is not None else cfg.best_achievable.trials,
            config=run_config, **_runner(runner),
        )  # fmt: skip
    else:  # the empirical row, or the discriminative row with its quota and its success model
        if trials is not None:
            raise ConfigError("--trials goes with --best-achievable; use --successes")
        mode = "discriminative" if discriminative else "empirical"
        model = ensure_success_model(obj, root, run_config) if discriminative else None
        spec = RunSpec(
            **_identity(obj), mode=mode, run_dir=root / mode, density_path=path,
            seed=seed, workers=workers, max_trials=cfg.evaluate.max_trials,
            successes=successes if successes is not None else cfg.evaluate.successes,
            config=run_config, **_runner(runner), success_model_path=model,
        )  # fmt: skip
    with open_backend(backend, address) as chosen:
        summary = run(spec, resume=resume, progress=progress, backend=chosen)
    return _finish(summary, spec)


def find_logs(paths: list[Path]) -> list[Path]:
    """Every run log under the given run or object folders (or the logs themselves). A
    reproduce folder's teacher-initialised runs (TEACHER_DIR) are left out of it: they are
    not rows of its Figure 15 table (name that folder itself for theirs)."""
    found: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_file():
            found.append(p)
        elif p.is_dir():
            apart = p / TEACHER_DIR if (p / REPRODUCE_MANIFEST).is_file() else None
            found += sorted(log for log in p.rglob(LOG_NAME)
                            if apart is None or not log.is_relative_to(apart))  # fmt: skip
        else:
            raise GraspexpError(f"{p}: no such run folder or log")
    if not found:
        raise GraspexpError(f"no {LOG_NAME} under {', '.join(str(p) for p in paths)}")
    return found


def table(paths: list[Path], fmt: str = "markdown") -> str:
    """The Figure 15 table computed from the logs under `paths`, beside the paper's."""

    if fmt not in ("markdown", "csv", "json"):
        raise GraspexpError(f"--format {fmt!r}: expected markdown, csv or json")
    runs = []
    for log in find_logs(paths):
        s = scan(log)
        if s.header is None:
            raise GraspexpError(f"{log}: the log has no run header")
        runs.append((s.header["object"], s.header["mode"], s.trials))
    return report.format_table(report.table_rows(runs), fmt)
