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

import cv2
import mujoco
import numpy as np

from graspexp import se3
from graspexp.config import ASSETS_DIR
from graspexp.vision.camera import StereoCamera
from graspexp.vision.descriptors import Descriptors, _pool
from graspexp.vision.edges import EdgeParams
from graspexp.vision.stereo_edges import extract_descriptors

__all__ = [
    "MODEL_DIR",
    "ModelParams",
    "ViewModel",
    "ViewModelParams",
    "acquire_model",
    "acquire_view_model",
    "acquisition_orientations",
    "sphere_directions",
    "sphere_view_poses",
    "view_model",
    "visual_model",
]

MODEL_DIR = ASSETS_DIR / "objects" / "visual"
MODEL_VERSION = 3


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


def _object_radius(model: mujoco.MjModel) -> float:
    """Radius (m) of a sphere about the object's frame origin that holds all its geoms."""
    g = _object_geoms(model)
    return float(np.max(np.linalg.norm(model.geom_pos[g], axis=1) + model.geom_rbound[g]))


def _on_object(desc: Descriptors, model: mujoco.MjModel, margin: float = 0.005) -> Descriptors:
    """The descriptors (object frame) within the object's bounding sphere (stray matches out)."""
    return desc.select(np.linalg.norm(desc.positions, axis=1) <= _object_radius(model) + margin)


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
    return _on_object(pooled, model)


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
        return _cached(
            path, Descriptors.load, lambda: acquire_model(model, data, params, edge_params, cam)
        )
    finally:
        if camera is None:
            cam.close()


def _cached(path: Path | None, load, acquire):
    """load(path) when the cache file exists, else acquire() saved there atomically (no cache
    when path is None)."""
    if path is not None and path.is_file():
        return load(path)
    value = acquire()
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        value.save(tmp)
        tmp.replace(path)
    return value


# -- the view-aware model used for pose estimation --------------------------------------------

VIEW_MODEL_VERSION = 4  # of the view-aware model's format and acquisition (its cache key)


@dataclass(frozen=True)
class ViewModelParams:
    """Acquisition of the view-aware model: the object alone (no floor, nothing else), held at
    `position` (world, m) in front of the rig and turned so that the rig lies, in the object
    frame, along each of `views` directions spread evenly over the whole sphere (a Fibonacci
    spiral), turned about that line by the golden angle from one view to the next. No
    resting pose enters: the directions are the sphere's, so any pose (resting, leaning on a
    handle, held in the gripper) has an acquisition view within ~sqrt(4 pi / views) rad of its
    own. Visibility: a descriptor counts as seen from a view when its depth is within
    `depth_tolerance` (m) of the nearest surface around its pixel and a 2-D edge lies within
    `edge_tolerance_px` of it, in both images."""

    views: int = 240
    position: tuple[float, float, float] = (0.45, 0.0, 0.12)
    voxel: float = 0.004
    min_views: int = 2
    depth_tolerance: float = 0.005
    edge_tolerance_px: float = 2.0


@dataclass(frozen=True, eq=False)
class ViewModel:
    """Descriptors (object frame) with the views that see them.

    descriptors: n of them. visible (n, V) bool: descriptor i is an image edge in view j.
    view_dirs (V, 3): unit direction, object frame, from the object's origin to the midpoint of
    the stereo rig in view j (spread over the whole sphere, see ViewModelParams).
    """

    descriptors: Descriptors
    visible: np.ndarray
    view_dirs: np.ndarray

    def nearest_view(self, dirs: np.ndarray) -> np.ndarray:
        """Index (h,) of the view whose direction is closest to each of dirs (h, 3)."""
        return np.argmax(np.atleast_2d(dirs) @ self.view_dirs.T, axis=1)

    def save(self, path) -> None:
        np.savez_compressed(
            path,
            positions=self.descriptors.positions,
            tangents=self.descriptors.tangents,
            colours=self.descriptors.colours,
            visible=np.packbits(self.visible, axis=1),
            n_views=len(self.view_dirs),
            view_dirs=self.view_dirs,
        )

    @classmethod
    def load(cls, path) -> ViewModel:
        with np.load(path) as z:
            desc = Descriptors(z["positions"], z["tangents"], z["colours"])
            nv = int(z["n_views"])
            vis = np.unpackbits(z["visible"], axis=1)[:, :nv].astype(bool)
            return cls(desc, vis, z["view_dirs"])


def sphere_directions(n: int) -> np.ndarray:
    """n unit vectors (n, 3) spread evenly over the sphere (Fibonacci spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * np.arange(n)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def _rotation_to(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) taking unit u to unit v by the shortest arc (a half turn about an
    axis normal to u when v = -u)."""
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(u @ v)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        return se3.quat_to_matrix(se3.axis_angle_to_quat(perp / np.linalg.norm(perp), np.pi))
    return se3.quat_to_matrix(se3.axis_angle_to_quat(axis / s, np.arctan2(s, c)))


def sphere_view_poses(params: ViewModelParams, rig: np.ndarray) -> list[se3.Pose]:
    """object_to_world of each acquisition view: the object at `params.position`, turned so
    that the rig's centre rig (3,) (world) lies along sphere_directions(views)[j] in the object
    frame, then turned about the line to the rig by j times the golden angle."""
    pos = np.asarray(params.position, float)
    to_rig = (rig - pos) / np.linalg.norm(rig - pos)
    golden = np.pi * (3.0 - np.sqrt(5.0))
    out = []
    for j, d in enumerate(sphere_directions(params.views)):
        roll = se3.quat_to_matrix(se3.axis_angle_to_quat(to_rig, golden * j))
        rot = roll @ _rotation_to(d, to_rig)
        out.append(se3.Pose(pos.copy(), se3.matrix_to_quat(rot)))
    return out


class _ObjectAlone:
    """Hides every geom but the object's (group 5, switched off in the camera's options), and
    the floor's too unless `keep_floor`."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        cam: StereoCamera,
        keep_floor: bool = False,
    ) -> None:
        self.model, self.data, self.cam = model, data, cam
        self.keep_floor = keep_floor
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        if jid < 0:
            raise ValueError("the model has no free joint 'object_free'")
        self.adr = model.jnt_qposadr[jid]

    def __enter__(self) -> _ObjectAlone:
        m = self.model
        self.saved_q = self.data.qpos.copy()
        self.saved_groups = m.geom_group.copy()
        hidden = np.ones(m.ngeom, bool)
        hidden[_object_geoms(m)] = False
        floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        if self.keep_floor and floor >= 0:
            hidden[floor] = False
        m.geom_group[hidden] = 5
        self.cam.option.geomgroup[5] = 0
        return self

    def place(self, position: np.ndarray, quat: np.ndarray) -> None:
        self.data.qpos[self.adr : self.adr + 3] = position
        self.data.qpos[self.adr + 3 : self.adr + 7] = quat
        mujoco.mj_kinematics(self.model, self.data)

    def __exit__(self, *exc) -> None:
        self.model.geom_group[:] = self.saved_groups
        self.cam.option.geomgroup[5] = 1
        self.data.qpos[:] = self.saved_q
        mujoco.mj_forward(self.model, self.data)


def _seen(
    stereo, camera: int, points: np.ndarray, depth: np.ndarray, edges: np.ndarray, params
) -> np.ndarray:
    """(n,) bool: world points in front of the nearest surface around their pixel and within
    `edge_tolerance_px` of a 2-D edge, in rectified image `camera` (depth and edges rectified)."""
    uv, z = stereo.project_rectified(points, camera)
    h, w = depth.shape
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    ui = np.clip(np.round(np.nan_to_num(uv[:, 0])).astype(int), 0, w - 1)
    vi = np.clip(np.round(np.nan_to_num(uv[:, 1])).astype(int), 0, h - 1)
    dmin = cv2.erode(depth.astype(np.float32), np.ones((5, 5), np.uint8))
    dt = cv2.distanceTransform((~edges).astype(np.uint8), cv2.DIST_L2, 3)
    return (
        inside
        & (z <= dmin[vi, ui] + params.depth_tolerance)
        & (dt[vi, ui] <= params.edge_tolerance_px)
    )


def acquire_view_model(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    params: ViewModelParams = ViewModelParams(),
    edge_params: EdgeParams = EdgeParams(),
    camera: StereoCamera | None = None,
) -> ViewModel:
    """The view-aware model: descriptors of the object alone, held in each acquisition view of
    `sphere_view_poses` (poses known: the robot holds it), extracted without a floor, pooled
    in the object frame; and for each view the pooled descriptors it sees as image edges (the
    depth buffer is used here, at acquisition only, to tell which model edges a view can see).
    Only the left-right pair serves: over the sphere's views every edge is seen off the rows.
    """
    cam = camera or StereoCamera(model, data)
    rig = 0.5 * (cam.calibration.left.centre + cam.calibration.right.centre)
    views = sphere_view_poses(params, rig)
    try:
        with _ObjectAlone(model, data, cam) as scene:
            parts = []
            for pose in views:
                scene.place(pose.position, pose.quaternion)
                left, right = cam.render(data)
                d = extract_descriptors(cam.calibration, left, right, edge_params, floor=None)
                rot = se3.quat_to_matrix(pose.quaternion)
                parts.append(d.transformed(rot.T, -rot.T @ pose.position))
            allv = Descriptors.concatenate(parts)
            pooled = _pool(
                allv.positions,
                allv.tangents,
                allv.colours,
                EdgeParams(voxel=params.voxel, min_points=params.min_views, min_linearity=0.7),
            )
            pooled = _on_object(pooled, model)
            visible = np.zeros((len(pooled), len(views)), bool)
            dirs = np.zeros((len(views), 3))
            for j, pose in enumerate(views):
                scene.place(pose.position, pose.quaternion)
                left, right = cam.render(data)
                _d, masks = extract_descriptors(
                    cam.calibration, left, right, edge_params, floor=None, return_edges=True
                )
                rot = se3.quat_to_matrix(pose.quaternion)
                pw = pooled.positions @ rot.T + pose.position
                depths = cam.calibration.rectify(
                    cam.render_depth(data, 0), cam.render_depth(data, 1), cv2.INTER_NEAREST
                )
                seen = np.ones(len(pooled), bool)
                for c in (0, 1):
                    seen &= _seen(cam.calibration, c, pw, depths[c], masks[c], params)
                visible[:, j] = seen
                v = rot.T @ (rig - pose.position)
                dirs[j] = v / np.linalg.norm(v)
    finally:
        if camera is None:
            cam.close()
    return ViewModel(pooled, visible, dirs)


def view_model(
    obj,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    params: ViewModelParams = ViewModelParams(),
    edge_params: EdgeParams = EdgeParams(),
    camera: StereoCamera | None = None,
    cache_dir: str | Path | None = MODEL_DIR,
) -> ViewModel:
    """The view-aware model from the cache (`<name>-views-<key>.npz`) or acquired and cached."""
    cam = camera or StereoCamera(model, data)
    try:
        path = None
        if cache_dir is not None:
            key = model_key(obj, cam.calibration, params, edge_params)
            h = hashlib.sha256(f"{key}-views-v{VIEW_MODEL_VERSION}".encode())
            path = Path(cache_dir) / f"{obj.name}-views-{h.hexdigest()[:16]}.npz"
        return _cached(
            path,
            ViewModel.load,
            lambda: acquire_view_model(model, data, params, edge_params, cam),
        )
    finally:
        if camera is None:
            cam.close()
