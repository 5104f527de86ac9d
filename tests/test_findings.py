"""The findings of §5.3: the claims' verdicts on the paper's and on hand-made counts, the
planner workload, and the statistics the report cites (pose errors, resting poses, F/T
contacts)."""

import math

import numpy as np
import pytest

from graspexp import findings
from graspexp.records import PAPER_ROWS, TrialRecord
from graspexp.report import PAPER_COUNTS, Counts
from graspexp.se3 import Pose, axis_angle_to_quat, quat_mul


def paper():
    return {o: {r: Counts(*PAPER_COUNTS[o][r]) for r in PAPER_ROWS} for o in PAPER_COUNTS}


def verdicts(counts):
    return {c.key: c.verdict for c in findings.claims(counts)}


def test_the_papers_own_counts_reproduce_every_claim():
    cl = findings.claims(paper())
    assert {c.key: c.verdict for c in cl} == dict.fromkeys("abcde", findings.REPRODUCED)
    # the same statistic is printed for the paper and for graspexp
    assert all(c.paper == c.ours for c in cl if c.key != "d")
    assert cl[3].paper.startswith(cl[3].ours)  # (d) adds the paper's raw e_p ratio
    assert "mean ÷7.2 (raw e_p counts: mean ÷11.2)" in cl[3].paper
    # (e): the paper's means are its 42%, 52% and 61%
    assert "0.417 → 0.517, best-achievable 0.613" in cl[-1].ours


def test_hand_made_counts_give_the_expected_verdicts():
    flat = {o: {r: Counts(20, 40, 40) for r in PAPER_ROWS} for o in ("pan", "knife")}
    v = verdicts(flat)
    assert v["a"] == v["b"] == v["c"] == findings.NOT_REPRODUCED  # nothing changes
    assert v["d"] == findings.NOT_REPRODUCED and v["e"] == findings.NOT_REPRODUCED

    # empirical twice as good for the pan only: (a) partly
    c = paper()
    c["knife"]["empirical"] = c["knife"]["initial"]
    v = verdicts(c)
    assert v["a"] == findings.PARTLY
    # (c) fails where r_r gains more than r_rp: e_p unchanged, e_r shrinks
    c = paper()
    c["pan"]["initial"] = Counts(100, 400, 100)  # r_rp 1/6, r_r 1/5
    c["pan"]["empirical"] = Counts(100, 50, 550)  # r_rp 1/7, r_r 2/3
    v = verdicts(c)
    assert v["c"] == findings.PARTLY
    # (b): best-achievable better in r_rp only
    c = paper()
    for o in c:
        c[o]["best_achievable"] = Counts(50, 100, 0)  # r_rp 1/3 > ..., r_r 1/3 < empirical's
    assert verdicts(c)["b"] == findings.PARTLY


def test_workload_factor_and_its_bound():
    f, bound = findings.workload_factor(Counts(10, 5, 80), Counts(10, 5, 8))
    assert f == pytest.approx(10.0) and not bound
    f, bound = findings.workload_factor(Counts(10, 5, 80), Counts(5, 5, 0))
    assert bound and f == pytest.approx(8.0 * 5)
    assert findings.workload_factor(Counts(0, 5, 80), Counts(5, 5, 5)) == (None, False)
    # about ten times, for each object: reproduced; three times: partly
    ten = {o: {"initial": Counts(10, 10, 100), "empirical": Counts(10, 10, 10)} for o in "xy"}
    three = {o: {"initial": Counts(10, 10, 30), "empirical": Counts(10, 10, 10)} for o in "xy"}
    assert verdicts(ten)["d"] == findings.REPRODUCED
    assert verdicts(three)["d"] == findings.PARTLY


def test_missing_rows_are_not_measured():
    v = verdicts({"pan": {"initial": Counts(3, 4, 5)}})
    assert set(v.values()) == {findings.UNMEASURED}


def test_pose_errors_are_symmetry_invariant():
    q = axis_angle_to_quat(np.array([0, 0, 1.0]), 0.4)
    half = axis_angle_to_quat(np.array([0, 0, 1.0]), math.pi)
    small = axis_angle_to_quat(np.array([1.0, 0, 0]), 0.05)
    q_est = quat_mul(quat_mul(q, half), small)
    rec = TrialRecord(
        "s", "success", object_to_world_true=Pose(np.array([0.4, 0, 0]), q),
        object_to_world_estimated=Pose(np.array([0.4, 0.003, 0.004]), q_est),
    )  # fmt: skip
    none = findings.pose_errors([rec], [np.array([1.0, 0, 0, 0])])
    sym = findings.pose_errors([rec], [np.array([1.0, 0, 0, 0]), half])
    assert none[0, 0] == pytest.approx(0.005) and sym[0, 0] == pytest.approx(0.005)
    assert none[0, 1] > 3.0 and sym[0, 1] == pytest.approx(0.05, abs=1e-9)
    assert findings.pose_errors([TrialRecord("s", "success")], []).shape == (0, 2)


def test_trials_are_classed_by_the_resting_pose_they_found(pan):
    """A true pose is one of the object's stable poses turned about the vertical and moved:
    it is classed as that stable pose; a record without a true pose is -1."""
    from graspexp.stable_poses import stable_poses

    stable = stable_poses(pan)
    assert len(stable) >= 2
    rng = np.random.default_rng(2)
    records, expected = [], []
    for k, (pose, _prob) in enumerate(stable):
        for _ in range(3):
            yaw = axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), rng.uniform(0, 2 * math.pi))
            q = quat_mul(yaw, pose.quaternion)
            where = [rng.uniform(0.3, 0.6), rng.uniform(-0.2, 0.2), 0.01]
            records.append(
                TrialRecord("s", "success", object_to_world_true=Pose(np.array(where), q))
            )
            expected.append(k)
    records.append(TrialRecord("s", "success"))
    expected.append(-1)
    np.testing.assert_array_equal(findings.resting_classes(records, stable), expected)


def ft_records():
    """F/T collisions with the true contacts logged, and two trials of other kinds."""

    def ft(*contacts):
        return TrialRecord("e_r", "ft_collision", ft_collision={"true_contacts": list(contacts)})

    return [
        ft("finger_left_pad/floor", "finger_right_pad/floor"),
        ft("finger_left_pad/floor"),
        ft("finger_left_plate/object_hull_3", "finger_right_pad/floor"),
        ft("gripper_housing/floor", "finger_left_pad/floor"),
        ft(),
        TrialRecord("e_r", "void_grasp"),
        TrialRecord("s", "success"),
    ]


def test_ft_collisions_are_classed_by_what_truly_touched():
    recs = ft_records()
    assert [findings.ft_contact_class(r) for r in recs] == [
        "fingers in the foam only", "fingers in the foam only", "fingers on the object",
        "gripper body or arm", "nothing", None, None,
    ]  # fmt: skip
