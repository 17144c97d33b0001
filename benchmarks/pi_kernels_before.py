"""The PI kernels as they were before the speed work of issue 4 (commit 8cc20c4), frozen here so
that ``bench_pi.py --before`` times old and new side by side in one process (on a shared
machine, only such ratios mean much). Not used by the package.

- ``pullback``: one loop per node (backward RK4, then ``spline_at``), compiled to scalar code;
- ``prefilter_slices``: the x2 pass a recurrence per row, one row at a time (latency bound);
- ``clip_and_mass``: a branching loop.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from gearpi.model.gear import backlash_region
from gearpi.pi.pullback import MODE_EVENT, MODE_NEWTON, _newton_inverse, event_inverse, rk4_frozen
from gearpi.pi.spline import PAD, PAD_LO, spline_at


@nb.njit(cache=True)
def _prefilter_one(p, c, f1, f2):
    """Coefficients of one slice ``p`` (n1, n2) into the padded ``c`` (n1 + PAD, n2 + PAD)."""
    n1, n2 = p.shape
    c[:, :] = 0.0
    o = PAD_LO
    # along x1, vectorised over x2: y_i = p_i - l1 y_{i-1} - l2 y_{i-2}, then back substitution
    for i in range(n1):
        l1, l2 = f1[0, i], f1[1, i]
        for j in range(n2):
            c[o + i, o + j] = p[i, j] - l1 * c[o + i - 1, o + j] - l2 * c[o + i - 2, o + j]
    for i in range(n1 - 1, -1, -1):
        u0, u1, u2 = f1[2, i], f1[3, i], f1[4, i]
        for j in range(n2):
            c[o + i, o + j] = (c[o + i, o + j] - u1 * c[o + i + 1, o + j]
                               - u2 * c[o + i + 2, o + j]) / u0
    # along x2, within each row
    for i in range(n1):
        r = c[o + i]
        for j in range(n2):
            r[o + j] = r[o + j] - f2[0, j] * r[o + j - 1] - f2[1, j] * r[o + j - 2]
        for j in range(n2 - 1, -1, -1):
            r[o + j] = (r[o + j] - f2[3, j] * r[o + j + 1] - f2[4, j] * r[o + j + 2]) / f2[2, j]


@nb.njit(cache=True, parallel=True)
def prefilter_slices(p, coef, f1, f2):
    """Spline coefficients of every slice: ``p`` (S, n1, n2) -> padded ``coef``
    (S, n1 + PAD, n2 + PAD); ``f1``, ``f2`` from :func:`band_factors`. Parallel over slices."""
    for s in nb.prange(p.shape[0]):
        _prefilter_one(p[s], coef[s], f1, f2)


@nb.njit(cache=True, parallel=True, fastmath=True)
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
    Parallel over (slice, x1 row); negative values are left to the caller. ``fastmath``: the
    node loop vectorises; results differ from strict IEEE order by rounding only (tested).
    """
    S, m1, m2 = q.shape
    n1, n2 = coef.shape[1] - PAD, coef.shape[2] - PAD  # the source grid's node counts
    bl = gp.backlash
    x1min, h1, x2min, h2 = src[0], src[1], src[2], src[3]
    y1min, k1, y2min, k2 = dst[0], dst[1], dst[2], dst[3]
    ih1, ih2 = 1.0 / h1, 1.0 / h2
    zeta2 = 2.0 * gp.zeta
    for r in nb.prange(S * m1):
        s = r // m1
        i1 = r % m1
        y1 = y1min + i1 * k1
        c = coef[s]
        lb = Lb[s]
        lf = Lf[s]
        qr = q[s, i1]
        if mode == MODE_EVENT:
            r0 = backlash_region(y1)
            for i2 in range(m2):
                y2 = y2min + i2 * k2
                x1, x2 = rk4_frozen(y1, y2, -dt, lb, kb, zeta2, bl)
                if bl and backlash_region(x1) != r0:  # crossed a kink: split the step there
                    x1, x2 = event_inverse(t + dt, dt, y1, y2, fs[s], gp)
                qr[i2] = jac * spline_at(c, (x1 - x1min) * ih1, (x2 - x2min) * ih2, n1, n2, order)
        elif mode == MODE_NEWTON:
            for i2 in range(m2):
                y2 = y2min + i2 * k2
                x1, x2 = rk4_frozen(y1, y2, -dt, lb, kb, zeta2, bl)
                x1, x2 = _newton_inverse(y1, y2, x1, x2, dt, lf, kf, zeta2, bl)
                qr[i2] = jac * spline_at(c, (x1 - x1min) * ih1, (x2 - x2min) * ih2, n1, n2, order)
        else:
            for i2 in range(m2):
                y2 = y2min + i2 * k2
                x1, x2 = rk4_frozen(y1, y2, -dt, lb, kb, zeta2, bl)
                qr[i2] = jac * spline_at(c, (x1 - x1min) * ih1, (x2 - x2min) * ih2, n1, n2, order)


@nb.njit(cache=True)
def _clip_slice(p, w1, w2):
    m, g, k = 0.0, 0.0, 0
    for i in range(p.shape[0]):
        row = p[i]
        acc, nacc = 0.0, 0.0
        for j in range(p.shape[1]):
            v = row[j]
            if v < 0.0:
                nacc += w2[j] * v
                k += 1
                row[j] = 0.0
            else:
                acc += w2[j] * v
        m += w1[i] * acc
        g += w1[i] * nacc
    return m, -g, k


@nb.njit(cache=True, parallel=True)
def clip_and_mass(p, w1, w2, wz):
    """Set negative values of ``p`` (S, n1, n2) to 0; return (trapezoid mass after clipping,
    clipped mass, number of clipped nodes). ``wz`` (S,) are the filter-axis weights."""
    S = p.shape[0]
    out = np.zeros((S, 3))
    for s in nb.prange(S):
        m, g, k = _clip_slice(p[s], w1, w2)
        out[s, 0] = wz[s] * m
        out[s, 1] = wz[s] * g
        out[s, 2] = k
    return out[:, 0].sum(), out[:, 1].sum(), out[:, 2].sum()
