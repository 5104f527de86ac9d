"""Triangle meshes of objects: the paper's pan, knife and basket generated from their
dimensions (Figure 10), and mesh files (OBJ, STL, PLY, OFF, GLB) read and repaired.

Generated meshes are watertight solids in the object frames of `graspexp.objects`, in metres.
They are cached under assets/objects/meshes/<name>-<key>.npz (key: shape, dimensions,
generator version), so that the hull cache key (`graspexp.hulls`), a hash of the mesh, does
not depend on the version of the boolean engine that built them. The caches of the shipped
objects are committed.

A mesh file that is not watertight is still used, with a warning: its holes (boundary loops)
are closed by fans of triangles, which makes a scan with gaps a solid (and an open cup a
closed one: model a cup with a wall thickness). Where that fails (non-manifold edges), the
mesh is used as is: the convex decomposition remeshes it on a voxel grid first (coacd's
preprocessing, `graspexp.hulls`), bounded in time, and the mesh's own volume is meaningless.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import trimesh

from graspexp.asset_cache import atomic_savez
from graspexp.errors import MeshError
from graspexp.object_config import BasketDimensions, KnifeDimensions, ObjectConfig, PanDimensions

__all__ = [
    "MAX_EXTENT",
    "MIN_EXTENT",
    "basket_mesh",
    "generated_mesh",
    "knife_mesh",
    "pan_mesh",
    "read_mesh",
]

MIN_EXTENT = 0.005  # m: the largest side of the bounding box must be at least this ...
MAX_EXTENT = 1.0  # m: ... and at most this, after scaling
MIN_THICKNESS = 1e-4  # m: a bounding box thinner than this along any axis is flat
GENERATOR_VERSION = 1  # bump when a generator's output changes for the same dimensions
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf")


# --- generators -------------------------------------------------------------------------------


def _union(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.union(parts, engine="manifold")


def pan_mesh(d: PanDimensions) -> trimesh.Trimesh:
    """Toy pan: bottom disk, rim (an annulus wall) and a flat handle whose top is at
    `handle_top`, from the rim's outer edge to `handle_length` beyond it along +y.

    Frame: origin at the centre of the disk's underside, z up out of the pan, y along the
    handle; the pan spans z in [0, max(rim_height, handle_top)].
    """
    r = d.disk_diameter / 2.0
    bottom = trimesh.creation.cylinder(radius=r, height=d.bottom_thickness, sections=d.sections)
    bottom.apply_translation([0.0, 0.0, d.bottom_thickness / 2.0])
    rim = trimesh.creation.annulus(
        r_min=r - d.wall_thickness, r_max=r, height=d.rim_height, sections=d.sections
    )
    rim.apply_translation([0.0, 0.0, d.rim_height / 2.0])
    # The handle starts at the rim's inner radius, so it overlaps the wall over its full width
    # without entering the pan's inside (the inner circle is at y >= r - wall at |x| <= w/2).
    y0 = r - d.wall_thickness
    y1 = r + d.handle_length
    handle = trimesh.creation.box(extents=[d.handle_width, y1 - y0, d.handle_thickness])
    handle.apply_translation([0.0, (y0 + y1) / 2.0, d.handle_top - d.handle_thickness / 2.0])
    return _union([bottom, rim, handle])


def _prism(outline: np.ndarray, thickness: float) -> trimesh.Trimesh:
    """Convex prism: the convex hull of a convex (k, 2) xy outline at z = ±thickness/2."""
    k = len(outline)
    top = np.column_stack([outline, np.full(k, thickness / 2.0)])
    bottom = np.column_stack([outline, np.full(k, -thickness / 2.0)])
    return trimesh.convex.convex_hull(np.vstack([top, bottom]))


def knife_mesh(d: KnifeDimensions) -> trimesh.Trimesh:
    """Knife: a box handle on y in [-handle_length, 0] and a blade on y in [0, blade_length]
    whose outline narrows over its last `tip_length` to a tip `tip_width` wide, both
    centred on x = 0 and z = 0 (so the knife is symmetric under a half turn about y).
    """
    handle = trimesh.creation.box(extents=[d.handle_width, d.handle_length, d.handle_thickness])
    handle.apply_translation([0.0, -d.handle_length / 2.0, 0.0])
    overlap = min(0.001, d.handle_length / 10.0)  # into the handle, so the union is one solid
    w, tw, ell, tl = d.blade_width / 2.0, d.tip_width / 2.0, d.blade_length, d.tip_length
    base = min(w, d.handle_width / 2.0)  # inside the handle, no wider than it ...
    flare = min(0.01, (ell - tl) / 2.0)  # ... then widening to the blade over 10 mm
    outline = [(-base, -overlap), (base, -overlap), (w, flare), (w, ell - tl)]
    outline += [(tw, ell), (-tw, ell)] if tw > 0 else [(0.0, ell)]
    outline += [(-w, ell - tl), (-w, flare)]
    blade = _prism(np.array(outline), d.blade_thickness)
    return _union([handle, blade])


def _square_tube(centre: np.ndarray, tangent: np.ndarray, side: float) -> trimesh.Trimesh:
    """Closed tube of square cross-section (`side`) along a polyline in a plane x = const.

    centre, tangent: (k, 3); the section's axes are +x and tangent × x.
    """
    x = np.array([1.0, 0.0, 0.0])
    t = tangent / np.linalg.norm(tangent, axis=1, keepdims=True)
    n = np.cross(t, x)
    h = side / 2.0
    corners = [(+1, +1), (-1, +1), (-1, -1), (+1, -1)]  # (along x, along n), counter-clockwise
    rings = np.stack([centre + h * (a * x + b * n) for a, b in corners], axis=1)  # (k, 4, 3)
    k = len(centre)
    vertices = rings.reshape(-1, 3)
    faces = []
    for i in range(k - 1):
        for j in range(4):
            a, b = 4 * i + j, 4 * i + (j + 1) % 4
            c, e = a + 4, b + 4
            faces += [(a, b, c), (b, e, c)]
    faces += [(0, 2, 1), (0, 3, 2)]
    last = 4 * (k - 1)
    faces += [(last, last + 1, last + 2), (last, last + 2, last + 3)]
    tube = trimesh.Trimesh(vertices, np.array(faces), process=False)
    if tube.volume < 0:
        tube.invert()
    return tube


def basket_mesh(d: BasketDimensions) -> trimesh.Trimesh:
    """Basket: an open rectangular box (walls and bottom) and a handle of square section
    arching over the opening from the middle of one long wall (y < 0) to the other.

    The handle's centreline stands in the walls' mid-planes, rises vertically from inside the
    walls to their top, then follows a half ellipse whose top reaches `handle_height`.
    """
    outer = trimesh.creation.box(extents=[d.length, d.width, d.height])
    outer.apply_translation([0.0, 0.0, d.height / 2.0])
    inner = trimesh.creation.box(
        extents=[d.length - 2 * d.wall_thickness, d.width - 2 * d.wall_thickness, d.height]
    )
    inner.apply_translation([0.0, 0.0, d.bottom_thickness + d.height / 2.0])
    box = trimesh.boolean.difference([outer, inner], engine="manifold")
    a = d.width / 2.0 - d.wall_thickness / 2.0  # half span of the centreline
    b = d.handle_height - d.handle_thickness / 2.0 - d.height  # rise of the arch above the walls
    leg = min(0.5 * d.height, 0.02)  # depth of the legs inside the walls
    theta = np.linspace(np.pi, 0.0, d.handle_segments + 1)
    arch = np.column_stack([np.zeros_like(theta), a * np.cos(theta), d.height + b * np.sin(theta)])
    arch_t = np.column_stack([np.zeros_like(theta), a * np.sin(theta), -b * np.cos(theta)])
    up = np.array([[0.0, 0.0, 1.0]])
    centre = np.vstack([[[0.0, -a, d.height - leg]], arch, [[0.0, a, d.height - leg]]])
    tangent = np.vstack([up, arch_t, -up])
    tangent[1], tangent[-2] = up[0], -up[0]
    handle = _square_tube(centre, tangent, d.handle_thickness)
    return _union([box, handle])


GENERATORS = {"pan": pan_mesh, "knife": knife_mesh, "basket": basket_mesh}


def generated_mesh(
    config: ObjectConfig, name: str, cache_dir: Path, source: Path
) -> trimesh.Trimesh:
    """The shape's mesh from the mesh cache, or generated (and cached)."""
    assert config.dimensions is not None and config.shape is not None
    blob = json.dumps(
        {
            "generator": GENERATOR_VERSION,
            "shape": config.shape,
            "dimensions": config.dimensions.model_dump(),
        },
        sort_keys=True,
    )
    key = hashlib.sha256(blob.encode()).hexdigest()[:16]
    for file in sorted(cache_dir.glob(f"*-{key}.npz")):
        try:
            with np.load(file) as data:
                return trimesh.Trimesh(data["vertices"], data["faces"], process=False)
        except (OSError, KeyError, ValueError) as exc:
            warnings.warn(f"{file}: unreadable mesh cache ({exc}); regenerating", stacklevel=2)
    mesh = GENERATORS[config.shape](config.dimensions)  # type: ignore[arg-type]
    if not (mesh.is_watertight and mesh.volume > 0):
        raise MeshError(f"{source}: dimensions give a {config.shape} mesh that is not a solid")
    atomic_savez(
        cache_dir / f"{name}-{key}.npz",
        vertices=np.asarray(mesh.vertices, dtype=np.float64),
        faces=np.asarray(mesh.faces, dtype=np.int64),
    )
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


# --- mesh files -------------------------------------------------------------------------------


def read_mesh(
    path: str | Path, scale: float = 1.0, *, source: str | Path | None = None
) -> trimesh.Trimesh:
    """A triangle mesh from an OBJ/STL/PLY/OFF/GLB file, multiplied by `scale` (to metres).

    Raises MeshError (one line naming the file) when the file is missing, empty, not a mesh,
    or its bounding box is absurd: largest side under MIN_EXTENT or over MAX_EXTENT, or flat.
    `source` (the YAML naming the file) is mentioned in the not-found message.
    """
    path = Path(path)
    named = f" (named in {source})" if source is not None else ""
    if not path.is_file():
        raise MeshError(f"{path}: mesh file not found{named}")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: mesh file is empty")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(
            f"{path}: not a mesh file type graspexp reads (expected {', '.join(MESH_SUFFIXES)})"
        )
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types on bad bytes
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MeshError(
            f"{path}: not a readable {path.suffix[1:].upper()} mesh ({detail})"
        ) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"{path}: contains no triangles")
    mesh = trimesh.Trimesh(loaded.vertices * scale, loaded.faces, process=True)
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{path}: vertices are not finite numbers")
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise MeshError(f"{path}: contains only degenerate triangles")
    extents = mesh.extents
    size = f"{1000 * extents.max():.1f} mm across after scale {scale:g}"
    if extents.max() < MIN_EXTENT:
        raise MeshError(
            f"{path}: mesh is {size}, expected {1000 * MIN_EXTENT:g} mm to {MAX_EXTENT:g} m"
            " (is scale right? the mesh must be in metres after scaling)"
        )
    if extents.max() > MAX_EXTENT:
        raise MeshError(
            f"{path}: mesh is {size}, expected {1000 * MIN_EXTENT:g} mm to {MAX_EXTENT:g} m"
            " (a file in millimetres needs scale: 0.001)"
        )
    if extents.min() < MIN_THICKNESS:
        raise MeshError(f"{path}: mesh is flat ({1e3 * extents.min():.3f} mm thick); need a solid")
    trimesh.repair.fix_normals(mesh)
    if not mesh.is_watertight:
        filled, holes = _fill_holes(mesh)
        if filled.is_watertight:
            warnings.warn(f"{path}: mesh is not watertight; filled {holes} hole(s)", stacklevel=2)
            mesh = filled
        else:
            warnings.warn(
                f"{path}: mesh is not watertight and its holes cannot be filled; using it as is"
                " (the convex decomposition remeshes it, within coacd.time_limit_s)",
                stacklevel=2,
            )
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
    return mesh


def _fill_holes(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """The mesh with each boundary loop closed by a fan of triangles around the loop's mean,
    and the number of loops; the mesh unchanged (0) where an edge has more than two faces
    or a vertex is on two loops. (coacd on an open mesh takes minutes; on a closed one,
    seconds.)"""
    edges = mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)  # directed, as in the faces
    _, inverse, counts = np.unique(
        np.sort(edges, axis=1), axis=0, return_inverse=True, return_counts=True
    )
    if (counts > 2).any():
        return mesh, 0
    boundary = edges[counts[inverse.ravel()] == 1]
    following: dict[int, int] = {}
    for a, b in boundary:
        if int(a) in following:
            return mesh, 0
        following[int(a)] = int(b)
    vertices = [np.asarray(mesh.vertices)]
    faces = [np.asarray(mesh.faces)]
    count = len(mesh.vertices)
    loops = 0
    while following:
        start, loop = next(iter(following)), []
        a = start
        while True:
            loop.append(a)
            b = following.pop(a, None)
            if b is None:
                return mesh, 0
            a = b
            if a == start:
                break
        ring = np.array(loop)
        vertices.append(mesh.vertices[ring].mean(axis=0, keepdims=True))
        # The boundary edge a -> b belongs to a face; the filling face runs b -> a.
        faces.append(np.column_stack([np.roll(ring, -1), ring, np.full(len(ring), count)]))
        count += 1
        loops += 1
    filled = trimesh.Trimesh(np.vstack(vertices), np.vstack(faces), process=False)
    return filled, loops
