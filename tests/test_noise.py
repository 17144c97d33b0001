"""Noise filters (eqs. 7-12): PSD, variance, Lyapunov covariance, exact transitions, presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from gearpi.model import FILTER_PRESETS, NoiseFilter, filter_preset

ALL_FILTERS = [filter_preset(n) for n in FILTER_PRESETS] + [
    NoiseFilter("first_order", 0.7, 0.0, 0.3),
    NoiseFilter("second_order", 2.0, 0.3, 0.9),
]


@pytest.mark.parametrize("flt", ALL_FILTERS, ids=lambda f: f"{f.kind}-{f.alpha}-{f.beta}")
def test_psd_integrates_to_variance(flt):
    """Eqs. (9) and (12): the two-sided PSD integrates to the stationary variance."""
    peak = flt.peak_frequency
    pieces = [(-np.inf, -peak), (-peak, 0.0), (0.0, peak), (peak, np.inf)]
    total = sum(quad(flt.psd, a, b, epsabs=1e-12, epsrel=1e-11, limit=400)[0] for a, b in pieces
                if a != b)
    assert total == pytest.approx(flt.variance, rel=1e-8)


@pytest.mark.parametrize("flt", ALL_FILTERS, ids=lambda f: f"{f.kind}-{f.alpha}-{f.beta}")
def test_lyapunov_covariance(flt):
    P = flt.stationary_covariance()
    A, b = flt.drift_matrix, flt.diffusion_vector
    np.testing.assert_allclose(A @ P + P @ A.T + np.outer(b, b), 0.0, atol=1e-12)
    assert P[flt.out, flt.out] == pytest.approx(flt.variance, rel=1e-12)
    if flt.kind == "second_order":
        # closed forms of docs/model.md, "Noise": Var G = alpha gamma^2/(2 beta), Cov(G, F) = 0
        assert P[0, 0] == pytest.approx(flt.alpha * flt.gamma**2 / (2 * flt.beta), rel=1e-12)
        assert abs(P[0, 1]) < 1e-12


@pytest.mark.parametrize("flt", ALL_FILTERS, ids=lambda f: f"{f.kind}-{f.alpha}-{f.beta}")
def test_transition_keeps_stationary_law_and_composes(flt):
    P = flt.stationary_covariance()
    for dt in (1e-4, 0.05, 0.7):
        Phi, Q = flt.transition(dt)
        np.testing.assert_allclose(Phi @ P @ Phi.T + Q, P, atol=1e-12)
        Phi2, Q2 = flt.transition(2 * dt)
        np.testing.assert_allclose(Phi @ Phi, Phi2, atol=1e-12)
        np.testing.assert_allclose(Phi @ Q @ Phi.T + Q, Q2, atol=1e-12)


def test_first_order_transition_closed_form():
    flt = NoiseFilter("first_order", 0.8, 0.0, 1.3)
    dt = 0.37
    Phi, Q = flt.transition(dt)
    assert Phi[0, 0] == pytest.approx(math.exp(-0.8 * dt), rel=1e-14)
    assert Q[0, 0] == pytest.approx(1.3**2 * (1 - math.exp(-1.6 * dt)) / 1.6, rel=1e-13)


def test_small_step_transition_is_accurate():
    """Van Loan stays accurate where Q = P - Phi P Phi^T would cancel: Q ~ gamma^2 dt."""
    flt = filter_preset("F1")
    dt = 1e-9
    Q = flt.transition(dt)[1]
    assert Q[0, 0] == pytest.approx(flt.gamma**2 * dt, rel=1e-8)


def test_transition_matches_long_simulation():
    """An independent check: an Euler-Maruyama path with tiny steps of the second-order
    filter (eq. 10) has the Lyapunov covariance and the lag-dt cross-covariance Phi P."""
    flt = filter_preset("F_alpha2")
    rng = np.random.default_rng(7)
    n_paths, h, n_steps = 20_000, 2e-3, 500  # 1 time unit: lag dt = 1
    P = flt.stationary_covariance()
    z0 = rng.multivariate_normal(np.zeros(2), P, size=n_paths)
    z = z0.copy()
    A, b = flt.drift_matrix, flt.diffusion_vector
    for _ in range(n_steps):
        z = z + h * z @ A.T + np.sqrt(h) * rng.standard_normal((n_paths, 1)) * b
    Phi, _ = flt.transition(n_steps * h)
    C = z.T @ z0 / n_paths
    # standard error of a covariance estimate ~ sqrt(2/n) ~ 0.01 for unit variances: 5 sigma
    # plus the O(h) Euler bias (~2e-3)
    np.testing.assert_allclose(np.cov(z.T), P, atol=0.06)
    np.testing.assert_allclose(C, Phi @ P, atol=0.06)


def test_presets_are_equal_energy_and_peaks():
    for name in FILTER_PRESETS:
        assert filter_preset(name).variance == pytest.approx(1.0, rel=1e-14)
    peaks = [filter_preset(f"F_alpha{i}").peak_frequency for i in (1, 2, 3)]
    np.testing.assert_allclose(peaks, [0.5, 1.0, 1.5])
    assert len({filter_preset(f"F_beta{i}").peak_frequency for i in (1, 2, 3)}) == 1


def test_second_order_psd_peaks_at_sqrt_alpha():
    flt = filter_preset("F_beta1")
    w = np.linspace(0.01, 4, 40001)
    assert w[np.argmax(flt.psd(w))] == pytest.approx(math.sqrt(1.5), abs=1e-3)


def test_white_noise_has_no_state():
    w = NoiseFilter.white()
    assert w.n_states == 0
    assert w.stationary_covariance().shape == (0, 0)
    assert w.psd(np.array([0.0, 3.0])) == pytest.approx(1 / (2 * math.pi))


def test_unknown_preset_and_kind():
    with pytest.raises(ValueError, match="allowed"):
        filter_preset("F9")
    with pytest.raises(ValueError, match="noise kind"):
        NoiseFilter("pink")
