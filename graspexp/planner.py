"""Joint-space path planning (OMPL RRT-Connect) against the planner's own world model.

The planner's world is not the simulation: it is a private copy of the scene's model in which
the floor is lowered by `floor_drop` metres (paper §5.1: "defined a few centimeters below the
foam surface, to allow the gripper to grasp thin objects"), and the object stands where the
*estimated* pose puts it. A configuration is valid when no robot geom touches the floor, the
object, or a non-adjacent robot geom. Validity uses `mj_kinematics` + `mj_collision` on a
private MjData (a few microseconds per check).

`plan_grasp` checks the grasp configuration and the straight approach from the pre-grasp first
(most planner rejections of the paper happen there), then plans start -> pre-grasp.

Note: MuJoCo's capsule-box test misses a capsule that crosses a box entirely; the planner's
obstacles (floor box, object hulls as meshes) and the arm's geoms should be chosen with that in
mind (a thick floor box and mesh or box link geoms are safe).
"""

from __future__ import annotations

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


class Planner:
    """RRT-Connect in the arm's joint space with a MuJoCo collision checker.

    model: the scene's compiled model (read only; the planner has its own MjData).
    floor_drop: how far below the real floor surface (metres) the planner's floor lies.
    finger_opening: finger joint positions (metres each) held while checking, the gripper open.
    resolution: OMPL's state validity checking resolution (fraction of the space extent).
    max_checks: validity checks one RRT-Connect query may make before it gives up.
    simplify_checks: validity checks the simplification of a found path may make.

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
    ) -> None:
        self.model = model
        m = model
        self.data = mujoco.MjData(m)
        try:
            self._joints = [m.joint(n).id for n in joint_names]
            self._floor = m.geom(floor_geom).id
            self._object = m.body(object_body).id
        except KeyError as exc:
            raise PlanningError(f"the planner's model lacks {exc}") from None
        self._qadr = np.array([m.jnt_qposadr[j] for j in self._joints])
        self.lower = m.jnt_range[self._joints, 0].copy()
        self.upper = m.jnt_range[self._joints, 1].copy()
        self.floor_drop = float(floor_drop)
        # mj_kinematics leaves the world body's geoms where the compiler put them, so the
        # lowered floor is written into the private MjData after each kinematics pass.
        mujoco.mj_kinematics(m, self.data)
        self._floor_xpos = self.data.geom_xpos[self._floor].copy()
        self._floor_xpos[2] -= self.floor_drop
        # The object rests on the real floor: the planner only checks it against the robot.
        robot_root = m.body_rootid[m.jnt_bodyid[self._joints[0]]]
        robot_bodies = _subtree_bodies(m, int(robot_root))
        self._robot_geom = np.isin(m.geom_bodyid, sorted(robot_bodies))
        self._object_geom = m.geom_bodyid == self._object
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
        """The planner's world without the object (robot, floor): the arm's region of reach,
        as best-achievable grasps use it (paper §5.2)."""
        saved = self._object_geom
        self._object_geom = np.zeros_like(saved)
        try:
            yield self
        finally:
            self._object_geom = saved

    # -- validity --------------------------------------------------------------------------

    def collision(self, q: np.ndarray) -> str | None:
        """None if q is collision-free, else 'floor', 'object' or 'self' (first found)."""
        self.checks += 1
        m, d = self.model, self.data
        d.qpos[self._qadr] = q
        mujoco.mj_kinematics(m, d)
        d.geom_xpos[self._floor] = self._floor_xpos
        mujoco.mj_collision(m, d)
        if d.ncon == 0:
            return None
        g1 = d.contact.geom1[: d.ncon]
        g2 = d.contact.geom2[: d.ncon]
        r1 = self._robot_geom[g1]
        r2 = self._robot_geom[g2]
        involved = r1 | r2
        if not involved.any():
            return None
        other = np.where(r1, g2, g1)[involved]
        if np.any(other == self._floor):
            return "floor"
        if np.any(self._object_geom[other]):
            return "object"
        if np.any(r1 & r2):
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
