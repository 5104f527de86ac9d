"""A user's object named by its YAML file: its name (not the file's path) in the summary, the
log header, the output folder, the table and the report; `reproduce --objects a.yaml,b.yaml`
runs the protocol on such objects (stand-in robot and initial densities: no cameras)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import trimesh
from object_helpers import write_yaml
from test_reproduce import _initial, make_fake

from graspexp import experiment, objects, replay, reproduce
from graspexp.density import GraspDensity
from graspexp.log import scan

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture
def user_objects(tmp_path, monkeypatch):
    """Two user objects in their own folder, a carton (named by its YAML's `name`) and a
    bottle (named by its file), their hulls cached in tmp_path; their YAML paths."""
    monkeypatch.setattr(objects, "OBJECT_ASSETS_DIR", tmp_path / "assets")
    folder = tmp_path / "mine"
    folder.mkdir()
    trimesh.creation.box(extents=[0.04, 0.05, 0.1]).export(folder / "carton.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.12, sections=16).export(folder / "can.stl")
    quick = {"threshold": 0.2, "max_convex_hull": 2}
    a = write_yaml(folder / "carton.yaml",
                   {"name": "milk", "mesh": "carton.stl", "mass": 0.1, "coacd": quick})  # fmt: skip
    b = write_yaml(folder / "bottle.yaml", {
        "mesh": "can.stl", "mass": 0.1, "coacd": quick,
        "symmetries": [{"axis": [0, 0, 1], "angle_deg": 90}],
    })  # fmt: skip
    return a, b


def test_an_object_is_named_by_its_name_and_loaded_by_its_path(user_objects):
    a, b = user_objects
    assert objects.object_identity(a) == ("milk", str(a.resolve()))
    assert objects.object_identity(b) == ("bottle", str(b.resolve()))
    assert objects.object_identity("pan") == ("pan", "pan")
    assert objects.object_identity(REPO / "configs" / "objects" / "knife.yaml") == (
        "knife",
        "knife",
    )
    assert experiment.object_dir(str(a), None) == Path("runs") / "milk"


def test_learn_on_a_yaml_reports_the_objects_name(user_objects, tmp_path, monkeypatch):
    a, _ = user_objects
    monkeypatch.chdir(tmp_path)  # the default output folder, runs/NAME/
    _initial(experiment.density_path(Path("runs") / "milk", "initial"))
    summary = experiment.learn(str(a), seed=1, workers=1, successes=2, progress=False,
                               runner=make_fake)  # fmt: skip
    assert summary["object"] == "milk"
    assert Path(summary["log_path"]).parts[:3] == ("runs", "milk", "initial")
    assert json.loads(Path(summary["summary_path"]).read_text())["object"] == "milk"
    header = scan(Path(summary["log_path"])).header
    assert header["object"] == "milk" and header["object_config"] == str(a.resolve())
    mesh = replay._object_mesh(header)  # what `graspexp replay` draws
    assert mesh is not None and len(mesh.faces) == 12
    assert "| milk " in experiment.table([Path("runs")])
    assert Path(summary["density_path"]).is_file()


def test_a_shipped_objects_header_is_as_before(tmp_path):
    spec = experiment.RunSpec(object="pan", mode="initial", run_dir=tmp_path, density_path=None,
                              seed=1, workers=1, max_trials=5, successes=1)  # fmt: skip
    assert "object_config" not in spec.header() and spec.object_source == "pan"


def test_reproduce_runs_the_protocol_on_user_yamls(user_objects, tmp_path):
    a, b = user_objects
    out = tmp_path / "out"
    for name in ("milk", "bottle"):
        _initial(experiment.density_path(out / name, "initial"), seed=len(name))
    path = reproduce.reproduce(out, objects=[str(a), str(b)], quick=True, workers=1,
                               progress=False, runner=make_fake, command="test")  # fmt: skip
    manifest = json.loads((out / "reproduce.json").read_text())
    assert manifest["objects"] == ["milk", "bottle"]
    assert manifest["object_configs"] == {"milk": str(a.resolve()), "bottle": str(b.resolve())}
    assert manifest["quotas"]["milk"] == {
        "initial_successes": 3,
        "empirical_successes": 2,
        "best_achievable_trials": 3,
    }  # the quick default
    rows = json.loads((out / "table.json").read_text())
    assert {(r["object"], r["row"]) for r in rows} >= {
        (o, m) for o in ("milk", "bottle") for m in ("initial", "empirical", "best_achievable")
    }
    for name in ("milk", "bottle"):
        for row in ("initial", "empirical", "best_achievable"):
            summary = json.loads((out / name / row / "summary.json").read_text())
            assert summary["object"] == name and summary["quota_met"]
        assert (out / f"projections_{name}.png").is_file()
    text = path.read_text()
    assert "milk" in text and str(a) not in text
    # The bottle's symmetries (a quarter turn about z: 4 rotations) reach its empirical density.
    emp = GraspDensity.load(experiment.density_path(out / "bottle", "empirical"))
    s = json.loads((out / "bottle" / "initial" / "summary.json").read_text())["s"]
    assert len(emp) == 4 * s


def test_two_objects_of_one_name_are_refused(user_objects, tmp_path):
    a, _ = user_objects
    twin = write_yaml(tmp_path / "twin.yaml", {"name": "milk", "mesh": str(a.parent / "carton.stl"),
                                               "mass": 0.1})  # fmt: skip
    with pytest.raises(reproduce.ConfigError, match="two objects are named 'milk'"):
        reproduce.reproduce(tmp_path / "o", objects=[str(a), str(twin)], quick=True)


def test_the_example_objects_load_from_their_yaml(tmp_path):
    """examples/objects/: the box and the bottle (symmetric every 45 deg: 8 rotations) load;
    the mug's mesh is open and cannot be closed by filling holes (its hulls, remeshed, take a
    minute: tests/test_hulls.py checks that path on a small open box)."""
    from graspexp.meshes import read_mesh

    folder = REPO / "examples" / "objects"
    box = objects.load_object(folder / "box.yaml", cache_dir=tmp_path, progress=False)
    bottle = objects.load_object(folder / "bottle.yaml", cache_dir=tmp_path, progress=False)
    assert (box.name, len(box.symmetries)) == ("box", 2)
    assert (bottle.name, len(bottle.symmetries)) == ("bottle", 8)
    assert box.mesh.extents.max() < 0.12 and bottle.mesh.extents[:2].max() < 0.07  # the stroke
    with pytest.warns(UserWarning, match="cannot be filled"):
        mug = read_mesh(folder / "mug.stl")
    assert not mug.is_watertight


def test_a_slow_step_shows_its_label_only_when_progress_is_on(capsys):
    from graspexp.run_progress import step_progress

    with step_progress("mug: convex decomposition (coacd)", False, limit_s=300):
        pass
    assert capsys.readouterr().err == ""
    with step_progress("mug: convex decomposition (coacd)", True, limit_s=300):
        pass
    assert "mug: convex decomposition (coacd) (limit 300 s)" in capsys.readouterr().err
