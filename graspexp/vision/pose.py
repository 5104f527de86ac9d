"""6-D pose of the object from one view of the rig (paper §5), with a view-aware model.

Input: the scene's 3-D edge descriptors (world frame, both pairs of the rig: vision/rig.py)
and, optionally, the 2-D edge masks of the rectified left-right pair (stereo_edges.StereoEdges);
prior knowledge: the object's view-aware model (model.ViewModel: descriptors in the object
frame and which of them each of its views over the whole view sphere sees) and the floor
(z = 0, which the object is above). No resting pose and no other orientation prior: the
object may lie, lean on a handle or hang in the gripper. Nothing here reads the simulator's
state.

1. Scene descriptors on the floor or outside the workspace are dropped; the densest cluster
   within the object's radius is kept.
2. Hypotheses (hypotheses.HypothesisSearch): point-pair votes of the scene descriptors for
   poses anywhere in SO(3) (pair_features.PairFeatures), a translation then a 6-D ICP, and
   the scores. Each pose uses only the model descriptors seen from its viewing direction
   (visible.VisibleModel: the direction of the rig in the object frame picks the nearest
   view of the sphere): a pan face up shows the inner rim and bottom edges, face down the
   outer bottom edge, so a flipped pose cannot borrow the edges of the other side; model
   edges where the object meets the floor are not expected (the scene's floor removal takes
   them). Score = (fraction of scene descriptors explained) x (fraction of expected model
   descriptors found), where "expected" leaves out the edges running along the epipolar
   rows of both of the rig's pairs, x the 2-D edge agreement x the image edges explained.
3. Refinement of the best few (refinement.Refinement): a yaw search by the 2-D edges, then
   6-D Gauss-Newton on point-to-line residuals (scene point to the model edge through its
   match, Huber), then jointly with the 2-D chamfer residuals: the visible model descriptors
   (an even subset of at most `fine_points`) projected into both rectified images against the
   distance transform of the detected 2-D edges (edge_images.EdgeImages, which do see the
   edges parallel to the baseline).
4. The best refined hypothesis by the same score (times the 2-D edge agreement) is returned;
   too few inliers, too little coverage or a large error make it a failure (judge.Judge).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.vision.camera import StereoCalibration
from graspexp.vision.descriptors import Descriptors
from graspexp.vision.edge_images import EdgeImages
from graspexp.vision.hypotheses import HypothesisSearch
from graspexp.vision.judge import Judge
from graspexp.vision.model import ViewModel
from graspexp.vision.pose_params import PoseParams
from graspexp.vision.refinement import Refinement
from graspexp.vision.stereo_edges import StereoEdges
from graspexp.vision.visible import VisibleModel

__all__ = ["PoseEstimate", "PoseEstimator", "pose_error"]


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


class PoseEstimator:
    """Registers an object's view-aware model to the descriptors of one stereo view.

    vm: the object's model.ViewModel; stereo: the rig's calibration (rectified frames, and the
    viewing direction of hypotheses); vertical: its second pair's (vision/rig.py) or None.
    Its stages: visible (the model seen from a pose), search
    (the coarse hypotheses), refinement and judge.
    """

    def __init__(
        self,
        vm: ViewModel,
        stereo: StereoCalibration,
        params: PoseParams = PoseParams(),
        vertical: StereoCalibration | None = None,
    ) -> None:
        if len(vm.descriptors) < 10:
            raise ValueError("the visual model has fewer than 10 descriptors")
        self.vm = vm
        self.stereo = stereo
        self.params = params
        self.visible = VisibleModel(vm, stereo, params, vertical)
        self.search = HypothesisSearch(self.visible, params)
        self.refinement = Refinement(self.visible, params)
        self.judge = Judge(self.visible, params)

    def visible_descriptors(self, object_to_world: se3.Pose) -> Descriptors:
        """The model descriptors (object frame) seen from the rig at that pose."""
        return self.visible.descriptors(object_to_world)

    # -- scene -------------------------------------------------------------------------------

    def _scene(self, scene: Descriptors) -> Descriptors:
        """The scene descriptors above the floor band and inside the workspace."""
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
        radius = self.visible.radius
        pos = scene.positions
        tree = cKDTree(pos[:, :2])
        counts = tree.query_ball_point(pos[:, :2], radius, return_length=True)
        centre = pos[np.argmax(counts), :2]
        near = np.linalg.norm(pos[:, :2] - centre, axis=1) < 1.2 * radius
        return scene.select(near)

    def prepare(self, scene: Descriptors, edges: StereoEdges | None, rng: np.random.Generator):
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
            images = EdgeImages(self.stereo, edges, near.positions, p.region_px)
        return near, images

    # -- the estimate ------------------------------------------------------------------------

    def estimate(
        self,
        scene: Descriptors,
        edges: StereoEdges | None,
        rng: np.random.Generator,
        prior: PoseEstimate | None = None,
    ) -> PoseEstimate:
        """object_to_world from the scene descriptors (world frame) of one stereo view and,
        when given (not None), the 2-D edges of its rectified pair; rng draws the scene
        descriptors kept when there are more than `max_scene`.

        `prior`: a good earlier estimate of this object (the robot's own, from an earlier
        view of the same scene) that may still hold up to a small push. Its pose is refined
        first, by the same steps as every hypothesis. When the result passes every test of a
        good fit, scores at least `track_min_score_ratio` of the prior's score (a push that
        the refinement followed fits as well as before; one it did not follow fits worse),
        and lies within `track_max_shift` and `track_max_turn_deg` of the prior, that is the
        estimate (`tracked` True) and the hypothesis search is skipped. Otherwise the search
        runs as without a prior."""
        p = self.params
        prepared = self.prepare(scene, edges, rng)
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
        hyps = self.search.search(near, images)
        if not hyps:
            return PoseEstimate(False, None, 0, 0.0, 0.0, 0.0, np.inf, 0.0, "no pose hypothesis")
        return self._refined_best(hyps, near, near_tree, images)

    def _refined_best(self, hyps, near: Descriptors, near_tree: cKDTree, images) -> PoseEstimate:
        """Refine hypotheses [(rotation (3, 3), translation (3,)), ...] together and judge the
        best scoring one."""
        rots, trs = self.refinement.refine(
            np.stack([r for r, _ in hyps]), np.stack([t for _, t in hyps]), near, images
        )
        s = self.judge.scores(rots, trs, near, near_tree, images)
        k = int(np.argmax(s.score))
        rot, tr, ninl = rots[k], trs[k], int(s.inliers[k])
        fs, fm, fe = s.inlier_fraction[k], s.coverage[k], s.edge_fraction[k]
        rms = self.judge.rms(rot, tr, near)
        reason = self.judge.failure(ninl, fs, fm, fe, rms)
        pose = se3.Pose(tr.copy(), se3.matrix_to_quat(rot))
        return PoseEstimate(not reason, pose, ninl, fs, fm, fe, rms, float(s.score[k]), reason)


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
