"""The full state-space SDE (eqs. 8, 11, 13) and the Markov chain PI and MCS realise.

State ``(x1, x2, z)``: the gear's ``(q, dq/dt)`` and 0-2 filter states ``z`` with
``F_s = z[out]`` (white noise: no filter state, the noise enters ``dx2`` directly).

THE CHAIN (shared by PI and MCS scheme ``"rkm"``; docs/methods.md, improved). A step of
length ``dt`` from ``t`` is the Strang splitting

    Z(dt/2)  then  X(dt)  then  Z(dt/2)

- ``Z(h)``: the filter's exact Gaussian transition ``z <- N(Phi_h z, Q_h)``
  (:meth:`~gearpi.model.noise.NoiseFilter.transition`); for white noise
  ``x2 <- x2 + N(0, v)``, ``v = int_t^{t+h} g^2 ds`` exactly
  (:func:`~gearpi.model.gear.white_noise_variance`; ``g`` = ``white_noise_gain``).
- ``X(dt)``: the gear part ``(x1, x2)`` by one classic RK4 step, eq. (16), with ``F_s``
  frozen at its current value (:func:`gear_rk4_step`); deterministic given ``z``, so PI's
  integral collapses along ``(x1, x2)`` for each filter node (slice decomposition).

The paper's eq. (16) is the Lie splitting (RK4 of everything, then the noise), whose weak
error is first order in ``dt``: for the linear model at ``dt = t_p/100`` it misses Var(x1) at
10 t_p by 9 %. The Strang form costs the same (adjacent half steps merge: ``Z(h1) Z(h2) =
Z(h1 + h2)`` exactly) and its error is second order: 0.08 % at ``dt = t_p/100``, 0.02 % at
``t_p/200`` (measured with :func:`gearpi.exact.chain_moments`, see tests/test_exact.py).
"""

from __future__ import annotations

from functools import lru_cache

import numba as nb

from .gear import backlash, loading, mesh_stiffness_piece


@nb.njit(cache=True, inline="always")
def rk4_gear_stages(dt, x1, x2, la, lm, ld, ka, km, kd, zeta, backlash_on):
    """The classic RK4 step of ``x1' = x2, x2' = L - 2 zeta x2 - k f(x1)`` (eq. 16) given the
    loading ``L`` and stiffness ``k`` at the stage times: ``la, ka`` at ``t``, ``lm, km`` at
    ``t + dt/2`` (both middle stages), ``ld, kd`` at ``t + dt``. Engines that precompute the
    stage values (per step, per filter node) call this; :func:`gear_rk4_step` computes them.

    Parameters
    ----------
    dt : float
        The step (model time; ``dt < 0`` integrates backward).
    x1, x2 : float
        The state: displacement over half the backlash and its velocity.
    la, lm, ld : float
        The loading ``L`` at ``t``, ``t + dt/2`` and ``t + dt``.
    ka, km, kd : float
        The mesh stiffness ``k`` at ``t``, ``t + dt/2`` and ``t + dt``.
    zeta : float
        The damping ratio.
    backlash_on : bool
        Whether the backlash is modelled (else ``f(x1) = x1``).

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    """
    h2 = 0.5 * dt
    z2 = 2.0 * zeta
    a2 = la - z2 * x2 - ka * backlash(x1, backlash_on)
    b1 = x2 + h2 * a2
    b2 = lm - z2 * b1 - km * backlash(x1 + h2 * x2, backlash_on)
    c1 = x2 + h2 * b2
    c2 = lm - z2 * c1 - km * backlash(x1 + h2 * b1, backlash_on)
    d1 = x2 + dt * c2
    d2 = ld - z2 * d1 - kd * backlash(x1 + dt * c1, backlash_on)
    s = dt / 6.0
    return x1 + s * (x2 + 2.0 * b1 + 2.0 * c1 + d1), x2 + s * (a2 + 2.0 * b2 + 2.0 * c2 + d2)


@nb.njit(cache=True, inline="always")
def gear_rk4_step(t, dt, x1, x2, fs, gp):
    """One classic RK4 step of ``x1' = x2, x2' = gear_accel(t, x1, x2, F_s)`` from ``t`` over
    ``dt`` with ``F_s = fs`` frozen (``dt < 0`` integrates backward, as PI's pullback needs).

    The step must not straddle a stiffness switch (:mod:`gearpi.schedule`): every stage uses
    the stiffness piece of the step's midpoint, so a stage on a switch sees the step's side.

    Parameters
    ----------
    t : float
        The start of the step (model time).
    dt : float
        The step (model time; ``dt < 0`` integrates backward).
    x1, x2 : float
        The state: displacement over half the backlash and its velocity.
    fs : float
        The noise ``F_s`` entering the loading, held over the step (0 for white noise).
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    """
    tm = t + 0.5 * dt
    t1 = t + dt
    return rk4_gear_stages(
        dt, x1, x2, loading(t, fs, gp), loading(tm, fs, gp), loading(t1, fs, gp),
        mesh_stiffness_piece(t, tm, gp), mesh_stiffness_piece(tm, tm, gp),
        mesh_stiffness_piece(t1, tm, gp), gp.zeta, gp.backlash,
    )


# -- the chain's options: sub-steps and case C's load phase (issue 17) ------------------------
#: ``[pi] chain``: how the gear step ``X(dt)`` sees the filter output over the step
CHAINS = ("frozen", "bridge", "matched")


def substep_stage_times(t: float, dt: float, m: int):
    """Stage times of ``X(dt)`` as ``m`` RK4 steps of ``h = dt / m`` from ``t`` (``dt < 0``:
    backward): (m, 4) array, row ``j`` = ``t + j h + (0, h/2, h/2, h)``.

    Parameters
    ----------
    t : float
        The start of the step (model time).
    dt : float
        The step (model time; negative: backward).
    m : int
        Sub-steps (``[pi] substeps``), >= 1.

    Returns
    -------
    numpy.ndarray
        Shape (m, 4), the stage times (model time).
    """
    import numpy as np

    h = dt / m
    t0 = t + h * np.arange(m)
    return t0[:, None] + np.array([0.0, 0.5, 0.5, 1.0])[None, :] * h


def forcing_match_factor(flt, dt: float) -> float:
    """The factor on ``F_s`` of the matched chain in cases A and B (first-order filter):
    ``sqrt(tanh(x/2) / (x/2))``, ``x = alpha dt``.

    The chain holds ``F_s`` at its Strang-midpoint value over each step, so the gear sees a
    piecewise-constant forcing whose values form an AR(1) sequence (variance ``sigma^2``,
    correlation ``rho = e^{-x}`` from step to step). Its spectrum at frequencies well below
    ``1/dt`` is ``sigma^2 dt (1 + rho) / (1 - rho) = sigma^2 dt coth(x/2)``; the model's
    Ornstein-Uhlenbeck ``F_s`` has ``2 sigma^2 / alpha`` there. The chain's is higher by
    ``(x/2) coth(x/2)`` (F3 at ``t_p/50``: ``x = 0.97``, 7.8 % more power), so it drives the
    gear too hard; scaling ``F_s`` by this factor makes the two equal (``-> 1`` as
    ``x -> 0``). The filter state itself keeps its exact transition.

    Parameters
    ----------
    flt : NoiseFilter
        A first-order filter (:class:`gearpi.model.noise.NoiseFilter`).
    dt : float
        The step (model time; its sign is ignored).

    Returns
    -------
    float
        The factor, in (0, 1].

    Raises
    ------
    ValueError
        A filter other than first order (a band-pass second-order filter has no power at low
        frequencies to match).
    """
    import math

    if flt.kind != "first_order":
        raise ValueError(f"the matched chain of cases A and B needs a first-order filter, not "
                         f"{flt.kind!r}")
    half = 0.5 * flt.alpha * abs(dt)
    return math.sqrt(math.tanh(half) / half) if half > 1e-12 else 1.0


@lru_cache(maxsize=64)
def phase_match_factors(flt, lam: float, dt: float) -> tuple[float, float]:
    """The factors ``(c, a)`` of the matched chain in case D (first-order filter), whose
    load ``F_m + a F_ah c_h cos(Omega_h t + lambda c F_s)`` holds ``F_s`` over the step.
    Cached on its arguments (the frozen filter, ``lambda``, the step): PI asks for them twice
    a step and MCS once a step, with the same few step lengths (0.2 ms a bisection).

    The harmonic load's complex envelope ``e^{i lambda F}`` has mean ``e^{-q/2}`` and
    fluctuations with autocovariance ``e^{-q} (e^{q rho(u)} - 1)``, ``q = lambda^2 sigma^2``,
    ``rho(u) = e^{-alpha |u|}``; their power at low frequency is
    ``e^{-q} (2 / alpha) Ein(q)``, ``Ein(q) = sum_n q^n / (n n!)``. Held over steps (``rho =
    e^{-x}`` from step to step, ``x = alpha dt``), the chain's envelope ``a e^{i lambda c F}``
    has mean ``a e^{-c^2 q / 2}`` and power ``a^2 e^{-c^2 q} dt sum_n (c^2 q)^n / n!
    coth(n x / 2)``. ``a = e^{-(1 - c^2) q / 2}`` keeps the mean, and ``c`` (by bisection)
    makes the powers equal. For small ``q`` the load is linear in ``F`` and ``c`` tends to
    :func:`forcing_match_factor`'s; ``c -> 1``, ``a -> 1`` as ``x -> 0``.

    Parameters
    ----------
    flt : NoiseFilter
        A first-order filter (:class:`gearpi.model.noise.NoiseFilter`).
    lam : float
        The noise intensity ``lambda`` of the phase, eq. (6).
    dt : float
        The step (model time; its sign is ignored).

    Returns
    -------
    c : float
        The factor on ``F_s`` in the phase, in (0, 1].
    a : float
        The factor on the harmonic load, in (0, 1].

    Raises
    ------
    ValueError
        A filter other than first order.
    """
    import math

    c_lin = forcing_match_factor(flt, dt)  # also checks the filter
    x = flt.alpha * abs(dt)
    q = lam**2 * float(flt.stationary_covariance()[0, 0])
    if q < 1e-300 or x < 1e-12:
        return c_lin, 1.0

    def series(z, weight):
        total, term, n = 0.0, 1.0, 0
        while True:
            n += 1
            term *= z / n  # z^n / n!
            inc = term * weight(n)
            total += inc
            if abs(inc) <= 1e-17 * abs(total) or n > 500:
                return total

    model = (2.0 / flt.alpha) * series(q, lambda n: 1.0 / n)
    dt_abs = abs(dt)

    def excess(c2):  # the chain's power over the model's, less 1 (increasing in c2)
        return dt_abs * series(c2 * q, lambda n: 1.0 / math.tanh(0.5 * n * x)) / model - 1.0

    lo, hi = 0.0, 1.0  # excess(0) = -1 < 0; excess(1) >= 0 (coth(n x / 2) >= 2 / (n x))
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0.0 else (lo, mid)
    c2 = 0.5 * (lo + hi)
    return math.sqrt(c2), math.exp(-0.5 * (1.0 - c2) * q)


def chain_factors(kind: str, flt, lam: float, t_mid: float, dt: float, times,
                  case: str = "C"):
    """Per-stage factors ``(c, a)`` (each shaped like ``times``) of a chain: the RK4 stage at
    time ``s`` of the step ``[t_mid - dt/2, t_mid + dt/2]`` uses the loading

        L(s) = F_m + a(s) (L(s, c(s) z) - F_m)

    for the slice (sample) value ``z = F_s(t_mid)`` of the Strang midpoint, ``L(s, F_s)`` the
    model's loading (eqs. 3-6); in case C, ``F_m + a(s) F_ah c_h cos((Omega_h + lambda c(s) z)
    s)``.

    ``"frozen"``: ``c = a = 1`` (the chain of the module docstring), every case.

    ``"matched"`` in cases A and B (first-order filter; ``F_s`` enters the loading linearly):
    ``a = 1`` and ``c`` = :func:`forcing_match_factor`, which makes the low-frequency
    spectrum of the held forcing the model's; in case D (first-order filter; ``F_s`` in the
    load's phase) ``(c, a)`` = :func:`phase_match_factors`, the same for the harmonic load's
    envelope.

    The case C chains follow its load phase ``lambda s F_s``:

    ``"bridge"`` (first-order filter only): the conditional law of ``F(s)`` given
    ``F(t_mid) = z`` is ``N(e^{-alpha |u|} z, sigma^2 (1 - e^{-2 alpha |u|}))``, ``u = s - t_mid``
    (forward: the transition; backward: the stationary OU is reversible), and for Gaussian
    ``F``, ``E cos(b + lambda s F) = cos(b + lambda s E F) exp(-lambda^2 s^2 Var F / 2)``: so
    ``c = e^{-alpha |u|}``, ``a = exp(-lambda^2 s^2 sigma^2 (1 - e^{-2 alpha |u|}) / 2)``, the
    conditional mean load given the slice.

    ``"matched"`` (first and second order): ``c = 1`` and ``a = sqrt(tanh(x) / x)``,
    ``x = lambda^2 t_mid^2 V / 4``, ``V = Var(F(t + dt) - F(t)) = 2 (P - Phi_dt P)_oo``
    (stationary covariance ``P``, transition ``Phi_dt``). The frozen chain's load envelope
    ``e^{i lambda s F}`` is constant over a step and correlated ``rho = e^{-2x}`` from one step
    to the next, so its power at frequencies well below ``1/dt`` is ``a^2 dt (1 + rho) /
    (1 - rho)``; the model's envelope (phase diffusing at the rate ``lambda^2 t^2 V / dt``)
    has ``2 dt / (2x)`` there. Equal for ``a^2 = tanh(x) / x``: the chain keeps the frozen
    phase but scales the harmonic load so that its spectrum near the gear's frequencies is
    the model's (``a -> 1`` as ``x -> 0``: the frozen chain wherever its phase error per step
    is small).

    ``lambda = 0`` or a frozen filter (``gamma = 0``) gives ``c = a = 1`` in both.

    Parameters
    ----------
    kind : str
        The chain, one of :data:`CHAINS`.
    flt : NoiseFilter
        The noise filter (:class:`gearpi.model.noise.NoiseFilter`).
    lam : float
        The noise intensity ``lambda`` of the phase, eq. (5).
    t_mid : float
        The step's midpoint (model time).
    dt : float
        The step (model time).
    times : array_like
        The stage times ``s`` (model time), any shape.
    case : str, optional
        The loading case, ``"A"`` ... ``"D"``.

    Returns
    -------
    c : numpy.ndarray
        The factor on the slice value ``z`` in the phase, shaped like ``times``.
    a : numpy.ndarray
        The factor on the harmonic load, shaped like ``times``.

    Raises
    ------
    ValueError
        An unknown ``kind``; ``"bridge"`` outside case C or with a filter other than first
        order; ``"matched"`` in cases A, B and D with a filter other than first order.
    """
    import math

    import numpy as np

    times = np.asarray(times, dtype=float)
    one = np.ones_like(times)
    if kind == "frozen":
        return one, one.copy()
    if kind not in CHAINS:
        raise ValueError(f"chain = {kind!r}: allowed: {', '.join(CHAINS)}")
    if kind == "matched" and case in ("A", "B"):
        return np.full_like(times, forcing_match_factor(flt, dt)), one
    if kind == "matched" and case == "D":
        c, a = phase_match_factors(flt, lam, dt)
        return np.full_like(times, c), np.full_like(times, a)
    if case != "C":
        raise ValueError(f"chain = {kind!r} in case {case!r}: 'bridge' follows case C's "
                         "load phase")
    P = flt.stationary_covariance()
    o = flt.out
    if kind == "bridge":
        if flt.kind != "first_order":
            raise ValueError(f"chain = 'bridge' needs a first-order filter, not {flt.kind!r} "
                             "(use chain = 'matched')")
        u = np.abs(times - t_mid)
        c = np.exp(-flt.alpha * u)
        var = P[o, o] * (1.0 - np.exp(-2.0 * flt.alpha * u))
        return c, np.exp(-0.5 * lam**2 * times**2 * var)
    Phi, _ = flt.transition(abs(dt))
    V = max(2.0 * (P[o, o] - (Phi @ P)[o, o]), 0.0)
    x = 0.25 * lam**2 * t_mid**2 * V
    a = math.sqrt(math.tanh(x) / x) if x > 1e-12 else 1.0
    return one, np.full_like(times, a)
