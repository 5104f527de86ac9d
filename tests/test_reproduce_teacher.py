"""`reproduce --initial teacher` with test_reproduce's stand-in robot: the teacher's steps in the
graph (and none in the default's), the teacher rows apart from the vision rows (`table` and the
Figure 15 table are the vision rows only, equal to a default run's), the report's comparison
computed from the logs, --resume of an interrupted teacher learning, and a bad --initial."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from graspexp import experiment, report_md, reproduce, run_graph
from graspexp.errors import ConfigError
from graspexp.log import read_header, read_trials
from graspexp.records import MODES
from graspexp.report import Counts
from graspexp.report_teacher import Learning, faster_sentence
from graspexp.workers import LocalBackend
from tests.test_reproduce import _initial, _quick_config, make_fake

TEACHER = "## Vision- and teacher-initialised learning"


def _config(tmp_path: Path, objs=("pan",)) -> Path:
    """test_reproduce's quick protocol, with a teacher of 5 grasps (about a second)."""
    return _quick_config(tmp_path, objs, extra="teacher_grasps: 5\n")


def teacher_better(spec, worker):
    """test_reproduce's stand-in robot, whose outcomes come from the trial seed only: the
    teacher's learning (same row seeds) would draw the vision one's outcomes. Here it draws
    them with the stand-in's empirical-row odds (45% successes, not 20%)."""
    runner = make_fake(spec, worker)
    if experiment.TEACHER_DIR in spec.run_dir.parts and spec.mode == "initial":
        runner.mode = "empirical"
    return runner


def _run(out: Path, cfg: Path, **kw) -> Path:
    if not experiment.density_path(out / "pan", "initial").is_file():
        _initial(experiment.density_path(out / "pan", "initial"))  # no cameras
    kw.setdefault("runner", teacher_better)
    return reproduce.reproduce(out, config=cfg, quick=True, progress=False, command="test", **kw)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A teacher reproduction and a default one of the same protocol."""
    tmp = tmp_path_factory.mktemp("teacher")
    cfg = _config(tmp)
    _run(tmp / "teacher_run", cfg, initial="teacher")
    _run(tmp / "default_run", cfg)
    return tmp / "teacher_run", tmp / "default_run"


def _counts(log: Path) -> tuple[int, Counts]:
    recs = read_trials(log)
    return len(recs), Counts.of(recs)


# --------------------------------------------------------------------------- the outputs


def test_teacher_rows_land_apart_and_learn_from_the_teacher_density(runs):
    out, _ = runs
    t = out / experiment.TEACHER_DIR / "pan"
    assert (t / "grasps.csv").is_file()
    assert reproduce.teacher_density_path(t).is_file()
    assert {p.name for p in t.iterdir() if (p / experiment.LOG_NAME).is_file()} == {
        "initial",
        "empirical",
    }
    head = read_header(t / "initial" / experiment.LOG_NAME)
    assert head["initial_density"]["file"] == str(reproduce.teacher_density_path(t))
    assert "initial_density" not in read_header(out / "pan" / "initial" / experiment.LOG_NAME)
    # the teacher's learning explored from its density: a copy of the teacher's
    teacher_bytes = reproduce.teacher_density_path(t).read_bytes()
    assert experiment.density_path(t, "initial").read_bytes() == teacher_bytes
    # same row seeds as the vision rows, and the quotas met
    for row in ("initial", "empirical"):
        assert read_header(t / row / experiment.LOG_NAME)["seed"] == reproduce.row_seed(
            5, "pan", row
        )
        assert read_header(out / "pan" / row / experiment.LOG_NAME)["seed"] == reproduce.row_seed(
            5, "pan", row
        )
        assert _counts(t / row / experiment.LOG_NAME)[1].s == (4 if row == "initial" else 3)
    manifest = json.loads((out / "reproduce.json").read_text())
    assert manifest["initial"] == "teacher"
    assert manifest["teacher"]["pan"]["seed"] == reproduce.teacher_seed(5, "pan")
    assert manifest["teacher"]["pan"]["grasps"] == 5


def test_table_and_figure15_are_the_vision_rows_only(runs):
    out, default = runs
    vision = json.loads((out / "table.json").read_text())
    assert vision == json.loads((default / "table.json").read_text())
    assert json.loads(experiment.table([out], "json")) == vision
    for r in vision:
        _, c = _counts(out / "pan" / r["row"] / experiment.LOG_NAME)
        assert (r["s"], r["e_r"], r["e_p"]) == (c.s, c.e_r, c.e_p)
    # the teacher's own table, when its folder is named
    rows = json.loads(experiment.table([out / experiment.TEACHER_DIR], "json"))
    assert [r["row"] for r in rows] == ["initial", "empirical"]
    for r in rows:
        _, c = _counts(out / "teacher" / "pan" / r["row"] / experiment.LOG_NAME)
        assert (r["s"], r["e_r"], r["e_p"]) == (c.s, c.e_r, c.e_p)
    # the vision rows' logs are a default run's (same trials)
    for row in MODES:
        a = read_trials(out / "pan" / row / experiment.LOG_NAME)
        b = read_trials(default / "pan" / row / experiment.LOG_NAME)
        assert [(r.seed, r.outcome) for r in a] == [(r.seed, r.outcome) for r in b]


def test_teacher_seed_is_apart_from_the_row_seeds():
    seeds = {reproduce.row_seed(s, o, r) for s in (0, 1) for o in ("pan", "knife") for r in MODES}
    teacher = {reproduce.teacher_seed(s, o) for s in (0, 1) for o in ("pan", "knife")}
    assert len(teacher) == 4 and not seeds & teacher


# --------------------------------------------------------------------------- the report


def _section(text: str) -> list[str]:
    start = text.index(TEACHER)
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None].splitlines()


def test_report_compares_the_learnings_from_the_logs(runs):
    out, default = runs
    assert TEACHER not in (default / "report.md").read_text()
    assert not (default / experiment.TEACHER_DIR).exists()
    lines = _section((out / "report.md").read_text())
    tps = {}
    for who, base in (("vision", out), ("teacher", out / experiment.TEACHER_DIR)):
        for row, title in (("initial", "initial densities"), ("empirical", "empirical densities")):
            n, c = _counts(base / "pan" / row / experiment.LOG_NAME)
            (line,) = [x for x in lines if x.startswith(f"| pan | {who} | {title} |")]
            cells = [x.strip() for x in line.strip("|").split("|")]
            assert cells[3:5] == [str(n), str(c.s)]
            assert cells[5].startswith(f"{n / c.s:.2f} [")
            assert cells[6].startswith(f"{c.s / c.counted:.3f} [")
            assert cells[7].startswith(f"{c.s / (c.s + c.e_r):.3f} [")
            tps[who, row] = n / c.s
    fast, slow = sorted(("vision", "teacher"), key=lambda w: tps[w, "initial"])
    (said,) = [x for x in lines if x.startswith("- pan: ")]
    assert tps[fast, "initial"] < tps[slow, "initial"]
    assert f"the {fast}-initialised learning learned faster" in said
    f, s = tps[fast, "initial"], tps[slow, "initial"]
    assert f"{f:.2f} trials per success against {s:.2f} from {slow}" in said


def test_the_cost_counts_the_teacher_runs_too(runs):
    out, _ = runs
    text = (out / "report.md").read_text()
    logs = [out / "pan" / r / experiment.LOG_NAME for r in MODES]
    logs += [out / "teacher" / "pan" / r / experiment.LOG_NAME for r in ("initial", "empirical")]
    assert f"{sum(len(read_trials(log)) for log in logs)} trials (planner" in text
    assert "| pan | teacher: initial densities |" in text
    assert "- the teacher's grasps and densities: " in text


def test_report_regenerates_byte_for_byte(runs):
    out, _ = runs
    before = (out / "report.md").read_bytes()
    report_md.write_report(out, figures=False)
    report_md.write_report(out)
    assert (out / "report.md").read_bytes() == before


# --------------------------------------------------------------------------- graph and resume


class _Parallel(LocalBackend):
    """The local backend as one that takes several runs at once: the graph's path."""

    def parallel_runs(self, workers: int) -> int:
        return 3

    def call(self, fn, *args, name=None):
        return fn(*args)


def test_the_graph_has_the_teacher_steps_only_with_initial_teacher(tmp_path, monkeypatch):
    graphs = []
    real = run_graph.run_steps

    def recording(steps, slots, say):
        graphs.append(steps)
        return real(steps, slots, say)

    monkeypatch.setattr(run_graph, "run_steps", recording)
    cfg = _config(tmp_path)
    _run(tmp_path / "default", cfg, backend=_Parallel())
    _run(tmp_path / "teacher", cfg, backend=_Parallel(), initial="teacher")
    default, teacher = ({s.label: [steps[i].label for i in s.after] for s in steps}
                        for steps in graphs)  # fmt: skip
    assert not any("teacher" in label for label in default)
    assert {k: v for k, v in teacher.items() if "teacher" not in k} == default
    assert teacher["pan teacher density"] == []
    assert teacher["pan teacher initial"] == ["pan teacher density"]
    assert teacher["pan teacher empirical"] == ["pan teacher initial"]
    t = tmp_path / "teacher" / experiment.TEACHER_DIR / "pan"
    for row in ("initial", "empirical"):
        assert (t / row / experiment.LOG_NAME).is_file()
    assert TEACHER in (tmp_path / "teacher" / "report.md").read_text()


class _BreaksTeacher:
    """test_reproduce's stand-in robot, whose teacher-initialised learning (run from the
    teacher folder) stops with an error at its 3rd trial: a session cut short there."""

    def __call__(self, spec, worker):
        runner = teacher_better(spec, worker)
        if experiment.TEACHER_DIR not in spec.run_dir.parts or spec.mode != "initial":
            return runner
        run, calls = runner.run, []

        def breaking(tlog, seed):
            calls.append(seed)
            if len(calls) == 3:
                raise RuntimeError("robot on fire")
            return run(tlog, seed)

        runner.run = breaking
        return runner


def test_resume_continues_an_interrupted_teacher_learning(tmp_path, runs):
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="on fire"):
        _run(out, cfg, initial="teacher", runner=_BreaksTeacher())
    t = out / experiment.TEACHER_DIR / "pan"
    assert len(read_trials(t / "initial" / experiment.LOG_NAME)) == 2
    assert not (t / "empirical").exists()
    vision = {r: (out / "pan" / r / experiment.LOG_NAME).read_bytes() for r in MODES}
    _run(out, cfg, resume=True)  # without --initial: the manifest says teacher
    assert {r: (out / "pan" / r / experiment.LOG_NAME).read_bytes() for r in MODES} == vision
    steps = json.loads((out / "reproduce.json").read_text())["sessions"][-1]["steps"]
    done = {s["step"]: s["skipped"] for s in steps}
    assert done == {"initial_density": True, **dict.fromkeys(MODES, True),
                    "teacher_density": True, "teacher_initial": False,
                    "teacher_empirical": False}  # fmt: skip
    # the resumed learning is the uninterrupted one's: same trials, same outcomes
    ref = runs[0] / experiment.TEACHER_DIR / "pan"
    for row in ("initial", "empirical"):
        a = read_trials(t / row / experiment.LOG_NAME)
        b = read_trials(ref / row / experiment.LOG_NAME)
        assert [(r.seed, r.outcome) for r in a] == [(r.seed, r.outcome) for r in b]
    assert TEACHER in (out / "report.md").read_text()


def test_a_bad_initial_is_a_one_line_error_before_writing(tmp_path):
    with pytest.raises(ConfigError, match="--initial 'foo': expected 'teacher'"):
        reproduce.reproduce(tmp_path / "o", initial="foo", config=_config(tmp_path), quick=True)
    r = subprocess.run([sys.executable, "-m", "graspexp.cli", "reproduce", "--initial", "foo",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        "error: --initial 'foo': expected 'teacher' (without --initial, learning starts from "
        "the vision density only)"
    ]
    assert not (tmp_path / "o").exists()


def _learning(by: str, trials: int, s: int, e_r: int = 0) -> Learning:
    return Learning("pan", by, "initial", trials, Counts(s, e_r, trials - s - e_r, 0))


def test_the_sentence_follows_the_numbers():
    def said(v, t):
        return faster_sentence("pan", {"vision": {"initial": v}, "teacher": {"initial": t}})

    apart = said(_learning("vision", 400, 10), _learning("teacher", 100, 50))
    assert apart.startswith("pan: the teacher-initialised learning learned faster: 2.00 trials "
                            "per success against 40.00 from vision")  # fmt: skip
    assert "beyond chance" in apart
    close = said(_learning("vision", 100, 10), _learning("teacher", 100, 9))
    assert "the vision-initialised learning learned faster" in close and "within chance" in close
    assert "equally fast" in said(_learning("vision", 50, 5), _learning("teacher", 100, 10))
    none = said(_learning("vision", 50, 5), _learning("teacher", 200, 0))
    assert "vision-initialised learning learned faster" in none and "no success in 200" in none
    assert "neither" in said(_learning("vision", 50, 0), _learning("teacher", 20, 0))
    lacking = faster_sentence("pan", {"vision": {"initial": _learning("vision", 5, 1)}})
    assert lacking == "pan: no comparison: the teacher-initialised learning has no initial row."
