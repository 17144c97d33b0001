"""Physical gear data (paper Appendix, A1-A12): the conversion, its inverse, the [physical]
config section and results in physical units.

Closed-form checks first: a worked example by hand, the 2-DOF equations (A1, A2) against the
dimensionless model kernel, Euler-Maruyama paths in SI against the dimensionless ones.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from gearpi.config import ConfigError, config_from_dict, load_config
from gearpi.grid import resolve_grid
from gearpi.io import make_result
from gearpi.model.gear import gear_accel_array
from gearpi.model.physical import (
    Dimensionless,
    GearPhysical,
    TorqueNoise,
    describe,
    equivalent_mass,
)
from gearpi.units import UnitsError, axis_label, frequency_hz, to_dimensionless, to_physical

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "physical_gear.toml"

#: float64 rounding of a handful of products and square roots: far below 1e-12
RTOL_ROUND = 1e-12

# The worked example: round numbers chosen so that every derived value has a closed form.
HAND = dict(I_g1=1e-3, I_g2=4e-3, d_g1=0.05, d_g2=0.1, k_hm=2e8, b=1e-4, T_g1m=50.0,
            e_a=1e-5, speed_rpm=6000.0, z_g1=25, c_h=400.0)


def hand_gear(**kw) -> GearPhysical:
    return GearPhysical(**{**HAND, **kw})


def physical_dict(**kw) -> dict:
    """``[physical]`` of the worked example with a first-order torque noise."""
    out = {**HAND, "noise_kind": "first_order", "noise_torque_rms": 5.0,
           "noise_bandwidth": 500.0}
    out.update(kw)
    return {k: v for k, v in out.items() if v is not None}


# -- the conversion by hand ------------------------------------------------------------------
def test_worked_example_by_hand():
    g = hand_gear(noise=TorqueNoise.first_order(bandwidth=500.0, rms=5.0))
    # (A5a) m_c1 = 4 I1 I2 / (d2^2 I1 + d1^2 I2) = 4 * 1e-3 * 4e-3 / (0.01 * 1e-3 + 0.0025 * 4e-3)
    #            = 1.6e-5 / 2e-5 = 0.8 kg
    assert g.m_c1 == pytest.approx(0.8, rel=RTOL_ROUND)
    # omega_n = sqrt(2e8 / 0.8) = sqrt(2.5e8) = 5000 sqrt(10) rad/s
    assert g.omega_n == pytest.approx(5000 * math.sqrt(10), rel=RTOL_ROUND)
    d = g.dimensionless("force")
    # zeta = c_h / (2 m_c1 omega_n) = 400 / (1.6 * 5000 sqrt(10)) = 0.05 / sqrt(10)
    assert d.zeta == pytest.approx(0.05 / math.sqrt(10), rel=RTOL_ROUND)
    # (A6) F_bar_m = 2 * 50 / 0.05 = 2000 N;  b k_hm = 1e-4 * 2e8 = 2e4 N;  F_m = 0.1
    assert g.mesh_force == pytest.approx(2000.0, rel=RTOL_ROUND)
    assert d.F_m == pytest.approx(0.1, rel=RTOL_ROUND)
    # mesh: 25 teeth * 6000 rpm / 60 = 2500 Hz -> Omega_bar_h = 5000 pi rad/s;
    # Omega_h = 5000 pi / (5000 sqrt(10)) = pi / sqrt(10)
    assert d.Omega_h == pytest.approx(math.pi / math.sqrt(10), rel=RTOL_ROUND)
    # (A8) force amplitude m_c1 e_a Omega_bar_h^2 / (b k_hm) = (e_a / b) Omega_h^2
    #      = 0.1 * pi^2 / 10 = 0.01 pi^2 ("force", c = 1)
    assert d.F_ah == pytest.approx(0.01 * math.pi**2, rel=RTOL_ROUND)
    # ... and e_a / b = 0.1 with c = Omega_h^2 ("transmission_error", A11)
    assert g.dimensionless("transmission_error").F_ah == pytest.approx(0.1, rel=RTOL_ROUND)
    # (A9) 2 m_c1 / m_c2 = m_c1 d1 / (2 I1) = 0.8 * 0.05 / 2e-3 = 20 1/m;
    #      lambda = 20 * 5 N m / 2e4 N = 5e-3
    assert g.torque_to_force == pytest.approx(20.0, rel=RTOL_ROUND)
    assert d.noise_intensity == pytest.approx(5e-3, rel=RTOL_ROUND)
    # alpha = 2 pi 500 / (5000 sqrt(10)) = pi / (5 sqrt(10)); unit variance: gamma^2 = 2 alpha
    assert d.noise.alpha == pytest.approx(math.pi / (5 * math.sqrt(10)), rel=RTOL_ROUND)
    assert d.noise.variance == pytest.approx(1.0, rel=RTOL_ROUND)
    s = g.scales()
    assert (s.length, s.torque) == (1e-4, 5.0)
    assert s.velocity == pytest.approx(0.5 * math.sqrt(10), rel=RTOL_ROUND)  # b omega_n, m/s
    assert s.time == pytest.approx(1 / (5000 * math.sqrt(10)), rel=RTOL_ROUND)
    assert s.frequency == pytest.approx(2500 * math.sqrt(10) / math.pi, rel=RTOL_ROUND)


def test_second_order_and_white_by_hand():
    # second order, centre 1000 Hz, bandwidth 200 Hz: alpha = (2 pi 1000 / omega_n)^2
    # = (2 pi / (5 sqrt(10)))^2 = 4 pi^2 / 250; beta = 2 pi 200 / omega_n = pi / (12.5 sqrt(10))
    d = hand_gear(noise=TorqueNoise.second_order(1000.0, 200.0, rms=5.0)).dimensionless()
    assert d.noise.alpha == pytest.approx(4 * math.pi**2 / 250, rel=RTOL_ROUND)
    assert d.noise.beta == pytest.approx(math.pi / (12.5 * math.sqrt(10)), rel=RTOL_ROUND)
    assert d.noise.variance == pytest.approx(1.0, rel=RTOL_ROUND)
    # white, one-sided level G = 0.02 (N m)^2/Hz: lambda = kappa sqrt(G omega_n / 2)
    # = 1e-3 * sqrt(0.01 * 5000 sqrt(10)) = 1e-3 * sqrt(50 sqrt(10))
    d = hand_gear(noise=TorqueNoise.white(psd=0.02)).dimensionless()
    assert d.noise.kind == "white"
    assert d.noise_intensity == pytest.approx(1e-3 * math.sqrt(50 * math.sqrt(10)), rel=1e-12)


def test_equivalent_mass_is_symmetric_and_reduces_to_one_gear():
    # swapping the gears leaves m_c1 unchanged; a huge gear inertia leaves 4 I1 / d1^2
    assert equivalent_mass(1.0, 2.0, 0.3, 0.5) == pytest.approx(equivalent_mass(2.0, 1.0, 0.5, 0.3))
    assert equivalent_mass(1e-3, 1e12, 0.05, 0.1) == pytest.approx(4e-3 / 0.05**2, rel=1e-9)


def test_psd_level_matches_the_filter_spectrum():
    """The given one-sided PSD level G (N m)^2/Hz is what the dimensionless filter produces:
    G_bar(f) = 4 pi S_bar(2 pi f), S_bar(w) = sigma^2 S(w / omega_n) / omega_n (eqs. 9, 12)."""
    g = hand_gear()
    wn = g.omega_n

    def one_sided(gear, f):
        d, s = gear.dimensionless(), gear.scales()
        return 4 * math.pi * s.torque**2 * d.noise.psd(2 * math.pi * f / wn) / wn

    g1 = hand_gear(noise=TorqueNoise.first_order(bandwidth=300.0, psd=0.5))
    assert one_sided(g1, 0.0) == pytest.approx(0.5, rel=1e-12)
    assert one_sided(g1, 300.0) == pytest.approx(0.25, rel=1e-12)  # corner: half power
    g2 = hand_gear(noise=TorqueNoise.second_order(centre=900.0, bandwidth=150.0, psd=0.5))
    assert one_sided(g2, 900.0) == pytest.approx(0.5, rel=1e-12)
    # half-power points of eq. (12): f = (+-df + sqrt(df^2 + 4 f0^2)) / 2, exactly df apart
    lo, hi = ((s * 150.0 + math.sqrt(150.0**2 + 4 * 900.0**2)) / 2 for s in (-1, 1))
    assert one_sided(g2, lo) == pytest.approx(0.25, rel=1e-12)
    assert one_sided(g2, hi) == pytest.approx(0.25, rel=1e-12)
    assert hi - lo == pytest.approx(150.0, rel=1e-12)


# -- the Appendix equations against the model kernel ----------------------------------------
def two_dof_relative_acceleration(g: GearPhysical, th, dth, t, T1w):
    """q_bar'' from eqs. (A1)-(A3) (2-DOF, SI), with T_g2 = T_g2m = T_g1m d2 / d1 (A6) and the
    stiffness k_h = k_hm (1 -/+ eps) of the square wave in the mesh period 60 / (z n)."""
    eps = g.stiffness_variation
    Wm = g.Omega_bar_h
    e, de, dde = (g.e_a * np.cos(Wm * t), -g.e_a * Wm * np.sin(Wm * t),
                  -g.e_a * Wm**2 * np.cos(Wm * t))
    q = g.d_g1 * th[0] / 2 - g.d_g2 * th[1] / 2 - e  # (A3)
    dq = g.d_g1 * dth[0] / 2 - g.d_g2 * dth[1] / 2 - de
    phase = (t * g.z_g1 * g.speed_rpm / 60.0) % 1.0
    kh = g.k_hm * np.where(phase < 0.5, 1 - eps, 1 + eps)
    f = np.where(q > g.b, q - g.b, np.where(q < -g.b, q + g.b, 0.0))  # (A10)
    mesh = g.c_h * dq + kh * f
    T1, T2 = g.T_g1m + T1w, g.T_g1m * g.d_g2 / g.d_g1
    dd1 = (T1 - g.d_g1 / 2 * mesh) / g.I_g1  # (A1)
    dd2 = (-T2 + g.d_g2 / 2 * mesh) / g.I_g2  # (A2)
    return q, dq, g.d_g1 * dd1 / 2 - g.d_g2 * dd2 / 2 - dde


@pytest.mark.parametrize("excitation", ["force", "transmission_error"])
def test_two_dof_equations_equal_the_dimensionless_kernel(excitation):
    """(A1)-(A3) in SI, scaled by (A11), give the acceleration of the model kernel."""
    phys = physical_dict(stiffness_variation=0.2)
    cfg = config_from_dict({"physical": phys, "model": {"excitation": excitation}})
    g, p = cfg.physical.build(), cfg.gear().params()
    rng = np.random.default_rng(1)
    n = 2000
    # angles around the static deflection so that all three backlash zones are sampled
    th = rng.normal(0, 3 * g.b, (2, n)) / np.array([[g.d_g1 / 2], [g.d_g2 / 2]])
    dth = rng.normal(0, 0.5, (2, n))
    t = rng.uniform(0, 5e-3, n)
    T1w = rng.normal(0, 5.0, n)
    q, dq, ddq = two_dof_relative_acceleration(g, th, dth, t, T1w)
    wn, b = g.omega_n, g.b
    assert (q > b).any() and (q < -b).any() and (abs(q) < b).any()
    a = gear_accel_array(wn * t, q / b, dq / (b * wn), T1w / 5.0, p)
    # the dimensionless accelerations are O(1); rounding of the SI sums (forces ~1e3 N over
    # b k_hm = 2e4 N) is ~1e-13: 1e-9 is far above it and far below any convention error
    np.testing.assert_allclose(ddq / (b * wn**2), a, rtol=0, atol=1e-9)


def _physical_em(g: GearPhysical, n_paths: int, dt_bar: float, n_steps: int, z):
    """Euler-Maruyama of (A4) in SI with the torque noise's own filter (SI parameters)."""
    n = g.noise  # SI only: omega_n enters nowhere on this side
    q = np.zeros(n_paths)
    v = np.zeros(n_paths)
    y = np.zeros((2, n_paths))  # filter states: (T,) or (G_bar, T)
    sig = n.sigma if n.kind != "white" else None
    Wm = g.Omega_bar_h
    tp = 60.0 / (g.z_g1 * g.speed_rpm)
    out = []
    for k in range(n_steps):
        t = k * dt_bar
        T = y[1] if n.kind == "second_order" else y[0]
        kh = g.k_hm * (1 - g.stiffness_variation if (t / tp) % 1.0 < 0.5
                       else 1 + g.stiffness_variation)
        f = np.where(q > g.b, q - g.b, np.where(q < -g.b, q + g.b, 0.0))
        force = (g.mesh_force + g.m_c1 * g.e_a * Wm**2 * math.cos(Wm * t)
                 + g.torque_to_force * (0.0 if n.kind == "white" else T)
                 - g.c_h * v - kh * f)
        dW = math.sqrt(dt_bar) * z[k]
        q, v = q + dt_bar * v, v + dt_bar * force / g.m_c1
        if n.kind == "white":
            v = v + g.torque_to_force * math.sqrt(n.psd / 2) * dW / g.m_c1
        elif n.kind == "first_order":
            a = 2 * math.pi * n.bandwidth
            y = np.stack([y[0] - a * y[0] * dt_bar + sig * math.sqrt(2 * a) * dW, y[1]])
        else:
            w0, be = (2 * math.pi * n.centre) ** 2, 2 * math.pi * n.bandwidth
            y = np.stack([y[0] - w0 * y[1] * dt_bar,
                          y[1] + (y[0] - be * y[1]) * dt_bar + sig * math.sqrt(2 * be) * dW])
        out.append(q)
    return np.array(out)


def _dimensionless_em(cfg, n_paths, dt, n_steps, z):
    """Euler-Maruyama of eq. (8)/(11) with the model kernel and the derived filter."""
    p, flt, lam = cfg.gear().params(), cfg.noise_filter(), cfg.model.noise_intensity
    x1, x2 = np.zeros(n_paths), np.zeros(n_paths)
    y = np.zeros((2, n_paths))
    out = []
    for k in range(n_steps):
        t = k * dt
        fs = y[1] if flt.kind == "second_order" else y[0]
        a = gear_accel_array(t, x1, x2, 0.0 if flt.kind == "white" else fs, p)
        dW = math.sqrt(dt) * z[k]
        x1, x2 = x1 + dt * x2, x2 + dt * a
        if flt.kind == "white":
            x2 = x2 + lam * dW
        elif flt.kind == "first_order":
            y = np.stack([y[0] - flt.alpha * y[0] * dt + flt.gamma * dW, y[1]])
        else:
            y = np.stack([y[0] - flt.alpha * y[1] * dt,
                          y[1] + (y[0] - flt.beta * y[1]) * dt + flt.gamma * dW])
        out.append(x1)
    return np.array(out)


@pytest.mark.parametrize(
    ("excitation", "noise"),
    [("force", {"noise_kind": "first_order", "noise_torque_rms": 400.0, "noise_bandwidth": 800.0}),
     ("transmission_error", {"noise_kind": "second_order", "noise_torque_psd": 400.0,
                             "noise_torque_rms": None, "noise_bandwidth": 500.0,
                             "noise_centre": 2000.0}),
     ("force", {"noise_kind": "white", "noise_torque_psd": 20.0,
                "noise_torque_rms": None, "noise_bandwidth": None})],
)
def test_paths_in_si_equal_scaled_dimensionless_paths(excitation, noise):
    """Same Wiener increments (dW_bar = dW / sqrt(omega_n)): the SI path of (A4) with its own
    filter is b times the dimensionless path, step by step (Euler-Maruyama is exact under a
    linear change of units). Tests lambda, alpha, beta, gamma and the time scaling."""
    phys = physical_dict(stiffness_variation=0.2, e_a=4e-5, **noise)
    cfg = config_from_dict({"physical": phys, "model": {"excitation": excitation}})
    g = cfg.physical.build()
    n_paths, n_steps = 64, 1500
    dt = cfg.gear().t_p / (100 * math.sqrt(1.1))  # irrational: no step lands on a switch
    z = np.random.default_rng(7).standard_normal((n_steps, n_paths))
    x1 = _dimensionless_em(cfg, n_paths, dt, n_steps, z)
    q = _physical_em(g, n_paths, dt / g.omega_n, n_steps, z)
    assert np.ptp(x1) > 2.0  # the paths cross the backlash zone: a non-trivial check
    # relative rounding of ~1e-15 per step, amplified by a damped system over 1500 steps:
    # 1e-9 leaves a wide margin and still rejects any wrong factor (>= 1e-3)
    np.testing.assert_allclose(q / g.b, x1, rtol=0, atol=1e-9)


# -- round trips -----------------------------------------------------------------------------
pos = st.floats(1e-3, 1e3)


@settings(max_examples=60, deadline=None)
@given(I1=pos, I2=pos, d1=pos, d2=pos, k=pos, b=pos, T=st.floats(-1e3, 1e3), e=pos,
       rpm=pos, z=st.integers(1, 200), zeta=st.floats(0, 2), eps=st.floats(0, 0.9),
       kind=st.sampled_from(["white", "first_order", "second_order"]),
       level=st.sampled_from(["rms", "psd"]), bw=pos, fc=pos, lvl=pos,
       excitation=st.sampled_from(["force", "transmission_error"]),
       damping=st.sampled_from(["c_h", "damping_ratio"]))
def test_round_trip_physical_dimensionless_physical(I1, I2, d1, d2, k, b, T, e, rpm, z, zeta,
                                                     eps, kind, level, bw, fc, lvl, excitation,
                                                     damping):
    noise = {"white": lambda: TorqueNoise.white(lvl),
             "first_order": lambda: TorqueNoise.first_order(bw, **{level: lvl}),
             "second_order": lambda: TorqueNoise.second_order(fc, bw, **{level: lvl})}[kind]()
    m = equivalent_mass(I1, I2, d1, d2)
    damp = {"c_h": 2 * zeta * math.sqrt(k * m)} if damping == "c_h" else {"damping_ratio": zeta}
    g = GearPhysical(I_g1=I1, I_g2=I2, d_g1=d1, d_g2=d2, k_hm=k, b=b, T_g1m=T, e_a=e,
                     speed_rpm=rpm, z_g1=z, stiffness_variation=eps, noise=noise, **damp)
    d = g.dimensionless(excitation)
    back = GearPhysical.from_dimensionless(d, I_g1=I1, I_g2=I2, d_g1=d1, d_g2=d2, k_hm=k, b=b,
                                           z_g1=z, damping=damping, noise_level=level)
    # a dozen float operations each way: 1e-10 relative is rounding, not a formula error
    for name in ("T_g1m", "e_a", "speed_rpm", "c_h", "damping_ratio", "stiffness_variation"):
        want, got = getattr(g, name), getattr(back, name)
        assert (want is None) == (got is None)
        if want is not None:
            assert got == pytest.approx(want, rel=1e-10, abs=1e-300), name
    for name in ("rms", "psd", "bandwidth", "centre"):
        want, got = getattr(g.noise, name), getattr(back.noise, name)
        assert (want is None) == (got is None), name
        if want is not None:
            assert got == pytest.approx(want, rel=1e-10), name
    # and dimensionless -> physical -> dimensionless
    again = back.dimensionless(excitation)
    for name in ("zeta", "F_m", "F_ah", "Omega_h", "noise_intensity"):
        assert getattr(again, name) == pytest.approx(getattr(d, name), rel=1e-10, abs=1e-300)


def test_from_dimensionless_refuses_a_filter_without_unit_variance():
    d = Dimensionless(0.05, 0.1, 0.1, 0.65, "force", 0.05, noise=_filter(variance=2.0))
    with pytest.raises(ValueError, match="unit variance"):
        GearPhysical.from_dimensionless(d, I_g1=1, I_g2=1, d_g1=1, d_g2=1, k_hm=1, b=1, z_g1=1)


def _filter(variance):
    from gearpi.model.noise import NoiseFilter

    return NoiseFilter.first_order_equal_energy(1.0, variance=variance)


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"I_g1": -1.0}, "I_g1 = -1.0"), ({"b": math.inf}, "b = inf"), ({"z_g1": 0}, "z_g1 = 0"),
     ({"c_h": None}, "exactly one of c_h"), ({"damping_ratio": 0.1}, "exactly one of c_h"),
     ({"stiffness_variation": 1.0}, r"\[0, 1\)"), ({"e_a": -1e-6}, "e_a")],
)
def test_gear_physical_rejects_bad_values(kw, match):
    with pytest.raises(ValueError, match=match):
        hand_gear(**kw)


@pytest.mark.parametrize(
    ("make", "match"),
    [(lambda: TorqueNoise("pink", psd=1.0), "allowed"),
     (lambda: TorqueNoise.first_order(100.0), "exactly one of rms, psd"),
     (lambda: TorqueNoise.first_order(100.0, rms=1.0, psd=1.0), "exactly one of rms, psd"),
     (lambda: TorqueNoise("white", rms=1.0, psd=1.0), "rms does not apply"),
     (lambda: TorqueNoise("second_order", rms=1.0, bandwidth=1.0), "centre is required"),
     (lambda: TorqueNoise.first_order(-5.0, rms=1.0), "bandwidth = -5.0")],
)
def test_torque_noise_rejects_bad_values(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# -- the [physical] config section ----------------------------------------------------------
def test_physical_section_fills_model_and_noise():
    cfg = config_from_dict({"physical": physical_dict(stiffness_variation=0.25)})
    d = cfg.physical.build().dimensionless("force")
    m = cfg.model
    assert (m.zeta, m.F_m, m.F_ah, m.Omega_h, m.noise_intensity) == (
        d.zeta, d.F_m, d.F_ah, d.Omega_h, d.noise_intensity)
    assert (m.stiffness.kind, m.stiffness.low, m.stiffness.high) == ("square", 0.75, 1.25)
    assert (cfg.noise.kind, cfg.noise.alpha, cfg.noise.gamma) == (
        "first_order", d.noise.alpha, d.noise.gamma)
    assert cfg.noise_filter().variance == pytest.approx(1.0, rel=RTOL_ROUND)


def test_transmission_error_convention_gives_the_same_force():
    a = config_from_dict({"physical": physical_dict()})
    b = config_from_dict({"physical": physical_dict(),
                          "model": {"excitation": "transmission_error"}})
    assert b.model.F_ah == pytest.approx(0.1, rel=RTOL_ROUND)  # e_a / b
    assert a.gear().F_ah * a.gear().c == pytest.approx(b.gear().F_ah * b.gear().c, rel=1e-12)


def test_harmonic_stiffness_variation():
    cfg = config_from_dict({"physical": physical_dict(stiffness_variation=0.1),
                            "model": {"stiffness": {"kind": "harmonic"}}})
    assert (cfg.model.stiffness.mean, cfg.model.stiffness.eps) == (1.0, 0.1)


def test_stored_config_reloads_to_the_same_config():
    """to_toml carries [physical] and the filled [model]: reloading conflicts with nothing."""
    cfg = load_config(EXAMPLE)
    again = config_from_dict(tomllib.loads(cfg.to_toml()))
    assert again == cfg
    assert "[physical]" in cfg.to_toml()


def test_consistent_explicit_model_value_is_accepted():
    cfg = config_from_dict({"physical": physical_dict()})
    same = config_from_dict({"physical": physical_dict(), "model": {"F_m": cfg.model.F_m}})
    assert same == cfg


@pytest.mark.parametrize(
    ("data", "match"),
    [({"model": {"zeta": 0.2}}, r"model.zeta = 0.2 conflicts with physical.c_h"),
     ({"model": {"F_m": 0.3}}, r"model.F_m = 0.3 conflicts with physical.T_g1m"),
     ({"model": {"F_ah": 0.3}}, r"model.F_ah = 0.3 conflicts with physical.e_a"),
     ({"model": {"Omega_h": 0.65}}, r"model.Omega_h = 0.65 conflicts with physical.speed_rpm"),
     ({"model": {"noise_intensity": 0.05}},
      r"model.noise_intensity = 0.05 conflicts with physical.noise_torque_rms"),
     ({"noise": {"alpha": 2.0}}, r"noise.alpha = 2.0 conflicts with physical.noise_bandwidth"),
     ({"noise": {"kind": "white"}}, r"noise.kind = 'white' conflicts with physical.noise_kind"),
     ({"noise": {"preset": "F2"}}, r"noise.preset = 'F2' conflicts with physical.noise_kind"),
     ({"model": {"case": "C"}}, r"torque noise enters case A only"),
     ({"physical": {"I_g1": -1.0}}, r"physical.I_g1 = -1.0: .*0"),
     ({"physical": {"k_hm": "stiff"}}, r"physical.k_hm = 'stiff'"),
     ({"physical": {"z_g1": 2.5}}, r"physical.z_g1 = 2.5"),
     ({"physical": {"b": None}}, r"physical.b is required"),
     ({"physical": {"damping_ratio": 0.1}}, r"physical: give exactly one of c_h"),
     ({"physical": {"noise_centre": 10.0}}, r"noise_centre not allowed"),
     ({"physical": {"noise_torque_psd": 1.0}}, r"exactly one of noise_torque_rms"),
     ({"physical": {"noise_kind": "second_order"}}, r"needs noise_centre"),
     ({"physical": {"color": "red"}}, r"physical.color = 'red': unknown key"),
     ({"physical": {"stiffness_variation": 0.2}, "model": {"stiffness": {"high": 1.3}}},
      r"model.stiffness.high = 1.3 conflicts with physical.stiffness_variation"),
     ({"physical": {"stiffness_variation": 0.2}, "model": {"stiffness": {"kind": "table"}}},
      r"allowed kinds: 'square', 'harmonic'")],
)
def test_config_errors_are_one_line_and_name_the_keys(data, match):
    phys = physical_dict(**data.get("physical", {}))
    with pytest.raises(ConfigError, match=match) as err:
        config_from_dict({**data, "physical": phys})
    assert "\n" not in str(err.value)


def test_example_config_loads_and_lands_in_the_papers_regime():
    cfg = load_config(EXAMPLE)
    m = cfg.model
    # the file's comments claim these values (3 significant digits)
    assert (round(m.F_m, 3), round(m.Omega_h, 3), round(m.F_ah * cfg.gear().c, 3)) == (
        0.284, 0.646, 0.1)
    assert round(m.noise_intensity, 4) == 0.0227 and round(cfg.noise.alpha, 3) == 0.088
    text = describe(cfg.physical.build(), m.excitation)
    assert "omega_n" in text and f"{m.Omega_h:.6g}" in text


# -- results in physical units ---------------------------------------------------------------
def gaussian_result(mu=(0.3, -0.1), sd=(0.4, 0.3)):
    """A result Dataset whose x1, x2 PDFs are known Gaussians (independent, so the joint is
    their product), on the grid of the example config with x2 widened to +-2.5 (>= 8 std of
    the default Gaussian, so truncation stays below the 1e-6 the moment checks allow)."""
    cfg = load_config(EXAMPLE, ["grid.x2.min=-2.5", "grid.x2.max=2.5"])
    grid = resolve_grid(cfg)
    gauss = [np.exp(-0.5 * ((grid[a].nodes - m) / s) ** 2) / (s * math.sqrt(2 * math.pi))
             for a, m, s in zip(("x1", "x2"), mu, sd, strict=True)]
    x3 = grid["x3"].nodes
    p3 = np.exp(-0.5 * x3**2) / math.sqrt(2 * math.pi)
    marg = {"x1": gauss[0][None], "x2": gauss[1][None], "x3": p3[None]}
    joint = (gauss[0][:, None] * gauss[1][None, :])[None]
    return cfg, make_result(cfg, "test", grid, [cfg.gear().t_p], marg, joint, [1.0])


def test_physical_units_keep_mass_and_map_gaussian_moments():
    mu, sd = (0.3, -0.1), (0.4, 0.3)
    cfg, ds = gaussian_result(mu, sd)
    phys = to_physical(ds)
    s = cfg.physical.build().scales()
    f1, f2 = 1e6 * s.length, 1e3 * s.velocity  # um and mm/s per dimensionless unit
    for name in ("pdf_x1", "pdf_x2", "pdf_x3"):
        dim = name[-2:]
        before = np.trapezoid(ds[name].values[0], ds[dim].values)
        after = np.trapezoid(phys[name].values[0], phys[dim].values)
        assert after == pytest.approx(before, rel=1e-12)  # linear change of variable
    joint = np.trapezoid(np.trapezoid(phys["pdf_x1_x2"].values[0], phys["x2"].values, axis=1),
                         phys["x1"].values)
    assert joint == pytest.approx(
        np.trapezoid(np.trapezoid(ds["pdf_x1_x2"].values[0], ds["x2"].values, axis=1),
                     ds["x1"].values), rel=1e-12)
    for axis, m, sdev, f in (("x1", mu[0], sd[0], f1), ("x2", mu[1], sd[1], f2)):
        x, p = phys[axis].values, phys[f"pdf_{axis}"].values[0]
        mean = np.trapezoid(x * p, x)
        std = math.sqrt(np.trapezoid((x - mean) ** 2 * p, x))
        # trapezoid rule on a Gaussian sampled at >= 10 nodes per std: error ~1e-10 relative
        assert mean == pytest.approx(f * m, rel=1e-6)
        assert std == pytest.approx(f * sdev, rel=1e-6)
    assert phys["time"].values[0] == pytest.approx(1e3 * s.time * cfg.gear().t_p, rel=1e-12)
    # mesh period in ms is 60 / (z n) s
    assert phys["time"].values[0] == pytest.approx(1e3 * 60 / (25 * 8800), rel=1e-12)


def test_physical_units_attributes_and_labels():
    _, ds = gaussian_result()
    phys = to_physical(ds)
    assert [phys[n].attrs["units"] for n in ("time", "x1", "x2", "x3")] == [
        "ms", "um", "mm s-1", "N m"]
    assert phys["pdf_x1"].attrs["units"] == "um-1"
    assert phys["pdf_x1_x2"].attrs["units"] == "um-1 s mm-1"
    assert phys.attrs["units_system"] == "physical"
    assert phys.attrs["physical_omega_n_rad_s"] == pytest.approx(35680.2, rel=1e-5)
    assert axis_label(phys, "x1").endswith("[µm]")
    assert axis_label(phys, "x2").endswith("[mm/s]")
    assert axis_label(phys, "time") == "time [ms]"
    assert axis_label(ds, "x1") == "x1 = q"
    assert to_physical(phys) is phys  # idempotent


def test_physical_units_round_trip():
    _, ds = gaussian_result()
    back = to_dimensionless(to_physical(ds))
    xr.testing.assert_allclose(back, ds, rtol=1e-12)
    assert "units_system" not in back.attrs


def test_physical_units_need_a_physical_section(paper_cfg):
    cfg, ds = gaussian_result()
    ds.attrs["config"] = paper_cfg.to_toml()
    with pytest.raises(UnitsError, match=r"no \[physical\] section"):
        to_physical(ds)
    with pytest.raises(UnitsError, match="no readable config"):
        to_physical(ds.assign_attrs(config="[model\n"))


def test_frequency_in_hz():
    cfg = load_config(EXAMPLE)
    # the dimensionless mesh frequency Omega_h is z n / 60 Hz
    assert frequency_hz(cfg.model.Omega_h, cfg) == pytest.approx(25 * 8800 / 60, rel=1e-12)


def test_cli_physical_prints_the_derived_values():
    from typer.testing import CliRunner

    from gearpi.cli import app

    cfg = load_config(EXAMPLE)
    res = CliRunner().invoke(app, ["physical", str(EXAMPLE)])
    assert res.exit_code == 0, res.output
    assert f"Omega_h         = {cfg.model.Omega_h:.6g}" in res.output
    assert f"F_m             = {cfg.model.F_m:.6g}" in res.output
    res = CliRunner().invoke(app, ["physical", str(ROOT / "examples" / "paper.toml")])
    assert res.exit_code == 2 and "no [physical] section" in res.output


# -- a run in physical units against the dimensionless engine --------------------------------
def _si_ensemble(g: GearPhysical, n: int, t_save, dt_bar: float, seed: int):
    """Ensemble of (A4) in SI with the pinion's first-order torque noise (its SI filter), from
    the initial PDF of the example (eq. 20: std 0.5 b and 0.25 b omega_n) and the stationary
    filter; q_bar (m) at the times ``t_save`` (s). Each step: classic RK4 of (q, v) with the
    torque frozen, then the exact Ornstein-Uhlenbeck transition of the torque (Euler-Maruyama
    is far too biased here: -30 % in the mean of q at 2 t_p with 2000 steps a period)."""
    rng = np.random.default_rng(seed)
    a, sig = 2 * math.pi * g.noise.bandwidth, g.noise.sigma
    q = rng.normal(0.0, 0.5 * g.b, n)
    v = rng.normal(0.0, 0.25 * g.b * g.omega_n, n)
    T = rng.normal(0.0, sig, n)
    Wm, tp, eps = g.Omega_bar_h, 60.0 / (g.z_g1 * g.speed_rpm), g.stiffness_variation
    c_h = 2 * g.damping_ratio * math.sqrt(g.k_hm * g.m_c1)  # zeta = c_h / (2 m_c1 omega_n)
    decay = math.exp(-a * dt_bar)
    spread = sig * math.sqrt(1 - decay**2)

    def acc(t, q, v, kh):
        f = np.where(q > g.b, q - g.b, np.where(q < -g.b, q + g.b, 0.0))
        return (g.mesh_force + g.m_c1 * g.e_a * Wm**2 * math.cos(Wm * t)
                + g.torque_to_force * T - c_h * v - kh * f) / g.m_c1

    out, t, h = [], 0.0, dt_bar
    for ts in t_save:
        for _ in range(round((ts - t) / h)):
            # the stiffness of the step's midpoint: no step straddles a switch (t_p / 2k)
            kh = g.k_hm * (1 - eps if ((t + h / 2) / tp) % 1.0 < 0.5 else 1 + eps)
            k1q, k1v = v, acc(t, q, v, kh)
            k2q, k2v = v + h / 2 * k1v, acc(t + h / 2, q + h / 2 * k1q, v + h / 2 * k1v, kh)
            k3q, k3v = v + h / 2 * k2v, acc(t + h / 2, q + h / 2 * k2q, v + h / 2 * k2v, kh)
            k4q, k4v = v + h * k3v, acc(t + h, q + h * k3q, v + h * k3v, kh)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            T = decay * T + spread * rng.standard_normal(n)
            t += h
        out.append(q.copy())
    return out


def test_mcs_in_physical_units_matches_an_si_simulation():
    """The example's [physical] config run by the MCS engine and shown in physical units
    (to_physical) has the q-distribution of an independent simulation written in SI."""
    from gearpi.mcs import solve_mcs

    n = 20_000
    cfg = load_config(EXAMPLE, ["time.end=2", "time.save=[1.0, 2.0]", f"mcs.n_samples={n}",
                                'mcs.scheme="rkm"', "mcs.seed=3"])
    ds = to_physical(solve_mcs(cfg, progress=False))
    g = cfg.physical.build()
    tp = 60.0 / (g.z_g1 * g.speed_rpm)  # s
    np.testing.assert_allclose(ds["time"].values, [1e3 * tp, 2e3 * tp], rtol=1e-12)
    x = ds["x1"].values  # um
    h = x[1] - x[0]
    edges = np.concatenate([x - h / 2, [x[-1] + h / 2]])
    samples = _si_ensemble(g, n, [tp, 2 * tp], tp / 200, seed=11)
    for k, q in enumerate(samples):
        q_um = q * 1e6
        p = ds["pdf_x1"].values[k]
        mass = np.sum(p) * h  # rectangle rule, as the engine bins (a sample may leave)
        assert mass == pytest.approx(ds["mass"].values[k], rel=1e-12)
        assert mass > 0.999
        mean = np.sum(x * p) * h / mass
        std = math.sqrt(np.sum((x - mean) ** 2 * p) * h / mass - h**2 / 12)  # Sheppard
        # two independent ensembles of n: the difference of the means has standard error
        # sqrt(2 / n) std; 5 of them (the bias of both schemes: measured < 0.2 of them, by
        # halving the SI step from t_p / 200 to t_p / 800)
        se = math.sqrt(2.0 / n) * std
        assert abs(mean - q_um.mean()) < 5 * se, (k, mean, q_um.mean(), se)
        assert abs(std - q_um.std()) < 5 * se, (k, std, q_um.std(), se)
        # the engine's own moments (all samples), scaled per state by to_physical
        assert abs(ds["state_mean"].values[k, 0] - q_um.mean()) < 5 * se
        assert abs(math.sqrt(ds["state_cov"].values[k, 0, 0]) - q_um.std()) < 5 * se
        hist = np.histogram(q_um, edges)[0] / (n * h)
        # L1 of two independent histograms of n samples over ~60 bins is ~0.06 (sampling
        # noise alone); 0.15 allows for it, a wrong length scale gives L1 ~ 1
        assert np.sum(np.abs(hist - p)) * h < 0.15


def test_reliability_measures_keep_their_meaning():
    """add_reliability then to_physical: probabilities unchanged; levels, moments and Rice
    crossing rates equal what the physical PDFs give at the physical boundary q = b."""
    from gearpi import reliability as rel

    cfg, ds = gaussian_result(mu=(0.8, 0.1), sd=(0.5, 0.4))
    dim = rel.add_reliability(ds)
    phys = to_physical(dim)
    s = cfg.physical.build().scales()
    b_um = 1e6 * s.length
    np.testing.assert_array_equal(phys["p_contact_loss"].values, dim["p_contact_loss"].values)
    np.testing.assert_allclose(phys["level"].values, dim["level"].values * b_um, rtol=1e-12)
    pdf, x = phys["pdf_x1"].values, phys["x1"].values
    # P(q < b) on the physical PDF is P(x1 < 1): a linear change of variables is exact
    np.testing.assert_allclose(rel.cdf(pdf, x, [b_um])[:, 0], phys["p_contact_loss"].values,
                               rtol=1e-12)
    mean = rel.moments(pdf, x)[0]
    np.testing.assert_allclose(phys["x1_mean"].values, mean, rtol=1e-12)
    assert phys["x1_mean"].attrs["units"] == "um"
    # Rice: nu = int v p(b, v) dv on the physical joint PDF, in (mm/s)/um = 1e3 per second
    _, down = rel.crossing_rates(phys["pdf_x1_x2"].values, x, phys["x2"].values, [b_um])
    np.testing.assert_allclose(phys["contact_loss_rate"].values, 1e3 * down[:, 0], rtol=1e-12)
    assert phys["contact_loss_rate"].values[0] == pytest.approx(
        dim["contact_loss_rate"].values[0] * s.omega_n, rel=1e-12)
    assert phys["contact_loss_rate"].attrs["units"] == "s-1"
    np.testing.assert_array_equal(phys["contact_loss_per_period"].values,
                                  dim["contact_loss_per_period"].values)
    xr.testing.assert_allclose(to_dimensionless(phys), dim, rtol=1e-12)


def test_cli_run_units_physical(tmp_path):
    from typer.testing import CliRunner

    from gearpi.cli import app
    from gearpi.io import read_result

    out = tmp_path / "phys.nc"
    args = ["run", str(EXAMPLE), "-o", str(out), "--method", "mcs", "--units", "physical",
            "-q", "--set", "mcs.n_samples=2000", "--set", 'mcs.scheme="rkm"',
            "--set", "time.end=1"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    ds = read_result(out)
    assert ds.attrs["units_system"] == "physical" and ds["x1"].attrs["units"] == "um"
    assert ds["time"].values[-1] == pytest.approx(1e3 * 60 / (25 * 8800), rel=1e-12)  # ms
    h = float(ds["x1"][1] - ds["x1"][0])
    assert np.sum(ds["pdf_x1"].values[-1]) * h == pytest.approx(ds["mass"].values[-1], 1e-12)
    paper = ROOT / "examples" / "paper.toml"
    res = CliRunner().invoke(app, ["run", str(paper), "-o", str(out), "--units", "physical"])
    assert res.exit_code == 2 and "no [physical] section" in res.output
    res = CliRunner().invoke(app, ["run", str(EXAMPLE), "-o", str(out), "--units", "SI"])
    assert res.exit_code == 2 and "--units = 'SI': allowed: model, physical" in res.output
