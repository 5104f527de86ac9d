"""The report's section on the discriminative model (paper §4.5, beyond Figure 15).

Two questions, answered from the logs of a reproduce folder:

1. Does choosing grasps by p(s | x), learned from the initial row's failures as well as its
   successes, do better than the generative model alone? The discriminative row (the best of
   `discriminative.candidates` empirical samples by p(s | x)) against the empirical row, run
   with the same quota and protocol: r_rp and r_r with their 95% Wilson intervals, and the
   two-sided p-value of the pooled two-proportion z-test (rate_compare.two_proportion_p).
2. Which failures should p(s | x) learn from (§4.5: failures "may be caused by obstacles, or
   by issues related to the robot body")? Both models, from E_r only and from E_r and E_p, are
   built from the initial row and scored on the empirical row's trials, which neither saw: the
   area under the ROC curve of p(s | x) separating that row's successes from its E_r (the
   executed grasps, r_r's trials) and from its E_r and E_p (every counted trial, r_rp's), with
   Hanley and McNeil's 95% intervals (0.5: no better than chance).
"""

from __future__ import annotations

from collections.abc import Mapping

from graspexp.config import DensitySection
from graspexp.discriminative import FAILURE_CLASSES, SuccessModel, failures_key, validation
from graspexp.errors import DensityError
from graspexp.findings import num
from graspexp.rate_compare import Rate, two_proportion_p
from graspexp.report_format import ci_text, symmetries_of, table_md
from graspexp.run_data import RunData, Runs

CHOICES = (("e_r",), FAILURE_CLASSES)
"""The failure classes a success model may learn from: E_r only, or E_r and E_p."""
SIGNIFICANT = 0.05
"""The p-value below which the report calls two rows' rates different."""


def _rates(rd: RunData) -> dict[str, Rate]:
    c = rd.counts
    return {"r_rp": Rate("r_rp", c.s, c.counted), "r_r": Rate("r_r", c.s, c.s + c.e_r)}


def _p_text(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _verdict(obj: str, emp: RunData, dis: RunData) -> str:
    """One sentence: did the failures help on this object, by r_rp (the rate a grasp choice
    is judged by, eq. 17) and r_r."""
    a, b = _rates(emp), _rates(dis)
    parts, words = [], set()
    for key in ("r_rp", "r_r"):
        x, y = a[key], b[key]
        if not (x.n and y.n):
            parts.append(f"{key} not measured")
            continue
        p = two_proportion_p(x, y)
        word = ("higher" if y.value > x.value else "lower") if p < SIGNIFICANT else "no different"
        words.add(word)
        parts.append(f"{key} {word} ({num(y.value)} against {num(x.value)}, p {_p_text(p)})")
    if "higher" in words and "lower" not in words:
        said = "helped"
    elif "lower" in words and "higher" not in words:
        said = "hurt"
    elif words == {"no different"}:
        said = "did not help measurably"
    else:
        said = "helped one rate and hurt the other" if words else "could not be judged"
    return f"- {obj}: the failures {said}: " + "; ".join(parts) + "."


def _validation_rows(obj: str, by: Mapping[str, RunData], models: dict) -> list[list[str]]:
    init, emp = by["initial"], by["empirical"]
    config = ((by.get("discriminative") or emp).header or {}).get("config", {})
    # The run's bandwidths, through the config's own model (its SI properties of the mm / deg
    # keys); the paper's defaults for a log without a config.
    density = DensitySection.model_validate(config.get("experiment", {}).get("density", {}))
    bw = {"position_bandwidth": density.position_bandwidth,
          "orientation_bandwidth": density.orientation_bandwidth}  # fmt: skip
    rows = []
    for failures in CHOICES:
        try:
            model = SuccessModel.from_records(
                init.records, failures=failures, symmetries=symmetries_of(obj, models), **bw
            )
        except DensityError:
            continue
        cells = [obj, " and ".join(f"E_{c[2]}" for c in failures)]
        for against in CHOICES:
            v = validation(model, emp.records, against)
            cells.append("–" if v.auc is None else
                         f"{v.auc:.2f} [{v.interval[0]:.2f}, {v.interval[1]:.2f}] "
                         f"({v.successes} s, {v.failures} f)")  # fmt: skip
        rows.append(cells)
    return rows


def discriminative_section(runs: Runs, models: dict) -> list[str]:
    """The section (module docstring) when some object has a discriminative row, else
    nothing."""
    objs = [o for o, by in runs.items() if "discriminative" in by and "empirical" in by]
    if not objs:
        return []
    L = ["## A discriminative model (paper §4.5, beyond the paper)", ""]
    header = runs[objs[0]]["discriminative"].header or {}
    cfg = header.get("config", {}).get("experiment", {}).get("discriminative", {})
    failures = cfg.get("failures", ["e_r"])
    L.append(
        'The paper learns from successes only and names as future work "a discriminative '
        'model learned from the data collected for this paper". Here p(s | x) comes from the '
        "initial row's logged trials by eq. 16, with both class-conditional densities kernel "
        "densities of the paper's bandwidths (graspexp/discriminative.py): its successes "
        f"against its {' and '.join(f'E_{c[2]}' for c in failures)} "
        f"(`discriminative.failures`); each trial of the discriminative row executes the best "
        f"of {cfg.get('candidates', '?')} samples of the empirical density by p(s | x), with "
        "the empirical row's quota and protocol. The rates with their 95% Wilson intervals "
        "and the two-proportion test's p-value:"
    )
    L.append("")
    body = []
    for obj in objs:
        emp, dis = runs[obj]["empirical"], runs[obj]["discriminative"]
        a, b = _rates(emp), _rates(dis)
        ps = [two_proportion_p(a[k], b[k]) if a[k].n and b[k].n else None
              for k in ("r_rp", "r_r")]  # fmt: skip
        body.append([
            obj,
            f"{num(a['r_rp'].value)} {ci_text(a['r_rp'].k, a['r_rp'].n)}",
            f"{num(b['r_rp'].value)} {ci_text(b['r_rp'].k, b['r_rp'].n)}",
            "–" if ps[0] is None else _p_text(ps[0]),
            f"{num(a['r_r'].value)} {ci_text(a['r_r'].k, a['r_r'].n)}",
            f"{num(b['r_r'].value)} {ci_text(b['r_r'].k, b['r_r'].n)}",
            "–" if ps[1] is None else _p_text(ps[1]),
        ])  # fmt: skip
    L += table_md(["object", "empirical r_rp", "discriminative r_rp", "p", "empirical r_r",
                   "discriminative r_r", "p"], body)  # fmt: skip
    L.append("")
    L += [_verdict(obj, runs[obj]["empirical"], runs[obj]["discriminative"]) for obj in objs]
    L.append("")
    L.append(
        "Which failures to learn from: a model from E_r only and one from E_r and E_p, each "
        "built from the initial row, scored on the empirical row's trials (which neither saw) "
        "by the area under the ROC curve of p(s | x) (0.5: chance; 95% intervals of Hanley and "
        "McNeil), separating that row's successes from its E_r, and from its E_r and E_p:"
    )
    L.append("")
    body = [row for obj in objs for row in _validation_rows(obj, runs[obj], models)]
    L += table_md(["object", "learned from", "AUC: s against E_r", "AUC: s against E_r, E_p"],
                  body)  # fmt: skip
    L.append("")
    L.append(f"(The row ran with `{failures_key(failures)}`; rerun it with "
             "`--set discriminative.failures=[e_r,e_p]` for the other.)")  # fmt: skip
    L.append("")
    return L
