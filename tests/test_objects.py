"""Objects: frames, the convex decomposition and its cache, custom meshes, symmetries, errors.

The shipped objects load from the committed caches; coacd only runs here on small meshes in
tmp_path (a box takes well under a second).
"""

from __future__ import annotations

from pathlib import Path

import coacd
import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial import cKDTree

from graspexp import objects, se3
from graspexp.config import CONFIG_DIR
from graspexp.errors import ConfigError, MeshError
from graspexp.objects import load_object, object_names, stable_poses

SHIPPED = ["pan", "knife", "basket"]


@pytest.fixture
def no_coacd(monkeypatch):
    """Make any coacd run fail the test."""

    def boom(*args, **kwargs):
        raise AssertionError("coacd.run_coacd was called")

    monkeypatch.setattr(coacd, "run_coacd", boom)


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


@pytest.fixture(scope="module")
def shipped() -> dict[str, objects.ObjectModel]:
    return {name: load_object(name) for name in SHIPPED}


def winding_number(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Generalised winding number (sum of signed solid angles / 4 pi): 1 inside, 0 outside."""
    out = []
    for p in np.atleast_2d(points):
        tri = mesh.triangles - p
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        num = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ij,ij->i", a, b) * lc
            + np.einsum("ij,ij->i", a, c) * lb
            + np.einsum("ij,ij->i", b, c) * la
        )
        out.append(2.0 * np.arctan2(num, den).sum() / (4.0 * np.pi))
    return np.array(out)


def inside_solid(mesh: trimesh.Trimesh, points) -> np.ndarray:
    return winding_number(mesh, np.asarray(points, float)) > 0.5


def hull_excess(hulls, points: np.ndarray) -> np.ndarray:
    """Per point, the smallest over hulls of max_i (n_i·p - d_i): <= 0 inside some hull; for a
    point outside, the distance it lies beyond the farthest face plane of the nearest hull
    (a point within that of a hull is within the hull dilated by a slab of that width)."""
    best = np.full(len(points), np.inf)
    for h in hulls:
        n = h.face_normals
        d = np.einsum("ij,ij->i", n, h.triangles[:, 0])
        best = np.minimum(best, (points @ n.T - d).max(axis=1))
    return best


def write_yaml(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


# --- shipped objects ---------------------------------------------------------------------------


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


def test_pan_frame(shipped):
    mesh = shipped["pan"].mesh
    lo, hi = mesh.bounds
    d = yaml.safe_load((CONFIG_DIR / "objects" / "pan.yaml").read_text())["dimensions"]
    r = d["disk_diameter"] / 2
    # Disk centred on the origin, handle along +y, underside on z = 0.
    assert lo == pytest.approx([-r, -r, 0.0], abs=1e-3)
    assert hi[0] == pytest.approx(r, abs=1e-3)
    assert hi[1] == pytest.approx(r + d["handle_length"], abs=1e-3)
    assert hi[2] == pytest.approx(max(d["rim_height"], d["handle_top"]), abs=1e-4)
    underside = mesh.vertices[mesh.vertices[:, 2] < 1e-9, :2]  # the disk's face, not the handle
    assert underside.min(axis=0) == pytest.approx([-r, -r], abs=1e-6)
    assert underside.max(axis=0) == pytest.approx([r, r], abs=1e-6)
    assert np.linalg.norm(underside, axis=1).max() == pytest.approx(r, abs=1e-6)
    # z is normal to the disk and points out of the pan's inside: the bottom is solid, the
    # space above it, inside the rim, is empty, and the handle is solid beyond the rim.
    bt = d["bottom_thickness"]
    assert inside_solid(mesh, [[0, 0, bt / 2], [0.03, -0.03, bt / 2]]).all()
    assert not inside_solid(mesh, [[0, 0, bt + 0.005], [0.03, -0.03, 0.02], [0, 0, -0.002]]).any()
    assert inside_solid(mesh, [[0, r + d["handle_length"] / 2, d["handle_top"] - 0.003]]).all()
    assert not inside_solid(mesh, [[0, -r - 0.02, 0.02]]).any()


def test_knife_frame(shipped):
    mesh = shipped["knife"].mesh
    ext = mesh.extents
    assert ext[1] > 5 * ext[0] > 5 * ext[2]  # longest along y, thinnest along z
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(-hi[2]) and lo[0] == pytest.approx(-hi[0])  # centred
    d = yaml.safe_load((CONFIG_DIR / "objects" / "knife.yaml").read_text())["dimensions"]
    assert lo[1] == pytest.approx(-d["handle_length"])
    assert hi[1] == pytest.approx(d["blade_length"])
    blade = mesh.vertices[mesh.vertices[:, 1] > 0.02]
    assert np.ptp(blade[:, 2]) == pytest.approx(d["blade_thickness"])  # thin along z
    assert np.ptp(blade[:, 0]) == pytest.approx(d["blade_width"])  # x in the blade plane
    handle = mesh.vertices[mesh.vertices[:, 1] < -0.01]
    assert np.ptp(handle[:, 2]) == pytest.approx(d["handle_thickness"])


def test_basket_frame(shipped):
    mesh = shipped["basket"].mesh
    lo, hi = mesh.bounds
    d = yaml.safe_load((CONFIG_DIR / "objects" / "basket.yaml").read_text())["dimensions"]
    assert lo[2] == pytest.approx(0.0)  # origin at the bottom
    assert hi[2] == pytest.approx(d["handle_height"])
    assert lo[0] == pytest.approx(-d["length"] / 2) and hi[0] == pytest.approx(d["length"] / 2)
    # Open upwards: the inside is empty from the bottom's top face to above the walls, and
    # the bottom and the walls are solid.
    bt, h, w = d["bottom_thickness"], d["height"], d["wall_thickness"]
    empty = [[0.04, 0.02, bt + 0.005], [0.04, 0.02, h - 0.005], [0.04, 0.0, h + 0.01]]
    assert not inside_solid(mesh, empty).any()
    solid = [[0.04, 0.02, bt / 2], [d["length"] / 2 - w / 2, 0.0, h / 2]]
    assert inside_solid(mesh, solid).all()
    # The handle arches over the opening along y and tops out above its centre.
    assert inside_solid(mesh, [[0.0, 0.0, d["handle_height"] - d["handle_thickness"] / 2]]).all()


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


# --- symmetries --------------------------------------------------------------------------------


def surface_mismatch(mesh: trimesh.Trimesh, q: np.ndarray) -> float:
    """Largest distance (m) from a rotated surface sample to a dense sample of the surface."""
    pts, _ = trimesh.sample.sample_surface(mesh, 1500, seed=11)
    dense, _ = trimesh.sample.sample_surface(mesh, 60000, seed=12)
    dist, _ = cKDTree(dense).query(se3.quat_rotate(q, pts))
    return float(np.quantile(dist, 0.995))


@pytest.mark.parametrize("name", SHIPPED)
def test_symmetries_map_the_mesh_onto_itself(shipped, name):
    model = shipped[name]
    assert np.allclose(model.symmetries[0], [1, 0, 0, 0])
    for q in model.symmetries:
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert surface_mismatch(model.mesh, q) < 0.002


@pytest.mark.parametrize(
    ("name", "count", "not_a_symmetry"),
    [("pan", 1, (0, 0, 1)), ("knife", 2, (0, 0, 1)), ("basket", 2, (1, 0, 0))],
)
def test_symmetry_groups_are_the_expected_ones(shipped, name, count, not_a_symmetry):
    model = shipped[name]
    assert len(model.symmetries) == count
    # The check above can fail: a half turn that is no symmetry moves the surface by cm.
    q = se3.axis_angle_to_quat(np.array(not_a_symmetry, float), np.pi)
    assert surface_mismatch(model.mesh, q) > 0.01
    assert objects.symmetry_error(model.mesh, q) > objects._symmetry_tolerance(model.mesh)


def test_symmetry_group_is_closed():
    from graspexp.config import SymmetryConfig

    gens = [
        SymmetryConfig(axis=(0, 0, 1), angle_deg=90),
        SymmetryConfig(axis=(1, 0, 0), angle_deg=180),
    ]
    group = objects.symmetry_group(gens)
    assert len(group) == 8  # the dihedral group D4 (a square prism)
    for a in group:
        for b in group:
            prod = se3.quat_mul(a, b)
            assert min(se3.quat_angle(prod, g) for g in group) < 1e-9
    with pytest.raises(ConfigError, match="360/n"):
        objects.symmetry_group([SymmetryConfig(axis=(0, 0, 1), angle_deg=100.0 / 3.0 + 0.1)])


def test_a_wrong_symmetry_in_yaml_is_an_error(tmp_path):
    data = yaml.safe_load((CONFIG_DIR / "objects" / "pan.yaml").read_text())
    data["symmetries"] = [{"axis": [0, 0, 1], "angle_deg": 180}]
    path = write_yaml(tmp_path / "pan2.yaml", data)
    with pytest.raises(ConfigError, match="does not map the mesh onto itself"):
        load_object(path, cache_dir=tmp_path / "cache")


# --- cache -------------------------------------------------------------------------------------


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
    from graspexp.config import CoacdConfig

    box = trimesh.creation.box(extents=[0.02, 0.03, 0.04])
    base = objects.hull_cache_key(box, CoacdConfig())
    assert objects.hull_cache_key(box.copy(), CoacdConfig()) == base
    for field, value in [("seed", 1), ("max_vertices", 32), ("resolution", 3000)]:
        assert objects.hull_cache_key(box, CoacdConfig(**{field: value})) != base
    moved = box.copy()
    moved.vertices[0, 0] += 1e-9
    assert objects.hull_cache_key(moved, CoacdConfig()) != base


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
    small = objects._reduce_hull(disk, 32)
    assert len(small.vertices) <= 32
    assert (hull_excess([small], disk.vertices) <= 1e-9).all()
    assert small.volume < 1.25 * disk.volume


# --- custom meshes -----------------------------------------------------------------------------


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


def test_a_mesh_that_is_not_watertight_still_works(tmp_path):
    box = trimesh.creation.box(extents=[0.03, 0.03, 0.03])
    top = box.face_normals[:, 2] > 0.5
    assert top.sum() == 2
    open_box = trimesh.Trimesh(box.vertices, box.faces[~top])  # no lid
    open_box.export(tmp_path / "cup.stl")
    path = write_yaml(tmp_path / "cup.yaml", {"mesh": "cup.stl", "mass": 0.05})
    with pytest.warns(UserWarning, match="not watertight; filled 1 hole"):
        model = load_object(path, cache_dir=tmp_path / "cache")
    assert model.mesh.is_watertight
    assert model.mesh.volume == pytest.approx(0.03**3)  # the fan closes the open side
    assert all(h.is_watertight and h.volume > 0 for h in model.hulls)
    excess = hull_excess(model.hulls, np.asarray(box.vertices))
    assert (excess < 1e-4).all()


def test_holes_that_cannot_be_filled_leave_the_mesh_as_is():
    box = trimesh.creation.box(extents=[0.03, 0.03, 0.03])
    # An extra face on an existing edge makes it non-manifold (three faces).
    bad = trimesh.Trimesh(
        np.vstack([box.vertices, [[0.0, 0.0, 0.1]]]),
        np.vstack([box.faces[2:], [[box.faces[5][0], box.faces[5][1], 8]]]),
        process=False,
    )
    same, holes = objects._fill_holes(bad)
    assert holes == 0 and same is bad


def _bad_mesh_cases():
    yield "missing", None, "not found"
    yield "empty", b"", "empty"
    yield "garbage", b"\x00\x01garbage that is not an STL at all" * 3, "mesh"
    yield "points", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"
    yield "tiny", "box:0.002", "expected 5 mm"
    yield "huge", "box:2.0", "scale: 0.001"
    yield "flat", b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n", "flat"


@pytest.mark.parametrize(("case", "content", "message"), list(_bad_mesh_cases()))
def test_unusable_meshes_are_one_line_errors_naming_the_file(tmp_path, case, content, message):
    suffix = "obj" if case in ("points", "flat") else "stl"
    mesh_file = tmp_path / f"{case}.{suffix}"
    if isinstance(content, bytes):
        mesh_file.write_bytes(content)
    elif isinstance(content, str):
        size = float(content.split(":")[1])
        trimesh.creation.box(extents=[size, size, size]).export(mesh_file)
    path = write_yaml(tmp_path / f"{case}.yaml", {"mesh": mesh_file.name, "mass": 0.1})
    with pytest.raises(MeshError, match=message) as info:
        load_object(path, cache_dir=tmp_path / "cache")
    text = str(info.value)
    assert "\n" not in text and mesh_file.name in text


def test_a_file_type_that_is_not_a_mesh_is_an_error(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    path = write_yaml(tmp_path / "notes.yaml", {"mesh": "notes.txt", "mass": 0.1})
    with pytest.raises(MeshError, match="not a mesh file type"):
        load_object(path, cache_dir=tmp_path / "cache")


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


# --- resting poses -----------------------------------------------------------------------------


def test_stable_poses_of_a_box_and_of_the_pan(tmp_path, shipped):
    trimesh.creation.box(extents=[0.02, 0.04, 0.08]).export(tmp_path / "brick.stl")
    path = write_yaml(tmp_path / "brick.yaml", {"mesh": "brick.stl", "mass": 0.1})
    brick = load_object(path, cache_dir=tmp_path / "cache")
    poses = stable_poses(brick, n=10)
    assert len(poses) == 6
    assert sum(p for _, p in poses) == pytest.approx(1.0)
    # Likeliest: lying on a 0.04 x 0.08 face, so the centre is 0.01 m up.
    assert poses[0][0].position[2] == pytest.approx(0.01)
    for pose, _ in poses:
        resting = pose.apply(brick.mesh.vertices)
        assert resting[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    ups = [
        se3.quat_rotate(p.quaternion, np.array([0.0, 0.0, 1.0]))[2]
        for p, _ in stable_poses(shipped["pan"])[:2]
    ]
    assert sorted(np.round(ups, 6)) == [-1.0, 1.0]  # both faces up
