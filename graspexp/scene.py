"""The simulated world as one MuJoCo model, assembled with MjSpec.

`build_spec` composes scenes/world.xml (floor, lights, stereo rig, physics options), the robot
(assets/robot/robot.xml: arm, F/T sensor, gripper) and, optionally, an object; `build_scene`
compiles it into a `Scene` that holds the model, its data and the ids the code touches.

Names every module relies on (DESIGN.md): object body `object` with free joint `object_free`,
collision geoms `object_hull_<i>`, visual geom `object_visual`; floor geom `floor`; cameras
`stereo_left`, `stereo_right`; TCP site `tcp`; F/T site `ft_site` with sensors `ft_force`,
`ft_torque`; arm joints `joint1`..`joint6`; finger joints `finger_left`, `finger_right`.

Camera convention (MuJoCo's): a camera frame has +x to the right of the image, +y up, and looks
along -z. `Scene.camera_to_world(name)` returns that frame; `convention="opencv"` returns the
OpenCV frame instead (+x right, +y down, looking along +z), the one that goes with
`camera_intrinsics` K = [[f, 0, cx], [0, f, cy], [0, 0, 1]] in pixels, where pixel (0, 0) is the
centre of the top-left pixel, so cx = (width - 1) / 2, cy = (height - 1) / 2 and
f = (height / 2) / tan(fovy / 2).
"""

from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from graspexp import foam
from graspexp.config import ASSETS_DIR, REPO_ROOT, PlatformConfig, load_platform
from graspexp.errors import GraspexpError
from graspexp.hulls import union_inertia
from graspexp.se3 import Pose, matrix_to_quat, quat_normalize

if TYPE_CHECKING:
    from graspexp.objects import ObjectModel
    from graspexp.vision.obstacles import Boxes

ROBOT_XML = ASSETS_DIR / "robot" / "robot.xml"
WORLD_XML = REPO_ROOT / "scenes" / "world.xml"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
FINGER_JOINTS = ("finger_left", "finger_right")
STEREO_CAMERAS = ("stereo_left", "stereo_right")
TOP_CAMERA = "stereo_top"  # above stereo_left: the rig's vertical pair (vision/rig.py)
PAD_GEOMS = ("finger_left_pad", "finger_right_pad")

#: Contact bits: robot geoms (type 2, affinity 1) touch the floor and the object (type 1,
#: affinity 1) but not each other.
_WORLD_CONTYPE = 1
_OPENCV_FROM_MUJOCO = np.diag([1.0, -1.0, -1.0])


class SceneError(GraspexpError):
    """The scene cannot be built or queried as asked."""


def look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of a MuJoCo camera at `position` looking at `target` (world, m).

    The camera's -z points at the target, +x is horizontal (to the right of the image), +y up.
    """
    position = np.asarray(position, dtype=float)
    forward = np.asarray(target, dtype=float) - position
    norm = np.linalg.norm(forward)
    if norm < 1e-9:
        raise SceneError("camera target coincides with the camera position")
    forward /= norm
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up
        right = np.array([0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(-forward, right)
    return matrix_to_quat(np.column_stack([right, up, -forward]))


def stereo_rig_poses(platform: PlatformConfig) -> dict[str, Pose]:
    """World poses (MuJoCo camera frames) of `stereo_left`, `stereo_right` and `stereo_top`.

    All three share the orientation of a camera at the rig's midpoint looking at the target;
    left and right sit at -/+ baseline/2 along that camera's x axis (left camera at -x), the
    top camera `vertical_baseline` above the left one along its y axis (an L: vision/rig.py).
    """
    cams = platform.cameras
    centre = np.asarray(cams.rig_position, dtype=float)
    quat = look_at(centre, cams.target)
    axes = Pose(np.zeros(3), quat).as_matrix()[:3, :3]
    half = 0.5 * cams.baseline * axes[:, 0]
    up = cams.vertical_baseline * axes[:, 1]
    return {
        "stereo_left": Pose(centre - half, quat),
        "stereo_right": Pose(centre + half, quat),
        TOP_CAMERA: Pose(centre - half + up, quat),
    }


@contextlib.contextmanager
def _quiet():
    """Silence MuJoCo's (C and Python) warnings inside the block."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda _msg: None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _configure_world(
    spec: mujoco.MjSpec, platform: PlatformConfig, floor_offset: float, *, sleep: bool = True
) -> None:
    """The world's options, floor and cameras; MuJoCo's sleeping when the platform has it and
    `sleep` allows it."""
    phys = platform.physics
    spec.option.timestep = phys.timestep
    spec.option.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    }[phys.integrator]
    spec.option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC
        if phys.cone == "elliptic"
        else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    spec.option.impratio = phys.impratio
    if phys.sleep and sleep:
        spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
        spec.option.sleep_tolerance = phys.sleep_tolerance
    floor = spec.geom("floor")
    if floor is None:
        raise SceneError(f"{WORLD_XML}: no geom named 'floor'")
    fl = platform.floor
    floor.solref = list(fl.solref)
    floor.solimp = [*fl.solimp, 0.5, 2.0]
    floor.friction = [fl.friction, 0.005, 0.0001]
    floor.pos = [0.0, 0.0, -float(floor_offset)]
    cams = platform.cameras
    for name, pose in stereo_rig_poses(platform).items():
        cam = spec.camera(name)
        if cam is None:
            raise SceneError(f"{WORLD_XML}: no camera named {name!r}")
        cam.pos = pose.position.tolist()
        cam.quat = pose.quaternion.tolist()
        cam.fovy = cams.fovy_deg
        cam.resolution = [cams.width, cams.height]
    spec.visual.global_.offwidth = max(cams.width, 640)
    spec.visual.global_.offheight = max(cams.height, 480)


@lru_cache(maxsize=1)
def _finger_invweights() -> dict[str, float]:
    """Each finger body's body_invweight0 (translation), which the scene's compiled model
    shares: the robot alone at qpos0, as MuJoCo computes it."""
    with _quiet():
        m = mujoco.MjModel.from_xml_path(str(ROBOT_XML))
    return {
        m.body(b).name: float(m.body_invweight0[b, 0])
        for b in range(m.nbody)
        if m.body(b).name.startswith("finger_")
    }


def _configure_robot(spec: mujoco.MjSpec, platform: PlatformConfig) -> None:
    grip = platform.gripper
    act = spec.actuator("act_gripper")
    act.forcerange = [-grip.max_force_n, grip.max_force_n]
    act.ctrlrange = [0.0, grip.max_opening]
    for name in PAD_GEOMS:
        geom = spec.geom(name)
        geom.friction = [grip.pad_friction, geom.friction[1], geom.friction[2]]
    # The mechanical stops sit 1 mm beyond the commanded full opening, so open fingers are
    # held by the actuator and never chatter against a joint limit (a spurious F/T spike).
    half = 0.5 * grip.max_opening + 0.001
    for name in FINGER_JOINTS:
        spec.joint(name).range = [0.0, half]


def add_object(
    spec: mujoco.MjSpec,
    obj: ObjectModel,
    pose: Pose | None = None,
    *,
    static: bool = False,
    boxes: Boxes | None = None,
) -> mujoco.MjsBody:
    """Add body `object` (free joint `object_free` unless static) with hull and visual geoms.

    pose: object_to_world at build time (default: 0.45, 0, 0.1, identity). The body's inertia
    comes from the hulls scaled to obj.mass; the visual mesh has no mass and no contacts.
    boxes: collision geoms `object_box_<i>` (object frame) instead of the hulls (a planner's
    world model that knows the object only from its edges, graspexp/vision/obstacles.py).
    """
    if pose is None:
        pose = Pose(np.array([0.45, 0.0, 0.1]), np.array([1.0, 0.0, 0.0, 0.0]))
    if not obj.hulls:
        raise SceneError(f"object {obj.name!r} has no collision hulls")
    body = spec.worldbody.add_body(
        name="object",
        pos=np.asarray(pose.position, dtype=float).tolist(),
        quat=quat_normalize(pose.quaternion).tolist(),
    )
    if not static:
        body.add_freejoint(name="object_free")
    volume, com, inertia = union_inertia(obj.hulls)
    if volume <= 0.0:
        raise SceneError("the object's collision hulls have no volume")
    density = float(obj.mass) / volume
    body.explicitinertial = True
    body.mass = float(obj.mass)
    body.ipos = com.tolist()
    i = density * inertia
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    rgba = [float(c) for c in obj.rgba]
    for k, (centre, half) in enumerate(zip(*(boxes or ([], [])), strict=True)):
        body.add_geom(
            name=f"object_box_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=np.asarray(centre, float).tolist(),
            size=np.asarray(half, float).tolist(),
            contype=_WORLD_CONTYPE,
            conaffinity=_WORLD_CONTYPE,
            group=3,
            rgba=[rgba[0], rgba[1], rgba[2], 0.5],
            density=0.0,
        )
    for k, hull in enumerate([] if boxes is not None else obj.hulls):
        mesh = spec.add_mesh(name=f"object_hull_{k}_mesh")
        mesh.uservert = np.asarray(hull.vertices, dtype=np.float32).ravel().tolist()
        mesh.userface = np.asarray(hull.faces, dtype=np.int32).ravel().tolist()
        body.add_geom(
            name=f"object_hull_{k}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh.name,
            friction=[float(obj.friction), 0.005, 0.0001],
            condim=4,
            contype=_WORLD_CONTYPE,
            conaffinity=_WORLD_CONTYPE,
            group=3,
            rgba=[rgba[0], rgba[1], rgba[2], 0.5],
            density=0.0,
        )
    vmesh = spec.add_mesh(name="object_visual_mesh")
    vmesh.uservert = np.asarray(obj.mesh.vertices, dtype=np.float32).ravel().tolist()
    vmesh.userface = np.asarray(obj.mesh.faces, dtype=np.int32).ravel().tolist()
    vmesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    body.add_geom(
        name="object_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=vmesh.name,
        contype=0,
        conaffinity=0,
        group=2,
        rgba=rgba,
        density=0.0,
    )
    return body


def build_spec(
    obj: ObjectModel | None = None,
    platform: PlatformConfig | None = None,
    *,
    floor_offset: float = 0.0,
    object_pose: Pose | None = None,
    static_object: bool = False,
    object_boxes: Boxes | None = None,
) -> mujoco.MjSpec:
    """The world + robot (+ object) as an uncompiled MjSpec, for callers that add their own.

    floor_offset: lower the floor by this many metres (a planner's world model, paper §5.1).
    object_pose / static_object: where the object starts; a static object has no free joint
    (a world model with the object where an estimate puts it). object_boxes: the object's
    collision geoms as these boxes (`add_object`).
    """
    platform = platform or load_platform()
    spec = mujoco.MjSpec.from_file(str(WORLD_XML))
    # Sleeping makes MuJoCo compute a static body's pose once (set_object_pose's writes would
    # be lost); nothing in such a world could sleep anyway (static object, actuated robot).
    _configure_world(spec, platform, floor_offset, sleep=not static_object)
    robot = mujoco.MjSpec.from_file(str(ROBOT_XML))
    _configure_robot(robot, platform)
    frame = spec.worldbody.add_frame()
    with _quiet():
        # The shared names (joint1, tcp, ...) stay unprefixed; MuJoCo warns about that, but
        # the names are unique and `write_xml` output reloads (tested).
        spec.attach(robot, prefix="", frame=frame)
    foam.add_finger_pairs(spec, platform, _finger_invweights())
    if obj is not None:
        add_object(spec, obj, object_pose, static=static_object, boxes=object_boxes)
        if not static_object:
            foam.add_object_pairs(spec, obj, platform)
    return spec


def planner_world_model(
    obj: ObjectModel, platform: PlatformConfig, boxes: Boxes | None
) -> mujoco.MjModel:
    """The compiled model a planner checks against: the platform's robot and floor, and the
    object as `boxes` (object frame; None: its exact collision hulls)."""
    with _quiet():
        return build_spec(obj, platform, object_boxes=boxes).compile()


@dataclass(frozen=True)
class SceneIds:
    """Indices into the compiled model of everything the code touches."""

    arm_joints: np.ndarray  # (6,) joint ids
    arm_qpos: np.ndarray  # (6,) qpos addresses
    arm_dof: np.ndarray  # (6,) dof addresses
    arm_act: np.ndarray  # (6,) actuator ids
    gripper_act: int
    finger_qpos: np.ndarray  # (2,)
    tcp_site: int
    ft_site: int
    gripper_body: int
    ft_force: slice  # into data.sensordata
    ft_torque: slice
    ft_accel: slice
    ft_gyro: slice
    finger_gap: int
    floor_geom: int
    robot_geoms: np.ndarray  # (n,) geom ids of arm and gripper
    pad_geoms: np.ndarray  # (2,)
    object_body: int  # -1 without an object
    object_qpos: int  # -1 without a free joint
    object_dof: int
    object_geoms: np.ndarray  # collision hulls
    cameras: dict[str, int]


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    s = model.sensor(name)
    adr = int(s.adr[0])
    return slice(adr, adr + int(s.dim[0]))


def _subtree(model: mujoco.MjModel, root: int) -> np.ndarray:
    inside = np.zeros(model.nbody, dtype=bool)
    inside[root] = True
    for b in range(root + 1, model.nbody):
        inside[b] = inside[model.body_parentid[b]]
    return inside


def _ids(model: mujoco.MjModel) -> SceneIds:
    try:
        arm_joints = np.array([model.joint(n).id for n in ARM_JOINTS])
        base = model.body("base").id
        obj = model.body("object").id if _has(model, mujoco.mjtObj.mjOBJ_BODY, "object") else -1
        robot_bodies = np.flatnonzero(_subtree(model, base))
        robot_geoms = np.flatnonzero(np.isin(model.geom_bodyid, robot_bodies))
        if obj >= 0:
            jnt = model.body_jntadr[obj]
            free = jnt >= 0 and model.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE
            object_qpos = int(model.jnt_qposadr[jnt]) if free else -1
            object_dof = int(model.jnt_dofadr[jnt]) if free else -1
            object_geoms = np.array(
                [
                    g
                    for g in range(model.ngeom)
                    if (model.geom(g).name or "").startswith("object_hull_")
                ]
            )
        else:
            object_qpos = object_dof = -1
            object_geoms = np.zeros(0, dtype=int)
        return SceneIds(
            arm_joints=arm_joints,
            arm_qpos=model.jnt_qposadr[arm_joints].copy(),
            arm_dof=model.jnt_dofadr[arm_joints].copy(),
            arm_act=np.array([model.actuator(f"act_{n}").id for n in ARM_JOINTS]),
            gripper_act=model.actuator("act_gripper").id,
            finger_qpos=np.array([model.jnt_qposadr[model.joint(n).id] for n in FINGER_JOINTS]),
            tcp_site=model.site("tcp").id,
            ft_site=model.site("ft_site").id,
            gripper_body=model.body("gripper").id,
            ft_force=_sensor_slice(model, "ft_force"),
            ft_torque=_sensor_slice(model, "ft_torque"),
            ft_accel=_sensor_slice(model, "ft_accel"),
            ft_gyro=_sensor_slice(model, "ft_gyro"),
            finger_gap=int(model.sensor("finger_gap_sensor").adr[0]),
            floor_geom=model.geom("floor").id,
            robot_geoms=robot_geoms,
            pad_geoms=np.array([model.geom(n).id for n in PAD_GEOMS]),
            object_body=obj,
            object_qpos=object_qpos,
            object_dof=object_dof,
            object_geoms=object_geoms,
            cameras={n: model.camera(n).id for n in (*STEREO_CAMERAS, TOP_CAMERA, "overview")},
        )
    except KeyError as exc:
        raise SceneError(f"the scene model lacks {exc}") from None


def _has(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> bool:
    return mujoco.mj_name2id(model, kind, name) >= 0


class Scene:
    """A compiled world: `model`, `data`, the `spec` it came from, and named ids (`ids`).

    The arm starts at the platform's park configuration with the gripper open.
    """

    def __init__(
        self, spec: mujoco.MjSpec, platform: PlatformConfig, obj: ObjectModel | None = None
    ) -> None:
        self.spec = spec
        self.platform = platform
        self.obj = obj
        try:
            with _quiet():
                self.model = spec.compile()
        except ValueError as exc:
            raise SceneError(f"the scene does not compile: {exc}") from None
        self.data = mujoco.MjData(self.model)
        self.ids = _ids(self.model)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.reset()

    # -- state -----------------------------------------------------------------------------

    def reset(self, arm_q: np.ndarray | None = None, object_pose: Pose | None = None) -> None:
        """Reset the simulation: arm at `arm_q` (default: park), still, gripper open."""
        m, d, ids = self.model, self.data, self.ids
        mujoco.mj_resetData(m, d)
        q = np.asarray(self.platform.arm.park if arm_q is None else arm_q, dtype=float)
        d.qpos[ids.arm_qpos] = q
        d.ctrl[ids.arm_act] = q
        half = 0.5 * self.platform.gripper.max_opening
        d.qpos[ids.finger_qpos] = half
        d.ctrl[ids.gripper_act] = 2 * half
        if object_pose is not None:
            self.set_object_pose(object_pose)
        mujoco.mj_forward(m, d)

    def arm_q(self) -> np.ndarray:
        """Arm joint positions (6,), radians."""
        return self.data.qpos[self.ids.arm_qpos].copy()

    def finger_gap(self) -> float:
        """Distance between the finger pads (m), from the gripper's encoder."""
        return float(self.data.sensordata[self.ids.finger_gap])

    def object_pose(self) -> Pose:
        """Ground-truth object_to_world (not for perception)."""
        b = self.ids.object_body
        if b < 0:
            raise SceneError("the scene has no object")
        return Pose(self.data.xpos[b].copy(), self.data.xquat[b].copy())

    def set_object_pose(self, object_to_world: Pose, *, forward: bool = True) -> None:
        """Teleport the object (zero velocity); a static object's body pose is changed."""
        ids = self.ids
        if ids.object_body < 0:
            raise SceneError("the scene has no object")
        pos = np.asarray(object_to_world.position, dtype=float)
        quat = quat_normalize(object_to_world.quaternion)
        if ids.object_qpos >= 0:
            self.data.qpos[ids.object_qpos : ids.object_qpos + 3] = pos
            self.data.qpos[ids.object_qpos + 3 : ids.object_qpos + 7] = quat
            self.data.qvel[ids.object_dof : ids.object_dof + 6] = 0.0
        else:
            self.model.body_pos[ids.object_body] = pos
            self.model.body_quat[ids.object_body] = quat
        if forward:
            mujoco.mj_forward(self.model, self.data)

    def object_velocity(self) -> np.ndarray:
        """Object's (6,) generalized velocity: linear (world, m/s), angular (body, rad/s)."""
        dof = self.ids.object_dof
        if dof < 0:
            return np.zeros(6)
        return self.data.qvel[dof : dof + 6].copy()

    def tcp_pose(self) -> Pose:
        """tcp_to_world from the current kinematics."""
        s = self.ids.tcp_site
        return Pose(
            self.data.site_xpos[s].copy(), matrix_to_quat(self.data.site_xmat[s].reshape(3, 3))
        )

    # -- cameras ---------------------------------------------------------------------------

    def _camera(self, name: str) -> int:
        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cid < 0:
            raise SceneError(f"no camera named {name!r}")
        return cid

    def camera_intrinsics(self, name: str, width: int | None = None, height: int | None = None):
        """3x3 pinhole matrix K (pixels) of camera `name` for a width x height image.

        f = (height/2) / tan(fovy/2) (square pixels), cx = (width-1)/2, cy = (height-1)/2 with
        pixel (0, 0) the centre of the top-left pixel (OpenCV's convention).
        """
        cid = self._camera(name)
        w = width or self.platform.cameras.width
        h = height or self.platform.cameras.height
        f = 0.5 * h / np.tan(0.5 * np.radians(self.model.cam_fovy[cid]))
        return np.array([[f, 0.0, 0.5 * (w - 1)], [0.0, f, 0.5 * (h - 1)], [0.0, 0.0, 1.0]])

    def camera_to_world(self, name: str, convention: str = "mujoco") -> Pose:
        """Pose of camera `name` in the world.

        convention "mujoco": +x right, +y up, looking along -z; "opencv": +x right, +y down,
        looking along +z (pairs with `camera_intrinsics`).
        """
        cid = self._camera(name)
        rot = self.data.cam_xmat[cid].reshape(3, 3)
        if convention == "opencv":
            rot = rot @ _OPENCV_FROM_MUJOCO
        elif convention != "mujoco":
            raise SceneError(f"camera convention {convention!r}: expected 'mujoco' or 'opencv'")
        return Pose(self.data.cam_xpos[cid].copy(), matrix_to_quat(rot))

    def project(self, name: str, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (n, 2) of world points (n, 3) in camera `name`, and depth (n,) m."""
        cam = self.camera_to_world(name, "opencv").inverse()
        pc = cam.apply(np.atleast_2d(points))
        k = self.camera_intrinsics(name)
        z = pc[:, 2]
        uv = (pc[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]) * k[[0, 1], [0, 1]] + k[
            :2, 2
        ]
        return uv, z

    def render(
        self, camera: str = "stereo_left", width: int | None = None, height: int | None = None
    ):
        """RGB image (height, width, 3) uint8 from camera `camera` (needs an OpenGL backend)."""
        cid = self._camera(camera)
        w = width or self.platform.cameras.width
        h = height or self.platform.cameras.height
        key = (w, h)
        renderer = self._renderers.get(key)
        if renderer is None:
            try:
                renderer = mujoco.Renderer(self.model, height=h, width=w)
            except Exception as exc:  # no GL context (MUJOCO_GL=egl or osmesa needed)
                raise SceneError(f"cannot render: {exc}") from None
            self._renderers[key] = renderer
        renderer.update_scene(self.data, camera=cid)
        return renderer.render().copy()

    def render_png(self, path: str | Path, camera: str = "stereo_left") -> Path:
        """Render camera `camera` and write it as a PNG file; returns the path."""
        import cv2

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        image = self.render(camera)
        if not cv2.imwrite(str(path), image[:, :, ::-1]):
            raise SceneError(f"{path}: cannot write the image")
        return path

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    # -- export ----------------------------------------------------------------------------

    def to_xml(self) -> str:
        """One self-contained MJCF document (meshes inline) of this scene."""
        with _quiet():
            return self.spec.to_xml()

    def write_xml(self, path: str | Path) -> Path:
        """Write `to_xml()` to `path` (opens with `python -m mujoco.viewer --mjcf=PATH`)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_xml())
        return path


def build_scene(
    obj: ObjectModel | None = None,
    platform: PlatformConfig | None = None,
    *,
    floor_offset: float = 0.0,
    object_pose: Pose | None = None,
    static_object: bool = False,
) -> Scene:
    """Compile world + robot + object into a Scene (see `build_spec` for the options)."""
    platform = platform or load_platform()
    spec = build_spec(
        obj,
        platform,
        floor_offset=floor_offset,
        object_pose=object_pose,
        static_object=static_object,
    )
    return Scene(spec, platform, obj)
