"""The report of a `graspexp reproduce` folder: report.md, the Figure 15 tables and the figures.

`write_report(out)` computes everything from the folder's files — the run logs, the summaries
and reproduce.json, never the clock: `table.{md,csv,json}`, `figure16.png`,
`projections_<object>.png` and `report.md`, which states for each claim of §5.3 whether the
simulation reproduces it (verdicts by the rules of findings.claims), and where it does not,
the evidence from the logs (failure reasons, pose errors, resting poses, F/T contacts).
Regenerating the report from the same folder gives the same files byte for byte.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from graspexp import experiment, report
from graspexp.audit import audit_markdown, interventions_markdown, outcomes_markdown
from graspexp.density import GraspDensity
from graspexp.figures import figure16, projections_figure
from graspexp.findings import (
    FT_CONTACTS,
    NOT_REPRODUCED,
    PAPER_POSE_ERROR_MM,
    PARTLY,
    Claim,
    claims,
    ft_counts,
    num,
    pose_errors,
    wilson,
)
from graspexp.fsm import load_default
from graspexp.records import MODES, TrialRecord
from graspexp.report import TableRow
from graspexp.report_discriminative import discriminative_section
from graspexp.report_format import (
    ci_text,
    model_of,
    note_sources,
    pct,
    reasons_text,
    symmetries_of,
    table_md,
)
from graspexp.report_perception import (
    pose_distribution_section,
    pose_section,
    resting_finding,
    resting_section,
)
from graspexp.report_teacher import teacher_runs, teacher_section
from graspexp.run_data import MANIFEST, RunData, Runs, collect, read_manifest

REPORT = "report.md"


# --------------------------------------------------------------------------- writing the report


def write_report(out: str | Path, *, figures: bool = True) -> Path:
    """Write table.{md,csv,json}, figure16.png, projections_<object>.png and report.md in
    `out`, all from the logs, summaries and reproduce.json there; the report's path."""
    out = Path(out)
    runs = collect(out)
    manifest = read_manifest(out)
    rows = report.table_rows(
        (obj, row, rd.records) for obj, by in runs.items() for row, rd in by.items()
    )
    for fmt, name in (("markdown", "table.md"), ("csv", "table.csv"), ("json", "table.json")):
        (out / name).write_text(report.format_table(rows, fmt))
    counts = {obj: {row: rd.counts for row, rd in by.items()} for obj, by in runs.items()}
    models = note_sources(runs, {})
    pictures = _draw_figures(out, runs, rows, models) if figures else []
    text = _report_text(out, runs, rows, counts, manifest, pictures, models)
    path = out / REPORT
    path.write_text(text)
    return path


def _draw_figures(out: Path, runs: Runs, rows: Sequence[TableRow], models: dict) -> list:
    """Draw figure16.png and each object's projections_<object>.png (loading into `models` the
    objects drawn); their (caption, file name)s."""
    figure16(rows, out / "figure16.png")
    pictures = [("Figure 16: success rates, the paper (hatched) beside graspexp (solid)",
                 "figure16.png")]  # fmt: skip
    for obj in runs:
        dens = {}
        for kind in ("initial", "empirical"):
            p = experiment.density_path(out / obj, kind)
            if p.is_file():
                dens[kind] = GraspDensity.load(p)
        if not dens:
            continue
        model_of(obj, models)
        name = f"projections_{obj}.png"
        projections_figure(models[obj].mesh, dens, out / name,
                           title=f"{obj}: density integrated over height")  # fmt: skip
        pictures.append((f"{obj}: projections of the densities (Figures 13, 14)", name))
    return pictures


def _report_text(out, runs, rows, counts, manifest, pictures, models) -> str:
    cl = claims(counts)
    teacher = teacher_runs(out)
    sections = (
        _header(out, manifest),
        _figure15_section(runs, rows),
        _claims_section(cl, rows),
        _disagreements_section(cl),
        _missing_rows(runs),
        _rates_against_paper(runs),
        _reasons_section(runs),
        _ft_section(runs),
        outcomes_markdown(_records(runs), load_default().terminals),
        audit_markdown(_records(runs), report.ROW_TITLES),
        interventions_markdown(_records(runs), report.ROW_TITLES),
        pose_distribution_section(runs, models),
        pose_section(runs, models),
        resting_section(runs, models),
        _findings_section(runs, models),
        discriminative_section(runs, models),
        teacher_section(out, runs, teacher, manifest),
        _figures_section(pictures),
        _cost_section(runs, manifest, teacher),
    )
    return "\n".join(line for lines in sections for line in lines) + "\n"


def _records(runs: Runs) -> dict[str, dict[str, list[TrialRecord]]]:
    return {obj: {row: rd.records for row, rd in by.items()} for obj, by in runs.items()}


# --------------------------------------------------------------------------- the sections


def _header(out: Path, manifest: Mapping | None) -> list[str]:
    L = ["# graspexp: the paper's experiment in simulation (Figures 15 and 16)", ""]
    L.append("Generated from the run logs and summaries in this folder; no value is typed by "
             "hand (the paper's values come from `graspexp.report.PAPER_COUNTS`).")  # fmt: skip
    where = manifest.get("out") if manifest else str(out)
    L.append("")
    if manifest:
        L.append(f"- profile: **{manifest.get('profile')}**, seed {manifest.get('seed')}, "
                 f"config `{manifest.get('config')}`, overrides "
                 f"`{' '.join(manifest.get('overrides') or []) or 'none'}`")  # fmt: skip
        if manifest.get("command"):
            L.append(f"- produced by: `{manifest['command']}`")
    L.append(f"- regenerate this report: `graspexp report {where}`")
    L.append("")
    return L


def _figure15_section(runs: Runs, rows: Sequence[TableRow]) -> list[str]:
    """The Figure 15 table, then the rates' 95% intervals and each row's quota."""
    L = ["## Figure 15: counts and rates", ""]
    L.append(report.format_table(rows, "markdown").rstrip("\n"))
    L.append("")
    L.append("95% (Wilson) intervals of graspexp's rates, and the quotas:")
    L.append("")
    body = []
    for r in rows:
        c = r.counts
        rd = runs[r.object][r.row]
        q = (rd.summary or {}).get("quota") or {}
        quota = (f"{q['successes']} successes" if q.get("successes") else
                 f"{q['trials']} trials" if q.get("trials") else "–")  # fmt: skip
        met = (rd.summary or {}).get("quota_met")
        body.append([r.object, report.ROW_TITLES[r.row], ci_text(c.s, c.counted),
                     ci_text(c.s, c.s + c.e_r), str(c.ignored), quota,
                     "yes" if met else "no" if met is not None else "–"])  # fmt: skip
    L += table_md(["object", "row", "r_rp 95%", "r_r 95%", "ignored", "quota", "quota met"],
                   body)  # fmt: skip
    L.append("")
    return L


def _claims_section(cl: Sequence[Claim], rows: Sequence[TableRow]) -> list[str]:
    """The claims' verdicts beside the paper's and graspexp's statistics, and their rules."""
    L = ["## The claims of §5.3", ""]
    L += table_md(["claim", "verdict", "paper", "graspexp"],
                   [[f"({c.key}) {c.statement}", f"**{c.verdict}**", c.paper, c.ours]
                    for c in cl])  # fmt: skip
    L.append("")
    L.append("Rules: " + "; ".join(f"({c.key}) {c.rule}" for c in cl) + ".")
    L.append("")
    small = [r for r in rows if r.counts.counted < 30]
    if small:
        L.append(
            f"Note: {len(small)} of {len(rows)} rows have fewer than 30 counted trials; "
            "their rates are uncertain (see the intervals) and the verdicts with them."
        )
        L.append("")
    return L


def _disagreements_section(cl: Sequence[Claim]) -> list[str]:
    """The heading of the evidence, and each claim not reproduced with its failures."""
    L = ["## Where the simulation disagrees, and what the logs say", ""]
    disagreements = [c for c in cl if c.verdict in (PARTLY, NOT_REPRODUCED)]
    if not disagreements:
        L.append("Every measured claim is reproduced.")
        L.append("")
    for c in disagreements:
        L.append(f"- ({c.key}) {c.verdict}: " + "; ".join(c.failures) + ".")
    if disagreements:
        L.append("")
    return L


def _missing_rows(runs: Runs) -> list[str]:
    """Lines on the rows that were not run, and why (from the initial row's log)."""
    L = []
    for obj, by in runs.items():
        lack = [r for r in MODES if r not in by]
        if not lack:
            continue
        init = by.get("initial")
        if init is not None and init.counts.s == 0:
            c = init.counts
            L.append(
                f"- {obj}: the initial density gave no success in {len(init.records)} trials "
                f"(e_r {c.e_r}, e_p {c.e_p}, ignored {c.ignored}), so no empirical density was "
                f"learned and the {', '.join(lack)} row(s) were not run."
            )
        else:
            L.append(f"- {obj}: the {', '.join(lack)} row(s) were not run.")
    if L:
        L.append("")
    return L


def _rates_against_paper(runs: Runs) -> list[str]:
    """Lines for the rows whose r_rp or r_r interval (95%, Wilson) leaves out the paper's."""
    L = []
    for obj, by in runs.items():
        for row, rd in by.items():
            paper = report.paper_counts(obj, row)
            if paper is None:
                continue
            c = rd.counts
            off = []
            for name, k, n, ref in (("r_rp", c.s, c.counted, paper.r_rp),
                                    ("r_r", c.s, c.s + c.e_r, paper.r_r)):  # fmt: skip
                w = wilson(k, n)
                if w is None or ref is None or w[0] <= ref <= w[1]:
                    continue
                side = "below" if w[1] < ref else "above"
                off.append(f"{name} {num(k / n)} [{w[0]:.3f}, {w[1]:.3f}] is {side} the "
                           f"paper's {num(ref)}")  # fmt: skip
            if off:
                L.append(f"- {obj}, {report.ROW_TITLES[row]}: " + "; ".join(off) + ".")
    if L:
        head = ("Rows whose rates differ from the paper's beyond their 95% interval (the "
                "causes follow: failure reasons, pose errors, resting poses):")  # fmt: skip
        L = [head, "", *L, ""]
    return L


def _reasons_section(runs: Runs) -> list[str]:
    """The table of the reasons of the errors and of the ignored trials, per row."""
    L = ["Reasons of the errors and the ignored trials, per row (E_r: executed and "
         "failed; E_p: rejected by the planner):", ""]  # fmt: skip
    body = []
    for obj, by in runs.items():
        for row, rd in by.items():
            recs = rd.records
            body.append([obj, report.ROW_TITLES[row],
                         reasons_text(report.reasons(recs, "e_r")),
                         reasons_text(report.reasons(recs, "e_p")),
                         reasons_text(report.reasons(recs, "ignored"))])  # fmt: skip
    L += table_md(["object", "row", "E_r reasons", "E_p reasons", "ignored reasons"], body)
    L.append("")
    return L


def _ft_section(runs: Runs) -> list[str]:
    """The table of what truly touched at the F/T collisions, per row."""
    body = []
    for obj, by in runs.items():
        for row, rd in by.items():
            c = ft_counts(rd.records)
            n = sum(c.values())
            if n:
                body.append([obj, report.ROW_TITLES[row], str(n),
                             *(f"{c[k]} ({pct(c[k], n)})" for k in FT_CONTACTS)])  # fmt: skip
    if not body:
        return []
    L = ["What truly touched when the F/T sensor stopped a motion (E_r `ft_collision`; the "
         "ground-truth contacts its record logs):", ""]  # fmt: skip
    L += table_md(["object", "row", "F/T collisions", *FT_CONTACTS], body)
    L.append("")
    return L


def _overall(runs: Runs, models: dict) -> list[str]:
    """Across every row: pose errors against the paper's, the leading causes of failure."""
    records = [r for by in runs.values() for rd in by.values() for r in rd.records]
    err = np.concatenate(
        [pose_errors(rd.records, symmetries_of(o, models)) for o, by in runs.items()
         for rd in by.values()] or [np.zeros((0, 2))]
    )  # fmt: skip
    L = []
    if len(err):
        mm = 1000 * float(np.median(err[:, 0]))
        deg = float(np.degrees(np.median(err[:, 1])))
        low = PAPER_POSE_ERROR_MM[0]
        verdict = (
            f"smaller than the paper's {low:g}–{PAPER_POSE_ERROR_MM[1]:g} mm, so pose "
            "errors do not explain the disagreements"
            if mm < low
            else f"of the order of the paper's {low:g}–{PAPER_POSE_ERROR_MM[1]:g} mm or above"
        )
        L.append(f"- over all {len(err)} trials with an estimate: median pose error "
                 f"{mm:.1f} mm and {deg:.1f}°, {verdict}.")  # fmt: skip
    for outcome, name in (("e_r", "E_r"), ("e_p", "E_p"), ("ignored", "ignored")):
        rs = report.reasons(records, outcome)
        n = sum(rs.values())
        if n:
            L.append(f"- all rows, {name} ({n} of {len(records)} trials): {reasons_text(rs, 3)}.")
    ft = ft_counts(records)
    if ft:
        L.append(f"- all rows, what truly touched at the {sum(ft.values())} F/T collisions: "
                 f"{reasons_text(dict(ft))}.")  # fmt: skip
    return L


def _row_findings(obj: str, rd: RunData, models: dict) -> list[str]:
    """The clauses on one row: its leading failures, its pose errors beyond the paper's, its
    resting pose, the supervisor's moves and the ignored trials."""
    syms = symmetries_of(obj, models)
    recs = rd.records
    c = rd.counts
    er = report.reasons(recs, "e_r")
    ep = report.reasons(recs, "e_p")
    parts = []
    if er:
        k, v = max(er.items(), key=lambda kv: (kv[1], kv[0]))
        parts.append(f"the leading E_r cause is `{k}` ({v} of {c.e_r})")
    if ep:
        k, v = max(ep.items(), key=lambda kv: (kv[1], kv[0]))
        parts.append(f"the leading E_p cause is `{k}` ({v} of {c.e_p})")
    err = pose_errors(recs, syms)
    if len(err):
        big = int(np.sum(1000 * err[:, 0] > PAPER_POSE_ERROR_MM[1]))
        parts.append(f"{big} of {len(err)} estimates ({pct(big, len(err))}) were off "
                     f"by more than {PAPER_POSE_ERROR_MM[1]:g} mm")  # fmt: skip
        for outcome in ("s", "e_r"):
            e = pose_errors([r for r in recs if r.outcome == outcome], syms)
            if len(e):
                parts.append(f"median position error {1000 * np.median(e[:, 0]):.1f} mm "
                             f"in {outcome} trials")  # fmt: skip
    parts += resting_finding(recs, obj, models)
    moved = Counter(r.supervisor_moves_object for r in recs if r.supervisor_moves_object)
    if moved:
        n = sum(moved.values())
        times = "once" if n == 1 else f"{n} times"
        parts.append(f"the supervisor moved the object {times} "
                     f"({reasons_text(dict(moved), 2)})")  # fmt: skip
    if c.ignored:
        parts.append(f"{c.ignored} of {len(recs)} trials were ignored "
                     f"({reasons_text(report.reasons(recs, 'ignored'), 2)})")  # fmt: skip
    return parts


def _findings_section(runs: Runs, models: dict) -> list[str]:
    """Sentences computed from the logs: the leading failure per row and how far the pose
    errors go beyond the paper's."""
    L = ["Findings from the logs:", ""]
    L += _overall(runs, models)
    for obj, by in runs.items():
        for row, rd in by.items():
            parts = _row_findings(obj, rd, models)
            if parts:
                L.append(f"- {obj}, {report.ROW_TITLES[row]}: " + "; ".join(parts) + ".")
    L.append("")
    return L


def _figures_section(pictures: Sequence[tuple[str, str]]) -> list[str]:
    """The figures drawn, with their captions; nothing when none was."""
    if not pictures:
        return []
    L = ["## Figures", ""]
    for caption, name in pictures:
        L.append(f"![{caption}]({name})")
        L.append("")
    L.append("Projections: for each gripper orientation (column; approach direction and "
             "closing line in the object frame), the green opacity of a pixel is "
             "m(x, y) = ∫ d([x, y, z], θ) dz, normalized by the row's maximum, over the "
             "object's top view.")  # fmt: skip
    L.append("")
    return L


# --------------------------------------------------------------------------- the cost

_TIMING_KEYS = ("physics_s", "perception_s", "planning_s", "logging_s")


def _cost_section(runs: Runs, manifest: Mapping | None, teacher: Runs | None = None) -> list[str]:
    """Wall time of the protocol, each run's wall time and rate (the teacher-initialised
    runs' too), and where the time went."""
    total = dict.fromkeys(_TIMING_KEYS, 0.0)
    trial_wall = 0.0
    n_trials = 0
    body = []
    run_wall = 0.0
    every = [(obj, row, rd) for obj, by in runs.items() for row, rd in by.items()]
    every += [(obj, f"teacher {row}", rd) for obj, by in (teacher or {}).items()
              for row, rd in by.items()]  # fmt: skip
    titles = dict(report.ROW_TITLES)
    titles.update({f"teacher {k}": f"teacher: {v}" for k, v in report.ROW_TITLES.items()})
    for obj, row, rd in every:
        sm = rd.summary or {}
        t = sm.get("timing") or {}
        for k in _TIMING_KEYS:
            total[k] += float(t.get(k, 0.0))
        trial_wall += float(sm.get("trial_wall_s") or 0.0)
        n_trials += len(rd.records)
        wall = sm.get("wall_s")
        run_wall += float(wall or 0.0)
        tps = sm.get("trials_per_s")
        body.append([obj, titles[row], str(len(rd.records)), num(wall, 1),
                     num(tps, 2), str(sm.get("workers", "–"))])  # fmt: skip
    L = ["## Cost", "", *_wall_lines(manifest, n_trials, run_wall), ""]
    L += table_md(["object", "row", "trials", "wall (s, last session)", "trials/s", "workers"],
                   body)  # fmt: skip
    L.append("")
    L += _time_split(total, trial_wall, n_trials)
    return L


def _wall_lines(manifest: Mapping | None, n_trials: int, run_wall: float) -> list[str]:
    """The protocol's wall time (from the manifest's sessions; without a manifest, the sum of
    the runs' last sessions) and that of the visual models and initial densities."""
    if not (manifest and manifest.get("sessions")):
        return [f"- no {MANIFEST}: wall time summed over the runs' last sessions: "
                f"{run_wall:.1f} s, {n_trials} trials"
                + (f", {n_trials / run_wall:.2f} trials/s" if run_wall else "")]  # fmt: skip
    wall = float(sum(s.get("wall_s") or 0.0 for s in manifest["sessions"]))

    def steps_total(name: str) -> float:
        return float(
            sum(
                st["wall_s"]
                for s in manifest["sessions"]
                for st in s.get("steps", [])
                if st["step"] == name
            )
        )

    sessions = len(manifest["sessions"])
    L = [
        f"- wall time of the protocol: {wall:.1f} s ({wall / 60:.1f} min) over "
        f"{sessions} session{'s' if sessions > 1 else ''}, "
        f"{n_trials} trials (planner rejections and ignored trials included): "
        f"{n_trials / wall:.2f} trials/s"
        if wall
        else "- wall time: –",
        f"- visual models and initial densities: {steps_total('initial_density'):.1f} s",
    ]
    if manifest.get("initial") == "teacher":
        L.append(f"- the teacher's grasps and densities: {steps_total('teacher_density'):.1f} s")
    return L


def _time_split(total: Mapping[str, float], trial_wall: float, n_trials: int) -> list[str]:
    """The table of where the trials' time went: physics, perception, planning, the rest of
    the trials, and the main process's logging."""
    inside = total["physics_s"] + total["perception_s"] + total["planning_s"]
    other = max(trial_wall - inside, 0.0)
    L = [f"Where the time went (summed over the workers' trials, {trial_wall:.1f} s of "
         "trial wall time; logging is the main process writing the log):", ""]  # fmt: skip
    body = []
    for name, v in (("physics", total["physics_s"]), ("perception", total["perception_s"]),
                    ("planning", total["planning_s"]), ("other (in trials)", other),
                    ("logging", total["logging_s"])):  # fmt: skip
        per = 1000 * v / n_trials if n_trials else None
        body.append([name, f"{v:.1f}", num(per, 1), pct(v, trial_wall) if trial_wall else "–"])
    L += table_md(["part", "seconds", "ms per trial", "share of trial time"], body)
    L.append("")
    return L
