"""B-spline prefilter and evaluation (gearpi.pi.spline) against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.interpolate import BSpline

from gearpi.pi.spline import (
    PAD_LO,
    band_factors,
    clip_and_mass,
    coefficients2d,
    collocation_matrix,
    interpolate2d,
)


def gauss2(a, b):
    return np.exp(-0.5 * a**2 - 0.5 * b**2)


@pytest.mark.parametrize("order", [3, 5])
def test_band_factors_are_lu_of_collocation(order):
    n = 17
    l1, l2, u0, u1, u2 = band_factors(n, order)
    L = np.eye(n) + np.diag(l1[1:], -1) + np.diag(l2[2:], -2)
    U = np.diag(u0) + np.diag(u1[:-1], 1) + np.diag(u2[:-2], 2)
    np.testing.assert_allclose(L @ U, collocation_matrix(n, order), atol=1e-15)


@pytest.mark.parametrize("order", [3, 5])
def test_prefilter_matches_dense_solve(order):
    rng = np.random.default_rng(1)
    p = rng.random((13, 9))
    c = coefficients2d(p, order)[PAD_LO:PAD_LO + 13, PAD_LO:PAD_LO + 9]
    M1, M2 = collocation_matrix(13, order), collocation_matrix(9, order)
    dense = np.linalg.solve(M1, np.linalg.solve(M2, p.T).T)
    np.testing.assert_allclose(c, dense, atol=1e-13)


@pytest.mark.parametrize("order", [3, 5])
def test_interpolates_nodes_and_is_zero_outside(order):
    rng = np.random.default_rng(2)
    p = rng.random((11, 8))
    i1, i2 = np.meshgrid(np.arange(11.0), np.arange(8.0), indexing="ij")
    np.testing.assert_allclose(interpolate2d(p, i1, i2, order), p, atol=1e-14)
    outside = interpolate2d(p, [-1e-9, 10.0 + 1e-9, 3.0, 3.0], [2.0, 2.0, -0.5, 7.5], order)
    assert np.all(outside == 0.0)


@pytest.mark.parametrize("order", [3, 5])
def test_evaluation_matches_scipy_bspline(order):
    """Our tensor evaluation vs scipy's BSpline on the same coefficients (independent code)."""
    rng = np.random.default_rng(3)
    n1, n2 = 12, 10
    p = rng.random((n1, n2))
    c = coefficients2d(p, order)
    # coefficient of node k sits at padded index k + PAD_LO; scipy's basis j spans knots
    # t_j..t_{j+order+1} and is centred on t_j + (order + 1)/2
    def knots(n):
        return np.arange(-PAD_LO - (order + 1) / 2, n + 3 + (order + 1) / 2 + 1)

    u1 = rng.uniform(0, n1 - 1, 50)
    u2 = rng.uniform(0, n2 - 1, 50)
    t1, t2 = knots(n1), knots(n2)
    ncoef1, ncoef2 = len(t1) - order - 1, len(t2) - order - 1
    C = np.zeros((ncoef1, ncoef2))
    C[:c.shape[0], :c.shape[1]] = c
    # along x2 for every coefficient row, then along x1
    along2 = BSpline(t2, C.T, order)(u2)  # (50, ncoef1)
    ref = np.array([BSpline(t1, along2[i], order)(u1[i]) for i in range(50)])
    np.testing.assert_allclose(interpolate2d(p, u1, u2, order), ref, atol=1e-13)


@pytest.mark.parametrize(("order", "min_slope"), [(3, 3.8), (5, 5.7)])
def test_convergence_order_in_h(order, min_slope):
    """Max error at random off-node points of a smooth Gaussian: fitted log-log slope must
    reach the spline's order (4 or 6; threshold 0.2-0.3 below it for pre-asymptotic grids)."""
    rng = np.random.default_rng(4)
    errors, hs = [], []
    for n in (31, 61, 121):
        x = np.linspace(-6, 6, n)
        h = x[1] - x[0]
        u = rng.uniform(0, n - 1, (2, 4000))
        v = interpolate2d(gauss2(x[:, None], x[None, :]), u[0], u[1], order)
        errors.append(np.abs(v - gauss2(-6 + u[0] * h, -6 + u[1] * h)).max())
        hs.append(h)
    slope = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert slope > min_slope, (errors, slope)


def test_spline_integral_equals_trapezoid_mass():
    """h sum(p) = integral of the zero-padded cubic spline (the mass identity of the docstring),
    for data that vanish at the ends: checked by Simpson's rule on knot-aligned panels, which is
    exact for the piecewise cubic interpolant."""
    x = np.linspace(-6, 6, 41)
    h = x[1] - x[0]
    p = gauss2((x[:, None] - 0.3) / 0.7, (x[None, :] + 0.2) / 0.7)
    fine = np.linspace(0, 40, 1601)
    i1, i2 = np.meshgrid(fine, fine, indexing="ij")
    vals = interpolate2d(p, i1, i2, 3)
    integral = simpson(simpson(vals, dx=h / 40, axis=1), dx=h / 40)
    # rounding only: the data at the ends are ~1e-16, so is the spline's tail beyond them
    assert abs(integral - h * h * p.sum()) < 1e-12 * integral


def test_clip_and_mass_counts_negatives():
    p = np.array([[[1.0, -0.5], [2.0, 0.25]], [[-1.0, 0.0], [0.0, 3.0]]])
    w1, w2, wz = np.array([1.0, 2.0]), np.array([0.5, 1.0]), np.array([1.0, 10.0])
    mass, clipped, count = clip_and_mass(p, w1, w2, wz)
    assert count == 2
    assert clipped == pytest.approx(0.5 * 1.0 * 1.0 + 1.0 * 0.5 * 10.0)
    assert mass == pytest.approx(1 * (1 * 0.5 + 2 * 2 * 0.5 + 2 * 0.25) + 10 * (2 * 3.0))
    assert p.min() == 0.0


@pytest.mark.parametrize("order", [3, 5])
def test_two_phase_evaluation_matches_spline_at(order):
    """The pullback's evaluation path (spline_cells + spline_gather, unsigned flat
    indices) against the one-point spline_at, to 1e-14 of the block's absolute sum: random
    points inside, outside (beyond every edge and corner) and exactly on the edges and nodes."""
    from gearpi.pi.spline import _eval_points, eval_points_fast

    rng = np.random.default_rng(7)
    n1, n2 = 23, 17
    c = coefficients2d(rng.standard_normal((n1, n2)), order)
    u1 = rng.uniform(-2.0, n1 + 1.0, 4000)
    u2 = rng.uniform(-2.0, n2 + 1.0, 4000)
    e1 = np.array([0.0, n1 - 1.0, 0.0, n1 - 1.0, -1e-12, n1 - 1 + 1e-12, 5.0, 5.0, 3.0, 7.0])
    e2 = np.array([0.0, 0.0, n2 - 1.0, n2 - 1.0, 4.0, 4.0, -1e-12, n2 - 1 + 1e-12, 2.0, 9.0])
    u1, u2 = np.concatenate([u1, e1, np.arange(n1, dtype=float)]), np.concatenate(
        [u2, e2, np.full(n1, n2 - 1.0)])
    ref, new = np.empty(u1.size), np.empty(u1.size)
    _eval_points(c, u1, u2, n1, n2, order, ref)
    eval_points_fast(c, u1, u2, n1, n2, order, new)
    scale = np.abs(c).max()
    assert np.all(np.abs(new - ref) <= 1e-14 * scale)
    outside = (u1 < 0) | (u1 > n1 - 1) | (u2 < 0) | (u2 > n2 - 1)
    assert outside.sum() > 500 and np.all(new[outside] == 0.0)
    assert np.count_nonzero(new[~outside]) == np.count_nonzero(~outside)


def test_clip_and_mass_gives_the_x1_marginal_after_clipping():
    rng = np.random.default_rng(4)
    p = rng.standard_normal((5, 13, 9)) + 0.5
    w1, w2, wz = rng.random(13), rng.random(9), rng.random(5)
    m1 = np.empty(13)
    q = p.copy()
    m, _, _ = clip_and_mass(q, w1, w2, wz, m1)
    want = np.einsum("s,sij,j->i", wz, np.maximum(p, 0.0), w2)
    np.testing.assert_allclose(m1, want, rtol=1e-14)
    assert m == pytest.approx(w1 @ want, rel=1e-14)
