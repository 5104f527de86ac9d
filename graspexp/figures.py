"""The paper's pictures of results: Figure 16 (success-rate bars) and the height projections of
Figures 13 and 14, drawn with matplotlib's Agg canvas (no display, no pyplot state).

Every PNG is written without a timestamp or software tag, so the same inputs give the same file
byte for byte.

Height projection (Figures 13, 14): for a fixed gripper orientation theta (object frame), the
opacity of the pixel at (x, y) is m(x, y) = int d([x, y, z], theta) dz, drawn over the object's
top view (its silhouette on the object's x-y plane).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from graspexp import report, se3
from graspexp.density import GraspDensity
from graspexp.records import MODES

#: Figure 16's colours: red, green, blue for initial, empirical and best-achievable.
ROW_COLOURS = {
    "initial": "#c62828",
    "empirical": "#2e7d32",
    "best_achievable": "#1565c0",
    "discriminative": "#f9a825",
}
ROW_LABELS = {
    "initial": "initial",
    "empirical": "empirical",
    "best_achievable": "best achievable",
    "discriminative": "discriminative",
}
PNG_METADATA = {"Software": None}
MASK_GREEN = (0.0, 0.62, 0.0)


def save_png(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write a matplotlib Figure to `path` as PNG with no varying metadata."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, metadata=PNG_METADATA)
    return path


# --------------------------------------------------------------------------- Figure 16


def figure16(rows: Sequence[report.TableRow], path: str | Path) -> Path:
    """Figure 16: r_rp (a) and r_r (b) per object, bars red/green/blue for the initial,
    empirical and best-achievable rows (and yellow for graspexp's discriminative row, which
    the paper has not); the paper's bar (hatched, pale) beside graspexp's
    (solid) for each row. A zero rate is marked "0"; a row that was not run, or has no counted
    trial, gets no bar but a "–"."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    objects: list[str] = []
    for r in rows:
        if r.object not in objects:
            objects.append(r.object)
    by_key = {(r.object, r.row): r for r in rows}
    fig = Figure(figsize=(9.0, 3.8))
    axes = fig.subplots(1, 2, sharey=True)
    width = 0.10
    for ax, rate, title in zip(
        axes,
        ("r_rp", "r_r"),
        ("(a) $r_{rp}$: grasps suggested", "(b) $r_r$: grasps executed"),
        strict=True,
    ):
        for i, obj in enumerate(objects):
            for j, row in enumerate(MODES):
                tr = by_key.get((obj, row))
                x = i + (j - (len(MODES) - 1) / 2) * 2.2 * width
                pc = tr.paper if tr is not None else report.paper_counts(obj, row)
                paper = getattr(pc, rate) if pc is not None else None
                ours = getattr(tr.counts, rate) if tr is not None else None
                colour = ROW_COLOURS[row]
                if paper is not None:
                    ax.bar(x - width / 2, paper, width, color=colour, alpha=0.35, hatch="///",
                           edgecolor=colour, linewidth=0.6)  # fmt: skip
                if ours is not None:
                    ax.bar(x + width / 2, ours, width, color=colour, edgecolor="black",
                           linewidth=0.6)  # fmt: skip
                if not ours:  # a zero rate, or a row not run (no counted trial): say so
                    ax.text(x + width / 2, 0.01, "0" if ours == 0 else "–", ha="center",
                            va="bottom", fontsize=6, color=colour)  # fmt: skip
        ax.set_xticks(range(len(objects)), objects)
        ax.set_xlim(-0.5, len(objects) - 0.5)
        ax.set_ylim(0.0, 1.0)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", linewidth=0.4, alpha=0.5)
        ax.set_axisbelow(True)
    axes[0].set_ylabel("success rate")
    handles = [Patch(color=ROW_COLOURS[m], label=ROW_LABELS[m]) for m in MODES]
    handles += [
        Patch(facecolor="white", edgecolor="grey", hatch="///", label="paper (hatched)"),
        Patch(facecolor="grey", edgecolor="black", label="graspexp (solid)"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.2, wspace=0.06)
    return save_png(fig, path)


# --------------------------------------------------------------------------- projections


def gripper_quaternion(approach, closing) -> np.ndarray:
    """The gripper orientation (4,) (w, x, y, z) in the object frame whose +z (approach) and
    +y (closing line) point along `approach` and `closing` (object frame; orthogonalized);
    +x = y x z (DESIGN.md's TCP frame)."""
    z = np.asarray(approach, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, float)
    y = y - np.dot(y, z) * z
    n = np.linalg.norm(y)
    if n < 1e-9:
        raise ValueError("the closing line must not be parallel to the approach")
    y = y / n
    x = np.cross(y, z)
    return se3.matrix_to_quat(np.column_stack([x, y, z]))


#: Figures 13/14-style orientations: (label, approach direction, closing line), object frame.
ORIENTATIONS: tuple[tuple[str, tuple, tuple], ...] = (
    ("top, close along x", (0, 0, -1), (1, 0, 0)),
    ("top, close along y", (0, 0, -1), (0, 1, 0)),
    ("tilted 45° about y, close in x-z", (1, 0, -1), (1, 0, 1)),
    ("tilted 45° about x, close in y-z", (0, 1, -1), (0, 1, 1)),
)


def height_projection(density: GraspDensity, quaternion, xs, ys) -> np.ndarray:
    """m(x, y) = int_{-inf}^{inf} d([x, y, z], theta) dz on the grid xs (nx,) by ys (ny,)
    (metres, object frame) for the gripper orientation theta = `quaternion` (4,) -> (ny, nx);
    with quaternion None, the same of the orientation marginal d_lambda (any orientation).

    Each position kernel is the isotropic Gaussian N(p; mu_i, s^2 I); its integral over z is
    the 2-D Gaussian of (x, y), which equals sqrt(2 pi) s N3([x, y, 0]; [mu_x, mu_y, 0], s^2 I).
    So m is sqrt(2 pi) s times the density whose particles are moved to z = 0, evaluated on
    z = 0 — exact up to `evaluate`'s cutoff, without a quadrature over z.
    """
    xs = np.asarray(xs, float)
    ys = np.asarray(ys, float)
    flat_positions = density.positions.copy()
    flat_positions[:, 2] = 0.0
    flat = GraspDensity(
        flat_positions,
        density.quaternions,
        density.weights,
        position_bandwidth=density.position_bandwidth,
        orientation_bandwidth=density.orientation_bandwidth,
    )
    gx, gy = np.meshgrid(xs, ys)
    points = np.stack([gx, gy, np.zeros_like(gx)], axis=-1)
    if quaternion is None:
        values = flat.evaluate_position_marginal(points)
    else:
        values = flat.evaluate(points, np.asarray(quaternion, float).reshape(4))
    return np.sqrt(2.0 * np.pi) * density.position_bandwidth * np.asarray(values)


def silhouette_mask(mesh, xs, ys) -> np.ndarray:
    """Boolean (ny, nx): grid points (xs, ys, metres, object frame) covered by the mesh seen
    from above, i.e. inside at least one of its triangles projected on the x-y plane
    (barycentric test; triangles seen edge-on have no area and cover nothing)."""
    xs = np.asarray(xs, float)
    ys = np.asarray(ys, float)
    mask = np.zeros((len(ys), len(xs)), bool)
    tri = np.asarray(mesh.vertices)[np.asarray(mesh.faces)][:, :, :2]  # (f, 3, 2)
    eps = 1e-12
    for a, b, c in tri:
        area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
        if abs(area) < eps:
            continue
        lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
        i0, i1 = np.searchsorted(xs, lo[0]), np.searchsorted(xs, hi[0], side="right")
        j0, j1 = np.searchsorted(ys, lo[1]), np.searchsorted(ys, hi[1], side="right")
        if i0 >= i1 or j0 >= j1:
            continue
        px, py = np.meshgrid(xs[i0:i1], ys[j0:j1])
        u = ((b[0] - px) * (c[1] - py) - (c[0] - px) * (b[1] - py)) / area
        v = ((c[0] - px) * (a[1] - py) - (a[0] - px) * (c[1] - py)) / area
        w = 1.0 - u - v
        tol = -1e-9
        mask[j0:j1, i0:i1] |= (u >= tol) & (v >= tol) & (w >= tol)
    return mask


def projection_grid(mesh, resolution: float = 0.002, margin: float = 0.03):
    """Grid axes xs, ys (metres) over the mesh's x-y bounds plus `margin`, `resolution` apart."""
    lo, hi = np.asarray(mesh.bounds)[:, :2]
    xs = np.arange(lo[0] - margin, hi[0] + margin + resolution / 2, resolution)
    ys = np.arange(lo[1] - margin, hi[1] + margin + resolution / 2, resolution)
    return xs, ys


def projections_figure(
    mesh,
    densities: Mapping[str, GraspDensity],
    path: str | Path,
    *,
    title: str = "",
    orientations: Sequence[tuple[str, tuple, tuple]] = ORIENTATIONS,
    resolution: float = 0.002,
) -> Path:
    """Figures 13/14: one row per density (e.g. initial, empirical), one column per gripper
    orientation; each panel the object's top view (grey silhouette, outline) under a green
    opacity mask m(x, y) / max, the maximum taken over the row (so a row's panels compare); a
    last column, "any orientation", shows the orientation marginal (normalized on its own)."""
    from matplotlib.figure import Figure

    xs, ys = projection_grid(mesh, resolution)
    sil = silhouette_mask(mesh, xs, ys)
    extent = (xs[0] - resolution / 2, xs[-1] + resolution / 2,
              ys[0] - resolution / 2, ys[-1] + resolution / 2)  # fmt: skip
    columns = [*orientations, ("any orientation", None, None)]
    ncols, nrows = len(columns), len(densities)
    aspect = (extent[3] - extent[2]) / (extent[1] - extent[0])
    panel = 2.2
    fig = Figure(figsize=(panel * ncols + 0.6, panel * aspect * nrows + 0.9))
    axes = np.atleast_2d(fig.subplots(nrows, ncols, squeeze=False))
    grey = np.zeros((*sil.shape, 4))
    grey[sil] = (0.55, 0.55, 0.55, 0.45)
    for r, (name, dens) in enumerate(densities.items()):
        maps = [
            height_projection(dens, gripper_quaternion(a, c), xs, ys) for _, a, c in orientations
        ]
        maps.append(height_projection(dens, None, xs, ys))
        row_top = max(float(m.max()) for m in maps[:-1])
        for c, ((label, _, _), m) in enumerate(zip(columns, maps, strict=True)):
            top = float(m.max()) if c == len(orientations) else row_top
            ax = axes[r, c]
            ax.imshow(grey, origin="lower", extent=extent, interpolation="nearest")
            if sil.any():
                ax.contour(xs, ys, sil.astype(float), levels=[0.5], colors="0.25",
                           linewidths=0.6)  # fmt: skip
            rgba = np.zeros((*m.shape, 4))
            rgba[..., :3] = MASK_GREEN
            rgba[..., 3] = m / top if top > 0 else 0.0
            ax.imshow(rgba, origin="lower", extent=extent, interpolation="nearest")
            if not m.max() > 0:
                ax.text(0.5, 0.04, "no grasp near this orientation", transform=ax.transAxes,
                        ha="center", fontsize=6, color="0.3")  # fmt: skip
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(label, fontsize=7)
            if c == 0:
                ax.set_ylabel(name, fontsize=9)
                s = 0.25 * min(extent[1] - extent[0], extent[3] - extent[2])
                ax.annotate("", (s, 0), (0, 0), arrowprops={"arrowstyle": "->", "color": "r"})
                ax.annotate("", (0, s), (0, 0), arrowprops={"arrowstyle": "->", "color": "g"})
                ax.text(s, 0, " x", color="r", fontsize=6, va="center")
                ax.text(0, s, " y", color="g", fontsize=6, ha="center", va="bottom")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.02, top=0.86 if title else 0.92,
                        wspace=0.04, hspace=0.06)  # fmt: skip
    return save_png(fig, path)
