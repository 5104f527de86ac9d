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
    # Model descriptors lower than this (m, world) at a pose are not expected in the images:
    # the scene's floor removal takes the edges where the object meets the floor.
    model_floor_band: float = 0.008
    # The hypothesis search (hypotheses.HypothesisSearch): point-pair voting over SO(3)
    # (pair_features.PairFeatures), then a 6-D ICP and the scores.
    ppf_voxel: float = 0.014  # the model's descriptors in the pair table: one per voxel (m)
    ppf_min_distance: float = 0.015  # shortest pair (m)
    ppf_min_angle_deg: float = 15.0  # the reference tangent at least this far off the pair
    ppf_distance_step: float = 0.008  # feature bins (m, degrees)
    ppf_angle_step_deg: float = 10.0
    ppf_angle_bins: int = 30  # bins of the rotation about the reference tangent
    ppf_refs: int = 40  # scene reference descriptors (an even subset)
    ppf_partners: int = 150  # the scene descriptors each reference pairs with (an even subset)
    ppf_peaks: int = 8  # accumulator peaks per scene reference
    ppf_cluster_distance: float = 0.02  # pose clustering (m, degrees)
    ppf_cluster_angle_deg: float = 20.0
    ppf_clusters: int = 200  # at most this many clusters are formed
    ppf_candidates: int = 80  # clusters (most votes first) that go on to the ICP and scores
    floor_penetration: float = 0.01  # m: a pose with the model further below z = 0 scores 0,
    floor_outliers: float = 0.03  # unless at most this fraction of it is (strays of the model)
    coarse_scene: int = 120  # scene descriptors (an even subset) of the coarse ICP and fs
    coarse_icp_prune_after: int = 3  # 6-D ICP gates, after which only the
    coarse_icp_keep: int = 32  # poses with most matches go on
    coarse_shift_gates: tuple[float, ...] = (0.03, 0.02, 0.015)  # translation ICP's gates (m)
    # then the 6-D ICP's gates (m): from a vote's pose a tilt of 10 degrees moves a rim 0.1 m
    # out by 17 mm, which shrinking gates follow.
    coarse_gates: tuple[float, ...] = (0.025, 0.02, 0.015, 0.012, 0.01, 0.008, 0.006)
    keep: int = 6
    nms_distance: float = 0.01
    nms_angle_deg: float = 15.0
    coarse_explained: int = 16
    coarse_yaw_offsets_deg: tuple[float, ...] = (-4.0, -2.0, 0.0, 2.0, 4.0)
    coarse_points: int = 100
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
