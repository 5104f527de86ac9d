"""One MCAP file per run: channels, schemas, a crash-safe writer and a tolerant reader.

Layout of a log (`runs/OBJECT/trials.mcap`)
-------------------------------------------
* MCAP profile ``graspexp``; every channel is JSON-encoded (``message_encoding = "json"``) with a
  JSON schema (``schema encoding = "jsonschema"``).
* Metadata record ``graspexp.run``: the run header (object, mode, seed, workers, config,
  graspexp_version, created, format); each value is stored as JSON text. Each resume adds a
  ``graspexp.resume`` metadata record with the resuming session's header.
* Channels (topic: schema):

  ``/graspexp/trial``: ``graspexp.Trial``, one record per finished trial (see TRIAL_SCHEMA)
  ``/graspexp/state``: ``graspexp.State``, each FSM transition
  ``/graspexp/joints``: ``graspexp.JointState``, arm joint positions (rad) along the motion
  ``/graspexp/ft``: ``graspexp.Wrench``, force (N) / torque (N m) at the F/T sensor
  ``/graspexp/gripper``: ``graspexp.Gripper``, finger gap (m)
  ``/graspexp/plan``: ``graspexp.Plan``, the planner's result
  ``/tf``: ``foxglove.FrameTransforms``, robot links, object (true, estimated), grasp
  ``/graspexp/pose/NAME``: ``foxglove.PoseInFrame``, e.g. object_true, object_estimated, grasp
  ``/camera/NAME/image``: ``foxglove.CompressedImage`` (PNG)
  ``/graspexp/log``: ``foxglove.Log``, free text

  Foxglove messages carry quaternions as {x, y, z, w}; graspexp's own records and everything
  in Python use (w, x, y, z): the conversion happens here and in replay.py only.

Time
----
``log_time`` is a *run clock of simulated time* in nanoseconds: each trial's messages are
stamped with simulated seconds since the trial's start (``TrialLog`` methods take ``t``), and the
writer shifts them by the run clock at the trial's start. The clock then advances by the trial's
simulated duration plus TRIAL_GAP_NS, so trials follow each other on one timeline in the order
they were written (with workers: the order they finished). ``publish_time`` is the wall clock
(UNIX ns) at which the message was recorded. The trial record also holds ``t_start_s`` (run
clock at its start, s), ``sim_s`` (its simulated duration, s) and ``wall_s``.

Crash safety
------------
A trial's messages are buffered in a ``TrialLog`` (picklable, so worker processes can build
them) and written by ``RunLog.write_trial`` in one go, ending with its ``/graspexp/trial``
record; the writer then closes the MCAP chunk and flushes it to the OS (and fsyncs every few
seconds, against power loss). A run killed at any moment therefore leaves a file whose every
complete chunk holds whole trials, except possibly the last trial's messages without its
record; the tolerant reader stops at the first damaged byte and only records count as trials,
so at most the trial in flight is lost.

Resume: ``RunLog(path, header, resume=True)`` reads the old file (tolerantly), writes its
metadata and every message up to the last complete trial record into ``PATH.tmp``, fsyncs,
atomically renames it over PATH and keeps appending to it. A kill during the rewrite leaves the
old file untouched. Trial indices already logged are refused, so no trial is counted twice.
"""

from __future__ import annotations

import base64
import json
import math
import operator
import os
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from graspexp.errors import LogError
from graspexp.fsm import OUTCOMES
from graspexp.se3 import Pose

FORMAT = "graspexp.log/1"
PROFILE = "graspexp"
MAGIC = b"\x89MCAP0\r\n"
MODES = ("initial", "empirical", "best_achievable")
TRIAL_GAP_NS = 1_000_000
"""Gap between consecutive trials on the run clock (1 ms of simulated time)."""

TRIAL_TOPIC = "/graspexp/trial"
STATE_TOPIC = "/graspexp/state"
JOINTS_TOPIC = "/graspexp/joints"
FT_TOPIC = "/graspexp/ft"
GRIPPER_TOPIC = "/graspexp/gripper"
PLAN_TOPIC = "/graspexp/plan"
TF_TOPIC = "/tf"
TEXT_TOPIC = "/graspexp/log"
POSE_TOPIC_PREFIX = "/graspexp/pose/"
IMAGE_TOPIC_FMT = "/camera/{}/image"

RUN_METADATA = "graspexp.run"
RESUME_METADATA = "graspexp.resume"
POSE_FIELDS = (
    "grasp_in_object",
    "grasp_in_world",
    "object_to_world_true",
    "object_to_world_estimated",
)

# ------------------------------------------------------------------------------------ schemas


def _num(desc: str = "") -> dict:
    return {"type": "number", "description": desc} if desc else {"type": "number"}


def _vec(n: int, desc: str) -> dict:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": n,
        "maxItems": n,
        "description": desc,
    }


_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_VECTOR3 = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {"x": _num(), "y": _num(), "z": _num()},
}
_QUATERNION = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {"x": _num(), "y": _num(), "z": _num(), "w": _num()},
}
_FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
}
_GX_POSE = {
    "type": ["object", "null"],
    "description": "position (m) and unit quaternion (w, x, y, z)",
    "properties": {
        "position": _vec(3, "x, y, z (m)"),
        "quaternion": _vec(4, "w, x, y, z"),
    },
    "required": ["position", "quaternion"],
}


def _object_schema(title: str, desc: str, props: dict, required: Sequence[str]) -> dict:
    return {
        "title": title,
        "description": desc,
        "type": "object",
        "properties": props,
        "required": list(required),
    }


TRIAL_SCHEMA = _object_schema(
    "graspexp.Trial",
    "One grasp trial: its outcome class (paper, section 5.1), reason, grasp and poses. Poses are "
    "{position: [x, y, z] (m), quaternion: [w, x, y, z]} or null; extra fields are free.",
    {
        "trial": {"type": "integer", "minimum": 0, "description": "index in the run"},
        "seed": {"type": ["integer", "array"], "description": "seed of the trial's rng"},
        "mode": {"enum": list(MODES)},
        "outcome": {"enum": list(OUTCOMES)},
        "reason": {"type": "string"},
        "grasp_in_object": _GX_POSE,
        "grasp_in_world": _GX_POSE,
        "object_to_world_true": {
            **_GX_POSE,
            "description": "the object's true pose (the supervisor's) when the trial took its "
            "stereo pair, or at its start when it kept a standing estimate",
        },
        "object_to_world_estimated": {
            **_GX_POSE,
            "description": "the pose estimate the trial's grasp was aligned with",
        },
        "density_value": {"type": ["number", "null"]},
        "wall_s": {"type": "number", "minimum": 0, "description": "wall-clock duration (s)"},
        "sim_s": {"type": "number", "minimum": 0, "description": "simulated duration (s)"},
        "t_start_s": {"type": "number", "description": "run clock at the trial's start (s)"},
        "path": {"type": "array", "items": {"type": "string"}, "description": "FSM states"},
        "restart": {"type": ["string", "null"], "description": "next trial's first state"},
    },
    ["trial", "seed", "mode", "outcome", "reason", *POSE_FIELDS, "density_value", "wall_s"],
)

SCHEMAS: dict[str, dict] = {
    "graspexp.Trial": TRIAL_SCHEMA,
    "graspexp.State": _object_schema(
        "graspexp.State",
        "An FSM transition: `state`'s handler returned `event`, leading to `next_state`.",
        {
            "trial": {"type": "integer"},
            "state": {"type": "string"},
            "event": {"type": "string"},
            "next_state": {"type": "string"},
            "t": _num("simulated seconds since the trial's start"),
        },
        ["trial", "state", "event", "next_state"],
    ),
    "graspexp.JointState": _object_schema(
        "graspexp.JointState",
        "Arm joint positions (rad), optionally velocities (rad/s), with their joint names.",
        {
            "trial": {"type": "integer"},
            "names": {"type": "array", "items": {"type": "string"}},
            "positions": {"type": "array", "items": {"type": "number"}},
            "velocities": {"type": "array", "items": {"type": "number"}},
        },
        ["trial", "positions"],
    ),
    "graspexp.Wrench": _object_schema(
        "graspexp.Wrench",
        "Force-torque reading in the sensor frame: force (N), torque (N m), optionally the "
        "residual against the expected wrench and the collision flag.",
        {
            "trial": {"type": "integer"},
            "frame_id": {"type": "string"},
            "force": _vec(3, "N"),
            "torque": _vec(3, "N m"),
            "residual_force": _vec(3, "N"),
            "residual_torque": _vec(3, "N m"),
            "collision": {"type": ["boolean", "null"]},
        },
        ["trial", "force", "torque"],
    ),
    "graspexp.Gripper": _object_schema(
        "graspexp.Gripper",
        "Gripper state: gap between the finger pads (m); optionally the commanded gap (m).",
        {
            "trial": {"type": "integer"},
            "gap": _num("m"),
            "command": {"type": ["number", "null"]},
        },
        ["trial", "gap"],
    ),
    "graspexp.Plan": _object_schema(
        "graspexp.Plan",
        "The planner's result: status (ok, collision_floor, collision_object, no_path, no_ik), "
        "optionally the joint path (rad, (n, 6)) and timings; extra fields are free.",
        {
            "trial": {"type": "integer"},
            "status": {"type": "string"},
            "path": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
            "planning_s": {"type": ["number", "null"]},
        },
        ["trial", "status"],
    ),
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms",
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": {"transforms": {"type": "array", "items": _FRAME_TRANSFORM}},
    },
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "pose": {
                "title": "foxglove.Pose",
                "type": "object",
                "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
            },
        },
    },
    "foxglove.CompressedImage": {
        "title": "foxglove.CompressedImage",
        "description": "A compressed image",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"},
        },
    },
    "foxglove.Log": {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
        },
    },
}

TOPIC_SCHEMAS = {
    TRIAL_TOPIC: "graspexp.Trial",
    STATE_TOPIC: "graspexp.State",
    JOINTS_TOPIC: "graspexp.JointState",
    FT_TOPIC: "graspexp.Wrench",
    GRIPPER_TOPIC: "graspexp.Gripper",
    PLAN_TOPIC: "graspexp.Plan",
    TF_TOPIC: "foxglove.FrameTransforms",
    TEXT_TOPIC: "foxglove.Log",
}


def schema_for_topic(topic: str) -> str | None:
    """The schema name graspexp uses on `topic`, or None for a topic it does not know."""
    if topic in TOPIC_SCHEMAS:
        return TOPIC_SCHEMAS[topic]
    if topic.startswith(POSE_TOPIC_PREFIX):
        return "foxglove.PoseInFrame"
    if topic.startswith("/camera/") and topic.endswith("/image"):
        return "foxglove.CompressedImage"
    return None


# ------------------------------------------------------------------------ JSON conversions


def to_json_value(value: Any) -> Any:
    """Plain JSON data from numpy arrays and scalars, Poses, bytes (base64) and containers.

    Non-finite floats become null (JSON has no NaN).
    """
    tp = type(value)  # the exact built-in types first (the common case), as the general path
    if tp is float:  # below would convert them
        return value if math.isfinite(value) else None
    if tp is str or tp is int or value is None:
        return value
    if tp is dict:
        return {str(k): to_json_value(v) for k, v in value.items()}
    if tp is list:
        return [to_json_value(v) for v in value]
    if isinstance(value, Pose):
        return value.to_dict()
    if isinstance(value, Mapping):
        return {str(k): to_json_value(v) for k, v in value.items()}
    if isinstance(value, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, np.ndarray):
        return to_json_value(value.tolist())
    if isinstance(value, (list, tuple)):
        return [to_json_value(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    if hasattr(value, "_asdict"):
        return to_json_value(value._asdict())
    raise TypeError(f"cannot log a value of type {type(value).__name__}")


def _json_default(value: Any) -> Any:
    """What orjson cannot encode itself, as to_json_value would give it."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Pose) or isinstance(value, Mapping) or hasattr(value, "_asdict"):
        return to_json_value(value)
    if isinstance(value, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(value)).decode("ascii")
    raise TypeError(f"cannot log a value of type {type(value).__name__}")


_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def _dumps(value: Any) -> bytes:
    """Compact JSON, as json.dumps(to_json_value(value)) but several times faster (orjson
    encodes numpy arrays itself; non-finite floats become null either way)."""
    return orjson.dumps(value, default=_json_default, option=_ORJSON_OPTIONS)


def foxglove_time(ns: int) -> dict:
    """{sec, nsec} of a time in nanoseconds."""
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def foxglove_pose(pose: Pose) -> dict:
    """foxglove.Pose of a graspexp Pose: (w, x, y, z) becomes {x, y, z, w}."""
    px, py, pz = np.asarray(pose.position, dtype=float).reshape(3).tolist()
    w, x, y, z = np.asarray(pose.quaternion, dtype=float).reshape(4).tolist()
    return {
        "position": {"x": px, "y": py, "z": pz},
        "orientation": {"x": x, "y": y, "z": z, "w": w},
    }


def pose_from_foxglove(d: Mapping) -> Pose:
    """graspexp Pose of foxglove's {position{x,y,z}, orientation{x,y,z,w}}; missing keys are 0
    (foxglove's defaults), an all-zero quaternion is the identity."""
    pos = d.get("position") or d.get("translation") or {}
    rot = d.get("orientation") or d.get("rotation") or {}
    q = np.array([rot.get("w", 0.0), rot.get("x", 0.0), rot.get("y", 0.0), rot.get("z", 0.0)])
    if not np.any(q):
        q = np.array([1.0, 0.0, 0.0, 0.0])
    return Pose.from_arrays([pos.get("x", 0.0), pos.get("y", 0.0), pos.get("z", 0.0)], q)


def _pose_field(name: str, value: Any) -> dict | None:
    if value is None:
        return None
    if isinstance(value, Pose):  # as Pose.to_dict() reads it
        p = np.asarray(value.position, dtype=float).reshape(3)
        q = np.asarray(value.quaternion, dtype=float).reshape(4)
    elif isinstance(value, Mapping) and set(value) == {"position", "quaternion"}:
        p = np.asarray(value["position"], dtype=float)
        q = np.asarray(value["quaternion"], dtype=float)
    else:
        raise ValueError(f"trial record {name}: expected a Pose or {{position, quaternion}}")
    if p.shape != (3,) or q.shape != (4,):
        raise ValueError(f"trial record {name}: position (3,) and quaternion (4,) must be finite")
    position, quaternion = p.tolist(), q.tolist()
    if not all(map(math.isfinite, position + quaternion)):
        raise ValueError(f"trial record {name}: position (3,) and quaternion (4,) must be finite")
    if abs(math.sqrt(q.dot(q)) - 1.0) > 1e-6:  # np.linalg.norm's arithmetic for a vector
        raise ValueError(f"trial record {name}: quaternion (w, x, y, z) is not unit")
    return {"position": position, "quaternion": quaternion}


def normalize_trial_record(record: Mapping[str, Any]) -> dict:
    """The trial record as stored: checked against TRIAL_SCHEMA's required fields, poses as
    {position, quaternion (w, x, y, z)}; ValueError naming the bad field."""
    missing = [k for k in TRIAL_SCHEMA["required"] if k not in record]
    if missing:
        raise ValueError(f"trial record misses {', '.join(missing)}")
    # the poses are converted (and checked) by _pose_field below, in their places in the record
    out = {str(k): None if k in POSE_FIELDS else to_json_value(v) for k, v in record.items()}
    trial = record["trial"]
    if isinstance(trial, bool) or not isinstance(trial, (int, np.integer)) or trial < 0:
        raise ValueError(f"trial record: trial must be an index >= 0, got {trial!r}")
    seed = out["seed"]
    if not (
        (isinstance(seed, int) and not isinstance(seed, bool))
        or (isinstance(seed, list) and all(isinstance(s, int) for s in seed))
    ):
        raise ValueError(f"trial record: seed must be an int or a list of ints, got {seed!r}")
    if out["mode"] not in MODES:
        raise ValueError(f"trial record: mode {out['mode']!r} is not one of {MODES}")
    if out["outcome"] not in OUTCOMES:
        raise ValueError(f"trial record: outcome {out['outcome']!r} is not one of {OUTCOMES}")
    if not isinstance(out["reason"], str) or not out["reason"]:
        raise ValueError("trial record: reason must be a non-empty string")
    for name in POSE_FIELDS:
        out[name] = _pose_field(name, record[name])
    dv = out["density_value"]
    if dv is not None and not isinstance(dv, (int, float)):
        raise ValueError(f"trial record: density_value must be a number or null, got {dv!r}")
    wall = out["wall_s"]
    if not isinstance(wall, (int, float)) or isinstance(wall, bool) or wall < 0:
        raise ValueError(f"trial record: wall_s must be a duration >= 0, got {wall!r}")
    return out


# ------------------------------------------------------------------------------ TrialLog


def _xyzw(quaternions: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) (w, x, y, z) in foxglove's order (x, y, z, w)."""
    return np.ascontiguousarray(quaternions[..., [1, 2, 3, 0]])


def _transforms(children, positions: list, rotations: list, parent: str) -> dict:
    """A foxglove.FrameTransforms payload (without timestamps) of child_to_parent frames:
    positions [[x, y, z], ...] (m) and rotations [[x, y, z, w], ...], one per child."""
    return {
        "transforms": [
            {
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": {"x": p[0], "y": p[1], "z": p[2]},
                "rotation": {"x": r[0], "y": r[1], "z": r[2], "w": r[3]},
            }
            for child, p, r in zip(children, positions, rotations, strict=True)
        ]
    }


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
        """Buffer one message on a graspexp topic (see the module docstring)."""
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
            import cv2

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


# ------------------------------------------------------------------------------ reading


@dataclass(frozen=True)
class LogMessage:
    """One message read back: topic, schema name, log_time (run clock, simulated ns),
    publish_time (wall clock, UNIX ns), data (decoded JSON, or bytes for other encodings)."""

    topic: str
    schema: str
    log_time: int
    publish_time: int
    data: Any


@dataclass
class LogScan:
    """What a tolerant read of a log found.

    header: the run header (None if the file ends before it); resumes: headers of later
    sessions; trials: the complete trial records, sorted by index, each index once;
    messages: messages read; finished: the file was closed cleanly (has its footer);
    damage: why reading stopped early (None for a cleanly closed file);
    last_trial_message: position (counting messages in file order) of the last complete trial
    record, -1 if none; what follows it belongs to the trial in flight when the run stopped.
    """

    path: Path
    header: dict | None
    resumes: list[dict]
    trials: list[dict]
    messages: int
    finished: bool
    damage: str | None
    last_trial_message: int = -1


class _Reader:
    """Streams a log's records, stopping at the first damaged byte (recorded in .damage)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise LogError(f"{self.path}: log file not found")
        with self.path.open("rb") as f:
            head = f.read(len(MAGIC))
        if head != MAGIC[: len(head)]:
            raise LogError(f"{self.path}: not an MCAP file")
        self.size = self.path.stat().st_size
        self.damage: str | None = None
        self.finished = False
        self.profile: str | None = None
        self.metadata: list[tuple[str, dict]] = []

    def records(self) -> Iterator[tuple[str, Any, Any]]:
        """('meta', name, dict) and ('msg', channel, (schema, message)) tuples, in file order."""
        from mcap import records as r
        from mcap.exceptions import EndOfFile
        from mcap.stream_reader import StreamReader

        if self.size < len(MAGIC):
            self.damage = "file ends inside the MCAP magic"
            return
        schemas: dict[int, r.Schema] = {}
        channels: dict[int, r.Channel] = {}
        with self.path.open("rb") as f:
            reader = StreamReader(f, validate_crcs=True, record_size_limit=max(self.size, 1024))
            it = reader.records
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    return
                except Exception as exc:  # any decoding failure is damage: stop, keep what we have
                    if isinstance(exc, EndOfFile):
                        self.damage = (
                            None if self.finished else "ends before its footer (killed or cut)"
                        )
                    else:
                        self.damage = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
                    return
                if isinstance(rec, r.Header):
                    self.profile = rec.profile
                    if rec.profile != PROFILE:
                        raise LogError(
                            f"{self.path}: not a graspexp log (MCAP profile {rec.profile!r})"
                        )
                elif self.profile is None:
                    raise LogError(f"{self.path}: MCAP file without a header record")
                elif isinstance(rec, r.Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, r.Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, r.Metadata):
                    yield ("meta", rec.name, dict(rec.metadata))
                elif isinstance(rec, r.Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        self.damage = f"message on unknown channel {rec.channel_id}"
                        return
                    sc = schemas.get(ch.schema_id)
                    yield ("msg", ch, (sc, rec))
                elif isinstance(rec, r.DataEnd):
                    self.finished = True
                elif isinstance(rec, r.Footer):
                    self.finished = True


def _decode(ch: Any, rec: Any) -> Any:
    if ch.message_encoding == "json":
        try:
            return orjson.loads(rec.data)
        except orjson.JSONDecodeError:  # JSON that orjson refuses (NaN literals of other
            return json.loads(rec.data)  # writers); json.loads raises ValueError if bad
    return bytes(rec.data)


def _decode_header(values: Mapping[str, str]) -> dict:
    out = {}
    for k, v in values.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[LogMessage]:
    """Every readable message of a log, in file order, optionally only on `topics`; stops
    cleanly at the first damaged byte. LogError for a missing, non-MCAP or foreign file."""
    wanted = None if topics is None else set(topics)
    reader = _Reader(path)
    for kind, a, b in reader.records():
        if kind != "msg" or (wanted is not None and a.topic not in wanted):
            continue
        sc, rec = b
        try:
            data = _decode(a, rec)
        except ValueError:
            return
        yield LogMessage(a.topic, sc.name if sc else "", rec.log_time, rec.publish_time, data)


@dataclass
class TrialSlice:
    """What `read_trial_slice` reads of a complete log: its run header, the trial records
    before the slice's messages (file order), and those messages (file order)."""

    header: dict
    before: list[dict]
    messages: list[LogMessage]


def read_trial_slice(path: str | Path, start: int | None, stop: int | None) -> TrialSlice | None:
    """The messages of the trials with index in [start, stop) (None: open) of a complete log,
    read through the MCAP summary's indexes: the trial records, then only the chunks of the
    time window from the end of the record before the first trial in the slice to the last
    one's record (each trial's messages precede its record on the run clock; a window holds
    whole trials). None when the log has no usable summary (a killed or damaged file), or
    anything fails: `read_messages` then reads it whole, tolerantly."""
    from mcap.reader import SeekingReader

    def inside(k: Any) -> bool:
        return isinstance(k, int) and (start is None or k >= start) and (stop is None or k < stop)

    try:
        with Path(path).open("rb") as f:
            reader = SeekingReader(f, validate_crcs=True)
            if reader.get_header().profile != PROFILE:
                return None
            summary = reader.get_summary()
            if summary is None or not summary.chunk_indexes:
                return None
            header = next(
                (_decode_header(m.metadata) for m in reader.iter_metadata()
                 if m.name == RUN_METADATA),
                None,
            )  # fmt: skip
            if header is None:
                return None
            records = [
                (m.log_time, _decode(ch, m))
                for _sc, ch, m in reader.iter_messages(topics=[TRIAL_TOPIC], log_time_order=False)
            ]
            hits = [i for i, (_t, r) in enumerate(records) if inside(r.get("trial"))]
            if not hits:
                return TrialSlice(header, [r for _t, r in records], [])
            lo = records[hits[0] - 1][0] + 1 if hits[0] > 0 else 0
            hi = records[hits[-1]][0]
            messages = [
                LogMessage(ch.topic, sc.name if sc else "", m.log_time, m.publish_time,
                           _decode(ch, m))
                for sc, ch, m in reader.iter_messages(
                    starting_at=lo, ending_at=hi, log_time_order=False
                )
            ]  # fmt: skip
            return TrialSlice(header, [r for t, r in records if t < lo], messages)
    except Exception:  # whatever the indexed reading trips on, the whole, tolerant read copes
        return None


def scan(path: str | Path) -> LogScan:
    """Read a whole log tolerantly: header, complete trial records, damage."""
    reader = _Reader(path)
    header = None
    resumes: list[dict] = []
    trials: dict[int, dict] = {}
    n = 0
    last = -1
    for kind, a, b in reader.records():
        if kind == "meta":
            if a == RUN_METADATA and header is None:
                header = _decode_header(b)
            elif a == RESUME_METADATA:
                resumes.append(_decode_header(b))
            continue
        n += 1
        if a.topic == TRIAL_TOPIC:
            try:
                rec = _decode(a, b[1])
                idx = rec["trial"]
            except (ValueError, KeyError, TypeError):
                idx = None
            if not isinstance(idx, int) or isinstance(idx, bool):
                reader.damage = "undecodable trial record"
                break
            trials.setdefault(idx, rec)
            last = n - 1
    return LogScan(
        path=reader.path,
        header=header,
        resumes=resumes,
        trials=[trials[k] for k in sorted(trials)],
        messages=n,
        finished=reader.finished,
        damage=reader.damage,
        last_trial_message=last,
    )


def read_trials(path: str | Path) -> list[dict]:
    """The complete trial records of a log (possibly damaged), sorted by trial index, each index
    once. LogError for a missing, non-MCAP or foreign file."""
    return scan(path).trials


def read_header(path: str | Path) -> dict | None:
    """The run header of a log (None if the file ends before it)."""
    return scan(path).header


# ------------------------------------------------------------------------------ writing


class RunLog:
    """The MCAP log of one run. A context manager; `close()` writes the summary and footer.

    path: the .mcap file. header: the run header: must hold `object`, `mode` and `seed`;
    `workers` (default 1) and `config` (default {}) are usual; any JSON-able value is allowed.
    graspexp_version, created (UTC ISO time) and format are added.
    resume: continue an existing log (see the module docstring); the stored header is kept,
    and its `must_match` keys must equal this header's (LogError otherwise). A missing file
    starts fresh. Without resume, an existing file is refused (LogError) unless overwrite.
    fsync_every_s: after a trial, fsync when this many seconds of wall time passed since the
    last fsync (0: after every trial; None: only when closing). Every trial is flushed to
    the OS at once, which is all a killed process needs; fsync guards against power loss,
    so a power cut loses at most the trials of the last `fsync_every_s` seconds.
    """

    def __init__(
        self,
        path: str | Path,
        header: Mapping[str, Any],
        *,
        resume: bool = False,
        overwrite: bool = False,
        must_match: Sequence[str] = ("object", "mode", "seed"),
        fsync_every_s: float | None = 5.0,
        chunk_size: int = 512 * 1024,
        compression: str = "zstd",
    ) -> None:
        from mcap.writer import CompressionType

        import graspexp

        self.path = Path(path)
        missing = [k for k in ("object", "mode", "seed") if k not in header]
        if missing:
            raise ValueError(f"run header misses {', '.join(missing)}")
        if header["mode"] not in MODES:
            raise ValueError(f"run header: mode {header['mode']!r} is not one of {MODES}")
        if fsync_every_s is not None and not fsync_every_s >= 0.0:
            raise ValueError(f"fsync_every_s must be >= 0 or None, not {fsync_every_s}")
        self._fsync_every = fsync_every_s
        self._fsynced = time.monotonic()
        self._compression = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }[compression]
        self._chunk_size = chunk_size
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, tuple[int, int]] = {}  # topic -> (channel id, _PLAIN...)
        self._trials: dict[int, dict] = {}
        self._clock_ns = 0
        self._closed = False
        self.recovered = 0
        """Trials recovered from an earlier session (resume)."""
        self.damage: str | None = None
        """Why the resumed file's reading stopped early, if it did."""

        session = {
            "workers": 1,
            "config": {},
            **to_json_value(dict(header)),
            "graspexp_version": graspexp.__version__,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "format": FORMAT,
        }
        exists = self.path.exists()
        if exists and resume:
            self._resume(session, must_match)
            return
        if exists and not overwrite:
            raise LogError(f"{self.path}: log exists (resume it or choose another output)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.header = session
        self._file = self.path.open("wb")
        self._start_writer()
        self._writer.add_metadata(RUN_METADATA, _encode_header(session))
        self._sync()

    # ------------------------------------------------------------------ lifecycle

    def _start_writer(self) -> None:
        from mcap.writer import Writer

        import graspexp

        self._writer = Writer(
            self._file, chunk_size=self._chunk_size, compression=self._compression
        )
        self._writer.start(profile=PROFILE, library=f"graspexp {graspexp.__version__}")

    def _resume(self, session: dict, must_match: Sequence[str]) -> None:
        from mcap import records as r

        old = scan(self.path)
        stored = old.header
        if stored is not None:
            for key in must_match:
                if stored.get(key) != session.get(key):
                    raise LogError(
                        f"{self.path}: cannot resume: {key} is {stored.get(key)!r} in the log, "
                        f"{session.get(key)!r} now"
                    )
        self.header = stored if stored is not None else session
        self.damage = old.damage
        keep = {t["trial"] for t in old.trials}
        last = old.last_trial_message
        tmp = self.path.with_name(self.path.name + ".tmp")
        self._file = tmp.open("wb")
        self._start_writer()
        self._writer.add_metadata(RUN_METADATA, _encode_header(self.header))
        for meta in old.resumes:
            self._writer.add_metadata(RESUME_METADATA, _encode_header(meta))
        i = -1
        seen: set[int] = set()
        for kind, ch, payload in _Reader(self.path).records():
            if kind != "msg":
                continue
            i += 1
            if i > last:
                break
            sc, rec = payload
            assert isinstance(rec, r.Message)
            if ch.topic == TRIAL_TOPIC:
                record = json.loads(rec.data)
                idx = record["trial"]
                if idx in seen or idx not in keep:
                    continue
                seen.add(idx)
                self._trials[idx] = record
                self._clock_ns = max(self._clock_ns, rec.log_time + TRIAL_GAP_NS)
            name = sc.name if sc is not None else schema_for_topic(ch.topic) or ""
            self._raw_message(ch.topic, name, sc, rec.log_time, rec.publish_time, rec.data)
        self.recovered = len(self._trials)
        self._writer.add_metadata(
            RESUME_METADATA, _encode_header({**session, "recovered_trials": self.recovered})
        )
        self._sync(force_fsync=True)
        os.replace(tmp, self.path)

    def close(self) -> None:
        """Finish the file (summary, footer) and close it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.flush()
        if self._fsync_every is not None:
            os.fsync(self._file.fileno())
        self._file.close()

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ state

    @property
    def trials(self) -> list[dict]:
        """Every trial record in this log (recovered and written), sorted by index."""
        return [self._trials[k] for k in sorted(self._trials)]

    @property
    def completed(self) -> frozenset[int]:
        """Indices of the trials in this log."""
        return frozenset(self._trials)

    @property
    def next_trial(self) -> int:
        """One past the highest logged index (0 for an empty log)."""
        return max(self._trials, default=-1) + 1

    @property
    def clock_s(self) -> float:
        """The run clock (simulated seconds) at which the next trial will start."""
        return self._clock_ns / 1e9

    # ------------------------------------------------------------------ writing

    def new_trial(self, trial: int) -> TrialLog:
        """An empty TrialLog for trial index `trial`."""
        return TrialLog(trial)

    def write_trial(self, trial_log: TrialLog, record: Mapping[str, Any]) -> dict:
        """Write one trial's messages and its record, then end the chunk and flush.

        record: the /graspexp/trial fields (TRIAL_SCHEMA; `trial` must equal trial_log.trial
        and not be logged yet). `wall_s` defaults to the wall time since the TrialLog was made;
        `sim_s` to its latest message time; `t_start_s` is set to the run clock. Returns the
        record as stored. ValueError for a bad record, LogError for a duplicate index.
        """
        if self._closed:
            raise ValueError(f"{self.path}: log is closed")
        rec = dict(record)
        rec.setdefault("trial", trial_log.trial)
        rec.setdefault("wall_s", time.perf_counter() - trial_log.started_wall)
        if rec["trial"] != trial_log.trial:
            raise ValueError(
                f"trial record {rec['trial']} given with the messages of {trial_log.trial}"
            )
        rec = normalize_trial_record(rec)
        idx = rec["trial"]
        if idx in self._trials:
            raise LogError(f"{self.path}: trial {idx} is already logged")
        sim_s = float(rec.get("sim_s") or 0.0)
        sim_s = max(sim_s, trial_log.duration)
        rec["sim_s"] = sim_s
        rec["t_start_s"] = self._clock_ns / 1e9
        start = self._clock_ns
        add = self._writer.add_message
        topics = self._topics
        for topic, t, wall_ns, payload in sorted(trial_log.messages, key=_MESSAGE_TIME):
            log_time = start + round(t * 1e9)
            cid, kind = topics.get(topic) or self._topic(topic)
            if kind:
                payload = _stamped(payload, log_time, kind)
            add(cid, log_time, orjson.dumps(payload, _json_default, _ORJSON_OPTIONS), wall_ns)
        end = start + round(sim_s * 1e9)
        add(self._topic(TRIAL_TOPIC)[0], end, _dumps(rec), time.time_ns())
        self._clock_ns = end + TRIAL_GAP_NS
        self._trials[idx] = rec
        self._sync()
        return rec

    def _topic(self, topic: str) -> tuple[int, int]:
        """(channel id, how its payloads are stamped: _PLAIN, _STAMPED, _TRANSFORMS) of a
        graspexp topic, its channel registered on first use; ValueError for an unknown one."""
        info = self._topics.get(topic)
        if info is None:
            schema = schema_for_topic(topic)
            if schema is None:
                raise ValueError(f"unknown log topic {topic!r}")
            if schema == "foxglove.FrameTransforms":
                kind = _TRANSFORMS
            else:
                kind = _STAMPED if schema.startswith("foxglove.") else _PLAIN
            info = self._topics[topic] = (self._channel_id(topic, schema, None), kind)
        return info

    def _channel_id(self, topic: str, schema: str, stored: Any) -> int:
        """The channel of `topic`, registered on first use with the schema `stored` (a schema
        record read back) or else graspexp's schema named `schema` (none if unknown)."""
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schemas.get(schema)
            if sid is None:
                if stored is not None:
                    sid = self._writer.register_schema(stored.name, stored.encoding, stored.data)
                elif schema in SCHEMAS:
                    sid = self._writer.register_schema(
                        schema, "jsonschema", json.dumps(SCHEMAS[schema]).encode()
                    )
                else:
                    sid = 0
                self._schemas[schema] = sid
            cid = self._writer.register_channel(topic, "json", sid)
            self._channels[topic] = cid
        return cid

    def _raw_message(
        self, topic: str, schema: str, stored: Any, log_time: int, wall_ns: int, data: bytes
    ) -> None:
        cid = self._channel_id(topic, schema, stored)
        self._writer.add_message(cid, log_time=log_time, data=data, publish_time=wall_ns)

    def _sync(self, force_fsync: bool = False) -> None:
        self._writer.flush()
        self._file.flush()
        every = self._fsync_every
        now = time.monotonic()
        if force_fsync or (every is not None and now - self._fsynced >= every):
            os.fsync(self._file.fileno())
            self._fsynced = now


_PLAIN, _STAMPED, _TRANSFORMS = 0, 1, 2
"""How a topic's payloads are stamped when written: not (graspexp's schemas), with a foxglove
`timestamp` (log time), or with one in each of foxglove.FrameTransforms' `transforms`."""
_MESSAGE_TIME = operator.itemgetter(1)  # a TrialLog message's t (the sort is stable)


def _stamped(payload: dict, log_time: int, kind: int) -> dict:
    """A foxglove payload with its timestamp(s) of log_time (ns), in a new dict (the
    TrialLog's own stays as it is)."""
    stamp = foxglove_time(log_time)
    if kind == _TRANSFORMS:
        transforms = [{"timestamp": stamp, **tr} for tr in payload["transforms"]]
        return {**payload, "transforms": transforms}
    return {**payload, "timestamp": stamp}


def _encode_header(header: Mapping[str, Any]) -> dict[str, str]:
    return {str(k): json.dumps(to_json_value(v), sort_keys=True) for k, v in header.items()}
