"""The paper's whole experiment (§5.2, §5.3) in one command, and the report that compares it.

`reproduce(out)` runs, for each object, with the quotas of Figure 15 (configs/reproduce.yaml):

1. the visual model and the initial density h from the cameras (experiment.ensure_initial_density);
2. learning: grasps drawn from h until the quota of successes (experiment.learn, mode initial);
3. the empirical density from those successes, importance weights 1 / (h(x) + C) (eq. 15; learn);
4. evaluation: grasps sampled from the empirical density (experiment.evaluate, mode empirical);
5. best-achievable grasps on the empirical density (experiment.evaluate, best_achievable).

Runs go to `<out>/<object>/{initial,empirical,best_achievable}/` (log and summary each) and
densities to `<out>/<object>/densities/`. `<out>/reproduce.json` records the protocol (profile,
quotas, seeds, command) and each session's measured wall times.

`write_report(out)` then computes everything from those files — the logs, the summaries and
reproduce.json, never the clock: `table.{md,csv,json}`, `figure16.png`,
`projections_<object>.png` and `report.md`, which states for each claim of §5.3 whether the
simulation reproduces it (verdicts computed from the counts by the rules in `claims()`), and
where it does not, the evidence from the logs (failure reasons, pose errors). Regenerating the
report from the same folder gives the same files byte for byte.
"""

from __future__ import annotations

import json
import math
import time
import zlib
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field

from graspexp import experiment, report
from graspexp.config import CONFIG_DIR, Frozen, load
from graspexp.errors import ConfigError, GraspexpError
from graspexp.report import MODES, Counts

MANIFEST = "reproduce.json"
FORMAT = "graspexp.reproduce/1"
REPORT = "report.md"
DEFAULT_CONFIG = CONFIG_DIR / "reproduce.yaml"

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


# --------------------------------------------------------------------------- configuration

PositiveInt = Annotated[int, Field(ge=1)]


class RowQuotas(Frozen):
    """Figure 15's quotas for one object."""

    initial_successes: PositiveInt
    empirical_successes: PositiveInt
    best_achievable_trials: PositiveInt

    def of(self, row: str) -> tuple[str, int]:
        """('successes' or 'trials', quota) of a row."""
        if row == "initial":
            return "successes", self.initial_successes
        if row == "empirical":
            return "successes", self.empirical_successes
        return "trials", self.best_achievable_trials


class Profile(Frozen):
    """A set of quotas and the experiment overrides that go with them."""

    quotas: dict[str, RowQuotas]
    overrides: tuple[str, ...] = ()


class ReproduceConfig(Frozen):
    """configs/reproduce.yaml."""

    experiment: str = "experiment.yaml"
    objects: tuple[str, ...] = ("pan", "knife", "basket")
    seed: int = 0
    workers: Annotated[int, Field(ge=1, le=64)] = 2
    profiles: dict[str, Profile]


def load_config(path: str | Path | None = None) -> tuple[ReproduceConfig, Path]:
    """The reproduce config and the experiment config it names (resolved next to it)."""
    path = Path(path) if path else DEFAULT_CONFIG
    cfg = load(ReproduceConfig, path)
    for name in ("full", "quick"):
        if name not in cfg.profiles:
            raise ConfigError(f"{path}: profiles: a {name!r} profile is needed")
    exp = (path.parent / cfg.experiment).resolve()
    if not exp.is_file():
        raise ConfigError(f"{path}: experiment: {cfg.experiment!r} not found")
    return cfg, exp


def row_seed(seed: int, obj: str, row: str) -> int:
    """The run seed of one object's row: an independent stream per (seed, object, row)."""
    key = [int(seed) & 0xFFFFFFFF, zlib.crc32(obj.encode()), MODES.index(row)]
    return int(np.random.SeedSequence(key).generate_state(1, np.uint32)[0])


# --------------------------------------------------------------------------- the protocol


def _write_json(path: Path, data) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)


def _read_summary(run_dir: Path) -> dict | None:
    path = run_dir / experiment.SUMMARY_NAME
    try:
        return json.loads(path.read_text()) if path.is_file() else None
    except json.JSONDecodeError:
        return None


def _successes(run_dir: Path) -> int | None:
    """Successes of a finished run (from its summary), None when it has not finished."""
    summary = _read_summary(run_dir)
    return None if summary is None else int(summary["s"])


def _finished(run_dir: Path, key: str, quota: int) -> bool:
    """A run is finished when its summary (written when the run ends) has this quota."""
    summary = _read_summary(run_dir)
    return summary is not None and (summary.get("quota") or {}).get(key) == quota


def reproduce(
    out: str | Path = Path("runs/reproduce"),
    *,
    objects: Sequence[str] | None = None,
    workers: int | None = None,
    seed: int | None = None,
    quick: bool = False,
    resume: bool = False,
    config: str | Path | None = None,
    progress: bool | None = None,
    runner: str | None = None,
    command: str | None = None,
    log=None,
) -> Path:
    """Run the protocol (module docstring) into `out`, then write the report; its path.

    A folder that already holds a reproduction is refused unless `resume`, which skips
    finished runs and continues the others from their logs. `runner` names a TrialRunner
    factory (tests); `command` is recorded as the command that produced the runs; `log`
    (callable taking one line) hears about progress.
    """
    say = log or (lambda line: None)
    cfg, exp_path = load_config(config)
    profile_name = "quick" if quick else "full"
    profile = cfg.profiles[profile_name]
    objs = list(objects) if objects else list(cfg.objects)
    if not objs:
        raise ConfigError("--objects: no object named")
    from graspexp.objects import object_config_path

    for obj in objs:
        if obj not in profile.quotas:
            known = ", ".join(profile.quotas)
            raise ConfigError(f"{obj!r}: no quotas in profile {profile_name!r} (known: {known})")
        object_config_path(obj)
    seed = cfg.seed if seed is None else int(seed)
    workers = cfg.workers if workers is None else int(workers)
    out = Path(out)
    manifest_path = out / MANIFEST
    if manifest_path.is_file():
        if not resume:
            raise GraspexpError(
                f"{out} already holds a reproduction: pass --resume to continue it, "
                "or choose another --out"
            )
        manifest = json.loads(manifest_path.read_text())
        if manifest.get("profile") != profile_name or manifest.get("seed") != seed:
            raise GraspexpError(
                f"{manifest_path}: made with profile {manifest.get('profile')!r} and seed "
                f"{manifest.get('seed')}; resume with the same (--quick, --seed)"
            )
    else:
        manifest = {"format": FORMAT, "profile": profile_name, "seed": seed, "objects": [],
                    "out": str(out), "sessions": []}  # fmt: skip
    manifest["config"] = str(
        Path(config) if config else DEFAULT_CONFIG.relative_to(CONFIG_DIR.parent)
    )
    manifest["overrides"] = list(profile.overrides)
    manifest["command"] = command or manifest.get("command")
    for obj in objs:
        if obj not in manifest["objects"]:
            manifest["objects"].append(obj)
    manifest.setdefault("quotas", {})
    manifest.setdefault("seeds", {})
    for obj in objs:
        manifest["quotas"][obj] = profile.quotas[obj].model_dump()
        manifest["seeds"][obj] = {row: row_seed(seed, obj, row) for row in MODES}
    session = {"command": command, "workers": workers, "objects": objs, "steps": [],
               "wall_s": 0.0}  # fmt: skip
    manifest["sessions"].append(session)
    out.mkdir(parents=True, exist_ok=True)
    _write_json(manifest_path, manifest)
    t_session = time.perf_counter()

    def step(obj: str, name: str, t0: float, skipped: bool = False) -> None:
        wall = 0.0 if skipped else time.perf_counter() - t0
        session["steps"].append({"object": obj, "step": name, "skipped": skipped, "wall_s": wall})
        session["wall_s"] = time.perf_counter() - t_session
        _write_json(manifest_path, manifest)

    common = dict(config=exp_path, workers=workers, resume=resume, progress=progress,
                  overrides=list(profile.overrides), runner=runner)  # fmt: skip
    for obj in objs:
        root = out / obj
        q = profile.quotas[obj]
        t0 = time.perf_counter()
        initial_path = experiment.density_path(root, "initial")
        skipped = initial_path.is_file()
        if not skipped:
            say(f"{obj}: visual model and initial density")
            *_, config_dict = experiment._setup(obj, exp_path, profile.overrides, seed, workers)
            experiment.ensure_initial_density(obj, initial_path, config_dict)
        step(obj, "initial_density", t0, skipped)
        for row in MODES:
            key, quota = q.of(row)
            t0 = time.perf_counter()
            empirical = experiment.density_path(root, "empirical").is_file()
            if row != "initial" and not empirical:  # the initial row had no success
                step(obj, row, t0, skipped=True)
                continue
            done = _finished(root / row, key, quota)
            if row == "initial":
                done = done and (empirical or _successes(root / row) == 0)
            if done:
                step(obj, row, t0, skipped=True)
                continue
            say(f"{obj}: {row} ({quota} {key})")
            s = row_seed(seed, obj, row)
            if row == "initial":
                try:
                    summary = experiment.learn(obj, out=root, seed=s, successes=quota, **common)
                except GraspexpError:
                    if _successes(root / row) != 0:
                        raise
                    summary = _read_summary(root / row)
                    say(_summary_line(summary))
                    say(f"{obj}: no success, so no empirical density: its other rows are not run")
                    step(obj, row, t0)
                    continue
            elif row == "empirical":
                summary = experiment.evaluate(obj, out=root, seed=s, successes=quota, **common)
            else:
                summary = experiment.evaluate(
                    obj, best_achievable=True, out=root, seed=s, trials=quota, **common
                )
            say(_summary_line(summary))
            step(obj, row, t0)
    say("report")
    return write_report(out)


def _summary_line(summary: Mapping) -> str:
    return (
        f"  s={summary['s']} e_r={summary['e_r']} e_p={summary['e_p']} "
        f"ignored={summary['ignored']} r_rp={_f(summary['r_rp'])} r_r={_f(summary['r_r'])} "
        f"trials={summary['trials']}"
    )


# --------------------------------------------------------------------------- reading a folder


@dataclass(frozen=True)
class RunData:
    """One run as the report sees it: the log's records and the run's summary.json."""

    object: str
    row: str
    records: list[dict]
    summary: dict | None

    @property
    def counts(self) -> Counts:
        return Counts.of(self.records)


def collect(out: str | Path) -> dict[str, dict[str, RunData]]:
    """The runs under `out`: {object: {row: RunData}}, objects in the paper's order first."""
    from graspexp.log import scan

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
            found.setdefault(obj, {})[row] = RunData(obj, row, s.trials, summary)
    if not found:
        raise GraspexpError(f"{out}: no run logs (OBJECT/{{{','.join(MODES)}}}/trials.mcap)")
    known = list(report.PAPER_COUNTS)
    order = sorted(found, key=lambda o: (known.index(o) if o in known else len(known), o))
    return {o: found[o] for o in order}


# --------------------------------------------------------------------------- the claims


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


def _f(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}f}"


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    if b == 0:
        return math.inf if a > 0 else None
    return a / b


def _complete(counts: Mapping[str, Mapping[str, Counts]], rows: Sequence[str]) -> list[str]:
    return [o for o, by in counts.items() if all(r in by and by[r].counted for r in rows)]


def _missing(counts: Mapping[str, Mapping[str, Counts]], rows: Sequence[str]) -> list[str]:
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


def _claim_a(counts) -> tuple[str, str, list[str], int, int]:
    parts, fails, ok = [], [], 0
    objs = _complete(counts, ("initial", "empirical"))
    for o in objs:
        r = _ratio(counts[o]["empirical"].r_rp, counts[o]["initial"].r_rp)
        parts.append(f"{o} {_f(r, 2)}×")
        if r is not None and r >= WELL_ABOVE:
            ok += 1
        else:
            fails.append(f"{o}: empirical r_rp is {_f(r, 2)}× the initial's (< {WELL_ABOVE}×)")
    n = _tally(counts, ("initial", "empirical"), fails, len(objs))
    return ", ".join(parts) or "–", "", fails, ok, n


def _claim_b(counts):
    parts, fails, ok, partial = [], [], 0, False
    objs = _complete(counts, ("empirical", "best_achievable"))
    for o in objs:
        e, b = counts[o]["empirical"], counts[o]["best_achievable"]
        rp, rr = b.r_rp > e.r_rp, b.r_r is not None and e.r_r is not None and b.r_r > e.r_r
        parts.append(f"{o} r_rp {_f(e.r_rp)}→{_f(b.r_rp)}, r_r {_f(e.r_r)}→{_f(b.r_r)}")
        if rp and rr:
            ok += 1
        else:
            partial = partial or rp or rr
            worse = [n for n, good in (("r_rp", rp), ("r_r", rr)) if not good]
            fails.append(f"{o}: best-achievable {' and '.join(worse)} not above the empirical's")
    n = _tally(counts, ("empirical", "best_achievable"), fails, len(objs))
    return "; ".join(parts) or "–", partial, fails, ok, n


def _claim_c(counts):
    parts, fails, ok = [], [], 0
    objs = _complete(counts, ("initial", "empirical"))
    for o in objs:
        i, e = counts[o]["initial"], counts[o]["empirical"]
        g_rp, g_r = _ratio(e.r_rp, i.r_rp), _ratio(e.r_r, i.r_r)
        parts.append(f"{o} r_r ×{_f(g_r, 2)} vs r_rp ×{_f(g_rp, 2)}")
        if g_rp is not None and g_r is not None and g_r < g_rp:
            ok += 1
        else:
            fails.append(f"{o}: r_r grew ×{_f(g_r, 2)}, not less than r_rp (×{_f(g_rp, 2)})")
    n = _tally(counts, ("initial", "empirical"), fails, len(objs))
    return "; ".join(parts) or "–", "", fails, ok, n


def _claim_d(counts):
    parts, fails, factors = [], [], []
    objs = _complete(counts, ("initial", "empirical"))
    for o in objs:
        i, e = counts[o]["initial"], counts[o]["empirical"]
        f, bound = workload_factor(i, e)
        wi, we = planner_workload(i), planner_workload(e)
        parts.append(f"{o} {_f(wi, 2)}→{_f(we, 2)} e_p/s (÷{'≥' if bound else ''}{_f(f, 1)})")
        if f is not None:
            factors.append(f)
            if f <= 1:
                fails.append(f"{o}: planner rejections per success did not fall (÷{_f(f, 2)})")
        else:
            fails.append(f"{o}: no success in a row, so no rejections per success")
    mean = float(np.mean(factors)) if factors else None
    n = _tally(counts, ("initial", "empirical"), fails, len(objs))
    return "; ".join(parts) or "–", mean, fails, len(factors), n


def _mean_rr(counts, row: str) -> float | None:
    vals = [by[row].r_r for by in counts.values() if row in by and by[row].r_r is not None]
    return float(np.mean(vals)) if vals else None


def claims(counts: Mapping[str, Mapping[str, Counts]]) -> list[Claim]:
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
        o: {r: report.paper_counts(o, r) for r in MODES} for o in counts if o in report.PAPER_COUNTS
    }
    if not paper:
        paper = {o: {r: report.paper_counts(o, r) for r in MODES} for o in report.PAPER_COUNTS}
    out: list[Claim] = []

    text_a, _, fails, ok, n = _claim_a(counts)
    out.append(Claim(
        "a", "The empirical density's r_rp is well above the initial density's for every "
        "object (the paper: 2.4 to 4 times).",
        f"ratio >= {WELL_ABOVE} for every object", _claim_a(paper)[0], text_a,
        _count_verdict(ok, n), tuple(fails),
    ))  # fmt: skip

    text_b, partial, fails, ok, n = _claim_b(counts)
    out.append(Claim(
        "b", "Best-achievable grasps do better still (r_rp and r_r).",
        "best-achievable r_rp and r_r both above the empirical row's, every object",
        _claim_b(paper)[0], text_b, _count_verdict(ok, n, partial), tuple(fails),
    ))  # fmt: skip

    text_c, _, fails, ok, n = _claim_c(counts)
    out.append(Claim(
        "c", "r_r grows less than r_rp: the robot learned part of the planner's work.",
        "gain of r_r below the gain of r_rp (initial → empirical), every object",
        _claim_c(paper)[0], text_c, _count_verdict(ok, n), tuple(fails),
    ))  # fmt: skip

    text_d, mean, fails, n_f, n = _claim_d(counts)
    p_text, p_mean, *_ = _claim_d(paper)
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
        fails.append(f"mean factor ÷{_f(mean, 1)} is below ÷{TEN_TIMES_LOW:g}")
    out.append(Claim(
        "d", "The planner's workload (planner rejections per success) falls by about ten "
        "times.",
        f"mean factor of e_p/s >= {TEN_TIMES_LOW:g} over the objects, and > 1 for each",
        f"{p_text}; mean ÷{_f(p_mean, 1)} (raw e_p counts: mean ÷{_f(raw_mean, 1)})",
        f"{text_d}; mean ÷{_f(mean, 1)}", verdict, tuple(fails),
    ))  # fmt: skip

    whole = {o: counts[o] for o in _complete(counts, MODES)}
    ours = [_mean_rr(whole, r) for r in MODES]
    theirs = [_mean_rr({o: paper[o] for o in whole if o in paper} or paper, r) for r in MODES]
    fails = _missing(counts, MODES)
    if any(v is None for v in ours):
        verdict = UNMEASURED
    else:
        trend = ours[0] < ours[1] < ours[2]
        close = all(abs(a - b) <= RATE_TOLERANCE for a, b in zip(ours, theirs, strict=True))
        if not trend:
            fails.append("the means do not rise initial < empirical < best-achievable")
        for r, a, b in zip(MODES, ours, theirs, strict=True):
            if abs(a - b) > RATE_TOLERANCE:
                fails.append(f"{r}: mean r_r {_f(a)} is {abs(a - b):.3f} from the paper's {_f(b)}")
        verdict = (
            REPRODUCED
            if trend and close and not fails
            else PARTLY
            if trend or close
            else NOT_REPRODUCED
        )

    def means(v):
        return " → ".join(_f(x) for x in v[:2]) + f", best-achievable {_f(v[2])}"

    out.append(Claim(
        "e", "The average r_r of robot-executed grasps grows from about 42% to 52%; "
        "best-achievable about 61%.",
        f"means rise, each within ±{RATE_TOLERANCE:.2f} of the paper's",
        means(theirs), means(ours), verdict, tuple(fails),
    ))  # fmt: skip
    return out


# --------------------------------------------------------------------------- pose errors


def pose_errors(records: Sequence[Mapping], symmetries: Sequence[np.ndarray]) -> np.ndarray:
    """(n, 2): position error (m) and orientation error (rad, up to the object's symmetry) of
    the estimate each trial used, for the records with both object_to_world_true and
    object_to_world_estimated. With symmetries g (object frame), q_true ⊗ g is the same pose,
    so the orientation error is min_g angle(q_true ⊗ g, q_estimated)."""
    from graspexp.se3 import quat_angle, quat_mul

    rows = []
    syms = [np.asarray(g, float) for g in symmetries] or [np.array([1.0, 0, 0, 0])]
    for r in records:
        t, e = r.get("object_to_world_true"), r.get("object_to_world_estimated")
        if not t or not e:
            continue
        dp = float(np.linalg.norm(np.subtract(t["position"], e["position"])))
        qt, qe = np.asarray(t["quaternion"], float), np.asarray(e["quaternion"], float)
        da = min(float(quat_angle(quat_mul(qt, g), qe)) for g in syms)
        rows.append((dp, da))
    return np.array(rows, float).reshape(-1, 2)


# --------------------------------------------------------------------------- the report


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """The 95% Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return None
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _ci(k: int, n: int) -> str:
    w = _wilson(k, n)
    return "–" if w is None else f"[{w[0]:.2f}, {w[1]:.2f}]"


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:.0f}%" if n else "–"


FT_CONTACTS = ("fingers in the foam only", "fingers on the object", "gripper body or arm",
               "nothing")  # fmt: skip
"""What truly touched at an F/T collision (see `ft_contact_class`), in the report's order."""


def ft_contact_class(record: Mapping) -> str | None:
    """For a trial that ended in an F/T collision, what truly touched when the sensor fired
    (the ground-truth contacts its record logs, the supervisor's view): a robot part other
    than the fingers on anything; else the fingers on the object (and maybe the floor); else
    the fingers in the foam only; else nothing (the motion's own forces). None for another
    trial."""
    event = record.get("ft_collision")
    if record.get("reason") != "ft_collision" or not isinstance(event, Mapping):
        return None
    pairs = [str(p).partition("/")[::2] for p in event.get("true_contacts") or []]
    if any("finger" not in robot for robot, _other in pairs):
        return FT_CONTACTS[2]
    if any(other != "floor" for _robot, other in pairs):
        return FT_CONTACTS[1]
    return FT_CONTACTS[0] if pairs else FT_CONTACTS[3]


def _ft_counts(records: Sequence[Mapping]) -> Counter:
    return Counter(k for r in records if (k := ft_contact_class(r)) is not None)


def _ft_section(runs) -> list[str]:
    """The table of what truly touched at the F/T collisions, per row."""
    body = []
    for obj, by in runs.items():
        for row, rd in by.items():
            c = _ft_counts(rd.records)
            n = sum(c.values())
            if n:
                body.append([obj, report.ROW_TITLES[row], str(n),
                             *(f"{c[k]} ({_pct(c[k], n)})" for k in FT_CONTACTS)])  # fmt: skip
    if not body:
        return []
    L = ["What truly touched when the F/T sensor stopped a motion (E_r `ft_collision`; the "
         "ground-truth contacts its record logs):", ""]  # fmt: skip
    L += _table_md(["object", "row", "F/T collisions", *FT_CONTACTS], body)
    L.append("")
    return L


def _reasons_text(reasons: Mapping[str, int], limit: int = 4) -> str:
    total = sum(reasons.values())
    if not total:
        return "–"
    items = sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))
    text = ", ".join(f"{k} {v} ({_pct(v, total)})" for k, v in items[:limit])
    rest = sum(v for _, v in items[limit:])
    return text + (f", other {rest}" if rest else "")


def _table_md(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return lines


def write_report(out: str | Path, *, figures: bool = True) -> Path:
    """Write table.{md,csv,json}, figure16.png, projections_<object>.png and report.md in
    `out`, all from the logs, summaries and reproduce.json there; the report's path."""
    from graspexp import figures as figs

    out = Path(out)
    runs = collect(out)
    manifest_path = out / MANIFEST
    manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else None
    rows = report.table_rows(
        (obj, row, rd.records) for obj, by in runs.items() for row, rd in by.items()
    )
    for fmt, name in (("markdown", "table.md"), ("csv", "table.csv"), ("json", "table.json")):
        (out / name).write_text(report.format_table(rows, fmt))
    counts = {obj: {row: rd.counts for row, rd in by.items()} for obj, by in runs.items()}
    pictures: list[tuple[str, str]] = []
    models = {}
    if figures:
        from graspexp.density import GraspDensity
        from graspexp.objects import load_object

        figs.figure16(rows, out / "figure16.png")
        pictures.append(("Figure 16: success rates, the paper (hatched) beside graspexp (solid)",
                         "figure16.png"))  # fmt: skip
        for obj in runs:
            dens = {}
            for kind in ("initial", "empirical"):
                p = experiment.density_path(out / obj, kind)
                if p.is_file():
                    dens[kind] = GraspDensity.load(p)
            if not dens:
                continue
            models[obj] = load_object(obj)
            name = f"projections_{obj}.png"
            figs.projections_figure(models[obj].mesh, dens, out / name,
                                    title=f"{obj}: density integrated over height")  # fmt: skip
            pictures.append((f"{obj}: projections of the densities (Figures 13, 14)", name))
    text = _report_text(out, runs, rows, counts, manifest, pictures, models)
    path = out / REPORT
    path.write_text(text)
    return path


def _report_text(out, runs, rows, counts, manifest, pictures, models) -> str:
    L: list[str] = []
    L.append("# graspexp: the paper's experiment in simulation (Figures 15 and 16)")
    L.append("")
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

    # --- Figure 15
    L.append("## Figure 15: counts and rates")
    L.append("")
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
        body.append([r.object, report.ROW_TITLES[r.row], _ci(c.s, c.counted),
                     _ci(c.s, c.s + c.e_r), str(c.ignored), quota,
                     "yes" if met else "no" if met is not None else "–"])  # fmt: skip
    L += _table_md(["object", "row", "r_rp 95%", "r_r 95%", "ignored", "quota", "quota met"],
                   body)  # fmt: skip
    L.append("")

    # --- claims
    cl = claims(counts)
    L.append("## The claims of §5.3")
    L.append("")
    L += _table_md(["claim", "verdict", "paper", "graspexp"],
                   [[f"({c.key}) {c.statement}", f"**{c.verdict}**", c.paper, c.ours]
                    for c in cl])  # fmt: skip
    L.append("")
    L.append("Rules: " + "; ".join(f"({c.key}) {c.rule}" for c in cl) + ".")
    L.append("")
    disagreements = [c for c in cl if c.verdict in (PARTLY, NOT_REPRODUCED)]
    small = [r for r in rows if r.counts.counted < 30]
    if small:
        L.append(
            f"Note: {len(small)} of {len(rows)} rows have fewer than 30 counted trials; "
            "their rates are uncertain (see the intervals) and the verdicts with them."
        )
        L.append("")

    # --- where the simulation disagrees
    L.append("## Where the simulation disagrees, and what the logs say")
    L.append("")
    if not disagreements:
        L.append("Every measured claim is reproduced.")
        L.append("")
    for c in disagreements:
        L.append(f"- ({c.key}) {c.verdict}: " + "; ".join(c.failures) + ".")
    if disagreements:
        L.append("")
    L += _missing_rows(runs)
    L += _rates_against_paper(runs)
    L.append("Reasons of the errors and the ignored trials, per row (E_r: executed and "
             "failed; E_p: rejected by the planner):")  # fmt: skip
    L.append("")
    body = []
    for obj, by in runs.items():
        for row, rd in by.items():
            recs = rd.records
            body.append([obj, report.ROW_TITLES[row],
                         _reasons_text(report.reasons(recs, "e_r")),
                         _reasons_text(report.reasons(recs, "e_p")),
                         _reasons_text(report.reasons(recs, "ignored"))])  # fmt: skip
    L += _table_md(["object", "row", "E_r reasons", "E_p reasons", "ignored reasons"], body)
    L.append("")
    L += _ft_section(runs)
    L += _pose_section(runs, models)
    L += _resting_section(runs, models)
    L += _findings(runs, models)

    # --- figures
    if pictures:
        L.append("## Figures")
        L.append("")
        for caption, name in pictures:
            L.append(f"![{caption}]({name})")
            L.append("")
        L.append("Projections: for each gripper orientation (column; approach direction and "
                 "closing line in the object frame), the green opacity of a pixel is "
                 "m(x, y) = ∫ d([x, y, z], θ) dz, normalized by the row's maximum, over the "
                 "object's top view.")  # fmt: skip
        L.append("")

    L += _cost_section(runs, manifest)
    return "\n".join(L) + "\n"


def _rates_against_paper(runs) -> list[str]:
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
                w = _wilson(k, n)
                if w is None or ref is None or w[0] <= ref <= w[1]:
                    continue
                side = "below" if w[1] < ref else "above"
                off.append(f"{name} {_f(k / n)} [{w[0]:.3f}, {w[1]:.3f}] is {side} the "
                           f"paper's {_f(ref)}")  # fmt: skip
            if off:
                L.append(f"- {obj}, {report.ROW_TITLES[row]}: " + "; ".join(off) + ".")
    if L:
        head = ("Rows whose rates differ from the paper's beyond their 95% interval (the "
                "causes follow: failure reasons, pose errors, resting poses):")  # fmt: skip
        L = [head, "", *L, ""]
    return L


def _missing_rows(runs) -> list[str]:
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


def _symmetries(obj: str, models: dict) -> tuple[np.ndarray, ...]:
    from graspexp.objects import load_object

    if obj not in models:
        models[obj] = load_object(obj)
    return models[obj].symmetries


def resting_classes(records: Sequence[Mapping], stable: Sequence) -> np.ndarray:
    """Per trial record, the index of the object's resting pose it lay in (ground truth, the
    supervisor's view): the stable pose (objects.stable_poses) whose upward direction in the
    object frame is nearest to the record's true one; -1 without a true pose."""
    from graspexp import se3

    ups = np.array([se3.quat_to_matrix(p.quaternion)[2] for p, _prob in stable])  # R^T e_z
    out = np.full(len(records), -1, int)
    for i, r in enumerate(records):
        true = r.get("object_to_world_true")
        if true:
            up = se3.quat_to_matrix(np.asarray(true["quaternion"], float))[2]
            out[i] = int(np.argmax(ups @ up))
    return out


def _axis_text(v: np.ndarray) -> str:
    """'+z', '-y' for a unit vector along an axis, else its rounded components."""
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) > 0.99:
        return ("+" if v[k] > 0 else "-") + "xyz"[k]
    return "(" + ", ".join(f"{c:.2f}" for c in v) + ")"


def _stable(obj: str, models: dict) -> list:
    from graspexp.stable_poses import stable_poses

    key = ("stable", obj)
    if key not in models:
        _symmetries(obj, models)
        models[key] = stable_poses(models[obj])
    return models[key]


def _resting_section(runs, models) -> list[str]:
    """Counts by the object's resting pose (ground truth): a row's trials stay in one pose
    until the object moves, so a pose that is hard to grasp from takes most of the trials."""
    from graspexp import se3

    L = ["Trials by the object's resting pose (the supervisor's ground truth; the pose's upward "
         "direction in the object frame), for the poses holding at least 5% of a row's trials:",
         ""]  # fmt: skip
    body = []
    for obj, by in runs.items():
        stable = _stable(obj, models)
        ups = [se3.quat_to_matrix(p.quaternion)[2] for p, _prob in stable]
        for row, rd in by.items():
            cls = resting_classes(rd.records, stable)
            n = len(rd.records)
            for k in range(len(stable)):
                recs = [r for r, c in zip(rd.records, cls, strict=True) if c == k]
                if not recs or len(recs) < 0.05 * n:
                    continue
                c = Counts.of(recs)
                body.append([obj, report.ROW_TITLES[row], f"up {_axis_text(ups[k])}",
                             f"{len(recs)} ({_pct(len(recs), n)})", str(c.s), str(c.e_r),
                             str(c.e_p), _f(c.r_rp), _f(c.r_r)])  # fmt: skip
    L += _table_md(["object", "row", "resting pose", "trials", "s", "e_r", "e_p", "r_rp", "r_r"],
                   body)  # fmt: skip
    L.append("")
    return L


def _resting_finding(records: Sequence[Mapping], obj: str, models: dict) -> list[str]:
    """A clause on the resting pose that held most of the trials, when it held more than half
    of them, with r_rp there and in the other poses."""
    from graspexp import se3

    stable = _stable(obj, models)
    cls = resting_classes(records, stable)
    known = cls >= 0
    if not known.any():
        return []
    k = int(np.bincount(cls[known]).argmax())
    share = int(np.sum(cls == k))
    if share <= 0.5 * len(records):
        return []
    here = Counts.of([r for r, c in zip(records, cls, strict=True) if c == k])
    rest = Counts.of([r for r, c in zip(records, cls, strict=True) if c != k and c >= 0])
    up = _axis_text(se3.quat_to_matrix(stable[k][0].quaternion)[2])
    return [f"{_pct(share, len(records))} of the trials found the object resting up {up}, "
            f"where r_rp was {_f(here.r_rp)} (elsewhere {_f(rest.r_rp)})"]  # fmt: skip


def _pose_section(runs, models) -> list[str]:
    L = ["Pose errors of the estimates the trials used (position; orientation up to the "
         "object's symmetries), median [90th percentile], by outcome "
         f"(the paper: {PAPER_POSE_ERROR_MM[0]:g}–{PAPER_POSE_ERROR_MM[1]:g} mm and a few "
         "degrees):", ""]  # fmt: skip
    body = []
    for obj, by in runs.items():
        syms = _symmetries(obj, models)
        for row, rd in by.items():
            cells = [obj, report.ROW_TITLES[row]]
            for outcome in ("s", "e_r", "e_p"):
                err = pose_errors([r for r in rd.records if r["outcome"] == outcome], syms)
                if len(err) == 0:
                    cells.append("–")
                    continue
                mm = 1000 * err[:, 0]
                deg = np.degrees(err[:, 1])
                cells.append(
                    f"{np.median(mm):.1f} [{np.quantile(mm, 0.9):.1f}] mm, "
                    f"{np.median(deg):.1f} [{np.quantile(deg, 0.9):.1f}]° (n={len(err)})"
                )
            body.append(cells)
    L += _table_md(["object", "row", "s", "e_r", "e_p"], body)
    L.append("")
    return L


def _overall(runs, models) -> list[str]:
    """Across every row: pose errors against the paper's, the leading causes of failure."""
    records = [r for by in runs.values() for rd in by.values() for r in rd.records]
    err = np.concatenate(
        [pose_errors(rd.records, _symmetries(o, models)) for o, by in runs.items()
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
            L.append(f"- all rows, {name} ({n} of {len(records)} trials): {_reasons_text(rs, 3)}.")
    ft = _ft_counts(records)
    if ft:
        L.append(f"- all rows, what truly touched at the {sum(ft.values())} F/T collisions: "
                 f"{_reasons_text(dict(ft))}.")  # fmt: skip
    return L


def _findings(runs, models) -> list[str]:
    """Sentences computed from the logs: the leading failure per row and how far the pose
    errors go beyond the paper's."""
    L = ["Findings from the logs:", ""]
    L += _overall(runs, models)
    for obj, by in runs.items():
        syms = _symmetries(obj, models)
        for row, rd in by.items():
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
                parts.append(f"{big} of {len(err)} estimates ({_pct(big, len(err))}) were off "
                             f"by more than {PAPER_POSE_ERROR_MM[1]:g} mm")  # fmt: skip
                for outcome in ("s", "e_r"):
                    e = pose_errors([r for r in recs if r["outcome"] == outcome], syms)
                    if len(e):
                        parts.append(f"median position error {1000 * np.median(e[:, 0]):.1f} mm "
                                     f"in {outcome} trials")  # fmt: skip
            parts += _resting_finding(recs, obj, models)
            moved = Counter(r["supervisor_moves_object"] for r in recs
                            if r.get("supervisor_moves_object"))  # fmt: skip
            if moved:
                n = sum(moved.values())
                times = "once" if n == 1 else f"{n} times"
                parts.append(f"the supervisor moved the object {times} "
                             f"({_reasons_text(dict(moved), 2)}) besides the pose estimation "
                             "failures")  # fmt: skip
            if c.ignored:
                parts.append(f"{c.ignored} of {len(recs)} trials were ignored "
                             f"({_reasons_text(report.reasons(recs, 'ignored'), 2)})")  # fmt: skip
            if parts:
                L.append(f"- {obj}, {report.ROW_TITLES[row]}: " + "; ".join(parts) + ".")
    L.append("")
    return L


def _cost_section(runs, manifest) -> list[str]:
    L = ["## Cost", ""]
    keys = ("physics_s", "perception_s", "planning_s", "logging_s")
    total = dict.fromkeys(keys, 0.0)
    trial_wall = 0.0
    n_trials = 0
    body = []
    run_wall = 0.0
    for obj, by in runs.items():
        for row, rd in by.items():
            sm = rd.summary or {}
            t = sm.get("timing") or {}
            for k in keys:
                total[k] += float(t.get(k, 0.0))
            trial_wall += float(sm.get("trial_wall_s") or 0.0)
            n_trials += len(rd.records)
            wall = sm.get("wall_s")
            run_wall += float(wall or 0.0)
            tps = sm.get("trials_per_s")
            body.append([obj, report.ROW_TITLES[row], str(len(rd.records)), _f(wall, 1),
                         _f(tps, 2), str(sm.get("workers", "–"))])  # fmt: skip
    wall = None
    steps_total = None
    if manifest and manifest.get("sessions"):
        wall = float(sum(s.get("wall_s") or 0.0 for s in manifest["sessions"]))
        steps_total = float(
            sum(
                st["wall_s"]
                for s in manifest["sessions"]
                for st in s.get("steps", [])
                if st["step"] == "initial_density"
            )
        )
        sessions = len(manifest["sessions"])
        L.append(f"- wall time of the protocol: {wall:.1f} s ({wall / 60:.1f} min) over "
                 f"{sessions} session{'s' if sessions > 1 else ''}, "
                 f"{n_trials} trials (planner rejections and ignored trials included): "
                 f"{n_trials / wall:.2f} trials/s" if wall else "- wall time: –")  # fmt: skip
        L.append(f"- visual models and initial densities: {steps_total:.1f} s")
    else:
        L.append(f"- no {MANIFEST}: wall time summed over the runs' last sessions: "
                 f"{run_wall:.1f} s, {n_trials} trials"
                 + (f", {n_trials / run_wall:.2f} trials/s" if run_wall else ""))  # fmt: skip
    L.append("")
    L += _table_md(["object", "row", "trials", "wall (s, last session)", "trials/s", "workers"],
                   body)  # fmt: skip
    L.append("")
    inside = total["physics_s"] + total["perception_s"] + total["planning_s"]
    other = max(trial_wall - inside, 0.0)
    L.append(f"Where the time went (summed over the workers' trials, {trial_wall:.1f} s of "
             "trial wall time; logging is the main process writing the log):")  # fmt: skip
    L.append("")
    body = []
    for name, v in (("physics", total["physics_s"]), ("perception", total["perception_s"]),
                    ("planning", total["planning_s"]), ("other (in trials)", other),
                    ("logging", total["logging_s"])):  # fmt: skip
        per = 1000 * v / n_trials if n_trials else None
        body.append([name, f"{v:.1f}", _f(per, 1), _pct(v, trial_wall) if trial_wall else "–"])
    L += _table_md(["part", "seconds", "ms per trial", "share of trial time"], body)
    L.append("")
    return L
