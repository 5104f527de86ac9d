"""The coarse search for the object's pose (paper §5) over all of SO(3): point-pair votes of the
scene's 3-D edge descriptors, a 6-D ICP, scores, and the best few distinct poses kept for the
refinement. No resting pose of the mesh and no other orientation prior: the hypotheses come
from the data; the only scene knowledge is the floor (z = 0), which the object cannot be under.

1. Votes (pair_features.PairFeatures): an even subset of `ppf_refs` scene descriptors, each
   paired with an even subset of `ppf_partners` scene descriptors near the object, vote for
   model correspondences and a rotation about their tangent; the `ppf_candidates` pose
   clusters with most votes go on.
2. A translation ICP (refinement.Refinement.shift, `coarse_shift_gates`: the votes' poses
   can be a voxel of the pair table off along an edge), then a 6-D point-to-line ICP
   (refinement.Refinement.icp) over `coarse_gates` against each pose's visible model
   (visible.VisibleModel: the view of the whole-sphere model nearest to the rig's direction),
   both on an even subset of at most `coarse_scene` scene descriptors; after the first
   `coarse_icp_prune_after` gates only the `coarse_icp_keep` with most matches go on. fs: the
   fraction of that subset explained.
3. The floor: a pose that puts the model (more than a fraction `floor_outliers` of it) more
   than `floor_penetration` below z = 0 scores 0.
4. Each is turned by the yaw of `coarse_yaw_offsets_deg` (about its model centroid) that best
   agrees with the 2-D edges, and scored fs x fm x (soft 2-D edge agreement) x (image edges
   explained), fm the fraction of the expected model descriptors (off the epipolar rows of the
   rig's pairs) with a scene descriptor near; the last, costly factor only for the
   `coarse_explained` likeliest (the others score 0).
5. The `keep` best, skipping near-duplicates (`nms_distance`, `nms_angle_deg`) of a kept one.

A hypothesis is object_to_world as (rotation (3, 3), translation (3,)); H of them (H, 3, 3),
(H, 3).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.edge_images import EdgeImages
from graspexp.vision.pair_features import PairFeatures
from graspexp.vision.pose_params import PoseParams
from graspexp.vision.refinement import Refinement
from graspexp.vision.visible import VisibleModel

__all__ = ["HypothesisSearch"]


class HypothesisSearch:
    """The coarse hypotheses of the object's pose in a scene (see the module's steps).

    visible: the object's visible model; params: the search's settings.
    """

    def __init__(self, visible: VisibleModel, params: PoseParams) -> None:
        self.visible = visible
        self.params = params
        self.pairs = PairFeatures(visible.model, params)
        self.refinement = Refinement(visible, params)
        # Per view, padded to one width: the coarse subset (at most `coarse_points` indices,
        # 0/1 weights).
        nv = visible.dense.shape[1]
        n = params.coarse_points
        self._coarse_pad = np.zeros((nv, n), int)
        self._coarse_w = np.zeros((nv, n))
        for v in range(nv):
            idx = np.flatnonzero(visible.dense[:, v])
            if len(idx) > n:
                idx = idx[np.linspace(0, len(idx) - 1, n).astype(int)]
            self._coarse_pad[v, : len(idx)], self._coarse_w[v, : len(idx)] = idx, 1.0

    def search(
        self, scene: Descriptors, images: EdgeImages | None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The `keep` best distinct hypotheses [(rotation (3, 3), translation (3,)), ...],
        best first, from the scene descriptors near the object (world) and, when given, the
        2-D edge images."""
        p = self.params
        scene_tree = cKDTree(scene.positions)
        scores, rots, trs = self.scores(scene, images, scene_tree)
        order = np.argsort(-scores, kind="stable")
        kept: list[tuple[np.ndarray, np.ndarray]] = []
        for k in order:  # the best of each mode: skip near-duplicates of a kept one
            r, t = rots[k], trs[k]
            if any(
                np.linalg.norm(t - t2) < p.nms_distance
                and np.arccos(np.clip((np.trace(r.T @ r2) - 1) / 2, -1, 1))
                < np.radians(p.nms_angle_deg)
                for r2, t2 in kept
            ):
                continue
            kept.append((r, t))
            if len(kept) == p.keep:
                break
        return kept

    def candidates(self, scene: Descriptors) -> tuple[np.ndarray, np.ndarray]:
        """Step 1: rotations (H, 3, 3) and translations (H, 3) of the pose clusters with most
        votes."""
        p = self.params
        n = len(scene)
        refs = np.unique(np.linspace(0, n - 1, min(p.ppf_refs, n)).astype(int))
        partners = np.unique(np.linspace(0, n - 1, min(p.ppf_partners, n)).astype(int))
        rot, tr, _votes = self.pairs.vote(scene, refs, partners)
        return rot[: p.ppf_candidates], tr[: p.ppf_candidates]

    def above_floor(self, rot: np.ndarray, tr: np.ndarray) -> np.ndarray:
        """(H,) bool: poses that keep the model (the pair table's descriptors) above the floor
        z = 0: at most a fraction `floor_outliers` of them (the model's strays) more than
        `floor_penetration` below it."""
        z = np.einsum("hij,nj->hni", rot, self.pairs.points)[..., 2] + tr[:, 2:3]
        under = (z < -self.params.floor_penetration).mean(1)
        return under <= self.params.floor_outliers

    def scores(self, scene: Descriptors, images: EdgeImages | None, scene_tree: cKDTree):
        """Candidates, ICP and score fs x fm x (2-D soft edge agreement) x (edges explained)
        of the scene near the object (scene_tree: of its positions). Returns scores (H,),
        rotations (H, 3, 3) and translations (H, 3)."""
        p = self.params
        rot, tr = self.candidates(scene)
        if len(rot) == 0:
            return np.zeros(0), np.zeros((0, 3, 3)), np.zeros((0, 3))
        sub = scene
        if len(scene) > p.coarse_scene:
            sub = scene.select(np.linspace(0, len(scene) - 1, p.coarse_scene).astype(int))
        tr = self.refinement.shift(rot, tr, sub, p.coarse_shift_gates)
        k = p.coarse_icp_prune_after
        rot, tr = self.refinement.icp(rot, tr, sub, p.coarse_gates[:k])
        if len(rot) > p.coarse_icp_keep:  # those with most matches at the last gate go on
            n = self.visible.match_batch(rot, tr, sub, p.coarse_gates[k - 1])[0].sum(1)
            on = np.sort(np.argsort(-n, kind="stable")[: p.coarse_icp_keep])
            rot, tr = rot[on], tr[on]
        rot, tr = self.refinement.icp(rot, tr, sub, p.coarse_gates[k:])
        fs = self.visible.match_batch(rot, tr, sub, p.inlier_distance * 1.25)[0].mean(1)
        fs = fs * self.above_floor(rot, tr)  # under the floor: scores 0
        m, mt, w = self._coarse_model(rot, tr)
        mw = m + tr[:, None]
        w = w * self.visible.off_floor(mw)
        if images is not None and p.coarse_yaw_offsets_deg:
            rot, tr, mw, mt = self._fine_yaw(rot, tr, mw, mt, w, images)
        return self._score(mw, mt, w, fs, scene_tree, images), rot, tr

    def _coarse_model(self, rot: np.ndarray, tr: np.ndarray):
        """Each pose's coarse subset of its visible model, turned by its rotation: positions
        (H, N, 3) (object origin at 0), tangents (H, N, 3) and 0/1 weights (H, N)."""
        vis = self.visible
        views = vis.views(rot, tr)
        idx = self._coarse_pad[views]
        w = self._coarse_w[views]
        m = se3.rotate_each(rot, vis.model.positions[idx])
        mt = se3.rotate_each(rot, vis.model.tangents[idx])
        return m, mt, w

    def _fine_yaw(self, rot, tr, mw, mt, w, images: EdgeImages):
        """Fine yaw by the 2-D edges: each hypothesis (rot, tr; its coarse model mw (H, N, 3)
        in the world, tangents mt, weights w) turned about its model centroid by the offset
        of `coarse_yaw_offsets_deg` with the best soft edge agreement. Returns the turned
        rot, tr, mw and mt."""
        p = self.params
        h = len(rot)
        c = np.einsum("hn,hnk->hk", w, mw) / np.maximum(w.sum(1), 1)[:, None]
        offs = np.radians(np.asarray(p.coarse_yaw_offsets_deg, float))
        rz = se3.rot_z(offs)  # (O, 3, 3)
        moved = (
            np.matmul((mw - c[:, None])[None], rz.transpose(0, 2, 1)[:, None]) + c[None, :, None]
        )
        dd = images.distances(moved.reshape(-1, 3)).reshape(len(offs), h, -1, 2)
        g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2).mean(axis=3)
        best = np.argmax((g * w[None]).sum(2), axis=0)  # (H,)
        rzb = rz[best]
        rot = rzb @ rot
        tr = np.einsum("hij,hj->hi", rzb, tr - c) + c
        return rot, tr, moved[best, np.arange(h)], se3.rotate_each(rzb, mt)

    def _score(self, mw, mt, w, fs, scene_tree: cKDTree, images: EdgeImages | None):
        """Scores (H,) fs x fm x (soft edge agreement) x (edges explained) of hypotheses whose
        coarse model is mw (H, N, 3) (world), mt, w; the last factor only for the
        `coarse_explained` likeliest by the others (the rest score 0)."""
        p = self.params
        h = len(mw)
        gate = p.inlier_distance * 1.25
        # fm: expected model descriptors (not along the rows) with a scene descriptor near.
        exp = self.visible.expected(mw, mt) & (w > 0)
        dist, _ = scene_tree.query(mw.reshape(-1, 3), distance_upper_bound=gate)
        found = np.isfinite(dist).reshape(h, -1) & exp
        fm = found.sum(1) / np.maximum(exp.sum(1), 1)
        score = fs * fm
        if images is not None:
            dd = images.distances(mw.reshape(-1, 3)).reshape(h, -1, 2)
            g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2).mean(axis=2)
            score = score * (g * w).sum(1) / np.maximum(w.sum(1), 1)
            # The image edges explained: only for the likeliest ones (the others score 0).
            top = np.argsort(-score)[: p.coarse_explained]
            fx = np.zeros(h)
            fx[top] = images.explained_batch(mw[top], w[top] > 0, p.coarse_sigma_px)
            score = score * fx
        return score
