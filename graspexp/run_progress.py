"""A run's progress bar on the terminal: the quota met so far, the running counts and rates;
and a spinner for the slow steps before a run (`step_progress`)."""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    SpinnerColumn,
    TextColumn,
    TimeElapsedColumn,
)

from graspexp import report
from graspexp.records import TrialRecord


class RunProgress:
    """A rich progress bar with the running counts and rates (quiet when not on a terminal)."""

    def __init__(
        self, title: str, quota: int, successes: bool, records: list[TrialRecord], enabled: bool
    ):
        """title: the bar's label; quota: successes (`successes` true) or counted trials to
        reach; records: the trials already logged (a resumed run)."""
        self.quota, self.successes = quota, successes
        self.counts = report.Counts.of(records)
        self.t0 = time.perf_counter()
        self.new = 0
        self.bar = None
        if enabled:
            self.bar = Progress(
                TextColumn(title),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.description}"),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=False,
            )
            self.bar.start()
            self.task = self.bar.add_task(self._text(), total=quota, completed=self._done())

    def _done(self) -> int:
        c = self.counts
        return c.s if self.successes else c.counted

    def _text(self) -> str:
        c = self.counts

        def f(x):
            return "–" if x is None else f"{x:.2f}"

        rate = self.new / max(time.perf_counter() - self.t0, 1e-9)
        return (
            f"s {c.s} e_r {c.e_r} e_p {c.e_p} ignored {c.ignored}  "
            f"r_rp {f(c.r_rp)} r_r {f(c.r_r)}  {rate:.2f} trials/s"
        )

    def update(self, record: TrialRecord) -> None:
        o = record.outcome
        c = self.counts
        self.counts = report.Counts(
            c.s + (o == "s"), c.e_r + (o == "e_r"), c.e_p + (o == "e_p"),
            c.ignored + (o == "ignored"),
        )  # fmt: skip
        self.new += 1
        if self.bar is not None:
            self.bar.update(self.task, completed=min(self._done(), self.quota),
                            description=self._text())  # fmt: skip

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


@contextmanager
def step_progress(label: str, enabled: bool | None = None, limit_s: float | None = None):
    """A spinner with the elapsed time (and the limit, `limit_s` seconds) beside `label` on
    stderr while the block runs: a step of seconds to minutes (a convex decomposition, a
    visual model). `enabled` None: only when stderr is a terminal."""
    if not (sys.stderr.isatty() if enabled is None else enabled):
        yield
        return
    limit = "" if limit_s is None else f" (limit {limit_s:.0f} s)"
    bar = Progress(
        SpinnerColumn(),
        TextColumn(label + limit),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=False,
    )
    bar.add_task(label, total=None)
    with bar:
        yield
