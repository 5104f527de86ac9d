"""RunLog: the crash-safe writer of a run's log, which can resume a log that a killed run left.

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

import json
import operator
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import orjson
from mcap.records import Message
from mcap.writer import CompressionType, Writer

import graspexp
from graspexp.errors import LogError
from graspexp.log.encoding import (
    _ORJSON_OPTIONS,
    _dumps,
    _encode_header,
    _json_default,
    foxglove_time,
    to_json_value,
)
from graspexp.log.reader import _Reader, scan
from graspexp.log.schema import (
    FORMAT,
    PROFILE,
    RESUME_METADATA,
    RUN_METADATA,
    SCHEMAS,
    TRIAL_GAP_NS,
    TRIAL_TOPIC,
    schema_for_topic,
)
from graspexp.log.trial_log import TrialLog
from graspexp.records import MODES, TrialRecord


class RunLog:
    """The MCAP log of one run. A context manager; `close()` writes the summary and footer.

    path: the .mcap file. header: the run header: must hold `object`, `mode` and `seed`;
    `workers` (default 1) and `config` (default {}) are usual; any JSON-able value is allowed.
    graspexp_version, created (UTC ISO time) and format are added.
    resume: continue an existing log (see graspexp.log.writer); the stored header is kept,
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
        self._trials: dict[int, TrialRecord] = {}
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
        self._writer = Writer(
            self._file, chunk_size=self._chunk_size, compression=self._compression
        )
        self._writer.start(profile=PROFILE, library=f"graspexp {graspexp.__version__}")

    def _resume(self, session: dict, must_match: Sequence[str]) -> None:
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
        keep = {t.trial: t for t in old.trials}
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
            assert isinstance(rec, Message)
            if ch.topic == TRIAL_TOPIC:
                idx = json.loads(rec.data)["trial"]
                if idx in seen or idx not in keep:
                    continue
                seen.add(idx)
                self._trials[idx] = keep[idx]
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
    def trials(self) -> list[TrialRecord]:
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

    def write_trial(self, trial_log: TrialLog, record: TrialRecord) -> TrialRecord:
        """Write one trial's messages and its record, then end the chunk and flush.

        The record is stored as trial trial_log.trial (which must not be logged yet), with
        `sim_s` at least its latest message time and `t_start_s` the run clock. Returns the
        record as stored. LogError for a duplicate index.
        """
        if self._closed:
            raise ValueError(f"{self.path}: log is closed")
        idx = trial_log.trial
        if idx in self._trials:
            raise LogError(f"{self.path}: trial {idx} is already logged")
        sim_s = max(float(record.sim_s), trial_log.duration)
        start = self._clock_ns
        rec = replace(record, trial=idx, sim_s=sim_s, t_start_s=start / 1e9)
        add = self._writer.add_message
        topics = self._topics
        for topic, t, wall_ns, payload in sorted(trial_log.messages, key=_MESSAGE_TIME):
            log_time = start + round(t * 1e9)
            cid, kind = topics.get(topic) or self._topic(topic)
            if kind:
                payload = _stamped(payload, log_time, kind)
            add(cid, log_time, orjson.dumps(payload, _json_default, _ORJSON_OPTIONS), wall_ns)
        end = start + round(sim_s * 1e9)
        add(self._topic(TRIAL_TOPIC)[0], end, _dumps(rec.to_json()), time.time_ns())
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
