"""Helpers shared by the object tests (test_objects, test_meshes, test_hulls, test_symmetries,
test_stable_poses). Not a test module."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

SHIPPED = ["pan", "knife", "basket"]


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
