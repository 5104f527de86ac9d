"""Where a simulated second goes: MuJoCo's own timers per phase of the trial (issue 17's profile).

The workload is bench_trial's: 400 trials of `learn pan` and 200 best-achievable trials on the
pan's initial density, one worker. MuJoCo records its pipeline timers (collision broad and
narrow phase, constraint build, solver, ...) only when given a clock (`mjcb_time`): a C
clock compiled here (cc, a few lines) keeps the timers' own cost to two C calls each; a
Python clock would cost more than the steps it times. Each mj_step call is attributed to the
phase of the trial that made it: the robot's primitives (approach, close, lift, drop move,
open, park) and the supervisor's drop and settle waits. Per phase it prints the steps, the
simulated seconds, the wall time per simulated second, the share of each timer, the contacts
and the constraint rows per step and the solver's iterations per step (both read after each
mj_step call). Absolute times are information; the shares are what to compare.
"""

from __future__ import annotations

import ctypes
import subprocess
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np

from bench.bench_trial import BEST_TRIALS, OBJECT, SUCCESSES, TRIALS
from graspexp import experiment
from graspexp.config import load_experiment
from graspexp.robot import Robot
from graspexp.supervisor import Supervisor

CLOCK_C = """
#include <time.h>
double graspexp_clock_us(void) {
  struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}
"""
TIMERS = (
    "mjTIMER_POS_KINEMATICS", "mjTIMER_POS_INERTIA", "mjTIMER_COL_BROAD", "mjTIMER_COL_NARROW",
    "mjTIMER_POS_MAKE", "mjTIMER_POS_PROJECT", "mjTIMER_VELOCITY", "mjTIMER_ACTUATION",
    "mjTIMER_CONSTRAINT", "mjTIMER_ADVANCE",
)  # fmt: skip
PHASES = {
    (Robot, "approach"): "approach",
    (Robot, "close_gripper"): "close",
    (Robot, "lift"): "lift",
    (Robot, "move_to_drop"): "drop move",
    (Robot, "open_gripper"): "open",
    (Robot, "park"): "park",
    (Supervisor, "settle"): "settle",
    (Supervisor, "drop_object_randomly"): "supervisor drop",
}


def _c_clock(folder: Path):
    """A C function returning microseconds, for mujoco.set_mjcb_time."""
    src = folder / "clock.c"
    src.write_text(CLOCK_C)
    lib = folder / "libclock.so"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    fn = ctypes.CDLL(str(lib)).graspexp_clock_us
    fn.restype = ctypes.c_double
    return fn


class Profile:
    """mj_step calls attributed to the phase that made them, with MuJoCo's timers."""

    def __init__(self) -> None:
        self.phase = ["other"]
        self.rows: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
        self._step = mujoco.mj_step
        self._patched: list[tuple[type, str, object]] = []

    def step(self, m, d, nstep=1):
        before = np.array([d.timer[getattr(mujoco.mjtTimer, t)].duration for t in TIMERS])
        s0 = d.timer[mujoco.mjtTimer.mjTIMER_STEP].duration
        t = time.perf_counter()
        self._step(m, d, nstep)
        wall = time.perf_counter() - t
        row = self.rows[self.phase[-1]]
        row["steps"] += nstep
        row["sim_s"] += nstep * m.opt.timestep
        row["wall_s"] += wall
        row["step_us"] += d.timer[mujoco.mjtTimer.mjTIMER_STEP].duration - s0
        after = np.array([d.timer[getattr(mujoco.mjtTimer, t)].duration for t in TIMERS])
        for name, dt in zip(TIMERS, after - before, strict=True):
            row[name] += dt
        row["contacts"] += nstep * d.ncon
        row["rows"] += nstep * d.nefc
        row["iterations"] += nstep * int(d.solver_niter[0])

    def _wrap(self, cls, name, phase):
        original = getattr(cls, name)

        def wrapped(*args, **kwargs):
            self.phase.append(phase)
            try:
                return original(*args, **kwargs)
            finally:
                self.phase.pop()

        setattr(cls, name, wrapped)
        self._patched.append((cls, name, original))

    def __enter__(self) -> Profile:
        mujoco.mj_step = self.step
        for (cls, name), phase in PHASES.items():
            self._wrap(cls, name, phase)
        return self

    def __exit__(self, *exc) -> None:
        mujoco.mj_step = self._step
        for cls, name, original in reversed(self._patched):
            setattr(cls, name, original)

    def print(self) -> None:
        total = sum(r["wall_s"] for r in self.rows.values())
        short = [t.removeprefix("mjTIMER_").lower() for t in TIMERS]
        print(f"   {'phase':<16}{'steps':>9}{'sim s':>8}{'wall':>6}{'ms/sim s':>9}  "
              + " ".join(f"{s[:8]:>8}" for s in short)
              + f"{'contacts':>9}{'rows':>6}{'iters':>6}")  # fmt: skip
        for phase, r in sorted(self.rows.items(), key=lambda kv: -kv[1]["wall_s"]):
            n, sim = r["steps"], r["sim_s"]
            shares = " ".join(f"{100 * r[t] / max(r['step_us'], 1e-9):7.1f}%" for t in TIMERS)
            per_step = (f"{r['contacts'] / n:>9.1f}{r['rows'] / n:>6.0f}"
                        f"{r['iterations'] / n:>6.1f}")  # fmt: skip
            print(f"   {phase:<16}{int(n):>9}{sim:>8.1f}{100 * r['wall_s'] / total:>5.0f}%"
                  f"{1000 * r['wall_s'] / max(sim, 1e-9):>9.1f}  {shares}{per_step}")  # fmt: skip
        print("   (wall: share of the bare mj_step time; timer shares of MuJoCo's step time; "
              "contacts, constraint rows and solver iterations (first island) per step; a "
              "phase inside another counts as the inner one)")  # fmt: skip


def main() -> None:
    config = load_experiment()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        mujoco.set_mjcb_time(_c_clock(root))
        try:
            density = experiment.density_path(root, "initial")
            experiment.ensure_initial_density(OBJECT, density, config)
            runs = {
                "learn": experiment.RunSpec(
                    object=OBJECT, mode="initial", run_dir=root / "initial",
                    density_path=density, seed=0, workers=1, max_trials=TRIALS,
                    successes=SUCCESSES, config=config,
                ),
                "best achievable": experiment.RunSpec(
                    object=OBJECT, mode="best_achievable", run_dir=root / "best",
                    density_path=density, seed=0, workers=1, max_trials=BEST_TRIALS,
                    trials=BEST_TRIALS, config=config,
                ),
            }  # fmt: skip
            for label, spec in runs.items():
                with Profile() as profile:
                    summary = experiment.run(spec, progress=False)
                print(
                    f"   {OBJECT}, {label}: {summary['trials']} trials, MuJoCo {mujoco.__version__}"
                )
                profile.print()
        finally:
            mujoco.set_mjcb_time(None)
