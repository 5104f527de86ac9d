"""Joint-space path planning (OMPL RRT-Connect) against the planner's own world model.

The planner's world is not the simulation: it is a private copy of the scene's model in which
the floor is lowered by `floor_drop` metres (paper §5.1: "defined a few centimeters below the
foam surface, to allow the gripper to grasp thin objects"), and the object stands where the
*estimated* pose puts it. A configuration is valid when no robot geom touches the floor, the
object, or a robot geom of a non-adjacent body. Validity uses `mj_kinematics` + `mj_collision`
on a private MjData (a few microseconds per check).

Self-collision: the scene's robot geoms (contype 2, conaffinity 1, assets/robot/robot.xml)
never collide with each other, which keeps the simulation's physics cheap, so the planner's copy
of the model gets contact bits of its own in which every robot body collides with every other
(`self_collision_model`). MuJoCo still skips bodies welded together and parent-child pairs
(filterparent), and the copy skips the pairs of `SELF_COLLISION_EXEMPT`, which touch by design.
The scene's model is never modified.

`plan_grasp` checks the grasp configuration and the straight approach from the pre-grasp first
(most planner rejections of the paper happen there), then plans start -> pre-grasp.

Note: MuJoCo's capsule-box test misses a capsule that crosses a box entirely; the planner's
obstacles (floor box, object hulls as meshes) and the arm's geoms should be chosen with that in
mind (a thick floor box and mesh or box link geoms are safe).
"""

from __future__ import annotations

import copy
import itertools
import time
from contextlib import contextmanager
from dataclasses import dataclass

import mujoco
import numpy as np

from graspexp.errors import PlanningError
from graspexp.se3 import Pose

ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))

#: Outcomes of `plan_grasp`: 'ok', or why the grasp was rejected.
PLAN_STATUSES = ("ok", "collision_floor", "collision_object", "collision_self", "no_path")

# Geom kinds of `Planner.collision` (see there).
_FLOOR, _OBJECT, _ROBOT = 1, 2, 4

#: Robot body pairs (assets/robot/robot.xml) the planner's self-collision check skips: each is in
#: contact by design at every configuration and cannot collide in any other way. Pairs whose
#: bodies a model lacks are ignored. Every other non-adjacent pair counts. Measured over 5,000
#: random in-limit arm configurations (gripper open or closed), no other pair touches at home
#: or park or at every configuration; the pairs that touch at some are real folds and stay
#: collisions: the flange and gripper against link4's fork for |joint5| > ~2.08 rad (the last
#: degrees before either stop; ~7% of the samples), and the wrist, gripper or fingers against
#: the base, link1 or link2 with the elbow or shoulder far bent (up to ~4% each).
SELF_COLLISION_EXEMPT = (
    # link1 is mounted on the base and only turns about their common vertical axis: the base's
    # top face and link1_column's bottom face are flush (distance ~1e-17 m at every joint1).
    # The base is welded to the world, so MuJoCo's parent-child filter does not cover them.
    ("base", "link1"),
    # The fingers slide towards each other along one line of the gripper housing: their pads
    # meet whenever the gripper is closed on nothing (both finger joints at 0, where
    # `finger_opening=None` holds them), and no other part of one can reach the other.
    ("finger_left_body", "finger_right_body"),
)


@dataclass(frozen=True)
class PlanResult:
    """What the planner answered.

    status: one of PLAN_STATUSES. path: (k, 6) joint waypoints from start to goal (radians),
    None unless status == 'ok'. where: which part was rejected ('grasp', 'approach',
    'pregrasp' or 'path'; 'goal' from `plan`), None when ok. planning_s: wall time (s).
    checks: validity checks made.
    """

    status: str
    path: np.ndarray | None
    where: str | None
    planning_s: float
    checks: int

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        return {
            "status": self.status,
            "where": self.where,
            "planning_s": self.planning_s,
            "checks": self.checks,
            "waypoints": None if self.path is None else len(self.path),
        }


def _subtree_bodies(model: mujoco.MjModel, root: int) -> set[int]:
    bodies = {root}
    for b in range(model.nbody):
        parent = b
        while parent > 0:
            if parent in bodies:
                bodies.add(b)
                break
            parent = model.body_parentid[parent]
    return bodies


def self_collision_model(
    model: mujoco.MjModel,
    robot_bodies: set[int],
    exempt: tuple[tuple[str, str], ...] = SELF_COLLISION_EXEMPT,
) -> mujoco.MjModel:
    """A copy of `model` in which the robot's bodies collide with each other.

    Each robot body with geoms gets a contact bit of its own, above every bit the model uses;
    a robot geom's contype gains its body's bit and its conaffinity the bits of every other
    robot body except the exempt partners of its body. Contacts between the robot and anything
    else are unchanged, and MuJoCo's own filters (same weld body, parent-child, <exclude>)
    still apply. No work is added per check beyond MuJoCo's own for the new pairs: an exempt
    pair is never even tested. The body-level bits (which MuJoCo's broad phase reads) are
    recomputed from the geoms'.
    """
    m = copy.deepcopy(model)
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b): b for b in robot_bodies}
    skip = {frozenset((names[a], names[b])) for a, b in exempt if a in names and b in names}
    has_geoms = sorted({int(b) for b in m.geom_bodyid if int(b) in robot_bodies})
    bits = np.concatenate([m.geom_contype, m.geom_conaffinity, m.flex_contype, m.flex_conaffinity])
    used = int(np.bitwise_or.reduce(bits, initial=0))
    first = used.bit_length()
    if first + len(has_geoms) > 31:
        raise PlanningError("too many robot bodies for a contact bit each")
    bit = {b: 1 << (first + i) for i, b in enumerate(has_geoms)}
    # Geoms with contype = conaffinity = 0 (visual ones, or switched off) stay out of it.
    colliding = (m.geom_contype | m.geom_conaffinity) != 0
    for g in np.flatnonzero(np.isin(m.geom_bodyid, has_geoms) & colliding):
        b = int(m.geom_bodyid[g])
        m.geom_contype[g] |= bit[b]
        for o in has_geoms:
            if o != b and frozenset((b, o)) not in skip:
                m.geom_conaffinity[g] |= bit[o]
    for b in has_geoms:
        geoms = m.geom_bodyid == b
        m.body_contype[b] = np.bitwise_or.reduce(m.geom_contype[geoms])
        m.body_conaffinity[b] = np.bitwise_or.reduce(m.geom_conaffinity[geoms])
    # The model's own bits may already make an exempt pair collide (robot geoms with
    # contype & conaffinity in common): then the exemption cannot be honoured.
    for pair in skip:
        a, b = sorted(pair)
        ga = np.flatnonzero(m.geom_bodyid == a)
        gb = np.flatnonzero(m.geom_bodyid == b)
        ct, ca = m.geom_contype, m.geom_conaffinity
        if np.any((ct[ga, None] & ca[None, gb]) | (ct[None, gb] & ca[ga, None])):
            raise PlanningError(
                f"the model's contact bits make the exempt bodies {m.body(a).name} and "
                f"{m.body(b).name} collide"
            )
    return m


class Planner:
    """RRT-Connect in the arm's joint space with a MuJoCo collision checker.

    model: the scene's compiled model (read only: the planner works on its own copy, `model`,
        in which the robot collides with itself, see `self_collision_model`, and its own
        MjData, `data`).
    floor_drop: how far below the real floor surface (metres) the planner's floor lies.
    finger_opening: finger joint positions (metres each) held while checking, the gripper open.
    resolution: OMPL's state validity checking resolution (fraction of the space extent).
    max_checks: validity checks one RRT-Connect query may make before it gives up.
    simplify_checks: validity checks the simplification of a found path may make.
    self_collision_exempt: robot body pairs (by name) never counted as a self-collision.

    Both budgets count collision checks, never a clock, so a query's answer depends only on
    its start, goal and seed, not on the machine's load (about 10 µs a check here: 50,000
    and 5,000 checks stand for the 0.5 s and 0.05 s of wall time they replace).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        joint_names: tuple[str, ...] = ARM_JOINTS,
        floor_geom: str = "floor",
        object_body: str = "object",
        floor_drop: float = 0.03,
        finger_opening: float | None = None,
        resolution: float = 0.002,
        max_checks: int = 50_000,
        simplify_checks: int = 5_000,
        simplify: bool = True,
        self_collision_exempt: tuple[tuple[str, str], ...] = SELF_COLLISION_EXEMPT,
    ) -> None:
        m = model
        try:
            self._joints = [m.joint(n).id for n in joint_names]
            self._floor = m.geom(floor_geom).id
            self._object = m.body(object_body).id
        except KeyError as exc:
            raise PlanningError(f"the planner's model lacks {exc}") from None
        robot_root = m.body_rootid[m.jnt_bodyid[self._joints[0]]]
        robot_bodies = _subtree_bodies(m, int(robot_root))
        self.model = m = self_collision_model(model, robot_bodies, self_collision_exempt)
        # Nothing sleeps in a checker that never steps; cleared so that no check could skip
        # the pairs of a body the scene's physics would have put to sleep.
        m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self.data = mujoco.MjData(m)
        self._qadr = np.array([m.jnt_qposadr[j] for j in self._joints])
        # Views into the private MjData, made once: `collision` writes through them (a slice
        # when the arm's qpos are contiguous, as they are in the scene, is ~2 µs cheaper than
        # an index array).
        lo = int(self._qadr[0])
        contiguous = np.array_equal(self._qadr, np.arange(lo, lo + len(self._qadr)))
        self._qsel = slice(lo, lo + len(self._qadr)) if contiguous else self._qadr
        self._qpos = self.data.qpos
        self.lower = m.jnt_range[self._joints, 0].copy()
        self.upper = m.jnt_range[self._joints, 1].copy()
        self.floor_drop = float(floor_drop)
        # mj_kinematics leaves the world body's geoms where the compiler put them, so the
        # lowered floor is written into the private MjData after each kinematics pass.
        mujoco.mj_kinematics(m, self.data)
        self._floor_xpos = self.data.geom_xpos[self._floor].copy()
        self._floor_xpos[2] -= self.floor_drop
        self._floor_view = self.data.geom_xpos[self._floor]
        # Each geom's kind (_ROBOT, _FLOOR, _OBJECT or 0): the kinds of a contact's two geoms
        # add up to _ROBOT + _FLOOR, _ROBOT + _OBJECT or 2 * _ROBOT for a robot-floor,
        # robot-object or robot-robot contact (and to other sums for anything else: the
        # object rests on the real floor, the planner only checks it against the robot).
        self._robot_geom = np.isin(m.geom_bodyid, sorted(robot_bodies))
        self._kind = np.zeros(m.ngeom, np.int8)
        self._kind[self._robot_geom] = _ROBOT
        self._kind[self._floor] = _FLOOR
        self._kind[m.geom_bodyid == self._object] = _OBJECT
        self._robot_body = np.zeros(m.nbody, bool)
        self._robot_body[sorted(robot_bodies)] = True
        one_dof = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))
        self._fingers = [
            int(m.jnt_qposadr[j])
            for j in range(m.njnt)
            if int(m.jnt_bodyid[j]) in robot_bodies
            and j not in self._joints
            and int(m.jnt_type[j]) in one_dof
        ]
        if finger_opening is not None:
            self.data.qpos[self._fingers] = finger_opening
        self.resolution = resolution
        self.max_checks = int(max_checks)
        self.simplify_checks = int(simplify_checks)
        self.simplify = simplify
        self.checks = 0

    # -- world model -----------------------------------------------------------------------

    def set_object_pose(self, object_to_world: Pose) -> None:
        """Put the object of the planner's world at its estimated pose."""
        m = self.model
        jnt = m.body_jntadr[self._object]
        if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise PlanningError("the object body has no free joint")
        adr = m.jnt_qposadr[jnt]
        self.data.qpos[adr : adr + 3] = object_to_world.position
        self.data.qpos[adr + 3 : adr + 7] = object_to_world.quaternion

    @contextmanager
    def without_object(self):
        """The planner's world without the object (robot and floor): what the arm alone
        allows, to tell which rejections the object causes."""
        saved = self._kind
        self._kind = np.where(saved == _OBJECT, 0, saved).astype(saved.dtype)
        try:
            yield self
        finally:
            self._kind = saved

    # -- validity --------------------------------------------------------------------------

    def collision(self, q: np.ndarray) -> str | None:
        """None if q is collision-free, else 'floor', 'object' or 'self' (first found)."""
        self.checks += 1
        m, d = self.model, self.data
        self._qpos[self._qsel] = q
        mujoco.mj_kinematics(m, d)
        self._floor_view[:] = self._floor_xpos
        mujoco.mj_collision(m, d)
        n = d.ncon
        if n == 0:
            return None
        pair = self._kind[d.contact.geom[:n]].sum(axis=1)
        if np.any(pair == _ROBOT + _FLOOR):
            return "floor"
        if np.any(pair == _ROBOT + _OBJECT):
            return "object"
        if np.any(pair == 2 * _ROBOT):
            return "self"
        return None

    def in_limits(self, q: np.ndarray) -> bool:
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def segment_collision(self, qa: np.ndarray, qb: np.ndarray) -> str | None:
        """First collision along the straight joint-space segment qa -> qb, or None.

        Checked every `resolution` times the joint space's extent, as OMPL does.
        """
        step = self.resolution * float(np.linalg.norm(self.upper - self.lower))
        n = max(2, int(np.ceil(np.linalg.norm(qb - qa) / step)) + 1)
        for t in np.linspace(0.0, 1.0, n):
            hit = self.collision(qa + t * (qb - qa))
            if hit:
                return hit
        return None

    # -- planning --------------------------------------------------------------------------

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, seed: int = 0) -> PlanResult:
        """A collision-free joint path q_start -> q_goal (RRT-Connect, then simplified)."""
        t0 = time.perf_counter()
        checks0 = self.checks
        q_start = np.asarray(q_start, float)
        q_goal = np.asarray(q_goal, float)

        def result(status, path=None, where=None):
            return PlanResult(status, path, where, time.perf_counter() - t0, self.checks - checks0)

        for q, where in ((q_start, "start"), (q_goal, "goal")):
            if not self.in_limits(q):
                raise PlanningError(f"the {where} configuration is outside the joint limits")
        hit = self.collision(q_goal)
        if hit:
            return result(f"collision_{hit}", where="goal")
        if self.segment_collision(q_start, q_goal) is None:
            return result("ok", np.stack([q_start, q_goal]))
        path = self._rrt_connect(q_start, q_goal, seed)
        if path is None:
            return result("no_path", where="path")
        return result("ok", path)

    def plan_grasp(self, q_start: np.ndarray, approach: np.ndarray, seed: int = 0) -> PlanResult:
        """Check a grasp and its approach, then plan from q_start to the pre-grasp.

        approach: (k, 6) joint waypoints of the straight approach, pre-grasp first and grasp
        last (as the robot will execute it). The grasp configuration is checked first, then
        each approach segment, then RRT-Connect plans q_start -> approach[0].
        """
        t0 = time.perf_counter()
        checks0 = self.checks
        approach = np.atleast_2d(np.asarray(approach, float))

        def rejected(hit: str, where: str) -> PlanResult:
            return PlanResult(
                f"collision_{hit}", None, where, time.perf_counter() - t0, self.checks - checks0
            )

        hit = self.collision(approach[-1])
        if hit:
            return rejected(hit, "grasp")
        for a, b in itertools.pairwise(approach):
            hit = self.segment_collision(a, b)
            if hit:
                return rejected(hit, "approach")
        res = self.plan(q_start, approach[0], seed)
        where = "pregrasp" if res.where == "goal" else res.where
        return PlanResult(
            res.status, res.path, where, time.perf_counter() - t0, self.checks - checks0
        )

    def _check_budget(self, ob, n: int):
        """An OMPL termination condition that holds once `n` more validity checks are made."""
        limit = self.checks + n
        return ob.PlannerTerminationCondition(lambda: self.checks >= limit)

    def _rrt_connect(self, q_start: np.ndarray, q_goal: np.ndarray, seed: int):
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
        n = len(self._joints)
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for i in range(n):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        q = np.empty(n)

        def valid(state) -> bool:
            for i in range(n):
                q[i] = state[i]
            return self.collision(q) is None

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(self.resolution)
        start = space.allocState()
        goal = space.allocState()
        for i in range(n):
            start[i] = float(q_start[i])
            goal[i] = float(q_goal[i])
        # Start and goal before setup()/solve(): the bindings crash otherwise.
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(og.RRTConnect(si))
        ss.setup()
        solved = ss.solve(self._check_budget(ob, self.max_checks))
        if not (solved and ss.haveExactSolutionPath()):
            return None
        if self.simplify:
            ss.simplifySolution(self._check_budget(ob, self.simplify_checks))
        path = ss.getSolutionPath()
        out = np.array(
            [[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())]
        )
        out[0], out[-1] = q_start, q_goal
        return out
