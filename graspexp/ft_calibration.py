"""The free-motion F/T thresholds from a measured false-alarm rate: the peak low-passed residual
of collision-free approaches, and the thresholds that so many of them would exceed.

The approach (a planned path to the pre-grasp, then the straight line to the grasp; graspexp/
robot.py, `Robot.approach`) is the motion that the free-motion thresholds (`ft.force_threshold_n`,
`ft.torque_threshold_nm`) watch. The approaches measured are the trials' own: a trial records
its approach's peak residual (`TrialRecord.approach_peak`) and what truly touched on the way
(`truth['approach']`: the supervisor watching every check, supervisor.ContactWatch), so a run
with the free-motion rule out of the way (its thresholds at 1e9, so that each approach runs to
its end) measures approaches exactly as the trials make them: from the pose estimate, through
the planner's world, with the sensor's noise and filter. An approach is clean when nothing but
benign contacts touched during it (graspexp/audit.py, `benign`, outside the closing: the
fingers in the foam pushed at most `audit.SLIGHT_PUSH_M` into it, the paper's "push slightly
into the floor", §5.1; the object, or any other part, touched is a collision).
`graspexp ft-calibrate LOG.mcap...` reads such runs (assets/calibration/README.md).

The rule must also let the slight push itself through, the paper's grasp of a thin object
lying on the foam (§5.1): `slight_push_peaks` makes that approach, top-down onto the bare
floor with the TCP at the foam's surface (the fingertips, the pads' half-height below it,
`audit.SLIGHT_PUSH_M` in), across the drop area, and reads its peak residual. A push of both
fingertips flat into the foam reads more than most trials' approaches ever do (few end with
both fingertips that deep), so the sample alone would set the force threshold below it.

`rate_thresholds` sets the thresholds of a false-alarm rate, force and torque
sharing it (the closing rule's too): where the measured clean peaks exceed
each at no more than half the rate (at 1 in 1,000 of up to 2,000 clean approaches, the
largest: none would alarm); with fewer than 1 / rate clean approaches, at least where a fitted
tail says so too (peaks over threshold: above the 90th percentile, the excess follows a
generalized Pareto distribution, its shape and scale fitted by maximum likelihood; its
(1 - rate / 2) quantile). The shape is fitted, not assumed: the clean peaks have a heavy tail
(a finger dragged sideways through the foam within the slight push reads far more than one
pressed straight down), which an exponential tail would cut short.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from graspexp.audit import benign, thresholds_of_peaks
from graspexp.config import PlatformConfig
from graspexp.kinematics import TOP_DOWN
from graspexp.objects import load_object
from graspexp.records import TrialRecord
from graspexp.robot import Robot
from graspexp.scene import build_scene
from graspexp.se3 import Pose, axis_angle_to_quat, quat_mul
from graspexp.supervisor import ContactWatch, Supervisor

#: The tail is fitted above this quantile of the clean peaks (`tail_quantile`) ...
TAIL_FROM = 0.9
#: ... to at least this many peaks above it.
MIN_EXCESSES = 20


@dataclass(frozen=True)
class ApproachPeak:
    """One approach: the peak |force| (N) and |torque| (N m) of its low-passed residual,
    whether it was clean, the robot's true contacts during it ('robot_geom/other_geom'), the
    deepest push into the foam (m) and the largest total force (N) the floor pressed on robot
    parts with."""

    obj: str
    peak_force_n: float
    peak_torque_nm: float
    clean: bool
    contacts: tuple[str, ...]
    foam_depth_m: float
    floor_force_n: float


def approach_peaks(obj: str, records: Iterable[TrialRecord]) -> list[ApproachPeak]:
    """The approaches of `records` (trials of object `obj`) that recorded their peak and
    their truth, in the records' order."""
    out = []
    for r in records:
        seen = (r.truth or {}).get("approach")
        if r.approach_peak is None or seen is None:
            continue
        clean = benign(seen["contacts"], seen["foam_depth_m"], squeezing=False)
        out.append(ApproachPeak(obj, float(r.approach_peak["peak_force_n"]),
                                float(r.approach_peak["peak_torque_nm"]), clean,
                                tuple(seen["contacts"]), float(seen["foam_depth_m"]),
                                float(seen["floor_force_n"])))  # fmt: skip
    return out


@dataclass(frozen=True)
class SlightPush:
    """One slight-push approach: where (world x, y m, yaw rad of the closing line), its peak
    |force| (N) and |torque| (N m) of the low-passed residual, and how deep (m) the deepest
    finger part went into the foam."""

    x: float
    y: float
    yaw: float
    peak_force_n: float
    peak_torque_nm: float
    foam_depth_m: float


def slight_push_peaks(
    platform: PlatformConfig, grid: int = 3, yaws_deg: Sequence[float] = (0.0, 45.0, 90.0),
    seed: int = 0,
) -> list[SlightPush]:  # fmt: skip
    """The approach of a grasp of a thin object lying on the foam, top-down onto the bare
    floor, the TCP's target at the foam's surface (the fingertips SLIGHT_PUSH_M in), at the
    `grid` x `grid` points spanning the middle half of the drop area and each of `yaws_deg`,
    with the free-motion rule off (`Robot.approach`: from the pre-grasp, the approach line at
    the platform's speed; the sensor's noise from `seed`). The object lies far outside."""
    ft = platform.ft.model_copy(update={"force_threshold_n": 1e9, "torque_threshold_nm": 1e9})
    platform = platform.model_copy(update={"ft": ft})
    rng = np.random.default_rng(seed)
    scene = build_scene(load_object("pan"), platform)
    try:
        far = Pose(np.array([1.5, 1.5, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]))
        scene.reset(arm_q=np.asarray(platform.arm.home), object_pose=far)
        robot = Robot(scene, platform, rng=rng)
        supervisor = Supervisor(scene, robot)
        robot.hold(0.3)
        da = platform.drop_area
        out = []
        for x in np.linspace(*np.interp([0.25, 0.75], [0, 1], da.x), grid):
            for y in np.linspace(*np.interp([0.25, 0.75], [0, 1], da.y), grid):
                for yaw in np.radians(np.asarray(yaws_deg, float)):
                    turn = axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), yaw)
                    grasp = Pose(np.array([x, y, 0.0]), quat_mul(turn, TOP_DOWN))
                    line = robot.approach_line(grasp, scene.arm_q(), rng)
                    if line is None:
                        continue
                    robot.move_joints(line[0])
                    watch = ContactWatch(supervisor)
                    robot.watch = watch
                    try:
                        res = robot.approach(line[:1], line)
                    finally:
                        robot.watch = None
                    force, torque = res.peak_residual
                    out.append(SlightPush(float(x), float(y), float(yaw), force, torque,
                                          watch.foam_depth_m))  # fmt: skip
                    robot.move_joints(line[0])
        return out
    finally:
        scene.close()


def peaks_json(peaks: Iterable[ApproachPeak], pushes: Sequence[SlightPush] = ()) -> dict:
    """Approach peaks as JSON: lists of object, peak_force_n, peak_torque_nm, clean, contacts,
    foam_depth_m, floor_force_n; and 'slight_push': the pushes' fields, a list each."""
    peaks = list(peaks)
    keys = ("obj", "peak_force_n", "peak_torque_nm", "clean", "contacts", "foam_depth_m",
            "floor_force_n")  # fmt: skip
    out = {k: [getattr(p, k) for p in peaks] for k in keys}
    out["object"] = out.pop("obj")
    out["contacts"] = [list(c) for c in out["contacts"]]
    out["slight_push"] = {
        k: [getattr(p, k) for p in pushes] for k in SlightPush.__dataclass_fields__
    }
    return out


def tail_quantile(values: Sequence[float], rate: float, tail_from: float = TAIL_FROM) -> float:
    """The value that a share `rate` of the distribution of `values` exceeds: the empirical
    (1 - rate) quantile when rate >= 1 - tail_from; beyond it, the quantile of a generalized
    Pareto tail fitted above u, the `tail_from` quantile (peaks over threshold): the excesses
    over u follow GPD(xi, beta), shape and scale by maximum likelihood, and the quantile is
    u + beta / xi ((p_u / rate)^xi - 1), p_u = 1 - tail_from (u + beta ln(p_u / rate) as xi
    goes to 0, the exponential tail). At least MIN_EXCESSES values must lie above u."""
    x = np.asarray(values, float)
    if len(x) == 0:
        raise ValueError("no values to fit a tail to")
    if not 0.0 < rate < 1.0:
        raise ValueError(f"rate must lie in (0, 1), got {rate}")
    if rate >= 1.0 - tail_from:
        return float(np.quantile(x, 1.0 - rate))
    u = float(np.quantile(x, tail_from))
    excess = x[x > u] - u
    if len(excess) < MIN_EXCESSES:
        raise ValueError(f"{len(x)} values, {len(excess)} above the tail's start: its fit "
                         f"needs {MIN_EXCESSES} there")  # fmt: skip
    xi, _loc, beta = stats.genpareto.fit(excess, floc=0.0)
    return u + float(stats.genpareto.ppf(1.0 - rate / (1.0 - tail_from), xi, 0.0, beta))


def rate_thresholds(
    peaks: np.ndarray, clean: np.ndarray, false_alarm_rate: float
) -> tuple[float, float]:
    """The thresholds (force N, torque N m) of `false_alarm_rate` on the peak residuals (n, 2)
    of monitored motions (the approaches; the closings too, graspexp/audit.py), the rate split
    evenly between force and torque: the smallest at which the m clean motions measured meet
    the rate, each the (k + 1)-th largest clean peak, which k = floor(m rate / 2) of them
    exceed (k = 0, the largest, for 1 in 1,000 of up to 2,000); and with fewer than 1 / rate
    clean motions, where the sample cannot show the rate, no less than the `tail_quantile` at
    rate / 2 either: a generalized Pareto tail whose shape is fitted (the clean peaks of the
    trials' approaches have a heavy tail: a finger dragged sideways through the foam within
    the slight push)."""
    clean = np.asarray(clean, bool)
    if not clean.any():
        raise ValueError("no clean approach in these peaks")
    peaks = np.asarray(peaks, float)
    measured = thresholds_of_peaks(peaks, clean, false_alarm_rate)
    if clean.sum() * false_alarm_rate >= 1.0:
        return measured
    half = false_alarm_rate / 2.0
    tail = tail_quantile(peaks[clean, 0], half), tail_quantile(peaks[clean, 1], half)
    return max(measured[0], tail[0]), max(measured[1], tail[1])


def free_motion_thresholds(
    peaks: np.ndarray, clean: np.ndarray, pushes: Sequence[SlightPush], false_alarm_rate: float
) -> tuple[float, float]:
    """The free-motion thresholds (force N, torque N m): those of `false_alarm_rate` on the
    trials' approach peaks (n, 2) (`rate_thresholds`), raised where the slight
    push (`slight_push_peaks`) reads more, so that the rule lets the paper's slight push
    through."""
    force, torque = rate_thresholds(peaks, clean, false_alarm_rate)
    if pushes:
        force = max(force, max(p.peak_force_n for p in pushes))
        torque = max(torque, max(p.peak_torque_nm for p in pushes))
    return force, torque


def report_lines(
    peaks: Sequence[ApproachPeak],
    thresholds: tuple[float, float],
    pushes: Sequence[SlightPush] = (),
) -> list[str]:
    """The measurement as text: approaches and clean ones per object, the slight push's peak
    residuals (`pushes`), the free-motion thresholds of 1 false alarm in 100, 1,000 and 10,000
    clean approaches (`free_motion_thresholds`), and at each (and at `thresholds`, N and N m,
    the configured ones) the false alarms and detections on these approaches."""
    objects = sorted({p.obj for p in peaks})
    lines = []
    for o in objects:
        mine = [p for p in peaks if p.obj == o]
        touched = sum(1 for p in mine if p.clean and p.contacts)
        lines.append(f"{o}: {len(mine)} approaches, {sum(p.clean for p in mine)} clean "
                     f"({touched} of them with fingers lightly in the foam)")  # fmt: skip
    if not peaks or not any(p.clean for p in peaks):
        return [*lines, "no clean approach with its truth: nothing to set thresholds from"]
    arr = np.array([(p.peak_force_n, p.peak_torque_nm) for p in peaks], float).reshape(-1, 2)
    clean = np.array([p.clean for p in peaks], bool)
    c = arr[clean]
    lines.append(f"clean peaks: force max {c[:, 0].max():.3f} N, 99th percentile "
                 f"{np.quantile(c[:, 0], 0.99):.3f} N; torque max {c[:, 1].max():.4f} N m, "
                 f"99th percentile {np.quantile(c[:, 1], 0.99):.4f} N m")  # fmt: skip
    pairs = [("configured", tuple(thresholds))]
    if pushes:
        f = [p.peak_force_n for p in pushes]
        t = [p.peak_torque_nm for p in pushes]
        d = [1e3 * p.foam_depth_m for p in pushes]
        lines.append(f"slight push ({len(pushes)} approaches, {min(d):.1f}-{max(d):.1f} mm into "
                     f"the foam): force {min(f):.3f}-{max(f):.3f} N, torque {min(t):.4f}-"
                     f"{max(t):.4f} N m")  # fmt: skip
    for r in (1e-2, 1e-3, 1e-4):
        try:
            pairs.append((f"1 in {round(1 / r):,}", free_motion_thresholds(arr, clean, pushes, r)))
        except ValueError as exc:  # too few clean approaches for the tail's fit
            lines.append(f"  1 in {round(1 / r):,}: {exc}")
    for label, (f, t) in pairs:
        over = (arr[:, 0] > f) | (arr[:, 1] > t)
        lines.append(f"  {label:>12s}: {f:6.3f} N / {t:6.4f} N m: false alarms "
                     f"{int((over & clean).sum())} of {int(clean.sum())}, detections "
                     f"{int((over & ~clean).sum())} of {int((~clean).sum())}")  # fmt: skip
    return lines
