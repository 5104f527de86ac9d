"""Vision: stereo rendering and calibration, 3-D edge descriptors, the object's visual model,
6-D pose estimation and initial grasp densities (paper §4.3 and §5).

Perception sees only rendered images and the rig's calibration, never the simulator state.

One call for the experiment (objects.ObjectModel `obj`, scene.Scene `scene`)::

    from graspexp.vision import Perception, initial_density_for

    perception = Perception(obj, scene)     # visual models from assets/objects/visual/ (cached)
    est = perception.estimate(rng)          # one stereo view of scene.data
    if est.ok:                              # est.pose: object_to_world (se3.Pose)
        ...                                 # est.score, est.timing {"render","extract","pose"} s
    else:                                   # est.reason: "object not visible", "poor fit: ..."
        ...                                 # the paper's "pose estimation failed"
    h = perception.initial_density(rng)     # GraspDensity (object frame) from the edges
    h = initial_density_for(obj, rng)       # the same without a scene at hand

Modules: camera (render, calibration, rectification), edges (2-D edges on the colour
gradient, EdgeParams), bilinear (sub-pixel sampling), stereo_edges (epipolar matching,
triangulation, extract_descriptors), descriptors (the Descriptors value type and its files,
voxel pooling, floor removal), rig (the two pairs of the L-shaped trinocular rig, pooled),
model (the accumulated model and the view-aware model over the whole view sphere), pose
(PoseEstimator, pose_error) with its settings (pose_params) and stages: visible (the model
seen from a pose), hypotheses (the coarse search over SO(3), with pair_features' votes),
refinement (yaw search,
Gauss-Newton), judge (scores, failure tests) and edge_images (the 2-D edges' distance
transforms); initial (edge grasps), perception (the entry point), pictures (Figures 7 and 11,
overlays) and testscene (a small world for tests). The `graspexp perceive` command,
which measures perception against the truth, lives outside vision/ (graspexp/perceive.py).
"""

from graspexp.vision.perception import Perception, initial_density_for
from graspexp.vision.pose import PoseEstimate, pose_error

__all__ = ["Perception", "PoseEstimate", "initial_density_for", "pose_error"]
