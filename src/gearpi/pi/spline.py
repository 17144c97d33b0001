"""Uniform B-spline interpolation of 2D slices, cubic or quintic: prefilter and evaluation.

A slice ``p[i1, i2]`` on a uniform grid is represented as ``s(x) = sum_k c_k B((x - x_k)/h)``
(tensor product in 2D) with the centred B-spline ``B`` of degree 3 (node values
``1, 4, 1`` / 6) or 5 (``1, 26, 66, 26, 1`` / 120). Boundary: the density is ZERO outside the
grid. The coefficients solve the interpolation conditions ``s(x_i) = p_i`` with zero
coefficients beyond the end nodes (zero padding: a banded Toeplitz system, solved line by line
with its LU factors, computed once), and :func:`spline_at` returns 0 for any point outside
``[min, max]`` of an axis: nothing flows in from outside the grid (the inflow boundary
condition of the pullback).

With zero padding, ``h sum_i p_i = h sum_k c_k = int s`` over the real line: the trapezoid mass
of the node values equals the spline's integral (``sum_i B(i - k) = 1``), up to the spline's
tail beyond the end nodes, which is of the order of the density at the boundary.

Interpolation error O(h^4) (cubic) or O(h^6) (quintic) for smooth data (tested).
Coefficient arrays are padded, ``coef[s, k1 + PAD_LO, k2 + PAD_LO] = c_{k1, k2}``, shape
``(S, n1 + PAD, n2 + PAD)``, so evaluation reads its 4 x 4 or 6 x 6 block without branches.

Speed. Evaluation at many points (the pullback's rows) runs in two phases:
:func:`spline_cells` (per point: the block's flat offset and the two weight vectors, the mask
folded into the x1 weights; plain arithmetic that the loop vectoriser turns into SIMD code)
and :func:`spline_gather` (per point: the 6 x 6 (4 x 4) multiply-add over the block, each
block row read as short vectors, :func:`_block_sum`). :func:`spline_at` is the one-point
reference (tests compare the two to rounding). The prefilter's x2 pass is a recurrence along
each row; it runs over blocks of :data:`PREFILTER_ROWS` rows at once, so the rows'
independent recurrences overlap instead of each waiting on its own multiply-add latency (x2
pass about 8x faster, measured).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

ORDERS = (3, 5)
#: padding of the coefficient arrays below / above the node range (quintic support: 2 and 3)
PAD_LO, PAD_HI = 2, 3
PAD = PAD_LO + PAD_HI
#: node values B(0), B(1), B(2) of the centred B-splines
NODE_VALUES = {3: (4.0 / 6.0, 1.0 / 6.0, 0.0), 5: (66.0 / 120.0, 26.0 / 120.0, 1.0 / 120.0)}


def collocation_matrix(n: int, order: int = 3) -> np.ndarray:
    """``M[i, k] = B(i - k)``: node values of the basis (n, n), banded Toeplitz.

    Parameters
    ----------
    n : int
        Nodes on the axis.
    order : int, optional
        The spline's degree, 3 (cubic) or 5 (quintic).

    Returns
    -------
    numpy.ndarray
        Shape (n, n), ``M``.
    """
    b0, b1, b2 = NODE_VALUES[order]
    return (b0 * np.eye(n) + b1 * (np.eye(n, k=1) + np.eye(n, k=-1))
            + b2 * (np.eye(n, k=2) + np.eye(n, k=-2)))


def band_factors(n: int, order: int = 3) -> np.ndarray:
    """LU factors (no pivoting; the matrix is diagonally dominant) of :func:`collocation_matrix`
    as a (5, n) array: rows ``l1, l2`` (sub-diagonals of L, unit diagonal), ``u0, u1, u2``.

    Parameters
    ----------
    n : int
        Nodes on the axis.
    order : int, optional
        The spline's degree, 3 (cubic) or 5 (quintic).

    Returns
    -------
    numpy.ndarray
        Shape (5, n), the factors' rows ``l1, l2, u0, u1, u2``.
    """
    b0, b1, b2 = NODE_VALUES[order]
    f = np.zeros((5, n))
    l1, l2, u0, u1, u2 = f
    for i in range(n):
        # row i of L U = row i of M: columns i-2, i-1, i, i+1, i+2
        l2[i] = b2 / u0[i - 2] if i >= 2 else 0.0
        l1[i] = (b1 - (l2[i] * u1[i - 2] if i >= 2 else 0.0)) / u0[i - 1] if i >= 1 else 0.0
        u0[i] = b0 - (l1[i] * u1[i - 1] if i >= 1 else 0.0) - (l2[i] * u2[i - 2] if i >= 2
                                                               else 0.0)
        u1[i] = b1 - (l1[i] * u2[i - 1] if i >= 1 else 0.0)
        u2[i] = b2
    return f


#: rows of a slice whose x2 recurrences the prefilter runs together (interleaved)
PREFILTER_ROWS = 32


@nb.njit(cache=True)
def _prefilter_one(p, c, f1, f2, r1, r2):
    """Coefficients of one slice ``p`` (n1, n2) into the padded ``c`` (n1 + PAD, n2 + PAD);
    ``r1``, ``r2``: reciprocals of the pivots ``f1[2]``, ``f2[2]``."""
    n1, n2 = p.shape
    o = PAD_LO
    w = c.shape[1]
    c[:o, :] = 0.0  # the padding; the interior is overwritten below
    c[o + n1:, :] = 0.0
    c[o:o + n1, :o] = 0.0
    c[o:o + n1, o + n2:] = 0.0
    # along x1, vectorised over x2: y_i = p_i - l1 y_{i-1} - l2 y_{i-2}, then back substitution
    # (on row views that start at the first node: 1.4x faster than offset indices, measured)
    for i in range(n1):
        l1, l2 = f1[0, i], f1[1, i]
        ci, cm1, cm2 = c[o + i, o:o + n2], c[o + i - 1, o:o + n2], c[o + i - 2, o:o + n2]
        pi = p[i]
        for j in range(n2):
            ci[j] = pi[j] - l1 * cm1[j] - l2 * cm2[j]
    for i in range(n1 - 1, -1, -1):
        u1, u2, ru = f1[3, i], f1[4, i], r1[i]
        ci, cp1, cp2 = c[o + i, o:o + n2], c[o + i + 1, o:o + n2], c[o + i + 2, o:o + n2]
        for j in range(n2):
            ci[j] = (ci[j] - u1 * cp1[j] - u2 * cp2[j]) * ru
    # along x2, a recurrence within each row: PREFILTER_ROWS rows side by side (flat unsigned
    # indices: no wraparound test in the loop)
    cf = c.reshape(-1)
    one, two = np.uint64(1), np.uint64(2)
    for i0 in range(0, n1, PREFILTER_ROWS):
        i1 = min(i0 + PREFILTER_ROWS, n1)
        for j in range(n2):
            l1, l2 = f2[0, j], f2[1, j]
            for i in range(i0, i1):
                k = np.uint64((o + i) * w + o + j)
                cf[k] = cf[k] - l1 * cf[k - one] - l2 * cf[k - two]
        for j in range(n2 - 1, -1, -1):
            u1, u2, ru = f2[3, j], f2[4, j], r2[j]
            for i in range(i0, i1):
                k = np.uint64((o + i) * w + o + j)
                cf[k] = (cf[k] - u1 * cf[k + one] - u2 * cf[k + two]) * ru


@nb.njit(cache=True, parallel=True)
def prefilter_slices(p, coef, f1, f2):
    """Spline coefficients of every slice: ``p`` (S, n1, n2) -> padded ``coef``
    (S, n1 + PAD, n2 + PAD); ``f1``, ``f2`` from :func:`band_factors`. Parallel over slices.

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), node values of the slices.
    coef : numpy.ndarray
        Shape (S, n1 + PAD, n2 + PAD), overwritten with the padded coefficients.
    f1 : numpy.ndarray
        Shape (5, n1), the x1 factors (:func:`band_factors`).
    f2 : numpy.ndarray
        Shape (5, n2), the x2 factors.
    """
    r1, r2 = 1.0 / f1[2], 1.0 / f2[2]
    for s in nb.prange(p.shape[0]):
        _prefilter_one(p[s], coef[s], f1, f2, r1, r2)


@nb.njit(cache=True, inline="always")
def bspline_weights(tau):
    """Cubic B-spline weights of the coefficients ``i-1 .. i+2`` at ``x = x_i + tau h``.

    Parameters
    ----------
    tau : float
        The position in the cell, in ``[0, 1]`` (units of the spacing ``h``).

    Returns
    -------
    tuple of float
        The 4 weights, adding up to 1.
    """
    t2 = tau * tau
    t3 = t2 * tau
    u = 1.0 - tau
    return (u * u * u / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * tau + 1.0) / 6.0, t3 / 6.0)


@nb.njit(cache=True, inline="always")
def _b5_inner(x):
    """Quintic B-spline on ``0 <= x <= 1`` (times 120)."""
    x2 = x * x
    return 66.0 - 60.0 * x2 + x2 * x2 * (30.0 - 10.0 * x)


@nb.njit(cache=True, inline="always")
def _b5_middle(x):
    """Quintic B-spline on ``1 <= x <= 2`` (times 120)."""
    return 51.0 + x * (75.0 + x * (-210.0 + x * (150.0 + x * (-45.0 + 5.0 * x))))


@nb.njit(cache=True, inline="always")
def bspline5_weights(tau):
    """Quintic B-spline weights of the coefficients ``i-2 .. i+3`` at ``x = x_i + tau h``.

    Parameters
    ----------
    tau : float
        The position in the cell, in ``[0, 1]`` (units of the spacing ``h``).

    Returns
    -------
    tuple of float
        The 6 weights, adding up to 1.
    """
    u = 1.0 - tau
    u2, t2 = u * u, tau * tau
    c = 1.0 / 120.0
    return (u2 * u2 * u * c, _b5_middle(1.0 + tau) * c, _b5_inner(tau) * c, _b5_inner(u) * c,
            _b5_middle(1.0 + u) * c, t2 * t2 * tau * c)


@nb.njit(cache=True, inline="always")
def _eval3(c, u1, u2, n1, n2):
    j1 = min(int(u1), n1 - 2)
    j2 = min(int(u2), n2 - 2)
    a = bspline_weights(u1 - j1)
    b0, b1, b2, b3 = bspline_weights(u2 - j2)
    o = PAD_LO - 1
    v = 0.0
    for m in range(4):
        r = c[j1 + o + m]
        v += a[m] * (b0 * r[j2 + o] + b1 * r[j2 + o + 1] + b2 * r[j2 + o + 2]
                     + b3 * r[j2 + o + 3])
    return v


@nb.njit(cache=True, inline="always")
def _eval5(c, u1, u2, n1, n2):
    j1 = min(int(u1), n1 - 2)
    j2 = min(int(u2), n2 - 2)
    a = bspline5_weights(u1 - j1)
    b0, b1, b2, b3, b4, b5 = bspline5_weights(u2 - j2)
    o = PAD_LO - 2
    v = 0.0
    for m in range(6):
        r = c[j1 + o + m]
        v += a[m] * (b0 * r[j2 + o] + b1 * r[j2 + o + 1] + b2 * r[j2 + o + 2]
                     + b3 * r[j2 + o + 3] + b4 * r[j2 + o + 4] + b5 * r[j2 + o + 5])
    return v


@nb.njit(cache=True, inline="always")
def spline_at(c, u1, u2, n1, n2, order):
    """Spline value at fractional node indices ``(u1, u2)`` (``u = (x - min) / h``) from the
    padded coefficients ``c`` of one slice; 0 outside ``[0, n - 1]`` on either axis.
    Branch-free in the position (clamped indices, masked result), so node loops vectorise.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (n1 + PAD, n2 + PAD), the slice's padded coefficients.
    u1, u2 : float
        The point as fractional node indices ``(x - min) / h`` along x1 and x2.
    n1, n2 : int
        Nodes along x1 and x2.
    order : int
        The spline's degree, 3 or 5.

    Returns
    -------
    float
        The spline's value (0 outside the grid).
    """
    top1, top2 = n1 - 1.0, n2 - 1.0
    inside = (u1 >= 0.0) & (u1 <= top1) & (u2 >= 0.0) & (u2 <= top2)
    u1 = min(max(u1, 0.0), top1)
    u2 = min(max(u2, 0.0), top2)
    v = _eval5(c, u1, u2, n1, n2) if order == 5 else _eval3(c, u1, u2, n1, n2)
    return v if inside else 0.0


@nb.njit(cache=True, inline="always")
def spline_cells(u1, u2, n1, n2, w, order, scale, off, wa, wb):
    """First phase of evaluating the spline of one slice at points ``(u1[k], u2[k])``
    (fractional node indices, as :func:`spline_at`): ``off[k]`` (uint64) the flat offset, in
    the slice's padded coefficients (row length ``w``), of the point's 6 x 6 (quintic) or
    4 x 4 (cubic) block, ``wa[:, k]`` its x1 weights times ``scale`` (times 0 outside the
    grid), ``wb[:, k]`` its x2 weights. Same clamping and cells as :func:`spline_at`.

    Parameters
    ----------
    u1, u2 : numpy.ndarray
        Shape (m,), the points as fractional node indices along x1 and x2.
    n1, n2 : int
        Nodes along x1 and x2.
    w : int
        The row length of the padded coefficients, ``n2 + PAD``.
    order : int
        The spline's degree, 3 or 5.
    scale : float
        The factor folded into the x1 weights.
    off : numpy.ndarray
        Shape (m,), uint64, receives the blocks' flat offsets.
    wa : numpy.ndarray
        Shape (>= order + 1, m), receives the x1 weights times ``scale``.
    wb : numpy.ndarray
        Shape (>= order + 1, m), receives the x2 weights.
    """
    top1, top2 = n1 - 1.0, n2 - 1.0
    last1, last2 = n1 - 2.0, n2 - 2.0
    if order == 5:
        o = float(PAD_LO - 2)
        for k in range(u1.shape[0]):
            v1, v2 = u1[k], u2[k]
            inside = (v1 >= 0.0) & (v1 <= top1) & (v2 >= 0.0) & (v2 <= top2)
            v1 = min(max(v1, 0.0), top1)
            v2 = min(max(v2, 0.0), top2)
            j1 = min(np.floor(v1), last1)  # np.floor stays float (math.floor: an int and back,
            j2 = min(np.floor(v2), last2)  # 12 % of this loop, measured)
            sc = scale if inside else 0.0
            a0, a1, a2, a3, a4, a5 = bspline5_weights(v1 - j1)
            wa[0, k], wa[1, k], wa[2, k] = a0 * sc, a1 * sc, a2 * sc
            wa[3, k], wa[4, k], wa[5, k] = a3 * sc, a4 * sc, a5 * sc
            b0, b1, b2, b3, b4, b5 = bspline5_weights(v2 - j2)
            wb[0, k], wb[1, k], wb[2, k], wb[3, k], wb[4, k], wb[5, k] = b0, b1, b2, b3, b4, b5
            off[k] = np.uint64((j1 + o) * w + (j2 + o))
    else:
        o = float(PAD_LO - 1)
        for k in range(u1.shape[0]):
            v1, v2 = u1[k], u2[k]
            inside = (v1 >= 0.0) & (v1 <= top1) & (v2 >= 0.0) & (v2 <= top2)
            v1 = min(max(v1, 0.0), top1)
            v2 = min(max(v2, 0.0), top2)
            j1 = min(np.floor(v1), last1)
            j2 = min(np.floor(v2), last2)
            sc = scale if inside else 0.0
            a0, a1, a2, a3 = bspline_weights(v1 - j1)
            wa[0, k], wa[1, k], wa[2, k], wa[3, k] = a0 * sc, a1 * sc, a2 * sc, a3 * sc
            b0, b1, b2, b3 = bspline_weights(v2 - j2)
            wb[0, k], wb[1, k], wb[2, k], wb[3, k] = b0, b1, b2, b3
            off[k] = np.uint64((j1 + o) * w + (j2 + o))


def _block_sum(rows: int, lanes: tuple[int, ...]):
    """An intrinsic ``f(cf, base, w, a, b) = sum_n b[n] sum_m a[m] cf[base + m w + n]`` over a
    ``rows`` x ``rows`` block of the flat array ``cf`` (``base``, ``w``: uint64; ``a``, ``b``:
    tuples of ``rows`` floats). Each block row is loaded as vectors of ``lanes`` doubles (4 + 2
    for the quintic's 6) and accumulated with vector FMAs, then dotted with ``b``. numba's
    loop vectoriser cannot do this (the loop is over points, each reading its own block), and
    its SLP vectoriser is off by default: the scalar form was 1.7x slower (measured). No
    bounds check: the caller's offsets come from :func:`spline_cells`."""
    if sum(lanes) != rows:
        raise ValueError("lanes must add up to rows")
    i32, dbl = ir.IntType(32), ir.DoubleType()

    @intrinsic
    def block_sum(typingctx, cf, base, w, a, b):
        sig = types.float64(cf, base, w, a, b)

        def codegen(context, builder, signature, args):
            cfv, basev, wv, av, bv = args
            data = context.make_array(signature.args[0])(context, builder, cfv).data
            acc = [None] * len(lanes)
            for m in range(rows):
                row = builder.gep(data, [builder.add(basev, builder.mul(
                    wv, ir.Constant(basev.type, m)))], inbounds=True)
                am = builder.extract_value(av, m)
                start = 0
                for j, n in enumerate(lanes):
                    vt = ir.VectorType(dbl, n)
                    ptr = builder.gep(row, [ir.Constant(basev.type, start)], inbounds=True)
                    v = builder.load(builder.bitcast(ptr, vt.as_pointer()), align=8)
                    splat = builder.shuffle_vector(
                        builder.insert_element(ir.Constant(vt, ir.Undefined), am,
                                               ir.Constant(i32, 0)),
                        ir.Constant(vt, ir.Undefined), ir.Constant(ir.VectorType(i32, n),
                                                                   [0] * n))
                    if m == 0:
                        acc[j] = builder.fmul(splat, v)
                    else:
                        fma = cgutils.get_or_insert_function(
                            builder.module, ir.FunctionType(vt, [vt, vt, vt]),
                            f"llvm.fma.v{n}f64")
                        acc[j] = builder.call(fma, [splat, v, acc[j]])
                    start += n
            total, k = None, 0
            for j, n in enumerate(lanes):
                for lane in range(n):
                    t = builder.fmul(builder.extract_element(acc[j], ir.Constant(i32, lane)),
                                     builder.extract_value(bv, k))
                    total = t if total is None else builder.fadd(total, t)
                    k += 1
            return total

        return sig, codegen

    return block_sum


_block_sum6 = _block_sum(6, (4, 2))
_block_sum4 = _block_sum(4, (4,))


@nb.njit(cache=True, inline="always")
def spline_gather(cf, w, order, off, wa, wb, out):
    """Second phase: ``out[k] = sum_n wb[n, k] sum_m wa[m, k] cf[off[k] + m w + n]`` over
    the block (``cf``: the slice's padded coefficients, flat; ``w``: their row length).

    Parameters
    ----------
    cf : numpy.ndarray
        Shape ((n1 + PAD) (n2 + PAD),), the slice's padded coefficients, flat.
    w : int
        Their row length, ``n2 + PAD``.
    order : int
        The spline's degree, 3 or 5.
    off : numpy.ndarray
        Shape (m,), uint64, the blocks' flat offsets (:func:`spline_cells`).
    wa : numpy.ndarray
        Shape (>= order + 1, m), the x1 weights.
    wb : numpy.ndarray
        Shape (>= order + 1, m), the x2 weights.
    out : numpy.ndarray
        Shape (m,), receives the values.
    """
    uw = np.uint64(w)
    if order == 5:
        for k in range(out.shape[0]):
            out[k] = _block_sum6(cf, off[k], uw,
                                 (wa[0, k], wa[1, k], wa[2, k], wa[3, k], wa[4, k], wa[5, k]),
                                 (wb[0, k], wb[1, k], wb[2, k], wb[3, k], wb[4, k], wb[5, k]))
    else:
        for k in range(out.shape[0]):
            out[k] = _block_sum4(cf, off[k], uw, (wa[0, k], wa[1, k], wa[2, k], wa[3, k]),
                                 (wb[0, k], wb[1, k], wb[2, k], wb[3, k]))


@nb.njit(cache=True, parallel=True)
def _eval_points(c, u1, u2, n1, n2, order, out):
    for i in nb.prange(u1.shape[0]):
        out[i] = spline_at(c, u1[i], u2[i], n1, n2, order)


#: points per task of :func:`eval_points_fast`
_CHUNK = 256


@nb.njit(cache=True, parallel=True)
def eval_points_fast(c, u1, u2, n1, n2, order, out):
    """:func:`spline_at` at many points through :func:`spline_cells` and
    :func:`spline_gather` (the pullback's evaluation path), for tests and diagnostics; strict
    IEEE like :func:`~gearpi.pi.pullback.pullback`.

    Parameters
    ----------
    c : numpy.ndarray
        Shape (n1 + PAD, n2 + PAD), the slice's padded coefficients (C-contiguous).
    u1, u2 : numpy.ndarray
        Shape (m,), the points as fractional node indices along x1 and x2.
    n1, n2 : int
        Nodes along x1 and x2.
    order : int
        The spline's degree, 3 or 5.
    out : numpy.ndarray
        Shape (m,), receives the values (0 outside the grid).
    """
    cf = c.reshape(-1)
    w = c.shape[1]
    npts = u1.shape[0]
    for t in nb.prange((npts + _CHUNK - 1) // _CHUNK):
        lo, hi = t * _CHUNK, min(npts, (t + 1) * _CHUNK)
        m = hi - lo
        off = np.empty(m, np.uint64)
        wa, wb = np.empty((6, m)), np.empty((6, m))
        spline_cells(u1[lo:hi], u2[lo:hi], n1, n2, w, order, 1.0, off, wa, wb)
        spline_gather(cf, w, order, off, wa, wb, out[lo:hi])


def new_coefficients(S: int, n1: int, n2: int) -> np.ndarray:
    """A zeroed padded coefficient array for ``S`` slices of (n1, n2) nodes.

    Parameters
    ----------
    S : int
        Slices (filter nodes; 1 for white noise).
    n1, n2 : int
        Nodes along x1 and x2.

    Returns
    -------
    numpy.ndarray
        Shape (S, n1 + PAD, n2 + PAD), zeros.
    """
    return np.zeros((S, n1 + PAD, n2 + PAD))


def interpolate2d(p: np.ndarray, u1, u2, order: int = 3) -> np.ndarray:
    """Interpolate one slice ``p`` (n1, n2) at fractional node indices (Python helper for tests
    and diagnostics; the engine calls the kernels directly).

    Parameters
    ----------
    p : numpy.ndarray
        Shape (n1, n2), node values of the slice.
    u1, u2 : array_like
        The points as fractional node indices ``(x - min) / h`` along x1 and x2; broadcast
        together.
    order : int, optional
        The spline's degree, 3 (cubic) or 5 (quintic).

    Returns
    -------
    numpy.ndarray
        The spline's values, the broadcast shape of ``u1`` and ``u2`` (0 outside the grid).
    """
    p = np.ascontiguousarray(p, dtype=float)
    n1, n2 = p.shape
    coef = new_coefficients(1, n1, n2)
    prefilter_slices(p[None], coef, band_factors(n1, order), band_factors(n2, order))
    u1, u2 = np.broadcast_arrays(np.asarray(u1, float), np.asarray(u2, float))
    out = np.empty(u1.size)
    _eval_points(coef[0], u1.ravel().copy(), u2.ravel().copy(), n1, n2, order, out)
    return out.reshape(u1.shape)


def coefficients2d(p: np.ndarray, order: int = 3) -> np.ndarray:
    """Padded coefficients of one slice (for tests).

    Parameters
    ----------
    p : numpy.ndarray
        Shape (n1, n2), node values of the slice.
    order : int, optional
        The spline's degree, 3 (cubic) or 5 (quintic).

    Returns
    -------
    numpy.ndarray
        Shape (n1 + PAD, n2 + PAD), the padded coefficients.
    """
    p = np.ascontiguousarray(p, dtype=float)
    coef = new_coefficients(1, *p.shape)
    prefilter_slices(p[None], coef, band_factors(p.shape[0], order),
                     band_factors(p.shape[1], order))
    return coef[0]


@nb.njit(cache=True, fastmath={"reassoc", "contract", "nsz"})
def _clip_slice(p, w1, w2, rows):
    # branch-free so the row loop vectorises (reassociated sums: rounding only; no nnan, so a
    # NaN still propagates into the mass); 1.9x faster than the branching loop (measured).
    # Called inside _clip_all's prange, so numba keeps copies of it (see the pullback module
    # docstring on fast-math): the compiled and the cache-loaded copies were measured to give
    # the same bits (tests/test_numba_cache.py); strict IEEE costs 5x on this pass.
    # rows[i]: the x2 integral of row i after clipping
    m, g, k = 0.0, 0.0, 0
    for i in range(p.shape[0]):
        row = p[i]
        acc, nacc = 0.0, 0.0
        for j in range(p.shape[1]):
            v = row[j]
            neg = v < 0.0
            nacc += w2[j] * (v if neg else 0.0)
            acc += w2[j] * (0.0 if neg else v)
            k += 1 if neg else 0
            row[j] = 0.0 if neg else v
        rows[i] = acc
        m += w1[i] * acc
        g += w1[i] * nacc
    return m, -g, k


@nb.njit(cache=True, parallel=True)
def _clip_all(p, w1, w2, wz, rows, out):
    # per slice only: a ``.sum()`` in here would become a parallel reduction whose order
    # depends on the thread count (it did: the mass differed in the last bit, 1 vs 2 threads)
    for s in nb.prange(p.shape[0]):
        m, g, k = _clip_slice(p[s], w1, w2, rows[s])
        out[s, 0] = wz[s] * m
        out[s, 1] = wz[s] * g
        out[s, 2] = k


def clip_and_mass(p, w1, w2, wz, marginal_x1=None):
    """Set negative values of ``p`` (S, n1, n2) to 0; return (trapezoid mass after clipping,
    clipped mass, number of clipped nodes). ``wz`` (S,) are the filter-axis weights.
    ``marginal_x1`` (n1,), if given, receives the x1 marginal after clipping
    (``sum_s wz[s] sum_j w2[j] p[s, :, j]``) from the same pass over ``p``, in a fixed
    order (the same for any thread count).

    Parameters
    ----------
    p : numpy.ndarray
        Shape (S, n1, n2), the density's slices; clipped in place.
    w1 : numpy.ndarray
        Shape (n1,), the x1 trapezoid weights.
    w2 : numpy.ndarray
        Shape (n2,), the x2 trapezoid weights.
    wz : numpy.ndarray
        Shape (S,), the filter-axis weights of the slices (1 for white noise).
    marginal_x1 : numpy.ndarray, optional
        Shape (n1,), receives the x1 marginal after clipping.

    Returns
    -------
    mass : float
        The trapezoid mass after clipping.
    clipped : float
        The mass removed (the negative part's integral, >= 0).
    count : float
        The number of clipped nodes.
    """
    rows, out = np.empty(p.shape[:2]), np.empty((p.shape[0], 3))
    _clip_all(p, w1, w2, wz, rows, out)
    if marginal_x1 is not None:
        np.dot(wz, rows, out=marginal_x1)
    m, g, k = out.sum(axis=0)
    return float(m), float(g), float(k)
