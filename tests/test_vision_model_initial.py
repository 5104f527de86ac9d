"""Vision: the accumulated visual model of a box, and initial densities from edges."""

import importlib

import numpy as np

from graspexp import se3
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.initial import edge_grasps, initial_density
from graspexp.vision.model import ModelParams, acquire_model, visual_model
from graspexp.vision.testscene import stereo_scene_xml

# graspexp sets MUJOCO_GL=egl on import: mujoco must come after it.
mujoco = importlib.import_module("mujoco")

HALF = np.array([0.04, 0.03, 0.02])
BOX = (
    '<geom name="object_visual" type="box" '
    f'size="{HALF[0]} {HALF[1]} {HALF[2]}" rgba="0.2 0.6 0.3 1"/>'
)


def _edge_distance(p):
    """Distance (n,) of object-frame points to the nearest edge of the box (centred)."""
    q = np.abs(p)
    # On an edge two coordinates are at the half-size and the third within it.
    d = []
    for free in range(3):
        fixed = [i for i in range(3) if i != free]
        e = np.sqrt(sum((q[:, i] - HALF[i]) ** 2 for i in fixed))
        over = np.maximum(q[:, free] - HALF[free], 0)
        d.append(np.sqrt(e**2 + over**2))
    return np.min(d, axis=0)


def test_box_model_lies_on_box_edges_in_the_object_frame(tmp_path):
    m = mujoco.MjModel.from_xml_string(stereo_scene_xml(BOX))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    model = acquire_model(m, d, ModelParams(views=12))
    assert len(model) > 60
    dist = _edge_distance(model.positions)
    assert np.median(dist) < 0.002 and np.mean(dist < 0.005) > 0.9
    # Every one of the 12 edges is represented (the views turn the box all around).
    pts = model.positions[dist < 0.004]
    for free in range(3):
        for sa in (-1, 1):
            for sb in (-1, 1):
                fixed = [i for i in range(3) if i != free]
                c = np.zeros(3)
                c[fixed[0]], c[fixed[1]] = sa * HALF[fixed[0]], sb * HALF[fixed[1]]
                near = np.linalg.norm(np.delete(pts - c, free, axis=1), axis=1) < 0.004
                assert near.sum() >= 2, (free, sa, sb)


class _Obj:
    name = "box"
    rgba = (0.2, 0.6, 0.3, 1.0)

    class mesh:
        vertices = np.zeros((1, 3))
        faces = np.zeros((1, 3), int)


def test_visual_model_is_cached(tmp_path):
    m = mujoco.MjModel.from_xml_string(stereo_scene_xml(BOX))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    a = visual_model(_Obj, m, d, ModelParams(views=4), cache_dir=tmp_path)
    files = list(tmp_path.glob("box-*.npz"))
    assert len(files) == 1
    b = visual_model(_Obj, m, d, ModelParams(views=4), cache_dir=tmp_path)
    assert np.array_equal(a.positions, b.positions)
    c = visual_model(_Obj, m, d, ModelParams(views=5), cache_dir=tmp_path)
    assert len(list(tmp_path.glob("box-*.npz"))) == 2 and len(c) != 0


def _descriptors(rng, n=50):
    t = rng.standard_normal((n, 3))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return Descriptors(rng.uniform(-0.1, 0.1, (n, 3)), t, rng.random((n, 2, 3)))


def test_edge_grasps_close_across_the_edge():
    rng = np.random.default_rng(0)
    desc = _descriptors(rng)
    pos, quat = edge_grasps(desc, 16, rng)
    assert pos.shape == (800, 3) and quat.shape == (800, 4)
    rot = se3.quat_to_matrix(quat)
    t = np.repeat(desc.tangents, 16, axis=0)
    assert np.allclose(pos, np.repeat(desc.positions, 16, axis=0))  # edge at the TCP
    assert np.allclose(np.abs(np.sum(rot[:, :, 0] * t, 1)), 1.0, atol=1e-9)  # x = ±t
    assert np.allclose(np.sum(rot[:, :, 1] * t, 1), 0.0, atol=1e-9)  # closing ⊥ edge
    assert np.allclose(np.sum(rot[:, :, 2] * t, 1), 0.0, atol=1e-9)  # approach turns about t
    assert np.allclose(np.linalg.det(rot), 1.0)
    # The third angle is spread all around: approach directions of one descriptor.
    z = rot[:16, :, 2]
    assert np.linalg.norm(z.mean(axis=0)) < 0.6


def test_initial_density_particles_are_the_edge_grasps():
    rng = np.random.default_rng(2)
    desc = _descriptors(rng, 30)
    h = initial_density(desc, rng, per_descriptor=4)
    assert len(h.positions) == 120
    d = np.linalg.norm(h.positions[:, None] - desc.positions[None], axis=2).min(1)
    assert np.all(d < 1e-12)
