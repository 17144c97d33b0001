"""First passage of the linear model under white noise (issue 18): PI's survival against an
independent 2D Fokker-Planck finite-difference solution (tests/independent_fp.py) with the
same discrete monitoring, and MCS's counted survival against the same."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import linear_cfg
from gearpi.api import solve
from gearpi.first_passage import wilson_interval
from independent_fp import survival

#: gearpi's 2D white-noise linear model: constant stiffness k = 1, F_ah = 0, F_m = 0.3,
#: zeta = 0.05, gain g = lambda = 0.05 (case A: L = F_m + lambda N_t), from N(0.3, 0.11^2) x
#: N(0, 0.11^2) (near the stationary law, std g / sqrt(4 zeta k) = 0.1118), x1 > 0.5
MODEL = {"F_m": 0.3, "zeta": 0.05, "k": 1.0, "g": 0.05}
WHITE = ("model.stiffness.kind='constant'", "model.F_ah=0.0", "noise.preset='none'",
         "noise.kind='white'", "initial.mean=[0.3,0.0]", "initial.std=[0.11,0.11]",
         "first_passage.event='above'", "first_passage.level=0.5", "grid.x1.min=-0.6",
         "grid.x1.max=1.2", "grid.x2.min=-0.85", "grid.x2.max=0.85")
T_P = 2.0 * math.pi / 0.65  # Omega_h = 0.65
DT = T_P / 100  # PI's and MCS-rkm's step ([pi] dt = 0.01 t_p): the monitoring interval


def _fd(h1, h2, n_mon, **kw):
    kw = {"mean": (0.3, 0.0), "std": (0.11, 0.11), "level": 0.5, "x1_min": -0.6,
          "x2_max": 0.85, "x1_beyond": 0.1, **kw}
    return survival(**MODEL, dt_mon=DT, n_mon=n_mon, h1=h1, h2=h2, **kw)


def test_fd_solver_keeps_the_stationary_law():
    """The FD solver's own check: from the exact stationary law N(F_m, s^2) x N(0, s^2),
    s^2 = g^2 / (4 zeta k) = 0.0125, with the level out of reach (x1 > 1, 6.3 s), over 0.5 t_p
    on h = 0.01: mass, mean and both variances stay. Measured: variances +2.6e-4 relative
    (1 t_p), mass loss 2e-9. Tolerance 2e-3 relative: a wrong noise term (g^2 instead of
    g^2 / 2), a missing damping or a first-order upwind x1 (numerical diffusion h |x2| / 2
    ~ 4.5e-4, +50 % of s^2 within a period) are off by far more."""
    s = math.sqrt(MODEL["g"] ** 2 / (4 * MODEL["zeta"] * MODEL["k"]))
    _, surv, info = _fd(0.01, 0.01, 50, std=(s, s), level=1.0, x1_beyond=0.02)
    p, x1, x2 = info["p"], info["x1"], info["x2"]
    m = p.sum() * 1e-4
    mean = (p.sum(1) * x1).sum() * 1e-4 / m
    v1 = (p.sum(1) * (x1 - mean) ** 2).sum() * 1e-4 / m
    v2 = (p.sum(0) * x2**2).sum() * 1e-4 / m
    assert abs(m - 1.0) < 1e-6 and abs(surv[-1] - 1.0) < 1e-6
    assert abs(mean - 0.3) < 1e-4
    assert abs(v1 / s**2 - 1) < 2e-3 and abs(v2 / s**2 - 1) < 2e-3, (v1 / s**2, v2 / s**2)


@pytest.mark.slow
def test_white_noise_survival_pi_and_mcs_vs_fd():
    """White-noise linear model, x1 > 0.5 from near the stationary law, over 3 t_p: PI
    (161 x 153, h1 = 0.01125) and MCS (rkm: the same chain, 2e5 paths) against the FD
    solution of the Fokker-Planck equation with the same monitoring (the state at every
    step end, dt = t_p / 100).

    The FD converges at first order in h1 (measured, 3 t_p: h1 = 0.01 / 0.005 / 0.0025 give
    0.51699 / 0.50332 / 0.49703, differences 0.0137, 0.0063, ratio 2.2; h2 = 0.005 instead
    of 0.01 changes 0.50332 by +2e-4; 4 time steps per interval instead of 2 by +2e-4), so
    the reference is the first-order Richardson value ``2 S(h/2) - S(h)`` of h1 = 0.005 and
    0.0025, and its error is taken as ``|S(h) - S(h/2)|`` (the fine solution's own error at
    first order, twice the extrapolation's expected residual). PI converges in h1 (81 / 161
    / 321 / 641 / 1281 nodes: 0.48884 / 0.49227 / 0.49317 / 0.49263 / 0.49271 at 3 t_p,
    against MCS 1e6 0.49302 +- 0.0010): its own error here, 0.001, is inside the FD's. MCS:
    its 99 % Wilson band. Measured at 1 / 2 / 3 t_p (session 8): FD reference 0.73289 /
    0.59829 / 0.49074 (error 0.0040 / 0.0055 / 0.0063), PI 0.73411 / 0.59970 / 0.49227
    (|PI - FD| 0.0012 / 0.0014 / 0.0015), MCS 0.73278 / 0.59840 / 0.49269."""
    t = (1.0, 2.0, 3.0)
    idx = [round(k * 100) for k in t]
    _, s_h, _ = _fd(0.005, 0.01, 300)
    _, s_h2, _ = _fd(0.0025, 0.01, 300)
    ref = 2.0 * s_h2 - s_h
    fd_err = np.abs(s_h - s_h2)
    cfg = linear_cfg(*WHITE, "time.end=3", "grid.x1.n=161", "grid.x2.n=153",
                     'mcs.scheme="rkm"', "mcs.n_samples=200000", "mcs.seed=11")
    pi = solve(cfg, "pi", progress=False)
    mc = solve(cfg, "mcs", progress=False)
    assert abs(pi.fp_time.values[1] - DT) < 1e-12 and abs(mc.fp_time.values[1] - DT) < 1e-12
    pi_err = 0.001  # PI's own, measured against its finer grids and 1e6 MCS paths above
    n = cfg.mcs.n_samples
    alive = n - np.cumsum(mc.first_passage_count.values)
    rows = []
    for k, i in zip(t, idx, strict=True):
        s_pi, s_mc = float(pi.survival[i]), float(mc.survival[i])
        lo, hi = wilson_interval(alive[i], n, 0.99)
        rows.append((k, s_pi, s_mc, float(ref[i]), float(fd_err[i])))
        assert abs(s_pi - ref[i]) <= fd_err[i] + pi_err, rows[-1]
        assert lo - fd_err[i] <= ref[i] <= hi + fd_err[i], (*rows[-1], lo, hi)


# -- PI's cut against the exact chain ---------------------------------------------------------
def _exact_first_step(pi_cfg, level):
    """The chain's first step exactly: P(x1(0) <= a < x1(dt)) for the white-noise linear
    model from N(0.3, 0.11^2) x N(0, 0.11^2). The step is X (RK4, linear: ``x(dt) = c + M
    x``) after Z's half step (x2 += N(0, v)), so x1(dt) given x1(0) is Gaussian; the
    integral over x1(0) is done by adaptive quadrature to 1e-12."""
    from scipy import integrate, stats

    from gearpi.model.gear import white_noise_variance
    from gearpi.model.sde import gear_rk4_step

    gp = pi_cfg.gear().params()
    c = np.array(gear_rk4_step(0.0, DT, 0.0, 0.0, 0.0, gp))
    m11 = gear_rk4_step(0.0, DT, 1.0, 0.0, 0.0, gp)[0] - c[0]
    m12 = gear_rk4_step(0.0, DT, 0.0, 1.0, 0.0, gp)[0] - c[0]
    v = white_noise_variance(0.0, 0.5 * DT, gp)
    sd = abs(m12) * math.sqrt(0.11**2 + v)

    def f(x):
        return stats.norm.pdf(x, 0.3, 0.11) * stats.norm.sf(level, c[0] + m11 * x, sd)

    step, _ = integrate.quad(f, 0.3 - 12 * 0.11, level, epsabs=1e-15, epsrel=1e-12,
                             limit=400)
    return float(stats.norm.sf(level, 0.3, 0.11)), step


@pytest.mark.parametrize("frac", [0.0, 0.4, 0.72, 0.9])
def test_pi_first_step_matches_the_exact_chain_wherever_the_level_falls(frac):
    """One PI step (161 x 153) against the exact chain, with the level at several places in
    its cell (0.72: on a cell edge): the atom P(T = 0) within 3e-4 relative, the first
    step's first passages within 1e-3 relative. Measured: 1.3e-4..1.6e-4 and 1.8e-4..3.9e-4.
    The cut of sessions 6-7 (node values times cell parts) was off by -2.1e-2..+1.1e-2 in
    the step, depending on where the level fell: the layer a step carries into the region
    is thinner than a cell (|x2| dt ~ 0.01 against h1 = 0.011), and its mass was taken at
    the node's value instead of the cubic through the nodes."""
    level = 0.5 + frac * 1.8 / 160
    cfg = linear_cfg(*WHITE, "time.end=0.01", "grid.x1.n=161", "grid.x2.n=153",
                     f"first_passage.level={level!r}")
    ds = solve(cfg, "pi", progress=False)
    p0, step = _exact_first_step(cfg, level)
    assert abs(ds.attrs["fp_initial"] / p0 - 1.0) < 3e-4, (ds.attrs["fp_initial"], p0)
    got = float(ds.step_first_passage.values[0])
    assert abs(got / step - 1.0) < 1e-3, (got, step)


def test_pi_survival_is_smooth_in_the_level():
    """S(1 t_p) as the level moves across two cells of 81 x1 nodes (nine levels, a quarter
    cell apart): a smooth function of the level, a quadratic fits it to within 2e-3.
    Measured: 5.8e-4 (S rises by 0.15 over the two cells, by 0.013-0.023 a quarter cell). The
    cut of sessions 6-7 (node values times cell parts, at the step end) gave 0.031 on the same
    levels: S fell and rose again within each cell (quarter-cell steps -0.005..+0.065)."""
    h = 1.8 / 80
    f = np.arange(9) * 0.25
    s = []
    for k in f:
        cfg = linear_cfg(*WHITE, "time.end=1", "grid.x1.n=81", "grid.x2.n=153",
                         f"first_passage.level={float(0.5 + k * h)!r}")
        s.append(float(solve(cfg, "pi", progress=False).survival[-1]))
    fit = np.polyval(np.polyfit(f, s, 2), f)
    assert np.abs(fit - s).max() < 2e-3, (s, np.abs(fit - s).max())


def test_white_noise_pi_survival_inside_the_mcs_band():
    """White noise, x1 > 0.5, 3 t_p: PI on 161 x 153 and 321 x 153 inside the 99 % Wilson
    band of 1e6 MCS paths (rkm, the same chain) at 1, 2 and 3 t_p. Measured: PI 161 0.73411
    / 0.59970 / 0.49227, 321 0.73420 / 0.60028 / 0.49317; MCS (seed 7) 0.73450 / 0.60057 /
    0.49302, 95 % bands 0.73364-0.73537 / 0.59961-0.60153 / 0.49204-0.49400."""
    n = 1_000_000
    base = (*WHITE, "time.end=3", "grid.x2.n=153", 'mcs.scheme="rkm"', f"mcs.n_samples={n}",
            "mcs.seed=7")
    mc = solve(linear_cfg(*base), "mcs", progress=False)
    alive = n - np.cumsum(mc.first_passage_count.values)
    for n1 in (161, 321):
        pi = solve(linear_cfg(*base, f"grid.x1.n={n1}"), "pi", progress=False)
        for k in (100, 200, 300):
            lo, hi = wilson_interval(alive[k], n, 0.99)
            assert lo <= float(pi.survival[k]) <= hi, (n1, k, float(pi.survival[k]), lo, hi)
