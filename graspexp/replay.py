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
"""

from __future__ import annotations

import bisect
import os
import uuid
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
    pose_from_foxglove,
    read_messages,
    scan,
)
from graspexp.se3 import Pose

OBJECT_FRAMES = {
    "object": "world/object/true",
    "object_estimated": "world/object/estimated",
    "object_true": "world/object/true",
    "grasp": "world/grasp",
}
"""/tf child frames and /graspexp/pose names with their own entities; others are robot links."""

AXIS_LENGTH = 0.05  # m: length of the axes drawn for each frame
FINGER_HALF_GAP = 0.04  # m: half the opening drawn in the grasp glyph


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


def _xyzw(pose: Pose) -> list[float]:
    w, x, y, z = (float(v) for v in np.asarray(pose.quaternion).reshape(4))
    return [x, y, z, w]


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


class _Converter:
    def __init__(self, rec: Any, header: dict, trial_starts: list[tuple[int, int]]) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.header = header
        self._starts = [s for s, _ in trial_starts]
        self._indices = [i for _, i in trial_starts]
        self.counts = {"s": 0, "e_r": 0, "e_p": 0, "ignored": 0}
        self.skipped: dict[str, int] = {}
        self._styled: set[str] = set()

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

    def _series_style(self, name: str) -> None:
        """x, y, z colours and names for the plot `ft/NAME`, once."""
        if name in self._styled:
            return
        self._styled.add(name)
        colors = ([230, 60, 60], [60, 180, 60], [60, 90, 230])
        for axis, color in zip("xyz", colors, strict=True):
            self.rec.log(
                f"ft/{name}/{axis}", self.rr.SeriesLines(colors=[color], names=[axis]), static=True
            )

    # ---------------------------------------------------------------- messages

    def trial_of(self, msg: LogMessage) -> int:
        data = msg.data if isinstance(msg.data, dict) else {}
        if isinstance(data.get("trial"), int):
            return data["trial"]
        k = bisect.bisect_right(self._starts, msg.log_time) - 1
        return self._indices[k] if k >= 0 else 0

    def message(self, msg: LogMessage) -> None:
        rr, rec = self.rr, self.rec
        rec.set_time("sim_time", duration=msg.log_time / 1e9)
        rec.set_time("wall_time", timestamp=msg.publish_time / 1e9)
        rec.set_time("trial", sequence=self.trial_of(msg))
        d = msg.data
        topic = msg.topic
        if not isinstance(d, dict):
            self.skipped[topic] = self.skipped.get(topic, 0) + 1
            return
        if topic == TF_TOPIC:
            self._transforms(d.get("transforms") or [])
        elif topic.startswith(POSE_TOPIC_PREFIX):
            name = topic[len(POSE_TOPIC_PREFIX) :]
            entity = OBJECT_FRAMES.get(name, f"world/pose/{name}")
            self._pose(
                entity,
                pose_from_foxglove(d.get("pose") or {}),
                axes=entity.startswith("world/pose/"),
            )
        elif msg.schema == "foxglove.CompressedImage":
            import base64

            camera = topic.strip("/").split("/")[1] if topic.count("/") >= 2 else "image"
            fmt = str(d.get("format", "png")).lower()
            media = "image/jpeg" if fmt in ("jpeg", "jpg") else f"image/{fmt}"
            rec.log(
                f"cameras/{camera}",
                rr.EncodedImage(contents=base64.b64decode(d.get("data", "")), media_type=media),
            )
        elif topic == FT_TOPIC:
            for name in ("force", "torque", "residual_force", "residual_torque"):
                values = d.get(name)
                if values:
                    self._series_style(name)
                for axis, v in zip("xyz", values or [], strict=False):
                    self._scalar(f"ft/{name}/{axis}", v)
            if d.get("collision"):
                rec.log("fsm", rr.TextLog("F/T collision", level=rr.TextLogLevel.WARN))
        elif topic == GRIPPER_TOPIC:
            self._scalar("gripper/gap", d.get("gap"))
            self._scalar("gripper/command", d.get("command"))
        elif topic == JOINTS_TOPIC:
            positions = d.get("positions") or []
            names = d.get("names") or [f"joint{i + 1}" for i in range(len(positions))]
            for name, v in zip(names, positions, strict=False):
                self._scalar(f"joints/{name}", v)
        elif topic == STATE_TOPIC:
            ok = d.get("event") == "ok"
            text = (
                f"trial {d.get('trial')}: {d.get('state')} --{d.get('event')}--> "
                f"{d.get('next_state')}"
            )
            level = rr.TextLogLevel.INFO if ok else rr.TextLogLevel.WARN
            rec.log("fsm", rr.TextLog(text, level=level))
        elif topic == PLAN_TOPIC:
            status = d.get("status")
            level = rr.TextLogLevel.INFO if status == "ok" else rr.TextLogLevel.WARN
            extra = f" in {d['planning_s']:.3f} s" if isinstance(d.get("planning_s"), float) else ""
            rec.log(
                "plan", rr.TextLog(f"trial {d.get('trial')}: plan {status}{extra}", level=level)
            )
        elif topic == TRIAL_TOPIC:
            self._trial(d)
        elif topic == TEXT_TOPIC:
            level = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}
            rec.log(
                "log",
                rr.TextLog(str(d.get("message", "")), level=level.get(d.get("level"), "INFO")),
            )
        else:
            self.skipped[topic] = self.skipped.get(topic, 0) + 1

    def _scalar(self, entity: str, value: Any) -> None:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            self.rec.log(entity, self.rr.Scalars(float(value)))

    def _pose(self, entity: str, pose: Pose, axes: bool = False) -> None:
        rr = self.rr
        self.rec.log(
            entity,
            rr.Transform3D(
                translation=np.asarray(pose.position, dtype=float),
                quaternion=rr.Quaternion(xyzw=_xyzw(pose)),
            ),
        )
        if axes:
            self.rec.log(entity, rr.TransformAxes3D(AXIS_LENGTH))

    def _transforms(self, transforms: list[dict]) -> None:
        links = []
        for tf in transforms:
            child = str(tf.get("child_frame_id", ""))
            if not child:
                continue
            pose = pose_from_foxglove(tf)
            if child in OBJECT_FRAMES:
                self._pose(OBJECT_FRAMES[child], pose)
            else:
                entity = "world/robot/" + child.replace("/", "_")
                self._pose(entity, pose, axes=True)
                links.append(np.asarray(pose.position, dtype=float))
        if len(links) >= 2:
            self.rec.log(
                "world/robot/skeleton",
                self.rr.LineStrips3D([np.array(links)], colors=[[150, 150, 150]]),
            )

    def _trial(self, d: dict) -> None:
        rr, rec = self.rr, self.rec
        outcome = d.get("outcome")
        if outcome in self.counts:
            self.counts[outcome] += 1
        for k, n in self.counts.items():
            rec.log(f"counts/{k}", rr.Scalars(float(n)))
        level = {"s": rr.TextLogLevel.INFO, "ignored": rr.TextLogLevel.DEBUG}.get(
            outcome, rr.TextLogLevel.WARN
        )
        dv = d.get("density_value")
        dv_text = f", density {dv:.3g}" if isinstance(dv, (int, float)) else ""
        rec.log(
            "trials",
            rr.TextLog(
                f"trial {d.get('trial')}: {outcome} ({d.get('reason')}){dv_text}", level=level
            ),
        )
        for name, entity in (
            ("object_to_world_true", "world/object/true"),
            ("object_to_world_estimated", "world/object/estimated"),
            ("grasp_in_world", "world/grasp"),
        ):
            value = d.get(name)
            if isinstance(value, dict):
                try:
                    self._pose(entity, Pose.from_dict(value))
                except (KeyError, ValueError):
                    pass


def replay(
    log_path: str | Path,
    out: str | Path | None = None,
    *,
    spawn: bool = False,
    mesh: bool = True,
) -> ReplaySummary:
    """Convert a graspexp MCAP log to Rerun: write `out` (.rrd; written to a temporary file and
    renamed when complete) and/or spawn a viewer. With neither, out = LOG with suffix .rrd.

    mesh: draw the object's mesh when graspexp.objects can load the header's object.
    LogError for a missing, non-MCAP or non-graspexp log (one without a run header).
    """
    import rerun as rr

    log_path = Path(log_path)
    info = scan(log_path)
    if info.header is None:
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
    rec.send_recording_name(f"{info.header.get('object', '?')} {info.header.get('mode', '')}")
    starts = sorted((round(float(t.get("t_start_s", 0.0)) * 1e9), t["trial"]) for t in info.trials)
    conv = _Converter(rec, info.header, starts)
    object_mesh = _object_mesh(info.header) if mesh else None
    conv.static_scene(object_mesh)
    summary = ReplaySummary(trials=len(info.trials), out=out, damage=info.damage)
    if mesh and object_mesh is None:
        summary.notes.append(f"no mesh for object {info.header.get('object')!r}: drawing axes")
    try:
        for msg in read_messages(log_path):
            conv.message(msg)
            summary.messages += 1
        rec.flush()
    except BaseException:
        rec.disconnect()
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    if tmp is not None:
        os.replace(tmp, out)
    summary.skipped = conv.skipped
    return summary
