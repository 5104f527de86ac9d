"""`graspexp reproduce --seeds N`: the protocol once per seed, and each rate's spread across them.

Seed s's reproduction goes to `<out>/seed_<s>/` (a reproduction folder of its own: its report,
its logs; `graspexp report` reads it), all on one backend (so on a Ray cluster every seed's
robots are actors of the same cluster). `<out>/sweep.{md,json}` then give, per object, row and
rate (r_rp, r_r), the per-seed rates, their mean with a 95% interval across seeds (Student's t
on the seeds' rates: what a second lab running the same protocol with a new seed should expect
to see), the rate of all seeds' trials pooled, and the paper's value.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from scipy import stats

from graspexp import experiment, report
from graspexp.errors import GraspexpError
from graspexp.findings import num
from graspexp.records import MODES
from graspexp.report import Counts
from graspexp.reproduce import Job, reproduce_all
from graspexp.run_data import collect

__all__ = ["seed_dirs", "spread", "sweep", "write_sweep"]

FORMAT = "graspexp.sweep/1"
RATES = ("r_rp", "r_r")


def seed_dirs(out: Path, seeds: Sequence[int]) -> dict[int, Path]:
    return {s: Path(out) / f"seed_{s}" for s in seeds}


def sweep(
    out: str | Path,
    seeds: Sequence[int],
    *,
    backend: str | experiment.Backend = "local",
    address: str | None = None,
    log: Callable[[str], None] | None = None,
    **kwargs,
) -> Path:
    """Run the protocol (graspexp.reproduce, with `kwargs`) once per seed into `out`, then
    write the spread; the path of sweep.md. On the local backend the seeds run one after
    another; on Ray every seed's runs go to the cluster together (reproduce.reproduce_all)."""
    seeds = list(dict.fromkeys(int(s) for s in seeds))
    if len(seeds) < 2:
        raise GraspexpError(f"--seeds: a sweep needs at least 2 seeds, got {len(seeds)}")
    jobs = [Job(folder, {**kwargs, "seed": s}, f"== seed {s}", f"seed {s}: ")
            for s, folder in seed_dirs(Path(out), seeds).items()]  # fmt: skip
    reproduce_all(jobs, backend=backend, address=address, log=log)
    return write_sweep(out, seeds)


def spread(rates: Sequence[float]) -> dict:
    """Mean of per-seed rates with its 95% interval (Student's t, n - 1 degrees of freedom),
    clipped to [0, 1]; the standard deviation across seeds."""
    n = len(rates)
    mean = sum(rates) / n
    sd = math.sqrt(sum((r - mean) ** 2 for r in rates) / (n - 1)) if n > 1 else float("nan")
    half = stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n) if n > 1 else float("nan")
    return {"mean": mean, "sd": sd, "ci95": [max(0.0, mean - half), min(1.0, mean + half)],
            "n": n}  # fmt: skip


def write_sweep(out: str | Path, seeds: Sequence[int]) -> Path:
    """sweep.json and sweep.md of `out` from its seeds' logs."""
    out = Path(out)
    counts: dict[int, dict[str, dict[str, Counts]]] = {}
    for s, folder in seed_dirs(out, seeds).items():
        if folder.is_dir():
            counts[s] = {o: {r: rd.counts for r, rd in by.items()}
                         for o, by in collect(folder).items()}  # fmt: skip
    if not counts:
        raise GraspexpError(f"{out}: no seed of the sweep has run logs (seed_<s>/)")
    objects = list(dict.fromkeys(o for by in counts.values() for o in by))
    rows = []
    for obj in objects:
        for row in MODES:
            per_seed = {s: by[obj][row] for s, by in counts.items() if row in by.get(obj, {})}
            if not per_seed:
                continue
            pooled = Counts(*(sum(getattr(c, f) for c in per_seed.values())
                              for f in ("s", "e_r", "e_p", "ignored")))  # fmt: skip
            paper = report.paper_counts(obj, row)
            entry = {"object": obj, "row": row, "seeds": sorted(per_seed)}
            for rate in RATES:
                values = {s: getattr(c, rate) for s, c in per_seed.items()}
                known = [v for v in values.values() if v is not None]
                entry[rate] = {
                    "per_seed": {str(s): v for s, v in sorted(values.items())},
                    "spread": spread(known) if len(known) >= 2 else None,
                    "pooled": getattr(pooled, rate),
                    "paper": None if paper is None else getattr(paper, rate),
                }
            rows.append(entry)
    data = {"format": FORMAT, "seeds": sorted(counts), "rows": rows}
    (out / "sweep.json").write_text(json.dumps(data, indent=2) + "\n")
    path = out / "sweep.md"
    path.write_text(_text(out, data))
    return path


def _cell(r: dict) -> str:
    sp = r["spread"]
    if sp is None:
        return "–"
    lo, hi = sp["ci95"]
    return f"{num(sp['mean'])} [{lo:.3f}, {hi:.3f}]"


def _text(out: Path, data: dict) -> str:
    seeds = data["seeds"]
    L = [f"# graspexp sweep: the protocol over {len(seeds)} seeds", ""]
    L.append(f"Seeds {', '.join(map(str, seeds))}, each a reproduction in `{out}/seed_<s>/` "
             "(its own report.md). Each rate: the mean of the seeds' rates with its 95% "
             "interval across seeds (Student's t), then all trials pooled, then the paper's "
             "(Figure 15). Regenerated from the logs by running the same command with "
             "--resume.")  # fmt: skip
    L += ["", "| object | row | r_rp: mean [95%] | pooled | paper | r_r: mean [95%] | pooled | "
          "paper | per seed r_r |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for e in data["rows"]:
        rp, rr = e["r_rp"], e["r_r"]
        each = ", ".join(num(v) for v in rr["per_seed"].values())
        L.append(f"| {e['object']} | {report.ROW_TITLES[e['row']]} | {_cell(rp)} | "
                 f"{num(rp['pooled'])} | {num(rp['paper'])} | {_cell(rr)} | "
                 f"{num(rr['pooled'])} | {num(rr['paper'])} | {each} |")  # fmt: skip
    return "\n".join(L) + "\n"
