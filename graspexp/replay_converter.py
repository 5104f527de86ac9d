"""graspexp log messages (graspexp/log/) as Rerun entities, for `graspexp replay`.

Rerun's own MCAP importer decodes foxglove's protobuf schemas but shows graspexp's JSON
channels as raw blobs, so this module converts every channel itself.

Entities (world z up, metres):

  world/floor                    the foam surface z = 0 (a thin box)
  world/robot/LINK               robot link frames from /tf (axes); world/robot/skeleton joins
                                 the link origins in the order the log lists them
  world/object/true              the object's true pose (its mesh when graspexp.objects can load
                                 the header's object, else axes)
  world/object/estimated         the estimated pose (mesh tinted blue, or axes)
  world/grasp                    the grasp (gripper frame): axes and a two-finger paddle glyph,
                                 +z approach, fingers closing along y
  world/pose/NAME                any other /graspexp/pose/NAME pose
  cameras/NAME                   images
  ft/force/{x,y,z}, ft/torque/{x,y,z}, ft/residual_force/..., gripper/gap, joints/NAME
                                 scalar plots (N, N m, m, rad)
  fsm                            FSM transitions as text; trials: one line per trial record;
  counts/{s,e_r,e_p,ignored}     running counts; log: free text (foxglove.Log)

Rows go to `replay_columns.Columns` in log order, per entity (or, for the high-rate /tf links,
joints, F/T and gripper messages, one table row per message, split into entity columns when
sent); images are sent one by one.
"""

from __future__ import annotations

import base64
from collections.abc import Callable
from typing import Any

import numpy as np

from graspexp.log import (
    FT_TOPIC,
    GRIPPER_TOPIC,
    JOINTS_TOPIC,
    PLAN_TOPIC,
    POSE_TOPIC_PREFIX,
    STATE_TOPIC,
    TEXT_TOPIC,
    TF_TOPIC,
    TRIAL_TOPIC,
    LogMessage,
)
from graspexp.replay_columns import CHUNK_ROWS, Columns, Time

OBJECT_FRAMES = {
    "object": "world/object/true",
    "object_estimated": "world/object/estimated",
    "object_true": "world/object/true",
    "grasp": "world/grasp",
}
"""/tf child frames and /graspexp/pose names with their own entities; others are robot links."""

AXIS_LENGTH = 0.05  # m: length of the axes drawn for each frame
FINGER_HALF_GAP = 0.04  # m: half the opening drawn in the grasp glyph

FT_FIELDS = ("force", "torque", "residual_force", "residual_torque")
GRIPPER_ENTITIES = ("gripper/gap", "gripper/command")
TEXT_LEVELS = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}
"""foxglove.Log levels as Rerun text log levels."""


def _foxglove_row(d: dict) -> tuple[float, ...] | None:
    """(tx, ty, tz, qx, qy, qz, qw) of a foxglove Pose or FrameTransform (missing keys are 0,
    foxglove's defaults; the quaternion is normalised when sent); None if a value is not a
    number (a NaN the writer stored as null)."""
    pos = d.get("position") or d.get("translation") or {}
    rot = d.get("orientation") or d.get("rotation") or {}
    try:
        return (
            float(pos.get("x", 0.0)),
            float(pos.get("y", 0.0)),
            float(pos.get("z", 0.0)),
            float(rot.get("x", 0.0)),
            float(rot.get("y", 0.0)),
            float(rot.get("z", 0.0)),
            float(rot.get("w", 0.0)),
        )
    except (TypeError, ValueError):
        return None


def _graspexp_row(d: Any) -> tuple[float, ...] | None:
    """(tx, ty, tz, qx, qy, qz, qw) of a trial record's {position, quaternion (w, x, y, z)},
    or None when it is not one."""
    if not isinstance(d, dict):
        return None
    p, q = d.get("position"), d.get("quaternion")
    if not (isinstance(p, list) and isinstance(q, list) and len(p) == 3 and len(q) == 4):
        return None
    try:
        x, y, z = (float(v) for v in p)
        qw, qx, qy, qz = (float(v) for v in q)
        return (x, y, z, qx, qy, qz, qw)
    except (TypeError, ValueError):
        return None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _numbers(values: list, n: int) -> list:
    """The first n values, each a number or None (a bool, text or null is no sample)."""
    values = values[:n]
    if all(type(v) is float or type(v) is int for v in values):
        return values
    return [v if _is_number(v) else None for v in values]


class Converter:
    """Turns log messages into rows of `Columns` (and images logged directly)."""

    def __init__(self, rec: Any, header: dict, chunk_rows: int = CHUNK_ROWS) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.header = header
        self.columns = Columns(rec, chunk_rows)
        self.counts = {"s": 0, "e_r": 0, "e_p": 0, "ignored": 0}
        self.skipped: dict[str, int] = {}
        self._static: set[str] = set()
        self._entities: dict[Any, tuple[str, ...]] = {}
        """Entity tuples of table rows by message signature (joint names, F/T fields, links)."""

    # ---------------------------------------------------------------- static scene

    def static_scene(self, mesh: Any | None) -> None:
        rr, rec = self.rr, self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(
            "world/floor",
            rr.Boxes3D(
                centers=[[0.3, 0.0, -0.005]],
                half_sizes=[[0.8, 0.8, 0.005]],
                colors=[[90, 110, 90, 120]],
                fill_mode="solid",
            ),
            static=True,
        )
        for entity, color in (
            ("world/object/true", [200, 160, 60]),
            ("world/object/estimated", [70, 120, 230, 140]),
        ):
            rec.log(entity, rr.TransformAxes3D(AXIS_LENGTH), static=True)
            if mesh is not None:
                rec.log(
                    f"{entity}/mesh",
                    rr.Mesh3D(
                        vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                        triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                        albedo_factor=color,
                    ),
                    static=True,
                )
        # The grasp glyph in the gripper frame: two finger pads on +-y, a palm behind (-z).
        rec.log("world/grasp", rr.TransformAxes3D(AXIS_LENGTH), static=True)
        rec.log(
            "world/grasp/glyph",
            rr.Boxes3D(
                centers=[[0, FINGER_HALF_GAP, 0.0], [0, -FINGER_HALF_GAP, 0.0], [0, 0, -0.035]],
                half_sizes=[
                    [0.01, 0.004, 0.025],
                    [0.01, 0.004, 0.025],
                    [0.01, FINGER_HALF_GAP + 0.004, 0.006],
                ],
                colors=[[220, 60, 60]],
            ),
            static=True,
        )

    def _once(self, entity: str, make: Callable[[], Any]) -> None:
        """Log the static archetype `make()` on `entity` the first time (axes, plot styles)."""
        if entity not in self._static:
            self._static.add(entity)
            self.rec.log(entity, make(), static=True)

    def _axes(self, entity: str) -> None:
        self._once(entity, lambda: self.rr.TransformAxes3D(AXIS_LENGTH))

    def _series_style(self, name: str) -> None:
        """x, y, z colours and names for the plot `ft/NAME`, once."""
        if f"ft/{name}" in self._static:
            return
        self._static.add(f"ft/{name}")
        colors = ([230, 60, 60], [60, 180, 60], [60, 90, 230])
        for axis, color in zip("xyz", colors, strict=True):
            style = self.rr.SeriesLines(colors=[color], names=[axis])
            self.rec.log(f"ft/{name}/{axis}", style, static=True)

    # ---------------------------------------------------------------- messages

    def count(self, record: dict) -> None:
        """Add a trial record's outcome to the running counts."""
        outcome = record.get("outcome")
        if outcome in self.counts:
            self.counts[outcome] += 1

    def message(self, msg: LogMessage, trial: int) -> None:
        """Convert one message; `trial` is its block's index (used when the message has no
        `trial` field)."""
        d = msg.data
        topic = msg.topic
        if not isinstance(d, dict):
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        own = d.get("trial")
        if isinstance(own, int) and not isinstance(own, bool):
            trial = own
        t = (msg.log_time, msg.publish_time, trial)
        add = self.columns.add
        if topic == TF_TOPIC:
            self._transforms(t, d.get("transforms") or [])
        elif topic == JOINTS_TOPIC:
            self._joints(t, d)
        elif topic == FT_TOPIC:
            self._ft(t, d)
        elif topic == GRIPPER_TOPIC:
            gap, command = d.get("gap"), d.get("command")
            add("scalars", GRIPPER_ENTITIES, t, _numbers([gap, command], 2))
        elif topic.startswith(POSE_TOPIC_PREFIX):
            self._pose(t, topic[len(POSE_TOPIC_PREFIX) :], d)
        elif msg.schema == "foxglove.CompressedImage":
            self._image(t, topic, d)
        elif topic == STATE_TOPIC:
            level = "INFO" if d.get("event") == "ok" else "WARN"
            text = (
                f"trial {d.get('trial')}: {d.get('state')} --{d.get('event')}--> "
                f"{d.get('next_state')}"
            )
            add("text", "fsm", t, (text, level))
        elif topic == PLAN_TOPIC:
            status = d.get("status")
            level = "INFO" if status == "ok" else "WARN"
            extra = f" in {d['planning_s']:.3f} s" if isinstance(d.get("planning_s"), float) else ""
            add("text", "plan", t, (f"trial {d.get('trial')}: plan {status}{extra}", level))
        elif topic == TRIAL_TOPIC:
            self._trial(t, d)
        elif topic == TEXT_TOPIC:
            level = TEXT_LEVELS.get(d.get("level"), "INFO")
            add("text", "log", t, (str(d.get("message", "")), level))
        else:
            self.skipped[topic] = self.skipped.get(topic, 0) + 1

    def _joints(self, t: Time, d: dict) -> None:
        """Joint positions (rad): one scalar plot per joint, joints/NAME (joint1... unnamed)."""
        positions = d.get("positions") or []
        names = d.get("names")
        key = ("joints", tuple(names) if names else len(positions))
        entities = self._entities.get(key)
        if entities is None:
            names = names or [f"joint{i + 1}" for i in range(len(positions))]
            entities = self._entities[key] = tuple(f"joints/{n}" for n in names)
        n = min(len(entities), len(positions))
        self.columns.add("scalars", entities[:n], t, _numbers(positions, n))

    def _ft(self, t: Time, d: dict) -> None:
        """The F/T sample's fields present (N, N m) as ft/FIELD/{x,y,z}; a collision as text."""
        values: list = []
        fields = []
        for name in FT_FIELDS:
            v = d.get(name)
            if v:
                fields.append((name, min(3, len(v))))
                values.extend(_numbers(v, 3))
        key = ("ft", tuple(fields))
        entities = self._entities.get(key)
        if entities is None:
            for name, _ in fields:
                self._series_style(name)
            entities = tuple(f"ft/{name}/{a}" for name, k in fields for a in "xyz"[:k])
            self._entities[key] = entities
        self.columns.add("scalars", entities, t, values)
        if d.get("collision"):
            self.columns.add("text", "fsm", t, ("F/T collision", "WARN"))

    def _pose(self, t: Time, name: str, d: dict) -> None:
        """A /graspexp/pose/NAME pose: an object or grasp entity, else world/pose/NAME (axes)."""
        entity = OBJECT_FRAMES.get(name, f"world/pose/{name}")
        row = _foxglove_row(d.get("pose") or {})
        if row is not None:
            self.columns.add("transform", entity, t, row)
        if entity.startswith("world/pose/"):
            self._axes(entity)

    def _transforms(self, t: Time, transforms: list[dict]) -> None:
        """Robot links (a table row when every frame is a link with a valid pose) and objects."""
        children = tuple(str(tf.get("child_frame_id", "")) for tf in transforms)
        entities = self._entities.get(children)
        if entities is None:
            entities = self._entities[children] = self._link_entities(children)
        if entities:
            flat: list[float] = []
            for tf in transforms:
                row = _foxglove_row(tf)
                if row is None:
                    break
                flat.extend(row)
            else:
                self.columns.add("links", entities, t, flat)
                return
        self._frames(t, transforms)

    def _link_entities(self, children: tuple[str, ...]) -> tuple[str, ...]:
        """The link entities of /tf children, () unless all are robot links."""
        if not children or any(not c or c in OBJECT_FRAMES for c in children):
            return ()
        entities = tuple("world/robot/" + c.replace("/", "_") for c in children)
        for entity in entities:
            self._axes(entity)
        if len(entities) >= 2:
            self._skeleton_style()
        return entities

    def _skeleton_style(self) -> None:
        self._once(
            "world/robot/skeleton",
            lambda: self.rr.LineStrips3D.from_fields(colors=[[150, 150, 150]]),
        )

    def _frames(self, t: Time, transforms: list[dict]) -> None:
        """/tf frames one by one: objects, links (with a missing or invalid pose), skeleton."""
        add = self.columns.add
        links = []
        for tf in transforms:
            child = str(tf.get("child_frame_id", ""))
            if not child:
                continue
            row = _foxglove_row(tf)
            if child in OBJECT_FRAMES:
                if row is not None:
                    add("transform", OBJECT_FRAMES[child], t, row)
                continue
            entity = "world/robot/" + child.replace("/", "_")
            self._axes(entity)
            if row is not None:
                add("transform", entity, t, row)
                links.append(row[:3])
        if len(links) >= 2:
            add("strip", "world/robot/skeleton", t, np.array(links))
            self._skeleton_style()

    def _image(self, t: Time, topic: str, d: dict) -> None:
        """One image, sent at once (images are large: not worth buffering)."""
        camera = topic.strip("/").split("/")[1] if topic.count("/") >= 2 else "image"
        fmt = str(d.get("format", "png")).lower()
        media = "image/jpeg" if fmt in ("jpeg", "jpg") else f"image/{fmt}"
        blob = base64.b64decode(d.get("data", ""))
        self.columns.send_now(
            f"cameras/{camera}", t, self.rr.EncodedImage.columns(blob=[blob], media_type=[media])
        )

    def _trial(self, t: Time, d: dict) -> None:
        add = self.columns.add
        self.count(d)
        outcome = d.get("outcome")
        for k, n in self.counts.items():
            add("scalar", f"counts/{k}", t, float(n))
        level = {"s": "INFO", "ignored": "DEBUG"}.get(outcome, "WARN")
        dv = d.get("density_value")
        dv_text = f", density {dv:.3g}" if _is_number(dv) else ""
        text = f"trial {d.get('trial')}: {outcome} ({d.get('reason')}){dv_text}"
        add("text", "trials", t, (text, level))
        for name, entity in (
            ("object_to_world_true", "world/object/true"),
            ("object_to_world_estimated", "world/object/estimated"),
            ("grasp_in_world", "world/grasp"),
        ):
            row = _graspexp_row(d.get(name))
            if row is not None:
                add("transform", entity, t, row)
