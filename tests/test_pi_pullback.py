"""The pulled-back gear step (gearpi.pi.pullback) against the model's RK4 and closed forms."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from conftest import PAPER_TOML
from gearpi.config import load_config
from gearpi.model.sde import gear_rk4_step
from gearpi.pi.pullback import (
    MODE_BACKWARD,
    MODE_EVENT,
    MODE_NEWTON,
    departure_x1,
    event_inverse,
    pullback,
    rk4_frozen,
    rk4_sub,
    stage_constants,
    step_constants,
)
from gearpi.pi.spline import band_factors, new_coefficients, prefilter_slices, spline_at

TP = 2 * math.pi / 0.65


def params(*sets):
    return load_config(PAPER_TOML, list(sets)).gear().params()


@nb.njit
def _rk4_both(t, dt, x1, x2, fs, gp, out):
    Lb, kb = stage_constants(t, dt, fs, gp)
    for i in range(x1.size):
        a = gear_rk4_step(t, dt, x1[i], x2[i], fs[0], gp)
        b = rk4_frozen(x1[i], x2[i], dt, Lb[0], kb, 2.0 * gp.zeta, gp.backlash)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = a[0], a[1], b[0], b[1]


@pytest.mark.parametrize("case", ["A", "B", "C", "D"])
@pytest.mark.parametrize("stiff", ["square", "harmonic"])
def test_frozen_rk4_is_the_models_rk4_bit_for_bit(case, stiff):
    gp = params(f"model.case={case!r}", f"model.stiffness.kind={stiff!r}")
    rng = np.random.default_rng(5)
    x1, x2 = rng.uniform(-3, 3, 200), rng.uniform(-2, 2, 200)
    out = np.empty((200, 4))
    for t, dt in [(0.3, 0.09), (TP / 2 - 0.05, 0.05), (4.1, -0.07)]:
        _rk4_both(t, dt, x1, x2, np.array([0.37]), gp, out)
        assert np.array_equal(out[:, :2], out[:, 2:])


def _positions(gp, mode, t, dt, fs=0.2):
    """Pull back a linear field p(x) = x1 (resp. x2) to read the pulled-back positions off q:
    the spline reproduces linear data inside the grid up to the end corrections of zero
    padding, which decay like 0.43^k over k nodes (quintic), so read 45 nodes from the edges."""
    x1 = np.linspace(-6, 6, 121)
    x2 = np.linspace(-6, 6, 121)
    pos = []
    for field in (x1[:, None] + 0 * x2[None, :], 0 * x1[:, None] + x2[None, :]):
        p = np.ascontiguousarray((field + 10.0)[None])  # shift: keep values away from 0
        coef = new_coefficients(1, 121, 121)
        prefilter_slices(p, coef, band_factors(121, 5), band_factors(121, 5))
        q = np.empty_like(p)
        c = step_constants(t, dt, np.array([fs]), gp)
        box = np.array([-6.0, 0.1, -6.0, 0.1])
        pullback(coef, q, box, box, t, dt, np.array([fs]), *c, gp, 1.0, mode, 5)
        pos.append(q[0] - 10.0)
    sl = (slice(45, 76), slice(45, 76))  # |x1|, |x2| <= 1.5
    return x1[sl[0]], x2[sl[1]], pos[0][sl], pos[1][sl]


@nb.njit
def _forward(t, dt, x1, x2, fs, gp):
    o1, o2 = np.empty_like(x1), np.empty_like(x2)
    for i in range(x1.shape[0]):
        for j in range(x1.shape[1]):
            o1[i, j], o2[i, j] = gear_rk4_step(t, dt, x1[i, j], x2[i, j], fs, gp)
    return o1, o2


@pytest.mark.parametrize(("mode", "tol"), [(MODE_NEWTON, 1e-9), (MODE_BACKWARD, 2e-5)])
def test_pulled_back_points_map_forward_onto_the_nodes(mode, tol):
    """Forward RK4 of the pulled-back points lands on the nodes: Newton to the spline's
    reproduction of linear data (~1e-12, asserted 1e-9), backward RK4 to its local error
    (O(dt^5) away from the kink, O(dt^3) across it: ~1e-5 at dt = t_p/100, measured)."""
    gp = params()
    t, dt = 1.3, TP / 100
    y1, y2, x1, x2 = _positions(gp, mode, t, dt)
    f1, f2 = _forward(t, dt, x1, x2, 0.2, gp)
    err = np.maximum(np.abs(f1 - y1[:, None]), np.abs(f2 - y2[None, :]))
    assert err.max() < tol


def test_event_pullback_is_closer_to_the_exact_flow():
    """Across the kink x1 = 1, the event pullback vs a 2000-substep RK4 reference: its error
    is far below the unsplit backward step's (which is O(dt^3) there)."""
    gp = params()
    t1, dt = 2.0, TP / 50
    y1, y2 = 1.05, 1.2  # moving up through x1 = 1 within the step

    @nb.njit
    def ref(y1, y2):
        n = 2000
        for k in range(n):
            y1, y2 = gear_rk4_step(t1 - k * dt / n, -dt / n, y1, y2, 0.0, gp)
        return y1, y2

    r = np.array(ref(y1, y2))
    ev = np.array(event_inverse(t1, dt, y1, y2, 0.0, gp))
    plain = np.array(gear_rk4_step(t1, -dt, y1, y2, 0.0, gp))
    assert np.abs(ev - r).max() < 1e-3 * np.abs(plain - r).max()
    assert np.abs(plain - r).max() > 1e-7  # the case does cross the kink


def test_rk4_area_factor_is_close_to_exp_minus_2_zeta_dt():
    """det of the RK4 map (central differences) vs the flow's exp(-2 zeta dt): differs by
    O((omega dt)^5/120) within a region, ~1e-8 at dt = t_p/100 (asserted 1e-6)."""
    gp = params()
    dt, eps = TP / 100, 1e-6
    for x1, x2 in [(1.5, 0.3), (0.0, 0.5), (-1.8, -0.4)]:
        J = np.empty((2, 2))
        for k, (d1, d2) in enumerate([(eps, 0.0), (0.0, eps)]):
            a = np.array(gear_rk4_step(0.4, dt, x1 + d1, x2 + d2, 0.1, gp))
            b = np.array(gear_rk4_step(0.4, dt, x1 - d1, x2 - d2, 0.1, gp))
            J[:, k] = (a - b) / (2 * eps)
        assert np.linalg.det(J) == pytest.approx(math.exp(-2 * gp.zeta * dt), abs=1e-6)


def test_pullback_transports_a_gaussian_under_the_linear_map():
    """Linear model: the RK4 step is affine, x' = G x + g, so a Gaussian density N(m, P)
    becomes N(G m + g, G P G^T); q from the pullback (Newton: exact inverse) must match it to
    the quintic spline's error at sigma/h = 3 (~1e-5 relative to the peak)."""
    gp = params("model.backlash.enabled=false")
    t, dt, fs = 0.7, TP / 100, 0.3
    x1 = np.linspace(-3, 3, 121)
    x2 = np.linspace(-2, 2, 81)
    m, P = np.array([0.2, -0.1]), np.array([[0.09, 0.02], [0.02, 0.05]])
    X = np.stack(np.meshgrid(x1, x2, indexing="ij"), -1)

    def gauss(m, P):
        d = X - m
        Pi = np.linalg.inv(P)
        return np.exp(-0.5 * np.einsum("...i,ij,...j", d, Pi, d)) / (
            2 * math.pi * math.sqrt(np.linalg.det(P)))

    g = np.array(gear_rk4_step(t, dt, 0.0, 0.0, fs, gp))
    G = np.column_stack([np.array(gear_rk4_step(t, dt, *e, fs, gp)) - g for e in np.eye(2)])
    p = gauss(m, P)[None].copy()
    coef = new_coefficients(1, 121, 81)
    prefilter_slices(p, coef, band_factors(121, 5), band_factors(81, 5))
    q = np.empty_like(p)
    c = step_constants(t, dt, np.array([fs]), gp)
    box = np.array([-3.0, x1[1] - x1[0], -2.0, x2[1] - x2[0]])
    pullback(coef, q, box, box, t, dt, np.array([fs]), *c, gp, 1.0 / np.linalg.det(G),
             MODE_NEWTON, 5)
    exact = gauss(G @ m + g, G @ P @ G.T)
    assert np.abs(q[0] - exact).max() < 1e-5 * exact.max()
    # onto another grid (the adaptive box): a shifted, finer 61 x 41 box inside the old one;
    # the same exact density at its nodes, same tolerance (the source spline is unchanged)
    y1, y2 = np.linspace(-1.1, 1.3, 61), np.linspace(-1.2, 0.9, 41)
    q2 = np.empty((1, 61, 41))
    pullback(coef, q2, box, np.array([y1[0], y1[1] - y1[0], y2[0], y2[1] - y2[0]]), t, dt,
             np.array([fs]), *c, gp, 1.0 / np.linalg.det(G), MODE_NEWTON, 5)
    X = np.stack(np.meshgrid(y1, y2, indexing="ij"), -1)
    assert np.abs(q2[0] - gauss(G @ m + g, G @ P @ G.T)).max() < 1e-5 * exact.max()


@nb.njit
def _pullback_reference(coef, q, src, dst, dt, Lb, kb, gp, jac, order):
    """The pullback node by node, the straightforward way: rk4_frozen then spline_at."""
    S, m1, m2 = q.shape
    n1, n2 = coef.shape[1] - 5, coef.shape[2] - 5
    for s in range(S):
        for i1 in range(m1):
            for i2 in range(m2):
                x1, x2 = rk4_frozen(dst[0] + i1 * dst[1], dst[2] + i2 * dst[3], -dt, Lb[s], kb,
                                    2.0 * gp.zeta, gp.backlash)
                q[s, i1, i2] = jac * spline_at(coef[s], (x1 - src[0]) / src[1],
                                               (x2 - src[2]) / src[3], n1, n2, order)


@pytest.mark.parametrize("order", [3, 5])
def test_pullback_matches_the_node_by_node_reference_on_any_thread_count(order):
    """The row-phased kernel (vectorised positions and weights, then the gather) against
    rk4_frozen + spline_at per node, to 1e-14 of the coefficients' size, onto a destination
    box reaching past the source grid on every side (nodes whose point leaves it read 0); and
    bit-identical for 1 and 2 threads."""
    gp = params()
    rng = np.random.default_rng(11)
    S, n1, n2 = 3, 41, 29
    p = np.ascontiguousarray(rng.random((S, n1, n2)))
    coef = new_coefficients(S, n1, n2)
    prefilter_slices(p, coef, band_factors(n1, order), band_factors(n2, order))
    src = np.array([-2.5, 5.5 / (n1 - 1), -2.0, 4.0 / (n2 - 1)])
    dst = np.array([-2.9, 6.3 / 36, -2.3, 4.6 / 30])
    fs = np.array([-0.8, 0.1, 1.3])
    t, dt, jac = 0.4, TP / 100, 1.01
    c = step_constants(t, dt, fs, gp)
    ref, out = np.empty((S, 37, 31)), np.empty((S, 37, 31))
    _pullback_reference(coef, ref, src, dst, dt, c[0], c[1], gp, jac, order)
    threads = nb.get_num_threads()
    try:
        runs = []
        for k in sorted({1, threads}):
            nb.set_num_threads(k)
            pullback(coef, out, src, dst, t, dt, fs, *c, gp, jac, MODE_BACKWARD, order)
            runs.append(out.copy())
    finally:
        nb.set_num_threads(threads)
    assert all(np.array_equal(runs[0], r) for r in runs)
    assert np.abs(runs[0] - ref).max() <= 1e-14 * np.abs(coef).max()
    assert (ref == 0).sum() > 50 and np.all(runs[0][ref == 0] == 0)


def test_modes_are_distinct_constants():
    assert len({MODE_BACKWARD, MODE_NEWTON, MODE_EVENT}) == 3


@nb.njit
def _rk4_sub_nodes(y1, y2, dt, Lb, kb, zeta2, bl, out):
    for i in range(y1.size):
        for j in range(y2.size):
            out[i, j] = rk4_sub(y1[i], y2[j], -dt, Lb, kb, zeta2, bl)[0]


@pytest.mark.parametrize("case", ["A", "C", "D"])
@pytest.mark.parametrize("m", [2, 3])
def test_substep_departures_are_rk4_sub_bit_for_bit(case, m):
    """The backward sub-steps run the sub-step loop outside the node loop (so that it
    vectorises); each node still goes through the same operations as :func:`rk4_sub`, so the
    departures are equal bit for bit, across both kinks and at t_p/25."""
    gp = params(f"model.case={case!r}")
    dst = np.array([-2.5, 5.0 / 60, -2.0, 4.0 / 90])
    y1 = dst[0] + dst[1] * np.arange(61)
    y2 = dst[2] + dst[3] * np.arange(91)
    fs = np.array([0.0, -1.1])
    for dt in (TP / 100, TP / 25):
        Lb, kb, Lf, kf = step_constants(2.3, dt, fs, gp, m)
        dep = np.empty((2, 61, 91))
        departure_x1(dep, 0, dst, 2.3, dt, fs, Lb, kb, Lf, kf, gp, MODE_BACKWARD)
        for s in range(2):
            want = np.empty((61, 91))
            _rk4_sub_nodes(y1, y2, dt, np.ascontiguousarray(Lb[s]), kb, 2.0 * gp.zeta,
                           gp.backlash, want)
            assert np.array_equal(dep[s], want)
