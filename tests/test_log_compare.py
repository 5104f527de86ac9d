"""Comparing two logs' trials: the same trials in another order and at other wall times are the
same; any other change to a message is a difference, named."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from test_log import HEADER, make_trial

from graspexp.log import RunLog
from graspexp.log.compare import diff_logs, log_trials
from graspexp.records import Timing


def _write(path, order, *, wall: float = 0.0, change: int | None = None):
    rng = np.random.default_rng(3)
    trials = {i: make_trial(i, rng) for i in range(6)}
    with RunLog(path, HEADER) as log:
        for n, i in enumerate(order):
            tl, rec = trials[i]
            tl.trial = n  # numbered in the order written, as the main process does
            rec = replace(
                rec, worker=i % 2, worker_trial=i // 2, wall_s=wall + i,
                timing=Timing(physics_s=wall),
                density_value=rec.density_value + (1e-12 if i == change else 0.0),
            )  # fmt: skip
            log.write_trial(tl, rec)
    return path


def test_the_same_trials_in_another_order_at_other_wall_times_are_identical(tmp_path):
    a = _write(tmp_path / "a.mcap", range(6))
    b = _write(tmp_path / "b.mcap", [1, 0, 3, 2, 5, 4], wall=9.0)
    n, diffs = diff_logs(a, b)
    assert n == 6 and diffs == []
    keys = [t.key for t in log_trials(a)]
    assert keys == [(i % 2, i // 2) for i in range(6)]
    assert {t.key: t.digest() for t in log_trials(a)} == {t.key: t.digest() for t in log_trials(b)}


def test_a_changed_field_is_named(tmp_path):
    a = _write(tmp_path / "a.mcap", range(6))
    b = _write(tmp_path / "b.mcap", range(6), change=4)
    n, diffs = diff_logs(a, b)
    assert n == 6 and len(diffs) == 1
    assert diffs[0].startswith("worker 0 trial 2, message") and ".density_value" in diffs[0]


def test_a_missing_trial_is_named(tmp_path):
    a = _write(tmp_path / "a.mcap", range(6))
    b = _write(tmp_path / "b.mcap", range(5))
    n, diffs = diff_logs(a, b)
    assert n == 5 and diffs == [f"worker 1 trial 2: only in {a}"]
