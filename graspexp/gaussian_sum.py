"""Truncated sums of unit Gaussians over many centres, found with a k-d tree.

S(z) = sum_j w_j exp(-|z - c_j|^2 / 2) over centres c_j (N, dim) with weights w_j >= 0, at
query points z (m, dim). Dropping every centre farther than a radius r from z loses at most
exp(-r^2 / 2) sum_j w_j, so `cutoff_for` gives the radius for an error bound and
`GaussianSum.truncated` sums the centres within it only. `graspexp.density` evaluates its
SE(3) kernels this way, in scaled coordinates where each kernel is such a Gaussian.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import logsumexp

__all__ = ["GaussianSum", "cutoff_for"]

_KNN_LEVELS = (16, 128)  # k of the bounded nearest-neighbour passes of GaussianSum
_MAX_PAIRS = 4_000_000


class GaussianSum:
    """S(z) = sum_j w_j exp(-|z - c_j|^2 / 2) over centres c_j (N, dim), by a k-d tree."""

    def __init__(self, centres: np.ndarray, weights: np.ndarray):
        self.weights = weights
        self.tree = cKDTree(centres, leafsize=8)

    def truncated(self, z: np.ndarray, radius: float) -> np.ndarray:
        """sum over the centres within `radius` of each row of z (m, dim) -> (m,).

        k-nearest searches bounded by `radius`, first with k = 16 (the cheap common case), then
        with k = 128 for the queries whose 16th neighbour is still within reach; queries whose
        128th is too are redone with a dual-tree search of all centres within `radius`. Every
        centre within `radius` is counted exactly once.
        """
        out = np.empty(z.shape[0])
        rows = np.arange(z.shape[0])
        for k in _KNN_LEVELS:
            if rows.size == 0:
                return out
            rows = self._nearest_sum(z, rows, min(k, self.tree.n), radius, out)
        chunk = max(256, _MAX_PAIRS // self.tree.n)
        for a in range(0, rows.size, chunk):
            sel = rows[a : a + chunk]
            qtree = cKDTree(z[sel], leafsize=32, balanced_tree=False, compact_nodes=False)
            pairs = qtree.sparse_distance_matrix(self.tree, radius, output_type="ndarray")
            terms = self.weights[pairs["j"]] * np.exp(-0.5 * pairs["v"] ** 2)
            out[sel] = np.bincount(pairs["i"], terms, minlength=sel.size)
        return out

    def _nearest_sum(self, z, rows, k: int, radius: float, out: np.ndarray) -> np.ndarray:
        """out[rows] = the sum over the (at most k) nearest centres within `radius`; returns
        the rows whose k-th neighbour is within `radius` (there may be more: not done)."""
        crowded = []
        chunk = _MAX_PAIRS // k
        for a in range(0, rows.size, chunk):
            sel = rows[a : a + chunk]
            dist, idx = self.tree.query(z[sel], k=k, distance_upper_bound=radius)
            dist = dist.reshape(sel.size, k)
            hit = np.flatnonzero(dist < np.inf)  # misses come back as (inf, n)
            d_hit = dist.ravel()[hit]
            terms = self.weights[idx.ravel()[hit]] * np.exp(-0.5 * d_hit * d_hit)
            out[sel] = np.bincount(hit // k, terms, minlength=sel.size)
            if k < self.tree.n:
                crowded.append(sel[dist[:, -1] < np.inf])
        return np.concatenate(crowded) if crowded else np.empty(0, dtype=int)

    def log_nearest(self, z: np.ndarray, k: int) -> np.ndarray:
        """log of the sum over the k nearest centres of each row of z (m, dim) -> (m,)."""
        k = min(k, self.tree.n)
        dist, idx = self.tree.query(z, k=k)
        dist = dist.reshape(z.shape[0], k)
        idx = idx.reshape(z.shape[0], k)
        return logsumexp(-0.5 * dist**2, b=self.weights[idx], axis=1)


def cutoff_for(log_amplitude: float, total_weight: float, log_tolerance: float) -> float:
    """Smallest r with amplitude * total_weight * exp(-r^2/2) <= tolerance (r >= 0)."""
    r2 = 2.0 * (log_amplitude + math.log(total_weight) - log_tolerance)
    return math.sqrt(max(r2, 0.0))
