"""Stereo rig: rendering with perception settings and the calibration of MuJoCo cameras.

Calibration follows OpenCV: a world point X (metres, world frame) maps to the camera frame as
X_cam = R @ X + t (x right, y down, z forward) and to pixels as u ~ K @ X_cam, with pixel
centres at integer coordinates (column u, row v, origin at the top-left pixel's centre).
MuJoCo cameras look along their local -z with +y up, so the OpenCV camera axes in the world are
cam_xmat @ diag(1, -1, -1). Intrinsics come from `model.cam_fovy` (vertical field of view).

Perception sees only what `StereoCamera.render` returns and the calibration: never the state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import mujoco
import numpy as np

from graspexp.errors import GraspexpError

__all__ = [
    "LEFT",
    "RIGHT",
    "TOP",
    "CameraCalibration",
    "StereoCalibration",
    "StereoCamera",
    "calibrate_camera",
    "calibrate_stereo",
    "quarter_turned",
    "turn_image",
]

LEFT = "stereo_left"
RIGHT = "stereo_right"
TOP = "stereo_top"


@dataclass(frozen=True)
class CameraCalibration:
    """Pinhole camera without distortion (OpenCV convention).

    K (3, 3) intrinsics in pixels; R (3, 3) and t (3,) map world to camera coordinates.
    """

    name: str
    width: int
    height: int
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray

    @property
    def P(self) -> np.ndarray:
        """Projection matrix (3, 4) from homogeneous world points to homogeneous pixels."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def centre(self) -> np.ndarray:
        """Optical centre in the world frame (3,), metres."""
        return -self.R.T @ self.t

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) in the camera frame (n, 3)."""
        return np.asarray(points, dtype=float) @ self.R.T + self.t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) as (u, v) and depths (n,) in metres of world points (n, 3)."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        uvw = pc @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[:, :2] / uvw[:, 2:3]
        return uv, z

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "R": self.R.tolist(),
            "t": self.t.tolist(),
        }


def calibrate_camera(
    model: mujoco.MjModel, data: mujoco.MjData, name: str, width: int, height: int
) -> CameraCalibration:
    """Calibration of camera `name` for images of width x height pixels.

    Uses `model.cam_fovy` (degrees, vertical) for the focal length f = (h / 2) / tan(fovy / 2),
    square pixels, the principal point at the image centre, and `data.cam_xpos`/`cam_xmat`
    (forward kinematics must have run) for the pose.
    """
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
    if cam_id < 0:
        raise GraspexpError(f"camera {name!r} not found in the model")
    if hasattr(model, "cam_sensorsize") and np.any(model.cam_sensorsize[cam_id] > 0):
        fx_len, fy_len, cx_len, cy_len = model.cam_intrinsic[cam_id]
        sw, sh = model.cam_sensorsize[cam_id]
        fx, fy = fx_len / sw * width, fy_len / sh * height
        cx = (width - 1) / 2.0 + cx_len / sw * width
        cy = (height - 1) / 2.0 + cy_len / sh * height
    else:
        fy = 0.5 * height / np.tan(0.5 * np.radians(model.cam_fovy[cam_id]))
        fx = fy
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    cam_to_world = data.cam_xmat[cam_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    R = cam_to_world.T.copy()
    t = -R @ data.cam_xpos[cam_id]
    return CameraCalibration(name, int(width), int(height), K, R, t)


@dataclass(frozen=True)
class StereoCalibration:
    """A calibrated pair and its rectification (cv2.stereoRectify, no distortion).

    Rectified images share the intrinsics `Kr` (3, 3); a point X_left in the left camera frame
    is X_rect = R1 @ X_left in the rectified left frame. Rectified rows are epipolar lines and
    disparity d = u_left - u_right gives depth Z = f * baseline / d.
    """

    left: CameraCalibration
    right: CameraCalibration
    R1: np.ndarray
    R2: np.ndarray
    Kr: np.ndarray
    baseline: float
    maps_left: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    maps_right: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def rect_to_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (3, 3) and translation (3,) mapping rectified-left coordinates to world."""
        rot = self.left.R.T @ self.R1.T
        return rot, self.left.centre

    def project_rectified(self, points: np.ndarray, camera: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) in rectified image `camera` (0 left, 1 right) and depths (n,) (m)
        of world points (n, 3); the right camera sits at +baseline along rectified x."""
        rot, centre = self.rect_to_world
        xr = (np.asarray(points, float) - centre) @ rot
        x = xr[:, 0] - (self.baseline if camera == 1 else 0.0)
        z = xr[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([x / z, xr[:, 1] / z], 1) * np.diag(self.Kr)[:2] + self.Kr[:2, 2]
        return uv, z

    def rectify(
        self, left: np.ndarray, right: np.ndarray, interpolation: int = cv2.INTER_LINEAR
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rectified copies of a stereo pair (or the same arrays when already rectified)."""
        if self.maps_left is None or self.maps_right is None:
            return left, right
        return (
            cv2.remap(left, *self.maps_left, interpolation),
            cv2.remap(right, *self.maps_right, interpolation),
        )


def quarter_turned(cam: CameraCalibration) -> CameraCalibration:
    """The calibration of `turn_image` of cam's images (a quarter turn clockwise: the image's
    up becomes its right): pixel (u', v') = (h - 1 - v, u) of a w x h image, an h x w image;
    camera axes x' = -y, y' = x, z' = z, so K' = [[fy, 0, h - 1 - cy], [0, fx, cx], [0, 0, 1]].
    A pair stacked along camera y (the top camera above the left one) becomes, turned, a pair
    along x' that `calibrate_stereo` rectifies to rows like any other."""
    K = cam.K
    kq = np.array([[K[1, 1], 0.0, cam.height - 1 - K[1, 2]], [0.0, K[0, 0], K[0, 2]],
                   [0.0, 0.0, 1.0]])  # fmt: skip
    q = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return CameraCalibration(cam.name, cam.height, cam.width, kq, q @ cam.R, q @ cam.t)


def turn_image(image: np.ndarray) -> np.ndarray:
    """The image (h, w, ...) turned a quarter clockwise, (w, h, ...): see `quarter_turned`."""
    return np.ascontiguousarray(np.rot90(image, -1))


def calibrate_stereo(left: CameraCalibration, right: CameraCalibration) -> StereoCalibration:
    """Rectification of a calibrated pair; skipped (identity) when it is already rectified."""
    if (left.width, left.height) != (right.width, right.height):
        raise GraspexpError("stereo cameras must have the same image size")
    R = right.R @ left.R.T
    T = right.t - R @ left.t
    baseline = float(np.linalg.norm(T))
    if baseline < 1e-6:
        raise GraspexpError("stereo cameras coincide: baseline is zero")
    aligned = (
        np.allclose(R, np.eye(3), atol=1e-9)
        and np.allclose(left.K, right.K)
        and abs(T[0]) > 0.999999 * baseline
        and T[0] < 0
    )
    if aligned:
        return StereoCalibration(left, right, np.eye(3), np.eye(3), left.K.copy(), baseline)
    size = (left.width, left.height)
    zeros = np.zeros(5)
    R1, R2, P1, _P2, _Q, _r1, _r2 = cv2.stereoRectify(
        left.K,
        zeros,
        right.K,
        zeros,
        size,
        R,
        T.reshape(3, 1),
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=0,
    )
    Kr = P1[:, :3].copy()
    maps_l = cv2.initUndistortRectifyMap(left.K, zeros, R1, Kr, size, cv2.CV_32FC1)
    maps_r = cv2.initUndistortRectifyMap(right.K, zeros, R2, Kr, size, cv2.CV_32FC1)
    return StereoCalibration(left, right, R1, R2, Kr, baseline, maps_l, maps_r)


class StereoCamera:
    """Renders the stereo pair with perception settings: no shadows, reflections or MSAA; and
    the rig's third camera `top` (above the left one) where the model has it.

    calibration: the left-right pair's; vertical: the left-top pair's, both quarter turned
    (`quarter_turned`; None without a top camera).

    One `mujoco.Renderer` is created and reused. `model.vis.quality.offsamples` is set to 0
    and the offscreen buffer is enlarged when needed (both change only rendering).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        width: int = 640,
        height: int = 480,
        left: str = LEFT,
        right: str = RIGHT,
        top: str | None = TOP,
    ) -> None:
        for name in (left, right):
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
                raise GraspexpError(f"camera {name!r} not found in the model")
        self.model = model
        self.width, self.height = int(width), int(height)
        self.names = (left, right)
        model.vis.quality.offsamples = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        try:
            self.renderer = mujoco.Renderer(model, self.height, self.width)
        except Exception as exc:  # MuJoCo chose its GL backend from MUJOCO_GL at import
            raise GraspexpError(
                f"cannot render offscreen ({exc}); without a display, set MUJOCO_GL=egl before "
                "mujoco is imported (the graspexp command, the tests and the benches do)"
            ) from None
        self.option = mujoco.MjvOption()
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        cal_left = calibrate_camera(model, data, left, self.width, self.height)
        self.calibration = calibrate_stereo(
            cal_left, calibrate_camera(model, data, right, self.width, self.height)
        )
        self.top = (
            top if top and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, top) >= 0 else None
        )
        self.top_calibration: CameraCalibration | None = None
        self.vertical: StereoCalibration | None = None
        if self.top is not None:
            self.top_calibration = calibrate_camera(model, data, self.top, self.width, self.height)
            self.vertical = calibrate_stereo(
                quarter_turned(cal_left), quarter_turned(self.top_calibration)
            )

    def _render_one(self, data: mujoco.MjData, name: str, depth: bool) -> np.ndarray:
        r = self.renderer
        r.update_scene(data, camera=name, scene_option=self.option)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        if depth:
            r.enable_depth_rendering()
            try:
                return r.render().copy()
            finally:
                r.disable_depth_rendering()
        return r.render().copy()

    def render(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Left and right RGB images (height, width, 3) uint8 of the current state."""
        return self._render_one(data, self.names[0], False), self._render_one(
            data, self.names[1], False
        )

    def render_all(self, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
        """Left, right and (with a top camera) top RGB images (height, width, 3) uint8."""
        pair = self.render(data)
        if self.top is None:
            return pair
        return (*pair, self.render_top(data))

    def render_top(self, data: mujoco.MjData) -> np.ndarray:
        """The top camera's RGB image (height, width, 3) uint8 (the rig must have one)."""
        if self.top is None:
            raise GraspexpError("the rig has no top camera")
        return self._render_one(data, self.top, False)

    def render_depth(self, data: mujoco.MjData, camera: int = 0) -> np.ndarray:
        """Depth (metres along the optical axis) (height, width) float32 of camera 0 (left)
        or 1 (right). A sensor of its own: the default perception path does not use it."""
        return self._render_one(data, self.names[camera], True)

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> StereoCamera:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
