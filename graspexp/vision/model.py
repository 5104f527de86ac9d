"""The object's visual model: 3-D edge descriptors accumulated over views (paper §4.3).

The object is held in its reference pose by the robot in front of the stereo rig and turned
through a set of known orientations (its pose in each view is known: it is the robot's
grasp, not a perception result). Each view's descriptors are mapped into the object frame and
pooled into one set: descriptors within `voxel` metres with agreeing tangents are merged. For
these acquisition views everything but the object is hidden (an empty background).

Models are cached beside the object's assets, `assets/objects/visual/<name>-<key>.npz`, the
key hashing the mesh, the colour, the camera rig and the parameters.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import mujoco
import numpy as np

from graspexp import se3
from graspexp.config import ASSETS_DIR
from graspexp.vision.camera import StereoCamera
from graspexp.vision.edges import Descriptors, EdgeParams, _pool, extract_descriptors

__all__ = ["MODEL_DIR", "ModelParams", "acquire_model", "acquisition_orientations", "visual_model"]

MODEL_DIR = ASSETS_DIR / "objects" / "visual"
MODEL_VERSION = 1


@dataclass(frozen=True)
class ModelParams:
    """Acquisition settings: views, where the object is held (world, m), pooling voxel (m)."""

    views: int = 40
    hold_position: tuple[float, float, float] = (0.45, 0.0, 0.12)
    voxel: float = 0.004
    min_views: int = 2
    seed: int = 0


def acquisition_orientations(n: int, rng: np.random.Generator) -> np.ndarray:
    """n object orientations (n, 4): the identity, its flip, then near-uniform rotations.

    Rotations are drawn with a Fibonacci spiral of viewing directions (which side of the
    object faces up) and a random turn about the vertical, so every face is seen.
    """
    qs = [np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0, 0.0])]
    k = max(n - 2, 0)
    golden = np.pi * (3.0 - np.sqrt(5.0))
    for i in range(k):
        zc = 1.0 - 2.0 * (i + 0.5) / k
        r = np.sqrt(max(0.0, 1.0 - zc * zc))
        up = np.array([r * np.cos(golden * i), r * np.sin(golden * i), zc])
        # Rotation taking the object's `up` to world +z, then a random yaw.
        axis = np.cross(up, [0.0, 0.0, 1.0])
        s = np.linalg.norm(axis)
        ang = np.arctan2(s, up[2])
        q1 = (
            se3.axis_angle_to_quat(axis / s, ang)
            if s > 1e-9
            else (np.array([1.0, 0, 0, 0]) if up[2] > 0 else np.array([0.0, 1, 0, 0]))
        )
        q2 = se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), rng.uniform(0, 2 * np.pi))
        qs.append(se3.quat_mul(q2, q1))
    return np.array(qs[:n])


def _object_geoms(model: mujoco.MjModel) -> np.ndarray:
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    if body < 0:
        raise ValueError("the model has no body 'object'")
    return np.flatnonzero(model.geom_bodyid == body)


def acquire_model(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    params: ModelParams = ModelParams(),
    edge_params: EdgeParams = EdgeParams(),
    camera: StereoCamera | None = None,
) -> Descriptors:
    """Accumulate the object's descriptors (object frame) over `params.views` held poses.

    Changes data.qpos of the object's free joint (restored on return) and temporarily moves
    every other geom to a hidden group.
    """
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
    if jid < 0:
        raise ValueError("the model has no free joint 'object_free'")
    adr = model.jnt_qposadr[jid]
    saved_q = data.qpos.copy()
    saved_groups = model.geom_group.copy()
    obj_geoms = _object_geoms(model)
    hidden = np.ones(model.ngeom, bool)
    hidden[obj_geoms] = False
    model.geom_group[hidden] = 5
    cam = camera or StereoCamera(model, data)
    cam.option.geomgroup[5] = 0
    rng = np.random.default_rng(params.seed)
    hold = np.asarray(params.hold_position, float)
    views = []
    try:
        for q in acquisition_orientations(params.views, rng):
            data.qpos[adr : adr + 3] = hold
            data.qpos[adr + 3 : adr + 7] = q
            mujoco.mj_kinematics(model, data)
            left, right = cam.render(data)
            d = extract_descriptors(cam.calibration, left, right, edge_params, floor=None)
            # world -> object: p_o = R^T (p_w - hold)
            rot = se3.quat_to_matrix(q)
            views.append(d.transformed(rot.T, -rot.T @ hold))
    finally:
        model.geom_group[:] = saved_groups
        cam.option.geomgroup[5] = 1
        data.qpos[:] = saved_q
        mujoco.mj_forward(model, data)
        if camera is None:
            cam.close()
    allv = Descriptors.concatenate(views)
    pooled = _pool(
        allv.positions,
        allv.tangents,
        allv.colours,
        EdgeParams(voxel=params.voxel, min_points=max(params.min_views, 1), min_linearity=0.7),
    )
    return pooled


def model_key(obj, calibration, params: ModelParams, edge_params: EdgeParams) -> str:
    """Hash of everything the model depends on (mesh, colour, rig, parameters)."""
    h = hashlib.sha256()
    h.update(f"v{MODEL_VERSION}".encode())
    h.update(np.ascontiguousarray(obj.mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(obj.mesh.faces, dtype=np.int64).tobytes())
    h.update(np.asarray(obj.rgba, dtype=np.float64).tobytes())
    for c in (calibration.left, calibration.right):
        h.update(np.round(c.K, 6).tobytes())
        h.update(np.round(c.R, 6).tobytes())
        h.update(np.round(c.t, 6).tobytes())
    h.update(repr(sorted(asdict(params).items())).encode())
    h.update(repr(sorted(asdict(edge_params).items())).encode())
    return h.hexdigest()[:16]


def visual_model(
    obj,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    params: ModelParams = ModelParams(),
    edge_params: EdgeParams = EdgeParams(),
    camera: StereoCamera | None = None,
    cache_dir: str | Path | None = MODEL_DIR,
) -> Descriptors:
    """The object's visual model, from the cache when present, else acquired and cached.

    obj: an objects.ObjectModel (its mesh and colour key the cache); model/data: a scene
    containing it with the stereo rig.
    """
    cam = camera or StereoCamera(model, data)
    try:
        path = None
        if cache_dir is not None:
            key = model_key(obj, cam.calibration, params, edge_params)
            path = Path(cache_dir) / f"{obj.name}-{key}.npz"
            if path.is_file():
                return Descriptors.load(path)
        desc = acquire_model(model, data, params, edge_params, cam)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp.npz")
            desc.save(tmp)
            tmp.replace(path)
        return desc
    finally:
        if camera is None:
            cam.close()
