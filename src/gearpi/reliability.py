"""Reliability measures from a response PDF (issue 7): regimes, exceedance, crossing rates.

All functions work on the result Datasets of docs/results.md (or on their arrays) and are
vectorised over time and levels. ``x1 = q`` is the transmission error in units of half the
backlash, so the three contact regimes of the backlash law, eq. (2), are

* ``x1 > 1``: drive-side **contact** (teeth in mesh, ``f = q - 1``);
* ``-1 <= x1 <= 1``: **no contact** (inside the backlash, ``f = 0``);
* ``x1 < -1``: **back-side** contact (impact on the rear flank, ``f = q + 1``).

``P(contact loss) = P(x1 < 1)`` (no contact or back side), ``P(back-side impact) =
P(x1 < -1)``. A contact-loss *event* is the teeth separating: ``x1`` passing ``1``
**downwards** (from contact into the backlash), so its rate is the down-crossing rate
``nu-(1, t)``; the re-engagement (impact on the drive flank) is the up-crossing of ``1``.

**How a gridded PDF is integrated.** Each measure is the exact integral of one piecewise
polynomial density that matches the method's own normalisation:

* ``rule = "trapezoid"`` (PI, exact: PDF values at the nodes): the density is the linear
  interpolant between nodes, so its total is the trapezoid rule of ``mass``;
* ``rule = "histogram"`` (MCS: densities of bins centred on the nodes, edges half a spacing
  outside the outer nodes): the density is constant on each bin, its total the rectangle rule.

The default rule follows ``ds.attrs["method"]`` (``"mcs"`` -> histogram). **PI's exceedance**
(the ``exceedance`` variable of a PI result) is integrated with ``rule = "spline"`` instead
(:data:`TAIL_RULE`): the density between nodes is the quintic interpolating spline of the
node values, integrated exactly from the grid's upper end down to the level, so a tail of
1e-8 keeps its relative accuracy. The piecewise-linear interpolant overestimates a tail
``P(X > a)`` of a Gaussian by ``h^2 z^2 / (12 sigma^2)`` relative (``z = (a - mu) /
sigma``; the default grid of the linear model at 10 t_p, ``h / sigma = 0.2``: +3 % at 1e-3,
+10 % at 1e-8), the quintic spline by 2e-5 at 1e-8 (docs/first-passage.md, tails). Probabilities are
absolute (mass that left the grid is in none of them, so the regimes sum to the mass);
quantiles and moments are conditional on the grid (normalised by the mass).

Units: ``x1, x2`` dimensionless (docs/model.md); rates per unit of model time
(``t_p = 2 pi / Omega_h``).

**Counted by MCS** (``*_counted`` variables of an MCS result, made in the numba kernels,
:func:`gearpi.mcs.solve.counted_measures`): the same quantities from the paths, not from the
histogram. ``p_regime_counted``, ``p_contact_loss_counted``, ``p_backside_impact_counted``
and ``exceedance_counted(time, level_counted)`` (levels: the x1 nodes) are fractions of all
``n_samples`` paths at the save time (inside the grid or not), binomial with standard error
``sqrt(p (1 - p) / n)``. Crossings are counted along every path at every step (``x_prev <= a
< x_new``: up; ``x_new <= a < x_prev``: down) over the window ``(t_0, t_s]``,
``t_0 = crossing_window_start`` the step time nearest to ``t_s - t_p`` (0 if earlier), so
``upcrossing_rate_counted`` etc. are **time averages over about one mesh period**,

    nu+_counted(a, t_s) = C+_a / (n (t_s - t_0))  ->  1/(t_s - t_0) int_{t_0}^{t_s} nu+(a, t) dt,

not Rice's instantaneous ``nu+(a, t_s)`` above. The period average is what has a limit at a
periodic steady state (``[time] end = "stationary"``, where the last window is exactly the
final period); to compare with a PDF-based result, integrate its rates over the window
(:func:`events_per_period` for the last period, from saves covering it). ``*_stderr``: batch
means over the chunks. ``contact_loss_per_period_counted = t_p contact_loss_rate_counted``:
the expected contact-loss events per mesh period, averaged over the window.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from scipy.special import ndtr

#: quantile levels of x1 stored by :func:`add_reliability`
QUANTILES = (0.01, 0.5, 0.99)
#: regime names, in the order of :func:`regime_probabilities`
REGIMES = ("back_side", "no_contact", "contact")
#: backlash boundaries in x1 (half-backlash units)
CONTACT_LEVEL, BACKSIDE_LEVEL = 1.0, -1.0
RULES = ("trapezoid", "histogram")
#: PI's rule for tail probabilities: the node values' quintic interpolating spline
TAIL_RULE = "spline"
#: degree of that spline (quintic: PI's own default interpolant, ``[pi] spline_order``)
TAIL_SPLINE_DEGREE = 5


# -- piecewise-linear densities on a uniform axis -------------------------------------------
def segments(nodes, rule: str) -> tuple[np.ndarray, np.ndarray]:
    """Left ends ``a`` and right ends ``b`` of the pieces of the density on ``nodes``: between
    nodes (trapezoid, ``n - 1`` pieces) or bins centred on the nodes (histogram, ``n``
    pieces).

    Parameters
    ----------
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    rule : {"trapezoid", "histogram"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    a : numpy.ndarray
        (n_seg,): the left ends.
    b : numpy.ndarray
        (n_seg,): the right ends.

    Raises
    ------
    ValueError
        An unknown ``rule``.
    """
    x = np.asarray(nodes, dtype=float)
    if rule == "trapezoid":
        return x[:-1], x[1:]
    if rule == "histogram":
        h = x[1] - x[0]
        return x - 0.5 * h, x + 0.5 * h
    raise ValueError(f"rule = {rule!r}: allowed: {', '.join(RULES)}")


def _ends(pdf, rule: str) -> tuple[np.ndarray, np.ndarray]:
    """Density at the left and right end of every piece, (..., n_seg) each."""
    p = np.asarray(pdf, dtype=float)
    return (p[..., :-1], p[..., 1:]) if rule == "trapezoid" else (p, p)


def piece_moment(a, b, pl, pr, lo, hi, power: int) -> np.ndarray:
    """``sum_k int_{max(a_k, lo)}^{min(b_k, hi)} x^power p_k(x) dx`` for the pieces ``k``
    (last axis) of a density linear on each piece, ``p_k(a_k) = pl_k``, ``p_k(b_k) = pr_k``.

    Exact: ``p_k(x) = c0 + c1 x`` has the antiderivative ``c0 x^(n+1)/(n+1) + c1
    x^(n+2)/(n+2)`` of ``x^n p_k``. ``lo, hi`` broadcast against the leading axes
    (``lo, hi`` shaped (..., 1) give one bound per row).

    Parameters
    ----------
    a, b : numpy.ndarray
        (n_seg,): the pieces' left and right ends (:func:`segments`).
    pl, pr : numpy.ndarray
        (..., n_seg): the density at the left and right end of each piece.
    lo, hi : float or array_like
        The integration bounds (infinite allowed), broadcast against ``pl``.
    power : int
        ``n``, the power of ``x``.

    Returns
    -------
    numpy.ndarray
        (...): the sum over the pieces.
    """
    c1 = (pr - pl) / (b - a)
    c0 = pl - c1 * a
    x0 = np.clip(np.asarray(lo, dtype=float), a, b)
    x1 = np.clip(np.asarray(hi, dtype=float), a, b)
    x1 = np.maximum(x1, x0)
    n = power
    prim = (c0 * (x1 ** (n + 1) - x0 ** (n + 1)) / (n + 1)
            + c1 * (x1 ** (n + 2) - x0 ** (n + 2)) / (n + 2))
    return prim.sum(axis=-1)


def spline_tail(pdf, nodes, levels, upper: bool) -> np.ndarray:
    """Tail integrals of the quintic interpolating spline ``s`` of the node values
    (:data:`TAIL_RULE`): ``int_level^{x_max} s(x) dx`` (``upper``) or ``int_{x_min}^level
    s(x) dx``, levels clipped to the grid.

    ``s`` is ``scipy.interpolate.make_interp_spline`` of degree :data:`TAIL_SPLINE_DEGREE`
    (not-a-knot ends) and each tail is accumulated from its own end of the grid, so a tail
    of 1e-12 is not the difference of two numbers near the total mass. Over the whole grid
    ``int s`` is the trapezoid mass up to the node values at the ends. Error for a smooth
    density: ``O(h^6 p^(6))``; in a Gaussian tail, relative ``~ C (z h / sigma)^6``
    (measured 2.1e-5 at ``P = 1e-8``, ``h / sigma = 0.196``). The spline of non-negative
    node values can dip below zero between them, so the result is clipped at 0 (it is
    otherwise not guaranteed non-increasing in the level).

    Parameters
    ----------
    pdf : array_like
        (..., n): the node values.
    nodes : array_like
        (n,): uniform x1 nodes (half-backlash units), n >= 6.
    levels : array_like
        (m,): the levels (x1).
    upper : bool
        The upper tail (``int_level^{x_max}``), else the lower one.

    Returns
    -------
    numpy.ndarray
        (..., m), >= 0.

    Raises
    ------
    ValueError
        Fewer than 6 nodes.
    """
    from scipy.interpolate import make_interp_spline

    x = np.asarray(nodes, dtype=float)
    if x.size <= TAIL_SPLINE_DEGREE:
        raise ValueError(f"the spline tail rule needs at least {TAIL_SPLINE_DEGREE + 1} "
                         f"nodes, not {x.size}")
    p = np.asarray(pdf, dtype=float)
    lv = np.clip(np.asarray(levels, dtype=float), x[0], x[-1])
    if upper:  # u = -x runs from the upper end: the antiderivative starts there
        x, p, lv = -x[::-1], p[..., ::-1], -lv
    spl = make_interp_spline(x, p, k=TAIL_SPLINE_DEGREE, axis=-1).antiderivative()
    return np.maximum(spl(lv) - spl(x[0])[..., None], 0.0)


def cdf(pdf, nodes, levels, rule: str = "trapezoid") -> np.ndarray:
    """``P(X < level)`` = ``int_{grid start}^{level} p(x) dx`` of the density on ``nodes``.

    At a level past the grid's end it is the mass on the grid. ``rule = "spline"``:
    :func:`spline_tail`.

    Parameters
    ----------
    pdf : array_like
        (..., n): the density at the nodes (PI's node values or MCS's bin densities).
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    levels : array_like
        (m,): the levels (x1).
    rule : {"trapezoid", "histogram", "spline"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    numpy.ndarray
        (..., m).
    """
    if rule == TAIL_RULE:
        return spline_tail(pdf, nodes, levels, upper=False)
    a, b = segments(nodes, rule)
    pl, pr = _ends(pdf, rule)
    lv = np.asarray(levels, dtype=float)
    return piece_moment(a, b, pl[..., None, :], pr[..., None, :], -np.inf, lv[:, None], 0)


def total_mass(pdf, nodes, rule: str = "trapezoid") -> np.ndarray:
    """The integral of the density on its grid.

    Parameters
    ----------
    pdf : array_like
        (..., n): the density at the nodes (PI's node values or MCS's bin densities).
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    rule : {"trapezoid", "histogram"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    numpy.ndarray
        (...).
    """
    a, b = segments(nodes, rule)
    pl, pr = _ends(pdf, rule)
    return piece_moment(a, b, pl, pr, -np.inf, np.inf, 0)


def moments(pdf, nodes, rule: str = "trapezoid") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, standard deviation and RMS ``sqrt(E[X^2])`` conditional on the grid:
    ``E[X^n] = int x^n p dx / int p dx`` (exact for the piecewise-linear density).

    Parameters
    ----------
    pdf : array_like
        (..., n): the density at the nodes (PI's node values or MCS's bin densities).
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    rule : {"trapezoid", "histogram"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    mean : numpy.ndarray
        (...): the mean (x1, half-backlash units); NaN where there is no mass on the grid.
    std : numpy.ndarray
        (...): the standard deviation.
    rms : numpy.ndarray
        (...): the RMS.
    """
    a, b = segments(nodes, rule)
    pl, pr = _ends(pdf, rule)
    m0, m1, m2 = (piece_moment(a, b, pl, pr, -np.inf, np.inf, n) for n in (0, 1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):  # no mass on the grid: NaN
        mean = m1 / m0
        second = m2 / m0
    return mean, np.sqrt(np.maximum(second - mean**2, 0.0)), np.sqrt(second)


def quantiles(pdf, nodes, probs, rule: str = "trapezoid") -> np.ndarray:
    """Levels ``x_q`` with ``P(X < x_q) = q * mass`` (quantiles conditional on the grid).

    ``pdf``: (..., n); ``probs``: (m,) in (0, 1); returns (..., m). Inverts the exact CDF: on
    a piece with ``p(a + s) = pl + (pr - pl) s / w`` the CDF is ``C + pl s + (pr - pl)
    s^2 / (2 w)``, solved for ``s`` in the cancellation-free form ``s = 2 r / (pl +
    sqrt(pl^2 + 2 (pr - pl) r / w))``.

    Parameters
    ----------
    pdf : array_like
        (..., n): the density at the nodes (PI's node values or MCS's bin densities).
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    probs : array_like
        (m,): the probability levels ``q``, in (0, 1).
    rule : {"trapezoid", "histogram"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    numpy.ndarray
        (..., m): the levels ``x_q`` (x1, half-backlash units).
    """
    a, b = segments(nodes, rule)
    pl, pr = _ends(pdf, rule)
    w = b - a
    piece = 0.5 * (pl + pr) * w
    cum = np.concatenate([np.zeros(piece.shape[:-1] + (1,)), np.cumsum(piece, axis=-1)], -1)
    target = np.asarray(probs, dtype=float) * cum[..., -1:]  # (..., m)
    k = (cum[..., None, :-1] <= target[..., :, None]).sum(axis=-1) - 1
    k = np.clip(k, 0, a.size - 1)
    take = lambda arr: np.take_along_axis(arr, k, axis=-1)  # noqa: E731
    p0, p1, c = take(pl), take(pr), take(cum[..., :-1])
    wk = w[k]
    r = np.maximum(target - c, 0.0)
    disc = np.sqrt(np.maximum(p0**2 + 2.0 * (p1 - p0) * r / wk, 0.0))
    den = p0 + disc
    s = np.where(den > 0, 2.0 * r / np.where(den > 0, den, 1.0), 0.0)
    return a[k] + np.clip(s, 0.0, wk)


def exceedance(pdf, nodes, levels, rule: str = "trapezoid") -> np.ndarray:
    """``P(X > level)`` = mass on the grid above ``level``, (..., m); non-increasing in the
    level for a non-negative density (``"trapezoid"``, ``"histogram"``). ``rule =
    "spline"``: the tail of the node values' quintic spline, integrated from the grid's
    upper end (:func:`spline_tail`; relative accuracy kept down to 1e-8 and below).

    Parameters
    ----------
    pdf : array_like
        (..., n): the density at the nodes (PI's node values or MCS's bin densities).
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    levels : array_like
        (m,): the levels (x1).
    rule : {"trapezoid", "histogram", "spline"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    numpy.ndarray
        (..., m).
    """
    if rule == TAIL_RULE:
        return spline_tail(pdf, nodes, levels, upper=True)
    return total_mass(pdf, nodes, rule)[..., None] - cdf(pdf, nodes, levels, rule)


def regime_probabilities(pdf, nodes, rule: str = "trapezoid") -> np.ndarray:
    """``(P(x1 < -1), P(-1 <= x1 <= 1), P(x1 > 1))`` (back side, no contact, contact) on the
    last axis; they sum to the mass on the grid (regimes: eq. (2)).

    Parameters
    ----------
    pdf : array_like
        (..., n): the density at the nodes (PI's node values or MCS's bin densities).
    nodes : array_like
        (n,): the uniform x1 nodes (half-backlash units).
    rule : {"trapezoid", "histogram"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    numpy.ndarray
        (..., 3), in the order of :data:`REGIMES`.
    """
    c = cdf(pdf, nodes, [BACKSIDE_LEVEL, CONTACT_LEVEL], rule)
    mass = total_mass(pdf, nodes, rule)
    return np.stack([c[..., 0], c[..., 1] - c[..., 0], mass - c[..., 1]], axis=-1)


# -- crossing rates (Rice) ------------------------------------------------------------------
def crossing_rates(joint, x1, x2, levels, rule: str = "trapezoid"
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Mean up- and down-crossing rates of ``x1`` through ``levels`` (Rice 1945):

        nu+(a, t) = int_0^inf v p(a, v, t) dv,      nu-(a, t) = int_-inf^0 |v| p(a, v, t) dv,

    ``v = x2 = dx1/dt``. ``joint``: p(x1, x2), (..., n1, n2); returns two (..., m) arrays in
    crossings per unit model time. ``p(a, v)`` is interpolated linearly between the x1
    nodes (both rules, see :func:`_section`); along ``v`` the integral is exact for the
    rule's piecewise-linear (or constant) density, split at ``v = 0``.
    Levels outside the grid give 0.

    Parameters
    ----------
    joint : array_like
        (..., n1, n2): the joint PDF ``p(x1, x2)`` at the nodes.
    x1, x2 : array_like
        (n1,), (n2,): the uniform nodes (model units).
    levels : array_like
        (m,): the levels ``a`` (x1).
    rule : {"trapezoid", "histogram"}, optional
        How the density between the nodes is taken (module docstring).

    Returns
    -------
    up : numpy.ndarray
        (..., m): ``nu+`` (crossings per unit model time).
    down : numpy.ndarray
        (..., m): ``nu-`` (crossings per unit model time).
    """
    p_a = _section(np.asarray(joint, dtype=float), x1, np.asarray(levels, dtype=float), rule)
    a, b = segments(x2, rule)
    pl, pr = _ends(p_a, rule)
    up = piece_moment(a, b, pl, pr, 0.0, np.inf, 1)
    down = 0.0 - piece_moment(a, b, pl, pr, -np.inf, 0.0, 1)  # 0.0 - x, not -x: no -0.0
    return up, down


def _section(joint, x1, levels, rule: str) -> np.ndarray:
    """``p(a, x2)`` at every level: (..., m, n2) from (..., n1, n2); linear between the nodes
    for both rules (a bin's mean density is its centre's value to O(h^2), so this is second
    order also for histograms, where the bin holding ``a`` would be first order), constant
    out to the outer bin edges (histogram), zero outside."""
    x = np.asarray(x1, dtype=float)
    lo, hi = segments(x, rule)
    k = np.clip(np.searchsorted(x, levels, side="right") - 1, 0, x.size - 2)
    s = np.clip((levels - x[k]) / (x[k + 1] - x[k]), 0.0, 1.0)[:, None]
    out = (1.0 - s) * joint[..., k, :] + s * joint[..., k + 1, :]
    inside = (levels >= lo[0]) & (levels <= hi[-1])
    return np.where(inside[:, None], out, 0.0)


def gaussian_crossing_rates(mean, cov, levels) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form up/down-crossing rates of a Gaussian ``(x, v = dx/dt)`` at one instant.

    With means ``(m_x, m_v)``, standard deviations ``(s_x, s_v)`` and correlation ``rho``,
    ``p(a, v) = phi_x(a) N(v; mu, sigma^2)`` with the conditional moments
    ``mu = m_v + rho s_v (a - m_x) / s_x``, ``sigma = s_v sqrt(1 - rho^2)``. From
    ``int_0^inf v N(v; mu, sigma^2) dv = sigma phi(mu/sigma) + mu Phi(mu/sigma)``:

        nu+(a) = phi_x(a) [sigma phi(mu/sigma) + mu Phi(mu/sigma)]
        nu-(a) = phi_x(a) [sigma phi(mu/sigma) - mu Phi(-mu/sigma)]

    (``phi, Phi``: standard normal PDF and CDF), so ``nu+ - nu- = phi_x(a) mu`` =
    ``d/dt P(x > a)``. For a stationary zero-mean process (``rho = 0``) it reduces to
    Rice's ``nu+(a) = (s_v / (2 pi s_x)) exp(-a^2 / (2 s_x^2))``. References: S. O. Rice,
    "Mathematical analysis of random noise", Bell Syst. Tech. J. 24 (1945) 46-156, section
    3.3; the non-stationary correlated case e.g. Y. K. Lin, "Probabilistic Theory of
    Structural Dynamics" (McGraw-Hill 1967), section 9.2.

    Parameters
    ----------
    mean : array_like
        (2,): ``(m_x, m_v)`` (model units).
    cov : array_like
        (2, 2): the covariance of ``(x, v)``.
    levels : array_like
        (m,): the levels ``a``.

    Returns
    -------
    up : numpy.ndarray
        (m,): ``nu+(a)`` (crossings per unit model time).
    down : numpy.ndarray
        (m,): ``nu-(a)`` (crossings per unit model time).
    """
    mx, mv = (float(v) for v in mean)
    sx, sv = math.sqrt(cov[0][0]), math.sqrt(cov[1][1])
    rho = cov[0][1] / (sx * sv)
    a = np.asarray(levels, dtype=float)
    phi_x = np.exp(-0.5 * ((a - mx) / sx) ** 2) / (math.sqrt(2 * math.pi) * sx)
    mu = mv + rho * sv * (a - mx) / sx
    sig = sv * math.sqrt(max(1.0 - rho**2, 0.0))
    z = mu / sig
    phi_z = np.exp(-0.5 * z**2) / math.sqrt(2 * math.pi)
    return phi_x * (sig * phi_z + mu * ndtr(z)), phi_x * (sig * phi_z - mu * ndtr(-z))


# -- on result Datasets ---------------------------------------------------------------------
def default_rule(ds: xr.Dataset) -> str:
    """``"histogram"`` for MCS results (bins centred on the nodes), else ``"trapezoid"``.

    Parameters
    ----------
    ds : xarray.Dataset
        A result (its ``method`` attribute).

    Returns
    -------
    str
        The rule.
    """
    return "histogram" if ds.attrs.get("method") == "mcs" else "trapezoid"


def tail_rule(rule: str, n: int = TAIL_SPLINE_DEGREE + 1) -> str:
    """The rule of the exceedance for a result integrated with ``rule`` on ``n`` x1 nodes:
    PI's node values (``"trapezoid"``) -> :data:`TAIL_RULE` (the trapezoid rule on fewer
    nodes than the spline needs); a histogram stays a histogram.

    Parameters
    ----------
    rule : {"trapezoid", "histogram"}
        The result's rule.
    n : int, optional
        Number of x1 nodes.

    Returns
    -------
    str
        The exceedance's rule.
    """
    return TAIL_RULE if rule == "trapezoid" and n > TAIL_SPLINE_DEGREE else rule


def _x1(ds, rule):
    return ds["pdf_x1"].transpose("time", "x1").values, ds["x1"].values, rule or default_rule(ds)


def p_contact_loss(ds: xr.Dataset, rule: str | None = None) -> np.ndarray:
    """``P(x1 < 1)``: teeth out of drive-side contact.

    Parameters
    ----------
    ds : xarray.Dataset
        A result (docs/results.md) with ``pdf_x1`` over ``(time, x1)``.
    rule : {"trapezoid", "histogram"}, optional
        Default: :func:`default_rule` of ``ds``.

    Returns
    -------
    numpy.ndarray
        (time,).
    """
    p, x, r = _x1(ds, rule)
    return cdf(p, x, [CONTACT_LEVEL], r)[:, 0]


def p_backside_impact(ds: xr.Dataset, rule: str | None = None) -> np.ndarray:
    """``P(x1 < -1)``: back-side contact.

    Parameters
    ----------
    ds : xarray.Dataset
        A result (docs/results.md) with ``pdf_x1`` over ``(time, x1)``.
    rule : {"trapezoid", "histogram"}, optional
        Default: :func:`default_rule` of ``ds``.

    Returns
    -------
    numpy.ndarray
        (time,).
    """
    p, x, r = _x1(ds, rule)
    return cdf(p, x, [BACKSIDE_LEVEL], r)[:, 0]


def reliability_arrays(ds: xr.Dataset, levels=None, rule: str | None = None) -> dict:
    """Every measure of :func:`add_reliability` as ``name -> (dims, values)``.

    Parameters
    ----------
    ds : xarray.Dataset
        A result (docs/results.md) with ``pdf_x1`` and ``pdf_x1_x2`` over ``time``.
    levels : array_like, optional
        (m,): the levels of the exceedance and the crossing rates (x1); default the x1
        nodes.
    rule : {"trapezoid", "histogram"}, optional
        Default: :func:`default_rule` of ``ds``.

    Returns
    -------
    dict
        Name -> ``(dims, values)``, the variables of :func:`add_reliability`.
    """
    p, x, r = _x1(ds, rule)
    levels = x if levels is None else np.asarray(levels, dtype=float)
    joint = ds["pdf_x1_x2"].transpose("time", "x1", "x2").values
    up, down = crossing_rates(joint, x, ds["x2"].values, levels, r)
    _, loss = crossing_rates(joint, x, ds["x2"].values, [CONTACT_LEVEL], r)
    mean, std, rms = moments(p, x, r)
    t_p = float(ds.attrs.get("t_p", np.nan))
    return {
        "p_contact_loss": (("time",), cdf(p, x, [CONTACT_LEVEL], r)[:, 0]),
        "p_backside_impact": (("time",), cdf(p, x, [BACKSIDE_LEVEL], r)[:, 0]),
        "p_regime": (("time", "regime"), regime_probabilities(p, x, r)),
        # PI's node values: their spline keeps the tail's relative accuracy (module docstring)
        "exceedance": (("time", "level"), exceedance(p, x, levels, tail_rule(r, x.size))),
        "upcrossing_rate": (("time", "level"), up),
        "downcrossing_rate": (("time", "level"), down),
        "contact_loss_rate": (("time",), loss[:, 0]),
        "contact_loss_per_period": (("time",), loss[:, 0] * t_p),
        "contact_loss_last_period": ((), events_per_period(loss[:, 0], ds["time"].values, t_p)),
        "x1_quantile": (("time", "quantile"), quantiles(p, x, QUANTILES, r)),
        "x1_mean": (("time",), mean),
        "x1_std": (("time",), std),
        "x1_rms": (("time",), rms),
    }


_ATTRS = {
    "p_contact_loss": ("probability of no drive-side contact, P(x1 < 1)", "1"),
    "p_backside_impact": ("probability of back-side contact, P(x1 < -1)", "1"),
    "p_regime": ("probability of each contact regime: x1 < -1, -1 <= x1 <= 1, x1 > 1", "1"),
    "exceedance": ("exceedance probability P(x1 > level)", "1"),
    "upcrossing_rate": ("mean up-crossing rate of x1 through level (Rice)", "1"),
    "downcrossing_rate": ("mean down-crossing rate of x1 through level (Rice)", "1"),
    "contact_loss_rate": ("mean rate of contact-loss events: down-crossings of x1 = 1", "1"),
    "contact_loss_per_period": ("expected contact-loss events per mesh period at the "
                                "instantaneous rate, t_p * nu-(1, t)", "1"),
    "contact_loss_last_period": ("expected contact-loss events in the last mesh period "
                                 "(nan unless the save times cover it)", "1"),
    "x1_quantile": ("quantile of x1 conditional on the grid", "1"),
    "x1_mean": ("mean of x1 conditional on the grid", "1"),
    "x1_std": ("standard deviation of x1 conditional on the grid", "1"),
    "x1_rms": ("root mean square sqrt(E[x1^2]) conditional on the grid", "1"),
}


def add_reliability(ds: xr.Dataset, levels=None, rule: str | None = None) -> xr.Dataset:
    """``ds`` with the reliability measures as variables (a new Dataset): ``p_contact_loss,
    p_backside_impact(time)``, ``p_regime(time, regime)``, ``exceedance, upcrossing_rate,
    downcrossing_rate(time, level)`` (levels: default the x1 nodes), ``contact_loss_rate,
    contact_loss_per_period(time)``, ``contact_loss_last_period`` (scalar, by
    :func:`events_per_period`), ``x1_quantile(time, quantile)``, ``x1_mean, x1_std,
    x1_rms(time)``; CF ``long_name``/``units`` on each; attribute ``reliability_rule``.
    Measures ``ds`` already holds are replaced (the MCS's ``*_counted`` ones are kept).

    Parameters
    ----------
    ds : xarray.Dataset
        A result (docs/results.md) with ``pdf_x1`` and ``pdf_x1_x2`` over ``time``.
    levels : array_like, optional
        (m,): the levels (x1); default the x1 nodes.
    rule : {"trapezoid", "histogram"}, optional
        Default: :func:`default_rule` of ``ds``.

    Returns
    -------
    xarray.Dataset
        A new Dataset, ``ds`` with the measures and the coordinates ``level``, ``quantile``,
        ``regime``.
    """
    rule = rule or default_rule(ds)
    # measures already there (gearpi.api.solve adds them) are replaced, levels and all
    ds = ds.drop_vars([n for n in (*_ATTRS, "level", "quantile") if n in ds.variables])
    arrays = reliability_arrays(ds, levels, rule)
    levels = ds["x1"].values if levels is None else np.asarray(levels, dtype=float)
    out = ds.assign_coords(level=("level", levels), quantile=("quantile", list(QUANTILES)),
                           regime=("regime", list(REGIMES)))
    out["level"].attrs.update(long_name="level of x1", units="1")
    out["quantile"].attrs.update(long_name="probability level of the quantile", units="1")
    for name, (dims, values) in arrays.items():
        out[name] = (dims, values)
        long_name, units = _ATTRS[name]
        out[name].attrs.update(long_name=long_name, units=units)
    for name in ("upcrossing_rate", "downcrossing_rate", "contact_loss_rate"):
        out[name].attrs["description"] = "crossings per unit model time"
    out.attrs["reliability_rule"] = rule
    return out


def events_per_period(rate, time, t_p: float) -> float:
    """Expected crossings over the last mesh period, ``int_{T - t_p}^{T} nu(t) dt`` by the
    trapezoid rule on the saved ``time`` (model time, sorted); ``nan`` when the saved times
    do not cover a whole period (need ``time[0] <= T - t_p`` and at least 3 samples in it).
    For a periodic response this is the mean number of events per period. Its accuracy is
    that of the time sampling: with 21 saves over the period the linear model's count is
    1.5 % below the converged integral (the square-wave stiffness puts kinks in the rate).

    Parameters
    ----------
    rate : array_like
        (time,): the rate ``nu(t)`` (per unit model time).
    time : array_like
        (time,): the save times (model time, sorted).
    t_p : float
        The mesh period (model time).

    Returns
    -------
    float
        The expected number of crossings in the last period, or ``nan``.
    """
    t = np.asarray(time, dtype=float)
    r = np.asarray(rate, dtype=float)
    start = t[-1] - t_p
    keep = t >= start - 1e-9 * t_p
    if t[0] > start + 1e-9 * t_p or keep.sum() < 3:
        return float("nan")
    return float(np.trapezoid(r[keep], t[keep]))
