"""The Monte Carlo engine (gearpi.mcs): kernels against the model, moments against exact
Gaussian results, the two schemes against each other, bookkeeping and reproducibility.

Statistical thresholds. A correct engine gives z-scores ``(estimate - exact) / se`` that are
standard normal. Each test states how many z-scores it checks; the threshold 4.5 keeps the
chance that a correct engine fails for a random seed below ~1 % for up to ~1500 of them
(two-sided tail 6.8e-6 each), while a bias of 4.5 standard errors or more is caught. The seeds
are fixed, so every test is deterministic.
"""

from __future__ import annotations

import math
import tracemalloc

import numba as nb
import numpy as np
import pytest

from conftest import PAPER_TOML, linear_cfg
from gearpi.analysis import sampling_l1
from gearpi.config import load_config
from gearpi.exact import chain_moments, gaussian_moments
from gearpi.grid import resolve_grid
from gearpi.mcs import chunk_states, make_plan, memory_estimate, solve_mcs
from gearpi.mcs import kernels as K
from gearpi.model.sde import gear_rk4_step
from gearpi.problem import Problem
from gearpi.schedule import fixed_schedule

Z_MAX = 4.5

NOISES = {
    "F2": (),
    "F_alpha2": ('noise.preset="F_alpha2"',),
    "white": ('noise.preset="none"', 'noise.kind="white"'),
    "B-F2": ('model.case="B"',),
    "B-white": ('model.case="B"', 'noise.preset="none"', 'noise.kind="white"'),
}


def cfg_of(*overrides):
    return load_config(PAPER_TOML, list(overrides))


def run(cfg, **kw):
    return solve_mcs(cfg, progress=False, **kw)


def _moment_z(ds, m, P):
    """z-scores of the ensemble mean and covariance against Gaussian moments ``m`` (n_t, d),
    ``P`` (n_t, d, d); for a Gaussian law ``Var(S_ab) = (P_aa P_bb + P_ab^2) / n``."""
    n = ds.attrs["n_samples"]
    z_mean = (ds["state_mean"].values - m) / np.sqrt(np.diagonal(P, axis1=1, axis2=2) / n)
    diag = np.diagonal(P, axis1=1, axis2=2)
    se_cov = np.sqrt((diag[:, :, None] * diag[:, None, :] + P**2) / n)
    z_cov = (ds["state_cov"].values - P) / se_cov
    iu = np.triu_indices(P.shape[1])
    return np.concatenate([z_mean.ravel(), z_cov[:, iu[0], iu[1]].ravel()])


# -- kernels against the model ------------------------------------------------------------------
@pytest.mark.parametrize("case", ["A", "B", "C", "D"])
@pytest.mark.parametrize("stiff", ["square", "harmonic", "table"])
def test_gear_step_is_the_model_rk4_step(case, stiff):
    """The specialised gear step (per-step constants L0, L1, k) reproduces
    gearpi.model.sde.gear_rk4_step, including steps that end on a stiffness switch.
    Tolerance 1e-12: L0 + L1 F vs L(t, F) differ by rounding only (a few ulps of O(1))."""
    extra = {"square": [], "harmonic": ['model.stiffness.kind="harmonic"'],
             "table": ['model.stiffness.kind="table"', "model.stiffness.phase=[0, 0.3, 0.6]",
                       "model.stiffness.values=[0.8, 1.3, 1.0]",
                       'model.stiffness.interpolation="linear"']}[stiff]
    cfg = cfg_of(f'model.case="{case}"', "time.end=1", *extra)
    gp = cfg.gear().params()
    times = fixed_schedule(cfg, dt=cfg.time_scale / 7)
    consts = K.step_constants(times, gp, cfg.noise_filter(), K.SCHEME_RKM,
                              np.zeros(times.size - 1))
    rng = np.random.default_rng(1)
    for c in consts:
        x1, x2, fs = rng.normal(0, 1.5), rng.normal(0, 1.0), rng.normal(0, 1.0)
        got = K.gear_step(c, x1, x2, fs, fs, fs, 0.0, gp, case in "AB")
        want = gear_rk4_step(c[K.C_T], c[K.C_DT], x1, x2, fs, gp)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_augmented_transition_closed_form():
    """Joint law of (F(h), I = int_0^h F) for the OU filter dF = -a F dt + g dW from F(0):
    E = (e^{-ah} F0, (1 - e^{-ah}) F0 / a), Var I = g^2/a^2 (h - 2(1-e^{-ah})/a +
    (1-e^{-2ah})/(2a)), Cov(F, I) = g^2 (1 - e^{-ah})^2 / (2 a^2)."""
    from gearpi.model import NoiseFilter

    a, g, h = 0.7, 1.3, 0.37
    Phi, Q = K.augmented_transition(NoiseFilter("first_order", a, 0.0, g), h)
    e = math.exp(-a * h)
    np.testing.assert_allclose(Phi, [[e, 0], [(1 - e) / a, 1]], rtol=1e-12)
    var_i = g**2 / a**2 * (h - 2 * (1 - e) / a + (1 - e * e) / (2 * a))
    want = [[g**2 * (1 - e * e) / (2 * a), g**2 * (1 - e) ** 2 / (2 * a**2)],
            [g**2 * (1 - e) ** 2 / (2 * a**2), var_i]]
    np.testing.assert_allclose(Q, want, rtol=1e-10)


def test_midpoint_transition_closed_form():
    """Joint law of (F(h), F(h/2)) for the OU filter dF = -a F dt + g dW from F(0): means
    (e^{-ah} F0, e^{-ah/2} F0), with q = g^2 (1 - e^{-ah}) / (2a) the variance over h/2:
    Var F(h) = e^{-ah} q + q, Cov = e^{-ah/2} q, Var F(h/2) = q."""
    from gearpi.model import NoiseFilter

    a, g, h = 0.7, 1.3, 0.37
    Phi, Q = K.midpoint_transition(NoiseFilter("first_order", a, 0.0, g), h)
    e2 = math.exp(-a * h / 2)
    q = g**2 * (1 - e2 * e2) / (2 * a)
    np.testing.assert_allclose(Phi, [[e2 * e2, 0], [e2, 0]], rtol=1e-12)
    np.testing.assert_allclose(Q, [[e2 * e2 * q + q, e2 * q], [e2 * q, q]], rtol=1e-10)


def _stage_covariance(cfg):
    """Covariance of the stage values ``(F_s(t), F_m, F_s(t+h))`` the reference kernel draws on
    its first step from a stationary filter state: ``_reference_forcing`` is affine in the
    state and the normals, its coefficients read off at basis vectors. Returns it and h."""
    plan, _, _ = make_plan(Problem.from_config(cfg))
    r = K._reference_row(plan.consts[0])

    def f(z, w):
        return np.array(K._reference_forcing(r, z[0], z[1], w[0], w[1], w[2], plan.lin)[:3])

    base = f(np.zeros(2), np.zeros(3))
    A = np.column_stack([f(e, np.zeros(3)) - base for e in np.eye(2)])
    B = np.column_stack([f(np.zeros(2), e) - base for e in np.eye(3)])
    flt = cfg.noise_filter()
    S = np.zeros((2, 2))
    S[:flt.n_states, :flt.n_states] = flt.stationary_covariance()
    return A @ S @ A.T + B @ B.T, float(plan.consts[0, K.C_DT])


@pytest.mark.parametrize("case", ["C", "D"])
@pytest.mark.parametrize("preset", ["F1", "F3", "F_alpha2"])
def test_reference_stages_sample_the_filter_path_in_cases_c_d(case, preset):
    """Cases C and D (F_s inside a cosine): the reference kernel's three stage values have
    exactly the joint law of the filter's output at t, t + h/2, t + h, ``Cov(F(s), F(u)) = o
    Phi(|u - s|) P o^T`` (P the stationary covariance), to rounding (1e-12; measured ~1e-16),
    so the expected load over a sub-step is Simpson's rule on the exact expected load. Cases A
    and B keep the integral's midpoint value instead, whose variance falls short of the true
    midpoint's (by 1/4 of the bridge's variance: measured 0.250, 0.253, 0.250 for F1, F3,
    F_alpha2 at t_p/100; checked here to differ by more than 1e-3 of it, so the comparison
    could fail)."""
    over = [f'noise.preset="{preset}"', "time.end=1", "time.save=[1]", 'mcs.scheme="reference"',
            "mcs.dt=0.01", "mcs.n_samples=10"]
    cov, h = _stage_covariance(load_config(PAPER_TOML, [f'model.case="{case}"', *over]))
    flt = load_config(PAPER_TOML, over).noise_filter()
    P, o = flt.stationary_covariance(), np.eye(flt.n_states)[flt.out]
    tau = np.array([0.0, 0.5 * h, h])
    want = np.array([[o @ flt.transition(abs(u - s))[0] @ P @ o for u in tau] for s in tau])
    np.testing.assert_allclose(cov, want, rtol=0, atol=1e-12)
    cov_a, _ = _stage_covariance(load_config(PAPER_TOML, ['model.case="A"', *over]))
    ends = want[np.ix_([0, 2], [0, 2])]
    bridge = want[1, 1] - want[1, [0, 2]] @ np.linalg.solve(ends, want[[0, 2], 1])
    assert want[1, 1] - cov_a[1, 1] > 1e-3 * bridge


def test_chunk_state_is_the_spawned_child():
    """chunk k's stream starts from the state SeedSequence(seed).spawn(n)[k] generates, built
    in O(1) for any range of chunks."""
    kids = np.random.SeedSequence(42).spawn(5)
    got = chunk_states(42, 2, 3)
    assert got.dtype == np.uint64 and got.shape == (3, 4)
    for j, k in enumerate((2, 3, 4)):
        np.testing.assert_array_equal(got[j], kids[k].generate_state(4, np.uint64))


@nb.njit
def _per_sample_reference(rng, n, consts, init, gp, nf, lin):
    """The reference scheme sample by sample through ``advance_reference`` (which reads the
    step row inside and evaluates every stage's loading), drawing the normals in the
    engine's order (block by block: the initial state, then each step's)."""
    n_pre, _ = K.normals_per_step(K.SCHEME_REFERENCE, nf)
    out = np.empty((n, 4))
    X1, X2 = np.empty(K.BLOCK), np.empty(K.BLOCK)
    Z0, Z1 = np.zeros(K.BLOCK), np.zeros(K.BLOCK)
    W = np.zeros((6, K.BLOCK))
    for start in range(0, n, K.BLOCK):
        m = min(K.BLOCK, n - start)
        K._draw_initial(rng, m, init, nf, X1, X2, Z0, Z1)
        for k in range(consts.shape[0]):
            K._draw_normals(rng, m, n_pre, 0, W)
            for i in range(m):
                X1[i], X2[i], Z0[i], Z1[i] = K.advance_reference(
                    consts[k], X1[i], X2[i], Z0[i], Z1[i], W[0, i], W[1, i], W[2, i], gp, lin)
        for i in range(m):
            out[start + i] = X1[i], X2[i], Z0[i], Z1[i]
    return out


@pytest.mark.parametrize("case,preset", [("A", "F2"), ("B", "F_alpha2"), ("C", "F2"),
                                         ("D", "F3")])
def test_reference_block_loop_is_the_per_sample_step_bit_for_bit(case, preset):
    """The engine's block loop of the reference scheme (cases A/B: the step row's numbers
    taken before the sample loop so that it vectorises; cases C/D: the loading at a step's
    start taken from the previous step's end) gives the end states of ``advance_reference``
    applied sample by sample, bit for bit, over two blocks (one partial) and 2 t_p."""
    cfg = cfg_of(f'model.case="{case}"', f'noise.preset="{preset}"', "time.end=2.0",
                 'mcs.scheme="reference"', "mcs.dt=0.01", "mcs.n_samples=300")
    plan, _, _ = make_plan(Problem.from_config(cfg))
    states = np.zeros((300, 4))
    from gearpi.mcs.engine import run_chunks

    run_chunks(plan, 0, 1, states=states, fresh=True)
    want = _per_sample_reference(chunk_states(plan.seed, 0, 1)[0], 300, plan.consts, plan.init,
                                 plan.gp, plan.nf, plan.lin)
    assert np.isfinite(want).all() and np.abs(want[:, 0]).max() > 1.0  # impacts happen
    np.testing.assert_array_equal(states, want)


# -- moments against the exact Gaussian results (linear model) ---------------------------------
def _kernel_moments(cfg):
    """Exact mean and covariance at the save times of the chain the MCS KERNEL realises, for
    the linear model: each step of ``advance_rkm`` (+ ``trailing_rkm``) or
    ``advance_reference`` is affine in the state and the normals, ``s' = G s + g + H w``, with
    G, g, H read off by evaluating the kernel at basis vectors; then m' = G m + g,
    P' = G P G^T + H H^T. Deterministic: no sampling noise."""
    from gearpi.exact import initial_moments

    plan, times, _ = make_plan(Problem.from_config(cfg))

    def f(c, s, w):
        if plan.scheme == K.SCHEME_RKM:
            x1, x2, z0, z1 = K.advance_rkm(c, *s, w[0], w[1], plan.gp, plan.lin)
            if c[K.C_POST] != 0.0:
                x2, z0, z1 = K.trailing_rkm(c, x2, z0, z1, w[3], w[4])
        else:
            x1, x2, z0, z1 = K.advance_reference(c, *s, w[0], w[1], w[2], plan.gp, plan.lin)
        return np.array([x1, x2, z0, z1])

    m0, P0 = initial_moments(cfg)
    d = m0.size
    m, P = np.zeros(4), np.zeros((4, 4))
    m[:d], P[:d, :d] = m0, P0
    out_m, out_P = [], []
    for k, c in enumerate(plan.consts):
        g = f(c, np.zeros(4), np.zeros(6))
        G = np.column_stack([f(c, e, np.zeros(6)) - g for e in np.eye(4)])
        H = np.column_stack([f(c, np.zeros(4), e) - g for e in np.eye(6)])
        m, P = G @ m + g, G @ P @ G.T + H @ H.T
        if plan.save_at[k + 1] >= 0:
            out_m.append(m[:d])
            out_P.append(P[:d, :d])
    return np.array(out_m), np.array(out_P), times


@pytest.mark.parametrize("name", list(NOISES))
def test_rkm_kernel_is_the_chain(name):
    """The rkm kernel's exact moments equal gearpi.exact.chain_moments (built independently
    from gear_rk4_step and NoiseFilter.transition) to rounding: 1e-13 (measured 1e-15)."""
    cfg = linear_cfg('mcs.scheme="rkm"', "time.end=2", "time.save=[1, 2]", *NOISES[name])
    km, kP, times = _kernel_moments(cfg)
    m, P = chain_moments(cfg, times)
    idx = [int(np.argmin(np.abs(times - s))) for s in cfg.save_times()]
    np.testing.assert_allclose(km, m[idx], rtol=0, atol=1e-13)
    np.testing.assert_allclose(kP, P[idx], rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", ["F2", "F_alpha2", "white", "B-white"])
def test_reference_scheme_convergence_order(name):
    """The reference kernel's exact moments vs the moment ODEs, sub-steps t_p/100 .. t_p/400:
    the log-log slope of the covariance error is 4 with a filter (F_s's integral over the
    sub-step is drawn exactly; measured 4.01) and 2 with white noise (the x1 part of the
    noise is approximated; measured 2.14). Already at t_p/100 the error is 3.8e-7 (filter)
    and 1.1e-6 (white), against the chain's 3e-5 at the same step (tests/test_exact.py)."""
    errs, dts = [], [0.01, 0.005, 0.0025]
    for dt in dts:
        cfg = linear_cfg('mcs.scheme="reference"', f"mcs.dt={dt}", "time.end=2",
                         "time.save=[1, 2]", *NOISES[name])
        _, kP, _ = _kernel_moments(cfg)
        errs.append(np.abs(kP - gaussian_moments(cfg, cfg.save_times())[1]).max())
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    want = 2.0 if "white" in name else 4.0
    assert want - 0.2 < slope < want + 0.4, (slope, errs)


@pytest.mark.parametrize("name", list(NOISES))
def test_rkm_moments_are_the_exact_moments_of_the_chain(name):
    """rkm realises THE chain: its mean and covariance at 1 and 2 t_p match
    gearpi.exact.chain_moments (the chain's exact moments) within statistical error.
    <= 28 z-scores per noise kind, 5 kinds: threshold Z_MAX (module docstring)."""
    cfg = linear_cfg("mcs.n_samples=100000", 'mcs.scheme="rkm"', "time.end=2",
                     "time.save=[1, 2]", *NOISES[name])
    ds = run(cfg)
    plan, times, _ = make_plan(Problem.from_config(cfg))
    m, P = chain_moments(cfg, times)
    idx = [int(np.argmin(np.abs(times - s))) for s in cfg.save_times()]
    z = _moment_z(ds, m[idx], P[idx])
    assert np.abs(z).max() < Z_MAX, z


@pytest.mark.parametrize("name", list(NOISES))
def test_reference_moments_are_the_exact_sde_moments(name):
    """The reference scheme (sub-steps t_p/500) against the moment ODEs of the SDE itself
    (gearpi.exact.gaussian_moments). Its bias, O(h^2) ~ 1e-5 relative, is far below the
    standard error of 5e4 samples (~6e-3 relative). Same z-score budget as above."""
    cfg = linear_cfg("mcs.n_samples=50000", 'mcs.scheme="reference"', "time.end=2", "pi.dt=0.02",
                     "time.save=[1, 2]", *NOISES[name])
    ds = run(cfg)
    m, P = gaussian_moments(cfg, cfg.save_times())
    z = _moment_z(ds, m, P)
    assert np.abs(z).max() < Z_MAX, z


@pytest.mark.parametrize("scheme", ["rkm", "reference"])
@pytest.mark.parametrize("preset", ["F1", "F_beta1"])
def test_filter_stays_stationary_under_backlash(scheme, preset):
    """With backlash on, the filter states still have their stationary law (the filter is
    independent of the gear): mean 0 and covariance P_stat at three save times.
    <= 3 x (2 + 3) = 15 z-scores per run, 4 runs."""
    cfg = cfg_of("mcs.n_samples=50000", f'mcs.scheme="{scheme}"', f'noise.preset="{preset}"',
                 "time.end=1.5", "time.save=[0, 0.5, 1.5]", "pi.dt=0.02")
    ds = run(cfg)
    nf = cfg.noise_filter().n_states
    P = np.broadcast_to(cfg.noise_filter().stationary_covariance(), (3, nf, nf))
    sub = ds.isel(state=slice(2, None), state2=slice(2, None))
    assert np.abs(_moment_z(sub, np.zeros((3, nf)), P)).max() < Z_MAX


def test_rkm_converges_to_reference_as_dt_shrinks():
    """Backlash on (paper case A): the chain's time-step bias in E[x1] at 3 t_p, in standard
    errors of the difference rkm - reference, falls quickly as dt halves (weak order 2: a
    factor ~4 per halving) and is lost in the sampling noise at dt = t_p/40. Measured with
    2e5 samples: 68 se at t_p/10, 4 se at t_p/20, 1.3 se at t_p/40."""
    base = ["mcs.n_samples=200000", "time.end=3"]
    # reference sub-steps t_p/200: its own bias is (1/5)^2 of rkm's at t_p/40, i.e. ~0.05 se
    ref = run(cfg_of(*base, 'mcs.scheme="reference"', "mcs.dt=0.005", "mcs.seed=11"))
    z = []
    for dt in (0.1, 0.05, 0.025):
        ds = run(cfg_of(*base, 'mcs.scheme="rkm"', f"mcs.dt={dt}"))
        diff = ds["state_mean"].values[-1, 0] - ref["state_mean"].values[-1, 0]
        se = math.hypot(ds["state_mean_stderr"].values[-1, 0],
                        ref["state_mean_stderr"].values[-1, 0])
        z.append(abs(diff) / se)
    assert z[0] > 20  # the coarse chain is measurably biased: the test can fail
    assert z[1] < z[0] / 3
    assert z[2] < Z_MAX


# -- histograms and bookkeeping --------------------------------------------------------------
def test_initial_histogram_matches_the_initial_gaussian():
    """At t = 0 the x1 histogram is the initial N(0, 0.5^2) binned on bins centred on the nodes:
    its L1 distance to the exact bin averages is within 1.5x the expected sampling L1
    (de Moivre, gearpi.analysis). A half-bin shift of the bins would give L1 ~ 0.1."""
    from scipy.stats import norm

    cfg = cfg_of("mcs.n_samples=50000", "time.end=0.1", "time.save=[0, 0.1]")
    ds = run(cfg)
    ax = resolve_grid(cfg)["x1"]
    truth = np.diff(norm.cdf(ax.edges, 0.0, 0.5)) / ax.h
    l1 = np.abs(ds.pdf_x1.values[0] - truth).sum() * ax.h
    expected = sampling_l1(ds.pdf_x1.values[0], 50000, ax.nodes, p_true=truth)
    assert l1 < 1.5 * expected  # the mean of L1 is `expected`, its spread ~10 % of it


def test_outside_samples_counted_and_histograms_integrate_to_mass():
    """A grid narrower than the initial PDF: the fraction outside the box at t = 0 equals the
    exact Gaussian probability (z-test, binomial se), the per-face counts add up, and every
    histogram integrates (rectangle rule on its bins) to mass = 1 - outside fraction."""
    from scipy.stats import norm

    n = 40000
    cfg = cfg_of(f"mcs.n_samples={n}", "time.end=0.5", "time.save=[0, 0.5]",
                 "grid.x1={min=-0.5, max=0.7, n=13}", "grid.x2={min=-0.3, max=0.3, n=7}")
    ds = run(cfg)
    g = resolve_grid(cfg)
    inside = [norm.cdf(g[a].edges[-1], 0, s) - norm.cdf(g[a].edges[0], 0, s)
              for a, s in (("x1", 0.5), ("x2", 0.25))]
    p_out = 1 - inside[0] * inside[1]  # x3 (+-5 std) holds ~all filter samples
    z = (ds.outside_fraction.values[0] - p_out) / math.sqrt(p_out * (1 - p_out) / n)
    assert abs(z) < Z_MAX
    below = ds.outside_below.sel(axis="x1").values[0]
    assert abs(below - norm.cdf(g["x1"].edges[0], 0, 0.5)) < Z_MAX * math.sqrt(0.5 * 0.5 / n)
    np.testing.assert_allclose(ds.mass.values, 1 - ds.outside_fraction.values, atol=1e-15)
    for name in ("x1", "x2", "x3"):
        np.testing.assert_allclose(ds[f"pdf_{name}"].sum(name).values * g[name].h,
                                   ds.mass.values, rtol=1e-12)
    np.testing.assert_allclose(ds.pdf_x1_x2.sum(("x1", "x2")).values * g["x1"].h * g["x2"].h,
                               ds.mass.values, rtol=1e-12)
    assert (ds.mass.values < 0.9).all()  # the test means something: much is outside


def test_result_follows_the_contract():
    cfg = cfg_of("mcs.n_samples=3000", "time.end=0.2", 'noise.preset="F_alpha1"')
    ds = run(cfg)
    for v in ("pdf_x1", "pdf_x2", "pdf_x3", "pdf_x4", "pdf_x1_x2", "mass", "state_mean",
              "state_cov", "outside_fraction"):
        assert v in ds
    assert ds.attrs["method"] == "mcs" and ds.attrs["n_samples"] == 3000
    assert ds.attrs["seed"] == 1 and ds.attrs["scheme"] == "reference"
    # PI's t_p/50 (case A, F_alpha1) / 10, at case A's bound t_p/500
    assert ds.attrs["dt"] == pytest.approx(0.002 * cfg.time_scale)
    for a in ds.pdf_x1.dims[1:]:
        np.testing.assert_allclose(ds[a].values, resolve_grid(cfg)[a].nodes)


# -- reproducibility, schedules, memory ---------------------------------------------------------
def _assert_identical(a, b):
    for v in a.data_vars:
        np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)


def test_same_seed_same_result_whatever_the_thread_count():
    cfg = cfg_of("mcs.n_samples=9000", "mcs.chunk_size=1000", "time.end=0.3",
                 'mcs.scheme="rkm"')
    before = nb.get_num_threads()
    try:
        nb.set_num_threads(1)
        one = run(cfg)
        nb.set_num_threads(before)
        many = run(cfg)
    finally:
        nb.set_num_threads(before)
    _assert_identical(one, many)
    other = run(cfg_of("mcs.n_samples=9000", "mcs.chunk_size=1000", "time.end=0.3",
                       'mcs.scheme="rkm"', "mcs.seed=2"))
    assert not np.array_equal(one.pdf_x1.values, other.pdf_x1.values)


def test_dask_workers_give_the_local_result():
    """2 loopback dask workers (processes, 1 thread each), started by solve_mcs or given as a
    scheduler address: bit-identical to the local run."""
    distributed = pytest.importorskip("dask.distributed")
    cfg = cfg_of("mcs.n_samples=5000", "mcs.chunk_size=1000", "time.end=0.1",
                 'mcs.scheme="rkm"')
    local = run(cfg)
    _assert_identical(local, run(cfg, workers=2))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  processes=True, dashboard_address="127.0.0.1:0") as cluster:
        _assert_identical(local, run(cfg, scheduler=cluster.scheduler_address))


def test_progress_bar_only_when_asked(capfd):
    cfg = cfg_of("mcs.n_samples=2000", "mcs.chunk_size=1000", "time.end=0.05")
    solve_mcs(cfg, progress=False)
    assert capfd.readouterr().err == ""
    solve_mcs(cfg, progress=True)
    assert "2/2" in capfd.readouterr().err


def test_replayed_step_times_give_the_default_schedule_result():
    cfg = cfg_of("mcs.n_samples=2000", "time.end=0.3", 'mcs.scheme="rkm"')
    _assert_identical(run(cfg), run(cfg, step_times=fixed_schedule(cfg)))
    with pytest.raises(ValueError, match="save time"):
        run(cfg, step_times=np.linspace(0, cfg.save_times()[-1] * 1.01, 7))
    with pytest.raises(ValueError, match="rkm"):
        run(cfg_of("time.end=0.3"), step_times=fixed_schedule(cfg))


def test_memory_does_not_grow_with_n_samples():
    """The memory model: the estimate is independent of n_samples, and the traced peak of a
    run with 8x the samples is the same (to 20 %, allocator noise)."""
    peaks = []
    for n in (8192, 65536):
        cfg = cfg_of(f"mcs.n_samples={n}", "mcs.chunk_size=2048", "time.end=0.1")
        plan, _, _ = make_plan(Problem.from_config(cfg))
        peaks.append(memory_estimate(plan, 2))
        run(cfg)  # compile / warm up outside the trace
        tracemalloc.start()
        run(cfg)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[0] == peaks[2]
    assert peaks[3] < 1.2 * peaks[1]
    # 1e8 samples of the paper's 3D case with 10 save times: well under 1 GiB
    cfg = cfg_of("mcs.n_samples=100000000", "time.save=[1,2,3,4,5,6,7,8,9,10]")
    assert memory_estimate(make_plan(Problem.from_config(cfg))[0], 2) < 2**30


def test_reference_sub_step_default_is_t_p_over_500_unless_pi_steps_faster():
    """The reference scheme's default sub-step (gearpi.problem.reference_step): t_p / 500 in
    every case, where the coupling measured it converged for every case and filter of the
    paper (gearpi.defaults.REFERENCE_MIN_STEPS), whatever PI's step of t_p / 100 or longer
    (PI's default t_p/50 and t_p/100: A-F2, D-F1, D-F3, case C's F2); a PI step shorter than
    t_p / 100 makes it the longest t_p / (500 2^j) within PI's step / 10, no finer than
    t_p / 4000 (A-F3 at t_p/200: t_p/2000; at t_p/1000: t_p/4000; case C's frozen-chain F3
    step, t_p/2000: t_p/4000); graded as PI's steps are in case C (F3 at 10 t_p: the longest
    t_p/500, the finest, at the end, t_p/4000 from PI's t_p/400); ``[mcs] dt`` overrides them
    (uniform). Checked: the nominal (longest) step and the finest."""
    from gearpi.defaults import REFERENCE_MAX_STEPS
    from gearpi.mcs.engine import step_times_for

    t_p = 2 * math.pi / 0.65
    fine_c = t_p / REFERENCE_MAX_STEPS
    for sets, want, finest in (
            ([], t_p / 500, None), (["pi.dt=0.05"], t_p / 500, None),
            (["model.case='B'", "pi.dt=0.05"], t_p / 500, None),
            (["model.case='D'"], t_p / 500, None),
            (["model.case='D'", "noise.preset='F3'"], t_p / 500, None),
            (["model.case='C'", "pi.dt=0.05"], t_p / 500, None),
            (["model.case='C'"], t_p / 500, None),
            (["noise.preset='F3'", "pi.dt=0.005"], t_p / 2000, None),
            (["noise.preset='F3'", "pi.dt=0.001"], fine_c, None),
            (["model.case='C'", "noise.preset='F3'"], t_p / 500, fine_c),
            (["model.case='C'", "noise.preset='F3'", "pi.chain='frozen'"], fine_c, None),
            (["model.case='C'", "noise.preset='F3'", "time.end=2"], t_p / 500, None),
            (["model.case='C'", "noise.preset='F3'", "mcs.dt=0.0001"], t_p / 10000, None)):
        problem = Problem.from_config(load_config(PAPER_TOML, sets))
        times, dt = step_times_for(problem)
        assert dt == pytest.approx(want) == problem.mcs.dt, sets
        assert np.diff(times).max() == pytest.approx(want, rel=1e-9), sets
        assert np.diff(times).min() == pytest.approx(finest or want, rel=1e-9), sets


@pytest.mark.parametrize("preset", ["F3", "F2"])
def test_case_c_reference_is_graded_as_pi_is(preset):
    """Case C with PI's graded steps (its default with a filter): over every interval of
    PI's schedule the reference's sub-step is t_p / 500 where PI's step is t_p / 100, else the
    longest t_p / (500 2^j) within PI's step there / 10, no finer than t_p / 4000 (halvings of
    one step: a graded reference is a coarsening of the uniform one at its finest step, which
    the coupling measures). F3 at 10 t_p: t_p/500 to 5.5 t_p, t_p/2000 to 7.5, t_p/4000 to the
    end, 16750 sub-steps where uniform t_p/4000 takes 40000; F2 (PI at t_p/100 throughout):
    t_p/500 throughout."""
    from gearpi.mcs.engine import step_times_for
    from gearpi.schedule import fixed_schedule

    problem = Problem.from_config(load_config(PAPER_TOML, ["model.case='C'",
                                                           f"noise.preset='{preset}'"]))
    assert problem.mcs.graded and problem.pi.graded
    t_p = problem.t_p
    pi_t = fixed_schedule(problem)
    ref_t, _ = step_times_for(problem)
    mid = 0.5 * (ref_t[:-1] + ref_t[1:])
    seg = np.searchsorted(pi_t, mid) - 1  # the PI step each sub-step lies in
    h_pi, h_ref = np.diff(pi_t)[seg], np.diff(ref_t)
    n = np.rint(t_p / h_ref).astype(int)
    assert set(n) <= {500, 1000, 2000, 4000}
    slow = np.isclose(h_pi, t_p / 100, rtol=1e-9)  # PI at its general default step
    assert np.all(n[slow] == 500)
    assert np.all(h_ref[~slow] <= h_pi[~slow] / 10 * (1 + 1e-9))
    assert np.all((h_ref[~slow] > h_pi[~slow] / 20 * (1 + 1e-9)) | (n[~slow] == 4000))
    assert ref_t.size - 1 == (16750 if preset == "F3" else 5000)
