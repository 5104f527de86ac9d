"""The von Mises-Fisher distribution on the 3-sphere S^3 of unit quaternions (paper, eq. 3).

For a unit mean direction mu (4,) and a concentration k > 0 the density, with respect to the
surface measure of S^3 (total area 2 pi^2), is

    f(q; mu, k) = C4(k) exp(k mu.q),    C4(k) = k / (4 pi^2 I1(k)),

with I1 the modified Bessel function of the first kind. Quaternions q and -q are the same
rotation, so the orientation kernel of a grasp density is the antipodal pair
Theta(q; mu, k) = (1/2) C4(k) (exp(k mu.q) + exp(-k mu.q)) = C4(k) cosh(k mu.q)
(see `graspexp.density`). Quaternions are (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ive

__all__ = [
    "kappa_from_bandwidth",
    "log_orientation_normalizer",
    "sample_von_mises_fisher_s3",
]


def kappa_from_bandwidth(orientation_bandwidth: float) -> float:
    """von Mises-Fisher concentration k = 1 / (1 - cos(bandwidth / 2)), bandwidth in radians.

    1 - cos(a/2) is computed as 2 sin^2(a/4), which keeps its precision for small angles.
    """
    return 1.0 / (2.0 * math.sin(orientation_bandwidth / 4.0) ** 2)


def log_orientation_normalizer(kappa: float) -> float:
    """log C4(k) = log(k / (4 pi^2 I1(k))), computed with the scaled Bessel function
    ive(1, k) = I1(k) exp(-k), so it stays finite for any k > 0."""
    return math.log(kappa) - math.log(4.0 * math.pi**2) - math.log(ive(1, kappa)) - kappa


def sample_von_mises_fisher_s3(
    mu: np.ndarray, kappa: float, rng: np.random.Generator, *, random_sign: bool = False
) -> np.ndarray:
    """Samples (n, 4) of the von Mises-Fisher distribution on S^3, one around each row of mu.

    mu (n, 4): unit mean directions (quaternions, (w, x, y, z)); kappa > 0: concentration.
    Wood's (1994) rejection sampler for the component t = mu.x, with dimension m = 4:
    b = 3 / (2k + sqrt(4k^2 + 9)), x0 = (1 - b)/(1 + b), c = k x0 + 3 log(1 - x0^2);
    draw Z ~ Beta(3/2, 3/2), U ~ U(0, 1), t = (1 - (1 + b)Z) / (1 - (1 - b)Z), and accept when
    k t + 3 log(1 - x0 t) - c >= log U. The rest of x is sqrt(1 - t^2) times a uniform unit vector
    orthogonal to mu: drawn around the identity quaternion (1, 0, 0, 0) and carried onto mu by
    left multiplication with mu, an isometry of R^4 that maps 1 to mu (so mu.(mu x) = x_w).
    1 - t, 1 + t and 1 - x0 t are formed as exact ratios, so a large k loses no precision.
    With random_sign, each sample is negated with probability 1/2: a draw from the antipodal
    pair Theta of eq. 3 instead of from one von Mises-Fisher distribution.
    """
    mu = np.asarray(mu, dtype=float)
    n = mu.shape[0]
    b = 3.0 / (2.0 * kappa + math.sqrt(4.0 * kappa * kappa + 9.0))
    x0 = (1.0 - b) / (1.0 + b)
    c = kappa * x0 + 3.0 * (math.log(4.0 * b) - 2.0 * math.log1p(b))
    t = np.empty(n)
    sin_t = np.empty(n)
    filled = 0
    while filled < n:
        todo = n - filled
        m = int(todo * 1.1) + 16
        z = rng.beta(1.5, 1.5, m)
        log_u = np.log(rng.random(m))
        denom = 1.0 - (1.0 - b) * z
        tt = (1.0 - (1.0 + b) * z) / denom
        log_1m_x0t = math.log(2.0 * b) - math.log1p(b) - np.log(denom)
        ok = np.flatnonzero(kappa * tt + 3.0 * log_1m_x0t - c >= log_u)[:todo]
        t[filled : filled + ok.size] = tt[ok]
        sin_t[filled : filled + ok.size] = 2.0 * np.sqrt(b * z[ok] * (1.0 - z[ok])) / denom[ok]
        filled += ok.size
    if random_sign:
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        t *= sign
        sin_t *= sign
    vz = rng.uniform(-1.0, 1.0, n)
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    rho = np.sqrt(1.0 - vz * vz)
    rho *= sin_t
    vx = rho * np.cos(phi)
    vy = rho * np.sin(phi)
    vz *= sin_t
    # mu (x) (t, vx, vy, vz), the Hamilton product written out.
    aw, ax, ay, az = mu[:, 0], mu[:, 1], mu[:, 2], mu[:, 3]
    out = np.empty((n, 4))
    out[:, 0] = aw * t - ax * vx - ay * vy - az * vz
    out[:, 1] = aw * vx + ax * t + ay * vz - az * vy
    out[:, 2] = aw * vy - ax * vz + ay * t + az * vx
    out[:, 3] = aw * vz + ax * vy - ay * vx + az * t
    return out
