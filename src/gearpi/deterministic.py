"""Deterministic dynamics of the gear pair: noise off (``F_s = 0``), paper section 5.1, Fig. 2.

    x1' = x2,   x2' = L(t, 0) - 2 zeta x2 - k_h(t) f(x1)                 eqs. (1)-(2), (22)

The vector field is continuous but not smooth: ``f`` has kinks at ``q = +-1`` and the square
wave ``k_h`` jumps twice a period. A plain RK4 step across a kink of ``f`` errs by O(h^2),
one across a stiffness jump by O(h); with O(1) such steps per period the global order drops
to 2 or 1 (measured: tests/test_deterministic.py). The integrator here keeps RK4's order 4:

* **steps never straddle a stiffness switch**: each mesh period is cut at the switch phases
  (:meth:`GearModel.switch_times`) and every piece gets equal steps; every stage of a step
  takes the stiffness of the piece holding the step's midpoint
  (:func:`~gearpi.model.sde.gear_rk4_step`), so a stage on a switch sees the step's side;
* **crossings of q = +-1 are located**: after each RK4 step the cubic Hermite interpolant of
  ``x1`` (values and slopes ``x2`` at both ends) tells whether, and between which two instants,
  ``x1`` left its backlash region (also a dip in and out within one step); the crossing time
  ``tau`` is then solved from ``x1(t + tau) = +-1`` with the RK4 step of length ``tau``
  (safeguarded Newton, slope ``x2``), the step is cut there and restarted.

One definition of the drift: every step is :func:`gearpi.model.sde.gear_rk4_step` (the
gear step PI and MCS use) with ``F_s = 0``.

On top: the Poincare map at the mesh period ``t_p``, periodic-orbit detection, attractor
clustering and classification, and basins of attraction over a grid of initial conditions,
weighted by the initial Gaussian PDF, eq. (20) (:func:`compute_basins`, :func:`basin_report`).
All trajectory loops run in numba (``prange`` over initial conditions).

Use::

    res = compute_basins(gear, mean, std, 61, 41)  # BasinResult (initial PDF mean, std)
    res.labels                              # (n1, n2) basin index per IC, -1 unassigned
    res.attractors[k].orbit.x1, .x2         # dense orbit of attractor k (for plots)
    res.attractors[k].kind, .q_min, .q_max  # classification and range of q
    res.report()                            # JSON-able dict (= basin_report(gear, ...))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.special import ndtr

from .model import GearModel
from .model.gear import backlash_region
from .model.sde import gear_rk4_step
from .tolerances import CEIL_SLACK

#: ``|x1 - (+-1)|`` accepted at a located crossing (state units; rounding is ~1e-16)
CROSS_TOL = 1e-14
#: at most this many located crossings inside one RK4 step (guards against chattering)
MAX_EVENTS_PER_STEP = 8
#: iterations of the safeguarded Newton solve for a crossing time (converges in ~3-5)
MAX_ROOT_ITER = 60
#: kinds of attractor, by the backlash regions the orbit visits ("no_backlash": the linear
#: model, ``[model.backlash] enabled = false``, has no impacts to classify)
KINDS = ("no_impact", "single_sided_impact", "double_sided_impact", "no_backlash")


# -- numba kernels: one step -------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _rk4(t, h, x1, x2, gp):
    """Classic RK4 step of the noise-free gear drift (eq. 16 with ``F_s = 0``); the stiffness
    is that of the piece holding the step's midpoint (the step must not straddle a switch)."""
    return gear_rk4_step(t, h, x1, x2, 0.0, gp)


@nb.njit(cache=True, inline="always")
def _hermite(x0, v0, y, v1, h):
    """Cubic Hermite ``p(s) = x0 + d0 s + a2 s^2 + a3 s^3`` on ``s in [0, 1]`` through
    ``x0, y`` with slopes ``v0, v1`` (per unit time, step ``h``). Returns ``(d0, a2, a3)``."""
    d0 = h * v0
    d1 = h * v1
    return d0, 3.0 * (y - x0) - 2.0 * d0 - d1, 2.0 * (x0 - y) + d0 + d1


@nb.njit(cache=True, inline="always")
def _cubic(x0, d0, a2, a3, s):
    return x0 + s * (d0 + s * (a2 + s * a3))


@nb.njit(cache=True)
def _stationary(d0, a2, a3):
    """Roots of ``p'(s) = d0 + 2 a2 s + 3 a3 s^2`` inside (0, 1), sorted: ``(n, s1, s2)``."""
    a, b, c = 3.0 * a3, 2.0 * a2, d0
    r1 = r2 = -1.0
    if abs(a) < 1e-300:
        if b != 0.0:
            r1 = -c / b
    else:
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
            r1 = q / a
            r2 = c / q if q != 0.0 else -1.0
    if r1 > r2:
        r1, r2 = r2, r1
    n = 0
    s1 = s2 = -1.0
    for r in (r1, r2):
        if 0.0 < r < 1.0:
            if n == 0:
                s1 = r
            else:
                s2 = r
            n += 1
    return n, s1, s2


@nb.njit(cache=True)
def _hermite_range(x0, v0, y, v1, h):
    """Min and max of the Hermite cubic of a step (end values and interior extrema)."""
    d0, a2, a3 = _hermite(x0, v0, y, v1, h)
    lo, hi = min(x0, y), max(x0, y)
    n, s1, s2 = _stationary(d0, a2, a3)
    if n >= 1:
        p = _cubic(x0, d0, a2, a3, s1)
        lo, hi = min(lo, p), max(hi, p)
    if n == 2:
        p = _cubic(x0, d0, a2, a3, s2)
        lo, hi = min(lo, p), max(hi, p)
    return lo, hi


@nb.njit(cache=True)
def _bounds(r):
    """Interval of x1 of backlash region ``r`` (1: q > 1, 0: |q| <= 1, -1: q < -1)."""
    if r == 1:
        return 1.0, np.inf
    if r == 0:
        return -1.0, 1.0
    return -np.inf, -1.0


@nb.njit(cache=True)
def _first_exit(x0, v0, y, v1, h, lo, hi):
    """First exit of the step's Hermite cubic from ``[lo, hi]``: ``(s_left, s_right, b)``,
    a bracket in ``s`` on which the cubic is monotone and crosses the boundary ``b``;
    ``s_right = -1`` when it stays inside."""
    d0, a2, a3 = _hermite(x0, v0, y, v1, h)
    n, s1, s2 = _stationary(d0, a2, a3)
    prev = 0.0
    for k in range(n + 1):
        s = s1 if k == 0 and n >= 1 else (s2 if k == 1 and n == 2 else 1.0)
        p = y if s == 1.0 else _cubic(x0, d0, a2, a3, s)
        if p > hi:
            return prev, s, hi
        if p < lo:
            return prev, s, lo
        prev = s
    return 0.0, -1.0, 0.0


@nb.njit(cache=True)
def _locate(t, x1, x2, tl, tr, b, gp):
    """Crossing time ``tau`` in ``[tl, tr]`` of ``x1(t + tau) = b`` where ``x1(t + tau)`` is
    the RK4 step of length ``tau`` from ``(t, x1, x2)``: safeguarded Newton (slope ``x2``)
    inside a bracket. Returns ``(tau, x2(t + tau))``, or ``tau = -1`` if RK4 does not
    confirm a sign change on the bracket."""
    if tl > 0.0:
        gl = _rk4(t, tl, x1, x2, gp)[0] - b
    else:
        gl = x1 - b
    yr1, yr2 = _rk4(t, tr, x1, x2, gp)
    gr = yr1 - b
    if gl == 0.0 or gl * gr > 0.0:
        return -1.0, 0.0
    v = yr2
    tau = tl - gl * (tr - tl) / (gr - gl)  # secant start
    for _ in range(MAX_ROOT_ITER):
        y1, v = _rk4(t, tau, x1, x2, gp)
        g = y1 - b
        if abs(g) <= CROSS_TOL:
            break
        if g * gl > 0.0:
            tl, gl = tau, g
        else:
            tr, gr = tau, g
        if tr - tl <= 4e-16 * max(tr, 1.0):
            break
        new = tau - g / v if v != 0.0 else -1.0
        if not (tl < new < tr):
            new = 0.5 * (tl + tr)
        tau = new
    return tau, v


@nb.njit(cache=True)
def _step(t, h, x1, x2, r, gp, locate):
    """Advance ``(x1, x2)`` in backlash region ``r`` over ``[t, t + h]`` by RK4, cutting and
    restarting the step at every crossing of ``q = +-1`` when ``locate``.
    Returns ``(x1, x2, r, q_lo, q_hi, visited)``: the range of ``q`` over the step and the
    regions visited (bit set: 1 q > 1, 2 |q| <= 1, 4 q < -1)."""
    t_end = t + h
    q_lo = q_hi = x1
    visited = 1 << (1 - r)
    events = 0
    while True:
        rem = t_end - t
        y1, y2 = _rk4(t, rem, x1, x2, gp)
        if locate and events < MAX_EVENTS_PER_STEP:
            lo, hi = _bounds(r)
            sl, sr, b = _first_exit(x1, x2, y1, y2, rem, lo, hi)
            if sr > 0.0:
                tau, v = _locate(t, x1, x2, sl * rem, sr * rem, b, gp)
                if tau > 0.0:
                    a, c = _hermite_range(x1, x2, b, v, tau)
                    q_lo, q_hi = min(q_lo, a), max(q_hi, c)
                    heading = v if v != 0.0 else y1 - b
                    if b > 0.0:
                        r = 1 if heading > 0.0 else 0
                    else:
                        r = 0 if heading > 0.0 else -1
                    visited |= 1 << (1 - r)
                    x1, x2, t = b, v, t + tau
                    events += 1
                    if t_end - t > 1e-14 * h:
                        continue
                    return x1, x2, r, q_lo, q_hi, visited
        a, c = _hermite_range(x1, x2, y1, y2, rem)
        q_lo, q_hi = min(q_lo, a), max(q_hi, c)
        lo, hi = _bounds(r)
        if not (lo <= y1 <= hi):  # no located crossing (locate off, or a grazing touch)
            r = backlash_region(y1)
            visited |= 1 << (1 - r)
        return y1, y2, r, q_lo, q_hi, visited


# -- numba kernels: periods, maps, basins ------------------------------------------------
@nb.njit(cache=True)
def _period(kp, x1, x2, r, tp, p_start, p_h, p_n, gp, locate):
    """One mesh period ``[kp t_p, (kp + 1) t_p]`` piece by piece. Returns
    ``(x1, x2, r, q_lo, q_hi, visited)`` with ``visited`` a bit set of regions
    (1: q > 1, 2: |q| <= 1, 4: q < -1)."""
    t0 = kp * tp
    q_lo = q_hi = x1
    visited = 0
    for i in range(p_start.shape[0]):
        for j in range(p_n[i]):
            x1, x2, r, a, c, v = _step(t0 + p_start[i] + j * p_h[i], p_h[i], x1, x2, r, gp,
                                       locate)
            q_lo, q_hi, visited = min(q_lo, a), max(q_hi, c), visited | v
    return x1, x2, r, q_lo, q_hi, visited


@nb.njit(cache=True, parallel=True)
def _map_kernel(x1s, x2s, n_periods, tp, p_start, p_h, p_n, gp, locate, out):
    """Poincare map iterated ``n_periods`` times from ``t = 0``, for every initial condition.
    ``out[i] = (x1, x2, q_lo, q_hi, visited)``."""
    for i in nb.prange(x1s.shape[0]):
        x1, x2 = x1s[i], x2s[i]
        r = backlash_region(x1)
        q_lo = q_hi = x1
        visited = 1 << (1 - r)
        for kp in range(n_periods):
            x1, x2, r, a, c, v = _period(kp, x1, x2, r, tp, p_start, p_h, p_n, gp, locate)
            q_lo, q_hi, visited = min(q_lo, a), max(q_hi, c), visited | v
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4] = x1, x2, q_lo, q_hi, visited


@nb.njit(cache=True, inline="always")
def _repeats(ring, k, count, shift, tol):
    """``|P_{k-j} - P_{k-j-shift}| < tol`` (max norm) for all ``j < count``."""
    size = ring.shape[0]
    for j in range(count):
        a, b = (k - j) % size, (k - j - shift) % size
        if max(abs(ring[a, 0] - ring[b, 0]), abs(ring[a, 1] - ring[b, 1])) >= tol:
            return False
    return True


@nb.njit(cache=True)
def _detect(ring, k, n_max, tol, tol_merge):
    """Smallest period ``n <= n_max`` with ``|P_{k-j} - P_{k-j-n}| < tol`` (max norm) for
    ``j < n``, reduced to its smallest divisor period within ``tol_merge``; 0 if none."""
    for n in range(1, n_max + 1):
        if k < 2 * n:
            break
        if _repeats(ring, k, n, n, tol):
            for m in range(1, n):
                if n % m == 0 and _repeats(ring, k, n, m, tol_merge):
                    return m
            return n
    return 0


@nb.njit(cache=True, parallel=True)
def _attractor_kernel(x1s, x2s, tp, p_start, p_h, p_n, gp, min_periods, max_periods,
                      n_max, tol, tol_merge, period, points, used):
    """For every initial condition at ``t = 0``: iterate the Poincare map until the last
    points repeat with a period ``n <= n_max`` (after ``min_periods``) or ``max_periods``.
    Writes ``period[i]`` (0: none found), ``points[i, :n]`` (the cycle, oldest first, the
    last point being the Poincare point after ``used[i]`` periods)."""
    size = 2 * n_max + 1
    for i in nb.prange(x1s.shape[0]):
        ring = np.empty((size, 2))
        x1, x2 = x1s[i], x2s[i]
        r = backlash_region(x1)
        ring[0, 0], ring[0, 1] = x1, x2
        period[i] = 0
        used[i] = max_periods
        for k in range(1, max_periods + 1):
            x1, x2, r, _, _, _ = _period(k - 1, x1, x2, r, tp, p_start, p_h, p_n, gp, True)
            if not (math.isfinite(x1) and math.isfinite(x2)):
                used[i] = k
                break
            ring[k % size, 0], ring[k % size, 1] = x1, x2
            if k >= min_periods:
                n = _detect(ring, k, n_max, tol, tol_merge)
                if n > 0:
                    period[i] = n
                    used[i] = k
                    for j in range(n):
                        src = (k - n + 1 + j) % size
                        points[i, j, 0], points[i, j, 1] = ring[src, 0], ring[src, 1]
                    break


@nb.njit(cache=True)
def _orbit_kernel(x1, x2, n_periods, tp, p_start, p_h, p_n, gp, out):
    """Dense orbit from ``t = 0``: every step end, ``out[j] = (t, x1, x2)``. Returns
    ``(q_lo, q_hi, visited)`` (Hermite-refined range and regions, see :func:`_period`)."""
    r = backlash_region(x1)
    q_lo = q_hi = x1
    visited = 1 << (1 - r)
    out[0, 0], out[0, 1], out[0, 2] = 0.0, x1, x2
    m = 1
    for kp in range(n_periods):
        for i in range(p_start.shape[0]):
            for j in range(p_n[i]):
                t = kp * tp + p_start[i] + j * p_h[i]
                x1, x2, r, a, c, v = _step(t, p_h[i], x1, x2, r, gp, True)
                q_lo, q_hi, visited = min(q_lo, a), max(q_hi, c), visited | v
                out[m, 0], out[m, 1], out[m, 2] = t + p_h[i], x1, x2
                m += 1
    return q_lo, q_hi, visited


# -- Python layer --------------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodPieces:
    """One mesh period cut at the stiffness switches: piece ``i`` starts at ``start[i]``
    (model time from the period start) and has ``n[i]`` equal steps ``h[i]``."""

    t_p: float
    start: np.ndarray
    h: np.ndarray
    n: np.ndarray

    @classmethod
    def build(cls, gear: GearModel, steps_per_period: int) -> PeriodPieces:
        """Cut ``gear``'s mesh period at its stiffness switches.

        Parameters
        ----------
        gear : GearModel
            The gear pair.
        steps_per_period : int
            RK4 steps per mesh period (>= 1), spread over the pieces between stiffness switches.

        Returns
        -------
        PeriodPieces
            The pieces, each with at least one step.

        Raises
        ------
        ValueError
            ``steps_per_period`` < 1.
        """
        if steps_per_period < 1:
            raise ValueError(f"steps_per_period = {steps_per_period}: must be >= 1")
        tp = gear.t_p
        edges = np.concatenate([[0.0], gear.switch_times(0.0, tp), [tp]])
        lengths = np.diff(edges)
        n = np.maximum(1, np.ceil(lengths / (tp / steps_per_period) - CEIL_SLACK)).astype(
            np.int64)
        return cls(tp, edges[:-1].copy(), lengths / n, n)

    def args(self):
        """The fields as the kernels take them.

        Returns
        -------
        tuple
            ``(t_p, start, h, n)``.
        """
        return self.t_p, self.start, self.h, self.n


def poincare_map(gear: GearModel, x1, x2, n_periods: int = 1, *, steps_per_period: int = 200,
                 locate_events: bool = True) -> dict[str, np.ndarray]:
    """Iterate the Poincare map (section ``t = k t_p``) ``n_periods`` times from ``t = 0``.

    ``x1, x2``: arrays of initial conditions (same shape). Returns ``x1``, ``x2`` after
    ``n_periods t_p``, and over the whole run ``q_min``, ``q_max`` and ``visited`` (bit set:
    1 q > 1, 2 |q| <= 1, 4 q < -1). ``locate_events=False`` steps across the kinks of
    ``f`` (but still not across a stiffness switch): only for the convergence comparison.

    Parameters
    ----------
    gear : GearModel
        The gear pair (its noise is ignored: ``F_s = 0``).
    x1, x2 : array_like
        Initial displacements (over half the backlash) and velocities at ``t = 0``,
        broadcast to a common shape.
    n_periods : int
        Number of mesh periods.
    steps_per_period : int
        RK4 steps per mesh period (>= 1), spread over the pieces between stiffness switches.
    locate_events : bool
        Locate the crossings of ``q = +-1`` within a step.

    Returns
    -------
    dict of str to numpy.ndarray
        ``x1``, ``x2``, ``q_min``, ``q_max`` (float) and ``visited`` (int), each of the
        broadcast shape of the initial conditions.
    """
    x1, x2 = np.broadcast_arrays(np.asarray(x1, dtype=float), np.asarray(x2, dtype=float))
    shape = x1.shape
    out = np.empty((x1.size, 5))
    pieces = PeriodPieces.build(gear, steps_per_period)
    _map_kernel(x1.ravel().copy(), x2.ravel().copy(), int(n_periods), *pieces.args(),
                gear.params(), bool(locate_events), out)
    names = ("x1", "x2", "q_min", "q_max")
    res = {k: out[:, j].reshape(shape) for j, k in enumerate(names)}
    res["visited"] = out[:, 4].astype(np.int64).reshape(shape)
    return res


def classify(visited: int) -> str:
    """Attractor kind from the regions its orbit visits (bit set of :func:`poincare_map`).

    Parameters
    ----------
    visited : int
        Bit set: 1 ``q > 1``, 2 ``|q| <= 1``, 4 ``q < -1``.

    Returns
    -------
    str
        ``"double_sided_impact"``, ``"single_sided_impact"`` or ``"no_impact"``.
    """
    if visited & 4:
        return "double_sided_impact"
    if visited & 2:
        return "single_sided_impact"
    return "no_impact"


@dataclass(frozen=True)
class Orbit:
    """A periodic orbit over ``period`` mesh periods from its Poincare point at ``t = 0``:
    ``t, x1, x2`` at every step end (model time), the Hermite-refined ``q_min, q_max``."""

    t: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    q_min: float
    q_max: float
    visited: int


def orbit(gear: GearModel, x1: float, x2: float, n_periods: int, *,
          steps_per_period: int = 200) -> Orbit:
    """Dense trajectory over ``n_periods`` mesh periods from ``(x1, x2)`` at ``t = 0``.

    Parameters
    ----------
    gear : GearModel
        The gear pair (its noise is ignored: ``F_s = 0``).
    x1, x2 : float
        Initial displacement (over half the backlash) and velocity.
    n_periods : int
        Number of mesh periods.
    steps_per_period : int
        RK4 steps per mesh period (>= 1), spread over the pieces between stiffness switches.

    Returns
    -------
    Orbit
        The states at every step end, ``n_periods * steps + 1`` of them (model time).
    """
    pieces = PeriodPieces.build(gear, steps_per_period)
    out = np.empty((int(n_periods) * int(pieces.n.sum()) + 1, 3))
    lo, hi, vis = _orbit_kernel(float(x1), float(x2), int(n_periods), *pieces.args(),
                                gear.params(), out)
    return Orbit(out[:, 0], out[:, 1], out[:, 2], float(lo), float(hi), int(vis))


@dataclass(frozen=True)
class Attractor:
    """A stable periodic orbit found on the Poincare section.

    ``points``: its ``period`` Poincare points (``(period, 2)``); ``multiplier``: largest
    modulus of the Floquet multipliers (eigenvalues of the Jacobian of the ``period``-fold
    Poincare map, central differences), < 1 for a stable orbit; ``fraction``: initial-PDF mass
    in its basin; ``fraction_error``: mass of the grid cells on its basin's boundary (a bound
    on the misassignment error of the cell-centre rule); ``n_initial``: grid points in the
    basin."""

    kind: str
    period: int
    q_min: float
    q_max: float
    points: np.ndarray
    orbit: Orbit
    multiplier: float
    fraction: float = 0.0
    fraction_error: float = 0.0
    n_initial: int = 0

    def summary(self) -> dict:
        """JSON-able summary (one entry of :meth:`BasinResult.report`).

        Returns
        -------
        dict
            Kind, period (mesh periods), ``q_min``/``q_max``/``x2_min``/``x2_max`` (model
            units), basin fraction and its error, the multiplier and the Poincare points.
        """
        return {
            "kind": self.kind, "period": self.period, "q_min": round(self.q_min, 6),
            "q_max": round(self.q_max, 6), "fraction": self.fraction,
            "fraction_error": self.fraction_error, "n_initial": self.n_initial,
            "x2_min": round(float(self.orbit.x2.min()), 6),
            "x2_max": round(float(self.orbit.x2.max()), 6),
            "multiplier": round(self.multiplier, 6),
            "poincare_points": np.round(self.points, 8).tolist(),
        }


@dataclass(frozen=True)
class BasinSettings:
    """Numerical settings of :func:`compute_basins` (times in mesh periods).

    A point counts as converged when its last ``n`` Poincare points repeat within
    ``poincare_tol`` (max norm, state units) for some ``n <= max_period``; it is then
    assigned to the attractor whose Poincare points lie within ``cluster_tol``."""

    steps_per_period: int = 200
    min_periods: int = 20
    max_periods: int = 400
    max_period: int = 8
    poincare_tol: float = 1e-8
    merge_tol: float = 1e-5
    cluster_tol: float = 1e-4
    fd_step: float = 1e-6

    def __post_init__(self):
        for key in ("steps_per_period", "min_periods", "max_periods", "max_period"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} = {getattr(self, key)}: must be >= 1")
        if self.min_periods > self.max_periods:
            raise ValueError(f"min_periods = {self.min_periods}: must not exceed max_periods")


@dataclass(frozen=True)
class BasinResult:
    """Basins on the grid of initial conditions ``x1`` (n1) x ``x2`` (n2) at ``t = 0``.

    ``labels[i1, i2]``: index into ``attractors`` or -1 (not converged / unstable orbit);
    ``weights[i1, i2]``: initial Gaussian mass of the cell centred on the node (exact, from
    the normal CDF); ``periods_used``: Poincare iterations each point needed."""

    gear: GearModel
    x1: np.ndarray
    x2: np.ndarray
    labels: np.ndarray
    weights: np.ndarray
    periods_used: np.ndarray
    attractors: list[Attractor]
    settings: BasinSettings
    initial_mean: tuple[float, float]
    initial_std: tuple[float, float]

    @property
    def unassigned_fraction(self) -> float:
        """Initial mass of the cells assigned to no attractor (label -1)."""
        return float(self.weights[self.labels < 0].sum())

    @property
    def outside_fraction(self) -> float:
        """Initial mass outside the grid's cells."""
        return float(max(0.0, 1.0 - self.weights.sum()))

    def report(self) -> dict:
        """JSON-able summary (the ``gearpi basins --json`` output).

        Returns
        -------
        dict
            The attractors, the unassigned and outside-grid fractions, the grid, the initial
            PDF, the model and the integration settings.
        """
        s, g = self.settings, self.gear
        return {
            "attractors": [a.summary() for a in self.attractors],
            "unassigned_fraction": self.unassigned_fraction,
            "outside_grid_fraction": self.outside_fraction,
            "grid": {name: {"min": float(ax[0]), "max": float(ax[-1]), "n": int(ax.size)}
                     for name, ax in (("x1", self.x1), ("x2", self.x2))},
            "initial": {"mean": list(self.initial_mean), "std": list(self.initial_std)},
            "model": {"zeta": g.zeta, "F_m": g.F_m, "F_ah": g.F_ah, "Omega_h": g.Omega_h,
                      "excitation": g.excitation, "t_p": g.t_p},
            "integration": {
                "scheme": "RK4, crossings of q = +-1 located, steps aligned with stiffness "
                          "switches; Poincare section t = k t_p",
                "steps_per_period": s.steps_per_period, "min_periods": s.min_periods,
                "max_periods": s.max_periods, "max_period_detected": s.max_period,
                "poincare_tol": s.poincare_tol, "cluster_tol": s.cluster_tol,
                "periods_used_max": int(self.periods_used.max()),
                "periods_used_mean": float(self.periods_used.mean()),
            },
        }


def _cell_weights(x1, x2, mean, std) -> np.ndarray:
    """Gaussian mass (eq. 20, independent components) of the cell around every node."""
    def axis_mass(x, m, s):
        h = x[1] - x[0]
        edges = np.concatenate([x - 0.5 * h, [x[-1] + 0.5 * h]])
        return np.diff(ndtr((edges - m) / s))

    return np.outer(axis_mass(x1, mean[0], std[0]), axis_mass(x2, mean[1], std[1]))


def _boundary_mask(labels: np.ndarray, a: int) -> np.ndarray:
    """Cells of basin ``a`` with a 4-neighbour outside it, and cells outside with one in it."""
    inside = labels == a
    edge = np.zeros_like(inside)
    for axis in (0, 1):
        d = np.diff(inside, axis=axis)
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        edge[tuple(lo)] |= d
        edge[tuple(hi)] |= d
    return edge


def _floquet(gear, point, period, steps, dx) -> float:
    """Spectral radius of the Jacobian of the ``period``-fold Poincare map (central
    differences of step ``dx``)."""
    p = np.asarray(point, dtype=float)
    pert = np.array([[dx, 0.0], [-dx, 0.0], [0.0, dx], [0.0, -dx]])
    m = poincare_map(gear, p[0] + pert[:, 0], p[1] + pert[:, 1], period,
                     steps_per_period=steps)
    img = np.stack([m["x1"], m["x2"]], axis=1)
    jac = np.stack([img[0] - img[1], img[2] - img[3]], axis=1) / (2 * dx)
    return float(np.max(np.abs(np.linalg.eigvals(jac))))


def _cluster(period, points, gear, s: BasinSettings):
    """Group converged points into attractors; returns ``(labels, attractors)``."""
    n_ic = period.size
    last = points[np.arange(n_ic), np.maximum(period - 1, 0)]
    labels = np.full(n_ic, -1)
    todo = period > 0
    found: list[Attractor] = []
    while todo.any():
        i = int(np.flatnonzero(todo)[0])
        n = int(period[i])
        cyc = points[i, :n]
        d = np.abs(last[:, None, :] - cyc[None, :, :]).max(axis=2).min(axis=1)
        member = todo & (period == n) & (d < s.cluster_tol)
        member[i] = True
        todo &= ~member
        orb = orbit(gear, cyc[0, 0], cyc[0, 1], n, steps_per_period=s.steps_per_period)
        mult = _floquet(gear, cyc[0], n, s.steps_per_period, s.fd_step)
        if mult >= 1.0:  # an unstable orbit caught by chance on its stable manifold
            continue
        labels[member] = len(found)
        kind = classify(orb.visited) if gear.backlash else "no_backlash"
        found.append(Attractor(kind, n, orb.q_min, orb.q_max, cyc.copy(),
                               orb, mult))
    return labels, found


def _ordered(labels, attractors):
    """Attractors sorted by kind then q_min (stable, readable order); labels remapped."""
    order = sorted(range(len(attractors)),
                   key=lambda a: (KINDS.index(attractors[a].kind), attractors[a].period,
                                  attractors[a].q_min))
    remap = np.full(len(attractors) + 1, -1)
    for new, old in enumerate(order):
        remap[old] = new
    return remap[labels], [attractors[a] for a in order]


def default_ic_axes(mean, std, n1: int, n2: int, span: float) -> tuple[np.ndarray, ...]:
    """IC grid nodes: ``mean +- span std`` of the initial PDF (``mean``, ``std``: of (x1, x2),
    eq. 20) on each axis.

    Parameters
    ----------
    mean, std : tuple of float
        Mean and standard deviations of the initial Gaussian PDF of (x1, x2), eq. (20)
        (model units).
    n1, n2 : int
        Nodes per axis (>= 2).
    span : float
        Half-width, in initial standard deviations (> 0).

    Returns
    -------
    x1 : numpy.ndarray
        The x1 nodes, shape ``(n1,)``.
    x2 : numpy.ndarray
        The x2 nodes, shape ``(n2,)``.

    Raises
    ------
    ValueError
        ``n1`` or ``n2`` < 2, or ``span`` <= 0.
    """
    for key, n in (("n1", n1), ("n2", n2)):
        if n < 2:
            raise ValueError(f"{key} = {n}: the IC grid needs at least 2 nodes per axis")
    if not span > 0:
        raise ValueError(f"span = {span}: must be > 0 (initial standard deviations)")
    (m1, m2), (s1, s2) = mean, std
    return (np.linspace(m1 - span * s1, m1 + span * s1, n1),
            np.linspace(m2 - span * s2, m2 + span * s2, n2))


def compute_basins(gear: GearModel, mean, std, n1: int = 61, n2: int = 41, *,
                   span: float = 4.0, settings: BasinSettings | None = None) -> BasinResult:
    """Attractors and basins of the noise-free ``gear`` (``F_s = 0``; paper section 5.1,
    Fig. 2b).

    Parameters
    ----------
    gear : GearModel
        The gear pair (its noise is ignored).
    mean, std : tuple of float
        Mean and standard deviations of the initial Gaussian PDF of (x1, x2), eq. (20)
        (``[initial]``; model units).
    n1, n2 : int
        Initial conditions per axis (>= 2), over ``mean +- span std`` at ``t = 0``; each cell
        carries its initial Gaussian mass.
    span : float
        Half-width of the grid of initial conditions, in initial standard deviations.
    settings : BasinSettings, optional
        The numerical settings.

    Returns
    -------
    BasinResult
        The attractors (ordered), the basin label of each initial condition (n1, n2) and the
        initial PDF's mass in each basin.

    Raises
    ------
    ValueError
        ``n1`` or ``n2`` < 2, or ``span`` <= 0.
    """
    s = settings or BasinSettings()
    x1, x2 = default_ic_axes(mean, std, n1, n2, span)
    g1, g2 = np.meshgrid(x1, x2, indexing="ij")
    n_ic = g1.size
    period = np.zeros(n_ic, dtype=np.int64)
    points = np.zeros((n_ic, s.max_period, 2))
    used = np.zeros(n_ic, dtype=np.int64)
    pieces = PeriodPieces.build(gear, s.steps_per_period)
    _attractor_kernel(g1.ravel().copy(), g2.ravel().copy(), *pieces.args(), gear.params(),
                      s.min_periods, s.max_periods, s.max_period, s.poincare_tol, s.merge_tol,
                      period, points, used)
    labels, found = _ordered(*_cluster(period, points, gear, s))
    labels = labels.reshape(g1.shape)
    w = _cell_weights(x1, x2, mean, std)
    attractors = [
        Attractor(a.kind, a.period, a.q_min, a.q_max, a.points, a.orbit, a.multiplier,
                  fraction=float(w[labels == k].sum()),
                  fraction_error=float(w[_boundary_mask(labels, k)].sum()),
                  n_initial=int((labels == k).sum()))
        for k, a in enumerate(found)
    ]
    return BasinResult(gear, x1, x2, labels, w, used.reshape(g1.shape), attractors, s,
                       tuple(mean), tuple(std))


def basin_report(gear: GearModel, mean, std, n1: int = 61, n2: int = 41, *, span: float = 4.0,
                 settings: BasinSettings | None = None) -> dict:
    """JSON-able report of :func:`compute_basins`: ``{"attractors": [{"kind", "period",
    "q_min", "q_max", "fraction", ...}], "unassigned_fraction", "outside_grid_fraction",
    "grid", "initial", "model", "integration"}``.

    Parameters
    ----------
    gear : GearModel
        The gear pair (its noise is ignored: ``F_s = 0``).
    mean, std : tuple of float
        Mean and standard deviations of the initial Gaussian PDF of (x1, x2), eq. (20)
        (model units).
    n1, n2 : int
        Initial conditions per axis (>= 2).
    span : float
        Half-width of the grid of initial conditions, in initial standard deviations.
    settings : BasinSettings, optional
        The numerical settings.

    Returns
    -------
    dict
        :meth:`BasinResult.report`.

    Raises
    ------
    ValueError
        ``n1`` or ``n2`` < 2, or ``span`` <= 0.
    """
    return compute_basins(gear, mean, std, n1, n2, span=span, settings=settings).report()


def format_report(report: dict) -> str:
    """The report of :func:`basin_report` as a readable text table.

    Parameters
    ----------
    report : dict
        A report of :func:`basin_report`.

    Returns
    -------
    str
        The table, lines joined by newlines.
    """
    m, g, it = report["model"], report["grid"], report["integration"]
    lines = [
        f"Deterministic attractors (noise off): zeta = {m['zeta']}, F_m = {m['F_m']}, "
        f"F_ah = {m['F_ah']}, Omega_h = {m['Omega_h']}, excitation = {m['excitation']}",
        "",
        f"  {'kind':<21} {'period':>6} {'q_min':>9} {'q_max':>9} {'|multiplier|':>12} "
        f"{'initial PDF in basin':>22}",
    ]
    for a in report["attractors"]:
        share = f"{100 * a['fraction']:6.2f} % +- {100 * a['fraction_error']:.2f}"
        lines.append(f"  {a['kind']:<21} {a['period']:>6} {a['q_min']:>9.4f} "
                     f"{a['q_max']:>9.4f} {a['multiplier']:>12.4f} {share:>22}")
    lines += [
        "",
        f"unassigned (no period <= {it['max_period_detected']} within {it['max_periods']} "
        f"periods): {100 * report['unassigned_fraction']:.2f} %;  outside the IC grid: "
        f"{100 * report['outside_grid_fraction']:.3f} %",
        f"IC grid {g['x1']['n']} x {g['x2']['n']}: q in [{g['x1']['min']:g}, "
        f"{g['x1']['max']:g}], dq/dt in [{g['x2']['min']:g}, {g['x2']['max']:g}] at t = 0; "
        f"+- is the mass of the basin's boundary cells (a bound on the grid error)",
        f"{it['scheme']}; {it['steps_per_period']} steps per period, converged after "
        f"{it['periods_used_mean']:.0f} periods on average (max {it['periods_used_max']})",
    ]
    return "\n".join(lines)


# -- the region the PDF can reach (default grid bounds) --------------------------------------
#: points on the initial PDF's ellipse (eq. 20) whose deterministic orbits bound the default grid
ENVELOPE_RING = 32
#: radius of that ellipse, in initial standard deviations (99.98 % of a 2D Gaussian inside)
ENVELOPE_STDS = 4.0


def envelope(gear: GearModel, mean, std, periods: float, *, steps_per_period: int = 100
             ) -> tuple[float, float, float, float]:
    """``(x1_min, x1_max, x2_min, x2_max)`` swept over ``periods`` mesh periods by the noise-free
    flow (eqs. 1-2 with ``F_s = 0``) from the centre of the initial PDF and
    :data:`ENVELOPE_RING` points on its ``ENVELOPE_STDS``-sigma ellipse. The flow contracts
    area (``exp(-2 zeta t)``), so these orbits bound the deterministic transport of the initial
    PDF's bulk onto its attractors; :func:`gearpi.grid.resolve_grid` adds the noise's spread.
    ``mean``, ``std``: of the initial PDF of (x1, x2), eq. (20).

    Parameters
    ----------
    gear : GearModel
        The gear pair (its noise is ignored: ``F_s = 0``).
    mean, std : tuple of float
        Mean and standard deviations of the initial Gaussian PDF of (x1, x2), eq. (20)
        (model units).
    periods : float
        The time span, in mesh periods (rounded up to whole periods).
    steps_per_period : int
        RK4 steps per mesh period.

    Returns
    -------
    tuple of float
        ``(x1_min, x1_max, x2_min, x2_max)``, model units.
    """
    m, s = mean, std
    a = 2.0 * math.pi * np.arange(ENVELOPE_RING) / ENVELOPE_RING
    x1 = np.concatenate([[m[0]], m[0] + ENVELOPE_STDS * s[0] * np.cos(a)])
    x2 = np.concatenate([[m[1]], m[1] + ENVELOPE_STDS * s[1] * np.sin(a)])
    n = max(1, math.ceil(periods - CEIL_SLACK))
    lo1, hi1, lo2, hi2 = np.inf, -np.inf, np.inf, -np.inf
    for u, v in zip(x1, x2, strict=True):
        o = orbit(gear, u, v, n, steps_per_period=steps_per_period)
        lo1, hi1 = min(lo1, o.q_min, o.x1.min()), max(hi1, o.q_max, o.x1.max())
        lo2, hi2 = min(lo2, o.x2.min()), max(hi2, o.x2.max())
    return float(lo1), float(hi1), float(lo2), float(hi2)
