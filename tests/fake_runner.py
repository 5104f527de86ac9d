"""A stand-in TrialRunner for the experiment loop's tests: outcomes drawn from the trial seed.

Not a test module: test_experiment.py and its subprocesses pass `fake_runner.make`.
"""

import os
import time

import numpy as np

from graspexp.records import OUTCOMES, Timing, TrialRecord

REASONS = {"s": "success", "e_r": "void_grasp", "e_p": "planner_collision_floor",
           "ignored": "no_ik"}  # fmt: skip


class FakeRunner:
    def __init__(self, worker: int, delay: float, die: tuple[int, int] | None = None):
        self.worker = worker
        self.delay = delay
        self.die = die  # (worker, k): that worker's process exits at once at its k-th trial
        self.k = 0

    def run(self, tlog, seed):
        if self.die == (self.worker, self.k):
            os._exit(3)  # as a kill -9 or the out-of-memory killer would: not a word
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
