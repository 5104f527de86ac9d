"""Pose hypotheses over all of SO(3) from point-pair features of 3-D edge descriptors.

Drost et al.'s point-pair voting (CVPR 2010), with edge tangents in place of surface normals
(the boundary-to-boundary features of Choi et al., IROS 2012). No resting pose or any other
prior on the orientation enters: every rotation is reachable, and the data vote.

A pair of descriptors (p_r, t_r), (p_o, t_o), reference first, has the feature

    F = (|d|, angle(t_r, n), angle(t_o, n), angle(t_r, t_o)),   n = d / |d|, d = p_o - p_r,

the angles between lines (tangents have no sign: each in [0, 90] degrees). Pairs shorter than
`ppf_min_distance` (m) and pairs whose reference tangent runs within `ppf_min_angle_deg` of n
(collinear points of one straight edge: no rotation about the edge) are left out.

Model side (once): all pairs of an even subset (a voxel grid of `ppf_voxel` m) of the model's
descriptors, each filed under the 16 bins around its feature (two per dimension: the bins whose
centres bracket it; bins of `ppf_distance_step` m and `ppf_angle_step_deg`), so that a scene
pair's one bin finds the model pairs whose features lie within about a bin of its own.

The local frame of a reference descriptor: R_ref (3, 3) takes t_r to +x. A correspondence of
a scene pair (a, b) with a model pair (i, j) fixes the pose up to the rotation beta about +x
that takes R_m n_m to R_s n_s, and the relative sign sigma of the tangents (t_a = sigma R t_i;
sigma = sign(t_a . n_s) sign(t_i . n_m)): R = R_s^T Q R_m, Q = Rx(beta) (sigma = +1) or
Rz(pi) Rx(beta) (sigma = -1), t = p_a - R p_i. Each scene reference descriptor a votes in its
own accumulator over (model reference i, sigma, beta in `ppf_angle_bins` bins); its
`ppf_peaks` best bins give poses, which are clustered (`ppf_cluster_distance` m,
`ppf_cluster_angle_deg`) with their votes summed.
"""

from __future__ import annotations

import numpy as np

from graspexp import se3
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.pose_params import PoseParams

__all__ = ["PairFeatures", "reference_frames"]


def reference_frames(tangents: np.ndarray) -> np.ndarray:
    """Rotations (n, 3, 3) taking each unit tangent (n, 3) to +x (the shortest arc; a half
    turn about z for -x)."""
    t = tangents / np.linalg.norm(tangents, axis=1, keepdims=True)
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(t, x)
    s = np.linalg.norm(axis, axis=1)
    c = t @ x
    ang = np.arctan2(s, c)
    safe = s > 1e-9
    k = np.where(safe[:, None], axis / np.maximum(s, 1e-12)[:, None], [0.0, 0.0, 1.0])
    return se3.exp_so3(k * np.where(safe | (c < 0), ang, 0.0)[:, None])


def _angles(p: np.ndarray, t: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Features of the pairs (a[k], b[k]) of descriptors p, t ((n, 3) each): distance (k,),
    signed cos(t_a, n) (k,), the three line angles (k, 3) (rad) and n (k, 3)."""
    d = p[b] - p[a]
    dist = np.linalg.norm(d, axis=1)
    n = d / np.maximum(dist, 1e-12)[:, None]
    c1 = np.sum(t[a] * n, axis=1)
    c2 = np.abs(np.sum(t[b] * n, axis=1))
    c3 = np.abs(np.sum(t[a] * t[b], axis=1))
    ang = np.arccos(np.clip(np.stack([np.abs(c1), c2, c3], 1), 0.0, 1.0))
    return dist, c1, ang, n


def _alpha(frames: np.ndarray, a: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(k, 3): the pair directions n (k, 3) in the local frame of their reference a (k,)."""
    return np.einsum("kij,kj->ki", frames[a], n)


class PairFeatures:
    """The model's pair-feature table and the vote of a scene (see the module).

    model: the object's descriptors (object frame); params: the `ppf_*` settings.
    """

    def __init__(self, model: Descriptors, params: PoseParams) -> None:
        self.params = p = params
        keys = np.floor(model.positions / p.ppf_voxel).astype(np.int64)
        _u, first = np.unique(keys, axis=0, return_index=True)
        idx = np.sort(first)
        self.points = model.positions[idx]
        self.tangents = model.tangents[idx] / np.linalg.norm(
            model.tangents[idx], axis=1, keepdims=True
        )
        self.frames = reference_frames(self.tangents)
        m = len(idx)
        a, b = np.divmod(np.flatnonzero(~np.eye(m, dtype=bool)), m)
        dist, c1, ang, n = _angles(self.points, self.tangents, a, b)
        self.max_distance = float(dist.max()) if len(dist) else 0.0
        ok = self._valid(dist, ang)
        a, b, dist, c1, ang, n = a[ok], b[ok], dist[ok], c1[ok], ang[ok], n[ok]
        u = _alpha(self.frames, a, n)
        phase = np.arctan2(u[:, 2], u[:, 1])
        sign = c1 >= 0
        q = np.c_[dist / p.ppf_distance_step, ang / np.radians(p.ppf_angle_step_deg)]
        key = self._key(np.floor(q).astype(np.int64))
        order = np.argsort(key, kind="stable")
        self._keys = key[order]
        self._ref = a[order].astype(np.int32)
        self._phase = phase[order]
        self._sign = sign[order]

    def _valid(self, dist: np.ndarray, ang: np.ndarray) -> np.ndarray:
        p = self.params
        return (dist >= p.ppf_min_distance) & (ang[:, 0] >= np.radians(p.ppf_min_angle_deg))

    def _key(self, q: np.ndarray) -> np.ndarray:
        """One int64 (k,) per bin index (k, 4) (each dimension offset into 0..1023)."""
        q = np.clip(q + 1, 0, 1023)
        return ((q[:, 0] * 1024 + q[:, 1]) * 1024 + q[:, 2]) * 1024 + q[:, 3]

    def vote(self, scene: Descriptors, refs: np.ndarray, partners: np.ndarray):
        """Pose hypotheses object_to_world from the scene descriptors (world): the scene
        reference descriptors refs (A,) (sorted indices) pair with the partners (P,)
        (indices). Returns rotations (K, 3, 3), translations (K, 3) and votes (K,) of the pose
        clusters, most votes first."""
        p = self.params
        sp = scene.positions
        st = scene.tangents / np.linalg.norm(scene.tangents, axis=1, keepdims=True)
        ns = len(partners)
        ra, bb = np.repeat(refs, ns), np.tile(partners, len(refs))
        keep = ra != bb
        ra, bb = ra[keep], bb[keep]
        dist, c1, ang, n = _angles(sp, st, ra, bb)
        ok = self._valid(dist, ang) & (dist <= self.max_distance + p.ppf_distance_step)
        ra, dist, c1, ang, n = ra[ok], dist[ok], c1[ok], ang[ok], n[ok]
        frames = reference_frames(st)
        u = _alpha(frames, ra, n)
        # The scene phase for sigma = +1 (u) and for sigma = -1 (Rz(pi) u: -x, -y, z).
        ph_pos = np.arctan2(u[:, 2], u[:, 1])
        ph_neg = np.arctan2(u[:, 2], -u[:, 1])
        q = np.c_[dist / p.ppf_distance_step, ang / np.radians(p.ppf_angle_step_deg)]
        key = self._key(np.floor(q).astype(np.int64))
        lo = np.searchsorted(self._keys, key, "left")
        hi = np.searchsorted(self._keys, key, "right")
        cnt = hi - lo
        pair = np.repeat(np.arange(len(key)), cnt)
        start = np.repeat(lo - np.cumsum(cnt) + cnt, cnt)
        entry = start + np.arange(len(pair))
        sigma = (c1[pair] >= 0) == self._sign[entry]  # True: +1
        ph_s = np.where(sigma, ph_pos[pair], ph_neg[pair])
        beta = np.mod(ph_s - self._phase[entry], 2 * np.pi)
        nb = p.ppf_angle_bins
        bin_ = np.minimum((beta / (2 * np.pi) * nb).astype(np.int64), nb - 1)
        m = len(self.points)
        a_slot = np.searchsorted(refs, ra[pair]) if len(pair) else pair
        cell = ((a_slot * m + self._ref[entry]) * 2 + sigma) * nb + bin_
        size = len(refs) * m * 2 * nb
        hist = np.bincount(cell, minlength=size).reshape(len(refs), -1)
        k = min(p.ppf_peaks, hist.shape[1])
        top = np.argpartition(-hist, k - 1, axis=1)[:, :k]
        votes = np.take_along_axis(hist, top, 1).reshape(-1)
        a_idx = np.repeat(refs, k)
        i_idx, rest = np.divmod(top.reshape(-1), 2 * nb)
        sg, _bins = np.divmod(rest, nb)
        # The peak cell's angle: the circular mean of its votes' beta (finer than a bin).
        flat = (np.arange(len(refs))[:, None] * (m * 2 * nb) + top).reshape(-1)
        cs = np.bincount(cell, np.cos(beta), minlength=size)[flat]
        sn = np.bincount(cell, np.sin(beta), minlength=size)[flat]
        beta_c = np.arctan2(sn, cs)
        live = votes > 0
        rot = self._rotations(frames[a_idx[live]], i_idx[live], sg[live], beta_c[live])
        tr = sp[a_idx[live]] - np.einsum("kij,kj->ki", rot, self.points[i_idx[live]])
        return self._cluster(rot, tr, votes[live].astype(float))

    def _rotations(self, fs: np.ndarray, i: np.ndarray, sigma: np.ndarray, beta: np.ndarray):
        """R = R_s^T Q R_m (K, 3, 3) of the module, fs the scene frames (K, 3, 3)."""
        q = se3.exp_so3(np.c_[beta, np.zeros((len(beta), 2))])
        flip = np.diag([-1.0, -1.0, 1.0])
        q = np.where((sigma == 0)[:, None, None], flip @ q, q)
        return np.matmul(fs.transpose(0, 2, 1), np.matmul(q, self.frames[i]))

    def _cluster(self, rot: np.ndarray, tr: np.ndarray, votes: np.ndarray):
        """Greedy pose clustering, most votes first: a pose within `ppf_cluster_distance` and
        `ppf_cluster_angle_deg` of a cluster's first pose joins it. Returns each cluster's
        vote-weighted mean pose and its summed votes, most votes first."""
        p = self.params
        order = np.argsort(-votes, kind="stable")
        rot, tr, votes = rot[order], tr[order], votes[order]
        cos_gate = np.cos(np.radians(p.ppf_cluster_angle_deg))
        label = np.full(len(rot), -1)
        heads: list[int] = []
        for k in range(len(rot)):
            if label[k] >= 0:
                continue
            label[k] = len(heads)
            heads.append(k)
            rest = np.flatnonzero(label < 0)
            if len(rest) == 0:
                break
            near = np.linalg.norm(tr[rest] - tr[k], axis=1) < p.ppf_cluster_distance
            cand = rest[near]
            tr_cos = (np.einsum("kij,ij->k", rot[cand], rot[k]) - 1.0) / 2.0
            label[cand[tr_cos > cos_gate]] = label[k]
            if len(heads) >= p.ppf_clusters:
                break
        # Each cluster's pose: the vote-weighted mean of its members (rotations averaged and
        # projected back onto SO(3)).
        n_c = len(heads)
        on = label >= 0
        w = votes[on]
        lab = label[on]
        total = np.bincount(lab, w, minlength=n_c)
        tsum = np.stack([np.bincount(lab, w * tr[on, i], minlength=n_c) for i in range(3)], 1)
        rsum = np.zeros((n_c, 3, 3))
        np.add.at(rsum, lab, w[:, None, None] * rot[on])
        u, _s, vt = np.linalg.svd(rsum)
        fix = np.ones((n_c, 3))
        fix[:, 2] = np.sign(np.linalg.det(np.matmul(u, vt)))
        r_mean = np.matmul(u * fix[:, None, :], vt)
        best = np.argsort(-total, kind="stable")
        return r_mean[best], (tsum / total[:, None])[best], total[best]
