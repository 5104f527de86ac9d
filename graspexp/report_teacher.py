"""The report's comparison of vision- and teacher-initialised learning (`reproduce --initial
teacher`): what §6.1 of the paper could only say qualitatively, measured.

A reproduce folder's own rows learn from the vision density; its `teacher/` folder holds the
same protocol's initial and empirical rows learned from the teacher's density (graspexp.reproduce).
For each object and each of the two, from the logs: trials (every trial of the row, ignored ones
included: the robot's time), successes, trials per success = trials / successes with the
interval that the 95% Wilson interval of successes / trials gives, and r_rp (eq. 17) and r_r
(eq. 18) with their 95% Wilson intervals. The learning that needed fewer trials per success in
its initial row learned faster; the sentence says so, and whether the intervals of successes
per trial are apart (a difference beyond chance) or overlap.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from graspexp import experiment, report
from graspexp.findings import num, wilson
from graspexp.report_format import ci_text, table_md
from graspexp.run_data import RunData, Runs, collect

__all__ = [
    "INITIALISED_BY",
    "Learning",
    "faster_sentence",
    "learnings",
    "teacher_runs",
    "teacher_section",
]

INITIALISED_BY = ("vision", "teacher")
ROWS = ("initial", "empirical")


@dataclass(frozen=True)
class Learning:
    """One row of one learning (vision- or teacher-initialised) as the comparison reads it."""

    object: str
    initialised_by: str
    row: str
    trials: int
    counts: report.Counts

    @property
    def trials_per_success(self) -> float | None:
        """trials / successes; None without a success."""
        return self.trials / self.counts.s if self.counts.s else None

    @property
    def success_interval(self) -> tuple[float, float] | None:
        """The 95% Wilson interval of successes / trials."""
        return wilson(self.counts.s, self.trials)

    @classmethod
    def of(cls, initialised_by: str, rd: RunData) -> Learning:
        return cls(rd.object, initialised_by, rd.row, len(rd.records), rd.counts)


def learnings(vision: Runs, teacher: Runs) -> dict[str, dict[str, dict[str, Learning]]]:
    """{object: {"vision" | "teacher": {row: Learning}}} for the initial and empirical rows
    run; objects of either, the vision rows' order first."""
    objs = list(vision) + [o for o in teacher if o not in vision]
    out: dict[str, dict[str, dict[str, Learning]]] = {}
    for obj in objs:
        out[obj] = {
            by: {row: Learning.of(by, runs[obj][row]) for row in ROWS if row in runs.get(obj, {})}
            for by, runs in (("vision", vision), ("teacher", teacher))
        }
    return out


def _tps_text(lr: Learning) -> str:
    """Trials per success with its interval (from successes / trials' Wilson interval)."""
    if lr.trials_per_success is None:
        return "–"
    lo, hi = lr.success_interval
    high = "∞" if lo == 0 else f"{1 / lo:.2f}"
    return f"{lr.trials_per_success:.2f} [{1 / hi:.2f}, {high}]"


def _rate_text(k: int, n: int) -> str:
    return "–" if not n else f"{num(k / n)} {ci_text(k, n)}"


def faster_sentence(obj: str, by: Mapping[str, Mapping[str, Learning]]) -> str:
    """Which learning of `obj` learned faster (fewer trials per success in its initial row),
    from the numbers, and how their empirical densities did."""
    v, t = (by.get(k, {}).get("initial") for k in INITIALISED_BY)
    if v is None or t is None:
        lacking = " and ".join(k for k, lr in zip(INITIALISED_BY, (v, t), strict=True)
                               if lr is None)  # fmt: skip
        return f"{obj}: no comparison: the {lacking}-initialised learning has no initial row."
    if v.counts.s == 0 and t.counts.s == 0:
        return (f"{obj}: neither learning had a success ({v.trials} trials from vision, "
                f"{t.trials} from the teacher): no speed to compare.")  # fmt: skip
    if v.counts.s == 0 or t.counts.s == 0:
        fast, slow = (t, v) if v.counts.s == 0 else (v, t)
        text = (
            f"{obj}: the {fast.initialised_by}-initialised learning learned faster: "
            f"{fast.trials_per_success:.2f} trials per success, while the "
            f"{slow.initialised_by}-initialised one had no success in {slow.trials} trials"
        )
        return text + _empirical_clause(by) + "."
    if v.trials_per_success == t.trials_per_success:
        head = (f"{obj}: both learned equally fast, {v.trials_per_success:.2f} trials per "
                "success")  # fmt: skip
    else:
        fast, slow = (v, t) if v.trials_per_success < t.trials_per_success else (t, v)
        wf, ws = fast.success_interval, slow.success_interval
        apart = wf[0] > ws[1]
        head = (f"{obj}: the {fast.initialised_by}-initialised learning learned faster: "
                f"{fast.trials_per_success:.2f} trials per success against "
                f"{slow.trials_per_success:.2f} from {slow.initialised_by} (a ratio of "
                f"{slow.trials_per_success / fast.trials_per_success:.2f}), "
                + ("a difference beyond chance (the 95% intervals of successes per trial are "
                   "apart)" if apart else "within chance (the 95% intervals of successes per "
                   "trial overlap)"))  # fmt: skip
    return head + _empirical_clause(by) + "."


def _empirical_clause(by: Mapping[str, Mapping[str, Learning]]) -> str:
    v, t = (by.get(k, {}).get("empirical") for k in INITIALISED_BY)
    if v is None or t is None:
        return ""
    return (f"; the empirical density learned from the teacher has r_rp "
            f"{_rate_text(t.counts.s, t.counts.counted)} against vision's "
            f"{_rate_text(v.counts.s, v.counts.counted)}")  # fmt: skip


def teacher_runs(out: Path) -> Runs:
    """The teacher-initialised runs of a reproduce folder ({object: {row: RunData}} of its
    teacher folder), {} when it has none."""
    folder = Path(out) / experiment.TEACHER_DIR
    if not (folder.is_dir() and any(folder.glob(f"*/*/{experiment.LOG_NAME}"))):
        return {}
    return collect(folder)


def teacher_section(out: Path, vision: Runs, teacher: Runs, manifest: Mapping | None) -> list[str]:
    """The section "Vision- and teacher-initialised learning" of a reproduce folder with a
    teacher (`teacher` its runs, teacher_runs; manifest `initial: teacher`), nothing otherwise:
    the table of the rows and one sentence per object."""
    if not teacher and (manifest or {}).get("initial") != "teacher":
        return []
    L = ["## Vision- and teacher-initialised learning", ""]
    grasps = (manifest or {}).get("teacher") or {}
    made = "; ".join(f"{o}: {g['grasps']} grasps, seed {g['seed']}" for o, g in grasps.items())
    L.append("The same protocol (quotas, row seeds) learned twice per object: from the vision "
             "density (the rows above) and from the teacher's, antipodal grasps sampled on the "
             "object's mesh (graspexp/teacher.py; `teacher/` in this folder"
             + (f"; {made}" if made else "") + "). Trials per success: the row's trials "
             "(ignored ones included) / its successes, with the interval that the 95% Wilson "
             "interval of successes per trial gives; r_rp and r_r with their 95% Wilson "
             "intervals. The learning that needs fewer trials per success in its initial row "
             "learns faster.")  # fmt: skip
    L.append("")
    by_obj = learnings(vision, teacher)
    body = []
    for obj, by in by_obj.items():
        for who in INITIALISED_BY:
            for row in ROWS:
                lr = by[who].get(row)
                if lr is None:
                    body.append([obj, who, report.ROW_TITLES[row], "–", "–", "–", "–", "–"])
                    continue
                c = lr.counts
                body.append([obj, who, report.ROW_TITLES[row], str(lr.trials), str(c.s),
                             _tps_text(lr), _rate_text(c.s, c.counted),
                             _rate_text(c.s, c.s + c.e_r)])  # fmt: skip
    L += table_md(["object", "initialised by", "row", "trials", "successes",
                   "trials per success [95%]", "r_rp [95%]", "r_r [95%]"], body)  # fmt: skip
    L.append("")
    L += [f"- {faster_sentence(obj, by)}" for obj, by in by_obj.items()]
    L.append("")
    return L
