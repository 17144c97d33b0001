"""Issue 5: the 4D system (second-order filter, eqs. 10-12) and the 2D system (white noise):
the filter-plane kernel's banded form against its dense form, the linear model against its
exact Gaussian response at 1, 5 and 10 mesh periods, and PI against Monte Carlo where no exact
answer exists (2D white noise; 4D in cases B, C, D). (The 0.5 t_p 4D check of the linear model
is in ``tests/test_pi.py``.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import PAPER_TOML, linear_cfg
from gearpi.analysis import l1_distance, sampling_l1
from gearpi.config import load_config
from gearpi.pi import solve_pi
from test_pi import l1_to_exact

WHITE = ("noise.preset='none'", "noise.kind='white'")
TP = 2 * math.pi / 0.65


@pytest.mark.parametrize("h_periods", [0.01, 0.05])
def test_banded_filter_kernel_is_the_dense_kernel(h_periods):
    """Eq. (2) of :mod:`gearpi.pi.kernel2d` is the dense ``K = G (M3^-1 (x) M4^-1)`` up to
    rounding (measured 2e-15 relative; each entry sums <= 175 products of O(1) terms, so
    1e-13 is rounding), on a non-square 15 x 17 filter grid and 300 columns (two full
    column tiles and a partial one); and it is banded at the default dt (W < n3: the cost
    claim), widening with the step."""
    from gearpi.model.presets import filter_preset
    from gearpi.pi.kernel2d import BandedKernel2D, gaussian_kernel_2d

    flt = filter_preset("F_alpha2")
    z3, z4 = np.linspace(-5, 5, 15), np.linspace(-5, 5, 17)
    Phi, Q = flt.transition(h_periods * TP)
    K = gaussian_kernel_2d(z3, z4, Phi, Q)
    k = BandedKernel2D.build(z3, z4, Phi, Q)
    src = np.random.default_rng(1).random((z3.size * z4.size, 300))
    dst = np.empty_like(src)
    k.apply(src, dst)
    ref = K @ src
    assert np.abs(dst - ref).max() <= 1e-13 * np.abs(ref).max()
    assert np.abs(k.matvec(src[:, 0]) - ref[:, 0]).max() <= 1e-13 * np.abs(ref[:, 0]).max()
    assert k.W <= (5 if h_periods == 0.01 else 13) < z3.size  # measured 5 and 13
    # on listed columns only (the active set's, in runs and gaps): the same values there, the
    # rest of dst untouched
    cols = np.flatnonzero((np.arange(300) // 40) % 3 != 1).astype(np.int64)
    part = np.full_like(src, np.nan)
    k.apply(src, part, cols)
    assert np.abs(part[:, cols] - dst[:, cols]).max() <= 1e-13 * np.abs(ref).max()
    assert np.isnan(np.delete(part, cols, axis=1)).all()


def test_filter_kernel_conserves_the_stationary_mass_but_its_outflow():
    """The second-order filter's kernel on its default 21 x 21 grid (+-5 stationary std)
    applied to the filter's own stationary density loses only what the true transition
    carries out through the faces. That outflow, measured with this kernel converged on 37 and
    49 nodes, is 7.4-7.7e-7 of the mass a step for F_alpha3 at t_p/50 (5.2-5.3e-7 at t_p/100);
    with too few quadrature pieces along a direction of Q just too wide for Gauss-Hermite the
    kernel lost 5.0e-6 a step there on 25 x 25 (0.0024 over 10 t_p, booked as ``loss_x3x4``).
    The bound 1e-6 is 1.3x the outflow (measured 7.4e-7 on 21 nodes). The kernel converges to
    the outflow: at t_p/100 the 25-node value is within 10 % of the 37-node one (measured 6 %),
    closer than the 21-node one (measured 13 %)."""
    from gearpi.defaults import DEFAULT_N
    from gearpi.model.presets import filter_preset
    from gearpi.pi.kernel2d import BandedKernel2D, _trapezoid

    flt = filter_preset("F_alpha3")
    C = flt.stationary_covariance()
    half = 5 * np.sqrt(np.diag(C))
    n0 = DEFAULT_N["x3_second"]
    assert DEFAULT_N["x4"] == n0 == 21
    losses = {}
    for n, div in ((n0, 50), (n0, 100), (25, 100), (37, 100)):
        z3, z4 = np.linspace(-half[0], half[0], n), np.linspace(-half[1], half[1], n)
        w = np.outer(_trapezoid(z3), _trapezoid(z4)).ravel()
        Z = np.stack(np.meshgrid(z3, z4, indexing="ij"), -1).reshape(-1, 2)
        p = np.exp(-0.5 * np.einsum("ni,ij,nj->n", Z, np.linalg.inv(C), Z))
        q = BandedKernel2D.build(z3, z4, *flt.transition(TP / div)).matvec(p)
        losses[n, div] = (w @ p - w @ q) / (w @ p)
    assert 0.0 < losses[n0, 50] <= 1e-6
    assert losses[25, 100] == pytest.approx(losses[37, 100], rel=0.1)
    assert abs(losses[25, 100] - losses[37, 100]) < abs(losses[n0, 100] - losses[37, 100])


def sampling_l1_sd(p_hat, n_samples: int, x) -> float:
    """Standard deviation of the L1 distance between a histogram of ``n_samples`` and its
    true density from sampling alone (plug-in ``p_hat`` on the uniform nodes ``x``): bin counts
    ``X_i ~ Binomial(n, p_i)``, ``Var|X_i - n p_i| = n p_i (1 - p_i) - (E|X_i - n p_i|)^2``,
    bins taken as independent (the multinomial's correlations are negative and O(p_i p_j))."""
    from gearpi.analysis import binomial_mad

    h = x[1] - x[0]
    w = np.full(x.size, h)
    w[[0, -1]] *= 0.5
    prob = np.clip(np.asarray(p_hat) * h, 0.0, 1.0)
    var_abs = n_samples * prob * (1 - prob) - binomial_mad(n_samples, prob) ** 2
    return float(np.sqrt(np.sum((w / h / n_samples) ** 2 * np.clip(var_abs, 0.0, None))))


def test_white_noise_pi_matches_mcs_within_sampling_noise():
    """2D white noise, case A with backlash (no exact solution), paper parameters, default
    121 x 81 grid, 1 t_p: PI against an MCS "reference" run of 1e5 paths at dt = t_p/400.

    Tolerance = what sampling alone allows: the expected sampling L1 (``sampling_l1``) plus 4
    of its standard deviations (:func:`sampling_l1_sd`, 0.0019 here), plus PI's own error.
    Measured over 10 seeds: L1 mean 0.0191 (x1), 0.0114 (x2) against sampling L1 0.0190,
    0.0105; sd over seeds 0.0021, 0.0020 (the formula's 0.0019 agrees). PI's own allowance
    0.004: PI 121 x 81 against PI 241 x 161 at dt = t_p/200 differs by 5e-4 (x1), 8e-4 (x2),
    and node values against bin averages (what a histogram estimates) by 5e-4, 3e-3. Power:
    PI with the noise intensity 20 % too high (0.06) gives L1 0.064 / 0.052, twice the
    tolerance (0.030 / 0.022); that run must fail the same check."""
    from gearpi.mcs import solve_mcs

    n = 100_000
    sets = [*WHITE, "time.end=1.0", f"mcs.n_samples={n}", "mcs.scheme='reference'",
            "mcs.dt=0.0025", "mcs.seed=3"]
    cfg = load_config(PAPER_TOML, sets)
    mc = solve_mcs(cfg, progress=False)
    pi = solve_pi(cfg, progress=False)
    wrong = solve_pi(load_config(PAPER_TOML, [*sets, "model.noise_intensity=0.06"]),
                     progress=False)
    for ax in ("x1", "x2"):
        x = pi[ax].values
        m = mc[f"pdf_{ax}"].values[-1]
        tol = sampling_l1(m, n, x) + 4 * sampling_l1_sd(m, n, x) + 0.004
        assert l1_distance(pi[f"pdf_{ax}"].values[-1], m, x) <= tol, ax
        assert l1_distance(wrong[f"pdf_{ax}"].values[-1], m, x) > tol, ax


#: the linear 4D check's grid: (x1, x2) box holding the linear response's +-5 sigma over 10 t_p
#: (as tests/test_pi.py's LINEAR_GRID) on 81 x 61 nodes, filter axes +-5 std on 15 nodes
LINEAR_4D_GRID = ("grid.x1={min=-2.5, max=3.0, n=81}", "grid.x2={min=-2.5, max=2.5, n=61}",
                  "grid.x3={min=-5, max=5, n=15}", "grid.x4={min=-5, max=5, n=15}")


@pytest.mark.slow
def test_second_order_filter_linear_matches_exact_at_1_5_10_periods():
    """Issue 5: linear model, case A, F_alpha2 (the preset with the widest response: its PSD
    peaks at the mesh stiffness's natural frequency), dt = t_p/100, 81 x 61 x 15 x 15 nodes:
    L1 <= 0.003 in x1 and x2 at 1, 5 and 10 t_p (issue 5's target). Measured: x1 1.0e-4,
    1.0e-3, 1.2e-3; x2 2.6e-4, 1.3e-3, 1.8e-3 (on 61 x 41 x 15 x 15 the 10 t_p errors are
    4.7e-3, 4.5e-3: the final std of x1 is 0.19, 2.8 x1 spacings on 81 nodes, 1.9 on 61).
    The filter marginals only <= 0.01 (15 nodes over +-5 std; measured 3.6e-3 .. 5.1e-3, the
    stationary tail leaking through the faces). 118 s on the 2-core machine at load ~8."""
    cfg = linear_cfg("noise.preset='F_alpha2'", "time.save=[1.0, 5.0, 10.0]", *LINEAR_4D_GRID)
    ds = solve_pi(cfg, progress=False)
    err = l1_to_exact(ds, cfg, ("x1", "x2", "x3", "x4"))
    assert err[:, :2].max() <= 0.003, err
    assert err[:, 2:].max() <= 0.01, err


def test_first_order_filter_tends_to_white_noise_as_alpha_grows():
    """Issue 5: at fixed low-frequency PSD level (gamma = alpha: S(0) = 1 / (2 pi), unit white
    noise) the 3D response tends to the 2D white-noise one as alpha grows, provided alpha dt
    stays small (the chain freezes F_s over a gear step: at alpha dt ~ 3 the 3D run is off by
    L1 0.11, BENCHMARKS.md). Case A, 1 t_p, 81 x 61 (x3: 21 nodes over +-5 std), each run at
    alpha dt = 0.1 with the 2D run at the same dt. Measured L1 (x1, x2): alpha 2: 0.016,
    0.018; alpha 8: 0.0038, 0.0070 (ratios 0.24, 0.39; the colored-noise correction decays
    like 1 / alpha until PI's own error, ~3e-3 here, takes over). Asserted: the alpha 2 gap
    is resolved (> 0.01) and alpha 8 at most half of it."""
    grid = ("grid.x1={min=-2, max=3.5, n=81}", "grid.x2={min=-2, max=2, n=61}")
    gaps = []
    for a in (2.0, 8.0):
        base = ["time.end=1.0", "noise.preset='none'", f"pi.dt={0.1 / (a * TP)!r}", *grid]
        white = solve_pi(load_config(PAPER_TOML, [*base, *WHITE[1:]]), progress=False)
        half = 5 * math.sqrt(a / 2)  # stationary std of F: gamma / sqrt(2 alpha)
        cfg = load_config(PAPER_TOML, [*base, "noise.kind='first_order'", f"noise.alpha={a}",
                                       f"noise.gamma={a}", f"grid.x3={{min={-half}, "
                                       f"max={half}, n=21}}"])
        ds = solve_pi(cfg, progress=False)
        gaps.append([l1_distance(ds[f"pdf_{x}"].values[-1], white[f"pdf_{x}"].values[-1],
                                 ds[x].values) for x in ("x1", "x2")])
    gaps = np.array(gaps)
    assert np.all(gaps[0] > 0.01) and np.all(gaps[1] <= 0.5 * gaps[0]), gaps


#: cases B-D in 4D: a coarse grid holding 1 t_p's transient (the default box differs by case),
#: on a fixed box: case C's default adaptive box ([pi] adapt_box, for the late-time contraction)
#: does worse on this coarse grid at 1 t_p (C, x2: L1 0.0448 against MCS, over the tolerance
#: 0.0446, where the fixed box's PI part is the 0.019 below)
CASES_4D_GRID = ("grid.x1={min=-2.5, max=3.5, n=81}", "grid.x2={min=-2.5, max=2.5, n=61}",
                 "grid.x3.n=15", "grid.x4.n=15", "pi.adapt_box=false")
#: PI's own error on that grid at 1 t_p, above the sampling L1, as measured (x1 / x2): B 0.010 /
#: 0.007, C 0.013 / 0.019, D 0.013 / 0.025 (D's near-deterministic peaks); the allowance covers
#: the largest with a margin of 1.2
PI_ALLOWANCE_4D = 0.03


def test_second_order_filter_cases_b_c_d_match_mcs():
    """Issue 5 "do all four cases": the 4D engine (F_alpha2) in cases B, C and D against an
    MCS "reference" run of 1e5 paths at t_p/400, 1 t_p (no exact answer exists). Tolerance:
    sampling L1 + 4 of its standard deviations + :data:`PI_ALLOWANCE_4D`. Power: PI run with
    case A's loading misses every case's MCS in x1 by 1.7x the tolerance or more (measured
    0.085 / 0.18 / 0.20 against a tolerance of ~0.05); in x2 B's miss is too close to its
    tolerance (0.050) to count, so x1 only."""
    from gearpi.mcs import solve_mcs

    n = 100_000
    base = ["noise.preset='F_alpha2'", "time.end=1.0", f"mcs.n_samples={n}",
            "mcs.scheme='reference'", "mcs.dt=0.0025", "mcs.seed=3", *CASES_4D_GRID]
    case_a = solve_pi(load_config(PAPER_TOML, ["model.case='A'", *base]), progress=False)
    for case in "BCD":
        cfg = load_config(PAPER_TOML, [f"model.case='{case}'", *base])
        mc, pi = solve_mcs(cfg, progress=False), solve_pi(cfg, progress=False)
        for ax in ("x1", "x2"):
            x, m = pi[ax].values, mc[f"pdf_{ax}"].values[-1]
            tol = sampling_l1(m, n, x) + 4 * sampling_l1_sd(m, n, x) + PI_ALLOWANCE_4D
            assert l1_distance(pi[f"pdf_{ax}"].values[-1], m, x) <= tol, (case, ax)
            if ax == "x1":
                assert l1_distance(case_a[f"pdf_{ax}"].values[-1], m, x) > tol, case
