"""3-D edge descriptors (paper §4.3, ECV descriptors): the value type and its file format, the
pooling of triangulated edge points into one descriptor per voxel, and floor removal.

Floor removal uses the floor plane (known from the world calibration: z = 0; or fitted with
RANSAC by `fit_plane_ransac`) and never the object's pose.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from graspexp.vision.edges import EdgeParams

__all__ = ["Descriptors", "fit_plane_ransac", "floor_mask"]


class Descriptors(NamedTuple):
    """3-D edge descriptors in some frame (world for a scene, object for a model).

    positions (n, 3) metres; tangents (n, 3) unit, sign arbitrary; colours (n, 2, 3) in [0, 1],
    the two sides of the edge (their order is view-dependent: compare both pairings).
    """

    positions: np.ndarray
    tangents: np.ndarray
    colours: np.ndarray

    def __len__(self) -> int:  # type: ignore[override]
        return int(self.positions.shape[0])

    def select(self, mask: np.ndarray) -> Descriptors:
        return Descriptors(self.positions[mask], self.tangents[mask], self.colours[mask])

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> Descriptors:
        """Descriptors mapped by x -> R x + t (R (3, 3), t (3,))."""
        return Descriptors(
            self.positions @ rotation.T + translation, self.tangents @ rotation.T, self.colours
        )

    @staticmethod
    def concatenate(items: list[Descriptors]) -> Descriptors:
        if not items:
            return Descriptors(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2, 3)))
        return Descriptors(
            np.concatenate([d.positions for d in items]),
            np.concatenate([d.tangents for d in items]),
            np.concatenate([d.colours for d in items]),
        )

    def save(self, path) -> None:
        np.savez_compressed(
            path, positions=self.positions, tangents=self.tangents, colours=self.colours
        )

    @classmethod
    def load(cls, path) -> Descriptors:
        with np.load(path) as z:
            return cls(z["positions"], z["tangents"], z["colours"])


def _pool(
    points: np.ndarray, tangents: np.ndarray, colours: np.ndarray, params: EdgeParams
) -> Descriptors:
    """One descriptor per occupied voxel: mean position, principal direction of the tangents
    (eigenvector of the mean t t^T, so tangent signs do not matter) and mean colours. Voxels
    with fewer than `min_points` points or tangents that disagree (largest eigenvalue below
    `min_linearity`) are dropped."""
    if len(points) == 0:
        return Descriptors.concatenate([])
    keys = np.floor(points / params.voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    uniq, inv, counts = np.unique(flat, return_inverse=True, return_counts=True)
    n = len(uniq)

    def bmean(v: np.ndarray) -> np.ndarray:
        return np.bincount(inv, weights=v, minlength=n) / counts

    pos = np.stack([bmean(points[:, i]) for i in range(3)], 1)
    tt = np.zeros((n, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            s = bmean(tangents[:, i] * tangents[:, j])
            tt[:, i, j] = s
            tt[:, j, i] = s
    evals, evecs = np.linalg.eigh(tt)
    col = np.stack([np.stack([bmean(colours[:, s, c]) for c in range(3)], 1) for s in range(2)], 1)
    keep = (counts >= params.min_points) & (evals[:, 2] >= params.min_linearity)
    return Descriptors(pos[keep], evecs[keep, :, 2], col[keep])


def floor_mask(
    desc: Descriptors,
    plane: tuple[np.ndarray, float] = (np.array([0.0, 0.0, 1.0]), 0.0),
    band: float = EdgeParams.floor_band,
) -> np.ndarray:
    """True (n,) for descriptors within `band` metres of the plane n . x = c (or below it)."""
    normal, offset = plane
    height = desc.positions @ np.asarray(normal, float) - offset
    return height < band


def fit_plane_ransac(
    points: np.ndarray,
    rng: np.random.Generator,
    threshold: float = 0.002,
    iterations: int = 200,
    up: np.ndarray | None = None,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Dominant plane of points (n, 3): unit normal (3,), offset c (n . x = c) and inlier mask.

    With `up`, the normal is oriented to have a positive component along it. The winner of
    RANSAC is refined by least squares on its inliers.
    """
    pts = np.asarray(points, float)
    if len(pts) < 3:
        raise ValueError("need at least 3 points to fit a plane")
    idx = rng.integers(0, len(pts), size=(iterations, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1)
    ok = ln > 1e-12
    nrm = nrm[ok] / ln[ok, None]
    off = np.sum(nrm * a[ok], axis=1)
    counts = np.sum(np.abs(pts @ nrm.T - off) < threshold, axis=0)
    k = int(np.argmax(counts))
    inl = np.abs(pts @ nrm[k] - off[k]) < threshold
    centroid = pts[inl].mean(axis=0)
    _, _, vt = np.linalg.svd(pts[inl] - centroid, full_matrices=False)
    normal = vt[2]
    if up is not None and normal @ np.asarray(up, float) < 0:
        normal = -normal
    offset = float(normal @ centroid)
    inl = np.abs(pts @ normal - offset) < threshold
    return normal, offset, inl
