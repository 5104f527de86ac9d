"""One grasp trial (paper §5.1): the state handlers the FSM of configs/fsm.yaml calls.

estimate pose -> sample (or choose) a grasp -> plan -> approach -> close -> lift -> drop.

`GraspTrials` is the TrialRunner of graspexp/experiment.py: one simulated robot with its scene,
planner, perception and density, running trials one after another. It keeps the chain's state
between trials: the latest pose estimate, and the state the next trial starts at (the FSM
table's `restart`), so that after a planner rejection the next trial samples a new grasp on the
same estimate, and after an error that may have moved the object it estimates anew.

What the robot knows: the images (pose estimate), its joint encoders, the F/T sensor, the
finger gap. What only the supervisor knows (ground truth): the object's true pose and the true
contacts; the supervisor uses them to report collisions the robot missed, and to re-place the
object when it lands out of reach or out of view, or when no grasp could be executed for a long
streak of trials (MAX_NO_IK_STREAK, MAX_IDLE_STREAK). The physics also says when the object
has come to rest, which decides only how long the robot waits before it takes its images.
Nothing of it reaches the estimate, the density or the planner.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import mujoco
import numpy as np

from graspexp.config import ExperimentConfig, PlatformConfig
from graspexp.density import GraspDensity
from graspexp.fsm import StateMachine
from graspexp.log import TrialLog
from graspexp.planner import Planner, PlanResult
from graspexp.robot import PrimitiveResult, Robot, robot_contacts
from graspexp.se3 import Pose, quat_angle

if TYPE_CHECKING:
    from graspexp.vision.pose import PoseEstimate

#: A grasp on an object lying still that moves it more than this before the fingers close was a
#: collision (the supervisor saw the gripper knock the object).
SUPERVISOR_SHIFT_M = 0.010
SUPERVISOR_TURN_RAD = np.radians(8.0)
#: After this many trials in a row without an inverse-kinematics solution the supervisor moves
#: the object (it lies out of the arm's reach for the density's grasps).
MAX_NO_IK_STREAK = 25
#: After this many trials in a row in which no grasp was executed (each was out of reach or
#: rejected by the planner) the supervisor moves the object: it lies where the density offers
#: no grasp the robot can try, and nothing else would ever move it. (In the pan's initial row
#: about one trial in nine executes a grasp, so 200 idle trials in a row do not happen by
#: chance in a pose that has executable grasps.)
MAX_IDLE_STREAK = 200
#: A new stereo pair shows an unchanged scene when at most UNCHANGED_PIXELS pixels of each image
#: differ from the pair of the standing estimate by more than UNCHANGED_LEVELS (of 255) in a
#: colour channel; the estimate then stands. (Re-rendering an unchanged scene changes no pixel
#: by more than 1 level; moving the object by 0.1 mm changes about 40 by more than 8.)
UNCHANGED_LEVELS = 8
UNCHANGED_PIXELS = 4


@dataclass
class TrialContext:
    """What one trial knows as it runs through the states."""

    tlog: TrialLog
    rng: np.random.Generator
    t0: float  # simulated time (s) at the trial's start
    grasp_in_object: Pose | None = None
    grasp_in_world: Pose | None = None
    density_value: float | None = None
    approach: np.ndarray | None = None  # (k, 6) joint waypoints pre-grasp -> grasp
    plan: PlanResult | None = None
    object_before_close: Pose | None = None
    object_true: Pose | None = None  # the true pose when the trial's stereo pair was taken
    payload_mass: float | None = None
    events: dict = field(default_factory=dict)
    timing: dict = field(
        default_factory=lambda: {"physics_s": 0.0, "perception_s": 0.0, "planning_s": 0.0}
    )


class GraspTrials:
    """A simulated robot playing with one object (a TrialRunner).

    spec: the experiment's RunSpec (object, mode, density path, config dict).
    """

    def __init__(self, spec, worker: int = 0, *, perception=None) -> None:
        from graspexp.objects import load_object
        from graspexp.scene import build_scene

        cfg = spec.config
        self.cfg = ExperimentConfig.model_validate(cfg["experiment"])
        self.platform = PlatformConfig.model_validate(cfg["platform"])
        self.fsm = StateMachine.from_yaml(cfg["fsm"])
        self.mode = spec.mode
        self.obj = load_object(spec.object)
        self.scene = build_scene(self.obj, self.platform)
        self.robot = Robot(self.scene, self.platform)
        pc = self.cfg.planner
        self.planner = Planner(
            self.scene.model,
            floor_drop=pc.floor_drop_mm / 1000.0,
            finger_opening=self.platform.gripper.max_opening / 2.0,
            resolution=pc.resolution,
            max_checks=pc.max_checks,
            simplify_checks=pc.simplify_checks,
        )
        self._perception = perception
        self._fk_data = mujoco.MjData(self.scene.model)
        geom_bodies = self.scene.model.geom_bodyid[self.scene.ids.robot_geoms]
        self._link_bodies = np.array(sorted({int(b) for b in geom_bodies}))
        self._link_names = [self.scene.model.body(int(b)).name for b in self._link_bodies]
        self.density = GraspDensity.load(spec.density_path)
        self.start = self.fsm.initial
        self.relocate = True
        self.estimate: Pose | None = None
        # The standing estimate (a good PoseEstimate) and the stereo pair it came from.
        self._seen: tuple[np.ndarray, np.ndarray, PoseEstimate] | None = None
        self.no_ik_streak = 0
        self.idle_streak = 0
        self.handlers = {
            "estimate_pose": self.estimate_pose,
            "sample_grasp": self.sample_grasp,
            "plan": self.plan,
            "approach": self.approach,
            "close": self.close_fingers,
            "lift": self.lift,
            "drop": self.drop,
        }

    # -- the runner's interface -------------------------------------------------------------

    def run(self, tlog: TrialLog, seed: int) -> dict:
        rng = np.random.default_rng(seed)
        self.robot.rng = rng
        d = self.scene.data
        wall0 = time.perf_counter()
        ctx = TrialContext(tlog=tlog, rng=rng, t0=float(d.time))
        if self.relocate:  # the supervisor drops the object at a new random pose
            t = time.perf_counter()
            placed = self.robot.drop_object_randomly(rng)
            ctx.timing["physics_s"] += time.perf_counter() - t
            if not placed.ok:
                now = float(d.time) - ctx.t0
                tlog.text(now, f"supervisor could not place the object: {placed.reasons}", 3)
            self.start = self.fsm.initial
            self.relocate = False
        self._supervisor_relocates = False
        true_start = self.scene.object_pose()
        result = self.fsm.run(
            self.handlers,
            ctx,
            start=self.start,
            on_transition=tlog.on_transition,
            clock=lambda: float(d.time) - ctx.t0,
        )
        estimate_used = self.estimate
        self.start = result.restart
        self.relocate = result.relocate or self._supervisor_relocates
        self.no_ik_streak = self.no_ik_streak + 1 if result.reason == "no_ik" else 0
        # No grasp executed: rejected by the planner (E_p) or out of reach.
        idle = result.outcome == "e_p" or result.reason == "no_ik"
        self.idle_streak = self.idle_streak + 1 if idle else 0
        if not self.relocate and (
            self.no_ik_streak >= MAX_NO_IK_STREAK or self.idle_streak >= MAX_IDLE_STREAK
        ):
            why = "out of reach" if self.no_ik_streak >= MAX_NO_IK_STREAK else "no executable grasp"
            ctx.events["supervisor_moves_object"] = why
            tlog.text(float(d.time) - ctx.t0, f"the supervisor moves the object ({why})", 2)
            self.relocate = True
        if self.relocate:
            self.no_ik_streak = self.idle_streak = 0
        if self.relocate or "drop" in result.path:  # the object lands anywhere: no prior
            self._seen = None
        if result.restart == self.fsm.initial or self.relocate:
            self.estimate = None
        record = {
            "outcome": result.outcome,
            "reason": result.reason,
            "path": list(result.path),
            "grasp_in_object": ctx.grasp_in_object,
            "grasp_in_world": ctx.grasp_in_world,
            "object_to_world_true": true_start if ctx.object_true is None else ctx.object_true,
            "object_to_world_estimated": estimate_used,
            "density_value": ctx.density_value,
            "plan": None if ctx.plan is None else ctx.plan.to_dict(),
            "payload_mass": ctx.payload_mass,
            "sim_s": float(d.time) - ctx.t0,
            "timing": ctx.timing,
            "wall_s": time.perf_counter() - wall0,
            **ctx.events,
        }
        return record

    def prepare(self) -> None:
        """Build now what the first trial would otherwise build: the renderer and the visual
        model of perception, and the density's search index. (One-time start-up, so that a
        trial's wall time is the cost of the trial.)"""
        self.perception.estimator  # noqa: B018
        self.density.cutoff_radius  # noqa: B018

    def shutdown(self) -> None:
        """Free the renderer and the scene."""
        if self._perception is not None:
            self._perception.close()
        self.scene.close()

    # -- helpers ------------------------------------------------------------------------------

    def _do(self, ctx: TrialContext, primitive, *args, **kwargs) -> PrimitiveResult:
        """Run a robot primitive, log its samples, count its time as physics. After an F/T
        collision, what truly touched (ground truth, for the log only) is recorded."""
        t = time.perf_counter()
        res = primitive(*args, **kwargs)
        ctx.timing["physics_s"] += time.perf_counter() - t
        self._log_samples(ctx, res)
        if res.collision is not None:
            ctx.events["ft_collision"] = {
                **res.collision.to_dict(),
                "true_contacts": sorted(
                    {f"{c.robot_geom}/{c.other_geom}" for c in
                     robot_contacts(self.scene, include_pads_on_object=True)}
                ),
            }  # fmt: skip
        return res

    def _log_samples(self, ctx: TrialContext, res: PrimitiveResult) -> None:
        s = res.samples
        period = self.cfg.log.sample_period_s
        last = -np.inf
        keep = []
        for i, ti in enumerate(s.t.tolist()):  # at most one sample per period
            t = ti - ctx.t0
            if t - last >= period - 1e-9:
                keep.append(i)
                last = t
        if keep:
            n = len(self._link_bodies)
            pos, quat = np.empty((len(keep), n, 3)), np.empty((len(keep), n, 4))
            for j, i in enumerate(keep):
                pos[j], quat[j] = self._link_poses(s.q[i], float(s.gap[i]))
            ctx.tlog.samples(s.t[keep] - ctx.t0, s.q[keep], s.ft[keep], s.residual[keep],
                             s.gap[keep], self._link_names, pos, quat)  # fmt: skip
        now = float(self.scene.data.time) - ctx.t0
        ctx.tlog.frames(now, {"object": self.scene.object_pose()})
        if res.collision is not None:
            t = float(res.collision.time) - ctx.t0
            ctx.tlog.text(t, f"F/T collision during {res.primitive}", 3)

    def _link_poses(self, q: np.ndarray, gap: float) -> tuple[np.ndarray, np.ndarray]:
        """World positions (n, 3) and quaternions (n, 4) of the robot's bodies (in the order
        of `_link_names`) at arm joints q (6,) and finger gap (m)."""
        m, d, ids = self.scene.model, self._fk_data, self.scene.ids
        d.qpos[ids.arm_qpos] = q
        d.qpos[ids.finger_qpos] = gap / 2.0
        mujoco.mj_kinematics(m, d)
        return d.xpos[self._link_bodies], d.xquat[self._link_bodies]

    # -- the states -------------------------------------------------------------------------

    @property
    def perception(self):
        """The stereo pose estimator (built on first use: it loads the visual model)."""
        if self._perception is None:
            from graspexp.vision.perception import Perception

            self._perception = Perception(self.obj, self.scene)
        return self._perception

    def estimate_pose(self, ctx: TrialContext) -> str:
        """Open the fingers (a slipped object may still hang in them), park the arm out of
        view, wait until the scene is still, take a stereo pair, estimate the object's pose.
        (The wait ends when the physics says the object is at rest, as a robot watching its
        images for motion would; nothing of the object's state reaches the estimate.) When the
        pair shows the scene of the standing estimate unchanged (an error that did not move
        the object), that estimate stands (the robot's own change detection, images only).
        When it changed (a push), the standing estimate is the prior that perception tries
        before its hypothesis search (see `PoseEstimator.estimate`). After a drop there is no
        standing estimate."""
        if self.scene.finger_gap() < self.platform.gripper.max_opening - 0.001:
            self._do(ctx, self.robot.open_gripper)  # let go of what the fingers may still hold
        self._do(ctx, self.robot.park)
        t = time.perf_counter()
        self.robot.settle()  # wait for the scene to be still (a pushed object may still move)
        ctx.timing["physics_s"] += time.perf_counter() - t
        ctx.object_true = self.scene.object_pose()  # the supervisor's, for the record
        t = time.perf_counter()
        left, right = self.perception.camera.render(self.scene.data)
        seen = self._seen
        if seen is not None and _unchanged(seen[0], left) and _unchanged(seen[1], right):
            est = seen[2]
            ctx.events["perception"] = {"unchanged_scene": True}
        else:  # the standing estimate, if any, is tried first (a push moves little)
            view = self.perception.view(left, right)
            prior = seen[2] if seen is not None and self.cfg.perception.track else None
            est = self.perception.estimate_view(view, ctx.rng, prior)
            if est.tracked:
                ctx.events["perception"] = {"tracked": True}
        est_pose, failure = (est.pose, None) if est.ok else (None, est.reason)
        ctx.timing["perception_s"] += time.perf_counter() - t
        now = float(self.scene.data.time) - ctx.t0
        if self.cfg.log.images:
            ctx.tlog.image(now, "stereo_left", left)
            ctx.tlog.image(now, "stereo_right", right)
        if failure is not None:
            ctx.events["perception"] = {"reason": failure}
            self.estimate, self._seen = None, None
            return "failed"
        self.estimate, self._seen = est_pose, (left, right, est)
        ctx.tlog.pose(now, "object_estimated", est_pose)
        ctx.tlog.pose(now, "object_true", ctx.object_true)
        return "ok"

    def _grasp_candidates(self, n: int, rng: np.random.Generator):
        positions, quats = self.density.sample(n, rng)
        values = self.density.evaluate(positions, quats)
        return positions, quats, np.atleast_1d(values)

    def _ik_approach(self, grasp_in_world: Pose, rng: np.random.Generator):
        """Joint waypoints of the straight approach pre-grasp -> grasp, or None (no IK)."""
        dist = self.platform.motion.pregrasp_distance
        pre = grasp_in_world @ Pose(np.array([0.0, 0.0, -dist]), np.array([1.0, 0, 0, 0]))
        sol = self.robot.kin.solve(pre, self.scene.arm_q(), rng)
        if sol is None:
            return None
        return self.robot.kin.line(sol.q, grasp_in_world, self.platform.motion.line_step)

    def sample_grasp(self, ctx: TrialContext) -> str:
        """A grasp from the density aligned with the estimate; in best-achievable mode the
        first of `candidates` samples, in decreasing density order, that the arm can reach:
        an IK solution for the pre-grasp and the straight approach, and a path to it in the
        planner's world without the object (robot and floor). The plan state then checks it
        against the object too (paper §5.2: grasps are submitted to the planner in order)."""
        est = self.estimate
        if self.mode != "best_achievable":
            p, q, v = self._grasp_candidates(1, ctx.rng)
            order = [0]
        else:
            p, q, v = self._grasp_candidates(self.cfg.best_achievable.candidates, ctx.rng)
            order = np.argsort(-v, kind="stable")
        t = time.perf_counter()
        try:
            for rank, i in enumerate(order):
                g = Pose(p[i], q[i])
                gw = est @ g
                approach = self._ik_approach(gw, ctx.rng)
                if self.mode == "best_achievable" and not self._reachable(approach, ctx.rng):
                    continue
                ctx.grasp_in_object, ctx.grasp_in_world = g, gw
                ctx.density_value = float(v[i])
                ctx.approach = approach
                ctx.events["candidate_rank"] = rank
                ctx.tlog.pose(float(self.scene.data.time) - ctx.t0, "grasp", gw)
                return "ok"
        finally:
            ctx.timing["planning_s"] += time.perf_counter() - t
        return "none"

    def _reachable(self, approach: np.ndarray | None, rng: np.random.Generator) -> bool:
        if approach is None:
            return False
        with self.planner.without_object():
            seed = int(rng.integers(2**31 - 1))
            return self.planner.plan_grasp(self.scene.arm_q(), approach, seed=seed).ok

    def plan(self, ctx: TrialContext) -> str:
        """IK, then the planner: grasp and approach collision-free in the planner's world
        (object at its estimated pose, floor lowered), and a path from here to the pre-grasp."""
        if ctx.approach is None:
            return "no_ik"
        t = time.perf_counter()
        self.planner.set_object_pose(self.estimate)
        seed = int(ctx.rng.integers(2**31 - 1))
        res = self.planner.plan_grasp(self.scene.arm_q(), ctx.approach, seed=seed)
        ctx.timing["planning_s"] += time.perf_counter() - t
        ctx.plan = res
        fields = {k: v for k, v in res.to_dict().items() if k != "status"}
        ctx.tlog.plan(float(self.scene.data.time) - ctx.t0, res.status, **fields)
        if res.status == "collision_self":
            return "no_path"
        return res.status

    def _supervisor_saw_collision(self, ctx: TrialContext) -> bool:
        """Ground truth, as the human supervisor sees it: the object was knocked (moved) before
        the fingers closed, or an arm or gripper part other than the pads touches it."""
        before = ctx.object_before_close
        now = self.scene.object_pose()
        moved = before is not None and (
            np.linalg.norm(now.position - before.position) > SUPERVISOR_SHIFT_M
            or float(quat_angle(now.quaternion, before.quaternion)) > SUPERVISOR_TURN_RAD
        )
        touching = [
            c
            for c in robot_contacts(self.scene)
            if c.other_geom != "floor" or "finger" not in c.robot_geom  # fingertips may dip
        ]  # into the foam (paper §5.1); anything else touching floor or object collided
        if moved or touching:
            ctx.events["supervisor"] = {
                "moved": bool(moved),
                "contacts": sorted({f"{c.robot_geom}/{c.other_geom}" for c in touching}),
            }
            return True
        return False

    def approach(self, ctx: TrialContext) -> str:
        """Open the fingers (the planner checked the approach with them open), follow the
        planned path to the pre-grasp, then the straight line to the grasp; F/T-monitored."""
        if self.scene.finger_gap() < self.platform.gripper.max_opening - 0.001:
            self._do(ctx, self.robot.open_gripper)
        ctx.object_before_close = self.scene.object_pose()
        path = ctx.plan.path[1:] if ctx.plan is not None and ctx.plan.path is not None else None
        res = self._do(ctx, self.robot.follow_path, path, monitor=True, name="approach")
        if res.ended == "collision":
            return "ft_collision"
        res = self._do(
            ctx, self.robot.follow_path, ctx.approach[1:], monitor=True, name="approach",
            duration=max(0.1, 1.875 * self.platform.motion.pregrasp_distance
                         / self.platform.motion.approach_speed),
        )  # fmt: skip
        if res.ended == "collision":
            return "ft_collision"
        if self._supervisor_saw_collision(ctx):
            return "supervisor_collision"
        return "ok"

    def close_fingers(self, ctx: TrialContext) -> str:
        res = self._do(ctx, self.robot.close_gripper)
        if res.ended == "collision":
            return "ft_collision"
        if res.ended == "void":
            return "void"
        return "ok"

    def lift(self, ctx: TrialContext) -> str:
        res = self._do(ctx, self.robot.lift)
        ctx.payload_mass = res.payload_mass
        return "ok" if res.ended == "held" else "slipped"

    def drop(self, ctx: TrialContext) -> str:
        """Move about 0.5 m above the floor, open, let the object land in its next pose."""
        res = self._do(ctx, self.robot.move_to_drop)
        self._do(ctx, self.robot.open_gripper)
        t = time.perf_counter()
        settled = self.robot.settle()
        ctx.timing["physics_s"] += time.perf_counter() - t
        if self.robot.check_placement():  # out of the area, view or reach:
            self._supervisor_relocates = True  # the supervisor moves it before the next trial
        ctx.events["settled"] = bool(settled.settled)
        return "ok" if res.ok else "failed"


def _unchanged(before: np.ndarray, after: np.ndarray) -> bool:
    """Whether two renders of one camera (RGB uint8) show the same scene (see UNCHANGED_*)."""
    diff = cv2.absdiff(before, after)
    # Channels over the level first: a pixel counts once per channel over it, so at most
    # UNCHANGED_PIXELS such channels is unchanged and more than 3 times as many is changed.
    over = cv2.threshold(diff.reshape(diff.shape[0], -1), UNCHANGED_LEVELS, 255,
                         cv2.THRESH_BINARY)[1]  # fmt: skip
    channels = cv2.countNonZero(over)
    if channels <= UNCHANGED_PIXELS or channels > 3 * UNCHANGED_PIXELS:
        return channels <= UNCHANGED_PIXELS
    r, g, b = cv2.split(diff)
    pixels = cv2.threshold(cv2.max(cv2.max(r, g), b), UNCHANGED_LEVELS, 255, cv2.THRESH_BINARY)[1]
    return cv2.countNonZero(pixels) <= UNCHANGED_PIXELS


def make_runner(spec, worker: int) -> GraspTrials:
    """The experiment's runner factory (RunSpec.runner): a runner ready for its first trial."""
    runner = GraspTrials(spec, worker)
    runner.prepare()
    return runner
