"""TrialLog: the messages of one trial, buffered until the run's writer writes them together.

Each message is stamped with `t`, simulated seconds since the trial's start; the writer
(RunLog.write_trial) shifts them onto the run clock. Each also keeps the wall clock (UNIX ns)
at which it was recorded: its MCAP ``publish_time``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspexp.log.encoding import _transforms, _xyzw, foxglove_pose
from graspexp.log.schema import (
    FT_TOPIC,
    GRIPPER_TOPIC,
    IMAGE_TOPIC_FMT,
    JOINTS_TOPIC,
    PLAN_TOPIC,
    POSE_TOPIC_PREFIX,
    STATE_TOPIC,
    TEXT_TOPIC,
    TF_TOPIC,
    TOPIC_SCHEMAS,
    schema_for_topic,
)
from graspexp.se3 import Pose


@dataclass
class TrialLog:
    """The messages of one trial, buffered until `RunLog.write_trial` writes them together.

    Every method takes `t`: simulated seconds since the trial's start (>= 0). Poses are
    graspexp Poses (quaternion (w, x, y, z)). Picklable: a worker process can fill one and
    send it to the process that owns the RunLog.
    """

    trial: int
    started_wall: float = field(default_factory=time.perf_counter)
    messages: list[tuple[str, float, int, dict]] = field(default_factory=list)
    """(topic, t (s, trial-local simulated time), publish wall time (UNIX ns), payload)."""

    def add(self, topic: str, t: float, payload: Mapping[str, Any]) -> None:
        """Buffer one message on a graspexp topic (see graspexp.log for the topics)."""
        if topic not in TOPIC_SCHEMAS and schema_for_topic(topic) is None:
            raise ValueError(f"unknown log topic {topic!r}")
        self._add(topic, t, dict(payload))

    def _add(self, topic: str, t: float, payload: dict) -> None:
        """`add` of a known topic's payload that the caller made for it (kept, not copied)."""
        t = float(t)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"log time t={t} must be a finite number of seconds >= 0")
        self.messages.append((topic, t, time.time_ns(), payload))

    @property
    def duration(self) -> float:
        """The latest message time (s of simulated time), 0 when empty."""
        return max((m[1] for m in self.messages), default=0.0)

    def state(self, t: float, state: str, event: str, next_state: str) -> None:
        """An FSM transition."""
        payload = {"trial": self.trial, "state": state, "event": event, "next_state": next_state}
        self._add(STATE_TOPIC, t, {**payload, "t": float(t)})

    def on_transition(self, state: str, event: str, next_state: str, t: float) -> None:
        """Callback for `StateMachine.run(on_transition=...)`; pass the trial's simulated clock
        as the run's `clock`."""
        self.state(t, state, event, next_state)

    def joints(
        self,
        t: float,
        positions: Sequence[float] | np.ndarray,
        names: Sequence[str] | None = None,
        velocities: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        """Arm joint positions (rad, (n,)), optionally names and velocities (rad/s)."""
        payload: dict[str, Any] = {"trial": self.trial, "positions": np.asarray(positions)}
        if names is not None:
            payload["names"] = list(names)
        if velocities is not None:
            payload["velocities"] = np.asarray(velocities)
        self._add(JOINTS_TOPIC, t, payload)

    def ft(
        self,
        t: float,
        force: Sequence[float] | np.ndarray,
        torque: Sequence[float] | np.ndarray,
        *,
        residual_force: Sequence[float] | np.ndarray | None = None,
        residual_torque: Sequence[float] | np.ndarray | None = None,
        collision: bool | None = None,
        frame_id: str = "ft_site",
    ) -> None:
        """A force (N, (3,)) / torque (N m, (3,)) reading in the sensor frame."""
        payload: dict[str, Any] = {
            "trial": self.trial,
            "frame_id": frame_id,
            "force": np.asarray(force, dtype=float).reshape(3),
            "torque": np.asarray(torque, dtype=float).reshape(3),
        }
        if residual_force is not None:
            payload["residual_force"] = np.asarray(residual_force, dtype=float).reshape(3)
        if residual_torque is not None:
            payload["residual_torque"] = np.asarray(residual_torque, dtype=float).reshape(3)
        if collision is not None:
            payload["collision"] = bool(collision)
        self._add(FT_TOPIC, t, payload)

    def gripper(self, t: float, gap: float, command: float | None = None) -> None:
        """The gap between the finger pads (m), optionally the commanded gap (m)."""
        self._add(GRIPPER_TOPIC, t, {"trial": self.trial, "gap": float(gap), "command": command})

    def plan(self, t: float, status: str, **fields: Any) -> None:
        """The planner's result: `status` plus free fields (path (n, 6) rad, planning_s, ...)."""
        self._add(PLAN_TOPIC, t, {"trial": self.trial, "status": status, **fields})

    def frames(self, t: float, poses: Mapping[str, Pose], parent: str = "world") -> None:
        """Frame transforms child_to_parent for each `child: pose` (robot links, `object`,
        `object_estimated`, `grasp`), as one foxglove.FrameTransforms message."""
        transforms = []
        for child, pose in poses.items():
            fp = foxglove_pose(pose)
            transforms.append(
                {
                    "parent_frame_id": parent,
                    "child_frame_id": child,
                    "translation": fp["position"],
                    "rotation": fp["orientation"],
                }
            )
        self._add(TF_TOPIC, t, {"transforms": transforms})

    def frame_arrays(
        self,
        t: float,
        children: Sequence[str],
        positions: np.ndarray,
        quaternions: np.ndarray,
        parent: str = "world",
    ) -> None:
        """`frames` of many children at once: positions (n, 3) m and quaternions (n, 4)
        (w, x, y, z) of child_to_parent (the fast path for the robot's links)."""
        pos = np.asarray(positions, dtype=float).reshape(-1, 3)
        quat = np.asarray(quaternions, dtype=float).reshape(-1, 4)
        if not (len(pos) == len(quat) == len(children)):
            raise ValueError("frame_arrays: children, positions and quaternions differ in length")
        self._add(TF_TOPIC, t, _transforms(children, pos.tolist(), _xyzw(quat).tolist(), parent))

    def samples(
        self,
        t: np.ndarray,
        q: np.ndarray,
        ft: np.ndarray,
        residual: np.ndarray,
        gap: np.ndarray,
        children: Sequence[str],
        positions: np.ndarray,
        quaternions: np.ndarray,
        parent: str = "world",
    ) -> None:
        """A motion's k samples in one call: for each sample i, in this order, the messages of

            joints(t[i], q[i])
            ft(t[i], ft[i, :3], ft[i, 3:], residual_force=residual[i, :3],
               residual_torque=residual[i, 3:])
            gripper(t[i], gap[i])
            frame_arrays(t[i], children, positions[i], quaternions[i], parent)

        with the same payloads (as decoded JSON) and one wall time for all, several times
        faster. t (k,) s since the trial's start; q (k, n_joints) rad; ft (k, 6): force (N) then
        torque (N m) in the sensor frame; residual (k, 6) likewise; gap (k,) m; children: the
        n frame names; positions (k, n, 3) m and quaternions (k, n, 4) (w, x, y, z) of each
        child_to_parent. ValueError for a bad shape or time (nothing is added then).
        """
        t = np.asarray(t, dtype=float)
        q, gap = np.asarray(q), np.asarray(gap, dtype=float)
        ft, residual = np.asarray(ft, dtype=float), np.asarray(residual, dtype=float)
        pos = np.asarray(positions, dtype=float)
        quat = np.asarray(quaternions, dtype=float)
        _check_sample_shapes(t, q, ft, residual, gap, children, pos, quat)
        times = t.tolist()
        bad = [x for x in times if not (math.isfinite(x) and x >= 0.0)]
        if bad:
            raise ValueError(f"log time t={bad[0]} must be a finite number of seconds >= 0")
        # joints() logs q as given: rows of float64 as floats, other dtypes as arrays
        joints = q.tolist() if q.dtype == np.float64 else list(q)
        force, torque = ft[:, :3].tolist(), ft[:, 3:].tolist()
        res_force, res_torque = residual[:, :3].tolist(), residual[:, 3:].tolist()
        gaps, pos_l = gap.tolist(), pos.tolist()
        rot = _xyzw(quat).tolist()
        wall = time.time_ns()
        trial = self.trial
        append = self.messages.append
        for i, ti in enumerate(times):
            append((JOINTS_TOPIC, ti, wall, {"trial": trial, "positions": joints[i]}))
            append(
                (
                    FT_TOPIC,
                    ti,
                    wall,
                    {
                        "trial": trial,
                        "frame_id": "ft_site",
                        "force": force[i],
                        "torque": torque[i],
                        "residual_force": res_force[i],
                        "residual_torque": res_torque[i],
                    },
                )
            )
            append((GRIPPER_TOPIC, ti, wall, {"trial": trial, "gap": gaps[i], "command": None}))
            append((TF_TOPIC, ti, wall, _transforms(children, pos_l[i], rot[i], parent)))

    def pose(self, t: float, name: str, pose: Pose, frame_id: str = "world") -> None:
        """A named pose (e.g. object_true, object_estimated, grasp) as foxglove.PoseInFrame on
        /graspexp/pose/NAME."""
        if not name or "/" in name:
            raise ValueError(f"pose name {name!r} must be a non-empty word")
        self._add(POSE_TOPIC_PREFIX + name, t, {"frame_id": frame_id, "pose": foxglove_pose(pose)})

    def image(self, t: float, camera: str, image: np.ndarray | bytes, fmt: str = "png") -> None:
        """A camera image as foxglove.CompressedImage on /camera/CAMERA/image.

        image: (h, w, 3) uint8 RGB, (h, w) uint8 or uint16 grey, encoded as PNG; or bytes
        already encoded in `fmt` ("png" or "jpeg").
        """
        if not camera or "/" in camera:
            raise ValueError(f"camera name {camera!r} must be a non-empty word")
        if isinstance(image, (bytes, bytearray)):
            data = bytes(image)
        else:
            import cv2  # heavy; only a trial that logs raw images needs it

            arr = np.asarray(image)
            if arr.ndim == 3 and arr.shape[2] == 3 and arr.dtype == np.uint8:
                arr = arr[..., ::-1]  # RGB -> OpenCV's BGR
            elif not (arr.ndim == 2 and arr.dtype in (np.uint8, np.uint16)):
                raise ValueError(
                    f"image of shape {arr.shape} and {arr.dtype}: expected (h, w, 3)"
                    " uint8 or (h, w) uint8/uint16"
                )
            ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr))
            if not ok:
                raise ValueError("PNG encoding failed")
            data, fmt = buf.tobytes(), "png"
        self._add(
            IMAGE_TOPIC_FMT.format(camera), t, {"frame_id": camera, "data": data, "format": fmt}
        )

    def text(self, t: float, message: str, level: int = 2, name: str = "graspexp") -> None:
        """A free text line (foxglove.Log; level 1 debug, 2 info, 3 warning, 4 error)."""
        self._add(TEXT_TOPIC, t, {"level": int(level), "message": str(message), "name": name})


def _check_sample_shapes(
    t: np.ndarray,
    q: np.ndarray,
    ft: np.ndarray,
    residual: np.ndarray,
    gap: np.ndarray,
    children: Sequence[str],
    pos: np.ndarray,
    quat: np.ndarray,
) -> None:
    """ValueError unless the arrays of `TrialLog.samples` hold the same k samples of the n
    `children`: t (k,), q (k, n_joints), ft and residual (k, 6), gap (k,), pos (k, n, 3) and
    quat (k, n, 4)."""
    k, n = len(t), len(children)
    if not (
        t.shape == (k,)
        and q.ndim == 2
        and len(q) == k
        and ft.shape == residual.shape == (k, 6)
        and gap.shape == (k,)
        and pos.shape == (k, n, 3)
        and quat.shape == (k, n, 4)
    ):
        raise ValueError(
            f"samples: expected t (k,), q (k, n_joints), ft and residual (k, 6), gap (k,), "
            f"positions (k, {n}, 3), quaternions (k, {n}, 4); got t {t.shape}, q {q.shape}, "
            f"ft {ft.shape}, residual {residual.shape}, gap {gap.shape}, positions "
            f"{pos.shape}, quaternions {quat.shape}"
        )
