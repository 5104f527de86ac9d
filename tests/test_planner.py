"""The planner on a small arm of its own: what it calls a collision, and that its paths are free.

The links are boxes: MuJoCo's capsule-box test misses a capsule that crosses a box entirely.
The self-collision tests at the end use the real scene (assets/robot/robot.xml), whose robot
geoms never collide with each other in the simulation.
"""

import time

import mujoco
import numpy as np
import pytest

from graspexp.errors import PlanningError
from graspexp.planner import Planner
from graspexp.scene import build_scene
from graspexp.se3 import Pose

ARM = """
<mujoco>
  <compiler angle="radian" inertiafromgeom="true"/>
  <default><geom mass="0.1"/><joint armature="0.01"/></default>
  <worldbody>
    <geom name="floor" type="box" size="2 2 0.05" pos="0 0 -0.05"/>
    <body name="base" pos="0 0 0">
      <geom type="cylinder" size="0.06 0.1" pos="0 0 0.1"/>
      <body name="l1" pos="0 0 0.2">
        <joint name="joint1" axis="0 0 1" range="-3 3"/>
        <geom type="sphere" size="0.03" contype="0" conaffinity="0"/>
        <body name="l2">
          <joint name="joint2" axis="0 1 0" range="-2 2"/>
          <geom type="box" pos="0.15 0 0" size="0.15 0.03 0.03"/>
          <body name="l3" pos="0.3 0 0">
            <joint name="joint3" axis="0 1 0" range="-3.1 3.1"/>
            <geom type="box" pos="0.125 0 0" size="0.12 0.025 0.025"/>
            <body name="l4" pos="0.25 0 0">
              <joint name="joint4" axis="1 0 0" range="-3 3"/>
              <geom type="sphere" size="0.02" contype="0" conaffinity="0"/>
              <body name="l5">
                <joint name="joint5" axis="0 1 0" range="-2 2"/>
                <geom type="sphere" size="0.02" contype="0" conaffinity="0"/>
                <body name="l6">
                  <joint name="joint6" axis="1 0 0" range="-3 3"/>
                  <geom type="box" size="0.05 0.03 0.03" pos="0.08 0 0"/>
                  <body name="finger" pos="0.1 0 0">
                    <joint name="finger_left" type="slide" axis="0 1 0" range="0 0.035"/>
                    <geom type="box" size="0.02 0.005 0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="object" pos="2 2 0.1">
      <freejoint name="object_free"/>
      <geom name="object_hull_0" type="box" size="0.05 0.05 0.4"/>
    </body>
  </worldbody>
  <contact><exclude body1="base" body2="l2"/></contact>
</mujoco>
"""

FLAT = np.zeros(6)  # the arm stretched out horizontally along +x, 0.2 m above the floor


@pytest.fixture
def model():
    return mujoco.MjModel.from_xml_string(ARM)


def far_object():
    return Pose(np.array([2.0, 2.0, 0.4]), np.array([1.0, 0, 0, 0]))


def test_collision_classes(model):
    p = Planner(model, floor_drop=0.0)
    p.set_object_pose(far_object())
    assert p.collision(FLAT) is None
    down = FLAT.copy()
    down[1] = 1.2  # shoulder pitched down: the forearm hits the floor
    assert p.collision(down) == "floor"
    # The object moved into the arm's way.
    p.set_object_pose(Pose(np.array([0.4, 0.0, 0.4]), np.array([1.0, 0, 0, 0])))
    assert p.collision(FLAT) == "object"
    folded = FLAT.copy()
    folded[2] = -3.0  # forearm folded back over the upper arm
    p.set_object_pose(far_object())
    assert p.collision(folded) == "self"


def test_without_object_ignores_only_the_object(model):
    p = Planner(model, floor_drop=0.0)
    p.set_object_pose(Pose(np.array([0.4, 0.0, 0.4]), np.array([1.0, 0, 0, 0])))
    down = FLAT.copy()
    down[1] = 1.2
    with p.without_object():
        assert p.collision(FLAT) is None
        assert p.collision(down) == "floor"
    assert p.collision(FLAT) == "object"


def test_lowered_floor_admits_shallow_penetration(model):
    strict = Planner(model, floor_drop=0.0)
    lenient = Planner(model, floor_drop=0.03)
    for p in (strict, lenient):
        p.set_object_pose(far_object())
    verdicts = []
    for pitch in np.linspace(0.2, 0.6, 41):  # the hand dips deeper and deeper into the floor
        q = FLAT.copy()
        q[1] = pitch
        verdicts.append((strict.collision(q), lenient.collision(q)))
    assert (None, None) in verdicts  # high enough for both
    assert ("floor", None) in verdicts  # in the foam, above the planner's floor
    assert verdicts[-1] == ("floor", "floor")  # below both
    assert (None, "floor") not in verdicts
    # The scene's model itself is untouched.
    assert model.geom_pos[model.geom("floor").id, 2] == pytest.approx(-0.05)


def _post_query(p: Planner) -> tuple[np.ndarray, np.ndarray]:
    """A tall post on the arc that joint1 sweeps from -1 to +1 radians: (start, goal)."""
    p.set_object_pose(Pose(np.array([0.5, 0.0, 0.4]), np.array([1.0, 0, 0, 0])))
    start = FLAT.copy()
    start[0] = -1.0
    goal = FLAT.copy()
    goal[0] = 1.0
    return start, goal


def test_rrt_connect_path_avoids_the_object(model):
    p = Planner(model, floor_drop=0.0)
    start, goal = _post_query(p)
    assert p.segment_collision(start, goal) == "object"
    res = p.plan(start, goal, seed=3)
    assert res.ok, res
    assert len(res.path) > 2
    np.testing.assert_allclose(res.path[0], start)
    np.testing.assert_allclose(res.path[-1], goal)
    for a, b in zip(res.path[:-1], res.path[1:], strict=True):
        assert p.segment_collision(a, b) is None
    again = p.plan(start, goal, seed=3)
    np.testing.assert_allclose(again.path, res.path)


def test_plan_grasp_rejects_grasp_and_approach(model):
    p = Planner(model, floor_drop=0.0)
    p.set_object_pose(far_object())
    grasp = FLAT.copy()
    grasp[1] = 1.2
    res = p.plan_grasp(FLAT, np.stack([FLAT, grasp]))
    assert (res.status, res.where) == ("collision_floor", "grasp")
    assert res.path is None
    # The grasp is free but the approach to it dips through the floor.
    res = p.plan_grasp(FLAT, np.stack([FLAT, grasp, FLAT]))
    assert (res.status, res.where) == ("collision_floor", "approach")
    ok = p.plan_grasp(FLAT, np.stack([FLAT, FLAT]))
    assert ok.ok and ok.where is None


def test_goal_outside_limits_is_an_error(model):
    p = Planner(model)
    goal = FLAT.copy()
    goal[0] = 4.0
    with pytest.raises(PlanningError, match="joint limits"):
        p.plan(FLAT, goal)


def test_a_seed_fixes_the_path_whatever_the_machine_load(model, monkeypatch):
    """The search and the simplification are bounded by collision checks, not by a clock: a
    planner whose checks are 20 times slower (a loaded machine) returns the same path after
    the same checks. (This query is easy enough that a clock would rarely cut it; the next
    test is the one a clock-bounded search fails.)"""
    p = Planner(model, floor_drop=0.0)
    start, goal = _post_query(p)
    first = p.plan(start, goal, seed=5)
    assert first.ok and first.checks > 100
    again = p.plan(start, goal, seed=5)
    np.testing.assert_array_equal(again.path, first.path)
    assert again.checks == first.checks
    fast = Planner.collision

    def slow(self, q):
        t = time.perf_counter()
        out = fast(self, q)
        while time.perf_counter() - t < 2e-4:
            pass
        return out

    monkeypatch.setattr(Planner, "collision", slow)
    loaded = p.plan(start, goal, seed=5)
    np.testing.assert_array_equal(loaded.path, first.path)
    assert loaded.checks == first.checks


def test_a_search_gives_up_after_its_check_budget(model):
    p = Planner(model, floor_drop=0.0, max_checks=1)
    start, goal = _post_query(p)
    assert p.plan(start, goal, seed=5).ok is False
    res = p.plan(start, goal, seed=5)
    assert res.status == "no_path" and res.where == "path"
    assert res.checks < 60  # the goal, the direct segment (~30) and the search's first states


# -- self-collision on the real robot ----------------------------------------------------------

# The elbow near its +142.5 deg stop (joint3 = 2.48 rad) and the wrist bent: the forearm folds
# back over the upper arm and the fingers dig ~11 mm into link1's column, 0.25 m above the floor.
ELBOW_FOLDED = np.array([0.0, 0.0, 2.48, 0.0, 1.5, 0.0])
# The wrist bent to near its +133.5 deg stop: the flange and the gripper's adapter press into
# link4's fork (the arm upright, far from the floor).
WRIST_FOLDED = np.array([0.0, 0.0, 0.0, 0.0, 2.3, 0.0])
# An ordinary configuration with every joint turned (no face aligned with another).
TURNED = np.array([0.3, 0.2, 1.5, 0.4, 1.0, 0.7])


@pytest.fixture(scope="module")
def scene(pan, platform):
    return build_scene(pan, platform)


def scene_planner(scene, platform, **kwargs) -> Planner:
    """The planner as a trial builds it, the pan lying in the drop area (out of the arm's way)."""
    kwargs.setdefault("finger_opening", platform.gripper.max_opening / 2.0)
    p = Planner(scene.model, floor_drop=0.03, **kwargs)
    p.set_object_pose(Pose(np.array([0.45, 0.0, 0.05]), np.array([1.0, 0, 0, 0])))
    return p


def _robot_pairs(model, data, robot_geoms) -> set[tuple[str, str]]:
    """The robot-robot contacts of `data` as sorted (geom, geom) name pairs."""
    robot = set(int(g) for g in robot_geoms)
    return {
        tuple(sorted((model.geom(int(a)).name, model.geom(int(b)).name)))
        for a, b in data.contact.geom[: data.ncon]
        if int(a) in robot and int(b) in robot
    }


def test_an_arm_folded_onto_itself_is_a_self_collision(scene, platform):
    p = scene_planner(scene, platform)
    assert p.collision(ELBOW_FOLDED) == "self"
    pairs = _robot_pairs(p.model, p.data, scene.ids.robot_geoms)
    assert ("finger_right_plate", "link1_column") in pairs  # fingers into the shoulder column
    assert p.collision(WRIST_FOLDED) == "self"
    assert ("link4_fork", "link6_flange") in _robot_pairs(p.model, p.data, scene.ids.robot_geoms)
    home = np.array(platform.arm.home)
    for goal in (ELBOW_FOLDED, WRIST_FOLDED):
        res = p.plan(home, goal)
        assert (res.status, res.where) == ("collision_self", "goal")
        assert res.path is None
    # plan_grasp says so too (its statuses are the FSM's outcomes).
    res = p.plan_grasp(home, np.stack([home, ELBOW_FOLDED]))
    assert (res.status, res.where) == ("collision_self", "grasp")


def test_floor_and_object_come_before_self(scene, platform):
    """The order of `collision`'s verdicts holds when the arm also folds onto itself."""
    p = scene_planner(scene, platform)
    into_floor = WRIST_FOLDED.copy()
    into_floor[1] = 2.0  # the arm leant 115 deg forward: the folded wrist goes into the floor
    assert p.collision(into_floor) == "floor"
    assert _robot_pairs(p.model, p.data, scene.ids.robot_geoms)  # and folds onto itself
    p.collision(ELBOW_FOLDED)
    tcp = p.data.site("tcp").xpos.copy()
    p.set_object_pose(Pose(tcp, np.array([1.0, 0, 0, 0])))  # the pan in the folded hand
    assert p.collision(ELBOW_FOLDED) == "object"
    with p.without_object():
        assert p.collision(ELBOW_FOLDED) == "self"


@pytest.mark.parametrize("opening", [0.0, 0.035])
def test_home_and_park_are_collision_free(scene, platform, opening):
    p = scene_planner(scene, platform, finger_opening=opening)
    for q in (platform.arm.home, platform.arm.park):
        assert p.collision(np.array(q)) is None
        assert p.data.ncon == 0 or not _robot_pairs(p.model, p.data, scene.ids.robot_geoms)
    res = p.plan(np.array(platform.arm.park), np.array(platform.arm.home))
    assert res.ok, res


def test_only_the_pads_of_a_closed_gripper_are_exempt(scene, platform):
    """Closed on nothing, the pads touch: by design, not a self-collision. Without the
    exemption every configuration of a closed gripper would be one."""
    closed = scene_planner(scene, platform, finger_opening=0.0)
    assert closed.collision(TURNED) is None
    strict = scene_planner(scene, platform, finger_opening=0.0, self_collision_exempt=())
    assert strict.collision(TURNED) == "self"
    assert _robot_pairs(strict.model, strict.data, scene.ids.robot_geoms) == {
        ("finger_left_pad", "finger_right_pad")
    }
    # The exemption is the pads' pair only: the fingers still hit the rest of the arm.
    assert closed.collision(ELBOW_FOLDED) == "self"


def test_the_scenes_model_keeps_its_contact_bits(scene, platform):
    m = scene.model
    fields = ("geom_contype", "geom_conaffinity", "body_contype", "body_conaffinity")
    before = {f: getattr(m, f).copy() for f in fields}
    p = scene_planner(scene, platform)
    assert p.model is not m
    for f in fields:
        np.testing.assert_array_equal(getattr(m, f), before[f], err_msg=f)
    robot = scene.ids.robot_geoms
    assert np.all(m.geom_contype[robot] == 2) and np.all(m.geom_conaffinity[robot] == 1)
    assert np.any(p.model.geom_conaffinity[robot] != m.geom_conaffinity[robot])
    # The simulation's robot still passes through itself where the planner's does not.
    d = mujoco.MjData(m)
    d.qpos[scene.ids.arm_qpos] = ELBOW_FOLDED
    d.qpos[scene.ids.finger_qpos] = platform.gripper.max_opening / 2.0
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    assert not _robot_pairs(m, d, robot)
    assert p.collision(ELBOW_FOLDED) == "self"
