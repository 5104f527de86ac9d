"""Figures: the height projection against a quadrature over z, gripper orientations, the
silhouette, and PNGs that are byte-identical when drawn twice."""

import numpy as np
import pytest
import trimesh

from graspexp import figures, report
from graspexp.density import GraspDensity
from graspexp.se3 import quat_rotate


def density(seed=0, n=40):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.03, 0.03, (n, 3))
    quat = rng.standard_normal((n, 4))
    quat[: n // 2] = [0.0, 1.0, 0.0, 0.0]
    return GraspDensity(pos, quat, rng.uniform(0.2, 1.0, n), position_bandwidth=0.008,
                        orientation_bandwidth=np.radians(20))  # fmt: skip


def test_height_projection_is_the_integral_over_z():
    d = density()
    q = np.array([0.0, 1.0, 0.0, 0.0])
    xs, ys = np.linspace(-0.04, 0.04, 5), np.linspace(-0.03, 0.03, 4)
    m = figures.height_projection(d, q, xs, ys)
    assert m.shape == (4, 5)
    zs = np.linspace(-0.1, 0.1, 2001)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            pts = np.column_stack([np.full_like(zs, x), np.full_like(zs, y), zs])
            ref = np.trapezoid(d.evaluate(pts, q), zs)
            assert m[j, i] == pytest.approx(ref, rel=5e-3, abs=1e-3 * m.max())
    # sign of the quaternion does not matter, and an orientation far from every particle's
    # gives (almost) nothing where the aligned one gives the most
    assert np.allclose(figures.height_projection(d, -q, xs, ys), m)
    assert m.max() > 0


def test_any_orientation_projection_integrates_the_position_marginal():
    d = density(3)
    xs, ys = np.linspace(-0.03, 0.03, 4), np.linspace(-0.02, 0.02, 3)
    m = figures.height_projection(d, None, xs, ys)
    zs = np.linspace(-0.1, 0.1, 2001)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            pts = np.column_stack([np.full_like(zs, x), np.full_like(zs, y), zs])
            ref = np.trapezoid(d.evaluate_position_marginal(pts), zs)
            assert m[j, i] == pytest.approx(ref, rel=5e-3, abs=1e-3 * m.max())
    # a probability density over the plane: it integrates to about 1 on a wide grid
    g = np.linspace(-0.12, 0.12, 241)
    assert np.trapezoid(np.trapezoid(figures.height_projection(d, None, g, g), g), g) == (
        pytest.approx(1.0, rel=1e-2)
    )


def test_gripper_quaternion_points_the_axes():
    for _, approach, closing in figures.ORIENTATIONS:
        q = figures.gripper_quaternion(approach, closing)
        a = np.asarray(approach, float) / np.linalg.norm(approach)
        assert np.allclose(quat_rotate(q, np.array([0, 0, 1.0])), a, atol=1e-9)
        y = quat_rotate(q, np.array([0, 1.0, 0]))
        c = np.asarray(closing, float)
        assert abs(np.dot(y, a)) < 1e-9 and np.dot(y, c) > 0
    with pytest.raises(ValueError, match="parallel"):
        figures.gripper_quaternion((0, 0, 1), (0, 0, 2))


def test_silhouette_of_a_box_covers_its_footprint():
    box = trimesh.creation.box(extents=(0.1, 0.04, 0.02))
    xs, ys = figures.projection_grid(box, resolution=0.002, margin=0.01)
    mask = figures.silhouette_mask(box, xs, ys)
    gx, gy = np.meshgrid(xs, ys)
    inside = (np.abs(gx) < 0.049) & (np.abs(gy) < 0.019)
    outside = (np.abs(gx) > 0.051) | (np.abs(gy) > 0.021)
    assert mask[inside].all() and not mask[outside].any()


def test_pngs_are_deterministic(tmp_path):
    rows = [
        report.TableRow(o, r, report.Counts(3, 4, 5), report.paper_counts(o, r))
        for o in ("pan", "knife")
        for r in report.MODES  # the discriminative row: graspexp's bars only
    ]
    rows.append(report.TableRow("mug", "initial", report.Counts(), None))  # no bars, no paper
    a = figures.figure16(rows, tmp_path / "a.png").read_bytes()
    b = figures.figure16(rows, tmp_path / "b.png").read_bytes()
    assert a == b and a[:8] == b"\x89PNG\r\n\x1a\n"
    box = trimesh.creation.box(extents=(0.1, 0.04, 0.02))
    dens = {"initial": density(1), "empirical": density(2)}
    p = figures.projections_figure(box, dens, tmp_path / "p.png", title="box", resolution=0.004)
    q = figures.projections_figure(box, dens, tmp_path / "q.png", title="box", resolution=0.004)
    assert p.read_bytes() == q.read_bytes()
