"""The adaptive (x1, x2) box (gearpi.pi.box): its pieces against exact answers, and the engine
with it against the exact Gaussian response of the linear model."""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from conftest import linear_cfg
from gearpi.exact import gaussian_marginal_pdf, gaussian_moments
from gearpi.grid import Axis
from gearpi.pi import solve_pi
from gearpi.pi.box import LADDER, MIN_CELLS, bin_average_matrix, next_box, outside_mass, support


def test_bin_averages_are_exact_integrals_of_the_linear_interpolant():
    """A (dst, src) against brute-force integration of np.interp (zero outside src) over each
    dst bin (200k-point midpoint rule: error ~ h_q^2 f'' ~ 1e-9); and the trapezoid mass of the
    source equals the bins' mass when the bins cover the source."""
    rng = np.random.default_rng(1)
    src, dst = Axis("x1", -1.3, 0.9, 23), Axis("x1", -2.0, 1.5, 15)
    f = rng.random(src.n)
    A = bin_average_matrix(src, dst)
    e = dst.edges
    for j in range(dst.n):
        z = np.linspace(e[j], e[j + 1], 200_001)
        zm = 0.5 * (z[1:] + z[:-1])
        g = np.where((zm >= src.min) & (zm <= src.max), np.interp(zm, src.nodes, f), 0.0)
        assert abs((A @ f)[j] - g.mean()) < 1e-8
    assert math.isclose(dst.h * (A @ f).sum(), src.weights @ f, rel_tol=1e-13)
    # the same grid: bin averages of linear data are the node values (interior nodes)
    x = src.nodes
    same = bin_average_matrix(src, src) @ (2.0 + x)
    assert np.allclose(same[1:-1], 2.0 + x[1:-1], rtol=0, atol=1e-14)


def test_support_and_outside_mass_of_a_gaussian():
    """support(): the nodes bracketing the tail quantiles (conservative by one node);
    outside_mass(): the trapezoid tails, close to the normal CDF (h = 0.01, error ~ h^2)."""
    x = np.linspace(-8, 8, 1601)
    p = np.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)
    lo, hi = support(x, p, 1e-6)
    q = 4.753424  # the 1e-6 upper quantile of N(0, 1)
    assert -q - 0.02 <= lo <= -q + 0.005 and q - 0.005 <= hi <= q + 0.02
    below, above = outside_mass(x, p, -2.0, 1.0)
    assert abs(below - ndtr(-2.0)) < 1e-5 and abs(above - ndtr(-1.0)) < 1e-5


def _gauss(x, m, s):
    return np.exp(-0.5 * ((x - m) / s) ** 2)


def test_next_box_keeps_shrinks_moves_and_respects_the_domain():
    dom = (Axis("x1", -5.0, 5.0, 101), Axis("x2", -4.0, 4.0, 81))
    x1, x2 = dom[0].nodes, dom[1].nodes

    def bound(*_):
        return 0.0

    # a wide PDF: the domain is kept (hysteresis: not 1.5x wider than the support)
    box = next_box(dom, dom, _gauss(x1, 0, 0.9), _gauss(x2, 0, 0.7), 1e-9, 0.0, bound)
    assert box == dom
    # a narrow one: the box shrinks around it, to a width on the ladder, inside the domain
    box = next_box(dom, dom, _gauss(x1, 2.0, 0.1), _gauss(x2, -1.0, 0.1), 1e-9, 0.0, bound)
    for a, d, m in zip(box, dom, (2.0, -1.0), strict=True):
        assert d.min <= a.min < m - 0.5 < m + 0.5 < a.max <= d.max
        k = LADDER * math.log2((d.max - d.min) / (a.max - a.min))
        assert abs(k - round(k)) < 1e-9 and a.n == d.n
    # the PDF moves to the box's edge: the box follows it (still on the ladder)
    peak = box[0].max - 0.3
    moved = next_box(box, dom, _gauss(box[0].nodes, peak, 0.1), _gauss(box[1].nodes, -1.0,
                     0.1), 1e-9, 0.0, bound)
    assert moved[0].min > box[0].min and moved[0].max > box[0].max  # it sees only its nodes
    k = LADDER * math.log2(10.0 / (moved[0].max - moved[0].min))
    assert abs(k - round(k)) < 1e-9
    # motion: a step's drift widens the box by dt * max|x2| (x1) and dt * bound (x2)
    fast = next_box(dom, dom, _gauss(x1, 0, 0.1), _gauss(x2, 0, 0.1), 1e-9, 1.0,
                    lambda *_: 1.5)
    assert fast[1].max - fast[1].min > box[1].max - box[1].min + 2 * 1.5 * 0.9
    # a delta-like PDF: never narrower than MIN_CELLS domain cells
    tiny = next_box(dom, dom, (np.abs(x1 - 1.0) < 1e-9) * 1.0, (np.abs(x2) < 1e-9) * 1.0,
                    1e-9, 0.0, bound)
    assert all(a.max - a.min >= MIN_CELLS * d.h - 1e-12 for a, d in zip(tiny, dom,
                                                                          strict=True))


def test_adaptive_box_follows_the_contracting_linear_response():
    """2D white noise, linear model, 121 x 81 on the +-5 sigma box of 10 t_p: the response
    contracts from the initial std 0.5 to the stationary ~0.1 and the fixed grid resolves it
    with ~2 nodes per std: L1 of x1 4.8e-3 at 5 t_p (measured); the adaptive box shrinks onto
    it and reaches 4.4e-4 (x1) and 5.3e-4 (x2) on the same node count (measured). Bounds: 1e-3
    (2x the measured adaptive error) and 3e-3 for the fixed grid (so the test fails if the box
    stops adapting). The trimmed tails are bookkept: mass + losses = 1 to rounding."""
    sets = ("grid.x1={min=-2.5, max=3.0, n=121}", "grid.x2={min=-2.5, max=2.5, n=81}",
            "noise.preset='none'", "noise.kind='white'", "time.end=5", "time.save=[5]")
    errs = {}
    for adapt in (False, True):
        cfg = linear_cfg(*sets, f"pi.adapt_box={str(adapt).lower()}")
        ds = solve_pi(cfg, progress=False)
        m, P = gaussian_moments(cfg, ds.time.values)
        errs[adapt] = []
        for d, ax in enumerate(("x1", "x2")):
            x = ds[f"native_{ax}"].values[-1]
            pe = gaussian_marginal_pdf(m[-1, d], P[-1, d, d], x)
            err = (x[1] - x[0]) * np.abs(ds[f"native_pdf_{ax}"].values[-1] - pe).sum()
            errs[adapt].append(err)
        if adapt:
            assert ds["box_x1_max"].values[-1] - ds["box_x1_min"].values[-1] < 0.5 * 5.5
            assert abs(ds["mass"].values[-1] + ds.attrs["total_loss"] - 1.0) < 1e-12
            assert ds.attrs["max_abs_defect"] < 1e-6
            # the saved PDFs are bin averages on the configured grid: mass inside it
            w = ds["x1"].values[1] - ds["x1"].values[0]
            assert math.isclose(w, 5.5 / 120)
            assert abs(w * ds["pdf_x1"].values[-1].sum() - ds["mass"].values[-1]) < 1e-9
    assert max(errs[True]) < 1e-3
    assert errs[False][0] > 3e-3
