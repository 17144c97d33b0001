"""Config validation: every bad-input class ends in ONE line naming key, value, what is allowed."""

from __future__ import annotations

import math
import tomllib

import pytest

from conftest import PAPER_TOML
from gearpi.config import (
    Config,
    ConfigError,
    PIConfig,
    config_from_dict,
    load_config,
    parse_override,
)
from gearpi.grid import resolve_grid

BAD = [
    # (data, substrings the one-line message must contain)
    ({"model": {"zeta": -0.1}}, ["model.zeta", "-0.1", ">= 0"]),
    ({"model": {"Omega_h": 0.0}}, ["model.Omega_h", "0.0", "> 0"]),
    ({"model": {"zeta": math.nan}}, ["model.zeta", "nan", "finite"]),
    ({"model": {"F_m": math.inf}}, ["model.F_m", "inf", "finite"]),
    ({"model": {"zeta": "abc"}}, ["model.zeta", "'abc'", "number"]),
    ({"model": {"case": "E"}}, ["model.case", "'E'", "'A'"]),
    ({"model": {"excitation": "torque"}}, ["model.excitation", "'force'"]),
    ({"model": {"foo": 1}}, ["model.foo", "unknown key", "zeta"]),
    ({"foo": {}}, ["foo", "unknown key", "model"]),
    ({"model": {"stiffness": {"kind": "sawtooth"}}}, ["model.stiffness.kind", "'square'"]),
    ({"model": {"stiffness": {"low": -0.8}}}, ["model.stiffness.low", "> 0"]),
    ({"model": {"stiffness": {"kind": "table", "phase": [0.0, 0.5], "values": [1.0]}}},
     ["model.stiffness", "same"]),
    ({"model": {"stiffness": {"kind": "table", "phase": [0.2, 0.5], "values": [1.0, 2.0]}}},
     ["model.stiffness", "start at 0"]),
    ({"noise": {"alpha": 0.0}}, ["noise.alpha", "> 0"]),
    ({"noise": {"kind": "pink"}}, ["noise.kind", "'white'"]),
    ({"noise": {"preset": "F9"}}, ["noise.preset", "'F1'"]),
    ({"noise": {"kind": "white"}, "model": {"case": "C"}}, ["model.case", "noise.kind", "white"]),
    ({"initial": {"std": [0.0, 0.25]}}, ["initial.std[0]", "> 0"]),
    ({"initial": {"std": [0.5]}}, ["initial.std"]),
    ({"initial": {"mean": [0, 0, 0]}}, ["initial.mean"]),
    ({"time": {"end": -1.0}}, ["time.end", "-1.0", ">= 0"]),
    ({"time": {"end": 5, "save": [1, 6]}}, ["time", "save times"]),
    ({"time": {"save": [2, 1]}}, ["time", "increase"]),
    ({"time": {"unit": "seconds"}}, ["time.unit", "'periods'"]),
    ({"time": {"end": "forever"}}, ["time.end", "'forever'", '"stationary"', ">= 0"]),
    ({"time": {"end": True}}, ["time.end", "True", '"stationary"']),
    ({"time": {"end": "stationary", "save": [1, 2]}}, ["time.save", "not allowed",
                                                       "save_phases"]),
    ({"time": {"end": 5, "tol": 1e-3}}, ["time.tol", "0.001", '"stationary" only', "5.0"]),
    ({"time": {"max_periods": 50}}, ["time.max_periods", '"stationary" only', "10.0"]),
    ({"time": {"end": 5, "save_phases": 4}}, ["time.save_phases", '"stationary" only']),
    ({"time": {"end": "stationary", "tol": 0}}, ["time.tol", "0", "> 0"]),
    ({"time": {"end": "stationary", "max_periods": 0}}, ["time.max_periods", ">= 1"]),
    ({"time": {"end": "stationary", "max_periods": 2.5}}, ["time.max_periods", "integer"]),
    ({"time": {"end": "stationary", "save_phases": 0}}, ["time.save_phases", ">= 1"]),
    ({"grid": {"x1": {"min": 1, "max": 0, "n": 5}}}, ["grid.x1", "min", "max"]),
    ({"grid": {"x1": {"min": 0, "max": 1, "n": 1}}}, ["grid.x1.n", "1", ">= 4"]),
    ({"pi": {"stepping": "magic"}}, ["pi.stepping", "'fixed'"]),
    ({"pi": {"dt": 0}}, ["pi.dt", "> 0"]),
    ({"pi": {"dt_min": 0.5, "dt_max": 0.1}}, ["pi", "dt_min"]),
    ({"mcs": {"n_samples": 0}}, ["mcs.n_samples", ">= 1"]),
    ({"mcs": {"n_samples": 1.5}}, ["mcs.n_samples", "integer"]),
    ({"mcs": {"seed": -1}}, ["mcs.seed", ">= 0"]),
    ({"mcs": {"scheme": "euler"}}, ["mcs.scheme", "'rkm'"]),
]


@pytest.mark.parametrize(("data", "needles"), BAD, ids=[str(b[0]) for b in BAD])
def test_bad_input_is_one_clear_line(data, needles):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("config error:")
    for needle in needles:
        assert needle in msg, msg


def test_an_axis_given_in_part_is_checked_where_the_grid_is_resolved():
    """Loading integrates no orbits (issue 16): the defaults of an axis given in part are
    checked by resolve_grid, in the same one line (the CLI: exit 2, tests/test_robustness)."""
    cfg = config_from_dict({"grid": {"x1": {"min": 10}}})
    with pytest.raises(ConfigError) as info:
        resolve_grid(cfg)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("config error:")
    for needle in ["grid.x1", "min (10)", "smaller than max"]:
        assert needle in msg, msg


def test_defaults_and_paper_file():
    cfg = load_config(PAPER_TOML)
    assert cfg.model.excitation == "force"
    assert cfg.noise.preset == "F2"
    assert cfg.time_scale == pytest.approx(2 * math.pi / 0.65)
    assert cfg.save_times() == pytest.approx([10 * 2 * math.pi / 0.65])


def test_stationary_end_defaults_round_trip_and_candidate_saves():
    """``end = "stationary"`` fills tol, max_periods, save_phases (stored in the result's
    TOML, read back equal); a numeric end writes none of them (old configs and their hashes
    unchanged); the candidate saves are every period sample and phase up to the cap."""
    cfg = load_config(PAPER_TOML, ['time.end="stationary"', "time.save_phases=4"])
    assert cfg.time.stationary and (cfg.time.tol, cfg.time.max_periods) == (1e-4, 500)
    assert config_from_dict(tomllib.loads(cfg.to_toml())) == cfg
    assert "max_periods = 500" in cfg.to_toml()
    t_p = 2 * math.pi / 0.65
    save = cfg.save_times()
    assert len(save) == 4 * 500 + 1
    assert save[:3] == pytest.approx([0, t_p / 4, t_p / 2]) and save[-1] == pytest.approx(
        500 * t_p)
    numeric = load_config(PAPER_TOML)
    assert not numeric.time.stationary and "tol" not in numeric.to_toml()
    assert numeric.time.tol is None and numeric.save_times() == pytest.approx([10 * t_p])


def test_toml_round_trip_keeps_everything():
    cfg = load_config(PAPER_TOML, ["grid.x1.min=-3", "grid.x1.max=4", "grid.x1.n=50",
                                   "time.save=[1, 5, 10]"])
    again = config_from_dict(tomllib.loads(cfg.to_toml()))
    assert again == cfg


def test_overrides_parse_toml_values():
    assert parse_override("model.zeta=0.1") == (["model", "zeta"], 0.1)
    assert parse_override("model.case=B") == (["model", "case"], "B")
    assert parse_override('model.case="B"') == (["model", "case"], "B")
    assert parse_override("time.save=[1, 2]") == (["time", "save"], [1, 2])
    assert parse_override("model.backlash.enabled=false") == (
        ["model", "backlash", "enabled"], False)
    cfg = load_config(PAPER_TOML, ["model.case=C", "mcs.n_samples=10"])
    assert (cfg.model.case, cfg.mcs.n_samples) == ("C", 10)
    with pytest.raises(ConfigError, match="section.key=value"):
        parse_override("zeta")
    with pytest.raises(ConfigError, match="not a section"):
        load_config(PAPER_TOML, ["model.zeta.x=1"])


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[model\nzeta = ")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_config(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_config(binary)


def test_config_is_immutable():
    cfg = Config()
    with pytest.raises(Exception, match="frozen"):
        cfg.model.zeta = 1.0  # type: ignore[misc]


def test_save_times_below_the_time_resolution_are_refused():
    with pytest.raises(ConfigError, match=r"time\.save.*closer than the time resolution"):
        config_from_dict({"time": {"end": 1.0, "save": [0.5, 0.5 + 1e-15, 1.0]}})
    with pytest.raises(ConfigError, match="closer than the time resolution"):
        config_from_dict({"time": {"end": 1e-20}})
    assert config_from_dict({"time": {"end": 0.0}}).save_times() == [0.0]


# -- case C's PI defaults ---------------------------------------------------------------------
def test_case_c_steps_follow_the_phase_rule():
    """``t_p / n`` is the largest multiple-of-100 divisor of the period that keeps the chain's
    phase error per step within its chain's bound (it fails for ``n - 100``), and grows with
    the filter's speed and the end time: 10 t_p gives the steps measured accurate against the
    oracle in BENCHMARKS.md (frozen chain: F2 t_p/400, F3 t_p/2000; matched chain, case C's
    default: F1 and F2 t_p/100, F3 t_p/400)."""
    from gearpi.defaults import (
        CASE_C_STEP_DIVISOR,
        case_c_phase_max,
        case_c_phase_per_step,
        case_c_steps_per_period,
    )
    from gearpi.model import filter_preset

    t_p = 2.0 * math.pi / 0.65
    got = {}
    for chain in ("frozen", "matched"):
        bound = case_c_phase_max(chain)
        for preset in ("F1", "F2", "F3", "F_alpha3", "F_beta1"):
            flt = filter_preset(preset)
            for periods in (1.0, 10.0, 37.0):
                n = case_c_steps_per_period(flt, 0.05, t_p, periods * t_p, bound)
                assert n % CASE_C_STEP_DIVISOR == 0
                assert case_c_phase_per_step(flt, 0.05, periods * t_p, t_p / n) <= bound
                if n > CASE_C_STEP_DIVISOR:
                    coarser = t_p / (n - CASE_C_STEP_DIVISOR)
                    assert case_c_phase_per_step(flt, 0.05, periods * t_p, coarser) > bound
                got[chain, preset, periods] = n
    assert [got["frozen", p, 10.0] for p in ("F1", "F2", "F3")] == [100, 400, 2000]
    assert [got["matched", p, 10.0] for p in ("F1", "F2", "F3")] == [100, 100, 400]
    assert got["frozen", "F3", 1.0] < got["frozen", "F3", 10.0] < got["frozen", "F3", 37.0]
    assert case_c_steps_per_period(filter_preset("F3"), 0.05, t_p, 10 * t_p) == 2000


def test_case_c_gets_its_pi_defaults_where_not_given():
    """Case C with a filter and a numeric end: ``[pi] dt``, ``graded``, ``adapt_box`` and
    ``box_tail`` not given take case C's defaults (and are stored in the result's TOML): the
    matched chain's graded step, t_p/100 at the longest; ungraded (or with the frozen chain)
    the phase rule's step at the end; given ones are kept (a given dt is not graded); other
    cases, white noise and ``end = "stationary"`` keep the general defaults."""
    c3 = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'"])
    assert c3.pi.dt == pytest.approx(1 / 100) and c3.pi.graded is True
    assert c3.pi.adapt_box is True and c3.pi.chain == "matched"
    ungraded = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'",
                                        "pi.graded=false"])
    assert ungraded.pi.dt == pytest.approx(1 / 400) and ungraded.pi.graded is False
    frozen = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'",
                                      "pi.chain='frozen'"])
    assert frozen.pi.dt == pytest.approx(1 / 2000) and not frozen.pi.graded
    assert c3.pi.box_tail == 1e-6
    again = config_from_dict(tomllib.loads(c3.to_toml()))
    assert again == c3
    kept = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'", "pi.dt=0.01",
                                    "pi.adapt_box=false", "pi.box_tail=1e-9"])
    assert kept.pi.dt == 0.01 and kept.pi.adapt_box is False and kept.pi.box_tail == 1e-9
    assert not kept.pi.graded and "graded" not in kept.to_toml()
    in_time = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F2'", "time.unit='time'",
                                       f"time.end={10 * 2 * math.pi / 0.65}"])
    assert in_time.pi.dt == pytest.approx(2 * math.pi / 0.65 / 100)  # matched chain
    short = load_config(PAPER_TOML, ["model.case='C'", "noise.preset='F3'", "time.end=1"])
    assert short.pi.dt == 0.01 and short.pi.adapt_box is True
    for other in (["model.case='A'", "model.backlash.enabled=false", "noise.preset='F3'"],
                  ["model.case='B'", "pi.dt=0.01"],
                  ["model.case='C'", "time.end='stationary'"],
                  ["model.case='D'", "time.end='stationary'"]):
        cfg = load_config(PAPER_TOML, other)
        assert cfg.pi.dt == PIConfig().dt and cfg.pi.adapt_box is False, other
        assert cfg.pi.box_tail == Config().pi.box_tail, other
        assert not cfg.pi.graded, other
    for bad in (["model.case='A'", "pi.graded=true"],
                ["model.case='C'", "pi.graded=true", "pi.stepping='adaptive'"],
                ["model.case='B'", "noise.preset='none'", "noise.kind='white'",
                 "pi.graded=true"]):
        with pytest.raises(ConfigError, match="pi.graded"):
            load_config(PAPER_TOML, bad)


def test_slow_first_order_filter_gets_the_long_step_where_not_given():
    """Cases A and B with backlash and a first-order filter with alpha dt <= 0.2 at t_p/50
    (F1, F2; with the matched chain, their default, <= 1: F3 too), or case A with a
    second-order filter with alpha dt <= 0.44 (all six presets), fixed stepping and a numeric
    end: ``[pi] dt`` not given is t_p/50 (stored in the TOML, in the run's time unit), and so
    is case B's with a second-order filter with alpha dt <= 0.2 (F_alpha1, F_alpha2); a given
    step, the linear model, F3 with the frozen chain (in case D too), the faster second-order
    filters in case B and every one in cases C and D, white noise, adaptive or event
    stepping, a stationary end and ``[first_passage]`` keep their own rules
    (gearpi.defaults.long_step)."""
    from gearpi.defaults import LONG_STEP_PER_PERIOD, long_step
    from gearpi.model import NoiseFilter, filter_preset

    t_p = 2 * math.pi / 0.65
    assert LONG_STEP_PER_PERIOD == 50
    for case in "AB":
        for preset in ("F1", "F2"):
            cfg = load_config(PAPER_TOML, [f"model.case='{case}'", f"noise.preset='{preset}'"])
            assert cfg.pi.dt == pytest.approx(1 / 50), (case, preset)
            assert config_from_dict(tomllib.loads(cfg.to_toml())) == cfg
    for preset in ("F_alpha1", "F_alpha2", "F_alpha3", "F_beta1", "F_beta2", "F_beta3"):
        cfg = load_config(PAPER_TOML, [f"noise.preset={preset!r}"])
        assert cfg.pi.dt == pytest.approx(1 / 50), preset
    for preset in ("F_alpha1", "F_alpha2"):  # case B: alpha dt <= 0.2 (measured: F_alpha2)
        cfg = load_config(PAPER_TOML, ["model.case='B'", f"noise.preset={preset!r}"])
        assert cfg.pi.dt == pytest.approx(1 / 50), preset
    in_time = load_config(PAPER_TOML, ["time.unit='time'", f"time.end={10 * t_p}"])
    assert in_time.pi.dt == pytest.approx(t_p / 50)
    for case in "AB":  # F3 (alpha dt 0.97) with the matched chain, its default there
        cfg = load_config(PAPER_TOML, [f"model.case='{case}'", "noise.preset='F3'"])
        assert cfg.pi.chain == "matched" and cfg.pi.dt == pytest.approx(1 / 50), case
    fp = "first_passage={event='below', level=-1.0}"
    for other in (["pi.dt=0.005"], ["model.backlash.enabled=false"],
                  ["noise.preset='F3'", "pi.chain='frozen'"],
                  ["model.case='B'", "noise.preset='F_alpha3'"],
                  ["model.case='B'", "noise.preset='F_beta1'"],
                  ["model.case='C'", "noise.preset='F_alpha2'", "time.end=1"],
                  ["model.case='D'", "noise.preset='F_alpha2'"],
                  ["noise.preset='none'", "noise.kind='white'"],
                  ["model.case='C'", "noise.preset='F1'", "time.end=1"],
                  ["model.case='D'", "noise.preset='F3'", "pi.chain='frozen'"],
                  ["pi.stepping='adaptive'"], ["pi.stepping='event'"],
                  ["time.end='stationary'"], [fp]):
        cfg = load_config(PAPER_TOML, other)
        want = 0.005 if other == ["pi.dt=0.005"] else PIConfig().dt
        assert cfg.pi.dt == want, other
    # the rule's bound: F2's alpha dt at t_p/50 is 0.193, F3's 0.97 (1.0 with the matched chain)
    assert long_step("A", True, filter_preset("F2"), t_p) == pytest.approx(t_p / 50)
    assert long_step("A", True, filter_preset("F3"), t_p) is None
    assert long_step("B", True, filter_preset("F3"), t_p, "matched") == pytest.approx(t_p / 50)
    fast = NoiseFilter.first_order_equal_energy(1.1 * 50 / t_p)  # alpha dt 1.1
    assert long_step("A", True, fast, t_p, "matched") is None
    assert long_step("C", True, filter_preset("F1"), t_p) is None
    assert long_step("D", True, filter_preset("F2"), t_p) == pytest.approx(t_p / 50)
    assert long_step("D", True, filter_preset("F3"), t_p) is None
    assert long_step("D", True, filter_preset("F3"), t_p, "matched") == pytest.approx(t_p / 50)
    assert long_step("A", True, filter_preset("F_alpha3"), t_p) == pytest.approx(t_p / 50)
    assert long_step("B", True, filter_preset("F_alpha2"), t_p) == pytest.approx(t_p / 50)
    assert long_step("B", True, filter_preset("F_alpha3"), t_p) is None


def test_first_order_filter_gets_the_matched_chain_in_cases_a_and_b():
    """Cases A, B and D with a first-order filter: ``[pi] chain`` not given is "matched"
    (gearpi.defaults.FORCING_CHAIN; also in stationary and first-passage runs, so that one
    problem has one chain), stored in the TOML; a given chain is kept; event stepping (no
    chain option), second-order filters and white noise keep "frozen"; case C has its own
    matched chain."""
    fp = "first_passage={event='below', level=-1.0}"
    for case in "AB":
        for extra in ([], ["noise.preset='F1'"], ["noise.preset='F3'"],
                      ["model.backlash.enabled=false"], ["time.end='stationary'"], [fp],
                      ["pi.stepping='adaptive'"]):
            cfg = load_config(PAPER_TOML, [f"model.case='{case}'", *extra])
            assert cfg.pi.chain == "matched", (case, extra)
            assert config_from_dict(tomllib.loads(cfg.to_toml())) == cfg
    for other in (["pi.chain='frozen'"], ["pi.stepping='event'"], ["noise.preset='F_alpha2'"],
                  ["noise.preset='none'", "noise.kind='white'"],
                  ["model.case='D'", "noise.preset='F_alpha2'"]):
        assert load_config(PAPER_TOML, other).pi.chain == "frozen", other
    for case in "CD":  # case C's own matched chain; case D's, as A's and B's
        assert load_config(PAPER_TOML, [f"model.case='{case}'"]).pi.chain == "matched"


def test_case_d_gets_the_adaptive_box_where_not_given():
    """Case D with a filter and a numeric end: ``adapt_box = true`` and ``box_tail = 1e-6``
    where not given (its PDF runs along thin filaments the fixed grid smears: BENCHMARKS), with
    a first-order filter the active set at ``active_threshold = 1e-8`` (0: dense) and the
    matched chain, and ``dt = t_p/50`` with two RK4 sub-steps where neither is given (with
    one its filaments moved with the step: gearpi.defaults.long_step,
    LONG_STEP_SUBSTEPS_CASE_D): F1 and F2 (alpha dt <= 0.2 at t_p/50) with either chain, F3
    (0.97) with the matched one only; given values are kept."""
    frozen = load_config(PAPER_TOML, ["model.case='D'", "noise.preset='F3'",
                                      "pi.chain='frozen'"])
    assert frozen.pi.dt == PIConfig().dt and frozen.pi.substeps == 1
    for preset, dt, m in (("F1", 1 / 50, 2), ("F2", 1 / 50, 2), ("F3", 1 / 50, 2)):
        d = load_config(PAPER_TOML, ["model.case='D'", f"noise.preset='{preset}'"])
        assert d.pi.adapt_box is True and d.pi.box_tail == 1e-6 and d.pi.chain == "matched"
        assert d.pi.dt == pytest.approx(dt) and d.pi.substeps == m, preset
        assert d.pi.active_threshold == 1e-8  # the active set (measured with F2: BENCHMARKS)
        assert config_from_dict(tomllib.loads(d.to_toml())) == d
    for given in (["pi.substeps=1"], ["pi.dt=0.01"]):  # the step and its sub-steps go together
        d = load_config(PAPER_TOML, ["model.case='D'", *given])
        assert d.pi.dt == PIConfig().dt and d.pi.substeps == 1, given
    dense = load_config(PAPER_TOML, ["model.case='D'", "pi.active_threshold=0.0"])
    assert dense.pi.active_threshold == 0.0 and dense.pi.adapt_box is True
    for other in (["model.case='D'", "noise.preset='F_alpha2'"], ["model.case='C'"],
                  ["model.case='D'", "time.end='stationary'"]):
        assert load_config(PAPER_TOML, other).pi.active_threshold is None, other
    kept = load_config(PAPER_TOML, ["model.case='D'", "pi.adapt_box=false", "pi.box_tail=1e-9"])
    assert kept.pi.adapt_box is False and kept.pi.box_tail == 1e-9
    one = load_config(PAPER_TOML, ["model.case='D'", "pi.box_tail=1e-8"])
    assert one.pi.adapt_box is True and one.pi.box_tail == 1e-8


def test_second_order_filter_gets_the_active_set_in_cases_a_and_b():
    """A second-order filter (4D) in case A or B with a numeric end: ``active_threshold =
    1e-8`` where not given (measured 1.17-1.26x faster at the dense engine's answer to 5e-8:
    gearpi.defaults.SECOND_ORDER_ACTIVE_THRESHOLD), stored in the TOML; a given one is kept
    (0: dense); first-order filters in A and B, white noise, cases C and D in 4D and a
    stationary end keep the dense engine."""
    for case in "AB":
        for preset in ("F_alpha1", "F_alpha3", "F_beta1"):
            cfg = load_config(PAPER_TOML, [f"model.case='{case}'", f"noise.preset={preset!r}"])
            assert cfg.pi.active_threshold == 1e-8, (case, preset)
            assert config_from_dict(tomllib.loads(cfg.to_toml())) == cfg
    dense = load_config(PAPER_TOML, ["noise.preset='F_alpha2'", "pi.active_threshold=0.0"])
    assert dense.pi.active_threshold == 0.0
    for other in (["noise.preset='F2'"], ["model.case='B'", "noise.preset='F3'"],
                  ["noise.preset='none'", "noise.kind='white'"],
                  ["model.case='C'", "noise.preset='F_alpha2'"],
                  ["model.case='D'", "noise.preset='F_alpha2'"],
                  ["noise.preset='F_alpha2'", "time.end='stationary'"]):
        assert load_config(PAPER_TOML, other).pi.active_threshold is None, other
