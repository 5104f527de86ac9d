"""A stand-in TrialRunner for the experiment loop's tests: outcomes drawn from the trial seed.

Not a test module: test_experiment.py and its subprocesses import it as `fake_runner:make`.
"""

import os
import time

import numpy as np

OUTCOMES = ("s", "e_r", "e_p", "ignored")
REASONS = {"s": "success", "e_r": "void_grasp", "e_p": "planner_collision_floor",
           "ignored": "no_ik"}  # fmt: skip


class FakeRunner:
    def __init__(self, worker: int, delay: float):
        self.worker = worker
        self.delay = delay

    def run(self, tlog, seed):
        rng = np.random.default_rng(seed)
        outcome = OUTCOMES[rng.choice(4, p=[0.3, 0.3, 0.3, 0.1])]
        tlog.state(0.1, "estimate_pose", "ok", "sample_grasp")
        tlog.joints(0.2, rng.standard_normal(6))
        if self.delay:
            time.sleep(self.delay)
        return {
            "outcome": outcome,
            "reason": REASONS[outcome],
            "grasp_in_object": None,
            "grasp_in_world": None,
            "object_to_world_true": None,
            "object_to_world_estimated": None,
            "density_value": float(rng.uniform()),
            "draw": float(rng.uniform()),
            "timing": {"physics_s": 0.01},
        }


def make(spec, worker):
    return FakeRunner(worker, float(os.environ.get("FAKE_RUNNER_DELAY", "0")))
