"""The discriminative model p(s | x) (graspexp/discriminative.py), its measurement, and the
discriminative row's plumbing (evaluate --discriminative, the report's section)."""

import itertools
import math

import numpy as np
import pytest

from graspexp import experiment
from graspexp.density import GraspDensity
from graspexp.discriminative import SuccessModel, auc, auc_interval, validation
from graspexp.errors import ConfigError, DensityError, GraspexpError
from graspexp.log import read_header, read_trials
from graspexp.records import TrialRecord
from graspexp.se3 import Pose, axis_angle_to_quat

UP = np.array([1.0, 0.0, 0.0, 0.0])
A = np.array([0.0, 0.10, 0.02])  # where the grasps succeed
B = np.array([0.0, -0.10, 0.02])  # where they fail, 0.2 m away


def record(position, outcome, k=0, quaternion=UP, worker=0):
    return TrialRecord(outcome=outcome, reason="r", worker=worker, worker_trial=k,
                       grasp_in_object=Pose(np.asarray(position, float), quaternion))  # fmt: skip


def trials(rng, n_a=20, n_b=30, outcome_b="e_r"):
    """n_a successes scattered 3 mm about A, n_b failures (outcome_b) about B."""
    recs = [record(A + rng.normal(0, 0.003, 3), "s", k) for k in range(n_a)]
    recs += [record(B + rng.normal(0, 0.003, 3), outcome_b, n_a + k) for k in range(n_b)]
    return recs


def test_p_s_x_is_high_at_the_successes_low_at_the_failures_and_the_base_rate_far_away():
    model = SuccessModel.from_records(trials(np.random.default_rng(0)))
    p = model.probability(np.stack([A, B, [0.5, 0.5, 0.5]]), np.tile(UP, (3, 1)))
    assert model.base_rate == pytest.approx(20 / 50)
    assert p[0] > 0.95 and p[1] < 0.02  # the pseudo-trial pulls both towards 0.4
    assert p[2] == pytest.approx(0.4, abs=1e-9)  # no trial near: the pseudo-trial's rate
    # eq. 16 with the pseudo-trial, computed from the two kernel densities directly
    ok = [r.grasp_in_object for r in trials(np.random.default_rng(0)) if r.outcome == "s"]
    s = GraspDensity([g.position for g in ok], [g.quaternion for g in ok])
    x = (A + np.array([0.004, 0.0, 0.0]))[None]
    f = model.failed
    a = s.peak_kernel_value
    s_x, f_x = 20 * s.evaluate(x, UP), 30 * f.evaluate(x, UP)
    want = (s_x + 0.4 * a) / (s_x + f_x + a)
    assert model.probability(x, UP[None])[0] == pytest.approx(float(want[0]), rel=1e-12)


def test_a_pose_where_successes_and_failures_mix_gets_their_ratio():
    rng = np.random.default_rng(1)
    mixed = [record(A + rng.normal(0, 0.001, 3), o, k)
             for k, o in enumerate(["s"] * 30 + ["e_r"] * 10)]  # fmt: skip
    p = SuccessModel.from_records(mixed).probability(A[None], UP[None])[0]
    assert p == pytest.approx(0.75, abs=0.02)  # 30 of 40, the pseudo-trial a small pull


def test_which_failures_count_is_the_choice_made():
    rng = np.random.default_rng(2)
    recs = trials(rng, outcome_b="e_p")  # B's failures are the planner's
    only_er = SuccessModel.from_records(recs, failures=("e_r",))
    both = SuccessModel.from_records(recs, failures=("e_r", "e_p"))
    assert only_er.failed is None and only_er.base_rate == 1.0
    assert len(both.failed) == 30
    assert both.probability(B[None], UP[None])[0] < 0.02
    assert only_er.probability(B[None], UP[None])[0] == 1.0  # no failure it counts, anywhere
    with pytest.raises(DensityError, match="failures"):
        SuccessModel.from_records(recs, failures=("s",))
    with pytest.raises(DensityError, match="at least one successful"):
        SuccessModel.from_records([r for r in recs if r.outcome != "s"])


def test_the_grasps_count_their_symmetric_images():
    group = [UP, np.array([0.0, 0.0, 0.0, 1.0])]  # the identity and the half turn about z
    model = SuccessModel.from_records(trials(np.random.default_rng(3)), symmetries=group)
    assert len(model.succeeded) == 40 and len(model.failed) == 60
    turned = axis_angle_to_quat(np.array([0, 0, 1.0]), math.pi)
    # The successes at A seen in the turned frame lie at B, turned: p there is p at A, while
    # without the images nothing is near (B's failures hold the other orientation).
    at_a = model.probability(A[None], UP[None])[0]
    assert at_a > 0.95
    assert model.probability(B[None], turned[None])[0] == pytest.approx(at_a, rel=1e-9)
    plain = SuccessModel.from_records(trials(np.random.default_rng(3)))
    assert plain.probability(B[None], turned[None])[0] == pytest.approx(0.4, abs=1e-9)


def test_a_model_file_reads_back_the_same_and_a_bad_one_is_one_line(tmp_path):
    model = SuccessModel.from_records(trials(np.random.default_rng(4)), failures=("e_r", "e_p"))
    path = model.save(tmp_path / "m.npz")
    back = SuccessModel.load(path)
    assert back.failures == ("e_r", "e_p")
    x = np.random.default_rng(5).normal(0, 0.1, (50, 3))
    q = np.tile(UP, (50, 1))
    assert np.array_equal(back.probability(x, q), model.probability(x, q))
    GraspDensity(A[None], UP[None]).save(tmp_path / "density.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    for bad, says in (("missing.npz", "no such"), ("density.npz", "not a graspexp success"),
                      ("junk.npz", "damaged")):  # fmt: skip
        with pytest.raises(DensityError, match=says):
            SuccessModel.load(tmp_path / bad)


def test_auc_is_the_share_of_pairs_a_success_scores_above_a_failure():
    rng = np.random.default_rng(6)
    scores = rng.integers(0, 6, 40).astype(float)  # many ties
    positive = rng.random(40) < 0.4
    pairs = [(1.0 if a > b else 0.5 if a == b else 0.0)
             for (a, pa), (b, pb) in itertools.product(zip(scores, positive, strict=True), repeat=2)
             if pa and not pb]  # fmt: skip
    assert auc(scores, positive) == pytest.approx(np.mean(pairs), abs=1e-12)
    assert auc([0.1, 0.2, 0.9], [False, False, True]) == 1.0
    assert auc([0.9, 0.2], [False, True]) == 0.0
    assert auc([0.3, 0.4], [True, True]) is None
    lo, hi = auc_interval(0.8, 50, 50)
    assert lo < 0.8 < hi and hi - lo < 0.2
    assert auc_interval(0.8, 500, 500)[1] - auc_interval(0.8, 500, 500)[0] < hi - lo


def test_validation_scores_another_rows_trials_against_the_classes_named():
    rng = np.random.default_rng(7)
    model = SuccessModel.from_records(trials(rng, outcome_b="e_r"))
    held_out = [*trials(rng, 5, 5, "e_r"), record(A, "e_p", 99)]
    v = validation(model, held_out, ("e_r",))
    assert (v.auc, v.successes, v.failures) == (1.0, 5, 5)
    both = validation(model, held_out, ("e_r", "e_p"))
    assert both.failures == 6 and both.auc < 1.0  # the E_p at A scores like a success


# --------------------------------------------------------------------------- the row


def _learned(tmp_path):
    from tests.test_reproduce import make_fake

    out = tmp_path / "out"
    experiment.learn("pan", out=out, seed=3, workers=1, successes=4, progress=False,
                     runner=make_fake)  # fmt: skip
    return out, make_fake


def test_evaluate_discriminative_learns_p_s_x_from_the_initial_row_and_logs_it(tmp_path):
    out, fake = _learned(tmp_path)
    summary = experiment.evaluate("pan", discriminative=True, out=out, seed=4, workers=1,
                                  successes=3, progress=False, runner=fake)  # fmt: skip
    assert summary["mode"] == "discriminative" and summary["s"] == 3
    header = read_header(summary["log_path"])
    path = experiment.success_model_path(out, ("e_r",))
    assert header["success_model"] == str(path) and path.is_file()
    assert {r.mode for r in read_trials(summary["log_path"])} == {"discriminative"}
    model = SuccessModel.load(path)
    initial = read_trials(out / "initial" / experiment.LOG_NAME)
    assert len(model.succeeded) == sum(r.outcome == "s" for r in initial)  # the pan: no symmetry
    assert len(model.failed) == sum(r.outcome == "e_r" for r in initial)
    # the other failure classes: a file of their own
    from graspexp.config import load_experiment

    both = load_experiment(None, ["discriminative.failures=[e_r,e_p]"])
    other = experiment.ensure_success_model("pan", out, both)
    assert other == experiment.success_model_path(out, ("e_r", "e_p")) != path
    failed = sum(r.outcome in ("e_r", "e_p") for r in initial)
    assert len(SuccessModel.load(other).failed) == failed


def test_evaluate_discriminative_refuses_what_it_cannot_do(tmp_path):
    out, fake = _learned(tmp_path)
    with pytest.raises(ConfigError, match="one at a time"):
        experiment.evaluate("pan", discriminative=True, best_achievable=True, out=out,
                            runner=fake)  # fmt: skip
    with pytest.raises(ConfigError, match="--trials"):
        experiment.evaluate("pan", discriminative=True, trials=3, out=out, runner=fake)
    (out / "initial" / experiment.LOG_NAME).unlink()
    with pytest.raises(GraspexpError, match="no initial row"):
        experiment.evaluate("pan", discriminative=True, out=out, runner=fake)
    with pytest.raises(ConfigError, match="success model"):
        experiment.RunSpec(object="pan", mode="discriminative", run_dir=out, density_path=None,
                           seed=0, workers=1, max_trials=5, successes=1)  # fmt: skip
