"""Write the example user objects' meshes (mug.stl, bottle.stl, box.stl) beside this file.

Shapes graspexp does not ship, made as a new user's files would come (metres, z up):
  mug     an open cup of zero-thickness walls with a ribbon handle (a sheet whose ends share
          the wall's edges): not watertight and not closable by filling holes, as many
          public models are, so `graspexp.hulls` remeshes it before the convex decomposition;
  bottle  a closed solid of revolution (body, shoulder, neck), declared symmetric about z;
  box     a closed carton, symmetric under the half turns about its axes.

    python examples/objects/make_meshes.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).parent


def _ring_grid(radii, heights, sections: int) -> tuple[np.ndarray, np.ndarray]:
    """A surface of revolution: rings of `sections` vertices at (radius, height), quads
    between consecutive rings (outward normals); vertices (len * sections, 3), faces."""
    t = 2.0 * np.pi * np.arange(sections) / sections
    v = np.concatenate([np.c_[r * np.cos(t), r * np.sin(t), np.full(sections, z)]
                        for r, z in zip(radii, heights, strict=True)])  # fmt: skip
    faces = []
    for i in range(len(radii) - 1):
        for j in range(sections):
            a, b = i * sections + j, i * sections + (j + 1) % sections
            c, d = a + sections, b + sections
            faces += [[a, b, d], [a, d, c]]
    return v, np.array(faces)


def mug(radius=0.028, height=0.09, sections=24, reach=0.03) -> trimesh.Trimesh:
    """Open cup (bottom disk, wall, no top, zero thickness) and a ribbon handle on +x."""
    heights = [0.0, 0.02, 0.045, 0.07, height]
    v, f = _ring_grid([radius] * len(heights), heights, sections)
    centre = len(v)
    v = np.vstack([v, [[0.0, 0.0, 0.0]]])
    bottom = [[centre, (j + 1) % sections, j] for j in range(sections)]
    # The ribbon: from the wall edge (ring 1, vertices 0-1) out and up to the same edge of ring 3.
    k = 9
    s = np.linspace(0.0, 1.0, k)
    lo, hi = v[sections], v[sections + 1]  # ring 1, angles 0 and 1
    path_z = heights[1] + (heights[3] - heights[1]) * s
    out = reach * np.sin(np.pi * s)
    ribbon = []
    for end in (lo, hi):
        ribbon.append(np.c_[end[0] + out, np.full(k, end[1]), path_z])
    rv = np.vstack(ribbon)
    base = len(v)
    idx = np.arange(2 * k).reshape(2, k) + base
    idx[0, 0], idx[1, 0] = sections, sections + 1  # the ends are the wall's own vertices
    idx[0, -1], idx[1, -1] = 3 * sections, 3 * sections + 1
    rf = []
    for j in range(k - 1):
        a, b, c, d = idx[0, j], idx[0, j + 1], idx[1, j], idx[1, j + 1]
        rf += [[a, d, b], [a, c, d]]
    mesh = trimesh.Trimesh(np.vstack([v, rv]), np.vstack([f, bottom, rf]), process=False)
    mesh.remove_unreferenced_vertices()
    return mesh


def bottle(sections=32) -> trimesh.Trimesh:
    """A closed bottle: body radius 27 mm to 130 mm, shoulder, neck radius 12 mm to 200 mm."""
    profile = [(0.027, 0.0), (0.027, 0.13), (0.022, 0.15), (0.014, 0.165), (0.012, 0.175),
               (0.012, 0.20)]  # fmt: skip
    r, z = zip(*profile, strict=True)
    v, f = _ring_grid(r, z, sections)
    n = len(v)
    v = np.vstack([v, [[0, 0, 0], [0, 0, z[-1]]]])
    top = (len(r) - 1) * sections
    caps = [[n, (j + 1) % sections, j] for j in range(sections)]
    caps += [[n + 1, top + j, top + (j + 1) % sections] for j in range(sections)]
    mesh = trimesh.Trimesh(v, np.vstack([f, caps]), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def box() -> trimesh.Trimesh:
    """A closed carton 45 x 60 x 110 mm, origin at the centre of its bottom."""
    mesh = trimesh.creation.box([0.045, 0.06, 0.11])
    mesh.apply_translation([0.0, 0.0, 0.055])
    return mesh


if __name__ == "__main__":
    for name, mesh in (("mug", mug()), ("bottle", bottle()), ("box", box())):
        mesh.export(HERE / f"{name}.stl")
        print(f"{name}.stl: {len(mesh.faces)} faces, watertight {mesh.is_watertight}")
