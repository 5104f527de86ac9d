"""The assembled MuJoCo world: names, floor, F/T gravity, cameras, export."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from graspexp.cli import scene_command
from graspexp.config import load_platform
from graspexp.objects import load_object, object_names
from graspexp.scene import (
    ARM_JOINTS,
    STEREO_CAMERAS,
    TOP_CAMERA,
    Scene,
    SceneError,
    build_scene,
    look_at,
    stereo_rig_poses,
)
from graspexp.se3 import Pose, quat_to_matrix

G = 9.81


@pytest.fixture(scope="module")
def pan_scene(pan, platform) -> Scene:
    return build_scene(pan, platform)


@pytest.mark.parametrize("name", object_names())
def test_scene_compiles_for_every_object_config(name, platform):
    scene = build_scene(load_object(name), platform)
    m = scene.model
    for joint in (*ARM_JOINTS, "finger_left", "finger_right", "object_free"):
        assert m.joint(joint).id >= 0
    for geom in ("floor", "object_visual", "object_hull_0"):
        assert m.geom(geom).id >= 0
    for sensor in ("ft_force", "ft_torque"):
        assert m.sensor(sensor).dim[0] == 3
    assert m.site("tcp").id >= 0 and m.site("ft_site").id >= 0
    assert all(m.camera(c).id >= 0 for c in STEREO_CAMERAS)
    assert m.nq == 6 + 2 + 7 and m.nv == 6 + 2 + 6
    assert m.opt.timestep == platform.physics.timestep
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 10
    hulls = [g for g in range(m.ngeom) if m.geom(g).name.startswith("object_hull_")]
    assert len(hulls) == len(scene.obj.hulls)
    assert m.body_mass[m.body("object").id] == pytest.approx(scene.obj.mass)
    vis = m.geom("object_visual").id
    assert m.geom_contype[vis] == 0 and m.geom_conaffinity[vis] == 0 and m.geom_group[vis] == 2


def test_floor_top_is_z0_and_foam_gives_slightly(pan_scene):
    """A resting object's lowest point is within a few millimetres of z = 0."""
    scene = pan_scene
    scene.reset(object_pose=Pose(np.array([0.45, 0.0, 0.01]), np.array([1.0, 0, 0, 0])))
    for _ in range(1000):
        mujoco.mj_step(scene.model, scene.data)
    lowest = scene.object_pose().apply(scene.obj.mesh.vertices)[:, 2].min()
    assert -0.004 < lowest < 0.001
    assert np.linalg.norm(scene.object_velocity()[:3]) < 1e-3


def test_ft_reads_the_gravity_of_what_hangs_below_it(pan_scene):
    """Still and empty: the sensor carries exactly the weight below it, in any wrist pose."""
    scene = pan_scene
    m, d = scene.model, scene.data
    below = m.body_subtreemass[m.body("gripper").id]
    assert 1.3 < below < 1.7  # PG70 (1.4 kg) + adapter + sensor half
    ids = scene.ids
    for q in ([0.0, 0.3, 1.6, 0.0, 1.2, 0.0], [0.5, -0.2, 1.0, 1.0, -0.6, 2.0], [0, 0, 0, 0, 0, 0]):
        scene.reset(arm_q=np.array(q), object_pose=Pose(np.array([0.45, 0.3, 0.0]), np.eye(4)[0]))
        for _ in range(400):
            mujoco.mj_step(m, d)
        rot = d.site_xmat[ids.ft_site].reshape(3, 3)
        force_world = rot @ d.sensordata[ids.ft_force]
        np.testing.assert_allclose(force_world, [0.0, 0.0, below * G], atol=0.05)


def test_build_options_lowered_floor_and_static_object(pan, platform):
    pose = Pose(np.array([0.4, 0.1, 0.02]), np.array([1.0, 0, 0, 0]))
    scene = build_scene(pan, platform, floor_offset=0.03, object_pose=pose, static_object=True)
    m = scene.model
    assert m.geom_pos[m.geom("floor").id, 2] == pytest.approx(-0.03)
    assert scene.ids.object_qpos == -1 and m.body_jntnum[m.body("object").id] == 0
    np.testing.assert_allclose(scene.object_pose().position, pose.position)
    moved = Pose(np.array([0.5, -0.1, 0.03]), np.array([1.0, 0, 0, 0]))
    scene.set_object_pose(moved)
    np.testing.assert_allclose(scene.object_pose().position, moved.position)


def test_write_xml_reloads_the_same_model(pan_scene, tmp_path):
    path = pan_scene.write_xml(tmp_path / "scene.xml")
    m2 = mujoco.MjModel.from_xml_path(str(path))
    m = pan_scene.model
    assert (m2.nbody, m2.ngeom, m2.nu, m2.nsensor, m2.nq, m2.nmesh) == (
        m.nbody, m.ngeom, m.nu, m.nsensor, m.nq, m.nmesh
    )  # fmt: skip
    for name in STEREO_CAMERAS:
        np.testing.assert_allclose(m2.camera(name).pos, m.camera(name).pos, atol=1e-9)
    np.testing.assert_allclose(m2.body_mass, m.body_mass, rtol=1e-6)


def test_stereo_rig_geometry(pan_scene, platform):
    scene = pan_scene
    left = scene.camera_to_world("stereo_left")
    right = scene.camera_to_world("stereo_right")
    baseline = right.position - left.position
    x_axis = quat_to_matrix(left.quaternion)[:, 0]
    assert np.linalg.norm(baseline) == pytest.approx(platform.cameras.baseline)
    np.testing.assert_allclose(baseline / np.linalg.norm(baseline), x_axis, atol=1e-9)
    # The rig looks at its target: -z of the MuJoCo frame, +z of the OpenCV frame.
    target = np.asarray(platform.cameras.target)
    centre = 0.5 * (left.position + right.position)
    view = quat_to_matrix(scene.camera_to_world("stereo_left", "opencv").quaternion)[:, 2]
    np.testing.assert_allclose(view, (target - centre) / np.linalg.norm(target - centre), atol=1e-9)
    k = scene.camera_intrinsics("stereo_left")
    f = 0.5 * platform.cameras.height / np.tan(np.radians(platform.cameras.fovy_deg) / 2)
    np.testing.assert_allclose(k, [[f, 0, 319.5], [0, f, 239.5], [0, 0, 1]])
    # The whole drop area (and a margin for objects sticking out) is in both views.
    da = platform.drop_area
    corners = np.array([[x, y, 0.0] for x in da.x for y in da.y])
    for name in STEREO_CAMERAS:
        uv, z = scene.project(name, corners * np.array([1.0, 1.2, 1.0]))
        assert np.all(z > 0)
        assert np.all(uv > 20) and np.all(uv[:, 0] < 620) and np.all(uv[:, 1] < 460)
    with pytest.raises(SceneError):
        scene.camera_to_world("stereo_left", "ros")


def test_look_at_frame():
    q = look_at(np.array([1.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0]))
    r = quat_to_matrix(q)
    np.testing.assert_allclose(-r[:, 2], np.array([-1.0, 0.0, -1.0]) / np.sqrt(2), atol=1e-12)
    assert abs(r[2, 0]) < 1e-12  # image x horizontal
    assert r[2, 1] > 0  # image y up
    poses = stereo_rig_poses(load_platform())
    assert set(poses) == {*STEREO_CAMERAS, TOP_CAMERA}
    # The L: the top camera above the left one by the vertical baseline, along camera y.
    left, top = poses["stereo_left"], poses[TOP_CAMERA]
    up = quat_to_matrix(left.quaternion)[:, 1]
    vb = load_platform().cameras.vertical_baseline
    np.testing.assert_allclose(top.position - left.position, vb * up, atol=1e-12)


def test_parked_arm_leaves_the_drop_area_in_view(platform):
    """From every camera, every ray to the drop area's floor hits the floor first."""
    scene = build_scene(None, platform)
    m, d = scene.model, scene.data
    da = platform.drop_area
    floor = scene.ids.floor_geom
    geomid = np.zeros(1, dtype=np.int32)
    for name in (*STEREO_CAMERAS, TOP_CAMERA):
        origin = scene.camera_to_world(name).position
        for x in np.linspace(*da.x, 7):
            for y in np.linspace(*da.y, 9):
                direction = np.array([x, y, 0.0]) - origin
                mujoco.mj_ray(m, d, origin, direction, None, 1, -1, geomid)
                assert geomid[0] == floor, (name, x, y, m.geom(int(geomid[0])).name)


def test_parked_arm_is_out_of_both_images(platform):
    """At the park configuration no part of the arm or gripper is seen by either camera (a
    segmentation render): only the base and joint 1's column are in view, which look the
    same in every configuration (a cylinder about joint 1's axis)."""
    scene = build_scene(None, platform)
    m, d = scene.model, scene.data
    d.qpos[scene.ids.arm_qpos] = platform.arm.park
    mujoco.mj_forward(m, d)
    base = {i for i in range(m.ngeom) if m.geom_bodyid[i] == m.body("base").id}
    base.add(m.geom("link1_column").id)
    moving = sorted(set(int(g) for g in scene.ids.robot_geoms) - base)
    try:
        renderer = mujoco.Renderer(m, platform.cameras.height, platform.cameras.width)
    except Exception as exc:  # no OpenGL context on this machine
        pytest.skip(f"no OpenGL: {exc}")
    with renderer:
        renderer.enable_segmentation_rendering()
        for name in (*STEREO_CAMERAS, TOP_CAMERA):
            renderer.update_scene(d, camera=name)
            seg = renderer.render()
            geoms = seg[..., 0][seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)]
            assert np.isin(list(base), geoms).any(), name  # the render does show the robot
            assert not np.isin(geoms, moving).any(), name


def test_render_matches_projection(pan, platform, tmp_path):
    """The pan's pixels in a rendered image sit where K and camera_to_world project it."""
    scene = build_scene(pan, platform)
    where = np.array([0.40, -0.10, 0.0])
    scene.reset(object_pose=Pose(where, np.array([1.0, 0, 0, 0])))
    try:
        image = scene.render("stereo_right")
    except SceneError as exc:
        pytest.skip(f"no OpenGL: {exc}")
    assert image.shape == (platform.cameras.height, platform.cameras.width, 3)
    red = (image[:, :, 0] > 150) & (image[:, :, 1] < 80) & (image[:, :, 2] < 80)
    disk_centre = where + np.array([0.0, 0.0, 0.012])
    uv, _ = scene.project("stereo_right", disk_centre[None])
    rows, cols = np.nonzero(red)
    assert len(rows) > 200
    # The disk dominates the red pixels; the handle pulls the centroid a little along +y.
    assert abs(np.median(rows) - uv[0, 1]) < 8
    assert abs(np.median(cols) - uv[0, 0]) < 25
    png = scene.render_png(tmp_path / "view.png", "stereo_right")
    assert png.stat().st_size > 1000
    scene.close()


def test_scene_command_writes_a_loadable_mjcf(tmp_path):
    lines = scene_command("knife", xml=tmp_path / "knife.xml", seed=3)
    assert lines[0].startswith("scene: knife")
    assert "after" in lines[1] and "unusable" not in lines[1]
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "knife.xml"))
    assert model.body("object").id > 0
    with pytest.raises(SceneError, match="camera 'nope'"):
        scene_command("knife", image=tmp_path / "x.png", camera="nope")
