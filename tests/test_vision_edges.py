"""Vision: calibration, stereo edge descriptors of a rendered box, floor removal."""

import importlib

import numpy as np
import pytest

from graspexp.vision.camera import StereoCamera, calibrate_stereo
from graspexp.vision.descriptors import Descriptors, fit_plane_ransac, floor_mask
from graspexp.vision.edges import edge_mask
from graspexp.vision.stereo_edges import extract_descriptors
from graspexp.vision.testscene import stereo_scene_xml

# graspexp sets MUJOCO_GL=egl on import: mujoco must come after it.
mujoco = importlib.import_module("mujoco")

HALF = np.array([0.05, 0.03, 0.02])
BOX = (
    '<geom name="object_visual" type="box" '
    f'size="{HALF[0]} {HALF[1]} {HALF[2]}" rgba="0.8 0.3 0.2 1"/>'
)


def _scene(toe=0.0, body=BOX):
    m = mujoco.MjModel.from_xml_string(stereo_scene_xml(body, toe_in_deg=toe))
    d = mujoco.MjData(m)
    return m, d


def _box_segments(d):
    rot = d.xmat[1].reshape(3, 3)
    c = d.xpos[1]
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * HALF
    pairs = [
        (i, j) for i in range(8) for j in range(i + 1, 8) if np.sum(corners[i] != corners[j]) == 1
    ]
    a = np.array([corners[i] for i, _ in pairs]) @ rot.T + c
    b = np.array([corners[j] for _, j in pairs]) @ rot.T + c
    return a, b


def _distance_to_segments(p, t, a, b):
    ab = b - a
    s = np.clip(np.einsum("nsk,sk->ns", p[:, None] - a[None], ab) / np.sum(ab * ab, 1), 0, 1)
    dist = np.linalg.norm(p[:, None] - (a[None] + s[..., None] * ab[None]), axis=2)
    k = dist.argmin(1)
    u = ab[k] / np.linalg.norm(ab[k], axis=1)[:, None]
    ang = np.degrees(np.arccos(np.clip(np.abs(np.sum(u * t, 1)), 0, 1)))
    return dist.min(1), ang


def test_calibration_projects_the_centre_of_an_emissive_ball():
    body = '<geom name="object_visual" type="sphere" size="0.006" material="em"/>'
    xml = stereo_scene_xml(body).replace(
        "<asset>", '<asset><material name="em" emission="1" rgba="1 0 0 1"/>'
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qpos[:3] = [0.41, 0.07, 0.05]
    mujoco.mj_forward(m, d)
    with StereoCamera(m, d) as cam:
        cals = (cam.calibration.left, cam.calibration.right)
        for img, cal in zip(cam.render(d), cals, strict=True):
            vs, us = np.nonzero((img[:, :, 0] > 100) & (img[:, :, 1] < 60))
            uv, depth = cal.project(d.xpos[1][None])
            assert depth[0] > 0
            assert abs(us.mean() - uv[0, 0]) < 0.5 and abs(vs.mean() - uv[0, 1]) < 0.5


@pytest.mark.parametrize("toe", [0.0, 2.0])
def test_box_descriptors_lie_on_its_edges(toe):
    m, d = _scene(toe)
    d.qpos[:3] = [0.45, 0.02, HALF[2]]
    d.qpos[3:7] = [np.cos(0.3), 0, 0, np.sin(0.3)]
    mujoco.mj_forward(m, d)
    with StereoCamera(m, d) as cam:
        assert (cam.calibration.maps_left is not None) == (toe != 0.0)
        left, right = cam.render(d)
        desc = extract_descriptors(cam.calibration, left, right)
    obj = desc.select(~floor_mask(desc))
    assert len(obj) >= 30
    dist, ang = _distance_to_segments(obj.positions, obj.tangents, *_box_segments(d))
    assert np.median(dist) < 0.002
    assert np.mean(dist < 0.005) > 0.9
    assert np.median(ang) < 12.0
    assert np.allclose(np.linalg.norm(desc.tangents, axis=1), 1.0)
    assert np.all((desc.colours >= 0) & (desc.colours <= 1))


def test_empty_floor_gives_no_descriptors_above_it():
    m, d = _scene()
    d.qpos[:3] = [5.0, 5.0, -1.0]  # the box far away under the floor: out of view
    mujoco.mj_forward(m, d)
    with StereoCamera(m, d) as cam:
        desc = extract_descriptors(cam.calibration, *cam.render(d))
    assert np.sum(~floor_mask(desc)) <= 3


def test_ransac_recovers_a_plane():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-1, 1, (300, 2)), 0.01 + 0.0005 * rng.standard_normal(300)]
    pts = np.vstack([pts, rng.uniform(-1, 1, (60, 3))])
    normal, offset, inl = fit_plane_ransac(pts, rng, up=np.array([0, 0, 1.0]))
    assert normal[2] > 0.999 and abs(offset - 0.01) < 0.001 and inl[:300].mean() > 0.95


def test_descriptors_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    d = Descriptors(rng.random((5, 3)), rng.random((5, 3)), rng.random((5, 2, 3)))
    d.save(tmp_path / "d.npz")
    e = Descriptors.load(tmp_path / "d.npz")
    assert all(np.array_equal(a, b) for a, b in zip(d, e, strict=False))


def test_stereo_rectification_requires_a_baseline():
    from graspexp.errors import GraspexpError
    from graspexp.vision.camera import CameraCalibration

    k = np.array([[500.0, 0, 319.5], [0, 500, 239.5], [0, 0, 1]])
    c = CameraCalibration("a", 640, 480, k, np.eye(3), np.zeros(3))
    with pytest.raises(GraspexpError):
        calibrate_stereo(c, c)


def test_edge_masks_keep_edges_along_the_rows_and_drop_floor_texture():
    """The 2-D masks returned with the descriptors see all four top edges of a box turned so
    that two of them run along the epipolar rows, and lose most floor-texture edge pixels."""
    m, d = _scene()
    d.qpos[:3] = [0.45, 0.0, HALF[2]]
    mujoco.mj_forward(m, d)
    with StereoCamera(m, d) as cam:
        left, right = cam.render(d)
        _desc, edges = extract_descriptors(cam.calibration, left, right, return_edges=True)
        rot = d.xmat[1].reshape(3, 3)
        s = np.linspace(-0.8, 0.8, 9)
        for free in (0, 1):  # the top edges along the box's x (rows) and along its y
            for sign in (-1, 1):
                pts = np.zeros((len(s), 3))
                pts[:, free] = s * HALF[free]
                pts[:, 1 - free] = sign * HALF[1 - free]
                pts[:, 2] = HALF[2]
                uv, _z = cam.calibration.project_rectified(pts @ rot.T + d.xpos[1], 0)
                ij = np.round(uv).astype(int)
                near = [edges.left[v - 1 : v + 2, u - 1 : u + 2].any() for u, v in ij]
                assert np.mean(near) > 0.8, (free, sign)
    raw = edge_mask(left)
    assert edges.left.sum() < 0.8 * raw.sum()
