"""What a trial is, once: its outcome classes, the run modes, and the typed trial record that
the trial writes, the log stores and the learner and the report read (paper §5.1, §5.2).

A record travels as a `TrialRecord`; the log stores it as JSON (`to_json`, `from_json`) on
`/graspexp/trial` (graspexp/log/schema.py describes the stored form). Poses are `se3.Pose`
(position (3,) m, quaternion (4,) w, x, y, z), stored as {position, quaternion}.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

import numpy as np

from graspexp.se3 import Pose

#: The paper's outcome classes: success, robot error (E_r), planner error (E_p), not counted.
Outcome = Literal["s", "e_r", "e_p", "ignored"]
#: The rows of a run: Figure 15's (trials drawn from the initial density, from the empirical
#: density, and the best reachable grasp of the empirical density), then graspexp's own, the
#: paper's future work of §4.5: the empirical density's samples chosen by a discriminative
#: model learned from the initial row's successes and failures (graspexp/discriminative.py).
Mode = Literal["initial", "empirical", "best_achievable", "discriminative"]

OUTCOMES: tuple[Outcome, ...] = get_args(Outcome)
MODES: tuple[Mode, ...] = get_args(Mode)
#: The rows of the paper's Figure 15 (its table and claims); MODES adds graspexp's.
PAPER_ROWS: tuple[Mode, ...] = ("initial", "empirical", "best_achievable")
#: The classes counted in the rates (r_rp = s / (s + e_r + e_p), eq. 17).
COUNTED: tuple[Outcome, ...] = ("s", "e_r", "e_p")
#: The record's pose fields, each a Pose or None.
POSE_FIELDS = (
    "grasp_in_object",
    "grasp_in_world",
    "object_to_world_true",
    "object_to_world_estimated",
)


class RecordError(ValueError):
    """A trial record that is not one: names the field and what was expected."""


def pose_to_json(pose: Pose | None) -> dict | None:
    """{position: [x, y, z], quaternion: [w, x, y, z]} of a Pose, or None."""
    if pose is None:
        return None
    return {
        "position": np.asarray(pose.position, dtype=float).reshape(3).tolist(),
        "quaternion": np.asarray(pose.quaternion, dtype=float).reshape(4).tolist(),
    }


def pose_from_json(d: Mapping | None, name: str = "pose") -> Pose | None:
    """The Pose of {position, quaternion} as stored (not renormalized), or None."""
    if d is None:
        return None
    try:
        p = np.asarray(d["position"], dtype=float)
        q = np.asarray(d["quaternion"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise RecordError(f"trial record: {name} must be {{position, quaternion}}") from None
    if p.shape != (3,) or q.shape != (4,):
        raise RecordError(f"trial record: {name} needs a position (3,) and a quaternion (4,)")
    return Pose(p, q)


def _check_pose(name: str, pose: Pose | None) -> None:
    """RecordError unless pose is None or a finite position (3,) with a unit quaternion (4,)."""
    if pose is None:
        return
    if not isinstance(pose, Pose):
        raise RecordError(f"trial record {name}: expected a Pose, got {type(pose).__name__}")
    p, q = np.asarray(pose.position, dtype=float), np.asarray(pose.quaternion, dtype=float)
    if p.size != 3 or q.size != 4 or not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise RecordError(f"trial record {name}: position (3,) and quaternion (4,) must be finite")
    if abs(float(np.sqrt(q.ravel() @ q.ravel())) - 1.0) > 1e-6:
        raise RecordError(f"trial record {name}: quaternion (w, x, y, z) is not unit")


@dataclass(frozen=True)
class Timing:
    """Wall-clock seconds a trial spent in physics, perception and planning."""

    physics_s: float = 0.0
    perception_s: float = 0.0
    planning_s: float = 0.0


@dataclass(frozen=True)
class PlanSummary:
    """What the planner answered (planner.PlanResult without the path): status, where it was
    rejected (None when ok), wall time (s), validity checks made, waypoints of the path."""

    status: str
    where: str | None
    planning_s: float
    checks: int
    waypoints: int | None


@dataclass(frozen=True, eq=False)
class TrialRecord:
    """One grasp trial as logged.

    Identity: trial (index in the run's log, in the order trials finished), mode, seed (of the
    trial's rng), worker and worker_trial (which simulated robot, its k-th trial).
    Result: outcome (paper §5.1 class), reason (the FSM terminal's), path (FSM states).
    Grasp: grasp_in_object, grasp_in_world (the grasp aligned with the estimate), the
    density's value there. Poses: object_to_world_true (the supervisor's, when the stereo
    pair was taken), object_to_world_estimated (the estimate the grasp was aligned with).
    Time: sim_s (simulated duration, s), t_start_s (run clock at the start, s), wall_s and
    timing (wall clock). The rest is what happened on the way, None when it did not: plan,
    payload_mass (kg, weighed after the lift), candidate_rank (best-achievable), settled
    (the dropped object came to rest), and the JSON detail of perception, supervisor (what the
    supervisor saw), ft_collision (the residual and the true contacts), approach_peak (the
    approach's peak low-passed residual, as the free-motion rule read it: peak_force_n,
    peak_torque_nm), closing (the peak closing residual, the squeeze removed: likewise),
    truth (what truly touched during the approach, 'approach': supervisor.ContactWatch;
    what held the object as the fingers stopped closing, 'close', and after the lift's check,
    'lift': supervisor.Supervisor.grip_truth; graspexp/audit.py reads it) and
    supervisor_moves_object (why the supervisor moved the object after this trial).
    """

    outcome: Outcome
    reason: str
    mode: Mode = "initial"
    seed: int = 0
    trial: int = 0
    worker: int = 0
    worker_trial: int = 0
    path: tuple[str, ...] = ()
    grasp_in_object: Pose | None = None
    grasp_in_world: Pose | None = None
    object_to_world_true: Pose | None = None
    object_to_world_estimated: Pose | None = None
    density_value: float | None = None
    plan: PlanSummary | None = None
    payload_mass: float | None = None
    sim_s: float = 0.0
    t_start_s: float = 0.0
    wall_s: float = 0.0
    timing: Timing = Timing()
    candidate_rank: int | None = None
    settled: bool | None = None
    perception: Mapping[str, Any] | None = None
    supervisor: Mapping[str, Any] | None = None
    ft_collision: Mapping[str, Any] | None = None
    approach_peak: Mapping[str, Any] | None = None
    closing: Mapping[str, Any] | None = None
    truth: Mapping[str, Any] | None = None
    supervisor_moves_object: str | None = None

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise RecordError(f"trial record: outcome {self.outcome!r} is not one of {OUTCOMES}")
        if self.mode not in MODES:
            raise RecordError(f"trial record: mode {self.mode!r} is not one of {MODES}")
        if not isinstance(self.reason, str) or not self.reason:
            raise RecordError("trial record: reason must be a non-empty string")
        for name in ("trial", "worker", "worker_trial", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise RecordError(f"trial record: {name} must be an integer >= 0, got {value!r}")
        if self.wall_s < 0 or self.sim_s < 0:
            raise RecordError("trial record: wall_s and sim_s must be durations >= 0")
        for name in POSE_FIELDS:
            _check_pose(name, getattr(self, name))

    def __eq__(self, other: object) -> bool:
        """Records are equal when their stored forms are (poses hold arrays)."""
        if not isinstance(other, TrialRecord):
            return NotImplemented
        return self.to_json() == other.to_json()

    __hash__ = None  # type: ignore[assignment]

    @property
    def counted(self) -> bool:
        """Whether the trial counts in the rates (s, e_r or e_p)."""
        return self.outcome in COUNTED

    def to_json(self) -> dict[str, Any]:
        """The stored form: every field, but the optional events only when they happened."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _EVENTS and value is None:
                continue
            if f.name in POSE_FIELDS:
                value = pose_to_json(value)
            elif isinstance(value, Timing | PlanSummary):
                value = {k.name: getattr(value, k.name) for k in fields(value)}
            elif f.name == "path":
                value = list(value)
            out[f.name] = value
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> TrialRecord:
        """The record of its stored form; RecordError naming an unknown or bad field."""
        known = {f.name for f in fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise RecordError(f"trial record: unknown field(s) {extra}")
        kw = dict(d)
        for name in POSE_FIELDS:
            if name in kw:
                kw[name] = pose_from_json(kw[name], name)
        if kw.get("plan") is not None:
            kw["plan"] = PlanSummary(**kw["plan"])
        if "timing" in kw:
            kw["timing"] = Timing(**(kw["timing"] or {}))
        if "path" in kw:
            kw["path"] = tuple(kw["path"])
        try:
            return cls(**kw)
        except TypeError as exc:
            raise RecordError(f"trial record: {exc}") from None


_EVENTS = frozenset(
    {"candidate_rank", "settled", "perception", "supervisor", "ft_collision", "approach_peak",
     "closing", "truth", "supervisor_moves_object"}
)  # fmt: skip
