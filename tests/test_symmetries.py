"""Symmetries: the groups of the shipped objects, group closure, and a wrong symmetry in YAML."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
import yaml
from object_helpers import SHIPPED, write_yaml
from scipy.spatial import cKDTree

from graspexp import se3
from graspexp.config import CONFIG_DIR
from graspexp.errors import ConfigError
from graspexp.object_config import SymmetryConfig
from graspexp.objects import load_object
from graspexp.symmetries import symmetry_error, symmetry_group, symmetry_tolerance


def surface_mismatch(mesh: trimesh.Trimesh, q: np.ndarray) -> float:
    """Largest distance (m) from a rotated surface sample to a dense sample of the surface."""
    pts, _ = trimesh.sample.sample_surface(mesh, 1500, seed=11)
    dense, _ = trimesh.sample.sample_surface(mesh, 60000, seed=12)
    dist, _ = cKDTree(dense).query(se3.quat_rotate(q, pts))
    return float(np.quantile(dist, 0.995))


@pytest.mark.parametrize("name", SHIPPED)
def test_symmetries_map_the_mesh_onto_itself(shipped, name):
    model = shipped[name]
    assert np.allclose(model.symmetries[0], [1, 0, 0, 0])
    for q in model.symmetries:
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert surface_mismatch(model.mesh, q) < 0.002


@pytest.mark.parametrize(
    ("name", "count", "not_a_symmetry"),
    [("pan", 1, (0, 0, 1)), ("knife", 2, (0, 0, 1)), ("basket", 2, (1, 0, 0))],
)
def test_symmetry_groups_are_the_expected_ones(shipped, name, count, not_a_symmetry):
    model = shipped[name]
    assert len(model.symmetries) == count
    # The check above can fail: a half turn that is no symmetry moves the surface by cm.
    q = se3.axis_angle_to_quat(np.array(not_a_symmetry, float), np.pi)
    assert surface_mismatch(model.mesh, q) > 0.01
    assert symmetry_error(model.mesh, q) > symmetry_tolerance(model.mesh)


def test_symmetry_group_is_closed():
    gens = [
        SymmetryConfig(axis=(0, 0, 1), angle_deg=90),
        SymmetryConfig(axis=(1, 0, 0), angle_deg=180),
    ]
    group = symmetry_group(gens)
    assert len(group) == 8  # the dihedral group D4 (a square prism)
    for a in group:
        for b in group:
            prod = se3.quat_mul(a, b)
            assert min(se3.quat_angle(prod, g) for g in group) < 1e-9
    with pytest.raises(ConfigError, match="360/n"):
        symmetry_group([SymmetryConfig(axis=(0, 0, 1), angle_deg=100.0 / 3.0 + 0.1)])


def test_a_wrong_symmetry_in_yaml_is_an_error(tmp_path):
    data = yaml.safe_load((CONFIG_DIR / "objects" / "pan.yaml").read_text())
    data["symmetries"] = [{"axis": [0, 0, 1], "angle_deg": 180}]
    path = write_yaml(tmp_path / "pan2.yaml", data)
    with pytest.raises(ConfigError, match="does not map the mesh onto itself"):
        load_object(path, cache_dir=tmp_path / "cache")
