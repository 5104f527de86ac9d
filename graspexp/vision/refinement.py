"""The refinement of pose hypotheses (paper §5), all of them at once: a yaw search by the 2-D
edges, then 6-D Gauss-Newton (ICP-like) on point-to-line residuals, jointly with the 2-D
chamfer residuals when the edge images are given.

1. Yaw search: each pose turned about the vertical through its visible model's centroid
   (and, with `yaw_search_about_origin`, through the object frame's origin) to the best 2-D
   edge score over +-`yaw_search_deg` (steps of `yaw_search_step_deg`).
2. Gauss-Newton over `fine_gates`, then (with images) the last gate again for each cap of
   `joint_caps_px`: the increment (w, v), m -> exp(w) (m - c) + c + v about the visible
   model's centroid c, minimises
   sum Huber(|P (s - m)| / sigma_3d) + sum (dt(pixel(m)) / sigma_2d_px)^2,
   P = I - u u^T the projection off the matched model edge's tangent u (scene descriptor s
   matched within the gate), dt the distance transform of the detected 2-D edges in either
   image (values under the cap count), over an even subset of at most `fine_points` of the
   visible model.

H poses: rotations rot (H, 3, 3) and translations tr (H, 3), object_to_world.
"""

from __future__ import annotations

import numpy as np

from graspexp import se3
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.edge_images import EdgeImages
from graspexp.vision.pose_params import PoseParams
from graspexp.vision.visible import VisibleModel

__all__ = ["Refinement"]


def _cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out[..., :] = a x b for vectors along the last axis (the products of np.cross)."""
    np.subtract(a[..., 1] * b[..., 2], a[..., 2] * b[..., 1], out=out[..., 0])
    np.subtract(a[..., 2] * b[..., 0], a[..., 0] * b[..., 2], out=out[..., 1])
    np.subtract(a[..., 0] * b[..., 1], a[..., 1] * b[..., 0], out=out[..., 2])


class Refinement:
    """Yaw search and Gauss-Newton refinement of H poses at once (see the module's steps).

    visible: the object's visible model; params: the refinement's settings.
    """

    def __init__(self, visible: VisibleModel, params: PoseParams) -> None:
        self.visible = visible
        self.params = params

    def refine(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors, images):
        """The refined poses (rot (H, 3, 3), tr (H, 3)) from H hypotheses, against the scene
        descriptors near the object (world) and, when given, the 2-D edge images
        (EdgeImages). Without images a pose with fewer than 6 matches stops there."""
        p = self.params
        rot, tr = self.yaw_search(rot, tr, images)
        rot, tr = rot.copy(), tr.copy()
        if images is None:
            steps = [(g, None) for g in p.fine_gates]
        else:
            gates = list(p.fine_gates) + [p.fine_gates[-1]] * len(p.joint_caps_px)
            steps = list(zip(gates, p.joint_caps_px, strict=False))
        return self.gauss_newton(rot, tr, scene, images, steps)

    def icp(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors, gates):
        """Step 2 without the 2-D terms (a 6-D point-to-line ICP) over `gates` (m): the
        moved poses (rot (H, 3, 3), tr (H, 3)); a pose with fewer than 6 matches stops."""
        return self.gauss_newton(rot.copy(), tr.copy(), scene, None, [(g, None) for g in gates])

    def shift(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors, gates):
        """Translation-only ICP of H poses over `gates` (m): each step moves a pose by the
        mean offset of the scene descriptors matched (within the gate and `max_tangent_deg`)
        to its visible model; a pose with fewer than 3 matches stays. Returns tr (H, 3)."""
        vis = self.visible
        tr = tr.copy()
        for gate in gates:
            sel, mi = vis.match_batch(rot, tr, scene, gate)
            m = se3.rotate_each(rot, vis.model.positions[mi]) + tr[:, None]
            n = sel.sum(1)
            off = np.einsum("hs,hsk->hk", sel, scene.positions[None] - m)
            move = n >= 3
            tr[move] += off[move] / n[move, None]
        return tr

    def gauss_newton(self, rot, tr, scene: Descriptors, images, steps):
        """Gauss-Newton steps [(gate m, 2-D cap px or None), ...] of H poses (moved in place
        and returned); without a cap (3-D only) a pose with fewer than 6 matches stops."""
        p = self.params
        vis = self.visible
        active = np.ones(len(rot), bool)
        for gate, cap in steps:
            views = vis.views(rot, tr)
            _pad, _valid, cen = vis.padded(views)
            c = np.einsum("hij,hj->hi", rot, cen) + tr
            a = np.broadcast_to(
                1e-6 * np.diag([1.0, 1.0, 1.0, 1e2, 1e2, 1e2]) * 1e4, (len(rot), 6, 6)
            )
            a3, b3, has = self.normal_3d(rot, tr, scene, gate, c)
            a, b = a + a3, b3
            if cap is not None:
                fine_pad, fine_valid = vis.subset(p.fine_points)
                fine = (fine_pad[views], fine_valid[views])
                a2, b2 = self.normal_2d(rot, tr, images, cap, c, fine)
                a, b = a + a2, b + b2
            else:
                active &= has  # nothing to fit: that hypothesis stops
            if not active.any():
                break
            delta = -np.linalg.solve(a, b[..., None])[..., 0]
            k = np.flatnonzero(active)
            dr = se3.exp_so3(delta[k, :3])
            rot[k] = np.matmul(dr, rot[k])
            tr[k] = np.einsum("hij,hj->hi", dr, tr[k] - c[k]) + c[k] + delta[k, 3:]
        return rot, tr

    def yaw_turns(self, centroid: np.ndarray, origin: np.ndarray):
        """The yaw search's candidates for H poses: turns (K,) (rad) and, per pose and turn,
        the pivot (H, K, 3) the turn is about: the visible model's centroid (H, 3) for every
        turn, the current pose (turn 0) first, as it wins ties; then, with
        `yaw_search_about_origin`, the same turns but 0 about the object frame's origin
        (H, 3). (Turning a nearly round object, the pan's disk or the basket, about its axis
        keeps the round part in place and moves only the rest, such as a handle.)"""
        p = self.params
        steps = np.radians(
            np.arange(-p.yaw_search_deg, p.yaw_search_deg + 1e-9, p.yaw_search_step_deg)
        )
        steps = steps[steps != 0.0]
        turns = np.r_[0.0, steps]
        pivots = np.repeat(centroid[:, None], len(turns), axis=1)
        if p.yaw_search_about_origin:
            turns = np.r_[turns, steps]
            pivots = np.concatenate([pivots, np.repeat(origin[:, None], len(steps), axis=1)], 1)
        return turns, pivots

    def yaw_search(self, rot: np.ndarray, tr: np.ndarray, images: EdgeImages | None):
        """Each of H poses (rot (H, 3, 3), tr (H, 3)) turned by the candidate of `yaw_turns`
        with the best 2-D edge score: soft edge agreement x edges explained, the latter
        (costly) for the `yaw_search_explained` best turns by the former only; the former
        over an even subset of at most `yaw_search_points` of the visible model (all of it
        when None), the latter over all of it. Each candidate scores its own visible model
        (the view can change as it turns). Unchanged without images."""
        p = self.params
        vis = self.visible
        if images is None:
            return rot, tr
        h = len(rot)
        _idx, _valid, cen = vis.padded(vis.views(rot, tr))
        c = np.einsum("hij,hj->hi", rot, cen) + tr
        steps, pivots = self.yaw_turns(c, tr)
        k = len(steps)
        rz = se3.rot_z(steps)
        rots = np.matmul(rz[None], rot[:, None]).reshape(h * k, 3, 3)
        trs = (np.einsum("kij,hkj->hki", rz, tr[:, None] - pivots) + pivots).reshape(h * k, 3)
        views = vis.views(rots, trs)
        pad, valid, _cen = vis.padded(views)
        fp, fv = pad, valid
        if p.yaw_search_points is not None:
            sp, sv = vis.subset(p.yaw_search_points)
            fp, fv = sp[views], sv[views]
        mf = se3.rotate_each(rots, vis.model.positions[fp]) + trs[:, None]
        fv = fv & vis.off_floor(mf)
        dd = images.distances(mf.reshape(-1, 3)).reshape(h * k, -1, 2)
        g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2)
        fwd = ((g * fv[..., None]).sum(axis=(1, 2)) / (2 * np.maximum(fv.sum(1), 1))).reshape(h, k)
        # The image edges explained only for each one's likeliest turns (the others score 0).
        top = np.argsort(-fwd, axis=1, kind="stable")[:, : p.yaw_search_explained]
        top = (np.arange(h)[:, None] * k + top).reshape(-1)
        mw = se3.rotate_each(rots[top], vis.model.positions[pad[top]]) + trs[top, None]
        score = np.zeros(h * k)
        score[top] = fwd.reshape(-1)[top] * images.explained_batch(
            mw, valid[top] & vis.off_floor(mw), p.coarse_sigma_px
        )
        best = np.arange(h) * k + np.argmax(score.reshape(h, k), axis=1)
        return rots[best], trs[best]

    def normal_3d(self, rot, tr, scene: Descriptors, gate: float, c: np.ndarray):
        """Normal equations (H, 6, 6), (H, 6) of the point-to-line residuals / sigma_3d
        (Huber beyond sigma_3d) of the scene descriptors matched within `gate`, in the
        increment (w, v) about the centres c (H, 3); zero for a pose with fewer than 6
        matches, which `has` (H,) marks False."""
        vis = self.visible
        sel, mi = vis.match_batch(rot, tr, scene, gate)
        has = sel.sum(1) >= 6
        m = se3.rotate_each(rot, vis.model.positions[mi]) + tr[:, None]
        u = se3.rotate_each(rot, vis.model.tangents[mi])
        e = scene.positions[None] - m
        r = e - np.sum(e * u, axis=-1, keepdims=True) * u
        # P B with B = [skew(m - c), -I], P = I - u u^T: u^T skew(d) = (u x d)^T.
        d = m - c[:, None]
        jac = np.empty((*m.shape[:2], 3, 6))
        ud = np.empty(d.shape)
        _cross_into(u, d, ud)
        jac[..., :3] = se3.skew(d) - u[..., :, None] * ud[..., None, :]
        jac[..., 3:] = u[..., :, None] * u[..., None, :] - np.eye(3)
        rn = np.linalg.norm(r, axis=-1)
        hub = self.params.sigma_3d
        wts = np.where(rn < hub, 1.0, hub / np.maximum(rn, 1e-12)) / self.params.sigma_3d**2
        wts = wts * (sel & has[:, None])
        jw = (jac * wts[..., None, None]).reshape(len(rot), -1, 6)
        jf = jac.reshape(len(rot), -1, 6)
        a = np.matmul(jw.transpose(0, 2, 1), jf)
        b = np.matmul(jw.transpose(0, 2, 1), r.reshape(len(rot), -1, 1))[..., 0]
        return a, b, has

    def normal_2d(self, rot, tr, images: EdgeImages, cap: float, c: np.ndarray, vis):
        """Normal equations (H, 6, 6), (H, 6) of the 2-D chamfer residuals / sigma_2d_px
        (distance-transform values of the projected model, those under `cap` px) in both
        images, same increment, over the model descriptors vis = (indices (H, N), validity
        (H, N)) of each pose."""
        pad, valid = vis
        h, n = pad.shape
        m = (se3.rotate_each(rot, self.visible.model.positions[pad]) + tr[:, None]).reshape(-1, 3)
        xr = images.rect(m)
        dm = m - np.repeat(c, n, axis=0)
        fx, fy = images.K[0, 0], images.K[1, 1]
        wgt = 1.0 / self.params.sigma_2d_px**2
        a = np.zeros((h, 6, 6))
        b = np.zeros((h, 6))
        for cam in (0, 1):
            uv = images.pixels(xr, cam)
            rg = images.sample(cam, uv)  # (H N, 3): dt, d/du, d/dv
            ok = (rg[:, 0] < cap) & valid.reshape(-1) & self.visible.off_floor(m)
            r, gu, gv = rg[:, 0] * ok, rg[:, 1] * ok, rg[:, 2] * ok
            x = xr[:, 0] - (images.baseline if cam == 1 else 0.0)
            y, z = xr[:, 1], np.maximum(xr[:, 2], 1e-6)
            # dr/dX_r = g^T d(pixel)/d(X_r); in the world q = rot dr/dX_r^T (X_r = rot^T m).
            gr = np.stack([gu * fx / z, gv * fy / z, -(gu * fx * x + gv * fy * y) / z**2], 1)
            q = gr @ images.rot.T
            # d m = -skew(m - c) w + v  =>  dr = ((m - c) x q) . w + q . v
            jac = np.empty((h * n, 6))
            _cross_into(dm, q, jac[:, :3])
            jac[:, 3:] = q
            jac = jac.reshape(h, n, 6)
            jt = jac.transpose(0, 2, 1)
            a += wgt * np.matmul(jt, jac)
            b += wgt * np.matmul(jt, r.reshape(h, n, 1))[..., 0]
        return a, b
