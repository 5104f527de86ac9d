"""The arm's kinematics: minimum-jerk trajectories, forward and inverse kinematics (closed form
and damped least squares), straight TCP lines."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from graspexp.kinematics import (
    MIN_JERK_PEAK,
    TOP_DOWN,
    Kinematics,
    min_jerk,
    path_trajectory,
)
from graspexp.scene import build_scene
from graspexp.se3 import Pose, axis_angle_to_quat, quat_angle, quat_mul

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def scene(pan, platform):
    return build_scene(pan, platform)


# -- trajectories ------------------------------------------------------------------------------


def test_min_jerk_boundary_conditions():
    u = np.linspace(0, 1, 2001)
    s = min_jerk(u)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0)
    v = np.gradient(s, u)
    a = np.gradient(v, u)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and abs(a[0]) < 0.05 and abs(a[-1]) < 0.05
    assert v.max() == pytest.approx(MIN_JERK_PEAK, rel=1e-3)
    assert MIN_JERK_PEAK == 15 / 8
    assert np.all(np.diff(s) >= 0)


def test_path_trajectory_follows_the_waypoints():
    way = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    traj = path_trajectory(way, duration=2.0, period=0.01)
    assert traj.shape == (200, 2)
    np.testing.assert_allclose(traj[-1], way[-1])
    # Every sample lies on the polyline: first leg y = 0, second leg x = 1.
    on_first = np.isclose(traj[:, 1], 0.0)
    on_second = np.isclose(traj[:, 0], 1.0)
    assert np.all(on_first | on_second)
    arc = traj[:, 0] + traj[:, 1]
    assert np.all(np.diff(arc) >= -1e-12)


# -- kinematics --------------------------------------------------------------------------------


def _tilted(tilt: float, azimuth: float, yaw: float = 0.0) -> np.ndarray:
    axis = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    return quat_mul(
        axis_angle_to_quat(axis, tilt),
        quat_mul(TOP_DOWN, axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), yaw)),
    )


def test_ik_reaches_top_down_and_tilted_grasps_over_the_drop_area(scene):
    kin = Kinematics(scene)
    da = scene.platform.drop_area
    home = np.asarray(scene.platform.arm.home)
    rng = np.random.default_rng(0)
    targets = []
    for x in np.linspace(*da.x, 4):
        for y in np.linspace(*da.y, 5):
            for yaw in (0.0, np.pi / 2):
                targets.append(Pose(np.array([x, y, 0.02]), _tilted(0.0, 0.0, yaw)))
            # 30 degrees tilted, approaching from the robot's side and from either side.
            for azimuth in (np.pi / 2, 0.0, np.pi):
                targets.append(Pose(np.array([x, y, 0.04]), _tilted(0.5, azimuth)))
    for target in targets:
        sol = kin.solve(target, home, rng)
        assert sol is not None, target
        assert kin.within_limits(sol.q)
        reached = kin.fk(sol.q)
        assert np.linalg.norm(reached.position - target.position) < 3e-4
        assert quat_angle(reached.quaternion, target.quaternion) < 3e-3


def test_ik_reports_unreachable_poses(scene):
    kin = Kinematics(scene)
    rng = np.random.default_rng(0)
    assert kin.solve(Pose(np.array([1.6, 0.0, 0.3]), TOP_DOWN), None, rng) is None
    # Within the sphere of reach but pointing the gripper up from under the floor level,
    # which needs the wrist below the base: no solution within the joint limits.
    assert kin.solve(Pose(np.array([0.05, 0.0, -0.45]), IDENTITY), None, rng) is None
    with pytest.raises(Exception, match="no IK solution"):
        kin.solve_or_raise(Pose(np.array([1.6, 0.0, 0.3]), TOP_DOWN), None, rng)


def test_ik_respects_joint_limits(scene):
    """Poses reached by random in-limit configurations are solved within the limits."""
    kin = Kinematics(scene)
    rng = np.random.default_rng(3)
    lo, hi = kin.lower, kin.upper
    solved = 0
    for _ in range(12):
        q = rng.uniform(lo * 0.8, hi * 0.8)
        target = kin.fk(q)
        sol = kin.solve(target, None, rng)
        if sol is None:
            continue
        solved += 1
        assert np.all(sol.q >= lo - 1e-12) and np.all(sol.q <= hi + 1e-12)
        assert np.linalg.norm(kin.fk(sol.q).position - target.position) < 3e-4
    assert solved >= 9


def test_closed_form_ik_recovers_every_configuration(scene):
    """The pose of a random in-limit configuration has that configuration among its
    closed-form solutions, every solution reproduces the pose, and `solve` seeded with the
    configuration returns it (the nearest solution to the seed)."""
    kin = Kinematics(scene)
    assert kin._geometry is not None  # the TX60L-class arm has a spherical wrist
    rng = np.random.default_rng(11)
    for _ in range(100):
        q = rng.uniform(kin.lower, kin.upper)
        target = kin.fk(q)
        sols = kin.solutions(target)
        assert np.min(np.max(np.abs(sols - q), axis=1)) < 1e-7
        for s in sols:
            assert kin.within_limits(s)
            reached = kin.fk(s)
            assert np.linalg.norm(reached.position - target.position) < 1e-9
            assert quat_angle(reached.quaternion, target.quaternion) < 1e-7
        sol = kin.solve(target, q, rng)
        assert np.max(np.abs(sol.q - q)) < 1e-7


def test_damped_least_squares_ik_agrees_with_the_closed_form(scene):
    """The fallback for arms without a spherical wrist, run on this one: it reaches the pose of
    random configurations, and the closed form finds the configuration it found."""
    kin = Kinematics(scene)
    closed = kin._geometry
    rng = np.random.default_rng(12)
    targets = [kin.fk(rng.uniform(kin.lower, kin.upper) * 0.8) for _ in range(8)]
    kin._geometry = None
    try:
        sols = [kin.solve(t, None, rng) for t in targets]
    finally:
        kin._geometry = closed
    assert sum(s is not None for s in sols) >= 6
    for t, s in zip(targets, sols, strict=True):
        if s is None:
            continue
        assert np.linalg.norm(kin.fk(s.q).position - t.position) < 3e-4
        branches = kin.solutions(t)
        # Within the DLS tolerance (2e-4 m, 2e-3 rad); near the wrist singularity q4 and q6
        # are ill-conditioned, hence the margin.
        assert np.min(np.max(np.abs(branches - s.q), axis=1)) < 0.05


def test_a_straight_line_has_one_waypoint_per_step_and_keeps_its_orientation(scene):
    """`line` from a pre-grasp 0.1 m above a grasp, in 0.01 m steps: 10 steps (round-off in
    the start's forward kinematics does not add an eleventh), on the segment, orientation
    held, each waypoint near the previous one."""
    kin = Kinematics(scene)
    rng = np.random.default_rng(13)
    for _ in range(20):
        grasp = Pose(np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), 0.05]), TOP_DOWN)
        pre = grasp @ Pose(np.array([0.0, 0.0, -0.1]), np.array([1.0, 0.0, 0.0, 0.0]))
        start = kin.solve(pre, scene.arm_q(), rng)
        assert start is not None
        way = kin.line(start.q, grasp, 0.01)
        assert way is not None and len(way) == 11
        assert np.max(np.abs(np.diff(way, axis=0))) < 0.3
        for i, q in enumerate(way):
            tcp = kin.fk(q)
            expect = pre.position + (grasp.position - pre.position) * i / 10
            assert np.linalg.norm(tcp.position - expect) < 3e-4
            assert quat_angle(tcp.quaternion, grasp.quaternion) < 3e-3


def test_ik_jacobian_matches_finite_differences(scene):
    """mj_jacSite (used by the IK) against finite differences of the forward kinematics."""
    kin = Kinematics(scene)
    q = np.array([0.2, 0.3, 1.5, 0.4, 1.0, -0.3])
    kin.fk(q)
    jacp = np.zeros((3, scene.model.nv))
    mujoco.mj_jacSite(scene.model, kin.data, jacp, None, scene.ids.tcp_site)
    numeric = np.zeros((3, 6))
    eps = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = eps
        numeric[:, j] = (kin.fk(q + dq).position - kin.fk(q - dq).position) / (2 * eps)
    np.testing.assert_allclose(jacp[:, scene.ids.arm_dof], numeric, atol=1e-6)
