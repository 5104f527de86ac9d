"""Counts, rates and the paper's Figure 15 table, computed from trial records.

Trial records are records.TrialRecord (outcome s, e_r, e_p or ignored; reason; mode initial,
empirical, best_achievable or discriminative, the one row the paper has no counts for). Rates
follow the paper: r_rp = s / (s + e_r + e_p) (eq. 17) and r_r = s / (s + e_r) (eq. 18).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass

from graspexp.records import MODES, TrialRecord

ROW_TITLES = {
    "initial": "initial densities",
    "empirical": "empirical densities",
    "best_achievable": "best achievable grasp",
    "discriminative": "discriminative model",
}

#: Figure 15 of Detry et al.: (s, e_r, e_p) per object and row. Rates derive from them.
PAPER_COUNTS: dict[str, dict[str, tuple[int, int, int]]] = {
    "pan": {
        "initial": (200, 370, 1631),
        "empirical": (100, 86, 114),
        "best_achievable": (75, 39, 24),
    },
    "knife": {
        "initial": (100, 131, 751),
        "empirical": (100, 153, 157),
        "best_achievable": (63, 71, 89),
    },
    "basket": {
        "initial": (151, 173, 1121),
        "empirical": (100, 62, 77),
        "best_achievable": (64, 26, 22),
    },
}


def rate(numerator: int, denominator: int) -> float | None:
    """numerator / denominator, or None when nothing was counted."""
    return numerator / denominator if denominator else None


@dataclass(frozen=True)
class Counts:
    """The paper's statistics for one set of trials."""

    s: int = 0
    e_r: int = 0
    e_p: int = 0
    ignored: int = 0

    @property
    def r_rp(self) -> float | None:
        """Success rate of the grasps suggested by the density (eq. 17)."""
        return rate(self.s, self.s + self.e_r + self.e_p)

    @property
    def r_r(self) -> float | None:
        """Success rate of the grasps physically executed by the robot (eq. 18)."""
        return rate(self.s, self.s + self.e_r)

    @property
    def counted(self) -> int:
        return self.s + self.e_r + self.e_p

    @classmethod
    def of(cls, records: Iterable[TrialRecord]) -> Counts:
        c = Counter(r.outcome for r in records)
        return cls(c["s"], c["e_r"], c["e_p"], c["ignored"])

    def as_dict(self) -> dict:
        return {
            "s": self.s,
            "e_r": self.e_r,
            "e_p": self.e_p,
            "ignored": self.ignored,
            "r_rp": self.r_rp,
            "r_r": self.r_r,
        }


def paper_counts(obj: str, row: str) -> Counts | None:
    """The paper's Figure 15 counts for an object and row, or None for other objects."""
    triple = PAPER_COUNTS.get(obj, {}).get(row)
    return Counts(*triple) if triple else None


def reasons(records: Iterable[TrialRecord], outcome: str | set[str]) -> dict[str, int]:
    """Counts by `reason` of the records whose outcome is in `outcome`."""
    wanted = {outcome} if isinstance(outcome, str) else set(outcome)
    c = Counter(r.reason for r in records if r.outcome in wanted)
    return dict(sorted(c.items()))


def summarize(records: list[TrialRecord]) -> dict:
    """The counts part of summary.json: s, e_r, e_p, ignored, reasons, rates, trials."""
    counts = Counts.of(records)
    return {
        **counts.as_dict(),
        "ignored_reasons": reasons(records, "ignored"),
        "error_reasons": reasons(records, {"e_r", "e_p"}),
        "trials": len(records),
    }


@dataclass(frozen=True)
class TableRow:
    """One row of the Figure 15 table: graspexp's counts beside the paper's."""

    object: str
    row: str
    counts: Counts
    paper: Counts | None

    def as_dict(self) -> dict:
        return {
            "object": self.object,
            "row": self.row,
            **{k: v for k, v in self.counts.as_dict().items() if k != "ignored"},
            "paper": None
            if self.paper is None
            else {k: v for k, v in self.paper.as_dict().items() if k != "ignored"},
        }


def table_rows(records_by_run: Iterable[tuple[str, str, list[TrialRecord]]]) -> list[TableRow]:
    """Rows from (object, mode, records) triples; runs of the same object and mode add up."""
    merged: dict[tuple[str, str], list[TrialRecord]] = {}
    for obj, mode, records in records_by_run:
        merged.setdefault((obj, mode), []).extend(records)

    def order(key):
        obj, mode = key
        known = list(PAPER_COUNTS)
        return (known.index(obj) if obj in known else len(known), obj, MODES.index(mode))

    return [
        TableRow(obj, mode, Counts.of(recs), paper_counts(obj, mode))
        for (obj, mode), recs in sorted(merged.items(), key=lambda kv: order(kv[0]))
    ]


def _fmt(x: float | int | None) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.3f}"
    return str(x)


def format_table(rows: list[TableRow], fmt: str = "markdown") -> str:
    """The Figure 15 table as markdown, csv or json."""
    if fmt == "json":
        return json.dumps([r.as_dict() for r in rows], indent=2) + "\n"
    keys = ("s", "e_r", "e_p", "r_rp", "r_r")
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["object", "row", *keys, *(f"paper_{k}" for k in keys)])
        for r in rows:
            ours = r.counts.as_dict()
            theirs = r.paper.as_dict() if r.paper else {}
            w.writerow(
                [r.object, r.row, *(ours[k] for k in keys), *(theirs.get(k, "") for k in keys)]
            )
        return buf.getvalue()
    if fmt != "markdown":
        raise ValueError(f"unknown table format {fmt!r}; expected markdown, csv or json")
    head = "| object | row | " + " | ".join(keys) + " | paper: " + " | ".join(keys) + " |"
    lines = [head, "|" + "---|" * (2 + 2 * len(keys))]
    for r in rows:
        ours = r.counts.as_dict()
        theirs = r.paper.as_dict() if r.paper else dict.fromkeys(keys)
        cells = [r.object, ROW_TITLES[r.row], *(_fmt(ours[k]) for k in keys)]
        cells += [_fmt(theirs[k]) for k in keys]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
