"""MCAP run log (graspexp/log/) to a Rerun recording: `graspexp replay LOG.mcap`.

The entities are listed in graspexp/replay_converter.py (the conversion of each channel);
graspexp/replay_columns.py batches the sends. Timelines: `sim_time` (the log's run clock of
simulated time, seconds), `wall_time` (when each message was recorded) and `trial` (trial
index).

How: the log is read once, one trial at a time (a trial's messages precede its record on
/graspexp/trial, see graspexp/log/), so that messages without a `trial` field get the index of
the record that closes their block. Rows are buffered in log order and sent with `send_columns`
whenever a buffer holds `chunk_rows` rows, so memory stays bounded on logs of any length.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspexp.errors import GraspexpError, LogError
from graspexp.log import TRIAL_TOPIC, LogMessage, read_messages, read_trial_slice, scan
from graspexp.objects import load_object
from graspexp.replay_columns import CHUNK_ROWS
from graspexp.replay_converter import Converter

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
        return load_object(name).mesh
    except (ImportError, GraspexpError, AttributeError, OSError, ValueError):
        return None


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
    converter: Converter,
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
    conv = Converter(rec, header, chunk_rows)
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
