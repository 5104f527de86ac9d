"""6-D pose of the object from one stereo view (paper §5), with a view-aware model.

Input: the scene's 3-D edge descriptors (world frame) and, optionally, the 2-D edge masks of the
rectified pair (edges.StereoEdges); prior knowledge: the object's view-aware model
(model.ViewModel: descriptors in the object frame, which of them each acquisition view sees,
and the object's resting poses). Nothing here reads the simulator's state.

1. Scene descriptors on the floor or outside the workspace are dropped; the densest cluster
   within the object's radius is kept.
2. Hypotheses: each resting pose x `yaw_steps` yaws, placed on the cluster's centroid. Each
   hypothesis uses only the model descriptors seen from its viewing direction (the direction
   of the rig in the object frame picks the nearest acquisition view): a pan face up shows
   the inner rim and bottom edges, face down the outer bottom edge, so a flipped pose can no
   longer borrow the edges of the other side.
3. Coarse alignment per hypothesis: planar ICP (yaw, x, y) against its visible descriptors;
   score = (fraction of scene descriptors explained) x (fraction of expected model
   descriptors found), where "expected" leaves out the edges running along the epipolar
   rows, which stereo cannot triangulate. Cheap scores prune before costly ones: the
   translation ICP goes on with the hypotheses with most matches after its first step, only
   the best by the 3-D score are scored against the 2-D edges, and the yaw search of step 4
   counts the image edges explained only for each hypothesis' best turns (ranked by the soft
   edge agreement of an even subset of the visible model, `yaw_search_points`).
4. Refinement of the best few: 6-D Gauss-Newton on point-to-line residuals (scene point to
   the model edge through its match, Huber), then jointly with the 2-D chamfer residuals: the
   visible model descriptors (an even subset of at most `fine_points`) projected into both
   rectified images against the distance transform of the detected 2-D edges (which do see
   the edges parallel to the baseline).
5. The best refined hypothesis by the same score (times the 2-D edge agreement) is returned;
   too few inliers, too little coverage or a large error make it a failure.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.vision.bilinear import _blend, _corners
from graspexp.vision.camera import StereoCalibration
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.model import ViewModel
from graspexp.vision.stereo_edges import StereoEdges

__all__ = ["PoseEstimate", "PoseEstimator", "PoseParams", "pose_error"]

_DT_MARGIN = 32  # px: the distance transforms' window around the object's region
_VIEW_SPACING = 10.0  # m along x between the views' copies of the model in the stacked tree


@dataclass(frozen=True)
class PoseParams:
    """Settings (metres, pixels, degrees) of hypotheses, ICP, the 2-D term and failure test."""

    yaw_steps: int = 36
    workspace: tuple[float, float, float, float] = (0.15, 0.75, -0.40, 0.40)
    floor_band: float = 0.003
    max_scene: int = 300
    vote_scene: int = 40
    vote_model: int = 150
    vote_bin: float = 0.006
    vote_height: float = 0.008
    coarse_gates: tuple[float, ...] = (0.012, 0.008, 0.006)
    keep: int = 6
    nms_distance: float = 0.01
    nms_angle_deg: float = 15.0
    coarse_icp: bool = False
    coarse_explained: int = 16
    coarse_yaw_offsets_deg: tuple[float, ...] = (-4.0, -2.0, 0.0, 2.0, 4.0)
    batched: bool = True
    coarse_points: int = 100
    coarse_icp_keep: int = 72  # hypotheses (most matches after one step) the ICP goes on with
    coarse_candidates: int = 48  # hypotheses (best by fs after the translation ICP) scored in 2-D
    fine_gates: tuple[float, ...] = (0.010, 0.006, 0.004, 0.004)
    joint_caps_px: tuple[float, ...] = (6.0, 5.0, 4.0, 3.0, 2.5, 2.0, 2.0)
    fine_points: int = 300  # visible model descriptors (an even subset) in the 2-D GN terms
    max_tangent_deg: float = 35.0
    min_row_angle_deg: float = 20.0
    inlier_distance: float = 0.004
    sigma_3d: float = 0.0015
    sigma_2d_px: float = 1.0
    coarse_sigma_px: float = 3.0
    region_px: float = 25.0
    yaw_search_deg: float = 7.5
    yaw_search_step_deg: float = 1.5
    yaw_search_explained: int = 5  # turns (best by the soft edge score) scored by 'explained'
    yaw_search_points: int | None = 150  # the soft edge score's points (even subset; None: all)
    yaw_search_about_origin: bool = True  # also turn about the object frame's origin
    edge_tolerance_px: float = 2.0
    min_scene: int = 3
    min_inliers: int = 8
    min_inlier_fraction: float = 0.5
    min_coverage: float = 0.15
    min_edge_fraction: float = 0.8
    max_rms: float = 0.003
    # Tracking (see `estimate`'s prior): the refined prior must score at least this fraction
    # of the prior's own score, and lie within the refinement's reach of the prior: the first
    # fine gate's distance (with margin) and a little more than the yaw search's turn.
    track_min_score_ratio: float = 0.85
    track_max_shift: float = 0.015
    track_max_turn_deg: float = 10.0


@dataclass(frozen=True)
class PoseEstimate:
    """object_to_world estimate and its fit quality; `ok` False means pose estimation failed.

    inliers: scene descriptors explained by the model; inlier_fraction: of the scene
    descriptors near the object; coverage: fraction of the expected model descriptors found in
    the scene; edge_fraction: of the visible model descriptors on a 2-D edge in both images
    (1 without images); rms: inlier point-to-line RMS (m); reason: why it failed; timing:
    seconds per stage where the caller measured them; tracked: found from a prior (see
    `PoseEstimator.estimate`).
    """

    ok: bool
    pose: se3.Pose | None
    inliers: int
    inlier_fraction: float
    coverage: float
    edge_fraction: float
    rms: float
    score: float
    reason: str = ""
    timing: dict = field(default_factory=dict)
    tracked: bool = False  # refined from the caller's prior, without the hypothesis search

    def with_timing(self, **seconds: float) -> PoseEstimate:
        """A copy with `timing` updated (seconds per stage: render, extract, pose)."""
        return replace(self, timing={**self.timing, **seconds})


def _rot_z(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((*np.shape(a), 3, 3))
    r[..., 0, 0] = c
    r[..., 0, 1] = -s
    r[..., 1, 0] = s
    r[..., 1, 1] = c
    r[..., 2, 2] = 1.0
    return r


def _shift(views: np.ndarray) -> np.ndarray:
    """Offsets (n, 3) of the views' copies in the stacked tree: view v at (v x spacing, 0, 0)."""
    out = np.zeros((len(views), 3))
    out[:, 0] = np.asarray(views, float) * _VIEW_SPACING
    return out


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


def _turn(rot: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors v (H, N, 3) turned by their rotations rot (H, 3, 3): rot[h] @ v[h, n]."""
    return np.matmul(v, rot.transpose(0, 2, 1))


def _cross_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out[..., :] = a x b for vectors along the last axis (the products of np.cross)."""
    np.subtract(a[..., 1] * b[..., 2], a[..., 2] * b[..., 1], out=out[..., 0])
    np.subtract(a[..., 2] * b[..., 0], a[..., 0] * b[..., 2], out=out[..., 1])
    np.subtract(a[..., 0] * b[..., 1], a[..., 1] * b[..., 0], out=out[..., 2])


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def _exp_so3(w: np.ndarray) -> np.ndarray:
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3) + _skew(w)
    k = _skew(w / th)
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * (k @ k)


def _exp_so3_batch(w: np.ndarray) -> np.ndarray:
    """`_exp_so3` of rotation vectors w (H, 3): rotation matrices (H, 3, 3) (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-12
    k = _skew(w / np.where(small, 1.0, th)[:, None])
    s = np.where(small, 0.0, np.sin(th))[:, None, None]
    c = np.where(small, 0.0, 1 - np.cos(th))[:, None, None]
    out = np.eye(3) + s * k + c * np.matmul(k, k)
    out[small] = np.eye(3) + _skew(w[small])
    return out


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """img (h, w) or (h, w, c) sampled at float pixels (u, v) (n,), clamped to the border;
    returns (n,) or (n, c) float64."""
    h, w = img.shape[:2]
    i, fu, fv = _corners(u, v, h, w)
    if img.ndim == 2:
        flat = img.reshape(-1)
    else:
        flat = img.reshape(h * w, -1)
        fu, fv = fu[:, None], fv[:, None]
    a, b, c, d = (np.take(flat, j, axis=0) for j in (i, i + 1, i + w, i + w + 1))
    return _blend(a, b, c, d, fu, fv)


class _Images:
    """Distance transforms (px) of the 2-D edges of both rectified images and their gradients,
    with the rectified projection: X_r = rot^T (X_w - c_left); right camera at +baseline x.

    Given the object's region (`world`, `radius_px`: see `set_region`), the transforms are
    computed only in a window `_DT_MARGIN` px around it: there they equal those of the whole
    image wherever the nearest edge is closer than the margin (farther than any score or
    residual looks); samples outside the window take its border's values."""

    def __init__(
        self,
        stereo: StereoCalibration,
        edges: StereoEdges,
        world: np.ndarray | None = None,
        radius_px: float = 25.0,
    ) -> None:
        self.rot, self.centre = stereo.rect_to_world
        self.K = stereo.Kr
        self.baseline = stereo.baseline
        self.masks = (edges.left, edges.right)
        self.region: list = []
        self._discs: dict[int, np.ndarray] = {}
        h, w = edges.left.shape
        windows = [(0, 0, w, h), (0, 0, w, h)]
        if world is not None:
            self.set_region(world, radius_px)
            for cam, ((u0, v0, u1, v1), e) in enumerate(self.region):
                if len(e):
                    windows[cam] = (
                        max(u0 - _DT_MARGIN, 0),
                        max(v0 - _DT_MARGIN, 0),
                        min(u1 + _DT_MARGIN, w),
                        min(v1 + _DT_MARGIN, h),
                    )
        self.origin = []  # per image: (u, v) of the window's first pixel
        self.dt = []
        self.dtg = []  # per image (h, w, 3) float32: distance, d/du, d/dv (one gather for all)
        for m, (u0, v0, u1, v1) in zip(self.masks, windows, strict=True):
            dt = cv2.distanceTransform((~m[v0:v1, u0:u1]).astype(np.uint8), cv2.DIST_L2, 5)
            gx = cv2.Sobel(dt, cv2.CV_32F, 1, 0, ksize=3) / 8.0
            gy = cv2.Sobel(dt, cv2.CV_32F, 0, 1, ksize=3) / 8.0
            self.origin.append(np.array([u0, v0], float))
            self.dt.append(dt)
            self.dtg.append(cv2.merge([dt, gx, gy]))

    def set_region(self, world: np.ndarray, radius_px: float) -> None:
        """The object's image region: within radius_px of the projections of world points
        (n, 3), by a distance transform (3 x 3 chamfer approximation of the Euclidean
        distance); its edge pixels are what a hypothesis must explain. Per image: the crop box
        (u0, v0, u1, v1) and the edge pixels (k, 2) as integer (u, v) inside it."""
        self.region = []
        xr = self.rect(world)
        for cam in (0, 1):
            uv, _ = self.project(xr, cam)
            edge = self.masks[cam]
            h, w = edge.shape
            pad = int(radius_px) + 2
            u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - pad, 0)
            u1 = int(min(np.ceil(uv[:, 0].max()) + pad, w))
            v1 = int(min(np.ceil(uv[:, 1].max()) + pad, h))
            if u1 - u0 < 2 or v1 - v0 < 2:
                self.region.append(((0, 0, 1, 1), np.zeros((0, 2), int)))
                continue
            free = np.full((v1 - v0, u1 - u0), 255, np.uint8)
            ij = np.round(uv).astype(int) - [u0, v0]
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < u1 - u0) & (ij[:, 1] >= 0) & (ij[:, 1] < v1 - v0)
            free[ij[ok, 1], ij[ok, 0]] = 0
            near = cv2.distanceTransform(free, cv2.DIST_L2, 3) <= int(radius_px)
            vs, us = np.nonzero(near & edge[v0:v1, u0:u1])
            self.region.append(((int(u0), int(v0), u1, v1), np.stack([us, vs], 1)))

    def sample(self, cam: int, uv: np.ndarray) -> np.ndarray:
        """Distance, d/du and d/dv (n, 3) at pixels uv (n, 2) of image `cam` (bilinear)."""
        o = self.origin[cam]
        return _bilinear(self.dtg[cam], uv[:, 0] - o[0], uv[:, 1] - o[1])

    def explained(self, world: np.ndarray, tol_px: float) -> float:
        """Fraction of the region's edge pixels (both images) within about tol_px of a
        projected world point (n, 3) (points drawn into the crop, dilated by a disc)."""
        w = np.asarray(world, float)
        return float(self.explained_batch(w[None], np.ones((1, len(w)), bool), tol_px)[0])

    def explained_batch(self, world: np.ndarray, valid: np.ndarray, tol_px: float) -> np.ndarray:
        """`explained` of H point sets at once: world (H, N, 3), of which the points valid
        (H, N) count; returns (H,). The H crops are stacked in one image, separated by empty
        rows wider than the disc, and dilated in one call."""
        nh = world.shape[0]
        k = 2 * round(tol_px) + 1
        disc = self._discs.get(k)
        if disc is None:
            disc = self._discs[k] = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        xr = self.rect(world.reshape(-1, 3))
        hit = np.zeros(nh)
        tot = 0
        for cam, ((u0, v0, u1, v1), e) in enumerate(self.region):
            if len(e) == 0 or world.shape[1] == 0:
                continue
            uv = self.pixels(xr, cam)
            ij = np.round(uv).astype(int).reshape(nh, -1, 2) - [u0, v0]
            cw, ch = u1 - u0, v1 - v0
            ok = valid & (ij[..., 0] >= 0) & (ij[..., 0] < cw) & (ij[..., 1] >= 0)
            ok &= ij[..., 1] < ch
            hh, nn = np.divmod(np.flatnonzero(ok), ok.shape[1])
            stride = ch + k // 2 + 1
            canvas = np.zeros((nh * stride, cw), np.uint8)
            canvas[hh * stride + ij[hh, nn, 1], ij[hh, nn, 0]] = 1
            canvas = cv2.dilate(canvas, disc).reshape(nh, stride, cw)
            hit += canvas[:, e[:, 1], e[:, 0]].sum(axis=1)
            tot += len(e)
        return hit / tot if tot else np.zeros(nh)

    def rect(self, world: np.ndarray) -> np.ndarray:
        return (world - self.centre) @ self.rot

    def project(self, xr: np.ndarray, cam: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (n, 2) and the Jacobian (n, 2, 3) d(pixel)/d(X_r) in camera `cam`."""
        uv = self.pixels(xr, cam)
        x = xr[:, 0] - (self.baseline if cam == 1 else 0.0)
        y, z = xr[:, 1], np.maximum(xr[:, 2], 1e-6)
        fx, fy = self.K[0, 0], self.K[1, 1]
        jac = np.zeros((len(z), 2, 3))
        jac[:, 0, 0] = fx / z
        jac[:, 0, 2] = -fx * x / z**2
        jac[:, 1, 1] = fy / z
        jac[:, 1, 2] = -fy * y / z**2
        return uv, jac

    def pixels(self, xr: np.ndarray, cam: int) -> np.ndarray:
        """Pixels (n, 2) in camera `cam` of rectified-left points xr (n, 3)."""
        x = xr[:, 0] - (self.baseline if cam == 1 else 0.0)
        y, z = xr[:, 1], np.maximum(xr[:, 2], 1e-6)
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        return np.stack([fx * x / z + cx, fy * y / z + cy], 1)

    def distances(self, world: np.ndarray) -> np.ndarray:
        """Distance (n, 2) in px from each world point's projection to the nearest 2-D edge
        in the left and the right image."""
        xr = self.rect(world)
        out = []
        for cam in (0, 1):
            uv = self.pixels(xr, cam) - self.origin[cam]
            out.append(_bilinear(self.dt[cam], uv[:, 0], uv[:, 1]))
        return np.stack(out, 1)


class PoseEstimator:
    """Registers an object's view-aware model to the descriptors of one stereo view.

    vm: the object's model.ViewModel; stereo: the rig's calibration (rectified frames, and the
    viewing direction of hypotheses).
    """

    def __init__(
        self, vm: ViewModel, stereo: StereoCalibration, params: PoseParams = PoseParams()
    ) -> None:
        if len(vm.descriptors) < 10:
            raise ValueError("the visual model has fewer than 10 descriptors")
        self.vm = vm
        self.model = vm.descriptors
        self.stereo = stereo
        self.params = params
        self.rig = 0.5 * (stereo.left.centre + stereo.right.centre)
        self.radius = float(np.max(np.linalg.norm(self.model.positions, axis=1)))
        self._trees: dict[tuple[int, int | None], tuple[np.ndarray, cKDTree]] = {}
        self._sparse = False  # during the coarse stage: at most `coarse_points` per view
        self._cos_gate = np.cos(np.radians(params.max_tangent_deg))
        few = vm.visible.sum(axis=0) < 3  # views that see almost nothing use the whole model
        self._vis_dense = vm.visible | few[None, :]
        # Every view's dense visible model in one tree, view v's copy moved by v x spacing
        # along x: a query moved the same way, with a gate far below the spacing (object-frame
        # points lie within metres of the origin), finds only view v's points.
        mi, vi = np.nonzero(self._vis_dense)
        self._stack_index = mi
        self._stack_tree = cKDTree(self.model.positions[mi] + _shift(vi))
        # Per view, padded to one width: the dense visible model (indices, validity, count,
        # centroid) and the coarse subset (at most `coarse_points` indices, 0/1 weights).
        nv = self._vis_dense.shape[1]
        count = self._vis_dense.sum(axis=0)
        self._dense_count = count
        self._dense_pad = np.zeros((nv, int(count.max())), int)
        self._dense_valid = np.arange(self._dense_pad.shape[1]) < count[:, None]
        self._dense_centroid = np.zeros((nv, 3))
        n = params.coarse_points
        self._coarse_pad = np.zeros((nv, n), int)
        self._coarse_w = np.zeros((nv, n))
        self._subsets: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for v in range(nv):
            idx = np.flatnonzero(self._vis_dense[:, v])
            self._dense_pad[v, : len(idx)] = idx
            self._dense_centroid[v] = self.model.positions[idx].mean(0)
            if len(idx) > n:
                idx = idx[np.linspace(0, len(idx) - 1, n).astype(int)]
            self._coarse_pad[v, : len(idx)], self._coarse_w[v, : len(idx)] = idx, 1.0

    def _subset_padded(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Per view, an even subset of at most n of its dense visible model (the rule of
        `_visible(view, n)`), padded to one width: indices (V, n') and validity (V, n')."""
        hit = self._subsets.get(n)
        if hit is None:
            nv = self._vis_dense.shape[1]
            width = int(min(n, self._dense_count.max()))
            pad = np.zeros((nv, width), int)
            valid = np.zeros((nv, width), bool)
            for v in range(nv):
                idx = np.flatnonzero(self._vis_dense[:, v])
                if len(idx) > width:
                    idx = idx[np.linspace(0, len(idx) - 1, width).astype(int)]
                pad[v, : len(idx)], valid[v, : len(idx)] = idx, True
            hit = self._subsets[n] = (pad, valid)
        return hit

    # -- the model seen from a pose ----------------------------------------------------------

    def _view(self, rot: np.ndarray, tr: np.ndarray) -> int:
        d = rot.T @ (self.rig - tr)
        return int(self.vm.nearest_view(d / np.linalg.norm(d))[0])

    def _visible(self, view: int, at_most: int | None = None) -> tuple[np.ndarray, cKDTree]:
        """Indices of the model descriptors seen in acquisition view `view` and their tree
        (an even subset of at most `coarse_points` of them during the coarse stage, of at
        most `at_most` where given)."""
        n = self.params.coarse_points if self._sparse else at_most
        key = (view, n)
        hit = self._trees.get(key)
        if hit is None:
            idx = np.flatnonzero(self.vm.visible[:, view])
            if len(idx) < 3:
                idx = np.arange(len(self.model))
            if n is not None and len(idx) > n:
                idx = idx[np.linspace(0, len(idx) - 1, n).astype(int)]
            hit = (idx, cKDTree(self.model.positions[idx]))
            self._trees[key] = hit
        return hit

    def _expected(self, idx: np.ndarray, rot: np.ndarray, tr: np.ndarray) -> np.ndarray:
        """(k,) bool: of the visible descriptors idx, those stereo can triangulate (their
        image direction is at least `min_row_angle_deg` from the epipolar rows)."""
        rrot, centre = self.stereo.rect_to_world
        p = (self.model.positions[idx] @ rot.T + tr - centre) @ rrot
        t = self.model.tangents[idx] @ rot.T @ rrot
        z = np.maximum(p[:, 2:3], 1e-6)
        du = t[:, :2] / z - p[:, :2] * t[:, 2:3] / z**2
        n = np.linalg.norm(du, axis=1)
        sin_row = np.abs(du[:, 1]) / np.maximum(n, 1e-12)
        return (n > 1e-9) & (sin_row > np.sin(np.radians(self.params.min_row_angle_deg)))

    def visible_descriptors(self, object_to_world: se3.Pose) -> Descriptors:
        """The model descriptors (object frame) seen from the rig at that pose."""
        rot = se3.quat_to_matrix(object_to_world.quaternion)
        idx, _t = self._visible(self._view(rot, np.asarray(object_to_world.position, float)))
        return self.model.select(idx)

    # -- scene -------------------------------------------------------------------------------

    def _scene(self, scene: Descriptors) -> Descriptors:
        p = self.params
        x0, x1, y0, y1 = p.workspace
        pos = scene.positions
        keep = (
            (pos[:, 2] > p.floor_band)
            & (pos[:, 0] >= x0)
            & (pos[:, 0] <= x1)
            & (pos[:, 1] >= y0)
            & (pos[:, 1] <= y1)
        )
        return scene.select(keep)

    def _cluster(self, scene: Descriptors) -> Descriptors:
        """The densest cluster of descriptors within the object's radius."""
        pos = scene.positions
        tree = cKDTree(pos[:, :2])
        counts = tree.query_ball_point(pos[:, :2], self.radius, return_length=True)
        centre = pos[np.argmax(counts), :2]
        near = np.linalg.norm(pos[:, :2] - centre, axis=1) < 1.2 * self.radius
        return scene.select(near)

    # -- matching and scores -----------------------------------------------------------------

    def _match(self, rot, tr, scene: Descriptors, gate: float):
        """Scene descriptors matched to the visible model at pose (rot, tr): scene mask (n,),
        model indices (n,) and distances (n,)."""
        idx, tree = self._visible(self._view(rot, tr))
        local = (scene.positions - tr) @ rot
        dist, j = tree.query(local, distance_upper_bound=gate)
        ok = np.isfinite(dist)
        mi = idx[np.minimum(j, len(idx) - 1)]
        tl = scene.tangents @ rot
        cos = np.abs(np.sum(tl * self.model.tangents[mi], axis=1))
        return ok & (cos > self._cos_gate), mi, dist

    def _score3d(self, rot, tr, scene: Descriptors, scene_tree: cKDTree):
        """(inlier mask, fraction of scene explained, fraction of expected model found)."""
        p = self.params
        inl, _mi, _d = self._match(rot, tr, scene, p.inlier_distance * 1.25)
        idx, _tree = self._visible(self._view(rot, tr))
        exp = idx[self._expected(idx, rot, tr)]
        if len(exp) == 0:
            return inl, float(inl.mean()), 0.0
        mw = self.model.positions[exp] @ rot.T + tr
        d, _ = scene_tree.query(mw, distance_upper_bound=p.inlier_distance * 1.25)
        return inl, float(inl.mean()), float(np.mean(np.isfinite(d)))

    def _soft_edges(self, rot, tr, images: _Images | None) -> float:
        """Mean over the visible model descriptors and both images of exp(-d^2 / 2 s^2), d the
        distance (px) of the projection to the nearest 2-D edge, s = `coarse_sigma_px`."""
        if images is None:
            return 1.0
        idx, _t = self._visible(self._view(rot, tr))
        mw = self.model.positions[idx] @ rot.T + tr
        d = images.distances(mw)
        fwd = float(np.mean(np.exp(-0.5 * (d / self.params.coarse_sigma_px) ** 2)))
        return fwd * images.explained(mw, self.params.coarse_sigma_px)

    def _coarse(
        self, scene: Descriptors, images: _Images | None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        p = self.params
        yaws = np.arange(p.yaw_steps) * (2 * np.pi / p.yaw_steps)
        scene_tree = cKDTree(scene.positions)
        sub = scene
        if len(scene) > p.vote_scene:
            sub = scene.select(np.linspace(0, len(scene) - 1, p.vote_scene).astype(int))
        self._sparse = True
        try:
            if p.batched:
                scores, rots, trs = self._hypotheses_batched(sub, images, yaws, scene_tree)
                hyps = list(zip(scores, rots, trs, strict=True))
            else:
                hyps = self._hypotheses(scene, sub, images, yaws, scene_tree)
        finally:
            self._sparse = False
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

    def _nearest_visible(self, local: np.ndarray, views: np.ndarray, gate: float):
        """Nearest model descriptor visible in view views[i] to each object-frame point
        local[i] (M, 3), within `gate`: distances (M,) (inf: none) and model indices (M,).

        One query of the stacked tree of all views' dense visible models: the answer of each
        view's own tree (distances up to rounding, ~1e-13 m)."""
        d, j = self._stack_tree.query(local + _shift(views), distance_upper_bound=gate)
        found = np.isfinite(d)
        mi = np.where(found, self._stack_index[np.minimum(j, len(self._stack_index) - 1)], 0)
        return d, mi

    def _match_batch(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors, gate: float):
        """`_match` of H poses at once (rot (H, 3, 3), tr (H, 3)) against the dense visible
        model of each: scene mask (H, S) and model indices (H, S)."""
        h = len(rot)
        d = np.einsum("hji,hj->hi", rot, self.rig - tr)
        views = self.vm.nearest_view(d / np.linalg.norm(d, axis=1, keepdims=True))
        local = np.matmul(scene.positions[None] - tr[:, None], rot)  # (H, S, 3)
        tl = np.matmul(scene.tangents[None], rot)
        ns = len(scene)
        dist, mi = self._nearest_visible(local.reshape(-1, 3), np.repeat(views, ns), gate)
        mi = mi.reshape(h, ns)
        cos = np.abs(np.sum(tl * self.model.tangents[mi], axis=-1))
        return np.isfinite(dist).reshape(h, ns) & (cos > self._cos_gate), mi

    def _hypotheses_batched(self, sub: Descriptors, images, yaws, scene_tree):
        """All resting poses x yaws at once: translation vote, then the score
        fs x fm x (2-D soft edge agreement), with fs measured on the vote's scene subset.
        Returns scores (H,), rotations (H, 3, 3) and translations (H, 3)."""
        p = self.params
        rots, zs = [], []
        for sp, _prob in self.vm.stable:
            rots.append(_rot_z(yaws) @ se3.quat_to_matrix(sp.quaternion))
            zs.append(np.full(len(yaws), sp.position[2]))
        rot = np.concatenate(rots)
        z = np.concatenate(zs)
        h = len(rot)
        s = sub.positions
        c0 = np.c_[np.broadcast_to(s[:, :2].mean(0), (h, 2)), z]
        d = np.einsum("hji,hj->hi", rot, self.rig - c0)
        views = self.vm.nearest_view(d / np.linalg.norm(d, axis=1, keepdims=True))
        idx = self._coarse_pad[views]  # (H, N): each one's coarse subset, weights w
        w = self._coarse_w[views]
        m = _turn(rot, self.model.positions[idx])  # (H, N, 3)
        mt = _turn(rot, self.model.tangents[idx])
        # Translation votes: scene descriptor - model descriptor, same height and tangent
        # (only the pairs that pass both tests are formed).
        mz = np.where(w > 0, m[..., 2] + z[:, None], np.inf)  # (H, N)
        dz = s[None, :, None, 2] - mz[:, None, :]  # (H, S, N)
        pair = np.abs(dz, out=dz) < p.vote_height
        cos = np.matmul(sub.tangents[None], mt.transpose(0, 2, 1))  # (H, S, N)
        pair &= np.abs(cos, out=cos) > self._cos_gate
        n_m = m.shape[1]
        hs, ni = np.divmod(np.flatnonzero(pair), n_m)  # np.nonzero's order, ~4x faster in 3-D
        hh, si = np.divmod(hs, len(s))
        dxy = np.take(s[:, :2], si, axis=0) - np.take(m[..., :2].reshape(-1, 2), hh * n_m + ni, 0)
        lo = s[:, :2].min(0) - self.radius - 0.02
        nb = np.ceil((s[:, :2].max(0) + self.radius + 0.02 - lo) / p.vote_bin).astype(int)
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
        xy = np.where(cnt[:, None] > 0, tot / np.maximum(cnt, 1)[:, None], centre)
        # Translation ICP (x, y) and fs against the dense visible model of each hypothesis.
        # After the first step only the `coarse_icp_keep` with most matches go on (fs 0).
        self._sparse = False
        tr = np.c_[xy, z]
        on = np.arange(h)
        for step, g in enumerate(p.coarse_gates):
            sel, mi = self._match_batch(rot[on], tr[on], sub, g)
            m_w = _turn(rot[on], self.model.positions[mi]) + tr[on, None]
            n_sel = sel.sum(1)
            shift = np.einsum("hs,hsk->hk", sel, s[None, :, :2] - m_w[..., :2])
            move = n_sel >= 3
            tr[on[move], :2] += shift[move] / n_sel[move, None]
            if step == 0 and len(on) > p.coarse_icp_keep:
                on = on[np.sort(np.argsort(-n_sel, kind="stable")[: p.coarse_icp_keep])]
        fs = np.zeros(h)
        fs[on] = self._match_batch(rot[on], tr[on], sub, p.inlier_distance * 1.25)[0].mean(1)
        self._sparse = True
        # Only the `coarse_candidates` best by fs go on to the 2-D scores (the others score 0).
        cand = np.argsort(-fs, kind="stable")[: p.coarse_candidates]
        rot_all, tr_all = rot.copy(), tr.copy()
        rot, tr, m, mt, w, fs = rot[cand], tr[cand], m[cand], mt[cand], w[cand], fs[cand]
        h = len(cand)
        gate = p.inlier_distance * 1.25
        mw = m + tr[:, None]
        if images is not None and p.coarse_yaw_offsets_deg:
            # Fine yaw by the 2-D edges: turn each hypothesis about its model centroid.
            c = np.einsum("hn,hnk->hk", w, mw) / np.maximum(w.sum(1), 1)[:, None]
            offs = np.radians(np.asarray(p.coarse_yaw_offsets_deg, float))
            rz = _rot_z(offs)  # (O, 3, 3)
            moved = (
                np.matmul((mw - c[:, None])[None], rz.transpose(0, 2, 1)[:, None])
                + c[None, :, None]
            )
            dd = images.distances(moved.reshape(-1, 3)).reshape(len(offs), h, -1, 2)
            g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2).mean(axis=3)
            best = np.argmax((g * w[None]).sum(2), axis=0)  # (H,)
            rzb = rz[best]
            rot = rzb @ rot
            tr = np.einsum("hij,hj->hi", rzb, tr - c) + c
            mw = moved[best, np.arange(h)]
            mt = _turn(rzb, mt)
        # fm: expected model descriptors (not along the rows) with a scene descriptor near.
        exp = self._expected_batch(mw, mt) & (w > 0)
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
        score_all = np.zeros(len(rot_all))
        score_all[cand], rot_all[cand], tr_all[cand] = score, rot, tr
        return score_all, rot_all, tr_all

    def _expected_batch(self, mw: np.ndarray, mt: np.ndarray) -> np.ndarray:
        """(H, N) bool: world points mw (H, N, 3) with tangents mt whose image direction is at
        least `min_row_angle_deg` from the epipolar rows."""
        rrot, centre = self.stereo.rect_to_world
        q = (mw - centre) @ rrot
        t = mt @ rrot
        zz = np.maximum(q[..., 2:3], 1e-6)
        du = t[..., :2] / zz - q[..., :2] * t[..., 2:3] / zz**2
        n = np.linalg.norm(du, axis=-1)
        sin_row = np.abs(du[..., 1]) / np.maximum(n, 1e-12)
        return (n > 1e-9) & (sin_row > np.sin(np.radians(self.params.min_row_angle_deg)))

    def _hypotheses(self, scene, sub, images, yaws, scene_tree) -> list:
        """(score, rot, tr) of every resting pose x yaw, placed by the translation vote."""
        p = self.params
        hyps = []
        for sp, _prob in self.vm.stable:
            r0 = se3.quat_to_matrix(sp.quaternion)
            for rz in _rot_z(yaws):
                rot = rz @ r0
                tr = self._vote_translation(rot, sp.position[2], sub)
                if p.coarse_icp:
                    rot, tr = self._planar_icp(rot, tr, scene)
                _inl, fs, fm = self._score3d(rot, tr, scene, scene_tree)
                hyps.append((fs * fm * self._soft_edges(rot, tr, images), rot, tr))
        return hyps

    def _vote_translation(self, rot: np.ndarray, z: float, scene: Descriptors) -> np.ndarray:
        """Translation (3,) with height z that makes most scene descriptors coincide with a
        visible model descriptor of similar height and tangent at orientation rot: a Hough
        vote over x, y (bins of `vote_bin` m, 3 x 3 smoothing), refined by the mean of the
        votes near the peak."""
        p = self.params
        idx, _t = self._visible(self._view(rot, np.r_[scene.positions[:, :2].mean(0), z]))
        if len(idx) > p.vote_model:
            idx = idx[np.linspace(0, len(idx) - 1, p.vote_model).astype(int)]
        m = self.model.positions[idx] @ rot.T
        mt = self.model.tangents[idx] @ rot.T
        s = scene.positions
        ok = np.abs(s[:, None, 2] - (m[None, :, 2] + z)) < p.vote_height
        ok &= np.abs(scene.tangents @ mt.T) > self._cos_gate
        v = (s[:, None, :2] - m[None, :, :2])[ok]  # (k, 2) candidate x, y
        tr = np.array([*s[:, :2].mean(0), z])
        if len(v) == 0:
            return tr
        lo = v.min(axis=0)
        ij = np.floor((v - lo) / p.vote_bin).astype(int)
        shape = ij.max(axis=0) + 1
        hist = np.bincount(ij[:, 0] * shape[1] + ij[:, 1], minlength=shape[0] * shape[1])
        hist = cv2.blur(hist.reshape(shape).astype(np.float32), (3, 3))
        peak = np.array(np.unravel_index(np.argmax(hist), hist.shape))
        c = lo + (peak + 0.5) * p.vote_bin
        close = np.linalg.norm(v - c, axis=1) < 1.5 * p.vote_bin
        tr[:2] = v[close].mean(axis=0) if close.any() else c
        return tr

    def _planar_icp(self, rot, tr, scene: Descriptors):
        """Yaw and x, y (z and tilt fixed) by weighted 2-D Procrustes on matched pairs."""
        s = scene.positions
        for gate in self.params.coarse_gates:
            ok, mi, _d = self._match(rot, tr, scene, gate)
            if ok.sum() < 3:
                continue
            m = self.model.positions[mi[ok]] @ rot.T + tr
            a = m[:, :2] - m[:, :2].mean(axis=0)
            b = s[ok, :2] - s[ok, :2].mean(axis=0)
            num = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
            den = np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
            rz = _rot_z(np.arctan2(num, den))
            cm = m.mean(axis=0)
            cs = s[ok].mean(axis=0)
            rot = rz @ rot
            new = rz @ (tr - cm) + cm
            new[:2] += cs[:2] - cm[:2]
            tr = np.array([new[0], new[1], tr[2]])
        return rot, tr

    # -- refinement --------------------------------------------------------------------------

    def _normal_3d(self, rot, tr, scene: Descriptors, gate: float, c: np.ndarray):
        """Normal equations (6, 6), (6,) of the point-to-line residuals / sigma_3d, in the
        increment (w, v): m -> exp(w) (m - c) + c + v."""
        ok, mi, _d = self._match(rot, tr, scene, gate)
        if ok.sum() < 6:
            return None
        m = self.model.positions[mi[ok]] @ rot.T + tr
        u = self.model.tangents[mi[ok]] @ rot.T
        e = scene.positions[ok] - m
        r = e - np.sum(e * u, axis=1, keepdims=True) * u  # residual P (s - m), P = I - u u^T
        # d(m)/d(w, v) = [-skew(m - c), I]; residual = P (s - m) so d r = -P d m.
        b6 = np.concatenate([_skew(m - c), -np.broadcast_to(np.eye(3), (len(m), 3, 3))], 2)
        jac = b6 - u[:, :, None] * np.einsum("ki,kij->kj", u, b6)[:, None, :]  # P B (k, 3, 6)
        rn = np.linalg.norm(r, axis=1)
        hub = self.params.sigma_3d
        wts = np.where(rn < hub, 1.0, hub / np.maximum(rn, 1e-12)) / self.params.sigma_3d**2
        jw = jac * wts[:, None, None]
        a = jw.reshape(-1, 6).T @ jac.reshape(-1, 6)
        b = jw.reshape(-1, 6).T @ r.reshape(-1)
        return a, b

    def _normal_2d(self, rot, tr, images: _Images, cap: float, c: np.ndarray):
        """Normal equations of the 2-D chamfer residuals (distance-transform values of the
        projected visible model, capped at `cap` px) in both images, same increment; over an
        even subset of at most `fine_points` of the visible model descriptors."""
        idx, _t = self._visible(self._view(rot, tr), self.params.fine_points)
        m = self.model.positions[idx] @ rot.T + tr
        xr = images.rect(m)
        fx, fy = images.K[0, 0], images.K[1, 1]
        a = np.zeros((6, 6))
        b = np.zeros(6)
        n = 0
        for cam in (0, 1):
            uv = images.pixels(xr, cam)
            rg = images.sample(cam, uv)  # (n, 3): dt, d/du, d/dv
            ok = rg[:, 0] < cap
            r, gu, gv = rg[ok, 0], rg[ok, 1], rg[ok, 2]
            x = xr[ok, 0] - (images.baseline if cam == 1 else 0.0)
            y, z = xr[ok, 1], np.maximum(xr[ok, 2], 1e-6)
            # dr/dX_r = g^T d(pixel)/d(X_r); in the world q = rot dr/dX_r^T (X_r = rot^T m).
            gr = np.stack([gu * fx / z, gv * fy / z, -(gu * fx * x + gv * fy * y) / z**2], 1)
            q = gr @ images.rot.T
            # d m = -skew(m - c) w + v  =>  dr = q . ((m - c) x w)... = ((m - c) x q) . w + q . v
            jac = np.concatenate([np.cross(m[ok] - c, q), q], 1)  # (k, 6)
            wgt = 1.0 / self.params.sigma_2d_px**2
            a += wgt * jac.T @ jac
            b += wgt * jac.T @ r
            n += int(ok.sum())
        return a, b, n

    def _yaw_turns(self, centroid: np.ndarray, origin: np.ndarray):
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

    def _yaw_search(self, rot, tr, images: _Images | None):
        """Turn about the vertical through the visible model's centroid (and, with
        `yaw_search_about_origin`, through the object frame's origin) to the best 2-D edge
        score over +-`yaw_search_deg` (steps of `yaw_search_step_deg`): soft edge agreement x
        edges explained, the latter (costly) for the `yaw_search_explained` best turns by the
        former only; the former over an even subset of at most `yaw_search_points` of the
        visible model (all of it when None), the latter over all of it."""
        p = self.params
        if images is None:
            return rot, tr
        idx, _t = self._visible(self._view(rot, tr))
        c = self.model.positions[idx].mean(axis=0) @ rot.T + tr
        steps, pivots = self._yaw_turns(c[None], tr[None])
        rz = _rot_z(steps)
        rots = rz @ rot
        trs = np.einsum("kij,kj->ki", rz, tr - pivots[0]) + pivots[0]
        # Each candidate scores its own visible subset (the view can change as it turns).
        d = np.einsum("kji,kj->ki", rots, self.rig - trs)
        views = self.vm.nearest_view(d / np.linalg.norm(d, axis=1, keepdims=True))

        def padded(at_most):
            sets = [self._visible(int(v), at_most)[0] for v in views]
            pad = np.zeros((len(steps), max(len(i) for i in sets)), int)
            valid = np.zeros(pad.shape, bool)
            for k, i in enumerate(sets):
                pad[k, : len(i)], valid[k, : len(i)] = i, True
            return _turn(rots, self.model.positions[pad]) + trs[:, None], valid

        mw, valid = padded(p.yaw_search_points)
        dd = images.distances(mw.reshape(-1, 3)).reshape(*valid.shape, 2)
        g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2)
        fwd = (g * valid[..., None]).sum(axis=(1, 2)) / (2 * valid.sum(1))
        top = np.argsort(-fwd, kind="stable")[: p.yaw_search_explained]
        mw, valid = padded(None)
        score = np.zeros(len(steps))
        score[top] = fwd[top] * images.explained_batch(mw[top], valid[top], p.coarse_sigma_px)
        k = int(np.argmax(score))
        return rots[k], trs[k]

    def _refine(self, rot, tr, scene: Descriptors, images: _Images | None):
        p = self.params
        rot, tr = self._yaw_search(rot, tr, images)
        if images is None:
            steps = [(g, None) for g in p.fine_gates]
        else:
            gates = list(p.fine_gates) + [p.fine_gates[-1]] * len(p.joint_caps_px)
            steps = list(zip(gates, p.joint_caps_px, strict=False))
        for gate, cap in steps:
            idx, _t = self._visible(self._view(rot, tr))
            c = self.model.positions[idx].mean(axis=0) @ rot.T + tr
            a = 1e-6 * np.diag([1.0, 1.0, 1.0, 1e2, 1e2, 1e2]) * 1e4
            b = np.zeros(6)
            ne = self._normal_3d(rot, tr, scene, gate, c)
            if ne is not None:
                a = a + ne[0]
                b = b + ne[1]
            if cap is not None:
                a2, b2, _n = self._normal_2d(rot, tr, images, cap, c)
                a, b = a + a2, b + b2
            if ne is None and cap is None:
                break
            delta = -np.linalg.solve(a, b)
            dr = _exp_so3(delta[:3])
            rot = dr @ rot
            tr = dr @ (tr - c) + c + delta[3:]
        return rot, tr

    # -- batched refinement (the same steps for all kept hypotheses at once) ----------------

    def _views(self, rot: np.ndarray, tr: np.ndarray) -> np.ndarray:
        """Acquisition view (H,) nearest to the rig's direction, for H poses (H, 3, 3), (H, 3)."""
        d = np.einsum("hji,hj->hi", rot, self.rig - tr)
        return self.vm.nearest_view(d / np.linalg.norm(d, axis=1, keepdims=True))

    def _visible_padded(self, views: np.ndarray):
        """Dense visible model of each view in views (H,): indices (H, N) padded with 0,
        validity (H, N) and each set's centroid (H, 3) in the object frame."""
        n = int(self._dense_count[views].max())
        return self._dense_pad[views, :n], self._dense_valid[views, :n], self._dense_centroid[views]

    def _yaw_search_batch(self, rot: np.ndarray, tr: np.ndarray, images: _Images | None):
        """`_yaw_search` of H poses at once (rot (H, 3, 3), tr (H, 3))."""
        p = self.params
        if images is None:
            return rot, tr
        h = len(rot)
        _idx, _valid, cen = self._visible_padded(self._views(rot, tr))
        c = np.einsum("hij,hj->hi", rot, cen) + tr
        steps, pivots = self._yaw_turns(c, tr)
        k = len(steps)
        rz = _rot_z(steps)
        rots = np.matmul(rz[None], rot[:, None]).reshape(h * k, 3, 3)
        trs = (np.einsum("kij,hkj->hki", rz, tr[:, None] - pivots) + pivots).reshape(h * k, 3)
        views = self._views(rots, trs)
        pad, valid, _cen = self._visible_padded(views)
        fp, fv = pad, valid
        if p.yaw_search_points is not None:
            sp, sv = self._subset_padded(p.yaw_search_points)
            fp, fv = sp[views], sv[views]
        mf = _turn(rots, self.model.positions[fp]) + trs[:, None]
        dd = images.distances(mf.reshape(-1, 3)).reshape(h * k, -1, 2)
        g = np.exp(-0.5 * (dd / p.coarse_sigma_px) ** 2)
        fwd = ((g * fv[..., None]).sum(axis=(1, 2)) / (2 * fv.sum(1))).reshape(h, k)
        # The image edges explained only for each one's likeliest turns (the others score 0).
        top = np.argsort(-fwd, axis=1, kind="stable")[:, : p.yaw_search_explained]
        top = (np.arange(h)[:, None] * k + top).reshape(-1)
        mw = _turn(rots[top], self.model.positions[pad[top]]) + trs[top, None]
        score = np.zeros(h * k)
        score[top] = fwd.reshape(-1)[top] * images.explained_batch(
            mw, valid[top], p.coarse_sigma_px
        )
        best = np.arange(h) * k + np.argmax(score.reshape(h, k), axis=1)
        return rots[best], trs[best]

    def _normal_3d_batch(self, rot, tr, scene: Descriptors, gate: float, c: np.ndarray):
        """`_normal_3d` of H poses: normal equations (H, 6, 6), (H, 6); zero for a pose with
        fewer than 6 matches, which `has` (H,) marks False."""
        sel, mi = self._match_batch(rot, tr, scene, gate)
        has = sel.sum(1) >= 6
        m = _turn(rot, self.model.positions[mi]) + tr[:, None]
        u = _turn(rot, self.model.tangents[mi])
        e = scene.positions[None] - m
        r = e - np.sum(e * u, axis=-1, keepdims=True) * u
        # P B with B = [skew(m - c), -I], P = I - u u^T: u^T skew(d) = (u x d)^T.
        d = m - c[:, None]
        jac = np.empty((*m.shape[:2], 3, 6))
        ud = np.empty(d.shape)
        _cross_into(u, d, ud)
        jac[..., :3] = _skew(d) - u[..., :, None] * ud[..., None, :]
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

    def _normal_2d_batch(self, rot, tr, images: _Images, cap: float, c: np.ndarray, vis):
        """`_normal_2d` of H poses, whose dense visible models are vis = (indices (H, N),
        validity (H, N)): normal equations (H, 6, 6), (H, 6)."""
        pad, valid = vis
        h, n = pad.shape
        m = (_turn(rot, self.model.positions[pad]) + tr[:, None]).reshape(-1, 3)
        xr = images.rect(m)
        dm = m - np.repeat(c, n, axis=0)
        fx, fy = images.K[0, 0], images.K[1, 1]
        wgt = 1.0 / self.params.sigma_2d_px**2
        a = np.zeros((h, 6, 6))
        b = np.zeros((h, 6))
        for cam in (0, 1):
            uv = images.pixels(xr, cam)
            rg = images.sample(cam, uv)  # (H N, 3): dt, d/du, d/dv
            ok = (rg[:, 0] < cap) & valid.reshape(-1)
            r, gu, gv = rg[:, 0] * ok, rg[:, 1] * ok, rg[:, 2] * ok
            x = xr[:, 0] - (images.baseline if cam == 1 else 0.0)
            y, z = xr[:, 1], np.maximum(xr[:, 2], 1e-6)
            gr = np.stack([gu * fx / z, gv * fy / z, -(gu * fx * x + gv * fy * y) / z**2], 1)
            q = gr @ images.rot.T
            jac = np.empty((h * n, 6))
            _cross_into(dm, q, jac[:, :3])
            jac[:, 3:] = q
            jac = jac.reshape(h, n, 6)
            jt = jac.transpose(0, 2, 1)
            a += wgt * np.matmul(jt, jac)
            b += wgt * np.matmul(jt, r.reshape(h, n, 1))[..., 0]
        return a, b

    def _refine_batch(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors, images):
        """`_refine` of H hypotheses at once (rot (H, 3, 3), tr (H, 3)): the same yaw search
        and Gauss-Newton steps, each one batched call for all of them."""
        p = self.params
        rot, tr = self._yaw_search_batch(rot, tr, images)
        rot, tr = rot.copy(), tr.copy()
        if images is None:
            steps = [(g, None) for g in p.fine_gates]
        else:
            gates = list(p.fine_gates) + [p.fine_gates[-1]] * len(p.joint_caps_px)
            steps = list(zip(gates, p.joint_caps_px, strict=False))
        active = np.ones(len(rot), bool)
        for gate, cap in steps:
            views = self._views(rot, tr)
            _pad, _valid, cen = self._visible_padded(views)
            c = np.einsum("hij,hj->hi", rot, cen) + tr
            a = np.broadcast_to(
                1e-6 * np.diag([1.0, 1.0, 1.0, 1e2, 1e2, 1e2]) * 1e4, (len(rot), 6, 6)
            )
            a3, b3, has = self._normal_3d_batch(rot, tr, scene, gate, c)
            a, b = a + a3, b3
            if cap is not None:
                fine_pad, fine_valid = self._subset_padded(p.fine_points)
                fine = (fine_pad[views], fine_valid[views])
                a2, b2 = self._normal_2d_batch(rot, tr, images, cap, c, fine)
                a, b = a + a2, b + b2
            else:
                active &= has  # nothing to fit: that hypothesis stops (as `_refine` does)
            if not active.any():
                break
            delta = -np.linalg.solve(a, b[..., None])[..., 0]
            k = np.flatnonzero(active)
            dr = _exp_so3_batch(delta[k, :3])
            rot[k] = np.matmul(dr, rot[k])
            tr[k] = np.einsum("hij,hj->hi", dr, tr[k] - c[k]) + c[k] + delta[k, 3:]
        return rot, tr

    def _final_scores(self, rot, tr, scene: Descriptors, scene_tree: cKDTree, images):
        """Per refined pose (rot (H, 3, 3), tr (H, 3)): inlier counts (H,), fs, fm, fe and the
        score fs fm fe fx, as the single-pose `_score3d` and 2-D edge tests give them."""
        p = self.params
        gate = p.inlier_distance * 1.25
        sel, _mi = self._match_batch(rot, tr, scene, gate)
        fs = sel.mean(axis=1)
        pad, valid, _cen = self._visible_padded(self._views(rot, tr))
        mw = _turn(rot, self.model.positions[pad]) + tr[:, None]
        mt = _turn(rot, self.model.tangents[pad])
        exp = self._expected_batch(mw, mt) & valid
        dist, _ = scene_tree.query(mw[exp], distance_upper_bound=gate)
        found = np.zeros(exp.shape, bool)
        found[exp] = np.isfinite(dist)
        fm = found.sum(1) / np.maximum(exp.sum(1), 1)
        fe = fx = np.ones(len(rot))
        if images is not None:
            dd = images.distances(mw.reshape(-1, 3)).reshape(*valid.shape, 2)
            on = np.all(dd <= p.edge_tolerance_px, axis=2) & valid
            fe = on.sum(1) / valid.sum(1)
            fx = images.explained_batch(mw, valid, p.edge_tolerance_px)
        return sel.sum(1), fs, fm, fe, fs * fm * fe * fx

    # -- the estimate ------------------------------------------------------------------------

    def _prepare(self, scene: Descriptors, edges: StereoEdges | None, rng: np.random.Generator):
        """The scene descriptors near the object (at most `max_scene`, drawn with rng) and the
        2-D edge images with the object's region; None when too few descriptors remain."""
        p = self.params
        sc = self._scene(scene)
        if len(sc) < p.min_scene:
            return None
        near = self._cluster(sc)
        if len(near) < p.min_scene:
            return None
        if len(near) > p.max_scene:
            near = near.select(np.sort(rng.choice(len(near), p.max_scene, replace=False)))
        images = None
        if edges is not None:
            images = _Images(self.stereo, edges, near.positions, p.region_px)
        return near, images

    def estimate(
        self,
        scene: Descriptors,
        edges: StereoEdges | None = None,
        rng: np.random.Generator | None = None,
        prior: PoseEstimate | None = None,
    ) -> PoseEstimate:
        """object_to_world from the scene descriptors (world frame) of one stereo view and,
        when given, the 2-D edges of its rectified pair.

        `prior`: a good earlier estimate of this object (the robot's own, from an earlier
        view of the same scene) that may still hold up to a small push. Its pose is refined
        first, by the same steps as every hypothesis. When the result passes every test of a
        good fit, scores at least `track_min_score_ratio` of the prior's score (a push that
        the refinement followed fits as well as before; one it did not follow fits worse),
        and lies within `track_max_shift` and `track_max_turn_deg` of the prior, that is the
        estimate (`tracked` True) and the hypothesis search is skipped. Otherwise the search
        runs as without a prior."""
        p = self.params
        prepared = self._prepare(scene, edges, rng or np.random.default_rng(0))
        if prepared is None:
            return PoseEstimate(False, None, 0, 0.0, 0.0, 0.0, np.inf, 0.0, "object not visible")
        near, images = prepared
        near_tree = cKDTree(near.positions)
        if prior is not None and prior.ok:
            r0 = se3.quat_to_matrix(np.asarray(prior.pose.quaternion, dtype=float))
            est = self._refined_best([(r0, np.asarray(prior.pose.position, dtype=float))],
                                     near, near_tree, images)  # fmt: skip
            moved = est.pose is not None and (
                np.linalg.norm(est.pose.position - prior.pose.position) > p.track_max_shift
                or se3.quat_angle(est.pose.quaternion, prior.pose.quaternion)
                > np.radians(p.track_max_turn_deg)
            )
            if est.ok and not moved and est.score >= p.track_min_score_ratio * prior.score:
                return replace(est, tracked=True)
        return self._refined_best(self._coarse(near, images), near, near_tree, images)

    def _refined_best(self, hyps, near: Descriptors, near_tree: cKDTree, images) -> PoseEstimate:
        """Refine hypotheses [(rotation (3, 3), translation (3,)), ...] and judge the best
        scoring one (batched, or one at a time as the reference)."""
        p = self.params
        if p.batched:
            rots, trs = self._refine_batch(
                np.stack([r for r, _ in hyps]), np.stack([t for _, t in hyps]), near, images
            )
            return self._best_of(rots, trs, near, near_tree, images)
        best = None
        for rot, tr in hyps:
            rot, tr = self._refine(rot, tr, near, images)
            inl, fs, fm = self._score3d(rot, tr, near, near_tree)
            fe = fx = 1.0
            if images is not None:
                idx, _t = self._visible(self._view(rot, tr))
                mw = self.model.positions[idx] @ rot.T + tr
                dist = images.distances(mw)
                fe = float(np.mean(np.all(dist <= p.edge_tolerance_px, axis=1)))
                fx = images.explained(mw, p.edge_tolerance_px)
            score = fs * fm * fe * fx
            if best is None or score > best[0]:
                best = (score, rot, tr, int(inl.sum()), fs, fm, fe)
        score, rot, tr, ninl, fs, fm, fe = best
        return self._judge(rot, tr, near, ninl, fs, fm, fe, score)

    def _best_of(self, rots, trs, near: Descriptors, near_tree: cKDTree, images) -> PoseEstimate:
        """The best scoring of refined poses (rots (H, 3, 3), trs (H, 3)), judged."""
        ninls, fss, fms, fes, scores = self._final_scores(rots, trs, near, near_tree, images)
        k = int(np.argmax(scores))
        return self._judge(rots[k], trs[k], near, int(ninls[k]), fss[k], fms[k], fes[k],
                           scores[k])  # fmt: skip

    def _judge(self, rot, tr, near: Descriptors, ninl: int, fs, fm, fe, score) -> PoseEstimate:
        """The PoseEstimate of a refined pose and its scores: the failure tests, the rms."""
        p = self.params
        ok, mi, _d = self._match(rot, tr, near, p.inlier_distance)
        m = self.model.positions[mi[ok]] @ rot.T + tr
        u = self.model.tangents[mi[ok]] @ rot.T
        r = near.positions[ok] - m
        r = r - np.sum(r * u, axis=1, keepdims=True) * u
        rms = float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if ok.any() else np.inf
        pose = se3.Pose(tr.copy(), se3.matrix_to_quat(rot))
        reason = ""
        if ninl < p.min_inliers:
            reason = f"poor fit: {ninl} inliers < {p.min_inliers}"
        elif fs < p.min_inlier_fraction:
            reason = f"poor fit: inlier fraction {fs:.2f} < {p.min_inlier_fraction}"
        elif fm < p.min_coverage:
            reason = f"poor fit: coverage {fm:.2f} < {p.min_coverage}"
        elif fe < p.min_edge_fraction:
            reason = f"poor fit: edge fraction {fe:.2f} < {p.min_edge_fraction}"
        elif rms > p.max_rms:
            reason = f"poor fit: rms {rms * 1e3:.1f} mm > {p.max_rms * 1e3:.1f} mm"
        return PoseEstimate(not reason, pose, ninl, fs, fm, fe, rms, float(score), reason)


def pose_error(
    estimate: se3.Pose, truth: se3.Pose, symmetries: tuple[np.ndarray, ...] = ()
) -> tuple[float, float]:
    """Position error (m) and rotation error (rad) of object_to_world, up to symmetries.

    A symmetry q maps the object onto itself, so truth ∘ q is an equally correct pose; the
    smallest rotation error over them is taken, and the position error is that of the
    object-frame origin (symmetries here fix the origin).
    """
    syms = list(symmetries) or [np.array([1.0, 0.0, 0.0, 0.0])]
    angles = [se3.quat_angle(estimate.quaternion, se3.quat_mul(truth.quaternion, q)) for q in syms]
    pos = float(np.linalg.norm(np.asarray(estimate.position) - np.asarray(truth.position)))
    return pos, float(min(angles))
