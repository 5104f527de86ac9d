"""Slow references of graspexp.vision's batched pose code: the same refinement and scores, one
pose at a time, as the estimator once ran them. Not a test module: test_vision_pose.py checks
the batched code (refinement.Refinement, judge.Judge) against them.

`est` is a PoseEstimator; a pose is object_to_world as rot (3, 3), tr (3,).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from graspexp import se3


def exp_so3(w: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of one rotation vector w (3,) (Rodrigues)."""
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3) + se3.skew(w)
    k = se3.skew(w / th)
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * (k @ k)


def visible(est, view: int, at_most: int | None = None) -> tuple[np.ndarray, cKDTree]:
    """Indices of the model descriptors seen in acquisition view `view` and their tree (an even
    subset of at most `at_most` of them where given)."""
    model = est.visible.model
    idx = np.flatnonzero(est.visible.seen[:, view])
    if len(idx) < 3:
        idx = np.arange(len(model))
    if at_most is not None and len(idx) > at_most:
        idx = idx[np.linspace(0, len(idx) - 1, at_most).astype(int)]
    return idx, cKDTree(model.positions[idx])


def off_floor(est, idx: np.ndarray, rot: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """(k,) bool: of the model descriptors idx, those above `model_floor_band` at the pose."""
    return (est.visible.model.positions[idx] @ rot.T + tr)[:, 2] > est.params.model_floor_band


def expected(est, idx: np.ndarray, rot: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """(k,) bool: of the visible descriptors idx, those the rig can triangulate (their image
    direction is at least `min_row_angle_deg` from the epipolar rows of one of its pairs)."""
    model = est.visible.model
    out = np.zeros(len(idx), bool)
    for stereo in (est.stereo, est.visible.vertical):
        if stereo is None:
            continue
        rrot, centre = stereo.rect_to_world
        p = (model.positions[idx] @ rot.T + tr - centre) @ rrot
        t = model.tangents[idx] @ rot.T @ rrot
        z = np.maximum(p[:, 2:3], 1e-6)
        du = t[:, :2] / z - p[:, :2] * t[:, 2:3] / z**2
        n = np.linalg.norm(du, axis=1)
        sin_row = np.abs(du[:, 1]) / np.maximum(n, 1e-12)
        out |= (n > 1e-9) & (sin_row > np.sin(np.radians(est.params.min_row_angle_deg)))
    return out


def score3d(est, rot, tr, scene, scene_tree: cKDTree):
    """(inlier mask, fraction of scene explained, fraction of expected model found)."""
    p = est.params
    inl, _mi, _d = est.visible.match(rot, tr, scene, p.inlier_distance * 1.25)
    idx, _tree = visible(est, est.visible.view(rot, tr))
    idx = idx[off_floor(est, idx, rot, tr)]
    exp = idx[expected(est, idx, rot, tr)]
    if len(exp) == 0:
        return inl, float(inl.mean()), 0.0
    mw = est.visible.model.positions[exp] @ rot.T + tr
    d, _ = scene_tree.query(mw, distance_upper_bound=p.inlier_distance * 1.25)
    return inl, float(inl.mean()), float(np.mean(np.isfinite(d)))


def normal_3d(est, rot, tr, scene, gate: float, c: np.ndarray):
    """Normal equations (6, 6), (6,) of the point-to-line residuals / sigma_3d, in the
    increment (w, v): m -> exp(w) (m - c) + c + v; None with fewer than 6 matches."""
    model = est.visible.model
    ok, mi, _d = est.visible.match(rot, tr, scene, gate)
    if ok.sum() < 6:
        return None
    m = model.positions[mi[ok]] @ rot.T + tr
    u = model.tangents[mi[ok]] @ rot.T
    e = scene.positions[ok] - m
    r = e - np.sum(e * u, axis=1, keepdims=True) * u  # residual P (s - m), P = I - u u^T
    # d(m)/d(w, v) = [-skew(m - c), I]; residual = P (s - m) so d r = -P d m.
    b6 = np.concatenate([se3.skew(m - c), -np.broadcast_to(np.eye(3), (len(m), 3, 3))], 2)
    jac = b6 - u[:, :, None] * np.einsum("ki,kij->kj", u, b6)[:, None, :]  # P B (k, 3, 6)
    rn = np.linalg.norm(r, axis=1)
    hub = est.params.sigma_3d
    wts = np.where(rn < hub, 1.0, hub / np.maximum(rn, 1e-12)) / est.params.sigma_3d**2
    jw = jac * wts[:, None, None]
    a = jw.reshape(-1, 6).T @ jac.reshape(-1, 6)
    b = jw.reshape(-1, 6).T @ r.reshape(-1)
    return a, b


def normal_2d(est, rot, tr, images, cap: float, c: np.ndarray):
    """Normal equations of the 2-D chamfer residuals (distance-transform values of the
    projected visible model, capped at `cap` px) in both images, same increment; over an even
    subset of at most `fine_points` of the visible model descriptors."""
    idx, _t = visible(est, est.visible.view(rot, tr), est.params.fine_points)
    m = est.visible.model.positions[idx] @ rot.T + tr
    xr = images.rect(m)
    fx, fy = images.K[0, 0], images.K[1, 1]
    a = np.zeros((6, 6))
    b = np.zeros(6)
    for cam in (0, 1):
        uv = images.pixels(xr, cam)
        rg = images.sample(cam, uv)  # (n, 3): dt, d/du, d/dv
        ok = (rg[:, 0] < cap) & (m[:, 2] > est.params.model_floor_band)
        r, gu, gv = rg[ok, 0], rg[ok, 1], rg[ok, 2]
        x = xr[ok, 0] - (images.baseline if cam == 1 else 0.0)
        y, z = xr[ok, 1], np.maximum(xr[ok, 2], 1e-6)
        # dr/dX_r = g^T d(pixel)/d(X_r); in the world q = rot dr/dX_r^T (X_r = rot^T m).
        gr = np.stack([gu * fx / z, gv * fy / z, -(gu * fx * x + gv * fy * y) / z**2], 1)
        q = gr @ images.rot.T
        # d m = -skew(m - c) w + v  =>  dr = ((m - c) x q) . w + q . v
        jac = np.concatenate([np.cross(m[ok] - c, q), q], 1)  # (k, 6)
        wgt = 1.0 / est.params.sigma_2d_px**2
        a += wgt * jac.T @ jac
        b += wgt * jac.T @ r
    return a, b


def yaw_search(est, rot, tr, images):
    """Turn about the vertical through the visible model's centroid (and, with
    `yaw_search_about_origin`, through the object frame's origin) to the best 2-D edge score
    over +-`yaw_search_deg`: soft edge agreement x edges explained, the latter for the
    `yaw_search_explained` best turns by the former only; the former over an even subset of
    at most `yaw_search_points` of the visible model, the latter over all of it."""
    p = est.params
    if images is None:
        return rot, tr
    vis = est.visible
    idx, _t = visible(est, vis.view(rot, tr))
    c = vis.model.positions[idx].mean(axis=0) @ rot.T + tr
    steps, pivots = est.refinement.yaw_turns(c[None], tr[None])
    rz = se3.rot_z(steps)
    rots = rz @ rot
    trs = np.einsum("kij,kj->ki", rz, tr - pivots[0]) + pivots[0]
    # Each candidate scores its own visible subset (the view can change as it turns).
    d = np.einsum("kji,kj->ki", rots, vis.rig - trs)
    views = vis.vm.nearest_view(d / np.linalg.norm(d, axis=1, keepdims=True))

    def padded(at_most):
        sets = [visible(est, int(v), at_most)[0] for v in views]
        pad = np.zeros((len(steps), max(len(i) for i in sets)), int)
        valid = np.zeros(pad.shape, bool)
        for k, i in enumerate(sets):
            pad[k, : len(i)], valid[k, : len(i)] = i, True
        mw = se3.rotate_each(rots, vis.model.positions[pad]) + trs[:, None]
        return mw, valid & (mw[..., 2] > p.model_floor_band)

    mw, valid = padded(p.yaw_search_points)
    dd = images.distances(mw.reshape(-1, 3)).reshape(*valid.shape, 2)
    g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2)
    fwd = (g * valid[..., None]).sum(axis=(1, 2)) / (2 * np.maximum(valid.sum(1), 1))
    top = np.argsort(-fwd, kind="stable")[: p.yaw_search_explained]
    mw, valid = padded(None)
    score = np.zeros(len(steps))
    score[top] = fwd[top] * images.explained_batch(mw[top], valid[top], p.coarse_sigma_px)
    k = int(np.argmax(score))
    return rots[k], trs[k]


def refine(est, rot, tr, scene, images):
    """One hypothesis refined: the yaw search, then Gauss-Newton over the fine gates (and the
    joint 3-D/2-D steps with images); stops where nothing is left to fit."""
    p = est.params
    rot, tr = yaw_search(est, rot, tr, images)
    if images is None:
        steps = [(g, None) for g in p.fine_gates]
    else:
        gates = list(p.fine_gates) + [p.fine_gates[-1]] * len(p.joint_caps_px)
        steps = list(zip(gates, p.joint_caps_px, strict=False))
    for gate, cap in steps:
        idx, _t = visible(est, est.visible.view(rot, tr))
        c = est.visible.model.positions[idx].mean(axis=0) @ rot.T + tr
        a = 1e-6 * np.diag([1.0, 1.0, 1.0, 1e2, 1e2, 1e2]) * 1e4
        b = np.zeros(6)
        ne = normal_3d(est, rot, tr, scene, gate, c)
        if ne is not None:
            a = a + ne[0]
            b = b + ne[1]
        if cap is not None:
            a2, b2 = normal_2d(est, rot, tr, images, cap, c)
            a, b = a + a2, b + b2
        if ne is None and cap is None:
            break
        delta = -np.linalg.solve(a, b)
        dr = exp_so3(delta[:3])
        rot = dr @ rot
        tr = dr @ (tr - c) + c + delta[3:]
    return rot, tr
