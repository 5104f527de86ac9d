"""The experiment loops: learn, evaluate, best-achievable (paper §5.2).

A run is a set of trials of one object in one mode, logged to `<run dir>/trials.mcap` and
summarized in `<run dir>/summary.json`. The log is the record of truth: the summary is computed
from it, and `--resume` continues a killed run from it.

Workers. Trials are independent given the density, so `workers` processes each simulate their
own robot. Worker w runs a chain of trials k = 0, 1, ... whose seeds are
`SeedSequence(run_seed, spawn_key=(w, k))`, and meets its share of the quota (the quota split as
evenly as possible). The results are therefore reproducible for a given seed and worker count.
The main process writes each finished trial to the log, numbered in the order trials finish
(each record also holds `worker`, `worker_trial` and `seed`, so any trial can be rerun alone).

Resume. Each worker's chain continues after its last logged trial; the chain's state (where the
object lay) is not logged, so a resumed chain starts by dropping the object anew.
"""

from __future__ import annotations

import importlib
import json
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from graspexp import report
from graspexp.errors import ConfigError, GraspexpError
from graspexp.log import RunLog, TrialLog, read_trials

LOG_NAME = "trials.mcap"
SUMMARY_NAME = "summary.json"


class TrialRunner(Protocol):
    """What a worker drives: one simulated robot that runs trials one after another.

    `run(trial_log, seed)` runs one trial with `numpy.random.default_rng(seed)`, logs its
    messages into `trial_log` and returns the trial record's fields (outcome, reason, poses,
    density_value, ... see graspexp/log.py). The runner keeps the chain's state (the object's
    pose, where the next trial starts) between calls.
    """

    def run(self, trial_log: TrialLog, seed: int) -> dict: ...


@dataclass(frozen=True)
class RunSpec:
    """Everything a run (and each of its worker processes) needs; picklable.

    quota: `successes` successes, or (best-achievable) `trials` counted trials (s + e_r + e_p),
    giving up after `max_trials` trials of all kinds. `runner` names the factory
    'module:function' called as factory(spec, worker) -> TrialRunner.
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
    config: dict = field(default_factory=dict)
    runner: str = "graspexp.trial:make_runner"

    def __post_init__(self) -> None:
        if self.mode not in report.MODES:
            raise ConfigError(f"mode {self.mode!r}: expected one of {', '.join(report.MODES)}")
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
        return {
            "object": self.object,
            "mode": self.mode,
            "seed": self.seed,
            "workers": self.workers,
            "quota": {"successes": self.successes, "trials": self.trials},
            "max_trials": self.max_trials,
            "density": None if self.density_path is None else str(self.density_path),
            "config": self.config,
        }


def share(total: int, workers: int, w: int) -> int:
    """Worker w's share of `total` when it is split as evenly as possible."""
    return total // workers + (1 if w < total % workers else 0)


def trial_seed(run_seed: int, worker: int, k: int) -> int:
    """The seed of worker `worker`'s k-th trial: independent streams by SeedSequence."""
    ss = np.random.SeedSequence(run_seed, spawn_key=(worker, k))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


@dataclass
class ChainState:
    """How far one worker's chain has come: trials run, successes, counted trials."""

    trials: int = 0
    successes: int = 0
    counted: int = 0

    def add(self, record: dict) -> None:
        self.trials += 1
        self.successes += record["outcome"] == "s"
        self.counted += record["outcome"] in ("s", "e_r", "e_p")


def _chain_done(spec: RunSpec, w: int, st: ChainState) -> bool:
    got = st.successes if spec.successes is not None else st.counted
    return got >= share(spec.quota, spec.workers, w) or st.trials >= share(
        spec.max_trials, spec.workers, w
    )


def _load_factory(name: str) -> Callable[[RunSpec, int], TrialRunner]:
    module, _, func = name.partition(":")
    return getattr(importlib.import_module(module), func)


def _run_chain(spec: RunSpec, w: int, st: ChainState, emit: Callable[[TrialLog, dict], None]):
    """Run worker w's trials until its share of the quota is met."""
    runner = None
    while not _chain_done(spec, w, st):
        if runner is None:
            runner = _load_factory(spec.runner)(spec, w)
        seed = trial_seed(spec.seed, w, st.trials)
        tlog = TrialLog(trial=0)
        t0 = time.perf_counter()
        record = dict(runner.run(tlog, seed))
        record.setdefault("wall_s", time.perf_counter() - t0)
        record.update(mode=spec.mode, seed=seed, worker=w, worker_trial=st.trials)
        emit(tlog, record)
        st.add(record)


def _worker_main(spec: RunSpec, w: int, st: ChainState, queue, parent: int) -> None:
    import os

    def emit(tlog: TrialLog, record: dict) -> None:
        if os.getppid() != parent:  # the main process died (killed): nobody logs our trials
            os._exit(1)
        queue.put(("trial", w, tlog, record))

    try:
        _run_chain(spec, w, st, emit)
        queue.put(("done", w, None, None))
    except BaseException as exc:  # report to the main process, which stops the run
        kind = "user_error" if isinstance(exc, GraspexpError) else "crash"
        import traceback

        queue.put((kind, w, None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


def _renumber(tlog: TrialLog, index: int) -> TrialLog:
    """Give a worker's TrialLog its index in the run's log."""
    tlog.trial = index
    for _, _, _, payload in tlog.messages:
        if "trial" in payload:
            payload["trial"] = index
    return tlog


class _Progress:
    """A rich progress bar with the running counts and rates (quiet when not on a terminal)."""

    def __init__(self, spec: RunSpec, records: list[dict], enabled: bool):
        self.spec = spec
        self.counts = report.Counts.of(records)
        self.t0 = time.perf_counter()
        self.new = 0
        self.bar = None
        if enabled:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self.bar = Progress(
                TextColumn(f"{spec.object} {spec.mode}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.description}"),
                TimeElapsedColumn(),
                transient=False,
            )
            self.bar.start()
            self.task = self.bar.add_task(self._text(), total=spec.quota, completed=self._done())

    def _done(self) -> int:
        c = self.counts
        return c.s if self.spec.successes is not None else c.counted

    def _text(self) -> str:
        c = self.counts

        def f(x):
            return "–" if x is None else f"{x:.2f}"

        rate = self.new / max(time.perf_counter() - self.t0, 1e-9)
        return (
            f"s {c.s} e_r {c.e_r} e_p {c.e_p} ignored {c.ignored}  "
            f"r_rp {f(c.r_rp)} r_r {f(c.r_r)}  {rate:.2f} trials/s"
        )

    def update(self, record: dict) -> None:
        o = record["outcome"]
        c = self.counts
        self.counts = report.Counts(
            c.s + (o == "s"), c.e_r + (o == "e_r"), c.e_p + (o == "e_p"),
            c.ignored + (o == "ignored"),
        )  # fmt: skip
        self.new += 1
        if self.bar is not None:
            self.bar.update(self.task, completed=min(self._done(), self.spec.quota),
                            description=self._text())  # fmt: skip

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def run(spec: RunSpec, *, resume: bool = False, progress: bool | None = None) -> dict:
    """Run (or resume) one run to its quota; write and return its summary.

    A run folder that already holds a log is refused unless `resume`. Progress goes to stderr
    when it is a terminal (or when `progress` says so).
    """
    spec.run_dir.mkdir(parents=True, exist_ok=True)
    if spec.log_path.exists() and not resume:
        raise GraspexpError(
            f"{spec.log_path} exists: pass --resume to continue that run, or choose another --out"
        )
    t0 = time.perf_counter()
    logging_s = 0.0
    with RunLog(spec.log_path, spec.header(), resume=resume) as log:
        chains = [ChainState() for _ in range(spec.workers)]
        for rec in log.trials:
            w = int(rec.get("worker", 0))
            if not 0 <= w < spec.workers:
                raise GraspexpError(
                    f"{spec.log_path}: trial {rec['trial']} came from worker {w}; resume with "
                    f"--workers {max(r.get('worker', 0) for r in log.trials) + 1} or more"
                )
            chains[w].add(rec)
        bar = _Progress(spec, log.trials, sys.stderr.isatty() if progress is None else progress)

        def emit(tlog: TrialLog, record: dict) -> None:
            nonlocal logging_s
            t = time.perf_counter()
            stored = log.write_trial(_renumber(tlog, log.next_trial), record)
            logging_s += time.perf_counter() - t
            bar.update(stored)

        try:
            if spec.workers == 1:
                _run_chain(spec, 0, chains[0], emit)
            else:
                _run_workers(spec, chains, emit)
        finally:
            bar.close()
    records = read_trials(spec.log_path)
    summary = summarize_run(
        spec, records, wall_s=time.perf_counter() - t0, session_trials=bar.new, logging_s=logging_s
    )
    tmp = spec.summary_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2) + "\n")
    tmp.replace(spec.summary_path)
    return summary


def _run_workers(spec: RunSpec, chains: list[ChainState], emit) -> None:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = []
    for w, st in enumerate(chains):
        if _chain_done(spec, w, st):
            continue
        p = ctx.Process(target=_worker_main, args=(spec, w, st, queue, os.getpid()), daemon=True)
        p.start()
        procs.append(p)
    running = len(procs)
    try:
        while running:
            kind, w, tlog, payload = queue.get()
            if kind == "trial":
                emit(tlog, payload)
            elif kind == "done":
                running -= 1
            elif kind == "user_error":
                raise GraspexpError(f"worker {w}: {payload.splitlines()[0]}")
            else:
                raise RuntimeError(f"worker {w} failed:\n{payload}")
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=10)


def summarize_run(
    spec: RunSpec, records: list[dict], *, wall_s: float, session_trials: int, logging_s: float
) -> dict:
    """summary.json: counts and rates from the log's records, and where the time went.

    wall_s and trials_per_s describe this session (a resumed run's earlier sessions are in
    the log's trial records: trial_wall_s sums them all); timing sums the trials' own split.
    """
    sim_s = float(sum(r.get("sim_s") or 0.0 for r in records))
    timing: dict[str, float] = {}
    for r in records:
        for k, v in (r.get("timing") or {}).items():
            timing[k] = timing.get(k, 0.0) + float(v)
    timing["logging_s"] = timing.get("logging_s", 0.0) + logging_s
    got = report.summarize(records)
    quota_met = got["s"] if spec.successes is not None else got["s"] + got["e_r"] + got["e_p"]
    return {
        "object": spec.object,
        "mode": spec.mode,
        **got,
        "seed": spec.seed,
        "workers": spec.workers,
        "quota": {"successes": spec.successes, "trials": spec.trials},
        "quota_met": quota_met >= spec.quota,
        "density": None if spec.density_path is None else str(spec.density_path),
        "wall_s": wall_s,
        "trials_this_session": session_trials,
        "trials_per_s": session_trials / wall_s if wall_s > 0 else None,
        "sim_s": sim_s,
        "timing": timing,
        "trial_wall_s": float(sum(r.get("wall_s") or 0.0 for r in records)),
    }
