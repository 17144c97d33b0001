"""The coupled estimate of the reference scheme's step error (gearpi.mcs.step_bias)."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from conftest import PAPER_TOML
from gearpi.analysis import sampling_l1
from gearpi.config import load_config
from gearpi.grid import resolve_grid
from gearpi.mcs import solve_mcs
from gearpi.mcs.step_bias import reference_step_bias


def cfg_of(*overrides):
    return load_config(PAPER_TOML, ['mcs.scheme="reference"', *overrides])


def counts(ds, cfg, n):
    """The x1, x2 histogram counts of an MCS result at its last save."""
    g = resolve_grid(cfg)
    return [np.rint(ds[f"pdf_{a}"].values[-1] * n * g[a].h).astype(np.int64)
            for a in ("x1", "x2")]


@pytest.mark.parametrize(("case", "grid"), [
    ("A", ()), ("D", ()),
    # x2 and the filter axis narrower than the ensemble: a path is binned only where it lies
    # in the whole box, as the engine bins it (and as PI's marginals integrate the box)
    ("A", ("grid.x2={min=-0.6, max=0.6, n=25}", "grid.x3={min=-1.5, max=1.5, n=9}")),
])
def test_fine_run_is_the_reference_run_and_multiple_one_its_copy(case, grid):
    """With multiple 1 the fine schedule is the reference's own at dt: its histograms are the
    engine's (solve_mcs, same seed and chunks) count for count, so the fine ensemble IS the
    reference scheme; the 'coarse' path of multiple 1 takes the fine path's own forcing
    values back from the summed integral and stays in the same bins (no flip, L1 0)."""
    n = 3000
    cfg = cfg_of(f'model.case="{case}"', "time.end=1", "time.save=[1]", "mcs.dt=0.005",
                 f"mcs.n_samples={n}", "mcs.chunk_size=1000", *grid)
    r = reference_step_bias(cfg, (1,), progress=False)
    ds = solve_mcs(cfg, progress=False)
    for a, c in enumerate(counts(ds, cfg, n)):
        assert np.array_equal(r["hist"][0, -1, a, :c.size], c)
        assert np.array_equal(r["hist"][1, -1, a], r["hist"][0, -1, a])
    assert r["l1"].max() == 0.0 and r["flipped"].max() == 0.0


@pytest.mark.parametrize("case", ["A", "C"])
def test_coarse_run_has_the_coarse_reference_law(case):
    """Driven by the fine paths' noise, the coarse paths (t_p/8 from t_p/160, F2, 3 t_p; case
    A couples through the summed integral, case C through the fine path's midpoint) have the
    law of an independent reference run at t_p/8: their x1 / x2 histograms differ from it by
    its sampling noise only (L1 within 1.3x the expected L1 of the independent pair; the
    ratio's spread at these bin counts is ~10 %), while they differ from the fine
    ensemble's far beyond the coupled pair's no-error level (t_p/8 is a coarse step: measured
    in case A L1 x1 0.34 against a level of 0.062; at t_p/20 the error is already below that
    level), so the test could fail either way: a coupling that lost the integral or the
    midpoint would give another law, one that copied the fine path would show no step
    error."""
    n = 40_000
    base = (f'model.case="{case}"', "time.end=3", "time.save=[3]", f"mcs.n_samples={n}")
    cfg = cfg_of(*base, "mcs.dt=0.00625")
    r = reference_step_bias(cfg, (20,), progress=False)
    coarse = cfg_of(*base, "mcs.dt=0.125", "mcs.seed=7")
    ds = solve_mcs(coarse, progress=False)
    g = resolve_grid(coarse)
    for a, ax in enumerate(("x1", "x2")):
        h_c = r["hist"][1, -1, a, :g[ax].n]
        indep = counts(ds, coarse, n)[a]
        l1 = np.abs(h_c - indep).sum() / n
        expected = sampling_l1(indep / (n * g[ax].h), n, g[ax].nodes, n_other=n)
        assert l1 < 1.3 * expected, (ax, l1, expected)
    assert r["l1"][0, -1, 0] > 3 * r["l1_coupled_noise"][0, -1, 0]


def test_step_error_shrinks_with_the_step():
    """Case A-F2 to 2 t_p from t_p/400: the coupled L1 of x1 and the fraction of paths in
    another bin fall as the coarse step shrinks from t_p/25 to t_p/100 (an error that did not
    depend on the step, e.g. a wrong coupling, would not)."""
    cfg = cfg_of("time.end=2", "time.save=[2]", "mcs.dt=0.0025", "mcs.n_samples=20000")
    r = reference_step_bias(cfg, (4, 8, 16), progress=False)
    l1, flipped = r["l1"][:, -1, 0], r["flipped"][:, -1, 0]
    assert np.all(np.diff(l1) > 0) and np.all(np.diff(flipped) > 0)
    assert np.allclose(r["dt"] / r["dt"][0], [1, 4, 8, 16])


def test_same_seed_same_counts_whatever_the_thread_count():
    """Each chunk draws from its own generator and writes its own counts, summed as integers
    batch by batch: one thread and two give the same histograms, flips and crossings."""
    cfg = cfg_of('model.case="C"', "time.end=0.5", "time.save=[0.5]", "mcs.dt=0.005",
                 "mcs.n_samples=6000", "mcs.chunk_size=500")
    old = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        one = reference_step_bias(cfg, (2, 4), progress=False)
        nb.set_num_threads(min(2, nb.config.NUMBA_NUM_THREADS))
        two = reference_step_bias(cfg, (2, 4), progress=False)
    finally:
        nb.set_num_threads(old)
    for key in ("hist", "flipped", "below", "crossings", "l1"):
        assert np.array_equal(one[key], two[key]), key


@pytest.mark.parametrize(("overrides", "multiples", "match"), [
    (('noise.preset="none"', 'noise.kind="white"'), (2,), "needs a filter"),
    ((), (0, 2), "each an integer >= 1"),
    ((), (2, 3), "divide the largest"),
    (('model.case="C"',), (1, 3), "even multiple"),
])
def test_bad_input_is_refused(overrides, multiples, match):
    cfg = cfg_of("time.end=0.1", *overrides)
    with pytest.raises(ValueError, match=match):
        reference_step_bias(cfg, multiples, n_samples=10, progress=False)


def test_coarse_schedules_on_the_fine_nodes():
    """``coarse``: schedules on the fine one's nodes. The fine schedule itself is a copy (no
    flip, L1 0: each one-step coarse step takes the fine draw's own midpoint), and a schedule
    of every second node is multiple 2 (case C: midpoints at the fine nodes), count for count;
    an odd coarsening in case C, a schedule off the nodes, or coarse with multiples are
    refused."""
    from gearpi.mcs.engine import step_times_for
    from gearpi.problem import Problem

    cfg = cfg_of('model.case="C"', "time.end=0.5", "time.save=[0.5]", "mcs.dt=0.005",
                 "mcs.n_samples=3000", "mcs.chunk_size=1000")
    times, _ = step_times_for(Problem.from_config(cfg))
    r = reference_step_bias(cfg, (), coarse=[times, times[::2]], progress=False)
    m = reference_step_bias(cfg, (1, 2), progress=False)
    assert r["l1"][0].max() == 0.0 and r["flipped"][0].max() == 0.0
    for key in ("hist", "flipped", "below", "crossings"):
        assert np.array_equal(r[key], m[key]), key
    with pytest.raises(ValueError, match="1 or an even number"):
        reference_step_bias(cfg, (), coarse=[np.concatenate([times[:4:3], times[4::2]])],
                            progress=False)
    with pytest.raises(ValueError, match="on the fine schedule's nodes"):
        reference_step_bias(cfg, (), coarse=[times[::2] + 1e-4], progress=False)
    with pytest.raises(ValueError, match="give one of them"):
        reference_step_bias(cfg, (2,), coarse=[times[::2]], progress=False)
