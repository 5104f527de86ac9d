"""Conversions of the log's payloads: Python values to JSON data, graspexp Poses to and from
foxglove's, and the run header's metadata values (each stored as JSON text).

Foxglove messages carry quaternions as {x, y, z, w}; graspexp's own records and everything in
Python use (w, x, y, z): the conversion happens here and in replay_converter.py only.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import orjson

from graspexp.se3 import Pose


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


def _encode_header(header: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata of a run header: each value as JSON text (keys sorted)."""
    return {str(k): json.dumps(to_json_value(v), sort_keys=True) for k, v in header.items()}


def _decode_header(values: Mapping[str, str]) -> dict:
    """The run header of MCAP metadata; a value that is not JSON text is kept as the string."""
    out = {}
    for k, v in values.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out
