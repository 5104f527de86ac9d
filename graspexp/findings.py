"""The findings of §5.3 and the statistics behind them, computed from trial counts and records.

`claims(counts)` states, for claims (a)-(e) of §5.3, the same statistic for the paper (from
its Figure 15 counts, report.PAPER_COUNTS) and for the simulation, and a verdict by the rules
documented there. The statistics the report cites as evidence live here too: planner workload
(e_p / s), Wilson intervals of the rates, pose errors up to the object's symmetries, the
resting pose each trial found, and what truly touched at an F/T collision.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from graspexp import report
from graspexp.records import PAPER_ROWS, TrialRecord
from graspexp.report import Counts
from graspexp.se3 import quat_angle, quat_mul, quat_to_matrix

#: Verdict thresholds, from the wording of §5.3 (documented in `claims`).
WELL_ABOVE = 2.0  # (a) "well above": the paper's ratios are 2.4 to 4
TEN_TIMES_LOW = 5.0  # (d) "about ten times": within a factor of two of ten
RATE_TOLERANCE = 0.10  # (e) average r_r within 10 percentage points of the paper's
#: §5.3: "estimates ... are nevertheless affected by errors of the order of 5-10 mm".
PAPER_POSE_ERROR_MM = (5.0, 10.0)

REPRODUCED, PARTLY, NOT_REPRODUCED, UNMEASURED = (
    "reproduced",
    "partly reproduced",
    "not reproduced",
    "not measured",
)

CountsByObject = Mapping[str, Mapping[str, Counts]]
"""{object: {row: Counts}}."""


@dataclass(frozen=True)
class Claim:
    """One claim of §5.3 with the same statistic for the paper (from its Figure 15 counts)
    and for the simulation, and the verdict."""

    key: str
    statement: str
    rule: str
    paper: str
    ours: str
    verdict: str
    failures: tuple[str, ...] = ()


def num(x: float | None, digits: int = 3) -> str:
    """A statistic as text: `digits` decimals, '–' for None, '∞' for infinity."""
    if x is None:
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}f}"


# --------------------------------------------------------------------------- the claims


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    if b == 0:
        return math.inf if a > 0 else None
    return a / b


def _complete(counts: CountsByObject, rows: Sequence[str]) -> list[str]:
    return [o for o, by in counts.items() if all(r in by and by[r].counted for r in rows)]


def _missing(counts: CountsByObject, rows: Sequence[str]) -> list[str]:
    """Why the objects that lack one of `rows` (or its counted trials) cannot be compared."""
    out = []
    for o, by in counts.items():
        lack = [r for r in rows if r not in by or not by[r].counted]
        if lack:
            out.append(f"{o}: no counted trial in the {' and '.join(lack)} row(s)")
    return out


def _tally(counts, rows, fails: list[str], n: int) -> int:
    """Objects without the rows fail the claim; with no comparable object it is unmeasured."""
    missing = _missing(counts, rows)
    fails += missing
    return n + len(missing) if n else 0


def _count_verdict(n_ok: int, n: int, any_partial: bool = False) -> str:
    if n == 0:
        return UNMEASURED
    if n_ok == n:
        return REPRODUCED
    return PARTLY if n_ok or any_partial else NOT_REPRODUCED


def planner_workload(c: Counts) -> float | None:
    """Planner rejections per success, e_p / s (None without a success)."""
    return c.e_p / c.s if c.s else None


def workload_factor(initial: Counts, empirical: Counts) -> tuple[float | None, bool]:
    """(e_p / s)_initial / (e_p / s)_empirical, and whether it is a lower bound: with no
    rejection in the empirical row, e_p = 1 stands in for 0 (so the factor stays finite)."""
    a, b = planner_workload(initial), planner_workload(empirical)
    if a is None or b is None:
        return None, False
    if empirical.e_p == 0:
        return a / (1 / empirical.s), True
    return a / b, False


def _compare_a(counts) -> tuple[str, str, list[str], int, int]:
    """(text, '', failures, objects passing, objects compared) of claim (a)."""
    parts, fails, ok = [], [], 0
    objs = _complete(counts, ("initial", "empirical"))
    for o in objs:
        r = _ratio(counts[o]["empirical"].r_rp, counts[o]["initial"].r_rp)
        parts.append(f"{o} {num(r, 2)}×")
        if r is not None and r >= WELL_ABOVE:
            ok += 1
        else:
            fails.append(f"{o}: empirical r_rp is {num(r, 2)}× the initial's (< {WELL_ABOVE}×)")
    n = _tally(counts, ("initial", "empirical"), fails, len(objs))
    return ", ".join(parts) or "–", "", fails, ok, n


def _compare_b(counts):
    """(text, whether any object passed half, failures, passing, compared) of claim (b)."""
    parts, fails, ok, partial = [], [], 0, False
    objs = _complete(counts, ("empirical", "best_achievable"))
    for o in objs:
        e, b = counts[o]["empirical"], counts[o]["best_achievable"]
        rp, rr = b.r_rp > e.r_rp, b.r_r is not None and e.r_r is not None and b.r_r > e.r_r
        parts.append(f"{o} r_rp {num(e.r_rp)}→{num(b.r_rp)}, r_r {num(e.r_r)}→{num(b.r_r)}")
        if rp and rr:
            ok += 1
        else:
            partial = partial or rp or rr
            worse = [n for n, good in (("r_rp", rp), ("r_r", rr)) if not good]
            fails.append(f"{o}: best-achievable {' and '.join(worse)} not above the empirical's")
    n = _tally(counts, ("empirical", "best_achievable"), fails, len(objs))
    return "; ".join(parts) or "–", partial, fails, ok, n


def _compare_c(counts):
    """(text, '', failures, objects passing, objects compared) of claim (c)."""
    parts, fails, ok = [], [], 0
    objs = _complete(counts, ("initial", "empirical"))
    for o in objs:
        i, e = counts[o]["initial"], counts[o]["empirical"]
        g_rp, g_r = _ratio(e.r_rp, i.r_rp), _ratio(e.r_r, i.r_r)
        parts.append(f"{o} r_r ×{num(g_r, 2)} vs r_rp ×{num(g_rp, 2)}")
        if g_rp is not None and g_r is not None and g_r < g_rp:
            ok += 1
        else:
            fails.append(f"{o}: r_r grew ×{num(g_r, 2)}, not less than r_rp (×{num(g_rp, 2)})")
    n = _tally(counts, ("initial", "empirical"), fails, len(objs))
    return "; ".join(parts) or "–", "", fails, ok, n


def _compare_d(counts):
    """(text, mean factor, failures, objects with a factor, compared) of claim (d)."""
    parts, fails, factors = [], [], []
    objs = _complete(counts, ("initial", "empirical"))
    for o in objs:
        i, e = counts[o]["initial"], counts[o]["empirical"]
        f, bound = workload_factor(i, e)
        wi, we = planner_workload(i), planner_workload(e)
        parts.append(f"{o} {num(wi, 2)}→{num(we, 2)} e_p/s (÷{'≥' if bound else ''}{num(f, 1)})")
        if f is not None:
            factors.append(f)
            if f <= 1:
                fails.append(f"{o}: planner rejections per success did not fall (÷{num(f, 2)})")
        else:
            fails.append(f"{o}: no success in a row, so no rejections per success")
    mean = float(np.mean(factors)) if factors else None
    n = _tally(counts, ("initial", "empirical"), fails, len(objs))
    return "; ".join(parts) or "–", mean, fails, len(factors), n


def _mean_rr(counts, row: str) -> float | None:
    vals = [by[row].r_r for by in counts.values() if row in by and by[row].r_r is not None]
    return float(np.mean(vals)) if vals else None


def _claim_a(counts: CountsByObject, paper: CountsByObject) -> Claim:
    text, _, fails, ok, n = _compare_a(counts)
    return Claim(
        "a", "The empirical density's r_rp is well above the initial density's for every "
        "object (the paper: 2.4 to 4 times).",
        f"ratio >= {WELL_ABOVE} for every object", _compare_a(paper)[0], text,
        _count_verdict(ok, n), tuple(fails),
    )  # fmt: skip


def _claim_b(counts: CountsByObject, paper: CountsByObject) -> Claim:
    text, partial, fails, ok, n = _compare_b(counts)
    return Claim(
        "b", "Best-achievable grasps do better still (r_rp and r_r).",
        "best-achievable r_rp and r_r both above the empirical row's, every object",
        _compare_b(paper)[0], text, _count_verdict(ok, n, partial), tuple(fails),
    )  # fmt: skip


def _claim_c(counts: CountsByObject, paper: CountsByObject) -> Claim:
    text, _, fails, ok, n = _compare_c(counts)
    return Claim(
        "c", "r_r grows less than r_rp: the robot learned part of the planner's work.",
        "gain of r_r below the gain of r_rp (initial → empirical), every object",
        _compare_c(paper)[0], text, _count_verdict(ok, n), tuple(fails),
    )  # fmt: skip


def _claim_d(counts: CountsByObject, paper: CountsByObject) -> Claim:
    text, mean, fails, n_f, _ = _compare_d(counts)
    p_text, p_mean, *_ = _compare_d(paper)
    raw = [
        _ratio(by["initial"].e_p, by["empirical"].e_p) for by in paper.values()
    ]  # the paper's "average factor of ten" matches its raw e_p counts, not per success
    raw_mean = float(np.mean([r for r in raw if r is not None])) if raw else None
    if n_f == 0:
        verdict = UNMEASURED
    elif mean >= TEN_TIMES_LOW and not fails:
        verdict = REPRODUCED
    elif mean > 1:
        verdict = PARTLY
    else:
        verdict = NOT_REPRODUCED
    if mean is not None and mean < TEN_TIMES_LOW:
        fails.append(f"mean factor ÷{num(mean, 1)} is below ÷{TEN_TIMES_LOW:g}")
    return Claim(
        "d", "The planner's workload (planner rejections per success) falls by about ten "
        "times.",
        f"mean factor of e_p/s >= {TEN_TIMES_LOW:g} over the objects, and > 1 for each",
        f"{p_text}; mean ÷{num(p_mean, 1)} (raw e_p counts: mean ÷{num(raw_mean, 1)})",
        f"{text}; mean ÷{num(mean, 1)}", verdict, tuple(fails),
    )  # fmt: skip


def _means_text(v: Sequence[float | None]) -> str:
    return " → ".join(num(x) for x in v[:2]) + f", best-achievable {num(v[2])}"


def _claim_e(counts: CountsByObject, paper: CountsByObject) -> Claim:
    whole = {o: counts[o] for o in _complete(counts, PAPER_ROWS)}
    ours = [_mean_rr(whole, r) for r in PAPER_ROWS]
    theirs = [_mean_rr({o: paper[o] for o in whole if o in paper} or paper, r) for r in PAPER_ROWS]
    fails = _missing(counts, PAPER_ROWS)
    if any(v is None for v in ours):
        verdict = UNMEASURED
    else:
        trend = ours[0] < ours[1] < ours[2]
        close = all(abs(a - b) <= RATE_TOLERANCE for a, b in zip(ours, theirs, strict=True))
        if not trend:
            fails.append("the means do not rise initial < empirical < best-achievable")
        for r, a, b in zip(PAPER_ROWS, ours, theirs, strict=True):
            if abs(a - b) > RATE_TOLERANCE:
                fails.append(
                    f"{r}: mean r_r {num(a)} is {abs(a - b):.3f} from the paper's {num(b)}"
                )
        verdict = (
            REPRODUCED
            if trend and close and not fails
            else PARTLY
            if trend or close
            else NOT_REPRODUCED
        )
    return Claim(
        "e", "The average r_r of robot-executed grasps grows from about 42% to 52%; "
        "best-achievable about 61%.",
        f"means rise, each within ±{RATE_TOLERANCE:.2f} of the paper's",
        _means_text(theirs), _means_text(ours), verdict, tuple(fails),
    )  # fmt: skip


def claims(counts: CountsByObject) -> list[Claim]:
    """The claims of §5.3 for counts {object: {row: Counts}}, with the paper's own statistic
    computed the same way from report.PAPER_COUNTS (for the same objects).

    Rules (an object lacking a compared row, or its counted trials, fails the claim; with no
    object to compare the claim is not measured):
    (a) r_rp(empirical) / r_rp(initial) >= WELL_ABOVE for every object;
    (b) best-achievable r_rp and r_r both above the empirical's for every object;
    (c) r_r(empirical)/r_r(initial) < r_rp(empirical)/r_rp(initial) for every object;
    (d) planner rejections per success, e_p / s, fall by a mean factor >= TEN_TIMES_LOW over
        the objects, and fall for each;
    (e) the mean over objects of r_r rises initial < empirical < best-achievable, and each mean
        is within RATE_TOLERANCE of the paper's.
    All objects pass: reproduced; some (or part of a comparison): partly; none: not.
    """
    paper = {
        o: {r: report.paper_counts(o, r) for r in PAPER_ROWS}
        for o in counts
        if o in report.PAPER_COUNTS
    }
    if not paper:
        paper = {o: {r: report.paper_counts(o, r) for r in PAPER_ROWS} for o in report.PAPER_COUNTS}
    return [rule(counts, paper) for rule in (_claim_a, _claim_b, _claim_c, _claim_d, _claim_e)]


# --------------------------------------------------------------------------- the statistics


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """The 95% Wilson score interval of a binomial proportion k / n (None when n = 0):
    (c - h, c + h) with c = (p + z²/2n) / (1 + z²/n), h = z √(p(1-p)/n + z²/4n²) / (1 + z²/n),
    clipped to [0, 1]."""
    if n == 0:
        return None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def pose_errors(records: Sequence[TrialRecord], symmetries: Sequence[np.ndarray]) -> np.ndarray:
    """(n, 2): position error (m) and orientation error (rad, up to the object's symmetry) of
    the estimate each trial used, for the records with both object_to_world_true and
    object_to_world_estimated. With symmetries g (object frame), q_true ⊗ g is the same pose,
    so the orientation error is min_g angle(q_true ⊗ g, q_estimated)."""
    rows = []
    syms = [np.asarray(g, float) for g in symmetries] or [np.array([1.0, 0, 0, 0])]
    for r in records:
        t, e = r.object_to_world_true, r.object_to_world_estimated
        if t is None or e is None:
            continue
        dp = float(np.linalg.norm(np.subtract(t.position, e.position)))
        qt, qe = t.quaternion, e.quaternion
        da = min(float(quat_angle(quat_mul(qt, g), qe)) for g in syms)
        rows.append((dp, da))
    return np.array(rows, float).reshape(-1, 2)


def pose_error_distribution(errors: np.ndarray) -> dict | None:
    """Median, 90th percentile and maximum of (n, 2) pose errors (m, rad): position in mm and
    rotation in degrees (None without errors)."""
    errors = np.asarray(errors, float).reshape(-1, 2)
    if len(errors) == 0:
        return None
    mm, deg = 1e3 * errors[:, 0], np.degrees(errors[:, 1])
    out: dict = {"n": len(errors)}
    for name, values in (("position_mm", mm), ("rotation_deg", deg)):
        out[name] = {
            "median": round(float(np.median(values)), 3),
            "p90": round(float(np.quantile(values, 0.9)), 3),
            "max": round(float(np.max(values)), 3),
        }
    return out


def pose_distribution_text(errors: np.ndarray) -> str:
    """The distribution of (n, 2) pose errors (m, rad) beside the paper's (§5.3), one line."""
    d = pose_error_distribution(errors)
    paper = (f"the paper, §5.3: {PAPER_POSE_ERROR_MM[0]:g}-{PAPER_POSE_ERROR_MM[1]:g} mm and "
             "a few degrees")  # fmt: skip
    if d is None:
        return f"no accepted estimate ({paper})"
    p, r = d["position_mm"], d["rotation_deg"]
    return (
        f"over {d['n']} accepted estimates: position median {p['median']:.1f} mm, 90th "
        f"percentile {p['p90']:.1f} mm, max {p['max']:.1f} mm; rotation median "
        f"{r['median']:.1f}°, 90th percentile {r['p90']:.1f}°, max {r['max']:.1f}°; {paper}"
    )


def resting_classes(records: Sequence[TrialRecord], stable: Sequence) -> np.ndarray:
    """Per trial record, the index of the object's resting pose it lay in (ground truth, the
    supervisor's view): the stable pose (stable_poses.stable_poses) whose upward direction in the
    object frame is nearest to the record's true one; -1 without a true pose."""
    ups = np.array([quat_to_matrix(p.quaternion)[2] for p, _prob in stable])  # R^T e_z
    out = np.full(len(records), -1, int)
    for i, r in enumerate(records):
        true = r.object_to_world_true
        if true is not None:
            up = quat_to_matrix(true.quaternion)[2]
            out[i] = int(np.argmax(ups @ up))
    return out


FT_CONTACTS = ("fingers in the foam only", "fingers on the object", "gripper body or arm",
               "nothing")  # fmt: skip
"""What truly touched at an F/T collision (see `ft_contact_class`), in the report's order."""


def ft_contact_class(record: TrialRecord) -> str | None:
    """For a trial that ended in an F/T collision, what truly touched when the sensor fired
    (the ground-truth contacts its record logs, the supervisor's view): a robot part other
    than the fingers on anything; else the fingers on the object (and maybe the floor); else
    the fingers in the foam only; else nothing (the motion's own forces). None for another
    trial."""
    event = record.ft_collision
    if record.reason != "ft_collision" or not isinstance(event, Mapping):
        return None
    pairs = [str(p).partition("/")[::2] for p in event.get("true_contacts") or []]
    if any("finger" not in robot for robot, _other in pairs):
        return FT_CONTACTS[2]
    if any(other != "floor" for _robot, other in pairs):
        return FT_CONTACTS[1]
    return FT_CONTACTS[0] if pairs else FT_CONTACTS[3]


def ft_counts(records: Sequence[TrialRecord]) -> Counter:
    """Counts by `ft_contact_class` of the records that ended in an F/T collision."""
    return Counter(k for r in records if (k := ft_contact_class(r)) is not None)
