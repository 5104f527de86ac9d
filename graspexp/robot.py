"""The robot's skills: inverse kinematics, joint trajectories, the motion primitives of a trial,
F/T collision detection, closure checks, and dropping the object at a random pose.

Frames and units: world z up, metres, radians, seconds, newtons. The TCP frame (site `tcp`):
+z approach, +y closing line. Quaternions (w, x, y, z).

Control: every arm joint has a stiff position servo (`act_joint<i>`, gravity-compensated links);
a motion is a joint trajectory sampled every control period (a few physics steps) and written
to `data.ctrl`. Point-to-point and path moves follow a minimum-jerk time law
s(u) = 10u^3 - 15u^4 + 6u^5 (peak speed 1.875 x distance / duration).

Collision detection uses the F/T sensor only (paper §5.1). The sensor, at `ft_site`, measures the
wrench the flange exerts on everything below it; with the accelerometer co-located with it
(sensor `ft_accel`, reading A = R^T (a - g) in the sensor frame) the wrench expected of a rigid
load of mass m with centre of mass c (sensor frame) is

    F_expected = m A,        tau_expected = c x (m A)

(rotational terms m (alpha x c + omega x (omega x c)) are neglected: below 0.1 N at the arm's
speeds). The residual r = (F - F_expected, tau - tau_expected) is one 6x12 matrix product with the
sensor readings; |r_F| or |r_tau| above the thresholds of configs/platform.yaml during approach or
closing is a collision. MuJoCo contacts are never used for this; `robot_contacts` lists them
separately for the supervisor and the logs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from graspexp.config import PlatformConfig
from graspexp.errors import PlanningError
from graspexp.scene import Scene
from graspexp.se3 import (
    Pose,
    matrix_to_quat,
    quat_to_matrix,
    random_quaternions,
)

#: TCP orientation pointing straight down (+z_tcp = -z_world, +y_tcp = +y_world): pi about y.
TOP_DOWN = np.array([0.0, 0.0, 1.0, 0.0])


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk time law s(u) = 10u^3 - 15u^4 + 6u^5 on u in [0, 1] (clipped)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def path_trajectory(waypoints: np.ndarray, duration: float, period: float) -> np.ndarray:
    """Joint positions (n, k) every `period` s along the polyline `waypoints` (m, k).

    The arc length (max-norm between waypoints) follows the minimum-jerk law over `duration`;
    the first row is waypoints[0] advanced by one period, the last row waypoints[-1].
    """
    waypoints = np.atleast_2d(np.asarray(waypoints, dtype=float))
    seg = np.max(np.abs(np.diff(waypoints, axis=0)), axis=1) if len(waypoints) > 1 else np.zeros(0)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(1, int(np.ceil(duration / period)))
    if arc[-1] <= 0.0:
        return np.repeat(waypoints[-1:], n, axis=0)
    s = min_jerk(np.arange(1, n + 1) / n) * arc[-1]
    out = np.empty((n, waypoints.shape[1]))
    for j in range(waypoints.shape[1]):
        out[:, j] = np.interp(s, arc, waypoints[:, j])
    return out


# --- results ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Samples:
    """Decimated log of a primitive: t (n,) s, q (n, 6) rad, ft (n, 6) N and N m in the sensor
    frame (force then torque), gap (n,) m, residual (n, 6) measured minus expected wrench
    (N, N m; sensor frame)."""

    t: np.ndarray
    q: np.ndarray
    ft: np.ndarray
    gap: np.ndarray
    residual: np.ndarray

    @classmethod
    def empty(cls) -> Samples:
        return cls(np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6)), np.zeros(0), np.zeros((0, 6)))

    def __len__(self) -> int:
        return len(self.t)

    def to_dict(self) -> dict:
        return {k: getattr(self, k).tolist() for k in ("t", "q", "ft", "gap", "residual")}


@dataclass(frozen=True)
class Collision:
    """An F/T collision: sim time (s), force residual (3,) N and torque residual (3,) N m in the
    sensor frame, and the primitive during which it was detected."""

    time: float
    force_residual: np.ndarray
    torque_residual: np.ndarray
    during: str

    def to_dict(self) -> dict:
        return {
            "time": self.time,
            "force_residual": self.force_residual.tolist(),
            "torque_residual": self.torque_residual.tolist(),
            "during": self.during,
        }


@dataclass(frozen=True)
class PrimitiveResult:
    """How a primitive ended.

    primitive: 'move', 'approach', 'close', 'lift', 'drop_move', 'open'.
    ended: 'done' | 'collision' | 'no_ik' (every primitive), 'holding' | 'void' (close),
    'held' | 'slipped' (lift). ok: the trial may go on. gap: finger gap at the end (m).
    payload_mass: for lift, the mass (kg) the F/T sensor weighs in the gripper.
    """

    primitive: str
    ended: str
    ok: bool
    t_start: float
    t_end: float
    gap: float
    samples: Samples = field(default_factory=Samples.empty, repr=False)
    collision: Collision | None = None
    payload_mass: float | None = None

    def to_dict(self) -> dict:
        return {
            "primitive": self.primitive,
            "ended": self.ended,
            "ok": self.ok,
            "t_start": self.t_start,
            "t_end": self.t_end,
            "gap": self.gap,
            "collision": None if self.collision is None else self.collision.to_dict(),
            "payload_mass": self.payload_mass,
        }


@dataclass(frozen=True)
class SettleResult:
    """settled: the object came to rest within max_time; time (s) it took; its final pose."""

    settled: bool
    time: float
    object_pose: Pose


@dataclass(frozen=True)
class PlacementResult:
    """A random drop: attempts made, whether the final pose is usable, and why the last failed."""

    ok: bool
    attempts: int
    object_pose: Pose
    reasons: tuple[str, ...]


@dataclass(frozen=True)
class IKSolution:
    """q (6,) rad; position (m) and rotation (rad) errors; iterations; seed used (index)."""

    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    seed: int


@dataclass(frozen=True)
class Contact:
    """A ground-truth contact of a robot geom with the floor or the object (supervisor only)."""

    robot_geom: str
    other_geom: str
    position: np.ndarray
    normal_force: float


# --- kinematics -------------------------------------------------------------------------------


class Kinematics:
    """Forward and inverse kinematics of the TCP on a private MjData (the simulation's is
    untouched)."""

    def __init__(self, scene: Scene) -> None:
        self.model = scene.model
        self.data = mujoco.MjData(scene.model)
        self.ids = scene.ids
        self.cfg = scene.platform.ik
        self.lower = self.model.jnt_range[self.ids.arm_joints, 0].copy()
        self.upper = self.model.jnt_range[self.ids.arm_joints, 1].copy()
        self.home = np.asarray(scene.platform.arm.home, dtype=float)
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))
        self._geometry = _wrist_geometry(self.model, self.ids)

    def _set(self, q: np.ndarray) -> None:
        self.data.qpos[self.ids.arm_qpos] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def fk(self, q: np.ndarray) -> Pose:
        """tcp_to_world at joint positions q (6,)."""
        self._set(np.asarray(q, dtype=float))
        s = self.ids.tcp_site
        return Pose(
            self.data.site_xpos[s].copy(), matrix_to_quat(self.data.site_xmat[s].reshape(3, 3))
        )

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def _solve_from(self, target: Pose, q: np.ndarray) -> tuple[np.ndarray, float, float, int]:
        """DLS iterations dq = J^T (J J^T + lambda^2 I)^-1 e, e = (position error, rotation
        error as a rotation vector, world frame), steps capped at 0.4 rad, clipped to limits."""
        cfg = self.cfg
        s = self.ids.tcp_site
        dofs = self.ids.arm_dof
        p_t = np.asarray(target.position, dtype=float)
        q_t = np.asarray(target.quaternion, dtype=float)
        lam2 = cfg.damping**2 * np.eye(6)
        q_cur = np.empty(4)
        q_cur_inv = np.empty(4)
        q_err = np.empty(4)
        err = np.empty(6)
        ep = er = np.inf
        best, since = np.inf, 0
        for it in range(cfg.max_iterations):
            self._set(q)
            err[:3] = p_t - self.data.site_xpos[s]
            mujoco.mju_mat2Quat(q_cur, self.data.site_xmat[s])
            mujoco.mju_negQuat(q_cur_inv, q_cur)
            mujoco.mju_mulQuat(q_err, q_t, q_cur_inv)
            if q_err[0] < 0.0:
                q_err *= -1.0
            mujoco.mju_quat2Vel(err[3:], q_err, 1.0)
            ep = float(np.sqrt(err[:3] @ err[:3]))
            er = float(np.sqrt(err[3:] @ err[3:]))
            if ep < cfg.position_tolerance and er < cfg.rotation_tolerance:
                return q, ep, er, it
            # A seed that stops improving (stuck at a joint limit or a singular pose) is
            # abandoned: 20 iterations without a 1% gain in the error.
            total = ep + 0.1 * er
            if total < 0.99 * best:
                best, since = total, 0
            else:
                since += 1
                if since >= 20:
                    return q, ep, er, it
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, s)
            jac = np.vstack([self._jacp[:, dofs], self._jacr[:, dofs]])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2, err)
            big = np.max(np.abs(dq))
            if big > 0.4:
                dq *= 0.4 / big
            q = np.clip(q + dq, self.lower, self.upper)
        return q, ep, er, cfg.max_iterations

    def _nearest_equivalent(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Shift joints by multiples of 2 pi towards ref while within limits."""
        q = q.copy()
        for j in range(6):
            for k in (-2, -1, 1, 2):
                alt = q[j] + 2.0 * np.pi * k
                if self.lower[j] <= alt <= self.upper[j] and abs(alt - ref[j]) < abs(q[j] - ref[j]):
                    q[j] = alt
        return q

    def solve(
        self,
        target: Pose,
        seed: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
        *,
        seeds: int | None = None,
    ) -> IKSolution | None:
        """Joint positions putting the TCP at `target` (tcp_to_world), within joint limits.

        For an arm of the modelled kind (see `_wrist_geometry`: a spherical wrist) the answer
        is closed-form: of all the solutions within the joint limits (up to 8 branches, joints
        4 and 6 shifted by 2 pi where their range allows), the one nearest to `seed` (default:
        the home configuration), checked by forward kinematics on the model; None when there
        is none (the pose is out of reach). For another arm, damped least squares from the
        seeds: `seed`, the home configuration, then random configurations within limits (from
        `rng`; a fixed generator when None), returning the first converged solution; `seeds`
        caps their number.
        """
        if self._geometry is not None:
            return self._solve_closed_form(target, seed)
        rng = rng if rng is not None else np.random.default_rng(0)
        count = seeds or self.cfg.seeds
        starts = []
        if seed is not None:
            starts.append(np.clip(np.asarray(seed, dtype=float), self.lower, self.upper))
        starts.append(self.home.copy())
        while len(starts) < count:
            starts.append(rng.uniform(self.lower, self.upper))
        ref = starts[0]
        for i, q0 in enumerate(starts[:count]):
            q, ep, er, it = self._solve_from(target, q0)
            if ep < self.cfg.position_tolerance and er < self.cfg.rotation_tolerance:
                q = self._nearest_equivalent(q, ref)
                return IKSolution(q, ep, er, it, i)
        return None

    def solutions(self, target: Pose) -> np.ndarray:
        """Every closed-form solution (k, 6) of tcp_to_world `target` within the joint
        limits (unverified; k may be 0). Requires the spherical-wrist geometry."""
        if self._geometry is None:
            raise PlanningError("closed-form IK needs a spherical-wrist arm (see _wrist_geometry)")
        return _closed_form(self._geometry, target, self.lower, self.upper)

    def _solve_closed_form(self, target: Pose, seed: np.ndarray | None) -> IKSolution | None:
        ref = self.home if seed is None else np.asarray(seed, dtype=float)
        rot = _rotation_rows(target.quaternion)
        cand = _closed_form_rows(self._geometry, target.position, rot, self.lower, self.upper)
        if len(cand) == 0:
            return None
        order = np.argsort(np.max(np.abs(cand - ref), axis=1), kind="stable")
        cfg = self.cfg
        for i in order:
            q = cand[i]
            ep, er = self._errors_rows(target.position, rot, q)
            if ep < cfg.position_tolerance and er < cfg.rotation_tolerance:
                return IKSolution(q, ep, er, 0, int(i))
            # Numerical round-off near a singularity: a few DLS steps from the branch.
            q, ep, er, it = self._solve_from(target, q)
            if ep < cfg.position_tolerance and er < cfg.rotation_tolerance:
                return IKSolution(q, ep, er, it, int(i))
        return None

    def _errors_rows(self, position, rot: list[list[float]], q: np.ndarray):
        """Position (m) and rotation (rad) error of fk(q) against the target at `position`
        with the rotation `rot` (rows, see `_rotation_rows`)."""
        self.data.qpos[self.ids.arm_qpos] = q
        mujoco.mj_kinematics(self.model, self.data)
        s = self.ids.tcp_site
        x, y, z = self.data.site_xpos[s].tolist()
        px, py, pz = (float(v) for v in position)
        ep = math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2)
        m = self.data.site_xmat[s].tolist()  # row-major 3 x 3
        trace = sum(m[3 * i + j] * rot[i][j] for i in range(3) for j in range(3))  # tr(M^T R)
        er = math.acos(min(max(0.5 * (trace - 1.0), -1.0), 1.0))
        return ep, er

    def solve_or_raise(self, target: Pose, seed: np.ndarray | None = None) -> IKSolution:
        sol = self.solve(target, seed)
        if sol is None:
            raise PlanningError(
                f"no IK solution for the TCP at {np.round(target.position, 3).tolist()}"
            )
        return sol

    def line(self, start_q: np.ndarray, target: Pose, step: float) -> np.ndarray | None:
        """Joint waypoints (k, 6) moving the TCP on a straight line from fk(start_q) to target
        with constant orientation, one IK every `step` metres seeded by the previous one;
        None when a waypoint has no solution or the joints jump (> 0.3 rad between waypoints).
        """
        start = self.fk(start_q)
        length = float(np.linalg.norm(np.asarray(target.position) - start.position))
        # (1e-9 of slack: a line of exactly n steps, up to round-off, has n waypoints)
        k = max(1, math.ceil(length / step * (1.0 - 1e-9)))
        out = [np.asarray(start_q, dtype=float)]
        end = np.asarray(target.position, dtype=float)
        quat = np.asarray(target.quaternion, dtype=float)
        for i in range(1, k + 1):
            p = start.position + (end - start.position) * (i / k)
            sol = self.solve(Pose(p, quat), out[-1], seeds=1)
            if sol is None or np.max(np.abs(sol.q - out[-1])) > 0.3:
                return None
            out.append(sol.q)
        return np.array(out)


# --- closed-form inverse kinematics (spherical wrist) -----------------------------------------


@dataclass(frozen=True)
class _WristGeometry:
    """The arm's geometry for closed-form IK, read from the compiled model.

    Joint 1 about world z at the origin; joints 2 and 3 parallel (y) at `shoulder` height,
    joint 3 offset by `offset` along y and `upper` along z; joints 4 (z), 5 (y), 6 (z) meet at
    the wrist centre, `forearm` along z from joint 3; the TCP lies `tool` along z of joint 6
    from the wrist centre, with the frames of every body aligned at q = 0.
    """

    shoulder: float
    offset: float
    upper: float
    forearm: float
    tool: float


def _wrist_geometry(model: mujoco.MjModel, ids) -> _WristGeometry | None:
    """The spherical-wrist geometry of the model's arm, or None when the arm is not of that
    form (then IK falls back to damped least squares)."""
    axes = ("z", "y", "y", "z", "y", "z")
    unit = {"y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
    bodies = [int(model.jnt_bodyid[j]) for j in ids.arm_joints]
    tcp_body = int(model.site_bodyid[ids.tcp_site])
    chain = []
    b = tcp_body
    while b != 0:
        chain.append(b)
        b = int(model.body_parentid[b])
    chain.reverse()
    if bodies != [c for c in chain if c in bodies] or chain.index(bodies[0]) > 1:
        return None
    for j, axis in zip(ids.arm_joints, axes, strict=True):
        if not np.allclose(model.jnt_axis[j], unit[axis]) or np.any(model.jnt_pos[j] != 0):
            return None
    between = chain[chain.index(bodies[0]) :]
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    if not all(np.allclose(model.body_quat[c], identity) for c in chain):
        return None
    if not all(np.allclose(model.body_pos[c], 0.0) for c in chain[: chain.index(bodies[0])]):
        return None  # the arm's base frame is the world frame
    if not np.allclose(model.site_quat[ids.tcp_site], identity):
        return None
    pos = [model.body_pos[c] for c in bodies]
    rest = [model.body_pos[c] for c in between if c not in bodies]
    tcp = model.site_pos[ids.tcp_site]
    base = model.body_pos[bodies[0]]
    lateral_ok = (
        np.allclose(base, 0.0)
        and np.allclose(pos[1][:2], 0.0)
        and abs(pos[2][0]) < 1e-12
        and np.allclose(pos[3][:2], 0.0)
        and np.allclose(pos[4][:2], 0.0)
        and np.allclose(pos[5][:2], 0.0)
        and all(np.allclose(r[:2], 0.0) for r in rest)
        and np.allclose(tcp[:2], 0.0)
    )
    if not lateral_ok:
        return None
    return _WristGeometry(
        shoulder=float(pos[1][2]),
        offset=float(pos[2][1]),
        upper=float(pos[2][2]),
        forearm=float(pos[3][2] + pos[4][2]),
        tool=float(pos[5][2] + sum(r[2] for r in rest) + tcp[2]),
    )


def _wrap_into(angle: float, lo: float, hi: float) -> list[float]:
    """Every angle + 2 pi k inside [lo, hi] (within 1e-9, clipped onto the range)."""
    tau = 2.0 * math.pi
    a = angle - tau * math.ceil((angle - hi - 1e-9) / tau)
    out = []
    while a >= lo - 1e-9:
        out.append(min(max(a, lo), hi))
        a -= tau
    return out


def _rotation_rows(quaternion) -> list[list[float]]:
    """The rotation matrix of a unit quaternion (w, x, y, z) as three rows of floats
    (se3.quat_to_matrix in plain floats, for the closed-form IK's hot path)."""
    w, x, y, z = (float(v) for v in quaternion)
    return [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]


def _closed_form(g: _WristGeometry, target: Pose, lower: np.ndarray, upper: np.ndarray):
    """Joint solutions (k, 6) of tcp_to_world `target` within [lower, upper]: two shoulder
    branches (q1) x two elbow branches (q3) x two wrist branches (q5 sign), joints 4 and 6
    at every 2 pi shift their ranges allow."""
    return _closed_form_rows(g, target.position, _rotation_rows(target.quaternion), lower, upper)


def _closed_form_rows(g: _WristGeometry, position, rot, lower: np.ndarray, upper: np.ndarray):
    """`_closed_form` of the TCP at `position` with the rotation `rot` (rows of floats; plain
    float arithmetic: this runs once per waypoint of every approach line)."""
    lo, hi = lower.tolist(), upper.tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot
    px, py, pz = (float(v) for v in position)
    wx, wy, wz = px - g.tool * r02, py - g.tool * r12, pz - g.tool * r22
    rho2 = wx * wx + wy * wy
    if rho2 < g.offset**2:
        return np.zeros((0, 6))
    reach = math.sqrt(rho2 - g.offset**2)
    z = wz - g.shoulder
    c3 = (reach * reach + z * z - g.upper**2 - g.forearm**2) / (2.0 * g.upper * g.forearm)
    if abs(c3) > 1.0 + 1e-12:
        return np.zeros((0, 6))
    elbow = math.acos(min(max(c3, -1.0), 1.0))

    def inside(v: float, j: int) -> bool:
        return lo[j] - 1e-9 <= v <= hi[j] + 1e-9

    out = []
    for xp in (reach, -reach):  # the arm's plane faces the wrist centre, or turns its back
        q1 = math.atan2(wy, wx) - math.atan2(g.offset, xp)
        q1 = (q1 + math.pi) % (2.0 * math.pi) - math.pi
        c1, s1 = math.cos(q1), math.sin(q1)
        for q3 in (elbow, -elbow) if elbow > 0.0 else (elbow,):
            q2 = math.atan2(xp, z) - math.atan2(
                g.forearm * math.sin(q3), g.upper + g.forearm * math.cos(q3)
            )
            q2 = (q2 + math.pi) % (2.0 * math.pi) - math.pi
            if not (inside(q1, 0) and inside(q2, 1) and inside(q3, 2)):
                continue
            ca, sa = math.cos(q2 + q3), math.sin(q2 + q3)
            # m = R03^T rot = Rz(q4) Ry(q5) Rz(q6); R03's columns are
            # (c1 ca, s1 ca, -sa), (-s1, c1, 0) and (c1 sa, s1 sa, ca).
            a0, a1, a2 = c1 * ca, s1 * ca, -sa
            b0, b1 = -s1, c1
            e0, e1, e2 = c1 * sa, s1 * sa, ca
            m00 = a0 * r00 + a1 * r10 + a2 * r20
            m02 = a0 * r02 + a1 * r12 + a2 * r22
            m10 = b0 * r00 + b1 * r10
            m12 = b0 * r02 + b1 * r12
            m20 = e0 * r00 + e1 * r10 + e2 * r20
            m21 = e0 * r01 + e1 * r11 + e2 * r21
            m22 = e0 * r02 + e1 * r12 + e2 * r22
            sb = math.hypot(m02, m12)
            if sb < 1e-9:  # wrist straight: only q4 + q6 matters, q4 = 0 (q5 = pi is beyond
                if m22 < 0.0:  # joint 5's range)
                    continue
                wrists = [(0.0, 0.0, math.atan2(m10, m00))]
            else:
                q4 = math.atan2(m12, m02)
                q5 = math.atan2(sb, m22)
                q6 = math.atan2(m21, -m20)
                wrists = [(q4, q5, q6), (q4 + math.pi, -q5, q6 + math.pi)]
            for q4, q5, q6 in wrists:
                if not inside(q5, 4):
                    continue
                for v4 in _wrap_into(q4, lo[3], hi[3]):
                    for v6 in _wrap_into(q6, lo[5], hi[5]):
                        out.append([q1, q2, q3, v4, q5, v6])
    return np.clip(np.array(out, dtype=float).reshape(-1, 6), lower, upper)


def _squared_norms(r: np.ndarray) -> tuple[float, float]:
    """|r[:3]|^2 and |r[3:]|^2 of a wrench (6,) (in floats: this runs every physics step)."""
    a, b, c, x, y, z = r.tolist()
    return a * a + b * b + c * c, x * x + y * y + z * z


# --- the robot --------------------------------------------------------------------------------


class Robot:
    """The arm, its F/T sensor and its gripper acting on a Scene.

    Every primitive steps the scene's physics and returns a result with decimated samples
    (every `motion.sample_period` s). `rng` feeds the F/T noise (when configured) and the
    random drops.
    """

    def __init__(
        self,
        scene: Scene,
        platform: PlatformConfig | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.scene = scene
        self.platform = platform or scene.platform
        self.model = scene.model
        self.data = scene.data
        self.ids = scene.ids
        self.kin = Kinematics(scene)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        m = self.model
        self.dt = float(m.opt.timestep)
        ft = self.platform.ft
        self.check_steps = int(ft.check_every)
        self.free_steps = max(self.check_steps, 5)
        self._f2 = ft.force_threshold_n**2
        self._t2 = ft.torque_threshold_nm**2
        self._noise = np.array([ft.noise_force_n] * 3 + [ft.noise_torque_nm] * 3)
        ids = self.ids
        spans = [ids.ft_force, ids.ft_torque, ids.ft_accel, ids.ft_gyro]
        if [s.start for s in spans] != [spans[0].start + 3 * i for i in range(4)]:
            raise PlanningError(
                "ft_force, ft_torque, ft_accel, ft_gyro must be consecutive sensors"
            )
        self._sens = slice(spans[0].start, spans[0].start + 12)
        self._arm_ctrl = slice(int(ids.arm_act.min()), int(ids.arm_act.max()) + 1)
        if list(ids.arm_act) != list(range(self._arm_ctrl.start, self._arm_ctrl.stop)):
            raise PlanningError("the arm actuators must be consecutive")
        self._grip_ctrl = int(ids.gripper_act)
        self._load_mass, self._load_com = self._rigid_load()
        self.payload_mass = 0.0
        self.payload_com = np.zeros(3)
        self._update_residual_map()
        self._gap_target = float(self.data.ctrl[self._grip_ctrl])

    # -- F/T model -------------------------------------------------------------------------

    def _rigid_load(self) -> tuple[float, np.ndarray]:
        """Mass (kg) and centre of mass (sensor frame, m) of everything below the sensor."""
        m, d, ids = self.model, self.data, self.ids
        mujoco.mj_forward(m, d)
        b = ids.gripper_body
        rot = d.site_xmat[ids.ft_site].reshape(3, 3)
        com = rot.T @ (d.subtree_com[b] - d.site_xpos[ids.ft_site])
        return float(m.body_subtreemass[b]), com

    def set_payload(self, mass: float, com_in_sensor: np.ndarray | None = None) -> None:
        """Add a held payload (kg, centre of mass in the sensor frame, m) to the F/T model."""
        self.payload_mass = float(mass)
        self.payload_com = (
            np.zeros(3) if com_in_sensor is None else np.asarray(com_in_sensor, float)
        )
        self._update_residual_map()

    def _update_residual_map(self) -> None:
        m_tot = self._load_mass + self.payload_mass
        mc = self._load_mass * self._load_com + self.payload_mass * self.payload_com
        skew = np.array([[0.0, -mc[2], mc[1]], [mc[2], 0.0, -mc[0]], [-mc[1], mc[0], 0.0]])
        w = np.zeros((6, 12))
        w[:3, :3] = np.eye(3)
        w[3:, 3:6] = np.eye(3)
        w[:3, 6:9] = -m_tot * np.eye(3)
        w[3:, 6:9] = -skew
        self._residual_map = w

    def wrench(self) -> np.ndarray:
        """F/T reading (6,): force (N) then torque (N m) in the sensor frame (noise included)."""
        s = self.data.sensordata[self._sens][:6].copy()
        if self._noise.any():
            s += self.rng.normal(0.0, 1.0, 6) * self._noise
        return s

    def expected_wrench(self) -> np.ndarray:
        """Wrench (6,) expected from gravity and motion of the gripper (+ payload)."""
        s = self.data.sensordata[self._sens].copy()
        s[:6] = 0.0
        return -(self._residual_map @ s)

    def residual(self) -> np.ndarray:
        """Measured minus expected wrench (6,), sensor frame."""
        r = self._residual_map @ self.data.sensordata[self._sens]
        if self._noise.any():
            r = r + self.rng.normal(0.0, 1.0, 6) * self._noise
        return r

    # -- execution -------------------------------------------------------------------------

    def _execute(
        self,
        arm: np.ndarray,
        gap: np.ndarray | float,
        *,
        monitor: bool,
        name: str,
        steps: int | None = None,
        thresholds: tuple[float, float] | None = None,
    ) -> tuple[str, Collision | None, Samples, float]:
        """Follow arm targets (n, 6) and gripper gap targets ((n,) or scalar), one row per
        control period of `steps` physics steps; stop at an F/T collision when monitoring."""
        m, d = self.model, self.data
        steps = steps or (self.check_steps if monitor else self.free_steps)
        arm = np.atleast_2d(arm)
        n = len(arm)
        gaps = np.broadcast_to(np.asarray(gap, dtype=float), (n,))
        period = steps * self.dt
        dec = max(1, round(self.platform.motion.sample_period / period))
        k = (n + dec - 1) // dec + 1  # every dec-th row, and the row of a collision
        t_log = np.empty(k)
        q_log = np.empty((k, 6))
        ft_log = np.empty((k, 6))
        gap_log = np.empty(k)
        res_log = np.empty((k, 6))
        ctrl = d.ctrl
        arm_ctrl = ctrl[self._arm_ctrl]  # views into the live buffers
        sens = d.sensordata[self._sens]  # F/T reading (6) and the gripper's motion (6)
        ft = sens[:6]
        arm_q = self.ids.arm_qpos
        q0 = int(arm_q[0])
        arm_qpos = (  # a view when the joints' qpos are consecutive (they are for the arm)
            d.qpos[q0 : q0 + 6] if np.array_equal(arm_q, np.arange(q0, q0 + 6)) else None
        )
        w = self._residual_map
        f2, t2 = (
            (self._f2, self._t2) if thresholds is None else (thresholds[0] ** 2, thresholds[1] ** 2)
        )
        gi = self._grip_ctrl
        gap_i = self.ids.finger_gap
        sensordata = d.sensordata
        noisy = bool(self._noise.any())
        step = mujoco.mj_step
        ended = "done"
        collision = None
        j = 0
        r = None
        for i in range(n):
            arm_ctrl[:] = arm[i]
            ctrl[gi] = gaps[i]
            step(m, d, steps)
            if monitor:
                r = w @ sens
                if noisy:
                    r += self.rng.normal(0.0, 1.0, 6) * self._noise
                rf, rt = _squared_norms(r)
                if rf > f2 or rt > t2:
                    collision = Collision(float(d.time), r[:3].copy(), r[3:].copy(), name)
                    ended = "collision"
            if i % dec == 0 or collision is not None:
                t_log[j] = d.time
                q_log[j] = d.qpos[arm_q] if arm_qpos is None else arm_qpos
                ft_log[j] = ft
                gap_log[j] = sensordata[gap_i]
                if monitor and not noisy:
                    res_log[j] = r
                else:
                    np.dot(w, sens, out=res_log[j])
                j += 1
            if collision is not None:
                # Stop: hold the arm where it is.
                arm_ctrl[:] = d.qpos[arm_q]
                break
        self._gap_target = float(gaps[min(i, n - 1)]) if n else self._gap_target
        samples = Samples(t_log[:j], q_log[:j], ft_log[:j], gap_log[:j], res_log[:j])
        return ended, collision, samples, period

    def commanded_q(self) -> np.ndarray:
        """The arm's current joint targets (6,): where every new trajectory starts, so that the
        servo targets never jump (the measured q lags them by the tracking error)."""
        return self.data.ctrl[self._arm_ctrl].copy()

    def _duration(self, q0: np.ndarray, q1: np.ndarray) -> float:
        arm = self.platform.arm
        return max(arm.min_move_time, 1.875 * float(np.max(np.abs(q1 - q0))) / arm.joint_speed)

    def _result(self, primitive, ended, ok, t0, samples, collision=None, payload=None):
        return PrimitiveResult(
            primitive=primitive,
            ended=ended,
            ok=ok,
            t_start=t0,
            t_end=float(self.data.time),
            gap=self.scene.finger_gap(),
            samples=samples,
            collision=collision,
            payload_mass=payload,
        )

    def follow_path(
        self,
        waypoints: np.ndarray,
        *,
        monitor: bool = False,
        name: str = "move",
        duration: float | None = None,
    ) -> PrimitiveResult:
        """Follow joint waypoints (k, 6) from the current configuration (min-jerk along the
        path, peak joint speed from the config); the gripper holds its gap target."""
        t0 = float(self.data.time)
        q0 = self.commanded_q()
        path = np.vstack([q0, np.atleast_2d(waypoints)])
        seg = np.max(np.abs(np.diff(path, axis=0)), axis=1)
        if duration is None:
            arm = self.platform.arm
            duration = max(arm.min_move_time, 1.875 * float(seg.sum()) / arm.joint_speed)
        steps = self.check_steps if monitor else self.free_steps
        traj = path_trajectory(path, duration, steps * self.dt)
        ended, col, samples, _ = self._execute(traj, self._gap_target, monitor=monitor, name=name)
        return self._result(name, ended, ended == "done", t0, samples, col)

    def move_joints(
        self, q: np.ndarray, *, monitor: bool = False, name: str = "move"
    ) -> PrimitiveResult:
        """Point-to-point joint move to q (6,)."""
        return self.follow_path(np.asarray(q, dtype=float)[None], monitor=monitor, name=name)

    def hold(
        self, duration: float, *, monitor: bool = False, name: str = "hold"
    ) -> PrimitiveResult:
        """Keep the current targets for `duration` s."""
        t0 = float(self.data.time)
        steps = self.check_steps if monitor else self.free_steps
        n = max(1, int(np.ceil(duration / (steps * self.dt))))
        target = self.data.ctrl[self._arm_ctrl].copy()
        arm = np.repeat(target[None], n, axis=0)
        ended, col, samples, _ = self._execute(arm, self._gap_target, monitor=monitor, name=name)
        return self._result(name, ended, ended == "done", t0, samples, col)

    def move_line(self, target: Pose, speed: float, *, monitor: bool, name: str) -> PrimitiveResult:
        """Straight-line TCP motion to `target` (tcp_to_world) at peak speed `speed` (m/s)."""
        t0 = float(self.data.time)
        q0 = self.commanded_q()
        way = self.kin.line(q0, target, self.platform.motion.line_step)
        if way is None:
            return self._result(name, "no_ik", False, t0, Samples.empty())
        length = float(np.linalg.norm(self.kin.fk(q0).position - np.asarray(target.position)))
        duration = max(0.1, 1.875 * length / speed)
        steps = self.check_steps if monitor else self.free_steps
        traj = path_trajectory(way, duration, steps * self.dt)
        ended, col, samples, _ = self._execute(traj, self._gap_target, monitor=monitor, name=name)
        return self._result(name, ended, ended == "done", t0, samples, col)

    def _gripper_move(
        self,
        target_gap: float,
        full_time: float,
        settle: float,
        *,
        monitor: bool,
        name: str,
        thresholds: tuple[float, float] | None = None,
    ):
        steps = self.check_steps if monitor else self.free_steps
        period = steps * self.dt
        start = self._gap_target
        duration = full_time * abs(target_gap - start) / self.platform.gripper.max_opening
        n_move = max(1, int(np.ceil(duration / period)))
        n_hold = max(1, int(np.ceil(settle / period)))
        gaps = np.concatenate(
            [
                start + (target_gap - start) * min_jerk(np.arange(1, n_move + 1) / n_move),
                np.full(n_hold, target_gap),
            ]
        )
        arm = np.repeat(self.data.ctrl[self._arm_ctrl][None], len(gaps), axis=0)
        return self._execute(arm, gaps, monitor=monitor, name=name, thresholds=thresholds)

    # -- primitives of a trial -------------------------------------------------------------

    def approach(
        self,
        grasp_in_world: Pose,
        pregrasp_distance: float | None = None,
        path: np.ndarray | None = None,
    ) -> PrimitiveResult:
        """Go to the pre-grasp pose (`pregrasp_distance` back along the TCP's -z; by `path`, a
        planner's joint waypoints ending there, or a joint-space move), then straight along +z
        to the grasp. F/T-monitored throughout. Ends 'done', 'collision' or 'no_ik'."""
        t0 = float(self.data.time)
        dist = (
            self.platform.motion.pregrasp_distance
            if pregrasp_distance is None
            else pregrasp_distance
        )
        pre = grasp_in_world @ Pose(np.array([0.0, 0.0, -dist]), np.array([1.0, 0.0, 0.0, 0.0]))
        if path is None:
            sol = self.kin.solve(pre, self.scene.arm_q(), self.rng)
            if sol is None:
                return self._result("approach", "no_ik", False, t0, Samples.empty())
            path = sol.q[None]
        first = self.follow_path(path, monitor=True, name="approach")
        if not first.ok:
            return self._result("approach", first.ended, False, t0, first.samples, first.collision)
        line = self.move_line(
            grasp_in_world, self.platform.motion.approach_speed, monitor=True, name="approach"
        )
        samples = _concat(first.samples, line.samples)
        return self._result("approach", line.ended, line.ok, t0, samples, line.collision)

    def close_gripper(self) -> PrimitiveResult:
        """Close the fingers (force-limited) and check closure: 'holding' when the gap stays
        above `void_gap` (something between the fingers), 'void' otherwise. F/T-monitored with
        the closing thresholds: the first finger to touch pushes the object until the second
        arrives (paper §5.1: the object may shift while the gripper closes), which the sensor
        reads; a collision is a push well beyond that."""
        t0 = float(self.data.time)
        g, ft = self.platform.gripper, self.platform.ft
        ended, col, samples, _ = self._gripper_move(
            0.0, g.close_time, 0.15, monitor=True, name="close",
            thresholds=(ft.closing_force_threshold_n, ft.closing_torque_threshold_nm),
        )  # fmt: skip
        if ended == "collision":
            return self._result("close", ended, False, t0, samples, col)
        gap = self.scene.finger_gap()
        holding = gap > g.void_gap
        return self._result("close", "holding" if holding else "void", holding, t0, samples)

    def open_gripper(self, settle: float = 0.1) -> PrimitiveResult:
        """Open the fingers fully; the payload model is cleared."""
        t0 = float(self.data.time)
        g = self.platform.gripper
        ended, col, samples, _ = self._gripper_move(
            g.max_opening, g.open_time, settle, monitor=False, name="open"
        )
        self.set_payload(0.0)
        return self._result("open", ended, ended == "done", t0, samples, col)

    def weigh(self, duration: float = 0.1) -> float:
        """Mass (kg) the F/T sensor carries beyond the gripper, from the force along the
        accelerometer's reading averaged over `duration` s of holding still."""
        self.hold(duration)
        steps = 10
        acc = 0.0
        for _ in range(steps):
            mujoco.mj_step(self.model, self.data)
            s = self.data.sensordata[self._sens]
            a = s[6:9]
            acc += float(s[0:3] @ a) / float(a @ a) - self._load_mass
        return acc / steps

    def lift(self, height: float | None = None) -> PrimitiveResult:
        """Raise the TCP `height` m straight up, then check that the fingers did not close
        further (paper §5.1): 'held' or 'slipped'. The payload is weighed and added to the F/T
        model when held."""
        t0 = float(self.data.time)
        mo, g = self.platform.motion, self.platform.gripper
        height = mo.lift_height if height is None else height
        gap_before = self.scene.finger_gap()
        start = self.scene.tcp_pose()
        target = Pose(start.position + np.array([0.0, 0.0, height]), start.quaternion)
        move = self.move_line(target, mo.lift_speed, monitor=False, name="lift")
        if not move.ok:
            return self._result("lift", move.ended, False, t0, move.samples)
        hold = self.hold(0.2, name="lift")
        samples = _concat(move.samples, hold.samples)
        gap = self.scene.finger_gap()
        held = gap > g.void_gap and gap > gap_before - g.slip_gap
        mass = self.weigh() if held else 0.0
        if held:
            self.set_payload(max(mass, 0.0), self._payload_com_estimate())
        return self._result("lift", "held" if held else "slipped", held, t0, samples, payload=mass)

    def _payload_com_estimate(self) -> np.ndarray:
        """Payload centre of mass (sensor frame) from the static torque: tau = c x F gives c
        up to its component along F; that component is set to the TCP's depth."""
        s = self.data.sensordata[self._sens]
        f = s[0:3] - self._load_mass * s[6:9]
        tau = s[3:6] - np.cross(self._load_mass * self._load_com, s[6:9])
        ff = float(f @ f)
        if ff < 1e-6:
            return np.zeros(3)
        c_perp = np.cross(f, tau) / ff
        tcp = self.data.site_xpos[self.ids.tcp_site] - self.data.site_xpos[self.ids.ft_site]
        tcp_s = self.data.site_xmat[self.ids.ft_site].reshape(3, 3).T @ tcp
        u = f / np.sqrt(ff)
        return c_perp + u * float(tcp_s @ u)

    def drop_pose(self) -> Pose:
        """TCP pose for dropping: above the drop position at `motion.drop_height`, pointing
        down, keeping the current yaw of the closing line."""
        mo = self.platform.motion
        cur = quat_to_matrix(self.scene.tcp_pose().quaternion)
        y = cur[:, 1].copy()
        y[2] = 0.0
        if np.linalg.norm(y) < 1e-6:
            y = np.array([0.0, 1.0, 0.0])
        y /= np.linalg.norm(y)
        z = np.array([0.0, 0.0, -1.0])
        x = np.cross(y, z)
        quat = matrix_to_quat(np.column_stack([x, y, z]))
        return Pose(np.array([*mo.drop_position, mo.drop_height]), quat)

    def move_to_drop(self) -> PrimitiveResult:
        """Joint-space move to the drop pose (about 0.5 m above the floor)."""
        t0 = float(self.data.time)
        sol = self.kin.solve(self.drop_pose(), self.scene.arm_q(), self.rng)
        if sol is None:
            return self._result("drop_move", "no_ik", False, t0, Samples.empty())
        res = self.move_joints(sol.q, name="drop_move")
        return self._result("drop_move", res.ended, res.ok, t0, res.samples)

    def park(self) -> PrimitiveResult:
        """Joint move to the park configuration (out of the cameras' view)."""
        return self.move_joints(np.asarray(self.platform.arm.park), name="park")

    def settle(self, max_time: float | None = None) -> SettleResult:
        """Step until the object is at rest (speed below `drop_area.settle_speed` m/s, angular
        speed x 0.1 m likewise, for `settle_window` s) or `max_time` s have passed."""
        da = self.platform.drop_area
        max_time = da.settle_time if max_time is None else max_time
        m, d = self.model, self.data
        dof = self.ids.object_dof
        t0 = float(d.time)
        if dof < 0:
            return SettleResult(True, 0.0, self.scene.object_pose())
        steps = 10
        need = max(1, int(np.ceil(da.settle_window / (steps * self.dt))))
        lim2 = da.settle_speed**2
        calm = 0
        n = int(np.ceil(max_time / (steps * self.dt)))
        qvel = d.qvel
        for _ in range(n):
            mujoco.mj_step(m, d, steps)
            v = qvel[dof : dof + 6]
            speed2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
            spin2 = 0.01 * (v[3] * v[3] + v[4] * v[4] + v[5] * v[5])
            calm = calm + 1 if speed2 < lim2 and spin2 < lim2 else 0
            if calm >= need:
                return SettleResult(True, float(d.time) - t0, self.scene.object_pose())
        return SettleResult(False, float(d.time) - t0, self.scene.object_pose())

    # -- placing the object ----------------------------------------------------------------

    def reachable(self, point: np.ndarray) -> bool:
        """Whether a top-down TCP 2 cm above the floor at point's (x, y) has an IK solution."""
        target = Pose(np.array([point[0], point[1], 0.02]), TOP_DOWN)
        return self.kin.solve(target, np.asarray(self.platform.arm.home), seeds=4) is not None

    def in_view(self, points: np.ndarray, margin: float = 4.0) -> bool:
        """Whether world points (n, 3) project inside both stereo images (pixels of margin)."""
        cams = self.platform.cameras
        for name in ("stereo_left", "stereo_right"):
            uv, z = self.scene.project(name, points)
            if np.any(z <= 0.0):
                return False
            if np.any(uv < margin) or np.any(uv[:, 0] > cams.width - 1 - margin):
                return False
            if np.any(uv[:, 1] > cams.height - 1 - margin):
                return False
        return True

    def object_points(self) -> np.ndarray:
        """Corners (8, 3) of the object's bounding box, in the world (ground truth)."""
        obj = self.scene.obj
        if obj is None:
            raise PlanningError("the scene has no object")
        lo, hi = obj.mesh.bounds
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        return self.scene.object_pose().apply(corners)

    def check_placement(self) -> tuple[str, ...]:
        """Why the object's current pose is unusable (empty when it is fine): 'outside' the
        drop area, 'out_of_view' of a stereo camera, 'out_of_reach' of the arm."""
        da = self.platform.drop_area
        pose = self.scene.object_pose()
        centre = pose.apply(np.asarray(self.scene.obj.mesh.centroid))
        reasons = []
        if not (da.x[0] <= centre[0] <= da.x[1] and da.y[0] <= centre[1] <= da.y[1]):
            reasons.append("outside")
        if not self.in_view(self.object_points()):
            reasons.append("out_of_view")
        if not reasons and not self.reachable(centre):
            reasons.append("out_of_reach")
        return tuple(reasons)

    def drop_object_randomly(self, rng: np.random.Generator) -> PlacementResult:
        """Let the object fall from a random pose above a random point of the drop area (arm
        parked) until it rests at a usable pose; retries up to `drop_area.max_attempts`.
        Release poses where the object would touch the parked arm are drawn again."""
        da = self.platform.drop_area
        park = np.asarray(self.platform.arm.park, dtype=float)
        if np.max(np.abs(self.scene.arm_q() - park)) > 1e-2:
            self.park()
        reasons: tuple[str, ...] = ()
        for attempt in range(1, da.max_attempts + 1):
            for _draw in range(100):
                position = np.array(
                    [rng.uniform(*da.x), rng.uniform(*da.y), rng.uniform(*da.release_height)]
                )
                quat = random_quaternions(1, rng)[0]
                # Release the object's centroid (not its origin) above the chosen point.
                centroid = np.asarray(self.scene.obj.mesh.centroid)
                offset = Pose(np.zeros(3), quat).apply(centroid)
                self.scene.set_object_pose(Pose(position - offset, quat))  # and mj_forward
                if not robot_contacts(self.scene, include_pads_on_object=True):
                    break
            else:
                raise PlanningError("no release pose of the drop area clears the parked arm")
            settled = self.settle()
            reasons = () if settled.settled else ("not_settled",)
            reasons = reasons + self.check_placement()
            if not reasons:
                return PlacementResult(True, attempt, settled.object_pose, ())
        return PlacementResult(False, da.max_attempts, self.scene.object_pose(), reasons)


def _concat(a: Samples, b: Samples) -> Samples:
    return Samples(
        np.concatenate([a.t, b.t]),
        np.concatenate([a.q, b.q]),
        np.concatenate([a.ft, b.ft]),
        np.concatenate([a.gap, b.gap]),
        np.concatenate([a.residual, b.residual]),
    )


def robot_contacts(scene: Scene, *, include_pads_on_object: bool = False) -> list[Contact]:
    """Ground-truth contacts of arm/gripper geoms with the floor or the object (the paper's
    supervisor; logging only, never the robot's collision detection). Finger pads touching the
    object are left out unless asked for."""
    m, d, ids = scene.model, scene.data, scene.ids
    robot = set(int(g) for g in ids.robot_geoms)
    pads = set(int(g) for g in ids.pad_geoms)
    world = {ids.floor_geom, *(int(g) for g in ids.object_geoms)}
    objects = set(int(g) for g in ids.object_geoms)
    out = []
    frc = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in robot and g2 in world:
            rg, og = g1, g2
        elif g2 in robot and g1 in world:
            rg, og = g2, g1
        else:
            continue
        if not include_pads_on_object and rg in pads and og in objects:
            continue
        mujoco.mj_contactForce(m, d, i, frc)
        out.append(Contact(m.geom(rg).name, m.geom(og).name, np.array(c.pos), float(frc[0])))
    return out
