"""The trial record: its stored form read back equal, what it refuses, and the events it
stores only when they happened."""

from __future__ import annotations

import numpy as np
import pytest

from graspexp.records import (
    COUNTED,
    MODES,
    OUTCOMES,
    PAPER_ROWS,
    PlanSummary,
    RecordError,
    Timing,
    TrialRecord,
)
from graspexp.se3 import Pose, random_quaternions


def full_record(rng) -> TrialRecord:
    q = random_quaternions(2, rng)
    return TrialRecord(
        outcome="e_r", reason="ft_collision", mode="best_achievable", seed=2**62 + 3, trial=4,
        worker=1, worker_trial=2, path=("estimate_pose", "sample_grasp", "ft_collision"),
        grasp_in_object=Pose(rng.normal(size=3), q[0]), grasp_in_world=Pose(np.ones(3), q[1]),
        object_to_world_true=Pose(np.zeros(3), q[1]), object_to_world_estimated=None,
        density_value=12.5, plan=PlanSummary("ok", None, 0.01, 167, 2), payload_mass=None,
        sim_s=3.25, t_start_s=10.0, wall_s=0.2, timing=Timing(0.1, 0.05, 0.01),
        candidate_rank=3, settled=True, perception={"tracked": True},
        supervisor={"moved": True, "contacts": ["link6/object_hull_0"]},
        ft_collision={"time": 1.0, "true_contacts": []}, supervisor_moves_object="out of reach",
    )  # fmt: skip


def test_the_stored_form_reads_back_equal():
    rec = full_record(np.random.default_rng(0))
    back = TrialRecord.from_json(rec.to_json())
    assert back == rec and back.to_json() == rec.to_json()
    np.testing.assert_array_equal(back.grasp_in_object.position, rec.grasp_in_object.position)
    assert back.plan == rec.plan and back.timing == rec.timing and back.path == rec.path
    other = TrialRecord.from_json({**rec.to_json(), "density_value": 12.5000001})
    assert other != rec


def test_events_are_stored_only_when_they_happened():
    plain = TrialRecord("ignored", "no_ik").to_json()
    for event in ("candidate_rank", "settled", "perception", "supervisor", "ft_collision",
                  "supervisor_moves_object"):  # fmt: skip
        assert event not in plain
    for always in ("grasp_in_object", "object_to_world_estimated", "density_value", "plan"):
        assert plain[always] is None
    assert plain["timing"] == {"physics_s": 0.0, "perception_s": 0.0, "planning_s": 0.0}


def test_classes_are_defined_once():
    assert OUTCOMES == ("s", "e_r", "e_p", "ignored")
    assert MODES == ("initial", "empirical", "best_achievable", "discriminative")
    assert PAPER_ROWS == MODES[:3]  # Figure 15's rows; graspexp's own after them
    assert COUNTED == ("s", "e_r", "e_p")
    assert [TrialRecord(o, "r").counted for o in OUTCOMES] == [True, True, True, False]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"outcome": "win"}, "outcome 'win' is not one of"),
        ({"mode": "x"}, "mode 'x' is not one of"),
        ({"reason": ""}, "reason must be a non-empty string"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"trial": True}, "trial must be an integer >= 0"),
        ({"wall_s": -1.0}, "wall_s and sim_s must be durations"),
        ({"grasp_in_world": Pose(np.array([0, 0, np.inf]), np.eye(4)[0])}, "must be finite"),
        ({"grasp_in_world": Pose(np.zeros(3), np.array([1, 0, 0]))}, "must be finite"),
        ({"grasp_in_world": Pose(np.zeros(3), np.array([1, 0, 0, 0.01]))}, "is not unit"),
        ({"grasp_in_world": {"position": [0, 0, 0]}}, "expected a Pose"),
    ],
)
def test_bad_records_are_refused_naming_the_field(change, message):
    with pytest.raises(RecordError, match=message):
        TrialRecord(**{"outcome": "s", "reason": "success", **change})


def test_bad_stored_forms_are_refused_naming_the_field():
    good = TrialRecord("s", "success").to_json()
    with pytest.raises(RecordError, match=r"unknown field\(s\) \['extra_note'\]"):
        TrialRecord.from_json({**good, "extra_note": 1})
    with pytest.raises(RecordError, match="grasp_in_object must be"):
        TrialRecord.from_json({**good, "grasp_in_object": "pose"})
    with pytest.raises(RecordError, match="grasp_in_object needs a position"):
        TrialRecord.from_json(
            {**good, "grasp_in_object": {"position": [0, 0], "quaternion": [1, 0, 0, 0]}}
        )
    with pytest.raises(RecordError, match="missing"):
        TrialRecord.from_json({"outcome": "s"})
