"""The object's view-aware model as seen from a pose: which model descriptors the rig sees,
matching scene descriptors to them, and which of them stereo can triangulate.

A pose (rotation rot (3, 3), translation tr (3,): object_to_world) sees the model descriptors
of the acquisition view nearest to the rig's direction in the object frame
(model.ViewModel.nearest_view); a view that sees fewer than 3 of them uses the whole model.
Batched functions take H poses at once: rot (H, 3, 3), tr (H, 3).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.vision.camera import StereoCalibration
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.model import ViewModel
from graspexp.vision.pose_params import PoseParams

__all__ = ["VisibleModel"]

_VIEW_SPACING = 10.0  # m along x between the views' copies of the model in the stacked tree


def _shift(views: np.ndarray) -> np.ndarray:
    """Offsets (n, 3) of the views' copies in the stacked tree: view v at (v x spacing, 0, 0)."""
    out = np.zeros((len(views), 3))
    out[:, 0] = np.asarray(views, float) * _VIEW_SPACING
    return out


class VisibleModel:
    """The model descriptors of vm (model.ViewModel, object frame) seen from poses.

    stereo: the rig's calibration (the viewing direction, the epipolar rows); vertical: the
    calibration of the rig's second (left-top, quarter turned) pair, whose rows `expected`
    also counts (None: the pair alone, vision/rig.py); params: the tangent gate of a match
    (`max_tangent_deg`) and the row angle of `expected`.
    Attributes: model (the descriptors), rig (3,) the rig's centre (world), radius (m) the
    largest distance of a model descriptor from the object frame's origin, seen (M, V) bool:
    the descriptors each view sees, dense: the same, the whole model for a view that sees
    fewer than 3.
    """

    def __init__(
        self,
        vm: ViewModel,
        stereo: StereoCalibration,
        params: PoseParams,
        vertical: StereoCalibration | None = None,
    ) -> None:
        self.vm = vm
        self.model = vm.descriptors
        self.stereo = stereo
        self.vertical = vertical
        self.params = params
        self.rig = 0.5 * (stereo.left.centre + stereo.right.centre)
        self.radius = float(np.max(np.linalg.norm(self.model.positions, axis=1)))
        self.cos_gate = np.cos(np.radians(params.max_tangent_deg))
        self._trees: dict[int, tuple[np.ndarray, cKDTree]] = {}
        self.seen = vm.visible  # (M, V)
        few = self.seen.sum(axis=0) < 3  # views that see almost nothing use the whole model
        self.dense = self.seen | few[None, :]
        # Every view's dense visible model in one tree, view v's copy moved by v x spacing
        # along x: a query moved the same way, with a gate far below the spacing (object-frame
        # points lie within metres of the origin), finds only view v's points.
        mi, vi = np.nonzero(self.dense)
        self._stack_index = mi
        self._stack_tree = cKDTree(self.model.positions[mi] + _shift(vi))
        # Per view, padded to one width: the dense visible model (indices, validity, count,
        # centroid).
        nv = self.dense.shape[1]
        count = self.dense.sum(axis=0)
        self._dense_count = count
        self._dense_pad = np.zeros((nv, int(count.max())), int)
        self._dense_valid = np.arange(self._dense_pad.shape[1]) < count[:, None]
        self._dense_centroid = np.zeros((nv, 3))
        self._subsets: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for v in range(nv):
            idx = np.flatnonzero(self.dense[:, v])
            self._dense_pad[v, : len(idx)] = idx
            self._dense_centroid[v] = self.model.positions[idx].mean(0)

    # -- one pose ----------------------------------------------------------------------------

    def view(self, rot: np.ndarray, tr: np.ndarray) -> int:
        """The acquisition view nearest to the rig's direction from the pose (rot, tr)."""
        d = rot.T @ (self.rig - tr)
        return int(self.vm.nearest_view(d / np.linalg.norm(d))[0])

    def visible(self, view: int) -> tuple[np.ndarray, cKDTree]:
        """Indices of the model descriptors seen in acquisition view `view` and their tree
        (object frame)."""
        hit = self._trees.get(view)
        if hit is None:
            idx = np.flatnonzero(self.seen[:, view])
            if len(idx) < 3:
                idx = np.arange(len(self.model))
            hit = (idx, cKDTree(self.model.positions[idx]))
            self._trees[view] = hit
        return hit

    def descriptors(self, object_to_world: se3.Pose) -> Descriptors:
        """The model descriptors (object frame) seen from the rig at that pose."""
        rot = se3.quat_to_matrix(object_to_world.quaternion)
        idx, _t = self.visible(self.view(rot, np.asarray(object_to_world.position, float)))
        return self.model.select(idx)

    def match(self, rot, tr, scene: Descriptors, gate: float):
        """Scene descriptors (world) matched to the visible model at pose (rot, tr), within
        `gate` (m) and `max_tangent_deg`: scene mask (n,), model indices (n,) and distances
        (n,) (m, inf where none)."""
        idx, tree = self.visible(self.view(rot, tr))
        local = (scene.positions - tr) @ rot
        dist, j = tree.query(local, distance_upper_bound=gate)
        ok = np.isfinite(dist)
        mi = idx[np.minimum(j, len(idx) - 1)]
        tl = scene.tangents @ rot
        cos = np.abs(np.sum(tl * self.model.tangents[mi], axis=1))
        return ok & (cos > self.cos_gate), mi, dist

    # -- H poses at once ---------------------------------------------------------------------

    def views(self, rot: np.ndarray, tr: np.ndarray) -> np.ndarray:
        """Acquisition view (H,) nearest to the rig's direction, for H poses (H, 3, 3), (H, 3)."""
        d = np.einsum("hji,hj->hi", rot, self.rig - tr)
        return self.vm.nearest_view(d / np.linalg.norm(d, axis=1, keepdims=True))

    def padded(self, views: np.ndarray):
        """Dense visible model of each view in views (H,): indices (H, N) padded with 0,
        validity (H, N) and each set's centroid (H, 3) in the object frame."""
        n = int(self._dense_count[views].max())
        return self._dense_pad[views, :n], self._dense_valid[views, :n], self._dense_centroid[views]

    def subset(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Per view, an even subset of at most n of its dense visible model (indices
        idx[linspace(0, len - 1, n)]), padded to one width: indices (V, n') and validity
        (V, n')."""
        hit = self._subsets.get(n)
        if hit is None:
            nv = self.dense.shape[1]
            width = int(min(n, self._dense_count.max()))
            pad = np.zeros((nv, width), int)
            valid = np.zeros((nv, width), bool)
            for v in range(nv):
                idx = np.flatnonzero(self.dense[:, v])
                if len(idx) > width:
                    idx = idx[np.linspace(0, len(idx) - 1, width).astype(int)]
                pad[v, : len(idx)], valid[v, : len(idx)] = idx, True
            hit = self._subsets[n] = (pad, valid)
        return hit

    def nearest(self, local: np.ndarray, views: np.ndarray, gate: float):
        """Nearest model descriptor visible in view views[i] to each object-frame point
        local[i] (M, 3), within `gate`: distances (M,) (inf: none) and model indices (M,).

        One query of the stacked tree of all views' dense visible models: the answer of each
        view's own tree (distances up to rounding, ~1e-13 m)."""
        d, j = self._stack_tree.query(local + _shift(views), distance_upper_bound=gate)
        found = np.isfinite(d)
        mi = np.where(found, self._stack_index[np.minimum(j, len(self._stack_index) - 1)], 0)
        return d, mi

    def match_batch(self, rot: np.ndarray, tr: np.ndarray, scene: Descriptors, gate: float):
        """`match` of H poses at once (rot (H, 3, 3), tr (H, 3)) against the dense visible
        model of each: scene mask (H, S) and model indices (H, S)."""
        h = len(rot)
        views = self.views(rot, tr)
        local = np.matmul(scene.positions[None] - tr[:, None], rot)  # (H, S, 3)
        tl = np.matmul(scene.tangents[None], rot)
        ns = len(scene)
        dist, mi = self.nearest(local.reshape(-1, 3), np.repeat(views, ns), gate)
        mi = mi.reshape(h, ns)
        cos = np.abs(np.sum(tl * self.model.tangents[mi], axis=-1))
        return np.isfinite(dist).reshape(h, ns) & (cos > self.cos_gate), mi

    def off_floor(self, mw: np.ndarray) -> np.ndarray:
        """(...) bool: world points mw (..., 3) higher than `model_floor_band` above the floor
        z = 0. The edges where an object meets the floor are floor to the scene's extraction
        (stereo_edges.py drops what matches at the floor's disparity), so a model descriptor
        there is not expected, whatever the view."""
        return mw[..., 2] > self.params.model_floor_band

    def expected(self, mw: np.ndarray, mt: np.ndarray) -> np.ndarray:
        """(H, N) bool: world points mw (H, N, 3) with tangents mt (H, N, 3) that the rig can
        triangulate: their image direction is at least `min_row_angle_deg` from the epipolar
        rows of the pair, or of the vertical pair where the rig has one."""
        out = _off_rows(self.stereo, mw, mt, self.params.min_row_angle_deg)
        if self.vertical is not None:
            out |= _off_rows(self.vertical, mw, mt, self.params.min_row_angle_deg)
        return out


def _off_rows(stereo: StereoCalibration, mw: np.ndarray, mt: np.ndarray, deg: float):
    """(H, N) bool: points mw with tangents mt (world, (H, N, 3)) whose image direction in the
    rectified left image of `stereo` is at least `deg` degrees from its rows."""
    rrot, centre = stereo.rect_to_world
    q = (mw - centre) @ rrot
    t = mt @ rrot
    zz = np.maximum(q[..., 2:3], 1e-6)
    du = t[..., :2] / zz - q[..., :2] * t[..., 2:3] / zz**2
    n = np.linalg.norm(du, axis=-1)
    sin_row = np.abs(du[..., 1]) / np.maximum(n, 1e-12)
    return (n > 1e-9) & (sin_row > np.sin(np.radians(deg)))
