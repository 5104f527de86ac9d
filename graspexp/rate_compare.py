"""Whether a change moved a fixed workload's outcomes: run B's rates against run A's 95%
intervals (issue 17, "the outcomes must not move").

A run is its folder's summary.json (what `graspexp learn` / `evaluate` write), or several
runs pooled (their counts summed: the same workload on several seeds). The rates are
r_rp = s / (s + e_r + e_p) and r_r = s / (s + e_r), as in Figure 15, and the share of the
trials of each outcome (s, e_r, e_p, ignored) and of each reason an E_r, E_p or ignored trial
gave. Each is shown with its Wilson 95% interval (findings.wilson) in both runs; B's estimate
is `inside` when it lies in A's interval, the issue's rule. Beside it, the two-sided p-value of
the pooled two-proportion z-test of A against B: the rule alone is strict, since two runs of
the same rates put B's estimate outside A's interval about 17% of the time per rate (the
difference of two estimates has sqrt(2) times the spread of one: P(|Z| > 1.96 / sqrt(2))).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from graspexp.errors import ConfigError
from graspexp.findings import wilson

__all__ = ["Rate", "compare_runs", "pooled", "rates", "read_summary", "two_proportion_p"]

OUTCOMES = ("s", "e_r", "e_p", "ignored")


@dataclass(frozen=True)
class Rate:
    """A proportion k / n."""

    name: str
    k: int
    n: int

    @property
    def value(self) -> float | None:
        return self.k / self.n if self.n else None

    @property
    def interval(self) -> tuple[float, float] | None:
        return wilson(self.k, self.n)


def read_summary(run: str | Path) -> dict:
    """A run's summary.json (`run` is the file or its folder); ConfigError when missing or not
    a run's summary."""
    path = Path(run)
    if path.is_dir():
        path = path / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file (a run folder holds summary.json)") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not JSON ({exc})") from None
    missing = [k for k in (*OUTCOMES, "trials") if not isinstance(summary.get(k), int)]
    if missing:
        raise ConfigError(f"{path}: not a run's summary (no {', '.join(missing)})")
    return summary


def pooled(summaries: list[dict]) -> dict:
    """One summary of several runs: their outcome counts, trials and reasons summed; the
    object, mode and seed joined where they differ."""
    if len(summaries) == 1:
        return summaries[0]
    out: dict = {k: sum(s[k] for s in summaries) for k in (*OUTCOMES, "trials")}
    for key in ("object", "mode", "seed"):
        values = list(dict.fromkeys(str(s.get(key, "?")) for s in summaries))
        out[key] = "+".join(values)
    for key in ("error_reasons", "ignored_reasons"):
        total: dict[str, int] = {}
        for s in summaries:
            for reason, k in s.get(key, {}).items():
                total[reason] = total.get(reason, 0) + int(k)
        out[key] = total
    return out


def rates(summary: dict) -> dict[str, Rate]:
    """r_rp, r_r, each outcome's share and each reason's share of a run's trials."""
    s, e_r, e_p = summary["s"], summary["e_r"], summary["e_p"]
    n = summary["trials"]
    out = {
        "r_rp": Rate("r_rp", s, s + e_r + e_p),
        "r_r": Rate("r_r", s, s + e_r),
    }
    for o in OUTCOMES:
        out[o] = Rate(o, summary[o], n)
    for key in ("error_reasons", "ignored_reasons"):
        for reason, k in sorted(summary.get(key, {}).items()):
            out[reason] = Rate(reason, int(k), n)
    return out


def two_proportion_p(x: Rate, y: Rate) -> float:
    """Two-sided p-value of the pooled z-test that x and y are the same proportion (1 when
    both are 0 or 1 everywhere)."""
    pooled = (x.k + y.k) / (x.n + y.n)
    se = math.sqrt(pooled * (1.0 - pooled) * (1.0 / x.n + 1.0 / y.n))
    if se == 0.0:
        return 1.0
    z = abs(x.k / x.n - y.k / y.n) / se
    return math.erfc(z / math.sqrt(2.0))


def compare_runs(a: dict, b: dict) -> tuple[list[str], int]:
    """Lines of the comparison of run b's rates with run a's, and how many of b's estimates
    lie outside a's interval (a reason only one run gave counts as 0 in the other)."""
    ra, rb = rates(a), rates(b)
    names = list(ra) + [k for k in rb if k not in ra]
    lines = [
        f"A: {a.get('object', '?')} {a.get('mode', '?')}, {a['trials']} trials, seed "
        f"{a.get('seed', '?')}; B: {b.get('object', '?')} {b.get('mode', '?')}, "
        f"{b['trials']} trials, seed {b.get('seed', '?')}",
        f"{'rate':<26}{'A':>7} {'[95%]':<16}{'B':>7} {'[95%]':<16} {'p':>6}  B in A's interval",
    ]
    outside = 0
    for name in names:
        x = ra.get(name) or Rate(name, 0, a["trials"])
        y = rb.get(name) or Rate(name, 0, b["trials"])
        if x.value is None or y.value is None:
            lines.append(f"{name:<26}{'(no trials)':>7}")
            continue
        lo, hi = x.interval
        inside = lo <= y.value <= hi
        outside += not inside
        ylo, yhi = y.interval
        lines.append(
            f"{name:<26}{x.value:>7.3f} [{lo:.3f}, {hi:.3f}]  {y.value:>7.3f} "
            f"[{ylo:.3f}, {yhi:.3f}]  {two_proportion_p(x, y):>6.3f}  "
            f"{'inside' if inside else 'OUTSIDE'}"
        )
    lines.append(
        f"{len(names) - outside} of {len(names)} rates of B inside A's 95% intervals "
        "(p: the two-proportion z-test's)"
    )
    return lines, outside
