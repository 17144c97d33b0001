"""Default grids (gearpi.grid.resolve_grid): partly given axes, bounds from the initial PDF, the
noise-free orbits and the noise's spread."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import PAPER_TOML, linear_cfg
from gearpi.config import ConfigError, load_config
from gearpi.exact import gaussian_moments
from gearpi.grid import (
    DEFAULT_N,
    default_xbox,
    default_xnodes,
    nodes_to_resolve,
    resolve_grid,
    response_noise_std,
)
from gearpi.problem import Problem


def _model(run):
    """(gear, filter, end time) of a config's problem (or of a problem): what the grid's rules
    take."""
    p = run if isinstance(run, Problem) else Problem.from_config(run)
    return p.gear, p.noise, p.t_end


def test_axis_keys_left_out_take_their_defaults():
    full = resolve_grid(load_config(PAPER_TOML))
    part = resolve_grid(load_config(PAPER_TOML, ["grid.x1.n=61", "grid.x2.max=3.0"]))
    assert part["x1"].n == 61 and part["x1"].min == full["x1"].min
    assert part["x1"].max == full["x1"].max
    assert part["x2"].max == 3.0 and part["x2"].min == full["x2"].min
    # x2's count is x2's default on the new bounds (wider: more nodes, default_xnodes)
    paper = Problem.from_config(load_config(PAPER_TOML))
    box = (0, 1, part["x2"].min, 3.0)
    assert part["x2"].n == default_xnodes(*_model(paper), paper.pi, box)[1]
    assert part["x3"] == full["x3"]
    # checked where the grid is resolved (loading the config integrates no orbits)
    with pytest.raises(ConfigError, match=r"grid.x1: min \(9\) must be smaller"):
        resolve_grid(load_config(PAPER_TOML, ["grid.x1.min=9"]))


def test_default_box_covers_the_initial_pdf_and_the_attractors():
    """The paper's case: the initial PDF's +-5 std (x1 in [-2.5, 2.5], x2 in [-1.25, 1.25]),
    and both period-1 attractors (q in [1.069, 1.489] and [-0.606, 2.309], tests/
    test_deterministic.py) with the noise's 5-std spread (~0.11 for F2) beyond them."""
    paper = Problem.from_config(load_config(PAPER_TOML))
    lo1, hi1, lo2, hi2 = default_xbox(paper.gear, paper.noise, paper.initial_mean,
                                      paper.initial_std, paper.t_end)
    s1, _ = response_noise_std(*_model(paper))
    assert lo1 <= -2.5 and hi1 >= 2.309 + 5 * s1 and lo2 <= -1.25 and hi2 >= 1.25
    # case D's noise is ten times weaker: its box is tighter around the same orbits
    pd = Problem.from_config(load_config(PAPER_TOML, ["model.case='D'"]))
    d = default_xbox(pd.gear, pd.noise, pd.initial_mean, pd.initial_std, pd.t_end)
    assert d[1] < hi1 and d[1] >= 2.309


def test_response_noise_std_is_the_linear_oscillators_stationary_std():
    """Against the exact moment ODEs (gearpi.exact) of the linear model with constant
    stiffness k = 1, no harmonic load, after 60 t_p (initial variance decayed by
    exp(-2 zeta t) = 1e-25): the Lyapunov solution must agree to the ODE tolerance (1e-6)."""
    for noise in (["noise.preset='F1'"], ["noise.preset='F_alpha2'"],
                  ["noise.preset='none'", "noise.kind='white'"]):
        cfg = linear_cfg("model.stiffness.kind='constant'", "model.F_ah=0.0", "time.end=60",
                         *noise)
        s1, s2 = response_noise_std(*_model(cfg))
        _, P = gaussian_moments(cfg, [60 * 2 * math.pi / 0.65])
        assert np.allclose([s1, s2], np.sqrt([P[0, 0, 0], P[0, 1, 1]]), rtol=1e-6), noise


def test_conditional_shift_per_x3_is_the_gaussian_regression_of_the_response():
    """Against the exact moment ODEs of the linear model (constant stiffness, 60 t_p, as
    above): the regression slope of x1 and x2 on x3 over their conditional std, the larger of
    the two; independent of the noise's gain (lambda), and 0 for white noise (no x3)."""
    from gearpi.grid import conditional_shift_per_x3

    for preset in ("F1", "F3"):
        cfg = linear_cfg("model.stiffness.kind='constant'", "model.F_ah=0.0", "time.end=60",
                         f"noise.preset='{preset}'")
        _, P = gaussian_moments(cfg, [60 * 2 * math.pi / 0.65])
        P = P[0]
        want = max(abs(P[i, 2]) / P[2, 2] / math.sqrt(P[i, i] - P[i, 2] ** 2 / P[2, 2])
                   for i in (0, 1))
        assert conditional_shift_per_x3(*_model(cfg)) == pytest.approx(want, rel=1e-5), preset
        weak = linear_cfg("model.stiffness.kind='constant'", "model.F_ah=0.0", "time.end=60",
                          f"noise.preset='{preset}'", "model.noise_intensity=0.001")
        assert conditional_shift_per_x3(*_model(weak)) == pytest.approx(want, rel=1e-9)
    white = load_config(PAPER_TOML, ["noise.preset='none'", "noise.kind='white'"])
    assert conditional_shift_per_x3(*_model(white)) == 0.0


def test_default_node_counts_resolve_the_noise_driven_std():
    """At least NODES_PER_NOISE_STD spacings per response_noise_std on each of x1, x2, never
    below DEFAULT_N, odd, capped by MAX_DEFAULT_N; node counts given in [grid] are kept. F2's
    std (0.114 in x1) is resolved by 241 x 161; F3's (0.069) is not and gets more nodes."""
    from gearpi.grid import MAX_DEFAULT_N, NODES_PER_NOISE_STD

    f2 = resolve_grid(load_config(PAPER_TOML))
    assert f2.shape[:2] == (DEFAULT_N["x1"], DEFAULT_N["x2"])
    for case in ("A", "B"):
        cfg = load_config(PAPER_TOML, [f"model.case='{case}'", "noise.preset='F3'"])
        g, s = resolve_grid(cfg), response_noise_std(*_model(cfg))
        for ax, std, name in zip(g.axes[:2], s, ("x1", "x2"), strict=True):
            assert DEFAULT_N[name] < ax.n <= MAX_DEFAULT_N[name] and ax.n % 2 == 1
            assert ax.h <= std / NODES_PER_NOISE_STD  # resolved ...
            assert (ax.max - ax.min) / (ax.n - 3) > std / NODES_PER_NOISE_STD  # ... minimally
    fixed = load_config(PAPER_TOML, ["model.case='D'", "pi.adapt_box=false"])
    d = resolve_grid(fixed)  # would need ~1900 x 1200 nodes: capped on a fixed grid
    assert d.shape[:2] == (MAX_DEFAULT_N["x1"], MAX_DEFAULT_N["x2"])
    given = resolve_grid(load_config(PAPER_TOML, ["noise.preset='F3'", "grid.x1.n=61"]))
    assert given["x1"].n == 61 and given["x2"].n > DEFAULT_N["x2"]


def test_stationary_first_passage_refines_x1_and_widens_the_filter_axis():
    """A stationary first-passage run: x1 2 n - 1 nodes on the same bounds (case A: 481, the
    grid whose mean time was measured against MCS), capped at FP_STATIONARY_MAX_N1 (B-F3's
    327 -> 653; F3 on x1 in [-4, 4]: 361 -> 721, the cap), the
    filter axis over +-7 std at the default's spacing (43 nodes), x2 unchanged; a numeric end
    keeps the plain defaults, keys given in [grid] are kept, and the Problem's grid is
    resolve_grid's. Without [first_passage] a stationary run keeps the plain defaults."""
    from gearpi.grid import FP_STATIONARY_MAX_N1

    fp = ("first_passage.event='back_impact'",)
    plain = resolve_grid(load_config(PAPER_TOML, [*fp, "time.end=10"]))
    cfg = load_config(PAPER_TOML, [*fp, "time.end='stationary'"])
    st = resolve_grid(cfg)
    assert (plain["x1"].n, st["x1"].n) == (241, 481)
    assert (st["x1"].min, st["x1"].max) == (plain["x1"].min, plain["x1"].max)
    assert st["x2"] == plain["x2"]
    assert (plain["x3"].n, st["x3"].n) == (31, 43) and st["x3"].max == 7.0
    assert st["x3"].h == pytest.approx(plain["x3"].h, rel=1e-12)
    assert Problem.from_config(cfg).grid == st
    wide = ("grid.x1.min=-4.0", "grid.x1.max=4.0")  # F3 asks for more than MAX_DEFAULT_N there
    for extra, refined in (("model.case='B'",), 653), (wide, FP_STATIONARY_MAX_N1):
        ov = ("time.end='stationary'", "noise.preset='F3'", *extra)
        n1 = resolve_grid(load_config(PAPER_TOML, list(ov)))["x1"].n
        assert resolve_grid(load_config(PAPER_TOML, [*fp, *ov]))["x1"].n == refined
        assert refined == min(2 * n1 - 1, 721)
    kept = resolve_grid(load_config(PAPER_TOML, [*fp, "time.end='stationary'", "grid.x1.n=301",
                                                 "grid.x3.n=21"]))
    assert kept["x1"].n == 301 and kept["x3"].n == 21 and kept["x3"].max == 7.0
    assert resolve_grid(load_config(PAPER_TOML, ["time.end='stationary'"])) == resolve_grid(
        load_config(PAPER_TOML))


def test_case_d_default_grid_follows_the_box_rule_within_the_node_budget():
    """Case D (adaptive box by default): x3 the fewest odd count, >= MIN_N3_CASE_D, whose
    neighbouring slices' responses differ by <= CASE_D_SHIFT_PER_NODE conditional std and
    whose spacing is within the noise std of one step (of at most CASE_D_X3_ALPHA_DT_MAX /
    alpha: F3 at t_p/50 gets 15, 13 from its step); x1, x2 at BOX_NODES_PER_NOISE_STD
    spacings per noise-driven std, both scaled down by one factor where the grid would exceed
    MAX_DEFAULT_NODES_BOX nodes (F3: std 0.0069 asks for 1921 x 1155)."""
    from gearpi.grid import (
        BOX_NODES_PER_NOISE_STD,
        CASE_D_SHIFT_PER_NODE,
        CASE_D_X3_ALPHA_DT_MAX,
        MAX_DEFAULT_N,
        MAX_DEFAULT_N3,
        MAX_DEFAULT_NODES_BOX,
        MIN_N3_CASE_D,
        conditional_shift_per_x3,
        longest_pi_step,
    )

    for preset in ("F1", "F2", "F3"):
        cfg = load_config(PAPER_TOML, ["model.case='D'", f"noise.preset='{preset}'"])
        p = Problem.from_config(cfg)
        g = p.grid
        x3, shift = g["x3"], conditional_shift_per_x3(*_model(p))
        step = min(longest_pi_step(p.pi)[0], CASE_D_X3_ALPHA_DT_MAX / p.noise.alpha)
        step_std = math.sqrt(p.noise.transition(step)[1][0, 0])
        assert x3.n % 2 == 1 and x3.n >= MIN_N3_CASE_D
        assert shift * x3.h <= CASE_D_SHIFT_PER_NODE and x3.h <= step_std
        coarser = (x3.max - x3.min) / (x3.n - 3)  # the next odd count down breaks one of them
        assert x3.n == MIN_N3_CASE_D or (shift * coarser > CASE_D_SHIFT_PER_NODE
                                         or coarser > step_std)
        assert math.prod(g.shape) <= MAX_DEFAULT_NODES_BOX
        want = [nodes_to_resolve(a.max - a.min, s / BOX_NODES_PER_NOISE_STD)
                for a, s in zip(g.axes[:2], response_noise_std(*_model(p)), strict=True)]
        got = g.shape[:2]
        for a, n, w in zip(g.axes[:2], got, want, strict=True):
            assert MAX_DEFAULT_N[a.name] < n <= w and n % 2 == 1
        if math.prod(want) * x3.n <= MAX_DEFAULT_NODES_BOX:
            assert list(got) == want, preset
        else:  # scaled by one factor: the ratios agree to the rounding to odd counts
            r = [n / w for n, w in zip(got, want, strict=True)]
            assert r[0] == pytest.approx(r[1], abs=3 / min(got))
            assert math.prod(got) * x3.n > 0.97 * MAX_DEFAULT_NODES_BOX  # ... and use it
    f3 = Problem.from_config(load_config(PAPER_TOML, ["model.case='D'", "noise.preset='F3'"]))
    assert f3.grid["x3"].n == 15 and f3.pi.dt == pytest.approx(f3.gear.t_p / 50)
    # from the step's own transition (alpha dt 0.97) the rule would give 13
    std = math.sqrt(f3.noise.transition(f3.pi.dt)[1][0, 0])
    assert nodes_to_resolve(f3.grid["x3"].max - f3.grid["x3"].min, std) < 15
    f2 = load_config(PAPER_TOML, ["model.case='D'", "grid.x3.n=11"])  # a given x3 count
    assert resolve_grid(f2).shape == (1169, 737, 11)
    tiny = load_config(PAPER_TOML, ["model.case='D'", "pi.dt=1e-5"])  # would ask for 721
    assert resolve_grid(tiny)["x3"].n == MAX_DEFAULT_N3


def test_case_c_default_x3_nodes_resolve_the_loading_phase():
    """Case C: neighbouring x3 nodes' phases lambda x3 t_end differ by <= 0.8 rad (C-F1 missed
    the target at 1.6, met it at 0.8; BENCHMARKS), odd, within [31, 121]; other cases and
    short case C runs keep DEFAULT_N."""
    from gearpi.grid import CASE_C_PHASE_PER_NODE, MAX_DEFAULT_N3

    assert resolve_grid(load_config(PAPER_TOML))["x3"].n == DEFAULT_N["x3_first"]
    cfg = load_config(PAPER_TOML, ["model.case='C'"])
    x3 = resolve_grid(cfg)["x3"]
    phase = cfg.gear().params().lam * max(cfg.save_times()) * x3.h
    assert x3.n % 2 == 1 and phase <= CASE_C_PHASE_PER_NODE < phase * (x3.n - 1) / (x3.n - 3)
    short = load_config(PAPER_TOML, ["model.case='C'", "time.end=3"])
    assert resolve_grid(short)["x3"].n == DEFAULT_N["x3_first"]
    for none in (["time.end=0.0", "time.save=[0.0]"], ["model.noise_intensity=0.0"]):
        cfg = load_config(PAPER_TOML, ["model.case='C'", *none])  # no phase to resolve
        assert resolve_grid(cfg)["x3"].n == DEFAULT_N["x3_first"], none
    steady = load_config(PAPER_TOML, ["model.case='C'", "time.end='stationary'"])
    assert resolve_grid(steady)["x3"].n == MAX_DEFAULT_N3


def test_response_noise_std_without_a_stationary_law_is_zero():
    """Undamped (zeta = 0): the linear oscillator has no stationary law; the grid sizing then
    uses no noise-driven spread (and no NaN reaches the box or the node counts)."""
    cfg = load_config(PAPER_TOML, ["model.zeta=0.0"])
    assert response_noise_std(*_model(cfg)) == (0.0, 0.0)
    g = resolve_grid(cfg)
    assert g.shape[:2] == (DEFAULT_N["x1"], DEFAULT_N["x2"])
    assert all(np.isfinite([a.min, a.max]).all() for a in g.axes)
