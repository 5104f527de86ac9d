"""`graspexp density demo`: a small grasp density on a cone, drawn like Figure 3 of the paper.

The object is a cone along the object-frame y axis, narrow at y = 0.03 m and wide at y = 0.23 m
(the paper's y = 30 and y = 230 planes, in metres). Its grasps are side grasps: the gripper
approaches the axis from any direction in the xz plane, its closing line (+y of the TCP frame)
across the cone and its +x along the cone's axis. Near the narrow end many TCP positions around
the axis work; towards the wide end the gripper must be centred, so the particles' spread about
the axis shrinks with y. That is the pattern Figure 3b shows.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from graspexp.density import GraspDensity
from graspexp.errors import DensityError
from graspexp.se3 import axis_angle_to_quat, matrix_to_quat, quat_mul

Y_NARROW, Y_WIDE = 0.03, 0.23  # m, the cone's ends along object y
R_NARROW, R_WIDE = 0.010, 0.040  # m, its radius there


def cone_radius(y: np.ndarray) -> np.ndarray:
    """Radius (m) of the demo cone at object-frame y (m), (...,) -> (...,)."""
    f = (np.asarray(y, dtype=float) - Y_NARROW) / (Y_WIDE - Y_NARROW)
    return R_NARROW + (R_WIDE - R_NARROW) * f


def side_grasp_quaternions(phi: np.ndarray) -> np.ndarray:
    """TCP orientations (n, 4) in the object frame for side grasps approaching the y axis from
    azimuth phi (n,) radians: +z (approach) = -(cos phi, 0, sin phi), +x = object y,
    +y = z cross x (the closing line, across the cone)."""
    phi = np.asarray(phi, dtype=float)
    z = -np.stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)], axis=-1)
    x = np.broadcast_to([0.0, 1.0, 0.0], z.shape)
    y = np.cross(z, x)
    return matrix_to_quat(np.stack([x, y, z], axis=-1))


def cone_density(rng: np.random.Generator, n: int = 400) -> GraspDensity:
    """A density of side grasps on the demo cone: n particles, uniform weights, default
    bandwidths (10 mm, 5 degrees)."""
    y = rng.uniform(Y_NARROW, Y_WIDE, n)
    f = (y - Y_NARROW) / (Y_WIDE - Y_NARROW)
    spread = 0.016 * (1.0 - f) + 0.002  # m, std of the TCP about the axis
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    xz = spread[:, None] * rng.standard_normal((n, 2))
    positions = np.stack([xz[:, 0], y, xz[:, 1]], axis=1)
    wobble = axis_angle_to_quat(rng.standard_normal((n, 3)), math.radians(4.0) * rng.random(n))
    quaternions = quat_mul(side_grasp_quaternions(phi), wobble)
    return GraspDensity(positions, quaternions)


def _slice(ax, image, extent, title, xlabel, ylabel, outline=None):
    ax.imshow(image, origin="lower", extent=extent, cmap="Reds", aspect="equal")
    if outline is not None:
        ax.plot(*outline, color="0.3", lw=0.8)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)


def _marginal_slices(axes, d: GraspDensity, xs, ys, cone_xy) -> None:
    """Slices of the orientation-marginal density d_lambda: two planes across the cone, z = 0
    and x = 0."""
    theta = np.linspace(0.0, 2.0 * math.pi, 100)
    gx, gy = np.meshgrid(xs, ys)
    zeros = np.zeros_like(gx)
    hx, hz = np.meshgrid(xs, xs)
    for ax, plane_y in zip(axes[0, :2], (0.05, 0.21), strict=True):
        img = d.evaluate_position_marginal(np.stack([hx, np.full_like(hx, plane_y), hz], -1))
        r = cone_radius(plane_y)
        _slice(
            ax,
            img,
            (xs[0], xs[-1], xs[0], xs[-1]),
            f"$d_\\lambda$ on the plane y = {plane_y:.2f} m",
            "x (m)",
            "z (m)",
            (r * np.cos(theta), r * np.sin(theta)),
        )
    _slice(
        axes[0, 2],
        d.evaluate_position_marginal(np.stack([gx, gy, zeros], -1)),
        (xs[0], xs[-1], ys[0], ys[-1]),
        "$d_\\lambda$ on the plane z = 0",
        "x (m)",
        "y (m)",
        cone_xy,
    )
    _slice(
        axes[1, 0],
        d.evaluate_position_marginal(np.stack([zeros, gy, gx], -1)),
        (xs[0], xs[-1], ys[0], ys[-1]),
        "$d_\\lambda$ on the plane x = 0",
        "z (m)",
        "y (m)",
        cone_xy,
    )


def _samples_panel(fig, ax, sp: np.ndarray, log_at_samples: np.ndarray, xs, ys, cone_xy) -> None:
    """3000 samples' (x, y), coloured by their log-density."""
    shown = slice(0, 3000)
    sc = ax.scatter(sp[shown, 0], sp[shown, 1], c=log_at_samples[shown], s=2, cmap="viridis")
    ax.plot(*cone_xy, color="0.3", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    ax.set_title("3000 samples (x, y), colour: log d", fontsize=9)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    fig.colorbar(sc, ax=ax, shrink=0.8).ax.tick_params(labelsize=7)


def _figure(d: GraspDensity, sp: np.ndarray, log_at_samples: np.ndarray):
    """The Figure 3-like picture; also the fixed-orientation slice (values, seconds)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    res = 161
    xs = np.linspace(-0.06, 0.06, res)
    ys = np.linspace(0.0, 0.26, res)
    gx, gy = np.meshgrid(xs, ys)
    fig = Figure(figsize=(11, 7.5), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3)
    cone_xy = (
        np.concatenate([cone_radius(ys), -cone_radius(ys[::-1])]),
        np.concatenate([ys, ys[::-1]]),
    )
    _marginal_slices(axes, d, xs, ys, cone_xy)
    theta_1 = side_grasp_quaternions(np.array([math.pi / 2]))[0]  # approaching along -z
    t0 = time.perf_counter()
    fixed = d.evaluate(np.stack([gx, gy, np.zeros_like(gx)], -1), theta_1)
    t_slice = time.perf_counter() - t0
    _slice(
        axes[1, 1],
        fixed,
        (xs[0], xs[-1], ys[0], ys[-1]),
        "$d([(x, y, 0), \\theta_1])$, $\\theta_1$: top-down side grasp",
        "x (m)",
        "y (m)",
        cone_xy,
    )
    _samples_panel(fig, axes[1, 2], sp, log_at_samples, xs, ys, cone_xy)
    fig.suptitle(
        f"Grasp density of a cone: {len(d)} particles, bandwidths "
        f"{d.position_bandwidth * 1000:.0f} mm and {math.degrees(d.orientation_bandwidth):.0f}°",
        fontsize=11,
    )
    fig.tight_layout()
    return fig, fixed, t_slice


def run_demo(out: Path, seed: int) -> list[str]:
    """Build the cone density, sample and evaluate it, write `density.npz` and
    `density_slices.png` (slices of the orientation-marginal density d_lambda and one slice at a
    fixed orientation, as in Figure 3) into `out`; return the lines to print."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DensityError(f"cannot create demo folder {out}: {exc.strerror}") from exc
    rng = np.random.default_rng(seed)
    d = cone_density(rng)

    n_samples = 100_000
    t0 = time.perf_counter()
    sp, sq = d.sample(n_samples, rng)
    t_sample = time.perf_counter() - t0
    t0 = time.perf_counter()
    log_at_samples = d.log_evaluate(sp, sq)
    t_eval = time.perf_counter() - t0
    at_particles = d.evaluate(d.positions, d.quaternions)
    fig, fixed, t_slice = _figure(d, sp, log_at_samples)

    npz = d.save(out / "density.npz")
    png = out / "density_slices.png"
    try:
        fig.savefig(png)
    except OSError as exc:
        raise DensityError(f"cannot write {png}: {exc.strerror}") from exc
    return [
        f"density: {len(d)} side-grasp particles on a cone, kappa {d.kappa:.0f}, "
        f"peak kernel value {d.peak_kernel_value:.3g}, cutoff radius {d.cutoff_radius:.2f}",
        f"sampled {n_samples} grasps in {t_sample * 1e3:.0f} ms "
        f"({t_sample / n_samples * 1e6:.2f} µs per grasp)",
        f"log-density at the samples: mean {log_at_samples.mean():.2f}, "
        f"min {log_at_samples.min():.2f} ({t_eval * 1e3:.0f} ms for {n_samples} poses)",
        f"density at the particles: max {at_particles.max():.3g}, "
        f"median {np.median(at_particles):.3g}; fixed-orientation slice max {fixed.max():.3g} "
        f"({fixed.size} poses in {t_slice * 1e3:.0f} ms)",
        f"wrote {npz}",
        f"wrote {png}",
    ]
