"""Batching of Rerun sends for `graspexp replay`: rows buffered in log order and sent with
`RecordingStream.send_columns` (one chunk per entity and batch) on the three timelines
`sim_time` (simulated seconds), `wall_time` (when the message was recorded) and `trial`.

A buffer holds `chunk_rows` rows at most, so memory stays bounded on logs of any length.
"""

from __future__ import annotations

from typing import Any

import numpy as np

CHUNK_ROWS = 4096
"""Rows an entity buffers before they are sent as one Rerun chunk."""

TABLE_KINDS = ("scalars", "links")
"""Kinds of row for a tuple of entities (see `Columns`); the others are for one entity."""

Time = tuple[int, int, int]
"""A row's times: sim_time ns, wall_time UNIX ns, trial index."""


def _unit_xyzw(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) (x, y, z, w); an all-zero one is the identity."""
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    unit = q / np.where(norm > 0.0, norm, 1.0)
    return np.where(norm > 0.0, unit, np.array([0.0, 0.0, 0.0, 1.0]))


class _Rows:
    """The rows of one buffer awaiting send_columns, in log order: times and one value a row."""

    __slots__ = ("times", "values")

    def __init__(self) -> None:
        self.times: list[Time] = []
        self.values: list[Any] = []


class Columns:
    """Column buffers sent with `RecordingStream.send_columns`, one per (kind, target).

    Entity kinds (target: one entity): "scalar" (float), "transform" ((tx, ty, tz, qx, qy, qz,
    qw), sent as Transform3D translation + unit quaternion; an all-zero quaternion is the
    identity, as in graspexp.log.pose_from_foxglove), "strip" ((k, 3) points: one line strip per
    row) and "text" ((text, level)). Table kinds (target: a tuple of entities, one row of a
    high-rate message feeding them all): "scalars" (one float or None per entity; None is no row
    for it) and "links" (7 floats per link entity, as "transform"; with two links or more, the
    strip of their origins on world/robot/skeleton).
    """

    def __init__(self, rec: Any, chunk_rows: int = CHUNK_ROWS) -> None:
        import rerun as rr

        self.rr = rr
        self.rec = rec
        self.chunk_rows = max(1, int(chunk_rows))
        self._rows: dict[tuple[str, str], _Rows] = {}
        self._tables: dict[tuple[str, tuple[str, ...]], _Rows] = {}
        """Table buffers apart from the entity ones: `flush` sends the entity ones first."""
        self.sent_rows = 0

    def add(self, kind: str, target: str | tuple[str, ...], time: Time, value: Any) -> None:
        """Buffer one row of `kind` for `target` (an entity, or a tuple of them for the table
        kinds); a full buffer is sent at once."""
        buffers: dict[Any, _Rows] = self._tables if kind in TABLE_KINDS else self._rows
        rows = buffers.get((kind, target))
        if rows is None:
            rows = buffers[(kind, target)] = _Rows()
        rows.times.append(time)
        rows.values.append(value)
        if len(rows.times) >= self.chunk_rows:
            self._send(kind, target, rows)

    def flush(self) -> None:
        """Send every buffered row: the entity buffers, then the tables, each in first-use order."""
        for buffers in (self._rows, self._tables):
            for (kind, target), rows in buffers.items():
                if rows.times:
                    self._send(kind, target, rows)

    def send_now(self, entity: str, time: Time, columns: Any) -> None:
        """Send one row of ready-made `columns` at `time`, bypassing the buffers."""
        self._emit(entity, np.array([time], dtype=np.int64), columns)

    def _send(self, kind: str, target: Any, rows: _Rows) -> None:
        times = np.array(rows.times, dtype=np.int64).reshape(-1, 3)
        if kind in TABLE_KINDS:
            self._send_table(kind, target, times, rows.values)
        else:
            self._emit(target, times, self._entity_columns(kind, rows.values))
        rows.times = []
        rows.values = []

    def _entity_columns(self, kind: str, values: list) -> Any:
        """The Rerun columns of one entity's rows of an entity kind."""
        rr = self.rr
        if kind == "scalar":
            return rr.Scalars.columns(scalars=np.array(values, dtype=np.float64))
        if kind == "transform":
            tq = np.array(values, dtype=np.float64).reshape(-1, 7)
            return rr.Transform3D.columns(translation=tq[:, :3], quaternion=_unit_xyzw(tq[:, 3:]))
        if kind == "strip":
            same = len({len(v) for v in values}) == 1  # one (n, k, 3) array converts fastest
            return rr.LineStrips3D.columns(strips=np.stack(values) if same else values)
        if kind == "text":
            return rr.TextLog.columns(text=[v[0] for v in values], level=[v[1] for v in values])
        raise ValueError(f"unknown column kind {kind!r}")  # pragma: no cover - see the class doc

    def _send_table(
        self, kind: str, entities: tuple[str, ...], times: np.ndarray, values: list
    ) -> None:
        """A table's rows (times (n, 3)) split into one send per entity."""
        rr = self.rr
        n, k = len(times), len(entities)
        if kind == "scalars":
            table = np.array(values, dtype=np.float64).reshape(n, k)  # None: NaN
            for j, entity in enumerate(entities):
                ok = ~np.isnan(table[:, j])
                if ok.all():
                    self._emit(entity, times, rr.Scalars.columns(scalars=table[:, j]))
                elif ok.any():
                    self._emit(entity, times[ok], rr.Scalars.columns(scalars=table[ok, j]))
        elif kind == "links":
            tq = np.array(values, dtype=np.float64).reshape(n, k, 7)
            q = _unit_xyzw(tq[:, :, 3:])
            for j, entity in enumerate(entities):
                columns = rr.Transform3D.columns(translation=tq[:, j, :3], quaternion=q[:, j])
                self._emit(entity, times, columns)
            if k >= 2:
                strips = rr.LineStrips3D.columns(strips=tq[:, :, :3])
                self._emit("world/robot/skeleton", times, strips)
        else:  # pragma: no cover - see the class doc
            raise ValueError(f"unknown table kind {kind!r}")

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
