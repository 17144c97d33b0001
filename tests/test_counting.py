"""Reliability measures counted along the MCS paths (issue 7): the kernels' counts against a
direct count of the same paths, against exact probabilities and Rice's closed form on the
linear Gaussian model, and against the measures from the PDFs (MCS histogram, PI).

Statistical thresholds (as tests/test_mcs.py). A counted probability ``k / n`` is binomial,
standard error ``sqrt(p (1 - p) / n)``, so its z-score against the exact ``p`` is standard
normal where ``n p (1 - p) >= 10`` (the only levels used); ``Z_MAX = 4.5`` keeps the chance
that a correct engine fails below ~1 % for up to ~1500 z-scores (two-sided tail 6.8e-6 each)
while a bias of 4.5 standard errors is caught. A counted crossing rate is a mean over paths of
non-binomial counts: its standard error comes from ``N_CHUNKS`` independent chunks (batch
means, ``t`` with ``N_CHUNKS - 1`` degrees of freedom); ``T_MAX = 5`` has the two-sided tail
1.2e-5 for 39 degrees of freedom, so the ~400 rates checked keep the chance of a false failure
below 0.5 %. The seeds are fixed: every test is deterministic.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from conftest import PAPER_TOML, linear_cfg
from gearpi import reliability as R
from gearpi.config import load_config
from gearpi.exact import chain_moments, gaussian_moments
from gearpi.mcs import kernels as K
from gearpi.mcs import make_plan, solve_mcs
from gearpi.mcs.engine import EXTRA_LEVELS, run_chunks
from gearpi.mcs.rng import chunk_states
from gearpi.mcs.solve import counted_measures
from gearpi.problem import Problem

Z_MAX = 4.5
T_MAX = 5.0
N_CHUNKS = 40


def run(cfg, **kw):
    return solve_mcs(cfg, progress=False, **kw)


# -- the kernels' counts are the counts of the paths ---------------------------------------------
@pytest.mark.parametrize("save", ["[0.7, 1.5]", "[0.3, 1.5]"])
def test_kernel_counts_are_the_counts_of_the_paths(save):
    """200 paths (one block of one chunk) of the backlash model, reference scheme: the run
    in one piece against the same paths replayed step by step (the samples' states carried
    from one one-step segment to the next consume the random stream in the same order, so
    the paths are bitwise the same) and counted with numpy: exceedance and regime counts at
    the save times, up- and down-crossings of every level over each save's window (the
    second window starts inside the run, so both of its marks are exercised). Exact integer
    equality. Saves at 0.3 and 1.5 t_p leave the steps in (0.3, 0.5] t_p outside every
    window, which the kernel does not count (``kernels.counting_steps``)."""
    cfg = load_config(PAPER_TOML, ['mcs.scheme="reference"', "mcs.dt=0.01", "mcs.n_samples=200",
                                   "time.end=1.5", f"time.save={save}", "mcs.seed=3"])
    problem = Problem.from_config(cfg)
    grid = problem.grid
    plan, times, dt = make_plan(problem)
    assert plan.n_chunks == 1 and plan.n_samples <= 256
    whole = run_chunks(plan, 0, 1)
    # the same paths, one step at a time: first the initial draw (a segment of no step)
    gens, states = chunk_states(plan.seed, 0, 1), np.empty((200, 4))
    x = []
    for i in range(times.size):
        seg, _, _ = make_plan(problem, times=times[max(i - 1, 0) : i + 1], save=[times[i]],
                              dt=dt)
        run_chunks(seg, 0, 1, gens=gens, states=states, fresh=i == 0)
        x.append(states[:, 0].copy())
    x = np.array(x)  # (n_steps + 1, n): x1 of every path at every step time
    levels = grid["x1"].nodes
    a_all = np.concatenate([levels, EXTRA_LEVELS])
    for s, t_s in enumerate(cfg.save_times()):
        k1 = int(np.argmin(np.abs(times - t_s)))
        xs = x[k1]
        np.testing.assert_array_equal(whole.above_x[0, s], [(xs > a).sum() for a in EXTRA_LEVELS])
        exceed = np.cumsum(whole.above[0, s, ::-1])[::-1][1:]
        np.testing.assert_array_equal(exceed, [(xs > a).sum() for a in levels])
        t0, t1 = plan.window[s]
        assert t1 == times[k1] and t0 == pytest.approx(max(0.0, t_s - cfg.gear().t_p), abs=dt)
        k0 = int(np.argmin(np.abs(times - t0)))
        assert (k0 == 0) == (s == 0)
        prev, new = x[k0:k1, :, None], x[k0 + 1 : k1 + 1, :, None]  # the steps in the window
        up = ((prev <= a_all) & (a_all < new)).sum(axis=(0, 1))
        down = ((new <= a_all) & (a_all < prev)).sum(axis=(0, 1))
        counted = np.cumsum(whole.cross[0, s], axis=-1)[:, : levels.size]
        np.testing.assert_array_equal(counted[0], up[: levels.size])
        np.testing.assert_array_equal(counted[1], down[: levels.size])
        np.testing.assert_array_equal(whole.cross_x[0, s], [up[levels.size:],
                                                            down[levels.size:]])
        assert up.sum() > 100 and down.sum() > 100  # the test counts something
    counted = K.counting_steps(times.size - 1, plan.mark_ptr, plan.mark_sign)
    k_gap = np.flatnonzero(~counted)
    if save == "[0.3, 1.5]":  # the steps ending in (0.3, 0.5) t_p are skipped, no others
        t_gap = times[k_gap] / cfg.gear().t_p
        assert k_gap.size > 10 and t_gap.min() > 0.3 and t_gap.max() < 0.5
    else:
        assert k_gap.size == 0


# -- against exact probabilities and the histogram (linear model) ----------------------------
def test_counted_probabilities_match_the_exact_chain_and_the_histogram():
    """Linear model, PI's chain ("rkm", 2e5 paths), saves at 0.25, 0.5 and 1 t_p: the counted
    regime probabilities and exceedances P(x1 > a) against the exact Gaussian law of the chain
    (exact.chain_moments: no discretisation error in the target), as z-scores of the binomial
    standard error; and against the same measures from the MCS histogram (the same paths, so
    they differ only inside the bin holding the level: by at most the fraction of paths in
    that bin plus those outside the grid box, which are in no histogram)."""
    n = 200_000
    cfg = linear_cfg('mcs.scheme="rkm"', f"mcs.n_samples={n}", "mcs.seed=11", "time.end=1",
                     "time.save=[0.25, 0.5, 1]")
    ds = R.add_reliability(run(cfg))
    from gearpi.mcs.engine import step_times_for

    times, _ = step_times_for(cfg)
    m, P = chain_moments(cfg, times)
    at = [int(np.argmin(np.abs(times - t))) for t in cfg.save_times()]
    mean, std = m[at, 0], np.sqrt(P[at, 0, 0])
    levels = ds["level_counted"].values
    exact_ex = norm.sf(levels[None, :], mean[:, None], std[:, None])
    c = norm.cdf([[-1.0, 1.0]], mean[:, None], std[:, None])
    exact_reg = np.stack([c[:, 0], c[:, 1] - c[:, 0], 1.0 - c[:, 1]], axis=-1)
    z = []
    for got, p in ((ds["exceedance_counted"].values, exact_ex),
                   (ds["p_regime_counted"].values, exact_reg)):
        ok = n * p * (1 - p) >= 10
        z.append((got[ok] - p[ok]) / np.sqrt(p[ok] * (1 - p[ok]) / n))
    z = np.concatenate(z)
    assert z.size > 100
    assert np.abs(z).max() < Z_MAX, np.abs(z).max()
    np.testing.assert_allclose(ds["p_contact_loss_counted"], exact_reg[:, :2].sum(-1),
                               atol=Z_MAX * 0.5 / np.sqrt(n))  # se <= 0.5 / sqrt(n)
    # the histogram's measures: the same paths, binned
    h = float(ds["x1"][1] - ds["x1"][0])
    bins = ds["pdf_x1"].values * h  # fraction of the paths per bin
    outside = ds["outside_fraction"].values
    for name, counted, lv in (("exceedance", "exceedance_counted", levels),
                              ("p_regime", "p_regime_counted", [-1.0, 1.0])):
        holder = np.clip(np.round((np.asarray(lv) - levels[0]) / h).astype(int), 0,
                         bins.shape[1] - 1)
        bound = bins[:, holder].max(axis=-1) + outside
        diff = np.abs(ds[name].values - ds[counted].values).max(axis=-1)
        assert np.all(diff <= bound + 1e-12), (name, diff, bound)


def test_counted_crossing_rates_match_rice():
    """Linear model (Gaussian (x1, x2), Rice's rate in closed form,
    reliability.gaussian_crossing_rates), PI's chain ("rkm", 1e5 paths in N_CHUNKS chunks),
    saves at 0.5 and 1.5 t_p: the counted rates are averages over the windows (0, 0.5] and
    (0.5, 1.5] t_p, so the target is Rice's rate of the exact SDE moments averaged over the
    same window (trapezoid on 401 instants per window: the rate has kinks at the stiffness
    switches, error ~1e-5 relative). The transient makes up- and down-rates differ (a swap
    is caught). The chain's O(dt^2) moment error (8e-4 in Var x1 at 10 t_p, tests/test_exact)
    and the crossings a discrete path misses (O(dt^2)) are far below the standard error
    (~0.6 %). Standard errors from the chunks (module docstring)."""
    n = 100_000
    cfg = linear_cfg('mcs.scheme="rkm"', f"mcs.n_samples={n}",
                     f"mcs.chunk_size={n // N_CHUNKS}", "mcs.seed=4", "time.end=1.5",
                     "time.save=[0.5, 1.5]")
    problem = Problem.from_config(cfg)
    grid = problem.grid
    plan, _, _ = make_plan(problem)
    assert plan.n_chunks == N_CHUNKS
    part = run_chunks(plan, 0, N_CHUNKS)
    length = plan.window[:, 1] - plan.window[:, 0]
    size = n // N_CHUNKS
    per_chunk = np.cumsum(part.cross, axis=-1)[..., : plan.n_lev] / (size * length[:, None, None])
    loss_chunk = part.cross_x[:, :, 1, 1] / (size * length)  # down-crossings of x1 = 1
    levels = grid["x1"].nodes
    z, checked = [], 0
    for s, (t0, t1) in enumerate(plan.window):
        t = np.linspace(t0, t1, 401)
        mean, cov = gaussian_moments(cfg, t)
        rates = np.array([R.gaussian_crossing_rates(mm[:2], cc[:2, :2], np.append(levels, 1.0))
                          for mm, cc in zip(mean, cov, strict=True)])  # (401, 2, n_lev + 1)
        target = np.trapezoid(rates, t, axis=0) / (t1 - t0)
        for got, want in ((per_chunk[:, s, 0], target[0, :-1]), (per_chunk[:, s, 1],
                                                                   target[1, :-1]),
                          (loss_chunk[:, s, None], target[1, -1:])):
            ok = want > 0.02  # levels with enough crossings for the chunk means
            se = got.std(axis=0, ddof=1)[ok] / np.sqrt(N_CHUNKS)
            z.append((got.mean(axis=0)[ok] - want[ok]) / se)
            checked += ok.sum()
        # up and down differ by far more than T_MAX standard errors (~1e-3): a swap is caught
        assert np.abs(target[0] - target[1]).max() > 0.02
    z = np.concatenate(z)
    assert checked > 100
    assert np.abs(z).max() < T_MAX, np.abs(z).max()
    # the result's rates are the merged counts: the mean of the chunk rates (equal chunks),
    # and its standard errors the batch means' computed here
    from gearpi.mcs.engine import Tally

    merged = Tally.zeros(plan)
    merged.merge(0, part)
    out = counted_measures(plan, merged, cfg.gear().t_p)
    for name, d in (("upcrossing_rate_counted", 0), ("downcrossing_rate_counted", 1)):
        np.testing.assert_allclose(out[name][1], per_chunk[:, :, d].mean(0), rtol=1e-12)
        np.testing.assert_allclose(out[f"{name}_stderr"][1], per_chunk[:, :, d].std(
            0, ddof=1) / np.sqrt(N_CHUNKS), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(out["contact_loss_rate_counted"][1], loss_chunk.mean(0),
                               rtol=1e-12)
    np.testing.assert_allclose(out["contact_loss_rate_counted_stderr"][1],
                               loss_chunk.std(0, ddof=1) / np.sqrt(N_CHUNKS), rtol=1e-9)
