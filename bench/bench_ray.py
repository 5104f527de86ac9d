"""The Ray backend against the local one: the same fixed workload (a learn run of the pan on its
initial density, stopped at a number of trials) on each backend with 1 and 2 workers, side by
side in one run, and their throughput ratio.

The goal (issue 16): Ray's throughput at least 95% of the local backend's at the same worker
count. Ray's start-up (starting a local Ray instance) is measured apart, once. Each run's wall
time includes what it pays per run, until its first trial arrives: starting its workers
(processes, or a Ray task and its actors: a lone local worker runs in the main process and
starts nothing) and building their scenes; the steady rate is the trials after the first over
the time after it. Per worker count the runs go local, ray, ray, local, so that a drift in the
machine's load (it is shared) weighs on both alike; the ratios are of the rates summed over
each backend's two runs. Where the time between trials goes: the mean interval between
arrivals at the driver against the mean of the trials' own wall time in their workers
(record.wall_s, per worker), the rest (`between`) being what a chain spends outside its
trials: the robot's bookkeeping and pickling, and (local, 1 worker) logging, which a Ray actor
or a local worker process leaves to the driver. On a machine shared with other work the trials'
own time drifts between runs by more than the goal's 5%; the last line per worker count
therefore also gives the ratio that Ray's own cost (`between`) leaves, for trials of the same
length: (t + between_local) / (t + between_ray), t the mean trial time of both. Ratios are
what to compare across machines; absolute times are information only.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from graspexp import experiment
from graspexp.config import load_experiment
from graspexp.log import read_trials
from graspexp.ray_workers import RayBackend
from graspexp.workers import LocalBackend

OBJECT = "pan"
TRIALS = 200  # the run stops at this many trials: its success quota is out of reach
SUCCESSES = 150
WORKERS = (1, 2)
ORDER = ("local", "ray", "ray", "local")


class Arrivals:
    """A backend that notes when each trial reaches the main process (perf_counter)."""

    def __init__(self, backend) -> None:
        self.backend, self.name, self.times = backend, backend.name, []

    def run_chains(self, spec, chains, emit) -> None:
        def noted(tlog, record):
            self.times.append(time.perf_counter())
            emit(tlog, record)

        self.backend.run_chains(spec, chains, noted)

    def close(self) -> None:
        pass


def _run(root: Path, density: Path, config, workers: int, backend, tag: str) -> dict:
    spec = experiment.RunSpec(
        object=OBJECT, mode="initial", run_dir=root / f"{backend.name}_{workers}_{tag}",
        density_path=density, seed=0, workers=workers, max_trials=TRIALS,
        successes=SUCCESSES, config=config,
    )  # fmt: skip
    noted = Arrivals(backend)
    t0 = time.perf_counter()
    summary = experiment.run(spec, progress=False, backend=noted)
    wall = time.perf_counter() - t0
    first, last = noted.times[0], noted.times[-1]
    trial_s = float(np.mean([r.wall_s for r in read_trials(spec.log_path)]))
    interval = (last - first) / (len(noted.times) - 1)  # s between arrivals, all workers
    return {"trials": summary["trials"], "wall": wall, "rate": summary["trials"] / wall,
            "first": first - t0, "steady": 1 / interval, "trial": trial_s,
            "between": workers * interval - trial_s}  # fmt: skip


def main() -> None:
    config = load_experiment()
    ray = RayBackend()
    backends = {"local": LocalBackend(), "ray": ray}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        density = experiment.density_path(root, "initial")
        experiment.ensure_initial_density(OBJECT, density, config)
        t0 = time.perf_counter()
        ray.connect(max(WORKERS))
        print(f"   Ray start-up (a local instance of {max(WORKERS)} CPUs): "
              f"{time.perf_counter() - t0:.1f} s, once per command")  # fmt: skip
        try:
            for workers in WORKERS:
                got = {"local": [], "ray": []}
                for i, name in enumerate(ORDER):
                    r = _run(root, density, config, workers, backends[name], str(i))
                    got[name].append(r)
                    print(f"   {name:<5} {workers} worker(s): {r['trials']} trials in "
                          f"{r['wall']:6.2f} s ({r['rate']:5.2f} trials/s); first trial after "
                          f"{r['first']:5.2f} s, then {r['steady']:5.2f} trials/s; "
                          f"{1e3 * r['between']:4.1f} ms per trial outside the trials")  # fmt: skip
                whole, steady = (sum(r[k] for r in got["ray"]) / sum(r[k] for r in got["local"])
                                 for k in ("rate", "steady"))  # fmt: skip
                print(f"   ray / local at {workers} worker(s): {whole:.3f} of the whole run, "
                      f"{steady:.3f} after the first trial (goal: >= 0.95)")  # fmt: skip
                t, b = ({n: float(np.mean([r[k] for r in got[n]])) for n in got}
                        for k in ("trial", "between"))  # fmt: skip
                same = (t["local"] + t["ray"]) / 2
                alone = (same + b["local"]) / (same + b["ray"])
                print(f"     a trial's own wall time in its worker: local {1e3 * t['local']:.1f} "
                      f"ms, ray {1e3 * t['ray']:.1f} ms; outside the trials: local "
                      f"{1e3 * b['local']:.1f} ms, ray {1e3 * b['ray']:.1f} ms per trial; "
                      "with the same trials, Ray's throughput would be "
                      f"{alone:.3f} of the local one's")  # fmt: skip
        finally:
            ray.close()
