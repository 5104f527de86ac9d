"""Hulls: the convex decomposition of the shipped objects, and its cache.

coacd only runs here on small meshes in tmp_path (a box takes well under a second).
"""

from __future__ import annotations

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
    """Count coacd runs, each as its coacd.run_coacd keywords (the real coacd still runs, in
    its child process)."""
    calls = []
    real = hulls._bounded_coacd

    def counting(mesh, params, *args, **kwargs):
        calls.append(hulls.coacd_options(mesh, params))
        return real(mesh, params, *args, **kwargs)

    monkeypatch.setattr(hulls, "_bounded_coacd", counting)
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


# --- meshes that are not watertight ---------------------------------------------------------------

#: A coarse, quick decomposition: a 40 mm open box in seconds (the defaults take minutes here).
QUICK = {"preprocess_resolution": 15, "threshold": 0.25, "max_convex_hull": 5,
         "mcts_iterations": 5, "mcts_nodes": 4, "mcts_max_depth": 1, "resolution": 200}  # fmt: skip


def open_box_with_fin(a: float = 0.04) -> trimesh.Trimesh:
    """A box of side `a` (m) without its top, zero-thickness walls, and a fin (one triangle)
    on a vertical edge: three faces on that edge, so no hole filling can close it."""
    box = trimesh.creation.box(extents=[a, a, a]).apply_translation([0, 0, a / 2])
    box.update_faces(~np.all(np.isclose(box.triangles[:, :, 2], a), axis=1))
    box.remove_unreferenced_vertices()
    v = np.asarray(box.vertices)
    i = int(np.argmin(np.linalg.norm(v - [a / 2, a / 2, 0], axis=1)))
    j = int(np.argmin(np.linalg.norm(v - [a / 2, a / 2, a], axis=1)))
    fin = np.vstack([v, [[a / 2 + 0.01, a / 2 + 0.01, a / 2]]])
    return trimesh.Trimesh(fin, np.vstack([box.faces, [[i, j, len(v)]]]), process=False)


def test_an_open_mesh_is_remeshed_into_hulls_that_hold_its_shape(tmp_path, coacd_calls):
    open_box_with_fin().export(tmp_path / "tray.stl")
    path = write_yaml(tmp_path / "tray.yaml", {"mesh": "tray.stl", "mass": 0.05, "coacd": QUICK})
    with pytest.warns(UserWarning, match="cannot be filled"):
        model = load_object(path, cache_dir=tmp_path / "cache", progress=False)
    assert not model.mesh.is_watertight
    assert coacd_calls[-1]["preprocess_mode"] == "on"  # auto: on for an open mesh
    # Every point of the open surface is in a hull or within one voxel (40 mm / 15) of one ...
    pts, _ = trimesh.sample.sample_surface(model.mesh, 2000, seed=1)
    assert np.all(hull_excess(model.hulls, np.asarray(pts)) <= 0.04 / 15)
    # ... and the walls stay walls: the inside of the box is empty, its volume a fraction.
    assert (hull_excess(model.hulls, np.array([[0, 0, 0.02], [0.008, -0.008, 0.03]])) > 0.003).all()
    assert sum(h.volume for h in model.hulls) < 0.8 * 0.04**3
    for h in model.hulls:
        assert h.is_watertight and h.is_convex
    # The hulls are cached: the second load runs no coacd.
    with pytest.warns(UserWarning):
        load_object(path, cache_dir=tmp_path / "cache", progress=False)
    assert len(coacd_calls) == 1


def test_coacd_past_its_time_limit_is_a_one_line_error_with_the_remedy(tmp_path):
    import time

    mesh = open_box_with_fin()
    params = CoacdConfig(time_limit_s=0.2)  # the defaults take far longer on an open mesh
    t0 = time.perf_counter()
    with pytest.raises(hulls.MeshError) as err:
        hulls.convex_decomposition(mesh, params, name="tray", cache_dir=tmp_path, progress=False)
    assert time.perf_counter() - t0 < 5.0
    text = str(err.value)
    assert "\n" not in text and "time_limit_s = 0.2 s on a mesh that is not watertight" in text
    assert "threshold" in text and "preprocess_resolution" in text
    assert not list(tmp_path.glob("*.npz"))


def test_the_time_limit_is_not_part_of_the_cache_key():
    box = trimesh.creation.box(extents=[0.02, 0.03, 0.04])
    assert hull_cache_key(box, CoacdConfig(time_limit_s=5)) == hull_cache_key(box, CoacdConfig())


def test_an_open_mesh_gets_the_open_mesh_defaults_for_the_keys_its_yaml_leaves_out():
    open_box, box = open_box_with_fin(), trimesh.creation.box(extents=[0.02, 0.03, 0.04])
    assert hulls.effective_params(box, CoacdConfig()) == CoacdConfig()
    got = hulls.effective_params(open_box, CoacdConfig())
    assert got == CoacdConfig(**hulls.OPEN_MESH_DEFAULTS)
    mine = hulls.effective_params(open_box, CoacdConfig(threshold=0.03))
    assert mine.threshold == 0.03 and mine.preprocess_resolution == 30
    # The key covers what coacd ran with: an explicit default is not an unset key.
    cache_keys = {hull_cache_key(open_box, p) for p in (got, mine)}
    assert len(cache_keys) == 2
