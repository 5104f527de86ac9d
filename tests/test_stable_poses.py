"""Stable poses: the resting poses of a box and of the pan."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from object_helpers import write_yaml

from graspexp import se3
from graspexp.objects import load_object
from graspexp.stable_poses import stable_poses


def test_stable_poses_of_a_box_and_of_the_pan(tmp_path, shipped):
    trimesh.creation.box(extents=[0.02, 0.04, 0.08]).export(tmp_path / "brick.stl")
    path = write_yaml(tmp_path / "brick.yaml", {"mesh": "brick.stl", "mass": 0.1})
    brick = load_object(path, cache_dir=tmp_path / "cache")
    poses = stable_poses(brick, n=10)
    assert len(poses) == 6
    assert sum(p for _, p in poses) == pytest.approx(1.0)
    # Likeliest: lying on a 0.04 x 0.08 face, so the centre is 0.01 m up.
    assert poses[0][0].position[2] == pytest.approx(0.01)
    for pose, _ in poses:
        resting = pose.apply(brick.mesh.vertices)
        assert resting[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    ups = [
        se3.quat_rotate(p.quaternion, np.array([0.0, 0.0, 1.0]))[2]
        for p, _ in stable_poses(shipped["pan"])[:2]
    ]
    assert sorted(np.round(ups, 6)) == [-1.0, 1.0]  # both faces up
