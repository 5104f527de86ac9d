"""Initial grasp densities from the visual model's edges (paper §4.3, Figure 9).

Each model descriptor (position p, unit tangent t, object frame) gives grasps that close
across the edge: the TCP sits on the edge (the edge between the finger pads), the closing
line +y is orthogonal to t, and the approach +z turns about t by a uniformly distributed
angle a (the third orientation parameter that a descriptor leaves free):

    x = s t  (s = +1 or -1),   z = cos(a) u + sin(a) v,   y = z × x,

with (u, v) an orthonormal basis of the plane orthogonal to t. Both signs s are used, so a
descriptor's grasps cover every approach about its edge with both finger orders.
"""

from __future__ import annotations

import numpy as np

from graspexp import se3
from graspexp.density import GraspDensity
from graspexp.vision.descriptors import Descriptors

__all__ = ["edge_grasps", "initial_density"]


def _basis(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (u, v) (n, 3) each, orthogonal to unit tangents t (n, 3)."""
    helper = np.where(np.abs(t[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(t, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(t, u)
    return u, v


def edge_grasps(
    model: Descriptors, per_descriptor: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Grasp positions (n, 3) and quaternions (n, 4) in the object frame, n = per_descriptor
    x len(model): for each descriptor, angles a ~ U[0, 2 pi) and signs s ~ U{-1, +1}."""
    if per_descriptor < 1:
        raise ValueError("per_descriptor must be at least 1")
    t = model.tangents / np.linalg.norm(model.tangents, axis=1, keepdims=True)
    u, v = _basis(t)
    k = per_descriptor
    a = rng.uniform(0.0, 2.0 * np.pi, size=(len(t), k))
    s = rng.choice([-1.0, 1.0], size=(len(t), k))
    x = s[..., None] * t[:, None, :]
    z = np.cos(a)[..., None] * u[:, None, :] + np.sin(a)[..., None] * v[:, None, :]
    y = np.cross(z, x)
    rot = np.stack([x, y, z], axis=-1)  # columns are the grasp axes in the object frame
    pos = np.repeat(model.positions[:, None, :], k, axis=1)
    return pos.reshape(-1, 3), se3.matrix_to_quat(rot.reshape(-1, 3, 3))


def initial_density(
    model: Descriptors,
    rng: np.random.Generator,
    per_descriptor: int = 8,
    max_particles: int | None = 20000,
    **bandwidths,
):
    """The initial density h: a GraspDensity with the edge grasps as uniform particles.

    max_particles: a random subset of descriptors is used when the count would exceed it.
    bandwidths: passed to GraspDensity (position_bandwidth, orientation_bandwidth).
    """

    if len(model) == 0:
        raise ValueError("the visual model has no descriptors")
    if max_particles is not None and len(model) * per_descriptor > max_particles:
        keep = rng.choice(len(model), max(max_particles // per_descriptor, 1), replace=False)
        model = model.select(np.sort(keep))
    pos, quat = edge_grasps(model, per_descriptor, rng)
    return GraspDensity(pos, quat, **bandwidths)
