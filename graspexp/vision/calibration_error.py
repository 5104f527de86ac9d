"""The errors of the rig's calibration: what perception believes about its cameras, off the truth.

A real rig is calibrated once (a checkerboard for the intrinsics and the stereo pair, a
robot-camera calibration for the rig in the robot's world frame) and works with that
calibration's errors until it is calibrated again. So the errors are drawn once per run, from
the run's seed alone (`draw_calibration_error`: every worker of a run draws the same), logged
in the run's header, and applied to the calibration perception uses (`CalibrationError.believed`),
never to the cameras that render.

- Intrinsics and stereo: a checkerboard calibration is simulated on the rig. A board is shown at
  `board_views` poses in front of the cameras, its corners are projected by the exact cameras
  and detected with Gaussian noise of `corner_noise_px` (px, per coordinate), and OpenCV
  calibrates each camera (pinhole, no distortion) and then the pair (cv2.stereoCalibrate):
  the errors are those of its result, so they have the sizes and the correlations that this
  reprojection noise gives (a pitch of the right camera and a shift of its principal point
  that leave the epipolar lines in place, for instance). Each camera's K is believed off by
  (dfx, dfy, dcx, dcy) px; the right camera's pose relative to the left (OpenCV's R, T:
  X_right = R X_left + T) is believed as exp([w]) R and T + dT, w and dT in the right camera's
  frame.
- Hand-eye (robot-camera): the rig's pose in the world is believed as D o (true pose), with D
  the rigid motion x -> R_d (x - c) + c + t_d about the rig's midpoint c (R_d = exp([r]), r and
  t_d zero-mean Gaussians per axis): a point the rig sees at X is believed at D(X), so the
  estimates are off by D.

The visual models (assets/objects/visual/) keep the exact calibration: each is prior knowledge
acquired once in its own rig (graspexp/vision/model.py), and its frame is the object frame the
grasps are learned in, so an error of that acquisition would only rename the object frame; the
run's errors are those of the rig that watches the trials.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from graspexp.scene import STEREO_CAMERAS, stereo_rig_poses
from graspexp.se3 import exp_so3, quat_to_matrix
from graspexp.vision.camera import (
    CameraCalibration,
    StereoCalibration,
    calibrate_stereo,
    quarter_turned,
)

__all__ = [
    "CALIBRATION_STREAM",
    "CalibrationError",
    "draw_calibration_error",
    "hand_eye_error",
    "rig_calibration",
    "run_calibration_error",
]

#: The run seed's stream for the calibration errors: np.random.default_rng([seed, this]),
#: independent of the trials' (SeedSequence spawn keys) and the workers' chains ([seed, w]).
CALIBRATION_STREAM = 0xCA11B


@dataclass(frozen=True)
class CalibrationError:
    """One draw of the calibration's errors (SI units).

    intrinsics (2, 4) px: (dfx, dfy, dcx, dcy) of the left and right camera; stereo_rotation (3,)
    rad and stereo_translation (3,) m: w and dT above; hand_eye_rotation (3,) rad (a rotation
    vector, world frame) and hand_eye_translation (3,) m: r and t_d above;
    reprojection_rms_px: the simulated stereo calibration's RMS reprojection error (None when
    the errors were given, not calibrated).
    """

    intrinsics: np.ndarray
    stereo_rotation: np.ndarray
    stereo_translation: np.ndarray
    hand_eye_rotation: np.ndarray
    hand_eye_translation: np.ndarray
    reprojection_rms_px: float | None = None

    @classmethod
    def zero(cls) -> CalibrationError:
        z3 = np.zeros(3)
        return cls(np.zeros((2, 4)), z3, z3, z3, z3)

    @classmethod
    def hand_eye(cls, rotation: np.ndarray, translation: np.ndarray) -> CalibrationError:
        """A hand-eye error alone (rotation vector rad, translation m)."""
        z3 = np.zeros(3)
        return cls(np.zeros((2, 4)), z3, z3, np.asarray(rotation, float),
                   np.asarray(translation, float))  # fmt: skip

    def believed(self, truth: StereoCalibration) -> StereoCalibration:
        """The calibration perception believes, of a rig whose exact calibration is `truth`."""
        left, right = truth.left, truth.right
        c = 0.5 * (left.centre + right.centre)
        rd = exp_so3(self.hand_eye_rotation)
        # World -> camera through D^-1(x) = R_d^T (x - c - t_d) + c.
        r_l = left.R @ rd.T
        t_l = left.t + left.R @ (c - rd.T @ (c + self.hand_eye_translation))
        r_lr = right.R @ left.R.T
        t_lr = right.t - r_lr @ left.t
        r_lr_b = exp_so3(self.stereo_rotation) @ r_lr
        t_lr_b = t_lr + self.stereo_translation
        r_r = r_lr_b @ r_l
        t_r = r_lr_b @ t_l + t_lr_b
        return calibrate_stereo(
            _camera(left, self._K(left.K, 0), r_l, t_l),
            _camera(right, self._K(right.K, 1), r_r, t_r),
        )

    def believed_vertical(
        self, pair: StereoCalibration, top: CameraCalibration
    ) -> StereoCalibration:
        """The believed calibration of the rig's vertical pair (left and `top`, the exact top
        camera; both quarter turned, camera.quarter_turned): the left camera as `believed(pair)`
        has it, so both pairs agree on it, and the top camera's pose relative to the left and
        its intrinsics off by the right camera's draw (its row of `intrinsics`, exp([w]) and dT
        applied in the top camera's frame): one draw of a camera's and a baseline's errors
        serves both baselines (the sizes are those of the same checkerboard calibration)."""
        left_b = self.believed(pair).left
        left = pair.left
        r_lt = top.R @ left.R.T
        t_lt = top.t - r_lt @ left.t
        r_lt_b = exp_so3(self.stereo_rotation) @ r_lt
        t_lt_b = t_lt + self.stereo_translation
        top_b = _camera(top, self._K(top.K, 1), r_lt_b @ left_b.R, r_lt_b @ left_b.t + t_lt_b)
        return calibrate_stereo(quarter_turned(left_b), quarter_turned(top_b))

    def _K(self, K: np.ndarray, cam: int) -> np.ndarray:
        dfx, dfy, dcx, dcy = self.intrinsics[cam]
        out = K.astype(float).copy()
        out[0, 0] += dfx
        out[1, 1] += dfy
        out[0, 2] += dcx
        out[1, 2] += dcy
        return out

    def to_json(self) -> dict:
        """The draw in the log's units: px, degrees, mm (per axis, and the norms)."""

        def deg(v):
            return [round(math.degrees(float(x)), 5) for x in v]

        def mm(v):
            return [round(1e3 * float(x), 4) for x in v]

        rms = self.reprojection_rms_px
        return {
            "intrinsics_px": [[round(float(x), 4) for x in row] for row in self.intrinsics],
            "stereo_rotation_deg": deg(self.stereo_rotation),
            "stereo_translation_mm": mm(self.stereo_translation),
            "hand_eye_rotation_deg": deg(self.hand_eye_rotation),
            "hand_eye_translation_mm": mm(self.hand_eye_translation),
            "stereo_angle_deg": round(math.degrees(np.linalg.norm(self.stereo_rotation)), 5),
            "hand_eye_angle_deg": round(math.degrees(np.linalg.norm(self.hand_eye_rotation)), 4),
            "hand_eye_offset_mm": round(1e3 * float(np.linalg.norm(self.hand_eye_translation)), 3),
            "reprojection_rms_px": None if rms is None else round(float(rms), 4),
        }

    def summary(self) -> str:
        """One line for a person: the sizes of each error."""
        j = self.to_json()
        st_mm = 1e3 * float(np.linalg.norm(self.stereo_translation))
        rms = "" if self.reprojection_rms_px is None else (
            f" (checkerboard calibration, RMS {self.reprojection_rms_px:.3f} px)")  # fmt: skip
        return (
            f"calibration errors: focal lengths up to "
            f"{float(np.max(np.abs(self.intrinsics[:, :2]))):.2f} px, principal points up to "
            f"{float(np.max(np.abs(self.intrinsics[:, 2:]))):.2f} px, stereo "
            f"{j['stereo_angle_deg']:.3f} deg and {st_mm:.3f} mm{rms}; hand-eye "
            f"{j['hand_eye_angle_deg']:.3f} deg, {j['hand_eye_offset_mm']:.2f} mm"
        )


def _camera(cam: CameraCalibration, K: np.ndarray, R: np.ndarray, t: np.ndarray):
    return CameraCalibration(cam.name, cam.width, cam.height, K, R, t)


def rig_calibration(cameras) -> StereoCalibration:
    """The exact calibration of the stereo rig that config.CamerasSection `cameras` places (the
    scene's `stereo_rig_poses`, the intrinsics of `camera.calibrate_camera`)."""
    w, h = cameras.width, cameras.height
    f = 0.5 * h / math.tan(0.5 * math.radians(cameras.fovy_deg))
    K = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    out = []
    poses = stereo_rig_poses(_Platform(cameras))
    for name in STEREO_CAMERAS:
        R = (quat_to_matrix(poses[name].quaternion) @ np.diag([1.0, -1.0, -1.0])).T
        out.append(CameraCalibration(name, w, h, K, R, -R @ poses[name].position))
    return calibrate_stereo(*out)


class _Platform:
    """What `stereo_rig_poses` reads of a platform: its cameras."""

    def __init__(self, cameras) -> None:
        self.cameras = cameras


def hand_eye_error(sizes, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vector (3,) rad and translation (3,) m of a hand-eye error: zero-mean Gaussians
    per axis with config.CalibrationErrorSection's standard deviations."""
    r = rng.normal(0.0, math.radians(sizes.hand_eye_rotation_deg), 3)
    t = rng.normal(0.0, 1e-3 * sizes.hand_eye_translation_mm, 3)
    return r, t


def _board_views(truth: StereoCalibration, sizes, rng: np.random.Generator):
    """Object points (n, m, 3) of the board and their noisy pixels (n, m, 2) in each camera:
    `board_views` poses of the board near the rig's target, facing the rig within 35 degrees,
    each seen whole by both cameras."""
    nx, ny = sizes.board_corners
    sq = 1e-3 * sizes.board_square_mm
    gx, gy = np.meshgrid(np.arange(nx) - (nx - 1) / 2, np.arange(ny) - (ny - 1) / 2)
    board = np.stack([gx.ravel() * sq, gy.ravel() * sq, np.zeros(nx * ny)], 1)
    rig = 0.5 * (truth.left.centre + truth.right.centre)
    cam_to_world = truth.left.R.T
    target = rig + cam_to_world[:, 2] * sizes.board_distance
    objects, pixels = [], ([], [])
    while len(objects) < sizes.board_views:
        centre = target + cam_to_world @ np.array([*rng.uniform(-0.12, 0.12, 2),
                                                    rng.uniform(-0.15, 0.15)])  # fmt: skip
        # The board's +z towards the rig, tilted up to 35 degrees, turned about its normal.
        tilt = rng.normal(0.0, 1.0, 2)
        tilt *= math.radians(rng.uniform(0.0, 35.0)) / max(np.linalg.norm(tilt), 1e-12)
        spin = rng.uniform(-math.pi, math.pi)
        rot = cam_to_world @ exp_so3(np.array([*tilt, 0.0])) @ np.diag([1.0, -1.0, -1.0])
        rot = rot @ exp_so3(np.array([0.0, 0.0, spin]))
        world = board @ rot.T + centre
        seen = []
        for cam in (truth.left, truth.right):
            uv, z = cam.project(world)
            uv = uv + rng.normal(0.0, sizes.corner_noise_px, uv.shape)
            inside = (uv[:, 0] > 0) & (uv[:, 0] < cam.width - 1)
            inside &= (uv[:, 1] > 0) & (uv[:, 1] < cam.height - 1) & (z > 0)
            seen.append(uv if inside.all() else None)
        if seen[0] is None or seen[1] is None:
            continue
        objects.append(board)
        pixels[0].append(seen[0])
        pixels[1].append(seen[1])
    return objects, pixels


def _stereo_calibration(truth: StereoCalibration, sizes, rng: np.random.Generator):
    """Intrinsics (2, 4), stereo rotation (3,) and translation (3,) errors and the RMS
    reprojection error (px) of a simulated checkerboard calibration of the rig `truth`."""
    objects, pixels = _board_views(truth, sizes, rng)
    obj = [o.astype(np.float32) for o in objects]
    size = (truth.left.width, truth.left.height)
    flags = (cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
             | cv2.CALIB_USE_INTRINSIC_GUESS)  # fmt: skip
    Ks = []
    for cam, pts in zip((truth.left, truth.right), pixels, strict=True):
        guess = np.array([[cam.K[0, 0], 0, (cam.width - 1) / 2], [0, cam.K[1, 1],
                          (cam.height - 1) / 2], [0, 0, 1]], float)  # fmt: skip
        _rms, K, _d, _r, _t = cv2.calibrateCamera(
            obj, [p.astype(np.float32) for p in pts], size, guess, np.zeros(5), flags=flags
        )
        Ks.append(K)
    rms, _k1, _d1, _k2, _d2, R, T, _E, _F = cv2.stereoCalibrate(
        obj, *[[p.astype(np.float32) for p in pts] for pts in pixels], Ks[0], np.zeros(5),
        Ks[1], np.zeros(5), size, flags=cv2.CALIB_FIX_INTRINSIC,
    )  # fmt: skip
    r_lr = truth.right.R @ truth.left.R.T
    t_lr = truth.right.t - r_lr @ truth.left.t
    w = cv2.Rodrigues(R @ r_lr.T)[0].ravel()
    intrinsics = np.array([[K[0, 0] - c.K[0, 0], K[1, 1] - c.K[1, 1], K[0, 2] - c.K[0, 2],
                            K[1, 2] - c.K[1, 2]] for K, c in zip(Ks, (truth.left, truth.right),
                                                                 strict=True)])  # fmt: skip
    return intrinsics, w, T.ravel() - t_lr, float(rms)


def draw_calibration_error(cameras, seed: int) -> CalibrationError:
    """The run's calibration errors on the rig of config.CamerasSection `cameras` (its
    `calibration_error` the sizes), from np.random.default_rng([seed, CALIBRATION_STREAM])
    alone: the hand-eye error first, then the simulated checkerboard calibration."""
    rng = np.random.default_rng([int(seed), CALIBRATION_STREAM])
    sizes = cameras.calibration_error
    r, t = hand_eye_error(sizes, rng)
    intrinsics, w, dT, rms = _stereo_calibration(rig_calibration(cameras), sizes, rng)
    return CalibrationError(intrinsics, w, dT, r, t, rms)


def run_calibration_error(platform, seed: int) -> CalibrationError | None:
    """The calibration errors of a run of `seed` on `platform` (config.PlatformConfig); None
    when the platform does not model them (the calibration is exact)."""
    if not platform.imperfect("calibration"):
        return None
    return draw_calibration_error(platform.cameras, seed)
