"""Runs to the periodic steady state (``[time] end = "stationary"``, gearpi.stationary).

The closed-form test problem: the linear model (no backlash) with constant stiffness and no
alternating load, ``F_ah = 0``, whose response is Gaussian and tends to a stationary law; its
exact moments at every period sample (gearpi.exact.gaussian_moments) give the exact sequence
of per-period changes ``Delta_n`` a stationary run should see. ``noise_intensity = 0.2``
makes the stationary std of x1 0.46, resolved by the coarse 41 x 31 x 15 grid (PI L1 error
2.8e-3 there, measured).

Statistical thresholds as in tests/test_counting.py (``Z_MAX`` binomial, ``T_MAX`` for batch
means over ``N_CHUNKS`` chunks).
"""

from __future__ import annotations

import warnings

import numba as nb
import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from conftest import PAPER_TOML
from gearpi import reliability as R
from gearpi.analysis import l1_distance
from gearpi.api import solve
from gearpi.config import load_config
from gearpi.exact import gaussian_moments
from gearpi.stationary import DRIFT_MARGIN, Convergence, StationaryWarning

Z_MAX, T_MAX, N_CHUNKS = 4.5, 5.0, 40
TOL = 1e-4
LINEAR = ["model.backlash.enabled=false", "model.noise_intensity=0.2",
          'model.stiffness.kind="constant"', "model.F_ah=0"]
COARSE = ["grid.x1={min=-2.2, max=2.8, n=41}", "grid.x2={min=-2.2, max=2.2, n=31}",
          "grid.x3={min=-5, max=5, n=15}", "pi.dt=0.02"]


def stationary_cfg(*overrides):
    return load_config(PAPER_TOML, [*LINEAR, *COARSE, 'time.end="stationary"',
                                    "time.max_periods=60", *overrides])


def exact_period_samples(cfg, n_periods: int, x1, x2):
    """Exact joint (x1, x2) PDFs on the grid at the period samples 0 .. n_periods, with the
    moments; and the exact per-period changes Delta_1 .. Delta_n (trapezoid L1, as the run)."""
    numeric = load_config(PAPER_TOML, [*LINEAR, f"time.end={n_periods}"])
    t_p = cfg.gear().t_p
    mean, cov = gaussian_moments(numeric, np.arange(n_periods + 1) * t_p)
    g = np.stack(np.meshgrid(x1, x2, indexing="ij"), axis=-1)
    pdfs = [multivariate_normal(m[:2], c[:2, :2]).pdf(g) for m, c in zip(mean, cov, strict=True)]
    changes = np.array([l1_distance(pdfs[i], pdfs[i - 1], x1, x2)
                        for i in range(1, n_periods + 1)])
    return pdfs, changes


# -- the test itself ------------------------------------------------------------------------
def test_convergence_rules():
    """PI stops at the first change below tol; MCS needs the change within noise + tol AND
    the half-run drift within DRIFT_MARGIN noise + tol; the cap ends a run unconverged, with
    a message naming the key to change (and the face loss when that is the cause)."""
    pi = Convergence(TOL, 5, "pi")
    assert not pi.check(2e-4, 1.0) and not pi.check(1e-4, 1.0)  # not below tol
    assert pi.check(0.9e-4, 1.0) and pi.converged and pi.periods == 3
    assert "stationary after 3 mesh periods" in pi.message()
    capped = Convergence(TOL, 2, "pi")
    assert not capped.check(1e-3, 1.0) and capped.check(1e-3, 1.0 - 8e-4)
    assert not capped.converged
    assert "time.max_periods = 2" in capped.message() and "widen [grid]" in capped.message()
    mc = Convergence(TOL, 10, "mcs")
    noise = 0.05
    assert not mc.check(0.2, 1.0, noise, 0.2)  # transient
    assert not mc.check(0.04, 1.0, noise, DRIFT_MARGIN * noise * 1.01)  # slow drift remains
    assert not mc.check(0.06, 1.0, noise, 0.04)  # the period change above the noise
    assert mc.check(0.05, 1.0, noise, DRIFT_MARGIN * noise) and mc.converged


# -- PI -------------------------------------------------------------------------------------
def test_pi_stops_where_the_exact_solution_becomes_stationary():
    """PI's per-period changes follow the exact ones (|Delta_PI - Delta_exact| <= 5 % of
    Delta_exact + 4e-5: measured <= 4.4 %, the transient's relative error, and 3.1e-5, PI's
    own change per period at its numerical steady state, from the face loss of this grid),
    so the run stops at the same period as the exact sequence first falls below tol (there
    Delta_exact goes from 48 % above tol to 9 % below: the 5 % cannot move it). The result
    holds the one period sample N t_p; its PDF is the exact one to PI's accuracy on this grid
    (L1 2.8e-3 measured; bound 5e-3)."""
    cfg = stationary_cfg()
    ds = solve(cfg, "pi", progress=False)
    n = ds.attrs["stationary_periods"]
    assert ds.attrs["stationary_converged"] == 1 and ds.attrs["stationary_tol"] == TOL
    pdfs, exact = exact_period_samples(cfg, n + 1, ds.x1.values, ds.x2.values)
    got = ds["stationary_change"].values
    np.testing.assert_array_less(np.abs(got - exact[:n]), 0.05 * exact[:n] + 4e-5)
    assert n == int(np.argmax(exact < TOL)) + 1
    assert got[-1] < TOL and np.all(got[:-1] >= TOL)
    assert ds.sizes["time"] == 1
    assert float(ds.time[0]) == pytest.approx(n * cfg.gear().t_p, rel=1e-12)
    assert l1_distance(ds.pdf_x1_x2.values[0], pdfs[n], ds.x1.values, ds.x2.values) < 5e-3
    np.testing.assert_allclose(ds["stationary_mass"][-1], ds["mass"][0], rtol=1e-12)
    assert "p_regime" in ds  # solve adds the reliability measures


def test_pi_cap_and_phases_of_the_final_period():
    """``save_phases = 4``: the final period at 5 instants, so the expected contact-loss
    events per period (events_per_period) are defined; a cap of 2 periods ends the run
    unconverged with a StationaryWarning naming time.max_periods, and the warning is in the
    result. The run is the numeric one to 2 t_p saved at the same instants (identical
    step schedule from 0 to 2 t_p: the candidate saves are breakpoints either way). The
    coarse grid loses ~2 % through x1's upper face: accepted (``allow_loss``), a warning in
    the result's status (gearpi.api.solve applies the guards)."""
    cfg = stationary_cfg("time.max_periods=2", "time.save_phases=4", "model.F_m=1")
    with pytest.warns(StationaryWarning, match="time.max_periods = 2"):
        ds = solve(cfg, "pi", progress=False, allow_loss=True)
    assert ds.attrs["status"] == "warning" and ds.attrs["status_face"] == "x1_hi"
    t_p = cfg.gear().t_p
    np.testing.assert_allclose(ds.time.values / t_p, [1, 1.25, 1.5, 1.75, 2], rtol=1e-12)
    assert ds.attrs["stationary_converged"] == 0 and ds.attrs["stationary_periods"] == 2
    assert "time.max_periods" in ds.attrs["warnings"]
    assert np.isfinite(float(ds["contact_loss_last_period"]))
    numeric = load_config(PAPER_TOML, [*LINEAR, *COARSE, "model.F_m=1", "time.end=2",
                                       f"time.save={np.arange(0, 2.01, 0.25).tolist()}"])
    ref = solve(numeric, "pi", progress=False, allow_loss=True)
    np.testing.assert_array_equal(ds.pdf_x1_x2.values, ref.pdf_x1_x2.values[-5:])


# -- MCS ------------------------------------------------------------------------------------
def test_mcs_stationary_run_and_its_counted_measures():
    """MCS on PI's chain (5e4 paths in N_CHUNKS chunks): both stop conditions hold at N and
    at least one fails at every earlier period; the counted regime fractions at N t_p match
    the exact law (binomial z < Z_MAX); the counted crossing rates over the final period match
    Rice's closed form averaged over it (batch-means z < T_MAX)."""
    n = 50_000
    cfg = stationary_cfg('mcs.scheme="rkm"', f"mcs.n_samples={n}",
                         f"mcs.chunk_size={n // N_CHUNKS}", "mcs.seed=7")
    ds = solve(cfg, "mcs", progress=False)
    big_n = ds.attrs["stationary_periods"]
    assert ds.attrs["stationary_converged"] == 1 and big_n > 5
    ch, no, dr = (ds[v].values for v in ("stationary_change", "stationary_noise",
                                           "stationary_drift"))
    ok = (ch <= no + TOL) & (dr <= DRIFT_MARGIN * no + TOL)
    assert ok[-1] and not ok[:-1].any()
    t_p = cfg.gear().t_p
    assert ds.sizes["time"] == 1 and float(ds.time[0]) == pytest.approx(big_n * t_p)
    assert float(ds.crossing_window_start[0]) == pytest.approx((big_n - 1) * t_p)
    numeric = load_config(PAPER_TOML, [*LINEAR, f"time.end={big_n}"])
    t = np.linspace((big_n - 1) * t_p, big_n * t_p, 401)
    mean, cov = gaussian_moments(numeric, t)
    c = norm.cdf([-1.0, 1.0], mean[-1, 0], np.sqrt(cov[-1, 0, 0]))
    p = np.array([c[0], c[1] - c[0], 1.0 - c[1]])
    z = (ds["p_regime_counted"].values[0] - p) / np.sqrt(p * (1 - p) / n)
    assert np.abs(z).max() < Z_MAX
    levels = ds["level_counted"].values
    rates = np.array([R.gaussian_crossing_rates(m[:2], cc[:2, :2], levels)
                      for m, cc in zip(mean, cov, strict=True)])
    target = np.trapezoid(rates, t, axis=0) / t_p
    for d, name in enumerate(("upcrossing_rate_counted", "downcrossing_rate_counted")):
        use = target[d] > 0.02
        got, se = ds[name].values[0, use], ds[f"{name}_stderr"].values[0, use]
        assert use.sum() > 10
        assert np.abs((got - target[d, use]) / se).max() < T_MAX


def test_mcs_stationary_is_reproducible_and_capped():
    """Period by period with the states and generators carried: the same numbers with 1 or
    2 numba threads and on 2 dask workers; the cap ends it unconverged (StationaryWarning)."""
    cfg = stationary_cfg('mcs.scheme="rkm"', "mcs.n_samples=4000", "mcs.chunk_size=1000",
                         "time.max_periods=3", "time.tol=1e-9", "time.save_phases=2")
    before = nb.get_num_threads()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StationaryWarning)
        try:
            nb.set_num_threads(1)
            one = solve(cfg, "mcs", progress=False)
        finally:
            nb.set_num_threads(before)
        many = solve(cfg, "mcs", progress=False)
        dask = solve(cfg, "mcs", progress=False, workers=2)
    assert one.attrs["stationary_converged"] == 0 and one.attrs["stationary_periods"] == 3
    assert one.sizes["time"] == 3  # (N - 1) t_p, the phase between, N t_p
    for other in (many, dask):
        for v in one.data_vars:
            np.testing.assert_array_equal(one[v].values, other[v].values, err_msg=v)


def test_case_c_converges_to_its_stationary_pdf():
    """Case C (noise in the mesh frequency): the loading's phase (Omega_h + lambda F_s) t
    spreads without bound, the alternating load averages out and every path settles in
    drive-side contact under the mean load (x1 ~ 1 + F_m / k_h): the MCS run meets the same
    criterion, and the counted contact fraction at N t_p is 1 to sampling error (measured 1.0
    with 1e5 paths after 26 periods). PI converges only while the phases of its x3 nodes have
    not realigned (every 2 pi / (lambda dx3 t_p) periods; README, "Steady state"): on 31 nodes
    it does not, on the 121 of the default for this run it did at period 26 (not tested here:
    ~70 s)."""
    cfg = load_config(PAPER_TOML, ['model.case="C"', 'time.end="stationary"',
                                   "time.max_periods=100", 'mcs.scheme="rkm"', "pi.dt=0.02",
                                   "mcs.n_samples=10000", "mcs.chunk_size=2500"])
    ds = solve(cfg, "mcs", progress=False)
    assert ds.attrs["stationary_converged"] == 1 and ds.attrs["stationary_periods"] > 5
    assert float(ds["p_regime_counted"].sel(regime="contact")[0]) > 0.99


# -- the CLI ----------------------------------------------------------------------------------
def test_cli_reports_the_periods_and_refuses_checkpoints(tmp_path):
    """``gearpi run`` prints how a stationary run ended (stdout when met; the warning on
    stderr, exit 0, when capped) and writes the period count and history; --checkpoint is
    refused in one line (exit 2) until the convergence history is part of the state."""
    from typer.testing import CliRunner

    from gearpi.cli import app
    from gearpi.io import read_result

    runner = CliRunner()
    sets = [a for o in [*LINEAR, *COARSE, 'time.end="stationary"', 'mcs.scheme="rkm"',
                        "mcs.n_samples=3000", "mcs.chunk_size=1000"] for a in ("--set", o)]
    base = ["run", str(PAPER_TOML), "--method", "mcs", *sets]
    out = tmp_path / "s.nc"
    res = runner.invoke(app, [*base, "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "stationary after" in res.stdout and "mesh periods" in res.stdout
    ds = read_result(out)
    assert ds.attrs["stationary_converged"] == 1
    assert ds.sizes["period"] == ds.attrs["stationary_periods"] > 1
    res = runner.invoke(app, [*base, "--set", "time.max_periods=2", "-o", str(out)])
    assert res.exit_code == 0 and "warning: not stationary after time.max_periods = 2" in (
        res.stderr)
    assert "time.max_periods" in read_result(out).attrs["warnings"]
    res = runner.invoke(app, [*base, "-o", str(out), "--checkpoint", str(tmp_path / "ck")])
    assert res.exit_code == 2 and "not supported" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_pi_case_c_settles_on_its_default_x3():
    """PI in case C with the steady-state default x3 (121 nodes: the loading phases realign
    only after 156 periods) meets tol = 1e-4 well before that (measured: period 26, the change
    falling ~0.6x per period; 61 x 45 in (x1, x2), dt = t_p/50, ~70 s). On 31 nodes it never
    does (changes back up to 0.3-0.5 every ~39 periods)."""
    cfg = load_config(PAPER_TOML, ['model.case="C"', 'time.end="stationary"', "pi.dt=0.02",
                                   "grid.x1={min=-2.5, max=3.5, n=61}",
                                   "grid.x2={min=-2.2, max=2.2, n=45}", "time.max_periods=150"])
    ds = solve(cfg, "pi", progress=False)
    assert ds.sizes["x3"] == 121
    assert ds.attrs["stationary_converged"] == 1 and ds.attrs["stationary_periods"] < 60
