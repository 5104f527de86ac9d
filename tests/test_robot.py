"""The robot's skills: IK, trajectories, F/T collision detection, closure checks, drops."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from graspexp.robot import (
    TOP_DOWN,
    Robot,
    min_jerk,
    path_trajectory,
    robot_contacts,
)
from graspexp.scene import build_scene
from graspexp.se3 import Pose, axis_angle_to_quat, matrix_to_quat, quat_angle, quat_mul, quat_rotate

objects = pytest.importorskip("graspexp.objects")
load_object = objects.load_object

G = 9.81
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
#: Top-down with the closing line along world x (across a handle lying along world y).
ACROSS_Y = matrix_to_quat(np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]))


@pytest.fixture(scope="module")
def scene(pan, platform):
    return build_scene(pan, platform)


@pytest.fixture()
def robot(scene):
    """The arm at home, the pan lying face up at (0.45, -0.05) with its handle along +y."""
    scene.reset(
        arm_q=np.asarray(scene.platform.arm.home),
        object_pose=Pose(np.array([0.45, -0.05, 0.0]), IDENTITY),
    )
    r = Robot(scene)
    r.hold(0.3)
    return r


# -- trajectories ------------------------------------------------------------------------------


def test_min_jerk_boundary_conditions():
    u = np.linspace(0, 1, 2001)
    s = min_jerk(u)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0)
    v = np.gradient(s, u)
    a = np.gradient(v, u)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and abs(a[0]) < 0.05 and abs(a[-1]) < 0.05
    assert v.max() == pytest.approx(1.875, rel=1e-3)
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
    r = Robot(scene)
    da = scene.platform.drop_area
    home = np.asarray(scene.platform.arm.home)
    targets = []
    for x in np.linspace(*da.x, 4):
        for y in np.linspace(*da.y, 5):
            for yaw in (0.0, np.pi / 2):
                targets.append(Pose(np.array([x, y, 0.02]), _tilted(0.0, 0.0, yaw)))
            # 30 degrees tilted, approaching from the robot's side and from either side.
            for azimuth in (np.pi / 2, 0.0, np.pi):
                targets.append(Pose(np.array([x, y, 0.04]), _tilted(0.5, azimuth)))
    for target in targets:
        sol = r.kin.solve(target, home)
        assert sol is not None, target
        assert r.kin.within_limits(sol.q)
        reached = r.kin.fk(sol.q)
        assert np.linalg.norm(reached.position - target.position) < 3e-4
        assert quat_angle(reached.quaternion, target.quaternion) < 3e-3


def test_ik_reports_unreachable_poses(scene):
    r = Robot(scene)
    assert r.kin.solve(Pose(np.array([1.6, 0.0, 0.3]), TOP_DOWN)) is None
    # Within the sphere of reach but pointing the gripper up from under the floor level,
    # which needs the wrist below the base: no solution within the joint limits.
    assert r.kin.solve(Pose(np.array([0.05, 0.0, -0.45]), IDENTITY)) is None
    with pytest.raises(Exception, match="no IK solution"):
        r.kin.solve_or_raise(Pose(np.array([1.6, 0.0, 0.3]), TOP_DOWN))


def test_ik_respects_joint_limits(scene):
    """Poses reached by random in-limit configurations are solved within the limits."""
    r = Robot(scene)
    rng = np.random.default_rng(3)
    lo, hi = r.kin.lower, r.kin.upper
    solved = 0
    for _ in range(12):
        q = rng.uniform(lo * 0.8, hi * 0.8)
        target = r.kin.fk(q)
        sol = r.kin.solve(target, None, rng)
        if sol is None:
            continue
        solved += 1
        assert np.all(sol.q >= lo - 1e-12) and np.all(sol.q <= hi + 1e-12)
        assert np.linalg.norm(r.kin.fk(sol.q).position - target.position) < 3e-4
    assert solved >= 9


def test_closed_form_ik_recovers_every_configuration(scene):
    """The pose of a random in-limit configuration has that configuration among its
    closed-form solutions, every solution reproduces the pose, and `solve` seeded with the
    configuration returns it (the nearest solution to the seed)."""
    r = Robot(scene)
    assert r.kin._geometry is not None  # the TX60L-class arm has a spherical wrist
    rng = np.random.default_rng(11)
    for _ in range(100):
        q = rng.uniform(r.kin.lower, r.kin.upper)
        target = r.kin.fk(q)
        sols = r.kin.solutions(target)
        assert np.min(np.max(np.abs(sols - q), axis=1)) < 1e-7
        for s in sols:
            assert r.kin.within_limits(s)
            reached = r.kin.fk(s)
            assert np.linalg.norm(reached.position - target.position) < 1e-9
            assert quat_angle(reached.quaternion, target.quaternion) < 1e-7
        sol = r.kin.solve(target, q)
        assert np.max(np.abs(sol.q - q)) < 1e-7


def test_damped_least_squares_ik_agrees_with_the_closed_form(scene):
    """The fallback for arms without a spherical wrist, run on this one: it reaches the pose of
    random configurations, and the closed form finds the configuration it found."""
    r = Robot(scene)
    closed = r.kin._geometry
    rng = np.random.default_rng(12)
    targets = [r.kin.fk(rng.uniform(r.kin.lower, r.kin.upper) * 0.8) for _ in range(8)]
    r.kin._geometry = None
    try:
        sols = [r.kin.solve(t, None, rng) for t in targets]
    finally:
        r.kin._geometry = closed
    assert sum(s is not None for s in sols) >= 6
    for t, s in zip(targets, sols, strict=True):
        if s is None:
            continue
        assert np.linalg.norm(r.kin.fk(s.q).position - t.position) < 3e-4
        branches = r.kin.solutions(t)
        # Within the DLS tolerance (2e-4 m, 2e-3 rad); near the wrist singularity q4 and q6
        # are ill-conditioned, hence the margin.
        assert np.min(np.max(np.abs(branches - s.q), axis=1)) < 0.05


def test_a_straight_line_has_one_waypoint_per_step_and_keeps_its_orientation(scene):
    """`line` from a pre-grasp 0.1 m above a grasp, in 0.01 m steps: 10 steps (round-off in
    the start's forward kinematics does not add an eleventh), on the segment, orientation
    held, each waypoint near the previous one."""
    r = Robot(scene)
    rng = np.random.default_rng(13)
    for _ in range(20):
        grasp = Pose(np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.3, 0.3), 0.05]), TOP_DOWN)
        pre = grasp @ Pose(np.array([0.0, 0.0, -0.1]), np.array([1.0, 0.0, 0.0, 0.0]))
        start = r.kin.solve(pre, scene.arm_q())
        assert start is not None
        way = r.kin.line(start.q, grasp, 0.01)
        assert way is not None and len(way) == 11
        assert np.max(np.abs(np.diff(way, axis=0))) < 0.3
        for i, q in enumerate(way):
            tcp = r.kin.fk(q)
            expect = pre.position + (grasp.position - pre.position) * i / 10
            assert np.linalg.norm(tcp.position - expect) < 3e-4
            assert quat_angle(tcp.quaternion, grasp.quaternion) < 3e-3


def test_ik_jacobian_matches_finite_differences(scene):
    """mj_jacSite (used by the IK) against finite differences of the forward kinematics."""
    r = Robot(scene)
    q = np.array([0.2, 0.3, 1.5, 0.4, 1.0, -0.3])
    r.kin.fk(q)
    jacp = np.zeros((3, scene.model.nv))
    mujoco.mj_jacSite(scene.model, r.kin.data, jacp, None, scene.ids.tcp_site)
    numeric = np.zeros((3, 6))
    eps = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = eps
        numeric[:, j] = (r.kin.fk(q + dq).position - r.kin.fk(q - dq).position) / (2 * eps)
    np.testing.assert_allclose(jacp[:, scene.ids.arm_dof], numeric, atol=1e-6)


# -- F/T sensor --------------------------------------------------------------------------------


def test_still_empty_gripper_residual_is_tiny(robot):
    assert np.linalg.norm(robot.residual()[:3]) < 0.05
    assert np.linalg.norm(robot.residual()[3:]) < 0.01
    expected = robot.expected_wrench()[:3]
    assert np.linalg.norm(expected) == pytest.approx(robot._load_mass * G, rel=2e-3)


def test_free_motion_stays_below_the_collision_threshold(robot, platform):
    """Free moves at the configured joint speed, one to a tilted pose and a dozen between random
    configurations near the park one: the F/T residual (the motion terms the model neglects)
    stays under half the force threshold, so fast moves raise no false collisions."""
    target = Pose(np.array([0.35, 0.15, 0.25]), _tilted(0.4, np.pi / 2))
    sol = robot.kin.solve(target, robot.scene.arm_q())
    moves = [sol.q]
    rng = np.random.default_rng(0)
    park = np.asarray(platform.arm.park)
    spread = np.array([1.2, 0.5, 0.5, 1.2, 0.6, 1.2])
    moves += [park + rng.uniform(-1.0, 1.0, 6) * spread for _ in range(12)]
    for q in moves:
        res = robot.move_joints(q, monitor=True)
        assert res.ended == "done"
        worst = np.linalg.norm(res.samples.residual[:, :3], axis=1).max()
        assert worst < 0.5 * platform.ft.force_threshold_n, q


# -- a scripted grasp of the pan's handle ------------------------------------------------------


def test_top_down_grasp_of_the_pan_handle_lifts_it(robot, pan):
    scene = robot.scene
    handle = Pose(np.array([0.45, -0.05 + 0.15, 0.019]), ACROSS_Y)
    approach = robot.approach(handle)
    assert approach.ended == "done", approach.collision
    assert np.linalg.norm(scene.tcp_pose().position - handle.position) < 2e-3
    close = robot.close_gripper()
    assert close.ended == "holding"
    assert 0.015 < close.gap < 0.022  # the handle is 20 mm wide
    z0 = scene.object_pose().position[2]
    lift = robot.lift(0.15)
    assert lift.ended == "held"
    assert scene.object_pose().position[2] - z0 == pytest.approx(0.15, abs=0.01)
    # Holding adds the pan's weight to the sensor.
    assert lift.payload_mass == pytest.approx(pan.mass, rel=0.03)
    rot = scene.data.site_xmat[scene.ids.ft_site].reshape(3, 3)
    force_world = rot @ scene.data.sensordata[scene.ids.ft_force]
    assert force_world[2] == pytest.approx((robot._load_mass + pan.mass) * G, abs=0.1)
    assert np.linalg.norm(robot.residual()[:3]) < 0.1  # payload added to the model
    assert robot_contacts(scene) == []  # the supervisor sees no collision
    assert len(lift.samples) > 10 and lift.samples.q.shape[1] == 6
    # Dropping: the object falls and comes to rest on the floor.
    assert robot.move_to_drop().ok
    assert robot.open_gripper().ok
    robot.park()
    settled = robot.settle(4.0)
    assert settled.settled
    assert -0.005 < scene.object_pose().position[2] < 0.1


def test_pad_contacts_with_the_object_use_the_pads_own_parameters(robot):
    """The pads' geom priority: a pad-object contact takes the pad's solref, solimp and
    friction whole (the object's own are softer and less grippy), not a mix of the two."""
    scene = robot.scene
    m, d = scene.model, scene.data
    assert robot.approach(Pose(np.array([0.45, -0.05 + 0.15, 0.019]), ACROSS_Y)).ended == "done"
    assert robot.close_gripper().ended == "holding"
    pads = set(scene.ids.pad_geoms.tolist())
    hull = m.geom("object_hull_0").id
    assert not np.allclose(m.geom_solref[hull], m.geom_solref[min(pads)])
    seen = set()
    for c in d.contact[: d.ncon]:
        pad = c.geom1 if c.geom1 in pads else c.geom2 if c.geom2 in pads else None
        if pad is None or not m.geom(int(c.geom1 + c.geom2 - pad)).name.startswith("object_"):
            continue
        seen.add(pad)
        np.testing.assert_allclose(c.solref, m.geom_solref[pad], rtol=1e-12)
        np.testing.assert_allclose(c.solimp, m.geom_solimp[pad], rtol=1e-12)
        f = m.geom_friction[pad]
        np.testing.assert_allclose(c.friction, [f[0], f[0], f[1], f[2], f[2]], rtol=1e-12)
        assert c.dim == m.geom_condim[pad] == 4
    assert seen == pads  # both pads touch the handle


def test_grasp_in_thin_air_is_void(robot):
    air = Pose(np.array([0.40, 0.15, 0.20]), TOP_DOWN)
    assert robot.approach(air).ended == "done"
    close = robot.close_gripper()
    assert close.ended == "void" and not close.ok
    assert close.gap < robot.platform.gripper.void_gap


def test_lift_reports_a_slipped_object(robot):
    """A very weak grip (0.25 N) on the tip of the handle: the pan slips out during the lift
    and the fingers close on nothing."""
    scene = robot.scene
    tip = Pose(np.array([0.45, -0.05 + 0.218, 0.019]), ACROSS_Y)
    assert robot.approach(tip).ended == "done"
    scene.model.actuator_forcerange[scene.ids.gripper_act] = [-0.25, 0.25]
    try:
        assert robot.close_gripper().ended == "holding"
        lift = robot.lift(0.15)
    finally:
        scene.model.actuator_forcerange[scene.ids.gripper_act] = [-100.0, 100.0]
    assert lift.ended == "slipped" and not lift.ok
    assert lift.gap < robot.platform.gripper.void_gap
    assert scene.object_pose().position[2] < 0.01


# -- collisions from the F/T residual ----------------------------------------------------------


def _drive_and_time(robot, target: Pose) -> tuple[float, float]:
    """Move straight to `target` (monitored like the robot does) and return the first
    ground-truth contact time and the F/T detection time."""
    scene = robot.scene
    way = robot.kin.line(scene.arm_q(), target, 0.005)
    assert way is not None
    length = np.linalg.norm(robot.kin.fk(way[0]).position - target.position)
    traj = path_trajectory(way, 1.875 * length / 0.08, robot.check_steps * robot.dt)
    thr_f, thr_t = robot.platform.ft.force_threshold_n, robot.platform.ft.torque_threshold_nm
    first = None
    for row in traj:
        scene.data.ctrl[scene.ids.arm_act] = row
        mujoco.mj_step(scene.model, scene.data, robot.check_steps)
        if first is None and robot_contacts(scene, include_pads_on_object=True):
            first = scene.data.time
        r = robot.residual()
        if np.linalg.norm(r[:3]) > thr_f or np.linalg.norm(r[3:]) > thr_t:
            return first, scene.data.time
    return first, None


def test_driving_into_the_floor_is_an_ft_collision(robot):
    """The foam yields under the fingertips for about a centimetre (paper §5.1: the gripper
    pushes slightly into it to grasp thin objects); pushing on is a collision."""
    below = Pose(np.array([0.40, -0.20, -0.03]), TOP_DOWN)
    pre = below @ Pose(np.array([0.0, 0.0, -0.08]), IDENTITY)
    robot.move_joints(robot.kin.solve(pre, robot.scene.arm_q()).q)
    state = robot.scene.data.qpos.copy(), robot.scene.data.qvel.copy(), robot.scene.data.time
    first, detected = _drive_and_time(robot, below)
    assert first is not None and detected is not None
    # The TCP is midway along the 20 mm pads: the fingertips are 10 mm below it.
    depth = -(robot.scene.tcp_pose().position[2] - 0.010)
    assert 0.005 < depth < 0.020, depth
    assert detected - first < 0.2
    # The primitive itself stops on it.
    d = robot.scene.data
    d.qpos[:], d.qvel[:], d.time = state
    d.ctrl[robot.scene.ids.arm_act] = d.qpos[robot.scene.ids.arm_qpos]
    mujoco.mj_forward(robot.scene.model, d)
    res = robot.move_line(below, 0.08, monitor=True, name="approach")
    assert res.ended == "collision" and not res.ok
    assert res.collision is not None and res.collision.during == "approach"
    assert robot.scene.tcp_pose().position[2] - 0.010 > -0.025  # stopped before pushing far in


def test_driving_into_the_object_is_an_ft_collision(robot):
    """The open fingers come down on the pan's disk bottom (inside the rim)."""
    onto = Pose(np.array([0.45, -0.05, -0.01]), TOP_DOWN)
    pre = onto @ Pose(np.array([0.0, 0.0, -0.08]), IDENTITY)
    robot.move_joints(robot.kin.solve(pre, robot.scene.arm_q()).q)
    first, detected = _drive_and_time(robot, onto)
    assert first is not None and detected is not None
    assert detected - first <= 0.006


# -- drops ------------------------------------------------------------------------------------


def test_a_dropped_object_settles_within_seconds(robot):
    rng = np.random.default_rng(7)
    robot.park()
    placed = robot.drop_object_randomly(rng)
    assert placed.ok and placed.attempts <= robot.platform.drop_area.max_attempts
    pose = placed.object_pose
    da = robot.platform.drop_area
    centre = pose.apply(robot.scene.obj.mesh.centroid)
    assert da.x[0] <= centre[0] <= da.x[1] and da.y[0] <= centre[1] <= da.y[1]
    assert robot.in_view(robot.object_points())
    # At rest: another second changes nothing.
    robot.hold(1.0)
    assert np.linalg.norm(robot.scene.object_pose().position - pose.position) < 2e-3


def test_the_supervisor_never_releases_the_object_onto_the_parked_arm(robot, monkeypatch):
    """Every release that is let fall starts clear of the parked arm; a drop area whose every
    release pose touches the gripper is refused with a clear error."""
    from graspexp import robot as robot_module
    from graspexp.errors import PlanningError

    robot.park()
    touching = []
    original = robot_module.robot_contacts

    def spy(scene, **kw):
        hit = original(scene, **kw)
        touching.append(bool(hit))
        return hit

    monkeypatch.setattr(robot_module, "robot_contacts", spy)
    settle = robot.settle
    released_clear = []

    def settle_spy(*a, **kw):
        released_clear.append(not touching[-1])
        return settle(*a, **kw)

    monkeypatch.setattr(robot, "settle", settle_spy)
    rng = np.random.default_rng(5)
    for _ in range(4):
        robot.drop_object_randomly(rng)
    assert released_clear and all(released_clear)
    # A drop area reduced to the point under the parked TCP, at the fingers' height.
    tcp = robot.kin.fk(np.asarray(robot.platform.arm.park)).position
    da = robot.platform.drop_area.model_copy(
        update={"x": (tcp[0], tcp[0]), "y": (tcp[1], tcp[1]), "release_height": (tcp[2],) * 2}
    )
    monkeypatch.setattr(robot, "platform", robot.platform.model_copy(update={"drop_area": da}))
    with pytest.raises(PlanningError, match="clears the parked arm"):
        robot.drop_object_randomly(rng)


def test_drops_land_in_varied_poses_pan_both_faces_up(robot):
    rng = np.random.default_rng(11)
    robot.park()
    normals_z = []
    yaws = []
    for _ in range(16):
        placed = robot.drop_object_randomly(rng)
        assert placed.ok
        q = placed.object_pose.quaternion
        normals_z.append(quat_rotate(q, np.array([0.0, 0.0, 1.0]))[2])
        handle = quat_rotate(q, np.array([0.0, 1.0, 0.0]))
        yaws.append(np.arctan2(handle[1], handle[0]))
    normals_z = np.array(normals_z)
    assert np.any(normals_z > 0.9) and np.any(normals_z < -0.9)
    assert np.std(np.unwrap(np.sort(yaws))) > 0.5


def test_a_collision_on_the_last_control_row_is_logged(robot):
    """Samples are kept every `dec` rows and at the collision's row: a collision on the last
    row of a trajectory, off the decimation grid, once overflowed the sample buffer."""
    from graspexp.robot import path_trajectory

    below = Pose(np.array([0.40, -0.20, -0.03]), TOP_DOWN)
    pre = below @ Pose(np.array([0.0, 0.0, -0.06]), IDENTITY)
    robot.move_joints(robot.kin.solve(pre, robot.scene.arm_q()).q)
    d = robot.scene.data
    state = d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(), d.time
    way = robot.kin.line(robot.scene.arm_q(), below, 0.005)
    period = robot.check_steps * robot.dt
    dec = round(robot.platform.motion.sample_period / period)
    assert dec > 1

    def restore():
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:], d.time = state
        mujoco.mj_forward(robot.scene.model, d)

    for duration in np.linspace(1.0, 1.5, 11):
        traj = path_trajectory(way, duration, period)
        restore()
        ended, col, _, _ = robot._execute(traj, 0.07, monitor=True, name="approach")
        assert ended == "collision"
        row = round((col.time - state[4]) / period) - 1
        if row % dec:
            break
    else:
        pytest.fail("every collision fell on the decimation grid")
    # The same motion cut right after the collision's row: the collision is on the last row.
    restore()
    ended, col, samples, _ = robot._execute(traj[: row + 1], 0.07, monitor=True, name="approach")
    assert ended == "collision"
    assert samples.t[-1] == pytest.approx(col.time)
    assert len(samples) == row // dec + 2
