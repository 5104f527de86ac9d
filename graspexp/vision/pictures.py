"""Pictures of the visual side: the model's descriptors (paper Figure 7), initial-density
particles as paddle glyphs (Figures 8 and 11), and overlays of a pose estimate on the image."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from graspexp import se3
from graspexp.vision.descriptors import Descriptors

__all__ = ["draw_density", "draw_model", "overlay"]


def _axes3d(title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 6), dpi=120)
    ax = fig.add_subplot(projection="3d")
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    return plt, fig, ax


def _equal(ax, pts: np.ndarray) -> None:
    c = 0.5 * (pts.min(0) + pts.max(0))
    r = 0.5 * float(np.max(pts.max(0) - pts.min(0))) + 1e-3
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)


def draw_model(model: Descriptors, path: str | Path, title: str = "visual model") -> Path:
    """Figure 7: each descriptor as a short segment along its tangent, drawn as two parallel
    halves in its two colours (the colours on either side of the edge)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    plt, fig, ax = _axes3d(f"{title} ({len(model)} descriptors)")
    p, t = model.positions, model.tangents
    half = 0.002
    side = np.cross(t, np.where(np.abs(t[:, 2:3]) < 0.9, [[0, 0, 1.0]], [[1.0, 0, 0]]))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    for k, sgn in ((0, 1.0), (1, -1.0)):
        q = p + sgn * 0.0006 * side
        seg = np.stack([q - half * t, q + half * t], 1)
        ax.add_collection3d(Line3DCollection(seg, colors=model.colours[:, k], linewidths=2.0))
    _equal(ax, p)
    return _save(plt, fig, path)


def _save(plt, fig, path: str | Path) -> Path:
    """Write the figure to `path` (its folder made if missing) and free it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def draw_density(
    positions: np.ndarray,
    quaternions: np.ndarray,
    path: str | Path,
    rng: np.random.Generator,
    model: Descriptors | None = None,
    count: int = 300,
    title: str = "initial density",
) -> Path:
    """Figures 8 and 11: grasps (object frame) as paddle glyphs: a stem along the approach
    axis ending at the TCP and a short bar along the closing line (+y), for `count` of them
    (drawn with rng)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    n = len(positions)
    pick = rng.choice(n, min(count, n), replace=False)
    p = positions[pick]
    rot = se3.quat_to_matrix(quaternions[pick])
    plt, fig, ax = _axes3d(f"{title} ({n} particles, {len(pick)} drawn)")
    if model is not None:
        ax.scatter(*model.positions.T, s=1, c="0.6")
    stem = 0.02
    z, y = rot[:, :, 2], rot[:, :, 1]
    tail = p - stem * z
    segs = [np.stack([tail, p], 1), np.stack([p - 0.006 * y, p + 0.006 * y], 1)]
    ax.add_collection3d(Line3DCollection(segs[0], colors="tab:blue", linewidths=0.8))
    ax.add_collection3d(Line3DCollection(segs[1], colors="tab:red", linewidths=1.5))
    _equal(ax, np.vstack([p, tail]))
    return _save(plt, fig, path)


def overlay(
    image: np.ndarray,
    edges: np.ndarray | None,
    calibration,
    model: Descriptors | None = None,
    object_to_world: se3.Pose | None = None,
    camera: int = 0,
    colour: tuple[int, int, int] = (0, 255, 0),
) -> np.ndarray:
    """RGB image (h, w, 3) with the detected 2-D edges (yellow) and the model descriptors at
    `object_to_world` projected as short segments; `calibration` a StereoCalibration (the
    image and edges rectified, as extract_descriptors sees them)."""
    out = image.copy()
    if edges is not None:
        out[edges] = (255, 255, 0)
    if model is not None and object_to_world is not None and len(model):
        rot = se3.quat_to_matrix(object_to_world.quaternion)
        p = model.positions @ rot.T + object_to_world.position
        t = model.tangents @ rot.T
        a, za = calibration.project_rectified(p - 0.002 * t, camera)
        b, zb = calibration.project_rectified(p + 0.002 * t, camera)
        ok = (za > 0) & (zb > 0) & np.all(np.isfinite(a), 1) & np.all(np.isfinite(b), 1)
        for u, v in zip(a[ok], b[ok], strict=True):
            cv2.line(out, tuple(np.round(u).astype(int)), tuple(np.round(v).astype(int)), colour, 1)
    return out
