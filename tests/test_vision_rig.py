"""The L-shaped trinocular rig (vision/rig.py): the quarter-turned calibration of the vertical
pair, its believed calibration, and edges along the left-right baseline triangulated by it."""

import importlib

import numpy as np

from graspexp import se3
from graspexp.vision.camera import quarter_turned, turn_image
from graspexp.vision.rig import extract_rig

# graspexp sets MUJOCO_GL=egl on import: mujoco must come after it.
mujoco = importlib.import_module("mujoco")


def _scene(name="knife"):
    from graspexp.objects import load_object
    from graspexp.scene import build_scene
    from graspexp.vision.perception import Perception

    obj = load_object(name)
    scene = build_scene(obj)
    return obj, scene, Perception(obj, scene)


def test_a_quarter_turned_camera_sees_the_turned_image():
    """Projected by the quarter-turned calibration, a point lands where turn_image takes its
    pixel: (u', v') = (h - 1 - v, u), and the turned image holds the same value there."""
    _obj, scene, per = _scene()
    try:
        cam = per.camera.calibration.left
        turned = quarter_turned(cam)
        assert (turned.width, turned.height) == (cam.height, cam.width)
        rng = np.random.default_rng(0)
        pts = np.c_[rng.uniform(0.3, 0.6, 50), rng.uniform(-0.2, 0.2, 50), rng.uniform(0, 0.1, 50)]
        uv, z = cam.project(pts)
        uvt, zt = turned.project(pts)
        np.testing.assert_allclose(zt, z, atol=1e-12)
        np.testing.assert_allclose(uvt, np.c_[cam.height - 1 - uv[:, 1], uv[:, 0]], atol=1e-9)
        img = rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8)
        timg = turn_image(img)
        u, v = 17, 5
        assert np.array_equal(timg[u, cam.height - 1 - v], img[v, u])
        # The left-top pair, turned, is a pair along rows: rectified without remapping.
        vert = per.camera.vertical
        assert vert is not None and vert.maps_left is None
        assert abs(vert.baseline - 0.10) < 1e-9
    finally:
        per.close()
        scene.close()


def test_the_believed_vertical_pair_shares_the_believed_left_camera():
    from graspexp.config import load_platform
    from graspexp.vision.calibration_error import CalibrationError, draw_calibration_error

    _obj, scene, per = _scene()
    try:
        exact, top = per.camera.calibration, per.camera.top_calibration
        same = CalibrationError.zero().believed_vertical(exact, top)
        np.testing.assert_allclose(same.left.R, per.camera.vertical.left.R, atol=1e-12)
        np.testing.assert_allclose(same.right.t, per.camera.vertical.right.t, atol=1e-12)
        err = draw_calibration_error(load_platform().cameras, 3)
        pair, vert = err.believed(exact), err.believed_vertical(exact, top)
        left = quarter_turned(pair.left)
        np.testing.assert_allclose(vert.left.R, left.R, atol=1e-12)
        np.testing.assert_allclose(vert.left.t, left.t, atol=1e-12)
        np.testing.assert_allclose(vert.left.K, left.K, atol=1e-12)
    finally:
        per.close()
        scene.close()


def test_the_knife_along_the_baseline_is_triangulated_by_the_vertical_pair():
    """The knife flat on the floor along world y (the left-right baseline): its edges run
    along the pair's epipolar rows, and the pair alone gives (almost) nothing; with the
    vertical pair the rig gives its edges, on the knife's surface."""
    from graspexp.stable_poses import stable_poses  # the test places the knife

    obj, scene, per = _scene()
    try:
        rest = stable_poses(obj)[0][0]
        r = se3.quat_to_matrix(rest.quaternion)
        y_world = r[:, 1]  # the knife's y (its length) in the world at rest
        yaw = np.arctan2(1.0, 0.0) - np.arctan2(y_world[1], y_world[0])
        qz = se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), yaw)
        pose = se3.Pose(
            np.array([0.45, -0.05, rest.position[2]]), se3.quat_mul(qz, rest.quaternion)
        )
        scene.set_object_pose(pose)
        mujoco.mj_forward(scene.model, scene.data)
        images = per.capture()
        pair_only, _e = extract_rig(per.calibration, None, images)
        rig, _e = extract_rig(per.calibration, per.vertical, images)
        near = np.linalg.norm(rig.positions - pose.position, axis=1) < 0.15
        above = (rig.positions[:, 2] > 0.003) & near
        n_pair = int(np.sum(np.linalg.norm(pair_only.positions - pose.position, axis=1) < 0.15))
        assert n_pair < 0.25 * above.sum() and above.sum() > 40, (
            len(pair_only),
            above.sum(),
        )
        # On the knife: within a model voxel (4 mm, the spacing of its descriptors) of them.
        model = per.estimator.vm.descriptors.positions
        rot = se3.quat_to_matrix(pose.quaternion)
        local = (rig.positions[above] - pose.position) @ rot
        d = np.min(np.linalg.norm(local[:, None] - model[None], axis=2), axis=1)
        assert np.median(d) < 0.004
    finally:
        per.close()
        scene.close()
