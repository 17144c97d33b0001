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
    """x1 = ``x`` is in the event region of ``code`` and level ``a`` (NaN: never)."""
    if code == FP_BELOW:
        return x < a
    if code == FP_ABOVE:
        return x > a
    return x <= a  # FP_CONTACT (armed paths only)


@nb.njit(cache=True, inline="always")
def fp_start(m, X1, fp, alive, armed, count):
    """Paths ``0 .. m-1`` at t = 0 (``fp``: (2,) code, level): all alive; armed unless the
    event is contact_loss (then armed where x1 > level); those in the region count at 0."""
    code = np.int64(fp[0])
    if code == FP_NONE:
        return
    for i in range(m):
        alive[i] = True
        armed[i] = code != FP_CONTACT
    fp_update(0, m, X1, fp, alive, armed, count)


@nb.njit(cache=True, inline="always")
def fp_update(k, m, X1, fp, alive, armed, count):
    """Step end ``k`` (time index): each alive, armed path in the region is counted in
    ``count[k]`` and leaves; contact_loss arms the alive paths with x1 > level."""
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
