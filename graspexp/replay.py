"""MCAP run log (graspexp/log.py) to a Rerun recording: `graspexp replay LOG.mcap`.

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

Timelines: `sim_time` (the log's run clock of simulated time, seconds), `wall_time` (when each
message was recorded) and `trial` (trial index).

How: the log is read once, one trial at a time (a trial's messages precede its record on
/graspexp/trial, see graspexp/log.py), so that messages without a `trial` field get the index of
the record that closes their block. Rows are buffered in log order, per entity (or, for the
high-rate /tf links, joints, F/T and gripper messages, one row per message split into entity
columns when sent), and sent with `send_columns` whenever a buffer holds `chunk_rows` rows, so
memory stays bounded on logs of any length; images are sent one by one.
"""

from __future__ import annotations

import base64
import os
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspexp.errors import GraspexpError, LogError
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
    read_messages,
    read_trial_slice,
    scan,
)

OBJECT_FRAMES = {
    "object": "world/object/true",
    "object_estimated": "world/object/estimated",
    "object_true": "world/object/true",
    "grasp": "world/grasp",
}
"""/tf child frames and /graspexp/pose names with their own entities; others are robot links."""

AXIS_LENGTH = 0.05  # m: length of the axes drawn for each frame
FINGER_HALF_GAP = 0.04  # m: half the opening drawn in the grasp glyph
CHUNK_ROWS = 4096
"""Rows an entity buffers before they are sent as one Rerun chunk."""

FT_FIELDS = ("force", "torque", "residual_force", "residual_torque")
GRIPPER_ENTITIES = ("gripper/gap", "gripper/command")
TEXT_LEVELS = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}
"""foxglove.Log levels as Rerun text log levels."""

TrialRange = tuple[int | None, int | None]
"""Trial indices [start, stop) to replay; None is open-ended."""


@dataclass
class ReplaySummary:
    """What a replay converted: message and trial counts, the output file, and the damage
    at which reading stopped (None for an intact log)."""

    messages: int = 0
    trials: int = 0
    out: Path | None = None
    damage: str | None = None
    skipped: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        where = f" to {self.out}" if self.out else ""
        out = [f"replayed {self.messages} messages of {self.trials} trials{where}"]
        if self.damage:
            out.append(f"warning: the log is damaged ({self.damage}); replayed what precedes it")
        out.extend(f"note: {n}" for n in self.notes)
        for topic, n in sorted(self.skipped.items()):
            out.append(f"note: skipped {n} messages on {topic} (unknown schema)")
        return out


def parse_trial_range(text: str) -> TrialRange:
    """`A:B` (trials A to B-1), `A:` (from A), `:B` (before B) or `A` (trial A alone) as
    (start, stop); GraspexpError for anything else."""
    parts = text.strip().split(":")
    try:
        if len(parts) == 1:
            start = int(parts[0])
            bounds: TrialRange = (start, start + 1)
        elif len(parts) == 2:
            bounds = tuple(int(p) if p.strip() else None for p in parts)  # type: ignore[assignment]
        else:
            raise ValueError
    except ValueError:
        raise GraspexpError(
            f"--trials {text!r}: expected A:B, A:, :B or A (trial indices)"
        ) from None
    start, stop = bounds
    if (start is not None and start < 0) or (stop is not None and stop < 0):
        raise GraspexpError(f"--trials {text!r}: trial indices are >= 0")
    if start is not None and stop is not None and stop <= start:
        raise GraspexpError(f"--trials {text!r}: the range is empty (B must exceed A)")
    return bounds


def _object_mesh(header: dict) -> Any | None:
    """The object's mesh (trimesh-like: vertices (n, 3) m, faces (m, 3), object frame) named
    by the header's object_config or object, or None when it cannot be loaded."""
    name = header.get("object_config") or header.get("object")
    if not name:
        return None
    try:
        from graspexp.objects import load_object

        return load_object(name).mesh
    except (ImportError, GraspexpError, AttributeError, OSError, ValueError):
        return None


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


def _unit_xyzw(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) (x, y, z, w); an all-zero one is the identity."""
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    unit = q / np.where(norm > 0.0, norm, 1.0)
    return np.where(norm > 0.0, unit, np.array([0.0, 0.0, 0.0, 1.0]))


class _Rows:
    """One entity's rows of one archetype awaiting send_columns, in log order: times
    (sim_time ns, wall_time UNIX ns, trial) and one value per row."""

    __slots__ = ("times", "values")

    def __init__(self) -> None:
        self.times: list[tuple[int, int, int]] = []
        self.values: list[Any] = []


class _Columns:
    """Per-entity column buffers sent with `RecordingStream.send_columns`.

    Kinds of `add` (one entity): "scalar" (float), "transform" ((tx, ty, tz, qx, qy, qz, qw),
    sent as Transform3D translation + unit quaternion; an all-zero quaternion is the identity,
    as in graspexp.log.pose_from_foxglove), "strip" ((k, 3) points: one line strip per row) and
    "text" ((text, level)). Kinds of `add_row` (a table: one row of a high-rate message feeds
    several entities): "scalars" (one float or None per entity; None is no row for it) and
    "links" (7 floats per link entity, as "transform"; with two links or more, the strip of
    their origins on world/robot/skeleton).
    """

    def __init__(self, rec: Any, chunk_rows: int = CHUNK_ROWS) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.chunk_rows = max(1, int(chunk_rows))
        self._rows: dict[tuple[str, str], _Rows] = {}
        self._tables: dict[tuple[str, tuple[str, ...]], _Rows] = {}
        self.sent_rows = 0

    def add(self, kind: str, entity: str, time: tuple[int, int, int], value: Any) -> None:
        rows = self._rows.get((kind, entity))
        if rows is None:
            rows = self._rows[(kind, entity)] = _Rows()
        rows.times.append(time)
        rows.values.append(value)
        if len(rows.times) >= self.chunk_rows:
            self._send(kind, entity, rows)

    def add_row(
        self, kind: str, entities: tuple[str, ...], time: tuple[int, int, int], values: list
    ) -> None:
        rows = self._tables.get((kind, entities))
        if rows is None:
            rows = self._tables[(kind, entities)] = _Rows()
        rows.times.append(time)
        rows.values.append(values)
        if len(rows.times) >= self.chunk_rows:
            self._send_table(kind, entities, rows)

    def flush(self) -> None:
        for (kind, entity), rows in self._rows.items():
            if rows.times:
                self._send(kind, entity, rows)
        for (kind, entities), rows in self._tables.items():
            if rows.times:
                self._send_table(kind, entities, rows)

    def _send_table(self, kind: str, entities: tuple[str, ...], rows: _Rows) -> None:
        rr = self.rr
        times = np.array(rows.times, dtype=np.int64).reshape(-1, 3)
        n, k = len(times), len(entities)
        if kind == "scalars":
            values = np.array(rows.values, dtype=np.float64).reshape(n, k)  # None: NaN
            for j, entity in enumerate(entities):
                ok = ~np.isnan(values[:, j])
                if ok.all():
                    self._emit(entity, times, rr.Scalars.columns(scalars=values[:, j]))
                elif ok.any():
                    self._emit(entity, times[ok], rr.Scalars.columns(scalars=values[ok, j]))
        elif kind == "links":
            tq = np.array(rows.values, dtype=np.float64).reshape(n, k, 7)
            q = _unit_xyzw(tq[:, :, 3:])
            for j, entity in enumerate(entities):
                columns = rr.Transform3D.columns(translation=tq[:, j, :3], quaternion=q[:, j])
                self._emit(entity, times, columns)
            if k >= 2:
                strips = rr.LineStrips3D.columns(strips=tq[:, :, :3])
                self._emit("world/robot/skeleton", times, strips)
        else:  # pragma: no cover - the converter only adds the kinds above
            raise ValueError(f"unknown table kind {kind!r}")
        rows.times = []
        rows.values = []

    def send_now(self, entity: str, time: tuple[int, int, int], columns: Any) -> None:
        """Send one row of ready-made `columns` at `time`, bypassing the buffers."""
        self._emit(entity, np.array([time], dtype=np.int64), columns)

    def _send(self, kind: str, entity: str, rows: _Rows) -> None:
        rr = self.rr
        values = rows.values
        if kind == "scalar":
            columns = rr.Scalars.columns(scalars=np.array(values, dtype=np.float64))
        elif kind == "transform":
            tq = np.array(values, dtype=np.float64).reshape(-1, 7)
            columns = rr.Transform3D.columns(
                translation=tq[:, :3], quaternion=_unit_xyzw(tq[:, 3:])
            )
        elif kind == "strip":
            same = len({len(v) for v in values}) == 1  # one (n, k, 3) array converts fastest
            columns = rr.LineStrips3D.columns(strips=np.stack(values) if same else values)
        elif kind == "text":
            columns = rr.TextLog.columns(text=[v[0] for v in values], level=[v[1] for v in values])
        else:  # pragma: no cover - the converter only adds the kinds above
            raise ValueError(f"unknown column kind {kind!r}")
        self._emit(entity, np.array(rows.times, dtype=np.int64).reshape(-1, 3), columns)
        rows.times = []
        rows.values = []

    def _emit(self, entity: str, times: np.ndarray, columns: Any) -> None:
        """send_columns on the three timelines; times (n, 3): sim ns, wall UNIX ns, trial."""
        rr = self.rr
        indexes = [
            rr.TimeColumn("sim_time", duration=times[:, 0].astype("timedelta64[ns]")),
            rr.TimeColumn("wall_time", timestamp=times[:, 1].astype("datetime64[ns]")),
            rr.TimeColumn("trial", sequence=times[:, 2]),
        ]
        self.rec.send_columns(entity, indexes, columns)
        self.sent_rows += len(times)


class _Converter:
    """Turns log messages into rows of `_Columns` (and images logged directly)."""

    def __init__(self, rec: Any, header: dict, chunk_rows: int = CHUNK_ROWS) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.header = header
        self.columns = _Columns(rec, chunk_rows)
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
            positions = d.get("positions") or []
            names = d.get("names")
            key = ("joints", tuple(names) if names else len(positions))
            entities = self._entities.get(key)
            if entities is None:
                names = names or [f"joint{i + 1}" for i in range(len(positions))]
                entities = self._entities[key] = tuple(f"joints/{n}" for n in names)
            n = min(len(entities), len(positions))
            self.columns.add_row("scalars", entities[:n], t, _numbers(positions, n))
        elif topic == FT_TOPIC:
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
            self.columns.add_row("scalars", entities, t, values)
            if d.get("collision"):
                add("text", "fsm", t, ("F/T collision", "WARN"))
        elif topic == GRIPPER_TOPIC:
            gap, command = d.get("gap"), d.get("command")
            self.columns.add_row("scalars", GRIPPER_ENTITIES, t, _numbers([gap, command], 2))
        elif topic.startswith(POSE_TOPIC_PREFIX):
            name = topic[len(POSE_TOPIC_PREFIX) :]
            entity = OBJECT_FRAMES.get(name, f"world/pose/{name}")
            row = _foxglove_row(d.get("pose") or {})
            if row is not None:
                add("transform", entity, t, row)
            if entity.startswith("world/pose/"):
                self._axes(entity)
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

    def _transforms(self, t: tuple[int, int, int], transforms: list[dict]) -> None:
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
                self.columns.add_row("links", entities, t, flat)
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

    def _frames(self, t: tuple[int, int, int], transforms: list[dict]) -> None:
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

    def _image(self, t: tuple[int, int, int], topic: str, d: dict) -> None:
        """One image, sent at once (images are large: not worth buffering)."""
        camera = topic.strip("/").split("/")[1] if topic.count("/") >= 2 else "image"
        fmt = str(d.get("format", "png")).lower()
        media = "image/jpeg" if fmt in ("jpeg", "jpg") else f"image/{fmt}"
        blob = base64.b64decode(d.get("data", ""))
        self.columns.send_now(
            f"cameras/{camera}", t, self.rr.EncodedImage.columns(blob=[blob], media_type=[media])
        )

    def _trial(self, t: tuple[int, int, int], d: dict) -> None:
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


def _trial_index(msg: LogMessage) -> int | None:
    d = msg.data
    if isinstance(d, dict):
        k = d.get("trial")
        if isinstance(k, int) and not isinstance(k, bool):
            return k
    return None


def _in_range(k: int, trials: TrialRange | None) -> bool:
    if trials is None:
        return True
    start, stop = trials
    return (start is None or k >= start) and (stop is None or k < stop)


def convert(
    messages: Iterable[LogMessage],
    converter: _Converter,
    trials: TrialRange | None = None,
) -> tuple[int, int]:
    """Feed a log's messages (file order) to `converter`, one trial block at a time: the
    messages up to and including a /graspexp/trial record take its index; those after the last
    record (the trial in flight when a run stopped) take the first `trial` field among them,
    else the last record's index. Only blocks whose index is in `trials` are converted, but
    every record counts towards the running counts. Returns (messages, trial records)
    converted; the caller flushes the converter's columns."""
    n_messages = n_trials = 0
    block: list[LogMessage] = []
    last = 0

    def emit(k: int) -> None:
        nonlocal n_messages
        if _in_range(k, trials):
            for m in block:
                converter.message(m, k)
            n_messages += len(block)
        elif block[-1].topic == TRIAL_TOPIC:
            converter.count(block[-1].data)
        block.clear()

    for msg in messages:
        block.append(msg)
        if msg.topic != TRIAL_TOPIC:
            continue
        k = _trial_index(msg)
        if k is None:  # an undecodable record: scan() reports the damage here
            block.pop()
            break
        n_trials += _in_range(k, trials)
        last = k
        emit(k)
    if block:
        emit(next((k for m in block if (k := _trial_index(m)) is not None), last))
    return n_messages, n_trials


def replay(
    log_path: str | Path,
    out: str | Path | None = None,
    *,
    spawn: bool = False,
    mesh: bool = True,
    trials: TrialRange | str | None = None,
    chunk_rows: int = CHUNK_ROWS,
) -> ReplaySummary:
    """Convert a graspexp MCAP log to Rerun: write `out` (.rrd; written to a temporary file and
    renamed when complete) and/or spawn a viewer. With neither, out = LOG with suffix .rrd.

    mesh: draw the object's mesh when graspexp.objects can load the header's object.
    trials: only the trials with index in [start, stop) (a TrialRange or "A:B" text).
    chunk_rows: rows each entity buffers before they are sent (bounds memory).
    LogError for a missing, non-MCAP or non-graspexp log (one without a run header).
    """
    import rerun as rr

    if isinstance(trials, str):
        trials = parse_trial_range(trials)
    log_path = Path(log_path)
    # A slice of a complete log is read through its index; anything else, whole.
    sliced = None if trials is None else read_trial_slice(log_path, *trials)
    if sliced is None:
        info = scan(log_path)
        header, damage = info.header, info.damage
    else:
        header, damage = sliced.header, None
    if header is None:
        raise LogError(f"{log_path}: not a graspexp log (no run header)")
    if out is None and not spawn:
        out = log_path.with_suffix(".rrd")
    out = Path(out) if out is not None else None
    if out is not None and out.suffix != ".rrd":
        raise LogError(f"{out}: a Rerun recording must end in .rrd")
    rec = rr.RecordingStream("graspexp_replay", recording_id=uuid.uuid4())
    tmp = None
    if spawn:
        rec.spawn()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        rec.save(tmp)
    rec.send_recording_name(f"{header.get('object', '?')} {header.get('mode', '')}")
    conv = _Converter(rec, header, chunk_rows)
    object_mesh = _object_mesh(header) if mesh else None
    conv.static_scene(object_mesh)
    summary = ReplaySummary(out=out, damage=damage)
    if mesh and object_mesh is None:
        summary.notes.append(f"no mesh for object {header.get('object')!r}: drawing axes")
    try:
        if sliced is None:
            messages = read_messages(log_path)
        else:
            for record in sliced.before:  # the running counts start with the earlier trials
                conv.count(record)
            messages = sliced.messages
        summary.messages, summary.trials = convert(messages, conv, trials)
        conv.columns.flush()
        rec.flush()
    except BaseException:
        rec.disconnect()
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    if tmp is not None:
        os.replace(tmp, out)
    if trials is not None and summary.trials == 0:
        a, b = ("" if v is None else v for v in trials)
        summary.notes.append(f"no trial of the log is in --trials {a}:{b}")
    summary.skipped = conv.skipped
    return summary
