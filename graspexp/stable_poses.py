"""Quasi-static resting poses of an object on a floor, and their probabilities.

Poses are object_to_world (`se3.Pose`) with the floor the plane z = 0 of the world, metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from graspexp import se3
from graspexp.objects import ObjectModel

__all__ = ["stable_poses"]


def stable_poses(model: ObjectModel, n: int = 8) -> list[tuple[se3.Pose, float]]:
    """Up to `n` quasi-static resting poses of the object on the floor z = 0, likeliest first.

    Each is (object_to_world, probability): the object rests on a face of its convex hull
    whose plane contains the centre of mass's projection; its probability is the solid angle
    of that face seen from the centre of mass (the chance that gravity, in a random
    orientation, points through it), normalised over the stable faces: a crude model that
    lets an unstable face's share roll to all stable faces alike. Rotation about the
    vertical is the one that takes the face normal to -z by the shortest arc; x, y are 0.
    The centre of mass is the mesh's volume centroid (uniform density) when watertight,
    otherwise the hulls' volume-weighted centroid.
    """
    com = _centre_of_mass(model)
    hull = trimesh.convex.convex_hull(
        np.vstack([h.vertices for h in model.hulls] + [model.mesh.vertices])
    )
    normals = hull.face_normals
    offsets = np.einsum("ij,ij->i", normals, hull.triangles[:, 0])
    # Coplanar triangles of the hull form one supporting facet: group by rounded plane.
    planes = np.round(np.column_stack([normals, offsets]) * [1e4, 1e4, 1e4, 1e5]).astype(np.int64)
    _, group = np.unique(planes, axis=0, return_inverse=True)
    group = group.ravel()
    solid = _solid_angles(hull.triangles - com)
    results = []
    for g in np.unique(group):
        tris = np.flatnonzero(group == g)
        normal = normals[tris[0]]
        height = float(offsets[tris[0]] - normal @ com)
        foot = com + height * normal
        if not _in_triangles(foot, hull.triangles[tris], normal):
            continue
        prob = float(solid[tris].sum() / (4.0 * np.pi))
        rot = _rotation_between(normal, np.array([0.0, 0.0, -1.0]))
        quat = se3.matrix_to_quat(rot)
        z = -float((hull.vertices @ rot.T)[:, 2].min())
        results.append((se3.Pose(np.array([0.0, 0.0, z]), quat), prob))
    total = sum(prob for _, prob in results)
    results = [(pose, prob / total) for pose, prob in results]
    results.sort(key=lambda r: -r[1])
    return results[:n]


def _centre_of_mass(model: ObjectModel) -> np.ndarray:
    if model.mesh.is_watertight and model.mesh.volume > 0:
        return np.asarray(model.mesh.center_mass)
    vols = np.array([h.volume for h in model.hulls])
    cents = np.array([h.center_mass for h in model.hulls])
    return (vols[:, None] * cents).sum(axis=0) / vols.sum()


def _solid_angles(tri: np.ndarray) -> np.ndarray:
    """Solid angles (k,) of triangles (k, 3, 3) seen from the origin (Van Oosterom-Strackee)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    return 2.0 * np.arctan2(num, den)


def _in_triangles(p: np.ndarray, tri: np.ndarray, normal: np.ndarray) -> bool:
    """Whether p lies in one of the coplanar triangles (k, 3, 3) with the given normal."""
    for a, b, c in tri:
        s = [np.dot(np.cross(v1 - v0, p - v0), normal) for v0, v1 in ((a, b), (b, c), (c, a))]
        if min(s) >= -1e-12:
            return True
    return False


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The 3x3 rotation taking unit u to unit v by the shortest arc."""
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), float(np.dot(u, v))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(u, [0.0, 1.0, 0.0])
        return se3.quat_to_matrix(se3.axis_angle_to_quat(perp, np.pi))
    return se3.quat_to_matrix(se3.axis_angle_to_quat(axis / s, np.arctan2(s, c)))
