"""One grasp trial (paper §5.1): the state handlers the FSM of configs/fsm.yaml calls.

estimate pose -> sample (or choose) a grasp -> plan -> approach -> close -> lift -> drop.

`GraspTrials` is the TrialRunner of graspexp/experiment.py: one simulated robot with its scene,
planner, perception and density, running trials one after another. It keeps the chain's state
between trials: the latest pose estimate, and the state the next trial starts at (the FSM
table's `restart`), so that after a planner rejection the next trial samples a new grasp on the
same estimate, and after an error that may have moved the object it estimates anew.

What the robot knows: the images (pose estimate), its joint encoders, the F/T sensor, the
finger gap. What only the supervisor (graspexp/supervisor.py) knows (ground truth): the
object's true pose and velocity and the true contacts. It acts as the paper's supervisor does
(README, "The supervisor"): it notifies a collision it sees (the approach visibly pushing the
object), moves the object after a pose-estimation failure, when a drop leaves it outside the
workspace (the drop area, the cameras' view, the arm's reach), when it stays in the gripper,
and after a long streak of trials with no executable grasp (MAX_NO_IK_STREAK,
MAX_IDLE_STREAK); every move is in the record's `supervisor_moves_object`. It also says when the
object has come to rest, which decides only how long the robot waits before it takes its
images, and records the truth of each grasp (`truth`, `ft_collision.true_contacts`) for the
label audit (graspexp/audit.py). Every read of the truth here goes through
`GraspTrials.supervisor`, to hand it to the supervisor or to log it; nothing of it reaches the
estimate, the density or the planner.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import mujoco
import numpy as np

from graspexp.density import GraspDensity
from graspexp.discriminative import SuccessModel
from graspexp.fsm import StateMachine
from graspexp.log import TrialLog
from graspexp.objects import load_object
from graspexp.planner import Planner, PlanResult
from graspexp.primitive_result import PrimitiveResult
from graspexp.records import PlanSummary, Timing, TrialRecord
from graspexp.robot import Robot
from graspexp.scene import build_scene, planner_world_model
from graspexp.se3 import Pose
from graspexp.supervisor import ContactWatch, Supervisor
from graspexp.vision.calibration_error import run_calibration_error
from graspexp.vision.image_noise import platform_noise
from graspexp.vision.obstacles import fit_boxes
from graspexp.vision.perception import Perception
from graspexp.vision.pose import PoseEstimate

#: A new stereo pair shows an unchanged scene when at most UNCHANGED_PIXELS pixels of each image
#: differ from the pair of the standing estimate by more than UNCHANGED_LEVELS (of 255) in a
#: colour channel; the estimate then stands. (Re-rendering an unchanged scene changes no pixel
#: by more than 1 level; moving the object by 0.1 mm changes about 40 by more than 8.) With
#: the cameras' noise, the images are compared as means over square blocks just large enough
#: that the noise moves no block by UNCHANGED_LEVELS (6 standard deviations at full scale,
#: `ImageNoise.averaging_block`: 4 px for the configured camera), so "pixels" are then blocks.
UNCHANGED_LEVELS = 8
UNCHANGED_PIXELS = 4
#: The planner's answers (planner.PLAN_STATUSES) as the plan state's events, one for one.
PLAN_EVENTS = {
    "ok": "ok",
    "collision_floor": "collision_floor",
    "collision_object": "collision_object",
    "collision_self": "collision_self",
    "no_path": "no_path",
}
#: Why the supervisor moves the object after a trial that ends at a terminal with
#: `relocate: true` (configs/fsm.yaml), as the record's `supervisor_moves_object` says it.
RELOCATE_WHY = {
    "pose_estimation_failed": "pose estimation failed",
    "no_reachable_grasp": "no reachable grasp",
    "success_not_dropped": "not dropped",
}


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
    object_before_close: Pose | None = None  # the true pose before the approach
    object_true: Pose | None = None  # the true pose when the trial's stereo pair was taken
    misplaced: tuple[str, ...] = ()  # why the drop left the object unusable (area, view, reach)
    payload_mass: float | None = None
    candidate_rank: int | None = None  # best-achievable: the grasp's rank among the candidates
    settled: bool | None = None  # the dropped object came to rest
    perception: dict | None = None  # how the estimate came (unchanged scene, tracked, failure)
    supervisor: dict | None = None  # what the supervisor saw (a push, parts touching)
    ft_collision: dict | None = None  # the F/T alarm's residual and the true contacts
    approach_peak: dict | None = None  # the approach's peak residual (the free-motion rule's)
    closing: dict | None = None  # the closing residual's peak (the squeeze removed)
    truth: dict | None = None  # what truly touched in the approach, closing and after the lift
    supervisor_moves_object: str | None = None  # why the supervisor moves it after the trial
    timing: dict = field(
        default_factory=lambda: {"physics_s": 0.0, "perception_s": 0.0, "planning_s": 0.0}
    )


class GraspTrials:
    """A simulated robot playing with one object (a TrialRunner).

    spec: the experiment's RunSpec (object, mode, density path, RunConfig).
    """

    def __init__(self, spec, worker: int = 0, *, perception=None) -> None:
        self.cfg = spec.config.experiment
        self.platform = spec.config.platform
        self.fsm = StateMachine.from_yaml(spec.config.fsm)
        self.mode = spec.mode
        self.obj = load_object(spec.object_source)
        self.scene = build_scene(self.obj, self.platform)
        # Each trial hands the robot its own generator (`run`); until the first, the chain's.
        chain_rng = np.random.default_rng([spec.seed, worker])
        self.robot = Robot(self.scene, self.platform, rng=chain_rng)
        self.supervisor = Supervisor(self.scene, self.robot)
        self._perception = perception
        # The rig's imperfections: the same calibration errors in every worker of the run.
        self.noise = platform_noise(self.platform)
        self.calibration_error = run_calibration_error(self.platform, spec.seed)
        self._block = 1 if self.noise is None else self.noise.averaging_block(UNCHANGED_LEVELS)
        pc = self.cfg.planner
        self.planner = Planner(
            self._planner_world(),
            floor_drop=pc.floor_drop,
            finger_opening=self.platform.gripper.max_opening / 2.0,
            resolution=pc.resolution,
            max_checks=pc.max_checks,
            simplify_checks=pc.simplify_checks,
        )
        self._fk_data = mujoco.MjData(self.scene.model)
        geom_bodies = self.scene.model.geom_bodyid[self.scene.ids.robot_geoms]
        self._link_bodies = np.array(sorted({int(b) for b in geom_bodies}))
        self._link_names = [self.scene.model.body(int(b)).name for b in self._link_bodies]
        self.density = GraspDensity.load(spec.density_path)
        # The discriminative row's p(s | x); None in the other rows.
        self.success_model = (None if spec.success_model_path is None
                              else SuccessModel.load(spec.success_model_path))  # fmt: skip
        self.start = self.fsm.initial
        self.relocate = True
        self.estimate: Pose | None = None
        # The standing estimate (a good PoseEstimate) and the stereo pair it came from.
        self._seen: tuple[np.ndarray, np.ndarray, PoseEstimate] | None = None
        self.handlers = {
            "estimate_pose": self.estimate_pose,
            "sample_grasp": self.sample_grasp,
            "plan": self.plan,
            "approach": self.approach,
            "close": self.close_fingers,
            "lift": self.lift,
            "drop": self.drop,
        }

    def _planner_world(self) -> mujoco.MjModel:
        """The model the planner copies for its world: the robot, the floor, and the object as
        boxes fitted to the edges perception has seen (its visual model; paper §5.3, "box
        constellations that may often be imprecise and over-restrictive"), or, when the
        platform does not model that imperfection, the object's exact collision hulls."""
        if not self.platform.imperfect("planner_world"):
            return self.scene.model
        pc = self.cfg.planner
        edges = self.perception.visual_model().positions
        boxes = fit_boxes(edges, pc.box_cell_mm / 1000.0, pc.box_margin_mm / 1000.0)
        return planner_world_model(self.obj, self.platform, boxes)

    # -- the runner's interface -------------------------------------------------------------

    def run(self, tlog: TrialLog, seed: int) -> TrialRecord:
        """One trial with numpy.random.default_rng(seed); its record (the experiment adds the
        run's identity fields and the wall time)."""
        rng = np.random.default_rng(seed)
        self.robot.rng = rng
        d = self.scene.data
        ctx = TrialContext(tlog=tlog, rng=rng, t0=float(d.time))
        if self.relocate:  # the supervisor drops the object at a new random pose
            t = time.perf_counter()
            placed = self.supervisor.drop_object_randomly(rng)
            ctx.timing["physics_s"] += time.perf_counter() - t
            if not placed.ok:
                now = float(d.time) - ctx.t0
                tlog.text(now, f"supervisor could not place the object: {placed.reasons}", 3)
            self.start = self.fsm.initial
            self.relocate = False
        true_start = self.supervisor.object_pose()
        result = self.fsm.run(
            self.handlers,
            ctx,
            start=self.start,
            on_transition=tlog.on_transition,
            clock=lambda: float(d.time) - ctx.t0,
        )
        estimate_used = self.estimate
        self.start = result.restart
        self.relocate = result.relocate or bool(ctx.misplaced)
        why = None
        if result.relocate:
            why = RELOCATE_WHY.get(result.reason, result.reason)
        elif ctx.misplaced:
            why = "landed " + " and ".join(r.replace("_", " ") for r in ctx.misplaced)
        streak = self.supervisor.count_trial(
            result.outcome, result.reason, relocating=self.relocate
        )
        why = why or streak
        if why is not None:
            ctx.supervisor_moves_object = why
            tlog.text(float(d.time) - ctx.t0, f"the supervisor moves the object ({why})", 2)
            self.relocate = True
        if self.relocate or "drop" in result.path:  # the object lands anywhere: no prior
            self._seen = None
        if result.restart == self.fsm.initial or self.relocate:
            self.estimate = None
        return TrialRecord(
            outcome=result.outcome,
            reason=result.reason,
            mode=self.mode,
            path=result.path,
            grasp_in_object=ctx.grasp_in_object,
            grasp_in_world=ctx.grasp_in_world,
            object_to_world_true=true_start if ctx.object_true is None else ctx.object_true,
            object_to_world_estimated=estimate_used,
            density_value=ctx.density_value,
            plan=None if ctx.plan is None else PlanSummary(**ctx.plan.to_dict()),
            payload_mass=ctx.payload_mass,
            sim_s=float(d.time) - ctx.t0,
            timing=Timing(**ctx.timing),
            candidate_rank=ctx.candidate_rank,
            settled=ctx.settled,
            perception=ctx.perception,
            supervisor=ctx.supervisor,
            ft_collision=ctx.ft_collision,
            approach_peak=ctx.approach_peak,
            closing=ctx.closing,
            truth=ctx.truth,
            supervisor_moves_object=ctx.supervisor_moves_object,
        )

    def prepare(self) -> None:
        """Build now what the first trial would otherwise build: the renderer and the visual
        model of perception, and the density's search index. (One-time start-up, so that a
        trial's wall time is the cost of the trial.)"""
        self.perception.estimator  # noqa: B018
        self.density.cutoff_radius  # noqa: B018
        if self.success_model is not None:
            self.success_model.probability(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))

    def shutdown(self) -> None:
        """Free the renderer and the scene."""
        if self._perception is not None:
            self._perception.close()
        self.scene.close()

    # -- helpers ------------------------------------------------------------------------------

    def _do(
        self, ctx: TrialContext, primitive, *args, parts: bool = False, **kwargs
    ) -> PrimitiveResult:
        """Run a robot primitive, count its time as physics, and log its samples: those of each
        part as the part ends for a primitive of parts (`parts`: it takes `after_part`, as
        `Robot.approach` does). After an F/T collision, what truly touched (the supervisor's
        ground truth, for the log only) is recorded."""
        logging = 0.0

        def log(res: PrimitiveResult) -> None:
            nonlocal logging
            t = time.perf_counter()
            self._log_samples(ctx, res)
            logging += time.perf_counter() - t

        t = time.perf_counter()
        res = primitive(*args, after_part=log, **kwargs) if parts else primitive(*args, **kwargs)
        ctx.timing["physics_s"] += time.perf_counter() - t - logging
        if not parts:
            self._log_samples(ctx, res)
        if res.collision is not None:
            touching = self.supervisor.contacts(include_pads_on_object=True)
            touch = self.supervisor.touch_truth(touching)
            ctx.ft_collision = {
                **res.collision.to_dict(),
                "true_contacts": sorted({f"{c.robot_geom}/{c.other_geom}" for c in touching}),
                **{k: touch[k] for k in ("floor_force_n", "foam_depth_m")},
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
        ctx.tlog.frames(now, {"object": self.supervisor.object_pose()})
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
            self._perception = Perception(
                self.obj, self.scene, noise=self.noise, calibration_error=self.calibration_error
            )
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
        self.supervisor.settle()  # wait for the scene to be still (a pushed object may move)
        ctx.timing["physics_s"] += time.perf_counter() - t
        ctx.object_true = self.supervisor.object_pose()  # for the record
        t = time.perf_counter()
        left, right = self.perception.capture(self.scene.data, ctx.rng, top=False)
        seen, b = self._seen, self._block
        if seen is not None and _unchanged(seen[0], left, b) and _unchanged(seen[1], right, b):
            est = seen[2]
            ctx.perception = {"unchanged_scene": True}
        else:  # the standing estimate, if any, is tried first (a push moves little)
            # The top camera only when the pair shows a change (it sees the same scene).
            top = self.perception.capture_top(self.scene.data, ctx.rng)
            view = self.perception.view(left, right, *top)
            prior = seen[2] if seen is not None and self.cfg.perception.track else None
            est = self.perception.estimate_view(view, ctx.rng, prior)
            if est.tracked:
                ctx.perception = {"tracked": True}
        est_pose, failure = (est.pose, None) if est.ok else (None, est.reason)
        ctx.timing["perception_s"] += time.perf_counter() - t
        now = float(self.scene.data.time) - ctx.t0
        if self.cfg.log.images:
            ctx.tlog.image(now, "stereo_left", left)
            ctx.tlog.image(now, "stereo_right", right)
        if failure is not None:
            ctx.perception = {"reason": failure}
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

    def sample_grasp(self, ctx: TrialContext) -> str:
        """A grasp from the density aligned with the estimate, with the joint waypoints of
        its approach when the arm can execute it kinematically (IK within the joint limits
        for the pre-grasp, the straight approach and the lift; otherwise the plan state says
        `no_ik`). In best-achievable mode: the first of `candidates` samples, in decreasing
        density order, within the arm's region of reach in that kinematic sense (paper §5.2,
        Figure 5); the plan state then judges floor and object, as in the other rows. In
        discriminative mode: the first of the `candidates` samples of highest p(s | x) (the
        success model's), reachable or not, as a sample is in the other rows."""
        est = self.estimate
        if self.mode == "best_achievable":
            p, q, v = self._grasp_candidates(self.cfg.best_achievable.candidates, ctx.rng)
            order = np.argsort(-v, kind="stable")
        elif self.mode == "discriminative":
            p, q, v = self._grasp_candidates(self.cfg.discriminative.candidates, ctx.rng)
            order = [int(np.argmax(self.success_model.probability(p, q)))]
        else:
            p, q, v = self._grasp_candidates(1, ctx.rng)
            order = [0]
        t = time.perf_counter()
        try:
            for rank, i in enumerate(order):
                g = Pose(p[i], q[i])
                gw = est @ g
                approach = self.robot.approach_line(gw, self.scene.arm_q(), ctx.rng)
                if approach is not None and self.robot.lift_line(approach[-1]) is None:
                    approach = None  # the grasp could be reached, but not lifted
                if self.mode == "best_achievable" and approach is None:
                    continue
                ctx.grasp_in_object, ctx.grasp_in_world = g, gw
                ctx.density_value = float(v[i])
                ctx.approach = approach
                ctx.candidate_rank = rank
                ctx.tlog.pose(float(self.scene.data.time) - ctx.t0, "grasp", gw)
                return "ok"
        finally:
            ctx.timing["planning_s"] += time.perf_counter() - t
        return "none"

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
        return PLAN_EVENTS[res.status]

    def approach(self, ctx: TrialContext) -> str:
        """Open the fingers (the planner checked the approach with them open), follow the
        planned path to the pre-grasp, then the straight line to the grasp (`Robot.approach`,
        F/T-monitored); then the supervisor looks for a collision the sensor missed. What
        truly touched on the way (the supervisor watching every check), and how deep the
        fingers would have gone into the foam at the line's end, are recorded for the label
        audit and the free-motion rule's calibration (graspexp/ft_calibration.py)."""
        if self.scene.finger_gap() < self.platform.gripper.max_opening - 0.001:
            self._do(ctx, self.robot.open_gripper)
        ctx.object_before_close = self.supervisor.object_pose()
        watch = ContactWatch(self.supervisor)
        self.robot.watch = watch
        try:
            res = self._do(ctx, self.robot.approach, ctx.plan.path[1:], ctx.approach, parts=True)
        finally:
            self.robot.watch = None
        force, torque = res.peak_residual
        ctx.approach_peak = {"peak_force_n": force, "peak_torque_nm": torque}
        target = self.supervisor.target_foam_depth(ctx.approach[-1])
        ctx.truth = {"approach": {**watch.truth(), "target_depth_m": target}}
        if res.ended == "collision":
            return "ft_collision"
        seen = self.supervisor.saw_collision(ctx.object_before_close)
        if seen is not None:
            ctx.supervisor = seen
            return "supervisor_collision"
        return "ok"

    def close_fingers(self, ctx: TrialContext) -> str:
        """Close the fingers (`Robot.close_gripper`); the supervisor records what truly
        touches the object as they stop, for the label audit."""
        res = self._do(ctx, self.robot.close_gripper)
        force, torque = res.peak_residual
        ctx.closing = {"peak_force_n": force, "peak_torque_nm": torque}
        ctx.truth = {
            **(ctx.truth or {}),
            "close": self.supervisor.grip_truth(ctx.object_before_close),
        }
        if res.ended == "collision":
            return "ft_collision"
        if res.ended == "void":
            return "void"
        return "ok"

    def lift(self, ctx: TrialContext) -> str:
        """Lift and check closure (`Robot.lift`); `no_ik` when the lift line could not be
        executed (the plan checked it from the planned grasp; the arm closed elsewhere). The
        supervisor records what truly holds the object after the check."""
        res = self._do(ctx, self.robot.lift)
        ctx.payload_mass = res.payload_mass
        lifted = self.supervisor.grip_truth(ctx.object_before_close)
        ctx.truth = {**(ctx.truth or {}), "lift": lifted}
        if res.ended == "no_ik":
            return "no_ik"
        return "ok" if res.ended == "held" else "slipped"

    def drop(self, ctx: TrialContext) -> str:
        """Move about 0.5 m above the floor, open, let the object land in its next pose."""
        res = self._do(ctx, self.robot.move_to_drop)
        self._do(ctx, self.robot.open_gripper)
        t = time.perf_counter()
        settled = self.supervisor.settle()
        ctx.timing["physics_s"] += time.perf_counter() - t
        # Out of the area, view or reach: the supervisor moves it before the next trial.
        ctx.misplaced = self.supervisor.check_placement(ctx.rng)
        ctx.settled = bool(settled.settled)
        return "ok" if res.ok else "failed"


def _unchanged(before: np.ndarray, after: np.ndarray, block: int = 1) -> bool:
    """Whether two images of one camera (RGB uint8) show the same scene (see UNCHANGED_*),
    compared as means over block x block pixels."""
    if block > 1:
        size = (before.shape[1] // block, before.shape[0] // block)
        before = cv2.resize(before, size, interpolation=cv2.INTER_AREA)
        after = cv2.resize(after, size, interpolation=cv2.INTER_AREA)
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
