"""The built-in teacher: its grasps are antipodal for the gripper (checked from the written
grasps alone, against the mesh, by a slow line-triangle reference), its gripper boxes are
robot.xml's, and a density built from them concentrates on them."""

import math

import mujoco
import numpy as np
import pytest

from graspexp import se3
from graspexp.config import ASSETS_DIR, GripperSection, load_platform
from graspexp.errors import GraspexpError
from graspexp.grasp_file import density_from_grasps, read_grasps, write_grasps
from graspexp.objects import load_object
from graspexp.teacher import antipodal_grasps, finger_boxes


@pytest.fixture(scope="module")
def knife_grasps(tmp_path_factory):
    obj = load_object("knife")
    platform = load_platform()
    g = antipodal_grasps(obj, platform.gripper, 40, np.random.default_rng(3))
    path = write_grasps(tmp_path_factory.mktemp("teacher") / "knife.csv", g.positions,
                        g.quaternions)  # fmt: skip
    return obj, platform.gripper, read_grasps(path)


def _line_crossings(mesh, origin, direction):
    """Every crossing of the line origin + t direction with the mesh, by solving each triangle's
    3x3 system: (t, face) pairs, sorted by t."""
    out = []
    for f, (a, b, c) in enumerate(mesh.triangles):
        m = np.column_stack([b - a, c - a, -direction])
        if abs(np.linalg.det(m)) < 1e-14:
            continue
        u, v, t = np.linalg.solve(m, origin - a)
        if u >= -1e-12 and v >= -1e-12 and u + v <= 1 + 1e-12:
            out.append((t, f))
    return sorted(out)


def test_teacher_grasps_are_antipodal_within_the_stroke_and_friction_cone(knife_grasps):
    obj, gripper, grasps = knife_grasps
    assert len(grasps.positions) == 40
    cone = math.atan(min(gripper.pad_friction, obj.friction))
    for p, q in zip(grasps.positions, grasps.quaternions, strict=True):
        y = se3.quat_to_matrix(q)[:, 1]  # the closing line
        hits = _line_crossings(obj.mesh, p, y)
        ahead = [h for h in hits if h[0] > 0]
        behind = [h for h in hits if h[0] < 0]
        assert ahead and behind, "the TCP must lie between two surfaces along +y and -y"
        (t2, f2), (t1, f1) = ahead[0], behind[-1]
        width = t2 - t1
        assert 0.0 < width <= gripper.max_opening
        n1, n2 = obj.mesh.face_normals[f1], obj.mesh.face_normals[f2]
        # the +y finger pushes along -y at the +y contact, the other along +y
        assert math.acos(np.clip(np.dot(n2, y), -1, 1)) <= cone + 1e-9
        assert math.acos(np.clip(np.dot(n1, -y), -1, 1)) <= cone + 1e-9
        assert abs(t1 + t2) < 1e-6  # the TCP is midway between the contacts


def test_a_density_of_teacher_grasps_concentrates_on_them(knife_grasps):
    obj, _, grasps = knife_grasps
    d = density_from_grasps(grasps, obj.symmetries, position_bandwidth=0.01,
                            orientation_bandwidth=math.radians(5))  # fmt: skip
    rng = np.random.default_rng(0)
    lo, hi = obj.mesh.bounds
    at = d.log_evaluate(grasps.positions, grasps.quaternions)
    elsewhere = d.log_evaluate(rng.uniform(lo, hi, (500, 3)), se3.random_quaternions(500, rng))
    assert np.min(at) > np.quantile(elsewhere, 0.99) + math.log(1e3)
    z = np.array([se3.quat_to_matrix(q)[:, 2] for q in grasps.quaternions])
    backed_off = d.log_evaluate(grasps.positions - 0.04 * z, grasps.quaternions)
    drop = at - backed_off  # 4 bandwidths back along the approach: exp(-8) for a lone kernel
    assert np.median(drop) > 6.0 and np.mean(drop > 3.0) >= 0.9, np.sort(drop)


def test_gripper_boxes_are_robot_xml_geoms():
    model = mujoco.MjModel.from_xml_path(str(ASSETS_DIR / "robot" / "robot.xml"))
    data = mujoco.MjData(model)
    q = 0.02
    for j in ("finger_left", "finger_right"):
        data.qpos[model.jnt_qposadr[model.joint(j).id]] = q
    mujoco.mj_forward(model, data)
    tcp = data.site("tcp")
    rot = tcp.xmat.reshape(3, 3)
    gripper = GripperSection(max_opening=2 * q)
    # closing sweep at full opening == the part at rest; pads stop 1 mm short of the contacts
    boxes = finger_boxes(np.array([q - 0.001]), gripper, 0.0)[0]
    for name in ("pad", "plate", "jaw"):
        for side in ("left", "right"):
            g = data.geom(f"finger_{side}_{name}")
            centre = rot.T @ (g.xpos - tcp.xpos)
            half = np.abs(rot.T @ g.xmat.reshape(3, 3)) @ model.geom(g.id).size
            box = np.array([centre - half, centre + half])
            assert any(np.allclose(box, b, atol=1e-6) for b in boxes), (side, name)
    g = data.geom("gripper_housing")
    centre = rot.T @ (g.xpos - tcp.xpos)
    half = np.abs(rot.T @ g.xmat.reshape(3, 3)) @ model.geom(g.id).size
    assert any(np.allclose([centre - half, centre + half], b, atol=1e-6) for b in boxes)


def test_the_teacher_rejects_colliding_approaches_and_impossible_strokes():
    obj = load_object("knife")
    gripper = load_platform().gripper
    g = antipodal_grasps(obj, gripper, 30, np.random.default_rng(1), pregrasp_distance=0.05)
    # no point of the mesh (sampled 10 times more densely than the teacher's check) lies in the
    # fingers closed on the contacts, in their sweep from open, or in the approach's sweep
    pts = np.vstack([obj.mesh.vertices, obj.mesh.sample(10_000, seed=0)])
    for p, q, w in zip(g.positions, g.quaternions, g.widths, strict=True):
        local = (pts - p) @ se3.quat_to_matrix(q)
        boxes = finger_boxes(np.array([w / 2]), gripper, 0.05)[0]
        assert not np.any(np.all((local[:, None] >= boxes[:, 0]) & (local[:, None] <= boxes[:, 1]),
                                 axis=2))  # fmt: skip
    with pytest.raises(GraspexpError, match="no antipodal grasp"):
        antipodal_grasps(obj, GripperSection(max_opening=0.005), 5, np.random.default_rng(0))
