"""Objects: loading a config into an ObjectModel (shipped objects, a dropped-in mesh file),
and bad configs.

The shipped objects load from the committed caches; coacd only runs here on small meshes in
tmp_path (a box takes well under a second). The generated meshes and their frames are in
test_meshes.py, the convex decomposition and its cache in test_hulls.py, the symmetries in
test_symmetries.py, the resting poses in test_stable_poses.py.
"""

from __future__ import annotations

import coacd
import numpy as np
import pytest
import trimesh
import yaml
from object_helpers import SHIPPED, write_yaml

from graspexp import hulls
from graspexp.config import CONFIG_DIR
from graspexp.errors import ConfigError
from graspexp.objects import load_object, object_names


@pytest.fixture
def no_coacd(monkeypatch):
    """Make any coacd run fail the test."""

    def boom(*args, **kwargs):
        raise AssertionError("coacd.run_coacd was called")

    monkeypatch.setattr(coacd, "run_coacd", boom)
    monkeypatch.setattr(hulls, "_bounded_coacd", boom)


# --- shipped objects ------------------------------------------------------------------------------


def test_object_names_lists_the_shipped_configs():
    assert set(SHIPPED) <= set(object_names())
    assert object_names() == sorted(p.stem for p in (CONFIG_DIR / "objects").glob("*.yaml"))


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_object_takes_its_values_from_yaml(name, no_coacd):
    model = load_object(name)
    data = yaml.safe_load((CONFIG_DIR / "objects" / f"{name}.yaml").read_text())
    assert model.name == name
    assert model.mass == pytest.approx(data["mass"])
    assert model.friction == pytest.approx(data["friction"])
    assert model.rgba == pytest.approx(tuple(data["rgba"]))
    assert model.config_path.name == f"{name}.yaml"
    assert model.mesh.is_watertight and model.mesh.volume > 0
    # Vision needs contrast with a mid-grey floor: a saturated colour.
    rgb = np.array(model.rgba[:3])
    assert rgb.max() - rgb.min() > 0.5


def test_every_shipped_object_loads_from_the_committed_cache_without_coacd(no_coacd):
    for name in object_names():
        first = load_object(name)
        second = load_object(name)
        assert len(first.hulls) == len(second.hulls) > 0
        for a, b in zip(first.hulls, second.hulls, strict=True):
            np.testing.assert_array_equal(a.vertices, b.vertices)


# --- custom meshes --------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", ["stl", "obj"])
def test_a_dropped_mesh_with_a_three_line_yaml_is_a_working_object(tmp_path, suffix):
    shape = trimesh.boolean.union(
        [
            trimesh.creation.box(extents=[60, 20, 20]),
            trimesh.creation.box(extents=[20, 20, 50]).apply_translation([20, 0, 25]),
        ],
        engine="manifold",
    )  # an L in millimetres
    shape.export(tmp_path / f"ell.{suffix}")
    path = tmp_path / "ell.yaml"
    path.write_text(f"shape: mesh\nmesh: ell.{suffix}\nmass: 0.1\nscale: 0.001\n")
    model = load_object(path, cache_dir=tmp_path / "cache")
    assert model.name == "ell"
    assert model.mass == 0.1 and model.friction > 0 and len(model.rgba) == 4
    assert model.mesh.extents == pytest.approx([0.06, 0.02, 0.06])
    assert model.mesh.volume == pytest.approx(shape.volume * 1e-9, rel=1e-6)
    assert len(model.symmetries) == 1
    ratio = sum(h.volume for h in model.hulls) / model.mesh.volume
    assert 0.95 <= ratio <= 1.6


# --- bad configs ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"mesh": "a.stl", "mass": 0.0}, "mass"),
        ({"mesh": "a.stl", "mass": -1.0}, "mass"),
        ({"mesh": "a.stl"}, "mass"),
        ({"shape": "mesh", "mass": 0.1}, "needs a mesh file"),
        ({"shape": "teapot", "mass": 0.1}, "shape"),
        ({"shape": "pan", "mass": 0.1, "dimensions": {"disk_diameter": -0.1}}, "disk_diameter"),
        ({"shape": "pan", "mass": 0.1, "dimensions": {"radius": 0.1}}, "radius"),
        ({"shape": "pan", "mass": 0.1, "colour": [1, 0, 0, 1]}, "colour"),
        ({"mesh": "a.stl", "mass": 0.1, "rgba": [2, 0, 0, 1]}, "rgba"),
        ({"mesh": "a.stl", "mass": 0.1, "scale": 0}, "scale"),
        ({"mesh": "a.stl", "mass": 0.1, "coacd": {"threshold": 0}}, "coacd.threshold"),
    ],
)
def test_bad_configs_are_one_line_errors_naming_the_file(tmp_path, data, message):
    path = write_yaml(tmp_path / "thing.yaml", data)
    with pytest.raises(ConfigError, match=message) as info:
        load_object(path, cache_dir=tmp_path / "cache")
    assert "\n" not in str(info.value) and "thing.yaml" in str(info.value)


def test_unknown_object_name_lists_the_known_ones():
    with pytest.raises(ConfigError, match="pan"):
        load_object("no_such_object")
