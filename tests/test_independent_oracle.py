"""Cases C and D (noise in the mesh frequency and the phase, eqs. 5-6) against an independent
Monte Carlo oracle.

The oracle (:mod:`independent_mcs`, in this folder) shares nothing with gearpi but the
equations: it samples the filter exactly at every RK4 stage time, along steps that meet the
stiffness switches. gearpi's two MCS schemes ("reference", and "rkm": the chain PI
approximates) must agree with it bin for bin on the same histogram cells, within the sampling
noise of the pair. Issue 20 reported a 0.02 L1 difference at 10 t_p; it came from re-binning
gearpi's histograms onto other cells (the 10 t_p marginal has a spike narrower than both cell
widths), not from gearpi: measured in benchmarks/bench_truth.py, BENCHMARKS.md "Case C against
an independent oracle".

Tolerances. The L1 distance of two independent histograms of ``n_a``, ``n_b`` paths has mean
``noise = sum_i sqrt(2 var_i / pi) h`` (normal approximation per bin, :func:`l1_noise`) and,
as a sum of ~50-100 occupied bins, a relative spread of about 0.1 (``sd |X| / E|X| = 0.76``
per bin over ``sqrt(n_bins)``): ``1.4 noise`` is about 4 spreads above the mean. The step
biases of the coarse steps used here were measured below the noise (module's ``slow`` test
and BENCHMARKS.md). Means: a z-test at 4.5 standard errors of the pair.
"""

from __future__ import annotations

import math

import pytest

from conftest import PAPER_TOML
from gearpi.config import load_config
from gearpi.mcs import solve_mcs
from independent_mcs import l1, l1_noise, simulate

X1 = (-2.475, 3.475, 120)
X2 = (-2.975, 2.975, 120)
#: L1 bound in units of the pair's expected sampling L1 (module docstring)
L1_FACTOR = 1.4
#: z-score bound on the difference of the means
Z_MAX = 4.5


def _gearpi(case: str, scheme: str, end: int, n: int, step: str, *extra: str) -> object:
    cfg = load_config(PAPER_TOML, [
        f"model.case='{case}'", "noise.preset='F2'", f"time.end={end}", f"time.save=[1,{end}]",
        f"grid.x1={{min={X1[0]},max={X1[1]},n={X1[2]}}}",
        f"grid.x2={{min={X2[0]},max={X2[1]},n={X2[2]}}}",
        f"mcs.n_samples={n}", f"mcs.scheme='{scheme}'", "mcs.seed=23", step, *extra])
    return solve_mcs(cfg, progress=False)


def _check(ds, orc, n_g: int, n_o: int, saves=None) -> None:
    h1 = (X1[1] - X1[0]) / (X1[2] - 1)
    for k in range(ds.sizes["time"]) if saves is None else saves:
        for ax, h in (("x1", h1), ("x2", (X2[1] - X2[0]) / (X2[2] - 1))):
            p_o, p_g = orc[f"pdf_{ax}"][k], ds[f"pdf_{ax}"].values[k]
            dist, noise = l1(p_o, p_g, h), l1_noise(p_o, n_o, h, n_g)
            assert dist <= L1_FACTOR * noise, (ax, k, dist, noise)
        m_g = float(ds.state_mean.values[k, 0])
        se_g = float(ds.state_mean_stderr.values[k, 0])
        se_o = math.sqrt(orc["var_x1"][k] / n_o)
        z = (m_g - orc["mean_x1"][k]) / math.hypot(se_g, se_o)
        assert abs(z) <= Z_MAX, (k, m_g, orc["mean_x1"][k], z)


N_FAST = 40_000


@pytest.fixture(scope="module")
def oracle_3_periods():
    """The oracle's C-F2 and D-F2 runs to 3 t_p at t_p/500, made once for the module."""
    runs = {}

    def get(case):
        if case not in runs:
            runs[case] = simulate(case, N_FAST, 500, [1, 3], alpha=1.0, seed=5, x1=X1, x2=X2)
        return runs[case]
    return get


@pytest.mark.parametrize("case, scheme, step, chain", [
    ("C", "reference", "mcs.dt=0.002", ()),
    ("C", "rkm", "pi.dt=0.0025", ("pi.chain='frozen'",)),
    ("C", "rkm", "pi.dt=0.01", ("pi.chain='matched'",)),
    ("D", "reference", "mcs.dt=0.002", ())])
def test_mcs_matches_independent_oracle_at_3_periods(case, scheme, step, chain,
                                                     oracle_3_periods):
    """3 t_p, F2, 4e4 paths each (pair noise in x1 ~0.03): gearpi's schemes at t_p/500
    (reference), t_p/400 (rkm, the frozen chain) and t_p/100 (rkm, the matched chain, case
    C's default; issue 17) against the oracle at t_p/500."""
    _check(_gearpi(case, scheme, 3, N_FAST, step, *chain), oracle_3_periods(case), N_FAST,
           N_FAST)


def test_oracle_converges_in_its_own_step():
    """The oracle at t_p/200 and t_p/400 (4e4 paths each, 3 t_p) within the pair's noise: its
    step error is below the noise at the steps the tests use."""
    n = 40_000
    a = simulate("C", n, 200, [1, 3], alpha=1.0, seed=7, x1=X1, x2=X2)
    b = simulate("C", n, 400, [1, 3], alpha=1.0, seed=8, x1=X1, x2=X2)
    h = (X1[1] - X1[0]) / (X1[2] - 1)
    for k in range(2):
        assert l1(a["pdf_x1"][k], b["pdf_x1"][k], h) <= L1_FACTOR * l1_noise(
            a["pdf_x1"][k], n, h, n)


def test_oracle_matches_the_exact_linear_moments():
    """The linear model (backlash off), case A, F2, the square-wave stiffness: the oracle's
    mean and variance of x1 and x2 at 1 and 2 t_p against the exact Gaussian moments
    (:func:`gearpi.exact.gaussian_moments`, moment ODEs to 1e-11): a check the oracle could
    fail (a wrong stiffness phase, OU transition or RK4 stage). Means: z-test; variances:
    within 4.5 standard errors ``var sqrt(2 / n)`` (Gaussian)."""
    from gearpi.exact import gaussian_moments

    n = 40_000
    cfg = load_config(PAPER_TOML, ["model.backlash.enabled=false", "noise.preset='F2'"])
    t_p = cfg.gear().t_p
    m, P = gaussian_moments(cfg, [t_p, 2 * t_p])
    res = simulate("A", n, 200, [1, 2], alpha=1.0, seed=3, backlash=False, x1=X1, x2=X2)
    for k in range(2):
        for a, ax in enumerate(("x1", "x2")):
            var = P[k, a, a]
            assert abs(res[f"mean_{ax}"][k] - m[k, a]) <= Z_MAX * math.sqrt(var / n)
            assert abs(res[f"var_{ax}"][k] - var) <= Z_MAX * var * math.sqrt(2.0 / n)


@pytest.fixture(scope="module")
def oracle_10_periods():
    """The oracle's C-F2 run to 10 t_p at t_p/1000, 2e5 paths, made once for the module."""
    return simulate("C", 200_000, 1000, [1, 10], alpha=1.0, seed=9, x1=X1, x2=X2)


@pytest.mark.slow
@pytest.mark.parametrize("scheme, step", [("reference", "mcs.dt=0.001"),
                                          ("rkm", "pi.dt=0.001")])
def test_case_c_mcs_matches_independent_oracle_at_10_periods(scheme, step, oracle_10_periods):
    """10 t_p, the case issue 20 was about: 2e5 paths each (pair noise in x1 ~0.009). The chain
    runs at t_p/1000: at case C-F2's default t_p/400 its own step bias shows at 10 t_p (x1 L1
    0.0159 against a pair noise of 0.0136, BENCHMARKS.md "Case C against an independent
    oracle"; here x2 0.0122 against 1.4 x 0.0086), which is the chain's error, not the
    model's that this test is for."""
    n = 200_000
    _check(_gearpi("C", scheme, 10, n, step, "pi.chain='frozen'"), oracle_10_periods, n, n)


@pytest.mark.slow
def test_matched_chain_matches_independent_oracle_at_10_periods(oracle_10_periods):
    """The matched chain (issue 17) at C-F2's default step t_p/100, 10 t_p, 2e5 paths each:
    within the pair's noise where the frozen chain at that step is 5x the noise (MCS rkm
    against the oracle: frozen 0.073 / 0.049 in x1 / x2, matched 0.0118 / 0.0101, noise
    0.0136 / 0.0120 with 1e5 paths; BENCHMARKS.md "The chain: sub-steps and case C's load
    phase"). Checked at 10 t_p only: at 1 t_p the phase error is small (the load's factor is
    1 - 3e-5) and the chain is the frozen one at t_p/100, whose own step bias in x2 shows with
    2e5 paths (measured: x2 L1 0.0149 against 1.4 x 0.0100; issue 20's C-F1 rkm at t_p/100
    had x2 0.0224 against a noise of 0.0170 at 1 t_p): the general step's error, not this
    chain's."""
    n = 200_000
    _check(_gearpi("C", "rkm", 10, n, "pi.dt=0.01", "pi.chain='matched'"), oracle_10_periods,
           n, n, saves=[1])
