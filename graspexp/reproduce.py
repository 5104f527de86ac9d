"""The paper's whole experiment (§5.2, §5.3) in one command.

`reproduce(out)` runs, for each object, with the quotas of Figure 15 (configs/reproduce.yaml):

1. the visual model and the initial density h from the cameras (experiment.ensure_initial_density);
2. learning: grasps drawn from h until the quota of successes (experiment.learn, mode initial);
3. the empirical density from those successes, importance weights 1 / (h(x) + C) (eq. 15; learn);
4. evaluation: grasps sampled from the empirical density (experiment.evaluate, mode empirical);
5. best-achievable grasps on the empirical density (experiment.evaluate, best_achievable);
6. beyond the paper (its §4.5): the discriminative row, the empirical density's samples chosen
   by p(s | x) learned from the initial row's successes and failures, with the empirical
   row's quota (experiment.evaluate, discriminative; graspexp/discriminative.py).

Runs go to `<out>/<object>/{initial,empirical,best_achievable,discriminative}/` (log and
summary each) and densities and the success model to `<out>/<object>/densities/`.
`<out>/reproduce.json` records the protocol (profile, quotas, seeds, command) and each
session's measured wall times. It then writes the report
(report_md.write_report), which compares the runs with the paper's claims.

Which runs wait for which: an object's learning run (2, 3) needs its initial density (1); its
empirical, best-achievable and discriminative evaluations (4-6) need the empirical density and
the initial row's log that learning writes, and nothing of each other; different objects and
different seeds share nothing. The local backend runs the steps one after another, as listed.
A backend that takes several runs at once (Ray: `parallel_runs`) gets every step as soon as
what it needs has finished (run_graph.py), the initial densities as tasks of their own
(`call`), and `reproduce_all` does so across the reproductions of a sweep or an ablation; each
run's log and summary are the same files either way, written here from the trials that come
back.

`initial="teacher"` (`reproduce --initial teacher`) adds, per object, a teacher-initialised
learning beside the vision one, so that the report can compare their learning speed: the
teacher's antipodal grasps on the mesh (teacher.py, `teacher_grasps` of them, seeded by
teacher_seed) and their density (grasp_file.density_from_grasps), written to
`<out>/teacher/<object>/grasps.csv` and `densities/teacher.npz`; learning from that density
(experiment.learn's `initial`) and the empirical row, with the vision rows' quotas and row
seeds, in `<out>/teacher/<object>/{initial,empirical}/`. They are apart from the vision rows:
the Figure 15 table, `graspexp table <out>` and the claims do not count them
(report_teacher.py compares the two). The manifest records `initial: teacher`, and --resume
continues the teacher's steps too, with or without --initial.
"""

from __future__ import annotations

import json
import tempfile
import threading
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from graspexp import experiment, run_graph
from graspexp.config import CONFIG_DIR, REPRODUCE_CONFIG, Profile, RowQuotas, load_reproduce
from graspexp.errors import ConfigError, GraspexpError
from graspexp.findings import num
from graspexp.objects import object_identity
from graspexp.records import MODES
from graspexp.report_md import write_report
from graspexp.run_data import MANIFEST, read_manifest, read_summary, run_finished, run_successes
from graspexp.teacher import teacher_density_file

FORMAT = "graspexp.reproduce/1"
INITIALS = ("teacher",)
"""The values of `initial` (reproduce --initial): what initialises a learning of its own."""
TEACHER_ROWS = ("initial", "empirical")
"""The rows run from the teacher's density (of those asked for)."""


STREAMS = {"initial": 0, "empirical": 1, "best_achievable": 2, "teacher": 3, "discriminative": 4}
"""Each row's and the teacher's stream number in the seeds' keys: fixed, so that a row added
later changes no other row's seed."""


def row_seed(seed: int, obj: str, row: str) -> int:
    """The run seed of one object's row: an independent stream per (seed, object, row)."""
    key = [int(seed) & 0xFFFFFFFF, zlib.crc32(obj.encode()), STREAMS[row]]
    return int(np.random.SeedSequence(key).generate_state(1, np.uint32)[0])


def teacher_seed(seed: int, obj: str) -> int:
    """The seed of the object's teacher grasps: a stream apart from its rows' (row_seed)."""
    key = [int(seed) & 0xFFFFFFFF, zlib.crc32(obj.encode()), STREAMS["teacher"]]
    return int(np.random.SeedSequence(key).generate_state(1, np.uint32)[0])


def _write_json(path: Path, data) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(path)


def _summary_line(summary: Mapping) -> str:
    return (
        f"  s={summary['s']} e_r={summary['e_r']} e_p={summary['e_p']} "
        f"ignored={summary['ignored']} r_rp={num(summary['r_rp'])} r_r={num(summary['r_r'])} "
        f"trials={summary['trials']}"
    )


class _Session:
    """One reproduction: what its runs are given, and its record in the manifest (rewritten
    after every step, so that a killed session leaves its steps behind). Its steps may run in
    threads of their own (run_graph.py): the manifest and the lines said are behind a lock."""

    def __init__(self, out: Path, manifest: dict, record: dict, seed: int, run_kwargs: dict,
                 say: Callable[[str], None], objs: list[str], profile: Profile,
                 rows: list[str], prefix: str = "",
                 sources: Mapping[str, str] | None = None,
                 teacher_grasps: int | None = None) -> None:  # fmt: skip
        self.out = out
        self.manifest_path = out / MANIFEST
        self.manifest = manifest
        self.record = record
        self.seed = seed
        self.run_kwargs = run_kwargs
        self.objs, self.profile, self.rows = objs, profile, rows
        self.sources = dict(sources or {})  # name -> what loads it (a YAML path), for users'
        self.teacher_grasps = teacher_grasps  # None: no teacher-initialised learning
        self.prefix = prefix  # before each line said while sessions' steps run together
        self.concurrent = False
        self._say = say
        self.lock = threading.Lock()
        self.t0 = time.perf_counter()

    def source(self, obj: str) -> str:
        """What loads the object named `obj`: its YAML path, or the name of a shipped one."""
        return self.sources.get(obj, obj)

    def quotas(self, obj: str) -> RowQuotas:
        return quotas_of(self.profile, obj)

    def say(self, line: str) -> None:
        with self.lock:
            self._say(f"{self.prefix}{line}" if self.concurrent else line)

    def step(self, obj: str, name: str, t0: float, skipped: bool = False) -> None:
        """Record one step (its wall time since t0, none when skipped) and the session's."""
        wall = 0.0 if skipped else time.perf_counter() - t0
        with self.lock:
            self.record["steps"].append(
                {"object": obj, "step": name, "skipped": skipped, "wall_s": wall}
            )
            self.record["wall_s"] = time.perf_counter() - self.t0
            _write_json(self.manifest_path, self.manifest)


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
    runner: Callable[[experiment.RunSpec, int], experiment.TrialRunner] | None = None,
    command: str | None = None,
    log=None,
    rows: Sequence[str] = MODES,
    overrides: Sequence[str] = (),
    backend: str | experiment.Backend = "local",
    address: str | None = None,
    initial: str | None = None,
) -> Path:
    """Run the protocol (module docstring) into `out`, then write the report; its path.

    A folder that already holds a reproduction is refused unless `resume`, which skips
    finished runs and continues the others from their logs. `runner` is a TrialRunner
    factory (tests; default: the simulated robot); `command` is recorded as the command that
    produced the runs; `log` (callable taking one line) hears about progress. `rows`: which
    of MODES to run, in their order (`graspexp ablate` runs the first two); `overrides`:
    --set KEY=VALUE for every run, after the profile's (e.g. platform.profile=ideal).
    `backend`, `address`: where the runs' chains run (experiment.make_backend), one backend
    (one Ray instance or connection) for all of them. A run that fails on a backend that runs
    several at once is reported in one line while the others go on; then GraspexpError, and
    no report until --resume has finished them. `initial`: None, or "teacher" for a
    teacher-initialised learning beside the vision one (module docstring).
    """
    kwargs = dict(objects=objects, workers=workers, seed=seed, quick=quick, resume=resume,
                  config=config, progress=progress, runner=runner, command=command, log=log,
                  rows=rows, overrides=overrides, initial=initial)  # fmt: skip
    with experiment.open_backend(backend, address) as chosen:
        session = _prepare(Path(out), chosen, **kwargs)
        _run_sessions([session], chosen)
    session.say("report")
    return write_report(session.out)


class Job(NamedTuple):
    """One reproduction of several (reproduce_all): its folder, reproduce's keywords, the
    line said before it when reproductions run one after another, and the prefix of its lines
    when they run together."""

    out: Path
    kwargs: dict
    heading: str
    prefix: str


def reproduce_all(
    jobs: Sequence[Job],
    *,
    backend: str | experiment.Backend = "local",
    address: str | None = None,
    log: Callable[[str], None] | None = None,
) -> list[Path]:
    """Several reproductions (a sweep's seeds, an ablation's settings) on one backend; their
    reports' paths. The local backend runs them one after another (`reproduce` each); one that
    takes several runs at once gets every run of every reproduction as soon as what it needs
    has finished. A failed run is reported in one line, the others go on, and then
    GraspexpError (no report is written while a run of its reproduction is unfinished)."""
    say = log or (lambda line: None)
    with experiment.open_backend(backend, address) as chosen:
        if not hasattr(chosen, "parallel_runs"):  # asked once the workers are known
            paths = []
            for job in jobs:
                say(job.heading)
                paths.append(reproduce(job.out, backend=chosen, log=log, **job.kwargs))
            return paths
        sessions = [_prepare(Path(job.out), chosen, **{"log": log, **job.kwargs}, prefix=job.prefix)
                    for job in jobs]  # fmt: skip
        _run_sessions(sessions, chosen)
    for session in sessions:
        session.say("report")
    return [write_report(session.out) for session in sessions]


def _prepare(
    out: Path,
    backend: experiment.Backend,
    *,
    objects: Sequence[str] | None = None,
    workers: int | None = None,
    seed: int | None = None,
    quick: bool = False,
    resume: bool = False,
    config: str | Path | None = None,
    progress: bool | None = None,
    runner: Callable[[experiment.RunSpec, int], experiment.TrialRunner] | None = None,
    command: str | None = None,
    log=None,
    rows: Sequence[str] = MODES,
    overrides: Sequence[str] = (),
    prefix: str = "",
    initial: str | None = None,
) -> _Session:
    """Check reproduce's arguments and open (or continue) the folder's manifest: the session
    whose steps `_run_sessions` runs."""
    if initial is not None and initial not in INITIALS:
        raise ConfigError(
            f"--initial {initial!r}: expected {' or '.join(map(repr, INITIALS))} (without "
            "--initial, learning starts from the vision density only)"
        )
    cfg, exp_path = load_reproduce(config)
    profile_name = "quick" if quick else "full"
    profile = cfg.profiles[profile_name]
    sources = _check_objects(list(objects) if objects else list(cfg.objects), profile,
                             profile_name)  # fmt: skip
    objs = list(sources)
    if "initial" not in rows or any(r not in MODES for r in rows):
        raise ConfigError(f"rows {list(rows)}: expected 'initial' and any of {', '.join(MODES)}")
    rows = [m for m in MODES if m in rows]
    seed = cfg.seed if seed is None else int(seed)
    workers = cfg.workers if workers is None else int(workers)
    all_overrides = [*profile.overrides, *overrides]
    manifest = _open_manifest(out, profile_name, seed, resume, all_overrides)
    manifest["config"] = str(
        Path(config) if config else REPRODUCE_CONFIG.relative_to(CONFIG_DIR.parent)
    )
    manifest["overrides"] = all_overrides
    manifest["rows"] = rows
    manifest["command"] = command or manifest.get("command")
    teacher = initial == "teacher" or manifest.get("initial") == "teacher"
    if teacher:
        manifest["initial"] = "teacher"
    for obj in objs:
        if obj not in manifest["objects"]:
            manifest["objects"].append(obj)
    manifest.setdefault("quotas", {})
    manifest.setdefault("seeds", {})
    for obj in objs:
        manifest["quotas"][obj] = quotas_of(profile, obj).model_dump()
        manifest["seeds"][obj] = {row: row_seed(seed, obj, row) for row in MODES}
    users = {o: src for o, src in sources.items() if src != o}
    if users:
        manifest.setdefault("object_configs", {}).update(users)
    record = {"command": command, "workers": workers, "backend": backend.name,
              "objects": objs, "steps": [], "wall_s": 0.0}  # fmt: skip
    manifest["sessions"].append(record)
    out.mkdir(parents=True, exist_ok=True)
    _write_json(out / MANIFEST, manifest)
    run_kwargs = dict(config=exp_path, workers=workers, resume=resume, progress=progress,
                      overrides=all_overrides, runner=runner, backend=backend)  # fmt: skip
    return _Session(out, manifest, record, seed, run_kwargs, log or (lambda line: None),
                    objs, profile, rows, prefix, sources,
                    cfg.teacher_grasps if teacher else None)  # fmt: skip


def _slots(backend: experiment.Backend, sessions: Sequence[_Session]) -> int:
    """How many runs the backend takes at once (1: one after another, the local backend),
    for runs of as many workers as the sessions' largest (a Ray instance that the backend
    starts has as many CPUs)."""
    parallel = getattr(backend, "parallel_runs", None)
    if parallel is None:
        return 1
    return parallel(max(s.run_kwargs["workers"] for s in sessions))


def _run_sessions(sessions: Sequence[_Session], backend: experiment.Backend) -> None:
    """Every session's steps: one after another (_run_object), or, on a backend that takes
    several runs at once, as a graph (module docstring); GraspexpError when any failed."""
    slots = _slots(backend, sessions)
    if slots <= 1:
        for session in sessions:
            for obj in session.objs:
                _run_object(obj, session.out / obj, session, session.rows)
        return
    steps: list[run_graph.Step] = []
    stages: list[list[tuple[run_graph.Step, list[str]]]] = [[], [], []]
    for session in sessions:
        session.concurrent = True
        session.run_kwargs["progress"] = False  # one bar per run would overwrite the others
        for obj in session.objs:
            root, at = session.out / obj, f"{session.prefix}{obj}"
            stages[0].append((run_graph.Step(
                f"{at} initial density",
                lambda o=obj, r=root, s=session: _initial_density(o, r, s, backend.call),
            ), []))  # fmt: skip
            for row in session.rows:
                step = run_graph.Step(
                    f"{at} {row}",
                    lambda o=obj, r=root, w=row, s=session: _run_row(o, r, w, s.quotas(o), s),
                )
                need = [f"{at} initial density"] if row == "initial" else [f"{at} initial"]
                stages[1 if row == "initial" else 2].append((step, need))
            if session.teacher_grasps is not None:
                _teacher_steps(obj, session, backend, stages)
    index: dict[str, int] = {}
    for stage in stages:  # earlier stages first: among ready steps, the longest paths start
        for step, need in stage:
            index[step.label] = len(steps)
            steps.append(run_graph.Step(step.label, step.run, tuple(index[n] for n in need)))
    say = sessions[0].say if len(sessions) == 1 else _shared_say(sessions)
    failed = run_graph.run_steps(steps, slots, say)
    if failed:
        raise GraspexpError(
            f"{len(failed)} of {len(steps)} steps failed ({'; '.join(failed)}), the others "
            "finished: run the same command with --resume to continue"
        )


def _teacher_steps(obj: str, session: _Session, backend: experiment.Backend,
                   stages: list[list[tuple[run_graph.Step, list[str]]]]) -> None:  # fmt: skip
    """The object's teacher steps for the graph: the teacher's density (a task of the
    backend's, as the initial density), then its rows, each needing the one before."""
    at = f"{session.prefix}{obj} teacher"
    root = session.out / experiment.TEACHER_DIR / obj
    stages[0].append((run_graph.Step(
        f"{at} density", lambda: _teacher_density(obj, root, session, backend.call)
    ), []))  # fmt: skip
    need = f"{at} density"
    for row in _teacher_rows(session.rows):
        step = run_graph.Step(f"{at} {row}", lambda w=row: _teacher_row(obj, root, w, session))
        stages[1 if row == "initial" else 2].append((step, [need]))
        need = f"{at} {row}"


def _shared_say(sessions: Sequence[_Session]) -> Callable[[str], None]:
    """The lines of the sessions' graph (not of one session): said without a prefix."""
    lock, say = threading.Lock(), sessions[0]._say

    def said(line: str) -> None:
        with lock:
            say(line)

    return said


def quotas_of(profile: Profile, obj: str) -> RowQuotas:
    """The profile's quotas of the object named `obj`, else its `default_quotas`."""
    quotas = profile.quotas.get(obj) or profile.default_quotas
    if quotas is None:
        known = ", ".join(profile.quotas)
        raise ConfigError(f"{obj!r}: no quotas in the profile and no default (known: {known})")
    return quotas


def _check_objects(objs: Sequence[str], profile: Profile, profile_name: str) -> dict[str, str]:
    """{name: source} of the objects named (configs/objects/ names or YAML paths), in their
    order; ConfigError unless each has a config, a name of its own and quotas in the profile
    (its own or the profile's `default_quotas`)."""
    if not objs:
        raise ConfigError("--objects: no object named")
    sources: dict[str, str] = {}
    for obj in objs:
        name, source = object_identity(obj)
        if name in sources and sources[name] != source:
            raise ConfigError(f"--objects: two objects are named {name!r} ({sources[name]}, "
                              f"{source}); give one another name (key: name)")  # fmt: skip
        if name not in profile.quotas and profile.default_quotas is None:
            known = ", ".join(profile.quotas)
            raise ConfigError(f"{name!r}: no quotas in profile {profile_name!r} (known: {known})")
        sources[name] = source
    return sources


def _open_manifest(
    out: Path, profile_name: str, seed: int, resume: bool, overrides: Sequence[str]
) -> dict:
    """The manifest to continue (`resume`, same profile, seed and overrides) or a new one; a
    folder that holds a reproduction is refused without `resume`."""
    manifest = read_manifest(out)
    if manifest is None:
        return {"format": FORMAT, "profile": profile_name, "seed": seed, "objects": [],
                "out": str(out), "sessions": []}  # fmt: skip
    if not resume:
        raise GraspexpError(
            f"{out} already holds a reproduction: pass --resume to continue it, "
            "or choose another --out"
        )
    if manifest.get("profile") != profile_name or manifest.get("seed") != seed:
        raise GraspexpError(
            f"{out / MANIFEST}: made with profile {manifest.get('profile')!r} and seed "
            f"{manifest.get('seed')}; resume with the same (--quick, --seed)"
        )
    if manifest.get("overrides", list(overrides)) != list(overrides):
        raise GraspexpError(
            f"{out / MANIFEST}: made with the overrides {manifest['overrides']}, not "
            f"{list(overrides)}; resume with the same"
        )
    return manifest


def _run_object(obj: str, root: Path, session: _Session, rows: Sequence[str] = MODES) -> None:
    """One object's protocol in `root`: its initial density, then each of `rows` in turn;
    then, when the session has a teacher, the teacher's density and rows."""
    _initial_density(obj, root, session)
    for row in rows:
        _run_row(obj, root, row, session.quotas(obj), session)
    if session.teacher_grasps is None:
        return
    teacher_root = session.out / experiment.TEACHER_DIR / obj
    _teacher_density(obj, teacher_root, session)
    for row in _teacher_rows(rows):
        _teacher_row(obj, teacher_root, row, session)


def _teacher_rows(rows: Sequence[str]) -> list[str]:
    return [r for r in TEACHER_ROWS if r in rows]


def initial_density_file(obj: str, config) -> bytes:
    """The object's initial density (experiment.ensure_initial_density) built here, as the
    bytes of its .npz file: what a task on another node sends back."""
    with tempfile.TemporaryDirectory(prefix="graspexp-initial-") as tmp:
        path = Path(tmp) / "initial.npz"
        experiment.ensure_initial_density(obj, path, config)
        return path.read_bytes()


def _initial_density(obj: str, root: Path, session: _Session, call: Callable | None = None) -> None:
    """The object's visual model and initial density in `root` unless it is there: built in
    this process, or (`call`: the backend's, e.g. a Ray task) elsewhere and written here."""
    t0 = time.perf_counter()
    initial_path = experiment.density_path(root, "initial")
    skipped = initial_path.is_file()
    if not skipped:
        session.say(f"{obj}: visual model and initial density")
        kw = session.run_kwargs
        source = session.source(obj)
        *_, run_config = experiment._setup(
            source, kw["config"], session.profile.overrides, session.seed, kw["workers"]
        )
        if call is None:
            experiment.ensure_initial_density(source, initial_path, run_config,
                                              progress=kw["progress"])  # fmt: skip
        else:
            data = call(initial_density_file, source, run_config, name=f"graspexp {obj} h")
            initial_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = initial_path.with_suffix(".npz.tmp")
            tmp.write_bytes(data)
            tmp.replace(initial_path)
    session.step(obj, "initial_density", t0, skipped)


def _run_row(obj: str, root: Path, row: str, quotas: RowQuotas, session: _Session,
             initial: Path | None = None, name: str | None = None,
             who: str | None = None) -> None:  # fmt: skip
    """One row's run, skipped when it has finished or when no empirical density was learned
    (the initial row had no success). initial: the density file the learning explores from
    (experiment.learn's), None for the vision one; name: the step's (default: the row); who:
    the run's name in the lines said (default: the object)."""
    key, quota = quotas.of(row)
    name, who = name or row, who or obj
    t0 = time.perf_counter()
    empirical = experiment.density_path(root, "empirical").is_file()
    if row != "initial" and not empirical:
        session.step(obj, name, t0, skipped=True)
        return
    done = run_finished(root / row, key, quota)
    if row == "initial":
        done = done and (empirical or run_successes(root / row) == 0)
    if done:
        session.step(obj, name, t0, skipped=True)
        return
    session.say(f"{who}: {row} ({quota} {key})")
    s = row_seed(session.seed, obj, row)
    common = session.run_kwargs
    if row == "initial":
        given = {} if initial is None else {"initial": initial}
        try:
            summary = experiment.learn(
                session.source(obj), out=root, seed=s, successes=quota, **given, **common
            )
        except GraspexpError:
            if run_successes(root / row) != 0:
                raise
            line = _summary_line(read_summary(root / row))
            session.say(f"{who} {row} done:{line[1:]}" if session.concurrent else line)
            session.say(f"{who}: no success, so no empirical density: its other rows are not run")
            session.step(obj, name, t0)
            return
    elif row in ("empirical", "discriminative"):
        summary = experiment.evaluate(
            session.source(obj), discriminative=row == "discriminative", out=root, seed=s,
            successes=quota, **common,
        )  # fmt: skip
    else:
        summary = experiment.evaluate(
            session.source(obj), best_achievable=True, out=root, seed=s, trials=quota, **common
        )
    line = _summary_line(summary)
    session.say(f"{who} {row} done:{line[1:]}" if session.concurrent else line)
    session.step(obj, name, t0)


# --------------------------------------------------------------------------- the teacher


def teacher_density_path(root: Path) -> Path:
    """The teacher's density in a teacher folder (`<out>/teacher/<object>`)."""
    return experiment.density_path(root, "teacher")


def _write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def _teacher_density(obj: str, root: Path, session: _Session, call: Callable | None = None) -> None:
    """The object's teacher grasps (root/grasps.csv) and density (teacher_density_path) unless
    the density is there, built in this process or (`call`) elsewhere; the manifest's
    `teacher` records each object's seed and grasps."""
    t0 = time.perf_counter()
    path = teacher_density_path(root)
    skipped = path.is_file()
    if not skipped:
        session.say(f"{obj}: the teacher's antipodal grasps and their density")
        kw = session.run_kwargs
        source = session.source(obj)
        *_, run_config = experiment._setup(source, kw["config"], kw["overrides"], session.seed,
                                           kw["workers"])  # fmt: skip
        seed, n = teacher_seed(session.seed, obj), session.teacher_grasps
        if call is None:
            csv, npz, found = teacher_density_file(source, run_config, seed, n)
        else:
            csv, npz, found = call(teacher_density_file, source, run_config, seed, n,
                                   name=f"graspexp {obj} teacher")  # fmt: skip
        with session.lock:  # recorded before the density, which says the step is done
            session.manifest.setdefault("teacher", {})[obj] = {
                "seed": seed, "grasps_asked": n, "grasps": found,
                "density": str(path.relative_to(session.out)),
            }  # fmt: skip
            _write_json(session.manifest_path, session.manifest)
        _write_bytes(root / "grasps.csv", csv)
        _write_bytes(path, npz)
    session.step(obj, "teacher_density", t0, skipped)


def _teacher_row(obj: str, root: Path, row: str, session: _Session) -> None:
    """One teacher row (TEACHER_ROWS) in `root`, with the vision row's quota and seed."""
    initial = teacher_density_path(root) if row == "initial" else None
    _run_row(obj, root, row, session.quotas(obj), session, initial=initial,
             name=f"teacher_{row}", who=f"{obj} teacher")  # fmt: skip
