"""Meshes: the frames of the generated pan, knife and basket, and mesh files read, repaired or
refused."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import yaml
from object_helpers import hull_excess, write_yaml

from graspexp import meshes
from graspexp.config import CONFIG_DIR
from graspexp.errors import MeshError
from graspexp.objects import load_object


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


# --- generated shapes -----------------------------------------------------------------------------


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


# --- mesh files -----------------------------------------------------------------------------------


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
    same, holes = meshes._fill_holes(bad)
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
