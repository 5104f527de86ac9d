"""The 3-D edges of the rig's two pairs: an L-shaped trinocular rig (left, right, top).

Why a third camera. A pair triangulates an edge point from the disparity along the epipolar
line through it (a rectified row); an edge whose image runs along that line, i.e. whose 3-D
direction lies in the epipolar plane (the plane through the point and the baseline), has no
disparity to measure along it (stereo_edges.py skips such pixels). Every plane through the
baseline that is not horizontal meets the floor in a line, so for any pair, at every point of
the floor, one horizontal direction cannot be triangulated: with the horizontal left-right
baseline it is the baseline's own direction (world y), and the knife lying along it gave
0 to 3 descriptors (`graspexp perceive knife --drops 30`, seed 0: all six failures lay within
18 degrees of y). Tilting or turning the pair moves that direction on the floor, never removes
it. A second pair that shares the left camera and has its baseline along camera y (the top
camera, `cameras.vertical_baseline` above the left one) has other epipolar planes: at a point
X, a direction in an epipolar plane of both pairs lies on their intersection, the line through
X and the left camera's centre, which the left image sees as a point, not an edge. So every
edge that images as a line is triangulated by at least one of the two pairs.

The vertical pair runs the horizontal pair's pipeline on images turned a quarter
(camera.quarter_turned, camera.turn_image: the top image is then the right one of a pair along
rows). The triangulated edge points of both pairs are pooled together (descriptors._pool), so
an edge both pairs see gives one descriptor from both. The 2-D edge masks are the left-right
pair's (what edge_images.EdgeImages and the refinement use).
"""

from __future__ import annotations

import numpy as np

from graspexp.vision.camera import StereoCalibration, turn_image
from graspexp.vision.descriptors import Descriptors, _pool
from graspexp.vision.edges import EdgeParams
from graspexp.vision.stereo_edges import StereoEdges, edge_points

__all__ = ["extract_rig"]


def extract_rig(
    pair: StereoCalibration,
    vertical: StereoCalibration | None,
    images: tuple[np.ndarray, ...],
    params: EdgeParams = EdgeParams(),
    floor: float | None = 0.0,
) -> tuple[Descriptors, StereoEdges]:
    """3-D edge descriptors (world frame) and the left-right 2-D edge masks of the rig's images
    (left, right[, top]) (RGB uint8 (h, w, 3) each): the left-right pair's calibration `pair`,
    the left-top pair's `vertical` (quarter turned; None or no top image: the pair alone).
    `floor`: as in stereo_edges.extract_descriptors."""
    pts, tan, cols, _pix, edges = edge_points(
        pair, images[0], images[1], params, floor, with_edges=True
    )
    if vertical is not None and len(images) > 2:
        p2, t2, c2, _p, _e = edge_points(
            vertical, turn_image(images[0]), turn_image(images[2]), params, floor
        )
        pts, tan, cols = np.r_[pts, p2], np.r_[tan, t2], np.r_[cols, c2]
    return _pool(pts, tan, cols, params), edges
