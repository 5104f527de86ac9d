"""A fixed workload gives the same trials, message for message, as the committed golden record.

The workload: `learn pan --seed 2 --workers 2 --successes 2` (139 trials on two simulated robots)
and `evaluate pan --best-achievable --trials 6` on the empirical density it learns (grasps
executed, objects lifted and dropped, poses estimated after each drop). Every message of every
trial but the wall-clock fields (graspexp/log/compare.py) is digested; a refactor must leave
every digest as it is.

A change that means to change trials regenerates the record in a commit of its own, and says
why in its message:

    .venv/bin/python tests/test_records_golden.py --update
"""

from __future__ import annotations

import json
import sys
from importlib import metadata
from pathlib import Path

if __name__ == "__main__":  # as a script: one BLAS thread, as the tests' conftest sets it
    from graspexp.threads import single_threaded

    single_threaded()

from graspexp import experiment
from graspexp.log.compare import log_trials

GOLDEN = Path(__file__).parent / "golden" / "records.json"
SEED = 2
PACKAGES = ("mujoco", "numpy", "scipy", "ompl", "opencv-python-headless", "coacd")


def workload(out: Path) -> list[dict]:
    """Run the fixed workload under `out`; each trial as {run, worker, worker_trial, outcome,
    reason, digest}."""
    experiment.learn(
        "pan", out=out, seed=SEED, workers=2, successes=2,
        overrides=["learn.max_trials=200"], progress=False,
    )  # fmt: skip
    experiment.evaluate(
        "pan", best_achievable=True, out=out, seed=SEED, workers=1, trials=6, progress=False
    )
    trials = []
    for run in ("initial", "best_achievable"):
        for t in sorted(log_trials(out / run / experiment.LOG_NAME), key=lambda t: t.key):
            record = t.messages[-1][3]
            trials.append({
                "run": run, "worker": t.key[0], "worker_trial": t.key[1],
                "outcome": record["outcome"], "reason": record["reason"], "digest": t.digest(),
            })  # fmt: skip
    return trials


def test_the_fixed_workload_gives_the_golden_trials(tmp_path):
    golden = json.loads(GOLDEN.read_text())
    got = workload(tmp_path)
    assert len(got) == len(golden["trials"]), (len(got), len(golden["trials"]))
    for mine, theirs in zip(got, golden["trials"], strict=True):
        assert mine == theirs, (
            f"the first trial that differs from {GOLDEN.name} (recorded with "
            f"{golden['versions']}): {mine} != {theirs}. If the change means to change "
            "trials, regenerate it: python tests/test_records_golden.py --update"
        )


if __name__ == "__main__":
    import tempfile

    if sys.argv[1:] != ["--update"]:
        sys.exit("usage: python tests/test_records_golden.py --update")
    with tempfile.TemporaryDirectory() as tmp:
        trials = workload(Path(tmp))
    versions = {p: metadata.version(p) for p in PACKAGES}
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps({"versions": versions, "trials": trials}, indent=1) + "\n")
    print(f"wrote {GOLDEN}: {len(trials)} trials")
