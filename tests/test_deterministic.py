"""Deterministic dynamics (paper section 5.1, Fig. 2): the event-located integrator, the
attractors, the basins and ``gearpi basins``.

Independent reference at the top: scipy's DOP853 (rtol = atol = 1e-13) on each smooth piece,
one backlash branch at a time (f(q) = q - r, r = -1, 0, 1 fixed), cut at the stiffness
switches and at the crossings of q = +-1 found by scipy's own event location. Its error,
estimated against rtol = 1e-11, is 3e-11 over two periods: far below what the tests resolve.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from conftest import PAPER_TOML
from gearpi.cli import app
from gearpi.config import load_config
from gearpi.deterministic import (
    _detect,
    _first_exit,
    basin_report,
    classify,
    compute_basins,
    format_report,
    orbit,
    poincare_map,
)
from gearpi.model import GearModel

#: the paper's single-sided share of the initial Gaussian, measured with a 241 x 161 IC grid
#: (121 x 81 gives 0.95889, 61 x 41 gives 0.95956: the grid error shrinks ~10x per halving)
FRACTION_FINE = 0.95883


# -- the reference: scipy on smooth pieces -----------------------------------------------
def _noise_free(cfg):
    """What the deterministic dynamics take of a config: the gear and the initial PDF."""
    return cfg.gear(), cfg.initial.mean, cfg.initial.std


def _ref_rhs(t, y, gp, k, r):
    f = 0.0 if r == 0 else y[0] - r
    return [y[1], gp.F_m + gp.F_ah * gp.c * math.cos(gp.Omega_h * t) - 2 * gp.zeta * y[1] - k * f]


def _exit_events(r):
    """Events leaving region r (1: q > 1, 0: |q| <= 1, -1: q < -1), with their direction."""
    def event(b, direction):
        def e(t, y, *args):
            return y[0] - b
        e.terminal, e.direction = True, direction
        return e
    return {1: [event(1.0, -1)], 0: [event(1.0, 1), event(-1.0, -1)], -1: [event(-1.0, 1)]}[r]


def reference(gear: GearModel, x0, t_end, rtol=1e-13, dense=None):
    """State at ``t_end`` from ``x0`` at t = 0; number of crossings; and (with ``dense``
    times per piece) samples of q for its range."""
    gp, tp = gear.params(), gear.t_p
    edges = np.concatenate([[0.0], gear.switch_times(0.0, t_end), [t_end]])
    y = np.array(x0, dtype=float)
    r = 1 if y[0] > 1 else (-1 if y[0] < -1 else 0)
    crossings, qs = 0, [y[0]]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        k = gear.stiffness.values[int((0.5 * (a + b) / tp) % 1.0 >= gear.stiffness.knots[1])]
        t = a
        while True:
            sol = solve_ivp(_ref_rhs, (t, b), y, method="DOP853", rtol=rtol, atol=rtol,
                            args=(gp, k, r), events=_exit_events(r), dense_output=True)
            if dense:
                qs.extend(sol.sol(np.linspace(t, sol.t[-1], dense))[0])
            y = sol.y[:, -1].copy()
            if sol.status != 1:
                break
            t, crossings = sol.t[-1], crossings + 1
            b_hit = round(y[0])
            y[0] = b_hit
            r = (0 if r == 1 else 1) if b_hit == 1 else (0 if r == -1 else -1)
    return y, crossings, np.asarray(qs)


def _order(gear, x0, n_periods, steps, locate):
    """Max-norm error at n_periods t_p against the reference, and the fitted log-log slope."""
    y_ref, crossings, _ = reference(gear, x0, n_periods * gear.t_p)
    h, err = [], []
    for n in steps:
        m = poincare_map(gear, x0[0], x0[1], n_periods, steps_per_period=n,
                         locate_events=locate)
        err.append(max(abs(m["x1"] - y_ref[0]), abs(m["x2"] - y_ref[1])))
        h.append(gear.t_p / n)
    return np.array(err), np.polyfit(np.log(h), np.log(err), 1)[0], crossings


# -- the integrator ----------------------------------------------------------------------
STEPS = (160, 226, 320, 452, 640)  # factor sqrt(2): error ratio 4 per step for order 4


def test_event_located_rk4_converges_at_fourth_order():
    """From rest at q = 0 the trajectory crosses q = 1 and back (4 crossings in 2 periods)
    and 4 stiffness switches. Measured slope 3.87 on these steps (3.59 from 40 steps/period:
    coarser steps are pre-asymptotic); RK4 is order 4, so [3.7, 4.3] fails for any defect
    that costs an order (a missed event gives 2, a straddled switch 1)."""
    gear = GearModel()
    err, slope, crossings = _order(gear, (0.0, 0.0), 2, STEPS, locate=True)
    assert crossings >= 2
    assert 3.7 <= slope <= 4.3, (slope, err)
    assert err[-1] < 1e-8  # measured 2.5e-9 at 640 steps per period


def test_without_event_location_the_order_degrades():
    """Same trajectory, same switch-aligned steps, crossings not located: a kink of f inside
    a step leaves a local error O(h^2), so the global order drops to ~2 (measured slope 1.7,
    erratic with the kink's position in the step) and at 640 steps/period the error is
    ~1e-5 instead of ~1e-9."""
    gear = GearModel()
    err_plain, slope_plain, _ = _order(gear, (0.0, 0.0), 2, STEPS, locate=False)
    err_loc, _, _ = _order(gear, (0.0, 0.0), 2, STEPS, locate=True)
    assert slope_plain < 2.8, slope_plain
    assert np.all(err_plain > 100 * err_loc)


def test_hermite_exit_catches_a_dip_inside_one_step():
    """Both ends in q > 1 but the step's cubic dips below 1: p(s) = 1.1 - 0.5 s + 0.5 s^2
    (closed form, minimum 0.975 at s = 0.5), so the exit lies in [0, 0.5] through q = 1."""
    s_left, s_right, b = _first_exit(1.1, -1.0, 1.1, 1.0, 0.5, 1.0, np.inf)
    assert (s_left, s_right, b) == (0.0, 0.5, 1.0)
    assert _first_exit(1.3, -0.1, 1.25, -0.1, 0.5, 1.0, np.inf)[1] == -1.0  # stays in q > 1


def test_period_detection_on_closed_form_sequences():
    """A 2-cycle is period 2; a fixed point approached with multiplier -0.9 (which repeats
    every 2 iterates first) is period 1; a sequence without repetition gives 0."""
    k = 40
    n = np.arange(k + 1)
    two_cycle = np.stack([1.0 + 0.3 * (-1.0) ** n, 0.1 * (-1.0) ** n], axis=1)
    spiral = np.stack([1.2 + (-0.9) ** n * 1e-6, 0.0 * n], axis=1)
    drift = np.stack([0.01 * n, 0.0 * n], axis=1)
    for seq, period in ((two_cycle, 2), (spiral, 1), (drift, 0)):
        size = 2 * 8 + 1
        ring = np.empty((size, 2))
        for i in range(k + 1):
            ring[i % size] = seq[i]
        assert _detect(ring, k, 8, 1e-8, 1e-5) == period
    # without the reduction to the divisor period, the spiral would read as period 2
    ring = np.empty((17, 2))
    for i in range(k + 1):
        ring[i % 17] = spiral[i]
    assert _detect(ring, k, 8, 1e-8, 0.0) == 2


# -- attractors and basins of the paper --------------------------------------------------
@pytest.fixture(scope="module")
def paper_basins():
    return compute_basins(*_noise_free(load_config(PAPER_TOML)), 61, 41)


def test_paper_has_the_two_attractors_of_section_5_1(paper_basins):
    """Two period-1 attractors, q in ~[1.1, 1.5] (no impact) and ~[-0.6, 2.3] (single
    sided). The paper gives one decimal: +-0.05. Measured [1.0689, 1.4894] and
    [-0.6059, 2.3089]."""
    kinds = [(a.kind, a.period) for a in paper_basins.attractors]
    assert kinds == [("no_impact", 1), ("single_sided_impact", 1)]
    (no, single) = paper_basins.attractors
    assert no.q_min == pytest.approx(1.1, abs=0.05) and no.q_max == pytest.approx(1.5, abs=0.05)
    assert single.q_min == pytest.approx(-0.6, abs=0.05)
    assert single.q_max == pytest.approx(2.3, abs=0.05)
    assert no.q_min > 1.0 and -1.0 <= single.q_min <= 1.0  # the kinds, from the range


def test_attractors_are_orbits_of_the_reference(paper_basins):
    """Each attractor's Poincare point is a fixed point of the scipy reference map, and its
    q range matches the reference's dense output. The integrator at 200 steps/period is
    ~1e-8 accurate over a period (see the order test); the reference's dense sampling
    (2000 points per piece, q'' ~ 1) resolves extrema to ~1e-6: tolerance 1e-5."""
    gear = paper_basins.gear
    for a in paper_basins.attractors:
        y, _, qs = reference(gear, a.points[0], gear.t_p, dense=2000)
        assert np.max(np.abs(y - a.points[0])) < 1e-6
        assert a.q_min == pytest.approx(qs.min(), abs=1e-5)
        assert a.q_max == pytest.approx(qs.max(), abs=1e-5)


def test_floquet_determinant_is_liouville(paper_basins):
    """div of the vector field is -2 zeta everywhere and f is continuous (no saltation at
    q = +-1, none at the time switches), so det DP = exp(-2 zeta t_p) for any period-1
    orbit; with complex multipliers |lambda| = exp(-zeta t_p). Central differences with
    dx = 1e-6 on a ~1e-8 accurate map: tolerance 1e-5."""
    gear = paper_basins.gear
    for a in paper_basins.attractors:
        p, dx = a.points[0], 1e-6
        m = poincare_map(gear, p[0] + dx * np.array([1, -1, 0, 0]),
                         p[1] + dx * np.array([0, 0, 1, -1]), 1)
        jac = np.array([[m["x1"][0] - m["x1"][1], m["x1"][2] - m["x1"][3]],
                        [m["x2"][0] - m["x2"][1], m["x2"][2] - m["x2"][3]]]) / (2 * dx)
        assert np.linalg.det(jac) == pytest.approx(math.exp(-2 * gear.zeta * gear.t_p),
                                                   abs=1e-5)
        assert a.multiplier == pytest.approx(math.exp(-gear.zeta * gear.t_p), abs=1e-5)


def test_paper_initial_pdf_is_96_percent_single_sided(paper_basins):
    """The paper: "mostly the single-sided impact solution"; docs/model.md: ~96 %. The 61 x 41
    grid's error against 241 x 161 is measured 7e-4, less than the half-percent the paper's
    "96 %" carries, so +-0.005 around 0.96 is the paper's precision, not a grid allowance.
    The reported bound (mass of the boundary cells, 0.025 here) must cover the fine-grid
    value, and the masses must add up."""
    no, single = paper_basins.attractors
    assert single.fraction == pytest.approx(0.96, abs=0.005)
    assert abs(single.fraction - FRACTION_FINE) <= single.fraction_error
    assert paper_basins.unassigned_fraction == 0.0
    # cells of width h around nodes at mean +- 4 std: the grid holds erf mass per axis
    h1 = paper_basins.x1[1] - paper_basins.x1[0]
    inside1 = math.erf((2.0 + h1 / 2) / 0.5 / math.sqrt(2))
    h2 = paper_basins.x2[1] - paper_basins.x2[0]
    inside2 = math.erf((1.0 + h2 / 2) / 0.25 / math.sqrt(2))
    assert no.fraction + single.fraction == pytest.approx(inside1 * inside2, abs=1e-12)


def test_basin_labels_agree_with_a_long_fine_integration(paper_basins):
    """Labels of the cells next to the basin boundary (the hardest ones) against 150
    periods at 400 steps/period: the end point must lie on the labelled attractor."""
    res = paper_basins
    lab = res.labels
    edge = np.zeros_like(lab, dtype=bool)
    edge[:-1] |= lab[:-1] != lab[1:]
    edge[1:] |= lab[:-1] != lab[1:]
    i1, i2 = np.nonzero(edge)
    pick = np.linspace(0, i1.size - 1, 40).astype(int)
    i1, i2 = i1[pick], i2[pick]
    m = poincare_map(res.gear, res.x1[i1], res.x2[i2], 150, steps_per_period=400)
    pts = np.array([a.points[0] for a in res.attractors])
    dist = np.abs(np.stack([m["x1"], m["x2"]], 1)[:, None, :] - pts[None]).max(axis=2)
    assert np.all(np.argmin(dist, axis=1) == lab[i1, i2])
    assert np.all(dist.min(axis=1) < 1e-6)


def test_transmission_error_convention_has_only_the_no_impact_attractor():
    """c = Omega_h^2 (docs/model.md): one attractor, no impact, on a wide grid
    (q in [-4, 4], dq/dt in [-2, 2])."""
    cfg = load_config(PAPER_TOML, ['model.excitation="transmission_error"'])
    rep = basin_report(*_noise_free(cfg), 21, 15, span=8.0)
    assert [(a["kind"], a["period"]) for a in rep["attractors"]] == [("no_impact", 1)]
    assert rep["unassigned_fraction"] == 0.0
    assert rep["attractors"][0]["fraction"] == pytest.approx(1.0 - rep["outside_grid_fraction"])


def test_orbit_and_classification():
    assert classify(1) == "no_impact"
    assert classify(1 | 2) == "single_sided_impact"
    assert classify(1 | 2 | 4) == "double_sided_impact"
    gear = GearModel()
    o = orbit(gear, 0.0, 0.0, 2, steps_per_period=100)
    assert o.t.size == 201 and o.t[-1] == pytest.approx(2 * gear.t_p)
    assert o.q_min <= o.x1.min() and o.q_max >= o.x1.max()


def test_bad_arguments_are_one_line_errors():
    cfg = load_config(PAPER_TOML)
    with pytest.raises(ValueError, match="n1 = 1"):
        compute_basins(*_noise_free(cfg), 1, 5)
    with pytest.raises(ValueError, match="steps_per_period = 0"):
        poincare_map(GearModel(), 0.0, 0.0, 1, steps_per_period=0)


# -- the command -------------------------------------------------------------------------
def test_cli_basins_json_and_figures(tmp_path):
    res = CliRunner().invoke(app, ["basins", str(PAPER_TOML), "--json",
                                   "--plot-dir", str(tmp_path)])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert [a["kind"] for a in rep["attractors"]] == ["no_impact", "single_sided_impact"]
    for a in rep["attractors"]:
        assert {"kind", "period", "q_min", "q_max", "fraction"} <= set(a)
    assert rep["grid"]["x1"]["n"] == 61 and rep["grid"]["x2"]["n"] == 41
    for name in ("fig02a_attractors.png", "fig02b_basins.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    table = format_report(rep)  # what `gearpi basins` prints without --json
    assert "single_sided_impact" in table and "61 x 41" in table


@pytest.mark.slow
def test_fraction_on_a_fine_grid():
    """The 241 x 161 value behind FRACTION_FINE (52 s on 2 cores)."""
    res = compute_basins(*_noise_free(load_config(PAPER_TOML)), 241, 161)
    assert res.attractors[1].fraction == pytest.approx(FRACTION_FINE, abs=1e-5)
