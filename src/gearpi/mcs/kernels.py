"""Numba kernels of the Monte Carlo engine: per-step constants, one sample step, one chunk.

Two schemes share one gear step (:func:`gear_step`: classic RK4 of ``x1' = x2``,
``x2' = L(t, F) - 2 zeta x2 - k_h(t) f(x1)``, eq. 16, with the forcing ``F`` given at the
three RK4 stage times ``t, t + dt/2, t + dt``):

``"rkm"`` -- THE chain of :mod:`gearpi.model.sde` (what PI approximates), Strang splitting
    ``Z(dt/2) X(dt) Z(dt/2)`` on the given step times. ``Z(h)`` is the filter's exact Gaussian
    transition (white noise: ``x2 += N(0, int g^2)``); ``X(dt)`` the RK4 gear step with ``F_s``
    frozen. Adjacent half steps are merged into one exact transition ``Z(h1 + h2)`` (same law,
    half the random numbers); the trailing half step is applied only before a save time, so
    the law of the state at every save time is exactly the chain's.

``"reference"`` -- an independent fine scheme on sub-steps ``h`` (t_p / 500 by default,
    :func:`gearpi.problem.reference_step`). The
    RK4 stages see ``F_s`` varying inside the step: ``F(z_n)`` at ``t``, ``F(z_{n+1})`` at
    ``t + h`` and a drawn value ``F_m`` at the midpoint stages. Cases A and B (a loading affine
    in ``F_s``): per sub-step the filter state AND the integral of its output, ``I =
    int_t^{t+h} F_s ds``, are drawn from their exact joint Gaussian law (Van Loan on the
    augmented linear system, :func:`augmented_transition`), and ``F_m`` is the value for which
    Simpson's rule (= RK4 on a pure forcing) reproduces ``I`` exactly: the impulse of the
    noise is exact. Cases C and D (``F_s`` inside a cosine): ``F_m`` is ``F_s(t + h/2)`` itself,
    drawn with ``z_{n+1}`` from their exact joint law (:func:`midpoint_transition`), so the
    stages sample the true path and the expected load over a step is Simpson's rule on the
    exact expected load, where the integral's ``F_m`` has 3/4 of the bridge's variance at the
    midpoint, a load bias of order ``h (lambda t)^2`` (measured by coupling: BENCHMARKS.md, "Case
    C's reference: the filter at the stage times"). White noise (cases A/B only): the forcing
    ``g dW`` enters the midpoint stages only, ``F_m = 3 dW / (2 h)``, so ``x2`` receives ``dW``
    exactly. What is
    independent of PI's discretisation: the step (h, not PI's dt), and the coupling of noise
    and gear (F_s moves within the step and its impulse is exact, where the chain freezes F_s
    and splits the step). What is shared: the RK4 formula for the gear (its error is O(h^4)
    and so negligible at h = t_p/500) and the model functions of :mod:`gearpi.model.gear`.
    Measured on the linear model (exact moments of the kernel, tests/test_mcs.py): the
    covariance error falls at order 4 with a filter and order 2 with white noise, and is
    3.8e-7 / 1.1e-6 at h = t_p/100, where the chain has 3e-5.

Time-only terms of cases A and B (``cos(Omega_h t)``, ``k_h(t)``) are per-step constants,
derived from :func:`~gearpi.model.gear.loading` and
:func:`~gearpi.model.gear.mesh_stiffness_piece`: ``L(t, F) = L0(t) + L1(t) F`` with
``L0 = L(t, 0)``, ``L1 = L(t, 1) - L(t, 0)`` (exact for the affine loadings of A and B).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..model.gear import CASES, loading, mesh_stiffness_piece, white_noise_variance
from ..model.noise import van_loan
from ..model.sde import rk4_gear_stages
from . import rng as R
from .fp_kernels import fp_start, fp_update

#: bumped with every change to :mod:`.rng`, whose generator these kernels inline (numba's
#: on-disk cache keys a kernel on its own file only)
RNG_REVISION = 2

SCHEME_RKM, SCHEME_REFERENCE = 0, 1
SCHEMES = ("rkm", "reference")

# -- columns of the per-step constant table (n_steps, N_CONST) --------------------------------
C_T, C_DT = 0, 1
C_L0 = 2  # L(t_stage, 0) at the 3 stage times t, t + dt/2, t + dt (cases A, B)
C_L1 = 5  # L(t_stage, 1) - L(t_stage, 0)
C_K = 8  # k_h at the 3 stage times, on the piece of the step's midpoint
C_POST = 11  # 1.0: apply the trailing half step (a save time ends this step)
C_OUT = 12  # 2 weights: F_s = w0 z0 + w1 z1 (0, 0 for white noise)
C_G_PRE, C_G_POST = 14, 15  # white noise: std of the increment added to x2 (else 0)
# 3 x 3 row-major blocks. rkm: filter transition (z0, z1) before / after the gear step;
# reference: the augmented transition of (z0, z1, I) (first order: z1 unused)
C_PRE_PHI, C_PRE_S, C_POST_PHI, C_POST_S = 16, 25, 34, 43
# the chain's options (issue 17; rkm only). C_FAC: a chain's per-stage factors (c, a) of
# :func:`gearpi.model.sde.chain_factors` at the stages t, t + dt/2, t + dt (6 columns);
# C_SUB: the number m of RK4 sub-steps of X(dt); C_CHAIN: 1.0 where the factors apply
C_FAC, C_SUB, C_CHAIN = 52, 58, 59
N_CONST = 60
#: with m > 1 sub-steps, sub-step j's constants follow the table's N_CONST columns in a block
#: of SUB_BLOCK at N_CONST + SUB_BLOCK j: L0 (3), L1 (3), K (3) and the factors c (3), a (3)
#: at its stage times t + j h + (0, h/2, h), h = dt / m
SUB_BLOCK = 15
#: samples advanced together (state kept in L1 cache, independent iterations for the CPU)
BLOCK = 256


def _sqrt_psd(Q: np.ndarray) -> np.ndarray:
    """A factor S with ``S S^T = Q`` for a symmetric positive semi-definite Q (eigh: robust
    where Cholesky fails, e.g. the near-singular ``Q`` of a second-order filter at small dt)."""
    w, V = np.linalg.eigh(0.5 * (Q + Q.T))
    return V * np.sqrt(np.clip(w, 0.0, None))


def augmented_transition(flt, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact transition over ``h`` of ``y = (z, I)``, ``I' = F_s = z[out]``, ``dz = A z dt + b
    dW``: ``y(t+h) | y(t) ~ N(Phi y, Q)`` with shapes (nf+1, nf+1), by Van Loan's block
    exponential (same construction as :meth:`NoiseFilter.transition`).

    Parameters
    ----------
    flt : NoiseFilter
        The noise filter, with ``nf >= 1`` states.
    h : float
        The step (model time).

    Returns
    -------
    Phi : numpy.ndarray
        Shape (nf + 1, nf + 1), the transition matrix of ``(z, I)``.
    Q : numpy.ndarray
        Shape (nf + 1, nf + 1), its covariance.
    """
    nf = flt.n_states
    n = nf + 1
    A = np.zeros((n, n))
    A[:nf, :nf] = flt.drift_matrix
    A[nf, flt.out] = 1.0
    b = np.zeros(n)
    b[:nf] = flt.diffusion_vector
    return van_loan(A, b, h)


def midpoint_transition(flt, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact joint law over ``h`` of ``y = (z(t+h), F_s(t+h/2))`` given ``z(t)``, the filter
    sampled at the RK4 stage times (the reference scheme in cases C and D, whose loading is
    not affine in ``F_s``). With ``(Phi_2, Q_2)`` the filter's transition over ``h/2``
    (:meth:`NoiseFilter.transition`) and ``o`` the output row (``F_s = o z``): mean ``(Phi_2^2
    z, o Phi_2 z)``, ``Cov z(t+h) = Phi_2 Q_2 Phi_2^T + Q_2``, ``Cov(z(t+h), F_s(t+h/2)) =
    Phi_2 Q_2 o^T``, ``Var F_s(t+h/2) = o Q_2 o^T``. Laid out as
    :func:`augmented_transition`'s ``(z, I)`` (the last row and column: the midpoint value; its
    column of ``Phi`` is zero, nothing depends on it).

    Parameters
    ----------
    flt : NoiseFilter
        The noise filter, with ``nf >= 1`` states.
    h : float
        The step (model time).

    Returns
    -------
    Phi : numpy.ndarray
        Shape (nf + 1, nf + 1), the mean of ``(z(t+h), F_s(t+h/2))`` is ``Phi (z(t), 0)``.
    Q : numpy.ndarray
        Shape (nf + 1, nf + 1), its covariance.
    """
    nf = flt.n_states
    P2, Q2 = flt.transition(0.5 * h)
    o = np.zeros(nf)
    o[flt.out] = 1.0
    Phi = np.zeros((nf + 1, nf + 1))
    Phi[:nf, :nf] = P2 @ P2
    Phi[nf, :nf] = o @ P2
    Q = np.zeros((nf + 1, nf + 1))
    Q[:nf, :nf] = P2 @ Q2 @ P2.T + Q2
    Q[:nf, nf] = Q[nf, :nf] = P2 @ Q2 @ o
    Q[nf, nf] = o @ Q2 @ o
    return Phi, Q


@nb.njit(cache=True)
def _stage_constants(times, gp, out):
    """Fill the L0, L1 and K columns of ``out`` for steps ``times[i] -> times[i+1]``."""
    for i in range(times.size - 1):
        t, t1 = times[i], times[i + 1]
        tm = 0.5 * (t + t1)
        stages = (t, tm, t1)
        for s in range(3):
            ts = stages[s]
            l0 = loading(ts, 0.0, gp)
            out[i, C_L0 + s] = l0
            out[i, C_L1 + s] = loading(ts, 1.0, gp) - l0
            out[i, C_K + s] = mesh_stiffness_piece(ts, tm, gp)


@nb.njit(cache=True)
def _substage_constants(times, m, gp, out):
    """The sub-step blocks (L0, L1, K) of ``out`` for ``m`` sub-steps of every step: stiffness
    on the piece of the step's midpoint (a step never straddles a switch, so its sub-steps
    do not either)."""
    for i in range(times.size - 1):
        t, t1 = times[i], times[i + 1]
        tm = 0.5 * (t + t1)
        h = (t1 - t) / m
        for j in range(m):
            b = N_CONST + SUB_BLOCK * j
            ts0 = t + j * h
            stages = (ts0, ts0 + 0.5 * h, ts0 + h)
            for s in range(3):
                ts = stages[s]
                l0 = loading(ts, 0.0, gp)
                out[i, b + s] = l0
                out[i, b + 3 + s] = loading(ts, 1.0, gp) - l0
                out[i, b + 6 + s] = mesh_stiffness_piece(ts, tm, gp)


def _chain_columns(c, times, m, gp, flt, chain) -> None:
    """Fill the chain factor columns (C_FAC, or each sub-step block's) and set C_CHAIN."""
    from ..model.sde import chain_factors, substep_stage_times

    c[:, C_CHAIN] = 1.0
    for i in range(times.size - 1):
        t, dt = times[i], times[i + 1] - times[i]
        st = substep_stage_times(t, dt, m)[:, [0, 1, 3]]  # (m, 3): t, t + h/2, t + h
        cf, af = chain_factors(chain, flt, gp.lam, t + 0.5 * dt, dt, st, CASES[gp.case])
        if m == 1:
            c[i, C_FAC : C_FAC + 3], c[i, C_FAC + 3 : C_FAC + 6] = cf[0], af[0]
        else:
            for j in range(m):
                b = N_CONST + SUB_BLOCK * j + 9
                c[i, b : b + 3], c[i, b + 3 : b + 6] = cf[j], af[j]


def _linear_chain_loads(c, m: int, F_m: float) -> None:
    """Cases A and B, whose kernels read the loading as ``L0 + L1 F_s``: fold the chain's
    stage factors into those columns, ``F_m + a (L(s, c F_s) - F_m) = F_m + a (L0 - F_m) +
    a c L1 F_s`` (:func:`gearpi.model.sde.chain_factors`), in place."""
    for j in range(m):
        b = C_L0 if m == 1 else N_CONST + SUB_BLOCK * j
        f = C_FAC if m == 1 else b + 9
        cf, af = c[:, f : f + 3], c[:, f + 3 : f + 6]
        c[:, b : b + 3] = F_m + af * (c[:, b : b + 3] - F_m)
        c[:, b + 3 : b + 6] *= af * cf


def _put(row: np.ndarray, col: int, mat: np.ndarray, idx, noise: bool = False) -> None:
    """Store ``mat`` as a 3 x 3 block: rows (and, for a transition, columns) at state slots
    ``idx``; the columns of a noise factor stay 0, 1, .. (the normals a sample draws)."""
    block = np.zeros((3, 3))
    block[np.ix_(idx, range(len(idx)) if noise else idx)] = mat
    row[col : col + 9] = block.ravel()


def step_constants(times, gp, flt, scheme: int, post: np.ndarray,
                   cache: dict | None = None, substeps: int = 1,
                   chain: str = "frozen") -> np.ndarray:
    """Per-step constants (n_steps, N_CONST) for steps between ``times`` (model time).

    ``post[i]``: step ``i`` ends at a save time (rkm: apply the trailing half step there; the
    next step then starts with a plain half step instead of a merged one). ``cache``: the
    factored filter transitions by step length, kept by a caller that builds the constants
    piece by piece (:mod:`gearpi.mcs.stationary`, one mesh period at a time).
    ``substeps`` (m) and ``chain`` (rkm only; :func:`gearpi.model.sde.chain_factors`): the
    chain's ``X(dt)`` as m RK4 steps of ``dt / m`` (the table then has ``N_CONST + SUB_BLOCK
    m`` columns) and a chain's stage factors. ``m = 1``, ``"frozen"``: the chain of
    :mod:`gearpi.model.sde`, the same table and kernels as before these options.

    Parameters
    ----------
    times : array_like
        Shape (n_steps + 1,), the step times (model time).
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).
    flt : NoiseFilter
        The noise filter.
    scheme : int
        :data:`SCHEME_RKM` or :data:`SCHEME_REFERENCE`.
    post : numpy.ndarray
        Shape (n_steps,), bool, the steps that end at a save time.
    cache : dict, optional
        Step length -> (transition, its covariance's factor); filled.
    substeps : int, optional
        RK4 sub-steps ``m`` of ``X(dt)`` (rkm only).
    chain : str, optional
        The chain (:data:`gearpi.model.sde.CHAINS`; rkm only; "bridge" in case C, "matched"
        in cases A-C).

    Returns
    -------
    numpy.ndarray
        Shape (n_steps, N_CONST), or (n_steps, N_CONST + SUB_BLOCK m) with ``m > 1``.

    Raises
    ------
    ValueError
        ``substeps`` or ``chain`` with the reference scheme, or a chain the case does not
        have (:func:`gearpi.model.sde.chain_factors`).
    """
    times = np.asarray(times, dtype=float)
    n = times.size - 1
    nf = flt.n_states
    m = int(substeps)
    if scheme == SCHEME_REFERENCE and (m != 1 or chain != "frozen"):
        raise ValueError("substeps / chain: options of the chain (scheme 'rkm'), not of the "
                         "reference scheme")
    c = np.zeros((n, N_CONST + (SUB_BLOCK * m if m > 1 else 0)))
    c[:, C_SUB] = m
    if m > 1:
        _substage_constants(times, m, gp, c)
    if chain != "frozen":
        _chain_columns(c, times, m, gp, flt, chain)  # refuses a chain the case lacks
    c[:, C_T] = times[:-1]
    c[:, C_DT] = np.diff(times)
    c[:, C_POST] = post
    if nf:
        c[:, C_OUT + flt.out] = 1.0
    _stage_constants(times, gp, c)
    if chain != "frozen" and gp.case in (0, 1):
        _linear_chain_loads(c, m, gp.F_m)
        if m == 1:  # the factors are in the load columns: the one-step kernel reads them
            c[:, C_CHAIN] = 0.0
    idx = list(range(nf)) + ([2] if scheme == SCHEME_REFERENCE else [])
    cache = {} if cache is None else cache

    def trans(h):  # the filter's exact transition, factored; few distinct h in a schedule
        if h not in cache:
            if scheme == SCHEME_REFERENCE and gp.case in (2, 3):  # loading not affine in F_s
                Phi, Q = midpoint_transition(flt, h)
            elif scheme == SCHEME_REFERENCE:
                Phi, Q = augmented_transition(flt, h)
            else:
                Phi, Q = flt.transition(h)
            cache[h] = (Phi, _sqrt_psd(Q))
        return cache[h]

    carry = 0.0  # deferred trailing half step of the previous step (rkm)
    for i in range(n):
        t, dt = times[i], times[i + 1] - times[i]
        if scheme == SCHEME_REFERENCE:
            h_pre, t_pre = dt, t
        else:
            h_pre, t_pre = carry + 0.5 * dt, t - carry
        if nf:
            Phi, S = trans(h_pre)
            _put(c[i], C_PRE_PHI, Phi, idx)
            _put(c[i], C_PRE_S, S, idx, noise=True)
        else:
            c[i, C_G_PRE] = math.sqrt(white_noise_variance(t_pre, h_pre, gp))
        if scheme == SCHEME_RKM and post[i]:
            if nf:
                Phi, S = trans(0.5 * dt)
                _put(c[i], C_POST_PHI, Phi, idx)
                _put(c[i], C_POST_S, S, idx, noise=True)
            else:
                c[i, C_G_POST] = math.sqrt(white_noise_variance(t + 0.5 * dt, 0.5 * dt, gp))
        carry = 0.0 if post[i] else 0.5 * dt
    return c


def kernel_params(gp):
    """``gp`` without its stiffness table: the kernels take ``k_h`` from the step constants,
    and a params tuple without array members is passed around the inner loop for free
    (measured: case C's gear step 124 -> 74 ns).

    Parameters
    ----------
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).

    Returns
    -------
    GearParams
        ``gp`` with ``knots`` and ``values`` set to 0.0.
    """
    return gp._replace(knots=0.0, values=0.0)


# -- one sample -------------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def gear_step(c, x1, x2, fa, fm, fd, wm, gp, lin):
    """RK4 gear step over the step of constant row ``c`` with forcing ``F_s`` = ``fa, fm, fd``
    at the stage times ``t, t + dt/2, t + dt`` and an extra acceleration ``wm`` at the midpoint
    stages (white-noise reference). ``lin``: cases A/B, loadings from the row's L0, L1;
    otherwise :func:`~gearpi.model.gear.loading` per stage. The step itself is the model's
    :func:`~gearpi.model.sde.rk4_gear_stages`. Returns ``(x1, x2)``.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    x1, x2 : float
        The sample's displacement (over half the backlash) and velocity.
    fa, fm, fd : float
        ``F_s`` at ``t``, ``t + dt/2`` and ``t + dt``.
    wm : float
        The extra acceleration at the midpoint stages.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    """
    g = _gear_row(c)
    x1, x2, _ = _gear_step_row(g, x1, x2, _start_loading(g, fa, gp, lin), fm, fd, wm, gp, lin)
    return x1, x2


@nb.njit(cache=True, inline="always")
def _gear_row(c):
    """The numbers of row ``c`` a gear step reads, as a tuple of floats: ``(dt, t, L0 (3),
    L1 (3), K (3))``. A sample loop takes them once, before the loop: a load from the row
    inside it, which may alias the sample arrays for the compiler, keeps the loop from
    vectorising (measured: the reference sub-step of case A 43 -> 10 ns a sample; BENCHMARKS.md,
    "The reference MCS's speed")."""
    return (c[C_DT], c[C_T], (c[C_L0], c[C_L0 + 1], c[C_L0 + 2]),
            (c[C_L1], c[C_L1 + 1], c[C_L1 + 2]), (c[C_K], c[C_K + 1], c[C_K + 2]))


@nb.njit(cache=True, inline="always")
def _start_loading(g, fa, gp, lin):
    """The loading at the start of a gear step on the numbers ``g`` of :func:`_gear_row`,
    with ``F_s = fa`` there (:func:`_gear_step_row` takes it as an argument: where a step
    starts where the last one ended, that one's end loading is the same number)."""
    dt, t, l0, l1, k = g
    return l0[0] + l1[0] * fa if lin else loading(t, fa, gp)


@nb.njit(cache=True, inline="always")
def _gear_step_row(g, x1, x2, la, fm, fd, wm, gp, lin):
    """:func:`gear_step` on the numbers ``g`` of :func:`_gear_row`, from the loading ``la``
    at the step's start (:func:`_start_loading`); returns ``(x1, x2, ld)``, ``ld`` the loading
    at its end."""
    dt, t, l0, l1, k = g
    if lin:
        lm = l0[1] + l1[1] * fm + wm
        ld = l0[2] + l1[2] * fd
    else:
        lm = loading(t + 0.5 * dt, fm, gp) + wm
        ld = loading(t + dt, fd, gp)
    x1, x2 = rk4_gear_stages(dt, x1, x2, la, lm, ld, k[0], k[1], k[2], gp.zeta, gp.backlash)
    return x1, x2, ld


@nb.njit(cache=True, inline="always")
def advance_rkm(c, x1, x2, z0, z1, w0, w1, gp, lin):
    """One rkm step (the chain of :mod:`gearpi.model.sde`) of one sample: the (merged) half
    step ``Z`` with standard normals ``w0, w1``, then the RK4 gear step with ``F_s`` frozen.
    The trailing half step before a save time is :func:`trailing_rkm`. Branch-free in the
    noise kind: unused filter entries of ``c`` are zero. Returns ``(x1, x2, z0, z1)``.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    x1, x2 : float
        The sample's displacement (over half the backlash) and velocity.
    z0, z1 : float
        Its filter states (0 where unused).
    w0, w1 : float
        Standard normals.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    z0 : float
        The first filter state after the step.
    z1 : float
        The second filter state after the step.
    """
    p, s = C_PRE_PHI, C_PRE_S
    y0 = c[p] * z0 + c[p + 1] * z1 + c[s] * w0 + c[s + 1] * w1
    y1 = c[p + 3] * z0 + c[p + 4] * z1 + c[s + 3] * w0 + c[s + 4] * w1
    x2 = x2 + c[C_G_PRE] * w0
    fs = c[C_OUT] * y0 + c[C_OUT + 1] * y1
    x1, x2 = gear_step(c, x1, x2, fs, fs, fs, 0.0, gp, lin)
    return x1, x2, y0, y1


@nb.njit(cache=True, inline="always")
def _chain_load(s, fs, c, f, k, gp, ch):
    """Loading at stage time ``s`` for the sample value ``fs``: the model's, or with the chain
    factors ``c[f + k]`` (on F_s) and ``c[f + 3 + k]`` (on the harmonic load) of case C."""
    if not ch:
        return loading(s, fs, gp)
    return gp.F_m + c[f + 3 + k] * (loading(s, c[f + k] * fs, gp) - gp.F_m)


@nb.njit(cache=True, inline="always")
def gear_step_chain(c, x1, x2, fs, gp, lin):
    """The chain's gear step ``X(dt)`` with the options of issue 17: ``m = c[C_SUB]`` RK4
    steps of ``dt / m`` with ``F_s = fs`` (and, where ``c[C_CHAIN]``, the chain's stage factors
    of :func:`gearpi.model.sde.chain_factors`). With ``m = 1`` and no factors it is
    :func:`gear_step` with ``F_s`` frozen, operation for operation.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    x1, x2 : float
        The sample's displacement (over half the backlash) and velocity.
    fs : float
        The sample's ``F_s``, frozen over the step.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns (the chain's factors folded in
        by :func:`step_constants`).

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    """
    m = np.int64(c[C_SUB])
    dt = c[C_DT]
    h = dt / m
    t = c[C_T]
    ch = c[C_CHAIN] != 0.0
    for j in range(m):
        b = C_L0 if m == 1 else N_CONST + SUB_BLOCK * j
        f = C_FAC if m == 1 else b + 9
        kb = C_K if m == 1 else b + 6
        if lin:
            la = c[b] + c[b + 3] * fs
            lm = c[b + 1] + c[b + 4] * fs
            ld = c[b + 2] + c[b + 5] * fs
        else:
            ts = t + j * h
            la = _chain_load(ts, fs, c, f, 0, gp, ch)
            lm = _chain_load(ts + 0.5 * h, fs, c, f, 1, gp, ch)
            ld = _chain_load(ts + h, fs, c, f, 2, gp, ch)
        x1, x2 = rk4_gear_stages(h, x1, x2, la, lm, ld, c[kb], c[kb + 1], c[kb + 2],
                                 gp.zeta, gp.backlash)
    return x1, x2


@nb.njit(cache=True, inline="always")
def advance_rkm_chain(c, x1, x2, z0, z1, w0, w1, gp, lin):
    """:func:`advance_rkm` with the gear step :func:`gear_step_chain`.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    x1, x2 : float
        The sample's displacement (over half the backlash) and velocity.
    z0, z1 : float
        Its filter states (0 where unused).
    w0, w1 : float
        Standard normals.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    z0 : float
        The first filter state after the step.
    z1 : float
        The second filter state after the step.
    """
    p, s = C_PRE_PHI, C_PRE_S
    y0 = c[p] * z0 + c[p + 1] * z1 + c[s] * w0 + c[s + 1] * w1
    y1 = c[p + 3] * z0 + c[p + 4] * z1 + c[s + 3] * w0 + c[s + 4] * w1
    x2 = x2 + c[C_G_PRE] * w0
    fs = c[C_OUT] * y0 + c[C_OUT + 1] * y1
    x1, x2 = gear_step_chain(c, x1, x2, fs, gp, lin)
    return x1, x2, y0, y1


@nb.njit(cache=True, inline="always")
def trailing_rkm(c, x2, z0, z1, w0, w1):
    """The trailing half step ``Z(dt/2)`` of an rkm step that ends at a save time.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    x2 : float
        The sample's velocity (white noise enters it).
    z0, z1 : float
        Its filter states.
    w0, w1 : float
        Standard normals.

    Returns
    -------
    x2 : float
        The velocity after the half step.
    z0 : float
        The first filter state after it.
    z1 : float
        The second filter state after it.
    """
    p, s = C_POST_PHI, C_POST_S
    y0 = c[p] * z0 + c[p + 1] * z1 + c[s] * w0 + c[s + 1] * w1
    y1 = c[p + 3] * z0 + c[p + 4] * z1 + c[s + 3] * w0 + c[s + 4] * w1
    return x2 + c[C_G_POST] * w0, y0, y1


@nb.njit(cache=True, inline="always")
def advance_reference(c, x1, x2, z0, z1, w0, w1, w2, gp, lin):
    """One reference sub-step of one sample: ``(z, I)`` from their exact joint law (normals
    ``w0..w2``), then RK4 with ``F_s`` = ``F(z_n)``, ``F_m``, ``F(z_{n+1})`` at the stages,
    ``F_m`` such that Simpson's rule gives ``I``; white noise: ``3 dW / (2 h)`` at the
    midpoint stages. Returns ``(x1, x2, z0, z1)``.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    x1, x2 : float
        The sample's displacement (over half the backlash) and velocity.
    z0, z1 : float
        Its filter states (0 where unused).
    w0, w1, w2 : float
        Standard normals.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    z0 : float
        The first filter state after the step.
    z1 : float
        The second filter state after the step.
    """
    return _advance_reference_row(_reference_row(c), x1, x2, z0, z1, w0, w1, w2, gp, lin)


@nb.njit(cache=True, inline="always")
def _reference_row(c):
    """The numbers of row ``c`` a reference sub-step reads (:func:`advance_reference`), as a
    tuple: the rows of the augmented transition ``Phi`` (first two columns) and of its factor
    ``S`` (3 x 3), the output weights, the white-noise std and :func:`_gear_row` (taken once
    per step, before the sample loop)."""
    p, s = C_PRE_PHI, C_PRE_S
    return ((c[p], c[p + 1], c[p + 3], c[p + 4], c[p + 6], c[p + 7]),
            (c[s], c[s + 1], c[s + 2], c[s + 3], c[s + 4], c[s + 5], c[s + 6], c[s + 7],
             c[s + 8]), (c[C_OUT], c[C_OUT + 1]), c[C_G_PRE], _gear_row(c))


@nb.njit(cache=True, inline="always")
def _reference_forcing(r, z0, z1, w0, w1, w2, lin):
    """A reference sub-step's noise, on the numbers ``r`` of :func:`_reference_row`: ``F_s`` at
    the stages ``(fa, fm, fd)``, the white-noise midpoint acceleration ``wm`` and the filter
    state after the sub-step ``(y0, y1)``. The row's third drawn value is the integral ``I``
    of ``F_s`` over the sub-step where ``lin`` (cases A/B, :func:`augmented_transition`;
    ``fm`` then makes Simpson's rule give ``I``), else ``F_s`` at the midpoint itself
    (cases C/D, :func:`midpoint_transition`)."""
    phi, sq, o, g_pre, g = r
    dt = g[0]
    fa = o[0] * z0 + o[1] * z1
    y0 = phi[0] * z0 + phi[1] * z1 + sq[0] * w0 + sq[1] * w1 + sq[2] * w2
    y1 = phi[2] * z0 + phi[3] * z1 + sq[3] * w0 + sq[4] * w1 + sq[5] * w2
    third = phi[4] * z0 + phi[5] * z1 + sq[6] * w0 + sq[7] * w1 + sq[8] * w2
    fd = o[0] * y0 + o[1] * y1
    fm = (6.0 * third / dt - fa - fd) * 0.25 if lin else third
    wm = 1.5 * g_pre * w0 / dt
    return fa, fm, fd, wm, y0, y1


@nb.njit(cache=True, inline="always")
def _advance_reference_row(r, x1, x2, z0, z1, w0, w1, w2, gp, lin):
    """:func:`advance_reference` on the numbers ``r`` of :func:`_reference_row`."""
    fa, fm, fd, wm, y0, y1 = _reference_forcing(r, z0, z1, w0, w1, w2, lin)
    g = r[4]
    x1, x2, _ = _gear_step_row(g, x1, x2, _start_loading(g, fa, gp, lin), fm, fd, wm, gp, lin)
    return x1, x2, y0, y1


@nb.njit(cache=True)
def normals_per_step(scheme, nf):
    """Standard normals a sample draws per step: (before the gear step, at a trailing step).

    Parameters
    ----------
    scheme : int
        :data:`SCHEME_RKM` or :data:`SCHEME_REFERENCE`.
    nf : int
        Filter states, 0-2.

    Returns
    -------
    n_pre : int
        Normals before the gear step.
    n_post : int
        Normals of a trailing half step (0 for the reference scheme).
    """
    if scheme == SCHEME_REFERENCE:
        return (1 if nf == 0 else nf + 1), 0
    return max(nf, 1), max(nf, 1)


@nb.njit(cache=True, inline="always")
def _rkm_loop(c, m, X1, X2, Z0, Z1, W, gp, lin):
    for i in range(m):
        X1[i], X2[i], Z0[i], Z1[i] = advance_rkm(c, X1[i], X2[i], Z0[i], Z1[i],
                                                 W[0, i], W[1, i], gp, lin)


@nb.njit(cache=True, inline="always")
def _rkm_chain_loop(c, m, X1, X2, Z0, Z1, W, gp, lin):
    for i in range(m):
        X1[i], X2[i], Z0[i], Z1[i] = advance_rkm_chain(c, X1[i], X2[i], Z0[i], Z1[i],
                                                       W[0, i], W[1, i], gp, lin)


@nb.njit(cache=True, inline="always")
def _reference_loop(c, m, X1, X2, Z0, Z1, W, LD, reuse, gp, lin):
    """Reference sub-steps of samples ``0 .. m-1``, the row's numbers taken before the loop,
    which then vectorises (:func:`_gear_row`; in cases C/D because the loading's cosine is
    :func:`gearpi.model.trig.cos`, plain arithmetic). Cases C/D: the loading at the
    sub-step's start is the previous sub-step's at its end, ``LD`` (BLOCK,), where ``reuse``:
    the same time and ``F_s`` bit for bit, so the same value with two cosines instead of
    three, in a loop of its own: one loop choosing ``LD[i]`` or the start loading per path
    computed both (measured, one thread, C-F2 over a block: 47 ns a path against 37 ns)."""
    r = _reference_row(c)
    if lin:
        for i in range(m):
            X1[i], X2[i], Z0[i], Z1[i] = _advance_reference_row(
                r, X1[i], X2[i], Z0[i], Z1[i], W[0, i], W[1, i], W[2, i], gp, True)
        return
    g = r[4]
    if reuse:
        for i in range(m):
            fa, fm, fd, wm, y0, y1 = _reference_forcing(r, Z0[i], Z1[i], W[0, i], W[1, i],
                                                        W[2, i], False)
            X1[i], X2[i], LD[i] = _gear_step_row(g, X1[i], X2[i], LD[i], fm, fd, wm, gp, False)
            Z0[i], Z1[i] = y0, y1
        return
    for i in range(m):
        fa, fm, fd, wm, y0, y1 = _reference_forcing(r, Z0[i], Z1[i], W[0, i], W[1, i], W[2, i],
                                                    False)
        X1[i], X2[i], LD[i] = _gear_step_row(g, X1[i], X2[i], _start_loading(g, fa, gp, False),
                                             fm, fd, wm, gp, False)
        Z0[i], Z1[i] = y0, y1


@nb.njit(cache=True, inline="always")
def advance_block(c, m, X1, X2, Z0, Z1, W, LD, reuse, gp, scheme, lin):
    """Advance samples ``0 .. m-1`` by the step of row ``c`` (normals ``W``: (6, BLOCK);
    the reference scheme in cases C/D: ``LD``, ``reuse`` of :func:`_reference_loop`).
    ``lin`` is passed as a literal to each loop copy: without the ``cos`` call of cases C/D
    in its body, the loop of cases A/B vectorises (measured 3x faster).

    Parameters
    ----------
    c : numpy.ndarray
        Shape (>= N_CONST,), the step's row of :func:`step_constants`.
    m : int
        Samples to advance, <= BLOCK.
    X1, X2 : numpy.ndarray
        Shape (BLOCK,), the samples' displacement and velocity; updated.
    Z0, Z1 : numpy.ndarray
        Shape (BLOCK,), their filter states; updated.
    W : numpy.ndarray
        Shape (6, BLOCK), the step's standard normals (:func:`_draw_normals`).
    LD : numpy.ndarray
        Shape (BLOCK,), each sample's loading at the end of the last step (the reference
        scheme in cases C/D); updated.
    reuse : bool
        This step starts where the last one ended, bit for bit (:func:`continuing_steps`):
        its first loading is ``LD``.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    scheme : int
        :data:`SCHEME_RKM` or :data:`SCHEME_REFERENCE`.
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.
    """
    if scheme == SCHEME_RKM:
        if c[C_SUB] != 1.0 or c[C_CHAIN] != 0.0:  # the chain's options (issue 17)
            if lin:
                _rkm_chain_loop(c, m, X1, X2, Z0, Z1, W, gp, True)
            else:
                _rkm_chain_loop(c, m, X1, X2, Z0, Z1, W, gp, False)
        elif lin:
            _rkm_loop(c, m, X1, X2, Z0, Z1, W, gp, True)
        else:
            _rkm_loop(c, m, X1, X2, Z0, Z1, W, gp, False)
        if c[C_POST] != 0.0:
            for i in range(m):
                X2[i], Z0[i], Z1[i] = trailing_rkm(c, X2[i], Z0[i], Z1[i], W[3, i], W[4, i])
    elif lin:
        _reference_loop(c, m, X1, X2, Z0, Z1, W, LD, reuse, gp, True)
    else:
        _reference_loop(c, m, X1, X2, Z0, Z1, W, LD, reuse, gp, False)


@nb.njit(cache=True, inline="always")
def bin_index(v, lo, inv_h, n):
    """The histogram bin of ``v`` on ``n`` bins from ``lo``, ``1 / inv_h`` wide: its index,
    or -1 below, -2 above, -3 NaN (:func:`_record`'s ``outside`` columns 0, 1, 2).

    Parameters
    ----------
    v : float
        The value.
    lo : float
        The lower edge of bin 0.
    inv_h : float
        ``1 / h``, h the bin width.
    n : int
        Bins.

    Returns
    -------
    int
        The bin, or -1, -2, -3.
    """
    pos = (v - lo) * inv_h
    if pos >= 0.0 and pos < n:
        return int(pos)
    if pos < 0.0:
        return -1
    if pos >= n:
        return -2
    return -3  # NaN


@nb.njit(cache=True, inline="always")
def _record(s, x, d, lo, inv_h, nbin, idx, marg, joint, outside, sums, sums2):
    """Add one sample ``x`` (d,) to the histograms and moment sums of save index ``s``
    (``idx``: (4,) int64 scratch). A sample is binned only if it lies in the whole grid box,
    as PI's marginals integrate the box; outside it counts per axis below/above/NaN."""
    inside = True
    for a in range(d):
        j = bin_index(x[a], lo[a], inv_h[a], nbin[a])
        if j >= 0:
            idx[a] = j
        else:
            inside = False
            outside[s, a, -1 - j] += 1
    if inside:
        for a in range(d):
            marg[s, a, idx[a]] += 1
        joint[s, idx[0], idx[1]] += 1
    for a in range(d):
        sums[s, a] += x[a]
        for b in range(d):
            sums2[s, a, b] += x[a] * x[b]


# -- counting along the paths (issue 7) ---------------------------------------------------------
@nb.njit(cache=True, inline="always")
def level_index(x, a0, inv_h, n_lev):
    """Number of the uniform levels ``a_j = a0 + j / inv_h`` (``j < n_lev``) strictly below
    ``x``: ``x > a_j`` iff ``j < level_index(x)``; -1 for NaN. (Rounding of ``(x - a0) inv_h``
    moves a level by an ulp at most, the same for every use, so counts stay consistent.)

    Parameters
    ----------
    x : float
        The displacement x1 (units of half the backlash).
    a0 : float
        The first level.
    inv_h : float
        The inverse of the levels' spacing.
    n_lev : int
        Number of levels.

    Returns
    -------
    numpy.int64
        Levels below ``x``, in ``[0, n_lev]``; -1 for NaN.
    """
    if not x == x:
        return np.int64(-1)
    u = (x - a0) * inv_h
    if u <= 0.0:
        return np.int64(0)
    if u >= n_lev:
        return np.int64(n_lev)
    k = np.int64(u)  # u > 0: truncation is floor; ceil(u) = k + (k < u)
    return k + np.int64(k < u)


@nb.njit(cache=True, inline="always")
def _count_crossings(m, X1, XP, J, a0, inv_h, n_lev, extra, bc, bx):
    """Crossings of the step just taken, for samples ``0 .. m-1`` (``XP``, ``J``: each
    sample's x1 and :func:`level_index` before the step, updated to after it).

    A level ``a`` is up-crossed when ``x_prev <= a < x_new`` and down-crossed when
    ``x_new <= a < x_prev`` (``x1 > a`` is "above"). Uniform levels go into the difference
    arrays ``bc`` (2, n_lev + 1) int64 (row 0 up, row 1 down; the crossed levels of a step
    are ``j`` in ``[min(J_prev, J_new), max(...))``, recorded as +1 at the start and -1 at the
    end, so ``cumsum`` gives the per-level counts; branch-free: no crossing adds +1 and -1 at
    the same place); the two ``extra`` levels are compared directly into ``bx`` (2, 2).
    Measured cost: about 8-12 ns per sample and step on top of the 35-45 ns of the step."""
    e0, e1 = extra[0], extra[1]
    u0 = d0 = u1 = d1 = np.int64(0)  # in registers: no chain of stores into bx
    for i in range(m):
        x = X1[i]
        xp = XP[i]
        j = level_index(x, a0, inv_h, n_lev)
        jp = J[i]
        if j >= 0 and jp >= 0:  # NaN paths count nowhere
            r = np.int64(j < jp)
            bc[r, min(j, jp)] += 1
            bc[r, max(j, jp)] -= 1
        J[i] = j
        XP[i] = x
        u0 += np.int64((xp <= e0) & (e0 < x))
        d0 += np.int64((x <= e0) & (e0 < xp))
        u1 += np.int64((xp <= e1) & (e1 < x))
        d1 += np.int64((x <= e1) & (e1 < xp))
    bx[0, 0] += u0
    bx[1, 0] += d0
    bx[0, 1] += u1
    bx[1, 1] += d1


@nb.njit(cache=True, inline="always")
def _record_levels(s, x1, a0, inv_h, n_lev, extra, above, above_x):
    """Count one sample's ``x1`` at save index ``s``: ``above[s, level_index(x1)]`` (a
    histogram over the gaps between the levels; ``P(x1 > a_j)`` is the sum over ``> j``) and
    ``above_x[s, e]`` for ``x1 > extra[e]``. NaN counts nowhere."""
    j = level_index(x1, a0, inv_h, n_lev)
    if j >= 0:
        above[s, j] += 1
        for e in range(extra.shape[0]):
            if x1 > extra[e]:
                above_x[s, e] += 1


@nb.njit(cache=True)
def counting_steps(n_steps, mark_ptr, mark_sign):
    """The time indices whose step's crossings are counted: those inside a crossing window,
    ``k0 <= i <= k1`` (:func:`_apply_marks`). Outside every window a count would be added
    and subtracted again; skipping it (the 8-12 ns a sample-step of :func:`_count_crossings`)
    leaves every ``cross`` exact: the count at a window's ``k0``, from the last counted step,
    enters the marks at ``k0`` and ``k1`` alike.

    Parameters
    ----------
    n_steps : int
        The run's steps.
    mark_ptr : numpy.ndarray
        Shape (n_steps + 2,), int64, the first mark of each time index.
    mark_sign : numpy.ndarray
        Shape (n_marks,), int64, -1 at a window's start, +1 at its end.

    Returns
    -------
    numpy.ndarray
        Shape (n_steps + 1,), bool: count the crossings of the step that ends at index ``i``.
    """
    on = np.zeros(n_steps + 1, dtype=np.bool_)
    depth = 0
    for i in range(n_steps + 1):
        end = False
        for q in range(mark_ptr[i], mark_ptr[i + 1]):
            if mark_sign[q] < 0:
                depth += 1
            else:
                depth -= 1
                end = True
        on[i] = depth > 0 or end
    return on


@nb.njit(cache=True)
def continuing_steps(consts):
    """Which steps start where the last one ended, bit for bit (its ``t + dt`` as the gear
    step forms it): there a step's first loading is the last one's end loading
    (:func:`_reference_loop`). A property of the schedule, so formed once per run.

    Parameters
    ----------
    consts : numpy.ndarray
        Shape (n_steps, N_CONST) or wider, from :func:`step_constants`.

    Returns
    -------
    numpy.ndarray
        Shape (n_steps,), bool; step 0 is False.
    """
    n_steps = consts.shape[0]
    out = np.zeros(n_steps, dtype=np.bool_)
    for k in range(1, n_steps):
        out[k] = consts[k, C_T] == consts[k - 1, C_T] + consts[k - 1, C_DT]
    return out


@nb.njit(cache=True, inline="always")
def _apply_marks(i, mark_ptr, mark_save, mark_sign, bc, bx, cross, cross_x):
    """At time index ``i``: ``cross[s] += sign * bc`` (and ``cross_x``) for the marks there.
    A save's crossing window ``(t_k0, t_k1]`` has the marks ``(k0, -1)`` and ``(k1, +1)``, so
    with ``bc`` a block's running count since its start, ``cross[s]`` gathers the crossings
    inside the window (summed over blocks: the count is linear)."""
    for q in range(mark_ptr[i], mark_ptr[i + 1]):
        s = mark_save[q]
        g = mark_sign[q]
        for r in range(2):
            for j in range(bc.shape[1]):
                cross[s, r, j] += g * bc[r, j]
            for e in range(bx.shape[1]):
                cross_x[s, r, e] += g * bx[r, e]


@nb.njit(cache=True, inline="always")
def _draw_initial(rng, m, init, nf, X1, X2, Z0, Z1):
    """Samples ``0 .. m-1`` from the initial law (``init``: see :func:`simulate_chunk`), the
    normals drawn sample by sample: x1, x2, then the filter's (``rng``: the chunk's (4,)
    uint64 stream state, :mod:`.rng`; advanced)."""
    st = R.load(rng)
    for i in range(m):
        w1, st = R.normal(st)
        w2, st = R.normal(st)
        X1[i] = init[0] + init[2] * w1
        X2[i] = init[1] + init[3] * w2
        if nf > 0:
            u0, st = R.normal(st)
            u1 = 0.0
            if nf == 2:
                u1, st = R.normal(st)
            Z0[i] = init[4] * u0 + init[5] * u1
            Z1[i] = init[6] * u0 + init[7] * u1
    R.store(rng, st)


@nb.njit(cache=True, inline="always")
def _draw_normals(rng, m, n_pre, n_post, W):
    """One step's standard normals of samples ``0 .. m-1``, sample by sample: ``n_pre`` into
    ``W[0:n_pre]``, then ``n_post`` (0 unless a trailing half step) into ``W[3:3 + n_post]``
    (``rng``: the chunk's (4,) uint64 stream state, :mod:`.rng`; advanced)."""
    st = R.load(rng)
    for i in range(m):
        for j in range(n_pre):
            W[j, i], st = R.normal(st)
        for j in range(n_post):
            W[3 + j, i], st = R.normal(st)
    R.store(rng, st)


@nb.njit(cache=True, inline="always")
def _record_block(s, m, X1, X2, Z0, Z1, x, d, lo, inv_h, nbin, idx, marg, joint, outside, sums,
                  sums2, a0, lh, n_lev, extra, above, above_x):
    """:func:`_record` and :func:`_record_levels` of samples ``0 .. m-1`` at save index ``s``
    (``x``: (4,) scratch)."""
    for i in range(m):
        x[0], x[1], x[2], x[3] = X1[i], X2[i], Z0[i], Z1[i]
        _record(s, x, d, lo, inv_h, nbin, idx, marg, joint, outside, sums, sums2)
        _record_levels(s, X1[i], a0, lh, n_lev, extra, above, above_x)


@nb.njit(cache=True, nogil=True)
def simulate_chunk(rng, n, consts, save_at, init, gp, nf, out, scheme, lin,
                   lo, inv_h, nbin, lev, n_lev, extra, mark_ptr, mark_save, mark_sign,
                   state, fresh, marg, joint, outside, sums, sums2, above, above_x, cross,
                   cross_x, fp, fp_count):
    """Simulate ``n`` samples with generator ``rng``; add their histograms, moment sums and
    counts.

    ``consts``: (n_steps, N_CONST) from :func:`step_constants`; ``save_at``: (n_steps + 1,)
    save index after step ``i - 1`` (``save_at[0]``: the initial state), -1 where none;
    ``init``: (m1, m2, s1, s2, then the 2 x 2 factor of the filter's stationary covariance,
    row-major); grid: lower bin edges ``lo``, ``1/h`` and bin counts ``nbin`` (4,).
    Counting (issue 7): uniform levels ``a_j = lev[0] + j / lev[1]``, ``j < n_lev``, the
    ``extra`` levels (n_extra,), and the crossing windows as marks per time index ``i``:
    ``mark_save/mark_sign[mark_ptr[i]:mark_ptr[i + 1]]`` (``mark_ptr``: (n_steps + 2,)).
    ``state`` (n, 4) or (0, 4): the samples' ``(x1, x2, z0, z1)``; when it has ``n`` rows the
    samples start from it unless ``fresh`` (then from the initial law) and end in it (a run in
    segments, :mod:`gearpi.mcs.stationary`). A state of 6 columns also carries each path's
    first-passage state, ``(alive, armed)`` as 1.0/0.0: a segment that is not ``fresh``
    resumes them (no count at its time index 0: that instant ended the previous segment).
    Outputs (added to): ``marg`` (n_save, 4, n_max) int64, ``joint`` (n_save, n1, n2) int64,
    ``outside`` (n_save, 4, 3) int64 (below, above, NaN), ``sums`` (n_save, d),
    ``sums2`` (n_save, d, d); ``above`` (n_save, n_lev + 1), ``above_x`` (n_save, n_extra)
    (:func:`_record_levels`), ``cross`` (n_save, 2, n_lev + 1) (difference arrays),
    ``cross_x`` (n_save, 2, n_extra) (:func:`_count_crossings`), all int64. The random stream
    is consumed in a fixed order, so the result depends only on ``rng``'s state and ``n``.
    First passage (issue 18, :mod:`.fp_kernels`): ``fp`` (2,) event code and level,
    ``fp_count`` (n_steps + 1,) int64 paths per first-passage step index (added to).

    Parameters
    ----------
    rng : numpy.ndarray
        Shape (4,), uint64, the chunk's stream state (:mod:`.rng`); advanced.
    n : int
        Samples.
    consts : numpy.ndarray
        Shape (n_steps, N_CONST) or wider, from :func:`step_constants`.
    save_at : numpy.ndarray
        Shape (n_steps + 1,), int64, the save index after step ``i - 1`` (``save_at[0]``: the
        initial state), -1 where none.
    init : numpy.ndarray
        Shape (8,), ``(m1, m2, s1, s2)`` of the initial (x1, x2), then the 2 x 2 factor of
        the filter's stationary covariance, row-major.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    nf : int
        Filter states, 0-2.
    out : int
        The filter state that is ``F_s``.
    scheme : int
        :data:`SCHEME_RKM` or :data:`SCHEME_REFERENCE`.
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.
    lo : numpy.ndarray
        Shape (4,), the grid's lower bin edges per axis.
    inv_h : numpy.ndarray
        Shape (4,), ``1 / h`` per axis.
    nbin : numpy.ndarray
        Shape (4,), int64, bins per axis.
    lev : numpy.ndarray
        Shape (2,), the uniform levels ``a_j = lev[0] + j / lev[1]`` (the x1 nodes).
    n_lev : int
        Number of uniform levels.
    extra : numpy.ndarray
        Shape (n_extra,), the extra levels (the backlash boundaries).
    mark_ptr : numpy.ndarray
        Shape (n_steps + 2,), int64, the first crossing-window mark of each time index.
    mark_save : numpy.ndarray
        Shape (n_marks,), int64, each mark's save index.
    mark_sign : numpy.ndarray
        Shape (n_marks,), int64, each mark's sign (:func:`gearpi.mcs.engine.crossing_marks`).
    state : numpy.ndarray
        Shape (n, 4), (n, 6) or (0, 4), the samples' ``(x1, x2, z0, z1)`` (6 columns: and
        each path's first-passage ``(alive, armed)`` as 1.0/0.0).
    fresh : bool
        Draw the samples from the initial law even when ``state`` has ``n`` rows.
    marg : numpy.ndarray
        Shape (n_save, 4, n_max), int64, the marginal histograms (added to).
    joint : numpy.ndarray
        Shape (n_save, n1, n2), int64, the (x1, x2) histogram (added to).
    outside : numpy.ndarray
        Shape (n_save, 4, 3), int64, samples below, above the grid and NaN per axis.
    sums : numpy.ndarray
        Shape (n_save, d), the moment sums.
    sums2 : numpy.ndarray
        Shape (n_save, d, d), the second-moment sums.
    above : numpy.ndarray
        Shape (n_save, n_lev + 1), int64, samples by the number of levels below x1.
    above_x : numpy.ndarray
        Shape (n_save, n_extra), int64, samples with x1 above each extra level.
    cross : numpy.ndarray
        Shape (n_save, 2, n_lev + 1), int64, up/down crossings (difference arrays over the
        levels).
    cross_x : numpy.ndarray
        Shape (n_save, 2, n_extra), int64, up/down crossings of the extra levels.
    fp : numpy.ndarray
        Shape (2,), the first-passage event code and level (code 0: none; issue 18).
    fp_count : numpy.ndarray
        Shape (n_steps + 1,), int64, paths per first-passage step index (added to).
    """
    d = 2 + nf
    n_steps = consts.shape[0]
    n_pre, n_post = normals_per_step(scheme, nf)
    carry = state.shape[0] == n
    carry_fp = carry and state.shape[1] >= 6  # the paths' (alive, armed) too
    a0, lh = lev[0], lev[1]
    X1 = np.empty(BLOCK)
    X2 = np.empty(BLOCK)
    Z0 = np.zeros(BLOCK)
    Z1 = np.zeros(BLOCK)
    XP = np.empty(BLOCK)
    J = np.empty(BLOCK, dtype=np.int64)
    bc = np.zeros((2, n_lev + 1), dtype=np.int64)
    bx = np.zeros((2, extra.shape[0]), dtype=np.int64)
    W = np.zeros((6, BLOCK))
    LD = np.zeros(BLOCK)  # the reference's loading at the end of the last step (cases C/D)
    x = np.empty(4)
    idx = np.zeros(4, dtype=np.int64)
    alive = np.zeros(BLOCK, dtype=np.bool_)
    armed = np.zeros(BLOCK, dtype=np.bool_)
    counted = counting_steps(n_steps, mark_ptr, mark_sign)
    continues = continuing_steps(consts)
    for start in range(0, n, BLOCK):
        m = min(BLOCK, n - start)
        if carry and not fresh:
            for i in range(m):
                X1[i], X2[i] = state[start + i, 0], state[start + i, 1]
                Z0[i], Z1[i] = state[start + i, 2], state[start + i, 3]
                if carry_fp:
                    alive[i] = state[start + i, 4] != 0.0
                    armed[i] = state[start + i, 5] != 0.0
        else:
            _draw_initial(rng, m, init, nf, X1, X2, Z0, Z1)
        for i in range(m):
            XP[i] = X1[i]
            J[i] = level_index(X1[i], a0, lh, n_lev)
        bc[:] = 0
        bx[:] = 0
        if not (carry_fp and not fresh):
            fp_start(m, X1, fp, alive, armed, fp_count)
        if save_at[0] >= 0:
            _record_block(save_at[0], m, X1, X2, Z0, Z1, x, d, lo, inv_h, nbin, idx, marg, joint,
                          outside, sums, sums2, a0, lh, n_lev, extra, above, above_x)
        for k in range(n_steps):
            c = consts[k]
            post = c[C_POST] != 0.0
            _draw_normals(rng, m, n_pre, n_post if post else 0, W)
            advance_block(c, m, X1, X2, Z0, Z1, W, LD, continues[k], gp, scheme, lin)
            fp_update(k + 1, m, X1, fp, alive, armed, fp_count)
            if counted[k + 1]:
                _count_crossings(m, X1, XP, J, a0, lh, n_lev, extra, bc, bx)
            _apply_marks(k + 1, mark_ptr, mark_save, mark_sign, bc, bx, cross, cross_x)
            s = save_at[k + 1]
            if s >= 0:
                _record_block(s, m, X1, X2, Z0, Z1, x, d, lo, inv_h, nbin, idx, marg, joint,
                              outside, sums, sums2, a0, lh, n_lev, extra, above, above_x)
        if carry:
            for i in range(m):
                state[start + i, 0], state[start + i, 1] = X1[i], X2[i]
                state[start + i, 2], state[start + i, 3] = Z0[i], Z1[i]
                if carry_fp:
                    state[start + i, 4] = 1.0 if alive[i] else 0.0
                    state[start + i, 5] = 1.0 if armed[i] else 0.0


@nb.njit(cache=True, parallel=True)
def simulate_batch(gens, sizes, consts, save_at, init, gp, nf, out, scheme, lin,
                   lo, inv_h, nbin, lev, n_lev, extra, mark_ptr, mark_save, mark_sign,
                   states, offsets, fresh, marg, joint, outside, sums, sums2, above, above_x,
                   cross, cross_x, fp, fp_count):
    """:func:`simulate_chunk` for chunk ``j`` of the batch with stream ``gens[j]`` (:mod:`.rng`)
    into slot ``j`` of every output (leading axis: chunk).
    ``states`` (sum of sizes, 4 or 6) with chunk ``j`` in rows ``offsets[j]:offsets[j + 1]``,
    or (0, 4) with ``offsets`` all 0 for a run in one piece.

    Parameters
    ----------
    gens : numpy.ndarray
        Shape (n_chunks, 4), uint64, the chunks' stream states (:mod:`.rng`); advanced.
    sizes : numpy.ndarray
        Shape (n_chunks,), int64, samples per chunk.
    consts : numpy.ndarray
        Shape (n_steps, N_CONST) or wider, from :func:`step_constants`.
    save_at : numpy.ndarray
        Shape (n_steps + 1,), int64, the save index after step ``i - 1`` (``save_at[0]``: the
        initial state), -1 where none.
    init : numpy.ndarray
        Shape (8,), ``(m1, m2, s1, s2)`` of the initial (x1, x2), then the 2 x 2 factor of
        the filter's stationary covariance, row-major.
    gp : GearParams
        The model's numbers without the stiffness table (:func:`kernel_params`).
    nf : int
        Filter states, 0-2.
    out : int
        The filter state that is ``F_s``.
    scheme : int
        :data:`SCHEME_RKM` or :data:`SCHEME_REFERENCE`.
    lin : bool
        Cases A/B: the loadings from the row's L0, L1 columns.
    lo : numpy.ndarray
        Shape (4,), the grid's lower bin edges per axis.
    inv_h : numpy.ndarray
        Shape (4,), ``1 / h`` per axis.
    nbin : numpy.ndarray
        Shape (4,), int64, bins per axis.
    lev : numpy.ndarray
        Shape (2,), the uniform levels ``a_j = lev[0] + j / lev[1]`` (the x1 nodes).
    n_lev : int
        Number of uniform levels.
    extra : numpy.ndarray
        Shape (n_extra,), the extra levels (the backlash boundaries).
    mark_ptr : numpy.ndarray
        Shape (n_steps + 2,), int64, the first crossing-window mark of each time index.
    mark_save : numpy.ndarray
        Shape (n_marks,), int64, each mark's save index.
    mark_sign : numpy.ndarray
        Shape (n_marks,), int64, each mark's sign (:func:`gearpi.mcs.engine.crossing_marks`).
    states : numpy.ndarray
        Shape (sum of sizes, 4 or 6) or (0, 4), the samples' ``(x1, x2, z0, z1)`` (6 columns:
        and each path's first-passage ``(alive, armed)``, :func:`simulate_chunk`).
    offsets : numpy.ndarray
        Shape (n_chunks + 1,), int64, chunk ``j``'s rows of ``states``.
    fresh : bool
        Draw the samples from the initial law instead of reading ``states``.
    marg : numpy.ndarray
        Shape (n_chunks, n_save, 4, n_max), int64, the marginal histograms (added to).
    joint : numpy.ndarray
        Shape (n_chunks, n_save, n1, n2), int64, the (x1, x2) histogram (added to).
    outside : numpy.ndarray
        Shape (n_chunks, n_save, 4, 3), int64, samples below, above the grid and NaN per axis.
    sums : numpy.ndarray
        Shape (n_chunks, n_save, d), the moment sums.
    sums2 : numpy.ndarray
        Shape (n_chunks, n_save, d, d), the second-moment sums.
    above : numpy.ndarray
        Shape (n_chunks, n_save, n_lev + 1), int64, samples by the number of levels below x1.
    above_x : numpy.ndarray
        Shape (n_chunks, n_save, n_extra), int64, samples with x1 above each extra level.
    cross : numpy.ndarray
        Shape (n_chunks, n_save, 2, n_lev + 1), int64, up/down crossings (difference arrays over the
        levels).
    cross_x : numpy.ndarray
        Shape (n_chunks, n_save, 2, n_extra), int64, up/down crossings of the extra levels.
    fp : numpy.ndarray
        Shape (2,), the first-passage event code and level (code 0: none; issue 18).
    fp_count : numpy.ndarray
        Shape (n_chunks, n_steps + 1), int64, paths per first-passage step index.
    """
    for jj in nb.prange(sizes.shape[0]):
        j = np.int64(jj)
        st = states[offsets[j] : offsets[j + 1]]
        simulate_chunk(gens[j], sizes[j], consts, save_at, init, gp, nf, out, scheme, lin,
                       lo, inv_h, nbin, lev, n_lev, extra, mark_ptr, mark_save, mark_sign,
                       st, fresh, marg[j], joint[j], outside[j], sums[j], sums2[j], above[j],
                       above_x[j], cross[j], cross_x[j], fp, fp_count[j])
