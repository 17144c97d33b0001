"""PI's tail probabilities against the exact Gaussian tails of the linear model (issue 18).

The linear model (backlash off, constant stiffness, no harmonic load) is Gaussian from a
Gaussian start: :func:`gearpi.exact.chain_moments` gives the exact law of the chain PI
realises, so ``P(x1 > a) = Phi((mu - a) / sigma)`` is known at every level.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from conftest import linear_cfg
from gearpi import reliability as R
from gearpi.api import solve
from gearpi.exact import chain_moments

TAIL_P = np.array([1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8])
#: the issue's bound on PI's relative tail error
TAIL_RTOL = 0.05
#: the linear model near its stationary law (mean F_m = 0.3, std 0.1145 in x1, 0.109 in x2)
STATIONARY_START = ("initial.mean=[0.3,0.0]", "initial.std=[0.11,0.11]")
#: a grid holding 1e-8 tails: x1, x2 +-7.8 std at h = sigma / 5, the filter +-7 std (the
#: default +-5 std cuts the loading's tail: -3 % at 1e-8, measured)
TAIL_GRID = ("grid.x1.min=-0.6", "grid.x1.max=1.2", "grid.x1.n=81", "grid.x2.min=-0.85",
             "grid.x2.max=0.85", "grid.x2.n=77", "grid.x3.min=-7", "grid.x3.max=7",
             "grid.x3.n=41")


def tail_errors(ds, cfg, rule=R.TAIL_RULE) -> np.ndarray:
    """Relative errors (n_saves, 2, 6) of ``ds``'s upper tails P(x1 > a) and lower tails
    P(x1 < a') at the levels of exact tail probability :data:`TAIL_P`, per save > 0."""
    steps = np.concatenate([[0.0], ds.step_t.values])
    m, P = chain_moments(cfg, steps)
    out = []
    for j, t in enumerate(ds.time.values):
        if t == 0.0:
            continue
        i = int(np.argmin(np.abs(steps - t)))
        mu, sd = m[i, 0], np.sqrt(P[i, 0, 0])
        p, x = ds.pdf_x1.values[j], ds.x1.values
        up = R.exceedance(p, x, mu + sd * norm.isf(TAIL_P), rule)
        lo = R.cdf(p, x, mu - sd * norm.isf(TAIL_P), rule)
        out.append(np.stack([up, lo]) / TAIL_P - 1.0)
    return np.array(out)


def test_linear_tails_1e3_to_1e8_within_5_percent():
    """PI (default quintic, dt = t_p / 100) on :data:`TAIL_GRID` from near the stationary law,
    at 1, 5, 10 t_p: P(x1 > a) and P(x1 < a) at exact tail probabilities 1e-3..1e-8 within
    the issue's 5 %. Measured: at most 0.24 % (at 1e-8, every save, both tails; the error
    grows with the depth, -2.2e-4 at 1e-3). The same PI densities integrated with the
    piecewise-linear rule miss the 1e-8 tail by about +10 % (asserted above 5 %: the test
    tells a tail-erasing or tail-inflating integration apart)."""
    cfg = linear_cfg("model.stiffness.kind='constant'", "model.F_ah=0.0", "time.end=10",
                     "time.save=[1,5,10]", *STATIONARY_START, *TAIL_GRID)
    ds = solve(cfg, "pi", progress=False)
    err = tail_errors(ds, cfg)
    assert err.shape == (3, 2, 6)
    assert np.abs(err).max() < TAIL_RTOL, err
    lin = tail_errors(ds, cfg, "trapezoid")
    assert np.all(lin[:, :, -1] > TAIL_RTOL), lin[:, :, -1]
    # the saved variable: the same spline rule
    rel = R.add_reliability(ds, levels=[0.9])
    np.testing.assert_array_equal(rel.exceedance.values[:, 0],
                                  R.exceedance(ds.pdf_x1.values, ds.x1.values, [0.9],
                                               R.TAIL_RULE)[:, 0])


@pytest.mark.slow
def test_linear_tails_from_the_paper_start():
    """The same from the paper's initial PDF (x1 std 0.5, x2 std 0.25: at 1 t_p the x1 tails
    are the initial PDF's 7-std tails carried round their orbit), on 361 x 373 x 41 over x1
    [-3.75, 4.35], x2 [-4.2, 4.2], x3 +-7 std: within 5 % at 1e-3..1e-8 at 1, 5, 10 t_p.
    Measured (258-506 s at load 5-12; benchmarks/bench_first_passage.py tails --start paper): at
    most 1.2e-5 at 1 t_p, 2.1e-3 at 5 t_p, 2.3e-3 at 10 t_p (at 1e-8)."""
    grid = ("grid.x1.min=-3.75", "grid.x1.max=4.35", "grid.x1.n=361", "grid.x2.min=-4.2",
            "grid.x2.max=4.2", "grid.x2.n=373", "grid.x3.min=-7", "grid.x3.max=7",
            "grid.x3.n=41")
    cfg = linear_cfg("model.stiffness.kind='constant'", "model.F_ah=0.0", "time.end=10",
                     "time.save=[1,5,10]", *grid)
    err = tail_errors(solve(cfg, "pi", progress=False), cfg)
    assert err.shape == (3, 2, 6)
    assert np.abs(err).max() < TAIL_RTOL, err
