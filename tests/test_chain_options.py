"""The chain's options (issue 17): ``[pi] substeps`` (X(dt) as m RK4 steps of dt/m) and
``[pi] chain`` (case C's load phase over a step; the held forcing's spectrum in cases A and
B), in PI, in MCS ``rkm`` and in :func:`gearpi.exact.chain_moments`.

Tolerances: kernel against kernel 1e-13 (rounding of O(1) numbers over ~200 affine steps,
measured 1e-15); MCS against an exact law or the oracle: the z-score and L1 bounds of
tests/test_mcs.py and tests/test_independent_oracle.py, each stated where used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import PAPER_TOML, linear_cfg
from gearpi.config import load_config
from gearpi.exact import chain_moments, gaussian_moments, initial_moments
from gearpi.mcs import kernels as K
from gearpi.mcs import make_plan, solve_mcs
from gearpi.model import NoiseFilter
from gearpi.model.sde import (
    chain_factors,
    forcing_match_factor,
    gear_rk4_step,
    phase_match_factors,
    substep_stage_times,
)
from gearpi.pi.pullback import pullback, step_constants
from gearpi.pi.spline import new_coefficients
from gearpi.problem import Problem
from gearpi.schedule import fixed_schedule


def _kernel_moments(cfg):
    """Exact moments at the save times of the rkm kernel with the chain's options, for the
    linear model (each step affine in state and normals: tests/test_mcs.py)."""
    plan, times, _ = make_plan(Problem.from_config(cfg))

    def f(c, s, w):
        x1, x2, z0, z1 = K.advance_rkm_chain(c, *s, w[0], w[1], plan.gp, plan.lin)
        if c[K.C_POST] != 0.0:
            x2, z0, z1 = K.trailing_rkm(c, x2, z0, z1, w[3], w[4])
        return np.array([x1, x2, z0, z1])

    m0, P0 = initial_moments(cfg)
    d = m0.size
    m, P = np.zeros(4), np.zeros((4, 4))
    m[:d], P[:d, :d] = m0, P0
    out_m, out_P = [], []
    for k, c in enumerate(plan.consts):
        g = f(c, np.zeros(4), np.zeros(6))
        G = np.column_stack([f(c, e, np.zeros(6)) - g for e in np.eye(4)])
        H = np.column_stack([f(c, np.zeros(4), e) - g for e in np.eye(6)])
        m, P = G @ m + g, G @ P @ G.T + H @ H.T
        if plan.save_at[k + 1] >= 0:
            out_m.append(m[:d])
            out_P.append(P[:d, :d])
    return np.array(out_m), np.array(out_P), times


# -- sub-steps --------------------------------------------------------------------------------
@pytest.mark.parametrize("m", [2, 3])
@pytest.mark.parametrize("extra", [(), ('model.case="B"',), ('noise.preset="F_alpha2"',),
                                   ('noise.preset="none"', 'noise.kind="white"')])
def test_rkm_substeps_is_the_chain(m, extra):
    """MCS rkm with m sub-steps (its per-sub-step constant blocks) has the exact moments of
    gearpi.exact.chain_moments with m sub-steps (built from gear_rk4_step): 1e-13."""
    cfg = linear_cfg('mcs.scheme="rkm"', "time.end=2", "time.save=[1, 2]", f"pi.substeps={m}",
                     "pi.dt=0.02", *extra)
    km, kP, times = _kernel_moments(cfg)
    mc, Pc = chain_moments(cfg, times)
    idx = [int(np.argmin(np.abs(times - s))) for s in cfg.save_times()]
    np.testing.assert_allclose(km, mc[idx], rtol=0, atol=1e-13)
    np.testing.assert_allclose(kP, Pc[idx], rtol=0, atol=1e-13)
    # and differs from the one-step chain by more than that: the option is not ignored
    m1, _ = chain_moments(linear_cfg("time.end=2", "pi.dt=0.02", *extra), times)
    assert np.abs(m1[idx] - mc[idx]).max() > 1e-9


def test_rkm_one_substep_is_the_old_kernel():
    """substeps = 1 through the general kernel equals the one-step kernel bit for bit."""
    cfg = linear_cfg('mcs.scheme="rkm"', "time.end=1")
    plan, _, _ = make_plan(Problem.from_config(cfg))
    rng = np.random.default_rng(3)
    for c in plan.consts[:50]:
        s = rng.normal(size=6)
        a = K.advance_rkm(c, *s[:4], s[4], s[5], plan.gp, plan.lin)
        b = K.advance_rkm_chain(c, *s[:4], s[4], s[5], plan.gp, plan.lin)
        assert a == b


def test_chain_order_unchanged_by_substeps():
    """The frozen chain's covariance error at 10 t_p against the SDE (linear model, F2) falls at
    order 2 in dt (Strang) with m = 1 and with m = 4 sub-steps: sub-steps reduce the RK4
    part of the error, not the splitting's (slopes fitted over t_p/25 .. t_p/100; measured
    1.66 / 1.98 and 1.68 / 1.98 in x1 / x2 for m = 1 / 4: the slope of Var x1 approaches 2
    from below, so the window is 1.5 .. 2.3)."""
    ns = (25, 50, 100)
    for m in (1, 4):
        errs = []
        for n in ns:
            cfg = linear_cfg("time.end=10", "time.save=[10]", f"pi.dt={1 / n}",
                             f"pi.substeps={m}", 'pi.chain="frozen"')
            st = fixed_schedule(cfg)
            _, Pc = chain_moments(cfg, st)
            _, Pe = gaussian_moments(cfg, [st[-1]])
            errs.append(np.abs(np.diag(Pc[-1])[:2] / np.diag(Pe[0])[:2] - 1.0))
        slopes = np.polyfit(np.log(1.0 / np.array(ns)), np.log(np.array(errs)), 1)[0]
        assert np.all((1.5 < slopes) & (slopes < 2.3)), (m, slopes, errs)


def test_mean_error_falls_with_substeps():
    """The chain's mean error (the deterministic RK4 part: the noise averages out of the
    linear model's mean) falls as the RK4 step h = dt / m, at order 4 in h: at dt = t_p/50,
    m = 2 has 1/16 of m = 1's error within a factor 2 (measured: 2.0e-6 -> 7.2e-8, 1/28)."""
    err = []
    for m in (1, 2):
        cfg = linear_cfg("time.end=10", "time.save=[10]", "pi.dt=0.02", f"pi.substeps={m}")
        st = fixed_schedule(cfg)
        mc, _ = chain_moments(cfg, st)
        me, _ = gaussian_moments(cfg, [st[-1]])
        err.append(abs(mc[-1][0] - me[0][0]))
    assert err[1] < err[0] / 8.0, err


@pytest.mark.parametrize("mode", [0, 1])  # backward, newton
def test_pullback_substeps_inverts_the_substeps(mode):
    """With m = 3 sub-steps the pullback of ``p = x1 + 5`` and ``p = x2 + 5`` (two slices,
    same F_s; a quintic spline reproduces linear functions) gives the two components of
    ``R^{-1}(y)``: m backward RK4 sub-steps (mode backward), or the point whose m forward
    sub-steps land on ``y`` (newton). 1e-11: the spline's reproduction at rounding (its
    band solve; measured 3e-15 here) and Newton's tolerance 1e-13."""
    from gearpi.pi.spline import band_factors, prefilter_slices

    cfg = load_config(PAPER_TOML, ["time.end=1"])
    gp = cfg.gear().params()
    t, dt, fs = 0.31, 0.05, np.array([0.7, 0.7])
    n1, n2 = 121, 81  # on 61 x 41 the boundary's effect reaches the middle: 1e-8
    box = np.array([-3.0, 6.0 / (n1 - 1), -3.0, 6.0 / (n2 - 1)])
    x1 = box[0] + box[1] * np.arange(n1)
    x2 = box[2] + box[3] * np.arange(n2)
    p = np.stack([np.broadcast_to(x1[:, None] + 5.0, (n1, n2)),
                  np.broadcast_to(x2[None, :] + 5.0, (n1, n2))]).copy()
    coef = new_coefficients(2, n1, n2)
    prefilter_slices(p.copy(), coef, band_factors(n1, 5), band_factors(n2, 5))
    c = step_constants(t, dt, fs, gp, 3)
    assert c[0].shape == (2, 12)
    q = np.empty_like(p)
    pullback(coef, q, box, box, t, dt, fs, *c, gp, 1.0, mode, 5)
    h = dt / 3
    for i1, i2 in ((60, 40), (55, 37), (66, 43)):
        y = (x1[i1], x2[i2])
        x = (q[0, i1, i2] - 5.0, q[1, i1, i2] - 5.0)
        if mode == 0:
            want = y
            for j in range(3):
                want = gear_rk4_step(t + dt - j * h, -h, *want, fs[0], gp)
            np.testing.assert_allclose(x, want, atol=1e-11)
        else:
            fwd = x
            for j in range(3):
                fwd = gear_rk4_step(t + j * h, h, *fwd, fs[0], gp)
            np.testing.assert_allclose(fwd, y, atol=1e-11)


def test_pi_substeps_follows_its_chain():
    """PI with m = 2 sub-steps on the linear model is within its interpolation error of the
    chain's own exact Gaussian (chain_moments with m = 2): L1 of the x1 marginal at 2 t_p
    below 2e-3 (PI's measured L1 against its chain at t_p/100 is ~1e-3 on this grid;
    the chain with m = 2 at t_p/50 differs from m = 1's by 3e-5 in Var, far below)."""
    from gearpi.exact import gaussian_marginal_pdf
    from gearpi.pi import solve_pi

    cfg = linear_cfg("time.end=2", "time.save=[2]", "pi.dt=0.02", "pi.substeps=2",
                     "grid.x1={min=-2.5,max=3.5,n=121}", "grid.x2={min=-2.5,max=2.5,n=81}",
                     "grid.x3={min=-5,max=5,n=31}")
    ds = solve_pi(cfg, progress=False)
    st = fixed_schedule(cfg)
    mc, Pc = chain_moments(cfg, st)
    x = ds.x1.values
    l1 = np.abs(ds.pdf_x1.values[-1] - gaussian_marginal_pdf(mc[-1][0], Pc[-1][0, 0], x)).sum()
    assert l1 * (x[1] - x[0]) < 2e-3


def test_event_stepping_refuses_the_options():
    with pytest.raises(ValueError, match="event"):
        load_config(PAPER_TOML, ['pi.stepping="event"', "pi.substeps=2"])


# -- case C chains ----------------------------------------------------------------------------
def test_chain_factors_reduce_to_frozen():
    """Both chains are the frozen one at lambda = 0 and for a frozen filter (gamma = 0);
    the bridge's factors are the OU's conditional law given the midpoint value."""
    flt = NoiseFilter.first_order_equal_energy(1.0)
    times = substep_stage_times(2.0, 0.1, 2).ravel()
    for kind in ("bridge", "matched"):
        c, a = chain_factors(kind, flt, 0.0, 2.05, 0.1, times)
        assert np.all(a == 1.0)
        c, a = chain_factors(kind, NoiseFilter("first_order", 1e-300, 0.0, 0.0), 0.7, 2.05,
                             0.1, times)
        np.testing.assert_allclose(c, 1.0)
        np.testing.assert_allclose(a, 1.0)
    c, a = chain_factors("bridge", flt, 0.5, 2.05, 0.1, [2.0, 2.05, 2.1])
    np.testing.assert_allclose(c, [math.exp(-0.05), 1.0, math.exp(-0.05)], rtol=1e-14)
    var = 1.0 - math.exp(-0.1)
    np.testing.assert_allclose(a, [math.exp(-0.125 * 4.0 * var), 1.0,
                                   math.exp(-0.125 * 2.1**2 * var)], rtol=1e-13)
    with pytest.raises(ValueError, match="first-order"):
        chain_factors("bridge", NoiseFilter.second_order_equal_energy(1.0, 0.5), 0.5, 1, 0.1,
                      [1.0])


def test_matched_amplitude_closed_form():
    """a^2 = tanh(x)/x with x = lambda^2 t^2 Var(F(t+dt) - F(t)) / 4; for the OU filter
    Var = 2 sigma^2 (1 - e^{-alpha dt})."""
    flt = NoiseFilter.first_order_equal_energy(0.2)
    lam, t, dt = 0.8, 30.0, 0.02
    x = 0.25 * lam**2 * t**2 * 2.0 * (1.0 - math.exp(-0.2 * dt))
    _, a = chain_factors("matched", flt, lam, t, dt, [t])
    assert a[0] == pytest.approx(math.sqrt(math.tanh(x) / x), rel=1e-12)


def test_chains_refused_where_undefined():
    """The bridge follows case C's load phase only; the matched chain is defined in cases A,
    B (first-order filter) and C; case D has the frozen chain only."""
    with pytest.raises(ValueError, match="case C"):
        load_config(PAPER_TOML, ['model.case="A"', 'pi.chain="bridge"'])
    with pytest.raises(ValueError, match="case C"):
        load_config(PAPER_TOML, ['model.case="D"', 'pi.chain="bridge"'])
    for case in "AD":
        with pytest.raises(ValueError, match="first-order"):
            load_config(PAPER_TOML, [f'model.case="{case}"', 'pi.chain="matched"',
                                     'noise.preset="F_alpha2"'])
    with pytest.raises(ValueError, match="first-order"):
        load_config(PAPER_TOML, ['model.case="C"', 'pi.chain="bridge"',
                                 'noise.preset="F_alpha2"'])
    flt = NoiseFilter.first_order_equal_energy(1.0)
    with pytest.raises(ValueError, match="case 'D'"):
        chain_factors("bridge", flt, 0.5, 1.0, 0.1, [1.0], "D")
    with pytest.raises(ValueError, match="first-order"):
        forcing_match_factor(NoiseFilter.second_order_equal_energy(1.0, 0.5), 0.1)
    with pytest.raises(ValueError, match="first-order"):
        phase_match_factors(NoiseFilter.second_order_equal_energy(1.0, 0.5), 0.5, 0.1)


# -- the matched chain of cases A and B --------------------------------------------------------
def test_forcing_match_factor_closed_form():
    """a^2 = tanh(x/2) / (x/2), x = alpha dt: the held AR(1) forcing's spectrum at low
    frequency, sigma^2 dt (1 + rho) / (1 - rho), times a^2 is the OU's 2 sigma^2 / alpha;
    a -> 1 as dt -> 0; the stage factors of cases A and B are (a, 1) at every stage."""
    alpha, dt = 5.0, 0.2
    flt = NoiseFilter.first_order_equal_energy(alpha)
    a = forcing_match_factor(flt, dt)
    rho = math.exp(-alpha * dt)
    assert a**2 * dt * (1 + rho) / (1 - rho) == pytest.approx(2.0 / alpha, rel=1e-13)
    assert forcing_match_factor(flt, -dt) == a  # the backward step's
    assert forcing_match_factor(flt, 1e-9) == pytest.approx(1.0, abs=1e-12)
    times = substep_stage_times(2.0, dt, 2).ravel()
    for case in "AB":
        c, f = chain_factors("matched", flt, 0.7, 2.1, dt, times, case)
        np.testing.assert_array_equal(c, a)
        np.testing.assert_array_equal(f, 1.0)


@pytest.mark.parametrize("lam", [0.05, 0.5, 2.0])
def test_phase_match_factors_match_the_envelope(lam):
    """Case D's matched chain: the held envelope a e^{i lambda c F} has the model's mean
    e^{-q/2} and, summed over a long run of steps (rho^k = e^{-alpha dt |k|}), the model's
    low-frequency power, the integral of e^{-q} (e^{q e^{-alpha |u|}} - 1) by quadrature
    (rtol 1e-9: the bisection to 1e-30 and the quadrature's own error); for small q the
    factor on F_s is the linear one of cases A and B (within q / 8, the envelope's curvature);
    lambda = 0: (that, 1)."""
    from scipy.integrate import quad

    alpha, dt = 5.0, 0.1933  # F3 at t_p/50
    flt = NoiseFilter.first_order_equal_energy(alpha)
    c, a = phase_match_factors(flt, lam, dt)
    q = lam**2
    model = 2 * quad(lambda u: math.exp(-q) * math.expm1(q * math.exp(-alpha * u)), 0, 60,
                     epsabs=0, epsrel=1e-12, limit=200)[0]
    rho = np.exp(-alpha * dt * np.abs(np.arange(-3000, 3001)))
    chain = a**2 * math.exp(-c * c * q) * dt * np.expm1(c * c * q * rho).sum()
    assert chain == pytest.approx(model, rel=1e-9)
    assert a * math.exp(-0.5 * c * c * q) == pytest.approx(math.exp(-0.5 * q), rel=1e-12)
    assert abs(c - forcing_match_factor(flt, dt)) <= q / 8
    assert phase_match_factors(flt, 0.0, dt) == (forcing_match_factor(flt, dt), 1.0)
    cs, as_ = chain_factors("matched", flt, lam, 1.0, dt, [0.9, 1.0, 1.1], "D")
    np.testing.assert_array_equal(cs, c)
    np.testing.assert_array_equal(as_, a)


def test_rkm_case_d_matched_chain_columns():
    """MCS rkm in case D with the matched chain: the step table carries (c, a) of
    phase_match_factors at every stage of every step, and the kernel's stage load is the
    model's loading with them, as PI's (test_pi_chain_stage_constants)."""
    cfg = load_config(PAPER_TOML, ['model.case="D"', 'pi.chain="matched"', 'noise.preset="F3"',
                                   'mcs.scheme="rkm"', "time.end=1", "pi.dt=0.02"])
    plan, times, _ = make_plan(Problem.from_config(cfg))
    gp, flt = cfg.gear().params(), cfg.noise_filter()
    c, a = phase_match_factors(flt, gp.lam, float(times[1] - times[0]))
    table = plan.consts
    np.testing.assert_allclose(table[:, K.C_FAC : K.C_FAC + 3], c, rtol=1e-12)
    np.testing.assert_allclose(table[:, K.C_FAC + 3 : K.C_FAC + 6], a, rtol=1e-12)
    assert np.all(table[:, K.C_CHAIN] == 1.0) and not plan.lin
    from gearpi.model.gear import loading

    row = table[3]
    s, fs = row[K.C_T], 0.7
    want = gp.F_m + a * (loading(s, c * fs, gp) - gp.F_m)
    assert K._chain_load(s, fs, row, K.C_FAC, 0, plan.gp, True) == pytest.approx(want,
                                                                               rel=1e-14)


@pytest.mark.parametrize("m", [1, 2])
@pytest.mark.parametrize("case", ["A", "B"])
def test_rkm_matched_chain_is_the_chain(case, m):
    """MCS rkm with the matched chain (its factors folded into the L0, L1 columns) has the
    exact moments of gearpi.exact.chain_moments with that chain: 1e-13, as the sub-steps;
    and the factor is not ignored (the frozen chain's moments differ by > 1e-6)."""
    extra = (f'model.case="{case}"', 'noise.preset="F3"', "time.end=2", "time.save=[1, 2]",
             "pi.dt=0.02", f"pi.substeps={m}")
    cfg = linear_cfg('mcs.scheme="rkm"', 'pi.chain="matched"', *extra)
    km, kP, times = _kernel_moments(cfg)
    mc, Pc = chain_moments(cfg, times)
    idx = [int(np.argmin(np.abs(times - s))) for s in cfg.save_times()]
    np.testing.assert_allclose(km, mc[idx], rtol=0, atol=1e-13)
    np.testing.assert_allclose(kP, Pc[idx], rtol=0, atol=1e-13)
    _, P1 = chain_moments(linear_cfg(*extra, 'pi.chain="frozen"'), times)
    assert np.abs(P1[idx] - Pc[idx]).max() > 1e-6
    # with one RK4 step the folded table runs the one-step kernel, bit for bit the same
    plan, _, _ = make_plan(Problem.from_config(cfg))
    if m == 1:
        assert np.all(plan.consts[:, K.C_CHAIN] == 0.0)
        rng = np.random.default_rng(5)
        for c in plan.consts[:20]:
            st = rng.normal(size=6)
            assert (K.advance_rkm(c, *st[:4], st[4], st[5], plan.gp, plan.lin)
                    == K.advance_rkm_chain(c, *st[:4], st[4], st[5], plan.gp, plan.lin))


def _chain_l1(cfg):
    """L1 of the chain's exact Gaussian x1 and x2 marginals against the SDE's at the end."""
    from gearpi.analysis import l1_distance
    from gearpi.exact import gaussian_marginal_pdf

    st = fixed_schedule(cfg)
    mc, Pc = chain_moments(cfg, st)
    me, Pe = gaussian_moments(cfg, [st[-1]])
    out = []
    for a in (0, 1):
        x = me[0][a] + np.linspace(-8, 8, 4001) * math.sqrt(Pe[0][a, a])
        out.append(l1_distance(gaussian_marginal_pdf(mc[-1][a], Pc[-1][a, a], x),
                               gaussian_marginal_pdf(me[0][a], Pe[0][a, a], x), x))
    return np.array(out)


@pytest.mark.parametrize("case", ["A", "B"])
def test_matched_chain_removes_the_fast_filters_splitting_error(case):
    """F3 (alpha dt = 0.97 at t_p/50), linear model, 10 t_p: the frozen chain's x1 and x2
    marginals miss the SDE's by L1 0.035-0.037 at t_p/50 (measured), the matched chain's by
    1.2e-4 .. 1.8e-3, so a bound of 3e-3 holds for the matched chain and fails for the frozen
    one by 10x; at t_p/100 the matched chain's error is at least 2.5x smaller (second order:
    measured 3.6-4x in x2, where it is largest)."""
    base = (f'model.case="{case}"', 'noise.preset="F3"', "time.end=10", "time.save=[10]")
    frozen = _chain_l1(linear_cfg(*base, "pi.dt=0.02", 'pi.chain="frozen"'))
    matched = _chain_l1(linear_cfg(*base, "pi.dt=0.02", 'pi.chain="matched"'))
    fine = _chain_l1(linear_cfg(*base, "pi.dt=0.01", 'pi.chain="matched"'))
    assert np.all(frozen > 0.03), frozen
    assert np.all(matched < 3e-3), matched
    assert fine[1] < matched[1] / 2.5, (fine, matched)


def test_pi_matched_chain_against_the_exact_gaussian():
    """PI with the matched chain, F3 at t_p/50 on the linear model to 10 t_p, against the
    SDE's exact Gaussian: L1 of x1 and x2 below 5e-3, and the frozen chain's PI above 0.03
    (measured: matched 3.2e-3 / 3.3e-3, frozen 0.037 / 0.038 on this 121 x 81 x 31 grid,
    whose interpolation error is 3.4e-3 at t_p/100 with the matched chain; on the default
    307 x 241 x 31 grid, BENCHMARKS: matched 2.9e-4 / 1.1e-3, frozen 0.036 / 0.037)."""
    from gearpi.analysis import l1_distance
    from gearpi.exact import gaussian_marginal_pdf
    from gearpi.pi import solve_pi

    grid = ("grid.x1={min=-1.5,max=2.5,n=121}", "grid.x2={min=-1.5,max=1.5,n=81}",
            "grid.x3={min=-5,max=5,n=31}")
    out = {}
    for chain in ("frozen", "matched"):
        cfg = linear_cfg('noise.preset="F3"', "time.end=10", "time.save=[10]", "pi.dt=0.02",
                         f'pi.chain="{chain}"', *grid)
        ds = solve_pi(cfg, progress=False)
        me, Pe = gaussian_moments(cfg, [fixed_schedule(cfg)[-1]])
        out[chain] = [l1_distance(ds[f"pdf_{ax}"].values[-1], gaussian_marginal_pdf(
            me[0][a], Pe[0][a, a], ds[ax].values), ds[ax].values)
            for a, ax in enumerate(("x1", "x2"))]
    assert max(out["matched"]) < 5e-3, out
    assert min(out["frozen"]) > 0.03, out


def test_pi_matched_chain_stage_constants():
    """PI's stage constants with the matched chain in case A: the loading with F_s scaled by
    the factor, L = F_m + lambda a F_s + F_ah c cos(Omega_h t)."""
    from gearpi.model.gear import loading

    cfg = load_config(PAPER_TOML, ['pi.chain="matched"', 'noise.preset="F3"'])
    gp, flt = cfg.gear().params(), cfg.noise_filter()
    fs = np.array([-1.0, 0.5])
    t, dt = 40.0, 0.2
    a = forcing_match_factor(flt, dt)
    Lb, kb, Lf, kf = step_constants(t, dt, fs, gp, 1, "matched", flt)
    tm = t + 0.5 * dt
    for s, f in enumerate(fs):
        want = [loading(u, a * f, gp) for u in (t, tm, tm, t + dt)]
        np.testing.assert_allclose(Lf[s], want, rtol=1e-14, atol=1e-14)
        # the factor is applied: lambda (1 - a) |F_s| = 0.05 x 0.039 x 0.5 = 9.7e-4 at least
        assert abs(Lf[s][0] - loading(t, f, gp)) > 5e-4


@pytest.mark.parametrize("chain", ["bridge", "matched"])
def test_case_c_chains_at_lambda_zero_are_frozen(chain):
    """MCS rkm with a case C chain at lambda = 0 gives the frozen chain's histograms (the
    factors are then exactly 1 on the load; the stage loads differ by rounding only, which
    moves no sample across a bin edge in 4000 paths over 1 t_p)."""
    base = ['model.case="C"', "model.noise_intensity=0", "time.end=1", "mcs.n_samples=4000",
            'mcs.scheme="rkm"', "pi.dt=0.01", "grid.x3={min=-5,max=5,n=11}"]
    a = solve_mcs(load_config(PAPER_TOML, [*base, 'pi.chain="frozen"']), progress=False)
    b = solve_mcs(load_config(PAPER_TOML, [*base, f'pi.chain="{chain}"']), progress=False)
    np.testing.assert_array_equal(a.pdf_x1.values, b.pdf_x1.values)
    np.testing.assert_allclose(a.state_mean.values, b.state_mean.values, rtol=1e-12)


@pytest.mark.parametrize(("case", "chain"), [("C", "bridge"), ("D", "matched")])
def test_pi_chain_stage_constants(case, chain):
    """PI's stage constants with a case C or D chain are the model's loading with the
    factors, L = F_m + a (L(s, c F_s) - F_m), at the stage times of each sub-step."""
    from gearpi.model.gear import loading

    cfg = load_config(PAPER_TOML, [f'model.case="{case}"', f'pi.chain="{chain}"',
                                   "time.end=10", 'noise.preset="F3"'])
    gp, flt = cfg.gear().params(), cfg.noise_filter()
    fs = np.array([-1.0, 0.5])
    t, dt = 40.0, 0.2
    Lb, kb, Lf, kf = step_constants(t, dt, fs, gp, 2, chain, flt)
    st = substep_stage_times(t, dt, 2).ravel()
    c, a = chain_factors(chain, flt, gp.lam, t + 0.5 * dt, dt, st, case)
    assert c.min() < 0.99  # the factors are not all 1 (F3, alpha dt = 1)
    for s, f in enumerate(fs):
        want = [gp.F_m + a[j] * (loading(st[j], c[j] * f, gp) - gp.F_m) for j in range(8)]
        np.testing.assert_allclose(Lf[s], want, rtol=1e-14, atol=1e-14)


def test_case_c_graded_schedule_keeps_the_phase_bound_at_fewer_steps():
    """Case C's graded step (``[pi] graded``, its default with the matched chain): every step
    keeps the chain's phase error per step, ``lambda t sqrt(2 Q_dt)`` at the step's end, within
    the matched chain's bound (a grading by the interval's start would break it at each
    interval's end); the steps are whole fractions ``t_p / n`` (n a multiple of 100, at most
    t_p/100), never lengthen through the run, hit every breakpoint, and number fewer than the
    ungraded step of the end's rule needs (F3 to 10 t_p: 1850 against 4000). MCS ``rkm``, PI's
    chain, takes the same steps; the reference scheme's sub-steps are graded too
    (``gearpi.problem.reference_step_at``), hit every breakpoint and are at most
    ``mcs.dt``."""
    from gearpi.defaults import CASE_C_PHASE_MAX_MATCHED, case_c_phase_per_step
    from gearpi.mcs.engine import step_times_for
    from gearpi.schedule import breakpoints

    cfg = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'"])
    pr = Problem.from_config(cfg)
    ts = fixed_schedule(pr)
    dt = np.diff(ts)
    lam = pr.gear.params().lam
    phase = [case_c_phase_per_step(pr.noise, lam, t, h) for t, h in zip(ts[1:], dt, strict=True)]
    assert max(phase) <= CASE_C_PHASE_MAX_MATCHED
    n = pr.t_p / dt
    assert np.allclose(n, np.round(n / 100) * 100, rtol=1e-9) and n.min() >= 100 - 1e-9
    assert np.all(np.diff(dt) <= 1e-12)  # the steps never lengthen
    assert np.isin(breakpoints(pr), ts).all()
    ungraded = fixed_schedule(Problem.from_config(
        load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'", "pi.graded=false"])))
    assert (dt.size, ungraded.size - 1) == (1850, 4000)
    rkm = Problem.from_config(load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'",
                                                       "mcs.scheme='rkm'"]))
    assert np.array_equal(step_times_for(rkm)[0], ts)
    ref_times = step_times_for(pr)[0]  # the reference scheme: graded too, on the breakpoints
    bp = breakpoints(pr)
    i = np.clip(np.searchsorted(ref_times, bp), 1, ref_times.size - 1)
    near = np.minimum(np.abs(ref_times[i] - bp), np.abs(ref_times[i - 1] - bp))
    assert near.max() < 1e-9 and np.diff(ref_times).max() <= pr.mcs.dt * (1 + 1e-9)
    # the guards read the step at the end: no phase warning; the kernel-width one names it
    from gearpi.guards import resolution_warnings

    assert not any("phase" in w for w in resolution_warnings(pr))
    coarse = resolution_warnings(Problem.from_config(load_config(
        PAPER_TOML, ["model.case='C'", "noise.preset='F1'", "grid.x3.n=15"])))
    assert any("pi.graded's step at the end = 0.01)" in w for w in coarse), coarse
