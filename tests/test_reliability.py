"""Reliability measures (gearpi.reliability) against closed forms, invariants and quadrature.

Closed-form test problems first: a correlated bivariate Gaussian ``(x1, x2)`` on a grid (the
shape of the linear model's response, eq. 20 propagated), and bin probabilities of a Gaussian
(an MCS histogram without sampling noise).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import multivariate_normal, norm

from conftest import linear_cfg
from gearpi import reliability as R
from gearpi.exact import gaussian_moments, solve_exact

MEAN = np.array([0.7, 0.1])
STD = np.array([0.5, 0.4])
RHO = -0.3
COV = np.array([[STD[0] ** 2, RHO * STD[0] * STD[1]], [RHO * STD[0] * STD[1], STD[1] ** 2]])
LEVELS = np.array([-1.0, 0.0, 0.7, 1.0, 1.5])


def gaussian_grid(n1: int, mean=MEAN, cov=COV):
    """Nodes x1 on [-2, 3.5] (n1), x2 on [-2, 2] and the bivariate normal PDF on them."""
    x1 = np.linspace(-2.0, 3.5, n1)
    x2 = np.linspace(-2.0, 2.0, 2 * (n1 - 1) // 3 + 1)
    g = np.stack(np.meshgrid(x1, x2, indexing="ij"), axis=-1)
    return x1, x2, multivariate_normal(mean, cov).pdf(g)


def bin_densities(edges, mean, std):
    """Exact bin probabilities of N(mean, std^2) over ``edges``, divided by the bin width."""
    return np.diff(norm.cdf(edges, mean, std)) / np.diff(edges)


# -- the closed form of the Gaussian crossing rate ----------------------------------------------
def test_gaussian_rates_match_quadrature():
    """The closed form (derived in the docstring) against adaptive quadrature of Rice's
    integral over the bivariate normal density; quad's default accuracy is ~1e-10."""
    up, down = R.gaussian_crossing_rates(MEAN, COV, LEVELS)
    pdf = multivariate_normal(MEAN, COV).pdf
    for a, u, d in zip(LEVELS, up, down, strict=True):
        qu = integrate.quad(lambda v, a=a: v * pdf([a, v]), 0, np.inf)[0]
        qd = integrate.quad(lambda v, a=a: -v * pdf([a, v]), -np.inf, 0)[0]
        assert u == pytest.approx(qu, rel=1e-8, abs=1e-12)
        assert d == pytest.approx(qd, rel=1e-8, abs=1e-12)


def test_gaussian_rates_reduce_to_rice_for_stationary_process():
    """rho = 0, zero mean: nu+(a) = nu-(a) = s_v / (2 pi s_x) exp(-a^2 / (2 s_x^2))."""
    sx, sv = 0.8, 1.7
    a = np.linspace(-2, 2, 9)
    up, down = R.gaussian_crossing_rates([0, 0], np.diag([sx**2, sv**2]), a)
    rice = sv / (2 * math.pi * sx) * np.exp(-(a**2) / (2 * sx**2))
    np.testing.assert_allclose(up, rice, rtol=1e-13)
    np.testing.assert_allclose(down, rice, rtol=1e-13)


# -- Rice on the grid ---------------------------------------------------------------------------
def test_grid_rice_rate_converges_to_closed_form_second_order():
    """Linear interpolation along x1 and the piecewise-linear v-integral are O(h^2): the error
    must fall by ~4 per halving (accept 3.5-4.5) and be < 2e-4 on the 121-node grid (measured
    1.3e-4 against rates ~0.1-0.3; the 5-sigma grid truncation adds only ~1e-7)."""
    exact_up, exact_down = R.gaussian_crossing_rates(MEAN, COV, LEVELS)
    errors = []
    for n in (61, 121, 241):
        x1, x2, p = gaussian_grid(n)
        up, down = R.crossing_rates(p[None], x1, x2, LEVELS)
        errors.append(max(np.abs(up[0] - exact_up).max(), np.abs(down[0] - exact_down).max()))
    assert errors[1] < 2e-4
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios


def test_rates_vanish_off_grid_and_histogram_rule_agrees():
    """Levels outside the grid have no density (rate 0); the histogram rule on the bin-exact
    histogram agrees with the closed form to O(h^2) (measured 1.5e-4 with bins of 0.046;
    bound 3e-4; the bin holding the level instead of interpolation would give 4.7e-3)."""
    x1, x2, _ = gaussian_grid(121)
    up, down = R.crossing_rates(np.ones((1, x1.size, x2.size)), x1, x2, [-5.0, 9.0])
    assert np.all(up == 0) and np.all(down == 0)
    e1, e2 = (R.segments(x, "histogram") for x in (x1, x2))
    rv = multivariate_normal(MEAN, COV)
    corner = lambda a, b: rv.cdf(np.stack(np.meshgrid(a, b, indexing="ij"), -1))  # noqa: E731
    c = corner(np.append(e1[0], e1[1][-1]), np.append(e2[0], e2[1][-1]))
    hist = np.diff(np.diff(c, axis=0), axis=1) / ((x1[1] - x1[0]) * (x2[1] - x2[0]))
    up, down = R.crossing_rates(hist[None], x1, x2, LEVELS, rule="histogram")
    exact_up, exact_down = R.gaussian_crossing_rates(MEAN, COV, LEVELS)
    np.testing.assert_allclose(up[0], exact_up, atol=3e-4)
    np.testing.assert_allclose(down[0], exact_down, atol=3e-4)


def test_net_crossing_flux_is_the_rate_of_change_of_exceedance():
    """Continuity: d/dt P(x1 > a) = nu+(a) - nu-(a). Linear model (exact Gaussian moments),
    correlated, time-varying; central difference in time (delta = 1e-3: O(delta^2) ~ 1e-7)
    vs the grid rates (O(h^2) ~ 1e-4 on 241 x 161 nodes; bound 5e-4 against fluxes ~0.1)."""
    cfg = linear_cfg()
    t, dlt = 3.1, 1e-3
    mean, cov = gaussian_moments(cfg, [t - dlt, t, t + dlt])
    x1, x2, _ = gaussian_grid(241)
    ex = [R.exceedance(norm.pdf(x1, m[0], math.sqrt(c[0, 0]))[None], x1, LEVELS)[0]
          for m, c in zip(mean[[0, 2]], cov[[0, 2]], strict=True)]
    _, _, p = gaussian_grid(241, mean[1, :2], cov[1, :2, :2])
    up, down = R.crossing_rates(p[None], x1, x2, LEVELS)
    flux = (ex[1] - ex[0]) / (2 * dlt)
    assert np.abs(flux).max() > 0.05  # the test problem is not stationary
    np.testing.assert_allclose(up[0] - down[0], flux, atol=5e-4)


# -- probabilities ------------------------------------------------------------------------------
@pytest.mark.parametrize("rule", R.RULES)
def test_regimes_sum_to_mass(rule):
    """Back side + no contact + contact = the density's integral (the same exact piecewise
    integrals, so to rounding: 1e-13), for a Gaussian and for a rough random histogram with
    mass lost off the grid."""
    rng = np.random.default_rng(4)
    x1 = np.linspace(-2.0, 3.5, 121)
    pdfs = np.stack([norm.pdf(x1, 0.9, 0.6), rng.random(x1.size) * 0.3])
    regimes = R.regime_probabilities(pdfs, x1, rule)
    assert regimes.shape == (2, 3) and np.all(regimes >= 0)
    np.testing.assert_allclose(regimes.sum(-1), R.total_mass(pdfs, x1, rule), rtol=1e-13)
    expected = np.trapezoid(pdfs, x1) if rule == "trapezoid" else pdfs.sum(-1) * (x1[1] - x1[0])
    np.testing.assert_allclose(R.total_mass(pdfs, x1, rule), expected, rtol=1e-13)


def test_exceedance_monotone_and_gaussian():
    """P(x1 > a) is non-increasing for a non-negative density and matches the normal survival
    function to O(h^2) (measured 1.5e-4 on 121 nodes; bound 3e-4)."""
    x1 = np.linspace(-2.0, 3.5, 121)
    levels = np.linspace(-3, 4, 301)
    ex = R.exceedance(norm.pdf(x1, MEAN[0], STD[0])[None], x1, levels)[0]
    assert np.all(np.diff(ex) <= 0)
    np.testing.assert_allclose(ex, norm.sf(np.clip(levels, -2, 3.5), MEAN[0], STD[0]),
                               atol=3e-4)
    rng = np.random.default_rng(0)
    rough = R.exceedance(rng.random((3, x1.size)), x1, levels)
    assert np.all(np.diff(rough, axis=-1) <= 1e-15)


def test_histogram_cdf_exact_at_bin_edges():
    """Densities of exact bin probabilities: the histogram CDF at every bin edge is the
    normal CDF difference exactly (to rounding), a test the trapezoid rule would fail."""
    x1 = np.linspace(-2.0, 3.5, 56)
    a, b = R.segments(x1, "histogram")
    edges = np.append(a, b[-1])
    p = bin_densities(edges, 1.2, 0.7)
    c = R.cdf(p, x1, edges, "histogram")
    np.testing.assert_allclose(c, norm.cdf(edges, 1.2, 0.7) - norm.cdf(edges[0], 1.2, 0.7),
                               atol=1e-15)
    assert abs(R.cdf(p, x1, edges, "trapezoid")[20] - c[20]) > 1e-4


@pytest.mark.parametrize("rule", R.RULES)
def test_quantiles_invert_the_cdf(rule):
    """quantiles(cdf(x) / mass) = x: the quadratic inversion is exact (1e-10), on a rough
    density with zero stretches."""
    rng = np.random.default_rng(1)
    x1 = np.linspace(-2.0, 3.5, 41)
    p = rng.random(x1.size) * (rng.random(x1.size) > 0.2)
    x = rng.uniform(-1.9, 3.4, 50)
    a, _ = R.segments(x1, rule)
    density = np.interp(x, x1, p) if rule == "trapezoid" else p[np.searchsorted(a, x) - 1]
    x = x[density > 1e-3]  # inside a zero stretch the quantile is not unique
    assert x.size > 30
    probs = R.cdf(p, x1, x, rule) / R.total_mass(p, x1, rule)
    np.testing.assert_allclose(R.quantiles(p, x1, probs, rule), x, atol=1e-10)


def test_quantiles_and_moments_of_a_gaussian():
    """1/50/99 % quantiles, mean, std and RMS of N(0.7, 0.5^2) on 121 nodes: O(h^2) errors
    (measured 8e-4 for the 1 % quantile; bound 1.5e-3); the RMS is sqrt(m^2 + s^2)."""
    x1 = np.linspace(-2.0, 3.5, 121)
    p = norm.pdf(x1, MEAN[0], STD[0])
    q = R.quantiles(p, x1, R.QUANTILES)
    np.testing.assert_allclose(q, norm.ppf(R.QUANTILES, MEAN[0], STD[0]), atol=1.5e-3)
    mean, std, rms = R.moments(p, x1)
    assert mean == pytest.approx(MEAN[0], abs=1e-6)
    assert std == pytest.approx(STD[0], abs=5e-4)
    assert rms == pytest.approx(math.hypot(MEAN[0], STD[0]), abs=5e-4)


def test_events_per_period():
    """A constant rate c gives c t_p; a saved window shorter than a period gives nan."""
    t_p = 2 * np.pi / 0.65
    t = np.linspace(0, 3 * t_p, 31)
    assert R.events_per_period(np.full(t.size, 0.2), t, t_p) == pytest.approx(0.2 * t_p)
    assert np.isnan(R.events_per_period(np.ones(3), t[:3], t_p))
    with pytest.raises(ValueError, match="rule = 'simpson': allowed: trapezoid, histogram"):
        R.cdf(np.ones(4), np.arange(4.0), [1.0], "simpson")


# -- on a result Dataset ------------------------------------------------------------------------
def exact_result(cfg):
    """The linear model's exact result Dataset and its Gaussian moments at the save times."""
    return solve_exact(cfg), *gaussian_moments(cfg, cfg.save_times())


def test_add_reliability_on_the_linear_model():
    """The stored variables of the exact linear-model result: regimes sum to ``mass`` (1e-12),
    P(contact loss) = Phi((1 - m) / s) to O(h^2) (bound 3e-4), Rice rates = closed form
    (bound 5e-4 on the default 121 x 81 grid), CF attrs present."""
    cfg = linear_cfg("time.save=[0.5, 2.25, 5]", "time.end=5")
    ds, mean, cov = exact_result(cfg)
    out = R.add_reliability(ds)
    assert out.attrs["reliability_rule"] == "trapezoid"
    np.testing.assert_allclose(out["p_regime"].sum("regime"), out["mass"], rtol=1e-12)
    s = np.sqrt(cov[:, 0, 0])
    np.testing.assert_allclose(out["p_contact_loss"], norm.cdf(1, mean[:, 0], s), atol=3e-4)
    np.testing.assert_allclose(out["p_backside_impact"], norm.cdf(-1, mean[:, 0], s), atol=3e-4)
    for k in range(len(out.time)):
        up, down = R.gaussian_crossing_rates(mean[k, :2], cov[k, :2, :2], [1.0])
        assert out["contact_loss_rate"][k] == pytest.approx(down[0], abs=5e-4)
        assert out["upcrossing_rate"][k].sel(level=1.0, method="nearest") > 0
    t_p = 2 * np.pi / cfg.model.Omega_h
    np.testing.assert_allclose(out["contact_loss_per_period"], out["contact_loss_rate"] * t_p)
    for name in ("p_contact_loss", "exceedance", "x1_quantile", "upcrossing_rate"):
        assert out[name].attrs["units"] == "1" and out[name].attrs["long_name"]
    np.testing.assert_allclose(out["x1_mean"], mean[:, 0], atol=1e-5)
    assert list(out["regime"].values) == list(R.REGIMES)
    assert np.isnan(out["contact_loss_last_period"])  # 3 saves do not cover a period


def test_contact_loss_events_over_the_last_period():
    """Mean load F_m = 1 (x1 near 1), saves every t_p / 20 over the last period: the stored
    count is the trapezoid integral of the grid rates. Against the same integral of the
    closed-form rates: grid error O(h^2), measured 4.5e-4 relative; bound 2e-3. (The time
    quadrature itself is 1.5 % below the converged integral with 21 saves; measured.)"""
    cfg = linear_cfg(f"time.save={np.linspace(4, 5, 21).tolist()}", "time.end=5",
                     "model.F_m=1")
    ds, mean, cov = exact_result(cfg)
    out = R.add_reliability(ds)
    rate = [R.gaussian_crossing_rates(m[:2], c[:2, :2], [1.0])[1][0]
            for m, c in zip(mean, cov, strict=True)]
    expected = np.trapezoid(rate, ds["time"].values)
    assert expected > 0.5  # contact is lost about once a period
    assert float(out["contact_loss_last_period"]) == pytest.approx(expected, rel=2e-3)


def test_no_negative_zero_rates():
    x1, x2, _ = gaussian_grid(61)
    up, down = R.crossing_rates(np.zeros((1, x1.size, x2.size)), x1, x2, [1.0])
    assert not np.signbit(up).any() and not np.signbit(down).any()


@pytest.mark.slow
def test_pi_regimes_match_mcs_within_sampling_error():
    """Backlash model, white noise (2D), 2 periods: PI's regime and exceedance probabilities
    against the MCS histogram of the same chain ("rkm", 2e5 samples). Bound: 5 standard
    errors sqrt(p (1 - p) / n) plus 0.005 = half an L1 error of 0.01 in the x1 marginal
    (|P_PI(A) - P_MCS(A)| <= L1 / 2 for every event A). Measured: back side 0.0167 vs 0.0172,
    contact 0.1593 vs 0.1583. The same bound for the probabilities counted from the MCS paths
    (``*_counted``). About 20 s (PI)."""
    pytest.importorskip("gearpi.pi")
    pytest.importorskip("gearpi.mcs")
    from conftest import PAPER_TOML
    from gearpi.api import solve
    from gearpi.config import load_config

    cfg = load_config(PAPER_TOML, ['noise.preset="none"', 'noise.kind="white"', "time.end=2",
                                   "mcs.n_samples=200000", 'mcs.scheme="rkm"', "mcs.seed=5"])
    pi = R.add_reliability(solve(cfg, "pi", progress=False), levels=LEVELS)
    mc = R.add_reliability(solve(cfg, "mcs", progress=False), levels=LEVELS)
    assert mc.attrs["reliability_rule"] == "histogram"
    counted = {"p_regime": mc["p_regime_counted"].values,  # counted from the paths
               "exceedance": mc["exceedance_counted"].sel(level_counted=LEVELS,
                                                          method="nearest").values}
    np.testing.assert_allclose(mc["level_counted"].sel(level_counted=LEVELS, method="nearest"),
                               LEVELS, atol=1e-12)  # the levels are x1 nodes
    for name in ("p_regime", "exceedance"):
        for p in (mc[name].values, counted[name]):
            se = np.sqrt(p * (1 - p) / cfg.mcs.n_samples)
            np.testing.assert_array_less(np.abs(pi[name].values - p), 5 * se + 0.005)


# -- tails (issue 18) -------------------------------------------------------------------------
TAIL_P = np.array([1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-10, 1e-12])


def test_spline_tail_keeps_relative_accuracy_to_1e_12():
    """The exceedance and CDF of the node values' quintic spline against the normal tails at
    1e-3..1e-12, on the spacing of the linear model's default grid at 10 t_p (h / sigma =
    0.196), levels on and between nodes. Measured max relative error 4.4e-5 (at 1e-10);
    bound 2e-4. The piecewise-linear rule misses the same tails by +3.5 % .. +18 %
    (h^2 z^2 / (12 sigma^2)): asserted above 3 %, so this test tells the rules apart."""
    mu, sd = 0.3015, 0.1145
    x = np.linspace(-2.57, 2.84, 241)
    p = norm.pdf(x, mu, sd)
    up = mu + sd * norm.isf(TAIL_P)
    lo = mu - sd * norm.isf(TAIL_P)
    ex = R.exceedance(p[None], x, up, R.TAIL_RULE)[0]
    np.testing.assert_allclose(ex, TAIL_P, rtol=2e-4)
    np.testing.assert_allclose(R.cdf(p[None], x, lo, R.TAIL_RULE)[0], TAIL_P, rtol=2e-4)
    lin = R.exceedance(p[None], x, up, "trapezoid")[0]
    assert np.all(lin / TAIL_P - 1.0 > 0.03)
    # whole grid: the spline's total is the trapezoid mass (the ends' values are ~1e-120)
    assert abs(R.total_mass(p, x) - R.exceedance(p, x, [x[0] - 1.0], R.TAIL_RULE)[0]) < 1e-14
    assert R.exceedance(p, x, [x[-1] + 1.0], R.TAIL_RULE)[0] == 0.0  # past the grid
    with pytest.raises(ValueError, match="at least 6 nodes"):
        R.exceedance(p[:5], x[:5], [0.0], R.TAIL_RULE)


def test_pi_result_exceedance_uses_the_tail_rule():
    """add_reliability integrates a PI result's exceedance with the spline, an MCS result's
    with its histogram; the regimes keep the piecewise-linear rule."""
    assert R.tail_rule("trapezoid") == R.TAIL_RULE and R.tail_rule("histogram") == "histogram"
    assert R.tail_rule("trapezoid", 5) == "trapezoid"  # too few nodes for the quintic
    cfg = linear_cfg("time.end=0.2", "grid.x1.n=41", "grid.x2.n=31", "grid.x3.n=9")
    ds = R.add_reliability(solve_exact(cfg), rule="trapezoid")
    p, x = ds.pdf_x1.values, ds.x1.values
    np.testing.assert_array_equal(ds.exceedance.values, R.exceedance(p, x, x, R.TAIL_RULE))
    np.testing.assert_array_equal(ds.p_contact_loss.values, R.cdf(p, x, [1.0])[:, 0])
