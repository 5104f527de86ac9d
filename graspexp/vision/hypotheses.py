"""The coarse search for the object's pose (paper §5): every resting pose at every yaw, placed
on the scene, scored, and the best few distinct ones kept for the refinement.

1. Hypotheses: each resting pose of the view-aware model x `yaw_steps` yaws; each uses the
   model descriptors seen from its viewing direction (visible.VisibleModel), an even subset
   of at most `coarse_points` of them.
2. Translation: a Hough vote over x, y (bins of `vote_bin` m) of the differences between
   scene and model descriptors of similar height and tangent; the mean of the votes near the
   peak (an even subset of at most `vote_scene` scene descriptors votes).
3. Translation ICP (x, y) against each hypothesis' dense visible model, gates
   `coarse_gates`; after its first step only the `coarse_icp_keep` with most matches go on.
   fs: the fraction of the vote's scene descriptors explained.
4. The `coarse_candidates` best by fs are turned by the yaw of `coarse_yaw_offsets_deg`
   (about their model centroid) that best agrees with the 2-D edges, and scored
   fs x fm x (soft 2-D edge agreement) x (image edges explained), fm the fraction of the
   expected model descriptors (not along the epipolar rows, which stereo cannot triangulate)
   with a scene descriptor near; the last, costly factor only for the `coarse_explained`
   likeliest (the others score 0).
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
from graspexp.vision.pose_params import PoseParams
from graspexp.vision.visible import VisibleModel

__all__ = ["HypothesisSearch"]


def _peak_bins(flat: np.ndarray, h: int, bins: int) -> np.ndarray:
    """Per histogram of h (each of `bins` bins, votes flat (k,) = histogram x bins + bin), the
    bin (h,) with the most votes, the first of equal ones (0 without votes): the argmax of
    the dense (h, bins) histogram, from the sorted votes instead."""
    peak = np.zeros(h, np.int64)
    if len(flat) == 0:
        return peak
    v = np.sort(flat)
    start = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])  # runs of equal votes: occupied bins
    count = np.diff(np.r_[start, len(v)])
    key = v[start]
    hist = key // bins
    first = np.flatnonzero(np.r_[True, hist[1:] != hist[:-1]])  # each histogram's first bin
    most = np.maximum.reduceat(count, first)
    top = np.flatnonzero(count == np.repeat(most, np.diff(np.r_[first, len(count)])))
    lead = top[np.r_[True, hist[top][1:] != hist[top][:-1]]]  # the first top bin of each
    peak[hist[lead]] = key[lead] - hist[lead] * bins
    return peak


class HypothesisSearch:
    """The coarse hypotheses of the object's pose in a scene (see the module's steps).

    visible: the object's visible model; params: the search's settings.
    """

    def __init__(self, visible: VisibleModel, params: PoseParams) -> None:
        self.visible = visible
        self.params = params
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
        yaws = np.arange(p.yaw_steps) * (2 * np.pi / p.yaw_steps)
        scene_tree = cKDTree(scene.positions)
        sub = scene
        if len(scene) > p.vote_scene:
            sub = scene.select(np.linspace(0, len(scene) - 1, p.vote_scene).astype(int))
        scores, rots, trs = self.scores(sub, images, yaws, scene_tree)
        hyps = list(zip(scores, rots, trs, strict=True))
        hyps.sort(key=lambda h: -h[0])
        kept: list[tuple[np.ndarray, np.ndarray]] = []
        for _s, r, t in hyps:  # the best of each mode: skip near-duplicates of a kept one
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

    def scores(self, sub: Descriptors, images: EdgeImages | None, yaws, scene_tree: cKDTree):
        """All resting poses x yaws (rad, (Y,)) at once: translation vote, then the score
        fs x fm x (2-D soft edge agreement) x (edges explained), with fs measured on the
        vote's scene subset `sub`; scene_tree: of the scene near the object (for fm).
        Returns scores (H,), rotations (H, 3, 3) and translations (H, 3)."""
        p = self.params
        rot, z = self._resting(yaws)
        m, mt, w = self._coarse_model(rot, z, sub)
        xy = self._vote(sub, m, mt, w, z)
        tr, fs = self._translation_icp(rot, np.c_[xy, z], sub)
        # Only the `coarse_candidates` best by fs go on to the 2-D scores (the others score 0).
        cand = np.argsort(-fs, kind="stable")[: p.coarse_candidates]
        rot_all, tr_all = rot.copy(), tr.copy()
        rot, tr, m, mt, w, fs = rot[cand], tr[cand], m[cand], mt[cand], w[cand], fs[cand]
        mw = m + tr[:, None]
        if images is not None and p.coarse_yaw_offsets_deg:
            rot, tr, mw, mt = self._fine_yaw(rot, tr, mw, mt, w, images)
        score = self._score(mw, mt, w, fs, scene_tree, images)
        score_all = np.zeros(len(rot_all))
        score_all[cand], rot_all[cand], tr_all[cand] = score, rot, tr
        return score_all, rot_all, tr_all

    def _resting(self, yaws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (H, 3, 3) and heights (H,) (m) of every resting pose turned by every yaw,
        H = resting poses x yaws, the yaws of the first resting pose first."""
        rots, zs = [], []
        for sp, _prob in self.visible.vm.stable:
            rots.append(se3.rot_z(yaws) @ se3.quat_to_matrix(sp.quaternion))
            zs.append(np.full(len(yaws), sp.position[2]))
        return np.concatenate(rots), np.concatenate(zs)

    def _coarse_model(self, rot: np.ndarray, z: np.ndarray, sub: Descriptors):
        """Each hypothesis' coarse subset of its visible model (the view from the scene's
        centroid at its height), turned by its rotation: positions (H, N, 3) (object origin
        at 0), tangents (H, N, 3) and 0/1 weights (H, N)."""
        vis = self.visible
        c0 = np.c_[np.broadcast_to(sub.positions[:, :2].mean(0), (len(rot), 2)), z]
        views = vis.views(rot, c0)
        idx = self._coarse_pad[views]
        w = self._coarse_w[views]
        m = se3.rotate_each(rot, vis.model.positions[idx])
        mt = se3.rotate_each(rot, vis.model.tangents[idx])
        return m, mt, w

    def _vote(self, sub: Descriptors, m, mt, w, z: np.ndarray) -> np.ndarray:
        """Translation x, y (H, 2) of each hypothesis (model m, mt, w of `_coarse_model`, at
        height z (H,)) by the vote of scene descriptor - model descriptor pairs of the same
        height and tangent (only the pairs that pass both tests are formed): the mean of the
        votes within a bin of the peak bin's centre (that centre without votes)."""
        p = self.params
        h = len(m)
        s = sub.positions
        mz = np.where(w > 0, m[..., 2] + z[:, None], np.inf)  # (H, N)
        dz = s[None, :, None, 2] - mz[:, None, :]  # (H, S, N)
        pair = np.abs(dz, out=dz) < p.vote_height
        cos = np.matmul(sub.tangents[None], mt.transpose(0, 2, 1))  # (H, S, N)
        pair &= np.abs(cos, out=cos) > self.visible.cos_gate
        n_m = m.shape[1]
        hs, ni = np.divmod(np.flatnonzero(pair), n_m)  # np.nonzero's order, ~4x faster in 3-D
        hh, si = np.divmod(hs, len(s))
        dxy = np.take(s[:, :2], si, axis=0) - np.take(m[..., :2].reshape(-1, 2), hh * n_m + ni, 0)
        radius = self.visible.radius
        lo = s[:, :2].min(0) - radius - 0.02
        nb = np.ceil((s[:, :2].max(0) + radius + 0.02 - lo) / p.vote_bin).astype(int)
        # Every vote lies in the histogram: |model xy| <= radius, 0.02 m margin on each side.
        ij = np.floor((dxy - lo) / p.vote_bin).astype(np.int64)
        flat = (hh * nb[0] + ij[:, 0]) * nb[1] + ij[:, 1]
        peak = _peak_bins(flat, h, int(nb[0] * nb[1]))
        pij = np.stack(np.unravel_index(peak, (nb[0], nb[1])), 1)
        centre = lo + (pij + 0.5) * p.vote_bin  # (H, 2)
        off = dxy - centre[hh]
        near = np.sqrt(off[:, 0] * off[:, 0] + off[:, 1] * off[:, 1]) < p.vote_bin
        cnt = np.bincount(hh[near], minlength=h)
        tot = np.stack([np.bincount(hh[near], dxy[near, i], minlength=h) for i in (0, 1)], 1)
        return np.where(cnt[:, None] > 0, tot / np.maximum(cnt, 1)[:, None], centre)

    def _translation_icp(self, rot: np.ndarray, tr: np.ndarray, sub: Descriptors):
        """Translation ICP (x, y) of H hypotheses against the dense visible model of each,
        over `coarse_gates`; after the first step only the `coarse_icp_keep` with most
        matches go on. Returns the translations (H, 3) (tr, moved in place) and fs (H,): the
        fraction of sub's descriptors explained (0 for those that stopped)."""
        p = self.params
        vis = self.visible
        s = sub.positions
        h = len(rot)
        on = np.arange(h)
        for step, g in enumerate(p.coarse_gates):
            sel, mi = vis.match_batch(rot[on], tr[on], sub, g)
            m_w = se3.rotate_each(rot[on], vis.model.positions[mi]) + tr[on, None]
            n_sel = sel.sum(1)
            shift = np.einsum("hs,hsk->hk", sel, s[None, :, :2] - m_w[..., :2])
            move = n_sel >= 3
            tr[on[move], :2] += shift[move] / n_sel[move, None]
            if step == 0 and len(on) > p.coarse_icp_keep:
                on = on[np.sort(np.argsort(-n_sel, kind="stable")[: p.coarse_icp_keep])]
        fs = np.zeros(h)
        fs[on] = vis.match_batch(rot[on], tr[on], sub, p.inlier_distance * 1.25)[0].mean(1)
        return tr, fs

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
