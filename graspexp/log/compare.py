"""Whether two logs hold the same trials: every message of every trial, wall-clock fields aside.

A refactor must not change a single trial, and a seed with a worker count fixes every trial:
both are checked by comparing logs. Trials are matched by (worker, worker_trial), not by their
place in the file: with several workers the main process logs trials in the order they finish,
which depends on the machine's load, and so do the run clock (`t_start_s`, message times) and
the log's numbering (`trial`). What is compared of each trial: its messages, in order, each as
(topic, schema, time since the trial's start in ns, payload) with foxglove timestamps made
relative to the trial's start too and the wall-clock fields left out (`WALL_CLOCK_FIELDS`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import orjson

from graspexp.log.reader import read_messages
from graspexp.log.schema import PLAN_TOPIC, TRIAL_TOPIC

#: Per topic, the payload fields that hold wall-clock times (a path of keys each), and those
#: that hold the log's numbering or run clock (which follow the order trials finish in).
WALL_CLOCK_FIELDS: dict[str, tuple[tuple[str, ...], ...]] = {
    TRIAL_TOPIC: (("wall_s",), ("timing",), ("plan", "planning_s")),
    PLAN_TOPIC: (("planning_s",),),
}
ORDER_FIELDS = (("trial",), ("t_start_s",))


@dataclass(frozen=True)
class TrialMessages:
    """One trial of a log: its key (worker, worker_trial) and its comparable messages, each
    (topic, schema, ns since the trial's start, payload)."""

    key: tuple[int, int]
    messages: tuple[tuple[str, str, int, Any], ...]

    def digest(self) -> str:
        """sha256 of the trial's comparable messages (canonical JSON)."""
        h = hashlib.sha256()
        for m in self.messages:
            h.update(orjson.dumps(m, option=orjson.OPT_SORT_KEYS))
        return h.hexdigest()


def _without(payload: Any, paths) -> Any:
    if not isinstance(payload, dict):
        return payload
    out = dict(payload)
    for path in paths:
        node = out
        for key in path[:-1]:
            child = node.get(key)
            if not isinstance(child, dict):
                break
            node[key] = child = dict(child)
            node = child
        else:
            node.pop(path[-1], None)
    return out


def _relative(value: Any, start_ns: int) -> Any:
    """The payload with every foxglove time {sec, nsec} replaced by ns since start_ns."""
    if isinstance(value, dict):
        if value.keys() == {"sec", "nsec"}:
            return value["sec"] * 1_000_000_000 + value["nsec"] - start_ns
        return {k: _relative(v, start_ns) for k, v in value.items()}
    if isinstance(value, list):
        return [_relative(v, start_ns) for v in value]
    return value


def log_trials(path: str | Path) -> Iterator[TrialMessages]:
    """The complete trials of a log, in file order (a trial's messages precede its record)."""
    block = []
    for msg in read_messages(path):
        block.append(msg)
        if msg.topic != TRIAL_TOPIC:
            continue
        record = msg.data
        start = round(float(record["t_start_s"]) * 1e9)
        skip = ORDER_FIELDS
        out = []
        for m in block:
            data = _without(m.data, WALL_CLOCK_FIELDS.get(m.topic, ()) + skip)
            out.append((m.topic, m.schema, m.log_time - start, _relative(data, start)))
        key = (int(record.get("worker", 0)), int(record.get("worker_trial", record["trial"])))
        yield TrialMessages(key, tuple(out))
        block = []


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(a.keys() | b.keys()):
            if k not in a or k not in b:
                return f"{where}.{k}: only in {'the second' if k not in a else 'the first'}"
            if a[k] != b[k]:
                return _first_difference(a[k], b[k], f"{where}.{k}")
    if isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return _first_difference(x, y, f"{where}[{i}]")
    return f"{where}: {a!r:.80} != {b!r:.80}"


def diff_logs(a: str | Path, b: str | Path, limit: int = 10) -> tuple[int, list[str]]:
    """(trials compared, up to `limit` differences as lines) between two logs' trials."""
    first = {t.key: t for t in log_trials(a)}
    second = {t.key: t for t in log_trials(b)}
    diffs = []
    for key in sorted(first.keys() ^ second.keys()):
        diffs.append(f"worker {key[0]} trial {key[1]}: only in {a if key in first else b}")
    for key in sorted(first.keys() & second.keys()):
        ma, mb = first[key].messages, second[key].messages
        if ma == mb:
            continue
        if len(ma) != len(mb):
            diffs.append(f"worker {key[0]} trial {key[1]}: {len(ma)} messages != {len(mb)}")
            continue
        k = next(i for i, (x, y) in enumerate(zip(ma, mb, strict=True)) if x != y)
        what = _first_difference(ma[k], mb[k])
        diffs.append(f"worker {key[0]} trial {key[1]}, message {k} ({ma[k][0]}){what}")
    return len(first.keys() & second.keys()), diffs[:limit]
