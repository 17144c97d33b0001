"""The adaptive (x1, x2) box: the PI grid follows the support of the PDF.

The paper's PDFs contract: the damping shrinks the initial spread (eq. 20, std 0.5 in x1) by
``exp(-zeta t)`` (0.008 at 10 t_p for zeta = 0.05) onto the stochastic attractors, whose width
is set by the noise (std ~0.05-0.1 in case A). A grid fixed to the initial spread and the
attractors' extent (x1 in [-2.5, 3.5]) then spends most nodes where the density is nil and
resolves the final PDF with 1-2 nodes per standard deviation. The pullback evaluates the old
density at arbitrary points (:func:`gearpi.pi.pullback.pullback` takes separate source and
destination grids), so the engine can give every step a new box at no extra cost: the node
counts stay, the spacing shrinks with the support.

Rule (:func:`next_box`), applied before each gear step ``X(dt)``:

1. support: the interval ``[a, b]`` of each marginal outside which at most ``tail`` mass lies
   on each side (:func:`support`);
2. motion: widen it by the farthest one step can carry mass, ``dt max|x2|`` (x1) and
   ``dt max|dx2/dt|`` (x2, the drift bounded over the support and the slices' frozen F_s), plus
   the white-noise spread (``noise`` std times :data:`NOISE_STDS`) for the 2D system;
3. hysteresis: the current box is kept while it contains that interval and is at most
   :data:`SHRINK` times as wide; otherwise the new box is the interval padded by
   :data:`PAD_FRACTION` of its width on each side, at least :data:`MIN_CELLS` of the domain's
   cells wide, rounded up to a width ``domain width * 2^(-k / LADDER)`` and shifted inside
   the domain (the configured grid).

What falls outside a new box (at most ``tail`` per side and axis) is counted as loss through
the face it left by (:func:`outside_mass`); nothing is renormalised away silently.

Output: saved PDFs are bin averages over bins centred on the configured grid's nodes
(:func:`bin_average_matrix`), exactly the quantity an MCS histogram on that grid estimates, and
mass-conserving (the integral of the piecewise linear interpolant of the node values).
"""

from __future__ import annotations

import math

import numpy as np

from ..grid import Axis, trapezoid_weights

#: slack added on each side of a new box, as a fraction of the support's width
PAD_FRACTION = 0.1
#: a box more than this factor wider than the support (with motion) is shrunk
SHRINK = 1.5
#: smallest box, in cells of the domain (configured) grid: a PDF collapsing onto a point (no
#: noise) would otherwise drive the spacing to zero
MIN_CELLS = 4.0
#: white-noise spread of one step covered by the box, in standard deviations (a Gaussian's
#: tail beyond 8 std is 6e-16)
NOISE_STDS = 8.0
#: box widths are the domain's width times 2^(-k / LADDER), k = 0, 1, ...
LADDER = 8


def support(x: np.ndarray, pdf: np.ndarray, tail: float) -> tuple[float, float]:
    """``(a, b)``: at most ``tail`` of the mass of ``pdf`` (node values on the uniform nodes
    ``x``, trapezoid rule) lies below ``a`` and at most ``tail`` above ``b`` (node positions,
    conservative: the node where the cumulative mass first exceeds ``tail``).

    Parameters
    ----------
    x : numpy.ndarray
        Shape (n,), uniform nodes (x1 or x2, model units).
    pdf : numpy.ndarray
        Shape (n,), the marginal's node values (negative values count as 0).
    tail : float
        The largest mass left out on each side (``[pi] box_tail``).

    Returns
    -------
    a : float
        The lower end, a node of ``x`` (``x[0]`` where the PDF has no mass).
    b : float
        The upper end, a node of ``x`` (``x[-1]`` where the PDF has no mass).
    """
    w = trapezoid_weights(x) * np.maximum(pdf, 0.0)
    total = w.sum()
    if total <= 0.0:
        return float(x[0]), float(x[-1])
    c = np.cumsum(w) / total
    lo = int(np.searchsorted(c, tail, side="right"))
    hi = int(np.searchsorted(c, 1.0 - tail, side="left"))
    lo = max(lo - 1, 0)
    hi = min(hi + 1, x.size - 1)
    return float(x[lo]), float(x[hi])


def _fit(current: Axis, domain: Axis, lo: float, hi: float) -> Axis:
    """Step 3 of the rule for one axis: keep ``current`` or make a new box around [lo, hi]."""
    lo, hi = max(lo, domain.min), min(hi, domain.max)
    width = max(hi - lo, 0.0)
    keeps = current.min <= lo and current.max >= hi
    if keeps and (current.max - current.min) <= SHRINK * max(width, MIN_CELLS * domain.h):
        return current
    span = domain.max - domain.min
    want = max((1.0 + 2.0 * PAD_FRACTION) * width, MIN_CELLS * domain.h)
    # widths on a ladder of LADDER steps per halving: a box that moves keeps its spacing, so
    # spacing-dependent operators (the white-noise kernel along x2) are reused, not rebuilt
    k = math.floor(LADDER * math.log2(span / want)) if want < span else 0
    w = span * 2.0 ** (-k / LADDER)
    centre = 0.5 * (lo + hi)
    a = min(max(centre - 0.5 * w, domain.min), domain.max - w)
    return Axis(current.name, float(a), float(a + w), current.n)


def next_box(box: tuple[Axis, Axis], domain: tuple[Axis, Axis], pdf_x1, pdf_x2, tail: float,
             dt: float, accel_bound, noise_std: float = 0.0) -> tuple[Axis, Axis]:
    """The box ``(x1 axis, x2 axis)`` for the next gear step (module docstring, rule 1-3).

    ``pdf_x1``, ``pdf_x2``: marginals on the current box's nodes; ``accel_bound(lo1, hi1,
    lo2, hi2)`` -> a bound of ``|dx2/dt|`` over that rectangle (model units); ``noise_std``:
    std of one step's noise increment along x2 (white noise only; 0 otherwise).

    Parameters
    ----------
    box : tuple of Axis
        The current box, ``(x1 axis, x2 axis)``.
    domain : tuple of Axis
        The configured grid's ``(x1 axis, x2 axis)``: the box stays inside it and its
        spacing bounds the box's width from below (:data:`MIN_CELLS`).
    pdf_x1 : numpy.ndarray
        Shape (box[0].n,), the x1 marginal on the current box's nodes.
    pdf_x2 : numpy.ndarray
        Shape (box[1].n,), the x2 marginal on the current box's nodes.
    tail : float
        Mass allowed outside the support on each side (:func:`support`).
    dt : float
        The gear step (model time).
    accel_bound : callable
        ``accel_bound(lo1, hi1, lo2, hi2)`` -> a bound of ``|dx2/dt|`` over that rectangle.
    noise_std : float, optional
        The std of one step's noise increment along x2 (white noise; 0 otherwise).

    Returns
    -------
    tuple of Axis
        The next box ``(x1 axis, x2 axis)``, with the current node counts; ``box`` itself on
        an axis that is kept.
    """
    a1, a2 = box
    lo1, hi1 = support(a1.nodes, pdf_x1, tail)
    lo2, hi2 = support(a2.nodes, pdf_x2, tail)
    m1 = dt * max(abs(lo2), abs(hi2))
    m2 = dt * accel_bound(lo1, hi1, lo2, hi2) + NOISE_STDS * noise_std
    return (_fit(a1, domain[0], lo1 - m1, hi1 + m1),
            _fit(a2, domain[1], lo2 - m2, hi2 + m2))


def outside_mass(x: np.ndarray, pdf: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """Mass of ``pdf`` (node values on ``x``, piecewise linear) below ``lo`` and above ``hi``.

    Parameters
    ----------
    x : numpy.ndarray
        Shape (n,), increasing nodes.
    pdf : numpy.ndarray
        Shape (n,), node values (density per unit of ``x``).
    lo : float
        The lower bound, in the units of ``x``.
    hi : float
        The upper bound, in the units of ``x``.

    Returns
    -------
    below : float
        The mass below ``lo`` (0 if ``lo <= x[0]``).
    above : float
        The mass above ``hi`` (0 if ``hi >= x[-1]``).
    """
    cdf = _linear_cdf(x, pdf)
    c_lo = float(np.interp(lo, x, cdf)) if lo > x[0] else 0.0
    c_hi = float(np.interp(hi, x, cdf)) if hi < x[-1] else cdf[-1]
    return c_lo, float(cdf[-1] - c_hi)


def _linear_cdf(x: np.ndarray, pdf: np.ndarray) -> np.ndarray:
    """Cumulative trapezoid integral of the node values (exact for the linear interpolant)."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (pdf[1:] + pdf[:-1]) * np.diff(x))])


def bin_average_matrix(src: Axis, dst: Axis) -> np.ndarray:
    """``A`` (dst.n, src.n): ``(A f)_j`` is the average over the bin
    ``[y_j - H/2, y_j + H/2]`` (``y_j`` the nodes of ``dst``, ``H`` its spacing) of the
    piecewise linear interpolant of node values ``f`` on ``src`` (zero outside ``src``).

    Exact integrals of hat functions: the row sums times ``H`` are the bin's share of each
    hat, so ``H sum_j (A f)_j`` = the trapezoid mass of ``f`` inside the bins' union.

    Parameters
    ----------
    src : Axis
        The axis the node values live on (the box's).
    dst : Axis
        The axis whose nodes centre the bins (the configured grid's).

    Returns
    -------
    numpy.ndarray
        Shape (dst.n, src.n), the bin-average operator.
    """
    x = src.nodes
    edges = dst.edges
    # integral of hat k from -inf to e, for every edge e and hat k: (len(edges), src.n)
    d = (edges[:, None] - x[None, :]) / src.h
    ramp = np.where(d <= -1.0, 0.0,
                    np.where(d <= 0.0, 0.5 * (1.0 + d) ** 2,
                             np.where(d <= 1.0, 1.0 - 0.5 * (1.0 - d) ** 2, 1.0)))
    # hats truncated at the source's ends (zero outside src): clip the edge positions
    lo_cut = np.where(np.arange(src.n) == 0, 0.5, 0.0)
    hi_cut = np.where(np.arange(src.n) == src.n - 1, 0.5, 0.0)
    ramp = np.clip(ramp - lo_cut[None, :], 0.0, 1.0 - lo_cut - hi_cut)
    return np.diff(ramp, axis=0) * src.h / dst.h
