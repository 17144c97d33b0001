"""First-passage reliability (issue 18): event definitions, survival, density and hazard.

The event of ``[first_passage]`` is detected on **the chain's state at the step ends**: the
first-passage time is

.. math::  T = \\min\\{t_k : x_1(t_k) \\in E\\},

``t_k`` the step times of the chain (:mod:`gearpi.model.sde`; ``t_0 = 0``), ``E`` the event
region of x1. PI and MCS apply this one rule: PI removes the density in ``E`` after every step
(:mod:`gearpi.pi.absorb`), MCS marks each path at the first step end in ``E``
(:mod:`gearpi.mcs.fp_kernels`). Why at the step ends: the chain is defined there (a step is
``Z(dt/2) X(dt) Z(dt/2)`` and ``Z`` does not move x1, so x1 at the step end is x1 after the
gear step, whatever the merged half steps); an interpolated crossing inside the step would
need each path's pair of states, which a density method does not have. A crossing and
re-crossing inside one step is missed by both alike (x1 is C^1, ``x1' = x2``: the missed
excursions are O(dt^2) in depth).

Events (``E`` and the arming condition):

- ``"below"``: ``x1 < level``; ``"above"``: ``x1 > level``; ``"back_impact"``: ``x1 < -1``;
- ``"contact_loss"``: x1 crossing 1 downwards: a path is *armed* at the first step end with
  ``x1 > 1`` (at once if it starts there) and the event is its first later step end with
  ``x1 <= 1``. PI carries one density and so supports it only when the initial PDF has
  (numerically) no mass at ``x1 <= 1`` (every path armed at t = 0).

A path that starts in ``E`` has ``T = 0``: ``S(0) = P(x_1(0) \\notin E)``.

Estimators on the step times ``t_k`` (``fp_time``), with ``S_k = P(T > t_k)``:

- survival ``S(t) = P(T > t)``;
- first-passage density ``f(t_k) = (S_{k-1} - S_k) / (t_k - t_{k-1})``, the step's
  ``-dS/dt`` (NaN at ``t_0``: the atom ``1 - S(0)`` is the attribute ``fp_initial``);
- hazard ``h(t_k) = f(t_k) / S_{k-1}``, the event rate among the survivors of the step's start
  (``h = f / S``).

MCS: ``S_k = 1 - D_k / n`` with ``D_k`` the paths whose event came at or before ``t_k`` (no
censoring: the Kaplan-Meier estimate is this fraction), bands the Wilson score interval at
:data:`CONFIDENCE` (binomial ``n``); hazard bands the Wilson interval of the step's ``d_k``
events among its ``r_k = n - D_{k-1}`` paths at risk, divided by the step.
"""

from __future__ import annotations

import math

import numpy as np

from .reliability import BACKSIDE_LEVEL, CONTACT_LEVEL

#: event codes of the kernels (0: no first-passage bookkeeping)
FP_NONE, FP_BELOW, FP_ABOVE, FP_CONTACT = 0, 1, 2, 3
#: two-sided confidence of the MCS bands
CONFIDENCE = 0.95
#: PI: initial mass at x1 <= 1 under which every path counts as armed for contact_loss
CONTACT_ARMED_TOL = 1e-9


def event_code(problem) -> tuple[int, float]:
    """``(code, level)`` of ``problem.first_passage`` (a :class:`~gearpi.problem.Problem`'s;
    ``(FP_NONE, nan)`` when absent).

    Parameters
    ----------
    problem : Problem
        The run; its ``first_passage`` (a ``[first_passage]`` table, or None) is read.

    Returns
    -------
    code : int
        :data:`FP_NONE`, :data:`FP_BELOW` (``"below"``, ``"back_impact"``),
        :data:`FP_ABOVE` (``"above"``) or :data:`FP_CONTACT` (``"contact_loss"``): the
        event code of the kernels.
    level : float
        The level of x1 (over half the backlash): the event's ``level``, -1 for
        ``"back_impact"``, 1 for ``"contact_loss"``; NaN without ``[first_passage]``.
    """
    fp = problem.first_passage
    if fp is None:
        return FP_NONE, math.nan
    if fp.event == "contact_loss":
        return FP_CONTACT, CONTACT_LEVEL
    if fp.event == "back_impact":
        return FP_BELOW, BACKSIDE_LEVEL
    return (FP_BELOW if fp.event == "below" else FP_ABOVE), float(fp.level)


def event_label(problem) -> str:
    """A one-line description of the event, e.g. ``"x1 < -1 (back_impact)"``.

    Parameters
    ----------
    problem : Problem
        The run, with a ``[first_passage]`` table (``problem.first_passage`` not None).

    Returns
    -------
    str
        The event region of x1 (over half the backlash) and the event's name, e.g.
        ``"x1 > 0.5 (above)"`` or ``"x1 crossing 1 downwards (contact_loss)"``.
    """
    code, a = event_code(problem)
    if code == FP_CONTACT:
        return f"x1 crossing {a:g} downwards (contact_loss)"
    return f"x1 {'<' if code == FP_BELOW else '>'} {a:g} ({problem.first_passage.event})"


def wilson_interval(k, n, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval of a binomial proportion ``k / n`` (arrays broadcast): bounds
    ``(c -+ w)`` with ``c = (p + z^2 / 2n) / (1 + z^2 / n)``,
    ``w = z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n)``, ``z`` the normal quantile
    of ``(1 + confidence) / 2``. NaN where ``n = 0``.

    Parameters
    ----------
    k : array_like
        Successes (counts, ``0 <= k <= n``).
    n : array_like
        Trials (counts; broadcast with ``k``).
    confidence : float, optional
        Two-sided confidence of the interval, in (0, 1).

    Returns
    -------
    lower : numpy.ndarray
        Lower bounds of the proportion (float, the broadcast shape of ``k`` and ``n``), in
        [0, 1]; exactly 0 where ``k <= 0``, NaN where ``n = 0``.
    upper : numpy.ndarray
        Upper bounds (same shape), in [0, 1]; exactly 1 where ``k >= n``, NaN where
        ``n = 0``.
    """
    from scipy.stats import norm

    k, n = np.asarray(k, dtype=float), np.asarray(n, dtype=float)
    z = float(norm.ppf(0.5 * (1.0 + confidence)))
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        d = 1.0 + z * z / n
        c = (p + z * z / (2 * n)) / d
        w = z * np.sqrt(np.maximum(p * (1 - p) / n + z * z / (4 * n * n), 0.0)) / d
    lo = np.where(k <= 0, 0.0, np.clip(c - w, 0.0, 1.0))  # exact ends (no rounding residue)
    hi = np.where(k >= n, 1.0, np.clip(c + w, 0.0, 1.0))
    return np.where(n > 0, lo, np.nan), np.where(n > 0, hi, np.nan)


def _density_hazard(times: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dt = np.diff(times)
    f = np.concatenate([[np.nan], (s[:-1] - s[1:]) / dt])
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.concatenate([[np.nan], f[1:] / s[:-1]])
    return f, h


_ATTRS = {
    "survival": ("P(T > t): no first passage by the step time", "1"),
    "first_passage_density": ("first-passage density -dS/dt over the step ending at fp_time, "
                              "per unit model time", "1"),
    "hazard": ("hazard f / S: event rate among the survivors of the step's start, per unit "
               "model time", "1"),
}


def _vars(times, s, extra: dict) -> tuple[dict, dict]:
    f, h = _density_hazard(times, s)
    out = {"survival": (("fp_time",), s), "first_passage_density": (("fp_time",), f),
           "hazard": (("fp_time",), h), **extra}
    return out, {"fp_time": np.asarray(times, dtype=float)}


def pi_survival(times, initial_absorbed: float, absorbed) -> tuple[dict, dict]:
    """PI's variables ``(data_vars, coords)`` over ``fp_time`` = (0, step times) (n + 1,):
    ``S_0 = 1 - initial_absorbed``, ``S_k = S_{k-1} - absorbed_k`` (the probability removed
    from the event region at step k, ``step_first_passage``). Probability lost through the
    grid's faces is not an event: it counts as surviving (``step_loss`` gives it).

    Parameters
    ----------
    times : array_like (n + 1,)
        ``fp_time``: 0, then the step times (model time, increasing).
    initial_absorbed : float
        Probability in the event region at t = 0 (removed before the first step):
        ``1 - S(0)``.
    absorbed : array_like (n,)
        Probability removed from the event region at each step (``step_first_passage``).

    Returns
    -------
    data_vars : dict
        ``name -> (("fp_time",), values (n + 1,))`` for ``survival`` (dimensionless),
        ``first_passage_density`` and ``hazard`` (per unit model time; NaN at ``t_0``).
    coords : dict
        ``{"fp_time": times}`` (float, (n + 1,), model time).
    """
    s = (1.0 - initial_absorbed) - np.concatenate([[0.0], np.cumsum(absorbed)])
    return _vars(times, s, {})


def mcs_survival(times, counts, n: int, confidence: float = CONFIDENCE) -> tuple[dict, dict]:
    """MCS's variables ``(data_vars, coords)`` over ``fp_time`` (n_steps + 1,) from
    ``counts[k]``, the paths whose first passage is at ``t_k`` (int, (n_steps + 1,)), of
    ``n`` paths: survival, density, hazard and their Wilson bands (module docstring).

    Parameters
    ----------
    times : array_like (n_steps + 1,)
        ``fp_time``: 0, then the step times (model time, increasing).
    counts : array_like of int (n_steps + 1,)
        Paths whose first passage is at each ``t_k`` (index 0: the paths that start in the
        event region).
    n : int
        Paths in all.
    confidence : float, optional
        Two-sided confidence of the Wilson bands.

    Returns
    -------
    data_vars : dict
        ``name -> (("fp_time",), values (n_steps + 1,))`` for ``survival``,
        ``survival_lower``, ``survival_upper`` (dimensionless), ``first_passage_density``,
        ``hazard``, ``hazard_lower``, ``hazard_upper`` (per unit model time; NaN at
        ``t_0``) and ``first_passage_count`` (int, the ``counts``).
    coords : dict
        ``{"fp_time": times}`` (float, (n_steps + 1,), model time).
    """
    counts = np.asarray(counts, dtype=np.int64)
    done = np.cumsum(counts)
    s = 1.0 - done / n
    s_lo, s_hi = wilson_interval(n - done, n, confidence)
    at_risk = n - np.concatenate([[0], done[:-1]])
    q_lo, q_hi = wilson_interval(counts, at_risk, confidence)
    dt = np.concatenate([[np.nan], np.diff(times)])
    extra = {"survival_lower": (("fp_time",), s_lo), "survival_upper": (("fp_time",), s_hi),
             "hazard_lower": (("fp_time",), q_lo / dt), "hazard_upper": (("fp_time",), q_hi / dt),
             "first_passage_count": (("fp_time",), counts)}
    return _vars(times, s, extra)


def add_to_result(ds, problem, data_vars: dict, coords: dict, initial: float):
    """Put the first-passage variables into the result ``ds`` (returned), with
    their attributes and ``fp_event``, ``fp_rule``, ``fp_initial`` (= 1 - S(0)),
    ``fp_mean_time``, ``fp_mean_time_stderr``, ``fp_tail_rate`` (:func:`mean_time_to_event`,
    model time; nan when the run is shorter than :data:`RATE_PERIODS` periods or ``S`` does
    not decay over them).

    Parameters
    ----------
    ds : xarray.Dataset
        The run's result.
    problem : Problem
        The run, with a ``[first_passage]`` table; its ``t_p`` (model time) sets the periods
        of the tail's rate.
    data_vars : dict
        ``name -> (dims, values)`` over ``fp_time``, with ``survival``
        (:func:`pi_survival`, :func:`mcs_survival`).
    coords : dict
        ``{"fp_time": times}`` (model time, (n + 1,)).
    initial : float
        Probability in the event region at t = 0 (``1 - S(0)``), the ``fp_initial``
        attribute.

    Returns
    -------
    xarray.Dataset
        ``ds`` with the coordinate ``fp_time``, the variables of ``data_vars`` (with
        ``long_name`` and ``units``) and the ``fp_*`` attributes (a new Dataset: ``ds``
        itself is not changed). ``fp_mean_time``, ``fp_mean_time_stderr`` are in model
        time, ``fp_tail_rate`` per unit model time.
    """
    ds = ds.assign_coords(coords)
    ds["fp_time"].attrs.update(long_name="step times of the first-passage variables (model "
                                         "time)", units="1")
    for name, (dims, values) in data_vars.items():
        ds[name] = (dims, np.asarray(values))
    for name, (long_name, units) in _ATTRS.items():
        ds[name].attrs.update(long_name=long_name, units=units)
    for name in ("survival_lower", "survival_upper", "hazard_lower", "hazard_upper"):
        if name in ds:
            ds[name].attrs.update(long_name=f"Wilson {CONFIDENCE:.0%} bound of "
                                            f"{name.split('_')[0]}")
    ds.attrs.update(fp_event=event_label(problem), fp_initial=float(initial),
                    fp_rule="event at the first step end with x1 in the event region")
    try:  # E[T] with the exponential tail of the last periods (nan if it cannot be formed)
        m = mean_time_to_event(coords["fp_time"], data_vars["survival"][1], problem.t_p)
    except ValueError:
        m = {"mean": math.nan, "stderr": math.nan, "rate": math.nan}
    ds.attrs.update(fp_mean_time=m["mean"], fp_mean_time_stderr=m["stderr"],
                    fp_tail_rate=m["rate"])
    return ds


#: mesh periods over which the tail's decay rate is averaged by :func:`mean_time_to_event`
RATE_PERIODS = 3
#: a survival decaying by less than this a period (relative) has no mean time (inf): below
#: what 1e6 MCS paths resolve in a period (one event in a million), and what PI's round-off
#: and face leaks give a settled survival (case C: 1e-9 a period)
RATE_FLOOR = 1e-6
#: periods in a row decaying by less than RATE_FLOOR that stop a stationary run (:func:`settled`)
SETTLED_PERIODS = 2


def settled(rates, t_p: float) -> bool:
    """Whether a stationary run's survival has settled: its last :data:`SETTLED_PERIODS`
    per-period decay rates all below :data:`RATE_FLOOR` a period (the event may never come:
    ``E[T] = inf``). The PI and MCS stationary drivers stop on it.

    Parameters
    ----------
    rates : sequence of float
        The per-period decay rates ``-ln(S_j / S_{j-1}) / t_p`` so far (per unit model time).
    t_p : float
        The mesh period (model time).

    Returns
    -------
    bool
        True once the last rates are all under the floor (False with fewer rates).
    """
    return (len(rates) >= SETTLED_PERIODS
            and max(rates[-SETTLED_PERIODS:]) * t_p < RATE_FLOOR)


def mean_time_to_event(times, survival, t_p: float, periods: int = RATE_PERIODS) -> dict:
    """Mean first-passage time ``E[T]`` with an exponential tail past the run's end.

    With ``S`` known on ``times`` up to ``T`` and the last ``periods`` mesh periods decaying
    by the per-period rates ``lambda_j = -ln(S(T - (j - 1) t_p) / S(T - j t_p)) / t_p``
    (``j = 1 .. periods``), the tail is taken as ``S(t) = S(T) exp(-lambda (t - T))`` with
    ``lambda`` their mean:

    .. math:: E[T] = \\sum_{k=1}^{n} S_{k-1} (t_k - t_{k-1})
              + \\frac{S_n\\, \\Delta t}{1 - e^{-\\lambda \\Delta t}} .

    ``T`` lives on the chain's step times (:mod:`gearpi.first_passage`), so the sum is
    ``E[min(T, t_n)]`` exactly (``P(T >= t_k) = S_{k-1}``; an atom at ``T = 0`` adds
    nothing), and the tail is the geometric one of steps ``Delta t`` (the last step) at the
    rate ``lambda`` (``S_n / lambda`` to ``O(lambda Delta t)``). Uncertainty of the tail
    term: the spread of the ``lambda_j``, ``s_lambda = std(lambda_j) / sqrt(periods)`` (0 for
    one period), so ``stderr = |d tail / d lambda| s_lambda`` (``~ S_n s_lambda /
    lambda^2``, delta method). It is the extrapolation's uncertainty only: it says whether
    the decay has settled, not the sampling error of an MCS survival.

    A survival that decays by less than :data:`RATE_FLOOR` of itself per period over the
    last ``periods`` (none at all, as an MCS run whose paths had no event there, or a
    plateau: the paper's case C stops having back-side impacts once the response has
    settled on an attractor) has no mean time: ``mean`` and ``tail`` are ``inf``, the
    ``stderr`` NaN.

    Parameters
    ----------
    times : array (n,)
        ``fp_time`` (model time, sorted, 0 first).
    survival : array (n,)
        ``S`` on ``times``.
    t_p : float
        The mesh period (model time).
    periods : int
        Periods over which the rate is taken (the run must cover ``periods`` of them).

    Returns
    -------
    dict
        ``mean`` (model time), ``stderr``, ``rate`` (``lambda``, per unit model time),
        ``rate_spread`` (``s_lambda``), ``integral`` (``E[min(T, t_n)]``), ``tail``.

    Raises
    ------
    ValueError
        The run is shorter than ``periods`` periods, or ``S`` is not positive and
        non-increasing over them.
    """
    t = np.asarray(times, dtype=float)
    s = np.asarray(survival, dtype=float)
    end = t[-1]
    if end < periods * t_p * (1.0 - 1e-9):
        raise ValueError(f"mean_time_to_event: the run ({end / t_p:.3g} t_p) is shorter than "
                         f"the {periods} periods of the rate")
    marks = end - t_p * np.arange(periods + 1)
    s_at = np.interp(marks, t, s)
    if np.any(s_at <= 0.0) or np.any(s_at[:-1] > s_at[1:]):
        raise ValueError("mean_time_to_event: the survival is not positive and "
                         f"non-increasing over the last {periods} periods")
    rates = -np.log(s_at[:-1] / s_at[1:]) / t_p
    lam = float(rates.mean())
    spread = float(rates.std(ddof=1) / math.sqrt(periods)) if periods > 1 else 0.0
    integral = float(np.sum(s[:-1] * np.diff(t)))
    if lam * t_p < RATE_FLOOR:  # the survival has settled: the event may never come
        return {"mean": math.inf, "stderr": math.nan, "rate": lam, "rate_spread": spread,
                "integral": integral, "tail": math.inf}
    dt = float(t[-1] - t[-2])
    tail = float(s[-1] * dt / -math.expm1(-lam * dt))
    # d tail / d lambda = -tail^2 e^{-lam dt} / S_n, i.e. S_n / lambda^2 as dt -> 0
    return {"mean": integral + tail, "stderr": float(tail**2 * math.exp(-lam * dt) / s[-1]
                                                     * spread), "rate": lam,
            "rate_spread": spread, "integral": integral, "tail": tail}


def mean_time_stderr(attrs) -> float:
    """The standard error of a result's ``fp_mean_time``: the tail rate's spread
    (``fp_mean_time_stderr``) and, for MCS, the sampling error
    (``fp_mean_time_sampling_stderr``, :func:`mean_time_sampling_stderr`) in quadrature
    (conservative: for MCS the spread is mostly the same sampling noise).

    Parameters
    ----------
    attrs : mapping
        A result's attributes (``ds.attrs``).

    Returns
    -------
    float
        The standard error (model time); NaN where the result has no mean time.
    """
    return float(np.hypot(attrs.get("fp_mean_time_stderr", math.nan),
                          attrs.get("fp_mean_time_sampling_stderr", 0.0)))


def mean_time_sampling_stderr(times, counts, n: int, t_p: float,
                              periods: int = RATE_PERIODS) -> float:
    """MCS: the sampling standard error of :func:`mean_time_to_event`'s ``mean`` from the
    paths' first-passage counts ``counts`` (per step index of ``times``, of ``n`` paths).

    The estimate is a smooth function of the fractions of paths with their event at each
    step and of the survivors, so its variance is that of its influence function over the
    paths (the delta method, exact to first order in ``1 / n``): a path whose event came at
    ``t_j`` moves the estimate by ``g_j = sum_{k < j} G_k`` per unit fraction, a survivor by
    ``sum_k G_k``, with ``G_k = d E[T] / d S_k``: ``t_{k+1} - t_k`` from the sum, plus at
    ``S_n`` the tail's ``tau = tail / S_n`` (the residual mean time of a survivor), plus the
    tail rate's terms. That rate, the mean of the last ``periods`` rates, is ``lambda =
    -ln(S_n / S_w) / (periods t_p)`` (``S_w`` at ``t_n - periods t_p``, interpolated), so
    ``S_n`` and ``S_w`` move it, and the tail by ``d tail / d lambda = -tail^2 e^{-lambda
    dt} / S_n`` per unit rate. Then ``var = (sum_c p_c g_c^2 - (sum_c p_c g_c)^2) / (n - 1)``.

    With ``tau`` held fixed (the tail's rate taken as known) this is ``sqrt(var(Y) / n)`` of
    ``Y = min(T, t_n) + 1{T > t_n} tau``; the rate's part is what a short window costs: 1e6
    paths of case A at 158 t_p (``S_n`` = 0.11, rate 0.0022 a period, 3 periods, ~730
    events) have a tail of ~50 t_p known to 3.7 %. The spread of the last rates
    (``fp_mean_time_stderr``, three of them) estimates that noise too loosely to stand for
    it (a chi-square of two degrees of freedom: half or double the noise one time in five).
    NaN where the mean time is (a run too short, a survival that does not decay).

    Parameters
    ----------
    times : array (m,)
        ``fp_time`` (model time, 0 first).
    counts : array (m,)
        Paths whose first passage is at each step index (``first_passage_count``).
    n : int
        Paths in all.
    t_p : float
        The mesh period (model time).
    periods : int
        As :func:`mean_time_to_event`.

    Returns
    -------
    float
        The standard error (model time).
    """
    t = np.asarray(times, dtype=float)
    c = np.asarray(counts, dtype=float)
    s = 1.0 - np.cumsum(c) / n
    try:
        m = mean_time_to_event(t, s, t_p, periods)
    except ValueError:
        return math.nan
    if not math.isfinite(m["mean"]):  # a settled survival: no mean time, no error of it
        return math.nan
    grad = np.zeros(t.size)  # G_k = d E[T] / d S_k
    grad[:-1] = np.diff(t)
    window = periods * t_p
    d_tail = -m["tail"] ** 2 * math.exp(-m["rate"] * (t[-1] - t[-2])) / s[-1]
    grad[-1] += m["tail"] / s[-1] - d_tail / (s[-1] * window)
    t_w = t[-1] - window
    i = int(np.clip(np.searchsorted(t, t_w, side="right") - 1, 0, t.size - 2))
    a = (t_w - t[i]) / (t[i + 1] - t[i])
    s_w = (1.0 - a) * s[i] + a * s[i + 1]
    grad[i] += (1.0 - a) * d_tail / (s_w * window)
    grad[i + 1] += a * d_tail / (s_w * window)
    g = np.concatenate([[0.0], np.cumsum(grad)])  # g[j] = sum_{k < j} G_k
    p, p_alive = c / n, 1.0 - c.sum() / n
    first = float((p * g[:-1]).sum() + p_alive * g[-1])
    var = float((p * g[:-1] ** 2).sum() + p_alive * g[-1] ** 2) - first**2
    return float(math.sqrt(max(var, 0.0) / max(n - 1, 1)))
