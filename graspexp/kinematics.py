"""The arm's kinematics and joint trajectories: forward kinematics of the TCP, closed-form
inverse kinematics for the spherical wrist (damped least squares for another arm), straight
TCP lines, and the minimum-jerk time law every move follows.

Frames and units: world z up, metres, radians, seconds. The TCP frame (site `tcp`): +z
approach, +y closing line. Quaternions (w, x, y, z). Everything here works on a private MjData
or on plain arrays: nothing reads or changes the simulation's state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from graspexp.errors import PlanningError
from graspexp.scene import Scene
from graspexp.se3 import Pose, matrix_to_quat

#: TCP orientation pointing straight down (+z_tcp = -z_world, +y_tcp = +y_world): pi about y.
TOP_DOWN = np.array([0.0, 0.0, 1.0, 0.0])

#: Peak speed of the minimum-jerk law over its mean speed: ds/du = 30u^2 - 60u^3 + 30u^4 peaks
#: at u = 1/2 with 30/16 = 15/8. A move of length D in time T peaks at (15/8) D / T, so the
#: move that peaks at speed v takes T = (15/8) D / v.
MIN_JERK_PEAK = 15.0 / 8.0


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk time law s(u) = 10u^3 - 15u^4 + 6u^5 on u in [0, 1] (clipped); its peak
    slope, at u = 1/2, is MIN_JERK_PEAK."""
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


@dataclass(frozen=True)
class IKSolution:
    """q (6,) rad; position (m) and rotation (rad) errors; iterations; seed used (index)."""

    q: np.ndarray
    position_error: float
    rotation_error: float
    iterations: int
    seed: int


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
        seed: np.ndarray | None,
        rng: np.random.Generator,
        *,
        seeds: int | None = None,
    ) -> IKSolution | None:
        """Joint positions putting the TCP at `target` (tcp_to_world), within joint limits.

        For an arm of the modelled kind (see `_wrist_geometry`: a spherical wrist) the answer
        is closed-form: of all the solutions within the joint limits (up to 8 branches, joints
        4 and 6 shifted by 2 pi where their range allows), the one nearest to `seed` (default:
        the home configuration), checked by forward kinematics on the model; None when there
        is none (the pose is out of reach); `rng` is not drawn from. For another arm, damped
        least squares from the seeds: `seed`, the home configuration, then random
        configurations within limits (drawn from `rng`), returning the first converged
        solution; `seeds` caps their number.
        """
        if self._geometry is not None:
            return self._solve_closed_form(target, seed)
        count = seeds or self.cfg.seeds
        starts = []
        if seed is not None:
            starts.append(np.clip(np.asarray(seed, dtype=float), self.lower, self.upper))
        starts.append(self.home.copy())
        while len(starts) < count:
            starts.append(rng.uniform(self.lower, self.upper))
        return self._solve_dls(target, starts[:count])

    def _solve_near(self, target: Pose, seed: np.ndarray) -> IKSolution | None:
        """`solve` from `seed` alone (no other seeds, nothing random): the closed-form solution
        nearest to it, or damped least squares from it."""
        if self._geometry is not None:
            return self._solve_closed_form(target, seed)
        start = np.clip(np.asarray(seed, dtype=float), self.lower, self.upper)
        return self._solve_dls(target, [start])

    def _solve_dls(self, target: Pose, starts: list[np.ndarray]) -> IKSolution | None:
        """The first of the damped-least-squares runs from `starts` that converges, its joints
        shifted by 2 pi towards starts[0]; None when none does."""
        ref = starts[0]
        for i, q0 in enumerate(starts):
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

    def solve_or_raise(
        self, target: Pose, seed: np.ndarray | None, rng: np.random.Generator
    ) -> IKSolution:
        """`solve`, raising PlanningError when the pose has no solution."""
        sol = self.solve(target, seed, rng)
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
            sol = self._solve_near(Pose(p, quat), out[-1])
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
