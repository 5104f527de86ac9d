"""The log's format: its constants, topics, JSON schemas, and the trial record's check.

Every channel is JSON-encoded with a JSON schema (SCHEMAS, by name; TOPIC_SCHEMAS and
schema_for_topic give a topic's). graspexp's own schemas (``graspexp.*``) carry quaternions as
(w, x, y, z), foxglove's (``foxglove.*``) as {x, y, z, w}.
"""

from __future__ import annotations

from collections.abc import Sequence

from graspexp.records import MODES, OUTCOMES, POSE_FIELDS

FORMAT = "graspexp.log/1"
PROFILE = "graspexp"
MAGIC = b"\x89MCAP0\r\n"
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
