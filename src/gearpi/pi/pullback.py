"""The deterministic gear step ``X(dt)`` of the chain, applied to the density by pullback.

For a filter node (slice) ``s`` with frozen ``F_s = fs[s]`` the gear step is the RK4 map
``R_s: (x1, x2) -> (x1', x2')`` of :func:`gearpi.model.sde.gear_rk4_step`, deterministic and
invertible, so (eq. 15 with the degenerate kernel eq. 17 collapsed):

    q_s(x') = p_s(R_s^{-1}(x')) |det dR_s^{-1} / dx'|.

``R_s^{-1}`` is found at every node ``x'`` by one of:

- ``"backward"``: one RK4 step backward in time (``dt < 0``) from ``x'``; it inverts ``R_s`` up to
  RK4's local error, O(dt^5) where the drift is smooth.
- ``"newton"``: Newton's method on the forward map, started from the backward step: the exact
  inverse of the chain's step (to :data:`NEWTON_TOL`), at about 3x the cost.
- ``"event"``: backward RK4 split at the crossing of ``x1 = +-1`` (where the backlash force has a
  kink): the crossing instant is found by Newton's method on the sub-step length, so each piece
  integrates a smooth (linear) drift. This approximates the exact flow better than the chain's
  own (unsplit) RK4 step does.

Jacobian: the (x1, x2) drift has divergence ``-2 zeta`` everywhere (backlash and stiffness act
on x1 only), so the exact flow contracts areas by ``exp(-2 zeta dt)``; RK4's map differs by
O((omega dt)^5 / 120) (about 1e-7 at dt = t_p/100, measured in tests/test_pi_pullback.py).
We use the exact ``exp(2 zeta dt)``; the engine renormalises each step anyway.

Speed: within one step and slice, the loading ``L(t, F_s)`` at the four RK4 stage times and the
stiffness of the step's piece are the same for every node, so they are computed once
(:func:`stage_constants`, with the model's own kernels) and the node loop is plain arithmetic,
bit-for-bit the same as :func:`~gearpi.model.sde.gear_rk4_step` (tested). Each x1 row is done
in three loops over its nodes: the pulled-back points, the spline cells and weights (both
vectorised), then the 6 x 6 gather; one loop per node doing all three compiled to scalar code
and took 4-5x the time (measured side by side, quintic, case A, one thread: now 10.6 ns a
node with fast-math; strict IEEE since, about 10 % slower: 10.0 -> 11.1 ns, S = 25, 81 x 61).

No fast-math in :func:`pullback`: numba compiles a ``parallel=True`` kernel's prange body as
a library of its own and links a copy into the kernel's module, where LLVM optimises it again;
the process that compiles the kernel runs the one copy, a process that loads it from the cache
(below) the other. With value-changing flags (``reassoc``, ``contract``) the copies round
differently, so a PI run in the process that had just compiled :func:`pullback` (the first
run after an edit or in a fresh checkout, e.g. the test process) differed in the last bits
from the same run in every later process (tests/test_numba_cache.py). Strict IEEE code gives
the same bits from either copy.

numba's on-disk cache (``cache=True``) keys :func:`pullback` on this file only: an edit to
the kernels it inlines from :mod:`.spline` or :mod:`gearpi.model` is not seen, and the old
machine code is loaded (measured here: a stale pullback ran the previous gather, 25 % slower).
After editing those, delete ``src/gearpi/**/__pycache__/*.nb[ic]``; a change to the spline
kernels also bumps :data:`SPLINE_KERNELS_REVISION` here, which invalidates every tree's cache
(and ``INLINED_KERNELS_REVISION`` in :mod:`.active`, whose tile pullback inlines them too).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..model.gear import CASES, backlash, backlash_region, loading, mesh_stiffness_piece
from ..model.sde import gear_rk4_step, rk4_gear_stages
from .spline import PAD, spline_cells, spline_gather

MODES = ("backward", "newton", "event")
MODE_BACKWARD, MODE_NEWTON, MODE_EVENT = 0, 1, 2
#: Newton iterations on the forward map and their stopping tolerance (|dx| in state units)
NEWTON_ITERS, NEWTON_TOL = 6, 1e-13
#: Newton iterations for the crossing instant of the event pullback
EVENT_ITERS = 8


@nb.njit(cache=True)
def stage_constants(t, dt, fs, gp):
    """Loading at the RK4 stage times ``t, t + dt/2, t + dt/2, t + dt`` for each frozen
    ``fs[s]`` -> (S, 4), and the stiffness at those times on the piece of the step's midpoint
    -> (4,), exactly as :func:`gear_rk4_step` evaluates them.

    Parameters
    ----------
    t : float
        The start of the step (model time).
    dt : float
        The step (model time; negative: backward).
    fs : numpy.ndarray
        Shape (S,), the frozen ``F_s`` of each slice.
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).

    Returns
    -------
    L : numpy.ndarray
        Shape (S, 4), the loading at the stage times, per slice.
    k : numpy.ndarray
        Shape (4,), the stiffness at the stage times.
    """
    t = float(t)
    tm = t + 0.5 * dt
    times = (t, tm, tm, t + dt)
    k = np.empty(4)
    L = np.empty((fs.shape[0], 4))
    for j in range(4):
        k[j] = mesh_stiffness_piece(times[j], tm, gp)
        for s in range(fs.shape[0]):
            L[s, j] = loading(times[j], fs[s], gp)
    return L, k


@nb.njit(cache=True)
def stage_constants_chain(t, dt, fs, gp, m, cf, af, ch):
    """:func:`stage_constants` of the chain's options (issue 17): ``X(dt)`` as ``m`` RK4 steps
    of ``dt / m`` from ``t`` -> loadings (S, 4 m) and stiffness (4 m,), sub-step ``j`` in
    columns ``4 j .. 4 j + 3``, the stiffness on the piece of the whole step's midpoint (the
    step never straddles a switch, nor do its sub-steps). ``ch``: apply a chain's stage
    factors ``cf``, ``af`` (4 m,) of :func:`gearpi.model.sde.chain_factors`,
    ``L = F_m + af (L(s, cf F_s) - F_m)``.

    Parameters
    ----------
    t : float
        The start of the step (model time).
    dt : float
        The step (model time; negative: backward).
    fs : numpy.ndarray
        Shape (S,), the frozen ``F_s`` of each slice.
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).
    m : int
        Sub-steps, >= 1.
    cf, af : numpy.ndarray
        Shape (4 m,), the chain's stage factors (read when ``ch``).
    ch : bool
        Whether to apply them.

    Returns
    -------
    L : numpy.ndarray
        Shape (S, 4 m), the loading at the sub-steps' stage times, per slice.
    k : numpy.ndarray
        Shape (4 m,), the stiffness at those times.
    """
    t = float(t)
    tm = t + 0.5 * dt
    h = dt / m
    k = np.empty(4 * m)
    L = np.empty((fs.shape[0], 4 * m))
    for j in range(m):
        t0 = t + j * h
        times = (t0, t0 + 0.5 * h, t0 + 0.5 * h, t0 + h)
        for i in range(4):
            col = 4 * j + i
            k[col] = mesh_stiffness_piece(times[i], tm, gp)
            for s in range(fs.shape[0]):
                if ch:
                    L[s, col] = gp.F_m + af[col] * (loading(times[i], cf[col] * fs[s], gp)
                                                    - gp.F_m)
                else:
                    L[s, col] = loading(times[i], fs[s], gp)
    return L, k


@nb.njit(cache=True, inline="always")
def rk4_frozen(x1, x2, dt, L, k, zeta2, bl):
    """:func:`gear_rk4_step` with precomputed stage loadings ``L`` (4,) and stiffness ``k``
    (4,) (the two middle stages share their values); ``zeta2 = 2 zeta``, ``bl`` = backlash
    enabled. The step is the model's :func:`~gearpi.model.sde.rk4_gear_stages`: same
    operations, same result.

    Parameters
    ----------
    x1, x2 : float
        The state: displacement over half the backlash and its velocity.
    dt : float
        The step (model time; negative: backward).
    L : numpy.ndarray
        Shape (4,), the stage loadings of the slice.
    k : numpy.ndarray
        Shape (4,), the stage stiffness.
    zeta2 : float
        ``2 zeta``.
    bl : bool
        Whether the backlash is modelled.

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    """
    return rk4_gear_stages(dt, x1, x2, L[0], L[1], L[3], k[0], k[1], k[3], 0.5 * zeta2, bl)


@nb.njit(cache=True, inline="always")
def _slope(x1, bl):
    """f'(x1) of the backlash function (1 outside the gap or without backlash)."""
    if not bl:
        return 1.0
    return 1.0 if (x1 > 1.0 or x1 < -1.0) else 0.0


@nb.njit(cache=True, inline="always")
def rk4_frozen_tangent(x1, x2, dt, L, k, zeta2, bl):
    """:func:`rk4_frozen` and its Jacobian ``d(x1', x2')/d(x1, x2)`` (returned as 6 scalars).

    Parameters
    ----------
    x1, x2 : float
        The state: displacement over half the backlash and its velocity.
    dt : float
        The step (model time; negative: backward).
    L : numpy.ndarray
        Shape (4,), the stage loadings of the slice.
    k : numpy.ndarray
        Shape (4,), the stage stiffness.
    zeta2 : float
        ``2 zeta``.
    bl : bool
        Whether the backlash is modelled.

    Returns
    -------
    x1, x2 : float
        The state after the step.
    j11, j12, j21, j22 : float
        The Jacobian ``d(x1', x2') / d(x1, x2)``, row by row.
    """
    h2 = 0.5 * dt
    # stage 1: y = x; tangent of (y1, y2) is the identity (columns e1, e2)
    a1, a2 = x2, L[0] - zeta2 * x2 - k[0] * backlash(x1, bl)
    g = k[0] * _slope(x1, bl)
    # stage derivatives da/dx: da1 = (0, 1), da2 = (-g, -zeta2)
    A1a, A1b, A2a, A2b = 0.0, 1.0, -g, -zeta2
    y1, y2 = x1 + h2 * a1, x2 + h2 * a2
    Y1a, Y1b, Y2a, Y2b = 1.0 + h2 * A1a, h2 * A1b, h2 * A2a, 1.0 + h2 * A2b
    b1, b2 = y2, L[1] - zeta2 * y2 - k[1] * backlash(y1, bl)
    g = k[1] * _slope(y1, bl)
    B1a, B1b = Y2a, Y2b
    B2a, B2b = -g * Y1a - zeta2 * Y2a, -g * Y1b - zeta2 * Y2b
    y1, y2 = x1 + h2 * b1, x2 + h2 * b2
    Y1a, Y1b, Y2a, Y2b = 1.0 + h2 * B1a, h2 * B1b, h2 * B2a, 1.0 + h2 * B2b
    c1, c2 = y2, L[2] - zeta2 * y2 - k[2] * backlash(y1, bl)
    g = k[2] * _slope(y1, bl)
    C1a, C1b = Y2a, Y2b
    C2a, C2b = -g * Y1a - zeta2 * Y2a, -g * Y1b - zeta2 * Y2b
    y1, y2 = x1 + dt * c1, x2 + dt * c2
    Y1a, Y1b, Y2a, Y2b = 1.0 + dt * C1a, dt * C1b, dt * C2a, 1.0 + dt * C2b
    d1, d2 = y2, L[3] - zeta2 * y2 - k[3] * backlash(y1, bl)
    g = k[3] * _slope(y1, bl)
    D1a, D1b = Y2a, Y2b
    D2a, D2b = -g * Y1a - zeta2 * Y2a, -g * Y1b - zeta2 * Y2b
    s = dt / 6.0
    return (x1 + s * (a1 + 2.0 * b1 + 2.0 * c1 + d1), x2 + s * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
            1.0 + s * (A1a + 2.0 * B1a + 2.0 * C1a + D1a), s * (A1b + 2.0 * B1b + 2.0 * C1b + D1b),
            s * (A2a + 2.0 * B2a + 2.0 * C2a + D2a),
            1.0 + s * (A2b + 2.0 * B2b + 2.0 * C2b + D2b))


@nb.njit(cache=True, inline="always")
def rk4_sub(x1, x2, dt, L, k, zeta2, bl):
    """``X(dt)`` as ``m = L.size // 4`` RK4 steps of ``dt / m`` (constants of
    :func:`stage_constants_chain`).

    Parameters
    ----------
    x1, x2 : float
        The state: displacement over half the backlash and its velocity.
    dt : float
        The step (model time; negative: backward).
    L : numpy.ndarray
        Shape (4 m,), the stage loadings of the slice.
    k : numpy.ndarray
        Shape (4 m,), the stage stiffness.
    zeta2 : float
        ``2 zeta``.
    bl : bool
        Whether the backlash is modelled.

    Returns
    -------
    x1 : float
        The displacement after the step.
    x2 : float
        The velocity after the step.
    """
    m = L.shape[0] // 4
    h = dt / m
    for j in range(m):
        x1, x2 = rk4_frozen(x1, x2, h, L[4 * j : 4 * j + 4], k[4 * j : 4 * j + 4], zeta2, bl)
    return x1, x2


@nb.njit(cache=True, inline="always")
def rk4_sub_tangent(x1, x2, dt, L, k, zeta2, bl):
    """:func:`rk4_sub` and its Jacobian (the product of the sub-steps' Jacobians), as
    :func:`rk4_frozen_tangent` returns them.

    Parameters
    ----------
    x1, x2 : float
        The state: displacement over half the backlash and its velocity.
    dt : float
        The step (model time; negative: backward).
    L : numpy.ndarray
        Shape (4 m,), the stage loadings of the slice.
    k : numpy.ndarray
        Shape (4 m,), the stage stiffness.
    zeta2 : float
        ``2 zeta``.
    bl : bool
        Whether the backlash is modelled.

    Returns
    -------
    x1, x2 : float
        The state after the step.
    j11, j12, j21, j22 : float
        The Jacobian ``d(x1', x2') / d(x1, x2)``, row by row.
    """
    m = L.shape[0] // 4
    h = dt / m
    j11, j12, j21, j22 = 1.0, 0.0, 0.0, 1.0
    for j in range(m):
        x1, x2, a11, a12, a21, a22 = rk4_frozen_tangent(x1, x2, h, L[4 * j : 4 * j + 4],
                                                         k[4 * j : 4 * j + 4], zeta2, bl)
        j11, j12, j21, j22 = (a11 * j11 + a12 * j21, a11 * j12 + a12 * j22,
                              a21 * j11 + a22 * j21, a21 * j12 + a22 * j22)
    return x1, x2, j11, j12, j21, j22


@nb.njit(cache=True, inline="always")
def _newton_inverse_sub(y1, y2, x1, x2, dt, L, k, zeta2, bl):
    """:func:`_newton_inverse` of the sub-stepped forward map :func:`rk4_sub`."""
    for _ in range(NEWTON_ITERS):
        f1, f2, j11, j12, j21, j22 = rk4_sub_tangent(x1, x2, dt, L, k, zeta2, bl)
        r1, r2 = f1 - y1, f2 - y2
        det = j11 * j22 - j12 * j21
        d1 = (j22 * r1 - j12 * r2) / det
        d2 = (j11 * r2 - j21 * r1) / det
        x1 -= d1
        x2 -= d2
        if abs(d1) + abs(d2) < NEWTON_TOL:
            break
    return x1, x2


@nb.njit(cache=True, inline="always")
def _newton_inverse(y1, y2, x1, x2, dt, L, k, zeta2, bl):
    """Solve ``rk4_frozen(x) = y`` for x by Newton's method from ``(x1, x2)``."""
    for _ in range(NEWTON_ITERS):
        f1, f2, j11, j12, j21, j22 = rk4_frozen_tangent(x1, x2, dt, L, k, zeta2, bl)
        r1, r2 = f1 - y1, f2 - y2
        det = j11 * j22 - j12 * j21
        d1 = (j22 * r1 - j12 * r2) / det
        d2 = (j11 * r2 - j21 * r1) / det
        x1 -= d1
        x2 -= d2
        if abs(d1) + abs(d2) < NEWTON_TOL:
            break
    return x1, x2


@nb.njit(cache=True)
def event_inverse(t1, dt, y1, y2, fs, gp):
    """Backward integration over ``dt`` from ``(y1, y2)`` at ``t1``, split at the first crossing
    of ``x1 = +-1`` (one crossing per step is resolved; the step never straddles a stiffness
    switch, so every sub-step sees the same stiffness piece).

    Parameters
    ----------
    t1 : float
        The end of the step (model time), where the backward integration starts.
    dt : float
        The step (model time), > 0.
    y1, y2 : float
        The state at ``t1``.
    fs : float
        The slice's frozen ``F_s``.
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).

    Returns
    -------
    x1 : float
        The displacement at ``t1 - dt``.
    x2 : float
        The velocity at ``t1 - dt``.
    """
    x1, x2 = gear_rk4_step(t1, -dt, y1, y2, fs, gp)
    r0, r1 = backlash_region(y1), backlash_region(x1)
    if r0 == r1 or not gp.backlash:
        return x1, x2
    # the boundary next to the start region, in the direction of travel
    b = 1.0 if (r0 == 1 or (r0 == 0 and r1 == 1)) else -1.0
    sig = dt * (y1 - b) / (y1 - x1)
    for _ in range(EVENT_ITERS):
        z1, z2 = gear_rk4_step(t1, -sig, y1, y2, fs, gp)
        if z2 == 0.0:
            break
        ds = (z1 - b) / z2  # d x1 / d sigma = -x2 backward
        sig = min(max(sig + ds, 0.0), dt)
        if abs(ds) < 1e-14 * dt:
            break
    z1, z2 = gear_rk4_step(t1, -sig, y1, y2, fs, gp)
    return gear_rk4_step(t1 - sig, -(dt - sig), z1, z2, fs, gp)


@nb.njit(cache=True, inline="always")
def departures(y1, y2min, k2, j0, n, t, dt, lb, kb, lf, kf, f_s, gp, zeta2, bl, mode, sub,
               x1min, ih1, x2min, ih2, u1, u2):
    """The pulled-back points ``R_s^{-1}(x')`` of the destination nodes ``x' = (y1, y2min +
    (j0 + k) k2)``, ``k = 0 .. n - 1``, of one slice, in the source's index units: ``u1[k] =
    (x1 - x1min) ih1``, ``u2[k] = (x2 - x2min) ih2`` (written in place).

    The one computation of the departure points, shared by :func:`pullback`, the active
    set's tile pullback (:func:`gearpi.pi.active.pullback_active`) and
    :func:`departure_x1`: the backward RK4 step (one step, or ``m`` sub-steps when ``sub``),
    then Newton's method on the forward map (``"newton"``) or the split at a kink crossing
    (``"event"``, one step only).

    Parameters
    ----------
    y1 : float
        The destination row's x1.
    y2min, k2 : float
        The destination's first x2 node and its spacing.
    j0, n : int
        The first destination x2 node (index) and how many.
    t, dt : float
        The step's start and length (model time), ``dt > 0``.
    lb, kb, lf, kf : numpy.ndarray
        The slice's backward stage loadings (4,) or (4 m,), the backward stiffness, and the
        forward ones (:func:`step_constants`).
    f_s : float
        The slice's frozen ``F_s`` (read by ``"event"``).
    gp : GearParams
        The model's numbers.
    zeta2 : float
        ``2 zeta``.
    bl : bool
        Whether the backlash is modelled.
    mode : int
        :data:`MODE_BACKWARD`, :data:`MODE_NEWTON` or :data:`MODE_EVENT`.
    sub : bool
        Sub-stepped constants (``lb.size > 4``; not with ``"event"``).
    x1min, ih1, x2min, ih2 : float
        The source grid's first nodes and inverse spacings (``0, 1, 0, 1``: the points
        themselves).
    u1, u2 : numpy.ndarray
        Shape (>= n,), receive the points.
    """
    if sub:
        departures_sub(y1, y2min, k2, j0, n, dt, lb, kb, lf, kf, zeta2, bl, mode, x1min, ih1,
                       x2min, ih2, u1, u2)
    else:
        departures_one(y1, y2min, k2, j0, n, t, dt, lb, kb, lf, kf, f_s, gp, zeta2, bl, mode,
                       x1min, ih1, x2min, ih2, u1, u2)


@nb.njit(cache=True, inline="always")
def departures_one(y1, y2min, k2, j0, n, t, dt, lb, kb, lf, kf, f_s, gp, zeta2, bl, mode,
                   x1min, ih1, x2min, ih2, u1, u2):
    """:func:`departures` of one RK4 step per gear step (backward, Newton or the event
    split). Kept apart from the sub-steps' :func:`departures_sub` so that the default
    :func:`pullback` does not compile those (the first run's compile, BENCHMARKS.md).

    Parameters
    ----------
    y1, y2min, k2, j0, n, t, dt, lb, kb, lf, kf, f_s, gp, zeta2, bl, mode : object
        As :func:`departures` (``lb`` (4,)).
    x1min, ih1, x2min, ih2 : float
        As :func:`departures`.
    u1, u2 : numpy.ndarray
        Receive the points, as :func:`departures`.
    """
    if mode == MODE_EVENT:
        r0 = backlash_region(y1)
        for k in range(n):
            y2 = y2min + (j0 + k) * k2
            x1, x2 = rk4_frozen(y1, y2, -dt, lb, kb, zeta2, bl)
            if bl and backlash_region(x1) != r0:  # crossed a kink: split the step there
                x1, x2 = event_inverse(t + dt, dt, y1, y2, f_s, gp)
            u1[k], u2[k] = (x1 - x1min) * ih1, (x2 - x2min) * ih2
    elif mode == MODE_NEWTON:
        for k in range(n):
            y2 = y2min + (j0 + k) * k2
            x1, x2 = rk4_frozen(y1, y2, -dt, lb, kb, zeta2, bl)
            x1, x2 = _newton_inverse(y1, y2, x1, x2, dt, lf, kf, zeta2, bl)
            u1[k], u2[k] = (x1 - x1min) * ih1, (x2 - x2min) * ih2
    else:
        for k in range(n):
            y2 = y2min + (j0 + k) * k2
            x1, x2 = rk4_frozen(y1, y2, -dt, lb, kb, zeta2, bl)
            u1[k], u2[k] = (x1 - x1min) * ih1, (x2 - x2min) * ih2


@nb.njit(cache=True, inline="always")
def departures_sub(y1, y2min, k2, j0, n, dt, lb, kb, lf, kf, zeta2, bl, mode, x1min, ih1,
                   x2min, ih2, u1, u2):
    """:func:`departures` of ``m`` RK4 sub-steps per gear step (backward or Newton; the
    event split has no sub-steps). Backward, the sub-step loop runs outside the node loop,
    which then vectorises like the one-step loop of :func:`departures_one` (each node the
    operations of :func:`rk4_sub`, bit for bit): with the sub-steps inside, node by node,
    the points cost 14.5 ns a node in case D (m = 2, 2 threads), 3.3 after, and the tile
    pullback 2.2x less (BENCHMARKS.md, "The sub-stepped pullback, vectorised").

    Parameters
    ----------
    y1, y2min, k2, j0, n, dt, lb, kb, lf, kf, zeta2, bl, mode : object
        As :func:`departures` (``lb`` (4 m,)).
    x1min, ih1, x2min, ih2 : float
        As :func:`departures`.
    u1, u2 : numpy.ndarray
        Receive the points, as :func:`departures`.
    """
    if mode == MODE_NEWTON:
        for k in range(n):
            y2 = y2min + (j0 + k) * k2
            x1, x2 = rk4_sub(y1, y2, -dt, lb, kb, zeta2, bl)
            x1, x2 = _newton_inverse_sub(y1, y2, x1, x2, dt, lf, kf, zeta2, bl)
            u1[k], u2[k] = (x1 - x1min) * ih1, (x2 - x2min) * ih2
    else:  # rk4_sub node by node, the sub-steps outer: the node loop vectorises (SIMD)
        m = lb.shape[0] // 4
        h = -dt / m
        for k in range(n):
            u1[k], u2[k] = y1, y2min + (j0 + k) * k2
        for j in range(m):
            lj, kj = lb[4 * j : 4 * j + 4], kb[4 * j : 4 * j + 4]
            for k in range(n):
                u1[k], u2[k] = rk4_frozen(u1[k], u2[k], h, lj, kj, zeta2, bl)
        for k in range(n):
            u1[k], u2[k] = (u1[k] - x1min) * ih1, (u2[k] - x2min) * ih2


@nb.njit(cache=True, parallel=True)
def departure_x1(dep, lo, dst, t, dt, fs, Lb, kb, Lf, kf, gp, mode):
    """The pulled-back x1 of the destination rows ``lo .. lo + nr - 1`` of every slice
    (:func:`departures`, the points :func:`pullback` interpolates at): ``dep[s, r, j]`` for
    the node ``(y1min + (lo + r) k1, y2min + j k2)``. Used by the absorbing event region of
    ``[first_passage]`` (:mod:`gearpi.pi.absorb`), on the rows next to the level.

    Parameters
    ----------
    dep : numpy.ndarray
        Shape (S, nr, m2), receives the departure x1 (half-backlash units).
    lo : int
        The first destination row.
    dst : numpy.ndarray
        Shape (4,), ``(y1min, k1, y2min, k2)`` of the destination nodes.
    t, dt : float
        The step's start and length (model time).
    fs : numpy.ndarray
        Shape (S,), the frozen ``F_s`` of each slice.
    Lb, kb, Lf, kf : numpy.ndarray
        The step's stage constants (:func:`step_constants`).
    gp : GearParams
        The model's numbers.
    mode : int
        :data:`MODE_BACKWARD`, :data:`MODE_NEWTON` or :data:`MODE_EVENT`.
    """
    S, nr, m2 = dep.shape
    bl = gp.backlash
    zeta2 = 2.0 * gp.zeta
    sub = Lb.shape[1] > 4
    for r in nb.prange(S * nr):
        s = r // nr
        i = r % nr
        u2 = np.empty(m2)
        departures(dst[0] + (lo + i) * dst[1], dst[2], dst[3], 0, m2, t, dt, Lb[s], kb, Lf[s],
                   kf, fs[s], gp, zeta2, bl, mode, sub, 0.0, 1.0, 0.0, 1.0, dep[s, i], u2)


#: bumped with every change to :func:`~gearpi.pi.spline.spline_cells` / ``spline_gather``: an
#: edit of this file is what invalidates numba's cache of :func:`pullback` (module docstring)
SPLINE_KERNELS_REVISION = 4
#: x1 rows of the destination grid per parallel task (each task allocates its row buffers
#: once; rows are independent, so the result does not depend on the thread count)
ROWS_PER_TASK = 16


@nb.njit(cache=True, parallel=True)
def _pullback_one(coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order):
    """:func:`pullback` of one RK4 step per gear step (``Lb`` (S, 4)).

    Parameters
    ----------
    coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order : object
        As :func:`pullback`.
    """
    S, m1, m2 = q.shape
    n1, n2 = coef.shape[1] - PAD, coef.shape[2] - PAD  # the source grid's node counts
    w = coef.shape[2]
    bl = gp.backlash
    x1min, h1, x2min, h2 = src[0], src[1], src[2], src[3]
    y1min, k1, y2min, k2 = dst[0], dst[1], dst[2], dst[3]
    ih1, ih2 = 1.0 / h1, 1.0 / h2
    zeta2 = 2.0 * gp.zeta
    rows = S * m1
    for task in nb.prange((rows + ROWS_PER_TASK - 1) // ROWS_PER_TASK):
        u1, u2 = np.empty(m2), np.empty(m2)
        off = np.empty(m2, np.uint64)
        wa, wb = np.empty((6, m2)), np.empty((6, m2))
        for r in range(task * ROWS_PER_TASK, min(rows, (task + 1) * ROWS_PER_TASK)):
            s = r // m1
            i1 = r % m1
            departures_one(y1min + i1 * k1, y2min, k2, 0, m2, t, dt, Lb[s], kb, Lf[s], kf,
                           fs[s], gp, zeta2, bl, mode, x1min, ih1, x2min, ih2, u1, u2)
            spline_cells(u1, u2, n1, n2, w, order, jac, off, wa, wb)
            spline_gather(coef[s].reshape(-1), w, order, off, wa, wb, q[s, i1])


@nb.njit(cache=True, parallel=True)
def _pullback_sub(coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order):
    """:func:`pullback` of ``m`` RK4 sub-steps per gear step (``Lb`` (S, 4 m), issue 17).

    Parameters
    ----------
    coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order : object
        As :func:`pullback`.
    """
    S, m1, m2 = q.shape
    n1, n2 = coef.shape[1] - PAD, coef.shape[2] - PAD  # the source grid's node counts
    w = coef.shape[2]
    bl = gp.backlash
    x1min, h1, x2min, h2 = src[0], src[1], src[2], src[3]
    y1min, k1, y2min, k2 = dst[0], dst[1], dst[2], dst[3]
    ih1, ih2 = 1.0 / h1, 1.0 / h2
    zeta2 = 2.0 * gp.zeta
    rows = S * m1
    for task in nb.prange((rows + ROWS_PER_TASK - 1) // ROWS_PER_TASK):
        u1, u2 = np.empty(m2), np.empty(m2)
        off = np.empty(m2, np.uint64)
        wa, wb = np.empty((6, m2)), np.empty((6, m2))
        for r in range(task * ROWS_PER_TASK, min(rows, (task + 1) * ROWS_PER_TASK)):
            s = r // m1
            i1 = r % m1
            departures_sub(y1min + i1 * k1, y2min, k2, 0, m2, dt, Lb[s], kb, Lf[s], kf, zeta2,
                           bl, mode, x1min, ih1, x2min, ih2, u1, u2)
            spline_cells(u1, u2, n1, n2, w, order, jac, off, wa, wb)
            spline_gather(coef[s].reshape(-1), w, order, off, wa, wb, q[s, i1])


def pullback(coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order):
    """``q[s] = p[s](R_s^{-1}(x')) * jac`` at every node ``x'`` of every slice.

    ``coef`` (S, n1 + PAD, n2 + PAD): spline coefficients of ``p`` of degree ``order``
    (:mod:`gearpi.pi.spline`) on the nodes ``src = (x1min, h1, x2min, h2)``; the nodes ``x'``
    of ``q`` are ``dst = (y1min, k1, y2min, k2)`` (the same grid, or the engine's next
    adaptive box: a pullback evaluates the old density anywhere, so moving the grid costs
    nothing);
    ``q`` (S, n1, n2) output; ``fs`` (S,) frozen F_s per slice; ``Lb`` (S, 4) stage loadings of
    the backward step from ``t + dt`` over ``-dt`` and ``kb`` (4,) its stiffness, ``Lf``, ``kf``
    those of the forward step from ``t`` (:func:`step_constants`); ``mode`` in :data:`MODES`.
    Parallel over (slice, x1 row) in tasks of :data:`ROWS_PER_TASK` rows; negative values are
    left to the caller.

    Per row, three loops: the pulled-back points (backward RK4, vectorised; Newton and event
    modes per node), then :func:`~gearpi.pi.spline.spline_cells` (vectorised) and
    :func:`~gearpi.pi.spline.spline_gather`. Strict IEEE (no ``fastmath``: the module
    docstring says why); results differ from the one-point
    :func:`~gearpi.pi.spline.spline_at` by rounding only (tested).

    Parameters
    ----------
    coef : numpy.ndarray
        Shape (S, n1 + PAD, n2 + PAD), the padded spline coefficients of ``p``.
    q : numpy.ndarray
        Shape (S, m1, m2), receives the pulled-back density.
    src : numpy.ndarray
        Shape (4,), ``(x1min, h1, x2min, h2)`` of ``p``'s nodes.
    dst : numpy.ndarray
        Shape (4,), ``(y1min, k1, y2min, k2)`` of ``q``'s nodes.
    t : float
        The start of the step (model time).
    dt : float
        The step (model time), > 0.
    fs : numpy.ndarray
        Shape (S,), the frozen ``F_s`` of each slice.
    Lb, kb : numpy.ndarray
        The backward step's stage loadings (S, 4) or (S, 4 m) and stiffness (4,) or (4 m,).
    Lf, kf : numpy.ndarray
        The forward step's, likewise (read by ``"newton"`` only).
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).
    jac : float
        The Jacobian factor on every value, ``exp(2 zeta dt)``.
    mode : int
        :data:`MODE_BACKWARD`, :data:`MODE_NEWTON` or :data:`MODE_EVENT`.
    order : int
        The spline's degree, 3 or 5.
    """
    kernel = _pullback_sub if Lb.shape[1] > 4 else _pullback_one
    kernel(coef, q, src, dst, t, dt, fs, Lb, kb, Lf, kf, gp, jac, mode, order)


def step_constants(t: float, dt: float, fs: np.ndarray, gp, substeps: int = 1,
                   chain: str = "frozen", flt=None):
    """Stage constants of the backward step (from ``t + dt`` over ``-dt``) and of the forward
    step (from ``t``): ``(Lb, kb, Lf, kf)`` for :func:`pullback`, shapes (S, 4) and (4,) or,
    with ``substeps = m > 1`` or a case C ``chain`` other than ``"frozen"`` (issue 17; ``flt``
    the noise filter then), (S, 4 m) and (4 m,) of :func:`stage_constants_chain`.

    Parameters
    ----------
    t : float
        The start of the step (model time).
    dt : float
        The step (model time), > 0.
    fs : numpy.ndarray
        Shape (S,), the frozen ``F_s`` of each slice.
    gp : GearParams
        The model's numbers (:meth:`gearpi.model.gear.GearModel.params`).
    substeps : int, optional
        Sub-steps ``m`` of ``X(dt)`` (``[pi] substeps``).
    chain : str, optional
        ``[pi] chain`` (:data:`gearpi.model.sde.CHAINS`).
    flt : NoiseFilter, optional
        The noise filter, needed by a chain other than ``"frozen"``.

    Returns
    -------
    tuple of numpy.ndarray
        ``(Lb, kb, Lf, kf)``: the backward step's stage loadings (S, 4) or (S, 4 m) and
        stiffness (4,) or (4 m,), then the forward step's.
    """
    fs = np.ascontiguousarray(fs, dtype=float)
    if substeps == 1 and chain == "frozen":
        Lb, kb = stage_constants(t + dt, -dt, fs, gp)
        Lf, kf = stage_constants(t, dt, fs, gp)
        return Lb, kb, Lf, kf
    from ..model.sde import chain_factors, substep_stage_times

    out = []
    for t0, h in ((t + dt, -dt), (t, dt)):
        times = substep_stage_times(t0, h, substeps).ravel()
        cf, af = chain_factors(chain, flt, gp.lam, t + 0.5 * dt, dt, times,
                               CASES[gp.case])
        out += stage_constants_chain(t0, h, fs, gp, substeps, cf, af, chain != "frozen")
    return tuple(out)  # m = 1 with factors: (S, 4), the one-step kernels take them as they are
