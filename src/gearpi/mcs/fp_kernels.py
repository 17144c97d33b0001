"""Numba kernels of the first-passage bookkeeping along the MCS paths (issue 18).

The rule (:mod:`gearpi.first_passage`): a path's first passage is the first step end (or
t = 0) at which its x1 is in the event region; for ``contact_loss`` only after the path was
armed (x1 > 1 at an earlier or the same step end). Each chunk counts the paths per step
index, ``count[k]``: (n_steps + 1,) int64; integers, so the merged counts are exact in any
order and the result is bit-identical whatever the thread count. No random numbers are
drawn, so the paths are those of a run without ``[first_passage]``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..first_passage import FP_ABOVE, FP_BELOW, FP_CONTACT, FP_NONE


@nb.njit(cache=True, inline="always")
def in_event(code, a, x):
    """Whether x1 = ``x`` is in the event region of ``code`` and level ``a`` (NaN: never).

    Parameters
    ----------
    code : int
        The event code of :mod:`gearpi.first_passage`: ``FP_BELOW`` (``x1 < a``),
        ``FP_ABOVE`` (``x1 > a``) or ``FP_CONTACT`` (``x1 <= a``; armed paths only, the
        arming is the caller's).
    a : float
        The event level (x1, half-backlash units).
    x : float
        The path's x1 (half-backlash units).

    Returns
    -------
    bool
        True where ``x`` is in the region.
    """
    if code == FP_BELOW:
        return x < a
    if code == FP_ABOVE:
        return x > a
    return x <= a  # FP_CONTACT (armed paths only)


@nb.njit(cache=True, inline="always")
def fp_start(m, X1, fp, alive, armed, count):
    """Start the bookkeeping of paths ``0 .. m-1`` at t = 0 (in place; nothing without an
    event).

    All paths alive; armed unless the event is contact_loss (then armed where x1 > level,
    by :func:`fp_update`); those in the region are counted at step index 0.

    Parameters
    ----------
    m : int
        Number of paths of the block (the kernel works on blocks of a chunk).
    X1 : numpy.ndarray
        (>= m,) float64: the paths' x1 at t = 0 (half-backlash units).
    fp : numpy.ndarray
        (2,) float64: the event code (``FP_NONE``: no ``[first_passage]``, nothing is done)
        and the level (x1).
    alive : numpy.ndarray
        (>= m,) bool, written: the path has not had its first passage.
    armed : numpy.ndarray
        (>= m,) bool, written: the path can have its first passage.
    count : numpy.ndarray
        (n_steps + 1,) int64: first passages per step index; ``count[0]`` is added to.
    """
    code = np.int64(fp[0])
    if code == FP_NONE:
        return
    for i in range(m):
        alive[i] = True
        armed[i] = code != FP_CONTACT
    fp_update(0, m, X1, fp, alive, armed, count)


@nb.njit(cache=True, inline="always")
def fp_update(k, m, X1, fp, alive, armed, count):
    """Book the step end ``k`` of paths ``0 .. m-1`` (in place; nothing without an event).

    Each alive, armed path in the region is counted in ``count[k]`` and leaves (no longer
    alive); contact_loss arms the alive paths with x1 > level.

    Parameters
    ----------
    k : int
        The step index (time index; 0 is t = 0).
    m : int
        Number of paths of the block (the kernel works on blocks of a chunk).
    X1 : numpy.ndarray
        (>= m,) float64: the paths' x1 at the step end (half-backlash units).
    fp : numpy.ndarray
        (2,) float64: the event code (``FP_NONE``: nothing is done) and the level (x1).
    alive : numpy.ndarray
        (>= m,) bool, updated: the path has not had its first passage.
    armed : numpy.ndarray
        (>= m,) bool, updated: the path can have its first passage.
    count : numpy.ndarray
        (n_steps + 1,) int64: first passages per step index; ``count[k]`` is added to.
    """
    code = np.int64(fp[0])
    if code == FP_NONE:
        return
    a = fp[1]
    for i in range(m):
        if alive[i]:
            x = X1[i]
            if armed[i] and in_event(code, a, x):
                count[k] += 1
                alive[i] = False
            elif code == FP_CONTACT and x > a:
                armed[i] = True
