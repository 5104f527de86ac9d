"""The runs of a `graspexp reproduce` folder, read back from its files for the report.

A reproduce folder holds `<object>/<row>/trials.mcap` and `summary.json` per run (rows:
records.MODES) and the protocol's manifest, reproduce.json (written by graspexp.reproduce).
`reproduce --initial teacher` adds `teacher/<object>/<row>/`: `collect(out)` does not see them
(they are one level deeper); `collect(out / "teacher")` reads them (report_teacher.py).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from graspexp import experiment, report
from graspexp.errors import GraspexpError
from graspexp.log import scan
from graspexp.records import MODES, TrialRecord
from graspexp.report import Counts

MANIFEST = experiment.REPRODUCE_MANIFEST
"""The protocol's record in a reproduce folder (written by graspexp.reproduce)."""


@dataclass(frozen=True)
class RunData:
    """One run as the report sees it: the log's records, the run's summary.json and its log
    header (the run's identity, config and calibration errors)."""

    object: str
    row: str
    records: list[TrialRecord]
    summary: dict | None
    header: dict | None = None

    @property
    def counts(self) -> Counts:
        return Counts.of(self.records)


Runs = Mapping[str, Mapping[str, RunData]]
"""{object: {row: RunData}}, as `collect` returns them."""


def collect(out: str | Path) -> dict[str, dict[str, RunData]]:
    """The runs under `out`: {object: {row: RunData}}, objects in the paper's order first."""
    out = Path(out)
    if not out.is_dir():
        raise GraspexpError(f"{out}: no such folder")
    found: dict[str, dict[str, RunData]] = {}
    for obj_dir in sorted(p for p in out.iterdir() if p.is_dir()):
        for row in MODES:
            log = obj_dir / row / experiment.LOG_NAME
            if not log.is_file():
                continue
            s = scan(log)
            if s.header is None:
                raise GraspexpError(f"{log}: the log has no run header")
            if s.header.get("mode") != row:
                raise GraspexpError(f"{log}: a {s.header.get('mode')!r} run in the {row}/ folder")
            obj = str(s.header["object"])
            summary_path = obj_dir / row / experiment.SUMMARY_NAME
            summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
            found.setdefault(obj, {})[row] = RunData(obj, row, s.trials, summary, s.header)
    if not found:
        raise GraspexpError(f"{out}: no run logs (OBJECT/{{{','.join(MODES)}}}/trials.mcap)")
    known = list(report.PAPER_COUNTS)
    order = sorted(found, key=lambda o: (known.index(o) if o in known else len(known), o))
    return {o: found[o] for o in order}


def read_summary(run_dir: Path) -> dict | None:
    """A run folder's summary.json, None when it has none (or a damaged one)."""
    path = run_dir / experiment.SUMMARY_NAME
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except json.JSONDecodeError:
        return None


def run_successes(run_dir: Path) -> int | None:
    """Successes of a finished run (from its summary), None when it has not finished."""
    summary = read_summary(run_dir)
    return None if summary is None else int(summary["s"])


def run_finished(run_dir: Path, key: str, quota: int) -> bool:
    """A run is finished when its summary (written when the run ends) has this quota."""
    summary = read_summary(run_dir)
    return summary is not None and (summary.get("quota") or {}).get(key) == quota


def read_manifest(out: str | Path) -> dict | None:
    """The folder's manifest (reproduce.json), None when it has none."""
    path = Path(out) / MANIFEST
    return json.loads(path.read_text()) if path.is_file() else None
