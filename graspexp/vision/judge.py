"""The judging of refined poses (paper §5): how well each explains the scene and the images,
and whether the best is a good fit or the pose estimate failed.

Scores of a pose: fs, the fraction of the scene descriptors near the object explained by the
visible model (within 1.25 `inlier_distance` and `max_tangent_deg`); fm (coverage), the
fraction of the expected visible model descriptors (those stereo can triangulate) with a scene
descriptor near; fe, the fraction of the visible model on a 2-D edge in both images (within
`edge_tolerance_px`); fx, the fraction of the object's image edges explained. The score is
fs fm fe fx (fe = fx = 1 without images).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.edge_images import EdgeImages
from graspexp.vision.pose_params import PoseParams
from graspexp.vision.visible import VisibleModel

__all__ = ["FitScores", "Judge"]


class FitScores(NamedTuple):
    """Per pose (H,): inlier counts, fs, fm, fe and the score fs fm fe fx."""

    inliers: np.ndarray
    inlier_fraction: np.ndarray
    coverage: np.ndarray
    edge_fraction: np.ndarray
    score: np.ndarray


class Judge:
    """Scores refined poses and tests the best for a good fit.

    visible: the object's visible model; params: the gates and failure thresholds.
    """

    def __init__(self, visible: VisibleModel, params: PoseParams) -> None:
        self.visible = visible
        self.params = params

    def scores(
        self,
        rot: np.ndarray,
        tr: np.ndarray,
        scene: Descriptors,
        scene_tree: cKDTree,
        images: EdgeImages | None,
    ) -> FitScores:
        """The scores of H refined poses (rot (H, 3, 3), tr (H, 3)) against the scene
        descriptors near the object (world; scene_tree: of their positions) and, when given,
        the 2-D edge images."""
        p = self.params
        vis = self.visible
        gate = p.inlier_distance * 1.25
        sel, _mi = vis.match_batch(rot, tr, scene, gate)
        fs = sel.mean(axis=1)
        pad, valid, _cen = vis.padded(vis.views(rot, tr))
        mw = se3.rotate_each(rot, vis.model.positions[pad]) + tr[:, None]
        mt = se3.rotate_each(rot, vis.model.tangents[pad])
        valid = valid & vis.off_floor(mw)
        exp = vis.expected(mw, mt) & valid
        dist, _ = scene_tree.query(mw[exp], distance_upper_bound=gate)
        found = np.zeros(exp.shape, bool)
        found[exp] = np.isfinite(dist)
        fm = found.sum(1) / np.maximum(exp.sum(1), 1)
        fe = fx = np.ones(len(rot))
        if images is not None:
            dd = images.distances(mw.reshape(-1, 3)).reshape(*valid.shape, 2)
            on = np.all(dd <= p.edge_tolerance_px, axis=2) & valid
            fe = on.sum(1) / np.maximum(valid.sum(1), 1)
            fx = images.explained_batch(mw, valid, p.edge_tolerance_px)
        return FitScores(sel.sum(1), fs, fm, fe, fs * fm * fe * fx)

    def rms(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors) -> float:
        """Point-to-line RMS (m) of the scene descriptors matched to the visible model of the
        pose (rot (3, 3), tr (3,)) within `inlier_distance`; inf without a match."""
        vis = self.visible
        ok, mi, _d = vis.match(rot, tr, scene, self.params.inlier_distance)
        m = vis.model.positions[mi[ok]] @ rot.T + tr
        u = vis.model.tangents[mi[ok]] @ rot.T
        r = scene.positions[ok] - m
        r = r - np.sum(r * u, axis=1, keepdims=True) * u
        return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if ok.any() else np.inf

    def failure(self, inliers: int, fs: float, fm: float, fe: float, rms: float) -> str:
        """Why a pose with these scores and rms (m) is a poor fit; "" when it is a good one."""
        p = self.params
        if inliers < p.min_inliers:
            return f"poor fit: {inliers} inliers < {p.min_inliers}"
        if fs < p.min_inlier_fraction:
            return f"poor fit: inlier fraction {fs:.2f} < {p.min_inlier_fraction}"
        if fm < p.min_coverage:
            return f"poor fit: coverage {fm:.2f} < {p.min_coverage}"
        if fe < p.min_edge_fraction:
            return f"poor fit: edge fraction {fe:.2f} < {p.min_edge_fraction}"
        if rms > p.max_rms:
            return f"poor fit: rms {rms * 1e3:.1f} mm > {p.max_rms * 1e3:.1f} mm"
        return ""
