"""Settings of the pose estimate (paper §5): the scene near the object, the hypothesis search,
the refinement, the judging of a fit and the tracking of a prior."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PoseParams"]


@dataclass(frozen=True)
class PoseParams:
    """Settings (metres, pixels, degrees) of hypotheses, ICP, the 2-D term and failure test."""

    # The scene near the object (`PoseEstimator.prepare`).
    workspace: tuple[float, float, float, float] = (0.15, 0.75, -0.40, 0.40)
    floor_band: float = 0.003
    max_scene: int = 300
    min_scene: int = 3
    region_px: float = 25.0
    # Matching a scene descriptor to the visible model, and what stereo can triangulate.
    max_tangent_deg: float = 35.0
    min_row_angle_deg: float = 20.0
    # The hypothesis search (hypotheses.HypothesisSearch).
    yaw_steps: int = 36
    vote_scene: int = 40
    vote_bin: float = 0.006
    vote_height: float = 0.008
    coarse_gates: tuple[float, ...] = (0.012, 0.008, 0.006)
    keep: int = 6
    nms_distance: float = 0.01
    nms_angle_deg: float = 15.0
    coarse_explained: int = 16
    coarse_yaw_offsets_deg: tuple[float, ...] = (-4.0, -2.0, 0.0, 2.0, 4.0)
    coarse_points: int = 100
    coarse_icp_keep: int = 72  # hypotheses (most matches after one step) the ICP goes on with
    coarse_candidates: int = 48  # hypotheses (best by fs after the translation ICP) scored in 2-D
    coarse_sigma_px: float = 3.0
    # The refinement (refinement.Refinement).
    fine_gates: tuple[float, ...] = (0.010, 0.006, 0.004, 0.004)
    joint_caps_px: tuple[float, ...] = (6.0, 5.0, 4.0, 3.0, 2.5, 2.0, 2.0)
    fine_points: int = 300  # visible model descriptors (an even subset) in the 2-D GN terms
    sigma_3d: float = 0.0015
    sigma_2d_px: float = 1.0
    yaw_search_deg: float = 7.5
    yaw_search_step_deg: float = 1.5
    yaw_search_explained: int = 5  # turns (best by the soft edge score) scored by 'explained'
    yaw_search_points: int | None = 150  # the soft edge score's points (even subset; None: all)
    yaw_search_about_origin: bool = True  # also turn about the object frame's origin
    # The judging of a refined pose (fit): its scores and the failure tests.
    inlier_distance: float = 0.004
    edge_tolerance_px: float = 2.0
    min_inliers: int = 8
    min_inlier_fraction: float = 0.5
    min_coverage: float = 0.15
    min_edge_fraction: float = 0.8
    max_rms: float = 0.003
    # Tracking (see `PoseEstimator.estimate`'s prior): the refined prior must score at least
    # this fraction of the prior's own score, and lie within the refinement's reach of the
    # prior: the first fine gate's distance (with margin) and a little more than the yaw
    # search's turn.
    track_min_score_ratio: float = 0.85
    track_max_shift: float = 0.015
    track_max_turn_deg: float = 10.0
