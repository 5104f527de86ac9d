"""Hulls: the convex decomposition of the shipped objects, and its cache.

coacd only runs here on small meshes in tmp_path (a box takes well under a second).
"""

from __future__ import annotations

import coacd
import numpy as np
import pytest
import trimesh
from object_helpers import SHIPPED, hull_excess, write_yaml

from graspexp import hulls
from graspexp.hulls import hull_cache_key
from graspexp.object_config import CoacdConfig
from graspexp.objects import load_object


@pytest.fixture
def coacd_calls(monkeypatch):
    """Count coacd runs (the real coacd still runs)."""
    calls = []
    real = coacd.run_coacd

    def counting(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(coacd, "run_coacd", counting)
    return calls


# --- shipped objects ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_hulls_cover_the_mesh(shipped, name):
    model = shipped[name]
    ratio = sum(h.volume for h in model.hulls) / model.mesh.volume
    assert 0.95 <= ratio <= 1.6
    pts, _ = trimesh.sample.sample_surface(model.mesh, 4000, seed=3)
    excess = hull_excess(model.hulls, np.asarray(pts))
    assert np.mean(excess <= 0.002) > 0.99
    assert np.mean(excess <= 0.0005) > 0.95
    assert 1 <= len(model.hulls) <= 32
    for h in model.hulls:
        assert h.is_watertight and h.is_convex and h.volume > 0
        assert len(h.vertices) <= 128


@pytest.mark.parametrize(
    ("name", "cavity"),
    [
        ("pan", [[0.0, 0.0, 0.012], [0.04, 0.03, 0.015], [-0.05, -0.02, 0.02]]),
        ("basket", [[0.03, 0.02, 0.04], [-0.04, -0.03, 0.06], [0.0, 0.0, 0.1]]),
    ],
)
def test_hulls_do_not_fill_the_cavity(shipped, name, cavity):
    """The fingers must be able to reach inside the pan's rim and the basket's walls."""
    assert (hull_excess(shipped[name].hulls, np.array(cavity)) > 0.002).all()


# --- cache ----------------------------------------------------------------------------------------


def test_cache_is_reused_and_any_mesh_or_coacd_change_misses_it(tmp_path, coacd_calls):
    box = trimesh.creation.box(extents=[0.02, 0.03, 0.04])
    box.export(tmp_path / "block.stl")
    data = {"shape": "mesh", "mesh": "block.stl", "mass": 0.05, "coacd": {"threshold": 0.05}}
    path = write_yaml(tmp_path / "block.yaml", data)
    cache = tmp_path / "cache"
    first = load_object(path, cache_dir=cache)
    assert len(coacd_calls) == 1
    files = sorted((cache / "hulls").glob("block-*.npz"))
    assert len(files) == 1
    second = load_object(path, cache_dir=cache)
    assert len(coacd_calls) == 1  # reused
    np.testing.assert_array_equal(first.hulls[0].vertices, second.hulls[0].vertices)
    # Neither mass nor colour is part of the key.
    write_yaml(path, {**data, "mass": 0.07, "rgba": [0, 0, 1, 1]})
    load_object(path, cache_dir=cache)
    assert len(coacd_calls) == 1
    # A coacd parameter is.
    write_yaml(path, {**data, "coacd": {"threshold": 0.06}})
    load_object(path, cache_dir=cache)
    assert len(coacd_calls) == 2
    assert coacd_calls[-1]["threshold"] == 0.06
    # So is the mesh.
    write_yaml(path, {**data, "scale": 1.5})
    load_object(path, cache_dir=cache)
    assert len(coacd_calls) == 3
    assert len(list((cache / "hulls").glob("block-*.npz"))) == 3


def test_cache_key_covers_mesh_and_every_parameter():
    box = trimesh.creation.box(extents=[0.02, 0.03, 0.04])
    base = hull_cache_key(box, CoacdConfig())
    assert hull_cache_key(box.copy(), CoacdConfig()) == base
    for field, value in [("seed", 1), ("max_vertices", 32), ("resolution", 3000)]:
        assert hull_cache_key(box, CoacdConfig(**{field: value})) != base
    moved = box.copy()
    moved.vertices[0, 0] += 1e-9
    assert hull_cache_key(moved, CoacdConfig()) != base


def test_unreadable_cache_is_recomputed(tmp_path, coacd_calls):
    trimesh.creation.box(extents=[0.02, 0.03, 0.04]).export(tmp_path / "block.stl")
    path = write_yaml(tmp_path / "block.yaml", {"mesh": "block.stl", "mass": 0.05})
    cache = tmp_path / "cache"
    load_object(path, cache_dir=cache)
    (file,) = (cache / "hulls").glob("*.npz")
    file.write_bytes(b"not an npz")
    with pytest.warns(UserWarning, match="unreadable hull cache"):
        model = load_object(path, cache_dir=cache)
    assert len(coacd_calls) == 2 and len(model.hulls) >= 1


def test_reduced_hull_contains_the_original():
    disk = trimesh.creation.cylinder(radius=0.08, height=0.004, sections=64)
    small = hulls._reduce_hull(disk, 32)
    assert len(small.vertices) <= 32
    assert (hull_excess([small], disk.vertices) <= 1e-9).all()
    assert small.volume < 1.25 * disk.volume
