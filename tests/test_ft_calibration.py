"""The free-motion F/T thresholds from the measured false-alarm rate (graspexp/ft_calibration.py):
the fitted tail against known distributions, and the committed thresholds recomputed from the
committed measurement (assets/calibration/approach_peaks.json, README there)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspexp.audit import SLIGHT_PUSH_M
from graspexp.ft_calibration import (
    SlightPush,
    free_motion_thresholds,
    rate_thresholds,
    slight_push_peaks,
    tail_quantile,
)

CALIBRATION = Path(__file__).parents[1] / "assets" / "calibration" / "approach_peaks.json"


@pytest.mark.parametrize("rate", [1e-3, 5e-4, 1e-4])
def test_the_fitted_tail_finds_an_exponential_distributions_far_quantile(rate):
    """Of 2,000 draws of an exponential distribution (its tail is the fitted family), the
    quantile a share `rate` exceeds, beyond the sample for 1e-4, within 10% of the exact
    one, 2 + ln(1 / rate)."""
    x = 2.0 + np.random.default_rng(3).exponential(1.0, 2000)
    assert tail_quantile(x, rate) == pytest.approx(2.0 + np.log(1.0 / rate), rel=0.1)


def test_the_fitted_tails_shape_follows_a_heavy_tail():
    """Of draws of a generalized Pareto distribution of shape 0.5 (a heavy tail, as a finger
    dragged through the foam gives the clean peaks), the 1e-3 quantile, beyond the sample's
    tail fit, on average over 5 samples of 3,000 within 25% of the exact one, 2 (1e-3^-0.5 - 1):
    an exponential tail, the shape assumed instead of fitted, gives 45% too little."""
    from scipy import stats

    got = [tail_quantile(stats.genpareto.rvs(0.5, size=3000, random_state=seed), 1e-3)
           for seed in range(5)]  # fmt: skip
    assert np.mean(got) == pytest.approx(2.0 * (1e-3**-0.5 - 1.0), rel=0.25)


def test_within_the_sample_the_quantile_is_the_empirical_one():
    x = np.random.default_rng(0).normal(size=500)
    assert tail_quantile(x, 0.2) == pytest.approx(np.quantile(x, 0.8))
    with pytest.raises(ValueError):
        tail_quantile([], 0.01)


def test_the_rate_is_shared_between_force_and_torque_on_clean_approaches_only():
    rng = np.random.default_rng(1)
    peaks = np.column_stack([rng.exponential(1.0, 3000), rng.exponential(0.1, 3000)])
    clean = np.ones(3000, bool)
    clean[:100] = False
    peaks[:100] = 1e3  # collisions: not the clean tail
    # 2,900 clean approaches: a rate of 1e-4 is beyond them, so the fitted tail's, above the
    # largest clean peaks
    force, torque = rate_thresholds(peaks, clean, 1e-4)
    assert force == pytest.approx(tail_quantile(peaks[clean, 0], 5e-5))
    assert torque == pytest.approx(tail_quantile(peaks[clean, 1], 5e-5))
    assert force == pytest.approx(np.log(20000), rel=0.15)
    assert force > peaks[clean, 0].max() and torque > peaks[clean, 1].max()
    # ... but never below what the sample shows: an outlier above the tail's quantile stays
    # under the thresholds
    odd = peaks.copy()
    odd[100] = (100.0, 10.0)
    force, torque = rate_thresholds(odd, clean, 1e-4)
    assert (force, torque) == (100.0, 10.0)
    # ... and 1e-3 within them: measured, k = floor(2,900 x 0.0005) = 1 over each
    force, torque = rate_thresholds(peaks, clean, 1e-3)
    assert (peaks[clean, 0] > force).sum() == 1 and (peaks[clean, 1] > torque).sum() == 1
    # of 1,500 clean ones (k = 0), the largest: none over either
    force, torque = rate_thresholds(peaks[:1600], clean[:1600], 1e-3)
    assert (force, torque) == (peaks[100:1600, 0].max(), peaks[100:1600, 1].max())
    # 1e-2: k = floor(2,900 x 0.005) = 14 clean approaches over each threshold
    force, torque = rate_thresholds(peaks, clean, 1e-2)
    assert (peaks[clean, 0] > force).sum() == 14 and (peaks[clean, 1] > torque).sum() == 14


def test_the_free_motion_thresholds_are_the_measured_one_in_a_thousand_ones(platform):
    """configs/platform.yaml's free-motion thresholds come from the committed measurement:
    1 false alarm in 1,000 clean approaches of the trials' own (a thousand or more measured, so
    the largest clean peaks), raised to the slight push's peak where it reads more, to the
    rounding written in the config; no clean approach of the measurement and no slight push
    over them."""
    data = json.loads(CALIBRATION.read_text())
    peaks = np.column_stack([data["peak_force_n"], data["peak_torque_nm"]])
    clean = np.asarray(data["clean"], bool)
    assert clean.sum() >= 1000
    assert set(data["object"]) == {"pan", "knife", "basket"}
    push = data["slight_push"]
    columns = [push[k] for k in SlightPush.__dataclass_fields__]
    pushes = [SlightPush(*row) for row in zip(*columns, strict=True)]
    assert len(pushes) == 27
    force, torque = free_motion_thresholds(peaks, clean, pushes, 1e-3)
    ft = platform.ft
    # rounded up in the config, so that the largest clean peaks stay below them
    assert 0.0 <= ft.force_threshold_n - force < 0.01
    assert 0.0 <= ft.torque_threshold_nm - torque < 0.001
    over = (peaks[:, 0] > ft.force_threshold_n) | (peaks[:, 1] > ft.torque_threshold_nm)
    assert not (over & clean).any()
    assert max(p.peak_force_n for p in pushes) <= ft.force_threshold_n


def test_the_slight_push_reaches_the_pads_half_height_and_reads_the_committed_peak(platform):
    """The slight push (`slight_push_peaks`) at the drop area's middle: the fingertips about
    the pads' half-height into the foam (the position servo's lag keeps them a little short),
    reading what the committed measurement holds there (within the sensor's noise)."""
    (push,) = slight_push_peaks(platform, grid=1, yaws_deg=(0.0,))
    assert 0.008 < push.foam_depth_m <= SLIGHT_PUSH_M
    data = json.loads(CALIBRATION.read_text())["slight_push"]
    i = next(i for i in range(len(data["x"])) if (data["x"][i], data["y"][i], data["yaw"][i])
             == pytest.approx((push.x, push.y, push.yaw)))  # fmt: skip
    assert push.peak_force_n == pytest.approx(data["peak_force_n"][i], abs=0.1)


def _approach(i: int, force: float, contacts: list[str], depth: float):
    """A trial record whose approach peaked at `force` N, touching `contacts` `depth` m deep."""
    from graspexp.records import TrialRecord

    return TrialRecord(
        outcome="e_r", reason="slipped", approach_peak={"peak_force_n": force,
                                                         "peak_torque_nm": 0.01 * force},
        truth={"approach": {"contacts": contacts, "foam_depth_m": depth, "floor_force_n": 0.0}},
    )  # fmt: skip


def test_ft_calibrate_reads_the_trials_approaches_from_their_logs(tmp_path):
    """`graspexp ft-calibrate LOG...`: each approach a trial recorded, clean by its truth (the
    fingertips at most the slight push into the foam, nothing else touched); a trial without
    an approach is left out; a run made with the rule on and a file that is no log are
    one-line errors."""
    import subprocess
    import sys

    from graspexp.log import RunLog, TrialLog
    from graspexp.records import TrialRecord

    records = [
        _approach(0, 4.0, [], 0.0),
        _approach(1, 9.0, ["finger_left_pad/floor"], 0.006),  # the slight push: clean
        _approach(2, 30.0, ["finger_left_pad/floor"], 0.016),  # deeper: a ground collision
        _approach(3, 2.0, ["finger_left_plate/object_hull_0"], 0.0),  # the object brushed
        TrialRecord(outcome="e_p", reason="planner_no_path"),  # no approach
    ]
    log = tmp_path / "trials.mcap"
    off = {"platform": {"ft": {"force_threshold_n": 1e9, "torque_threshold_nm": 1e9}}}
    header = {"object": "knife", "mode": "initial", "seed": 0, "config": off}
    with RunLog(log, header, fsync_every_s=None) as w:
        for i, r in enumerate(records):
            w.write_trial(TrialLog(i), r)
    out = tmp_path / "peaks.json"
    r = subprocess.run([sys.executable, "-m", "graspexp.cli", "ft-calibrate", str(log), "--out",
                        str(out)], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "knife: 4 approaches, 2 clean (1 of them with fingers lightly in the foam)" in r.stdout
    data = json.loads(out.read_text())
    assert data["object"] == ["knife"] * 4 and data["clean"] == [True, True, False, False]
    assert data["peak_force_n"] == [4.0, 9.0, 30.0, 2.0]
    on = tmp_path / "on.mcap"  # a run under the rule: its approaches stop at its alarms
    with RunLog(on, {**header, "config": {"platform": {"ft": {"force_threshold_n": 26.74,
                                                               "torque_threshold_nm": 1e9}}}},
                fsync_every_s=None) as w:  # fmt: skip
        w.write_trial(TrialLog(0), records[0])
    r = subprocess.run([sys.executable, "-m", "graspexp.cli", "ft-calibrate", str(on)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2 and "free-motion rule on" in r.stderr
    bad = tmp_path / "notes.txt"
    bad.write_text("not a log\n")
    r = subprocess.run([sys.executable, "-m", "graspexp.cli", "ft-calibrate", str(bad)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().startswith("error: ") and len(r.stderr.strip().splitlines()) == 1
