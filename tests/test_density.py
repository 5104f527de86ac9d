"""GraspDensity against slow exact references, invariances, sampler statistics, I/O, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, stats
from scipy.special import ive, logsumexp

from graspexp.density import CUTOFF_RELATIVE_ERROR, FORMAT_VERSION, GraspDensity
from graspexp.errors import DensityError
from graspexp.se3 import axis_angle_to_quat, quat_mul, random_quaternions
from graspexp.von_mises_fisher import kappa_from_bandwidth

# -- slow references, written from eqs. 1 to 3 and independent of the k-d tree ---------------


def exact_log_kernels(d: GraspDensity, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """log(w_i K_i(x_j)) (m, n), one particle at a time: log N + log C4 + log cosh(k mu.q)."""
    s, k = d.position_bandwidth, d.kappa
    log_c4 = math.log(k) - math.log(4 * math.pi**2) - (math.log(ive(1, k)) + k)
    out = np.empty((len(p), len(d)))
    for i in range(len(d)):
        sq = np.sum((p - d.positions[i]) ** 2, axis=1)
        log_n = -1.5 * math.log(2 * math.pi * s * s) - sq / (2 * s * s)
        t = q @ d.quaternions[i]
        log_cosh = np.logaddexp(k * t, -k * t) - math.log(2)
        with np.errstate(divide="ignore"):
            out[:, i] = math.log(d.weights[i]) + log_n + log_c4 + log_cosh
    return out


def exact(d: GraspDensity, p, q) -> np.ndarray:
    return np.exp(exact_log_kernels(d, np.atleast_2d(p), np.atleast_2d(q))).sum(axis=1)


def exact_log(d: GraspDensity, p, q) -> np.ndarray:
    return logsumexp(exact_log_kernels(d, np.atleast_2d(p), np.atleast_2d(q)), axis=1)


def clustered_density(rng, n=150, orientation_bandwidth=math.radians(5), weights=True):
    """Particles in a few tight clusters (so kernels overlap) plus scattered ones."""
    centres = rng.uniform(-0.05, 0.05, (5, 3))
    base = random_quaternions(5, rng)
    which = rng.integers(0, 5, n)
    p = centres[which] + 0.008 * rng.standard_normal((n, 3))
    q = quat_mul(base[which], axis_angle_to_quat(rng.standard_normal((n, 3)), 0.1 * rng.random(n)))
    q[::3] = random_quaternions(len(q[::3]), rng)
    q[1::2] *= -1.0
    w = rng.uniform(0.1, 2.0, n) if weights else None
    return GraspDensity(p, q, w, orientation_bandwidth=orientation_bandwidth)


def query_poses(d: GraspDensity, rng, m=400):
    """Random poses in the box, poses near particles, exactly at them and near their antipodes."""
    lo, hi = d.positions.min(0) - 0.03, d.positions.max(0) + 0.03
    p_rand, q_rand = rng.uniform(lo, hi, (m, 3)), random_quaternions(m, rng)
    p_near, q_near = d.sample(m, rng)
    i = rng.integers(0, len(d), m)
    tilt = axis_angle_to_quat(rng.standard_normal((m, 3)), 0.02 * rng.random(m))
    p_anti = d.positions[i] + 0.005 * rng.standard_normal((m, 3))
    q_anti = -quat_mul(d.quaternions[i], tilt)
    p = np.vstack([p_rand, p_near, d.positions, p_anti])
    q = np.vstack([q_rand, q_near, d.quaternions, q_anti])
    return p, q


def blocks(d: GraspDensity, m=400) -> dict[str, slice]:
    """Where each kind of pose lies in the output of query_poses(d, rng, m)."""
    n = len(d)
    return {
        "random": slice(0, m),
        "near": slice(m, 2 * m),
        "particles": slice(2 * m, 2 * m + n),
        "antipodes": slice(2 * m + n, 3 * m + n),
    }


# -- the orientation kernel --------------------------------------------------------------------


def test_kappa_falls_to_one_over_e_at_the_bandwidth():
    a = math.radians(5)
    k = kappa_from_bandwidth(a)
    assert k == pytest.approx(1 / (1 - math.cos(a / 2)), rel=1e-12)
    d = GraspDensity([[0, 0, 0]], [[1, 0, 0, 0]], orientation_bandwidth=a)
    q_rot = axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), a)
    ratio = d.evaluate([0, 0, 0], q_rot) / d.evaluate([0, 0, 0], [1, 0, 0, 0])
    assert ratio == pytest.approx(math.exp(-1), rel=1e-3)  # the antipode term is ~e^-2k


def test_peak_kernel_value_is_a_single_kernel_at_its_centre():
    for a in (math.radians(5), math.pi):
        d = GraspDensity([[0.1, 0.2, 0.3]], [[0, 1, 0, 0]], orientation_bandwidth=a)
        assert d.peak_kernel_value == pytest.approx(
            exact(d, d.positions, d.quaternions)[0], rel=1e-12
        )
        assert d.evaluate(d.positions[0], d.quaternions[0]) == pytest.approx(
            d.peak_kernel_value, rel=1e-12
        )


# -- evaluate against the dense sum --------------------------------------------------------------


@pytest.mark.parametrize("bandwidth", [math.radians(5), math.radians(40), math.pi])
def test_evaluate_matches_exact_sum_within_cutoff_error(bandwidth):
    rng = np.random.default_rng(1)
    d = clustered_density(rng, orientation_bandwidth=bandwidth)
    p, q = query_poses(d, rng)
    approx = d.evaluate(p, q)
    ref = exact(d, p, q)
    b = blocks(d)
    peak = max(ref.max(), d.peak_lower_bound)
    assert d.peak_lower_bound <= ref[b["particles"]].max() * (1 + 1e-12)
    assert np.max(np.abs(approx - ref)) < CUTOFF_RELATIVE_ERROR * peak
    assert np.all(approx <= ref + 1e-12 * peak)  # truncation only drops terms
    # Poses near the antipode of a particle are as dense as near the particle itself.
    anti = b["antipodes"]
    near = ref[anti] > 1e-3 * peak
    assert near.mean() > 0.5
    assert np.allclose(approx[anti][near], ref[anti][near], rtol=1e-2)


@pytest.mark.parametrize("n, crowd", [(80, 16), (400, 128)])
def test_evaluate_in_a_crowd_of_kernels(n, crowd):
    # More kernels within the cutoff than the first nearest-neighbour pass returns (16), and
    # than the second (128), which leaves the dual-tree search.
    rng = np.random.default_rng(12)
    p = 0.002 * rng.standard_normal((n, 3))
    q = quat_mul(
        [0.0, 0.6, 0.8, 0.0], axis_angle_to_quat(rng.standard_normal((n, 3)), 0.02 * rng.random(n))
    )
    d = GraspDensity(p, q * np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None], rng.random(n))
    xp, xq = d.sample(300, rng)
    approx, ref = d.evaluate(xp, xq), exact(d, xp, xq)
    assert np.max(np.abs(approx - ref)) < CUTOFF_RELATIVE_ERROR * ref.max()
    # Exactly the documented truncated sum: every signed centre (mu/s, +-sqrt(k) q) within
    # cutoff_radius of (x/s, sqrt(k) x_q), each once, times B = K(centre) / (1 + e^-2k).
    s, k = d.position_bandwidth, d.kappa
    z = np.hstack([xp / s, math.sqrt(k) * xq / np.linalg.norm(xq, axis=1, keepdims=True)])
    c = np.vstack([np.hstack([p / s, sk * d.quaternions]) for sk in (math.sqrt(k), -math.sqrt(k))])
    dist2 = ((z[:, None, :] - c[None]) ** 2).sum(-1)
    within = dist2 <= d.cutoff_radius**2
    assert within.sum(1).max() > crowd
    b = d.peak_kernel_value / (1 + math.exp(-2 * k))
    brute = b * (np.tile(d.weights, 2) * np.exp(-0.5 * dist2) * within).sum(1)
    assert np.allclose(approx, brute, rtol=1e-9)


def test_evaluate_single_pose_and_broadcasting():
    rng = np.random.default_rng(2)
    d = clustered_density(rng, n=40)
    value = d.evaluate(d.positions[0], d.quaternions[0])
    assert isinstance(value, float)
    assert value == pytest.approx(exact(d, d.positions[:1], d.quaternions[:1])[0], rel=1e-6)
    grid = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 7), np.linspace(-0.05, 0.05, 5)), -1)
    grid = np.concatenate([grid, np.zeros((*grid.shape[:2], 1))], axis=-1)  # (5, 7, 3)
    vals = d.evaluate(grid, d.quaternions[0])
    assert vals.shape == (5, 7)
    ref = exact(d, grid.reshape(-1, 3), np.tile(d.quaternions[0], (35, 1))).reshape(5, 7)
    assert np.max(np.abs(vals - ref)) < CUTOFF_RELATIVE_ERROR * d.peak_lower_bound


def test_log_evaluate_near_and_far():
    rng = np.random.default_rng(3)
    d = clustered_density(rng, n=60)
    p, q = d.sample(200, rng)
    assert np.allclose(d.log_evaluate(p, q), np.log(exact(d, p, q)), atol=1e-2)
    far_p = np.array([[1.0, -2.0, 0.5], [0.3, 0.0, 0.0], [40.0, 0.0, 0.0]])
    far_q = random_quaternions(3, rng)
    assert np.all(d.evaluate(far_p, far_q) == 0.0)
    logs = d.log_evaluate(far_p, far_q)
    assert np.all(np.isfinite(logs))
    ref = exact_log(d, far_p, far_q)
    assert np.all(logs <= ref + 1e-9)
    assert np.allclose(logs, ref, atol=1e-6)


def test_position_marginal_is_the_orientation_integral():
    rng = np.random.default_rng(4)
    d = clustered_density(rng, n=30, orientation_bandwidth=math.pi)  # k = 1: MC-friendly
    p = d.positions[:3] + 0.004
    marg = d.evaluate_position_marginal(p)
    s = d.position_bandwidth
    sq = ((p[:, None, :] - d.positions[None]) ** 2).sum(-1)
    ref = (d.weights * np.exp(-sq / (2 * s * s))).sum(1) / (2 * math.pi * s * s) ** 1.5
    assert np.allclose(marg, ref, rtol=1e-3)
    q = random_quaternions(20_000, rng)
    for j in range(3):
        vals = 2 * math.pi**2 * d.evaluate(np.broadcast_to(p[j], (len(q), 3)), q)
        assert abs(vals.mean() - marg[j]) < 5 * vals.std() / math.sqrt(len(q))


# -- invariances ----------------------------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_quaternion_sign_invariance(seed):
    rng = np.random.default_rng(seed)
    d = clustered_density(rng, n=30)
    flips = np.where(rng.random(len(d)) < 0.5, -1.0, 1.0)[:, None]
    d2 = GraspDensity(d.positions, d.quaternions * flips, d.weights)
    p, q = d.sample(50, rng)
    qflip = q * np.where(rng.random(len(q)) < 0.5, -1.0, 1.0)[:, None]
    v = d.evaluate(p, q)
    assert np.allclose(d2.evaluate(p, q), v, rtol=1e-9, atol=0)
    assert np.allclose(d.evaluate(p, qflip), v, rtol=1e-9, atol=0)
    assert np.allclose(d.log_evaluate(p, -q), d.log_evaluate(p, q), rtol=1e-12)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-6, 1e6))
def test_scaling_weights_changes_nothing(seed, scale):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.0, 3.0, 25)
    p, q = rng.uniform(-0.03, 0.03, (25, 3)), random_quaternions(25, rng)
    a, b = GraspDensity(p, q, w), GraspDensity(p, q, scale * w)
    assert np.allclose(a.weights, b.weights, rtol=1e-12)
    assert a.weights.sum() == pytest.approx(1.0)
    xp, xq = a.sample(30, rng)
    assert np.allclose(a.evaluate(xp, xq), b.evaluate(xp, xq), rtol=1e-9)


def test_integer_weights_equal_repeated_particles():
    rng = np.random.default_rng(5)
    p, q = rng.uniform(-0.02, 0.02, (8, 3)), random_quaternions(8, rng)
    counts = np.array([1, 3, 0, 2, 5, 1, 1, 4])
    weighted = GraspDensity(p, q, counts)
    repeated = GraspDensity(np.repeat(p, counts, 0), np.repeat(q, counts, 0))
    xp, xq = query_poses(weighted, rng, m=100)
    assert np.allclose(weighted.evaluate(xp, xq), repeated.evaluate(xp, xq), rtol=1e-9, atol=0)
    assert np.allclose(weighted.log_evaluate(xp, xq), repeated.log_evaluate(xp, xq), atol=1e-9)


# -- sampling -------------------------------------------------------------------------------------


def test_sampled_position_spread_equals_bandwidth():
    rng = np.random.default_rng(6)
    mu = np.array([0.4, -0.1, 0.05])
    d = GraspDensity([mu], [[1, 0, 0, 0]], position_bandwidth=0.02)
    p, q = d.sample(200_000, rng)
    assert p.shape == (200_000, 3) and q.shape == (200_000, 4)
    se_std = 0.02 / math.sqrt(2 * len(p))
    assert np.all(np.abs(p.std(axis=0) - 0.02) < 5 * se_std)
    assert np.all(np.abs(p.mean(axis=0) - mu) < 5 * 0.02 / math.sqrt(len(p)))
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("bandwidth", [math.radians(5), math.radians(60), math.pi])
def test_sampled_orientations_follow_von_mises_fisher(bandwidth):
    rng = np.random.default_rng(7)
    mu = axis_angle_to_quat(np.array([1.0, 2.0, -1.0]), 2.0)
    d = GraspDensity([[0, 0, 0]], [mu], orientation_bandwidth=bandwidth)
    k = d.kappa
    _, q = d.sample(200_000, rng)
    t = q @ mu
    assert 0.4 < np.mean(t > 0) < 0.6  # random sign
    a = np.abs(t)
    # E|mu.q| under density ∝ e^{kt} sqrt(1 - t^2) on [-1, 1]; = I2(k)/I1(k) when k is large.
    dens = lambda x: math.exp(k * (x - 1)) * math.sqrt(1 - x * x)  # noqa: E731
    z = integrate.quad(dens, -1, 1, points=[0])[0]
    mean_abs = integrate.quad(lambda x: abs(x) * dens(x), -1, 1, points=[0])[0] / z
    if k > 100:
        assert mean_abs == pytest.approx(ive(2, k) / ive(1, k), rel=1e-8)
    assert abs(a.mean() - mean_abs) < 5 * a.std() / math.sqrt(len(a))
    # In mu's frame (conj(mu) x q, signed to the near side) the w part is |mu.q|.
    u = quat_mul(np.array([mu[0], -mu[1], -mu[2], -mu[3]]), q * np.sign(t)[:, None])
    assert np.allclose(u[:, 0], a, atol=1e-12)
    # The orthogonal part is isotropic: mean 0 and covariance (1 - E t^2)/3 I.
    v = u[:, 1:]
    cov = v.T @ v / len(v)
    iso = (1 - np.mean(u[:, 0] ** 2)) / 3
    assert np.all(np.abs(v.mean(0)) < 5 * math.sqrt(iso / len(v)))
    assert np.allclose(cov, iso * np.eye(3), atol=5 * iso * math.sqrt(2 / len(v)))


def test_particles_are_chosen_in_proportion_to_weights():
    rng = np.random.default_rng(9)
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=float)
    w = np.array([0.1, 0.0, 2.0, 0.7, 1.2])
    d = GraspDensity(p, random_quaternions(5, rng), w)
    xp, _ = d.sample(60_000, rng)
    nearest = np.argmin(((xp[:, None, :] - p[None]) ** 2).sum(-1), axis=1)
    counts = np.bincount(nearest, minlength=5)
    assert counts[1] == 0
    keep = w > 0
    expected = len(xp) * w[keep] / w.sum()
    assert stats.chisquare(counts[keep], expected).pvalue > 1e-3


def test_sample_is_reproducible_and_handles_zero():
    d = clustered_density(np.random.default_rng(10), n=20)
    a = d.sample(100, np.random.default_rng(3))
    b = d.sample(100, np.random.default_rng(3))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    p, q = d.sample(0, np.random.default_rng(0))
    assert p.shape == (0, 3) and q.shape == (0, 4)


# -- importance weights ---------------------------------------------------------------------------


def test_importance_weights_against_hand_computation():
    s, a = 0.01, math.radians(5)
    k = 1 / (1 - math.cos(a / 2))
    mu = np.array([[0.0, 0.0, 0.0], [0.02, 0.0, 0.0]])
    mq = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    h = GraspDensity(mu, mq, [3.0, 1.0])
    gp = np.array([[0.005, 0.0, 0.0], [0.02, 0.0, 0.01], [0.5, 0.5, 0.5]])
    gq = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
    gq[0] = axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), math.radians(3))
    gq[1] = quat_mul(mq[1], axis_angle_to_quat(np.array([1.0, 1.0, 0.0]), math.radians(4)))

    c4 = k / (4 * math.pi**2 * ive(1, k))  # times exp(k), folded into the cosh below

    def kernel(x, q, m, mqq):
        n = math.exp(-np.sum((x - m) ** 2) / (2 * s * s)) / (2 * math.pi * s * s) ** 1.5
        t = float(q @ mqq)
        return n * c4 * (math.exp(k * (t - 1)) + math.exp(-k * (t + 1))) / 2

    hx = [
        0.75 * kernel(x, q, mu[0], mq[0]) + 0.25 * kernel(x, q, mu[1], mq[1])
        for x, q in zip(gp, gq, strict=True)
    ]
    peak = c4 * (1 + math.exp(-2 * k)) / 2 / (2 * math.pi * s * s) ** 1.5
    assert h.peak_kernel_value == pytest.approx(peak, rel=1e-12)
    c_default = peak / 2
    for c, expect_c in ((None, c_default), (5.0, 5.0), (0.0, 0.0)):
        e = GraspDensity.importance_weighted(gp[:2], gq[:2], h, c)
        raw = np.array([1 / (hx[i] + expect_c) for i in range(2)])
        assert np.allclose(e.weights, raw / raw.sum(), rtol=1e-6)
        assert e.position_bandwidth == s and e.orientation_bandwidth == a
        assert np.allclose(e.positions, gp[:2])
    # c = 0 with a grasp far from h: finite weights that favour it overwhelmingly.
    e = GraspDensity.importance_weighted(gp, gq, h, 0.0)
    assert np.all(np.isfinite(e.weights)) and e.weights[2] == pytest.approx(1.0)
    e = GraspDensity.importance_weighted(
        gp, gq, h, position_bandwidth=0.02, orientation_bandwidth=0.3
    )
    assert e.position_bandwidth == 0.02 and e.orientation_bandwidth == 0.3


# -- files ---------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    d = clustered_density(np.random.default_rng(11), n=50, orientation_bandwidth=0.2)
    path = d.save(tmp_path / "h.density")  # any name; written exactly there
    assert path == tmp_path / "h.density" and path.exists()
    e = GraspDensity.load(path)
    assert np.array_equal(e.positions, d.positions)
    assert np.array_equal(e.quaternions, d.quaternions)
    assert np.array_equal(e.weights, d.weights)
    assert e.position_bandwidth == d.position_bandwidth
    assert e.orientation_bandwidth == d.orientation_bandwidth
    assert list(tmp_path.iterdir()) == [path]


def _bad_files(tmp_path):
    d = GraspDensity([[0, 0, 0]], [[1, 0, 0, 0]])
    good = d.save(tmp_path / "good.npz")
    data = good.read_bytes()
    (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.npz").write_text("hello\n")
    (tmp_path / "empty.npz").write_bytes(b"")
    np.savez(tmp_path / "foreign.npz", x=np.arange(3))
    np.save(tmp_path / "bare.npy", np.arange(3))
    fields = dict(np.load(good))
    np.savez(tmp_path / "version.npz", **{**fields, "version": np.array(FORMAT_VERSION + 1)})
    np.savez(tmp_path / "lacks.npz", **{k: v for k, v in fields.items() if k != "weights"})
    np.savez(tmp_path / "zeroq.npz", **{**fields, "quaternions": np.zeros((1, 4))})
    np.savez(tmp_path / "bandwidth.npz", **{**fields, "position_bandwidth": np.array(-1.0)})
    (tmp_path / "adir.npz").mkdir()
    return {
        "missing.npz": "no such",
        "truncated.npz": "damaged",
        "text.npz": "damaged",
        "empty.npz": "damaged",
        "foreign.npz": "not a graspexp",
        "bare.npy": "not a graspexp",
        "version.npz": "version",
        "lacks.npz": "lacks weights",
        "zeroq.npz": "norm 0",
        "bandwidth.npz": "position_bandwidth",
        "adir.npz": "directory",
    }


def test_load_bad_files_name_the_file(tmp_path):
    for name, words in _bad_files(tmp_path).items():
        with pytest.raises(DensityError, match=words) as info:
            GraspDensity.load(tmp_path / name)
        assert str(tmp_path / name) in str(info.value)


def test_save_into_missing_folder_is_a_density_error(tmp_path):
    d = GraspDensity([[0, 0, 0]], [[1, 0, 0, 0]])
    with pytest.raises(DensityError, match="cannot write"):
        d.save(tmp_path / "no" / "such" / "d.npz")


# -- bad input ------------------------------------------------------------------------------------

P1, Q1 = [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0, 0.0]]


@pytest.mark.parametrize(
    ("args", "kwargs", "words"),
    [
        (([0, 0, 0], Q1), {}, r"positions must have shape \(n, 3\)"),
        ((P1, [[1, 0, 0]]), {}, r"quaternions must have shape \(n, 4\)"),
        ((np.zeros((0, 3)), np.zeros((0, 4))), {}, "at least one particle"),
        (([[0, 0, 0], [1, 1, 1]], Q1), {}, "2 positions but 1 quaternions"),
        (([[0, np.nan, 0]], Q1), {}, "positions must be finite"),
        ((P1, [[1, 0, np.inf, 0]]), {}, "quaternions must be finite"),
        ((P1, [[0, 0, 0, 0]]), {}, "norm 0"),
        ((P1, Q1, [-1.0]), {}, "weights must be >= 0"),
        (([[0, 0, 0], [1, 1, 1]], [[1, 0, 0, 0], [0, 1, 0, 0]], [0.0, 0.0]), {}, "all be zero"),
        ((P1, Q1, [1.0, 2.0]), {}, r"weights must have shape \(1,\)"),
        ((P1, Q1, [np.nan]), {}, "weights must be finite"),
        ((P1, Q1), {"position_bandwidth": 0.0}, "position_bandwidth must be a positive"),
        ((P1, Q1), {"position_bandwidth": -0.01}, "position_bandwidth must be a positive"),
        ((P1, Q1), {"position_bandwidth": np.nan}, "position_bandwidth must be a positive"),
        ((P1, Q1), {"orientation_bandwidth": 0.0}, "orientation_bandwidth must be"),
        ((P1, Q1), {"orientation_bandwidth": 5.0}, r"radians in \(0, pi\]"),
        ((P1, Q1), {"orientation_bandwidth": "wide"}, "bandwidths must be numbers"),
        ((["a", "b", "c"], Q1), {}, "positions must be numeric"),
    ],
)
def test_constructor_rejects_bad_input(args, kwargs, words):
    with pytest.raises(DensityError, match=words):
        GraspDensity(*args, **kwargs)


def test_quaternions_are_normalized_and_arrays_read_only():
    d = GraspDensity([[0, 0, 0], [1, 0, 0]], [[2, 0, 0, 0], [0, 0, 0, -0.5]], [1, 3])
    assert np.allclose(d.quaternions, [[1, 0, 0, 0], [0, 0, 0, -1]])
    assert np.allclose(d.weights, [0.25, 0.75])
    assert len(d) == 2
    with pytest.raises(ValueError):
        d.positions[0, 0] = 1.0


def test_query_and_sample_reject_bad_input():
    d = GraspDensity(P1, Q1)
    rng = np.random.default_rng(0)
    cases = [
        (lambda: d.evaluate([0, 0], [1, 0, 0, 0]), r"query positions must have shape"),
        (lambda: d.evaluate([0, 0, 0], [1, 0, 0]), r"query quaternions must have shape"),
        (lambda: d.evaluate(np.zeros((2, 3)), np.ones((3, 4))), "do not broadcast"),
        (lambda: d.evaluate([0, np.nan, 0], [1, 0, 0, 0]), "query positions must be finite"),
        (lambda: d.log_evaluate([0, 0, 0], [0, 0, 0, 0]), "norm 0"),
        (lambda: d.evaluate_position_marginal([[0, 0]]), "query positions must have shape"),
        (lambda: d.sample(-1, rng), "must be >= 0"),
        (lambda: d.sample(2.5, rng), "must be an integer"),
        (lambda: GraspDensity.importance_weighted(P1, Q1, d, -1.0), "C must be finite"),
        (lambda: GraspDensity.importance_weighted(P1, Q1, d, np.inf), "C must be finite"),
        (lambda: GraspDensity.importance_weighted(P1, Q1, "h"), "proposal must be"),
        (
            lambda: GraspDensity.importance_weighted(np.zeros((0, 3)), np.zeros((0, 4)), d),
            "at least one grasp",
        ),
        (lambda: GraspDensity.importance_weighted([0, 0, 0], Q1, d), "grasps must be"),
    ]
    for call, words in cases:
        with pytest.raises(DensityError, match=words):
            call()
    with pytest.raises(TypeError):
        d.sample(3, 42)


# -- the demo -------------------------------------------------------------------------------------


def test_demo_writes_a_picture_and_a_loadable_density(tmp_path):
    from graspexp.density_demo import run_demo

    lines = run_demo(tmp_path / "demo", seed=3)
    png = tmp_path / "demo" / "density_slices.png"
    npz = tmp_path / "demo" / "density.npz"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    d = GraspDensity.load(npz)
    assert len(d) > 100
    assert any(str(png) in line for line in lines) and any(str(npz) in line for line in lines)
