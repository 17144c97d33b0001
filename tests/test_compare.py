"""Distances between PDFs (gearpi.analysis) and the ``gearpi run --method mcs`` /
``gearpi compare`` commands end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm
from typer.testing import CliRunner

from conftest import PAPER_TOML
from gearpi.analysis import (
    binomial_mad,
    compare_results,
    compare_rows,
    hellinger_distance,
    l1_distance,
    sampling_l1,
)
from gearpi.cli import app
from gearpi.io import read_result

X = np.linspace(-12, 12, 4801)  # fine enough that the trapezoid rule is exact to ~1e-9


def test_l1_of_shifted_gaussians_closed_form():
    """int |N(0,1) - N(mu,1)| = 2 (2 Phi(mu/2) - 1). The kink of |p - q| at mu/2 makes the
    trapezoid rule O(h^2): Euler-Maclaurin gives h^2/12 x (slope jump 2 |p'(mu/2)| ~ 0.26)
    ~ 5e-7 at h = 0.005, i.e. 1e-6 relative; 5e-6 allows a factor 5."""
    mu = 0.7
    got = l1_distance(norm.pdf(X), norm.pdf(X, mu), X)
    assert got == pytest.approx(2 * (2 * norm.cdf(mu / 2) - 1), rel=5e-6)


def test_hellinger_of_gaussians_closed_form():
    """H^2 = 1 - sqrt(2 s1 s2 / (s1^2 + s2^2)) exp(-(m1 - m2)^2 / (4 (s1^2 + s2^2)))."""
    m1, s1, m2, s2 = 0.2, 1.0, -0.5, 1.6
    h2 = 1 - math.sqrt(2 * s1 * s2 / (s1**2 + s2**2)) * math.exp(
        -((m1 - m2) ** 2) / (4 * (s1**2 + s2**2)))
    got = hellinger_distance(norm.pdf(X, m1, s1), norm.pdf(X, m2, s2), X)
    assert got == pytest.approx(math.sqrt(h2), rel=1e-7)
    assert hellinger_distance(norm.pdf(X), norm.pdf(X), X) == 0.0


def test_distances_on_a_2d_grid():
    y = np.linspace(-8, 8, 801)
    p = np.outer(norm.pdf(X[::4]), norm.pdf(y))
    q = np.outer(norm.pdf(X[::4], 0.7), norm.pdf(y))
    # the y factor integrates to 1: the 2D L1 is the 1D one (kink error as above, h = 0.02)
    assert l1_distance(p, q, X[::4], y) == pytest.approx(2 * (2 * norm.cdf(0.35) - 1), rel=1e-4)


def test_binomial_mad_is_exact():
    """de Moivre's formula against the brute-force sum over the binomial law."""
    from scipy.stats import binom

    for n, p in [(100, 0.03), (1000, 4e-4), (50, 0.5), (10, 0.95), (20, 0.0)]:
        k = np.arange(n + 1)
        brute = (binom.pmf(k, n, p) * np.abs(k - n * p)).sum()
        assert binomial_mad(n, p) == pytest.approx(brute, rel=1e-10, abs=1e-300)


@pytest.mark.parametrize("n", [2000, 200000])
def test_sampling_l1_predicts_the_l1_of_synthetic_histograms(n):
    """Histograms of n samples of N(0.3, 0.8^2) on a 61-node grid (bins centred on the nodes),
    repeated 200 times: the mean L1 to the exact bin averages equals sampling_l1 with the exact
    bin probabilities (de Moivre: exact in expectation) within 4 standard errors of the mean
    of the 200 repetitions, and the plug-in estimate from one histogram is within 10 %
    (its bias: noise in the plug-in probabilities, < 5 % at these n; measured)."""
    nodes = np.linspace(-3, 3.6, 61)
    h = nodes[1] - nodes[0]
    edges = np.linspace(nodes[0] - h / 2, nodes[-1] + h / 2, 62)
    truth = np.diff(norm.cdf(edges, 0.3, 0.8)) / h
    rng = np.random.default_rng(5)
    l1s, plug = [], []
    for _ in range(200):
        counts = np.histogram(rng.normal(0.3, 0.8, n), edges)[0]
        p_hat = counts / (n * h)
        l1s.append(l1_distance(p_hat, truth, nodes))
        plug.append(sampling_l1(p_hat, n, nodes))
    expected = sampling_l1(truth, n, nodes, p_true=truth)
    mean, se = np.mean(l1s), np.std(l1s) / math.sqrt(len(l1s))
    assert abs(mean - expected) < 4 * se
    assert np.mean(plug) == pytest.approx(expected, rel=0.1)


def test_sampling_l1_between_two_histograms():
    """Two independent histograms (normal approximation): the mean L1 between them matches
    sampling_l1(..., n_other) to 5 % (bins with < 5 expected samples are a small part)."""
    nodes = np.linspace(-3, 3, 41)
    h = nodes[1] - nodes[0]
    edges = np.linspace(nodes[0] - h / 2, nodes[-1] + h / 2, 42)
    truth = np.diff(norm.cdf(edges)) / h
    rng = np.random.default_rng(8)
    na, nb = 20000, 50000
    l1s = [l1_distance(np.histogram(rng.normal(size=na), edges)[0] / (na * h),
                       np.histogram(rng.normal(size=nb), edges)[0] / (nb * h), nodes)
           for _ in range(200)]
    expected = sampling_l1(truth, na, nodes, n_other=nb, p_true=truth)
    assert np.mean(l1s) == pytest.approx(expected, rel=0.05)


# -- the commands ----------------------------------------------------------------------------
def _run_mcs(tmp_path, name, *sets):
    out = tmp_path / f"{name}.nc"
    args = ["run", str(PAPER_TOML), "--method", "mcs", "-o", str(out), "--quiet",
            "--set", "mcs.n_samples=20000", "--set", "time.end=1", "--set", "time.save=[0.5, 1]",
            "--set", "pi.dt=0.01"]  # rkm takes PI's step: t_p/100, as the test below says
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return out


def test_run_mcs_then_compare_end_to_end(tmp_path):
    a = _run_mcs(tmp_path, "a", 'mcs.scheme="rkm"')
    b = _run_mcs(tmp_path, "b", 'mcs.scheme="reference"', "mcs.seed=2")
    ds = read_result(a)
    assert ds.attrs["method"] == "mcs" and ds.attrs["n_samples"] == 20000
    res = CliRunner().invoke(app, ["compare", str(a), str(b)])
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("| ")]
    assert len(lines) == 1 + 2 * 4  # header + 2 times x (x1, x2, x3, x1_x2)
    ds = read_result(a)
    rows = compare_rows(ds, read_result(b))
    for r in rows:
        # two correct MCS runs (rkm at t_p/100 is converged, see test_mcs) differ by noise:
        # L1 is a sum of |normal| bin terms (sd sigma_i ~ sqrt(p_i) for two equal samples), so
        # its relative sd is sqrt((1 - 2/pi) sum sigma^2) / (sqrt(2/pi) sum sigma): 0.07-0.13
        # for x1 and x2 (36-110 effective bins), 0.19 for x3 (15 effective bins of 31 nodes).
        # Band: 4 of those sd, or +-30 % (the joint's 2300-2700 sparse bins, where the two
        # schemes' small difference adds ~10 %), whichever is wider
        p = np.clip(ds[f"pdf_{r['pdf']}"].sel(time=r["time"], method="nearest").values, 0, None)
        sig = np.sqrt(p.ravel())
        rel_sd = math.sqrt((1 - 2 / math.pi) * (sig**2).sum()) / (math.sqrt(2 / math.pi)
                                                                   * sig.sum())
        band = max(0.3, 4 * rel_sd)
        assert (1 - band) * r["noise_l1"] < r["l1"] < (1 + band) * r["noise_l1"], r


def test_compare_identical_results_is_zero(tmp_path):
    a = _run_mcs(tmp_path, "a")
    ds = read_result(a)
    table = compare_results(ds, ds)
    assert "| x1 | 0.0000 | 0.0000 |" in table
    assert "both MCS runs use seed 1" in table


def test_compare_refuses_different_grids(tmp_path):
    a = _run_mcs(tmp_path, "a")
    b = _run_mcs(tmp_path, "b", "grid.x1={min=-3, max=3, n=61}")
    res = CliRunner().invoke(app, ["compare", str(a), str(b)])
    assert res.exit_code == 2
    assert "grids differ on x1" in res.output and len(res.output.strip().splitlines()) == 1
    # the message names the override that puts B on A's cells, and it does
    override = res.output.split("--set '")[1].split("'")[0]
    c = _run_mcs(tmp_path, "c", override)
    assert CliRunner().invoke(app, ["compare", str(a), str(c)]).exit_code == 0


def test_sampling_l1_between_two_sparse_2d_histograms():
    """The joint (x1, x2) case: a 2D Gaussian on 41 x 31 bins with 3000 and 5000 samples, most
    bins expecting < 30 samples (Poisson branch). The mean L1 over 200 repetitions matches
    sampling_l1 within 4 standard errors of that mean (the binomial -> Poisson step is exact
    to O(pi), pi < 0.01 here)."""
    x, y = np.linspace(-3, 3, 41), np.linspace(-2, 2, 31)
    hx, hy = x[1] - x[0], y[1] - y[0]
    ex = np.linspace(x[0] - hx / 2, x[-1] + hx / 2, 42)
    ey = np.linspace(y[0] - hy / 2, y[-1] + hy / 2, 32)
    truth = np.outer(np.diff(norm.cdf(ex)), np.diff(norm.cdf(ey, 0, 0.7))) / (hx * hy)
    rng = np.random.default_rng(9)
    na, nb = 3000, 5000

    def hist(n):
        return np.histogram2d(rng.normal(size=n), rng.normal(0, 0.7, n), (ex, ey))[0] / (
            n * hx * hy)

    l1s = [l1_distance(hist(na), hist(nb), x, y) for _ in range(200)]
    expected = sampling_l1(truth, na, x, y, n_other=nb, p_true=truth)
    assert abs(np.mean(l1s) - expected) < 4 * np.std(l1s) / math.sqrt(200)
