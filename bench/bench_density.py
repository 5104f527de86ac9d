"""GraspDensity.evaluate against the dense sum, and the cost of sampling.

Workload (issue 2): 500 particles spread like an initial density from visual edges (on the 12
edges of a 0.2 x 0.1 x 0.05 m box, fingers closing across the edge, the rotation about the
edge uniform, as in section 4.3 of the paper), 100,000 query poses (half drawn from the density,
half uniform in a box 3 cm larger than the object with uniform rotations). Targets: evaluate at
least 10x faster than the dense sum, sampling at most 1 µs per grasp.
"""

from __future__ import annotations

import math
import time

import numpy as np

from graspexp.density import GraspDensity
from graspexp.se3 import matrix_to_quat, random_quaternions

N_PARTICLES = 500
N_QUERIES = 100_000
N_SAMPLES = 1_000_000
BOX = np.array([0.2, 0.1, 0.05])  # m


def edge_density(rng: np.random.Generator, n: int = N_PARTICLES) -> GraspDensity:
    """n edge grasps on the box [0, BOX]: TCP on an edge, +x along it, approach uniform about it."""
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)]) * BOX
    edges = [
        (a, b) for a in range(8) for b in range(a + 1, 8) if np.sum(corners[a] != corners[b]) == 1
    ]
    lengths = np.array([np.linalg.norm(corners[b] - corners[a]) for a, b in edges])
    which = rng.choice(len(edges), n, p=lengths / lengths.sum())
    start = corners[[edges[e][0] for e in which]]
    end = corners[[edges[e][1] for e in which]]
    positions = start + rng.random((n, 1)) * (end - start)
    x = (end - start) / np.linalg.norm(end - start, axis=1, keepdims=True)
    helper = np.where(np.abs(x[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(x, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(x, u)
    alpha = rng.uniform(0, 2 * math.pi, (n, 1))
    z = np.cos(alpha) * u + np.sin(alpha) * v
    y = np.cross(z, x)
    return GraspDensity(positions, matrix_to_quat(np.stack([x, y, z], axis=-1)))


def dense_evaluate(d: GraspDensity, p: np.ndarray, q: np.ndarray, chunk: int = 2000):
    """The same sum, every query against every particle, in chunks of `chunk` queries: (m,)."""
    s, k = d.position_bandwidth, d.kappa
    mp, mq, w = d.positions / s, d.quaternions, d.weights
    mp2 = np.sum(mp * mp, axis=1)
    log_b = math.log(d.peak_kernel_value) - math.log1p(math.exp(-2 * k))
    out = np.empty(len(p))
    for a in range(0, len(p), chunk):
        pc = p[a : a + chunk] / s
        d2 = np.sum(pc * pc, axis=1)[:, None] + mp2[None, :] - 2.0 * (pc @ mp.T)
        t = np.abs(q[a : a + chunk] @ mq.T)
        # B (exp(-D+^2/2) + exp(-D-^2/2)) = B exp(-d2/2 - k(1 - |t|)) (1 + exp(-2k|t|)).
        # Exponents are clamped at -700 (adds < 1e-300 per term): exp is ~20x slower when its
        # result underflows, and a fair baseline should not pay for that.
        near = np.exp(np.maximum(-0.5 * d2 - k * (1.0 - t), -700.0))
        far = np.exp(np.maximum(-2.0 * k * t, -700.0))
        out[a : a + chunk] = ((near * (1.0 + far)) @ w) * math.exp(log_b)
    return out


def _best(f, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(20240601)
    d = edge_density(rng)
    half = N_QUERIES // 2
    sp, sq = d.sample(half, rng)
    lo, hi = -0.03, BOX + 0.03
    up = rng.uniform(lo, hi, (N_QUERIES - half, 3))
    uq = random_quaternions(N_QUERIES - half, rng)
    p, q = np.vstack([sp, up]), np.vstack([sq, uq])

    t0 = time.perf_counter()
    radius = d.cutoff_radius  # builds the k-d tree once
    t_index = time.perf_counter() - t0
    fast = d.evaluate(p, q)
    dense = dense_evaluate(d, p, q)
    # Alternate the two so that both see the same machine load; keep the best of each.
    t_fast = t_dense = math.inf
    for _ in range(3):
        t_fast = min(t_fast, _best(lambda: d.evaluate(p, q), repeat=1))
        t_dense = min(t_dense, _best(lambda: dense_evaluate(d, p, q), repeat=1))
    t_log = _best(lambda: d.log_evaluate(p, q), repeat=1)
    peak = max(float(dense.max()), d.peak_lower_bound)
    err = float(np.max(np.abs(fast - dense))) / peak

    d.sample(1000, rng)
    t_sample = _best(lambda: d.sample(N_SAMPLES, rng))
    us = t_sample / N_SAMPLES * 1e6
    ratio = t_dense / t_fast

    print(
        f"   {N_PARTICLES} particles on the edges of a {BOX[0]:.2f} m box, {N_QUERIES} queries "
        f"(half sampled, half uniform); cutoff radius {radius:.2f}, index {t_index * 1e3:.0f} ms"
    )
    print(
        f"   evaluate       {t_fast * 1e3:8.1f} ms   ({t_fast / N_QUERIES * 1e6:.2f} µs/query; "
        "best of 3, alternating with the dense sum)"
    )
    print(f"   dense sum      {t_dense * 1e3:8.1f} ms   ratio {ratio:.1f}x (target >= 10x)")
    print(f"   log_evaluate   {t_log * 1e3:8.1f} ms")
    print(f"   max |evaluate - dense| / peak = {err:.2e} (bound {1e-3:.0e})")
    print(f"   sample         {us:8.3f} µs/grasp for {N_SAMPLES} grasps (target <= 1 µs)")
    verdict = "met" if ratio >= 10 and us <= 1.0 and err < 1e-3 else "NOT met"
    print(f"   targets {verdict}")


if __name__ == "__main__":
    main()
