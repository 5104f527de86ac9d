"""A stand-in TrialRunner for the experiment loop's tests: outcomes drawn from the trial seed.

Not a test module: test_experiment.py and its subprocesses pass `fake_runner.make`.
"""

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspexp.errors import ConfigError
from graspexp.records import OUTCOMES, Timing, TrialRecord
from graspexp.workers import trial_seed

REASONS = {"s": "success", "e_r": "void_grasp", "e_p": "planner_collision_floor",
           "ignored": "no_ik"}  # fmt: skip


class FakeRunner:
    def __init__(self, worker: int, delay: float, die: tuple[int, int] | None = None,
                 kill_seed: int | None = None, marker: Path | None = None,
                 die_after_s: float = 0.0):  # fmt: skip
        self.worker = worker
        self.delay = delay
        self.die = die  # (worker, k): that worker's process exits at its k-th trial
        self.die_after_s = die_after_s  # that many seconds into the trial
        self.kill_seed = kill_seed  # the trial at which the process kills itself, once
        self.marker = marker  # the file that says it did
        self.k = 0

    def run(self, tlog, seed):
        if self.die == (self.worker, self.k):
            time.sleep(self.die_after_s)
            os._exit(3)  # as a kill -9 or the out-of-memory killer would: not a word
        if seed == self.kill_seed and not self.marker.exists():
            self.marker.write_text(f"{os.getpid()}\n")
            os.kill(os.getpid(), signal.SIGKILL)
        self.k += 1
        rng = np.random.default_rng(seed)
        outcome = OUTCOMES[rng.choice(4, p=[0.3, 0.3, 0.3, 0.1])]
        tlog.state(0.1, "estimate_pose", "ok", "sample_grasp")
        tlog.joints(0.2, rng.standard_normal(6))
        if self.delay:
            time.sleep(self.delay)
        return TrialRecord(
            outcome=outcome, reason=REASONS[outcome], density_value=float(rng.uniform()),
            timing=Timing(physics_s=0.01),
        )  # fmt: skip


def make(spec, worker):
    die = os.environ.get("FAKE_RUNNER_DIE")  # "W:K"
    return FakeRunner(
        worker, float(os.environ.get("FAKE_RUNNER_DELAY", "0")),
        tuple(int(x) for x in die.split(":")) if die else None,
    )  # fmt: skip


@dataclass(frozen=True)
class Killer:
    """A runner factory (picklable, for processes that do not share the test's environment)
    whose worker `worker` is killed (SIGKILL, by itself) at its chain's trial `k`, once: the
    file `marker` remembers it, so the trial runs again after a restart or a resume."""

    worker: int
    k: int
    marker: Path
    delay: float = 0.0

    def __call__(self, spec, worker):
        kill = trial_seed(spec.seed, self.worker, self.k) if worker == self.worker else None
        return FakeRunner(worker, self.delay, kill_seed=kill, marker=self.marker)


@dataclass(frozen=True)
class Dier:
    """A runner factory whose worker `worker`'s process exits (a word to nobody) `after_s`
    seconds into its runner's trial `k`, every time: a restarted robot dies there again.
    Mid-trial, as a kill comes: a Ray actor streams a finished trial asynchronously, so one
    that dies in the instant after finishing a trial may take that trial with it too (run
    again by the fresh actor: the log is the same, tests/test_ray_backend.py)."""

    worker: int
    k: int
    after_s: float = 0.05

    def __call__(self, spec, worker):
        return FakeRunner(worker, 0.0, die=(self.worker, self.k), die_after_s=self.after_s)


@dataclass(frozen=True)
class Slow:
    """A runner factory whose trials each take `delay` seconds (wherever the robot runs)."""

    delay: float

    def __call__(self, spec, worker):
        return FakeRunner(worker, self.delay)


@dataclass(frozen=True)
class Refuser:
    """A runner factory that refuses to build a robot, as a bad user config would."""

    def __call__(self, spec, worker):
        raise ConfigError("no such thing")


def _stand_in(spec, worker):
    from tests.test_reproduce import make_fake  # the protocol's stand-in robot

    return make_fake(spec, worker)


@dataclass(frozen=True)
class Rendezvous:
    """A runner factory (test_reproduce's stand-in robot) whose runs of `modes` each wait, as
    their first robot is built, until a robot of every one of them has been built (files in
    `folder`): runs that are not in flight together fail (RuntimeError after `timeout_s`)."""

    folder: Path
    modes: tuple[str, ...]
    timeout_s: float

    def __call__(self, spec, worker):
        if spec.mode in self.modes:
            (Path(self.folder) / f"{spec.mode}.{worker}").touch()
            t0 = time.monotonic()
            while not all(any(Path(self.folder).glob(f"{m}.*")) for m in self.modes):
                if time.monotonic() - t0 > self.timeout_s:
                    raise RuntimeError(f"rendezvous: {spec.mode} waited {self.timeout_s} s")
                time.sleep(0.02)
        return _stand_in(spec, worker)


@dataclass(frozen=True)
class FailIn:
    """A runner factory that fails (RuntimeError, not the user's doing) to build the robots of
    one object's row; test_reproduce's stand-in robot elsewhere."""

    object: str
    mode: str

    def __call__(self, spec, worker):
        if (spec.object, spec.mode) == (self.object, self.mode):
            raise RuntimeError("robot on fire")
        return _stand_in(spec, worker)
