"""Reading a log back: tolerantly (stopping at the first damaged byte, keeping what precedes it)
or, for a complete file, a slice of its trials through the MCAP summary's indexes."""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson
from mcap.exceptions import EndOfFile
from mcap.reader import SeekingReader
from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from graspexp.errors import LogError
from graspexp.log.encoding import _decode_header
from graspexp.log.schema import MAGIC, PROFILE, RESUME_METADATA, RUN_METADATA, TRIAL_TOPIC
from graspexp.records import RecordError, TrialRecord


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
    trials: list[TrialRecord]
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
        if self.size < len(MAGIC):
            self.damage = "file ends inside the MCAP magic"
            return
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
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
                if isinstance(rec, Header):
                    self.profile = rec.profile
                    if rec.profile != PROFILE:
                        raise LogError(
                            f"{self.path}: not a graspexp log (MCAP profile {rec.profile!r})"
                        )
                elif self.profile is None:
                    raise LogError(f"{self.path}: MCAP file without a header record")
                elif isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Metadata):
                    yield ("meta", rec.name, dict(rec.metadata))
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        self.damage = f"message on unknown channel {rec.channel_id}"
                        return
                    sc = schemas.get(ch.schema_id)
                    yield ("msg", ch, (sc, rec))
                elif isinstance(rec, DataEnd):
                    self.finished = True
                elif isinstance(rec, Footer):
                    self.finished = True


def _decode(ch: Any, rec: Any) -> Any:
    if ch.message_encoding == "json":
        try:
            return orjson.loads(rec.data)
        except orjson.JSONDecodeError:  # JSON that orjson refuses (NaN literals of other
            return json.loads(rec.data)  # writers); json.loads raises ValueError if bad
    return bytes(rec.data)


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
    trials: dict[int, TrialRecord] = {}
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
            if idx not in trials:
                try:
                    trials[idx] = TrialRecord.from_json(rec)
                except RecordError as exc:
                    raise LogError(f"{reader.path}: trial {idx}: {exc}") from None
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


def read_trials(path: str | Path) -> list[TrialRecord]:
    """The complete trial records of a log (possibly damaged), sorted by trial index, each index
    once. LogError for a missing, non-MCAP or foreign file."""
    return scan(path).trials


def read_header(path: str | Path) -> dict | None:
    """The run header of a log (None if the file ends before it)."""
    return scan(path).header
