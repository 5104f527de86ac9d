"""Grasp densities: weighted particles on SE(3) and their kernel density (paper, section 3.1).

A grasp is the pose of the gripper's TCP frame in the object frame: a position (3,) in metres and
a unit quaternion (4,) in (w, x, y, z) order. A density is a set of n particles
x_i = (mu_i, q_i) with weights w_i, and (eq. 1)

    d(x) = sum_i w_i K_i(x) / sum_i w_i,

with the SE(3) kernel of eqs. 2 and 3,

    K_i(p, q) = N(p; mu_i, s^2 I_3) * Theta(q; q_i, k),
    N(p; mu, s^2 I_3) = (2 pi s^2)^(-3/2) exp(-|p - mu|^2 / (2 s^2)),
    Theta(q; q_i, k) = (1/2) C4(k) (exp(k q_i.q) + exp(-k q_i.q)) = C4(k) cosh(k q_i.q),
    C4(k) = k / (4 pi^2 I1(k)),

where s is `position_bandwidth` (metres), C4 is the normalizing constant of the von Mises-Fisher
distribution on the 3-sphere S^3 (so Theta integrates to 1 over S^3 with its surface measure, of
total area 2 pi^2), and the concentration is k = 1 / (1 - cos(orientation_bandwidth / 2)), so
that a kernel falls to 1/e of its peak at a rotation of `orientation_bandwidth` radians.
Values of d are densities per m^3 per unit S^3-area.

The kernel is a pair of Gaussians in R^7. For unit vectors, exp(k a.q) = exp(k) exp(-k |a - q|^2/2),
so with the scaled coordinates z(p, q) = (p / s, sqrt(k) q) and the two signed centres
c_i^+- = (mu_i / s, +-sqrt(k) q_i),

    K_i(p, q) = B (exp(-|z - c_i^+|^2 / 2) + exp(-|z - c_i^-|^2 / 2)),
    B = (2 pi s^2)^(-3/2) C4(k) exp(k) / 2.

`evaluate` therefore sums B w_i exp(-D^2/2) over the 2n signed centres within a radius r of z,
found with a k-d tree (`graspexp.gaussian_sum`; see `GraspDensity.cutoff_radius` for the choice
of r and its error bound). C4, k and the sampler of Theta are in `graspexp.von_mises_fisher`.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from graspexp.errors import DensityError
from graspexp.gaussian_sum import GaussianSum, cutoff_for
from graspexp.von_mises_fisher import (
    kappa_from_bandwidth,
    log_orientation_normalizer,
    sample_von_mises_fisher_s3,
)

__all__ = [
    "CUTOFF_RELATIVE_ERROR",
    "FORMAT",
    "FORMAT_VERSION",
    "GraspDensity",
]

FORMAT = "graspexp.GraspDensity"
FORMAT_VERSION = 1
CUTOFF_RELATIVE_ERROR = 1e-3
"""Bound on |evaluate - exact sum|, as a fraction of (a lower bound of) the density's peak."""

_KNN_FALLBACK = 16
_MIN_QUAT_NORM = 1e-9


def _as_float_array(value, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DensityError(f"{name} must be numeric, got {type(value).__name__}") from exc
    return arr


def _check_finite(arr: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise DensityError(f"{name} must be finite; entry {tuple(int(i) for i in bad)} is not")


def _unit_quaternions(q: np.ndarray, name: str) -> np.ndarray:
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < _MIN_QUAT_NORM):
        bad = np.argwhere(norm[..., 0] < _MIN_QUAT_NORM)[0]
        raise DensityError(
            f"{name} must be non-zero quaternions; entry {tuple(int(i) for i in bad)} has norm "
            f"{float(norm[tuple(bad)][0]):.3g}"
        )
    # Rows already unit to rounding are kept bit for bit, so save/load round trips are exact.
    return np.where(np.abs(norm - 1.0) <= 1e-12, q, q / norm)


def _check_bandwidths(position_bandwidth, orientation_bandwidth) -> tuple[float, float]:
    try:
        s = float(position_bandwidth)
        a = float(orientation_bandwidth)
    except (TypeError, ValueError) as exc:
        raise DensityError("bandwidths must be numbers") from exc
    if not (math.isfinite(s) and s > 0.0):
        raise DensityError(f"position_bandwidth must be a positive length in metres, got {s!r}")
    if not (math.isfinite(a) and 0.0 < a <= math.pi):
        raise DensityError(
            f"orientation_bandwidth must be an angle in radians in (0, pi], got {a!r}"
        )
    return s, a


class GraspDensity:
    """A kernel density on SE(3) supported by weighted particles (eqs. 1 to 3 of the paper).

    positions (n, 3) in metres and quaternions (n, 4) (w, x, y, z; normalized here; q and -q are
    the same rotation) of the particles in the object frame; weights (n,) non-negative, not all
    zero, default uniform (stored normalized to sum 1). position_bandwidth: the standard
    deviation s of the position Gaussian per axis (metres, > 0); orientation_bandwidth: the
    rotation angle (radians, in (0, pi]) at which the orientation kernel falls to 1/e of its peak.
    Arrays are copied and read-only; a density never changes after construction.
    """

    def __init__(
        self,
        positions,
        quaternions,
        weights=None,
        *,
        position_bandwidth: float = 0.010,
        orientation_bandwidth: float = math.radians(5),
    ):
        p = _as_float_array(positions, "positions")
        q = _as_float_array(quaternions, "quaternions")
        if p.ndim != 2 or p.shape[1] != 3:
            raise DensityError(f"positions must have shape (n, 3), got {p.shape}")
        if q.ndim != 2 or q.shape[1] != 4:
            raise DensityError(f"quaternions must have shape (n, 4), got {q.shape}")
        n = p.shape[0]
        if n == 0:
            raise DensityError("a grasp density needs at least one particle, got 0")
        if q.shape[0] != n:
            raise DensityError(f"{n} positions but {q.shape[0]} quaternions")
        _check_finite(p, "positions")
        _check_finite(q, "quaternions")
        q = _unit_quaternions(q, "quaternions")
        if weights is None:
            w = np.full(n, 1.0 / n)
        else:
            w = _as_float_array(weights, "weights")
            if w.shape != (n,):
                raise DensityError(f"weights must have shape ({n},), got {w.shape}")
            _check_finite(w, "weights")
            if np.any(w < 0.0):
                raise DensityError(f"weights must be >= 0; weight {int(np.argmin(w))} is {w.min()}")
            total = w.sum()
            if not total > 0.0:
                raise DensityError("weights must not all be zero")
            if abs(total - 1.0) > 1e-12:  # already-normalized weights are kept bit for bit
                w = w / total
        s, a = _check_bandwidths(position_bandwidth, orientation_bandwidth)
        for arr in (p, q, w):
            arr.setflags(write=False)
        self._positions, self._quaternions, self._weights = p, q, w
        self._s, self._a = s, a
        self._kappa = kappa_from_bandwidth(a)
        self._log_b = (
            -1.5 * math.log(2.0 * math.pi * s * s)
            + log_orientation_normalizer(self._kappa)
            + self._kappa
            - math.log(2.0)
        )
        self._kernel_sum: GaussianSum | None = None
        self._cutoff: float | None = None
        self._peak_lower: float | None = None
        self._marginal_sum: GaussianSum | None = None
        self._marginal_cutoff: float | None = None
        self._cumulative = np.cumsum(w)  # sampling's inverse CDF

    # -- properties ---------------------------------------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """Particle positions (n, 3), metres."""
        return self._positions

    @property
    def quaternions(self) -> np.ndarray:
        """Particle orientations (n, 4), unit (w, x, y, z)."""
        return self._quaternions

    @property
    def weights(self) -> np.ndarray:
        """Particle weights (n,), summing to 1."""
        return self._weights

    @property
    def position_bandwidth(self) -> float:
        """Standard deviation s of the position kernel per axis, metres."""
        return self._s

    @property
    def orientation_bandwidth(self) -> float:
        """Rotation angle (radians) at which the orientation kernel is 1/e of its peak."""
        return self._a

    @property
    def kappa(self) -> float:
        """von Mises-Fisher concentration k = 1 / (1 - cos(orientation_bandwidth / 2))."""
        return self._kappa

    @property
    def peak_kernel_value(self) -> float:
        """K_i(x_i), the value of one (unweighted) kernel at its centre:
        (2 pi s^2)^(-3/2) C4(k) cosh(k) = B (1 + exp(-2k))."""
        return math.exp(self._log_b) * (1.0 + math.exp(-2.0 * self._kappa))

    def __len__(self) -> int:
        return self._positions.shape[0]

    def __repr__(self) -> str:
        return (
            f"GraspDensity(n={len(self)}, position_bandwidth={self._s:g} m, "
            f"orientation_bandwidth={math.degrees(self._a):g} deg)"
        )

    # -- evaluation ---------------------------------------------------------------------------

    def _scaled(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """z = (p / s, sqrt(k) q): (m, 3), (m, 4) -> (m, 7)."""
        z = np.empty((p.shape[0], 7))
        np.multiply(p, 1.0 / self._s, out=z[:, :3])
        np.multiply(q, math.sqrt(self._kappa), out=z[:, 3:])
        return z

    def _ensure_index(self) -> None:
        if self._kernel_sum is not None:
            return
        keep = np.flatnonzero(self._weights > 0.0)
        p, q, w = self._positions[keep], self._quaternions[keep], self._weights[keep]
        centres = np.vstack([self._scaled(p, q), self._scaled(p, -q)])
        kernel_sum = GaussianSum(centres, np.concatenate([w, w]))
        # A first radius from the trivial bound peak >= w_max B, then the final one from the
        # (truncated, hence still lower-bound) values of d at the particles.
        log_tol0 = math.log(CUTOFF_RELATIVE_ERROR * w.max()) + self._log_b
        r0 = cutoff_for(self._log_b, 2.0, log_tol0)
        at_particles = kernel_sum.truncated(self._scaled(p, q), r0)
        peak_lower = math.exp(self._log_b) * float(at_particles.max())
        self._peak_lower = peak_lower
        self._cutoff = self._radius_for(CUTOFF_RELATIVE_ERROR * peak_lower)
        self._kernel_sum = kernel_sum

    def _radius_for(self, tolerance: float) -> float:
        """Cutoff radius in the scaled space for an absolute error bound `tolerance`.

        Per particle, the squared distances to its two signed centres add to
        2|p - mu|^2/s^2 + 4k, and the farther one is >= 2k. Dropping every centre beyond r
        therefore loses at most B (exp(-r^2/2) + exp(-max(r^2, 2k)/2)) (the weights sum to 1):
        the first term for the nearer centres, the second for the antipodal ones.
        """
        log_b, k = self._log_b, self._kappa
        far = math.exp(log_b - k)
        if tolerance > far:
            r2 = 2.0 * (log_b - math.log(tolerance - far))
            if r2 <= 2.0 * k:
                return math.sqrt(max(r2, 0.0))
        return cutoff_for(log_b, 2.0, math.log(tolerance))

    @property
    def cutoff_radius(self) -> float:
        """Radius r, in the scaled space z = (p / s, sqrt(k) q), beyond which `evaluate` drops a
        signed kernel centre.

        Derivation. A centre at scaled distance D contributes B w_i exp(-D^2/2) <= B w_i e^(-r^2/2)
        when D > r. Per particle the two signed distances satisfy D+^2 + D-^2 = 2|p - mu|^2/s^2 +
        4k, so the antipodal one has D-^2 >= 2k (the cosh's far half). With sum_i w_i = 1, the
        dropped mass at any query is at most eps(r) = B (e^(-r^2/2) + e^(-max(r^2, 2k)/2)).
        The density's peak is at least P = max_i d(x_i) (evaluated with a first, safe radius from
        the bound P >= w_max B; truncation only lowers it, so P stays a lower bound), and r is
        the smallest radius with eps(r) <= CUTOFF_RELATIVE_ERROR * P. Hence
        |evaluate(x) - d(x)| <= 1e-3 * max d for every x, and evaluate never overestimates.
        """
        self._ensure_index()
        return self._cutoff

    @property
    def peak_lower_bound(self) -> float:
        """max_i d(x_i) (truncated), a lower bound of the density's peak value."""
        self._ensure_index()
        return self._peak_lower

    def _query(self, positions, quaternions) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
        p = _as_float_array(positions, "query positions")
        q = _as_float_array(quaternions, "query quaternions")
        if p.ndim == 0 or p.shape[-1] != 3:
            raise DensityError(f"query positions must have shape (..., 3), got {p.shape}")
        if q.ndim == 0 or q.shape[-1] != 4:
            raise DensityError(f"query quaternions must have shape (..., 4), got {q.shape}")
        try:
            shape = np.broadcast_shapes(p.shape[:-1], q.shape[:-1])
        except ValueError as exc:
            raise DensityError(
                f"query positions {p.shape} and quaternions {q.shape} do not broadcast"
            ) from exc
        _check_finite(p, "query positions")
        _check_finite(q, "query quaternions")
        q = _unit_quaternions(q, "query quaternions")
        p = np.broadcast_to(p, (*shape, 3)).reshape(-1, 3)
        q = np.broadcast_to(q, (*shape, 4)).reshape(-1, 4)
        return p, q, shape

    @staticmethod
    def _shaped(values: np.ndarray, shape: tuple[int, ...]):
        return float(values[0]) if shape == () else values.reshape(shape)

    def evaluate(self, positions, quaternions):
        """d(x) at query poses: positions (..., 3) metres, quaternions (..., 4) (normalized here),
        broadcast over leading axes -> (...,); a float for a single pose.

        Exact up to the cutoff (see `cutoff_radius`): 0 <= d(x) - evaluate(x) <= 1e-3 * max d.
        Costs a k-d tree search per query, not a pass over all particles.
        """
        p, q, shape = self._query(positions, quaternions)
        self._ensure_index()
        sums = self._kernel_sum.truncated(self._scaled(p, q), self._cutoff)
        return self._shaped(math.exp(self._log_b) * sums, shape)

    def log_evaluate(self, positions, quaternions):
        """log d(x) at query poses, shapes as in `evaluate`; finite everywhere.

        With P the peak lower bound and the truncated sums S1 (cutoff error <= 1e-3 P, the
        radius of `evaluate`) and S2 (a wider radius, error <= 1e-9 P):
        - where S1 >= 0.1 P, log S1; where not but S2 >= 1e-7 P, log S2 (relative error of the
          density <= 1% in both cases, as S >= 100 times its error bound);
        - elsewhere (far from every particle) the larger of log S2 and the log-sum-exp over the
          16 nearest signed kernel centres, whatever their distance, so it stays finite. Both
          are sums over subsets of the kernels, so the result never exceeds log d(x); the
          16-nearest sum misses at most 2 B exp(-D16^2/2), D16 the 16th-nearest scaled distance.
        """
        p, q, shape = self._query(positions, quaternions)
        self._ensure_index()
        z = self._scaled(p, q)
        out = np.empty(z.shape[0])
        rows = np.arange(z.shape[0])
        sums = np.zeros(0)
        for level in (0, 1):
            tol = CUTOFF_RELATIVE_ERROR * (1e-6**level) * self._peak_lower
            radius = self._cutoff if level == 0 else self._radius_for(tol)
            sums = self._kernel_sum.truncated(z[rows], radius)
            good = sums >= 100.0 * tol * math.exp(-self._log_b)
            out[rows[good]] = np.log(sums[good])
            rows, sums = rows[~good], sums[~good]
        if rows.size:
            with np.errstate(divide="ignore"):
                low = np.log(sums)
            out[rows] = np.maximum(low, self._kernel_sum.log_nearest(z[rows], _KNN_FALLBACK))
        return self._shaped(out + self._log_b, shape)

    def evaluate_position_marginal(self, positions):
        """The orientation-marginal density d_lambda(p) = int_{S^3} d(p, q) dq
        = sum_i w_i N(p; mu_i, s^2 I) (per m^3) at positions (..., 3) -> (...,).

        Truncated like `evaluate`: the error is at most 1e-3 of a lower bound of its peak.
        """
        p = _as_float_array(positions, "query positions")
        if p.ndim == 0 or p.shape[-1] != 3:
            raise DensityError(f"query positions must have shape (..., 3), got {p.shape}")
        _check_finite(p, "query positions")
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        log_a = -1.5 * math.log(2.0 * math.pi * self._s**2)
        if self._marginal_sum is None:
            keep = np.flatnonzero(self._weights > 0.0)
            centres = self._positions[keep] / self._s
            w = self._weights[keep]
            msum = GaussianSum(centres, w)
            r0 = cutoff_for(0.0, 1.0, math.log(CUTOFF_RELATIVE_ERROR * w.max()))
            peak = float(msum.truncated(centres, r0).max())
            self._marginal_cutoff = cutoff_for(0.0, 1.0, math.log(CUTOFF_RELATIVE_ERROR * peak))
            self._marginal_sum = msum
        sums = self._marginal_sum.truncated(p / self._s, self._marginal_cutoff)
        return self._shaped(math.exp(log_a) * sums, shape)

    # -- sampling -----------------------------------------------------------------------------

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """n grasps drawn from d: positions (n, 3) metres, quaternions (n, 4) unit.

        A particle is chosen with probability w_i (inverse CDF on the cumulative weights), then
        its kernel is simulated: position mu_i + s * N(0, I3), orientation from the von
        Mises-Fisher distribution around q_i (Wood's sampler) with a random sign, i.e. from
        the antipodal pair of eq. 3.
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer):
            raise DensityError(f"number of samples must be an integer, got {n!r}")
        if n < 0:
            raise DensityError(f"number of samples must be >= 0, got {n}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        n = int(n)
        cum = self._cumulative
        idx = np.searchsorted(cum, rng.random(n) * cum[-1], side="right")
        np.minimum(idx, len(self) - 1, out=idx)
        pos = self._positions[idx] + self._s * rng.standard_normal((n, 3))
        quat = sample_von_mises_fisher_s3(
            self._quaternions[idx], self._kappa, rng, random_sign=True
        )
        return pos, quat

    # -- learning -----------------------------------------------------------------------------

    @classmethod
    def importance_weighted(
        cls,
        positions,
        quaternions,
        proposal: GraspDensity,
        c: float | None = None,
        *,
        position_bandwidth: float | None = None,
        orientation_bandwidth: float | None = None,
    ) -> GraspDensity:
        """The empirical density of grasps x_i drawn from `proposal` h (eqs. 14, 15).

        Each grasp gets the importance weight 1 / (h(x_i) + C). By default
        C = proposal.peak_kernel_value / len(proposal) (the paper's choice); c = 0.0 gives the
        uniform pose prior, weights 1 / h(x_i) (computed from log_evaluate, so finite).
        Bandwidths are the proposal's unless given.
        """
        if not isinstance(proposal, GraspDensity):
            raise DensityError(f"proposal must be a GraspDensity, got {type(proposal).__name__}")
        if c is None:
            c = proposal.peak_kernel_value / len(proposal)
        try:
            c = float(c)
        except (TypeError, ValueError) as exc:
            raise DensityError(f"C must be a number, got {c!r}") from exc
        if not (math.isfinite(c) and c >= 0.0):
            raise DensityError(f"C must be finite and >= 0, got {c!r}")
        p = _as_float_array(positions, "grasp positions")
        q = _as_float_array(quaternions, "grasp quaternions")
        if p.ndim != 2 or p.shape[1] != 3 or q.ndim != 2 or q.shape[1] != 4:
            raise DensityError(
                f"grasps must be positions (n, 3) and quaternions (n, 4), got {p.shape}, {q.shape}"
            )
        if p.shape[0] == 0:
            raise DensityError("importance_weighted needs at least one grasp, got 0")
        if c > 0.0:
            weights = 1.0 / (proposal.evaluate(p, q) + c)
        else:
            log_w = -proposal.log_evaluate(p, q)
            weights = np.exp(log_w - log_w.max())
        return cls(
            p,
            q,
            weights,
            position_bandwidth=(
                proposal.position_bandwidth if position_bandwidth is None else position_bandwidth
            ),
            orientation_bandwidth=(
                proposal.orientation_bandwidth
                if orientation_bandwidth is None
                else orientation_bandwidth
            ),
        )

    # -- files --------------------------------------------------------------------------------

    def save(self, path) -> Path:
        """Write the density to one .npz file at `path` (exactly that name), atomically: a
        format marker and version, the particles, the weights and the bandwidths."""
        path = Path(path)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
        except OSError as exc:
            raise DensityError(f"cannot write density file {path}: {exc.strerror}") from exc
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(
                    f,
                    format=np.array(FORMAT),
                    version=np.array(FORMAT_VERSION),
                    positions=self._positions,
                    quaternions=self._quaternions,
                    weights=self._weights,
                    position_bandwidth=np.array(self._s),
                    orientation_bandwidth=np.array(self._a),
                )
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path) -> GraspDensity:
        """Read a density written by `save`. A missing, damaged, truncated or foreign file, or
        one of another format version, raises DensityError naming the file."""
        path = Path(path)
        names = (
            "positions",
            "quaternions",
            "weights",
            "position_bandwidth",
            "orientation_bandwidth",
        )
        if not path.exists():
            raise DensityError(f"{path}: no such density file")
        if path.is_dir():
            raise DensityError(f"{path}: is a directory, not a density file")
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as exc:  # any unreadable content is the file's fault
            raise DensityError(f"{path}: damaged or not a density file ({exc})") from exc
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise DensityError(f"{path}: not a graspexp grasp density file (a bare array)")
        try:
            with data:
                if "format" not in data.files or str(data["format"][()]) != FORMAT:
                    raise DensityError(f"{path}: not a graspexp grasp density file")
                version = int(data["version"][()]) if "version" in data.files else None
                if version != FORMAT_VERSION:
                    raise DensityError(
                        f"{path}: density format version {version}, expected {FORMAT_VERSION}"
                    )
                missing = [k for k in names if k not in data.files]
                if missing:
                    raise DensityError(f"{path}: density file lacks {', '.join(missing)}")
                arrays = {k: data[k] for k in names}
        except DensityError:
            raise
        except Exception as exc:  # truncated members, bad dtypes, zip errors
            raise DensityError(f"{path}: damaged density file ({exc})") from exc
        try:
            return cls(
                arrays["positions"],
                arrays["quaternions"],
                arrays["weights"],
                position_bandwidth=arrays["position_bandwidth"][()],
                orientation_bandwidth=arrays["orientation_bandwidth"][()],
            )
        except DensityError as exc:
            raise DensityError(f"{path}: invalid density: {exc}") from exc
