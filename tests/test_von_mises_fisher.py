"""The von Mises-Fisher kernel on S^3: its normalizer against quadrature and Monte Carlo, and
Wood's sampler against the law of t = mu.x."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats
from scipy.special import iv

from graspexp.se3 import random_quaternions
from graspexp.von_mises_fisher import (
    kappa_from_bandwidth,
    log_orientation_normalizer,
    sample_von_mises_fisher_s3,
)

KAPPA_5DEG = kappa_from_bandwidth(math.radians(5))


# -- the orientation kernel --------------------------------------------------------------------


@pytest.mark.parametrize(
    "kappa", [0.5, 1.0, 3.0, 50.0, KAPPA_5DEG, kappa_from_bandwidth(math.radians(0.5))]
)
def test_orientation_kernel_integrates_to_one_on_s3(kappa):
    # On S^3 a function of t = mu.q = cos(psi) integrates as 4 pi int_0^pi f(cos psi) sin^2 psi.
    log_c4 = log_orientation_normalizer(kappa)

    def f(psi):
        c = math.cos(psi)
        log_cosh = np.logaddexp(kappa * c, -kappa * c) - math.log(2)
        return 4 * math.pi * math.exp(log_c4 + log_cosh) * math.sin(psi) ** 2

    width = min(math.pi / 2, 20 / math.sqrt(kappa))
    pieces = [(0, width), (width, math.pi - width), (math.pi - width, math.pi)]
    total = sum(integrate.quad(f, a, b, epsabs=0, epsrel=1e-10, limit=200)[0] for a, b in pieces)
    assert total == pytest.approx(1.0, rel=1e-7)


def test_orientation_kernel_monte_carlo_and_closed_form():
    rng = np.random.default_rng(0)
    kappa = 2.0
    assert math.exp(log_orientation_normalizer(kappa)) == pytest.approx(
        kappa / (4 * math.pi**2 * iv(1, kappa)), rel=1e-12
    )
    q = random_quaternions(200_000, rng)
    mu = np.array([0.5, 0.5, -0.5, 0.5])
    vals = math.exp(log_orientation_normalizer(kappa)) * np.cosh(kappa * (q @ mu))
    mean = 2 * math.pi**2 * vals.mean()
    se = 2 * math.pi**2 * vals.std() / math.sqrt(len(vals))
    assert abs(mean - 1.0) < 5 * se


# -- the sampler ------------------------------------------------------------------------------


def test_wood_sampler_matches_the_vmf_law_of_t():
    rng = np.random.default_rng(8)
    grid = np.linspace(-1, 1, 40_001)
    for k in (0.7, 4.0, 30.0):
        mu = np.tile([0.0, 0.0, 1.0, 0.0], (40_000, 1))
        x = sample_von_mises_fisher_s3(mu, k, rng)
        assert np.allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-12)
        dens = np.exp(k * (grid - 1)) * np.sqrt(1 - grid**2)
        cdf = integrate.cumulative_trapezoid(dens, grid, initial=0)
        cdf /= cdf[-1]
        assert stats.kstest(x @ mu[0], lambda v, c=cdf: np.interp(v, grid, c)).pvalue > 1e-3
